//! Options and results of the fixed-point finder.

use fmch_model::{FailureReason, SectionState, SimOptions, StepMetrics};
use serde::{Deserialize, Serialize};

impl FixedPoint {
    /// Stores the multipliers of a converged solve and decides stability.
    /// Non-finite moduli count as unstable.
    pub fn set_multipliers(&mut self, m: &crate::fixed_point::Multipliers, stability_margin: f64) {
        self.multipliers = m.all;
        self.trivial_index = m.trivial;
        self.trivial_multiplier = m.trivial.map(|k| m.all[k]);
        self.trivial_deviation = self.trivial_multiplier.map(|t| (t.re - 1.0).hypot(t.im));
        self.trivial_suspect =
            self.trivial_deviation.is_some_and(|d| d.is_nan() || d > crate::fixed_point::TRIVIAL_MULTIPLIER_TOL);
        self.max_nontrivial = m.max_nontrivial;
        let verdict = if self.trivial_suspect { crate::fixed_point::max_modulus(&m.all) } else { m.max_nontrivial };
        self.stable = self.status == NewtonStatus::Converged && verdict < 1.0 - stability_margin;
    }
}

/// A complex Floquet multiplier.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Multiplier {
    /// Real part.
    pub re: f64,
    /// Imaginary part.
    pub im: f64,
}

impl Multiplier {
    /// Modulus `|lambda|`.
    pub fn abs(&self) -> f64 {
        self.re.hypot(self.im)
    }
}

/// How the Jacobian `DP` of the step map is computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum JacobianMethod {
    /// Variational equations with saltation matrices (one augmented
    /// integration per Jacobian).
    #[default]
    Variational,
    /// Central finite differences (10 map evaluations per Jacobian).
    FiniteDifference,
}

/// Which formulation of the fixed-point problem is solved.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum FixedPointMode {
    /// `Family` when the hip rest angle is zero (`psi0 = 0`, or `gamma = 0`
    /// for VPP), `Isolated` otherwise.
    #[default]
    Auto,
    /// Speed at the section prescribed; four unknowns `(y_h, y', phi, phi')`;
    /// all five equations solved in the least-squares sense.
    Family,
    /// All five unknowns, five equations.
    Isolated,
}

/// Which formulation was used for a result.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Formulation {
    /// Speed fixed, 4 unknowns.
    Family,
    /// 5 unknowns.
    Isolated,
}

impl Formulation {
    /// Name in output tables.
    pub fn name(self) -> &'static str {
        match self {
            Formulation::Family => "family",
            Formulation::Isolated => "isolated",
        }
    }
}

/// How a Newton solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "status", content = "reason")]
pub enum NewtonStatus {
    /// The residual is below the tolerance.
    Converged,
    /// The iteration limit was reached.
    MaxIterations,
    /// The Newton matrix is singular (condition number above
    /// [`crate::linalg::SINGULAR_CONDITION`]) or its decomposition failed.
    Singular,
    /// The Newton direction gave no sufficient decrease of the residual
    /// within [`crate::fixed_point::LINE_SEARCH_HALVINGS`] halvings (and no
    /// trial step failed in the model).
    LineSearchFailed,
    /// A multi-start solve stopped early: its residual was still above the
    /// search's `grid_abandon` after half of its iterations, or it was
    /// heading to a gait already found.
    Abandoned,
    /// The step map failed at the current iterate (and no damped step
    /// recovered).
    StepFailed(FailureReason),
}

impl NewtonStatus {
    /// Name in output tables: `converged`, `max_iterations`, `singular`,
    /// `line_search_failed`, `abandoned`, `step_failed`.
    pub fn name(&self) -> &'static str {
        match self {
            NewtonStatus::Converged => "converged",
            NewtonStatus::MaxIterations => "max_iterations",
            NewtonStatus::Singular => "singular",
            NewtonStatus::LineSearchFailed => "line_search_failed",
            NewtonStatus::Abandoned => "abandoned",
            NewtonStatus::StepFailed(_) => "step_failed",
        }
    }
}

