//! The recording as an MCAP file for Foxglove (<https://mcap.dev/spec>), written by the
//! `mcap` crate: chunked, zstd-compressed, with message indexes and a summary.
//!
//! # The file
//!
//! ```text
//! <magic> Header  (Chunk MessageIndex*)*  DataEnd                         (data section)
//!         Schema* Channel* Statistics ChunkIndex*                          (summary section)
//!         SummaryOffset*  Footer <magic>
//! ```
//!
//! Each chunk holds about 1 MiB of records before compression ([`CHUNK_SIZE`]); the schemas
//! and channels go into the first chunk and again into the summary. Chunks
//! are compressed with zstd at its default level ([`COMPRESSION`]) on the calling thread, so
//! the same recording gives the same bytes on every machine. The CRCs (each chunk's, the data
//! section's, the summary's) are the crate's. Readers either stream the file from its start
//! or seek through the summary's chunk indexes (Python's `mcap` reader does both in the
//! tests).
//!
//! The demo's recording (`agv demo`, the paper's hall, 23 channels, about 30,500 messages):
//! written by the earlier hand-written writer (no chunks, no compression), 19,127,219 bytes
//! for 31.5 s recorded, 607 kB per recorded second; written here, 4,575,946 bytes for 31.4 s
//! recorded (19 chunks, 19.1 MB before compression), 146 kB per recorded second, 4.2 times
//! smaller. The earlier run's messages re-written here give 4,562,022 bytes; zstd level 19
//! would save another 20 % (3,672,346 bytes) for 60 times the compression time. The
//! messages stay JSON, so that the plain channels stay readable by any JSON tool (protobuf
//! was not tried).
//!
//! `agv demo --record` chooses the channels written ([`Selection`], [`McapOptions::topics`]):
//! a demo's recording with `--record plain` (the 13 `agv/v1/...` channels and the
//! command latency, what `agv replay` reads) was 3,925,534 bytes for 30.1 s (14 channels,
//! 18,639 messages, 130 kB per recorded second), and `agv replay` of it matched the live poses
//! within 3.1 mm RMS.
//!
//! # The recording's channels ([`write_recording`])
//!
//! One plain channel per topic, named by its service name (`agv/v1/pose_estimate`, ...),
//! schema encoding `jsonschema` (named `agv.v1.PoseEstimate`, derived from the JSON the
//! channel carries, see [`crate::json`]), message encoding `json`; `log_time` is the
//! recorder's receive time and `publish_time` the sample's `header.stamp_ns`; `sequence` is
//! the low 32 bits of `header.seq`. The ground truth is included. can-driver's command
//! receipts go on `agv-report/command_latency` (`origin_ns`, `received_ns`, `latency_us`),
//! logged at `received_ns`. Messages are written in `log_time` order (ties: receive order),
//! which for a recorder reading one monotonic clock is its receive order.
//!
//! Occupancy grids are decimated ([`McapOptions::dedupe_grids`],
//! [`McapOptions::grid_min_interval_s`]): a grid is written when its cells differ from the
//! last grid written and at least the interval (1 s by default) has passed since it; the
//! recording's last grid is always written when it differs. The planner may publish a grid on
//! every scan, and a 256 x 256 grid is 200 kB of JSON (plus 90 kB for `/grid`): written at
//! 25 Hz, a 3-minute run would make a 1.5 GB file before compression.
//!
//! With [`McapOptions::foxglove`], the same data also goes on channels with Foxglove's own
//! JSON schemas, so that its 3-D panel shows them without a plug-in (field names as in
//! Foxglove's published `jsonschema` files for `foxglove.LaserScan`, `foxglove.PoseInFrame`,
//! `foxglove.PosesInFrame`, `foxglove.FrameTransform`, `foxglove.Grid` and
//! `foxglove.SceneUpdate`):
//!
//! | topic | schema | from | frame |
//! |---|---|---|---|
//! | `/tf` | `foxglove.FrameTransform` | map -> base_link from each PoseEstimate; base_link -> laser (offset D along x) with each scan | |
//! | `/scan` | `foxglove.LaserScan` | each LaserScan (no-echo beams stay 0 m) | `laser` |
//! | `/pose/truth`, `/pose/slam`, `/pose/nav200` | `foxglove.PoseInFrame` | ground truth, PoseEstimate, NavPose with `valid` = 1 | `map` |
//! | `/path` | `foxglove.PosesInFrame` | each Path, headings along its segments | `map` |
//! | `/grid` | `foxglove.Grid` | each grid written (one `uint8` field `occupancy`: 0 free, 100 occupied, 255 unknown; `data` base64, as JSON carries bytes) | `map` |
//! | `/safety/field` | `foxglove.SceneUpdate` | each SafetyField: the protective (red, thick while stopped), warning (amber) and turning-on-the-spot outlines ([`crate::safety::FieldGeometry`], [`McapOptions::field`]), entity `field` | `base_link` |
//! | `/walkers` | `foxglove.SceneUpdate` | each WalkerTruth: a 1.7 m cylinder of each walker's bounding radius, entity `walker-I` | `map` |
//!
//! Foxglove's `timestamp` is the sample's sensor time, `header.origin_ns` (the truth's
//! `stamp_ns`), so the transform looked up for a scan is the SLAM pose of that time.
//!
//! # Reading it back
//!
//! With the same crate: [`::mcap::MessageStream`] over the file's bytes gives every message
//! with its channel and schema, [`::mcap::Summary::read`] the statistics and the chunk
//! indexes.

