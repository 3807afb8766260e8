//! The output tables: one schema per analysis, every column with its unit
//! and meaning, and a row builder that turns rows into Arrow record batches.
//!
//! The schema does not depend on the spec: every sweep of an analysis has
//! the same columns (every model parameter, swept or not), so folders of
//! different sweeps can be queried together.

use crate::error::SweepError;
use arrow_array::{ArrayRef, BooleanArray, Float64Array, Int64Array, RecordBatch, StringArray};
use arrow_schema::{DataType, Field, Schema, SchemaRef};
use fmch_model::PARAM_NAMES;
use std::collections::HashMap;
use std::sync::Arc;

/// The value type of a column.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// 64-bit float.
    F64,
    /// 64-bit signed integer.
    I64,
    /// UTF-8 text.
    Str,
    /// Boolean.
    Bool,
}

impl Kind {
    pub(crate) fn data_type(self) -> DataType {
        match self {
            Kind::F64 => DataType::Float64,
            Kind::I64 => DataType::Int64,
            Kind::Str => DataType::Utf8,
            Kind::Bool => DataType::Boolean,
        }
    }
    /// Name in the docs.
    pub fn name(self) -> &'static str {
        match self {
            Kind::F64 => "f64",
            Kind::I64 => "i64",
            Kind::Str => "string",
            Kind::Bool => "bool",
        }
    }
}

/// One column of an output table.
#[derive(Debug, Clone, PartialEq)]
pub struct Column {
    /// Column name.
    pub name: String,
    /// Value type.
    pub kind: Kind,
    /// Whether it may be null.
    pub nullable: bool,
    /// Unit (`-` for none).
    pub unit: &'static str,
    /// Meaning.
    pub doc: &'static str,
}

fn col(name: impl Into<String>, kind: Kind, nullable: bool, unit: &'static str, doc: &'static str) -> Column {
    Column { name: name.into(), kind, nullable, unit, doc }
}

/// Unit and meaning of a model parameter column, from the parameter's
/// declaration ([`fmch_model::PARAMS`]); `("-", "model parameter")` for a
/// name that is not a parameter.
pub fn param_unit(name: &str) -> (&'static str, &'static str) {
    fmch_model::param_info(name).map_or(("-", "model parameter"), |p| (p.unit, p.doc))
}

/// The StepMetrics fields, in order, with units and meanings.
pub const METRICS: [(&str, &str, &str); 20] = [
    ("step_length", "m", "distance between the feet x_B - x_A"),
    ("step_time", "s", "section to section time"),
    ("t_touchdown", "s", "time from the section to touchdown"),
    ("ds_time", "s", "double support duration"),
    ("ds_fraction", "-", "ds_time / step_time"),
    ("mean_speed", "m/s", "CoM displacement over step time"),
    ("touchdown_angle", "rad", "leading leg angle from the horizontal at touchdown"),
    ("peak_force_a", "N", "peak spring force of the trailing leg"),
    ("peak_force_b", "N", "peak spring force of the leading leg"),
    ("peak_grf_y", "N", "peak total vertical GRF"),
    ("peak_torque_a", "N m", "peak |hip torque| of the trailing leg"),
    ("peak_torque_b", "N m", "peak |hip torque| of the leading leg"),
    ("peak_torque_total", "N m", "peak |total hip torque| on the trunk"),
    ("phi_min", "rad", "smallest trunk angle"),
    ("phi_max", "rad", "largest trunk angle"),
    ("hip_work", "J", "net work of both hips over the step"),
    ("hip_work_positive", "J", "positive hip work"),
    ("hip_work_negative", "J", "negative hip work (<= 0)"),
    ("torque_jump_td", "N m", "jump of the hip torque at touchdown (landing leg's torque just after; 0 for FMCH)"),
    ("torque_jump_to", "N m", "jump of the hip torque at takeoff (leaving leg's torque just before; 0 for FMCH)"),
];

