//! An adaptive Dormand–Prince 5(4) integrator on a fixed-size state, with
//! dense output and located, direction-filtered events.
//!
//! Why it is written here and not taken from a crate is recorded in
//! `docs/dependencies.md`: the crates that fit either locate events on a
//! low-order interpolant (event times off by up to 2e-4) or keep their state on
//! the heap. This module does neither:
//!
//! * the state is a `[f64; N]` array; one step allocates nothing;
//! * the method ([`Method`]) is Dormand & Prince's RK5(4)7FM (FSAL, 6 new
//!   right-hand-side evaluations per step) with the PI step-size controller
//!   and the 4th-order continuous extension of Hairer, Nørsett & Wanner,
//!   *Solving Ordinary Differential Equations I*, 2nd ed., Sec. II.4–II.6
//!   (code `DOPRI5`), or their 8(5,3) pair `DOP853` (Sec. II.10; 12
//!   evaluations per step) with its 7th-order continuous extension, built
//!   (3 more evaluations) only for the steps that need it;
//! * after every accepted step each event function `g_k(t, y)` is compared
//!   with its value at the start of the step; a sign change in the requested
//!   direction is located on the dense output by the Illinois variant of
//!   regula falsi, which keeps the root bracketed, to a time tolerance of
//!   [`IntegratorOptions::event_tol`] (default 1e-13 s). The earliest event
//!   of the step ends the integration; the returned point lies on the far
//!   side of the crossing (or on it), so an event whose function is exactly
//!   zero at the start of the next phase cannot fire again at once: a
//!   crossing needs a strictly signed value before it;
//! * an event function that dips across zero and back inside one step (a
//!   near-grazing touchdown) has the same sign at both step ends. A guard
//!   whose smaller end value `|g|` is within [`DIP_SAFETY`] times the dip a
//!   parabola through its last three accepted values allows inside the step
//!   (`|g''| h^2 / 8`, from their second divided difference) is first
//!   sampled at the midpoint of the cubic Hermite interpolant through the
//!   step's ends, which needs no evaluation of the field; unless the parabola
//!   through these three samples, its midpoint lowered by a margin, stays
//!   clearly above zero (`hermite_clears`), the guard is sampled at the
//!   step's midpoint on the dense output; when the parabola
//!   through start, midpoint and end has its extremum inside the step on the
//!   crossing side (or near it), the extremum is searched for on the dense
//!   output and, when it lies past zero, the first crossing is located in
//!   the bracket from the step start (see `find_dip`). The first step of a
//!   call, which has no history, is always sampled at the Hermite midpoint.
//!   Far from zero this costs a few multiplications per event and step; a
//!   sampled step costs one evaluation of the event functions, two when the
//!   dense output is needed;
//! * a right-hand side that is NaN or infinite makes the step fail; the step
//!   is retried smaller (the NaN may come from a trial step that left the
//!   field's domain), and if it is still non-finite when the step falls
//!   below `h_min` the error is [`IntegratorError::NonFinite`], not
//!   [`IntegratorError::StepSizeTooSmall`].
//!
//! All events are terminal: the caller decides what happens next (a phase
//! change in the walking model, a bounce in a test).

/// Which sign changes of an event function count.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// From strictly negative to non-negative.
    Rising,
    /// From strictly positive to non-positive.
    Falling,
    /// Either of the above.
    Either,
}

impl Direction {
    fn crossed(self, before: f64, after: f64) -> bool {
        match self {
            Direction::Rising => before < 0.0 && after >= 0.0,
            Direction::Falling => before > 0.0 && after <= 0.0,
            Direction::Either => (before < 0.0 && after >= 0.0) || (before > 0.0 && after <= 0.0),
        }
    }
    /// True when `g` lies on the far side of (or on) the crossing that
    /// started from `before`.
    fn is_past(before: f64, g: f64) -> bool {
        if before < 0.0 { g >= 0.0 } else { g <= 0.0 }
    }
    /// The sign `s` such that a crossing in this direction from `before`
    /// is `s g` going from positive to non-positive; 0 when no crossing can
    /// start from `before` (it is zero, or on the wrong side).
    #[inline]
    fn orientation(self, before: f64) -> f64 {
        match self {
            Direction::Falling if before > 0.0 => 1.0,
            Direction::Rising if before < 0.0 => -1.0,
            Direction::Either if before > 0.0 => 1.0,
            Direction::Either if before < 0.0 => -1.0,
            _ => 0.0,
        }
    }
}

/// The largest factor by which the step size may grow after the first
/// accepted step of an integration that started from [`initial_step`]'s
/// estimate (SUNDIALS' CVODE and ARKODE use the same bound, their
/// `etamx1`); every later step grows by at most the pair's own factor (6
/// for DOP853, 10 for DOPRI5). The estimate is Hairer's, which is
/// cautious where `atol` is much below `rtol |y|` (components near zero
/// set the norm): on the Table II step at rtol 1e-8, atol 1e-10 its first
/// step is small enough that the per-step bound costs a whole integration
/// step (DOP853: 14 → 13 steps, 182 → 170 evaluations; the state and event
/// times as close to a 1e-13 step as before, `examples/step_accuracy`).
/// Over the `eval_census` example's 324 starts at rtol 1e-8 the cold steps
/// take 2.2% fewer evaluations with atol 1e-10 and the same with atol 1e-8
/// and 1e-9, where the bound does not bind after the first step (nor at
/// rtol = atol = 1e-10 or 1e-6 on the Table II step). A handed-in first
/// step (a warm start) grows by the pair's factor, as every later step.
pub const FIRST_FAC_MAX: f64 = 1e4;

/// Safety factor of the in-step dip test: a guard is sampled inside a step
/// when its smaller end value (oriented towards the crossing) is below
/// `DIP_SAFETY * |g''| h^2 / 8`, the largest dip below the chord of a
/// parabola with the estimated curvature. 4 allows the curvature to vary by
/// a factor of 4 across the three-point stencil before a dip can be
/// missed; it is small enough that in the walking model only the steps
/// next to an event (and the first step of each phase) are sampled.
pub const DIP_SAFETY: f64 = 4.0;

/// An initial-value problem with `N` states and `M` event functions.
pub trait Problem<const N: usize, const M: usize> {
    /// The vector field `y' = f(t, y)`.
    fn rhs(&self, t: f64, y: &[f64; N]) -> [f64; N];
    /// The vector field written into `out` (every component). The default
    /// copies [`Problem::rhs`]; a problem with many states overrides it so
    /// that the Runge–Kutta stages are written in place, without a
    /// temporary array per stage (for the 42-state variational flow the
    /// copies were 16% of a Jacobian's time).
    #[inline]
    fn rhs_into(&self, t: f64, y: &[f64; N], out: &mut [f64; N]) {
        *out = self.rhs(t, y);
    }
    /// The event functions `g_k(t, y)`; event `k` fires where `g_k`
    /// crosses zero in direction `directions()[k]`.
    fn events(&self, t: f64, y: &[f64; N]) -> [f64; M];
    /// The direction filter of each event.
    fn directions(&self) -> [Direction; M];
    /// How many leading components enter the error norm (default all).
    /// Quadrature states that only accumulate an integral can be left out.
    fn error_dims(&self) -> usize {
        N
    }
    /// Components from this index on are constant in time: the field
    /// writes 0 for them (default: none, `N`). DOP853's stage sums for long
    /// states skip them (a stage state's constant tail is the step's start
    /// state); the variational flow's sensitivity row of the foot `x_B` is
    /// such a tail.
    #[inline]
    fn varying_dims(&self) -> usize {
        N
    }
    /// How many leading components the event functions read (default all).
    /// While locating an event the integrator interpolates only these: the
    /// variational flow's events read the 6 states, not their 36
    /// sensitivities.
    fn event_dims(&self) -> usize {
        N
    }
    /// Event function `k` alone (used while locating a crossing); problems
    /// with costly event sets override it.
    #[inline]
    fn event(&self, k: usize, t: f64, y: &[f64; N]) -> f64 {
        self.events(t, y)[k]
    }
    /// The vector field and the event functions at one point; problems whose
    /// events reuse the field's intermediate values override it. The
    /// integrator calls it for the last (FSAL) stage of every step.
    #[inline]
    fn rhs_and_events(&self, t: f64, y: &[f64; N]) -> ([f64; N], [f64; M]) {
        (self.rhs(t, y), self.events(t, y))
    }
    /// [`Problem::rhs_and_events`] with the field written into `out` (as
    /// [`Problem::rhs_into`]).
    #[inline]
    fn rhs_and_events_into(&self, t: f64, y: &[f64; N], out: &mut [f64; N]) -> [f64; M] {
        let (f, g) = self.rhs_and_events(t, y);
        *out = f;
        g
    }
}

/// Tolerances and limits of one integration. All times in seconds.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IntegratorOptions {
    /// Relative tolerance of the local error, in (0, 0.1]; default 1e-8.
    pub rtol: f64,
    /// Absolute tolerance of the local error, > 0; default 1e-8.
    pub atol: f64,
    /// Largest step, s; bounds how far an event can hide inside one step.
    /// Default 0.05.
    pub h_max: f64,
    /// Smallest step before giving up, s; default 1e-12.
    pub h_min: f64,
    /// Accepted plus rejected steps before giving up; default 100 000.
    pub max_steps: usize,
    /// Width of the final bracket around an event time, s; default 1e-13.
    pub event_tol: f64,
    /// When set, take steps of exactly this size with no error control
    /// (used to measure the order of the method). Default `None`.
    pub fixed_step: Option<f64>,
    /// The Runge–Kutta pair; default [`Method::Dop853`].
    pub method: Method,
}

impl Default for IntegratorOptions {
    fn default() -> Self {
        Self {
            rtol: 1e-8,
            atol: 1e-8,
            h_max: 0.05,
            h_min: 1e-12,
            max_steps: 100_000,
            event_tol: 1e-13,
            fixed_step: None,
            method: Method::Dop853,
        }
    }
}

