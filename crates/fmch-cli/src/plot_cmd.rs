//! `fmch plot`: pictures (PNG) of a sweep's results folder or of a
//! continuation table, and the default plots a sweep writes when it
//! finishes ([`default_plots`]).
//!
//! The data shaping (the `--where` filter, the pivot onto two axes, the
//! reductions, the colour scales) is [`fmch_sweep::heatmap`]; this module
//! reads the Parquet files and draws with plotters and the embedded font
//! ([`crate::plot::register_font`]).

use crate::error::user;
use crate::output::{check_output_path, write_atomically};
use crate::plot::{FONT_NAME, register_font, tick};
use anyhow::{Context, anyhow};
use clap::Args;
use fmch_sweep::heatmap::{
    self, BasinMap, Cell, Condition, Frame, Grid, OUTCOME, PivotSpec, PlotError, Reduce, Scale, label_colors,
};
use fmch_sweep::points::POINTS_FILE;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Most pictures one `fmch plot` of a basin folder writes (one per
/// parameter point); pick points with --where beyond that.
pub const MAX_PICTURES: usize = 50;
/// Most basin maps the default plots of a sweep draw.
const DEFAULT_BASIN_MAPS: usize = 16;

/// Arguments of `fmch plot`.
#[derive(Debug, Clone, Args)]
#[command(after_help = "\
Examples:
  fmch plot results/paper-table2
  fmch plot results/paper-table2 --x c --y mu --where 'psi0 = 0 and speed = 1.0'
  fmch plot results/paper-table2 --x speed --y c --reduce stable-fraction
  fmch plot results/paper-table2 --x c --y k_n --color outcome --where 'psi0 = 0'
  fmch plot results/my-basin --where 'point_id = 3' --color settled_speed
  fmch plot results/continuation.parquet")]
// The field docs are the `--help` text, whose brackets (`[default: ...]`,
// `[params]`, units `[s]`) and placeholders (`<RESULTS_DIR>`) are literal
// there, not links or HTML.
#[allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
pub struct PlotArgs {
    /// A sweep's results folder (fixed-points, survival or basin), or a
    /// table written by `fmch continue` (.parquet)
    pub path: PathBuf,
    /// Column along x: a grid axis (psi0, k_n, mu, c, speed, ...) or any
    /// numeric column [default: the first grid axis of the spec with
    /// several values; `value` for a continuation]
    #[arg(long)]
    pub x: Option<String>,
    /// Column along y [default: the second such grid axis; `max_nontrivial`
    /// for a continuation]
    #[arg(long)]
    pub y: Option<String>,
    /// Colour column [default: `best_max_nontrivial` (largest nontrivial
    /// |multiplier| of the best gait) for fixed-points, `steps_survived` for
    /// survival, `label` for basin maps]. `outcome` is a derived label:
    /// stable / unstable gait, survived, or the failure reason. Cells
    /// without a value show their failure reason, with a legend
    #[arg(long)]
    pub color: Option<String>,
    /// Keep only the rows that satisfy these conditions: `NAME OP VALUE`
    /// joined by `and`, OP one of = != < <= > >= (numbers compare within
    /// 1e-9 relative), VALUE a number, true, false or a word ('quoted' with
    /// spaces), e.g. 'psi0 = 0 and speed <= 1.0' or 'hip = fmch'; nothing
    /// else (no `or`, no parentheses). May be given several times (joined
    /// by `and`)
    #[arg(long = "where", value_name = "CONDITIONS")]
    pub filter: Vec<String>,
    /// How the rows of one cell (the other axes) are combined: min, max,
    /// mean, first, stable-fraction (share of the points with a stable
    /// gait; not with --color) or mode (commonest label) [default: min for a
    /// numeric colour (the best multiplier over the other axes), mode for a
    /// label colour]
    #[arg(long, value_name = "HOW")]
    pub reduce: Option<String>,
    /// Output picture [default: <RESULTS_DIR>/_plots/<color>-<reduce>-<x>-<y>.png;
    /// basin maps: one file per point, `-point<ID>` added; a continuation:
    /// next to the table, <name>-<y>.png]
    #[arg(long, value_name = "FILE.png")]
    pub out: Option<PathBuf>,
}

/// Maps a data-shaping error to a user error (exit 2).
fn plot_err(e: PlotError) -> anyhow::Error {
    user(e.to_string())
}

/// Reads the names of the columns of a Parquet file.
pub(crate) fn parquet_columns(path: &Path) -> anyhow::Result<Vec<String>> {
    let f = std::fs::File::open(path).with_context(|| format!("cannot open `{}`", path.display()))?;
    let b = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(f)
        .map_err(|e| user(format!("`{}` is not a readable Parquet file: {e}", path.display())))?;
    Ok(b.schema().fields().iter().map(|f| f.name().clone()).collect())
}

/// Reads the columns `names` (those the files have) of Parquet files into
/// one frame.
pub(crate) fn read_frame(files: &[PathBuf], names: &[String]) -> anyhow::Result<Frame> {
    let cols: Vec<&str> = names.iter().map(String::as_str).collect();
    let mut batches = Vec::new();
    for f in files {
        batches.extend(fmch_sweep::output::read_part(f, Some(&cols)).map_err(anyhow::Error::new)?);
    }
    Frame::from_batches(&batches).map_err(plot_err)
}

/// What a path holds.
enum Source {
    /// A results folder.
    Folder(Folder),
    /// A continuation table.
    Continuation(PathBuf),
}

/// A sweep's results folder.
struct Folder {
    dir: PathBuf,
    name: String,
    analysis: Option<String>,
    axes: Vec<String>,
    parts: Vec<PathBuf>,
    part_columns: Vec<String>,
    points: Option<(PathBuf, Vec<String>)>,
}

impl Folder {
    fn open(dir: &Path) -> anyhow::Result<Folder> {
        let names = fmch_sweep::output::list(dir).map_err(|e| user(e.to_string()))?;
        let parts: Vec<PathBuf> =
            names.iter().filter(|n| n.starts_with("part-") && n.ends_with(".parquet")).map(|n| dir.join(n)).collect();
        if parts.is_empty() {
            return Err(user(format!(
                "`{}` holds no part-*.parquet files: not a sweep's results folder (run `fmch sweep SPEC` first)",
                dir.display()
            )));
        }
        let spec = std::fs::read_to_string(dir.join(fmch_sweep::output::SPEC_COPY)).unwrap_or_default();
        let part_columns = parquet_columns(&parts[0])?;
        let points_path = dir.join(POINTS_FILE);
        let points =
            if points_path.is_file() { Some((points_path.clone(), parquet_columns(&points_path)?)) } else { None };
        let name = spec
            .parse::<toml::Table>()
            .ok()
            .and_then(|t| t.get("name").and_then(|n| n.as_str()).map(str::to_string))
            .unwrap_or_else(|| dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default());
        Ok(Folder {
            dir: dir.to_path_buf(),
            name,
            analysis: heatmap::spec_analysis(&spec),
            axes: heatmap::spec_axes(&spec),
            parts,
            part_columns,
            points,
        })
    }

    fn is_basin(&self) -> bool {
        self.analysis.as_deref() == Some("basin") || self.part_columns.iter().any(|c| c == "basin_x")
    }

    /// The table that has every column of `needed` (`outcome` is derived):
    /// `_points.parquet` when it does, else the parts; an unknown column
    /// is an error naming its role and listing what there is.
    fn table_for(&self, needed: &[(&str, &str)]) -> anyhow::Result<(Vec<PathBuf>, Vec<String>)> {
        let has = |cols: &[String], n: &str| n == OUTCOME || cols.iter().any(|c| c == n);
        if let Some((p, cols)) = &self.points
            && needed.iter().all(|(n, _)| has(cols, n))
        {
            return Ok((vec![p.clone()], cols.clone()));
        }
        if let Some((name, role)) = needed.iter().find(|(n, _)| !has(&self.part_columns, n)) {
            let mut available: Vec<String> = self.points.as_ref().map(|p| p.1.clone()).unwrap_or_default();
            for c in self.part_columns.iter().chain(std::iter::once(&OUTCOME.to_string())) {
                if !available.contains(c) {
                    available.push(c.clone());
                }
            }
            let axes = if self.axes.is_empty() {
                String::new()
            } else {
                format!("the grid axes of this sweep: {}; ", self.axes.join(", "))
            };
            return Err(user(format!("unknown column `{name}` for {role}; {axes}available: {}", available.join(", "))));
        }
        Ok((self.parts.clone(), self.part_columns.clone()))
    }
}

fn open_source(path: &Path) -> anyhow::Result<Source> {
    if path.is_dir() {
        return Folder::open(path).map(Source::Folder);
    }
    if !path.is_file() {
        return Err(user(format!("`{}` does not exist", path.display())));
    }
    let cols = parquet_columns(path)?;
    if ["parameter", "value", "arclength"].iter().all(|c| cols.iter().any(|x| x == c)) {
        return Ok(Source::Continuation(path.to_path_buf()));
    }
    Err(user(format!(
        "`{}` is not a table of `fmch continue` (no `parameter`, `value`, `arclength` columns); \
         for a sweep, give its results folder",
        path.display()
    )))
}

fn conditions(args: &PlotArgs) -> anyhow::Result<Vec<Condition>> {
    let mut out = Vec::new();
    for w in &args.filter {
        out.extend(heatmap::parse_where(w).map_err(plot_err)?);
    }
    Ok(out)
}

fn where_text(c: &[Condition]) -> String {
    c.iter().map(ToString::to_string).collect::<Vec<_>>().join(" and ")
}

/// A file-name-safe version of a text.
fn slug(s: &str) -> String {
    let mut out = String::new();
    for ch in s.chars() {
        if ch.is_ascii_alphanumeric() || ch == '.' || ch == '_' || ch == '-' {
            out.push(ch);
        } else if !out.ends_with('_') {
            out.push('_');
        }
    }
    out.trim_matches('_').to_string()
}

/// Runs `fmch plot`.
pub fn run(args: PlotArgs) -> anyhow::Result<()> {
    if let Some(out) = &args.out {
        check_output_path(out, "--out", &["png"])?;
    }
    let conds = conditions(&args)?;
    let reduce = match &args.reduce {
        Some(r) => Some(
            Reduce::parse(r)
                .ok_or_else(|| user(format!("invalid --reduce `{r}`: expected one of {}", Reduce::NAMES.join(", "))))?,
        ),
        None => None,
    };
    register_font()?;
    let written = match open_source(&args.path)? {
        Source::Continuation(p) => vec![continuation(&p, &args, &conds)?],
        Source::Folder(f) if f.is_basin() && (args.x.is_some() || args.y.is_some()) => {
            if args.color.as_deref().is_some_and(|c| c != heatmap::BASIN_FRACTION) {
                return Err(user(
                    "with --x / --y a basin folder is drawn as its basin fraction (area share of `converged`) \
                     per parameter point; leave out --color (or draw the maps of points without --x / --y)"
                        .to_string(),
                ));
            }
            vec![basin_fraction_picture(&f, args.x.clone(), args.y.clone(), reduce, &conds, args.out.clone())?]
        }
        Source::Folder(f) if f.is_basin() => {
            basins(&f, args.color.as_deref(), &conds, args.out.as_deref(), MAX_PICTURES)?
        }
        Source::Folder(f) => {
            let req = HeatmapRequest {
                x: args.x.clone(),
                y: args.y.clone(),
                color: args.color.clone(),
                reduce,
                conds: conds.clone(),
                out: args.out.clone(),
            };
            vec![heatmap_picture(&f, &req)?]
        }
    };
    for (path, what) in written {
        crate::output::print_stdout(&format!("wrote {} ({what})\n", path.display()));
    }
    Ok(())
}

// ----------------------------------------------------------------- heatmaps

struct HeatmapRequest {
    x: Option<String>,
    y: Option<String>,
    color: Option<String>,
    reduce: Option<Reduce>,
    conds: Vec<Condition>,
    out: Option<PathBuf>,
}

fn default_color(f: &Folder, use_points: bool) -> &'static str {
    match f.analysis.as_deref() {
        Some("fixed-points") if use_points => "best_max_nontrivial",
        Some("fixed-points") => "max_nontrivial",
        Some("survival") => "steps_survived",
        _ if f.points.is_some() && use_points => "best_max_nontrivial",
        _ => OUTCOME,
    }
}

