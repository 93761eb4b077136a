//! The ROS map_server map format: a YAML file with the metadata and a PGM image.
//!
//! ```yaml
//! image: hall.pgm            # relative to the YAML file's folder, or absolute
//! mode: trinary              # trinary (default), scale or raw
//! resolution: 0.4            # m per pixel
//! origin: [0.0, -4.0, 0.0]   # x, y of the lower-left pixel's corner, m; yaw, rad
//! negate: 0
//! occupied_thresh: 0.65
//! free_thresh: 0.196
//! ```
//!
//! The YAML is read with a small parser for the subset map_server files use (one `key: value`
//! per line, `#` comments, quoted or plain strings, numbers, and the `[x, y, yaw]` list); no
//! YAML crate is needed. Unknown keys are ignored, as map_server does. `negate`,
//! `occupied_thresh` and `free_thresh`, which map_server requires, default here to 0, 0.65 and
//! 0.196 (the values map_saver writes). The image is a PGM, binary (P5) or ASCII (P2), 8 or 16
//! bits. Pixel row 0 is the *top* of the map (largest y): it becomes the grid's last row.
//!
//! Pixel values follow map_server: `p = (255 - v) / 255` (`p = v / 255` with `negate: 1`);
//! `p > occupied_thresh` is occupied, `p < free_thresh` free, anything else unknown. In `scale`
//! mode the values in between would be probabilities; this three-valued grid reads them as
//! unknown. In `raw` mode `v` is the occupancy in percent (0 ..= 100, after `negate`) compared
//! with the same thresholds; other values are unknown. A non-zero yaw is rejected: the grid is
//! axis-aligned (most ROS consumers ignore the yaw too; rejecting it is the safe choice).

use core::fmt;
use std::path::{Path, PathBuf};

use crate::geometry::{Cell, GeometryError, GridGeometry};
use crate::map::{CellState, GridMap};

/// How pixel values become occupancy (`mode:`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MapMode {
    /// Occupied, free or unknown by the two thresholds (the default).
    #[default]
    Trinary,
    /// As trinary here (values between the thresholds are unknown).
    Scale,
    /// The pixel value is the occupancy in percent.
    Raw,
}

/// The metadata of a map_server YAML file.
#[derive(Debug, Clone, PartialEq)]
pub struct MapYaml {
    /// The `image:` value as written.
    pub image: String,
    /// Cell edge, m.
    pub resolution: f64,
    /// x, y (m) of the lower-left pixel's corner and yaw (rad, always 0 once accepted).
    pub origin: [f64; 3],
    /// `negate:`.
    pub negate: bool,
    /// `occupied_thresh:`.
    pub occupied_thresh: f64,
    /// `free_thresh:`.
    pub free_thresh: f64,
    /// `mode:`.
    pub mode: MapMode,
}

/// Why a map_server map could not be loaded. Every variant names the file; YAML errors name
/// the line (from 1) and the key.
#[derive(Debug)]
#[non_exhaustive]
pub enum LoadMapError {
    /// A file could not be read.
    Read {
        /// The file.
        file: PathBuf,
        /// The I/O error.
        error: std::io::Error,
    },
    /// A line is not `key: value` (or is indented: nested YAML is not map_server's format).
    Syntax {
        /// The YAML file.
        file: PathBuf,
        /// Line number.
        line: usize,
        /// The line (cut to 60 characters).
        text: String,
    },
    /// A key appears twice.
    DuplicateKey {
        /// The YAML file.
        file: PathBuf,
        /// Line of the second occurrence.
        line: usize,
        /// The key.
        key: &'static str,
        /// Line of the first occurrence.
        first_line: usize,
    },
    /// A value is not what its key needs.
    BadValue {
        /// The YAML file.
        file: PathBuf,
        /// Line number.
        line: usize,
        /// The key.
        key: &'static str,
        /// The value (cut to 60 characters).
        value: String,
        /// What the key needs.
        expected: &'static str,
    },
    /// A required key (`image`, `resolution`, `origin`) is missing.
    MissingKey {
        /// The YAML file.
        file: PathBuf,
        /// The key.
        key: &'static str,
    },
    /// `free_thresh` is not below `occupied_thresh`.
    BadThresholds {
        /// The YAML file.
        file: PathBuf,
        /// `free_thresh`.
        free: f64,
        /// `occupied_thresh`.
        occupied: f64,
    },
    /// The image is not a PGM this loader reads.
    Image {
        /// The image file.
        file: PathBuf,
        /// What is wrong with it.
        error: PgmError,
    },
    /// Resolution and origin (from the YAML) with the image size give no valid grid.
    Geometry {
        /// The YAML file.
        file: PathBuf,
        /// Why.
        error: GeometryError,
    },
}

