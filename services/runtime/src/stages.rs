//! Stage stamps of a process's hot path, for the latency breakdown of `agv bench loop`
//! (LATENCY.md, "Where a hop's time goes").
//!
//! With `AGV_STAGE_TRACE=DIR` in its environment (the launcher passes its environment on), a
//! process that supports it (the estimator, the controller) stamps each input it handles on
//! its hot path: the input's publish stamp, the wake (its handler called by the WaitSet),
//! the take (the sample out of the queue), the computation done, the output sent (loaned,
//! stamped, sent) and its subscribers notified. (The estimator stamps the odometry of its
//! odometry wakes, not the odometry it drains before a scan, a fix or a given pose.) The
//! stamps go into a buffer allocated and written at the start ([`CAPACITY`] records: 6 MB,
//! in memory before the first stamp); when it is full the rest are counted, not stored. On
//! exit the process writes `DIR/<process>.stages.csv`. Unset, nothing is stamped or
//! allocated: the hot path pays one branch per input.
//!
//! The stamps are `CLOCK_MONOTONIC` ([`agv_ipc::clock::monotonic_ns`]), the clock of every
//! sample's header, so `wake_ns - input_stamp_ns` is the wake-up latency of the hop into the
//! process and `sent_ns - wake_ns` its own work.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use agv_ipc::{IpcError, Publisher, Topic};

/// The environment variable naming the directory stage traces are written to.
pub const STAGE_TRACE_ENV: &str = "AGV_STAGE_TRACE";

/// Records a trace holds (at 100 Hz: more than 20 minutes).
pub const CAPACITY: usize = 1 << 17;

/// The header line of a trace file.
pub const CSV_HEADER: &str = "input_stamp_ns,wake_ns,taken_ns,computed_ns,sent_ns,notified_ns";

/// The stamps of one input handled on the hot path, ns of `CLOCK_MONOTONIC`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StageRecord {
    /// The input sample's `header.stamp_ns` (its publisher's stamp).
    pub input_stamp_ns: u64,
    /// The WaitSet called the handler of the wake that brought it.
    pub wake_ns: u64,
    /// The sample was taken from the queue.
    pub taken_ns: u64,
    /// The node's computation returned.
    pub computed_ns: u64,
    /// The output was sent (loaned, stamped, in the subscribers' queues).
    pub sent_ns: u64,
    /// The output's subscribers were notified.
    pub notified_ns: u64,
}

/// A process's stage stamps ([module](self) documentation).
#[derive(Debug)]
pub struct StageTrace {
    path: PathBuf,
    /// [`CAPACITY`] records, written at the start so that their pages are in memory before
    /// the hot path stores into them (no page fault while stamping); `len` are used.
    records: Vec<StageRecord>,
    len: usize,
    dropped: u64,
}

impl StageTrace {
    /// The trace of `process` when [`STAGE_TRACE_ENV`] names a directory, else `None`.
    pub fn from_env(process: &str) -> Option<StageTrace> {
        let dir = std::env::var_os(STAGE_TRACE_ENV).filter(|d| !d.is_empty())?;
        Some(StageTrace::new(
            &Path::new(&dir).join(format!("{process}.stages.csv")),
        ))
    }

    /// A trace to be written to `path`.
    pub fn new(path: &Path) -> StageTrace {
        let mut records = Vec::with_capacity(CAPACITY);
        // Every element written (not zeroed memory the kernel maps on first touch).
        records.resize(CAPACITY, StageRecord::default());
        StageTrace {
            path: path.to_path_buf(),
            records,
            len: 0,
            dropped: 0,
        }
    }

    /// Stores one record (no allocation: past [`CAPACITY`] it is counted as dropped).
    pub fn record(&mut self, r: StageRecord) {
        match self.records.get_mut(self.len) {
            Some(slot) => {
                *slot = r;
                self.len += 1;
            }
            None => self.dropped += 1,
        }
    }

    /// The records stored.
    pub fn records(&self) -> &[StageRecord] {
        &self.records[..self.len]
    }

    /// Records that did not fit.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Writes the trace as CSV ([`CSV_HEADER`]) to its file (the directory is created);
    /// returns the file.
    pub fn write(&self) -> std::io::Result<&Path> {
        if let Some(dir) = self.path.parent() {
            std::fs::create_dir_all(dir)?;
        }
        let mut out = std::io::BufWriter::new(std::fs::File::create(&self.path)?);
        writeln!(out, "{CSV_HEADER}")?;
        for r in self.records() {
            writeln!(
                out,
                "{},{},{},{},{},{}",
                r.input_stamp_ns, r.wake_ns, r.taken_ns, r.computed_ns, r.sent_ns, r.notified_ns
            )?;
        }
        out.flush()?;
        Ok(&self.path)
    }
}