/// Work counters, accumulated over every call that receives them.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Stats {
    /// Right-hand-side evaluations.
    pub rhs_evals: u64,
    /// Accepted steps.
    pub accepted: u64,
    /// Rejected steps.
    pub rejected: u64,
    /// Evaluations of the event functions (step ends and root iterations).
    pub event_evals: u64,
}

impl Stats {
    /// Adds another counter set into this one.
    pub fn add(&mut self, other: &Stats) {
        self.rhs_evals += other.rhs_evals;
        self.accepted += other.accepted;
        self.rejected += other.rejected;
        self.event_evals += other.event_evals;
    }
}

/// Why an integration could not go on.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum IntegratorError {
    /// The step size controller asked for a step below `h_min`.
    #[error("step size {h:e} s below the minimum at t = {t} s")]
    StepSizeTooSmall {
        /// Time reached, s.
        t: f64,
        /// Step size requested, s.
        h: f64,
    },
    /// `max_steps` steps were taken.
    #[error("more than {steps} steps before t = {t} s")]
    TooManySteps {
        /// Time reached, s.
        t: f64,
        /// Steps taken.
        steps: usize,
    },
    /// The right-hand side or the state became NaN or infinite (and stayed
    /// so for every trial step down to `h_min`).
    #[error("non-finite state at t = {t} s")]
    NonFinite {
        /// Time reached, s.
        t: f64,
    },
    /// The options are out of range.
    #[error("invalid integrator option {field}: {why}")]
    BadOption {
        /// The offending field.
        field: &'static str,
        /// What was expected.
        why: &'static str,
    },
}

/// Where an integration stopped.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stop<const N: usize> {
    /// Time, s.
    pub t: f64,
    /// State at `t`.
    pub y: [f64; N],
    /// Index of the event that stopped it, `None` when `t_end` was reached.
    pub event: Option<usize>,
    /// A step size to start the next phase with.
    pub h_next: f64,
    /// The controller's proposal after the first accepted step of this
    /// call: an estimate of a good first step from the same start (`h_next`
    /// when no step was taken).
    pub h_first: f64,
}

/// One accepted step with its continuous extension, handed to observers.
#[derive(Debug, Clone, Copy)]
pub struct Segment<const N: usize> {
    /// Start of the step.
    pub t0: f64,
    /// Full step size (the interpolant is defined on `[t0, t0 + h]`).
    pub h: f64,
    /// Where the step is cut: `t0 + h`, or an event time inside it.
    pub t_end: f64,
    /// The interpolant's coefficient vectors (Hairer's `RCONT`): five for
    /// DOPRI5's 4th-order extension, eight for DOP853's 7th-order one.
    rcont: [[f64; N]; 8],
    /// Whether all eight are used.
    high: bool,
}

impl<const N: usize> Segment<N> {
    /// The continuous extension at `t` in `[t0, t0 + h]` (4th order for
    /// [`Method::Dopri5`], 7th for [`Method::Dop853`]): with `s = (t - t0) /
    /// h`, `r0 + s (r1 + (1 - s) (r2 + s (r3 + (1 - s) (r4 + ...))))`.
    #[inline]
    pub fn eval(&self, t: f64) -> [f64; N] {
        self.eval_leading(t, N)
    }

    /// The leading `dims` components of [`Segment::eval`] (the rest are
    /// zero), for event functions that read only those.
    #[inline]
    fn eval_leading(&self, t: f64, dims: usize) -> [f64; N] {
        let th = (t - self.t0) / self.h;
        let th1 = 1.0 - th;
        let r = &self.rcont;
        let mut y = [0.0; N];
        if self.high {
            for i in 0..dims.min(N) {
                let tail = r[4][i] + th * (r[5][i] + th1 * (r[6][i] + th * r[7][i]));
                y[i] = r[0][i] + th * (r[1][i] + th1 * (r[2][i] + th * (r[3][i] + th1 * tail)));
            }
        } else {
            for i in 0..dims.min(N) {
                y[i] = r[0][i] + th * (r[1][i] + th1 * (r[2][i] + th * (r[3][i] + th1 * r[4][i])));
            }
        }
        y
    }
}

/// An accepted DOP853 step with what its continuous extension is built
/// from, for an observer that builds it later, or on another thread
/// ([`SegmentObserver::defers`]). [`Pending::build`] gives the [`Segment`]
/// the integrator would have built, bit for bit.
#[derive(Debug, Clone, Copy)]
pub struct Pending<const N: usize> {
    t0: f64,
    h: f64,
    t_end: f64,
    y: [f64; N],
    k1: [f64; N],
    y_new: [f64; N],
    k_new: [f64; N],
    /// The stages the extension reads besides `k1`: the sixth to the
    /// twelfth of the step's twelve (the second to the fifth enter only
    /// through `y_new`).
    stages: [[f64; N]; 7],
}

impl<const N: usize> Pending<N> {
    /// The step's continuous extension from the problem it was integrated
    /// on (three evaluations of the field, added to `stats`).
    pub fn build<const M: usize, P: Problem<N, M>>(&self, p: &P, stats: &mut Stats) -> Segment<N> {
        let mut stages = [[0.0; N]; 11];
        stages[4..].copy_from_slice(&self.stages);
        let rcont =
            <Dop853 as Pair<N>>::dense(p, self.t0, &self.y, &self.k1, self.h, &self.y_new, &self.k_new, &stages, stats);
        Segment { t0: self.t0, h: self.h, t_end: self.t_end, rcont, high: true }
    }
}

/// Receives the accepted steps of an integration.
pub trait SegmentObserver<const N: usize> {
    /// Whether [`SegmentObserver::segment`] is to be called. When not, a
    /// step's continuous extension is built only when an event needs it
    /// (for DOP853 it costs three extra evaluations of the field).
    fn wants_segments(&self) -> bool {
        true
    }
    /// One accepted step, cut at the event time for the last one.
    fn segment(&mut self, seg: &Segment<N>);
    /// Whether a step whose continuous extension no event needed goes to
    /// [`SegmentObserver::pending`] unbuilt instead of to
    /// [`SegmentObserver::segment`] (DOP853 only; for DOPRI5 every step goes
    /// to `segment`).
    fn defers(&self) -> bool {
        false
    }
    /// An accepted step whose continuous extension is left to the observer
    /// (when it [`defers`](SegmentObserver::defers)).
    fn pending(&mut self, _step: &Pending<N>) {}
}

impl<const N: usize, F: FnMut(&Segment<N>)> SegmentObserver<N> for F {
    #[inline]
    fn segment(&mut self, seg: &Segment<N>) {
        self(seg)
    }
}

/// An observer of nothing: the integrator builds no continuous extension it
/// does not need.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoSegments;

impl<const N: usize> SegmentObserver<N> for NoSegments {
    fn wants_segments(&self) -> bool {
        false
    }
    fn segment(&mut self, _: &Segment<N>) {}
}

// Dormand–Prince RK5(4)7FM coefficients (Hairer, Nørsett & Wanner, Table II.5.2).
const C2: f64 = 1.0 / 5.0;
const C3: f64 = 3.0 / 10.0;
const C4: f64 = 4.0 / 5.0;
const C5: f64 = 8.0 / 9.0;
const A21: f64 = 1.0 / 5.0;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
const A71: f64 = 35.0 / 384.0;
const A73: f64 = 500.0 / 1113.0;
const A74: f64 = 125.0 / 192.0;
const A75: f64 = -2187.0 / 6784.0;
const A76: f64 = 11.0 / 84.0;
// Error estimate: 5th- minus 4th-order weights.
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;
// Continuous extension (Hairer's DOPRI5 `CONTD5`).
const D1: f64 = -12715105075.0 / 11282082432.0;
const D3: f64 = 87487479700.0 / 32700410799.0;
const D4: f64 = -10690763975.0 / 1880347072.0;
const D5: f64 = 701980252875.0 / 199316789632.0;
const D6: f64 = -1453857185.0 / 822651844.0;
const D7: f64 = 69997945.0 / 29380423.0;

// Step-size control (Hairer's DOPRI5).
const DP5_BETA: f64 = 0.04;

/// Whether every component is finite. `|v| <= f64::MAX` is false for
/// infinities and NaN; folded with `&` (no early exit) it is one
/// comparison per component, which the compiler does two at a time, and
/// it needs no integer constants (`f64::is_finite` compares the bits with
/// two, which the step loop reloaded for every component once it had no
/// registers to spare for them).
#[inline]
fn all_finite<const N: usize>(y: &[f64; N]) -> bool {
    y.iter().fold(true, |ok, v| ok & (v.abs() <= f64::MAX))
}

impl IntegratorOptions {
    /// Checks every field; the error names the field and the allowed range.
    pub fn validate(&self) -> Result<(), IntegratorError> {
        let bad = |field, why| Err(IntegratorError::BadOption { field, why });
        if !(self.rtol > 0.0 && self.rtol <= 0.1) {
            return bad("rtol", "must be in (0, 0.1]");
        }
        if !(self.atol > 0.0 && self.atol.is_finite()) {
            return bad("atol", "must be finite and > 0");
        }
        if !(self.h_max > 0.0 && self.h_max.is_finite()) {
            return bad("h_max", "must be finite and > 0");
        }
        if !(self.h_min > 0.0 && self.h_min < self.h_max) {
            return bad("h_min", "must be > 0 and below h_max");
        }
        if self.max_steps == 0 {
            return bad("max_steps", "must be at least 1");
        }
        if !(self.event_tol > 0.0 && self.event_tol <= 1e-6) {
            return bad("event_tol", "must be in (0, 1e-6]");
        }
        if let Some(h) = self.fixed_step
            && !(h > 0.0 && h.is_finite())
        {
            return bad("fixed_step", "must be finite and > 0");
        }
        Ok(())
    }
}

