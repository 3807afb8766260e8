//! `fmch vpp-fit`: estimate FMCH's hip gain `c`, rest angle `psi0` and the
//! virtual pivot point from single-support gait data (the paper's Sec.
//! II-D and Appendix B; the math is [`fmch_sweep::vpp`]).
//!
//! Input: a CSV or Parquet table of single-support samples (columns `t`,
//! `psi`, `tau`, `force`, `length`, see [`FIELDS`]), or a trajectory of
//! `fmch simulate --out` as it is (its single-support rows, stance leg).
//! Output: a table per group on stdout (or JSON lines with `--json`), a
//! Parquet file of the same rows, and with `--plot DIR` the paper's Figs.
//! 4, 6 and 7.

use crate::error::user;
use crate::output::{check_output_path, json_num as num, print_stdout, write_batch_parquet};
mod figures;
use anyhow::Context;
use arrow_array::{
    Array, BooleanArray, Float32Array, Float64Array, Int32Array, Int64Array, LargeStringArray, RecordBatch,
    StringArray, UInt32Array, UInt64Array,
};
use clap::Args;
use fmch_model::{HipKind, Params, Phase};
use fmch_sweep::table::{Column, Kind, TableBuilder};
use fmch_sweep::vpp::{
    self, FitStatus, ForceFloor, LegRow, Sample, TrajectoryRow, VppEstimate, VppOptions, estimate_vpp, group_samples,
};
use parquet::file::metadata::KeyValue;
use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Arguments of `fmch vpp-fit`.
#[derive(Debug, Clone, Args)]
// The field docs are the `--help` text, whose brackets (`[default: ...]`,
// `[params]`, units `[s]`) and placeholders (`<RESULTS_DIR>`) are literal
// there, not links or HTML.
#[allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
pub struct VppFitArgs {
    /// Single-support table (.csv, or .parquet / .pq) with columns t [s],
    /// psi [rad], tau [N m], force [N], length [m]; or a trajectory written
    /// by `fmch simulate --out`
    #[arg(value_name = "INPUT")]
    pub input: PathBuf,
    /// Fit each value of this column separately (e.g. speed, subject,
    /// trial); repeat or separate by commas for several columns
    #[arg(long, value_name = "COLUMN", value_delimiter = ',')]
    pub group_by: Vec<String>,
    /// Hip distance below the CoM r_h, m, finite and >= 0 (eq. 19: r_vpp =
    /// r - r_h) [default: the trajectory's parameters; required for other
    /// tables]
    #[arg(long, value_name = "M", allow_hyphen_values = true)]
    pub r_h: Option<f64>,
    /// Body mass, kg, > 0: normalises the hip torque of the Fig. 6 plot to
    /// m g l_mean [default: the trajectory's m; without it the plot is in N m]
    #[arg(long, value_name = "KG", allow_hyphen_values = true)]
    pub mass: Option<f64>,
    /// Leave out samples with a leg force below this, N, >= 0 [default: 5 %
    /// of the group's median leg force]
    #[arg(long, value_name = "N", allow_hyphen_values = true)]
    pub min_force: Option<f64>,
    /// Write the per-group table here [default: INPUT's folder,
    /// <stem>.vpp-fit.parquet]
    #[arg(long, value_name = "FILE.parquet")]
    pub out: Option<PathBuf>,
    /// Draw tau/F against psi (Fig. 4), measured and predicted hip torque
    /// (Fig. 6) and the GRF rays in the trunk frame (Fig. 7) into this
    /// folder (created if missing): tau_over_f.png, hip_torque.png,
    /// grf_rays.png
    #[arg(long, value_name = "DIR")]
    pub plot: Option<PathBuf>,
    /// Print one JSON object per group (JSON lines) instead of the table
    #[arg(long)]
    pub json: bool,
}

/// A required input quantity: its canonical column name, the other names
/// accepted, unit and meaning. The one declaration of the input format
/// (README "Estimating the VPP").
pub struct Field {
    /// Canonical name.
    pub name: &'static str,
    /// Accepted column names (the canonical one first).
    pub aliases: &'static [&'static str],
    /// Unit.
    pub unit: &'static str,
    /// Meaning.
    pub doc: &'static str,
}

/// The input columns of a single-support table, in the order of
/// [`Sample::fields`].
pub const FIELDS: [Field; 5] = [
    Field { name: "t", aliases: &["t", "time"], unit: "s", doc: "time" },
    Field {
        name: "psi",
        aliases: &["psi", "hip_angle"],
        unit: "rad",
        doc: "hip angle between the stance leg (hip to centre of pressure) and the trunk axis; 0 when collinear, < 0 with the foot behind the hip",
    },
    Field {
        name: "tau",
        aliases: &["tau", "torque", "hip_torque"],
        unit: "N m",
        doc: "hip torque of the stance leg on the trunk",
    },
    Field {
        name: "force",
        aliases: &["force", "F", "leg_force"],
        unit: "N",
        doc: "leg force along the leg, compression positive",
    },
    Field {
        name: "length",
        aliases: &["length", "l", "leg_length"],
        unit: "m",
        doc: "leg length, hip to centre of pressure",
    },
];

