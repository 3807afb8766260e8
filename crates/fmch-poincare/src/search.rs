//! The gait search: every periodic gait of one parameter point at one speed
//! that a deterministic multi-start search finds, and, when it finds none,
//! what it tried.
//!
//! A single Newton solve from one seed (the walk from the paper's initial
//! condition) misses gaits that exist: its basin in the section coordinates
//! is small for some parameters, and a walk that survives may settle on the
//! family at another speed. The search therefore tries, in this fixed order:
//!
//! 1. **given seeds** ([`SeedSource::User`], [`SeedSource::Neighbour`],
//!    [`SeedSource::Flood`]): a user's seed (walked `seed_steps` steps
//!    first, falling back to the seed itself when that walk fails) and the
//!    gaits of neighbouring parameter points (used as they are);
//! 2. **the walk** ([`SeedSource::Walk`]): the paper's initial condition at
//!    the requested speed, walked `seed_steps` steps (solved at the walk
//!    tolerance first, then in full; stopped when heading for a gait the
//!    given seeds found);
//! 3. **drift** ([`SeedSource::Drift`], family formulation only): a walk
//!    that survives `probe_steps` steps but ends at another speed `v_w` has
//!    found the family there; solve at `v_w` from its end, then follow the
//!    family in speed (natural-parameter steps with halving) to the
//!    requested speed;
//! 4. **the seed grid** ([`SeedSource::Grid`]): `n_y_h x n_dphi` section
//!    states `(y_h, v, 0, pi/2, phi')` over [`SeedGrid`] (hip height
//!    0.9–0.99 `l0`, trunk rate ±1 rad/s by default). Each is screened by
//!    one step at [`SearchOptions::screen_rtol`]; those that survive are
//!    solved (a loose Newton at [`SearchOptions::grid_rtol`], then the full
//!    solve) in order of
//!    their one-step residual `|P(z) - z|_inf` (ties by grid index), at most
//!    [`SearchOptions::grid_starts`] of them, each Newton limited to
//!    [`SearchOptions::grid_max_iter`] iterations and abandoned when it has
//!    not reached [`SearchOptions::grid_abandon`] after half of them.
//!
//! Every converged solve whose gait differs from those already found
//! ([`same_gait`]) is a gait of the point. When none converges the outcome
//! says whether any seed took a step at all ([`SearchOutcome::Exhausted`])
//! or none did ([`SearchOutcome::NoStep`]: the model does not walk from any
//! state tried), with the counts of what was tried and the best failed
//! attempt (smallest final residual).
//!
//! Everything is deterministic: the same inputs give the same gaits in the
//! same order.

use crate::fixed_point::{Probe, Solver, max_abs, residual, validate_speed};
use crate::map::StepMap;
use crate::types::*;
use fmch_model::{FailureReason, ParamError, Params, SectionState};
use serde::{Deserialize, Serialize};
use std::f64::consts::FRAC_PI_2;

/// Where the Newton start of a gait came from (column `seed`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SeedSource {
    /// A seed the user gave (`--y-h`, ..., `[initial]`, a spec's `[seed]`).
    User,
    /// The gait of the previous point of a sweep's chunk.
    Neighbour,
    /// The gait of a grid neighbour along any sweep axis (the flood fill
    /// after a sweep's first pass).
    Flood,
    /// The paper's initial condition walked `seed_steps` steps.
    Walk,
    /// The family found by a drifting walk at another speed, continued to
    /// the requested one.
    Drift,
    /// A state of the seed grid.
    Grid,
}

impl SeedSource {
    /// Name in output tables.
    pub fn name(self) -> &'static str {
        match self {
            SeedSource::User => "user",
            SeedSource::Neighbour => "neighbour",
            SeedSource::Flood => "flood",
            SeedSource::Walk => "walk",
            SeedSource::Drift => "drift",
            SeedSource::Grid => "grid",
        }
    }
}