use std::collections::BTreeMap;
use std::io::{self, Write};

use agv_ipc_types::{
    DriveStatus, Goal, NavPose, PoseEstimate, SafetyField, WheelCommand, WheelOdometry,
    rig::GroundTruth, rig::WalkerTruth,
};
use serde_json::{Value, json};

use crate::foxglove::{
    self as fox, PLAIN, frame_transform as fox_transform, json_bytes, plain_examples, pose_in_frame,
};
use crate::json::{ToJson, schema_of};
use crate::recording::Recording;

pub use ::mcap::MAGIC;

/// The chunks' compression, as the chunk records name it.
pub const COMPRESSION: &str = "zstd";

/// Target size of a chunk's records before compression, bytes.
pub const CHUNK_SIZE: u64 = 1024 * 1024;

/// Why an MCAP file could not be written.
#[derive(Debug)]
pub enum McapError {
    /// Creating or writing the output failed.
    Io(io::Error),
    /// The `mcap` crate refused a record or could not write it.
    Mcap(::mcap::McapError),
}

impl std::fmt::Display for McapError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            McapError::Io(e) => write!(f, "MCAP: write failed: {e}"),
            // The crate's I/O error says only that there was one: add the cause.
            McapError::Mcap(::mcap::McapError::Io(e)) => write!(f, "MCAP: write failed: {e}"),
            McapError::Mcap(e) => write!(f, "MCAP: {e}"),
        }
    }
}

impl std::error::Error for McapError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            McapError::Io(e) => Some(e),
            McapError::Mcap(e) => Some(e),
        }
    }
}

impl From<io::Error> for McapError {
    fn from(e: io::Error) -> Self {
        McapError::Io(e)
    }
}

impl From<::mcap::McapError> for McapError {
    fn from(e: ::mcap::McapError) -> Self {
        McapError::Mcap(e)
    }
}

/// The channel of can-driver's command receipts (the chain's latency).
pub const LATENCY_TOPIC: &str = "agv-report/command_latency";

/// Every channel a recording can have, by topic, in the file's order: the plain
/// `agv/v1/...` channels, [`LATENCY_TOPIC`], the Foxglove ones.
pub fn recording_topics() -> Vec<&'static str> {
    PLAIN
        .iter()
        .map(|(t, _)| *t)
        .chain([LATENCY_TOPIC])
        .chain(fox::CHANNELS.iter().map(|(t, _)| *t))
        .collect()
}

