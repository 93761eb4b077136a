//! can-driver: the CANopen master of the two wheel drives, as pure logic.
//!
//! [`Core`] takes frames, wheel commands and ticks with their times and returns the frames to
//! send and the samples to publish; the binary (`src/main.rs`) is the thin loop that owns the
//! CAN transport, the iceoryx2 ports and the clock.
//!
//! Per drive: start-up SDOs while pre-operational (heartbeat producer, PDO mapping, target
//! velocity 0, profile velocity mode), NMT start, then the CiA 402 state machine to
//! Operation Enabled. A drive that reboots (boot-up heartbeat) or comes back after silence is
//! configured again from the start.
//!
//! Every control period ([`Core::on_tick`]): both RPDOs (controlword + target velocity),
//! then SYNC. The TPDOs that answer the SYNC complete one [`WheelOdometry`] with both wheels
//! of that SYNC, returned by [`Core::on_frame`] as soon as the last TPDO arrives; a TPDO that
//! does not arrive by the next tick is counted, its wheel flagged, and the odometry published
//! anyway (once per SYNC).
//!
//! Safety: the target velocity is zero unless a `Run` command newer than the command timeout
//! exists and both drives are alive, in Operation Enabled and without fault. A drive silent
//! for `heartbeat_misses` heartbeat periods is a fault, which stops the other wheel too.

#![deny(missing_docs)]

use core::fmt;

use agv_can::BusError;
use agv_canopen::cia402::{DriveMaster, DriveMasterConfig, DriveTarget};
use agv_canopen::drive::{DriveConfig, DriveFeedback};
use agv_canopen::encoder::{Unwrapper, VelocityUnit, WheelScale};
use agv_canopen::nmt::{HeartbeatEvent, HeartbeatMonitor, Liveness, NmtCommand};
use agv_canopen::sdo::{SdoSequence, SequenceAction};
use agv_canopen::sync::SyncProducer;
use agv_canopen::{Cia402State as CoState, Frame, Message, NmtState as CoNmt, NodeId};
use agv_ipc_types::{
    BusState, Cia402State, CommandMode, DriveInfo, DriveStatus, LEFT, NmtState, RIGHT,
    WheelCommand, WheelOdometry, WheelState,
};

/// One drive's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveParams {
    /// CANopen node id.
    pub node: NodeId,
    /// Encoder counts per motor revolution.
    pub counts_per_rev: u32,
    /// Motor revolutions per wheel revolution.
    pub gear_ratio: f64,
    /// A positive motor velocity drives the vehicle backwards.
    pub inverted: bool,
}

/// The driver's settings (from the vehicle configuration).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    /// SYNC period, s.
    pub period_s: f64,
    /// Zero velocity when no fresh command arrived for this long, s.
    pub command_timeout_s: f64,
    /// Heartbeat period the drives are configured to produce, s.
    pub heartbeat_period_s: f64,
    /// Silent for this many heartbeat periods = fault.
    pub heartbeat_misses: u32,
    /// SDO timeout, s.
    pub sdo_timeout_s: f64,
    /// Unit of 0x60FF / 0x606C.
    pub velocity_unit: VelocityUnit,
    /// Right and left drive.
    pub drives: [DriveParams; 2],
}

impl Params {
    /// The driver's settings from the vehicle configuration.
    pub fn from_config(c: &agv_config::Config) -> Result<Self, ParamsError> {
        let can = &c.devices.can;
        let drive = |d: &agv_config::Drive,
                     which: &'static str|
         -> Result<DriveParams, ParamsError> {
            Ok(DriveParams {
                node: NodeId::new(d.node_id).map_err(|_| ParamsError::NodeId(which, d.node_id))?,
                counts_per_rev: d.counts_per_rev,
                gear_ratio: d.gear_ratio,
                inverted: d.inverted,
            })
        };
        Ok(Self {
            period_s: c.control.period_s,
            command_timeout_s: c.control.command_timeout_s,
            heartbeat_period_s: can.heartbeat_period_s,
            heartbeat_misses: can.heartbeat_misses,
            sdo_timeout_s: can.sdo_timeout_s,
            velocity_unit: match can.velocity_unit {
                agv_config::VelocityUnit::CountsPerSecond => VelocityUnit::CountsPerSecond,
                agv_config::VelocityUnit::MotorRpm => VelocityUnit::MotorRpm,
            },
            drives: [drive(&can.right, "right")?, drive(&can.left, "left")?],
        })
    }
}

