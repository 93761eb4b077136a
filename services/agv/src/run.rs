//! `agv run` and `agv status`: the process set of a launch profile.
//!
//! `agv status` prints the launcher's status file and, from the bus, the protective field's
//! last state (can-driver's `SafetyField`): clear / warning / protective stop, why, the
//! closest beam, the counters.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use agv_ipc::Bus;
use agv_ipc::clock::monotonic_ns;
use agv_ipc_types::{FieldReason, FieldShape, FieldState, SafetyField};

use clap::Args;

use crate::output::{EXIT_BAD_INPUT, EXIT_FAILURE};

/// `agv run`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// The profile: `deploy/profiles/NAME.toml` (`sim`, `vehicle`), or a path to a file.
    #[arg(long)]
    profile: String,
    /// Where the profiles are.
    #[arg(long, default_value = "deploy/profiles")]
    profiles_dir: PathBuf,
    /// The world of the simulator (`{world}` in the profile).
    #[arg(long, default_value = "services/world/worlds/paper-hall.toml")]
    world: PathBuf,
    /// Override the profile's vehicle configuration (`{config}`).
    #[arg(long)]
    config: Option<PathBuf>,
    /// More `{KEY}` values for the profile, `KEY=VALUE`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// The MQTT broker of the fleet adapter, `HOST:PORT` (overrides the configuration's
    /// `fleet.broker`; the same as `--set broker=HOST:PORT`).
    #[arg(long, value_name = "HOST:PORT")]
    broker: Option<String>,
    /// IPC domain of the process set (default: the default domain, or AGV_IPC_DOMAIN).
    #[arg(long, env = "AGV_IPC_DOMAIN")]
    domain: Option<String>,
    /// Only check the profile and print what would start.
    #[arg(long)]
    check: bool,
}

/// `agv status`.
#[derive(Debug, Args)]
pub struct StatusArgs {
    /// IPC domain of the process set (default: the default domain, or AGV_IPC_DOMAIN).
    #[arg(long, env = "AGV_IPC_DOMAIN")]
    domain: Option<String>,
    /// Print the status file's JSON.
    #[arg(long)]
    json: bool,
}

/// Runs `agv run`.
pub fn run(args: &RunArgs) -> ExitCode {
    if let Some(b) = &args.broker
        && !agv_config::host_port(b)
    {
        eprintln!("agv run: --broker {b:?}: expected HOST:PORT (e.g. 127.0.0.1:1883)");
        return ExitCode::from(EXIT_BAD_INPUT);
    }
    let path = if args.profile.contains('/') || args.profile.ends_with(".toml") {
        PathBuf::from(&args.profile)
    } else {
        args.profiles_dir.join(format!("{}.toml", args.profile))
    };
    let profile = match agv_launcher::Profile::load(&path) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("agv run: {e}");
            return ExitCode::from(EXIT_BAD_INPUT);
        }
    };
    let mut vars = BTreeMap::new();
    vars.insert("world".to_string(), args.world.display().to_string());
    if let Some(c) = &args.config {
        vars.insert("config".to_string(), c.display().to_string());
    }
    for kv in &args.set {
        let Some((k, v)) = kv.split_once('=') else {
            eprintln!("agv run: --set {kv:?}: expected KEY=VALUE");
            return ExitCode::from(EXIT_BAD_INPUT);
        };
        vars.insert(k.to_string(), v.to_string());
    }
    if let Some(b) = &args.broker {
        vars.insert("broker".to_string(), b.clone());
    }
    let config = vars
        .get("config")
        .cloned()
        .unwrap_or(profile.config.clone());
    if let Err(e) = agv_config::load(std::path::Path::new(&config)) {
        eprintln!("agv run: configuration error: {e}");
        return ExitCode::from(EXIT_BAD_INPUT);
    }
    if args.check {
        println!(
            "profile {} ({}), configuration {config}:",
            profile.name,
            path.display()
        );
        for p in &profile.process {
            println!(
                "  {:<14} {} {}",
                p.name,
                agv_launcher::resolve_binary(&p.command).display(),
                p.args.join(" ")
            );
        }
        return ExitCode::SUCCESS;
    }
    match agv_launcher::supervise::run(&profile, vars, args.domain.as_deref()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("agv run: {e}");
            ExitCode::from(EXIT_FAILURE)
        }
    }
}

