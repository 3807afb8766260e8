//! Basins of attraction and robustness: the maps around a gait, their
//! fractions, entropies and refinement, and the per-point summary file
//! `_basins.parquet`.
//!
//! ## The map (analysis `basin`)
//!
//! At each parameter point the gait search (the same as `fixed-points`)
//! finds the point's gaits; the spec's `gait` picks one (`"best"`: stable
//! first, then the smallest largest nontrivial multiplier; or an index in
//! the order found). Initial section states are the gait's, with offsets:
//!
//! * **grid**: two section coordinates `x`, `y`, each `num` values from
//!   `from` to `to` (offsets from the gait's value). Each value is the
//!   centre of a cell of width `w = (to - from) / (num - 1)`, so the map
//!   covers `[from - w/2, to + w/2]`. With `refine = R`, a cell whose
//!   8 neighbours (at its own level) do not all carry its label is split
//!   into 2 x 2 cells, up to R times: boundaries come out at the resolution
//!   of a `num 2^R` grid for a fraction of its cost.
//! * **sample**: `n` seeded states, uniform in a box of offsets or Gaussian
//!   with a standard deviation per coordinate, over any subset of the five.
//!
//! Each start is iterated with [`fmch_poincare::basin::settle`] and labelled
//! `converged` (with the speed it settles at), `walking` or the failure.
//!
//! ## Fractions and entropy
//!
//! The fraction of label `L` is `S = sum of the weights of its cells`
//! (weights are cell areas relative to the map's, or `1/n` for samples),
//! with standard error `sqrt(S (1 - S) / n)` and the Wilson score 95%
//! interval. `n` is the number of samples, or the number of cells of the
//! *base* grid for a grid map: a grid is not a random sample, and with
//! refinement the finer cells only move boundaries, so the base count is
//! the conservative one. Fractions lie in [0, 1] and sum to 1.
//!
//! The basin entropy `S_b` and boundary basin entropy `S_bb` (Daza, Wagemakers,
//! Georgeot, Guery-Odelin and Sanjuan, Sci. Rep. 6, 31416, 2016) are
//! computed on the finest grid, a refined map being painted at its finest
//! level (a cell that was not split is taken as uniform): the map is
//! covered by boxes of `entropy_box x entropy_box` *base* cells (the same
//! boxes with or without refinement, so the numbers compare; a remainder
//! at the high ends is left out), `S_i = -sum_j p_ij ln p_ij` over the
//! labels of the finest cells of box `i` (natural logarithm), `S_b` the
//! mean over all boxes and `S_bb` the mean over the boxes with more than
//! one label (null when there are none).

use crate::analysis::write_prefix;
use crate::error::SweepError;
use crate::output::{self, Manifest, column};
use crate::plan::Plan;
use crate::rows::Row as _;
use crate::sample::SplitMix64;
use crate::table::{self, TableBuilder};
use arrow_array::{Array, Float64Array, Int64Array, RecordBatch, StringArray};
use fmch_model::{FailureReason, Model, SectionState, SimOptions};
use fmch_poincare::basin::{
    Critical, CriticalOptions, SettleOptions, Settled, Settling, critical_perturbation, settle,
};
use parquet::file::metadata::KeyValue;
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::path::Path;

/// The file name of the per-point summary.
pub const BASINS_FILE: &str = "_basins.parquet";

/// The section coordinates a map can vary, in [`SectionState`] order.
pub const COORDS: [&str; 5] = SectionState::NAMES;

/// The index of a section coordinate (`y_h`, `vx`, `vy`, `phi`, `dphi`;
/// `phi'` is accepted for `dphi`).
pub fn coord_index(name: &str) -> Option<usize> {
    let name = if name == "phi'" { "dphi" } else { name };
    COORDS.iter().position(|c| *c == name)
}

/// The unit of a section coordinate.
pub fn coord_unit(k: usize) -> &'static str {
    ["m", "m/s", "m/s", "rad", "rad/s"][k]
}

/// One axis of a grid map: `num` offsets from `from` to `to` of the gait's
/// coordinate `coord`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridAxis {
    /// Index in [`COORDS`].
    pub coord: usize,
    /// First offset (cell centre), in the coordinate's unit.
    pub from: f64,
    /// Last offset (cell centre), > `from`.
    pub to: f64,
    /// Cells of the base grid, >= 2.
    pub num: usize,
}

