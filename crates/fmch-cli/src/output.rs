//! Writing results: standard output, atomic file replacement and the
//! trajectory Parquet table.

use crate::error::user;
use crate::simulate::{RunSetup, phase_name};
use anyhow::Context;
use arrow_array::RecordBatch;
use fmch_model::{LegSample, TrajectoryPoint, Walk};
use fmch_sweep::row_struct;
use fmch_sweep::rows::RowBuilder;
use parquet::file::metadata::KeyValue;
use std::io::Write;
use std::path::{Path, PathBuf};

/// A JSON number, or null when not finite (JSON has no NaN).
pub fn json_num(x: f64) -> serde_json::Value {
    if x.is_finite() { serde_json::json!(x) } else { serde_json::Value::Null }
}

/// Prints to standard output; a closed pipe (`fmch simulate | head`) is
/// not an error.
pub fn print_stdout(text: &str) {
    let mut out = std::io::stdout().lock();
    let _ = out.write_all(text.as_bytes()).and_then(|()| out.flush());
}

/// Checks before any work that an output path can be written: its
/// directory exists and its extension is one of `exts` (case-insensitive).
pub fn check_output_path(path: &Path, flag: &str, exts: &[&str]) -> anyhow::Result<()> {
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    if !ext.as_deref().is_some_and(|e| exts.contains(&e)) {
        return Err(user(format!(
            "invalid value for {flag}: `{}`: the file name must end in .{}",
            path.display(),
            exts.join(" or .")
        )));
    }
    if path.file_name().is_none() {
        return Err(user(format!("invalid value for {flag}: `{}` is not a file name", path.display())));
    }
    let dir = parent_dir(path);
    if !dir.is_dir() {
        return Err(user(format!("invalid value for {flag}: directory `{}` does not exist", dir.display())));
    }
    if path.is_dir() {
        return Err(user(format!("invalid value for {flag}: `{}` is a directory", path.display())));
    }
    Ok(())
}

fn parent_dir(path: &Path) -> PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// A temporary name next to `path` that keeps its extension (image
/// encoders pick the format from it): `dir/name.tmp-<pid>.ext`.
fn temp_path(path: &Path) -> PathBuf {
    let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let ext = path.extension().map(|s| s.to_string_lossy().into_owned());
    let name = match ext {
        Some(ext) => format!(".{stem}.tmp-{}.{ext}", std::process::id()),
        None => format!(".{stem}.tmp-{}", std::process::id()),
    };
    parent_dir(path).join(name)
}

/// Removes the temporary files an earlier, killed write of `path` left
/// (`.<stem>.tmp-<pid>.<ext>` of a process that is gone), saying so on
/// stderr.
fn remove_stale_temps(path: &Path) {
    let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let ext = path.extension().map(|s| format!(".{}", s.to_string_lossy())).unwrap_or_default();
    let prefix = format!(".{stem}.tmp-");
    let Ok(entries) = std::fs::read_dir(parent_dir(path)) else { return };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let Some(pid) = name.strip_prefix(&prefix).and_then(|r| r.strip_suffix(&ext)) else { continue };
        let Ok(pid) = pid.parse::<u32>() else { continue };
        if pid != std::process::id()
            && !fmch_sweep::output::process_alive(pid)
            && e.path().is_file()
            && std::fs::remove_file(e.path()).is_ok()
        {
            eprintln!("removed `{}`, left by an earlier run that was killed while writing", e.path().display());
        }
    }
}

/// Writes a file through the tool's one atomic-write helper
/// ([`fmch_sweep::output::write_file_atomic`]: temporary file in the same
/// folder, fsync, rename, fsync of the folder), so an existing file is never
/// left truncated.
pub fn write_atomically(path: &Path, write: impl FnOnce(&Path) -> anyhow::Result<()>) -> anyhow::Result<()> {
    remove_stale_temps(path);
    let io = |action: &str, p: &Path, e: std::io::Error| anyhow::anyhow!("cannot {action} `{}`: {e}", p.display());
    fmch_sweep::output::write_file_atomic(path, &temp_path(path), write, io)
}