/// The grid index columns `i_<variable>`, in the order of
/// [`crate::spec::variable_names`] (the parameters' declaration, then
/// `speed`). Built once, on first use: Rust cannot join the declared names
/// with `i_` at compile time, and the table builder's cells want
/// `&'static str` names, so each name is allocated once and kept (16 small
/// strings for the life of the process).
pub static AXIS_INDEX_NAMES: std::sync::LazyLock<[&str; crate::plan::N_VARIABLES]> = std::sync::LazyLock::new(|| {
    let mut names = crate::spec::variable_names();
    std::array::from_fn(|_| {
        let v = names.next().unwrap_or_default();
        &*Box::leak(format!("i_{v}").into_boxed_str())
    })
});

fn prefix() -> Vec<Column> {
    let mut c = vec![
        col("point_id", Kind::I64, false, "-", "canonical index of the point (row-major over hip, sample, axes)"),
        col("chunk_id", Kind::I64, false, "-", "chunk of consecutive points along the fastest axis"),
        col("hip", Kind::Str, false, "-", "hip controller: fmch, fmch_general, linear, vpp, none"),
        col("leg", Kind::Str, false, "-", "leg placement: vbla or fixed_angle"),
    ];
    for p in PARAM_NAMES {
        let (unit, doc) = param_unit(p);
        c.push(col(p, Kind::F64, false, unit, doc));
    }
    c.push(col("speed", Kind::F64, false, "m/s", "section speed x' asked for (the seed's vx)"));
    for name in *AXIS_INDEX_NAMES {
        c.push(col(
            name,
            Kind::I64,
            true,
            "-",
            "index (from 0) of the point's value on this grid axis; null when the variable is not a grid axis of the \
             point's controller",
        ));
    }
    c.push(col(
        "i_sample",
        Kind::I64,
        true,
        "-",
        "index (from 0) of the point in the spec's [sample]; null without one",
    ));
    c
}

fn state(final_doc: bool) -> Vec<Column> {
    let d: [&'static str; 5] = if final_doc {
        [
            "hip height y_h at the last section reached",
            "CoM horizontal velocity x' at the last section",
            "CoM vertical velocity y' at the last section",
            "trunk angle phi at the last section",
            "trunk angular velocity phi' at the last section",
        ]
    } else {
        [
            "gait: hip height y_h at mid-stance (last iterate when not converged)",
            "gait: CoM horizontal velocity x' at mid-stance",
            "gait: CoM vertical velocity y' at mid-stance",
            "gait: trunk angle phi from the horizontal at mid-stance",
            "gait: trunk angular velocity phi' at mid-stance",
        ]
    };
    vec![
        col("y_h", Kind::F64, true, "m", d[0]),
        col("vx", Kind::F64, true, "m/s", d[1]),
        col("vy", Kind::F64, true, "m/s", d[2]),
        col("phi", Kind::F64, true, "rad", d[3]),
        col("dphi", Kind::F64, true, "rad/s", d[4]),
    ]
}

/// The five section-state columns `<prefix>_y_h` ... `<prefix>_dphi`
/// (nullable f64, in their units), all with the meaning `doc`.
fn prefixed_state(prefix: &str, doc: &'static str) -> impl Iterator<Item = Column> {
    fmch_model::SectionState::NAMES
        .into_iter()
        .enumerate()
        .map(move |(k, name)| col(format!("{prefix}_{name}"), Kind::F64, true, crate::basin::coord_unit(k), doc))
}

/// The columns of `_points.parquet`, the per-point summary of a
/// `fixed-points` sweep (one row per point, however many gaits it has).
pub fn points_columns() -> Vec<Column> {
    let mut c = prefix();
    c.extend(<crate::points::PointsRow as crate::rows::Row>::columns());
    c
}

