//! Pseudo-arclength continuation of the gait family in speed and in model
//! parameters: folds passed, tangents, agreement with the fixed-point
//! solver, and refused inputs.

use fmch_model::{HipKind, Params};
use fmch_poincare::continuation::{
    Continuation, ContinuationOptions, Parameter, continue_along, continue_in_parameter, continue_in_speed,
};
use fmch_poincare::{FixedPointOptions, NewtonStatus, Seed, StepMap, find_fixed_point};

/// `max |P(z) - z|` by a fresh step map at the solver's tolerances (an
/// evaluation independent of the continuation's own).
fn residual(params: &Params, z: &[f64; 5]) -> f64 {
    let mut map = StepMap::new(params, &FixedPointOptions::default().sim).unwrap();
    let p = map.eval(z).unwrap();
    p.iter().zip(z).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max)
}

fn run(params: &Params, from: f64, to: &[f64], opts: &ContinuationOptions) -> Continuation {
    let c = continue_in_speed(params, from, to, opts).unwrap();
    for p in &c.points {
        assert_eq!(p.fixed_point.status, NewtonStatus::Converged);
        assert_eq!(p.speed, p.fixed_point.z.vx);
        let n: f64 = p.tangent.iter().map(|x| x * x).sum::<f64>().sqrt();
        assert!((n - 1.0).abs() < 1e-12, "tangent not unit: {n}");
    }
    c
}

/// Checks the fold of a run and its second branch: one fold inside
/// `bracket`, branch 1 made of fixed points (independent residual < 1e-9)
/// all slower than the fold, each a gait different from the branch-0 gait
/// found at its speed by `find_fixed_point` from the paper's seed.
fn check_fold(params: &Params, c: &Continuation, bracket: (f64, f64)) {
    assert_eq!(c.folds.len(), 1, "{:?} {:?}", c.folds, c.ends);
    let f = c.folds[0];
    assert!(f.refined && f.residual < 1e-9, "{f:?}");
    assert!(f.speed > bracket.0 && f.speed < bracket.1, "fold at {} m/s, expected in {bracket:?}", f.speed);
    assert!(residual(params, &f.z.to_array()) < 1e-9);
    // The fold is the largest speed of the branch (it turns back there).
    let vmax = c.points.iter().map(|p| p.speed).fold(0.0, f64::max);
    assert!(f.speed >= vmax - 1e-9, "fold {} below a point at {vmax}", f.speed);
    let second: Vec<_> = c.points.iter().filter(|p| p.branch == 1).collect();
    assert!(second.len() >= 2, "{:?}", c.ends);
    assert!(c.points.iter().all(|p| p.branch <= 1));
    for p in &second {
        let z = p.fixed_point.z.to_array();
        assert!(residual(params, &z) < 1e-9, "branch 1 at {} m/s: not a fixed point", p.speed);
        assert!(p.speed < f.speed && p.tangent[1] < 0.0);
    }
    // Both sides of the fold at a common speed: at the slowest point of
    // branch 1 the plain solver, started from the branch-0 point nearest in
    // speed, finds a different gait, and started from the branch-1 point
    // itself finds that one again.
    let p = *second.last().unwrap();
    let q = c
        .points
        .iter()
        .filter(|q| q.branch == 0)
        .min_by(|a, b| (a.speed - p.speed).abs().total_cmp(&(b.speed - p.speed).abs()))
        .unwrap();
    let opts = FixedPointOptions { mode: fmch_poincare::FixedPointMode::Family, ..Default::default() };
    let solve = |z: fmch_model::SectionState| {
        let fp = find_fixed_point(params, p.speed, &Seed::Neighbour(z), &opts).unwrap();
        assert_eq!(fp.status, NewtonStatus::Converged, "at {} m/s", p.speed);
        fp.z
    };
    let dist = |a: fmch_model::SectionState, b: fmch_model::SectionState| {
        let (a, b) = (a.to_array(), b.to_array());
        (0..5).map(|i| (a[i] - b[i]).abs()).fold(0.0, f64::max)
    };
    let on_0 = solve(q.fixed_point.z);
    let on_1 = solve(p.fixed_point.z);
    assert!(dist(on_0, p.fixed_point.z) > 1e-3, "the second branch repeats the first at {} m/s", p.speed);
    assert!(dist(on_1, p.fixed_point.z) < 1e-6, "{on_1:?} {:?}", p.fixed_point.z);
}

