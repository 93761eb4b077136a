//! The protective field: beams in, decision out, in simulated time.

use agv_ipc_types::{FieldReason, FieldShape, FieldState, LaserScan};
use agv_model::Twist;
use agv_safety::{Decision, Fields, Monitor, Motion, Params, Point, Polygon};

/// The paper's vehicle with the default `[safety]`.
fn params() -> Params {
    Params::from_config(&agv_config::Config::default())
}

/// An LMS151 scan: 541 beams over 270 deg at 0.5 deg, no echo anywhere.
fn empty_scan() -> LaserScan {
    LaserScan {
        start_angle_rad: -135f64.to_radians(),
        angle_step_rad: 0.5f64.to_radians(),
        range_min_m: 0.05,
        range_max_m: 50.0,
        count: 541,
        ..LaserScan::default()
    }
}

/// `scan` with an echo at the vehicle-frame point `(x, y)` (on the nearest beam).
fn with_echo(mut scan: LaserScan, p: &Params, x: f64, y: f64) -> LaserScan {
    let (dx, dy) = (x - p.mount.x_m, y - p.mount.y_m);
    let bearing = dy.atan2(dx) - p.mount.yaw_rad;
    let i = ((bearing - scan.start_angle_rad) / scan.angle_step_rad).round() as usize;
    assert!(
        i < scan.count as usize,
        "({x}, {y}) is outside the scanner's view"
    );
    // The echo's range on that beam, so that the point lies at (x, y) along it (up to the
    // beam's angular quantisation).
    scan.ranges[i] = dx.hypot(dy) as f32;
    scan
}

fn straight(v: f64) -> Motion {
    Motion {
        commanded: Twist { v, omega: 0.0 },
        measured: Twist { v, omega: 0.0 },
        moving: v != 0.0,
    }
}

fn spot_turn(omega: f64) -> Motion {
    Motion {
        commanded: Twist { v: 0.0, omega },
        measured: Twist { v: 0.0, omega },
        moving: true,
    }
}

const STANDING: Motion = Motion {
    commanded: Twist { v: 0.0, omega: 0.0 },
    measured: Twist { v: 0.0, omega: 0.0 },
    moving: false,
};

#[test]
fn polygons_contain_their_inside_and_not_their_outside() {
    let r = Polygon::rectangle(1.0, -1.0, 0.5, -0.5);
    assert!(r.contains(Point { x: 0.0, y: 0.0 }));
    assert!(
        r.contains(Point { x: 1.0, y: 0.5 }),
        "the boundary is inside"
    );
    assert!(!r.contains(Point { x: 1.01, y: 0.0 }));
    assert!(!r.contains(Point { x: 0.0, y: -0.51 }));
    let c = Polygon::around_circle(0.7, 16);
    assert_eq!(c.points().len(), 16);
    for k in 0..64 {
        let a = k as f64 * core::f64::consts::TAU / 64.0;
        let on_circle = Point {
            x: 0.7 * a.cos(),
            y: 0.7 * a.sin(),
        };
        assert!(
            c.contains(on_circle),
            "the circle is inside its polygon at {a}"
        );
        let outside = Point {
            x: 0.75 * a.cos(),
            y: 0.75 * a.sin(),
        };
        assert!(!c.contains(outside), "the polygon hugs its circle at {a}");
    }
}

#[test]
fn the_protective_field_grows_with_the_speed() {
    let p = params();
    let front = p.front_m();
    let mut last = 0.0;
    for v in [0.0, 0.1, 0.2, 0.3] {
        let f = Fields::for_motion(&p, straight(v), None);
        let expected = v * v / (2.0 * 0.5) + 0.1 * v + 0.1;
        assert!((f.protective_length_m - expected).abs() < 1e-12, "{v} m/s");
        assert!(f.protective_length_m > last || v == 0.0);
        last = f.protective_length_m;
        // The field ends where it says, ahead of the footprint, across its width.
        let tip = front + f.protective_length_m;
        assert!(f.in_protective(Point {
            x: tip - 0.005,
            y: 0.39
        }));
        assert!(!f.in_protective(Point {
            x: tip + 0.005,
            y: 0.0
        }));
        assert!(
            !f.in_protective(Point { x: 0.6, y: 0.41 }),
            "field width 0.8 m"
        );
        assert!(
            (f.warning_length_m - f.protective_length_m - 0.5).abs() < 1e-12,
            "the warning field reaches 0.5 m farther"
        );
    }
    // 0.3 m/s: 0.09 m braking at 0.5 m/s^2 + 0.03 m latency + 0.1 m margin.
    assert!((last - 0.22).abs() < 1e-12);
}