/// The grid of seed states `(y_h, v, 0, pi/2, phi')`: symmetric gaits have
/// `y' = 0` and `phi = pi/2` at mid-stance (`docs/model.md`), so the seeds span
/// the two remaining coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SeedGrid {
    /// Hip heights from `y_h[0] l0` to `y_h[1] l0`; default `[0.9, 0.99]`.
    pub y_h: [f64; 2],
    /// Number of hip heights (1 to 100; one means `y_h[0]`); default 7.
    pub n_y_h: usize,
    /// Trunk rates from `dphi[0]` to `dphi[1]`, rad/s; default `[-1, 1]`.
    pub dphi: [f64; 2],
    /// Number of trunk rates (1 to 100); default 9.
    pub n_dphi: usize,
}

impl Default for SeedGrid {
    fn default() -> Self {
        Self { y_h: [0.9, 0.99], n_y_h: 7, dphi: [-1.0, 1.0], n_dphi: 9 }
    }
}

fn lin(r: [f64; 2], n: usize, i: usize) -> f64 {
    if n <= 1 { r[0] } else { r[0] + (r[1] - r[0]) * i as f64 / (n - 1) as f64 }
}

impl SeedGrid {
    /// The seed states at speed `v`, hip height slowest.
    pub fn states(&self, l0: f64, v: f64) -> Vec<SectionState> {
        let mut out = Vec::with_capacity(self.n_y_h * self.n_dphi);
        for i in 0..self.n_y_h {
            for j in 0..self.n_dphi {
                out.push(SectionState {
                    y_h: lin(self.y_h, self.n_y_h, i) * l0,
                    vx: v,
                    vy: 0.0,
                    phi: FRAC_PI_2,
                    dphi: lin(self.dphi, self.n_dphi, j),
                });
            }
        }
        out
    }
}

/// Options of [`search_gaits`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SearchOptions {
    /// The Newton solves (`seed_steps`: the walk of user seeds and of the
    /// paper's seed; `probe_steps`: the length of the walk that decides
    /// drift and documents a failure).
    pub fixed_point: FixedPointOptions,
    /// The seed grid.
    pub grid: SeedGrid,
    /// Newton solves from grid seeds at most, best one-step residual first
    /// (0 turns the grid off); default 6.
    pub grid_starts: usize,
    /// Newton solves from grid seeds at most in the isolated formulation
    /// (`psi0 != 0`), where the symmetry is broken and gaits are rare
    /// (`docs/model.md`); default 2.
    pub grid_starts_isolated: usize,
    /// Relative (and absolute) integration tolerance of the one step that
    /// screens each grid seed (never tighter than `walk_rtol`): it decides
    /// only whether the seed survives a step and the order in which the
    /// survivors are solved, by one-step residual; default 1e-6.
    pub screen_rtol: f64,
    /// Relative (and absolute) integration tolerance of the loose Newton of
    /// a grid start (never tighter than `walk_rtol`), whose residual
    /// tolerance is `max(tol, 100 grid_rtol)`: 1e-4 by default, the
    /// abandonment threshold; a start that reaches it is polished by the
    /// full solve. Default 1e-6.
    pub grid_rtol: f64,
    /// Newton iterations of a grid start at most; default 12.
    pub grid_max_iter: usize,
    /// A grid start whose residual has not fallen below this after half of
    /// `grid_max_iter` iterations is abandoned; default 1e-4.
    pub grid_abandon: f64,
    /// Follow a drifting walk's family back to the requested speed; default
    /// true.
    pub drift: bool,
    /// Walk from the paper's seed (strategies 2 and 3); default true. Off,
    /// only the given seeds and the grid are tried (the sweep's flood fill
    /// retries a point from its neighbours' gaits alone).
    pub walk: bool,
    /// Keep searching the grid after a stable gait has been found; default
    /// false: the grid is searched while no stable gait is known (an
    /// unstable gait found first does not end the search, so a stable one
    /// elsewhere is still found), which halves the cost of points that walk.
    pub after_stable: bool,
}

