//! End-to-end tests of the sweep engine with the `survival` analysis (it
//! needs only `fmch_model::walk`), on tiny specs so that the suite takes
//! seconds in debug mode.

mod common;
use arrow_array::{Array, BooleanArray, Float64Array, Int64Array, RecordBatch, StringArray};
use arrow_schema::DataType;
use common::Scratch;
use fmch_model::{MetricSet, NoObserver, Params, SectionState, SimOptions, walk_with};
use fmch_sweep::{NoProgress, RunOptions, Shard, Spec, SweepError, run};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};

const TINY: &str = r#"
name = "tiny"
analysis = "survival"
hips = ["fmch", "none"]

[[axis]]
name = "mu"
values = [0.3, 0.34]

[[axis]]
name = "speed"
linspace = { start = 0.9, stop = 1.1, num = 3 }

[survival]
steps = 3

[layout]
chunk_size = 2
chunks_per_part = 2
"#;

/// A fresh, empty folder for one test, removed when it passes.
fn scratch(name: &str) -> Scratch {
    Scratch::new("engine", name)
}

fn opts(out: &Path, threads: usize) -> RunOptions {
    RunOptions { out: out.to_path_buf(), threads: Some(threads), ..Default::default() }
}

/// File name -> bytes of every file in a result folder except manifests.
fn parts(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.ends_with(".parquet") && dir.join(n).is_file())
        .map(|n| (n.clone(), std::fs::read(dir.join(&n)).unwrap()))
        .collect()
}

fn read(path: &Path) -> (Vec<RecordBatch>, BTreeMap<String, String>) {
    let b = ParquetRecordBatchReaderBuilder::try_new(File::open(path).unwrap()).unwrap();
    let kv = b
        .metadata()
        .file_metadata()
        .key_value_metadata()
        .map(|v| v.iter().map(|k| (k.key.clone(), k.value.clone().unwrap_or_default())).collect())
        .unwrap_or_default();
    (b.build().unwrap().map(|r| r.unwrap()).collect(), kv)
}

/// `|P(z) - z|_inf` of the section state in row `i` of `b`: one evaluation
/// of the step map at 1e-10, independent of the solver that found `z`.
fn gait_residual(p: &Params, b: &RecordBatch, i: usize) -> f64 {
    let mut sim = SimOptions::default();
    sim.integrator.rtol = 1e-10;
    sim.integrator.atol = 1e-10;
    let mut map = fmch_poincare::StepMap::new(p, &sim).unwrap();
    let z = SectionState::NAMES.map(|c| f64s(b, c)[i]);
    let next = map.eval(&z).unwrap();
    next.iter().zip(z).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

fn f64s(b: &RecordBatch, name: &str) -> Vec<f64> {
    let a = b.column_by_name(name).unwrap().as_any().downcast_ref::<Float64Array>().unwrap();
    a.iter().map(|v| v.unwrap_or(f64::NAN)).collect()
}
fn i64s(b: &RecordBatch, name: &str) -> Vec<i64> {
    let a = b.column_by_name(name).unwrap().as_any().downcast_ref::<Int64Array>().unwrap();
    a.iter().map(|v| v.unwrap_or(-1)).collect()
}
fn bools(b: &RecordBatch, name: &str) -> Vec<Option<bool>> {
    let a = b.column_by_name(name).unwrap().as_any().downcast_ref::<BooleanArray>().unwrap();
    a.iter().collect()
}
fn strs(b: &RecordBatch, name: &str) -> Vec<Option<String>> {
    let a = b.column_by_name(name).unwrap().as_any().downcast_ref::<StringArray>().unwrap();
    a.iter().map(|v| v.map(str::to_string)).collect()
}

/// The column names of the README's table under `heading`.
fn readme_columns(heading: &str) -> Vec<&'static str> {
    let doc = include_str!("../../../README.md");
    let start = doc.find(heading).expect("README heading");
    doc[start..]
        .lines()
        .skip_while(|l| !l.starts_with("| column"))
        .skip(2)
        .take_while(|l| l.starts_with('|'))
        .map(|l| l.split('`').nth(1).expect("a `name` cell"))
        .collect()
}

#[test]
fn shipped_specs_are_valid() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let p = Spec::from_file(root.join("sweeps/paper-table2.toml")).unwrap();
    // 3 psi0 x 7 k_n x 9 mu x 9 c x 17 speeds, as its header says.
    assert_eq!(p.total_points(), 28_917);
    assert_eq!(fmch_sweep::Plan::new(&p).n_parts(), 69);
    let s = Spec::from_file(root.join("sweeps/stable-region.toml")).unwrap();
    // The counts stated in the spec's header comment.
    assert_eq!(s.total_points(), 1_123_564);
    let plan = fmch_sweep::Plan::new(&s);
    assert_eq!((plan.n_chunks(), plan.n_parts()), (66_092, 2_066));
}

