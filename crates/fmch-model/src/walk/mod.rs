//! The hybrid walking cycle: one step from mid-stance to the next mid-stance
//! on the other leg, and walks of many steps.
//!
//! One step (`docs/model.md`, "Gait cycle, events, section"):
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

mod driver;
mod failure;
mod metrics;
mod options;
mod phase;
mod section;

pub use driver::*;
pub use failure::*;
pub use metrics::*;
pub use options::*;
pub use phase::*;
pub use section::*;

use crate::dynamics::{Body, Model};
use crate::integrator::{Pending, Segment, Stats};
use crate::params::{ParamError, Params};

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
    fn phase_start(&mut self, _ctx: &StepContext, _phase: Phase, _feet: [Option<f64>; 2], _t: f64, _q: &Body<f64>) {}
    /// As [`StepObserver::segment`].
    fn segment(&mut self, _ctx: &StepContext, _phase: Phase, _feet: [Option<f64>; 2], _seg: &Segment<6>) {}
    /// Whether [`WalkObserver::segment`] wants every integration step.
    fn observes(&self) -> bool {
        true
    }
}

impl WalkObserver for NoObserver {
    fn observes(&self) -> bool {
        false
    }
}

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
    fn phase_start(&mut self, phase: Phase, feet: [Option<f64>; 2], t: f64, q: &Body<f64>) {
        self.inner.phase_start(&self.ctx, phase, feet, t, q);
    }
    fn segment(&mut self, phase: Phase, feet: [Option<f64>; 2], seg: &Segment<6>) {
        self.inner.segment(&self.ctx, phase, feet, seg);
    }
    fn observes(&self) -> bool {
        self.inner.observes()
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
    walk_with(params, opts, z0, n_steps, MetricSet::All, obs)
}

/// [`walk`] computing only the metrics of `set`: with
/// [`MetricSet::Events`] the same steps, failure and section states (the
/// integration does not depend on what observes it) for about half the
/// work, since no integration step needs its dense output; only
/// `Stats::rhs_evals` is smaller.
pub fn walk_with<W: WalkObserver>(
    params: &Params,
    opts: &SimOptions,
    z0: &SectionState,
    n_steps: usize,
    set: MetricSet,
    obs: &mut W,
) -> Result<Walk, ParamError> {
    let model = checked_model(params, opts)?;
    // One observer for the walk: `take` hands out a step's metrics and keeps
    // its buffers for the next step.
    let mut metrics = MetricsObserver::with_set(model, set);
    let mut steps = Vec::with_capacity(n_steps.min(100_000));
    let (failure, stats) = walk_steps(&model, opts, z0, n_steps, obs, &mut metrics, |metrics, done| {
        let m = metrics.take(&done.step);
        steps.push(done.with(m));
        true
    });
    Ok(Walk { steps, failure, stats })
}