#[test]
fn table_ii_family_turns_back_at_its_upper_end() {
    // The natural-parameter continuation this replaces (README, `fmch
    // continue` on its defaults) converged up to 1.1653 m/s and failed at
    // 1.1672 m/s: the fold lies between (if it is one).
    let params = Params::default();
    let c = run(&params, 1.0, &[0.4, 1.4], &ContinuationOptions::default());
    check_fold(&params, &c, (1.1653, 1.1672));
    // The lower end is not a fold: the speed still decreases along the
    // branch at its last point (README: the family exists down to 0.752).
    let first = &c.points[0];
    assert!(first.speed > 0.75 && first.speed < 0.755 && first.tangent[1] > 0.5, "{:?}", c.ends);
    assert!(c.ends.iter().all(|(_, why)| why.contains("below min_step")), "{:?}", c.ends);
}

#[test]
fn two_gait_line_of_the_sweep_is_a_fold() {
    // crates/fmch-sweep/tests/engine.rs: with k_N = 10, mu = 0.2, c = 0.4
    // two gaits coexist at 1.2 m/s, with trunk rates of about 0.61 and
    // 0.83 rad/s; the natural-parameter continuation ended between 1.2024
    // and 1.2042 m/s. They are the two branches of one fold.
    let params = Params { k_n: 10.0, mu: 0.2, c: 0.4, ..Default::default() };
    let c = run(&params, 1.1, &[0.4, 1.6], &ContinuationOptions::default());
    check_fold(&params, &c, (1.2024, 1.2042));
    let near = |branch: usize| {
        c.points
            .iter()
            .filter(|p| p.branch == branch)
            .min_by(|a, b| (a.speed - 1.2).abs().total_cmp(&(b.speed - 1.2).abs()))
            .unwrap()
    };
    let (a, b) = (near(0), near(1));
    assert!((a.speed - 1.2).abs() < 0.005 && (b.speed - 1.2).abs() < 0.005);
    assert!((a.fixed_point.z.dphi - 0.61).abs() < 0.03, "{}", a.fixed_point.z.dphi);
    assert!((b.fixed_point.z.dphi - 0.83).abs() < 0.03, "{}", b.fixed_point.z.dphi);
}

#[test]
fn tangent_agrees_with_differences_of_neighbouring_points() {
    // Small fixed steps h through the fold of the Table II family (where the
    // branch is most curved): the central difference (z_{k+1} - z_{k-1}) /
    // |.| of the converged points approximates the unit tangent at z_k to
    // O(h^2), so the worst error must fall about fourfold when h is halved.
    let params = Params::default();
    let worst = |h: f64| {
        let opts = ContinuationOptions { step: h, max_step: h, min_step: h / 8.0, ..Default::default() };
        let c = run(&params, 1.12, &[1.4], &opts);
        assert_eq!(c.folds.len(), 1, "{:?}", c.ends);
        let mut worst: f64 = 0.0;
        // Only triples of equal chords (a halved step after a failure, or
        // the last step, makes the difference one-sided and O(h)).
        for w in c.points.windows(3) {
            let (h0, h1) = (w[1].arclength - w[0].arclength, w[2].arclength - w[1].arclength);
            if (h0 - h1).abs() > 0.01 * h0 {
                continue;
            }
            let (za, zc) = (w[0].fixed_point.z.to_array(), w[2].fixed_point.z.to_array());
            let d: Vec<f64> = (0..5).map(|i| zc[i] - za[i]).collect();
            let n = d.iter().map(|x| x * x).sum::<f64>().sqrt();
            let err = (0..5).map(|i| (d[i] / n - w[1].tangent[i]).abs()).fold(0.0, f64::max);
            worst = worst.max(err);
        }
        (worst, c.points.len())
    };
    let (w1, n1) = worst(1e-3);
    let (w2, n2) = worst(5e-4);
    eprintln!("h = 1e-3: {n1} points, worst {w1:.2e}; h = 5e-4: {n2} points, worst {w2:.2e}");
    assert!(n1 > 10 && w1 < 5e-3 && w2 < w1 / 3.0, "{w1:e} {w2:e}");
}

