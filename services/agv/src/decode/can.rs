//! `agv decode can FILE`: a `candump -L` log decoded as CANopen, with `agv-canopen`.

use std::fmt::Write as _;
use std::fs::File;
use std::io::BufReader;
use std::path::PathBuf;
use std::process::ExitCode;

use agv_canopen::candump::{
    BusError, Direction, LogRecord, Logged, Precision, ReadError, Reader, meaning, write_frame,
};
use agv_canopen::cia402::{controlword, object};
use agv_canopen::{
    Cia402State, Command, DriveFeedback, DrivePdos, Emergency, Frame, Message, MessageError,
    NmtTarget, NodeId, SdoData, SdoRequestKind, SdoResponseKind,
};
use serde_json::{Map, Value, json};

use crate::output::{EXIT_BAD_INPUT, Failure, Out};

/// Arguments of `agv decode can`.
#[derive(Debug, clap::Args)]
pub(crate) struct CanArgs {
    /// The log, as written by `candump -L` (6 or 9 fractional digits in the timestamps).
    file: PathBuf,
    /// Print one JSON object per frame (JSON lines) instead of text.
    #[arg(long)]
    json: bool,
}

pub(crate) fn run(args: &CanArgs) -> Result<ExitCode, Failure> {
    let path = args.file.display();
    let file = File::open(&args.file)
        .map_err(|e| Failure::bad_input(format!("{path}: cannot read: {e}")))?;
    let mut reader = Reader::new(BufReader::new(file));
    let mut out = Out::stdout();
    let (mut frames, mut bad) = (0u64, 0u64);
    for item in reader.by_ref() {
        let record = match item {
            Ok(record) => record,
            Err(ReadError::Io { line, source }) => {
                out.flush()?;
                return Err(Failure::other(format!(
                    "{path}: line {line}: read failed: {source}"
                )));
            }
            Err(e) => {
                bad += 1;
                if args.json {
                    out.json(&json!({ "line": e.line(), "error": e.to_string() }))?;
                } else {
                    // Keep the order of stdout and stderr for a reader of both.
                    out.flush()?;
                    eprintln!("agv decode can: {path}: {e}");
                }
                continue;
            }
        };
        frames += 1;
        let line = line_text(&record);
        let decoded = decode_record(&record);
        if args.json {
            let mut m = Map::new();
            m.insert("timestamp".into(), line.timestamp.clone().into());
            m.insert("timestamp_ns".into(), record.timestamp_ns.into());
            m.insert("iface".into(), record.iface.clone().into());
            m.insert("frame".into(), line.frame.clone().into());
            if let Some(d) = record.direction {
                let d = match d {
                    Direction::Rx => "R",
                    Direction::Tx => "T",
                };
                m.insert("direction".into(), d.into());
            }
            if !record.trailing.is_empty() {
                m.insert("trailing".into(), record.trailing.clone().into());
            }
            m.extend(decoded.fields);
            m.insert("text".into(), decoded.text.into());
            out.json(&Value::Object(m))?;
        } else {
            out.line(&format!(
                "{} {} {:<20} {}",
                line.timestamp, record.iface, line.frame, decoded.text
            ))?;
        }
    }
    out.flush()?;
    let dropped = reader.dropped_frames();
    if dropped > 0 {
        eprintln!(
            "agv decode can: {path}: note: the log's DROPCOUNT lines say candump lost {dropped} frames"
        );
    }
    if bad == 0 {
        return Ok(ExitCode::SUCCESS);
    }
    eprintln!(
        "agv decode can: {path}: {bad} of {} records are not valid candump lines",
        bad + frames
    );
    Ok(ExitCode::from(EXIT_BAD_INPUT))
}

/// The timestamp and frame of a record as candump writes them.
struct LineText {
    timestamp: String,
    frame: String,
}

fn line_text(r: &LogRecord) -> LineText {
    let secs = r.timestamp_ns / 1_000_000_000;
    let nanos = r.timestamp_ns % 1_000_000_000;
    let timestamp = match r.precision {
        Precision::Micros => format!("({secs:010}.{:06})", nanos / 1_000),
        Precision::Nanos => format!("({secs:010}.{nanos:09})"),
    };
    let mut frame = String::new();
    write_frame(&r.frame, &mut frame);
    LineText { timestamp, frame }
}

