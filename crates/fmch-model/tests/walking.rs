//! Tests of the hybrid walking model against conservation laws, hand
//! computations, the paper's reported behaviour and crafted failures.

use fmch_model::*;
use std::f64::consts::FRAC_PI_2;

#[path = "support/brute_force.rs"]
mod brute_force;
use brute_force::{BruteForce, BruteForceWalk, peaks};

fn tight() -> SimOptions {
    let mut o = SimOptions::default();
    o.integrator.rtol = 1e-12;
    o.integrator.atol = 1e-12;
    o
}

/// Records the total energy at every phase start and segment end.
struct EnergyProbe {
    model: Model,
    values: Vec<f64>,
}
impl WalkObserver for EnergyProbe {
    fn phase_start(&mut self, _c: &StepContext, _p: Phase, feet: [Option<f64>; 2], _t: f64, q: &Body<f64>) {
        let f: Vec<f64> = feet.iter().flatten().copied().collect();
        self.values.push(self.model.energy(q, &f));
    }
    fn segment(&mut self, _c: &StepContext, _p: Phase, feet: [Option<f64>; 2], seg: &Segment<6>) {
        let f: Vec<f64> = feet.iter().flatten().copied().collect();
        self.values.push(self.model.energy(&seg.eval(seg.t_end).into(), &f));
        self.values.push(self.model.energy(&seg.eval(0.5 * (seg.t0 + seg.t_end)).into(), &f));
    }
}

#[test]
fn energy_is_conserved_without_hip_torque() {
    // Conservation law (docs/model.md): with the controller `none` the total
    // energy is constant. Without a hip torque the trunk is not stabilised,
    // so the hip sits at the CoM (r_h = 0): the trunk then feels no moment
    // and the BSLIP walks on; 20 steps are required of it here.
    let params = Params { hip: HipKind::None, r_h: 0.0, ..Default::default() };
    let model = Model::new(&params);
    let mut probe = EnergyProbe { model, values: vec![] };
    let w = walk(&params, &tight(), &SectionState::default(), 20, &mut probe).unwrap();
    assert!(w.failure.is_none(), "{:?}", w.failure);
    assert_eq!(w.steps.len(), 20);
    let e0 = probe.values[0];
    let worst = probe.values.iter().map(|e| ((e - e0) / e0).abs()).fold(0.0, f64::max);
    assert!(worst < 1e-9, "relative energy drift {worst:e}");
}

#[test]
fn energy_balance_with_hip_work() {
    // Work-energy theorem: with a hip controller, the change of total energy
    // over a step equals the work of the hip actuators (integrated
    // independently by Gauss-Legendre quadrature on the dense output).
    for hip in [HipKind::Fmch, HipKind::Linear, HipKind::Vpp] {
        let params = Params { hip, k_hip: 150.0, ..Default::default() };
        let model = Model::new(&params);
        let w = walk(&params, &tight(), &SectionState::default(), 3, &mut NoObserver).unwrap();
        assert!(!w.steps.is_empty(), "{hip:?}: {:?}", w.failure);
        for s in &w.steps {
            let q0 = s.step.start.to_q(params.r_h, 0.0);
            let e0 = model.energy(&q0, &[0.0]);
            let e1 = model.energy(&s.step.events.q_end, &[s.step.events.foot_b]);
            let dw = s.metrics.hip_work;
            assert!(((e1 - e0) - dw).abs() < 1e-7 * e0, "{hip:?} step {}: dE = {}, W = {dw}", s.index, e1 - e0);
        }
    }
}

#[test]
fn table2_walks_100_steps_upright() {
    // The paper (Sec. III-A, Table II) and docs/model.md: walking from z0
    // continues indefinitely and the trunk stays near upright.
    let params = Params::default();
    let w = walk(&params, &SimOptions::default(), &SectionState::default(), 100, &mut NoObserver).unwrap();
    assert!(w.failure.is_none(), "{:?}", w.failure);
    assert_eq!(w.steps.len(), 100);
    for s in &w.steps {
        assert!((s.metrics.phi_min - FRAC_PI_2).abs() < 0.05 && (s.metrics.phi_max - FRAC_PI_2).abs() < 0.05);
        assert!(s.metrics.step_length > 0.1 && s.metrics.step_time > 0.1);
        assert!((0.0..1.0).contains(&s.metrics.ds_fraction));
    }
}

