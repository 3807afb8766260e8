//! End-to-end tests of `fmch vpp-fit`: simulated walks read as
//! `fmch simulate --out` writes them, single-support tables in CSV and
//! Parquet, and bad input (exit code 2 naming the column, or a flagged
//! row).

use arrow_array::{Array, Date32Array, Float32Array, Float64Array, RecordBatch, StringArray};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use std::path::Path;
use std::process::Output;
use std::sync::Arc;

mod common;
use common::{TempDir, fmch};

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn json_lines(o: &Output) -> Vec<serde_json::Value> {
    stdout(o).lines().map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}"))).collect()
}

fn f(v: &serde_json::Value, k: &str) -> f64 {
    v[k].as_f64().unwrap_or_else(|| panic!("{k} missing or null in {v}"))
}

/// `n` noise-free FMCH samples (eq. 12, `tau = c F (psi - psi0)`) over
/// psi in [-0.25, 0.25] with a varying leg force and constant length, so
/// the fit's c, psi0 and l_mean are known exactly.
fn fmch_rows(c: f64, psi0: f64, length: f64, n: usize) -> Vec<[f64; 5]> {
    (0..n)
        .map(|i| {
            let psi = -0.25 + 0.5 * i as f64 / (n.max(2) - 1) as f64;
            let force = 700.0 + 150.0 * (4.0 * psi).cos();
            [0.001 * i as f64, psi, c * force * (psi - psi0), force, length]
        })
        .collect()
}

fn write_csv(path: &Path, header: &str, rows: impl IntoIterator<Item = String>) {
    let mut s = format!("{header}\n");
    for r in rows {
        s.push_str(&r);
        s.push('\n');
    }
    std::fs::write(path, s).unwrap();
}

fn csv_rows(prefix: &str, rows: &[[f64; 5]]) -> Vec<String> {
    rows.iter().map(|r| format!("{prefix}{},{},{},{},{}", r[0], r[1], r[2], r[3], r[4])).collect()
}

fn read_table(path: &Path) -> Vec<RecordBatch> {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    ParquetRecordBatchReaderBuilder::try_new(file).unwrap().build().unwrap().map(|b| b.unwrap()).collect()
}

fn strings(b: &RecordBatch, name: &str) -> Vec<String> {
    let a = b.column_by_name(name).unwrap().as_any().downcast_ref::<StringArray>().unwrap();
    (0..a.len()).map(|i| a.value(i).to_string()).collect()
}

fn floats(b: &RecordBatch, name: &str) -> Vec<Option<f64>> {
    let a = b.column_by_name(name).unwrap().as_any().downcast_ref::<Float64Array>().unwrap();
    (0..a.len()).map(|i| (!a.is_null(i)).then(|| a.value(i))).collect()
}

