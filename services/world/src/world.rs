//! The world: the hall, what stands in it, the vehicle's true geometry and the
//! parameters of the emulated devices, read from one TOML file.
//!
//! A world fixes everything about a run except the commands the vehicle receives: the seed
//! of every noise source, the start pose, the demo's goal, the objects (walls, known and
//! unknown obstacles, landmark poles, NAV200 reflectors), the floor's slip, and the
//! parameters of the laser scanner, the NAV200 and the two wheel drives. `worlds/example.toml`
//! is a commented example of every key; `worlds/paper-hall.toml` is the default world, shaped
//! like the experiment of Pratama et al. (Figs. 9-12).
//!
//! # Loading
//!
//! [`World::load`] reads a file, [`World::parse`] a text. Loading is strict, like the vehicle
//! configuration's: an unknown key, a wrong type, a missing required key or an out-of-range
//! value is an error, and every error is one line naming the file, the line (when known) and
//! the key:
//!
//! ```text
//! worlds/hall.toml:12: obstacle[3].radius: must be > 0 (got -1)
//! ```
//!
//! Array-of-tables entries are numbered from 0 in the order they appear (`obstacle[3]` is the
//! fourth `[[obstacle]]`).
//!
//! # Format
//!
//! Units are SI (m, s, rad, rad/s) unless a key's name says otherwise (`_deg`, `_hz`); frames
//! are REP-103 (x forward, y left, angles counter-clockwise). Points are `[x, y]` in the world
//! frame, m.
//!
//! ## Top level
//!
//! | key | type | default | meaning |
//! |---|---|---|---|
//! | `seed` | integer >= 0 | required | seed of every noise source (one independent stream each) |
//!
//! ## `[start]`, `[goal]` (required)
//!
//! The vehicle's true pose at time 0, and the goal pose of the demo.
//!
//! | key | type | default | meaning |
//! |---|---|---|---|
//! | `x`, `y` | float | required | position of the vehicle's reference point (the axle centre), m |
//! | `theta` | float | 0 | heading, rad |
//!
//! The vehicle's footprint must not touch any object at either pose.
//!
//! ## `[vehicle]` (optional): the true geometry
//!
//! | key | default | meaning |
//! |---|---|---|
//! | `wheel_radius_m` | 0.09 | true wheel radius r (may differ from the configured one, to model a calibration error) |
//! | `half_track_m` | 0.3 | true half track b (centre to each wheel) |
//! | `length_m`, `width_m` | 1.0, 0.6 | body rectangle (100 x 60 cm) |
//! | `axle_offset_m` | 0 | distance of the body centre behind the axle |
//!
//! ## Objects
//!
//! Four kinds of still objects, each an array of tables (the moving ones are
//! [`[[walker]]`](#walker-moving-obstacles-optional-at-most-8)). Every object has an optional `name` (used in
//! messages) and an optional `reflectivity` in [0, 1] (the fraction of the laser's light
//! returned: it scales the scan's intensities).
//!
//! A *shape* is given by `shape` and its own keys, and nothing else:
//!
//! | `shape` | keys |
//! |---|---|
//! | `"polygon"` | `points = [[x, y], ...]`: at least 3, a simple polygon (no two edges cross), either orientation |
//! | `"rect"` | `min = [x, y]`, `max = [x, y]`: an axis-aligned rectangle, `min` < `max` |
//! | `"circle"` | `center = [x, y]`, `radius` (> 0) |
//!
//! - `[[wall]]`: a shape; always part of the given map. Reflectivity default 0.3. Walls are
//!   ordinary solid shapes: a hall is made of thin polygons (or rects) around its interior.
//! - `[[obstacle]]`: a shape and `known = true | false` (required): a known obstacle is in the
//!   given map; an unknown one exists only in the world, so only the laser can find it.
//!   Reflectivity default 0.4.
//! - `[[pole]]`: a landmark pole, a circle: `center = [x, y]`, `radius` (default 0.05),
//!   `known` (default true: in the given map). Reflectivity default 0.9.
//! - `[[reflector]]`: a NAV200 reflector (flat reflective tape on a wall or a post): `x`, `y`,
//!   `radius` (default 0.04, at most 0.5). Modelled as a small disc centred on (x, y), so put
//!   (x, y) on the face of the wall it is stuck to. Reflectivity default 1.0. Reflectors are
//!   seen by the laser and the NAV200, but do not count as obstacles for the collision check
//!   (they are tape; the wall behind them is the obstacle).
//!
//! ## `[[walker]]`: moving obstacles (optional, at most 8)
//!
//! A person or another vehicle that walks a path of waypoints at a constant speed
//! ([`crate::walker`]). The laser sees it like any object, the ground truth carries its
//! position, the report counts it in the clearance; it is never in the given map.
//!
//! | key | type | default | meaning |
//! |---|---|---|---|
//! | `radius` | float | - | a circular footprint of this radius about the walker's position, m, (0, 5] (a person: about 0.2-0.25, i.e. 0.4-0.5 m across) |
//! | `points` | `[[x, y], ...]` | - | or a polygon footprint around the walker's position, in its own frame (translated along the path, never rotated), within 5 m of it |
//! | `path` | `[[x, y], ...]` | required | 2 to 1024 waypoints, world frame, not all the same point; a waypoint `[x, y, wait]` has the walker stand there for `wait` s (>= 0) before walking on |
//! | `speed` | float | required | walking speed along the path, m/s, (0, 10] |
//! | `start_time` | float | 0 | when it starts walking, s of simulated time (the simulator's clock, 0 at its start), [0, 1e6] |
//! | `start_when_within_m` | float | - | start by distance: it starts walking when the vehicle's true reference point (the axle's centre) comes within this distance of its first waypoint, m, (0, 1000], at or after `start_time` (which then only arms it); the simulator records the time it fired in the walkers' truth (`start_s`) |
//! | `loop` | bool | false | after the last waypoint, walk back to the first and around again |
//! | `name` | string | - | for messages and plots |
//! | `reflectivity` | float | 0.4 | in [0, 1] |
//!
//! Exactly one of `radius` and `points`. Before its start time (or, with
//! `start_when_within_m`, until the vehicle has come that close) a walker stands at its first
//! waypoint; without `loop` it stands at its last one once it has arrived (put that one out
//! of the way to have it leave). It must not stand on the vehicle's footprint at the start
//! pose at time 0.
//!
//! ## `[slip]` (optional)
//!
//! | key | default | meaning |
//! |---|---|---|
//! | `global` | 0 | slip fraction s in [0, 1) of the whole floor |
//!
//! `[[slip.patch]]`: a slippery area, a shape plus `slip` (required, in [0, 1)) and `name`.
//! A wheel whose contact point lies in a patch has, as its slip, the largest of `global` and
//! the slips of every patch it lies in. A wheel's ground speed is (1 - s) times its rim speed.
//!
//! ## `[laser]` (optional): the SICK LMS151
//!
//! | key | default | meaning |
//! |---|---|---|
//! | `offset_m` | 0.35 | distance D of the scanner forward of the vehicle's reference point (eq. 8) |
//! | `range_sigma_m` | 0.012 | standard deviation of the range noise (LMS151 statistical error) |
//! | `intensity_sigma` | 2.0 | standard deviation of the intensity noise, counts |
//! | `max_range_m` | 50 | no echo beyond this (the beam reads 0) |
//! | `resolution_deg` | 0.5 | angular step: 0.25 or 0.5; the field of view is 270 deg, so 1081 or 541 beams |
//! | `scan_rate_hz` | 25 | 25 or 50 (50 Hz only at 0.5 deg) |
//!
//! ## `[nav200]` (optional): the SICK NAV200
//!
//! | key | default | meaning |
//! |---|---|---|
//! | `offset_m` | 0 | distance of the NAV200 head forward of the reference point |
//! | `position_sigma_m` | 0.010 | standard deviation of x and y (datasheet: 4-20 mm) |
//! | `heading_sigma_deg` | 0.1 | standard deviation of the heading |
//! | `min_range_m`, `max_range_m` | 1.2, 28 | reflectors are used within this range |
//! | `min_reflectors` | 3 | fewer visible reflectors: no position |
//!
//! ## `[drives]` (optional): the two CiA 402 wheel drives
//!
//! | key | default | meaning |
//! |---|---|---|
//! | `counts_per_rev` | 4096 | motor encoder counts per motor revolution |
//! | `gear_ratio` | 20 | motor revolutions per wheel revolution |
//! | `time_constant_s` | 0.05 | first-order lag of the motor's speed toward its target (0: none) |
//! | `accel_limit_rad_s2` | 10 | largest wheel acceleration the drive produces |
//! | `max_speed_rad_s` | 10 | targets are clamped to +-this wheel speed |
//! | `command_timeout_s` | 0.1 | a drive that got no target for this long stops its motor on its own |
//!
//! ## `[sim]` (optional)
//!
//! | key | default | meaning |
//! |---|---|---|
//! | `step_s` | 0.001 | fine integration step of the vehicle, within [1e-5, 0.01] |

use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};