impl fmt::Display for LoadMapError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LoadMapError::Read { file, error } => {
                write!(f, "map {}: cannot read: {error}", file.display())
            }
            LoadMapError::Syntax { file, line, text } => write!(
                f,
                "map {}, line {line}: expected \"key: value\" at the start of the line, found {text:?}",
                file.display()
            ),
            LoadMapError::DuplicateKey {
                file,
                line,
                key,
                first_line,
            } => write!(
                f,
                "map {}, line {line}, key {key}: given again (first on line {first_line})",
                file.display()
            ),
            LoadMapError::BadValue {
                file,
                line,
                key,
                value,
                expected,
            } => write!(
                f,
                "map {}, line {line}, key {key}: {value:?} is not {expected}",
                file.display()
            ),
            LoadMapError::MissingKey { file, key } => {
                write!(f, "map {}: key {key} is missing", file.display())
            }
            LoadMapError::BadThresholds {
                file,
                free,
                occupied,
            } => write!(
                f,
                "map {}, keys free_thresh / occupied_thresh: free_thresh {free} must be below occupied_thresh {occupied}",
                file.display()
            ),
            LoadMapError::Image { file, error } => {
                write!(f, "map image {}: {error}", file.display())
            }
            LoadMapError::Geometry { file, error } => {
                write!(
                    f,
                    "map {}, keys resolution / origin: {error}",
                    file.display()
                )
            }
        }
    }
}

impl std::error::Error for LoadMapError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            LoadMapError::Read { error, .. } => Some(error),
            LoadMapError::Image { error, .. } => Some(error),
            LoadMapError::Geometry { error, .. } => Some(error),
            _ => None,
        }
    }
}

fn cut(s: &str) -> String {
    s.chars().take(60).collect()
}

/// The line without its comment: `#` at the start or after white space, outside quotes.
fn strip_comment(line: &str) -> &str {
    let mut quote: Option<char> = None;
    let mut prev_space = true;
    for (i, ch) in line.char_indices() {
        match quote {
            Some(q) if ch == q => quote = None,
            Some(_) => {}
            None if ch == '"' || ch == '\'' => quote = Some(ch),
            None if ch == '#' && prev_space => return &line[..i],
            None => {}
        }
        prev_space = ch.is_whitespace();
    }
    line
}

/// A scalar without its quotes; `None` for a badly quoted one.
fn unquote(v: &str) -> Option<String> {
    let v = v.trim();
    if let Some(inner) = v.strip_prefix('"') {
        let inner = inner.strip_suffix('"')?;
        let mut out = String::new();
        let mut chars = inner.chars();
        while let Some(c) = chars.next() {
            if c == '\\' {
                match chars.next()? {
                    'n' => out.push('\n'),
                    't' => out.push('\t'),
                    other => out.push(other),
                }
            } else {
                out.push(c);
            }
        }
        Some(out)
    } else if let Some(inner) = v.strip_prefix('\'') {
        Some(inner.strip_suffix('\'')?.replace("''", "'"))
    } else {
        Some(v.to_owned())
    }
}

