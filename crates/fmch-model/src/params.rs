//! Model parameters, the hip controllers and the leg placement rules, with
//! validation that names the offending field and its allowed range.
//!
//! ## Reference
//! M. A. Sharbafi and A. Seyfarth, "FMCH: a new model for human-like postural
//! control in walking", Tables I and II; conventions of `docs/model.md`.

use nalgebra::Vector2;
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
    /// The parameter that sets the controller's gain ([`Role::Gain`]): `c`
    /// (FMCH, eq. 12), `k0` (general FMCH, eq. 8), `k_hip` (linear spring),
    /// `r_vpp` (VPP, eq. 10); `None` for no hip torque.
    pub fn gain_parameter(self) -> Option<&'static str> {
        PARAMS
            .iter()
            .find(|p| p.role == Role::Gain && matches!(p.used_by, UsedBy::Hip(kinds) if kinds.contains(&self)))
            .map(|p| p.name)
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

/// A bound of an allowed [`Range`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Limit {
    /// A fixed value, with the text messages print for it (e.g. `pi/2`).
    Value(f64, &'static str),
    /// The value of another numeric parameter of the same [`Params`] (e.g.
    /// `l0`), by name.
    Param(&'static str),
}

impl Limit {
    /// The text of the bound: the value's text or the parameter's name.
    pub fn text(&self) -> &'static str {
        match *self {
            Limit::Value(_, t) => t,
            Limit::Param(n) => n,
        }
    }

    /// The bound at `p` (a [`Limit::Param`] of an unknown name is NaN, so
    /// nothing is inside it).
    pub fn value(&self, p: &Params) -> f64 {
        match *self {
            Limit::Value(v, _) => v,
            Limit::Param(n) => p.get(n).unwrap_or(f64::NAN),
        }
    }

    /// The bound as text at `p`: a value's own text, a parameter's value.
    fn resolved(&self, p: &Params) -> String {
        match *self {
            Limit::Value(_, t) => t.to_string(),
            Limit::Param(_) => format!("{}", self.value(p)),
        }
    }
}

/// The allowed values of a numeric parameter; every range also requires a
/// finite value. [`Params::validate`] checks it and its [`Range::describe`]
/// text is what errors, the command-line help and the sweep specs print.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Range {
    /// Any finite value: `finite`.
    Finite,
    /// A finite value > 0: `finite and > 0`.
    Positive,
    /// An interval, e.g. `in [0, l0)`; `lo_closed` and `hi_closed` say
    /// whether the bounds themselves are allowed.
    Interval {
        /// Lower bound.
        lo: Limit,
        /// Whether `lo` itself is allowed.
        lo_closed: bool,
        /// Upper bound.
        hi: Limit,
        /// Whether `hi` itself is allowed.
        hi_closed: bool,
    },
    /// `|v| < limit`: `finite with |name| < limit`.
    AbsBelow(Limit),
}

impl Range {
    /// `[lo, hi]`.
    pub const fn closed(lo: Limit, hi: Limit) -> Range {
        Range::Interval { lo, lo_closed: true, hi, hi_closed: true }
    }

    /// `(lo, hi)`.
    pub const fn open(lo: Limit, hi: Limit) -> Range {
        Range::Interval { lo, lo_closed: false, hi, hi_closed: false }
    }

    /// `[lo, hi)`.
    pub const fn closed_open(lo: Limit, hi: Limit) -> Range {
        Range::Interval { lo, lo_closed: true, hi, hi_closed: false }
    }

    /// Whether `v` is allowed at `p` (whose other parameters give the
    /// [`Limit::Param`] bounds).
    pub fn contains(&self, v: f64, p: &Params) -> bool {
        v.is_finite()
            && match *self {
                Range::Finite => true,
                Range::Positive => v > 0.0,
                Range::Interval { lo, lo_closed, hi, hi_closed } => {
                    let (lo, hi) = (lo.value(p), hi.value(p));
                    (if lo_closed { v >= lo } else { v > lo }) && (if hi_closed { v <= hi } else { v < hi })
                }
                Range::AbsBelow(limit) => v.abs() < limit.value(p),
            }
    }

