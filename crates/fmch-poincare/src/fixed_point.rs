//! Periodic gaits as fixed points `P(z*) = z*` of the step map, by damped
//! Newton, and their Floquet multipliers.
//!
//! ## Why two formulations (`shared/MODEL.md`)
//!
//! With a zero hip rest angle the model is reversible and its symmetric
//! gaits form a one-parameter family parametrised by speed; `DP - I` is then
//! singular at every fixed point (its null vector points along the family),
//! and a 5-unknown Newton fails. The **family** formulation prescribes the
//! section speed `x' = v` and solves for `u = (y_h, y', phi, phi')`; the five
//! equations `P(z(u)) - z(u) = 0` are consistent but one is redundant, so
//! each Newton step is the least-squares solution (column-pivoted QR) of the
//! 5 x 4 system `(DP - I)[:, u] du = -(P(z) - z)`, and convergence is
//! judged on all five residuals. The **isolated** formulation is the plain
//! 5-unknown Newton, used when the symmetry is broken (`psi0 != 0`).
//!
//! Each Newton step is damped by a backtracking line search on the residual
//! 2-norm (Armijo constant 1e-4, up to [`LINE_SEARCH_HALVINGS`] halvings), which also backs off
//! when a trial state makes the step fail.

use crate::linalg::{eigen, eigenvalues, solve_least_squares, solve_square};
use crate::map::StepMap;
use crate::types::*;
use fmch_model::{FailureReason, HipKind, NoObserver, ParamError, Params, SectionState, StepFailure, walk};

/// Where Newton starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Seed {
    /// The paper's initial condition `(0.99, speed, 0, pi/2, 0)`, walked
    /// for [`FixedPointOptions::seed_steps`] steps first.
    Paper,
    /// A given state, walked for `seed_steps` steps first.
    State(SectionState),
    /// A converged neighbouring gait (e.g. at a nearby parameter point):
    /// used as it is, with its speed replaced by the requested one in the
    /// family formulation.
    Neighbour(SectionState),
}

/// Backtracking halvings of a Newton step before the line search gives up
/// (smallest step 1/256 of the full one).
pub const LINE_SEARCH_HALVINGS: usize = 8;

/// Whether the parameters make the model reversible, so that gaits come in a
/// family parametrised by speed.
pub fn has_gait_family(params: &Params) -> bool {
    match params.hip {
        HipKind::Fmch | HipKind::FmchGeneral | HipKind::Linear => params.psi0 == 0.0,
        HipKind::Vpp => params.gamma == 0.0,
        HipKind::None => true,
    }
}

/// The indices of the unknowns of a formulation in `z`.
fn unknowns(f: Formulation) -> &'static [usize] {
    match f {
        Formulation::Family => &[0, 2, 3, 4],
        Formulation::Isolated => &[0, 1, 2, 3, 4],
    }
}

/// The columns of the family unknowns `(y_h, y', phi, phi')` of `DP - I`
/// (5 x 4).
fn family_matrix(dp: &[[f64; 5]; 5]) -> [[f64; 4]; 5] {
    let idx = unknowns(Formulation::Family);
    std::array::from_fn(|i| std::array::from_fn(|k| dp[i][idx[k]] - if i == idx[k] { 1.0 } else { 0.0 }))
}

fn norm2(r: &[f64; 5]) -> f64 {
    r.iter().map(|x| x * x).sum::<f64>().sqrt()
}

fn max_abs(r: &[f64; 5]) -> f64 {
    r.iter().fold(0.0, |m, x| m.max(x.abs()))
}

fn residual(p: &[f64; 5], z: &[f64; 5]) -> [f64; 5] {
    std::array::from_fn(|i| p[i] - z[i])
}

