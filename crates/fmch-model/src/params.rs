//! Model parameters, the hip controllers and the leg placement rules, with
//! validation that names the offending field and its allowed range.
//!
//! ## Reference
//! M. A. Sharbafi and A. Seyfarth, "FMCH: a new model for human-like postural
//! control in walking", Tables I and II; conventions of `shared/MODEL.md`.

use serde::{Deserialize, Serialize};
use std::f64::consts::{FRAC_PI_2, PI};

/// Which hip controller produces the torque between trunk and stance leg.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum HipKind {
    /// FMCH, eq. 12: `tau = c F (psi - psi0)`.
    #[default]
    Fmch,
    /// FMCH in its general form, eq. 7–8: `tau = k0 (F / F_n) (psi - psi0)`.
    FmchGeneral,
    /// A linear rotational hip spring: `tau = k_hip (psi - psi0)`.
    Linear,
    /// Virtual pivot point control, eq. 10.
    Vpp,
    /// No hip torque (the conservative BTSLIP).
    None,
}

impl HipKind {
    /// Every controller, in a fixed order.
    pub const ALL: [HipKind; 5] = [HipKind::Fmch, HipKind::FmchGeneral, HipKind::Linear, HipKind::Vpp, HipKind::None];
    /// The name used on the command line and in output tables.
    pub fn name(self) -> &'static str {
        match self {
            HipKind::Fmch => "fmch",
            HipKind::FmchGeneral => "fmch_general",
            HipKind::Linear => "linear",
            HipKind::Vpp => "vpp",
            HipKind::None => "none",
        }
    }
    /// Parses a name as written by [`HipKind::name`] (`-` and `_` alike).
    pub fn parse(s: &str) -> Option<HipKind> {
        let s = s.replace('-', "_").to_ascii_lowercase();
        HipKind::ALL.into_iter().find(|k| k.name() == s)
    }
}

/// How the swing leg is placed for touchdown.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum LegKind {
    /// Velocity-based leg adjustment, eq. 6: the leg points along
    /// `O = (1 - mu) V + mu G`.
    #[default]
    Vbla,
    /// A fixed angle of attack `alpha0` to the ground (the paper's "easiest
    /// leg adjustment approach", Sec. II-B-1).
    FixedAngle,
}

impl LegKind {
    /// The name used on the command line and in output tables.
    pub fn name(self) -> &'static str {
        match self {
            LegKind::Vbla => "vbla",
            LegKind::FixedAngle => "fixed_angle",
        }
    }
    /// Parses a name as written by [`LegKind::name`] (`-` and `_` alike).
    pub fn parse(s: &str) -> Option<LegKind> {
        match s.replace('-', "_").to_ascii_lowercase().as_str() {
            "vbla" => Some(LegKind::Vbla),
            "fixed_angle" | "fixed" => Some(LegKind::FixedAngle),
            _ => None,
        }
    }
}