/// A column of the input, as read.
enum Col {
    F64(Vec<Option<f64>>),
    Text(Vec<Option<String>>),
    Bool(Vec<Option<bool>>),
    /// A Parquet column of another type (named in messages).
    Unsupported(String),
}

/// The input table: named columns, how rows are called in messages, and
/// the Parquet key-value metadata (empty for CSV).
struct Input {
    path: PathBuf,
    names: Vec<String>,
    cols: Vec<Col>,
    /// CSV line numbers of the rows (None for Parquet: row indices).
    lines: Option<Vec<usize>>,
    metadata: HashMap<String, String>,
    rows: usize,
}

impl Input {
    fn col(&self, name: &str) -> Option<&Col> {
        self.names.iter().position(|n| n == name).map(|i| &self.cols[i])
    }

    fn where_(&self, row: usize) -> String {
        match &self.lines {
            Some(l) => format!("`{}` line {}", self.path.display(), l[row]),
            None => format!("`{}` row {row}", self.path.display()),
        }
    }

    /// "has no column `what`", with the other accepted names and the
    /// columns the file has.
    fn missing(&self, what: &str, names: &[&str]) -> anyhow::Error {
        let accepted = if names.len() > 1 {
            format!("; accepted names: {}", names.iter().map(|n| format!("`{n}`")).collect::<Vec<_>>().join(", "))
        } else {
            String::new()
        };
        user(format!(
            "`{}` has no column {what}{accepted}; its columns are: {}",
            self.path.display(),
            self.names.join(", ")
        ))
    }

    /// A numeric column: every row (of `rows`, or all) finite.
    fn numbers(&self, name: &str, rows: Option<&[usize]>, unit: &str) -> anyhow::Result<Vec<f64>> {
        let Some(col) = self.col(name) else { return Err(self.missing(&format!("`{name}`"), &[name])) };
        let all: Vec<usize>;
        let rows = match rows {
            Some(r) => r,
            None => {
                all = (0..self.rows).collect();
                &all
            }
        };
        let bad = |row: usize, what: String| {
            user(format!("{}: column `{name}` {what}; must be a finite number ({unit})", self.where_(row)))
        };
        match col {
            Col::F64(v) => rows
                .iter()
                .map(|&r| match v[r] {
                    Some(x) if x.is_finite() => Ok(x),
                    Some(x) => Err(bad(r, format!("is {x}"))),
                    None => Err(bad(r, "is empty (null)".into())),
                })
                .collect(),
            Col::Text(v) => rows
                .iter()
                .map(|&r| match v[r].as_deref().map(str::trim) {
                    None | Some("") => Err(bad(r, "is empty".into())),
                    Some(s) => match s.parse::<f64>() {
                        Ok(x) if x.is_finite() => Ok(x),
                        Ok(x) => Err(bad(r, format!("is {x}"))),
                        Err(_) => Err(bad(r, format!("is `{s}`, not a number"))),
                    },
                })
                .collect(),
            Col::Bool(_) => {
                Err(user(format!("`{}`: column `{name}` is boolean; must be numbers ({unit})", self.path.display())))
            }
            Col::Unsupported(t) => Err(self.unsupported(name, t)),
        }
    }

    fn unsupported(&self, name: &str, t: &str) -> anyhow::Error {
        user(format!(
            "`{}`: column `{name}` has Parquet/Arrow type {t}, which vpp-fit does not read (numbers: f64, f32, integers; groups: also text, booleans)",
            self.path.display()
        ))
    }

    /// A column as text, for grouping (numbers as Rust prints them).
    fn text(&self, name: &str, row: usize) -> String {
        match self.col(name) {
            Some(Col::F64(v)) => v[row].map_or_else(|| "null".into(), |x| format!("{x}")),
            Some(Col::Text(v)) => v[row].as_deref().map_or_else(|| "null".into(), |s| s.trim().to_string()),
            Some(Col::Bool(v)) => v[row].map_or_else(|| "null".into(), |b| b.to_string()),
            Some(Col::Unsupported(_)) | None => String::new(),
        }
    }

    fn bools(&self, name: &str) -> anyhow::Result<Vec<bool>> {
        match self.col(name) {
            Some(Col::Bool(v)) => Ok(v.iter().map(|b| b.unwrap_or(false)).collect()),
            Some(Col::Text(v)) => v
                .iter()
                .enumerate()
                .map(|(r, s)| match s.as_deref().map(str::trim) {
                    Some("true" | "1") => Ok(true),
                    Some("false" | "0") => Ok(false),
                    other => Err(user(format!(
                        "{}: column `{name}` is `{}`; must be true or false",
                        self.where_(r),
                        other.unwrap_or("")
                    ))),
                })
                .collect(),
            Some(Col::Unsupported(t)) => Err(self.unsupported(name, t)),
            _ => Err(self.missing(&format!("`{name}` (boolean)"), &[name])),
        }
    }

    /// A column as integers (for `step`), `None` if absent.
    fn integers(&self, name: &str, rows: &[usize]) -> anyhow::Result<Option<Vec<i64>>> {
        if self.col(name).is_none() {
            return Ok(None);
        }
        let v = self.numbers(name, Some(rows), "an integer")?;
        Ok(Some(v.into_iter().map(|x| x.round() as i64).collect()))
    }
}