/// `log2 x` for the step-size controller, to 1e-5 absolute: the exponent
/// from the bits and a polynomial in the mantissa. A step-size factor
/// needs no more, and the controller sits on the critical path of every
/// step. Deterministic: plain IEEE arithmetic.
#[inline]
fn fast_log2(x: f64) -> f64 {
    let bits = x.to_bits();
    let exp = ((bits >> 52) & 0x7ff) as i64 - 1023;
    let m = f64::from_bits((bits & 0x000f_ffff_ffff_ffff) | 0x3ff0_0000_0000_0000); // in [1, 2)
    let t = m - 1.0;
    // Least-squares degree-6 fit of log2(1 + t) on [0, 1] at Chebyshev
    // nodes, p(0) = 0 exactly; max error 9e-6.
    let p = t
        * (1.442_683_251_938_520_6
            + t * (-0.720_442_370_216_297_6
                + t * (0.469_301_685_910_083_25
                    + t * (-0.303_389_664_359_917_65
                        + t * (0.146_433_611_444_560_63 + t * -0.034_595_209_977_773_09)))));
    exp as f64 + p
}

/// `2^y` for the step-size controller, to 1e-6 relative.
#[inline]
fn fast_exp2(y: f64) -> f64 {
    let y = y.clamp(-1000.0, 1000.0);
    // floor(y) by truncation (`f64::floor` is a libm call without SSE4.1).
    let tr = y as i64 as f64;
    let k = if tr > y { tr - 1.0 } else { tr };
    let f = y - k; // in [0, 1)
    // Least-squares degree-5 fit of 2^f on [0, 1), p(0) = 1 exactly; max
    // relative error 2e-7.
    let p = 1.0
        + f * (0.693_147_577_469_276_7
            + f * (0.240_206_874_048_200_8
                + f * (0.055_658_664_213_100_07 + f * (0.009_196_802_063_373_035 + f * 0.001_789_665_033_963_551_8))));
    p * f64::from_bits(((k as i64 + 1023) as u64) << 52)
}

mod dop853;
use dop853::Dop853;

/// The Runge–Kutta pair of an integration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Dormand & Prince 5(4), 7 stages with FSAL (6 new evaluations per
    /// step), PI step control and a free 4th-order continuous extension.
    Dopri5,
    /// Dormand & Prince 8(5,3), 12 stages (12 evaluations per step with the
    /// one at the new point), and a 7th-order continuous extension that
    /// costs 3 more evaluations in the steps that need it (an event to
    /// locate, a dip to sample, an observer that wants every step).
    #[default]
    Dop853,
}

/// A Runge–Kutta pair as the loop of [`integrate`] uses it. `k1` is the
/// field at the step's start and `k_new` at its end (the loop evaluates it
/// together with the events; it is the next step's `k1`).
trait Pair<const N: usize> {
    /// The stage derivatives between `k1` and `k_new` a trial step keeps for
    /// its error estimate and continuous extension.
    type Stages: Copy;
    /// Order of the propagated solution (for the initial step).
    const ORDER: f64;
    /// Whether the continuous extension uses all eight coefficient vectors.
    const HIGH: bool;
    /// Step-size controller: `h_new = h / fac`, `fac = err^EXPO1 /
    /// err_old^BETA / SAFE` clamped to `[1 / FAC_MAX, 1 / FAC_MIN]`
    /// (`1 / FIRST_FAC_MAX` for the first step from an estimate).
    const EXPO1: f64;
    /// Safety factor of the controller: the step aims at an error estimate
    /// of about `SAFE^(1 / EXPO1)`.
    const SAFE: f64;
    /// Weight of the previous accepted error (PI control; 0 for plain I).
    const BETA: f64;
    /// Smallest step-size factor.
    const FAC_MIN: f64;
    /// Evaluations of the field per trial step, `k_new` included.
    const EVALS: u64;
    /// Largest step-size factor.
    const FAC_MAX: f64;
    /// Stage storage to reuse across the trial steps of one integration
    /// (large for the variational state: filled in place, not returned).
    fn stages() -> Self::Stages;
    /// The new state of a trial step of size `h` (the last stage is taken at
    /// `t_new`, exactly `t_end` for the last step), its stages written to
    /// `k`.
    #[allow(clippy::too_many_arguments)]
    fn trial<const M: usize, P: Problem<N, M>>(
        p: &P,
        t: f64,
        y: &[f64; N],
        k1: &[f64; N],
        h: f64,
        t_new: f64,
        k: &mut Self::Stages,
    ) -> [f64; N];
    /// The scaled error norm of a trial step over its first `nd` components
    /// (accepted when <= 1).
    #[allow(clippy::too_many_arguments)]
    fn error(
        h: f64,
        k1: &[f64; N],
        stages: &Self::Stages,
        k_new: &[f64; N],
        y: &[f64; N],
        y_new: &[f64; N],
        opts: &IntegratorOptions,
        nd: usize,
    ) -> f64;
    /// The coefficient vectors of the continuous extension of an accepted
    /// step (extra evaluations are added to `stats`).
    #[allow(clippy::too_many_arguments)]
    fn dense<const M: usize, P: Problem<N, M>>(
        p: &P,
        t: f64,
        y: &[f64; N],
        k1: &[f64; N],
        h: f64,
        y_new: &[f64; N],
        k_new: &[f64; N],
        stages: &Self::Stages,
        stats: &mut Stats,
    ) -> [[f64; N]; 8];
    /// An accepted step for an observer that builds its continuous
    /// extension itself, where the pair supports that.
    #[allow(clippy::too_many_arguments)]
    fn pending(
        _t: f64,
        _h: f64,
        _t_end: f64,
        _y: &[f64; N],
        _k1: &[f64; N],
        _y_new: &[f64; N],
        _k_new: &[f64; N],
        _stages: &Self::Stages,
    ) -> Option<Pending<N>> {
        None
    }
}

/// Dormand–Prince 5(4) ([`Method::Dopri5`]).
struct Dopri5;

impl<const N: usize> Pair<N> for Dopri5 {
    /// `k2 .. k6`.
    type Stages = [[f64; N]; 5];
    const ORDER: f64 = 5.0;
    const HIGH: bool = false;
    const EXPO1: f64 = 0.2 - DP5_BETA * 0.75;
    const BETA: f64 = DP5_BETA;
    const SAFE: f64 = 0.9;
    const FAC_MIN: f64 = 0.2; // a step may shrink by at most 5x
    const FAC_MAX: f64 = 10.0; // and grow by at most 10x
    const EVALS: u64 = 6;
    fn stages() -> [[f64; N]; 5] {
        [[0.0; N]; 5]
    }
    #[inline]
    fn trial<const M: usize, P: Problem<N, M>>(
        p: &P,
        t: f64,
        y: &[f64; N],
        k1: &[f64; N],
        h: f64,
        t_new: f64,
        k: &mut [[f64; N]; 5],
    ) -> [f64; N] {
        let mut yt = [0.0; N];
        for i in 0..N {
            yt[i] = y[i] + h * A21 * k1[i];
        }
        let k2 = p.rhs(t + C2 * h, &yt);
        for i in 0..N {
            yt[i] = y[i] + h * (A31 * k1[i] + A32 * k2[i]);
        }
        let k3 = p.rhs(t + C3 * h, &yt);
        for i in 0..N {
            yt[i] = y[i] + h * (A41 * k1[i] + A42 * k2[i] + A43 * k3[i]);
        }
        let k4 = p.rhs(t + C4 * h, &yt);
        for i in 0..N {
            yt[i] = y[i] + h * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i]);
        }
        let k5 = p.rhs(t + C5 * h, &yt);
        for i in 0..N {
            yt[i] = y[i] + h * (A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i] + A65 * k5[i]);
        }
        let k6 = p.rhs(t_new, &yt);
        let mut y_new = [0.0; N];
        for i in 0..N {
            y_new[i] = y[i] + h * (A71 * k1[i] + A73 * k3[i] + A74 * k4[i] + A75 * k5[i] + A76 * k6[i]);
        }
        *k = [k2, k3, k4, k5, k6];
        y_new
    }
    #[inline]
    fn error(
        h: f64,
        k1: &[f64; N],
        k: &[[f64; N]; 5],
        k7: &[f64; N],
        y: &[f64; N],
        y_new: &[f64; N],
        opts: &IntegratorOptions,
        nd: usize,
    ) -> f64 {
        let [_, k3, k4, k5, k6] = k;
        let mut s = 0.0;
        for i in 0..nd {
            let e = h * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i]);
            let sc = opts.atol + opts.rtol * y[i].abs().max(y_new[i].abs());
            s += (e / sc) * (e / sc);
        }
        (s / nd as f64).sqrt()
    }
    #[inline]
    fn dense<const M: usize, P: Problem<N, M>>(
        _p: &P,
        _t: f64,
        y: &[f64; N],
        k1: &[f64; N],
        h: f64,
        y_new: &[f64; N],
        k7: &[f64; N],
        k: &[[f64; N]; 5],
        _stats: &mut Stats,
    ) -> [[f64; N]; 8] {
        let [_, k3, k4, k5, k6] = k;
        let mut r = [[0.0; N]; 8];
        for i in 0..N {
            let ydiff = y_new[i] - y[i];
            let bspl = h * k1[i] - ydiff;
            r[0][i] = y[i];
            r[1][i] = ydiff;
            r[2][i] = bspl;
            r[3][i] = ydiff - h * k7[i] - bspl;
            r[4][i] = h * (D1 * k1[i] + D3 * k3[i] + D4 * k4[i] + D5 * k5[i] + D6 * k6[i] + D7 * k7[i]);
        }
        r
    }
}

