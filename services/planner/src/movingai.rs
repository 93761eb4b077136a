//! MovingAI grid benchmarks (Sturtevant): `.map` and `.scen` parsers and a runner.
//!
//! Cells keep the benchmark's coordinates: [`Cell::col`] is x (the column), [`Cell::row`] is
//! y (the row of the file, origin top-left). The files' optimal lengths assume exactly this
//! crate's graph: 8-connected, cost 1 and sqrt(2), no corner cutting.

use core::fmt;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use serde::Serialize;

use crate::astar::AStar;
use crate::cost::CostMap;
use crate::dstar::DStarLite;
use crate::geometry::{Cell, GridGeometry};

/// A benchmark map: which cells are passable.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MovingAiMap {
    width: usize,
    height: usize,
    passable: Vec<bool>,
}

impl MovingAiMap {
    /// A map of `width` x `height` cells, all passable (`width * height` must be in
    /// 1 ..= [`GridGeometry::MAX_CELLS`]; otherwise `None`).
    pub fn open(width: usize, height: usize) -> Option<MovingAiMap> {
        let n = width.checked_mul(height)?;
        (n > 0 && n <= GridGeometry::MAX_CELLS).then(|| MovingAiMap {
            width,
            height,
            passable: vec![true; n],
        })
    }

    /// Columns.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Rows.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Whether `cell` is inside the map and passable.
    pub fn is_passable(&self, cell: Cell) -> bool {
        cell.col < self.width
            && cell.row < self.height
            && self.passable[cell.row * self.width + cell.col]
    }

    /// Makes `cell` passable or blocked; false (nothing changes) outside the map.
    pub fn set_passable(&mut self, cell: Cell, passable: bool) -> bool {
        if cell.col < self.width && cell.row < self.height {
            self.passable[cell.row * self.width + cell.col] = passable;
            true
        } else {
            false
        }
    }
}

impl CostMap for MovingAiMap {
    fn width(&self) -> usize {
        self.width
    }
    fn height(&self) -> usize {
        self.height
    }
    fn weight(&self, col: usize, row: usize) -> Option<f64> {
        self.is_passable(Cell { col, row }).then_some(1.0)
    }
}

/// Why a `.map` file was rejected. Lines count from 1.
#[derive(Debug, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub enum MapParseError {
    /// A header line is missing or is not the expected `type`, `height`, `width` or `map`.
    BadHeader {
        /// Line number.
        line: usize,
        /// What the line should be.
        expected: &'static str,
        /// The line (cut to 60 characters).
        found: String,
    },
    /// The size is zero or larger than [`GridGeometry::MAX_CELLS`].
    BadSize {
        /// Declared width.
        width: usize,
        /// Declared height.
        height: usize,
    },
    /// A map row has the wrong length.
    RowLength {
        /// Line number.
        line: usize,
        /// Characters in the row.
        len: usize,
        /// The declared width.
        width: usize,
    },
    /// A map row holds a character that is not `.`, `G`, `S`, `@`, `O`, `T` or `W`.
    BadTerrain {
        /// Line number.
        line: usize,
        /// Column (x) of the character, from 0.
        x: usize,
        /// The character.
        found: char,
    },
    /// Fewer map rows than the declared height.
    MissingRows {
        /// Rows found.
        found: usize,
        /// The declared height.
        height: usize,
    },
    /// More non-empty lines after the last map row.
    TrailingRows {
        /// Line number of the first extra row.
        line: usize,
    },
}

