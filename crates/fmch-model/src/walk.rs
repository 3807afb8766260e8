//! The hybrid walking cycle: one step from mid-stance to the next mid-stance
//! on the other leg, and walks of many steps.
//!
//! One step (`shared/MODEL.md`, "Gait cycle, events, section"):
//!
//! 1. **SS1**, single support on leg A (its foot at `x = 0`), from the
//!    mid-stance section until **touchdown** of leg B: the swing foot height
//!    `y_h + l0 O_y/|O|` (eq. 6) crosses zero downwards. Leg B's foot is
//!    placed where its leg, at rest length, meets the ground.
//! 2. **DS**, double support, until **takeoff** of leg A: its spring force
//!    or its vertical GRF reaches zero (whichever is first).
//! 3. **SS2**, single support on leg B until **mid-stance**: `x_h - x_B`
//!    crosses zero upwards. The state there, relative to foot B, is the next
//!    section state.
//!
//! Anything else that ends a step is a [`FailureReason`], returned as data.

use crate::dynamics::{Model, idx};
use crate::integrator::{Direction, IntegratorError, IntegratorOptions, Problem, Segment, Stats, Stop, integrate};
use crate::params::{ParamError, Params};
use serde::{Deserialize, Serialize};
use std::f64::consts::FRAC_PI_2;

/// The state on the mid-stance Poincaré section, relative to the stance
/// foot: `z = (y_h, x', y', phi, phi')`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SectionState {
    /// Hip height `y_h` (= stance leg length at mid-stance), m, in (0, l0).
    pub y_h: f64,
    /// CoM horizontal velocity `x'`, m/s, > 0 for forward walking.
    pub vx: f64,
    /// CoM vertical velocity `y'`, m/s.
    pub vy: f64,
    /// Trunk angle from the horizontal `phi`, rad; upright is pi/2.
    pub phi: f64,
    /// Trunk angular velocity `phi'`, rad/s.
    pub dphi: f64,
}

impl Default for SectionState {
    /// The paper's initial condition (Table II): `(0.99, 1.0, 0, pi/2, 0)`.
    fn default() -> Self {
        Self { y_h: 0.99, vx: 1.0, vy: 0.0, phi: FRAC_PI_2, dphi: 0.0 }
    }
}

impl SectionState {
    /// Names of the components, in array order.
    pub const NAMES: [&'static str; 5] = ["y_h", "vx", "vy", "phi", "dphi"];

    /// As an array `[y_h, vx, vy, phi, dphi]`.
    pub fn to_array(&self) -> [f64; 5] {
        [self.y_h, self.vx, self.vy, self.phi, self.dphi]
    }
    /// From an array `[y_h, vx, vy, phi, dphi]`.
    pub fn from_array(a: [f64; 5]) -> Self {
        Self { y_h: a[0], vx: a[1], vy: a[2], phi: a[3], dphi: a[4] }
    }
    /// The full state with the stance foot at `foot` and the hip above it:
    /// `x = foot + r_h cos phi`, `y = y_h + r_h sin phi` (eq. 1).
    pub fn to_q(&self, r_h: f64, foot: f64) -> [f64; 6] {
        [foot + r_h * self.phi.cos(), self.y_h + r_h * self.phi.sin(), self.phi, self.vx, self.vy, self.dphi]
    }
    /// The section state of a full state `q` (hip height from eq. 1).
    pub fn from_q(q: &[f64; 6], r_h: f64) -> Self {
        Self {
            y_h: q[idx::Y] - r_h * q[idx::PHI].sin(),
            vx: q[idx::VX],
            vy: q[idx::VY],
            phi: q[idx::PHI],
            dphi: q[idx::DPHI],
        }
    }
}

/// Bounds beyond which a step counts as failed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Limits {
    /// Lowest hip height before the model counts as fallen, m, in
    /// [0, l0); default 0.5.
    pub y_h_min: f64,
    /// Largest trunk deviation from upright `|phi - pi/2|`, rad, in
    /// (0, pi/2]; default 1.0.
    pub trunk_max: f64,
    /// Longest step (mid-stance to mid-stance), s, > 0; default 5.
    pub t_max: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Self { y_h_min: 0.5, trunk_max: 1.0, t_max: 5.0 }
    }
}

/// Integrator options and failure limits.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimOptions {
    /// Integrator tolerances.
    pub integrator: IntegratorOptions,
    /// Failure limits.
    pub limits: Limits,
}

