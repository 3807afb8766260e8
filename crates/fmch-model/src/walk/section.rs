//! The mid-stance Poincaré section's coordinates.

use crate::dynamics::Body;
use serde::{Deserialize, Serialize};
use std::f64::consts::FRAC_PI_2;

/// The state on the mid-stance Poincaré section, relative to the stance
/// foot: `z = (y_h, x', y', phi, phi')`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SectionState {
    /// Hip height `y_h` (= stance leg length at mid-stance), m, in (0, l0).
    pub y_h: f64,
    /// CoM horizontal velocity `x'`, m/s, > 0 for forward walking.
    pub vx: f64,
    /// CoM vertical velocity `y'`, m/s.
    pub vy: f64,
    /// Trunk angle from the horizontal `phi`, rad; upright is pi/2.
    pub phi: f64,
    /// Trunk angular velocity `phi'`, rad/s.
    pub dphi: f64,
}

impl Default for SectionState {
    /// The paper's initial condition (Table II): `(0.99, 1.0, 0, pi/2, 0)`.
    fn default() -> Self {
        Self { y_h: 0.99, vx: 1.0, vy: 0.0, phi: FRAC_PI_2, dphi: 0.0 }
    }
}

impl SectionState {
    /// Names of the components, in array order.
    pub const NAMES: [&'static str; 5] = ["y_h", "vx", "vy", "phi", "dphi"];

    /// As an array `[y_h, vx, vy, phi, dphi]`.
    pub fn to_array(&self) -> [f64; 5] {
        [self.y_h, self.vx, self.vy, self.phi, self.dphi]
    }
    /// From an array `[y_h, vx, vy, phi, dphi]`.
    pub fn from_array(a: [f64; 5]) -> Self {
        Self { y_h: a[0], vx: a[1], vy: a[2], phi: a[3], dphi: a[4] }
    }
    /// The full state with the stance foot at `foot` and the hip above it:
    /// `x = foot + r_h cos phi`, `y = y_h + r_h sin phi` (eq. 1).
    pub fn to_q(&self, r_h: f64, foot: f64) -> Body<f64> {
        Body {
            x: foot + r_h * self.phi.cos(),
            y: self.y_h + r_h * self.phi.sin(),
            phi: self.phi,
            vx: self.vx,
            vy: self.vy,
            dphi: self.dphi,
        }
    }
    /// The section state of a full state `q` (hip height from eq. 1).
    pub fn from_q(q: &Body<f64>, r_h: f64) -> Self {
        Self { y_h: q.y - r_h * q.phi.sin(), vx: q.vx, vy: q.vy, phi: q.phi, dphi: q.dphi }
    }
}