/// Parses the YAML of a map_server map; `file` is only used in error messages.
pub fn parse_map_yaml(text: &str, file: &Path) -> Result<MapYaml, LoadMapError> {
    const KEYS: [&str; 7] = [
        "image",
        "resolution",
        "origin",
        "negate",
        "occupied_thresh",
        "free_thresh",
        "mode",
    ];
    let mut seen: [Option<(usize, String)>; 7] = Default::default();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let l = strip_comment(raw).trim_end();
        let trimmed = l.trim();
        if trimmed.is_empty() || trimmed == "---" || trimmed == "..." {
            continue;
        }
        let syntax = || LoadMapError::Syntax {
            file: file.to_owned(),
            line,
            text: cut(raw),
        };
        if l.starts_with([' ', '\t']) {
            return Err(syntax());
        }
        let Some((key, value)) = l.split_once(':') else {
            return Err(syntax());
        };
        let key = key.trim();
        if key.is_empty() || !(value.is_empty() || value.starts_with([' ', '\t'])) {
            return Err(syntax());
        }
        let Some(k) = KEYS.iter().position(|&name| name == key) else {
            continue; // Unknown keys are ignored, as map_server does.
        };
        if let Some((first_line, _)) = &seen[k] {
            return Err(LoadMapError::DuplicateKey {
                file: file.to_owned(),
                line,
                key: KEYS[k],
                first_line: *first_line,
            });
        }
        seen[k] = Some((line, value.trim().to_owned()));
    }
    let bad = |k: usize, line: usize, value: &str, expected: &'static str| LoadMapError::BadValue {
        file: file.to_owned(),
        line,
        key: KEYS[k],
        value: cut(value),
        expected,
    };
    let missing = |k: usize| LoadMapError::MissingKey {
        file: file.to_owned(),
        key: KEYS[k],
    };
    let number =
        |k: usize, v: &str, line: usize, expected: &'static str| -> Result<f64, LoadMapError> {
            unquote(v)
                .and_then(|s| s.trim().parse::<f64>().ok())
                .filter(|x| x.is_finite())
                .ok_or_else(|| bad(k, line, v, expected))
        };

    let (line, v) = seen[0].as_ref().ok_or_else(|| missing(0))?;
    let image = unquote(v)
        .filter(|s| !s.trim().is_empty())
        .ok_or_else(|| bad(0, *line, v, "a file name"))?;

    let (line, v) = seen[1].as_ref().ok_or_else(|| missing(1))?;
    let resolution = number(1, v, *line, "a positive number of metres")?;
    if resolution <= 0.0 {
        return Err(bad(1, *line, v, "a positive number of metres"));
    }

    let (line, v) = seen[2].as_ref().ok_or_else(|| missing(2))?;
    let list = v
        .trim()
        .strip_prefix('[')
        .and_then(|s| s.strip_suffix(']'))
        .ok_or_else(|| bad(2, *line, v, "a list [x, y, yaw]"))?;
    let parts: Vec<&str> = list.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(bad(2, *line, v, "a list of three numbers [x, y, yaw]"));
    }
    let mut origin = [0.0; 3];
    for (o, p) in origin.iter_mut().zip(&parts) {
        *o = number(2, p, *line, "a list of three finite numbers [x, y, yaw]")
            .map_err(|_| bad(2, *line, v, "a list of three finite numbers [x, y, yaw]"))?;
    }
    if origin[2].abs() > 1e-9 {
        return Err(bad(
            2,
            *line,
            v,
            "an origin with yaw 0 (rotated maps are not supported)",
        ));
    }
    origin[2] = 0.0;

    let negate = match &seen[3] {
        None => false,
        Some((line, v)) => match unquote(v).as_deref().map(str::trim) {
            Some("0") | Some("false") | Some("False") => false,
            Some("1") | Some("true") | Some("True") => true,
            _ => return Err(bad(3, *line, v, "0 or 1")),
        },
    };
    let thresh = |k: usize, default: f64| -> Result<f64, LoadMapError> {
        match &seen[k] {
            None => Ok(default),
            Some((line, v)) => {
                let t = number(k, v, *line, "a number from 0 to 1")?;
                if (0.0..=1.0).contains(&t) {
                    Ok(t)
                } else {
                    Err(bad(k, *line, v, "a number from 0 to 1"))
                }
            }
        }
    };
    let occupied_thresh = thresh(4, 0.65)?;
    let free_thresh = thresh(5, 0.196)?;
    if free_thresh >= occupied_thresh {
        return Err(LoadMapError::BadThresholds {
            file: file.to_owned(),
            free: free_thresh,
            occupied: occupied_thresh,
        });
    }
    let mode = match &seen[6] {
        None => MapMode::Trinary,
        Some((line, v)) => match unquote(v).as_deref().map(str::trim) {
            Some("trinary") => MapMode::Trinary,
            Some("scale") => MapMode::Scale,
            Some("raw") => MapMode::Raw,
            _ => return Err(bad(6, *line, v, "trinary, scale or raw")),
        },
    };
    Ok(MapYaml {
        image,
        resolution,
        origin,
        negate,
        occupied_thresh,
        free_thresh,
        mode,
    })
}

/// A decoded PGM image, samples scaled to 0 ..= 255, row 0 at the top.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Pgm {
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Samples, row-major from the top-left.
    pub pixels: Vec<u8>,
}

/// Why a PGM image was rejected. Offsets are byte offsets in the file.
#[derive(Debug, Clone, PartialEq, Eq)]
#[non_exhaustive]
pub enum PgmError {
    /// The file does not start with `P5` (binary) or `P2` (ASCII).
    BadMagic {
        /// The first two bytes (fewer if the file is shorter).
        found: Vec<u8>,
    },
    /// A header field (width, height, maxval) is missing or not a number.
    BadHeader {
        /// The field.
        field: &'static str,
        /// Where it should be.
        offset: usize,
    },
    /// Width or height is 0, or there are more than [`GridGeometry::MAX_CELLS`] pixels.
    BadSize {
        /// Width.
        width: usize,
        /// Height.
        height: usize,
    },
    /// maxval is 0 or above 65535.
    BadMaxval {
        /// The maxval.
        maxval: usize,
    },
    /// The raster is shorter than width x height samples.
    Truncated {
        /// Bytes (P5) or samples (P2) the header announces.
        expected: usize,
        /// Bytes or samples present.
        found: usize,
    },
    /// An ASCII sample is not a number or exceeds maxval.
    BadSample {
        /// Index of the sample (row-major from the top-left).
        index: usize,
        /// Where it starts.
        offset: usize,
    },
}