impl SimOptions {
    /// Options with the given relative tolerance and the same absolute
    /// tolerance (the state components are of order one in SI units).
    pub fn with_rtol(rtol: f64) -> Self {
        let mut o = Self::default();
        o.integrator.rtol = rtol;
        o.integrator.atol = rtol;
        o
    }
    /// Checks the limits and the integrator options.
    pub fn validate(&self, l0: f64) -> Result<(), ParamError> {
        let lim = &self.limits;
        let bad = |field: &str, value: f64, expected: &str| ParamError {
            field: field.into(),
            value,
            expected: expected.into(),
        };
        if !(lim.y_h_min >= 0.0 && lim.y_h_min < l0) {
            return Err(bad("limits.y_h_min", lim.y_h_min, "in [0, l0)"));
        }
        if !(lim.trunk_max > 0.0 && lim.trunk_max <= FRAC_PI_2) {
            return Err(bad("limits.trunk_max", lim.trunk_max, "in (0, pi/2]"));
        }
        if !(lim.t_max > 0.0 && lim.t_max.is_finite()) {
            return Err(bad("limits.t_max", lim.t_max, "finite and > 0"));
        }
        self.integrator.validate().map_err(|e| match e {
            IntegratorError::BadOption { field, why } => {
                let v = match field {
                    "rtol" => self.integrator.rtol,
                    "atol" => self.integrator.atol,
                    "h_max" => self.integrator.h_max,
                    "h_min" => self.integrator.h_min,
                    "event_tol" => self.integrator.event_tol,
                    "max_steps" => self.integrator.max_steps as f64,
                    _ => f64::NAN,
                };
                bad(&format!("integrator.{field}"), v, why)
            }
            other => bad("integrator", f64::NAN, &other.to_string()),
        })
    }
}

/// Why a step did not reach the next mid-stance.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FailureReason {
    /// At the section the swing foot is already below the ground
    /// (touchdown height above the mid-stance hip height).
    SwingFootBelowGround,
    /// The stance leg unloaded (force or vertical GRF reached zero) in
    /// single support: not walking.
    Flight,
    /// The leading leg unloaded during double support.
    LeadingLegLiftoff,
    /// The hip went below [`Limits::y_h_min`].
    Fell,
    /// The trunk left the range [`Limits::trunk_max`].
    TrunkOutOfRange,
    /// The forward velocity reached zero (stopped, about to walk backwards).
    Stalled,
    /// No mid-stance within [`Limits::t_max`].
    NoMidStance,
    /// The hip passed over the leading foot before the trailing leg took off,
    /// so the single-support mid-stance section is never reached.
    MidStanceInDoubleSupport,
    /// The section state is not finite.
    InvalidState,
    /// The integrator gave up (step size too small, too many steps).
    IntegratorFailure,
    /// The vector field or the state became NaN or infinite during the
    /// integration (an [`IntegratorError::NonFinite`]).
    NonFinite,
    /// An event of the step is (nearly) grazing: the guard's time
    /// derivative along the flow `Dg F` is (nearly) zero relative to
    /// `|Dg| |F|`, so the step map's Jacobian (whose saltation matrices
    /// divide by it) is unbounded there. Reported by the variational
    /// Jacobian of `fmch_poincare`; the plain step map is still defined.
    Grazing,
}

impl FailureReason {
    /// Every reason, in a fixed order.
    pub const ALL: [FailureReason; 12] = [
        FailureReason::SwingFootBelowGround,
        FailureReason::Flight,
        FailureReason::LeadingLegLiftoff,
        FailureReason::Fell,
        FailureReason::TrunkOutOfRange,
        FailureReason::Stalled,
        FailureReason::NoMidStance,
        FailureReason::MidStanceInDoubleSupport,
        FailureReason::InvalidState,
        FailureReason::IntegratorFailure,
        FailureReason::NonFinite,
        FailureReason::Grazing,
    ];
    /// The name written to output tables.
    pub fn name(self) -> &'static str {
        match self {
            FailureReason::SwingFootBelowGround => "swing_foot_below_ground",
            FailureReason::Flight => "flight",
            FailureReason::LeadingLegLiftoff => "leading_leg_liftoff",
            FailureReason::Fell => "fell",
            FailureReason::TrunkOutOfRange => "trunk_out_of_range",
            FailureReason::Stalled => "stalled",
            FailureReason::NoMidStance => "no_mid_stance",
            FailureReason::MidStanceInDoubleSupport => "mid_stance_in_double_support",
            FailureReason::InvalidState => "invalid_state",
            FailureReason::IntegratorFailure => "integrator_failure",
            FailureReason::NonFinite => "non_finite",
            FailureReason::Grazing => "grazing",
        }
    }

    /// The reason for an integrator error: [`FailureReason::NonFinite`]
    /// for a non-finite state or field, [`FailureReason::IntegratorFailure`]
    /// otherwise.
    pub fn of_integrator_error(e: &IntegratorError) -> FailureReason {
        match e {
            IntegratorError::NonFinite { .. } => FailureReason::NonFinite,
            IntegratorError::StepSizeTooSmall { .. }
            | IntegratorError::TooManySteps { .. }
            | IntegratorError::BadOption { .. } => FailureReason::IntegratorFailure,
        }
    }
}