/// The columns of the `fixed-points` table, in order.
pub fn fixed_point_columns() -> Vec<Column> {
    let mut c = prefix();
    c.push(col(
        "status",
        Kind::Str,
        false,
        "-",
        "converged (a gait); exhausted (no gait: the search tried its seeds and no Newton solve converged) or \
         no_step (no gait: no seed survived one step); invalid_params or internal_error (see error)",
    ));
    c.push(col(
        "seed",
        Kind::Str,
        true,
        "-",
        "Newton start of this gait (or of the best failed attempt): user ([seed]), neighbour (previous point of \
         the chunk), flood (a grid neighbour's gait, after the first pass), walk (paper seed walked seed_steps), \
         drift (a drifting walk's family continued in speed), grid (the seed grid)",
    ));
    c.push(col(
        "gait",
        Kind::I64,
        false,
        "-",
        "index of this gait within the point (0, 1, ...; rows sorted by point_id, gait); 0 on a point with none",
    ));
    c.push(col(
        "n_gaits",
        Kind::I64,
        false,
        "-",
        "distinct converged gaits found at the point (rows of the point, or 0 and one failure row)",
    ));
    c.push(col("formulation", Kind::Str, true, "-", "family (speed fixed, 4 unknowns) or isolated (5 unknowns)"));
    c.extend(state(false));
    c.push(col(
        "residual",
        Kind::F64,
        true,
        "-",
        "max |P(z) - z| (mixed units of z); of the best attempt when no gait",
    ));
    c.push(col("iterations", Kind::I64, true, "-", "Newton iterations"));
    const RE: [&str; 5] = [
        "real part of multiplier 1 (by decreasing modulus; null unless converged)",
        "real part of multiplier 2",
        "real part of multiplier 3",
        "real part of multiplier 4",
        "real part of multiplier 5",
    ];
    for (k, doc) in RE.iter().enumerate() {
        c.push(col(format!("mult{}_re", k + 1), Kind::F64, true, "-", doc));
        c.push(col(format!("mult{}_im", k + 1), Kind::F64, true, "-", "imaginary part of the same multiplier"));
    }
    c.push(col("trivial_re", Kind::F64, true, "-", "real part of the multiplier along the speed family (about 1)"));
    c.push(col("trivial_im", Kind::F64, true, "-", "imaginary part of the trivial multiplier"));
    c.push(col("trivial_deviation", Kind::F64, true, "-", "|trivial multiplier - 1| (family formulation)"));
    c.push(col(
        "trivial_suspect",
        Kind::Bool,
        true,
        "-",
        "trivial_deviation > 1e-6: the stability verdict then counts all five multipliers",
    ));
    c.push(col("max_nontrivial", Kind::F64, true, "-", "largest modulus of the other multipliers"));
    c.push(col("stable", Kind::Bool, true, "-", "max_nontrivial < 1 - stability_margin; null when no gait"));
    for (name, unit, doc) in METRICS {
        c.push(col(name, Kind::F64, true, unit, doc));
    }
    c.push(col(
        "descriptors_failure",
        Kind::Str,
        true,
        "-",
        "a gait whose descriptor step (one walked step from it) failed: why (FailureReason name; the descriptors \
         are then null); null otherwise",
    ));
    c.push(col(
        "failure_reason",
        Kind::Str,
        true,
        "-",
        "no gait: the model failure that best explains it (the best attempt's failed step, else what ended the \
         paper seed's walk, else the commonest first-step failure of the seed grid): fmch_model FailureReason name",
    ));
    c.push(col(
        "steps_survived",
        Kind::I64,
        true,
        "-",
        "no gait: steps the paper seed's walk survived (up to probe_steps)",
    ));
    c.push(col("speed_drift_per_step", Kind::F64, true, "m/s", "no gait: mean change of vx per step of that walk"));
    c.push(col(
        "best_status",
        Kind::Str,
        true,
        "-",
        "no gait: how the best failed Newton solve ended: max_iterations, singular, line_search_failed, \
         abandoned, step_failed",
    ));
    c.extend(prefixed_state("last", "no gait: the best failed solve's last iterate"));
    c.push(col("seeds_tried", Kind::I64, true, "-", "seed states the search considered at the point"));
    c.push(col("neighbours_tried", Kind::I64, true, "-", "of them, gaits of neighbouring points (chunk and flood)"));
    c.push(col("newton_starts", Kind::I64, true, "-", "Newton solves started at the point"));
    c.push(col(
        "map_evaluations",
        Kind::I64,
        true,
        "-",
        "step-map evaluations of the point's search, seeding included",
    ));
    c.push(col("rhs_evaluations", Kind::I64, true, "-", "right-hand-side evaluations of the integrator"));
    c.extend(robustness_columns());
    c.push(col("error", Kind::Str, true, "-", "message for invalid_params or internal_error"));
    c
}

