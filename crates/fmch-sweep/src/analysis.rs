//! The analyses run at each point, and the rows they produce.
//!
//! A chunk is computed sequentially, in point order, so that `fixed-points`
//! can warm-start each point from the last converged gait of the same chunk
//! (`Seed::Neighbour`); a point with no converged predecessor in its chunk
//! starts cold from the paper's initial condition (`Seed::Paper`, walked
//! `seed_steps` steps first). Rows therefore depend only on the chunk, never
//! on the thread that computed it.
//!
//! With `branches = "all"` ([`Branches::All`]) a warm-started point is also
//! solved cold, and each distinct converged gait ([`same_gait`]) becomes a
//! row (`gait` 0, 1, ..., the followed branch first); the continuation
//! along the chunk uses only the first solve, as with `follow`.
//!
//! A panic inside the model or the solver at one point does not end an
//! overnight sweep: it is caught, and the point's row has status
//! `internal_error` with the panic message in `error`.

use crate::plan::{Plan, Point};
use crate::spec::{Analysis, Branches};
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
    /// Points with a stable gait (fixed-points only).
    pub stable: u64,
    /// Points with more than one distinct gait (fixed-points with
    /// `branches = "all"` only).
    #[serde(default)]
    pub several_gaits: u64,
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
        self.several_gaits += o.several_gaits;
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

/// Which seed a Newton solve started from (column `seed`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SeedKind {
    /// Warm: the last converged gait of the chunk (`Seed::Neighbour`).
    Neighbour,
    /// Cold: the paper's initial condition, walked `seed_steps` steps
    /// first (`Seed::Paper`).
    Paper,
}

impl SeedKind {
    /// Name in the table: `neighbour` or `paper`.
    pub fn name(self) -> &'static str {
        match self {
            SeedKind::Neighbour => "neighbour",
            SeedKind::Paper => "paper",
        }
    }
}

/// Two converged gaits of a point are the same gait when every component
/// of their section states agrees to within this, relative to
/// `max(1, |z_i|)` of the larger of the two.
pub const SAME_GAIT_TOL: f64 = 1e-6;

/// Whether two section states are the same gait ([`SAME_GAIT_TOL`]).
pub fn same_gait(a: &SectionState, b: &SectionState) -> bool {
    let (a, b) = (a.to_array(), b.to_array());
    a.iter().zip(&b).all(|(x, y)| {
        let scale = x.abs().max(y.abs()).max(1.0);
        (x - y).abs() <= SAME_GAIT_TOL * scale
    })
}

/// One solve at a point.
struct Attempt {
    seed: SeedKind,
    out: Outcome<FixedPoint>,
}

impl Attempt {
    fn converged(&self) -> Option<&FixedPoint> {
        match &self.out {
            Outcome::Done(fp) if fp.status == NewtonStatus::Converged => Some(fp),
            _ => None,
        }
    }
}

/// The attempts that become rows of a point, in row (`gait`) order, and the
/// number of distinct converged gaits: every converged attempt whose gait
/// differs from those of the earlier ones ([`same_gait`]), in attempt
/// order (the followed branch first); when none converged, the first
/// attempt alone (its failure is the point's row) and 0.
fn select_rows(attempts: &[Attempt]) -> (Vec<usize>, usize) {
    let mut rows: Vec<usize> = Vec::new();
    for (i, a) in attempts.iter().enumerate() {
        let Some(fp) = a.converged() else { continue };
        let seen = rows.iter().any(|&j| attempts[j].converged().is_some_and(|kept| same_gait(&kept.z, &fp.z)));
        if !seen {
            rows.push(i);
        }
    }
    let n_gaits = rows.len();
    if rows.is_empty() && !attempts.is_empty() {
        rows.push(0);
    }
    (rows, n_gaits)
}