row_struct! {
    /// One sample of the `fmch simulate --out` trajectory table (columns
    /// documented in the README; each unit in the Arrow field metadata
    /// `unit`).
    #[derive(Debug, Clone, PartialEq)]
    pub struct TrajectoryRow {
        /// Time since the initial mid-stance.
        pub t: f64 [unit "s"],
        /// Step number, from 0.
        pub step: usize [unit "-"],
        /// Phase: single_support_a, double_support or single_support_b.
        pub phase: &'static str [unit "-"],
        /// CoM horizontal position.
        pub x: f64 [unit "m"],
        /// CoM height.
        pub y: f64 [unit "m"],
        /// Trunk angle from the horizontal.
        pub phi: f64 [unit "rad"],
        /// CoM horizontal velocity.
        pub vx: f64 [unit "m/s"],
        /// CoM vertical velocity.
        pub vy: f64 [unit "m/s"],
        /// Trunk angular velocity.
        pub dphi: f64 [unit "rad/s"],
        /// Hip horizontal position.
        pub x_h: f64 [unit "m"],
        /// Hip height.
        pub y_h: f64 [unit "m"],
        /// Leg 1 (the stance leg at the initial mid-stance) is on the ground.
        pub leg1_contact: bool [unit "-"],
        /// Leg 1: foot position; null in the air.
        pub leg1_foot_x: Option<f64> [unit "m"],
        /// Leg 1: length, foot to hip; null in the air.
        pub leg1_length: Option<f64> [unit "m"],
        /// Leg 1: spring force, compression positive; 0 in the air.
        pub leg1_force: f64 [unit "N"],
        /// Leg 1: hip angle theta - phi; null in the air.
        pub leg1_psi: Option<f64> [unit "rad"],
        /// Leg 1: hip torque on the trunk; 0 in the air.
        pub leg1_torque: f64 [unit "N m"],
        /// Leg 1: horizontal ground reaction force; 0 in the air.
        pub leg1_grf_x: f64 [unit "N"],
        /// Leg 1: vertical ground reaction force; 0 in the air.
        pub leg1_grf_y: f64 [unit "N"],
        /// Leg 1: power of the hip actuator; 0 in the air.
        pub leg1_hip_power: f64 [unit "W"],
        /// Leg 2 (the other leg) is on the ground.
        pub leg2_contact: bool [unit "-"],
        /// Leg 2: foot position; null in the air.
        pub leg2_foot_x: Option<f64> [unit "m"],
        /// Leg 2: length, foot to hip; null in the air.
        pub leg2_length: Option<f64> [unit "m"],
        /// Leg 2: spring force, compression positive; 0 in the air.
        pub leg2_force: f64 [unit "N"],
        /// Leg 2: hip angle theta - phi; null in the air.
        pub leg2_psi: Option<f64> [unit "rad"],
        /// Leg 2: hip torque on the trunk; 0 in the air.
        pub leg2_torque: f64 [unit "N m"],
        /// Leg 2: horizontal ground reaction force; 0 in the air.
        pub leg2_grf_x: f64 [unit "N"],
        /// Leg 2: vertical ground reaction force; 0 in the air.
        pub leg2_grf_y: f64 [unit "N"],
        /// Leg 2: power of the hip actuator; 0 in the air.
        pub leg2_hip_power: f64 [unit "W"],
        /// leg1_torque + leg2_torque.
        pub torque_total: f64 [unit "N m"],
    }
}

impl TrajectoryRow {
    /// The row of a sample (the geometric leg columns are null in the air).
    pub fn new(p: &TrajectoryPoint) -> Self {
        let [l1, l2] = &p.legs;
        let geometric = |l: &LegSample, v: f64| l.contact.then_some(v);
        Self {
            t: p.t,
            step: p.step,
            phase: phase_name(p.phase),
            x: p.q.x,
            y: p.q.y,
            phi: p.q.phi,
            vx: p.q.vx,
            vy: p.q.vy,
            dphi: p.q.dphi,
            x_h: p.hip.x,
            y_h: p.hip.y,
            leg1_contact: l1.contact,
            leg1_foot_x: geometric(l1, l1.foot_x),
            leg1_length: geometric(l1, l1.length),
            leg1_force: l1.force,
            leg1_psi: geometric(l1, l1.psi),
            leg1_torque: l1.torque,
            leg1_grf_x: l1.grf_x,
            leg1_grf_y: l1.grf_y,
            leg1_hip_power: l1.hip_power,
            leg2_contact: l2.contact,
            leg2_foot_x: geometric(l2, l2.foot_x),
            leg2_length: geometric(l2, l2.length),
            leg2_force: l2.force,
            leg2_psi: geometric(l2, l2.psi),
            leg2_torque: l2.torque,
            leg2_grf_x: l2.grf_x,
            leg2_grf_y: l2.grf_y,
            leg2_hip_power: l2.hip_power,
            torque_total: l1.torque + l2.torque,
        }
    }
}

