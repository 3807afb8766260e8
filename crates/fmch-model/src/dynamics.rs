//! The equations of motion of the BTSLIP model (eq. 1–5 with the
//! corrections of `shared/MODEL.md`), written once for any [`Scalar`] so that
//! the same code gives values and exact derivatives.
//!
//! The configuration state is `q = [x, y, phi, x', y', phi']`: CoM position
//! (m), trunk angle from the horizontal (rad, counter-clockwise, upright is
//! `pi/2`) and their rates. Feet are points `(x_i, 0)` on the ground.

use crate::params::{HipController, LegPlacement, Params};
use crate::scalar::Scalar;
use std::f64::consts::PI;

/// Index of each component in the state array.
pub mod idx {
    /// CoM horizontal position, m.
    pub const X: usize = 0;
    /// CoM height, m.
    pub const Y: usize = 1;
    /// Trunk angle from the horizontal, rad.
    pub const PHI: usize = 2;
    /// CoM horizontal velocity, m/s.
    pub const VX: usize = 3;
    /// CoM vertical velocity, m/s.
    pub const VY: usize = 4;
    /// Trunk angular velocity, rad/s.
    pub const DPHI: usize = 5;
}

/// The parameters the vector field needs, resolved once per step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Model {
    /// Mass, kg.
    pub m: f64,
    /// Pitch inertia, kg m^2.
    pub j: f64,
    /// Hip below CoM, m.
    pub r_h: f64,
    /// Leg rest length, m.
    pub l0: f64,
    /// Gravity, m/s^2.
    pub g: f64,
    /// Leg stiffness `K = k_N m g / l0`, N/m.
    pub k: f64,
    /// Hip controller.
    pub hip: HipController,
    /// Leg placement.
    pub leg: LegPlacement,
    /// `1 / m`, 1/kg.
    pub inv_m: f64,
    /// `1 / J`, 1/(kg m^2).
    pub inv_j: f64,
}

impl Model {
    /// Resolves the parameters (assumed validated).
    pub fn new(p: &Params) -> Self {
        Self {
            m: p.m,
            j: p.j,
            r_h: p.r_h,
            l0: p.l0,
            g: p.g,
            k: p.leg_stiffness(),
            hip: p.hip_controller(),
            leg: p.leg_placement(),
            inv_m: 1.0 / p.m,
            inv_j: 1.0 / p.j,
        }
    }

    /// Hip position (eq. 1): `x_h = x - r_h cos phi`, `y_h = y - r_h sin phi`.
    #[inline]
    pub fn hip<S: Scalar>(&self, q: &[S; 6]) -> (S, S) {
        let (s, c) = q[idx::PHI].sin_cos();
        (q[idx::X] - c.scale(self.r_h), q[idx::Y] - s.scale(self.r_h))
    }

    /// Hip velocity.
    #[inline]
    pub fn hip_velocity<S: Scalar>(&self, q: &[S; 6]) -> (S, S) {
        let w = q[idx::DPHI];
        let (s, c) = q[idx::PHI].sin_cos();
        (q[idx::VX] + (s * w).scale(self.r_h), q[idx::VY] - (c * w).scale(self.r_h))
    }

    /// Everything about leg `i` with its foot at `(foot, 0)` (eq. 2, 5, 7–12).
    #[inline]
    pub fn leg<S: Scalar>(&self, q: &[S; 6], foot: S) -> Leg<S> {
        let (xh, yh) = self.hip(q);
        self.leg_at(xh, yh, q[idx::PHI], foot)
    }

    /// [`Model::leg`] with the hip position `(xh, yh)` already known.
    #[inline(always)]
    fn leg_at<S: Scalar>(&self, xh: S, yh: S, phi: S, foot: S) -> Leg<S> {
        let dx = xh - foot;
        let l2 = dx * dx + yh * yh;
        let l = l2.sqrt();
        let f = (S::cst(self.l0) - l).scale(self.k);
        let theta = yh.atan2(dx);
        let psi = wrap_angle(theta - phi);
        let tau = self.hip.torque(f, l, psi);
        // One division: a = F / l, b = tau / l^2.
        let inv_l = S::cst(1.0) / l;
        let a = f * inv_l;
        let b = tau * inv_l * inv_l;
        let grf_x = a * dx + b * yh;
        let grf_y = a * yh - b * dx;
        Leg { l, f, theta, psi, tau, grf_x, grf_y }
    }