impl fmt::Display for MapParseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MapParseError::BadHeader {
                line,
                expected,
                found,
            } => write!(
                f,
                "MovingAI map, line {line}: expected {expected}, found {found:?}"
            ),
            MapParseError::BadSize { width, height } => write!(
                f,
                "MovingAI map: size {width} x {height} is empty or larger than {} cells",
                GridGeometry::MAX_CELLS
            ),
            MapParseError::RowLength { line, len, width } => write!(
                f,
                "MovingAI map, line {line}: row of {len} characters, the header says width {width}"
            ),
            MapParseError::BadTerrain { line, x, found } => write!(
                f,
                "MovingAI map, line {line}, x {x}: terrain {found:?} is none of . G S @ O T W"
            ),
            MapParseError::MissingRows { found, height } => write!(
                f,
                "MovingAI map: {found} rows, the header says height {height}"
            ),
            MapParseError::TrailingRows { line } => write!(
                f,
                "MovingAI map, line {line}: more rows than the header's height"
            ),
        }
    }
}

impl std::error::Error for MapParseError {}

fn cut(s: &str) -> String {
    s.chars().take(60).collect()
}

/// Parses a `.map` file: `type octile`, `height H`, `width W`, `map`, then H rows of W
/// characters (`.`, `G`, `S` passable; `@`, `O`, `T`, `W` blocked). CR LF line ends are
/// accepted.
pub fn parse_map(text: &str) -> Result<MovingAiMap, MapParseError> {
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l.trim_end()));
    let mut header = |expected: &'static str| -> Result<(usize, String), MapParseError> {
        match lines.next() {
            Some((n, l)) => Ok((n, l.to_owned())),
            None => Err(MapParseError::BadHeader {
                line: text.lines().count() + 1,
                expected,
                found: String::new(),
            }),
        }
    };
    let (n, l) = header("\"type octile\"")?;
    if l.split_whitespace().collect::<Vec<_>>() != ["type", "octile"] {
        return Err(MapParseError::BadHeader {
            line: n,
            expected: "\"type octile\"",
            found: cut(&l),
        });
    }
    let mut number = |key: &'static str, expected: &'static str| {
        let (n, l) = header(expected)?;
        let mut it = l.split_whitespace();
        match (it.next(), it.next().map(str::parse::<usize>), it.next()) {
            (Some(k), Some(Ok(v)), None) if k == key => Ok(v),
            _ => Err(MapParseError::BadHeader {
                line: n,
                expected,
                found: cut(&l),
            }),
        }
    };
    let height = number("height", "\"height H\"")?;
    let width = number("width", "\"width W\"")?;
    let (n, l) = header("\"map\"")?;
    if l.trim() != "map" {
        return Err(MapParseError::BadHeader {
            line: n,
            expected: "\"map\"",
            found: cut(&l),
        });
    }
    let mut map =
        MovingAiMap::open(width, height).ok_or(MapParseError::BadSize { width, height })?;
    let mut rows = 0;
    for (n, l) in lines {
        if rows == height {
            if l.trim().is_empty() {
                continue;
            }
            return Err(MapParseError::TrailingRows { line: n });
        }
        let len = l.chars().count();
        if len != width {
            return Err(MapParseError::RowLength {
                line: n,
                len,
                width,
            });
        }
        for (x, ch) in l.chars().enumerate() {
            let passable = match ch {
                '.' | 'G' | 'S' => true,
                '@' | 'O' | 'T' | 'W' => false,
                other => {
                    return Err(MapParseError::BadTerrain {
                        line: n,
                        x,
                        found: other,
                    });
                }
            };
            map.passable[rows * width + x] = passable;
        }
        rows += 1;
    }
    if rows < height {
        return Err(MapParseError::MissingRows {
            found: rows,
            height,
        });
    }
    Ok(map)
}

/// One benchmark problem of a `.scen` file.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Scenario {
    /// Line of the `.scen` file, from 1.
    pub line: usize,
    /// The bucket (optimal length / 4, by convention).
    pub bucket: u32,
    /// The map file it was made for.
    pub map: String,
    /// Width of that map.
    pub width: usize,
    /// Height of that map.
    pub height: usize,
    /// Start (x = col, y = row).
    pub start: Cell,
    /// Goal.
    pub goal: Cell,
    /// Optimal path length.
    pub optimal: f64,
}

