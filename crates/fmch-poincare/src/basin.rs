//! Where a perturbed gait goes: iterating the step map from a section state
//! until it settles, walks on or fails, and the smallest perturbation along
//! a direction that makes a gait fail.
//!
//! These are the per-trajectory kernels of the basin and robustness
//! analyses of `fmch-sweep`; they hold no grid and do no I/O.
//!
//! ## Settling
//!
//! From `z_0` the step map `P` (mid-stance to mid-stance, `docs/model.md`)
//! is iterated, `z_{k+1} = P(z_k)`, for at most `steps` steps. The
//! trajectory has **converged** at step `k + 1` when
//! `max_i |z_{k+1,i} - z_{k,i}| < tol` (SI units: m, m/s, rad, rad/s; all of
//! order one at walking speeds). The symmetric gaits (`psi0 = 0`) form a
//! one-parameter family in speed with a multiplier 1 along it, so a
//! perturbed trajectory settles on a *neighbouring* member: the speed it
//! settles at (`vx` of the last state) says which. A trajectory that
//! neither converges nor fails within `steps` steps is **walking**.
//!
//! ## Critical perturbation
//!
//! For a gait `z*` and a direction `d`, the smallest `s > 0` such that the
//! walk from `z* + s d` fails (any [`FailureReason`]: a fall, flight, a
//! stall, ...) within `steps` steps. Found by a scan of the magnitudes
//! `s_k = max 2^-(scan-1-k)`, `k = 0..scan`, for the first that fails, then
//! bisection between it and the last magnitude that did not (0 if none did:
//! the gait itself walks) until the bracket is below `rtol` of its upper
//! end. A walk that converges early stops (it will not fail). If the set of
//! failing magnitudes is not an interval, a failing island below the scan
//! resolution can be missed: the answer is the smallest failing magnitude
//! the scan found, refined; "none up to `max`" means none on the scan.

use fmch_model::{FailureReason, Model, NoObserver, ParamError, Params, SectionState, SimOptions, Stats, step};
use serde::{Deserialize, Serialize};

/// Options of [`settle`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SettleOptions {
    /// Most steps, >= 1 (default 50).
    pub steps: usize,
    /// Convergence tolerance on `max_i |P(z)_i - z_i|`, > 0 (default 1e-6).
    pub tol: f64,
}

impl Default for SettleOptions {
    fn default() -> Self {
        Self { steps: 50, tol: 1e-6 }
    }
}

impl SettleOptions {
    /// Checks the ranges: `steps` in [1, 100000], `tol` in (0, 1].
    pub fn validate(&self) -> Result<(), ParamError> {
        if !(1..=100_000).contains(&self.steps) {
            return Err(ParamError {
                field: "steps".into(),
                value: self.steps as f64,
                expected: "an integer in [1, 100000]".into(),
            });
        }
        if !(self.tol > 0.0 && self.tol <= 1.0) {
            return Err(ParamError { field: "tol".into(), value: self.tol, expected: "a number in (0, 1]".into() });
        }
        Ok(())
    }
}

/// How a trajectory from a section state ended.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Settled {
    /// `|P(z) - z|` fell below the tolerance: it walks periodically.
    Converged,
    /// Neither converged nor failed within the steps allowed.
    Walking,
    /// A step failed.
    Failed(FailureReason),
}

impl Settled {
    /// The label in output tables: `converged`, `walking` or the failure's
    /// name (`fell`, `flight`, ...).
    pub fn name(self) -> &'static str {
        match self {
            Settled::Converged => "converged",
            Settled::Walking => "walking",
            Settled::Failed(r) => r.name(),
        }
    }
}

/// The end of a trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settling {
    /// How it ended.
    pub outcome: Settled,
    /// Steps completed: for `Converged` the step at which the change fell
    /// below the tolerance, for `Failed` the steps before the failing one.
    pub steps: usize,
    /// The last section state reached (the start when the first step
    /// failed).
    pub last: SectionState,
}

/// Iterates the step map from `z0` until it converges, fails or has taken
/// `opts.steps` steps (see the module docs). Each step starts from the step
/// size the previous one ended with, so the result depends on `z0` and the
/// options only.
pub fn settle(model: &Model, sim: &SimOptions, z0: &SectionState, opts: &SettleOptions) -> Settling {
    let mut z = *z0;
    let mut stats = Stats::default();
    let mut h0 = None;
    for k in 0..opts.steps {
        match step(model, sim, &z, h0, &mut stats, &mut NoObserver) {
            Ok(s) => {
                let (a, b) = (z.to_array(), s.next.to_array());
                let change = (0..5).map(|i| (a[i] - b[i]).abs()).fold(0.0, f64::max);
                h0 = Some(s.events.h_next);
                z = s.next;
                if change < opts.tol {
                    return Settling { outcome: Settled::Converged, steps: k + 1, last: z };
                }
            }
            Err(f) => return Settling { outcome: Settled::Failed(f.reason), steps: k, last: z },
        }
    }
    Settling { outcome: Settled::Walking, steps: opts.steps, last: z }
}