/// Which of a recording's channels are written (`agv demo --record`).
///
/// Parsed from a comma-separated list, applied in order: `all` (every channel), `plain` (the
/// `agv/v1/...` channels and [`LATENCY_TOPIC`]: what `agv replay` reads), `foxglove` (`/tf`,
/// `/scan`, ...: what Foxglove's panels show), a channel's topic as in
/// [`recording_topics`] (`agv/v1/laser_scan`, `/scan`), or a plain channel's short name
/// (`laser_scan`); an item prefixed with `-` is taken out (a list that starts with one starts
/// from `all`). `none` alone: no channel (and `agv demo` writes no file).
///
/// ```
/// use agv_report::mcap::Selection;
/// let s: Selection = "plain,-laser_scan,/scan".parse().unwrap();
/// assert!(s.includes("agv/v1/pose_estimate") && s.includes("/scan"));
/// assert!(!s.includes("agv/v1/laser_scan") && !s.includes("/tf"));
/// let s: Selection = "-/grid,-occupancy_grid".parse().unwrap();
/// assert!(s.includes("/tf") && !s.includes("/grid"));
/// assert!("scans".parse::<Selection>().unwrap_err().to_string().contains("`scans`"));
/// ```
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum Selection {
    /// Every channel.
    #[default]
    All,
    /// Only these topics.
    Only(std::collections::BTreeSet<String>),
}

impl Selection {
    /// Whether the channel of `topic` is written.
    pub fn includes(&self, topic: &str) -> bool {
        match self {
            Selection::All => true,
            Selection::Only(t) => t.contains(topic),
        }
    }

    /// No channel at all.
    pub fn is_empty(&self) -> bool {
        matches!(self, Selection::Only(t) if t.is_empty())
    }
}

/// An item of a [`Selection`] that names no channel.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SelectionError {
    /// The item as given.
    pub item: String,
}

impl std::fmt::Display for SelectionError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "`{}` is not a recording channel: give all, plain, foxglove, none, or channels (-CHANNEL to leave one out) of: {}",
            self.item,
            recording_topics().join(", ")
        )
    }
}

impl std::error::Error for SelectionError {}

impl std::str::FromStr for Selection {
    type Err = SelectionError;

    fn from_str(spec: &str) -> Result<Selection, SelectionError> {
        let all = recording_topics();
        let items: Vec<&str> = spec.split(',').map(str::trim).collect();
        if items == ["none"] {
            return Ok(Selection::Only(Default::default()));
        }
        let mut set: std::collections::BTreeSet<&str> =
            if items.first().is_some_and(|i| i.starts_with('-')) {
                all.iter().copied().collect()
            } else {
                Default::default()
            };
        for item in items {
            let (remove, name) = match item.strip_prefix('-') {
                Some(n) => (true, n),
                None => (false, item),
            };
            let group: Vec<&str> = match name {
                "all" => all.clone(),
                "plain" => all
                    .iter()
                    .copied()
                    .filter(|t| !t.starts_with('/'))
                    .collect(),
                "foxglove" => fox::CHANNELS.iter().map(|(t, _)| *t).collect(),
                _ => match all.iter().find(|t| {
                    **t == name || t.strip_prefix(agv_ipc_types::service::PREFIX) == Some(name)
                }) {
                    Some(t) => vec![*t],
                    None => {
                        return Err(SelectionError {
                            item: item.to_string(),
                        });
                    }
                },
            };
            for t in group {
                if remove {
                    set.remove(t);
                } else {
                    set.insert(t);
                }
            }
        }
        if set.len() == all.len() {
            return Ok(Selection::All);
        }
        Ok(Selection::Only(set.into_iter().map(String::from).collect()))
    }
}

/// What [`write_recording`] wrote.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct McapStats {
    /// Bytes in the file.
    pub bytes: u64,
    /// Message records.
    pub messages: u64,
    /// Schemas.
    pub schemas: u16,
    /// Channels.
    pub channels: u32,
    /// Chunks (each compressed with [`COMPRESSION`]).
    pub chunks: u32,
    /// The chunks' records before compression, bytes.
    pub uncompressed_chunk_bytes: u64,
    /// Earliest message `log_time` (0 with no message).
    pub message_start_time: u64,
    /// Latest message `log_time` (0 with no message).
    pub message_end_time: u64,
}

/// Counts the bytes written through it.
struct Counting<W> {
    inner: W,
    bytes: u64,
}

impl<W: Write> Write for Counting<W> {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.bytes += n as u64;
        Ok(n)
    }
    fn flush(&mut self) -> io::Result<()> {
        self.inner.flush()
    }
}