impl Default for SearchOptions {
    fn default() -> Self {
        Self {
            fixed_point: FixedPointOptions { seed_steps: 10, ..FixedPointOptions::default() },
            grid: SeedGrid::default(),
            grid_starts: 6,
            grid_starts_isolated: 2,
            screen_rtol: 1e-6,
            grid_rtol: 1e-6,
            grid_max_iter: 12,
            grid_abandon: 1e-4,
            drift: true,
            walk: true,
            after_stable: false,
        }
    }
}

impl SearchOptions {
    /// Checks the options; errors name the field and the allowed range.
    pub fn validate(&self, l0: f64) -> Result<(), ParamError> {
        let bad = |field: &str, value: f64, expected: &str| {
            Err(ParamError { field: field.into(), value, expected: expected.into() })
        };
        let g = &self.grid;
        for (k, v) in [("seed_grid.y_h[0]", g.y_h[0]), ("seed_grid.y_h[1]", g.y_h[1])] {
            if !(v > 0.5 && v <= 1.0) {
                return bad(k, v, "in (0.5, 1] (a fraction of l0)");
            }
        }
        for (k, v) in [("seed_grid.dphi[0]", g.dphi[0]), ("seed_grid.dphi[1]", g.dphi[1])] {
            if !(v.is_finite() && v.abs() <= 10.0) {
                return bad(k, v, "in [-10, 10] rad/s");
            }
        }
        for (k, n) in [("seed_grid.n_y_h", g.n_y_h), ("seed_grid.n_dphi", g.n_dphi)] {
            if !(1..=100).contains(&n) {
                return bad(k, n as f64, "in [1, 100]");
            }
        }
        if self.grid_starts > 10_000 {
            return bad("grid_starts", self.grid_starts as f64, "in [0, 10000]");
        }
        if self.grid_starts_isolated > 10_000 {
            return bad("grid_starts_isolated", self.grid_starts_isolated as f64, "in [0, 10000]");
        }
        if !(self.screen_rtol > 0.0 && self.screen_rtol <= 0.1) {
            return bad("screen_rtol", self.screen_rtol, "in (0, 0.1]");
        }
        if !(self.grid_rtol > 0.0 && self.grid_rtol <= 0.01) {
            return bad("grid_rtol", self.grid_rtol, "in (0, 0.01]");
        }
        if !(1..=1000).contains(&self.grid_max_iter) {
            return bad("grid_max_iter", self.grid_max_iter as f64, "in [1, 1000]");
        }
        if !(self.grid_abandon > 0.0 && self.grid_abandon.is_finite()) {
            return bad("grid_abandon", self.grid_abandon, "> 0 and finite");
        }
        self.fixed_point.validate(l0)
    }
}

/// Two converged gaits of a point are the same gait when every component
/// of their section states agrees to within this, relative to
/// `max(1, |z_i|)` of the larger of the two.
pub const SAME_GAIT_TOL: f64 = 1e-6;

/// Whether two section states are the same gait ([`SAME_GAIT_TOL`]).
pub fn same_gait(a: &SectionState, b: &SectionState) -> bool {
    let (a, b) = (a.to_array(), b.to_array());
    a.iter().zip(&b).all(|(x, y)| {
        let scale = x.abs().max(y.abs()).max(1.0);
        (x - y).abs() <= SAME_GAIT_TOL * scale
    })
}

/// A gait found by the search.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FoundGait {
    /// Where its Newton start came from.
    pub source: SeedSource,
    /// The converged solve.
    pub fixed_point: FixedPoint,
}

/// How a search ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SearchOutcome {
    /// At least one gait.
    Found,
    /// No gait: some seed survived at least one step, but no Newton solve
    /// converged ("search exhausted").
    Exhausted,
    /// No gait: no seed survived its first step (a model failure: the model
    /// does not walk from any state tried).
    NoStep,
}

impl SearchOutcome {
    /// Name in output tables: `found`, `exhausted`, `no_step`.
    pub fn name(self) -> &'static str {
        match self {
            SearchOutcome::Found => "found",
            SearchOutcome::Exhausted => "exhausted",
            SearchOutcome::NoStep => "no_step",
        }
    }
}