/// Splits one CSV line into fields: commas separate, double quotes may
/// enclose a field (with `""` for a quote inside).
fn split_csv_line(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut quoted = false;
    let mut chars = line.chars().peekable();
    while let Some(ch) = chars.next() {
        match (ch, quoted) {
            ('"', true) if chars.peek() == Some(&'"') => {
                cur.push('"');
                chars.next();
            }
            ('"', _) => quoted = !quoted,
            (',', false) => out.push(std::mem::take(&mut cur)),
            _ => cur.push(ch),
        }
    }
    out.push(cur);
    out.into_iter().map(|s| s.trim().to_string()).collect()
}

/// Reads a CSV file: a header row of column names, then one row per
/// sample; blank lines are skipped.
fn read_csv(path: &Path) -> anyhow::Result<Input> {
    let text = std::fs::read_to_string(path).map_err(|e| user(format!("cannot read `{}`: {e}", path.display())))?;
    let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
    let Some((_, header)) = lines.next() else {
        return Err(user(format!("`{}` is empty: expected a header row of column names", path.display())));
    };
    let names: Vec<String> = split_csv_line(header.trim_start_matches('\u{feff}'));
    for (i, n) in names.iter().enumerate() {
        if n.is_empty() {
            return Err(user(format!("`{}` line 1: column {} has an empty name", path.display(), i + 1)));
        }
        if names[..i].contains(n) {
            return Err(user(format!("`{}` line 1: column `{n}` appears twice", path.display())));
        }
    }
    let mut cols: Vec<Vec<Option<String>>> = vec![Vec::new(); names.len()];
    let mut line_no = Vec::new();
    for (i, line) in lines {
        let fields = split_csv_line(line);
        if fields.len() != names.len() {
            return Err(user(format!(
                "`{}` line {}: {} fields, but the header has {} columns",
                path.display(),
                i + 1,
                fields.len(),
                names.len()
            )));
        }
        for (c, f) in cols.iter_mut().zip(fields) {
            c.push(Some(f));
        }
        line_no.push(i + 1);
    }
    Ok(Input {
        path: path.to_path_buf(),
        names,
        rows: line_no.len(),
        cols: cols.into_iter().map(Col::Text).collect(),
        lines: Some(line_no),
        metadata: HashMap::new(),
    })
}

/// Reads a Parquet file: numeric columns (f64, f32, integers), strings and
/// booleans; other types are kept as absent columns for the messages.
fn read_parquet(path: &Path) -> anyhow::Result<Input> {
    let bad = |e: &dyn std::fmt::Display| user(format!("cannot read `{}` as Parquet: {e}", path.display()));
    let file = std::fs::File::open(path).map_err(|e| user(format!("cannot read `{}`: {e}", path.display())))?;
    let builder = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file).map_err(|e| bad(&e))?;
    let metadata: HashMap<String, String> = builder
        .metadata()
        .file_metadata()
        .key_value_metadata()
        .map(|kv| kv.iter().filter_map(|k| Some((k.key.clone(), k.value.clone()?))).collect())
        .unwrap_or_default();
    let schema = builder.schema().clone();
    let reader = builder.build().map_err(|e| bad(&e))?;
    let batches: Vec<RecordBatch> = reader.collect::<Result<_, _>>().map_err(|e| bad(&e))?;
    let mut names = Vec::new();
    let mut cols = Vec::new();
    for (k, field) in schema.fields().iter().enumerate() {
        let mut f = Vec::new();
        let mut t = Vec::new();
        let mut b = Vec::new();
        let mut kind = None;
        for batch in &batches {
            let a = batch.column(k);
            let any = a.as_any();
            macro_rules! nums {
                ($ty:ty) => {
                    if let Some(x) = any.downcast_ref::<$ty>() {
                        kind = Some(0);
                        f.extend((0..x.len()).map(|i| (!x.is_null(i)).then(|| x.value(i) as f64)));
                        continue;
                    }
                };
            }
            nums!(Float64Array);
            nums!(Float32Array);
            nums!(Int64Array);
            nums!(Int32Array);
            nums!(UInt64Array);
            nums!(UInt32Array);
            if let Some(x) = any.downcast_ref::<StringArray>() {
                kind = Some(1);
                t.extend((0..x.len()).map(|i| (!x.is_null(i)).then(|| x.value(i).to_string())));
            } else if let Some(x) = any.downcast_ref::<LargeStringArray>() {
                kind = Some(1);
                t.extend((0..x.len()).map(|i| (!x.is_null(i)).then(|| x.value(i).to_string())));
            } else if let Some(x) = any.downcast_ref::<BooleanArray>() {
                kind = Some(2);
                b.extend((0..x.len()).map(|i| (!x.is_null(i)).then(|| x.value(i))));
            }
        }
        let col = match kind {
            Some(0) => Col::F64(f),
            Some(1) => Col::Text(t),
            Some(2) => Col::Bool(b),
            _ if batches.iter().all(|b| b.num_rows() == 0) => Col::F64(Vec::new()),
            _ => Col::Unsupported(field.data_type().to_string()),
        };
        names.push(field.name().clone());
        cols.push(col);
    }
    let rows = batches.iter().map(|b| b.num_rows()).sum();
    Ok(Input { path: path.to_path_buf(), names, cols, lines: None, metadata, rows })
}