/// Options of [`critical_perturbation`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CriticalOptions {
    /// The walk after the perturbation (a walk that converges stops early).
    pub settle: SettleOptions,
    /// Magnitudes scanned, in [2, 60] (default 12: `max / 2048` to `max`).
    pub scan: usize,
    /// Bisection stops when the bracket is below `rtol` times its upper end,
    /// in (0, 0.5] (default 1e-3).
    pub rtol: f64,
}

impl Default for CriticalOptions {
    fn default() -> Self {
        Self { settle: SettleOptions { steps: 30, tol: 1e-6 }, scan: 12, rtol: 1e-3 }
    }
}

impl CriticalOptions {
    /// Checks the ranges.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.settle.validate()?;
        if !(2..=60).contains(&self.scan) {
            return Err(ParamError {
                field: "scan".into(),
                value: self.scan as f64,
                expected: "an integer in [2, 60]".into(),
            });
        }
        if !(self.rtol > 0.0 && self.rtol <= 0.5) {
            return Err(ParamError { field: "rtol".into(), value: self.rtol, expected: "a number in (0, 0.5]".into() });
        }
        Ok(())
    }
}

/// What [`critical_perturbation`] found along one direction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Critical {
    /// The smallest failing magnitude found (upper end of the final
    /// bracket); `None` when nothing up to `max` failed.
    pub size: Option<f64>,
    /// Largest magnitude known not to fail below `size` (lower end of the
    /// bracket; 0 when even the smallest scanned magnitude failed).
    pub survived: f64,
    /// The largest magnitude tried.
    pub max: f64,
    /// How the walk at `size` failed.
    pub failure: Option<FailureReason>,
    /// Walks run (scan and bisection).
    pub walks: usize,
}

/// The smallest perturbation `s d` (`0 < s <= max`) of the gait `z` that
/// fails within `opts.settle.steps` steps (module docs). `d` is in section
/// coordinates `[y_h, vx, vy, phi, dphi]` (SI units).
pub fn critical_perturbation(
    model: &Model,
    sim: &SimOptions,
    z: &SectionState,
    d: &[f64; 5],
    max: f64,
    opts: &CriticalOptions,
) -> Critical {
    let za = z.to_array();
    let fails = |s: f64| -> Option<FailureReason> {
        let mut p = za;
        for i in 0..5 {
            p[i] += s * d[i];
        }
        match settle(model, sim, &SectionState::from_array(p), &opts.settle).outcome {
            Settled::Failed(r) => Some(r),
            _ => None,
        }
    };
    let mut walks = 0;
    let mut lo = 0.0;
    let mut hit = None;
    for k in 0..opts.scan {
        let s = max * 0.5f64.powi((opts.scan - 1 - k) as i32);
        walks += 1;
        match fails(s) {
            Some(r) => {
                hit = Some((s, r));
                break;
            }
            None => lo = s,
        }
    }
    let Some((mut hi, mut reason)) = hit else {
        return Critical { size: None, survived: lo, max, failure: None, walks };
    };
    while hi - lo > opts.rtol * hi {
        let mid = 0.5 * (lo + hi);
        walks += 1;
        match fails(mid) {
            Some(r) => {
                hi = mid;
                reason = r;
            }
            None => lo = mid,
        }
    }
    Critical { size: Some(hi), survived: lo, max, failure: Some(reason), walks }
}

/// The named perturbation directions of the robustness analysis, each with
/// both signs: a trunk-rate kick `dphi` (rad/s), a forward push `vx`
/// (m/s), a hip-height change `y_h` (m).
pub const NAMED_DIRECTIONS: [(&str, [f64; 5]); 6] = [
    ("dphi_pos", [0.0, 0.0, 0.0, 0.0, 1.0]),
    ("dphi_neg", [0.0, 0.0, 0.0, 0.0, -1.0]),
    ("vx_pos", [0.0, 1.0, 0.0, 0.0, 0.0]),
    ("vx_neg", [0.0, -1.0, 0.0, 0.0, 0.0]),
    ("y_h_pos", [1.0, 0.0, 0.0, 0.0, 0.0]),
    ("y_h_neg", [-1.0, 0.0, 0.0, 0.0, 0.0]),
];

