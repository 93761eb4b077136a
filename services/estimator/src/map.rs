//! The landmark map file: what the estimator saves on a clean stop and loads to localise on
//! (`estimator.mode = "localize"`) or to start mapping from (`"slam"` with
//! `estimator.map_file`), and what `agv replay ekf --landmark-map` reads.
//!
//! # Format, version 1
//! Text, one record per line, whitespace-separated; `#` starts a comment (whole line or
//! trailing); blank lines are ignored. The first record is the version header, then one
//! `landmark` record per landmark, in the world frame (REP-103, m, m^2):
//!
//! ```text
//! agv-landmark-map 1
//! # landmark TAG X Y VAR_XX VAR_XY VAR_YY
//! landmark - 3.0125 -1.25 4.1e-5 -2.0e-6 3.9e-5
//! landmark 17 0.5 2.0 1e-4 0 1e-4
//! ```
//!
//! `TAG` is the sensor's identity of the landmark (a barcode's subject, a reflector number:
//! observations carrying it associate by it), `-` when the sensor gives none (laser spikes:
//! associated by gating). `VAR_XX VAR_XY VAR_YY` is the covariance of (x, y): finite, each
//! variance >= 0, `VAR_XX VAR_YY >= VAR_XY^2`. A tag appears at most once. A file with a
//! version this build does not know is refused (a later format is not misread).
//!
//! # The MRCLAM layout
//! A file whose first record is not the header is read in the layout of UTIAS MRCLAM's
//! `Landmark_Groundtruth.dat`: `ID X Y [X_STD Y_STD]` per line (standard deviations, m;
//! absent: 0), the ID being the landmark's *subject* number, which is the tag (the MRCLAM
//! converter, [`crate::mrclam`], writes an observation's barcode as its subject through
//! `Barcodes.dat`, so identities match).
//!
//! Pure: text in, landmarks out, and back ([`write_map`]).

use core::fmt;
use core::fmt::Write as _;

use crate::ekf::LandmarkView;

/// The version of the format this build writes and reads.
pub const MAP_VERSION: u32 = 1;
/// The header's first token.
pub const MAP_HEADER: &str = "agv-landmark-map";

/// One landmark of a map file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapLandmark {
    /// The sensor's identity, if known.
    pub tag: Option<u32>,
    /// World x, m.
    pub x: f64,
    /// World y, m.
    pub y: f64,
    /// Covariance of (x, y): `[var_xx, var_xy, var_yy]`, m^2.
    pub covariance: [f64; 3],
}

impl MapLandmark {
    /// What is wrong with it, if anything: a non-finite value, a negative variance, a
    /// covariance that is not positive semi-definite.
    pub fn check(&self) -> Result<(), MapErrorKind> {
        let [a, b, d] = self.covariance;
        if ![self.x, self.y, a, b, d].iter().all(|v| v.is_finite()) {
            return Err(MapErrorKind::NotFinite);
        }
        // A tolerance for the rounding of a written file.
        if a < 0.0 || d < 0.0 || a * d - b * b < -1e-12 * (a * d).max(1e-24) {
            return Err(MapErrorKind::NotACovariance);
        }
        Ok(())
    }
}

/// What is wrong with a map file.
#[derive(Debug, Clone, PartialEq)]
pub enum MapErrorKind {
    /// The header names a version this build does not read.
    UnsupportedVersion {
        /// The version token.
        token: String,
    },
    /// The first token of a record of a versioned file is not `landmark`.
    UnknownRecord {
        /// The token.
        token: String,
    },
    /// The line ends before a field.
    Missing {
        /// The field.
        field: &'static str,
    },
    /// A field is not a number (or the tag not an integer or `-`).
    BadNumber {
        /// The field.
        field: &'static str,
        /// The token.
        token: String,
    },
    /// A token after the last field.
    Extra {
        /// The token.
        token: String,
    },
    /// A value is NaN or infinite.
    NotFinite,
    /// The covariance is not symmetric positive semi-definite.
    NotACovariance,
    /// A tag appears a second time.
    DuplicateTag {
        /// The tag.
        tag: u32,
    },
}