/// Every physical and control parameter of the model.
///
/// The struct is flat so that sweeps and command-line flags can address any
/// parameter by name ([`Params::set`]); `hip` and `leg` decide which of the
/// controller parameters are used. Defaults are the paper's Table I and II.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Params {
    /// Trunk (whole-body) mass `m`, kg, > 0; default 80 (Table I).
    pub m: f64,
    /// Trunk pitch inertia about the CoM `J`, kg m^2, > 0; default 4.6 (Table I).
    pub j: f64,
    /// Hip distance below the CoM on the trunk axis `r_h`, m, in [0, l0);
    /// default 0.1 (Table I).
    pub r_h: f64,
    /// Leg rest length `l0`, m, > 0; default 1 (Table I).
    pub l0: f64,
    /// Gravitational acceleration `g`, m/s^2, > 0; default 9.81 (Table I).
    pub g: f64,
    /// Normalised leg stiffness `k_N = K l0 / (m g)`, > 0, typically
    /// [10, 40]; default 40 (Table II).
    pub k_n: f64,
    /// The hip controller; default FMCH.
    pub hip: HipKind,
    /// FMCH gain `c` (eq. 12), m, |c| < l0, typically [0.1, 0.5]; default
    /// 0.26 (Table II).
    pub c: f64,
    /// Hip rest angle `psi0` (eq. 7, 12, linear spring), rad, in
    /// [-pi/2, pi/2], typically [0, 0.1]; default 0 (Table II).
    pub psi0: f64,
    /// General FMCH stiffness `k0` (eq. 8), N m/rad, finite; default
    /// `0.26 * 80 * 9.81` (so that it equals the default FMCH at `F = F_n`).
    pub k0: f64,
    /// General FMCH force normalisation `F_n` (eq. 8), N, > 0; default
    /// `m g` = 784.8.
    pub f_n: f64,
    /// Linear hip spring stiffness `k_hip`, N m/rad, finite, typically
    /// [50, 500]; default 200 (about `c m g` at the default `c`).
    pub k_hip: f64,
    /// VPP distance above the CoM `r_vpp` (eq. 10), m, finite, |r_vpp| < 10;
    /// default 0.25.
    pub r_vpp: f64,
    /// VPP deviation from the trunk axis `gamma` (eq. 10), rad, in
    /// [-pi/2, pi/2]; default 0.
    pub gamma: f64,
    /// Leg placement rule; default VBLA.
    pub leg: LegKind,
    /// VBLA weight `mu` (eq. 6), in [0, 1], typically [0.2, 0.4]; default
    /// 0.34 (Table II).
    pub mu: f64,
    /// Fixed angle of attack `alpha0` to the ground, rad, in (0, pi);
    /// default 1.2 (about 69 degrees).
    pub alpha0: f64,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            m: 80.0,
            j: 4.6,
            r_h: 0.1,
            l0: 1.0,
            g: 9.81,
            k_n: 40.0,
            hip: HipKind::Fmch,
            c: 0.26,
            psi0: 0.0,
            k0: 0.26 * 80.0 * 9.81,
            f_n: 80.0 * 9.81,
            k_hip: 200.0,
            r_vpp: 0.25,
            gamma: 0.0,
            leg: LegKind::Vbla,
            mu: 0.34,
            alpha0: 1.2,
        }
    }
}

/// A parameter outside its allowed range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("parameter `{field}` = {value}: {expected}")]
pub struct ParamError {
    /// The field's name, as in [`Params`].
    pub field: String,
    /// The rejected value.
    pub value: f64,
    /// The allowed range.
    pub expected: String,
}

/// The numeric parameters addressable by name, with their allowed ranges as
/// text (used by the command line and the sweep specs).
pub const PARAM_NAMES: [&str; 15] =
    ["m", "j", "r_h", "l0", "g", "k_n", "c", "psi0", "k0", "f_n", "k_hip", "r_vpp", "gamma", "mu", "alpha0"];

impl Params {
    /// Leg spring stiffness `K = k_N m g / l0`, N/m.
    pub fn leg_stiffness(&self) -> f64 {
        self.k_n * self.m * self.g / self.l0
    }

    /// Reads a numeric parameter by name.
    pub fn get(&self, name: &str) -> Option<f64> {
        Some(match name {
            "m" => self.m,
            "j" => self.j,
            "r_h" => self.r_h,
            "l0" => self.l0,
            "g" => self.g,
            "k_n" => self.k_n,
            "c" => self.c,
            "psi0" => self.psi0,
            "k0" => self.k0,
            "f_n" => self.f_n,
            "k_hip" => self.k_hip,
            "r_vpp" => self.r_vpp,
            "gamma" => self.gamma,
            "mu" => self.mu,
            "alpha0" => self.alpha0,
            _ => return None,
        })
    }

    /// Sets a numeric parameter by name; `false` if there is no such name.
    pub fn set(&mut self, name: &str, v: f64) -> bool {
        let slot = match name {
            "m" => &mut self.m,
            "j" => &mut self.j,
            "r_h" => &mut self.r_h,
            "l0" => &mut self.l0,
            "g" => &mut self.g,
            "k_n" => &mut self.k_n,
            "c" => &mut self.c,
            "psi0" => &mut self.psi0,
            "k0" => &mut self.k0,
            "f_n" => &mut self.f_n,
            "k_hip" => &mut self.k_hip,
            "r_vpp" => &mut self.r_vpp,
            "gamma" => &mut self.gamma,
            "mu" => &mut self.mu,
            "alpha0" => &mut self.alpha0,
            _ => return false,
        };
        *slot = v;
        true
    }