#[test]
fn part_file_reads_back_with_schema_and_values() {
    let out = scratch("readback");
    let spec = Spec::parse("tiny.toml", TINY).unwrap();
    let summary = run(&spec, &opts(&out, 2), &NoProgress).unwrap();
    assert_eq!(summary.counts.points, 12);
    assert_eq!(summary.computed, 12);
    let dir = out.join("tiny");
    let files = parts(&dir);
    // 2 hips x 2 mu lines = 4 lines of 3 speeds, each cut into chunks of
    // 2 + 1 points: 8 chunks, 2 per part.
    assert_eq!(files.len(), 4);
    assert!(files.contains_key("part-000000-000001.parquet"));

    let (batches, kv) = read(&dir.join("part-000000-000001.parquet"));
    assert_eq!(kv["fmch.spec"], TINY);
    assert_eq!(kv["fmch.spec_hash"], spec.hash_hex());
    assert_eq!(kv["fmch.tool_version"], fmch_sweep::TOOL_VERSION);
    assert_eq!(kv["fmch.analysis"], "survival");
    let b = &batches[0];
    // Schema: parameters first, then the analysis columns, as documented.
    let schema = b.schema();
    let names: Vec<&str> = schema.fields().iter().map(|f| f.name().as_str()).collect();
    assert_eq!(&names[..5], &["point_id", "chunk_id", "hip", "leg", "m"]);
    assert_eq!(names[19], "speed");
    // Then the grid index of every variable (in the same order) and of the
    // sample, then the analysis's columns.
    assert_eq!((names[20], names[34], names[35], names[36]), ("i_m", "i_alpha0", "i_speed", "i_sample"));
    assert_eq!(names[37], "status");
    assert_eq!(i64s(b, "i_speed"), vec![0, 1, 2]);
    assert_eq!(i64s(b, "i_mu"), vec![0; 3]);
    assert_eq!(i64s(b, "i_k_n"), vec![-1; 3], "k_n is not an axis: null");
    assert!(names.contains(&"speed_drift_per_step") && names.contains(&"failure_reason"));
    assert_eq!(b.schema().field_with_name("steps_survived").unwrap().data_type(), &DataType::Int64);
    assert_eq!(b.schema().field_with_name("speed").unwrap().metadata()["unit"], "m/s");
    // Chunks 0 and 1: the first line (fmch, mu = 0.3), speeds 0.9, 1.0, 1.1.
    assert_eq!(i64s(b, "point_id"), vec![0, 1, 2]);
    assert_eq!(i64s(b, "chunk_id"), vec![0, 0, 1]);
    assert_eq!(f64s(b, "speed"), vec![0.9, 1.0, 1.1]);
    assert_eq!(f64s(b, "mu"), vec![0.3; 3]);
    assert_eq!(f64s(b, "k_n"), vec![40.0; 3]);
    assert_eq!(strs(b, "hip"), vec![Some("fmch".to_string()); 3]);

    // Values against an independent call of fmch_model::walk_with at point
    // 1 (the event metrics: survival reads no others).
    let p = Params { mu: 0.3, ..Default::default() };
    let z0 = SectionState { vx: 1.0, ..Default::default() };
    let w = walk_with(&p, &SimOptions::default(), &z0, 3, MetricSet::Events, &mut NoObserver).unwrap();
    assert_eq!(i64s(b, "steps_survived")[1], w.steps.len() as i64);
    assert_eq!(f64s(b, "vx")[1], w.last_state(&z0).vx);
    assert_eq!(i64s(b, "rhs_evaluations")[1], w.stats.rhs_evals as i64);
    let status = strs(b, "status")[1].clone().unwrap();
    assert_eq!(status, if w.failure.is_none() { "survived" } else { "failed" });

    // The last part: hip "none", mu = 0.34, the last speed.
    let (batches, _) = read(&dir.join("part-000006-000007.parquet"));
    let b = &batches[0];
    assert_eq!(i64s(b, "point_id"), vec![9, 10, 11]);
    assert_eq!(strs(b, "hip")[2].as_deref(), Some("none"));
    assert_eq!((f64s(b, "mu")[2], f64s(b, "speed")[2]), (0.34, 1.1));
    // A spec copy and a manifest listing every part.
    assert_eq!(std::fs::read_to_string(dir.join("_spec.toml")).unwrap(), TINY);
    let m: fmch_sweep::Manifest =
        serde_json::from_str(&std::fs::read_to_string(dir.join("_manifest.json")).unwrap()).unwrap();
    assert_eq!(m.parts.len(), 4);
    assert_eq!(m.parts.iter().map(|r| r.counts.points).sum::<u64>(), 12);
}

#[test]
fn table_does_not_depend_on_thread_count() {
    let (a, b) = (scratch("threads1"), scratch("threads2"));
    let spec = Spec::parse("tiny.toml", TINY).unwrap();
    run(&spec, &opts(&a, 1), &NoProgress).unwrap();
    run(&spec, &opts(&b, 2), &NoProgress).unwrap();
    let (pa, pb) = (parts(&a.join("tiny")), parts(&b.join("tiny")));
    assert_eq!(pa.keys().collect::<Vec<_>>(), pb.keys().collect::<Vec<_>>());
    assert!(pa == pb, "part files differ between 1 and 2 threads");
    let ma = std::fs::read(a.join("tiny/_manifest.json")).unwrap();
    assert_eq!(ma, std::fs::read(b.join("tiny/_manifest.json")).unwrap());
}

#[test]
fn union_of_shards_equals_a_single_run() {
    let (single, sharded) = (scratch("single"), scratch("sharded"));
    let spec = Spec::parse("tiny.toml", TINY).unwrap();
    run(&spec, &opts(&single, 2), &NoProgress).unwrap();
    let mut points = 0;
    for index in 0..2 {
        let o = RunOptions { shard: Shard { index, count: 2 }, ..opts(&sharded, 1) };
        let s = run(&spec, &o, &NoProgress).unwrap();
        points += s.counts.points;
    }
    assert_eq!(points, 12);
    assert!(parts(&single.join("tiny")) == parts(&sharded.join("tiny")));
    assert!(sharded.join("tiny/_manifest-shard-0-of-2.json").exists());
    assert!(sharded.join("tiny/_manifest-shard-1-of-2.json").exists());
    // A later unsharded run finds everything done.
    let s = run(&spec, &opts(&sharded, 1), &NoProgress).unwrap();
    assert_eq!((s.computed, s.resumed), (0, 12));
}

