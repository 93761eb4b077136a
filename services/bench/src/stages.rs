//! `agv bench stages DIR`: where the time of a hop into a process goes, from the stage
//! traces the processes wrote (`AGV_STAGE_TRACE=DIR`, [`agv_runtime::stages`]).
//!
//! Per process, the percentiles of each stage of its hot path:
//!
//! | stage | from | to |
//! |---|---|---|
//! | `wake` | the input published (its `stamp_ns`) | the process's handler called |
//! | `take` | handler called | sample out of the queue (other queues drained first) |
//! | `compute` | sample taken | the node's computation returned |
//! | `send` | computed | output loaned, stamped, sent |
//! | `notify` | sent | the output's subscribers notified |
//! | `hop` | the input published | the output sent (the hop of `agv bench loop`, ending at the output's stamp) |
//!
//! A record whose input was published after its wake began (a second sample drained in
//! the wake of a first, a newer pose taken later in the same wake) has no wake of its own:
//! it is counted as `late` and left out.
//!
//! `wake` is the hop's part that is not the process's own: the publisher's notify after its
//! stamp, the kernel's wake-up of the sleeping process, the scheduler, the WaitSet.

use std::fmt;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::stats::{Percentiles, percentiles};

/// The stages of a trace, in the order of [`StageReport::stages`].
pub const STAGES: [&str; 6] = ["wake", "take", "compute", "send", "notify", "hop"];

/// A trace file that could not be read.
#[derive(Debug)]
pub struct StagesError {
    /// The file.
    pub path: PathBuf,
    /// The 1-based line (0: the file as a whole).
    pub line: usize,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for StagesError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.line == 0 {
            write!(f, "{}: {}", self.path.display(), self.message)
        } else {
            write!(f, "{}:{}: {}", self.path.display(), self.line, self.message)
        }
    }
}

impl std::error::Error for StagesError {}

/// One process's stage percentiles.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StageReport {
    /// The process (the file's name before `.stages.csv`).
    pub process: String,
    /// Records used.
    pub records: u64,
    /// Records skipped: the first `skip_s` of the trace (start-up), and any whose stamps
    /// after the wake are not in order.
    pub skipped: u64,
    /// Records left out because their input was published after the wake began: a second
    /// sample drained in the wake of a first, a newer pose the controller took after it
    /// took the path and the fields. They have no wake of their own.
    pub late: u64,
    /// (stage, percentiles), in the order of [`STAGES`].
    pub stages: Vec<(String, Percentiles)>,
}

/// Reads every `*.stages.csv` of `dir` (sorted by name), skipping each trace's first
/// `skip_s` seconds (the start-up, before the vehicle drives).
pub fn analyse_dir(dir: &Path, skip_s: f64) -> Result<Vec<StageReport>, StagesError> {
    let whole = |message: String| StagesError {
        path: dir.to_path_buf(),
        line: 0,
        message,
    };
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| whole(format!("cannot read the directory: {e}")))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.to_string_lossy().ends_with(".stages.csv"))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(whole(
            "no *.stages.csv: run the set with AGV_STAGE_TRACE=DIR and stop it".into(),
        ));
    }
    files
        .iter()
        .map(|p| {
            let text = std::fs::read_to_string(p).map_err(|e| StagesError {
                path: p.clone(),
                line: 0,
                message: format!("cannot read: {e}"),
            })?;
            let name = p.file_name().map_or(String::new(), |n| {
                n.to_string_lossy()
                    .trim_end_matches(".stages.csv")
                    .to_string()
            });
            analyse(&name, &text, skip_s).map_err(|(line, message)| StagesError {
                path: p.clone(),
                line,
                message,
            })
        })
        .collect()
}

