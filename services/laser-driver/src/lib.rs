//! laser-driver: the SICK LMS151 on its TCP port, as pure logic.
//!
//! [`Session`] is the client side of the device's start-up sequence (the order of clearpath's
//! LMS1xx driver: log in, set the scan configuration, set the telegram content, start the
//! measurement, poll `STlms` until 7, `Run`, subscribe to `LMDscandata`) and then of the
//! stream; it takes telegrams and time and says what to send. [`to_laser_scan`] turns an
//! `LMDscandata` telegram into the [`LaserScan`] sample, in REP-103 (SICK's angle minus
//! 90 deg, counter-clockwise, metres). [`Node`] (module [`node`]) holds the process's policy
//! around them: connecting and reconnecting with back-off, deframing, what is published when,
//! the counters and the log lines, fed the time and what happened on the link. The binary
//! (`src/main.rs`) is the thin loop around it: the TCP socket and the publisher.

#![deny(missing_docs)]
#![cfg_attr(
    not(test),
    warn(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

pub mod node;

pub use node::{Effect, Event, Failure, LinkError, Node, NodeConfig, SinkError, Stats, Summary};

use core::f64::consts::PI;
use core::fmt;

use agv_cola::{
    AccessRequest, DeviceState, Dialect, ScanConfig, ScanConfigStatus, ScanData, ScanDataConfig,
    SopasError, Telegram,
};
use agv_ipc_types::{LASER_MAX_BEAMS, LaserScan};

/// Smallest range the LMS151 measures, m (datasheet: 0.5 m).
pub const RANGE_MIN_M: f32 = 0.5;
/// Largest range the LMS151 reports, m (50 m at 10 % remission... 18 m typical for dark
/// targets; the device sends up to 50 m).
pub const RANGE_MAX_M: f32 = 50.0;

/// What the session is waiting for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Step {
    /// `sAN SetAccessMode`.
    Login,
    /// `sAN mLMPsetscancfg`.
    ScanConfig,
    /// `sWA LMDscandatacfg`.
    DataConfig,
    /// `sAN LMCstartmeas`.
    StartMeasurement,
    /// `sRA STlms` with state 7.
    Ready,
    /// `sAN Run`.
    Run,
    /// `sEA LMDscandata 1`.
    Subscribe,
    /// Scans arrive.
    Streaming,
}

/// What the start-up asks of the device.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SessionConfig {
    /// Scan frequency, Hz (25 or 50).
    pub frequency_hz: f64,
    /// Angular resolution, deg (0.25 or 0.5).
    pub resolution_deg: f64,
    /// A request unanswered for this long fails the session, s.
    pub reply_timeout_s: f64,
    /// While streaming, no scan for this long fails the session, s.
    pub scan_timeout_s: f64,
    /// Period of the `STlms` polls while the device spins up, s.
    pub status_poll_s: f64,
    /// Give up waiting for the device to get ready after this long, s.
    pub ready_timeout_s: f64,
}

impl Default for SessionConfig {
    fn default() -> Self {
        Self {
            frequency_hz: 25.0,
            resolution_deg: 0.5,
            reply_timeout_s: 2.0,
            scan_timeout_s: 1.0,
            status_poll_s: 0.1,
            ready_timeout_s: 30.0,
        }
    }
}

/// Why a session failed (the driver reconnects after any of these).
#[derive(Debug, Clone, PartialEq)]
pub enum SessionError {
    /// The device refused the password.
    LoginRefused,
    /// The device refused the scan configuration (status code of `mLMPsetscancfg`).
    ScanConfigRefused(ScanConfigStatus),
    /// `LMCstartmeas` reported an error code.
    StartFailed(u8),
    /// `Run` was refused.
    RunRefused,
    /// The device answered `sFA` while the session waited at `step`.
    DeviceError {
        /// What the session waited for.
        step: Step,
        /// The device's error.
        error: SopasError,
    },
    /// No answer within the reply timeout.
    ReplyTimeout(Step),
    /// Streaming, but no scan within the scan timeout.
    ScanTimeout,
    /// The device did not get ready (state 7) in time; the last state it reported.
    NotReady(DeviceState),
}