impl std::fmt::Display for FailureReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The phases of one step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// Single support on the trailing leg A, from mid-stance to touchdown.
    SingleSupportA,
    /// Double support, from touchdown of B to takeoff of A.
    DoubleSupport,
    /// Single support on leg B, from takeoff of A to mid-stance.
    SingleSupportB,
}

impl Phase {
    /// Short name: `ss` or `ds`.
    pub fn short(self) -> &'static str {
        match self {
            Phase::DoubleSupport => "ds",
            _ => "ss",
        }
    }
}

/// A failed step: the reason, where and when.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepFailure {
    /// What happened.
    pub reason: FailureReason,
    /// In which phase.
    pub phase: Phase,
    /// Time since the section, s.
    pub t: f64,
    /// State at that time (foot A at x = 0).
    pub q: [f64; 6],
    /// The integrator's error, for [`FailureReason::IntegratorFailure`] and
    /// [`FailureReason::NonFinite`].
    pub integrator_error: Option<IntegratorError>,
}

/// Times, feet and states at the events of a completed step (foot A at
/// `x = 0`, time 0 at the starting section).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepEvents {
    /// Touchdown time, s.
    pub t_td: f64,
    /// State at touchdown.
    pub q_td: [f64; 6],
    /// Foot of leg B relative to foot A (the step length), m.
    pub foot_b: f64,
    /// Takeoff time of leg A, s.
    pub t_to: f64,
    /// State at takeoff.
    pub q_to: [f64; 6],
    /// Time of the next mid-stance, s.
    pub t_end: f64,
    /// State at the next mid-stance.
    pub q_end: [f64; 6],
    /// Step size to start the next step with, s.
    pub h_next: f64,
}

/// A completed step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    /// Where it started.
    pub start: SectionState,
    /// The next section state (relative to foot B).
    pub next: SectionState,
    /// Event times and states.
    pub events: StepEvents,
}

/// The result of one step: the step, or why it failed.
pub type StepOutcome = Result<Step, StepFailure>;

/// Receives the trajectory of a step as it is integrated.
pub trait StepObserver {
    /// A phase begins at time `t` with state `q`; `feet` are the feet of legs
    /// A and B, `None` when not in contact.
    fn phase_start(&mut self, _phase: Phase, _feet: [Option<f64>; 2], _t: f64, _q: &[f64; 6]) {}
    /// One accepted integration step with its dense output, cut at the event
    /// time for the last one of a phase.
    fn segment(&mut self, _phase: Phase, _feet: [Option<f64>; 2], _seg: &Segment<6>) {}
}

/// An observer that records nothing (the Poincaré map's hot path).
#[derive(Debug, Clone, Copy, Default)]
pub struct NoObserver;
impl StepObserver for NoObserver {}

/// The vector field and event functions of one phase of a step, as an
/// integrator [`Problem`]. Public so that the Poincaré crate can integrate the
/// same phases with its variational equations.
#[derive(Debug, Clone, Copy)]
pub struct PhaseProblem<'a> {
    /// The model.
    pub model: &'a Model,
    /// Failure limits (enter the event functions).
    pub limits: &'a Limits,
    /// Which phase.
    pub phase: Phase,
    /// Foot of leg A, m.
    pub foot_a: f64,
    /// Foot of leg B, m (unused in [`Phase::SingleSupportA`]).
    pub foot_b: f64,
}