/// Why a `.scen` file was rejected. Lines count from 1.
#[derive(Debug, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub enum ScenParseError {
    /// The first line is not `version 1` (or `version 1.0`).
    BadVersion {
        /// The line (cut to 60 characters).
        found: String,
    },
    /// A line does not have the 9 tab-separated fields.
    FieldCount {
        /// Line number.
        line: usize,
        /// Fields found.
        found: usize,
    },
    /// A field is not a number of the right kind.
    BadField {
        /// Line number.
        line: usize,
        /// Which field (`bucket`, `width`, `start_x`, ...).
        field: &'static str,
        /// Its text (cut to 60 characters).
        found: String,
    },
}

impl fmt::Display for ScenParseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ScenParseError::BadVersion { found } => write!(
                f,
                "MovingAI scenario, line 1: expected \"version 1\", found {found:?}"
            ),
            ScenParseError::FieldCount { line, found } => write!(
                f,
                "MovingAI scenario, line {line}: {found} tab-separated fields, want 9 (bucket, map, width, height, start x, start y, goal x, goal y, optimal length)"
            ),
            ScenParseError::BadField { line, field, found } => write!(
                f,
                "MovingAI scenario, line {line}: field {field} is {found:?}, not a valid number"
            ),
        }
    }
}

impl std::error::Error for ScenParseError {}

/// Parses a `.scen` file: `version 1`, then one tab-separated line per problem (bucket, map,
/// width, height, start x, start y, goal x, goal y, optimal length). Blank lines are skipped.
pub fn parse_scen(text: &str) -> Result<Vec<Scenario>, ScenParseError> {
    let mut lines = text.lines();
    let first = lines.next().unwrap_or("").trim();
    let words: Vec<&str> = first.split_whitespace().collect();
    if !(words.len() == 2 && words[0] == "version" && words[1].parse::<f64>() == Ok(1.0)) {
        return Err(ScenParseError::BadVersion { found: cut(first) });
    }
    let mut out = Vec::new();
    for (i, l) in lines.enumerate() {
        let line = i + 2;
        let l = l.trim_end_matches(['\r', '\n']);
        if l.trim().is_empty() {
            continue;
        }
        let fields: Vec<&str> = l.split('\t').collect();
        if fields.len() != 9 {
            return Err(ScenParseError::FieldCount {
                line,
                found: fields.len(),
            });
        }
        let int = |k: usize, field: &'static str| -> Result<usize, ScenParseError> {
            fields[k]
                .trim()
                .parse::<usize>()
                .map_err(|_| ScenParseError::BadField {
                    line,
                    field,
                    found: cut(fields[k]),
                })
        };
        let bucket = int(0, "bucket")?;
        let optimal = fields[8]
            .trim()
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite() && *v >= 0.0);
        let Some(optimal) = optimal else {
            return Err(ScenParseError::BadField {
                line,
                field: "optimal_length",
                found: cut(fields[8]),
            });
        };
        out.push(Scenario {
            line,
            bucket: u32::try_from(bucket).map_err(|_| ScenParseError::BadField {
                line,
                field: "bucket",
                found: cut(fields[0]),
            })?,
            map: fields[1].to_owned(),
            width: int(2, "width")?,
            height: int(3, "height")?,
            start: Cell::new(int(4, "start_x")?, int(5, "start_y")?),
            goal: Cell::new(int(6, "goal_x")?, int(7, "goal_y")?),
            optimal,
        });
    }
    Ok(out)
}

/// Why [`load_movingai`] could not read a benchmark.
#[derive(Debug)]
#[non_exhaustive]
pub enum LoadMovingAiError {
    /// A file could not be read.
    Read {
        /// The file.
        file: PathBuf,
        /// The I/O error.
        error: std::io::Error,
    },
    /// The `.map` file is malformed.
    Map {
        /// The file.
        file: PathBuf,
        /// What is wrong, with the line.
        error: MapParseError,
    },
    /// The `.scen` file is malformed.
    Scen {
        /// The file.
        file: PathBuf,
        /// What is wrong, with the line and field.
        error: ScenParseError,
    },
}