impl GridAxis {
    /// Width of a base cell.
    pub fn width(&self) -> f64 {
        (self.to - self.from) / (self.num - 1) as f64
    }
    /// Width of a cell of `level`.
    pub fn width_at(&self, level: u32) -> f64 {
        self.width() / f64::from(1u32 << level)
    }
    /// Offset of the centre of cell `i` of `level` (`num 2^level` cells).
    pub fn centre(&self, level: u32, i: u64) -> f64 {
        if level == 0 {
            return self.from + i as f64 * self.width();
        }
        self.from - 0.5 * self.width() + (i as f64 + 0.5) * self.width_at(level)
    }
}

/// How a sample map draws its states.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SampleKind {
    /// Uniform in a box of offsets `[lo, hi]` per coordinate.
    Uniform,
    /// Gaussian, mean 0 and standard deviation `sigma` per coordinate.
    Gaussian,
}

impl SampleKind {
    /// Name in specs.
    pub fn name(self) -> &'static str {
        match self {
            SampleKind::Uniform => "uniform",
            SampleKind::Gaussian => "gaussian",
        }
    }
}

/// A seeded sample of offsets.
#[derive(Debug, Clone, PartialEq)]
pub struct BasinSample {
    /// The distribution.
    pub kind: SampleKind,
    /// Samples, >= 1.
    pub n: usize,
    /// Seed of the generator (SplitMix64).
    pub seed: u64,
    /// Per coordinate (index in [`COORDS`], in that order): `(lo, hi)` for
    /// uniform, `(sigma, 0)` for Gaussian.
    pub dims: Vec<(usize, f64, f64)>,
}

impl BasinSample {
    /// Offset `i` (all five coordinates; zero where not sampled). Each
    /// sample has its own generator (seeded by `seed` and `i`), so a sample
    /// does not depend on which others are computed.
    pub fn offset(&self, i: u64) -> [f64; 5] {
        let mut rng = SplitMix64::new(self.seed ^ i.wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let mut off = [0.0; 5];
        for &(k, a, b) in &self.dims {
            off[k] = match self.kind {
                SampleKind::Uniform => a + rng.next_f64() * (b - a),
                SampleKind::Gaussian => {
                    // Box-Muller with u1 in (0, 1].
                    let u1 = 1.0 - rng.next_f64();
                    let u2 = rng.next_f64();
                    a * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
                }
            };
        }
        off
    }
}

/// The initial states of a map.
#[derive(Debug, Clone, PartialEq)]
pub enum BasinMap {
    /// A grid over two coordinates.
    Grid {
        /// First coordinate (columns).
        x: GridAxis,
        /// Second coordinate (rows).
        y: GridAxis,
        /// Refinement levels, in [0, 6].
        refine: u32,
        /// Box side for the basin entropy, in cells, >= 2.
        entropy_box: usize,
    },
    /// A seeded sample.
    Sample(BasinSample),
}

impl BasinMap {
    /// Cells of a uniform grid at the finest resolution (grid), or the
    /// samples.
    pub fn uniform_cells(&self) -> u64 {
        match self {
            BasinMap::Grid { x, y, refine, .. } => ((x.num as u64) << refine) * ((y.num as u64) << refine),
            BasinMap::Sample(s) => s.n as u64,
        }
    }
    /// The `n` of the standard errors: base cells or samples.
    pub fn n_eff(&self) -> u64 {
        match self {
            BasinMap::Grid { x, y, .. } => (x.num * y.num) as u64,
            BasinMap::Sample(s) => s.n as u64,
        }
    }
    /// The lowest hip height offset any start can have (grid and uniform;
    /// `None` for a Gaussian sample or a map that does not vary `y_h`).
    pub fn lowest_y_h_offset(&self) -> Option<f64> {
        match self {
            BasinMap::Grid { x, y, .. } => [x, y].iter().find(|a| a.coord == 0).map(|a| a.from - 0.5 * a.width()),
            BasinMap::Sample(s) if s.kind == SampleKind::Uniform => s.dims.iter().find(|d| d.0 == 0).map(|d| d.1),
            BasinMap::Sample(_) => None,
        }
    }
}

/// Which of a point's gaits the map is drawn around.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GaitChoice {
    /// Stable first, then the smallest largest nontrivial multiplier.
    Best,
    /// The gait with this index in the order found (the `gait` column of a
    /// `fixed-points` table with `branches = "all"`).
    Index(usize),
}