impl PhaseProblem<'_> {
    /// The vector field of this phase on any scalar, with the foot of leg B
    /// given as a scalar too (it depends on the touchdown state).
    #[inline]
    pub fn rhs_generic<S: crate::Scalar>(&self, q: &[S; 6], foot_b: S) -> [S; 6] {
        let a = S::cst(self.foot_a);
        match self.phase {
            Phase::SingleSupportA => self.model.rhs(q, &[a]),
            Phase::DoubleSupport => self.model.rhs(q, &[a, foot_b]),
            Phase::SingleSupportB => self.model.rhs(q, &[foot_b]),
        }
    }

    /// The guard whose zero ends this phase normally (touchdown, takeoff,
    /// mid-stance), on any scalar.
    #[inline]
    pub fn primary_guard<S: crate::Scalar>(&self, q: &[S; 6], foot_b: S) -> S {
        match self.phase {
            Phase::SingleSupportA => self.model.swing_foot_height(q),
            Phase::DoubleSupport => self.model.unloading(q, S::cst(self.foot_a)),
            Phase::SingleSupportB => self.model.hip(q).0 - foot_b,
        }
    }

    /// Trunk-range guard: `trunk_max - |phi - pi/2|`.
    #[inline]
    fn trunk_guard(&self, q: &[f64; 6]) -> f64 {
        self.limits.trunk_max - (q[idx::PHI] - FRAC_PI_2).abs()
    }

    /// The five event values from the phase's primary and unloading guards
    /// and the hip height (fall, trunk range, stall follow from the state).
    #[inline]
    fn guards(&self, primary: f64, unloading: f64, yh: f64, q: &[f64; 6]) -> [f64; 5] {
        [primary, unloading, yh - self.limits.y_h_min, self.trunk_guard(q), q[idx::VX]]
    }

    /// The feet in contact, `[A, B]`.
    pub fn feet(&self) -> [Option<f64>; 2] {
        match self.phase {
            Phase::SingleSupportA => [Some(self.foot_a), None],
            Phase::DoubleSupport => [Some(self.foot_a), Some(self.foot_b)],
            Phase::SingleSupportB => [None, Some(self.foot_b)],
        }
    }
}

/// Event index of the guard that ends a phase normally; the others are
/// failures (unloading, fall, trunk range, stall).
pub const EV_PRIMARY: usize = 0;
const EV_UNLOAD: usize = 1;
const EV_FELL: usize = 2;
const EV_TRUNK: usize = 3;
const EV_STALL: usize = 4;

impl Problem<6, 5> for PhaseProblem<'_> {
    #[inline]
    fn rhs(&self, _t: f64, q: &[f64; 6]) -> [f64; 6] {
        match self.phase {
            Phase::SingleSupportA => self.model.rhs(q, &[self.foot_a]),
            Phase::DoubleSupport => self.model.rhs(q, &[self.foot_a, self.foot_b]),
            Phase::SingleSupportB => self.model.rhs(q, &[self.foot_b]),
        }
    }
    #[inline]
    fn events(&self, _t: f64, q: &[f64; 6]) -> [f64; 5] {
        let m = self.model;
        let (_, yh) = m.hip(q);
        let primary = self.primary_guard(q, self.foot_b);
        let unload = match self.phase {
            Phase::SingleSupportA => m.unloading(q, self.foot_a),
            _ => m.unloading(q, self.foot_b),
        };
        self.guards(primary, unload, yh, q)
    }
    #[inline]
    fn event(&self, k: usize, t: f64, q: &[f64; 6]) -> f64 {
        match k {
            EV_PRIMARY => self.primary_guard(q, self.foot_b),
            EV_FELL => self.model.hip(q).1 - self.limits.y_h_min,
            EV_TRUNK => self.trunk_guard(q),
            EV_STALL => q[idx::VX],
            _ => self.events(t, q)[k],
        }
    }
    #[inline]
    fn rhs_and_events(&self, _t: f64, q: &[f64; 6]) -> ([f64; 6], [f64; 5]) {
        let m = self.model;
        let (f, legs, (xh, yh)) = match self.phase {
            Phase::SingleSupportA => m.rhs_with_legs(q, &[self.foot_a]),
            Phase::DoubleSupport => m.rhs_with_legs(q, &[self.foot_a, self.foot_b]),
            Phase::SingleSupportB => m.rhs_with_legs(q, &[self.foot_b]),
        };
        let (primary, unloading) = match self.phase {
            Phase::SingleSupportA => (m.swing_foot_height_at(q, yh), legs[0].unloading()),
            Phase::DoubleSupport => (legs[0].unloading(), legs[1].unloading()),
            Phase::SingleSupportB => (xh - self.foot_b, legs[0].unloading()),
        };
        (f, self.guards(primary, unloading, yh, q))
    }
    fn directions(&self) -> [Direction; 5] {
        let primary = match self.phase {
            Phase::SingleSupportB => Direction::Rising,
            _ => Direction::Falling,
        };
        [primary, Direction::Falling, Direction::Falling, Direction::Falling, Direction::Falling]
    }
}

fn fail(reason: FailureReason, phase: Phase, t: f64, q: [f64; 6]) -> StepFailure {
    StepFailure { reason, phase, t, q, integrator_error: None }
}

/// The failure named by a non-primary event `k` of `phase`.
pub fn event_failure(phase: Phase, k: usize) -> FailureReason {
    match k {
        EV_UNLOAD if phase == Phase::DoubleSupport => FailureReason::LeadingLegLiftoff,
        EV_UNLOAD => FailureReason::Flight,
        EV_FELL => FailureReason::Fell,
        EV_TRUNK => FailureReason::TrunkOutOfRange,
        EV_STALL => FailureReason::Stalled,
        _ => FailureReason::IntegratorFailure,
    }
}