impl FixedPointOptions {
    /// Checks the options; errors name the field and the allowed range.
    pub fn validate(&self, l0: f64) -> Result<(), ParamError> {
        let bad = |field: &str, value: f64, expected: &str| {
            Err(ParamError { field: field.into(), value, expected: expected.into() })
        };
        if !(self.tol > 0.0 && self.tol < 1.0) {
            return bad("tol", self.tol, "in (0, 1)");
        }
        if self.max_iter == 0 || self.max_iter > 1000 {
            return bad("max_iter", self.max_iter as f64, "in [1, 1000]");
        }
        if !(self.fd_step > 0.0 && self.fd_step < 0.1) {
            return bad("fd_step", self.fd_step, "in (0, 0.1)");
        }
        if self.seed_steps > 10_000 {
            return bad("seed_steps", self.seed_steps as f64, "in [0, 10000]");
        }
        if self.probe_steps > 100_000 {
            return bad("probe_steps", self.probe_steps as f64, "in [0, 100000]");
        }
        if !(self.walk_rtol > 0.0 && self.walk_rtol <= 0.1) {
            return bad("walk_rtol", self.walk_rtol, "in (0, 0.1]");
        }
        if !(self.stability_margin >= 0.0 && self.stability_margin < 1.0) {
            return bad("stability_margin", self.stability_margin, "in [0, 1)");
        }
        self.sim.validate(l0)
    }
}

/// The outcome of the Newton iteration alone (before multipliers).
#[derive(Debug, Clone, PartialEq)]
pub struct NewtonRun {
    /// How it ended.
    pub status: NewtonStatus,
    /// Last iterate.
    pub z: [f64; 5],
    /// `P(z) - z` at the last iterate (plain map), when it could be evaluated.
    pub residuals: Option<[f64; 5]>,
    /// Iterations (Jacobian evaluations).
    pub iterations: usize,
    /// Max-norm of the residual at each iterate, starting with the seed.
    pub history: Vec<f64>,
    /// `DP` at the last iterate, when computed there.
    pub jacobian: Option<[[f64; 5]; 5]>,
}

fn jacobian(
    map: &mut StepMap,
    z: &[f64; 5],
    opts: &FixedPointOptions,
) -> Result<([f64; 5], [[f64; 5]; 5]), StepFailure> {
    match opts.jacobian {
        JacobianMethod::Variational => map.jacobian_variational(z),
        JacobianMethod::FiniteDifference => {
            let p = map.eval(z)?;
            Ok((p, map.jacobian_fd(z, opts.fd_step)?))
        }
    }
}

/// Damped Newton on `P(z) - z = 0` from `z0` in the given formulation.
pub fn newton(map: &mut StepMap, z0: [f64; 5], formulation: Formulation, opts: &FixedPointOptions) -> NewtonRun {
    let idx = unknowns(formulation);
    let mut z = z0;
    let mut history = Vec::new();
    let run = |status, z: [f64; 5], residuals, iterations, history, jacobian| NewtonRun {
        status,
        z,
        residuals,
        iterations,
        history,
        jacobian,
    };
    // The residual at the seed (plain map).
    let mut r = match map.eval(&z) {
        Ok(p) => residual(&p, &z),
        Err(f) => {
            return run(NewtonStatus::StepFailed(f.reason), z, None, 0, history, None);
        }
    };
    history.push(max_abs(&r));
    for iter in 0..opts.max_iter {
        if max_abs(&r) < opts.tol {
            return run(NewtonStatus::Converged, z, Some(r), iter, history, None);
        }
        let (_, dp) = match jacobian(map, &z, opts) {
            Ok(j) => j,
            Err(f) => {
                return run(NewtonStatus::StepFailed(f.reason), z, Some(r), iter, history, None);
            }
        };
        let neg_r: [f64; 5] = std::array::from_fn(|i| -r[i]);
        let delta: Option<Vec<f64>> = match formulation {
            Formulation::Family => solve_least_squares(&family_matrix(&dp), &neg_r).map(|d| d.to_vec()),
            Formulation::Isolated => {
                let a: [[f64; 5]; 5] =
                    std::array::from_fn(|i| std::array::from_fn(|j| dp[i][j] - if i == j { 1.0 } else { 0.0 }));
                solve_square(&a, &neg_r).map(|d| d.to_vec())
            }
        };
        let Some(delta) = delta else {
            return run(NewtonStatus::Singular, z, Some(r), iter + 1, history, Some(dp));
        };
        // Backtracking line search on |r|_2.
        let n0 = norm2(&r);
        let mut alpha = 1.0;
        let mut accepted = None;
        let mut last_failure: Option<FailureReason> = None;
        for _ in 0..LINE_SEARCH_HALVINGS {
            let mut zt = z;
            for (k, &i) in idx.iter().enumerate() {
                zt[i] += alpha * delta[k];
            }
            match map.eval(&zt) {
                Ok(p) => {
                    let rt = residual(&p, &zt);
                    if norm2(&rt) <= (1.0 - 1e-4 * alpha) * n0 || max_abs(&rt) < opts.tol {
                        accepted = Some((zt, rt));
                        break;
                    }
                }
                Err(f) => last_failure = Some(f.reason),
            }
            alpha *= 0.5;
        }
        match accepted {
            Some((zt, rt)) => {
                z = zt;
                r = rt;
                history.push(max_abs(&r));
            }
            None => {
                let status = match last_failure {
                    Some(reason) => NewtonStatus::StepFailed(reason),
                    None => NewtonStatus::Singular,
                };
                return run(status, z, Some(r), iter + 1, history, Some(dp));
            }
        }
    }
    let status = if max_abs(&r) < opts.tol { NewtonStatus::Converged } else { NewtonStatus::MaxIterations };
    run(status, z, Some(r), opts.max_iter, history, None)
}