impl fmt::Display for MapErrorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MapErrorKind::UnsupportedVersion { token } => write!(
                f,
                "unsupported map version '{token}' (this build reads {MAP_VERSION})"
            ),
            MapErrorKind::UnknownRecord { token } => {
                write!(f, "unknown record '{token}' (expected landmark)")
            }
            MapErrorKind::Missing { field } => write!(f, "missing {field}"),
            MapErrorKind::BadNumber { field, token } => {
                write!(f, "bad value '{token}' for {field}")
            }
            MapErrorKind::Extra { token } => write!(f, "unexpected '{token}' after the last field"),
            MapErrorKind::NotFinite => f.write_str("a value is not finite"),
            MapErrorKind::NotACovariance => f.write_str(
                "the covariance is not positive semi-definite (variances >= 0, VAR_XX VAR_YY >= VAR_XY^2)",
            ),
            MapErrorKind::DuplicateTag { tag } => write!(f, "tag {tag} appears twice"),
        }
    }
}

/// Error of [`parse_map`]: the line (1-based) and what is wrong with it.
#[derive(Debug, Clone, PartialEq)]
pub struct MapError {
    /// Line number, 1-based.
    pub line: usize,
    /// What is wrong.
    pub kind: MapErrorKind,
}

impl fmt::Display for MapError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "line {}: {}", self.line, self.kind)
    }
}

impl std::error::Error for MapError {}

fn short(token: &str) -> String {
    token.chars().take(40).collect()
}

fn number(token: Option<&str>, field: &'static str) -> Result<f64, MapErrorKind> {
    let token = token.ok_or(MapErrorKind::Missing { field })?;
    let v: f64 = token.parse().map_err(|_| MapErrorKind::BadNumber {
        field,
        token: short(token),
    })?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(MapErrorKind::NotFinite)
    }
}

fn tag(token: Option<&str>, field: &'static str) -> Result<Option<u32>, MapErrorKind> {
    match token {
        None => Err(MapErrorKind::Missing { field }),
        Some("-") => Ok(None),
        Some(t) => t.parse().map(Some).map_err(|_| MapErrorKind::BadNumber {
            field,
            token: short(t),
        }),
    }
}

/// Parses a map file in either layout (see the [module documentation](self)). Never
/// panics; the first bad line is the error.
pub fn parse_map(text: &str) -> Result<Vec<MapLandmark>, MapError> {
    let mut out: Vec<MapLandmark> = Vec::new();
    // None: layout not known yet; Some(true): versioned; Some(false): MRCLAM.
    let mut versioned: Option<bool> = None;
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let err = |kind| MapError { line, kind };
        let content = raw.split('#').next().unwrap_or("");
        let mut tokens = content.split_whitespace();
        let Some(first) = tokens.next() else {
            continue;
        };
        let landmark = match versioned {
            None if first == MAP_HEADER => {
                match tokens.next() {
                    Some(v) if v.parse::<u32>() == Ok(MAP_VERSION) => {}
                    Some(v) => {
                        return Err(err(MapErrorKind::UnsupportedVersion { token: short(v) }));
                    }
                    None => return Err(err(MapErrorKind::Missing { field: "VERSION" })),
                }
                if let Some(t) = tokens.next() {
                    return Err(err(MapErrorKind::Extra { token: short(t) }));
                }
                versioned = Some(true);
                continue;
            }
            Some(true) => {
                if first != "landmark" {
                    return Err(err(MapErrorKind::UnknownRecord {
                        token: short(first),
                    }));
                }
                let tag = tag(tokens.next(), "TAG").map_err(err)?;
                let x = number(tokens.next(), "X").map_err(err)?;
                let y = number(tokens.next(), "Y").map_err(err)?;
                let a = number(tokens.next(), "VAR_XX").map_err(err)?;
                let b = number(tokens.next(), "VAR_XY").map_err(err)?;
                let d = number(tokens.next(), "VAR_YY").map_err(err)?;
                MapLandmark {
                    tag,
                    x,
                    y,
                    covariance: [a, b, d],
                }
            }
            None | Some(false) => {
                versioned = Some(false);
                let tag = tag(Some(first), "ID").map_err(err)?;
                let x = number(tokens.next(), "X").map_err(err)?;
                let y = number(tokens.next(), "Y").map_err(err)?;
                let (sx, sy) = match tokens.next() {
                    None => (0.0, 0.0),
                    Some(t) => (
                        number(Some(t), "X_STD").map_err(err)?,
                        number(tokens.next(), "Y_STD").map_err(err)?,
                    ),
                };
                MapLandmark {
                    tag,
                    x,
                    y,
                    covariance: [sx * sx, 0.0, sy * sy],
                }
            }
        };
        if let Some(t) = tokens.next() {
            return Err(err(MapErrorKind::Extra { token: short(t) }));
        }
        landmark.check().map_err(err)?;
        if let Some(t) = landmark.tag
            && out.iter().any(|l| l.tag == Some(t))
        {
            return Err(err(MapErrorKind::DuplicateTag { tag: t }));
        }
        out.push(landmark);
    }
    Ok(out)
}

