//! A SICK LMS151 as its clients see it: the CoLa start-up sequence and the scan stream.
//!
//! Behaviour modelled on the device's documented replies (PROTOCOLS.md section 1):
//! - `SetAccessMode` with level 3 and hash `F4724744` logs in (`sAN SetAccessMode 1`), any
//!   other password is refused (`sAN SetAccessMode 0`).
//! - Configuration commands (`mLMPsetscancfg`, `LMDscandatacfg`) need the login, else
//!   `sFA 1` (access denied), as on the device.
//! - The device measures from power-up, as a real LMS1xx does: `STlms` reports 3 (idle)
//!   until the mirror has spun up (`spin_up_s` after power-up), then 7 (ready for
//!   measurement), and a client that only sends `sEN LMDscandata 1` gets scans.
//!   `LMCstopmeas` stops measuring (idle), `LMCstartmeas` spins the mirror up again (ready
//!   `spin_up_s` later); `LMCstartmeas` while measuring changes nothing. That is
//!   [`Lms151Config::measure_at_power_up`], what the simulator runs; the default leaves it
//!   off (idle until `LMCstartmeas`), so that a client's start-up test walks the spin-up.
//! - `sEN LMDscandata 1` starts the stream; [`Lms151::scan`] makes one `sSN LMDscandata`.
//! - A command the device does not know gets `sFA 2` (unknown method) or `sFA 3` (unknown
//!   variable), whichever its command type asks for.

use agv_cola::{
    AccessRequest, Channel, ChannelName, CommandType, DeviceState, DeviceStatus, Dialect,
    OutputRange, ScanConfig, ScanConfigStatus, ScanData, ScanDataConfig, SopasError, StatusDetails,
    Telegram,
};

/// The LMS151's scan geometry: 270 deg from -45 deg to 225 deg (SICK angles).
pub const START_ANGLE: i32 = -450_000;
/// Stop angle, 1/10000 deg.
pub const STOP_ANGLE: i32 = 2_250_000;

/// Settings of the emulated device.
#[derive(Debug, Clone, PartialEq)]
pub struct Lms151Config {
    /// Serial number reported in every scan.
    pub serial_number: u32,
    /// Time from power-up or `LMCstartmeas` until the device is ready for measurement, s.
    pub spin_up_s: f64,
    /// Measure from power-up, as the device does (false, the default: idle until
    /// `LMCstartmeas`).
    pub measure_at_power_up: bool,
}

impl Default for Lms151Config {
    fn default() -> Self {
        Self {
            serial_number: 0x0114_097A,
            spin_up_s: 0.2,
            measure_at_power_up: false,
        }
    }
}

/// The device's state.
#[derive(Debug, Clone)]
pub struct Lms151 {
    config: Lms151Config,
    logged_in: bool,
    scan_config: ScanConfig,
    data_config: Option<ScanDataConfig>,
    measuring_since_s: Option<f64>,
    streaming: bool,
    telegram_counter: u16,
    scan_counter: u16,
    last_scan: Option<Box<ScanData>>,
}

impl Lms151 {
    /// A device powered up at time 0: measuring (ready after `spin_up_s`) with
    /// [`Lms151Config::measure_at_power_up`], else idle; not logged in, 25 Hz at 0.5 deg.
    pub fn new(config: Lms151Config) -> Self {
        Self::powered_up_at(config, 0.0)
    }

    /// A device powered up at `now_s` (see [`Lms151::new`]).
    pub fn powered_up_at(config: Lms151Config, now_s: f64) -> Self {
        Self {
            measuring_since_s: config.measure_at_power_up.then_some(now_s),
            config,
            logged_in: false,
            scan_config: ScanConfig {
                frequency: 2500,
                sectors: 1,
                resolution: 5000,
                start_angle: START_ANGLE,
                stop_angle: STOP_ANGLE,
            },
            data_config: None,
            streaming: false,
            telegram_counter: 0,
            scan_counter: 0,
            last_scan: None,
        }
    }

    /// True while the client has subscribed to the scan stream and the device measures.
    pub fn streaming(&self, now_s: f64) -> bool {
        self.streaming && self.ready(now_s)
    }

    /// Scan frequency in Hz.
    pub fn frequency_hz(&self) -> f64 {
        f64::from(self.scan_config.frequency) / 100.0
    }

    /// Beams per scan at the current resolution (541 at 0.5 deg, 1081 at 0.25 deg).
    pub fn beams(&self) -> usize {
        let span = i64::from(STOP_ANGLE) - i64::from(START_ANGLE);
        (span / i64::from(self.scan_config.resolution.max(1))) as usize + 1
    }