impl fmt::Display for SessionError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SessionError::LoginRefused => write!(
                f,
                "the scanner refused the login (SetAccessMode 3 F4724744)"
            ),
            SessionError::ScanConfigRefused(s) => {
                write!(
                    f,
                    "the scanner refused the scan configuration (mLMPsetscancfg status {})",
                    s.0
                )
            }
            SessionError::StartFailed(e) => write!(f, "LMCstartmeas failed with error {e}"),
            SessionError::RunRefused => write!(f, "the scanner refused Run"),
            SessionError::DeviceError { step, error } => {
                write!(
                    f,
                    "the scanner answered sFA {} ({}) while waiting for {step:?}",
                    error.0,
                    error.name().unwrap_or("unknown error")
                )
            }
            SessionError::ReplyTimeout(step) => {
                write!(f, "no reply from the scanner while waiting for {step:?}")
            }
            SessionError::ScanTimeout => write!(f, "the scanner stopped sending scans"),
            SessionError::NotReady(s) => write!(
                f,
                "the scanner did not get ready for measurement (STlms state {})",
                s.0
            ),
        }
    }
}

impl std::error::Error for SessionError {}

/// What the session wants done.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// Nothing now.
    Wait,
    /// Send this request.
    Send(Telegram),
    /// A scan arrived (the telegram's scan data).
    Scan,
}

/// The client side of one connection to the scanner.
#[derive(Debug, Clone)]
pub struct Session {
    config: SessionConfig,
    step: Step,
    /// When the request we wait for was sent (or the last scan arrived).
    since_s: f64,
    /// When the wait for state 7 started.
    ready_since_s: f64,
    last_state: DeviceState,
    next_poll_s: f64,
}

impl Session {
    /// A new session; call [`Session::start`] once connected.
    pub fn new(config: SessionConfig) -> Self {
        Self {
            config,
            step: Step::Login,
            since_s: 0.0,
            ready_since_s: 0.0,
            last_state: DeviceState::UNDEFINED,
            next_poll_s: 0.0,
        }
    }

    /// Where the start-up is.
    pub fn step(&self) -> Step {
        self.step
    }

    /// The first request, at connection time `now_s`.
    pub fn start(&mut self, now_s: f64) -> Telegram {
        self.step = Step::Login;
        self.since_s = now_s;
        Telegram::SetAccessMode(AccessRequest::AUTHORISED_CLIENT)
    }

    fn scan_config(&self) -> ScanConfig {
        ScanConfig {
            frequency: (self.config.frequency_hz * 100.0).round() as u32,
            sectors: 1,
            resolution: (self.config.resolution_deg * 10_000.0).round() as u32,
            start_angle: -450_000,
            stop_angle: 2_250_000,
        }
    }

    fn send(&mut self, now_s: f64, step: Step, t: Telegram) -> Result<Action, SessionError> {
        self.step = step;
        self.since_s = now_s;
        Ok(Action::Send(t))
    }

    /// Takes one telegram from the scanner.
    pub fn on_telegram(&mut self, now_s: f64, t: &Telegram) -> Result<Action, SessionError> {
        use Telegram as T;
        if let T::Error(error) = t {
            return Err(SessionError::DeviceError {
                step: self.step,
                error: *error,
            });
        }
        match (self.step, t) {
            (Step::Login, T::SetAccessModeReply { success: true }) => {
                let cfg = self.scan_config();
                self.send(now_s, Step::ScanConfig, T::SetScanConfig(cfg))
            }
            (Step::Login, T::SetAccessModeReply { success: false }) => {
                Err(SessionError::LoginRefused)
            }
            (Step::ScanConfig, T::SetScanConfigReply { status, .. }) => {
                if *status != ScanConfigStatus::OK {
                    return Err(SessionError::ScanConfigRefused(*status));
                }
                let content = ScanDataConfig {
                    output_channel: 1,
                    remission: true,
                    remission_16bit: false,
                    remission_unit: 0,
                    encoder: 0,
                    position: false,
                    device_name: false,
                    comment: false,
                    time: false,
                    output_interval: 1,
                };
                self.send(now_s, Step::DataConfig, T::SetScanDataConfig(content))
            }
            (Step::DataConfig, T::SetScanDataConfigReply) => {
                self.send(now_s, Step::StartMeasurement, T::StartMeasurement)
            }
            (Step::StartMeasurement, T::StartMeasurementReply { error: 0 }) => {
                self.ready_since_s = now_s;
                self.next_poll_s = now_s;
                self.send(now_s, Step::Ready, T::ReadStatus)
            }
            (Step::StartMeasurement, T::StartMeasurementReply { error }) => {
                Err(SessionError::StartFailed(*error))
            }
            (Step::Ready, T::Status(s)) => {
                self.last_state = s.state;
                if s.state == DeviceState::READY_FOR_MEASUREMENT {
                    self.send(now_s, Step::Run, T::Run)
                } else {
                    // Poll again after the poll period (see `poll`).
                    self.next_poll_s = now_s + self.config.status_poll_s;
                    self.since_s = now_s;
                    Ok(Action::Wait)
                }
            }
            (Step::Run, T::RunReply { success: true }) => self.send(
                now_s,
                Step::Subscribe,
                T::SubscribeScanData { enable: true },
            ),
            (Step::Run, T::RunReply { success: false }) => Err(SessionError::RunRefused),
            (Step::Subscribe, T::SubscribeScanDataReply { enabled: true }) => {
                self.step = Step::Streaming;
                self.since_s = now_s;
                Ok(Action::Wait)
            }
            // The first scan may overtake the acknowledgement.
            (Step::Subscribe | Step::Streaming, T::ScanDataEvent(_) | T::ScanDataReply(_)) => {
                self.step = Step::Streaming;
                self.since_s = now_s;
                Ok(Action::Scan)
            }
            // Anything else (a late reply, an unsolicited telegram) is ignored.
            _ => Ok(Action::Wait),
        }
    }