#[test]
fn points_away_from_folds_agree_with_the_fixed_point_solver() {
    // Where the branch is a graph over the speed (|t_v| > 0.9), each point
    // is the gait that `find_fixed_point` finds at its speed from the
    // paper's initial condition (a different solve and seed).
    let params = Params::default();
    let c = run(&params, 1.0, &[0.85, 1.12], &ContinuationOptions::default());
    let mut opts = FixedPointOptions { seed_steps: 30, ..Default::default() };
    opts.mode = fmch_poincare::FixedPointMode::Family;
    let mut checked = 0;
    for p in c.points.iter().filter(|p| p.tangent[1].abs() > 0.9) {
        let fp = find_fixed_point(&params, p.speed, &Seed::Paper, &opts).unwrap();
        assert_eq!(fp.status, NewtonStatus::Converged);
        let (a, b) = (fp.z.to_array(), p.fixed_point.z.to_array());
        let d = (0..5).map(|i| (a[i] - b[i]).abs()).fold(0.0, f64::max);
        assert!(d < 1e-8, "at {} m/s: |dz| = {d:e}", p.speed);
        assert!((fp.max_nontrivial - p.fixed_point.max_nontrivial).abs() < 1e-6);
        assert_eq!(fp.stable, p.fixed_point.stable);
        checked += 1;
    }
    assert!(checked >= 5, "{checked}");
    // Both ends reached exactly.
    assert_eq!(c.points[0].speed, 0.85);
    assert_eq!(c.points.last().unwrap().speed, 1.12);
    assert!(c.folds.is_empty());
}

/// [`run`] for a model parameter: every point at the fixed speed, its
/// parameters those of the point.
fn run_in(params: &Params, name: &str, speed: f64, to: &[f64]) -> Continuation {
    let c = continue_in_parameter(params, name, speed, to, &ContinuationOptions::default()).unwrap();
    assert_eq!(c.parameter, name);
    assert!(!c.points.is_empty(), "{:?}", c.ends);
    for p in &c.points {
        assert_eq!(p.fixed_point.status, NewtonStatus::Converged);
        assert_eq!((p.speed, p.fixed_point.z.vx), (speed, speed));
        let n: f64 = p.tangent.iter().map(|x| x * x).sum::<f64>().sqrt();
        assert!((n - 1.0).abs() < 1e-12, "tangent not unit: {n}");
    }
    c
}

/// `params` with the parameter `name` set to `v`.
fn with(params: &Params, name: &str, v: f64) -> Params {
    let mut p = *params;
    assert!(p.set(name, v));
    p
}

