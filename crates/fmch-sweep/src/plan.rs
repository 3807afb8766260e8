//! The canonical order of a sweep's points, and their grouping into chunks
//! and parts.
//!
//! * **Points** are numbered `0..N` (`point_id`) in row-major order over
//!   (hip controller, sample point, grid axis 1, ..., grid axis k): the
//!   controller varies slowest, the last grid axis fastest. An axis limited
//!   to some controllers (`hips = [...]` on the axis) is skipped for the
//!   others, which keep the base value.
//! * A **chunk** is a run of at most `layout.chunk_size` consecutive points
//!   (default a whole line, at most [`crate::spec::DEFAULT_MAX_CHUNK`])
//!   along the fastest axis; it never crosses a line of that axis, so the
//!   points of a chunk are neighbours and warm-start one another. Chunks are
//!   numbered in point order.
//! * A **part** is `layout.chunks_per_part` consecutive chunks: one Parquet
//!   file, named by its chunk range, computed and written as a unit. It is
//!   the unit of parallel work, of resumption and of sharding.
//!
//! Everything here depends on the spec only, never on the thread count.

use crate::spec::{SPEED, Spec};
use fmch_model::{HipKind, Params};
use std::ops::Range;

/// One point of the sweep, with its parameters resolved.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    /// Canonical index.
    pub id: u64,
    /// The chunk holding it.
    pub chunk: u64,
    /// The hip controller.
    pub hip: HipKind,
    /// Every model parameter (`hip` set).
    pub params: Params,
    /// Section speed, m/s.
    pub speed: f64,
    /// Index of the point's value on each grid axis, by variable in the
    /// order of [`crate::spec::variable_names`] (`None`: not a grid axis of
    /// its controller).
    pub axis_index: [Option<u32>; N_VARIABLES],
    /// Index of the point in the spec's `[sample]` (`None` without one).
    pub sample_index: Option<u32>,
}

/// Number of sweepable variables: every model parameter and the speed.
pub const N_VARIABLES: usize = fmch_model::PARAM_NAMES.len() + 1;

/// Position of a variable in [`crate::spec::variable_names`].
fn variable_position(name: &str) -> usize {
    crate::spec::variable_names().position(|n| n == name).expect("axis names are validated variable names")
}

/// The points of one hip controller: a contiguous range of point ids and
/// of chunk ids.
#[derive(Debug, Clone)]
struct Segment {
    hip: HipKind,
    /// Indices into `spec.axes` of the axes that apply, slowest first.
    axes: Vec<usize>,
    grid: u64,
    first_point: u64,
    n_points: u64,
    line: u64,
    chunk_size: u64,
    chunks_per_line: u64,
    first_chunk: u64,
    n_chunks: u64,
}

/// The enumeration of a spec's points, chunks and parts.
#[derive(Debug, Clone)]
pub struct Plan<'a> {
    spec: &'a Spec,
    segments: Vec<Segment>,
    total: u64,
    chunks_per_part: u64,
    n_chunks: u64,
    n_parts: u64,
}

impl<'a> Plan<'a> {
    /// The plan of a validated spec.
    pub fn new(spec: &'a Spec) -> Self {
        let n_sample = spec.sample.as_ref().map_or(1, |s| s.n as u64);
        let (mut first_point, mut first_chunk) = (0u64, 0u64);
        let mut segments = Vec::new();
        for &hip in &spec.hips {
            let axes: Vec<usize> = (0..spec.axes.len()).filter(|&i| spec.axes[i].applies(hip)).collect();
            let grid: u64 = axes.iter().map(|&i| spec.axes[i].values.len() as u64).product();
            let n_points = grid * n_sample;
            let line = axes.last().map_or(1, |&i| spec.axes[i].values.len() as u64);
            let default = line.min(crate::spec::DEFAULT_MAX_CHUNK as u64);
            let chunk_size = spec.layout.chunk_size.map_or(default, |c| c as u64).clamp(1, line);
            let chunks_per_line = line.div_ceil(chunk_size);
            let n_chunks = (n_points / line) * chunks_per_line;
            segments.push(Segment {
                hip,
                axes,
                grid,
                first_point,
                n_points,
                line,
                chunk_size,
                chunks_per_line,
                first_chunk,
                n_chunks,
            });
            first_point += n_points;
            first_chunk += n_chunks;
        }
        let chunks_per_part = (spec.layout.chunks_per_part as u64).max(1);
        let n_parts = first_chunk.div_ceil(chunks_per_part);
        Self { spec, segments, total: first_point, chunks_per_part, n_chunks: first_chunk, n_parts }
    }

