//! End-to-end tests of `fmch continue`: folds are passed and printed, the
//! `[initial]` table of `--config` seeds the first point, continuation in a
//! model parameter (`--param`) and its refused inputs.

use arrow_array::{Array, Float64Array, RecordBatch, StringArray};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use std::path::Path;

mod common;
use common::TempDir;

/// Runs `fmch` and returns its standard output; it must exit 0.
fn fmch(dir: &Path, args: &[&str]) -> String {
    let o = common::fmch(dir, args);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout).unwrap()
}

/// The table rows of the summary: (speed, branch, y_h, dphi).
fn rows(out: &str) -> Vec<(f64, usize, f64, f64)> {
    out.lines()
        .filter_map(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            if f.len() != 7 {
                return None;
            }
            Some((f[0].parse().ok()?, f[1].parse().ok()?, f[2].parse().ok()?, f[3].parse().ok()?))
        })
        .collect()
}

#[test]
fn the_table_ii_family_is_followed_through_its_fold() {
    // The natural-parameter continuation ended between 1.1653 and 1.1672
    // m/s (README); pseudo-arclength passes the fold there.
    let dir = TempDir::new("fold");
    let out = fmch(&dir.0, &["continue", "--from", "1.1", "--to", "1.4", "--out", "b.parquet", "--plot", "b.png"]);
    let line = out.lines().find(|l| l.starts_with("fold at v = ")).unwrap_or_else(|| panic!("{out}"));
    assert!(line.ends_with("(the branch turns back; continuing on the other branch, branch 1)"), "{line}");
    let v: f64 = line["fold at v = ".len()..].split_whitespace().next().unwrap().parse().unwrap();
    assert!(v > 1.1653 && v < 1.1672, "{line}");
    let r = rows(&out);
    assert!(r.iter().any(|p| p.1 == 1 && p.0 < v), "{out}");
    assert!(r.windows(2).all(|w| w[1].1 >= w[0].1), "{out}");
    assert!(out.contains("first point from the gait search (walk seed)"), "{out}");
}

#[test]
fn the_initial_table_of_the_config_seeds_the_first_point() {
    // crates/fmch-sweep/tests/engine.rs: with k_N = 10, mu = 0.2, c = 0.4
    // two gaits coexist at 1.2 m/s, phi' of about 0.61 (the branch from
    // lower speeds) and 0.83 rad/s (the one the paper's initial condition
    // finds). A seed near the first one in [initial] must give it.
    let dir = TempDir::new("seed");
    let params = "[params]\nk_n = 10\nmu = 0.2\nc = 0.4\n";
    std::fs::write(dir.0.join("seeded.toml"), format!("{params}[initial]\ny_h = 0.912\nvx = 1.2\ndphi = 0.63\n"))
        .unwrap();
    std::fs::write(dir.0.join("plain.toml"), format!("{params}[initial]\nvx = 1.2\n")).unwrap();
    let start = |config: &str| {
        let out = fmch(
            &dir.0,
            &[
                "continue",
                "--config",
                config,
                "--seed-steps",
                "0",
                "--to",
                "1.19",
                "--to",
                "1.21",
                "--out",
                "c.parquet",
                "--plot",
                "c.png",
            ],
        );
        let r = rows(&out);
        let p = *r.iter().find(|p| p.0 == 1.2).unwrap_or_else(|| panic!("{out}"));
        (p, out)
    };
    let (seeded, out) = start("seeded.toml");
    assert!(out.contains("first point from the given initial state"), "{out}");
    assert!((seeded.3 - 0.61).abs() < 0.03, "{out}");
    let (plain, out) = start("plain.toml");
    assert!(out.contains("first point from the gait search (walk seed)"), "{out}");
    assert!((plain.3 - 0.83).abs() < 0.03, "{out}");
}

/// The rows and the key-value metadata of a Parquet file.
fn read_parquet(path: &Path) -> (Vec<RecordBatch>, Vec<(String, String)>) {
    let builder = ParquetRecordBatchReaderBuilder::try_new(std::fs::File::open(path).unwrap()).unwrap();
    let kv = builder
        .metadata()
        .file_metadata()
        .key_value_metadata()
        .unwrap()
        .iter()
        .map(|k| (k.key.clone(), k.value.clone().unwrap_or_default()))
        .collect();
    (builder.build().unwrap().collect::<Result<_, _>>().unwrap(), kv)
}

fn f64s(batches: &[RecordBatch], name: &str) -> Vec<f64> {
    let col =
        |b: &RecordBatch| b.column_by_name(name).unwrap().as_any().downcast_ref::<Float64Array>().unwrap().clone();
    batches.iter().flat_map(|b| col(b).values().to_vec()).collect()
}