/// A starting step size from the vector field alone (Hairer's `HINIT`), for
/// a method of order `order`.
pub fn initial_step<const N: usize, const M: usize, P: Problem<N, M>>(
    p: &P,
    t0: f64,
    y0: &[f64; N],
    f0: &[f64; N],
    opts: &IntegratorOptions,
    stats: &mut Stats,
) -> f64 {
    let order = match opts.method {
        Method::Dopri5 => <Dopri5 as Pair<N>>::ORDER,
        Method::Dop853 => <Dop853 as Pair<N>>::ORDER,
    };
    let nd = p.error_dims().clamp(1, N);
    let sc = |i: usize| opts.atol + opts.rtol * y0[i].abs();
    let (mut dnf, mut dny) = (0.0, 0.0);
    for i in 0..nd {
        dnf += (f0[i] / sc(i)).powi(2);
        dny += (y0[i] / sc(i)).powi(2);
    }
    let mut h = if dnf <= 1e-10 || dny <= 1e-10 { 1e-6 } else { 0.01 * (dny / dnf).sqrt() };
    h = h.min(opts.h_max);
    let mut y1 = [0.0; N];
    for i in 0..N {
        y1[i] = y0[i] + h * f0[i];
    }
    let f1 = p.rhs(t0 + h, &y1);
    stats.rhs_evals += 1;
    let mut der2 = 0.0;
    for i in 0..nd {
        der2 += ((f1[i] - f0[i]) / sc(i)).powi(2);
    }
    let der2 = der2.sqrt() / h;
    let der12 = der2.max(dnf.sqrt());
    let h1 = if der12 <= 1e-15 { (h * 1e-3).max(1e-6) } else { (0.01 / der12).powf(1.0 / order) };
    (100.0 * h).min(h1).min(opts.h_max).max(opts.h_min * 10.0)
}

/// Integrates `p` from `(t0, y0)` until the first event or `t_end`, with the
/// pair [`IntegratorOptions::method`].
///
/// `h0` is the first trial step (`None`: estimated with [`initial_step`]).
/// `observe` receives each accepted step with its continuous extension, cut
/// at the event time for the last one (a closure `|seg| ...` is an
/// observer; [`NoSegments`] observes nothing). Work is added to `stats`.
// Each argument is a distinct input of one integration; bundling them would
// only move the list into a struct literal at every call.
#[allow(clippy::too_many_arguments)]
pub fn integrate<const N: usize, const M: usize, P, O>(
    p: &P,
    t0: f64,
    y0: [f64; N],
    t_end: f64,
    h0: Option<f64>,
    opts: &IntegratorOptions,
    stats: &mut Stats,
    observe: O,
) -> Result<Stop<N>, IntegratorError>
where
    P: Problem<N, M>,
    O: SegmentObserver<N>,
{
    integrate_with_events(p, t0, y0, None, t_end, h0, opts, stats, observe)
}

/// [`integrate`] with the event values at the start, `g0 = p.events(t0,
/// &y0)`, already known (`None`: computed here), so that a caller that
/// has checked them (the walk's entry guards) does not have them computed
/// twice. They must be that function's values; the results are then
/// [`integrate`]'s bits.
#[allow(clippy::too_many_arguments)]
pub fn integrate_with_events<const N: usize, const M: usize, P, O>(
    p: &P,
    t0: f64,
    y0: [f64; N],
    g0: Option<[f64; M]>,
    t_end: f64,
    h0: Option<f64>,
    opts: &IntegratorOptions,
    stats: &mut Stats,
    observe: O,
) -> Result<Stop<N>, IntegratorError>
where
    P: Problem<N, M>,
    O: SegmentObserver<N>,
{
    match opts.method {
        Method::Dopri5 => run::<Dopri5, N, M, P, O>(p, t0, y0, g0, t_end, h0, opts, stats, observe),
        Method::Dop853 => run::<Dop853, N, M, P, O>(p, t0, y0, g0, t_end, h0, opts, stats, observe),
    }
}

/// Which instruction set the integrator's two vector kernels run on.
///
/// The DOP853 trial step (twelve stages and their sums) and its continuous
/// extension are built twice: for any x86-64 processor (SSE2, the default
/// target) and for x86-64-v3 (AVX2, FMA, BMI1/2, LZCNT, MOVBE, F16C; most
/// x86-64 processors since about 2015). Each call picks the second when the
/// processor has those features. The two do the same operations in the same
/// order: Rust fuses no multiplication and addition into an FMA and reorders
/// no floating-point sum unless the code asks, and this code does not, so
/// both round alike and give the same bits (`tests/isa.rs` checks walks,
/// metrics and failures; `fmch-poincare`'s checks the variational
/// Jacobian). The wider one is faster (README, Speed).
pub mod isa {
    use std::sync::atomic::{AtomicU8, Ordering};

    /// 0: not decided yet; 1: portable (SSE2); 2: x86-64-v3.
    static CHOICE: AtomicU8 = AtomicU8::new(0);

    /// Whether the kernels run their x86-64-v3 versions: on a processor
    /// that has the features ([`available`]), unless the environment
    /// variable `FMCH_ISA` is `portable` when first asked, or
    /// [`use_portable`] says otherwise.
    #[inline]
    pub fn wide() -> bool {
        match CHOICE.load(Ordering::Relaxed) {
            1 => false,
            2 => true,
            _ => choose(available() && std::env::var_os("FMCH_ISA").is_none_or(|v| v != "portable")),
        }
    }

    /// Records the choice for every later call of [`wide`], and returns it.
    fn choose(wide: bool) -> bool {
        CHOICE.store(if wide { 2 } else { 1 }, Ordering::Relaxed);
        wide
    }

    /// `x86-64-v3` or `portable`: what [`wide`] chooses.
    pub fn name() -> &'static str {
        if wide() { "x86-64-v3" } else { "portable" }
    }

    /// Runs the portable kernels from now on in this process (`true`), or
    /// the x86-64-v3 ones where [`available`] (`false`). For comparing the
    /// two, which give the same bits; threads integrating meanwhile switch
    /// at their next trial step.
    pub fn use_portable(portable: bool) {
        choose(!portable && available());
    }

    /// Whether this processor has every x86-64-v3 feature the kernels are
    /// built for.
    pub fn available() -> bool {
        #[cfg(target_arch = "x86_64")]
        {
            // Exactly the list of `x86_64_v3_kernel!` below.
            std::arch::is_x86_feature_detected!("avx")
                && std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
                && std::arch::is_x86_feature_detected!("bmi1")
                && std::arch::is_x86_feature_detected!("bmi2")
                && std::arch::is_x86_feature_detected!("lzcnt")
                && std::arch::is_x86_feature_detected!("movbe")
                && std::arch::is_x86_feature_detected!("f16c")
                && std::arch::is_x86_feature_detected!("popcnt")
                && std::arch::is_x86_feature_detected!("sse3")
                && std::arch::is_x86_feature_detected!("ssse3")
                && std::arch::is_x86_feature_detected!("sse4.1")
                && std::arch::is_x86_feature_detected!("sse4.2")
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            false
        }
    }
}

/// Builds the function it wraps for x86-64-v3 (on x86-64 only): the
/// features [`isa::available`] checks, in one place. Calling the result
/// is `unsafe` unless [`isa::wide`] has returned true.
macro_rules! x86_64_v3_kernel {
    ($kernel:item) => {
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx,avx2,fma,bmi1,bmi2,lzcnt,movbe,popcnt,sse3,ssse3,sse4.1,sse4.2,f16c")]
        $kernel
    };
}
pub(crate) use x86_64_v3_kernel;