    /// Whether a bound is the parameter `name` (which must then be valid
    /// before this range can be checked).
    pub fn refers_to(&self, name: &str) -> bool {
        let is = |l: Limit| matches!(l, Limit::Param(n) if n == name);
        match *self {
            Range::Finite | Range::Positive => false,
            Range::Interval { lo, hi, .. } => is(lo) || is(hi),
            Range::AbsBelow(limit) => is(limit),
        }
    }

    /// The range as text for parameter `name`, e.g. `in [0, l0)`; with
    /// `at`, the bounds that are other parameters are also given as values:
    /// `in [0, l0) = [0, 0.4)`, `finite with |c| < l0 = 0.4`.
    pub fn describe(&self, name: &str, at: Option<&Params>) -> String {
        match *self {
            Range::Finite => "finite".into(),
            Range::Positive => "finite and > 0".into(),
            Range::Interval { lo, lo_closed, hi, hi_closed } => {
                let (open, close) = (if lo_closed { "[" } else { "(" }, if hi_closed { "]" } else { ")" });
                let mut s = format!("in {open}{}, {}{close}", lo.text(), hi.text());
                if let Some(p) = at.filter(|_| matches!(lo, Limit::Param(_)) || matches!(hi, Limit::Param(_))) {
                    s += &format!(" = {open}{}, {}{close}", lo.resolved(p), hi.resolved(p));
                }
                s
            }
            Range::AbsBelow(limit) => {
                let mut s = format!("finite with |{name}| < {}", limit.text());
                if let (Some(p), Limit::Param(_)) = (at, limit) {
                    s += &format!(" = {}", limit.resolved(p));
                }
                s
            }
        }
    }
}

/// Which models a parameter enters: the body and leg spring of every
/// model, or only some hip controllers or one leg placement rule
/// ([`Params::hip_controller`], [`Params::leg_placement`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UsedBy {
    /// Every model (the body, the leg spring, gravity).
    All,
    /// The hip controllers listed.
    Hip(&'static [HipKind]),
    /// One leg placement rule.
    Leg(LegKind),
}

impl UsedBy {
    /// Whether the model of `p` (its `hip` and `leg`) uses the parameter.
    pub fn uses(self, p: &Params) -> bool {
        match self {
            UsedBy::All => true,
            UsedBy::Hip(kinds) => kinds.contains(&p.hip),
            UsedBy::Leg(kind) => p.leg == kind,
        }
    }
}

/// A parameter's characteristic size: what a change of it is measured
/// against (the scale of a continuation in it, `fmch_poincare`'s
/// `Parameter::scale`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Size {
    /// Its own magnitude (parameters that are > 0).
    Own,
    /// The leg rest length `l0`, m (lengths that may be 0).
    LegLength,
    /// `m g l0`, N m (hip stiffnesses per rad).
    HipStiffness,
    /// 1 (angles in rad, weights).
    One,
}

impl Size {
    /// The size at `p` of a parameter whose value there is `value`.
    pub fn at(self, value: f64, p: &Params) -> f64 {
        match self {
            Size::Own => value.abs(),
            Size::LegLength => p.l0,
            Size::HipStiffness => p.m * p.g * p.l0,
            Size::One => 1.0,
        }
    }
}

/// What a parameter does beyond entering the equations.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// Nothing more.
    Plain,
    /// The gain of the hip controller that uses it (`c`, `k0`, `k_hip`,
    /// `r_vpp`: one per controller with a torque): what sets its strength,
    /// the parameter a comparison of controllers reports.
    Gain,
    /// Zero in the symmetric model: any other value breaks the fore-aft
    /// symmetry of the controllers that use it (`psi0`, `gamma`), so the
    /// gaits form a family in speed only at 0.
    Asymmetry,
}

