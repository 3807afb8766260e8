//! How accurate the Table II step is at the tolerances the tool uses, warm
//! (started with the step sizes of a previous step, as walks and basin
//! iterations run it) and cold (the first step size from the field, as
//! `fmch_poincare::StepMap`, Newton and the sweeps' maps run it): the next
//! section state and the three event times against the same step at rtol
//! = atol = 1e-13 (DOP853), with the right-hand-side evaluations and
//! integration steps it took. A change to step-size control is judged by
//! this as well as by its speed (issue 10: event times unchanged to 1e-12
//! s, the section state to the tolerance).
//!
//! ```sh
//! cargo run --release -p fmch-model --example step_accuracy
//! ```

use fmch_model::{Method, Model, NoObserver, Params, SectionState, SimOptions, Stats, step};
fn main() {
    let model = Model::new(&Params::default());
    let z = SectionState::default();
    let mut r = SimOptions::with_tolerances(1e-13, 1e-13);
    r.integrator.method = Method::Dop853;
    let mut st = Stats::default();
    let refs = step(&model, &r, &z, None, &mut st, &mut NoObserver).unwrap();
    for (rtol, atol) in [(1e-8, 1e-8), (1e-8, 1e-10), (1e-10, 1e-10), (1e-6, 1e-6)] {
        let mut o = SimOptions::with_tolerances(rtol, atol);
        o.integrator.method = Method::Dop853;
        let h0 = step(&model, &o, &z, None, &mut st, &mut NoObserver).unwrap().events.h_next;
        for (start, h0) in [("warm", Some(h0)), ("cold", None)] {
            let mut work = Stats::default();
            let s = step(&model, &o, &z, h0, &mut work, &mut NoObserver).unwrap();
            let (a, b) = (s.next.to_array(), refs.next.to_array());
            let ds = a.iter().zip(b.iter()).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
            let e = &s.events;
            let f = &refs.events;
            println!(
                "{rtol:e} {atol:e} {start}: {} evaluations, {} steps; state {ds:.2e}  t_td {:+.2e} t_to {:+.2e} t_end {:+.2e}  [t_td {:.15} t_to {:.15} t_end {:.15}]",
                work.rhs_evals,
                work.accepted,
                e.t_td - f.t_td,
                e.t_to - f.t_to,
                e.t_end - f.t_end,
                e.t_td,
                e.t_to,
                e.t_end
            );
        }
    }
}
