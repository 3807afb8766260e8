//! The phases of a step and the named ways a step can fail.

use crate::dynamics::Body;
use crate::integrator::IntegratorError;
use serde::{Deserialize, Serialize};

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
    /// The hip went below [`Limits::y_h_min`](super::Limits::y_h_min).
    Fell,
    /// The trunk left the range [`Limits::trunk_max`](super::Limits::trunk_max).
    TrunkOutOfRange,
    /// The forward velocity reached zero (stopped, about to walk backwards).
    Stalled,
    /// No mid-stance within [`Limits::t_max`](super::Limits::t_max).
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
    pub q: Body<f64>,
    /// The integrator's error, for [`FailureReason::IntegratorFailure`] and
    /// [`FailureReason::NonFinite`].
    pub integrator_error: Option<IntegratorError>,
}
