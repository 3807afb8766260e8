//! One phase of a step as an integrator problem: its vector field, its five
//! guards, and the checks a phase must pass when it starts.

use super::{FailureReason, Limits, Phase, StepFailure};
use crate::dynamics::{Body, Model};
use crate::integrator::{Direction, Problem};
use nalgebra::Vector2;
use std::f64::consts::FRAC_PI_2;

/// The vector field and event functions of one phase of a step, as an
/// integrator [`Problem`]. Public so that the Poincaré crate can integrate the
/// same phases with its variational equations.
#[derive(Debug, Clone, Copy)]
pub struct PhaseProblem<'a> {
    /// The model.
    pub model: &'a Model,
    /// Failure limits (enter the event functions).
    pub limits: &'a Limits,
    /// Which phase.
    pub phase: Phase,
    /// Foot of leg A, m.
    pub foot_a: f64,
    /// Foot of leg B, m (unused in [`Phase::SingleSupportA`]).
    pub foot_b: f64,
}

impl PhaseProblem<'_> {
    /// The vector field of this phase on any scalar, with the foot of leg B
    /// given as a scalar too (it depends on the touchdown state).
    #[inline(always)]
    pub fn rhs_generic<S: crate::Scalar>(&self, q: &Body<S>, foot_b: S) -> [S; 6] {
        let a = S::cst(self.foot_a);
        match self.phase {
            Phase::SingleSupportA => self.model.rhs(q, &[a]),
            Phase::DoubleSupport => self.model.rhs_double_support(q, [a, foot_b]),
            Phase::SingleSupportB => self.model.rhs(q, &[foot_b]),
        }
    }

    /// [`PhaseProblem::rhs_generic`] and the five event values at the
    /// values of `q`, from the legs the field computes (the FSAL stage of
    /// every integration step; `events` computes the legs again). On
    /// `f64` this is [`Problem::rhs_and_events`]; on dual numbers (the
    /// variational flow) the event values are the same bits as on the
    /// values alone, because a dual number's value is computed by the same
    /// operations.
    #[inline(always)]
    pub fn rhs_and_events_generic<S: crate::Scalar>(&self, q: &Body<S>, foot_b: S) -> ([S; 6], [f64; 5]) {
        let m = self.model;
        let qv = q.re();
        let a = S::cst(self.foot_a);
        if self.phase == Phase::DoubleSupport {
            let (f, [unload_a, unload_b], yh) = m.rhs_double_support_guards(q, [a, foot_b]);
            return (f, self.guards(unload_a, unload_b, yh, &qv));
        }
        let (f, legs, hip) = match self.phase {
            Phase::SingleSupportA => m.rhs_with_legs(q, &[a]),
            _ => m.rhs_with_legs(q, &[foot_b]),
        };
        let (hip_x, hip_y) = (hip.x.re(), hip.y.re());
        let primary = match self.phase {
            Phase::SingleSupportA => m.swing_foot_height_at(&qv, hip_y),
            _ => hip_x - self.foot_b,
        };
        (f, self.guards(primary, legs[0].unloading().re(), hip_y, &qv))
    }

    /// The guard whose zero ends this phase normally (touchdown, takeoff,
    /// mid-stance), on any scalar.
    #[inline]
    pub fn primary_guard<S: crate::Scalar>(&self, q: &Body<S>, foot_b: S) -> S {
        match self.phase {
            Phase::SingleSupportA => self.model.swing_foot_height(q),
            Phase::DoubleSupport => self.model.unloading(q, S::cst(self.foot_a)),
            Phase::SingleSupportB => self.model.hip(q).x - foot_b,
        }
    }

    /// Trunk-range guard: `trunk_max - |phi - pi/2|`.
    #[inline]
    fn trunk_guard(&self, q: &Body<f64>) -> f64 {
        self.limits.trunk_max - (q.phi - FRAC_PI_2).abs()
    }

    /// The five event values from the phase's primary and unloading guards
    /// and the hip height (fall, trunk range, stall follow from the state).
    #[inline]
    fn guards(&self, primary: f64, unloading: f64, yh: f64, q: &Body<f64>) -> [f64; 5] {
        [primary, unloading, yh - self.limits.y_h_min, self.trunk_guard(q), q.vx]
    }

    /// The feet in contact, `[A, B]`.
    pub fn feet(&self) -> [Option<f64>; 2] {
        match self.phase {
            Phase::SingleSupportA => [Some(self.foot_a), None],
            Phase::DoubleSupport => [Some(self.foot_a), Some(self.foot_b)],
            Phase::SingleSupportB => [None, Some(self.foot_b)],
        }
    }
}