impl fmt::Display for PgmError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PgmError::BadMagic { found } => write!(
                f,
                "not a PGM: starts with {:?}, want \"P5\" (binary) or \"P2\" (ASCII)",
                String::from_utf8_lossy(found)
            ),
            PgmError::BadHeader { field, offset } => {
                write!(
                    f,
                    "PGM header: {field} missing or not a number at byte {offset}"
                )
            }
            PgmError::BadSize { width, height } => write!(
                f,
                "PGM size {width} x {height} is empty or more than {} pixels",
                GridGeometry::MAX_CELLS
            ),
            PgmError::BadMaxval { maxval } => {
                write!(f, "PGM maxval {maxval} is not in 1 ..= 65535")
            }
            PgmError::Truncated { expected, found } => write!(
                f,
                "PGM raster truncated: {found} of the {expected} bytes or samples the header announces"
            ),
            PgmError::BadSample { index, offset } => write!(
                f,
                "PGM sample {index} at byte {offset} is not a number up to maxval"
            ),
        }
    }
}

impl std::error::Error for PgmError {}

fn skip_space_and_comments(b: &[u8], mut pos: usize) -> usize {
    loop {
        match b.get(pos) {
            Some(c) if c.is_ascii_whitespace() => pos += 1,
            Some(b'#') => {
                while let Some(&c) = b.get(pos) {
                    if c == b'\n' || c == b'\r' {
                        break;
                    }
                    pos += 1;
                }
            }
            _ => return pos,
        }
    }
}

/// Reads a decimal number of at most 9 digits at `pos`; returns it and the position after it.
fn read_number(b: &[u8], pos: usize) -> Option<(usize, usize)> {
    let mut end = pos;
    while b.get(end).is_some_and(u8::is_ascii_digit) {
        end += 1;
    }
    if end == pos || end - pos > 9 {
        return None;
    }
    let v = b[pos..end]
        .iter()
        .fold(0usize, |acc, &d| acc * 10 + usize::from(d - b'0'));
    Some((v, end))
}

/// Decodes a PGM image (P5 or P2, maxval up to 65535; 16-bit P5 is big-endian as the format
/// says). Samples are scaled to 0 ..= 255. Bytes after the raster are ignored.
pub fn parse_pgm(bytes: &[u8]) -> Result<Pgm, PgmError> {
    let ascii = match bytes.get(..2) {
        Some(b"P5") => false,
        Some(b"P2") => true,
        _ => {
            return Err(PgmError::BadMagic {
                found: bytes.iter().take(2).copied().collect(),
            });
        }
    };
    let mut pos = 2;
    let field = |name: &'static str, pos: &mut usize| -> Result<usize, PgmError> {
        if !bytes
            .get(*pos)
            .is_some_and(|c| c.is_ascii_whitespace() || *c == b'#')
        {
            return Err(PgmError::BadHeader {
                field: name,
                offset: *pos,
            });
        }
        let start = skip_space_and_comments(bytes, *pos);
        let (v, end) = read_number(bytes, start).ok_or(PgmError::BadHeader {
            field: name,
            offset: start,
        })?;
        *pos = end;
        Ok(v)
    };
    let width = field("width", &mut pos)?;
    let height = field("height", &mut pos)?;
    let maxval = field("maxval", &mut pos)?;
    let n = match width.checked_mul(height) {
        Some(n) if n > 0 && n <= GridGeometry::MAX_CELLS => n,
        _ => return Err(PgmError::BadSize { width, height }),
    };
    if maxval == 0 || maxval > 65535 {
        return Err(PgmError::BadMaxval { maxval });
    }
    let scale = |v: usize| -> u8 {
        if maxval == 255 {
            v as u8
        } else {
            ((v * 255 + maxval / 2) / maxval).min(255) as u8
        }
    };
    let mut pixels = Vec::with_capacity(n);
    if ascii {
        for index in 0..n {
            let start = skip_space_and_comments(bytes, pos);
            if start >= bytes.len() {
                return Err(PgmError::Truncated {
                    expected: n,
                    found: index,
                });
            }
            if start == pos && index > 0 {
                return Err(PgmError::BadSample {
                    index,
                    offset: start,
                });
            }
            match read_number(bytes, start) {
                Some((v, end)) if v <= maxval => {
                    pixels.push(scale(v));
                    pos = end;
                }
                _ => {
                    return Err(PgmError::BadSample {
                        index,
                        offset: start,
                    });
                }
            }
        }
    } else {
        // Exactly one white-space byte after maxval.
        if !bytes.get(pos).is_some_and(u8::is_ascii_whitespace) {
            return Err(PgmError::BadHeader {
                field: "white space after maxval",
                offset: pos,
            });
        }
        let data = bytes.get(pos + 1..).unwrap_or(&[]);
        let bps = if maxval < 256 { 1 } else { 2 };
        let expected = n * bps;
        if data.len() < expected {
            return Err(PgmError::Truncated {
                expected,
                found: data.len(),
            });
        }
        if bps == 1 {
            pixels.extend(data[..n].iter().map(|&v| scale(usize::from(v).min(maxval))));
        } else {
            pixels.extend(
                data[..expected]
                    .chunks_exact(2)
                    .map(|p| scale((usize::from(p[0]) << 8 | usize::from(p[1])).min(maxval))),
            );
        }
    }
    Ok(Pgm {
        width,
        height,
        pixels,
    })
}

