//! A small deterministic simulator: a differential-drive vehicle on a loop among point
//! landmarks, with encoder noise drawn from Q (eq. (18)) and range-bearing noise drawn from
//! R (eq. (25)). No dependency: xorshift64* and Box-Muller.

use agv_estimator::equations::observe;
use agv_estimator::{EkfParams, Observation};
use agv_model::{DiffDrive, Pose2, Twist, Wheels};
use nalgebra::Vector2;

/// xorshift64* with Box-Muller normals.
pub struct Rng {
    state: u64,
    spare: Option<f64>,
}

impl Rng {
    pub fn new(seed: u64) -> Self {
        Self {
            state: seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1,
            spare: None,
        }
    }

    pub fn next_u64(&mut self) -> u64 {
        let mut x = self.state;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.state = x;
        x.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    /// Uniform in (0, 1).
    pub fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    /// Standard normal.
    pub fn normal(&mut self) -> f64 {
        if let Some(s) = self.spare.take() {
            return s;
        }
        let (u1, u2) = (self.uniform(), self.uniform());
        let r = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (2.0 * std::f64::consts::PI * u2).sin_cos();
        self.spare = Some(r * s);
        r * c
    }
}

/// The vehicle drives a circle of `radius` around the origin at `speed`, among `landmarks`.
pub struct Sim {
    pub params: EkfParams,
    pub drive: DiffDrive,
    pub truth: Pose2,
    pub landmarks: Vec<(f64, f64)>,
    pub rng: Rng,
    pub dt: f64,
    pub t: f64,
    pub speed: f64,
    pub radius: f64,
    pub max_range: f64,
}

impl Sim {
    /// Ten landmarks on a circle of 4 m, the vehicle on a circle of 2.5 m (counter-clockwise,
    /// starting at (2.5, 0) heading +y), 0.3 m/s, 50 Hz encoders.
    pub fn new(params: EkfParams, seed: u64) -> Self {
        let landmarks = (0..10)
            .map(|i| {
                let a = f64::from(i) * std::f64::consts::TAU / 10.0 + 0.1;
                let r = if i % 2 == 0 { 4.0 } else { 3.6 };
                (r * a.cos(), r * a.sin())
            })
            .collect();
        Self {
            params,
            drive: params.drive(),
            truth: Pose2 {
                x: 2.5,
                y: 0.0,
                theta: std::f64::consts::FRAC_PI_2,
            },
            landmarks,
            rng: Rng::new(seed),
            dt: 0.02,
            t: 0.0,
            speed: 0.3,
            radius: 2.5,
            max_range: 5.0,
        }
    }

    /// Advances the truth one step; returns the *measured* wheel increments (true increments
    /// plus noise drawn from Q of the true increments).
    pub fn step(&mut self) -> Wheels {
        let twist = Twist {
            v: self.speed,
            omega: self.speed / self.radius,
        };
        let w = self.drive.wheel_speeds(twist);
        let truth = Wheels {
            right: w.right * self.dt,
            left: w.left * self.dt,
        };
        self.truth = self.drive.integrate(self.truth, truth);
        self.t += self.dt;
        Wheels {
            right: truth.right + self.rng.normal() * (self.params.kr * truth.right.abs()).sqrt(),
            left: truth.left + self.rng.normal() * (self.params.kl * truth.left.abs()).sqrt(),
        }
    }

    /// Observations of every landmark within range, with noise drawn from R, identified or
    /// not.
    pub fn observe(&mut self, identified: bool, out: &mut Vec<Observation>) {
        out.clear();
        for (i, &(x, y)) in self.landmarks.iter().enumerate() {
            let Some(z) = observe(self.truth, Vector2::new(x, y)) else {
                continue;
            };
            if z.x > self.max_range {
                continue;
            }
            out.push(Observation {
                range: z.x + self.rng.normal() * self.params.sigma_rho_rho.sqrt(),
                bearing: z.y + self.rng.normal() * self.params.sigma_alpha_alpha.sqrt(),
                id: identified.then_some(i as u32),
            });
        }
    }
}
