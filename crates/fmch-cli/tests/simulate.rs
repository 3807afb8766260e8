//! End-to-end tests of `fmch simulate`: they run the built binary in a
//! fresh temporary directory and read its outputs back.

use arrow_array::{Array, BooleanArray, Float64Array, Int64Array, RecordBatch, StringArray};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use std::process::Output;

/// A fresh directory under the system temp dir, removed on drop.
mod common;
use common::{TempDir, fmch};

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Rows of the per-step table: lines whose first field is a step number.
fn table_rows(out: &str) -> Vec<Vec<f64>> {
    out.lines()
        .filter_map(|l| {
            let fields: Vec<f64> = l.split_whitespace().map_while(|f| f.parse().ok()).collect();
            (fields.len() == 11).then_some(fields)
        })
        .collect()
}

#[test]
fn default_run_walks_twenty_steps() {
    let dir = TempDir::new("default");
    let o = fmch(&dir.0, &["simulate"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let out = stdout(&o);
    let rows = table_rows(&out);
    assert_eq!(rows.len(), 20, "{out}");
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(r[0], i as f64);
        // Paper's Table II case: speed stays near the initial 1 m/s
        // (docs/model.md: walking continues indefinitely).
        assert!((r[5] - 1.0).abs() < 0.05, "speed {}", r[5]);
        // Step start times increase.
        if i > 0 {
            assert!(r[1] > rows[i - 1][1]);
        }
    }
    assert!(out.contains("completed all 20 steps"), "{out}");
    assert!(out.contains("integrator:") && out.contains("accepted steps"), "{out}");
}

fn f64_col(batches: &[RecordBatch], name: &str) -> Vec<Option<f64>> {
    let mut v = Vec::new();
    for b in batches {
        let a = b.column_by_name(name).unwrap_or_else(|| panic!("column {name}"));
        let a = a.as_any().downcast_ref::<Float64Array>().unwrap_or_else(|| panic!("{name} is f64"));
        v.extend((0..a.len()).map(|i| (!a.is_null(i)).then(|| a.value(i))));
    }
    v
}

fn f64_vals(batches: &[RecordBatch], name: &str) -> Vec<f64> {
    f64_col(batches, name).into_iter().map(|x| x.unwrap_or_else(|| panic!("null in {name}"))).collect()
}

fn bool_col(batches: &[RecordBatch], name: &str) -> Vec<bool> {
    let mut v = Vec::new();
    for b in batches {
        let a = b.column_by_name(name).unwrap_or_else(|| panic!("column {name}"));
        let a = a.as_any().downcast_ref::<BooleanArray>().expect("bool column");
        v.extend((0..a.len()).map(|i| a.value(i)));
    }
    v
}

const COLUMNS: [&str; 30] = [
    "t",
    "step",
    "phase",
    "x",
    "y",
    "phi",
    "vx",
    "vy",
    "dphi",
    "x_h",
    "y_h",
    "leg1_contact",
    "leg1_foot_x",
    "leg1_length",
    "leg1_force",
    "leg1_psi",
    "leg1_torque",
    "leg1_grf_x",
    "leg1_grf_y",
    "leg1_hip_power",
    "leg2_contact",
    "leg2_foot_x",
    "leg2_length",
    "leg2_force",
    "leg2_psi",
    "leg2_torque",
    "leg2_grf_x",
    "leg2_grf_y",
    "leg2_hip_power",
    "torque_total",
];

#[test]
fn parquet_trajectory_is_consistent_with_the_model() {
    let dir = TempDir::new("parquet");
    let o = fmch(&dir.0, &["simulate", "--steps", "6", "--out", "traj.parquet"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let path = dir.path("traj.parquet");
    let file = std::fs::File::open(&path).expect("parquet file written");
    let builder = ParquetRecordBatchReaderBuilder::try_new(file).expect("a Parquet file");
    let kv: Vec<(String, String)> = builder
        .metadata()
        .file_metadata()
        .key_value_metadata()
        .expect("key-value metadata")
        .iter()
        .map(|k| (k.key.clone(), k.value.clone().unwrap_or_default()))
        .collect();
    let meta = |k: &str| kv.iter().find(|(key, _)| key == k).map(|(_, v)| v.clone());
    assert_eq!(meta("fmch.version").as_deref(), Some(env!("CARGO_PKG_VERSION")));
    let params: serde_json::Value = serde_json::from_str(&meta("fmch.params").expect("params")).unwrap();
    assert_eq!(params["mu"], 0.34);
    assert_eq!(params["hip"], "fmch");
    let initial: serde_json::Value = serde_json::from_str(&meta("fmch.initial").expect("initial")).unwrap();
    assert_eq!(initial["y_h"], 0.99);
    assert!(meta("fmch.options").expect("options").contains("rtol"));

    let batches: Vec<RecordBatch> = builder.build().unwrap().collect::<Result<_, _>>().unwrap();
    let schema = batches[0].schema();
    let names: Vec<&str> = schema.fields().iter().map(|f| f.name().as_str()).collect();
    assert_eq!(names, COLUMNS);

    let t = f64_vals(&batches, "t");
    assert!(t.len() > 1000, "6 steps of about 0.24 s at 1 ms: {}", t.len());
    assert_eq!(t[0], 0.0);
    assert!(t.windows(2).all(|w| w[1] >= w[0]), "t is non-decreasing");
    let steps: Vec<i64> = batches
        .iter()
        .flat_map(|b| {
            let a = b.column_by_name("step").unwrap().as_any().downcast_ref::<Int64Array>().unwrap();
            a.values().to_vec()
        })
        .collect();
    assert!(steps.windows(2).all(|w| w[1] >= w[0]));
    assert_eq!((steps[0], steps[steps.len() - 1]), (0, 5));
    let phases: Vec<String> = batches
        .iter()
        .flat_map(|b| {
            let a = b.column_by_name("phase").unwrap().as_any().downcast_ref::<StringArray>().unwrap();
            (0..a.len()).map(|i| a.value(i).to_string()).collect::<Vec<_>>()
        })
        .collect();
    for p in ["single_support_a", "double_support", "single_support_b"] {
        assert!(phases.iter().any(|x| x == p), "phase {p}");
    }

    // Independent checks against docs/model.md with the defaults
    // (m = 80, g = 9.81, l0 = 1, k_N = 40, r_h = 0.1, FMCH c = 0.26,
    // psi0 = 0).
    let (m, g, l0, k_n, r_h, c) = (80.0, 9.81, 1.0, 40.0, 0.1, 0.26);
    let k = k_n * m * g / l0;
    let x = f64_vals(&batches, "x");
    let y = f64_vals(&batches, "y");
    let phi = f64_vals(&batches, "phi");
    let xh = f64_vals(&batches, "x_h");
    let yh = f64_vals(&batches, "y_h");
    let total = f64_vals(&batches, "torque_total");
    let mut torque_sum = vec![0.0; t.len()];
    let mut contact_rows = 0;
    let mut both = 0;
    let c1 = bool_col(&batches, "leg1_contact");
    let c2 = bool_col(&batches, "leg2_contact");
    for i in 0..t.len() {
        // eq. 1: the hip sits r_h below the CoM on the trunk axis.
        assert!((xh[i] - (x[i] - r_h * phi[i].cos())).abs() < 1e-12);
        assert!((yh[i] - (y[i] - r_h * phi[i].sin())).abs() < 1e-12);
        assert!(c1[i] || c2[i], "some leg is always on the ground in walking");
        both += usize::from(c1[i] && c2[i]);
    }
    assert!(both > 0, "double support rows exist");
    for leg in ["leg1", "leg2"] {
        let contact = bool_col(&batches, &format!("{leg}_contact"));
        let foot = f64_col(&batches, &format!("{leg}_foot_x"));
        let len = f64_col(&batches, &format!("{leg}_length"));
        let psi = f64_col(&batches, &format!("{leg}_psi"));
        let force = f64_vals(&batches, &format!("{leg}_force"));
        let tau = f64_vals(&batches, &format!("{leg}_torque"));
        let gx = f64_vals(&batches, &format!("{leg}_grf_x"));
        let gy = f64_vals(&batches, &format!("{leg}_grf_y"));
        for i in 0..t.len() {
            torque_sum[i] += tau[i];
            if !contact[i] {
                assert!(foot[i].is_none() && len[i].is_none() && psi[i].is_none());
                assert_eq!((force[i], tau[i], gx[i], gy[i]), (0.0, 0.0, 0.0, 0.0));
                continue;
            }
            contact_rows += 1;
            let (xf, l, ps) = (foot[i].unwrap(), len[i].unwrap(), psi[i].unwrap());
            let dx = xh[i] - xf;
            // Leg length from the foot to the hip.
            assert!((l - dx.hypot(yh[i])).abs() < 1e-12);
            // Spring force F = K (l0 - l), compression positive.
            assert!((force[i] - k * (l0 - l)).abs() < 1e-9 * k, "F at row {i}");
            assert!(force[i] >= -1e-6, "a leg never pulls on the ground");
            // Hip angle psi = theta - phi and FMCH torque tau = c F psi (eq. 12).
            let theta = yh[i].atan2(dx);
            assert!((ps - (theta - phi[i])).abs() < 1e-9);
            assert!((tau[i] - c * force[i] * ps).abs() < 1e-9 * (1.0 + tau[i].abs()));
            // GRF of a massless leg (eq. 2, 5).
            assert!((gx[i] - (force[i] * dx / l + tau[i] * yh[i] / (l * l))).abs() < 1e-8);
            assert!((gy[i] - (force[i] * yh[i] / l - tau[i] * dx / (l * l))).abs() < 1e-8);
        }
    }
    assert!(contact_rows > t.len());
    for i in 0..t.len() {
        assert!((total[i] - torque_sum[i]).abs() < 1e-12);
    }
    let leftovers: Vec<_> = std::fs::read_dir(&dir.0)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".tmp-"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
}

#[test]
fn out_replaces_an_existing_file() {
    let dir = TempDir::new("replace");
    std::fs::write(dir.path("t.parquet"), b"old contents").unwrap();
    let o = fmch(&dir.0, &["simulate", "--steps", "2", "--out", "t.parquet"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let bytes = std::fs::read(dir.path("t.parquet")).unwrap();
    assert_eq!(&bytes[..4], b"PAR1");
    assert_eq!(&bytes[bytes.len() - 4..], b"PAR1");
}

#[test]
fn plot_writes_a_png() {
    let dir = TempDir::new("plot");
    let o = fmch(&dir.0, &["simulate", "--steps", "8", "--plot", "fig3.png"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let bytes = std::fs::read(dir.path("fig3.png")).expect("png written");
    assert!(bytes.len() > 10_000, "{} bytes", bytes.len());
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
}

#[test]
fn invalid_parameter_exits_2_naming_field_and_range() {
    let dir = TempDir::new("badmu");
    let o = fmch(&dir.0, &["simulate", "--mu", "1.5"]);
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert!(err.contains("`mu`") && err.contains("[0, 1]"), "{err}");
    assert_eq!(err.lines().count(), 1, "one line: {err}");
    assert!(!err.contains("panicked"));
    assert!(stdout(&o).is_empty());
}

#[test]
fn bad_flag_values_exit_2() {
    let dir = TempDir::new("badflags");
    for args in [
        &["simulate", "--steps", "0"][..],
        &["simulate", "--dt", "-1"],
        &["simulate", "--hip", "spring"],
        &["simulate", "--k-n", "abc"],
        &["simulate", "--rtol", "1"],
        &["simulate", "--y-h-min", "2"],
        &["simulate", "--vx", "nan"],
        &["simulate", "--out", "missing-dir/x.parquet"],
        &["simulate", "--plot", "fig.txt"],
    ] {
        let o = fmch(&dir.0, args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(!stderr(&o).contains("panicked"), "{args:?}");
    }
}

#[test]
fn config_unknown_key_exits_2_naming_file_and_key() {
    let dir = TempDir::new("badconfig");
    std::fs::write(dir.path("run.toml"), "[params]\nmu = 0.3\nstiffness = 20\n").unwrap();
    let o = fmch(&dir.0, &["simulate", "--config", "run.toml"]);
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert!(err.contains("run.toml") && err.contains("stiffness"), "{err}");
    assert!(err.contains("line 3"), "{err}");

    std::fs::write(dir.path("type.toml"), "[options.limits]\nt_max = \"long\"\n").unwrap();
    let o = fmch(&dir.0, &["simulate", "--config", "type.toml"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("options.limits.t_max"), "{}", stderr(&o));

    let o = fmch(&dir.0, &["simulate", "--config", "absent.toml"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("absent.toml"));
}

#[test]
fn config_values_are_overridden_by_flags() {
    let dir = TempDir::new("config");
    std::fs::write(
        dir.path("run.toml"),
        "[params]\nmu = 0.3\nc = 0.2\n\n[initial]\nvx = 1.1\n\n[options.integrator]\nrtol = 1e-7\n",
    )
    .unwrap();
    let o = fmch(&dir.0, &["simulate", "--config", "run.toml", "--c", "0.25", "--steps", "3"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(out.contains("c = 0.25 m") && out.contains("mu = 0.3)"), "{out}");
    assert!(out.contains("vx = 1.1 m/s"), "{out}");
}

#[test]
fn other_hip_controllers_run() {
    let dir = TempDir::new("hips");
    for (args, head) in [
        (&["--hip", "linear", "--k-hip", "150"][..], "hip linear (k_hip = 150 N m/rad"),
        (&["--hip", "vpp", "--r-vpp", "0.3", "--gamma", "0.05"], "hip vpp (r_vpp = 0.3 m, gamma = 0.05 rad)"),
        (&["--hip", "fmch-general"], "hip fmch-general"),
        (&["--hip", "none"], "hip none"),
    ] {
        let mut all = vec!["simulate", "--steps", "4"];
        all.extend_from_slice(args);
        let o = fmch(&dir.0, &all);
        assert_eq!(o.status.code(), Some(0), "{args:?}: {}", stderr(&o));
        let out = stdout(&o);
        assert!(out.contains(head), "{out}");
        assert!(out.contains("integrator:"), "{out}");
    }
}

#[test]
fn a_failed_gait_is_reported_and_exits_0() {
    let dir = TempDir::new("fail");
    // A steep VBLA angle with a soft leg puts the touchdown height above the
    // mid-stance hip height (docs/model.md).
    let o = fmch(&dir.0, &["simulate", "--mu", "0.9", "--k-n", "10", "--plot", "f.png", "--out", "f.parquet"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(out.contains("stopped: step 0 failed") && out.contains("swing_foot_below_ground"), "{out}");
    assert!(dir.path("f.png").exists() && dir.path("f.parquet").exists());
}

#[test]
fn json_lines_carry_every_step_and_what_the_walk_ran_with() {
    // The same walk as the text table: the JSON step lines must give the
    // text's numbers (independent formatting of the same walk) and the
    // summary line must echo the flags.
    let dir = TempDir::new("json");
    let args = ["simulate", "--steps", "5", "--dphi", "-1e-3", "--c", "0.3"];
    let text = fmch(&dir.0, &args);
    assert_eq!(text.status.code(), Some(0), "{}", stderr(&text));
    let rows = table_rows(&stdout(&text));
    let o = fmch(&dir.0, &[&args[..], &["--json"]].concat());
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let lines: Vec<serde_json::Value> =
        stdout(&o).lines().map(|l| serde_json::from_str(l).expect("one JSON object per line")).collect();
    assert_eq!(lines.len(), 6);
    for (k, (l, r)) in lines[..5].iter().zip(&rows).enumerate() {
        assert_eq!(l["type"], "step");
        assert_eq!(l["step"], k);
        // The table prints step length with 4 decimals and speed with 4.
        assert!((l["step_length"].as_f64().unwrap() - r[2]).abs() < 1e-4, "{l} {r:?}");
        assert!((l["mean_speed"].as_f64().unwrap() - r[5]).abs() < 1e-4);
        assert!(l["next"]["y_h"].as_f64().unwrap() > 0.9);
    }
    // Consecutive steps: each starts where the previous one ended.
    for w in lines[..5].windows(2) {
        let end = w[0]["t_start"].as_f64().unwrap() + w[0]["step_time"].as_f64().unwrap();
        assert!((w[1]["t_start"].as_f64().unwrap() - end).abs() < 1e-12);
    }
    let s = &lines[5];
    assert_eq!(s["type"], "summary");
    assert_eq!((s["steps_requested"].as_u64(), s["steps_completed"].as_u64()), (Some(5), Some(5)));
    assert_eq!(s["outcome"], "completed");
    assert_eq!(s["params"]["c"], 0.3);
    assert_eq!(s["initial"]["dphi"], -1e-3, "a negative value in e-notation is accepted");
    assert_eq!(s["options"]["integrator"]["rtol"], 1e-8);
    assert!(s["stats"]["rhs_evals"].as_u64().unwrap() > 0);
    // A failed walk says where.
    let o = fmch(&dir.0, &["simulate", "--steps", "3", "--y-h", "0.6", "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let last: serde_json::Value = serde_json::from_str(stdout(&o).lines().last().unwrap()).unwrap();
    assert_eq!(last["outcome"], "failed");
    assert!(last["failure"]["reason"].is_string(), "{last}");
}

#[test]
fn temporaries_of_a_killed_write_are_cleaned_up() {
    // A write killed between creating its temporary file and the rename
    // leaves `.<stem>.tmp-<pid>.<ext>`; the next write of the same output
    // removes it (its process is gone) and says so.
    let dir = TempDir::new("stale-temp");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_fmch")).arg("--version").spawn().unwrap();
    let dead = child.id();
    child.wait().unwrap();
    let stale = dir.path(&format!(".w.tmp-{dead}.parquet"));
    std::fs::write(&stale, vec![0u8; 1000]).unwrap();
    let other = dir.path(".other.tmp-1.parquet");
    std::fs::write(&other, b"not ours").unwrap();
    let o = fmch(&dir.0, &["simulate", "--steps", "1", "--out", "w.parquet"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(!stale.exists(), "the stale temporary file is still there");
    assert!(stderr(&o).contains("left by an earlier run"), "{}", stderr(&o));
    assert!(other.exists(), "a temporary file of another output was removed");
    assert!(dir.path("w.parquet").is_file());
}

/// A long `--out` is streamed in row groups of 65,536 rows, and holds
/// exactly the samples an in-process `TrajectoryRecorder` takes of the same
/// walk (an independent recording, not through the CLI's streaming code);
/// the walk's outcome is still in the footer's metadata.
#[test]
fn a_long_trajectory_is_streamed_in_row_groups_with_every_sample() {
    use fmch_model::{Model, Params, SectionState, SimOptions, TrajectoryRecorder, walk};
    let dir = TempDir::new("stream");
    let o = fmch(&dir.0, &["simulate", "--steps", "300", "--dt", "0.0005", "--out", "long.parquet"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let builder = ParquetRecordBatchReaderBuilder::try_new(std::fs::File::open(dir.path("long.parquet")).unwrap())
        .expect("a Parquet file");
    let groups = builder.metadata().num_row_groups();
    let has_stats = builder
        .metadata()
        .file_metadata()
        .key_value_metadata()
        .is_some_and(|kv| kv.iter().any(|k| k.key == "fmch.stats"));
    let batches: Vec<RecordBatch> = builder.build().unwrap().collect::<Result<_, _>>().unwrap();
    let t = f64_vals(&batches, "t");
    let params = Params::default();
    let mut rec = TrajectoryRecorder::new(Model::new(&params), 0.0005);
    walk(&params, &SimOptions::default(), &SectionState::default(), 300, &mut rec).unwrap();
    assert_eq!(t.len(), rec.points.len());
    assert!(t.iter().zip(&rec.points).all(|(a, p)| a.to_bits() == p.t.to_bits()));
    assert_eq!(groups, rec.points.len().div_ceil(65_536), "row groups of 65,536 rows");
    assert!(groups >= 2 && has_stats);
    assert!(stderr(&o).contains(&format!("wrote {} trajectory rows", t.len())));
}
