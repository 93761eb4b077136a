//! The world file's tables as serde reads them: one structure per table, each field as it
//! is written (shapes as their loose keys, optional values as `Option`); unknown keys are
//! refused. [`convert`](mod@super::convert) turns them into the model.

use serde::Deserialize;

use crate::world::{DriveParams, LaserParams, Nav200Params, SimParams, VehicleGeometry};

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawWorld {
    pub(super) seed: u64,
    pub(super) start: RawPose,
    pub(super) goal: RawPose,
    #[serde(default)]
    pub(super) vehicle: VehicleGeometry,
    #[serde(default)]
    pub(super) wall: Vec<RawWall>,
    #[serde(default)]
    pub(super) obstacle: Vec<RawObstacle>,
    #[serde(default)]
    pub(super) pole: Vec<RawPole>,
    #[serde(default)]
    pub(super) reflector: Vec<RawReflector>,
    #[serde(default)]
    pub(super) walker: Vec<RawWalker>,
    #[serde(default)]
    pub(super) slip: RawSlip,
    #[serde(default)]
    pub(super) laser: LaserParams,
    #[serde(default)]
    pub(super) nav200: Nav200Params,
    #[serde(default)]
    pub(super) drives: DriveParams,
    #[serde(default)]
    pub(super) sim: SimParams,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawPose {
    pub(super) x: f64,
    pub(super) y: f64,
    #[serde(default)]
    pub(super) theta: f64,
}

#[derive(Deserialize, Clone, Copy, PartialEq, Eq, Debug)]
#[serde(rename_all = "lowercase")]
pub(super) enum ShapeKind {
    Polygon,
    Rect,
    Circle,
}

impl ShapeKind {
    pub(super) fn name(self) -> &'static str {
        match self {
            ShapeKind::Polygon => "polygon",
            ShapeKind::Rect => "rect",
            ShapeKind::Circle => "circle",
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawWall {
    pub(super) shape: ShapeKind,
    pub(super) points: Option<Vec<[f64; 2]>>,
    pub(super) min: Option<[f64; 2]>,
    pub(super) max: Option<[f64; 2]>,
    pub(super) center: Option<[f64; 2]>,
    pub(super) radius: Option<f64>,
    pub(super) name: Option<String>,
    pub(super) reflectivity: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawObstacle {
    pub(super) shape: ShapeKind,
    pub(super) points: Option<Vec<[f64; 2]>>,
    pub(super) min: Option<[f64; 2]>,
    pub(super) max: Option<[f64; 2]>,
    pub(super) center: Option<[f64; 2]>,
    pub(super) radius: Option<f64>,
    pub(super) known: bool,
    pub(super) name: Option<String>,
    pub(super) reflectivity: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawPole {
    pub(super) center: [f64; 2],
    pub(super) radius: Option<f64>,
    pub(super) known: Option<bool>,
    pub(super) name: Option<String>,
    pub(super) reflectivity: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawReflector {
    pub(super) x: f64,
    pub(super) y: f64,
    pub(super) radius: Option<f64>,
    pub(super) name: Option<String>,
    pub(super) reflectivity: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawWalker {
    pub(super) radius: Option<f64>,
    pub(super) points: Option<Vec<[f64; 2]>>,
    pub(super) path: Vec<Vec<f64>>,
    pub(super) speed: f64,
    #[serde(default)]
    pub(super) start_time: f64,
    pub(super) start_when_within_m: Option<f64>,
    #[serde(default, rename = "loop")]
    pub(super) looped: bool,
    pub(super) name: Option<String>,
    pub(super) reflectivity: Option<f64>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSlip {
    #[serde(default)]
    pub(super) global: f64,
    #[serde(default)]
    pub(super) patch: Vec<RawPatch>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawPatch {
    pub(super) shape: ShapeKind,
    pub(super) points: Option<Vec<[f64; 2]>>,
    pub(super) min: Option<[f64; 2]>,
    pub(super) max: Option<[f64; 2]>,
    pub(super) center: Option<[f64; 2]>,
    pub(super) radius: Option<f64>,
    pub(super) slip: f64,
    pub(super) name: Option<String>,
}
