//! No panic on an empty or a nonsensical recording; missing figures are null with a note.

use agv_ipc_types::*;

use agv_ipc_types::rig::GroundTruth;
use agv_report::mcap::{McapOptions, write_recording};
use agv_report::report::LatencySource;
use agv_report::{Recording, Report, ReportParams, TopicSample, write_plots};

use crate::synthetic;

#[test]
fn empty_recording_gives_nulls_and_notes() {
    let world = synthetic::world();
    let rec = Recording::new();
    assert!(rec.is_empty() && rec.time_span_ns().is_none());
    let r = Report::compute(&rec, &world, &ReportParams::default());
    assert!(!r.goal_reached);
    assert_eq!(r.goal_error_m, None);
    assert_eq!(r.goal_heading_error_deg, None);
    assert_eq!(r.duration_s, None);
    assert_eq!(r.replans, 0);
    assert!(!r.unknown_obstacle_detected);
    assert_eq!(r.min_clearance_m, None);
    assert_eq!(r.positioning.slam.samples, 0);
    assert_eq!(r.positioning.encoder.x_rms_m, None);
    assert_eq!(r.tracking.e1_rms_m, None);
    assert_eq!(r.latency_us.p50, None);
    assert_eq!(r.latency_source, LatencySource::None);
    assert!(!r.notes.is_empty());
    let v: serde_json::Value = serde_json::from_str(&r.to_json_pretty()).expect("json");
    assert!(v["goal_error_m"].is_null());
    assert!(v["positioning"]["slam"]["x_rms_m"].is_null());
    assert_eq!(v["positioning"]["slam"]["samples"], 0);
    assert!(v["latency_us"]["p99"].is_null());
    assert!(v["notes"].as_array().is_some_and(|n| !n.is_empty()));
    let text = r.summary_text();
    assert!(text.contains("none recorded"), "{text}");
    let dir = std::env::temp_dir().join(format!("agv-report-empty-{}", std::process::id()));
    write_plots(&dir, &rec, &world, &r).expect("plots");
    for f in ["map.svg", "tracking.svg", "positioning.svg"] {
        let s = std::fs::read_to_string(dir.join(f)).expect(f);
        assert!(
            s.starts_with("<svg") && s.trim_end().ends_with("</svg>"),
            "{f}"
        );
        assert!(!s.contains("NaN") && !s.contains("inf"), "{f}");
    }
    let _ = std::fs::remove_dir_all(&dir);
    write_recording(Vec::new(), &rec, &McapOptions::default()).expect("mcap");
}