fn color_desc(color: &str, reduce: Reduce) -> String {
    if reduce == Reduce::StableFraction {
        return "fraction of points with a stable gait".to_string();
    }
    match color {
        "best_max_nontrivial" => "largest nontrivial |λ| of the best gait".to_string(),
        "max_nontrivial" => "largest nontrivial |λ| per gait".to_string(),
        OUTCOME => "outcome: stable / unstable gait, or why there is none".to_string(),
        other => {
            let (unit, _) = fmch_sweep::table::param_unit(other);
            if unit == "-" { other.to_string() } else { format!("{other} [{unit}]") }
        }
    }
}

fn axis_desc(name: &str) -> String {
    if name == "speed" {
        return "speed [m/s]".to_string();
    }
    let (unit, doc) = fmch_sweep::table::param_unit(name);
    if doc == "model parameter" {
        name.to_string()
    } else if unit == "-" {
        format!("{name} ({doc})")
    } else {
        format!("{name} [{unit}]")
    }
}

/// The axes of a heatmap: as asked, else the first two grid axes of the
/// spec with several values (read from the cheapest table that has them).
fn pick_axes(
    f: &Folder,
    x: &Option<String>,
    y: &Option<String>,
    conds: &[Condition],
) -> anyhow::Result<(String, String)> {
    if let (Some(x), Some(y)) = (x, y) {
        return Ok((x.clone(), y.clone()));
    }
    let (files, cols) = if f.is_basin() { (f.parts.clone(), f.part_columns.clone()) } else { f.table_for(&[])? };
    let axes: Vec<String> = f.axes.iter().filter(|a| cols.contains(a)).cloned().collect();
    // The axes that vary among the selected rows (a controller's own axes
    // in a sweep of several: `k_hip` for the linear spring, not `c`).
    let mut wanted = axes.clone();
    wanted.extend(conds.iter().map(|c| c.column.clone()).filter(|c| cols.contains(c) && !axes.contains(c)));
    let frame = read_frame(&files, &wanted)?;
    // (All rows when the conditions select none or name a column this table
    // lacks: the picture's own selection then says what is wrong.)
    let selected = conds
        .iter()
        .all(|c| cols.contains(&c.column))
        .then(|| heatmap::select(&frame, conds).ok())
        .flatten()
        .filter(|r| !r.is_empty());
    let rows: Vec<usize> = selected.unwrap_or_else(|| (0..frame.rows()).collect());
    let mut varying = heatmap::varying_axes(&frame, &rows, &axes);
    varying.retain(|a| Some(a) != x.as_ref() && Some(a) != y.as_ref());
    let mut pick = varying.into_iter();
    match (x.clone().or_else(|| pick.next()), y.clone().or_else(|| pick.next())) {
        (Some(x), Some(y)) => Ok((x, y)),
        _ => Err(user(format!(
            "the sweep has fewer than two grid axes with several values ({}); give --x and --y",
            if f.axes.is_empty() { "none".to_string() } else { f.axes.join(", ") }
        ))),
    }
}

