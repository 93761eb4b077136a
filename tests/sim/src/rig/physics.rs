//! The simulator's physics loop: the vehicle in fixed 1 ms steps with the two emulated drives
//! ([`Physics`]), the ground truth and the walkers published every 10 ms, and the snapshot
//! of the pose the device threads read ([`Snapshot`]).

use std::sync::Mutex;

use agv_canopen::Frame;
use agv_canopen::encoder::WheelScale;
use agv_devices::cia402::Drive as DriveDevice;
use agv_ipc_types::{rig::GroundTruth, rig::TRUTH_MAX_WALKERS, rig::WalkerState, rig::WalkerTruth};
use agv_model::Pose2;
use tracing::{info, warn};

use crate::fault::{self, Schedule};
use crate::{Side, Sim, World};

/// What the physics thread shares with the device servers.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Snapshot {
    pub(crate) time_s: f64,
    pub(crate) pose: Pose2,
    pub(crate) twist: agv_model::Twist,
    /// When each walker's start trigger fired (`Walker::triggered_at`, in the world's order):
    /// the laser's copy of the world walks them from then.
    pub(crate) walker_starts: [Option<f64>; crate::walker::MAX_WALKERS],
}

impl Snapshot {
    /// The pose at `t`, extrapolated along the last twist (the snapshot is up to 10 ms old).
    pub(crate) fn pose_at(&self, t: f64) -> Pose2 {
        let dt = (t - self.time_s).clamp(0.0, 0.05);
        agv_model::integrate_twist(self.pose, self.twist, dt)
    }
}

/// The vehicle's physics in fixed 1 ms steps and the drives' side of it.
pub(crate) struct Physics {
    /// Steps done: the physics time is `step` ms.
    pub(crate) step: u64,
    /// Per drive (right, left): mounted mirrored, counting the other way.
    pub(crate) inverted: [bool; 2],
    pub(crate) scale: WheelScale,
    pub(crate) collided_reported: bool,
    /// The rig's faults, advanced with the physics.
    pub(crate) faults: Schedule,
    /// Their events since the loop last reported them.
    pub(crate) fault_events: Vec<fault::Event>,
    /// Per drive: its transceiver is cut now.
    pub(crate) silent: [bool; 2],
    /// Ground truth was queued and its subscribers not woken yet.
    pub(crate) truth_unnotified: bool,
}

impl Physics {
    pub(crate) const DT_S: f64 = 0.001;
    /// The drives' wheels, in the order of the drives.
    const SIDES: [Side; 2] = [Side::Right, Side::Left];
    /// Ground truth every this many steps (100 Hz).
    const TRUTH_EVERY: u64 = 10;

    /// The physics time, s.
    pub(crate) fn time_s(&self) -> f64 {
        self.step as f64 * Self::DT_S
    }

    /// When the next ground-truth sample is due, s.
    pub(crate) fn next_truth_time_s(&self) -> f64 {
        ((self.step / Self::TRUTH_EVERY) + 1) as f64 * Self::TRUTH_EVERY as f64 * Self::DT_S
    }

    /// Runs every step that ends at or before `now` (s): the drives' own timing (heartbeat,
    /// command timeout) at each step's start, the motors, the encoders, the ground truth.
    pub(crate) fn catch_up(
        &mut self,
        now: f64,
        sim: &mut Sim,
        drives: &mut [DriveDevice; 2],
        truth: Truth<'_>,
        shared: &Mutex<Snapshot>,
        out: &mut Vec<Frame>,
    ) {
        while (self.step + 1) as f64 * Self::DT_S <= now {
            let t = self.time_s();
            // The faults due by this step, before the drives run.
            self.faults.poll(t, &mut self.fault_events);
            let silent = self.faults.effects().silent;
            if silent != self.silent {
                self.silent = silent;
                for (d, s) in drives.iter_mut().zip(silent) {
                    d.set_silent(s);
                }
            }
            let mut demand = [0i32; 2];
            for (i, drive) in drives.iter_mut().enumerate() {
                drive.poll(t, out);
                let m = drive.motor(t);
                // What the drive is commanded to: the target it heard (0 after its own
                // command timeout, in a quick stop or not enabled), not its profile ramp's
                // demand, which reaches 0 only at the end of the braking.
                demand[i] = drive.target_velocity(t);
                let sign = if self.inverted[i] { -1.0 } else { 1.0 };
                sim.vehicle.set_enabled(Self::SIDES[i], m.enabled);
                sim.vehicle.command(
                    Self::SIDES[i],
                    sign * self.scale.wheel_rad_s(m.target_velocity),
                );
            }
            self.faults.watch_demand(t, demand, &mut self.fault_events);
            if let Err(e) = sim.step(Self::DT_S) {
                warn!(%e, "physics step refused");
            }
            self.step += 1;
            // Encoders -> drives (the mirrored drive counts the other way).
            let counts = sim.vehicle.encoder_counts();
            for (i, c) in [counts.right, counts.left].into_iter().enumerate() {
                let sign: i64 = if self.inverted[i] { -1 } else { 1 };
                let raw = (i64::from(c) * sign) as i32;
                let w = sim.vehicle.drive(Self::SIDES[i]).velocity() * sign as f64;
                drives[i].set_feedback(raw, self.scale.target_velocity(w));
            }
            if self.step.is_multiple_of(Self::TRUTH_EVERY) {
                self.publish_truth(sim, truth, shared);
            }
        }
    }