/// Settings the driver cannot work with.
#[derive(Debug, Clone, PartialEq)]
pub enum ParamsError {
    /// A node id outside 1..=127.
    NodeId(&'static str, u8),
    /// Counts per revolution or gear ratio unusable.
    Scale(&'static str, String),
    /// The heartbeat period or miss count is unusable.
    Heartbeat(String),
    /// The drive's start-up list does not fit.
    Startup(String),
}

impl fmt::Display for ParamsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ParamsError::NodeId(w, id) => write!(f, "{w} drive: node id {id} outside 1..=127"),
            ParamsError::Scale(w, e) => write!(f, "{w} drive: {e}"),
            ParamsError::Heartbeat(e) => write!(f, "heartbeat: {e}"),
            ParamsError::Startup(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for ParamsError {}

/// Something worth a log line (state changes, faults); the binary drains them.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// A drive's start-up configuration began (boot, reboot or return after silence).
    Configuring(NodeId),
    /// A drive is configured and operational.
    Operational(NodeId),
    /// A drive reached Operation Enabled.
    Enabled(NodeId),
    /// A drive went silent past its heartbeat deadline.
    Silent(NodeId),
    /// An SDO transfer of the start-up failed (it is retried).
    SdoFailed(NodeId, String),
    /// EMCY received (code 0 = error reset).
    Emergency(NodeId, u16),
    /// The drive master reports a stuck transition.
    Stuck(NodeId, String),
    /// The CAN controller reported a bus problem.
    Bus(String),
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    /// Start-up SDOs in progress.
    Configuring,
    /// A start-up SDO failed; retry at the given time.
    RetryAt(f64),
    /// NMT start sent, PDOs running.
    Running,
    /// Silent past the heartbeat deadline.
    Lost,
}

struct DriveCtx {
    params: DriveParams,
    config: DriveConfig,
    scale: WheelScale,
    master: DriveMaster,
    heartbeat: HeartbeatMonitor,
    unwrapper: Unwrapper,
    sdo: SdoSequence,
    phase: Phase,
    feedback: DriveFeedback,
    got_tpdo: [bool; 2],
    info: DriveInfo,
    emcy_fault: bool,
    enabled_reported: bool,
    stuck_reported: bool,
    /// When the drive was configured (its heartbeat producer set): from then on a heartbeat
    /// is due, even if none was ever heard (its boot-up may have gone unseen).
    running_since_s: Option<f64>,
}

impl DriveCtx {
    fn sign(&self) -> f64 {
        if self.params.inverted { -1.0 } else { 1.0 }
    }

    fn healthy(&self) -> bool {
        self.phase == Phase::Running
            && !self.emcy_fault
            && self.master.state() == CoState::OperationEnabled
    }

    fn restart(&mut self, events: &mut Vec<Event>) {
        self.phase = Phase::Configuring;
        self.sdo.restart();
        self.master.reset();
        self.unwrapper.reset();
        self.feedback = DriveFeedback::default();
        self.enabled_reported = false;
        self.running_since_s = None;
        events.push(Event::Configuring(self.params.node));
    }
}

/// What a tick produced.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TickOutput {
    /// The previous SYNC's odometry, if its TPDOs did not all arrive (published anyway).
    pub odometry: Option<WheelOdometry>,
    /// Drive status, every 10 ticks and whenever a drive's state changes.
    pub status: Option<DriveStatus>,
}

/// The pending odometry of the last SYNC.
#[derive(Debug, Clone, Copy)]
struct Pending {
    counter: u32,
    origin_ns: u64,
}

/// The CANopen master of both drives.
pub struct Core {
    params: Params,
    drives: [DriveCtx; 2],
    sync: SyncProducer,
    sync_count: u32,
    pending: Option<Pending>,
    command: Option<(WheelCommand, f64)>,
    status: DriveStatus,
    ticks: u64,
    status_dirty: bool,
    events: Vec<Event>,
    started: bool,
}

impl fmt::Debug for Core {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Core")
            .field("sync_count", &self.sync_count)
            .field("status", &self.status)
            .finish()
    }
}