/// The robustness analysis: critical perturbations along named directions.
#[derive(Debug, Clone, PartialEq)]
pub struct Robustness {
    /// Scan, bisection and the walk after the perturbation.
    pub critical: CriticalOptions,
    /// `(name, direction, largest magnitude)`, names from
    /// [`fmch_poincare::basin::NAMED_DIRECTIONS`].
    pub directions: Vec<(&'static str, [f64; 5], f64)>,
    /// The spec's own directions (`[[robustness.custom]]`).
    pub custom: Vec<CustomDirection>,
}

/// A direction in scaled section coordinates
/// `(y_h / l0, vx / sqrt(g l0), vy / sqrt(g l0), phi, dphi / sqrt(g / l0))`:
/// a perturbation of size `s` (dimensionless) moves the gait's state by
/// `s * scale_i * v_i` in SI units, `v` of unit Euclidean length.
#[derive(Debug, Clone, PartialEq)]
pub struct CustomDirection {
    /// Column name suffix: `crit_custom_<name>`.
    pub name: String,
    /// The direction in scaled coordinates, unit length.
    pub vector: [f64; 5],
    /// Largest size tried (scaled units).
    pub max: f64,
}

/// The SI scale of each scaled section coordinate (see
/// [`CustomDirection`]): `[l0, sqrt(g l0), sqrt(g l0), 1, sqrt(g / l0)]`.
pub fn section_scales(l0: f64, g: f64) -> [f64; 5] {
    let v = (g * l0).sqrt();
    [l0, v, v, 1.0, (g / l0).sqrt()]
}

/// The critical perturbations of gait `z`, in the order of
/// `r.directions` and then `r.custom` (custom directions scaled with the
/// point's `l0` and `g`). The directions run in parallel.
pub fn robustness(model: &Model, sim: &SimOptions, z: &SectionState, r: &Robustness, l0: f64, g: f64) -> Vec<Critical> {
    let scale = section_scales(l0, g);
    let mut all: Vec<([f64; 5], f64)> = r.directions.iter().map(|(_, d, max)| (*d, *max)).collect();
    all.extend(r.custom.iter().map(|c| (std::array::from_fn(|i| c.vector[i] * scale[i]), c.max)));
    // A task per direction: the bisections differ in cost.
    all.par_iter().with_max_len(1).map(|(d, max)| critical_perturbation(model, sim, z, d, *max, &r.critical)).collect()
}

/// The analysis options of a basin spec.
#[derive(Debug, Clone, PartialEq)]
pub struct BasinSpec {
    /// The gait the map is drawn around.
    pub gait: GaitChoice,
    /// The initial states.
    pub map: BasinMap,
    /// Steps and convergence tolerance of each trajectory.
    pub settle: SettleOptions,
}

/// One cell (or sample) of a map and where its trajectory went.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cell {
    /// Refinement level (0: base grid; 0 for samples).
    pub level: u32,
    /// Column at its level (grid).
    pub ix: u64,
    /// Row at its level (grid).
    pub iy: u64,
    /// Sample index (sample maps).
    pub sample: Option<u64>,
    /// The initial state.
    pub start: SectionState,
    /// The cell's share of the map (area, or `1/n`).
    pub weight: f64,
    /// Where it went.
    pub settling: Settling,
}

/// A computed map: its cells (the leaves of the refinement), in row-major
/// order of their lower-left corner at the finest level, and the work.
#[derive(Debug, Clone, PartialEq)]
pub struct MapRun {
    /// The cells.
    pub cells: Vec<Cell>,
    /// Trajectories computed (refined cells count with their parents).
    pub evaluated: u64,
}

/// A label as a small integer (for painting and entropy): converged 0,
/// walking 1, failures from 2 in [`FailureReason::ALL`] order.
pub fn label_id(s: Settled) -> u16 {
    match s {
        Settled::Converged => 0,
        Settled::Walking => 1,
        Settled::Failed(r) => 2 + FailureReason::ALL.iter().position(|x| *x == r).unwrap_or(0) as u16,
    }
}

/// The label id of a label name (the inverse of [`label_id`] on names).
pub fn label_id_of_name(name: &str) -> u16 {
    match name {
        "converged" => 0,
        "walking" => 1,
        other => {
            2 + FailureReason::ALL.iter().position(|r| r.name() == other).unwrap_or(FailureReason::ALL.len()) as u16
        }
    }
}

