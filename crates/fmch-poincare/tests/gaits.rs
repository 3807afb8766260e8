//! Fixed points, Jacobians and multipliers of the step map.

use fmch_model::{HipKind, Params, SectionState, SimOptions};
use fmch_poincare::*;

fn opts() -> FixedPointOptions {
    FixedPointOptions { seed_steps: 30, ..Default::default() }
}

fn tight_map(params: &Params) -> StepMap {
    StepMap::new(params, &SimOptions::with_rtol(1e-12)).unwrap()
}

#[test]
fn table2_gait_from_the_papers_initial_condition() {
    // The paper (Table II, Sec. III-A): stable walking at 1 m/s from
    // z0 = (0.99, 1, 0, pi/2, 0). Newton from z0 with no seed steps.
    let params = Params::default();
    let o = FixedPointOptions { tol: 1e-10, ..Default::default() };
    let fp = find_fixed_point(&params, 1.0, &Seed::Paper, &o).unwrap();
    assert_eq!(fp.status, NewtonStatus::Converged);
    assert_eq!(fp.formulation, Formulation::Family);
    assert!(fp.residual < 1e-10, "{}", fp.residual);
    assert!(fp.residuals.iter().all(|r| r.abs() < 1e-10));
    assert!(fp.stable, "max nontrivial {}", fp.max_nontrivial);
    // Symmetric gait (docs/model.md): y' = 0 and phi = pi/2 at mid-stance.
    assert!(fp.z.vy.abs() < 1e-8 && (fp.z.phi - std::f64::consts::FRAC_PI_2).abs() < 1e-8, "{:?}", fp.z);
    // An independent check of P(z*) = z* with a map integrated 100x more
    // tightly than the solve: the difference is the solve's integration
    // error, bounded by 1e-9.
    let mut map = tight_map(&params);
    let p = map.eval(&fp.z.to_array()).unwrap();
    for (a, b) in p.iter().zip(fp.z.to_array()) {
        assert!((a - b).abs() < 1e-9, "{a} vs {b}");
    }
    let m = fp.metrics.expect("descriptors");
    assert!((m.mean_speed - 1.0).abs() < 0.02 && m.step_length > 0.1);
}

#[test]
fn newton_converges_quadratically() {
    // Near a regular solution Newton's error is squared each step:
    // r_{k+1} <= C r_k^2. Start 1e-3 away from the Table II gait.
    let params = Params::default();
    let o = FixedPointOptions { tol: 1e-13, max_iter: 8, ..Default::default() };
    let star = find_fixed_point(&params, 1.0, &Seed::Paper, &o).unwrap().z.to_array();
    let mut map = StepMap::new(&params, &o.sim).unwrap();
    let mut z0 = star;
    z0[0] += 1e-3;
    z0[4] -= 3e-3;
    let run = newton(&mut map, z0, Formulation::Family, &o);
    let h = &run.history;
    assert!(h.len() >= 3, "{h:?}");
    // Pairs above the noise floor of the computed map (~1e-10).
    let pairs: Vec<(f64, f64)> = h.windows(2).map(|w| (w[0], w[1])).filter(|(_, b)| *b > 1e-9).collect();
    assert!(pairs.len() >= 2, "{h:?}");
    for (a, b) in pairs {
        assert!(b < 50.0 * a * a, "not quadratic: {a:e} -> {b:e} in {h:?}");
    }
    assert!(*h.last().unwrap() < 1e-9, "{h:?}");
}

#[test]
fn trivial_multiplier_is_one_on_family_gaits() {
    // docs/model.md: every fixed point of the family has a multiplier 1 along it.
    for (hip, v) in [(HipKind::Fmch, 0.8), (HipKind::Fmch, 1.1), (HipKind::Linear, 1.0), (HipKind::Vpp, 0.9)] {
        let params = Params { hip, k_hip: 150.0, ..Default::default() };
        let fp = find_fixed_point(&params, v, &Seed::Paper, &opts()).unwrap();
        assert_eq!(fp.status, NewtonStatus::Converged, "{hip:?} {v}");
        let t = fp.trivial_multiplier.expect("family");
        assert!((t.re - 1.0).abs() < 1e-6 && t.im == 0.0, "{hip:?} {v}: {t:?}");
    }
}

/// The README's "FMCH against a linear hip spring" table: rows `(speed,
/// controller, max nontrivial |lambda|, stable, step length, peak |total hip
/// torque|, positive hip work)`, parsed from the README itself so that the
/// published numbers are re-measured by every test run.
fn readme_comparison_rows() -> Vec<(f64, bool, f64, bool, f64, f64, f64)> {
    let doc = include_str!("../../../README.md");
    let start = doc.find("### FMCH against a linear hip spring").expect("README section");
    let num = |cell: &str| -> f64 {
        cell.split_whitespace().next().and_then(|t| t.parse().ok()).unwrap_or_else(|| panic!("{cell}"))
    };
    doc[start..]
        .lines()
        .skip_while(|l| !l.starts_with("| speed | controller | max nontrivial"))
        .skip(2)
        .take_while(|l| l.starts_with('|'))
        .map(|l| {
            let c: Vec<&str> = l.split('|').map(str::trim).collect();
            (num(c[1]), c[2].starts_with("linear"), num(c[3]), c[4] == "yes", num(c[5]), num(c[6]), num(c[7]))
        })
        .collect()
}

