//! Command-line flags shared by the subcommands that run the model.
//!
//! [`ModelArgs`] holds one flag per model parameter (named after the field
//! of [`Params`]), the integrator and failure-limit flags, and `--config`;
//! [`InitialArgs`] holds the initial section state. Both are meant to be
//! `#[command(flatten)]`ed into a subcommand's arguments.
//!
//! Precedence: built-in defaults (the paper's Table II case) < the config
//! file < flags. Every resolved value is validated; a violation is a
//! [`UserError`](crate::error::UserError) naming the field, its value and
//! its allowed range.

use crate::error::user;
use clap::Args;
use fmch_model::{HipKind, LegKind, ParamError, Params, SectionState, SimOptions};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Model parameters, integrator options, failure limits and the config
/// file.
#[derive(Debug, Clone, Default, Args)]
pub struct ModelArgs {
    /// TOML file with tables [params] (model parameters), [initial] (y_h,
    /// vx, vy, phi, dphi), [options.integrator] and [options.limits];
    /// flags override it
    #[arg(long, value_name = "FILE.toml", help_heading = "Model parameters")]
    pub config: Option<PathBuf>,

    /// Trunk (body) mass m, kg, > 0 [default: 80]
    #[arg(long, value_name = "KG", allow_hyphen_values = true, help_heading = "Model parameters")]
    pub m: Option<f64>,
    /// Trunk pitch inertia J about the CoM, kg m^2, > 0 [default: 4.6]
    #[arg(long, value_name = "KG_M2", allow_hyphen_values = true, help_heading = "Model parameters")]
    pub j: Option<f64>,
    /// Hip distance r_h below the CoM, m, in [0, l0) [default: 0.1]
    #[arg(long, value_name = "M", allow_hyphen_values = true, help_heading = "Model parameters")]
    pub r_h: Option<f64>,
    /// Leg rest length l0, m, > 0 [default: 1]
    #[arg(long, value_name = "M", allow_hyphen_values = true, help_heading = "Model parameters")]
    pub l0: Option<f64>,
    /// Gravitational acceleration g, m/s^2, > 0 [default: 9.81]
    #[arg(long, value_name = "M_S2", allow_hyphen_values = true, help_heading = "Model parameters")]
    pub g: Option<f64>,
    /// Normalised leg stiffness k_N = K l0 / (m g), > 0 [default: 40]
    #[arg(long, value_name = "K_N", allow_hyphen_values = true, help_heading = "Model parameters")]
    pub k_n: Option<f64>,
    /// Hip controller: fmch, fmch-general, linear, vpp or none [default: fmch]
    #[arg(long, value_name = "KIND", value_parser = parse_hip, help_heading = "Model parameters")]
    pub hip: Option<HipKind>,
    /// FMCH gain c (eq. 12), m, |c| < l0 [default: 0.26]
    #[arg(long, value_name = "M", allow_hyphen_values = true, help_heading = "Model parameters")]
    pub c: Option<f64>,
    /// Hip rest angle psi0 (FMCH, linear spring), rad, in [-pi/2, pi/2] [default: 0]
    #[arg(long, value_name = "RAD", allow_hyphen_values = true, help_heading = "Model parameters")]
    pub psi0: Option<f64>,
    /// General FMCH stiffness k0 (eq. 8), N m/rad [default: 0.26 m g = 204.048]
    #[arg(long, value_name = "NM_RAD", allow_hyphen_values = true, help_heading = "Model parameters")]
    pub k0: Option<f64>,
    /// General FMCH force normalisation F_n (eq. 8), N, > 0 [default: m g = 784.8]
    #[arg(long, value_name = "N", allow_hyphen_values = true, help_heading = "Model parameters")]
    pub f_n: Option<f64>,
    /// Linear hip spring stiffness k_hip, N m/rad [default: 200]
    #[arg(long, value_name = "NM_RAD", allow_hyphen_values = true, help_heading = "Model parameters")]
    pub k_hip: Option<f64>,
    /// VPP distance r_vpp above the CoM (eq. 10), m, |r_vpp| < 10 [default: 0.25]
    #[arg(long, value_name = "M", allow_hyphen_values = true, help_heading = "Model parameters")]
    pub r_vpp: Option<f64>,
    /// VPP angle gamma from the trunk axis (eq. 10), rad, in [-pi/2, pi/2] [default: 0]
    #[arg(long, value_name = "RAD", allow_hyphen_values = true, help_heading = "Model parameters")]
    pub gamma: Option<f64>,
    /// Leg placement: vbla or fixed-angle [default: vbla]
    #[arg(long, value_name = "KIND", value_parser = parse_leg, help_heading = "Model parameters")]
    pub leg: Option<LegKind>,
    /// VBLA weight mu (eq. 6), in [0, 1] [default: 0.34]
    #[arg(long, value_name = "MU", allow_hyphen_values = true, help_heading = "Model parameters")]
    pub mu: Option<f64>,
    /// Fixed angle of attack alpha0 to the ground, rad, in (0, pi) [default: 1.2]
    #[arg(long, value_name = "RAD", allow_hyphen_values = true, help_heading = "Model parameters")]
    pub alpha0: Option<f64>,

