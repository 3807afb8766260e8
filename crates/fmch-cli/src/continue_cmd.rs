//! `fmch continue`: follow the gait family in speed, or the gaits at a fixed
//! speed in a model parameter (`--param`), write one row per point to
//! Parquet and plot the largest nontrivial multiplier against the
//! parameter.

use crate::args::{InitialArgs, ModelArgs, describe_param_error};
use crate::error::user;
use crate::fixed_point_cmd::NewtonArgs;
use crate::output::{check_output_path, print_stdout, write_atomically, write_batch_parquet};
use crate::plot::register_font;
use anyhow::anyhow;
use arrow_array::RecordBatch;
use clap::Args;
use fmch_model::SectionState;
use fmch_poincare::continuation::{Parameter, continue_along};
use fmch_poincare::{Continuation, ContinuationOptions, ContinuationPoint};
use fmch_sweep::row_struct;
use fmch_sweep::rows::Row as _;
use parquet::file::metadata::KeyValue;
use plotters::prelude::*;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Arguments of `fmch continue`.
#[derive(Debug, Clone, Args)]
// The field docs are the `--help` text, whose brackets (`[default: ...]`,
// `[params]`, units `[s]`) and placeholders (`<RESULTS_DIR>`) are literal
// there, not links or HTML.
#[allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
pub struct ContinueArgs {
    /// Model parameters, options and the config file.
    #[command(flatten)]
    pub model: ModelArgs,
    /// The seed of the first point (with `[initial]` of --config); tried
    /// first, then the paper's initial condition. Its `--vx` (alias
    /// `--speed`) is the start speed unless --from is given.
    #[command(flatten)]
    pub initial: InitialArgs,
    /// Newton options.
    #[command(flatten)]
    pub newton: NewtonArgs,
    /// The continuation parameter: `speed`, or a model parameter by its
    /// field name (c, k_hip, mu, k_n, ...), followed at the fixed speed
    /// --vx. Not psi0 or gamma (the gait family exists only where they are
    /// 0).
    #[arg(long, default_value = "speed")]
    pub param: String,
    /// Start value of --param: a speed in m/s [default: --vx, [initial] vx,
    /// else 1], or the model parameter's value [default: its flag or config
    /// value, else the paper's]
    #[arg(long)]
    pub from: Option<f64>,
    /// Steps walked from the seed before the first point's Newton starts,
    /// 0 to 10000
    #[arg(long, default_value_t = 30)]
    pub seed_steps: usize,
    /// Target value(s) of --param; give it twice to go both ways [default
    /// for the speed: 0.4 and 1.4 m/s; at least one is required for a model
    /// parameter]
    #[arg(long = "to", num_args = 1)]
    pub to: Vec<f64>,
    /// First arclength step along the branch in (y_h, y', phi, phi',
    /// lambda / s) (away from folds nearly a step in the parameter over its
    /// scale s: m/s for the speed, printed for a model parameter)
    #[arg(long, default_value_t = 0.02)]
    pub step: f64,
    /// Smallest arclength step before a direction ends
    #[arg(long, default_value_t = 1e-3)]
    pub min_step: f64,
    /// Largest arclength step
    #[arg(long, default_value_t = 0.05)]
    pub max_step: f64,
    /// Output table
    #[arg(long, value_name = "FILE.parquet", default_value = "results/continuation.parquet")]
    pub out: PathBuf,
    /// Output plot of the largest nontrivial multiplier against speed
    #[arg(long, value_name = "FILE.png", default_value = "results/continuation.png")]
    pub plot: PathBuf,
}

