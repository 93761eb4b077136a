//! `agv replay`: recorded logs through the estimator (`agv-estimator`'s replay), and the
//! converter from the UTIAS MRCLAM dataset to that log format.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use agv_estimator::ekf::PredictError;
use agv_estimator::mrclam::{ConvertOptions, MrclamError, MrclamFile, MrclamFiles};
use agv_estimator::replay::{OdomHold, ReplayError, ReplayParams, RunError, replay_on_map};
use agv_estimator::{MapLandmark, UpdateError, mrclam};
use clap::Subcommand;
use serde_json::{Value, json};

use crate::output::{Failure, Out, finish};

/// The log format, for `agv replay ekf --help` (the estimator's `replay` module is the
/// reference).
const LOG_FORMAT: &str = "\
Log format, one record per line (`#` starts a comment; SI units, radians, REP-103):
  init X Y THETA               initial pose (default 0 0 0)
  odom T V OMEGA               body velocity (m/s, rad/s), held until the next record
  wheels T DPHI_R DPHI_L       wheel angle increments since the previous one (rad)
  obs T RANGE BEARING [ID]     landmark observation from the vehicle centre
  truth T X Y THETA            ground truth, only for the error figures
Consecutive obs lines with the same T are one update; times must not decrease.";

#[derive(Debug, Subcommand)]
pub(crate) enum ReplayCommand {
    /// Run EKF-SLAM over a text log and print one JSON summary: final pose and covariance,
    /// the map, the estimate after every motion record, the filter's counters and, when the
    /// log has `truth` records, the error figures of the estimate and of dead reckoning (the
    /// same motion input with no landmark update).
    ///
    /// Parameters come from the vehicle configuration (vehicle.wheel_radius_m,
    /// vehicle.half_track_m, estimator.kr, kl, sigma_rho_rho, range_sigma_per_m,
    /// sigma_alpha_alpha, gate_chi2, new_landmark_chi2, confirm_sightings,
    /// tentative_timeout_s, max_landmarks, fuse_nav200); the flags override them. The effective parameters are in the summary
    /// (`params`).
    ///
    /// Exit code: 0 on success; 2 for an unreadable or malformed log (the line is named), a
    /// bad configuration or flag value; 1 on other failures (the filter diverged, an output
    /// file cannot be written).
    #[command(after_long_help = LOG_FORMAT)]
    Ekf(Box<EkfArgs>),
    /// Convert one robot of the UTIAS MRCLAM dataset to the log format of `agv replay ekf`.
    ///
    /// Reads Robot1_Odometry.dat, Robot1_Measurement.dat, Robot1_Groundtruth.dat and
    /// Barcodes.dat from DIR (and Landmark_Groundtruth.dat if present, copied into the log as
    /// `# landmark SUBJECT X Y` comments). Writes `init` (the first ground-truth pose), then
    /// `odom`, `obs` and `truth` records in time order, times relative to the first record;
    /// observations carry the landmark's subject number as ID unless --no-ids. Detections of
    /// robots and of unknown barcodes are dropped (counted). Prints one JSON line of counts.
    ///
    /// Exit code: 0 on success; 2 for a missing or malformed input file (file and line are
    /// named); 1 if the output cannot be written.
    #[command(
        after_help = "Example (the estimator's validation on MRCLAM dataset 7, robot 1, an iRobot Create):\n  agv replay mrclam-log --data tests/data/mrclam7 --out /tmp/m.log\n  agv replay ekf --log /tmp/m.log --config services/agv/tests/data/mrclam7-create.toml \\\n      [--landmark-map tests/data/mrclam7/Landmark_Groundtruth.dat]"
    )]
    MrclamLog(MrclamArgs),
}

