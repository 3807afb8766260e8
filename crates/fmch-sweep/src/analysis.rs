//! The analyses run at each point, and the rows they produce.
//!
//! A chunk is computed sequentially, in point order. At each point of
//! `fixed-points` the gait search of `fmch_poincare::search` runs with the
//! spec's `[seed]` (if any) and the gait followed from the previous point of
//! the chunk as its first seeds, then the walk from the paper's seed, the
//! drift and the seed grid. Rows therefore depend only on the chunk, never
//! on the thread that computed it.
//!
//! With `branches = "all"` ([`Branches::All`]) each distinct gait the
//! search finds ([`same_gait`]) becomes a row (`gait` 0, 1, ..., in the
//! order found); with `"follow"` only the followed one (the gait continued
//! from the neighbour, else the first found). A point without a gait has
//! one row that says what was tried.
//!
//! A panic inside the model or the solver at one point does not end an
//! overnight sweep: it is caught, and the point's row has status
//! `internal_error` with the panic message in `error`.

use crate::basin::{self, BasinMap, BasinSpec, GaitChoice, Robustness};
use crate::plan::{Plan, Point};
use crate::spec::{Analysis, Branches};
use crate::table::{self, TableBuilder};
use fmch_model::{MetricSet, Model, NoObserver, Phase, SectionState, SimOptions, walk_with};
use fmch_poincare::basin::{Critical, NAMED_DIRECTIONS, Settled};
use fmch_poincare::{FixedPoint, Formulation, FoundGait, GaitSearch, SearchOptions, SeedSource, search_gaits};
pub use fmch_poincare::{SAME_GAIT_TOL, same_gait};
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
    /// Cells (or samples) of the maps (basin only).
    #[serde(default)]
    pub cells: u64,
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
        self.cells += o.cells;
        for (k, v) in &o.failed {
            *self.failed.entry(k.clone()).or_default() += v;
        }
    }
    fn fail(&mut self, label: &str) {
        *self.failed.entry(label.to_string()).or_default() += 1;
    }
}

/// The columns of an analysis (with the columns of the spec's custom
/// robustness directions after the named ones).
pub fn columns(a: &Analysis) -> Vec<table::Column> {
    let (mut cols, robustness) = match a {
        Analysis::FixedPoints { robustness, .. } => (table::fixed_point_columns(), robustness.as_ref()),
        Analysis::Basin { robustness, .. } => (table::basin_columns(), robustness.as_ref()),
        Analysis::Survival { .. } => return table::survival_columns(),
    };
    if let Some(r) = robustness.filter(|r| !r.custom.is_empty()) {
        let at = cols.iter().position(|c| c.name == "crit_y_h_neg_failure").map_or(cols.len(), |i| i + 1);
        let names: Vec<&str> = r.custom.iter().map(|c| c.name.as_str()).collect();
        cols.splice(at..at, table::custom_robustness_columns(&names));
    }
    cols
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

/// A point's computation: done, refused as invalid, or panicked.
pub(crate) enum Outcome<T> {
    Done(T),
    Invalid(String),
    Panicked(String),
}

/// Runs `f`, catching an invalid-parameter error and a panic.
pub(crate) fn guarded<T>(f: impl FnOnce() -> Result<T, fmch_model::ParamError>) -> Outcome<T> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(v)) => Outcome::Done(v),
        Ok(Err(e)) => Outcome::Invalid(e.to_string()),
        Err(p) => Outcome::Panicked(panic_message(p)),
    }
}

/// The columns every table starts with: the point's identity, parameters
/// and grid indices ([`table::points_columns`] and the analyses' tables).
pub(crate) fn write_prefix(t: &mut TableBuilder, pt: &Point) {
    t.count("point_id", Some(pt.id));
    t.count("chunk_id", Some(pt.chunk));
    t.str("hip", Some(pt.hip.name()));
    t.str("leg", Some(pt.params.leg.name()));
    for name in fmch_model::PARAM_NAMES {
        t.f64(name, pt.params.get(name));
    }
    t.f64("speed", pt.speed);
    for (name, i) in table::AXIS_INDEX_NAMES.iter().zip(pt.axis_index) {
        t.count(name, i.map(u64::from));
    }
    t.count("i_sample", pt.sample_index.map(u64::from));
}