use agv_model::{DiffDrive, Footprint, Pose2};
use serde::Deserialize;
use toml::de::{DeTable, DeValue};

use crate::geometry::{Circle, Polygon, PolygonError, Shape, Vec2};
use crate::walker::{MAX_WALKERS, MAX_WAYPOINTS, Walker};

/// The default world's text (`worlds/paper-hall.toml`).
pub const PAPER_HALL_TOML: &str = include_str!("../worlds/paper-hall.toml");

/// The commented example of every key (`worlds/example.toml`).
pub const EXAMPLE_TOML: &str = include_str!("../worlds/example.toml");

/// Most objects (of all kinds together) a world may hold.
pub const MAX_OBJECTS: usize = 10_000;

/// Most polygon points (of all polygons together) a world file may give.
pub const MAX_POINTS: usize = 100_000;

/// What an object is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ObjectKind {
    /// A wall of the hall (always in the given map).
    Wall,
    /// A known or unknown obstacle.
    Obstacle,
    /// A landmark pole.
    Pole,
    /// A NAV200 reflector.
    Reflector,
    /// A walker: a moving obstacle ([`crate::walker`]); not among [`World::bodies`], its
    /// shape depends on the time.
    Walker,
}

impl ObjectKind {
    /// The name of the kind's array of tables in the world file (`wall`, `obstacle`, ...).
    pub fn key(self) -> &'static str {
        match self {
            ObjectKind::Wall => "wall",
            ObjectKind::Obstacle => "obstacle",
            ObjectKind::Pole => "pole",
            ObjectKind::Reflector => "reflector",
            ObjectKind::Walker => "walker",
        }
    }
}

/// Which object: its kind and its 0-based index in that kind's list.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ObjectId {
    /// The kind.
    pub kind: ObjectKind,
    /// Index in [`World::walls`], [`World::obstacles`], [`World::poles`],
    /// [`World::reflectors`] or [`World::walkers`].
    pub index: usize,
}

impl fmt::Display for ObjectId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}[{}]", self.kind.key(), self.index)
    }
}

/// One solid object of the world.
#[derive(Debug, Clone, PartialEq)]
pub struct Object {
    /// Optional name, for messages.
    pub name: Option<String>,
    /// The outline (poles and reflectors: always a circle).
    pub shape: Shape,
    /// True when the object is in the given map (walls and reflectors: always).
    pub known: bool,
    /// Fraction of the laser's light returned, [0, 1].
    pub reflectivity: f64,
}

/// An object together with its identity, as [`World::bodies`] yields it.
#[derive(Debug, Clone, Copy)]
pub struct Body<'a> {
    /// Which object.
    pub id: ObjectId,
    /// The object.
    pub object: &'a Object,
}

/// The vehicle's true geometry.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VehicleGeometry {
    /// Wheel radius r, m.
    pub wheel_radius_m: f64,
    /// Half track b (centre to each wheel), m.
    pub half_track_m: f64,
    /// Body length along x, m.
    pub length_m: f64,
    /// Body width along y, m.
    pub width_m: f64,
    /// Distance of the body centre behind the axle, m.
    pub axle_offset_m: f64,
}

impl Default for VehicleGeometry {
    /// The configuration's vehicle ([`agv_config::Vehicle::default`]: the paper's, Table 1).
    fn default() -> Self {
        let v = agv_config::Vehicle::default();
        Self {
            wheel_radius_m: v.wheel_radius_m,
            half_track_m: v.half_track_m,
            length_m: v.length_m,
            width_m: v.width_m,
            axle_offset_m: v.axle_offset_m,
        }
    }
}

impl VehicleGeometry {
    /// The kinematic model (agv-model).
    pub fn diff_drive(&self) -> DiffDrive {
        DiffDrive {
            wheel_radius: self.wheel_radius_m,
            half_track: self.half_track_m,
        }
    }

    /// The body's rectangle (agv-model).
    pub fn footprint(&self) -> Footprint {
        Footprint {
            length: self.length_m,
            width: self.width_m,
            axle_offset: self.axle_offset_m,
        }
    }
}

/// A slippery area of the floor.
#[derive(Debug, Clone, PartialEq)]
pub struct SlipPatch {
    /// Optional name.
    pub name: Option<String>,
    /// The area.
    pub area: Shape,
    /// Slip fraction in the area, [0, 1).
    pub slip: f64,
}

/// The floor's slip.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Slip {
    /// Slip fraction everywhere, [0, 1).
    pub global: f64,
    /// Slippery areas.
    pub patches: Vec<SlipPatch>,
}

impl Slip {
    /// The slip fraction at the point `p`: the largest of the global slip and the slips of
    /// every patch containing `p`.
    pub fn at(&self, p: Vec2) -> f64 {
        self.patches
            .iter()
            .filter(|patch| patch.area.contains(p))
            .map(|patch| patch.slip)
            .fold(self.global, f64::max)
    }
}

/// The SICK LMS151 laser scanner.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LaserParams {
    /// Distance D of the scanner forward of the vehicle's reference point, m (eq. 8).
    pub offset_m: f64,
    /// Standard deviation of the range noise, m.
    pub range_sigma_m: f64,
    /// Standard deviation of the intensity noise, counts.
    pub intensity_sigma: f64,
    /// No echo beyond this range, m.
    pub max_range_m: f64,
    /// Angular step between beams, deg (0.25 or 0.5).
    pub resolution_deg: f64,
    /// Scans per second, Hz (25 or 50).
    pub scan_rate_hz: f64,
}

impl Default for LaserParams {
    fn default() -> Self {
        Self {
            offset_m: 0.35,
            range_sigma_m: 0.012,
            intensity_sigma: 2.0,
            max_range_m: 50.0,
            resolution_deg: 0.5,
            scan_rate_hz: 25.0,
        }
    }
}

impl LaserParams {
    /// Field of view of the LMS151, deg.
    pub const FIELD_OF_VIEW_DEG: f64 = 270.0;
    /// Most beams a scan may have (a bound that keeps a broken parameter harmless).
    pub const MAX_BEAMS: usize = 2161;

    /// Beams per scan: 270 deg / resolution + 1 (541 at 0.5 deg), at most [`Self::MAX_BEAMS`].
    pub fn beams(&self) -> usize {
        let n = Self::FIELD_OF_VIEW_DEG / self.resolution_deg;
        if n.is_finite() && n >= 0.0 {
            ((n.round() as usize) + 1).min(Self::MAX_BEAMS)
        } else {
            1
        }
    }

    /// Angle of the first beam in the sensor frame, rad (-135 deg).
    pub fn first_angle(&self) -> f64 {
        -(Self::FIELD_OF_VIEW_DEG / 2.0).to_radians()
    }

    /// Angle of beam `i` in the sensor frame (REP-103: 0 ahead, counter-clockwise), rad.
    pub fn beam_angle(&self, i: usize) -> f64 {
        self.first_angle() + i as f64 * self.resolution_deg.to_radians()
    }

    /// Time between two scans, s.
    pub fn scan_period_s(&self) -> f64 {
        1.0 / self.scan_rate_hz
    }

    /// Time between two beams of a scan, s: the mirror turns 360 deg per scan period.
    pub fn beam_time_increment_s(&self) -> f64 {
        self.scan_period_s() * self.resolution_deg / 360.0
    }
}

/// The SICK NAV200 reflector positioning system.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Nav200Params {
    /// Distance of the NAV200 head forward of the vehicle's reference point, m.
    pub offset_m: f64,
    /// Standard deviation of each of x and y, m.
    pub position_sigma_m: f64,
    /// Standard deviation of the heading, deg.
    pub heading_sigma_deg: f64,
    /// Reflectors nearer than this are not used, m.
    pub min_range_m: f64,
    /// Reflectors farther than this are not used, m.
    pub max_range_m: f64,
    /// Fewer visible reflectors than this: no position.
    pub min_reflectors: u32,
}

impl Default for Nav200Params {
    fn default() -> Self {
        Self {
            offset_m: 0.0,
            position_sigma_m: 0.010,
            heading_sigma_deg: 0.1,
            min_range_m: 1.2,
            max_range_m: 28.0,
            min_reflectors: 3,
        }
    }
}

/// The two wheel drives (both alike).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DriveParams {
    /// Motor encoder counts per motor revolution.
    pub counts_per_rev: u32,
    /// Motor revolutions per wheel revolution.
    pub gear_ratio: f64,
    /// First-order lag of the motor speed toward its target, s (0: none).
    pub time_constant_s: f64,
    /// Largest wheel acceleration, rad/s^2.
    pub accel_limit_rad_s2: f64,
    /// Targets are clamped to +- this wheel speed, rad/s.
    pub max_speed_rad_s: f64,
    /// A drive with no new target for this long sets its target to 0 on its own, s.
    pub command_timeout_s: f64,
}

impl Default for DriveParams {
    fn default() -> Self {
        Self {
            counts_per_rev: 4096,
            gear_ratio: 20.0,
            time_constant_s: 0.05,
            accel_limit_rad_s2: 10.0,
            max_speed_rad_s: 10.0,
            command_timeout_s: 0.1,
        }
    }
}

