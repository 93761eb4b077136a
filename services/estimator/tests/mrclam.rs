//! Validation on real data: UTIAS MRCLAM dataset 7, robot 1 (iRobot Create, commanded
//! velocities at ~70 Hz, camera range-bearing to 15 barcoded landmarks, Vicon ground truth),
//! converted at test time to the replay log format and run through the replay, with and
//! without landmark identities. The whole run (about 15 minutes of data) takes a few seconds
//! in a debug build, so it is not shortened.
//!
//! Data: `tests/data/mrclam7/` of the repository (its README gives the source, licence and
//! format). A missing or unreadable file fails the test.
//!
//! Parameters (why):
//! - r = 0.036 m, b = 0.13 m: the Create's wheel radius and half track. The dataset has body
//!   velocities, so r and b only shape the wheel-space noise model of eq. (18).
//! - k_r = k_l = 0.12 rad: the odometry is commanded velocity. 2 s windows of commanded vs
//!   Vicon rotation give k ~ 0.014, but with it the filter is overconfident (an outlier gate
//!   then loses track); on this run 0.12 gives the lowest error (aligned ATE with ids 0.294
//!   -> 0.222 m), flat from 0.08 to 0.18 (`services/agv/tests/data/mrclam7-create.toml`).
//! - Gate gamma = 20 (chi-square, 2 DOF) instead of 9.21: the heavy-tailed range errors put
//!   true matches beyond the 99 % gate; without ids aligned ATE 1.23 -> 0.24 m.
//! - R = diag(0.15^2 m^2, 0.05^2 rad^2): the camera's range errors against the truth have a
//!   std of 0.125 m with heavy tails (99th percentile 0.44 m), bearing std 0.027 rad (99th
//!   percentile 0.073 rad).
//! - Everything else is the default: new landmark at 25, confirmation after 3
//!   sightings, 2 s timeout for tentative landmarks, P0 = 0 (init from the first truth pose).

use std::path::PathBuf;

use agv_estimator::mrclam::{ConvertOptions, MrclamFiles, parse_landmarks, to_log};
use agv_estimator::replay::{ErrorMetrics, ReplayParams, ReplaySummary, replay};
use agv_estimator::{EkfParams, EkfStatus};

/// The dataset's one home in the repository.
fn data_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/mrclam7")
}

/// The noise model measured from the data, for localisation on the surveyed map
/// (`services/agv/tests/data/mrclam7-create-localize.toml`, which says why): a range std of
/// 0.03 m + 0.05 m per m of range and a bearing std of 0.027 rad (the camera's, against
/// Vicon), and a velocity and yaw-rate random walk added to eq. (18)'s wheel noise (the
/// commanded velocities are wrong also where the wheels hardly turn).
fn localize_params() -> ReplayParams {
    let mut p = params();
    p.ekf.velocity_noise_m2_s = 4e-4;
    p.ekf.yaw_rate_noise_rad2_s = 9e-4;
    p.ekf.sigma_rho_rho = 0.03 * 0.03;
    p.ekf.range_sigma_per_m = 0.05;
    p.ekf.sigma_alpha_alpha = 0.027 * 0.027;
    p.ekf.localize = true;
    p
}

/// The parameters used for this robot (see the module documentation).
fn params() -> ReplayParams {
    ReplayParams {
        ekf: EkfParams {
            wheel_radius: 0.036,
            half_track: 0.13,
            kr: 0.12,
            kl: 0.12,
            gate_chi2: 20.0,
            sigma_rho_rho: 0.15 * 0.15,
            sigma_alpha_alpha: 0.05 * 0.05,
            ..EkfParams::default()
        },
        ..ReplayParams::default()
    }
}

fn line(name: &str, m: &ErrorMetrics) -> String {
    format!(
        "{name:<28} ATE RMSE {:6.3} m  max {:6.3} m  heading RMSE {:6.2} deg  final {:6.3} m  aligned RMSE {:6.3} m  ({} poses)",
        m.ate_rmse_m,
        m.ate_max_m,
        m.heading_rmse_deg,
        m.final_error_m,
        m.ate_aligned_rmse_m,
        m.evaluated
    )
}

fn finite(m: &ErrorMetrics) -> bool {
    [
        m.ate_rmse_m,
        m.ate_max_m,
        m.heading_rmse_deg,
        m.final_error_m,
        m.ate_aligned_rmse_m,
    ]
    .iter()
    .all(|v| v.is_finite())
        && m.evaluated > 0
}