/// Arguments of `agv replay ekf`.
#[derive(Debug, clap::Args)]
pub(crate) struct EkfArgs {
    /// The log to replay.
    #[arg(long, value_name = "FILE")]
    log: PathBuf,
    /// The vehicle configuration the parameters come from (the default is relative to the
    /// current directory, as for the other processes: run from the repository's root).
    #[arg(
        long,
        value_name = "FILE",
        default_value = "deploy/config/vehicle.toml"
    )]
    config: PathBuf,
    /// Also write the estimate after every motion record, one `T X Y THETA` line each.
    #[arg(long, value_name = "FILE")]
    poses_out: Option<PathBuf>,
    /// Wheel radius r, m (overrides vehicle.wheel_radius_m).
    #[arg(long, value_name = "M", allow_negative_numbers = true)]
    wheel_radius: Option<f64>,
    /// Half track b, centre to each wheel, m (overrides vehicle.half_track_m).
    #[arg(long, value_name = "M", allow_negative_numbers = true)]
    half_track: Option<f64>,
    /// k_r of eq. (18), variance of the right wheel's increment per rad turned, rad
    /// (overrides estimator.kr).
    #[arg(long, value_name = "K", allow_negative_numbers = true)]
    kr: Option<f64>,
    /// k_l of eq. (18), the same for the left wheel (overrides estimator.kl).
    #[arg(long, value_name = "K", allow_negative_numbers = true)]
    kl: Option<f64>,
    /// Standard deviation of a range observation, m; its square replaces
    /// estimator.sigma_rho_rho (a variance).
    #[arg(long, value_name = "M", allow_negative_numbers = true)]
    range_sigma: Option<f64>,
    /// Range-proportional range noise, m of std per m of range: the range variance becomes
    /// sigma_rho_rho + (K range)^2 (overrides estimator.range_sigma_per_m; 0: constant R).
    #[arg(long, value_name = "K", allow_negative_numbers = true)]
    range_sigma_per_m: Option<f64>,
    /// Standard deviation of a bearing observation, rad; its square replaces
    /// estimator.sigma_alpha_alpha (a variance).
    #[arg(long, value_name = "RAD", allow_negative_numbers = true)]
    bearing_sigma: Option<f64>,
    /// Chi-square gate (2 DOF) for associating an observation without identity (overrides
    /// estimator.gate_chi2; must stay <= estimator.new_landmark_chi2).
    #[arg(long, value_name = "CHI2", allow_negative_numbers = true)]
    gate: Option<f64>,
    /// Velocity random walk added to eq. (18): variance of the distance travelled per
    /// second, m^2/s (overrides estimator.velocity_noise_m2_s).
    #[arg(long, value_name = "M2_S", allow_negative_numbers = true)]
    velocity_noise: Option<f64>,
    /// Yaw-rate random walk: variance of the heading change per second, rad^2/s (overrides
    /// estimator.yaw_rate_noise_rad2_s).
    #[arg(long, value_name = "RAD2_S", allow_negative_numbers = true)]
    yaw_rate_noise: Option<f64>,
    /// Confirm a landmark first seen with an identity at once (overrides
    /// estimator.confirm_identified_at_once).
    #[arg(long)]
    confirm_identified: bool,
    /// Reject an observation *with* identity whose squared Mahalanobis distance (2 DOF) to
    /// its landmark exceeds this (an outlier; counted in rejected_outlier); default: trust
    /// identities.
    #[arg(long, value_name = "CHI2", allow_negative_numbers = true)]
    outlier_chi2: Option<f64>,
    /// A landmark map to start from (overrides estimator.map_file): the estimator's map
    /// file (`agv-landmark-map 1`) or MRCLAM's Landmark_Groundtruth.dat layout
    /// (`ID X Y [X_STD Y_STD]`, the ID being the landmark's subject, which is the ID of the
    /// observations `agv replay mrclam-log` writes). With a map the mode is `localize`
    /// unless --mode says otherwise.
    #[arg(long, value_name = "FILE")]
    landmark_map: Option<PathBuf>,
    /// `slam` (map and localise, from the map if one is given) or `localize` (the pose only,
    /// on the fixed map: needs a map); default: `localize` with --landmark-map, else
    /// estimator.mode.
    #[arg(long, value_name = "MODE")]
    mode: Option<Mode>,
    /// Write the final map (its confirmed landmarks) to FILE in the estimator's map format.
    #[arg(long, value_name = "FILE")]
    save_map: Option<PathBuf>,
    /// Which `odom` record's velocity covers the interval between two records: `previous`
    /// (a command, held until the next record; observations are applied at their own time)
    /// or `current` (a measured average since the previous record; observations at the
    /// filter's time).
    #[arg(long, value_name = "HOLD", default_value = "previous")]
    odom_hold: Hold,
}