/// The five cells of a section state, under the column names `names`.
fn write_state(t: &mut TableBuilder, names: &[&str; 5], z: Option<&SectionState>) {
    let v = z.map(SectionState::to_array);
    for (k, name) in names.iter().enumerate() {
        t.f64(name, v.map(|v| v[k]));
    }
}

/// The columns of the last failed iterate.
const LAST_NAMES: [&str; 5] = ["last_y_h", "last_vx", "last_vy", "last_phi", "last_dphi"];
/// The multiplier columns, real and imaginary parts interleaved.
const MULT_NAMES: [[&str; 2]; 5] = [
    ["mult1_re", "mult1_im"],
    ["mult2_re", "mult2_im"],
    ["mult3_re", "mult3_im"],
    ["mult4_re", "mult4_im"],
    ["mult5_re", "mult5_im"],
];

/// The seeds a point's search starts from: the spec's `[seed]` (with the
/// point's speed) and the gait of the previous point of the chunk (with
/// the point's speed in the family formulation).
fn point_seeds(
    user: Option<&SectionState>,
    last: Option<(SectionState, Formulation)>,
    speed: f64,
) -> Vec<(SeedSource, SectionState)> {
    let mut seeds = Vec::new();
    if let Some(z) = user {
        seeds.push((SeedSource::User, SectionState { vx: speed, ..*z }));
    }
    match last {
        Some((z, Formulation::Family)) => seeds.push((SeedSource::Neighbour, SectionState { vx: speed, ..z })),
        Some((z, Formulation::Isolated)) => seeds.push((SeedSource::Neighbour, z)),
        None => {}
    }
    seeds
}

/// The gait a chunk follows to its next point: the one continued from the
/// neighbour when there is one, else the first found.
fn followed(search: &GaitSearch) -> Option<&FoundGait> {
    search.gaits.iter().find(|g| g.source == SeedSource::Neighbour).or(search.gaits.first())
}

/// The integrator options of the basin and robustness trajectories: the
/// spec's, with the tolerances of the search's walks (`rtol = atol =
/// max(walk_rtol, rtol)`, 1e-8 by default): these trajectories are
/// labelled by where they go, to a convergence tolerance of 1e-6 or
/// looser, not solved to Newton accuracy.
pub fn walk_sim(options: &fmch_poincare::FixedPointOptions) -> SimOptions {
    options.sim.loosened(options.walk_rtol)
}

/// Computes the rows of chunk `c` into `t`; `on_point` is called after
/// each point.
pub fn run_chunk(plan: &Plan<'_>, c: u64, t: &mut TableBuilder, counts: &mut Counts, on_point: &dyn Fn()) {
    let spec = plan.spec();
    match &spec.analysis {
        Analysis::FixedPoints { options, search, seed, branches, robustness, .. } => {
            let sopts = SearchOptions { fixed_point: *options, ..**search };
            let mut last: Option<(SectionState, Formulation)> = None;
            for id in plan.chunk_points(c) {
                let pt = plan.point(id);
                let seeds = point_seeds(seed.as_ref(), last, pt.speed);
                let out = guarded(|| search_gaits(&pt.params, pt.speed, &seeds, &sopts));
                if let Outcome::Done(s) = &out {
                    last = followed(s).map(|g| (g.fixed_point.z, g.fixed_point.formulation));
                } else {
                    last = None;
                }
                let sim = walk_sim(options);
                let rob = robustness.as_ref().map(|r| (r, &sim));
                point_rows(t, &pt, &out, *branches, rob, counts);
                on_point();
            }
        }
        Analysis::Basin { options, search, seed, basin, robustness } => {
            let sopts = SearchOptions { fixed_point: *options, ..**search };
            let mut last: Option<(SectionState, Formulation)> = None;
            for id in plan.chunk_points(c) {
                let pt = plan.point(id);
                let seeds = point_seeds(seed.as_ref(), last, pt.speed);
                let out = guarded(|| search_gaits(&pt.params, pt.speed, &seeds, &sopts));
                if let Outcome::Done(s) = &out {
                    last = followed(s).map(|g| (g.fixed_point.z, g.fixed_point.formulation));
                } else {
                    last = None;
                }
                basin_rows(t, &pt, &out, &walk_sim(options), basin, robustness.as_ref(), counts);
                on_point();
            }
        }
        Analysis::Survival { sim, steps, initial } => {
            for id in plan.chunk_points(c) {
                let pt = plan.point(id);
                let z0 = SectionState { vx: pt.speed, ..*initial };
                // The survival columns read only the step times and mean
                // speeds: no dense output (about half the work of a walk).
                let out = guarded(|| walk_with(&pt.params, sim, &z0, *steps, MetricSet::Events, &mut NoObserver));
                survival_row(t, &pt, &z0, *steps, &out, counts);
                on_point();
            }
        }
    }
}

