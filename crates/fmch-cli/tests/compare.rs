//! `fmch compare` as a child process on tiny real sweeps this test runs:
//! FMCH and the linear spring at two speeds, one robustness direction, a
//! 3 x 3 basin map; and the inputs it must refuse.

use arrow_array::{Array, Float64Array, RecordBatch, StringArray};
use std::path::Path;

mod common;
use common::{TempDir, fmch};

/// Table II parameters, FMCH at c = 0.26 m and the linear spring at
/// k_hip = 200 N m/rad, 0.9 and 1.0 m/s: both walk there (`fmch
/// fixed-point [--hip linear --k-hip 200] --speed V`: stable gaits).
fn spec(name: &str, analysis: &str, hips: &str, tail: &str) -> String {
    format!(
        r#"
name = "{name}"
analysis = "{analysis}"
hips = [{hips}]
[[axis]]
name = "c"
values = [0.26]
hips = ["fmch"]
[[axis]]
name = "k_hip"
values = [200.0]
hips = ["linear"]
[[axis]]
name = "speed"
values = [0.9, 1.0]
{tail}
"#
    )
}

const ROBUST: &str = "[robustness]\ndirections = [\"dphi_pos\"]\nsteps = 5\nscan = 4\nrtol = 0.1\n";
const BASIN: &str = "[basin]\nsteps = 5\nx = { coord = \"phi\", from = -0.05, to = 0.05, num = 3 }\n\
                     y = { coord = \"dphi\", from = -0.5, to = 0.5, num = 3 }\n";
const BOTH: &str = "\"fmch\", \"linear\"";

/// Runs `fmch sweep` on `text` into `dir`; returns the results folder.
fn sweep(dir: &TempDir, name: &str, text: &str) -> std::path::PathBuf {
    let path = dir.path(&format!("{name}.toml"));
    std::fs::write(&path, text).unwrap();
    let out = fmch(&dir.0, &["sweep", path.to_str().unwrap(), "--out", "res", "--threads", "1", "--no-plots"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    dir.path(&format!("res/{name}"))
}

fn read(path: &Path) -> RecordBatch {
    let f = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let r = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(f).unwrap().build().unwrap();
    let mut batches: Vec<RecordBatch> = r.map(Result::unwrap).collect();
    assert_eq!(batches.len(), 1, "one batch of a few rows");
    batches.remove(0)
}

fn f64s<'a>(b: &'a RecordBatch, name: &str) -> &'a Float64Array {
    b.column_by_name(name).unwrap_or_else(|| panic!("{name}")).as_any().downcast_ref().unwrap()
}

fn strs<'a>(b: &'a RecordBatch, name: &str) -> &'a StringArray {
    b.column_by_name(name).unwrap_or_else(|| panic!("{name}")).as_any().downcast_ref().unwrap()
}

