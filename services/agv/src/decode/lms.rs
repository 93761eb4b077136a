//! `agv decode lms FILE`: an LMS1xx TCP capture to JSON lines, with the `agv-cola` codec.

use std::fs::File;
use std::io::{self, Read};
use std::path::PathBuf;
use std::process::ExitCode;

use agv_cola::{Channel, DEFAULT_MAX_TELEGRAM, Deframer, Dialect, ScanData, SopasError, Telegram};
use serde_json::{Map, Value, json};

use crate::output::{EXIT_BAD_INPUT, Failure, Out};

/// Arguments of `agv decode lms`.
#[derive(Debug, clap::Args)]
pub(crate) struct LmsArgs {
    /// The capture: raw bytes of the scanner's TCP stream (for example the payload of a
    /// `tcpflow` or Wireshark "follow TCP stream" export, in either direction).
    file: PathBuf,
    /// The dialect; by default detected from the first frame (`02 02 02 02`: CoLa-B, `02`
    /// then `s`: CoLa-A).
    #[arg(long, value_enum)]
    dialect: Option<DialectArg>,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum DialectArg {
    /// CoLa-A (ASCII, port 2111).
    ColaA,
    /// CoLa-B (binary, port 2112).
    ColaB,
}

/// Bytes read at a time.
const CHUNK: usize = 64 * 1024;
/// How far into the capture the dialect is looked for.
const DETECT_LIMIT: usize = 4 * 1024 * 1024;

pub(crate) fn run(args: &LmsArgs) -> Result<ExitCode, Failure> {
    let path = args.file.display();
    let mut file = File::open(&args.file)
        .map_err(|e| Failure::bad_input(format!("{path}: cannot read: {e}")))?;
    let read_failed = |e: io::Error| Failure::other(format!("{path}: read failed: {e}"));
    // The start of the capture, long enough to tell the dialect.
    let mut head = Vec::new();
    let dialect = loop {
        let forced = match args.dialect {
            Some(DialectArg::ColaA) => Some(Dialect::ColaA),
            Some(DialectArg::ColaB) => Some(Dialect::ColaB),
            None => Dialect::detect(&head),
        };
        if let Some(d) = forced {
            break d;
        }
        let n = read_chunk(&mut file, &mut head).map_err(read_failed)?;
        if n == 0 || head.len() >= DETECT_LIMIT {
            return Err(Failure::bad_input(format!(
                "{path}: no CoLa frame found in {} bytes (no STX 0x02 followed by 's' for CoLa-A \
                 or by 02 02 02 for CoLa-B); give --dialect to decode anyway",
                head.len()
            )));
        }
    };
    let mut out = Out::stdout();
    let report = decode(dialect, &head, &mut file, |v| out.json(&v)).map_err(|e| match e {
        DecodeError::Read(e) => read_failed(e),
        DecodeError::Output(f) => f,
    })?;
    out.flush()?;
    if report.failed == 0 {
        return Ok(ExitCode::SUCCESS);
    }
    eprintln!(
        "agv decode lms: {path}: {} of {} telegrams did not decode ({}, {} bytes of garbage skipped)",
        report.failed,
        report.telegrams,
        dialect.name(),
        report.bytes_skipped
    );
    Ok(ExitCode::from(EXIT_BAD_INPUT))
}

/// Appends up to [`CHUNK`] bytes of `input` to `buf`; 0 at the end.
fn read_chunk(input: &mut impl Read, buf: &mut Vec<u8>) -> io::Result<usize> {
    let start = buf.len();
    buf.resize(start + CHUNK, 0);
    let n = loop {
        match input.read(buf.get_mut(start..).unwrap_or(&mut [])) {
            Ok(n) => break n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => {
                buf.truncate(start);
                return Err(e);
            }
        }
    };
    buf.truncate(start + n);
    Ok(n)
}

/// Counts of one capture.
#[derive(Debug, Default, PartialEq, Eq)]
struct Report {
    /// Telegrams (and frames that failed to deframe) seen.
    telegrams: u64,
    /// Those that did not decode.
    failed: u64,
    /// Bytes between frames that the deframer skipped.
    bytes_skipped: u64,
}

#[derive(Debug)]
enum DecodeError {
    /// Reading the capture failed.
    Read(io::Error),
    /// Writing the output failed.
    Output(Failure),
}

/// Cuts the capture (`head`, then the rest of `input`) into telegrams and hands one JSON
/// object per telegram to `emit`. Streams: memory holds one chunk and one unfinished
/// telegram, whatever the size of the capture.
///
/// A capture may end inside a telegram, and a CoLa-B frame with a corrupt length field can
/// announce more bytes than the capture holds; the [`Deframer`] then waits for bytes that
/// never come. At the end of the data such a remainder is reported and decoding restarts one
/// byte after its start, as the deframer does after a bad checksum, so the telegrams behind
/// it are not lost.
fn decode(
    dialect: Dialect,
    head: &[u8],
    input: &mut impl Read,
    mut emit: impl FnMut(Value) -> Result<(), Failure>,
) -> Result<Report, DecodeError> {
    let mut report = Report::default();
    let mut deframer = Deframer::new(dialect, DEFAULT_MAX_TELEGRAM);
    // The bytes the deframer still holds (the end of the stream so far), for the end.
    let mut tail: Vec<u8> = Vec::new();
    let mut total = 0usize;
    let mut chunk = head.to_vec();
    loop {
        if chunk.is_empty() {
            read_chunk(input, &mut chunk).map_err(DecodeError::Read)?;
            if chunk.is_empty() {
                break;
            }
        }
        total = total.saturating_add(chunk.len());
        deframer.push(&chunk);
        drain(&mut deframer, &mut report, &mut emit).map_err(DecodeError::Output)?;
        tail.extend_from_slice(&chunk);
        let keep = deframer.buffered().min(tail.len());
        tail.drain(..tail.len() - keep);
        chunk.clear();
    }
    report.bytes_skipped += deframer.stats().bytes_skipped;
    // What is left: an incomplete frame at the end, with maybe telegrams inside it.
    let mut base = total.saturating_sub(tail.len());
    let mut rest: &[u8] = &tail;
    while !rest.is_empty() {
        let mut d = Deframer::new(dialect, DEFAULT_MAX_TELEGRAM);
        d.push(rest);
        drain(&mut d, &mut report, &mut emit).map_err(DecodeError::Output)?;
        report.bytes_skipped += d.stats().bytes_skipped;
        let left = d.buffered().min(rest.len());
        if left == 0 {
            break;
        }
        let skip = rest.len() - left;
        base = base.saturating_add(skip);
        report.telegrams += 1;
        report.failed += 1;
        emit(json!({
            "index": report.telegrams,
            "dialect": dialect.name(),
            "error": format!(
                "{} frame at byte {base} of the capture is incomplete: the capture ends {left} bytes after its start",
                dialect.name()
            ),
        }))
        .map_err(DecodeError::Output)?;
        // Resume one byte after the incomplete frame's start.
        rest = rest.get(skip + 1..).unwrap_or(&[]);
        base = base.saturating_add(1);
    }
    Ok(report)
}

/// Every telegram (or frame error) the deframer has ready, to `emit`.
fn drain(
    deframer: &mut Deframer,
    report: &mut Report,
    emit: &mut impl FnMut(Value) -> Result<(), Failure>,
) -> Result<(), Failure> {
    let dialect = deframer.dialect();
    while let Some(next) = deframer.next_telegram() {
        report.telegrams += 1;
        let index = report.telegrams;
        let value = match next {
            Err(e) => {
                report.failed += 1;
                json!({ "index": index, "dialect": dialect.name(), "error": e.to_string() })
            }
            Ok(payload) => match Telegram::parse(dialect, payload) {
                Ok(t) => telegram_json(index, dialect, &t),
                Err(e) => {
                    report.failed += 1;
                    let mut m = Map::new();
                    m.insert("index".into(), index.into());
                    m.insert("dialect".into(), dialect.name().into());
                    if !e.command.is_empty() {
                        m.insert("command".into(), e.command.into());
                    }
                    m.insert("error".into(), e.to_string().into());
                    Value::Object(m)
                }
            },
        };
        emit(value)?;
    }
    Ok(())
}

/// One decoded telegram as a JSON object.
fn telegram_json(index: u64, dialect: Dialect, t: &Telegram) -> Value {
    let mut m = Map::new();
    m.insert("index".into(), index.into());
    m.insert("dialect".into(), dialect.name().into());
    let command = if t.name().is_empty() {
        t.kind().as_str().to_string()
    } else {
        format!("{} {}", t.kind(), t.name())
    };
    m.insert("command".into(), command.into());
    match t {
        Telegram::ScanDataReply(scan) | Telegram::ScanDataEvent(scan) => scan_fields(&mut m, scan),
        Telegram::Error(code) => {
            m.insert("sopas_error".into(), sopas_error(*code));
        }
        Telegram::Other(raw) => {
            m.insert("params_hex".into(), hex(&raw.params).into());
            if let Ok(text) = std::str::from_utf8(&raw.params)
                && text.bytes().all(|b| b.is_ascii_graphic() || b == b' ')
            {
                m.insert("params_text".into(), text.into());
            }
        }
        other => {
            m.insert("body".into(), format!("{other:?}").into());
        }
    }
    Value::Object(m)
}

fn sopas_error(code: SopasError) -> Value {
    json!({
        "code": code.0,
        "name": code.name(),
        "description": code.description(),
    })
}

/// Every field of a scan, into `m`.
fn scan_fields(m: &mut Map<String, Value>, s: &ScanData) {
    let fields = json!({
        "version": s.version,
        "device_number": s.device_number,
        "serial_number": s.serial_number,
        "device_status": s.device_status,
        "telegram_counter": s.telegram_counter,
        "scan_counter": s.scan_counter,
        "time_since_startup_us": s.time_since_startup_us,
        "time_of_transmission_us": s.time_of_transmission_us,
        "inputs": s.inputs,
        "outputs": s.outputs,
        "reserved": s.reserved,
        "scan_frequency": s.scan_frequency,
        "measurement_frequency": s.measurement_frequency,
        "encoders": s.encoders.iter().map(|e| json!({
            "position": e.position,
            "speed": e.speed,
        })).collect::<Vec<_>>(),
        "channels16": s.channels16.iter().map(channel_json).collect::<Vec<_>>(),
        "channels8": s.channels8.iter().map(channel_json).collect::<Vec<_>>(),
    });
    if let Value::Object(f) = fields {
        m.extend(f);
    }
    if let Some(p) = &s.position {
        m.insert(
            "position".into(),
            json!({
                "x": p.x, "y": p.y, "z": p.z,
                "x_rotation": p.x_rotation, "y_rotation": p.y_rotation, "z_rotation": p.z_rotation,
                "rotation_type": p.rotation_type, "name_flag": p.name_flag,
            }),
        );
    }
    if let Some(name) = &s.device_name {
        m.insert(
            "device_name".into(),
            String::from_utf8_lossy(name).into_owned().into(),
        );
    }
    if let Some(comment) = &s.comment {
        m.insert(
            "comment".into(),
            String::from_utf8_lossy(comment).into_owned().into(),
        );
    }
    if let Some(t) = &s.time {
        m.insert(
            "time".into(),
            json!({
                "year": t.year, "month": t.month, "day": t.day,
                "hour": t.hour, "minute": t.minute, "second": t.second,
                "microsecond": t.microsecond,
            }),
        );
    }
    if let Some(e) = &s.event {
        m.insert(
            "event".into(),
            json!({
                "kind": e.kind.as_str(),
                "encoder_position": e.encoder_position,
                "time_us": e.time_us,
                "angle": e.angle,
            }),
        );
    }
}

fn channel_json<T: Copy + Into<f64> + serde::Serialize>(c: &Channel<T>) -> Value {
    json!({
        "name": c.name.as_str(),
        "scale": c.scale,
        "offset": c.offset,
        "start_angle_deg": c.angle_deg(0),
        "step_deg": f64::from(c.step) / 10_000.0,
        "count": c.values.len(),
        "values": c.values,
    })
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02X}")).collect()
}

