//! Gait descriptors of one step, integrated on the dense output.

use super::{Phase, Step, StepObserver};
use crate::dynamics::{Model, idx};
use crate::integrator::Segment;
use serde::{Deserialize, Serialize};

/// What a biomechanist looks at in one step (mid-stance to mid-stance).
///
/// Leg A is the trailing leg (stance at the starting section), leg B the
/// leading one. Peaks and ranges are taken over the accepted integration
/// points and three Gauss–Legendre points inside each step; works are
/// integrated with the 3-point Gauss–Legendre rule on the dense output
/// (exact for the quintic pieces of the interpolant's error order).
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

/// Gauss–Legendre 3-point nodes on [0, 1] and weights.
const GL3: [(f64, f64); 3] =
    [(0.112_701_665_379_258_31, 5.0 / 18.0), (0.5, 8.0 / 18.0), (0.887_298_334_620_741_7, 5.0 / 18.0)];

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

/// Accumulates [`StepMetrics`] from the integration segments.
#[derive(Debug, Clone)]
pub struct MetricsObserver {
    model: Model,
    m: StepMetrics,
    /// Hip power at the end of the last piece (or the phase start), W.
    last_power: Option<f64>,
}

/// Longest stretch, s, one 3-point Gauss–Legendre rule of the works (and
/// the peak sampling) covers: a longer integration step is cut into equal
/// pieces. The quadrature's accuracy then does not depend on the
/// integrator's step size (DOP853's steps are about four times DOPRI5's).
pub const METRICS_PIECE: f64 = 0.005;

impl MetricsObserver {
    /// A fresh accumulator.
    pub fn new(model: Model) -> Self {
        Self {
            model,
            m: StepMetrics { phi_min: f64::INFINITY, phi_max: f64::NEG_INFINITY, ..Default::default() },
            last_power: None,
        }
    }
    fn sample(&mut self, feet: [Option<f64>; 2], q: &[f64; 6]) -> f64 {
        let m = &mut self.m;
        m.phi_min = m.phi_min.min(q[idx::PHI]);
        m.phi_max = m.phi_max.max(q[idx::PHI]);
        let (mut gy, mut tau, mut power) = (0.0, 0.0, 0.0);
        let (contact, n, which) = contact(feet);
        self.model.legs_with_power(q, &contact[..n], |k, leg, p| {
            gy += leg.grf_y;
            tau += leg.tau;
            power += p;
            let (pf, pt) = if which[k] == 0 {
                (&mut m.peak_force_a, &mut m.peak_torque_a)
            } else {
                (&mut m.peak_force_b, &mut m.peak_torque_b)
            };
            *pf = pf.max(leg.f);
            *pt = pt.max(leg.tau.abs());
        });
        m.peak_grf_y = m.peak_grf_y.max(gy);
        m.peak_torque_total = m.peak_torque_total.max(tau.abs());
        power
    }

    /// The total hip power at `q`, W (no peaks recorded).
    fn power(&self, feet: [Option<f64>; 2], q: &[f64; 6]) -> f64 {
        let (contact, n, _) = contact(feet);
        let mut total = 0.0;
        self.model.legs_with_power(q, &contact[..n], |_, _, p| total += p);
        total
    }

    /// `int |p| dt` over `ts[0] .. ts[4]` where the power `p` (sampled at
    /// `ts`) changes sign: the piece is cut at each sign change between
    /// consecutive samples (the root located on the dense output by the
    /// Illinois method) and each one-signed part gets its own 3-point
    /// Gauss–Legendre rule, so the kink of `|p|` never sits inside a rule.
    fn abs_work(&self, feet: [Option<f64>; 2], seg: &Segment<6>, ts: &[f64; 5], ps: &[f64; 5]) -> f64 {
        let p_at = |t: f64| self.power(feet, &seg.eval(t));
        let mut cuts = [0.0; 6];
        let mut n = 0;
        cuts[n] = ts[0];
        n += 1;
        for k in 0..4 {
            let (fa, fb) = (ps[k], ps[k + 1]);
            // A sign change (NaN and zero ends are not brackets).
            if fa * fb >= 0.0 || (fa * fb).is_nan() {
                continue;
            }
            let (_, root) =
                crate::integrator::illinois(p_at, (ts[k], fa), (ts[k + 1], fb), fa, 1e-12 * (ts[4] - ts[0]));
            cuts[n] = root;
            n += 1;
        }
        cuts[n] = ts[4];
        n += 1;
        cuts[..n]
            .windows(2)
            .map(|w| {
                let h = w[1] - w[0];
                GL3.iter().map(|(node, weight)| weight * p_at(w[0] + node * h)).sum::<f64>().abs() * h
            })
            .sum()
    }