#[allow(clippy::too_many_arguments)]
fn run<A: Pair<N>, const N: usize, const M: usize, P, O>(
    p: &P,
    t0: f64,
    y0: [f64; N],
    g0: Option<[f64; M]>,
    t_end: f64,
    h0: Option<f64>,
    opts: &IntegratorOptions,
    stats: &mut Stats,
    mut observe: O,
) -> Result<Stop<N>, IntegratorError>
where
    P: Problem<N, M>,
    O: SegmentObserver<N>,
{
    opts.validate()?;
    if !all_finite(&y0) || !t0.is_finite() {
        return Err(IntegratorError::NonFinite { t: t0 });
    }
    let dirs = p.directions();
    let nd = p.error_dims().clamp(1, N);
    let wants_segments = observe.wants_segments();
    let defers = wants_segments && observe.defers();
    let mut stages = A::stages();
    let mut t = t0;
    let mut y = y0;
    let mut k1 = p.rhs(t, &y);
    // The field at the end of the trial step (FSAL), reused across steps.
    let mut k_new = [0.0; N];
    stats.rhs_evals += 1;
    if !all_finite(&k1) {
        return Err(IntegratorError::NonFinite { t });
    }
    let mut g_prev = g0.unwrap_or_else(|| p.events(t, &y));
    stats.event_evals += 1;
    let (mut h, estimated) = match (opts.fixed_step, h0) {
        (Some(hf), _) => (hf, false),
        (None, Some(h)) if h > 0.0 && h.is_finite() => (h.min(opts.h_max), false),
        _ => (initial_step(p, t, &y, &k1, opts, stats), true),
    };
    // log2 of the previous accepted error (PI control).
    let mut log_facold: f64 = fast_log2(1e-4);
    let mut reject = false;
    // Whether the last rejection was for a non-finite value.
    let mut nonfinite_reject = false;
    // The event values and time at the start of the previous accepted step
    // (for the curvature estimate of the in-step dip test).
    let mut hist: Option<(f64, [f64; M])> = None;
    let mut steps = 0usize;
    let mut h_first: Option<f64> = None;
    if t_end <= t {
        return Ok(Stop { t, y, event: None, h_next: h, h_first: h });
    }
    loop {
        if steps >= opts.max_steps {
            return Err(IntegratorError::TooManySteps { t, steps });
        }
        let mut last = false;
        if t + h >= t_end || (t + 1.01 * h >= t_end && opts.fixed_step.is_none()) {
            h = t_end - t;
            last = true;
        }
        if opts.fixed_step.is_none() && h < opts.h_min && !last {
            return Err(if nonfinite_reject {
                IntegratorError::NonFinite { t }
            } else {
                IntegratorError::StepSizeTooSmall { t, h }
            });
        }
        steps += 1;
        let t_new = if last { t_end } else { t + h };
        let y_new = A::trial(p, t, &y, &k1, h, t_new, &mut stages);
        let g_new = p.rhs_and_events_into(t_new, &y_new, &mut k_new);
        stats.rhs_evals += A::EVALS;

        let finite = all_finite(&y_new) && all_finite(&k_new);
        let err = if opts.fixed_step.is_some() {
            0.0
        } else if !finite {
            f64::INFINITY
        } else {
            A::error(h, &k1, &stages, &k_new, &y, &y_new, opts, nd)
        };
        if opts.fixed_step.is_some() && !finite {
            return Err(IntegratorError::NonFinite { t: t_new });
        }

        if err <= 1.0 {
            // Accepted.
            stats.accepted += 1;
            stats.event_evals += 1;
            let mut seg: Option<Segment<N>> = None;
            let make = |stats: &mut Stats| Segment {
                t0: t,
                h,
                t_end: t_new,
                rcont: A::dense(p, t, &y, &k1, h, &y_new, &k_new, &stages, stats),
                high: A::HIGH,
            };

            // Earliest event crossed in this step: a sign change between the
            // step ends, or a dip across zero and back inside the step.
            let mut first: Option<(usize, f64)> = None;
            let mut g_mid: Option<[f64; M]> = None;
            // The guards at the midpoint of the cubic Hermite interpolant
            // through the step's ends (free: no evaluation of the field).
            let mut g_mid_cheap: Option<[f64; M]> = None;
            for k in 0..M {
                let tk = if dirs[k].crossed(g_prev[k], g_new[k]) {
                    let sg = seg.get_or_insert_with(|| make(stats));
                    Some(locate(p, sg, k, (t, g_prev[k]), (t_new, g_new[k]), g_prev[k], opts.event_tol, stats))
                } else {
                    let s = dirs[k].orientation(g_prev[k]);
                    if s != 0.0
                        && may_dip(s, hist.as_ref().map(|(ta, ga)| (*ta, ga[k])), (t, g_prev[k]), (t_new, g_new[k]))
                        && !{
                            let gc = g_mid_cheap.get_or_insert_with(|| {
                                let tm = 0.5 * (t + t_new);
                                stats.event_evals += 1;
                                p.events(tm, &hermite_midpoint(h, p.event_dims(), &y, &k1, &y_new, &k_new))
                            });
                            hermite_clears(s, [g_prev[k], gc[k], g_new[k]])
                        }
                    {
                        let sg = seg.get_or_insert_with(|| make(stats));
                        let gm = *g_mid.get_or_insert_with(|| {
                            let tm = 0.5 * (t + t_new);
                            stats.event_evals += 1;
                            p.events(tm, &sg.eval_leading(tm, p.event_dims()))
                        });
                        find_dip(p, sg, k, s, [g_prev[k], gm[k], g_new[k]], opts.event_tol, stats)
                    } else {
                        None
                    }
                };
                if let Some(tk) = tk
                    && first.is_none_or(|(_, tf)| tk < tf)
                {
                    first = Some((k, tk));
                }
            }
            // Next step size from the step-size controller.
            let h_next = if opts.fixed_step.is_some() {
                h
            } else {
                // err^EXPO1 / facold^BETA / SAFE (Hairer's DOPRI5 and DOP853).
                let log_err = fast_log2(err.max(1e-300));
                // The first accepted step (no `h_first` yet) from the
                // estimate may grow by up to FIRST_FAC_MAX.
                let fac_lo = if estimated && h_first.is_none() { 1.0 / FIRST_FAC_MAX } else { 1.0 / A::FAC_MAX };
                let fac =
                    (fast_exp2(A::EXPO1 * log_err - A::BETA * log_facold) / A::SAFE).clamp(fac_lo, 1.0 / A::FAC_MIN);
                log_facold = log_err.max(fast_log2(1e-4));
                let mut hn = h / fac;
                if reject {
                    hn = hn.min(h);
                }
                hn.min(opts.h_max)
            };
            h_first.get_or_insert(h_next);
            reject = false;
            if let Some((k, tk)) = first {
                let sg = seg.get_or_insert_with(|| make(stats));
                let yk = if tk >= t_new { y_new } else { sg.eval(tk) };
                if wants_segments {
                    let mut cut = *sg;
                    cut.t_end = tk;
                    observe.segment(&cut);
                }
                let h_next = h_next.max(opts.h_min * 10.0);
                return Ok(Stop { t: tk, y: yk, event: Some(k), h_next, h_first: h_first.unwrap_or(h_next) });
            }
            if wants_segments {
                match (&seg, defers) {
                    (None, true) => match A::pending(t, h, t_new, &y, &k1, &y_new, &k_new, &stages) {
                        Some(pd) => observe.pending(&pd),
                        None => observe.segment(&make(stats)),
                    },
                    _ => observe.segment(seg.get_or_insert_with(|| make(stats))),
                }
            }
            hist = Some((t, g_prev));
            t = t_new;
            y = y_new;
            k1 = k_new;
            g_prev = g_new;
            if last {
                return Ok(Stop { t, y, event: None, h_next, h_first: h_first.unwrap_or(h_next) });
            }
            h = h_next;
        } else {
            // Rejected: shrink and retry.
            stats.rejected += 1;
            reject = true;
            nonfinite_reject = !finite;
            let shrink =
                if err.is_finite() { (err.powf(A::EXPO1) / A::SAFE).min(1.0 / A::FAC_MIN) } else { 1.0 / A::FAC_MIN };
            h /= shrink;
            if h < opts.h_min {
                return Err(if nonfinite_reject {
                    IntegratorError::NonFinite { t }
                } else {
                    IntegratorError::StepSizeTooSmall { t, h }
                });
            }
        }
    }
}

/// Locates the crossing of event `k` in the bracket `[a, b]` of `seg` by the
/// Illinois method, returning a time on the far side of (or at) the
/// crossing. `before` is the value the crossing starts from (`g(a)`, on the
/// near side; `g(b)` is past it).
// The bracket's two ends and the near-side value are distinct inputs.
#[allow(clippy::too_many_arguments)]
fn locate<const N: usize, const M: usize, P: Problem<N, M>>(
    p: &P,
    seg: &Segment<N>,
    k: usize,
    a: (f64, f64),
    b: (f64, f64),
    before: f64,
    tol: f64,
    stats: &mut Stats,
) -> f64 {
    let g = |c: f64| {
        stats.event_evals += 1;
        p.event(k, c, &seg.eval_leading(c, p.event_dims()))
    };
    illinois(g, a, b, before, tol).1
}

/// The Illinois variant of regula falsi on `f` in the bracket `[a, b]`
/// (values `f(a)` on the near side of a sign change that starts from
/// `before`, `f(b)` past it), to a bracket width of `tol`: returns the final
/// bracket, whose right end is on the far side of (or at) the root.
/// Iterates that leave the bracket are replaced by its midpoint.
pub fn illinois(
    mut f: impl FnMut(f64) -> f64,
    (mut a, mut fa): (f64, f64),
    (mut b, mut fb): (f64, f64),
    before: f64,
    tol: f64,
) -> (f64, f64) {
    let mut side = 0i8;
    for _ in 0..200 {
        if (b - a).abs() <= tol {
            break;
        }
        let mut c = (a * fb - b * fa) / (fb - fa);
        if !(c > a && c < b) {
            c = 0.5 * (a + b);
        }
        let fc = f(c);
        if Direction::is_past(before, fc) {
            if fc == 0.0 {
                b = c;
                break;
            }
            if side == 1 {
                fa *= anderson_bjorck(fc, fb);
            }
            b = c;
            fb = fc;
            side = 1;
        } else {
            if side == -1 {
                fb *= anderson_bjorck(fc, fa);
            }
            a = c;
            fa = fc;
            side = -1;
        }
    }
    (a, b)
}

/// Anderson & Björck's (1973) scaling of the retained end's value when
/// the new iterate `fc` replaces the end with value `f_old` on the same
/// side twice in a row: `1 - fc / f_old`, or Illinois' `1/2` when that is
/// not positive.
#[inline]
fn anderson_bjorck(fc: f64, f_old: f64) -> f64 {
    let m = 1.0 - fc / f_old;
    if m > 0.0 { m } else { 0.5 }
}

/// The cheap screen of the in-step dip test: may the oriented guard
/// `u = s g`, positive at both ends of the step `[t0, t1]`, dip to zero
/// inside it? `prev` is the guard at the start of the previous accepted step
/// (`None` in the first step of a call: always sampled).
#[inline]
fn may_dip(s: f64, prev: Option<(f64, f64)>, (t0, g0): (f64, f64), (t1, g1): (f64, f64)) -> bool {
    let (u0, u1) = (s * g0, s * g1);
    // The end-sign test has already handled u1 <= 0 (a crossing) and u0 <= 0
    // gives orientation 0; NaN guards are not screened.
    if !(u0 > 0.0 && u1 > 0.0) {
        return false;
    }
    let Some((ta, ga)) = prev else { return true };
    let ua = s * ga;
    let (h0, h1) = (t0 - ta, t1 - t0);
    // min(u0, u1) <= DIP_SAFETY |u''| h1^2 / 8 with the second divided
    // difference u'' = 2 ((u1 - u0)/h1 - (u0 - ua)/h0) / (h0 + h1),
    // multiplied through by 4 h0 (h0 + h1) > 0 to keep divisions off the
    // hot path.
    4.0 * u0.min(u1) * h0 * (h0 + h1) <= DIP_SAFETY * h1 * ((u1 - u0) * h0 - (u0 - ua) * h1).abs()
}