/// Computes the rows of chunk `c` into `t`; `on_point` is called after
/// each point.
pub fn run_chunk(plan: &Plan<'_>, c: u64, t: &mut TableBuilder, counts: &mut Counts, on_point: &dyn Fn()) {
    let spec = plan.spec();
    match &spec.analysis {
        Analysis::FixedPoints { options, branches } => {
            let mut last: Option<(SectionState, Formulation)> = None;
            for id in plan.chunk_points(c) {
                let pt = plan.point(id);
                let seed = match last {
                    // In the family formulation the speed is prescribed:
                    // the neighbour's gait with this point's speed.
                    Some((z, Formulation::Family)) => Seed::Neighbour(SectionState { vx: pt.speed, ..z }),
                    Some((z, Formulation::Isolated)) => Seed::Neighbour(z),
                    None => Seed::Paper,
                };
                let solve = |seed: &Seed| guarded(|| find_fixed_point(&pt.params, pt.speed, seed, options));
                let mut attempts = vec![Attempt {
                    seed: match seed {
                        Seed::Neighbour(_) => SeedKind::Neighbour,
                        _ => SeedKind::Paper,
                    },
                    out: solve(&seed),
                }];
                // The branch followed along the chunk is that of the first
                // attempt, whatever the others find.
                if let Some(fp) = attempts[0].converged() {
                    last = Some((fp.z, fp.formulation));
                }
                if *branches == Branches::All && attempts[0].seed == SeedKind::Neighbour {
                    attempts.push(Attempt { seed: SeedKind::Paper, out: solve(&Seed::Paper) });
                }
                point_rows(t, &pt, &attempts, counts);
                on_point();
            }
        }
        Analysis::Survival { sim, steps, initial } => {
            for id in plan.chunk_points(c) {
                let pt = plan.point(id);
                let z0 = SectionState { vx: pt.speed, ..*initial };
                let out = guarded(|| walk(&pt.params, sim, &z0, *steps, &mut NoObserver));
                survival_row(t, &pt, &z0, *steps, &out, counts);
                on_point();
            }
        }
    }
}

/// The rows of one point ([`select_rows`]) and its tallies.
fn point_rows(t: &mut TableBuilder, pt: &Point, attempts: &[Attempt], counts: &mut Counts) {
    let (rows, n_gaits) = select_rows(attempts);
    counts.points += 1;
    if n_gaits > 0 {
        counts.ok += 1;
        if rows.iter().any(|&i| attempts[i].converged().is_some_and(|fp| fp.stable)) {
            counts.stable += 1;
        }
        if n_gaits > 1 {
            counts.several_gaits += 1;
        }
    } else if let Some(a) = attempts.first() {
        counts.fail(&failure_label(&a.out));
    }
    for (gait, &i) in rows.iter().enumerate() {
        let a = &attempts[i];
        fixed_point_row(t, pt, a.seed, &a.out, gait, n_gaits);
    }
}

/// The tally label of a point whose solve did not converge.
fn failure_label(out: &Outcome<FixedPoint>) -> String {
    match out {
        Outcome::Invalid(_) => "invalid_params".into(),
        Outcome::Panicked(_) => "internal_error".into(),
        Outcome::Done(fp) => fp
            .evidence
            .and_then(|e| e.failure)
            .or(match fp.status {
                NewtonStatus::StepFailed(r) => Some(r),
                _ => None,
            })
            .map_or(fp.status.name(), |r| r.name())
            .to_string(),
    }
}

