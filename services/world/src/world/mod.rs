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
//!
//! # Where the code is
//!
//! This module holds the world model ([`World`], its objects and their ids); its submodules
//! hold the device and vehicle parameters (`params`: [`VehicleGeometry`], [`Slip`],
//! [`LaserParams`], [`Nav200Params`], [`DriveParams`], [`SimParams`]), the errors (`error`:
//! [`WorldError`], [`InvalidWorld`]) and the file format (`file`: the TOML tables as serde
//! structures, their conversion into a [`World`], the value checks and the line location of
//! an error's key). Every public item is re-exported here, so its path is `agv_world::world::*`.

use std::fmt;
use std::path::{Path, PathBuf};

use agv_model::Pose2;

use crate::geometry::Shape;
use crate::walker::Walker;

mod error;
mod file;
mod params;

pub use error::{InvalidWorld, WorldError};
pub use params::{
    DriveParams, LaserParams, Nav200Params, SimParams, Slip, SlipPatch, VehicleGeometry,
};

/// The default world's text (`worlds/paper-hall.toml`).
pub const PAPER_HALL_TOML: &str = include_str!("../../worlds/paper-hall.toml");

/// The commented example of every key (`worlds/example.toml`).
pub const EXAMPLE_TOML: &str = include_str!("../../worlds/example.toml");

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
    /// Moving obstacles (at most [`MAX_WALKERS`](crate::walker::MAX_WALKERS)).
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