#[test]
fn step_is_translation_invariant() {
    // The model only sees foot-relative positions: a step taken with the
    // stance foot at x = 123.456 gives the same next section state.
    let model = Model::new(&Params::default());
    let z = SectionState::default();
    let opts = tight();
    let mut st = Stats::default();
    let a = step(&model, &opts, &z, None, &mut st, &mut NoObserver).unwrap();
    let b = fmch_model::walk::step_at(&model, &opts, &z, 123.456, None, &mut st, &mut NoObserver).unwrap();
    for (x, y) in a.next.to_array().iter().zip(b.next.to_array()) {
        assert!((x - y).abs() < 1e-9, "{x} vs {y}");
    }
    assert!((a.events.foot_b - b.events.foot_b).abs() < 1e-9);
    assert!((a.events.t_end - b.events.t_end).abs() < 1e-9);
}

/// Captures the leading leg's torque when double support begins.
struct TouchdownTorque {
    model: Model,
    torque: Option<f64>,
}
impl StepObserver for TouchdownTorque {
    fn phase_start(&mut self, phase: Phase, feet: [Option<f64>; 2], _t: f64, q: &Body<f64>) {
        if phase == Phase::DoubleSupport && self.torque.is_none() {
            self.torque = Some(self.model.leg(q, feet[1].unwrap()).tau);
        }
    }
}

#[test]
fn fmch_torque_vanishes_at_touchdown_linear_does_not() {
    // docs/model.md: FMCH's torque is proportional to the leg force, which is
    // zero at touchdown (rest length); the linear spring's is k (psi - psi0)
    // with psi != psi0 there.
    for (hip, zero) in
        [(HipKind::Fmch, true), (HipKind::FmchGeneral, true), (HipKind::Vpp, true), (HipKind::Linear, false)]
    {
        let params = Params { hip, k_hip: 150.0, ..Default::default() };
        let model = Model::new(&params);
        let mut obs = TouchdownTorque { model, torque: None };
        let mut st = Stats::default();
        let _ = step(&model, &SimOptions::default(), &SectionState::default(), None, &mut st, &mut obs);
        let tau = obs.torque.expect("touchdown reached");
        if zero {
            assert!(tau.abs() < 1e-6, "{hip:?}: {tau}");
        } else {
            assert!(tau.abs() > 1.0, "{hip:?}: {tau}");
        }
    }
}

#[test]
fn torque_jump_metrics_are_zero_for_fmch_and_the_spring_law_for_linear() {
    // The metrics `torque_jump_td` / `torque_jump_to` against a hand
    // computation from the event states: for the linear spring the jump is
    // k_hip |psi - psi0| with psi = atan2(y_h, x_h - foot) - phi (eq. 2, the
    // hip angle) at the touchdown (leg B) and takeoff (leg A) states; for
    // FMCH tau = c F (psi - psi0) with F = 0 at both events.
    for hip in [HipKind::Fmch, HipKind::Linear] {
        let params = Params { hip, k_hip: 150.0, psi0: 0.02, ..Default::default() };
        let model = Model::new(&params);
        let mut obs = MetricsObserver::new(model);
        let mut st = Stats::default();
        let s = step(&model, &SimOptions::default(), &SectionState::default(), None, &mut st, &mut obs).unwrap();
        let m = obs.finish(&s);
        let e = &s.events;
        let psi = |q: &Body<f64>, foot: f64| {
            let hip = model.hip(q);
            wrap_angle(hip.y.atan2(hip.x - foot) - q.phi)
        };
        match hip {
            HipKind::Fmch => assert!(m.torque_jump_td < 1e-6 && m.torque_jump_to < 1e-6, "{m:?}"),
            _ => {
                let td = 150.0 * (psi(&e.q_td, e.foot_b) - 0.02).abs();
                let to = 150.0 * (psi(&e.q_to, 0.0) - 0.02).abs();
                assert!(td > 1.0 && to > 1.0, "{td} {to}");
                assert!((m.torque_jump_td - td).abs() < 1e-9 * td, "{} vs {td}", m.torque_jump_td);
                assert!((m.torque_jump_to - to).abs() < 1e-9 * to, "{} vs {to}", m.torque_jump_to);
            }
        }
    }
}

