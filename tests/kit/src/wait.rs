//! Waits under a watchdog.

use std::time::{Duration, Instant};

use agv_ipc::{Subscriber, Topic};

/// How long one receive of [`recv_until`] blocks before it looks at the watchdog again.
const RECV_SLICE: Duration = Duration::from_millis(100);

/// Calls `f` until it returns `true`; panics "timed out waiting for `what`" once `watchdog`
/// has passed. `f` paces the loop: it blocks a little (a receive with a timeout) or sleeps.
pub fn wait_until(what: &str, watchdog: Duration, mut f: impl FnMut() -> bool) {
    let deadline = Instant::now() + watchdog;
    while !f() {
        assert!(
            Instant::now() < deadline,
            "timed out after {watchdog:?} waiting for {what}"
        );
    }
}

/// Receives from `sub` until a sample satisfies `pred` and returns it; panics "timed out
/// waiting for `what`", with how many other samples came and (the start of) the last one,
/// once `watchdog` has passed.
pub fn recv_until<T: Topic>(
    sub: &Subscriber<T>,
    what: &str,
    watchdog: Duration,
    mut pred: impl FnMut(&T) -> bool,
) -> T {
    let deadline = Instant::now() + watchdog;
    let mut others = 0u64;
    let mut last: Option<T> = None;
    loop {
        if Instant::now() >= deadline {
            let mut shown = last.map_or("none".to_string(), |s| format!("{s:?}"));
            if shown.len() > 400 {
                let cut = (0..=400)
                    .rev()
                    .find(|&i| shown.is_char_boundary(i))
                    .unwrap_or(0);
                shown.truncate(cut);
                shown.push_str("...");
            }
            panic!(
                "timed out after {watchdog:?} waiting for {what} ({others} other samples \
                 received; the last: {shown})"
            );
        }
        let received = sub
            .recv_timeout(RECV_SLICE)
            .unwrap_or_else(|e| panic!("receive failed while waiting for {what}: {e}"));
        if let Some(s) = received {
            let s: T = *s;
            if pred(&s) {
                return s;
            }
            others += 1;
            last = Some(s);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wait_until_returns_once_it_holds() {
        let mut n = 0;
        wait_until("three calls", Duration::from_secs(60), || {
            n += 1;
            n == 3
        });
        assert_eq!(n, 3);
    }

    #[test]
    #[should_panic(expected = "timed out after 50ms waiting for the impossible")]
    fn wait_until_panics_at_the_watchdog() {
        wait_until("the impossible", Duration::from_millis(50), || {
            std::thread::sleep(Duration::from_millis(5));
            false
        });
    }
}
