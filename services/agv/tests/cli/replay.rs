//! `agv replay ekf` and `agv replay mrclam-log`: a small synthetic log, a small synthetic
//! MRCLAM set, the real MRCLAM dataset 7 (`tests/data/mrclam7/` of the repository), and the
//! error paths.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::{agv, assert_one_line_error, shipped_config, stderr, stdout, tmp_dir, write_tmp};

/// A drive on a circle (0.5 m/s, 0.1 rad/s) past six landmarks, 40 s. The odometry claims
/// 0.115 rad/s, so dead reckoning drifts; the observations are exact, with identities.
fn synthetic_log() -> String {
    let (v, w, w_odom) = (0.5, 0.1, 0.115);
    let truth = |t: f64| {
        let th = w * t;
        ((v / w) * th.sin(), (v / w) * (1.0 - th.cos()), th)
    };
    let landmarks = [
        (2.0, -1.0),
        (4.0, 3.0),
        (6.0, 6.0),
        (1.0, 4.0),
        (3.0, 9.0),
        (-1.0, 2.0),
    ];
    let mut log = String::from("# synthetic: circle with a biased gyro\ninit 0 0 0\n");
    for k in 0..=400 {
        let t = f64::from(k) * 0.1;
        let (x, y, th) = truth(t);
        writeln!(log, "odom {t:.1} {v} {w_odom}").unwrap();
        if k % 5 == 0 {
            for (id, (lx, ly)) in landmarks.iter().enumerate() {
                let range = (lx - x).hypot(ly - y);
                let bearing = ((ly - y).atan2(lx - x) - th + std::f64::consts::PI)
                    .rem_euclid(2.0 * std::f64::consts::PI)
                    - std::f64::consts::PI;
                if range < 6.0 {
                    writeln!(log, "obs {t:.1} {range} {bearing} {id}").unwrap();
                }
            }
        }
        writeln!(log, "truth {t:.1} {x} {y} {th}").unwrap();
    }
    log
}

fn run_json(args: &[&str]) -> serde_json::Value {
    let out = agv(args);
    assert!(out.status.success(), "{args:?}: {out:?}");
    assert!(stderr(&out).is_empty(), "{}", stderr(&out));
    assert_eq!(stdout(&out).lines().count(), 1, "one JSON summary");
    serde_json::from_slice(&out.stdout).expect("JSON")
}

#[test]
fn a_synthetic_log_beats_dead_reckoning_and_writes_the_poses() {
    let log = write_tmp("circle.log", &synthetic_log());
    let poses = tmp_dir().join("circle-poses.txt");
    let config = shipped_config();
    let s = run_json(&[
        "replay",
        "ekf",
        "--log",
        log.to_str().unwrap(),
        "--config",
        config.to_str().unwrap(),
        "--poses-out",
        poses.to_str().unwrap(),
    ]);
    let n = s["poses"].as_array().expect("poses").len();
    assert_eq!(n, 401);
    let landmarks = s["landmarks"].as_array().expect("landmarks");
    assert_eq!(landmarks.len(), 6, "{landmarks:?}");
    assert!(landmarks.iter().all(|l| l["confirmed"] == true));
    let ekf = s["ate_rmse_m"].as_f64().expect("ate_rmse_m");
    let dr = s["dead_reckoning_error"]["ate_rmse_m"].as_f64().unwrap();
    assert_eq!(
        s["dead_reckoning_ate_rmse_m"],
        s["dead_reckoning_error"]["ate_rmse_m"]
    );
    assert!(s["ate_max_m"].as_f64().unwrap() >= ekf);
    assert!(s["heading_rmse_deg"].as_f64().is_some());
    assert!(dr > 0.5, "the biased gyro makes dead reckoning drift: {dr}");
    assert!(ekf < 0.2 * dr, "EKF {ekf} vs dead reckoning {dr}");
    // The shipped configuration's parameters (Table 1).
    assert_eq!(s["params"]["ekf"]["wheel_radius"], 0.09);
    assert_eq!(s["params"]["ekf"]["sigma_rho_rho"], 0.002);
    // One `T X Y THETA` line per pose, the same numbers as the summary.
    let text = std::fs::read_to_string(&poses).expect("poses written");
    let rows: Vec<Vec<f64>> = text
        .lines()
        .map(|l| l.split(' ').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), n);
    let last = &s["poses"][n - 1];
    assert_eq!(
        rows[n - 1],
        [
            last["t"].as_f64().unwrap(),
            last["x"].as_f64().unwrap(),
            last["y"].as_f64().unwrap(),
            last["theta"].as_f64().unwrap()
        ]
    );
}