/// Guards that must hold when a phase starts; the events can only see a
/// crossing from the allowed side, so a guard already violated at the
/// start is reported here.
pub fn check_entry(p: &PhaseProblem<'_>, t: f64, q: &[f64; 6]) -> Result<(), StepFailure> {
    let g = p.events(t, q);
    let f = |r| Err(fail(r, p.phase, t, *q));
    if g[EV_FELL] <= 0.0 {
        return f(FailureReason::Fell);
    }
    if g[EV_TRUNK] <= 0.0 {
        return f(FailureReason::TrunkOutOfRange);
    }
    if g[EV_STALL] <= 0.0 {
        return f(FailureReason::Stalled);
    }
    match p.phase {
        Phase::SingleSupportA => {
            if g[EV_UNLOAD] <= 0.0 {
                return f(FailureReason::Flight);
            }
            if g[EV_PRIMARY] <= 0.0 {
                return f(FailureReason::SwingFootBelowGround);
            }
        }
        Phase::DoubleSupport => {
            // The new leg starts at rest length (F = 0): it must be
            // compressing, and its vertical GRF (from the hip torque alone)
            // must not pull on the ground.
            let m = p.model;
            let (xh, yh) = m.hip(q);
            let (vxh, vyh) = m.hip_velocity(q);
            let dx = xh - p.foot_b;
            let ldot = dx * vxh + yh * vyh;
            let lead = m.leg(q, p.foot_b);
            if ldot >= 0.0 || lead.grf_y < -1e-9 * m.m * m.g {
                return f(FailureReason::LeadingLegLiftoff);
            }
        }
        Phase::SingleSupportB => {
            if g[EV_PRIMARY] >= 0.0 {
                return f(FailureReason::MidStanceInDoubleSupport);
            }
            if g[EV_UNLOAD] <= 0.0 {
                return f(FailureReason::Flight);
            }
        }
    }
    Ok(())
}

fn run_phase<O: StepObserver>(
    p: &PhaseProblem<'_>,
    t0: f64,
    q0: [f64; 6],
    h0: Option<f64>,
    opts: &SimOptions,
    stats: &mut Stats,
    obs: &mut O,
) -> Result<Stop<6>, StepFailure> {
    check_entry(p, t0, &q0)?;
    let feet = p.feet();
    obs.phase_start(p.phase, feet, t0, &q0);
    let stop = integrate(p, t0, q0, opts.limits.t_max, h0, &opts.integrator, stats, |s| obs.segment(p.phase, feet, s))
        .map_err(|e| {
            let t = match e {
                IntegratorError::StepSizeTooSmall { t, .. }
                | IntegratorError::TooManySteps { t, .. }
                | IntegratorError::NonFinite { t } => t,
                IntegratorError::BadOption { .. } => t0,
            };
            StepFailure {
                reason: FailureReason::of_integrator_error(&e),
                phase: p.phase,
                t,
                q: q0,
                integrator_error: Some(e),
            }
        })?;
    match stop.event {
        Some(EV_PRIMARY) => Ok(stop),
        Some(k) => Err(fail(event_failure(p.phase, k), p.phase, stop.t, stop.y)),
        None => Err(fail(FailureReason::NoMidStance, p.phase, stop.t, stop.y)),
    }
}

/// One step of the walking map from the section state `z` (stance foot A at
/// `x = 0`, `t = 0`). `h0` is a first trial step size (e.g. the
/// `h_next` of the previous step). Work is added to `stats`.
pub fn step<O: StepObserver>(
    model: &Model,
    opts: &SimOptions,
    z: &SectionState,
    h0: Option<f64>,
    stats: &mut Stats,
    obs: &mut O,
) -> StepOutcome {
    step_at(model, opts, z, 0.0, h0, stats, obs)
}

