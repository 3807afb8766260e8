//! The hybrid step driver: SS1, touchdown, DS, takeoff, SS2, mid-stance.
//!
//! [`drive`] is the one place that knows the phase sequence of a step, the
//! entry checks of each phase, which event ends it and which failure every
//! other event names, and where leg B's foot lands. What is integrated
//! along each phase, and what happens to the extended state at each event,
//! is a [`HybridFlow`]: the plain step ([`step_at`]) integrates the six
//! body states; the variational Jacobian of `fmch_poincare` integrates them
//! with their sensitivities and applies the saltation matrices in
//! [`HybridFlow::reset`]. So the two cannot drift apart.

use super::phase::{EV_PRIMARY, check_entry, event_failure, fail};
use super::{FailureReason, Phase, PhaseProblem, SectionState, SimOptions, StepFailure};
use crate::dynamics::{Body, Model};
use crate::integrator::{
    IntegratorError, Pending, Problem, Segment, SegmentObserver, Stats, Stop, integrate_with_events,
};

/// Times, feet and states at the events of a completed step (foot A at
/// `x = 0`, time 0 at the starting section).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepEvents {
    /// Touchdown time, s.
    pub t_td: f64,
    /// State at touchdown.
    pub q_td: Body<f64>,
    /// Foot of leg B relative to foot A (the step length), m.
    pub foot_b: f64,
    /// Takeoff time of leg A, s.
    pub t_to: f64,
    /// State at takeoff.
    pub q_to: Body<f64>,
    /// Time of the next mid-stance, s.
    pub t_end: f64,
    /// State at the next mid-stance.
    pub q_end: Body<f64>,
    /// Step sizes to start the next step's phases with.
    pub h_next: StepSizes,
}

/// First trial step sizes for the phases of a step, s: what a step hands to
/// the next one of the same walk (or a neighbouring start), so that neither
/// phase begins with a step the controller is about to reject.
///
/// Double support needs much shorter steps than the single support before
/// it (at Table II, 0.026 s against 0.042 s at rtol = atol = 1e-8): started
/// with the step size carried over from single support, its first trial
/// step is rejected. `double` is what the previous step's double support
/// learnt instead (the controller's proposal after its first accepted
/// step).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepSizes {
    /// First step of single support (from the section), s.
    pub single: f64,
    /// First step of double support (from touchdown), s.
    pub double: f64,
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
    fn phase_start(&mut self, _phase: Phase, _feet: [Option<f64>; 2], _t: f64, _q: &Body<f64>) {}
    /// One accepted integration step with its dense output, cut at the event
    /// time for the last one of a phase.
    fn segment(&mut self, _phase: Phase, _feet: [Option<f64>; 2], _seg: &Segment<6>) {}
    /// Whether [`StepObserver::segment`] wants every integration step (when
    /// not, continuous extensions are built only where events need them).
    fn observes(&self) -> bool {
        true
    }
    /// Whether an observer that [`observes`](StepObserver::observes) takes
    /// the integration steps that no event needed a continuous extension
    /// for unbuilt, in [`StepObserver::pending`] ([`SegmentObserver::defers`]).
    fn defers(&self) -> bool {
        false
    }
    /// An integration step whose dense output is left to the observer: it
    /// is [`Pending::build`] on the phase's [`PhaseProblem`].
    fn pending(&mut self, _phase: Phase, _feet: [Option<f64>; 2], _step: &Pending<6>) {}
}

/// An observer that records nothing (the Poincaré map's hot path).
#[derive(Debug, Clone, Copy, Default)]
pub struct NoObserver;
impl StepObserver for NoObserver {
    fn observes(&self) -> bool {
        false
    }
}