    /// The ground truth on its topic (and the walkers on theirs, at the same time), and the
    /// snapshot the device servers read.
    fn publish_truth(&mut self, sim: &Sim, (truth, walkers): Truth<'_>, shared: &Mutex<Snapshot>) {
        let t = self.time_s();
        let pose = sim.pose();
        let twist = sim.vehicle.twist();
        let mut walker_starts = [None; crate::walker::MAX_WALKERS];
        for (slot, w) in walker_starts.iter_mut().zip(&sim.world.walkers) {
            *slot = w.triggered_at;
        }
        if let Ok(mut s) = shared.lock() {
            for (i, (old, new)) in s.walker_starts.iter().zip(walker_starts).enumerate() {
                if let (None, Some(at)) = (old, new) {
                    info!(
                        walker = i,
                        t = at,
                        x = pose.x,
                        y = pose.y,
                        "walker started: the vehicle came within its start_when_within_m"
                    );
                }
            }
            *s = Snapshot {
                time_s: t,
                pose,
                twist,
                walker_starts,
            };
        }
        let wheels = sim.vehicle.wheel_angles();
        let collision = sim.vehicle.in_collision();
        if collision && !self.collided_reported {
            warn!(x = pose.x, y = pose.y, "the vehicle touches an obstacle");
        }
        self.collided_reported = collision;
        // Queued now, its subscribers woken after the drives answered (`notify_truth`): the
        // evaluation's wake-ups stay off the SYNC's path.
        let _ = truth.send_with(|s| {
            *s = GroundTruth {
                sim_time_s: t,
                x: pose.x,
                y: pose.y,
                theta: pose.theta,
                v: twist.v,
                omega: twist.omega,
                wheel_angle_rad: [wheels.right, wheels.left],
                collision: u8::from(collision),
                ..GroundTruth::default()
            }
        });
        if let Some(publisher) = walkers {
            let _ = publisher.send_with(|s| fill_walkers(s, &sim.world, t));
        }
        self.truth_unnotified = true;
    }

    /// Wakes the subscribers of the ground truth (and walkers) queued since the last call.
    pub(crate) fn notify_truth(&mut self, (truth, walkers): Truth<'_>) {
        if std::mem::take(&mut self.truth_unnotified) {
            let _ = truth.notify();
            if let Some(w) = walkers {
                let _ = w.notify();
            }
        }
    }
}

/// The two truth topics: the vehicle's, and the walkers' (a world with walkers only).
pub(crate) type Truth<'a> = (
    &'a agv_ipc::Publisher<GroundTruth>,
    Option<&'a agv_ipc::Publisher<WalkerTruth>>,
);

// The world's limit fits the sample.
const _: () = assert!(crate::walker::MAX_WALKERS <= TRUTH_MAX_WALKERS);

/// The walkers of `world` at time `t` into the sample `s`.
pub(crate) fn fill_walkers(s: &mut WalkerTruth, world: &World, t: f64) {
    s.sim_time_s = t;
    let n = world.walkers.len().min(TRUTH_MAX_WALKERS);
    s.count = n as u32;
    for (slot, w) in s.walkers.iter_mut().zip(&world.walkers) {
        let (p, v) = (w.position(t), w.velocity(t));
        *slot = WalkerState {
            x: p.x,
            y: p.y,
            vx: v.x,
            vy: v.y,
            radius_m: w.bounding_radius(),
            walking: u8::from(w.walking(t)),
            triggered: u8::from(w.start_when_within_m.is_some()),
            _reserved: [0; 2],
            start_s: w.start() as f32,
        };
    }
}

#[cfg(test)]
mod test {
    use super::*;
    use agv_canopen::encoder::VelocityUnit;

    fn physics(step: u64) -> Physics {
        Physics {
            step,
            inverted: [false, true],
            scale: WheelScale::new(4096.0, 20.0, VelocityUnit::CountsPerSecond).unwrap(),
            collided_reported: false,
            faults: Schedule::new(Vec::new(), fault::Origin::Start),
            fault_events: Vec::new(),
            silent: [false; 2],
            truth_unnotified: false,
        }
    }

    #[test]
    fn the_truth_is_due_on_the_10_ms_grid_after_the_current_step() {
        assert_eq!(physics(0).next_truth_time_s(), 0.010);
        assert_eq!(physics(9).next_truth_time_s(), 0.010);
        assert_eq!(physics(10).next_truth_time_s(), 0.020);
        assert_eq!(physics(1234).time_s(), 1.234);
    }

    #[test]
    fn the_snapshot_extrapolates_at_most_50_ms_and_never_backwards() {
        let s = Snapshot {
            time_s: 1.0,
            pose: Pose2 {
                x: 1.0,
                y: 2.0,
                theta: 0.0,
            },
            twist: agv_model::Twist { v: 1.0, omega: 0.0 },
            walker_starts: [None; crate::walker::MAX_WALKERS],
        };
        assert!((s.pose_at(1.01).x - 1.01).abs() < 1e-12);
        assert!((s.pose_at(2.0).x - 1.05).abs() < 1e-12);
        assert_eq!(s.pose_at(0.5).x, 1.0);
        assert_eq!(s.pose_at(0.5).y, 2.0);
    }
}
