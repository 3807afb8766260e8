//! One Poincaré-step evaluation (mid-stance to mid-stance) of the paper's
//! Table II gait at three tolerances, with the right-hand-side count per step.
//!
//! `cargo bench -p fmch-model --bench poincare_step`

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use fmch_model::{Model, NoObserver, Params, SectionState, SimOptions, Stats, step};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let params = Params::default();
    let model = Model::new(&params);
    let z = SectionState::default();
    let mut group = c.benchmark_group("poincare_step_table2");
    for rtol in [1e-6, 1e-8, 1e-10] {
        let opts = SimOptions::with_rtol(rtol);
        let mut stats = Stats::default();
        step(&model, &opts, &z, None, &mut stats, &mut NoObserver).expect("Table II step");
        eprintln!(
            "rtol {rtol:e}: {} rhs evaluations, {} accepted + {} rejected steps, {} event evaluations per step",
            stats.rhs_evals, stats.accepted, stats.rejected, stats.event_evals
        );
        group.bench_with_input(
            BenchmarkId::from_parameter(format!("{rtol:e}")),
            &opts,
            |b, o| {
                b.iter(|| {
                    let mut st = Stats::default();
                    black_box(step(
                        &model,
                        o,
                        black_box(&z),
                        None,
                        &mut st,
                        &mut NoObserver,
                    ))
                    .ok()
                })
            },
        );
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