#[test]
fn resume_after_lost_parts_and_leftover_temp_files() {
    let (full, broken) = (scratch("full"), scratch("broken"));
    let spec = Spec::parse("tiny.toml", TINY).unwrap();
    run(&spec, &opts(&full, 2), &NoProgress).unwrap();
    run(&spec, &opts(&broken, 2), &NoProgress).unwrap();
    let dir = broken.join("tiny");
    // As after a kill: a part lost before its rename, a truncated temporary file.
    std::fs::remove_file(dir.join("part-000002-000003.parquet")).unwrap();
    std::fs::write(dir.join(".part-000002-000003.parquet.tmp"), b"PAR1 truncated").unwrap();
    let s = run(&spec, &opts(&broken, 1), &NoProgress).unwrap();
    assert_eq!((s.computed, s.resumed, s.parts_written), (3, 9, 1));
    assert!(!dir.join(".part-000002-000003.parquet.tmp").exists());
    assert!(parts(&full.join("tiny")) == parts(&dir));
}

/// A run killed after a part file was renamed into place but before its
/// record reached the journal (or a power cut before the journal's last
/// second was synced, `run.rs`'s `JOURNAL_SYNC`) leaves part files that no
/// manifest lists: the next run writes them again, to the same bytes, and
/// the folder equals an uninterrupted run's, manifest included.
#[test]
fn resume_recomputes_parts_the_manifest_does_not_list_yet() {
    let (full, killed) = (scratch("full-unlisted"), scratch("killed-unlisted"));
    let spec = Spec::parse("tiny.toml", TINY).unwrap();
    run(&spec, &opts(&full, 2), &NoProgress).unwrap();
    run(&spec, &opts(&killed, 2), &NoProgress).unwrap();
    let dir = killed.join("tiny");
    let path = dir.join("_manifest.json");
    let mut m = fmch_sweep::Manifest::read(&path).unwrap();
    assert_eq!(m.parts.len(), 4);
    // The manifest as last written before the kill: without the records of
    // parts 1 to 3, whose files are there.
    m.parts.retain(|r| r.part == 0);
    m.write(&dir, "_manifest.json").unwrap();
    let s = run(&spec, &opts(&killed, 1), &NoProgress).unwrap();
    assert_eq!((s.computed, s.resumed, s.parts_written), (9, 3, 3));
    assert!(parts(&full.join("tiny")) == parts(&dir));
    assert_eq!(std::fs::read(&path).unwrap(), std::fs::read(full.join("tiny/_manifest.json")).unwrap());
}

#[test]
fn changed_spec_is_refused_unless_fresh() {
    let out = scratch("changed");
    let spec = Spec::parse("tiny.toml", TINY).unwrap();
    run(&spec, &opts(&out, 2), &NoProgress).unwrap();
    let changed = Spec::parse("tiny.toml", &TINY.replace("steps = 3", "steps = 2")).unwrap();
    let e = run(&changed, &opts(&out, 2), &NoProgress).unwrap_err();
    assert!(matches!(e, SweepError::SpecChanged { .. }), "{e}");
    assert!(e.to_string().contains("--fresh"), "{e}");
    // A comment is not a change.
    let commented = Spec::parse("tiny.toml", &format!("# note\n{TINY}")).unwrap();
    assert_eq!(run(&commented, &opts(&out, 2), &NoProgress).unwrap().resumed, 12);
    // --fresh clears the old results (and only this tool's files).
    std::fs::write(out.join("tiny/notes.txt"), b"mine").unwrap();
    let s = run(&changed, &RunOptions { fresh: true, ..opts(&out, 2) }, &NoProgress).unwrap();
    assert_eq!((s.computed, s.resumed), (12, 0));
    assert!(out.join("tiny/notes.txt").exists());
    let (batches, kv) = read(&out.join("tiny/part-000000-000001.parquet"));
    assert_eq!(kv["fmch.spec_hash"], changed.hash_hex());
    assert!(i64s(&batches[0], "steps_survived").iter().all(|&n| n <= 2));
}

#[test]
fn unwritable_output_folder_is_a_clear_error() {
    let out = scratch("unwritable");
    // A regular file where the folder should be: fails even as root.
    let blocker = out.join("not-a-folder");
    std::fs::write(&blocker, b"x").unwrap();
    let spec = Spec::parse("tiny.toml", TINY).unwrap();
    let e = run(&spec, &opts(&blocker, 1), &NoProgress).unwrap_err();
    assert!(matches!(e, SweepError::Io { action: "create the output folder", .. }), "{e}");
    assert!(e.to_string().contains("not-a-folder"), "{e}");
}

#[test]
fn failed_part_write_leaves_no_partial_file() {
    let out = scratch("failedwrite");
    let spec = Spec::parse("tiny.toml", TINY).unwrap();
    let dir = out.join("tiny");
    std::fs::create_dir_all(&dir).unwrap();
    // A non-empty folder in place of the second part file: its rename fails.
    std::fs::create_dir_all(dir.join("part-000002-000003.parquet/x")).unwrap();
    let e = run(&spec, &opts(&out, 1), &NoProgress).unwrap_err();
    assert!(matches!(e, SweepError::Io { .. }), "{e}");
    assert!(e.to_string().contains("part-000002-000003.parquet"), "{e}");
    let names: Vec<String> =
        std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
    assert!(!names.iter().any(|n| n.ends_with(".tmp")), "{names:?}");
    // Every part file that exists is complete and readable.
    let written = parts(&dir);
    assert!(written.contains_key("part-000000-000001.parquet"));
    for name in written.keys() {
        read(&dir.join(name));
    }
}

