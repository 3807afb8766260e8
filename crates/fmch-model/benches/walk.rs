//! A walk of 1000 Table II steps at rtol = atol = 1e-8 (DOP853, `fmch
//! simulate`'s defaults) three ways: the bare steps (`step` in a loop with
//! no observer, each started from the previous one's step size, as a walk
//! does), [`walk`] (the step metrics on the same thread) and
//! [`walk_pipelined`] (the metrics on a second thread, as `fmch simulate`
//! runs them). Divide the medians by the bare steps' for issue 10's
//! "simulate per step against the bare step".
//!
//! `cargo bench -p fmch-model --bench walk`

use criterion::{Criterion, criterion_group, criterion_main};
use fmch_model::{Model, NoObserver, Params, SectionState, SimOptions, Stats, step, walk, walk_pipelined};
use std::hint::black_box;

const STEPS: usize = 1000;

fn bench(c: &mut Criterion) {
    let params = Params::default();
    let model = Model::new(&params);
    let opts = SimOptions::with_tolerances(1e-8, 1e-8);
    let z0 = SectionState::default();
    let w = walk(&params, &opts, &z0, STEPS, &mut NoObserver).expect("valid parameters");
    assert!(w.failure.is_none(), "the Table II walk completes");
    eprintln!(
        "{STEPS} steps; {} threads available; the metrics' dense output costs {} of {} rhs evaluations",
        std::thread::available_parallelism().map_or(1, |n| n.get()),
        w.stats.rhs_evals - bare(&model, &opts, &z0).rhs_evals,
        w.stats.rhs_evals
    );
    let mut group = c.benchmark_group("walk_table2_1000_steps");
    group.sample_size(30);
    group.bench_function("bare_steps", |b| b.iter(|| black_box(bare(&model, &opts, black_box(&z0)))));
    group.bench_function("walk", |b| {
        b.iter(|| black_box(walk(&params, &opts, black_box(&z0), STEPS, &mut NoObserver).ok()))
    });
    group.bench_function("walk_pipelined", |b| {
        b.iter(|| black_box(walk_pipelined(&params, &opts, black_box(&z0), STEPS, &mut NoObserver).ok()))
    });
    group.finish();
}

/// The walk's steps without metrics: what `walk` integrates.
fn bare(model: &Model, opts: &SimOptions, z0: &SectionState) -> Stats {
    let (mut z, mut h, mut stats) = (*z0, None, Stats::default());
    for _ in 0..STEPS {
        let s = step(model, opts, &z, h, &mut stats, &mut NoObserver).expect("Table II step");
        (z, h) = (s.next, Some(s.events.h_next));
    }
    stats
}

criterion_group!(benches, bench);
criterion_main!(benches);
