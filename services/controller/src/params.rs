//! Parameters of the reference generator and the controller, and their validation.

use core::f64::consts::PI;
use core::fmt;

use agv_model::DiffDrive;

use crate::law::Gains;

/// Everything the reference generator and the controller need, in SI units.
///
/// [`Params::paper`] (also the [`Default`]) holds Table 1 (r, b, k1, k2, k3) and, for what the
/// paper leaves open, the defaults of this stack's configuration (`agv-config`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    /// Wheel radius and half track (Table 1: r = 0.09 m, b = 0.3 m).
    pub drive: DiffDrive,
    /// k1, k2, k3 of eq. (40) (Table 1: 0.7, 6, 0.5).
    pub gains: Gains,
    /// Nominal reference speed V_r along the path, m/s (section 5.2: constant).
    pub reference_speed_m_s: f64,
    /// Acceleration and deceleration of the reference, m/s^2: V_r ramps up from rest, slows
    /// down before corners whose curvature needs it and before turns in place, and comes to
    /// rest at the end of the path (the paper's V_r is constant and stops dead).
    pub reference_accel_m_s2: f64,
    /// Largest reference turn rate omega_r, rad/s: on a corner arc V_r is lowered so that
    /// `V_r / R <= max_reference_omega_rad_s`; turns in place run at up to this rate.
    pub max_reference_omega_rad_s: f64,
    /// Distance before (and after) a path vertex where the corner arc starts (ends), m. It is
    /// shortened to half of each adjacent segment so that arcs never overlap.
    pub corner_blend_m: f64,
    /// Largest number of curvature steps N of a corner blend (1..=8). A corner is `2 N` arcs
    /// whose curvature rises in N equal steps and falls back (a discretised clothoid pair), so
    /// that omega_r changes by `1/N` of its peak at a time instead of jumping to it (which the
    /// acceleration limit cannot follow); N = 1 is a single circular arc. More steps need a
    /// tighter peak radius (x1.5 for N = 4 at 90 degrees), hence a lower corner speed.
    pub corner_steps: u32,
    /// Each isolated corner (a straight piece on both sides) gets as few steps (up to
    /// `corner_steps`) as keep every omega_r step below this, rad/s. The vertices of a
    /// densely sampled curve (closer than `2 corner_blend_m`) keep single arcs.
    pub corner_omega_step_rad_s: f64,
    /// Corners sharper than this (rad, in (0, pi)) are not rounded: the reference stops at
    /// the vertex and turns in place.
    pub max_blend_angle_rad: f64,
    /// When a new path is anchored and its first heading differs from the vehicle's by more
    /// than this (rad, in [0, pi]), the reference first turns in place to it; `pi` disables
    /// that turn.
    pub initial_turn_angle_rad: f64,
    /// A new path is anchored at its first point (not at the point closest to the vehicle)
    /// when the vehicle is farther than this from it, m.
    pub reanchor_distance_m: f64,
    /// Largest wheel speed commanded, rad/s.
    pub max_wheel_speed_rad_s: f64,
    /// Largest wheel acceleration commanded, rad/s^2.
    pub max_wheel_accel_rad_s2: f64,
    /// The goal is reached within this distance of the path's last point, m.
    pub goal_position_tolerance_m: f64,
    /// The goal is reached within this heading error, rad.
    pub goal_heading_tolerance_rad: f64,
    /// A pose whose position standard deviation (the square root of the largest eigenvalue
    /// of its covariance's x-y block) exceeds this is not trusted: the controller stops, m.
    /// (The goal asks for more: [`crate::GOAL_SIGMAS`] of it within
    /// `goal_position_tolerance_m`.)
    pub max_position_sigma_m: f64,
    /// The reference's forward speed cap on a `Degraded` pose, m/s.
    pub degraded_speed_m_s: f64,
    /// A pose older than this is stale: the controller stops, s. Also the longest time step
    /// the controller integrates in one cycle (a longer gap is clamped and reported).
    pub pose_timeout_s: f64,
    /// A path older than this is stale: the controller stops, s. `None`: a path stays valid
    /// until the next one (the planner publishes on replans, not periodically).
    pub path_timeout_s: Option<f64>,
    /// Time step assumed for the first cycle, when there is no previous cycle, s.
    pub nominal_period_s: f64,
}

