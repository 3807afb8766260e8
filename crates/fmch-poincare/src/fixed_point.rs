//! Periodic gaits as fixed points `P(z*) = z*` of the step map, by damped
//! Newton, and their Floquet multipliers.
//!
//! ## Why two formulations (`docs/model.md`)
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

use crate::linalg::{Mat5, eigen, solve_least_squares, solve_square};
use crate::map::StepMap;
use crate::types::*;
use fmch_model::{FailureReason, HipKind, NoObserver, ParamError, Params, SectionState, StepFailure, walk};
use nalgebra::{SMatrix, SVector};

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

/// Line-search trials per iteration of a multi-start Newton (one given an
/// `abandon` threshold, [`newton_abandoning`]: the grid starts' loose
/// Newton): the full step and five halvings (smallest step 1/32 of the full
/// one). A start whose line search finds no acceptable step among them is
/// given up: near a gait the full Newton step is accepted. On the sweep
/// bench's box, 3731 of the 4424 iterations of the grid starts that
/// converged took the full step and one needed more than five halvings,
/// while the starts that did not converge spent 134k plain evaluations
/// (95 % of the grid starts' plain evaluations), mostly on long runs of
/// halvings that went nowhere. Four trials lost a gait on paper-table2 (a chunk of 17 points
/// found from one grid start); six lose none there.
pub const MULTISTART_LINE_SEARCH_TRIALS: usize = 6;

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
fn family_matrix(dp: &Mat5) -> SMatrix<f64, 5, 4> {
    let a = dp - Mat5::identity();
    let idx = unknowns(Formulation::Family);
    SMatrix::from_fn(|i, k| a[(i, idx[k])])
}

/// The 2-norm of a residual; infinite when any component is not finite, so
/// that a NaN can never pass a comparison that decides a verdict.
fn norm2(r: &[f64; 5]) -> f64 {
    if r.iter().all(|x| x.is_finite()) { r.iter().map(|x| x * x).sum::<f64>().sqrt() } else { f64::INFINITY }
}

/// The largest |component| of a residual; infinite when any component is
/// not finite (`f64::max` would skip a NaN and let it count as converged).
pub fn max_abs(r: &[f64; 5]) -> f64 {
    r.iter().fold(0.0, |m: f64, x| if x.is_finite() { m.max(x.abs()) } else { f64::INFINITY })
}

/// The largest modulus of some multipliers; infinite when any is not finite
/// (a NaN multiplier never leaves a gait "stable").
pub fn max_modulus<'a>(m: impl IntoIterator<Item = &'a Multiplier>) -> f64 {
    m.into_iter().map(Multiplier::abs).fold(0.0, |a: f64, x| if x.is_finite() { a.max(x) } else { f64::INFINITY })
}

/// `P(z) - z` from `p = P(z)`.
pub(crate) fn residual(p: &[f64; 5], z: &[f64; 5]) -> [f64; 5] {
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
    /// `DP` at the last iterate, when computed there (isolated formulation
    /// only: the family formulation's Newton computes only the columns of
    /// its unknowns).
    pub jacobian: Option<Mat5>,
}

fn jacobian(map: &mut StepMap, z: &[f64; 5], opts: &FixedPointOptions) -> Result<([f64; 5], Mat5), StepFailure> {
    match opts.jacobian {
        JacobianMethod::Variational => map.jacobian_variational(z),
        JacobianMethod::FiniteDifference => {
            let p = map.eval(z)?;
            Ok((p, map.jacobian_fd(z, opts.fd_step)?))
        }
    }
}

