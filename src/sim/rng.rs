//! The simulator's seeded random source: PCG (`rand_pcg::Pcg64Mcg`) with `rand_distr`'s normal, so every simulation is reproducible.

use rand_distr::{Distribution, StandardNormal, StandardUniform};
use rand_pcg::rand_core::{Rng, SeedableRng};

/// Deterministic pseudo-random source: the same seed gives the same sequence on every platform
/// (PCG's output and `rand_distr`'s ziggurat normal are specified bit for bit).
#[derive(Debug, Clone)]
pub struct SimRng {
    pcg: rand_pcg::Pcg64Mcg,
}

impl SimRng {
    /// A generator seeded with `seed`.
    pub fn new(seed: u64) -> Self {
        Self {
            pcg: rand_pcg::Pcg64Mcg::seed_from_u64(seed),
        }
    }

    /// An independent generator derived from this one (for a sub-model), advancing this one.
    pub fn fork(&mut self) -> Self {
        Self::new(self.next_u64())
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.pcg.next_u64()
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        StandardUniform.sample(&mut self.pcg)
    }

    /// Standard normal (mean 0, σ 1).
    pub fn normal(&mut self) -> f64 {
        StandardNormal.sample(&mut self.pcg)
    }

    /// Three independent normals scaled by `sigma`.
    pub fn normal3(&mut self, sigma: f64) -> [f64; 3] {
        [
            self.normal() * sigma,
            self.normal() * sigma,
            self.normal() * sigma,
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_sequence_and_sane_moments() {
        let mut a = SimRng::new(7);
        let mut b = SimRng::new(7);
        for _ in 0..100 {
            assert_eq!(a.next_u64(), b.next_u64());
        }
        let mut r = SimRng::new(1);
        let n = 20_000;
        let xs: Vec<f64> = (0..n).map(|_| r.normal()).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.03, "{mean}");
        assert!((var - 1.0).abs() < 0.05, "{var}");
        assert!((0..1000).all(|_| (0.0..1.0).contains(&r.uniform())));
    }
}
