//! Converter from the UTIAS MRCLAM dataset (Leung et al. 2011) to the [replay log
//! format](mod@crate::replay).
//!
//! Input: the text of one robot's `RobotN_Odometry.dat` (time, v, omega: commanded
//! velocities), `RobotN_Measurement.dat` (time, barcode, range, bearing: camera detections),
//! `RobotN_Groundtruth.dat` (time, x, y, theta: Vicon) and `Barcodes.dat` (subject ->
//! barcode). Subjects 1-5 are the robots, 6 and above the landmarks
//! ([`FIRST_LANDMARK_SUBJECT`]): detections of robots and of barcodes not in the table are
//! dropped (counted). Lines starting with `#` are headers.
//!
//! Output: `init` = the first ground-truth pose, then `odom`, `obs` and `truth` records
//! merged in time order (at equal times: odom, obs, truth). Times are relative to the
//! earliest record of the three files (written with millisecond precision, as recorded). With
//! identities an `obs` carries the landmark's *subject* number as its ID; without, no ID.
//! Pure: file contents in, text out.

use core::fmt;

/// The smallest subject number of a landmark in MRCLAM (1-5 are the robots).
pub const FIRST_LANDMARK_SUBJECT: u32 = 6;

/// The four files of one robot, as text.
#[derive(Debug, Clone, Copy)]
pub struct MrclamFiles<'a> {
    /// `RobotN_Odometry.dat`.
    pub odometry: &'a str,
    /// `RobotN_Measurement.dat`.
    pub measurement: &'a str,
    /// `RobotN_Groundtruth.dat`.
    pub groundtruth: &'a str,
    /// `Barcodes.dat`.
    pub barcodes: &'a str,
}

/// Options of [`to_log`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ConvertOptions {
    /// Write the landmark subject as the observation's ID.
    pub identities: bool,
    /// Keep only the records within this many seconds of the start.
    pub max_duration_s: Option<f64>,
}

/// A converted log and what went into it.
#[derive(Debug, Clone, PartialEq)]
pub struct Converted {
    /// The log text.
    pub log: String,
    /// Absolute time of the log's t = 0, s.
    pub t0: f64,
    /// `odom` records written.
    pub odometry: usize,
    /// `obs` records written.
    pub observations: usize,
    /// `truth` records written.
    pub truth: usize,
    /// Detections of robots, dropped.
    pub robot_detections: usize,
    /// Detections of barcodes not in `Barcodes.dat`, dropped.
    pub unknown_barcodes: usize,
}

/// Which input file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MrclamFile {
    /// `RobotN_Odometry.dat`.
    Odometry,
    /// `RobotN_Measurement.dat`.
    Measurement,
    /// `RobotN_Groundtruth.dat`.
    Groundtruth,
    /// `Barcodes.dat`.
    Barcodes,
    /// `Landmark_Groundtruth.dat`.
    Landmarks,
}

impl fmt::Display for MrclamFile {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            MrclamFile::Odometry => "odometry",
            MrclamFile::Measurement => "measurement",
            MrclamFile::Groundtruth => "ground truth",
            MrclamFile::Barcodes => "barcodes",
            MrclamFile::Landmarks => "landmark ground truth",
        })
    }
}

/// Error of [`to_log`] and [`parse_landmarks`].
#[derive(Debug, Clone, PartialEq)]
pub enum MrclamError {
    /// A line has fewer columns than the file's format.
    MissingColumn {
        /// The file.
        file: MrclamFile,
        /// Line number, 1-based.
        line: usize,
        /// The column's name.
        column: &'static str,
    },
    /// A column is not a (finite) number.
    BadNumber {
        /// The file.
        file: MrclamFile,
        /// Line number, 1-based.
        line: usize,
        /// The column's name.
        column: &'static str,
        /// The token.
        token: String,
    },
    /// The ground truth has no records (no `init` pose).
    NoGroundTruth,
}

impl fmt::Display for MrclamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MrclamError::MissingColumn { file, line, column } => {
                write!(f, "MRCLAM {file} file, line {line}: missing {column}")
            }
            MrclamError::BadNumber {
                file,
                line,
                column,
                token,
            } => write!(
                f,
                "MRCLAM {file} file, line {line}: bad number '{token}' for {column}"
            ),
            MrclamError::NoGroundTruth => f.write_str("MRCLAM ground truth file has no records"),
        }
    }
}