/// The `mcap` crate's writer on a plain [`Write`] (no seeking: each chunk is assembled in
/// memory, then written).
struct Out<W: Write> {
    w: ::mcap::Writer<::mcap::write::NoSeek<Counting<W>>>,
    topics: Selection,
}

/// The channel id [`Out::add_channel`] gives a channel left out of the selection: its
/// messages are not written.
const NOT_RECORDED: u16 = u16::MAX;

impl<W: Write> Out<W> {
    fn new(out: W, library: &str, topics: Selection) -> Result<Self, McapError> {
        let opts = ::mcap::WriteOptions::new()
            .compression(Some(::mcap::Compression::Zstd))
            .compression_threads(0)
            .chunk_size(Some(CHUNK_SIZE))
            .disable_seeking(true)
            .library(library);
        let w = opts.create(::mcap::write::NoSeek::new(Counting {
            inner: out,
            bytes: 0,
        }))?;
        Ok(Out { w, topics })
    }

    fn add_schema(&mut self, name: &str, encoding: &str, data: &[u8]) -> Result<u16, McapError> {
        Ok(self.w.add_schema(name, encoding, data)?)
    }

    fn add_channel(&mut self, schema_id: u16, topic: &str) -> Result<u16, McapError> {
        if !self.topics.includes(topic) {
            return Ok(NOT_RECORDED);
        }
        Ok(self
            .w
            .add_channel(schema_id, topic, "json", &BTreeMap::new())?)
    }

    fn write_message(
        &mut self,
        channel: u16,
        sequence: u32,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) -> Result<(), McapError> {
        if channel == NOT_RECORDED {
            return Ok(());
        }
        let header = ::mcap::records::MessageHeader {
            channel_id: channel,
            sequence,
            log_time,
            publish_time,
        };
        Ok(self.w.write_to_known_channel(&header, data)?)
    }

    fn finish(mut self) -> Result<(W, McapStats), McapError> {
        let summary = self.w.finish()?;
        let mut counting = self.w.into_inner().into_inner();
        counting.flush()?;
        let s = summary.stats.unwrap_or_default();
        let stats = McapStats {
            bytes: counting.bytes,
            messages: s.message_count,
            schemas: s.schema_count,
            channels: s.channel_count,
            chunks: s.chunk_count,
            uncompressed_chunk_bytes: summary
                .chunk_indexes
                .iter()
                .map(|c| c.uncompressed_size)
                .sum(),
            message_start_time: s.message_start_time,
            message_end_time: s.message_end_time,
        };
        Ok((counting.inner, stats))
    }
}

/// What [`write_recording`] writes besides the plain channels.
#[derive(Debug, Clone, PartialEq)]
pub struct McapOptions {
    /// Also write the channels with Foxglove's schemas (see the [module documentation](self)).
    pub foxglove: bool,
    /// Write an occupancy grid only when its cells differ from the previous one written.
    pub dedupe_grids: bool,
    /// Least time between two grids written, s (by their receive times; 0: no limit). The
    /// recording's last grid is written regardless when it differs from the one before.
    pub grid_min_interval_s: f64,
    /// Distance D of the laser scanner forward of base_link, m (the base_link -> laser
    /// transform). The paper's vehicle: 0.35 m.
    pub laser_offset_m: f64,
    /// The protective field's geometry, to draw its outline on `/safety/field` (Foxglove);
    /// `None`: the paper's vehicle with `[safety]`'s defaults.
    pub field: Option<crate::safety::FieldGeometry>,
    /// Which channels are written ([`Selection`]; every one by default). A channel left out
    /// is not in the file at all (no channel record, no message).
    pub topics: Selection,
}

impl Default for McapOptions {
    fn default() -> Self {
        McapOptions {
            foxglove: true,
            dedupe_grids: true,
            grid_min_interval_s: 1.0,
            laser_offset_m: 0.35,
            field: None,
            topics: Selection::All,
        }
    }
}