fn fixed_point_row(
    t: &mut TableBuilder,
    pt: &Point,
    seed: SeedKind,
    out: &Outcome<FixedPoint>,
    gait: usize,
    n_gaits: usize,
) {
    write_prefix(t, pt);
    let seed_name = seed.name();
    let fp = match out {
        Outcome::Done(fp) => fp,
        Outcome::Invalid(msg) | Outcome::Panicked(msg) => {
            let status = if matches!(out, Outcome::Invalid(_)) { "invalid_params" } else { "internal_error" };
            t.str(Some(status));
            t.str(Some(seed_name));
            t.count(Some(gait as u64));
            t.count(Some(n_gaits as u64));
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
    t.str(Some(fp.status.name()));
    t.str(Some(seed_name));
    t.count(Some(gait as u64));
    t.count(Some(n_gaits as u64));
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
    // NaN (no step survived) is written as null, which SQL aggregates skip.
    t.f64(fp.evidence.map(|e| e.speed_drift_per_step).filter(|d| d.is_finite()));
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
            let status = if matches!(out, Outcome::Invalid(_)) { "invalid_params" } else { "internal_error" };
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
    t.str(Some(if failure.is_none() && n == steps { "survived" } else { "failed" }));
    t.count(Some(n as u64));
    t.str(failure.map(|f| f.reason.name()));
    t.str(failure.map(|f| phase_name(f.phase)));
    let last = w.last_state(z0);
    write_state(t, Some(&last));
    let (dist, time) = w
        .steps
        .iter()
        .fold((0.0, 0.0), |(d, tt), s| (d + s.metrics.mean_speed * s.metrics.step_time, tt + s.metrics.step_time));
    t.f64((n > 0).then(|| dist / time));
    t.f64((n > 0).then(|| (last.vx - z0.vx) / n as f64));
    t.count(Some(w.stats.rhs_evals));
    t.count(Some(w.stats.accepted + w.stats.rejected));
    t.str(None);
    t.end_row();
}

#[cfg(test)]
mod tests {
    use super::*;
    use arrow_array::Array;
    use fmch_poincare::Multiplier;

    /// A synthetic solve result at `z` (converged or not).
    fn fp(z: SectionState, converged: bool) -> FixedPoint {
        FixedPoint {
            status: if converged { NewtonStatus::Converged } else { NewtonStatus::MaxIterations },
            formulation: Formulation::Family,
            z,
            residuals: [0.0; 5],
            residual: 0.0,
            iterations: 1,
            map_evaluations: 1,
            rhs_evaluations: 1,
            multipliers: [Multiplier::default(); 5],
            trivial_multiplier: None,
            max_nontrivial: 0.5,
            stable: converged,
            metrics: None,
            evidence: None,
        }
    }

    fn attempt(seed: SeedKind, z: SectionState, converged: bool) -> Attempt {
        Attempt { seed, out: Outcome::Done(fp(z, converged)) }
    }

    fn gait(dphi: f64) -> SectionState {
        SectionState { y_h: 0.95, vx: 1.0, vy: 0.0, phi: std::f64::consts::FRAC_PI_2, dphi }
    }

    #[test]
    fn same_gait_is_relative_to_the_scale() {
        let a = gait(0.1);
        assert!(same_gait(&a, &a));
        assert!(same_gait(&a, &SectionState { dphi: 0.1 + 5e-7, ..a }));
        assert!(!same_gait(&a, &SectionState { dphi: 0.1 + 5e-6, ..a }));
        // Relative to |z_i| above 1.
        let big = SectionState { vx: 10.0, ..a };
        assert!(same_gait(&big, &SectionState { vx: 10.0 + 5e-6, ..a }));
        assert!(!same_gait(&big, &SectionState { vx: 10.0 + 5e-5, ..a }));
    }

    #[test]
    fn distinct_gaits_get_a_row_each_and_duplicates_one() {
        // Two distinct gaits and a duplicate of the first (within 1e-9).
        let attempts = [
            attempt(SeedKind::Neighbour, gait(0.6), true),
            attempt(SeedKind::Paper, gait(0.8), true),
            attempt(SeedKind::Paper, gait(0.6 + 1e-9), true),
        ];
        assert_eq!(select_rows(&attempts), (vec![0, 1], 2));
        // A duplicate alone: one row, one gait.
        assert_eq!(select_rows(&attempts[..1]), (vec![0], 1));
        let dup = [attempt(SeedKind::Neighbour, gait(0.6), true), attempt(SeedKind::Paper, gait(0.6 + 1e-9), true)];
        assert_eq!(select_rows(&dup), (vec![0], 1));
    }

    #[test]
    fn failed_attempts_give_no_row_unless_nothing_converged() {
        let warm_failed = [attempt(SeedKind::Neighbour, gait(0.6), false), attempt(SeedKind::Paper, gait(0.8), true)];
        assert_eq!(select_rows(&warm_failed), (vec![1], 1));
        let none = [
            attempt(SeedKind::Neighbour, gait(0.6), false),
            Attempt { seed: SeedKind::Paper, out: Outcome::Panicked("boom".into()) },
        ];
        // The followed branch's failure is the point's row.
        assert_eq!(select_rows(&none), (vec![0], 0));
    }

    #[test]
    fn rows_carry_gait_and_n_gaits_in_order() {
        let pt = Point {
            id: 7,
            chunk: 1,
            hip: fmch_model::HipKind::Fmch,
            params: fmch_model::Params::default(),
            speed: 1.0,
        };
        let attempts = [attempt(SeedKind::Neighbour, gait(0.6), true), attempt(SeedKind::Paper, gait(0.8), true)];
        let mut t = TableBuilder::new(table::fixed_point_columns());
        let mut counts = Counts::default();
        point_rows(&mut t, &pt, &attempts, &mut counts);
        assert_eq!(t.rows(), 2);
        assert_eq!((counts.points, counts.ok, counts.stable, counts.several_gaits), (1, 1, 1, 1));
        let b = t.finish().unwrap();
        let ints = |name: &str| {
            b.column_by_name(name)
                .unwrap()
                .as_any()
                .downcast_ref::<arrow_array::Int64Array>()
                .unwrap()
                .values()
                .to_vec()
        };
        let strs = |name: &str| {
            let a = b.column_by_name(name).unwrap().as_any().downcast_ref::<arrow_array::StringArray>().unwrap();
            (0..a.len()).map(|i| a.value(i).to_string()).collect::<Vec<_>>()
        };
        assert_eq!(ints("point_id"), vec![7, 7]);
        assert_eq!(ints("gait"), vec![0, 1]);
        assert_eq!(ints("n_gaits"), vec![2, 2]);
        assert_eq!(strs("seed"), vec!["neighbour", "paper"]);
    }
}
