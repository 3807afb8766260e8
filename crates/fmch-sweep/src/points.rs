//! `_points.parquet`: one row per point of a finished `fixed-points` sweep.
//!
//! The part files have one row per point *and gait* (a point with three
//! gaits has three rows), which makes "how many points are stable" a
//! `count(DISTINCT point_id)` question. The points file answers it with a
//! `count(*)`: per point its identity, parameters and grid indices (the
//! same prefix columns as the parts), the number of gaits and of stable
//! ones, the best gait (smallest largest nontrivial multiplier) and, for a
//! point without a gait, its status and failure reason.
//!
//! It is written by an unsharded run once every part is done (after the
//! flood fill), streamed part by part, and rewritten whenever a run changes
//! a part; its name starts with `_`, so pandas and pyarrow, which skip such
//! files, read the folder as the parts alone.

use crate::analysis::write_prefix;
use crate::error::SweepError;
use crate::output::{self, Manifest, column};
use crate::plan::Plan;
use crate::rows::Row as _;
use crate::table::{self, TableBuilder};
use arrow_array::{Array, BooleanArray, Float64Array, Int64Array, RecordBatch, StringArray};
use parquet::file::metadata::KeyValue;
use std::path::Path;

/// The file name.
pub const POINTS_FILE: &str = "_points.parquet";

const COLUMNS: [&str; 8] =
    ["point_id", "status", "gait", "n_gaits", "stable", "max_nontrivial", "seed", "failure_reason"];

/// One point's summary, accumulated over its rows.
#[derive(Default)]
struct Acc {
    id: Option<u64>,
    status: String,
    n_gaits: u64,
    n_stable: u64,
    best: Option<(f64, i64, Option<String>)>,
    failure: Option<String>,
}

crate::row_struct! {
    /// The columns of `_points.parquet` after the point's identity,
    /// parameters and grid indices (the prefix of every table).
    #[derive(Debug, Clone, PartialEq)]
    pub struct PointsRow {
        /// converged (at least one gait), else the status of the point's failure row (exhausted, no_step,
        /// invalid_params, internal_error)
        pub status: String [unit "-"],
        /// distinct gaits found at the point
        pub n_gaits: u64 [unit "-"],
        /// of them, stable
        pub n_stable: u64 [unit "-"],
        /// any gait of the point is stable; null when it has none
        pub stable: Option<bool> [unit "-"],
        /// the `gait` index (in the part files) of the gait with the smallest max_nontrivial; null when none
        pub best_gait: Option<i64> [unit "-"],
        /// max_nontrivial of that gait
        pub best_max_nontrivial: Option<f64> [unit "-"],
        /// seed of that gait (how the search found it)
        pub best_seed: Option<String> [unit "-"],
        /// no gait: failure_reason of the point's failure row
        pub failure_reason: Option<String> [unit "-"],
    }
}

impl Acc {
    fn flush(&mut self, plan: &Plan<'_>, t: &mut TableBuilder) {
        let Some(id) = self.id.take() else { return };
        let acc = std::mem::take(self);
        let found = acc.n_gaits > 0;
        let (best_max_nontrivial, best_gait, best_seed) = match acc.best {
            Some((worst, gait, seed)) => (Some(worst), Some(gait), seed),
            None => (None, None, None),
        };
        write_prefix(t, &plan.point(id));
        PointsRow {
            status: if found { "converged".to_string() } else { acc.status },
            n_gaits: acc.n_gaits,
            n_stable: acc.n_stable,
            stable: found.then_some(acc.n_stable > 0),
            best_gait,
            best_max_nontrivial,
            best_seed,
            failure_reason: if found { None } else { acc.failure },
        }
        .put(t);
        t.end_row();
    }
}

fn opt_str(a: &StringArray, i: usize) -> Option<String> {
    a.is_valid(i).then(|| a.value(i).to_string())
}

/// The points of one part file.
fn part_points(plan: &Plan<'_>, path: &Path) -> Result<RecordBatch, SweepError> {
    let mut t = TableBuilder::new(table::points_columns());
    let mut acc = Acc::default();
    for b in output::read_part(path, Some(&COLUMNS))? {
        let ids = column::<Int64Array>(&b, "point_id")?;
        let status = column::<StringArray>(&b, "status")?;
        let gait = column::<Int64Array>(&b, "gait")?;
        let stable = column::<BooleanArray>(&b, "stable")?;
        let worst = column::<Float64Array>(&b, "max_nontrivial")?;
        let seed = column::<StringArray>(&b, "seed")?;
        let reason = column::<StringArray>(&b, "failure_reason")?;
        for i in 0..b.num_rows() {
            let id = ids.value(i) as u64;
            if acc.id != Some(id) {
                acc.flush(plan, &mut t);
                acc.id = Some(id);
            }
            if status.value(i) == "converged" {
                acc.n_gaits += 1;
                acc.n_stable += u64::from(stable.is_valid(i) && stable.value(i));
                if worst.is_valid(i) && acc.best.as_ref().is_none_or(|b| worst.value(i) < b.0) {
                    acc.best = Some((worst.value(i), gait.value(i), opt_str(seed, i)));
                }
            } else {
                acc.status = status.value(i).to_string();
                acc.failure = opt_str(reason, i);
            }
        }
    }
    acc.flush(plan, &mut t);
    t.finish()
}

/// Writes `dir/_points.parquet` from the parts `manifest` lists (every
/// part of the sweep, in part order), atomically.
pub fn write_points(plan: &Plan<'_>, dir: &Path, manifest: &Manifest, kv: Vec<KeyValue>) -> Result<(), SweepError> {
    let schema = table::schema(&table::points_columns());
    let batches = manifest.parts.iter().map(|r| part_points(plan, &dir.join(&r.file)));
    output::write_parquet_atomic(dir, POINTS_FILE, schema, kv, batches)
}