impl Params {
    /// Table 1 of the paper plus this stack's defaults (V_r = 0.3 m/s, wheels up to 8 rad/s
    /// and 8 rad/s^2, goal within 3 cm and 0.05 rad, stop above 10 cm of position standard
    /// deviation, pose deadline 50 ms, 10 ms period) and
    /// this crate's choices for what the paper leaves open (corners, ramps).
    pub fn paper() -> Self {
        crate::params_from_config(&agv_config::Config::default())
    }

    /// Checks every parameter; the first violation is returned.
    pub fn validate(&self) -> Result<(), ParamsError> {
        let positive: [(&'static str, f64); 18] = [
            ("drive.wheel_radius", self.drive.wheel_radius),
            ("drive.half_track", self.drive.half_track),
            ("gains.k1", self.gains.k1),
            ("gains.k2", self.gains.k2),
            ("gains.k3", self.gains.k3),
            ("reference_speed_m_s", self.reference_speed_m_s),
            ("reference_accel_m_s2", self.reference_accel_m_s2),
            ("max_reference_omega_rad_s", self.max_reference_omega_rad_s),
            ("max_wheel_speed_rad_s", self.max_wheel_speed_rad_s),
            ("max_wheel_accel_rad_s2", self.max_wheel_accel_rad_s2),
            ("goal_position_tolerance_m", self.goal_position_tolerance_m),
            (
                "goal_heading_tolerance_rad",
                self.goal_heading_tolerance_rad,
            ),
            ("max_position_sigma_m", self.max_position_sigma_m),
            ("degraded_speed_m_s", self.degraded_speed_m_s),
            ("pose_timeout_s", self.pose_timeout_s),
            ("nominal_period_s", self.nominal_period_s),
            ("reanchor_distance_m", self.reanchor_distance_m),
            ("corner_omega_step_rad_s", self.corner_omega_step_rad_s),
        ];
        for (name, value) in positive {
            check_positive(name, value)?;
        }
        if !self.corner_blend_m.is_finite() || self.corner_blend_m < 0.0 {
            return Err(ParamsError::Negative {
                name: "corner_blend_m",
                value: self.corner_blend_m,
            });
        }
        if !(1..=crate::reference::MAX_CORNER_STEPS).contains(&self.corner_steps) {
            return Err(ParamsError::CornerStepsOutOfRange {
                value: self.corner_steps,
                max: crate::reference::MAX_CORNER_STEPS,
            });
        }
        if let Some(t) = self.path_timeout_s {
            check_positive("path_timeout_s", t)?;
        }
        let a = self.max_blend_angle_rad;
        if !(a > 0.0 && a < PI) {
            return Err(ParamsError::AngleOutOfRange {
                name: "max_blend_angle_rad",
                value: a,
                min: 0.0,
                max: PI,
            });
        }
        let a = self.initial_turn_angle_rad;
        if !(0.0..=PI).contains(&a) {
            return Err(ParamsError::AngleOutOfRange {
                name: "initial_turn_angle_rad",
                value: a,
                min: 0.0,
                max: PI,
            });
        }
        let wheel_limit = self.max_wheel_speed_rad_s * self.drive.wheel_radius;
        if self.reference_speed_m_s > wheel_limit {
            return Err(ParamsError::ReferenceTooFast {
                speed_m_s: self.reference_speed_m_s,
                wheel_limit_m_s: wheel_limit,
            });
        }
        Ok(())
    }

    /// The pseudo-radius rho (m) of a turn in place: its length in path parameter is
    /// `rho * |turn angle|`, so that at the nominal speed it turns at the largest reference
    /// rate (`rho = V_r / omega_max`).
    pub(crate) fn turn_radius(&self) -> f64 {
        self.reference_speed_m_s / self.max_reference_omega_rad_s
    }
}

impl Default for Params {
    fn default() -> Self {
        Self::paper()
    }
}

fn check_positive(name: &'static str, value: f64) -> Result<(), ParamsError> {
    if !value.is_finite() {
        Err(ParamsError::NotFinite { name, value })
    } else if value <= 0.0 {
        Err(ParamsError::NotPositive { name, value })
    } else {
        Ok(())
    }
}

/// Why [`Params::validate`] (and so [`crate::Controller::new`]) refused a parameter set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ParamsError {
    /// A parameter is NaN or infinite.
    NotFinite {
        /// Name of the field.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// A parameter that must be > 0 is not.
    NotPositive {
        /// Name of the field.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// A parameter that must be >= 0 (and finite) is not.
    Negative {
        /// Name of the field.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// An angle is outside its range.
    AngleOutOfRange {
        /// Name of the field.
        name: &'static str,
        /// Its value, rad.
        value: f64,
        /// Lower end of the range, rad.
        min: f64,
        /// Upper end of the range, rad.
        max: f64,
    },
    /// `corner_steps` is 0 or above the largest supported.
    CornerStepsOutOfRange {
        /// Its value.
        value: u32,
        /// The largest supported.
        max: u32,
    },
    /// The reference speed needs more than the wheel-speed limit allows, even straight ahead.
    ReferenceTooFast {
        /// `reference_speed_m_s`.
        speed_m_s: f64,
        /// `max_wheel_speed_rad_s * wheel_radius`, m/s.
        wheel_limit_m_s: f64,
    },
}

impl fmt::Display for ParamsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            ParamsError::NotFinite { name, value } => {
                write!(
                    f,
                    "controller.{name}: must be a finite number (got {value})"
                )
            }
            ParamsError::NotPositive { name, value } => {
                write!(f, "controller.{name}: must be > 0 (got {value})")
            }
            ParamsError::Negative { name, value } => {
                write!(f, "controller.{name}: must be >= 0 (got {value})")
            }
            ParamsError::AngleOutOfRange {
                name,
                value,
                min,
                max,
            } => write!(
                f,
                "controller.{name}: must be within [{min}, {max}] rad (got {value})"
            ),
            ParamsError::CornerStepsOutOfRange { value, max } => {
                write!(
                    f,
                    "controller.corner_steps: must be within 1..={max} (got {value})"
                )
            }
            ParamsError::ReferenceTooFast {
                speed_m_s,
                wheel_limit_m_s,
            } => write!(
                f,
                "controller.reference_speed_m_s: {speed_m_s} m/s needs more than the wheel-speed \
                 limit allows ({wheel_limit_m_s} m/s)"
            ),
        }
    }
}

impl std::error::Error for ParamsError {}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn paper_params_are_valid() {
        assert_eq!(Params::paper().validate(), Ok(()));
    }

    #[test]
    fn bad_params_are_named() {
        let mut p = Params::paper();
        p.gains.k2 = -6.0;
        let e = p.validate().unwrap_err();
        assert_eq!(e.to_string(), "controller.gains.k2: must be > 0 (got -6)");
        let mut p = Params::paper();
        p.reference_speed_m_s = 1.0;
        assert!(matches!(
            p.validate(),
            Err(ParamsError::ReferenceTooFast { .. })
        ));
        let mut p = Params::paper();
        p.max_blend_angle_rad = PI;
        assert!(matches!(
            p.validate(),
            Err(ParamsError::AngleOutOfRange { .. })
        ));
        let mut p = Params::paper();
        p.path_timeout_s = Some(f64::NAN);
        assert!(matches!(p.validate(), Err(ParamsError::NotFinite { .. })));
    }
}
