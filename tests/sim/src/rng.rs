//! Deterministic pseudo-random numbers for the simulator's noise.
//!
//! Every noise source of the simulator owns one [`Rng`] stream, made by [`Rng::stream`] from
//! the world's seed and the source's label (`"laser.range"`, `"nav200.position"`, ...). The
//! label is hashed into the seed, so a seed fixes every noise of a run, the streams are
//! independent of each other, and adding a new source (a new label) does not shift the
//! numbers any other source draws.
//!
//! The generator is xoshiro256** (Blackman and Vigna), seeded through splitmix64 as its
//! authors recommend; normal deviates come from the Box-Muller transform. Nothing here reads
//! a clock or the operating system's entropy: the same seed gives bit-identical numbers on
//! every machine.

/// splitmix64: a tiny generator used to expand one 64-bit seed into xoshiro's state.
#[derive(Debug, Clone)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    /// A generator starting at `seed`.
    pub fn new(seed: u64) -> Self {
        Self { state: seed }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        mix64(self.state)
    }
}

/// The splitmix64 finaliser: a bijective scrambling of 64 bits.
fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// FNV-1a hash of a label, to name a stream.
fn fnv1a(label: &str) -> u64 {
    let mut h: u64 = 0xCBF2_9CE4_8422_2325;
    for b in label.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01B3);
    }
    h
}

/// One stream of random numbers: xoshiro256** with a Box-Muller normal on top.
#[derive(Debug, Clone)]
pub struct Rng {
    s: [u64; 4],
    /// The second deviate of the last Box-Muller pair, not yet handed out.
    spare: Option<f64>,
}

impl Rng {
    /// The generator seeded with `seed` (expanded through splitmix64).
    pub fn from_seed(seed: u64) -> Self {
        let mut sm = SplitMix64::new(seed);
        let mut s = [0u64; 4];
        for w in &mut s {
            *w = sm.next_u64();
        }
        if s == [0; 4] {
            // xoshiro's one forbidden state; splitmix64 never yields four zeros, but be total.
            s[0] = 1;
        }
        Self { s, spare: None }
    }

    /// The stream of the noise source `label` under the world seed `seed`. Two labels give
    /// two independent streams; the same (seed, label) always gives the same stream.
    pub fn stream(seed: u64, label: &str) -> Self {
        Self::from_seed(mix64(seed ^ mix64(fnv1a(label))))
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        let result = self.s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = self.s[1] << 17;
        self.s[2] ^= self.s[0];
        self.s[3] ^= self.s[1];
        self.s[1] ^= self.s[2];
        self.s[0] ^= self.s[3];
        self.s[2] ^= t;
        self.s[3] = self.s[3].rotate_left(45);
        result
    }

    /// A uniform deviate in [0, 1) with 53 random bits.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// A uniform deviate in (0, 1]: never 0, so its logarithm is finite.
    fn uniform_open0(&mut self) -> f64 {
        ((self.next_u64() >> 11) + 1) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// A standard normal deviate (mean 0, standard deviation 1), Box-Muller.
    pub fn normal(&mut self) -> f64 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        let u1 = self.uniform_open0();
        let u2 = self.uniform();
        let radius = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (2.0 * core::f64::consts::PI * u2).sin_cos();
        self.spare = Some(radius * s);
        radius * c
    }

    /// A normal deviate with standard deviation `sigma` (0 when `sigma` is 0; a deviate is
    /// drawn all the same, so that the stream's position does not depend on `sigma`).
    pub fn gauss(&mut self, sigma: f64) -> f64 {
        let z = self.normal();
        if sigma == 0.0 { 0.0 } else { sigma * z }
    }
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn splitmix_reference_values() {
        // Reference output of splitmix64 seeded with 1234567 (from the authors' C code).
        let mut sm = SplitMix64::new(1_234_567);
        assert_eq!(sm.next_u64(), 6_457_827_717_110_365_317);
        assert_eq!(sm.next_u64(), 3_203_168_211_198_807_973);
    }

    #[test]
    fn xoshiro_reference_values() {
        // xoshiro256** from state [1, 2, 3, 4] (the reference implementation's output).
        let mut r = Rng {
            s: [1, 2, 3, 4],
            spare: None,
        };
        assert_eq!(r.next_u64(), 11_520);
        assert_eq!(r.next_u64(), 0);
        assert_eq!(r.next_u64(), 1_509_978_240);
        assert_eq!(r.next_u64(), 1_215_971_899_390_074_240);
    }

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: Vec<u64> = (0..8)
            .scan(Rng::stream(7, "laser.range"), |r, _| Some(r.next_u64()))
            .collect();
        let b: Vec<u64> = (0..8)
            .scan(Rng::stream(7, "laser.range"), |r, _| Some(r.next_u64()))
            .collect();
        let c: Vec<u64> = (0..8)
            .scan(Rng::stream(7, "nav200.position"), |r, _| Some(r.next_u64()))
            .collect();
        let d: Vec<u64> = (0..8)
            .scan(Rng::stream(8, "laser.range"), |r, _| Some(r.next_u64()))
            .collect();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_ne!(a, d);
    }

    #[test]
    fn normal_has_unit_moments() {
        let mut r = Rng::stream(42, "test");
        let n = 200_000;
        let (mut sum, mut sum2) = (0.0, 0.0);
        for _ in 0..n {
            let z = r.normal();
            assert!(z.is_finite());
            sum += z;
            sum2 += z * z;
        }
        let mean = sum / n as f64;
        let var = sum2 / n as f64 - mean * mean;
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var - 1.0).abs() < 0.01, "variance {var}");
    }

    #[test]
    fn uniform_is_in_range() {
        let mut r = Rng::stream(1, "u");
        for _ in 0..10_000 {
            let u = r.uniform();
            assert!((0.0..1.0).contains(&u));
        }
    }
}