/// A frame's decode: one line of text and the same as JSON fields.
struct Decoded {
    text: String,
    fields: Map<String, Value>,
}

impl Decoded {
    fn new(service: &str, text: String) -> Decoded {
        let mut fields = Map::new();
        fields.insert("service".into(), service.into());
        Decoded { text, fields }
    }

    fn with(mut self, key: &str, value: impl Into<Value>) -> Decoded {
        self.fields.insert(key.into(), value.into());
        self
    }
}

fn decode_record(r: &LogRecord) -> Decoded {
    let f = &r.frame;
    match meaning(f) {
        Logged::Error(e) => error_frame(&e),
        Logged::Remote { len } => Decoded::new(
            "remote",
            format!("remote frame (RTR), {len} bytes requested: not used by CANopen here"),
        )
        .with("len", len),
        Logged::Fd { flags } => Decoded::new(
            "can_fd",
            format!(
                "CAN FD frame, {} bytes (flags 0x{flags:X}): not CANopen",
                f.len()
            ),
        )
        .with("data", hex(f.data())),
        Logged::Extended => Decoded::new(
            "extended",
            "extended (29-bit) id: not CANopen (CiA 301 uses 11-bit ids)".into(),
        )
        .with("data", hex(f.data())),
        Logged::Canopen { message, .. } => canopen(message),
    }
}

fn canopen(message: Result<Message, MessageError>) -> Decoded {
    let message = match message {
        Ok(m) => m,
        Err(e) => {
            return Decoded::new("invalid", format!("not decoded: {e}"))
                .with("canopen_error", e.to_string());
        }
    };
    match message {
        Message::Nmt(cmd) => {
            let (target_text, target) = match cmd.target {
                NmtTarget::All => ("all nodes".to_string(), Value::from("all")),
                NmtTarget::Node(n) => (format!("node {n}"), Value::from(n.get())),
            };
            Decoded::new(
                "nmt",
                format!("NMT {} -> {target_text}", cmd.command.name()),
            )
            .with("command", cmd.command.name())
            .with("target", target)
        }
        Message::Sync(s) => match s.counter() {
            Some(c) => Decoded::new("sync", format!("SYNC counter {c}")).with("counter", c),
            None => Decoded::new("sync", "SYNC".into()).with("counter", Value::Null),
        },
        Message::Time(f) => {
            Decoded::new("time", "TIME stamp (not decoded)".into()).with("data", hex(f.data()))
        }
        Message::Emergency(e) => emergency(&e),
        Message::Tpdo {
            number,
            node,
            frame,
        } => pdo("tpdo", number, node, &frame),
        Message::Rpdo {
            number,
            node,
            frame,
        } => pdo("rpdo", number, node, &frame),
        Message::SdoRequest(r) => {
            let object = format!("{:04X}:{:02X}", r.index, r.subindex);
            let d = Decoded::new("sdo_request", String::new())
                .with("node", r.node.get())
                .with("index", r.index)
                .with("subindex", r.subindex)
                .with("object", object.clone());
            let head = format!("SDO request to node {}:", r.node);
            match r.kind {
                SdoRequestKind::Upload => Decoded {
                    text: format!("{head} upload (read) {object}"),
                    ..d
                }
                .with("transfer", "upload"),
                SdoRequestKind::Download(data) => Decoded {
                    text: format!("{head} download (write) {object} = {}", value_text(&data)),
                    ..d
                }
                .with("transfer", "download")
                .with_value(&data),
                SdoRequestKind::Abort(code) => Decoded {
                    text: format!("{head} abort {object}: {code}"),
                    ..d
                }
                .with("transfer", "abort")
                .with_abort(code.0, code.description()),
            }
        }
        Message::SdoResponse(r) => {
            let object = format!("{:04X}:{:02X}", r.index, r.subindex);
            let d = Decoded::new("sdo_response", String::new())
                .with("node", r.node.get())
                .with("index", r.index)
                .with("subindex", r.subindex)
                .with("object", object.clone());
            let head = format!("SDO response from node {}:", r.node);
            match r.kind {
                SdoResponseKind::Upload(data) => Decoded {
                    text: format!("{head} upload {object} = {}", value_text(&data)),
                    ..d
                }
                .with("transfer", "upload")
                .with_value(&data),
                SdoResponseKind::Download => Decoded {
                    text: format!("{head} download {object} done"),
                    ..d
                }
                .with("transfer", "download"),
                SdoResponseKind::Abort(code) => Decoded {
                    text: format!("{head} abort {object}: {code}"),
                    ..d
                }
                .with("transfer", "abort")
                .with_abort(code.0, code.description()),
            }
        }
        Message::Heartbeat(h) => {
            let text = format!("heartbeat node {}: {}", h.node, h.state.name());
            Decoded::new("heartbeat", text)
                .with("node", h.node.get())
                .with("state", h.state.name())
                .with("state_byte", h.state.byte())
        }
        Message::Other(f) => Decoded::new(
            "other",
            format!(
                "COB-ID 0x{:03X}: no CANopen service of the predefined connection set",
                f.id()
            ),
        )
        .with("data", hex(f.data())),
    }
}