/// [`walk`] with the step metrics computed on a second thread while the
/// walk goes on: the same [`Walk`], bit for bit, in about 1.25 times the
/// time of the bare steps instead of 2 when a second core is free
/// (`cargo bench -p fmch-model --bench walk`).
///
/// The integration records what [`MetricsObserver`] would receive (the
/// phase starts and the integration steps with their dense output) and
/// hands each completed step's record to a thread that replays it into the
/// metrics observer, in step order. `obs` stays on the calling thread.
/// With one step, where [`std::thread::available_parallelism`] reports a
/// single core, or when no thread can be spawned, this is [`walk`]. It
/// saves time, not work (the metrics cost the same, on another core): for
/// a command that walks once; a sweep, whose cores are busy with other
/// points, uses [`walk`].
pub fn walk_pipelined<W: WalkObserver>(
    params: &Params,
    opts: &SimOptions,
    z0: &SectionState,
    n_steps: usize,
    obs: &mut W,
) -> Result<Walk, ParamError> {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    if n_steps < 2 || cores < 2 {
        return walk(params, opts, z0, n_steps, obs);
    }
    let model = checked_model(params, opts)?;
    // Steps per message: a wake-up of the metrics thread (a system call
    // when it waits) costs about as much as a step's metrics.
    const BATCH: usize = 32;
    // Messages in flight: enough to ride out the metrics' uneven cost per
    // step (a few MB of records at most).
    const IN_FLIGHT: usize = 8;
    let (to_metrics, records) = std::sync::mpsc::sync_channel::<Tape>(IN_FLIGHT);
    let (recycle, spent) = std::sync::mpsc::channel::<Tape>();
    std::thread::scope(|scope| {
        let limits = opts.limits;
        let spawned = std::thread::Builder::new().name("fmch-metrics".into()).spawn_scoped(scope, move || {
            let mut metrics = MetricsObserver::new(model);
            let mut steps = Vec::with_capacity(n_steps.min(100_000));
            let mut stats = Stats::default();
            for mut tape in records {
                tape.replay(&model, &limits, &mut metrics, &mut steps, &mut stats);
                tape.clear();
                // The walk may have ended and dropped its end: nothing to do.
                let _ = recycle.send(tape);
            }
            (steps, stats)
        });
        // No thread to be had: the same walk on this one.
        let Ok(worker) = spawned else { return walk(params, opts, z0, n_steps, obs) };
        let mut tape = Tape::default();
        let (failure, mut stats) = walk_steps(&model, opts, z0, n_steps, obs, &mut tape, |tape, done| {
            tape.items.push(Observed::Done);
            tape.done.push(done);
            if tape.done.len() < BATCH && done.index + 1 < n_steps {
                return true;
            }
            let next = spent.try_recv().unwrap_or_default();
            // A send fails only when the metrics thread has stopped (it
            // panicked); the join below passes its panic on.
            to_metrics.send(std::mem::replace(tape, next)).is_ok()
        });
        // What was recorded since the last batch: the steps before a
        // failure, and the failed step's own integration steps, whose dense
        // output `walk` builds too (the same count of evaluations); the
        // metrics of a step that did not end are dropped, as in `walk`.
        let rest = std::mem::take(&mut tape);
        if !rest.is_empty() {
            let _ = to_metrics.send(rest);
        }
        drop(to_metrics);
        let (steps, dense) = worker.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic));
        stats.add(&dense);
        Ok(Walk { steps, failure, stats })
    })
}

/// The model of a walk, once its parameters and options are validated (an
/// invalid value is an error, not a failed walk).
fn checked_model(params: &Params, opts: &SimOptions) -> Result<Model, ParamError> {
    params.validate()?;
    opts.validate(params.l0)?;
    Ok(Model::new(params))
}

/// A completed step of a walk, before its metrics.
#[derive(Debug, Clone, Copy)]
struct Done {
    index: usize,
    t_start: f64,
    foot_start: f64,
    step: Step,
}

impl Done {
    fn with(self, metrics: StepMetrics) -> StepRecord {
        StepRecord { index: self.index, t_start: self.t_start, foot_start: self.foot_start, step: self.step, metrics }
    }
}

/// One call a [`StepObserver`] received, or the end of a step. The
/// segments, pending steps and completed steps themselves are in
/// [`Tape`]'s own lists, in the same order (an entry here is a tenth of
/// their size).
#[derive(Debug, Clone, Copy)]
enum Observed {
    Phase { phase: Phase, feet: [Option<f64>; 2], t: f64, q: Body<f64> },
    Segment { phase: Phase, feet: [Option<f64>; 2] },
    Pending { phase: Phase, feet: [Option<f64>; 2] },
    Done,
}

/// A step observer that records the calls it receives and the ends of the
/// steps, to replay them into a [`MetricsObserver`] on another thread.
#[derive(Debug, Default)]
struct Tape {
    items: Vec<Observed>,
    segments: Vec<Segment<6>>,
    pending: Vec<Pending<6>>,
    done: Vec<Done>,
}