impl std::error::Error for MrclamError {}

/// Rows of a whitespace-separated file (skipping `#` and blank lines), each with its line
/// number, parsed as `N` finite numbers named `columns`; extra columns are ignored.
fn rows<const N: usize>(
    text: &str,
    file: MrclamFile,
    columns: [&'static str; N],
) -> Result<Vec<(usize, [f64; N])>, MrclamError> {
    let mut out = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let content = raw.trim();
        if content.is_empty() || content.starts_with('#') {
            continue;
        }
        let mut tokens = content.split_whitespace();
        let mut row = [0.0; N];
        for (value, column) in row.iter_mut().zip(columns) {
            let token = tokens
                .next()
                .ok_or(MrclamError::MissingColumn { file, line, column })?;
            *value = token
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| MrclamError::BadNumber {
                    file,
                    line,
                    column,
                    token: token.chars().take(40).collect(),
                })?;
        }
        out.push((line, row));
    }
    Ok(out)
}

fn integer(v: f64) -> Option<u32> {
    (v >= 0.0 && v <= f64::from(u32::MAX) && v.fract() == 0.0).then_some(v as u32)
}

/// Converts one robot's files to a replay log; see the [module documentation](self).
pub fn to_log(files: &MrclamFiles<'_>, options: &ConvertOptions) -> Result<Converted, MrclamError> {
    use core::fmt::Write as _;

    let barcodes = rows(files.barcodes, MrclamFile::Barcodes, ["subject", "barcode"])?;
    let mut subject_of = Vec::new(); // (barcode, subject)
    for (line, [subject, barcode]) in barcodes {
        let (Some(s), Some(b)) = (integer(subject), integer(barcode)) else {
            return Err(MrclamError::BadNumber {
                file: MrclamFile::Barcodes,
                line,
                column: "subject/barcode",
                token: format!("{subject} {barcode}"),
            });
        };
        subject_of.push((b, s));
    }
    let mut odom = rows(files.odometry, MrclamFile::Odometry, ["time", "v", "omega"])?;
    let mut meas = rows(
        files.measurement,
        MrclamFile::Measurement,
        ["time", "barcode", "range", "bearing"],
    )?;
    let mut truth = rows(
        files.groundtruth,
        MrclamFile::Groundtruth,
        ["time", "x", "y", "theta"],
    )?;
    // The files are in time order; sort (stably) in case one is not.
    odom.sort_by(|a, b| a.1[0].total_cmp(&b.1[0]));
    meas.sort_by(|a, b| a.1[0].total_cmp(&b.1[0]));
    truth.sort_by(|a, b| a.1[0].total_cmp(&b.1[0]));
    let first_truth = truth.first().ok_or(MrclamError::NoGroundTruth)?.1;
    let t0 = [
        odom.first().map(|r| r.1[0]),
        meas.first().map(|r| r.1[0]),
        Some(first_truth[0]),
    ]
    .into_iter()
    .flatten()
    .fold(f64::INFINITY, f64::min);
    let keep = |t: f64| options.max_duration_s.is_none_or(|d| t - t0 <= d);

    let mut out = Converted {
        log: String::new(),
        t0,
        odometry: 0,
        observations: 0,
        truth: 0,
        robot_detections: 0,
        unknown_barcodes: 0,
    };
    let log = &mut out.log;
    // Writing to a String cannot fail.
    let _ = writeln!(
        log,
        "# UTIAS MRCLAM, converted by agv-estimator; t0 = {t0:.3} s"
    );
    let _ = writeln!(
        log,
        "# observations {} landmark identities",
        if options.identities {
            "with"
        } else {
            "without"
        }
    );
    let _ = writeln!(
        log,
        "init {} {} {}",
        first_truth[1], first_truth[2], first_truth[3]
    );
    let (mut i, mut j, mut k) = (0, 0, 0);
    loop {
        let to = odom.get(i).map_or(f64::INFINITY, |r| r.1[0]);
        let tm = meas.get(j).map_or(f64::INFINITY, |r| r.1[0]);
        let tt = truth.get(k).map_or(f64::INFINITY, |r| r.1[0]);
        let t = to.min(tm).min(tt);
        if !t.is_finite() || !keep(t) {
            break;
        }
        let rel = t - t0;
        if to == t {
            let [_, v, w] = odom[i].1;
            let _ = writeln!(log, "odom {rel:.3} {v} {w}");
            out.odometry += 1;
            i += 1;
        } else if tm == t {
            let [_, barcode, range, bearing] = meas[j].1;
            j += 1;
            let subject = integer(barcode)
                .and_then(|b| subject_of.iter().find(|(bc, _)| *bc == b).map(|(_, s)| *s));
            match subject {
                None => out.unknown_barcodes += 1,
                Some(s) if s < FIRST_LANDMARK_SUBJECT => out.robot_detections += 1,
                Some(s) => {
                    if options.identities {
                        let _ = writeln!(log, "obs {rel:.3} {range} {bearing} {s}");
                    } else {
                        let _ = writeln!(log, "obs {rel:.3} {range} {bearing}");
                    }
                    out.observations += 1;
                }
            }
        } else {
            let [_, x, y, th] = truth[k].1;
            let _ = writeln!(log, "truth {rel:.3} {x} {y} {th}");
            out.truth += 1;
            k += 1;
        }
    }
    Ok(out)
}

