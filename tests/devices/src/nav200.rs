//! A SICK NAV200 as its host sees it on the serial line: operating modes, the position
//! request and the error replies.
//!
//! Behaviour modelled (PROTOCOLS.md section 2; Player's `nav200.cc` for the exchanges):
//! - The device powers up in **standby** mode. `SA`, `PA` / `PN`, `MA`, `UA` and `DA` switch
//!   mode from any mode and are acknowledged with a 5-byte frame of their code (`PN` with
//!   `PA`, as Player expects).
//! - In **positioning** mode, `PP` (and `Pv`, `Pw`, `PV`, whose speed input is ignored) is
//!   answered with the 17-byte `PP` frame carrying the pose the caller last gave to
//!   [`Nav200Device::set_pose`], in the configured [`ByteOrder`]: X, Y in mm, orientation in
//!   1/32768 of a half turn, quality and reflector count as given. `PL`, `PM`, `PO` and `PC`
//!   are echoed (the layer is remembered).
//! - In **standby** mode, `SV` gives the version ([`VERSION`]), `SS` the serial number
//!   ([`SERIAL`]), `SU` is echoed.
//! - Every other request is answered with the error reply (function `E`, data F0 F1 F2 F3),
//!   never with silence. The public sources name the error classes, groups and details
//!   (Player's `PrintErrorMsg`) but not which situation gives which; this emulation's
//!   choices are:
//!
//! | situation | F1 class | F2 group | F3 detail |
//! |---|---|---|---|
//! | position request without a fix ([`NO_POSITION`]) | 4 spurious measurement | 7 positioning mode | 9 no reflectors in layer |
//! | frame with a bad BCC | 7 connection user computer / TPU (RS-232) | 1 input/output | 11 communication error |
//! | unknown mode/function | 1 user's software error | 1 input/output | 1 unknown command |
//! | known command, wrong length | 1 user's software error | 1 input/output | 6 wrong data block |
//! | command of another mode (e.g. `PP` in standby) | 1 user's software error | group of the current mode | 3 wrong command |
//! | known command this emulation does not implement (reflector tables, mapping, upload, download) | 1 user's software error | group of the current mode | 2 not implemented |
//!
//! F0 is the function byte of the failed command and the error frame's mode byte is its
//! mode byte (both printable ASCII, so that the host's deframer passes the frame). A frame
//! whose header is not even plausible (length below 5, non-ASCII mode/function) is line
//! noise to the device: it is skipped without a reply, as the deframer resynchronises.
//!
//! Whether there is a fix is the caller's business: the simulator decides it from the
//! reflectors in sight (fewer than its `min_reflectors`, 3 by default: `None`), so the rule
//! has one home. Nothing modelled here depends on time, so no method takes a clock; the
//! simulator sets the pose at its own measurement rate.
//!
//! No input makes this module panic: requests come through the codec's [`Deframer`] and
//! [`Request::parse_frame`], which reject anything malformed with a typed error.

use agv_nav200::{
    ByteOrder, Code, Deframer, DeviceError, ErrorClass, ErrorDetail, ErrorGroup, FrameError,
    MessageKind, ParseError, Position, Reply, Request, Version,
};

/// The version the emulated device reports (`SV`).
pub const VERSION: Version = Version([1, 0, 0]);
/// The serial number the emulated device reports (`SS`).
pub const SERIAL: u16 = 0x2000;

/// The error reply's class, group and detail for a position request without a fix.
pub const NO_POSITION: (ErrorClass, ErrorGroup, ErrorDetail) = (
    ErrorClass::SpuriousMeasurement,
    ErrorGroup::Positioning,
    ErrorDetail::NoReflectorsInLayer,
);

/// The device's operating mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Mode {
    /// After power-up and `SA`.
    Standby,
    /// After `PA` or `PN`: positions are measured.
    Positioning,
    /// After `MA`.
    Mapping,
    /// After `UA`.
    Upload,
    /// After `DA`.
    Download,
}