/// Draws one heatmap of a folder; returns the file and a description.
fn heatmap_picture(f: &Folder, req: &HeatmapRequest) -> anyhow::Result<(PathBuf, String)> {
    // The axes: as asked, else the first two grid axes with several values
    // (read from the cheapest table that has them).
    let (x, y) = pick_axes(f, &req.x, &req.y, &req.conds)?;
    if x == y {
        return Err(user(format!("--x and --y are both `{x}`: a heatmap needs two different columns")));
    }
    let stable_fraction = req.reduce == Some(Reduce::StableFraction);
    if stable_fraction && req.color.is_some() {
        return Err(user("--reduce stable-fraction colours by the `stable` column; leave out --color".to_string()));
    }
    let mut needed: Vec<(&str, &str)> = vec![(x.as_str(), "--x"), (y.as_str(), "--y")];
    if let Some(c) = &req.color {
        needed.push((c.as_str(), "--color"));
    }
    if stable_fraction {
        needed.push(("stable", "--reduce stable-fraction"));
    }
    for c in &req.conds {
        needed.push((c.column.as_str(), "--where"));
    }
    let (files, cols) = f.table_for(&needed)?;
    let use_points = f.points.as_ref().is_some_and(|p| p.0 == files[0]);
    let color = req.color.clone().unwrap_or_else(|| default_color(f, use_points).to_string());
    let mut read: Vec<String> = needed.iter().map(|(n, _)| n.to_string()).collect();
    read.push(color.clone());
    read.extend(["status", "stable", "failure_reason", "hip"].map(String::from));
    read.extend(f.axes.iter().cloned());
    read.retain(|n| cols.contains(n));
    read.sort();
    read.dedup();
    let mut frame = read_frame(&files, &read)?;
    heatmap::add_outcome(&mut frame).map_err(plot_err)?;
    let rows = heatmap::select(&frame, &req.conds).map_err(plot_err)?;
    if rows.is_empty() {
        return Err(user(format!(
            "no rows to plot: --where `{}` matches none of the {} rows of {}",
            where_text(&req.conds),
            frame.rows(),
            files[0].file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
        )));
    }
    let numeric = stable_fraction || frame.column(&color, "--color").map_err(plot_err)?.is_numeric();
    let reduce = req.reduce.unwrap_or(Reduce::default_for(numeric));
    let spec = PivotSpec { x: &x, y: &y, color: &color, reduce, fallback: Some(OUTCOME) };
    let grid = heatmap::pivot(&frame, &rows, &spec).map_err(plot_err)?;
    let mut others: Vec<&str> = f.axes.iter().map(String::as_str).filter(|a| *a != x && *a != y).collect();
    others.push("hip");
    let over = heatmap::reduced_over(&frame, &rows, &others);
    let stem = if stable_fraction { "stable-fraction".to_string() } else { format!("{color}-{}", reduce.name()) };
    let mut stem = format!("{stem}-{x}-{y}");
    if !req.conds.is_empty() {
        stem = format!("{stem}-where-{}", slug(&where_text(&req.conds)));
    }
    let path = match &req.out {
        Some(p) => p.clone(),
        None => plots_dir(&f.dir)?.join(format!("{stem}.png")),
    };
    let desc = color_desc(&color, reduce);
    let mut sub = format!("{} x {}", x, y);
    if !over.is_empty() && grid.max_rows_per_cell > 1 {
        let list: Vec<String> = over.iter().map(|(n, k)| format!("{n} ({k})")).collect();
        let how = match reduce {
            Reduce::StableFraction => "over".to_string(),
            Reduce::Mode => "commonest over".to_string(),
            r => format!("{} over", r.name()),
        };
        sub.push_str(&format!("; {how} {}", list.join(", ")));
    }
    if !req.conds.is_empty() {
        sub.push_str(&format!("; where {}", where_text(&req.conds)));
    }
    sub.push_str(&format!("; {} {}", grid.rows, if use_points { "points" } else { "rows" }));
    let title = format!("{}: {desc}", f.name);
    let scale = Scale::for_values(&color, reduce, grid.values());
    let bar_label = if stable_fraction {
        "stable fraction".to_string()
    } else if heatmap::is_multiplier(&color) {
        "largest nontrivial |λ|".to_string()
    } else {
        color.clone()
    };
    write_png(&path, |file| {
        draw_heatmap(file, &grid, &scale, &title, &sub, &axis_desc(&x), &axis_desc(&y), &bar_label)
    })?;
    Ok((path, format!("{desc} over {x} x {y}")))
}