#[test]
fn one_echo_stops_at_speed_and_only_warns_when_slow() {
    let p = params();
    // 0.18 m beyond the front: inside the 0.3 m/s field (0.22 m), outside the 0.1 m/s field
    // (0.115 m) but inside its warning field.
    let scan = with_echo(empty_scan(), &p, p.front_m() + 0.18, 0.0);
    let mut fast = Monitor::new(p);
    let s = *fast.on_scan(1.0, 0.02, &scan, straight(0.3));
    assert_eq!(fast.decision(), Decision::ProtectiveStop);
    assert_eq!(s.state(), Some(FieldState::ProtectiveStop));
    assert_eq!(s.reason(), Some(FieldReason::BeamInProtectiveField));
    assert_eq!(s.protective_stops, 1);
    assert_eq!(s.beams_in_protective, 1);
    assert!(
        (s.closest_x_m - (p.front_m() + 0.18)).abs() < 0.01,
        "{}",
        s.closest_x_m
    );
    assert!(s.closest_y_m.abs() < 0.01);
    assert!((s.closest_range_m - 0.33).abs() < 0.01);
    assert!((s.protective_length_m - 0.22).abs() < 1e-9);
    assert_eq!(s.speed_limit_m_s, 0.0);

    let mut slow = Monitor::new(p);
    let s = *slow.on_scan(1.0, 0.02, &scan, straight(0.1));
    assert_eq!(
        slow.decision(),
        Decision::Warning {
            limit_m_s: p.safety.warning_speed_m_s
        }
    );
    assert_eq!(s.reason(), Some(FieldReason::BeamInWarningField));
    assert_eq!(s.warning_slowdowns, 1);
    assert_eq!(s.protective_stops, 0);
    assert_eq!(s.beams_in_warning, 1);
    assert_eq!(s.speed_limit_m_s, 0.15);
}

#[test]
fn the_measured_speed_sizes_the_field_when_the_command_dropped() {
    let p = params();
    let scan = with_echo(empty_scan(), &p, p.front_m() + 0.18, 0.1);
    let coasting = Motion {
        commanded: Twist::default(),
        measured: Twist { v: 0.3, omega: 0.0 },
        moving: true,
    };
    let mut m = Monitor::new(p);
    m.on_scan(0.0, 0.0, &scan, coasting);
    assert_eq!(m.decision(), Decision::ProtectiveStop);
}

#[test]
fn echoes_beside_and_behind_the_vehicle_do_not_stop_it_driving_forward() {
    let p = params();
    let mut scan = empty_scan();
    // A wall 0.25 m beside the body (0.55 m from the centre line), along its whole length
    // as far as the scanner sees it, and another 3 m ahead.
    for k in 0..40 {
        let x = p.front_m() + 0.9 - k as f64 * 0.02;
        scan = with_echo(scan, &p, x, 0.55);
        scan = with_echo(scan, &p, x, -0.55);
    }
    scan = with_echo(scan, &p, p.front_m() + 3.0, 0.0);
    let mut m = Monitor::new(p);
    let s = *m.on_scan(0.0, 0.01, &scan, straight(0.3));
    assert_eq!(m.decision(), Decision::Clear);
    assert_eq!(s.reason(), Some(FieldReason::Clear));
    assert_eq!(s.beams_in_protective + s.beams_in_warning, 0);
    assert!(s.closest_range_m > 0.0 && s.closest_beam != u32::MAX);
}