    /// The vector field `q' = f(q)` with the legs whose feet are given in
    /// contact (eq. 3–4 with the corrections of MODEL.md):
    ///
    /// ```text
    /// m x''   = sum GRF_x,i
    /// m y''   = sum GRF_y,i - m g
    /// J phi'' = sum tau_i + r_h sum (GRF_x,i sin phi - GRF_y,i cos phi)
    /// ```
    #[inline]
    pub fn rhs<S: Scalar>(&self, q: &[S; 6], feet: &[S]) -> [S; 6] {
        self.field(q, feet, |_, _| {}).0
    }

    /// [`Model::rhs`], the legs it computed (up to two; unused entries are
    /// copies of the first) and the hip position, for event functions.
    #[inline]
    pub fn rhs_with_legs<S: Scalar>(&self, q: &[S; 6], feet: &[S]) -> ([S; 6], [Leg<S>; 2], (S, S)) {
        let z = S::cst(0.0);
        let mut legs = [Leg { l: z, f: z, theta: z, psi: z, tau: z, grf_x: z, grf_y: z }; 2];
        let (f, hip) = self.field(q, feet, |k, leg| {
            if k < 2 {
                legs[k] = *leg;
            }
        });
        if feet.len() == 1 {
            legs[1] = legs[0];
        }
        (f, legs, hip)
    }

    /// The vector field, handing each leg to `on_leg`; always inlined so
    /// that the plain field keeps nothing of the legs.
    #[inline(always)]
    fn field<S: Scalar, F: FnMut(usize, &Leg<S>)>(&self, q: &[S; 6], feet: &[S], mut on_leg: F) -> ([S; 6], (S, S)) {
        let mut fx = S::cst(0.0);
        let mut fy = S::cst(0.0);
        let mut tau = S::cst(0.0);
        let phi = q[idx::PHI];
        let (s, c) = phi.sin_cos();
        let (xh, yh) = (q[idx::X] - c.scale(self.r_h), q[idx::Y] - s.scale(self.r_h));
        for (k, &foot) in feet.iter().enumerate() {
            let leg = self.leg_at(xh, yh, phi, foot);
            fx = fx + leg.grf_x;
            fy = fy + leg.grf_y;
            tau = tau + leg.tau;
            on_leg(k, &leg);
        }
        let ddx = fx.scale(self.inv_m);
        let ddy = fy.scale(self.inv_m) - S::cst(self.g);
        let ddphi = (tau + (fx * s - fy * c).scale(self.r_h)).scale(self.inv_j);
        ([q[idx::VX], q[idx::VY], q[idx::DPHI], ddx, ddy, ddphi], (xh, yh))
    }

    /// Touchdown guard (eq. 6): the height of the swing foot,
    /// `y_h + l0 O_y / |O|`; touchdown where it crosses zero downwards.
    #[inline]
    pub fn swing_foot_height<S: Scalar>(&self, q: &[S; 6]) -> S {
        let (_, yh) = self.hip(q);
        self.swing_foot_height_at(q, yh)
    }

    /// [`Model::swing_foot_height`] with the hip height `yh` already known.
    #[inline]
    pub fn swing_foot_height_at<S: Scalar>(&self, q: &[S; 6], yh: S) -> S {
        let (_, uy) = self.leg.direction(q[idx::VX], q[idx::VY]);
        yh + uy.scale(self.l0)
    }

    /// Where the swing foot lands: `x_h + l0 O_x / |O|`. At the located
    /// touchdown the hip height equals `-l0 O_y / |O|` to the event
    /// tolerance; the foot is placed at `x_h + sqrt(l0^2 - y_h^2)` along the
    /// same side so that the new leg starts exactly at rest length.
    #[inline]
    pub fn touchdown_foot<S: Scalar>(&self, q: &[S; 6]) -> S {
        let (xh, yh) = self.hip(q);
        let (ux, _) = self.leg.direction(q[idx::VX], q[idx::VY]);
        let r2 = S::cst(self.l0 * self.l0) - yh * yh;
        if r2.re() > 0.0 {
            let dx = r2.sqrt();
            if ux.re() >= 0.0 { xh + dx } else { xh - dx }
        } else {
            xh + ux.scale(self.l0)
        }
    }