/// Why a map file cannot be loaded ([`read_map_file`]).
#[derive(Debug)]
pub enum MapFileError {
    /// The file cannot be read.
    Read(std::io::Error),
    /// Its text is not a map ([`parse_map`]: the line and what is wrong).
    Parse(MapError),
}

impl fmt::Display for MapFileError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MapFileError::Read(e) => write!(f, "cannot read: {e}"),
            MapFileError::Parse(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for MapFileError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            MapFileError::Read(e) => Some(e),
            MapFileError::Parse(e) => Some(e),
        }
    }
}

/// Reads and parses the map file at `path` (either layout, see the [module docs](self)).
pub fn read_map_file(path: &std::path::Path) -> Result<Vec<MapLandmark>, MapFileError> {
    let text = std::fs::read_to_string(path).map_err(MapFileError::Read)?;
    parse_map(&text).map_err(MapFileError::Parse)
}

/// The map file (version [`MAP_VERSION`]) of `landmarks`, with `comment` as a first
/// comment line (may be empty). Numbers are written so that they read back exactly.
pub fn write_map(landmarks: &[MapLandmark], comment: &str) -> String {
    let mut s = String::with_capacity(64 + 96 * landmarks.len());
    // Writing to a String cannot fail.
    for c in comment.lines() {
        let _ = writeln!(s, "# {c}");
    }
    let _ = writeln!(s, "{MAP_HEADER} {MAP_VERSION}");
    let _ = writeln!(
        s,
        "# landmark TAG X Y VAR_XX VAR_XY VAR_YY (m, m^2; TAG - = none)"
    );
    for l in landmarks {
        let [a, b, d] = l.covariance;
        let _ = match l.tag {
            Some(t) => writeln!(s, "landmark {t} {:?} {:?} {a:?} {b:?} {d:?}", l.x, l.y),
            None => writeln!(s, "landmark - {:?} {:?} {a:?} {b:?} {d:?}", l.x, l.y),
        };
    }
    s
}

