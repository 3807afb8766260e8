//! The analyses run at each point, and the rows they produce.
//!
//! A chunk is computed sequentially, in point order, so that `fixed-points`
//! can warm-start each point from the last converged gait of the same chunk
//! (`Seed::Neighbour`); a point with no converged predecessor in its chunk
//! starts cold from the paper's initial condition (`Seed::Paper`, walked
//! `seed_steps` steps first). Rows therefore depend only on the chunk, never
//! on the thread that computed it.
//!
//! A panic inside the model or the solver at one point does not end an
//! overnight sweep: it is caught, and the point's row has status
//! `internal_error` with the panic message in `error`.

use crate::plan::{Plan, Point};
use crate::spec::Analysis;
use crate::table::{self, TableBuilder};
use fmch_model::{NoObserver, Phase, SectionState, walk};
use fmch_poincare::{FixedPoint, Formulation, NewtonStatus, Seed, find_fixed_point};
use std::collections::BTreeMap;
use std::panic::{AssertUnwindSafe, catch_unwind};

/// Tallies of a part, for the manifest and the summary.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Counts {
    /// Points.
    pub points: u64,
    /// Converged (fixed-points) or survived every step (survival).
    pub ok: u64,
    /// Stable gaits (fixed-points only).
    pub stable: u64,
    /// The other points by reason: a `FailureReason` name when one is
    /// known, else the status (`max_iterations`, `singular`, ...).
    pub failed: BTreeMap<String, u64>,
}

impl Counts {
    /// Adds another tally.
    pub fn add(&mut self, o: &Counts) {
        self.points += o.points;
        self.ok += o.ok;
        self.stable += o.stable;
        for (k, v) in &o.failed {
            *self.failed.entry(k.clone()).or_default() += v;
        }
    }
    fn fail(&mut self, label: &str) {
        *self.failed.entry(label.to_string()).or_default() += 1;
    }
}

/// The columns of an analysis.
pub fn columns(a: &Analysis) -> Vec<table::Column> {
    match a {
        Analysis::FixedPoints { .. } => table::fixed_point_columns(),
        Analysis::Survival { .. } => table::survival_columns(),
    }
}

fn panic_message(p: Box<dyn std::any::Any + Send>) -> String {
    if let Some(s) = p.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = p.downcast_ref::<String>() {
        s.clone()
    } else {
        "panic".to_string()
    }
}

enum Outcome<T> {
    Done(T),
    Invalid(String),
    Panicked(String),
}

fn guarded<T>(f: impl FnOnce() -> Result<T, fmch_model::ParamError>) -> Outcome<T> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(v)) => Outcome::Done(v),
        Ok(Err(e)) => Outcome::Invalid(e.to_string()),
        Err(p) => Outcome::Panicked(panic_message(p)),
    }
}

fn write_prefix(t: &mut TableBuilder, pt: &Point) {
    t.count(Some(pt.id));
    t.count(Some(pt.chunk));
    t.str(Some(pt.hip.name()));
    t.str(Some(pt.params.leg.name()));
    for name in fmch_model::PARAM_NAMES {
        t.f64(pt.params.get(name));
    }
    t.f64(pt.speed);
}

fn write_state(t: &mut TableBuilder, z: Option<&SectionState>) {
    match z {
        Some(z) => z.to_array().into_iter().for_each(|v| t.f64(v)),
        None => (0..5).for_each(|_| t.f64(None)),
    }
}

/// Computes the rows of chunk `c` into `t`; `on_point` is called after
/// each point.
pub fn run_chunk(
    plan: &Plan<'_>,
    c: u64,
    t: &mut TableBuilder,
    counts: &mut Counts,
    on_point: &dyn Fn(),
) {
    let spec = plan.spec();
    match &spec.analysis {
        Analysis::FixedPoints { options } => {
            let mut last: Option<(SectionState, Formulation)> = None;
            for id in plan.chunk_points(c) {
                let pt = plan.point(id);
                let seed = match last {
                    // In the family formulation the speed is prescribed:
                    // the neighbour's gait with this point's speed.
                    Some((z, Formulation::Family)) => {
                        Seed::Neighbour(SectionState { vx: pt.speed, ..z })
                    }
                    Some((z, Formulation::Isolated)) => Seed::Neighbour(z),
                    None => Seed::Paper,
                };
                let out = guarded(|| find_fixed_point(&pt.params, pt.speed, &seed, options));
                if let Outcome::Done(fp) = &out
                    && fp.status == NewtonStatus::Converged
                {
                    last = Some((fp.z, fp.formulation));
                }
                fixed_point_row(t, &pt, &seed, &out, counts);
                on_point();
            }
        }
        Analysis::Survival {
            sim,
            steps,
            initial,
        } => {
            for id in plan.chunk_points(c) {
                let pt = plan.point(id);
                let z0 = SectionState {
                    vx: pt.speed,
                    ..*initial
                };
                let out = guarded(|| walk(&pt.params, sim, &z0, *steps, &mut NoObserver));
                survival_row(t, &pt, &z0, *steps, &out, counts);
                on_point();
            }
        }
    }
}