    /// The metrics of a completed step.
    pub fn finish(mut self, step: &Step) -> StepMetrics {
        let e = &step.events;
        let m = &mut self.m;
        m.step_length = e.foot_b;
        m.step_time = e.t_end;
        m.t_touchdown = e.t_td;
        m.ds_time = e.t_to - e.t_td;
        m.ds_fraction = m.ds_time / e.t_end;
        let x0 = step.start.to_q(self.model.r_h, 0.0)[idx::X];
        m.mean_speed = (e.q_end[idx::X] - x0) / e.t_end;
        let (xh, yh) = self.model.hip(&e.q_td);
        m.touchdown_angle = yh.atan2(e.foot_b - xh);
        // Step frame: foot A at x = 0, foot B at `foot_b`.
        m.torque_jump_td = self.model.leg(&e.q_td, e.foot_b).tau.abs();
        m.torque_jump_to = self.model.leg(&e.q_to, 0.0).tau.abs();
        self.m
    }
}

impl StepObserver for MetricsObserver {
    fn phase_start(&mut self, _phase: Phase, feet: [Option<f64>; 2], _t: f64, q: &[f64; 6]) {
        self.last_power = Some(self.sample(feet, q));
    }
    fn segment(&mut self, _phase: Phase, feet: [Option<f64>; 2], seg: &Segment<6>) {
        let dt = seg.t_end - seg.t0;
        if dt.is_nan() || dt <= 0.0 {
            return;
        }
        let pieces = (dt / METRICS_PIECE).ceil().max(1.0);
        let n = pieces as usize;
        let mut pa = match self.last_power {
            Some(p) => p,
            None => self.power(feet, &seg.eval(seg.t0)),
        };
        for j in 0..n {
            let a = seg.t0 + dt * (j as f64 / pieces);
            let b = if j + 1 == n { seg.t_end } else { seg.t0 + dt * ((j + 1) as f64 / pieces) };
            let h = b - a;
            let (mut ts, mut ps) = ([a, 0.0, 0.0, 0.0, b], [pa, 0.0, 0.0, 0.0, 0.0]);
            let mut w = 0.0;
            for (k, (node, weight)) in GL3.iter().enumerate() {
                let t = a + node * h;
                let p = self.sample(feet, &seg.eval(t));
                (ts[k + 1], ps[k + 1]) = (t, p);
                w += weight * p;
            }
            let pb = self.sample(feet, &seg.eval(b));
            ps[4] = pb;
            let one_signed = ps.iter().all(|&p| p >= 0.0) || ps.iter().all(|&p| p <= 0.0);
            let w_abs = if one_signed { w.abs() * h } else { self.abs_work(feet, seg, &ts, &ps) };
            self.m.hip_work += w * h;
            self.m.hip_work_positive += 0.5 * (w_abs + w * h);
            self.m.hip_work_negative += 0.5 * (w * h - w_abs);
            pa = pb;
        }
        self.last_power = Some(pa);
    }
}

/// A step observer that forwards to two observers.
pub struct Both<'a, A, B>(pub &'a mut A, pub &'a mut B);
impl<A: StepObserver, B: StepObserver> StepObserver for Both<'_, A, B> {
    fn phase_start(&mut self, phase: Phase, feet: [Option<f64>; 2], t: f64, q: &[f64; 6]) {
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
}