#[test]
fn turning_on_the_spot_watches_a_circle_around_the_footprint() {
    let p = params();
    // 0.65 m to the left of the axle centre: beside the body, inside the 0.7 m circle.
    let scan = with_echo(empty_scan(), &p, 0.3, 0.6);
    let mut straight_on = Monitor::new(p);
    straight_on.on_scan(0.0, 0.01, &scan, straight(0.3));
    assert_eq!(
        straight_on.decision(),
        Decision::Clear,
        "driving straight: not in the way"
    );
    let mut turning = Monitor::new(p);
    let s = *turning.on_scan(0.0, 0.01, &scan, spot_turn(0.5));
    assert_eq!(turning.decision(), Decision::ProtectiveStop);
    assert_eq!(s.shape(), Some(FieldShape::TurnOnSpot));
    // A slow turn below the threshold, or a turn while driving, is not on the spot.
    let mut barely = Monitor::new(p);
    barely.on_scan(0.0, 0.01, &scan, spot_turn(0.05));
    assert_eq!(barely.decision(), Decision::Clear);
    let arc = Motion {
        commanded: Twist { v: 0.3, omega: 0.5 },
        measured: Twist { v: 0.3, omega: 0.5 },
        moving: true,
    };
    let mut arcing = Monitor::new(p);
    let s = *arcing.on_scan(0.0, 0.01, &scan, arc);
    assert_eq!(arcing.decision(), Decision::Clear);
    assert_eq!(s.shape(), Some(FieldShape::Travel));
}

#[test]
fn invalid_beams_are_ignored() {
    let p = params();
    let mut scan = empty_scan();
    // Every beam ahead: 0 (no echo), NaN, infinity, below the minimum, above the maximum.
    let ahead = 270;
    for (k, r) in [0.0, f32::NAN, f32::INFINITY, 0.01, -0.2, 60.0]
        .into_iter()
        .enumerate()
    {
        scan.ranges[ahead - 3 + k] = r;
    }
    let mut m = Monitor::new(p);
    let s = *m.on_scan(0.0, 0.01, &scan, straight(0.3));
    assert_eq!(m.decision(), Decision::Clear);
    assert_eq!(s.closest_beam, u32::MAX, "no valid beam at all");
    // Beams past `count` are not part of the scan.
    let mut short = empty_scan();
    short.count = 200;
    short.ranges[270] = 0.2;
    let mut m = Monitor::new(p);
    m.on_scan(0.0, 0.01, &short, straight(0.3));
    assert_eq!(m.decision(), Decision::Clear);
    // A corrupt count is clamped, and angles that are not numbers judge nothing.
    let mut corrupt = with_echo(empty_scan(), &p, p.front_m() + 0.1, 0.0);
    corrupt.count = u32::MAX;
    let mut m = Monitor::new(p);
    m.on_scan(0.0, 0.01, &corrupt, straight(0.3));
    assert_eq!(m.decision(), Decision::ProtectiveStop);
    corrupt.angle_step_rad = f64::NAN;
    let mut m = Monitor::new(p);
    m.on_scan(0.0, 0.01, &corrupt, STANDING);
    assert_eq!(m.decision(), Decision::Clear);
}