/// The trajectory as an Arrow record batch of [`TrajectoryRow`]s.
pub fn trajectory_batch(points: &[TrajectoryPoint]) -> anyhow::Result<RecordBatch> {
    let mut b = RowBuilder::<TrajectoryRow>::with_capacity(points.len());
    for p in points {
        b.push(&TrajectoryRow::new(p));
    }
    b.finish().context("building the trajectory table")
}

/// The Parquet key-value metadata of a simulate run.
pub fn run_metadata(setup: &RunSetup, w: &Walk) -> anyhow::Result<Vec<KeyValue>> {
    let failure = w.failure.as_ref().map(|(i, f)| {
        serde_json::json!({ "step": i, "reason": f.reason.name(), "phase": phase_name(f.phase), "t_in_step": f.t })
    });
    let kv = |k: &str, v: String| KeyValue::new(format!("fmch.{k}"), v);
    Ok(vec![
        kv("tool", "fmch simulate".into()),
        kv("version", env!("CARGO_PKG_VERSION").into()),
        kv("params", serde_json::to_string(&setup.params)?),
        kv("initial", serde_json::to_string(&setup.z0)?),
        kv("options", serde_json::to_string(&setup.opts)?),
        kv("dt", setup.dt.to_string()),
        kv("steps_requested", setup.steps.to_string()),
        kv("steps_completed", w.steps.len().to_string()),
        kv("failure", serde_json::to_string(&failure)?),
        kv("stats", serde_json::to_string(&w.stats)?),
    ])
}

/// Writes one record batch to a Parquet file with the tool's one Parquet
/// writer ([`fmch_sweep::output::write_parquet_file`]), atomically, with
/// key-value metadata.
pub fn write_batch_parquet(path: &Path, batch: &RecordBatch, metadata: Vec<KeyValue>) -> anyhow::Result<()> {
    write_atomically(path, |tmp| {
        let batches = std::iter::once(Ok(batch.clone()));
        fmch_sweep::output::write_parquet_file(tmp, batch.schema(), metadata, batches).map_err(anyhow::Error::new)
    })
    .with_context(|| format!("writing `{}`", path.display()))
}

/// Helpers for the typed-row tests: a scratch file and reading a Parquet
/// file back with parquet's Arrow reader.
#[cfg(test)]
pub(crate) mod test_support {
    use arrow_array::{Array, BooleanArray, Float64Array, Int64Array, RecordBatch, StringArray};
    use arrow_schema::{DataType, SchemaRef};
    use fmch_sweep::rows::Row;
    use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
    use std::path::{Path, PathBuf};

    /// A file name in the system's temporary folder, removed on drop.
    pub struct Scratch(pub PathBuf);

    impl Scratch {
        pub fn new(name: &str) -> Self {
            Self(std::env::temp_dir().join(format!("fmch-typed-rows-{}-{name}.parquet", std::process::id())))
        }
    }

    impl Drop for Scratch {
        fn drop(&mut self) {
            let _ = std::fs::remove_file(&self.0);
        }
    }

    /// The Arrow schema the file holds and its rows.
    pub fn read_back(path: &Path) -> (SchemaRef, Vec<RecordBatch>) {
        let b = ParquetRecordBatchReaderBuilder::try_new(std::fs::File::open(path).unwrap()).unwrap();
        let schema = b.schema().clone();
        (schema, b.build().unwrap().collect::<Result<_, _>>().unwrap())
    }

    /// Checks that the file's columns are `R`'s declared schema (names,
    /// types, nullability, field metadata) and the list `want` (name,
    /// type, nullable), which spells the file format out independently of
    /// the struct.
    pub fn assert_schema<R: Row>(file: &SchemaRef, want: &[(String, DataType, bool)]) {
        assert_eq!(file.fields(), R::schema().fields(), "the file's columns are not the row struct's");
        assert_columns(file, want);
    }