    /// Time-driven work at `now_s`: status polls and timeouts.
    pub fn poll(&mut self, now_s: f64) -> Result<Action, SessionError> {
        match self.step {
            Step::Ready => {
                if now_s - self.ready_since_s > self.config.ready_timeout_s {
                    return Err(SessionError::NotReady(self.last_state));
                }
                if now_s >= self.next_poll_s && now_s > self.since_s {
                    self.next_poll_s = f64::INFINITY;
                    self.since_s = now_s;
                    return Ok(Action::Send(Telegram::ReadStatus));
                }
                if now_s - self.since_s > self.config.reply_timeout_s {
                    return Err(SessionError::ReplyTimeout(self.step));
                }
                Ok(Action::Wait)
            }
            Step::Streaming => {
                if now_s - self.since_s > self.config.scan_timeout_s {
                    Err(SessionError::ScanTimeout)
                } else {
                    Ok(Action::Wait)
                }
            }
            step => {
                if now_s - self.since_s > self.config.reply_timeout_s {
                    Err(SessionError::ReplyTimeout(step))
                } else {
                    Ok(Action::Wait)
                }
            }
        }
    }
}

/// Why a scan could not become a [`LaserScan`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ConvertError {
    /// The telegram has no DIST channel.
    NoDistanceChannel,
    /// More beams than a [`LaserScan`] holds.
    TooManyBeams(usize),
}

impl fmt::Display for ConvertError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ConvertError::NoDistanceChannel => write!(f, "LMDscandata without a DIST channel"),
            ConvertError::TooManyBeams(n) => {
                write!(
                    f,
                    "LMDscandata with {n} beams (a LaserScan holds {LASER_MAX_BEAMS})"
                )
            }
        }
    }
}

impl std::error::Error for ConvertError {}

/// Fills `out` from one `LMDscandata` (everything but the header, which the publisher
/// stamps). Ranges in m (0 = no echo, as the device reports), angles in REP-103: SICK's
/// angle minus 90 deg, counter-clockwise. Intensities from the first RSSI channel, 16- or
/// 8-bit, 0 where there is none.
pub fn to_laser_scan(scan: &ScanData, out: &mut LaserScan) -> Result<(), ConvertError> {
    let dist = scan
        .first_distance_channel()
        .ok_or(ConvertError::NoDistanceChannel)?;
    let n = dist.values.len();
    if n > LASER_MAX_BEAMS {
        return Err(ConvertError::TooManyBeams(n));
    }
    for (i, r) in out.ranges.iter_mut().enumerate().take(n) {
        *r = dist.distance_m(i).unwrap_or(0.0) as f32;
    }
    out.ranges[n..].fill(0.0);
    out.intensities.fill(0);
    let rssi16 = scan
        .channels16
        .iter()
        .find(|c| c.name.as_str().starts_with("RSSI"));
    if let Some(c) = rssi16 {
        for (o, v) in out.intensities.iter_mut().zip(c.values.iter().take(n)) {
            *o = *v;
        }
    } else if let Some(c) = scan
        .channels8
        .iter()
        .find(|c| c.name.as_str().starts_with("RSSI"))
    {
        for (o, v) in out.intensities.iter_mut().zip(c.values.iter().take(n)) {
            *o = u16::from(*v);
        }
    }
    out.count = n as u32;
    out.start_angle_rad = (dist.angle_deg(0) - 90.0) * PI / 180.0;
    out.angle_step_rad = f64::from(dist.step) / 10_000.0 * PI / 180.0;
    out.scan_counter = u32::from(scan.scan_counter);
    out.telegram_counter = u32::from(scan.telegram_counter);
    out.device_time_us = scan.time_since_startup_us;
    out.transmit_time_us = scan.time_of_transmission_us;
    out.scan_period_s = if scan.scan_frequency > 0 {
        100.0 / scan.scan_frequency as f32
    } else {
        0.0
    };
    out.range_min_m = RANGE_MIN_M;
    out.range_max_m = RANGE_MAX_M;
    Ok(())
}

