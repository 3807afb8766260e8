//! Command-line flags shared by the subcommands that run the model.
//!
//! [`ModelArgs`] holds one flag per model parameter ([`ParamArgs`]: named
//! after the field of [`Params`], built from its declaration
//! [`fmch_model::PARAMS`]), the integrator and failure-limit flags, and
//! `--config`;
//! [`InitialArgs`] holds the initial section state. Both are meant to be
//! `#[command(flatten)]`ed into a subcommand's arguments.
//!
//! Precedence: built-in defaults (the paper's Table II case) < the config
//! file < flags. Every resolved value is validated; a violation is a
//! [`UserError`](crate::error::UserError) naming the field, its value and
//! its allowed range.

use crate::error::user;
use clap::{Arg, ArgMatches, Args, Command, FromArgMatches};
use fmch_model::{HipKind, LegKind, Method, N_PARAMS, PARAMS, ParamError, ParamInfo, Params, SectionState, SimOptions};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The help heading of the parameter flags.
const PARAM_HEADING: &str = "Model parameters";

/// The model parameter flags: one `--<name>` per numeric parameter of
/// [`PARAMS`] (`_` written `-`, help text from its doc, unit, range and
/// default), and `--hip` and `--leg`, in the order of the [`Params`]
/// fields. Unset flags are `None`; [`ParamArgs::apply`] writes the set ones
/// into a [`Params`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ParamArgs {
    /// The numeric flags given, in [`PARAMS`] order.
    values: [Option<f64>; N_PARAMS],
    /// `--hip`.
    pub hip: Option<HipKind>,
    /// `--leg`.
    pub leg: Option<LegKind>,
}

impl ParamArgs {
    /// Sets the flag of numeric parameter `name` (as if given on the
    /// command line); `false` if there is no such parameter.
    #[cfg(test)]
    pub fn set(&mut self, name: &str, v: f64) -> bool {
        match PARAMS.iter().position(|p| p.name == name) {
            Some(i) => {
                self.values[i] = Some(v);
                true
            }
            None => false,
        }
    }

    /// Writes the flags given into `params`.
    pub fn apply(&self, params: &mut Params) {
        for (p, v) in PARAMS.iter().zip(self.values) {
            if let Some(v) = v {
                p.set_value(params, v);
            }
        }
        if let Some(h) = self.hip {
            params.hip = h;
        }
        if let Some(l) = self.leg {
            params.leg = l;
        }
    }
}

/// The flag (`r-h`) and value name (`M`) of each numeric parameter, in
/// [`PARAMS`] order; built once, as clap keeps `&'static str`s.
fn param_flag_names() -> &'static [(String, String)] {
    static NAMES: OnceLock<Vec<(String, String)>> = OnceLock::new();
    NAMES.get_or_init(|| PARAMS.iter().map(|p| (p.name.replace('_', "-"), value_name(p))).collect())
}

/// The value name of a parameter's flag: its unit in capitals (`kg m^2`:
/// `KG_M2`, `N m/rad`: `N_M_RAD`), or its name for a dimensionless one
/// (`K_N`, `MU`).
fn value_name(p: &ParamInfo) -> String {
    if p.unit == "-" {
        p.name.to_ascii_uppercase()
    } else {
        p.unit.to_ascii_uppercase().replace([' ', '/'], "_").replace('^', "")
    }
}

/// A default as the help prints it: the shortest decimal within 1e-12
/// (relative) of it, so `0.26 * 80 * 9.81` is `204.048`.
fn short_default(v: f64) -> String {
    (0..17)
        .map(|digits| format!("{v:.digits$}"))
        .find(|s| s.parse::<f64>().is_ok_and(|x| (x - v).abs() <= 1e-12 * v.abs()))
        .unwrap_or_else(|| v.to_string())
}

/// The help line of a parameter's flag: `Trunk mass m, kg, finite and > 0
/// [default: 80]` (the unit left out when dimensionless).
fn param_help(p: &ParamInfo) -> String {
    let mut doc = p.doc.to_string();
    if let Some(first) = doc.get(..1) {
        doc.replace_range(..1, &first.to_ascii_uppercase());
    }
    let unit = if p.unit == "-" { String::new() } else { format!(", {}", p.unit) };
    format!("{doc}{unit}, {} [default: {}]", p.range_text(), short_default(p.default))
}