/// The family formulation's Newton matrix `(DP - I)[:, u]` (5 x 4, `u =
/// (y_h, y', phi, phi')`) at `z`: with the variational method from the
/// four sensitivity columns alone ([`StepMap::sensitivities`], the same
/// columns as the full `DP` bit for bit, at four fifths of the derivative
/// work; the `x'` column is not an unknown), else from the full `DP`.
fn family_newton_matrix(
    map: &mut StepMap,
    z: &[f64; 5],
    opts: &FixedPointOptions,
) -> Result<SMatrix<f64, 5, 4>, StepFailure> {
    let idx = unknowns(Formulation::Family);
    match opts.jacobian {
        JacobianMethod::Variational => {
            let (_, cols) = map.sensitivities::<4, 35>(z, [idx[0], idx[1], idx[2], idx[3]])?;
            // `DP - I` column by column, as `family_matrix` forms it.
            Ok(SMatrix::from_fn(|i, k| cols[(i, k)] - if i == idx[k] { 1.0 } else { 0.0 }))
        }
        JacobianMethod::FiniteDifference => jacobian(map, z, opts).map(|(_, dp)| family_matrix(&dp)),
    }
}

/// Damped Newton on `P(z) - z = 0` from `z0` in the given formulation.
pub fn newton(map: &mut StepMap, z0: [f64; 5], formulation: Formulation, opts: &FixedPointOptions) -> NewtonRun {
    newton_abandoning(map, z0, formulation, opts, None, &[])
}

/// Whether `z` is within `tol` of `g` in every component, relative to
/// `max(1, |g_i|)`.
fn near(z: &[f64; 5], g: &[f64; 5], tol: f64) -> bool {
    z.iter().zip(g).all(|(a, b)| (a - b).abs() <= tol * b.abs().max(1.0))
}

/// Distance (relative, per component) within which a multi-start Newton
/// iterate is taken to be converging to a gait already known, and is
/// stopped ([`NewtonStatus::Abandoned`]).
pub const KNOWN_GAIT_TOL: f64 = 1e-4;

/// [`newton`], abandoned ([`NewtonStatus::Abandoned`]) when after half of
/// `opts.max_iter` iterations the residual is still above `abandon` (a
/// start that is not converging quadratically near a gait is not worth the
/// remaining iterations of a multi-start search), or when an iterate after
/// the first comes within [`KNOWN_GAIT_TOL`] of one of the `known` gaits (it
/// would find that gait again). A multi-start run (`abandon` given) also has
/// at most [`MULTISTART_LINE_SEARCH_TRIALS`] line-search trials per
/// iteration instead of [`LINE_SEARCH_HALVINGS`]: when none is accepted it
/// ends [`NewtonStatus::StepFailed`] if a trial's step failed, else
/// [`NewtonStatus::Abandoned`].
pub fn newton_abandoning(
    map: &mut StepMap,
    z0: [f64; 5],
    formulation: Formulation,
    opts: &FixedPointOptions,
    abandon: Option<f64>,
    known: &[[f64; 5]],
) -> NewtonRun {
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
        let heading_to_known = iter > 0 && known.iter().any(|g| near(&z, g, KNOWN_GAIT_TOL));
        if heading_to_known || abandon.is_some_and(|a| iter >= opts.max_iter.div_ceil(2) && max_abs(&r) > a) {
            return run(NewtonStatus::Abandoned, z, Some(r), iter, history, None);
        }
        let neg_r = -SVector::from(r);
        // The family formulation needs only the columns of its unknowns
        // ([`family_newton_matrix`]).
        let step = match formulation {
            Formulation::Family => family_newton_matrix(map, &z, opts)
                .map(|a| (solve_least_squares(&a, &neg_r).map(|d| d.as_slice().to_vec()), None)),
            Formulation::Isolated => jacobian(map, &z, opts).map(|(_, dp)| {
                (solve_square(&(dp - Mat5::identity()), &neg_r).map(|d| d.as_slice().to_vec()), Some(dp))
            }),
        };
        let (delta, dp) = match step {
            Ok(s) => s,
            Err(f) => {
                return run(NewtonStatus::StepFailed(f.reason), z, Some(r), iter, history, None);
            }
        };
        let Some(delta) = delta else {
            return run(NewtonStatus::Singular, z, Some(r), iter + 1, history, dp);
        };
        // Backtracking line search on |r|_2.
        let n0 = norm2(&r);
        let mut alpha = 1.0;
        let mut accepted = None;
        let mut last_failure: Option<FailureReason> = None;
        let trials = if abandon.is_some() { MULTISTART_LINE_SEARCH_TRIALS } else { LINE_SEARCH_HALVINGS };
        for _ in 0..trials {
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
                    None if trials < LINE_SEARCH_HALVINGS => NewtonStatus::Abandoned,
                    None => NewtonStatus::LineSearchFailed,
                };
                return run(status, z, Some(r), iter + 1, history, dp);
            }
        }
    }
    let status = if max_abs(&r) < opts.tol { NewtonStatus::Converged } else { NewtonStatus::MaxIterations };
    run(status, z, Some(r), opts.max_iter, history, None)
}