    /// Angle of beam `i` in the SICK frame, deg (REP-103 angle = this - 90 deg).
    pub fn beam_angle_deg(&self, i: usize) -> f64 {
        (f64::from(START_ANGLE) + i as f64 * f64::from(self.scan_config.resolution)) / 10_000.0
    }

    fn ready(&self, now_s: f64) -> bool {
        self.measuring_since_s
            .is_some_and(|t| now_s - t >= self.config.spin_up_s)
    }

    /// The device's answer to `request` at time `now_s`.
    pub fn handle(&mut self, now_s: f64, request: &Telegram) -> Telegram {
        use Telegram as T;
        match request {
            T::SetAccessMode(AccessRequest {
                level,
                password_hash,
            }) => {
                let ok = *level == AccessRequest::AUTHORISED_CLIENT.level
                    && *password_hash == AccessRequest::AUTHORISED_CLIENT.password_hash;
                self.logged_in = ok;
                T::SetAccessModeReply { success: ok }
            }
            T::ReadScanConfig => T::ScanConfig(self.scan_config),
            T::SetScanConfig(cfg) => {
                if !self.logged_in {
                    return T::Error(SopasError::ACCESS_DENIED);
                }
                // Reply status codes of mLMPsetscancfg: 1 invalid frequency, 2 invalid
                // resolution, 3 invalid frequency and resolution, 4 invalid scan area.
                let freq_ok = matches!(cfg.frequency, 2500 | 5000);
                let res_ok = matches!(cfg.resolution, 2500 | 5000);
                let status = match (freq_ok, res_ok) {
                    (true, true)
                        if cfg.start_angle == START_ANGLE && cfg.stop_angle == STOP_ANGLE =>
                    {
                        0
                    }
                    (true, true) => 4,
                    (false, true) => 1,
                    (true, false) => 2,
                    (false, false) => 3,
                };
                if status == 0 {
                    self.scan_config = ScanConfig { sectors: 1, ..*cfg };
                }
                T::SetScanConfigReply {
                    status: ScanConfigStatus(status),
                    config: self.scan_config,
                }
            }
            T::ReadOutputRange => T::OutputRange(OutputRange {
                sectors: 1,
                resolution: self.scan_config.resolution,
                start_angle: START_ANGLE,
                stop_angle: STOP_ANGLE,
            }),
            T::SetScanDataConfig(cfg) => {
                if !self.logged_in {
                    return T::Error(SopasError::ACCESS_DENIED);
                }
                self.data_config = Some(*cfg);
                T::SetScanDataConfigReply
            }
            T::StartMeasurement => {
                if self.measuring_since_s.is_none() {
                    self.measuring_since_s = Some(now_s);
                }
                T::StartMeasurementReply { error: 0 }
            }
            T::StopMeasurement => {
                self.measuring_since_s = None;
                self.streaming = false;
                T::StopMeasurementReply { error: 0 }
            }
            T::ReadStatus => T::Status(DeviceStatus {
                state: if self.ready(now_s) {
                    DeviceState::READY_FOR_MEASUREMENT
                } else {
                    DeviceState::IDLE
                },
                details: StatusDetails::Decoded {
                    temperature_flag: false,
                    time: b"00:00:00".to_vec(),
                    date: b"01.01.06".to_vec(),
                    leds: [0; 3],
                },
            }),
            T::Run => {
                self.logged_in = false;
                T::RunReply { success: true }
            }
            T::SubscribeScanData { enable } => {
                self.streaming = *enable;
                T::SubscribeScanDataReply { enabled: *enable }
            }
            T::PollScanData => match &self.last_scan {
                Some(s) if self.ready(now_s) => T::ScanDataReply(s.clone()),
                _ => T::Error(SopasError::SERVER_BUSY),
            },
            T::SaveParameters => T::SaveParametersReply {
                success: self.logged_in,
            },
            T::SetColaDialect(_) => {
                if self.logged_in {
                    T::SetColaDialectReply
                } else {
                    T::Error(SopasError::ACCESS_DENIED)
                }
            }
            T::Other(raw) => T::Error(match raw.kind {
                CommandType::Srn | CommandType::Swn => SopasError::UNKNOWN_VARIABLE,
                _ => SopasError::UNKNOWN_METHOD,
            }),
            // Replies and events are not requests: the device answers as to a command it
            // does not understand.
            _ => T::Error(SopasError::UNKNOWN_COLA_COMMAND),
        }
    }

