//! FMCH against the linear hip spring (or any two hip controllers), per
//! speed, from a `fixed-points` sweep with `[robustness]` and optionally a
//! `basin` sweep over the same points. No I/O: the inputs are [`Frame`]s
//! (column vectors read by the caller), the outputs plain rows, a Markdown
//! table and an Arrow record batch for `compare.parquet`.
//!
//! Per speed and controller ([`compare`]):
//!
//! * the **stable fraction**: points of that controller at that speed with
//!   a stable gait, over all its points there (its parameter box);
//! * the **best gait**: the converged gait with the smallest largest
//!   nontrivial multiplier modulus (ties: the lowest `point_id`, then
//!   `gait`), the parameter values of its point (the grid axes of that
//!   controller), and at that gait the critical perturbations
//!   `crit_<direction>` of every direction the sweep computed, the hip-torque
//!   jumps at touchdown and takeoff, the peak total hip torque and the
//!   positive hip work per step;
//! * from a basin sweep, the **survived fraction** (converged + walking)
//!   with its standard error of the basin map at the *matched operating
//!   point*: the basin point with the same controller, the same speed and
//!   the same value of every model parameter as the best gait's point.
//!
//! Errors ([`CompareError`]) name the missing column or the mismatch; the
//! `fmch compare` command turns them into exit code 2.

use crate::error::SweepError;
use crate::heatmap::{Frame, Values};
use crate::table::{self, Column, Kind, TableBuilder};
use arrow_array::RecordBatch;
use fmch_model::PARAM_NAMES;
use fmch_poincare::basin::NAMED_DIRECTIONS;

/// The controllers compared by default, in table order.
pub const DEFAULT_HIPS: [&str; 2] = ["fmch", "linear"];

/// Relative tolerance of the parameter match between a best gait's point
/// and a basin point (grid values are the same decimals in both specs).
pub const MATCH_RTOL: f64 = 1e-9;

/// A basin map counts as drawn around the best gait when the multiplier
/// moduli of the two agree to this (they are one gait found twice).
pub const SAME_GAIT_TOL: f64 = 1e-6;

/// Columns of the fixed-points part table [`compare`] reads (the
/// `crit_<d>` and `crit_<d>_failure` columns of every named direction come
/// on top).
pub const GAIT_COLUMNS: [&str; 13] = [
    "point_id",
    "hip",
    "speed",
    "status",
    "gait",
    "max_nontrivial",
    "stable",
    "torque_jump_td",
    "torque_jump_to",
    "peak_torque_total",
    "hip_work_positive",
    "step_length",
    "i_sample",
];

/// Columns of `_basins.parquet` [`compare`] reads (with every model
/// parameter column of [`PARAM_NAMES`]).
pub const BASIN_COLUMNS: [&str; 6] = ["point_id", "hip", "speed", "status", "survived_fraction", "survived_se"];

/// Why a comparison cannot be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CompareError {
    /// A table lacks columns the comparison needs.
    #[error("{table} has no column{} {}{}", if columns.len() == 1 { "" } else { "s" }, quoted(columns), hint_text(hint))]
    MissingColumns {
        /// Which table (`the part files of results/x`, ...).
        table: String,
        /// The missing names.
        columns: Vec<String>,
        /// What to do about it (may be empty).
        hint: String,
    },
    /// The sweep has the robustness columns, but no gait has a value in
    /// any of them: it ran without `[robustness]`.
    #[error(
        "{table}: no critical perturbation was computed (every crit_*_failure is null at the {gaits} converged \
         gaits): the sweep ran without a [robustness] table; add one to the spec (e.g. `[robustness]` with \
         `steps = 30`) and run it again with --fresh"
    )]
    NoRobustness {
        /// Which table.
        table: String,
        /// Converged gaits seen.
        gaits: usize,
    },
    /// None of the controllers asked for is in the table.
    #[error("{table} has no points of {}; it has: {}", wanted.join(" or "), if found.is_empty() { "no points".to_string() } else { found.join(", ") })]
    NoControllers {
        /// Which table.
        table: String,
        /// The controllers asked for.
        wanted: Vec<String>,
        /// The controllers there are.
        found: Vec<String>,
    },
    /// The basin folder has no point that matches any best gait.
    #[error(
        "the basin folder matches none of the {best} best gaits (same controller, speed and model parameters; \
         it has {points} points at speeds {speeds}): it is not a basin sweep over the points of this sweep"
    )]
    BasinMismatch {
        /// Best gaits looked up.
        best: usize,
        /// Points of the basin folder.
        points: usize,
        /// Its speeds.
        speeds: String,
    },
    /// A table with columns of the wrong type or no rows.
    #[error("{0}")]
    BadTable(String),
}

fn quoted(names: &[String]) -> String {
    names.iter().map(|n| format!("`{n}`")).collect::<Vec<_>>().join(", ")
}

fn hint_text(hint: &str) -> String {
    if hint.is_empty() { String::new() } else { format!(": {hint}") }
}

/// The critical perturbation of the best gait along one direction.
#[derive(Debug, Clone, PartialEq)]
pub struct Crit {
    /// Direction name (`dphi_pos`, ... of [`NAMED_DIRECTIONS`]).
    pub direction: String,
    /// Smallest failing size; `None` when nothing up to the bound failed
    /// (`failure = "none"`) or not computed.
    pub size: Option<f64>,
    /// How the walk failed at that size, `none`, or `None` when not
    /// computed.
    pub failure: Option<String>,
}

/// The best gait of a controller at a speed.
#[derive(Debug, Clone, PartialEq)]
pub struct Best {
    /// Its point.
    pub point_id: i64,
    /// Its gait index at the point.
    pub gait: i64,
    /// Largest nontrivial multiplier modulus.
    pub max_nontrivial: f64,
    /// Whether it is stable.
    pub stable: bool,
    /// The controller's grid axes at the point (name, value), speed left
    /// out.
    pub params: Vec<(String, f64)>,
    /// Value of the controller's gain ([`gain_parameter`]) at the point.
    pub gain: Option<f64>,
    /// Critical perturbations, one per named direction (in
    /// [`NAMED_DIRECTIONS`] order).
    pub crit: Vec<Crit>,
    /// Hip-torque jump at touchdown, N m.
    pub torque_jump_td: Option<f64>,
    /// Hip-torque jump at takeoff, N m.
    pub torque_jump_to: Option<f64>,
    /// Peak |total hip torque|, N m.
    pub peak_torque_total: Option<f64>,
    /// Positive hip work per step, J.
    pub hip_work_positive: Option<f64>,
    /// Step length, m.
    pub step_length: Option<f64>,
}

