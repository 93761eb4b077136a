//! `agv map save` against a running estimator process (private IPC domains): the file it
//! names is written and reads back as a map; without a map file, or without an estimator,
//! one line says what is wrong and the exit code is 1.

use std::process::{Command, Stdio};
use std::time::Duration;

use agv_testkit::{Proc, shm};

use super::{agv, stderr, stdout, tmp_dir};

const WATCHDOG: Duration = Duration::from_secs(60);

fn estimator(domain: &str, config: &str) -> Proc {
    let bin = agv_testkit::sets::bin_dir(env!("CARGO_BIN_EXE_agv")).join("estimator");
    let path = tmp_dir().join(format!("{domain}.toml"));
    std::fs::write(&path, config).expect("write the configuration");
    Proc::spawn(
        "estimator",
        Command::new(bin)
            .args(["--config", path.to_str().expect("a UTF-8 path")])
            .env(agv_ipc::DOMAIN_ENV, domain)
            .stderr(Stdio::null()),
    )
    .terminate_on_drop(Duration::from_secs(10))
}

fn map_save(domain: &str, timeout_s: &str) -> std::process::Output {
    agv(&["map", "save", "--domain", domain, "--timeout", timeout_s])
}

#[test]
fn map_save_writes_the_estimators_map_file_or_says_why_not() {
    let dir = tmp_dir();
    let ckpt = dir.join("map-save.ckpt");
    let file = dir.join("map-save.map");
    let _ = std::fs::remove_file(&file);

    // A timeout that is not a number of seconds: refused, exit 2, before any bus is opened.
    for bad in ["inf", "NaN", "-1", "0", "1e30"] {
        let out = map_save("mapsave-bad", bad);
        assert_eq!(out.status.code(), Some(2), "{bad}: {out:?}");
        assert!(stderr(&out).contains("--timeout"), "{}", stderr(&out));
    }

    // No estimator in the domain: nobody takes the request.
    let domain = format!("mapsave-none-{}", std::process::id());
    let out = map_save(&domain, "0.3");
    assert_eq!(out.status.code(), Some(1), "{out:?}");
    assert_eq!(stderr(&out).lines().count(), 1, "{}", stderr(&out));
    assert!(
        stderr(&out).contains("no estimator took the request within 0.3 s"),
        "{}",
        stderr(&out)
    );
    shm::remove_all(&domain);

    // An estimator with a map file: written, and the file reads back.
    let domain = format!("mapsave-{}", std::process::id());
    let mut e = estimator(
        &domain,
        &format!(
            "schema_version = 1\n[estimator]\ncheckpoint_path = \"{}\"\nsave_map_file = \"{}\"\n",
            ckpt.display(),
            file.display()
        ),
    );
    // The timeout is a watchdog: the estimator may take long to start on a busy machine.
    let out = map_save(&domain, "30");
    assert!(out.status.success(), "{out:?}");
    assert_eq!(
        stdout(&out).trim(),
        format!("the estimator wrote 0 landmarks to {}", file.display())
    );
    let text = std::fs::read_to_string(&file).expect("the map file");
    assert_eq!(agv_estimator::parse_map(&text).expect("a map").len(), 0);
    assert!(e.sigterm_and_wait(WATCHDOG).success());
    drop(e);
    shm::remove_all(&domain);

    // An estimator without one: nothing written, and the answer names the key.
    let domain = format!("mapsave-off-{}", std::process::id());
    let mut e = estimator(
        &domain,
        &format!(
            "schema_version = 1\n[estimator]\ncheckpoint_path = \"{}\"\n",
            ckpt.display()
        ),
    );
    let out = map_save(&domain, "30");
    assert_eq!(out.status.code(), Some(1), "{out:?}");
    assert!(
        stderr(&out).contains("estimator.save_map_file is empty"),
        "{}",
        stderr(&out)
    );
    assert!(e.sigterm_and_wait(WATCHDOG).success());
    drop(e);
    shm::remove_all(&domain);
    let _ = std::fs::remove_file(&ckpt);
    let _ = std::fs::remove_file(&file);
}
