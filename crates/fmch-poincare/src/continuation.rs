//! Following the gait family by pseudo-arclength continuation in
//! `(u, v)`, passing folds (where the family turns back in speed), and
//! locating where a nontrivial multiplier leaves or enters the unit circle.
//!
//! ## The equations
//!
//! The unknowns are `w = (y_h, y', phi, phi', v)`: the four family unknowns
//! `u` of [`crate::fixed_point`] and the section speed `v = x'`. A point of
//! the family solves the five equations `P(z(w)) - z(w) = 0` (one of them
//! redundant at a symmetric gait). The branch is a curve `w(s)` whose unit
//! tangent `t` spans the null space of the 5 x 5 matrix
//! `A = [(DP - I)[:, u] | (DP - I)[:, vx]]`; it is computed from the
//! bordered system `[A; t_prev^T] t = e_6` (least squares, column-pivoted
//! QR) and normalised to unit length, which keeps the orientation of the
//! previous tangent `t_prev`. Unlike the tangent normalised to `t_v = 1`
//! ([`crate::fixed_point::family_tangent`]) it stays regular at a fold,
//! where `t_v = 0`.
//!
//! From a point `w_k` with tangent `t_k` the predictor is
//! `w_pred = w_k + ds t_k`, and the corrector is Gauss–Newton (least
//! squares, the 6 x 5 system `[A; t_k^T] dw = -(P - z, t_k . (w - w_pred))`)
//! on the five equations plus the arclength condition
//! `t_k . (w - w_pred) = 0`, with the same backtracking line search as the
//! fixed-point Newton. `DP` is the variational Jacobian (or central
//! differences when [`FixedPointOptions::jacobian`] says so).
//!
//! ## Step control, ends and folds
//!
//! The arclength step `ds` starts at [`ContinuationOptions::step`], grows by
//! 1.5 (up to `max_step`) after a corrector that converged in at most 3
//! iterations, and is halved when the corrector fails, jumps (moves further
//! than `ds` from the predictor) or the tangent turns by more than about
//! 37 degrees in one step. A direction ends when `ds` falls below
//! `min_step` (the text says why the last attempt failed), after
//! `max_points` points, or at a speed bound: the interval spanned by the
//! start speed and the targets. A step whose predictor leaves that interval
//! is replaced by a solve at the bound speed itself
//! ([`find_fixed_point`], family formulation), so a branch ends exactly on
//! its bound.
//!
//! A fold is where the speed component `t_v` of the tangent changes sign
//! between two points. It is located by a regula falsi (Illinois) on
//! `t_v(s)` along the step, each evaluation a corrected point, and reported
//! as a [`Fold`]; the continuation goes on along the other branch, which
//! usually has a different stability.
//!
//! Every converged point's multipliers and stability come from
//! [`floquet_multipliers`] exactly as in [`find_fixed_point`].

use crate::fixed_point::{
    LINE_SEARCH_HALVINGS, Seed, family_tangent, find_fixed_point, floquet_multipliers, has_gait_family, max_abs,
    multipliers_along, residual,
};
use crate::linalg::solve_least_squares;
use crate::map::StepMap;
use crate::search::{SearchOptions, SeedSource, search_gaits};
use crate::types::*;
use fmch_model::{NoObserver, ParamError, Params, SectionState, StepFailure, walk};
use serde::{Deserialize, Serialize};

/// Options of [`continue_in_speed`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ContinuationOptions {
    /// The fixed-point solver at each point (its tolerance, iteration limit,
    /// Jacobian method and integrator options also serve the corrector).
    pub fixed_point: FixedPointOptions,
    /// First arclength step in `w = (y_h, y', phi, phi', v)` (mixed units;
    /// away from folds nearly a speed step in m/s); default 0.02.
    pub step: f64,
    /// Smallest arclength step before a direction counts as ended; default
    /// 1e-3.
    pub min_step: f64,
    /// Largest arclength step; default 0.05.
    pub max_step: f64,
    /// Steps walked from the seed to find the first point; default 30.
    pub seed_steps: usize,
    /// Points per direction at most; default 2000.
    pub max_points: usize,
}

impl Default for ContinuationOptions {
    fn default() -> Self {
        Self {
            fixed_point: FixedPointOptions::default(),
            step: 0.02,
            min_step: 1e-3,
            max_step: 0.05,
            seed_steps: 30,
            max_points: 2000,
        }
    }
}