/// [`step`] with the stance foot A at `x = foot_a` instead of 0 (the model is
/// invariant under horizontal translation; positions in the returned
/// [`StepEvents`] and failures are then in that frame).
pub fn step_at<O: StepObserver>(
    model: &Model,
    opts: &SimOptions,
    z: &SectionState,
    foot_a: f64,
    h0: Option<f64>,
    stats: &mut Stats,
    obs: &mut O,
) -> StepOutcome {
    let q0 = z.to_q(model.r_h, foot_a);
    if !z.to_array().iter().all(|v| v.is_finite()) {
        return Err(fail(FailureReason::InvalidState, Phase::SingleSupportA, 0.0, q0));
    }
    let mut p = PhaseProblem { model, limits: &opts.limits, phase: Phase::SingleSupportA, foot_a, foot_b: f64::NAN };
    let td = run_phase(&p, 0.0, q0, h0, opts, stats, obs)?;
    p.foot_b = model.touchdown_foot(&td.y);
    p.phase = Phase::DoubleSupport;
    let to = run_phase(&p, td.t, td.y, Some(td.h_next), opts, stats, obs)?;
    p.phase = Phase::SingleSupportB;
    let ms = run_phase(&p, to.t, to.y, Some(to.h_next), opts, stats, obs)?;
    let mut q_rel = ms.y;
    q_rel[idx::X] -= p.foot_b;
    Ok(Step {
        start: *z,
        next: SectionState::from_q(&q_rel, model.r_h),
        events: StepEvents {
            t_td: td.t,
            q_td: td.y,
            foot_b: p.foot_b - foot_a,
            t_to: to.t,
            q_to: to.y,
            t_end: ms.t,
            q_end: ms.y,
            h_next: ms.h_next,
        },
    })
}

/// What a biomechanist looks at in one step (mid-stance to mid-stance).
///
/// Leg A is the trailing leg (stance at the starting section), leg B the
/// leading one. Peaks and ranges are taken over the accepted integration
/// points and three Gauss–Legendre points inside each step; works are
/// integrated with the 3-point Gauss–Legendre rule on the dense output
/// (exact for the quintic pieces of the interpolant's error order).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct StepMetrics {
    /// Distance between the feet `x_B - x_A`, m.
    pub step_length: f64,
    /// Section to section time, s.
    pub step_time: f64,
    /// Time from the section to touchdown, s.
    pub t_touchdown: f64,
    /// Double support duration, s.
    pub ds_time: f64,
    /// `ds_time / step_time`.
    pub ds_fraction: f64,
    /// CoM displacement over step time, m/s.
    pub mean_speed: f64,
    /// Leg angle of B from the horizontal at touchdown, rad.
    pub touchdown_angle: f64,
    /// Peak spring force of leg A, N.
    pub peak_force_a: f64,
    /// Peak spring force of leg B, N.
    pub peak_force_b: f64,
    /// Peak total vertical GRF, N.
    pub peak_grf_y: f64,
    /// Peak |hip torque| of leg A, N m.
    pub peak_torque_a: f64,
    /// Peak |hip torque| of leg B, N m.
    pub peak_torque_b: f64,
    /// Peak |total hip torque| on the trunk, N m.
    pub peak_torque_total: f64,
    /// Smallest trunk angle, rad.
    pub phi_min: f64,
    /// Largest trunk angle, rad.
    pub phi_max: f64,
    /// Net work of both hip actuators over the step, J.
    pub hip_work: f64,
    /// Positive work of the hips, J.
    pub hip_work_positive: f64,
    /// Negative work of the hips, J (<= 0).
    pub hip_work_negative: f64,
    /// Jump of the total hip torque on the trunk at touchdown, N m: the
    /// torque of the landing leg B just after touchdown (it is zero before,
    /// a swing leg has no hip torque). Zero for FMCH, whose torque is
    /// proportional to the leg force, which is zero at touchdown
    /// (`l = l0`); `k_hip |psi_B - psi0|` for a linear hip spring.
    #[serde(default)]
    pub torque_jump_td: f64,
    /// Jump of the total hip torque at takeoff, N m: the torque of the
    /// leaving leg A just before takeoff (zero after). Zero for FMCH
    /// (takeoff is at zero leg force), not for a linear spring.
    #[serde(default)]
    pub torque_jump_to: f64,
}

/// Gauss–Legendre 3-point nodes on [0, 1] and weights.
const GL3: [(f64, f64); 3] =
    [(0.112_701_665_379_258_31, 5.0 / 18.0), (0.5, 8.0 / 18.0), (0.887_298_334_620_741_7, 5.0 / 18.0)];

/// Accumulates [`StepMetrics`] from the integration segments.
#[derive(Debug, Clone)]
pub struct MetricsObserver {
    model: Model,
    m: StepMetrics,
}

