//! The flood fill after a `fixed-points` sweep's first pass: each point
//! without a gait is retried from the gaits of its grid neighbours along
//! every axis (not only the fastest one, which the chunk's warm starts
//! already cover), pass after pass until a pass adds nothing.
//!
//! * **Base.** The first pass's gaits, read back from the part files: every
//!   converged row whose `seed` is not `flood`. The fill is a function of the
//!   base only, so a fill interrupted while rewriting parts gives the same
//!   result when it is run again (flood rows already written are replaced
//!   by identical ones).
//! * **Passes.** Pass 1 retries every point without a gait that has a
//!   neighbour with a gait; pass `k + 1` retries those still without one
//!   next to a point that gained a gait in pass `k`, from the new gaits
//!   only. A retry is the gait search with the neighbours' gaits as its
//!   only seeds ([`SeedSource::Flood`]; in the family formulation with the
//!   point's own speed), in a fixed order: axes slowest first, the lower
//!   neighbour before the upper one, gaits by index.
//! * **Rows.** A point that gains gaits has its failure row replaced by
//!   one row per gait (`seed = flood`; its effort columns count the retry).
//!   A point that gains none keeps its first-pass row. Retries run in
//!   parallel and are collected in point order, so the files do not depend
//!   on the thread count.
//!
//! The fill needs every part, so it runs in an unsharded sweep; sample
//! points (`[sample]`) have no grid neighbours.

use crate::analysis::{self, Counts, Outcome};
use crate::error::SweepError;
use crate::output::{self, Manifest, column};
use crate::plan::Plan;
use crate::spec::{Analysis, Branches};
use crate::table::TableBuilder;
use arrow_array::{Array, BooleanArray, Int64Array, RecordBatch, StringArray};
use fmch_model::SectionState;
use fmch_poincare::{Formulation, GaitSearch, SearchOptions, SeedSource, search_gaits};
use parquet::file::metadata::KeyValue;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// What a flood fill did (in the manifest and the summary).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct FloodStats {
    /// Passes that retried at least one point.
    pub passes: u64,
    /// Retries (a point retried in two passes counts twice).
    pub retried: u64,
    /// Points that gained a gait.
    pub gained: u64,
}

/// A gait of the base or of a retry: its section state and formulation.
type Gait = (SectionState, Formulation);

/// The columns the base is read from (the parts are read whole only when
/// rewritten, so memory stays at one part per thread).
const BASE_COLUMNS: [&str; 9] = ["point_id", "status", "seed", "formulation", "y_h", "vx", "vy", "phi", "dphi"];

/// The gaits of a part's converged rows that are not flood rows, by point
/// in row order (each point's gaits in one vector of their exact length:
/// the base is held for the whole fill, about 100 bytes a converged point).
fn base_gaits(batches: &[RecordBatch]) -> Result<Vec<(u64, Vec<Gait>)>, SweepError> {
    let mut out: Vec<(u64, Vec<Gait>)> = Vec::new();
    for b in batches {
        let ids = column::<Int64Array>(b, "point_id")?;
        let status = column::<StringArray>(b, "status")?;
        let seed = column::<StringArray>(b, "seed")?;
        let form = column::<StringArray>(b, "formulation")?;
        let st: Vec<&arrow_array::Float64Array> =
            SectionState::NAMES.iter().map(|n| column::<arrow_array::Float64Array>(b, n)).collect::<Result<_, _>>()?;
        for i in 0..b.num_rows() {
            let id = ids.value(i) as u64;
            let converged = status.is_valid(i) && status.value(i) == "converged";
            let flood = seed.is_valid(i) && seed.value(i) == SeedSource::Flood.name();
            if !converged || flood {
                continue;
            }
            let z = SectionState::from_array(std::array::from_fn(|k| st[k].value(i)));
            let f = if form.is_valid(i) && form.value(i) == "isolated" {
                Formulation::Isolated
            } else {
                Formulation::Family
            };
            match out.last_mut() {
                Some((last, v)) if *last == id => v.push((z, f)),
                _ => out.push((id, vec![(z, f)])),
            }
        }
    }
    for (_, v) in &mut out {
        v.shrink_to_fit();
    }
    Ok(out)
}