/// One point on the branch.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ContinuationPoint {
    /// Section speed, m/s.
    pub speed: f64,
    /// The gait there.
    pub fixed_point: FixedPoint,
    /// Branch segment: 0 on the first, incremented at each fold passed
    /// along [`Continuation::points`].
    pub branch: usize,
    /// Distance along the branch (sum of the chords in `w`) from the first
    /// point of [`Continuation::points`].
    pub arclength: f64,
    /// The unit tangent of the branch, in the order of the section state
    /// `(y_h, vx, vy, phi, dphi)`, oriented along the order of the points.
    pub tangent: [f64; 5],
}

/// How a multiplier crosses the unit circle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CrossingKind {
    /// A real multiplier through +1 (fold / symmetry-breaking pitchfork).
    PlusOne,
    /// A real multiplier through -1 (period doubling).
    MinusOne,
    /// A complex pair (Neimark–Sacker / torus).
    ComplexPair,
}

impl CrossingKind {
    /// Name in output tables.
    pub fn name(self) -> &'static str {
        match self {
            CrossingKind::PlusOne => "plus_one",
            CrossingKind::MinusOne => "minus_one",
            CrossingKind::ComplexPair => "complex_pair",
        }
    }
}

/// A change in the number of nontrivial multipliers outside the unit circle
/// between two neighbouring points.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Crossing {
    /// Speed estimated by linear interpolation of `|lambda| - 1`, m/s.
    pub speed: f64,
    /// The bracketing speeds, smaller first.
    pub between: (f64, f64),
    /// How it crosses.
    pub kind: CrossingKind,
    /// True when, with increasing speed, the number of nontrivial
    /// multipliers outside the unit circle grows (one leaves it).
    pub destabilising_with_speed: bool,
    /// The branch segment of the two points (of the first when a fold lies
    /// between them).
    pub branch: usize,
}

/// A fold of the family: the branch turns back in speed (the speed
/// component of the tangent changes sign).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Fold {
    /// Speed of the fold, m/s (a local extremum of the speed along the
    /// branch).
    pub speed: f64,
    /// The gait at the fold.
    pub z: SectionState,
    /// `max |P(z) - z|` there (a corrected point when `refined`).
    pub residual: f64,
    /// True when located by the regula falsi on corrected points; false
    /// when that failed and the fold is the quadratic estimate between the
    /// two bracketing points.
    pub refined: bool,
    /// Speed component of the unit tangent at `z` (0 at an exact fold).
    pub tangent_speed: f64,
    /// Arclength of the fold along [`Continuation::points`].
    pub arclength: f64,
    /// Branch segment after the fold (the one before is this minus 1).
    pub branch_after: usize,
}

/// Where the first point's Newton started.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StartSeed {
    /// The seed state given by the caller.
    Given,
    /// The gait search ([`crate::search::search_gaits`]) at the start
    /// speed, with the seed it came from (walk, drift, grid).
    Search(crate::search::SeedSource),
}

impl StartSeed {
    /// Name in output: `given`, or the search's seed source (`walk`, ...).
    pub fn name(self) -> &'static str {
        match self {
            StartSeed::Given => "given",
            StartSeed::Search(s) => s.name(),
        }
    }
}

/// A continuation run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Continuation {
    /// The converged points in order along the branch: from the end of the
    /// direction of decreasing speed through the start to the end of the
    /// direction of increasing speed (by increasing speed when there is no
    /// fold).
    pub points: Vec<ContinuationPoint>,
    /// Where multipliers cross the unit circle, in order along the branch.
    pub crossings: Vec<Crossing>,
    /// The folds passed, in order along the branch.
    pub folds: Vec<Fold>,
    /// Why each direction ended: `(target speed, text)`.
    pub ends: Vec<(f64, String)>,
    /// The seed of the first point (`None` when no seed converged).
    pub start_seed: Option<StartSeed>,
    /// Why a given seed was not used, when it was tried and failed.
    pub seed_failure: Option<String>,
}

/// Index of `w` in `z`: `w = (y_h, y', phi, phi', v)`, `z = (y_h, v, y',
/// phi, phi')`.
const ZI: [usize; 5] = [0, 2, 3, 4, 1];
/// Index of the speed in `w`.
const V: usize = 4;

type W = [f64; 5];

fn z_of(w: &W) -> [f64; 5] {
    let mut z = [0.0; 5];
    for k in 0..5 {
        z[ZI[k]] = w[k];
    }
    z
}