/// Options of [`crate::find_fixed_point`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FixedPointOptions {
    /// Integration tolerances and failure limits. Default: rtol = atol = 1e-10.
    pub sim: SimOptions,
    /// Convergence when the largest component of `P(z) - z` is below this;
    /// default 1e-9.
    pub tol: f64,
    /// Newton iteration limit; default 20 (a solve that converges does so
    /// quadratically in a handful of iterations).
    pub max_iter: usize,
    /// Jacobian method; default variational.
    pub jacobian: JacobianMethod,
    /// Relative step of the finite-difference Jacobian; default 1e-5.
    pub fd_step: f64,
    /// Formulation; default auto.
    pub mode: FixedPointMode,
    /// Steps simulated from the seed before Newton starts, to get near the
    /// gait; default 0 (the sweep and CLI raise it for cold starts).
    pub seed_steps: usize,
    /// A multiplier counts as stable when its modulus is below `1 - this`;
    /// default 1e-6.
    pub stability_margin: f64,
    /// Length of the probe walk from the seed that documents a failed
    /// solve (steps survived, speed drift); default 20.
    pub probe_steps: usize,
    /// Relative (and absolute) tolerance of the seed and probe walks, which
    /// only bring the seed near the gait and document failures; never
    /// tighter than the solve's own. Default 1e-8.
    pub walk_rtol: f64,
}

impl Default for FixedPointOptions {
    fn default() -> Self {
        let mut sim = SimOptions::default();
        sim.integrator.rtol = 1e-10;
        sim.integrator.atol = 1e-10;
        Self {
            sim,
            tol: 1e-9,
            max_iter: 20,
            jacobian: JacobianMethod::Variational,
            fd_step: 1e-5,
            mode: FixedPointMode::Auto,
            seed_steps: 0,
            stability_margin: 1e-6,
            probe_steps: 20,
            walk_rtol: 1e-8,
        }
    }
}

/// Why no fixed point was found, with the evidence.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NoFixedPointEvidence {
    /// Steps survived from the seed (up to the probe length).
    pub steps_survived: usize,
    /// The failure that ended the probe walk, if it ended.
    pub failure: Option<FailureReason>,
    /// Mean change of the section speed per step over the probe walk, m/s.
    pub speed_drift_per_step: f64,
}

/// A fixed point of the step map (or the attempt to find one).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FixedPoint {
    /// How the solve ended.
    pub status: NewtonStatus,
    /// Formulation used.
    pub formulation: Formulation,
    /// The last iterate (the gait when converged).
    pub z: SectionState,
    /// `P(z) - z`, all five components.
    pub residuals: [f64; 5],
    /// Largest |component| of `residuals`.
    pub residual: f64,
    /// Newton iterations.
    pub iterations: usize,
    /// Step-map evaluations (plain and augmented) including seeding.
    pub map_evaluations: usize,
    /// Right-hand-side evaluations of the integrator (augmented ones count
    /// once).
    pub rhs_evaluations: u64,
    /// All five multipliers (eigenvalues of `DP` at `z`), by decreasing
    /// modulus. Zero when not converged.
    pub multipliers: [Multiplier; 5],
    /// The multiplier along the family (family formulation only).
    pub trivial_multiplier: Option<Multiplier>,
    /// Index of the trivial multiplier in `multipliers`.
    pub trivial_index: Option<usize>,
    /// `|lambda_trivial - 1|` (family formulation only).
    pub trivial_deviation: Option<f64>,
    /// The multiplier along the family is further than
    /// [`crate::fixed_point::TRIVIAL_MULTIPLIER_TOL`] from 1: it may not be
    /// the trivial one (e.g. `mode = "family"` forced with `psi0 != 0`), so
    /// `stable` counts all five multipliers.
    pub trivial_suspect: bool,
    /// Largest modulus among the other multipliers (infinite when any is
    /// not finite).
    pub max_nontrivial: f64,
    /// Converged and `max_nontrivial < 1 - stability_margin` (with all five
    /// multipliers when `trivial_suspect`).
    pub stable: bool,
    /// Gait descriptors of one step from `z` (when converged).
    pub metrics: Option<StepMetrics>,
    /// A converged gait whose descriptor step (one `walk` step from `z`)
    /// failed: why (`metrics` is then `None`). A gait far outside the unit
    /// circle can fail it, since the walk's step differs from the map's by
    /// the integrator's rounding.
    #[serde(default)]
    pub metrics_failure: Option<fmch_model::FailureReason>,
    /// When not converged: what a probe walk from the seed shows.
    pub evidence: Option<NoFixedPointEvidence>,
}