    /// The allowed range of a numeric parameter, as checked by
    /// [`Params::validate`] (`l0` enters the bounds of `r_h` and `c`).
    pub fn range_of(&self, name: &str) -> Option<String> {
        Some(match name {
            "m" | "j" | "l0" | "g" | "k_n" | "f_n" => "finite and > 0".into(),
            "r_h" => format!("in [0, l0) = [0, {})", self.l0),
            "c" => format!("finite with |c| < l0 = {}", self.l0),
            "psi0" | "gamma" => "in [-pi/2, pi/2]".into(),
            "k0" | "k_hip" => "finite".into(),
            "r_vpp" => "finite with |r_vpp| < 10".into(),
            "mu" => "in [0, 1]".into(),
            "alpha0" => "in (0, pi)".into(),
            _ => return None,
        })
    }

    /// Checks every field; the first violation is returned, naming the
    /// field, its value and the allowed range.
    pub fn validate(&self) -> Result<(), ParamError> {
        // l0 first: the bounds of r_h and c are relative to it, so a bad l0
        // must be reported as l0, not as the r_h it makes look wrong.
        for name in std::iter::once("l0").chain(PARAM_NAMES.into_iter().filter(|n| *n != "l0")) {
            let v = self.get(name).unwrap_or(f64::NAN);
            let ok = v.is_finite()
                && match name {
                    "m" | "j" | "l0" | "g" | "k_n" | "f_n" => v > 0.0,
                    "r_h" => v >= 0.0 && v < self.l0,
                    "c" => v.abs() < self.l0,
                    "psi0" | "gamma" => v.abs() <= FRAC_PI_2,
                    "r_vpp" => v.abs() < 10.0,
                    "mu" => (0.0..=1.0).contains(&v),
                    "alpha0" => v > 0.0 && v < PI,
                    _ => true,
                };
            if !ok {
                return Err(ParamError {
                    field: name.to_string(),
                    value: v,
                    expected: self.range_of(name).unwrap_or_default(),
                });
            }
        }
        Ok(())
    }

    /// The hip controller with its parameters resolved.
    pub fn hip_controller(&self) -> HipController {
        match self.hip {
            HipKind::Fmch => HipController::Fmch { c: self.c, psi0: self.psi0 },
            HipKind::FmchGeneral => HipController::Fmch { c: self.k0 / self.f_n, psi0: self.psi0 },
            HipKind::Linear => HipController::Linear { k_hip: self.k_hip, psi0: self.psi0 },
            HipKind::Vpp => HipController::Vpp { r_h: self.r_h, r_vpp: self.r_vpp, gamma: self.gamma },
            HipKind::None => HipController::None,
        }
    }

    /// The leg placement rule with its parameters resolved.
    pub fn leg_placement(&self) -> LegPlacement {
        match self.leg {
            LegKind::Vbla => LegPlacement::Vbla { mu: self.mu, g: self.g },
            LegKind::FixedAngle => LegPlacement::FixedAngle { alpha0: self.alpha0 },
        }
    }

    /// The hip gain that makes FMCH approximate a VPP at distance `r` above
    /// the hip with mean leg length `l_bar` (eq. 13): `c = l r / (l + r)`.
    pub fn fmch_gain_for_vpp(l_bar: f64, r: f64) -> f64 {
        l_bar * r / (l_bar + r)
    }

    /// The VPP distance above the hip that FMCH with gain `c` approximates
    /// (eq. 18): `r = l c / (l - c)`.
    pub fn vpp_distance_for_gain(l_bar: f64, c: f64) -> f64 {
        l_bar * c / (l_bar - c)
    }
}

/// A hip controller with its parameters: the torque `tau_i` on the trunk
/// from leg `i` (and `-tau_i` on the leg).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum HipController {
    /// FMCH, eq. 12 (and eq. 7–8 with `c = k0 / F_n`): `tau = c F (psi - psi0)`.
    Fmch {
        /// Gain, m.
        c: f64,
        /// Rest angle, rad.
        psi0: f64,
    },
    /// Linear hip spring: `tau = k_hip (psi - psi0)`.
    Linear {
        /// Stiffness, N m/rad.
        k_hip: f64,
        /// Rest angle, rad.
        psi0: f64,
    },
    /// VPP, eq. 10:
    /// `tau = F l (r_h sin psi + r_vpp sin(psi - gamma)) / (l + r_h cos psi + r_vpp cos(psi - gamma))`.
    Vpp {
        /// Hip distance below the CoM, m.
        r_h: f64,
        /// VPP distance above the CoM, m.
        r_vpp: f64,
        /// VPP angle from the trunk axis, rad.
        gamma: f64,
    },
    /// No torque.
    None,
}