impl Tape {
    /// Replays the calls into `metrics`, pushing the record of each step
    /// that ends to `steps`; a pending integration step's dense output is
    /// built on its phase's problem (`model`, `limits`), its evaluations
    /// added to `stats`. A step not ended is left in `metrics` (only the
    /// last, failed step of a walk has none).
    fn replay(
        &self,
        model: &Model,
        limits: &Limits,
        metrics: &mut MetricsObserver,
        steps: &mut Vec<StepRecord>,
        stats: &mut Stats,
    ) {
        let (mut segments, mut pending, mut done) = (self.segments.iter(), self.pending.iter(), self.done.iter());
        for o in &self.items {
            match o {
                Observed::Phase { phase, feet, t, q } => metrics.phase_start(*phase, *feet, *t, q),
                Observed::Segment { phase, feet } => {
                    let seg = segments.next().expect("a segment per entry");
                    metrics.segment(*phase, *feet, seg);
                }
                Observed::Pending { phase, feet } => {
                    let step = pending.next().expect("a pending step per entry");
                    // The walk's steps have foot A at x = 0 (`step`); a
                    // foot not in contact enters no field of the phase.
                    let [a, b] = *feet;
                    let p = PhaseProblem {
                        model,
                        limits,
                        phase: *phase,
                        foot_a: a.unwrap_or(0.0),
                        foot_b: b.unwrap_or(f64::NAN),
                    };
                    metrics.segment(*phase, *feet, &step.build(&p, stats));
                }
                Observed::Done => {
                    let done = done.next().expect("a step per entry");
                    let m = metrics.take(&done.step);
                    steps.push(done.with(m));
                }
            }
        }
    }
    fn is_empty(&self) -> bool {
        self.items.is_empty()
    }
    fn clear(&mut self) {
        self.items.clear();
        self.segments.clear();
        self.pending.clear();
        self.done.clear();
    }
}

impl StepObserver for Tape {
    fn phase_start(&mut self, phase: Phase, feet: [Option<f64>; 2], t: f64, q: &Body<f64>) {
        self.items.push(Observed::Phase { phase, feet, t, q: *q });
    }
    fn segment(&mut self, phase: Phase, feet: [Option<f64>; 2], seg: &Segment<6>) {
        self.items.push(Observed::Segment { phase, feet });
        self.segments.push(*seg);
    }
    fn defers(&self) -> bool {
        true
    }
    fn pending(&mut self, phase: Phase, feet: [Option<f64>; 2], step: &Pending<6>) {
        self.items.push(Observed::Pending { phase, feet });
        self.pending.push(*step);
    }
}

/// The walk itself: steps from `z0` with `metrics` and `obs` observing,
/// handing each completed step to `done` (which returns whether to go on),
/// until `n_steps`, a failure (returned with its step's index) or `done`
/// says stop.
fn walk_steps<W: WalkObserver, M: StepObserver>(
    model: &Model,
    opts: &SimOptions,
    z0: &SectionState,
    n_steps: usize,
    obs: &mut W,
    metrics: &mut M,
    mut done: impl FnMut(&mut M, Done) -> bool,
) -> (Option<(usize, StepFailure)>, Stats) {
    let mut stats = Stats::default();
    let (mut z, mut t_off, mut x_off, mut h) = (*z0, 0.0, 0.0, None);
    for index in 0..n_steps {
        let ctx = StepContext { index, t_offset: t_off, x_offset: x_off, leg_a: index % 2 };
        let mut adapter = Adapter { ctx, inner: obs };
        match step(model, opts, &z, h, &mut stats, &mut Both(metrics, &mut adapter)) {
            Ok(s) => {
                if !done(metrics, Done { index, t_start: t_off, foot_start: x_off, step: s }) {
                    break;
                }
                t_off += s.events.t_end;
                x_off += s.events.foot_b;
                h = Some(s.events.h_next);
                z = s.next;
            }
            Err(f) => return (Some((index, f)), stats),
        }
    }
    (None, stats)
}
