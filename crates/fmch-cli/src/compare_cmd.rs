//! `fmch compare`: FMCH against the linear hip spring per speed, from a
//! `fixed-points` sweep with `[robustness]` and optionally a `basin` sweep
//! over the same points.
//!
//! The shaping (stable fraction, best gait, matched basin point, the
//! Markdown table and the Parquet rows) is [`fmch_sweep::compare`]; this
//! module reads the folders, writes `compare.md`, `compare.parquet` and
//! `compare.png` (atomically) and draws the figure.

use crate::error::user;
use crate::output::{print_stdout, write_atomically, write_batch_parquet};
use crate::plot::{FONT_NAME, register_font, tick};
use crate::plot_cmd::{parquet_columns, read_frame};
use anyhow::{Context, anyhow};
use clap::Args;
use fmch_sweep::compare::{self, CompareRow, Comparison, DEFAULT_HIPS};
use fmch_sweep::heatmap::{self, Frame};
use parquet::file::metadata::KeyValue;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// Arguments of `fmch compare`.
#[derive(Debug, Clone, Args)]
#[command(after_help = "\
Examples:
  fmch sweep sweeps/fmch-vs-linear.toml && fmch sweep sweeps/fmch-vs-linear-basin.toml
  fmch compare results/fmch-vs-linear --basin results/fmch-vs-linear-basin
  fmch compare results/fmch-vs-linear --out figs")]
