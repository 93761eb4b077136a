//! The estimator's checkpoint: what a restarted estimator needs to continue from where the
//! vehicle is (the filter's whole state, the wheel positions it was integrated up to, and
//! who wrote it), as bytes. Sans-IO apart from [`store`] and [`load`], the two file calls.
//!
//! # Why a file, and why it survives SIGKILL
//! The topics' history in shared memory does not hold what a restart needs: a
//! `PoseEstimate` has the pose and its 3x3 covariance but not the landmarks' covariance nor
//! the cross terms, and iceoryx2 keeps a publisher's history only while the publisher
//! lives: a killed estimator's service is cleaned up with its node, so a new subscriber
//! gets nothing. A file written with `write` is the kernel's as soon as the call returns: a
//! SIGKILL of the writer a microsecond later loses nothing (only a power loss can, which is
//! why the file is not trusted beyond the checksum and why [`store`] writes a temporary file
//! and renames it over the old one: a reader sees the old file or the new one, never half
//! of one). No fsync: a checkpoint from before a power loss belongs to another boot and is
//! refused anyway.
//!
//! # Format (version [`FORMAT_VERSION`], little-endian)
//! | bytes | field |
//! |---|---|
//! | 8 | magic `AGVEKFCK` |
//! | 2 | format version |
//! | 2 | reserved, 0 |
//! | 4 | payload length L |
//! | L | payload: domain (u8 length + UTF-8), boot id (u8 length + UTF-8), written (u64 ns, CLOCK_MONOTONIC), wheel radius and half track (f64, m), the filter's time base (u64 ns), the last integrated odometry (u8 flag; positions right, left f64 rad, `origin_ns` u64, `seq` u64), next landmark id (u32), last time and last association time (u8 flag + f64 s each), m (u32), m landmarks (id u32, tag flag u8 + u32, sightings u32, confirmed u8, last seen f64 s), the state (3 + 2m f64), the covariance's upper triangle row by row ((3 + 2m)(4 + 2m)/2 f64) |
//! | 4 | CRC-32 (IEEE 802.3) of everything before it |
//!
//! A decoder never panics on any input: every read is bounds-checked and every error names
//! the field and the byte offset.

use core::fmt;
use std::path::{Path, PathBuf};

use crate::ekf::{EkfSnapshot, LandmarkRecord};

/// First bytes of every checkpoint.
pub const MAGIC: [u8; 8] = *b"AGVEKFCK";
/// The format version this code writes and reads.
pub const FORMAT_VERSION: u16 = 1;
/// Bytes before the payload.
pub const HEADER_LEN: usize = 16;
/// Landmarks a checkpoint may hold (the estimator's configuration allows at most 256).
pub const MAX_CHECKPOINT_LANDMARKS: usize = 1000;

/// Who wrote a checkpoint: a checkpoint of another IPC domain, another boot or another
/// vehicle geometry is foreign.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Identity {
    /// The IPC domain (empty: the default domain).
    pub domain: String,
    /// The kernel's boot id (`/proc/sys/kernel/random/boot_id`; empty when unknown).
    pub boot_id: String,
    /// `vehicle.wheel_radius_m`.
    pub wheel_radius_m: f64,
    /// `vehicle.half_track_m`.
    pub half_track_m: f64,
}

/// The last odometry sample the filter integrated: where the motion since the checkpoint
/// is measured from after a restart.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdometryMark {
    /// Wheel positions (right, left), rad.
    pub position_rad: [f64; 2],
    /// Its `origin_ns` (the SYNC time, CLOCK_MONOTONIC).
    pub origin_ns: u64,
    /// Its `header.seq` (can-driver's count: smaller after a restart of can-driver).
    pub seq: u64,
}

/// A decoded checkpoint.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Checkpoint {
    /// Who wrote it.
    pub identity: Identity,
    /// When it was written, CLOCK_MONOTONIC ns.
    pub written_ns: u64,
    /// `origin_ns` of the writer's filter time 0.
    pub filter_base_ns: u64,
    /// The last integrated odometry (none when nothing was integrated yet).
    pub odometry: Option<OdometryMark>,
    /// The filter's state.
    pub ekf: EkfSnapshot,
}