fn fixed_point_row(
    t: &mut TableBuilder,
    pt: &Point,
    seed: &Seed,
    out: &Outcome<FixedPoint>,
    counts: &mut Counts,
) {
    counts.points += 1;
    write_prefix(t, pt);
    let seed_name = match seed {
        Seed::Neighbour(_) => "neighbour",
        _ => "paper",
    };
    let fp = match out {
        Outcome::Done(fp) => fp,
        Outcome::Invalid(msg) | Outcome::Panicked(msg) => {
            let status = if matches!(out, Outcome::Invalid(_)) {
                "invalid_params"
            } else {
                "internal_error"
            };
            counts.fail(status);
            t.str(Some(status));
            t.str(Some(seed_name));
            t.str(None);
            write_state(t, None);
            t.f64(None);
            t.i64(None);
            (0..12).for_each(|_| t.f64(None));
            t.f64(None);
            t.bool(false);
            (0..table::METRICS.len()).for_each(|_| t.f64(None));
            t.str(None);
            t.i64(None);
            t.f64(None);
            t.i64(None);
            t.i64(None);
            t.str(Some(msg));
            t.end_row();
            return;
        }
    };
    let converged = fp.status == NewtonStatus::Converged;
    let step_failed = match fp.status {
        NewtonStatus::StepFailed(r) => Some(r),
        _ => None,
    };
    let reason = fp.evidence.and_then(|e| e.failure).or(step_failed);
    if converged {
        counts.ok += 1;
        if fp.stable {
            counts.stable += 1;
        }
    } else {
        counts.fail(reason.map_or(fp.status.name(), |r| r.name()));
    }
    t.str(Some(fp.status.name()));
    t.str(Some(seed_name));
    t.str(Some(fp.formulation.name()));
    write_state(t, Some(&fp.z));
    t.f64(fp.residual);
    t.count(Some(fp.iterations as u64));
    for m in &fp.multipliers {
        t.f64(converged.then_some(m.re));
        t.f64(converged.then_some(m.im));
    }
    t.f64(fp.trivial_multiplier.filter(|_| converged).map(|m| m.re));
    t.f64(fp.trivial_multiplier.filter(|_| converged).map(|m| m.im));
    t.f64(converged.then_some(fp.max_nontrivial));
    t.bool(fp.stable && converged);
    match &fp.metrics {
        Some(m) => {
            for v in [
                m.step_length,
                m.step_time,
                m.t_touchdown,
                m.ds_time,
                m.ds_fraction,
                m.mean_speed,
                m.touchdown_angle,
                m.peak_force_a,
                m.peak_force_b,
                m.peak_grf_y,
                m.peak_torque_a,
                m.peak_torque_b,
                m.peak_torque_total,
                m.phi_min,
                m.phi_max,
                m.hip_work,
                m.hip_work_positive,
                m.hip_work_negative,
            ] {
                t.f64(v);
            }
        }
        None => (0..table::METRICS.len()).for_each(|_| t.f64(None)),
    }
    t.str(reason.map(|r| r.name()));
    t.count(fp.evidence.map(|e| e.steps_survived as u64));
    t.f64(fp.evidence.map(|e| e.speed_drift_per_step));
    t.count(Some(fp.map_evaluations as u64));
    t.count(Some(fp.rhs_evaluations));
    t.str(None);
    t.end_row();
}

fn phase_name(p: Phase) -> &'static str {
    match p {
        Phase::SingleSupportA => "single_support_a",
        Phase::DoubleSupport => "double_support",
        Phase::SingleSupportB => "single_support_b",
    }
}

fn survival_row(
    t: &mut TableBuilder,
    pt: &Point,
    z0: &SectionState,
    steps: usize,
    out: &Outcome<fmch_model::Walk>,
    counts: &mut Counts,
) {
    counts.points += 1;
    write_prefix(t, pt);
    let w = match out {
        Outcome::Done(w) => w,
        Outcome::Invalid(msg) | Outcome::Panicked(msg) => {
            let status = if matches!(out, Outcome::Invalid(_)) {
                "invalid_params"
            } else {
                "internal_error"
            };
            counts.fail(status);
            t.str(Some(status));
            t.i64(None);
            t.str(None);
            t.str(None);
            write_state(t, None);
            t.f64(None);
            t.f64(None);
            t.i64(None);
            t.i64(None);
            t.str(Some(msg));
            t.end_row();
            return;
        }
    };
    let n = w.steps.len();
    let failure = w.failure.as_ref().map(|(_, f)| f);
    match failure {
        None if n == steps => {
            counts.ok += 1;
        }
        _ => counts.fail(failure.map_or("failed", |f| f.reason.name())),
    }
    t.str(Some(if failure.is_none() && n == steps {
        "survived"
    } else {
        "failed"
    }));
    t.count(Some(n as u64));
    t.str(failure.map(|f| f.reason.name()));
    t.str(failure.map(|f| phase_name(f.phase)));
    let last = w.last_state(z0);
    write_state(t, Some(&last));
    let (dist, time) = w.steps.iter().fold((0.0, 0.0), |(d, tt), s| {
        (
            d + s.metrics.mean_speed * s.metrics.step_time,
            tt + s.metrics.step_time,
        )
    });
    t.f64((n > 0).then(|| dist / time));
    t.f64((n > 0).then(|| (last.vx - z0.vx) / n as f64));
    t.count(Some(w.stats.rhs_evals));
    t.count(Some(w.stats.accepted + w.stats.rejected));
    t.str(None);
    t.end_row();
}
