//! Taking what a subscriber has queued, as every loop does after a wake: each sample to a
//! handler, or only the newest. Receive and publish failures are counted, logged at debug
//! (they can come every cycle), never fatal. Nothing here allocates.

use agv_ipc::{IpcError, Received, Subscriber, Topic};
use tracing::debug;

/// Hands every queued sample of `sub` to `on`, oldest first. A receive error ends the drain
/// (logged at debug; the next wake tries again): the return value, 1 then and 0 otherwise,
/// is for the caller's receive-error counter (`on` may hold the caller's other counters).
#[must_use = "add it to the loop's receive-error counter"]
pub fn drain<T: Topic>(sub: &Subscriber<T>, mut on: impl FnMut(&Received<T>)) -> u64 {
    loop {
        match sub.try_recv() {
            Ok(Some(s)) => on(&s),
            Ok(None) => return 0,
            Err(e) => {
                debug!(%e, "receive failed");
                return 1;
            }
        }
    }
}

/// The newest queued sample of `sub`; the older ones taken with it are counted in
/// `superseded` (handling them would only delay the newest), a receive error in
/// `receive_errors` (what was taken before it is returned).
pub fn newest<T: Topic>(
    sub: &Subscriber<T>,
    superseded: &mut u64,
    receive_errors: &mut u64,
) -> Option<Received<T>> {
    let mut latest = None;
    loop {
        match sub.try_recv() {
            Ok(Some(s)) => *superseded += u64::from(latest.replace(s).is_some()),
            Ok(None) => return latest,
            Err(e) => {
                debug!(%e, "receive failed");
                *receive_errors += 1;
                return latest;
            }
        }
    }
}

/// Counts a publication's result: in `published`, or failed in `errors` (logged at debug).
pub fn count_publish(r: Result<usize, IpcError>, published: &mut u64, errors: &mut u64) {
    match r {
        Ok(_) => *published += 1,
        Err(e) => {
            *errors += 1;
            debug!(%e, "sample not published");
        }
    }
}
