//! The MCAP file, read back record by record with the `mcap` crate (the writer's library)
//! and whole by Python's `mcap` (in the tests' venv, `tests/setup`; missing, the test fails
//! saying so).

use std::collections::{BTreeMap, HashMap};
use std::process::Command;

use agv_report::mcap::{COMPRESSION, McapOptions, write_recording, write_recording_file};
use mcap::read::{ChunkReader, LinearReader, MessageStream, Options as ReadOptions, Summary};
use mcap::records::Record;
use serde_json::Value;

use crate::python;
use crate::synthetic::{self, Options};

#[derive(Default)]
struct Parsed {
    schemas: HashMap<u16, (String, String)>,
    channels: HashMap<u16, (u16, String, String)>,
    /// channel, sequence, log_time, publish_time, data.
    messages: Vec<(u16, u32, u64, u64, Value)>,
    /// Chunks: (compressed, uncompressed) sizes.
    chunks: Vec<(u64, u64)>,
    stats_messages: u64,
    stats_chunks: u32,
    stats_channel_counts: BTreeMap<u16, u64>,
    stats_times: (u64, u64),
    summary_schemas: usize,
    summary_channels: usize,
    chunk_indexes: usize,
}

/// Reads the whole file with the `mcap` crate, record by record, checking what the writer
/// must do: every message in a chunk compressed with [`COMPRESSION`], after its channel and
/// schema; the summary repeating the data section's schemas and channels; the statistics and
/// chunk indexes agreeing with the chunks; and a second, plain [`MessageStream`] pass (chunk
/// CRCs checked) giving the same messages.
fn parse(b: &[u8]) -> Result<Parsed, String> {
    let err = |what: &'static str| move |e: mcap::McapError| format!("{what}: {e}");
    let mut p = Parsed::default();
    let mut in_summary = false;
    for record in LinearReader::new(b).map_err(err("file"))? {
        match record.map_err(err("record"))? {
            Record::Chunk { header, data } => {
                if in_summary {
                    return Err("a Chunk in the summary".into());
                }
                if header.compression != COMPRESSION {
                    return Err(format!("chunk compressed with {:?}", header.compression));
                }
                p.chunks.push((data.len() as u64, header.uncompressed_size));
                for inner in ChunkReader::new(header, &data).map_err(err("chunk"))? {
                    match inner.map_err(err("record in a chunk"))? {
                        Record::Schema { header, data } => {
                            if header.id == 0 {
                                return Err("schema id 0".into());
                            }
                            serde_json::from_slice::<Value>(&data)
                                .map_err(|e| format!("schema {}: {e}", header.name))?;
                            p.schemas.insert(header.id, (header.name, header.encoding));
                        }
                        Record::Channel(c) => {
                            if c.schema_id != 0 && !p.schemas.contains_key(&c.schema_id) {
                                return Err(format!(
                                    "channel {} refers to undeclared schema {}",
                                    c.topic, c.schema_id
                                ));
                            }
                            p.channels
                                .insert(c.id, (c.schema_id, c.topic, c.message_encoding));
                        }
                        Record::Message { header, data } => {
                            let ch = header.channel_id;
                            if !p.channels.contains_key(&ch) {
                                return Err(format!("message on undeclared channel {ch}"));
                            }
                            let v: Value = serde_json::from_slice(&data)
                                .map_err(|e| format!("message on channel {ch}: JSON: {e}"))?;
                            p.messages.push((
                                ch,
                                header.sequence,
                                header.log_time,
                                header.publish_time,
                                v,
                            ));
                        }
                        other => {
                            return Err(format!("record 0x{:02x} in a chunk", other.opcode()));
                        }
                    }
                }
            }
            Record::Message { .. } => return Err("a Message outside a chunk".into()),
            Record::DataEnd(_) => in_summary = true,
            Record::Schema { header, .. } if in_summary => {
                if p.schemas.get(&header.id) != Some(&(header.name, header.encoding)) {
                    return Err(format!(
                        "summary schema {} differs from the data section's",
                        header.id
                    ));
                }
                p.summary_schemas += 1;
            }
            Record::Channel(c) if in_summary => {
                if p.channels.get(&c.id) != Some(&(c.schema_id, c.topic, c.message_encoding)) {
                    return Err(format!("summary channel {} differs", c.id));
                }
                p.summary_channels += 1;
            }
            Record::Statistics(s) => {
                p.stats_messages = s.message_count;
                p.stats_chunks = s.chunk_count;
                p.stats_times = (s.message_start_time, s.message_end_time);
                p.stats_channel_counts = s.channel_message_counts;
                if usize::from(s.schema_count) != p.schemas.len()
                    || s.channel_count as usize != p.channels.len()
                {
                    return Err("statistics counts differ".into());
                }
            }
            Record::ChunkIndex(c) => {
                let i = p.chunk_indexes;
                if p.chunks.get(i).map(|c| c.1) != Some(c.uncompressed_size) {
                    return Err(format!("chunk index {i} differs from its chunk"));
                }
                p.chunk_indexes += 1;
            }
            Record::Header(_)
            | Record::Footer(_)
            | Record::MessageIndex(_)
            | Record::SummaryOffset(_) => {}
            other => return Err(format!("unexpected record 0x{:02x}", other.opcode())),
        }
    }
    if !in_summary {
        return Err("no DataEnd".into());
    }
    let summary = Summary::read(b)
        .map_err(err("summary"))?
        .ok_or("no summary")?;
    if summary.chunk_indexes.len() != p.chunks.len() {
        return Err("the summary's chunk indexes differ from the chunks".into());
    }
    let streamed = MessageStream::new_with_options(b, ReadOptions::ValidateChunkCrcs.into())
        .map_err(err("message stream"))?
        .map(|m| m.map(|m| (m.channel.id, m.sequence, m.log_time, m.publish_time)))
        .collect::<Result<Vec<_>, _>>()
        .map_err(err("message stream"))?;
    let read: Vec<_> = p.messages.iter().map(|m| (m.0, m.1, m.2, m.3)).collect();
    if streamed != read {
        return Err("the message stream differs from the chunks' messages".into());
    }
    Ok(p)
}

