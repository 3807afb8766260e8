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
use crate::integrator::{Segment, Stats};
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
    params.validate()?;
    opts.validate(params.l0)?;
    let model = Model::new(params);
    let mut out = Walk { steps: Vec::with_capacity(n_steps.min(100_000)), failure: None, stats: Stats::default() };
    let (mut z, mut t_off, mut x_off, mut h) = (*z0, 0.0, 0.0, None);
    // One observer for the walk: `take` hands out a step's metrics and keeps
    // its buffers for the next step.
    let mut metrics = MetricsObserver::new(model);
    for index in 0..n_steps {
        let ctx = StepContext { index, t_offset: t_off, x_offset: x_off, leg_a: index % 2 };
        let mut adapter = Adapter { ctx, inner: obs };
        let res = step(&model, opts, &z, h, &mut out.stats, &mut Both(&mut metrics, &mut adapter));
        match res {
            Ok(s) => {
                let m = metrics.take(&s);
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