/// Where a sample came from and what it belongs to.
struct Sampled {
    samples: Vec<Sample>,
    /// Input row of each sample.
    rows: Vec<usize>,
    /// Single-support phase of each sample (for Fig. 6), and whether that
    /// phase is complete.
    stance: Vec<(i64, bool)>,
    /// Describes the source for the header.
    source: String,
}

fn phase_of(s: &str) -> Option<Phase> {
    match s {
        "single_support_a" => Some(Phase::SingleSupportA),
        "double_support" => Some(Phase::DoubleSupport),
        "single_support_b" => Some(Phase::SingleSupportB),
        _ => None,
    }
}

fn is_trajectory(input: &Input) -> bool {
    ["phase", "leg1_contact", "leg1_psi", "leg2_psi"].iter().all(|n| input.col(n).is_some())
}

/// The stance leg's single-support samples of an `fmch simulate --out`
/// trajectory.
fn trajectory_samples(input: &Input) -> anyhow::Result<Sampled> {
    let phases: Vec<Phase> = (0..input.rows)
        .map(|r| {
            let s = input.text("phase", r);
            phase_of(&s).ok_or_else(|| {
                user(format!(
                    "{}: column `phase` is `{s}`; must be single_support_a, double_support or single_support_b",
                    input.where_(r)
                ))
            })
        })
        .collect::<anyhow::Result<_>>()?;
    let t = input.numbers("t", None, "s")?;
    let mut legs = Vec::new();
    for k in 1..=2 {
        let contact = input.bools(&format!("leg{k}_contact"))?;
        let on: Vec<usize> = (0..input.rows).filter(|&r| contact[r] && phases[r] != Phase::DoubleSupport).collect();
        let get = |q: &str, unit: &str| -> anyhow::Result<Vec<f64>> {
            let name = format!("leg{k}_{q}");
            let v = input.numbers(&name, Some(&on), unit)?;
            let mut full = vec![f64::NAN; input.rows];
            for (&r, x) in on.iter().zip(v) {
                full[r] = x;
            }
            Ok(full)
        };
        legs.push((contact, get("psi", "rad")?, get("torque", "N m")?, get("force", "N")?, get("length", "m")?));
    }
    let rows: Vec<TrajectoryRow> = (0..input.rows)
        .map(|r| TrajectoryRow {
            t: t[r],
            phase: phases[r],
            legs: [0, 1].map(|k| {
                let l = &legs[k];
                LegRow { contact: l.0[r], psi: l.1[r], torque: l.2[r], force: l.3[r], length: l.4[r] }
            }),
        })
        .collect();
    let ss = vpp::stance_samples(&rows).map_err(|e| user(format!("`{}`: {e}", input.path.display())))?;
    let n_phases = ss.last().map_or(0, |s| s.stance + 1);
    Ok(Sampled {
        samples: ss.iter().map(|s| s.sample).collect(),
        rows: ss.iter().map(|s| s.row).collect(),
        stance: ss.iter().map(|s| (s.stance as i64, s.complete)).collect(),
        source: format!(
            "an `fmch simulate` trajectory: {} single-support samples of the stance leg in {n_phases} single-support phases",
            ss.len()
        ),
    })
}

/// The samples of a single-support table.
fn table_samples(input: &Input) -> anyhow::Result<Sampled> {
    let mut cols = Vec::new();
    for f in &FIELDS {
        let Some(name) = f.aliases.iter().find(|a| input.col(a).is_some()) else {
            return Err(input.missing(&format!("`{}` ({}, in {})", f.name, f.doc, f.unit), f.aliases));
        };
        cols.push(input.numbers(name, None, f.unit)?);
    }
    let samples: Vec<Sample> = (0..input.rows)
        .map(|r| Sample { t: cols[0][r], psi: cols[1][r], tau: cols[2][r], force: cols[3][r], length: cols[4][r] })
        .collect();
    for (r, s) in samples.iter().enumerate() {
        if s.length <= 0.0 {
            return Err(user(format!("{}: column `length` is {}; must be > 0 (m)", input.where_(r), s.length)));
        }
    }
    let rows: Vec<usize> = (0..input.rows).collect();
    let step = input.integers("step", &rows)?;
    Ok(Sampled {
        stance: match &step {
            Some(s) => s.iter().map(|&k| (k, true)).collect(),
            None => vec![(0, true); samples.len()],
        },
        source: format!(
            "a single-support table: {} rows{}",
            samples.len(),
            if step.is_some() { ", phases from column `step`" } else { "" }
        ),
        samples,
        rows,
    })
}

/// What the file's metadata says about the simulation (a trajectory of
/// `fmch simulate`).
fn simulated_params(input: &Input) -> anyhow::Result<Option<Params>> {
    let Some(text) = input.metadata.get("fmch.params") else { return Ok(None) };
    serde_json::from_str(text)
        .map(Some)
        .map_err(|e| user(format!("`{}`: metadata `fmch.params` is not readable: {e}", input.path.display())))
}

/// One group's result with its samples.
pub struct GroupFit {
    /// Values of the grouping columns.
    pub key: Vec<String>,
    /// The estimate.
    pub est: VppEstimate,
    /// The group's samples, in input order.
    pub samples: Vec<Sample>,
    /// Single-support phase and completeness of each sample.
    pub stance: Vec<(i64, bool)>,
}