/// Computes the map around gait `z` (cells in parallel; the result does
/// not depend on the thread count). Each cell is its own rayon task: a cell
/// costs from one failing step to `steps` steps (20 us each), and the
/// expensive ones cluster around the gait, so rayon's default split into
/// a few contiguous ranges left one of two threads idle for a third of the
/// map (2-thread speedup 1.6 on the Table II 100 x 100 map; 1.8-2.0 with a
/// task per cell, whose overhead is about 0.1 us).
pub fn run_map(model: &Model, sim: &SimOptions, z: &SectionState, spec: &BasinSpec) -> MapRun {
    let opts = &spec.settle;
    match &spec.map {
        BasinMap::Sample(s) => {
            let w = 1.0 / s.n as f64;
            let cells: Vec<Cell> = (0..s.n)
                .into_par_iter()
                .with_max_len(1) // one task per cell: see `run_map`
                .map(|i| {
                    let i = i as u64;
                    let off = s.offset(i);
                    let mut a = z.to_array();
                    for k in 0..5 {
                        a[k] += off[k];
                    }
                    let start = SectionState::from_array(a);
                    Cell {
                        level: 0,
                        ix: 0,
                        iy: 0,
                        sample: Some(i),
                        start,
                        weight: w,
                        settling: settle(model, sim, &start, opts),
                    }
                })
                .collect();
            MapRun { evaluated: cells.len() as u64, cells }
        }
        BasinMap::Grid { x, y, refine, .. } => {
            let base_w = 1.0 / (x.num * y.num) as f64;
            let eval = |keys: Vec<(u32, u64, u64)>| -> Vec<Cell> {
                keys.into_par_iter()
                    .with_max_len(1) // one task per cell: see `run_map`
                    .map(|(level, ix, iy)| {
                        let mut a = z.to_array();
                        a[x.coord] += x.centre(level, ix);
                        a[y.coord] += y.centre(level, iy);
                        let start = SectionState::from_array(a);
                        let weight = base_w / f64::from(1u32 << (2 * level));
                        Cell { level, ix, iy, sample: None, start, weight, settling: settle(model, sim, &start, opts) }
                    })
                    .collect()
            };
            let base: Vec<(u32, u64, u64)> =
                (0..y.num as u64).flat_map(|iy| (0..x.num as u64).map(move |ix| (0, ix, iy))).collect();
            let mut leaves = eval(base);
            let mut evaluated = leaves.len() as u64;
            for level in 0..*refine {
                let (w, h) = ((x.num as u64) << level, (y.num as u64) << level);
                let grid = paint(&leaves, level, w, h);
                let (split, keep): (Vec<Cell>, Vec<Cell>) =
                    leaves.into_iter().partition(|c| c.level == level && on_boundary(&grid, w, h, c.ix, c.iy));
                leaves = keep;
                if split.is_empty() {
                    break;
                }
                let children: Vec<(u32, u64, u64)> = split
                    .iter()
                    .flat_map(|c| {
                        [(0, 0), (1, 0), (0, 1), (1, 1)].map(|(a, b)| (level + 1, 2 * c.ix + a, 2 * c.iy + b))
                    })
                    .collect();
                let new = eval(children);
                evaluated += new.len() as u64;
                leaves.extend(new);
            }
            let top = leaves.iter().map(|c| c.level).max().unwrap_or(0);
            leaves.sort_by_key(|c| (c.iy << (top - c.level), c.ix << (top - c.level), c.level));
            MapRun { cells: leaves, evaluated }
        }
    }
}

/// Paints the labels of `cells` (levels <= `level`) onto the `w x h` grid
/// of `level`, row-major.
fn paint(cells: &[Cell], level: u32, w: u64, h: u64) -> Vec<u16> {
    paint_ids(cells.iter().map(|c| (c.level, c.ix, c.iy, label_id(c.settling.outcome))), level, w, h)
}