#[test]
fn flags_override_the_configuration_and_sigmas_are_squared() {
    let log = write_tmp("circle-flags.log", &synthetic_log());
    let config = shipped_config();
    let s = run_json(&[
        "replay",
        "ekf",
        "--log",
        log.to_str().unwrap(),
        "--config",
        config.to_str().unwrap(),
        "--wheel-radius",
        "0.1",
        "--half-track",
        "0.25",
        "--kr",
        "0.001",
        "--kl",
        "0.002",
        "--range-sigma",
        "0.5",
        "--range-sigma-per-m",
        "0.04",
        "--bearing-sigma",
        "0.25",
        "--gate",
        "5.99",
        "--odom-hold",
        "current",
    ]);
    assert_eq!(s["params"]["odom_hold"], "Current");
    let p = &s["params"]["ekf"];
    assert_eq!(p["wheel_radius"], 0.1);
    assert_eq!(p["half_track"], 0.25);
    assert_eq!(p["kr"], 0.001);
    assert_eq!(p["kl"], 0.002);
    assert_eq!(p["sigma_rho_rho"], 0.25);
    assert_eq!(p["range_sigma_per_m"], 0.04);
    assert_eq!(p["sigma_alpha_alpha"], 0.0625);
    assert_eq!(p["gate_chi2"], 5.99);
}

#[test]
fn bad_logs_configurations_and_flags_are_one_line_and_exit_2() {
    let config = shipped_config();
    let config = config.to_str().unwrap();
    let log = write_tmp("bad.log", "init 0 0 0\nodom 0 0.1 0\nobs 1 abc 0.2\n");
    let out = agv(&[
        "replay",
        "ekf",
        "--log",
        log.to_str().unwrap(),
        "--config",
        config,
    ]);
    assert_one_line_error(
        &out,
        &format!("{}: line 3: bad number 'abc' for RANGE", log.display()),
    );
    let out = agv(&[
        "replay",
        "ekf",
        "--log",
        "/nonexistent/x.log",
        "--config",
        config,
    ]);
    assert_one_line_error(&out, "/nonexistent/x.log: cannot read");
    let good = write_tmp("good.log", "odom 0 0 0\n");
    let bad_config = write_tmp(
        "bad-vehicle.toml",
        "schema_version = 1\n[estimator]\nkr = -1\n",
    );
    let out = agv(&[
        "replay",
        "ekf",
        "--log",
        good.to_str().unwrap(),
        "--config",
        bad_config.to_str().unwrap(),
    ]);
    assert_one_line_error(&out, &format!("{}:3: estimator.kr", bad_config.display()));
    let out = agv(&[
        "replay",
        "ekf",
        "--log",
        good.to_str().unwrap(),
        "--config",
        config,
        "--range-sigma",
        "-0.1",
    ]);
    assert_one_line_error(&out, "--range-sigma: must be finite and > 0 (got -0.1)");
    let out = agv(&[
        "replay",
        "ekf",
        "--log",
        good.to_str().unwrap(),
        "--config",
        config,
        "--range-sigma-per-m",
        "-0.1",
    ]);
    assert_one_line_error(
        &out,
        "--range-sigma-per-m: must be finite and >= 0 (got -0.1)",
    );
    let out = agv(&[
        "replay",
        "ekf",
        "--log",
        good.to_str().unwrap(),
        "--config",
        config,
        "--kr",
        "NaN",
    ]);
    assert_one_line_error(&out, "--kr: must be finite");
    // A gate above the new-landmark threshold is refused by the filter's own check.
    let out = agv(&[
        "replay",
        "ekf",
        "--log",
        good.to_str().unwrap(),
        "--config",
        config,
        "--gate",
        "30",
    ]);
    assert_one_line_error(&out, "parameters (from");
}