/// What the step driver integrates: an extended state of `N` components
/// whose first six are the body state `q` (a [`Body`] as an array), with
/// the vector field and guards of each phase, and a reset at each event.
pub trait HybridFlow<const N: usize> {
    /// The integrator problem of one phase (its five events are those of
    /// [`PhaseProblem`], on the first six components).
    type Phase<'a>: Problem<N, 5>;
    /// The problem of the phase described by `p` (whose `foot_b` is set once
    /// leg B has landed).
    fn problem<'a>(p: PhaseProblem<'a>) -> Self::Phase<'a>;
    /// The extended state at the start of the step, from the body state.
    fn initial(&mut self, q0: &Body<f64>) -> [f64; N];
    /// Called at each event that ends a phase normally, with the extended
    /// state there: `before` is the phase that ended, `after` the next one
    /// (`None` at the final section; in it leg B's foot is already placed).
    /// The body state must be left unchanged (the model's resets only place
    /// a foot); sensitivities jump here. An error fails the step at the
    /// event with that reason.
    fn reset(
        &mut self,
        before: &PhaseProblem<'_>,
        after: Option<&PhaseProblem<'_>>,
        y: &mut [f64; N],
    ) -> Result<(), FailureReason>;
    /// A phase begins at `t` with body state `q`.
    fn phase_start(&mut self, _phase: Phase, _feet: [Option<f64>; 2], _t: f64, _q: &Body<f64>) {}
    /// One accepted integration step (cut at the event time for the last one
    /// of a phase).
    fn segment(&mut self, _phase: Phase, _feet: [Option<f64>; 2], _seg: &Segment<N>) {}
    /// Whether [`HybridFlow::segment`] wants every step (when not, the
    /// integrator skips continuous extensions no event needs).
    fn observes(&self) -> bool {
        true
    }
    /// As [`StepObserver::defers`].
    fn defers(&self) -> bool {
        false
    }
    /// As [`StepObserver::pending`].
    fn pending(&mut self, _phase: Phase, _feet: [Option<f64>; 2], _step: &Pending<N>) {}
}

/// A flow's segment hook as the integrator's observer of one phase.
struct Sink<'f, F> {
    flow: &'f mut F,
    phase: Phase,
    feet: [Option<f64>; 2],
}

impl<const N: usize, F: HybridFlow<N>> SegmentObserver<N> for Sink<'_, F> {
    fn wants_segments(&self) -> bool {
        self.flow.observes()
    }
    fn segment(&mut self, seg: &Segment<N>) {
        self.flow.segment(self.phase, self.feet, seg);
    }
    fn defers(&self) -> bool {
        self.flow.defers()
    }
    fn pending(&mut self, step: &Pending<N>) {
        self.flow.pending(self.phase, self.feet, step);
    }
}

/// The body state: the first six components of an extended state.
#[inline]
pub fn body<const N: usize>(y: &[f64; N]) -> Body<f64> {
    Body { x: y[0], y: y[1], phi: y[2], vx: y[3], vy: y[4], dphi: y[5] }
}

/// Where a driven step ended each phase (extended states, foot A's frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DrivenStep<const N: usize> {
    /// Touchdown of leg B.
    pub td: Stop<N>,
    /// Takeoff of leg A.
    pub to: Stop<N>,
    /// The next mid-stance section.
    pub ms: Stop<N>,
    /// Where leg B's foot landed, m (same frame as `foot_a`).
    pub foot_b: f64,
}

/// One step of the walking cycle from the body state `q0` with the stance
/// foot A at `x = foot_a` and time 0, integrating `flow` (module docs).
///
/// Per phase: the entry guards (`check_entry` semantics: a guard already
/// violated when the phase starts is a failure of that phase), the
/// integration to the first event, and the event's meaning (the phase's
/// primary guard ends it; any other names a [`FailureReason`]; none before
/// `t_max` is [`FailureReason::NoMidStance`]). At touchdown leg B's foot is
/// placed by [`Model::touchdown_foot`]. The step size carries over
/// from double to single support; `h0` gives the first trial steps of
/// single and double support (`None`: both from the field, by
/// [`crate::integrator::initial_step`]).
pub fn drive<const N: usize, F: HybridFlow<N>>(
    flow: &mut F,
    model: &Model,
    opts: &SimOptions,
    q0: &Body<f64>,
    foot_a: f64,
    h0: Option<StepSizes>,
    stats: &mut Stats,
) -> Result<DrivenStep<N>, StepFailure> {
    if !q0.is_finite() {
        return Err(fail(FailureReason::InvalidState, Phase::SingleSupportA, 0.0, *q0));
    }
    let mut p = PhaseProblem { model, limits: &opts.limits, phase: Phase::SingleSupportA, foot_a, foot_b: f64::NAN };
    let y0 = flow.initial(q0);
    let mut td = run_phase(flow, &p, 0.0, y0, h0.map(|h| h.single), opts, stats)?;
    let before = p;
    p.foot_b = model.touchdown_foot(&body(&td.y));
    p.phase = Phase::DoubleSupport;
    reset(flow, &before, Some(&p), &mut td)?;
    // Double support needs shorter steps than the single support before it:
    // without a hint its first step comes from the field (`initial_step`),
    // not from single support's step size, which it would mostly reject.
    let h_ds = h0.map(|h| h.double);
    let mut to = run_phase(flow, &p, td.t, td.y, h_ds, opts, stats)?;
    let before = p;
    p.phase = Phase::SingleSupportB;
    reset(flow, &before, Some(&p), &mut to)?;
    let mut ms = run_phase(flow, &p, to.t, to.y, Some(to.h_next), opts, stats)?;
    reset(flow, &p, None, &mut ms)?;
    Ok(DrivenStep { td, to, ms, foot_b: p.foot_b })
}