    /// Relative tolerance of the integrator, in (0, 0.1] [default: 1e-8 in simulate; 1e-10 in fixed-point and continue]
    #[arg(long, value_name = "TOL", allow_hyphen_values = true, help_heading = "Integrator and limits")]
    pub rtol: Option<f64>,
    /// Absolute tolerance of the integrator, > 0 [default: 1e-8 in simulate; 1e-10 in fixed-point and continue]
    #[arg(long, value_name = "TOL", allow_hyphen_values = true, help_heading = "Integrator and limits")]
    pub atol: Option<f64>,
    /// Largest integrator step, s, > 0 [default: 0.05]
    #[arg(long, value_name = "S", allow_hyphen_values = true, help_heading = "Integrator and limits")]
    pub h_max: Option<f64>,
    /// Lowest hip height before the model counts as fallen, m, in [0, l0) [default: 0.5]
    #[arg(long, value_name = "M", allow_hyphen_values = true, help_heading = "Integrator and limits")]
    pub y_h_min: Option<f64>,
    /// Largest trunk deviation from upright |phi - pi/2|, rad, in (0, pi/2] [default: 1]
    #[arg(long, value_name = "RAD", allow_hyphen_values = true, help_heading = "Integrator and limits")]
    pub trunk_max: Option<f64>,
    /// Longest step (mid-stance to mid-stance), s, > 0 [default: 5]
    #[arg(long, value_name = "S", allow_hyphen_values = true, help_heading = "Integrator and limits")]
    pub t_max: Option<f64>,
}

/// The initial section state `z = (y_h, x', y', phi, phi')` at mid-stance
/// (stance foot at the origin). Unset components come from the config
/// file's `[initial]` table, then from the paper's `(0.99, 1.0, 0, pi/2, 0)`.
#[derive(Debug, Clone, Default, Args)]
pub struct InitialArgs {
    /// Initial hip height y_h (= stance leg length at mid-stance), m [default: 0.99]
    #[arg(long, value_name = "M", allow_hyphen_values = true, help_heading = "Initial state (mid-stance)")]
    pub y_h: Option<f64>,
    /// Initial forward CoM speed x', m/s [default: 1]
    #[arg(
        long,
        visible_alias = "speed",
        value_name = "M_S",
        allow_hyphen_values = true,
        help_heading = "Initial state (mid-stance)"
    )]
    pub vx: Option<f64>,
    /// Initial vertical CoM velocity y', m/s [default: 0]
    #[arg(long, value_name = "M_S", allow_hyphen_values = true, help_heading = "Initial state (mid-stance)")]
    pub vy: Option<f64>,
    /// Initial trunk angle phi from the horizontal, rad; upright is pi/2 [default: 1.5707963]
    #[arg(long, value_name = "RAD", allow_hyphen_values = true, help_heading = "Initial state (mid-stance)")]
    pub phi: Option<f64>,
    /// Initial trunk angular velocity phi', rad/s [default: 0]
    #[arg(long, value_name = "RAD_S", allow_hyphen_values = true, help_heading = "Initial state (mid-stance)")]
    pub dphi: Option<f64>,
}

/// The `[initial]` table of a config file: any subset of the section
/// state's components.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialConfig {
    /// Hip height `y_h`, m.
    pub y_h: Option<f64>,
    /// Forward CoM speed `x'`, m/s.
    pub vx: Option<f64>,
    /// Vertical CoM velocity `y'`, m/s.
    pub vy: Option<f64>,
    /// Trunk angle `phi`, rad.
    pub phi: Option<f64>,
    /// Trunk angular velocity `phi'`, rad/s.
    pub dphi: Option<f64>,
}

impl InitialConfig {
    /// Fills the unset components from `base`.
    pub fn apply(&self, base: SectionState) -> SectionState {
        SectionState {
            y_h: self.y_h.unwrap_or(base.y_h),
            vx: self.vx.unwrap_or(base.vx),
            vy: self.vy.unwrap_or(base.vy),
            phi: self.phi.unwrap_or(base.phi),
            dphi: self.dphi.unwrap_or(base.dphi),
        }
    }
}

/// A config file: every table and every key is optional; unknown keys are
/// errors.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ConfigFile {
    /// `[params]`: fields of [`Params`].
    pub params: Params,
    /// `[initial]`: components of the initial [`SectionState`].
    pub initial: InitialConfig,
    /// `[options]`: [`SimOptions`] (`[options.integrator]`,
    /// `[options.limits]`).
    pub options: SimOptions,
}