/// The gaits of a search that become rows, in row (`gait`) order: all of
/// them (`branches = "all"`), or the followed one alone (`"follow"`).
fn row_gaits(s: &GaitSearch, branches: Branches) -> Vec<&FoundGait> {
    match branches {
        Branches::All => s.gaits.iter().collect(),
        Branches::Follow => followed(s).into_iter().collect(),
    }
}

/// The rows of one point and its tallies: a row per gait, or one row that
/// says what was tried.
pub(crate) fn point_rows(
    t: &mut TableBuilder,
    pt: &Point,
    out: &Outcome<GaitSearch>,
    branches: Branches,
    robustness: Option<(&Robustness, &SimOptions)>,
    counts: &mut Counts,
) {
    counts.points += 1;
    let s = match out {
        Outcome::Done(s) => s,
        Outcome::Invalid(msg) | Outcome::Panicked(msg) => {
            let status = if matches!(out, Outcome::Invalid(_)) { "invalid_params" } else { "internal_error" };
            counts.fail(status);
            fixed_point_row(t, pt, &Row { status, error: Some(msg), ..Row::default() });
            return;
        }
    };
    let gaits = row_gaits(s, branches);
    let n_gaits = gaits.len();
    if n_gaits == 0 {
        counts.fail(&failure_label(s));
        let best = s.best_attempt.as_ref();
        fixed_point_row(
            t,
            pt,
            &Row {
                status: s.outcome.name(),
                seed: best.map(|(src, _)| src.name()),
                formulation: best.map(|(_, fp)| fp.formulation.name()),
                residual: best.map(|(_, fp)| fp.residual),
                iterations: best.map(|(_, fp)| fp.iterations as u64),
                best_status: best.map(|(_, fp)| fp.status.name()),
                last: best.map(|(_, fp)| fp.z),
                failure: s.failure.map(|r| r.name()),
                steps_survived: Some(s.walk.steps_survived as u64),
                drift: Some(s.walk.speed_drift_per_step),
                search: Some(s),
                ..Row::default()
            },
        );
        return;
    }
    counts.ok += 1;
    if gaits.iter().any(|g| g.fixed_point.stable) {
        counts.stable += 1;
    }
    if n_gaits > 1 {
        counts.several_gaits += 1;
    }
    let model = Model::new(&pt.params);
    for (k, g) in gaits.iter().enumerate() {
        let fp = &g.fixed_point;
        let critical = robustness.map(|(r, sim)| {
            match guarded(|| Ok(basin::robustness(&model, sim, &fp.z, r, pt.params.l0, pt.params.g))) {
                Outcome::Done(c) => Ok((r, c)),
                Outcome::Invalid(e) | Outcome::Panicked(e) => Err(e),
            }
        });
        let (critical, error) = match critical {
            Some(Ok(c)) => (Some(c), None),
            Some(Err(e)) => (None, Some(format!("robustness: {e}"))),
            None => (None, None),
        };
        fixed_point_row(
            t,
            pt,
            &Row {
                status: fp.status.name(),
                seed: Some(g.source.name()),
                gait: k,
                n_gaits,
                formulation: Some(fp.formulation.name()),
                gait_state: Some(fp.z),
                residual: Some(fp.residual),
                iterations: Some(fp.iterations as u64),
                fixed_point: Some(fp),
                search: Some(s),
                critical: critical.as_ref().map(|(r, c)| (*r, c.as_slice())),
                error: error.as_deref(),
                ..Row::default()
            },
        );
    }
}