fn add_param_args(mut cmd: Command) -> Command {
    let names = param_flag_names();
    for field in Params::FIELDS {
        let arg = match *field {
            "hip" => Arg::new("hip")
                .long("hip")
                .value_name("KIND")
                .value_parser(parse_hip)
                .help("Hip controller: fmch, fmch-general, linear, vpp or none [default: fmch]"),
            "leg" => Arg::new("leg")
                .long("leg")
                .value_name("KIND")
                .value_parser(parse_leg)
                .help("Leg placement: vbla or fixed-angle [default: vbla]"),
            name => {
                let Some(i) = PARAMS.iter().position(|p| p.name == name) else { continue };
                let (flag, value) = &names[i];
                Arg::new(PARAMS[i].name)
                    .long(flag.as_str())
                    .value_name(value.as_str())
                    .allow_hyphen_values(true)
                    .value_parser(clap::value_parser!(f64))
                    .help(param_help(&PARAMS[i]))
            }
        };
        cmd = cmd.arg(arg.help_heading(PARAM_HEADING));
    }
    cmd
}

impl Args for ParamArgs {
    fn augment_args(cmd: Command) -> Command {
        add_param_args(cmd)
    }
    fn augment_args_for_update(cmd: Command) -> Command {
        add_param_args(cmd)
    }
}

impl FromArgMatches for ParamArgs {
    fn from_arg_matches(matches: &ArgMatches) -> Result<Self, clap::Error> {
        let mut args = ParamArgs::default();
        args.update_from_arg_matches(matches)?;
        Ok(args)
    }

    fn update_from_arg_matches(&mut self, matches: &ArgMatches) -> Result<(), clap::Error> {
        // `try_get_one`: a wrong id or type is an error here, not a panic.
        let bad = |e: clap::parser::MatchesError| clap::Error::raw(clap::error::ErrorKind::InvalidValue, e);
        for (slot, p) in self.values.iter_mut().zip(PARAMS) {
            if let Some(v) = matches.try_get_one::<f64>(p.name).map_err(bad)? {
                *slot = Some(*v);
            }
        }
        if let Some(h) = matches.try_get_one::<HipKind>("hip").map_err(bad)? {
            self.hip = Some(*h);
        }
        if let Some(l) = matches.try_get_one::<LegKind>("leg").map_err(bad)? {
            self.leg = Some(*l);
        }
        Ok(())
    }
}

/// Model parameters, integrator options, failure limits and the config
/// file.
#[derive(Debug, Clone, Default, Args)]
// The field docs are the `--help` text, whose brackets (`[default: ...]`,
// `[params]`, units `[s]`) and placeholders (`<RESULTS_DIR>`) are literal
// there, not links or HTML.
#[allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
pub struct ModelArgs {
    /// TOML file with tables [params] (model parameters), [initial] (y_h,
    /// vx, vy, phi, dphi), [options.integrator] and [options.limits];
    /// flags override it
    #[arg(long, value_name = "FILE.toml", help_heading = "Model parameters")]
    pub config: Option<PathBuf>,

    /// The model parameter flags (`--m` .. `--alpha0`, `--hip`, `--leg`),
    /// built from the parameters' declaration.
    #[command(flatten)]
    pub params: ParamArgs,