impl ConfigFile {
    /// Reads and parses a config file; errors name the file, the line and
    /// the offending key.
    pub fn load(path: &Path) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| user(format!("cannot read config file `{}`: {e}", path.display())))?;
        Self::parse(&text).map_err(|e| user(format!("config file `{}`: {e}", path.display())))
    }

    /// Parses config text; the error is one line with the line number and
    /// the dotted key (e.g. `params.mu`).
    pub fn parse(text: &str) -> Result<Self, String> {
        toml::from_str(text).map_err(|e| describe_toml_error(text, &e))
    }
}

/// One line for a TOML error: `line N, key `table.key`: message`.
fn describe_toml_error(text: &str, err: &toml::de::Error) -> String {
    let msg = err.message().trim().replace('\n', "; ");
    let Some(span) = err.span() else {
        return msg;
    };
    let start = span.start.min(text.len());
    let line_no = text[..start].matches('\n').count() + 1;
    let line_start = text[..start].rfind('\n').map_or(0, |i| i + 1);
    let line = text[line_start..].lines().next().unwrap_or("").trim();
    // The innermost table header above the error.
    let table = text[..line_start]
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| l.starts_with('['))
        .map(|l| l.trim_matches(|c| c == '[' || c == ']').trim().to_string());
    let key = if line.starts_with('[') {
        Some(line.trim_matches(|c| c == '[' || c == ']').trim().to_string())
    } else {
        line.split_once('=').map(|(k, _)| k.trim().trim_matches('"').to_string()).map(|k| match &table {
            Some(t) => format!("{t}.{k}"),
            None => k,
        })
    };
    match key {
        Some(k) if !k.is_empty() => format!("line {line_no}, key `{k}`: {msg}"),
        _ => format!("line {line_no}: {msg}"),
    }
}

fn parse_hip(s: &str) -> Result<HipKind, String> {
    HipKind::parse(s).ok_or_else(|| "expected one of fmch, fmch-general, linear, vpp, none".to_string())
}

fn parse_leg(s: &str) -> Result<LegKind, String> {
    LegKind::parse(s).ok_or_else(|| "expected one of vbla, fixed-angle".to_string())
}

/// The flag and config key that set an option field named by
/// [`SimOptions::validate`] (e.g. `limits.y_h_min`).
fn option_source(field: &str) -> String {
    let (table, key) = field.split_once('.').unwrap_or(("", field));
    let flag = match key {
        "rtol" | "atol" | "h_max" | "y_h_min" | "trunk_max" | "t_max" => {
            format!("--{} or ", key.replace('_', "-"))
        }
        _ => String::new(),
    };
    format!("{flag}[options.{table}] {key}")
}

/// A one-line message for an invalid value: the field, its value, the
/// allowed range and where it can be set.
pub fn describe_param_error(kind: &str, e: &ParamError, source: &str) -> String {
    let expected = e.expected.trim_start_matches("must be ");
    format!("invalid {kind} `{}` = {}: must be {expected} (set by {source})", e.field, e.value)
}

impl ModelArgs {
    /// The config file, or the defaults without `--config`.
    pub fn config_file(&self) -> anyhow::Result<ConfigFile> {
        match &self.config {
            Some(path) => ConfigFile::load(path),
            None => Ok(ConfigFile::default()),
        }
    }