/// The known truth of a simulated walk, for the comparison line.
#[derive(Debug, Clone, Copy)]
pub enum Truth {
    /// VPP control with these parameters.
    Vpp {
        /// m
        r_vpp: f64,
        /// rad
        gamma: f64,
    },
    /// FMCH with these parameters.
    Fmch {
        /// m
        c: f64,
        /// rad
        psi0: f64,
    },
}

/// Runs `fmch vpp-fit`.
pub fn run(args: VppFitArgs) -> anyhow::Result<()> {
    let ext = args.input.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    let out = match &args.out {
        Some(p) => p.clone(),
        None => {
            let stem = args.input.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
            args.input.with_file_name(format!("{stem}.vpp-fit.parquet"))
        }
    };
    check_output_path(&out, "--out", &["parquet", "pq"])?;
    if std::fs::canonicalize(&out).ok().is_some_and(|o| std::fs::canonicalize(&args.input).ok() == Some(o)) {
        return Err(user(format!("--out `{}` is the input file", out.display())));
    }
    if let Some(dir) = &args.plot
        && dir.exists()
        && !dir.is_dir()
    {
        return Err(user(format!("invalid value for --plot: `{}` is not a folder", dir.display())));
    }
    for (flag, v, ok, range) in [
        ("--r-h", args.r_h, args.r_h.is_none_or(|x| x.is_finite() && x >= 0.0), "finite and >= 0 (m)"),
        ("--mass", args.mass, args.mass.is_none_or(|x| x.is_finite() && x > 0.0), "finite and > 0 (kg)"),
        (
            "--min-force",
            args.min_force,
            args.min_force.is_none_or(|x| x.is_finite() && x >= 0.0),
            "finite and >= 0 (N)",
        ),
    ] {
        if !ok {
            return Err(user(format!("invalid value for {flag}: {}; must be {range}", v.unwrap_or(f64::NAN))));
        }
    }
    if !args.input.is_file() {
        return Err(user(format!("input `{}` is not a file", args.input.display())));
    }
    let input = match ext.as_deref() {
        Some("csv") => read_csv(&args.input)?,
        Some("parquet" | "pq") => read_parquet(&args.input)?,
        _ => {
            return Err(user(format!(
                "input `{}`: the file name must end in .csv, .parquet or .pq",
                args.input.display()
            )));
        }
    };
    for g in &args.group_by {
        match input.col(g) {
            None => return Err(input.missing(&format!("`{g}` (from --group-by)"), &[g.as_str()])),
            Some(Col::Unsupported(t)) => return Err(input.unsupported(g, t)),
            Some(_) => {}
        }
        if out_columns(&[]).iter().any(|c| &c.name == g) {
            return Err(user(format!(
                "--group-by `{g}`: the output table has its own column `{g}`; rename the input column"
            )));
        }
    }
    let sim = simulated_params(&input)?;
    let sampled = if is_trajectory(&input) { trajectory_samples(&input)? } else { table_samples(&input)? };
    let (r_h, r_h_source) = match (args.r_h, sim) {
        (Some(r), _) => (r, "--r-h".to_string()),
        (None, Some(p)) => (p.r_h, "the file's fmch.params".to_string()),
        (None, None) => {
            return Err(user(format!(
                "`{}` does not say the hip-CoM distance r_h (eq. 19: r_vpp = r - r_h): pass --r-h M (the paper's Table I has 0.1 m)",
                args.input.display()
            )));
        }
    };
    let mass = args.mass.or(sim.map(|p| p.m));
    let g_acc = sim.map_or(9.81, |p| p.g);
    let truth = sim.and_then(|p| match p.hip {
        HipKind::Vpp => Some(Truth::Vpp { r_vpp: p.r_vpp, gamma: p.gamma }),
        HipKind::Fmch => Some(Truth::Fmch { c: p.c, psi0: p.psi0 }),
        _ => None,
    });
    let opts = VppOptions {
        r_h,
        force_floor: args.min_force.map_or(ForceFloor::FractionOfMedian(0.05), ForceFloor::Absolute),
    };

    let keys: Vec<Vec<String>> =
        sampled.rows.iter().map(|&r| args.group_by.iter().map(|g| input.text(g, r)).collect()).collect();
    let mut fits = Vec::new();
    for g in group_samples(&keys) {
        let samples: Vec<Sample> = g.indices.iter().map(|&i| sampled.samples[i]).collect();
        let stance: Vec<(i64, bool)> = g.indices.iter().map(|&i| sampled.stance[i]).collect();
        let est = estimate_vpp(&samples, &opts).map_err(|e| {
            // Values were checked while reading; name the row anyway.
            let what = match &e {
                vpp::VppError::NonFinite { index, .. } | vpp::VppError::NonPositiveLength { index, .. } => {
                    input.where_(sampled.rows[g.indices[*index]])
                }
                vpp::VppError::BadOption { .. } => "option".into(),
            };
            user(format!("{what}: {e}"))
        })?;
        fits.push(GroupFit { key: g.key, est, samples, stance });
    }
    if fits.is_empty() {
        return Err(user(format!(
            "`{}` has no single-support samples ({}); at least {} are needed",
            args.input.display(),
            sampled.source,
            vpp::MIN_SAMPLES
        )));
    }
    if fits.iter().all(|f| !f.est.status.has_vpp()) {
        let why: Vec<String> = fits
            .iter()
            .map(|f| {
                format!(
                    "{}: {} ({})",
                    group_label(&args.group_by, &f.key),
                    f.est.status.name(),
                    f.est.status.message().unwrap_or_default()
                )
            })
            .collect();
        return Err(user(format!("no VPP could be estimated from `{}`: {}", args.input.display(), why.join("; "))));
    }

    let header = Header {
        input: args.input.display().to_string(),
        source: sampled.source.clone(),
        r_h,
        r_h_source,
        min_force: args.min_force,
        truth,
    };
    if args.json {
        print_stdout(&json_lines(&args.group_by, &fits, &header)?);
    } else {
        print_stdout(&report(&args.group_by, &fits, &header));
    }
    for f in &fits {
        if f.est.status != FitStatus::Ok {
            eprintln!(
                "warning: {}: {}: {}",
                group_label(&args.group_by, &f.key),
                f.est.status.name(),
                f.est.status.message().unwrap_or_default()
            );
        }
        if f.est.n_low_force > 0 {
            eprintln!(
                "note: {}: {} samples with leg force below {:.3} N left out of the fit",
                group_label(&args.group_by, &f.key),
                f.est.n_low_force,
                f.est.min_force
            );
        }
    }
    let batch = table(&args.group_by, &fits)?;
    write_batch_parquet(&out, &batch, metadata(&args, &header, &input)?)?;
    eprintln!("wrote {} rows to {}", fits.len(), out.display());
    if let Some(dir) = &args.plot {
        std::fs::create_dir_all(dir)
            .map_err(|e| user(format!("cannot create --plot folder `{}`: {e}", dir.display())))?;
        let ctx = figures::PlotContext { group_by: &args.group_by, fits: &fits, r_h, mass, g: g_acc, truth };
        for name in figures::draw_all(dir, &ctx)? {
            eprintln!("wrote plot to {}", name.display());
        }
    }
    Ok(())
}

