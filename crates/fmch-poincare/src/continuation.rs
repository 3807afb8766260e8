//! Following the gait family by pseudo-arclength continuation in the speed
//! or in any numeric model parameter at a fixed speed, passing folds (where
//! the branch turns back in its parameter), and locating where a nontrivial
//! multiplier leaves or enters the unit circle.
//!
//! ## The equations
//!
//! With a zero hip rest angle the gaits form a two-parameter set over
//! (speed, model parameters): at each parameter point a one-parameter family
//! in speed (`docs/model.md`). A continuation follows a curve through it
//! in one [`Parameter`] `lambda`:
//!
//! * [`Parameter::Speed`]: `lambda = v`, the section speed `x'`, at the
//!   given model parameters;
//! * [`Parameter::Model`]: `lambda` is one field of [`Params`] (by its name
//!   in [`fmch_model::PARAM_NAMES`]), at a fixed section speed `x' = v0`.
//!
//! The unknowns are `w = (y_h, y', phi, phi', lambda / sigma)`: the four
//! family unknowns `u` of [`crate::fixed_point`] and the parameter divided
//! by its scale `sigma` ([`Parameter::scale`]: 1 m/s for the speed; for a
//! model parameter a power of two near its characteristic size, so that
//! arclength steps are relative and divisions by `sigma` exact). A point
//! of the branch solves the five equations
//!
//! ```text
//! F(w) = P(z(w); p(w)) - z(w) = 0,
//! z(w) = (y_h, x', y', phi, phi'),  x' = lambda (speed) or v0 (model parameter),
//! p(w) = the model parameters with lambda set (model parameter) or as given (speed),
//! ```
//!
//! of which one is redundant at a symmetric gait (rank 4). The branch is a
//! curve `w(a)` in the arclength `a` whose unit tangent `t` spans the null space of the 5 x 5
//! matrix
//!
//! ```text
//! A = dF/dw = [(DP - I)[:, u] | dF/d(lambda/sigma)],
//! dF/d(lambda/sigma) = (DP - I)[:, vx]                         (speed),
//!                    = sigma dP/dlambda
//!                   ~= (P(z; lambda + h sigma) - P(z; lambda - h sigma)) / (2 h)
//!                                                              (model parameter),
//! ```
//!
//! the last a central difference of the step map in the parameter, with a
//! [`StepMap`] built at each parameter value and `h` =
//! [`PARAMETER_FD_STEP`] (why that step: there). The tangent is computed
//! from the bordered system `[A; t_prev^T] t = e_6` (least squares, column-pivoted
//! QR) and normalised to unit length, which keeps the orientation of the
//! previous tangent `t_prev`. Unlike the tangent normalised to `t_v = 1`
//! ([`crate::fixed_point::family_tangent`]) it stays regular at a fold,
//! where its last component `t_lambda` is 0. A fold in a model parameter at
//! the speed `v0` is where the family in speed at that parameter value has
//! its fold at `v0`: there `(DP - I)[:, u]` loses rank.
//!
//! From a point `w_k` with tangent `t_k` the predictor is
//! `w_pred = w_k + ds t_k`, and the corrector is Gauss–Newton (least
//! squares, the 6 x 5 system `[A; t_k^T] dw = -(F(w), t_k . (w - w_pred))`)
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
//! `max_points` points, or at a bound of the parameter: the interval
//! spanned by the start value and the targets. A step whose predictor
//! leaves that interval is replaced by a solve at the bound itself
//! ([`find_fixed_point`], family formulation, at the bound's speed and
//! parameters), so a branch ends exactly on its bound.
//!
//! A fold is where the last component `t_lambda` of the tangent changes
//! sign between two points. It is located by a regula falsi (Illinois) on
//! `t_lambda(s)` along the step, each evaluation a corrected point, and
//! reported as a [`Fold`]; the continuation goes on along the other branch,
//! which usually has a different stability.
//!
//! Every converged point's multipliers and stability come from
//! [`floquet_multipliers`] exactly as in [`find_fixed_point`]: the trivial
//! multiplier is the one along the family in speed at that point's
//! parameters, whatever the continuation parameter.
//!
//! ## What cannot be a continuation parameter
//!
//! `psi0` (and `gamma` for the VPP hip) are refused: the family exists only
//! where they are 0, any other value breaks the symmetry (the speed drifts
//! every step and no fixed point need exist), so there is no branch in them
//! to follow. So is a parameter the chosen hip controller or leg placement
//! rule does not use (e.g. `k_hip` with the FMCH hip): the map does not
//! depend on it.

use crate::fixed_point::{
    LINE_SEARCH_HALVINGS, Seed, descriptors, family_tangent, find_fixed_point, floquet_multipliers, has_gait_family,
    max_abs, multipliers_along, residual, validate_speed,
};
use crate::linalg::{Mat5, solve_least_squares};
use crate::map::StepMap;
use crate::search::{SearchOptions, SeedSource, search_gaits};
use crate::types::*;
use fmch_model::{PARAM_NAMES, ParamError, Params, Role, SectionState, StepFailure, UsedBy};
use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

