//! The step map `P` on the mid-stance section and its Jacobian by central
//! finite differences.

use crate::linalg::Mat5;
use fmch_model::{Model, NoObserver, ParamError, Params, SectionState, SimOptions, Stats, Step, StepFailure, step};

/// The Poincaré (step) map `z -> P(z)` of one parameter set, counting its
/// evaluations.
///
/// Every evaluation is a pure function of `z` (and the parameters and
/// options): each starts from the integrator's initial-step rule at `z`
/// (Hairer's `HINIT`), never from the step size a previous evaluation ended
/// with, so that finite-difference Jacobians and Newton iterates see no
/// history-dependent noise. The counters are the only state that changes.
#[derive(Debug, Clone)]
pub struct StepMap {
    /// The resolved model.
    pub model: Model,
    /// Integration options and limits.
    pub opts: SimOptions,
    /// Plain map evaluations so far.
    pub evaluations: usize,
    /// Augmented (variational) evaluations so far.
    pub variational_evaluations: usize,
    /// Integrator work so far.
    pub stats: Stats,
}

impl StepMap {
    /// The map of validated parameters.
    pub fn new(params: &Params, opts: &SimOptions) -> Result<Self, ParamError> {
        params.validate()?;
        opts.validate(params.l0)?;
        Ok(Self {
            model: Model::new(params),
            opts: *opts,
            evaluations: 0,
            variational_evaluations: 0,
            stats: Stats::default(),
        })
    }

    /// All evaluations so far (plain and augmented).
    pub fn all_evaluations(&self) -> usize {
        self.evaluations + self.variational_evaluations
    }

    /// One step from `z`: the full step record or the failure.
    pub fn step(&mut self, z: &SectionState) -> Result<Step, StepFailure> {
        self.evaluations += 1;
        step(&self.model, &self.opts, z, None, &mut self.stats, &mut NoObserver)
    }

    /// `P(z)` as an array `[y_h, vx, vy, phi, dphi]`.
    pub fn eval(&mut self, z: &[f64; 5]) -> Result<[f64; 5], StepFailure> {
        self.step(&SectionState::from_array(*z)).map(|s| s.next.to_array())
    }

    /// `DP(z)` by central differences, column `j` with step
    /// `h_j = rel_step * max(|z_j|, 1)`: 10 map evaluations, error
    /// `O(h^2) + O(tol / h)`.
    pub fn jacobian_fd(&mut self, z: &[f64; 5], rel_step: f64) -> Result<Mat5, StepFailure> {
        let mut jac = Mat5::zeros();
        for j in 0..5 {
            let h = rel_step * z[j].abs().max(1.0);
            let mut zp = *z;
            let mut zm = *z;
            zp[j] += h;
            zm[j] -= h;
            let fp = self.eval(&zp)?;
            let fm = self.eval(&zm)?;
            for i in 0..5 {
                jac[(i, j)] = (fp[i] - fm[i]) / (2.0 * h);
            }
        }
        Ok(jac)
    }

    /// `DP(z)` by fourth-order central differences,
    /// `(8 (P(z + h) - P(z - h)) - (P(z + 2h) - P(z - 2h))) / (12 h)`, with
    /// `h_j = rel_step * max(|z_j|, 1)`: 20 map evaluations, truncation error
    /// `O(h^4)`. Used to check the variational Jacobian independently.
    pub fn jacobian_fd4(&mut self, z: &[f64; 5], rel_step: f64) -> Result<Mat5, StepFailure> {
        let mut jac = Mat5::zeros();
        for j in 0..5 {
            let h = rel_step * z[j].abs().max(1.0);
            let at = |map: &mut Self, k: f64| {
                let mut zz = *z;
                zz[j] += k * h;
                map.eval(&zz)
            };
            let (p1, m1, p2, m2) = (at(self, 1.0)?, at(self, -1.0)?, at(self, 2.0)?, at(self, -2.0)?);
            for i in 0..5 {
                jac[(i, j)] = (8.0 * (p1[i] - m1[i]) - (p2[i] - m2[i])) / (12.0 * h);
            }
        }
        Ok(jac)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn evaluations_are_pure_functions_of_z() {
        // P(z) from a fresh map and from a map that has evaluated P at other
        // states first (which used to leave a step-size hint behind) agree
        // bit for bit; so do Jacobians.
        let params = Params::default();
        for rtol in [1e-6, 1e-10] {
            let opts = SimOptions::with_rtol(rtol);
            let z = SectionState::default().to_array();
            let fresh = StepMap::new(&params, &opts).unwrap().eval(&z).unwrap();
            let mut used = StepMap::new(&params, &opts).unwrap();
            for dz in [0.003, -0.02, 0.05] {
                let mut other = z;
                other[1] += dz;
                other[0] -= 0.1 * dz;
                let _ = used.eval(&other);
            }
            let _ = used.jacobian_variational(&[0.985, 1.1, 0.01, z[3], 0.02]);
            let again = used.eval(&z).unwrap();
            for i in 0..5 {
                assert_eq!(fresh[i].to_bits(), again[i].to_bits(), "rtol {rtol}, component {i}");
            }
            let (p1, j1) = StepMap::new(&params, &opts).unwrap().jacobian_variational(&z).unwrap();
            let (p2, j2) = used.jacobian_variational(&z).unwrap();
            assert_eq!(p1.map(f64::to_bits), p2.map(f64::to_bits));
            assert_eq!(j1.map(f64::to_bits), j2.map(f64::to_bits));
            let f1 = StepMap::new(&params, &opts).unwrap().jacobian_fd(&z, 1e-5).unwrap();
            let f2 = used.jacobian_fd(&z, 1e-5).unwrap();
            assert_eq!(f1.map(f64::to_bits), f2.map(f64::to_bits));
        }
    }
}