/// The basin map at the matched operating point.
#[derive(Debug, Clone, PartialEq)]
pub struct BasinAt {
    /// The basin sweep's point.
    pub point_id: i64,
    /// Its status (`ok`: a map).
    pub status: String,
    /// Share of the map that did not fail (converged + walking).
    pub survived_fraction: Option<f64>,
    /// Its standard error.
    pub survived_se: Option<f64>,
    /// The multiplier modulus of the gait the map is drawn around, when
    /// the basin part files were given.
    pub gait_max_nontrivial: Option<f64>,
}

/// One row of the comparison: a controller at a speed.
#[derive(Debug, Clone, PartialEq)]
pub struct CompareRow {
    /// Section speed, m/s.
    pub speed: f64,
    /// Hip controller.
    pub hip: String,
    /// Its gain parameter ([`gain_parameter`]).
    pub gain_name: Option<&'static str>,
    /// Points of the controller at the speed.
    pub n_points: usize,
    /// Of them, with at least one gait.
    pub n_with_gait: usize,
    /// Of them, with a stable gait.
    pub n_stable: usize,
    /// The best gait, if any point has one.
    pub best: Option<Best>,
    /// The basin at the best gait's point (when a basin table was given
    /// and has the point).
    pub basin: Option<BasinAt>,
    /// Remarks (a basin map around another gait, no basin point, ...).
    pub notes: Vec<String>,
}

impl CompareRow {
    /// `n_stable / n_points`.
    pub fn stable_fraction(&self) -> f64 {
        if self.n_points == 0 { 0.0 } else { self.n_stable as f64 / self.n_points as f64 }
    }
    /// The critical size along `direction` at the best gait.
    pub fn crit(&self, direction: &str) -> Option<&Crit> {
        self.best.as_ref().and_then(|b| b.crit.iter().find(|c| c.direction == direction))
    }
}

/// The comparison.
#[derive(Debug, Clone, PartialEq)]
pub struct Comparison {
    /// Rows by speed, then controller in the order asked for.
    pub rows: Vec<CompareRow>,
    /// The directions with critical perturbations (computed at some gait).
    pub directions: Vec<String>,
    /// Controllers asked for that the table does not have.
    pub missing_hips: Vec<String>,
    /// Whether a basin table was given.
    pub with_basin: bool,
}

/// The parameter that sets the hip gain of the controller named `hip` (as
/// in the tables' `hip` column), from the parameters' declaration
/// ([`fmch_model::HipKind::gain_parameter`]): `c` (FMCH, eq. 12), `k0`
/// (general FMCH, eq. 8), `k_hip` (linear spring), `r_vpp` (VPP, eq. 10);
/// `None` for no hip torque or an unknown name.
pub fn gain_parameter(hip: &str) -> Option<&'static str> {
    fmch_model::HipKind::parse(hip).and_then(fmch_model::HipKind::gain_parameter)
}

/// The columns of the part table a comparison needs, robustness included.
pub fn needed_gait_columns() -> Vec<String> {
    let mut v: Vec<String> = GAIT_COLUMNS.iter().map(|s| s.to_string()).collect();
    for (d, _) in NAMED_DIRECTIONS {
        v.push(format!("crit_{d}"));
        v.push(format!("crit_{d}_failure"));
    }
    v.extend(table::AXIS_INDEX_NAMES.iter().map(|s| s.to_string()));
    v.extend(PARAM_NAMES.iter().map(|s| s.to_string()));
    v
}

/// The columns of `_basins.parquet` a comparison needs.
pub fn needed_basin_columns() -> Vec<String> {
    let mut v: Vec<String> = BASIN_COLUMNS.iter().map(|s| s.to_string()).collect();
    v.extend(PARAM_NAMES.iter().map(|s| s.to_string()));
    v
}

/// The names of `needed` that `frame` lacks.
pub fn missing(frame: &Frame, needed: &[String]) -> Vec<String> {
    needed.iter().filter(|n| frame.get(n).is_none()).cloned().collect()
}

fn col<'a>(frame: &'a Frame, name: &str, table: &str) -> Result<&'a Values, CompareError> {
    frame.get(name).ok_or_else(|| CompareError::MissingColumns {
        table: table.to_string(),
        columns: vec![name.to_string()],
        hint: String::new(),
    })
}

fn int(v: &Values, i: usize) -> Option<i64> {
    match v {
        Values::I64(x) => x[i],
        Values::F64(x) => x[i].filter(|f| f.fract() == 0.0).map(|f| f as i64),
        _ => None,
    }
}

fn flag(v: &Values, i: usize) -> Option<bool> {
    match v {
        Values::Bool(x) => x[i],
        _ => None,
    }
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= MATCH_RTOL * a.abs().max(b.abs()).max(1.0)
}