/// What a continuation follows the gaits in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Parameter {
    /// The section speed `x'` (m/s), at the given model parameters.
    Speed,
    /// A numeric model parameter, by its name in [`fmch_model::PARAM_NAMES`]
    /// (as read and written by [`Params::get`] and [`Params::set`]), at a
    /// fixed section speed.
    Model(&'static str),
}

/// The error for a name that is neither `speed` nor a model parameter.
fn unknown_parameter(name: &str) -> ParamError {
    ParamError {
        field: "parameter".into(),
        value: f64::NAN,
        expected: format!("`{name}` is not a continuation parameter: one of speed, {}", PARAM_NAMES.join(", ")),
    }
}

/// Central-difference step of `dP/dlambda` in the scaled parameter
/// `lambda / sigma` ([`Parameter::scale`]): the parameter moves by
/// `h sigma` with `h = 1e-5` to either side (1e-5 m for `c`, 0.01 N m/rad for `k_hip`).
///
/// Why this step: each map evaluation starts from the integrator's initial
/// step rule at `z`, so `P` is smooth in the parameter as long as the
/// integrator takes the same steps; the difference is limited by its
/// truncation error `h^2 |P'''| / 6` and by the jumps of about the
/// tolerance (`rtol = 1e-10`) where the step sequence changes, `~1e-10 / h`.
/// Measured at the Table II gait at 1 m/s for `c`, `k_n` and `mu`: the
/// differences with `h = 1e-5` and `1e-6` agree to about 1e-8, those with
/// `h = 1e-4` differ from them by up to 2e-6 (truncation, `mu`). `1e-5` is
/// also the fixed-point solver's finite-difference step
/// ([`FixedPointOptions::fd_step`]). Only the tangent and the corrector's
/// rate of convergence depend on it, never a converged point (the
/// corrector tests `P(z) - z` itself).
pub const PARAMETER_FD_STEP: f64 = 1e-5;

impl Parameter {
    /// `speed`, or the model parameter of that name; the error (field
    /// `parameter`) lists the allowed names.
    pub fn parse(name: &str) -> Result<Self, ParamError> {
        if name == "speed" {
            return Ok(Parameter::Speed);
        }
        PARAM_NAMES.iter().find(|n| **n == name).map(|n| Parameter::Model(n)).ok_or_else(|| unknown_parameter(name))
    }

