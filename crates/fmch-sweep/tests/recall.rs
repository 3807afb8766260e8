//! Recall of the gait search (issue 7): the default `fixed-points` sweep,
//! and the search alone, against an exhaustive multi-start search.
//!
//! The reference is computed in the test itself: at every point of a small
//! grid inside the paper's Table II box (FMCH over `c`, the linear hip
//! spring over `k_hip`, `psi0 = 0`; mu x k_n x gain x speed = 3 x 3 x 3 x 3
//! per controller, 162 points), Newton is started from each of 300 seed
//! states (20 hip heights from 0.88 to 0.999 `l0` x 15 trunk rates in
//! ±0.8 rad/s, 30 iterations, never abandoned) plus the walked seed.
//!
//! * The **default sweep** (the spec below has no `[options]`, so it runs
//!   with the defaults a user gets: seed grid, chunk neighbours and the
//!   flood fill) must find a gait at >= 99% of the points where the
//!   exhaustive search finds one, and a stable gait at >= 99% of the points
//!   where one exists.
//! * The **search alone** (`search_gaits` with its defaults, as `fmch
//!   fixed-point` runs it, no neighbours) is held to what it was measured
//!   to do: >= 95% of the gaits and >= 99% of the stable gaits.
//!
//! Every gait either reports is checked by one independent evaluation of
//! the step map at 1e-10.

use arrow_array::{Array, BooleanArray, Float64Array, RecordBatch, StringArray};
use fmch_model::{HipKind, Params, SectionState, SimOptions};
use fmch_poincare::{NewtonStatus, SearchOptions, SearchOutcome, SeedGrid, StepMap, same_gait, search_gaits};
use fmch_sweep::{NoProgress, RunOptions, Spec, run};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use std::collections::BTreeMap;
use std::path::Path;

const MU: [f64; 3] = [0.2, 0.3, 0.4];
const K_N: [f64; 3] = [10.0, 25.0, 40.0];
const C: [f64; 3] = [0.1, 0.3, 0.5];
const K_HIP: [f64; 3] = [40.0, 120.0, 200.0];
const SPEED: [f64; 3] = [0.7, 0.9, 1.1];

/// The grid as a sweep spec for one controller (`gain` is `c` or `k_hip`).
fn spec(hip: &str, gain: &str, values: [f64; 3]) -> String {
    format!(
        r#"
name = "recall-{hip}"
analysis = "fixed-points"
hips = ["{hip}"]
[[axis]]
name = "mu"
values = {MU:?}
[[axis]]
name = "k_n"
values = {K_N:?}
[[axis]]
name = "{gain}"
values = {values:?}
[[axis]]
name = "speed"
values = {SPEED:?}
"#
    )
}

/// A point of the grid: FMCH or not, mu, k_n, gain, speed (as bit patterns,
/// so that the sweep's rows can be matched exactly).
type Key = (bool, [u64; 4]);

fn params(hip: HipKind, mu: f64, k_n: f64, gain: f64) -> Params {
    let mut p = Params { hip, mu, k_n, ..Params::default() };
    match hip {
        HipKind::Fmch => p.c = gain,
        _ => p.k_hip = gain,
    }
    p
}

fn grid() -> Vec<(Key, Params, f64)> {
    let mut pts = vec![];
    for (hip, gains) in [(HipKind::Fmch, C), (HipKind::Linear, K_HIP)] {
        for mu in MU {
            for k_n in K_N {
                for g in gains {
                    for v in SPEED {
                        let key = (hip == HipKind::Fmch, [mu, k_n, g, v].map(f64::to_bits));
                        pts.push((key, params(hip, mu, k_n, g), v));
                    }
                }
            }
        }
    }
    pts
}

fn exhaustive() -> SearchOptions {
    SearchOptions {
        grid: SeedGrid { y_h: [0.88, 0.999], n_y_h: 20, dphi: [-0.8, 0.8], n_dphi: 15 },
        grid_starts: 10_000,
        grid_max_iter: 30,
        grid_abandon: 1e300,
        after_stable: true,
        ..SearchOptions::default()
    }
}

/// An independent check that `z` is a gait: one evaluation of the step map
/// at 1e-10, `|P(z) - z|_inf`.
fn residual(p: &Params, z: &SectionState) -> f64 {
    let mut sim = SimOptions::default();
    sim.integrator.rtol = 1e-10;
    sim.integrator.atol = 1e-10;
    let mut map = StepMap::new(p, &sim).unwrap();
    let next = map.eval(&z.to_array()).unwrap();
    next.iter().zip(z.to_array()).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max)
}

fn col<'a, T: 'static>(b: &'a RecordBatch, name: &str) -> &'a T {
    b.column_by_name(name).unwrap().as_any().downcast_ref::<T>().unwrap()
}

/// Per point of a sweep's folder: its gaits (state, stable).
fn sweep_gaits(dir: &Path, hip: HipKind, gain: &str, out: &mut BTreeMap<Key, Vec<(SectionState, bool)>>) {
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.file_name().unwrap().to_str().unwrap().starts_with("part-"))
        .collect();
    files.sort();
    for f in files {
        let r = ParquetRecordBatchReaderBuilder::try_new(std::fs::File::open(&f).unwrap()).unwrap().build().unwrap();
        for b in r {
            let b = b.unwrap();
            let keys: Vec<&Float64Array> = ["mu", "k_n", gain, "speed"].iter().map(|n| col(&b, n)).collect();
            let st: Vec<&Float64Array> = SectionState::NAMES.iter().map(|n| col(&b, n)).collect();
            let (status, stable) = (col::<StringArray>(&b, "status"), col::<BooleanArray>(&b, "stable"));
            for i in 0..b.num_rows() {
                let key = (hip == HipKind::Fmch, std::array::from_fn(|k| keys[k].value(i).to_bits()));
                let e = out.entry(key).or_default();
                if status.value(i) == "converged" {
                    let z = SectionState::from_array(std::array::from_fn(|k| st[k].value(i)));
                    e.push((z, stable.value(i)));
                }
            }
        }
    }
}

