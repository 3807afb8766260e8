//! End-to-end tests of the `basin` analysis and of the robustness columns:
//! thread-count independence, shards and resume, the fractions, refinement
//! against a uniform grid, and bad input.

mod common;
use arrow_array::{Array, Float64Array, Int64Array, RecordBatch, StringArray};
use common::Scratch;
use fmch_model::{NoObserver, Params, SectionState, walk};
use fmch_sweep::{NoProgress, RunOptions, Shard, Spec, run};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use std::collections::BTreeMap;
use std::fs::File;
use std::path::Path;

/// Two points (speeds 0.95 and 1.0), a 9 x 9 phi x phi' grid refined once.
const SMALL: &str = r#"
name = "small-basin"
analysis = "basin"
hips = ["fmch"]

[[axis]]
name = "speed"
values = [0.95, 1.0]

[basin]
steps = 15
tol = 1e-6
x = { coord = "phi", from = -0.12, to = 0.12, num = 9 }
y = { coord = "dphi", from = -1.6, to = 1.6, num = 9 }
refine = 1

[layout]
chunk_size = 1
chunks_per_part = 1
"#;

/// A fresh, empty folder for one test, removed when it passes.
fn scratch(name: &str) -> Scratch {
    Scratch::new("basin", name)
}

fn opts(out: &Path, threads: usize) -> RunOptions {
    RunOptions { out: out.to_path_buf(), threads: Some(threads), ..Default::default() }
}

/// Every `.parquet` file of a folder, by name.
fn files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.ends_with(".parquet"))
        .map(|n| (n.clone(), std::fs::read(dir.join(&n)).unwrap()))
        .collect()
}

fn read(path: &Path) -> Vec<RecordBatch> {
    ParquetRecordBatchReaderBuilder::try_new(File::open(path).unwrap())
        .unwrap()
        .build()
        .unwrap()
        .map(|b| b.unwrap())
        .collect()
}

fn rows(dir: &Path) -> Vec<RecordBatch> {
    let mut names: Vec<String> = files(dir).into_keys().filter(|n| n.starts_with("part-")).collect();
    names.sort();
    names.iter().flat_map(|n| read(&dir.join(n))).collect()
}

fn f64s(bs: &[RecordBatch], name: &str) -> Vec<Option<f64>> {
    bs.iter()
        .flat_map(|b| {
            let a = b.column_by_name(name).unwrap().as_any().downcast_ref::<Float64Array>().unwrap().clone();
            (0..a.len()).map(move |i| a.is_valid(i).then(|| a.value(i)))
        })
        .collect()
}

fn i64s(bs: &[RecordBatch], name: &str) -> Vec<Option<i64>> {
    bs.iter()
        .flat_map(|b| {
            let a = b.column_by_name(name).unwrap().as_any().downcast_ref::<Int64Array>().unwrap().clone();
            (0..a.len()).map(move |i| a.is_valid(i).then(|| a.value(i)))
        })
        .collect()
}

fn strs(bs: &[RecordBatch], name: &str) -> Vec<Option<String>> {
    bs.iter()
        .flat_map(|b| {
            let a = b.column_by_name(name).unwrap().as_any().downcast_ref::<StringArray>().unwrap().clone();
            (0..a.len()).map(move |i| a.is_valid(i).then(|| a.value(i).to_string())).collect::<Vec<_>>()
        })
        .collect()
}

#[test]
fn basin_files_do_not_depend_on_threads_shards_or_resume() {
    let spec = Spec::parse("small.toml", SMALL).unwrap();
    let (one, two, sharded) = (scratch("t1"), scratch("t2"), scratch("sh"));
    let a = run(&spec, &opts(&one, 1), &NoProgress).unwrap();
    assert_eq!((a.counts.points, a.counts.ok), (2, 2), "{a}");
    assert!(a.to_string().contains("2 mapped"), "{a}");
    run(&spec, &opts(&two, 2), &NoProgress).unwrap();
    let reference = files(&one.join("small-basin"));
    assert!(reference.contains_key("_basins.parquet"));
    assert_eq!(files(&two.join("small-basin")), reference, "1 thread against 2");
    for index in 0..2 {
        let o = RunOptions { shard: Shard { index, count: 2 }, ..opts(&sharded, 1) };
        run(&spec, &o, &NoProgress).unwrap();
    }
    let last = run(&spec, &opts(&sharded, 2), &NoProgress).unwrap();
    assert_eq!(last.computed, 0, "{last}");
    assert_eq!(files(&sharded.join("small-basin")), reference, "shards, then one unsharded run");
    // A lost part is recomputed to the same bytes, and the summary redone.
    let dir = two.join("small-basin");
    std::fs::remove_file(dir.join("part-000001-000001.parquet")).unwrap();
    let r = run(&spec, &opts(&two, 2), &NoProgress).unwrap();
    assert_eq!((r.computed, r.resumed), (1, 1), "{r}");
    assert_eq!(files(&dir), reference, "resumed");
}

