//! Integrator work over a spread of parameters and starts: walks of 10
//! steps (each step warm-started from the previous one) and cold single
//! steps, from Table II-like section states across the paper's box.
//! Prints right-hand-side evaluations and accepted/rejected steps, for
//! comparing step-size policies by counts rather than by timings.
//!
//! ```sh
//! cargo run --release -p fmch-model --example eval_census
//! ```

use fmch_model::{NoObserver, Params, SectionState, SimOptions, Stats, step, walk};

fn main() {
    let opts = SimOptions::default();
    let (mut warm, mut cold) = (Stats::default(), Stats::default());
    let (mut warm_steps, mut cold_steps, mut starts) = (0usize, 0usize, 0usize);
    for k_n in [10.0, 20.0, 30.0, 40.0] {
        for c in [0.1, 0.3, 0.5] {
            for mu in [0.2, 0.3, 0.4] {
                let p = Params { k_n, c, mu, ..Default::default() };
                let model = fmch_model::Model::new(&p);
                for y_h in [0.95, 0.97, 0.99] {
                    for vx in [0.7, 1.0, 1.2] {
                        let z = SectionState { y_h, vx, ..Default::default() };
                        starts += 1;
                        let w = walk(&p, &opts, &z, 10, &mut NoObserver).expect("valid parameters");
                        warm.add(&w.stats);
                        warm_steps += w.steps.len();
                        let mut st = Stats::default();
                        if step(&model, &opts, &z, None, &mut st, &mut NoObserver).is_ok() {
                            cold_steps += 1;
                        }
                        cold.add(&st);
                    }
                }
            }
        }
    }
    let show = |name: &str, s: &Stats, n: usize| {
        println!(
            "{name}: {n} completed steps, {} rhs evaluations, {} accepted + {} rejected, {:.1} evaluations per completed step",
            s.rhs_evals,
            s.accepted,
            s.rejected,
            s.rhs_evals as f64 / n.max(1) as f64
        )
    };
    println!("{starts} starts");
    show("walks", &warm, warm_steps);
    show("cold steps", &cold, cold_steps);
}