impl Mode {
    /// The error group of this mode.
    pub const fn error_group(self) -> ErrorGroup {
        match self {
            Mode::Standby => ErrorGroup::Standby,
            Mode::Positioning => ErrorGroup::Positioning,
            Mode::Mapping => ErrorGroup::Mapping,
            Mode::Upload => ErrorGroup::Upload,
            Mode::Download => ErrorGroup::Download,
        }
    }

    /// The mode byte of the commands that belong to this mode.
    const fn letter(self) -> u8 {
        match self {
            Mode::Standby => b'S',
            Mode::Positioning => b'P',
            Mode::Mapping => b'M',
            Mode::Upload => b'U',
            Mode::Download => b'D',
        }
    }
}

/// A pose fix as the caller gives it: x, y in m, heading in rad, quality, reflectors used.
pub type Fix = (f64, f64, f64, u8, u8);

/// Running totals, for tests that check what the host sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Nav200Stats {
    /// Requests that parsed.
    pub requests: u64,
    /// Position requests (`PP`, `Pv`, `Pw`, `PV`) received, answered or not.
    pub position_requests: u64,
    /// Position requests answered with a position.
    pub positions: u64,
    /// Error replies sent.
    pub errors: u64,
    /// Request frames with a bad BCC.
    pub bcc_errors: u64,
    /// Times the device entered positioning mode (`PA`, `PN`).
    pub positioning_entries: u64,
}

/// Bytes of input history kept to name the command of a frame with a bad BCC: one frame.
const HISTORY: usize = 256;

/// The emulated NAV200.
#[derive(Debug, Clone)]
pub struct Nav200Device {
    order: ByteOrder,
    mode: Mode,
    fix: Option<Position>,
    layer: u8,
    deframer: Deframer,
    /// The last input bytes the deframer consumed (a ring), and how many it consumed in all.
    history: [u8; HISTORY],
    consumed: u64,
    stats: Nav200Stats,
}

impl Nav200Device {
    /// A device as powered up: standby mode, no fix, layer 0, fields in `order`.
    pub fn new(order: ByteOrder) -> Self {
        Self {
            order,
            mode: Mode::Standby,
            fix: None,
            layer: 0,
            deframer: Deframer::new(),
            history: [0; HISTORY],
            consumed: 0,
            stats: Nav200Stats::default(),
        }
    }

    /// The byte order of the multi-byte fields.
    pub fn byte_order(&self) -> ByteOrder {
        self.order
    }

    /// The current operating mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// The selected reflector layer (`PL`, `PM`).
    pub fn layer(&self) -> u8 {
        self.layer
    }

    /// The running totals.
    pub fn stats(&self) -> Nav200Stats {
        self.stats
    }

    /// Sets what the next position requests report: `Some((x_m, y_m, heading_rad, quality,
    /// reflectors))`, converted to wire units as the codec does (mm rounded, heading
    /// normalised into (-pi, pi]); `None` for no fix (answered with [`NO_POSITION`]).
    pub fn set_pose(&mut self, fix: Option<Fix>) {
        self.fix = fix.map(|(x, y, heading, quality, reflectors)| {
            Position::from_si(x, y, heading, quality, reflectors)
        });
    }

    /// Feeds bytes from the serial line and appends the frames of the device's replies to
    /// `out`, in order. Returns how many replies were appended. Partial frames are kept for
    /// the next call.
    pub fn push(&mut self, input: &[u8], out: &mut Vec<u8>) -> usize {
        let mut replies = 0;
        let mut rest = input;
        loop {
            let (n, item) = self.deframer.feed(rest);
            let (taken, left) = rest.split_at(n.min(rest.len()));
            self.remember(taken);
            rest = left;
            let reply = match item {
                None => break,
                Some(Ok(frame)) => match Request::parse_frame(&frame.frame(), self.order) {
                    Ok(request) => Some(self.handle(&request)),
                    Err(e) => {
                        let code = frame.code();
                        Some(self.parse_error(code, &e))
                    }
                },
                Some(Err(FrameError::BadBcc { .. })) => {
                    self.stats.bcc_errors += 1;
                    let code = self.rejected_code();
                    Some(self.error(
                        code,
                        ErrorClass::HostConnection,
                        ErrorGroup::InputOutput,
                        ErrorDetail::CommunicationError,
                    ))
                }
                // Line noise: no frame started here as far as the device can tell.
                Some(Err(_)) => None,
            };
            if let Some(reply) = reply {
                out.extend_from_slice(reply.to_frame(self.order).as_bytes());
                replies += 1;
            }
        }
        replies
    }