/// The map a SLAM replay saves is a map file a second replay localises on: the map does
/// not grow and the raw error is no worse; a bad map file or a localisation without a map
/// is a one-line error, exit 2.
#[test]
fn a_saved_map_is_localised_on() {
    let log = write_tmp("circle-map.log", &synthetic_log());
    let map = tmp_dir().join("circle.map");
    let config = shipped_config();
    let (log_s, config_s, map_s) = (
        log.to_str().unwrap(),
        config.to_str().unwrap(),
        map.to_str().unwrap(),
    );
    let slam = run_json(&[
        "replay",
        "ekf",
        "--log",
        log_s,
        "--config",
        config_s,
        "--save-map",
        map_s,
    ]);
    assert_eq!(slam["mode"], "slam");
    let text = std::fs::read_to_string(&map).unwrap();
    assert!(text.contains("\nagv-landmark-map 1\n"), "{text}");
    assert_eq!(
        text.lines().filter(|l| l.starts_with("landmark ")).count(),
        6
    );
    let loc = run_json(&[
        "replay",
        "ekf",
        "--log",
        log_s,
        "--config",
        config_s,
        "--landmark-map",
        map_s,
    ]);
    assert_eq!(loc["mode"], "localize");
    assert_eq!(loc["map_landmarks"], 6);
    assert_eq!(loc["landmarks"].as_array().unwrap().len(), 6);
    assert_eq!(loc["counts"]["new_landmarks"], 0);
    let (ate_slam, ate_loc) = (
        slam["ate_rmse_m"].as_f64().unwrap(),
        loc["ate_rmse_m"].as_f64().unwrap(),
    );
    assert!(ate_loc <= ate_slam * 1.05, "{ate_loc} vs {ate_slam}");
    // SLAM from the map: mapping goes on, from the six.
    let from = run_json(&[
        "replay",
        "ekf",
        "--log",
        log_s,
        "--config",
        config_s,
        "--landmark-map",
        map_s,
        "--mode",
        "slam",
    ]);
    assert_eq!(from["mode"], "slam");
    assert_eq!(from["counts"]["new_landmarks"], 0);

    let bad = write_tmp("bad.map", "agv-landmark-map 1\nlandmark - 1 2 0 0\n");
    let out = agv(&[
        "replay",
        "ekf",
        "--log",
        log_s,
        "--config",
        config_s,
        "--landmark-map",
        bad.to_str().unwrap(),
    ]);
    assert_one_line_error(&out, &format!("{}: line 2: missing VAR_YY", bad.display()));
    let out = agv(&[
        "replay", "ekf", "--log", log_s, "--config", config_s, "--mode", "localize",
    ]);
    assert_one_line_error(&out, "--mode localize: needs a map");
}

/// A tiny MRCLAM set: the converter's output replays, and identities come through.
#[test]
fn mrclam_log_converts_a_small_set() {
    let dir = tmp_dir().join("mrclam-small");
    std::fs::create_dir_all(&dir).unwrap();
    let header = "# Time [s]    ...\n# a\n# b\n# c\n";
    let mut odo = String::from(header);
    let mut gt = String::from(header);
    for k in 0..=50 {
        let t = 1000.0 + f64::from(k) * 0.1;
        writeln!(odo, "{t:.3} 0.2 0.0").unwrap();
        writeln!(gt, "{t:.3} {} 0.0 0.0", 0.02 * f64::from(k)).unwrap();
    }
    let mut meas = String::from(header);
    for k in (0..=50).step_by(10) {
        let t = 1000.0 + f64::from(k) * 0.1;
        let x = 0.02 * f64::from(k);
        // Landmark subject 6 (barcode 72) at (3, 1); robot 2 (barcode 18) is dropped.
        writeln!(
            meas,
            "{t:.3} 72 {} {}",
            (3.0 - x).hypot(1.0),
            1.0f64.atan2(3.0 - x)
        )
        .unwrap();
        writeln!(meas, "{t:.3} 18 1.0 0.0").unwrap();
    }
    let files = [
        ("Robot1_Odometry.dat", odo),
        ("Robot1_Measurement.dat", meas),
        ("Robot1_Groundtruth.dat", gt),
        ("Barcodes.dat", format!("{header}1 5\n2 18\n6 72\n")),
        (
            "Landmark_Groundtruth.dat",
            format!("{header}6 3.0 1.0 0.001 0.001\n"),
        ),
    ];
    for (name, text) in &files {
        std::fs::write(dir.join(name), text).unwrap();
    }
    let out_log = dir.join("small.log");
    let c = run_json(&[
        "replay",
        "mrclam-log",
        "--data",
        dir.to_str().unwrap(),
        "--out",
        out_log.to_str().unwrap(),
    ]);
    assert_eq!(c["odometry"], 51);
    assert_eq!(c["observations"], 6);
    assert_eq!(c["robot_detections_dropped"], 6);
    assert_eq!(c["landmarks"], 1);
    let text = std::fs::read_to_string(&out_log).unwrap();
    assert!(text.contains("# landmark 6 3 1"), "{text}");
    assert!(
        text.lines()
            .any(|l| l.starts_with("obs ") && l.ends_with(" 6")),
        "{text}"
    );
    let config = shipped_config();
    let s = run_json(&[
        "replay",
        "ekf",
        "--log",
        out_log.to_str().unwrap(),
        "--config",
        config.to_str().unwrap(),
    ]);
    assert_eq!(s["landmarks"][0]["tag"], 6);
    assert!(
        s["ate_rmse_m"].as_f64().unwrap() < 0.05,
        "{}",
        s["ate_rmse_m"]
    );

    // Without identities no ID; a missing file is named.
    let c = run_json(&[
        "replay",
        "mrclam-log",
        "--data",
        dir.to_str().unwrap(),
        "--no-ids",
        "--out",
        out_log.to_str().unwrap(),
    ]);
    assert_eq!(c["identities"], false);
    let text = std::fs::read_to_string(&out_log).unwrap();
    assert!(
        text.lines()
            .filter(|l| l.starts_with("obs "))
            .all(|l| l.split_whitespace().count() == 4)
    );
    std::fs::write(
        dir.join("Robot1_Odometry.dat"),
        format!("{header}1000.0 0.2\n"),
    )
    .unwrap();
    let out = agv(&[
        "replay",
        "mrclam-log",
        "--data",
        dir.to_str().unwrap(),
        "--out",
        out_log.to_str().unwrap(),
    ]);
    assert_one_line_error(
        &out,
        &format!(
            "{}: MRCLAM odometry file, line 5: missing",
            dir.join("Robot1_Odometry.dat").display()
        ),
    );
    let out = agv(&[
        "replay",
        "mrclam-log",
        "--data",
        "/nonexistent",
        "--out",
        "/tmp/x.log",
    ]);
    assert_one_line_error(&out, "/nonexistent/Robot1_Odometry.dat: cannot read");
}