/// The tangent of the gait family at a fixed point, normalised to
/// `t_vx = 1`: along the family `P(z*(v)) = z*(v)`, so `DP t = t`, i.e. the
/// least-squares solution of `(DP - I)[:, u] t_u = -(DP - I)[:, vx]`.
pub fn family_tangent(dp: &Mat5) -> Option<[f64; 5]> {
    let idx = unknowns(Formulation::Family);
    let b = -(dp - Mat5::identity()).column(1);
    let tu = solve_least_squares(&family_matrix(dp), &b)?;
    let mut t = [0.0; 5];
    t[1] = 1.0;
    for (k, &i) in idx.iter().enumerate() {
        t[i] = tu[k];
    }
    Some(t)
}

/// A multiplier along the family counts as the trivial one only when it is
/// within this of 1 (`docs/model.md`: about 1e-8 at the solver's tolerances).
/// Beyond it the gait is flagged ([`FixedPoint::trivial_suspect`]) and the
/// stability verdict takes all five multipliers into account.
pub const TRIVIAL_MULTIPLIER_TOL: f64 = 1e-6;

/// The Floquet multipliers of a fixed point, all from one eigen-decomposition.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Multipliers {
    /// All five, by decreasing modulus (ties by decreasing real part, then
    /// imaginary part).
    pub all: [Multiplier; 5],
    /// Index into `all` of the multiplier along the family (family
    /// formulation only).
    pub trivial: Option<usize>,
    /// Largest modulus of the others (infinite when any is not finite).
    pub max_nontrivial: f64,
}

/// All multipliers of `DP` by decreasing modulus, the trivial one (family
/// formulation: the multiplier whose eigenvector is most nearly parallel to
/// the family tangent [`family_tangent`]; it is 1 up to integration error)
/// and the largest modulus of the others. One decomposition gives all of
/// them, so the trivial one is identified by its index, never by comparing
/// floats of two solves.
pub fn floquet_multipliers(dp: &Mat5, formulation: Formulation) -> Option<Multipliers> {
    match formulation {
        Formulation::Isolated => {
            let all = sorted_eigen(dp)?.map(|(m, _)| m);
            Some(Multipliers { all, trivial: None, max_nontrivial: max_modulus(&all) })
        }
        Formulation::Family => multipliers_along(dp, &family_tangent(dp)?),
    }
}

/// The eigenpairs of `DP` by decreasing modulus (ties by decreasing real
/// part, then imaginary part); `None` when `DP` is not finite or the
/// decomposition fails.
fn sorted_eigen(dp: &Mat5) -> Option<[(Multiplier, crate::linalg::ComplexVector<5>); 5]> {
    if !dp.iter().all(|x| x.is_finite()) {
        return None;
    }
    let mut pairs = eigen(dp)?;
    pairs.sort_by(|(x, _), (y, _)| y.abs().total_cmp(&x.abs()).then(y.re.total_cmp(&x.re)).then(y.im.total_cmp(&x.im)));
    pairs.try_into().ok()
}

