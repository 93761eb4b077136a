//! The landmark map written on request and on a clean stop ([`MapSaver`]).
//!
//! A [`MapSaveRequest`] (`agv map save`) makes the estimator write its confirmed landmarks
//! to `estimator.save_map_file`, the file and format of a clean stop. The text is made in the
//! loop (a few kB) and written by a thread of its own, so that a slow disk never delays a
//! pose; the answer ([`MapSaveAnswer`], published as a [`MapSaveResult`]) is given when the
//! write has finished. One write at a time: a request while one is being written is
//! answered [`MapSaveOutcome::Busy`]. On a clean stop [`MapSaver::finish`] waits for a write
//! in progress, then writes the final map in the calling thread.

use std::io;
use std::path::{Path, PathBuf};
use std::thread::JoinHandle;

use agv_ipc_types::{MapSaveOutcome, MapSaveRequest, MapSaveResult};
use tracing::{error, info, warn};

use crate::{Node, checkpoint};

/// What became of one request (or of the final save), to publish and to log.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MapSaveAnswer {
    /// The request's `request_id` (0 for the final save of a clean stop).
    pub request_id: u64,
    /// The request's `stamp_ns`.
    pub requested_ns: u64,
    /// What was done.
    pub outcome: MapSaveOutcome,
    /// Confirmed landmarks written.
    pub landmarks: u32,
    /// Why the write failed (empty otherwise).
    pub error: String,
}

impl MapSaveAnswer {
    /// Fills the sample answering the request, for the map file `path`.
    pub fn write(&self, path: &Path, r: &mut MapSaveResult) {
        r.header.origin_ns = self.requested_ns;
        r.request_id = self.request_id;
        r.outcome = self.outcome.code();
        r.landmarks = self.landmarks;
        r.set_path(&path.to_string_lossy());
        r.set_error(&self.error);
    }
}

struct InFlight {
    request_id: u64,
    requested_ns: u64,
    landmarks: u32,
    thread: JoinHandle<io::Result<()>>,
}

/// Writes the node's map to `estimator.save_map_file` on request and on a clean stop.
pub struct MapSaver {
    path: PathBuf,
    in_flight: Option<InFlight>,
}

impl MapSaver {
    /// A saver writing to `path` (empty: the map is never written, requests are answered
    /// [`MapSaveOutcome::NotConfigured`]).
    pub fn new(path: &Path) -> MapSaver {
        MapSaver {
            path: path.to_path_buf(),
            in_flight: None,
        }
    }

    /// The file written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Handles a request: starts the write of `node`'s confirmed landmarks and returns
    /// `None` (the answer comes from [`MapSaver::poll`] when it is written), or answers at
    /// once when nothing is written (not configured, busy, the thread not started).
    pub fn request(&mut self, req: &MapSaveRequest, node: &Node) -> Option<MapSaveAnswer> {
        let answer = |outcome, error: String| MapSaveAnswer {
            request_id: req.request_id,
            requested_ns: req.header.stamp_ns,
            outcome,
            landmarks: 0,
            error,
        };
        if self.path.as_os_str().is_empty() {
            warn!(
                request_id = req.request_id,
                "landmark map save requested, nothing written: estimator.save_map_file is empty"
            );
            return Some(answer(MapSaveOutcome::NotConfigured, String::new()));
        }
        if self.in_flight.is_some() {
            warn!(
                request_id = req.request_id,
                path = %self.path.display(),
                "landmark map save requested, nothing written: the previous one is still being written"
            );
            return Some(answer(MapSaveOutcome::Busy, String::new()));
        }
        let (landmarks, text) = map_file(node, "request");
        let (path, tmp) = (self.path.clone(), checkpoint::temporary_path(&self.path));
        let spawned = std::thread::Builder::new()
            .name("map-save".into())
            .spawn(move || checkpoint::store(&path, &tmp, text.as_bytes()));
        match spawned {
            Ok(thread) => {
                self.in_flight = Some(InFlight {
                    request_id: req.request_id,
                    requested_ns: req.header.stamp_ns,
                    landmarks,
                    thread,
                });
                None
            }
            Err(e) => {
                let e = format!("the writer thread could not be started: {e}");
                error!(request_id = req.request_id, path = %self.path.display(), %e, "landmark map not saved");
                Some(answer(MapSaveOutcome::Failed, e))
            }
        }
    }

    /// The answer of the write in progress once it has finished (logged), else `None`.
    pub fn poll(&mut self) -> Option<MapSaveAnswer> {
        if !self.in_flight.as_ref()?.thread.is_finished() {
            return None;
        }
        self.join()
    }

    /// On a clean stop: waits for a write in progress (its answer returned, to publish),
    /// then writes `node`'s confirmed landmarks in this thread (logged). Nothing is written
    /// when the saver has no path.
    pub fn finish(&mut self, node: &Node) -> Option<MapSaveAnswer> {
        let pending = self.join();
        if !self.path.as_os_str().is_empty() {
            let (landmarks, text) = map_file(node, "a clean stop");
            let tmp = checkpoint::temporary_path(&self.path);
            match checkpoint::store(&self.path, &tmp, text.as_bytes()) {
                Ok(()) => info!(path = %self.path.display(), landmarks, "landmark map saved"),
                Err(e) => error!(path = %self.path.display(), %e, "landmark map not saved"),
            }
        }
        pending
    }