/// What a search tried.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct SearchEffort {
    /// Seed states considered: given seeds, the walk, the drift start and
    /// the grid.
    pub seeds: usize,
    /// Of them, given neighbour and flood seeds.
    pub neighbours: usize,
    /// Grid seeds whose first step failed (not solved).
    pub screened_out: usize,
    /// Grid starts not solved because a Newton start of the search began at
    /// the same state (the paper's seed, when its walk failed); each takes
    /// its place among the `grid_starts`.
    pub duplicates: usize,
    /// Newton solves started.
    pub newton_starts: usize,
    /// Step-map evaluations (plain, augmented and walks), all included.
    pub map_evaluations: usize,
    /// Right-hand-side evaluations of the integrator.
    pub rhs_evaluations: u64,
}

/// The stages of a search, in [`SearchProfile`] order.
pub const STAGES: [&str; 7] = ["given", "seed_walk", "probe", "walk_solve", "drift", "screen", "grid"];

/// The integration work of one stage of a search: counts, which do not
/// depend on the machine's load.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StageWork {
    /// Plain step-map evaluations at the solve's tolerance (Newton residuals
    /// and line searches).
    pub plain: u64,
    /// Variational (augmented) evaluations: Newton Jacobians and those at
    /// converged solves.
    pub variational: u64,
    /// Of them, Jacobians at converged solves (for the multipliers).
    pub multiplier_jacobians: u64,
    /// Steps at the walk and screen tolerances, plain and variational
    /// (seed walks, probes, screening, loose Newton of multi-start solves).
    pub walker: u64,
    /// Descriptor steps (one walked step with metrics per converged solve).
    pub descriptor_steps: u64,
    /// Right-hand-side evaluations, all of the above.
    pub rhs: u64,
}

impl StageWork {
    fn of(s: &Solver, screener: &[&StepMap], grid: Option<&StepMap>) -> Self {
        let extra: Vec<&StepMap> = screener.iter().copied().chain(grid).collect();
        let evals: usize = extra.iter().map(|m| m.all_evaluations()).sum();
        let rhs: u64 = extra.iter().map(|m| m.stats.rhs_evals).sum();
        Self {
            plain: s.map.evaluations as u64,
            variational: s.map.variational_evaluations as u64,
            multiplier_jacobians: s.multiplier_jacobians as u64,
            walker: (s.walker.all_evaluations() + evals) as u64,
            descriptor_steps: s.descriptor_steps as u64,
            rhs: s.map.stats.rhs_evals + s.walker.stats.rhs_evals + rhs + s.descriptor_stats.rhs_evals,
        }
    }
    fn since(&self, before: &Self) -> Self {
        Self {
            plain: self.plain - before.plain,
            variational: self.variational - before.variational,
            multiplier_jacobians: self.multiplier_jacobians - before.multiplier_jacobians,
            walker: self.walker - before.walker,
            descriptor_steps: self.descriptor_steps - before.descriptor_steps,
            rhs: self.rhs - before.rhs,
        }
    }
    /// Adds another stage's work.
    pub fn add(&mut self, o: &Self) {
        self.plain += o.plain;
        self.variational += o.variational;
        self.multiplier_jacobians += o.multiplier_jacobians;
        self.walker += o.walker;
        self.descriptor_steps += o.descriptor_steps;
        self.rhs += o.rhs;
    }
}

/// The work of a search by stage ([`STAGES`]): where its time goes.
pub type SearchProfile = [StageWork; 7];

/// The result of [`search_gaits`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GaitSearch {
    /// Requested section speed, m/s.
    pub speed: f64,
    /// The distinct gaits, in the order found.
    pub gaits: Vec<FoundGait>,
    /// How it ended.
    pub outcome: SearchOutcome,
    /// When no gait: the failed solve with the smallest final residual, and
    /// where it started.
    pub best_attempt: Option<(SeedSource, FixedPoint)>,
    /// The walk from the paper's seed (`probe_steps` steps): steps
    /// survived, its failure, the speed drift per step.
    pub walk: NoFixedPointEvidence,
    /// When no gait: the failure reason that best explains it (that of the
    /// best attempt's step failure, else the walk's, else the most frequent
    /// first-step failure of the grid seeds).
    pub failure: Option<FailureReason>,
    /// What was tried.
    pub effort: SearchEffort,
    /// The work by stage ([`STAGES`]; not in output tables).
    #[serde(skip)]
    pub profile: SearchProfile,
}