/// The multipliers of `DP` with the trivial one the multiplier whose
/// eigenvector is most nearly parallel to the family direction `t` (in `z`
/// order, any normalisation): [`floquet_multipliers`] with the tangent
/// normalised to `t_vx = 1`, and the continuation at a fold with its unit
/// tangent.
pub(crate) fn multipliers_along(dp: &Mat5, t: &[f64; 5]) -> Option<Multipliers> {
    let pairs = sorted_eigen(dp)?;
    let all = pairs.map(|(m, _)| m);
    let align = |v: &[(f64, f64); 5]| {
        let (re, im) = v.iter().zip(t).fold((0.0, 0.0), |(a, b), ((vr, vi), ti)| (a + vr * ti, b + vi * ti));
        re.hypot(im)
    };
    let (k, _) = pairs.iter().enumerate().map(|(k, (_, v))| (k, align(v))).max_by(|a, b| a.1.total_cmp(&b.1))?;
    let rest = max_modulus(all.iter().enumerate().filter(|(j, _)| *j != k).map(|(_, m)| m));
    Some(Multipliers { all, trivial: Some(k), max_nontrivial: rest })
}

/// A walk from a seed, extended step by step: the evidence of a failed
/// solve.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Probe {
    pub(crate) start: SectionState,
    pub(crate) end: SectionState,
    pub(crate) steps: usize,
    pub(crate) failure: Option<FailureReason>,
}