/// The midpoint `(y0 + y1)/2 + h (f0 - f1)/8` of the cubic Hermite
/// interpolant through the ends of a step of length `h` (values `y0`, `y1`,
/// derivatives `f0`, `f1`); its error is `h^4 y''''/384`. Only the leading
/// `n` components, those the event functions read
/// ([`Problem::event_dims`]), are formed; the rest are zero.
#[inline]
fn hermite_midpoint<const N: usize>(
    h: f64,
    n: usize,
    y0: &[f64; N],
    f0: &[f64; N],
    y1: &[f64; N],
    f1: &[f64; N],
) -> [f64; N] {
    let q = 0.125 * h;
    let mut m = [0.0; N];
    for i in 0..n.min(N) {
        m[i] = 0.5 * (y0[i] + y1[i]) + q * (f0[i] - f1[i]);
    }
    m
}

/// The screen between [`may_dip`] and the dense output: does the oriented
/// guard `u = s g`, sampled at the step's ends and at the Hermite midpoint
/// (`g3`), clearly stay away from zero inside the step? The midpoint is
/// lowered by a margin `delta` (a thousandth of the largest sample plus a
/// tenth of the second difference, against a Hermite error that is
/// `O(h^2)` smaller than the second difference itself), which can only
/// lower the parabola through the three samples on the whole step; the step
/// is cleared when that parabola's minimum over the step stays above half
/// the smallest sample (the criterion [`find_dip`] stops on). `false` sends
/// the step to `find_dip` on the dense output, as before.
#[inline]
fn hermite_clears(s: f64, g3: [f64; 3]) -> bool {
    // (Not `g3.map`: that was a call, not inlined, 1% of a step.)
    let [u0, um, u1] = [s * g3[0], s * g3[1], s * g3[2]];
    let second = (u0 + u1 - 2.0 * um).abs();
    let um = um - (1e-3 * u0.max(um).max(u1) + 0.1 * second);
    if !(um > 0.0 && u0 > 0.0 && u1 > 0.0) {
        return false;
    }
    // On tau = (t - t0)/h in [0, 1]: u = u0 + beta tau + gamma tau^2.
    let gamma = 2.0 * (u0 + u1 - 2.0 * um);
    let beta = u1 - u0 - gamma;
    let floor = 0.5 * u0.min(um).min(u1);
    if gamma <= 0.0 {
        return true;
    }
    let tv = -0.5 * beta / gamma;
    if !(tv > 0.0 && tv < 1.0) {
        return true;
    }
    u0 - 0.25 * beta * beta / gamma > floor
}