impl DriveParams {
    /// Encoder counts per wheel revolution (counts per motor revolution times gear ratio).
    pub fn counts_per_wheel_rev(&self) -> f64 {
        f64::from(self.counts_per_rev) * self.gear_ratio
    }

    /// Encoder counts per radian of wheel rotation.
    pub fn counts_per_rad(&self) -> f64 {
        self.counts_per_wheel_rev() / (2.0 * core::f64::consts::PI)
    }
}

/// Parameters of the integration.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimParams {
    /// Fine integration step of the vehicle, s.
    pub step_s: f64,
}

impl Default for SimParams {
    fn default() -> Self {
        Self { step_s: 0.001 }
    }
}

/// A loaded and validated world.
///
/// The fields are public so that tests and tools can derive variants of a world; every
/// function of this crate stays total on any values (it never panics), but only a world that
/// passes [`World::validate`] describes meaningful physics.
#[derive(Debug, Clone, PartialEq)]
pub struct World {
    /// The file the world came from (for messages).
    pub source: PathBuf,
    /// Seed of every noise source.
    pub seed: u64,
    /// The vehicle's true pose at time 0.
    pub start: Pose2,
    /// The demo's goal.
    pub goal: Pose2,
    /// The vehicle's true geometry.
    pub vehicle: VehicleGeometry,
    /// The hall's walls.
    pub walls: Vec<Object>,
    /// Known and unknown obstacles.
    pub obstacles: Vec<Object>,
    /// Landmark poles.
    pub poles: Vec<Object>,
    /// NAV200 reflectors.
    pub reflectors: Vec<Object>,
    /// Moving obstacles (at most [`MAX_WALKERS`]).
    pub walkers: Vec<Walker>,
    /// The floor's slip.
    pub slip: Slip,
    /// The laser scanner.
    pub laser: LaserParams,
    /// The NAV200.
    pub nav200: Nav200Params,
    /// The wheel drives.
    pub drives: DriveParams,
    /// The integration.
    pub sim: SimParams,
}

impl World {
    /// Reads, parses and validates the world file at `path`.
    pub fn load(path: &Path) -> Result<World, WorldError> {
        let text = std::fs::read_to_string(path).map_err(|e| WorldError::Read {
            file: path.to_path_buf(),
            message: e.to_string(),
        })?;
        Self::parse(&text, path)
    }

    /// Parses and validates the world `text`; `path` is named in errors and kept in
    /// [`World::source`].
    pub fn parse(text: &str, path: &Path) -> Result<World, WorldError> {
        file::parse(text, path)
    }

    /// The default world, `worlds/paper-hall.toml` (built into the crate).
    pub fn paper_hall() -> Result<World, WorldError> {
        Self::parse(
            PAPER_HALL_TOML,
            Path::new("services/world/worlds/paper-hall.toml"),
        )
    }

    /// Every object of every kind, walls first, then obstacles, poles, reflectors.
    pub fn bodies(&self) -> impl Iterator<Item = Body<'_>> + '_ {
        fn kind(kind: ObjectKind, list: &[Object]) -> impl Iterator<Item = Body<'_>> + '_ {
            list.iter().enumerate().map(move |(index, object)| Body {
                id: ObjectId { kind, index },
                object,
            })
        }
        kind(ObjectKind::Wall, &self.walls)
            .chain(kind(ObjectKind::Obstacle, &self.obstacles))
            .chain(kind(ObjectKind::Pole, &self.poles))
            .chain(kind(ObjectKind::Reflector, &self.reflectors))
    }

    /// The object `id`, if it exists (`None` for a walker: see [`World::walker`]).
    pub fn object(&self, id: ObjectId) -> Option<&Object> {
        let list = match id.kind {
            ObjectKind::Wall => &self.walls,
            ObjectKind::Obstacle => &self.obstacles,
            ObjectKind::Pole => &self.poles,
            ObjectKind::Reflector => &self.reflectors,
            ObjectKind::Walker => return None,
        };
        list.get(id.index)
    }

    /// The walker `id`, if it is one and exists.
    pub fn walker(&self, id: ObjectId) -> Option<&Walker> {
        match id.kind {
            ObjectKind::Walker => self.walkers.get(id.index),
            _ => None,
        }
    }

    /// Checks every value's range and the relations between values (the checks
    /// [`World::parse`] makes after reading the file). The error names the key in the file's
    /// notation.
    pub fn validate(&self) -> Result<(), InvalidWorld> {
        file::validate(self).map_err(|(key, message)| InvalidWorld {
            key: key.to_string(),
            message,
        })
    }
}

/// A world value out of range or inconsistent, found by [`World::validate`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InvalidWorld {
    /// The key, in the file's notation (`obstacle[3].radius`).
    pub key: String,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for InvalidWorld {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.key, self.message)
    }
}

impl std::error::Error for InvalidWorld {}

/// A world file that could not be loaded. Displayed as one line:
/// `file:line: key: message` (the line and the key when known).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum WorldError {
    /// The file could not be read.
    Read {
        /// The file.
        file: PathBuf,
        /// The operating system's reason.
        message: String,
    },
    /// The text is not valid TOML.
    Syntax {
        /// The file.
        file: PathBuf,
        /// 1-based line, when known.
        line: Option<usize>,
        /// The parser's message.
        message: String,
    },
    /// The TOML does not fit the format: an unknown key, a wrong type, a missing key.
    Schema {
        /// The file.
        file: PathBuf,
        /// 1-based line, when known.
        line: Option<usize>,
        /// Dotted key (`obstacle[3].radius`), empty for the file as a whole.
        key: String,
        /// What is wrong.
        message: String,
    },
    /// A value is out of range or inconsistent with another.
    Invalid {
        /// The file.
        file: PathBuf,
        /// 1-based line, when known.
        line: Option<usize>,
        /// Dotted key (`obstacle[3].radius`).
        key: String,
        /// What is wrong.
        message: String,
    },
}

impl WorldError {
    /// The file.
    pub fn file(&self) -> &Path {
        match self {
            WorldError::Read { file, .. }
            | WorldError::Syntax { file, .. }
            | WorldError::Schema { file, .. }
            | WorldError::Invalid { file, .. } => file,
        }
    }

    /// The 1-based line, when known.
    pub fn line(&self) -> Option<usize> {
        match self {
            WorldError::Read { .. } => None,
            WorldError::Syntax { line, .. }
            | WorldError::Schema { line, .. }
            | WorldError::Invalid { line, .. } => *line,
        }
    }

    /// The dotted key, empty when the error is not about one key.
    pub fn key(&self) -> &str {
        match self {
            WorldError::Read { .. } | WorldError::Syntax { .. } => "",
            WorldError::Schema { key, .. } | WorldError::Invalid { key, .. } => key,
        }
    }

    /// What is wrong.
    pub fn message(&self) -> &str {
        match self {
            WorldError::Read { message, .. }
            | WorldError::Syntax { message, .. }
            | WorldError::Schema { message, .. }
            | WorldError::Invalid { message, .. } => message,
        }
    }
}

impl fmt::Display for WorldError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file().display())?;
        if let Some(line) = self.line() {
            write!(f, ":{line}")?;
        }
        if let WorldError::Read { message, .. } = self {
            return write!(f, ": cannot read: {message}");
        }
        if !self.key().is_empty() {
            write!(f, ": {}", self.key())?;
        }
        write!(f, ": {}", self.message())
    }
}

impl std::error::Error for WorldError {}

/// Reading the file: raw serde structures, conversion, validation, line location.
mod file {
    use super::*;
    use agv_config::diag::{line_of, one_line};

    /// One step of a key path.
    #[derive(Debug, Clone, PartialEq)]
    pub(super) enum Seg {
        /// A table key.
        Key(String),
        /// An array index.
        Index(usize),
    }

    /// A key path in the file's notation (`slip.patch[0].slip`).
    #[derive(Debug, Clone, PartialEq, Default)]
    pub(super) struct KeyPath(pub(super) Vec<Seg>);

    impl KeyPath {
        pub(super) fn root(key: &str) -> Self {
            KeyPath(vec![Seg::Key(key.to_string())])
        }
        pub(super) fn key(&self, key: &str) -> Self {
            let mut p = self.clone();
            p.0.push(Seg::Key(key.to_string()));
            p
        }
        pub(super) fn idx(&self, i: usize) -> Self {
            let mut p = self.clone();
            p.0.push(Seg::Index(i));
            p
        }
    }