#[test]
fn shard_and_threads_options_are_checked() {
    assert!("2/2".parse::<Shard>().is_err());
    let spec = Spec::parse("tiny.toml", TINY).unwrap();
    let out = scratch("threads0");
    let e = run(&spec, &RunOptions { threads: Some(0), ..opts(&out, 1) }, &NoProgress).unwrap_err();
    assert!(e.to_string().contains("--threads"), "{e}");
}

#[test]
fn fixed_points_table_has_its_schema() {
    // One line of 2 points near the paper's gait (Table II parameters,
    // psi0 = 0): one row per point with the documented columns; the second
    // point is warm-started from the first when that converged.
    let t = r#"
name = "fp"
analysis = "fixed-points"
hips = ["fmch"]
[[axis]]
name = "speed"
values = [1.0, 1.05]
[options]
seed_steps = 2
max_iter = 5
"#;
    let out = scratch("fixedpoints");
    let spec = Spec::parse("fp.toml", t).unwrap();
    let s = run(&spec, &opts(&out, 1), &NoProgress).unwrap();
    assert_eq!(s.counts.points, 2);
    let (batches, _) = read(&out.join("fp/part-000000-000000.parquet"));
    let b = &batches[0];
    assert_eq!(b.num_rows(), 2);
    // The file's columns are the ones the README documents, in its order
    // (the table under "Columns: `fixed-points`").
    let schema = b.schema();
    let names: Vec<&str> = schema.fields().iter().map(|f| f.name().as_str()).collect();
    assert_eq!(names, readme_columns("#### Columns: `fixed-points`"));
    for n in ["mult1_re", "mult5_im", "trivial_re", "max_nontrivial", "step_length", "hip_work_negative"] {
        assert!(names.contains(&n), "{n}");
    }
    let known = ["converged", "exhausted", "no_step", "internal_error", "invalid_params"];
    for st in strs(b, "status") {
        assert!(known.contains(&st.as_deref().unwrap()), "{st:?}");
    }
    // `stable` is null exactly where there is no gait; a failed row shows no
    // gait state.
    let stable = b.column_by_name("stable").unwrap().as_any().downcast_ref::<BooleanArray>().unwrap();
    let status = strs(b, "status");
    for (i, st) in status.iter().enumerate() {
        let converged = st.as_deref() == Some("converged");
        assert_eq!(stable.is_valid(i), converged, "row {i}");
        assert_eq!(f64s(b, "y_h")[i].is_finite(), converged, "row {i}");
    }
    // The first point has no neighbour: its gait (if any) comes from the
    // walk, the drift or the seed grid; the search effort is recorded.
    // The paper's Table II gait at 1 m/s exists (Sec. III-A) and is found.
    let seed0 = strs(b, "seed")[0].clone();
    assert_eq!(status[0].as_deref(), Some("converged"));
    assert!(matches!(seed0.as_deref(), Some("walk" | "drift" | "grid")), "{seed0:?}");
    // The converged gait has the prescribed speed (family formulation).
    assert_eq!(f64s(b, "vx")[0], 1.0);
    assert!(f64s(b, "mult1_re")[0].is_finite());
    // A point without a gait tried the whole seed grid (63 states); one with
    // a stable gait may stop early.
    for (i, st) in status.iter().enumerate() {
        let n = i64s(b, "seeds_tried")[i];
        assert!(if st.as_deref() == Some("converged") { n >= 1 } else { n > 63 }, "row {i}: {n}");
    }
}

/// A speed line of the paper-table2 sweep (psi0 = 0, k_n = 10, mu = 0.2,
/// c = 0.4) on which two gaits coexist at 1.2 m/s (point 7): the one
/// continued from 1.1 m/s and a different one found from the paper's
/// initial condition (both unstable, with trunk rates phi' of about 0.61
/// and 0.83 rad/s at mid-stance).
const TWO_GAITS: &str = r#"
name = "two-gaits"
analysis = "fixed-points"
hips = ["fmch"]
[params]
k_n = 10
mu = 0.2
c = 0.4
[[axis]]
name = "speed"
linspace = { start = 0.5, stop = 1.3, num = 9 }
[options]
seed_steps = 10
branches = "all"
"#;

