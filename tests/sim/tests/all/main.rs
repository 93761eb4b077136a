//! The integration tests of agv-sim, one binary with a module per topic.

mod determinism;
mod export;
mod paper_hall;
mod raycast;
mod robustness;
mod vehicle;

use std::path::Path;

use agv_sim::World;

/// A world with the vehicle at the origin facing +x, the goal 1 m ahead, and `extra` TOML
/// appended (objects, parameters).
pub fn world(extra: &str) -> World {
    let text = format!("seed = 1\n[start]\nx = 0.0\ny = 0.0\n[goal]\nx = 1.0\ny = 0.0\n{extra}");
    match World::parse(&text, Path::new("test.toml")) {
        Ok(w) => w,
        Err(e) => panic!("{e}\n{text}"),
    }
}

/// The default world.
pub fn paper_hall() -> World {
    match World::paper_hall() {
        Ok(w) => w,
        Err(e) => panic!("{e}"),
    }
}