impl Decoded {
    fn with_value(self, data: &SdoData) -> Decoded {
        self.with("value", data.to_u32())
            .with("value_signed", data.to_i32())
            .with("data", hex(data.bytes()))
            .with("size_indicated", data.size_indicated())
    }

    fn with_abort(self, code: u32, description: Option<&str>) -> Decoded {
        self.with("abort_code", code).with(
            "abort_description",
            description.unwrap_or("unknown abort code"),
        )
    }
}

/// `100 (0x0064)`, and the signed value when the top bit is set: `65535 (0xFFFF, signed -1)`.
fn value_text(data: &SdoData) -> String {
    let (u, s) = (data.to_u32(), data.to_i32());
    let width = usize::from(data.len()) * 2;
    let mut text = format!("{u} (0x{u:0width$X}");
    if i64::from(s) != i64::from(u) {
        let _ = write!(text, ", signed {s}");
    }
    if !data.size_indicated() {
        text.push_str(", size not indicated");
    }
    text.push(')');
    text
}

fn emergency(e: &Emergency) -> Decoded {
    Decoded::new("emcy", e.to_string())
        .with("node", e.node.get())
        .with("error_code", e.error_code)
        .with("error_code_hex", format!("0x{:04X}", e.error_code))
        .with("class", e.class().name())
        .with("description", e.description())
        .with("error_register", e.error_register)
        .with("vendor", hex(&e.vendor))
}

/// A PDO: raw bytes, and the values of our drives' default mapping where it applies.
fn pdo(service: &str, number: u8, node: NodeId, frame: &Frame) -> Decoded {
    let name = if service == "tpdo" { "TPDO" } else { "RPDO" };
    let mut text = format!("{name}{number} node {node}: {}", spaced_hex(frame.data()));
    let mut d = Decoded::new(service, String::new())
        .with("node", node.get())
        .with("number", number)
        .with("data", hex(frame.data()));
    let pdos = DrivePdos::default_for(node);
    match (service, number) {
        ("tpdo", 1 | 2) => {
            let mut fb = DriveFeedback::default();
            match pdos.decode_feedback(frame, &mut fb) {
                Ok(_) => {
                    if let Some(sw) = fb.statusword {
                        let state = Cia402State::from_statusword(sw);
                        let _ = write!(text, " -> statusword 0x{sw:04X} ({state})");
                        d = d.with("statusword", sw).with("state", state.name());
                    }
                    if let Some(p) = fb.position {
                        let _ = write!(text, ", position {p}");
                        d = d.with("position", p);
                    }
                    if let Some(v) = fb.velocity {
                        let _ = write!(text, " -> velocity {v}");
                        d = d.with("velocity", v);
                    }
                }
                Err(e) => {
                    let _ = write!(text, " (default mapping does not apply: {e})");
                    d = d.with("mapping_error", e.to_string());
                }
            }
        }
        ("rpdo", 1) => match pdos.rpdo1.unpack(frame) {
            Ok(v) => {
                if let Some(cw) = v
                    .find(object::CONTROLWORD, 0)
                    .and_then(|c| u16::try_from(c).ok())
                {
                    let _ = write!(text, " -> controlword 0x{cw:04X}");
                    let names = controlword_names(cw);
                    if !names.is_empty() {
                        let _ = write!(text, " ({names})");
                        d = d.with("command", names);
                    }
                    d = d.with("controlword", cw);
                }
                if let Some(tv) = v.find_signed(object::TARGET_VELOCITY, 0) {
                    let _ = write!(text, ", target velocity {tv}");
                    d = d.with("target_velocity", tv);
                }
            }
            Err(e) => {
                let _ = write!(text, " (default mapping does not apply: {e})");
                d = d.with("mapping_error", e.to_string());
            }
        },
        _ => {}
    }
    d.text = text;
    d
}