    /// One scan of the stream at `now_s`: ranges in m (0 = no echo) and intensities, one
    /// per beam ([`Lms151::beams`]); extra values are ignored, missing ones are sent as 0.
    pub fn scan(&mut self, now_s: f64, ranges_m: &[f32], rssi: &[u16]) -> Telegram {
        let n = self.beams();
        let dist: Vec<u16> = (0..n)
            .map(|i| {
                let r = ranges_m.get(i).copied().unwrap_or(0.0);
                if r.is_finite() && r > 0.0 {
                    (f64::from(r) * 1000.0).round().clamp(0.0, 65_535.0) as u16
                } else {
                    0
                }
            })
            .collect();
        let step = u16::try_from(self.scan_config.resolution).unwrap_or(u16::MAX);
        // Both names are printable ASCII, which `ChannelName::new` accepts.
        let (Some(dist1), Some(rssi1)) = (ChannelName::new(*b"DIST1"), ChannelName::new(*b"RSSI1"))
        else {
            return Telegram::Error(SopasError::BUFFER_UNDERFLOW);
        };
        let mut channels16 = vec![Channel {
            name: dist1,
            scale: 1.0,
            offset: 0.0,
            start_angle: START_ANGLE,
            step,
            values: dist,
        }];
        let want_rssi = self.data_config.is_none_or(|c| c.remission);
        if want_rssi {
            channels16.push(Channel {
                name: rssi1,
                scale: 1.0,
                offset: 0.0,
                start_angle: START_ANGLE,
                step,
                values: (0..n).map(|i| rssi.get(i).copied().unwrap_or(0)).collect(),
            });
        }
        let us = (now_s.max(0.0) * 1e6) as u64 as u32;
        let data = Box::new(ScanData {
            version: 1,
            device_number: 1,
            serial_number: self.config.serial_number,
            device_status: [0, 0],
            telegram_counter: self.telegram_counter,
            scan_counter: self.scan_counter,
            time_since_startup_us: us,
            time_of_transmission_us: us.wrapping_add(3_000),
            inputs: [0, 0],
            outputs: [0, 0],
            reserved: 0,
            scan_frequency: self.scan_config.frequency,
            measurement_frequency: 360,
            encoders: Vec::new(),
            channels16,
            channels8: Vec::new(),
            position: None,
            device_name: None,
            comment: None,
            time: None,
            event: None,
        });
        self.telegram_counter = self.telegram_counter.wrapping_add(1);
        self.scan_counter = self.scan_counter.wrapping_add(1);
        self.last_scan = Some(data.clone());
        Telegram::ScanDataEvent(data)
    }

    /// The dialect's framing of `telegram`, ready to write to the socket.
    pub fn frame(dialect: Dialect, telegram: &Telegram, out: &mut Vec<u8>) {
        if telegram.emit_frame(dialect, out).is_err() {
            // Only a value this module never builds (a name with spaces, > 65535 values) can
            // fail to emit; answer as the device does to what it cannot serialise.
            let _ = Telegram::Error(SopasError::BUFFER_UNDERFLOW).emit_frame(dialect, out);
        }
    }
}

#[cfg(test)]
mod test {
    use super::*;

    fn dev() -> Lms151 {
        Lms151::new(Lms151Config::default())
    }

