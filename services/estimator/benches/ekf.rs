//! Predict and update times of the filter at 10, 50, 100 and 200 landmarks, on criterion:
//! `cargo bench -p agv-estimator --bench ekf` (add `-- --quick`, or
//! `-- --warm-up-time 1 --measurement-time 3`, for a shorter run; a name after `--` filters,
//! e.g. `-- update/gated`). Each figure is criterion's estimate of the time of one call.
//!
//! The storage is always allocated for the default cap (200 landmarks); the time depends on
//! the *active* size n = 3 + 2 m. Observations are generated from the current estimate (zero
//! innovation on average), so the filter stays in its regime however long it runs; every
//! sample of criterion starts again from the same filter.
//!
//! Every figure is given for both modes side by side: `slam` (EKF-SLAM, the landmarks in
//! the state) and `localize` (the pose only, on a fixed map of the same m landmarks,
//! [`EkfParams::localize`]), as `.../slam/m` and `.../localize/m`.
//!
//! - `predict/MODE/m`: one prediction (a 0.01 s step with both wheels turning).
//! - `update/one-id/MODE/m`: an update with one identified observation, after a prediction (not
//!   timed).
//! - `update/gated/m`: an update with up to ten observations without identity (gating against
//!   all m landmarks): those of ten chosen landmarks that are in view, after a prediction.
//! - `update/gated-per-obs/m`: the same updates, each one's time divided by its own number of
//!   observations (the range of those numbers is printed before it).

use std::hint::black_box;
use std::time::{Duration, Instant};

use agv_estimator::equations::observe;
use agv_estimator::{Ekf, EkfParams, MapLandmark, Observation};
use agv_model::{Pose2, Wheels};
use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use nalgebra::Vector2;

const LANDMARKS: [usize; 4] = [10, 50, 100, 200];
const WHEELS: Wheels = Wheels {
    right: 0.05,
    left: 0.049,
};

const MODES: [&str; 2] = ["slam", "localize"];

/// [`slam_filter`], or a localising filter on its map.
fn filter(m: usize, mode: &str) -> Ekf {
    let slam = slam_filter(m);
    if mode == "slam" {
        return slam;
    }
    let map: Vec<MapLandmark> = slam
        .landmarks()
        .map(|l| MapLandmark {
            tag: l.tag,
            x: l.x,
            y: l.y,
            covariance: [
                l.covariance[(0, 0)],
                l.covariance[(0, 1)],
                l.covariance[(1, 1)],
            ],
        })
        .collect();
    let params = EkfParams {
        localize: true,
        ..*slam.params()
    };
    let mut e = Ekf::new(params, Pose2::default()).expect("valid");
    e.set_map(&map).expect("a map");
    for k in 0..50 {
        e.predict(
            f64::from(k) * 0.01,
            Wheels {
                right: 0.05,
                left: 0.04,
            },
        )
        .expect("predicts");
    }
    e
}

fn slam_filter(m: usize) -> Ekf {
    let params = EkfParams {
        confirm_sightings: 1,
        ..EkfParams::default()
    };
    let mut e = Ekf::new(params, Pose2::default()).expect("valid");
    let all: Vec<Observation> = (0..m)
        .map(|i| {
            let a = i as f64 * std::f64::consts::TAU / m as f64;
            Observation {
                range: 3.0 + (i % 7) as f64,
                bearing: a - std::f64::consts::PI,
                id: Some(i as u32),
            }
        })
        .collect();
    for chunk in all.chunks(50) {
        e.update(0.0, chunk).expect("updates");
    }
    assert_eq!(e.landmark_count(), m);
    // Some motion so that P is full.
    for k in 0..50 {
        e.predict(
            f64::from(k) * 0.01,
            Wheels {
                right: 0.05,
                left: 0.04,
            },
        )
        .expect("predicts");
    }
    e
}