/// Why bytes are not a checkpoint.
#[derive(Debug, Clone, PartialEq)]
pub enum DecodeError {
    /// Fewer bytes than the field at `offset` needs.
    Truncated {
        /// The field.
        field: &'static str,
        /// Its offset.
        offset: usize,
        /// Bytes it needs.
        need: usize,
        /// Bytes there are.
        len: usize,
    },
    /// The first 8 bytes are not [`MAGIC`].
    BadMagic {
        /// The bytes found.
        got: [u8; 8],
    },
    /// A format version this code does not read.
    Version {
        /// The version found.
        got: u16,
    },
    /// The header's payload length does not match the file's size.
    Length {
        /// Payload length in the header.
        header: usize,
        /// Payload bytes in the file.
        actual: usize,
    },
    /// The CRC-32 does not match the content.
    Checksum {
        /// CRC in the file.
        stored: u32,
        /// CRC of the content.
        computed: u32,
    },
    /// A field holds an impossible value.
    Field {
        /// The field.
        field: &'static str,
        /// Its offset.
        offset: usize,
        /// What is wrong.
        why: &'static str,
    },
}

impl fmt::Display for DecodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DecodeError::Truncated {
                field,
                offset,
                need,
                len,
            } => write!(
                f,
                "truncated: {field} at byte {offset} needs {need} bytes, the file has {len}"
            ),
            DecodeError::BadMagic { got } => write!(
                f,
                "not a checkpoint: first bytes {got:02x?}, want {:02x?} (\"AGVEKFCK\")",
                MAGIC
            ),
            DecodeError::Version { got } => write!(
                f,
                "format version {got}, this estimator reads version {FORMAT_VERSION}"
            ),
            DecodeError::Length { header, actual } => write!(
                f,
                "payload length {header} in the header, {actual} bytes in the file"
            ),
            DecodeError::Checksum { stored, computed } => write!(
                f,
                "CRC-32 mismatch (stored 0x{stored:08x}, content 0x{computed:08x})"
            ),
            DecodeError::Field { field, offset, why } => {
                write!(f, "{field} at byte {offset}: {why}")
            }
        }
    }
}

impl std::error::Error for DecodeError {}

/// CRC-32 (IEEE 802.3, the one of zip and Ethernet) of `bytes` (the `crc32fast` crate).
pub fn crc32(bytes: &[u8]) -> u32 {
    crc32fast::hash(bytes)
}

fn put_str(out: &mut Vec<u8>, s: &str) {
    // Longer strings are cut at 255 bytes (a domain has at most 32, a boot id 36).
    let b = &s.as_bytes()[..s.len().min(255)];
    out.push(b.len() as u8);
    out.extend_from_slice(b);
}

fn put_opt_f64(out: &mut Vec<u8>, v: Option<f64>) {
    out.push(u8::from(v.is_some()));
    out.extend_from_slice(&v.unwrap_or(0.0).to_le_bytes());
}

/// Encodes a checkpoint into `out` (cleared first; no allocation once `out` has grown to
/// the size of the largest state).
pub fn encode(
    identity: &Identity,
    written_ns: u64,
    filter_base_ns: u64,
    odometry: Option<&OdometryMark>,
    ekf: &EkfSnapshot,
    out: &mut Vec<u8>,
) {
    out.clear();
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&0u16.to_le_bytes());
    out.extend_from_slice(&0u32.to_le_bytes());
    put_str(out, &identity.domain);
    put_str(out, &identity.boot_id);
    out.extend_from_slice(&written_ns.to_le_bytes());
    out.extend_from_slice(&identity.wheel_radius_m.to_le_bytes());
    out.extend_from_slice(&identity.half_track_m.to_le_bytes());
    out.extend_from_slice(&filter_base_ns.to_le_bytes());
    match odometry {
        Some(o) => {
            out.push(1);
            out.extend_from_slice(&o.position_rad[0].to_le_bytes());
            out.extend_from_slice(&o.position_rad[1].to_le_bytes());
            out.extend_from_slice(&o.origin_ns.to_le_bytes());
            out.extend_from_slice(&o.seq.to_le_bytes());
        }
        None => out.push(0),
    }
    out.extend_from_slice(&ekf.next_id.to_le_bytes());
    put_opt_f64(out, ekf.last_t);
    put_opt_f64(out, ekf.last_association_t);
    out.extend_from_slice(&(ekf.landmarks.len() as u32).to_le_bytes());
    for l in &ekf.landmarks {
        out.extend_from_slice(&l.id.to_le_bytes());
        out.push(u8::from(l.tag.is_some()));
        out.extend_from_slice(&l.tag.unwrap_or(0).to_le_bytes());
        out.extend_from_slice(&l.sightings.to_le_bytes());
        out.push(u8::from(l.confirmed));
        out.extend_from_slice(&l.last_seen.to_le_bytes());
    }
    for v in &ekf.state {
        out.extend_from_slice(&v.to_le_bytes());
    }
    let n = ekf.state.len();
    if ekf.covariance.len() == n * n {
        for r in 0..n {
            for v in &ekf.covariance[r * n + r..(r + 1) * n] {
                out.extend_from_slice(&v.to_le_bytes());
            }
        }
    }
    let payload = (out.len() - HEADER_LEN) as u32;
    out[12..16].copy_from_slice(&payload.to_le_bytes());
    let crc = crc32(out);
    out.extend_from_slice(&crc.to_le_bytes());
}