/// One numeric model parameter, declared once in [`PARAMS`]: everything
/// that addresses parameters by name (get/set, validation, the sweep
/// tables and specs, the command-line flags) is derived from it.
#[derive(Debug, Clone, Copy)]
pub struct ParamInfo {
    /// The name: the [`Params`] field, the sweep column and spec key, and
    /// the command-line flag (`_` written `-`).
    pub name: &'static str,
    /// The unit (`-` when dimensionless).
    pub unit: &'static str,
    /// What it is, in a few words (the column meaning of the sweep tables).
    pub doc: &'static str,
    /// The allowed values.
    pub range: Range,
    /// The default value (the paper's Tables I and II where they give one).
    pub default: f64,
    /// The models that use it.
    pub used_by: UsedBy,
    /// Its characteristic size.
    pub size: Size,
    /// Its role.
    pub role: Role,
    get: fn(&Params) -> f64,
    set: fn(&mut Params, f64),
}

impl ParamInfo {
    /// The parameter's value in `p`.
    pub fn value(&self, p: &Params) -> f64 {
        (self.get)(p)
    }

    /// Sets the parameter's value in `p`.
    pub fn set_value(&self, p: &mut Params, v: f64) {
        (self.set)(p, v)
    }

    /// The allowed range as text, without values for bounds that are other
    /// parameters (e.g. `in [0, l0)`).
    pub fn range_text(&self) -> String {
        self.range.describe(self.name, None)
    }
}