/// Runs `fmch continue`.
pub fn run(args: ContinueArgs) -> anyhow::Result<()> {
    let (mut params, sim, z0) = args.model.resolve_with_initial(&args.initial)?;
    let parameter = Parameter::parse(&args.param).map_err(|e| user(format!("invalid --param: {}", e.expected)))?;
    let (speed, targets) = match parameter {
        Parameter::Speed => {
            (args.from.unwrap_or(z0.vx), if args.to.is_empty() { vec![0.4, 1.4] } else { args.to.clone() })
        }
        Parameter::Model(name) => {
            if args.to.is_empty() {
                return Err(user(format!(
                    "--param {name} needs at least one --to (a target value of {name}; give it twice to go both ways)"
                )));
            }
            if let Some(v) = args.from {
                params.set(name, v);
                params.validate().map_err(|e| user(describe_param_error("value", &e, "--from")))?;
            }
            parameter.check(&params).map_err(|e| {
                user(format!("cannot continue in `{}` = {} (--param {name}): {}", e.field, e.value, e.expected))
            })?;
            for &t in &args.to {
                parameter.check_value(&params, t).map_err(|e| user(describe_param_error("target", &e, "--to")))?;
            }
            (z0.vx, args.to.clone())
        }
    };
    // The paper's state at the start speed is the built-in seed; anything
    // else the user set is tried first.
    let seed = (z0 != SectionState { vx: z0.vx, ..SectionState::default() }).then_some(z0);
    for p in [&args.out, &args.plot] {
        if let Some(dir) = p.parent()
            && !dir.as_os_str().is_empty()
            && !dir.exists()
            && dir == Path::new("results")
        {
            std::fs::create_dir_all(dir).map_err(|e| user(format!("cannot create `{}`: {e}", dir.display())))?;
        }
    }
    check_output_path(&args.out, "--out", &["parquet", "pq"])?;
    check_output_path(&args.plot, "--plot", &["png"])?;
    let opts = ContinuationOptions {
        fixed_point: args.newton.options(&args.model, sim),
        step: args.step,
        min_step: args.min_step,
        max_step: args.max_step,
        seed_steps: args.seed_steps,
        ..Default::default()
    };
    let t0 = std::time::Instant::now();
    let c = continue_along(&params, parameter, speed, seed, &targets, &opts).map_err(|e| {
        // The start speed comes from --from (or --vx) in continue.
        let flag = if e.field == "speed" { "--from".to_string() } else { format!("--{}", e.field.replace('_', "-")) };
        user(describe_param_error("value", &e, &flag))
    })?;
    let wall = t0.elapsed().as_secs_f64();
    print_stdout(&summary(&c, parameter, &params, speed, wall));
    let meta = vec![
        KeyValue::new("fmch.tool".into(), "fmch continue".to_string()),
        KeyValue::new("fmch.version".into(), env!("CARGO_PKG_VERSION").to_string()),
        KeyValue::new("fmch.parameter".into(), parameter.name().to_string()),
        KeyValue::new("fmch.params".into(), serde_json::to_string(&params)?),
        KeyValue::new("fmch.options".into(), serde_json::to_string(&opts)?),
        KeyValue::new("fmch.crossings".into(), serde_json::to_string(&c.crossings)?),
        KeyValue::new("fmch.folds".into(), serde_json::to_string(&c.folds)?),
        KeyValue::new("fmch.ends".into(), serde_json::to_string(&c.ends)?),
        KeyValue::new("fmch.start_seed".into(), serde_json::to_string(&c.start_seed)?),
    ];
    write_batch_parquet(&args.out, &table(&c.points, parameter)?, meta)?;
    eprintln!("wrote {} rows to {}", c.points.len(), args.out.display());
    register_font()?;
    write_atomically(&args.plot, |tmp| draw(tmp, &c, parameter, speed, &params))
        .map_err(|e| anyhow!("writing plot `{}`: {e:#}", args.plot.display()))?;
    eprintln!("wrote plot to {}", args.plot.display());
    Ok(())
}

/// `value` of `parameter` for the summary: `1.2 m/s` or `c = 0.3`.
fn at(parameter: Parameter, value: f64, decimals: usize) -> String {
    match parameter {
        Parameter::Speed => format!("{value:.decimals$} m/s"),
        Parameter::Model(n) => format!("{n} = {value:.decimals$}"),
    }
}