fn w_of(z: &[f64; 5]) -> W {
    std::array::from_fn(|k| z[ZI[k]])
}

fn dot(a: &W, b: &W) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn norm(a: &W) -> f64 {
    dot(a, a).sqrt()
}

fn axpy(a: &W, s: f64, t: &W) -> W {
    std::array::from_fn(|k| a[k] + s * t[k])
}

fn sub(a: &W, b: &W) -> W {
    std::array::from_fn(|k| a[k] - b[k])
}

/// `A = (DP - I)` with its columns in the order of `w` (5 x 5).
fn a_matrix(dp: &[[f64; 5]; 5]) -> [[f64; 5]; 5] {
    std::array::from_fn(|i| std::array::from_fn(|k| dp[i][ZI[k]] - if i == ZI[k] { 1.0 } else { 0.0 }))
}

/// The unit null vector of `A` (the branch tangent in `w`) with the
/// orientation of `reference`: least squares of `[A; reference^T] t = e_6`.
pub(crate) fn unit_tangent(dp: &[[f64; 5]; 5], reference: &W) -> Option<W> {
    let a = a_matrix(dp);
    let m: [[f64; 5]; 6] = std::array::from_fn(|i| if i < 5 { a[i] } else { *reference });
    let mut b = [0.0; 6];
    b[5] = 1.0;
    let t = solve_least_squares(&m, &b)?;
    let n = norm(&t);
    (n.is_finite() && n > 0.0).then(|| t.map(|x| x / n))
}

/// Cosine of the smallest angle at which a corrected point's tangent may
/// differ from the previous one (about 37 degrees).
const MIN_TANGENT_COS: f64 = 0.8;

struct Ctx<'a> {
    params: &'a Params,
    opts: &'a ContinuationOptions,
    fopts: FixedPointOptions,
    map: StepMap,
    /// A converged solve whose fields (and any the solver adds) complete the
    /// points' [`FixedPoint`]s.
    template: FixedPoint,
}

/// A converged point with its tangent (in `w`, oriented along the run).
#[derive(Clone, Copy)]
struct Node {
    w: W,
    t: W,
    fp: FixedPoint,
}

struct Corrected {
    w: W,
    r: [f64; 5],
    iterations: usize,
}

fn failure_text(f: &StepFailure) -> String {
    format!("step_failed: {}", f.reason.name())
}

