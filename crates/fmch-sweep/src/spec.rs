//! Sweep specs: the TOML format, parsing and validation.
//!
//! A spec is refused before any work starts when it has an unknown key, a
//! value of the wrong type, an empty axis, an impossible range or a
//! parameter outside its allowed range; the error names the file, the key
//! and what was expected ([`SpecError`]). The format is documented in
//! `docs/sweep.md`; in short:
//!
//! ```toml
//! name = "demo"                 # folder name under --out
//! analysis = "fixed-points"     # or "survival"
//! hips = ["fmch", "linear"]     # each controller is a separate set of points
//!
//! [params]                      # base values (fmch_model::Params defaults otherwise)
//! k_n = 20
//! speed = 1.0                   # section speed, m/s, when it is not swept
//!
//! [[axis]]                      # grid axes, slowest first; the last varies fastest
//! name = "mu"
//! values = [0.2, 0.3, 0.4]
//!
//! [[axis]]
//! name = "speed"
//! linspace = { start = 0.5, stop = 1.3, num = 9 }
//!
//! [sample]                      # optional quasi-random box, crossed with the grid
//! method = "lhs"                # or "halton"
//! n = 100
//! seed = 1
//! box = { c = [0.1, 0.5], psi0 = [0.0, 0.1] }
//!
//! [options]                     # solver tolerances
//! rtol = 1e-10
//! seed_steps = 10
//! branches = "all"              # fixed-points: report every gait found ("follow": one)
//! ```

use crate::basin::{
    BasinMap, BasinSample, BasinSpec, CustomDirection, GaitChoice, GridAxis, Robustness, SampleKind, coord_index,
};
use crate::error::SpecError;
use crate::hash;
use crate::sample::{self, SampleMethod};
use fmch_model::{HipKind, LegKind, PARAM_NAMES, ParamError, Params, SectionState, SimOptions};
use fmch_poincare::basin::{CriticalOptions, NAMED_DIRECTIONS, SettleOptions, default_max};
use fmch_poincare::{FixedPointMode, FixedPointOptions, JacobianMethod, SearchOptions};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The largest spec file read, bytes (1 MiB; the shipped specs are ~1 kB).
pub const MAX_SPEC_BYTES: u64 = 1 << 20;

/// The name of the section-speed variable (not a [`Params`] field).
pub const SPEED: &str = "speed";

/// Every sweepable variable in canonical order: [`PARAM_NAMES`], then
/// `speed`. Output columns and sample dimensions follow this order.
pub fn variable_names() -> impl Iterator<Item = &'static str> {
    PARAM_NAMES.iter().copied().chain(std::iter::once(SPEED))
}

fn canonical_name(name: &str) -> Option<&'static str> {
    variable_names().find(|n| *n == name)
}

fn expected_names() -> String {
    let v: Vec<String> = variable_names().map(|n| format!("`{n}`")).collect();
    format!("one of {}", v.join(", "))
}

/// One grid axis: a variable and its values, in the order given.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    /// The variable (a [`PARAM_NAMES`] entry or `speed`).
    pub name: &'static str,
    /// Its values.
    pub values: Vec<f64>,
    /// The controllers it applies to (`None`: all). The others keep the
    /// base value of the variable and do not repeat over this axis.
    pub hips: Option<Vec<HipKind>>,
}

impl Axis {
    /// Whether the axis applies to controller `h`.
    pub fn applies(&self, h: HipKind) -> bool {
        self.hips.as_ref().is_none_or(|v| v.contains(&h))
    }
}

/// A quasi-random sample of a box, crossed with the grid axes.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// The method.
    pub method: SampleMethod,
    /// Number of points.
    pub n: usize,
    /// The seed.
    pub seed: u64,
    /// Dimensions in canonical order, with their bounds `[lo, hi]`.
    pub dims: Vec<(&'static str, f64, f64)>,
    /// The points, row-major (`n * dims.len()` values, already scaled).
    pub points: Vec<f64>,
}

impl Sample {
    /// The coordinates of sample point `i`.
    pub fn point(&self, i: usize) -> &[f64] {
        let d = self.dims.len();
        &self.points[i * d..(i + 1) * d]
    }
}

/// Which gaits the `fixed-points` analysis reports where several branches
/// of gaits coexist (option `branches`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Branches {
    /// One solve per point: warm-started from the last converged gait of
    /// the chunk (the branch being followed along the fastest axis), cold
    /// from the paper's initial condition when there is none. One row per
    /// point.
    Follow,
    /// As `Follow`, and a point that was warm-started is also solved cold;
    /// every distinct converged gait gets its own row.
    All,
}

impl Branches {
    /// Name in specs: `follow` or `all`.
    pub fn name(self) -> &'static str {
        match self {
            Branches::Follow => "follow",
            Branches::All => "all",
        }
    }
}

/// The `branches` mode of a spec that does not say.
pub const DEFAULT_BRANCHES: Branches = Branches::All;

/// What is computed at every point.
#[derive(Debug, Clone, PartialEq)]
pub enum Analysis {
    /// Periodic gaits with `fmch_poincare::find_fixed_point`.
    FixedPoints {
        /// Solver options (`seed_steps` applies to the walked seeds).
        options: FixedPointOptions,
        /// The gait search (its `fixed_point` is replaced by `options`).
        search: Box<SearchOptions>,
        /// A user's seed (`[seed]`: `y_h`, `vy`, `phi`, `dphi`; `vx` is each
        /// point's speed), tried first at every point.
        seed: Option<SectionState>,
        /// Which gaits are reported where several coexist.
        branches: Branches,
        /// Run the flood fill after the first pass (option `flood`, default
        /// true; unsharded runs only).
        flood: bool,
        /// Critical perturbations of every gait (`[robustness]`), if asked.
        robustness: Option<Robustness>,
    },
    /// Basins of attraction: per point the gait search, then a map of
    /// initial states around one gait ([`crate::basin`]).
    Basin {
        /// Solver options of the gait search.
        options: FixedPointOptions,
        /// The gait search.
        search: Box<SearchOptions>,
        /// A user's seed, tried first.
        seed: Option<SectionState>,
        /// The map.
        basin: BasinSpec,
        /// Critical perturbations of the mapped gait, if asked.
        robustness: Option<Robustness>,
    },
    /// A walk of up to `steps` steps from `initial` (with `vx` = the
    /// point's speed).
    Survival {
        /// Simulation options.
        sim: SimOptions,
        /// Steps to simulate.
        steps: usize,
        /// Initial section state; its `vx` is replaced by the speed.
        initial: SectionState,
    },
}

impl Analysis {
    /// Whether the spec asks for the flood fill (a `fixed-points` sweep
    /// without `flood = false`).
    pub fn wants_flood(&self) -> bool {
        matches!(self, Analysis::FixedPoints { flood: true, .. })
    }

    /// Name in specs and metadata: `fixed-points`, `basin` or `survival`.
    pub fn name(&self) -> &'static str {
        match self {
            Analysis::FixedPoints { .. } => "fixed-points",
            Analysis::Basin { .. } => "basin",
            Analysis::Survival { .. } => "survival",
        }
    }
}

/// How points are grouped into chunks and part files.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    /// Most points in one chunk (a run along the fastest axis); `None`: a
    /// whole line of the fastest axis.
    pub chunk_size: Option<usize>,
    /// Chunks per part file.
    pub chunks_per_part: usize,
}

/// A validated sweep spec.
#[derive(Debug, Clone, PartialEq)]
pub struct Spec {
    /// The file it was read from (for messages).
    pub file: PathBuf,
    /// The spec's text, as read.
    pub text: String,
    /// FNV-1a 64 of the canonical form of the parsed TOML
    /// ([`hash::canonical`]): comments and layout do not change it.
    pub hash: u64,
    /// Sweep name; the result folder is `<out>/<name>`.
    pub name: String,
    /// Free text.
    pub description: Option<String>,
    /// The analysis.
    pub analysis: Analysis,
    /// The hip controllers, each a separate set of points, in the order given.
    pub hips: Vec<HipKind>,
    /// Base parameters (`hip` is overwritten per point).
    pub base: Params,
    /// Base section speed, m/s.
    pub base_speed: f64,
    /// Grid axes, slowest first.
    pub axes: Vec<Axis>,
    /// The quasi-random box, if any.
    pub sample: Option<Sample>,
    /// Chunk and part sizes.
    pub layout: Layout,
}