#[test]
fn nonsense_does_not_panic() {
    let world = synthetic::world();
    let mut rec = Recording::with_scan_stride(3);
    let nan = f64::NAN;
    for i in 0..20u64 {
        let t = if i % 3 == 0 { u64::MAX - i } else { i * 7 };
        rec.push(
            t,
            TopicSample::GroundTruth(&GroundTruth {
                header: Header {
                    seq: i,
                    stamp_ns: t,
                    origin_ns: 0,
                },
                x: if i == 4 { nan } else { i as f64 },
                y: f64::INFINITY,
                theta: 1e300,
                collision: (i == 5) as u8,
                ..GroundTruth::default()
            }),
        );
        let mut odo = WheelOdometry::default();
        odo.header.origin_ns = t / 2;
        odo.wheels[RIGHT].position_rad = if i == 3 { nan } else { 1e308 * i as f64 };
        rec.push_wheel_odometry(t, &odo);
        rec.push_pose_estimate(
            t,
            &PoseEstimate {
                header: Header {
                    seq: i,
                    stamp_ns: 0,
                    origin_ns: u64::MAX,
                },
                x: nan,
                status: 200,
                ..PoseEstimate::default()
            },
        );
        rec.push_nav_pose(
            t,
            &NavPose {
                valid: 1,
                x: f64::NEG_INFINITY,
                ..NavPose::default()
            },
        );
        let mut scan = Box::<LaserScan>::default();
        scan.count = u32::MAX;
        scan.ranges[0] = f32::NAN;
        scan.angle_step_rad = nan;
        rec.push_laser_scan(t, &scan);
        let mut map = Box::<LandmarkMap>::default();
        map.count = u32::MAX;
        map.landmarks[0].x = nan;
        rec.push_landmark_map(t, &map);
        let mut path = Box::<Path>::default();
        path.count = u32::MAX;
        path.plan_id = i as u32;
        path.status = 77;
        path.points[3].x = f64::INFINITY;
        rec.push_path(t, &path);
        rec.push_goal(
            t,
            &Goal {
                x: nan,
                theta: nan,
                goal_id: (i % 2) as u32,
                ..Goal::default()
            },
        );
        rec.push_wheel_command(
            t,
            &WheelCommand {
                header: Header {
                    seq: 0,
                    stamp_ns: 0,
                    origin_ns: t.wrapping_add(5),
                },
                tracking: (i % 5) as u8,
                e1: nan,
                e3: f64::INFINITY,
                ..WheelCommand::default()
            },
        );
        rec.push_drive_status(t, &DriveStatus::default());
        let mut grid = Box::<OccupancyGrid>::default();
        grid.width = if i % 2 == 0 { u32::MAX } else { 3 };
        grid.height = u32::MAX;
        grid.resolution_m = if i % 4 == 0 { 0.0 } else { 1e-300 };
        grid.origin_x = nan;
        grid.cells[5] = CELL_OCCUPIED;
        rec.push_occupancy_grid(t, &grid);
        rec.push_command_receipt(t, t / 3);
        rec.push_command_receipt(0, t);
    }
    let mut odd_world = world.clone();
    odd_world.walls.clear();
    odd_world.obstacles.clear();
    odd_world.poles.clear();
    for w in [&world, &odd_world] {
        for params in [
            ReportParams::default(),
            ReportParams {
                wheel_radius_m: nan,
                half_track_m: 0.0,
                max_truth_gap_s: -1.0,
                inflation_radius_m: f64::INFINITY,
                max_wheel_speed_rad_s: nan,
                start: None,
                field: Some(agv_report::safety::FieldGeometry {
                    front_m: nan,
                    rear_m: f64::INFINITY,
                    half_width_m: -1.0,
                    turning_radius_m: nan,
                }),
            },
        ] {
            let r = Report::compute(&rec, w, &params);
            let _ = r.summary_text();
            let v: serde_json::Value = serde_json::from_str(&r.to_json_pretty()).expect("json");
            assert!(v.is_object());
            let dir =
                std::env::temp_dir().join(format!("agv-report-nonsense-{}", std::process::id()));
            write_plots(&dir, &rec, w, &r).expect("plots");
            let _ = std::fs::remove_dir_all(&dir);
        }
    }
    let (bytes, _) = write_recording(Vec::new(), &rec, &McapOptions::default()).expect("mcap");
    assert!(bytes.len() > 16);
}

#[test]
fn trimmed_samples_expand_back() {
    let (mut scan, mut path, mut map, mut grid) = (
        Box::<LaserScan>::default(),
        Box::<Path>::default(),
        Box::<LandmarkMap>::default(),
        Box::<OccupancyGrid>::default(),
    );
    scan.count = 3;
    scan.ranges[..3].copy_from_slice(&[1.0, 0.0, 2.5]);
    scan.intensities[..3].copy_from_slice(&[9, 0, 7]);
    scan.header.seq = 4;
    path.count = 2;
    path.points[1] = PathPoint { x: 1.0, y: 2.0 };
    path.plan_id = 3;
    map.count = 1;
    map.landmarks[0].x = 4.0;
    grid.width = 3;
    grid.height = 2;
    grid.cells[..6].copy_from_slice(&[0, 0, 100, 100, 255, 0]);
    let mut rec = Recording::new();
    rec.push_laser_scan(1, &scan);
    rec.push_path(2, &path);
    rec.push_landmark_map(3, &map);
    rec.push_occupancy_grid(4, &grid);
    assert_eq!(*rec.laser_scan()[0].sample.expand(), *scan);
    assert_eq!(*rec.path()[0].sample.expand(), *path);
    assert_eq!(*rec.landmark_map()[0].sample.expand(), *map);
    assert_eq!(*rec.occupancy_grid()[0].sample.expand(), *grid);
    assert_eq!(
        rec.occupancy_grid()[0].sample.runs,
        vec![(0, 2), (100, 2), (255, 1), (0, 1)]
    );
    assert_eq!(
        rec.occupancy_grid()[0]
            .sample
            .cells_at(&[5, 0, 2, 99, 3, 4]),
        vec![0, 0, 100, CELL_UNKNOWN, 100, 255]
    );
    assert_eq!(rec.len(), 4);
    assert_eq!(rec.time_span_ns(), Some((1, 4)));
    assert_eq!(rec.laser_scan()[0].order, 0);
    assert_eq!(rec.occupancy_grid()[0].order, 3);
}