    #[test]
    fn configuration_needs_the_login() {
        let mut d = dev();
        let cfg = ScanConfig {
            frequency: 5000,
            sectors: 1,
            resolution: 2500,
            start_angle: START_ANGLE,
            stop_angle: STOP_ANGLE,
        };
        assert_eq!(
            d.handle(0.0, &Telegram::SetScanConfig(cfg)),
            Telegram::Error(SopasError::ACCESS_DENIED)
        );
        let bad = Telegram::SetAccessMode(AccessRequest {
            level: 3,
            password_hash: 1,
        });
        assert_eq!(
            d.handle(0.0, &bad),
            Telegram::SetAccessModeReply { success: false }
        );
        let good = Telegram::SetAccessMode(AccessRequest::AUTHORISED_CLIENT);
        assert_eq!(
            d.handle(0.0, &good),
            Telegram::SetAccessModeReply { success: true }
        );
        match d.handle(0.0, &Telegram::SetScanConfig(cfg)) {
            Telegram::SetScanConfigReply { status, config } => {
                assert_eq!(status, ScanConfigStatus(0));
                assert_eq!(config.frequency, 5000);
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(d.beams(), 1081);
        let bad_freq = ScanConfig {
            frequency: 3000,
            ..cfg
        };
        match d.handle(0.0, &Telegram::SetScanConfig(bad_freq)) {
            Telegram::SetScanConfigReply { status, config } => {
                assert_eq!(status, ScanConfigStatus(1));
                assert_eq!(config.frequency, 5000, "refused settings are not applied");
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn status_is_idle_until_the_mirror_has_spun_up() {
        let mut d = dev();
        let state = |d: &mut Lms151, t| match d.handle(t, &Telegram::ReadStatus) {
            Telegram::Status(s) => s.state,
            other => panic!("{other:?}"),
        };
        assert_eq!(state(&mut d, 0.0), DeviceState::IDLE);
        d.handle(1.0, &Telegram::StartMeasurement);
        assert_eq!(state(&mut d, 1.1), DeviceState::IDLE);
        assert_eq!(state(&mut d, 1.3), DeviceState::READY_FOR_MEASUREMENT);
        d.handle(1.3, &Telegram::SubscribeScanData { enable: true });
        assert!(d.streaming(1.3));
    }

    /// Issue 18: a real LMS1xx measures after power-up; a minimal client that only
    /// subscribes gets scans. LMCstopmeas / LMCstartmeas still work as on the device.
    #[test]
    fn it_measures_from_power_up_and_a_subscription_alone_streams() {
        let config = Lms151Config {
            measure_at_power_up: true,
            ..Lms151Config::default()
        };
        let mut d = Lms151::powered_up_at(config, 5.0);
        let state = |d: &mut Lms151, t| match d.handle(t, &Telegram::ReadStatus) {
            Telegram::Status(s) => s.state,
            other => panic!("{other:?}"),
        };
        assert_eq!(state(&mut d, 5.1), DeviceState::IDLE, "still spinning up");
        assert_eq!(
            d.handle(5.1, &Telegram::SubscribeScanData { enable: true }),
            Telegram::SubscribeScanDataReply { enabled: true }
        );
        assert!(!d.streaming(5.1));
        assert!(d.streaming(5.25));
        assert_eq!(state(&mut d, 5.25), DeviceState::READY_FOR_MEASUREMENT);
        // Start while measuring: nothing changes.
        d.handle(6.0, &Telegram::StartMeasurement);
        assert!(d.streaming(6.0));
        // Stop: idle and no stream; start: ready again after the spin-up.
        d.handle(7.0, &Telegram::StopMeasurement);
        assert!(!d.streaming(7.0));
        assert_eq!(state(&mut d, 7.0), DeviceState::IDLE);
        d.handle(8.0, &Telegram::StartMeasurement);
        d.handle(8.0, &Telegram::SubscribeScanData { enable: true });
        assert!(!d.streaming(8.1));
        assert!(d.streaming(8.25));
        assert_eq!(state(&mut d, 8.25), DeviceState::READY_FOR_MEASUREMENT);
    }

    #[test]
    fn scans_carry_ranges_in_mm_and_count_up() {
        let mut d = dev();
        assert_eq!(d.beams(), 541);
        assert_eq!(d.beam_angle_deg(0), -45.0);
        assert_eq!(d.beam_angle_deg(540), 225.0);
        let ranges: Vec<f32> = (0..541).map(|i| i as f32 * 0.01).collect();
        let Telegram::ScanDataEvent(s) = d.scan(2.0, &ranges, &[]) else {
            panic!()
        };
        let dist = s.first_distance_channel().unwrap();
        assert_eq!(dist.values.len(), 541);
        assert_eq!(dist.values[100], 1000);
        assert_eq!(s.scan_counter, 0);
        let Telegram::ScanDataEvent(s) = d.scan(2.04, &ranges, &[]) else {
            panic!()
        };
        assert_eq!(s.scan_counter, 1);
        assert_eq!(s.time_since_startup_us, 2_040_000);
    }

    #[test]
    fn unknown_commands_get_the_device_error_reply() {
        let mut d = dev();
        let t = Telegram::parse(Dialect::ColaA, b"sRN DeviceIdent").unwrap();
        assert_eq!(
            d.handle(0.0, &t),
            Telegram::Error(SopasError::UNKNOWN_VARIABLE)
        );
        let t = Telegram::parse(Dialect::ColaA, b"sMN mNoSuchMethod").unwrap();
        assert_eq!(
            d.handle(0.0, &t),
            Telegram::Error(SopasError::UNKNOWN_METHOD)
        );
        let mut out = Vec::new();
        Lms151::frame(
            Dialect::ColaA,
            &Telegram::Error(SopasError::UNKNOWN_METHOD),
            &mut out,
        );
        assert_eq!(out, b"\x02sFA 2\x03");
    }
}