/// The dialect the configuration names.
pub fn dialect(d: agv_config::ColaDialect) -> Dialect {
    match d {
        agv_config::ColaDialect::ColaA => Dialect::ColaA,
        agv_config::ColaDialect::ColaB => Dialect::ColaB,
    }
}

#[cfg(test)]
mod test {
    use super::*;
    use agv_devices::lms151::{Lms151, Lms151Config};

    /// Runs the session against the emulated device until it streams.
    #[test]
    fn the_start_up_sequence_reaches_the_stream_of_the_emulated_device() {
        let mut dev = Lms151::new(Lms151Config::default());
        let mut s = Session::new(SessionConfig::default());
        let mut t = 0.0;
        let mut req = Some(s.start(t));
        let mut sent = Vec::new();
        for _ in 0..200 {
            t += 0.05;
            if let Some(r) = req.take() {
                sent.push(r.name().to_string());
                let reply = dev.handle(t, &r);
                if let Action::Send(next) = s.on_telegram(t, &reply).unwrap() {
                    req = Some(next);
                }
            } else if let Action::Send(next) = s.poll(t).unwrap() {
                req = Some(next);
            }
            if s.step() == Step::Streaming {
                break;
            }
        }
        assert_eq!(s.step(), Step::Streaming, "sent {sent:?}");
        assert_eq!(sent.first().map(String::as_str), Some("SetAccessMode"));
        assert!(
            sent.iter().filter(|n| *n == "STlms").count() >= 2,
            "polled while spinning up: {sent:?}"
        );
        assert_eq!(sent.last().map(String::as_str), Some("LMDscandata"));
        assert!(dev.streaming(t));
        let ranges = vec![2.5f32; dev.beams()];
        let scan = dev.scan(t, &ranges, &vec![100; dev.beams()]);
        assert_eq!(s.on_telegram(t, &scan).unwrap(), Action::Scan);
    }

    #[test]
    fn refusals_and_silence_fail_the_session_with_a_reason() {
        let mut s = Session::new(SessionConfig::default());
        s.start(0.0);
        let e = s
            .on_telegram(0.1, &Telegram::SetAccessModeReply { success: false })
            .unwrap_err();
        assert_eq!(e, SessionError::LoginRefused);
        let mut s = Session::new(SessionConfig::default());
        s.start(0.0);
        assert_eq!(s.poll(1.0).unwrap(), Action::Wait);
        assert_eq!(
            s.poll(2.5).unwrap_err(),
            SessionError::ReplyTimeout(Step::Login)
        );
        let e = s
            .on_telegram(0.1, &Telegram::Error(SopasError::ACCESS_DENIED))
            .unwrap_err();
        assert!(e.to_string().contains("sFA 1"), "{e}");
    }

    #[test]
    fn scans_convert_to_rep103_metres() {
        let mut dev = Lms151::new(Lms151Config::default());
        let ranges: Vec<f32> = (0..541).map(|i| 1.0 + i as f32 * 0.001).collect();
        let rssi: Vec<u16> = (0..541).map(|i| i as u16).collect();
        let Telegram::ScanDataEvent(data) = dev.scan(1.0, &ranges, &rssi) else {
            panic!()
        };
        let mut out = LaserScan::default();
        to_laser_scan(&data, &mut out).unwrap();
        assert_eq!(out.count, 541);
        assert!((out.start_angle_rad - (-135f64).to_radians()).abs() < 1e-12);
        assert!((out.angle_step_rad - 0.5f64.to_radians()).abs() < 1e-12);
        // Beam 270 looks straight ahead (SICK 90 deg).
        assert!(out.angle(270).abs() < 1e-9);
        assert!((out.ranges[270] - 1.270).abs() < 1e-6);
        assert_eq!(out.intensities[540], 540);
        assert!((out.scan_period_s - 0.04).abs() < 1e-6);
        assert_eq!(out.device_time_us, 1_000_000);
    }
}
