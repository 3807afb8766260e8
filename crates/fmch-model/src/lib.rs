//! # fmch-model: the BTSLIP walking template with a compliant hip
//!
//! A rigid trunk on two massless spring legs (BTSLIP), with the hip torque
//! from FMCH (force-modulated compliant hip), a linear hip spring, VPP
//! control or none, and the swing leg placed by VBLA or at a fixed angle of
//! attack. The equations and conventions are those of `docs/model.md`.
//!
//! ## Simulate a step
//!
//! ```
//! use fmch_model::{Model, NoObserver, Params, SectionState, SimOptions, Stats, step};
//! let params = Params::default(); // the paper's Table II case
//! let model = Model::new(&params);
//! let mut stats = Stats::default();
//! let s = step(&model, &SimOptions::default(), &SectionState::default(), None, &mut stats, &mut NoObserver)
//!     .expect("the paper's gait takes a step");
//! assert!((s.next.vx - 1.0).abs() < 0.05);
//! ```
//!
//! ## Walk many steps
//!
//! [`walk()`] runs up to `n` steps, returning each step's [`StepMetrics`] and,
//! if it stopped early, the [`FailureReason`]; [`walk_pipelined`] gives the
//! same walk with the metrics computed on a second thread, as `fmch
//! simulate` runs it. A [`TrajectoryRecorder`]
//! samples the trajectory for tables and plots.
//!
//! ## Modules
//!
//! * [`params`]: [`Params`] and [`PARAMS`] (every parameter declared once,
//!   with its unit, allowed range and the paper's default), [`HipController`], [`LegPlacement`], validation.
//! * [`dynamics`]: the equations of motion (eq. 1–5) on any [`Scalar`].
//! * [`mod@walk`]: the hybrid cycle (single support, touchdown, double support,
//!   takeoff, mid-stance section), failures, metrics.
//! * [`integrator`]: Dormand–Prince 5(4) with dense output and events.
//! * [`scalar`]: `f64` and forward-mode [`Dual`] numbers.
//! * [`trajectory`]: uniform-time sampling of a walk.
//!
//! ## Reference
//! M. A. Sharbafi and A. Seyfarth, "FMCH: a new model for human-like postural
//! control in walking" (eq. 1–19, Tables I–II).

#![warn(missing_docs)]
// Numerical kernels index several fixed-size arrays in lockstep; index
// loops say that more plainly than zipped iterators.
#![allow(clippy::needless_range_loop)]

pub mod dynamics;
pub mod integrator;
pub mod params;
pub mod scalar;
pub mod trajectory;
pub mod walk;

pub use dynamics::{Body, Leg, Model, wrap_angle};
pub use integrator::{
    Direction, IntegratorError, IntegratorOptions, Method, NoSegments, Problem, Segment, SegmentObserver, Stats, Stop,
    integrate, integrate_with_events,
};
pub use params::{
    HipController, HipKind, LegKind, LegPlacement, Limit, N_PARAMS, PARAM_NAMES, PARAMS, ParamError, ParamInfo, Params,
    Range, Role, Size, UsedBy, param_info,
};
pub use scalar::{Dual, Scalar};
pub use trajectory::{LegSample, TrajectoryPoint, TrajectoryRecorder};
pub use walk::{
    FailureReason, Limits, MetricSet, MetricsObserver, NoObserver, Phase, PhaseProblem, SectionState, SimOptions, Step,
    StepContext, StepEvents, StepFailure, StepMetrics, StepObserver, StepOutcome, StepRecord, StepSizes, Walk,
    WalkObserver, step, walk, walk_pipelined, walk_with,
};