fn summary(c: &Continuation, parameter: Parameter, params: &fmch_model::Params, speed: f64, wall: f64) -> String {
    let mut s = String::new();
    if let Parameter::Model(name) = parameter {
        let unit = parameter.unit();
        let scale = parameter.scale(params);
        let scale = if unit == "-" { format!("{scale}") } else { format!("({scale} {unit})") };
        let _ = writeln!(s, "continuing in {name} [{unit}] at {speed} m/s (arclength steps in {name} / {scale})");
    }
    if let Some(why) = &c.seed_failure {
        let _ = writeln!(s, "{why}; using the gait search's other seeds");
    }
    match c.start_seed {
        Some(fmch_poincare::continuation::StartSeed::Given) => {
            let _ = writeln!(s, "first point from the given initial state");
        }
        Some(fmch_poincare::continuation::StartSeed::Search(src)) => {
            let _ = writeln!(s, "first point from the gait search ({} seed)", src.name());
        }
        None => {}
    }
    let _ = writeln!(
        s,
        "{:>8} {:>6} {:>10} {:>10} {:>9} {:>8} {:>6}",
        parameter.name(),
        "branch",
        "y_h",
        "dphi",
        "max|lam|",
        "trivial",
        "stable"
    );
    for p in &c.points {
        let fp = &p.fixed_point;
        let _ = writeln!(
            s,
            "{:>8.4} {:>6} {:>10.6} {:>10.5} {:>9.5} {:>8} {:>6}",
            p.value,
            p.branch,
            fp.z.y_h,
            fp.z.dphi,
            fp.max_nontrivial,
            fp.trivial_multiplier.map_or_else(|| "-".to_string(), |m| format!("{:.5}", m.re)),
            if fp.stable { "yes" } else { "no" }
        );
    }
    let fold_at = |v: f64| match parameter {
        Parameter::Speed => format!("v = {v:.4} m/s"),
        Parameter::Model(_) => at(parameter, v, 4),
    };
    for f in &c.folds {
        let _ = writeln!(
            s,
            "fold at {} (the branch turns back; continuing on the other branch, branch {})",
            fold_at(f.value),
            f.branch_after
        );
    }
    for x in &c.crossings {
        let _ = writeln!(
            s,
            "crossing at {} (between the points {:.4} and {:.4}; bisected {} times to [{:.9}, {:.9}]): {} multiplier, \
             {} with increasing {}",
            at(parameter, x.value, 6),
            x.between.0,
            x.between.1,
            x.bisections,
            x.bracket.0,
            x.bracket.1,
            x.kind.name(),
            if x.destabilising_with_increase { "leaving the unit circle" } else { "returning inside the unit circle" },
            parameter.name()
        );
    }
    for (target, why) in &c.ends {
        let target = match parameter {
            Parameter::Speed => format!("{target} m/s"),
            Parameter::Model(n) => format!("{n} = {target}"),
        };
        let _ = writeln!(s, "towards {target}: {why}");
    }
    let stable: Vec<f64> = c.points.iter().filter(|p| p.fixed_point.stable).map(|p| p.value).collect();
    let (lo, hi) = stable.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
    if lo <= hi {
        match parameter {
            Parameter::Speed => {
                let _ = writeln!(s, "stable gaits found between {lo:.4} and {hi:.4} m/s");
            }
            Parameter::Model(n) => {
                let _ = writeln!(s, "stable gaits found for {n} between {lo:.4} and {hi:.4} (at {speed} m/s)");
            }
        }
    }
    let _ = writeln!(s, "{} points in {:.2} s", c.points.len(), wall);
    s
}