    impl fmt::Display for KeyPath {
        fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
            for (i, s) in self.0.iter().enumerate() {
                match s {
                    Seg::Key(k) if i == 0 => write!(f, "{k}")?,
                    Seg::Key(k) => write!(f, ".{k}")?,
                    Seg::Index(n) => write!(f, "[{n}]")?,
                }
            }
            Ok(())
        }
    }

    pub(super) type Invalid = (KeyPath, String);

    #[derive(Deserialize)]
    #[serde(deny_unknown_fields)]
    struct RawWorld {
        seed: u64,
        start: RawPose,
        goal: RawPose,
        #[serde(default)]
        vehicle: VehicleGeometry,
        #[serde(default)]
        wall: Vec<RawWall>,
        #[serde(default)]
        obstacle: Vec<RawObstacle>,
        #[serde(default)]
        pole: Vec<RawPole>,
        #[serde(default)]
        reflector: Vec<RawReflector>,
        #[serde(default)]
        walker: Vec<RawWalker>,
        #[serde(default)]
        slip: RawSlip,
        #[serde(default)]
        laser: LaserParams,
        #[serde(default)]
        nav200: Nav200Params,
        #[serde(default)]
        drives: DriveParams,
        #[serde(default)]
        sim: SimParams,
    }

    #[derive(Deserialize)]
    #[serde(deny_unknown_fields)]
    struct RawPose {
        x: f64,
        y: f64,
        #[serde(default)]
        theta: f64,
    }

    #[derive(Deserialize, Clone, Copy, PartialEq, Eq, Debug)]
    #[serde(rename_all = "lowercase")]
    enum ShapeKind {
        Polygon,
        Rect,
        Circle,
    }

    impl ShapeKind {
        fn name(self) -> &'static str {
            match self {
                ShapeKind::Polygon => "polygon",
                ShapeKind::Rect => "rect",
                ShapeKind::Circle => "circle",
            }
        }
    }

    /// The keys of a shape, borrowed from whichever table holds them.
    struct ShapeKeys<'a> {
        shape: ShapeKind,
        points: &'a Option<Vec<[f64; 2]>>,
        min: Option<[f64; 2]>,
        max: Option<[f64; 2]>,
        center: Option<[f64; 2]>,
        radius: Option<f64>,
    }

    #[derive(Deserialize)]
    #[serde(deny_unknown_fields)]
    struct RawWall {
        shape: ShapeKind,
        points: Option<Vec<[f64; 2]>>,
        min: Option<[f64; 2]>,
        max: Option<[f64; 2]>,
        center: Option<[f64; 2]>,
        radius: Option<f64>,
        name: Option<String>,
        reflectivity: Option<f64>,
    }

    #[derive(Deserialize)]
    #[serde(deny_unknown_fields)]
    struct RawObstacle {
        shape: ShapeKind,
        points: Option<Vec<[f64; 2]>>,
        min: Option<[f64; 2]>,
        max: Option<[f64; 2]>,
        center: Option<[f64; 2]>,
        radius: Option<f64>,
        known: bool,
        name: Option<String>,
        reflectivity: Option<f64>,
    }

    #[derive(Deserialize)]
    #[serde(deny_unknown_fields)]
    struct RawPole {
        center: [f64; 2],
        radius: Option<f64>,
        known: Option<bool>,
        name: Option<String>,
        reflectivity: Option<f64>,
    }

    #[derive(Deserialize)]
    #[serde(deny_unknown_fields)]
    struct RawReflector {
        x: f64,
        y: f64,
        radius: Option<f64>,
        name: Option<String>,
        reflectivity: Option<f64>,
    }

    #[derive(Deserialize)]
    #[serde(deny_unknown_fields)]
    struct RawWalker {
        radius: Option<f64>,
        points: Option<Vec<[f64; 2]>>,
        path: Vec<Vec<f64>>,
        speed: f64,
        #[serde(default)]
        start_time: f64,
        start_when_within_m: Option<f64>,
        #[serde(default, rename = "loop")]
        looped: bool,
        name: Option<String>,
        reflectivity: Option<f64>,
    }

    #[derive(Deserialize, Default)]
    #[serde(deny_unknown_fields)]
    struct RawSlip {
        #[serde(default)]
        global: f64,
        #[serde(default)]
        patch: Vec<RawPatch>,
    }

    #[derive(Deserialize)]
    #[serde(deny_unknown_fields)]
    struct RawPatch {
        shape: ShapeKind,
        points: Option<Vec<[f64; 2]>>,
        min: Option<[f64; 2]>,
        max: Option<[f64; 2]>,
        center: Option<[f64; 2]>,
        radius: Option<f64>,
        slip: f64,
        name: Option<String>,
    }

    /// Default reflectivity of a wall.
    pub(super) const WALL_REFLECTIVITY: f64 = 0.3;
    /// Default reflectivity of an obstacle.
    pub(super) const OBSTACLE_REFLECTIVITY: f64 = 0.4;
    /// Default reflectivity of a pole.
    pub(super) const POLE_REFLECTIVITY: f64 = 0.9;
    /// Default reflectivity of a reflector.
    pub(super) const REFLECTOR_REFLECTIVITY: f64 = 1.0;
    /// Default reflectivity of a walker (clothing, like an obstacle).
    pub(super) const WALKER_REFLECTIVITY: f64 = 0.4;
    /// Default radius of a pole, m.
    pub(super) const POLE_RADIUS: f64 = 0.05;
    /// Default radius of a reflector, m.
    pub(super) const REFLECTOR_RADIUS: f64 = 0.04;

    fn v2(p: [f64; 2]) -> Vec2 {
        Vec2::new(p[0], p[1])
    }

    fn fmt_pt(p: [f64; 2]) -> String {
        format!("[{}, {}]", p[0], p[1])
    }

    fn build_shape(k: &ShapeKeys<'_>, at: &KeyPath) -> Result<Shape, Invalid> {
        let name = k.shape.name();
        let forbid = |present: bool, key: &str| -> Result<(), Invalid> {
            if present {
                Err((at.key(key), format!("not used by shape = \"{name}\"")))
            } else {
                Ok(())
            }
        };
        let require =
            |key: &str| -> Invalid { (at.key(key), format!("required by shape = \"{name}\"")) };
        match k.shape {
            ShapeKind::Polygon => {
                forbid(k.min.is_some(), "min")?;
                forbid(k.max.is_some(), "max")?;
                forbid(k.center.is_some(), "center")?;
                forbid(k.radius.is_some(), "radius")?;
                let pts = k.points.as_ref().ok_or_else(|| require("points"))?;
                let points = pts.iter().map(|&p| v2(p)).collect();
                Polygon::new(points).map(Shape::Polygon).map_err(|e| {
                    let key = match e {
                        PolygonError::NotFinite { index }
                        | PolygonError::RepeatedPoint { index } => at.key("points").idx(index),
                        _ => at.key("points"),
                    };
                    (key, e.to_string())
                })
            }
            ShapeKind::Rect => {
                forbid(k.points.is_some(), "points")?;
                forbid(k.center.is_some(), "center")?;
                forbid(k.radius.is_some(), "radius")?;
                let min = k.min.ok_or_else(|| require("min"))?;
                let max = k.max.ok_or_else(|| require("max"))?;
                if !(min[0].is_finite() && min[1].is_finite()) {
                    return Err((
                        at.key("min"),
                        format!("must be finite (got {})", fmt_pt(min)),
                    ));
                }
                if !(max[0].is_finite() && max[1].is_finite()) {
                    return Err((
                        at.key("max"),
                        format!("must be finite (got {})", fmt_pt(max)),
                    ));
                }
                if !(max[0] > min[0] && max[1] > min[1]) {
                    return Err((
                        at.key("max"),
                        format!(
                            "must exceed min in both x and y (got min {}, max {})",
                            fmt_pt(min),
                            fmt_pt(max)
                        ),
                    ));
                }
                Polygon::rect(v2(min), v2(max))
                    .map(Shape::Polygon)
                    .map_err(|e| (at.key("max"), e.to_string()))
            }
            ShapeKind::Circle => {
                forbid(k.points.is_some(), "points")?;
                forbid(k.min.is_some(), "min")?;
                forbid(k.max.is_some(), "max")?;
                let center = k.center.ok_or_else(|| require("center"))?;
                let radius = k.radius.ok_or_else(|| require("radius"))?;
                Ok(Shape::Circle(Circle {
                    center: v2(center),
                    radius,
                }))
            }
        }
    }

    fn convert(raw: RawWorld, path: &Path) -> Result<World, Invalid> {
        let total = raw.wall.len() + raw.obstacle.len() + raw.pole.len() + raw.reflector.len();
        if total > MAX_OBJECTS {
            return Err((
                KeyPath::default(),
                format!("a world may hold at most {MAX_OBJECTS} objects (got {total})"),
            ));
        }
        let points: usize = raw
            .wall
            .iter()
            .map(|w| w.points.as_ref().map_or(0, Vec::len))
            .sum::<usize>()
            + raw
                .obstacle
                .iter()
                .map(|o| o.points.as_ref().map_or(0, Vec::len))
                .sum::<usize>()
            + raw
                .slip
                .patch
                .iter()
                .map(|p| p.points.as_ref().map_or(0, Vec::len))
                .sum::<usize>()
            + raw
                .walker
                .iter()
                .map(|w| w.points.as_ref().map_or(0, Vec::len) + w.path.len())
                .sum::<usize>();
        if points > MAX_POINTS {
            return Err((
                KeyPath::default(),
                format!(
                    "a world's polygons may have at most {MAX_POINTS} points in all (got {points})"
                ),
            ));
        }
        let mut walls = Vec::with_capacity(raw.wall.len());
        for (i, w) in raw.wall.iter().enumerate() {
            let at = KeyPath::root("wall").idx(i);
            let keys = ShapeKeys {
                shape: w.shape,
                points: &w.points,
                min: w.min,
                max: w.max,
                center: w.center,
                radius: w.radius,
            };
            walls.push(Object {
                name: w.name.clone(),
                shape: build_shape(&keys, &at)?,
                known: true,
                reflectivity: w.reflectivity.unwrap_or(WALL_REFLECTIVITY),
            });
        }
        let mut obstacles = Vec::with_capacity(raw.obstacle.len());
        for (i, o) in raw.obstacle.iter().enumerate() {
            let at = KeyPath::root("obstacle").idx(i);
            let keys = ShapeKeys {
                shape: o.shape,
                points: &o.points,
                min: o.min,
                max: o.max,
                center: o.center,
                radius: o.radius,
            };
            obstacles.push(Object {
                name: o.name.clone(),
                shape: build_shape(&keys, &at)?,
                known: o.known,
                reflectivity: o.reflectivity.unwrap_or(OBSTACLE_REFLECTIVITY),
            });
        }
        let poles = raw
            .pole
            .iter()
            .map(|p| Object {
                name: p.name.clone(),
                shape: Shape::Circle(Circle {
                    center: v2(p.center),
                    radius: p.radius.unwrap_or(POLE_RADIUS),
                }),
                known: p.known.unwrap_or(true),
                reflectivity: p.reflectivity.unwrap_or(POLE_REFLECTIVITY),
            })
            .collect();
        let reflectors = raw
            .reflector
            .iter()
            .map(|r| Object {
                name: r.name.clone(),
                shape: Shape::Circle(Circle {
                    center: Vec2::new(r.x, r.y),
                    radius: r.radius.unwrap_or(REFLECTOR_RADIUS),
                }),
                known: true,
                reflectivity: r.reflectivity.unwrap_or(REFLECTOR_REFLECTIVITY),
            })
            .collect();
        if raw.walker.len() > MAX_WALKERS {
            return Err((
                KeyPath::root("walker").idx(MAX_WALKERS),
                format!(
                    "a world may hold at most {MAX_WALKERS} walkers (got {})",
                    raw.walker.len()
                ),
            ));
        }
        let mut walkers = Vec::with_capacity(raw.walker.len());
        for (i, w) in raw.walker.iter().enumerate() {
            walkers.push(convert_walker(w, &KeyPath::root("walker").idx(i))?);
        }
        let mut patches = Vec::with_capacity(raw.slip.patch.len());
        for (i, p) in raw.slip.patch.iter().enumerate() {
            let at = KeyPath::root("slip").key("patch").idx(i);
            let keys = ShapeKeys {
                shape: p.shape,
                points: &p.points,
                min: p.min,
                max: p.max,
                center: p.center,
                radius: p.radius,
            };
            patches.push(SlipPatch {
                name: p.name.clone(),
                area: build_shape(&keys, &at)?,
                slip: p.slip,
            });
        }
        Ok(World {
            source: path.to_path_buf(),
            seed: raw.seed,
            start: Pose2 {
                x: raw.start.x,
                y: raw.start.y,
                theta: raw.start.theta,
            },
            goal: Pose2 {
                x: raw.goal.x,
                y: raw.goal.y,
                theta: raw.goal.theta,
            },
            vehicle: raw.vehicle,
            walls,
            obstacles,
            poles,
            reflectors,
            walkers,
            slip: Slip {
                global: raw.slip.global,
                patches,
            },
            laser: raw.laser,
            nav200: raw.nav200,
            drives: raw.drives,
            sim: raw.sim,
        })
    }

    /// A walker's footprint (exactly one of `radius` and `points`) and path.
    fn convert_walker(w: &RawWalker, at: &KeyPath) -> Result<Walker, Invalid> {
        let footprint = match (w.radius, &w.points) {
            (Some(_), Some(_)) => {
                return Err((
                    at.key("points"),
                    "give the footprint as either radius (a circle) or points (a polygon), not both"
                        .to_string(),
                ));
            }
            (None, None) => {
                return Err((
                    at.key("radius"),
                    "a walker needs a footprint: radius (a circle about its position) or points (a polygon around it)"
                        .to_string(),
                ));
            }
            (Some(radius), None) => Shape::Circle(Circle {
                center: Vec2::new(0.0, 0.0),
                radius,
            }),
            (None, Some(pts)) => {
                let points = pts.iter().map(|&p| v2(p)).collect();
                Shape::Polygon(Polygon::new(points).map_err(|e| {
                    let key = match e {
                        PolygonError::NotFinite { index }
                        | PolygonError::RepeatedPoint { index } => at.key("points").idx(index),
                        _ => at.key("points"),
                    };
                    (key, e.to_string())
                })?)
            }
        };
        let mut path = Vec::with_capacity(w.path.len());
        let mut waits = Vec::with_capacity(w.path.len());
        for (j, p) in w.path.iter().enumerate() {
            match p.as_slice() {
                [x, y] => {
                    path.push(Vec2::new(*x, *y));
                    waits.push(0.0);
                }
                [x, y, wait] => {
                    path.push(Vec2::new(*x, *y));
                    waits.push(*wait);
                }
                _ => {
                    return Err((
                        at.key("path").idx(j),
                        format!(
                            "a waypoint is [x, y] or [x, y, wait_s] (got {} numbers)",
                            p.len()
                        ),
                    ));
                }
            }
        }
        Ok(Walker {
            name: w.name.clone(),
            footprint,
            path,
            waits,
            speed: w.speed,
            start_time: w.start_time,
            start_when_within_m: w.start_when_within_m,
            triggered_at: None,
            looped: w.looped,
            reflectivity: w.reflectivity.unwrap_or(WALKER_REFLECTIVITY),
        })
    }

    /// The checks of one walker.
    fn validate_walker(w: &Walker, at: &KeyPath) -> Result<(), Invalid> {
        match &w.footprint {
            Shape::Circle(c) => {
                check(c.center.is_finite(), at.key("radius"), || {
                    "the circle is centred on the walker's position".to_string()
                })?;
                positive(c.radius, at.key("radius"))?;
                check(c.radius <= 5.0, at.key("radius"), || {
                    format!("must be at most 5 (got {})", c.radius)
                })?;
            }
            // The polygon itself was checked when it was built.
            Shape::Polygon(_) => {
                let r = w.bounding_radius();
                check(r <= 5.0, at.key("points"), || {
                    format!(
                        "the polygon must lie within 5 m of the walker's position (its farthest point is {r:.3} m away)"
                    )
                })?;
            }
        }
        let n = w.path.len();
        check((2..=MAX_WAYPOINTS).contains(&n), at.key("path"), || {
            format!("must have 2 to {MAX_WAYPOINTS} waypoints [[x, y], ...] (got {n})")
        })?;
        if let Some(i) = w.path.iter().position(|p| !p.is_finite()) {
            return Err((
                at.key("path").idx(i),
                format!("must be finite (got [{}, {}])", w.path[i].x, w.path[i].y),
            ));
        }
        check(
            w.path.iter().all(|p| p.x.abs() <= 1e6 && p.y.abs() <= 1e6),
            at.key("path"),
            || "waypoints must lie within 1e6 m of the origin".to_string(),
        )?;
        if let Some(j) = w
            .waits
            .iter()
            .position(|s| !(s.is_finite() && (0.0..=1e6).contains(s)))
        {
            return Err((
                at.key("path").idx(j),
                format!(
                    "the wait (third number) must be within [0, 1e6] s (got {})",
                    w.waits[j]
                ),
            ));
        }
        check(w.waits.len() <= n, at.key("path"), || {
            format!("{} waits for {n} waypoints", w.waits.len())
        })?;
        check(w.lap_length() > 0.0, at.key("path"), || {
            "the waypoints are all the same point: the walker would not move".to_string()
        })?;
        check(
            w.speed.is_finite() && w.speed > 0.0 && w.speed <= 10.0,
            at.key("speed"),
            || format!("must be within (0, 10] m/s (got {})", w.speed),
        )?;
        within(w.start_time, 0.0, 1e6, at.key("start_time"))?;
        if let Some(d) = w.start_when_within_m {
            check(
                d.is_finite() && d > 0.0 && d <= 1000.0,
                at.key("start_when_within_m"),
                || format!("must be within (0, 1000] m (got {d})"),
            )?;
        }
        within(w.reflectivity, 0.0, 1.0, at.key("reflectivity"))
    }

    fn check(ok: bool, key: KeyPath, message: impl FnOnce() -> String) -> Result<(), Invalid> {
        if ok { Ok(()) } else { Err((key, message())) }
    }

    fn positive(v: f64, key: KeyPath) -> Result<(), Invalid> {
        check(v.is_finite() && v > 0.0, key, || {
            format!("must be > 0 (got {v})")
        })
    }

    fn finite(v: f64, key: KeyPath) -> Result<(), Invalid> {
        check(v.is_finite(), key, || {
            format!("must be a finite number (got {v})")
        })
    }

    fn within(v: f64, lo: f64, hi: f64, key: KeyPath) -> Result<(), Invalid> {
        check(v.is_finite() && v >= lo && v <= hi, key, || {
            format!("must be within [{lo}, {hi}] (got {v})")
        })
    }

    fn fraction(v: f64, key: KeyPath) -> Result<(), Invalid> {
        check(v.is_finite() && (0.0..1.0).contains(&v), key, || {
            format!("must be within [0, 1) (got {v})")
        })
    }

    fn check_circle(
        c: &Circle,
        at: &KeyPath,
        center_key: &str,
        max_radius: f64,
    ) -> Result<(), Invalid> {
        check(c.center.is_finite(), at.key(center_key), || {
            format!("must be finite (got [{}, {}])", c.center.x, c.center.y)
        })?;
        positive(c.radius, at.key("radius"))?;
        check(c.radius <= max_radius, at.key("radius"), || {
            format!("must be at most {max_radius} (got {})", c.radius)
        })
    }

    fn check_pose(p: &Pose2, table: &str) -> Result<(), Invalid> {
        let at = KeyPath::root(table);
        finite(p.x, at.key("x"))?;
        finite(p.y, at.key("y"))?;
        finite(p.theta, at.key("theta"))
    }

    /// The checks of every value of a world.
    pub(super) fn validate(w: &World) -> Result<(), Invalid> {
        check_pose(&w.start, "start")?;
        check_pose(&w.goal, "goal")?;

        let v = &w.vehicle;
        let at = KeyPath::root("vehicle");
        within(v.wheel_radius_m, 0.01, 1.0, at.key("wheel_radius_m"))?;
        within(v.half_track_m, 0.05, 2.0, at.key("half_track_m"))?;
        within(v.length_m, 0.05, 10.0, at.key("length_m"))?;
        within(v.width_m, 0.05, 10.0, at.key("width_m"))?;
        within(
            v.axle_offset_m,
            -v.length_m,
            v.length_m,
            at.key("axle_offset_m"),
        )?;

        let total = w.walls.len() + w.obstacles.len() + w.poles.len() + w.reflectors.len();
        check(total <= MAX_OBJECTS, KeyPath::default(), || {
            format!("a world may hold at most {MAX_OBJECTS} objects (got {total})")
        })?;
        for body in w.bodies() {
            let at = KeyPath::root(body.id.kind.key()).idx(body.id.index);
            let o = body.object;
            let center_key = if body.id.kind == ObjectKind::Reflector {
                "x"
            } else {
                "center"
            };
            match (&o.shape, body.id.kind) {
                (Shape::Circle(c), ObjectKind::Reflector) => check_circle(c, &at, center_key, 0.5)?,
                (Shape::Circle(c), _) => check_circle(c, &at, center_key, 1e6)?,
                (Shape::Polygon(_), ObjectKind::Pole | ObjectKind::Reflector) => {
                    return Err((at.key("shape"), "must be a circle".to_string()));
                }
                (Shape::Polygon(_), _) => {}
            }
            within(o.reflectivity, 0.0, 1.0, at.key("reflectivity"))?;
            if matches!(body.id.kind, ObjectKind::Wall | ObjectKind::Reflector) {
                check(o.known, at.key("known"), || {
                    "walls and reflectors are always known".to_string()
                })?;
            }
        }

        check(
            w.walkers.len() <= MAX_WALKERS,
            KeyPath::root("walker"),
            || {
                format!(
                    "a world may hold at most {MAX_WALKERS} walkers (got {})",
                    w.walkers.len()
                )
            },
        )?;
        for (i, walker) in w.walkers.iter().enumerate() {
            validate_walker(walker, &KeyPath::root("walker").idx(i))?;
        }

        let s = &w.slip;
        fraction(s.global, KeyPath::root("slip").key("global"))?;
        for (i, p) in s.patches.iter().enumerate() {
            let at = KeyPath::root("slip").key("patch").idx(i);
            if let Shape::Circle(c) = &p.area {
                check_circle(c, &at, "center", 1e6)?;
            }
            fraction(p.slip, at.key("slip"))?;
        }

        let l = &w.laser;
        let at = KeyPath::root("laser");
        within(l.offset_m, -5.0, 5.0, at.key("offset_m"))?;
        within(l.range_sigma_m, 0.0, 1.0, at.key("range_sigma_m"))?;
        within(l.intensity_sigma, 0.0, 100.0, at.key("intensity_sigma"))?;
        check(
            l.max_range_m.is_finite() && l.max_range_m > 0.0 && l.max_range_m <= 100.0,
            at.key("max_range_m"),
            || format!("must be within (0, 100] (got {})", l.max_range_m),
        )?;
        check(
            l.resolution_deg == 0.25 || l.resolution_deg == 0.5,
            at.key("resolution_deg"),
            || {
                format!(
                    "the LMS151 resolves 0.25 or 0.5 deg (got {})",
                    l.resolution_deg
                )
            },
        )?;
        check(
            l.scan_rate_hz == 25.0 || l.scan_rate_hz == 50.0,
            at.key("scan_rate_hz"),
            || format!("the LMS151 scans at 25 or 50 Hz (got {})", l.scan_rate_hz),
        )?;
        check(
            !(l.scan_rate_hz == 50.0 && l.resolution_deg == 0.25),
            at.key("resolution_deg"),
            || "the LMS151 resolves 0.25 deg only at 25 Hz".to_string(),
        )?;

        let n = &w.nav200;
        let at = KeyPath::root("nav200");
        within(n.offset_m, -5.0, 5.0, at.key("offset_m"))?;
        within(n.position_sigma_m, 0.0, 1.0, at.key("position_sigma_m"))?;
        within(n.heading_sigma_deg, 0.0, 10.0, at.key("heading_sigma_deg"))?;
        within(n.min_range_m, 0.0, 100.0, at.key("min_range_m"))?;
        check(
            n.max_range_m.is_finite() && n.max_range_m > n.min_range_m && n.max_range_m <= 100.0,
            at.key("max_range_m"),
            || {
                format!(
                    "must be within (nav200.min_range_m, 100] = ({}, 100] (got {})",
                    n.min_range_m, n.max_range_m
                )
            },
        )?;
        check(
            (1..=32).contains(&n.min_reflectors),
            at.key("min_reflectors"),
            || format!("must be within [1, 32] (got {})", n.min_reflectors),
        )?;

        let d = &w.drives;
        let at = KeyPath::root("drives");
        check(d.counts_per_rev >= 1, at.key("counts_per_rev"), || {
            "must be >= 1 (got 0)".to_string()
        })?;
        within(d.gear_ratio, 1e-3, 1000.0, at.key("gear_ratio"))?;
        check(
            d.counts_per_wheel_rev() >= 1.0 && d.counts_per_wheel_rev() <= 2f64.powi(31),
            at.key("gear_ratio"),
            || {
                format!(
                    "counts_per_rev x gear_ratio must be within [1, 2^31] counts per wheel revolution (got {})",
                    d.counts_per_wheel_rev()
                )
            },
        )?;
        within(d.time_constant_s, 0.0, 10.0, at.key("time_constant_s"))?;
        positive(d.accel_limit_rad_s2, at.key("accel_limit_rad_s2"))?;
        within(d.max_speed_rad_s, 1e-3, 1000.0, at.key("max_speed_rad_s"))?;
        within(d.command_timeout_s, 1e-3, 60.0, at.key("command_timeout_s"))?;

        within(w.sim.step_s, 1e-5, 0.01, KeyPath::root("sim").key("step_s"))?;

        for (i, walker) in w.walkers.iter().enumerate() {
            let d = crate::clearance::footprint_distance(
                w,
                w.start,
                &walker.footprint,
                walker.position(0.0),
            );
            if d <= 0.0 {
                let p = walker.position(0.0);
                return Err((
                    KeyPath::root("walker").idx(i).key("path"),
                    format!(
                        "the walker stands at ({}, {}) at time 0, on the vehicle's footprint at the start",
                        p.x, p.y
                    ),
                ));
            }
        }
        for (pose, table, what) in [(&w.start, "start", "start"), (&w.goal, "goal", "goal")] {
            if let Some(id) = crate::clearance::touching(w, *pose) {
                let name = w
                    .object(id)
                    .and_then(|o| o.name.as_deref())
                    .map(|n| format!(" \"{n}\""))
                    .unwrap_or_default();
                return Err((
                    KeyPath::root(table),
                    format!(
                        "the vehicle's footprint at the {what} ({}, {}, {}) touches {id}{name}",
                        pose.x, pose.y, pose.theta
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The span of the deepest node of `path` that exists in the document: the key's span
    /// for a table key, the element's span for an array index.
    fn locate(doc: &DeTable<'_>, path: &KeyPath) -> Option<Range<usize>> {
        let mut table = Some(doc);
        let mut array: Option<&[toml::Spanned<DeValue<'_>>]> = None;
        let mut best = None;
        for seg in &path.0 {
            let value = match seg {
                Seg::Key(k) => {
                    let Some(t) = table else { break };
                    let Some((ks, v)) =
                        t.iter().find(|(ks, _)| ks.get_ref().as_ref() == k.as_str())
                    else {
                        break;
                    };
                    best = Some(ks.span());
                    v
                }
                Seg::Index(i) => {
                    let Some(a) = array else { break };
                    let Some(v) = a.get(*i) else { break };
                    best = Some(v.span());
                    v
                }
            };
            table = None;
            array = None;
            match value.get_ref() {
                DeValue::Table(t) => table = Some(t),
                DeValue::Array(a) => array = Some(a),
                _ => {}
            }
        }
        best
    }

    pub(super) fn parse(text: &str, path: &Path) -> Result<World, WorldError> {
        let file = path.to_path_buf();
        let doc = DeTable::parse(text).map_err(|e| WorldError::Syntax {
            file: file.clone(),
            line: e.span().map(|s| line_of(text, s.start)),
            message: one_line(e.message()),
        })?;
        let line_at = |key: &KeyPath| locate(doc.get_ref(), key).map(|s| line_of(text, s.start));
        let de = toml::Deserializer::parse(text).map_err(|e| WorldError::Syntax {
            file: file.clone(),
            line: e.span().map(|s| line_of(text, s.start)),
            message: one_line(e.message()),
        })?;
        let raw: RawWorld = serde_path_to_error::deserialize(de).map_err(|e| {
            let mut key = KeyPath(
                e.path()
                    .iter()
                    .filter_map(|s| match s {
                        serde_path_to_error::Segment::Seq { index } => Some(Seg::Index(*index)),
                        serde_path_to_error::Segment::Map { key } => Some(Seg::Key(key.clone())),
                        serde_path_to_error::Segment::Enum { variant } => {
                            Some(Seg::Key(variant.clone()))
                        }
                        serde_path_to_error::Segment::Unknown => None,
                    })
                    .collect(),
            );
            let inner = e.into_inner();
            let message = one_line(inner.message());
            let mut line = None;
            // serde names a missing or unknown key only in the message: put it in the path.
            let named = message
                .strip_prefix("missing field `")
                .map(|m| (m, true))
                .or_else(|| message.strip_prefix("unknown field `").map(|m| (m, false)));
            if let Some((rest, missing)) = named
                && let Some(name) = rest.split('`').next()
            {
                let container = key.clone();
                if key.0.last() != Some(&Seg::Key(name.to_string())) {
                    key.0.push(Seg::Key(name.to_string()));
                }
                // A missing key is located at its table; an unknown one at itself.
                line = if missing {
                    line_at(&container)
                } else {
                    line_at(&key)
                };
            }
            let line = line
                .or_else(|| inner.span().map(|s| line_of(text, s.start)))
                .or_else(|| line_at(&key));
            WorldError::Schema {
                file: file.clone(),
                line,
                key: key.to_string(),
                message,
            }
        })?;
        let invalid = |(key, message): Invalid| WorldError::Invalid {
            file: file.clone(),
            line: line_at(&key),
            key: key.to_string(),
            message,
        };
        let world = convert(raw, path).map_err(invalid)?;
        validate(&world).map_err(invalid)?;
        Ok(world)
    }
}

#[cfg(test)]
mod test {
    use super::*;

    const MINIMAL: &str = "seed = 1\n[start]\nx = 0.0\ny = 0.0\n[goal]\nx = 5.0\ny = 0.0\n";

    fn parse(text: &str) -> Result<World, WorldError> {
        World::parse(text, Path::new("worlds/hall.toml"))
    }

    #[test]
    fn minimal_world_takes_the_defaults() {
        let w = parse(MINIMAL).unwrap();
        assert_eq!(w.seed, 1);
        assert_eq!(w.laser, LaserParams::default());
        assert_eq!(w.laser.beams(), 541);
        assert_eq!(w.drives.counts_per_wheel_rev(), 81_920.0);
        assert!(w.walls.is_empty());
    }

    #[test]
    fn errors_name_file_line_and_key() {
        // Four obstacles; the fourth one's radius is negative.
        let mut text = String::from(MINIMAL);
        let good =
            "[[obstacle]]\nshape = \"circle\"\ncenter = [2.0, -2.0]\nradius = 0.2\nknown = false\n";
        for _ in 0..3 {
            text.push_str(good);
        }
        text.push_str(
            "[[obstacle]]\nshape = \"circle\"\ncenter = [3.0, 3.0]\nradius = -1\nknown = true\n",
        );
        let line = text.lines().position(|l| l == "radius = -1").unwrap() + 1;
        let e = parse(&text).unwrap_err();
        assert_eq!(
            e.to_string(),
            format!("worlds/hall.toml:{line}: obstacle[3].radius: must be > 0 (got -1)")
        );
        assert!(matches!(e, WorldError::Invalid { .. }));
    }

    #[test]
    fn schema_errors_name_line_and_key() {
        let e = parse(&format!("{MINIMAL}[laser]\nofset_m = 0.3\n")).unwrap_err();
        assert!(matches!(e, WorldError::Schema { .. }), "{e}");
        assert_eq!(e.key(), "laser.ofset_m");
        assert_eq!(e.line(), Some(9));

        let e = parse(&format!("{MINIMAL}[[pole]]\nradius = 0.1\n")).unwrap_err();
        assert_eq!(e.key(), "pole[0].center", "{e}");
        assert_eq!(e.line(), Some(8), "{e}");

        let e = parse(&format!("{MINIMAL}[drives]\ngear_ratio = \"twenty\"\n")).unwrap_err();
        assert_eq!(e.key(), "drives.gear_ratio", "{e}");
        assert_eq!(e.line(), Some(9), "{e}");

        let e = parse(&format!(
            "{MINIMAL}[[obstacle]]\nshape = \"box\"\nknown = true\n"
        ))
        .unwrap_err();
        assert_eq!(e.key(), "obstacle[0].shape", "{e}");
        assert_eq!(e.line(), Some(9), "{e}");

        let e = parse("seed = 1\n[start]\nx = 0.0\ny = 0.0\n").unwrap_err();
        assert_eq!(e.key(), "goal", "{e}");

        let e = parse("seed = 1\n[start\n").unwrap_err();
        assert!(matches!(e, WorldError::Syntax { line: Some(2), .. }), "{e}");
    }

    #[test]
    fn invalid_values_name_line_and_key() {
        let cases: &[(&str, &str, usize)] = &[
            ("[laser]\nresolution_deg = 1.0\n", "laser.resolution_deg", 9),
            ("[slip]\nglobal = 1.0\n", "slip.global", 9),
            (
                "[[slip.patch]]\nshape = \"rect\"\nmin = [0.0, 0.0]\nmax = [1.0, 1.0]\nslip = -0.1\n",
                "slip.patch[0].slip",
                12,
            ),
            (
                "[[wall]]\nshape = \"polygon\"\npoints = [[0.0, 3.0], [1.0, 3.0]]\n",
                "wall[0].points",
                10,
            ),
            (
                "[[wall]]\nshape = \"circle\"\ncenter = [0.0, 3.0]\nradius = 0.5\npoints = [[0.0, 3.0]]\n",
                "wall[0].points",
                12,
            ),
            (
                "[[obstacle]]\nshape = \"circle\"\nknown = true\nradius = 0.5\n",
                "obstacle[0].center",
                8,
            ),
            (
                "[[obstacle]]\nshape = \"rect\"\nknown = true\nmin = [1.0, 1.0]\nmax = [0.0, 2.0]\n",
                "obstacle[0].max",
                12,
            ),
            (
                "[[reflector]]\nx = 3.0\ny = 3.0\nradius = 0.8\n",
                "reflector[0].radius",
                11,
            ),
            ("[nav200]\nmin_reflectors = 0\n", "nav200.min_reflectors", 9),
            (
                "[drives]\ntime_constant_s = -0.1\n",
                "drives.time_constant_s",
                9,
            ),
            ("[sim]\nstep_s = 0.5\n", "sim.step_s", 9),
        ];
        for (extra, key, line) in cases {
            let e = parse(&format!("{MINIMAL}{extra}")).unwrap_err();
            assert_eq!(e.key(), *key, "{e}");
            assert_eq!(e.line(), Some(*line), "{e}");
        }
    }

    const PERSON: &str = "[[walker]]\nname = \"person\"\nradius = 0.2\npath = [[5.0, 3.0], [5.0, -3.0]]\nspeed = 1.2\n";

    #[test]
    fn a_walker_can_start_by_distance() {
        let w = parse(&format!("{MINIMAL}{PERSON}start_when_within_m = 2.5\n")).unwrap();
        let p = &w.walkers[0];
        assert_eq!((p.start_when_within_m, p.triggered_at), (Some(2.5), None));
        // It waits for the vehicle: still at its first waypoint long after start_time.
        assert!(p.position(100.0).dist(Vec2::new(5.0, 3.0)) < 1e-9);
        assert!(p.trigger_fires(Vec2::new(5.0, 0.5), 3.0));
        assert!(!p.trigger_fires(Vec2::new(5.0, 0.4), 3.0));
    }

    #[test]
    fn walkers_are_read_with_their_defaults() {
        let w = parse(&format!(
            "{MINIMAL}{PERSON}start_time = 4.5\n[[walker]]\npoints = [[-0.3, -0.2], [0.3, -0.2], [0.3, 0.2], [-0.3, 0.2]]\npath = [[2.0, 2.0], [3.0, 2.0, 1.5], [3.0, 3.0]]\nspeed = 0.5\nloop = true\n"
        ))
        .unwrap();
        assert_eq!(w.walkers.len(), 2);
        let p = &w.walkers[0];
        assert_eq!(p.name.as_deref(), Some("person"));
        assert_eq!(p.footprint.bound().radius, 0.2);
        assert_eq!((p.speed, p.start_time, p.looped), (1.2, 4.5, false));
        assert_eq!(p.reflectivity, 0.4);
        // 6 m at 1.2 m/s from 4.5 s: halfway (y = 0) at 7 s.
        assert!(p.position(7.0).dist(Vec2::new(5.0, 0.0)) < 1e-9);
        assert_eq!((p.start_when_within_m, p.triggered_at), (None, None));
        let t = &w.walkers[1];
        assert!(t.looped && t.start_time == 0.0);
        assert_eq!(t.waits, vec![0.0, 1.5, 0.0]);
        assert!(matches!(t.footprint, Shape::Polygon(_)));
        let id = ObjectId {
            kind: ObjectKind::Walker,
            index: 1,
        };
        assert_eq!(id.to_string(), "walker[1]");
        assert_eq!(w.walker(id), Some(t));
        assert_eq!(w.object(id), None);
        assert_eq!(w.bodies().count(), 0, "walkers are not still bodies");
    }

    #[test]
    fn walker_errors_name_line_and_key() {
        let at = |extra: &str| parse(&format!("{MINIMAL}{extra}")).unwrap_err();
        let cases: &[(&str, &str, usize)] = &[
            // line 8 is [[walker]], 9 name, 10 radius, 11 path, 12 speed.
            (
                &format!("{PERSON}speed_m_s = 1.0\n"),
                "walker[0].speed_m_s",
                13,
            ),
            (
                "[[walker]]\nradius = 0.2\npath = [[0.0, 3.0], [1.0, 3.0]]\n",
                "walker[0].speed",
                8,
            ),
            (
                "[[walker]]\npath = [[0.0, 3.0], [1.0, 3.0]]\nspeed = 1.0\n",
                "walker[0].radius",
                8,
            ),
            (
                "[[walker]]\nradius = 0.2\npoints = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]\npath = [[0.0, 3.0], [1.0, 3.0]]\nspeed = 1.0\n",
                "walker[0].points",
                10,
            ),
            (
                "[[walker]]\nradius = -0.2\npath = [[0.0, 3.0], [1.0, 3.0]]\nspeed = 1.0\n",
                "walker[0].radius",
                9,
            ),
            (
                "[[walker]]\nradius = 0.2\npath = [[0.0, 3.0]]\nspeed = 1.0\n",
                "walker[0].path",
                10,
            ),
            (
                "[[walker]]\nradius = 0.2\npath = [[0.0, 3.0], [0.0, 3.0]]\nspeed = 1.0\n",
                "walker[0].path",
                10,
            ),
            (
                "[[walker]]\nradius = 0.2\npath = [[0.0, 3.0], [1.0, 3.0]]\nspeed = 0.0\n",
                "walker[0].speed",
                11,
            ),
            (
                "[[walker]]\nradius = 0.2\npath = [[0.0, 3.0], [1.0, 3.0]]\nspeed = 1.0\nstart_time = -1.0\n",
                "walker[0].start_time",
                12,
            ),
            (
                "[[walker]]\nradius = 0.2\npath = [[0.0, 3.0], [1.0, 3.0]]\nspeed = 1.0\nstart_when_within_m = 0.0\n",
                "walker[0].start_when_within_m",
                12,
            ),
            (
                "[[walker]]\nradius = 0.2\npath = [[0.0, 3.0], [1.0, 3.0]]\nspeed = 1.0\nstart_when_within_m = \"near\"\n",
                "walker[0].start_when_within_m",
                12,
            ),
            (
                "[[walker]]\nradius = 0.2\npath = [[0.0, 3.0], [1.0, 3.0]]\nspeed = 1.0\nloop = \"yes\"\n",
                "walker[0].loop",
                12,
            ),
            (
                "[[walker]]\nradius = 0.2\npath = [[0.0, 3.0], [1.0, 3.0, 2.0, 4.0]]\nspeed = 1.0\n",
                "walker[0].path[1]",
                10,
            ),
            (
                "[[walker]]\nradius = 0.2\npath = [[0.0, 3.0, -1.0], [1.0, 3.0]]\nspeed = 1.0\n",
                "walker[0].path[0]",
                10,
            ),
            // Standing on the vehicle at the start (0, 0) at time 0.
            (
                "[[walker]]\nradius = 0.2\npath = [[0.3, 0.0], [1.0, 3.0]]\nspeed = 1.0\n",
                "walker[0].path",
                10,
            ),
        ];
        for (extra, key, line) in cases {
            let e = at(extra);
            assert_eq!(e.key(), *key, "{e}");
            assert_eq!(e.line(), Some(*line), "{e}");
        }
        let e = at(&PERSON.repeat(MAX_WALKERS + 1));
        assert_eq!(e.key(), "walker[8]", "{e}");
        assert!(e.to_string().contains("at most 8 walkers"), "{e}");
    }

    #[test]
    fn start_inside_an_obstacle_is_refused() {
        let e = parse(&format!(
            "{MINIMAL}[[obstacle]]\nname = \"crate\"\nshape = \"circle\"\ncenter = [0.3, 0.0]\nradius = 0.2\nknown = false\n"
        ))
        .unwrap_err();
        assert_eq!(e.key(), "start");
        assert_eq!(e.line(), Some(2));
        assert!(e.to_string().contains("obstacle[0] \"crate\""), "{e}");
    }

    #[test]
    fn read_error_names_the_file() {
        let e = World::load(Path::new("/nonexistent/world.toml")).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("/nonexistent/world.toml: cannot read:"),
            "{e}"
        );
    }

    #[test]
    fn slip_takes_the_largest() {
        let mut s = Slip {
            global: 0.02,
            patches: vec![],
        };
        for (slip, x) in [(0.1, 0.0), (0.3, 0.5)] {
            s.patches.push(SlipPatch {
                name: None,
                area: Shape::Circle(Circle {
                    center: Vec2::new(x, 0.0),
                    radius: 1.0,
                }),
                slip,
            });
        }
        assert_eq!(s.at(Vec2::new(-0.9, 0.0)), 0.1);
        assert_eq!(s.at(Vec2::new(0.2, 0.0)), 0.3);
        assert_eq!(s.at(Vec2::new(5.0, 0.0)), 0.02);
    }

    #[test]
    fn the_crossing_world_is_the_paper_hall_with_a_person_crossing_the_route() {
        let text = include_str!("../worlds/crossing.toml");
        let w = World::parse(text, Path::new("worlds/crossing.toml")).unwrap();
        let paper = World::paper_hall().unwrap();
        assert_eq!((w.start, w.goal), (paper.start, paper.goal));
        assert_eq!(w.walls, paper.walls);
        assert_eq!(w.obstacles, paper.obstacles);
        assert_eq!(w.poles, paper.poles);
        assert_eq!(w.reflectors, paper.reflectors);
        assert_eq!(w.walkers.len(), 1);
        let mut p = w.walkers[0].clone();
        // A person: 0.4 m across, walking at 1.2 m/s.
        assert_eq!(p.footprint.bound().radius, 0.2);
        assert_eq!(p.speed, 1.2);
        // It starts when the vehicle comes near: with the axle on the route's centre line
        // (y = -0.215) 1.16 m short of the person's line (x = 4.14), not at 4.12.
        let d = p
            .start_when_within_m
            .expect("the person starts by distance");
        assert!(p.trigger_fires(Vec2::new(4.14, -0.215), 0.0), "{d}");
        assert!(!p.trigger_fires(Vec2::new(4.12, -0.215), 0.0), "{d}");
        assert_eq!(
            p.position(1e3),
            Vec2::new(5.3, 1.05),
            "it waits for the vehicle"
        );
        // Fired at 10 s: it crosses the centre line 1.055 s later.
        p.triggered_at = Some(10.0);
        let t = p.start() + (1.05 + 0.215) / 1.2;
        assert!(p.position(t).dist(Vec2::new(5.3, -0.215)) < 1e-9);
        // Never inside a still object along its way.
        for k in 0..=100 {
            let at = p.position(p.start() + k as f64 * 0.05);
            for body in w.bodies().filter(|b| b.id.kind != ObjectKind::Reflector) {
                let d = body.object.shape.distance_to_point(at);
                assert!(d > 0.2, "{at:?} is {d} m from {}", body.id);
            }
        }
    }

    #[test]
    fn example_and_default_worlds_load() {
        let e = World::parse(EXAMPLE_TOML, Path::new("worlds/example.toml"));
        assert!(e.is_ok(), "{}", e.unwrap_err());
        let w = World::paper_hall();
        assert!(w.is_ok(), "{}", w.unwrap_err());
    }
}