fn file() -> (agv_report::Recording, Vec<u8>) {
    let rec = synthetic::recording(Options::default());
    let (bytes, stats) = write_recording(Vec::new(), &rec, &McapOptions::default()).expect("write");
    assert_eq!(stats.bytes as usize, bytes.len());
    (rec, bytes)
}

fn topic_counts(p: &Parsed) -> BTreeMap<String, usize> {
    let mut m = BTreeMap::new();
    for (ch, ..) in &p.messages {
        *m.entry(p.channels[ch].1.clone()).or_insert(0) += 1;
    }
    m
}

#[test]
fn round_trip_structure_and_content() {
    let (rec, bytes) = file();
    let p = parse(&bytes).unwrap_or_else(|e| panic!("malformed MCAP: {e}"));
    assert_eq!(p.stats_messages as usize, p.messages.len());
    // Chunked and compressed: every chunk smaller than its records, each indexed.
    assert!(!p.chunks.is_empty());
    assert_eq!(p.stats_chunks as usize, p.chunks.len());
    assert_eq!(p.chunk_indexes, p.chunks.len());
    for (compressed, uncompressed) in &p.chunks {
        assert!(compressed < uncompressed, "{compressed} >= {uncompressed}");
    }
    assert_eq!(p.summary_schemas, p.schemas.len());
    assert_eq!(p.summary_channels, p.channels.len());
    let mut per_channel: BTreeMap<u16, u64> = BTreeMap::new();
    for (ch, ..) in &p.messages {
        *per_channel.entry(*ch).or_insert(0) += 1;
    }
    for (ch, n) in &p.stats_channel_counts {
        assert_eq!(
            per_channel.get(ch).copied().unwrap_or(0),
            *n,
            "channel {ch}"
        );
    }
    let lo = p.messages.iter().map(|m| m.2).min().unwrap();
    let hi = p.messages.iter().map(|m| m.2).max().unwrap();
    assert_eq!(p.stats_times, (lo, hi));
    // Log times are the receive order.
    assert!(p.messages.windows(2).all(|w| w[0].2 <= w[1].2));
    for (schema, topic, enc) in p.channels.values() {
        assert_eq!(enc, "json", "{topic}");
        assert_eq!(p.schemas[schema].1, "jsonschema", "{topic}");
    }

    // One plain channel per topic, every sample (grids: the unchanged third one dropped).
    let counts = topic_counts(&p);
    for (topic, n) in rec.counts() {
        let want = if topic == agv_ipc_types::service::OCCUPANCY_GRID {
            2
        } else {
            n
        };
        if topic == "command_receipts" {
            assert_eq!(counts["agv-report/command_latency"], n);
        } else {
            assert_eq!(counts.get(topic).copied().unwrap_or(0), want, "{topic}");
        }
    }
    // Foxglove channels: a pose per truth sample, per estimate, per valid NAV200 fix; a
    // transform per estimate and per scan.
    assert_eq!(counts["/pose/truth"], rec.ground_truth().len());
    assert_eq!(counts["/pose/slam"], rec.pose_estimate().len());
    let valid_nav = rec
        .nav_pose()
        .iter()
        .filter(|n| n.sample.valid == 1)
        .count();
    assert_eq!(counts["/pose/nav200"], valid_nav);
    assert_eq!(
        counts["/tf"],
        rec.pose_estimate().len() + rec.laser_scan().len()
    );
    assert_eq!(counts["/scan"], rec.laser_scan().len());
    assert_eq!(counts["/path"], rec.path().len());
    assert_eq!(counts["/grid"], 2);

    let by_topic = |t: &str| -> Vec<&(u16, u32, u64, u64, Value)> {
        p.messages
            .iter()
            .filter(|m| p.channels[&m.0].1 == t)
            .collect()
    };
    // The plain goal: receive time and stamp, fields as in the struct.
    let goal = by_topic("agv/v1/goal");
    let g = &rec.goal()[1];
    let m = goal[1];
    assert_eq!((m.2, m.3), (g.recv_ns, g.sample.header.stamp_ns));
    assert_eq!(m.4["goal_id"], 8);
    assert_eq!(m.4["header"]["stamp_ns"], g.sample.header.stamp_ns);
    assert!((m.4["theta"].as_f64().unwrap() - synthetic::GOAL.2).abs() < 1e-15);
    // A scan: arrays trimmed to count, f32 in their short form.
    let scan = by_topic("agv/v1/laser_scan")[0];
    assert_eq!(scan.4["ranges"].as_array().unwrap().len(), 541);
    assert_eq!(scan.4["scan_period_s"].as_f64(), Some(0.04));
    assert!(scan.4.get("_reserved").is_none());
    // A path: points trimmed.
    let path = by_topic("agv/v1/path");
    assert_eq!(path[1].4["points"].as_array().unwrap().len(), 6);
    // Grid cells trimmed to width * height.
    let grid = by_topic("agv/v1/occupancy_grid");
    assert_eq!(grid[0].4["cells"].as_array().unwrap().len(), 28 * 20);
    // Foxglove shapes.
    let fscan = by_topic("/scan")[0];
    assert_eq!(fscan.4["frame_id"], "laser");
    assert!(fscan.4["timestamp"]["sec"].is_u64() && fscan.4["timestamp"]["nsec"].is_u64());
    assert_eq!(fscan.4["ranges"].as_array().unwrap().len(), 541);
    let end = fscan.4["end_angle"].as_f64().unwrap();
    assert!((end - 135f64.to_radians()).abs() < 1e-9, "{end}");
    let tf: Vec<_> = by_topic("/tf");
    assert!(
        tf.iter()
            .any(|m| m.4["parent_frame_id"] == "map" && m.4["child_frame_id"] == "base_link")
    );
    let laser = tf
        .iter()
        .find(|m| m.4["child_frame_id"] == "laser")
        .expect("base_link -> laser");
    assert_eq!(laser.4["translation"]["x"].as_f64(), Some(0.35));
    let slam = by_topic("/pose/slam")[5];
    assert_eq!(slam.4["frame_id"], "map");
    let q = &slam.4["pose"]["orientation"];
    let norm = ["x", "y", "z", "w"]
        .iter()
        .map(|k| q[k].as_f64().unwrap().powi(2))
        .sum::<f64>();
    assert!((norm - 1.0).abs() < 1e-12);
    let fgrid = by_topic("/grid")[1];
    assert_eq!(fgrid.4["column_count"], 28);
    assert_eq!(
        fgrid.4["data"].as_str().unwrap().len(),
        (28 * 20usize).div_ceil(3) * 4
    );
    // Schemas of the Foxglove channels carry Foxglove's names.
    let names: Vec<&str> = p.schemas.values().map(|(n, _)| n.as_str()).collect();
    for n in [
        "foxglove.LaserScan",
        "foxglove.PoseInFrame",
        "foxglove.PosesInFrame",
        "foxglove.FrameTransform",
        "foxglove.Grid",
    ] {
        assert!(names.contains(&n), "{n}");
    }
}