/// A bounds-checked reader.
struct Reader<'a> {
    b: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, field: &'static str, need: usize) -> Result<&'a [u8], DecodeError> {
        let end = self.at.checked_add(need).filter(|&e| e <= self.b.len());
        let Some(end) = end else {
            return Err(DecodeError::Truncated {
                field,
                offset: self.at,
                need,
                len: self.b.len(),
            });
        };
        let s = &self.b[self.at..end];
        self.at = end;
        Ok(s)
    }
    fn u8(&mut self, field: &'static str) -> Result<u8, DecodeError> {
        Ok(self.take(field, 1)?[0])
    }
    fn flag(&mut self, field: &'static str) -> Result<bool, DecodeError> {
        let at = self.at;
        match self.u8(field)? {
            0 => Ok(false),
            1 => Ok(true),
            _ => Err(DecodeError::Field {
                field,
                offset: at,
                why: "a flag must be 0 or 1",
            }),
        }
    }
    fn u32(&mut self, field: &'static str) -> Result<u32, DecodeError> {
        let s = self.take(field, 4)?;
        Ok(u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
    }
    fn u64(&mut self, field: &'static str) -> Result<u64, DecodeError> {
        let s = self.take(field, 8)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(s);
        Ok(u64::from_le_bytes(a))
    }
    fn f64(&mut self, field: &'static str) -> Result<f64, DecodeError> {
        Ok(f64::from_bits(self.u64(field)?))
    }
    fn opt_f64(&mut self, field: &'static str) -> Result<Option<f64>, DecodeError> {
        let some = self.flag(field)?;
        let v = self.f64(field)?;
        Ok(some.then_some(v))
    }
    fn string(&mut self, field: &'static str) -> Result<String, DecodeError> {
        let len = usize::from(self.u8(field)?);
        let at = self.at;
        let s = self.take(field, len)?;
        String::from_utf8(s.to_vec()).map_err(|_| DecodeError::Field {
            field,
            offset: at,
            why: "not UTF-8",
        })
    }
}