/// Each point of `c` must be the gait that `find_fixed_point` finds from
/// the paper's initial condition at its parameters and speed (a different
/// solver, seed and step map), or, where that seed leads to another gait
/// (several coexist), one of the gaits of the full gait search there; to
/// 1e-8 in the state, its multipliers the same to 1e-6, and a fixed point
/// (< 1e-9) by a fresh step map there. Returns how many points needed the
/// search.
fn check_against_solves(params: &Params, c: &Continuation) -> usize {
    let name = c.parameter.as_str();
    let mut opts = FixedPointOptions { seed_steps: 30, ..Default::default() };
    opts.mode = fmch_poincare::FixedPointMode::Family;
    let dist = |a: &fmch_poincare::FixedPoint, z: &[f64; 5]| {
        (0..5).map(|i| (a.z.to_array()[i] - z[i]).abs()).fold(0.0, f64::max)
    };
    let mut searched = 0;
    for p in &c.points {
        let at = with(params, name, p.value);
        let z = p.fixed_point.z.to_array();
        assert!(residual(&at, &z) < 1e-9, "{name} = {}: not a fixed point", p.value);
        let mut fp = find_fixed_point(&at, p.speed, &Seed::Paper, &opts).unwrap();
        if fp.status != NewtonStatus::Converged || dist(&fp, &z) > 1e-3 {
            searched += 1;
            let sopts = fmch_poincare::SearchOptions { fixed_point: opts, ..Default::default() };
            let found = fmch_poincare::search_gaits(&at, p.speed, &[], &sopts).unwrap();
            let near = found.gaits.iter().min_by(|a, b| dist(&a.fixed_point, &z).total_cmp(&dist(&b.fixed_point, &z)));
            fp = near.unwrap_or_else(|| panic!("{name} = {}: no gait found", p.value)).fixed_point;
        }
        assert_eq!(fp.status, NewtonStatus::Converged, "{name} = {}", p.value);
        let d = dist(&fp, &z);
        assert!(d < 1e-8, "{name} = {}: |dz| = {d:e}", p.value);
        for (a, b) in fp.multipliers.iter().zip(&p.fixed_point.multipliers) {
            assert!((a.re - b.re).abs() < 1e-6 && (a.im - b.im).abs() < 1e-6, "{name} = {}: {a:?} {b:?}", p.value);
        }
        assert!((fp.max_nontrivial - p.fixed_point.max_nontrivial).abs() < 1e-6);
        assert_eq!(fp.stable, p.fixed_point.stable);
        // The trivial multiplier is the one along the family in speed.
        assert!((p.fixed_point.trivial_multiplier.unwrap().re - 1.0).abs() < 1e-6);
    }
    searched
}

#[test]
fn continuation_in_c_agrees_with_independent_solves() {
    // The branch in c at 1 m/s, Table II otherwise.
    let params = Params::default();
    let c = run_in(&params, "c", 1.0, &[0.1, 0.5]);
    assert!(c.folds.is_empty(), "{:?}", c.folds);
    // Both ends reached exactly, by increasing c.
    assert_eq!(c.points[0].value, 0.1);
    assert_eq!(c.points.last().unwrap().value, 0.5);
    assert!(c.points.windows(2).all(|w| w[1].value > w[0].value));
    assert!(c.points.len() >= 8, "{}", c.points.len());
    // The paper's seed finds every one of these gaits.
    assert_eq!(check_against_solves(&params, &c), 0);
    let mut opts = FixedPointOptions { seed_steps: 30, ..Default::default() };
    opts.mode = fmch_poincare::FixedPointMode::Family;
    // The tangent (which holds dP/dc by central differences) against the
    // central difference of two independent solves at c = 0.26 -+ 1e-3:
    // w = (y_h, y', phi, phi', c / s) with the scale s = 1 m for c.
    assert_eq!(Parameter::parse("c").unwrap().scale(&params), 1.0);
    let start = c.points.iter().find(|p| p.value == 0.26).unwrap();
    let solve = |v: f64| find_fixed_point(&with(&params, "c", v), 1.0, &Seed::Paper, &opts).unwrap().z.to_array();
    let (zp, zm) = (solve(0.261), solve(0.259));
    let mut d: Vec<f64> = (0..5).map(|i| zp[i] - zm[i]).collect();
    d[1] = 0.002;
    let n = d.iter().map(|x| x * x).sum::<f64>().sqrt();
    let err = (0..5).map(|i| (d[i] / n - start.tangent[i]).abs()).fold(0.0, f64::max);
    eprintln!("tangent at c = 0.26 against differences of solves: {err:.1e}");
    assert!(err < 1e-6, "tangent {:?} against differences {d:?}: {err:e}", start.tangent);
}