impl GaitSearch {
    /// The gaits, stable ones first, then by increasing largest nontrivial
    /// multiplier (the order in which `fmch fixed-point` prints them).
    pub fn gaits_stable_first(&self) -> Vec<&FoundGait> {
        let mut g: Vec<&FoundGait> = self.gaits.iter().collect();
        g.sort_by(|a, b| {
            let (fa, fb) = (&a.fixed_point, &b.fixed_point);
            fb.stable.cmp(&fa.stable).then(fa.max_nontrivial.total_cmp(&fb.max_nontrivial))
        });
        g
    }

    /// A one-line description of a search that found nothing: what was
    /// tried and why it failed.
    pub fn describe_failure(&self) -> String {
        let e = &self.effort;
        let mut s = match self.outcome {
            SearchOutcome::Found => return format!("{} gait(s) found", self.gaits.len()),
            SearchOutcome::Exhausted => format!(
                "search exhausted: {} seeds ({} neighbours, {} failed their first step), {} Newton solves, {} map \
                 evaluations",
                e.seeds, e.neighbours, e.screened_out, e.newton_starts, e.map_evaluations
            ),
            SearchOutcome::NoStep => format!(
                "no seed survived one step: {} seeds ({} neighbours), {} map evaluations",
                e.seeds, e.neighbours, e.map_evaluations
            ),
        };
        if let Some(r) = self.failure {
            s.push_str(&format!("; reason {}", r.name()));
        }
        s
    }
}

/// Follows the family from the converged `fp` (at speed `from`) to speed
/// `to` by natural-parameter steps (secant predictor, at most 0.05 m/s,
/// halved on failure down to 1e-3 m/s); the gait at `to`, or `None`.
fn follow_family(solver: &mut Solver, fp: &FixedPoint, from: f64, to: f64, starts: &mut usize) -> Option<FixedPoint> {
    let dir = (to - from).signum();
    let (mut last, mut v_last) = (*fp, from);
    let mut prev: Option<(SectionState, f64)> = None;
    let mut ds = 0.02_f64;
    for _ in 0..200 {
        if (to - v_last) * dir <= 1e-12 {
            return Some(last);
        }
        let v = if (to - v_last) * dir <= ds { to } else { v_last + dir * ds };
        let z1 = last.z.to_array();
        let pred = match prev {
            Some((z0, v0)) => {
                let z0 = z0.to_array();
                let s = (v - v_last) / (v_last - v0);
                SectionState::from_array(std::array::from_fn(|i| z1[i] + s * (z1[i] - z0[i])))
            }
            None => last.z,
        };
        *starts += 1;
        let next = solver.solve(pred, v);
        if next.status == NewtonStatus::Converged {
            prev = Some((last.z, v_last));
            if next.iterations <= 3 {
                ds = (ds * 1.5).min(0.05);
            }
            last = next;
            v_last = v;
        } else {
            ds *= 0.5;
            if ds < 1e-3 {
                return None;
            }
        }
    }
    None
}

/// The search state of one point.
struct Search {
    solver: Solver,
    mark: StageWork,
    /// The map that screens the seed grid, at `screen_rtol`.
    screener: StepMap,
    /// The map of the grid starts' loose Newton, at `grid_rtol` (the walker
    /// when that is not looser than `walk_rtol`).
    grid_map: Option<StepMap>,
    /// The Newton starts so far (after the speed replacement): a grid seed
    /// equal to one of them is not solved again.
    tried: Vec<[f64; 5]>,
    speed: f64,
    out: GaitSearch,
    any_step: bool,
}