    /// The device's answer to one request.
    pub fn handle(&mut self, request: &Request) -> Reply {
        use Request as Q;
        self.stats.requests += 1;
        let code = request.code();
        match request {
            Q::Standby => {
                self.mode = Mode::Standby;
                Reply::Standby
            }
            Q::PositioningMode | Q::PositioningWithInput { .. } => {
                self.mode = Mode::Positioning;
                self.stats.positioning_entries += 1;
                Reply::PositioningMode
            }
            Q::MappingMode => {
                self.mode = Mode::Mapping;
                Reply::MappingMode
            }
            Q::UploadMode => {
                self.mode = Mode::Upload;
                Reply::UploadMode
            }
            Q::DownloadMode => {
                self.mode = Mode::Download;
                Reply::DownloadMode
            }
            Q::Position
            | Q::PositionWithSpeed(_)
            | Q::PositionWithVelocity(_)
            | Q::PositionWithAbsoluteVelocity(_) => {
                self.stats.position_requests += 1;
                if self.mode != Mode::Positioning {
                    return self.wrong_mode(code);
                }
                match self.fix {
                    Some(p) => {
                        self.stats.positions += 1;
                        Reply::Position(p)
                    }
                    None => {
                        let (class, group, detail) = NO_POSITION;
                        self.error(code, class, group, detail)
                    }
                }
            }
            Q::SelectLayer { layer } => self.in_mode(Mode::Positioning, code, |d| {
                d.layer = *layer;
                Reply::Layer { layer: *layer }
            }),
            Q::SelectLayerAt(pose) => self.in_mode(Mode::Positioning, code, |d| {
                d.layer = pose.layer;
                Reply::LayerPose(*pose)
            }),
            Q::SetActionRadii(radii) => {
                self.in_mode(Mode::Positioning, code, |_| Reply::ActionRadii(*radii))
            }
            Q::SelectNearest { count } => self.in_mode(Mode::Positioning, code, |_| {
                Reply::Nearest { count: *count }
            }),
            Q::Version => self.in_mode(Mode::Standby, code, |_| Reply::Version(VERSION)),
            Q::Serial => self.in_mode(Mode::Standby, code, |_| Reply::Serial(SERIAL)),
            Q::RotateDirection { direction } => {
                self.in_mode(Mode::Standby, code, |_| Reply::RotateDirection {
                    direction: *direction,
                })
            }
            Q::ReadReflector(_)
            | Q::DeleteReflector(_)
            | Q::ChangeReflector(_)
            | Q::InsertReflector(_)
            | Q::GetReflectorRadius { .. }
            | Q::SetReflectorRadius(_)
            | Q::StartMapping(_)
            | Q::MappingMeasurement(_)
            | Q::NegativeMappingMeasurement(_)
            | Q::ReadMappedReflector(_)
            | Q::UploadReflector { .. }
            | Q::DownloadReflector(_) => {
                let group = self.mode.error_group();
                self.error(
                    code,
                    ErrorClass::UserSoftware,
                    group,
                    ErrorDetail::NotImplemented,
                )
            }
        }
    }

    /// Runs `reply` if the device is in `mode`, else answers "wrong command".
    fn in_mode(&mut self, mode: Mode, code: Code, reply: impl FnOnce(&mut Self) -> Reply) -> Reply {
        if self.mode == mode {
            reply(self)
        } else {
            self.wrong_mode(code)
        }
    }

