//! Real-time scheduling of a latency-critical thread, where the machine permits it.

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

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn priority_zero_changes_nothing() {
        assert_eq!(set_fifo_priority(0), Scheduling::Normal);
    }
}