impl Core {
    /// A master for the two drives of `params`.
    pub fn new(params: Params) -> Result<Self, ParamsError> {
        let hb_ms = (params.heartbeat_period_s * 1000.0)
            .round()
            .clamp(1.0, 65_535.0) as u16;
        let make = |d: DriveParams, which: &'static str| -> Result<DriveCtx, ParamsError> {
            let scale = WheelScale::new(
                f64::from(d.counts_per_rev),
                d.gear_ratio,
                params.velocity_unit,
            )
            .map_err(|e| ParamsError::Scale(which, e.to_string()))?;
            let mut config = DriveConfig::new(d.node);
            config.heartbeat_ms = hb_ms;
            let requests = config
                .startup_requests()
                .map_err(|e| ParamsError::Startup(e.to_string()))?;
            let heartbeat = HeartbeatMonitor::with_factor(
                params.heartbeat_period_s,
                f64::from(params.heartbeat_misses.max(1)),
            )
            .map_err(|e| ParamsError::Heartbeat(e.to_string()))?;
            Ok(DriveCtx {
                params: d,
                config,
                scale,
                master: DriveMaster::new(d.node, DriveMasterConfig::default()),
                heartbeat,
                unwrapper: Unwrapper::default(),
                sdo: SdoSequence::new(requests, params.sdo_timeout_s),
                phase: Phase::Configuring,
                feedback: DriveFeedback::default(),
                got_tpdo: [false; 2],
                info: DriveInfo {
                    heartbeat_age_s: -1.0,
                    node_id: d.node.get(),
                    nmt_state: NmtState::Unknown.code(),
                    cia402_state: Cia402State::Unknown.code(),
                    ..DriveInfo::default()
                },
                emcy_fault: false,
                enabled_reported: false,
                stuck_reported: false,
                running_since_s: None,
            })
        };
        let drives = [
            make(params.drives[RIGHT], "right")?,
            make(params.drives[LEFT], "left")?,
        ];
        let sync = SyncProducer::new(240).map_err(|e| ParamsError::Startup(e.to_string()))?;
        Ok(Self {
            params,
            drives,
            sync,
            sync_count: 0,
            pending: None,
            command: None,
            status: DriveStatus {
                bus_state: BusState::ErrorActive.code(),
                ..DriveStatus::default()
            },
            ticks: 0,
            status_dirty: true,
            events: Vec::with_capacity(32),
            started: false,
        })
    }

    /// The settings.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// Takes the events since the last call (for logging outside the cycle).
    pub fn drain_events(&mut self) -> impl Iterator<Item = Event> + '_ {
        self.events.drain(..)
    }

    /// True once both drives are in Operation Enabled.
    pub fn ready(&self) -> bool {
        self.drives.iter().all(DriveCtx::healthy)
    }

    /// The latest status.
    pub fn status(&self) -> &DriveStatus {
        &self.status
    }

    fn push_event(&mut self, e: Event) {
        // Bounded: a flood of events (a babbling bus) must not grow memory.
        if self.events.len() < 256 {
            self.events.push(e);
        }
    }

    /// Takes one frame from the bus. Returns the odometry of the last SYNC once its last
    /// TPDO arrived.
    pub fn on_frame(
        &mut self,
        now_s: f64,
        frame: &Frame,
        out: &mut Vec<Frame>,
    ) -> Option<WheelOdometry> {
        let msg = Message::parse(frame).ok();
        let mut complete = false;
        for i in 0..2 {
            let node = self.drives[i].params.node;
            match msg {
                Some(Message::Heartbeat(hb)) if hb.node == node => {
                    self.on_heartbeat(i, now_s, hb.state, out);
                }
                Some(Message::Emergency(e)) if e.node == node => {
                    let d = &mut self.drives[i];
                    d.info.emcy_count = d.info.emcy_count.wrapping_add(1);
                    d.info.last_emcy_code = e.error_code;
                    d.info.error_register = e.error_register;
                    d.emcy_fault = e.error_code != 0;
                    self.status_dirty = true;
                    self.push_event(Event::Emergency(node, e.error_code));
                }
                Some(Message::SdoResponse(r)) if r.node == node => {
                    let d = &mut self.drives[i];
                    if d.phase == Phase::Configuring {
                        if let Err(e) = d.sdo.on_frame(frame) {
                            d.info.sdo_errors = d.info.sdo_errors.wrapping_add(1);
                            d.phase = Phase::RetryAt(now_s + 1.0);
                            let msg = e.to_string();
                            self.push_event(Event::SdoFailed(node, msg));
                        } else {
                            self.advance_startup(i, now_s, out);
                        }
                    }
                }
                _ => {
                    let d = &mut self.drives[i];
                    if let Ok(Some(src)) = d.config.pdos.decode_feedback(frame, &mut d.feedback) {
                        let k = match src {
                            agv_canopen::drive::FeedbackSource::Tpdo1 => 0,
                            agv_canopen::drive::FeedbackSource::Tpdo2 => 1,
                        };
                        d.got_tpdo[k] = true;
                        if let Some(p) = d.feedback.position {
                            d.unwrapper.update(p);
                        }
                        complete = true;
                    }
                }
            }
        }
        if complete
            && self.pending.is_some()
            && self.drives.iter().all(|d| d.got_tpdo == [true, true])
        {
            return self.finish_odometry();
        }
        None
    }

    fn on_heartbeat(&mut self, i: usize, now_s: f64, state: CoNmt, out: &mut Vec<Frame>) {
        let d = &mut self.drives[i];
        let event = d.heartbeat.on_heartbeat(now_s, state);
        d.info.nmt_state = nmt_code(state);
        let node = d.params.node;
        let lost = d.phase == Phase::Lost;
        if matches!(event, HeartbeatEvent::Changed { .. }) {
            self.status_dirty = true;
        }
        let rebooted = state == CoNmt::BootUp;
        if rebooted || lost {
            self.drives[i].restart(&mut self.events);
            self.advance_startup(i, now_s, out);
        } else if self.drives[i].phase == Phase::Running && state != CoNmt::Operational {
            // Someone else changed its NMT state: start it again.
            out.push(NmtCommand::start(node).emit());
        }
    }

    /// Sends the next start-up SDO, or NMT start when the list is done.
    fn advance_startup(&mut self, i: usize, now_s: f64, out: &mut Vec<Frame>) {
        let d = &mut self.drives[i];
        if d.phase != Phase::Configuring {
            return;
        }
        match d.sdo.poll(now_s) {
            Ok(SequenceAction::Send(f)) => out.push(f),
            Ok(SequenceAction::Wait) => {}
            Ok(SequenceAction::Done) => {
                out.push(d.config.nmt_start().emit());
                d.phase = Phase::Running;
                d.running_since_s = Some(now_s);
                d.master.set_target(DriveTarget::Operational);
                let node = d.params.node;
                self.status_dirty = true;
                self.push_event(Event::Operational(node));
            }
            Err(e) => {
                d.info.sdo_errors = d.info.sdo_errors.wrapping_add(1);
                d.phase = Phase::RetryAt(now_s + 1.0);
                let (node, msg) = (d.params.node, e.to_string());
                self.push_event(Event::SdoFailed(node, msg));
            }
        }
    }

    /// Reports a bus problem from the CAN controller.
    pub fn on_bus_error(&mut self, e: &BusError) {
        self.status.error_frames = self.status.error_frames.wrapping_add(1);
        let state = if e.bus_off {
            BusState::BusOff
        } else if e.error_passive {
            BusState::ErrorPassive
        } else if e.error_warning {
            BusState::ErrorWarning
        } else if e.error_active || e.restarted {
            BusState::ErrorActive
        } else {
            BusState::from_code(self.status.bus_state).unwrap_or(BusState::Unknown)
        };
        self.status.bus_state = state.code();
        if let Some(t) = e.tx_error_counter {
            self.status.tx_error_counter = t;
        }
        if let Some(r) = e.rx_error_counter {
            self.status.rx_error_counter = r;
        }
        self.status_dirty = true;
        self.push_event(Event::Bus(e.to_string()));
    }

    /// Counts a frame the transport failed to send.
    pub fn on_send_failure(&mut self) {
        self.status.tx_failures = self.status.tx_failures.wrapping_add(1);
    }

    /// A wheel command arrived: the RPDOs go out at once (when the drives are enabled).
    ///
    /// `age_s` is how old the command's information is: now minus its `header.origin_ns`
    /// (the odometry sample at the head of the chain). The command counts as made at
    /// `now_s - age_s`, so a command that arrives late (a starved estimator or controller)
    /// is as stale as it is old and never moves the wheels past the command timeout.
    pub fn on_command(&mut self, now_s: f64, age_s: f64, cmd: &WheelCommand, out: &mut Vec<Frame>) {
        let age_s = if age_s.is_finite() {
            age_s.max(0.0)
        } else {
            f64::INFINITY
        };
        self.command = Some((*cmd, now_s - age_s));
        if self.drives.iter().all(|d| d.phase == Phase::Running) {
            for i in 0..2 {
                let cw = self.drives[i].master.last_controlword().unwrap_or(0);
                let v = self.target_units(i, now_s);
                if let Ok(f) = self.drives[i].config.pdos.command_frame(cw, v) {
                    out.push(f);
                }
            }
        }
    }

    /// Target velocity of drive `i` in drive units: zero unless it is safe to move.
    fn target_units(&self, i: usize, now_s: f64) -> i32 {
        let Some((cmd, at)) = self.command else {
            return 0;
        };
        let fresh = now_s - at <= self.params.command_timeout_s;
        let run = cmd.mode() == Some(CommandMode::Run);
        if !(fresh && run && self.drives.iter().all(DriveCtx::healthy)) {
            return 0;
        }
        let d = &self.drives[i];
        let w = cmd.wheel_speed_rad_s[i];
        if !w.is_finite() {
            return 0;
        }
        d.scale.target_velocity(w * d.sign())
    }

    /// One control period at `now_s` (`now_ns` on the stamping clock): finishes the last
    /// SYNC's odometry if incomplete, runs the start-up and the state machines, sends both
    /// RPDOs and then SYNC.
    pub fn on_tick(&mut self, now_s: f64, now_ns: u64, out: &mut Vec<Frame>) -> TickOutput {
        let mut output = TickOutput::default();
        if !self.started {
            self.started = true;
            // Whatever state the drives are in, bring them to pre-operational and configure.
            for i in 0..2 {
                let node = self.drives[i].params.node;
                out.push(
                    NmtCommand::new(
                        agv_canopen::NmtCommandSpecifier::EnterPreOperational,
                        agv_canopen::nmt::NmtTarget::Node(node),
                    )
                    .emit(),
                );
                self.push_event(Event::Configuring(node));
            }
        }
        if self.pending.is_some() {
            output.odometry = self.finish_odometry();
        }
        let quick_stop = self
            .command
            .is_some_and(|(c, _)| c.mode() == Some(CommandMode::QuickStop));
        for i in 0..2 {
            // Liveness. A configured drive never heard is as silent as one that stopped.
            let live = match self.drives[i].heartbeat.check(now_s) {
                Liveness::NeverHeard
                    if self.drives[i]
                        .running_since_s
                        .is_some_and(|t| now_s - t > self.drives[i].heartbeat.deadline_s()) =>
                {
                    Liveness::Silent { since_s: f64::NAN }
                }
                l => l,
            };
            {
                let d = &mut self.drives[i];
                d.info.heartbeat_age_s = d.heartbeat.last_heartbeat_s().map_or(-1.0, |t| now_s - t);
            }
            if let Liveness::Silent { .. } = live
                && self.drives[i].phase != Phase::Lost
            {
                let node = self.drives[i].params.node;
                self.drives[i].phase = Phase::Lost;
                self.drives[i].info.nmt_state = NmtState::Unknown.code();
                self.status_dirty = true;
                self.push_event(Event::Silent(node));
            }
            // Start-up.
            match self.drives[i].phase {
                Phase::RetryAt(t) if now_s >= t => {
                    self.drives[i].restart(&mut self.events);
                    self.advance_startup(i, now_s, out);
                }
                Phase::Configuring => self.advance_startup(i, now_s, out),
                _ => {}
            }
            // The state machine and the RPDO.
            if self.drives[i].phase == Phase::Running {
                let target = if quick_stop {
                    DriveTarget::QuickStop
                } else {
                    DriveTarget::Operational
                };
                let v = self.target_units(i, now_s);
                let d = &mut self.drives[i];
                d.master.set_target(target);
                let sw = d.feedback.statusword.unwrap_or(0);
                let cw = d.master.next_controlword(now_s, sw);
                let state = d.master.state();
                let node = d.params.node;
                let was = d.info.cia402_state;
                d.info.cia402_state = cia402_code(state);
                d.info.statusword = sw;
                if was != d.info.cia402_state {
                    self.status_dirty = true;
                }
                let enabled_now = state == CoState::OperationEnabled && !d.enabled_reported;
                if enabled_now {
                    d.enabled_reported = true;
                }
                let stuck = d.master.stuck().map(|s| s.to_string());
                let stuck_new = stuck.is_some() && !d.stuck_reported;
                d.stuck_reported = stuck.is_some();
                // Zero velocity until the drive is enabled, whatever the command.
                let v = if state == CoState::OperationEnabled {
                    v
                } else {
                    0
                };
                if let Ok(f) = d.config.pdos.command_frame(cw, v) {
                    out.push(f);
                }
                if enabled_now {
                    self.push_event(Event::Enabled(node));
                }
                if stuck_new && let Some(s) = stuck {
                    self.push_event(Event::Stuck(node, s));
                }
            }
            let d = &mut self.drives[i];
            d.info.fault = u8::from(
                d.phase == Phase::Lost
                    || d.emcy_fault
                    || matches!(
                        d.master.state(),
                        CoState::Fault | CoState::FaultReactionActive
                    ),
            );
            d.got_tpdo = [false; 2];
        }
        // SYNC last: the drives apply the RPDOs, then answer with their TPDOs.
        let sync = self.sync.next_sync();
        out.push(sync.emit());
        self.sync_count = self.sync_count.wrapping_add(1);
        self.pending = Some(Pending {
            counter: self.sync_count,
            origin_ns: now_ns,
        });
        self.ticks += 1;
        if self.status_dirty || self.ticks.is_multiple_of(10) {
            self.status_dirty = false;
            self.status.drives = [self.drives[RIGHT].info, self.drives[LEFT].info];
            output.status = Some(self.status);
        }
        output
    }

    /// A clean stop: zero velocity and the shutdown command (power stage off) to every
    /// running drive. Send the frames before closing the bus.
    pub fn stop_all(&mut self, out: &mut Vec<Frame>) {
        self.command = None;
        for d in &self.drives {
            if d.phase == Phase::Running {
                if let Ok(f) = d.config.pdos.command_frame(0, 0) {
                    out.push(f);
                }
                if let Ok(f) = d.config.pdos.command_frame(0x0006, 0) {
                    out.push(f);
                }
            }
        }
    }

    fn finish_odometry(&mut self) -> Option<WheelOdometry> {
        let p = self.pending.take()?;
        let mut odom = WheelOdometry {
            sync_counter: p.counter,
            ..WheelOdometry::default()
        };
        odom.header.origin_ns = p.origin_ns;
        for (i, d) in self.drives.iter_mut().enumerate() {
            let complete = d.got_tpdo == [true, true];
            if !complete {
                d.info.missed_tpdo = d.info.missed_tpdo.wrapping_add(1);
            }
            let count = d.unwrapper.count().unwrap_or(0);
            let sign = d.sign();
            odom.wheels[i] = WheelState {
                position_rad: sign * d.scale.wheel_rad(count),
                velocity_rad_s: sign * d.feedback.velocity.map_or(0.0, |v| d.scale.wheel_rad_s(v)),
                statusword: d.feedback.statusword.unwrap_or(0),
                state: cia402_code(d.master.state()),
                fault: u8::from(!complete || d.info.fault != 0 || d.phase != Phase::Running),
                _reserved: [0; 4],
            };
        }
        Some(odom)
    }
}

