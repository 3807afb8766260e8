//! Validation of the VPP estimate on the simulator (issue 12): walk with
//! the VPP controller (eq. 10) at known `r_vpp` and `gamma`, estimate from
//! the simulated single-support samples (eq. 12, 18, 19) and compare; and
//! with FMCH (eq. 12) at known `c` and `psi0`, which the line recovers to
//! fitting precision.
//!
//! Every walk starts from the paper's initial condition with the Table II
//! parameters otherwise, 10 steps sampled every 1 ms: the same data as
//! `fmch simulate --hip vpp --r-vpp R --gamma G --steps 10 --out w.parquet`
//! followed by `fmch vpp-fit w.parquet`.

use fmch_model::{HipKind, Model, Params, Phase, SectionState, SimOptions, TrajectoryRecorder, walk};
use fmch_sweep::vpp::{FitStatus, Sample, TrajectoryRow, VppEstimate, VppOptions, estimate_vpp, stance_samples};

const STEPS: usize = 10;

/// The stance leg's single-support samples of a walk, and the steps it
/// completed.
fn walk_samples(p: &Params) -> (Vec<Sample>, usize) {
    let mut rec = TrajectoryRecorder::new(Model::new(p), 1e-3);
    let w = walk(p, &SimOptions::default(), &SectionState::default(), STEPS, &mut rec).expect("valid parameters");
    let rows: Vec<TrajectoryRow> = rec.points.iter().map(TrajectoryRow::from).collect();
    let s = stance_samples(&rows).expect("one leg on the ground in single support");
    (s.into_iter().map(|s| s.sample).collect(), w.steps.len())
}

fn vpp_walk(r_vpp: f64, gamma: f64) -> (VppEstimate, usize) {
    let p = Params { hip: HipKind::Vpp, r_vpp, gamma, ..Params::default() };
    let (s, steps) = walk_samples(&p);
    (estimate_vpp(&s, &VppOptions { r_h: p.r_h, ..Default::default() }).expect("valid samples"), steps)
}

/// Relative error of `r_vpp`, and the error of `gamma`: relative, or at
/// `gamma = 0` absolute over 0.01 rad (a tenth of the tested range).
fn errors(e: &VppEstimate, r_vpp: f64, gamma: f64) -> (f64, f64) {
    let r = e.r_vpp.expect("r_vpp").value;
    let g = e.gamma.expect("gamma").value;
    ((r - r_vpp) / r_vpp, (g - gamma) / gamma.abs().max(0.01))
}

const GAMMAS: [f64; 5] = [-0.1, -0.05, 0.0, 0.05, 0.1];

#[test]
fn vpp_walks_recover_r_vpp_and_gamma_within_two_percent_up_to_0_3_m() {
    // The paper's Appendix A-B: FMCH approximates the VPP torque (eq. 10)
    // "with error less than 2%" for walking's parameter ranges; the
    // estimate inverts that approximation, so it must land within 2 %.
    for r_vpp in [0.1, 0.2, 0.3] {
        for gamma in GAMMAS {
            let (e, steps) = vpp_walk(r_vpp, gamma);
            assert!(steps >= 6, "r_vpp {r_vpp}, gamma {gamma}: only {steps} steps");
            assert_eq!(e.status, FitStatus::Ok, "r_vpp {r_vpp}, gamma {gamma}");
            assert!(e.n_samples > 500 && e.n_low_force == 0, "{e:?}");
            let (er, eg) = errors(&e, r_vpp, gamma);
            assert!(er.abs() < 0.02, "r_vpp {r_vpp}, gamma {gamma}: r_vpp off by {:.3} %", 100.0 * er);
            assert!(eg.abs() < 0.02, "r_vpp {r_vpp}, gamma {gamma}: gamma off by {:.3} %", 100.0 * eg);
            // The fit is close to a line but not exactly (eq. 10 is not
            // eq. 12): r2 below 1, the standard errors above 0.
            let line = e.line.unwrap();
            assert!(line.r2 > 0.999 && line.r2 < 1.0 - 1e-12, "r2 {}", line.r2);
            assert!(e.gamma.unwrap().se > 0.0);
        }
    }
}

