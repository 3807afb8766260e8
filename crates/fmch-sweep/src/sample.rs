//! Deterministic quasi-random samples of a box: Latin hypercube and Halton.
//!
//! Both are seeded and depend on nothing but the spec: the same spec gives
//! the same points on every machine and with every crate version (the
//! random numbers come from SplitMix64, implemented here).
//!
//! * **Latin hypercube** (`lhs`): for dimension `d` (0-based, in the
//!   canonical parameter order), a random permutation `pi_d` of `0..n` by
//!   Fisher–Yates and a jitter `u` per point, both from one SplitMix64
//!   stream seeded with `seed`; point `i` has coordinate
//!   `(pi_d(i) + u_{i,d}) / n` in the unit interval. Each of the `n`
//!   strata of every dimension holds exactly one point.
//! * **Halton** (`halton`): point `i` (0-based) is the radical inverse of
//!   `i + 1` in the `d`-th prime base (2, 3, 5, ...). With `seed = 0` it is
//!   the plain sequence; otherwise every dimension is shifted by a random
//!   offset modulo 1 (a Cranley–Patterson rotation) drawn from the seed.
//!
//! Unit coordinates `u` map to `lo + u (hi - lo)`.

/// SplitMix64 (Steele, Lea, Flood 2014): a small, fast, seedable generator.
#[derive(Debug, Clone)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// A generator with the given seed.
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }
    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    /// A uniform number in [0, 1) with 53 random bits.
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
    /// A uniform integer in `0..k` (`k > 0`), by multiply-shift.
    pub fn below(&mut self, k: usize) -> usize {
        ((u128::from(self.next_u64()) * k as u128) >> 64) as usize
    }
}

/// The sampling method.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SampleMethod {
    /// Latin hypercube.
    LatinHypercube,
    /// Halton sequence, optionally rotated.
    Halton,
}

impl SampleMethod {
    /// Name in specs: `lhs` or `halton`.
    pub fn name(self) -> &'static str {
        match self {
            SampleMethod::LatinHypercube => "lhs",
            SampleMethod::Halton => "halton",
        }
    }
}

const PRIMES: [u64; 20] = [2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37, 41, 43, 47, 53, 59, 61, 67, 71];

/// The most dimensions a sample can have.
pub const MAX_DIMS: usize = PRIMES.len();

fn radical_inverse(mut i: u64, base: u64) -> f64 {
    let inv = 1.0 / base as f64;
    let (mut f, mut r) = (inv, 0.0);
    while i > 0 {
        r += f * (i % base) as f64;
        i /= base;
        f *= inv;
    }
    r
}

/// `n` points in the unit cube of dimension `dims` (`dims <= MAX_DIMS`),
/// row-major: point `i`, dimension `d` at `i * dims + d`.
pub fn unit_sample(method: SampleMethod, n: usize, dims: usize, seed: u64) -> Vec<f64> {
    let dims = dims.min(MAX_DIMS);
    let mut out = vec![0.0; n * dims];
    let mut rng = SplitMix64::new(seed);
    match method {
        SampleMethod::LatinHypercube => {
            for d in 0..dims {
                let mut perm: Vec<usize> = (0..n).collect();
                for k in (1..n).rev() {
                    let j = rng.below(k + 1);
                    perm.swap(k, j);
                }
                for (i, &p) in perm.iter().enumerate() {
                    out[i * dims + d] = (p as f64 + rng.next_f64()) / n as f64;
                }
            }
        }
        SampleMethod::Halton => {
            let shifts: Vec<f64> = (0..dims).map(|_| if seed == 0 { 0.0 } else { rng.next_f64() }).collect();
            for i in 0..n {
                for d in 0..dims {
                    let u = radical_inverse(i as u64 + 1, PRIMES[d]) + shifts[d];
                    out[i * dims + d] = u - u.floor();
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splitmix_reference() {
        // First outputs for seed 1234567 from the reference C code
        // (https://prng.di.unimi.it/splitmix64.c).
        let mut r = SplitMix64::new(1234567);
        assert_eq!(r.next_u64(), 6457827717110365317);
        assert_eq!(r.next_u64(), 3203168211198807973);
    }

    #[test]
    fn halton_first_points() {
        // Radical inverses of 1, 2, 3 in bases 2 and 3 (by hand).
        let s = unit_sample(SampleMethod::Halton, 3, 2, 0);
        assert_eq!(s, vec![0.5, 1.0 / 3.0, 0.25, 2.0 / 3.0, 0.75, 1.0 / 9.0]);
    }

    #[test]
    fn lhs_hits_every_stratum_once_and_is_seeded() {
        let n = 50;
        let s = unit_sample(SampleMethod::LatinHypercube, n, 3, 7);
        for d in 0..3 {
            let mut strata: Vec<usize> = (0..n).map(|i| (s[i * 3 + d] * n as f64) as usize).collect();
            strata.sort();
            assert_eq!(strata, (0..n).collect::<Vec<_>>());
        }
        assert_eq!(s, unit_sample(SampleMethod::LatinHypercube, n, 3, 7));
        assert_ne!(s, unit_sample(SampleMethod::LatinHypercube, n, 3, 8));
    }
}