/// Paints `(level, ix, iy, label id)` tuples (levels <= `level`) onto the
/// `w x h` grid of `level`, row-major (`u16::MAX` where no cell lies).
pub fn paint_ids(cells: impl Iterator<Item = (u32, u64, u64, u16)>, level: u32, w: u64, h: u64) -> Vec<u16> {
    // Cells are in range by construction; `get_mut` keeps a bad index from
    // panicking.
    let mut grid = vec![u16::MAX; (w * h) as usize];
    for (l, ix, iy, id) in cells {
        if l > level {
            continue;
        }
        let s = 1u64 << (level - l);
        for dy in 0..s {
            let row = (iy * s + dy) * w;
            for dx in 0..s {
                if let Some(g) = grid.get_mut((row + ix * s + dx) as usize) {
                    *g = id;
                }
            }
        }
    }
    grid
}

/// Whether cell `(ix, iy)` of a painted grid has a neighbour (of 8) with
/// another label.
fn on_boundary(grid: &[u16], w: u64, h: u64, ix: u64, iy: u64) -> bool {
    let me = grid[(iy * w + ix) as usize];
    for dy in -1i64..=1 {
        for dx in -1i64..=1 {
            let (x, y) = (ix as i64 + dx, iy as i64 + dy);
            let inside = x >= 0 && y >= 0 && (x as u64) < w && (y as u64) < h;
            if (dx, dy) != (0, 0) && inside && grid[(y as u64 * w + x as u64) as usize] != me {
                return true;
            }
        }
    }
    false
}

/// The basin entropy and boundary basin entropy of a painted grid (module
/// docs); `None` when the grid holds no full box.
pub fn basin_entropy(grid: &[u16], w: usize, h: usize, side: usize) -> Option<(f64, Option<f64>)> {
    let (bx, by) = (w / side, h / side);
    if bx == 0 || by == 0 {
        return None;
    }
    let n = (side * side) as f64;
    let (mut total, mut boundary, mut n_boundary) = (0.0, 0.0, 0usize);
    let mut counts: BTreeMap<u16, usize> = BTreeMap::new();
    for j in 0..by {
        for i in 0..bx {
            counts.clear();
            for y in j * side..(j + 1) * side {
                for x in i * side..(i + 1) * side {
                    *counts.entry(grid[y * w + x]).or_default() += 1;
                }
            }
            let s: f64 = counts.values().map(|&c| c as f64 / n).map(|p| -p * p.ln()).sum();
            total += s;
            if counts.len() > 1 {
                boundary += s;
                n_boundary += 1;
            }
        }
    }
    Some((total / (bx * by) as f64, (n_boundary > 0).then(|| boundary / n_boundary as f64)))
}

/// A label's share of a map.
#[derive(Debug, Clone, PartialEq)]
pub struct Fraction {
    /// The label.
    pub label: String,
    /// Cells (or samples) with it.
    pub cells: u64,
    /// Its share `S` in [0, 1].
    pub fraction: f64,
    /// `sqrt(S (1 - S) / n)`.
    pub se: f64,
    /// Wilson score 95% interval.
    pub ci95: (f64, f64),
    /// Mean steps of its trajectories.
    pub mean_steps: f64,
}

/// The Wilson score interval of a proportion `s` of `n` at `z = 1.96`.
pub fn wilson(s: f64, n: f64) -> (f64, f64) {
    let z = 1.959_963_984_540_054;
    let z2 = z * z;
    let centre = (s + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = z / (1.0 + z2 / n) * (s * (1.0 - s) / n + z2 / (4.0 * n * n)).sqrt();
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// Standard error of a proportion.
pub fn standard_error(s: f64, n: f64) -> f64 {
    (s * (1.0 - s) / n).max(0.0).sqrt()
}

/// The fractions of the labels of `(label, weight, steps)` cells whose
/// weights sum to 1, with `n` for the standard errors; ordered by label id
/// (converged, walking, then failures). Weights are renormalised by their
/// sum, so the fractions sum to 1 to rounding.
pub fn fractions<'a>(cells: impl Iterator<Item = (&'a str, f64, u64)>, n: u64) -> Vec<Fraction> {
    let mut acc: BTreeMap<(u16, &str), (u64, f64, u64)> = BTreeMap::new();
    for (label, w, steps) in cells {
        let e = acc.entry((label_id_of_name(label), label)).or_default();
        e.0 += 1;
        e.1 += w;
        e.2 += steps;
    }
    let total: f64 = acc.values().map(|v| v.1).sum();
    let n = n.max(1) as f64;
    acc.into_iter()
        .map(|((_, label), (cells, w, steps))| {
            let s = if total > 0.0 { (w / total).clamp(0.0, 1.0) } else { 0.0 };
            Fraction {
                label: label.to_string(),
                cells,
                fraction: s,
                se: standard_error(s, n),
                ci95: wilson(s, n),
                mean_steps: steps as f64 / cells as f64,
            }
        })
        .collect()
}