/// `_basins.parquet` read back with parquet's Arrow reader: the columns
/// after the prefix are [`BasinSummaryRow`]'s (names, types, nullability,
/// units), the whole schema is the documented one, and a point's rows carry
/// the values the row struct was given (not shifted by a column).
#[test]
fn the_basins_file_is_the_prefix_and_the_row_struct() {
    use fmch_sweep::basin::BasinSummaryRow;
    use fmch_sweep::rows::Row as _;
    let spec = Spec::parse("small.toml", SMALL).unwrap();
    let out = scratch("schema");
    run(&spec, &opts(&out, 2), &NoProgress).unwrap();
    let path = out.join("small-basin/_basins.parquet");
    let b = ParquetRecordBatchReaderBuilder::try_new(File::open(&path).unwrap()).unwrap();
    let file = b.schema().clone();
    let batches: Vec<RecordBatch> = b.build().unwrap().map(|b| b.unwrap()).collect();
    let want = fmch_sweep::table::schema(&fmch_sweep::table::basin_summary_columns());
    assert_eq!(file.fields(), want.fields());
    let row = BasinSummaryRow::schema();
    let n = file.index_of("status").unwrap();
    assert_eq!(&file.fields()[n..], &row.fields()[..], "the columns after the prefix are the row struct's");
    assert_eq!(file.field(n - 1).name(), "i_sample");
    assert_eq!(file.field_with_name("boundary_basin_entropy").unwrap().metadata()["unit"], "nat");
    // Two mapped points, each with n_eff = 81 base cells and 18 x 18
    // uniform cells; the rows of a point share its survived fraction.
    let (st, n_eff, uni) = (strs(&batches, "status"), i64s(&batches, "n_eff"), i64s(&batches, "uniform_cells"));
    assert!(st.iter().all(|s| s.as_deref() == Some("ok")));
    assert!(n_eff.iter().all(|&x| x == Some(81)) && uni.iter().all(|&x| x == Some(18 * 18)));
    let (cells, frac) = (i64s(&batches, "cells"), f64s(&batches, "fraction"));
    assert!(cells.iter().all(|c| c.is_some_and(|c| c >= 1)) && frac.iter().all(|f| f.is_some_and(|f| f > 0.0)));
}

#[test]
fn weights_and_fractions_add_up_and_agree_with_the_cells() {
    let spec = Spec::parse("small.toml", SMALL).unwrap();
    let out = scratch("fractions");
    run(&spec, &opts(&out, 2), &NoProgress).unwrap();
    let dir = out.join("small-basin");
    let cells = rows(&dir);
    let (ids, labels, weights) = (i64s(&cells, "point_id"), strs(&cells, "label"), f64s(&cells, "weight"));
    // Per point: weights sum to 1 (areas of the leaves of the refinement).
    let mut by_label: BTreeMap<(i64, String), f64> = BTreeMap::new();
    let mut total: BTreeMap<i64, f64> = BTreeMap::new();
    for i in 0..ids.len() {
        let (id, w) = (ids[i].unwrap(), weights[i].unwrap());
        *total.entry(id).or_default() += w;
        *by_label.entry((id, labels[i].clone().unwrap())).or_default() += w;
    }
    for (id, t) in &total {
        assert!((t - 1.0).abs() < 1e-12, "point {id}: weights sum to {t}");
    }
    // The summary file's fractions are those sums, one row per label.
    let sum = read(&dir.join("_basins.parquet"));
    let (sid, slab, sfrac) = (i64s(&sum, "point_id"), strs(&sum, "label"), f64s(&sum, "fraction"));
    assert_eq!(sid.len(), by_label.len());
    for i in 0..sid.len() {
        let key = (sid[i].unwrap(), slab[i].clone().unwrap());
        assert!((sfrac[i].unwrap() - by_label[&key]).abs() < 1e-12, "{key:?}");
    }
    // Both kinds of outcome occur on this map: it is not all one label.
    assert!(by_label.keys().any(|k| k.1 == "walking" || k.1 == "converged"));
    assert!(by_label.keys().any(|k| k.1 != "walking" && k.1 != "converged"));
    // Cost: refinement computed fewer trajectories than the 18 x 18 grid.
    let (ev, uni) = (i64s(&sum, "cells_evaluated"), i64s(&sum, "uniform_cells"));
    assert_eq!(uni[0], Some(18 * 18));
    assert!(ev[0].unwrap() < 18 * 18 && ev[0].unwrap() > 81, "{ev:?}");
    // Every start differs from the gait in phi and dphi only.
    let gy = f64s(&cells, "gait_y_h");
    let sy = f64s(&cells, "start_y_h");
    assert!(gy.iter().zip(&sy).all(|(a, b)| a == b));
}