/// The tally label of a point without a gait: the failure reason when one
/// is known, else the outcome (`exhausted`, `no_step`).
fn failure_label(s: &GaitSearch) -> String {
    s.failure.map_or(s.outcome.name(), |r| r.name()).to_string()
}

/// The cells of one fixed-point row; `None` is null.
#[derive(Default)]
struct Row<'a> {
    status: &'a str,
    seed: Option<&'a str>,
    gait: usize,
    n_gaits: usize,
    formulation: Option<&'a str>,
    gait_state: Option<SectionState>,
    residual: Option<f64>,
    iterations: Option<u64>,
    /// A converged solve: multipliers, stability, metrics.
    fixed_point: Option<&'a FixedPoint>,
    failure: Option<&'a str>,
    steps_survived: Option<u64>,
    drift: Option<f64>,
    best_status: Option<&'a str>,
    last: Option<SectionState>,
    search: Option<&'a GaitSearch>,
    /// Critical perturbations, in the order of the robustness directions.
    critical: Option<(&'a Robustness, &'a [Critical])>,
    error: Option<&'a str>,
}

/// Writes one row of the `fixed-points` table, in the column order of
/// [`table::fixed_point_columns`].
fn fixed_point_row(t: &mut TableBuilder, pt: &Point, r: &Row<'_>) {
    write_prefix(t, pt);
    t.str("status", Some(r.status));
    t.str("seed", r.seed);
    t.count("gait", Some(r.gait as u64));
    t.count("n_gaits", Some(r.n_gaits as u64));
    t.str("formulation", r.formulation);
    write_state(t, &SectionState::NAMES, r.gait_state.as_ref());
    t.f64("residual", r.residual);
    t.count("iterations", r.iterations);
    let fp = r.fixed_point;
    for (k, [re, im]) in MULT_NAMES.iter().enumerate() {
        t.f64(re, fp.map(|f| f.multipliers[k].re));
        t.f64(im, fp.map(|f| f.multipliers[k].im));
    }
    let trivial = fp.and_then(|f| f.trivial_multiplier);
    t.f64("trivial_re", trivial.map(|m| m.re));
    t.f64("trivial_im", trivial.map(|m| m.im));
    t.f64("trivial_deviation", fp.and_then(|f| f.trivial_deviation));
    t.bool("trivial_suspect", fp.and_then(|f| f.trivial_deviation.map(|_| f.trivial_suspect)));
    t.f64("max_nontrivial", fp.map(|f| f.max_nontrivial));
    t.bool("stable", fp.map(|f| f.stable));
    match fp.and_then(|f| f.metrics.as_ref()) {
        Some(m) => {
            for (v, name) in m.values().into_iter().zip(table::METRICS) {
                t.f64(name.0, v);
            }
        }
        None => table::METRICS.iter().for_each(|m| t.f64(m.0, None)),
    }
    t.str("descriptors_failure", fp.and_then(|f| f.metrics_failure).map(|f| f.name()));
    t.str("failure_reason", r.failure);
    t.count("steps_survived", r.steps_survived);
    t.f64("speed_drift_per_step", r.drift);
    t.str("best_status", r.best_status);
    write_state(t, &LAST_NAMES, r.last.as_ref());
    let e = r.search.map(|s| s.effort);
    t.count("seeds_tried", e.map(|e| e.seeds as u64));
    t.count("neighbours_tried", e.map(|e| e.neighbours as u64));
    t.count("newton_starts", e.map(|e| e.newton_starts as u64));
    t.count("map_evaluations", e.map(|e| e.map_evaluations as u64));
    t.count("rhs_evaluations", e.map(|e| e.rhs_evaluations));
    write_critical(t, r.critical);
    t.nulls_until("error");
    t.str("error", r.error);
    t.end_row();
}