/// The declaration of [`Params`]: every field once, in order. A numeric
/// parameter also gives `{ unit, range, doc, used_by, size, role }`; it
/// becomes an entry of
/// [`PARAMS`] (and so of [`PARAM_NAMES`], [`Params::get`], [`Params::set`],
/// [`Params::range_of`] and [`Params::validate`]).
macro_rules! declare_params {
    ($(
        $(#[$attr:meta])*
        $name:ident : $ty:ty = $default:expr
            $(=> {
                unit: $unit:literal, range: $range:expr, doc: $doc:literal,
                used_by: $used:expr, size: $size:expr, role: $role:expr $(,)?
            })? ;
    )*) => {
        /// Every physical and control parameter of the model.
        ///
        /// The struct is flat so that sweeps and command-line flags can
        /// address any numeric parameter by name ([`Params::set`]); `hip`
        /// and `leg` decide which of the controller parameters are used.
        /// Units, allowed ranges and defaults are in [`PARAMS`]; the
        /// defaults are the paper's Tables I and II.
        #[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
        #[serde(deny_unknown_fields, default)]
        pub struct Params {
            $(
                $(
                    #[doc = concat!($doc, " (", $unit, "); default `", stringify!($default), "`. Range: see [`PARAMS`].")]
                    #[doc = ""]
                )?
                $(#[$attr])*
                pub $name: $ty,
            )*
        }

        impl Default for Params {
            fn default() -> Self {
                Self { $( $name: $default, )* }
            }
        }

        impl Params {
            /// Every field's name, in declaration order (the numeric
            /// parameters of [`PARAMS`] and `hip`, `leg`).
            pub const FIELDS: &'static [&'static str] = &[ $( stringify!($name), )* ];
        }

        /// The numeric parameters, in canonical order (the order of the
        /// output columns and of [`PARAM_NAMES`]).
        pub const PARAMS: &[ParamInfo] = &[
            $( $(
                ParamInfo {
                    name: stringify!($name),
                    unit: $unit,
                    doc: $doc,
                    range: $range,
                    default: $default,
                    used_by: $used,
                    size: $size,
                    role: $role,
                    get: |p: &Params| p.$name,
                    set: |p: &mut Params, v: f64| p.$name = v,
                },
            )? )*
        ];
    };
}

declare_params! {
    /// Trunk (whole-body) mass `m`; Table I.
    m: f64 = 80.0 => {
        unit: "kg", range: Range::Positive, doc: "trunk mass m",
        used_by: UsedBy::All, size: Size::Own, role: Role::Plain,
    };
    /// Trunk pitch inertia about the CoM `J`; Table I.
    j: f64 = 4.6 => {
        unit: "kg m^2", range: Range::Positive, doc: "trunk pitch inertia J about the CoM",
        used_by: UsedBy::All, size: Size::Own, role: Role::Plain,
    };
    /// Hip distance below the CoM on the trunk axis `r_h`; Table I.
    r_h: f64 = 0.1 => {
        unit: "m",
        range: Range::closed_open(Limit::Value(0.0, "0"), Limit::Param("l0")),
        doc: "hip distance below the CoM r_h",
        used_by: UsedBy::All, size: Size::LegLength, role: Role::Plain,
    };
    /// Leg rest length `l0`; Table I.
    l0: f64 = 1.0 => {
        unit: "m", range: Range::Positive, doc: "leg rest length l0",
        used_by: UsedBy::All, size: Size::Own, role: Role::Plain,
    };
    /// Gravitational acceleration `g`; Table I.
    g: f64 = 9.81 => {
        unit: "m/s^2", range: Range::Positive, doc: "gravitational acceleration g",
        used_by: UsedBy::All, size: Size::Own, role: Role::Plain,
    };
    /// Normalised leg stiffness `k_N = K l0 / (m g)`, typically [10, 40];
    /// Table II.
    k_n: f64 = 40.0 => {
        unit: "-", range: Range::Positive, doc: "normalised leg stiffness k_N = K l0 / (m g)",
        used_by: UsedBy::All, size: Size::Own, role: Role::Plain,
    };
    /// The hip controller; default FMCH.
    hip: HipKind = HipKind::Fmch;
    /// FMCH gain `c` (eq. 12), typically [0.1, 0.5] m; Table II.
    c: f64 = 0.26 => {
        unit: "m", range: Range::AbsBelow(Limit::Param("l0")), doc: "FMCH gain c (eq. 12)",
        used_by: UsedBy::Hip(&[HipKind::Fmch]), size: Size::LegLength, role: Role::Gain,
    };
    /// Hip rest angle `psi0` (eq. 7, 12, linear spring), typically [0, 0.1]
    /// rad; Table II.
    psi0: f64 = 0.0 => {
        unit: "rad",
        range: Range::closed(Limit::Value(-FRAC_PI_2, "-pi/2"), Limit::Value(FRAC_PI_2, "pi/2")),
        doc: "hip rest angle psi0",
        used_by: UsedBy::Hip(&[HipKind::Fmch, HipKind::FmchGeneral, HipKind::Linear]),
        size: Size::One,
        role: Role::Asymmetry,
    };
    /// General FMCH stiffness `k0` (eq. 8); the default `0.26 * 80 * 9.81`
    /// equals the default FMCH at `F = F_n`.
    k0: f64 = 0.26 * 80.0 * 9.81 => {
        unit: "N m/rad", range: Range::Finite, doc: "general FMCH stiffness k0 (eq. 8)",
        used_by: UsedBy::Hip(&[HipKind::FmchGeneral]), size: Size::HipStiffness, role: Role::Gain,
    };
    /// General FMCH force normalisation `F_n` (eq. 8); default `m g`.
    f_n: f64 = 80.0 * 9.81 => {
        unit: "N",
        range: Range::Positive,
        doc: "general FMCH force normalisation F_n (eq. 8)",
        used_by: UsedBy::Hip(&[HipKind::FmchGeneral]), size: Size::Own, role: Role::Plain,
    };
    /// Linear hip spring stiffness `k_hip`, typically [50, 500] N m/rad;
    /// the default is about `c m g` at the default `c`.
    k_hip: f64 = 200.0 => {
        unit: "N m/rad", range: Range::Finite, doc: "linear hip spring stiffness k_hip",
        used_by: UsedBy::Hip(&[HipKind::Linear]), size: Size::HipStiffness, role: Role::Gain,
    };
    /// VPP distance above the CoM `r_vpp` (eq. 10).
    r_vpp: f64 = 0.25 => {
        unit: "m",
        range: Range::AbsBelow(Limit::Value(10.0, "10")),
        doc: "VPP distance above the CoM r_vpp (eq. 10)",
        used_by: UsedBy::Hip(&[HipKind::Vpp]), size: Size::LegLength, role: Role::Gain,
    };
    /// VPP deviation from the trunk axis `gamma` (eq. 10).
    gamma: f64 = 0.0 => {
        unit: "rad",
        range: Range::closed(Limit::Value(-FRAC_PI_2, "-pi/2"), Limit::Value(FRAC_PI_2, "pi/2")),
        doc: "VPP angle from the trunk axis gamma (eq. 10)",
        used_by: UsedBy::Hip(&[HipKind::Vpp]), size: Size::One, role: Role::Asymmetry,
    };
    /// Leg placement rule; default VBLA.
    leg: LegKind = LegKind::Vbla;
    /// VBLA weight `mu` (eq. 6), typically [0.2, 0.4]; Table II.
    mu: f64 = 0.34 => {
        unit: "-",
        range: Range::closed(Limit::Value(0.0, "0"), Limit::Value(1.0, "1")),
        doc: "VBLA weight mu (eq. 6)",
        used_by: UsedBy::Leg(LegKind::Vbla), size: Size::One, role: Role::Plain,
    };
    /// Fixed angle of attack `alpha0` to the ground (about 69 degrees by
    /// default).
    alpha0: f64 = 1.2 => {
        unit: "rad",
        range: Range::open(Limit::Value(0.0, "0"), Limit::Value(PI, "pi")),
        doc: "fixed angle of attack alpha0",
        used_by: UsedBy::Leg(LegKind::FixedAngle), size: Size::One, role: Role::Plain,
    };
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

/// The number of numeric parameters.
pub const N_PARAMS: usize = PARAMS.len();

/// The names of the numeric parameters, in [`PARAMS`] order (used by the
/// command line, the sweep specs and the output columns).
pub const PARAM_NAMES: [&str; N_PARAMS] = {
    let mut names = [""; N_PARAMS];
    let mut i = 0;
    while i < N_PARAMS {
        names[i] = PARAMS[i].name;
        i += 1;
    }
    names
};

/// The declaration of the numeric parameter `name`, if there is one.
pub fn param_info(name: &str) -> Option<&'static ParamInfo> {
    PARAMS.iter().find(|p| p.name == name)
}

/// The order in which [`Params::validate`] checks the parameters: those
/// that bound others (l0) first, so that a bad l0 is reported as l0, not as
/// the r_h it makes look wrong; then the rest in [`PARAMS`]' order. Found
/// once: it compares every parameter's name with every range's bounds, and
/// the gait search validates parameters each time it builds a map (5 times
/// a point on a sweep, where that was 0.5% of the instructions).
fn validation_order() -> &'static [&'static ParamInfo] {
    static ORDER: std::sync::OnceLock<Vec<&'static ParamInfo>> = std::sync::OnceLock::new();
    ORDER.get_or_init(|| {
        let is_bound = |p: &&ParamInfo| PARAMS.iter().any(|q| q.range.refers_to(p.name));
        PARAMS.iter().filter(is_bound).chain(PARAMS.iter().filter(|p| !is_bound(p))).collect()
    })
}