fn plots_dir(dir: &Path) -> anyhow::Result<PathBuf> {
    let p = dir.join("_plots");
    std::fs::create_dir_all(&p).with_context(|| format!("cannot create `{}`", p.display()))?;
    Ok(p)
}

fn write_png(path: &Path, draw: impl FnOnce(&Path) -> anyhow::Result<()>) -> anyhow::Result<()> {
    write_atomically(path, draw).map_err(|e| anyhow!("writing plot `{}`: {e:#}", path.display()))
}

/// Cell edges of sorted grid values: midpoints between neighbours, the
/// ends half a spacing out (a single value gets a width of 10 % of its
/// size, or 1).
fn edges(v: &[f64]) -> Vec<f64> {
    match v.len() {
        0 => vec![0.0, 1.0],
        1 => {
            let h = if v[0] == 0.0 { 0.5 } else { 0.05 * v[0].abs() };
            vec![v[0] - h, v[0] + h]
        }
        n => {
            let mut e = Vec::with_capacity(n + 1);
            e.push(v[0] - 0.5 * (v[1] - v[0]));
            for w in v.windows(2) {
                e.push(0.5 * (w[0] + w[1]));
            }
            e.push(v[n - 1] + 0.5 * (v[n - 1] - v[n - 2]));
            e
        }
    }
}

