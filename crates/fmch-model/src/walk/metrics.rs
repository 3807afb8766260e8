//! Gait descriptors of one step, integrated on the dense output.

use super::{Phase, Step, StepObserver};
use crate::dynamics::{Body, Leg, Model};
use crate::integrator::{Pending, Segment};
use serde::{Deserialize, Serialize};

/// What a biomechanist looks at in one step (mid-stance to mid-stance).
///
/// Leg A is the trailing leg (stance at the starting section), leg B the
/// leading one. Peaks and the trunk range are the maxima and minima of
/// the curves on the integrator's dense output, located (not sampled);
/// works are integrated with the 5-point Gauss–Lobatto rule on the dense
/// output per integration step ([`MetricsObserver`] says how).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct StepMetrics {
    /// Distance between the feet `x_B - x_A`, m.
    pub step_length: f64,
    /// Section to section time, s.
    pub step_time: f64,
    /// Time from the section to touchdown, s.
    pub t_touchdown: f64,
    /// Double support duration, s.
    pub ds_time: f64,
    /// `ds_time / step_time`.
    pub ds_fraction: f64,
    /// CoM displacement over step time, m/s.
    pub mean_speed: f64,
    /// Leg angle of B from the horizontal at touchdown, rad.
    pub touchdown_angle: f64,
    /// Peak spring force of leg A, N.
    pub peak_force_a: f64,
    /// Peak spring force of leg B, N.
    pub peak_force_b: f64,
    /// Peak total vertical GRF, N.
    pub peak_grf_y: f64,
    /// Peak |hip torque| of leg A, N m.
    pub peak_torque_a: f64,
    /// Peak |hip torque| of leg B, N m.
    pub peak_torque_b: f64,
    /// Peak |total hip torque| on the trunk, N m.
    pub peak_torque_total: f64,
    /// Smallest trunk angle, rad.
    pub phi_min: f64,
    /// Largest trunk angle, rad.
    pub phi_max: f64,
    /// Net work of both hip actuators over the step, J.
    pub hip_work: f64,
    /// Positive work of the hips, J.
    pub hip_work_positive: f64,
    /// Negative work of the hips, J (<= 0).
    pub hip_work_negative: f64,
    /// Jump of the total hip torque on the trunk at touchdown, N m: the
    /// torque of the landing leg B just after touchdown (it is zero before,
    /// a swing leg has no hip torque). Zero for FMCH, whose torque is
    /// proportional to the leg force, which is zero at touchdown
    /// (`l = l0`); `k_hip |psi_B - psi0|` for a linear hip spring.
    #[serde(default)]
    pub torque_jump_td: f64,
    /// Jump of the total hip torque at takeoff, N m: the torque of the
    /// leaving leg A just before takeoff (zero after). Zero for FMCH
    /// (takeoff is at zero leg force), not for a linear spring.
    #[serde(default)]
    pub torque_jump_to: f64,
}

impl StepMetrics {
    /// Every metric in the order of the fields (the sweep's metric columns
    /// follow it).
    pub fn values(&self) -> [f64; 20] {
        [
            self.step_length,
            self.step_time,
            self.t_touchdown,
            self.ds_time,
            self.ds_fraction,
            self.mean_speed,
            self.touchdown_angle,
            self.peak_force_a,
            self.peak_force_b,
            self.peak_grf_y,
            self.peak_torque_a,
            self.peak_torque_b,
            self.peak_torque_total,
            self.phi_min,
            self.phi_max,
            self.hip_work,
            self.hip_work_positive,
            self.hip_work_negative,
            self.torque_jump_td,
            self.torque_jump_to,
        ]
    }
}

/// A Gauss–Legendre rule on `[0, 1]`: nodes `(1 ± x) / 2` and weights
/// `w / 2` from the tabulated rule on `[-1, 1]` (Abramowitz & Stegun,
/// table 25.4).
const fn gauss_legendre<const N: usize>(half: [(f64, f64); N]) -> [(f64, f64); N] {
    let mut r = [(0.0, 0.0); N];
    let mut i = 0;
    while i < N {
        r[i] = (0.5 * (1.0 + half[i].0), 0.5 * half[i].1);
        i += 1;
    }
    r
}