fn failure_of(params: Params, opts: SimOptions, z: SectionState) -> FailureReason {
    let w = walk(&params, &opts, &z, 10, &mut NoObserver).unwrap();
    w.failure.map(|(_, f)| f.reason).expect("the crafted case must fail")
}

#[test]
fn each_failure_reason_is_produced_by_a_crafted_input() {
    let base = Params::default();
    let o = SimOptions::default();
    let z = SectionState::default();
    // A steep VBLA (large mu) with a soft leg puts the touchdown height
    // (l0 |O_y|/|O| ~ 0.999 m for mu = 0.9) above the mid-stance hip height.
    assert_eq!(failure_of(Params { mu: 0.9, k_n: 10.0, ..base }, o, z), FailureReason::SwingFootBelowGround);
    // Launched upwards at mid-stance the stance leg unloads: flight.
    assert_eq!(failure_of(base, o, SectionState { vy: 1.5, ..z }), FailureReason::Flight);
    // A linear hip spring whose rest angle lies beyond the touchdown hip
    // angle pulls the new foot into the ground at touchdown.
    assert_eq!(
        failure_of(Params { hip: HipKind::Linear, k_hip: 500.0, psi0: 0.6, ..base }, o, z),
        FailureReason::LeadingLegLiftoff
    );
    // A hip-height floor just below the mid-stance height.
    let mut high_floor = o;
    high_floor.limits.y_h_min = 0.985;
    assert_eq!(failure_of(base, high_floor, z), FailureReason::Fell);
    // A spinning trunk.
    assert_eq!(failure_of(base, o, SectionState { dphi: 8.0, ..z }), FailureReason::TrunkOutOfRange);
    // Too slow to vault over a far-ahead leading leg (a flat VBLA, mu =
    // 0.02, puts the foot ~0.7 m ahead): the forward speed reaches zero.
    assert_eq!(
        failure_of(Params { mu: 0.02, k_n: 10.0, ..base }, o, SectionState { vx: 0.05, ..z }),
        FailureReason::Stalled
    );
    // A steep VBLA from a nearly extended leg puts the new foot just ahead
    // of the hip: the hip passes over it before the trailing leg takes off.
    assert_eq!(
        failure_of(Params { mu: 0.5, ..base }, o, SectionState { y_h: 0.999, ..z }),
        FailureReason::MidStanceInDoubleSupport
    );
    // A step-time limit shorter than a step.
    let mut short = o;
    short.limits.t_max = 0.05;
    assert_eq!(failure_of(base, short, z), FailureReason::NoMidStance);
    // A non-finite state.
    assert_eq!(failure_of(base, o, SectionState { y_h: f64::NAN, ..z }), FailureReason::InvalidState);
    // An integrator allowed too few steps.
    let mut few = o;
    few.integrator.max_steps = 3;
    assert_eq!(failure_of(base, few, z), FailureReason::IntegratorFailure);
    // Parameters that pass validation but overflow: K = k_N m g / l0 ~ 8e303
    // N/m makes the leg force infinite, and the field NaN. Reported as
    // non_finite, not as a step size too small.
    let w = walk(&Params { k_n: 1e300, ..base }, &o, &z, 1, &mut NoObserver).unwrap();
    let f = w.failure.expect("must fail").1;
    assert_eq!(f.reason, FailureReason::NonFinite);
    assert!(matches!(f.integrator_error, Some(IntegratorError::NonFinite { .. })), "{f:?}");
    // A finite section state whose squares overflow.
    assert_eq!(failure_of(base, o, SectionState { vx: 1e160, ..z }), FailureReason::NonFinite);
    // FailureReason::Grazing comes from the variational Jacobian only (the
    // plain map is defined at a grazing event); its crafted cases are the
    // tests of `fmch_poincare::variational`.
}