#[test]
fn fmch_against_a_linear_spring_as_the_readme_states() {
    // The comparison the paper motivates: FMCH (Table II) against a linear
    // hip spring k_hip = 150 N m/rad at 0.8 and 1.0 m/s. Expected values:
    // the README's table (as printed to its precision); the verdicts are
    // the paper's (FMCH stable at these speeds) and the README's (the linear
    // spring has the smaller multipliers, at about three times the torque).
    let rows = readme_comparison_rows();
    assert_eq!(rows.len(), 4, "{rows:?}");
    for (v, linear, lam, stable, length, torque, work) in rows {
        let params = if linear {
            Params { hip: HipKind::Linear, k_hip: 150.0, ..Default::default() }
        } else {
            Params::default()
        };
        let fp = find_fixed_point(&params, v, &Seed::Paper, &opts()).unwrap();
        assert_eq!(fp.status, NewtonStatus::Converged, "{v} {linear}");
        let m = fp.metrics.expect("descriptors");
        let row = format!(
            "{v} linear={linear}: {} {} {} {} {}",
            fp.max_nontrivial, fp.stable, m.step_length, m.peak_torque_total, m.hip_work_positive
        );
        assert!((fp.max_nontrivial - lam).abs() <= 5e-5, "{row}");
        assert_eq!(fp.stable, stable, "{row}");
        assert!((m.step_length - length).abs() <= 5e-4, "{row}");
        assert!((m.peak_torque_total - torque).abs() <= 0.05, "{row}");
        assert!((m.hip_work_positive - work).abs() <= 0.005, "{row}");
    }
    for v in [0.8, 1.0] {
        let f = find_fixed_point(&Params::default(), v, &Seed::Paper, &opts()).unwrap();
        let l = find_fixed_point(
            &Params { hip: HipKind::Linear, k_hip: 150.0, ..Default::default() },
            v,
            &Seed::Paper,
            &opts(),
        )
        .unwrap();
        assert!(f.stable && l.stable);
        assert!(l.max_nontrivial < f.max_nontrivial, "{v}");
        let (tf, tl) = (f.metrics.unwrap().peak_torque_total, l.metrics.unwrap().peak_torque_total);
        assert!(tl > 2.5 * tf, "{v}: {tl} vs {tf}");
    }
}

fn assert_jacobians_agree(params: &Params, z: &SectionState) {
    // Two independent computations of DP: fourth-order central differences
    // of the plain map (step 1e-4: truncation ~1e-16 P^(5), rounding
    // ~1e-12/1e-4) and the variational equations with saltation matrices.
    let mut map = tight_map(params);
    let za = z.to_array();
    let (p, jv) = map.jacobian_variational(&za).unwrap();
    let p_plain = map.eval(&za).unwrap();
    let jf = map.jacobian_fd4(&za, 1e-4).unwrap();
    for i in 0..5 {
        assert!((p[i] - p_plain[i]).abs() < 1e-10);
        for j in 0..5 {
            let d = (jv[(i, j)] - jf[(i, j)]).abs();
            assert!(d < 1e-6, "{:?} DP[{i}][{j}]: variational {} fd {} diff {d:e}", params.hip, jv[(i, j)], jf[(i, j)]);
        }
    }
}

#[test]
fn variational_jacobian_matches_finite_differences_for_every_controller() {
    let z0 = SectionState::default();
    let off = SectionState { y_h: 0.988, vx: 1.05, vy: 0.01, phi: 1.58, dphi: -0.05 };
    for hip in HipKind::ALL {
        for z in [z0, off] {
            let params = Params { hip, k_hip: 150.0, ..Default::default() };
            assert_jacobians_agree(&params, &z);
        }
    }
    // Fixed angle of attack and a non-zero rest angle.
    let params = Params { leg: fmch_model::LegKind::FixedAngle, alpha0: 1.25, psi0: 0.03, ..Default::default() };
    assert_jacobians_agree(&params, &SectionState { y_h: 0.97, ..z0 });
}