#[derive(Default, Debug)]
struct Recall {
    gait: usize,
    gait_found: usize,
    stable: usize,
    stable_found: usize,
}

impl Recall {
    fn add(&mut self, exh: (bool, bool), found: (bool, bool)) {
        self.gait += exh.0 as usize;
        self.gait_found += (exh.0 && found.0) as usize;
        self.stable += exh.1 as usize;
        self.stable_found += (exh.1 && found.1) as usize;
    }
}

#[test]
fn the_default_sweep_and_search_find_what_an_exhaustive_multi_start_finds() {
    let out = std::env::temp_dir().join(format!("fmch-recall-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let mut swept = BTreeMap::new();
    for (hip, name, gain, values) in [(HipKind::Fmch, "fmch", "c", C), (HipKind::Linear, "linear", "k_hip", K_HIP)] {
        let s = Spec::parse("recall.toml", &spec(name, gain, values)).unwrap();
        let o = RunOptions { out: out.clone(), threads: Some(2), ..Default::default() };
        let summary = run(&s, &o, &NoProgress).unwrap();
        assert!(summary.flood.is_some(), "the default sweep runs the flood fill");
        sweep_gaits(&out.join(format!("recall-{name}")), hip, gain, &mut swept);
    }
    let _ = std::fs::remove_dir_all(&out);
    assert_eq!(swept.len(), 162, "every point has a row");

    let (mut sweep, mut search) = (Recall::default(), Recall::default());
    let mut misses = vec![];
    for (key, p, v) in grid() {
        let e = search_gaits(&p, v, &[], &exhaustive()).unwrap();
        let d = search_gaits(&p, v, &[], &SearchOptions::default()).unwrap();
        let w = &swept[&key];
        for g in d.gaits.iter().map(|g| &g.fixed_point).chain(e.gaits.iter().map(|g| &g.fixed_point)) {
            assert_eq!(g.status, NewtonStatus::Converged);
            assert!(residual(&p, &g.z) < 1e-9, "{p:?} {v}: {:?}", g.z);
        }
        for (z, _) in w {
            assert!(residual(&p, z) < 1e-9, "sweep row {p:?} {v}: {z:?}");
        }
        let exh = (!e.gaits.is_empty(), e.gaits.iter().any(|g| g.fixed_point.stable));
        let by_search = (!d.gaits.is_empty(), d.gaits.iter().any(|g| g.fixed_point.stable));
        let by_sweep = (!w.is_empty(), w.iter().any(|g| g.1));
        search.add(exh, by_search);
        sweep.add(exh, by_sweep);
        if exh.0 && !by_sweep.0 || exh.1 && !by_sweep.1 {
            misses.push(format!(
                "{:?} mu {} k_n {} gain {} v {v}",
                p.hip,
                p.mu,
                p.k_n,
                [p.c, p.k_hip][(p.hip != HipKind::Fmch) as usize]
            ));
        }
        // A stable gait of the exhaustive search is found by the search with
        // the same state (to the solver's precision), or another stable one.
        if let Some(g) = e.gaits.iter().find(|g| g.fixed_point.stable)
            && by_search.1
        {
            let same = d.gaits.iter().any(|h| same_gait(&h.fixed_point.z, &g.fixed_point.z));
            let other_stable = d.gaits.iter().any(|h| h.fixed_point.stable);
            assert!(same || other_stable, "{p:?} {v}");
        }
        // A point without a gait says what was tried.
        if !by_search.0 {
            assert_ne!(d.outcome, SearchOutcome::Found);
            assert!(d.effort.seeds > 60 && d.effort.map_evaluations > 0);
        }
    }
    eprintln!("search alone: {search:?}\ndefault sweep: {sweep:?}\nsweep misses: {misses:?}");
    assert!(sweep.gait > 20 && sweep.stable > 10, "the grid must hold gaits to measure recall: {sweep:?}");
    // Measured: the sweep finds a gait at all 32 points where the exhaustive
    // search finds one, and a stable gait at all 11 that have one. The search
    // alone misses one (linear spring, mu 0.2, k_n 40, k_hip 40, 0.7 m/s:
    // an unstable gait whose seed ranks 11th of the grid's 63 by one-step
    // residual, below the 6 solved); the flood fill finds it from the
    // neighbour at k_hip 120.
    assert!(sweep.gait_found as f64 >= 0.99 * sweep.gait as f64, "sweep gait recall {sweep:?}: {misses:?}");
    assert!(sweep.stable_found as f64 >= 0.99 * sweep.stable as f64, "sweep stable recall {sweep:?}: {misses:?}");
    assert!(search.gait_found as f64 >= 0.95 * search.gait as f64, "search gait recall {search:?}");
    assert!(search.stable_found as f64 >= 0.99 * search.stable as f64, "search stable recall {search:?}");
}