fn nmt_code(s: CoNmt) -> u8 {
    match s {
        CoNmt::BootUp => NmtState::BootUp.code(),
        CoNmt::Stopped => NmtState::Stopped.code(),
        CoNmt::Operational => NmtState::Operational.code(),
        CoNmt::PreOperational => NmtState::PreOperational.code(),
    }
}

fn cia402_code(s: CoState) -> u8 {
    // The two enumerations list the states in the same order with the same codes.
    let c = match s {
        CoState::NotReadyToSwitchOn => Cia402State::NotReadyToSwitchOn,
        CoState::SwitchOnDisabled => Cia402State::SwitchOnDisabled,
        CoState::ReadyToSwitchOn => Cia402State::ReadyToSwitchOn,
        CoState::SwitchedOn => Cia402State::SwitchedOn,
        CoState::OperationEnabled => Cia402State::OperationEnabled,
        CoState::QuickStopActive => Cia402State::QuickStopActive,
        CoState::FaultReactionActive => Cia402State::FaultReactionActive,
        CoState::Fault => Cia402State::Fault,
        CoState::Unknown => Cia402State::Unknown,
    };
    c.code()
}

/// The transport's frame as a CANopen frame (`None` for extended, remote and error frames,
/// which CANopen's predefined connection set does not use).
pub fn to_canopen(f: &agv_can::CanFrame) -> Option<Frame> {
    if f.is_extended() || f.kind() != agv_can::Kind::Data {
        return None;
    }
    Frame::new(u16::try_from(f.id()).ok()?, f.data()).ok()
}

/// A CANopen frame for the transport.
pub fn to_transport(f: &Frame) -> Option<agv_can::CanFrame> {
    agv_can::CanFrame::new(f.id(), f.data()).ok()
}