/// The confirmed landmarks of a filter's map (tentative ones are left out: unconfirmed
/// sightings are as likely clutter as landmarks).
pub fn confirmed(landmarks: impl Iterator<Item = LandmarkView>) -> Vec<MapLandmark> {
    landmarks
        .filter(|l| l.confirmed)
        .map(|l| MapLandmark {
            tag: l.tag,
            x: l.x,
            y: l.y,
            covariance: [
                l.covariance[(0, 0)],
                0.5 * (l.covariance[(0, 1)] + l.covariance[(1, 0)]),
                l.covariance[(1, 1)],
            ],
        })
        .collect()
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn a_written_map_reads_back_exactly() {
        let map = [
            MapLandmark {
                tag: None,
                x: 3.0125,
                y: -1.0 / 3.0,
                covariance: [4.1e-5, -2.0e-6, 3.9e-5],
            },
            MapLandmark {
                tag: Some(17),
                x: 0.5,
                y: 2.0,
                covariance: [0.0, 0.0, 0.0],
            },
        ];
        let text = write_map(&map, "from a test\nsecond line");
        assert!(text.starts_with("# from a test\n# second line\nagv-landmark-map 1\n"));
        assert_eq!(parse_map(&text), Ok(map.to_vec()));
        assert_eq!(parse_map(&write_map(&[], "")), Ok(vec![]));
    }

    #[test]
    fn the_mrclam_layout_is_read() {
        let text = "# Subject #  x [m]  y [m]  x std-dev [m]  y std-dev [m]\n\
                    6\t1.88032539\t-5.57229508\t0.00001974\t0.00004188\r\n\
                    7 -1.5 2.5\n";
        let map = parse_map(text).expect("parses");
        assert_eq!(map.len(), 2);
        assert_eq!(map[0].tag, Some(6));
        assert_eq!(map[0].x, 1.88032539);
        assert_eq!(map[0].covariance[0], 0.00001974 * 0.00001974);
        assert_eq!(map[1].covariance, [0.0; 3]);
        // The real file.
        let real = include_str!("../../../tests/data/mrclam7/Landmark_Groundtruth.dat");
        let map = parse_map(real).expect("the dataset's file parses");
        assert_eq!(map.len(), 15);
        assert_eq!(map.iter().map(|l| l.tag).min(), Some(Some(6)));
    }

    #[test]
    fn errors_name_the_line_and_the_field() {
        let e = |text: &str| parse_map(text).unwrap_err().to_string();
        assert_eq!(
            e("agv-landmark-map 2\n"),
            "line 1: unsupported map version '2' (this build reads 1)"
        );
        assert_eq!(
            e("agv-landmark-map 1\n\nlandmark - 1 2 0 0\n"),
            "line 3: missing VAR_YY"
        );
        assert_eq!(
            e("agv-landmark-map 1\npole - 1 2 0 0 0\n"),
            "line 2: unknown record 'pole' (expected landmark)"
        );
        assert_eq!(
            e("agv-landmark-map 1\nlandmark x 1 2 0 0 0\n"),
            "line 2: bad value 'x' for TAG"
        );
        assert!(e("agv-landmark-map 1\nlandmark - 1 2 1 2 1\n").contains("semi-definite"));
        assert!(e("agv-landmark-map 1\nlandmark - 1 2 -1 0 1\n").contains("semi-definite"));
        assert_eq!(
            e("agv-landmark-map 1\nlandmark 3 1 2 0 0 0\nlandmark 3 1 2 0 0 0\n"),
            "line 3: tag 3 appears twice"
        );
        assert_eq!(
            e("agv-landmark-map 1\nlandmark - 1 2 0 0 0 9\n"),
            "line 2: unexpected '9' after the last field"
        );
        assert_eq!(e("6 1.0\n"), "line 1: missing Y");
        assert_eq!(e("6 1.0 2.0 0.1\n"), "line 1: missing Y_STD");
        assert_eq!(e("6 1.0 inf\n"), "line 1: a value is not finite");
        // The header only counts first.
        assert_eq!(
            e("6 1 2\nagv-landmark-map 1\n"),
            "line 2: bad value 'agv-landmark-map' for ID"
        );
    }

    #[test]
    fn a_map_file_that_is_missing_or_malformed_says_which() {
        let missing = std::path::Path::new("/nonexistent/agv-map.txt");
        assert!(matches!(read_map_file(missing), Err(MapFileError::Read(_))));
        let dir = std::env::temp_dir().join(format!("agv-map-file-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("map.txt");
        std::fs::write(&f, "agv-landmark-map 1\nlandmark - 1 2 nope 0 1\n").unwrap();
        let e = read_map_file(&f).unwrap_err();
        assert!(matches!(e, MapFileError::Parse(_)), "{e}");
        assert!(e.to_string().contains('2'), "names the line: {e}");
        std::fs::write(&f, write_map(&[], "empty")).unwrap();
        assert_eq!(read_map_file(&f).unwrap(), vec![]);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