impl Search {
    /// Charges the work since the last call to stage `k` of the profile.
    fn charge(&mut self, k: usize) {
        let now = StageWork::of(&self.solver, &[&self.screener], self.grid_map.as_ref());
        self.out.profile[k].add(&now.since(&self.mark));
        self.mark = now;
    }

    /// Records a solve: a new gait, or a candidate for the best attempt.
    fn record(&mut self, source: SeedSource, fp: FixedPoint) {
        if fp.status == NewtonStatus::Converged {
            if !self.out.gaits.iter().any(|g| same_gait(&g.fixed_point.z, &fp.z)) {
                self.out.gaits.push(FoundGait { source, fixed_point: fp });
            }
            return;
        }
        let better = match &self.out.best_attempt {
            None => true,
            Some((_, b)) => fp.residual.is_finite() && (b.residual.is_nan() || fp.residual < b.residual),
        };
        if better {
            self.out.best_attempt = Some((source, fp));
        }
    }

    fn solve(&mut self, source: SeedSource, z: SectionState) {
        self.out.effort.newton_starts += 1;
        self.tried.push(self.start_of(z));
        let fp = self.solver.solve(z, self.speed);
        self.record_start(source, fp);
    }

    /// The section states of the gaits found so far (a solve heading for
    /// one of them stops).
    fn known_gaits(&self) -> Vec<[f64; 5]> {
        self.out.gaits.iter().map(|g| g.fixed_point.z.to_array()).collect()
    }

    /// The state a Newton start from `z` begins at (its speed replaced by
    /// the requested one in the family formulation).
    fn start_of(&self, z: SectionState) -> [f64; 5] {
        let mut z = z;
        if self.solver.formulation == Formulation::Family {
            z.vx = self.speed;
        }
        z.to_array()
    }

    /// The solve from the walk's end (or the paper's seed when the walk
    /// failed): Newton at the walk tolerance first, then the full solve
    /// from where it converged ([`Solver::solve_screened`], with all of the
    /// solve's iterations); stopped when heading for a gait already found
    /// (the neighbour's, usually: a walk that survives ends near it).
    fn solve_walk(&mut self, z: SectionState) {
        self.out.effort.newton_starts += 1;
        self.tried.push(self.start_of(z));
        let known = self.known_gaits();
        let fp = self.solver.solve_screened(z, self.speed, f64::INFINITY, &known);
        self.record_start(SeedSource::Walk, fp);
    }

    /// Records a Newton start: a finite residual at its first iterate means
    /// the map took a step from it.
    fn record_start(&mut self, source: SeedSource, fp: FixedPoint) {
        self.any_step |= fp.residuals.iter().all(|r| r.is_finite());
        self.record(source, fp);
    }

    /// A multi-start solve (grid and flood seeds), at the walk tolerance
    /// first; a grid start has at most `grid_max_iter` iterations and is
    /// abandoned when not converging; both stop when heading for a gait
    /// already found.
    fn solve_multistart(&mut self, source: SeedSource, z: SectionState, opts: &SearchOptions) {
        self.out.effort.newton_starts += 1;
        self.tried.push(self.start_of(z));
        let known = self.known_gaits();
        let mut gopts = self.solver.opts;
        // Flood seeds are gaits (of a neighbouring point): they get the
        // solve's full iterations, never abandoned.
        let abandon = if source == SeedSource::Flood { f64::INFINITY } else { opts.grid_abandon };
        if source != SeedSource::Flood {
            gopts.max_iter = opts.grid_max_iter;
        }
        let saved = std::mem::replace(&mut self.solver.opts, gopts);
        let loose_map = if source == SeedSource::Grid { self.grid_map.as_mut() } else { None };
        let fp = self.solver.solve_screened_on(loose_map, z, self.speed, abandon, &known);
        self.solver.opts = saved;
        self.record_start(source, fp);
    }
}