/// The robustness columns: per named direction `d` of
/// [`fmch_poincare::basin::NAMED_DIRECTIONS`], `crit_<d>` and
/// `crit_<d>_failure`.
pub fn robustness_columns() -> Vec<Column> {
    let mut c = Vec::new();
    for (name, _) in fmch_poincare::basin::NAMED_DIRECTIONS {
        let (unit, doc) = match name {
            "dphi_pos" => (
                "rad/s",
                "robustness: smallest trunk-rate kick +dphi at the section after which the gait fails within \
                 [robustness] steps (scan, then bisection to rtol); null when none up to max_dphi, or not computed",
            ),
            "dphi_neg" => ("rad/s", "robustness: the same for a kick -dphi (size > 0)"),
            "vx_pos" => ("m/s", "robustness: the same for a forward push +vx"),
            "vx_neg" => ("m/s", "robustness: the same for a backward push -vx (size > 0)"),
            "y_h_pos" => ("m", "robustness: the same for a hip-height raise +y_h"),
            _ => ("m", "robustness: the same for a hip-height drop -y_h (size > 0)"),
        };
        c.push(col(format!("crit_{name}"), Kind::F64, true, unit, doc));
        c.push(col(
            format!("crit_{name}_failure"),
            Kind::Str,
            true,
            "-",
            "how the walk at that size failed (FailureReason name); `none` when nothing up to the max failed; null \
             when not computed",
        ));
    }
    c
}

/// The columns of custom robustness directions: `crit_custom_<name>` and
/// `crit_custom_<name>_failure` per name.
pub fn custom_robustness_columns(names: &[&str]) -> Vec<Column> {
    let mut c = Vec::new();
    for name in names {
        c.push(col(
            format!("crit_custom_{name}"),
            Kind::F64,
            true,
            "-",
            "robustness: smallest size (scaled section coordinates y_h/l0, vx/sqrt(g l0), vy/sqrt(g l0), phi, \
             dphi/sqrt(g/l0); unit direction) of a perturbation along the spec's [[robustness.custom]] direction of \
             this name that makes the gait fail; null when none up to its max",
        ));
        c.push(col(
            format!("crit_custom_{name}_failure"),
            Kind::Str,
            true,
            "-",
            "how the walk at that size failed; `none` when nothing up to the max failed",
        ));
    }
    c
}

/// Where a trajectory went, the columns of a basin cell after the point's.
fn basin_cell_columns() -> Vec<Column> {
    let mut c = vec![
        col(
            "basin_x_name",
            Kind::Str,
            true,
            "-",
            "section coordinate of the map's first axis (grid), or the first sampled one",
        ),
        col("basin_x", Kind::F64, true, "coord", "its value at the cell centre (absolute, in its unit)"),
        col("basin_y_name", Kind::Str, true, "-", "section coordinate of the second axis, or the second sampled one"),
        col("basin_y", Kind::F64, true, "coord", "its value at the cell centre (absolute)"),
        col("gait_x", Kind::F64, true, "coord", "the gait's value of basin_x_name (mark the gait on the map)"),
        col("gait_y", Kind::F64, true, "coord", "the gait's value of basin_y_name"),
        col("cell_dx", Kind::F64, true, "coord", "grid: cell width along basin_x (halves with each refinement level)"),
        col("cell_dy", Kind::F64, true, "coord", "grid: cell height along basin_y"),
        col("level", Kind::I64, true, "-", "grid: refinement level of the cell (0: base grid)"),
        col("i_cell_x", Kind::I64, true, "-", "grid: column of the cell at its level (num * 2^level columns)"),
        col("i_cell_y", Kind::I64, true, "-", "grid: row of the cell at its level"),
        col("i_cell", Kind::I64, true, "-", "sample: index of the sample (from 0)"),
        col("weight", Kind::F64, true, "-", "share of the map: cell area over map area, or 1/n; sums to 1 per point"),
    ];
    c.extend(prefixed_state("start", "initial section state of the cell"));
    c.push(col(
        "label",
        Kind::Str,
        true,
        "-",
        "where it went: converged (|P(z) - z| < tol), walking (neither converged nor failed in `steps`), or the \
         failure (FailureReason name: fell, flight, stalled, ...)",
    ));
    c.push(col(
        "steps",
        Kind::I64,
        true,
        "-",
        "steps to convergence (converged), steps completed before the failing one (failures), or `steps`",
    ));
    c.push(col(
        "settled_speed",
        Kind::F64,
        true,
        "m/s",
        "converged: the section speed vx it settled at (which member of the gait family); null otherwise",
    ));
    c.extend(prefixed_state("final", "last section state reached"));
    c
}