/// The comparison of the controllers `hips` (default [`DEFAULT_HIPS`]) in
/// a fixed-points part table `gaits` (every row of every part; the columns
/// of [`needed_gait_columns`]), with the basin summary `basins`
/// (`_basins.parquet`, [`needed_basin_columns`]) and, to check that its map
/// is around the same gait, the basin part rows `basin_gaits` (`point_id`,
/// `gait_max_nontrivial`). `table` names the gait table in errors.
pub fn compare(
    gaits: &Frame,
    basins: Option<&Frame>,
    basin_gaits: Option<&Frame>,
    hips: &[&str],
    table: &str,
) -> Result<Comparison, CompareError> {
    let lack = missing(gaits, &needed_gait_columns());
    if !lack.is_empty() {
        let hint = if lack.iter().any(|c| c.starts_with("crit_")) {
            "the folder was written before critical perturbations existed (table format 4); run the sweep again \
             with a [robustness] table and --fresh"
        } else {
            "not the part files of a `fixed-points` sweep"
        };
        return Err(CompareError::MissingColumns { table: table.to_string(), columns: lack, hint: hint.to_string() });
    }
    let n = gaits.rows();
    let point = col(gaits, "point_id", table)?;
    let hip = col(gaits, "hip", table)?;
    let speed = col(gaits, "speed", table)?;
    let status = col(gaits, "status", table)?;
    let gait = col(gaits, "gait", table)?;
    let lam = col(gaits, "max_nontrivial", table)?;
    let stable = col(gaits, "stable", table)?;
    if !matches!(stable, Values::Bool(_)) || !matches!(hip, Values::Str(_)) || !point.is_numeric() {
        return Err(CompareError::BadTable(format!(
            "{table}: `stable` must be bool, `hip` text and `point_id` an integer"
        )));
    }

    // Which directions were computed: a failure label ("none" or a reason)
    // at some converged gait.
    let converged: Vec<usize> = (0..n).filter(|&i| status.label(i).as_deref() == Some("converged")).collect();
    let mut directions = Vec::new();
    for (d, _) in NAMED_DIRECTIONS {
        let f = col(gaits, &format!("crit_{d}_failure"), table)?;
        if converged.iter().any(|&i| f.label(i).is_some()) {
            directions.push(d.to_string());
        }
    }
    if directions.is_empty() && !converged.is_empty() {
        return Err(CompareError::NoRobustness { table: table.to_string(), gaits: converged.len() });
    }

    let mut found: Vec<String> = (0..n).filter_map(|i| hip.label(i)).collect();
    found.sort();
    found.dedup();
    let wanted: Vec<&str> = hips.iter().copied().filter(|h| found.iter().any(|f| f == h)).collect();
    let missing_hips: Vec<String> =
        hips.iter().filter(|h| !found.iter().any(|f| f == *h)).map(|h| h.to_string()).collect();
    if wanted.is_empty() {
        return Err(CompareError::NoControllers {
            table: table.to_string(),
            wanted: hips.iter().map(|s| s.to_string()).collect(),
            found,
        });
    }

    // Speeds, sorted, distinct within the match tolerance.
    let mut speeds: Vec<f64> = (0..n).filter_map(|i| speed.num(i)).collect();
    speeds.sort_by(f64::total_cmp);
    speeds.dedup_by(|a, b| close(*a, *b));

    let mut rows = Vec::new();
    for &v in &speeds {
        for &h in &wanted {
            let mine: Vec<usize> = (0..n)
                .filter(|&i| hip.label(i).as_deref() == Some(h) && speed.num(i).is_some_and(|s| close(s, v)))
                .collect();
            if mine.is_empty() {
                continue;
            }
            let mut pts: Vec<i64> = mine.iter().filter_map(|&i| int(point, i)).collect();
            pts.sort_unstable();
            pts.dedup();
            let ok: Vec<usize> =
                mine.iter().copied().filter(|&i| status.label(i).as_deref() == Some("converged")).collect();
            let mut with_gait: Vec<i64> = ok.iter().filter_map(|&i| int(point, i)).collect();
            with_gait.sort_unstable();
            with_gait.dedup();
            let mut with_stable: Vec<i64> =
                ok.iter().filter(|&&i| flag(stable, i) == Some(true)).filter_map(|&i| int(point, i)).collect();
            with_stable.sort_unstable();
            with_stable.dedup();
            let best_row = ok.iter().copied().filter(|&i| lam.num(i).is_some()).min_by(|&a, &b| {
                let key = |i: usize| (lam.num(i).unwrap_or(f64::INFINITY), int(point, i), int(gait, i));
                let (ka, kb) = (key(a), key(b));
                ka.0.total_cmp(&kb.0).then(ka.1.cmp(&kb.1)).then(ka.2.cmp(&kb.2))
            });
            let best = match best_row {
                Some(i) => Some(best_of(gaits, i, h, table)?),
                None => None,
            };
            rows.push(CompareRow {
                speed: v,
                hip: h.to_string(),
                gain_name: gain_parameter(h),
                n_points: pts.len(),
                n_with_gait: with_gait.len(),
                n_stable: with_stable.len(),
                best,
                basin: None,
                notes: Vec::new(),
            });
        }
    }
    if rows.is_empty() {
        return Err(CompareError::BadTable(format!("{table} has no rows")));
    }

    if let Some(b) = basins {
        match_basins(gaits, &mut rows, b, basin_gaits)?;
    }
    Ok(Comparison { rows, directions, missing_hips, with_basin: basins.is_some() })
}

fn best_of(gaits: &Frame, i: usize, hip: &str, table: &str) -> Result<Best, CompareError> {
    let num = |name: &str| -> Result<Option<f64>, CompareError> { Ok(col(gaits, name, table)?.num(i)) };
    let mut params = Vec::new();
    for idx in *table::AXIS_INDEX_NAMES {
        let name = &idx[2..];
        if name == "speed" || col(gaits, idx, table)?.num(i).is_none() {
            continue;
        }
        if let Some(v) = num(name)? {
            params.push((name.to_string(), v));
        }
    }
    let gain = match gain_parameter(hip) {
        Some(g) => num(g)?,
        None => None,
    };
    let mut crit = Vec::new();
    for (d, _) in NAMED_DIRECTIONS {
        crit.push(Crit {
            direction: d.to_string(),
            size: num(&format!("crit_{d}"))?,
            failure: col(gaits, &format!("crit_{d}_failure"), table)?.label(i),
        });
    }
    Ok(Best {
        point_id: int(col(gaits, "point_id", table)?, i).unwrap_or(-1),
        gait: int(col(gaits, "gait", table)?, i).unwrap_or(0),
        max_nontrivial: num("max_nontrivial")?.unwrap_or(f64::NAN),
        stable: flag(col(gaits, "stable", table)?, i).unwrap_or(false),
        params,
        gain,
        crit,
        torque_jump_td: num("torque_jump_td")?,
        torque_jump_to: num("torque_jump_to")?,
        peak_torque_total: num("peak_torque_total")?,
        hip_work_positive: num("hip_work_positive")?,
        step_length: num("step_length")?,
    })
}