/// `--odom-hold` of `agv replay ekf`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum Hold {
    /// [`OdomHold::Previous`].
    Previous,
    /// [`OdomHold::Current`].
    Current,
}

/// `--mode` of `agv replay ekf`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum Mode {
    /// EKF-SLAM.
    Slam,
    /// EKF localisation on the fixed map.
    Localize,
}

/// Arguments of `agv replay mrclam-log`.
#[derive(Debug, clap::Args)]
pub(crate) struct MrclamArgs {
    /// The folder holding the dataset's files.
    #[arg(long, value_name = "DIR")]
    data: PathBuf,
    /// Leave the landmark identities out of the `obs` records (the filter must associate).
    #[arg(long)]
    no_ids: bool,
    /// Keep only the first this many seconds of data.
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    max_duration: Option<f64>,
    /// The log to write.
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
}

/// Arguments of `agv replay`: a recording, or one of the subcommands.
#[derive(Debug, clap::Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub(crate) struct ReplayArgs {
    #[command(subcommand)]
    command: Option<ReplayCommand>,
    #[command(flatten)]
    recording: RecordingArgs,
}

/// Arguments of `agv replay RECORDING.mcap`.
#[derive(Debug, clap::Args)]
pub(crate) struct RecordingArgs {
    /// A recording of `agv demo` (`recording.mcap`): its sensor samples (odometry, scans,
    /// NAV200, goal, protective field) go through the real estimator, planner and controller
    /// nodes in simulated time, faster than real time; what they make is written to --out,
    /// and compared with what the live run made (one JSON summary on stdout). The same
    /// recording gives a byte-identical output every time. Exit code: 0 on success, 2 for an
    /// unreadable or malformed recording or configuration, 1 if the output cannot be written.
    #[arg(value_name = "RECORDING.mcap", required = true)]
    recording: Option<PathBuf>,
    /// The vehicle configuration of the nodes (default: the `vehicle.toml` beside the
    /// recording, which `agv demo` writes; else deploy/config/vehicle.toml).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// The new recording (default: `replay.mcap` beside the recording).
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
}

/// Runs `agv replay RECORDING` or one `agv replay` subcommand.
pub(crate) fn run(args: &ReplayArgs) -> ExitCode {
    match &args.command {
        Some(ReplayCommand::Ekf(args)) => finish("agv replay ekf", ekf(args)),
        Some(ReplayCommand::MrclamLog(args)) => finish("agv replay mrclam-log", mrclam_log(args)),
        None => finish("agv replay", recording(&args.recording)),
    }
}