fn rgb(c: [u8; 3]) -> RGBColor {
    RGBColor(c[0], c[1], c[2])
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

fn e(err: &dyn std::fmt::Display) -> anyhow::Error {
    anyhow!("{err}")
}

/// Title lines at the top of a picture.
fn header(area: &Area<'_>, title: &str, sub: &str) -> anyhow::Result<()> {
    area.draw(&Text::new(title.to_string(), (16, 10), (FONT_NAME, 20).into_font())).map_err(|x| e(&x))?;
    area.draw(&Text::new(sub.to_string(), (16, 38), (FONT_NAME, 15).into_font().color(&RGBColor(60, 60, 60))))
        .map_err(|x| e(&x))?;
    Ok(())
}

/// The side panel: a colour bar (numeric cells) and the legend of labels
/// with their share.
fn side_panel(
    area: &Area<'_>,
    scale: Option<(&Scale, &str, bool)>,
    labels: &[(String, String)],
    colors: &HashMap<String, [u8; 3]>,
) -> anyhow::Result<()> {
    let mut y0 = 10;
    if let Some((scale, name, capped)) = scale {
        let (lo, hi) = scale.range();
        let (bar, _) = area.split_vertically(330);
        let mut chart = ChartBuilder::on(&bar)
            .caption(name, (FONT_NAME, 15))
            .margin(10)
            .margin_right(150)
            .y_label_area_size(55)
            .build_cartesian_2d(0.0..1.0, lo..hi)
            .map_err(|x| e(&x))?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .disable_y_mesh()
            .disable_x_axis()
            .y_labels(6)
            .y_label_formatter(&|v| {
                if capped && (*v - hi).abs() < 1e-9 * hi.abs().max(1.0) { format!("≥{}", tick(*v)) } else { tick(*v) }
            })
            .label_style((FONT_NAME, 13))
            .draw()
            .map_err(|x| e(&x))?;
        let n = 120;
        chart
            .draw_series((0..n).map(|k| {
                let a = lo + (hi - lo) * k as f64 / n as f64;
                let b = lo + (hi - lo) * (k + 1) as f64 / n as f64;
                Rectangle::new([(0.0, a), (1.0, b)], rgb(scale.rgb(0.5 * (a + b))).filled())
            }))
            .map_err(|x| e(&x))?;
        y0 = 345;
    }
    for (k, (label, text)) in labels.iter().enumerate() {
        let y = y0 + 24 * k as i32;
        if let Some(c) = colors.get(label) {
            area.draw(&Rectangle::new([(12, y), (28, y + 16)], rgb(*c).filled())).map_err(|x| e(&x))?;
            area.draw(&Rectangle::new([(12, y), (28, y + 16)], BLACK.mix(0.5))).map_err(|x| e(&x))?;
            area.draw(&Text::new(text.clone(), (36, y), (FONT_NAME, 14).into_font())).map_err(|x| e(&x))?;
        } else {
            area.draw(&Text::new(text.clone(), (12, y), (FONT_NAME, 14).into_font())).map_err(|x| e(&x))?;
        }
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn draw_heatmap(
    file: &Path,
    grid: &Grid,
    scale: &Scale,
    title: &str,
    sub: &str,
    x_desc: &str,
    y_desc: &str,
    bar_label: &str,
) -> anyhow::Result<()> {
    let root = BitMapBackend::new(file, (1150, 760)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let (top, body) = root.split_vertically(64);
    header(&top, title, sub)?;
    let (left, right) = body.split_horizontally(790);
    let (xe, ye) = (edges(&grid.xs), edges(&grid.ys));
    let mut chart = ChartBuilder::on(&left)
        .margin(14)
        .x_label_area_size(50)
        .y_label_area_size(70)
        .build_cartesian_2d(xe[0]..xe[xe.len() - 1], ye[0]..ye[ye.len() - 1])
        .map_err(|x| e(&x))?;
    let xs = grid.xs.clone();
    let ys = grid.ys.clone();
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .x_labels(grid.xs.len().clamp(2, 12))
        .y_labels(grid.ys.len().clamp(2, 12))
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&|v| tick(*v))
        .label_style((FONT_NAME, 14))
        .axis_desc_style((FONT_NAME, 16))
        .draw()
        .map_err(|x| e(&x))?;
    let labels: Vec<(String, usize)> = grid.labels();
    let names: Vec<String> = labels.iter().map(|l| l.0.clone()).collect();
    let colors = label_colors(&names);
    let mut rects = Vec::new();
    for (j, _) in ys.iter().enumerate() {
        for (i, _) in xs.iter().enumerate() {
            let c = match grid.cell(i, j) {
                Cell::Empty => continue,
                Cell::Value(v) => scale.rgb(*v),
                Cell::Label(l) => colors.get(l).copied().unwrap_or([200, 200, 200]),
            };
            rects.push(Rectangle::new([(xe[i], ye[j]), (xe[i + 1], ye[j + 1])], rgb(c).filled()));
        }
    }
    chart.draw_series(rects).map_err(|x| e(&x))?;
    // Thin white lines between cells, so neighbours of one colour stay apart.
    if xs.len() <= 80 && ys.len() <= 80 {
        let (x0, x1, y0, y1) = (xe[0], xe[xe.len() - 1], ye[0], ye[ye.len() - 1]);
        let lines = xe
            .iter()
            .map(|&x| PathElement::new([(x, y0), (x, y1)], WHITE.stroke_width(1)))
            .chain(ye.iter().map(|&y| PathElement::new([(x0, y), (x1, y)], WHITE.stroke_width(1))));
        chart.draw_series(lines).map_err(|x| e(&x))?;
    }
    let n_cells = grid.cells.iter().filter(|c| !matches!(c, Cell::Empty)).count().max(1);
    let mut legend: Vec<(String, String)> = Vec::new();
    if grid.numeric && !labels.is_empty() {
        legend.push((String::new(), "no value (no gait), commonest reason:".into()));
    }
    legend.extend(labels.iter().map(|(l, n)| {
        (
            l.clone(),
            format!("{l}: {n} cell{} ({:.0} %)", if *n == 1 { "" } else { "s" }, 100.0 * *n as f64 / n_cells as f64),
        )
    }));
    let empty = grid.cells.iter().filter(|c| matches!(c, Cell::Empty)).count();
    if empty > 0 {
        legend.push(("".into(), format!("white: no point ({empty} cells)")));
    }
    let capped = matches!(scale, Scale::Diverging { .. }) && grid.values().any(|v| v > scale.range().1);
    let bar = grid.numeric.then_some((scale, bar_label, capped));
    side_panel(&right, bar, &legend, &colors)?;
    root.present().map_err(|x| e(&x))?;
    Ok(())
}

// ----------------------------------------------------------------- basins

fn basins(
    f: &Folder,
    color: Option<&str>,
    conds: &[Condition],
    out: Option<&Path>,
    limit: usize,
) -> anyhow::Result<Vec<(PathBuf, String)>> {
    let mut needed: Vec<(&str, &str)> = heatmap::BASIN_COLUMNS.iter().map(|c| (*c, "a basin map")).collect();
    if let Some(c) = color {
        needed.push((c, "--color"));
    }
    for c in conds {
        needed.push((c.column.as_str(), "--where"));
    }
    // Basin cells are in the parts only.
    let has = |n: &str| f.part_columns.iter().any(|c| c == n);
    if let Some((name, role)) = needed.iter().find(|(n, _)| !has(n)) {
        return Err(user(format!("unknown column `{name}` for {role}; available: {}", f.part_columns.join(", "))));
    }
    let mut read: Vec<String> = needed.iter().map(|(n, _)| n.to_string()).collect();
    read.extend(["gait_y", "hip", "speed"].map(String::from));
    read.extend(f.axes.iter().cloned());
    read.retain(|n| has(n));
    read.sort();
    read.dedup();
    let frame = read_frame(&f.parts, &read)?;
    let rows = heatmap::select(&frame, conds).map_err(plot_err)?;
    if rows.is_empty() {
        return Err(user(format!(
            "no rows to plot: --where `{}` matches none of the {} basin cells",
            where_text(conds),
            frame.rows()
        )));
    }
    let maps = heatmap::basin_maps(&frame, &rows, color).map_err(plot_err)?;
    if maps.len() > limit && limit == MAX_PICTURES {
        return Err(user(format!(
            "{} parameter points selected: more than {MAX_PICTURES} pictures; pick points with --where \
             (e.g. 'point_id = {}')",
            maps.len(),
            maps[0].point_id
        )));
    }
    if maps.len() > limit {
        eprintln!(
            "note: drew the basin maps of the first {limit} of {} parameter points; \
             `fmch plot {} --where 'point_id = ID'` draws any other",
            maps.len(),
            f.dir.display()
        );
    }
    let numeric = color.is_some_and(|c| c != "label");
    let mut written = Vec::new();
    for m in maps.iter().take(limit) {
        let mut params: Vec<String> = Vec::new();
        if let Some(h) = frame.get("hip").and_then(|c| c.label(m.first_row)) {
            params.push(format!("hip {h}"));
        }
        let mut names: Vec<&str> = f.axes.iter().map(String::as_str).collect();
        if !names.contains(&"speed") {
            names.push("speed");
        }
        for a in names {
            if let Some(v) = frame.get(a).and_then(|c| c.num(m.first_row)) {
                params.push(format!("{a} = {}", tick(v)));
            }
        }
        let color_name = color.unwrap_or("label");
        let path = match out {
            Some(p) if maps.len() == 1 => p.to_path_buf(),
            Some(p) => {
                let stem = p.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
                p.with_file_name(format!("{stem}-point{}.png", m.point_id))
            }
            None => plots_dir(&f.dir)?.join(format!("basin-{color_name}-point{}.png", m.point_id)),
        };
        let title = format!("{}: basin of attraction of point {} ({})", f.name, m.point_id, color_name);
        let sub = params.join(", ");
        let scale = Scale::for_values(
            color_name,
            Reduce::Min,
            m.cells.iter().filter_map(|c| match c.cell {
                Cell::Value(v) => Some(v),
                _ => None,
            }),
        );
        write_png(&path, |file| draw_basin(file, m, numeric.then_some(&scale), color_name, &title, &sub))?;
        written.push((path, format!("basin map of point {} by {color_name}", m.point_id)));
    }
    Ok(written)
}

/// A heatmap of a basin folder over two parameter axes: per point the
/// area share of `converged` of its map.
fn basin_fraction_picture(
    f: &Folder,
    x: Option<String>,
    y: Option<String>,
    reduce: Option<Reduce>,
    conds: &[Condition],
    out: Option<PathBuf>,
) -> anyhow::Result<(PathBuf, String)> {
    let (x, y) = pick_axes(f, &x, &y, &[])?;
    if x == y {
        return Err(user(format!("--x and --y are both `{x}`: a heatmap needs two different columns")));
    }
    let mut needed: Vec<(&str, &str)> = heatmap::BASIN_COLUMNS.iter().map(|c| (*c, "a basin map")).collect();
    needed.extend([(x.as_str(), "--x"), (y.as_str(), "--y")]);
    needed.extend(conds.iter().map(|c| (c.column.as_str(), "--where")));
    let has = |n: &str| f.part_columns.iter().any(|c| c == n);
    if let Some((name, role)) = needed.iter().find(|(n, _)| !has(n)) {
        return Err(user(format!("unknown column `{name}` for {role}; available: {}", f.part_columns.join(", "))));
    }
    let mut read: Vec<String> = needed.iter().map(|(n, _)| n.to_string()).collect();
    read.push("hip".into());
    read.extend(f.axes.iter().cloned());
    read.retain(|n| has(n));
    read.sort();
    read.dedup();
    let frame = read_frame(&f.parts, &read)?;
    let rows = heatmap::select(&frame, conds).map_err(plot_err)?;
    if rows.is_empty() {
        return Err(user(format!(
            "no rows to plot: --where `{}` matches none of the {} basin cells",
            where_text(conds),
            frame.rows()
        )));
    }
    let maps = heatmap::basin_maps(&frame, &rows, None).map_err(plot_err)?;
    let mut axes: Vec<String> = f.axes.iter().filter(|a| has(a)).cloned().collect();
    for a in [&x, &y] {
        if !axes.contains(a) {
            axes.push(a.clone());
        }
    }
    let per_point = heatmap::basin_fraction_frame(&frame, &maps, &axes, "converged").map_err(plot_err)?;
    let reduce = reduce.unwrap_or(Reduce::Min);
    let color = heatmap::BASIN_FRACTION;
    let spec = PivotSpec { x: &x, y: &y, color, reduce, fallback: None };
    let all: Vec<usize> = (0..per_point.rows()).collect();
    let grid = heatmap::pivot(&per_point, &all, &spec).map_err(plot_err)?;
    let others: Vec<&str> = axes.iter().map(String::as_str).filter(|a| *a != x && *a != y).collect();
    let over = heatmap::reduced_over(&per_point, &all, &others);
    let mut sub = format!("{x} x {y}");
    if !over.is_empty() && grid.max_rows_per_cell > 1 {
        let list: Vec<String> = over.iter().map(|(n, k)| format!("{n} ({k})")).collect();
        sub.push_str(&format!("; {} over {}", reduce.name(), list.join(", ")));
    }
    if !conds.is_empty() {
        sub.push_str(&format!("; where {}", where_text(conds)));
    }
    sub.push_str(&format!("; {} parameter points", maps.len()));
    let mut stem = format!("{color}-{}-{x}-{y}", reduce.name());
    if !conds.is_empty() {
        stem = format!("{stem}-where-{}", slug(&where_text(conds)));
    }
    let path = match out {
        Some(p) => p,
        None => plots_dir(&f.dir)?.join(format!("{stem}.png")),
    };
    let title = format!("{}: basin fraction (area share of `converged`)", f.name);
    let scale = Scale::for_values(color, reduce, grid.values());
    write_png(&path, |file| {
        draw_heatmap(file, &grid, &scale, &title, &sub, &axis_desc(&x), &axis_desc(&y), "basin fraction")
    })?;
    Ok((path, format!("basin fraction over {x} x {y}")))
}

fn draw_basin(
    file: &Path,
    m: &BasinMap,
    scale: Option<&Scale>,
    color_name: &str,
    title: &str,
    sub: &str,
) -> anyhow::Result<()> {
    let root = BitMapBackend::new(file, (1150, 760)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let (top, body) = root.split_vertically(64);
    header(&top, title, sub)?;
    let (left, right) = body.split_horizontally(790);
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for c in &m.cells {
        x0 = x0.min(c.x - 0.5 * c.dx);
        x1 = x1.max(c.x + 0.5 * c.dx);
        y0 = y0.min(c.y - 0.5 * c.dy);
        y1 = y1.max(c.y + 0.5 * c.dy);
    }
    if let Some((gx, gy)) = m.gait {
        (x0, x1, y0, y1) = (x0.min(gx), x1.max(gx), y0.min(gy), y1.max(gy));
    }
    if x1.partial_cmp(&x0) != Some(std::cmp::Ordering::Greater) {
        (x0, x1) = (x0 - 0.5, x0 + 0.5);
    }
    if y1.partial_cmp(&y0) != Some(std::cmp::Ordering::Greater) {
        (y0, y1) = (y0 - 0.5, y0 + 0.5);
    }
    let mut chart = ChartBuilder::on(&left)
        .margin(14)
        .x_label_area_size(50)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|x| e(&x))?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(section_desc(&m.x_name))
        .y_desc(section_desc(&m.y_name))
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&|v| tick(*v))
        .label_style((FONT_NAME, 14))
        .axis_desc_style((FONT_NAME, 16))
        .draw()
        .map_err(|x| e(&x))?;
    let labels = m.labels();
    let names: Vec<String> = labels.iter().map(|l| l.0.clone()).collect();
    let colors = label_colors(&names);
    let mut area: HashMap<&str, f64> = HashMap::new();
    let mut total = 0.0;
    let rects: Vec<_> = m
        .cells
        .iter()
        .map(|c| {
            let col = match (&c.cell, scale) {
                (Cell::Value(v), Some(s)) => s.rgb(*v),
                (Cell::Label(l), _) => {
                    *area.entry(l.as_str()).or_default() += c.dx * c.dy;
                    colors.get(l).copied().unwrap_or([200, 200, 200])
                }
                _ => [200, 200, 200],
            };
            total += c.dx * c.dy;
            Rectangle::new(
                [(c.x - 0.5 * c.dx, c.y - 0.5 * c.dy), (c.x + 0.5 * c.dx, c.y + 0.5 * c.dy)],
                rgb(col).filled(),
            )
        })
        .collect();
    chart.draw_series(rects).map_err(|x| e(&x))?;
    if let Some((gx, gy)) = m.gait {
        chart.draw_series(std::iter::once(Cross::new((gx, gy), 10, BLACK.stroke_width(3)))).map_err(|x| e(&x))?;
    }
    let total = if total > 0.0 { total } else { 1.0 };
    let mut legend: Vec<(String, String)> = labels
        .iter()
        .map(|(l, n)| {
            let a = area.get(l.as_str()).copied().unwrap_or(0.0);
            (l.clone(), format!("{l}: {:.1} % ({n} cell{})", 100.0 * a / total, if *n == 1 { "" } else { "s" }))
        })
        .collect();
    if m.gait.is_some() {
        legend.push(("".into(), "black cross: the gait".into()));
    }
    let bar = scale.map(|s| (s, color_name, false));
    side_panel(&right, bar, &legend, &colors)?;
    root.present().map_err(|x| e(&x))?;
    Ok(())
}

fn section_desc(name: &str) -> String {
    match name {
        "y_h" => "y_h, hip height [m]".into(),
        "vx" => "x', forward speed [m/s]".into(),
        "vy" => "y', vertical speed [m/s]".into(),
        "phi" => "phi, trunk angle [rad]".into(),
        "dphi" => "phi', trunk rate [rad/s]".into(),
        other => other.into(),
    }
}

// ----------------------------------------------------------------- continuation

fn continuation(path: &Path, args: &PlotArgs, conds: &[Condition]) -> anyhow::Result<(PathBuf, String)> {
    let cols = parquet_columns(path)?;
    let x = args.x.clone().unwrap_or_else(|| "value".into());
    let y = args.y.clone().unwrap_or_else(|| "max_nontrivial".into());
    if args.color.is_some() || args.reduce.is_some() {
        return Err(user("--color and --reduce apply to sweep folders, not to a continuation table".to_string()));
    }
    let mut needed: Vec<(&str, &str)> = vec![(x.as_str(), "--x"), (y.as_str(), "--y")];
    for c in conds {
        needed.push((c.column.as_str(), "--where"));
    }
    if let Some((n, role)) = needed.iter().find(|(n, _)| !cols.iter().any(|c| c == n)) {
        return Err(user(format!("unknown column `{n}` for {role}; available: {}", cols.join(", "))));
    }
    let mut read: Vec<String> = needed.iter().map(|(n, _)| n.to_string()).collect();
    read.extend(["stable", "branch", "parameter"].map(String::from));
    read.sort();
    read.dedup();
    let frame = read_frame(&[path.to_path_buf()], &read)?;
    let rows = heatmap::select(&frame, conds).map_err(plot_err)?;
    if rows.is_empty() {
        return Err(user(if conds.is_empty() {
            format!("`{}` has no rows: nothing to plot", path.display())
        } else {
            format!("no rows to plot: --where `{}` matches none of the {} rows", where_text(conds), frame.rows())
        }));
    }
    let curves = heatmap::continuation_curves(&frame, &rows, &x, &y).map_err(plot_err)?;
    let parameter = frame.get("parameter").and_then(|c| c.label(rows[0])).unwrap_or_else(|| "value".into());
    let out = match &args.out {
        Some(p) => p.clone(),
        None => {
            let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
            path.with_file_name(format!("{stem}-{y}.png"))
        }
    };
    let x_desc = if x == "value" { axis_desc(&parameter) } else { x.clone() };
    let multiplier = heatmap::is_multiplier(&y);
    let title = format!(
        "{}: {y} along the continuation in {parameter}",
        path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
    );
    let n: usize = curves.iter().map(|c| c.points.len()).sum();
    let sub = format!("{n} points on {} branch(es); blue: stable gait, red: unstable", curves.len());
    write_png(&out, |file| draw_curves(file, &curves, &title, &sub, &x_desc, &y, multiplier))?;
    Ok((out, format!("{y} against {x}, {} branches", curves.len())))
}

fn draw_curves(
    file: &Path,
    curves: &[heatmap::Curve],
    title: &str,
    sub: &str,
    x_desc: &str,
    y_desc: &str,
    multiplier: bool,
) -> anyhow::Result<()> {
    let root = BitMapBackend::new(file, (1000, 640)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let (top, body) = root.split_vertically(64);
    header(&top, title, sub)?;
    let pts = curves.iter().flat_map(|c| c.points.iter());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for &(a, b, _) in pts {
        x0 = x0.min(a);
        x1 = x1.max(a);
        y0 = y0.min(b);
        y1 = y1.max(b);
    }
    if multiplier {
        y0 = y0.min(0.9);
        y1 = y1.clamp(1.1, 3.0);
    }
    let pad = |lo: f64, hi: f64| {
        let w = if hi > lo { 0.05 * (hi - lo) } else { 0.05 * lo.abs().max(1.0) };
        (lo - w, hi + w)
    };
    let (x0, x1) = pad(x0, x1);
    let (y0, y1) = pad(y0, y1);
    let mut chart = ChartBuilder::on(&body)
        .margin(14)
        .x_label_area_size(50)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|x| e(&x))?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(if multiplier { format!("{y_desc} (largest nontrivial |λ|)") } else { y_desc.to_string() })
        .light_line_style(RGBColor(242, 242, 242))
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&|v| tick(*v))
        .label_style((FONT_NAME, 14))
        .axis_desc_style((FONT_NAME, 16))
        .draw()
        .map_err(|x| e(&x))?;
    let stable = RGBColor(31, 119, 180);
    let unstable = RGBColor(214, 39, 40);
    if multiplier {
        chart
            .draw_series(LineSeries::new([(x0, 1.0), (x1, 1.0)], BLACK.mix(0.5)))
            .map_err(|x| e(&x))?
            .label("|λ| = 1")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLACK.mix(0.5)));
    }
    let mut first = [true, true];
    for c in curves {
        for w in c.points.windows(2) {
            let s = w[0].2 && w[1].2;
            let color = if s { stable } else { unstable };
            let style = color.stroke_width(if s { 3 } else { 2 });
            let series = chart
                .draw_series(std::iter::once(PathElement::new([(w[0].0, w[0].1), (w[1].0, w[1].1)], style)))
                .map_err(|x| e(&x))?;
            let k = usize::from(!s);
            if first[k] {
                first[k] = false;
                series
                    .label(if s { "stable" } else { "unstable" })
                    .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], style));
            }
        }
        chart
            .draw_series(
                c.points
                    .iter()
                    .map(|&(a, b, s)| Circle::new((a, b), 3, if s { stable.filled() } else { unstable.filled() })),
            )
            .map_err(|x| e(&x))?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.5))
        .label_font((FONT_NAME, 14))
        .draw()
        .map_err(|x| e(&x))?;
    root.present().map_err(|x| e(&x))?;
    Ok(())
}