#[test]
fn failure_reason_names_are_unique_and_all_is_complete() {
    let mut names: Vec<&str> = FailureReason::ALL.iter().map(|r| r.name()).collect();
    for r in FailureReason::ALL {
        assert_eq!(r.to_string(), r.name());
        // Exhaustive: a new variant must be added here, to ALL and to name().
        match r {
            FailureReason::SwingFootBelowGround
            | FailureReason::Flight
            | FailureReason::LeadingLegLiftoff
            | FailureReason::Fell
            | FailureReason::TrunkOutOfRange
            | FailureReason::Stalled
            | FailureReason::NoMidStance
            | FailureReason::MidStanceInDoubleSupport
            | FailureReason::InvalidState
            | FailureReason::IntegratorFailure
            | FailureReason::NonFinite
            | FailureReason::Grazing => {}
        }
    }
    assert_eq!(FailureReason::ALL.len(), 12);
    assert!(names.contains(&"non_finite") && names.contains(&"grazing"));
    names.sort_unstable();
    names.dedup();
    assert_eq!(names.len(), FailureReason::ALL.len());
}

#[test]
fn invalid_parameters_are_errors_not_failures() {
    let e = walk(
        &Params { mu: 1.5, ..Default::default() },
        &SimOptions::default(),
        &SectionState::default(),
        1,
        &mut NoObserver,
    )
    .unwrap_err();
    assert_eq!(e.field, "mu");
    let mut o = SimOptions::default();
    o.limits.trunk_max = 3.0;
    let e = walk(&Params::default(), &o, &SectionState::default(), 1, &mut NoObserver).unwrap_err();
    assert_eq!(e.field, "limits.trunk_max");
}

#[test]
fn trajectory_samples_are_ordered_and_consistent() {
    let params = Params::default();
    let model = Model::new(&params);
    let mut rec = TrajectoryRecorder::new(model, 0.002);
    let w = walk(&params, &SimOptions::default(), &SectionState::default(), 4, &mut rec).unwrap();
    assert_eq!(w.steps.len(), 4);
    let pts = &rec.points;
    assert!(pts.len() > 400);
    for p in pts.windows(2) {
        assert!(p[1].t >= p[0].t);
    }
    let k = params.leg_stiffness();
    for p in pts {
        let n_contact = p.legs.iter().filter(|l| l.contact).count();
        assert_eq!(n_contact, if p.phase == Phase::DoubleSupport { 2 } else { 1 });
        for l in p.legs.iter().filter(|l| l.contact) {
            assert!((l.force - k * (params.l0 - l.length)).abs() < 1e-6);
        }
    }
}

mod properties {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig { cases: 64, rng_seed: proptest::test_runner::RngSeed::Fixed(7), ..ProptestConfig::default() })]

        /// No panic on any finite input: every walk ends in steps or a named
        /// failure, and invalid values are errors.
        #[test]
        fn any_finite_input_is_steps_or_a_named_failure(
            m in -10.0f64..200.0, mu in -0.5f64..1.5, k_n in -5.0f64..80.0, c in -1.5f64..1.5,
            psi0 in -2.0f64..2.0, hip in 0usize..5, leg in 0usize..2, alpha0 in -1.0f64..4.0,
            y_h in -0.5f64..1.5, vx in -2.0f64..3.0, vy in -2.0f64..2.0, phi in -1.0f64..4.0, dphi in -10.0f64..10.0,
        ) {
            let params = Params {
                m, mu, k_n, c, psi0, alpha0,
                hip: HipKind::ALL[hip],
                leg: [LegKind::Vbla, LegKind::FixedAngle][leg],
                ..Default::default()
            };
            let z = SectionState { y_h, vx, vy, phi, dphi };
            match walk(&params, &SimOptions::default(), &z, 3, &mut NoObserver) {
                Ok(w) => prop_assert!(w.steps.len() == 3 || w.failure.is_some()),
                Err(e) => prop_assert!(params.validate().is_err() && !e.field.is_empty()),
            }
        }

        /// Energy conservation with the hip torque off, from perturbed
        /// section states (conservation law; docs/model.md).
        #[test]
        fn energy_conserved_over_a_step_without_hip_torque(
            dy in -0.01f64..0.005, dvx in -0.2f64..0.2, vy in -0.05f64..0.05, dphi in -0.2f64..0.2,
        ) {
            let params = Params { hip: HipKind::None, ..Default::default() };
            let model = Model::new(&params);
            let z = SectionState { y_h: 0.99 + dy, vx: 1.0 + dvx, vy, dphi, ..Default::default() };
            let mut st = Stats::default();
            if let Ok(s) = step(&model, &tight(), &z, None, &mut st, &mut NoObserver) {
                let e0 = model.energy(&z.to_q(params.r_h, 0.0), &[0.0]);
                let e1 = model.energy(&s.events.q_end, &[s.events.foot_b]);
                prop_assert!(((e1 - e0) / e0).abs() < 1e-10);
            }
        }
    }
}