fn recording(args: &RecordingArgs) -> Result<ExitCode, Failure> {
    use crate::replay_recording::{ReplayRecordingError as E, replay_recording};
    let Some(rec) = &args.recording else {
        return Err(Failure::bad_input(
            "no recording given (agv replay RECORDING.mcap)",
        ));
    };
    let beside = |name: &str| rec.parent().unwrap_or(Path::new(".")).join(name);
    let config_path = match &args.config {
        Some(c) => c.clone(),
        None if beside("vehicle.toml").is_file() => beside("vehicle.toml"),
        None => PathBuf::from("deploy/config/vehicle.toml"),
    };
    let config = agv_config::load(&config_path)
        .map_err(|e| Failure::bad_input(format!("configuration error: {e}")))?;
    let out = args.out.clone().unwrap_or_else(|| beside("replay.mcap"));
    let summary = replay_recording(rec, &config, &out).map_err(|e| match e {
        E::Write(..) => Failure::other(e),
        _ => Failure::bad_input(e),
    })?;
    if !summary.inputs_not_recorded.is_empty() {
        eprintln!(
            "agv replay: {}: no message on {} (left out of the recording?): replayed without them",
            rec.display(),
            summary.inputs_not_recorded.join(", ")
        );
    }
    let mut o = Out::stdout();
    o.json(&json!({
        "recording": rec.display().to_string(),
        "config": config_path.display().to_string(),
        "out": out.display().to_string(),
        "summary": summary,
    }))?;
    o.flush()?;
    Ok(ExitCode::SUCCESS)
}

/// A flag's value, checked: finite and > 0 (or >= 0 when `zero_ok`).
fn flag(name: &str, value: Option<f64>, zero_ok: bool) -> Result<Option<f64>, Failure> {
    match value {
        Some(v) if !v.is_finite() || v < 0.0 || (v == 0.0 && !zero_ok) => {
            let want = if zero_ok { ">= 0" } else { "> 0" };
            Err(Failure::bad_input(format!(
                "--{name}: must be finite and {want} (got {v})"
            )))
        }
        other => Ok(other),
    }
}