#[test]
fn continuation_in_k_hip_with_the_linear_hip_agrees_with_independent_solves() {
    // A parameter whose scale is not 1: k_hip enters w over s = 1024 N m/rad
    // (the power of two nearest m g l0 = 784.8); the ends must still be
    // reached exactly and every point be the independently solved gait.
    let params = Params { hip: HipKind::Linear, ..Params::default() };
    assert_eq!(Parameter::parse("k_hip").unwrap().scale(&params), 1024.0);
    let c = run_in(&params, "k_hip", 0.8, &[100.0, 300.0]);
    assert_eq!((c.points[0].value, c.points.last().unwrap().value), (100.0, 300.0), "{:?}", c.ends);
    assert!(c.points.windows(2).all(|w| w[1].value > w[0].value));
    assert!(c.points.len() >= 5, "{}", c.points.len());
    let searched = check_against_solves(&params, &c);
    eprintln!("{searched} of {} points needed the gait search", c.points.len());
}

#[test]
fn a_fold_in_mu_is_the_fold_in_speed_of_the_family_at_that_mu() {
    // Exploring mu at 1 m/s (Table II otherwise): the branch turns back
    // in mu near 0.366 where a multiplier passes +1, and ends soon after
    // (the swing foot below ground). A fold in a parameter at speed v0 is
    // where (DP - I)[:, u] is singular, i.e. where the family in speed at
    // that parameter value has its fold at v0: the speed continuation at
    // the located mu (independent of this one) must turn back at 1 m/s.
    let params = Params::default();
    let c = run_in(&params, "mu", 1.0, &[0.3, 0.45]);
    assert_eq!(c.folds.len(), 1, "{:?} {:?}", c.folds, c.ends);
    let f = c.folds[0];
    let at = with(&params, "mu", f.value);
    assert!(f.refined && f.residual < 1e-9 && f.tangent_value < 1e-8, "{f:?}");
    assert!(residual(&at, &f.z.to_array()) < 1e-9);
    assert_eq!(f.speed, 1.0);
    // mu is largest at the fold: every point lies below it, some on the
    // branch after it.
    let max = c.points.iter().map(|p| p.value).fold(f64::NEG_INFINITY, f64::max);
    assert!(f.value >= max - 1e-12 && f.value < 0.45, "fold at mu = {}, a point at {max}", f.value);
    assert!(c.points.iter().any(|p| p.branch == 1 && p.value < f.value), "{:?}", c.ends);
    for p in c.points.iter().filter(|p| p.branch == 1) {
        assert!(residual(&with(&params, "mu", p.value), &p.fixed_point.z.to_array()) < 1e-9);
        assert!(p.tangent[1] < 0.0);
    }
    // A multiplier leaves the unit circle through +1 at the fold.
    assert!(
        c.crossings.iter().any(|x| x.kind == fmch_poincare::CrossingKind::PlusOne && (x.value - f.value).abs() < 1e-3),
        "{:?}",
        c.crossings
    );
    // The family in speed at that mu: no gait just below 1 m/s, so start
    // above it and go down.
    let s = run(&at, 1.02, &[0.9], &ContinuationOptions::default());
    assert_eq!(s.folds.len(), 1, "{:?} {:?}", s.folds, s.ends);
    let g = s.folds[0];
    eprintln!("fold in mu at 1 m/s: mu = {}; the speed fold there: {} m/s, |dz| = {:.1e}", f.value, g.speed, {
        (0..5).map(|i| (g.z.to_array()[i] - f.z.to_array()[i]).abs()).fold(0.0, f64::max)
    });
    assert!((g.speed - 1.0).abs() < 1e-6, "the speed fold at mu = {} is at {} m/s", f.value, g.speed);
    let dz = (0..5).map(|i| (g.z.to_array()[i] - f.z.to_array()[i]).abs()).fold(0.0, f64::max);
    assert!(dz < 1e-5, "fold states differ by {dz:e}");
}