/// Searches the gaits of `params` at section speed `speed` (m/s): the given
/// seeds first, in their order, then the walk, the drift and the seed grid
/// (see the module docs). Parameters and options are validated first (an
/// invalid value is an error); everything else is a [`GaitSearch`].
pub fn search_gaits(
    params: &Params,
    speed: f64,
    seeds: &[(SeedSource, SectionState)],
    opts: &SearchOptions,
) -> Result<GaitSearch, ParamError> {
    validate_speed(speed)?;
    opts.validate(params.l0)?;
    for (_, z) in seeds {
        for (name, v) in SectionState::NAMES.iter().zip(z.to_array()) {
            if !v.is_finite() {
                return Err(ParamError { field: (*name).into(), value: v, expected: "finite (a seed state)".into() });
            }
        }
    }
    let fopts = &opts.fixed_point;
    let solver = Solver::new(params, fopts)?;
    let screener = StepMap::new(params, &solver.walker.opts.loosened(opts.screen_rtol))?;
    let grid_map = if opts.grid_rtol > fopts.walk_rtol {
        Some(StepMap::new(params, &solver.walker.opts.loosened(opts.grid_rtol))?)
    } else {
        None
    };
    let family = solver.formulation == Formulation::Family;
    let mut s = Search {
        mark: StageWork::of(&solver, &[&screener], grid_map.as_ref()),
        solver,
        speed,
        out: GaitSearch {
            speed,
            gaits: vec![],
            outcome: SearchOutcome::NoStep,
            best_attempt: None,
            walk: NoFixedPointEvidence { steps_survived: 0, failure: None, speed_drift_per_step: f64::NAN },
            failure: None,
            effort: SearchEffort::default(),
            profile: SearchProfile::default(),
        },
        tried: Vec::new(),
        screener,
        grid_map,
        any_step: false,
    };
    // 1. Given seeds.
    for &(source, z) in seeds {
        s.out.effort.seeds += 1;
        let start = match source {
            SeedSource::User => {
                let mut z0 = z;
                if family {
                    z0.vx = speed;
                }
                let mut w = Probe::new(z0);
                w.extend(&mut s.solver.walker, fopts.seed_steps);
                s.any_step |= w.steps > 0;
                if w.failure.is_some() { z0 } else { w.end }
            }
            _ => {
                s.out.effort.neighbours += 1;
                z
            }
        };
        if source == SeedSource::Flood {
            // A neighbour's gait of another parameter point is a multi-start
            // seed like a grid state: solved as one.
            s.solve_multistart(source, start, opts);
        } else {
            s.solve(source, start);
        }
    }
    s.charge(0);
    if opts.walk {
        walk_and_drift(&mut s, speed, family, opts);
    }
    // 4. The seed grid, screened by one walker step.
    let has_stable = |s: &Search| s.out.gaits.iter().any(|g| g.fixed_point.stable);
    let grid_starts = if family { opts.grid_starts } else { opts.grid_starts_isolated };
    if grid_starts > 0 && (opts.after_stable || !has_stable(&s)) {
        let states = opts.grid.states(params.l0, speed);
        let mut screened: Vec<(f64, usize, SectionState)> = Vec::with_capacity(states.len());
        let mut first_failures: Vec<FailureReason> = Vec::new();
        for (k, z) in states.iter().enumerate() {
            s.out.effort.seeds += 1;
            match s.screener.step(z).map(|st| st.next) {
                Ok(p) => {
                    s.any_step = true;
                    // Infinite when not finite (`max_abs`).
                    let r = max_abs(&residual(&p.to_array(), &z.to_array()));
                    screened.push((r, k, *z));
                }
                Err(f) => {
                    s.out.effort.screened_out += 1;
                    first_failures.push(f.reason);
                }
            }
        }
        s.charge(5);
        screened.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        for &(_, _, z) in screened.iter().take(grid_starts) {
            if !opts.after_stable && has_stable(&s) {
                break;
            }
            // The paper's seed is a grid state: when the walk from it
            // failed, the walk's solve started there already (and the grid
            // start would only repeat it at a looser tolerance).
            let z0 = s.start_of(z);
            if s.tried.iter().any(|t| t.iter().zip(&z0).all(|(a, b)| (a - b).abs() <= 1e-12 * b.abs().max(1.0))) {
                s.out.effort.duplicates += 1;
                continue;
            }
            s.solve_multistart(SeedSource::Grid, z, opts);
        }
        s.charge(6);
        if s.out.gaits.is_empty() && s.out.failure.is_none() && s.out.best_attempt.is_none() {
            s.out.failure = most_frequent(&first_failures);
        }
    }
    // The verdict.
    let e = &mut s.out.effort;
    let g = s.grid_map.as_ref();
    e.map_evaluations =
        s.solver.map_evaluations() + s.screener.all_evaluations() + g.map_or(0, StepMap::all_evaluations);
    e.rhs_evaluations = s.solver.rhs_evaluations() + s.screener.stats.rhs_evals + g.map_or(0, |m| m.stats.rhs_evals);
    s.out.outcome = if !s.out.gaits.is_empty() {
        s.out.best_attempt = None;
        s.out.failure = None;
        SearchOutcome::Found
    } else if s.any_step {
        SearchOutcome::Exhausted
    } else {
        SearchOutcome::NoStep
    };
    if s.out.outcome != SearchOutcome::Found {
        let from_best = s.out.best_attempt.as_ref().and_then(|(_, b)| match b.status {
            NewtonStatus::StepFailed(r) => Some(r),
            _ => None,
        });
        s.out.failure = from_best.or(s.out.walk.failure).or(s.out.failure);
        if let Some((_, b)) = &mut s.out.best_attempt {
            b.evidence = Some(s.out.walk);
        }
    }
    Ok(s.out)
}