    /// Checks that the file's columns are `want` (name, type, nullable) and
    /// that each carries its unit in the field metadata `unit`.
    pub fn assert_columns(file: &SchemaRef, want: &[(String, DataType, bool)]) {
        let got: Vec<(String, DataType, bool)> =
            file.fields().iter().map(|f| (f.name().clone(), f.data_type().clone(), f.is_nullable())).collect();
        assert_eq!(got, want);
        for f in file.fields() {
            assert!(f.metadata().get("unit").is_some_and(|u| !u.is_empty()), "column {} has no unit", f.name());
        }
    }

    /// The float values of every Float64 column that are NaN or infinite
    /// (none in a table: a missing value is null), as `(column, row)`.
    pub fn non_finite(batches: &[RecordBatch]) -> Vec<(String, usize)> {
        let mut bad = Vec::new();
        let mut offset = 0;
        for b in batches {
            for (field, col) in b.schema().fields().iter().zip(b.columns()) {
                if let Some(x) = col.as_any().downcast_ref::<Float64Array>() {
                    let rows = (0..x.len()).filter(|&i| x.is_valid(i) && !x.value(i).is_finite());
                    bad.extend(rows.map(|i| (field.name().clone(), offset + i)));
                }
            }
            offset += b.num_rows();
        }
        bad
    }

    /// Column `name` of the batches as optional floats (booleans as 0/1,
    /// integers converted): one comparable form for every column but
    /// strings.
    pub fn numbers(batches: &[RecordBatch], name: &str) -> Vec<Option<f64>> {
        batches.iter().flat_map(|b| batch_numbers(b, name)).collect()
    }

    fn batch_numbers(b: &RecordBatch, name: &str) -> Vec<Option<f64>> {
        let a = b.column_by_name(name).unwrap_or_else(|| panic!("column {name}"));
        let any = a.as_any();
        (0..a.len())
            .map(|i| {
                a.is_valid(i).then(|| {
                    if let Some(x) = any.downcast_ref::<Float64Array>() {
                        x.value(i)
                    } else if let Some(x) = any.downcast_ref::<Int64Array>() {
                        x.value(i) as f64
                    } else if let Some(x) = any.downcast_ref::<BooleanArray>() {
                        f64::from(u8::from(x.value(i)))
                    } else {
                        panic!("column {name} is not numeric")
                    }
                })
            })
            .collect()
    }

    /// Column `name` of the batches as strings.
    pub fn strings(batches: &[RecordBatch], name: &str) -> Vec<String> {
        let col =
            |b: &RecordBatch| b.column_by_name(name).unwrap().as_any().downcast_ref::<StringArray>().unwrap().clone();
        batches
            .iter()
            .flat_map(|b| {
                let a = col(b);
                (0..a.len()).map(move |i| a.value(i).to_string())
            })
            .collect()
    }

    /// Checks the README's column table of the section `heading` against
    /// row struct `R`: the table's names (`leg{1,2}_psi` and `mult{1..5}_re`
    /// expanded) are exactly `R`'s columns, and each has `R`'s type, its
    /// nullability (the type cell says `null`) and its unit (one unit for
    /// every name of a row, or one per name; `–` is `-`; `unit_words` maps
    /// a word unit of the README to the declared one).
    pub fn assert_readme_table<R: Row>(heading: &str, unit_words: &[(&str, &str)]) {
        let readme = include_str!("../../../README.md");
        let start = readme.find(heading).unwrap_or_else(|| panic!("README section {heading}"));
        let section = &readme[start + heading.len()..];
        let header = "| column | type | unit | meaning |";
        let table = &section[section.find(header).unwrap_or_else(|| panic!("a column table after {heading}"))..];
        let mut got = std::collections::BTreeMap::new();
        for line in table.lines().take_while(|l| l.starts_with('|')).filter(|l| l.starts_with("| `")) {
            let cells: Vec<&str> = line.split('|').map(str::trim).collect();
            let names: Vec<String> = cells[1].split(", ").flat_map(|n| expand(n.trim_matches('`'))).collect();
            let units: Vec<&str> = cells[3].split(", ").collect();
            for (k, name) in names.iter().enumerate() {
                let unit = if units.len() == names.len() { units[k] } else { cells[3] };
                let unit = unit_words.iter().find(|w| w.0 == unit).map_or(unit, |w| w.1);
                let unit = if unit == "–" { "-" } else { unit };
                let kind = cells[2].split(',').next().unwrap_or_default().to_string();
                let prev = got.insert(name.clone(), (kind, cells[2].contains("null"), unit.to_string()));
                assert!(prev.is_none(), "{name} listed twice");
            }
        }
        let want: std::collections::BTreeMap<String, (String, bool, String)> = R::FIELDS
            .iter()
            .map(|f| (f.name.to_string(), (f.kind.name().to_string(), f.nullable, f.unit.to_string())))
            .collect();
        assert_eq!(got, want, "README {heading}: (type, nullable, unit) per column");
    }