/// Event index of the guard that ends a phase normally; the others are
/// failures (unloading, fall, trunk range, stall).
pub(crate) const EV_PRIMARY: usize = 0;
const EV_UNLOAD: usize = 1;
const EV_FELL: usize = 2;
const EV_TRUNK: usize = 3;
const EV_STALL: usize = 4;

impl Problem<6, 5> for PhaseProblem<'_> {
    // Always inlined into the Runge–Kutta stages: called, it received each
    // stage state through memory, stored in pairs (x, y), (phi, x'), (y',
    // phi') and read back as (x', y'), a load across two stores that the
    // processor cannot forward, and that stall was the most sampled
    // instruction of a step (perf). Inlined, the state stays in registers:
    // the Table II step went from 10.9 to 9.0 us (user time of
    // `examples/step_loop 40000`, alternated).
    #[inline(always)]
    fn rhs(&self, _t: f64, q: &[f64; 6]) -> [f64; 6] {
        let q = &Body::from(*q);
        match self.phase {
            Phase::SingleSupportA => self.model.rhs(q, &[self.foot_a]),
            Phase::DoubleSupport => self.model.rhs_double_support(q, [self.foot_a, self.foot_b]),
            Phase::SingleSupportB => self.model.rhs(q, &[self.foot_b]),
        }
    }
    #[inline]
    fn events(&self, _t: f64, q: &[f64; 6]) -> [f64; 5] {
        let q = &Body::from(*q);
        let m = self.model;
        let yh = m.hip(q).y;
        let primary = self.primary_guard(q, self.foot_b);
        let unload = match self.phase {
            Phase::SingleSupportA => m.unloading(q, self.foot_a),
            _ => m.unloading(q, self.foot_b),
        };
        self.guards(primary, unload, yh, q)
    }
    #[inline]
    fn event(&self, k: usize, t: f64, q: &[f64; 6]) -> f64 {
        // The state is converted in each arm, not once before the match,
        // so that an arm loads only what it uses.
        match k {
            EV_PRIMARY => self.primary_guard(&Body::from(*q), self.foot_b),
            EV_FELL => self.model.hip(&Body::from(*q)).y - self.limits.y_h_min,
            EV_TRUNK => self.trunk_guard(&Body::from(*q)),
            EV_STALL => Body::from(*q).vx,
            _ => self.events(t, q)[k],
        }
    }
    #[inline]
    fn rhs_and_events(&self, _t: f64, q: &[f64; 6]) -> ([f64; 6], [f64; 5]) {
        self.rhs_and_events_generic(&Body::from(*q), self.foot_b)
    }
    fn directions(&self) -> [Direction; 5] {
        let primary = match self.phase {
            Phase::SingleSupportB => Direction::Rising,
            _ => Direction::Falling,
        };
        [primary, Direction::Falling, Direction::Falling, Direction::Falling, Direction::Falling]
    }
}

pub(crate) fn fail(reason: FailureReason, phase: Phase, t: f64, q: Body<f64>) -> StepFailure {
    StepFailure { reason, phase, t, q, integrator_error: None }
}

/// The failure named by a non-primary event `k` of `phase`.
pub(crate) fn event_failure(phase: Phase, k: usize) -> FailureReason {
    match k {
        EV_UNLOAD if phase == Phase::DoubleSupport => FailureReason::LeadingLegLiftoff,
        EV_UNLOAD => FailureReason::Flight,
        EV_FELL => FailureReason::Fell,
        EV_TRUNK => FailureReason::TrunkOutOfRange,
        EV_STALL => FailureReason::Stalled,
        _ => FailureReason::IntegratorFailure,
    }
}