#[test]
fn plain_channels_only_and_empty_file_are_valid() {
    let rec = synthetic::recording(Options::default());
    let opts = McapOptions {
        foxglove: false,
        dedupe_grids: false,
        grid_min_interval_s: 0.0,
        ..McapOptions::default()
    };
    let (bytes, _) = write_recording(Vec::new(), &rec, &opts).expect("write");
    let p = parse(&bytes).unwrap_or_else(|e| panic!("{e}"));
    let counts = topic_counts(&p);
    assert_eq!(counts["agv/v1/occupancy_grid"], 3);
    assert!(!counts.contains_key("/tf"));

    let (bytes, stats) = write_recording(
        Vec::new(),
        &agv_report::Recording::new(),
        &McapOptions::default(),
    )
    .expect("write");
    let p = parse(&bytes).unwrap_or_else(|e| panic!("{e}"));
    assert!(p.messages.is_empty());
    // Every channel is declared still (13 plain, the command latency, 9 Foxglove), in a
    // chunk of schemas and channels only.
    assert_eq!(p.channels.len(), 23);
    assert_eq!(stats.channels, 23);
    assert_eq!(stats.messages, 0);
    assert_eq!(stats.bytes as usize, bytes.len());
    assert_eq!(p.stats_times, (0, 0));
}