#[test]
fn all_branches_reports_each_distinct_gait_of_a_point() {
    let out = scratch("twogaits");
    let spec = Spec::parse("two.toml", TWO_GAITS).unwrap();
    let s = run(&spec, &opts(&out, 1), &NoProgress).unwrap();
    assert_eq!(s.counts.points, 9);
    assert!(s.counts.several_gaits >= 1, "{s}");
    assert!(s.to_string().contains(&format!("{} with several gaits", s.counts.several_gaits)), "{s}");
    let (batches, _) = read(&out.join("two-gaits/part-000000-000000.parquet"));
    let b = &batches[0];
    let (ids, gait, n) = (i64s(b, "point_id"), i64s(b, "gait"), i64s(b, "n_gaits"));
    // Rows sorted by (point_id, gait); every point at least once.
    let keys: Vec<(i64, i64)> = ids.iter().copied().zip(gait.iter().copied()).collect();
    let mut sorted = keys.clone();
    sorted.sort();
    sorted.dedup();
    assert_eq!(keys, sorted);
    assert_eq!(ids.iter().copied().collect::<std::collections::BTreeSet<_>>(), (0..9).collect());
    // Point 7 (1.2 m/s): two gaits, the two branches either side of the fold
    // of this family at 1.2034 m/s (found independently by `fmch continue
    // --k-n 10 --mu 0.2 --c 0.4`, pseudo-arclength), with phi' about 0.61
    // and 0.83 rad/s.
    let rows: Vec<usize> = (0..ids.len()).filter(|&i| ids[i] == 7).collect();
    assert_eq!(rows.len(), 2);
    let (r0, r1) = (rows[0], rows[1]);
    assert_eq!((gait[r0], gait[r1]), (0, 1));
    assert_eq!((n[r0], n[r1]), (2, 2));
    let seed = strs(b, "seed");
    assert_eq!(seed[r0].as_deref(), Some("neighbour"));
    let status = strs(b, "status");
    assert!(rows.iter().all(|&r| status[r].as_deref() == Some("converged")));
    let (dphi, vx) = (f64s(b, "dphi"), f64s(b, "vx"));
    // Independently: the pseudo-arclength continuation of this family from
    // 1 m/s passes a fold above 1.2 m/s; on each of its two branches the
    // state at 1.2 m/s (interpolated between the bracketing branch points)
    // seeds Newton, and the two gaits so found are the sweep's two rows.
    let p = Params { k_n: 10.0, mu: 0.2, c: 0.4, ..Params::default() };
    let c = fmch_poincare::continuation::continue_in_speed(&p, 1.0, &[1.3], &Default::default()).unwrap();
    assert_eq!(c.folds.len(), 1, "{:?}", c.ends);
    assert!(c.folds[0].speed > 1.2 && c.folds[0].speed < 1.21, "{:?}", c.folds);
    let mut found = vec![];
    for branch in [0, 1] {
        let pts: Vec<_> = c.points.iter().filter(|q| q.branch == branch).collect();
        let pair = pts.windows(2).find(|w| (w[0].speed - 1.2) * (w[1].speed - 1.2) <= 0.0).expect("brackets 1.2 m/s");
        let f = (1.2 - pair[0].speed) / (pair[1].speed - pair[0].speed);
        let (za, zb) = (pair[0].fixed_point.z.to_array(), pair[1].fixed_point.z.to_array());
        let mut z = SectionState::from_array(std::array::from_fn(|k| za[k] + f * (zb[k] - za[k])));
        z.vx = 1.2;
        let fp =
            fmch_poincare::find_fixed_point(&p, 1.2, &fmch_poincare::Seed::Neighbour(z), &Default::default()).unwrap();
        assert_eq!(fp.status, fmch_poincare::NewtonStatus::Converged, "branch {branch}");
        found.push(fp.z);
    }
    assert!((found[0].dphi - found[1].dphi).abs() > 0.1, "two different gaits: {found:?}");
    for z in &found {
        let row = [r0, r1].into_iter().find(|&r| {
            let zr = SectionState::NAMES.map(|n| f64s(b, n)[r]);
            fmch_poincare::same_gait(&SectionState::from_array(zr), z)
        });
        assert!(row.is_some(), "the continuation's gait {z:?} is not a row: {:?}", [dphi[r0], dphi[r1]]);
    }
    let speed = f64s(b, "speed");
    assert_eq!((vx[r0], vx[r1]), (speed[r0], speed[r0]));
    // The grid value is the decimal the spec implies (linspace 0.5..1.3 in
    // 9 steps of 0.1), not 1.2000000000000002: `WHERE speed = 1.2` finds it.
    assert_eq!(speed[r0], 1.2);
    assert_eq!(i64s(b, "i_speed")[r0], 7);
    assert_eq!(i64s(b, "i_mu")[r0], -1, "mu is not an axis: null");
    // Each row is a gait: an independent evaluation of the step map.
    for &r in &rows {
        let res = gait_residual(&p, b, r);
        assert!(res < 1e-9, "row {r}: {res}");
    }
    // Every point's rows agree with its n_gaits; a point without a gait
    // has one row.
    for &id in &ids {
        let rows: Vec<usize> = (0..ids.len()).filter(|&i| ids[i] == id).collect();
        let n_id = n[rows[0]];
        assert_eq!(rows.len() as i64, n_id.max(1), "point {id}");
        assert!(rows.iter().all(|&r| (status[r].as_deref() == Some("converged")) == (n_id > 0)));
    }
    // The same line followed: one row per point, gait 0 identical to the
    // followed-branch row of "all".
    let follow_spec =
        Spec::parse("two.toml", &TWO_GAITS.replace("branches = \"all\"", "branches = \"follow\"")).unwrap();
    let out_f = scratch("twogaits-follow");
    let sf = run(&follow_spec, &opts(&out_f, 1), &NoProgress).unwrap();
    assert_eq!(sf.counts.several_gaits, 0);
    let (bf, _) = read(&out_f.join("two-gaits/part-000000-000000.parquet"));
    let bf = &bf[0];
    assert_eq!(i64s(bf, "point_id"), (0..9).collect::<Vec<_>>());
    assert!(i64s(bf, "gait").iter().all(|&g| g == 0));
    let dphi_f = f64s(bf, "dphi");
    assert_eq!(dphi_f[7], dphi[r0]);
    assert_eq!(i64s(bf, "n_gaits")[7], 1);
}