/// The robustness cells (`crit_<d>`, `crit_<d>_failure` for every named
/// direction; null where not computed).
fn write_critical(t: &mut TableBuilder, critical: Option<(&Robustness, &[Critical])>) {
    let fail = |c: &Critical| c.failure.map_or("none", |f| f.name());
    for (name, _) in NAMED_DIRECTIONS {
        let c = critical.and_then(|(r, c)| r.directions.iter().position(|d| d.0 == name).map(|i| &c[i]));
        t.f64(&format!("crit_{name}"), c.and_then(|c| c.size));
        t.str(&format!("crit_{name}_failure"), c.map(fail));
    }
    // Custom directions follow the named ones in the results, in spec order;
    // a row without results (no gait) leaves them to the caller's
    // `nulls_until` (their columns exist only when the spec has them).
    if let Some((r, c)) = critical {
        for (i, d) in r.custom.iter().enumerate() {
            let c = c.get(r.directions.len() + i);
            t.f64(&format!("crit_custom_{}", d.name), c.and_then(|c| c.size));
            t.str(&format!("crit_custom_{}_failure", d.name), c.map(fail));
        }
    }
}

/// The cells of the point columns of a basin row.
struct BasinHead<'a> {
    status: &'a str,
    failure: Option<&'a str>,
    n_gaits: Option<usize>,
    gait: Option<(usize, &'a FoundGait)>,
    critical: Option<(&'a Robustness, &'a [Critical])>,
}

fn basin_head(t: &mut TableBuilder, pt: &Point, h: &BasinHead<'_>) {
    write_prefix(t, pt);
    t.str("status", Some(h.status));
    t.str("failure_reason", h.failure);
    t.count("n_gaits", h.n_gaits.map(|n| n as u64));
    t.count("gait", h.gait.map(|g| g.0 as u64));
    t.str("seed", h.gait.map(|g| g.1.source.name()));
    let fp = h.gait.map(|g| &g.1.fixed_point);
    write_state(t, &GAIT_NAMES, fp.map(|f| &f.z));
    t.f64("gait_max_nontrivial", fp.map(|f| f.max_nontrivial));
    t.bool("gait_stable", fp.map(|f| f.stable));
    write_critical(t, h.critical);
    t.nulls_until("basin_x_name");
}

/// A basin row without a map: the point's columns, then its error.
fn basin_failure_row(t: &mut TableBuilder, pt: &Point, h: &BasinHead<'_>, error: Option<&str>) {
    basin_head(t, pt, h);
    t.nulls_until("error");
    t.str("error", error);
    t.end_row();
}