#[test]
fn mrclam7_robot1_with_and_without_identities() {
    let dir = data_dir();
    let read = |name: &str| {
        let path = dir.join(name);
        std::fs::read_to_string(&path)
            .unwrap_or_else(|e| panic!("MRCLAM data: cannot read {}: {e}", path.display()))
    };
    let odometry = read("Robot1_Odometry.dat");
    let measurement = read("Robot1_Measurement.dat");
    let groundtruth = read("Robot1_Groundtruth.dat");
    let barcodes = read("Barcodes.dat");
    let landmarks = read("Landmark_Groundtruth.dat");
    let files = MrclamFiles {
        odometry: &odometry,
        measurement: &measurement,
        groundtruth: &groundtruth,
        barcodes: &barcodes,
    };
    let truth_map = parse_landmarks(&landmarks).expect("landmark ground truth parses");
    assert_eq!(truth_map.len(), 15);
    let params = params();
    println!("MRCLAM dataset 7, robot 1; parameters: {:?}", params.ekf);
    let mut results: Vec<(bool, ReplaySummary)> = Vec::new();
    for identities in [true, false] {
        let converted = to_log(
            &files,
            &ConvertOptions {
                identities,
                max_duration_s: None,
            },
        )
        .expect("converts");
        let started = std::time::Instant::now();
        let s = replay(&converted.log, &params).expect("replays");
        let elapsed = started.elapsed();
        let ekf = s.ekf_error.expect("truth present");
        let dr = s.dead_reckoning_error.expect("truth present");
        let label = if identities {
            "with identities"
        } else {
            "without identities"
        };
        println!(
            "--- {label}: {} odom, {} observations ({} robot detections, {} unknown barcodes dropped), {:.0} s of data, replayed in {elapsed:.2?}",
            converted.odometry,
            converted.observations,
            converted.robot_detections,
            converted.unknown_barcodes,
            s.final_pose.t
        );
        println!("{}", line("EKF-SLAM", &ekf));
        println!("{}", line("dead reckoning (same input)", &dr));
        let c = &s.counts;
        let o = &c.observations;
        println!(
            "counts: predictions {} updates {} associated {} new {} ambiguous {} rejected {} (invalid {} outlier {} duplicate {} cap {} overflow {} degenerate {}) confirmed {} pruned {}; final status {:?}",
            c.predictions,
            c.updates,
            o.associated,
            o.new_landmarks,
            o.ambiguous,
            o.rejected,
            o.rejected_invalid,
            o.rejected_outlier,
            o.rejected_duplicate,
            o.rejected_cap,
            o.rejected_overflow,
            o.rejected_degenerate,
            o.confirmed,
            o.pruned,
            s.status
        );
        // Map error: each landmark against its subject (with identities) or the nearest one.
        let mut errors: Vec<(u32, f64)> = s
            .landmarks
            .iter()
            .map(|l| {
                let near = truth_map
                    .iter()
                    .filter(|(subject, _, _)| l.tag.is_none_or(|t| t == *subject))
                    .map(|&(subject, x, y)| (subject, (l.x - x).hypot(l.y - y)))
                    .min_by(|a, b| a.1.total_cmp(&b.1));
                near.expect("a landmark matches")
            })
            .collect();
        errors.sort_by_key(|e| e.0);
        println!(
            "map: {} landmarks ({} confirmed); error to {} truth (subject: m): {}",
            s.landmarks.len(),
            s.landmarks.iter().filter(|l| l.confirmed).count(),
            if identities { "their" } else { "the nearest" },
            errors
                .iter()
                .map(|(s, e)| format!("{s}:{e:.2}"))
                .collect::<Vec<_>>()
                .join(" ")
        );
        let json = serde_json::to_string(&s).expect("serialises");
        let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!(
            "mrclam7-robot1-{}.json",
            if identities { "ids" } else { "noids" }
        ));
        if std::fs::write(&out, json).is_ok() {
            println!("summary: {}", out.display());
        }

        // What must hold.
        assert!(finite(&ekf) && finite(&dr), "{ekf:?} {dr:?}");
        assert_ne!(s.status, EkfStatus::Diverged);
        assert_eq!(o.received as usize, converted.observations);
        assert_eq!(
            o.associated + o.new_landmarks + o.ambiguous + o.rejected,
            o.received,
            "every observation is accounted for"
        );
        assert_eq!(s.poses.len(), converted.odometry);
        if identities {
            assert!(
                ekf.ate_rmse_m <= 0.5 * dr.ate_rmse_m,
                "with identities the EKF must at least halve dead reckoning's error: {} vs {}",
                ekf.ate_rmse_m,
                dr.ate_rmse_m
            );
            let mut tags: Vec<u32> = s.landmarks.iter().filter_map(|l| l.tag).collect();
            tags.sort_unstable();
            assert_eq!(
                tags,
                (6..=20).collect::<Vec<_>>(),
                "one landmark per subject"
            );
            assert_eq!(o.ambiguous, 0);
        }
        results.push((identities, s));
    }
    // Same input, same dead reckoning.
    assert_eq!(
        results[0].1.dead_reckoning_final_pose,
        results[1].1.dead_reckoning_final_pose
    );
}

