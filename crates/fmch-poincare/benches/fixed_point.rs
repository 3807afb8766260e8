//! Fixed point with multipliers of the Table II gait: from a warm start (the
//! converged gait at a neighbouring speed) and from a cold start (the
//! paper's initial condition, walked 30 steps first), with the map
//! evaluations per solve; and the two Jacobians of the step map.
//!
//! `cargo bench -p fmch-poincare --bench fixed_point`

use criterion::{Criterion, criterion_group, criterion_main};
use fmch_model::Params;
use fmch_poincare::{FixedPointOptions, NewtonStatus, Seed, StepMap, find_fixed_point};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let params = Params::default();
    let cold = FixedPointOptions { seed_steps: 30, ..Default::default() };
    let warm = FixedPointOptions::default();
    let star = find_fixed_point(&params, 1.0, &Seed::Paper, &cold).unwrap();
    assert_eq!(star.status, NewtonStatus::Converged);
    let w = find_fixed_point(&params, 1.02, &Seed::Neighbour(star.z), &warm).unwrap();
    eprintln!(
        "cold start: {} Newton iterations, {} map evaluations, {} rhs evaluations per solve",
        star.iterations, star.map_evaluations, star.rhs_evaluations
    );
    eprintln!(
        "warm start (1.00 -> 1.02 m/s): {} Newton iterations, {} map evaluations, {} rhs evaluations per solve",
        w.iterations, w.map_evaluations, w.rhs_evaluations
    );
    let mut g = c.benchmark_group("fixed_point_table2");
    g.bench_function("warm_start_neighbour_speed", |b| {
        b.iter(|| find_fixed_point(&params, black_box(1.02), &Seed::Neighbour(star.z), &warm).unwrap())
    });
    g.bench_function("cold_start_paper_ic_30_seed_steps", |b| {
        b.iter(|| find_fixed_point(&params, black_box(1.0), &Seed::Paper, &cold).unwrap())
    });
    g.finish();

    let mut g = c.benchmark_group("jacobian_table2_rtol1e-10");
    let mut map = StepMap::new(&params, &warm.sim).unwrap();
    let z = star.z.to_array();
    g.bench_function("variational", |b| b.iter(|| map.jacobian_variational(black_box(&z)).unwrap()));
    g.bench_function("central_differences", |b| b.iter(|| map.jacobian_fd(black_box(&z), 1e-5).unwrap()));
    g.bench_function("plain_map", |b| b.iter(|| map.eval(black_box(&z)).unwrap()));
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