impl Probe {
    pub(crate) fn new(z: SectionState) -> Self {
        Self { start: z, end: z, steps: 0, failure: None }
    }
    /// Walks up to `n` more steps unless the walk already failed.
    pub(crate) fn extend(&mut self, map: &mut StepMap, n: usize) {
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
    pub(crate) fn evidence(&self) -> NoFixedPointEvidence {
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

impl FixedPoint {
    /// The result of a Newton run before multipliers: its status, last
    /// iterate and residuals; no multipliers, metrics or evidence yet.
    pub fn from_run(run: &NewtonRun, formulation: Formulation) -> Self {
        FixedPoint {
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
            trivial_index: None,
            trivial_deviation: None,
            trivial_suspect: false,
            max_nontrivial: f64::NAN,
            stable: false,
            metrics: None,
            metrics_failure: None,
            evidence: None,
        }
    }
}

/// The gait descriptors of one walked step from `z`, or why that step
/// failed.
pub(crate) fn descriptors(
    params: &Params,
    sim: &fmch_model::SimOptions,
    z: &SectionState,
    stats: &mut fmch_model::Stats,
) -> (Option<fmch_model::StepMetrics>, Option<FailureReason>) {
    match walk(params, sim, z, 1, &mut NoObserver) {
        Ok(w) => {
            stats.add(&w.stats);
            match (w.steps.first(), w.failure) {
                (Some(s), _) => (Some(s.metrics), None),
                (None, Some((_, f))) => (None, Some(f.reason)),
                (None, None) => (None, None),
            }
        }
        Err(_) => (None, None),
    }
}

/// Checks a requested section speed.
pub(crate) fn validate_speed(speed: f64) -> Result<(), ParamError> {
    if !(speed.is_finite() && speed > 0.0 && speed < 20.0) {
        return Err(ParamError { field: "speed".into(), value: speed, expected: "in (0, 20) m/s".into() });
    }
    Ok(())
}

/// The formulation that `opts.mode` selects for `params`.
pub fn formulation_for(params: &Params, mode: FixedPointMode) -> Formulation {
    match mode {
        FixedPointMode::Family => Formulation::Family,
        FixedPointMode::Isolated => Formulation::Isolated,
        FixedPointMode::Auto if has_gait_family(params) => Formulation::Family,
        FixedPointMode::Auto => Formulation::Isolated,
    }
}

/// The solver of one parameter set: the step map at the solve's tolerance,
/// a walker at the looser walk tolerance, and the options. Reused by every
/// solve of a gait search, so that work counts add up.
#[derive(Debug, Clone)]
pub struct Solver {
    /// The validated parameters.
    pub params: Params,
    /// The options.
    pub opts: FixedPointOptions,
    /// The formulation of every solve.
    pub formulation: Formulation,
    /// The map at the solve's tolerance.
    pub map: StepMap,
    /// The map at the walk tolerance (seed walks, probes, screening).
    pub walker: StepMap,
    /// Jacobians at converged solves (for their multipliers) so far.
    pub multiplier_jacobians: usize,
    /// Descriptor steps (one walked step with metrics per converged solve)
    /// so far, and their integration work.
    pub descriptor_steps: usize,
    /// The integration work of the descriptor steps.
    pub descriptor_stats: fmch_model::Stats,
}

impl Solver {
    /// Validates the parameters and options.
    pub fn new(params: &Params, opts: &FixedPointOptions) -> Result<Self, ParamError> {
        params.validate()?;
        opts.validate(params.l0)?;
        let map = StepMap::new(params, &opts.sim)?;
        let walker = StepMap::new(params, &opts.sim.loosened(opts.walk_rtol))?;
        Ok(Self {
            params: *params,
            opts: *opts,
            formulation: formulation_for(params, opts.mode),
            map,
            walker,
            multiplier_jacobians: 0,
            descriptor_steps: 0,
            descriptor_stats: fmch_model::Stats::default(),
        })
    }

    /// Step-map evaluations so far (plain, augmented and walks).
    pub fn map_evaluations(&self) -> usize {
        self.map.all_evaluations() + self.walker.all_evaluations()
    }

    /// Right-hand-side evaluations so far.
    pub fn rhs_evaluations(&self) -> u64 {
        self.map.stats.rhs_evals + self.walker.stats.rhs_evals
    }

    /// One step of the walker from `z`: the next section state.
    pub fn walk_step(&mut self, z: &SectionState) -> Result<SectionState, StepFailure> {
        self.walker.step(z).map(|s| s.next)
    }

    /// Newton from `z0` (its speed replaced by `speed` in the family
    /// formulation), then, when converged, the multipliers and the gait
    /// descriptors. `map_evaluations`/`rhs_evaluations` count this solve
    /// only; `evidence` is left empty.
    pub fn solve(&mut self, z0: SectionState, speed: f64) -> FixedPoint {
        self.solve_abandoning(z0, speed, f64::INFINITY, &[])
    }

    /// A multi-start solve: Newton first on the walker's looser tolerance
    /// (residual tolerance `max(tol, 100 walk_rtol)`, abandoned as in
    /// [`Solver::solve_abandoning`]), and only when that converges the full
    /// solve from its result. A start that goes nowhere costs about half as
    /// much as at the solve's own tolerance.
    pub fn solve_screened(&mut self, z0: SectionState, speed: f64, abandon: f64, known: &[[f64; 5]]) -> FixedPoint {
        self.solve_screened_on(None, z0, speed, abandon, known)
    }

    /// [`Solver::solve_screened`] with the loose Newton on `loose_map` (of
    /// the same parameters, at a tolerance `rtol = atol` no tighter than the
    /// walker's; residual tolerance `max(tol, 100 rtol)`) instead of the
    /// walker; its evaluations count in the result's work.
    pub fn solve_screened_on(
        &mut self,
        loose_map: Option<&mut StepMap>,
        z0: SectionState,
        speed: f64,
        abandon: f64,
        known: &[[f64; 5]],
    ) -> FixedPoint {
        let (e0, r0) = (self.map_evaluations(), self.rhs_evaluations());
        let mut z = z0;
        if self.formulation == Formulation::Family {
            z.vx = speed;
        }
        let mut loose = self.opts;
        // The work on an outside map (the walker's is in the solver's counts).
        let mut extra = (0, 0);
        let run = {
            let external = loose_map.is_some();
            let map = match loose_map {
                Some(m) => m,
                None => &mut self.walker,
            };
            let rtol = map.opts.integrator.rtol.max(self.opts.walk_rtol);
            loose.tol = self.opts.tol.max(100.0 * rtol);
            let abandon_at = abandon.is_finite().then_some(abandon.max(loose.tol));
            let (m0, q0) = (map.all_evaluations(), map.stats.rhs_evals);
            let run = newton_abandoning(map, z.to_array(), self.formulation, &loose, abandon_at, known);
            if external {
                extra = (map.all_evaluations() - m0, map.stats.rhs_evals - q0);
            }
            run
        };
        // A loose solve that converged next to a known gait (the iterates
        // before it were checked by `newton_abandoning`, the converged one
        // was not) would only find that gait again: abandoned without the
        // full solve, its multipliers and descriptors.
        let known_again =
            run.status == NewtonStatus::Converged && known.iter().any(|g| near(&run.z, g, KNOWN_GAIT_TOL));
        let mut out = if known_again {
            let mut fp = FixedPoint::from_run(&run, self.formulation);
            fp.status = NewtonStatus::Abandoned;
            fp
        } else if run.status == NewtonStatus::Converged {
            let mut full = self.opts;
            full.max_iter = self.opts.max_iter.max(6);
            let saved = std::mem::replace(&mut self.opts, full);
            let mut fp = self.solve_abandoning(SectionState::from_array(run.z), speed, f64::INFINITY, known);
            self.opts = saved;
            fp.iterations += run.iterations;
            fp
        } else {
            FixedPoint::from_run(&run, self.formulation)
        };
        out.map_evaluations = self.map_evaluations() - e0 + extra.0;
        out.rhs_evaluations = self.rhs_evaluations() - r0 + extra.1;
        out
    }

    /// [`Solver::solve`] with Newton abandoned when the residual is above
    /// `abandon` after half of the iterations, or when an iterate comes
    /// within [`KNOWN_GAIT_TOL`] of a `known` gait ([`newton_abandoning`]).
    pub fn solve_abandoning(&mut self, z0: SectionState, speed: f64, abandon: f64, known: &[[f64; 5]]) -> FixedPoint {
        let (e0, r0) = (self.map_evaluations(), self.rhs_evaluations());
        let mut z = z0;
        if self.formulation == Formulation::Family {
            z.vx = speed;
        }
        let opts = self.opts;
        let abandon = abandon.is_finite().then_some(abandon);
        let run = newton_abandoning(&mut self.map, z.to_array(), self.formulation, &opts, abandon, known);
        let mut out = FixedPoint::from_run(&run, self.formulation);
        if run.status == NewtonStatus::Converged {
            self.multiplier_jacobians += 1;
            match jacobian(&mut self.map, &run.z, &opts) {
                Ok((_, dp)) => match floquet_multipliers(&dp, self.formulation) {
                    Some(m) => out.set_multipliers(&m, opts.stability_margin),
                    None => out.status = NewtonStatus::Singular,
                },
                Err(f) => out.status = NewtonStatus::StepFailed(f.reason),
            }
            self.descriptor_steps += 1;
            (out.metrics, out.metrics_failure) =
                descriptors(&self.params, &opts.sim, &out.z, &mut self.descriptor_stats);
            if out.status != NewtonStatus::Converged {
                out.stable = false;
            }
        }
        out.map_evaluations = self.map_evaluations() - e0;
        out.rhs_evaluations = self.rhs_evaluations() - r0;
        out
    }
}

/// Finds a periodic gait at section speed `speed` (m/s; in the isolated
/// formulation only the starting guess) by one Newton solve from one seed.
/// [`crate::search::search_gaits`] is the thorough search built on it.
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
    validate_speed(speed)?;
    let mut solver = Solver::new(params, opts)?;
    let formulation = solver.formulation;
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
    walked.extend(&mut solver.walker, walk_steps);
    let z = if walked.failure.is_some() { seed_state } else { walked.end };
    let mut out = solver.solve(z, speed);
    if out.status != NewtonStatus::Converged {
        walked.extend(&mut solver.walker, opts.probe_steps.saturating_sub(walked.steps));
        out.evidence = Some(walked.evidence());
    }
    out.map_evaluations = solver.map_evaluations();
    out.rhs_evaluations = solver.rhs_evaluations();
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn descriptors_say_why_their_step_failed() {
        // The paper's seed at 1 m/s walks (descriptors, no failure); a hip
        // at 0.5 l0 puts the swing foot below the ground at once (the walk's
        // own failure, compared with an independent walk call).
        let p = Params::default();
        let sim = fmch_model::SimOptions::default();
        let ok = SectionState { vx: 1.0, ..SectionState::default() };
        let (m, f) = descriptors(&p, &sim, &ok, &mut Default::default());
        assert!(m.is_some_and(|m| m.step_time > 0.0) && f.is_none());
        let low = SectionState { y_h: 0.5, ..ok };
        let want = walk(&p, &sim, &low, 1, &mut NoObserver).unwrap().failure.map(|(_, f)| f.reason);
        assert!(want.is_some());
        assert_eq!(descriptors(&p, &sim, &low, &mut Default::default()), (None, want));
    }

    #[test]
    fn nan_never_passes_a_verdict() {
        // f64::max skips NaN: a NaN component must make the residual
        // infinite, never small.
        assert_eq!(max_abs(&[1e-12, f64::NAN, 0.0, 0.0, 0.0]), f64::INFINITY);
        assert_eq!(max_abs(&[1e-12, 0.0, f64::INFINITY, 0.0, 0.0]), f64::INFINITY);
        assert_eq!(max_abs(&[1e-12, -3e-12, 0.0, 0.0, 0.0]), 3e-12);
        assert_eq!(norm2(&[f64::NAN; 5]), f64::INFINITY);
        let m = [Multiplier { re: 0.5, im: 0.0 }, Multiplier { re: f64::NAN, im: 0.0 }];
        assert_eq!(max_modulus(&m), f64::INFINITY);
        // A Jacobian holding NaN has no multipliers.
        let mut dp = Mat5::zeros();
        dp[(2, 3)] = f64::NAN;
        assert!(floquet_multipliers(&dp, Formulation::Family).is_none());
    }

    #[test]
    fn a_nan_multiplier_leaves_no_gait_stable() {
        let run = NewtonRun {
            status: NewtonStatus::Converged,
            z: [0.99, 1.0, 0.0, 1.5, 0.0],
            residuals: Some([0.0; 5]),
            iterations: 1,
            history: vec![],
            jacobian: None,
        };
        let mut fp = FixedPoint::from_run(&run, Formulation::Family);
        let one = Multiplier { re: 1.0, im: 0.0 };
        let half = Multiplier { re: 0.5, im: 0.0 };
        let nan = Multiplier { re: f64::NAN, im: 0.0 };
        let m = Multipliers { all: [one, half, half, half, half], trivial: Some(0), max_nontrivial: 0.5 };
        fp.set_multipliers(&m, 1e-6);
        assert!(fp.stable && !fp.trivial_suspect);
        let m = Multipliers {
            all: [one, nan, half, half, half],
            trivial: Some(0),
            max_nontrivial: max_modulus(&[nan, half, half, half]),
        };
        fp.set_multipliers(&m, 1e-6);
        assert!(!fp.stable);
        // A "trivial" multiplier far from 1 is flagged, and the verdict then
        // counts it: 1.01 is outside the unit circle.
        let off = Multiplier { re: 1.01, im: 0.0 };
        let m = Multipliers { all: [off, half, half, half, half], trivial: Some(0), max_nontrivial: 0.5 };
        fp.set_multipliers(&m, 1e-6);
        assert!(fp.trivial_suspect && !fp.stable);
        assert!((fp.trivial_deviation.unwrap() - 0.01).abs() < 1e-12);
    }

    #[test]
    fn the_trivial_multiplier_comes_from_the_same_decomposition() {
        // DP = diag(1, 0.5, 0.2, -0.3, 0.9) with the family along vx: the
        // tangent is e_vx and the trivial multiplier is the 1 at index 0 of
        // the sorted list (1, 0.9, 0.5, -0.3, 0.2).
        let dp = Mat5::from_diagonal(&SVector::from([0.5, 1.0, 0.2, -0.3, 0.9]));
        let m = floquet_multipliers(&dp, Formulation::Family).unwrap();
        let k = m.trivial.unwrap();
        assert_eq!((m.all[k].re, k), (1.0, 0));
        assert!((m.max_nontrivial - 0.9).abs() < 1e-12);
        assert!(floquet_multipliers(&dp, Formulation::Isolated).unwrap().trivial.is_none());
    }
}
