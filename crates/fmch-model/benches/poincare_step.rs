//! One Poincaré-step evaluation (mid-stance to mid-stance) of the paper's
//! Table II gait at rtol = atol = 1e-6, 1e-8 and 1e-10 and at rtol 1e-8 with
//! atol 1e-10 (the CLI's default absolute tolerance), with the right-hand-side count per step,
//! started from the previous step's step size (warm) and from none (cold),
//! and the vector field alone: one evaluation, 100 in one chain, each at the
//! state the one before moved (`rhs_table2/*_chained`, per 100 evaluations),
//! and 100 in two interleaved chains, each at the state the one two before
//! moved (`rhs_table2/*_chained2`), which is how the stages of a step depend
//! on each other.
//!
//! `cargo bench -p fmch-model --bench poincare_step`

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use fmch_model::{Body, Model, NoObserver, Params, SectionState, SimOptions, Stats, step};
use std::hint::black_box;

/// `(rtol, atol)` of each case and its benchmark id.
const CASES: [(f64, f64, &str); 4] =
    [(1e-6, 1e-6, "1e-6"), (1e-8, 1e-8, "1e-8"), (1e-8, 1e-10, "1e-8_atol1e-10"), (1e-10, 1e-10, "1e-10")];

fn bench(c: &mut Criterion) {
    let params = Params::default();
    let model = Model::new(&params);
    let z = SectionState::default();
    let mut group = c.benchmark_group("poincare_step_table2");
    for (rtol, atol, id) in CASES {
        let opts = SimOptions::with_tolerances(rtol, atol);
        // As in a walk or a Newton iteration, the first trial step size is
        // the one the previous step ended with.
        let mut warm = Stats::default();
        let h0 = step(&model, &opts, &z, None, &mut warm, &mut NoObserver).expect("Table II step").events.h_next;
        let mut stats = Stats::default();
        step(&model, &opts, &z, Some(h0), &mut stats, &mut NoObserver).expect("Table II step");
        eprintln!(
            "rtol {rtol:e}, atol {atol:e}: {} rhs evaluations, {} accepted + {} rejected steps, {} event evaluations per step",
            stats.rhs_evals, stats.accepted, stats.rejected, stats.event_evals
        );
        group.bench_with_input(BenchmarkId::from_parameter(id), &opts, |b, o| {
            b.iter(|| {
                let mut st = Stats::default();
                black_box(step(&model, o, black_box(&z), Some(h0), &mut st, &mut NoObserver)).ok()
            })
        });
    }
    group.finish();

    // The same step with no hint: the first trial step size from the
    // vector field at z alone, as `fmch_poincare::StepMap` evaluates it (a
    // pure function of z, no history).
    let mut cold = c.benchmark_group("poincare_step_table2_cold");
    for (rtol, atol, id) in CASES {
        let opts = SimOptions::with_tolerances(rtol, atol);
        let mut stats = Stats::default();
        step(&model, &opts, &z, None, &mut stats, &mut NoObserver).expect("Table II step");
        eprintln!(
            "cold, rtol {rtol:e}, atol {atol:e}: {} rhs evaluations, {} accepted + {} rejected steps, {} event evaluations per step",
            stats.rhs_evals, stats.accepted, stats.rejected, stats.event_evals
        );
        cold.bench_with_input(BenchmarkId::from_parameter(id), &opts, |b, o| {
            b.iter(|| {
                let mut st = Stats::default();
                black_box(step(&model, o, black_box(&z), None, &mut st, &mut NoObserver)).ok()
            })
        });
    }
    cold.finish();

    // The vector field alone, single and double support.
    let q = SectionState::default().to_q(params.r_h, 0.0);
    let mut g = c.benchmark_group("rhs_table2");
    g.bench_function("single_support", |b| b.iter(|| model.rhs(black_box(&q), &[0.0])));
    g.bench_function("double_support", |b| b.iter(|| model.rhs(black_box(&q), &[-0.1, 0.15])));
    // The same evaluations in one chain: each one's state is formed from
    // the previous one's accelerations (one multiplication and one
    // addition, as `dop853::stage` adds the newest stage), so the median
    // over CHAIN evaluations is the field's latency. That is a tighter
    // dependency than a step's stages have (below).
    for (name, feet) in [("single_support_chained", &[0.0][..]), ("double_support_chained", &[-0.1, 0.15][..])] {
        g.bench_function(name, |b| b.iter(|| chain::<1>(&model, black_box(&q), feet)));
    }
    // A Runge–Kutta stage's positions are `x + h sum a_ij v_j` with the
    // stage velocities `v_j = v + h sum a_jl acc_l`: the accelerations of
    // stage i reach the positions of stage i + 2, not i + 1, and the field
    // reads only the positions. So a step's evaluations form two
    // interleaved chains, and two evaluations can be in flight at once.
    for (name, feet) in [("single_support_chained2", &[0.0][..]), ("double_support_chained2", &[-0.1, 0.15][..])] {
        g.bench_function(name, |b| b.iter(|| chain::<2>(&model, black_box(&q), feet)));
    }
    g.finish();
}

/// Evaluations per iteration of the chained field benchmarks.
const CHAIN: usize = 100;

/// `CHAIN` evaluations of the field in `LAG` interleaved chains: each at `q`
/// moved by `1e-12` times the accelerations of the evaluation `LAG` before
/// it.
fn chain<const LAG: usize>(model: &Model, q: &Body<f64>, feet: &[f64]) -> [Body<f64>; LAG] {
    let mut states = [*q; LAG];
    for _ in 0..CHAIN / LAG {
        for x in states.iter_mut() {
            let f = model.rhs(x, feet);
            x.x = q.x + 1e-12 * f[3];
            x.y = q.y + 1e-12 * f[4];
            x.phi = q.phi + 1e-12 * f[5];
        }
    }
    states
}

criterion_group!(benches, bench);
criterion_main!(benches);