row_struct! {
    /// One row of the `fmch continue` table: a point of the branch (columns
    /// documented in the README; each unit in the Arrow field metadata
    /// `unit`).
    #[derive(Debug, Clone, PartialEq)]
    pub struct ContinueRow {
        /// The continuation parameter: `speed` or a model parameter's name.
        pub parameter: &'static str [unit "-"],
        /// The parameter's value (equal to `speed` for `speed`), in its unit:
        /// the file's field metadata gives the parameter's
        /// ([`Parameter::unit`]; `param` here stands for it).
        pub value: f64 [unit "param"],
        /// Section speed x' at mid-stance (prescribed).
        pub speed: f64 [unit "m/s"],
        /// Fixed point: hip height y_h.
        pub y_h: f64 [unit "m"],
        /// Fixed point: CoM horizontal velocity x'.
        pub vx: f64 [unit "m/s"],
        /// Fixed point: CoM vertical velocity y'.
        pub vy: f64 [unit "m/s"],
        /// Fixed point: trunk angle phi.
        pub phi: f64 [unit "rad"],
        /// Fixed point: trunk angular velocity phi'.
        pub dphi: f64 [unit "rad/s"],
        /// max |P(z*) - z*| over the five components (mixed units of z).
        pub residual: f64 [unit "-"],
        /// Arclength along the branch (scaled unknowns).
        pub arclength: f64 [unit "-"],
        /// Speed component of the unit tangent (0 for a model parameter).
        pub tangent_speed: f64 [unit "-"],
        /// The parameter's component of the unit tangent.
        pub tangent_value: f64 [unit "-"],
        /// Multiplier 1 (by decreasing modulus), real part.
        pub mult1_re: f64 [unit "-"],
        /// Multiplier 1, imaginary part.
        pub mult1_im: f64 [unit "-"],
        /// Multiplier 1, modulus.
        pub mult1_abs: f64 [unit "-"],
        /// Multiplier 2, real part.
        pub mult2_re: f64 [unit "-"],
        /// Multiplier 2, imaginary part.
        pub mult2_im: f64 [unit "-"],
        /// Multiplier 2, modulus.
        pub mult2_abs: f64 [unit "-"],
        /// Multiplier 3, real part.
        pub mult3_re: f64 [unit "-"],
        /// Multiplier 3, imaginary part.
        pub mult3_im: f64 [unit "-"],
        /// Multiplier 3, modulus.
        pub mult3_abs: f64 [unit "-"],
        /// Multiplier 4, real part.
        pub mult4_re: f64 [unit "-"],
        /// Multiplier 4, imaginary part.
        pub mult4_im: f64 [unit "-"],
        /// Multiplier 4, modulus.
        pub mult4_abs: f64 [unit "-"],
        /// Multiplier 5, real part.
        pub mult5_re: f64 [unit "-"],
        /// Multiplier 5, imaginary part.
        pub mult5_im: f64 [unit "-"],
        /// Multiplier 5, modulus.
        pub mult5_abs: f64 [unit "-"],
        /// The multiplier along the family, real part (null when none was
        /// identified).
        pub trivial_re: Option<f64> [unit "-"],
        /// The multiplier along the family, imaginary part (null when none).
        pub trivial_im: Option<f64> [unit "-"],
        /// Largest modulus of the other multipliers.
        pub max_nontrivial: f64 [unit "-"],
        /// Foot-to-foot distance (this and the next five are null when the
        /// gait's descriptor step failed, and each is null when not finite).
        pub step_length: Option<f64> [unit "m"],
        /// Mid-stance to mid-stance time.
        pub step_time: Option<f64> [unit "s"],
        /// Double-support share of the step time.
        pub ds_fraction: Option<f64> [unit "-"],
        /// CoM displacement over the step time.
        pub mean_speed: Option<f64> [unit "m/s"],
        /// Positive work of both hips over a step.
        pub hip_work_positive: Option<f64> [unit "J"],
        /// Peak |total hip torque| on the trunk.
        pub peak_torque_total: Option<f64> [unit "N m"],
        /// The gait is stable.
        pub stable: bool [unit "-"],
        /// Newton status of the point's solve.
        pub status: &'static str [unit "-"],
        /// Branch: 0, then +1 at each fold.
        pub branch: usize [unit "-"],
        /// Newton iterations.
        pub iterations: usize [unit "-"],
        /// Step-map evaluations of the point's solve.
        pub map_evaluations: usize [unit "-"],
    }
}