// ------------------------------------------------------------ summary file

const COLUMNS: [&str; 7] = ["point_id", "status", "label", "weight", "level", "i_cell_x", "i_cell_y"];

/// One point's cells, accumulated over its rows.
#[derive(Default)]
struct Acc {
    id: Option<u64>,
    status: String,
    labels: Vec<String>,
    weights: Vec<f64>,
    steps: Vec<u64>,
    cells: Vec<(u32, u64, u64)>,
}

crate::row_struct! {
    /// The columns of `_basins.parquet` after the point's identity,
    /// parameters and grid indices (the prefix of every table): one row per
    /// label of the point's map, or one row with the point's status and
    /// nulls when it has no map.
    #[derive(Debug, Clone, PartialEq)]
    pub struct BasinSummaryRow {
        /// the point's status in the part files (ok: a map)
        pub status: String [unit "-"],
        /// converged, walking or a FailureReason name
        pub label: Option<String> [unit "-"],
        /// cells (leaves of the refinement) or samples with the label
        pub cells: Option<u64> [unit "-"],
        /// share S of the map with the label (area-weighted); sums to 1 per point
        pub fraction: Option<f64> [unit "-"],
        /// standard error sqrt(S (1 - S) / n_eff)
        pub se: Option<f64> [unit "-"],
        /// Wilson score 95% interval, lower end
        pub ci95_lo: Option<f64> [unit "-"],
        /// Wilson score 95% interval, upper end
        pub ci95_hi: Option<f64> [unit "-"],
        /// mean `steps` of the label's cells
        pub mean_steps: Option<f64> [unit "-"],
        /// share that did not fail (converged + walking), per point
        pub survived_fraction: Option<f64> [unit "-"],
        /// its standard error
        pub survived_se: Option<f64> [unit "-"],
        /// grid: basin entropy S_b (Daza et al. 2016) over boxes of entropy_box x entropy_box base cells; null for
        /// samples
        pub basin_entropy: Option<f64> [unit "nat"],
        /// grid: boundary basin entropy S_bb (mean over boxes with more than one label); null when none or samples
        pub boundary_basin_entropy: Option<f64> [unit "nat"],
        /// n of the standard errors: base grid cells, or samples
        pub n_eff: Option<u64> [unit "-"],
        /// trajectories computed for the map (refined cells and their parents)
        pub cells_evaluated: Option<u64> [unit "-"],
        /// cells of a uniform grid at the finest resolution (num_x 2^refine x num_y 2^refine), or samples: the cost
        /// refinement is compared with
        pub uniform_cells: u64 [unit "-"],
    }
}

impl BasinSummaryRow {
    /// The row of a point without a map: its status, nulls, and the cost
    /// of a uniform map.
    fn without_map(status: String, uniform_cells: u64) -> Self {
        Self {
            status,
            label: None,
            cells: None,
            fraction: None,
            se: None,
            ci95_lo: None,
            ci95_hi: None,
            mean_steps: None,
            survived_fraction: None,
            survived_se: None,
            basin_entropy: None,
            boundary_basin_entropy: None,
            n_eff: None,
            cells_evaluated: None,
            uniform_cells,
        }
    }
}