// ---------------------------------------------------------------- raw TOML

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSpec {
    name: String,
    #[serde(default)]
    description: Option<String>,
    analysis: String,
    hips: Vec<String>,
    #[serde(default)]
    params: toml::Table,
    #[serde(default)]
    axis: Vec<RawAxis>,
    #[serde(default)]
    sample: Option<RawSample>,
    #[serde(default)]
    options: RawOptions,
    #[serde(default)]
    survival: Option<RawSurvival>,
    #[serde(default)]
    seed: Option<RawInitial>,
    #[serde(default)]
    basin: Option<RawBasin>,
    #[serde(default)]
    robustness: Option<RawRobustness>,
    #[serde(default)]
    layout: RawLayout,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawBasin {
    #[serde(default)]
    gait: Option<toml::Value>,
    steps: Option<i64>,
    tol: Option<f64>,
    x: Option<RawGridAxis>,
    y: Option<RawGridAxis>,
    refine: Option<i64>,
    entropy_box: Option<i64>,
    sample: Option<RawBasinSample>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawGridAxis {
    coord: String,
    from: f64,
    to: f64,
    num: i64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawBasinSample {
    method: String,
    n: i64,
    #[serde(default)]
    seed: i64,
    #[serde(default, rename = "box")]
    bounds: Option<BTreeMap<String, Vec<f64>>>,
    #[serde(default)]
    sigma: Option<BTreeMap<String, f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRobustness {
    directions: Option<Vec<String>>,
    steps: Option<i64>,
    tol: Option<f64>,
    scan: Option<i64>,
    rtol: Option<f64>,
    max_dphi: Option<f64>,
    max_vx: Option<f64>,
    max_y_h: Option<f64>,
    #[serde(default)]
    custom: Vec<RawCustomDirection>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCustomDirection {
    name: String,
    vector: Vec<f64>,
    max: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawAxis {
    name: String,
    #[serde(default)]
    values: Option<Vec<f64>>,
    #[serde(default)]
    linspace: Option<RawLinspace>,
    #[serde(default)]
    hips: Option<Vec<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLinspace {
    start: f64,
    stop: f64,
    num: i64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSample {
    method: String,
    n: i64,
    #[serde(default)]
    seed: i64,
    #[serde(rename = "box")]
    bounds: BTreeMap<String, Vec<f64>>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawOptions {
    // Integrator and limits (both analyses).
    rtol: Option<f64>,
    atol: Option<f64>,
    h_max: Option<f64>,
    h_min: Option<f64>,
    max_steps: Option<i64>,
    event_tol: Option<f64>,
    method: Option<fmch_model::Method>,
    y_h_min: Option<f64>,
    trunk_max: Option<f64>,
    t_max: Option<f64>,
    // Fixed points only.
    tol: Option<f64>,
    max_iter: Option<i64>,
    jacobian: Option<JacobianMethod>,
    fd_step: Option<f64>,
    mode: Option<FixedPointMode>,
    seed_steps: Option<i64>,
    stability_margin: Option<f64>,
    branches: Option<Branches>,
    grid_starts: Option<i64>,
    flood: Option<bool>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSurvival {
    steps: i64,
    #[serde(default)]
    initial: RawInitial,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawInitial {
    y_h: Option<f64>,
    vy: Option<f64>,
    phi: Option<f64>,
    dphi: Option<f64>,
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RawLayout {
    chunk_size: Option<i64>,
    chunks_per_part: Option<i64>,
}

// ---------------------------------------------------------------- checks

/// Seed steps before Newton on a cold start when the spec does not say.
pub const DEFAULT_SEED_STEPS: usize = 10;
/// Points per part file aimed at when `chunks_per_part` is not given.
pub const DEFAULT_POINTS_PER_PART: usize = 256;
/// The largest number of points a spec may have.
pub const MAX_POINTS: u64 = 1 << 40;
/// A chunk's length when `layout.chunk_size` is not given: a whole line of
/// the fastest axis, but at most this many points, so that a long fastest
/// axis (say 2e7 values) still gives bounded parts, parallel work and
/// resumable progress.
pub const DEFAULT_MAX_CHUNK: usize = 1024;
/// The largest `layout.chunk_size`.
pub const MAX_CHUNK_SIZE: usize = 100_000;
/// The most points in one part file (a part is computed and held in memory
/// as a unit).
pub const MAX_PART_POINTS: u64 = 1_000_000;
/// The most part files of a spec (a run keeps the list of its parts).
pub const MAX_PARTS: u64 = 10_000_000;

struct Ctx<'a> {
    file: &'a Path,
}

impl Ctx<'_> {
    fn bad(&self, key: impl Into<String>, expected: impl Into<String>, found: impl std::fmt::Display) -> SpecError {
        SpecError::Invalid {
            file: self.file.to_path_buf(),
            key: key.into(),
            expected: expected.into(),
            found: found.to_string(),
        }
    }
    fn finite(&self, key: &str, v: f64) -> Result<f64, SpecError> {
        if v.is_finite() { Ok(v) } else { Err(self.bad(key, "a finite number", v)) }
    }
    fn positive(&self, key: &str, v: f64) -> Result<f64, SpecError> {
        if v.is_finite() && v > 0.0 { Ok(v) } else { Err(self.bad(key, "a finite number > 0", v)) }
    }
    fn count(&self, key: &str, v: i64, min: i64) -> Result<usize, SpecError> {
        if v >= min {
            usize::try_from(v).map_err(|_| self.bad(key, "a smaller integer", v))
        } else {
            Err(self.bad(key, format!("an integer >= {min}"), v))
        }
    }
}

fn toml_type(v: &toml::Value) -> &'static str {
    match v {
        toml::Value::String(_) => "a string",
        toml::Value::Integer(_) => "an integer",
        toml::Value::Float(_) => "a float",
        toml::Value::Boolean(_) => "a boolean",
        toml::Value::Datetime(_) => "a datetime",
        toml::Value::Array(_) => "an array",
        toml::Value::Table(_) => "a table",
    }
}

impl Spec {
    /// Reads and validates a spec file.
    pub fn from_file(path: impl AsRef<Path>) -> Result<Spec, SpecError> {
        let path = path.as_ref();
        let read = |source| SpecError::Read { file: path.to_path_buf(), source };
        // Only a regular file of a sane size (`/dev/zero` or a FIFO would
        // never end).
        let meta = std::fs::metadata(path).map_err(read)?;
        if !meta.is_file() || meta.len() > MAX_SPEC_BYTES {
            let why = if meta.is_file() {
                format!("{} bytes, more than the {MAX_SPEC_BYTES} a spec may have", meta.len())
            } else {
                "not a regular file".to_string()
            };
            return Err(read(std::io::Error::new(std::io::ErrorKind::InvalidInput, why)));
        }
        let text = std::fs::read_to_string(path).map_err(read)?;
        Spec::parse(path, &text)
    }

    /// Validates a spec's text; `file` names it in errors.
    ///
    /// serde reads the text into the raw tables (unknown keys and wrong
    /// types are refused there); each table is then checked by a function
    /// of its own whose errors name the key and its allowed range.
    pub fn parse(file: impl AsRef<Path>, text: &str) -> Result<Spec, SpecError> {
        let file = file.as_ref();
        let cx = Ctx { file };
        let parse_err = |e: toml::de::Error| SpecError::Parse {
            file: file.to_path_buf(),
            message: e.to_string().trim_end().to_string(),
        };
        let doc: toml::Value = toml::from_str(text).map_err(parse_err)?;
        let raw: RawSpec = toml::from_str(text).map_err(parse_err)?;
        let hash = hash::fnv1a64(hash::canonical(&doc).as_bytes());

        check_name(&cx, &raw.name)?;
        let hips = parse_hips(&cx, &raw.hips)?;
        let (base, base_speed) = parse_params(&cx, &raw.params)?;
        let axes = parse_axes(&cx, &raw.axis, &raw.hips, &hips)?;
        let sample = raw.sample.as_ref().map(|s| parse_sample(&cx, s, &axes)).transpose()?;
        let n_sample = sample.as_ref().map_or(1, |s| s.n as u64);
        let total = count_points(&cx, &hips, &axes, n_sample)?;
        let layout = parse_layout(&cx, &raw.layout, &hips, &axes, n_sample, total)?;
        // Ranges: every corner of the box spanned by the swept parameters.
        validate_ranges(&cx, &base, base_speed, &axes, sample.as_ref())?;
        let sweep = Swept { base: &base, axes: &axes, sample: sample.as_ref() };
        let analysis = match raw.analysis.as_str() {
            kind @ ("fixed-points" | "fixed_points" | "basin") => {
                parse_fixed_points(&cx, &raw, kind == "basin", &sweep, total)?
            }
            "survival" => parse_survival(&cx, &raw, &sweep)?,
            other => {
                return Err(cx.bad("analysis", "\"fixed-points\", \"basin\" or \"survival\"", format!("{other:?}")));
            }
        };

        Ok(Spec {
            file: file.to_path_buf(),
            text: text.to_string(),
            hash,
            name: raw.name,
            description: raw.description,
            analysis,
            hips,
            base,
            base_speed,
            axes,
            sample,
            layout,
        })
    }

    /// The hash as hex.
    pub fn hash_hex(&self) -> String {
        hash::hex(self.hash)
    }

    /// The grid axes that apply to controller `h`, slowest first.
    pub fn axes_of(&self, h: HipKind) -> impl Iterator<Item = &Axis> {
        self.axes.iter().filter(move |a| a.applies(h))
    }

    /// Points of controller `h` (sample size times its grid size).
    pub fn points_of(&self, h: HipKind) -> u64 {
        let grid: u64 = self.axes_of(h).map(|a| a.values.len() as u64).product();
        grid * self.sample.as_ref().map_or(1, |s| s.n as u64)
    }

    /// Total points.
    pub fn total_points(&self) -> u64 {
        self.hips.iter().map(|&h| self.points_of(h)).sum()
    }
}

/// The base parameters and the swept values, for the checks that must hold
/// over the whole sweep.
struct Swept<'a> {
    base: &'a Params,
    axes: &'a [Axis],
    sample: Option<&'a Sample>,
}

/// Sets `slot` from an optional key, through `check` (which names the key
/// and its range in its error); an absent key leaves the default.
fn set<T, U>(slot: &mut T, given: Option<U>, check: impl FnOnce(U) -> Result<T, SpecError>) -> Result<(), SpecError> {
    if let Some(v) = given {
        *slot = check(v)?;
    }
    Ok(())
}

/// `name`: a plain folder name.
fn check_name(cx: &Ctx<'_>, name: &str) -> Result<(), SpecError> {
    let ok = !name.is_empty()
        && name.len() <= 100
        && !name.starts_with('.')
        && name.chars().all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c));
    if ok {
        Ok(())
    } else {
        Err(cx.bad(
            "name",
            "a folder name of 1 to 100 letters, digits, `-`, `_` or `.` (not starting with `.`)",
            format!("{name:?}"),
        ))
    }
}

/// `hips`: a non-empty list of controllers, each once.
fn parse_hips(cx: &Ctx<'_>, names: &[String]) -> Result<Vec<HipKind>, SpecError> {
    if names.is_empty() {
        return Err(cx.bad("hips", "a non-empty list of fmch, fmch_general, linear, vpp, none", "[]"));
    }
    let mut hips = Vec::new();
    for (i, h) in names.iter().enumerate() {
        let k = HipKind::parse(h).ok_or_else(|| {
            cx.bad(format!("hips[{i}]"), "one of fmch, fmch_general, linear, vpp, none", format!("{h:?}"))
        })?;
        if hips.contains(&k) {
            return Err(cx.bad(format!("hips[{i}]"), "each controller once", format!("{h:?} twice")));
        }
        hips.push(k);
    }
    Ok(hips)
}

/// `[params]`: finite values of parameters by name (ranges are checked
/// over the whole sweep by [`validate_ranges`]), `speed` and `leg`; the
/// base parameters and the base speed (m/s).
fn parse_params(cx: &Ctx<'_>, table: &toml::Table) -> Result<(Params, f64), SpecError> {
    let mut base = Params::default();
    let mut base_speed = 1.0;
    for (key, v) in table {
        let k = format!("params.{key}");
        if key == "leg" {
            let s = v.as_str().ok_or_else(|| cx.bad(&k, "a string (vbla or fixed_angle)", toml_type(v)))?;
            base.leg = LegKind::parse(s).ok_or_else(|| cx.bad(&k, "vbla or fixed_angle", format!("{s:?}")))?;
            continue;
        }
        if key == "hip" {
            return Err(cx.bad(&k, "no `hip` here: list the controllers in `hips`", "a `hip` key"));
        }
        let Some(name) = canonical_name(key) else {
            return Err(cx.bad(&k, format!("a parameter name: {} or `leg`", expected_names()), "an unknown key"));
        };
        let x = match v {
            toml::Value::Float(f) => *f,
            toml::Value::Integer(i) => *i as f64,
            other => return Err(cx.bad(&k, "a number", toml_type(other))),
        };
        let x = cx.finite(&k, x)?;
        if name == SPEED {
            base_speed = x;
        } else {
            base.set(name, x);
        }
    }
    Ok((base, base_speed))
}

/// `[[axis]]`: each variable once, with `values` or a `linspace`, and
/// optionally the controllers (of `hips`) it applies to.
fn parse_axes(cx: &Ctx<'_>, raw: &[RawAxis], hip_names: &[String], hips: &[HipKind]) -> Result<Vec<Axis>, SpecError> {
    let mut axes: Vec<Axis> = Vec::new();
    for (i, a) in raw.iter().enumerate() {
        let name = canonical_name(&a.name)
            .ok_or_else(|| cx.bad(format!("axis[{i}].name"), expected_names(), format!("{:?}", a.name)))?;
        let label = format!("axis[{name}]");
        if axes.iter().any(|b| b.name == name) {
            return Err(cx.bad(format!("{label}.name"), "each variable on one axis only", format!("{name:?} twice")));
        }
        let values = axis_values(cx, &label, a)?;
        let hips = a.hips.as_ref().map(|list| axis_hips(cx, &label, list, hip_names, hips)).transpose()?;
        axes.push(Axis { name, values, hips });
    }
    Ok(axes)
}

/// An axis's `values` (finite, non-empty) or `linspace` (finite ends, 1 to
/// 1e8 values).
fn axis_values(cx: &Ctx<'_>, label: &str, a: &RawAxis) -> Result<Vec<f64>, SpecError> {
    match (&a.values, &a.linspace) {
        (Some(v), None) => {
            if v.is_empty() {
                return Err(cx.bad(format!("{label}.values"), "a non-empty list of numbers", "[]"));
            }
            for (j, x) in v.iter().enumerate() {
                cx.finite(&format!("{label}.values[{j}]"), *x)?;
            }
            Ok(v.clone())
        }
        (None, Some(l)) => {
            let start = cx.finite(&format!("{label}.linspace.start"), l.start)?;
            let stop = cx.finite(&format!("{label}.linspace.stop"), l.stop)?;
            let num = cx.count(&format!("{label}.linspace.num"), l.num, 1)?;
            if num > 100_000_000 {
                return Err(cx.bad(format!("{label}.linspace.num"), "at most 100000000", num));
            }
            Ok(linspace(start, stop, num))
        }
        (Some(_), Some(_)) => Err(cx.bad(label, "exactly one of `values` or `linspace`", "both")),
        (None, None) => Err(cx.bad(label, "exactly one of `values` or `linspace`", "neither")),
    }
}

/// An axis's `hips`: a non-empty list of controllers of the spec's `hips`.
fn axis_hips(
    cx: &Ctx<'_>,
    label: &str,
    list: &[String],
    hip_names: &[String],
    hips: &[HipKind],
) -> Result<Vec<HipKind>, SpecError> {
    if list.is_empty() {
        return Err(cx.bad(format!("{label}.hips"), "a non-empty list of controllers of `hips`", "[]"));
    }
    list.iter()
        .enumerate()
        .map(|(j, h)| {
            HipKind::parse(h).filter(|k| hips.contains(k)).ok_or_else(|| {
                cx.bad(
                    format!("{label}.hips[{j}]"),
                    format!("one of the controllers in `hips` ({})", hip_names.join(", ")),
                    format!("{h:?}"),
                )
            })
        })
        .collect()
}

/// `[sample]`: the method, 1 to 1e8 points, a seed >= 0 and a box of
/// variables that are not grid axes, each `[lo, hi]` with `lo <= hi`; the
/// points are drawn here.
fn parse_sample(cx: &Ctx<'_>, s: &RawSample, axes: &[Axis]) -> Result<Sample, SpecError> {
    let method = match s.method.as_str() {
        "lhs" | "latin_hypercube" | "latin-hypercube" => SampleMethod::LatinHypercube,
        "halton" => SampleMethod::Halton,
        other => return Err(cx.bad("sample.method", "\"lhs\" or \"halton\"", format!("{other:?}"))),
    };
    let n = cx.count("sample.n", s.n, 1)?;
    if n > 100_000_000 {
        return Err(cx.bad("sample.n", "at most 100000000", n));
    }
    let seed = u64::try_from(s.seed).map_err(|_| cx.bad("sample.seed", "an integer >= 0", s.seed))?;
    if s.bounds.is_empty() {
        return Err(cx.bad("sample.box", "at least one `name = [lo, hi]`", "an empty table"));
    }
    let mut dims = Vec::new();
    for (key, b) in &s.bounds {
        let k = format!("sample.box.{key}");
        let name = canonical_name(key).ok_or_else(|| cx.bad(&k, expected_names(), "an unknown name"))?;
        if axes.iter().any(|a| a.name == name) {
            return Err(cx.bad(&k, "a variable that is not also a grid axis", format!("axis {name:?}")));
        }
        let [lo, hi] = b[..] else {
            return Err(cx.bad(&k, "[lo, hi]", format!("an array of {} numbers", b.len())));
        };
        let lo = cx.finite(&format!("{k}[0]"), lo)?;
        let hi = cx.finite(&format!("{k}[1]"), hi)?;
        if lo > hi {
            return Err(cx.bad(&k, "lo <= hi", format!("[{lo}, {hi}]")));
        }
        dims.push((name, lo, hi));
    }
    // Canonical order, whatever the order in the file.
    dims.sort_by_key(|(name, _, _)| variable_names().position(|n| n == *name));
    let unit = sample::unit_sample(method, n, dims.len(), seed);
    let d = dims.len();
    let points = unit
        .iter()
        .enumerate()
        .map(|(i, u)| {
            let (_, lo, hi) = dims[i % d];
            lo + u * (hi - lo)
        })
        .collect();
    Ok(Sample { method, n, seed, dims, points })
}

/// The number of points (per controller its grid times the sample), at most
/// [`MAX_POINTS`].
fn count_points(cx: &Ctx<'_>, hips: &[HipKind], axes: &[Axis], n_sample: u64) -> Result<u64, SpecError> {
    let mut total = 0u64;
    for &h in hips {
        let grid = axes.iter().filter(|a| a.applies(h)).fold(1u64, |acc, a| acc.saturating_mul(a.values.len() as u64));
        total = total.saturating_add(grid.saturating_mul(n_sample));
    }
    if total > MAX_POINTS {
        return Err(cx.bad("axis", format!("at most {MAX_POINTS} points in all"), total));
    }
    Ok(total)
}

/// `[layout]`: `chunk_size` in [1, [`MAX_CHUNK_SIZE`]], `chunks_per_part` at
/// least 1, at most [`MAX_PART_POINTS`] points per part and [`MAX_PARTS`]
/// parts.
fn parse_layout(
    cx: &Ctx<'_>,
    raw: &RawLayout,
    hips: &[HipKind],
    axes: &[Axis],
    n_sample: u64,
    total: u64,
) -> Result<Layout, SpecError> {
    let longest_line =
        hips.iter().map(|&h| axes.iter().rev().find(|a| a.applies(h)).map_or(1, |a| a.values.len())).max().unwrap_or(1);
    let chunk_size = match raw.chunk_size {
        Some(v) => {
            let c = cx.count("layout.chunk_size", v, 1)?;
            if c > MAX_CHUNK_SIZE {
                return Err(cx.bad("layout.chunk_size", format!("an integer in [1, {MAX_CHUNK_SIZE}]"), c));
            }
            Some(c)
        }
        None => None,
    };
    let effective_chunk = chunk_size.unwrap_or(DEFAULT_MAX_CHUNK).min(longest_line);
    let chunks_per_part = match raw.chunks_per_part {
        Some(v) => cx.count("layout.chunks_per_part", v, 1)?,
        None => DEFAULT_POINTS_PER_PART.div_ceil(effective_chunk).max(1),
    };
    let part_points = (effective_chunk as u64).saturating_mul(chunks_per_part as u64);
    if part_points > MAX_PART_POINTS {
        return Err(cx.bad(
            "layout",
            format!("at most {MAX_PART_POINTS} points per part file (chunk_size x chunks_per_part)"),
            part_points,
        ));
    }
    // Parts: a run lists its parts (a few bytes each), so their number
    // is bounded too; the point count alone allows 2^40 points.
    let mut parts = 0u64;
    for &h in hips {
        let applying: Vec<&Axis> = axes.iter().filter(|a| a.applies(h)).collect();
        let line = applying.last().map_or(1, |a| a.values.len() as u64);
        let grid = applying.iter().fold(1u64, |acc, a| acc.saturating_mul(a.values.len() as u64));
        let chunk = (chunk_size.unwrap_or(DEFAULT_MAX_CHUNK) as u64).clamp(1, line);
        let chunks = (grid.saturating_mul(n_sample) / line).saturating_mul(line.div_ceil(chunk));
        parts = parts.saturating_add(chunks.div_ceil(chunks_per_part as u64));
    }
    if parts > MAX_PARTS {
        return Err(cx.bad(
            "axis",
            format!(
                "at most {MAX_PARTS} part files ({total} points in {parts} parts: fewer points, or a larger \
                 [layout] chunks_per_part)"
            ),
            parts,
        ));
    }
    Ok(Layout { chunk_size, chunks_per_part })
}

/// `analysis = "fixed-points"` (or `"basin"` with `basin`): the solver and
/// search options, the seed, `[robustness]` and, for a basin, `[basin]`.
fn parse_fixed_points(
    cx: &Ctx<'_>,
    raw: &RawSpec,
    is_basin: bool,
    sweep: &Swept<'_>,
    total: u64,
) -> Result<Analysis, SpecError> {
    let kind = if is_basin { "basin" } else { "fixed-points" };
    let o = &raw.options;
    if raw.survival.is_some() {
        return Err(cx.bad("survival", format!("no [survival] table with analysis = \"{kind}\""), "one"));
    }
    if !is_basin && raw.basin.is_some() {
        return Err(cx.bad("basin", "a [basin] table only with analysis = \"basin\"", "one"));
    }
    if is_basin {
        for (k, given) in [("branches", o.branches.is_some()), ("flood", o.flood.is_some())] {
            if given {
                return Err(cx.bad(
                    format!("options.{k}"),
                    "a key of analysis \"fixed-points\" only (a basin maps one gait per point)",
                    "it with analysis = \"basin\"",
                ));
            }
        }
    }
    let mut options = FixedPointOptions { seed_steps: DEFAULT_SEED_STEPS, ..Default::default() };
    options.sim = o.sim(cx, options.sim)?;
    set(&mut options.tol, o.tol, |v| cx.positive("options.tol", v))?;
    set(&mut options.max_iter, o.max_iter, |v| cx.count("options.max_iter", v, 1))?;
    set(&mut options.jacobian, o.jacobian, Ok)?;
    set(&mut options.fd_step, o.fd_step, |v| cx.positive("options.fd_step", v))?;
    set(&mut options.mode, o.mode, Ok)?;
    set(&mut options.seed_steps, o.seed_steps, |v| cx.count("options.seed_steps", v, 0))?;
    set(&mut options.stability_margin, o.stability_margin, |v| {
        let v = cx.finite("options.stability_margin", v)?;
        if (0.0..1.0).contains(&v) { Ok(v) } else { Err(cx.bad("options.stability_margin", "a number in [0, 1)", v)) }
    })?;
    check_sim(cx, &options.sim, sweep)?;
    let mut search = SearchOptions::default();
    set(&mut search.grid_starts, o.grid_starts, |v| {
        let n = cx.count("options.grid_starts", v, 0)?;
        if n <= 10_000 { Ok(n) } else { Err(cx.bad("options.grid_starts", "an integer in [0, 10000]", v)) }
    })?;
    // Every option against the solver's own ranges, before any work (a value
    // out of range would otherwise turn every point into an `invalid_params`
    // row).
    let solver = |e: ParamError| cx.bad(format!("options.{}", e.field), e.expected, short(e.value));
    let l0 = sweep.base.l0;
    options.validate(l0).map_err(solver)?;
    SearchOptions { fixed_point: options, ..search }.validate(l0).map_err(solver)?;
    let seed = raw.seed.as_ref().map(|r| section_state(cx, r, "seed")).transpose()?;
    let robustness = raw.robustness.as_ref().map(|r| parse_robustness(cx, r)).transpose()?;
    if is_basin {
        let Some(b) = &raw.basin else {
            return Err(cx.bad("basin", "a [basin] table for analysis = \"basin\"", "none"));
        };
        let basin = parse_basin(cx, b, total)?;
        Ok(Analysis::Basin { options, search: Box::new(search), seed, basin, robustness })
    } else {
        Ok(Analysis::FixedPoints {
            options,
            search: Box::new(search),
            seed,
            branches: o.branches.unwrap_or(DEFAULT_BRANCHES),
            flood: o.flood.unwrap_or(true),
            robustness,
        })
    }
}

/// `analysis = "survival"`: `[survival]` (`steps` in [1, 1e7], the initial
/// state) and the integrator and limit keys of `[options]`; the keys of the
/// fixed-points analyses are refused.
fn parse_survival(cx: &Ctx<'_>, raw: &RawSpec, sweep: &Swept<'_>) -> Result<Analysis, SpecError> {
    let o = &raw.options;
    let tables =
        [("seed", raw.seed.is_some()), ("basin", raw.basin.is_some()), ("robustness", raw.robustness.is_some())];
    let options = o.fixed_point_keys().into_iter().map(|(k, given)| (format!("options.{k}"), given));
    if let Some((key, _)) = options.chain(tables.map(|(k, given)| (k.to_string(), given))).find(|(_, given)| *given) {
        return Err(cx.bad(
            key,
            "a key of analysis \"fixed-points\" only (survival takes the integrator and limit keys)",
            "it with analysis = \"survival\"",
        ));
    }
    let Some(s) = &raw.survival else {
        return Err(cx.bad("survival", "a [survival] table with `steps` for analysis = \"survival\"", "none"));
    };
    let steps = cx.count("survival.steps", s.steps, 1)?;
    if steps > 10_000_000 {
        return Err(cx.bad("survival.steps", "at most 10000000", steps));
    }
    let initial = section_state(cx, &s.initial, "survival.initial")?;
    let sim = o.sim(cx, SimOptions::default())?;
    check_sim(cx, &sim, sweep)?;
    Ok(Analysis::Survival { sim, steps, initial })
}

/// A number for a message: `1e308`, not 309 digits.
fn short(v: f64) -> String {
    if v != 0.0 && v.is_finite() && !(1e-4..1e16).contains(&v.abs()) { format!("{v:e}") } else { format!("{v}") }
}

/// `num` evenly spaced values from `start` to `stop`, both included (as
/// numpy's `linspace`), computed so that the decimals the spec implies come
/// out exactly: `linspace(0.2, 0.4, 9)[4]` is the double nearest to 0.3
/// (what `0.3` in a query means), not `0.30000000000000004`.
///
/// When `start`, `stop` and the step `(stop - start) / (num - 1)` are all
/// decimals with at most 12 digits after the point (`d` digits, the fewest
/// that do), value `i` is `(S + i K) / 10^d` with the integers `S = start
/// 10^d` and `K = step 10^d`: one correctly rounded division, so it is the
/// double nearest to that decimal. Otherwise (a step such as 1/3) value `i`
/// is `start + i step`, and the last value is `stop` exactly.
pub fn linspace(start: f64, stop: f64, num: usize) -> Vec<f64> {
    match num {
        0 => vec![],
        1 => vec![start],
        _ => {
            let step = (stop - start) / (num - 1) as f64;
            if let Some((s, k, scale)) = decimal_grid(start, stop, num) {
                return (0..num).map(|i| (s + i as f64 * k) / scale).collect();
            }
            (0..num).map(|i| if i == num - 1 { stop } else { start + i as f64 * step }).collect()
        }
    }
}

/// `(S, K, 10^d)` of [`linspace`]'s exact decimal form, when there is one
/// with every integer below 2^53 (so that `S + i K` is exact).
fn decimal_grid(start: f64, stop: f64, num: usize) -> Option<(f64, f64, f64)> {
    let n = (num - 1) as f64;
    // An integer in f64, if `x` is one to a relative 1e-9 (decimal input
    // such as 0.2 is 0.2000000000000000111 in binary).
    let int = |x: f64| {
        let r = x.round();
        ((x - r).abs() <= 1e-9 * x.abs().max(1.0) && r.abs() < 2f64.powi(53)).then_some(r)
    };
    for d in 0..=12 {
        let scale = 10f64.powi(d);
        let (Some(s), Some(e)) = (int(start * scale), int(stop * scale)) else { continue };
        let k = (e - s) / n;
        if k.fract() != 0.0 || (s + n * k).abs() >= 2f64.powi(53) {
            continue;
        }
        return Some((s, k, scale));
    }
    None
}

/// Where a swept variable's values come from, for error keys.
fn origin(name: &str, axes: &[Axis], sample: Option<&Sample>) -> String {
    if axes.iter().any(|a| a.name == name) {
        format!("axis[{name}]")
    } else if sample.is_some_and(|s| s.dims.iter().any(|d| d.0 == name)) {
        format!("sample.box.{name}")
    } else {
        format!("params.{name}")
    }
}

/// `(name, min, max)` of every swept variable.
fn extremes(axes: &[Axis], sample: Option<&Sample>) -> Vec<(&'static str, f64, f64)> {
    let mut out: Vec<(&'static str, f64, f64)> = axes
        .iter()
        .map(|a| {
            let lo = a.values.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = a.values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            (a.name, lo, hi)
        })
        .collect();
    if let Some(s) = sample {
        out.extend(s.dims.iter().copied());
    }
    out
}

fn validate_ranges(
    cx: &Ctx<'_>,
    base: &Params,
    base_speed: f64,
    axes: &[Axis],
    sample: Option<&Sample>,
) -> Result<(), SpecError> {
    let param_err = |p: &Params, e: fmch_model::ParamError| {
        cx.bad(origin(&e.field, axes, sample), p.range_of(&e.field).unwrap_or(e.expected), e.value)
    };
    base.validate().map_err(|e| param_err(base, e))?;
    let ext = extremes(axes, sample);
    // Speed.
    let (s_lo, s_hi) = ext.iter().find(|e| e.0 == SPEED).map_or((base_speed, base_speed), |e| (e.1, e.2));
    for v in [s_lo, s_hi] {
        if !(v.is_finite() && v > 0.0 && v < 20.0) {
            return Err(cx.bad(origin(SPEED, axes, sample), "a section speed in (0, 20) m/s", short(v)));
        }
    }
    // Parameters: each extreme alone, then every corner of the box (the
    // coupled bounds r_h < l0 and |c| < l0 are monotone, so corners suffice).
    let swept: Vec<_> = ext.into_iter().filter(|e| e.0 != SPEED).collect();
    for &(name, lo, hi) in &swept {
        for v in [lo, hi] {
            let mut p = *base;
            p.set(name, v);
            p.validate().map_err(|e| param_err(&p, e))?;
        }
    }
    if swept.len() <= 16 {
        for mask in 0u32..(1u32 << swept.len()) {
            let mut p = *base;
            for (k, &(name, lo, hi)) in swept.iter().enumerate() {
                p.set(name, if mask & (1 << k) == 0 { lo } else { hi });
            }
            p.validate().map_err(|e| param_err(&p, e))?;
        }
    }
    Ok(())
}

/// A section state from a table of `y_h`, `vy`, `phi`, `dphi` (the paper's
/// values where absent; `vx` is each point's speed), keys named
/// `<table>.<name>` in errors.
fn section_state(cx: &Ctx<'_>, r: &RawInitial, table: &str) -> Result<SectionState, SpecError> {
    let mut z = SectionState::default();
    if let Some(v) = r.y_h {
        z.y_h = cx.positive(&format!("{table}.y_h"), v)?;
    }
    for (name, given, slot) in [("vy", r.vy, &mut z.vy), ("phi", r.phi, &mut z.phi), ("dphi", r.dphi, &mut z.dphi)] {
        if let Some(v) = given {
            *slot = cx.finite(&format!("{table}.{name}"), v)?;
        }
    }
    Ok(z)
}

impl RawOptions {
    /// The integrator and limit keys (both analyses) over `sim`.
    fn sim(&self, cx: &Ctx<'_>, mut sim: SimOptions) -> Result<SimOptions, SpecError> {
        let i = &mut sim.integrator;
        set(&mut i.rtol, self.rtol, |v| cx.positive("options.rtol", v))?;
        set(&mut i.atol, self.atol, |v| cx.positive("options.atol", v))?;
        set(&mut i.h_max, self.h_max, |v| cx.positive("options.h_max", v))?;
        set(&mut i.h_min, self.h_min, |v| cx.positive("options.h_min", v))?;
        set(&mut i.max_steps, self.max_steps, |v| cx.count("options.max_steps", v, 1))?;
        set(&mut i.event_tol, self.event_tol, |v| cx.positive("options.event_tol", v))?;
        set(&mut i.method, self.method, Ok)?;
        let l = &mut sim.limits;
        set(&mut l.y_h_min, self.y_h_min, |v| cx.finite("options.y_h_min", v))?;
        set(&mut l.trunk_max, self.trunk_max, |v| cx.finite("options.trunk_max", v))?;
        set(&mut l.t_max, self.t_max, |v| cx.positive("options.t_max", v))?;
        Ok(sim)
    }

    /// The keys that only the fixed-points analyses take, and whether each
    /// is given.
    fn fixed_point_keys(&self) -> [(&'static str, bool); 10] {
        [
            ("tol", self.tol.is_some()),
            ("max_iter", self.max_iter.is_some()),
            ("jacobian", self.jacobian.is_some()),
            ("fd_step", self.fd_step.is_some()),
            ("mode", self.mode.is_some()),
            ("seed_steps", self.seed_steps.is_some()),
            ("stability_margin", self.stability_margin.is_some()),
            ("branches", self.branches.is_some()),
            ("grid_starts", self.grid_starts.is_some()),
            ("flood", self.flood.is_some()),
        ]
    }
}

/// The most cells of one map at its finest level (and the most samples):
/// a point's cells are one part's rows, held in memory (about 600 bytes
/// each) until the part is written.
pub const MAX_MAP_CELLS: u64 = 1 << 20;
/// The most cells (or samples) in all the maps of a spec.
pub const MAX_TOTAL_CELLS: u64 = 1 << 34;

fn coord(cx: &Ctx<'_>, key: &str, name: &str) -> Result<usize, SpecError> {
    coord_index(name).ok_or_else(|| {
        cx.bad(key, "a section coordinate: y_h, vx, vy, phi or dphi (phi' is accepted for dphi)", format!("{name:?}"))
    })
}

fn settle_options(
    cx: &Ctx<'_>,
    table: &str,
    steps: Option<i64>,
    tol: Option<f64>,
    d: SettleOptions,
) -> Result<SettleOptions, SpecError> {
    let mut o = d;
    if let Some(v) = steps {
        if !(1..=100_000).contains(&v) {
            return Err(cx.bad(format!("{table}.steps"), "an integer in [1, 100000]", v));
        }
        o.steps = v as usize;
    }
    if let Some(v) = tol {
        if !(v > 0.0 && v <= 1.0) {
            return Err(cx.bad(format!("{table}.tol"), "a number in (0, 1]", short(v)));
        }
        o.tol = v;
    }
    Ok(o)
}

/// `[basin]`: the map, the gait and the trajectories; `points` is the
/// spec's number of points (for the total-cells bound).
fn parse_basin(cx: &Ctx<'_>, b: &RawBasin, points: u64) -> Result<BasinSpec, SpecError> {
    let gait = match &b.gait {
        None => GaitChoice::Best,
        Some(toml::Value::String(s)) if s == "best" => GaitChoice::Best,
        Some(toml::Value::Integer(i)) if (0..=1000).contains(i) => GaitChoice::Index(*i as usize),
        Some(v) => return Err(cx.bad("basin.gait", "\"best\" or a gait index in [0, 1000]", v)),
    };
    let settle = settle_options(cx, "basin", b.steps, b.tol, SettleOptions::default())?;
    let map = match (&b.x, &b.y, &b.sample) {
        (Some(x), Some(y), None) => {
            let axis = |key: &str, a: &RawGridAxis| -> Result<GridAxis, SpecError> {
                let c = coord(cx, &format!("basin.{key}.coord"), &a.coord)?;
                let from = cx.finite(&format!("basin.{key}.from"), a.from)?;
                let to = cx.finite(&format!("basin.{key}.to"), a.to)?;
                if from >= to {
                    return Err(cx.bad(format!("basin.{key}"), "from < to", format!("from = {from}, to = {to}")));
                }
                if !(2..=100_000).contains(&a.num) {
                    return Err(cx.bad(format!("basin.{key}.num"), "an integer in [2, 100000]", a.num));
                }
                Ok(GridAxis { coord: c, from, to, num: a.num as usize })
            };
            let (x, y) = (axis("x", x)?, axis("y", y)?);
            if x.coord == y.coord {
                return Err(cx.bad(
                    "basin.y.coord",
                    "a coordinate other than basin.x.coord",
                    crate::basin::COORDS[y.coord],
                ));
            }
            let refine = match b.refine {
                None => 0,
                Some(r) if (0..=6).contains(&r) => r as u32,
                Some(r) => return Err(cx.bad("basin.refine", "an integer in [0, 6]", r)),
            };
            let finest = ((x.num as u64) << refine).saturating_mul((y.num as u64) << refine);
            if finest > MAX_MAP_CELLS {
                return Err(cx.bad(
                    "basin",
                    format!("at most {MAX_MAP_CELLS} cells at the finest level (x.num 2^refine * y.num 2^refine)"),
                    finest,
                ));
            }
            let smaller = x.num.min(y.num);
            let entropy_box = match b.entropy_box {
                None => 5.min(smaller),
                Some(e) if e >= 2 && e as usize <= smaller => e as usize,
                Some(e) => {
                    return Err(cx.bad(
                        "basin.entropy_box",
                        format!("an integer in [2, {smaller}] (the smaller num)"),
                        e,
                    ));
                }
            };
            BasinMap::Grid { x, y, refine, entropy_box }
        }
        (None, None, Some(s)) => {
            if b.refine.is_some() || b.entropy_box.is_some() {
                return Err(cx.bad("basin.refine", "refine and entropy_box only with a grid (x and y)", "a sample"));
            }
            let kind = match s.method.as_str() {
                "uniform" => SampleKind::Uniform,
                "gaussian" | "normal" => SampleKind::Gaussian,
                other => {
                    return Err(cx.bad("basin.sample.method", "\"uniform\" or \"gaussian\"", format!("{other:?}")));
                }
            };
            if !(1..=MAX_MAP_CELLS as i64).contains(&s.n) {
                return Err(cx.bad("basin.sample.n", format!("an integer in [1, {MAX_MAP_CELLS}]"), s.n));
            }
            let seed = u64::try_from(s.seed).map_err(|_| cx.bad("basin.sample.seed", "an integer >= 0", s.seed))?;
            let mut dims = Vec::new();
            match (kind, &s.bounds, &s.sigma) {
                (SampleKind::Uniform, Some(bounds), None) => {
                    for (key, v) in bounds {
                        let k = format!("basin.sample.box.{key}");
                        let c = coord(cx, &k, key)?;
                        let [lo, hi] = v[..] else {
                            return Err(cx.bad(
                                &k,
                                "[lo, hi] (offsets from the gait)",
                                format!("an array of {} numbers", v.len()),
                            ));
                        };
                        let (lo, hi) = (cx.finite(&format!("{k}[0]"), lo)?, cx.finite(&format!("{k}[1]"), hi)?);
                        if lo >= hi {
                            return Err(cx.bad(&k, "lo < hi", format!("[{lo}, {hi}]")));
                        }
                        dims.push((c, lo, hi));
                    }
                }
                (SampleKind::Gaussian, None, Some(sigma)) => {
                    for (key, v) in sigma {
                        let k = format!("basin.sample.sigma.{key}");
                        let c = coord(cx, &k, key)?;
                        dims.push((c, cx.positive(&k, *v)?, 0.0));
                    }
                }
                (SampleKind::Uniform, _, _) => {
                    return Err(cx.bad(
                        "basin.sample",
                        "method = \"uniform\" with a `box` (and no `sigma`)",
                        "no box, or a sigma",
                    ));
                }
                (SampleKind::Gaussian, _, _) => {
                    return Err(cx.bad(
                        "basin.sample",
                        "method = \"gaussian\" with a `sigma` (and no `box`)",
                        "no sigma, or a box",
                    ));
                }
            }
            if dims.is_empty() {
                return Err(cx.bad("basin.sample", "at least one coordinate", "an empty table"));
            }
            dims.sort_by_key(|d| d.0);
            BasinMap::Sample(BasinSample { kind, n: s.n as usize, seed, dims })
        }
        (None, None, None) => {
            return Err(cx.bad("basin", "a grid (`x` and `y`) or a `[basin.sample]`", "neither"));
        }
        (Some(_), None, _) | (None, Some(_), _) => {
            return Err(cx.bad("basin", "both `x` and `y` for a grid map", "one of them"));
        }
        (_, _, Some(_)) => return Err(cx.bad("basin", "a grid (`x` and `y`) or a `[basin.sample]`, not both", "both")),
    };
    let cells = match &map {
        BasinMap::Grid { x, y, .. } => (x.num * y.num) as u64,
        BasinMap::Sample(s) => s.n as u64,
    };
    let total = cells.saturating_mul(points);
    if total > MAX_TOTAL_CELLS {
        return Err(cx.bad(
            "basin",
            format!("at most {MAX_TOTAL_CELLS} cells in all the maps (points x cells)"),
            total,
        ));
    }
    Ok(BasinSpec { gait, map, settle })
}

/// `[robustness]`: which named directions, their bounds and the walks.
fn parse_robustness(cx: &Ctx<'_>, r: &RawRobustness) -> Result<Robustness, SpecError> {
    let mut critical = CriticalOptions::default();
    critical.settle = settle_options(cx, "robustness", r.steps, r.tol, critical.settle)?;
    if let Some(v) = r.scan {
        if !(2..=60).contains(&v) {
            return Err(cx.bad("robustness.scan", "an integer in [2, 60]", v));
        }
        critical.scan = v as usize;
    }
    if let Some(v) = r.rtol {
        if !(v > 0.0 && v <= 0.5) {
            return Err(cx.bad("robustness.rtol", "a number in (0, 0.5]", short(v)));
        }
        critical.rtol = v;
    }
    let max = |key: &str, v: Option<f64>, d: f64, limit: f64| -> Result<f64, SpecError> {
        match v {
            None => Ok(d),
            Some(x) if x.is_finite() && x > 0.0 && x <= limit => Ok(x),
            Some(x) => Err(cx.bad(format!("robustness.{key}"), format!("a number in (0, {limit}]"), short(x))),
        }
    };
    let m_dphi = max("max_dphi", r.max_dphi, default_max("dphi_pos"), 100.0)?;
    let m_vx = max("max_vx", r.max_vx, default_max("vx_pos"), 10.0)?;
    let m_yh = max("max_y_h", r.max_y_h, default_max("y_h_pos"), 1.0)?;
    let names: Vec<&str> = NAMED_DIRECTIONS.iter().map(|d| d.0).collect();
    let wanted: Vec<String> = r.directions.clone().unwrap_or_else(|| names.iter().map(|s| s.to_string()).collect());
    if wanted.is_empty() {
        return Err(cx.bad("robustness.directions", format!("a non-empty list of {}", names.join(", ")), "[]"));
    }
    let mut directions = Vec::new();
    for (i, w) in wanted.iter().enumerate() {
        let Some(&(name, d)) = NAMED_DIRECTIONS.iter().find(|d| d.0 == w) else {
            return Err(cx.bad(
                format!("robustness.directions[{i}]"),
                format!("one of {}", names.join(", ")),
                format!("{w:?}"),
            ));
        };
        if directions.iter().any(|x: &(&str, [f64; 5], f64)| x.0 == name) {
            return Err(cx.bad(format!("robustness.directions[{i}]"), "each direction once", format!("{w:?} twice")));
        }
        let m = if name.starts_with("dphi") {
            m_dphi
        } else if name.starts_with("vx") {
            m_vx
        } else {
            m_yh
        };
        directions.push((name, d, m));
    }
    // Canonical order (the column order), whatever the order given.
    directions.sort_by_key(|d| NAMED_DIRECTIONS.iter().position(|n| n.0 == d.0));
    let mut custom: Vec<CustomDirection> = Vec::new();
    for (i, c) in r.custom.iter().enumerate() {
        let key = format!("robustness.custom[{i}]");
        let name_ok = !c.name.is_empty()
            && c.name.len() <= 32
            && c.name.chars().all(|ch| ch.is_ascii_lowercase() || ch.is_ascii_digit() || ch == '_');
        if !name_ok {
            return Err(cx.bad(format!("{key}.name"), "1 to 32 of a-z, 0-9, _", format!("{:?}", c.name)));
        }
        if custom.iter().any(|d| d.name == c.name) {
            return Err(cx.bad(format!("{key}.name"), "each name once", format!("{:?} twice", c.name)));
        }
        let [a, b, cc, d, e] = c.vector[..] else {
            return Err(cx.bad(
                format!("{key}.vector"),
                "5 numbers: scaled (y_h, vx, vy, phi, dphi)",
                format!("{} numbers", c.vector.len()),
            ));
        };
        let v = [a, b, cc, d, e];
        let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        if !v.iter().all(|x| x.is_finite()) || norm == 0.0 {
            return Err(cx.bad(format!("{key}.vector"), "finite numbers, not all zero", format!("{v:?}")));
        }
        if !(c.max.is_finite() && c.max > 0.0 && c.max <= 10.0) {
            return Err(cx.bad(format!("{key}.max"), "a number in (0, 10] (scaled units)", short(c.max)));
        }
        custom.push(CustomDirection { name: c.name.clone(), vector: v.map(|x| x / norm), max: c.max });
    }
    Ok(Robustness { critical, directions, custom })
}

/// Checks the simulation options against the smallest `l0` of the sweep.
fn check_sim(cx: &Ctx<'_>, sim: &SimOptions, sweep: &Swept<'_>) -> Result<(), SpecError> {
    let l0_min = extremes(sweep.axes, sweep.sample).iter().find(|e| e.0 == "l0").map_or(sweep.base.l0, |e| e.1);
    sim.validate(l0_min).map_err(|e| {
        let key = e.field.rsplit('.').next().unwrap_or(&e.field).to_string();
        cx.bad(format!("options.{key}"), e.expected, e.value)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const OK: &str = r#"
name = "t"
analysis = "survival"
hips = ["fmch", "linear"]
[params]
k_n = 30
[[axis]]
name = "mu"
values = [0.2, 0.3]
[[axis]]
name = "speed"
linspace = { start = 0.8, stop = 1.2, num = 3 }
[survival]
steps = 5
"#;

    fn err(text: &str) -> SpecError {
        Spec::parse("x.toml", text).expect_err("spec should be refused")
    }

    #[test]
    fn parses_a_good_spec() {
        let s = Spec::parse("x.toml", OK).unwrap();
        assert_eq!(s.total_points(), 2 * 2 * 3);
        assert_eq!(s.axes[1].values, vec![0.8, 1.0, 1.2]);
        assert_eq!(s.base.k_n, 30.0);
        assert_eq!(s.layout.chunk_size, None);
        assert_eq!(s.layout.chunks_per_part, 86);
        // Comments and key order do not change the hash; values do.
        let s2 = Spec::parse("x.toml", &format!("# a comment\n{OK}")).unwrap();
        assert_eq!(s.hash, s2.hash);
        let s3 = Spec::parse("x.toml", &OK.replace("k_n = 30", "k_n = 31")).unwrap();
        assert_ne!(s.hash, s3.hash);
    }

    #[test]
    fn the_integration_method_is_an_option() {
        let method = |text: &str| match Spec::parse("x.toml", text).map(|s| s.analysis) {
            Ok(Analysis::Survival { sim, .. }) => Ok(sim.integrator.method),
            Ok(_) => panic!("OK is a survival spec"),
            Err(e) => Err(e.to_string()),
        };
        assert_eq!(method(OK), Ok(fmch_model::Method::Dop853));
        let with = |m: &str| format!("{OK}\n[options]\nmethod = \"{m}\"\n");
        assert_eq!(method(&with("dopri5")), Ok(fmch_model::Method::Dopri5));
        let e = method(&with("rk4")).unwrap_err();
        assert!(e.contains("method") && e.contains("dopri5") && e.contains("dop853"), "{e}");
        // A different method is a different sweep: it cannot resume another's folder.
        assert_ne!(Spec::parse("x.toml", OK).unwrap().hash, Spec::parse("x.toml", &with("dopri5")).unwrap().hash);
    }

    /// Every shipped spec (sweeps/*.toml) parses; their Debug forms were
    /// compared before and after `parse` was split into per-table functions.
    #[test]
    fn the_shipped_specs_parse() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../sweeps");
        let mut n = 0;
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "toml") {
                let s = Spec::from_file(&path).unwrap_or_else(|e| panic!("{e}"));
                assert!(s.total_points() > 0, "{}", path.display());
                n += 1;
            }
        }
        assert!(n >= 5, "{n} specs in {}", dir.display());
    }

    #[test]
    fn linspace_matches_numpy() {
        // numpy.linspace(0.5, 1.3, 5) = [0.5, 0.7, 0.9, 1.1, 1.3] (to rounding).
        let v = linspace(0.5, 1.3, 5);
        assert_eq!(v.len(), 5);
        assert_eq!((v[0], v[4]), (0.5, 1.3));
        assert!((v[2] - 0.9).abs() < 1e-15);
        assert_eq!(linspace(2.0, 1.0, 3), vec![2.0, 1.5, 1.0]);
    }

    #[test]
    fn linspace_gives_the_decimals_the_spec_implies() {
        // The expected values are Rust's parse of the decimal text (the
        // double nearest to it), which is what `speed = 0.85` means in SQL.
        let exact = |start: f64, stop: f64, num: usize, text: &[&str]| {
            let want: Vec<f64> = text.iter().map(|t| t.parse().unwrap()).collect();
            assert_eq!(linspace(start, stop, num), want, "linspace({start}, {stop}, {num})");
        };
        exact(
            0.5,
            1.3,
            17,
            &[
                "0.5", "0.55", "0.6", "0.65", "0.7", "0.75", "0.8", "0.85", "0.9", "0.95", "1.0", "1.05", "1.1",
                "1.15", "1.2", "1.25", "1.3",
            ],
        );
        exact(0.2, 0.4, 9, &["0.2", "0.225", "0.25", "0.275", "0.3", "0.325", "0.35", "0.375", "0.4"]);
        exact(0.1, 0.5, 9, &["0.1", "0.15", "0.2", "0.25", "0.3", "0.35", "0.4", "0.45", "0.5"]);
        exact(10.0, 40.0, 7, &["10", "15", "20", "25", "30", "35", "40"]);
        exact(-0.3, 0.3, 7, &["-0.3", "-0.2", "-0.1", "0", "0.1", "0.2", "0.3"]);
        exact(1.3, 0.5, 3, &["1.3", "0.9", "0.5"]);
        exact(0.001, 0.002, 3, &["0.001", "0.0015", "0.002"]);
        // The naive `start + i step` misses some of these decimals.
        let naive = |a: f64, b: f64, n: usize, i: usize| a + i as f64 * (b - a) / (n - 1) as f64;
        assert_ne!(naive(0.5, 1.3, 17, 7), 0.85);
        assert_ne!(naive(0.2, 0.4, 9, 4), 0.3);
        // A step with no decimal form: evenly spaced, both ends exact.
        let v = linspace(0.0, 1.0, 4);
        assert_eq!((v[0], v[3]), (0.0, 1.0));
        assert!((v[1] - 1.0 / 3.0).abs() < 1e-16 && (v[2] - 2.0 / 3.0).abs() < 1e-16, "{v:?}");
        let v = linspace(0.1, 0.2, 7);
        assert!(v.windows(2).all(|w| ((w[1] - w[0]) - 0.1 / 6.0).abs() < 1e-15), "{v:?}");
        assert_eq!((v[0], v[6]), (0.1, 0.2));
    }

    #[test]
    fn refuses_unknown_keys() {
        let e = err(&OK.replace("values =", "valuez ="));
        assert!(e.to_string().contains("valuez"), "{e}");
        assert!(e.to_string().starts_with("x.toml"), "{e}");
        let e = err(&OK.replace("k_n = 30", "k_nn = 30"));
        assert_eq!(e.key(), Some("params.k_nn"), "{e}");
        let e = err(&OK.replace("name = \"mu\"", "name = \"muu\""));
        assert_eq!(e.key(), Some("axis[0].name"), "{e}");
    }

    #[test]
    fn refuses_wrong_types() {
        let e = err(&OK.replace("k_n = 30", "k_n = \"stiff\""));
        assert_eq!(e.key(), Some("params.k_n"), "{e}");
        let e = err(&OK.replace("steps = 5", "steps = 5.5"));
        assert!(e.to_string().contains("steps"), "{e}");
    }

    /// 1e10 points in chunks of 1 give 3.9e7 parts: refused with the
    /// counts (a run would list them all), before anything is planned.
    #[test]
    fn refuses_more_parts_than_a_run_can_list() {
        let text = "name = \"huge\"\nanalysis = \"survival\"\nhips = [\"fmch\"]\n\
                    [[axis]]\nname = \"mu\"\nlinspace = { start = 0.2, stop = 0.4, num = 100000 }\n\
                    [[axis]]\nname = \"speed\"\nlinspace = { start = 0.5, stop = 1.5, num = 100000 }\n\
                    [survival]\nsteps = 1\n[layout]\nchunk_size = 1\n";
        let e = err(text).to_string();
        assert!(e.contains("at most 10000000 part files (10000000000 points in 39062500 parts"), "{e}");
        // The same grid in default chunks (1024 points, 1 per part) fits.
        assert!(Spec::parse("x.toml", &text.replace("[layout]\nchunk_size = 1\n", "")).is_ok());
    }

    #[test]
    fn refuses_empty_and_impossible_axes() {
        let e = err(&OK.replace("[0.2, 0.3]", "[]"));
        assert_eq!(e.key(), Some("axis[mu].values"), "{e}");
        let e = err(&OK.replace("num = 3", "num = 0"));
        assert_eq!(e.key(), Some("axis[speed].linspace.num"), "{e}");
        assert!(e.to_string().contains(">= 1"), "{e}");
        let e = err(&OK.replace("stop = 1.2", "stop = nan"));
        assert_eq!(e.key(), Some("axis[speed].linspace.stop"), "{e}");
        // Descending is fine.
        Spec::parse("x.toml", &OK.replace("stop = 1.2", "stop = 0.6")).unwrap();
    }

    #[test]
    fn refuses_out_of_range_values() {
        let e = err(&OK.replace("[0.2, 0.3]", "[0.2, 1.3]"));
        assert_eq!(e.key(), Some("axis[mu]"), "{e}");
        assert!(e.to_string().contains("[0, 1]"), "{e}");
        let e = err(&OK.replace("start = 0.8", "start = -0.1"));
        assert_eq!(e.key(), Some("axis[speed]"), "{e}");
        let e = err(&OK.replace("k_n = 30", "k_n = -3"));
        assert_eq!(e.key(), Some("params.k_n"), "{e}");
        // A coupled bound: c must stay below the smallest l0 of the sweep.
        let t = OK.replace("k_n = 30", "c = 0.45\n[[axis]]\nname = \"l0\"\nvalues = [0.4, 1.0]");
        let e = err(&t);
        assert_eq!(e.key(), Some("params.c"), "{e}");
        let e = err(&OK.replace("steps = 5", "steps = 5\n[options]\ntol = 1e-9"));
        assert_eq!(e.key(), Some("options.tol"), "{e}");
        let e = err(&OK.replace("steps = 5", "steps = 5\n[options]\ny_h_min = 2.0"));
        assert_eq!(e.key(), Some("options.y_h_min"), "{e}");
        // Fixed-points options against the solver's ranges, before any work.
        let fp =
            OK.replace("analysis = \"survival\"", "analysis = \"fixed-points\"").replace("[survival]\nsteps = 5\n", "");
        for (opt, key, range) in [
            ("tol = 2.0", "options.tol", "(0, 1)"),
            ("max_iter = 1001", "options.max_iter", "[1, 1000]"),
            ("seed_steps = 1000000000", "options.seed_steps", "[0, 10000]"),
            ("fd_step = 1e308", "options.fd_step", "(0, 0.1)"),
        ] {
            let e = err(&format!("{fp}[options]\n{opt}\n"));
            assert_eq!(e.key(), Some(key), "{e}");
            assert!(e.to_string().contains(range), "{e}");
        }
        let e = err(&format!("{fp}[options]\nfd_step = 1e308\n"));
        assert!(e.to_string().contains("found 1e308"), "a short number: {e}");
        let e = err(&OK.replace("start = 0.8", "start = 1e308"));
        assert_eq!(e.key(), Some("axis[speed]"), "{e}");
    }

    #[test]
    fn branches_option_is_parsed_and_checked() {
        let fp =
            OK.replace("analysis = \"survival\"", "analysis = \"fixed-points\"").replace("[survival]\nsteps = 5\n", "");
        let branches = |text: &str| match Spec::parse("x.toml", text).unwrap().analysis {
            Analysis::FixedPoints { branches, .. } => branches,
            other => panic!("{other:?}"),
        };
        assert_eq!(branches(&fp), DEFAULT_BRANCHES);
        let follow = format!("{fp}[options]\nbranches = \"follow\"\n");
        let all = format!("{fp}[options]\nbranches = \"all\"\n");
        assert_eq!(branches(&follow), Branches::Follow);
        assert_eq!(branches(&all), Branches::All);
        // The option is part of the spec hash.
        let h = |t: &str| Spec::parse("x.toml", t).unwrap().hash;
        assert_ne!(h(&follow), h(&all));
        let e = err(&format!("{fp}[options]\nbranches = \"some\"\n"));
        assert!(e.to_string().contains("branches"), "{e}");
        let e = err(&OK.replace("steps = 5", "steps = 5\n[options]\nbranches = \"all\""));
        assert_eq!(e.key(), Some("options.branches"), "{e}");
    }

    #[test]
    fn sample_box_is_validated_and_ordered() {
        let t = format!(
            "{OK}\n[sample]\nmethod = \"lhs\"\nn = 10\nseed = 3\nbox = {{ psi0 = [0.0, 0.1], c = [0.1, 0.5] }}\n"
        );
        let s = Spec::parse("x.toml", &t).unwrap();
        let smp = s.sample.as_ref().unwrap();
        assert_eq!(smp.dims.iter().map(|d| d.0).collect::<Vec<_>>(), vec!["c", "psi0"]);
        assert!(smp.points.chunks(2).all(|p| (0.1..=0.5).contains(&p[0]) && (0.0..=0.1).contains(&p[1])));
        assert_eq!(s.total_points(), 120);
        let e = err(&t.replace("c = [0.1, 0.5]", "mu = [0.1, 0.5]"));
        assert_eq!(e.key(), Some("sample.box.mu"), "{e}");
        let e = err(&t.replace("psi0 = [0.0, 0.1]", "psi0 = [0.0, 3.0]"));
        assert_eq!(e.key(), Some("sample.box.psi0"), "{e}");
    }
}
