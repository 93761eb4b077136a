//! The decision over time: stop, slow down, release, and the state as a sample.

use agv_ipc_types::{FieldReason, FieldShape, FieldState, LaserScan, SafetyField};

use crate::field::{Fields, Motion, Params, StopShape};
use crate::scan::{Beam, Evaluator, Judgement};

/// What the field asks of the wheel command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Decision {
    /// Let the command through.
    Clear,
    /// Limit the forward speed to this, m/s (keeping the curvature).
    Warning {
        /// The limit, m/s.
        limit_m_s: f64,
    },
    /// Target 0 to both drives.
    ProtectiveStop,
}

/// The protective field over time: feed it every scan ([`Monitor::on_scan`]) and every
/// control period ([`Monitor::on_tick`]) with the time and the motion; it says what the
/// wheel command may be ([`Monitor::decision`]) and keeps the state as a [`SafetyField`].
///
/// - A valid beam in the protective field stops at once, whatever the state.
/// - No scan for `max_scan_age_s` (or a scan that old on arrival) while moving stops too.
/// - A stop is released only after fresh scans showed the release field clear for
///   `release_s`: the protective field sized for at least the warning speed, in the
///   direction and shape the stop began in. So a vehicle stopped in front of something it
///   would hit again on resuming stays stopped, instead of chattering.
/// - A beam in the warning field limits the speed; the limit is released after
///   `release_s` without one.
///
/// Pure: time is an argument, nothing allocates.
#[derive(Debug, Clone)]
pub struct Monitor {
    params: Params,
    evaluator: Evaluator,
    sample: SafetyField,
    last_scan_s: Option<f64>,
    stop_clear_since_s: Option<f64>,
    warning_clear_since_s: Option<f64>,
    stop_shape: Option<StopShape>,
    last_update_s: Option<f64>,
}

impl Monitor {
    /// A monitor in state Clear, reason no scan yet.
    pub fn new(params: Params) -> Self {
        let sample = SafetyField {
            state: FieldState::Clear.code(),
            reason: FieldReason::NoScanYet.code(),
            speed_limit_m_s: -1.0,
            scan_age_s: -1.0,
            closest_beam: u32::MAX,
            protective_length_m: params.safety.protective_length_m(0.0),
            warning_length_m: params.safety.protective_length_m(0.0)
                + params.safety.warning_extra_m,
            ..SafetyField::default()
        };
        Self {
            evaluator: Evaluator::new(params.mount),
            params,
            sample,
            last_scan_s: None,
            stop_clear_since_s: None,
            warning_clear_since_s: None,
            stop_shape: None,
            last_update_s: None,
        }
    }

    /// The settings.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// The state as a sample (its `origin_ns` the judged scan's; `seq` and `stamp_ns` are
    /// the publisher's).
    pub fn sample(&self) -> &SafetyField {
        &self.sample
    }

    /// The state.
    pub fn state(&self) -> FieldState {
        FieldState::from_code(self.sample.state).unwrap_or(FieldState::ProtectiveStop)
    }

    /// What the wheel command may be now.
    pub fn decision(&self) -> Decision {
        match self.state() {
            FieldState::Clear => Decision::Clear,
            FieldState::Warning => Decision::Warning {
                limit_m_s: self.params.safety.warning_speed_m_s,
            },
            FieldState::ProtectiveStop => Decision::ProtectiveStop,
        }
    }

    /// The fields for `motion` as this monitor judges them now (for viewers and plots).
    pub fn fields(&self, motion: Motion) -> Fields {
        Fields::for_motion(&self.params, motion, self.stop_shape)
    }

    fn account(&mut self, now_s: f64) {
        if let Some(t) = self.last_update_s {
            let dt = now_s - t;
            if dt > 0.0 && dt.is_finite() && self.state() == FieldState::ProtectiveStop {
                self.sample.held_s += dt;
            }
        }
        if self.last_update_s.is_none_or(|t| now_s > t) {
            self.last_update_s = Some(now_s);
        }
    }

    fn set(&mut self, state: FieldState, reason: FieldReason) {
        let was = self.state();
        if state == FieldState::ProtectiveStop && was != FieldState::ProtectiveStop {
            self.sample.protective_stops = self.sample.protective_stops.wrapping_add(1);
        }
        if state == FieldState::Warning && was == FieldState::Clear {
            self.sample.warning_slowdowns = self.sample.warning_slowdowns.wrapping_add(1);
        }
        if state != FieldState::ProtectiveStop {
            self.stop_shape = None;
            self.stop_clear_since_s = None;
        }
        if state != FieldState::Warning {
            self.warning_clear_since_s = None;
        }
        self.sample.state = state.code();
        self.sample.reason = reason.code();
        self.sample.speed_limit_m_s = match state {
            FieldState::Clear => -1.0,
            FieldState::Warning => self.params.safety.warning_speed_m_s,
            FieldState::ProtectiveStop => 0.0,
        };
    }

    fn stop(&mut self, reason: FieldReason, motion: Motion) {
        if self.state() != FieldState::ProtectiveStop {
            self.stop_shape = Some(StopShape {
                reversing: motion.reverse_m_s() > motion.forward_m_s(),
                turning: motion.turning_on_the_spot(&self.params.safety),
            });
        }
        self.set(FieldState::ProtectiveStop, reason);
        self.stop_clear_since_s = None;
    }