/// The 4-point rule, exact for polynomials of degree 7 (the degree of
/// DOP853's dense output).
const GL4: [(f64, f64); 4] = gauss_legendre([
    (-0.8611363115940526, 0.34785484513745385),
    (-0.33998104358485626, 0.6521451548625461),
    (0.33998104358485626, 0.6521451548625461),
    (0.8611363115940526, 0.34785484513745385),
]);

/// The 5-point Gauss–Lobatto rule on `[0, 1]` (nodes `0, (1 ± sqrt(3/7)) / 2,
/// 1/2, 1`, weights `1/20, 49/180, 16/45`; Abramowitz & Stegun 25.4.32),
/// exact for polynomials of degree 7 like [`GL4`], with an error constant
/// 1.25 times GL4's (`7.0e-10 h^9 f^(8)` against `5.6e-10 h^9 f^(8)`). Its
/// end nodes are the ends of the integration step, shared with the
/// neighbouring steps: the works and peaks need 4 new samples per step
/// instead of GL4's 4 nodes and the end. These are its interior nodes and
/// weights.
const LOBATTO5: [(f64, f64); 3] =
    [(0.172_673_164_646_011_43, 49.0 / 180.0), (0.5, 16.0 / 45.0), (0.827_326_835_353_988_6, 49.0 / 180.0)];
/// The weight of each end node of [`LOBATTO5`].
const LOBATTO5_END: f64 = 1.0 / 20.0;
/// Samples of one integration step: its two ends and the interior nodes
/// of [`LOBATTO5`].
const SAMPLES: usize = LOBATTO5.len() + 2;

/// The quantities whose largest value over the step is a peak metric, as
/// indices into [`Sample::v`]: leg forces, vertical GRF, |hip torques|,
/// trunk angle and its negative (for the smallest trunk angle).
const NQ: usize = 8;
const Q_FORCE_A: usize = 0;
const Q_FORCE_B: usize = 1;
const Q_GRF_Y: usize = 2;
const Q_TORQUE_A: usize = 3;
const Q_TORQUE_B: usize = 4;
const Q_TORQUE_TOTAL: usize = 5;
const Q_PHI: usize = 6;
const Q_NEG_PHI: usize = 7;

/// The feet in contact as a list (the first `n` entries) and which leg,
/// A (0) or B (1), each entry is.
fn contact(feet: [Option<f64>; 2]) -> ([f64; 2], usize, [usize; 2]) {
    match feet {
        [Some(a), Some(b)] => ([a, b], 2, [0, 1]),
        [Some(a), None] => ([a, 0.0], 1, [0, 0]),
        [None, Some(b)] => ([b, 0.0], 1, [1, 1]),
        [None, None] => ([0.0; 2], 0, [0, 0]),
    }
}

/// The peak quantities of one state, leg by leg: the legs' forces and
/// torques, and the sums for the vertical GRF and the total torque.
struct Peaks {
    v: [f64; NQ],
    gy: f64,
    tau: f64,
}

impl Peaks {
    #[inline]
    fn new() -> Self {
        Self { v: [f64::NEG_INFINITY; NQ], gy: 0.0, tau: 0.0 }
    }
    /// Leg `which` (0 = A, 1 = B).
    #[inline]
    fn add(&mut self, which: usize, leg: &Leg<f64>) {
        self.gy += leg.grf.y;
        self.tau += leg.tau;
        let (f, t) = if which == 0 { (Q_FORCE_A, Q_TORQUE_A) } else { (Q_FORCE_B, Q_TORQUE_B) };
        self.v[f] = leg.f;
        self.v[t] = leg.tau.abs();
    }
    /// The quantities, with the sums and the trunk angle of `q`.
    #[inline]
    fn finish(mut self, q: &Body<f64>) -> [f64; NQ] {
        self.v[Q_GRF_Y] = self.gy;
        self.v[Q_TORQUE_TOTAL] = self.tau.abs();
        self.v[Q_PHI] = q.phi;
        self.v[Q_NEG_PHI] = -q.phi;
        self.v
    }
}

/// The peak quantities at one time (`-inf` for a leg not in contact).
#[derive(Debug, Clone, Copy)]
struct Sample {
    t: f64,
    v: [f64; NQ],
    /// The stored segment whose interval ends at or after `t` and contains
    /// it (`usize::MAX` for a phase's first sample, at its start).
    seg: usize,
}