    /// Relative tolerance of the integrator, in (0, 0.1] [default: 1e-8 in simulate; 1e-10 in fixed-point and continue]
    #[arg(long, value_name = "TOL", allow_hyphen_values = true, help_heading = "Integrator and limits")]
    pub rtol: Option<f64>,
    /// Absolute tolerance of the integrator, > 0 [default: 1e-8 in simulate; 1e-10 in fixed-point and continue]
    #[arg(long, value_name = "TOL", allow_hyphen_values = true, help_heading = "Integrator and limits")]
    pub atol: Option<f64>,
    /// Largest integrator step, s, > 0 [default: 0.05]
    #[arg(long, value_name = "S", allow_hyphen_values = true, help_heading = "Integrator and limits")]
    pub h_max: Option<f64>,
    /// Runge–Kutta pair: dop853 (Dormand–Prince 8(5,3)) or dopri5 (5(4)) [default: dop853]
    #[arg(long, value_name = "METHOD", value_parser = parse_method, help_heading = "Integrator and limits")]
    pub method: Option<Method>,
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

fn parse_method(s: &str) -> Result<Method, String> {
    match s {
        "dop853" => Ok(Method::Dop853),
        "dopri5" => Ok(Method::Dopri5),
        _ => Err("expected one of dop853, dopri5".to_string()),
    }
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

    /// Applies the flags on top of a config file's values and validates.
    pub fn resolve_from(&self, config: &ConfigFile) -> anyhow::Result<(Params, SimOptions)> {
        let mut params = config.params;
        self.params.apply(&mut params);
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
        if let Some(m) = self.method {
            opts.integrator.method = m;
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
    use clap::{CommandFactory, Parser};
    use fmch_model::PARAM_NAMES;

    fn flags(given: &[(&str, f64)]) -> ParamArgs {
        let mut f = ParamArgs::default();
        for (name, v) in given {
            assert!(f.set(name, *v), "{name}");
        }
        f
    }

    #[derive(Debug, Parser)]
    struct Cli {
        #[command(flatten)]
        model: ModelArgs,
    }

    /// The parameter flags are exactly PARAM_NAMES (with `-` for `_`) and
    /// `--hip`, `--leg`, in the order of the Params fields, as before the
    /// flags were built from the declaration (the list below is the
    /// hand-written flag list of that version).
    #[test]
    fn the_parameter_flags_are_the_declared_parameters() {
        let cmd = Cli::command();
        let in_heading: Vec<String> = cmd
            .get_arguments()
            .filter(|a| a.get_help_heading() == Some(PARAM_HEADING))
            .filter_map(|a| a.get_long().map(str::to_string))
            .collect();
        let want = "config m j r-h l0 g k-n hip c psi0 k0 f-n k-hip r-vpp gamma leg mu alpha0";
        assert_eq!(in_heading.join(" "), want);
        for name in PARAM_NAMES {
            let arg = cmd.get_arguments().find(|a| a.get_id() == name).expect(name);
            assert_eq!(arg.get_long(), Some(name.replace('_', "-").as_str()));
            let help = arg.get_help().map(|h| h.to_string()).unwrap_or_default();
            let p = fmch_model::param_info(name).unwrap();
            assert!(help.contains(&p.range_text()) && help.contains("[default: "), "{name}: {help}");
        }
    }

    /// The flag table of docs/simulate.md lists the flags in the order of
    /// the Params fields, with the declared defaults.
    #[test]
    fn the_docs_flag_table_is_the_declaration() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/simulate.md");
        let text = std::fs::read_to_string(&path).unwrap();
        let rows: Vec<Vec<&str>> = text
            .split("### Model parameters")
            .nth(1)
            .and_then(|t| t.split("###").next())
            .unwrap()
            .lines()
            .filter(|l| l.starts_with("| `--"))
            .map(|l| l.split(" | ").map(|c| c.trim_matches(|ch| ch == '|' || ch == ' ')).collect())
            .collect();
        let flags: Vec<String> = rows.iter().map(|r| r[0].trim_matches('`').to_string()).collect();
        let want: Vec<String> = Params::FIELDS.iter().map(|f| format!("--{}", f.replace('_', "-"))).collect();
        assert_eq!(flags, want);
        for (row, field) in rows.iter().zip(Params::FIELDS) {
            if let Some(p) = fmch_model::param_info(field) {
                let default = row[4].split_whitespace().next().unwrap_or("");
                assert_eq!(default, short_default(p.default), "{field}");
            }
        }
    }

    #[test]
    fn parameter_flags_parse_into_params() {
        let cli = Cli::try_parse_from(["t", "--r-h", "0.05", "--psi0", "-0.01", "--hip", "linear", "--k-hip", "150"])
            .unwrap();
        let (p, _) = cli.model.resolve().unwrap();
        assert_eq!((p.r_h, p.psi0, p.hip, p.k_hip, p.c), (0.05, -0.01, HipKind::Linear, 150.0, 0.26));
        let e = Cli::try_parse_from(["t", "--mu", "x"]).unwrap_err().to_string();
        assert!(e.contains("--mu"), "{e}");
        // Help texts: the declaration's doc, unit, range and default.
        assert_eq!(param_help(fmch_model::param_info("m").unwrap()), "Trunk mass m, kg, finite and > 0 [default: 80]");
        assert_eq!(short_default(0.26 * 80.0 * 9.81), "204.048");
        assert_eq!(value_name(fmch_model::param_info("j").unwrap()), "KG_M2");
        assert_eq!(value_name(fmch_model::param_info("mu").unwrap()), "MU");
    }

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
        let args = ModelArgs { params: flags(&[("c", 0.25)]), ..Default::default() };
        let (p, _) = args.resolve_from(&cfg).unwrap();
        assert_eq!((p.mu, p.c, p.k_n), (0.3, 0.25, 40.0));
        let init = InitialArgs { y_h: Some(0.98), ..Default::default() };
        let z = init.resolve_from(&cfg).unwrap();
        assert_eq!((z.y_h, z.vx, z.vy), (0.98, 1.2, 0.0));
    }

    #[test]
    fn invalid_values_are_user_errors_naming_the_range() {
        let args = ModelArgs { params: flags(&[("mu", 1.5)]), ..Default::default() };
        let e = args.resolve().unwrap_err();
        assert_eq!(crate::error::exit_code(&e), 2);
        let s = e.to_string();
        assert!(s.contains("`mu`") && s.contains("[0, 1]") && s.contains("--mu"), "{s}");
        let args = ModelArgs { rtol: Some(0.5), ..Default::default() };
        let s = args.resolve().unwrap_err().to_string();
        assert!(s.contains("integrator.rtol") && s.contains("(0, 0.1]") && s.contains("--rtol"), "{s}");
    }
}