/// The hip works and peaks of a step do not depend on the integrator's step
/// sizes: DOP853 at rtol 1e-8 (few long steps) against DOPRI5 at 1e-11 (about
/// ten times as many short ones), an independent integration of the same
/// step. The positive work integrates `|p|`, whose kinks at the sign changes
/// of the hip power must not fall inside a quadrature rule (c = 0.5, mu =
/// 0.35: the power changes sign several times per step).
#[test]
fn step_metrics_do_not_depend_on_the_integrator_steps() {
    let params = Params { c: 0.5, mu: 0.35, ..Params::default() };
    let metrics = |method, tol| {
        let mut opts = SimOptions::with_rtol(tol);
        opts.integrator.method = method;
        let w = walk(&params, &opts, &SectionState::default(), 2, &mut NoObserver).unwrap();
        assert!(w.failure.is_none());
        w.steps[1].metrics
    };
    let (a, b) = (metrics(Method::Dop853, 1e-8), metrics(Method::Dopri5, 1e-11));
    let close = |x: f64, y: f64, rel: f64| (x - y).abs() <= rel * y.abs().max(1e-3);
    assert!(
        close(a.hip_work_positive, b.hip_work_positive, 1e-6),
        "{} vs {}",
        a.hip_work_positive,
        b.hip_work_positive
    );
    assert!(
        close(a.hip_work_negative, b.hip_work_negative, 1e-6),
        "{} vs {}",
        a.hip_work_negative,
        b.hip_work_negative
    );
    assert!((a.hip_work - b.hip_work).abs() < 1e-7, "{} vs {}", a.hip_work, b.hip_work);
    // Peaks are located on the dense output (not the largest samples, which
    // were off by up to 1.5e-4): they agree with the independent DOPRI5
    // run to the integration error, 1e-7 at rtol 1e-8 (5.3e-8 seen) and
    // 5e-9 at rtol 1e-10 (7.5e-10 seen).
    for (tol, rel) in [(1e-8, 1e-7), (1e-10, 5e-9)] {
        let a = metrics(Method::Dop853, tol);
        for (name, x, y) in peaks(&a).into_iter().zip(peaks(&b)).map(|((n, x), (_, y))| (n, x, y)) {
            assert!(close(x, y, rel), "rtol {tol:e}: {name} {x} vs {y}");
        }
    }
}