/// The occupancy of one pixel value (0 ..= 255) under `meta` (map_server's rule).
pub fn pixel_state(meta: &MapYaml, value: u8) -> CellState {
    let v = if meta.negate { 255 - value } else { value };
    let occ = match meta.mode {
        MapMode::Raw => {
            if v > 100 {
                return CellState::Unknown;
            }
            f64::from(v) / 100.0
        }
        MapMode::Trinary | MapMode::Scale => f64::from(255 - v) / 255.0,
    };
    if occ > meta.occupied_thresh {
        CellState::Occupied
    } else if occ < meta.free_thresh {
        CellState::Free
    } else {
        CellState::Unknown
    }
}

/// The grid map of an image under `meta`: pixel row 0 (the top) becomes the last grid row.
pub fn map_from_image(meta: &MapYaml, image: &Pgm) -> Result<GridMap, GeometryError> {
    let geometry = GridGeometry::new(
        meta.resolution,
        meta.origin[0],
        meta.origin[1],
        image.width,
        image.height,
    )?;
    let mut map = GridMap::new(geometry, CellState::Unknown);
    for (i, &v) in image.pixels.iter().enumerate() {
        let (col, top_row) = (i % image.width, i / image.width);
        let row = image.height - 1 - top_row;
        map.set(Cell { col, row }, pixel_state(meta, v));
    }
    Ok(map)
}

/// Loads a map_server map: the YAML at `yaml`, then its image.
pub fn load_map_server(yaml: &Path) -> Result<GridMap, LoadMapError> {
    let text = std::fs::read_to_string(yaml).map_err(|error| LoadMapError::Read {
        file: yaml.to_owned(),
        error,
    })?;
    let meta = parse_map_yaml(&text, yaml)?;
    let image_path = {
        let p = Path::new(&meta.image);
        if p.is_absolute() {
            p.to_owned()
        } else {
            yaml.parent().unwrap_or(Path::new("")).join(p)
        }
    };
    let bytes = std::fs::read(&image_path).map_err(|error| LoadMapError::Read {
        file: image_path.clone(),
        error,
    })?;
    let image = parse_pgm(&bytes).map_err(|error| LoadMapError::Image {
        file: image_path.clone(),
        error,
    })?;
    map_from_image(&meta, &image).map_err(|error| LoadMapError::Geometry {
        file: yaml.to_owned(),
        error,
    })
}

/// Pixel values written: map_saver's 0 (occupied), 254 (free), 205 (unknown).
const WRITE_OCCUPIED: u8 = 0;
const WRITE_FREE: u8 = 254;
const WRITE_UNKNOWN: u8 = 205;

/// The YAML text and the binary PGM (P5) of `map`, with `image` as the YAML's image name:
/// trinary, negate 0, thresholds 0.65 / 0.196, occupied 0, free 254, unknown 205 (as ROS
/// map_saver writes). The top pixel row is the grid's last row.
pub fn encode_map_server(map: &GridMap, image: &str) -> (String, Vec<u8>) {
    let g = map.geometry();
    let (ox, oy) = g.origin();
    let yaml = format!(
        "image: {image}\nmode: trinary\nresolution: {}\norigin: [{ox:?}, {oy:?}, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
        g.resolution()
    );
    let (w, h) = (g.width(), g.height());
    let mut pgm = format!("P5\n# agv-planner map\n{w} {h}\n255\n").into_bytes();
    pgm.reserve(w * h);
    for top_row in 0..h {
        let row = h - 1 - top_row;
        for col in 0..w {
            pgm.push(match map.get(Cell { col, row }) {
                Some(CellState::Occupied) => WRITE_OCCUPIED,
                Some(CellState::Free) => WRITE_FREE,
                _ => WRITE_UNKNOWN,
            });
        }
    }
    (yaml, pgm)
}