/// Writes `trace`, if there is one, and logs where it went (info) or why it could not be
/// written (warn). For the end of a process, outside its loop.
pub fn write_logged(trace: Option<&StageTrace>) {
    let Some(t) = trace else { return };
    match t.write() {
        Ok(path) => tracing::info!(
            path = %path.display(),
            records = t.records().len(),
            dropped = t.dropped(),
            "stage trace written"
        ),
        Err(e) => tracing::warn!(path = %t.path.display(), %e, "stage trace not written"),
    }
}

/// The input an output is computed from, as [`publish_staged`] records it: its publish
/// stamp, when its wake's handler began and when it was taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Input {
    /// The input sample's `header.stamp_ns`.
    pub stamp_ns: u64,
    /// When the wake's handler began ([`stamp_if`]: 0 without a trace).
    pub wake_ns: u64,
    /// When the sample was taken.
    pub taken_ns: u64,
}

/// Publishes `sample` on `out` in [`Publisher::publish`]'s two steps (send, then notify)
/// and, with a trace, records the stages of `input` (called right after the computation:
/// that is the `computed` stamp). The result is `publish`'s.
pub fn publish_staged<T: Topic>(
    out: &Publisher<T>,
    sample: &T,
    trace: &mut Option<StageTrace>,
    input: Input,
) -> Result<usize, IpcError> {
    let computed_ns = stamp_if(trace);
    let sent = out.send_with(|s| *s = *sample);
    let sent_ns = stamp_if(trace);
    let published = sent.and_then(|n| out.notify().map(|()| n));
    if let Some(t) = trace {
        t.record(StageRecord {
            input_stamp_ns: input.stamp_ns,
            wake_ns: input.wake_ns,
            taken_ns: input.taken_ns,
            computed_ns,
            sent_ns,
            notified_ns: agv_ipc::clock::monotonic_ns(),
        });
    }
    published
}

/// `monotonic_ns()` when a trace is on, else 0 (no clock read).
pub fn stamp_if(trace: &Option<StageTrace>) -> u64 {
    if trace.is_some() {
        agv_ipc::clock::monotonic_ns()
    } else {
        0
    }
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn records_are_written_as_csv_and_a_full_trace_counts_the_rest() {
        let dir = agv_testkit::temp_dir("stage-trace");
        let path = dir.join("sub").join("x.stages.csv");
        let mut t = StageTrace::new(&path);
        let r = StageRecord {
            input_stamp_ns: 1,
            wake_ns: 2,
            taken_ns: 3,
            computed_ns: 4,
            sent_ns: 5,
            notified_ns: 6,
        };
        t.record(r);
        assert_eq!(t.write().unwrap(), path);
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(text, format!("{CSV_HEADER}\n1,2,3,4,5,6\n"));
        for _ in 0..CAPACITY {
            t.record(r);
        }
        assert_eq!(t.records().len(), CAPACITY);
        assert_eq!(t.dropped(), 1);
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn publish_staged_delivers_the_sample_and_records_its_stages_in_order() {
        use agv_ipc::Bus;
        use agv_ipc_types::WheelOdometry;
        let domain = format!("stages{}", std::process::id());
        let bus = Bus::open_in("stages-test", Some(&domain)).unwrap();
        let out = bus.publisher::<WheelOdometry>().unwrap();
        let sub = bus.subscriber::<WheelOdometry>().unwrap();
        let input = Input {
            stamp_ns: 1,
            wake_ns: 2,
            taken_ns: 3,
        };
        let sample = WheelOdometry {
            sync_counter: 9,
            ..WheelOdometry::default()
        };
        // Without a trace: published, nothing recorded (there is nothing to record into).
        assert_eq!(publish_staged(&out, &sample, &mut None, input).unwrap(), 1);
        let mut trace = Some(StageTrace::new(Path::new("unused")));
        assert_eq!(publish_staged(&out, &sample, &mut trace, input).unwrap(), 1);
        for _ in 0..2 {
            assert_eq!(sub.try_recv().unwrap().map(|s| s.sync_counter), Some(9));
        }
        let t = trace.unwrap();
        let [r] = t.records() else {
            panic!("one record: {:?}", t.records())
        };
        assert_eq!((r.input_stamp_ns, r.wake_ns, r.taken_ns), (1, 2, 3));
        assert!(r.taken_ns < r.computed_ns, "{r:?}");
        assert!(
            r.computed_ns <= r.sent_ns && r.sent_ns <= r.notified_ns,
            "{r:?}"
        );
        drop((out, sub, bus));
        let _ = agv_ipc::cleanup_domain(Some(&domain));
    }

    #[test]
    fn without_a_trace_nothing_is_stamped() {
        assert_eq!(stamp_if(&None), 0);
        let t = Some(StageTrace::new(Path::new("unused")));
        assert!(stamp_if(&t) > 0);
    }
}
