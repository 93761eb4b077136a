//! The live view: the vehicle's topics in Foxglove while it runs, over Foxglove's WebSocket
//! protocol (the `foxglove` crate's server, behind a front that accepts the protocol under both
//! its names, `foxglove.websocket.v1` and `foxglove.sdk.v1`: [`subprotocol`]), with the same channels
//! and schemas as the recording (`agv_report::foxglove`, `agv_report::mcap`).
//!
//! The process's core, without sockets: [`channels`] lists the channels it
//! advertises (13 plain `agv/v1/...` channels of each sample's JSON, then the 9 Foxglove
//! ones: `/tf`, `/scan`, `/pose/truth`, `/pose/slam`, `/pose/nav200`, `/path`, `/grid`,
//! `/safety/field`, `/walkers`) and [`Converter::convert`] turns one sample into the messages
//! of those channels, asking its [`Sink`] first whether anyone is subscribed to a channel so
//! that nothing is serialised for nobody. Around it, the process's pieces: [`server`] (the
//! `foxglove` WebSocket server, its tokio runtime, the [`front`] and the advertised channels)
//! and [`process`] (the shared-memory polling subscribers looked at 50 times a second, the counters, the summary,
//! SIGTERM/SIGINT); the `live-view` binary reads its arguments and calls them.
//!
//! It only subscribes: a subscriber's queue overwrites its oldest sample when the live view
//! falls behind (the publisher never waits), and the server drops a client's oldest queued
//! message when the client falls behind; both are counted, neither reaches the vehicle.
//!
//! Occupancy grids (200 kB of JSON for 256 x 256 cells) are sent at most once per
//! [`Converter::grid_min_interval_ns`] of their stamps (1 s by default), the newest one:
//! a client that connects gets the grid within that interval.
//!
//! ```
//! use agv_ipc_types::{rig::GroundTruth, Header};
//! use agv_live_view::{Converter, Sink, channels, channel_index};
//! use agv_report::TopicSample;
//!
//! struct All(Vec<(usize, u64, Vec<u8>)>);
//! impl Sink for All {
//!     fn wants(&self, _channel: usize) -> bool { true }
//!     fn log(&mut self, channel: usize, log_time_ns: u64, data: &[u8]) {
//!         self.0.push((channel, log_time_ns, data.to_vec()));
//!     }
//! }
//! let truth = GroundTruth { header: Header { seq: 0, stamp_ns: 7, origin_ns: 7 }, x: 1.0, ..Default::default() };
//! let mut c = Converter::new(0.35, Default::default());
//! let mut sink = All(Vec::new());
//! assert_eq!(c.convert(TopicSample::GroundTruth(&truth), &mut sink), 2);
//! assert_eq!(channels()[sink.0[0].0].topic, "agv/v1/ground_truth");
//! assert_eq!(sink.0[1].0, channel_index("/pose/truth").unwrap());
//! ```

#![deny(missing_docs)]
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

pub mod front;
pub mod process;
pub mod server;
pub mod subprotocol;

use agv_report::TopicSample;
use agv_report::foxglove::{self as fox, CHANNELS, PLAIN, json_bytes};
use agv_report::json::ToJson;
use agv_report::safety::FieldGeometry;

/// One channel the live view advertises.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelSpec {
    /// The topic (`agv/v1/...` for a plain channel, `/scan`, ... for a Foxglove one).
    pub topic: &'static str,
    /// The schema's name (`agv.v1.LaserScan`, `foxglove.LaserScan`, ...).
    pub schema_name: &'static str,
    /// The schema, a JSON Schema (encoding `jsonschema`); messages are `json`.
    pub schema: Vec<u8>,
}

/// The channels, as the recording names them: the plain ones in
/// [`agv_report::foxglove::PLAIN`]'s order, then the Foxglove ones in
/// [`agv_report::foxglove::CHANNELS`]'s. A message's channel is an index into this list.
pub fn channels() -> Vec<ChannelSpec> {
    let examples = fox::plain_examples();
    let plain = PLAIN
        .iter()
        .zip(examples.iter())
        .map(|(&(topic, name), example)| ChannelSpec {
            topic,
            schema_name: name,
            schema: json_bytes(&agv_report::json::schema_of(name, example)),
        });
    let foxglove = CHANNELS.iter().map(|&(topic, name)| ChannelSpec {
        topic,
        schema_name: name,
        schema: json_bytes(&fox::schema(name)),
    });
    plain.chain(foxglove).collect()
}