/// The tangent of the gait family at a fixed point, normalised to
/// `t_vx = 1`: along the family `P(z*(v)) = z*(v)`, so `DP t = t`, i.e. the
/// least-squares solution of `(DP - I)[:, u] t_u = -(DP - I)[:, vx]`.
pub fn family_tangent(dp: &[[f64; 5]; 5]) -> Option<[f64; 5]> {
    let idx = unknowns(Formulation::Family);
    let b: [f64; 5] = std::array::from_fn(|i| -(dp[i][1] - if i == 1 { 1.0 } else { 0.0 }));
    let tu = solve_least_squares(&family_matrix(dp), &b)?;
    let mut t = [0.0; 5];
    t[1] = 1.0;
    for (k, &i) in idx.iter().enumerate() {
        t[i] = tu[k];
    }
    Some(t)
}

/// All multipliers of `DP` by decreasing modulus, the trivial one (family
/// formulation: the multiplier whose eigenvector is most nearly parallel to
/// the family tangent [`family_tangent`]; it is 1 up to integration error)
/// and the largest modulus of the others.
pub fn floquet_multipliers(
    dp: &[[f64; 5]; 5],
    formulation: Formulation,
) -> Option<([Multiplier; 5], Option<Multiplier>, f64)> {
    let all = eigenvalues(dp)?;
    match formulation {
        Formulation::Isolated => Some((all, None, all.iter().map(Multiplier::abs).fold(0.0, f64::max))),
        Formulation::Family => {
            let pairs = eigen(dp)?;
            let t = family_tangent(dp)?;
            let tn = t.iter().map(|x| x * x).sum::<f64>().sqrt();
            let align = |v: &[(f64, f64); 5]| {
                let (re, im) = v.iter().zip(&t).fold((0.0, 0.0), |(a, b), ((vr, vi), ti)| (a + vr * ti, b + vi * ti));
                re.hypot(im) / tn
            };
            let (k, _) =
                pairs.iter().enumerate().map(|(k, (_, v))| (k, align(v))).max_by(|a, b| a.1.total_cmp(&b.1))?;
            let trivial = pairs[k].0;
            let rest = pairs.iter().enumerate().filter(|(j, _)| *j != k).map(|(_, (m, _))| m.abs()).fold(0.0, f64::max);
            Some((all, Some(trivial), rest))
        }
    }
}

/// A walk from a seed, extended step by step: the evidence of a failed
/// solve.
#[derive(Debug, Clone, Copy)]
struct Probe {
    start: SectionState,
    end: SectionState,
    steps: usize,
    failure: Option<FailureReason>,
}

impl Probe {
    fn new(z: SectionState) -> Self {
        Self { start: z, end: z, steps: 0, failure: None }
    }
    /// Walks up to `n` more steps unless the walk already failed.
    fn extend(&mut self, map: &mut StepMap, n: usize) {
        for _ in 0..n {
            if self.failure.is_some() {
                return;
            }
            match map.step(&self.end) {
                Ok(s) => {
                    self.end = s.next;
                    self.steps += 1;
                }
                Err(f) => self.failure = Some(f.reason),
            }
        }
    }
    /// Steps survived, the failure, and the mean change of the section speed
    /// per step (`NaN` when not one step was survived).
    fn evidence(&self) -> NoFixedPointEvidence {
        let drift = if self.steps > 0 { (self.end.vx - self.start.vx) / self.steps as f64 } else { f64::NAN };
        NoFixedPointEvidence { steps_survived: self.steps, failure: self.failure, speed_drift_per_step: drift }
    }
}