impl ContinueRow {
    /// The row of a point of a continuation in `parameter`.
    pub fn new(p: &ContinuationPoint, parameter: Parameter) -> Self {
        let fp = &p.fixed_point;
        let [m1, m2, m3, m4, m5] = fp.multipliers;
        let triv = fp.trivial_multiplier;
        let m = fp.metrics;
        Self {
            parameter: parameter.name(),
            value: p.value,
            speed: p.speed,
            y_h: fp.z.y_h,
            vx: fp.z.vx,
            vy: fp.z.vy,
            phi: fp.z.phi,
            dphi: fp.z.dphi,
            residual: fp.residual,
            arclength: p.arclength,
            tangent_speed: if parameter == Parameter::Speed { p.tangent[1] } else { 0.0 },
            tangent_value: p.tangent[1],
            mult1_re: m1.re,
            mult1_im: m1.im,
            mult1_abs: m1.abs(),
            mult2_re: m2.re,
            mult2_im: m2.im,
            mult2_abs: m2.abs(),
            mult3_re: m3.re,
            mult3_im: m3.im,
            mult3_abs: m3.abs(),
            mult4_re: m4.re,
            mult4_im: m4.im,
            mult4_abs: m4.abs(),
            mult5_re: m5.re,
            mult5_im: m5.im,
            mult5_abs: m5.abs(),
            trivial_re: triv.map(|t| t.re),
            trivial_im: triv.map(|t| t.im),
            max_nontrivial: fp.max_nontrivial,
            step_length: m.map(|m| m.step_length),
            step_time: m.map(|m| m.step_time),
            ds_fraction: m.map(|m| m.ds_fraction),
            mean_speed: m.map(|m| m.mean_speed),
            hip_work_positive: m.map(|m| m.hip_work_positive),
            peak_torque_total: m.map(|m| m.peak_torque_total),
            stable: fp.stable,
            status: fp.status.name(),
            branch: p.branch,
            iterations: fp.iterations,
            map_evaluations: fp.map_evaluations,
        }
    }
}

/// One row per point; columns documented in the README. The schema is
/// [`ContinueRow`]'s with the unit of `value` set to the parameter's.
fn table(points: &[ContinuationPoint], parameter: Parameter) -> anyhow::Result<RecordBatch> {
    let rows: Vec<ContinueRow> = points.iter().map(|p| ContinueRow::new(p, parameter)).collect();
    let batch = ContinueRow::to_record_batch(&rows)?;
    Ok(with_value_unit(&batch, parameter.unit())?)
}

/// `batch` with the field metadata `unit` of column `value` set to `unit`.
fn with_value_unit(batch: &RecordBatch, unit: &str) -> Result<RecordBatch, arrow_schema::ArrowError> {
    let schema = batch.schema();
    let fields: Vec<arrow_schema::Field> = schema
        .fields()
        .iter()
        .map(|f| {
            let f = f.as_ref().clone();
            if f.name() == "value" {
                f.with_metadata(std::collections::HashMap::from([("unit".to_string(), unit.to_string())]))
            } else {
                f
            }
        })
        .collect();
    RecordBatch::try_new(std::sync::Arc::new(arrow_schema::Schema::new(fields)), batch.columns().to_vec())
}