#[cfg(test)]
mod test {
    use super::*;

    fn collect(dialect: Dialect, data: &[u8]) -> (Vec<Value>, Report) {
        let mut got = Vec::new();
        let report = decode(dialect, &[], &mut &data[..], |v| {
            got.push(v);
            Ok(())
        })
        .expect("no failure");
        (got, report)
    }

    /// Chunk boundaries anywhere give the same result as one piece.
    #[test]
    fn a_capture_larger_than_a_chunk_streams() {
        let mut data = Vec::new();
        let mut n = 0;
        while data.len() < 3 * CHUNK + 100 {
            Telegram::RunReply { success: true }
                .emit_frame(Dialect::ColaB, &mut data)
                .expect("emits");
            data.extend_from_slice(b"xx");
            n += 1;
        }
        // An incomplete frame at the very end, longer than what is left of the last chunk.
        data.extend_from_slice(b"\x02\x02\x02\x02\x00\x00\x00\x40sAN");
        let (got, report) = collect(Dialect::ColaB, &data);
        assert_eq!(report.telegrams, n + 1);
        assert_eq!(report.failed, 1);
        assert_eq!(report.bytes_skipped, 2 * n + 10, "{:?}", got.last());
        assert!(
            got.last().unwrap()["error"]
                .as_str()
                .unwrap()
                .contains(&format!("at byte {}", data.len() - 11))
        );
    }