/// The located peaks and the positive and negative works against the
/// brute-force reference (`BruteForce`, sampling every 10 us on a DOPRI5
/// integration at rtol 1e-12): they agree to the integration error of the
/// DOP853 run at rtol 1e-10 (at most 7.5e-10 relative seen), where the
/// largest samples of the earlier metrics were off by up to 1.4e-4. FMCH
/// with several sign changes of the hip power per step, the linear hip
/// spring (torque jumps at the events) and VPP.
#[test]
fn located_peaks_and_works_match_a_brute_force_reference() {
    let cases = [
        Params { c: 0.5, mu: 0.35, ..Params::default() },
        Params { hip: HipKind::Linear, k_hip: 150.0, ..Params::default() },
        Params { hip: HipKind::Vpp, ..Params::default() },
    ];
    for params in cases {
        let model = Model::new(&params);
        let z = SectionState::default();
        let mut reference = BruteForce::new(model);
        let mut opts = SimOptions::with_tolerances(1e-12, 1e-12);
        opts.integrator.method = Method::Dopri5;
        step(&model, &opts, &z, None, &mut Stats::default(), &mut reference).unwrap();
        let (expected, positive, negative) = reference.metrics();
        let mut obs = MetricsObserver::new(model);
        let opts = SimOptions::with_tolerances(1e-10, 1e-10);
        let s = step(&model, &opts, &z, None, &mut Stats::default(), &mut obs).unwrap();
        let m = obs.finish(&s);
        for ((name, x), y) in peaks(&m).into_iter().zip(expected) {
            assert!((x - y).abs() <= 5e-9 * y.abs(), "{:?} {name}: {x} vs {y}", params.hip);
        }
        assert!((m.hip_work_positive - positive).abs() <= 5e-9 * positive, "{} vs {positive}", m.hip_work_positive);
        assert!((m.hip_work_negative - negative).abs() <= 5e-9 * -negative, "{} vs {negative}", m.hip_work_negative);
    }
}

/// The metrics' own error, without the integrator's: walks of 20 steps at
/// `fmch simulate`'s rtol = atol = 1e-8, against the brute-force reference
/// (`BruteForce`) sampled on the very same dense output. Peaks to 1e-9
/// relative (at most 5.3e-11 seen; the trunk range was up to 3.3e-7 off
/// before maxima next to a phase boundary were looked for, e.g. step 14 of
/// the c = 0.5 case), works to 1e-8 J (at most 6.6e-9 J seen on the net
/// work of the c = 0.5 case, whose power changes sign several times a
/// step).
#[test]
fn step_metrics_match_a_brute_force_reference_on_the_same_trajectory() {
    let cases = [
        Params::default(),
        Params { c: 0.5, mu: 0.35, ..Params::default() },
        Params { hip: HipKind::Linear, k_hip: 150.0, ..Params::default() },
        Params { hip: HipKind::Vpp, ..Params::default() },
    ];
    let opts = SimOptions::with_tolerances(1e-8, 1e-8);
    for params in cases {
        let model = Model::new(&params);
        let mut reference = BruteForceWalk::new(model);
        let w = walk(&params, &opts, &SectionState::default(), 20, &mut reference).unwrap();
        reference.end_step();
        assert_eq!(w.steps.len(), 20, "{:?}", w.failure);
        for (r, (expected, positive, negative)) in w.steps.iter().zip(&reference.done) {
            let m = &r.metrics;
            for ((name, x), y) in peaks(m).into_iter().zip(expected) {
                assert!((x - y).abs() <= 1e-9 * y.abs(), "{:?} step {} {name}: {x} vs {y}", params.hip, r.index);
            }
            assert!((m.hip_work_positive - positive).abs() <= 1e-8, "{} vs {positive}", m.hip_work_positive);
            assert!((m.hip_work_negative - negative).abs() <= 1e-8, "{} vs {negative}", m.hip_work_negative);
            assert!((m.hip_work - (positive + negative)).abs() <= 1e-8, "{} vs {}", m.hip_work, positive + negative);
        }
    }
}