/// Observations of `count` landmarks (every m/count-th), from the current estimate.
fn scan(e: &Ekf, count: usize, identified: bool, out: &mut Vec<Observation>) {
    out.clear();
    let m = e.landmark_count();
    let pose = e.pose();
    for (k, l) in e.landmarks().enumerate() {
        if k % (m / count).max(1) != 0 || out.len() == count {
            continue;
        }
        if let Some(z) = observe(pose, Vector2::new(l.x, l.y)) {
            out.push(Observation {
                range: z.x,
                bearing: z.y,
                id: if identified { l.tag } else { None },
            });
        }
    }
}

/// A prediction 0.01 s on from `t`, then the observations of `count` landmarks.
fn step(e: &mut Ekf, t: &mut f64, count: usize, identified: bool, obs: &mut Vec<Observation>) {
    *t += 0.01;
    e.predict(*t, WHEELS).expect("predicts");
    scan(e, count, identified, obs);
}

fn predict(c: &mut Criterion) {
    let mut g = c.benchmark_group("predict");
    for (m, mode) in LANDMARKS
        .into_iter()
        .flat_map(|m| MODES.map(|mode| (m, mode)))
    {
        let base = filter(m, mode);
        g.bench_with_input(BenchmarkId::new(mode, m), &base, |b, base| {
            b.iter_custom(|iters| {
                let mut e = base.clone();
                let mut t = 1.0;
                let start = Instant::now();
                for _ in 0..iters {
                    t += 0.01;
                    e.predict(black_box(t), black_box(WHEELS))
                        .expect("predicts");
                }
                start.elapsed()
            });
        });
        base.check_covariance().expect("healthy");
    }
    g.finish();
}

fn update(c: &mut Criterion) {
    let mut g = c.benchmark_group("update");
    let mut obs = Vec::with_capacity(16);
    for (m, mode) in LANDMARKS
        .into_iter()
        .flat_map(|m| MODES.map(|mode| (m, mode)))
    {
        let base = filter(m, mode);
        g.bench_with_input(
            BenchmarkId::new(format!("one-id/{mode}"), m),
            &base,
            |b, base| {
                b.iter_custom(|iters| {
                    let mut e = base.clone();
                    let mut t = 1.0;
                    let mut took = Duration::ZERO;
                    for _ in 0..iters {
                        step(&mut e, &mut t, 1, true, &mut obs);
                        let start = Instant::now();
                        let c = e.update(black_box(t), black_box(&obs)).expect("updates");
                        took += start.elapsed();
                        assert_eq!(c.associated, 1);
                    }
                    e.check_covariance().expect("healthy after the benchmark");
                    took
                });
            },
        );
        // Per update, and per observation: each update's time over its own count.
        let (mut fewest, mut most) = (usize::MAX, 0);
        for per_obs in [false, true] {
            let id = if per_obs { "gated-per-obs" } else { "gated" };
            // (Nothing to tell when a filter on the command line skipped the updates.)
            if per_obs && most > 0 {
                println!("update/gated/{mode}/{m}: {fewest}-{most} observations per update");
            }
            g.bench_with_input(
                BenchmarkId::new(format!("{id}/{mode}"), m),
                &base,
                |b, base| {
                    b.iter_custom(|iters| {
                        let mut e = base.clone();
                        let mut t = 1.0;
                        let mut took = Duration::ZERO;
                        for _ in 0..iters {
                            step(&mut e, &mut t, 10, false, &mut obs);
                            assert!(!obs.is_empty(), "no landmark in view");
                            let start = Instant::now();
                            let c = e.update(black_box(t), black_box(&obs)).expect("updates");
                            let dt = start.elapsed();
                            assert_eq!(c.associated as usize, obs.len());
                            took += if per_obs { dt / obs.len() as u32 } else { dt };
                            fewest = fewest.min(obs.len());
                            most = most.max(obs.len());
                        }
                        e.check_covariance().expect("healthy after the benchmark");
                        took
                    });
                },
            );
        }
    }
    g.finish();
}

criterion_group!(benches, predict, update);
criterion_main!(benches);