impl Params {
    /// Leg spring stiffness `K = k_N m g / l0`, N/m.
    pub fn leg_stiffness(&self) -> f64 {
        self.k_n * self.m * self.g / self.l0
    }

    /// Reads a numeric parameter by name.
    pub fn get(&self, name: &str) -> Option<f64> {
        param_info(name).map(|p| p.value(self))
    }

    /// Sets a numeric parameter by name; `false` if there is no such name.
    pub fn set(&mut self, name: &str, v: f64) -> bool {
        param_info(name).map(|p| p.set_value(self, v)).is_some()
    }

    /// The allowed range of a numeric parameter, as checked by
    /// [`Params::validate`], with the bounds that are other parameters at
    /// their values here (`l0` enters the bounds of `r_h` and `c`).
    pub fn range_of(&self, name: &str) -> Option<String> {
        param_info(name).map(|p| p.range.describe(p.name, Some(self)))
    }

    /// Checks every numeric field against its [`Range`]; the first violation
    /// is returned, naming the field, its value and the allowed range.
    pub fn validate(&self) -> Result<(), ParamError> {
        for p in validation_order() {
            let v = p.value(self);
            if !p.range.contains(v, self) {
                return Err(ParamError {
                    field: p.name.to_string(),
                    value: v,
                    expected: p.range.describe(p.name, Some(self)),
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
    #[inline(always)]
    pub fn torque<S: crate::Scalar>(&self, f: S, l: S, psi: S) -> S {
        match *self {
            // c F first: the force is ready before the hip angle.
            HipController::Fmch { c, psi0 } => f.scale(c) * (psi - S::cst(psi0)),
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
    /// The unit vector from hip to swing foot for the CoM velocity `v`
    /// (m/s).
    #[inline]
    pub fn direction<S: crate::Scalar>(&self, v: Vector2<S>) -> Vector2<S> {
        match *self {
            LegPlacement::Vbla { mu, g } => {
                let ox = v.x.scale(1.0 - mu);
                let oy = v.y.scale(1.0 - mu) - S::cst(mu * g);
                let n2 = ox * ox + oy * oy;
                if n2.re() < 1e-24 {
                    Vector2::new(S::cst(0.0), S::cst(-1.0))
                } else {
                    let n = n2.sqrt();
                    Vector2::new(ox / n, oy / n)
                }
            }
            LegPlacement::FixedAngle { alpha0 } => Vector2::new(S::cst(alpha0.cos()), S::cst(-alpha0.sin())),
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

    /// The range texts, exactly as the hand-written `range_of` gave them
    /// before the declaration (error messages and tests quote them).
    #[test]
    fn range_texts_are_unchanged() {
        let p = Params { l0: 0.4, ..Default::default() };
        let want = [
            ("m", "finite and > 0"),
            ("j", "finite and > 0"),
            ("r_h", "in [0, l0) = [0, 0.4)"),
            ("l0", "finite and > 0"),
            ("g", "finite and > 0"),
            ("k_n", "finite and > 0"),
            ("c", "finite with |c| < l0 = 0.4"),
            ("psi0", "in [-pi/2, pi/2]"),
            ("k0", "finite"),
            ("f_n", "finite and > 0"),
            ("k_hip", "finite"),
            ("r_vpp", "finite with |r_vpp| < 10"),
            ("gamma", "in [-pi/2, pi/2]"),
            ("mu", "in [0, 1]"),
            ("alpha0", "in (0, pi)"),
        ];
        assert_eq!(PARAM_NAMES.to_vec(), want.iter().map(|w| w.0).collect::<Vec<_>>());
        for (name, text) in want {
            assert_eq!(p.range_of(name).as_deref(), Some(text), "{name}");
        }
        assert_eq!(param_info("r_h").unwrap().range_text(), "in [0, l0)");
        assert_eq!(param_info("c").unwrap().range_text(), "finite with |c| < l0");
    }

    /// The declared ranges accept exactly what the hand-written checks did
    /// (copied here from the version before the declaration), at values on,
    /// inside and outside every bound.
    #[test]
    fn validation_matches_the_hand_written_checks() {
        let old = |name: &str, v: f64, l0: f64| {
            v.is_finite()
                && match name {
                    "m" | "j" | "l0" | "g" | "k_n" | "f_n" => v > 0.0,
                    "r_h" => v >= 0.0 && v < l0,
                    "c" => v.abs() < l0,
                    "psi0" | "gamma" => v.abs() <= FRAC_PI_2,
                    "r_vpp" => v.abs() < 10.0,
                    "mu" => (0.0..=1.0).contains(&v),
                    "alpha0" => v > 0.0 && v < PI,
                    _ => true,
                }
        };
        let probes = [
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            -11.0,
            -10.0,
            -9.99,
            -3.2,
            -FRAC_PI_2,
            -1.0,
            -0.4,
            -1e-300,
            0.0,
            1e-300,
            0.1,
            0.39,
            0.4,
            0.41,
            1.0,
            1.5,
            FRAC_PI_2,
            FRAC_PI_2 + 1e-6,
            PI - 1e-6,
            PI,
            3.15,
            9.99,
            10.0,
            11.0,
        ];
        for l0 in [0.4, 1.0] {
            let base = Params { l0, ..Default::default() };
            for name in PARAM_NAMES {
                for v in probes {
                    let mut p = base;
                    assert!(p.set(name, v));
                    let l0_now = p.l0;
                    let want = old(name, v, l0_now) && (name != "l0" || (base.r_h < v && base.c.abs() < v));
                    let got = p.validate();
                    assert_eq!(got.is_ok(), want, "{name} = {v} at l0 = {l0}: {got:?}");
                    if let Err(e) = got {
                        // The field set is the one reported, except a good l0
                        // that the base r_h or c exceeds; a bad l0 is reported as
                        // l0, not as the r_h it makes look wrong.
                        let field = match name {
                            "l0" if old("l0", v, 0.0) && base.r_h >= v => "r_h",
                            "l0" if old("l0", v, 0.0) => "c",
                            _ => name,
                        };
                        assert_eq!(e.field, field, "{name} = {v}");
                        assert_eq!(e.expected, p.range_of(&e.field).unwrap());
                    }
                }
            }
        }
    }

    #[test]
    fn the_declaration_covers_every_field() {
        // Every field of the struct (as `Debug` lists them, in order) is in
        // FIELDS, and is a numeric parameter or one of the two controller
        // choices.
        let debug = format!("{:?}", Params::default());
        let inner = debug.trim_start_matches("Params { ").trim_end_matches(" }");
        let keys: Vec<&str> = inner.split(", ").map(|kv| kv.split(':').next().unwrap_or("")).collect();
        assert_eq!(keys, Params::FIELDS.to_vec());
        let numeric: Vec<&str> = Params::FIELDS.iter().copied().filter(|f| !["hip", "leg"].contains(f)).collect();
        assert_eq!(numeric, PARAM_NAMES.to_vec());
        for p in PARAMS {
            assert_eq!(Params::default().get(p.name), Some(p.default), "{}", p.name);
            assert!(!p.unit.is_empty() && !p.doc.is_empty(), "{}", p.name);
        }
    }

    /// `used_by` against the equations: changing a parameter changes
    /// [`Params::hip_controller`] exactly for the controllers it declares
    /// (and [`Params::leg_placement`] exactly for its leg rule); a
    /// parameter of every model may enter either (`r_h` the VPP, `g` the
    /// VBLA) or only the body.
    #[test]
    fn used_by_is_where_the_parameter_enters_the_equations() {
        for info in PARAMS {
            for hip in HipKind::ALL {
                for leg in [LegKind::Vbla, LegKind::FixedAngle] {
                    let base = Params { hip, leg, ..Default::default() };
                    let mut moved = base;
                    info.set_value(&mut moved, info.value(&base) * 1.1 + 0.01);
                    let hip_moved = moved.hip_controller() != base.hip_controller();
                    let leg_moved = moved.leg_placement() != base.leg_placement();
                    let at = format!("{} with {} / {}", info.name, hip.name(), leg.name());
                    match info.used_by {
                        UsedBy::All => {}
                        UsedBy::Hip(kinds) => assert_eq!((hip_moved, leg_moved), (kinds.contains(&hip), false), "{at}"),
                        UsedBy::Leg(kind) => assert_eq!((hip_moved, leg_moved), (false, kind == leg), "{at}"),
                    }
                }
            }
        }
    }

    /// Every controller with a torque has exactly one gain parameter, which
    /// it uses; the gains are those of eq. 8, 10 and 12 and the linear
    /// spring.
    #[test]
    fn each_controller_has_one_gain() {
        let gains: Vec<Option<&str>> = HipKind::ALL.iter().map(|h| h.gain_parameter()).collect();
        assert_eq!(gains, [Some("c"), Some("k0"), Some("k_hip"), Some("r_vpp"), None]);
        for hip in HipKind::ALL {
            let n =
                PARAMS.iter().filter(|p| p.role == Role::Gain && p.used_by.uses(&Params { hip, ..Default::default() }));
            assert_eq!(n.count(), usize::from(hip != HipKind::None), "{}", hip.name());
        }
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