    #[test]
    fn a_truncated_frame_does_not_hide_the_telegrams_behind_it() {
        // A CoLa-B frame whose length field (0x300) runs past the end of the capture, then a
        // good frame: the good one is still decoded.
        let mut data = b"\x02\x02\x02\x02\x00\x00\x03\x00sAN Run \x01\x55".to_vec();
        Telegram::RunReply { success: true }
            .emit_frame(Dialect::ColaB, &mut data)
            .expect("emits");
        let (got, report) = collect(Dialect::ColaB, &data);
        assert_eq!(report.failed, 1, "{got:?}");
        assert_eq!(report.telegrams, 2, "{got:?}");
        assert!(got[0]["error"].as_str().unwrap().contains("incomplete"));
        assert_eq!(got[1]["command"], "sAN Run");
    }

    #[test]
    fn an_empty_capture_has_no_telegram() {
        let (got, report) = collect(Dialect::ColaA, b"");
        assert!(got.is_empty());
        assert_eq!(report, Report::default());
    }

    #[test]
    fn a_trailing_stx_is_an_incomplete_frame() {
        let (got, report) = collect(Dialect::ColaA, b"\x02sAN Run 1\x03junk\x02sAN");
        assert_eq!(report.telegrams, 2);
        assert_eq!(report.failed, 1);
        assert_eq!(got[0]["body"], "RunReply { success: true }");
    }
}