/// The report of one trace's CSV text (`process` names it); an error is (line, message).
pub fn analyse(process: &str, text: &str, skip_s: f64) -> Result<StageReport, (usize, String)> {
    let mut lines = text.lines().enumerate();
    match lines.next() {
        Some((_, h)) if h.trim() == agv_runtime::stages::CSV_HEADER => {}
        Some((_, h)) => return Err((1, format!("not a stage trace header: {h:?}"))),
        None => return Err((1, "empty file".into())),
    }
    let mut rows: Vec<[u64; 6]> = Vec::new();
    for (i, l) in lines {
        if l.trim().is_empty() {
            continue;
        }
        let mut row = [0u64; 6];
        let mut fields = l.split(',');
        for (k, slot) in row.iter_mut().enumerate() {
            let f = fields
                .next()
                .ok_or_else(|| (i + 1, format!("{} fields, 6 expected", k)))?;
            *slot = f
                .trim()
                .parse()
                .map_err(|e| (i + 1, format!("field {} {f:?}: {e}", k + 1)))?;
        }
        if fields.next().is_some() {
            return Err((i + 1, "more than 6 fields".into()));
        }
        rows.push(row);
    }
    let start = rows.first().map_or(0, |r| r[1]);
    let from = start.saturating_add((skip_s.max(0.0) * 1e9) as u64);
    let (mut skipped, mut late) = (0, 0);
    let mut cols: Vec<Vec<u64>> = vec![Vec::with_capacity(rows.len()); STAGES.len()];
    for r in &rows {
        let ordered = r[1..].windows(2).all(|w| w[0] <= w[1]);
        if r[1] < from || !ordered {
            skipped += 1;
            continue;
        }
        if r[0] > r[1] {
            late += 1;
            continue;
        }
        for (k, col) in cols.iter_mut().take(5).enumerate() {
            col.push(r[k + 1] - r[k]);
        }
        cols[5].push(r[4] - r[0]);
    }
    Ok(StageReport {
        process: process.to_string(),
        records: cols[0].len() as u64,
        skipped,
        late,
        stages: STAGES
            .iter()
            .zip(&cols)
            .map(|(s, c)| (s.to_string(), percentiles(c)))
            .collect(),
    })
}

/// The reports as a table, µs.
pub fn format(reports: &[StageReport]) -> String {
    let mut s = String::new();
    for r in reports {
        s.push_str(&format!(
            "{} ({} records, {} skipped, {} late), us:\n{:<8} {:>9} {:>9} {:>9} {:>9} {:>9}\n",
            r.process, r.records, r.skipped, r.late, "stage", "p50", "p90", "p99", "p99.9", "max"
        ));
        for (name, p) in &r.stages {
            let us = |ns: u64| ns as f64 / 1e3;
            s.push_str(&format!(
                "{:<8} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1}\n",
                name,
                us(p.p50_ns),
                us(p.p90_ns),
                us(p.p99_ns),
                us(p.p999_ns),
                us(p.max_ns)
            ));
        }
    }
    s
}

#[cfg(test)]
mod test {
    use super::*;
    use agv_runtime::stages::CSV_HEADER;

    #[test]
    fn stages_are_the_differences_of_the_stamps() {
        // Two records 1 s apart; skipping 0.5 s drops the first.
        let text = format!(
            "{CSV_HEADER}\n0,10,13,20,24,31\n1000000000,1000000100,1000000101,1000000102,1000000104,1000000108\n"
        );
        let all = analyse("estimator", &text, 0.0).unwrap();
        assert_eq!((all.records, all.skipped), (2, 0));
        let wake = &all.stages[0].1;
        assert_eq!((wake.samples, wake.max_ns), (2, 100));
        let late = analyse("estimator", &text, 0.5).unwrap();
        assert_eq!((late.records, late.skipped), (1, 1));
        let got: Vec<u64> = late.stages.iter().map(|(_, p)| p.max_ns).collect();
        assert_eq!(got, [100, 1, 1, 2, 4, 104]);
        assert!(format(&[late]).contains("estimator (1 records, 1 skipped, 0 late)"));
    }

    #[test]
    fn a_bad_line_is_named_a_late_input_is_counted_and_disorder_skipped() {
        let e = analyse("x", "input,wake\n", 0.0).unwrap_err();
        assert_eq!(e.0, 1);
        let e = analyse(
            "x",
            &format!("{CSV_HEADER}\n1,2,3,4,5,6\n1,2,x,4,5,6\n"),
            0.0,
        )
        .unwrap_err();
        assert_eq!(e.0, 3);
        assert!(e.1.contains("field 3"), "{}", e.1);
        let e = analyse("x", &format!("{CSV_HEADER}\n1,2,3\n"), 0.0).unwrap_err();
        assert!(e.1.contains("3 fields"), "{}", e.1);
        // Published after the wake began (9 > 2): late; stamps after the wake out of order
        // (5 > 4): skipped.
        let text = format!("{CSV_HEADER}\n1,2,3,4,5,6\n9,2,3,4,5,6\n1,2,5,4,5,6\n");
        let r = analyse("x", &text, 0.0).unwrap();
        assert_eq!((r.records, r.skipped, r.late), (1, 1, 1));
    }
}