/// The rows of one basin point and its tallies: a row per cell of the map
/// around the chosen gait, or one row that says why there is no map.
pub(crate) fn basin_rows(
    t: &mut TableBuilder,
    pt: &Point,
    out: &Outcome<GaitSearch>,
    sim: &SimOptions,
    spec: &BasinSpec,
    robustness: Option<&Robustness>,
    counts: &mut Counts,
) {
    counts.points += 1;
    let head = |status| BasinHead { status, failure: None, n_gaits: None, gait: None, critical: None };
    let s = match out {
        Outcome::Done(s) => s,
        Outcome::Invalid(msg) | Outcome::Panicked(msg) => {
            let status = if matches!(out, Outcome::Invalid(_)) { "invalid_params" } else { "internal_error" };
            counts.fail(status);
            basin_failure_row(t, pt, &head(status), Some(msg));
            return;
        }
    };
    let n_gaits = Some(s.gaits.len());
    if s.gaits.is_empty() {
        counts.fail(&failure_label(s));
        let h = BasinHead { failure: s.failure.map(|r| r.name()), n_gaits, ..head(s.outcome.name()) };
        basin_failure_row(t, pt, &h, None);
        return;
    }
    let chosen = match spec.gait {
        GaitChoice::Best => s.gaits_stable_first().first().copied(),
        GaitChoice::Index(k) => s.gaits.get(k),
    };
    let Some(g) = chosen else {
        counts.fail("no_such_gait");
        let msg = format!(
            "the spec's basin.gait asks for gait {}; the search found {} (indices 0 to {})",
            match spec.gait {
                GaitChoice::Index(k) => k,
                GaitChoice::Best => 0,
            },
            s.gaits.len(),
            s.gaits.len() - 1
        );
        basin_failure_row(t, pt, &BasinHead { n_gaits, ..head("no_such_gait") }, Some(&msg));
        return;
    };
    let index = s.gaits.iter().position(|x| std::ptr::eq(x, g)).unwrap_or(0);
    let z = g.fixed_point.z;
    let gait = Some((index, g));
    if let Some(off) = spec.map.lowest_y_h_offset()
        && z.y_h + off <= 0.0
    {
        counts.fail("invalid_map");
        let msg = format!(
            "the map puts the hip at or below the ground: the gait's y_h is {:.6} m and the lowest cell starts at \
             y_h = {:.6} m; narrow the y_h range of [basin]",
            z.y_h,
            z.y_h + off
        );
        basin_failure_row(t, pt, &BasinHead { n_gaits, gait, ..head("invalid_map") }, Some(&msg));
        return;
    }
    let model = Model::new(&pt.params);
    let work = guarded(|| {
        let critical = robustness.map(|r| basin::robustness(&model, sim, &z, r, pt.params.l0, pt.params.g));
        Ok((critical, basin::run_map(&model, sim, &z, spec)))
    });
    let (critical, map) = match work {
        Outcome::Done(v) => v,
        Outcome::Invalid(msg) | Outcome::Panicked(msg) => {
            counts.fail("internal_error");
            basin_failure_row(t, pt, &BasinHead { n_gaits, gait, ..head("internal_error") }, Some(&msg));
            return;
        }
    };
    counts.ok += 1;
    counts.cells += map.cells.len() as u64;
    if g.fixed_point.stable {
        counts.stable += 1;
    }
    let h = BasinHead { n_gaits, gait, critical: robustness.zip(critical.as_deref()), ..head("ok") };
    let za = z.to_array();
    let (names, axes) = match &spec.map {
        BasinMap::Grid { x, y, .. } => ([Some(x.coord), Some(y.coord)], Some((x, y))),
        BasinMap::Sample(smp) => ([smp.dims.first().map(|d| d.0), smp.dims.get(1).map(|d| d.0)], None),
    };
    for cell in &map.cells {
        basin_head(t, pt, &h);
        let start = cell.start.to_array();
        t.str("basin_x_name", names[0].map(|k| basin::COORDS[k]));
        t.f64("basin_x", names[0].map(|k| start[k]));
        t.str("basin_y_name", names[1].map(|k| basin::COORDS[k]));
        t.f64("basin_y", names[1].map(|k| start[k]));
        t.f64("gait_x", names[0].map(|k| za[k]));
        t.f64("gait_y", names[1].map(|k| za[k]));
        t.f64("cell_dx", axes.map(|(x, _)| x.width_at(cell.level)));
        t.f64("cell_dy", axes.map(|(_, y)| y.width_at(cell.level)));
        t.count("level", axes.map(|_| u64::from(cell.level)));
        t.count("i_cell_x", axes.map(|_| cell.ix));
        t.count("i_cell_y", axes.map(|_| cell.iy));
        t.count("i_cell", cell.sample);
        t.f64("weight", cell.weight);
        write_state(t, &START_NAMES, Some(&cell.start));
        let st = &cell.settling;
        t.str("label", Some(st.outcome.name()));
        t.count("steps", Some(st.steps as u64));
        t.f64("settled_speed", (st.outcome == Settled::Converged).then_some(st.last.vx));
        write_state(t, &FINAL_NAMES, Some(&st.last));
        t.str("error", None);
        t.end_row();
    }
}

const GAIT_NAMES: [&str; 5] = ["gait_y_h", "gait_vx", "gait_vy", "gait_phi", "gait_dphi"];
const START_NAMES: [&str; 5] = ["start_y_h", "start_vx", "start_vy", "start_phi", "start_dphi"];
const FINAL_NAMES: [&str; 5] = ["final_y_h", "final_vx", "final_vy", "final_phi", "final_dphi"];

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
            t.str("status", Some(status));
            t.nulls_until("error");
            t.str("error", Some(msg));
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
    t.str("status", Some(if failure.is_none() && n == steps { "survived" } else { "failed" }));
    t.count("steps_survived", Some(n as u64));
    t.str("failure_reason", failure.map(|f| f.reason.name()));
    t.str("failure_phase", failure.map(|f| phase_name(f.phase)));
    let last = w.last_state(z0);
    write_state(t, &SectionState::NAMES, Some(&last));
    let (dist, time) = w
        .steps
        .iter()
        .fold((0.0, 0.0), |(d, tt), s| (d + s.metrics.mean_speed * s.metrics.step_time, tt + s.metrics.step_time));
    t.f64("mean_speed", (n > 0).then(|| dist / time));
    t.f64("speed_drift_per_step", (n > 0).then(|| (last.vx - z0.vx) / n as f64));
    t.count("rhs_evaluations", Some(w.stats.rhs_evals));
    t.count("integrator_steps", Some(w.stats.accepted + w.stats.rejected));
    t.str("error", None);
    t.end_row();
}