fn stderr(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn compares_fmch_and_the_linear_spring_on_a_tiny_sweep() {
    let dir = TempDir::new("compare-tiny");
    let fp = sweep(&dir, "fp", &spec("fp", "fixed-points", BOTH, ROBUST));
    let basin = sweep(&dir, "bs", &spec("bs", "basin", BOTH, BASIN));
    let o = fmch(&dir.0, &["compare", fp.to_str().unwrap(), "--basin", basin.to_str().unwrap(), "--out", "cmp"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = String::from_utf8_lossy(&o.stdout).into_owned();
    let rows: Vec<&str> = table.lines().skip(2).collect();
    // One row per speed and controller, FMCH first at each speed.
    assert_eq!(rows.len(), 4, "{table}");
    for (row, (v, hip)) in rows.iter().zip([("0.9", "FMCH"), ("0.9", "linear"), ("1", "FMCH"), ("1", "linear")]) {
        assert!(row.starts_with(&format!("| {v} m/s | {hip}")), "{row}");
        // One gait point per controller and speed, stable (see `spec`).
        assert!(row.contains("| 1 / 1 (100 %) |"), "{row}");
    }
    assert!(table.lines().next().unwrap().contains("crit dphi+ [rad/s]"), "{table}");
    assert!(!table.contains("crit vx+"), "only the direction computed: {table}");
    for f in ["compare.md", "compare.parquet", "compare.png"] {
        assert!(dir.path(&format!("cmp/{f}")).is_file(), "{f}");
    }
    assert!(std::fs::read_to_string(dir.path("cmp/compare.md")).unwrap().contains(&table));
    let b = read(&dir.path("cmp/compare.parquet"));
    assert_eq!(b.num_rows(), 4);
    let (hip, td, to) = (strs(&b, "hip"), f64s(&b, "torque_jump_td"), f64s(&b, "torque_jump_to"));
    let survived = f64s(&b, "basin_survived_fraction");
    for i in 0..4 {
        // The torque jumps: zero for FMCH (its torque c F (psi - psi0)
        // vanishes with the leg force at touchdown and takeoff), k_hip |psi -
        // psi0| > 0 for the spring (the leg is not aligned with the trunk
        // then).
        if hip.value(i) == "fmch" {
            assert!(td.value(i).abs() < 1e-6 && to.value(i).abs() < 1e-6, "{} {}", td.value(i), to.value(i));
        } else {
            assert!(td.value(i) > 1.0 && to.value(i) > 1.0, "{} {}", td.value(i), to.value(i));
        }
        assert!(survived.is_valid(i) && (0.0..=1.0).contains(&survived.value(i)));
        assert!(f64s(&b, "crit_dphi_pos").is_valid(i) || strs(&b, "crit_dphi_pos_failure").value(i) == "none");
        assert!(strs(&b, "crit_vx_pos_failure").is_null(i));
    }
    // The same gait is found by both sweeps: no note.
    assert!(!stderr(&o).contains("note:"), "{}", stderr(&o));
}

#[test]
fn bad_input_is_refused_with_exit_code_2() {
    let dir = TempDir::new("compare-bad");
    let bare = sweep(&dir, "bare", &spec("bare", "fixed-points", BOTH, ""));
    let basin = sweep(&dir, "bs", &spec("bs", "basin", BOTH, BASIN));
    let run = |args: &[&str]| {
        let o = fmch(&dir.0, args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(o.stdout.is_empty(), "{args:?}");
        stderr(&o)
    };
    let (bare_s, basin_s) = (bare.to_str().unwrap(), basin.to_str().unwrap());
    // A sweep without [robustness]: its crit columns are all null.
    let e = run(&["compare", bare_s]);
    assert!(e.contains("no critical perturbation was computed") && e.contains("[robustness]"), "{e}");
    // Wrong folders.
    let e = run(&["compare", "no-such-folder"]);
    assert!(e.contains("`no-such-folder` does not exist"), "{e}");
    let e = run(&["compare", basin_s]);
    assert!(e.contains("is a `basin` sweep's folder") && e.contains("--basin"), "{e}");
    std::fs::create_dir_all(dir.path("empty")).unwrap();
    let e = run(&["compare", "empty"]);
    assert!(e.contains("holds no part-*.parquet files"), "{e}");
    let fp = sweep(&dir, "fp", &spec("fp", "fixed-points", BOTH, ROBUST));
    let fp_s = fp.to_str().unwrap();
    let e = run(&["compare", fp_s, "--basin", fp_s]);
    assert!(e.contains("is a `fixed-points` sweep's folder, not a `basin` one"), "{e}");
    // A basin sweep over other points (1.1 m/s).
    let other = sweep(&dir, "other", &spec("other", "basin", BOTH, BASIN).replace("[0.9, 1.0]", "[1.1]"));
    let e = run(&["compare", fp_s, "--basin", other.to_str().unwrap()]);
    assert!(e.contains("the basin folder matches none of the 4 best gaits") && e.contains("speeds 1.1"), "{e}");
    // Nothing was written by the refused runs.
    assert!(!fp.join("_compare/compare.md").exists());
}

#[test]
fn a_controller_missing_from_the_folder_is_named() {
    let dir = TempDir::new("compare-one");
    let one = |name: &str, hip: &str| {
        format!(
            "name = \"{name}\"\nanalysis = \"fixed-points\"\nhips = [\"{hip}\"]\n[[axis]]\nname = \"speed\"\n\
             values = [0.9, 1.0]\n{ROBUST}"
        )
    };
    let fp = sweep(&dir, "fmch", &one("fmch", "fmch"));
    let o = fmch(&dir.0, &["compare", fp.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("note: the sweep has no `linear` points"), "{}", stderr(&o));
    assert_eq!(String::from_utf8_lossy(&o.stdout).lines().count(), 2 + 2);
    // --out defaults to `_compare/` in the results folder (pandas skips it
    // when it reads the folder).
    assert!(fp.join("_compare/compare.parquet").is_file() && !fp.join("compare.parquet").exists());
    let none = sweep(&dir, "vpp", &one("vpp", "vpp"));
    let o = fmch(&dir.0, &["compare", none.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("has no points of fmch or linear; it has: vpp"), "{}", stderr(&o));
}

/// The README's table in "FMCH against a linear hip spring" is what the two
/// sweeps of `sweeps/` and `fmch compare` print, to the last digit.
#[test]
#[ignore = "runs sweeps/fmch-vs-linear.toml and fmch-vs-linear-basin.toml: about 35 s on 2 cores"]
fn the_readme_comparison_is_what_the_sweeps_give() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let dir = TempDir::new("compare-readme");
    for name in ["fmch-vs-linear", "fmch-vs-linear-basin"] {
        let spec = root.join(format!("sweeps/{name}.toml"));
        let o = fmch(&dir.0, &["sweep", spec.to_str().unwrap(), "--out", "res", "--no-plots"]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let o = fmch(&dir.0, &["compare", "res/fmch-vs-linear", "--basin", "res/fmch-vs-linear-basin"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = String::from_utf8_lossy(&o.stdout).into_owned();
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    let start = readme.find("### FMCH against a linear hip spring").expect("README section");
    let section = &readme[start..];
    let section = &section[..section.find("\n## ").unwrap_or(section.len())];
    assert!(section.contains(&table), "README is stale; the sweeps give:\n{table}");
    assert!(!stderr(&o).contains("note:"), "{}", stderr(&o));
}