    /// The name: `speed` or the field of [`Params`].
    pub fn name(self) -> &'static str {
        match self {
            Parameter::Speed => "speed",
            Parameter::Model(n) => n,
        }
    }

    /// The unit of its values (`-` when dimensionless).
    pub fn unit(self) -> &'static str {
        match self {
            Parameter::Speed => "m/s",
            Parameter::Model(n) => fmch_model::param_info(n).map_or("-", |p| p.unit),
        }
    }

    /// The value of the parameter at `params` and section speed `speed`.
    pub fn value(self, params: &Params, speed: f64) -> f64 {
        match self {
            Parameter::Speed => speed,
            Parameter::Model(n) => params.get(n).unwrap_or(f64::NAN),
        }
    }

    /// The scale `sigma` of the parameter in the unknowns (its slot of `w`
    /// is `lambda / sigma`, so arclength steps are steps in
    /// `lambda / sigma`): 1 for the speed (m/s), else the power of two
    /// nearest (in ratio) to the parameter's characteristic size at
    /// `params` (its declared [`fmch_model::Size`]): its own value for the
    /// positive ones (`m`, `j`, `l0`, `g`, `k_n`, `f_n`), `l0` for the
    /// lengths that may be 0 (`r_h`, `c`, `r_vpp`), `m g l0` for the hip
    /// stiffnesses (`k0`, `k_hip`), 1 for the angles and `mu`. A power of
    /// two makes `lambda / sigma` and back exact, so a branch ends exactly
    /// on a target value. E.g. 1 m for `c`, 1024 N m/rad for `k_hip`, 32
    /// for `k_n = 40`.
    pub fn scale(self, params: &Params) -> f64 {
        let Parameter::Model(name) = self else { return 1.0 };
        let size = fmch_model::param_info(name).map_or(1.0, |p| p.size.at(p.value(params), params));
        if size.is_finite() && size > 0.0 { 2f64.powi(size.log2().round() as i32) } else { 1.0 }
    }

    /// Whether a continuation in this parameter can start at `params`: the
    /// name is known, the hip controller and leg rule use it (its declared
    /// [`fmch_model::UsedBy`]), and it is not `psi0` or `gamma` (declared
    /// [`fmch_model::Role::Asymmetry`]: they break the gait family when
    /// they leave 0). The errors name the field and say why.
    pub fn check(self, params: &Params) -> Result<(), ParamError> {
        let Parameter::Model(name) = self else { return Ok(()) };
        let Some(info) = fmch_model::param_info(name) else { return Err(unknown_parameter(name)) };
        let value = info.value(params);
        let refuse = |expected: String| Err(ParamError { field: name.into(), value, expected });
        if !info.used_by.uses(params) {
            let user = match info.used_by {
                UsedBy::Leg(_) => format!("the {} leg placement", params.leg.name()),
                _ => format!("the {} hip controller", params.hip.name()),
            };
            return refuse(format!("not a continuation parameter here: {user} does not use it"));
        }
        if info.role == Role::Asymmetry {
            return refuse(format!(
                "not a continuation parameter: the gaits form a family only at {name} = 0; any other value \
                 breaks the symmetry (the speed drifts every step and no fixed point need exist), so there is \
                 no branch in {name} to follow"
            ));
        }
        Ok(())
    }

    /// Checks a target (or start) value: the parameters with it set must
    /// validate ([`Params::validate`], the error naming the field); speeds
    /// must be in (0, 20) m/s (field `to`).
    pub fn check_value(self, params: &Params, value: f64) -> Result<(), ParamError> {
        match self {
            Parameter::Speed if value.is_finite() && value > 0.0 && value < 20.0 => Ok(()),
            Parameter::Speed => Err(ParamError { field: "to".into(), value, expected: "in (0, 20) m/s".into() }),
            Parameter::Model(name) => {
                let mut p = *params;
                if !p.set(name, value) {
                    return Err(unknown_parameter(name));
                }
                p.validate().map_err(|e| {
                    if e.field == name {
                        e
                    } else {
                        ParamError { expected: format!("{} (with {name} = {value})", e.expected), ..e }
                    }
                })
            }
        }
    }

    /// `value` with its unit, for messages: `1.2 m/s`, `c = 0.3`.
    fn describe(self, value: f64) -> String {
        match self {
            Parameter::Speed => format!("{value} m/s"),
            Parameter::Model(n) => format!("{n} = {value}"),
        }
    }

    /// [`Parameter::describe`] with 4 decimals.
    fn describe4(self, value: f64) -> String {
        match self {
            Parameter::Speed => format!("{value:.4} m/s"),
            Parameter::Model(n) => format!("{n} = {value:.4}"),
        }
    }
}

/// The smallest arclength step accepted (scaled unknowns).
pub const MIN_ARCLENGTH_STEP: f64 = 1e-6;
/// The largest arclength step accepted (scaled unknowns).
pub const MAX_ARCLENGTH_STEP: f64 = 0.5;

/// Options of [`continue_in_speed`] and [`continue_along`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ContinuationOptions {
    /// The fixed-point solver at each point (its tolerance, iteration limit,
    /// Jacobian method and integrator options also serve the corrector).
    pub fixed_point: FixedPointOptions,
    /// First arclength step in `w = (y_h, y', phi, phi', lambda / sigma)`
    /// (mixed units; away from folds nearly a step in the parameter over
    /// its scale [`Parameter::scale`], i.e. in m/s for the speed); default
    /// 0.02.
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
    /// Section speed of the gait, m/s (the fixed speed when continuing in
    /// a model parameter).
    pub speed: f64,
    /// Value of the continuation parameter (equal to `speed` for
    /// [`Parameter::Speed`]), in its unit ([`Parameter::unit`]).
    pub value: f64,
    /// The gait there.
    pub fixed_point: FixedPoint,
    /// Branch segment: 0 on the first, incremented at each fold passed
    /// along [`Continuation::points`].
    pub branch: usize,
    /// Distance along the branch (sum of the chords in `w`) from the first
    /// point of [`Continuation::points`].
    pub arclength: f64,
    /// The unit tangent of the branch in `w`, in the order of the section
    /// state `(y_h, vx, vy, phi, dphi)` with the continuation parameter
    /// over its scale in the place of `vx` (for the speed: in the order of
    /// the section state), oriented along the order of the points.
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
    /// Value of the continuation parameter there: the bracket between the
    /// two points bisected (a Newton solve at each midpoint, counting the
    /// multipliers outside) to `bracket`, then linear interpolation of
    /// `|lambda| - 1` in it. Independent of the continuation's step size to
    /// the bracket's width.
    pub value: f64,
    /// Section speed there (the same interpolation), m/s.
    pub speed: f64,
    /// The two branch points' values of the continuation parameter,
    /// smaller first.
    pub between: (f64, f64),
    /// The final bisection bracket, smaller first (equal to `between` when
    /// no bisection was possible: a fold between the points, or a midpoint
    /// whose solve failed).
    pub bracket: (f64, f64),
    /// Bisections done.
    pub bisections: usize,
    /// How it crosses.
    pub kind: CrossingKind,
    /// True when, with increasing value of the continuation parameter, the
    /// number of nontrivial multipliers outside the unit circle grows (one
    /// leaves it).
    pub destabilising_with_increase: bool,
    /// The branch segment of the two points (of the first when a fold lies
    /// between them).
    pub branch: usize,
}