/// Where a candidate's maximum may lie.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Edge {
    /// Around the middle sample `m`, in `[a, b]` (a local maximum of the
    /// samples).
    Interior,
    /// In `(a, m)`, `a` being the phase's first sample and its largest of
    /// `a`, `m` (the curve may rise from the phase start before it falls).
    Start,
    /// In `(m, b)`, `b` being the phase's last sample and larger than `m`.
    End,
}

/// A place where quantity `q` may have a maximum the samples miss: three
/// consecutive samples of one phase (time, value) that are a local maximum
/// (the middle no lower than either neighbour) or the first or last three
/// of a phase with the boundary sample above its neighbour ([`Edge`]).
/// `left` and `right` are the segments holding `[a, m]` and `[m, b]`.
#[derive(Debug, Clone, Copy)]
struct Candidate {
    q: usize,
    a: (f64, f64),
    m: (f64, f64),
    b: (f64, f64),
    left: usize,
    right: usize,
    edge: Edge,
    /// The estimate of the maximum ([`Candidate::estimate`]).
    est: f64,
}

impl Candidate {
    /// The vertex value of the parabola through the three samples (the
    /// middle value when they do not bracket a concave vertex).
    fn vertex(&self) -> f64 {
        let ((ta, fa), (tm, fm), (tb, fb)) = (self.a, self.m, self.b);
        let (da, db) = (tm - ta, tb - tm);
        // Divided differences of f at ta, tm, tb.
        let (sa, sb) = ((fm - fa) / da, (fb - fm) / db);
        let c2 = (sb - sa) / (tb - ta);
        if c2.is_nan() || c2 >= 0.0 {
            return fm;
        }
        // f = fm + s (t - tm) + c2 (t - tm)^2 with s the slope at tm.
        let s = sa + c2 * da;
        let peak = fm - 0.25 * s * s / c2;
        if peak.is_finite() { peak.max(fm) } else { fm }
    }

    /// For an edge candidate, the vertex `(time, value)` of the parabola
    /// through the three samples when it is a maximum strictly inside the
    /// edge interval and above the boundary sample.
    fn edge_vertex(&self) -> Option<(f64, f64)> {
        let (lo, hi, boundary) = match self.edge {
            Edge::Interior => return None,
            Edge::Start => (self.a.0, self.m.0, self.a.1),
            Edge::End => (self.m.0, self.b.0, self.b.1),
        };
        let (d, peak) = vertex(self.m, self.a, self.b)?;
        let t = self.m.0 + d;
        (t > lo && t < hi && peak > boundary).then_some((t, peak))
    }

    /// The sample the estimate is a gain over: the middle one, or the
    /// boundary sample of an edge.
    fn base(&self) -> f64 {
        match self.edge {
            Edge::Interior => self.m.1,
            Edge::Start => self.a.1,
            Edge::End => self.b.1,
        }
    }

    /// The estimate of the maximum the candidate may hold, by which the
    /// candidates are located in order (`-inf`: nothing to locate).
    fn estimate(&self) -> f64 {
        match self.edge {
            Edge::Interior => self.vertex(),
            _ => self.edge_vertex().map_or(f64::NEG_INFINITY, |(_, peak)| peak),
        }
    }
}