#[test]
fn continuation_in_c_writes_the_parameter_and_its_values() {
    let dir = TempDir::new("param-c");
    let out = fmch(
        &dir.0,
        &[
            "continue",
            "--param",
            "c",
            "--from",
            "0.3",
            "--to",
            "0.1",
            "--to",
            "0.5",
            "--out",
            "c.parquet",
            "--plot",
            "c.png",
        ],
    );
    assert!(out.contains("continuing in c [m] at 1 m/s"), "{out}");
    let header = out.lines().find(|l| l.split_whitespace().nth(1) == Some("branch")).unwrap();
    assert_eq!(header.split_whitespace().next(), Some("c"), "{out}");
    assert!(
        out.contains("towards c = 0.1: reached c = 0.1") && out.contains("towards c = 0.5: reached c = 0.5"),
        "{out}"
    );
    let r = rows(&out);
    assert!(r.len() >= 8 && r[0].0 == 0.1 && r[r.len() - 1].0 == 0.5, "{out}");
    let png = std::fs::read(dir.path("c.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let (batches, kv) = read_parquet(&dir.path("c.parquet"));
    assert_eq!(kv.iter().find(|(k, _)| k == "fmch.parameter").map(|(_, v)| v.as_str()), Some("c"));
    let names: Vec<String> = batches
        .iter()
        .flat_map(|b| {
            let a = b.column_by_name("parameter").unwrap().as_any().downcast_ref::<StringArray>().unwrap().clone();
            (0..a.len()).map(move |i| a.value(i).to_string())
        })
        .collect();
    assert!(names.iter().all(|n| n == "c"));
    let (value, speed, vx) = (f64s(&batches, "value"), f64s(&batches, "speed"), f64s(&batches, "vx"));
    assert_eq!(value.len(), r.len());
    assert!(speed.iter().chain(&vx).all(|&v| v == 1.0), "{speed:?}");
    assert!(value.windows(2).all(|w| w[1] > w[0]) && value[0] == 0.1 && value[value.len() - 1] == 0.5);
    // The start point is the gait `fmch fixed-point` finds at c = 0.3
    // (an independent search from the paper's seed).
    let k = value.iter().position(|&v| v == 0.3).unwrap();
    let o = common::fmch(&dir.0, &["fixed-point", "--json", "--c", "0.3", "--speed", "1.0"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for name in ["y_h", "vy", "phi", "dphi"] {
        let d = (v["z"][name].as_f64().unwrap() - f64s(&batches, name)[k]).abs();
        assert!(d < 1e-8, "{name}: {d:e}");
    }
}

#[test]
fn a_fold_in_mu_is_printed_as_a_fold_in_mu() {
    // A fold of the gaits at 1 m/s in mu (Table II otherwise) is where the
    // family in speed at that mu turns back at 1 m/s: checked with a
    // second run at the fold's mu (read at full precision from the table's
    // metadata).
    let dir = TempDir::new("param-mu");
    let out = fmch(
        &dir.0,
        &["continue", "--param", "mu", "--to", "0.3", "--to", "0.45", "--out", "m.parquet", "--plot", "m.png"],
    );
    let line = out.lines().find(|l| l.starts_with("fold at mu = ")).unwrap_or_else(|| panic!("{out}"));
    assert!(line.ends_with("(the branch turns back; continuing on the other branch, branch 1)"), "{line}");
    let (_, kv) = read_parquet(&dir.path("m.parquet"));
    let folds: serde_json::Value =
        serde_json::from_str(&kv.iter().find(|(k, _)| k == "fmch.folds").unwrap().1).unwrap();
    let mu = folds[0]["value"].as_f64().unwrap();
    assert_eq!(folds[0]["speed"].as_f64(), Some(1.0));
    let printed: f64 = line["fold at mu = ".len()..].split_whitespace().next().unwrap().parse().unwrap();
    assert!((printed - mu).abs() < 6e-5, "{line} vs {mu}");
    let mu = mu.to_string();
    let out = fmch(
        &dir.0,
        &["continue", "--mu", &mu, "--from", "1.02", "--to", "0.9", "--out", "v.parquet", "--plot", "v.png"],
    );
    let line = out.lines().find(|l| l.starts_with("fold at v = ")).unwrap_or_else(|| panic!("{out}"));
    assert!(line.starts_with("fold at v = 1.0000 m/s"), "{line}");
}

#[test]
fn bad_parameters_are_refused_with_the_reason() {
    let dir = TempDir::new("param-bad");
    let refused = |args: &[&str], needles: &[&str]| {
        let mut all = vec!["continue"];
        all.extend_from_slice(args);
        all.extend_from_slice(&["--out", "x.parquet", "--plot", "x.png"]);
        let o = common::fmch(&dir.0, &all);
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        for n in needles {
            assert!(err.contains(n), "{args:?}: `{n}` not in {err}");
        }
        assert!(!dir.path("x.parquet").exists());
    };
    refused(&["--param", "stiffness", "--to", "1"], &["stiffness", "speed", "k_hip", "mu"]);
    refused(&["--param", "c"], &["--to"]);
    refused(&["--param", "psi0", "--to", "0.05"], &["`psi0`", "family"]);
    refused(&["--param", "k_hip", "--to", "150"], &["`k_hip`", "fmch"]);
    refused(&["--param", "mu", "--to", "1.5"], &["`mu`", "1.5", "--to"]);
    refused(&["--param", "c", "--from", "1.5", "--to", "0.3"], &["`c`", "--from"]);
    refused(&["--param", "c", "--psi0", "0.02", "--to", "0.3"], &["`psi0`"]);
    // Steps below the corrector's resolution, or not finite, name the flag
    // (a 1e-16 step reported the gait as ceasing to exist at its start; an
    // infinite max step moved the stability boundary).
    refused(&["--step", "1e-16", "--min-step", "1e-16", "--max-step", "1e-16"], &["`min_step`", "--min-step", "1e-6"]);
    refused(&["--max-step", "inf"], &["`max_step`", "--max-step"]);
    refused(&["--min-step", "NaN"], &["`min_step`", "--min-step"]);
    refused(&["--min-step", "0.03"], &["min_step <= step"]);
    // The start speed of continue is --from, and a bad l0 is l0's fault.
    refused(&["--from", "NaN"], &["`speed`", "--from"]);
    refused(&["--l0", "NaN"], &["`l0`", "--l0"]);
}