#[test]
fn a_stale_scan_while_moving_stops_and_standing_does_not() {
    let p = params();
    let scan = empty_scan();
    let mut m = Monitor::new(p);
    // No scan yet, standing: clear, and said so.
    assert!(m.on_tick(0.0, STANDING).is_none());
    assert_eq!(m.sample().reason(), Some(FieldReason::NoScanYet));
    assert_eq!(m.decision(), Decision::Clear);
    // No scan yet and commanded to move: stop.
    let s = *m.on_tick(0.01, straight(0.1)).expect("a state change");
    assert_eq!(s.state(), Some(FieldState::ProtectiveStop));
    assert_eq!(s.reason(), Some(FieldReason::NoScanYet));
    // Scans arrive, clear: released only after release_s of them.
    let mut t = 0.02;
    while t < 0.5 {
        m.on_scan(t, 0.01, &scan, STANDING);
        assert_eq!(m.decision(), Decision::ProtectiveStop, "at {t}");
        assert_eq!(m.sample().reason(), Some(FieldReason::Releasing));
        t += 0.04;
    }
    m.on_scan(0.54, 0.01, &scan, STANDING);
    assert_eq!(m.decision(), Decision::Clear);
    // Driving, the scans stop coming: stop once the last is older than max_scan_age_s.
    m.on_scan(1.0, 0.01, &scan, straight(0.3));
    let mut t = 1.0;
    while t < 1.19 - 0.01 {
        assert!(m.on_tick(t, straight(0.3)).is_none(), "at {t}");
        t += 0.01;
    }
    let s = *m.on_tick(1.2, straight(0.3)).expect("a state change");
    assert_eq!(s.reason(), Some(FieldReason::ScanStale));
    assert_eq!(m.decision(), Decision::ProtectiveStop);
    assert_eq!(s.protective_stops, 2);
    // A scan that arrives already too old is no fresh scan: the stop holds.
    m.on_scan(2.0, 0.5, &scan, STANDING);
    m.on_scan(2.6, 0.5, &scan, STANDING);
    assert_eq!(m.decision(), Decision::ProtectiveStop);
    assert_eq!(m.sample().reason(), Some(FieldReason::ScanStale));
    // Standing without scans is no stop.
    let mut standing = Monitor::new(p);
    standing.on_scan(0.0, 0.0, &scan, STANDING);
    standing.on_tick(5.0, STANDING);
    assert_eq!(standing.decision(), Decision::Clear);
    assert_eq!(standing.sample().reason(), Some(FieldReason::ScanStale));
}

#[test]
fn a_stop_releases_only_after_the_field_was_clear_for_the_release_time() {
    let p = params();
    let blocked = with_echo(empty_scan(), &p, p.front_m() + 0.15, 0.0);
    let clear = empty_scan();
    let mut m = Monitor::new(p);
    m.on_scan(0.0, 0.01, &blocked, straight(0.3));
    assert_eq!(m.decision(), Decision::ProtectiveStop);
    // Clear for 0.4 s, then the echo once more: the release time starts again.
    let mut t = 0.04;
    while t < 0.44 {
        m.on_scan(t, 0.01, &clear, STANDING);
        assert_eq!(m.decision(), Decision::ProtectiveStop);
        t += 0.04;
    }
    let near = with_echo(empty_scan(), &p, p.front_m() + 0.08, 0.0);
    m.on_scan(0.48, 0.01, &near, STANDING);
    assert_eq!(
        m.sample().reason(),
        Some(FieldReason::BeamInProtectiveField)
    );
    let mut t = 0.52;
    let released = loop {
        m.on_scan(t, 0.01, &clear, STANDING);
        if m.decision() != Decision::ProtectiveStop {
            break t;
        }
        t += 0.04;
        assert!(t < 3.0, "never released");
    };
    assert!(released >= 0.52 + 0.5 - 1e-9, "released at {released}");
    assert!(
        released < 0.52 + 0.5 + 0.04 + 1e-9,
        "released late at {released}"
    );
    let s = *m.sample();
    assert_eq!(s.state(), Some(FieldState::Clear));
    assert_eq!(s.protective_stops, 1, "one stop, however long it was held");
    assert!((s.held_s - released).abs() < 1e-9, "held {} s", s.held_s);
}

#[test]
fn a_vehicle_stopped_in_front_of_an_obstacle_stays_stopped_instead_of_chattering() {
    let p = params();
    // 0.13 m beyond the front: outside the standstill field (0.1 m), inside the field of
    // the warning speed (0.15 m/s: 0.1375 m) the vehicle would resume at.
    let scan = with_echo(empty_scan(), &p, p.front_m() + 0.13, 0.0);
    let mut m = Monitor::new(p);
    m.on_scan(0.0, 0.01, &scan, straight(0.3));
    for k in 1..100 {
        m.on_scan(k as f64 * 0.04, 0.01, &scan, STANDING);
        assert_eq!(m.decision(), Decision::ProtectiveStop);
    }
    assert_eq!(m.sample().protective_stops, 1);
    assert_eq!(
        m.sample().reason(),
        Some(FieldReason::BeamInProtectiveField)
    );
    // Turning on the spot, stopped by an echo in the circle: the release is judged on the
    // circle too, though the vehicle stands.
    let beside = with_echo(empty_scan(), &p, 0.3, 0.6);
    let mut m = Monitor::new(p);
    m.on_scan(0.0, 0.01, &beside, spot_turn(0.5));
    for k in 1..30 {
        m.on_scan(k as f64 * 0.04, 0.01, &beside, STANDING);
    }
    assert_eq!(m.decision(), Decision::ProtectiveStop);
}