impl Ctx<'_> {
    fn jacobian(&mut self, w: &W) -> Result<[[f64; 5]; 5], String> {
        let z = z_of(w);
        match self.fopts.jacobian {
            JacobianMethod::Variational => self.map.jacobian_variational(&z).map(|(_, dp)| dp),
            JacobianMethod::FiniteDifference => self.map.jacobian_fd(&z, self.fopts.fd_step),
        }
        .map_err(|f| failure_text(&f))
    }

    fn residual(&mut self, w: &W) -> Result<[f64; 5], String> {
        let z = z_of(w);
        let p = self.map.eval(&z).map_err(|f| failure_text(&f))?;
        Ok(residual(&p, &z))
    }

    /// Gauss–Newton from `w0` on `P(z) - z = 0` and `t . (w - wp) = 0`.
    fn correct(&mut self, w0: W, t: &W, wp: &W) -> Result<Corrected, String> {
        let tol = self.fopts.tol;
        let merit = |r: &[f64; 5], g: f64| (r.iter().map(|x| x * x).sum::<f64>() + g * g).sqrt();
        let done = |r: &[f64; 5], g: f64| max_abs(r) < tol && g.abs() < tol;
        let mut w = w0;
        let mut r = self.residual(&w)?;
        let mut g = dot(t, &sub(&w, wp));
        for iter in 0..=self.fopts.max_iter {
            if done(&r, g) {
                return Ok(Corrected { w, r, iterations: iter });
            }
            if iter == self.fopts.max_iter {
                break;
            }
            let a = a_matrix(&self.jacobian(&w)?);
            let m: [[f64; 5]; 6] = std::array::from_fn(|i| if i < 5 { a[i] } else { *t });
            let rhs: [f64; 6] = std::array::from_fn(|i| if i < 5 { -r[i] } else { -g });
            let d = solve_least_squares(&m, &rhs).ok_or("singular corrector matrix")?;
            let n0 = merit(&r, g);
            let mut alpha = 1.0;
            let mut accepted = None;
            let mut last_failure = None;
            for _ in 0..LINE_SEARCH_HALVINGS {
                let wt = axpy(&w, alpha, &d);
                match self.residual(&wt) {
                    Ok(rt) => {
                        let gt = dot(t, &sub(&wt, wp));
                        if merit(&rt, gt) <= (1.0 - 1e-4 * alpha) * n0 || done(&rt, gt) {
                            accepted = Some((wt, rt, gt));
                            break;
                        }
                    }
                    Err(e) => last_failure = Some(e),
                }
                alpha *= 0.5;
            }
            match accepted {
                Some((wt, rt, gt)) => (w, r, g) = (wt, rt, gt),
                None => {
                    return Err(last_failure.unwrap_or_else(|| {
                        format!("line_search_failed at residual {:.1e} m/s", max_abs(&r).max(g.abs()))
                    }));
                }
            }
        }
        Err(format!(
            "max_iterations: {} corrector iterations, residual {:.1e}",
            self.fopts.max_iter,
            max_abs(&r).max(g.abs())
        ))
    }

    /// The multipliers, tangent and gait descriptors of a converged point.
    fn finish(&mut self, c: &Corrected, reference: &W, work0: (usize, u64)) -> Result<Node, String> {
        let dp = self.jacobian(&c.w)?;
        let t = unit_tangent(&dp, reference).ok_or("singular tangent system")?;
        let m = floquet_multipliers(&dp, Formulation::Family)
            .or_else(|| multipliers_along(&dp, &z_of(&t)))
            .ok_or("eigen-decomposition of DP failed")?;
        let z = SectionState::from_array(z_of(&c.w));
        let mut fp = FixedPoint {
            status: NewtonStatus::Converged,
            formulation: Formulation::Family,
            z,
            residuals: c.r,
            residual: max_abs(&c.r),
            iterations: c.iterations,
            metrics: walk(self.params, &self.fopts.sim, &z, 1, &mut NoObserver)
                .ok()
                .and_then(|w| w.steps.first().map(|s| s.metrics)),
            evidence: None,
            ..self.template
        };
        fp.set_multipliers(&m, self.fopts.stability_margin);
        let (e0, r0) = work0;
        fp.map_evaluations = self.map.evaluations + self.map.variational_evaluations - e0;
        fp.rhs_evaluations = self.map.stats.rhs_evals - r0;
        Ok(Node { w: c.w, t, fp })
    }

    fn work(&self) -> (usize, u64) {
        (self.map.evaluations + self.map.variational_evaluations, self.map.stats.rhs_evals)
    }

    /// One pseudo-arclength step of length `ds` from `last`.
    fn arclength_step(&mut self, last: &Node, ds: f64) -> Result<Node, String> {
        let work = self.work();
        let wp = axpy(&last.w, ds, &last.t);
        let c = self.correct(wp, &last.t, &wp)?;
        let jump = norm(&sub(&c.w, &wp));
        if jump > ds {
            return Err(format!("the corrector jumped {jump:.2e} from the predictor"));
        }
        let node = self.finish(&c, &last.t, work)?;
        let cos = dot(&node.t, &last.t);
        if cos < MIN_TANGENT_COS {
            return Err(format!(
                "the tangent turned by {:.0} degrees in one step",
                cos.clamp(-1.0, 1.0).acos().to_degrees()
            ));
        }
        Ok(node)
    }

    /// A point at the speed bound `v` (the predictor crossed it), solved by
    /// [`find_fixed_point`] at that speed from the predictor there.
    fn bound_step(&mut self, last: &Node, v: f64) -> Result<Node, String> {
        let s = (v - last.w[V]) / last.t[V];
        let mut wp = axpy(&last.w, s, &last.t);
        wp[V] = v;
        let seed = Seed::Neighbour(SectionState::from_array(z_of(&wp)));
        let fp = find_fixed_point(self.params, v, &seed, &self.fopts).map_err(|e| e.to_string())?;
        if fp.status != NewtonStatus::Converged {
            return Err(format!("solve at {v} m/s: {}", fp.status.name()));
        }
        let w = w_of(&fp.z.to_array());
        let dp = self.jacobian(&w)?;
        let t = unit_tangent(&dp, &last.t).ok_or("singular tangent system")?;
        Ok(Node { w, t, fp })
    }

    /// The fold between `a` and `b` (reached from `a` by a step `h`):
    /// regula falsi (Illinois) on the speed component of the tangent of the
    /// corrected point at arclength `s` in `[0, h]` along `a.t`.
    fn locate_fold(&mut self, a: &Node, b: &Node, h: f64) -> Fold {
        let (mut s0, mut f0, mut s1, mut f1) = (0.0, a.t[V], h, b.t[V]);
        let mut best: Option<(f64, W, [f64; 5], f64)> = None;
        let mut side = 0;
        for _ in 0..30 {
            let s = if f1 != f0 { (s0 * f1 - s1 * f0) / (f1 - f0) } else { 0.5 * (s0 + s1) };
            let wp = axpy(&a.w, s, &a.t);
            let Ok(c) = self.correct(wp, &a.t, &wp) else { break };
            let Some(t) = self.jacobian(&c.w).ok().and_then(|dp| unit_tangent(&dp, &a.t)) else { break };
            let f = t[V];
            if best.is_none_or(|(fb, ..)| f.abs() < fb.abs()) {
                best = Some((f, c.w, c.r, s));
            }
            if f.abs() < 1e-10 || (s1 - s0).abs() < 1e-12 {
                break;
            }
            if f * f1 > 0.0 {
                (s1, f1) = (s, f);
                if side == 1 {
                    f0 *= 0.5;
                }
                side = 1;
            } else {
                (s0, f0) = (s, f);
                if side == -1 {
                    f1 *= 0.5;
                }
                side = -1;
            }
        }
        match best {
            Some((f, w, r, s)) => Fold {
                speed: w[V],
                z: SectionState::from_array(z_of(&w)),
                residual: max_abs(&r),
                refined: true,
                tangent_speed: f,
                arclength: s,
                branch_after: 0,
            },
            None => {
                // Quadratic v(s) with v'(0) = t_v(a), v'(h) = t_v(b).
                let (ga, gb) = (a.t[V], b.t[V]);
                let s = h * ga / (ga - gb);
                let v = a.w[V] + ga * s + (gb - ga) / (2.0 * h) * s * s;
                let frac = s / h;
                let mut w: W = std::array::from_fn(|k| a.w[k] + frac * (b.w[k] - a.w[k]));
                w[V] = v;
                Fold {
                    speed: v,
                    z: SectionState::from_array(z_of(&w)),
                    residual: f64::NAN,
                    refined: false,
                    tangent_speed: 0.0,
                    arclength: s,
                    branch_after: 0,
                }
            }
        }
    }

    /// Follows the branch from `first` (tangent oriented in the direction
    /// to follow) within the speeds `[lo, hi]`: the points after `first`,
    /// the folds (with `arclength` counted from `first`) and why it ended.
    fn run(&mut self, first: Node, lo: f64, hi: f64) -> (Vec<Node>, Vec<Fold>, String) {
        let opts = *self.opts;
        let mut nodes = vec![first];
        let mut folds = vec![];
        let mut s_total = 0.0;
        let mut ds = opts.step;
        let end = loop {
            if nodes.len() > opts.max_points {
                break format!("stopped after {} points", opts.max_points);
            }
            let last = *nodes.last().expect("non-empty");
            let v_pred = last.w[V] + ds * last.t[V];
            let bound = if v_pred > hi {
                Some(hi)
            } else if v_pred < lo {
                Some(lo)
            } else {
                None
            };
            let step = match bound {
                Some(v) => self.bound_step(&last, v),
                None => self.arclength_step(&last, ds),
            };
            match step {
                Ok(node) => {
                    let h = norm(&sub(&node.w, &last.w));
                    if last.t[V] * node.t[V] < 0.0 {
                        let mut f = self.locate_fold(&last, &node, if bound.is_some() { h } else { ds });
                        f.arclength += s_total;
                        folds.push(f);
                    }
                    s_total += h;
                    let iterations = node.fp.iterations;
                    nodes.push(node);
                    if let Some(v) = bound {
                        break format!("reached {v} m/s");
                    }
                    if iterations <= 3 {
                        ds = (ds * 1.5).min(opts.max_step);
                    }
                }
                Err(e) => {
                    ds *= 0.5;
                    if ds < opts.min_step {
                        break format!(
                            "the branch ends at {:.4} m/s: the step fell below min_step = {} (last attempt: {e})",
                            last.w[V], opts.min_step
                        );
                    }
                }
            }
        };
        nodes.remove(0);
        (nodes, folds, end)
    }
}