/// Decodes a checkpoint: magic, version, length and CRC first, then the fields. Checks the
/// structure only (lengths, flags); whether the state is a usable one is
/// [`crate::Ekf::restore`]'s and whether the checkpoint is recent and ours the node's.
pub fn decode(bytes: &[u8]) -> Result<Checkpoint, DecodeError> {
    let mut r = Reader { b: bytes, at: 0 };
    let magic = r.take("magic", 8)?;
    if magic != MAGIC {
        let mut got = [0u8; 8];
        got.copy_from_slice(magic);
        return Err(DecodeError::BadMagic { got });
    }
    let version = u16::from_le_bytes([r.u8("version")?, r.u8("version")?]);
    if version != FORMAT_VERSION {
        return Err(DecodeError::Version { got: version });
    }
    r.take("reserved", 2)?;
    let payload = r.u32("payload length")? as usize;
    let actual = bytes.len().saturating_sub(HEADER_LEN + 4);
    if bytes.len() < HEADER_LEN + 4 || payload != actual {
        return Err(DecodeError::Length {
            header: payload,
            actual,
        });
    }
    let body_end = HEADER_LEN + payload;
    let stored = u32::from_le_bytes([
        bytes[body_end],
        bytes[body_end + 1],
        bytes[body_end + 2],
        bytes[body_end + 3],
    ]);
    let computed = crc32(&bytes[..body_end]);
    if stored != computed {
        return Err(DecodeError::Checksum { stored, computed });
    }
    let mut r = Reader {
        b: &bytes[..body_end],
        at: HEADER_LEN,
    };
    let domain = r.string("domain")?;
    let boot_id = r.string("boot id")?;
    let written_ns = r.u64("written")?;
    let wheel_radius_m = r.f64("wheel radius")?;
    let half_track_m = r.f64("half track")?;
    let filter_base_ns = r.u64("filter time base")?;
    let odometry = if r.flag("odometry")? {
        Some(OdometryMark {
            position_rad: [
                r.f64("right wheel position")?,
                r.f64("left wheel position")?,
            ],
            origin_ns: r.u64("odometry origin")?,
            seq: r.u64("odometry seq")?,
        })
    } else {
        None
    };
    let next_id = r.u32("next landmark id")?;
    let last_t = r.opt_f64("last time")?;
    let last_association_t = r.opt_f64("last association time")?;
    let at = r.at;
    let m = r.u32("landmark count")? as usize;
    if m > MAX_CHECKPOINT_LANDMARKS {
        return Err(DecodeError::Field {
            field: "landmark count",
            offset: at,
            why: "more than 1000 landmarks",
        });
    }
    let n = 3 + 2 * m;
    // Everything that follows has a known size: check it before allocating for it.
    let rest = m * 22 + n * 8 + n * (n + 1) / 2 * 8;
    if r.b.len() - r.at != rest {
        return Err(DecodeError::Field {
            field: "landmark count",
            offset: at,
            why: "the landmarks, state and covariance it implies do not fill the payload",
        });
    }
    let mut landmarks = Vec::with_capacity(m);
    for _ in 0..m {
        let id = r.u32("landmark id")?;
        let has_tag = r.flag("landmark tag")?;
        let tag = r.u32("landmark tag")?;
        let sightings = r.u32("landmark sightings")?;
        let confirmed = r.flag("landmark confirmed")?;
        let last_seen = r.f64("landmark last seen")?;
        landmarks.push(LandmarkRecord {
            id,
            tag: has_tag.then_some(tag),
            sightings,
            confirmed,
            last_seen,
        });
    }
    let mut state = Vec::with_capacity(n);
    for _ in 0..n {
        state.push(r.f64("state")?);
    }
    let mut covariance = vec![0.0; n * n];
    for row in 0..n {
        for col in row..n {
            let v = r.f64("covariance")?;
            covariance[row * n + col] = v;
            covariance[col * n + row] = v;
        }
    }
    Ok(Checkpoint {
        identity: Identity {
            domain,
            boot_id,
            wheel_radius_m,
            half_track_m,
        },
        written_ns,
        filter_base_ns,
        odometry,
        ekf: EkfSnapshot {
            state,
            covariance,
            landmarks,
            next_id,
            last_t,
            last_association_t,
        },
    })
}

/// The checkpoint's path when `estimator.checkpoint_path` is empty:
/// `agv-estimator-<domain>.ckpt` in the temporary directory (`default` for the default
/// domain), so that process sets in different domains (parallel tests) never share one.
pub fn default_path(domain: Option<&str>) -> PathBuf {
    std::env::temp_dir().join(format!(
        "agv-estimator-{}.ckpt",
        domain.filter(|d| !d.is_empty()).unwrap_or("default")
    ))
}

/// The temporary file [`store`] writes before the rename: the path with `.tmp` appended.
pub fn temporary_path(path: &Path) -> PathBuf {
    let mut s = path.as_os_str().to_owned();
    s.push(".tmp");
    PathBuf::from(s)
}

/// Writes `bytes` to `tmp` and renames it to `path`: atomic (a reader sees the old file or
/// the new one), and kept by the kernel once the call returns, whatever happens to the
/// process. No fsync (see the [module](self) documentation).
pub fn store(path: &Path, tmp: &Path, bytes: &[u8]) -> std::io::Result<()> {
    std::fs::write(tmp, bytes)?;
    std::fs::rename(tmp, path)
}