#[test]
fn bad_parameters_and_targets_are_refused_naming_the_field() {
    let params = Params::default();
    let opts = ContinuationOptions::default();
    // Unknown names: the error lists the allowed ones.
    let e = Parameter::parse("stiffness").unwrap_err();
    assert_eq!(e.field, "parameter");
    assert!(e.expected.contains("speed") && e.expected.contains("k_hip") && e.expected.contains("alpha0"), "{e}");
    let e = continue_along(&params, Parameter::Model("nope"), 1.0, None, &[0.3], &opts).unwrap_err();
    assert_eq!(e.field, "parameter");
    assert_eq!(continue_in_parameter(&params, "nope", 1.0, &[0.3], &opts).unwrap_err().field, "parameter");
    // psi0 (and gamma for the VPP) leave the family as soon as they move.
    let e = continue_in_parameter(&params, "psi0", 1.0, &[0.05], &opts).unwrap_err();
    assert_eq!(e.field, "psi0");
    assert!(e.expected.contains("family"), "{e}");
    let vpp = Params { hip: HipKind::Vpp, ..params };
    assert_eq!(continue_in_parameter(&vpp, "gamma", 1.0, &[0.05], &opts).unwrap_err().field, "gamma");
    // A parameter the controller does not use.
    let e = continue_in_parameter(&params, "k_hip", 1.0, &[150.0], &opts).unwrap_err();
    assert_eq!(e.field, "k_hip");
    assert!(e.expected.contains("fmch"), "{e}");
    // The family itself needs psi0 = 0 whatever the parameter.
    let tilted = Params { psi0: 0.02, ..params };
    assert_eq!(continue_in_parameter(&tilted, "c", 1.0, &[0.3], &opts).unwrap_err().field, "psi0");
    // Targets outside the parameter's range, and a bad fixed speed.
    for (name, t) in [("mu", 1.5), ("c", 1.2), ("k_n", -1.0), ("c", f64::NAN)] {
        let e = continue_in_parameter(&params, name, 1.0, &[t], &opts).unwrap_err();
        assert_eq!(e.field, name, "{e}");
        assert!(e.value == t || t.is_nan(), "{e}");
    }
    let e = continue_in_parameter(&params, "r_h", 1.0, &[1.5], &opts).unwrap_err();
    assert_eq!(e.field, "r_h");
    assert_eq!(continue_in_parameter(&params, "c", -1.0, &[0.3], &opts).unwrap_err().field, "speed");
    // For the speed, out-of-range targets are still `to`.
    assert_eq!(continue_in_speed(&params, 1.0, &[25.0], &opts).unwrap_err().field, "to");
}

/// The stability boundary of the Table II family (a complex pair leaving
/// the unit circle near 1.14 m/s, README) is located by bisection: runs with
/// the default steps and with steps as coarse as allowed (max_step 0.5)
/// report it at the same speed to 1e-6 m/s, and independent solves
/// (`find_fixed_point` from the paper's seed) 1e-5 m/s either side of it
/// are stable below and unstable above.
#[test]
fn the_stability_boundary_is_bisected_independently_of_the_step_size() {
    let params = Params::default();
    let fine = run(&params, 1.0, &[1.3], &ContinuationOptions::default());
    let coarse_opts = ContinuationOptions { step: 0.3, max_step: 0.5, ..ContinuationOptions::default() };
    let coarse = run(&params, 1.0, &[1.3], &coarse_opts);
    let first = |c: &Continuation| {
        *c.crossings
            .iter()
            .find(|x| x.value > 1.1 && x.value < 1.166 && x.branch == 0)
            .unwrap_or_else(|| panic!("{:?}", c.crossings))
    };
    let (a, b) = (first(&fine), first(&coarse));
    assert!(a.bisections > 10 && b.bisections > 10, "{a:?} {b:?}");
    assert!(a.bracket.1 - a.bracket.0 < 1e-7, "{a:?}");
    assert!((a.value - b.value).abs() < 1e-6, "fine {} vs coarse {}", a.value, b.value);
    assert_eq!((a.kind, b.kind), (fmch_poincare::CrossingKind::ComplexPair, fmch_poincare::CrossingKind::ComplexPair));
    let stable_at = |v: f64| {
        let fp = find_fixed_point(&params, v, &Seed::Paper, &FixedPointOptions::default()).unwrap();
        assert_eq!(fp.status, NewtonStatus::Converged, "at {v}");
        fp.max_nontrivial < 1.0
    };
    assert!(stable_at(a.value - 1e-5) && !stable_at(a.value + 1e-5), "boundary at {}", a.value);
}