impl fmt::Display for LoadMovingAiError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LoadMovingAiError::Read { file, error } => {
                write!(f, "{}: cannot read: {error}", file.display())
            }
            LoadMovingAiError::Map { file, error } => write!(f, "{}: {error}", file.display()),
            LoadMovingAiError::Scen { file, error } => write!(f, "{}: {error}", file.display()),
        }
    }
}

impl std::error::Error for LoadMovingAiError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            LoadMovingAiError::Read { error, .. } => Some(error),
            LoadMovingAiError::Map { error, .. } => Some(error),
            LoadMovingAiError::Scen { error, .. } => Some(error),
        }
    }
}

/// Reads and parses a `.map` and a `.scen` file (for a command-line front end:
/// `load_movingai(map, scen)` then [`run_movingai`]).
pub fn load_movingai(
    map: &Path,
    scen: &Path,
) -> Result<(MovingAiMap, Vec<Scenario>), LoadMovingAiError> {
    let read = |p: &Path| {
        std::fs::read_to_string(p).map_err(|error| LoadMovingAiError::Read {
            file: p.to_owned(),
            error,
        })
    };
    let m = parse_map(&read(map)?).map_err(|error| LoadMovingAiError::Map {
        file: map.to_owned(),
        error,
    })?;
    let s = parse_scen(&read(scen)?).map_err(|error| LoadMovingAiError::Scen {
        file: scen.to_owned(),
        error,
    })?;
    Ok((m, s))
}

/// Which search [`run_movingai_with`] runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Algorithm {
    /// [`DStarLite`]: `new` + `compute_shortest_path` + `path`, a fresh planner per problem.
    DStarLite,
    /// [`AStar`] (buffers reused between problems).
    AStar,
}

impl fmt::Display for Algorithm {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Algorithm::DStarLite => "D* Lite",
            Algorithm::AStar => "A*",
        })
    }
}

/// A scenario the runner could not solve optimally.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Failure {
    /// Line of the `.scen` file.
    pub line: usize,
    /// What went wrong.
    pub reason: String,
}

/// Results of [`run_movingai`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// The search that ran.
    pub algorithm: Algorithm,
    /// Scenarios run.
    pub scenarios: usize,
    /// Scenarios with a path found.
    pub solved: usize,
    /// Scenarios whose cost equals the file's optimal length within 1e-4.
    pub optimal: usize,
    /// Largest |cost - optimal length| over the solved scenarios.
    pub max_abs_error: f64,
    /// Median wall time of one search, microseconds.
    pub median_time_us: f64,
    /// Median vertex expansions of one search.
    pub median_expansions: f64,
    /// Every scenario not solved optimally, with the reason.
    pub failures: Vec<Failure>,
}

/// Runs D* Lite on the first `limit` scenarios (all with `None`) and compares each cost with
/// the file's optimal length; the time of each search (planner construction, search and path
/// extraction) is measured with [`Instant`]. See [`run_movingai_with`].
pub fn run_movingai(map: &MovingAiMap, scenarios: &[Scenario], limit: Option<usize>) -> Summary {
    let t0 = Instant::now();
    run_movingai_with(map, scenarios, limit, Algorithm::DStarLite, || t0.elapsed())
}

/// Tolerance on the optimal length.
pub const OPTIMAL_TOLERANCE: f64 = 1e-4;

