use fmch_model::*;
fn main() {
    let p = Params::default();
    let m = Model::new(&p);
    let o = SimOptions::with_rtol(1e-8);
    let z = SectionState::default();
    let mut st = Stats::default();
    let h = step(&m, &o, &z, None, &mut st, &mut NoObserver).unwrap().events.h_next;
    let t0 = std::time::Instant::now();
    let n = 200_000;
    let mut acc = 0.0;
    for _ in 0..n {
        acc += step(&m, &o, std::hint::black_box(&z), Some(h), &mut st, &mut NoObserver).unwrap().next.vx;
    }
    println!("{:?} per step {acc}", t0.elapsed() / n);
}