    fn wrong_mode(&mut self, code: Code) -> Reply {
        let group = self.mode.error_group();
        self.error(
            code,
            ErrorClass::UserSoftware,
            group,
            ErrorDetail::WrongCommand,
        )
    }

    fn parse_error(&mut self, code: Code, e: &ParseError) -> Reply {
        let detail = match e {
            ParseError::BadLength {
                kind: MessageKind::Request,
                ..
            } => ErrorDetail::WrongDataBlock,
            _ => ErrorDetail::UnknownCommand,
        };
        self.error(
            code,
            ErrorClass::UserSoftware,
            ErrorGroup::InputOutput,
            detail,
        )
    }

    fn error(
        &mut self,
        failed: Code,
        class: ErrorClass,
        group: ErrorGroup,
        detail: ErrorDetail,
    ) -> Reply {
        self.stats.errors += 1;
        // The deframer only passes printable mode bytes; keep the reply passable too.
        let mode = if failed.mode.is_ascii_graphic() {
            failed.mode
        } else {
            self.mode.letter()
        };
        Reply::Error(DeviceError {
            mode,
            function: failed.function,
            class: class.raw(),
            group: group.raw(),
            detail: detail.raw(),
        })
    }

    fn remember(&mut self, bytes: &[u8]) {
        for &b in bytes {
            let i = (self.consumed % HISTORY as u64) as usize;
            if let Some(slot) = self.history.get_mut(i) {
                *slot = b;
            }
            self.consumed += 1;
        }
    }

    /// Mode and function of the candidate the deframer has just rejected. The deframer's
    /// buffer is always the last bytes it consumed; a rejection drops the candidate's STX
    /// from its front, so the candidate started `buffered + 1` bytes before the end.
    fn rejected_code(&self) -> Code {
        let back = self.deframer.buffered() as u64 + 1;
        let at = |offset: u64| {
            let index = self.consumed.checked_sub(back)?.checked_add(offset)?;
            let age = self.consumed.checked_sub(index)?;
            if age == 0 || age > HISTORY as u64 {
                return None;
            }
            self.history
                .get((index % HISTORY as u64) as usize)
                .copied()
                .filter(u8::is_ascii_graphic)
        };
        Code::new(at(2).unwrap_or(self.mode.letter()), at(3).unwrap_or(b'?'))
    }
}

impl Default for Nav200Device {
    fn default() -> Self {
        Self::new(ByteOrder::default())
    }
}

#[cfg(test)]
mod test {
    use super::*;
    use agv_nav200::{ActionRadii, LayerPose, Speed, bcc};
    use core::f64::consts::PI;

    const LE: ByteOrder = ByteOrder::Little;
    const BE: ByteOrder = ByteOrder::Big;

    fn replies(dev: &mut Nav200Device, input: &[u8]) -> Vec<Reply> {
        let mut out = Vec::new();
        let n = dev.push(input, &mut out);
        let mut deframer = Deframer::new();
        let got: Vec<Reply> = deframer
            .push(&out)
            .map(|f| Reply::parse(f.unwrap().as_bytes(), dev.byte_order()).unwrap())
            .collect();
        assert_eq!(got.len(), n);
        assert_eq!(deframer.buffered(), 0, "replies are whole frames");
        got
    }

    fn err(mode: u8, function: u8, class: u8, group: u8, detail: u8) -> Reply {
        Reply::Error(DeviceError {
            mode,
            function,
            class,
            group,
            detail,
        })
    }

