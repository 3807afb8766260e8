//! Pseudo-arclength continuation of the gait family: folds passed, tangents
//! and agreement with the fixed-point solver.

use fmch_model::Params;
use fmch_poincare::continuation::{Continuation, ContinuationOptions, continue_in_speed};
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