/// The flow's reset at the event that ended `before`; a refusal fails the
/// step there.
fn reset<const N: usize, F: HybridFlow<N>>(
    flow: &mut F,
    before: &PhaseProblem<'_>,
    after: Option<&PhaseProblem<'_>>,
    stop: &mut Stop<N>,
) -> Result<(), StepFailure> {
    let q = body(&stop.y);
    flow.reset(before, after, &mut stop.y).map_err(|r| fail(r, before.phase, stop.t, q))?;
    debug_assert_eq!(body(&stop.y), q, "a reset changed the body state");
    Ok(())
}

/// One phase: entry guards, integration to the first event, and the event's
/// meaning.
fn run_phase<const N: usize, F: HybridFlow<N>>(
    flow: &mut F,
    p: &PhaseProblem<'_>,
    t0: f64,
    y0: [f64; N],
    h0: Option<f64>,
    opts: &SimOptions,
    stats: &mut Stats,
) -> Result<Stop<N>, StepFailure> {
    let q0 = body(&y0);
    let prob = F::problem(*p);
    // The guards at the start, checked here and handed to the integrator,
    // which starts from them.
    let g0 = prob.events(t0, &y0);
    check_entry(p, t0, &q0, &g0)?;
    let feet = p.feet();
    flow.phase_start(p.phase, feet, t0, &q0);
    let sink = Sink { flow, phase: p.phase, feet };
    let stop = integrate_with_events(&prob, t0, y0, Some(g0), opts.limits.t_max, h0, &opts.integrator, stats, sink)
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
        Some(k) => Err(fail(event_failure(p.phase, k), p.phase, stop.t, body(&stop.y))),
        None => Err(fail(FailureReason::NoMidStance, p.phase, stop.t, body(&stop.y))),
    }
}

/// The plain step: the six body states, nothing to reset, segments to a
/// [`StepObserver`].
struct Plain<'o, O>(&'o mut O);

impl<O: StepObserver> HybridFlow<6> for Plain<'_, O> {
    type Phase<'a> = PhaseProblem<'a>;
    #[inline]
    fn problem<'a>(p: PhaseProblem<'a>) -> PhaseProblem<'a> {
        p
    }
    fn initial(&mut self, q0: &Body<f64>) -> [f64; 6] {
        (*q0).into()
    }
    #[inline]
    fn reset(
        &mut self,
        _: &PhaseProblem<'_>,
        _: Option<&PhaseProblem<'_>>,
        _: &mut [f64; 6],
    ) -> Result<(), FailureReason> {
        Ok(())
    }
    fn phase_start(&mut self, phase: Phase, feet: [Option<f64>; 2], t: f64, q: &Body<f64>) {
        self.0.phase_start(phase, feet, t, q);
    }
    fn segment(&mut self, phase: Phase, feet: [Option<f64>; 2], seg: &Segment<6>) {
        self.0.segment(phase, feet, seg);
    }
    fn observes(&self) -> bool {
        self.0.observes()
    }
    fn defers(&self) -> bool {
        self.0.defers()
    }
    fn pending(&mut self, phase: Phase, feet: [Option<f64>; 2], step: &Pending<6>) {
        self.0.pending(phase, feet, step);
    }
}

/// One step of the walking map from the section state `z` (stance foot A at
/// `x = 0`, `t = 0`). `h0` holds first trial step sizes (e.g. the
/// `h_next` of the previous step). Work is added to `stats`.
pub fn step<O: StepObserver>(
    model: &Model,
    opts: &SimOptions,
    z: &SectionState,
    h0: Option<StepSizes>,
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
    h0: Option<StepSizes>,
    stats: &mut Stats,
    obs: &mut O,
) -> StepOutcome {
    let q0 = z.to_q(model.r_h, foot_a);
    if !z.to_array().iter().all(|v| v.is_finite()) {
        return Err(fail(FailureReason::InvalidState, Phase::SingleSupportA, 0.0, q0));
    }
    let d = drive(&mut Plain(obs), model, opts, &q0, foot_a, h0, stats)?;
    let mut q_rel = body(&d.ms.y);
    q_rel.x -= d.foot_b;
    Ok(Step {
        start: *z,
        next: SectionState::from_q(&q_rel, model.r_h),
        events: StepEvents {
            t_td: d.td.t,
            q_td: body(&d.td.y),
            foot_b: d.foot_b - foot_a,
            t_to: d.to.t,
            q_to: body(&d.to.y),
            t_end: d.ms.t,
            q_end: body(&d.ms.y),
            h_next: StepSizes { single: d.ms.h_next, double: d.to.h_first },
        },
    })
}