/// Accumulates [`StepMetrics`] from the integration segments.
///
/// Works: the hip power `p` is integrated over each integration step with
/// the 5-point Gauss–Lobatto rule (`LOBATTO5`, exact for degree 7) on the
/// dense output, and so is `|p|` where `p` keeps its sign at the rule's
/// nodes (the step's ends among them). Where it does not, the step is cut
/// at the sign changes and each one-signed part gets its own 4-point
/// Gauss–Legendre rule (`MetricsObserver::abs_work`), so the kink of `|p|`
/// never sits inside a rule. The step sizes do not matter: DOP853 at rtol
/// 1e-8 and DOPRI5 at 1e-11, with ten times as many steps, agree to 1e-7
/// (test `step_metrics_do_not_depend_on_the_integrator_steps`). On the same
/// dense output as a brute-force reference (10 us pieces) the works agree
/// to 5e-9 J (`examples/metrics_accuracy`).
///
/// Peaks: the quantities are sampled at those nodes; every local maximum
/// of the samples inside a phase that may hold the step's largest value is
/// then located on the dense output (`locate_max`), so a peak is the
/// curve's maximum to about 1e-10 of its value, not the largest sample
/// (which was up to 1.5e-4 low with samples every 1.25 ms). Every local
/// maximum is a candidate, so both humps of a two-humped curve (the
/// vertical GRF in walking) are looked at. Values at phase boundaries
/// (where the torques of a linear hip spring jump) are exact samples, and
/// a maximum between a phase's boundary sample and its neighbour (the trunk
/// angle turning just after touchdown) is found from the parabola through
/// the first or last three samples (`Edge`); without this the trunk
/// range was up to 3e-7 rad off. Against the brute-force reference on the
/// same dense output every peak agrees to 1e-10 relative.
///
/// Cost per step of the Table II gait at rtol 1e-8 (10 integration steps):
/// 43 samples (4 per integration step and one per phase start; GL4 with
/// the step's end took 53), a few evaluations per located peak and 4 for
/// each sign change of the power (about 3).
#[derive(Debug, Clone)]
pub struct MetricsObserver {
    model: Model,
    m: StepMetrics,
    /// Largest sample (or located peak) of each quantity so far.
    best: [f64; NQ],
    /// Hip power at the end of the last segment (or the phase start), W.
    last_power: Option<f64>,
    /// The step's samples in time order.
    samples: Vec<Sample>,
    /// Index in `samples` of each phase's first sample.
    phase_starts: Vec<usize>,
    /// The step's segments with the feet in contact, in time order.
    segs: Vec<(Segment<6>, [Option<f64>; 2])>,
    /// Candidate maxima, located at [`MetricsObserver::finish`].
    cands: Vec<Candidate>,
    /// Which metrics it computes.
    set: MetricSet,
}

/// Which [`StepMetrics`] a walk computes ([`super::walk_with`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MetricSet {
    /// All of them.
    #[default]
    All,
    /// Those that follow from a step's events alone: step length and time,
    /// touchdown time, double support time and fraction, mean speed,
    /// touchdown angle and the two torque jumps. The peaks, the trunk range
    /// and the works, which need the dense output of every integration
    /// step, are NaN. A walk costs about half as much (a survival sweep's).
    Events,
}

impl MetricsObserver {
    /// A fresh accumulator of every metric.
    pub fn new(model: Model) -> Self {
        Self::with_set(model, MetricSet::All)
    }

    /// A fresh accumulator of the metrics of `set` (with
    /// [`MetricSet::Events`] it observes no integration step).
    pub fn with_set(model: Model, set: MetricSet) -> Self {
        Self {
            set,
            model,
            m: StepMetrics::default(),
            best: [f64::NEG_INFINITY; NQ],
            last_power: None,
            samples: Vec::with_capacity(64),
            phase_starts: Vec::with_capacity(4),
            segs: Vec::with_capacity(16),
            cands: Vec::with_capacity(32),
        }
    }

    /// Forgets the step (keeping the buffers) for the next one.
    fn reset(&mut self) {
        self.m = StepMetrics::default();
        self.best = [f64::NEG_INFINITY; NQ];
        self.last_power = None;
        self.samples.clear();
        self.phase_starts.clear();
        self.segs.clear();
        self.cands.clear();
    }

    /// The peak quantities and the total hip power at `q`, W.
    #[inline]
    fn values(&self, feet: [Option<f64>; 2], q: &Body<f64>) -> ([f64; NQ], f64) {
        let (contact, n, which) = contact(feet);
        let (mut peaks, mut power) = (Peaks::new(), 0.0);
        self.model.legs_with_power(q, &contact[..n], |k, leg, p| {
            peaks.add(which[k], leg);
            power += p;
        });
        (peaks.finish(q), power)
    }

    /// The peak quantities at `q` ([`MetricsObserver::values`] without the
    /// power, for locating a peak).
    fn peak_values(&self, feet: [Option<f64>; 2], q: &Body<f64>) -> [f64; NQ] {
        let (contact, n, which) = contact(feet);
        let mut peaks = Peaks::new();
        self.model.legs_each(q, &contact[..n], |k, leg| peaks.add(which[k], leg));
        peaks.finish(q)
    }

    /// The total hip power at `q`, W.
    fn power(&self, feet: [Option<f64>; 2], q: &Body<f64>) -> f64 {
        let (contact, n, _) = contact(feet);
        let mut total = 0.0;
        self.model.legs_with_power(q, &contact[..n], |_, _, p| total += p);
        total
    }

