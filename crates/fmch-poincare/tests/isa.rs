//! The variational Jacobian and the fixed-point solve give the same bits on
//! the integrator's x86-64-v3 kernels as on its portable ones
//! (`fmch_model::integrator::isa`; `fmch-model`'s `tests/isa.rs` says why
//! they must). Expected values: the portable run itself. Its own test
//! binary, since switching the kernels is process-wide.

use fmch_model::integrator::isa;
use fmch_model::{Params, SectionState, SimOptions};
use fmch_poincare::*;

/// The 42-state variational flow (its trial steps and continuous extension
/// at every event), the plain map, and a Newton solve with multipliers from
/// the paper's initial condition, printed with `{:?}` (shortest round-trip
/// form of every `f64`).
fn results() -> String {
    let params = Params::default();
    let mut map = StepMap::new(&params, &SimOptions::with_rtol(1e-10)).expect("Table II parameters");
    let z = SectionState::default().to_array();
    let kicked = SectionState { dphi: 0.8, vx: 1.1, ..SectionState::default() }.to_array();
    let mut out = String::new();
    for z in [z, kicked] {
        out.push_str(&format!("{:?}\n{:?}\n", map.jacobian_variational(&z), map.eval(&z)));
    }
    let o = FixedPointOptions { tol: 1e-10, ..Default::default() };
    let fp = find_fixed_point(&params, 1.0, &Seed::Paper, &o).expect("valid speed");
    assert_eq!(fp.status, NewtonStatus::Converged);
    out.push_str(&format!("{fp:?}\n"));
    out
}

#[test]
fn jacobians_and_gaits_are_the_same_bits_on_both_kernels() {
    if !isa::available() {
        eprintln!("this processor has no x86-64-v3: only the portable kernels run here, nothing to compare");
        return;
    }
    isa::use_portable(true);
    let portable = results();
    isa::use_portable(false);
    assert!(isa::wide());
    let wide = results();
    assert_eq!(portable, wide);
}