/// Refinement against the uniform grid of the same finest resolution: each
/// cell of level 1 is the cell of a uniform 2n x 2n grid with the same
/// centre, so its label must be the one the uniform map computed there
/// (an independent run); and the refined map's fractions must be close to
/// the uniform map's (they differ only where an unrefined base cell hides
/// detail).
#[test]
fn refined_cells_match_a_uniform_grid_of_the_finest_resolution() {
    let refined = Spec::parse("r.toml", &SMALL.replace("values = [0.95, 1.0]", "values = [1.0]")).unwrap();
    // 9 cells of width w = 0.03 from -0.12: level-1 centres -0.1275 + k 0.015.
    let uniform_text = SMALL
        .replace("values = [0.95, 1.0]", "values = [1.0]")
        .replace("name = \"small-basin\"", "name = \"uniform\"")
        .replace("from = -0.12, to = 0.12, num = 9", "from = -0.1275, to = 0.1275, num = 18")
        .replace("from = -1.6, to = 1.6, num = 9", "from = -1.7, to = 1.7, num = 18")
        .replace("refine = 1", "refine = 0");
    let uniform = Spec::parse("u.toml", &uniform_text).unwrap();
    let out = scratch("refine");
    run(&refined, &opts(&out, 2), &NoProgress).unwrap();
    run(&uniform, &opts(&out, 2), &NoProgress).unwrap();
    let (r, u) = (rows(&out.join("small-basin")), rows(&out.join("uniform")));
    let ul: BTreeMap<(i64, i64), String> = i64s(&u, "i_cell_x")
        .into_iter()
        .zip(i64s(&u, "i_cell_y"))
        .zip(strs(&u, "label"))
        .map(|((x, y), l)| ((x.unwrap(), y.unwrap()), l.unwrap()))
        .collect();
    assert_eq!(ul.len(), 18 * 18);
    let (lev, rx, ry, rl) = (i64s(&r, "level"), i64s(&r, "i_cell_x"), i64s(&r, "i_cell_y"), strs(&r, "label"));
    let (bx, ux, by, uy) = (f64s(&r, "basin_x"), f64s(&u, "basin_x"), f64s(&r, "basin_y"), f64s(&u, "basin_y"));
    let upos: BTreeMap<(i64, i64), (f64, f64)> = i64s(&u, "i_cell_x")
        .into_iter()
        .zip(i64s(&u, "i_cell_y"))
        .zip(ux.iter().zip(&uy))
        .map(|((x, y), (a, b))| ((x.unwrap(), y.unwrap()), (a.unwrap(), b.unwrap())))
        .collect();
    let mut fine = 0;
    for i in 0..lev.len() {
        if lev[i] == Some(1) {
            fine += 1;
            let key = (rx[i].unwrap(), ry[i].unwrap());
            let (x, y) = upos[&key];
            assert!((bx[i].unwrap() - x).abs() < 1e-12 && (by[i].unwrap() - y).abs() < 1e-12, "centre of {key:?}");
            assert_eq!(rl[i].as_ref(), Some(&ul[&key]), "label of {key:?}");
        }
    }
    assert!(fine > 0, "the boundary was refined");
    let frac = |dir: &Path| -> BTreeMap<String, f64> {
        let s = read(&dir.join("_basins.parquet"));
        strs(&s, "label")
            .into_iter()
            .map(|l| l.unwrap())
            .zip(f64s(&s, "fraction").into_iter().map(|f| f.unwrap()))
            .collect()
    };
    let (fr, fu) = (frac(&out.join("small-basin")), frac(&out.join("uniform")));
    for (label, f) in &fu {
        let g = fr.get(label).copied().unwrap_or(0.0);
        assert!((f - g).abs() < 0.05, "{label}: uniform {f}, refined {g}");
    }
}