/// A message to write: the recording's samples, merged back into receive order.
enum Item<'a> {
    Truth(&'a GroundTruth),
    Odom(&'a WheelOdometry),
    Pose(&'a PoseEstimate),
    Nav(&'a NavPose),
    Scan(&'a crate::recording::ScanRecord),
    Map(&'a crate::recording::MapRecord),
    Path(&'a crate::recording::PathRecord),
    Goal(&'a Goal),
    Cmd(&'a WheelCommand),
    Drive(&'a DriveStatus),
    Grid(&'a crate::recording::GridRecord),
    Field(&'a SafetyField),
    Walkers(&'a WalkerTruth),
    Receipt(u64, u64),
}

/// Channel ids of the recording's file.
struct Channels {
    plain: [u16; PLAIN.len()],
    latency: u16,
    fox: Option<FoxChannels>,
}

struct FoxChannels {
    tf: u16,
    scan: u16,
    truth: u16,
    slam: u16,
    nav: u16,
    path: u16,
    grid: u16,
    field: u16,
    walkers: u16,
}

fn add_channels<W: Write>(w: &mut Out<W>, opts: &McapOptions) -> Result<Channels, McapError> {
    let examples = plain_examples();
    let mut plain = [0u16; PLAIN.len()];
    for (i, ((topic, name), example)) in PLAIN.iter().zip(examples.iter()).enumerate() {
        let schema = w.add_schema(name, "jsonschema", &json_bytes(&schema_of(name, example)))?;
        plain[i] = w.add_channel(schema, topic)?;
    }
    let latency_example = json!({ "origin_ns": 0u64, "received_ns": 0u64, "latency_us": 0.0 });
    let schema = w.add_schema(
        "agv_report.CommandLatency",
        "jsonschema",
        &json_bytes(&schema_of("agv_report.CommandLatency", &latency_example)),
    )?;
    let latency = w.add_channel(schema, LATENCY_TOPIC)?;
    let fox = if opts.foxglove {
        let mut schema = |name: &str| -> Result<u16, McapError> {
            w.add_schema(name, "jsonschema", &json_bytes(&fox::schema(name)))
        };
        let tf_s = schema("foxglove.FrameTransform")?;
        let scan_s = schema("foxglove.LaserScan")?;
        let pose_s = schema("foxglove.PoseInFrame")?;
        let poses_s = schema("foxglove.PosesInFrame")?;
        let grid_s = schema("foxglove.Grid")?;
        let scene_s = schema("foxglove.SceneUpdate")?;
        Some(FoxChannels {
            tf: w.add_channel(tf_s, "/tf")?,
            scan: w.add_channel(scan_s, "/scan")?,
            truth: w.add_channel(pose_s, "/pose/truth")?,
            slam: w.add_channel(pose_s, "/pose/slam")?,
            nav: w.add_channel(pose_s, "/pose/nav200")?,
            path: w.add_channel(poses_s, "/path")?,
            grid: w.add_channel(grid_s, "/grid")?,
            field: w.add_channel(scene_s, "/safety/field")?,
            walkers: w.add_channel(scene_s, "/walkers")?,
        })
    } else {
        None
    };
    Ok(Channels {
        plain,
        latency,
        fox,
    })
}

/// Writes `rec` as an MCAP file to `out` (see the [module documentation](self)); returns the
/// output and what was written.
pub fn write_recording<W: Write>(
    out: W,
    rec: &Recording,
    opts: &McapOptions,
) -> Result<(W, McapStats), McapError> {
    let mut w = Out::new(
        out,
        concat!("agv-report ", env!("CARGO_PKG_VERSION")),
        opts.topics.clone(),
    )?;
    let ch = add_channels(&mut w, opts)?;

    // Merge the topics back into one stream, by log time (ties: receive order).
    let mut items: Vec<(u64, u64, Item<'_>)> = Vec::with_capacity(rec.len());
    macro_rules! take {
        ($field:ident, $variant:ident) => {
            for s in &rec.$field {
                items.push((s.order, s.recv_ns, Item::$variant(&s.sample)));
            }
        };
    }
    take!(ground_truth, Truth);
    take!(wheel_odometry, Odom);
    take!(pose_estimate, Pose);
    take!(nav_pose, Nav);
    take!(laser_scan, Scan);
    take!(landmark_map, Map);
    take!(path, Path);
    take!(goal, Goal);
    take!(wheel_command, Cmd);
    take!(drive_status, Drive);
    take!(occupancy_grid, Grid);
    take!(safety_field, Field);
    take!(walker_truth, Walkers);
    for r in &rec.command_receipts {
        items.push((
            r.order,
            r.received_ns,
            Item::Receipt(r.origin_ns, r.received_ns),
        ));
    }
    items.sort_unstable_by_key(|(order, log_time, _)| (*log_time, *order));

    let mut last_grid: Option<(&crate::recording::GridRecord, u64)> = None;
    let grid_interval_ns = if opts.grid_min_interval_s.is_finite() {
        opts.grid_min_interval_s.max(0.0) * 1e9
    } else {
        0.0
    };
    let mut receipt_seq = 0u32;
    let field_geometry = opts.field.unwrap_or_default();
    for (_, recv, item) in items {
        let seq = |h: &agv_ipc_types::Header| h.seq as u32;
        match item {
            Item::Truth(s) => {
                w.write_message(
                    ch.plain[0],
                    seq(&s.header),
                    recv,
                    s.header.stamp_ns,
                    &json_bytes(&s.to_json()),
                )?;
                if let Some(f) = &ch.fox {
                    let m = pose_in_frame(s.header.stamp_ns, "map", s.x, s.y, s.theta);
                    w.write_message(
                        f.truth,
                        seq(&s.header),
                        recv,
                        s.header.stamp_ns,
                        &json_bytes(&m),
                    )?;
                }
            }
            Item::Odom(s) => {
                w.write_message(
                    ch.plain[1],
                    seq(&s.header),
                    recv,
                    s.header.stamp_ns,
                    &json_bytes(&s.to_json()),
                )?;
            }
            Item::Pose(s) => {
                w.write_message(
                    ch.plain[2],
                    seq(&s.header),
                    recv,
                    s.header.stamp_ns,
                    &json_bytes(&s.to_json()),
                )?;
                if let Some(f) = &ch.fox {
                    let t = s.header.origin_ns;
                    let m = pose_in_frame(t, "map", s.x, s.y, s.theta);
                    w.write_message(
                        f.slam,
                        seq(&s.header),
                        recv,
                        s.header.stamp_ns,
                        &json_bytes(&m),
                    )?;
                    let tf = fox_transform(t, "map", "base_link", s.x, s.y, s.theta);
                    w.write_message(
                        f.tf,
                        seq(&s.header),
                        recv,
                        s.header.stamp_ns,
                        &json_bytes(&tf),
                    )?;
                }
            }
            Item::Nav(s) => {
                w.write_message(
                    ch.plain[3],
                    seq(&s.header),
                    recv,
                    s.header.stamp_ns,
                    &json_bytes(&s.to_json()),
                )?;
                if let (Some(f), 1) = (&ch.fox, s.valid) {
                    let m = pose_in_frame(s.header.origin_ns, "map", s.x, s.y, s.theta);
                    w.write_message(
                        f.nav,
                        seq(&s.header),
                        recv,
                        s.header.stamp_ns,
                        &json_bytes(&m),
                    )?;
                }
            }
            Item::Scan(s) => {
                let full = s.expand();
                w.write_message(
                    ch.plain[4],
                    seq(&s.header),
                    recv,
                    s.header.stamp_ns,
                    &json_bytes(&full.to_json()),
                )?;
                if let Some(f) = &ch.fox {
                    let t = s.header.origin_ns;
                    let tf = fox_transform(t, "base_link", "laser", opts.laser_offset_m, 0.0, 0.0);
                    w.write_message(
                        f.tf,
                        seq(&s.header),
                        recv,
                        s.header.stamp_ns,
                        &json_bytes(&tf),
                    )?;
                    if s.beams_kept {
                        let m = fox::laser_scan(
                            t,
                            s.start_angle_rad,
                            s.angle_step_rad,
                            &s.ranges,
                            &s.intensities,
                        );
                        w.write_message(
                            f.scan,
                            seq(&s.header),
                            recv,
                            s.header.stamp_ns,
                            &json_bytes(&m),
                        )?;
                    }
                }
            }
            Item::Map(s) => {
                w.write_message(
                    ch.plain[5],
                    seq(&s.header),
                    recv,
                    s.header.stamp_ns,
                    &json_bytes(&s.expand().to_json()),
                )?;
            }
            Item::Path(s) => {
                w.write_message(
                    ch.plain[6],
                    seq(&s.header),
                    recv,
                    s.header.stamp_ns,
                    &json_bytes(&s.expand().to_json()),
                )?;
                if let Some(f) = &ch.fox {
                    let m = fox::path_poses(s.header.stamp_ns, &s.points, s.goal_theta);
                    w.write_message(
                        f.path,
                        seq(&s.header),
                        recv,
                        s.header.stamp_ns,
                        &json_bytes(&m),
                    )?;
                }
            }
            Item::Goal(s) => {
                w.write_message(
                    ch.plain[7],
                    seq(&s.header),
                    recv,
                    s.header.stamp_ns,
                    &json_bytes(&s.to_json()),
                )?;
            }
            Item::Cmd(s) => {
                w.write_message(
                    ch.plain[8],
                    seq(&s.header),
                    recv,
                    s.header.stamp_ns,
                    &json_bytes(&s.to_json()),
                )?;
            }
            Item::Drive(s) => {
                w.write_message(
                    ch.plain[9],
                    seq(&s.header),
                    recv,
                    s.header.stamp_ns,
                    &json_bytes(&s.to_json()),
                )?;
            }
            Item::Grid(s) => {
                if opts.dedupe_grids && last_grid.is_some_and(|(g, _)| g.same_cells(s)) {
                    continue;
                }
                let is_last = rec
                    .occupancy_grid
                    .last()
                    .is_some_and(|g| std::ptr::eq(&g.sample, s));
                let too_soon = last_grid
                    .is_some_and(|(_, t)| (recv.saturating_sub(t) as f64) < grid_interval_ns);
                if too_soon && !is_last {
                    continue;
                }
                last_grid = Some((s, recv));
                let full = s.expand();
                w.write_message(
                    ch.plain[10],
                    seq(&s.header),
                    recv,
                    s.header.stamp_ns,
                    &json_bytes(&full.to_json()),
                )?;
                if let Some(f) = &ch.fox {
                    let m = fox::grid(
                        s.header.stamp_ns,
                        s.origin_x,
                        s.origin_y,
                        s.resolution_m,
                        s.width,
                        full.cells(),
                    );
                    w.write_message(
                        f.grid,
                        seq(&s.header),
                        recv,
                        s.header.stamp_ns,
                        &json_bytes(&m),
                    )?;
                }
            }
            Item::Field(s) => {
                w.write_message(
                    ch.plain[11],
                    seq(&s.header),
                    recv,
                    s.header.stamp_ns,
                    &json_bytes(&s.to_json()),
                )?;
                if let Some(f) = &ch.fox {
                    let m = fox::field_update(s, &field_geometry);
                    w.write_message(
                        f.field,
                        seq(&s.header),
                        recv,
                        s.header.stamp_ns,
                        &json_bytes(&m),
                    )?;
                }
            }
            Item::Walkers(s) => {
                w.write_message(
                    ch.plain[12],
                    seq(&s.header),
                    recv,
                    s.header.stamp_ns,
                    &json_bytes(&s.to_json()),
                )?;
                if let Some(f) = &ch.fox {
                    let m = fox::walkers_update(s);
                    w.write_message(
                        f.walkers,
                        seq(&s.header),
                        recv,
                        s.header.stamp_ns,
                        &json_bytes(&m),
                    )?;
                }
            }
            Item::Receipt(origin, received) => {
                let latency_us = if received >= origin {
                    Value::from((received - origin) as f64 / 1e3)
                } else {
                    Value::Null
                };
                let m = json!({ "origin_ns": origin, "received_ns": received, "latency_us": latency_us });
                w.write_message(ch.latency, receipt_seq, received, received, &json_bytes(&m))?;
                receipt_seq = receipt_seq.wrapping_add(1);
            }
        }
    }
    w.finish()
}

/// Writes `rec` as an MCAP file at `path` (created or truncated).
pub fn write_recording_file(
    path: &std::path::Path,
    rec: &Recording,
    opts: &McapOptions,
) -> Result<McapStats, McapError> {
    let file = std::fs::File::create(path)?;
    let (_, stats) = write_recording(io::BufWriter::new(file), rec, opts)?;
    Ok(stats)
}