    /// The numeric parameter flags, by [`Params`] field name.
    fn param_flags(&self) -> [(&'static str, Option<f64>); 15] {
        [
            ("m", self.m),
            ("j", self.j),
            ("r_h", self.r_h),
            ("l0", self.l0),
            ("g", self.g),
            ("k_n", self.k_n),
            ("c", self.c),
            ("psi0", self.psi0),
            ("k0", self.k0),
            ("f_n", self.f_n),
            ("k_hip", self.k_hip),
            ("r_vpp", self.r_vpp),
            ("gamma", self.gamma),
            ("mu", self.mu),
            ("alpha0", self.alpha0),
        ]
    }

    /// Applies the flags on top of a config file's values and validates.
    pub fn resolve_from(&self, config: &ConfigFile) -> anyhow::Result<(Params, SimOptions)> {
        let mut params = config.params;
        for (name, value) in self.param_flags() {
            if let Some(v) = value {
                // Every name in `param_flags` is a field of `Params`.
                let known = params.set(name, v);
                debug_assert!(known, "unknown parameter {name}");
            }
        }
        if let Some(h) = self.hip {
            params.hip = h;
        }
        if let Some(l) = self.leg {
            params.leg = l;
        }
        let mut opts = config.options;
        let i = &mut opts.integrator;
        let l = &mut opts.limits;
        for (slot, value) in [
            (&mut i.rtol, self.rtol),
            (&mut i.atol, self.atol),
            (&mut i.h_max, self.h_max),
            (&mut l.y_h_min, self.y_h_min),
            (&mut l.trunk_max, self.trunk_max),
            (&mut l.t_max, self.t_max),
        ] {
            if let Some(v) = value {
                *slot = v;
            }
        }
        params.validate().map_err(|e| {
            let source = format!("--{} or [params] {}", e.field.replace('_', "-"), e.field);
            user(describe_param_error("parameter", &e, &source))
        })?;
        opts.validate(params.l0).map_err(|e| user(describe_param_error("option", &e, &option_source(&e.field))))?;
        Ok((params, opts))
    }

    /// Defaults < config file < flags, validated.
    // For subcommands without an initial state (`fixed-point`, `continue`).
    #[allow(dead_code)]
    pub fn resolve(&self) -> anyhow::Result<(Params, SimOptions)> {
        self.resolve_from(&self.config_file()?)
    }

    /// [`ModelArgs::resolve`] and [`InitialArgs::resolve_from`], reading
    /// the config file once.
    pub fn resolve_with_initial(&self, initial: &InitialArgs) -> anyhow::Result<(Params, SimOptions, SectionState)> {
        let config = self.config_file()?;
        let (params, opts) = self.resolve_from(&config)?;
        let z0 = initial.resolve_from(&config)?;
        Ok((params, opts, z0))
    }
}

impl InitialArgs {
    /// Applies the flags on top of `base`.
    pub fn apply(&self, base: SectionState) -> SectionState {
        InitialConfig { y_h: self.y_h, vx: self.vx, vy: self.vy, phi: self.phi, dphi: self.dphi }.apply(base)
    }

    /// Defaults < the config's `[initial]` < flags; every component must be
    /// finite and `y_h` positive.
    pub fn resolve_from(&self, config: &ConfigFile) -> anyhow::Result<SectionState> {
        let z = self.apply(config.initial.apply(SectionState::default()));
        for (name, v) in SectionState::NAMES.iter().zip(z.to_array()) {
            if !v.is_finite() {
                let flag = name.replace('_', "-");
                return Err(user(format!(
                    "invalid initial state `{name}` = {v}: must be finite (set by --{flag} or [initial] {name})"
                )));
            }
        }
        if z.y_h <= 0.0 {
            return Err(user(format!(
                "invalid initial state `y_h` = {}: must be > 0 (set by --y-h or [initial] y_h)",
                z.y_h
            )));
        }
        Ok(z)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_key_names_line_and_key() {
        let e = ConfigFile::parse("[params]\nmu = 0.3\nfoo = 1\n").unwrap_err();
        assert!(e.contains("line 3"), "{e}");
        assert!(e.contains("`params.foo`"), "{e}");
        assert!(e.contains("unknown field"), "{e}");
    }

    #[test]
    fn wrong_type_names_key() {
        let e = ConfigFile::parse("[options.limits]\nt_max = \"long\"\n").unwrap_err();
        assert!(e.contains("`options.limits.t_max`"), "{e}");
    }

    #[test]
    fn unknown_table_is_an_error() {
        let e = ConfigFile::parse("[parms]\nmu = 0.3\n").unwrap_err();
        assert!(e.contains("parms"), "{e}");
    }

    #[test]
    fn precedence_defaults_config_flags() {
        let cfg = ConfigFile::parse("[params]\nmu = 0.3\nc = 0.2\n[initial]\nvx = 1.2\n").unwrap();
        let args = ModelArgs { c: Some(0.25), ..Default::default() };
        let (p, _) = args.resolve_from(&cfg).unwrap();
        assert_eq!((p.mu, p.c, p.k_n), (0.3, 0.25, 40.0));
        let init = InitialArgs { y_h: Some(0.98), ..Default::default() };
        let z = init.resolve_from(&cfg).unwrap();
        assert_eq!((z.y_h, z.vx, z.vy), (0.98, 1.2, 0.0));
    }

    #[test]
    fn invalid_values_are_user_errors_naming_the_range() {
        let args = ModelArgs { mu: Some(1.5), ..Default::default() };
        let e = args.resolve().unwrap_err();
        assert_eq!(crate::error::exit_code(&e), 2);
        let s = e.to_string();
        assert!(s.contains("`mu`") && s.contains("[0, 1]") && s.contains("--mu"), "{s}");
        let args = ModelArgs { rtol: Some(0.5), ..Default::default() };
        let s = args.resolve().unwrap_err().to_string();
        assert!(s.contains("integrator.rtol") && s.contains("(0, 0.1]") && s.contains("--rtol"), "{s}");
    }
}
