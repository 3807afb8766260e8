//! Writing results: standard output, atomic file replacement and the
//! trajectory Parquet table.

use crate::error::user;
use crate::simulate::{RunSetup, phase_name};
use anyhow::Context;
use arrow_array::{ArrayRef, BooleanArray, Float64Array, Int64Array, RecordBatch, StringArray};
use arrow_schema::{DataType, Field, Schema};
use fmch_model::{TrajectoryPoint, Walk, idx};
use parquet::file::metadata::KeyValue;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;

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

/// A column under construction.
struct Columns {
    fields: Vec<Field>,
    arrays: Vec<ArrayRef>,
}

impl Columns {
    fn f64(&mut self, name: &str, values: impl Iterator<Item = f64>) {
        self.fields.push(Field::new(name, DataType::Float64, false));
        self.arrays.push(Arc::new(Float64Array::from_iter_values(values)));
    }
    fn f64_opt(&mut self, name: &str, values: impl Iterator<Item = Option<f64>>) {
        self.fields.push(Field::new(name, DataType::Float64, true));
        self.arrays.push(Arc::new(values.collect::<Float64Array>()));
    }
}

/// The trajectory as an Arrow record batch (columns documented in
/// the README).
pub fn trajectory_batch(points: &[TrajectoryPoint]) -> anyhow::Result<RecordBatch> {
    let mut c = Columns { fields: Vec::new(), arrays: Vec::new() };
    c.f64("t", points.iter().map(|p| p.t));
    c.fields.push(Field::new("step", DataType::Int64, false));
    c.arrays
        .push(Arc::new(Int64Array::from_iter_values(points.iter().map(|p| i64::try_from(p.step).unwrap_or(i64::MAX)))));
    c.fields.push(Field::new("phase", DataType::Utf8, false));
    c.arrays.push(Arc::new(StringArray::from_iter_values(points.iter().map(|p| phase_name(p.phase)))));
    for (name, k) in
        [("x", idx::X), ("y", idx::Y), ("phi", idx::PHI), ("vx", idx::VX), ("vy", idx::VY), ("dphi", idx::DPHI)]
    {
        c.f64(name, points.iter().map(|p| p.q[k]));
    }
    c.f64("x_h", points.iter().map(|p| p.hip.0));
    c.f64("y_h", points.iter().map(|p| p.hip.1));
    for leg in 0..2 {
        let pre = format!("leg{}_", leg + 1);
        let legs = || points.iter().map(move |p| &p.legs[leg]);
        c.fields.push(Field::new(format!("{pre}contact"), DataType::Boolean, false));
        c.arrays.push(Arc::new(legs().map(|l| Some(l.contact)).collect::<BooleanArray>()));
        let geometric = |v: f64, contact: bool| if contact { Some(v) } else { None };
        c.f64_opt(&format!("{pre}foot_x"), legs().map(|l| geometric(l.foot_x, l.contact)));
        c.f64_opt(&format!("{pre}length"), legs().map(|l| geometric(l.length, l.contact)));
        c.f64(&format!("{pre}force"), legs().map(|l| l.force));
        c.f64_opt(&format!("{pre}psi"), legs().map(|l| geometric(l.psi, l.contact)));
        c.f64(&format!("{pre}torque"), legs().map(|l| l.torque));
        c.f64(&format!("{pre}grf_x"), legs().map(|l| l.grf_x));
        c.f64(&format!("{pre}grf_y"), legs().map(|l| l.grf_y));
        c.f64(&format!("{pre}hip_power"), legs().map(|l| l.hip_power));
    }
    c.f64("torque_total", points.iter().map(|p| p.legs[0].torque + p.legs[1].torque));
    let schema = Arc::new(Schema::new(c.fields));
    RecordBatch::try_new(schema, c.arrays).context("building the trajectory table")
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

/// The schema of the trajectory table (that of [`trajectory_batch`]).
pub fn trajectory_schema() -> arrow_schema::SchemaRef {
    trajectory_batch(&[]).map(|b| b.schema()).unwrap_or_else(|_| Arc::new(arrow_schema::Schema::empty()))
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