#[test]
fn all_branches_table_does_not_depend_on_thread_count() {
    // Two lines (chunks of 5 and 4 points) in two parts.
    let t =
        TWO_GAITS.replace("branches = \"all\"", "branches = \"all\"\n[layout]\nchunk_size = 5\nchunks_per_part = 1");
    let spec = Spec::parse("two.toml", &t).unwrap();
    let (a, b) = (scratch("twogaits-t1"), scratch("twogaits-t2"));
    run(&spec, &opts(&a, 1), &NoProgress).unwrap();
    run(&spec, &opts(&b, 2), &NoProgress).unwrap();
    let (pa, pb) = (parts(&a.join("two-gaits")), parts(&b.join("two-gaits")));
    // Two parts and the points file.
    assert_eq!(
        pa.keys().collect::<Vec<_>>(),
        ["_points.parquet", "part-000000-000000.parquet", "part-000001-000001.parquet"]
    );
    assert!(pa == pb, "part files differ between 1 and 2 threads");
}

#[test]
fn folder_of_another_table_format_is_refused() {
    let out = scratch("oldformat");
    let spec = Spec::parse("tiny.toml", TINY).unwrap();
    run(&spec, &opts(&out, 1), &NoProgress).unwrap();
    let m = out.join("tiny/_manifest.json");
    let text = std::fs::read_to_string(&m).unwrap();
    let format = format!("\"format\": {}", fmch_sweep::output::MANIFEST_FORMAT);
    assert!(text.contains(&format), "{text}");
    std::fs::write(&m, text.replace(&format, "\"format\": 1")).unwrap();
    let e = run(&spec, &opts(&out, 1), &NoProgress).unwrap_err();
    assert!(matches!(e, SweepError::SpecChanged { .. }), "{e}");
    assert!(e.to_string().contains("table format"), "{e}");
}

/// Four slow axes at one speed, with the seed grid off so that the first
/// pass relies on the walk and the chunk neighbour alone: some points
/// without a gait after it sit next to points with one along k_n, mu or c.
const FLOOD: &str = r#"
name = "flood"
analysis = "fixed-points"
hips = ["fmch"]
[[axis]]
name = "k_n"
values = [8, 10, 12, 15]
[[axis]]
name = "mu"
values = [0.1, 0.15, 0.2, 0.25]
[[axis]]
name = "c"
values = [0.2, 0.3]
[[axis]]
name = "speed"
values = [0.9]
[options]
seed_steps = 10
grid_starts = 0
[layout]
chunks_per_part = 5
"#;

/// The rows of every part file of a folder (not `_points.parquet`).
fn all_rows(dir: &Path) -> Vec<RecordBatch> {
    let mut names: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.file_name().unwrap().to_str().unwrap().starts_with("part-"))
        .collect();
    names.sort();
    names.iter().flat_map(|p| read(p).0).collect()
}

#[test]
fn the_flood_fill_finds_gaits_from_neighbours_along_every_axis() {
    let spec = Spec::parse("flood.toml", FLOOD).unwrap();
    let off = Spec::parse("flood.toml", &FLOOD.replace("grid_starts = 0", "grid_starts = 0\nflood = false")).unwrap();
    let (a, b, c) = (scratch("flood-1"), scratch("flood-2"), scratch("flood-off"));
    let s1 = run(&spec, &opts(&a, 1), &NoProgress).unwrap();
    let s2 = run(&spec, &opts(&b, 2), &NoProgress).unwrap();
    let s0 = run(&off, &opts(&c, 2), &NoProgress).unwrap();
    let fl = s1.flood.expect("the fill ran");
    assert!(fl.gained >= 1 && fl.passes >= 1, "{s1}");
    assert_eq!(s1.counts.ok, s0.counts.ok + fl.gained, "{s1} / {s0}");
    assert!(s0.flood.is_none());
    // Byte-identical for 1 and 2 threads.
    assert_eq!(parts(&a.join("flood")), parts(&b.join("flood")));
    assert_eq!(s1.counts, s2.counts);
    // Every flood row is a gait: an independent evaluation of the step map
    // at its parameters; the point had no gait without the fill, and one of
    // its grid neighbours had one.
    let rows = all_rows(&a.join("flood"));
    let rows_off = all_rows(&c.join("flood"));
    let converged_off: std::collections::BTreeSet<i64> = rows_off
        .iter()
        .flat_map(|b| {
            let (ids, st) = (i64s(b, "point_id"), strs(b, "status"));
            (0..ids.len()).filter(move |&i| st[i].as_deref() == Some("converged")).map(move |i| ids[i])
        })
        .collect();
    let mut n_flood = 0;
    for b in &rows {
        let (ids, seed) = (i64s(b, "point_id"), strs(b, "seed"));
        let (kn, mu, cc, v) = (f64s(b, "k_n"), f64s(b, "mu"), f64s(b, "c"), f64s(b, "speed"));
        for i in (0..ids.len()).filter(|&i| seed[i].as_deref() == Some("flood")) {
            n_flood += 1;
            assert!(!converged_off.contains(&ids[i]), "point {}", ids[i]);
            assert!(i64s(b, "neighbours_tried")[i] >= 1);
            let p = Params { k_n: kn[i], mu: mu[i], c: cc[i], ..Params::default() };
            assert_eq!(f64s(b, "vx")[i], v[i]);
            let res = gait_residual(&p, b, i);
            assert!(res < 1e-9, "point {}: {res}", ids[i]);
        }
    }
    assert!(n_flood as u64 >= fl.gained);
    // An interrupted fill (the manifest not yet updated) run again gives the
    // same files: the fill depends on the first pass's gaits only.
    let m = a.join("flood/_manifest.json");
    let mut json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&m).unwrap()).unwrap();
    json.as_object_mut().unwrap().remove("flood");
    std::fs::write(&m, serde_json::to_string_pretty(&json).unwrap()).unwrap();
    let before = parts(&a.join("flood"));
    let again = run(&spec, &opts(&a, 2), &NoProgress).unwrap();
    assert_eq!(again.flood, Some(fl));
    assert_eq!(parts(&a.join("flood")), before);
    assert_eq!(again.counts, s1.counts);
}