#[test]
fn broken_symmetry_reports_drift_not_a_fake_gait() {
    // docs/model.md: psi0 != 0 breaks the symmetry; the speed drifts by about
    // 0.008 m/s per step for psi0 = -0.02 (slowing down) and no fixed point
    // need exist. None is found at 1 m/s by the full search either (`fmch
    // fixed-point --psi0 -0.02 --grid-starts 10000`: exhausted, 64 seeds),
    // so the solver must fail and say why with the evidence.
    let params = Params { psi0: -0.02, ..Default::default() };
    let fp = find_fixed_point(&params, 1.0, &Seed::Paper, &opts()).unwrap();
    assert_eq!(fp.formulation, Formulation::Isolated);
    assert_ne!(fp.status, NewtonStatus::Converged, "{fp:?}");
    assert!(!fp.stable);
    let ev = fp.evidence.expect("evidence");
    assert!(ev.steps_survived >= 10);
    assert!(ev.speed_drift_per_step < -0.004 && ev.speed_drift_per_step > -0.012, "{ev:?}");
    let s =
        search_gaits(&params, 1.0, &[], &SearchOptions { grid_starts: 10_000, ..SearchOptions::default() }).unwrap();
    assert!(s.gaits.is_empty() && s.outcome == SearchOutcome::Exhausted, "{}", s.describe_failure());
}

#[test]
fn bad_input_is_an_error_naming_the_field() {
    let e = find_fixed_point(&Params { k_n: -1.0, ..Default::default() }, 1.0, &Seed::Paper, &opts()).unwrap_err();
    assert_eq!(e.field, "k_n");
    let e = find_fixed_point(&Params::default(), f64::NAN, &Seed::Paper, &opts()).unwrap_err();
    assert_eq!(e.field, "speed");
    let e =
        find_fixed_point(&Params::default(), 1.0, &Seed::Paper, &FixedPointOptions { tol: 0.0, ..opts() }).unwrap_err();
    assert_eq!(e.field, "tol");
}

#[test]
fn no_walking_is_a_named_failure_with_evidence() {
    // A steep VBLA with a soft leg: no walking at all (docs/model.md).
    let params = Params { mu: 0.9, k_n: 10.0, ..Default::default() };
    let fp = find_fixed_point(&params, 1.0, &Seed::Paper, &opts()).unwrap();
    assert_eq!(fp.status, NewtonStatus::StepFailed(fmch_model::FailureReason::SwingFootBelowGround));
    let ev = fp.evidence.unwrap();
    assert_eq!(ev.steps_survived, 0);
    assert_eq!(ev.failure, Some(fmch_model::FailureReason::SwingFootBelowGround));
}

#[test]
fn continuation_follows_the_family_and_stays_on_it() {
    let params = Params::default();
    let c = continue_in_speed(&params, 1.0, &[0.9, 1.1], &ContinuationOptions::default()).unwrap();
    assert!(c.points.len() >= 5, "{:?}", c.ends);
    assert!(
        c.points.first().unwrap().speed <= 0.9 + 1e-12 && c.points.last().unwrap().speed >= 1.1 - 1e-12,
        "{:?}",
        c.ends
    );
    for p in &c.points {
        assert_eq!(p.fixed_point.status, NewtonStatus::Converged);
        assert!((p.fixed_point.z.vx - p.speed).abs() < 1e-12);
        assert!((p.fixed_point.trivial_multiplier.unwrap().re - 1.0).abs() < 1e-6);
    }
    for w in c.points.windows(2) {
        assert!(w[1].speed > w[0].speed);
    }
    // A rest angle breaks the family: refused, naming the field.
    let e =
        continue_in_speed(&Params { psi0: 0.01, ..params }, 1.0, &[1.1], &ContinuationOptions::default()).unwrap_err();
    assert_eq!(e.field, "psi0");
}

mod properties {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig { cases: 12, rng_seed: proptest::test_runner::RngSeed::Fixed(11), ..ProptestConfig::default() })]
        /// Variational Jacobian against central differences at random
        /// section states near the paper's and random gains.
        #[test]
        fn variational_matches_fd_near_the_paper_state(
            dy in -0.006f64..0.004, dvx in -0.2f64..0.2, vy in -0.02f64..0.02,
            dphi0 in -0.02f64..0.02, dphi in -0.1f64..0.1, c in 0.15f64..0.4, mu in 0.28f64..0.38,
        ) {
            let params = Params { c, mu, ..Default::default() };
            let z = SectionState { y_h: 0.99 + dy, vx: 1.0 + dvx, vy, phi: std::f64::consts::FRAC_PI_2 + dphi0, dphi };
            // Near grazing (touchdown right after the section) the map's
            // higher derivatives blow up and no finite difference is
            // accurate; keep 5 mm of swing-foot clearance at the section.
            let model = fmch_model::Model::new(&params);
            let clearance = model.swing_foot_height(&z.to_q(params.r_h, 0.0));
            prop_assume!(clearance > 0.005);
            prop_assume!(tight_map(&params).eval(&z.to_array()).is_ok());
            assert_jacobians_agree(&params, &z);
        }
    }
}