// ----------------------------------------------------------------- defaults

/// Writes the default plots of a finished sweep into `<dir>/_plots/` and
/// returns the files with what they show. Fixed-points: the best gait's
/// largest nontrivial multiplier (min over the other axes), the stable
/// fraction and the outcome (commonest over the other axes), each over
/// the first two grid axes with several values, per hip controller.
/// Survival: steps survived (min) and the outcome. Basin: the maps of the
/// first 16 points and, with two parameter axes, the basin fraction over
/// them.
pub fn default_plots(dir: &Path) -> anyhow::Result<Vec<(PathBuf, String)>> {
    register_font()?;
    let f = Folder::open(dir)?;
    if f.is_basin() {
        let mut written = basins(&f, None, &[], None, DEFAULT_BASIN_MAPS)?;
        // With two parameter axes, also the basin fraction over them.
        if pick_axes(&f, &None, &None, &[]).is_ok() {
            written.push(basin_fraction_picture(&f, None, None, None, &[], None)?);
        }
        return Ok(written);
    }
    // One set of pictures per hip controller when the sweep has several.
    let hips: Vec<String> = {
        let (files, cols) = f.table_for(&[])?;
        let hip = vec!["hip".to_string()];
        let frame = if cols.contains(&hip[0]) { read_frame(&files, &hip)? } else { Frame::new() };
        let mut v: Vec<String> = (0..frame.rows()).filter_map(|r| frame.get("hip").and_then(|c| c.label(r))).collect();
        v.sort();
        v.dedup();
        if v.len() > 1 { v } else { vec![String::new()] }
    };
    let fixed_points = f.analysis.as_deref() == Some("fixed-points") || f.points.is_some();
    let kinds: Vec<(Option<&str>, Option<Reduce>)> = if fixed_points {
        vec![(None, None), (None, Some(Reduce::StableFraction)), (Some(OUTCOME), None)]
    } else {
        vec![(None, None), (Some(OUTCOME), None)]
    };
    let mut written = Vec::new();
    for hip in &hips {
        let conds = if !hip.is_empty() {
            vec![Condition { column: "hip".into(), op: heatmap::Op::Eq, value: heatmap::Literal::Text(hip.clone()) }]
        } else {
            Vec::new()
        };
        for (color, reduce) in &kinds {
            let req = HeatmapRequest {
                x: None,
                y: None,
                color: color.map(str::to_string),
                reduce: *reduce,
                conds: conds.clone(),
                out: None,
            };
            written.push(heatmap_picture(&f, &req)?);
        }
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edges_are_midpoints_and_half_spacings() {
        assert_eq!(edges(&[1.0, 2.0, 4.0]), vec![0.5, 1.5, 3.0, 5.0]);
        assert_eq!(edges(&[2.0]), vec![1.9, 2.1]);
        assert_eq!(edges(&[0.0]), vec![-0.5, 0.5]);
    }

    #[test]
    fn slugs_are_file_name_safe() {
        assert_eq!(slug("psi0 = 0 and speed <= 1"), "psi0_0_and_speed_1");
        assert_eq!(slug("hip = 'fmch'"), "hip_fmch");
    }
}