#[test]
fn the_points_file_has_one_row_per_point() {
    // _points.parquet against the part files it summarises, recounted here
    // from the parts' rows: one row per point, n_gaits = its converged rows,
    // n_stable and stable from their `stable`, the best gait the one with
    // the smallest max_nontrivial.
    let out = scratch("points");
    let spec = Spec::parse("two.toml", TWO_GAITS).unwrap();
    let s = run(&spec, &opts(&out, 2), &NoProgress).unwrap();
    let dir = out.join("two-gaits");
    let (pts, kv) = read(&dir.join("_points.parquet"));
    assert_eq!(kv.get("fmch.table").map(String::as_str), Some("points"));
    assert_eq!(kv.get("fmch.spec_hash"), Some(&spec.hash_hex()));
    let p = &pts[0];
    assert_eq!(pts.iter().map(|b| b.num_rows()).sum::<usize>(), 9);
    assert_eq!(i64s(p, "point_id"), (0..9).collect::<Vec<_>>());
    let part = all_rows(&dir);
    let (mut several, mut stable_points) = (0, 0);
    for id in 0..9i64 {
        let mut conv = vec![];
        for b in &part {
            let (ids, st, stable, worst, g) = (
                i64s(b, "point_id"),
                strs(b, "status"),
                bools(b, "stable"),
                f64s(b, "max_nontrivial"),
                i64s(b, "gait"),
            );
            for i in (0..ids.len()).filter(|&i| ids[i] == id && st[i].as_deref() == Some("converged")) {
                conv.push((stable[i] == Some(true), worst[i], g[i]));
            }
        }
        let k = id as usize;
        assert_eq!(i64s(p, "n_gaits")[k], conv.len() as i64, "point {id}");
        let n_stable = conv.iter().filter(|c| c.0).count();
        assert_eq!(i64s(p, "n_stable")[k], n_stable as i64);
        assert_eq!(bools(p, "stable")[k], (!conv.is_empty()).then_some(n_stable > 0));
        assert_eq!(strs(p, "status")[k].as_deref() == Some("converged"), !conv.is_empty());
        if let Some(best) = conv.iter().min_by(|a, b| a.1.total_cmp(&b.1)) {
            assert_eq!((f64s(p, "best_max_nontrivial")[k], i64s(p, "best_gait")[k]), (best.1, best.2));
        }
        several += usize::from(conv.len() > 1);
        stable_points += usize::from(n_stable > 0);
    }
    assert!(several >= 1, "the spec has a point with two gaits");
    assert_eq!((several as u64, stable_points as u64), (s.counts.several_gaits, s.counts.stable));
    // The same prefix columns as the parts (parameters, grid indices).
    assert_eq!(f64s(p, "speed")[7], 1.2);
    assert_eq!(i64s(p, "i_speed")[7], 7);
    // _schema.json: every column of both tables with its unit, as the
    // schema the files have.
    let schema: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("_schema.json")).unwrap()).unwrap();
    for (table, batch) in [("parts", &part[0]), ("points", p)] {
        let cols = schema["tables"][table].as_array().unwrap();
        let names: Vec<&str> = cols.iter().map(|c| c["name"].as_str().unwrap()).collect();
        let want: Vec<String> = batch.schema().fields().iter().map(|f| f.name().clone()).collect();
        assert_eq!(names, want, "{table}");
        let speed = cols.iter().find(|c| c["name"] == "speed").unwrap();
        assert_eq!((speed["unit"].as_str(), speed["type"].as_str()), (Some("m/s"), Some("f64")));
    }
    // A complete re-run leaves it alone; a fresh one writes the same bytes.
    let before = std::fs::read(dir.join("_points.parquet")).unwrap();
    run(&spec, &opts(&out, 1), &NoProgress).unwrap();
    assert_eq!(std::fs::read(dir.join("_points.parquet")).unwrap(), before);
    run(&spec, &RunOptions { fresh: true, ..opts(&out, 1) }, &NoProgress).unwrap();
    assert_eq!(std::fs::read(dir.join("_points.parquet")).unwrap(), before);
    // Survival sweeps have one row per point already and no points file.
    let tiny = Spec::parse("tiny.toml", TINY).unwrap();
    run(&tiny, &opts(&out, 1), &NoProgress).unwrap();
    assert!(!out.join("tiny/_points.parquet").exists());
}