fn draw(
    file: &Path,
    c: &Continuation,
    parameter: Parameter,
    speed: f64,
    params: &fmch_model::Params,
) -> anyhow::Result<()> {
    let e = |err: &dyn std::fmt::Display| anyhow!("{err}");
    let root = BitMapBackend::new(file, (1000, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let pts: Vec<(f64, f64)> = c.points.iter().map(|p| (p.value, p.fixed_point.max_nontrivial)).collect();
    let (vlo, vhi) = pts.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), (v, _)| (a.min(*v), b.max(*v)));
    // Margins: 0.02 m/s for the speed, else 5 % of the range (or of the
    // parameter's scale when the range is empty).
    let pad = match parameter {
        Parameter::Speed => 0.02,
        Parameter::Model(_) if vhi > vlo => 0.05 * (vhi - vlo),
        Parameter::Model(_) => 0.05 * parameter.scale(params),
    };
    let (vlo, vhi) = if vlo.is_finite() {
        (vlo - pad, vhi + pad)
    } else {
        let v = parameter.value(params, speed);
        (v - 1.0 * parameter.scale(params), v + 1.0 * parameter.scale(params))
    };
    let (caption, x_desc) = match parameter {
        Parameter::Speed => (
            format!("Largest nontrivial Floquet multiplier along the gait family ({})", params.hip.name()),
            "section speed x' at mid-stance [m/s]".to_string(),
        ),
        Parameter::Model(n) => (
            format!("Largest nontrivial Floquet multiplier along the gaits at {speed} m/s ({})", params.hip.name()),
            format!("{n} [{}] at section speed x' = {speed} m/s", parameter.unit()),
        ),
    };
    let ymax = pts.iter().map(|p| p.1).fold(1.1f64, f64::max).min(3.0);
    let ymin = (pts.iter().map(|p| p.1).fold(0.9f64, f64::min) - 0.05).max(0.0);
    let mut chart = ChartBuilder::on(&root)
        .caption(caption, ("sans-serif", 20))
        .margin(15)
        .x_label_area_size(50)
        .y_label_area_size(70)
        .build_cartesian_2d(vlo..vhi, ymin..ymax * 1.05)
        .map_err(|x| e(&x))?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc("max nontrivial |lambda|")
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|x| e(&x))?;
    chart
        .draw_series(LineSeries::new([(vlo, 1.0), (vhi, 1.0)], BLACK.mix(0.5).stroke_width(1)))
        .map_err(|x| e(&x))?
        .label("unit circle |lambda| = 1")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLACK.mix(0.5)));
    chart
        .draw_series(LineSeries::new(pts.iter().copied(), BLUE.stroke_width(2)))
        .map_err(|x| e(&x))?
        .label("max nontrivial |lambda|")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLUE.stroke_width(2)));
    chart
        .draw_series(
            pts.iter()
                .map(|&(v, m)| Circle::new((v, m.min(ymax)), 3, if m < 1.0 { BLUE.filled() } else { RED.filled() })),
        )
        .map_err(|x| e(&x))?;
    for (i, x) in c.crossings.iter().enumerate() {
        let dy = (0.04 + 0.05 * (i % 2) as f64) * (ymax - ymin);
        chart.draw_series(std::iter::once(Cross::new((x.value, 1.0), 8, RED.stroke_width(2)))).map_err(|x| e(&x))?;
        chart
            .draw_series(std::iter::once(Text::new(
                x.kind.name().to_string(),
                (x.value, 1.0 + dy),
                ("sans-serif", 14).into_font().color(&RED),
            )))
            .map_err(|x| e(&x))?;
    }
    for f in &c.folds {
        chart
            .draw_series(std::iter::once(TriangleMarker::new((f.value, 1.0), 8, BLACK.filled())))
            .map_err(|x| e(&x))?;
        chart
            .draw_series(std::iter::once(Text::new(
                "fold".to_string(),
                (f.value, 1.0 - 0.06 * (ymax - ymin)),
                ("sans-serif", 14).into_font().color(&BLACK),
            )))
            .map_err(|x| e(&x))?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(|x| e(&x))?;
    root.present().map_err(|x| e(&x))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::output::test_support::{
        Scratch, assert_columns, assert_readme_table, cols, non_finite, numbers, read_back, strings,
    };
    use arrow_schema::DataType::{Boolean, Float64, Int64, Utf8};

    /// The table as `fmch continue` writes it has the declared columns,
    /// and every column holds its quantity of the points.
    #[test]
    fn the_continuation_file_is_the_row_struct() {
        let params = fmch_model::Params::default();
        let c = continue_along(&params, Parameter::Speed, 1.1, None, &[1.2], &ContinuationOptions::default()).unwrap();
        let points = &c.points;
        assert!(points.len() >= 3, "{}", points.len());
        let file = Scratch::new("continue");
        write_batch_parquet(&file.0, &table(points, Parameter::Speed).unwrap(), vec![]).unwrap();

        let (schema, batches) = read_back(&file.0);
        let mut want = cols("parameter", Utf8, false);
        let mults: String = (1..=5).map(|k| format!("mult{k}_re mult{k}_im mult{k}_abs ")).collect();
        want.extend(cols(
            &format!("value speed y_h vx vy phi dphi residual arclength tangent_speed tangent_value {mults}"),
            Float64,
            false,
        ));
        want.extend(cols("trivial_re trivial_im", Float64, true));
        want.extend(cols("max_nontrivial", Float64, false));
        want.extend(cols(
            "step_length step_time ds_fraction mean_speed hip_work_positive peak_torque_total",
            Float64,
            true,
        ));
        want.extend(cols("stable", Boolean, false));
        want.extend(cols("status", Utf8, false));
        want.extend(cols("branch iterations map_evaluations", Int64, false));
        assert_columns(&schema, &want);
        // The row struct's schema, but `value` in the parameter's unit.
        let declared = ContinueRow::schema();
        for (f, d) in schema.fields().iter().zip(declared.fields()) {
            if f.name() == "value" {
                assert_eq!((d.metadata()["unit"].as_str(), f.metadata()["unit"].as_str()), ("param", "m/s"));
                assert_eq!(f.as_ref().clone().with_metadata(d.metadata().clone()), *d.as_ref());
            } else {
                assert_eq!(f, d);
            }
        }
        let unit = |n: &str| schema.field_with_name(n).unwrap().metadata()["unit"].clone();
        assert_eq!(
            [unit("speed"), unit("dphi"), unit("hip_work_positive"), unit("mult1_abs")],
            ["m/s", "rad/s", "J", "-"]
        );

        assert_eq!(strings(&batches, "parameter"), vec!["speed"; points.len()]);
        let status: Vec<&str> = points.iter().map(|p| p.fixed_point.status.name()).collect();
        assert_eq!(strings(&batches, "status"), status);
        let check = |name: &str, f: &dyn Fn(&ContinuationPoint) -> f64| {
            let want: Vec<Option<f64>> = points.iter().map(|p| Some(f(p))).collect();
            assert_eq!(numbers(&batches, name), want, "column {name}");
        };
        let fp = |p: &ContinuationPoint| p.fixed_point;
        let m = |p: &ContinuationPoint| fp(p).metrics.unwrap();
        check("value", &|p| p.value);
        check("speed", &|p| p.speed);
        check("y_h", &|p| fp(p).z.y_h);
        check("vx", &|p| fp(p).z.vx);
        check("vy", &|p| fp(p).z.vy);
        check("phi", &|p| fp(p).z.phi);
        check("dphi", &|p| fp(p).z.dphi);
        check("residual", &|p| fp(p).residual);
        check("arclength", &|p| p.arclength);
        check("tangent_speed", &|p| p.tangent[1]);
        check("tangent_value", &|p| p.tangent[1]);
        for k in 0..5 {
            check(&format!("mult{}_re", k + 1), &|p| fp(p).multipliers[k].re);
            check(&format!("mult{}_im", k + 1), &|p| fp(p).multipliers[k].im);
            check(&format!("mult{}_abs", k + 1), &|p| fp(p).multipliers[k].abs());
        }
        check("trivial_re", &|p| fp(p).trivial_multiplier.unwrap().re);
        check("trivial_im", &|p| fp(p).trivial_multiplier.unwrap().im);
        check("max_nontrivial", &|p| fp(p).max_nontrivial);
        check("step_length", &|p| m(p).step_length);
        check("step_time", &|p| m(p).step_time);
        check("ds_fraction", &|p| m(p).ds_fraction);
        check("mean_speed", &|p| m(p).mean_speed);
        check("hip_work_positive", &|p| m(p).hip_work_positive);
        check("peak_torque_total", &|p| m(p).peak_torque_total);
        check("stable", &|p| f64::from(u8::from(fp(p).stable)));
        check("branch", &|p| p.branch as f64);
        check("iterations", &|p| fp(p).iterations as f64);
        check("map_evaluations", &|p| fp(p).map_evaluations as f64);

        // A model parameter: its name in every row, no speed tangent, and
        // its unit on `value`.
        let t = table(&points[..1], Parameter::parse("mu").unwrap()).unwrap();
        assert_eq!(strings(std::slice::from_ref(&t), "parameter"), ["mu"]);
        assert_eq!(numbers(std::slice::from_ref(&t), "tangent_speed"), [Some(0.0)]);
        assert_eq!(t.schema().field_with_name("value").unwrap().metadata()["unit"], "-");
        let t = table(&points[..1], Parameter::parse("c").unwrap()).unwrap();
        assert_eq!(t.schema().field_with_name("value").unwrap().metadata()["unit"], "m");
    }

    /// The README's continuation column table lists every column with the
    /// file's type, nullability and unit (`value`'s is the parameter's).
    #[test]
    fn the_readme_continuation_table_is_the_row_struct() {
        assert_readme_table::<ContinueRow>("### Continuation (`fmch continue`)", &[("the parameter's", "param")]);
    }

    /// A point without a trivial multiplier, one whose descriptor step
    /// failed and one whose descriptors are not finite (a step of zero
    /// time makes `ds_fraction` and `mean_speed` 0/0 = NaN): the file reads
    /// back with nulls there and no NaN or infinity in any float column.
    /// The points are real ones with those fields changed: a converged
    /// continuation point gives none of these (its step map ran).
    #[test]
    fn missing_values_of_the_continuation_file_are_null() {
        let params = fmch_model::Params::default();
        let c = continue_along(&params, Parameter::Speed, 1.1, None, &[1.15], &ContinuationOptions::default()).unwrap();
        let real = c.points[0];
        assert!(real.fixed_point.trivial_multiplier.is_some() && real.fixed_point.metrics.is_some());
        let mut no_trivial = real;
        no_trivial.fixed_point.trivial_multiplier = None;
        let mut no_metrics = real;
        no_metrics.fixed_point.metrics = None;
        let mut undefined = real;
        if let Some(m) = undefined.fixed_point.metrics.as_mut() {
            m.step_time = 0.0;
            m.ds_fraction = m.ds_time / m.step_time;
            m.mean_speed = 0.0 / m.step_time;
            m.peak_torque_total = f64::INFINITY;
        }
        let points = [real, no_trivial, no_metrics, undefined];
        let file = Scratch::new("continue-nulls");
        write_batch_parquet(&file.0, &table(&points, Parameter::Speed).unwrap(), vec![]).unwrap();
        let (_, batches) = read_back(&file.0);
        assert_eq!(non_finite(&batches), vec![]);
        let col = |name: &str| numbers(&batches, name).iter().map(Option::is_some).collect::<Vec<bool>>();
        for name in ["trivial_re", "trivial_im"] {
            assert_eq!(col(name), [true, false, true, true], "{name}");
        }
        for name in ["step_length", "hip_work_positive"] {
            assert_eq!(col(name), [true, true, false, true], "{name}");
        }
        for name in ["ds_fraction", "mean_speed", "peak_torque_total"] {
            assert_eq!(col(name), [true, true, false, false], "{name}");
        }
        assert_eq!(numbers(&batches, "step_time")[3], Some(0.0));
    }
}