/// The in-step dip test proper, on the dense output of `seg` (from `t0` to
/// `t_end`): `g3` holds event `k` at the start, midpoint and end, all on the
/// near side (oriented by `s`, `s g > 0`) except possibly the midpoint.
/// Returns the time of the first crossing when the guard crosses zero
/// inside the step, on the far side of (or at) it.
///
/// The extremum of `u = s g` is searched by successive parabolic
/// interpolation through the best three points. It stops with no crossing
/// when the parabola's minimum `p` is positive and larger than the dip it
/// predicts below the best sample (`u_best - p < p`: the model would have
/// to be wrong by more than 100% to reach zero); with a crossing as soon as
/// a sample is past zero, which brackets the first root with the latest
/// sample before it.
fn find_dip<const N: usize, const M: usize, P: Problem<N, M>>(
    p: &P,
    seg: &Segment<N>,
    k: usize,
    s: f64,
    g3: [f64; 3],
    tol: f64,
    stats: &mut Stats,
) -> Option<f64> {
    let before = g3[0];
    let (t0, t1) = (seg.t0, seg.t_end);
    let tm = 0.5 * (t0 + t1);
    // Points (t, u) sorted by time: a < b < c with u(b) <= u(a), u(c) once
    // the minimum is bracketed.
    let (mut a, mut b, mut c) = ((t0, s * g3[0]), (tm, s * g3[1]), (t1, s * g3[2]));
    if !b.1.is_finite() {
        return None;
    }
    if b.1 <= 0.0 {
        return Some(locate(p, seg, k, (t0, g3[0]), (tm, g3[1]), before, tol, stats));
    }
    for _ in 0..40 {
        // The parabola through a, b, c: u(b) + beta (t - b) + gamma (t - b)^2.
        let (xa, xc) = (a.0 - b.0, c.0 - b.0);
        let (ra, rc) = ((a.1 - b.1) / xa, (c.1 - b.1) / xc);
        let gamma = (ra - rc) / (xa - xc);
        let beta = ra - gamma * xa;
        // Concave or flat: no minimum to look for.
        if gamma.is_nan() || gamma <= 0.0 {
            return None;
        }
        let tv = b.0 - 0.5 * beta / gamma;
        if !(tv > a.0 && tv < c.0) {
            return None;
        }
        let pmin = b.1 - 0.25 * beta * beta / gamma;
        let best = a.1.min(b.1).min(c.1);
        if pmin > 0.0 && best - pmin < pmin {
            return None;
        }
        if (c.0 - a.0) <= tol || (tv - b.0).abs() <= 0.5 * tol {
            return None;
        }
        let gv = p.event(k, tv, &seg.eval_leading(tv, p.event_dims()));
        stats.event_evals += 1;
        let uv = s * gv;
        if !uv.is_finite() {
            return None;
        }
        if uv <= 0.0 {
            // The latest sample before tv is on the near side.
            let left = if b.0 < tv { b } else { a };
            return Some(locate(p, seg, k, (left.0, s * left.1), (tv, gv), before, tol, stats));
        }
        // Keep the minimum bracketed.
        if tv < b.0 {
            if uv <= b.1 {
                c = b;
                b = (tv, uv);
            } else {
                a = (tv, uv);
            }
        } else if uv <= b.1 {
            a = b;
            b = (tv, uv);
        } else {
            c = (tv, uv);
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    /// y' = [y1, -y0]: the harmonic oscillator, solution (sin t, cos t).
    struct Oscillator;
    impl Problem<2, 1> for Oscillator {
        fn rhs(&self, _t: f64, y: &[f64; 2]) -> [f64; 2] {
            [y[1], -y[0]]
        }
        fn events(&self, _t: f64, y: &[f64; 2]) -> [f64; 1] {
            [y[0] - 0.5]
        }
        fn directions(&self) -> [Direction; 1] {
            [Direction::Rising]
        }
    }

    const METHODS: [Method; 2] = [Method::Dopri5, Method::Dop853];

    /// Five oscillators `u_i'' = -w_i^2 u_i` (10 states) whose frequencies
    /// `w_i = c0 + i c1` are the constant last two states (12 > `SMALL_N`,
    /// so DOP853 writes the stages in place), with an event on `u_0`.
    struct Tail {
        /// Whether the constant tail is declared (`varying_dims` 10, not 12).
        declared: bool,
    }
    impl Problem<12, 1> for Tail {
        fn rhs(&self, _t: f64, y: &[f64; 12]) -> [f64; 12] {
            let mut f = [0.0; 12];
            for i in 0..5 {
                let w = y[10] + i as f64 * y[11];
                f[2 * i] = y[2 * i + 1];
                f[2 * i + 1] = -w * w * y[2 * i];
            }
            f
        }
        fn events(&self, _t: f64, y: &[f64; 12]) -> [f64; 1] {
            [y[0] + 0.5]
        }
        fn directions(&self) -> [Direction; 1] {
            [Direction::Falling]
        }
        fn varying_dims(&self) -> usize {
            if self.declared { 10 } else { 12 }
        }
    }

    #[test]
    fn a_declared_constant_tail_changes_nothing() {
        // The stage sums over a constant tail reproduce the start state
        // exactly, so declaring it must give the same bits; the result is
        // also the exact solution u_i = sin(w_i t) / w_i to the tolerance.
        let mut y0 = [0.0; 12];
        y0[10] = 1.3;
        y0[11] = 0.4;
        for i in 0..5 {
            y0[2 * i + 1] = 1.0;
        }
        let opts = IntegratorOptions { rtol: 1e-10, atol: 1e-10, method: Method::Dop853, ..Default::default() };
        let run = |declared| {
            let mut st = Stats::default();
            integrate(&Tail { declared }, 0.0, y0, 20.0, None, &opts, &mut st, NoSegments).unwrap()
        };
        let (a, b) = (run(false), run(true));
        assert_eq!(a.event, Some(0));
        assert_eq!((a.t, a.y, a.event), (b.t, b.y, b.event));
        for i in 0..5 {
            let w = 1.3 + 0.4 * i as f64;
            assert!((a.y[2 * i] - (w * a.t).sin() / w).abs() < 1e-8, "oscillator {i}");
        }
        assert_eq!(&a.y[10..], &y0[10..]);
    }

    #[test]
    fn all_finite_is_is_finite_of_every_component() {
        // Against the standard library's `f64::is_finite`, one special value
        // at a time in every position of otherwise finite states.
        let specials = [
            0.0,
            -0.0,
            f64::MIN_POSITIVE / 4.0,
            -f64::MIN_POSITIVE,
            f64::MAX,
            f64::MIN,
            1.5,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            -f64::NAN,
            f64::from_bits(0x7ff0_0000_0000_0001),
        ];
        for v in specials {
            for i in 0..7 {
                let mut y = [0.25; 7];
                y[i] = v;
                assert_eq!(all_finite(&y), v.is_finite(), "{v:e} at {i}");
            }
        }
        assert!(all_finite(&[0.0; 0]));
    }

    #[test]
    fn given_start_events_give_the_same_bits() {
        // `integrate_with_events` starts from the event values it is handed
        // instead of computing them: handed `events(t0, y0)`, every result
        // must be `integrate`'s, to the bit (the walk's phases rely on it).
        for method in METHODS {
            let opts = IntegratorOptions { rtol: 1e-9, atol: 1e-9, method, ..Default::default() };
            let (mut s1, mut s2) = (Stats::default(), Stats::default());
            let y0 = [0.0, 1.0];
            let a = integrate(&Oscillator, 0.0, y0, 10.0, None, &opts, &mut s1, NoSegments).unwrap();
            let g0 = Oscillator.events(0.0, &y0);
            let b =
                integrate_with_events(&Oscillator, 0.0, y0, Some(g0), 10.0, None, &opts, &mut s2, NoSegments).unwrap();
            assert_eq!(a.event, Some(0), "{method:?}");
            assert_eq!((a.t, a.y, a.event, a.h_next, a.h_first), (b.t, b.y, b.event, b.h_next, b.h_first));
            assert_eq!((s1.rhs_evals, s1.event_evals, s1.accepted), (s2.rhs_evals, s2.event_evals, s2.accepted));
            // The crossing of y0 = 1/2 upwards is at t = asin(1/2) = pi/6.
            assert!((a.t - std::f64::consts::FRAC_PI_6).abs() < 1e-8, "{method:?}: {}", a.t);
        }
    }

    /// The harmonic oscillator without events.
    struct Free;
    impl Problem<2, 0> for Free {
        fn rhs(&self, _t: f64, y: &[f64; 2]) -> [f64; 2] {
            [y[1], -y[0]]
        }
        fn events(&self, _t: f64, _y: &[f64; 2]) -> [f64; 0] {
            []
        }
        fn directions(&self) -> [Direction; 0] {
            []
        }
    }

    #[test]
    fn convergence_orders_with_fixed_steps() {
        // Exact solution sin/cos; the global error of an order-p method
        // falls by 2^p when the step is halved: 5 for DOPRI5, 8 for DOP853
        // (which checks its coefficients' order conditions).
        for (method, hs, p) in [(Method::Dopri5, [0.2, 0.1, 0.05], 5.0), (Method::Dop853, [0.8, 0.4, 0.2], 8.0)] {
            let errs: Vec<f64> = hs
                .iter()
                .map(|&h| {
                    let opts = IntegratorOptions { fixed_step: Some(h), method, ..Default::default() };
                    let mut st = Stats::default();
                    let s = integrate(&Free, 0.0, [0.0, 1.0], 4.0, None, &opts, &mut st, NoSegments).unwrap();
                    ((s.y[0] - 4f64.sin()).powi(2) + (s.y[1] - 4f64.cos()).powi(2)).sqrt()
                })
                .collect();
            for w in errs.windows(2) {
                let order = (w[0] / w[1]).log2();
                assert!((order - p).abs() < 0.3, "{method:?}: observed order {order}, errors {errs:?}");
            }
        }
    }

    #[test]
    fn dense_output_orders() {
        // The continuous extension has order 4 (DOPRI5) or 7 (DOP853): the
        // midpoint error of one step from t = 0 falls by about 2^5 or 2^8
        // (local error O(h^(q+1))).
        for (method, min_order) in [(Method::Dopri5, 4.5), (Method::Dop853, 7.5)] {
            let mut errs = vec![];
            for &h in &[0.4, 0.2, 0.1] {
                let opts = IntegratorOptions { fixed_step: Some(h), method, ..Default::default() };
                let mut st = Stats::default();
                let mut mid = f64::NAN;
                integrate(&Free, 0.0, [0.0, 1.0], h, None, &opts, &mut st, |s: &Segment<2>| {
                    let tm = s.t0 + 0.5 * s.h;
                    mid = (s.eval(tm)[0] - tm.sin()).abs();
                })
                .unwrap();
                errs.push(mid);
            }
            for w in errs.windows(2) {
                let order = (w[0] / w[1]).log2();
                assert!(order > min_order, "{method:?}: local dense-output order {order}, errors {errs:?}");
            }
        }
    }

    #[test]
    fn adaptive_error_tracks_tolerance() {
        // sin t over 10 periods, against the exact solution; the evaluation
        // count is the stages of every trial step plus the first field and
        // the initial-step probe (no observer, no events: no extension).
        for method in METHODS {
            for &tol in &[1e-6, 1e-9, 1e-12] {
                let opts = IntegratorOptions { rtol: tol, atol: tol, h_max: 1.0, method, ..Default::default() };
                let mut st = Stats::default();
                let tf = 20.0 * std::f64::consts::PI;
                let s = integrate(&Free, 0.0, [0.0, 1.0], tf, None, &opts, &mut st, NoSegments).unwrap();
                let e = (s.y[0] - tf.sin()).abs().max((s.y[1] - tf.cos()).abs());
                assert!(e < 200.0 * tol, "{method:?} tol {tol}: error {e}");
                let per_step = if method == Method::Dopri5 { 6 } else { 12 };
                assert_eq!(st.rhs_evals, per_step * (st.accepted + st.rejected) + 2, "{method:?}");
            }
        }
    }

    /// After a first step from the field's estimate ([`initial_step`]) the
    /// step may grow by up to [`FIRST_FAC_MAX`], every later step by the
    /// pair's `FAC_MAX`, and a handed-in first step (a warm start) by
    /// `FAC_MAX` too. With atol far below rtol |y| and a component starting
    /// at zero the estimate is cautious, so the first growth exceeds
    /// `FAC_MAX` (with the per-step bound alone this fails). Expected
    /// solution: (sin t, cos t), to within the tolerance's order.
    #[test]
    fn the_first_step_from_the_estimate_may_grow_more_than_later_ones() {
        for method in METHODS {
            let fac_max = match method {
                Method::Dopri5 => <Dopri5 as Pair<2>>::FAC_MAX,
                Method::Dop853 => <Dop853 as Pair<2>>::FAC_MAX,
            };
            let opts = IntegratorOptions { rtol: 1e-6, atol: 1e-12, h_max: 100.0, method, ..Default::default() };
            let run = |h0: Option<f64>| {
                let mut hs = Vec::new();
                let mut st = Stats::default();
                let stop =
                    integrate(&Free, 0.0, [0.0, 1.0], 30.0, h0, &opts, &mut st, |s: &Segment<2>| hs.push(s.h)).unwrap();
                let err = (stop.y[0] - 30f64.sin()).abs().max((stop.y[1] - 30f64.cos()).abs());
                // Growth factors between accepted steps, the last (cut at
                // t_end) left out.
                let growth: Vec<f64> = hs.windows(2).map(|w| w[1] / w[0]).take(hs.len().saturating_sub(2)).collect();
                (growth, err)
            };
            let (cold, err) = run(None);
            assert!(cold.len() >= 3, "{method:?}: {cold:?}");
            assert!(cold[0] > 1.5 * fac_max && cold[0] <= FIRST_FAC_MAX, "{method:?}: first growth {}", cold[0]);
            assert!(cold[1..].iter().all(|&g| g <= fac_max * (1.0 + 1e-12)), "{method:?}: {cold:?}");
            assert!(err < 1e-4, "{method:?}: error {err:e}");
            let (warm, err) = run(Some(1e-3));
            assert!(warm.iter().all(|&g| g <= fac_max * (1.0 + 1e-12)), "{method:?}: {warm:?}");
            assert!(err < 1e-4, "{method:?}: error {err:e}");
        }
    }

    #[test]
    fn dop853_takes_fewer_steps_than_dopri5_at_tight_tolerances() {
        // The reason to have the 8th-order pair (README, Speed): at 1e-10
        // over 10 periods it needs far fewer evaluations for the same error.
        let evals = |method| {
            let opts = IntegratorOptions { rtol: 1e-10, atol: 1e-10, h_max: 1.0, method, ..Default::default() };
            let mut st = Stats::default();
            integrate(&Free, 0.0, [0.0, 1.0], 20.0 * std::f64::consts::PI, None, &opts, &mut st, NoSegments).unwrap();
            st.rhs_evals
        };
        let (a, b) = (evals(Method::Dopri5), evals(Method::Dop853));
        assert!(2 * b < a, "DOPRI5 {a} evaluations, DOP853 {b}");
    }

    #[test]
    fn event_time_matches_analytic_crossing() {
        // sin t = 0.5 rising first at t = pi/6.
        for method in METHODS {
            let opts = IntegratorOptions { rtol: 1e-10, atol: 1e-12, h_max: 1.0, method, ..Default::default() };
            let mut st = Stats::default();
            let s = integrate(&Oscillator, 0.0, [0.0, 1.0], 10.0, None, &opts, &mut st, NoSegments).unwrap();
            assert_eq!(s.event, Some(0));
            let exact = std::f64::consts::PI / 6.0;
            assert!((s.t - exact).abs() < 1e-9, "{method:?}: event at {} vs {exact}", s.t);
            // On the far side of the crossing, within the event tolerance.
            assert!(s.y[0] >= 0.5 - 1e-9);
        }
    }

    /// Uniform motion y = t with three thresholds crossed in one big step.
    struct Ramp;
    impl Problem<1, 3> for Ramp {
        fn rhs(&self, _t: f64, _y: &[f64; 1]) -> [f64; 1] {
            [1.0]
        }
        fn events(&self, _t: f64, y: &[f64; 1]) -> [f64; 3] {
            [y[0] - 0.7, y[0] - 0.3, 0.5 - y[0]]
        }
        fn directions(&self) -> [Direction; 3] {
            [Direction::Rising, Direction::Rising, Direction::Rising]
        }
    }

    #[test]
    fn several_events_in_one_step_report_the_earliest_first() {
        // One fixed step of 1 s crosses y = 0.3, 0.7 rising; the third event
        // falls (0.5 - y), so the Rising filter must ignore it.
        for method in METHODS {
            let opts = IntegratorOptions { fixed_step: Some(1.0), method, ..Default::default() };
            let mut st = Stats::default();
            let s = integrate(&Ramp, 0.0, [0.0], 5.0, None, &opts, &mut st, NoSegments).unwrap();
            assert_eq!(s.event, Some(1));
            assert!((s.t - 0.3).abs() < 1e-12, "{method:?}: {}", s.t);
            // Continue from there: the next one is 0.7 (0.3's function is now
            // exactly zero or just past it and must not fire again).
            let s2 = integrate(&Ramp, s.t, s.y, 5.0, None, &opts, &mut st, NoSegments).unwrap();
            assert_eq!(s2.event, Some(0));
            assert!((s2.t - 0.7).abs() < 1e-12, "{method:?}: {}", s2.t);
            let s3 = integrate(&Ramp, s2.t, s2.y, 5.0, None, &opts, &mut st, NoSegments).unwrap();
            assert_eq!(s3.event, None);
            assert_eq!(s3.t, 5.0);
        }
    }

    /// A ball under gravity, bouncing with restitution e.
    struct Ball;
    impl Problem<2, 1> for Ball {
        fn rhs(&self, _t: f64, y: &[f64; 2]) -> [f64; 2] {
            [y[1], -9.81]
        }
        fn events(&self, _t: f64, y: &[f64; 2]) -> [f64; 1] {
            [y[0]]
        }
        fn directions(&self) -> [Direction; 1] {
            [Direction::Falling]
        }
    }

    #[test]
    fn bouncing_ball_event_times_and_no_retrigger_after_reset() {
        // Dropped from h0 = 1 m, restitution e = 0.8. Analytic impact times:
        // t1 = sqrt(2 h0 / g), then flights of 2 e^k v1 / g.
        let (g, e, h0): (f64, f64, f64) = (9.81, 0.8, 1.0);
        let v1 = (2.0 * g * h0).sqrt();
        let mut exact = vec![(2.0 * h0 / g).sqrt()];
        for k in 1..6 {
            exact.push(exact[k - 1] + 2.0 * e.powi(k as i32) * v1 / g);
        }
        for method in METHODS {
            let opts = IntegratorOptions { rtol: 1e-10, atol: 1e-12, h_max: 10.0, method, ..Default::default() };
            let mut st = Stats::default();
            let (mut t, mut y) = (0.0, [h0, 0.0]);
            for (k, &te) in exact.iter().enumerate() {
                let s = integrate(&Ball, t, y, 100.0, None, &opts, &mut st, NoSegments).unwrap();
                assert_eq!(s.event, Some(0), "{method:?} bounce {k}");
                // A re-trigger right after the reset would stop at s.t ~ t.
                assert!(s.t - t > 0.1, "{method:?} bounce {k} re-triggered at {}", s.t);
                assert!((s.t - te).abs() < 1e-9, "{method:?} bounce {k}: {} vs {te}", s.t);
                t = s.t;
                y = [s.y[0], -e * s.y[1]];
            }
        }
    }

    #[test]
    fn fast_log2_and_exp2_are_good_enough_for_step_control() {
        // Against libm over the range of error norms the controller sees.
        for k in -400..=400 {
            let x = 10f64.powf(k as f64 * 0.05);
            assert!((fast_log2(x) - x.log2()).abs() < 2e-5, "log2 {x}");
            let y = k as f64 * 0.1;
            assert!((fast_exp2(y) / y.exp2() - 1.0).abs() < 1e-6, "exp2 {y}");
        }
    }

    #[test]
    fn bad_options_name_the_field() {
        let opts = IntegratorOptions { rtol: -1.0, ..Default::default() };
        let err = opts.validate().unwrap_err();
        assert!(err.to_string().contains("rtol"));
        let opts = IntegratorOptions { h_min: 1.0, h_max: 0.1, ..Default::default() };
        assert!(opts.validate().unwrap_err().to_string().contains("h_min"));
    }

    /// Uniform motion `y = t` with the guard `g = (y - a)^2 - eps`, whose
    /// roots `a -+ sqrt(eps)` are close together: `g` dips below zero and
    /// back inside one step when the steps are large.
    struct Dip {
        a: f64,
        eps: f64,
        dir: Direction,
    }
    impl Problem<1, 1> for Dip {
        fn rhs(&self, _t: f64, _y: &[f64; 1]) -> [f64; 1] {
            [1.0]
        }
        fn events(&self, _t: f64, y: &[f64; 1]) -> [f64; 1] {
            let g = (y[0] - self.a).powi(2) - self.eps;
            [if self.dir == Direction::Rising { -g } else { g }]
        }
        fn directions(&self) -> [Direction; 1] {
            [self.dir]
        }
    }

    #[test]
    fn a_dip_across_zero_inside_one_step_is_found() {
        // Fixed steps of 1 s: the step [2, 3] has g(2) = 0.09 - eps and
        // g(3) = 0.49 - eps, both positive; the guard is negative on
        // (2.3 - 1e-2, 2.3 + 1e-2). Same for the mirrored Rising guard and
        // for Either.
        for (dir, method) in
            [Direction::Falling, Direction::Rising, Direction::Either].into_iter().flat_map(|d| METHODS.map(|m| (d, m)))
        {
            let p = Dip { a: 2.3, eps: 1e-4, dir };
            let opts = IntegratorOptions { fixed_step: Some(1.0), method, ..Default::default() };
            let mut st = Stats::default();
            let s = integrate(&p, 0.0, [0.0], 10.0, None, &opts, &mut st, NoSegments).unwrap();
            assert_eq!(s.event, Some(0), "{dir:?} {method:?}");
            assert!((s.t - 2.29).abs() < 1e-9, "{dir:?} {method:?}: event at {}", s.t);
        }
        // Adaptive with a loose tolerance and a large h_max: the exact
        // solution makes every error estimate zero, so the step grows by 10x
        // per step up to [1.1111, 11.1111], which holds the whole dip
        // (roots 5 -+ 1e-3).
        let p = Dip { a: 5.0, eps: 1e-6, dir: Direction::Falling };
        let opts = IntegratorOptions { rtol: 1e-3, atol: 1e-3, h_max: 100.0, ..Default::default() };
        let mut st = Stats::default();
        let mut widest: f64 = 0.0;
        let s = integrate(&p, 0.0, [0.0], 50.0, None, &opts, &mut st, |seg: &Segment<1>| widest = widest.max(seg.h))
            .unwrap();
        assert!(widest > 1.0, "the test needs a step wider than the dip: {widest}");
        assert_eq!(s.event, Some(0));
        assert!((s.t - (5.0 - 1e-3)).abs() < 1e-9, "event at {}", s.t);
        assert!(s.y[0] <= 5.0, "first root, not the second");
    }

    #[test]
    fn a_near_miss_inside_one_step_is_not_an_event() {
        // g = (t - 2.3)^2 + 1e-4 > 0 everywhere: no event, and the dip test
        // costs a handful of event evaluations only.
        let p = Dip { a: 2.3, eps: -1e-4, dir: Direction::Falling };
        let opts = IntegratorOptions { fixed_step: Some(1.0), ..Default::default() };
        let mut st = Stats::default();
        let s = integrate(&p, 0.0, [0.0], 10.0, None, &opts, &mut st, NoSegments).unwrap();
        assert_eq!(s.event, None);
        assert_eq!(s.t, 10.0);
        assert!(st.event_evals < 60, "{} event evaluations", st.event_evals);
    }

    #[test]
    fn far_from_zero_steps_are_not_sampled() {
        // The oscillator with the guard sin t - 1.5, never reached: its
        // maximum at pi/2 stays far from zero, so only the first step of the
        // call (no curvature history yet) is sampled; event evaluations are
        // the step ends plus one.
        struct Far;
        impl Problem<2, 1> for Far {
            fn rhs(&self, _t: f64, y: &[f64; 2]) -> [f64; 2] {
                [y[1], -y[0]]
            }
            fn events(&self, _t: f64, y: &[f64; 2]) -> [f64; 1] {
                [y[0] - 1.5]
            }
            fn directions(&self) -> [Direction; 1] {
                [Direction::Rising]
            }
        }
        let opts = IntegratorOptions { rtol: 1e-8, atol: 1e-8, h_max: 1.0, ..Default::default() };
        let mut st = Stats::default();
        let s = integrate(&Far, 0.0, [0.0, 1.0], 3.0, None, &opts, &mut st, NoSegments).unwrap();
        assert_eq!(s.event, None);
        assert_eq!(st.event_evals, 1 + st.accepted + 1, "{st:?}");
    }

    /// `y' = 1` until `t = 0.5`, then a NaN right-hand side.
    struct NanAfter;
    impl Problem<1, 0> for NanAfter {
        fn rhs(&self, t: f64, _y: &[f64; 1]) -> [f64; 1] {
            [if t > 0.5 { f64::NAN } else { 1.0 }]
        }
        fn events(&self, _t: f64, _y: &[f64; 1]) -> [f64; 0] {
            []
        }
        fn directions(&self) -> [Direction; 0] {
            []
        }
    }

    #[test]
    fn a_nan_right_hand_side_is_non_finite_not_a_small_step() {
        let opts = IntegratorOptions { h_max: 0.1, ..Default::default() };
        let mut st = Stats::default();
        let r = integrate(&NanAfter, 0.0, [0.0], 2.0, None, &opts, &mut st, NoSegments);
        match r {
            Err(IntegratorError::NonFinite { t }) => assert!((t - 0.5).abs() < 1e-6, "stopped at {t}"),
            other => panic!("expected NonFinite, got {other:?}"),
        }
        // With fixed steps the first non-finite step is the error.
        let opts = IntegratorOptions { fixed_step: Some(0.3), ..Default::default() };
        let r = integrate(&NanAfter, 0.0, [0.0], 2.0, None, &opts, &mut st, NoSegments);
        assert!(matches!(r, Err(IntegratorError::NonFinite { .. })), "{r:?}");
    }

    #[test]
    fn non_finite_initial_state_is_an_error() {
        let mut st = Stats::default();
        let r =
            integrate(&Oscillator, 0.0, [f64::NAN, 1.0], 1.0, None, &IntegratorOptions::default(), &mut st, NoSegments);
        assert!(matches!(r, Err(IntegratorError::NonFinite { .. })));
    }
}