/// `speed = 1.2, subject = S3`, or `all samples` without grouping.
pub fn group_label(group_by: &[String], key: &[String]) -> String {
    if group_by.is_empty() {
        return "all samples".into();
    }
    group_by.iter().zip(key).map(|(g, k)| format!("{g} = {k}")).collect::<Vec<_>>().join(", ")
}

/// What the output header says.
struct Header {
    input: String,
    source: String,
    r_h: f64,
    r_h_source: String,
    min_force: Option<f64>,
    truth: Option<Truth>,
}

fn opt(e: Option<vpp::Estimate>) -> (Option<f64>, Option<f64>) {
    (e.map(|x| x.value), e.map(|x| x.se))
}

/// The per-group output columns (after the grouping columns).
fn out_columns(group_by: &[String]) -> Vec<Column> {
    let c = |name: &str, kind, nullable, unit, doc| Column { name: name.into(), kind, nullable, unit, doc };
    let mut v: Vec<Column> = group_by
        .iter()
        .map(|g| Column { name: g.clone(), kind: Kind::Str, nullable: false, unit: "-", doc: "grouping column value" })
        .collect();
    v.extend([
        c(
            "status",
            Kind::Str,
            false,
            "-",
            "ok, too_few_samples, no_psi_spread, zero_slope, c_not_below_l_mean, vpp_at_com, vpp_below_com",
        ),
        c("message", Kind::Str, true, "-", "what a status other than ok means"),
        c("n_samples", Kind::I64, false, "-", "single-support samples in the fit"),
        c("n_low_force", Kind::I64, false, "-", "samples left out for a leg force below min_force"),
        c("min_force", Kind::F64, false, "N", "leg-force floor applied"),
        c("l_mean", Kind::F64, true, "m", "mean leg length of the samples (eq. 18)"),
        c("psi_min", Kind::F64, true, "rad", "smallest hip angle in the fit"),
        c("psi_max", Kind::F64, true, "rad", "largest hip angle in the fit"),
        c("c", Kind::F64, true, "m", "hip gain c: slope of tau/F against psi (eq. 12)"),
        c("c_se", Kind::F64, true, "m", "standard error of c (OLS)"),
        c("psi0", Kind::F64, true, "rad", "rest angle psi0 = -intercept / c (eq. 12)"),
        c("psi0_se", Kind::F64, true, "rad", "standard error of psi0 (delta method)"),
        c("cov_c_psi0", Kind::F64, true, "m rad", "covariance of c and psi0 (delta method)"),
        c("r2", Kind::F64, true, "-", "coefficient of determination of the line"),
        c("residual_sd", Kind::F64, true, "m", "residual standard deviation of tau/F"),
        c("r", Kind::F64, true, "m", "pivot distance above the hip, l_mean c / (l_mean - c) (eq. 18)"),
        c("r_se", Kind::F64, true, "m", "standard error of r (delta method)"),
        c("r_vpp", Kind::F64, true, "m", "VPP distance above the CoM, r - r_h (eq. 19)"),
        c("r_vpp_se", Kind::F64, true, "m", "standard error of r_vpp (delta method; r_h exact)"),
        c(
            "gamma",
            Kind::F64,
            true,
            "rad",
            "VPP angle from the trunk axis, r psi0 / r_vpp (eq. 19); > 0 behind the axis",
        ),
        c("gamma_se", Kind::F64, true, "rad", "standard error of gamma (delta method in c and psi0)"),
        c("vpp_x", Kind::F64, true, "m", "VPP in the trunk frame, forward of the trunk axis: -r_vpp sin gamma"),
        c("vpp_y", Kind::F64, true, "m", "VPP in the trunk frame, up the trunk axis from the CoM: r_vpp cos gamma"),
        c("r_h", Kind::F64, false, "m", "hip distance below the CoM used"),
    ]);
    v
}