/// A fold of the branch: it turns back in the continuation parameter (the
/// parameter component of the tangent changes sign).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Fold {
    /// Value of the continuation parameter at the fold (a local extremum of
    /// it along the branch).
    pub value: f64,
    /// Section speed at the fold, m/s (equal to `value` for the speed).
    pub speed: f64,
    /// The gait at the fold.
    pub z: SectionState,
    /// `max |P(z) - z|` there (a corrected point when `refined`).
    pub residual: f64,
    /// True when located by the regula falsi on corrected points; false
    /// when that failed and the fold is the quadratic estimate between the
    /// two bracketing points.
    pub refined: bool,
    /// |Parameter component| of the unit tangent at `z` (0 at an exact
    /// fold).
    pub tangent_value: f64,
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
    /// The continuation parameter ([`Parameter::name`]): `speed` or a field
    /// of [`Params`].
    pub parameter: String,
    /// The converged points in order along the branch: from the end of the
    /// direction of decreasing parameter through the start to the end of
    /// the direction of increasing parameter (by increasing parameter when
    /// there is no fold).
    pub points: Vec<ContinuationPoint>,
    /// Where multipliers cross the unit circle, in order along the branch.
    pub crossings: Vec<Crossing>,
    /// The folds passed, in order along the branch.
    pub folds: Vec<Fold>,
    /// Why each direction ended: `(target value, text)`.
    pub ends: Vec<(f64, String)>,
    /// The seed of the first point (`None` when no seed converged).
    pub start_seed: Option<StartSeed>,
    /// Why a given seed was not used, when it was tried and failed.
    pub seed_failure: Option<String>,
}

/// Index of `w` in `z` for the speed: `w = (y_h, y', phi, phi', v)`,
/// `z = (y_h, v, y', phi, phi')`; for a model parameter the last slot of
/// `w` is the parameter and `z[1]` the fixed speed.
const ZI: [usize; 5] = [0, 2, 3, 4, 1];
/// Index of the continuation parameter in `w`.
const V: usize = 4;

type W = [f64; 5];

/// `w` laid out in the order of `z` (the parameter in the place of `vx`).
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

/// `A = (DP - I)` with its columns in the order of `w` for the speed (5 x 5).
fn a_matrix(dp: &Mat5) -> Mat5 {
    let a = dp - Mat5::identity();
    Mat5::from_fn(|i, k| a[(i, ZI[k])])
}

/// `[a; t^T]` (6 x 5): the pseudo-arclength systems' matrix.
fn bordered(a: &Mat5, t: &W) -> SMatrix<f64, 6, 5> {
    SMatrix::from_fn(|i, j| if i < 5 { a[(i, j)] } else { t[j] })
}

/// The unit null vector of the 5 x 5 matrix `a` (the branch tangent in `w`)
/// with the orientation of `reference`: least squares of
/// `[a; reference^T] t = e_6`.
pub(crate) fn null_vector(a: &Mat5, reference: &W) -> Option<W> {
    let mut b = SVector::<f64, 6>::zeros();
    b[5] = 1.0;
    let t: W = solve_least_squares(&bordered(a, reference), &b)?.into();
    let n = norm(&t);
    (n.is_finite() && n > 0.0).then(|| t.map(|x| x / n))
}

/// The continuation parameter with what is fixed along the branch: how `w`
/// maps to the section state, the model parameters and the speed.
#[derive(Debug, Clone, Copy)]
struct Axis {
    parameter: Parameter,
    /// The model parameters at the start.
    params: Params,
    /// The fixed section speed (model parameter only).
    speed: f64,
    /// `w[V] = lambda / scale` ([`Parameter::scale`]).
    scale: f64,
}

impl Axis {
    fn is_speed(&self) -> bool {
        self.parameter == Parameter::Speed
    }

    /// The parameter's value at `w`.
    fn value(&self, w: &W) -> f64 {
        w[V] * self.scale
    }

    /// The section state at `w`.
    fn z_of(&self, w: &W) -> [f64; 5] {
        let mut z = z_of(w);
        if !self.is_speed() {
            z[1] = self.speed;
        }
        z
    }

    /// The unknowns of the gait `z` at the parameter value `value` (which
    /// is `z`'s speed for the speed).
    fn w_of(&self, z: &[f64; 5], value: f64) -> W {
        let mut w = w_of(z);
        if !self.is_speed() {
            w[V] = value / self.scale;
        }
        w
    }