    /// Samples the peak quantities at `t` (on segment `seg`, `usize::MAX`
    /// at a phase start); returns the hip power there.
    #[inline]
    fn sample(&mut self, feet: [Option<f64>; 2], t: f64, q: &Body<f64>, seg: usize) -> f64 {
        let (v, power) = self.values(feet, q);
        self.samples.push(Sample { t, v, seg });
        power
    }

    /// The largest sample of each quantity and the candidate maxima
    /// ([`Candidate`]) of each phase's samples.
    fn scan(&mut self) {
        let n = self.samples.len();
        for s in &self.samples {
            for (b, x) in self.best.iter_mut().zip(s.v) {
                *b = b.max(x);
            }
        }
        for (i, &lo) in self.phase_starts.iter().enumerate() {
            let hi = self.phase_starts.get(i + 1).copied().unwrap_or(n);
            let phase = &self.samples[lo..hi];
            if phase.len() < 3 {
                continue;
            }
            let cand = |q: usize, w: &[Sample], edge: Edge| {
                let mut c = Candidate {
                    q,
                    a: (w[0].t, w[0].v[q]),
                    m: (w[1].t, w[1].v[q]),
                    b: (w[2].t, w[2].v[q]),
                    left: w[1].seg,
                    right: w[2].seg,
                    edge,
                    est: 0.0,
                };
                c.est = c.estimate();
                c
            };
            // Only candidates that may beat the largest sample are kept (the
            // test of `locate_peaks`, against the samples alone).
            let best = self.best;
            let worth = |c: &Candidate| {
                let base = c.base();
                c.est.is_finite() && c.est + (c.est - base) >= best[c.q]
            };
            for q in 0..NQ {
                // A leg not in contact is `-inf` over the whole phase.
                if phase[0].v[q] == f64::NEG_INFINITY {
                    continue;
                }
                let (mut fa, mut fm) = (phase[0].v[q], phase[1].v[q]);
                if fa > fm {
                    let c = cand(q, &phase[..3], Edge::Start);
                    if worth(&c) {
                        self.cands.push(c);
                    }
                }
                for j in 2..phase.len() {
                    let fb = phase[j].v[q];
                    if fm >= fa && fm >= fb && (fm > fa || fm > fb) {
                        let c = cand(q, &phase[j - 2..=j], Edge::Interior);
                        if worth(&c) {
                            self.cands.push(c);
                        }
                    }
                    (fa, fm) = (fm, fb);
                }
                if fm > fa {
                    let c = cand(q, &phase[phase.len() - 3..], Edge::End);
                    if worth(&c) {
                        self.cands.push(c);
                    }
                }
            }
        }
    }

    /// `int |p| dt` over a segment where the power `p`, sampled at `ts`
    /// (the segment's ends and the rule's interior nodes), changes sign between
    /// samples; `net` is the rule's `int p dt` over the whole segment. The
    /// segment is cut at the sign changes, each one-signed part but the last
    /// gets its own rule on the dense output, and the last part is `net`
    /// less the others (`p` is smooth across a cut: only `|p|` has a kink),
    /// so the kink of `|p|` never sits inside a rule. The cuts are the roots
    /// of the polynomial through the samples (degree `SAMPLES - 1`; Illinois
    /// method), which costs no evaluations of the model: a cut off by
    /// `delta` changes the integral by about `|p'| delta^2`.
    fn abs_work(
        &self,
        feet: [Option<f64>; 2],
        seg: &Segment<6>,
        ts: &[f64; SAMPLES],
        ps: &[f64; SAMPLES],
        net: f64,
    ) -> f64 {
        let (t0, dt) = (ts[0], ts[SAMPLES - 1] - ts[0]);
        let poly = Newton::new(&ts.map(|t| (t - t0) / dt), ps);
        let p_at = |t: f64| self.power(feet, &seg.eval(t).into());
        let integral =
            |a: f64, b: f64| GL4.iter().map(|(node, weight)| weight * p_at(a + node * (b - a))).sum::<f64>() * (b - a);
        let (mut from, mut total, mut signed) = (t0, 0.0, 0.0);
        for k in 0..SAMPLES - 1 {
            let (fa, fb) = (ps[k], ps[k + 1]);
            // A sign change (NaN and zero ends are not brackets).
            if fa * fb >= 0.0 || (fa * fb).is_nan() {
                continue;
            }
            let (sa, sb) = (poly.s[k], poly.s[k + 1]);
            let (_, root) = crate::integrator::illinois(|x| poly.eval(x), (sa, fa), (sb, fb), fa, 1e-14);
            let r = t0 + root * dt;
            let i = integral(from, r);
            total += i.abs();
            signed += i;
            from = r;
        }
        total + (net - signed).abs()
    }