/// Strategies 2 and 3: the walk from the paper's seed (its extension to
/// `probe_steps` is the evidence and the drift probe), and the drift.
fn walk_and_drift(s: &mut Search, speed: f64, family: bool, opts: &SearchOptions) {
    let fopts = &opts.fixed_point;
    let paper = SectionState { vx: speed, ..SectionState::default() };
    s.out.effort.seeds += 1;
    let mut walk = Probe::new(paper);
    walk.extend(&mut s.solver.walker, fopts.seed_steps);
    s.charge(1);
    // A seed walk that fails falls back to the seed itself, and its drift
    // is not reported; one that survives goes on to `probe_steps`.
    let seed_walk_failed = walk.failure.is_some();
    let start = if seed_walk_failed { paper } else { walk.end };
    if !seed_walk_failed {
        walk.extend(&mut s.solver.walker, fopts.probe_steps.saturating_sub(walk.steps));
    }
    s.charge(2);
    s.out.walk = walk.evidence();
    if seed_walk_failed {
        s.out.walk.speed_drift_per_step = f64::NAN;
    }
    s.any_step |= walk.steps > 0;
    s.solve_walk(start);
    s.charge(3);
    // 3. Drift: the walk survived the probe but settled at another speed.
    let v_w = walk.end.vx;
    if opts.drift
        && family
        && walk.failure.is_none()
        && s.out.gaits.is_empty()
        && (v_w - speed).abs() > 1e-3
        && v_w > 0.05
        && v_w < 20.0
    {
        s.out.effort.seeds += 1;
        s.out.effort.newton_starts += 1;
        let at_vw = s.solver.solve(walk.end, v_w);
        if at_vw.status == NewtonStatus::Converged {
            let mut starts = 0;
            let res = follow_family(&mut s.solver, &at_vw, v_w, speed, &mut starts);
            s.out.effort.newton_starts += starts;
            if let Some(fp) = res {
                s.record(SeedSource::Drift, fp);
            }
        }
        s.charge(4);
    }
}

fn most_frequent(v: &[FailureReason]) -> Option<FailureReason> {
    let mut best: Option<(FailureReason, usize)> = None;
    for r in v {
        let n = v.iter().filter(|x| *x == r).count();
        if best.is_none_or(|(_, m)| n > m) {
            best = Some((*r, n));
        }
    }
    best.map(|(r, _)| r)
}
