//! `fmch simulate`: walk the model for a number of steps, print a per-step
//! table, and optionally write the sampled trajectory to Parquet and draw
//! the paper's Fig. 3 (hip torques over a gait cycle, trunk angle).

use crate::args::{InitialArgs, ModelArgs};
use crate::error::user;
use crate::output::json_num as num;
use crate::{output, plot};
use clap::Args;
use fmch_model::{
    FailureReason, HipKind, LegKind, Model, NoObserver, Params, Phase, SectionState, SimOptions, TrajectoryRecorder,
    Walk, walk,
};
use std::f64::consts::FRAC_PI_2;
use std::fmt::Write as _;
use std::path::PathBuf;

/// Arguments of `fmch simulate`.
#[derive(Debug, Clone, Args)]
pub struct SimulateArgs {
    /// Model parameters, options and the config file.
    #[command(flatten)]
    pub model: ModelArgs,
    /// Initial section state.
    #[command(flatten)]
    pub initial: InitialArgs,
    /// Number of steps (mid-stance to the next mid-stance) to walk, 1 to 100000
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    pub steps: u64,
    /// Write the sampled trajectory to this Parquet file (written atomically)
    #[arg(long, value_name = "FILE.parquet")]
    pub out: Option<PathBuf>,
    /// Sampling interval of the trajectory for --out and --plot, s, in [1e-5, 1]
    /// (phase boundaries are always sampled too)
    #[arg(long, value_name = "S", default_value_t = 0.001, allow_hyphen_values = true)]
    pub dt: f64,
    /// Draw hip torques over the last complete gait cycle and the trunk angle
    /// over the whole walk to this PNG file (the paper's Fig. 3)
    #[arg(long, value_name = "FILE.png")]
    pub plot: Option<PathBuf>,
    /// Print JSON lines instead of the text table: one object per step
    /// (`"type": "step"`), then one `"type": "summary"` object with the
    /// parameters, options and initial state the walk ran with, the outcome
    /// and the integrator's work
    #[arg(long)]
    pub json: bool,
}

/// Everything a walk was run with, for output metadata.
#[derive(Debug, Clone, Copy)]
pub struct RunSetup {
    /// Validated model parameters.
    pub params: Params,
    /// Validated options.
    pub opts: SimOptions,
    /// Initial section state.
    pub z0: SectionState,
    /// Steps requested.
    pub steps: usize,
    /// Trajectory sampling interval, s.
    pub dt: f64,
}

/// Runs `fmch simulate`.
pub fn run(args: SimulateArgs) -> anyhow::Result<()> {
    let (params, opts, z0) = args.model.resolve_with_initial(&args.initial)?;
    if !(args.dt.is_finite() && (1e-5..=1.0).contains(&args.dt)) {
        return Err(user(format!("invalid value for --dt: {} s; must be in [1e-5, 1]", args.dt)));
    }
    if let Some(path) = &args.out {
        output::check_output_path(path, "--out", &["parquet", "pq"])?;
    }
    if let Some(path) = &args.plot {
        output::check_output_path(path, "--plot", &["png"])?;
    }
    // The range of --steps is enforced by clap.
    let steps = usize::try_from(args.steps).unwrap_or(usize::MAX);
    let setup = RunSetup { params, opts, z0, steps, dt: args.dt };

    let record = args.out.is_some() || args.plot.is_some();
    let mut recorder = TrajectoryRecorder::new(Model::new(&params), args.dt);
    let result = if record {
        walk(&params, &opts, &z0, steps, &mut recorder)
    } else {
        walk(&params, &opts, &z0, steps, &mut NoObserver)
    };
    let w = result.map_err(|e| user(format!("invalid input: {e}")))?;

    if args.json {
        output::print_stdout(&json_lines(&setup, &w)?);
    } else {
        output::print_stdout(&report(&setup, &w));
    }

    if let Some(path) = &args.out {
        output::write_trajectory_parquet(path, &setup, &w, &recorder.points)?;
        eprintln!("wrote {} trajectory rows to {}", recorder.points.len(), path.display());
    }
    if let Some(path) = &args.plot {
        plot::draw_fig3(path, &setup, &w, &recorder.points)?;
        eprintln!("wrote plot to {}", path.display());
    }
    Ok(())
}