#[test]
fn sharded_runs_then_one_unsharded_run_give_the_files_of_a_single_run() {
    // Each shard sees only its own parts, so it leaves the flood fill to one
    // unsharded run of the same spec into the folder after every shard is
    // done; that run finds every part done and fills over their union.
    let spec = Spec::parse("flood.toml", FLOOD).unwrap();
    let (single, sharded) = (scratch("flood-single"), scratch("flood-sharded"));
    let one = run(&spec, &opts(&single, 2), &NoProgress).unwrap();
    assert!(!one.flood_pending && one.flood.is_some_and(|f| f.gained >= 1), "{one}");
    for index in 0..3 {
        let o = RunOptions { shard: Shard { index, count: 3 }, ..opts(&sharded, 1) };
        let s = run(&spec, &o, &NoProgress).unwrap();
        assert!(s.flood_pending && s.flood.is_none(), "{s}");
        assert!(s.to_string().contains("without --shard"), "{s}");
    }
    let before = parts(&sharded.join("flood"));
    assert_ne!(before, parts(&single.join("flood")), "the fill adds rows the shards do not have");
    let last = run(&spec, &opts(&sharded, 2), &NoProgress).unwrap();
    assert_eq!(last.computed, 0, "{last}");
    assert_eq!(last.flood, one.flood, "{last}");
    assert_eq!(last.counts, one.counts);
    assert_eq!(parts(&sharded.join("flood")), parts(&single.join("flood")));
    // Running it again is a no-op that keeps the record of the fill.
    let again = run(&spec, &opts(&sharded, 1), &NoProgress).unwrap();
    assert_eq!((again.computed, again.flood, again.counts), (0, one.flood, one.counts.clone()));
    assert_eq!(parts(&sharded.join("flood")), parts(&single.join("flood")));
}

#[test]
fn a_specs_seed_is_tried_first() {
    // Issue 7's point: mu = 0.2, c = 0.3, k_n = 10 at 0.9 m/s has a stable
    // gait at y_h about 0.945 that the walked paper seed misses; with the
    // grid off, the spec's [seed] there finds it.
    let t = r#"
name = "seeded"
analysis = "fixed-points"
hips = ["fmch"]
[params]
mu = 0.2
c = 0.3
k_n = 10
[[axis]]
name = "speed"
values = [0.9]
[options]
seed_steps = 0
grid_starts = 0
[seed]
y_h = 0.945
"#;
    let out = scratch("seeded");
    let s = run(&Spec::parse("seeded.toml", t).unwrap(), &opts(&out, 1), &NoProgress).unwrap();
    assert_eq!((s.counts.ok, s.counts.stable), (1, 1), "{s}");
    let (b, _) = read(&out.join("seeded/part-000000-000000.parquet"));
    assert_eq!(strs(&b[0], "seed")[0].as_deref(), Some("user"));
    assert!((f64s(&b[0], "y_h")[0] - 0.945).abs() < 0.01);
    // Without it, the row's gait comes from another seed.
    let out = scratch("unseeded");
    let s =
        run(&Spec::parse("seeded.toml", &t.replace("[seed]\ny_h = 0.945\n", "")).unwrap(), &opts(&out, 1), &NoProgress)
            .unwrap();
    let (b, _) = read(&out.join("seeded/part-000000-000000.parquet"));
    assert_ne!(strs(&b[0], "seed")[0].as_deref(), Some("user"), "{s}");
    // A seed of a survival spec is refused, naming the key.
    let e = Spec::parse(
        "s.toml",
        "name = \"s\"\nanalysis = \"survival\"\nhips = [\"fmch\"]\n[survival]\nsteps = 1\n[seed]\ny_h = 0.9\n",
    )
    .unwrap_err();
    assert_eq!(e.key(), Some("seed"), "{e}");
}

#[test]
fn damaged_part_files_are_recomputed_not_trusted() {
    // A resume counts a listed part as done only when its file still has
    // the size and checksum the manifest recorded: a truncated part, an
    // emptied one, and one copied over another are recomputed (and the
    // summary names them), and the folder ends as an intact run's.
    let spec = Spec::parse("tiny.toml", TINY).unwrap();
    let (good, bad) = (scratch("damage-ref"), scratch("damage"));
    run(&spec, &opts(&good, 1), &NoProgress).unwrap();
    run(&spec, &opts(&bad, 1), &NoProgress).unwrap();
    let dir = bad.join("tiny");
    let reference = parts(&good.join("tiny"));
    let names: Vec<String> = reference.keys().cloned().collect();
    let p0 = dir.join(&names[0]);
    let bytes = std::fs::read(&p0).unwrap();
    std::fs::write(&p0, &bytes[..bytes.len() / 2]).unwrap();
    std::fs::write(dir.join(&names[1]), b"").unwrap();
    std::fs::copy(dir.join(&names[3]), dir.join(&names[2])).unwrap();
    let s = run(&spec, &opts(&bad, 2), &NoProgress).unwrap();
    assert_eq!(s.damaged, names[..3].to_vec(), "{s}");
    assert!(s.to_string().contains("3 damaged part files recomputed"), "{s}");
    assert_eq!(s.computed, 9, "three parts of 3 points: {s}");
    assert_eq!(parts(&dir), reference);
    // An intact folder: nothing damaged, nothing computed.
    let s = run(&spec, &opts(&bad, 1), &NoProgress).unwrap();
    assert!(s.damaged.is_empty() && s.computed == 0, "{s}");
    // The manifest records what it checks.
    let m: fmch_sweep::Manifest =
        serde_json::from_str(&std::fs::read_to_string(dir.join("_manifest.json")).unwrap()).unwrap();
    for r in &m.parts {
        let b = std::fs::read(dir.join(&r.file)).unwrap();
        assert_eq!(r.bytes, b.len() as u64);
        assert_eq!(r.fnv1a64, format!("{:016x}", fmch_sweep::hash::fnv1a64(&b)));
        assert_eq!(r.rows, r.counts.points, "survival: one row per point");
    }
}