/// The two files [`write_map_server`] wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MapFiles {
    /// `dir/name.yaml`.
    pub yaml: PathBuf,
    /// `dir/name.pgm`.
    pub image: PathBuf,
}

/// Why [`write_map_server`] failed.
#[derive(Debug)]
#[non_exhaustive]
pub enum WriteMapError {
    /// The name is empty, `.` or `..`, or holds a path separator or a character YAML would
    /// need quoted (`:`, `#`, quotes, control characters).
    BadName {
        /// The name.
        name: String,
    },
    /// A file could not be written.
    Write {
        /// The file.
        file: PathBuf,
        /// The I/O error.
        error: std::io::Error,
    },
}

impl fmt::Display for WriteMapError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            WriteMapError::BadName { name } => write!(
                f,
                "map name {name:?} is not a plain file name (no separators, ':', '#', quotes)"
            ),
            WriteMapError::Write { file, error } => {
                write!(f, "map {}: cannot write: {error}", file.display())
            }
        }
    }
}

impl std::error::Error for WriteMapError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            WriteMapError::Write { error, .. } => Some(error),
            WriteMapError::BadName { .. } => None,
        }
    }
}

/// Writes `map` as `dir/name.yaml` and `dir/name.pgm` (see [`encode_map_server`]); the image
/// is written first, so a YAML never names a missing image.
pub fn write_map_server(dir: &Path, name: &str, map: &GridMap) -> Result<MapFiles, WriteMapError> {
    let bad = name.is_empty()
        || name == "."
        || name == ".."
        || name.starts_with(['-', ' ', '[', '{', '&', '*', '!', '|', '>', '%', '@', '`'])
        || name.ends_with(' ')
        || name
            .chars()
            .any(|c| matches!(c, '/' | '\\' | ':' | '#' | '"' | '\'') || c.is_control());
    if bad {
        return Err(WriteMapError::BadName {
            name: name.to_owned(),
        });
    }
    let image_name = format!("{name}.pgm");
    let files = MapFiles {
        yaml: dir.join(format!("{name}.yaml")),
        image: dir.join(&image_name),
    };
    let (yaml, pgm) = encode_map_server(map, &image_name);
    std::fs::write(&files.image, pgm).map_err(|error| WriteMapError::Write {
        file: files.image.clone(),
        error,
    })?;
    std::fs::write(&files.yaml, yaml).map_err(|error| WriteMapError::Write {
        file: files.yaml.clone(),
        error,
    })?;
    Ok(files)
}

#[cfg(test)]
mod test {
    use super::*;

    const YAML: &str = "# a map\nimage: hall.pgm\nresolution: 0.4 # m\norigin: [0.0, -4.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\nunknown_key: 3\n";