    /// `leg{1,2}_x` -> `leg1_x`, `leg2_x`; `mult{1..5}_re` -> `mult1_re` ...
    fn expand(name: &str) -> Vec<String> {
        let (Some(a), Some(b)) = (name.find('{'), name.find('}')) else { return vec![name.to_string()] };
        let (head, inner, tail) = (&name[..a], &name[a + 1..b], &name[b + 1..]);
        let items: Vec<String> = match inner.split_once("..") {
            Some((lo, hi)) => (lo.parse::<u32>().unwrap()..=hi.parse().unwrap()).map(|k| k.to_string()).collect(),
            None => inner.split(',').map(str::to_string).collect(),
        };
        items.iter().map(|i| format!("{head}{i}{tail}")).collect()
    }

    /// `(name, type, nullable)` for each of the space-separated `names`.
    pub fn cols(names: &str, t: DataType, nullable: bool) -> Vec<(String, DataType, bool)> {
        names.split_whitespace().map(|n| (n.to_string(), t.clone(), nullable)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::test_support::{
        Scratch, assert_readme_table, assert_schema, cols, non_finite, numbers, read_back, strings,
    };
    use super::*;
    use arrow_schema::DataType::{Boolean, Float64, Int64, Utf8};
    use fmch_model::{Model, Params, SectionState, SimOptions, TrajectoryRecorder, walk};
    use fmch_sweep::output::ParquetStream;
    use fmch_sweep::rows::Row as _;

    /// The trajectory file, written as `simulate --out` writes it (the
    /// stream, in two batches), has the declared columns, and every column
    /// holds its quantity of the samples.
    #[test]
    fn the_trajectory_file_is_the_row_struct() {
        let p = Params::default();
        let mut rec = TrajectoryRecorder::new(Model::new(&p), 0.01);
        walk(&p, &SimOptions::default(), &SectionState::default(), 2, &mut rec).unwrap();
        let points = rec.points;
        assert!(points.iter().any(|q| !q.legs[1].contact) && points.iter().any(|q| q.legs[1].contact));
        let file = Scratch::new("trajectory");
        let mut stream = ParquetStream::create(&file.0, TrajectoryRow::schema(), vec![]).unwrap();
        let half = points.len() / 2;
        for chunk in [&points[..half], &points[half..]] {
            stream.write(&trajectory_batch(chunk).unwrap()).unwrap();
        }
        stream.finish(vec![]).unwrap();

        let (schema, batches) = read_back(&file.0);
        let mut want = cols("t", Float64, false);
        want.extend(cols("step", Int64, false));
        want.extend(cols("phase", Utf8, false));
        want.extend(cols("x y phi vx vy dphi x_h y_h", Float64, false));
        for leg in ["leg1", "leg2"] {
            let c = |n: &str| format!("{leg}_{n}");
            want.push((c("contact"), Boolean, false));
            for (n, nullable) in [
                ("foot_x", true),
                ("length", true),
                ("force", false),
                ("psi", true),
                ("torque", false),
                ("grf_x", false),
                ("grf_y", false),
                ("hip_power", false),
            ] {
                want.push((c(n), Float64, nullable));
            }
        }
        want.extend(cols("torque_total", Float64, false));
        assert_schema::<TrajectoryRow>(&schema, &want);
        let unit = |n: &str| schema.field_with_name(n).unwrap().metadata()["unit"].clone();
        assert_eq!([unit("t"), unit("step"), unit("dphi"), unit("leg2_torque")], ["s", "-", "rad/s", "N m"]);
        assert_eq!([unit("leg1_hip_power"), unit("leg1_grf_y"), unit("leg2_psi")], ["W", "N", "rad"]);

        assert_eq!(batches.iter().map(RecordBatch::num_rows).sum::<usize>(), points.len());
        let phases: Vec<String> = points.iter().map(|q| phase_name(q.phase).to_string()).collect();
        assert_eq!(strings(&batches, "phase"), phases);
        let check = |name: &str, f: &dyn Fn(&TrajectoryPoint) -> Option<f64>| {
            let want: Vec<Option<f64>> = points.iter().map(f).collect();
            assert_eq!(numbers(&batches, name), want, "column {name}");
        };
        check("t", &|q| Some(q.t));
        check("step", &|q| Some(q.step as f64));
        check("x", &|q| Some(q.q.x));
        check("y", &|q| Some(q.q.y));
        check("phi", &|q| Some(q.q.phi));
        check("vx", &|q| Some(q.q.vx));
        check("vy", &|q| Some(q.q.vy));
        check("dphi", &|q| Some(q.q.dphi));
        check("x_h", &|q| Some(q.hip.x));
        check("y_h", &|q| Some(q.hip.y));
        for k in 0..2 {
            let c = |n: &str| format!("leg{}_{n}", k + 1);
            let on = |q: &TrajectoryPoint, v: f64| q.legs[k].contact.then_some(v);
            check(&c("contact"), &|q| Some(f64::from(u8::from(q.legs[k].contact))));
            check(&c("foot_x"), &|q| on(q, q.legs[k].foot_x));
            check(&c("length"), &|q| on(q, q.legs[k].length));
            check(&c("force"), &|q| Some(q.legs[k].force));
            check(&c("psi"), &|q| on(q, q.legs[k].psi));
            check(&c("torque"), &|q| Some(q.legs[k].torque));
            check(&c("grf_x"), &|q| Some(q.legs[k].grf_x));
            check(&c("grf_y"), &|q| Some(q.legs[k].grf_y));
            check(&c("hip_power"), &|q| Some(q.legs[k].hip_power));
        }
        check("torque_total", &|q| Some(q.legs[0].torque + q.legs[1].torque));
    }

    /// The README's trajectory column table lists every column with the
    /// file's type, nullability and unit.
    #[test]
    fn the_readme_trajectory_table_is_the_row_struct() {
        assert_readme_table::<TrajectoryRow>("### Trajectories (`fmch simulate --out`)", &[]);
    }

    /// A walk that fails: its samples up to the failure are in the file and
    /// no float column holds NaN or an infinity; the geometry of a leg in
    /// the air (NaN in [`fmch_model::LegSample`]) is null, exactly where the
    /// leg is not in contact.
    #[test]
    fn a_failed_walk_has_nulls_and_no_nan() {
        let p = Params::default();
        // Starting far above the Table II speed: the stance leg unloads in
        // the second step (flight), in the middle of a phase.
        let z0 = SectionState { vx: 1.8, ..SectionState::default() };
        let mut rec = TrajectoryRecorder::new(Model::new(&p), 0.005);
        let w = walk(&p, &SimOptions::default(), &z0, 10, &mut rec).unwrap();
        let (failed_step, f) = w.failure.expect("the fast walk fails");
        assert_eq!((failed_step, f.reason), (1, fmch_model::FailureReason::Flight));
        let points = rec.points;
        assert!(points.iter().any(|q| q.step == failed_step), "samples of the failed step");
        // The recorder's air values are NaN, which the file must not hold.
        assert!(points.iter().any(|q| !q.legs[1].contact && q.legs[1].psi.is_nan()));
        let file = Scratch::new("failed-walk");
        write_batch_parquet(&file.0, &trajectory_batch(&points).unwrap(), vec![]).unwrap();
        let (_, batches) = read_back(&file.0);
        assert_eq!(non_finite(&batches), vec![]);
        for leg in 0..2 {
            let contact: Vec<bool> = points.iter().map(|q| q.legs[leg].contact).collect();
            assert!(contact.iter().any(|c| !c), "leg {} is in the air at some sample", leg + 1);
            for col in ["foot_x", "length", "psi"] {
                let name = format!("leg{}_{col}", leg + 1);
                let null: Vec<bool> = numbers(&batches, &name).iter().map(Option::is_none).collect();
                let air: Vec<bool> = contact.iter().map(|c| !c).collect();
                assert_eq!(null, air, "{name} is null exactly in the air");
            }
        }
    }
}