/// The output table: one row per group.
fn table(group_by: &[String], fits: &[GroupFit]) -> anyhow::Result<RecordBatch> {
    let mut b = TableBuilder::new(out_columns(group_by));
    for f in fits {
        let e = &f.est;
        for (g, k) in group_by.iter().zip(&f.key) {
            b.str(g, Some(k));
        }
        b.str("status", Some(e.status.name()));
        b.str("message", e.status.message().as_deref());
        b.count("n_samples", Some(e.n_samples as u64));
        b.count("n_low_force", Some(e.n_low_force as u64));
        b.f64("min_force", e.min_force);
        b.f64("l_mean", e.l_mean);
        b.f64("psi_min", e.psi_range.map(|r| r.0));
        b.f64("psi_max", e.psi_range.map(|r| r.1));
        for (name, q) in [("c", e.c), ("psi0", e.psi0)] {
            let (v, se) = opt(q);
            b.f64(name, v);
            b.f64(&format!("{name}_se"), se);
        }
        b.f64("cov_c_psi0", e.cov_c_psi0);
        b.f64("r2", e.line.map(|l| l.r2));
        b.f64("residual_sd", e.line.map(|l| l.residual_sd));
        for (name, q) in [("r", e.r), ("r_vpp", e.r_vpp), ("gamma", e.gamma)] {
            let (v, se) = opt(q);
            b.f64(name, v);
            b.f64(&format!("{name}_se"), se);
        }
        let p = e.vpp_point();
        b.f64("vpp_x", p.map(|p| p.0));
        b.f64("vpp_y", p.map(|p| p.1));
        b.f64("r_h", e.r_h);
        b.end_row();
    }
    b.finish().context("building the vpp-fit table")
}

fn metadata(args: &VppFitArgs, h: &Header, input: &Input) -> anyhow::Result<Vec<KeyValue>> {
    let kv = |k: &str, v: String| KeyValue::new(format!("fmch.{k}"), v);
    let mut v = vec![
        kv("tool", "fmch vpp-fit".into()),
        kv("version", env!("CARGO_PKG_VERSION").into()),
        kv("input", h.input.clone()),
        kv("source", h.source.clone()),
        kv("group_by", serde_json::to_string(&args.group_by)?),
        kv("r_h", h.r_h.to_string()),
        kv("r_h_source", h.r_h_source.clone()),
        kv("min_force", h.min_force.map_or_else(|| "5% of each group's median leg force".into(), |f| format!("{f} N"))),
    ];
    if let Some(p) = input.metadata.get("fmch.params") {
        v.push(kv("input_params", p.clone()));
    }
    Ok(v)
}

/// `x` with `digits` decimals, without the sign of a value that rounds to 0.
fn fixed(x: f64, digits: usize) -> String {
    let s = format!("{x:.digits$}");
    match s.strip_prefix('-') {
        Some(rest) if rest.chars().all(|c| c == '0' || c == '.') => rest.to_string(),
        _ => s,
    }
}

fn pm(e: Option<vpp::Estimate>, digits: usize) -> String {
    match e {
        Some(x) => format!("{} ± {:.1e}", fixed(x.value, digits), x.se),
        None => "-".into(),
    }
}

/// The relative error of an estimate against the truth, in percent.
fn rel(est: Option<vpp::Estimate>, truth: f64) -> String {
    match est {
        Some(e) if truth != 0.0 => format!("{:+.2} %", 100.0 * (e.value - truth) / truth.abs()),
        Some(e) => format!("{:+.2e} (absolute)", e.value - truth),
        None => "-".into(),
    }
}