/// Attaches to each row the basin map of the best gait's point.
fn match_basins(
    gaits: &Frame,
    rows: &mut [CompareRow],
    basins: &Frame,
    basin_gaits: Option<&Frame>,
) -> Result<(), CompareError> {
    let bt = "_basins.parquet of the basin folder";
    let lack = missing(basins, &needed_basin_columns());
    if !lack.is_empty() {
        return Err(CompareError::MissingColumns {
            table: bt.to_string(),
            columns: lack,
            hint: "give the folder of a `basin` sweep (with its _basins.parquet) as --basin".to_string(),
        });
    }
    let n = basins.rows();
    let bp = col(basins, "point_id", bt)?;
    let bh = col(basins, "hip", bt)?;
    // Per basin point: its first row (the point's columns repeat on every
    // label's row).
    let mut firsts: Vec<usize> = Vec::new();
    let mut seen = std::collections::BTreeSet::new();
    for i in 0..n {
        if let Some(p) = int(bp, i)
            && seen.insert(p)
        {
            firsts.push(i);
        }
    }
    let gait_lam = |pid: i64| -> Option<f64> {
        let f = basin_gaits?;
        let (p, l) = (f.get("point_id")?, f.get("gait_max_nontrivial")?);
        (0..f.rows()).find(|&i| int(p, i) == Some(pid)).and_then(|i| l.num(i))
    };
    let gp = col(gaits, "point_id", "the part files")?;
    let mut matched = 0;
    let mut looked = 0;
    for row in rows.iter_mut() {
        let Some(best) = &row.best else { continue };
        looked += 1;
        // The best gait's row, for its parameter values.
        let Some(g) = (0..gaits.rows()).find(|&i| int(gp, i) == Some(best.point_id)) else { continue };
        let same = |j: usize| -> bool {
            if bh.label(j).as_deref() != Some(row.hip.as_str()) {
                return false;
            }
            PARAM_NAMES.iter().copied().chain(std::iter::once("speed")).all(|name| {
                match (gaits.get(name).and_then(|c| c.num(g)), basins.get(name).and_then(|c| c.num(j))) {
                    (Some(a), Some(b)) => close(a, b),
                    (None, None) => true,
                    _ => false,
                }
            })
        };
        let Some(&j) = firsts.iter().find(|&&j| same(j)) else {
            row.notes.push("no basin map at the best gait's point".to_string());
            continue;
        };
        matched += 1;
        let pid = int(bp, j).unwrap_or(-1);
        let at = BasinAt {
            point_id: pid,
            status: basins.get("status").and_then(|c| c.label(j)).unwrap_or_default(),
            survived_fraction: basins.get("survived_fraction").and_then(|c| c.num(j)),
            survived_se: basins.get("survived_se").and_then(|c| c.num(j)),
            gait_max_nontrivial: gait_lam(pid),
        };
        if at.status != "ok" {
            row.notes.push(format!("basin point {pid}: no map ({})", at.status));
        } else if let Some(l) = at.gait_max_nontrivial
            && (l - best.max_nontrivial).abs() > SAME_GAIT_TOL
        {
            row.notes.push(format!(
                "basin map drawn around another gait (|λ| = {l:.4}, the best gait has {:.4})",
                best.max_nontrivial
            ));
        }
        row.basin = Some(at);
    }
    if looked > 0 && matched == 0 {
        let sp = col(basins, "speed", bt)?;
        let mut speeds: Vec<f64> = firsts.iter().filter_map(|&j| sp.num(j)).collect();
        speeds.sort_by(f64::total_cmp);
        speeds.dedup_by(|a, b| close(*a, *b));
        let speeds = speeds.iter().map(|s| format!("{s}")).collect::<Vec<_>>().join(", ");
        return Err(CompareError::BasinMismatch {
            best: looked,
            points: firsts.len(),
            speeds: if speeds.is_empty() { "none".into() } else { speeds },
        });
    }
    Ok(())
}

// ----------------------------------------------------------------- output

/// Display name of a controller.
pub fn hip_label(hip: &str) -> &str {
    match hip {
        "fmch" => "FMCH",
        "linear" => "linear spring",
        "fmch_general" => "general FMCH",
        "vpp" => "VPP",
        "none" => "no hip torque",
        other => other,
    }
}

/// Unit of a direction's size.
pub fn direction_unit(direction: &str) -> &'static str {
    if direction.starts_with("dphi") {
        "rad/s"
    } else if direction.starts_with("vx") {
        "m/s"
    } else {
        "m"
    }
}

/// A short header for a direction: `dphi+`, `y_h-`.
pub fn direction_short(direction: &str) -> String {
    direction.replace("_pos", "+").replace("_neg", "-")
}

/// A number to `sig` significant digits, without exponent for usual
/// magnitudes.
pub fn sig(x: f64, digits: usize) -> String {
    if x == 0.0 || !x.is_finite() {
        return if x == 0.0 { "0".into() } else { "–".into() };
    }
    let mag = x.abs().log10().floor() as i32;
    if !(-3..6).contains(&mag) {
        return format!("{x:.*e}", digits.saturating_sub(1));
    }
    let decimals = (digits as i32 - 1 - mag).max(0) as usize;
    format!("{x:.decimals$}")
}

fn opt(x: Option<f64>, digits: usize) -> String {
    x.map_or("–".into(), |v| sig(v, digits))
}