impl MetricsObserver {
    /// A fresh accumulator.
    pub fn new(model: Model) -> Self {
        Self { model, m: StepMetrics { phi_min: f64::INFINITY, phi_max: f64::NEG_INFINITY, ..Default::default() } }
    }
    fn sample(&mut self, feet: [Option<f64>; 2], q: &[f64; 6]) -> f64 {
        let m = &mut self.m;
        m.phi_min = m.phi_min.min(q[idx::PHI]);
        m.phi_max = m.phi_max.max(q[idx::PHI]);
        let (mut gy, mut tau, mut power) = (0.0, 0.0, 0.0);
        for (i, foot) in feet.iter().enumerate() {
            if let Some(x) = *foot {
                let leg = self.model.leg(q, x);
                gy += leg.grf_y;
                tau += leg.tau;
                power += self.model.hip_power(q, &leg, x);
                let (pf, pt) = if i == 0 {
                    (&mut m.peak_force_a, &mut m.peak_torque_a)
                } else {
                    (&mut m.peak_force_b, &mut m.peak_torque_b)
                };
                *pf = pf.max(leg.f);
                *pt = pt.max(leg.tau.abs());
            }
        }
        m.peak_grf_y = m.peak_grf_y.max(gy);
        m.peak_torque_total = m.peak_torque_total.max(tau.abs());
        power
    }
    /// The metrics of a completed step.
    pub fn finish(mut self, step: &Step) -> StepMetrics {
        let e = &step.events;
        let m = &mut self.m;
        m.step_length = e.foot_b;
        m.step_time = e.t_end;
        m.t_touchdown = e.t_td;
        m.ds_time = e.t_to - e.t_td;
        m.ds_fraction = m.ds_time / e.t_end;
        let x0 = step.start.to_q(self.model.r_h, 0.0)[idx::X];
        m.mean_speed = (e.q_end[idx::X] - x0) / e.t_end;
        let (xh, yh) = self.model.hip(&e.q_td);
        m.touchdown_angle = yh.atan2(e.foot_b - xh);
        // Step frame: foot A at x = 0, foot B at `foot_b`.
        m.torque_jump_td = self.model.leg(&e.q_td, e.foot_b).tau.abs();
        m.torque_jump_to = self.model.leg(&e.q_to, 0.0).tau.abs();
        self.m
    }
}

impl StepObserver for MetricsObserver {
    fn phase_start(&mut self, _phase: Phase, feet: [Option<f64>; 2], _t: f64, q: &[f64; 6]) {
        self.sample(feet, q);
    }
    fn segment(&mut self, _phase: Phase, feet: [Option<f64>; 2], seg: &Segment<6>) {
        let dt = seg.t_end - seg.t0;
        let mut w = 0.0;
        let mut w_abs = 0.0;
        for (node, weight) in GL3 {
            let p = self.sample(feet, &seg.eval(seg.t0 + node * dt));
            w += weight * p;
            w_abs += weight * p.abs();
        }
        self.sample(feet, &seg.eval(seg.t_end));
        self.m.hip_work += w * dt;
        self.m.hip_work_positive += 0.5 * (w_abs + w) * dt;
        self.m.hip_work_negative += 0.5 * (w - w_abs) * dt;
    }
}

/// A step observer that forwards to two observers.
pub struct Both<'a, A, B>(pub &'a mut A, pub &'a mut B);
impl<A: StepObserver, B: StepObserver> StepObserver for Both<'_, A, B> {
    fn phase_start(&mut self, phase: Phase, feet: [Option<f64>; 2], t: f64, q: &[f64; 6]) {
        self.0.phase_start(phase, feet, t, q);
        self.1.phase_start(phase, feet, t, q);
    }
    fn segment(&mut self, phase: Phase, feet: [Option<f64>; 2], seg: &Segment<6>) {
        self.0.segment(phase, feet, seg);
        self.1.segment(phase, feet, seg);
    }
}

/// One completed step of a walk, in the walk's global frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepRecord {
    /// Step number, from 0.
    pub index: usize,
    /// Time of the starting section, s.
    pub t_start: f64,
    /// Position of the stance foot at the starting section, m.
    pub foot_start: f64,
    /// The step itself (in its local frame).
    pub step: Step,
    /// Its metrics.
    pub metrics: StepMetrics,
}

/// The result of [`walk`].
#[derive(Debug, Clone, PartialEq)]
pub struct Walk {
    /// The steps completed.
    pub steps: Vec<StepRecord>,
    /// Why the walk stopped early, with the index of the failed step.
    pub failure: Option<(usize, StepFailure)>,
    /// Integration work.
    pub stats: Stats,
}

impl Walk {
    /// The last section state reached.
    pub fn last_state(&self, z0: &SectionState) -> SectionState {
        self.steps.last().map(|s| s.step.next).unwrap_or(*z0)
    }
}

/// Receives the trajectory of a walk in its global frame.
pub trait WalkObserver {
    /// As [`StepObserver::phase_start`], with the step number, global time
    /// offset and foot offset of the step, and which global leg (0 or 1) is
    /// leg A.
    fn phase_start(&mut self, _ctx: &StepContext, _phase: Phase, _feet: [Option<f64>; 2], _t: f64, _q: &[f64; 6]) {}
    /// As [`StepObserver::segment`].
    fn segment(&mut self, _ctx: &StepContext, _phase: Phase, _feet: [Option<f64>; 2], _seg: &Segment<6>) {}
}