/// The text `fmch vpp-fit` prints: what was read, then one row per group
/// (the paper's Fig. 5 as a table), then the truth of a simulated walk.
fn report(group_by: &[String], fits: &[GroupFit], h: &Header) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "fmch vpp-fit {}: {}", env!("CARGO_PKG_VERSION"), h.input);
    let _ = writeln!(s, "input: {}", h.source);
    let _ = writeln!(
        s,
        "fit: tau/F = c (psi - psi0) by least squares (eq. 12); r = l_mean c / (l_mean - c) (eq. 18); r_vpp = r - r_h, gamma = r psi0 / r_vpp (eq. 19)"
    );
    let _ = writeln!(
        s,
        "r_h = {} m (from {}); leg-force floor: {}; errors are standard errors (OLS, delta method)",
        h.r_h,
        h.r_h_source,
        h.min_force.map_or_else(|| "5% of each group's median".into(), |f| format!("{f} N"))
    );
    let _ = writeln!(s);
    let gw = group_by.iter().map(|g| g.len().max(6)).collect::<Vec<_>>();
    let mut line = String::new();
    for (g, w) in group_by.iter().zip(&gw) {
        let _ = write!(line, "{g:>w$} ");
    }
    let _ = writeln!(
        s,
        "{line}{:>6} {:>20} {:>22} {:>8} {:>9} {:>20} {:>22} {:>11}",
        "n", "c [m]", "psi0 [rad]", "r2", "l_mean [m]", "r_vpp [m]", "gamma [rad]", "status"
    );
    for f in fits {
        let e = &f.est;
        let mut line = String::new();
        for (k, w) in f.key.iter().zip(&gw) {
            let _ = write!(line, "{k:>w$} ");
        }
        let _ = writeln!(
            s,
            "{line}{:>6} {:>20} {:>22} {:>8} {:>9} {:>20} {:>22} {:>11}",
            e.n_samples,
            pm(e.c, 5),
            pm(e.psi0, 5),
            e.line.map_or("-".into(), |l| format!("{:.5}", l.r2)),
            e.l_mean.map_or("-".into(), |l| format!("{l:.4}")),
            pm(e.r_vpp, 4),
            pm(e.gamma, 5),
            e.status.name()
        );
    }
    if let Some(t) = h.truth {
        let _ = writeln!(s);
        for f in fits {
            let e = &f.est;
            let label = group_label(group_by, &f.key);
            match t {
                Truth::Vpp { r_vpp, gamma } => {
                    let _ = writeln!(
                        s,
                        "{label}: simulated with VPP control at r_vpp = {r_vpp} m, gamma = {gamma} rad: estimate off by {} (r_vpp) and {} (gamma)",
                        rel(e.r_vpp, r_vpp),
                        rel(e.gamma, gamma)
                    );
                }
                Truth::Fmch { c, psi0 } => {
                    let _ = writeln!(
                        s,
                        "{label}: simulated with FMCH at c = {c} m, psi0 = {psi0} rad: estimate off by {} (c) and {} (psi0)",
                        rel(e.c, c),
                        rel(e.psi0, psi0)
                    );
                }
            }
        }
    }
    s
}

/// `--json`: one object per group.
fn json_lines(group_by: &[String], fits: &[GroupFit], h: &Header) -> anyhow::Result<String> {
    let mut s = String::new();
    for f in fits {
        let e = &f.est;
        let group: serde_json::Map<String, serde_json::Value> =
            group_by.iter().zip(&f.key).map(|(g, k)| (g.clone(), serde_json::json!(k))).collect();
        let val = |q: Option<vpp::Estimate>| q.map_or(serde_json::Value::Null, |x| num(x.value));
        let se = |q: Option<vpp::Estimate>| q.map_or(serde_json::Value::Null, |x| num(x.se));
        let o = |x: Option<f64>| x.map_or(serde_json::Value::Null, num);
        let p = e.vpp_point();
        let truth = h.truth.map(|t| match t {
            Truth::Vpp { r_vpp, gamma } => serde_json::json!({ "hip": "vpp", "r_vpp": r_vpp, "gamma": gamma }),
            Truth::Fmch { c, psi0 } => serde_json::json!({ "hip": "fmch", "c": c, "psi0": psi0 }),
        });
        let v = serde_json::json!({
            "group": group,
            "status": e.status.name(),
            "message": e.status.message(),
            "n_samples": e.n_samples,
            "n_low_force": e.n_low_force,
            "min_force": num(e.min_force),
            "l_mean": o(e.l_mean),
            "psi_min": o(e.psi_range.map(|r| r.0)),
            "psi_max": o(e.psi_range.map(|r| r.1)),
            "c": val(e.c), "c_se": se(e.c),
            "psi0": val(e.psi0), "psi0_se": se(e.psi0),
            "cov_c_psi0": o(e.cov_c_psi0),
            "r2": o(e.line.map(|l| l.r2)),
            "residual_sd": o(e.line.map(|l| l.residual_sd)),
            "r": val(e.r), "r_se": se(e.r),
            "r_vpp": val(e.r_vpp), "r_vpp_se": se(e.r_vpp),
            "gamma": val(e.gamma), "gamma_se": se(e.gamma),
            "vpp_x": o(p.map(|p| p.0)), "vpp_y": o(p.map(|p| p.1)),
            "r_h": num(e.r_h),
            "simulated": truth,
        });
        let _ = writeln!(s, "{}", serde_json::to_string(&v)?);
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_fields_split_at_commas_outside_quotes() {
        assert_eq!(split_csv_line(" a, b ,c"), ["a", "b", "c"]);
        assert_eq!(split_csv_line("\"S, 1\",2,\"say \"\"hi\"\"\""), ["S, 1", "2", "say \"hi\""]);
        assert_eq!(split_csv_line("1,,3"), ["1", "", "3"]);
    }

    #[test]
    fn numbers_that_round_to_zero_print_without_a_sign() {
        assert_eq!(fixed(-1e-7, 5), "0.00000");
        assert_eq!(fixed(-0.25, 2), "-0.25");
        assert_eq!(fixed(0.125, 2), "0.12");
    }
}
