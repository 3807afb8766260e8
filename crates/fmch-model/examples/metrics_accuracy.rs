//! The error of the step metrics' quadrature and peak location alone: walks
//! of `N` steps (default 30) of four models at rtol = atol = 1e-8 (DOP853,
//! `fmch simulate`'s default), and on the very same integration steps a
//! brute-force reference (every quantity sampled every 10 us of the dense
//! output, peaks refined by the parabola through the largest sample and its
//! neighbours, works by the composite 3-point Gauss–Legendre rule on 10 us
//! pieces cut at the power's sign changes by bisection). Both see the same
//! trajectory, so the differences are the metrics' own error, not the
//! integrator's. Prints the largest relative error of each peak and the
//! largest absolute error of each work, and with `--dump` every step's
//! metrics to full precision (for comparing two builds).
//!
//! ```sh
//! cargo run --release -p fmch-model --example metrics_accuracy -- 30
//! ```

use fmch_model::{HipKind, Model, Params, SectionState, SimOptions, StepMetrics, walk};

#[path = "../tests/support/brute_force.rs"]
mod brute_force;
use brute_force::{BruteForceWalk, peaks};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let n: usize = args.iter().find_map(|a| a.parse().ok()).unwrap_or(30);
    let dump = args.iter().any(|a| a == "--dump");
    let cases = [
        ("table2", Params::default()),
        ("c0.5-mu0.35", Params { c: 0.5, mu: 0.35, ..Params::default() }),
        ("linear", Params { hip: HipKind::Linear, k_hip: 150.0, ..Params::default() }),
        ("vpp", Params { hip: HipKind::Vpp, ..Params::default() }),
    ];
    let opts = SimOptions::with_tolerances(1e-8, 1e-8);
    let names = peaks(&StepMetrics::default()).map(|(name, _)| name);
    for (name, params) in cases {
        let mut bf = BruteForceWalk::new(Model::new(&params));
        let w = walk(&params, &opts, &SectionState::default(), n, &mut bf).expect("valid parameters");
        bf.end_step();
        let (mut peak_err, mut work_err, mut net_err) = ([0.0f64; 8], [0.0f64; 2], 0.0f64);
        let mut peak_at = [(0usize, 0.0f64, 0.0f64); 8];
        for (r, (pk, pos, neg)) in w.steps.iter().zip(&bf.done) {
            let m = &r.metrics;
            for (k, ((_, x), y)) in peaks(m).into_iter().zip(pk).enumerate() {
                if y.is_finite() && *y != 0.0 {
                    let e = ((x - y) / y).abs();
                    if e > peak_err[k] {
                        peak_err[k] = e;
                        peak_at[k] = (r.index, x, *y);
                    }
                }
            }
            work_err[0] = work_err[0].max((m.hip_work_positive - pos).abs());
            work_err[1] = work_err[1].max((m.hip_work_negative - neg).abs());
            net_err = net_err.max((m.hip_work - (pos + neg)).abs());
            if dump {
                let v = serde_json_like(m);
                println!("{name} {} {v}", r.index);
            }
        }
        println!("{name}: {} steps", w.steps.len());
        for (k, e) in peak_err.iter().enumerate() {
            let (i, x, y) = peak_at[k];
            println!("  {:<18} max rel err {e:.2e} (step {i}: {x:.15e} vs reference {y:.15e})", names[k]);
        }
        println!(
            "  works: positive max abs err {:.2e} J, negative {:.2e} J, net {:.2e} J",
            work_err[0], work_err[1], net_err
        );
    }
}

/// Every metric to full precision, space separated.
fn serde_json_like(m: &StepMetrics) -> String {
    let v = m.values();
    v.iter().map(|x| format!("{x:.17e}")).collect::<Vec<_>>().join(" ")
}