    #[test]
    fn position_requests_need_positioning_mode() {
        let mut d = Nav200Device::new(LE);
        d.set_pose(Some((1.5, -2.0, PI / 2.0, 90, 5)));
        assert_eq!(d.mode(), Mode::Standby);
        // PP in standby: user's software error, standby group, wrong command.
        assert_eq!(
            replies(&mut d, &[0x02, 0x05, 0x50, 0x50, 0x07]),
            [err(b'P', b'P', 1, 2, 3)]
        );
        // PA: 02 05 50 41 16 is acknowledged with the same frame.
        let mut out = Vec::new();
        assert_eq!(d.push(&[0x02, 0x05, 0x50, 0x41, 0x16], &mut out), 1);
        assert_eq!(out, [0x02, 0x05, 0x50, 0x41, 0x16]);
        assert_eq!(d.mode(), Mode::Positioning);
        let got = replies(&mut d, &[0x02, 0x05, 0x50, 0x50, 0x07]);
        let [Reply::Position(p)] = got[..] else {
            panic!("{got:?}")
        };
        assert_eq!((p.x_mm, p.y_mm, p.orientation), (1500, -2000, 16384));
        assert_eq!((p.quality, p.reflectors), (90, 5));
        assert_eq!(d.stats().positions, 1);
        assert_eq!(d.stats().position_requests, 2);
        assert_eq!(d.stats().positioning_entries, 1);
    }

    #[test]
    fn position_reply_golden_bytes_in_both_byte_orders() {
        // X 12345 mm, Y -2000 mm, -pi/2, quality 90, 6 reflectors: the codec's own golden
        // frame (reply.rs `PP_REPLY_LE` / `PP_REPLY_BE`).
        let le = [
            0x02, 0x11, 0x50, 0x50, 0x39, 0x30, 0x00, 0x00, 0x30, 0xF8, 0xFF, 0xFF, 0x00, 0xC0,
            0x5A, 0x06, 0x4E,
        ];
        let be = [
            0x02, 0x11, 0x50, 0x50, 0x00, 0x00, 0x30, 0x39, 0xFF, 0xFF, 0xF8, 0x30, 0xC0, 0x00,
            0x5A, 0x06, 0x4E,
        ];
        for (order, want) in [(LE, le), (BE, be)] {
            let mut d = Nav200Device::new(order);
            d.set_pose(Some((12.345, -2.0, -PI / 2.0, 90, 6)));
            let mut out = Vec::new();
            d.push(
                Request::PositioningMode.to_frame(order).as_bytes(),
                &mut out,
            );
            out.clear();
            d.push(Request::Position.to_frame(order).as_bytes(), &mut out);
            assert_eq!(out, want, "{order}");
        }
    }

    #[test]
    fn no_fix_gives_the_no_position_error_and_a_fix_comes_back() {
        let mut d = Nav200Device::new(LE);
        d.handle(&Request::PositioningMode);
        assert_eq!(
            d.handle(&Request::Position),
            err(b'P', b'P', 4, 7, 9),
            "spurious measurement, positioning mode"
        );
        d.set_pose(Some((0.0, 0.0, PI, 100, 3)));
        let Reply::Position(p) = d.handle(&Request::Position) else {
            panic!()
        };
        assert_eq!(p.heading_rad(), PI);
        d.set_pose(None);
        let r = d.handle(&Request::PositionWithSpeed(Speed::from_si(0.5, 0.0)));
        assert_eq!(r, err(b'P', b'v', 4, 7, 9));
        assert_eq!(r.device_error().unwrap().class(), Some(NO_POSITION.0));
    }

    #[test]
    fn a_bad_bcc_is_answered_with_the_rs232_error_and_the_stream_goes_on() {
        let mut d = Nav200Device::new(LE);
        d.handle(&Request::PositioningMode);
        d.set_pose(Some((1.0, 1.0, 0.0, 50, 4)));
        let mut bad = [0x02, 0x05, 0x50, 0x50, 0x07];
        bad[4] ^= 0x10;
        let input: Vec<u8> = [&bad[..], &[0x02, 0x05, 0x50, 0x50, 0x07][..]].concat();
        let got = replies(&mut d, &input);
        assert_eq!(got.len(), 2, "{got:?}");
        assert_eq!(got[0], err(b'P', b'P', 7, 1, 11));
        assert!(matches!(got[1], Reply::Position(_)));
        assert_eq!(d.stats().bcc_errors, 1);
        // The bad frame split over two pushes still names its command.
        let mut bad_sv = Request::Version.to_frame(LE).as_bytes().to_vec();
        bad_sv[4] ^= 0xFF;
        assert!(replies(&mut d, &bad_sv[..3]).is_empty());
        assert_eq!(replies(&mut d, &bad_sv[3..]), [err(b'S', b'V', 7, 1, 11)]);
    }