/// Default largest magnitude per named direction: 10 rad/s, 1 m/s, 0.3 m.
pub fn default_max(direction: &str) -> f64 {
    match direction {
        "dphi_pos" | "dphi_neg" => 10.0,
        "vx_pos" | "vx_neg" => 1.0,
        _ => 0.3,
    }
}

/// The model of validated parameters and options, for [`settle`] and
/// [`critical_perturbation`].
pub fn model_of(params: &Params, sim: &SimOptions) -> Result<Model, ParamError> {
    params.validate()?;
    sim.validate(params.l0)?;
    Ok(Model::new(params))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{FixedPointOptions, Seed, find_fixed_point};

    fn gait() -> (Model, SimOptions, SectionState) {
        let params = Params::default();
        let opts = FixedPointOptions::default();
        let fp = find_fixed_point(&params, 1.0, &Seed::Paper, &opts).unwrap();
        assert!(fp.stable);
        (Model::new(&params), opts.sim, fp.z)
    }

    /// The gait itself converges at the first step (it is a fixed point to
    /// the Newton tolerance, far below `tol`).
    #[test]
    fn a_fixed_point_converges_at_once() {
        let (m, sim, z) = gait();
        let s = settle(&m, &sim, &z, &SettleOptions { steps: 5, tol: 1e-6 });
        assert_eq!((s.outcome, s.steps), (Settled::Converged, 1));
    }

    /// A small perturbation of the stable Table II gait converges to a
    /// member of the family near the gait's speed; the state it settles at
    /// is a fixed point (one more step moves it by less than the
    /// tolerance). Expected from the multipliers: the largest nontrivial
    /// |lambda| is 0.968, so a 0.05 rad/s kick decays below 1e-7 in about
    /// ln(2e-6) / ln(0.968) = 400 steps; 50 steps are too few.
    #[test]
    fn a_small_kick_settles_nearby_on_a_fixed_point() {
        let (m, sim, z) = gait();
        let z0 = SectionState { dphi: z.dphi + 0.05, ..z };
        let short = settle(&m, &sim, &z0, &SettleOptions { steps: 50, tol: 1e-7 });
        assert_eq!((short.outcome, short.steps), (Settled::Walking, 50));
        let s = settle(&m, &sim, &z0, &SettleOptions { steps: 2000, tol: 1e-7 });
        assert_eq!(s.outcome, Settled::Converged, "{s:?}");
        assert!((300..700).contains(&s.steps), "{s:?}");
        assert!((s.last.vx - z.vx).abs() < 0.05, "{s:?}");
        // The change per step of a decaying rotation (the complex pair)
        // varies from step to step in the max norm; ten times the
        // tolerance bounds the next one.
        let again = settle(&m, &sim, &s.last, &SettleOptions { steps: 1, tol: 1e-6 });
        assert_eq!(again.outcome, Settled::Converged);
    }

    /// A hip height of 0.3 m is below `y_h_min` (0.5 m): the first step
    /// fails, with zero steps completed.
    #[test]
    fn a_start_below_the_limit_fails_at_once() {
        let (m, sim, z) = gait();
        let s = settle(&m, &sim, &SectionState { y_h: 0.3, ..z }, &SettleOptions::default());
        assert!(matches!(s.outcome, Settled::Failed(_)), "{s:?}");
        assert_eq!(s.steps, 0);
    }

    /// The critical kick is bracketed: the magnitude reported fails and one
    /// `rtol` below it does not; both are checked here by independent walks.
    #[test]
    fn the_critical_kick_is_a_bracket_of_independent_walks() {
        let (m, sim, z) = gait();
        let opts = CriticalOptions::default();
        let c = critical_perturbation(&m, &sim, &z, &[0.0, 0.0, 0.0, 0.0, 1.0], 10.0, &opts);
        let size = c.size.expect("a 10 rad/s kick fells the Table II gait");
        assert!(size > 0.0 && size <= 10.0 && c.survived < size);
        assert!(size - c.survived <= opts.rtol * size);
        let at = |s: f64| settle(&m, &sim, &SectionState { dphi: z.dphi + s, ..z }, &opts.settle).outcome;
        assert!(matches!(at(size), Settled::Failed(_)));
        assert!(!matches!(at(c.survived), Settled::Failed(_)));
    }

    /// Along a direction where nothing up to `max` fails (a tiny bound) the
    /// answer is "none", with the bound tried.
    #[test]
    fn no_failure_up_to_a_small_bound_is_reported_as_none() {
        let (m, sim, z) = gait();
        let c = critical_perturbation(&m, &sim, &z, &[0.0, 1.0, 0.0, 0.0, 0.0], 1e-4, &CriticalOptions::default());
        assert_eq!((c.size, c.max, c.walks), (None, 1e-4, 12));
        assert_eq!(c.survived, 1e-4);
    }
}
