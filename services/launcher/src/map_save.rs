//! `agv map save`: the estimator writes its landmark map now, over the shared memory.
//!
//! [`save_map`] publishes a `MapSaveRequest` and waits for the estimator's `MapSaveResult`
//! of the same request: the file written (the estimator's `estimator.save_map_file`, in its
//! map format) and the landmarks in it, or why nothing was written.

use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use agv_ipc::{Bus, shutdown_requested};
use agv_ipc_types::{MapSaveOutcome, MapSaveRequest, MapSaveResult};

use crate::{LaunchError, MapSaveProblem};

/// A map the estimator wrote on request.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MapSaved {
    /// The file (the estimator's `estimator.save_map_file`).
    pub path: String,
    /// Confirmed landmarks written.
    pub landmarks: u32,
    /// `path` is the beginning of a longer path (the answer holds 256 bytes of it).
    pub path_cut: bool,
}

/// How long to wait before asking again after a [`MapSaveOutcome::Busy`] answer.
const BUSY_RETRY: Duration = Duration::from_millis(200);

/// The longest `timeout_s` [`save_map`] takes, s.
pub const MAX_TIMEOUT_S: f64 = 3600.0;

/// Asks the estimator of `domain` to write its map and waits at most `timeout_s` for the
/// answer (finite, > 0 and at most [`MAX_TIMEOUT_S`]; anything else is refused with
/// [`MapSaveProblem::BadTimeout`]).
pub fn save_map(domain: Option<&str>, timeout_s: f64) -> Result<MapSaved, LaunchError> {
    if !(timeout_s.is_finite() && timeout_s > 0.0 && timeout_s <= MAX_TIMEOUT_S) {
        return Err(LaunchError::MapSave(MapSaveProblem::BadTimeout {
            timeout_s,
        }));
    }
    let err = LaunchError::Ipc;
    let bus = Bus::open_in("agv-map-save", domain).map_err(err)?;
    let requests = bus.publisher::<MapSaveRequest>().map_err(err)?;
    let results = bus.polling_subscriber::<MapSaveResult>().map_err(err)?;
    let request = MapSaveRequest {
        request_id: fresh_request_id(),
        ..MapSaveRequest::default()
    };
    let domain = domain.unwrap_or("default").to_string();
    let start = Instant::now();
    let timeout = Duration::from_secs_f64(timeout_s);
    let mut busy = false;
    // A first sample can go out before the estimator's connection is made: again until it
    // reached a subscriber (or after a Busy answer).
    let mut send_at = Some(start);
    loop {
        if send_at.is_some_and(|t| Instant::now() >= t) {
            let reached = requests.publish(&request).map_err(err)?;
            send_at = (reached == 0).then(|| Instant::now() + Duration::from_millis(20));
        }
        while let Some(r) = results.try_recv().map_err(err)? {
            if r.request_id != request.request_id {
                continue;
            }
            match r.outcome() {
                Some(MapSaveOutcome::Saved) => {
                    return Ok(MapSaved {
                        path: r.path(),
                        landmarks: r.landmarks,
                        path_cut: r.path_was_cut(),
                    });
                }
                Some(MapSaveOutcome::Busy) => {
                    busy = true;
                    send_at = Some(Instant::now() + BUSY_RETRY);
                }
                Some(MapSaveOutcome::NotConfigured) => {
                    return Err(LaunchError::MapSave(MapSaveProblem::NotConfigured));
                }
                Some(MapSaveOutcome::Failed) => {
                    return Err(LaunchError::MapSave(MapSaveProblem::Failed {
                        path: r.path(),
                        error: r.error(),
                    }));
                }
                None => {
                    return Err(LaunchError::MapSave(MapSaveProblem::UnknownOutcome {
                        code: r.outcome,
                    }));
                }
            }
        }
        if start.elapsed() >= timeout {
            return Err(LaunchError::MapSave(if busy {
                MapSaveProblem::StillBusy { timeout_s }
            } else {
                MapSaveProblem::NoAnswer {
                    domain,
                    timeout_s,
                    delivered: send_at.is_none(),
                }
            }));
        }
        if shutdown_requested() {
            return Err(LaunchError::Interrupted);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// A request id unlikely to repeat: the time in µs.
fn fresh_request_id() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(1, |d| d.as_micros() as u64)
        .max(1)
}