    /// Unloading guard of a leg: `min(F, GRF_y)`; the leg leaves the ground
    /// (or, for a stance leg in single support, the model flies) where it
    /// reaches zero (MODEL.md, takeoff rule).
    #[inline]
    pub fn unloading<S: Scalar>(&self, q: &[S; 6], foot: S) -> S {
        self.leg(q, foot).unloading()
    }

    /// Total mechanical energy, J: kinetic, gravitational and the elastic
    /// energy of the legs in contact.
    pub fn energy(&self, q: &[f64; 6], feet: &[f64]) -> f64 {
        let kin = 0.5 * self.m * (q[idx::VX].powi(2) + q[idx::VY].powi(2)) + 0.5 * self.j * q[idx::DPHI].powi(2);
        let pot = self.m * self.g * q[idx::Y];
        let el: f64 = feet
            .iter()
            .map(|&x| {
                let l = self.leg(q, x).l;
                0.5 * self.k * (self.l0 - l).powi(2)
            })
            .sum();
        kin + pot + el
    }

    /// Power delivered by the hip actuator of leg `i`, W:
    /// `tau (phi' - theta')`, the rate of work into the system.
    pub fn hip_power(&self, q: &[f64; 6], leg: &Leg<f64>, foot: f64) -> f64 {
        let (xh, yh) = self.hip(q);
        let (vxh, vyh) = self.hip_velocity(q);
        Self::power_at(q, leg, xh - foot, yh, vxh, vyh)
    }

    /// `tau (phi' - theta')` with `theta' = (dx y_h' - y_h x_h') / l^2`.
    #[inline]
    fn power_at(q: &[f64; 6], leg: &Leg<f64>, dx: f64, yh: f64, vxh: f64, vyh: f64) -> f64 {
        let dtheta = (dx * vyh - yh * vxh) / (leg.l * leg.l);
        leg.tau * (q[idx::DPHI] - dtheta)
    }

    /// Each leg with its foot in `feet` and its hip power ([`Model::leg`]
    /// and [`Model::hip_power`] with the trunk's sine and cosine computed
    /// once), handed to `each(k, leg, power)`.
    #[inline]
    pub fn legs_with_power(&self, q: &[f64; 6], feet: &[f64], mut each: impl FnMut(usize, &Leg<f64>, f64)) {
        let phi = q[idx::PHI];
        let (s, c) = crate::scalar::sin_cos_near_upright(phi);
        let (xh, yh) = (q[idx::X] - c * self.r_h, q[idx::Y] - s * self.r_h);
        let w = q[idx::DPHI];
        let (vxh, vyh) = (q[idx::VX] + s * w * self.r_h, q[idx::VY] - c * w * self.r_h);
        for (k, &foot) in feet.iter().enumerate() {
            let leg = self.leg_at(xh, yh, phi, foot);
            each(k, &leg, Self::power_at(q, &leg, xh - foot, yh, vxh, vyh));
        }
    }
}

/// The state of one leg in contact.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Leg<S> {
    /// Length `l_i`, m.
    pub l: S,
    /// Spring force `F_i = K (l0 - l_i)`, N, compression positive.
    pub f: S,
    /// Leg angle from the horizontal `theta_i`, rad.
    pub theta: S,
    /// Hip angle `psi_i = theta_i - phi`, rad, in (-pi, pi].
    pub psi: S,
    /// Hip torque on the trunk `tau_i`, N m.
    pub tau: S,
    /// Horizontal ground reaction force, N (eq. 5).
    pub grf_x: S,
    /// Vertical ground reaction force, N (eq. 5).
    pub grf_y: S,
}

impl<S: Scalar> Leg<S> {
    /// The unloading guard `min(F, GRF_y)` of this leg (MODEL.md, takeoff
    /// rule): it leaves the ground where this reaches zero.
    #[inline]
    pub fn unloading(&self) -> S {
        if self.f < self.grf_y { self.f } else { self.grf_y }
    }
}