fn summary_rows(plan: &Plan<'_>, spec: &BasinSpec, acc: &mut Acc, t: &mut TableBuilder) {
    let Some(id) = acc.id.take() else { return };
    let acc = std::mem::take(acc);
    let pt = plan.point(id);
    let map = &spec.map;
    if acc.status != "ok" {
        write_prefix(t, &pt);
        BasinSummaryRow::without_map(acc.status, map.uniform_cells()).put(t);
        t.end_row();
        return;
    }
    let n = map.n_eff();
    let fr = fractions(acc.labels.iter().zip(&acc.weights).zip(&acc.steps).map(|((l, w), s)| (l.as_str(), *w, *s)), n);
    let survived: f64 = fr.iter().filter(|f| f.label == "converged" || f.label == "walking").map(|f| f.fraction).sum();
    let entropy = match map {
        BasinMap::Grid { x, y, entropy_box, .. } => {
            let top = acc.cells.iter().map(|c| c.0).max().unwrap_or(0);
            let (w, h) = ((x.num as u64) << top, (y.num as u64) << top);
            let ids = acc.cells.iter().zip(&acc.labels).map(|(c, l)| (c.0, c.1, c.2, label_id_of_name(l)));
            let grid = paint_ids(ids, top, w, h);
            basin_entropy(&grid, w as usize, h as usize, *entropy_box << top)
        }
        BasinMap::Sample(_) => None,
    };
    let leaves = acc.labels.len() as u64;
    let evaluated = match map {
        // Each split replaces one cell by four: leaves = base + 3 splits.
        BasinMap::Grid { .. } => leaves + leaves.saturating_sub(n) / 3,
        BasinMap::Sample(_) => leaves,
    };
    for f in fr {
        write_prefix(t, &pt);
        BasinSummaryRow {
            status: "ok".to_string(),
            label: Some(f.label),
            cells: Some(f.cells),
            fraction: Some(f.fraction),
            se: Some(f.se),
            ci95_lo: Some(f.ci95.0),
            ci95_hi: Some(f.ci95.1),
            mean_steps: Some(f.mean_steps),
            survived_fraction: Some(survived),
            survived_se: Some(standard_error(survived, n as f64)),
            basin_entropy: entropy.map(|e| e.0),
            boundary_basin_entropy: entropy.and_then(|e| e.1),
            n_eff: Some(n),
            cells_evaluated: Some(evaluated),
            uniform_cells: map.uniform_cells(),
        }
        .put(t);
        t.end_row();
    }
}

/// The summary rows of one part file.
fn part_summary(plan: &Plan<'_>, spec: &BasinSpec, path: &Path) -> Result<RecordBatch, SweepError> {
    let mut t = TableBuilder::new(table::basin_summary_columns());
    let mut acc = Acc::default();
    let mut cols: Vec<&str> = COLUMNS.to_vec();
    cols.push("steps");
    for b in output::read_part(path, Some(&cols))? {
        let ids = column::<Int64Array>(&b, "point_id")?;
        let status = column::<StringArray>(&b, "status")?;
        let label = column::<StringArray>(&b, "label")?;
        let weight = column::<Float64Array>(&b, "weight")?;
        let level = column::<Int64Array>(&b, "level")?;
        let ix = column::<Int64Array>(&b, "i_cell_x")?;
        let iy = column::<Int64Array>(&b, "i_cell_y")?;
        let steps = column::<Int64Array>(&b, "steps")?;
        for i in 0..b.num_rows() {
            let id = ids.value(i) as u64;
            if acc.id != Some(id) {
                summary_rows(plan, spec, &mut acc, &mut t);
                acc.id = Some(id);
                acc.status = status.value(i).to_string();
            }
            if label.is_valid(i) {
                acc.labels.push(label.value(i).to_string());
                acc.weights.push(if weight.is_valid(i) { weight.value(i) } else { 0.0 });
                acc.steps.push(if steps.is_valid(i) { steps.value(i) as u64 } else { 0 });
                let g = |a: &Int64Array| if a.is_valid(i) { a.value(i) as u64 } else { 0 };
                acc.cells.push((g(level) as u32, g(ix), g(iy)));
            }
        }
    }
    summary_rows(plan, spec, &mut acc, &mut t);
    t.finish()
}