    fn stale(&self, now_s: f64) -> Option<FieldReason> {
        match self.last_scan_s {
            None => Some(FieldReason::NoScanYet),
            // A time that is not a number is as stale as can be.
            Some(t) if (now_s - t).is_nan() || now_s - t > self.params.safety.max_scan_age_s => {
                Some(FieldReason::ScanStale)
            }
            Some(_) => None,
        }
    }

    /// Judges one scan at `now_s`; `age_s` is how old it is (now minus its origin stamp).
    /// Returns the state to publish (after every scan).
    pub fn on_scan(
        &mut self,
        now_s: f64,
        age_s: f64,
        scan: &LaserScan,
        motion: Motion,
    ) -> &SafetyField {
        self.account(now_s);
        let age_s = if age_s.is_finite() {
            age_s.max(0.0)
        } else {
            f64::INFINITY
        };
        let fields = Fields::for_motion(&self.params, motion, self.stop_shape);
        let j = self.evaluator.evaluate(scan, &fields);
        let taken_s = now_s - age_s;
        if self.last_scan_s.is_none_or(|t| taken_s > t) {
            self.last_scan_s = Some(taken_s);
        }
        let fresh = age_s <= self.params.safety.max_scan_age_s;
        let release_s = self.params.safety.release_s;
        if j.protective.is_some() {
            self.stop(FieldReason::BeamInProtectiveField, motion);
        } else if !fresh && motion.moving {
            self.stop(FieldReason::ScanStale, motion);
        } else {
            match self.state() {
                FieldState::ProtectiveStop => {
                    if !fresh || j.in_release {
                        self.stop_clear_since_s = None;
                        let reason = if fresh {
                            FieldReason::BeamInProtectiveField
                        } else {
                            FieldReason::ScanStale
                        };
                        self.set(FieldState::ProtectiveStop, reason);
                    } else {
                        let since = *self.stop_clear_since_s.get_or_insert(now_s);
                        if now_s - since >= release_s {
                            if j.warning.is_some() {
                                self.set(FieldState::Warning, FieldReason::BeamInWarningField);
                            } else {
                                self.set(FieldState::Clear, FieldReason::Clear);
                            }
                        } else {
                            self.set(FieldState::ProtectiveStop, FieldReason::Releasing);
                        }
                    }
                }
                state => {
                    if j.warning.is_some() {
                        self.set(FieldState::Warning, FieldReason::BeamInWarningField);
                    } else if state == FieldState::Warning {
                        let since = *self.warning_clear_since_s.get_or_insert(now_s);
                        if now_s - since >= release_s {
                            self.set(FieldState::Clear, FieldReason::Clear);
                        } else {
                            self.set(FieldState::Warning, FieldReason::Releasing);
                        }
                    } else if !fresh {
                        self.set(FieldState::Clear, FieldReason::ScanStale);
                    } else {
                        self.set(FieldState::Clear, FieldReason::Clear);
                    }
                }
            }
        }
        self.record(scan, age_s, &fields, &j);
        &self.sample
    }

    fn record(&mut self, scan: &LaserScan, age_s: f64, fields: &Fields, j: &Judgement) {
        let s = &mut self.sample;
        s.header.origin_ns = scan.header.origin_ns;
        s.scan_seq = scan.header.seq;
        s.scan_age_s = if age_s.is_finite() { age_s } else { -1.0 };
        s.protective_length_m = fields.protective_length_m;
        s.warning_length_m = fields.warning_length_m;
        s.sized_speed_m_s = fields.sized_speed_m_s;
        s.shape = if fields.turning.is_some() {
            FieldShape::TurnOnSpot.code()
        } else {
            FieldShape::Travel.code()
        };
        s.beams_in_protective = j.beams_in_protective;
        s.beams_in_warning = j.beams_in_warning;
        let beam = match FieldState::from_code(s.state) {
            Some(FieldState::ProtectiveStop) => j.protective.or(j.closest),
            Some(FieldState::Warning) => j.warning.or(j.closest),
            _ => j.closest,
        };
        write_beam(s, beam);
    }

    /// One control period at `now_s`: a stale scan while moving stops. Returns the state
    /// when it changed (to publish), `None` otherwise.
    pub fn on_tick(&mut self, now_s: f64, motion: Motion) -> Option<&SafetyField> {
        self.account(now_s);
        let before = (self.sample.state, self.sample.reason);
        if let Some(reason) = self.stale(now_s) {
            match self.state() {
                FieldState::ProtectiveStop => {
                    self.stop_clear_since_s = None;
                    self.set(FieldState::ProtectiveStop, reason);
                }
                _ if motion.moving => self.stop(reason, motion),
                FieldState::Warning => self.set(FieldState::Warning, reason),
                FieldState::Clear => self.set(FieldState::Clear, reason),
            }
        }
        ((self.sample.state, self.sample.reason) != before).then_some(&self.sample)
    }
}

fn write_beam(s: &mut SafetyField, beam: Option<Beam>) {
    match beam {
        Some(b) => {
            s.closest_beam = b.index;
            s.closest_range_m = b.range_m;
            s.closest_angle_rad = b.angle_rad;
            s.closest_x_m = b.point.x;
            s.closest_y_m = b.point.y;
        }
        None => {
            s.closest_beam = u32::MAX;
            s.closest_range_m = 0.0;
            s.closest_angle_rad = 0.0;
            s.closest_x_m = 0.0;
            s.closest_y_m = 0.0;
        }
    }
}
