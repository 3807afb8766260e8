//! The integrator's x86-64-v3 kernels give the portable kernels' bits
//! (`fmch_model::integrator::isa`).
//!
//! Expected values: the portable build itself. The two versions of the DOP853
//! trial step and continuous extension are the same Rust code compiled for
//! two instruction sets; Rust neither fuses multiplications and additions
//! into FMAs nor reorders floating-point sums unless asked, so every
//! operation rounds alike and the results must agree bit for bit. The
//! comparison goes through `{:?}`, which prints each `f64` as its shortest
//! round-trip form (distinct bits, distinct text, `-0.0` included).
//!
//! This is its own test binary (one process): switching the kernels is
//! process-wide.

use fmch_model::integrator::isa;
use fmch_model::{
    HipKind, Method, MetricSet, Model, NoObserver, Params, SectionState, SimOptions, TrajectoryRecorder, walk_with,
};

/// Walks whose every step, event time, metric, failure and work count is
/// printed: the Table II gait at the CLI's default tolerances (all metrics,
/// so the continuous extension runs at every step), the same at rtol = atol
/// = 1e-8, a linear hip spring, a trunk kick that makes the walk fail, and
/// DOPRI5 (which has one build only; it must be unaffected); and the
/// trajectory of the Table II walk sampled every millisecond from the
/// continuous extension.
fn walks() -> String {
    let table2 = Params::default();
    let linear = Params { hip: HipKind::Linear, ..Params::default() };
    let z0 = SectionState::default();
    let kicked = SectionState { dphi: 2.5, ..z0 };
    let default = SimOptions::default();
    let loose = SimOptions::with_tolerances(1e-8, 1e-8);
    let mut dopri5 = SimOptions::default();
    dopri5.integrator.method = Method::Dopri5;
    let cases = [
        (&table2, &default, z0, 20, MetricSet::All),
        (&table2, &loose, z0, 20, MetricSet::All),
        (&table2, &default, z0, 20, MetricSet::Events),
        (&linear, &default, z0, 20, MetricSet::All),
        (&table2, &default, kicked, 20, MetricSet::All),
        (&table2, &dopri5, z0, 5, MetricSet::All),
    ];
    let mut out = String::new();
    for (params, opts, z, n, set) in cases {
        let w = walk_with(params, opts, &z, n, set, &mut NoObserver).expect("valid parameters");
        out.push_str(&format!("{w:?}\n"));
    }
    let mut rec = TrajectoryRecorder::new(Model::new(&table2), 1e-3);
    walk_with(&table2, &default, &z0, 5, MetricSet::Events, &mut rec).expect("valid parameters");
    assert!(rec.points.len() > 1000, "{} samples", rec.points.len());
    out.push_str(&format!("{:?}\n", rec.points));
    out
}

#[test]
fn the_wide_kernels_give_the_portable_bits() {
    if !isa::available() {
        eprintln!("this processor has no x86-64-v3: only the portable kernels run here, nothing to compare");
        isa::use_portable(false);
        assert!(!isa::wide() && isa::name() == "portable");
        return;
    }
    isa::use_portable(true);
    assert_eq!(isa::name(), "portable");
    let portable = walks();
    isa::use_portable(false);
    assert_eq!(isa::name(), "x86-64-v3");
    let wide = walks();
    // The walks are not trivial: the kicked one fails, the others walk on.
    assert!(portable.contains("failure: Some") && portable.contains("failure: None"), "{portable}");
    if portable != wide {
        let (a, b) = portable.lines().zip(wide.lines()).find(|(a, b)| a != b).unwrap_or(("", ""));
        let at = a.chars().zip(b.chars()).take_while(|(x, y)| x == y).count();
        panic!(
            "the kernels differ; first difference at character {at}:\nportable {}\nwide     {}",
            &a[at.saturating_sub(80)..(at + 80).min(a.len())],
            &b[at.saturating_sub(80)..(at + 80).min(b.len())]
        );
    }
}
