//! Real-time scheduling of a latency-critical thread, where the machine permits it, and the
//! niceness of a process that must yield to the control chain.

/// What [`set_fifo_priority`] did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Scheduling {
    /// Priority 0 was asked for: the thread keeps the normal (CFS) scheduling.
    Normal,
    /// The calling thread now runs SCHED_FIFO at this priority.
    Fifo(u8),
    /// SCHED_FIFO was refused (no CAP_SYS_NICE, no RLIMIT_RTPRIO, a container's limit):
    /// the thread keeps the normal scheduling; the OS's reason.
    Refused(String),
}

/// Switches the calling thread to SCHED_FIFO at `priority` (1-99; 0 leaves it as it is). A
/// thread woken by its timer then runs at once instead of waiting for the time slice of
/// whatever normal-priority process holds the CPU (up to a few milliseconds on a busy
/// machine). A refusal is reported, never fatal: the caller logs it and runs on.
pub fn set_fifo_priority(priority: u8) -> Scheduling {
    if priority == 0 {
        return Scheduling::Normal;
    }
    let priority = priority.min(99);
    let param = libc::sched_param {
        sched_priority: i32::from(priority),
    };
    // SAFETY: sched_setscheduler(2) reads the `sched_param` we pass by reference for the
    // duration of the call; pid 0 is the calling thread.
    let r = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if r == 0 {
        Scheduling::Fifo(priority)
    } else {
        Scheduling::Refused(std::io::Error::last_os_error().to_string())
    }
}

/// Sets the niceness of the whole process to `niceness` (0-19: a process that yields the
/// CPU to the control chain's, at 0, when it is short). Call it before any thread is
/// started: each thread inherits it. The OS's refusal is returned, for the caller to log.
pub fn set_niceness(niceness: i32) -> Result<(), std::io::Error> {
    // SAFETY: setpriority(2) takes plain integers and touches no memory of ours.
    let r = unsafe { libc::setpriority(libc::PRIO_PROCESS, 0, niceness) };
    if r == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn priority_zero_changes_nothing() {
        assert_eq!(set_fifo_priority(0), Scheduling::Normal);
    }
}
