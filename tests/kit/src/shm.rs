//! What an IPC domain has in shared memory.
//!
//! iceoryx2 names the files of a domain `iox2_<domain>_...` in `/dev/shm`
//! ([`agv_ipc::domain_prefix`]). When every process of a domain has ended
//! cleanly, only its per-domain node counter is left: a persistent 4-byte segment ending in
//! `.global_mgmt`, by design.

use std::path::Path;

/// Where iceoryx2 keeps its shared memory.
pub const SHM: &str = "/dev/shm";

/// The suffix of iceoryx2's per-domain node counter, the one file a clean domain keeps.
pub const COUNTER_SUFFIX: &str = ".global_mgmt";

/// The files of IPC domain `domain` in [`SHM`], sorted.
pub fn files(domain: &str) -> Vec<String> {
    files_in(Path::new(SHM), domain)
}

/// The files of IPC domain `domain` in `dir`, sorted (the files of a domain whose name
/// merely starts with `domain` are not). Panics when `domain` is empty (a domain that is
/// not known) or `dir` cannot be read: no answer is not "nothing left".
pub fn files_in(dir: &Path, domain: &str) -> Vec<String> {
    assert!(!domain.is_empty(), "the IPC domain is unknown");
    let prefix = agv_ipc::domain_prefix(Some(domain));
    let mut found: Vec<String> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", dir.display()))
        .filter_map(Result::ok)
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(&prefix))
        .collect();
    found.sort();
    found
}

/// What the processes of `domain` left in shared memory besides the node counter.
pub fn leftovers(domain: &str) -> Vec<String> {
    files(domain)
        .into_iter()
        .filter(|n| !n.ends_with(COUNTER_SUFFIX))
        .collect()
}

/// Asserts that the processes of `domain` left nothing in shared memory but the node
/// counter, and removes that, so that test runs do not accumulate files. Call it once every
/// process and every port of the domain (the test's own included) is gone.
pub fn assert_clean(domain: &str) {
    let left = leftovers(domain);
    assert!(
        left.is_empty(),
        "shared memory of domain {domain} left behind: {left:?}"
    );
    remove_counter(domain);
}

/// Removes the node counter of `domain`, and nothing else: the end of a test whose
/// processes were killed on purpose (their files are the next `Bus::open`'s to clean).
pub fn remove_counter(domain: &str) {
    for f in files(domain) {
        if f.ends_with(COUNTER_SUFFIX) {
            let _ = std::fs::remove_file(Path::new(SHM).join(f));
        }
    }
}

/// Removes every file of `domain`, checking nothing: the clean-up of a test that failed
/// (for a guard's `Drop`); a passing test checks with [`assert_clean`] first. Never panics.
pub fn remove_all(domain: &str) {
    if domain.is_empty() {
        return;
    }
    let prefix = agv_ipc::domain_prefix(Some(domain));
    for e in std::fs::read_dir(SHM).into_iter().flatten().flatten() {
        if e.file_name().to_string_lossy().starts_with(&prefix) {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn planted_files_of_the_domain_are_found_and_only_those() {
        let domain = format!("kit{}", std::process::id());
        let shm = Path::new(SHM);
        let planted = format!("iox2_{domain}_planted_by_the_test.service");
        let counter = format!("iox2_{domain}_nodes{COUNTER_SUFFIX}");
        let other = format!("iox2_{domain}7_another_domain.service");
        assert_eq!(files(&domain), Vec::<String>::new());
        for f in [&planted, &counter, &other] {
            std::fs::write(shm.join(f), b"").expect("plant a file in /dev/shm");
        }
        let all = files(&domain);
        let left = leftovers(&domain);
        let caught = std::panic::catch_unwind(|| assert_clean(&domain));
        remove_all(&domain);
        let _ = std::fs::remove_file(shm.join(&other));
        assert_eq!(all, vec![counter, planted.clone()]);
        assert_eq!(left, vec![planted]);
        assert!(caught.is_err(), "assert_clean passed a leftover");
        assert_eq!(files(&domain), Vec::<String>::new());
    }

    #[test]
    fn a_clean_domain_passes_and_loses_its_counter() {
        let domain = format!("kitc{}", std::process::id());
        let counter = format!("iox2_{domain}_nodes{COUNTER_SUFFIX}");
        std::fs::write(Path::new(SHM).join(&counter), b"").unwrap();
        assert_clean(&domain);
        assert_eq!(files(&domain), Vec::<String>::new());
    }

    #[test]
    #[should_panic(expected = "the IPC domain is unknown")]
    fn an_unknown_domain_is_refused() {
        files("");
    }
}