    /// Quantity `q` at time `t` on stored segment `k` (only the legs it
    /// needs).
    fn value_at(&self, q: usize, k: usize, t: f64) -> f64 {
        let (seg, feet) = &self.segs[k];
        let y: Body<f64> = seg.eval(t).into();
        let feet = match q {
            Q_PHI => return y.phi,
            Q_NEG_PHI => return -y.phi,
            // The spring force alone needs neither the hip angle nor the
            // torque: `K (l0 - l)` as in `Model::leg`.
            Q_FORCE_A | Q_FORCE_B => {
                let Some(foot) = feet[q - Q_FORCE_A] else { return f64::NEG_INFINITY };
                let hip = self.model.hip(&y);
                let (dx, dy) = (hip.x - foot, hip.y);
                return (self.model.l0 - (dx * dx + dy * dy).sqrt()) * self.model.k;
            }
            Q_TORQUE_A => [feet[0], None],
            Q_TORQUE_B => [None, feet[1]],
            _ => *feet,
        };
        self.peak_values(feet, &y)[q]
    }

    /// Locates the candidate maxima that may beat the largest sample: in
    /// order of their estimate, each whose estimate (with its gain over the
    /// middle or boundary sample as margin) reaches the best value so far.
    /// An edge candidate is first evaluated at its parabola's vertex; when
    /// that is above both samples of the edge interval, the maximum is
    /// located in between.
    fn locate_peaks(&mut self) {
        let mut cands = std::mem::take(&mut self.cands);
        cands.sort_unstable_by(|x, y| y.est.total_cmp(&x.est));
        for c in &cands {
            let gain = c.est - c.base();
            if !c.est.is_finite() || c.est + gain < self.best[c.q] {
                continue;
            }
            let f = |t: f64| self.value_at(c.q, if t <= c.m.0 { c.left } else { c.right }, t);
            let peak = match c.edge {
                Edge::Interior => locate_max(f, c.a, c.m, c.b, PEAK_REL),
                Edge::Start | Edge::End => {
                    let Some((t, _)) = c.edge_vertex() else { continue };
                    let u = (t, f(t));
                    let (lo, hi) = if c.edge == Edge::Start { (c.a, c.m) } else { (c.m, c.b) };
                    if u.1 >= lo.1 && u.1 >= hi.1 { locate_max(f, lo, u, hi, PEAK_REL) } else { u.1 }
                }
            };
            self.best[c.q] = self.best[c.q].max(peak);
        }
        cands.clear();
        self.cands = cands;
    }

    /// The metrics of a completed step.
    pub fn finish(mut self, step: &Step) -> StepMetrics {
        self.take(step)
    }

    /// [`MetricsObserver::finish`], leaving the observer ready for the
    /// next step (its buffers kept).
    pub fn take(&mut self, step: &Step) -> StepMetrics {
        let e = &step.events;
        if self.set == MetricSet::All {
            self.scan();
            self.locate_peaks();
            let b = &self.best;
            let m = &mut self.m;
            m.peak_force_a = b[Q_FORCE_A].max(0.0);
            m.peak_force_b = b[Q_FORCE_B].max(0.0);
            m.peak_grf_y = b[Q_GRF_Y].max(0.0);
            m.peak_torque_a = b[Q_TORQUE_A].max(0.0);
            m.peak_torque_b = b[Q_TORQUE_B].max(0.0);
            m.peak_torque_total = b[Q_TORQUE_TOTAL].max(0.0);
            m.phi_min = -b[Q_NEG_PHI];
            m.phi_max = b[Q_PHI];
        } else {
            let m = &mut self.m;
            for v in [
                &mut m.peak_force_a,
                &mut m.peak_force_b,
                &mut m.peak_grf_y,
                &mut m.peak_torque_a,
                &mut m.peak_torque_b,
                &mut m.peak_torque_total,
                &mut m.phi_min,
                &mut m.phi_max,
                &mut m.hip_work,
                &mut m.hip_work_positive,
                &mut m.hip_work_negative,
            ] {
                *v = f64::NAN;
            }
        }
        let m = &mut self.m;
        m.step_length = e.foot_b;
        m.step_time = e.t_end;
        m.t_touchdown = e.t_td;
        m.ds_time = e.t_to - e.t_td;
        m.ds_fraction = m.ds_time / e.t_end;
        let x0 = step.start.to_q(self.model.r_h, 0.0).x;
        m.mean_speed = (e.q_end.x - x0) / e.t_end;
        let hip = self.model.hip(&e.q_td);
        m.touchdown_angle = hip.y.atan2(e.foot_b - hip.x);
        // Step frame: foot A at x = 0, foot B at `foot_b`.
        m.torque_jump_td = self.model.leg(&e.q_td, e.foot_b).tau.abs();
        m.torque_jump_to = self.model.leg(&e.q_to, 0.0).tau.abs();
        let out = self.m;
        self.reset();
        out
    }
}