/// The columns of the `basin` table: one row per cell (or sample) of each
/// point's map; a point without a map has one row saying why.
pub fn basin_columns() -> Vec<Column> {
    let mut c = prefix();
    c.push(col(
        "status",
        Kind::Str,
        false,
        "-",
        "ok (a map); exhausted or no_step (no gait, see failure_reason); no_such_gait (fewer gaits than the spec's \
         `gait` index); invalid_map (the map puts the hip at or below the ground); invalid_params or \
         internal_error (see error)",
    ));
    c.push(col("failure_reason", Kind::Str, true, "-", "no gait: the model failure that best explains it"));
    c.push(col("n_gaits", Kind::I64, true, "-", "distinct gaits the search found at the point"));
    c.push(col("gait", Kind::I64, true, "-", "index (order found) of the gait the map is drawn around"));
    c.push(col("seed", Kind::Str, true, "-", "how the search found that gait (as in fixed-points)"));
    c.extend(prefixed_state("gait", "the gait's section state"));
    c.push(col("gait_max_nontrivial", Kind::F64, true, "-", "largest nontrivial multiplier modulus of the gait"));
    c.push(col("gait_stable", Kind::Bool, true, "-", "the gait is stable"));
    c.extend(robustness_columns());
    c.extend(basin_cell_columns());
    c.push(col("error", Kind::Str, true, "-", "message for invalid_map, invalid_params or internal_error"));
    c
}

/// The columns of `_basins.parquet`: per point of a `basin` sweep one row
/// per label of its map (a point without a map: one row with its status).
pub fn basin_summary_columns() -> Vec<Column> {
    let mut c = prefix();
    c.extend(<crate::basin::BasinSummaryRow as crate::rows::Row>::columns());
    c
}

/// The columns of the `survival` table, in order.
pub fn survival_columns() -> Vec<Column> {
    let mut c = prefix();
    c.push(col(
        "status",
        Kind::Str,
        false,
        "-",
        "survived (all steps), failed; invalid_params or internal_error (see error)",
    ));
    c.push(col("steps_survived", Kind::I64, true, "-", "steps completed"));
    c.push(col("failure_reason", Kind::Str, true, "-", "why the walk stopped: fmch_model FailureReason name"));
    c.push(col(
        "failure_phase",
        Kind::Str,
        true,
        "-",
        "phase of the failed step: single_support_a, double_support, single_support_b",
    ));
    c.extend(state(true));
    c.push(col("mean_speed", Kind::F64, true, "m/s", "CoM distance over time of the steps completed"));
    c.push(col("speed_drift_per_step", Kind::F64, true, "m/s", "(final vx - initial vx) / steps_survived"));
    c.push(col("rhs_evaluations", Kind::I64, true, "-", "right-hand-side evaluations of the integrator"));
    c.push(col("integrator_steps", Kind::I64, true, "-", "accepted plus rejected integrator steps"));
    c.push(col("error", Kind::Str, true, "-", "message for invalid_params or internal_error"));
    c
}

/// The Arrow schema of a column list (units in the field metadata `unit`).
pub fn schema(columns: &[Column]) -> SchemaRef {
    let fields: Vec<Field> = columns
        .iter()
        .map(|c| {
            Field::new(&c.name, c.kind.data_type(), c.nullable)
                .with_metadata(HashMap::from([("unit".to_string(), c.unit.to_string())]))
        })
        .collect();
    Arc::new(Schema::new(fields))
}