/// The protective field's last state on the bus of `domain` (the topic keeps it for a late
/// subscriber), waiting at most `wait`; `None` when nobody published one.
fn field_state(domain: Option<&str>, wait: Duration) -> Option<SafetyField> {
    let bus = Bus::open_in("agv-status", domain).ok()?;
    let sub = bus.polling_subscriber::<SafetyField>().ok()?;
    let deadline = Instant::now() + wait;
    loop {
        if let Ok(Some(f)) = sub.latest() {
            return Some(*f);
        }
        if Instant::now() >= deadline {
            return None;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// The protective field's state as `agv status` prints it (one line, then the counters);
/// `now_ns` on the samples' clock.
pub fn format_field(f: &SafetyField, now_ns: u64) -> String {
    let state = match f.state() {
        Some(FieldState::Clear) => "clear".to_string(),
        Some(FieldState::Warning) => {
            format!("WARNING (speed limited to {:.2} m/s)", f.speed_limit_m_s)
        }
        Some(FieldState::ProtectiveStop) => "PROTECTIVE STOP (target 0 to the drives)".to_string(),
        None => format!("unknown state code {} (treated as a stop)", f.state),
    };
    let reason = match f.reason() {
        Some(FieldReason::Clear) => "nothing in the fields",
        Some(FieldReason::BeamInProtectiveField) => "a beam in the protective field",
        Some(FieldReason::BeamInWarningField) => "a beam in the warning field",
        Some(FieldReason::ScanStale) => "the last scan is too old",
        Some(FieldReason::NoScanYet) => "no scan yet",
        Some(FieldReason::Releasing) => "clear again, waiting for the release time",
        None => "unknown reason code",
    };
    let shape = match f.shape() {
        Some(FieldShape::TurnOnSpot) => ", turning on the spot",
        _ => "",
    };
    let beam = if f.closest_beam == u32::MAX {
        "no echo in the last scan".to_string()
    } else {
        format!(
            "closest beam {} at {:.3} m, {:.1} deg (x {:.3}, y {:.3} m in the vehicle frame)",
            f.closest_beam,
            f.closest_range_m,
            f.closest_angle_rad.to_degrees(),
            f.closest_x_m,
            f.closest_y_m
        )
    };
    let age = |ns: u64| {
        if ns == 0 {
            "-".to_string()
        } else {
            format!("{:.2} s", now_ns.saturating_sub(ns) as f64 / 1e9)
        }
    };
    format!(
        "protective field: {state}: {reason}{shape}\n  {beam}\n  field {:.3} m beyond the \
         footprint (warning {:.3} m) sized for {:.2} m/s\n  {} protective stops, {} warning \
         slowdowns, held {:.1} s in all; judged scan {} old, state {} old\n",
        f.protective_length_m,
        f.warning_length_m,
        f.sized_speed_m_s,
        f.protective_stops,
        f.warning_slowdowns,
        f.held_s,
        // Before the first scan the publisher set origin_ns to its own stamp.
        if f.scan_age_s < 0.0 {
            "-".to_string()
        } else {
            age(f.header.origin_ns)
        },
        age(f.header.stamp_ns),
    )
}

fn field_json(f: &SafetyField) -> serde_json::Value {
    let name = |s: Option<String>| s.map_or(serde_json::Value::Null, serde_json::Value::String);
    serde_json::json!({
        "state": name(f.state().map(|s| format!("{s:?}"))),
        "reason": name(f.reason().map(|r| format!("{r:?}"))),
        "shape": name(f.shape().map(|s| format!("{s:?}"))),
        "closest_beam": (f.closest_beam != u32::MAX).then_some(f.closest_beam),
        "closest_range_m": f.closest_range_m,
        "closest_angle_rad": f.closest_angle_rad,
        "closest_x_m": f.closest_x_m,
        "closest_y_m": f.closest_y_m,
        "speed_limit_m_s": f.speed_limit_m_s,
        "protective_length_m": f.protective_length_m,
        "warning_length_m": f.warning_length_m,
        "sized_speed_m_s": f.sized_speed_m_s,
        "protective_stops": f.protective_stops,
        "warning_slowdowns": f.warning_slowdowns,
        "held_s": f.held_s,
        "scan_origin_ns": f.header.origin_ns,
        "stamp_ns": f.header.stamp_ns,
    })
}

/// Runs `agv status`.
pub fn status(args: &StatusArgs) -> ExitCode {
    let domain = args.domain.as_deref();
    match agv_launcher::supervise::read_status(domain) {
        Ok(s) if args.json => {
            let field = field_state(domain, Duration::from_millis(300));
            let j = serde_json::to_value(&s).map(|mut v| {
                if let Some(o) = v.as_object_mut() {
                    o.insert(
                        "safety_field".into(),
                        field.as_ref().map_or(serde_json::Value::Null, field_json),
                    );
                }
                v
            });
            match j.and_then(|v| serde_json::to_string_pretty(&v)) {
                Ok(j) => {
                    println!("{j}");
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("agv status: {e}");
                    ExitCode::from(EXIT_FAILURE)
                }
            }
        }
        Ok(s) => {
            print!("{}", agv_launcher::supervise::format_status(&s));
            match field_state(domain, Duration::from_millis(300)) {
                Some(f) => print!("{}", format_field(&f, monotonic_ns())),
                None => println!("protective field: no state on the bus (can-driver not running?)"),
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("agv status: {e}");
            // Processes started otherwise (systemd units) still publish the field's state.
            if !args.json
                && let Some(f) = field_state(domain, Duration::from_millis(300))
            {
                print!("{}", format_field(&f, monotonic_ns()));
            }
            ExitCode::from(EXIT_FAILURE)
        }
    }
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn the_field_line_says_state_reason_beam_and_counters() {
        let mut f = SafetyField {
            state: FieldState::ProtectiveStop.code(),
            reason: FieldReason::BeamInProtectiveField.code(),
            closest_beam: 270,
            closest_range_m: 0.33,
            closest_x_m: 0.68,
            protective_length_m: 0.22,
            protective_stops: 3,
            warning_slowdowns: 1,
            held_s: 2.5,
            ..SafetyField::default()
        };
        f.header.stamp_ns = 1_000_000_000;
        let text = format_field(&f, 1_500_000_000);
        for part in [
            "PROTECTIVE STOP",
            "a beam in the protective field",
            "closest beam 270 at 0.330 m",
            "x 0.680",
            "0.220 m beyond",
            "3 protective stops, 1 warning slowdowns, held 2.5 s",
            "state 0.50 s old",
        ] {
            assert!(text.contains(part), "{part:?} not in {text}");
        }
        f.closest_beam = u32::MAX;
        f.state = 9;
        let text = format_field(&f, 0);
        assert!(
            text.contains("no echo") && text.contains("unknown state code 9"),
            "{text}"
        );
        let j = field_json(&f);
        assert_eq!(j["closest_beam"], serde_json::Value::Null);
        assert_eq!(j["protective_stops"], 3);
    }
}