/// What [`load`] found at a checkpoint's path.
#[derive(Debug)]
pub enum Loaded {
    /// No file: a first start.
    Missing,
    /// A file that could not be read.
    Unreadable(std::io::Error),
    /// The file's bytes (to [`decode`]).
    Bytes(Vec<u8>),
}

/// Reads the checkpoint at `path`.
pub fn load(path: &Path) -> Loaded {
    match std::fs::read(path) {
        Ok(b) => Loaded::Bytes(b),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Loaded::Missing,
        Err(e) => Loaded::Unreadable(e),
    }
}

/// The kernel's boot id, empty when it cannot be read.
pub fn boot_id() -> String {
    std::fs::read_to_string("/proc/sys/kernel/random/boot_id")
        .map(|s| s.trim().to_string())
        .unwrap_or_default()
}

#[cfg(test)]
mod test {
    use super::*;

    fn sample() -> (Identity, EkfSnapshot, OdometryMark) {
        let id = Identity {
            domain: "t1".into(),
            boot_id: "0d6c3a0e-6a8f-4c43-9a59-5b1c3d2e1f00".into(),
            wheel_radius_m: 0.09,
            half_track_m: 0.3,
        };
        let n = 5;
        let mut cov = vec![0.0; n * n];
        for r in 0..n {
            for c in 0..n {
                cov[r * n + c] = if r == c { 0.01 * (r + 1) as f64 } else { 0.001 };
            }
        }
        let ekf = EkfSnapshot {
            state: vec![1.0, 2.0, 0.5, 4.0, -1.0],
            covariance: cov,
            landmarks: vec![LandmarkRecord {
                id: 7,
                tag: Some(3),
                sightings: 12,
                confirmed: true,
                last_seen: 4.5,
            }],
            next_id: 8,
            last_t: Some(5.0),
            last_association_t: None,
        };
        let odo = OdometryMark {
            position_rad: [12.5, -3.25],
            origin_ns: 99_000_000_000,
            seq: 4711,
        };
        (id, ekf, odo)
    }

    #[test]
    fn crc32_of_the_check_string() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
    }

    #[test]
    fn a_checkpoint_round_trips() {
        let (id, ekf, odo) = sample();
        let mut out = Vec::new();
        encode(&id, 123, 456, Some(&odo), &ekf, &mut out);
        assert_eq!(&out[..8], b"AGVEKFCK");
        let c = decode(&out).unwrap();
        assert_eq!(c.identity, id);
        assert_eq!((c.written_ns, c.filter_base_ns), (123, 456));
        assert_eq!(c.odometry, Some(odo));
        assert_eq!(c.ekf, ekf);
    }

    #[test]
    fn every_truncation_and_every_flipped_byte_is_refused() {
        let (id, ekf, odo) = sample();
        let mut out = Vec::new();
        encode(&id, 1, 2, Some(&odo), &ekf, &mut out);
        for len in 0..out.len() {
            assert!(decode(&out[..len]).is_err(), "truncated to {len}");
        }
        for i in 0..out.len() {
            let mut b = out.clone();
            b[i] ^= 0x10;
            assert!(decode(&b).is_err(), "byte {i} flipped");
        }
    }

    #[test]
    fn errors_say_what_failed() {
        let (id, ekf, _) = sample();
        let mut out = Vec::new();
        encode(&id, 1, 2, None, &ekf, &mut out);
        let mut b = out.clone();
        b[8] = 9;
        assert_eq!(decode(&b), Err(DecodeError::Version { got: 9 }));
        let mut b = out.clone();
        let last = b.len() - 10;
        b[last] ^= 1;
        assert!(matches!(decode(&b), Err(DecodeError::Checksum { .. })));
        assert!(matches!(
            decode(b"GARBAGE!........"),
            Err(DecodeError::BadMagic { .. })
        ));
        let text = decode(&b).unwrap_err().to_string();
        assert!(text.contains("CRC-32 mismatch"), "{text}");
    }

    #[test]
    fn the_default_path_is_per_domain() {
        assert_ne!(default_path(Some("a")), default_path(Some("b")));
        assert!(default_path(None).ends_with("agv-estimator-default.ckpt"));
        assert_eq!(
            temporary_path(Path::new("/x/e.ckpt")),
            PathBuf::from("/x/e.ckpt.tmp")
        );
    }
}