/// The columns as a Markdown table (name, type, unit, meaning), as in
/// the README.
pub fn markdown_table(columns: &[Column]) -> String {
    let mut s = String::from("| column | type | unit | meaning |\n|---|---|---|---|\n");
    for c in columns {
        let null = if c.nullable { ", nullable" } else { "" };
        let doc = c.doc.replace('|', "\\|");
        s.push_str(&format!("| `{}` | {}{} | {} | {doc} |\n", c.name, c.kind.name(), null, c.unit));
    }
    s
}

/// The columns as JSON objects `{name, type, nullable, unit, doc}`, the
/// form of `_schema.json` (units are where polars and DuckDB users can see
/// them; Arrow field metadata is invisible there).
pub fn columns_json(columns: &[Column]) -> serde_json::Value {
    columns
        .iter()
        .map(|c| {
            serde_json::json!({
                "name": c.name, "type": c.kind.name(), "nullable": c.nullable, "unit": c.unit, "doc": c.doc,
            })
        })
        .collect()
}

/// The text of `_schema.json` for a sweep of `analysis`: the part table's
/// columns and, for `fixed-points`, the points table's.
pub fn schema_document(analysis: &crate::spec::Analysis) -> String {
    let mut tables = serde_json::Map::new();
    tables.insert("parts".into(), columns_json(&crate::analysis::columns(analysis)));
    if matches!(analysis, crate::spec::Analysis::FixedPoints { .. }) {
        tables.insert("points".into(), columns_json(&points_columns()));
    }
    if matches!(analysis, crate::spec::Analysis::Basin { .. }) {
        tables.insert("basins".into(), columns_json(&basin_summary_columns()));
    }
    let doc = serde_json::json!({
        "format": crate::output::MANIFEST_FORMAT,
        "analysis": analysis.name(),
        "tables": tables,
    });
    let mut text = serde_json::to_string_pretty(&doc).unwrap_or_default();
    text.push('\n');
    text
}

enum Buf {
    F64(Vec<Option<f64>>),
    I64(Vec<Option<i64>>),
    Str(Vec<Option<String>>),
    Bool(Vec<Option<bool>>),
}

/// Builds a table row by row, cell by cell in column order.
pub struct TableBuilder {
    columns: Vec<Column>,
    bufs: Vec<Buf>,
    cursor: usize,
    rows: usize,
    error: Option<String>,
}

impl TableBuilder {
    /// An empty table with these columns.
    pub fn new(columns: Vec<Column>) -> Self {
        let bufs = columns
            .iter()
            .map(|c| match c.kind {
                Kind::F64 => Buf::F64(Vec::new()),
                Kind::I64 => Buf::I64(Vec::new()),
                Kind::Str => Buf::Str(Vec::new()),
                Kind::Bool => Buf::Bool(Vec::new()),
            })
            .collect();
        Self { columns, bufs, cursor: 0, rows: 0, error: None }
    }

    fn mismatch(&mut self, what: &str) {
        if self.error.is_none() {
            let name = self.columns.get(self.cursor).map_or("<past the end>", |c| c.name.as_str());
            self.error = Some(format!("row {}: column `{name}` given a {what}", self.rows));
        }
    }

    /// Checks that the next cell is column `name`: a cell written to the
    /// wrong column (a swapped or skipped cell) is an error of `finish`.
    fn at(&mut self, name: &str) {
        let here = self.columns.get(self.cursor).map(|c| c.name.as_str());
        if here != Some(name) && self.error.is_none() {
            self.error = Some(format!(
                "row {}: cell `{name}` written where the schema has `{}`",
                self.rows,
                here.unwrap_or("<past the end>")
            ));
        }
    }