// The field docs are the `--help` text, whose brackets (`[default: ...]`,
// `[params]`, units `[s]`) and placeholders (`<RESULTS_DIR>`) are literal
// there, not links or HTML.
#[allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
pub struct CompareArgs {
    /// Results folder of a `fixed-points` sweep with a [robustness] table
    /// and both controllers (e.g. results/fmch-vs-linear)
    #[arg(value_name = "RESULTS_DIR")]
    pub results: PathBuf,
    /// Results folder of a `basin` sweep over the same points (e.g.
    /// results/fmch-vs-linear-basin): adds the survived fraction of the
    /// basin map at each best gait's point
    #[arg(long, value_name = "BASIN_DIR")]
    pub basin: Option<PathBuf>,
    /// Folder for compare.md, compare.parquet and compare.png (created if
    /// missing) [default: RESULTS_DIR/_compare]
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

/// A sweep folder: its part files and the text of its `_spec.toml`.
struct Folder {
    parts: Vec<PathBuf>,
    spec: String,
    columns: Vec<String>,
}

fn open_folder(dir: &Path, flag: &str) -> anyhow::Result<Folder> {
    if !dir.exists() {
        return Err(user(format!("{flag} `{}` does not exist", dir.display())));
    }
    if !dir.is_dir() {
        return Err(user(format!("{flag} `{}` is not a folder: give a sweep's results folder", dir.display())));
    }
    let names = fmch_sweep::output::list(dir).map_err(|e| user(e.to_string()))?;
    let parts: Vec<PathBuf> =
        names.iter().filter(|n| n.starts_with("part-") && n.ends_with(".parquet")).map(|n| dir.join(n)).collect();
    if parts.is_empty() {
        return Err(user(format!(
            "{flag} `{}` holds no part-*.parquet files: not a sweep's results folder (run `fmch sweep SPEC` first)",
            dir.display()
        )));
    }
    let spec = std::fs::read_to_string(dir.join(fmch_sweep::output::SPEC_COPY)).unwrap_or_default();
    let columns = parquet_columns(&parts[0])?;
    Ok(Folder { parts, spec, columns })
}

/// Reads the columns of `wanted` that the files have (the library names
/// the ones they lack).
fn read_some(files: &[PathBuf], have: &[String], wanted: &[String]) -> anyhow::Result<Frame> {
    let names: Vec<String> = wanted.iter().filter(|w| have.contains(w)).cloned().collect();
    read_frame(files, &names)
}

/// The largest size scanned per direction, from `[robustness]` of the
/// spec (the defaults of `fmch_poincare::basin::default_max` otherwise).
fn crit_max(spec: &str) -> impl Fn(&str) -> Option<f64> + use<> {
    let table = spec.parse::<toml::Table>().ok();
    let r = table.and_then(|t| t.get("robustness").and_then(|r| r.as_table()).cloned());
    move |direction: &str| {
        let key = if direction.starts_with("dphi") {
            "max_dphi"
        } else if direction.starts_with("vx") {
            "max_vx"
        } else {
            "max_y_h"
        };
        let given = r.as_ref().and_then(|r| r.get(key)).and_then(|v| v.as_float().or(v.as_integer().map(|i| i as f64)));
        Some(given.unwrap_or_else(|| fmch_poincare::basin::default_max(direction)))
    }
}

/// Runs `fmch compare`.
pub fn run(args: CompareArgs) -> anyhow::Result<()> {
    let results = open_folder(&args.results, "RESULTS_DIR")?;
    match heatmap::spec_analysis(&results.spec).as_deref() {
        Some("basin") => {
            return Err(user(format!(
                "RESULTS_DIR `{}` is a `basin` sweep's folder: give the `fixed-points` sweep's folder as \
                 RESULTS_DIR and this one as --basin",
                args.results.display()
            )));
        }
        Some(a) if a != "fixed-points" => {
            return Err(user(format!(
                "RESULTS_DIR `{}` is a `{a}` sweep's folder: `fmch compare` needs a `fixed-points` sweep with a \
                 [robustness] table (e.g. sweeps/fmch-vs-linear.toml)",
                args.results.display()
            )));
        }
        _ => {}
    }
    let gaits = read_some(&results.parts, &results.columns, &compare::needed_gait_columns())?;
    let table_name = format!("the part files of `{}`", args.results.display());

    let (basins, basin_gaits) = match &args.basin {
        None => (None, None),
        Some(dir) => {
            let b = open_folder(dir, "--basin")?;
            if let Some(a) = heatmap::spec_analysis(&b.spec).filter(|a| a != "basin") {
                return Err(user(format!(
                    "--basin `{}` is a `{a}` sweep's folder, not a `basin` one (e.g. sweeps/fmch-vs-linear-basin.toml)",
                    dir.display()
                )));
            }
            let summary = dir.join(fmch_sweep::basin::BASINS_FILE);
            if !summary.is_file() {
                return Err(user(format!(
                    "--basin `{}` has no {}: not the folder of a complete `basin` sweep (run it to the end without \
                     --shard)",
                    dir.display(),
                    fmch_sweep::basin::BASINS_FILE
                )));
            }
            let cols = parquet_columns(&summary)?;
            let frame = read_some(std::slice::from_ref(&summary), &cols, &compare::needed_basin_columns())?;
            let wanted = ["point_id".to_string(), "gait_max_nontrivial".to_string()];
            let per_cell =
                if wanted.iter().all(|w| b.columns.contains(w)) { Some(read_frame(&b.parts, &wanted)?) } else { None };
            (Some(frame), per_cell)
        }
    };
    let cmp = compare::compare(&gaits, basins.as_ref(), basin_gaits.as_ref(), &DEFAULT_HIPS, &table_name)
        .map_err(|e| user(e.to_string()))?;

    // `_compare/` inside the results folder by default: a `compare.parquet`
    // of its own schema next to the parts would break
    // `pandas.read_parquet(folder)`, which reads every file not starting
    // with `_` or `.`.
    let out = args.out.clone().unwrap_or_else(|| args.results.join("_compare"));
    std::fs::create_dir_all(&out).map_err(|e| user(format!("cannot create --out `{}`: {e}", out.display())))?;
    let max = crit_max(&results.spec);
    let table = compare::markdown(&cmp, &max);
    let notes = compare::notes(&cmp);
    print_stdout(&table);
    for n in &notes {
        eprintln!("note: {n}");
    }

    let md_path = out.join("compare.md");
    let doc = document(&cmp, &table, &notes, &args);
    write_atomically(&md_path, |tmp| {
        std::fs::write(tmp, doc.as_bytes()).with_context(|| format!("cannot write `{}`", tmp.display()))
    })?;
    let pq_path = out.join("compare.parquet");
    let batch = compare::to_batch(&cmp).map_err(anyhow::Error::new)?;
    let kv = |k: &str, v: String| KeyValue::new(format!("fmch.{k}"), v);
    let meta = vec![
        kv("tool", "fmch compare".into()),
        kv("version", env!("CARGO_PKG_VERSION").into()),
        kv("results", args.results.display().to_string()),
        kv("basin", args.basin.as_ref().map(|b| b.display().to_string()).unwrap_or_default()),
        kv("spec", results.spec.clone()),
    ];
    write_batch_parquet(&pq_path, &batch, meta)?;
    let png_path = out.join("compare.png");
    register_font()?;
    write_atomically(&png_path, |tmp| draw(tmp, &cmp, &args.results))
        .map_err(|e| anyhow!("writing plot `{}`: {e:#}", png_path.display()))?;
    for p in [&md_path, &pq_path, &png_path] {
        eprintln!("wrote {}", p.display());
    }
    Ok(())
}

/// The text of `compare.md`.
fn document(cmp: &Comparison, table: &str, notes: &[String], args: &CompareArgs) -> String {
    let mut s = format!("# FMCH against the linear hip spring: `{}`\n\n", args.results.display());
    s.push_str(&format!(
        "`fmch compare {}{}` ({} {}). Per speed and controller: points of the controller's parameter box with a \
         stable gait; the best gait (smallest largest nontrivial |λ|) and its point; at that gait the critical \
         perturbations (smallest kick that makes it fail within the [robustness] steps; `> max`: none up to the \
         largest size scanned), the hip-torque jumps at touchdown and takeoff, the peak |total hip torque| and \
         the positive hip work per step",
        args.results.display(),
        args.basin.as_ref().map(|b| format!(" --basin {}", b.display())).unwrap_or_default(),
        "fmch",
        env!("CARGO_PKG_VERSION"),
    ));
    if cmp.with_basin {
        s.push_str(
            "; the share of the basin map at the same point that did not fail (converged + walking), ± its \
             standard error",
        );
    }
    s.push_str(".\n\n");
    s.push_str(table);
    if !notes.is_empty() {
        s.push('\n');
        for n in notes {
            s.push_str(&format!("* {n}\n"));
        }
    }
    s.push_str("\nColumns of compare.parquet:\n\n");
    s.push_str(&fmch_sweep::table::markdown_table(&compare::columns()));
    s
}

// ----------------------------------------------------------------- figure

/// Colour of a controller's line.
fn hip_color(hip: &str) -> RGBColor {
    match hip {
        "fmch" => RGBColor(31, 119, 180),
        "linear" => RGBColor(214, 39, 40),
        _ => RGBColor(80, 80, 80),
    }
}

/// The value a panel shows for a row (`None`: no point drawn).
type RowValue = Box<dyn Fn(&CompareRow) -> Option<f64>>;

/// A controller's points of a panel: (speed, value).
type Series = (String, Vec<(f64, Option<f64>)>);

/// One panel: a value per row, and its title.
struct Panel {
    title: String,
    value: RowValue,
    floor_zero: bool,
    line_at: Option<f64>,
}

/// The smallest critical size over both signs of the first coordinate
/// (`dphi`, then `vx`, then `y_h`) with a computed direction: the kick of
/// either sign that fells the best gait.
fn smallest_crit(cmp: &Comparison) -> (String, RowValue) {
    for coord in ["dphi", "vx", "y_h"] {
        let dirs: Vec<String> =
            cmp.directions.iter().filter(|d| d.starts_with(&format!("{coord}_"))).cloned().collect();
        if dirs.is_empty() {
            continue;
        }
        let unit = compare::direction_unit(&dirs[0]);
        let names = dirs.iter().map(|d| compare::direction_short(d)).collect::<Vec<_>>().join(", ");
        let title = format!("critical perturbation, smallest of {names} [{unit}]");
        let f = move |r: &CompareRow| -> Option<f64> {
            dirs.iter().filter_map(|d| r.crit(d).and_then(|c| c.size)).reduce(f64::min)
        };
        return (title, Box::new(f));
    }
    ("critical perturbation (none computed)".into(), Box::new(|_: &CompareRow| None))
}

fn draw(file: &Path, cmp: &Comparison, results: &Path) -> anyhow::Result<()> {
    let e = |err: &dyn std::fmt::Display| anyhow!("{err}");
    let root = BitMapBackend::new(file, (1500, 900)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let (top, body) = root.split_vertically(44);
    top.draw(&Text::new(
        format!("FMCH against the linear hip spring, per speed: {}", results.display()),
        (16, 12),
        (FONT_NAME, 20).into_font(),
    ))
    .map_err(|x| e(&x))?;
    let (crit_title, crit_value) = smallest_crit(cmp);
    let best = |f: fn(&compare::Best) -> Option<f64>| move |r: &CompareRow| r.best.as_ref().and_then(f);
    let mut panels = vec![
        Panel {
            title: "fraction of the parameter box with a stable gait".into(),
            value: Box::new(|r: &CompareRow| Some(r.stable_fraction())),
            floor_zero: true,
            line_at: None,
        },
        Panel {
            title: "best gait: largest nontrivial |λ|".into(),
            value: Box::new(best(|b| Some(b.max_nontrivial))),
            floor_zero: false,
            line_at: Some(1.0),
        },
        Panel { title: crit_title, value: crit_value, floor_zero: true, line_at: None },
        Panel {
            title: "best gait: hip-torque jump at touchdown [N m]".into(),
            value: Box::new(best(|b| b.torque_jump_td)),
            floor_zero: true,
            line_at: None,
        },
        Panel {
            title: "best gait: peak |total hip torque| [N m]".into(),
            value: Box::new(best(|b| b.peak_torque_total)),
            floor_zero: true,
            line_at: None,
        },
    ];
    if cmp.with_basin {
        panels.push(Panel {
            title: "basin map at the best gait: survived fraction".into(),
            value: Box::new(|r: &CompareRow| r.basin.as_ref().and_then(|b| b.survived_fraction)),
            floor_zero: true,
            line_at: None,
        });
    } else {
        panels.push(Panel {
            title: "best gait: positive hip work per step [J]".into(),
            value: Box::new(best(|b| b.hip_work_positive)),
            floor_zero: true,
            line_at: None,
        });
    }
    let mut hips: Vec<String> = Vec::new();
    for r in &cmp.rows {
        if !hips.contains(&r.hip) {
            hips.push(r.hip.clone());
        }
    }
    let speeds: Vec<f64> = cmp.rows.iter().map(|r| r.speed).collect();
    let (s0, s1) = speeds.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &s| (a.min(s), b.max(s)));
    let pad = ((s1 - s0) * 0.05).max(0.02);
    let areas = body.split_evenly((2, 3));
    for (k, (area, panel)) in areas.iter().zip(&panels).enumerate() {
        let series: Vec<Series> = hips
            .iter()
            .map(|h| {
                let pts = cmp.rows.iter().filter(|r| &r.hip == h).map(|r| (r.speed, (panel.value)(r))).collect();
                (h.clone(), pts)
            })
            .collect();
        let vals = series.iter().flat_map(|s| s.1.iter().filter_map(|p| p.1)).chain(panel.line_at);
        let (mut lo, mut hi) = vals.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
        if !lo.is_finite() {
            (lo, hi) = (0.0, 1.0);
        }
        if panel.floor_zero {
            lo = lo.min(0.0);
        }
        let span = (hi - lo).max(1e-3);
        let (lo, hi) = (if panel.floor_zero && lo >= 0.0 { lo } else { lo - 0.08 * span }, hi + 0.12 * span);
        let mut chart = ChartBuilder::on(area)
            .caption(&panel.title, (FONT_NAME, 16))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d((s0 - pad)..(s1 + pad), lo..hi)
            .map_err(|x| e(&x))?;
        chart
            .configure_mesh()
            .x_desc("speed [m/s]")
            .label_style((FONT_NAME, 13))
            .axis_desc_style((FONT_NAME, 14))
            .max_light_lines(1)
            .light_line_style(RGBColor(242, 242, 242))
            .x_label_formatter(&|v| tick(*v))
            .y_label_formatter(&|v| tick(*v))
            .draw()
            .map_err(|x| e(&x))?;
        if let Some(y) = panel.line_at {
            let l = PathElement::new(vec![(s0 - pad, y), (s1 + pad, y)], BLACK.mix(0.4).stroke_width(1));
            chart.draw_series(std::iter::once(l)).map_err(|x| e(&x))?;
        }
        for (hip, pts) in &series {
            let color = hip_color(hip);
            // Lines only between neighbouring speeds that both have a value.
            let segments: Vec<PathElement<(f64, f64)>> = pts
                .windows(2)
                .filter_map(|w| match (w[0].1, w[1].1) {
                    (Some(a), Some(b)) => Some(PathElement::new(vec![(w[0].0, a), (w[1].0, b)], color.stroke_width(2))),
                    _ => None,
                })
                .collect();
            chart.draw_series(segments).map_err(|x| e(&x))?;
            let dots = pts.iter().filter_map(|p| p.1.map(|v| Circle::new((p.0, v), 4, color.filled())));
            let s = chart.draw_series(dots).map_err(|x| e(&x))?;
            if k == 0 {
                let name = compare::hip_label(hip).to_string();
                s.label(name).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
            }
        }
        if k == 0 {
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK.mix(0.5))
                .label_font((FONT_NAME, 14))
                .draw()
                .map_err(|x| e(&x))?;
        }
    }
    root.present().map_err(|x| e(&x))?;
    Ok(())
}