#[cfg(test)]
mod tests {
    use super::*;
    use arrow_array::Array;
    use fmch_poincare::{Multiplier, NewtonStatus, NoFixedPointEvidence, SearchEffort, SearchOutcome};

    #[test]
    fn refused_and_panicked_points_get_whole_rows() {
        // The rows of points the model refused or that panicked, in both
        // analyses: every column named and filled (nulls where nothing is
        // known), the status and the message in `error`.
        let pt = pt();
        let mut t = TableBuilder::new(table::survival_columns());
        let mut c = Counts::default();
        survival_row(&mut t, &pt, &SectionState::default(), 3, &Outcome::Invalid("k_n: bad".into()), &mut c);
        survival_row(&mut t, &pt, &SectionState::default(), 3, &Outcome::Panicked("boom".into()), &mut c);
        let b = t.finish().unwrap();
        let col =
            |n: &str| b.column_by_name(n).unwrap().as_any().downcast_ref::<arrow_array::StringArray>().unwrap().clone();
        assert_eq!((col("status").value(0), col("status").value(1)), ("invalid_params", "internal_error"));
        assert_eq!((col("error").value(0), col("error").value(1)), ("k_n: bad", "boom"));
        assert_eq!(b.column_by_name("steps_survived").unwrap().null_count(), 2);
        assert_eq!(c.failed.get("invalid_params"), Some(&1));
    }

    /// A synthetic converged solve at `z`.
    fn fp(z: SectionState, stable: bool) -> FixedPoint {
        FixedPoint {
            status: NewtonStatus::Converged,
            formulation: Formulation::Family,
            z,
            residuals: [0.0; 5],
            residual: 0.0,
            iterations: 1,
            map_evaluations: 1,
            rhs_evaluations: 1,
            multipliers: [Multiplier::default(); 5],
            trivial_multiplier: None,
            trivial_index: None,
            trivial_deviation: None,
            trivial_suspect: false,
            max_nontrivial: 0.5,
            stable,
            metrics: None,
            metrics_failure: None,
            evidence: None,
        }
    }

    fn gait(dphi: f64) -> SectionState {
        SectionState { y_h: 0.95, vx: 1.0, vy: 0.0, phi: std::f64::consts::FRAC_PI_2, dphi }
    }

    fn search(gaits: Vec<FoundGait>) -> GaitSearch {
        GaitSearch {
            speed: 1.0,
            outcome: if gaits.is_empty() { SearchOutcome::Exhausted } else { SearchOutcome::Found },
            gaits,
            best_attempt: None,
            walk: NoFixedPointEvidence { steps_survived: 3, failure: None, speed_drift_per_step: f64::NAN },
            failure: None,
            effort: SearchEffort {
                seeds: 7,
                neighbours: 1,
                screened_out: 2,
                duplicates: 0,
                newton_starts: 4,
                map_evaluations: 9,
                rhs_evaluations: 99,
            },
            profile: Default::default(),
        }
    }

    fn pt() -> Point {
        Point {
            id: 7,
            chunk: 1,
            hip: fmch_model::HipKind::Fmch,
            params: fmch_model::Params::default(),
            speed: 1.0,
            axis_index: [None; crate::plan::N_VARIABLES],
            sample_index: None,
        }
    }