/// Parses `Landmark_Groundtruth.dat`: (subject, x, y) of each landmark.
pub fn parse_landmarks(text: &str) -> Result<Vec<(u32, f64, f64)>, MrclamError> {
    rows(text, MrclamFile::Landmarks, ["subject", "x", "y"])?
        .into_iter()
        .map(|(line, [s, x, y])| match integer(s) {
            Some(s) => Ok((s, x, y)),
            None => Err(MrclamError::BadNumber {
                file: MrclamFile::Landmarks,
                line,
                column: "subject",
                token: s.to_string(),
            }),
        })
        .collect()
}

#[cfg(test)]
mod test {
    use super::*;

    const BARCODES: &str = "# header\n  1 5\n  6 63\n";

    #[test]
    fn converts_and_merges_in_time_order() {
        let files = MrclamFiles {
            odometry: "# h\n100.000 0.1 0.0\n100.020 0.1 0.1\n",
            measurement: "# h\n100.010 63 2.5 0.1\n100.010 5 1.0 0.0\n100.015 99 1.0 0.0\n",
            groundtruth: "# h\n99.990 1.0 2.0 0.5\n100.020 1.001 2.0 0.5\n",
            barcodes: BARCODES,
        };
        let c = to_log(
            &files,
            &ConvertOptions {
                identities: true,
                max_duration_s: None,
            },
        )
        .expect("converts");
        let body: Vec<&str> = c.log.lines().filter(|l| !l.starts_with('#')).collect();
        assert_eq!(
            body,
            [
                "init 1 2 0.5",
                "truth 0.000 1 2 0.5",
                "odom 0.010 0.1 0",
                "obs 0.020 2.5 0.1 6",
                "odom 0.030 0.1 0.1",
                "truth 0.030 1.001 2 0.5",
            ]
        );
        assert_eq!(
            (c.robot_detections, c.unknown_barcodes, c.observations),
            (1, 1, 1)
        );
        let c = to_log(
            &files,
            &ConvertOptions {
                identities: false,
                max_duration_s: Some(0.025),
            },
        )
        .expect("converts");
        assert!(c.log.contains("obs 0.020 2.5 0.1\n"));
        assert!(!c.log.contains("odom 0.030"));
        // The output replays.
        crate::replay::parse_log(&c.log).expect("parses");
    }

    #[test]
    fn errors_name_file_line_and_column() {
        let files = MrclamFiles {
            odometry: "# h\n100.0 0.1\n",
            measurement: "",
            groundtruth: "1 2 3 4\n",
            barcodes: BARCODES,
        };
        let e = to_log(&files, &ConvertOptions::default()).unwrap_err();
        assert_eq!(e.to_string(), "MRCLAM odometry file, line 2: missing omega");
        let files = MrclamFiles {
            odometry: "",
            measurement: "1 x 2 3\n",
            groundtruth: "1 2 3 4\n",
            barcodes: BARCODES,
        };
        let e = to_log(&files, &ConvertOptions::default()).unwrap_err();
        assert_eq!(
            e.to_string(),
            "MRCLAM measurement file, line 1: bad number 'x' for barcode"
        );
        let files = MrclamFiles {
            odometry: "",
            measurement: "",
            groundtruth: "",
            barcodes: BARCODES,
        };
        assert_eq!(
            to_log(&files, &ConvertOptions::default()),
            Err(MrclamError::NoGroundTruth)
        );
    }
}