    /// The model parameters at `w`.
    fn params_of(&self, w: &W) -> Params {
        self.params_at(self.value(w))
    }

    /// The model parameters at the parameter value `value`.
    fn params_at(&self, value: f64) -> Params {
        let mut p = self.params;
        if let Parameter::Model(n) = self.parameter {
            p.set(n, value);
        }
        p
    }

    /// The section speed at `w`.
    fn speed_of(&self, w: &W) -> f64 {
        if self.is_speed() { w[V] } else { self.speed }
    }
}

/// Cosine of the smallest angle at which a corrected point's tangent may
/// differ from the previous one (about 37 degrees).
const MIN_TANGENT_COS: f64 = 0.8;

struct Ctx<'a> {
    axis: Axis,
    opts: &'a ContinuationOptions,
    fopts: FixedPointOptions,
    /// The step map at the parameter value `map_at` (in `w` units).
    map: StepMap,
    map_at: f64,
    /// Work of step maps dropped (rebuilt at another parameter value, or
    /// the finite differences in the parameter): evaluations and
    /// right-hand-side evaluations.
    spent: (usize, u64),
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

fn work_of(map: &StepMap) -> (usize, u64) {
    (map.all_evaluations(), map.stats.rhs_evals)
}

impl Ctx<'_> {
    /// The step map at the parameters of `w` (rebuilt when the parameter
    /// moved; the speed never moves the parameters).
    fn map(&mut self, w: &W) -> Result<&mut StepMap, String> {
        if !self.axis.is_speed() && w[V].to_bits() != self.map_at.to_bits() {
            let map = StepMap::new(&self.axis.params_of(w), &self.fopts.sim).map_err(|e| e.to_string())?;
            let old = std::mem::replace(&mut self.map, map);
            let (e, r) = work_of(&old);
            self.spent = (self.spent.0 + e, self.spent.1 + r);
            self.map_at = w[V];
        }
        Ok(&mut self.map)
    }

    /// `dF/dw[V]` for a model parameter: the central difference
    /// `(P(z; lambda + h sigma) - P(z; lambda - h sigma)) / (2 h)` with
    /// `h = PARAMETER_FD_STEP` (a step in `w`, so the derivative in
    /// `lambda / sigma`).
    fn dp_dparameter(&mut self, w: &W) -> Result<[f64; 5], String> {
        let z = self.axis.z_of(w);
        let h = PARAMETER_FD_STEP;
        let mut at = |k: f64| -> Result<[f64; 5], String> {
            let mut wk = *w;
            wk[V] += k * h;
            let mut map = StepMap::new(&self.axis.params_of(&wk), &self.fopts.sim).map_err(|e| e.to_string())?;
            let p = map.eval(&z).map_err(|f| failure_text(&f));
            let (e, r) = work_of(&map);
            self.spent = (self.spent.0 + e, self.spent.1 + r);
            p
        };
        let (p, m) = (at(1.0)?, at(-1.0)?);
        Ok(std::array::from_fn(|i| (p[i] - m[i]) / (2.0 * h)))
    }

    /// `DP` at `w` and the matrix `A = dF/dw`.
    fn jacobian(&mut self, w: &W) -> Result<(Mat5, Mat5), String> {
        let z = self.axis.z_of(w);
        let (method, fd_step) = (self.fopts.jacobian, self.fopts.fd_step);
        let map = self.map(w)?;
        let dp = match method {
            JacobianMethod::Variational => map.jacobian_variational(&z).map(|(_, dp)| dp),
            JacobianMethod::FiniteDifference => map.jacobian_fd(&z, fd_step),
        }
        .map_err(|f| failure_text(&f))?;
        let mut a = a_matrix(&dp);
        if !self.axis.is_speed() {
            let col = self.dp_dparameter(w)?;
            a.set_column(V, &SVector::from(col));
        }
        Ok((dp, a))
    }

    fn residual(&mut self, w: &W) -> Result<[f64; 5], String> {
        let z = self.axis.z_of(w);
        let p = self.map(w)?.eval(&z).map_err(|f| failure_text(&f))?;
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
            let (_, a) = self.jacobian(&w)?;
            let rhs = SVector::<f64, 6>::from_fn(|i, _| if i < 5 { -r[i] } else { -g });
            let d: W = solve_least_squares(&bordered(&a, t), &rhs).ok_or("singular corrector matrix")?.into();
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

    /// The unit tangent at `w` oriented like `reference`, with `DP` there.
    fn tangent(&mut self, w: &W, reference: &W) -> Result<(Mat5, W), String> {
        let (dp, a) = self.jacobian(w)?;
        let t = null_vector(&a, reference).ok_or("singular tangent system")?;
        Ok((dp, t))
    }

    /// The multipliers, tangent and gait descriptors of a converged point.
    fn finish(&mut self, c: &Corrected, reference: &W, work0: (usize, u64)) -> Result<Node, String> {
        let (dp, t) = self.tangent(&c.w, reference)?;
        // The trivial multiplier is along the family in speed. Where its
        // tangent normalised to t_v = 1 does not exist (a fold of that
        // family) it is along the null vector of DP - I: the branch tangent
        // itself for the speed.
        let family = || if self.axis.is_speed() { Some(t) } else { null_vector(&a_matrix(&dp), &t) };
        let m = floquet_multipliers(&dp, Formulation::Family)
            .or_else(|| family().and_then(|f| multipliers_along(&dp, &z_of(&f))))
            .ok_or("eigen-decomposition of DP failed")?;
        let z = SectionState::from_array(self.axis.z_of(&c.w));
        let (metrics, metrics_failure) =
            descriptors(&self.axis.params_of(&c.w), &self.fopts.sim, &z, &mut Default::default());
        let mut fp = FixedPoint {
            status: NewtonStatus::Converged,
            formulation: Formulation::Family,
            z,
            residuals: c.r,
            residual: max_abs(&c.r),
            iterations: c.iterations,
            metrics,
            metrics_failure,
            evidence: None,
            ..self.template
        };
        fp.set_multipliers(&m, self.fopts.stability_margin);
        let (e0, r0) = work0;
        let (e1, r1) = self.work();
        fp.map_evaluations = e1 - e0;
        fp.rhs_evaluations = r1 - r0;
        Ok(Node { w: c.w, t, fp })
    }

    fn work(&self) -> (usize, u64) {
        let (e, r) = work_of(&self.map);
        (self.spent.0 + e, self.spent.1 + r)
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

    /// A point at the bound `v` of `w[V]` (the predictor crossed it),
    /// solved by [`find_fixed_point`] at the bound's speed and parameters
    /// from the predictor there.
    fn bound_step(&mut self, last: &Node, v: f64) -> Result<Node, String> {
        let s = (v - last.w[V]) / last.t[V];
        let mut wp = axpy(&last.w, s, &last.t);
        wp[V] = v;
        let seed = Seed::Neighbour(SectionState::from_array(self.axis.z_of(&wp)));
        let value = self.axis.value(&wp);
        let fp = find_fixed_point(&self.axis.params_of(&wp), self.axis.speed_of(&wp), &seed, &self.fopts)
            .map_err(|e| e.to_string())?;
        if fp.status != NewtonStatus::Converged {
            return Err(format!("solve at {}: {}", self.axis.parameter.describe(value), fp.status.name()));
        }
        let w = self.axis.w_of(&fp.z.to_array(), value);
        let (_, t) = self.tangent(&w, &last.t)?;
        Ok(Node { w, t, fp })
    }

    /// The fold between `a` and `b` (reached from `a` by a step `h`):
    /// regula falsi (Illinois) on the parameter component of the tangent of
    /// the corrected point at arclength `s` in `[0, h]` along `a.t`.
    fn locate_fold(&mut self, a: &Node, b: &Node, h: f64) -> Fold {
        let (mut s0, mut f0, mut s1, mut f1) = (0.0, a.t[V], h, b.t[V]);
        let mut best: Option<(f64, W, [f64; 5], f64)> = None;
        let mut side = 0;
        for _ in 0..30 {
            let s = if f1 != f0 { (s0 * f1 - s1 * f0) / (f1 - f0) } else { 0.5 * (s0 + s1) };
            let wp = axpy(&a.w, s, &a.t);
            let Ok(c) = self.correct(wp, &a.t, &wp) else { break };
            let Ok((_, t)) = self.tangent(&c.w, &a.t) else { break };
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
        let axis = self.axis;
        match best {
            Some((f, w, r, s)) => Fold {
                value: axis.value(&w),
                speed: axis.speed_of(&w),
                z: SectionState::from_array(axis.z_of(&w)),
                residual: max_abs(&r),
                refined: true,
                tangent_value: f,
                arclength: s,
                branch_after: 0,
            },
            None => {
                // Quadratic lambda(s) with lambda'(0) = t(a), lambda'(h) = t(b).
                let (ga, gb) = (a.t[V], b.t[V]);
                let s = h * ga / (ga - gb);
                let v = a.w[V] + ga * s + (gb - ga) / (2.0 * h) * s * s;
                let frac = s / h;
                let mut w: W = std::array::from_fn(|k| a.w[k] + frac * (b.w[k] - a.w[k]));
                w[V] = v;
                Fold {
                    value: axis.value(&w),
                    speed: axis.speed_of(&w),
                    z: SectionState::from_array(axis.z_of(&w)),
                    residual: f64::NAN,
                    refined: false,
                    tangent_value: 0.0,
                    arclength: s,
                    branch_after: 0,
                }
            }
        }
    }

    /// Follows the branch from `first` (tangent oriented in the direction
    /// to follow) within `w[V]` in `[lo, hi]`: the points after `first`,
    /// the folds (with `arclength` counted from `first`) and why it ended.
    fn run(&mut self, first: Node, lo: f64, hi: f64) -> (Vec<Node>, Vec<Fold>, String) {
        let opts = *self.opts;
        let (parameter, scale) = (self.axis.parameter, self.axis.scale);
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
                        break format!("reached {}", parameter.describe(v * scale));
                    }
                    if iterations <= 3 {
                        ds = (ds * 1.5).min(opts.max_step);
                    }
                }
                Err(e) => {
                    ds *= 0.5;
                    if ds < opts.min_step {
                        break format!(
                            "the branch ends at {}: the step fell below min_step = {} (last attempt: {e})",
                            parameter.describe4(last.w[V] * scale),
                            opts.min_step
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
    continue_along(params, Parameter::Speed, start, seed, targets, opts)
}

/// Follows the gaits at the fixed section speed `speed` in the model
/// parameter `name` (a field of [`fmch_model::PARAM_NAMES`]), from its
/// value in `params` towards each value in `targets`:
/// [`continue_along`] with [`Parameter::Model`] and no seed.
pub fn continue_in_parameter(
    params: &Params,
    name: &str,
    speed: f64,
    targets: &[f64],
    opts: &ContinuationOptions,
) -> Result<Continuation, ParamError> {
    continue_along(params, Parameter::parse(name)?, speed, None, targets, opts)
}

/// Follows the gaits in `parameter` from the gait at `params` and section
/// speed `speed` towards each parameter value in `targets` (give one on
/// each side of the start to go both ways), passing folds, until the
/// parameter leaves the interval spanned by its start value and the
/// targets, or the branch ends. For [`Parameter::Speed`] the start value is
/// `speed`; for [`Parameter::Model`] it is the parameter's value in
/// `params`, and the speed stays `speed` along the branch.
///
/// The first point's Newton starts from `seed` (walked
/// [`ContinuationOptions::seed_steps`] steps, its speed replaced by
/// `speed`) when given, then the rest of the gait search
/// ([`crate::search::search_gaits`]: the walked paper seed, the drift, the
/// seed grid).
///
/// Errors, each naming the field: invalid `params` or options; `parameter`
/// unknown (field `parameter`), unused by the hip controller or leg rule,
/// or `psi0` / `gamma` ([`Parameter::check`]); no gait family (`psi0` or
/// `gamma` not 0); a target out of the parameter's range (the field's name,
/// or `to` for a speed).
pub fn continue_along(
    params: &Params,
    parameter: Parameter,
    speed: f64,
    seed: Option<SectionState>,
    targets: &[f64],
    opts: &ContinuationOptions,
) -> Result<Continuation, ParamError> {
    params.validate()?;
    parameter.check(params)?;
    if !has_gait_family(params) {
        // The asymmetry parameter of the controller that is not 0 (psi0, or
        // gamma for the VPP).
        let culprit = fmch_model::PARAMS
            .iter()
            .find(|p| p.role == Role::Asymmetry && p.used_by.uses(params) && p.value(params) != 0.0);
        let (field, value) = culprit.map_or(("psi0", params.psi0), |p| (p.name, p.value(params)));
        let expected = match parameter {
            Parameter::Speed => "0 (continuation in speed follows the symmetric gait family)".to_string(),
            Parameter::Model(n) => format!("0 (continuation in {n} follows the symmetric gait family)"),
        };
        return Err(ParamError { field: field.into(), value, expected });
    }
    let bad =
        |field: &str, value: f64, expected: &str| ParamError { field: field.into(), value, expected: expected.into() };
    // Each step finite and above a resolution the corrector can resolve
    // (1e-6 in the scaled unknowns; below it a branch "ends" at its start),
    // at most 0.5 (larger steps jump between branches), and ordered.
    for (field, v) in [("min_step", opts.min_step), ("step", opts.step), ("max_step", opts.max_step)] {
        if !(v.is_finite() && (MIN_ARCLENGTH_STEP..=MAX_ARCLENGTH_STEP).contains(&v)) {
            return Err(bad(field, v, "finite, in [1e-6, 0.5]"));
        }
    }
    if !(opts.min_step <= opts.step && opts.step <= opts.max_step) {
        return Err(bad("step", opts.step, "min_step <= step <= max_step"));
    }
    if parameter != Parameter::Speed {
        validate_speed(speed)?;
    }
    for &t in targets {
        parameter.check_value(params, t)?;
    }
    let start = parameter.value(params, speed);
    let axis = Axis { parameter, params: *params, speed, scale: parameter.scale(params) };
    let mut fopts = opts.fixed_point;
    fopts.mode = FixedPointMode::Family;
    let mut seed_opts = fopts;
    seed_opts.seed_steps = opts.seed_steps;
    let mut out = Continuation {
        parameter: parameter.name().to_string(),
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
    let found = search_gaits(params, speed, &seeds, &sopts)?;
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
            let at = match parameter {
                Parameter::Speed => format!("speed {start} m/s"),
                Parameter::Model(n) => format!("{n} = {start} (speed {speed} m/s)"),
            };
            out.ends.push((start, format!("no gait at the start {at}: {}", found.describe_failure())));
            return Ok(out);
        }
    };
    let (first, start_seed) = first.expect("set above");
    out.start_seed = Some(start_seed);
    let w0 = axis.w_of(&first.z.to_array(), start);
    let mut ctx = Ctx {
        axis,
        opts,
        fopts,
        map: StepMap::new(params, &fopts.sim)?,
        map_at: w0[V],
        spent: (0, 0),
        template: first,
    };
    let tangent0 = ctx.jacobian(&w0).ok().and_then(|(dp, a)| {
        // Oriented towards increasing parameter; for the speed through the
        // family tangent (t_v = 1) where it exists.
        let speed_reference = if axis.is_speed() { family_tangent(&dp).map(|t| w_of(&t)) } else { None };
        null_vector(&a, &speed_reference.unwrap_or([0.0, 0.0, 0.0, 0.0, 1.0]))
    });
    let Some(t0) = tangent0 else {
        out.ends.push((start, "no tangent of the family at the start point".into()));
        out.points.push(ContinuationPoint {
            speed: first.z.vx,
            value: start,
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
            out.ends.push((t, format!("reached {}", parameter.describe(t))));
        } else if !dirs.contains(&d) {
            dirs.push(d);
        }
    }
    let mut runs: [(Vec<Node>, Vec<Fold>); 2] = [(vec![], vec![]), (vec![], vec![])];
    for &d in &dirs {
        let target = if d > 0.0 { hi } else { lo };
        let node = Node { w: w0, t: t0.map(|x| x * d), fp: first };
        let (nodes, folds, end) = ctx.run(node, lo / axis.scale, hi / axis.scale);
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
            value: axis.value(&n.w),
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
        f.tangent_value = f.tangent_value.abs();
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
        let (va, vb) = (pair[0].value, pair[1].value);
        let (sa, sb) = (pair[0].speed, pair[1].speed);
        // Bisection on the parameter between the two points (on one branch
        // segment: no fold between them), each midpoint solved by Newton
        // from the interpolated gait; then linear interpolation of
        // |lambda_k| - 1 in the final bracket.
        let same_segment = pair[0].branch == pair[1].branch;
        let mut lo = (va, sa, *a, ga);
        let mut hi = (vb, sb, *b, gb);
        let mut bisections = 0;
        while same_segment && bisections < MAX_CROSSING_BISECTIONS {
            let (v0, v1) = (lo.0, hi.0);
            if (v1 - v0).abs() <= CROSSING_RTOL * v0.abs().max(v1.abs()).max(1.0) {
                break;
            }
            let mid = 0.5 * (v0 + v1);
            let (z0, z1) = (lo.2.z.to_array(), hi.2.z.to_array());
            let seed = SectionState::from_array(std::array::from_fn(|i| 0.5 * (z0[i] + z1[i])));
            let speed = if axis.is_speed() { mid } else { axis.speed };
            let Ok(fp) = find_fixed_point(&axis.params_at(mid), speed, &Seed::Neighbour(seed), &fopts) else { break };
            if fp.status != NewtonStatus::Converged {
                break;
            }
            bisections += 1;
            let n = outside(&fp);
            let g = sorted(&fp).get(k).map_or(0.0, |m| m.abs() - 1.0);
            if n == na {
                lo = (mid, fp.z.vx, fp, g);
            } else if n == nb {
                hi = (mid, fp.z.vx, fp, g);
            } else {
                // A third count: two multipliers cross in the bracket; stop.
                break;
            }
        }
        let s = if hi.3 != lo.3 { (-lo.3 / (hi.3 - lo.3)).clamp(0.0, 1.0) } else { 0.5 };
        out.crossings.push(Crossing {
            value: lo.0 + s * (hi.0 - lo.0),
            speed: lo.1 + s * (hi.1 - lo.1),
            between: (va.min(vb), va.max(vb)),
            bracket: (lo.0.min(hi.0), lo.0.max(hi.0)),
            bisections,
            kind,
            destabilising_with_increase: (nb > na) == (vb >= va),
            branch: pair[0].branch,
        });
    }
    Ok(out)
}

/// Bisections of a crossing's bracket at most.
const MAX_CROSSING_BISECTIONS: usize = 60;
/// A crossing's bracket is bisected down to this fraction of the
/// parameter's magnitude (at least 1): the multipliers come from a Jacobian
/// at 1e-10, so `|lambda| - 1` is resolved to about 1e-8.
const CROSSING_RTOL: f64 = 1e-8;