/// As [`run_movingai`], with a chosen search and a clock (any monotonic time since an
/// arbitrary epoch). A scenario made for a map of another size, or with a start or goal
/// outside the map or on a blocked cell, counts as a failure, not an error.
pub fn run_movingai_with(
    map: &MovingAiMap,
    scenarios: &[Scenario],
    limit: Option<usize>,
    algorithm: Algorithm,
    mut clock: impl FnMut() -> Duration,
) -> Summary {
    let take = limit.unwrap_or(usize::MAX).min(scenarios.len());
    let mut times = Vec::with_capacity(take);
    let mut expansions = Vec::with_capacity(take);
    let mut failures = Vec::new();
    let (mut solved, mut optimal, mut max_abs_error) = (0, 0, 0.0f64);
    let mut astar = AStar::new();
    for s in scenarios.iter().take(take) {
        let fail = |reason: String| Failure {
            line: s.line,
            reason,
        };
        if (s.width, s.height) != (map.width(), map.height()) {
            failures.push(fail(format!(
                "scenario is for a {} x {} map ({}), this map is {} x {}",
                s.width,
                s.height,
                s.map,
                map.width(),
                map.height()
            )));
            continue;
        }
        if !map.is_passable(s.start) || !map.is_passable(s.goal) {
            failures.push(fail(format!(
                "start {} or goal {} is outside the map or blocked",
                s.start, s.goal
            )));
            continue;
        }
        let t = clock();
        let result = match algorithm {
            Algorithm::DStarLite => DStarLite::new(map, s.start, s.goal)
                .map_err(|e| e.to_string())
                .map(|mut d| {
                    let stats = d.compute_shortest_path();
                    (d.path().ok(), stats)
                }),
            Algorithm::AStar => astar
                .search(map, s.start, s.goal)
                .map_err(|e| e.to_string())
                .map(|r| (r.path, r.stats)),
        };
        let elapsed = clock().saturating_sub(t);
        let (path, stats) = match result {
            Ok(r) => r,
            Err(e) => {
                failures.push(fail(e));
                continue;
            }
        };
        times.push(elapsed.as_secs_f64() * 1e6);
        expansions.push(stats.expansions as f64);
        let Some(path) = path else {
            failures.push(fail(format!(
                "no path from {} to {} (optimal length {})",
                s.start, s.goal, s.optimal
            )));
            continue;
        };
        // The cost the path really has on the map, not only what the search believes.
        let Some(cost) = crate::cost::path_cost(map, &path) else {
            failures.push(fail("the path is not a valid move sequence".into()));
            continue;
        };
        solved += 1;
        let err = (cost - s.optimal).abs();
        max_abs_error = max_abs_error.max(err);
        if err <= OPTIMAL_TOLERANCE && (stats.cost - cost).abs() <= 1e-6 {
            optimal += 1;
        } else {
            failures.push(fail(format!(
                "cost {cost:.8} (search says {:.8}), optimal length {:.8}",
                stats.cost, s.optimal
            )));
        }
    }
    Summary {
        algorithm,
        scenarios: take,
        solved,
        optimal,
        max_abs_error,
        median_time_us: median(&mut times),
        median_expansions: median(&mut expansions),
        failures,
    }
}

/// The median (mean of the two middle values for an even count), 0 for none.
fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

#[cfg(test)]
mod test {
    use super::*;

    const MAP: &str = "type octile\r\nheight 3\r\nwidth 4\r\nmap\r\n....\r\n.@T.\r\nGSOW\r\n";

    #[test]
    fn parses_a_map_with_top_left_origin() {
        let m = parse_map(MAP).unwrap();
        assert_eq!((m.width(), m.height()), (4, 3));
        assert!(m.is_passable(Cell::new(0, 0)));
        assert!(!m.is_passable(Cell::new(1, 1)));
        assert!(!m.is_passable(Cell::new(2, 1)));
        assert!(m.is_passable(Cell::new(0, 2)) && m.is_passable(Cell::new(1, 2)));
        assert!(!m.is_passable(Cell::new(2, 2)) && !m.is_passable(Cell::new(3, 2)));
        assert!(!m.is_passable(Cell::new(4, 0)));
    }