/// A fixed-points sweep with `[robustness]`: the critical kick it reports
/// is checked with plain `fmch_model::walk` calls (not the bisection code):
/// the walk from the gait kicked by `crit` fails within the steps, the one
/// kicked by `crit (1 - 2 rtol)` does not.
#[test]
fn robustness_columns_bracket_the_critical_kick() {
    let text = r#"
name = "rob"
analysis = "fixed-points"
hips = ["fmch"]
[params]
speed = 1.0
[robustness]
directions = ["dphi_pos", "vx_neg"]
steps = 20
"#;
    let spec = Spec::parse("rob.toml", text).unwrap();
    let out = scratch("rob");
    run(&spec, &opts(&out, 2), &NoProgress).unwrap();
    let b = rows(&out.join("rob"));
    assert_eq!(b.iter().map(|b| b.num_rows()).sum::<usize>(), 1);
    let crit = f64s(&b, "crit_dphi_pos")[0].expect("a kick up to 10 rad/s fells the gait");
    assert!(strs(&b, "crit_dphi_pos_failure")[0].as_deref().is_some_and(|f| f != "none"));
    assert!(f64s(&b, "crit_vx_neg")[0].is_some());
    // Not asked for: null, not zero.
    assert_eq!((f64s(&b, "crit_y_h_pos")[0], strs(&b, "crit_y_h_pos_failure")[0].clone()), (None, None));
    let z = SectionState::from_array(SectionState::NAMES.map(|c| f64s(&b, c)[0].unwrap()));
    let sim = fmch_sweep::analysis::walk_sim(&fmch_poincare::FixedPointOptions::default());
    let fails = |s: f64| {
        let w = walk(&Params::default(), &sim, &SectionState { dphi: z.dphi + s, ..z }, 20, &mut NoObserver).unwrap();
        w.failure.is_some()
    };
    assert!(fails(crit), "kick {crit}");
    assert!(!fails(crit * (1.0 - 2e-3)), "kick {crit} (1 - 2 rtol)");
}

/// A custom direction along +dphi in scaled coordinates, with its max the
/// named direction's 10 rad/s in scaled units (10 / sqrt(g / l0)), scans the
/// same SI sizes: its critical size times sqrt(g / l0) is the named one's.
/// A doubled vector is normalised to the same direction. Rows without a
/// gait keep the custom cells null.
#[test]
fn custom_robustness_directions_are_scaled_section_coordinates() {
    let max = 10.0 / 9.81f64.sqrt();
    let text = format!(
        r#"
name = "custom"
analysis = "fixed-points"
hips = ["fmch"]
[[axis]]
name = "speed"
values = [0.02, 1.0]
[robustness]
directions = ["dphi_pos"]
steps = 20
[[robustness.custom]]
name = "kick"
vector = [0.0, 0.0, 0.0, 0.0, 2.0]
max = {max}
"#
    );
    let spec = Spec::parse("c.toml", &text).unwrap();
    let out = scratch("custom");
    run(&spec, &opts(&out, 1), &NoProgress).unwrap();
    let b = rows(&out.join("custom"));
    let (named, custom) = (f64s(&b, "crit_dphi_pos"), f64s(&b, "crit_custom_kick"));
    let status = strs(&b, "status");
    let walking = status.iter().position(|s| s.as_deref() == Some("converged")).expect("a gait at 1 m/s");
    let (n, c) = (named[walking].unwrap(), custom[walking].unwrap());
    assert!((c * 9.81f64.sqrt() - n).abs() < 1e-9 * n, "{c} scaled vs {n}");
    let failed = status.iter().position(|s| s.as_deref() != Some("converged")).expect("no gait at 0.02 m/s");
    assert_eq!((custom[failed], strs(&b, "crit_custom_kick_failure")[failed].clone()), (None, None));
    let bad = text.replace("vector = [0.0, 0.0, 0.0, 0.0, 2.0]", "vector = [0.0, 0.0, 0.0, 0.0, 0.0]");
    let e = Spec::parse("c.toml", &bad).unwrap_err().to_string();
    assert!(e.contains("robustness.custom[0].vector"), "{e}");
}