/// The controller and its active parameters, e.g. `fmch (c = 0.26 m, psi0 = 0 rad)`.
pub fn describe_controller(p: &Params) -> String {
    let hip = match p.hip {
        HipKind::Fmch => format!("fmch (c = {} m, psi0 = {} rad)", p.c, p.psi0),
        HipKind::FmchGeneral => {
            format!("fmch-general (k0 = {} N m/rad, F_n = {} N, psi0 = {} rad)", p.k0, p.f_n, p.psi0)
        }
        HipKind::Linear => format!("linear (k_hip = {} N m/rad, psi0 = {} rad)", p.k_hip, p.psi0),
        HipKind::Vpp => format!("vpp (r_vpp = {} m, gamma = {} rad)", p.r_vpp, p.gamma),
        HipKind::None => "none".to_string(),
    };
    let leg = match p.leg {
        LegKind::Vbla => format!("vbla (mu = {})", p.mu),
        LegKind::FixedAngle => format!("fixed-angle (alpha0 = {} rad)", p.alpha0),
    };
    format!("hip {hip}, leg {leg}")
}

/// A sentence on what a failure means.
pub fn describe_failure(r: FailureReason) -> &'static str {
    match r {
        FailureReason::SwingFootBelowGround => "at mid-stance the swing foot is already below the ground",
        FailureReason::Flight => "the stance leg lost ground contact in single support",
        FailureReason::LeadingLegLiftoff => "the leading leg lifted off in double support",
        FailureReason::Fell => "the hip fell below the height limit",
        FailureReason::TrunkOutOfRange => "the trunk left the allowed range around upright",
        FailureReason::Stalled => "the forward speed reached zero",
        FailureReason::NoMidStance => "no mid-stance within the step time limit",
        FailureReason::MidStanceInDoubleSupport => "the hip passed the leading foot before the trailing leg took off",
        FailureReason::InvalidState => "the section state is not finite",
        FailureReason::IntegratorFailure => "the integrator gave up",
        FailureReason::NonFinite => "the state or the vector field became NaN or infinite",
        FailureReason::Grazing => "an event is grazing: the step map's Jacobian is unbounded there",
    }
}

/// The phase's name in output tables.
pub fn phase_name(p: Phase) -> &'static str {
    match p {
        Phase::SingleSupportA => "single_support_a",
        Phase::DoubleSupport => "double_support",
        Phase::SingleSupportB => "single_support_b",
    }
}

fn state_json(z: &SectionState) -> serde_json::Value {
    serde_json::json!({ "y_h": num(z.y_h), "vx": num(z.vx), "vy": num(z.vy), "phi": num(z.phi), "dphi": num(z.dphi) })
}

/// `fmch simulate --json`: one line per step (its index, start time and
/// foot, the step's metrics and events, the next mid-stance state), then a
/// summary line with everything the walk ran with and how it ended.
pub fn json_lines(setup: &RunSetup, w: &Walk) -> anyhow::Result<String> {
    let mut s = String::new();
    for r in &w.steps {
        let mut v = serde_json::json!({
            "type": "step",
            "step": r.index,
            "t_start": num(r.t_start),
            "foot_start": num(r.foot_start),
            "t_touchdown": num(r.step.events.t_td),
            "t_takeoff": num(r.step.events.t_to),
            "t_end": num(r.step.events.t_end),
            "next": state_json(&r.step.next),
        });
        let metrics = serde_json::to_value(r.metrics)?;
        if let (Some(o), Some(m)) = (v.as_object_mut(), metrics.as_object()) {
            for (k, x) in m {
                o.insert(k.clone(), x.as_f64().map_or(serde_json::Value::Null, num));
            }
        }
        let _ = writeln!(s, "{}", serde_json::to_string(&v)?);
    }
    let failure = w.failure.as_ref().map(|(index, f)| {
        serde_json::json!({
            "step": index,
            "reason": f.reason.name(),
            "phase": phase_name(f.phase),
            "t": num(f.t),
            "integrator_error": f.integrator_error.as_ref().map(|e| e.to_string()),
        })
    });
    let summary = serde_json::json!({
        "type": "summary",
        "tool_version": env!("CARGO_PKG_VERSION"),
        "params": setup.params,
        "options": setup.opts,
        "initial": state_json(&setup.z0),
        "steps_requested": setup.steps,
        "steps_completed": w.steps.len(),
        "outcome": if w.failure.is_some() { "failed" } else { "completed" },
        "failure": failure,
        "last": w.steps.last().map(|r| state_json(&r.step.next)),
        "stats": w.stats,
    });
    let _ = writeln!(s, "{}", serde_json::to_string(&summary)?);
    Ok(s)
}

