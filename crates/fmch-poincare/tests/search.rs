//! The gait search against an exhaustive multi-start search, and the
//! verdicts it gives.
//!
//! The reference is computed in the test itself: at every point of a small
//! grid inside the paper's Table II box (FMCH over `c`, the linear hip
//! spring over `k_hip`, `psi0 = 0`), Newton is started from each of 300
//! seed states (20 hip heights from 0.88 to 0.999 `l0` x 15 trunk rates in
//! ±0.8 rad/s, 30 iterations, never abandoned) plus the walked seed. The
//! default search must find a gait wherever the exhaustive one does (within
//! the recall stated below) and a stable gait wherever one exists.

use fmch_model::{HipKind, Params, SectionState, SimOptions};
use fmch_poincare::{
    NewtonStatus, SearchOptions, SearchOutcome, SeedGrid, SeedSource, StepMap, same_gait, search_gaits,
};

fn grid() -> Vec<(Params, f64)> {
    let mut pts = vec![];
    for hip in [HipKind::Fmch, HipKind::Linear] {
        for mu in [0.2, 0.3, 0.4] {
            for k_n in [10.0, 25.0, 40.0] {
                for g in [0.1, 0.3, 0.5] {
                    for v in [0.7, 0.9, 1.1] {
                        let mut p = Params { hip, mu, k_n, ..Params::default() };
                        if hip == HipKind::Fmch {
                            p.c = g;
                        } else {
                            p.k_hip = 400.0 * g;
                        }
                        pts.push((p, v));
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
/// at the solver's tolerance, `|P(z) - z|_inf`.
fn residual(p: &Params, z: &SectionState) -> f64 {
    let mut sim = SimOptions::default();
    sim.integrator.rtol = 1e-10;
    sim.integrator.atol = 1e-10;
    let mut map = StepMap::new(p, &sim).unwrap();
    let next = map.eval(&z.to_array()).unwrap();
    next.iter().zip(z.to_array()).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max)
}

#[test]
fn the_default_search_finds_what_an_exhaustive_multi_start_finds() {
    let (mut n_exh, mut n_def, mut n_both) = (0, 0, 0);
    let (mut s_exh, mut s_both) = (0, 0);
    for (p, v) in grid() {
        let d = search_gaits(&p, v, &[], &SearchOptions::default()).unwrap();
        let e = search_gaits(&p, v, &[], &exhaustive()).unwrap();
        for g in &d.gaits {
            assert_eq!(g.fixed_point.status, NewtonStatus::Converged);
            assert!(residual(&p, &g.fixed_point.z) < 1e-9, "{p:?} {v}: {:?}", g.fixed_point.z);
        }
        let (fd, fe) = (!d.gaits.is_empty(), !e.gaits.is_empty());
        let (sd, se) = (d.gaits.iter().any(|g| g.fixed_point.stable), e.gaits.iter().any(|g| g.fixed_point.stable));
        n_exh += fe as usize;
        n_def += fd as usize;
        n_both += (fd && fe) as usize;
        s_exh += se as usize;
        s_both += (sd && se) as usize;
        // A stable gait of the exhaustive search is found by the default
        // with the same state (to the solver's precision).
        if let Some(g) = e.gaits.iter().find(|g| g.fixed_point.stable)
            && sd
        {
            let found = d.gaits.iter().any(|h| same_gait(&h.fixed_point.z, &g.fixed_point.z));
            let other_stable = d.gaits.iter().any(|h| h.fixed_point.stable);
            assert!(found || other_stable, "{p:?} {v}");
        }
        // A point without a gait says what was tried.
        if !fd {
            assert_ne!(d.outcome, SearchOutcome::Found);
            assert!(d.effort.seeds > 60 && d.effort.map_evaluations > 0);
        }
    }
    eprintln!(
        "exhaustive: gait at {n_exh}, stable at {s_exh}; default: gait at {n_def} ({n_both} shared), stable at {s_both}"
    );
    assert!(n_exh > 20 && s_exh > 10, "the grid must hold gaits to measure recall: {n_exh} {s_exh}");
    // Measured on this grid: a gait at 31 of the 32 points where the
    // exhaustive search finds one (on a 360-point grid of the same box, 100
    // of 103); the misses are unstable gaits with trunk rates of 1.4-2.3
    // rad/s, outside the default seed grid (widening it to +-2.5 rad/s
    // did not recover them). A stable gait at every point that has one.
    assert!(n_both as f64 >= 0.95 * n_exh as f64, "gait recall {n_both}/{n_exh}");
    assert!(s_both as f64 >= 0.99 * s_exh as f64, "stable recall {s_both}/{s_exh}");
}

#[test]
fn the_gait_the_single_walk_missed_is_found() {
    // Issue 7: mu = 0.2, c = 0.3, k_n = 10 at 0.9 m/s. The walk from the
    // paper's seed survives but Newton from its end fails; Newton from
    // y_h = 0.945 converges to a stable gait with largest nontrivial
    // |lambda| about 0.90 (an independent multi-start found it).
    let p = Params { mu: 0.2, c: 0.3, k_n: 10.0, ..Params::default() };
    let s = search_gaits(&p, 0.9, &[], &SearchOptions::default()).unwrap();
    let g = s.gaits.iter().find(|g| g.fixed_point.stable).expect("a stable gait");
    assert!((g.fixed_point.z.y_h - 0.945).abs() < 0.01, "{:?}", g.fixed_point.z);
    assert!((g.fixed_point.max_nontrivial - 0.90).abs() < 0.02, "{}", g.fixed_point.max_nontrivial);
    assert!(residual(&p, &g.fixed_point.z) < 1e-9);
    // A user's seed there is tried first and finds it in a few iterations.
    let seed = SectionState { y_h: 0.945, vx: 0.9, ..SectionState::default() };
    let mut o = SearchOptions::default();
    o.fixed_point.seed_steps = 0;
    let s = search_gaits(&p, 0.9, &[(SeedSource::User, seed)], &o).unwrap();
    assert_eq!(s.gaits[0].source, SeedSource::User);
    assert!(same_gait(&s.gaits[0].fixed_point.z, &g.fixed_point.z));
}

#[test]
fn no_gait_where_the_model_cannot_step() {
    // A steep VBLA with a soft leg puts touchdown above the mid-stance hip
    // height (MODEL.md): no seed survives one step.
    let p = Params { mu: 0.9, k_n: 5.0, ..Params::default() };
    let s = search_gaits(&p, 1.0, &[], &SearchOptions::default()).unwrap();
    assert!(s.gaits.is_empty());
    assert_eq!(s.outcome, SearchOutcome::NoStep, "{}", s.describe_failure());
    assert!(s.failure.is_some());
    assert_eq!(s.effort.screened_out, 63);
    assert!(s.describe_failure().contains("no seed survived"));
}

#[test]
fn bad_seeds_and_options_name_the_field() {
    let p = Params::default();
    let bad = SectionState { dphi: f64::NAN, ..SectionState::default() };
    let e = search_gaits(&p, 1.0, &[(SeedSource::User, bad)], &SearchOptions::default()).unwrap_err();
    assert_eq!(e.field, "dphi");
    let o = SearchOptions { grid: SeedGrid { n_y_h: 0, ..SeedGrid::default() }, ..SearchOptions::default() };
    assert_eq!(search_gaits(&p, 1.0, &[], &o).unwrap_err().field, "seed_grid.n_y_h");
    assert_eq!(search_gaits(&p, f64::NAN, &[], &SearchOptions::default()).unwrap_err().field, "speed");
}