const PY_READER: &str = r#"
import json, sys
from mcap.reader import make_reader
counts = {}
scan = None
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f, validate_crcs=True)
    for schema, channel, message in reader.iter_messages():
        m = json.loads(message.data)
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
        if channel.topic == "/scan" and scan is None:
            scan = {"schema": schema.name, "encoding": channel.message_encoding,
                    "frame_id": m["frame_id"], "ranges": len(m["ranges"])}
    summary = reader.get_summary()
    stats = summary.statistics
    compression = sorted({c.compression for c in summary.chunk_indexes})
with open(sys.argv[1], "rb") as f:
    # A second, streaming pass (no summary): every record from the start.
    from mcap.stream_reader import StreamReader
    n = sum(1 for r in StreamReader(f, skip_magic=False).records if type(r).__name__ == "Message")
print(json.dumps({"counts": counts, "message_count": stats.message_count, "streamed": n,
                  "channels": len(summary.channels), "schemas": len(summary.schemas),
                  "chunks": stats.chunk_count, "compression": compression, "scan": scan}))
"#;

/// The check of the tests' Python itself: a module that is not there fails the test, naming
/// the interpreter and saying to run tests/setup (no skip).
#[test]
#[should_panic(expected = "run tests/setup")]
fn a_missing_python_module_fails_the_test_saying_run_tests_setup() {
    python::python3(&["agv_no_such_module"]);
}