/// Wraps an angle to (-pi, pi].
#[inline]
pub fn wrap_angle<S: Scalar>(a: S) -> S {
    let v = a.re();
    if v > PI {
        a - S::cst(2.0 * PI)
    } else if v <= -PI {
        a + S::cst(2.0 * PI)
    } else {
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::HipKind;

    fn model(hip: HipKind) -> Model {
        Model::new(&Params { hip, ..Default::default() })
    }

    #[test]
    fn grf_by_hand_vertical_leg() {
        // Upright trunk, hip straight above the foot at 0.95 m: l = 0.95,
        // F = K * 0.05 = 40*80*9.81*0.05 = 1569.6 N; psi = 0, so FMCH and
        // VPP (gamma = 0) give no torque and the GRF is purely vertical.
        let r_h = 0.1;
        let q = [0.0, 0.95 + r_h, PI / 2.0, 1.0, 0.0, 0.0];
        for hip in [HipKind::Fmch, HipKind::Vpp, HipKind::None] {
            let leg = model(hip).leg(&q, 0.0);
            assert!((leg.l - 0.95).abs() < 1e-14);
            assert!((leg.f - 1569.6).abs() < 1e-9, "{}", leg.f);
            assert!(leg.psi.abs() < 1e-15 && leg.tau.abs() < 1e-12);
            assert!(leg.grf_x.abs() < 1e-9 && (leg.grf_y - 1569.6).abs() < 1e-9);
        }
    }

    #[test]
    fn grf_by_hand_inclined_leg_fmch() {
        // Foot 0.3 m behind the hip, hip 0.9 m high, trunk upright.
        // l = sqrt(0.09 + 0.81) = sqrt(0.9); F = K (1 - l);
        // psi = atan2(0.9, 0.3) - pi/2 = -atan(1/3); tau = c F psi;
        // GRF_x = F 0.3/l + tau 0.9/l^2, GRF_y = F 0.9/l - tau 0.3/l^2.
        let q = [0.0, 1.0, PI / 2.0, 1.0, 0.0, 0.0];
        let m = model(HipKind::Fmch);
        let leg = m.leg(&q, -0.3);
        let l = 0.9f64.sqrt();
        let k = 40.0 * 80.0 * 9.81;
        let f = k * (1.0 - l);
        let psi = -(1.0f64 / 3.0).atan();
        let tau = 0.26 * f * psi;
        assert!((leg.psi - psi).abs() < 1e-14);
        assert!((leg.tau - tau).abs() < 1e-10);
        assert!((leg.grf_x - (f * 0.3 / l + tau * 0.9 / 0.9)).abs() < 1e-9);
        assert!((leg.grf_y - (f * 0.9 / l - tau * 0.3 / 0.9)).abs() < 1e-9);
        // The leg is massless: the GRF's moment about the hip equals the
        // hip torque, (x_foot - x_h) GRF_y + y_h GRF_x = tau.
        let moment = (-0.3) * leg.grf_y + 0.9 * leg.grf_x;
        assert!((moment - tau).abs() < 1e-9);
    }

    #[test]
    fn linear_spring_torque_without_force() {
        // At rest length (touchdown) F = 0: FMCH gives no torque, the linear
        // spring gives k_hip (psi - psi0).
        let q = [0.0, 0.9, PI / 2.0, 1.0, 0.0, 0.0];
        let foot = 0.6; // l = sqrt(0.36 + 0.64) = 1 = l0
        let fm = model(HipKind::Fmch).leg(&q, foot);
        assert!(fm.f.abs() < 1e-9 && fm.tau.abs() < 1e-9);
        let lin = model(HipKind::Linear).leg(&q, foot);
        let psi = 0.8f64.atan2(-0.6) - PI / 2.0;
        assert!((lin.tau - 200.0 * psi).abs() < 1e-9);
    }

    #[test]
    fn rhs_is_translation_invariant() {
        let m = model(HipKind::Fmch);
        let q = [0.2, 1.05, 1.5, 1.0, -0.1, 0.05];
        let a = m.rhs(&q, &[0.0, 0.5]);
        let mut q2 = q;
        q2[0] += 7.3;
        let b = m.rhs(&q2, &[7.3, 7.8]);
        for i in 0..6 {
            assert!((a[i] - b[i]).abs() < 1e-9, "{i}");
        }
    }
}