/// `walk_pipelined` computes the metrics on a second thread from a record
/// of what the integration observed (the dense output of most integration
/// steps built there too); the walk must be `walk`'s, bit for bit: the
/// steps, every metric, the failure and the integrator's counts.
#[test]
fn the_pipelined_walk_is_the_walk_bit_for_bit() {
    let z = SectionState::default();
    let p = Params::default();
    let mut dopri5 = SimOptions::with_tolerances(1e-8, 1e-8);
    dopri5.integrator.method = Method::Dopri5;
    let cases = [
        // Two full batches of 32 steps and a part of one.
        (p, SimOptions::with_tolerances(1e-8, 1e-8), z, 75),
        (p, SimOptions::default(), z, 40),
        // DOPRI5 has no deferred dense output: every segment built in place.
        (p, dopri5, z, 40),
        // A linear hip spring, with rejected steps.
        (Params { hip: HipKind::Linear, k_hip: 100.0, ..p }, SimOptions::with_tolerances(1e-8, 1e-8), z, 40),
        // Falls at step 8: the steps before it, and the failure.
        (p, SimOptions::with_tolerances(1e-8, 1e-8), SectionState { vx: 1.24, ..z }, 70),
        // Fails in the first step; and a walk of one step.
        (p, SimOptions::default(), SectionState { dphi: 8.0, ..z }, 10),
        (p, SimOptions::default(), z, 1),
    ];
    for (params, opts, z0, n) in cases {
        let serial = walk(&params, &opts, &z0, n, &mut NoObserver).unwrap();
        let piped = walk_pipelined(&params, &opts, &z0, n, &mut NoObserver).unwrap();
        assert_eq!(serial, piped, "{params:?} {opts:?} {z0:?}");
        assert!(!serial.steps.is_empty() || serial.failure.is_some());
    }
    let failed = walk(&p, &SimOptions::default(), &SectionState { vx: 1.24, ..z }, 70, &mut NoObserver).unwrap();
    assert!(failed.failure.is_some_and(|(i, _)| i > 0), "the falling case must fall after some steps");
    // With an observer of its own on the calling thread (the segments are
    // then built there for both).
    let model = Model::new(&p);
    let (mut a, mut b) = (TrajectoryRecorder::new(model, 0.002), TrajectoryRecorder::new(model, 0.002));
    let serial = walk(&p, &SimOptions::default(), &z, 40, &mut a).unwrap();
    let piped = walk_pipelined(&p, &SimOptions::default(), &z, 40, &mut b).unwrap();
    assert_eq!(serial, piped);
    // Debug text: equal for equal bits, NaN (a leg in the air) included.
    assert_eq!(format!("{:?}", a.points), format!("{:?}", b.points));
}

/// `MetricSet::Events` skips the dense output of the integration steps:
/// the walk itself (steps, section states, failures, accepted and rejected
/// integration steps) and the event metrics must be `walk`'s exactly, the
/// dense-output metrics NaN, and the work smaller.
#[test]
fn event_metrics_walk_the_same_steps_for_less_work() {
    let z = SectionState::default();
    let p = Params::default();
    let cases = [
        (p, SimOptions::default(), z, 30),
        (Params { hip: HipKind::Linear, k_hip: 100.0, ..p }, SimOptions::with_tolerances(1e-8, 1e-8), z, 30),
        (p, SimOptions::with_tolerances(1e-8, 1e-8), SectionState { vx: 1.24, ..z }, 70),
    ];
    for (params, opts, z0, n) in cases {
        let all = walk(&params, &opts, &z0, n, &mut NoObserver).unwrap();
        let ev = walk_with(&params, &opts, &z0, n, MetricSet::Events, &mut NoObserver).unwrap();
        assert_eq!(all.failure, ev.failure);
        assert_eq!(all.steps.len(), ev.steps.len());
        assert!(!all.steps.is_empty());
        for (a, e) in all.steps.iter().zip(&ev.steps) {
            assert_eq!((a.index, a.t_start, a.foot_start, a.step), (e.index, e.t_start, e.foot_start, e.step));
            let (ma, me) = (&a.metrics, &e.metrics);
            let events = |m: &StepMetrics| {
                [
                    m.step_length,
                    m.step_time,
                    m.t_touchdown,
                    m.ds_time,
                    m.ds_fraction,
                    m.mean_speed,
                    m.touchdown_angle,
                    m.torque_jump_td,
                    m.torque_jump_to,
                ]
            };
            assert_eq!(events(ma), events(me));
            let nan = me.values().iter().filter(|v| v.is_nan()).count();
            assert_eq!(nan, 11, "{me:?}");
        }
        assert_eq!((all.stats.accepted, all.stats.rejected), (ev.stats.accepted, ev.stats.rejected));
        assert!(ev.stats.rhs_evals < all.stats.rhs_evals);
    }
}
