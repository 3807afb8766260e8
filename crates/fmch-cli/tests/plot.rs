//! `fmch plot` as a child process on folders this test writes (a
//! fixed-points sweep's `_points.parquet` and parts, a `basin` sweep's
//! cells, a continuation table), and the default plots `fmch sweep`
//! writes when it finishes.

use arrow_array::{ArrayRef, BooleanArray, Float64Array, Int64Array, RecordBatch, StringArray};
use arrow_schema::{DataType, Field, Schema};
use std::path::Path;
use std::sync::Arc;

mod common;
use common::TempDir;

enum Col {
    F(Vec<Option<f64>>),
    I(Vec<i64>),
    S(Vec<Option<&'static str>>),
    B(Vec<Option<bool>>),
}

fn write_table(path: &Path, cols: Vec<(&str, Col)>) {
    let mut fields = Vec::new();
    let mut arrays: Vec<ArrayRef> = Vec::new();
    for (name, c) in cols {
        let (t, a): (DataType, ArrayRef) = match c {
            Col::F(v) => (DataType::Float64, Arc::new(Float64Array::from(v))),
            Col::I(v) => (DataType::Int64, Arc::new(Int64Array::from(v))),
            Col::S(v) => (DataType::Utf8, Arc::new(StringArray::from(v))),
            Col::B(v) => (DataType::Boolean, Arc::new(BooleanArray::from(v))),
        };
        fields.push(Field::new(name, t, true));
        arrays.push(a);
    }
    let batch = RecordBatch::try_new(Arc::new(Schema::new(fields)), arrays).unwrap();
    let f = std::fs::File::create(path).unwrap();
    let mut w = parquet::arrow::ArrowWriter::try_new(f, batch.schema(), None).unwrap();
    w.write(&batch).unwrap();
    w.close().unwrap();
}

/// Width, height and the number of distinct colours of a PNG.
fn png_stats(path: &Path) -> (u32, u32, usize) {
    let decoder = png::Decoder::new(std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    let px = info.color_type.samples();
    let mut colors: Vec<&[u8]> = buf[..info.buffer_size()].chunks(px).collect();
    colors.sort();
    colors.dedup();
    (info.width, info.height, colors.len())
}

/// The colour of pixel (x, y) of a PNG, RGB.
fn pixel(path: &Path, x: u32, y: u32) -> [u8; 3] {
    let decoder = png::Decoder::new(std::fs::File::open(path).unwrap());
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    let px = info.color_type.samples();
    let i = (y as usize * info.width as usize + x as usize) * px;
    [buf[i], buf[i + 1], buf[i + 2]]
}

const FP_SPEC: &str = r#"
name = "tiny"
analysis = "fixed-points"
hips = ["fmch"]
[[axis]]
name = "mu"
values = [0.2, 0.3, 0.4]
[[axis]]
name = "c"
values = [0.1, 0.2]
[[axis]]
name = "speed"
values = [0.9, 1.0]
"#;

/// A fixed-points folder of 3 x 2 x 2 points: point (mu, c, speed) has a
/// stable gait with multiplier 0.5 + mu + c / 10 at speed 1.0, an unstable
/// one (1.5) at speed 0.9 for c = 0.2; none (flight) at speed 0.9 for c =
/// 0.1.
fn fixed_points_folder(dir: &Path) {
    std::fs::create_dir_all(dir).unwrap();
    std::fs::write(dir.join("_spec.toml"), FP_SPEC).unwrap();
    let (mut id, mut mu, mut c, mut sp, mut st, mut stable, mut best, mut reason, mut ng) =
        (vec![], vec![], vec![], vec![], vec![], vec![], vec![], vec![], vec![]);
    let mut k = 0;
    for m in [0.2, 0.3, 0.4] {
        for cc in [0.1, 0.2] {
            for s in [0.9, 1.0] {
                id.push(k);
                k += 1;
                mu.push(Some(m));
                c.push(Some(cc));
                sp.push(Some(s));
                if s == 1.0 {
                    st.push(Some("converged"));
                    stable.push(Some(true));
                    best.push(Some(0.5 + m + cc / 10.0));
                    reason.push(None);
                    ng.push(1);
                } else if cc == 0.2 {
                    st.push(Some("converged"));
                    stable.push(Some(false));
                    best.push(Some(1.5));
                    reason.push(None);
                    ng.push(1);
                } else {
                    st.push(Some("exhausted"));
                    stable.push(None);
                    best.push(None);
                    reason.push(Some("flight"));
                    ng.push(0);
                }
            }
        }
    }
    let n = id.len();
    write_table(
        &dir.join("_points.parquet"),
        vec![
            ("point_id", Col::I(id.clone())),
            ("hip", Col::S(vec![Some("fmch"); n])),
            ("mu", Col::F(mu.clone())),
            ("c", Col::F(c.clone())),
            ("speed", Col::F(sp.clone())),
            ("status", Col::S(st.clone())),
            ("n_gaits", Col::I(ng)),
            ("stable", Col::B(stable.clone())),
            ("best_max_nontrivial", Col::F(best.clone())),
            ("failure_reason", Col::S(reason.clone())),
        ],
    );
    let step: Vec<Option<f64>> = best.iter().map(|b| b.map(|x| x / 2.0)).collect();
    write_table(
        &dir.join("part-000000-000005.parquet"),
        vec![
            ("point_id", Col::I(id)),
            ("hip", Col::S(vec![Some("fmch"); n])),
            ("mu", Col::F(mu)),
            ("c", Col::F(c)),
            ("speed", Col::F(sp)),
            ("status", Col::S(st)),
            ("gait", Col::I(vec![0; n])),
            ("stable", Col::B(stable)),
            ("max_nontrivial", Col::F(best)),
            ("step_length", Col::F(step)),
            ("failure_reason", Col::S(reason)),
        ],
    );
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn a_heatmap_of_a_fixed_points_folder_is_a_png_with_content() {
    let t = TempDir::new("plot-fp");
    let dir = t.path("tiny");
    fixed_points_folder(&dir);
    let o = common::fmch(&t.0, &["plot", s(&dir)]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    // Default axes: the first two grid axes with several values.
    let png = dir.join("_plots/best_max_nontrivial-min-mu-c.png");
    assert!(out.contains(&format!("wrote {}", png.display())), "{out}");
    let (w, h, colors) = png_stats(&png);
    assert_eq!((w, h), (1150, 760));
    assert!(colors > 20, "{colors} colours: the picture is nearly uniform");

    // The other axes fixed by --where, a label colour, a parts column.
    for args in [
        &["--x", "c", "--y", "mu", "--where", "speed = 1.0", "--reduce", "max"][..],
        &["--color", "outcome", "--out"][..],
        &["--color", "step_length", "--where", "speed <= 1 and c = 0.2"][..],
        &["--reduce", "stable-fraction", "--x", "speed", "--y", "mu"][..],
    ] {
        let mut a = vec!["plot", s(&dir)];
        a.extend_from_slice(args);
        let file = t.path("out.png");
        if args.last() == Some(&"--out") {
            a.push(s(&file));
        }
        let o = common::fmch(&t.0, &a);
        assert_eq!(o.status.code(), Some(0), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
        let out = String::from_utf8_lossy(&o.stdout);
        let written = out.strip_prefix("wrote ").and_then(|r| r.split(" (").next()).unwrap_or_else(|| panic!("{out}"));
        let (w, h, colors) = png_stats(Path::new(written));
        assert_eq!((w, h), (1150, 760), "{args:?}");
        assert!(colors > 10, "{args:?}: {colors} colours");
    }
}

#[test]
fn the_heatmap_colours_each_cell_by_its_own_value() {
    // One cell per (speed, c) at mu = 0.3: c = 0.1 at 0.9 m/s has no gait
    // (flight), the other three have multipliers 1.5 (unstable, red side)
    // and 0.81, 0.82 (stable, blue side).
    let t = TempDir::new("plot-cells");
    let dir = t.path("tiny");
    fixed_points_folder(&dir);
    let file = t.path("cells.png");
    let o =
        common::fmch(&t.0, &["plot", s(&dir), "--x", "speed", "--y", "c", "--where", "mu = 0.3", "--out", s(&file)]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    // The chart spans x 84..776 and y 78..696 of the picture (margins and
    // label areas of draw_heatmap): two by two cells, their centres at a
    // quarter and three quarters of each side.
    let (x0, x1, y0, y1) = (84.0, 776.0, 78.0, 696.0);
    let at = |fx: f64, fy: f64| pixel(&file, (x0 + fx * (x1 - x0)) as u32, (y0 + fy * (y1 - y0)) as u32);
    let flight = at(0.25, 0.75); // speed 0.9, c = 0.1 (bottom left)
    let unstable = at(0.25, 0.25); // speed 0.9, c = 0.2
    let stable = at(0.75, 0.75); // speed 1.0, c = 0.1
    assert!(unstable[0] > 150 && unstable[2] < 100, "unstable cell {unstable:?} is not red");
    assert!(stable[2] > 120 && stable[0] < 150, "stable cell {stable:?} is not blue");
    assert_ne!(flight, unstable);
    assert_ne!(flight, stable);
    assert_ne!(flight, [255, 255, 255], "the failure cell is drawn");
}

fn fails(dir: &Path, args: &[&str], expect: &[&str]) {
    let o = common::fmch(dir, args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    for e in expect {
        assert!(err.contains(e), "{args:?}: `{e}` not in {err}");
    }
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn bad_input_is_refused_with_exit_code_2_and_says_what_is_allowed() {
    let t = TempDir::new("plot-bad");
    let dir = t.path("tiny");
    fixed_points_folder(&dir);
    let d = s(&dir);
    fails(&t.0, &["plot", d, "--color", "nope"], &["unknown column `nope` for --color", "best_max_nontrivial"]);
    fails(
        &t.0,
        &["plot", d, "--x", "k_n", "--y", "mu"],
        &["unknown column `k_n` for --x", "grid axes of this sweep: mu, c, speed"],
    );
    fails(&t.0, &["plot", d, "--where", "speed = 1 or mu = 0.3"], &["`or` is not supported", "accepted: conditions"]);
    fails(&t.0, &["plot", d, "--where", "speed"], &["accepted: conditions `NAME OP VALUE` joined by `and`"]);
    fails(&t.0, &["plot", d, "--where", "nope = 1"], &["unknown column `nope` for --where"]);
    fails(&t.0, &["plot", d, "--where", "speed = 2.0"], &["no rows to plot", "speed = 2"]);
    fails(&t.0, &["plot", d, "--where", "hip < 2"], &["only = and != compare it"]);
    fails(&t.0, &["plot", d, "--x", "mu", "--y", "mu"], &["--x and --y are both `mu`"]);
    fails(&t.0, &["plot", d, "--reduce", "median"], &["invalid --reduce `median`", "stable-fraction"]);
    fails(&t.0, &["plot", d, "--color", "outcome", "--reduce", "min"], &["needs a numeric colour column"]);
    fails(&t.0, &["plot", d, "--out", "x.jpg"], &["must end in .png"]);
    fails(&t.0, &["plot", s(&t.path("missing"))], &["does not exist"]);
    fails(&t.0, &["plot", s(&t.0)], &["no part-*.parquet files"]);
    assert!(!dir.join("_plots").exists() || std::fs::read_dir(dir.join("_plots")).unwrap().next().is_none());
}

const BASIN_SPEC: &str = r#"
name = "bas"
analysis = "basin"
hips = ["fmch"]
[[axis]]
name = "mu"
values = [0.3, 0.34]
"#;

/// A basin folder (the columns of the `basin` analysis) of two parameter
/// points: a 4 x 4 grid over (phi, dphi) with the bottom-right cell
/// refined into four, and the gait at the centre.
fn basin_folder(dir: &Path) {
    std::fs::create_dir_all(dir).unwrap();
    std::fs::write(dir.join("_spec.toml"), BASIN_SPEC).unwrap();
    let mut ids: Vec<i64> = Vec::new();
    let (mut bx, mut by, mut dx, mut dy): (Vec<Option<f64>>, Vec<_>, Vec<_>, Vec<_>) = Default::default();
    let (mut label, mut settled, mut steps, mut mu) = (vec![], vec![], vec![], vec![]);
    for p in 0..2 {
        for i in 0..4 {
            for j in 0..4 {
                let (x, y) = (1.4 + 0.1 * i as f64 + 0.05, -0.4 + 0.2 * j as f64 + 0.1);
                let refine = i == 3 && j == 0;
                let sub: Vec<(f64, f64, f64, f64)> = if refine {
                    vec![
                        (x - 0.025, y - 0.05, 0.05, 0.1),
                        (x + 0.025, y - 0.05, 0.05, 0.1),
                        (x - 0.025, y + 0.05, 0.05, 0.1),
                        (x + 0.025, y + 0.05, 0.05, 0.1),
                    ]
                } else {
                    vec![(x, y, 0.1, 0.2)]
                };
                for (k, (cx, cy, w, h)) in sub.into_iter().enumerate() {
                    ids.push(p);
                    bx.push(Some(cx));
                    by.push(Some(cy));
                    dx.push(Some(w));
                    dy.push(Some(h));
                    mu.push(Some(0.3 + 0.04 * p as f64));
                    let (l, v) = if i == 0 {
                        ("fall_hip_ground", None)
                    } else if refine && k == 0 {
                        ("walking", None)
                    } else {
                        ("converged", Some(1.0 + 0.01 * j as f64))
                    };
                    label.push(Some(l));
                    settled.push(v);
                    steps.push(3 + i as i64);
                }
            }
        }
    }
    let n = ids.len();
    write_table(
        &dir.join("part-000000-000001.parquet"),
        vec![
            ("point_id", Col::I(ids)),
            ("hip", Col::S(vec![Some("fmch"); n])),
            ("mu", Col::F(mu)),
            ("speed", Col::F(vec![Some(1.0); n])),
            ("basin_x_name", Col::S(vec![Some("phi"); n])),
            ("basin_x", Col::F(bx)),
            ("basin_y_name", Col::S(vec![Some("dphi"); n])),
            ("basin_y", Col::F(by)),
            ("cell_dx", Col::F(dx)),
            ("cell_dy", Col::F(dy)),
            ("label", Col::S(label)),
            ("settled_speed", Col::F(settled)),
            ("steps", Col::I(steps)),
            ("gait_x", Col::F(vec![Some(1.6); n])),
            ("gait_y", Col::F(vec![Some(0.0); n])),
        ],
    );
}

#[test]
fn a_basin_folder_gives_one_map_per_point_with_the_gait_marked() {
    let t = TempDir::new("plot-basin");
    let dir = t.path("bas");
    basin_folder(&dir);
    let o = common::fmch(&t.0, &["plot", s(&dir)]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(out.lines().count(), 2, "{out}");
    for p in 0..2 {
        let png = dir.join(format!("_plots/basin-label-point{p}.png"));
        assert!(out.contains(&format!("wrote {}", png.display())), "{out}");
        let (w, h, colors) = png_stats(&png);
        assert_eq!((w, h), (1150, 760));
        assert!(colors > 10, "{colors}");
        // The chart spans x 84..776, y 78..696 over phi 1.4..1.8, dphi
        // -0.4..0.4: the gait (1.6, 0) is at the centre, drawn black; a
        // cell of phi 1.45 is a fall, of phi 1.65 converged.
        let px = |phi: f64, dphi: f64| {
            pixel(&png, (84.0 + (phi - 1.4) / 0.4 * 692.0) as u32, (696.0 - (dphi + 0.4) / 0.8 * 618.0) as u32)
        };
        assert_eq!(px(1.6, 0.0), [0, 0, 0], "the gait's cross");
        assert_eq!(px(1.65, 0.25), [44, 160, 44], "converged is green");
        assert_ne!(px(1.45, 0.25), px(1.65, 0.25));
        // The refined corner: its lower-left quarter is `walking` (blue).
        assert_eq!(px(1.7125, -0.35), [31, 119, 180], "a refined cell of its own size");
        assert_eq!(px(1.7625, -0.35), [44, 160, 44]);
    }
    let file = t.path("one.png");
    let o = common::fmch(
        &t.0,
        &["plot", s(&dir), "--where", "point_id = 1", "--color", "settled_speed", "--out", s(&file)],
    );
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(String::from_utf8_lossy(&o.stdout).lines().count(), 1);
    let (w, h, colors) = png_stats(&file);
    assert_eq!((w, h, colors > 10), (1150, 760, true));
    // Over parameter axes: the basin fraction per point, by hand (16 cells
    // of 0.1 x 0.2 = 0.32; the fall column 0.08 and one refined quarter
    // `walking` 0.005): converged (0.32 - 0.085) / 0.32 = 0.734375.
    let file = t.path("frac.png");
    let o = common::fmch(&t.0, &["plot", s(&dir), "--x", "mu", "--y", "speed", "--out", s(&file)]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("basin fraction over mu x speed"), "{o:?}");
    let expected = fmch_sweep::heatmap::Scale::Sequential { lo: 0.0, hi: 1.0 }.rgb(0.734375);
    for fx in [0.25, 0.75] {
        assert_eq!(pixel(&file, (84.0 + fx * 692.0) as u32, 387), expected, "cell at {fx}");
    }
    fails(&t.0, &["plot", s(&dir), "--x", "mu", "--color", "steps"], &["basin fraction", "leave out --color"]);
    fails(&t.0, &["plot", s(&dir), "--where", "point_id = 7"], &["no rows to plot"]);
    fails(&t.0, &["plot", s(&dir), "--color", "basin_x_name"], &["must be numeric"]);
    fails(&t.0, &["plot", s(&dir), "--color", "nope"], &["unknown column `nope` for --color", "settled_speed"]);
}

#[test]
fn a_continuation_table_gives_its_curves() {
    let t = TempDir::new("plot-cont");
    let file = t.path("c.parquet");
    let v = [0.8, 0.9, 1.0, 1.1, 1.15, 1.12];
    write_table(
        &file,
        vec![
            ("parameter", Col::S(vec![Some("speed"); 6])),
            ("value", Col::F(v.iter().map(|x| Some(*x)).collect())),
            ("arclength", Col::F((0..6).map(|i| Some(i as f64 * 0.1)).collect())),
            ("max_nontrivial", Col::F(vec![Some(0.9), Some(0.93), Some(0.96), Some(1.02), Some(1.1), Some(1.3)])),
            ("stable", Col::B(vec![Some(true), Some(true), Some(true), Some(false), Some(false), Some(false)])),
            ("branch", Col::I(vec![0, 0, 0, 0, 0, 1])),
        ],
    );
    let o = common::fmch(&t.0, &["plot", s(&file)]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let png = t.path("c-max_nontrivial.png");
    assert!(String::from_utf8_lossy(&o.stdout).contains("2 branches"), "{o:?}");
    let (w, h, colors) = png_stats(&png);
    assert_eq!((w, h), (1000, 640));
    assert!(colors > 10, "{colors}");
    fails(&t.0, &["plot", s(&file), "--y", "nope"], &["unknown column `nope` for --y", "max_nontrivial"]);
    fails(&t.0, &["plot", s(&file), "--where", "value > 5"], &["no rows to plot"]);
}

#[test]
fn a_finished_sweep_writes_its_default_plots_unless_told_not_to() {
    let t = TempDir::new("plot-sweep");
    let spec = t.path("spec.toml");
    std::fs::write(
        &spec,
        r#"
name = "four"
analysis = "fixed-points"
hips = ["fmch"]
[[axis]]
name = "mu"
values = [0.3, 0.34]
[[axis]]
name = "speed"
values = [0.9, 1.0]
"#,
    )
    .unwrap();
    let o = common::fmch(&t.0, &["sweep", s(&spec), "--out", s(&t.path("a"))]);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    let line = out.lines().find(|l| l.starts_with("plots: 3 written to ")).unwrap_or_else(|| panic!("{out}"));
    for name in ["best_max_nontrivial-min-mu-speed.png", "stable-fraction-mu-speed.png", "outcome-mode-mu-speed.png"] {
        assert!(line.contains(name), "{line}");
        let (w, h, colors) = png_stats(&t.path("a/four/_plots").join(name));
        assert_eq!((w, h), (1150, 760));
        assert!(colors > 10, "{name}: {colors}");
    }
    // The plots folder starts with `_`, so pyarrow-style dataset readers
    // that take every file under the results folder skip it.
    assert!(t.path("a/four/_plots").is_dir() && !t.path("a/four/plots").exists());
    let o = common::fmch(&t.0, &["sweep", s(&spec), "--out", s(&t.path("b")), "--no-plots"]);
    assert_eq!(o.status.code(), Some(0));
    assert!(!String::from_utf8_lossy(&o.stdout).contains("plots:"));
    assert!(!t.path("b/four/_plots").exists());
}
