//! End-to-end tests of `fmch fixed-point` and `fmch continue`: the built
//! binary, its JSON and its Parquet table read back.

use arrow_array::{Array, BooleanArray, Float64Array};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use std::path::Path;

mod common;
use common::{TempDir, fmch};

fn json(dir: &Path, args: &[&str]) -> serde_json::Value {
    let o = fmch(dir, args);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).expect("one JSON object")
}

#[test]
fn fixed_point_json_has_the_documented_fields() {
    let dir = TempDir::new("fp");
    let v = json(&dir.0, &["fixed-point", "--json"]);
    for key in [
        "status",
        "z",
        "residual",
        "iterations",
        "multipliers",
        "trivial_multiplier",
        "max_nontrivial_multiplier",
        "stable",
        "step_length",
        "step_time",
        "map_evaluations",
    ] {
        assert!(v.get(key).is_some(), "missing {key}: {v}");
    }
    // The Table II gait at 1 m/s (docs/model.md, the paper): converged, stable,
    // symmetric, with a trivial multiplier at 1.
    assert_eq!(v["status"], "converged");
    assert_eq!(v["stable"], true);
    assert!(v["residual"].as_f64().unwrap() < 1e-9);
    let z = &v["z"];
    assert_eq!(z["vx"].as_f64().unwrap(), 1.0);
    assert!(z["vy"].as_f64().unwrap().abs() < 1e-8);
    for k in ["y_h", "vx", "vy", "phi", "dphi"] {
        assert!(z[k].is_f64(), "{k}");
    }
    let m = v["multipliers"].as_array().unwrap();
    assert_eq!(m.len(), 5);
    let t = v["trivial_multiplier"].as_array().unwrap();
    assert!((t[0].as_f64().unwrap() - 1.0).abs() < 1e-6);
    // The largest nontrivial modulus is the largest of the others.
    let moduli: Vec<f64> = m.iter().map(|p| p[0].as_f64().unwrap().hypot(p[1].as_f64().unwrap())).collect();
    let max_nt = v["max_nontrivial_multiplier"].as_f64().unwrap();
    assert!(moduli.iter().any(|x| (x - max_nt).abs() < 1e-12) && max_nt < 1.0);
}

#[test]
fn fixed_point_flags_set_the_controller_and_speed() {
    let dir = TempDir::new("fp-linear");
    let v = json(&dir.0, &["fixed-point", "--json", "--hip", "linear", "--k-hip", "150", "--speed", "0.8"]);
    assert_eq!(v["status"], "converged");
    assert_eq!(v["z"]["vx"].as_f64().unwrap(), 0.8);
    // The output echoes what it ran with.
    assert_eq!((v["params"]["hip"].as_str(), v["params"]["k_hip"].as_f64()), (Some("linear"), Some(150.0)));
    assert_eq!(v["initial"]["vx"], 0.8);
    assert_eq!(v["options"]["fixed_point"]["sim"]["integrator"]["atol"], 1e-10, "the solver's default");
    assert_eq!(v["tool_version"], env!("CARGO_PKG_VERSION"));
    // A rest angle breaks the family: the isolated formulation, and no
    // fake gait: none exists that the search finds (crates/fmch-poincare
    // tests/gaits.rs, broken symmetry), so the status says so, with the
    // drifting walk as evidence (docs/model.md: the speed drifts down).
    let v = json(&dir.0, &["fixed-point", "--json", "--psi0", "-0.02"]);
    assert_eq!(v["formulation"], "isolated");
    assert_eq!(v["status"], "exhausted", "{v}");
    assert_eq!(v["n_gaits"], 0);
    assert!(v["evidence"]["steps_survived"].as_u64().unwrap() > 0, "{v}");
    assert!(v["evidence"]["speed_drift_per_step"].as_f64().unwrap() < 0.0, "{v}");
    // Bad input: exit code 2 naming the field.
    let o = fmch(&dir.0, &["fixed-point", "--c", "1.5"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("`c`"));
}

#[test]
fn continue_writes_the_branch_table_and_plot() {
    let dir = TempDir::new("cont");
    let o = fmch(
        &dir.0,
        &["continue", "--from", "1.0", "--to", "0.9", "--to", "1.1", "--out", "branch.parquet", "--plot", "branch.png"],
    );
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let png = std::fs::read(dir.0.join("branch.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let f = std::fs::File::open(dir.0.join("branch.parquet")).unwrap();
    let reader = ParquetRecordBatchReaderBuilder::try_new(f).unwrap().build().unwrap();
    let mut speeds = vec![];
    for b in reader {
        let b = b.unwrap();
        let col = |n: &str| b.column_by_name(n).unwrap().as_any().downcast_ref::<Float64Array>().unwrap().clone();
        let (speed, vx, triv, max_nt) = (col("speed"), col("vx"), col("trivial_re"), col("max_nontrivial"));
        let stable = b.column_by_name("stable").unwrap().as_any().downcast_ref::<BooleanArray>().unwrap().clone();
        for i in 0..b.num_rows() {
            // Each row is a gait of the family at its own speed.
            assert_eq!(speed.value(i), vx.value(i));
            assert!((triv.value(i) - 1.0).abs() < 1e-6);
            assert_eq!(stable.value(i), max_nt.value(i) < 1.0 - 1e-6);
            speeds.push(speed.value(i));
        }
        assert!(!speed.is_nullable() || speed.null_count() == 0);
    }
    assert!(speeds.windows(2).all(|w| w[1] > w[0]));
    assert!((speeds[0] - 0.9).abs() < 1e-12 && (speeds[speeds.len() - 1] - 1.1).abs() < 1e-12, "{speeds:?}");
}

#[test]
fn a_point_where_nothing_walks_prints_no_nan() {
    // A steep VBLA with a soft leg (docs/model.md): no seed completes a step,
    // so there is no speed drift to print; the text says so, never NaN.
    let dir = TempDir::new("fp-nowalk");
    let o = fmch(&dir.0, &["fixed-point", "--mu", "0.9", "--k-n", "5"]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.contains("no gait"), "{out}");
    assert!(out.contains("speed drift unknown (no step completed)"), "{out}");
    assert!(!out.contains("NaN"), "{out}");
}