/// Writes `dir/_basins.parquet` from the parts `manifest` lists (every
/// part, in part order), atomically.
pub fn write_summary(
    plan: &Plan<'_>,
    spec: &BasinSpec,
    dir: &Path,
    manifest: &Manifest,
    kv: Vec<KeyValue>,
) -> Result<(), SweepError> {
    let schema = table::schema(&table::basin_summary_columns());
    let batches = manifest.parts.iter().map(|r| part_summary(plan, spec, &dir.join(&r.file)));
    output::write_parquet_atomic(dir, BASINS_FILE, schema, kv, batches)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Wilson's interval against values computed by hand from its formula
    /// (Wilson 1927; e.g. Agresti & Coull 1998, eq. 2): s = 0.5, n = 100
    /// gives 0.5 +- 1.96 sqrt(0.25/100 + 1.96^2/40000) / (1 + 1.96^2/100).
    #[test]
    fn wilson_interval_reference_values() {
        let (lo, hi) = wilson(0.5, 100.0);
        assert!((lo - 0.403_832_4).abs() < 1e-6 && (hi - 0.596_167_6).abs() < 1e-6, "{lo} {hi}");
        // s = 0: the interval is [0, z^2 / (n + z^2)].
        let (lo, hi) = wilson(0.0, 50.0);
        assert_eq!(lo, 0.0);
        assert!((hi - 3.841_459 / (50.0 + 3.841_459)).abs() < 1e-6);
    }

    /// Entropy of hand-made grids: one label gives 0 and no boundary box; a
    /// 2 x 2 box half one label, half another gives ln 2 (Daza et al. 2016,
    /// the maximum for two labels), and a 4 x 2 grid of one such box and one
    /// uniform box gives S_b = ln 2 / 2, S_bb = ln 2.
    #[test]
    fn basin_entropy_of_hand_made_grids() {
        assert_eq!(basin_entropy(&[3; 16], 4, 4, 2), Some((0.0, None)));
        let g = [0u16, 1, 5, 5, 0, 1, 5, 5];
        let (sb, sbb) = basin_entropy(&g, 4, 2, 2).unwrap();
        let ln2 = std::f64::consts::LN_2;
        assert!((sb - ln2 / 2.0).abs() < 1e-15 && (sbb.unwrap() - ln2).abs() < 1e-15);
        assert_eq!(basin_entropy(&g, 4, 2, 3), None);
    }

    /// Painting a refined cell covers exactly its share of the finest grid.
    #[test]
    fn paint_covers_each_cell_its_area() {
        // A 2 x 1 base grid refined once in its right cell.
        let cells = [(0, 0, 0, 7u16), (1, 2, 0, 1), (1, 3, 0, 2), (1, 2, 1, 3), (1, 3, 1, 4)];
        let g = paint_ids(cells.into_iter(), 1, 4, 2);
        assert_eq!(g, vec![7, 7, 1, 2, 7, 7, 3, 4]);
    }

    /// Grid cell centres: level 0 at the spec's values, finer levels
    /// splitting each cell symmetrically.
    #[test]
    fn grid_centres() {
        let a = GridAxis { coord: 3, from: -0.2, to: 0.2, num: 5 };
        assert_eq!(a.width(), 0.1);
        assert_eq!(a.centre(0, 2), 0.0);
        assert!((a.centre(1, 0) - (-0.225)).abs() < 1e-15 && (a.centre(1, 1) - (-0.175)).abs() < 1e-15);
        assert!((a.centre(2, 19) - 0.2375).abs() < 1e-15);
    }

    proptest! {
        /// Fractions lie in [0, 1], sum to 1, their intervals contain them,
        /// and the cells add up, for any labels and positive weights.
        #[test]
        fn fractions_are_a_distribution(
            cells in proptest::collection::vec((0usize..5, 0.001f64..1.0, 0u64..60), 1..200),
            n in 1u64..10_000,
        ) {
            let names = ["converged", "walking", "fell", "flight", "stalled"];
            let total: f64 = cells.iter().map(|c| c.1).sum();
            let fr = fractions(cells.iter().map(|c| (names[c.0], c.1 / total, c.2)), n);
            let sum: f64 = fr.iter().map(|f| f.fraction).sum();
            prop_assert!((sum - 1.0).abs() < 1e-12);
            prop_assert_eq!(fr.iter().map(|f| f.cells).sum::<u64>(), cells.len() as u64);
            for f in &fr {
                prop_assert!((0.0..=1.0).contains(&f.fraction));
                prop_assert!(f.ci95.0 <= f.fraction + 1e-12 && f.fraction <= f.ci95.1 + 1e-12);
                prop_assert!(f.se >= 0.0 && f.se <= 0.5 / (n as f64).sqrt() + 1e-15);
            }
        }

        /// Samples are reproducible, independent of the others, and inside
        /// their box.
        #[test]
        fn uniform_samples_stay_in_their_box(seed in 0u64..1000, i in 0u64..100_000) {
            let s = BasinSample { kind: SampleKind::Uniform, n: 10, seed, dims: vec![(3, -0.1, 0.2), (4, 1.0, 1.5)] };
            let o = s.offset(i);
            prop_assert_eq!(o, s.offset(i));
            prop_assert!((-0.1..0.2).contains(&o[3]) && (1.0..1.5).contains(&o[4]));
            prop_assert_eq!((o[0], o[1], o[2]), (0.0, 0.0, 0.0));
        }
    }
}