fn ekf(args: &EkfArgs) -> Result<ExitCode, Failure> {
    let config = agv_config::load(&args.config)
        .map_err(|e| Failure::bad_input(format!("configuration error: {e}")))?;
    // One home for the mapping (what it leaves out: the spike extraction's threshold and
    // range and the scanner offset, which a log of observations made from the vehicle
    // centre does not need).
    let mut p = agv_estimator::params_from_config(&config);
    if let Some(v) = flag("wheel-radius", args.wheel_radius, false)? {
        p.wheel_radius = v;
    }
    if let Some(v) = flag("half-track", args.half_track, false)? {
        p.half_track = v;
    }
    if let Some(v) = flag("kr", args.kr, true)? {
        p.kr = v;
    }
    if let Some(v) = flag("kl", args.kl, true)? {
        p.kl = v;
    }
    if let Some(v) = flag("range-sigma", args.range_sigma, false)? {
        p.sigma_rho_rho = v * v;
    }
    if let Some(v) = flag("range-sigma-per-m", args.range_sigma_per_m, true)? {
        p.range_sigma_per_m = v;
    }
    if let Some(v) = flag("bearing-sigma", args.bearing_sigma, false)? {
        p.sigma_alpha_alpha = v * v;
    }
    if let Some(v) = flag("gate", args.gate, false)? {
        p.gate_chi2 = v;
    }
    if let Some(v) = flag("velocity-noise", args.velocity_noise, true)? {
        p.velocity_noise_m2_s = v;
    }
    if let Some(v) = flag("yaw-rate-noise", args.yaw_rate_noise, true)? {
        p.yaw_rate_noise_rad2_s = v;
    }
    if args.confirm_identified {
        p.confirm_identified_at_once = true;
    }
    if let Some(v) = flag("outlier-chi2", args.outlier_chi2, false)? {
        p.outlier_chi2 = Some(v);
    }
    let map_path = match &args.landmark_map {
        Some(m) => Some(m.clone()),
        None if !config.estimator.map_file.is_empty() => {
            Some(PathBuf::from(&config.estimator.map_file))
        }
        None => None,
    };
    p.localize = match args.mode {
        Some(m) => m == Mode::Localize,
        None if args.landmark_map.is_some() => true,
        None => p.localize,
    };
    let map = match &map_path {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| Failure::bad_input(format!("{}: cannot read: {e}", path.display())))?;
            agv_estimator::parse_map(&text)
                .map_err(|e| Failure::bad_input(format!("{}: {e}", path.display())))?
        }
        None => Vec::new(),
    };
    if p.localize && map_path.is_none() {
        return Err(Failure::bad_input(
            "--mode localize: needs a map (--landmark-map FILE or estimator.map_file)",
        ));
    }
    let params = ReplayParams {
        ekf: p,
        odom_hold: match args.odom_hold {
            Hold::Previous => OdomHold::Previous,
            Hold::Current => OdomHold::Current,
        },
        ..ReplayParams::default()
    };
    // Parameters first, so a bad one is named as such and not as a line of the log.
    p.validate().map_err(|e| {
        Failure::bad_input(format!(
            "parameters (from {} and the flags): {e}",
            args.config.display()
        ))
    })?;

    let log = args.log.display();
    let text = std::fs::read_to_string(&args.log)
        .map_err(|e| Failure::bad_input(format!("{log}: cannot read: {e}")))?;
    let summary = replay_on_map(&text, &params, &map).map_err(|e| match e {
        ReplayError::Parse(e) => Failure::bad_input(format!("{log}: {e}")),
        ReplayError::Run(RunError::Map(e)) => Failure::bad_input(format!(
            "{}: {e}",
            map_path.as_deref().unwrap_or(Path::new("map")).display()
        )),
        ReplayError::Run(RunError::Filter(e)) => Failure::bad_input(format!(
            "parameters or init pose not accepted (from {} and the flags): {e}",
            args.config.display()
        )),
        ReplayError::Run(RunError::Predict { line, error }) => {
            let message = format!("{log}: line {line}: {error}");
            match error {
                PredictError::Diverged => Failure::other(message),
                _ => Failure::bad_input(message),
            }
        }
        ReplayError::Run(RunError::Update { line, error }) => {
            let message = format!("{log}: line {line}: {error}");
            match error {
                UpdateError::Diverged => Failure::other(message),
                _ => Failure::bad_input(message),
            }
        }
    })?;

    if let Some(path) = &args.poses_out {
        let mut text = String::with_capacity(summary.poses.len() * 48);
        for p in &summary.poses {
            let _ = writeln!(text, "{} {} {} {}", p.t, p.x, p.y, p.theta);
        }
        std::fs::write(path, text)
            .map_err(|e| Failure::other(format!("{}: cannot write: {e}", path.display())))?;
    }

    if let Some(path) = &args.save_map {
        let landmarks: Vec<MapLandmark> = summary
            .landmarks
            .iter()
            .filter(|l| l.confirmed)
            .map(|l| MapLandmark {
                tag: l.tag,
                x: l.x,
                y: l.y,
                covariance: l.covariance,
            })
            .collect();
        let text = agv_estimator::write_map(
            &landmarks,
            &format!("landmark map of agv replay ekf --log {log}"),
        );
        std::fs::write(path, text)
            .map_err(|e| Failure::other(format!("{}: cannot write: {e}", path.display())))?;
    }

    let mut out = serde_json::Map::new();
    out.insert("log".into(), args.log.display().to_string().into());
    out.insert(
        "mode".into(),
        if p.localize { "localize" } else { "slam" }.into(),
    );
    out.insert(
        "landmark_map".into(),
        map_path.as_ref().map(|m| m.display().to_string()).into(),
    );
    out.insert("map_landmarks".into(), map.len().into());
    out.insert("config".into(), args.config.display().to_string().into());
    out.insert("params".into(), to_value(&params)?);
    if let Some(m) = &summary.ekf_error {
        out.insert("ate_rmse_m".into(), json!(m.ate_rmse_m));
        out.insert("ate_max_m".into(), json!(m.ate_max_m));
        out.insert("heading_rmse_deg".into(), json!(m.heading_rmse_deg));
        out.insert("ate_aligned_rmse_m".into(), json!(m.ate_aligned_rmse_m));
    }
    if let Some(m) = &summary.dead_reckoning_error {
        out.insert("dead_reckoning_ate_rmse_m".into(), json!(m.ate_rmse_m));
    }
    match to_value(&summary)? {
        Value::Object(fields) => out.extend(fields),
        other => {
            out.insert("summary".into(), other);
        }
    }
    let mut stdout = Out::stdout();
    stdout.json(&Value::Object(out))?;
    stdout.flush()?;
    Ok(ExitCode::SUCCESS)
}