/// The CiA 402 commands whose controlword `cw` is (halt bit aside), e.g. `enable operation`
/// or `switch on / disable operation`; with `, halt` if bit 8 is set. Empty if none.
fn controlword_names(cw: u16) -> String {
    const ALL: [Command; 7] = [
        Command::Shutdown,
        Command::SwitchOn,
        Command::DisableOperation,
        Command::EnableOperation,
        Command::DisableVoltage,
        Command::QuickStop,
        Command::FaultReset,
    ];
    let base = cw & !controlword::HALT;
    let names: Vec<&str> = ALL
        .iter()
        .filter(|c| c.controlword() == base)
        .map(|c| c.name())
        .collect();
    if names.is_empty() {
        return String::new();
    }
    let mut s = names.join(" / ");
    if cw & controlword::HALT != 0 {
        s.push_str(", halt");
    }
    s
}

fn error_frame(e: &BusError) -> Decoded {
    let mut classes = Vec::new();
    let mut d = Decoded::new("error_frame", format!("error frame: {e}"))
        .with("error_class", e.class)
        .with("description", e.to_string());
    if e.tx_timeout {
        classes.push("tx_timeout");
    }
    if let Some(bit) = e.lost_arbitration {
        classes.push("lost_arbitration");
        d = d.with("lost_arbitration_bit", bit);
    }
    if let Some(bits) = e.controller {
        classes.push("controller");
        d = d.with("controller_status", bits);
    }
    if let Some((kind, location)) = e.protocol {
        classes.push("protocol");
        d = d
            .with("protocol_violation", kind)
            .with("protocol_location", location);
    }
    if let Some(trx) = e.transceiver {
        classes.push("transceiver");
        d = d.with("transceiver_status", trx);
    }
    if e.no_ack {
        classes.push("no_ack");
    }
    if e.bus_off {
        classes.push("bus_off");
    }
    if e.bus_error {
        classes.push("bus_error");
    }
    if e.restarted {
        classes.push("restarted");
    }
    if let Some((tx, rx)) = e.counters() {
        classes.push("counters");
        d = d.with("tx_errors", tx).with("rx_errors", rx);
    }
    d.with("classes", json!(classes))
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02X}")).collect()
}

fn spaced_hex(bytes: &[u8]) -> String {
    if bytes.is_empty() {
        return "(no data)".into();
    }
    bytes
        .iter()
        .map(|b| format!("{b:02X}"))
        .collect::<Vec<_>>()
        .join(" ")
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn controlwords_are_named_by_the_library_commands() {
        assert_eq!(controlword_names(0x000F), "enable operation");
        assert_eq!(controlword_names(0x0007), "switch on / disable operation");
        assert_eq!(controlword_names(0x010F), "enable operation, halt");
        assert_eq!(controlword_names(0x1234), "");
    }

    #[test]
    fn sdo_values_show_unsigned_hex_and_signed() {
        assert_eq!(value_text(&SdoData::from_u16(100)), "100 (0x0064)");
        assert_eq!(value_text(&SdoData::from_i8(-1)), "255 (0xFF, signed -1)");
    }
}