#[test]
fn a_simulated_vpp_walk_is_read_as_written_and_its_vpp_recovered() {
    // Truth: the VPP controller's own parameters. The paper's Appendix
    // A-B bound the FMCH approximation of eq. 10 at 2 %.
    let dir = TempDir::new("vpp-walk");
    let o = fmch(
        &dir.0,
        &["simulate", "--hip", "vpp", "--r-vpp", "0.3", "--gamma", "0.05", "--steps", "10", "--out", "w.parquet"],
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let o = fmch(&dir.0, &["vpp-fit", "w.parquet", "--json", "--plot", "figs"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v = json_lines(&o);
    assert_eq!(v.len(), 1, "{}", stdout(&o));
    let g = &v[0];
    assert_eq!(g["status"], "ok");
    for k in ["c", "c_se", "psi0", "psi0_se", "r_vpp", "r_vpp_se", "gamma", "gamma_se", "r2", "l_mean", "r_h"] {
        assert!(g[k].is_f64(), "{k}: {g}");
    }
    assert!((f(g, "r_vpp") - 0.3).abs() < 0.02 * 0.3, "{g}");
    assert!((f(g, "gamma") - 0.05).abs() < 0.02 * 0.05, "{g}");
    // r_h comes from the file's metadata (the simulate default, 0.1 m).
    assert_eq!(f(g, "r_h"), 0.1);
    assert_eq!(g["simulated"]["hip"], "vpp");
    // The Parquet table: one row, the same numbers.
    let b = read_table(&dir.path("w.vpp-fit.parquet"));
    assert_eq!(b.iter().map(|b| b.num_rows()).sum::<usize>(), 1);
    assert_eq!(strings(&b[0], "status"), ["ok"]);
    assert_eq!(floats(&b[0], "r_vpp")[0], Some(f(g, "r_vpp")));
    // The figures are PNGs.
    for name in ["tau_over_f.png", "hip_torque.png", "grf_rays.png"] {
        let bytes = std::fs::read(dir.path("figs").join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(bytes.starts_with(b"\x89PNG") && bytes.len() > 5000, "{name}");
    }
    // The text table says the same and compares with the truth.
    let o = fmch(&dir.0, &["vpp-fit", "w.parquet", "--out", "again.parquet"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(out.contains("simulated with VPP control at r_vpp = 0.3 m, gamma = 0.05 rad"), "{out}");
    assert!(out.contains(" ok"), "{out}");
}

#[test]
fn a_simulated_fmch_walk_gives_back_c_and_psi0() {
    // eq. 12 holds exactly in the simulator: c and psi0 to rounding.
    let dir = TempDir::new("fmch-walk");
    let o = fmch(&dir.0, &["simulate", "--c", "0.3", "--psi0", "0.01", "--steps", "6", "--out", "w.parquet"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let o = fmch(&dir.0, &["vpp-fit", "w.parquet", "--json", "--group-by", "step"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v = json_lines(&o);
    // Steps 0..5, sorted numerically.
    let steps: Vec<&str> = v.iter().map(|g| g["group"]["step"].as_str().unwrap()).collect();
    assert_eq!(steps, ["0", "1", "2", "3", "4", "5"]);
    for g in &v {
        assert!((f(g, "c") - 0.3).abs() < 1e-10, "{g}");
        assert!((f(g, "psi0") - 0.01).abs() < 1e-9, "{g}");
    }
}

#[test]
fn a_csv_table_grouped_by_speed_gives_one_row_per_speed() {
    // Two speeds with different exact FMCH lines; r from eq. 18 computed
    // here independently: r = l c / (l - c), r_vpp = r - r_h,
    // gamma = r psi0 / r_vpp.
    let dir = TempDir::new("csv-groups");
    let mut rows = csv_rows("1.25,", &fmch_rows(0.2, -0.02, 0.95, 50));
    rows.extend(csv_rows("0.5,", &fmch_rows(0.3, 0.03, 0.97, 40)));
    write_csv(&dir.path("d.csv"), "speed,time,psi,tau,F,l", rows);
    let o = fmch(&dir.0, &["vpp-fit", "d.csv", "--group-by", "speed", "--r-h", "0.12", "--json", "--plot", "p"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v = json_lines(&o);
    assert_eq!(v.len(), 2);
    for (g, (speed, c, psi0, l)) in v.iter().zip([("0.5", 0.3, 0.03, 0.97), ("1.25", 0.2, -0.02, 0.95)]) {
        assert_eq!(g["group"]["speed"], speed);
        let r = l * c / (l - c);
        let r_vpp = r - 0.12;
        assert!((f(g, "c") - c).abs() < 1e-12 && (f(g, "psi0") - psi0).abs() < 1e-12, "{g}");
        assert!((f(g, "r_vpp") - r_vpp).abs() < 1e-11, "{g}");
        assert!((f(g, "gamma") - r * psi0 / r_vpp).abs() < 1e-11, "{g}");
    }
    let b = read_table(&dir.path("d.vpp-fit.parquet"));
    assert_eq!(strings(&b[0], "speed"), ["0.5", "1.25"]);
}

#[test]
fn a_parquet_table_with_f32_columns_and_string_groups_is_read() {
    let dir = TempDir::new("pq-table");
    let rows = fmch_rows(0.25, 0.0, 0.96, 30);
    let col = |k: usize| Arc::new(Float32Array::from_iter_values(rows.iter().map(|r| r[k] as f32))) as Arc<dyn Array>;
    let schema = Arc::new(Schema::new(vec![
        Field::new("subject", DataType::Utf8, false),
        Field::new("t", DataType::Float32, false),
        Field::new("psi", DataType::Float32, false),
        Field::new("tau", DataType::Float32, false),
        Field::new("force", DataType::Float32, false),
        Field::new("length", DataType::Float32, false),
    ]));
    let subject =
        Arc::new(StringArray::from_iter_values((0..rows.len()).map(|i| if i % 2 == 0 { "S1" } else { "S2" })));
    let batch = RecordBatch::try_new(schema.clone(), vec![subject, col(0), col(1), col(2), col(3), col(4)]).unwrap();
    let mut w = ArrowWriter::try_new(std::fs::File::create(dir.path("d.parquet")).unwrap(), schema, None).unwrap();
    w.write(&batch).unwrap();
    w.close().unwrap();
    let o = fmch(&dir.0, &["vpp-fit", "d.parquet", "--group-by", "subject", "--r-h", "0.1", "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v = json_lines(&o);
    assert_eq!(v.len(), 2);
    for g in &v {
        // f32 rounding of tau/F (relative 1e-7) limits the precision.
        assert!((f(g, "c") - 0.25).abs() < 1e-5, "{g}");
    }
    // A column of a type the reader does not take is named with its type.
    let schema = Arc::new(Schema::new(vec![Field::new("day", DataType::Date32, false)]));
    let day = Arc::new(Date32Array::from(vec![1, 2, 3])) as Arc<dyn Array>;
    let batch = RecordBatch::try_new(schema.clone(), vec![day]).unwrap();
    let mut w = ArrowWriter::try_new(std::fs::File::create(dir.path("e.parquet")).unwrap(), schema, None).unwrap();
    w.write(&batch).unwrap();
    w.close().unwrap();
    let o = fmch(&dir.0, &["vpp-fit", "e.parquet", "--group-by", "day", "--r-h", "0.1"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("column `day` has Parquet/Arrow type Date32"), "{}", stderr(&o));
}

/// Runs vpp-fit on a CSV and returns the output.
fn fit_csv(dir: &TempDir, header: &str, rows: Vec<String>, extra: &[&str]) -> Output {
    write_csv(&dir.path("d.csv"), header, rows);
    let mut args = vec!["vpp-fit", "d.csv", "--r-h", "0.1"];
    args.extend_from_slice(extra);
    fmch(&dir.0, &args)
}

#[test]
fn a_missing_column_is_refused_naming_it_and_the_accepted_names() {
    let dir = TempDir::new("missing");
    let rows: Vec<String> =
        fmch_rows(0.26, 0.0, 0.98, 20).iter().map(|r| format!("{},{},{},{}", r[0], r[1], r[2], r[4])).collect();
    let o = fit_csv(&dir, "t,psi,tau,length", rows, &[]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains("`force`") && e.contains("`F`") && e.contains("in N") && e.contains("t, psi, tau, length"),
        "{e}"
    );
    // A --group-by column that does not exist.
    let o = fit_csv(
        &dir,
        "t,psi,tau,force,length",
        csv_rows("", &fmch_rows(0.26, 0.0, 0.98, 20)),
        &["--group-by", "speed"],
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("`speed` (from --group-by)"), "{}", stderr(&o));
    // No r_h for a table that does not carry the model's parameters.
    write_csv(&dir.path("e.csv"), "t,psi,tau,force,length", csv_rows("", &fmch_rows(0.26, 0.0, 0.98, 20)));
    let o = fmch(&dir.0, &["vpp-fit", "e.csv"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--r-h"), "{}", stderr(&o));
}

#[test]
fn non_finite_and_non_numeric_values_are_refused_naming_line_and_column() {
    let dir = TempDir::new("nan");
    let mut rows = csv_rows("", &fmch_rows(0.26, 0.0, 0.98, 20));
    rows[4] = "0.004,0.1,nan,700,0.98".into();
    let o = fit_csv(&dir, "t,psi,tau,force,length", rows.clone(), &[]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    // Header is line 1, so the fifth data row is line 6.
    assert!(e.contains("line 6") && e.contains("column `tau`") && e.contains("finite"), "{e}");
    rows[4] = "0.004,0.1,abc,700,0.98".into();
    let o = fit_csv(&dir, "t,psi,tau,force,length", rows.clone(), &[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("`abc`, not a number"), "{}", stderr(&o));
    rows[4] = "0.004,0.1,3,700,-0.98".into();
    let o = fit_csv(&dir, "t,psi,tau,force,length", rows, &[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("column `length`") && stderr(&o).contains("> 0"), "{}", stderr(&o));
}

#[test]
fn leg_forces_near_zero_are_left_out_and_said_so() {
    let dir = TempDir::new("lowforce");
    let mut rows = csv_rows("", &fmch_rows(0.26, 0.0, 0.98, 20));
    // tau/F of these would be 1e6 m: they must not reach the fit.
    rows.push("0.1,0.2,0.001,1e-9,0.98".into());
    rows.push("0.2,0.2,0.001,0,0.98".into());
    let o = fit_csv(&dir, "t,psi,tau,force,length", rows, &["--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v = json_lines(&o);
    assert_eq!(v[0]["n_low_force"], 2);
    assert_eq!(v[0]["n_samples"], 20);
    assert!((f(&v[0], "c") - 0.26).abs() < 1e-12);
    assert!(stderr(&o).contains("2 samples with leg force below"), "{}", stderr(&o));
    // All forces near zero: nothing to fit, an error.
    let rows: Vec<String> = (0..10).map(|i| format!("{},{},0.001,1e-9,0.98", i, 0.01 * i as f64)).collect();
    let o = fit_csv(&dir, "t,psi,tau,force,length", rows, &["--min-force", "1"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("too_few_samples"), "{}", stderr(&o));
}

#[test]
fn too_few_samples_is_an_error_alone_and_a_flagged_row_in_a_group() {
    let dir = TempDir::new("few");
    let o = fit_csv(&dir, "t,psi,tau,force,length", csv_rows("", &fmch_rows(0.26, 0.0, 0.98, 2)), &[]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(e.contains("too_few_samples") && e.contains("at least 3"), "{e}");
    let mut rows = csv_rows("a,", &fmch_rows(0.26, 0.0, 0.98, 20));
    rows.extend(csv_rows("b,", &fmch_rows(0.26, 0.0, 0.98, 2)));
    let o = fit_csv(&dir, "trial,t,psi,tau,force,length", rows, &["--group-by", "trial", "--json", "--plot", "p"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v = json_lines(&o);
    assert_eq!((v[0]["status"].as_str(), v[1]["status"].as_str()), (Some("ok"), Some("too_few_samples")));
    assert!(v[1]["c"].is_null() && v[1]["r_vpp"].is_null() && v[1]["gamma"].is_null());
    assert!(stderr(&o).contains("warning: trial = b: too_few_samples"), "{}", stderr(&o));
    let b = read_table(&dir.path("d.vpp-fit.parquet"));
    assert_eq!(strings(&b[0], "status"), ["ok", "too_few_samples"]);
    assert_eq!(floats(&b[0], "gamma")[1], None);
    // The figures are drawn for the flagged group too (its panels say why).
    assert!(dir.path("p").join("grf_rays.png").is_file());
}

#[test]
fn a_gain_not_below_the_leg_length_is_flagged_not_a_number() {
    // c = 0.26 m with legs of 0.2 m: eq. 18 needs c < l_mean.
    let dir = TempDir::new("lmean");
    let o = fit_csv(&dir, "t,psi,tau,force,length", csv_rows("", &fmch_rows(0.26, 0.0, 0.2, 20)), &[]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(e.contains("c_not_below_l_mean") && e.contains("l_mean = 0.2"), "{e}");
    let mut rows = csv_rows("1,", &fmch_rows(0.26, 0.0, 0.2, 20));
    rows.extend(csv_rows("2,", &fmch_rows(0.26, 0.0, 0.98, 20)));
    let o = fit_csv(&dir, "speed,t,psi,tau,force,length", rows, &["--group-by", "speed", "--json", "--plot", "p"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v = json_lines(&o);
    assert_eq!(v[0]["status"], "c_not_below_l_mean");
    assert!(v[0]["c"].is_f64() && v[0]["r_vpp"].is_null() && v[0]["gamma"].is_null(), "{}", v[0]);
    assert_eq!(v[1]["status"], "ok");
}