    fn f() -> &'static Path {
        Path::new("maps/hall.yaml")
    }

    #[test]
    fn parses_the_map_server_yaml_subset() {
        let m = parse_map_yaml(YAML, f()).unwrap();
        assert_eq!(m.image, "hall.pgm");
        assert_eq!(m.resolution, 0.4);
        assert_eq!(m.origin, [0.0, -4.0, 0.0]);
        assert!(!m.negate);
        assert_eq!(m.mode, MapMode::Trinary);
        let m = parse_map_yaml(
            "image: \"my map #1.pgm\"\nresolution: 5e-2\norigin: [ -1 , 2.5,0 ]\nmode: raw\nnegate: 1\n",
            f(),
        )
        .unwrap();
        assert_eq!(m.image, "my map #1.pgm");
        assert_eq!(m.resolution, 0.05);
        assert_eq!(m.origin, [-1.0, 2.5, 0.0]);
        assert!(m.negate);
        assert_eq!(m.mode, MapMode::Raw);
        assert_eq!((m.occupied_thresh, m.free_thresh), (0.65, 0.196));
    }

    #[test]
    fn yaml_errors_name_file_line_and_key() {
        let err = |t: &str| parse_map_yaml(t, f()).unwrap_err();
        let e = err("image: a.pgm\nresolution: fast\norigin: [0, 0, 0]\n");
        assert!(matches!(
            e,
            LoadMapError::BadValue {
                line: 2,
                key: "resolution",
                ..
            }
        ));
        let s = e.to_string();
        assert!(
            s.contains("maps/hall.yaml") && s.contains("line 2") && s.contains("resolution"),
            "{s}"
        );
        assert!(matches!(
            err("image: a.pgm\nresolution: 0.1\n"),
            LoadMapError::MissingKey { key: "origin", .. }
        ));
        assert!(matches!(
            err("image: a.pgm\nresolution: 0.1\norigin: [0, 0]\n"),
            LoadMapError::BadValue {
                line: 3,
                key: "origin",
                ..
            }
        ));
        assert!(matches!(
            err("image: a.pgm\nresolution: 0.1\norigin: [0, 0, 0.5]\n"),
            LoadMapError::BadValue { key: "origin", .. }
        ));
        assert!(matches!(
            err("image: a.pgm\nimage: b.pgm\n"),
            LoadMapError::DuplicateKey {
                line: 2,
                key: "image",
                first_line: 1,
                ..
            }
        ));
        assert!(matches!(
            err("image: a.pgm\n  resolution: 0.1\n"),
            LoadMapError::Syntax { line: 2, .. }
        ));
        assert!(matches!(
            err("just words\n"),
            LoadMapError::Syntax { line: 1, .. }
        ));
        assert!(matches!(
            err("image: a.pgm\nresolution: -1\norigin: [0, 0, 0]\n"),
            LoadMapError::BadValue {
                key: "resolution",
                ..
            }
        ));
        assert!(matches!(
            err("image: a.pgm\nresolution: 1\norigin: [0, 0, 0]\nnegate: 2\n"),
            LoadMapError::BadValue {
                key: "negate",
                line: 4,
                ..
            }
        ));
        assert!(matches!(
            err("image: a.pgm\nresolution: 1\norigin: [0, 0, 0]\nfree_thresh: 0.7\n"),
            LoadMapError::BadThresholds { .. }
        ));
        assert!(matches!(
            err("image: a.pgm\nresolution: 1\norigin: [0, 0, 0]\nmode: fancy\n"),
            LoadMapError::BadValue { key: "mode", .. }
        ));
        assert!(matches!(
            err("image: \"a.pgm\nresolution: 1\n"),
            LoadMapError::BadValue { key: "image", .. }
        ));
        assert!(matches!(
            err("image: a.pgm\nresolution: nan\norigin: [0, 0, 0]\n"),
            LoadMapError::BadValue {
                key: "resolution",
                ..
            }
        ));
    }

    #[test]
    fn decodes_p5_and_p2() {
        let p5 = b"P5\n# comment\n3 2\n255\n\x00\x7f\xfe\xcd\x01\x02";
        let img = parse_pgm(p5).unwrap();
        assert_eq!((img.width, img.height), (3, 2));
        assert_eq!(img.pixels, vec![0, 127, 254, 205, 1, 2]);
        let p2 = b"P2 3 2 15\n0 15 7\n# c\n1 2 3\n";
        let img = parse_pgm(p2).unwrap();
        assert_eq!(img.pixels, vec![0, 255, 119, 17, 34, 51]);
        let p5_16 = b"P5 2 1 65535\n\xff\xff\x00\x00";
        assert_eq!(parse_pgm(p5_16).unwrap().pixels, vec![255, 0]);
    }

    #[test]
    fn pgm_errors() {
        assert!(matches!(
            parse_pgm(b"P6 1 1 255\n\0"),
            Err(PgmError::BadMagic { .. })
        ));
        assert!(matches!(parse_pgm(b""), Err(PgmError::BadMagic { .. })));
        assert!(matches!(
            parse_pgm(b"P5 x"),
            Err(PgmError::BadHeader { field: "width", .. })
        ));
        assert!(matches!(
            parse_pgm(b"P53 1 255\n\0"),
            Err(PgmError::BadHeader { .. })
        ));
        assert!(matches!(
            parse_pgm(b"P5 0 1 255\n"),
            Err(PgmError::BadSize { .. })
        ));
        assert!(matches!(
            parse_pgm(b"P5 999999999 999999999 255\n"),
            Err(PgmError::BadSize { .. })
        ));
        assert!(matches!(
            parse_pgm(b"P5 1 1 0\n\0"),
            Err(PgmError::BadMaxval { .. })
        ));
        assert!(matches!(
            parse_pgm(b"P5 2 2 255\n\0\0\0"),
            Err(PgmError::Truncated {
                expected: 4,
                found: 3
            })
        ));
        assert!(matches!(
            parse_pgm(b"P2 2 1 9\n1"),
            Err(PgmError::Truncated {
                expected: 2,
                found: 1
            })
        ));
        assert!(matches!(
            parse_pgm(b"P2 2 1 9\n1 10"),
            Err(PgmError::BadSample { index: 1, .. })
        ));
        assert!(matches!(
            parse_pgm(b"P2 2 1 9\n1 x"),
            Err(PgmError::BadSample { index: 1, .. })
        ));
        assert!(matches!(
            parse_pgm(b"P5 1 1 255x\0"),
            Err(PgmError::BadHeader { .. })
        ));
    }

    #[test]
    fn pixel_values_follow_map_server() {
        let mut m = parse_map_yaml(YAML, f()).unwrap();
        assert_eq!(pixel_state(&m, 0), CellState::Occupied);
        assert_eq!(pixel_state(&m, 254), CellState::Free);
        assert_eq!(pixel_state(&m, 255), CellState::Free);
        assert_eq!(pixel_state(&m, 205), CellState::Unknown);
        assert_eq!(pixel_state(&m, 100), CellState::Unknown);
        assert_eq!(pixel_state(&m, 89), CellState::Occupied);
        m.negate = true;
        assert_eq!(pixel_state(&m, 0), CellState::Free);
        assert_eq!(pixel_state(&m, 255), CellState::Occupied);
        m.negate = false;
        m.mode = MapMode::Raw;
        assert_eq!(pixel_state(&m, 0), CellState::Free);
        assert_eq!(pixel_state(&m, 100), CellState::Occupied);
        assert_eq!(pixel_state(&m, 50), CellState::Unknown);
        assert_eq!(pixel_state(&m, 255), CellState::Unknown);
    }

    #[test]
    fn top_pixel_row_is_the_top_of_the_map() {
        // 2 x 3 image; only the top-left pixel is black (occupied).
        let meta = parse_map_yaml(YAML, f()).unwrap();
        let img = parse_pgm(b"P5 2 3 255\n\x00\xfe\xfe\xfe\xfe\xcd").unwrap();
        let map = map_from_image(&meta, &img).unwrap();
        let g = *map.geometry();
        // The top-left pixel is the cell with the largest y: row 2, at y = -4 + 2.5 * 0.4.
        assert_eq!(map.get(Cell::new(0, 2)), Some(CellState::Occupied));
        assert_eq!(
            map.get(g.cell_at(0.2, -3.0).unwrap()),
            Some(CellState::Occupied)
        );
        assert_eq!(map.get(Cell::new(0, 0)), Some(CellState::Free));
        // The bottom-right pixel (205) is unknown, at the smallest y.
        assert_eq!(map.get(Cell::new(1, 0)), Some(CellState::Unknown));
        assert_eq!(
            map.get(g.cell_at(0.6, -3.9).unwrap()),
            Some(CellState::Unknown)
        );
        // Encoding writes the same order back.
        let (_, pgm) = encode_map_server(&map, "x.pgm");
        assert_eq!(
            parse_pgm(&pgm).unwrap().pixels,
            vec![0, 254, 254, 254, 254, 205]
        );
    }

    #[test]
    fn round_trip_through_files() {
        let dir = std::env::temp_dir().join(format!("agv-planner-map-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let g = GridGeometry::new(0.4, 0.1, -4.3, 7, 5).unwrap();
        let mut map = GridMap::new(g, CellState::Free);
        map.set(Cell::new(0, 4), CellState::Occupied);
        map.set(Cell::new(6, 0), CellState::Unknown);
        map.set(Cell::new(3, 2), CellState::Occupied);
        let files = write_map_server(&dir, "hall", &map).unwrap();
        let back = load_map_server(&files.yaml).unwrap();
        assert_eq!(back, map);
        assert!(matches!(
            write_map_server(&dir, "../x", &map),
            Err(WriteMapError::BadName { .. })
        ));
        assert!(matches!(
            write_map_server(&dir, "", &map),
            Err(WriteMapError::BadName { .. })
        ));
        // Missing files name themselves.
        let e = load_map_server(&dir.join("nope.yaml")).unwrap_err();
        assert!(matches!(e, LoadMapError::Read { .. }) && e.to_string().contains("nope.yaml"));
        std::fs::write(
            dir.join("broken.yaml"),
            "image: missing.pgm\nresolution: 1\norigin: [0,0,0]\n",
        )
        .unwrap();
        let e = load_map_server(&dir.join("broken.yaml")).unwrap_err();
        assert!(e.to_string().contains("missing.pgm"), "{e}");
        std::fs::write(dir.join("bad.pgm"), b"P5 2 2 255\n\0").unwrap();
        std::fs::write(
            dir.join("bad.yaml"),
            "image: bad.pgm\nresolution: 1\norigin: [0,0,0]\n",
        )
        .unwrap();
        let e = load_map_server(&dir.join("bad.yaml")).unwrap_err();
        assert!(
            matches!(
                e,
                LoadMapError::Image {
                    error: PgmError::Truncated { .. },
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().contains("bad.pgm"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