/// `Parameter::scale` and `Parameter::check` come from the parameters'
/// declaration (`Size`, `UsedBy`, `Role`): they must give what the
/// hand-written lists did before it (copied here), for every parameter,
/// hip controller and leg rule, and the declared asymmetry parameters must
/// be the ones `has_gait_family` tests.
#[test]
fn scale_and_check_from_the_declaration_match_the_hand_written_lists() {
    use fmch_model::{LegKind, PARAM_NAMES, Role};
    let old_scale = |name: &str, p: &Params| {
        let size = match name {
            "m" | "j" | "l0" | "g" | "k_n" | "f_n" => p.get(name).unwrap().abs(),
            "r_h" | "c" | "r_vpp" => p.l0,
            "k0" | "k_hip" => p.m * p.g * p.l0,
            _ => 1.0,
        };
        if size.is_finite() && size > 0.0 { 2f64.powi(size.log2().round() as i32) } else { 1.0 }
    };
    let old_used = |name: &str, p: &Params| match name {
        "c" => p.hip == HipKind::Fmch,
        "k0" | "f_n" => p.hip == HipKind::FmchGeneral,
        "k_hip" => p.hip == HipKind::Linear,
        "r_vpp" | "gamma" => p.hip == HipKind::Vpp,
        "psi0" => matches!(p.hip, HipKind::Fmch | HipKind::FmchGeneral | HipKind::Linear),
        "mu" => p.leg == LegKind::Vbla,
        "alpha0" => p.leg == LegKind::FixedAngle,
        _ => true,
    };
    for hip in HipKind::ALL {
        for leg in [LegKind::Vbla, LegKind::FixedAngle] {
            for p in
                [Params { hip, leg, ..Params::default() }, Params { hip, leg, m: 60.0, l0: 0.9, ..Params::default() }]
            {
                for name in PARAM_NAMES {
                    let par = Parameter::parse(name).unwrap();
                    assert_eq!(par.scale(&p), old_scale(name, &p), "scale of {name}");
                    let ok = old_used(name, &p) && !matches!(name, "psi0" | "gamma");
                    let got = par.check(&p);
                    assert_eq!(got.is_ok(), ok, "{name} with {} / {}: {got:?}", hip.name(), leg.name());
                    if let Err(e) = got {
                        assert_eq!(e.field, name);
                        let why = if old_used(name, &p) { "family" } else { "does not use it" };
                        assert!(e.expected.contains(why), "{e}");
                    }
                }
                // has_gait_family: every asymmetry parameter the controller
                // uses is 0.
                for v in [0.0, 0.02] {
                    let q = Params { psi0: v, gamma: v, ..p };
                    let symmetric = fmch_model::PARAMS
                        .iter()
                        .filter(|i| i.role == Role::Asymmetry && i.used_by.uses(&q))
                        .all(|i| i.value(&q) == 0.0);
                    assert_eq!(fmch_poincare::fixed_point::has_gait_family(&q), symmetric, "{} at {v}", hip.name());
                }
            }
        }
    }
    assert_eq!(Parameter::Speed.scale(&Params::default()), 1.0);
}