/// Localisation on the surveyed map (`Landmark_Groundtruth.dat`, subjects as tags, their
/// survey standard deviations as covariances) against SLAM on the same log, with
/// identities: on a known map the frame is fixed by the map, so the *raw* error (no
/// alignment) must beat SLAM's, whose frame rests on the first landmarks it saw; and the
/// state must not grow (every observation associated with one of the 15 landmarks).
#[test]
fn mrclam7_robot1_localisation_on_the_known_map_beats_slam() {
    let dir = data_dir();
    let read = |name: &str| {
        let path = dir.join(name);
        std::fs::read_to_string(&path)
            .unwrap_or_else(|e| panic!("MRCLAM data: cannot read {}: {e}", path.display()))
    };
    let (odometry, measurement, groundtruth, barcodes) = (
        read("Robot1_Odometry.dat"),
        read("Robot1_Measurement.dat"),
        read("Robot1_Groundtruth.dat"),
        read("Barcodes.dat"),
    );
    let map = agv_estimator::parse_map(&read("Landmark_Groundtruth.dat")).expect("map parses");
    assert_eq!(map.len(), 15);
    let converted = to_log(
        &MrclamFiles {
            odometry: &odometry,
            measurement: &measurement,
            groundtruth: &groundtruth,
            barcodes: &barcodes,
        },
        &ConvertOptions {
            identities: true,
            max_duration_s: None,
        },
    )
    .expect("converts");
    let slam = replay(&converted.log, &params()).expect("replays");
    let mut localize = params();
    localize.ekf.localize = true;
    let loc =
        agv_estimator::replay::replay_on_map(&converted.log, &localize, &map).expect("replays");
    let (s, l) = (
        slam.ekf_error.expect("truth"),
        loc.ekf_error.expect("truth"),
    );
    println!("{}", line("EKF-SLAM", &s));
    println!("{}", line("localisation on the map", &l));
    assert!(finite(&l));
    assert_ne!(loc.status, EkfStatus::Diverged);
    assert!(
        l.ate_rmse_m < s.ate_rmse_m,
        "raw ATE: localisation {} m must beat SLAM {} m",
        l.ate_rmse_m,
        s.ate_rmse_m
    );
    let o = &loc.counts.observations;
    assert_eq!(loc.landmarks.len(), 15, "the map does not grow");
    assert_eq!((o.new_landmarks, o.rejected_unmapped), (0, 0));
    assert_eq!(o.associated, o.received);
    // The map is fixed: every landmark where the survey put it.
    for (lm, m) in loc.landmarks.iter().zip(&map) {
        assert_eq!((lm.tag, lm.x, lm.y), (m.tag, m.x, m.y));
    }
    // The data's noise model (range-proportional range noise, the camera's bearing std, a
    // random walk on the commanded velocities) localises better than SLAM's.
    let measured = agv_estimator::replay::replay_on_map(&converted.log, &localize_params(), &map)
        .expect("replays");
    let m = measured.ekf_error.expect("truth");
    println!("{}", line("localisation, data's noise", &m));
    assert!(finite(&m));
    assert_eq!(measured.counts.observations.associated, o.received);
    assert!(
        m.ate_rmse_m < l.ate_rmse_m,
        "raw ATE: localisation with the measured noise model {} m must beat {} m",
        m.ate_rmse_m,
        l.ate_rmse_m
    );
}