/// Relative accuracy to which [`locate_max`] locates a peak's value.
const PEAK_REL: f64 = 1e-10;

/// A polynomial through `N` points in Newton's form.
struct Newton<const N: usize> {
    s: [f64; N],
    c: [f64; N],
}

impl<const N: usize> Newton<N> {
    /// The polynomial through `(s[i], p[i])` (divided differences).
    fn new(s: &[f64; N], p: &[f64; N]) -> Self {
        let mut c = *p;
        for j in 1..N {
            for i in (j..N).rev() {
                c[i] = (c[i] - c[i - 1]) / (s[i] - s[i - j]);
            }
        }
        Self { s: *s, c }
    }
    /// Its value at `x` (Horner).
    fn eval(&self, x: f64) -> f64 {
        let mut r = self.c[N - 1];
        for i in (0..N - 1).rev() {
            r = r * (x - self.s[i]) + self.c[i];
        }
        r
    }
}

/// The vertex of the parabola through `x`, `w`, `v` (time, value), as the
/// step from `x` and the vertex value, when it is a maximum.
fn vertex((tx, fx): (f64, f64), (tw, fw): (f64, f64), (tv, fv): (f64, f64)) -> Option<(f64, f64)> {
    let (dw, dv) = (tw - tx, tv - tx);
    // f = fx + s d + c d^2 through the two other points.
    let (qw, qv) = ((fw - fx) / dw, (fv - fx) / dv);
    let c = (qw - qv) / (dw - dv);
    let s = qw - c * dw;
    let d = -0.5 * s / c;
    let peak = fx + 0.5 * s * d;
    (c < 0.0 && d.is_finite() && peak.is_finite()).then_some((d, peak))
}

/// The largest value of `f` on `[a, b]` near its sample `m` (time, value),
/// with `f(m)` no lower than `f(a)`, `f(b)`: successive parabolic
/// interpolation through the three best points so far, kept inside the
/// shrinking bracket and falling back to a golden-section step where the
/// parabola is not concave or its vertex leaves the bracket (the
/// safeguards of Brent's `localmin`, R. P. Brent, *Algorithms for
/// Minimization without Derivatives*, 1973, ch. 5). Stops when two
/// successive parabolas predict the same largest value, and it lies
/// within `rel |f|` of the best value evaluated, which is returned (a value
/// of `f`, not an extrapolation).
fn locate_max(mut f: impl FnMut(f64) -> f64, a: (f64, f64), m: (f64, f64), b: (f64, f64), rel: f64) -> f64 {
    const GOLDEN: f64 = 0.381_966_011_250_105_1; // (3 - sqrt 5) / 2
    let (mut lo, mut hi) = (a.0, b.0);
    // Brent's `x` (best), `w` (second best) and `v` (the previous `w`).
    let mut x = m;
    let (mut w, mut v) = if a.1 >= b.1 { (a, b) } else { (b, a) };
    let mut last_peak = f64::NAN;
    for _ in 0..60 {
        let tol = 4.0 * f64::EPSILON * x.0.abs().max(hi - lo);
        if hi - lo <= tol {
            break;
        }
        let u = match vertex(x, w, v) {
            Some((d, peak)) if x.0 + d > lo && x.0 + d < hi => {
                let eps = rel * x.1.abs();
                if peak - x.1 <= eps && (peak - last_peak).abs() <= eps {
                    break;
                }
                last_peak = peak;
                x.0 + d
            }
            _ => {
                last_peak = f64::NAN;
                if hi - x.0 > x.0 - lo { x.0 + GOLDEN * (hi - x.0) } else { x.0 - GOLDEN * (x.0 - lo) }
            }
        };
        if u == x.0 {
            break;
        }
        let fu = (u, f(u));
        if fu.1 >= x.1 {
            if u >= x.0 {
                lo = x.0;
            } else {
                hi = x.0;
            }
            (v, w, x) = (w, x, fu);
        } else {
            if u < x.0 {
                lo = u;
            } else {
                hi = u;
            }
            if fu.1 >= w.1 || w.0 == x.0 {
                (v, w) = (w, fu);
            } else {
                v = fu;
            }
        }
    }
    x.1
}