    /// Cell `name` (the next column): a float (or null). A value that is
    /// not finite is written as null: tables never hold NaN or infinities,
    /// so SQL aggregates skip missing values instead of returning NaN.
    pub fn f64(&mut self, name: &str, v: impl Into<Option<f64>>) {
        self.at(name);
        match self.bufs.get_mut(self.cursor) {
            Some(Buf::F64(b)) => b.push(v.into().filter(|x| x.is_finite())),
            _ => self.mismatch("float"),
        }
        self.cursor += 1;
    }
    /// Cell `name`: an integer (or null).
    pub fn i64(&mut self, name: &str, v: impl Into<Option<i64>>) {
        self.at(name);
        match self.bufs.get_mut(self.cursor) {
            Some(Buf::I64(b)) => b.push(v.into()),
            _ => self.mismatch("integer"),
        }
        self.cursor += 1;
    }
    /// Cell `name`: a count (or null), stored as i64.
    pub fn count(&mut self, name: &str, v: Option<u64>) {
        self.i64(name, v.map(|x| i64::try_from(x).unwrap_or(i64::MAX)));
    }
    /// Cell `name`: a string (or null).
    pub fn str(&mut self, name: &str, v: Option<&str>) {
        self.at(name);
        match self.bufs.get_mut(self.cursor) {
            Some(Buf::Str(b)) => b.push(v.map(str::to_string)),
            _ => self.mismatch("string"),
        }
        self.cursor += 1;
    }
    /// Cell `name`: a boolean (or null).
    pub fn bool(&mut self, name: &str, v: impl Into<Option<bool>>) {
        self.at(name);
        match self.bufs.get_mut(self.cursor) {
            Some(Buf::Bool(b)) => b.push(v.into()),
            _ => self.mismatch("boolean"),
        }
        self.cursor += 1;
    }
    /// Nulls in every column from the next one up to (not including)
    /// column `name`, which must follow.
    pub fn nulls_until(&mut self, name: &str) {
        if !self.columns[self.cursor.min(self.columns.len())..].iter().any(|c| c.name == name) {
            self.at(name);
            return;
        }
        while self.columns.get(self.cursor).is_some_and(|c| c.name != name) {
            match &mut self.bufs[self.cursor] {
                Buf::F64(b) => b.push(None),
                Buf::I64(b) => b.push(None),
                Buf::Str(b) => b.push(None),
                Buf::Bool(b) => b.push(None),
            }
            self.cursor += 1;
        }
    }
    /// Ends the current row.
    pub fn end_row(&mut self) {
        if self.cursor != self.columns.len() && self.error.is_none() {
            self.error =
                Some(format!("row {} has {} cells, the schema {}", self.rows, self.cursor, self.columns.len()));
        }
        self.cursor = 0;
        self.rows += 1;
    }
    /// Rows so far.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// The record batch.
    pub fn finish(self) -> Result<RecordBatch, SweepError> {
        if let Some(e) = self.error {
            return Err(SweepError::Internal(e));
        }
        let schema = schema(&self.columns);
        let arrays: Vec<ArrayRef> = self
            .bufs
            .into_iter()
            .map(|b| -> ArrayRef {
                match b {
                    Buf::F64(v) => Arc::new(Float64Array::from(v)),
                    Buf::I64(v) => Arc::new(Int64Array::from(v)),
                    Buf::Str(v) => Arc::new(StringArray::from(v)),
                    Buf::Bool(v) => Arc::new(BooleanArray::from(v)),
                }
            })
            .collect();
        RecordBatch::try_new(schema, arrays).map_err(|e| SweepError::Internal(e.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The index columns, spelled out (the README and the tables' readers
    /// name them): one per variable, in order, speed last.
    #[test]
    fn axis_index_names_follow_the_variables() {
        let want = [
            "i_m", "i_j", "i_r_h", "i_l0", "i_g", "i_k_n", "i_c", "i_psi0", "i_k0", "i_f_n", "i_k_hip", "i_r_vpp",
            "i_gamma", "i_mu", "i_alpha0", "i_speed",
        ];
        assert_eq!(*AXIS_INDEX_NAMES, want);
        assert_eq!(crate::spec::variable_names().count(), crate::plan::N_VARIABLES);
    }

    #[test]
    fn column_names_are_unique() {
        for cols in
            [fixed_point_columns(), survival_columns(), points_columns(), basin_columns(), basin_summary_columns()]
        {
            let mut names: Vec<&str> = cols.iter().map(|c| c.name.as_str()).collect();
            let n = names.len();
            names.sort();
            names.dedup();
            assert_eq!(names.len(), n);
        }
    }

    /// `_points.parquet` is the prefix and then exactly the columns of
    /// [`crate::points::PointsRow`], with units in the field metadata.
    #[test]
    fn the_points_table_is_the_prefix_and_the_points_row() {
        use crate::rows::Row;
        let all = schema(&points_columns());
        let row = crate::points::PointsRow::schema();
        let n = prefix().len();
        assert_eq!(all.fields().len(), n + row.fields().len());
        assert_eq!(&all.fields()[n..], &row.fields()[..]);
        assert_eq!(all.field(n).name(), "status");
        assert_eq!(all.field(n).metadata()["unit"], "-");
    }

    /// `_basins.parquet` is the prefix and then exactly the columns of
    /// [`crate::basin::BasinSummaryRow`], with units in the field metadata.
    #[test]
    fn the_basins_table_is_the_prefix_and_the_basin_summary_row() {
        use crate::rows::Row;
        let all = schema(&basin_summary_columns());
        let row = crate::basin::BasinSummaryRow::schema();
        let n = prefix().len();
        assert_eq!(all.fields().len(), n + row.fields().len());
        assert_eq!(&all.fields()[n..], &row.fields()[..]);
        assert_eq!(all.field(n).name(), "status");
        assert_eq!(all.field_with_name("basin_entropy").unwrap().metadata()["unit"], "nat");
    }

    /// The README's column tables are generated from the schemas (print
    /// them with `cargo test -p fmch-sweep --lib -- --ignored
    /// print_markdown_tables --nocapture`): each must appear verbatim.
    #[test]
    fn the_readme_tables_are_the_schemas() {
        let doc = include_str!("../../../README.md");
        for (what, cols) in [
            ("fixed-points", fixed_point_columns()),
            ("points", points_columns()),
            ("survival", survival_columns()),
            ("basin", basin_columns()),
            ("basins summary", basin_summary_columns()),
        ] {
            assert!(
                doc.contains(&markdown_table(&cols)),
                "README.md's {what} column table differs from the schema: regenerate it"
            );
        }
    }

    #[test]
    #[ignore = "prints the column tables for the README"]
    fn print_markdown_tables() {
        for cols in
            [fixed_point_columns(), points_columns(), survival_columns(), basin_columns(), basin_summary_columns()]
        {
            println!("{}", markdown_table(&cols));
        }
    }

    #[test]
    fn builder_refuses_a_wrong_cell_type_a_swapped_or_skipped_cell() {
        let mut t = TableBuilder::new(vec![col("a", Kind::F64, false, "-", "")]);
        t.str("a", Some("x"));
        t.end_row();
        assert!(matches!(t.finish(), Err(SweepError::Internal(_))));
        let two = || vec![col("a", Kind::F64, true, "-", ""), col("b", Kind::F64, true, "-", "")];
        let mut t = TableBuilder::new(two());
        t.f64("a", 1.0);
        t.f64("b", None);
        t.end_row();
        let b = t.finish().unwrap();
        assert_eq!((b.num_rows(), b.num_columns()), (1, 2));
        // Two cells of one type swapped: the names catch it.
        let mut t = TableBuilder::new(two());
        t.f64("b", 2.0);
        t.f64("a", 1.0);
        t.end_row();
        let e = t.finish().unwrap_err().to_string();
        assert!(e.contains("cell `b` written where the schema has `a`"), "{e}");
        // A skipped cell.
        let mut t = TableBuilder::new(two());
        t.f64("b", 2.0);
        t.end_row();
        assert!(t.finish().is_err());
        // Nulls up to a named column.
        let mut t = TableBuilder::new(two());
        t.nulls_until("b");
        t.f64("b", 2.0);
        t.end_row();
        assert_eq!(t.finish().unwrap().column(0).null_count(), 1);
    }
}