/// Walks from `z` for `n` steps with the map's options: the steps survived,
/// the failure, and the mean change of the section speed per step.
pub fn probe(map: &mut StepMap, z: &SectionState, n: usize) -> NoFixedPointEvidence {
    let mut p = Probe::new(*z);
    p.extend(map, n);
    p.evidence()
}

/// Finds a periodic gait at section speed `speed` (m/s; in the isolated
/// formulation only the starting guess).
///
/// Parameters and options are validated first (an invalid value is an
/// error). Everything else, including "no gait here", is a [`FixedPoint`]
/// with its [`NewtonStatus`] and, when not converged, the evidence of a probe
/// walk from the seed.
pub fn find_fixed_point(
    params: &Params,
    speed: f64,
    seed: &Seed,
    opts: &FixedPointOptions,
) -> Result<FixedPoint, ParamError> {
    params.validate()?;
    opts.validate(params.l0)?;
    if !(speed.is_finite() && speed > 0.0 && speed < 20.0) {
        return Err(ParamError { field: "speed".into(), value: speed, expected: "in (0, 20) m/s".into() });
    }
    let mut map = StepMap::new(params, &opts.sim)?;
    let mut walk_sim = opts.sim;
    walk_sim.integrator.rtol = opts.walk_rtol.max(opts.sim.integrator.rtol);
    walk_sim.integrator.atol = opts.walk_rtol.max(opts.sim.integrator.atol);
    let mut walker = StepMap::new(params, &walk_sim)?;
    let formulation = match opts.mode {
        FixedPointMode::Family => Formulation::Family,
        FixedPointMode::Isolated => Formulation::Isolated,
        FixedPointMode::Auto if has_gait_family(params) => Formulation::Family,
        FixedPointMode::Auto => Formulation::Isolated,
    };
    // Seeding.
    let (mut z, walk_steps) = match *seed {
        Seed::Paper => (SectionState { vx: speed, ..SectionState::default() }, opts.seed_steps),
        Seed::State(z) => (z, opts.seed_steps),
        Seed::Neighbour(z) => (z, 0),
    };
    if formulation == Formulation::Family || matches!(seed, Seed::Paper) {
        z.vx = speed;
    }
    let seed_state = z;
    // Walk towards the gait; a walk that fails (an unstable gait, or a
    // small basin) falls back to the seed itself. The walk is also the
    // start of the probe that documents a failed solve.
    let mut walked = Probe::new(seed_state);
    walked.extend(&mut walker, walk_steps);
    let mut z = if walked.failure.is_some() { seed_state } else { walked.end };
    if formulation == Formulation::Family {
        z.vx = speed;
    }
    let run = newton(&mut map, z.to_array(), formulation, opts);
    let mut out = FixedPoint {
        status: run.status,
        formulation,
        z: SectionState::from_array(run.z),
        residuals: run.residuals.unwrap_or([f64::NAN; 5]),
        residual: run.residuals.map(|r| max_abs(&r)).unwrap_or(f64::NAN),
        iterations: run.iterations,
        map_evaluations: 0,
        rhs_evaluations: 0,
        multipliers: [Multiplier::default(); 5],
        trivial_multiplier: None,
        max_nontrivial: f64::NAN,
        stable: false,
        metrics: None,
        evidence: None,
    };
    if run.status == NewtonStatus::Converged {
        match jacobian(&mut map, &run.z, opts) {
            Ok((_, dp)) => match floquet_multipliers(&dp, formulation) {
                Some((m, trivial, max_nt)) => {
                    out.multipliers = m;
                    out.trivial_multiplier = trivial;
                    out.max_nontrivial = max_nt;
                    out.stable = max_nt < 1.0 - opts.stability_margin;
                }
                None => out.status = NewtonStatus::Singular,
            },
            Err(f) => out.status = NewtonStatus::StepFailed(f.reason),
        }
        if let Ok(w) = walk(params, &opts.sim, &out.z, 1, &mut NoObserver) {
            out.metrics = w.steps.first().map(|s| s.metrics);
        }
    }
    if out.status != NewtonStatus::Converged {
        walked.extend(&mut walker, opts.probe_steps.saturating_sub(walked.steps));
        out.evidence = Some(walked.evidence());
    }
    out.map_evaluations = map.evaluations + map.variational_evaluations + walker.evaluations;
    out.rhs_evaluations = map.stats.rhs_evals + walker.stats.rhs_evals;
    Ok(out)
}