#[test]
fn points_without_a_map_say_why() {
    // Gait index 3 at a point with one gait; a y_h box below the ground.
    let text = SMALL.replace("[basin]", "[basin]\ngait = 3").replace("values = [0.95, 1.0]", "values = [1.0]");
    let out = scratch("why");
    let s = run(&Spec::parse("g.toml", &text).unwrap(), &opts(&out, 1), &NoProgress).unwrap();
    assert_eq!((s.counts.ok, s.counts.failed.get("no_such_gait").copied()), (0, Some(1)), "{s}");
    let b = rows(&out.join("small-basin"));
    assert_eq!(strs(&b, "status"), vec![Some("no_such_gait".to_string())]);
    assert!(strs(&b, "error")[0].as_deref().unwrap().contains("asks for gait 3; the search found 1"));
    let text = SMALL
        .replace("name = \"small-basin\"", "name = \"ground\"")
        .replace("coord = \"phi\", from = -0.12, to = 0.12", "coord = \"y_h\", from = -1.2, to = 0.0")
        .replace("values = [0.95, 1.0]", "values = [1.0]");
    let s = run(&Spec::parse("y.toml", &text).unwrap(), &opts(&out, 1), &NoProgress).unwrap();
    assert_eq!(s.counts.failed.get("invalid_map").copied(), Some(1), "{s}");
    let b = rows(&out.join("ground"));
    assert!(strs(&b, "error")[0].as_deref().unwrap().contains("at or below the ground"));
    // The summary file has the point, with its status and no label.
    let sum = read(&out.join("ground/_basins.parquet"));
    assert_eq!((strs(&sum, "status")[0].as_deref(), strs(&sum, "label")[0].clone()), (Some("invalid_map"), None));
}

#[test]
fn bad_basin_specs_are_refused_naming_the_key() {
    let cases = [
        ("coord = \"phi\"", "coord = \"theta\"", "basin.x.coord"),
        ("steps = 15", "steps = 0", "basin.steps"),
        ("refine = 1", "refine = 7", "basin.refine"),
        ("num = 9 }\ny", "num = 1 }\ny", "basin.x.num"),
        ("from = -0.12, to = 0.12", "from = 0.12, to = -0.12", "basin.x"),
        ("coord = \"dphi\"", "coord = \"phi\"", "basin.y.coord"),
        ("tol = 1e-6", "tol = 0.0", "basin.tol"),
    ];
    for (from, to, key) in cases {
        let text = SMALL.replacen(from, to, 1);
        let e = Spec::parse("bad.toml", &text).expect_err(to).to_string();
        assert!(e.contains(key), "{to}: {e}");
    }
    let e = Spec::parse("bad.toml", &SMALL.replace("[layout]", "[options]\nflood = true\n[layout]")).unwrap_err();
    assert!(e.to_string().contains("options.flood"), "{e}");
    let e = Spec::parse("bad.toml", &format!("{SMALL}\n[robustness]\ndirections = [\"up\"]\n")).unwrap_err();
    assert!(e.to_string().contains("robustness.directions[0]"), "{e}");
    let no_map =
        SMALL.replace("x = { coord", "# x = { coord").replace("y = { coord", "# y = { coord").replace("refine = 1", "");
    let e = Spec::parse("bad.toml", &no_map).unwrap_err();
    assert!(e.to_string().contains("neither"), "{e}");
}

#[test]
fn a_gaussian_sample_map_is_seeded_and_labelled() {
    let text = r#"
name = "sample"
analysis = "basin"
hips = ["fmch"]
[params]
speed = 1.0
[basin]
steps = 10
[basin.sample]
method = "gaussian"
n = 40
seed = 7
sigma = { dphi = 0.5, vx = 0.05 }
"#;
    let spec = Spec::parse("s.toml", text).unwrap();
    let (a, b) = (scratch("s1"), scratch("s2"));
    run(&spec, &opts(&a, 1), &NoProgress).unwrap();
    run(&spec, &opts(&b, 2), &NoProgress).unwrap();
    assert_eq!(files(&a.join("sample")), files(&b.join("sample")));
    let r = rows(&a.join("sample"));
    assert_eq!(i64s(&r, "i_cell"), (0..40).map(Some).collect::<Vec<_>>());
    // Sampled coordinates in canonical order: vx first, then dphi.
    assert_eq!(strs(&r, "basin_x_name")[0].as_deref(), Some("vx"));
    assert_eq!(strs(&r, "basin_y_name")[0].as_deref(), Some("dphi"));
    assert!(f64s(&r, "cell_dx").iter().all(Option::is_none));
    let sum = read(&a.join("sample/_basins.parquet"));
    assert!(f64s(&sum, "basin_entropy").iter().all(Option::is_none), "no entropy for samples");
    assert_eq!(i64s(&sum, "n_eff")[0], Some(40));
}
