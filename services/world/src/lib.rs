//! The description of a world the vehicle drives in, for the simulator that emulates it and
//! for the demo and its report that evaluate a run in it.
//!
//! A world is one TOML file: the hall, what stands in it (walls, known and unknown
//! obstacles, landmark poles, NAV200 reflectors), the floor's slip, the vehicle's true
//! geometry, the start and goal poses, and the parameters of the emulated devices. This crate
//! reads and checks it and answers what is geometric about it; it has no clock, no noise and
//! no physics (those are the simulator's, agv-sim in `tests/sim`).
//!
//! - [`world`]: the world file (format, loading, validation with file:line: key errors, worded
//!   and located by agv-config's [`diag`](agv_config::diag), as the vehicle configuration's).
//! - [`geometry`]: points, circles, simple polygons, bounding boxes and their tests.
//! - [`clearance`](mod@clearance): the distance from the vehicle's footprint to the nearest
//!   solid object.
//! - [`walker`]: moving obstacles (`[[walker]]`): a footprint walking a path of waypoints
//!   from a start time, its position a pure function of time, and the footprint's distance
//!   to the walkers at a time.
//! - [`export`]: the given map (the known objects) as an occupancy grid and as a ROS
//!   map_server YAML + PGM.
//!
//! `worlds/paper-hall.toml` is the default world (built in: [`World::paper_hall`]),
//! `worlds/example.toml` a commented example of every key, `worlds/crossing.toml` the paper's
//! hall with a person walking across the vehicle's route (`agv demo --world crossing`).
//!
//! ```
//! use agv_world::export::Cell;
//! use agv_world::{Layer, ObjectKind, OccupancyGrid, Vec2, World, clearance};
//!
//! let world = World::paper_hall().unwrap();
//! // The start pose is clear of every object (the loader refuses one that is not).
//! assert!(clearance(&world, world.start) > 0.0);
//! // The given map: the start's cell is free, the centre of a wall is occupied.
//! let grid = OccupancyGrid::rasterise(&world, 0.1, Layer::Known).unwrap();
//! let at = |p: Vec2| grid.cell_of(p).and_then(|(c, r)| grid.get(c, r));
//! assert_eq!(at(Vec2::new(world.start.x, world.start.y)), Some(Cell::Free));
//! let wall = world.bodies().find(|b| b.id.kind == ObjectKind::Wall).unwrap();
//! let b = wall.object.shape.bbox();
//! assert_eq!(at((b.min + b.max) * 0.5), Some(Cell::Occupied));
//! ```

#![deny(missing_docs)]
#![forbid(unsafe_code)]
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

pub mod clearance;
pub mod export;
pub mod geometry;
pub mod rig_fault;
pub mod walker;
pub mod world;

pub use clearance::{clearance, touching};
pub use export::{ExportError, Layer, OccupancyGrid, export_map};
pub use geometry::{Aabb, Circle, Polygon, Shape, Vec2};
pub use walker::{Walker, walker_clearance};
pub use world::{ObjectId, ObjectKind, World, WorldError};