/// Guards that must hold when a phase starts; the events can only see a
/// crossing from the allowed side, so a guard already violated at the
/// start is reported here. `g` holds the phase's event values at `(t, q)`
/// ([`Problem::events`]).
pub(crate) fn check_entry(p: &PhaseProblem<'_>, t: f64, q: &Body<f64>, g: &[f64; 5]) -> Result<(), StepFailure> {
    let f = |r| Err(fail(r, p.phase, t, *q));
    if g[EV_FELL] <= 0.0 {
        return f(FailureReason::Fell);
    }
    if g[EV_TRUNK] <= 0.0 {
        return f(FailureReason::TrunkOutOfRange);
    }
    if g[EV_STALL] <= 0.0 {
        return f(FailureReason::Stalled);
    }
    match p.phase {
        Phase::SingleSupportA => {
            if g[EV_UNLOAD] <= 0.0 {
                return f(FailureReason::Flight);
            }
            if g[EV_PRIMARY] <= 0.0 {
                return f(FailureReason::SwingFootBelowGround);
            }
        }
        Phase::DoubleSupport => {
            // The new leg starts at rest length (F = 0): it must be
            // compressing, and its vertical GRF (from the hip torque alone)
            // must not pull on the ground.
            let m = p.model;
            let hip = m.hip(q);
            // l l' = d . v_hip for the leg vector d = hip - (foot, 0).
            let d = Vector2::new(hip.x - p.foot_b, hip.y);
            let ldot = d.dot(&m.hip_velocity(q));
            let lead = m.leg(q, p.foot_b);
            if ldot >= 0.0 || lead.grf.y < -1e-9 * m.m * m.g {
                return f(FailureReason::LeadingLegLiftoff);
            }
        }
        Phase::SingleSupportB => {
            if g[EV_PRIMARY] >= 0.0 {
                return f(FailureReason::MidStanceInDoubleSupport);
            }
            if g[EV_UNLOAD] <= 0.0 {
                return f(FailureReason::Flight);
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::Params;
    use crate::walk::SectionState;

    /// `events`, `event(k)` and `rhs_and_events` are three codings of the
    /// same guards (the last two are the integrator's fast paths), and
    /// `rhs_and_events` also codes `rhs`: they must agree to rounding at any
    /// state of any phase, for every controller.
    #[test]
    fn the_three_event_codings_and_the_field_agree() {
        let limits = Limits::default();
        for hip in crate::HipKind::ALL {
            let params = Params { hip, k_hip: 150.0, ..Params::default() };
            let model = Model::new(&params);
            for phase in [Phase::SingleSupportA, Phase::DoubleSupport, Phase::SingleSupportB] {
                let p = PhaseProblem { model: &model, limits: &limits, phase, foot_a: 0.0, foot_b: 0.55 };
                for k in 0..40 {
                    // States around the paper's mid-stance state, hip from
                    // behind foot A to beyond foot B.
                    let s = k as f64 / 39.0;
                    let z = SectionState {
                        y_h: 0.93 + 0.06 * s,
                        vx: 0.8 + 0.4 * s,
                        vy: 0.05 * (7.0 * s).sin(),
                        phi: FRAC_PI_2 + 0.1 * (5.0 * s).cos(),
                        dphi: 0.3 * (3.0 * s).sin(),
                    };
                    let q = z.to_q(params.r_h, -0.2 + 0.9 * s);
                    let q = q.into();
                    let all = p.events(0.0, &q);
                    let (f, fused) = p.rhs_and_events(0.0, &q);
                    let plain = p.rhs(0.0, &q);
                    let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * (1.0 + a.abs().max(b.abs()));
                    for i in 0..6 {
                        assert!(close(f[i], plain[i]), "{hip:?} {phase:?} rhs[{i}]: {} vs {}", f[i], plain[i]);
                    }
                    for j in 0..5 {
                        let one = p.event(j, 0.0, &q);
                        assert!(all[j].is_finite(), "{hip:?} {phase:?} event {j} not finite");
                        assert!(close(all[j], one), "{hip:?} {phase:?} event {j}: events {} event(k) {one}", all[j]);
                        assert!(
                            close(all[j], fused[j]),
                            "{hip:?} {phase:?} event {j}: events {} fused {}",
                            all[j],
                            fused[j]
                        );
                    }
                }
            }
        }
    }
}