    #[test]
    fn the_followed_gait_is_the_neighbours_else_the_first() {
        let g = |src, d, st| FoundGait { source: src, fixed_point: fp(gait(d), st) };
        let s = search(vec![g(SeedSource::Walk, 0.6, false), g(SeedSource::Neighbour, 0.8, true)]);
        assert_eq!(followed(&s).unwrap().fixed_point.z.dphi, 0.8);
        assert_eq!(row_gaits(&s, Branches::Follow).len(), 1);
        assert_eq!(row_gaits(&s, Branches::All).len(), 2);
        let s = search(vec![g(SeedSource::Grid, 0.3, false), g(SeedSource::Walk, 0.6, false)]);
        assert_eq!(followed(&s).unwrap().fixed_point.z.dphi, 0.3);
        assert!(followed(&search(vec![])).is_none());
    }

    #[test]
    fn seeds_take_the_points_speed() {
        let user = SectionState { vx: 5.0, ..gait(0.1) };
        let s = point_seeds(Some(&user), Some((gait(0.2), Formulation::Family)), 0.7);
        assert_eq!(s.len(), 2);
        assert_eq!((s[0].0, s[0].1.vx, s[0].1.dphi), (SeedSource::User, 0.7, 0.1));
        assert_eq!((s[1].0, s[1].1.vx, s[1].1.dphi), (SeedSource::Neighbour, 0.7, 0.2));
        // The isolated formulation keeps the neighbour's own speed.
        let s = point_seeds(None, Some((gait(0.2), Formulation::Isolated)), 0.7);
        assert_eq!((s.len(), s[0].1.vx), (1, 1.0));
    }

    #[test]
    fn rows_carry_gait_seed_and_effort_and_failures_no_gait_state() {
        let g = |src, d| FoundGait { source: src, fixed_point: fp(gait(d), true) };
        let mut t = TableBuilder::new(table::fixed_point_columns());
        let mut counts = Counts::default();
        let s = search(vec![g(SeedSource::Neighbour, 0.6), g(SeedSource::Grid, 0.8)]);
        point_rows(&mut t, &pt(), &Outcome::Done(s), Branches::All, None, &mut counts);
        assert_eq!((counts.points, counts.ok, counts.stable, counts.several_gaits), (1, 1, 1, 1));
        // A point without a gait: one row, no state in y_h.., the tally
        // labelled by the outcome.
        point_rows(&mut t, &pt(), &Outcome::Done(search(vec![])), Branches::All, None, &mut counts);
        assert_eq!(counts.failed.get("exhausted"), Some(&1));
        assert_eq!(t.rows(), 3);
        let b = t.finish().unwrap();
        let ints = |name: &str| {
            let a = b.column_by_name(name).unwrap().as_any().downcast_ref::<arrow_array::Int64Array>().unwrap();
            (0..a.len()).map(|i| a.is_valid(i).then(|| a.value(i))).collect::<Vec<_>>()
        };
        let strs = |name: &str| {
            let a = b.column_by_name(name).unwrap().as_any().downcast_ref::<arrow_array::StringArray>().unwrap();
            (0..a.len()).map(|i| a.is_valid(i).then(|| a.value(i).to_string())).collect::<Vec<_>>()
        };
        let floats = |name: &str| {
            let a = b.column_by_name(name).unwrap().as_any().downcast_ref::<arrow_array::Float64Array>().unwrap();
            (0..a.len()).map(|i| a.is_valid(i).then(|| a.value(i))).collect::<Vec<_>>()
        };
        assert_eq!(ints("gait"), vec![Some(0), Some(1), Some(0)]);
        assert_eq!(ints("n_gaits"), vec![Some(2), Some(2), Some(0)]);
        assert_eq!(strs("seed"), vec![Some("neighbour".into()), Some("grid".into()), None]);
        assert_eq!(strs("status"), vec![Some("converged".into()), Some("converged".into()), Some("exhausted".into())]);
        assert_eq!(floats("dphi"), vec![Some(0.6), Some(0.8), None]);
        assert_eq!(ints("seeds_tried"), vec![Some(7); 3]);
        assert_eq!(ints("newton_starts"), vec![Some(4); 3]);
        // NaN drift is null, never NaN.
        assert_eq!(floats("speed_drift_per_step")[2], None);
        let st = b.column_by_name("stable").unwrap();
        assert!(st.is_valid(0) && st.is_null(2));
    }
}