    #[test]
    fn unknown_and_malformed_commands_get_error_replies_noise_gets_none() {
        let mut d = Nav200Device::new(LE);
        // "ZZ" is no command: 02 05 5A 5A, BCC 07.
        let mut zz = vec![0x02, 0x05, 0x5A, 0x5A, 0x00];
        zz[4] = bcc(&zz[..4]);
        assert_eq!(replies(&mut d, &zz), [err(b'Z', b'Z', 1, 1, 1)]);
        // PP with one data byte: wrong data block.
        let mut pp6 = vec![0x02, 0x06, 0x50, 0x50, 0x00, 0x00];
        pp6[5] = bcc(&pp6[..5]);
        assert_eq!(replies(&mut d, &pp6), [err(b'P', b'P', 1, 1, 6)]);
        // Noise: nothing.
        assert!(replies(&mut d, &[0x00, 0xFF, 0x02, 0x01, 0x55, 0x02, 0x07, 0x01]).is_empty());
        // Mapping is not emulated.
        d.handle(&Request::MappingMode);
        let r = d.handle(&Request::ReadMappedReflector(agv_nav200::ReflectorId {
            layer: 0,
            number: 1,
        }));
        assert_eq!(r, err(b'M', b'R', 1, 6, 2));
    }

    #[test]
    fn standby_and_positioning_settings() {
        let mut d = Nav200Device::new(BE);
        assert_eq!(d.handle(&Request::Version), Reply::Version(VERSION));
        assert_eq!(d.handle(&Request::Serial), Reply::Serial(SERIAL));
        assert_eq!(
            d.handle(&Request::SelectLayer { layer: 2 }),
            err(b'P', b'L', 1, 2, 3)
        );
        assert_eq!(
            d.handle(&Request::PositioningWithInput { measurements: 1 }),
            Reply::PositioningMode
        );
        assert_eq!(
            d.handle(&Request::SelectLayer { layer: 2 }),
            Reply::Layer { layer: 2 }
        );
        let pose = LayerPose::from_si(3, 1.0, 2.0, 0.5);
        assert_eq!(
            d.handle(&Request::SelectLayerAt(pose)),
            Reply::LayerPose(pose)
        );
        assert_eq!(d.layer(), 3);
        let radii = ActionRadii {
            min_mm: 500,
            max_mm: 30_000,
        };
        assert_eq!(
            d.handle(&Request::SetActionRadii(radii)),
            Reply::ActionRadii(radii)
        );
        assert_eq!(d.handle(&Request::Version), err(b'S', b'V', 1, 7, 3));
        assert_eq!(d.handle(&Request::Standby), Reply::Standby);
        assert_eq!(d.mode(), Mode::Standby);
    }

    #[test]
    fn arbitrary_input_never_panics_and_requests_after_it_are_answered() {
        let mut d = Nav200Device::new(LE);
        let mut x: u32 = 0x1234_5678;
        let mut out = Vec::new();
        for _ in 0..2000 {
            let mut chunk = [0u8; 37];
            for b in &mut chunk {
                x ^= x << 13;
                x ^= x >> 17;
                x ^= x << 5;
                *b = (x % 7) as u8 | if x & 8 != 0 { 0x50 } else { 0x00 };
            }
            d.push(&chunk, &mut out);
        }
        // A frame that overruns the noise resynchronises once its false candidates fail.
        d.push(&[0u8; 300], &mut out);
        out.clear();
        d.push(Request::PositioningMode.to_frame(LE).as_bytes(), &mut out);
        assert_eq!(out, Request::PositioningMode.to_frame(LE).as_bytes());
    }
}