    #[test]
    fn map_errors_name_the_line() {
        let bad = |t: &str| parse_map(t).unwrap_err();
        assert!(matches!(bad(""), MapParseError::BadHeader { line: 1, .. }));
        assert!(matches!(
            bad("type octile\nheight x\n"),
            MapParseError::BadHeader { line: 2, .. }
        ));
        assert!(matches!(
            bad("type octile\nheight 0\nwidth 3\nmap\n"),
            MapParseError::BadSize { .. }
        ));
        assert!(matches!(
            bad("type octile\nheight 99999999\nwidth 99999999\nmap\n"),
            MapParseError::BadSize { .. }
        ));
        assert!(matches!(
            bad("type octile\nheight 2\nwidth 3\nmap\n...\n.."),
            MapParseError::RowLength {
                line: 6,
                len: 2,
                width: 3
            }
        ));
        assert!(matches!(
            bad("type octile\nheight 1\nwidth 3\nmap\n.x."),
            MapParseError::BadTerrain {
                line: 5,
                x: 1,
                found: 'x'
            }
        ));
        assert!(matches!(
            bad("type octile\nheight 2\nwidth 3\nmap\n..."),
            MapParseError::MissingRows {
                found: 1,
                height: 2
            }
        ));
        assert!(matches!(
            bad("type octile\nheight 1\nwidth 3\nmap\n...\n\n..."),
            MapParseError::TrailingRows { line: 7 }
        ));
        let e = bad("type octile\nheight 1\nwidth 3\nmap\n.x.");
        assert!(e.to_string().contains("line 5"), "{e}");
    }

    #[test]
    fn parses_scenarios_and_runs_them() {
        let scen = "version 1\n0\tm.map\t4\t3\t0\t0\t3\t0\t3.00000000\n\
                    0\tm.map\t4\t3\t0\t0\t0\t2\t2\n\
                    0\tm.map\t4\t3\t0\t0\t1\t1\t2\n\
                    0\tm.map\t9\t9\t0\t0\t1\t0\t1\n\
                    0\tm.map\t4\t3\t0\t0\t3\t0\t2.5\n";
        let s = parse_scen(scen).unwrap();
        assert_eq!(s.len(), 5);
        assert_eq!(s[0].start, Cell::new(0, 0));
        assert_eq!(s[0].goal, Cell::new(3, 0));
        assert_eq!(s[1].line, 3);
        let m = parse_map(MAP).unwrap();
        for alg in [Algorithm::DStarLite, Algorithm::AStar] {
            let mut t = 0u64;
            let sum = run_movingai_with(&m, &s, None, alg, || {
                t += 1;
                Duration::from_micros(t)
            });
            assert_eq!(sum.scenarios, 5);
            assert_eq!(sum.solved, 3, "{sum:?}");
            assert_eq!(sum.optimal, 2, "{sum:?}");
            assert!((sum.max_abs_error - 0.5).abs() < 1e-12);
            assert_eq!(sum.median_time_us, 1.0);
            let lines: Vec<usize> = sum.failures.iter().map(|f| f.line).collect();
            assert_eq!(lines, vec![4, 5, 6]);
        }
        let sum = run_movingai(&m, &s, Some(1));
        assert_eq!((sum.scenarios, sum.optimal), (1, 1));
    }

    #[test]
    fn scen_errors_name_the_line_and_field() {
        assert!(matches!(
            parse_scen("version 2\n"),
            Err(ScenParseError::BadVersion { .. })
        ));
        assert!(matches!(
            parse_scen("version 1\n1\tm\t1\n"),
            Err(ScenParseError::FieldCount { line: 2, found: 3 })
        ));
        let e = parse_scen("version 1.0\n\n1\tm\t1\t1\t0\t-1\t0\t0\t1\n").unwrap_err();
        assert_eq!(
            e,
            ScenParseError::BadField {
                line: 3,
                field: "start_y",
                found: "-1".into()
            }
        );
        assert!(parse_scen("version 1\n1\tm\t1\t1\t0\t0\t0\t0\tNaN\n").is_err());
        assert!(parse_scen("").is_err());
    }
}