    /// The spec.
    pub fn spec(&self) -> &'a Spec {
        self.spec
    }
    /// Number of points.
    pub fn n_points(&self) -> u64 {
        self.total
    }
    /// Number of chunks.
    pub fn n_chunks(&self) -> u64 {
        self.n_chunks
    }
    /// Number of parts.
    pub fn n_parts(&self) -> u64 {
        self.n_parts
    }

    fn segment_of_chunk(&self, c: u64) -> &Segment {
        let i = self.segments.partition_point(|s| s.first_chunk + s.n_chunks <= c);
        &self.segments[i.min(self.segments.len() - 1)]
    }

    fn segment_of_point(&self, id: u64) -> &Segment {
        let i = self.segments.partition_point(|s| s.first_point + s.n_points <= id);
        &self.segments[i.min(self.segments.len() - 1)]
    }

    /// The point ids of chunk `c` (`c < n_chunks()`).
    pub fn chunk_points(&self, c: u64) -> Range<u64> {
        let s = self.segment_of_chunk(c);
        let local = c - s.first_chunk;
        let (line, piece) = (local / s.chunks_per_line, local % s.chunks_per_line);
        let line_start = s.first_point + line * s.line;
        let start = line_start + piece * s.chunk_size;
        start..(start + s.chunk_size).min(line_start + s.line)
    }

    /// The chunk ids of part `p`.
    pub fn part_chunks(&self, p: u64) -> Range<u64> {
        let start = p * self.chunks_per_part;
        start..(start + self.chunks_per_part).min(self.n_chunks)
    }

    /// Number of points in part `p`.
    pub fn part_len(&self, p: u64) -> u64 {
        let r = self.part_points(p);
        r.end - r.start
    }

    /// The point ids of part `p`: its chunks' points, which are
    /// consecutive.
    pub fn part_points(&self, p: u64) -> Range<u64> {
        let c = self.part_chunks(p);
        if c.is_empty() {
            return 0..0;
        }
        self.chunk_points(c.start).start..self.chunk_points(c.end - 1).end
    }

    /// The file name of part `p`: `part-<first chunk>-<last chunk>.parquet`,
    /// zero-padded so that names sort in chunk order.
    pub fn part_file_name(&self, p: u64) -> String {
        let c = self.part_chunks(p);
        let width = self.n_chunks.saturating_sub(1).max(1).to_string().len().max(6);
        format!("part-{:0w$}-{:0w$}.parquet", c.start, c.end.saturating_sub(1), w = width)
    }

    /// The part holding chunk `c`.
    pub fn part_of_chunk(&self, c: u64) -> u64 {
        c / self.chunks_per_part
    }

    /// The grid neighbours of point `id`: along every grid axis that applies
    /// to its controller (slowest first), the point one index lower, then
    /// the one one index higher, where they exist. Sample points differ only
    /// in their grid indices (a sample has no neighbours of its own).
    pub fn grid_neighbours(&self, id: u64) -> Vec<u64> {
        let seg = self.segment_of_point(id);
        let g = (id - seg.first_point) % seg.grid;
        let mut out = Vec::with_capacity(2 * seg.axes.len());
        let mut stride = seg.grid;
        for &i in &seg.axes {
            let n = self.spec.axes[i].values.len() as u64;
            stride /= n;
            let k = (g / stride) % n;
            if k > 0 {
                out.push(id - stride);
            }
            if k + 1 < n {
                out.push(id + stride);
            }
        }
        out
    }

    /// Point `id` (`id < n_points()`), with its parameters.
    pub fn point(&self, id: u64) -> Point {
        let spec = self.spec;
        let seg = self.segment_of_point(id);
        let local = id - seg.first_point;
        let (sample_i, mut g) = (local / seg.grid, local % seg.grid);
        let mut params = spec.base;
        params.hip = seg.hip;
        let mut speed = spec.base_speed;
        let mut set = |name: &str, v: f64| {
            if name == SPEED {
                speed = v;
            } else {
                params.set(name, v);
            }
        };
        if let Some(smp) = &spec.sample {
            for (d, v) in smp.dims.iter().zip(smp.point(sample_i as usize)) {
                set(d.0, *v);
            }
        }
        let mut axis_index = [None; N_VARIABLES];
        for &i in seg.axes.iter().rev() {
            let a = &spec.axes[i];
            let n = a.values.len() as u64;
            set(a.name, a.values[(g % n) as usize]);
            axis_index[variable_position(a.name)] = Some((g % n) as u32);
            g /= n;
        }
        let chunk = seg.first_chunk + (local / seg.line) * seg.chunks_per_line + (local % seg.line) / seg.chunk_size;
        let sample_index = spec.sample.as_ref().map(|_| sample_i as u32);
        Point { id, chunk, hip: seg.hip, params, speed, axis_index, sample_index }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(layout: &str) -> Spec {
        let t = format!(
            "name = \"p\"\nanalysis = \"survival\"\nhips = [\"fmch\", \"none\"]\n\
             [[axis]]\nname = \"mu\"\nvalues = [0.2, 0.3]\n\
             [[axis]]\nname = \"speed\"\nvalues = [0.8, 0.9, 1.0, 1.1, 1.2]\n\
             [survival]\nsteps = 1\n{layout}"
        );
        Spec::parse("p.toml", &t).unwrap()
    }

    #[test]
    fn canonical_order_is_row_major_with_hip_slowest() {
        let s = spec("");
        let plan = Plan::new(&s);
        assert_eq!(plan.n_points(), 20);
        let p = plan.point(0);
        assert_eq!((p.hip, p.params.mu, p.speed), (HipKind::Fmch, 0.2, 0.8));
        let p = plan.point(6);
        assert_eq!((p.hip, p.params.mu, p.speed), (HipKind::Fmch, 0.3, 0.9));
        let p = plan.point(19);
        assert_eq!((p.hip, p.params.mu, p.speed), (HipKind::None, 0.3, 1.2));
        // Axis indices: mu index 1, speed index 4; no other axis, no sample.
        let names: Vec<&str> = crate::spec::variable_names().collect();
        let at = |n: &str| names.iter().position(|x| *x == n).unwrap();
        assert_eq!((p.axis_index[at("mu")], p.axis_index[at("speed")]), (Some(1), Some(4)));
        assert_eq!(p.axis_index.iter().flatten().count(), 2);
        assert_eq!(p.sample_index, None);
        let p = plan.point(6);
        assert_eq!((p.axis_index[at("mu")], p.axis_index[at("speed")]), (Some(1), Some(1)));
    }

    /// A fastest axis of 2e7 values (the example) gives chunks of
    /// at most 1024 points and parts of 1024 points (256 points aimed at),
    /// planned in constant memory: the part list is arithmetic.
    #[test]
    fn a_very_long_fastest_axis_is_split_into_bounded_chunks_and_parts() {
        let text = "name = \"long\"\nanalysis = \"survival\"\nhips = [\"fmch\"]\n[[axis]]\nname = \"speed\"\n\
                    linspace = { start = 0.5, stop = 1.5, num = 20000000 }\n[survival]\nsteps = 1\n";
        let spec = Spec::parse("long.toml", text).unwrap();
        let plan = Plan::new(&spec);
        assert_eq!(plan.n_points(), 20_000_000);
        assert_eq!(plan.n_chunks(), 20_000_000u64.div_ceil(1024));
        assert_eq!(plan.chunk_points(0), 0..1024);
        assert_eq!(plan.part_len(0), 1024);
        let last = plan.n_chunks() - 1;
        assert_eq!(plan.chunk_points(last).end, 20_000_000);
        // An explicit layout over the per-part limit is refused.
        let big = format!("{text}[layout]\nchunk_size = 100000\nchunks_per_part = 11\n");
        let e = Spec::parse("long.toml", &big).unwrap_err().to_string();
        assert!(e.contains("at most 1000000 points per part file"), "{e}");
    }

    #[test]
    fn chunks_tile_the_points_along_lines() {
        let s = spec("[layout]\nchunk_size = 2\nchunks_per_part = 4\n");
        let plan = Plan::new(&s);
        // Lines of 5 speeds split as 2 + 2 + 1: 3 chunks per line, 4 lines.
        assert_eq!(plan.n_chunks(), 12);
        assert_eq!(plan.chunk_points(0), 0..2);
        assert_eq!(plan.chunk_points(2), 4..5);
        assert_eq!(plan.chunk_points(3), 5..7);
        let mut next = 0;
        for c in 0..plan.n_chunks() {
            let r = plan.chunk_points(c);
            assert_eq!(r.start, next);
            for id in r.clone() {
                assert_eq!(plan.point(id).chunk, c);
            }
            next = r.end;
        }
        assert_eq!(next, 20);
        assert_eq!(plan.n_parts(), 3);
        assert_eq!(plan.part_chunks(2), 8..12);
        assert_eq!((0..3).map(|p| plan.part_len(p)).sum::<u64>(), 20);
        assert_eq!(plan.part_file_name(1), "part-000004-000007.parquet");
        // Parts tile the ids too (the flood fill finds a point's part by its
        // id): part 1 is chunks 4..8, points 7..14.
        assert_eq!(plan.part_points(1), 7..14);
        let mut next = 0;
        for p in 0..plan.n_parts() {
            let r = plan.part_points(p);
            assert_eq!(r.start, next);
            for id in r.clone() {
                assert_eq!(plan.part_of_chunk(plan.point(id).chunk), p);
            }
            next = r.end;
        }
        assert_eq!(next, 20);
    }

    #[test]
    fn grid_neighbours_along_every_axis() {
        // Per controller: mu (2) x speed (5), speed fastest; ids 0..10 for
        // fmch, 10..20 for none.
        let s = spec("");
        let plan = Plan::new(&s);
        // fmch, mu = 0.2, speed index 0: only the upper neighbours.
        assert_eq!(plan.grid_neighbours(0), vec![5, 1]);
        // fmch, mu = 0.3, speed index 2: mu lower, speed both.
        assert_eq!(plan.grid_neighbours(7), vec![2, 6, 8]);
        // The other controller's points are never neighbours.
        assert_eq!(plan.grid_neighbours(10), vec![15, 11]);
        assert_eq!(plan.grid_neighbours(19), vec![14, 18]);
        // Each neighbour differs from the point in exactly one parameter.
        for id in 0..20 {
            let p = plan.point(id);
            for nb in plan.grid_neighbours(id) {
                let q = plan.point(nb);
                assert_eq!(p.hip, q.hip);
                assert_eq!(u8::from(p.params.mu != q.params.mu) + u8::from(p.speed != q.speed), 1, "{id} {nb}");
            }
        }
    }

    #[test]
    fn an_axis_limited_to_one_controller() {
        let t = "name = \"p\"\nanalysis = \"survival\"\nhips = [\"fmch\", \"linear\"]\n\
                 [[axis]]\nname = \"c\"\nvalues = [0.1, 0.2, 0.3]\nhips = [\"fmch\"]\n\
                 [[axis]]\nname = \"k_hip\"\nvalues = [100, 200]\nhips = [\"linear\"]\n\
                 [survival]\nsteps = 1\n";
        let s = Spec::parse("p.toml", t).unwrap();
        let plan = Plan::new(&s);
        assert_eq!(plan.n_points(), 5);
        // FMCH: one line of 3 c values (fastest axis c); linear: one of 2.
        assert_eq!(plan.n_chunks(), 2);
        assert_eq!(plan.chunk_points(0), 0..3);
        assert_eq!(plan.chunk_points(1), 3..5);
        let p = plan.point(2);
        assert_eq!((p.hip, p.params.c, p.params.k_hip, p.chunk), (HipKind::Fmch, 0.3, 200.0, 0));
        let p = plan.point(3);
        assert_eq!((p.hip, p.params.c, p.params.k_hip, p.chunk), (HipKind::Linear, 0.26, 100.0, 1));
        let e = Spec::parse("p.toml", &t.replace("hips = [\"linear\"]\n[surv", "hips = [\"vpp\"]\n[surv")).unwrap_err();
        assert_eq!(e.key(), Some("axis[k_hip].hips[0]"), "{e}");
    }
}
