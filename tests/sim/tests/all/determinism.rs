//! A seed fixes every noise: same seed, bit-identical scans, NAV200 readings and poses;
//! another seed, other noise; one noise source does not shift another.

use agv_model::Twist;
use agv_sim::{Nav200Reading, Sim};

use crate::paper_hall;

/// Everything observable of a short run, as bits.
fn run(seed: u64, query_nav200: bool) -> (Vec<u64>, Vec<u16>, Vec<u64>, Vec<u64>) {
    let mut world = paper_hall();
    world.seed = seed;
    let mut sim = Sim::new(world);
    let (mut ranges, mut intensities, mut nav, mut poses) = (vec![], vec![], vec![], vec![]);
    for k in 0..100 {
        sim.vehicle.command_twist(Twist { v: 0.3, omega: 0.1 });
        sim.step(0.01).unwrap();
        let p = sim.pose();
        poses.extend([p.x.to_bits(), p.y.to_bits(), p.theta.to_bits()]);
        if k % 4 == 0 {
            let scan = sim.scan();
            ranges.extend(scan.ranges.iter().map(|r| r.to_bits()));
            intensities.extend(scan.intensities);
        }
        if query_nav200 && k % 15 == 0 {
            match sim.measure_nav200() {
                Nav200Reading::Position { pose, .. } => {
                    nav.extend([pose.x.to_bits(), pose.y.to_bits(), pose.theta.to_bits()])
                }
                Nav200Reading::NoPosition { .. } => nav.push(0),
            }
        }
    }
    (ranges, intensities, nav, poses)
}

#[test]
fn same_seed_same_bits() {
    let a = run(5, true);
    let b = run(5, true);
    assert_eq!(a, b);
    assert!(
        !a.2.is_empty() && !a.2.contains(&0),
        "the NAV200 had a position throughout"
    );
}

#[test]
fn another_seed_other_noise() {
    let a = run(5, true);
    let b = run(6, true);
    assert_ne!(a.0, b.0, "ranges");
    assert_ne!(a.2, b.2, "NAV200");
    // The vehicle has no noise: its truth does not depend on the seed.
    assert_eq!(a.3, b.3);
    // The range noise is the laser's only difference: equal to 12 mm-ish.
    let diffs: Vec<f64> =
        a.0.iter()
            .zip(&b.0)
            .map(|(x, y)| f64::from_bits(*x) - f64::from_bits(*y))
            .filter(|d| *d != 0.0)
            .collect();
    let rms = (diffs.iter().map(|d| d * d).sum::<f64>() / diffs.len() as f64).sqrt();
    // Two independent N(0, 0.012) differ by N(0, 0.012 sqrt 2).
    assert!((rms - 0.012 * 2f64.sqrt()).abs() < 0.002, "rms {rms}");
}

#[test]
fn streams_are_independent() {
    // Querying the NAV200 in between does not change a single bit of the scans.
    let with = run(9, true);
    let without = run(9, false);
    assert_eq!(with.0, without.0);
    assert_eq!(with.1, without.1);
    assert_eq!(with.3, without.3);
}