impl HipController {
    /// The torque for leg force `f` (N, compression positive), leg length
    /// `l` (m) and hip angle `psi` (rad).
    #[inline]
    pub fn torque<S: crate::Scalar>(&self, f: S, l: S, psi: S) -> S {
        match *self {
            HipController::Fmch { c, psi0 } => (f * (psi - S::cst(psi0))).scale(c),
            HipController::Linear { k_hip, psi0 } => (psi - S::cst(psi0)).scale(k_hip),
            HipController::Vpp { r_h, r_vpp, gamma } => {
                let pg = psi - S::cst(gamma);
                let num = psi.sin().scale(r_h) + pg.sin().scale(r_vpp);
                let den = l + psi.cos().scale(r_h) + pg.cos().scale(r_vpp);
                f * l * num / den
            }
            HipController::None => S::cst(0.0),
        }
    }
}

/// A leg placement rule: the direction of the swing leg, from hip to foot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LegPlacement {
    /// VBLA, eq. 6: along `O = (1 - mu) (x', y') + mu (0, -g)`.
    Vbla {
        /// Weight of gravity against velocity.
        mu: f64,
        /// Gravity, m/s^2.
        g: f64,
    },
    /// A fixed angle of attack to the ground: direction `(cos a, -sin a)`.
    FixedAngle {
        /// Angle of attack, rad.
        alpha0: f64,
    },
}

impl LegPlacement {
    /// The unit vector from hip to swing foot for CoM velocity `(vx, vy)`.
    #[inline]
    pub fn direction<S: crate::Scalar>(&self, vx: S, vy: S) -> (S, S) {
        match *self {
            LegPlacement::Vbla { mu, g } => {
                let ox = vx.scale(1.0 - mu);
                let oy = vy.scale(1.0 - mu) - S::cst(mu * g);
                let n2 = ox * ox + oy * oy;
                if n2.re() < 1e-24 {
                    (S::cst(0.0), S::cst(-1.0))
                } else {
                    let n = n2.sqrt();
                    (ox / n, oy / n)
                }
            }
            LegPlacement::FixedAngle { alpha0 } => (S::cst(alpha0.cos()), S::cst(-alpha0.sin())),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_papers_and_valid() {
        let p = Params::default();
        p.validate().unwrap();
        // Table I / II.
        assert_eq!((p.m, p.j, p.r_h, p.l0, p.g, p.k_n), (80.0, 4.6, 0.1, 1.0, 9.81, 40.0));
        assert_eq!((p.c, p.psi0, p.mu), (0.26, 0.0, 0.34));
    }

    #[test]
    fn validation_names_the_field_and_range() {
        let e = Params { m: -1.0, ..Default::default() }.validate().unwrap_err();
        assert_eq!(e.field, "m");
        assert!(e.to_string().contains("> 0"), "{e}");
        let e = Params { mu: 1.5, ..Default::default() }.validate().unwrap_err();
        assert_eq!(e.field, "mu");
        assert!(e.to_string().contains("[0, 1]"), "{e}");
        let e = Params { c: f64::NAN, ..Default::default() }.validate().unwrap_err();
        assert_eq!(e.field, "c");
        let e = Params { r_h: 1.0, ..Default::default() }.validate().unwrap_err();
        assert_eq!(e.field, "r_h");
        let e = Params { k_hip: f64::INFINITY, ..Default::default() }.validate().unwrap_err();
        assert_eq!(e.field, "k_hip");
    }

    #[test]
    fn get_and_set_cover_every_name() {
        let mut p = Params::default();
        for (i, name) in PARAM_NAMES.iter().enumerate() {
            assert!(p.set(name, i as f64 + 0.5));
            assert_eq!(p.get(name), Some(i as f64 + 0.5));
            assert!(p.range_of(name).is_some());
        }
        assert!(!p.set("nope", 1.0));
    }

    #[test]
    fn fmch_vpp_gain_relations_invert() {
        // eq. 13 and eq. 18 are inverses of each other.
        let c = Params::fmch_gain_for_vpp(0.97, 0.35);
        assert!((Params::vpp_distance_for_gain(0.97, c) - 0.35).abs() < 1e-14);
    }

    #[test]
    fn controller_names_round_trip() {
        for k in HipKind::ALL {
            assert_eq!(HipKind::parse(k.name()), Some(k));
        }
        assert_eq!(HipKind::parse("fmch-general"), Some(HipKind::FmchGeneral));
        assert_eq!(LegKind::parse("fixed-angle"), Some(LegKind::FixedAngle));
    }
}
