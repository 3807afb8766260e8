//! Following the gait family in speed (natural-parameter continuation with a
//! secant predictor and step-size control), and locating where a nontrivial
//! multiplier leaves or enters the unit circle.

use crate::fixed_point::{Seed, find_fixed_point, has_gait_family};
use crate::types::*;
use fmch_model::{ParamError, Params};
use serde::{Deserialize, Serialize};

/// Options of [`continue_in_speed`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ContinuationOptions {
    /// The fixed-point solver at each point.
    pub fixed_point: FixedPointOptions,
    /// First speed step, m/s; default 0.02.
    pub step: f64,
    /// Smallest speed step before a direction counts as ended (the gait
    /// ceases to exist there), m/s; default 1e-3.
    pub min_step: f64,
    /// Largest speed step, m/s; default 0.05.
    pub max_step: f64,
    /// Steps walked from the paper's initial condition to seed the first
    /// point; default 30.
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
    /// Section speed, m/s.
    pub speed: f64,
    /// The gait there.
    pub fixed_point: FixedPoint,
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
    /// Speed estimated by linear interpolation of `|lambda| - 1`, m/s.
    pub speed: f64,
    /// The bracketing speeds.
    pub between: (f64, f64),
    /// How it crosses.
    pub kind: CrossingKind,
    /// True when, with increasing speed, the number of nontrivial
    /// multipliers outside the unit circle grows (one leaves it).
    pub destabilising_with_speed: bool,
}

/// A continuation run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Continuation {
    /// The converged points, by increasing speed.
    pub points: Vec<ContinuationPoint>,
    /// Where multipliers cross the unit circle, by increasing speed.
    pub crossings: Vec<Crossing>,
    /// Why each direction ended: `(target speed, text)`.
    pub ends: Vec<(f64, String)>,
}

fn nontrivial(fp: &FixedPoint) -> Vec<Multiplier> {
    let mut m: Vec<Multiplier> = fp.multipliers.to_vec();
    if let Some(t) = fp.trivial_multiplier
        && let Some(k) = m.iter().position(|x| *x == t)
    {
        m.remove(k);
    }
    m
}

fn outside(fp: &FixedPoint) -> usize {
    nontrivial(fp).iter().filter(|m| m.abs() > 1.0).count()
}

/// Follows the gait family in speed from `start` towards each speed in
/// `targets` (e.g. `[0.4, 1.4]` for both directions), until the target or
/// until the gait ceases to exist.
///
/// Requires the gait family (zero hip rest angle); otherwise the speed is not
/// a free parameter of the gaits and an error names `psi0` (or `gamma`).
pub fn continue_in_speed(
    params: &Params,
    start: f64,
    targets: &[f64],
    opts: &ContinuationOptions,
) -> Result<Continuation, ParamError> {
    params.validate()?;
    if !has_gait_family(params) {
        let (field, value) =
            if params.hip == fmch_model::HipKind::Vpp { ("gamma", params.gamma) } else { ("psi0", params.psi0) };
        return Err(ParamError {
            field: field.into(),
            value,
            expected: "0 (continuation in speed follows the symmetric gait family)".into(),
        });
    }
    let bad =
        |field: &str, value: f64, expected: &str| ParamError { field: field.into(), value, expected: expected.into() };
    if !(opts.min_step > 0.0 && opts.min_step <= opts.step && opts.step <= opts.max_step) {
        return Err(bad("step", opts.step, "0 < min_step <= step <= max_step"));
    }
    for &t in targets {
        if !(t.is_finite() && t > 0.0 && t < 20.0) {
            return Err(bad("to", t, "in (0, 20) m/s"));
        }
    }
    let mut fopts = opts.fixed_point;
    fopts.mode = FixedPointMode::Family;
    let mut seed_opts = fopts;
    seed_opts.seed_steps = opts.seed_steps;
    let first = find_fixed_point(params, start, &Seed::Paper, &seed_opts)?;
    let mut out = Continuation { points: vec![], crossings: vec![], ends: vec![] };
    if first.status != NewtonStatus::Converged {
        out.ends.push((start, format!("no gait at the start speed {start} m/s: {}", first.status.name())));
        return Ok(out);
    }
    let mut all = vec![ContinuationPoint { speed: start, fixed_point: first }];
    for &target in targets {
        let dir = if target >= start { 1.0 } else { -1.0 };
        let mut branch: Vec<ContinuationPoint> = vec![all[0]];
        let mut ds = opts.step;
        let end = loop {
            let last = *branch.last().expect("non-empty");
            if (target - last.speed) * dir <= 1e-12 {
                break format!("reached {target} m/s");
            }
            if branch.len() > opts.max_points {
                break format!("stopped after {} points", opts.max_points);
            }
            let v = if (target - last.speed) * dir <= ds { target } else { last.speed + dir * ds };
            let z1 = last.fixed_point.z.to_array();
            let pred = if branch.len() >= 2 {
                let prev = branch[branch.len() - 2];
                let z0 = prev.fixed_point.z.to_array();
                let s = (v - last.speed) / (last.speed - prev.speed);
                std::array::from_fn(|i| z1[i] + s * (z1[i] - z0[i]))
            } else {
                z1
            };
            let fp = find_fixed_point(params, v, &Seed::Neighbour(fmch_model::SectionState::from_array(pred)), &fopts)?;
            if fp.status == NewtonStatus::Converged {
                branch.push(ContinuationPoint { speed: v, fixed_point: fp });
                if fp.iterations <= 3 {
                    ds = (ds * 1.5).min(opts.max_step);
                }
            } else {
                ds *= 0.5;
                if ds < opts.min_step {
                    break format!(
                        "the gait ceases to exist beyond {:.4} m/s (solve at {v:.4} m/s: {})",
                        last.speed,
                        fp.status.name()
                    );
                }
            }
        };
        out.ends.push((target, end));
        all.extend(branch.into_iter().skip(1));
    }
    all.sort_by(|a, b| a.speed.total_cmp(&b.speed));
    all.dedup_by(|a, b| a.speed == b.speed);
    for w in all.windows(2) {
        let (a, b) = (&w[0].fixed_point, &w[1].fixed_point);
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
        let s = if gb != ga { (-ga / (gb - ga)).clamp(0.0, 1.0) } else { 0.5 };
        out.crossings.push(Crossing {
            speed: w[0].speed + s * (w[1].speed - w[0].speed),
            between: (w[0].speed, w[1].speed),
            kind,
            destabilising_with_speed: nb > na,
        });
    }
    out.points = all;
    Ok(out)
}