    fn join(&mut self) -> Option<MapSaveAnswer> {
        let f = self.in_flight.take()?;
        let result = f
            .thread
            .join()
            .unwrap_or_else(|_| Err(io::Error::other("the writer thread panicked")));
        let (outcome, error) = match result {
            Ok(()) => {
                info!(
                    request_id = f.request_id,
                    path = %self.path.display(),
                    landmarks = f.landmarks,
                    "landmark map saved on request"
                );
                (MapSaveOutcome::Saved, String::new())
            }
            Err(e) => {
                error!(request_id = f.request_id, path = %self.path.display(), %e, "landmark map not saved");
                (MapSaveOutcome::Failed, e.to_string())
            }
        };
        Some(MapSaveAnswer {
            request_id: f.request_id,
            requested_ns: f.requested_ns,
            outcome,
            landmarks: if outcome == MapSaveOutcome::Saved {
                f.landmarks
            } else {
                0
            },
            error,
        })
    }
}

/// `node`'s confirmed landmarks and the text of their map file, written on `occasion`.
fn map_file(node: &Node, occasion: &str) -> (u32, String) {
    let map = node.map();
    let text = crate::write_map(
        &map,
        &format!("landmark map of the estimator (EKF-SLAM), written on {occasion}"),
    );
    (map.len().min(u32::MAX as usize) as u32, text)
}

#[cfg(test)]
mod test {
    use std::time::{Duration, Instant};

    use super::*;
    use crate::NodeParams;
    use agv_ipc_types::Header;

    fn request(id: u64) -> MapSaveRequest {
        MapSaveRequest {
            header: Header {
                stamp_ns: 1_000 + id,
                ..Header::default()
            },
            request_id: id,
        }
    }

    fn wait(saver: &mut MapSaver) -> MapSaveAnswer {
        let watchdog = Instant::now() + Duration::from_secs(30);
        loop {
            if let Some(a) = saver.poll() {
                return a;
            }
            assert!(Instant::now() < watchdog, "the write never finished");
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    fn node_with_map(file: &str) -> Node {
        let params = NodeParams::from_config(&agv_config::Config::default());
        let mut node = Node::new(params, 0).expect("a node");
        node.set_map(&crate::parse_map(file).expect("a map"))
            .expect("the map set");
        node
    }

    const MAP: &str = "agv-landmark-map 1\nlandmark - 1.0 2.0 1e-4 0.0 1e-4\nlandmark 7 -3.0 0.5 2e-4 1e-5 3e-4\n";

    #[test]
    fn a_request_writes_the_confirmed_landmarks_and_is_answered_with_their_count() {
        let dir = temp_dir("saved");
        let path = dir.join("hall.map");
        let node = node_with_map(MAP);
        let mut saver = MapSaver::new(&path);
        assert_eq!(saver.request(&request(5), &node), None);
        let a = wait(&mut saver);
        assert_eq!(
            (a.request_id, a.requested_ns, a.outcome, a.landmarks),
            (5, 1_005, MapSaveOutcome::Saved, 2)
        );
        assert!(a.error.is_empty());
        let back = crate::parse_map(&std::fs::read_to_string(&path).unwrap()).unwrap();
        assert_eq!(back.len(), 2);
        assert_eq!((back[1].x, back[1].y, back[1].tag), (-3.0, 0.5, Some(7)));
        let mut r = MapSaveResult::default();
        a.write(&path, &mut r);
        assert_eq!(r.outcome(), Some(MapSaveOutcome::Saved));
        assert_eq!(r.path(), path.to_string_lossy());
        assert_eq!(
            (r.request_id, r.landmarks, r.header.origin_ns),
            (5, 2, 1_005)
        );
        // Nothing more to answer.
        assert_eq!(saver.poll(), None);
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn without_a_path_nothing_is_written_and_the_answer_says_so() {
        let node = node_with_map(MAP);
        let mut saver = MapSaver::new(Path::new(""));
        let a = saver.request(&request(1), &node).expect("answered at once");
        assert_eq!(a.outcome, MapSaveOutcome::NotConfigured);
        assert_eq!(saver.finish(&node), None);
    }

    #[test]
    fn a_failed_write_is_answered_with_its_error_and_leaves_nothing_pending() {
        let dir = temp_dir("failed");
        let path = dir.join("no-such-directory").join("hall.map");
        let node = node_with_map(MAP);
        let mut saver = MapSaver::new(&path);
        assert_eq!(saver.request(&request(9), &node), None);
        let a = wait(&mut saver);
        assert_eq!((a.outcome, a.landmarks), (MapSaveOutcome::Failed, 0));
        assert!(a.error.contains("No such file"), "{}", a.error);
        assert!(!path.exists());
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn finish_answers_the_write_in_progress_then_writes_the_final_map() {
        let dir = temp_dir("finish");
        let path = dir.join("hall.map");
        let node = node_with_map(MAP);
        let mut saver = MapSaver::new(&path);
        assert_eq!(saver.request(&request(3), &node), None);
        let pending = saver.finish(&node).expect("the request's answer");
        assert_eq!(
            (pending.request_id, pending.outcome),
            (3, MapSaveOutcome::Saved)
        );
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.contains("written on a clean stop"), "{text}");
        assert_eq!(crate::parse_map(&text).unwrap().len(), 2);
        let _ = std::fs::remove_dir_all(dir);
    }

    fn temp_dir(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("estimator-map-saver-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }
}
