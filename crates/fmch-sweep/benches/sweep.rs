//! Points per second of the `fixed-points` analysis on the paper's box
//! (Table II ranges: psi0 in {0, 0.05}, k_n in [10, 40], mu in [0.2, 0.4],
//! c in [0.1, 0.5], speed in [0.5, 1.3]; 4000 grid points), on 1 and on 2
//! threads, Parquet output included.
//!
//! `cargo bench -p fmch-sweep --bench sweep`

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use fmch_sweep::{NoProgress, RunOptions, Spec, run};

const SPEC: &str = r#"
name = "bench-paper-box"
analysis = "fixed-points"
hips = ["fmch"]

[[axis]]
name = "psi0"
values = [0.0, 0.05]

[[axis]]
name = "k_n"
linspace = { start = 10, stop = 40, num = 10 }

[[axis]]
name = "mu"
linspace = { start = 0.2, stop = 0.4, num = 5 }

[[axis]]
name = "c"
linspace = { start = 0.1, stop = 0.5, num = 4 }

[[axis]]
name = "speed"
linspace = { start = 0.5, stop = 1.3, num = 10 }
"#;

fn bench(c: &mut Criterion) {
    let spec = Spec::parse("bench-paper-box.toml", SPEC).expect("bench spec");
    let out = std::env::temp_dir().join(format!("fmch-sweep-bench-{}", std::process::id()));
    let n = 4000u64;
    let mut g = c.benchmark_group("sweep_fixed_points_paper_box_4000");
    g.sample_size(10);
    g.throughput(Throughput::Elements(n));
    for threads in [1usize, 2] {
        g.bench_function(format!("threads_{threads}"), |b| {
            b.iter(|| {
                let opts = RunOptions { out: out.clone(), threads: Some(threads), fresh: true, ..Default::default() };
                let s = run(&spec, &opts, &NoProgress).expect("sweep");
                assert_eq!(s.counts.points, n);
            })
        });
    }
    g.finish();
    let _ = std::fs::remove_dir_all(&out);
}

criterion_group!(benches, bench);
criterion_main!(benches);
