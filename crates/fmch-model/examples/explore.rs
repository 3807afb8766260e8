use fmch_model::*;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let hip = args.get(1).map(|s| HipKind::parse(s).unwrap()).unwrap_or(HipKind::Fmch);
    let mut p = Params { hip, ..Default::default() };
    for kv in args.iter().skip(2) { let (k,v)=kv.split_once('=').unwrap(); assert!(p.set(k, v.parse().unwrap())); }
    let rt: f64 = std::env::var("RTOL").ok().map(|s| s.parse().unwrap()).unwrap_or(1e-8); let at: f64 = std::env::var("ATOL").ok().map(|s| s.parse().unwrap()).unwrap_or(rt*1e-2); let mut o = SimOptions::default(); o.integrator.rtol = rt; o.integrator.atol = at; let t0 = std::time::Instant::now(); let w = walk(&p, &o, &SectionState::default(), 100, &mut NoObserver).unwrap();
    for s in w.steps.iter().take(5).chain(w.steps.iter().rev().take(2)) {
        println!("{} z={:?} L={:.4} T={:.4} ds={:.3} phi=[{:.4},{:.4}] W={:.3} Fa={:.0} Fb={:.0}", s.index, s.step.next.to_array(), s.metrics.step_length, s.metrics.step_time, s.metrics.ds_fraction, s.metrics.phi_min, s.metrics.phi_max, s.metrics.hip_work, s.metrics.peak_force_a, s.metrics.peak_force_b);
    }
    println!("elapsed per step {:?}", t0.elapsed() / 100);
    println!("steps {} failure {:?} stats {:?}", w.steps.len(), w.failure.map(|(i,f)|(i,f.reason,f.phase,f.t)), w.stats);
}
#[allow(dead_code)]
fn unused() {}