/// The tallies of a part's rows (as `analysis` counts them while
/// computing): per point, a gait or the failure label (`failure_reason`,
/// else `status`).
fn counts_of(batches: &[RecordBatch]) -> Result<Counts, SweepError> {
    let mut c = Counts::default();
    let mut last: Option<u64> = None;
    let mut counted_stable = false;
    for b in batches {
        let ids = column::<Int64Array>(b, "point_id")?;
        let n = column::<Int64Array>(b, "n_gaits")?;
        let stable = column::<BooleanArray>(b, "stable")?;
        let status = column::<StringArray>(b, "status")?;
        let reason = column::<StringArray>(b, "failure_reason")?;
        for i in 0..b.num_rows() {
            let id = ids.value(i) as u64;
            if last != Some(id) {
                last = Some(id);
                counted_stable = false;
                c.points += 1;
                match n.value(i) {
                    0 => {
                        let label = if reason.is_valid(i) { reason.value(i) } else { status.value(i) };
                        *c.failed.entry(label.to_string()).or_default() += 1;
                    }
                    k => {
                        c.ok += 1;
                        c.several_gaits += u64::from(k > 1);
                    }
                }
            }
            // A point is stable when any of its rows is.
            if !counted_stable && stable.is_valid(i) && stable.value(i) {
                counted_stable = true;
                c.stable += 1;
            }
        }
    }
    Ok(c)
}

