//! Taking what a subscriber has queued, as every loop does after a wake: each sample to a
//! handler, or only the newest. Receive and publish failures are counted, logged at debug
//! (they can come every cycle), never fatal. Nothing here allocates.

use agv_ipc_types::ipc::{IpcError, Received, Subscriber, Topic};
use tracing::debug;

/// Hands every queued sample of `sub` to `on`, oldest first; a receive error is counted in
/// `receive_errors` and ends the drain (the next wake tries again).
pub fn drain<T: Topic>(
    sub: &Subscriber<T>,
    receive_errors: &mut u64,
    mut on: impl FnMut(&Received<T>),
) {
    loop {
        match sub.try_recv() {
            Ok(Some(s)) => on(&s),
            Ok(None) => return,
            Err(e) => {
                debug!(%e, "receive failed");
                *receive_errors += 1;
                return;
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
