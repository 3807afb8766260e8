//! The step map `P` on the mid-stance section and its Jacobian by central
//! finite differences.

use fmch_model::{Model, NoObserver, ParamError, Params, SectionState, SimOptions, Stats, Step, StepFailure, step};

/// The Poincaré (step) map `z -> P(z)` of one parameter set, counting its
/// evaluations.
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
    pub(crate) h_hint: Option<f64>,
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
            h_hint: None,
        })
    }

    /// One step from `z`: the full step record or the failure.
    pub fn step(&mut self, z: &SectionState) -> Result<Step, StepFailure> {
        self.evaluations += 1;
        let r = step(&self.model, &self.opts, z, self.h_hint, &mut self.stats, &mut NoObserver);
        if let Ok(s) = &r {
            self.h_hint = Some(s.events.h_next);
        }
        r
    }

    /// `P(z)` as an array `[y_h, vx, vy, phi, dphi]`.
    pub fn eval(&mut self, z: &[f64; 5]) -> Result<[f64; 5], StepFailure> {
        self.step(&SectionState::from_array(*z)).map(|s| s.next.to_array())
    }

    /// `DP(z)` by central differences, column `j` with step
    /// `h_j = rel_step * max(|z_j|, 1)`: 10 map evaluations, error
    /// `O(h^2) + O(tol / h)`.
    pub fn jacobian_fd(&mut self, z: &[f64; 5], rel_step: f64) -> Result<[[f64; 5]; 5], StepFailure> {
        let mut jac = [[0.0; 5]; 5];
        for j in 0..5 {
            let h = rel_step * z[j].abs().max(1.0);
            let mut zp = *z;
            let mut zm = *z;
            zp[j] += h;
            zm[j] -= h;
            let fp = self.eval(&zp)?;
            let fm = self.eval(&zm)?;
            for i in 0..5 {
                jac[i][j] = (fp[i] - fm[i]) / (2.0 * h);
            }
        }
        Ok(jac)
    }

    /// `DP(z)` by fourth-order central differences,
    /// `(8 (P(z + h) - P(z - h)) - (P(z + 2h) - P(z - 2h))) / (12 h)`, with
    /// `h_j = rel_step * max(|z_j|, 1)`: 20 map evaluations, truncation error
    /// `O(h^4)`. Used to check the variational Jacobian independently.
    pub fn jacobian_fd4(&mut self, z: &[f64; 5], rel_step: f64) -> Result<[[f64; 5]; 5], StepFailure> {
        let mut jac = [[0.0; 5]; 5];
        for j in 0..5 {
            let h = rel_step * z[j].abs().max(1.0);
            let at = |map: &mut Self, k: f64| {
                let mut zz = *z;
                zz[j] += k * h;
                map.eval(&zz)
            };
            let (p1, m1, p2, m2) = (at(self, 1.0)?, at(self, -1.0)?, at(self, 2.0)?, at(self, -2.0)?);
            for i in 0..5 {
                jac[i][j] = (8.0 * (p1[i] - m1[i]) - (p2[i] - m2[i])) / (12.0 * h);
            }
        }
        Ok(jac)
    }
}