impl WalkObserver for NoObserver {}

/// Where a step sits in a walk.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepContext {
    /// Step number.
    pub index: usize,
    /// Global time of the step's start, s.
    pub t_offset: f64,
    /// Global position of foot A, m.
    pub x_offset: f64,
    /// Global leg label (0 or 1) of leg A.
    pub leg_a: usize,
}

struct Adapter<'a, W> {
    ctx: StepContext,
    inner: &'a mut W,
}
impl<W: WalkObserver> StepObserver for Adapter<'_, W> {
    fn phase_start(&mut self, phase: Phase, feet: [Option<f64>; 2], t: f64, q: &[f64; 6]) {
        self.inner.phase_start(&self.ctx, phase, feet, t, q);
    }
    fn segment(&mut self, phase: Phase, feet: [Option<f64>; 2], seg: &Segment<6>) {
        self.inner.segment(&self.ctx, phase, feet, seg);
    }
}

/// Walks up to `n_steps` steps from `z0`, stopping at the first failure.
///
/// Parameters and options are validated first; an invalid value is an
/// error (not a failed walk).
pub fn walk<W: WalkObserver>(
    params: &Params,
    opts: &SimOptions,
    z0: &SectionState,
    n_steps: usize,
    obs: &mut W,
) -> Result<Walk, ParamError> {
    params.validate()?;
    opts.validate(params.l0)?;
    let model = Model::new(params);
    let mut out = Walk { steps: Vec::with_capacity(n_steps.min(100_000)), failure: None, stats: Stats::default() };
    let (mut z, mut t_off, mut x_off, mut h) = (*z0, 0.0, 0.0, None);
    for index in 0..n_steps {
        let ctx = StepContext { index, t_offset: t_off, x_offset: x_off, leg_a: index % 2 };
        let mut metrics = MetricsObserver::new(model);
        let mut adapter = Adapter { ctx, inner: obs };
        let res = step(&model, opts, &z, h, &mut out.stats, &mut Both(&mut metrics, &mut adapter));
        match res {
            Ok(s) => {
                let m = metrics.finish(&s);
                out.steps.push(StepRecord { index, t_start: t_off, foot_start: x_off, step: s, metrics: m });
                t_off += s.events.t_end;
                x_off += s.events.foot_b;
                h = Some(s.events.h_next);
                z = s.next;
            }
            Err(f) => {
                out.failure = Some((index, f));
                break;
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::Params;

    /// `events`, `event(k)` and `rhs_and_events` are three codings of the
    /// same guards (the last two are the integrator's fast paths), and
    /// `rhs_and_events` also codes `rhs`: they must agree to rounding at any
    /// state of any phase, for every controller.
    #[test]
    fn the_three_event_codings_and_the_field_agree() {
        let limits = Limits::default();
        for hip in crate::HipKind::ALL {
            let params = Params { hip, k_hip: 150.0, ..Params::default() };
            let model = Model::new(&params);
            for phase in [Phase::SingleSupportA, Phase::DoubleSupport, Phase::SingleSupportB] {
                let p = PhaseProblem { model: &model, limits: &limits, phase, foot_a: 0.0, foot_b: 0.55 };
                for k in 0..40 {
                    // States around the paper's mid-stance state, hip from
                    // behind foot A to beyond foot B.
                    let s = k as f64 / 39.0;
                    let z = SectionState {
                        y_h: 0.93 + 0.06 * s,
                        vx: 0.8 + 0.4 * s,
                        vy: 0.05 * (7.0 * s).sin(),
                        phi: FRAC_PI_2 + 0.1 * (5.0 * s).cos(),
                        dphi: 0.3 * (3.0 * s).sin(),
                    };
                    let q = z.to_q(params.r_h, -0.2 + 0.9 * s);
                    let all = p.events(0.0, &q);
                    let (f, fused) = p.rhs_and_events(0.0, &q);
                    let plain = p.rhs(0.0, &q);
                    let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * (1.0 + a.abs().max(b.abs()));
                    for i in 0..6 {
                        assert!(close(f[i], plain[i]), "{hip:?} {phase:?} rhs[{i}]: {} vs {}", f[i], plain[i]);
                    }
                    for j in 0..5 {
                        let one = p.event(j, 0.0, &q);
                        assert!(all[j].is_finite(), "{hip:?} {phase:?} event {j} not finite");
                        assert!(close(all[j], one), "{hip:?} {phase:?} event {j}: events {} event(k) {one}", all[j]);
                        assert!(
                            close(all[j], fused[j]),
                            "{hip:?} {phase:?} event {j}: events {} fused {}",
                            all[j],
                            fused[j]
                        );
                    }
                }
            }
        }
    }
}