#[test]
fn recovery_error_by_vpp_height() {
    // The README's table: the largest errors over gamma in [-0.1, 0.1]
    // per height (`cargo test --release -p fmch-sweep --test vpp --
    // --nocapture recovery_error_by_vpp_height`). Held to 2 % up to 0.4 m
    // (the paper's bound; measured well inside it), reported above.
    println!(
        "| r_vpp [m] | largest \\|error\\| of r_vpp | the same in mm | largest \\|error\\| of gamma | psi range [rad] | fewest steps walked (of 10) |"
    );
    println!("|---|---|---|---|---|---|");
    for r_vpp in [0.1, 0.2, 0.3, 0.4, 0.6, 1.0] {
        let (mut wr, mut wg, mut lo, mut hi, mut min_steps) = (0.0_f64, 0.0_f64, 0.0_f64, 0.0_f64, STEPS);
        let mut mm = 0.0_f64;
        for gamma in GAMMAS {
            let (e, steps) = vpp_walk(r_vpp, gamma);
            assert_eq!(e.status, FitStatus::Ok, "r_vpp {r_vpp}, gamma {gamma}");
            let (er, eg) = errors(&e, r_vpp, gamma);
            wr = wr.max(er.abs());
            mm = mm.max(1e3 * (er * r_vpp).abs());
            wg = wg.max(eg.abs());
            let (a, b) = e.psi_range.unwrap();
            (lo, hi) = (lo.min(a), hi.max(b));
            min_steps = min_steps.min(steps);
        }
        println!(
            "| {r_vpp} | {:.2} % | {mm:.2} | {:.2} % | {lo:.2} .. {hi:.2} | {min_steps} |",
            100.0 * wr,
            100.0 * wg
        );
        if r_vpp <= 0.4 {
            assert!(wr < 0.02 && wg < 0.02, "r_vpp {r_vpp}: {wr} {wg}");
        }
    }
}

#[test]
fn fmch_walks_recover_c_and_psi0_to_fitting_precision() {
    // eq. 12 holds exactly in the simulator, so tau/F is exactly linear in
    // psi: the fit returns c and psi0 to rounding, and r_vpp is eq. 18-19
    // computed independently by the model crate's `vpp_distance_for_gain`.
    for c in [0.15, 0.26, 0.4] {
        for psi0 in [-0.02, 0.0, 0.02] {
            let p = Params { hip: HipKind::Fmch, c, psi0, ..Params::default() };
            let (s, steps) = walk_samples(&p);
            assert!(steps >= 4, "c {c}, psi0 {psi0}: {steps} steps");
            let e = estimate_vpp(&s, &VppOptions { r_h: p.r_h, ..Default::default() }).unwrap();
            let (ce, pe) = (e.c.unwrap(), e.psi0.unwrap());
            assert!((ce.value - c).abs() < 1e-10 && ce.se < 1e-10, "c {c}: {ce:?}");
            assert!((pe.value - psi0).abs() < 1e-9 && pe.se < 1e-9, "psi0 {psi0}: {pe:?}");
            assert!(e.line.unwrap().r2 > 1.0 - 1e-12);
            let r = Params::vpp_distance_for_gain(e.l_mean.unwrap(), c);
            assert!((e.r_vpp.unwrap().value - (r - p.r_h)).abs() < 1e-9);
            if psi0 != 0.0 {
                let gamma = r * psi0 / (r - p.r_h);
                assert!((e.gamma.unwrap().value - gamma).abs() < 1e-8);
            }
        }
    }
}

#[test]
fn stance_samples_follow_the_step_structure() {
    // A walk of n steps from mid-stance has n + 1 single-support phases
    // (each step's single_support_b joins the next step's single_support_a
    // on the same leg); the first starts and the last ends at mid-stance,
    // so n - 1 are complete. Samples alternate legs between phases, are in
    // time order without repeats, and carry the stance leg's values.
    let p = Params::default();
    let mut rec = TrajectoryRecorder::new(Model::new(&p), 1e-3);
    let w = walk(&p, &SimOptions::default(), &SectionState::default(), STEPS, &mut rec).unwrap();
    assert_eq!(w.steps.len(), STEPS);
    let rows: Vec<TrajectoryRow> = rec.points.iter().map(TrajectoryRow::from).collect();
    let s = stance_samples(&rows).unwrap();
    let phases = s.last().unwrap().stance + 1;
    assert_eq!(phases, STEPS + 1);
    let complete: std::collections::BTreeSet<usize> = s.iter().filter(|x| x.complete).map(|x| x.stance).collect();
    assert_eq!(complete.len(), STEPS - 1);
    assert!(!complete.contains(&0) && !complete.contains(&STEPS));
    for w in s.windows(2) {
        assert!(w[1].sample.t > w[0].sample.t, "{:?}", w);
        assert_eq!(w[1].stance == w[0].stance, w[1].leg == w[0].leg);
    }
    for x in &s {
        let point = &rec.points[x.row];
        assert_ne!(point.phase, Phase::DoubleSupport);
        assert!(point.legs[x.leg].contact && !point.legs[1 - x.leg].contact);
        assert_eq!(x.sample.force, point.legs[x.leg].force);
        assert_eq!(x.leg, x.stance % 2, "leg 1 is the first stance leg");
    }
}