/// The dataset's one home in the repository (see its README).
fn mrclam_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/mrclam7")
}

/// The validation a user reproduces: MRCLAM dataset 7, robot 1, with the Create's
/// parameters (`tests/data/mrclam7-create.toml`). With identities the EKF must at least halve
/// dead reckoning's error.
#[test]
fn mrclam7_with_and_without_identities() {
    let dir = mrclam_dir();
    for f in [
        "Robot1_Odometry.dat",
        "Robot1_Measurement.dat",
        "Robot1_Groundtruth.dat",
        "Barcodes.dat",
        "Landmark_Groundtruth.dat",
    ] {
        assert!(
            dir.join(f).is_file(),
            "MRCLAM data: {} missing",
            dir.join(f).display()
        );
    }
    let config = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/mrclam7-create.toml");
    for (ids, name) in [(true, "m7-ids.log"), (false, "m7-noids.log")] {
        let log = tmp_dir().join(name);
        let mut args = vec![
            "replay",
            "mrclam-log",
            "--data",
            dir.to_str().unwrap(),
            "--out",
            log.to_str().unwrap(),
        ];
        if !ids {
            args.push("--no-ids");
        }
        let c = run_json(&args);
        assert_eq!(c["landmarks"], 15);
        let s = run_json(&[
            "replay",
            "ekf",
            "--log",
            log.to_str().unwrap(),
            "--config",
            config.to_str().unwrap(),
        ]);
        let ekf = s["ate_rmse_m"].as_f64().unwrap();
        let dr = s["dead_reckoning_error"]["ate_rmse_m"].as_f64().unwrap();
        println!(
            "MRCLAM 7 robot 1, {}: EKF ATE RMSE {ekf:.3} m (max {:.3} m, heading RMSE {:.2} deg), dead reckoning {dr:.3} m, {} landmarks",
            if ids {
                "with identities"
            } else {
                "without identities"
            },
            s["ate_max_m"].as_f64().unwrap(),
            s["heading_rmse_deg"].as_f64().unwrap(),
            s["landmarks"].as_array().unwrap().len()
        );
        assert!(ekf.is_finite() && dr.is_finite());
        assert_ne!(s["status"], "Diverged");
        if ids {
            assert!(
                ekf < 0.5 * dr,
                "with identities: EKF {ekf} vs dead reckoning {dr}"
            );
            assert_eq!(s["landmarks"].as_array().unwrap().len(), 15);
            // Localisation on the surveyed map with the data's noise model
            // (`tests/data/mrclam7-create-localize.toml`): the map fixes the frame, so its
            // raw error beats SLAM's, and the map does not grow.
            let config = Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("tests/data/mrclam7-create-localize.toml");
            let map = dir.join("Landmark_Groundtruth.dat");
            let l = run_json(&[
                "replay",
                "ekf",
                "--log",
                log.to_str().unwrap(),
                "--config",
                config.to_str().unwrap(),
                "--landmark-map",
                map.to_str().unwrap(),
            ]);
            let loc = l["ate_rmse_m"].as_f64().unwrap();
            println!("MRCLAM 7 robot 1, localisation on the surveyed map: raw ATE {loc:.3} m");
            assert_eq!(l["mode"], "localize");
            assert_eq!(l["params"]["ekf"]["range_sigma_per_m"], 0.05);
            assert!(loc < ekf, "localisation {loc} vs SLAM {ekf}");
            assert_eq!(l["landmarks"].as_array().unwrap().len(), 15);
        }
    }
}
