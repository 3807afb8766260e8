//! The gait search's verdicts on single points. Its recall against an
//! exhaustive multi-start search, alone and inside the default sweep, is
//! measured in `crates/fmch-sweep/tests/recall.rs`.

use fmch_model::{Params, SectionState, SimOptions};
use fmch_poincare::{SearchOptions, SearchOutcome, SeedGrid, SeedSource, StepMap, same_gait, search_gaits};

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
    // height (docs/model.md): no seed survives one step.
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
    let o = SearchOptions { screen_rtol: 0.0, ..SearchOptions::default() };
    assert_eq!(search_gaits(&p, 1.0, &[], &o).unwrap_err().field, "screen_rtol");
    let o = SearchOptions { grid_rtol: 0.5, ..SearchOptions::default() };
    assert_eq!(search_gaits(&p, 1.0, &[], &o).unwrap_err().field, "grid_rtol");
}