fn to_value(v: &impl serde::Serialize) -> Result<Value, Failure> {
    serde_json::to_value(v).map_err(|e| Failure::other(format!("cannot build the summary: {e}")))
}

const ODOMETRY: &str = "Robot1_Odometry.dat";
const MEASUREMENT: &str = "Robot1_Measurement.dat";
const GROUNDTRUTH: &str = "Robot1_Groundtruth.dat";
const BARCODES: &str = "Barcodes.dat";
const LANDMARKS: &str = "Landmark_Groundtruth.dat";

fn mrclam_log(args: &MrclamArgs) -> Result<ExitCode, Failure> {
    let dir = &args.data;
    let read = |name: &str| {
        let path = dir.join(name);
        std::fs::read_to_string(&path)
            .map_err(|e| Failure::bad_input(format!("{}: cannot read: {e}", path.display())))
    };
    let max_duration_s = flag("max-duration", args.max_duration, false)?;
    let (odometry, measurement, groundtruth, barcodes) = (
        read(ODOMETRY)?,
        read(MEASUREMENT)?,
        read(GROUNDTRUTH)?,
        read(BARCODES)?,
    );
    let landmarks_path = dir.join(LANDMARKS);
    let landmarks = if landmarks_path.exists() {
        let text = read(LANDMARKS)?;
        Some(mrclam::parse_landmarks(&text).map_err(|e| mrclam_failure(dir, &e))?)
    } else {
        None
    };
    let files = MrclamFiles {
        odometry: &odometry,
        measurement: &measurement,
        groundtruth: &groundtruth,
        barcodes: &barcodes,
    };
    let options = ConvertOptions {
        identities: !args.no_ids,
        max_duration_s,
    };
    let converted = mrclam::to_log(&files, &options).map_err(|e| mrclam_failure(dir, &e))?;

    let mut text = String::with_capacity(converted.log.len() + 2048);
    if let Some(landmarks) = &landmarks {
        let _ = writeln!(
            text,
            "# landmark ground truth ({LANDMARKS}): landmark SUBJECT X Y"
        );
        for (subject, x, y) in landmarks {
            let _ = writeln!(text, "# landmark {subject} {x} {y}");
        }
    }
    text.push_str(&converted.log);
    std::fs::write(&args.out, text)
        .map_err(|e| Failure::other(format!("{}: cannot write: {e}", args.out.display())))?;

    let mut out = Out::stdout();
    out.json(&json!({
        "out": args.out.display().to_string(),
        "identities": !args.no_ids,
        "t0": converted.t0,
        "odometry": converted.odometry,
        "observations": converted.observations,
        "truth": converted.truth,
        "robot_detections_dropped": converted.robot_detections,
        "unknown_barcodes_dropped": converted.unknown_barcodes,
        "landmarks": landmarks.as_ref().map(Vec::len),
    }))?;
    out.flush()?;
    Ok(ExitCode::SUCCESS)
}

/// The converter's error with the path of the file it is about.
fn mrclam_failure(dir: &Path, e: &MrclamError) -> Failure {
    let file = match e {
        MrclamError::MissingColumn { file, .. } | MrclamError::BadNumber { file, .. } => *file,
        MrclamError::NoGroundTruth => MrclamFile::Groundtruth,
    };
    let name = match file {
        MrclamFile::Odometry => ODOMETRY,
        MrclamFile::Measurement => MEASUREMENT,
        MrclamFile::Groundtruth => GROUNDTRUTH,
        MrclamFile::Barcodes => BARCODES,
        MrclamFile::Landmarks => LANDMARKS,
    };
    Failure::bad_input(format!("{}: {e}", dir.join(name).display()))
}