/// The best gait's parameters as text: `c = 0.5 m, mu = 0.35`.
pub fn params_text(best: &Best) -> String {
    best.params
        .iter()
        .map(|(n, v)| {
            let (unit, _) = table::param_unit(n);
            let v = sig(*v, 4).trim_end_matches('0').trim_end_matches('.').to_string();
            if unit == "-" { format!("{n} = {v}") } else { format!("{n} = {v} {unit}") }
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// A critical size as text: the number, `> MAX` when nothing up to the
/// bound failed (`max` per direction, when known), `–` when not computed.
fn crit_text(c: Option<&Crit>, max: &dyn Fn(&str) -> Option<f64>) -> String {
    match c {
        Some(Crit { size: Some(s), .. }) => sig(*s, 3),
        Some(Crit { failure: Some(f), direction, .. }) if f == "none" => match max(direction) {
            Some(m) => format!("> {}", sig(m, 3)),
            None => "none".into(),
        },
        _ => "–".into(),
    }
}

/// The comparison as a Markdown table (one row per speed and controller).
/// `max` gives the largest size scanned per direction (for `> max`).
pub fn markdown(c: &Comparison, max: &dyn Fn(&str) -> Option<f64>) -> String {
    let mut head =
        vec!["speed".to_string(), "controller".into(), "stable / points".into(), "best \\|λ\\|".into(), "at".into()];
    for d in &c.directions {
        head.push(format!("crit {} [{}]", direction_short(d), direction_unit(d)));
    }
    head.extend(["torque jump TD / TO [N m]".into(), "peak \\|τ\\| [N m]".into(), "hip work + [J]".into()]);
    if c.with_basin {
        head.push("basin survived".into());
    }
    let mut s = format!("| {} |\n|{}\n", head.join(" | "), "---|".repeat(head.len()));
    for r in &c.rows {
        let mut cells = vec![
            format!("{} m/s", sig(r.speed, 3).trim_end_matches('0').trim_end_matches('.')),
            hip_label(&r.hip).to_string(),
            format!("{} / {} ({:.0} %)", r.n_stable, r.n_points, 100.0 * r.stable_fraction()),
        ];
        match &r.best {
            Some(b) => {
                cells.push(format!("{:.4}{}", b.max_nontrivial, if b.stable { "" } else { " (unstable)" }));
                cells.push(params_text(b));
            }
            None => {
                cells.push("no gait".into());
                cells.push("–".into());
            }
        }
        for d in &c.directions {
            cells.push(crit_text(r.crit(d), max));
        }
        match &r.best {
            Some(b) => {
                cells.push(format!("{} / {}", jump(b.torque_jump_td), jump(b.torque_jump_to)));
                cells.push(opt(b.peak_torque_total, 3));
                cells.push(opt(b.hip_work_positive, 3));
            }
            None => cells.extend(["–".to_string(), "–".into(), "–".into()]),
        }
        if c.with_basin {
            cells.push(match &r.basin {
                Some(BasinAt { survived_fraction: Some(f), survived_se, .. }) => {
                    format!("{:.3} ± {:.3}", f, survived_se.unwrap_or(0.0))
                }
                Some(b) => format!("no map ({})", b.status),
                None => "–".into(),
            });
        }
        s.push_str(&format!("| {} |\n", cells.join(" | ")));
    }
    s
}

/// A torque jump: `0` below 1e-6 N m (integration noise of FMCH's zero).
fn jump(x: Option<f64>) -> String {
    match x {
        Some(v) if v.abs() < 1e-6 => "0".into(),
        other => opt(other, 3),
    }
}

/// Notes below the table: missing controllers and per-row remarks.
pub fn notes(c: &Comparison) -> Vec<String> {
    let mut out = Vec::new();
    for h in &c.missing_hips {
        out.push(format!("the sweep has no `{h}` points: there are no {} rows", hip_label(h)));
    }
    for r in &c.rows {
        for n in &r.notes {
            out.push(format!("{} at {} m/s: {n}", hip_label(&r.hip), r.speed));
        }
    }
    out
}

fn column(name: impl Into<String>, kind: Kind, nullable: bool, unit: &'static str, doc: &'static str) -> Column {
    Column { name: name.into(), kind, nullable, unit, doc }
}

/// The columns of `compare.parquet`, one row per speed and controller.
pub fn columns() -> Vec<Column> {
    let mut c = vec![
        column("speed", Kind::F64, false, "m/s", "section speed x' of the points"),
        column("hip", Kind::Str, false, "-", "hip controller: fmch, linear, ..."),
        column("gain", Kind::Str, true, "-", "the controller's gain parameter: c (fmch), k_hip (linear), k0, r_vpp"),
        column("n_points", Kind::I64, false, "-", "points of the controller at this speed (its parameter box)"),
        column("n_with_gait", Kind::I64, false, "-", "of them, with at least one gait"),
        column("n_stable", Kind::I64, false, "-", "of them, with a stable gait"),
        column("stable_fraction", Kind::F64, false, "-", "n_stable / n_points"),
        column(
            "best_point_id",
            Kind::I64,
            true,
            "-",
            "point of the best gait (smallest max_nontrivial of all converged gaits here); null when none",
        ),
        column("best_gait", Kind::I64, true, "-", "gait index of the best gait at its point"),
        column("best_max_nontrivial", Kind::F64, true, "-", "largest nontrivial multiplier modulus of the best gait"),
        column("best_stable", Kind::Bool, true, "-", "the best gait is stable"),
        column(
            "best_gain",
            Kind::F64,
            true,
            "-",
            "value of the gain parameter at the best gait's point, in its unit (m for c, N m/rad for k_hip)",
        ),
        column(
            "best_params",
            Kind::Str,
            true,
            "-",
            "the controller's grid axes at the best gait's point, e.g. `c = 0.5 m, mu = 0.35`",
        ),
    ];
    for (d, _) in NAMED_DIRECTIONS {
        let unit = direction_unit(d);
        c.push(column(
            format!("crit_{d}"),
            Kind::F64,
            true,
            unit,
            "critical perturbation of the best gait (crit_* of the sweep); null when none failed up to the bound \
             (failure `none`) or not computed",
        ));
        c.push(column(
            format!("crit_{d}_failure"),
            Kind::Str,
            true,
            "-",
            "how the walk at that size failed, `none`, or null when not computed",
        ));
    }
    c.extend([
        column("torque_jump_td", Kind::F64, true, "N m", "hip-torque jump at touchdown of the best gait"),
        column("torque_jump_to", Kind::F64, true, "N m", "hip-torque jump at takeoff of the best gait"),
        column("peak_torque_total", Kind::F64, true, "N m", "peak |total hip torque| of the best gait"),
        column("hip_work_positive", Kind::F64, true, "J", "positive hip work per step of the best gait"),
        column("step_length", Kind::F64, true, "m", "step length of the best gait"),
        column(
            "basin_point_id",
            Kind::I64,
            true,
            "-",
            "point of the basin sweep at the matched operating point (same controller, speed and parameters as \
             the best gait); null without one",
        ),
        column("basin_status", Kind::Str, true, "-", "its status (ok: a map)"),
        column(
            "basin_survived_fraction",
            Kind::F64,
            true,
            "-",
            "share of its basin map that did not fail (converged + walking)",
        ),
        column("basin_survived_se", Kind::F64, true, "-", "standard error of basin_survived_fraction"),
        column(
            "basin_gait_max_nontrivial",
            Kind::F64,
            true,
            "-",
            "multiplier modulus of the gait the basin map is drawn around (equal to best_max_nontrivial when it \
             is the same gait)",
        ),
        column("note", Kind::Str, true, "-", "remarks, `; `-separated (another gait in the basin map, no map, ...)"),
    ]);
    c
}

/// The comparison as the record batch of `compare.parquet` ([`columns`]).
pub fn to_batch(c: &Comparison) -> Result<RecordBatch, SweepError> {
    let mut t = TableBuilder::new(columns());
    let count = |n: usize| Some(n as u64);
    for r in &c.rows {
        t.f64("speed", r.speed);
        t.str("hip", Some(&r.hip));
        t.str("gain", r.gain_name);
        t.count("n_points", count(r.n_points));
        t.count("n_with_gait", count(r.n_with_gait));
        t.count("n_stable", count(r.n_stable));
        t.f64("stable_fraction", r.stable_fraction());
        let b = r.best.as_ref();
        t.i64("best_point_id", b.map(|b| b.point_id));
        t.i64("best_gait", b.map(|b| b.gait));
        t.f64("best_max_nontrivial", b.map(|b| b.max_nontrivial));
        t.bool("best_stable", b.map(|b| b.stable));
        t.f64("best_gain", b.and_then(|b| b.gain));
        let params = b.map(params_text);
        t.str("best_params", params.as_deref());
        for (d, _) in NAMED_DIRECTIONS {
            let k = r.crit(d);
            t.f64(&format!("crit_{d}"), k.and_then(|k| k.size));
            t.str(&format!("crit_{d}_failure"), k.and_then(|k| k.failure.as_deref()));
        }
        t.f64("torque_jump_td", b.and_then(|b| b.torque_jump_td));
        t.f64("torque_jump_to", b.and_then(|b| b.torque_jump_to));
        t.f64("peak_torque_total", b.and_then(|b| b.peak_torque_total));
        t.f64("hip_work_positive", b.and_then(|b| b.hip_work_positive));
        t.f64("step_length", b.and_then(|b| b.step_length));
        let a = r.basin.as_ref();
        t.i64("basin_point_id", a.map(|a| a.point_id));
        t.str("basin_status", a.map(|a| a.status.as_str()));
        t.f64("basin_survived_fraction", a.and_then(|a| a.survived_fraction));
        t.f64("basin_survived_se", a.and_then(|a| a.survived_se));
        t.f64("basin_gait_max_nontrivial", a.and_then(|a| a.gait_max_nontrivial));
        let note = if r.notes.is_empty() { None } else { Some(r.notes.join("; ")) };
        t.str("note", note.as_deref());
        t.end_row();
    }
    t.finish()
}

#[cfg(test)]
mod tests {
    use super::*;
    use fmch_model::Params;

    /// One hand-made gait row: the columns the comparison reads.
    #[derive(Clone)]
    struct G {
        pid: i64,
        hip: &'static str,
        speed: f64,
        gain: f64,
        gait: i64,
        lam: Option<f64>,
        stable: Option<bool>,
        /// crit_dphi_pos and its failure label; the other directions null.
        crit: (Option<f64>, Option<&'static str>),
        jump: f64,
    }

    fn g(pid: i64, hip: &'static str, speed: f64, gain: f64, lam: Option<f64>) -> G {
        let stable = lam.map(|l| l < 1.0 - 1e-6);
        let crit = if lam.is_some() { (Some(0.5 + pid as f64), Some("flight")) } else { (None, None) };
        G { pid, hip, speed, gain, gait: 0, lam, stable, crit, jump: if hip == "linear" { 40.0 } else { 0.0 } }
    }

    /// The part table of `rows`, every needed column present; model
    /// parameters at their defaults except the gain (`c` for fmch, `k_hip`
    /// for linear), which is a grid axis with `speed`.
    fn frame(rows: &[G]) -> Frame {
        let mut f = Frame::new();
        let n = rows.len();
        let fcol = |v: Vec<Option<f64>>| Values::F64(v);
        f.push("point_id", Values::I64(rows.iter().map(|r| Some(r.pid)).collect())).unwrap();
        f.push("hip", Values::Str(rows.iter().map(|r| Some(r.hip.to_string())).collect())).unwrap();
        f.push("speed", fcol(rows.iter().map(|r| Some(r.speed)).collect())).unwrap();
        let status = |r: &G| if r.lam.is_some() { "converged" } else { "exhausted" };
        f.push("status", Values::Str(rows.iter().map(|r| Some(status(r).to_string())).collect())).unwrap();
        f.push("gait", Values::I64(rows.iter().map(|r| Some(r.gait)).collect())).unwrap();
        f.push("max_nontrivial", fcol(rows.iter().map(|r| r.lam).collect())).unwrap();
        f.push("stable", Values::Bool(rows.iter().map(|r| r.stable).collect())).unwrap();
        let metric = |x: fn(&G) -> f64| fcol(rows.iter().map(|r| r.lam.map(|_| x(r))).collect());
        f.push("torque_jump_td", metric(|r| r.jump)).unwrap();
        f.push("torque_jump_to", metric(|r| r.jump)).unwrap();
        f.push("peak_torque_total", metric(|r| 10.0 + r.pid as f64)).unwrap();
        f.push("hip_work_positive", metric(|r| 0.1 * r.pid as f64)).unwrap();
        f.push("step_length", metric(|_| 0.2)).unwrap();
        f.push("i_sample", Values::I64(vec![None; n])).unwrap();
        for (d, _) in NAMED_DIRECTIONS {
            let (v, l): (Vec<_>, Vec<_>) = rows
                .iter()
                .map(|r| if d == "dphi_pos" { (r.crit.0, r.crit.1.map(str::to_string)) } else { (None, None) })
                .unzip();
            f.push(&format!("crit_{d}"), fcol(v)).unwrap();
            f.push(&format!("crit_{d}_failure"), Values::Str(l)).unwrap();
        }
        let p = Params::default();
        for name in PARAM_NAMES {
            let v = rows
                .iter()
                .map(|r| match (name, r.hip) {
                    ("c", "fmch") | ("k_hip", "linear") => Some(r.gain),
                    _ => p.get(name),
                })
                .collect();
            f.push(name, fcol(v)).unwrap();
        }
        for idx in *table::AXIS_INDEX_NAMES {
            let v = rows
                .iter()
                .map(|r| match (idx, r.hip) {
                    ("i_speed", _) | ("i_c", "fmch") | ("i_k_hip", "linear") => Some(0),
                    _ => None,
                })
                .collect();
            f.push(idx, Values::I64(v)).unwrap();
        }
        f
    }

    /// A `_basins.parquet` frame: one row per point (label rows collapsed)
    /// with the parameters of `rows` and the survived fractions given.
    fn basins(rows: &[(G, f64)]) -> Frame {
        let gaits: Vec<G> = rows.iter().map(|r| r.0.clone()).collect();
        let f = frame(&gaits);
        let mut b = Frame::new();
        for name in ["point_id", "hip", "speed"].iter().copied().chain(PARAM_NAMES) {
            b.push(name, f.get(name).unwrap().clone()).unwrap();
        }
        b.push("status", Values::Str(vec![Some("ok".into()); rows.len()])).unwrap();
        b.push("survived_fraction", Values::F64(rows.iter().map(|r| Some(r.1)).collect())).unwrap();
        b.push("survived_se", Values::F64(rows.iter().map(|r| Some((r.1 * (1.0 - r.1) / 100.0).sqrt())).collect()))
            .unwrap();
        b
    }

    fn table() -> Vec<G> {
        // Speed 1.0: FMCH at c = 0.1 (no gait), 0.3 (stable 0.95), 0.5
        // (two gaits: unstable 1.2 and stable 0.90); linear at 100 (stable
        // 0.80), 200 (unstable 1.1). Speed 0.8: FMCH at 0.3 only, no gait.
        let mut two = g(3, "fmch", 1.0, 0.5, Some(0.90));
        two.gait = 1;
        vec![
            g(1, "fmch", 1.0, 0.1, None),
            g(2, "fmch", 1.0, 0.3, Some(0.95)),
            g(3, "fmch", 1.0, 0.5, Some(1.2)),
            two,
            g(4, "linear", 1.0, 100.0, Some(0.80)),
            g(5, "linear", 1.0, 200.0, Some(1.1)),
            g(6, "fmch", 0.8, 0.3, None),
        ]
    }

    #[test]
    fn stable_fractions_and_best_gaits_of_a_hand_made_table() {
        // Expected values by counting the rows of `table()` by hand.
        let c = compare(&frame(&table()), None, None, &DEFAULT_HIPS, "t").unwrap();
        assert_eq!(c.directions, vec!["dphi_pos".to_string()]);
        assert!(c.missing_hips.is_empty());
        let keys: Vec<(f64, &str)> = c.rows.iter().map(|r| (r.speed, r.hip.as_str())).collect();
        // Speed 0.8 has no linear points: no row for it.
        assert_eq!(keys, vec![(0.8, "fmch"), (1.0, "fmch"), (1.0, "linear")]);
        let slow = &c.rows[0];
        assert_eq!((slow.n_points, slow.n_with_gait, slow.n_stable), (1, 0, 0));
        assert!(slow.best.is_none());
        let f = &c.rows[1];
        assert_eq!((f.n_points, f.n_with_gait, f.n_stable), (3, 2, 2));
        assert!((f.stable_fraction() - 2.0 / 3.0).abs() < 1e-15);
        let b = f.best.as_ref().unwrap();
        // The best is the second gait of point 3, not its first (1.2).
        assert_eq!((b.point_id, b.gait, b.max_nontrivial, b.stable), (3, 1, 0.90, true));
        assert_eq!(b.params, vec![("c".to_string(), 0.5)]);
        assert_eq!(b.gain, Some(0.5));
        assert_eq!(f.crit("dphi_pos").unwrap().size, Some(3.5));
        assert_eq!(f.crit("dphi_pos").unwrap().failure.as_deref(), Some("flight"));
        assert_eq!(f.crit("vx_pos").unwrap().failure, None);
        assert_eq!(
            (b.torque_jump_td, b.peak_torque_total, b.hip_work_positive),
            (Some(0.0), Some(13.0), Some(0.1 * 3.0))
        );
        let l = &c.rows[2];
        assert_eq!((l.n_points, l.n_with_gait, l.n_stable), (2, 2, 1));
        let b = l.best.as_ref().unwrap();
        assert_eq!((b.point_id, b.gain, b.torque_jump_to), (4, Some(100.0), Some(40.0)));
        assert_eq!(l.gain_name, Some("k_hip"));
    }

    #[test]
    fn ties_go_to_the_lowest_point() {
        let rows = vec![g(8, "fmch", 1.0, 0.4, Some(0.9)), g(7, "fmch", 1.0, 0.3, Some(0.9))];
        let c = compare(&frame(&rows), None, None, &["fmch"], "t").unwrap();
        assert_eq!(c.rows[0].best.as_ref().unwrap().point_id, 7);
    }

    #[test]
    fn the_basin_at_the_best_gaits_point_is_attached() {
        let t = table();
        // Basin points under other ids, matched by parameters: FMCH c = 0.5
        // (the best gait's point) and c = 0.3, linear k_hip = 100.
        let b = basins(&[
            (g(13, "fmch", 1.0, 0.5, Some(0.9)), 0.75),
            (g(12, "fmch", 1.0, 0.3, Some(0.95)), 0.5),
            (g(14, "linear", 1.0, 100.0, None), 0.25),
        ]);
        // The basin parts: the map of point 13 is around the gait 0.9, that
        // of 14 around another one (0.85, not the best linear gait's 0.80).
        let mut parts = Frame::new();
        parts.push("point_id", Values::I64(vec![Some(13), Some(13), Some(14)])).unwrap();
        parts.push("gait_max_nontrivial", Values::F64(vec![Some(0.9), Some(0.9), Some(0.85)])).unwrap();
        let c = compare(&frame(&t), Some(&b), Some(&parts), &DEFAULT_HIPS, "t").unwrap();
        let f = c.rows[1].basin.as_ref().unwrap();
        assert_eq!((f.point_id, f.survived_fraction, f.gait_max_nontrivial), (13, Some(0.75), Some(0.9)));
        assert!(c.rows[1].notes.is_empty(), "{:?}", c.rows[1].notes);
        let l = c.rows[2].basin.as_ref().unwrap();
        assert_eq!((l.point_id, l.survived_fraction), (14, Some(0.25)));
        assert!(c.rows[2].notes[0].contains("another gait"), "{:?}", c.rows[2].notes);
        // The speed-0.8 row has no gait: nothing to match.
        assert!(c.rows[0].basin.is_none());
        let md = markdown(&c, &|_| None);
        assert!(md.contains("| 0.750 ± 0.043 |"), "{md}");
    }

    #[test]
    fn a_basin_folder_over_other_points_is_refused() {
        let b = basins(&[(g(1, "fmch", 1.3, 0.5, Some(0.9)), 0.5)]);
        let e = compare(&frame(&table()), Some(&b), None, &DEFAULT_HIPS, "t").unwrap_err();
        assert_eq!(e, CompareError::BasinMismatch { best: 2, points: 1, speeds: "1.3".into() });
        let mut no_survived = Frame::new();
        for n in b.names().iter().filter(|n| *n != "survived_fraction") {
            no_survived.push(n, b.get(n).unwrap().clone()).unwrap();
        }
        let e = compare(&frame(&table()), Some(&no_survived), None, &DEFAULT_HIPS, "t").unwrap_err();
        assert!(e.to_string().contains("no column `survived_fraction`"), "{e}");
    }

    #[test]
    fn missing_robustness_is_an_error_naming_it() {
        // Columns gone (an older folder).
        let full = frame(&table());
        let mut old = Frame::new();
        for n in full.names().iter().filter(|n| !n.starts_with("crit_")) {
            old.push(n, full.get(n).unwrap().clone()).unwrap();
        }
        let e = compare(&old, None, None, &DEFAULT_HIPS, "the part files of x").unwrap_err();
        let text = e.to_string();
        assert!(text.starts_with("the part files of x has no columns `crit_dphi_pos`"), "{text}");
        assert!(text.contains("[robustness]"), "{text}");
        // Columns there but never computed.
        let mut rows = table();
        for r in &mut rows {
            r.crit = (None, None);
        }
        let e = compare(&frame(&rows), None, None, &DEFAULT_HIPS, "t").unwrap_err();
        assert_eq!(e, CompareError::NoRobustness { table: "t".into(), gaits: 5 });
    }

    #[test]
    fn absent_controllers_are_named() {
        let rows: Vec<G> = table().into_iter().filter(|r| r.hip == "fmch").collect();
        let c = compare(&frame(&rows), None, None, &DEFAULT_HIPS, "t").unwrap();
        assert_eq!(c.missing_hips, vec!["linear".to_string()]);
        assert!(notes(&c)[0].contains("no `linear` points"), "{:?}", notes(&c));
        let e = compare(&frame(&rows), None, None, &["vpp"], "t").unwrap_err();
        assert_eq!(e.to_string(), "t has no points of vpp; it has: fmch");
    }

    #[test]
    fn markdown_and_parquet_rows() {
        let mut rows = table();
        // Nothing up to the bound failed at the best linear gait.
        rows[4].crit = (None, Some("none"));
        let c = compare(&frame(&rows), None, None, &DEFAULT_HIPS, "t").unwrap();
        let md = markdown(&c, &|d| (d == "dphi_pos").then_some(10.0));
        let lines: Vec<&str> = md.lines().collect();
        assert_eq!(lines.len(), 2 + 3, "{md}");
        assert!(
            lines[0].starts_with("| speed | controller | stable / points | best \\|λ\\| | at | crit dphi+ [rad/s] |")
        );
        assert_eq!(
            lines[3], "| 1 m/s | FMCH | 2 / 3 (67 %) | 0.9000 | c = 0.5 m | 3.50 | 0 / 0 | 13.0 | 0.300 |",
            "{md}"
        );
        assert!(lines[4].contains("| > 10.0 | 40.0 / 40.0 |"), "{md}");
        let batch = to_batch(&c).unwrap();
        assert_eq!(batch.num_rows(), 3);
        assert_eq!(batch.num_columns(), columns().len());
        let f = Frame::from_batches(&[batch]).unwrap();
        assert_eq!(f.get("stable_fraction").unwrap().num(1), Some(2.0 / 3.0));
        assert_eq!(f.get("crit_dphi_pos_failure").unwrap().label(2).as_deref(), Some("none"));
        assert_eq!(f.get("crit_dphi_pos").unwrap().num(2), None);
        assert_eq!(f.get("best_params").unwrap().label(2).as_deref(), Some("k_hip = 100 N m/rad"));
    }

    #[test]
    fn numbers_are_printed_to_their_significant_digits() {
        assert_eq!(sig(0.0123456, 3), "0.0123");
        assert_eq!(sig(45.678, 3), "45.7");
        assert_eq!(sig(1.5e-7, 3), "1.50e-7");
        assert_eq!(sig(0.0, 3), "0");
    }
}