fn nontrivial(fp: &FixedPoint) -> Vec<Multiplier> {
    let mut m: Vec<Multiplier> = fp.multipliers.to_vec();
    if let Some(k) = fp.trivial_index.filter(|&k| k < m.len()) {
        m.remove(k);
    }
    m
}

fn outside(fp: &FixedPoint) -> usize {
    nontrivial(fp).iter().filter(|m| m.abs() > 1.0).count()
}

/// Follows the gait family from the gait at speed `start` towards each
/// speed in `targets` (e.g. `[0.4, 1.4]` for both directions), passing
/// folds, until the speed leaves the interval spanned by `start` and the
/// targets, or the branch ends. The first point is found from the paper's
/// initial condition.
///
/// Requires the gait family (zero hip rest angle); otherwise the speed is not
/// a free parameter of the gaits and an error names `psi0` (or `gamma`).
pub fn continue_in_speed(
    params: &Params,
    start: f64,
    targets: &[f64],
    opts: &ContinuationOptions,
) -> Result<Continuation, ParamError> {
    continue_from(params, start, None, targets, opts)
}

/// [`continue_in_speed`] with the first point's Newton started from `seed`
/// (walked [`ContinuationOptions::seed_steps`] steps, its speed replaced by
/// `start`) when given, then the rest of the gait search
/// ([`crate::search::search_gaits`]: the walked paper seed, the drift, the
/// seed grid).
pub fn continue_from(
    params: &Params,
    start: f64,
    seed: Option<SectionState>,
    targets: &[f64],
    opts: &ContinuationOptions,
) -> Result<Continuation, ParamError> {
    params.validate()?;
    if !has_gait_family(params) {
        let (field, value) =
            if params.hip == fmch_model::HipKind::Vpp { ("gamma", params.gamma) } else { ("psi0", params.psi0) };
        return Err(ParamError {
            field: field.into(),
            value,
            expected: "0 (continuation in speed follows the symmetric gait family)".into(),
        });
    }
    let bad =
        |field: &str, value: f64, expected: &str| ParamError { field: field.into(), value, expected: expected.into() };
    if !(opts.min_step > 0.0 && opts.min_step <= opts.step && opts.step <= opts.max_step) {
        return Err(bad("step", opts.step, "0 < min_step <= step <= max_step"));
    }
    for &t in targets {
        if !(t.is_finite() && t > 0.0 && t < 20.0) {
            return Err(bad("to", t, "in (0, 20) m/s"));
        }
    }
    let mut fopts = opts.fixed_point;
    fopts.mode = FixedPointMode::Family;
    let mut seed_opts = fopts;
    seed_opts.seed_steps = opts.seed_steps;
    let mut out = Continuation {
        points: vec![],
        crossings: vec![],
        folds: vec![],
        ends: vec![],
        start_seed: None,
        seed_failure: None,
    };
    // The first point: the gait search at the start speed, the given seed
    // tried first; the given seed's gait when it converged, else the first
    // stable gait found, else the first gait found.
    let seeds: Vec<(SeedSource, SectionState)> = seed.map(|z| vec![(SeedSource::User, z)]).unwrap_or_default();
    let sopts = SearchOptions { fixed_point: seed_opts, ..SearchOptions::default() };
    let found = search_gaits(params, start, &seeds, &sopts)?;
    if seed.is_some() && !found.gaits.iter().any(|g| g.source == SeedSource::User) {
        out.seed_failure = Some("the given seed did not converge".to_string());
    }
    let pick = found
        .gaits
        .iter()
        .find(|g| g.source == SeedSource::User)
        .or_else(|| found.gaits.iter().find(|g| g.fixed_point.stable))
        .or(found.gaits.first());
    let first = match pick {
        Some(g) if g.source == SeedSource::User => Some((g.fixed_point, StartSeed::Given)),
        Some(g) => Some((g.fixed_point, StartSeed::Search(g.source))),
        None => {
            out.ends.push((start, format!("no gait at the start speed {start} m/s: {}", found.describe_failure())));
            return Ok(out);
        }
    };
    let (first, start_seed) = first.expect("set above");
    out.start_seed = Some(start_seed);
    let mut ctx = Ctx { params, opts, fopts, map: StepMap::new(params, &fopts.sim)?, template: first };
    let w0 = w_of(&first.z.to_array());
    let tangent0 = ctx.jacobian(&w0).ok().and_then(|dp| {
        let reference = family_tangent(&dp).map(|t| w_of(&t)).unwrap_or([0.0, 0.0, 0.0, 0.0, 1.0]);
        unit_tangent(&dp, &reference)
    });
    let Some(t0) = tangent0 else {
        out.ends.push((start, "no tangent of the family at the start point".into()));
        out.points.push(ContinuationPoint {
            speed: start,
            fixed_point: first,
            branch: 0,
            arclength: 0.0,
            tangent: [0.0; 5],
        });
        return Ok(out);
    };
    let lo = targets.iter().copied().fold(start, f64::min);
    let hi = targets.iter().copied().fold(start, f64::max);
    // Directions in the order of the targets; each followed once, its end
    // reported against its farthest target.
    let mut dirs: Vec<f64> = vec![];
    for &t in targets {
        let d = if t > start {
            1.0
        } else if t < start {
            -1.0
        } else {
            0.0
        };
        if d == 0.0 {
            out.ends.push((t, format!("reached {t} m/s")));
        } else if !dirs.contains(&d) {
            dirs.push(d);
        }
    }
    let mut runs: [(Vec<Node>, Vec<Fold>); 2] = [(vec![], vec![]), (vec![], vec![])];
    for &d in &dirs {
        let target = if d > 0.0 { hi } else { lo };
        let node = Node { w: w0, t: t0.map(|x| x * d), fp: first };
        let (nodes, folds, end) = ctx.run(node, lo, hi);
        out.ends.push((target, end));
        runs[usize::from(d > 0.0)] = (nodes, folds);
    }
    // The chain: the decreasing direction reversed (tangents flipped), the
    // start, the increasing direction.
    let [(down, down_folds), (up, up_folds)] = runs;
    let mut chain: Vec<Node> = down.iter().rev().map(|n| Node { t: n.t.map(|x| -x), ..*n }).collect();
    chain.push(Node { w: w0, t: t0, fp: first });
    chain.extend(up);
    let mut s = 0.0;
    let mut branch = 0;
    for (k, n) in chain.iter().enumerate() {
        if k > 0 {
            let p = &chain[k - 1];
            s += norm(&sub(&n.w, &p.w));
            if p.t[V] * n.t[V] < 0.0 {
                branch += 1;
            }
        }
        out.points.push(ContinuationPoint {
            speed: n.fp.z.vx,
            fixed_point: n.fp,
            branch,
            arclength: s,
            tangent: z_of(&n.t),
        });
    }
    // Arclength of the start in the chain.
    let s_start = out.points[down.len()].arclength;
    let mut folds: Vec<Fold> =
        down_folds.into_iter().rev().map(|f| Fold { arclength: s_start - f.arclength, ..f }).collect();
    folds.extend(up_folds.into_iter().map(|f| Fold { arclength: s_start + f.arclength, ..f }));
    for (i, f) in folds.iter_mut().enumerate() {
        f.branch_after = i + 1;
        f.tangent_speed = f.tangent_speed.abs();
    }
    out.folds = folds;
    for pair in out.points.windows(2) {
        let (a, b) = (&pair[0].fixed_point, &pair[1].fixed_point);
        let (na, nb) = (outside(a), outside(b));
        if na == nb {
            continue;
        }
        // The crossing multiplier is the k-th largest nontrivial one, with
        // k the smaller count outside; interpolate |lambda_k| - 1 linearly.
        let k = na.min(nb);
        let sorted = |fp: &FixedPoint| {
            let mut m = nontrivial(fp);
            m.sort_by(|x, y| y.abs().total_cmp(&x.abs()));
            m
        };
        let (ma, mb) = (sorted(a), sorted(b));
        let (ga, gb) = (ma[k].abs() - 1.0, mb[k].abs() - 1.0);
        let m = if nb > na { mb[k] } else { ma[k] };
        let kind = if m.im.abs() > 1e-9 {
            CrossingKind::ComplexPair
        } else if m.re > 0.0 {
            CrossingKind::PlusOne
        } else {
            CrossingKind::MinusOne
        };
        let s = if gb != ga { (-ga / (gb - ga)).clamp(0.0, 1.0) } else { 0.5 };
        let (va, vb) = (pair[0].speed, pair[1].speed);
        out.crossings.push(Crossing {
            speed: va + s * (vb - va),
            between: (va.min(vb), va.max(vb)),
            kind,
            destabilising_with_speed: (nb > na) == (vb >= va),
            branch: pair[0].branch,
        });
    }
    Ok(out)
}
