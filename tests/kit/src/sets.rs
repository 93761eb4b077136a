//! What the tests that start a whole process set share: the workspace's binaries, a free
//! loopback port.

use std::net::TcpListener;
use std::path::{Path, PathBuf};

/// The process binaries a sim set (`deploy/profiles/sim.toml`) starts, plus `agv`.
pub const SIM_SET_BINARIES: [&str; 9] = [
    "agv",
    "agv-sim",
    "can-driver",
    "laser-driver",
    "nav200-reader",
    "estimator",
    "planner",
    "controller",
    "live-view",
];

/// The directory of `test_binary` (a `CARGO_BIN_EXE_...` path), after checking that every
/// binary of [`SIM_SET_BINARIES`] is there (panics naming the first missing one: build the
/// workspace first).
pub fn bin_dir(test_binary: &str) -> PathBuf {
    let dir = Path::new(test_binary)
        .parent()
        .expect("the binary's directory")
        .to_path_buf();
    for b in SIM_SET_BINARIES {
        assert!(
            dir.join(b).is_file(),
            "{} is missing: build the workspace first (cargo build --workspace --bins; tests/run does)",
            dir.join(b).display()
        );
    }
    dir
}

/// A TCP port on the loopback interface that is free now (the kernel's choice, released at
/// once for the process under test to bind).
pub fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free loopback port")
}