/// Runs the flood fill over the finished parts in `dir` and rewrites the
/// parts that gain gaits; `manifest` (of the unsharded run) gets the new
/// tallies and the stats. Does nothing for other analyses.
pub fn flood_fill(
    plan: &Plan<'_>,
    dir: &Path,
    manifest: &mut Manifest,
    metadata: &(dyn Fn(u64) -> Vec<KeyValue> + Sync),
) -> Result<Option<FloodStats>, SweepError> {
    let spec = plan.spec();
    let Analysis::FixedPoints { options, search, branches, robustness, .. } = &spec.analysis else {
        return Ok(None);
    };
    if !spec.analysis.wants_flood() {
        return Ok(None);
    }
    let sopts = SearchOptions {
        fixed_point: *options,
        grid_starts: 0,
        grid_starts_isolated: 0,
        drift: false,
        walk: false,
        ..**search
    };
    // The base: each part's columns are read, reduced to its gaits and
    // dropped (memory grows with the gaits, not with the points).
    let parts: Vec<(u64, String)> = manifest.parts.iter().map(|r| (r.part, r.file.clone())).collect();
    let base: Vec<Vec<(u64, Vec<Gait>)>> = parts
        .par_iter()
        .with_max_len(1)
        .map(|(_, f)| base_gaits(&output::read_part(&dir.join(f), Some(&BASE_COLUMNS))?))
        .collect::<Result<_, _>>()?;
    let mut gaits: BTreeMap<u64, Vec<Gait>> = base.into_iter().flatten().collect();
    let mut stats = FloodStats::default();
    let mut gained: BTreeMap<u64, Outcome<GaitSearch>> = BTreeMap::new();
    let mut fresh: BTreeSet<u64> = gaits.keys().copied().collect();
    while !fresh.is_empty() {
        // Points without a gait next to a point that gained one last pass.
        let mut todo: BTreeSet<u64> = BTreeSet::new();
        for &id in &fresh {
            // Every grid point has a row: the fill runs once every part is done.
            for nb in plan.grid_neighbours(id) {
                if !gaits.contains_key(&nb) {
                    todo.insert(nb);
                }
            }
        }
        if todo.is_empty() {
            break;
        }
        stats.passes += 1;
        stats.retried += todo.len() as u64;
        let todo: Vec<u64> = todo.into_iter().collect();
        // Boxed: most retries find nothing, and a search is a few kB.
        let results: Vec<Option<Box<GaitSearch>>> = todo
            .par_iter()
            .with_max_len(1) // a task per retry (retries differ in cost)
            .map(|&id| {
                let pt = plan.point(id);
                let mut seeds: Vec<(SeedSource, SectionState)> = Vec::new();
                for nb in plan.grid_neighbours(id) {
                    if !fresh.contains(&nb) {
                        continue;
                    }
                    for (z, f) in gaits.get(&nb).map(Vec::as_slice).unwrap_or(&[]) {
                        let z = if *f == Formulation::Family { SectionState { vx: pt.speed, ..*z } } else { *z };
                        if !seeds.iter().any(|(_, s)| *s == z) {
                            seeds.push((SeedSource::Flood, z));
                        }
                    }
                }
                // A retry that finds nothing, is refused or panics keeps
                // the first pass's row.
                match analysis::guarded(|| search_gaits(&pt.params, pt.speed, &seeds, &sopts)) {
                    Outcome::Done(s) if !s.gaits.is_empty() => Some(Box::new(s)),
                    _ => None,
                }
            })
            .collect();
        let mut next = BTreeSet::new();
        for (id, r) in todo.into_iter().zip(results) {
            if let Some(s) = r {
                gaits.insert(id, s.gaits.iter().map(|g| (g.fixed_point.z, g.fixed_point.formulation)).collect());
                gained.insert(id, Outcome::Done(*s));
                next.insert(id);
            }
        }
        fresh = next;
    }
    stats.gained = gained.len() as u64;
    // Rewrite the parts that hold a point that gained gaits (a part's
    // points are a contiguous range of ids).
    let rewrites: Vec<(usize, Vec<u64>)> = parts
        .iter()
        .enumerate()
        .filter_map(|(k, &(p, _))| {
            let ids: Vec<u64> = gained.range(plan.part_points(p)).map(|(&id, _)| id).collect();
            (!ids.is_empty()).then_some((k, ids))
        })
        .collect();
    let records: Vec<(usize, output::PartRecord)> = rewrites
        .par_iter()
        .with_max_len(1) // a task per part rewritten
        .map(|(k, ids)| {
            let whole = output::read_part(&dir.join(&parts[*k].1), None)?;
            let sim = analysis::walk_sim(options);
            let rob = robustness.as_ref().map(|r| (r, &sim));
            let batches = replace_rows(plan, &whole, ids, &gained, *branches, rob)?;
            let counts = counts_of(&batches)?;
            let (p, file) = &parts[*k];
            let mut kv = metadata(*p);
            kv.push(KeyValue::new("fmch.flood_points".to_string(), ids.len().to_string()));
            output::write_part_atomic(dir, file, &batches, kv)?;
            let rows = batches.iter().map(|b| b.num_rows() as u64).sum();
            Ok((*k, output::PartRecord::of_file(dir, *p, file.clone(), counts, rows)?))
        })
        .collect::<Result<_, SweepError>>()?;
    for (k, record) in records {
        manifest.parts[k] = record;
    }
    manifest.flood = Some(stats);
    Ok(Some(stats))
}

/// The batches of a part with the rows of each point in `ids` replaced by
/// the rows of its gained gaits.
fn replace_rows(
    plan: &Plan<'_>,
    batches: &[RecordBatch],
    ids: &[u64],
    gained: &BTreeMap<u64, Outcome<GaitSearch>>,
    branches: Branches,
    robustness: Option<(&crate::basin::Robustness, &fmch_model::SimOptions)>,
) -> Result<Vec<RecordBatch>, SweepError> {
    let mut out = Vec::new();
    for b in batches {
        let col = column::<Int64Array>(b, "point_id")?;
        let mut start = 0;
        let mut i = 0;
        while i < b.num_rows() {
            let id = col.value(i) as u64;
            if ids.binary_search(&id).is_err() {
                i += 1;
                continue;
            }
            if i > start {
                out.push(b.slice(start, i - start));
            }
            let mut end = i;
            while end < b.num_rows() && col.value(end) as u64 == id {
                end += 1;
            }
            let mut t = TableBuilder::new(analysis::columns(&plan.spec().analysis));
            let mut counts = Counts::default();
            analysis::point_rows(&mut t, &plan.point(id), &gained[&id], branches, robustness, &mut counts);
            out.push(t.finish()?);
            start = end;
            i = end;
        }
        if start < b.num_rows() {
            out.push(b.slice(start, b.num_rows() - start));
        }
    }
    Ok(out)
}