/// The index in [`channels`] of `topic`, `None` for a topic not served.
pub fn channel_index(topic: &str) -> Option<usize> {
    PLAIN
        .iter()
        .map(|(t, _)| *t)
        .chain(CHANNELS.iter().map(|(t, _)| *t))
        .position(|t| t == topic)
}

/// Index of a Foxglove channel: its position in [`CHANNELS`] after the plain channels.
const fn fox_channel(i: usize) -> usize {
    PLAIN.len() + i
}
const TF: usize = fox_channel(0);
const SCAN: usize = fox_channel(1);
const TRUTH: usize = fox_channel(2);
const SLAM: usize = fox_channel(3);
const NAV: usize = fox_channel(4);
const PATH: usize = fox_channel(5);
const GRID: usize = fox_channel(6);
const FIELD: usize = fox_channel(7);
const WALKERS: usize = fox_channel(8);

/// Where the converted messages go (the WebSocket server's channels in the process).
pub trait Sink {
    /// Whether a message on `channel` would reach anyone (false: it is not built).
    fn wants(&self, channel: usize) -> bool;
    /// One message on `channel`, JSON, logged at `log_time_ns` (the sample's stamp).
    fn log(&mut self, channel: usize, log_time_ns: u64, data: &[u8]);
}

/// Turns samples into channel messages (see the [crate documentation](crate)).
#[derive(Debug, Clone)]
pub struct Converter {
    laser_offset_m: f64,
    field: FieldGeometry,
    /// Least time between two grids sent, by their stamps, ns.
    pub grid_min_interval_ns: u64,
    last_grid_ns: Option<u64>,
    grids_skipped: u64,
}

impl Converter {
    /// A converter for a vehicle whose laser is `laser_offset_m` forward of base_link (the
    /// base_link -> laser transform) and whose protective field is `field`.
    pub fn new(laser_offset_m: f64, field: FieldGeometry) -> Self {
        Converter {
            laser_offset_m: if laser_offset_m.is_finite() {
                laser_offset_m
            } else {
                0.0
            },
            field,
            grid_min_interval_ns: 1_000_000_000,
            last_grid_ns: None,
            grids_skipped: 0,
        }
    }

    /// The grids not sent because one was sent less than
    /// [`Converter::grid_min_interval_ns`] before.
    pub fn grids_skipped(&self) -> u64 {
        self.grids_skipped
    }

    /// Converts `sample` into its channels' messages for `sink`, only those it
    /// [wants](Sink::wants); returns how many were logged.
    pub fn convert(&mut self, sample: TopicSample<'_>, sink: &mut impl Sink) -> usize {
        let mut n = 0;
        let mut log =
            |sink: &mut dyn SinkDyn, ch: usize, t: u64, make: &dyn Fn() -> serde_json::Value| {
                if sink.wants_dyn(ch) {
                    sink.log_dyn(ch, t, &json_bytes(&make()));
                    n += 1;
                }
            };
        let sink: &mut dyn SinkDyn = sink;
        match sample {
            TopicSample::GroundTruth(s) => {
                let t = s.header.stamp_ns;
                log(sink, 0, t, &|| s.to_json());
                log(sink, TRUTH, t, &|| {
                    fox::pose_in_frame(t, "map", s.x, s.y, s.theta)
                });
            }
            TopicSample::WheelOdometry(s) => log(sink, 1, s.header.stamp_ns, &|| s.to_json()),
            TopicSample::PoseEstimate(s) => {
                let (t, o) = (s.header.stamp_ns, s.header.origin_ns);
                log(sink, 2, t, &|| s.to_json());
                log(sink, SLAM, t, &|| {
                    fox::pose_in_frame(o, "map", s.x, s.y, s.theta)
                });
                log(sink, TF, t, &|| {
                    fox::frame_transform(o, "map", "base_link", s.x, s.y, s.theta)
                });
            }
            TopicSample::NavPose(s) => {
                let (t, o) = (s.header.stamp_ns, s.header.origin_ns);
                log(sink, 3, t, &|| s.to_json());
                if s.valid == 1 {
                    log(sink, NAV, t, &|| {
                        fox::pose_in_frame(o, "map", s.x, s.y, s.theta)
                    });
                }
            }
            TopicSample::LaserScan(s) => {
                let (t, o) = (s.header.stamp_ns, s.header.origin_ns);
                let offset = self.laser_offset_m;
                log(sink, 4, t, &|| s.to_json());
                log(sink, TF, t, &|| {
                    fox::frame_transform(o, "base_link", "laser", offset, 0.0, 0.0)
                });
                log(sink, SCAN, t, &|| {
                    fox::laser_scan(
                        o,
                        s.start_angle_rad,
                        s.angle_step_rad,
                        s.ranges(),
                        s.intensities(),
                    )
                });
            }
            TopicSample::LandmarkMap(s) => log(sink, 5, s.header.stamp_ns, &|| s.to_json()),
            TopicSample::Path(s) => {
                let t = s.header.stamp_ns;
                log(sink, 6, t, &|| s.to_json());
                log(sink, PATH, t, &|| {
                    fox::path_poses(t, s.points(), s.goal_theta)
                });
            }
            TopicSample::Goal(s) => log(sink, 7, s.header.stamp_ns, &|| s.to_json()),
            TopicSample::WheelCommand(s) => log(sink, 8, s.header.stamp_ns, &|| s.to_json()),
            TopicSample::DriveStatus(s) => log(sink, 9, s.header.stamp_ns, &|| s.to_json()),
            TopicSample::OccupancyGrid(s) => {
                let t = s.header.stamp_ns;
                let too_soon = self
                    .last_grid_ns
                    .is_some_and(|last| t >= last && t - last < self.grid_min_interval_ns);
                if too_soon || !(sink.wants_dyn(10) || sink.wants_dyn(GRID)) {
                    self.grids_skipped += u64::from(too_soon);
                    return 0;
                }
                self.last_grid_ns = Some(t);
                log(sink, 10, t, &|| s.to_json());
                log(sink, GRID, t, &|| {
                    fox::grid(
                        t,
                        s.origin_x,
                        s.origin_y,
                        s.resolution_m,
                        s.width,
                        s.cells(),
                    )
                });
            }
            TopicSample::SafetyField(s) => {
                let t = s.header.stamp_ns;
                let g = &self.field;
                log(sink, 11, t, &|| s.to_json());
                log(sink, FIELD, t, &|| fox::field_update(s, g));
            }
            TopicSample::WalkerTruth(s) => {
                let t = s.header.stamp_ns;
                log(sink, 12, t, &|| s.to_json());
                log(sink, WALKERS, t, &|| fox::walkers_update(s));
            }
        }
        n
    }
}

