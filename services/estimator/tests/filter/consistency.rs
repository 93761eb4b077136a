//! EKF consistency on a simulated loop (NEES of the pose, 3 DOF) and the health of P over a
//! long run.

use agv_estimator::{Ekf, EkfParams, EkfStatus, Observation};
use agv_model::{Pose2, wrap_angle};
use nalgebra::Vector3;

use super::sim::Sim;

/// Two-sided 95 % bounds of chi-square with 3 DOF.
const CHI2_3_LOW: f64 = 0.2158;
const CHI2_3_HIGH: f64 = 9.3484;

fn nees(e: &Ekf, truth: Pose2) -> Option<f64> {
    let pose = e.pose();
    let err = Vector3::new(
        truth.x - pose.x,
        truth.y - pose.y,
        wrap_angle(truth.theta - pose.theta),
    );
    let chol = e.pose_covariance().cholesky()?;
    Some(err.dot(&chol.solve(&err)))
}

/// Chi-square quantile by Wilson-Hilferty (good to ~1 % at these degrees of freedom).
fn chi2_quantile(dof: f64, z: f64) -> f64 {
    let a = 2.0 / (9.0 * dof);
    dof * (1.0 - a + z * a.sqrt()).powi(3)
}

#[test]
fn pose_nees_stays_within_its_95_percent_bounds() {
    const RUNS: usize = 10;
    const STEPS: usize = 3000; // 60 s at 50 Hz: a bit more than one loop.
    const SKIP: usize = 50; // The first second: P0 = 0 (Table 1) makes P_xx nearly singular.
    let params = EkfParams::default();
    let mut sum = vec![0.0; STEPS];
    let (mut inside, mut total) = (0usize, 0usize);
    let mut per_run = Vec::new();
    let mut obs: Vec<Observation> = Vec::new();
    for seed in 1..=RUNS as u64 {
        let mut sim = Sim::new(params, seed);
        let mut e = Ekf::new(params, sim.truth).expect("valid");
        let (mut run_inside, mut run_total) = (0usize, 0usize);
        for (step, acc) in sum.iter_mut().enumerate() {
            let dphi = sim.step();
            e.predict(sim.t, dphi).expect("predicts");
            if step % 5 == 4 {
                sim.observe(true, &mut obs);
                e.update(sim.t, &obs).expect("updates");
            }
            if step < SKIP {
                continue;
            }
            let v = nees(&e, sim.truth).expect("P_xx positive-definite");
            *acc += v;
            run_total += 1;
            if (CHI2_3_LOW..=CHI2_3_HIGH).contains(&v) {
                run_inside += 1;
            }
        }
        assert_eq!(e.status(), EkfStatus::Tracking);
        assert_eq!(e.landmark_count(), 10);
        inside += run_inside;
        total += run_total;
        per_run.push(run_inside as f64 / run_total as f64);
    }
    let fraction = inside as f64 / total as f64;
    // Average NEES over the runs against the bounds of chi2(3 RUNS) / RUNS.
    let dof = 3.0 * RUNS as f64;
    let (lo, hi) = (
        chi2_quantile(dof, -1.96) / RUNS as f64,
        chi2_quantile(dof, 1.96) / RUNS as f64,
    );
    let avg_inside = sum[SKIP..]
        .iter()
        .filter(|s| (lo..=hi).contains(&(**s / RUNS as f64)))
        .count() as f64
        / (STEPS - SKIP) as f64;
    let mean_nees = sum[SKIP..].iter().sum::<f64>() / ((STEPS - SKIP) * RUNS) as f64;
    println!(
        "NEES (pose, 3 DOF), {RUNS} runs x {} steps: single-run fraction inside [{CHI2_3_LOW}, {CHI2_3_HIGH}] = {:.3} (per run {:?}); mean NEES {mean_nees:.2} (ideal 3); run-averaged NEES inside [{lo:.2}, {hi:.2}] for {:.3} of the steps",
        STEPS - SKIP,
        fraction,
        per_run
            .iter()
            .map(|f| (f * 1000.0).round() / 1000.0)
            .collect::<Vec<_>>(),
        avg_inside
    );
    assert!(
        fraction >= 0.85,
        "single-run NEES inside its 95 % bounds for only {fraction:.3} of the steps"
    );
    assert!(
        avg_inside >= 0.7,
        "run-averaged NEES inside its bounds for only {avg_inside:.3} of the steps"
    );
    assert!((1.5..=5.0).contains(&mean_nees), "mean NEES {mean_nees}");
}

#[test]
fn p_stays_symmetric_and_positive_definite_over_ten_thousand_steps() {
    let params = EkfParams::default();
    let mut sim = Sim::new(params, 42);
    let mut e = Ekf::new(params, sim.truth).expect("valid");
    let mut obs = Vec::new();
    for step in 0..10_000 {
        let dphi = sim.step();
        e.predict(sim.t, dphi).expect("predicts");
        if step % 5 == 4 {
            // Identified during the first loop (so every landmark has its tag), then every
            // other scan without identities: associated by gating.
            sim.observe(step < 3000 || step % 10 != 9, &mut obs);
            e.update(sim.t, &obs).expect("updates");
        }
        if step % 1000 == 999 {
            e.check_covariance()
                .unwrap_or_else(|err| panic!("step {step}: {err}"));
        }
    }
    let p = e.covariance().into_owned();
    assert_eq!(p, p.transpose(), "exactly symmetric");
    let min_eig = p.clone().symmetric_eigen().eigenvalues.min();
    assert!(min_eig > 0.0, "smallest eigenvalue {min_eig}");
    assert_eq!(e.status(), EkfStatus::Tracking);
    // The map converged: every landmark within 10 cm, with a small covariance.
    assert_eq!(e.landmark_count(), 10);
    for l in e.landmarks() {
        let (tx, ty) = sim.landmarks[l.tag.expect("identified first") as usize];
        assert!((l.x - tx).hypot(l.y - ty) < 0.1, "{l:?}");
        assert!(l.covariance.trace() < 0.01);
    }
    println!(
        "10^4 steps: {} landmarks, smallest eigenvalue of P {min_eig:.3e}, pose error {:.3} m",
        e.landmark_count(),
        (e.pose().x - sim.truth.x).hypot(e.pose().y - sim.truth.y)
    );
}