#[test]
fn a_warning_releases_after_the_release_time_and_a_stop_may_release_into_a_warning() {
    let p = params();
    let far = with_echo(empty_scan(), &p, p.front_m() + 0.5, 0.0);
    let clear = empty_scan();
    let mut m = Monitor::new(p);
    m.on_scan(0.0, 0.01, &far, straight(0.3));
    assert!(matches!(m.decision(), Decision::Warning { .. }));
    m.on_scan(0.04, 0.01, &clear, straight(0.15));
    assert!(matches!(m.decision(), Decision::Warning { .. }));
    assert_eq!(m.sample().reason(), Some(FieldReason::Releasing));
    m.on_scan(0.6, 0.01, &clear, straight(0.15));
    assert_eq!(m.decision(), Decision::Clear);
    assert_eq!(m.sample().warning_slowdowns, 1);
    // Stopped by something near that moves off to the warning field: released into a
    // warning, which is no new slowdown.
    let near = with_echo(empty_scan(), &p, p.front_m() + 0.1, 0.0);
    m.on_scan(1.0, 0.01, &near, straight(0.3));
    assert_eq!(m.decision(), Decision::ProtectiveStop);
    m.on_scan(1.04, 0.01, &far, STANDING);
    m.on_scan(1.6, 0.01, &far, STANDING);
    assert!(matches!(m.decision(), Decision::Warning { .. }));
    assert_eq!(m.sample().warning_slowdowns, 1);
    assert_eq!(m.sample().protective_stops, 1);
}

#[test]
fn reversing_watches_behind_the_vehicle() {
    let p = params();
    // The scanner is at the front; give this test one that looks backwards from the rear.
    let mut rear = p;
    rear.mount.x_m = p.rear_m() + 0.05;
    rear.mount.yaw_rad = core::f64::consts::PI;
    let scan = with_echo(empty_scan(), &rear, p.rear_m() - 0.15, 0.0);
    let mut forward = Monitor::new(rear);
    forward.on_scan(0.0, 0.01, &scan, straight(0.3));
    assert_eq!(forward.decision(), Decision::Clear);
    let mut back = Monitor::new(rear);
    back.on_scan(0.0, 0.01, &scan, straight(-0.3));
    assert_eq!(back.decision(), Decision::ProtectiveStop);
}

#[test]
fn the_mount_places_the_beams() {
    let p = params();
    // The echo of beam 270 (straight ahead) at 0.3 m is 0.65 m ahead of the axle centre.
    let mut scan = empty_scan();
    scan.ranges[270] = 0.3;
    let mut m = Monitor::new(p);
    let s = *m.on_scan(0.0, 0.0, &scan, STANDING);
    assert_eq!(s.closest_beam, 270);
    assert!((s.closest_x_m - 0.65).abs() < 1e-6);
    assert!(s.closest_angle_rad.abs() < 1e-9);
    assert_eq!(m.decision(), Decision::Warning { limit_m_s: 0.15 });
}

#[test]
fn a_published_state_gives_back_the_fields_it_was_judged_on() {
    let p = params();
    let scan = with_echo(empty_scan(), &p, 0.3, 0.6);
    for motion in [straight(0.3), straight(0.0), spot_turn(0.5)] {
        let mut m = Monitor::new(p);
        let s = *m.on_scan(0.0, 0.01, &scan, motion);
        let f = Fields::of_sample(&p, &s);
        let judged = m.fields(motion);
        assert!((f.protective_length_m - s.protective_length_m).abs() < 1e-12);
        assert_eq!(f.travel, judged.travel);
        assert_eq!(f.warning, judged.warning);
        assert_eq!(f.turning, judged.turning, "{motion:?}");
    }
}