/// The text `fmch simulate` prints: a header, one row per step, the
/// outcome and the integrator's work.
pub fn report(setup: &RunSetup, w: &Walk) -> String {
    let p = &setup.params;
    let z = &setup.z0;
    let mut s = String::new();
    let _ = writeln!(s, "fmch simulate {}: {}", env!("CARGO_PKG_VERSION"), describe_controller(p));
    let _ = writeln!(
        s,
        "body: m = {} kg, J = {} kg m^2, r_h = {} m, l0 = {} m, k_N = {} (K = {:.1} N/m), g = {} m/s^2",
        p.m,
        p.j,
        p.r_h,
        p.l0,
        p.k_n,
        p.leg_stiffness(),
        p.g
    );
    let _ = writeln!(
        s,
        "initial mid-stance state: y_h = {} m, vx = {} m/s, vy = {} m/s, phi = {:.6} rad, dphi = {} rad/s; {} steps requested",
        z.y_h, z.vx, z.vy, z.phi, z.dphi, setup.steps
    );
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "{:>5} {:>9} {:>10} {:>9} {:>7} {:>11} {:>10} {:>15} {:>15} {:>15} {:>12}",
        "step",
        "t [s]",
        "length [m]",
        "time [s]",
        "DS [%]",
        "speed [m/s]",
        "F_max [N]",
        "|tau|_max [N m]",
        "trunk min [deg]",
        "trunk max [deg]",
        "hip work [J]"
    );
    for r in &w.steps {
        let m = &r.metrics;
        let _ = writeln!(
            s,
            "{:>5} {:>9.4} {:>10.4} {:>9.4} {:>7.2} {:>11.4} {:>10.1} {:>15.3} {:>15.4} {:>15.4} {:>12.4}",
            r.index,
            r.t_start,
            m.step_length,
            m.step_time,
            100.0 * m.ds_fraction,
            m.mean_speed,
            m.peak_force_a.max(m.peak_force_b),
            m.peak_torque_total,
            (m.phi_min - FRAC_PI_2).to_degrees(),
            (m.phi_max - FRAC_PI_2).to_degrees(),
            m.hip_work
        );
    }
    let _ = writeln!(s);
    match &w.failure {
        Some((index, f)) => {
            let t0 = w.steps.last().map_or(0.0, |r| r.t_start + r.metrics.step_time);
            let _ = write!(
                s,
                "stopped: step {index} failed in {} at t = {:.4} s: {} ({})",
                phase_name(f.phase),
                t0 + f.t,
                f.reason,
                describe_failure(f.reason)
            );
            if let Some(e) = &f.integrator_error {
                let _ = write!(s, ": {e}");
            }
            let _ = writeln!(s, "; {} of {} steps completed", w.steps.len(), setup.steps);
        }
        None => {
            let _ = writeln!(s, "completed all {} steps without failure", w.steps.len());
        }
    }
    if let Some(last) = w.steps.last() {
        let n = &last.step.next;
        let _ = writeln!(
            s,
            "last mid-stance state: y_h = {:.6} m, vx = {:.6} m/s, vy = {:.3e} m/s, phi - pi/2 = {:.3e} rad, dphi = {:.3e} rad/s",
            n.y_h,
            n.vx,
            n.vy,
            n.phi - FRAC_PI_2,
            n.dphi
        );
    }
    let st = &w.stats;
    let _ = writeln!(
        s,
        "integrator: {} accepted steps, {} rejected, {} right-hand-side evaluations, {} event evaluations",
        st.accepted, st.rejected, st.rhs_evals, st.event_evals
    );
    s
}