impl StepObserver for MetricsObserver {
    fn observes(&self) -> bool {
        self.set == MetricSet::All
    }
    fn phase_start(&mut self, _phase: Phase, feet: [Option<f64>; 2], t: f64, q: &Body<f64>) {
        if self.set != MetricSet::All {
            return;
        }
        self.phase_starts.push(self.samples.len());
        self.last_power = Some(self.sample(feet, t, q, usize::MAX));
    }
    fn segment(&mut self, _phase: Phase, feet: [Option<f64>; 2], seg: &Segment<6>) {
        let dt = seg.t_end - seg.t0;
        if self.set != MetricSet::All || dt.is_nan() || dt <= 0.0 {
            return;
        }
        let k = self.segs.len();
        self.segs.push((*seg, feet));
        let p0 = match self.last_power {
            Some(p) => p,
            None => self.power(feet, &seg.eval(seg.t0).into()),
        };
        let (mut ts, mut ps) = ([seg.t0; SAMPLES], [p0; SAMPLES]);
        let mut w = LOBATTO5_END * p0;
        for (i, (node, weight)) in LOBATTO5.iter().enumerate() {
            let t = seg.t0 + node * dt;
            let p = self.sample(feet, t, &seg.eval(t).into(), k);
            (ts[i + 1], ps[i + 1]) = (t, p);
            w += weight * p;
        }
        ts[SAMPLES - 1] = seg.t_end;
        ps[SAMPLES - 1] = self.sample(feet, seg.t_end, &seg.eval(seg.t_end).into(), k);
        w += LOBATTO5_END * ps[SAMPLES - 1];
        let one_signed = ps.iter().all(|&p| p >= 0.0) || ps.iter().all(|&p| p <= 0.0);
        let w_abs = if one_signed { w.abs() * dt } else { self.abs_work(feet, seg, &ts, &ps, w * dt) };
        self.m.hip_work += w * dt;
        self.m.hip_work_positive += 0.5 * (w_abs + w * dt);
        self.m.hip_work_negative += 0.5 * (w * dt - w_abs);
        self.last_power = Some(ps[SAMPLES - 1]);
    }
}

/// A step observer that forwards to two observers.
pub struct Both<'a, A, B>(pub &'a mut A, pub &'a mut B);
impl<A: StepObserver, B: StepObserver> StepObserver for Both<'_, A, B> {
    fn phase_start(&mut self, phase: Phase, feet: [Option<f64>; 2], t: f64, q: &Body<f64>) {
        self.0.phase_start(phase, feet, t, q);
        self.1.phase_start(phase, feet, t, q);
    }
    fn segment(&mut self, phase: Phase, feet: [Option<f64>; 2], seg: &Segment<6>) {
        self.0.segment(phase, feet, seg);
        self.1.segment(phase, feet, seg);
    }
    fn observes(&self) -> bool {
        self.0.observes() || self.1.observes()
    }
    /// Both defer, or the one that does not also does not observe.
    fn defers(&self) -> bool {
        (self.0.defers() || !self.0.observes()) && (self.1.defers() || !self.1.observes())
    }
    fn pending(&mut self, phase: Phase, feet: [Option<f64>; 2], step: &Pending<6>) {
        if self.0.observes() {
            self.0.pending(phase, feet, step);
        }
        if self.1.observes() {
            self.1.pending(phase, feet, step);
        }
    }
}
