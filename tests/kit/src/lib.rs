//! The test kit of the AGV stack's process tests: what every test that starts OS processes
//! needs, in one place (a dev-dependency of the test crates, never of the product).
//!
//! - [`Proc`]: a child process that is killed and reaped when the guard drops (a failed
//!   assertion never leaves a process running), stopped with [`Proc::sigterm_and_wait`]
//!   under a watchdog.
//! - [`wait_until`] and [`recv_until`]: waits that panic, naming what they waited for, when
//!   the watchdog expires. No wait in a test is without one; nothing here asserts how long
//!   anything took.
//! - [`Lines`]: a child's stdout or stderr read line by line in a thread, searched under a
//!   watchdog.
//! - [`child_roles!`] and [`role_command`]: a test binary that re-executes itself as another
//!   process (a publisher, emulated drives), the role played by an ELF constructor before
//!   libtest's `main`.
//! - [`shm`]: what an IPC domain left in `/dev/shm`.
//! - [`scan`]: synthetic LMS151 scans of discs (poles, obstacles), ray-cast.
//! - [`python`]: the tests' Python interpreter (`AGV_PYTHON`, else the venv `tests/setup`
//!   makes).
//! - [`temp_dir`]: a fresh scratch directory per test.

pub mod candump;
pub mod python;
pub mod scan;
pub mod sets;
pub mod shm;

mod lines;
mod proc;
mod roles;
mod wait;

pub use lines::{Lines, strip_ansi};
pub use proc::Proc;
pub use roles::{ROLE_ENV, Role, role_command, run_role};
pub use wait::{recv_until, wait_until};

use std::path::PathBuf;

/// A fresh, empty directory `<temp>/agv-<label>-<pid>` for one test's files (configuration,
/// recordings). Whatever a previous run of the same process id left there is removed first.
/// The test removes it when it passes.
pub fn temp_dir(label: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("agv-{label}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir)
        .unwrap_or_else(|e| panic!("cannot create {}: {e}", dir.display()));
    dir
}