#[test]
fn python_mcap_reads_it_back() {
    let python = python::python3(&["mcap"]);
    let rec = synthetic::recording(Options::default());
    let dir = std::env::temp_dir().join(format!("agv-report-py-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp dir");
    let path = dir.join("run.mcap");
    let stats = write_recording_file(&path, &rec, &McapOptions::default()).expect("write");
    let out = Command::new(&python)
        .arg("-c")
        .arg(PY_READER)
        .arg(&path)
        .output()
        .expect("run the tests' Python");
    let _ = std::fs::remove_dir_all(&dir);
    assert!(
        out.status.success(),
        "python mcap reader failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).expect("reader output");
    assert_eq!(v["message_count"].as_u64(), Some(stats.messages));
    assert_eq!(v["streamed"].as_u64(), Some(stats.messages));
    assert_eq!(v["channels"].as_u64(), Some(u64::from(stats.channels)));
    assert_eq!(v["schemas"].as_u64(), Some(u64::from(stats.schemas)));
    assert_eq!(
        v["counts"]["agv/v1/pose_estimate"].as_u64(),
        Some(rec.pose_estimate().len() as u64)
    );
    assert_eq!(
        v["counts"]["/scan"].as_u64(),
        Some(rec.laser_scan().len() as u64)
    );
    // Chunked, every chunk zstd; /scan a foxglove.LaserScan in JSON.
    assert_eq!(v["chunks"].as_u64(), Some(u64::from(stats.chunks)));
    assert!(stats.chunks > 0);
    assert_eq!(v["compression"], serde_json::json!([COMPRESSION]));
    assert_eq!(v["scan"]["schema"], "foxglove.LaserScan");
    assert_eq!(v["scan"]["encoding"], "json");
    assert_eq!(v["scan"]["frame_id"], "laser");
    assert_eq!(v["scan"]["ranges"].as_u64(), Some(541));
}

#[test]
fn grids_are_rate_limited_but_the_last_is_kept() {
    let mut rec = agv_report::Recording::new();
    for k in 0..76u32 {
        let t = synthetic::T0 + u64::from(k) * 40_000_000;
        let cells: Vec<(u32, u32)> = (0..=k % 7).map(|c| (c, 0)).collect();
        rec.push_occupancy_grid(t, &synthetic::grid(t, &cells));
    }
    let (bytes, _) = write_recording(Vec::new(), &rec, &McapOptions::default()).expect("write");
    let p = parse(&bytes).unwrap_or_else(|e| panic!("{e}"));
    let times: Vec<u64> = p
        .messages
        .iter()
        .filter(|m| p.channels[&m.0].1 == "agv/v1/occupancy_grid")
        .map(|m| (m.2 - synthetic::T0) / 40_000_000)
        .collect();
    assert_eq!(times, vec![0, 25, 50, 75]);
}

/// Accepts `room` bytes, then fails every write as a full disk would.
struct Full {
    room: usize,
}

impl std::io::Write for Full {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        if self.room == 0 {
            return Err(std::io::Error::new(
                std::io::ErrorKind::StorageFull,
                "no space left (test)",
            ));
        }
        let n = buf.len().min(self.room);
        self.room -= n;
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

#[test]
fn a_failing_output_is_an_error_naming_its_cause() {
    let rec = synthetic::recording(Options::default());
    // At the magic, inside the first chunk, and in the summary.
    let (_, full) = write_recording(Vec::new(), &rec, &McapOptions::default()).expect("write");
    for room in [0, 20_000, full.bytes as usize - 100] {
        let e = write_recording(Full { room }, &rec, &McapOptions::default())
            .err()
            .unwrap_or_else(|| panic!("{room} bytes of room: no error"));
        let text = e.to_string();
        assert!(
            text.contains("write failed") && text.contains("no space left (test)"),
            "{room}: {text}"
        );
    }
    let missing = std::env::temp_dir()
        .join(format!("agv-report-no-dir-{}", std::process::id()))
        .join("run.mcap");
    let e = write_recording_file(&missing, &rec, &McapOptions::default()).unwrap_err();
    assert!(e.to_string().contains("write failed"), "{e}");
}

/// `agv demo --record`: a channel left out is not in the file at all, the rest are whole.
#[test]
fn a_selection_writes_only_its_channels() {
    let rec = synthetic::recording(Options::default());
    let (all_bytes, _) = write_recording(Vec::new(), &rec, &McapOptions::default()).expect("write");
    let all = topic_counts(&parse(&all_bytes).unwrap_or_else(|e| panic!("{e}")));
    let opts = McapOptions {
        topics: "plain,-laser_scan,/scan".parse().expect("selection"),
        ..McapOptions::default()
    };
    let (bytes, stats) = write_recording(Vec::new(), &rec, &opts).expect("write");
    let p = parse(&bytes).unwrap_or_else(|e| panic!("{e}"));
    let topics: std::collections::BTreeSet<&str> =
        p.channels.values().map(|(_, t, _)| t.as_str()).collect();
    assert!(topics.contains("/scan") && topics.contains("agv/v1/pose_estimate"));
    assert!(topics.contains("agv-report/command_latency"));
    assert!(!topics.contains("agv/v1/laser_scan") && !topics.contains("/tf"));
    assert_eq!(stats.channels as usize, topics.len());
    let counts = topic_counts(&p);
    for (t, n) in &counts {
        assert_eq!(all[t], *n, "{t}: every message of a kept channel");
    }
    assert_eq!(counts["/scan"], all["/scan"]);
    assert!(bytes.len() < all_bytes.len());

    // Everything but one group, and the unknown name refused with the list.
    let s: agv_report::mcap::Selection = "-foxglove".parse().expect("selection");
    assert!(s.includes("agv/v1/ground_truth") && !s.includes("/walkers"));
    let e = "plain,scans"
        .parse::<agv_report::mcap::Selection>()
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("`scans`") && e.contains("agv/v1/laser_scan"),
        "{e}"
    );
    assert!(
        "none"
            .parse::<agv_report::mcap::Selection>()
            .expect("none")
            .is_empty()
    );
    assert_eq!(
        "plain,foxglove".parse::<agv_report::mcap::Selection>(),
        Ok(agv_report::mcap::Selection::All)
    );
}
