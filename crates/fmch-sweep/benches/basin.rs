//! Basin cells per second for the Table II gait (FMCH, 1 m/s): a 100 x 100
//! grid over phi x phi' (+-0.3 rad, +-3 rad/s around the gait), 50 steps
//! per cell, on 1 and on 2 threads; and the same map with `refine = 2` from
//! a 25 x 25 base (the same finest resolution as a uniform 100 x 100 grid).
//!
//! `cargo bench -p fmch-sweep --bench basin`

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use fmch_model::{Model, Params};
use fmch_poincare::basin::SettleOptions;
use fmch_poincare::{FixedPointOptions, Seed, find_fixed_point};
use fmch_sweep::analysis::walk_sim;
use fmch_sweep::basin::{BasinMap, BasinSpec, GaitChoice, GridAxis, run_map};

fn spec(num: usize, refine: u32) -> BasinSpec {
    // Base cell centres chosen so that the finest cells coincide: from -0.3
    // (+- half a base cell) to 0.3 in phi, -3 to 3 in phi'.
    let axis = |coord, half: f64| {
        let w_fine = 2.0 * half / 100.0;
        let w = w_fine * f64::from(1u32 << refine);
        GridAxis { coord, from: -half + 0.5 * w, to: half - 0.5 * w, num }
    };
    BasinSpec {
        gait: GaitChoice::Best,
        map: BasinMap::Grid { x: axis(3, 0.3), y: axis(4, 3.0), refine, entropy_box: 5 },
        settle: SettleOptions { steps: 50, tol: 1e-6 },
    }
}

fn bench(c: &mut Criterion) {
    let params = Params::default();
    let opts = FixedPointOptions::default();
    let gait = find_fixed_point(&params, 1.0, &Seed::Paper, &opts).expect("Table II gait").z;
    let model = Model::new(&params);
    let sim = walk_sim(&opts);
    let mut g = c.benchmark_group("basin_table2_100x100_50_steps");
    g.sample_size(10);
    g.throughput(Throughput::Elements(10_000));
    for threads in [1usize, 2] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("pool");
        let uniform = spec(100, 0);
        g.bench_function(format!("uniform_threads_{threads}"), |b| {
            b.iter(|| pool.install(|| run_map(&model, &sim, &gait, &uniform).cells.len()))
        });
        let refined = spec(25, 2);
        g.bench_function(format!("refine2_from_25x25_threads_{threads}"), |b| {
            b.iter(|| pool.install(|| run_map(&model, &sim, &gait, &refined).evaluated))
        });
    }
    g.finish();
    let r = run_map(&model, &sim, &gait, &spec(25, 2));
    eprintln!(
        "refine = 2 from 25 x 25: {} trajectories for {} leaves (uniform 100 x 100: 10000)",
        r.evaluated,
        r.cells.len()
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