/// [`Sink`] as a trait object (the conversions above share one closure).
trait SinkDyn {
    fn wants_dyn(&self, channel: usize) -> bool;
    fn log_dyn(&mut self, channel: usize, log_time_ns: u64, data: &[u8]);
}

impl<S: Sink> SinkDyn for S {
    fn wants_dyn(&self, channel: usize) -> bool {
        self.wants(channel)
    }
    fn log_dyn(&mut self, channel: usize, log_time_ns: u64, data: &[u8]) {
        self.log(channel, log_time_ns, data);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use agv_ipc_types::{Header, LaserScan, OccupancyGrid, PoseEstimate};
    use serde_json::Value;

    /// Takes every channel, or only `only`.
    struct Collect {
        only: Option<usize>,
        got: Vec<(usize, u64, Value)>,
    }

    impl Sink for Collect {
        fn wants(&self, channel: usize) -> bool {
            self.only.is_none_or(|c| c == channel)
        }
        fn log(&mut self, channel: usize, log_time_ns: u64, data: &[u8]) {
            let v = serde_json::from_slice(data).expect("the message is JSON");
            self.got.push((channel, log_time_ns, v));
        }
    }

    fn all() -> Collect {
        Collect {
            only: None,
            got: Vec::new(),
        }
    }

    fn header(stamp_ns: u64, origin_ns: u64) -> Header {
        Header {
            seq: 3,
            stamp_ns,
            origin_ns,
        }
    }

    #[test]
    fn channels_are_the_recordings() {
        let ch = channels();
        assert_eq!(ch.len(), 22);
        let topics: Vec<&str> = ch.iter().map(|c| c.topic).collect();
        for t in [
            "/tf",
            "/scan",
            "/pose/slam",
            "/pose/nav200",
            "/path",
            "/grid",
        ] {
            assert!(topics.contains(&t), "{t} missing from {topics:?}");
        }
        assert_eq!(ch[SCAN].schema_name, "foxglove.LaserScan");
        assert_eq!(ch[4].topic, "agv/v1/laser_scan");
        assert_eq!(ch[4].schema_name, "agv.v1.LaserScan");
        for c in &ch {
            let s: Value = serde_json::from_slice(&c.schema).expect("schema is JSON");
            assert_eq!(s["type"], "object", "{}", c.topic);
        }
        assert_eq!(channel_index("/safety/field"), Some(FIELD));
        assert_eq!(channel_index("/nothing"), None);
    }

    #[test]
    fn a_scan_is_a_foxglove_laser_scan_and_its_transform() {
        let mut s = LaserScan {
            header: header(2_000_000_100, 1_500_000_000),
            start_angle_rad: -1.0,
            angle_step_rad: 0.5,
            count: 5,
            ..LaserScan::default()
        };
        s.ranges[..5].copy_from_slice(&[1.0, 2.0, 0.0, 4.0, 5.5]);
        s.intensities[..5].copy_from_slice(&[10, 20, 0, 40, 50]);
        let mut c = Converter::new(0.35, FieldGeometry::default());
        let mut sink = all();
        assert_eq!(c.convert(TopicSample::LaserScan(&s), &mut sink), 3);
        let chans: Vec<usize> = sink.got.iter().map(|g| g.0).collect();
        assert_eq!(chans, vec![4, TF, SCAN]);
        let (_, t, scan) = &sink.got[2];
        assert_eq!(*t, 2_000_000_100);
        assert_eq!(scan["frame_id"], "laser");
        assert_eq!(scan["timestamp"]["sec"], 1);
        assert_eq!(scan["timestamp"]["nsec"], 500_000_000);
        assert_eq!(scan["start_angle"], -1.0);
        assert_eq!(scan["end_angle"], 1.0);
        assert_eq!(scan["ranges"].as_array().map(Vec::len), Some(5));
        assert_eq!(scan["ranges"][4], 5.5);
        assert_eq!(scan["intensities"][3], 40);
        let tf = &sink.got[1].2;
        assert_eq!(tf["parent_frame_id"], "base_link");
        assert_eq!(tf["child_frame_id"], "laser");
        assert_eq!(tf["translation"]["x"], 0.35);
        let plain = &sink.got[0].2;
        assert_eq!(plain["count"], 5);
    }

    #[test]
    fn nothing_is_built_for_a_channel_nobody_watches() {
        let p = PoseEstimate {
            header: header(10, 9),
            x: 1.0,
            y: 2.0,
            theta: std::f64::consts::FRAC_PI_2,
            ..PoseEstimate::default()
        };
        let mut c = Converter::new(0.35, FieldGeometry::default());
        let mut none = Collect {
            only: Some(usize::MAX),
            got: Vec::new(),
        };
        assert_eq!(c.convert(TopicSample::PoseEstimate(&p), &mut none), 0);
        let mut slam = Collect {
            only: Some(SLAM),
            got: Vec::new(),
        };
        assert_eq!(c.convert(TopicSample::PoseEstimate(&p), &mut slam), 1);
        let m = &slam.got[0].2;
        assert_eq!(m["frame_id"], "map");
        assert_eq!(m["timestamp"]["nsec"], 9);
        assert_eq!(m["pose"]["position"]["y"], 2.0);
        let w = m["pose"]["orientation"]["w"].as_f64().expect("w");
        assert!((w - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-12);
    }

    #[test]
    fn grids_are_sent_at_most_once_per_interval() {
        let mut g = Box::<OccupancyGrid>::default();
        g.width = 2;
        g.height = 2;
        g.resolution_m = 0.1;
        g.cells[..4].copy_from_slice(&[0, 100, 255, 0]);
        let mut c = Converter::new(0.35, FieldGeometry::default());
        let mut sink = Collect {
            only: Some(GRID),
            got: Vec::new(),
        };
        let mut sent = 0;
        for i in 0..25u64 {
            g.header = header(i * 40_000_000, i * 40_000_000);
            sent += c.convert(TopicSample::OccupancyGrid(&g), &mut sink);
        }
        // Stamps 0 .. 0.96 s: the first only; then one at 1.0 s.
        assert_eq!(sent, 1);
        g.header = header(1_000_000_000, 0);
        assert_eq!(c.convert(TopicSample::OccupancyGrid(&g), &mut sink), 1);
        assert_eq!(c.grids_skipped(), 24);
        let m = &sink.got[1].2;
        assert_eq!(m["column_count"], 2);
        assert_eq!(m["data"], "AGT/AA==");
    }

    #[test]
    fn an_invalid_nav200_pose_has_no_foxglove_pose() {
        let n = agv_ipc_types::NavPose {
            header: header(5, 5),
            valid: 0,
            ..Default::default()
        };
        let mut c = Converter::new(f64::NAN, FieldGeometry::default());
        let mut sink = all();
        assert_eq!(c.convert(TopicSample::NavPose(&n), &mut sink), 1);
        assert_eq!(sink.got[0].0, 3);
    }
}
