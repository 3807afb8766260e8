//! `fmch simulate`: walk the model for a number of steps, print a per-step
//! table, and optionally write the sampled trajectory to Parquet and draw
//! the paper's Fig. 3 (hip torques over a gait cycle, trunk angle).

use crate::args::{InitialArgs, ModelArgs};
use crate::error::user;
use crate::output::json_num as num;
use crate::{fixed, output, plot};
use anyhow::Context as _;
use clap::Args;
use fmch_model::{
    FailureReason, HipKind, LegKind, Model, NoObserver, Params, Phase, SectionState, SimOptions, StepContext,
    TrajectoryRecorder, Walk, WalkObserver, walk_pipelined,
};
use fmch_sweep::output::ParquetStream;
use fmch_sweep::rows::Row as _;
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

    let invalid = |e: fmch_model::ParamError| user(format!("invalid input: {e}"));
    let plot = args.plot.is_some();
    let (w, rows, points) = match &args.out {
        // The walk runs inside the atomic write: its samples go to the file
        // in row groups as they come, and the walk's outcome goes into the
        // footer's metadata at the end.
        Some(path) => {
            let mut result = None;
            output::write_atomically(path, |tmp| {
                let mut stream =
                    ParquetStream::create(tmp, output::TrajectoryRow::schema(), vec![]).map_err(anyhow::Error::new)?;
                let mut sink = TrajectorySink::new(Model::new(&params), &setup, plot, Some(&mut stream));
                let w = walk_pipelined(&params, &opts, &z0, steps, &mut sink).map_err(invalid)?;
                sink.drain(true);
                if let Some(e) = sink.error.take() {
                    return Err(e);
                }
                let points = sink.plot_points();
                drop(sink);
                let rows = stream.rows();
                stream.finish(output::run_metadata(&setup, &w)?).map_err(anyhow::Error::new)?;
                result = Some((w, rows, points));
                Ok(())
            })
            .with_context(|| format!("writing `{}`", path.display()))?;
            result.ok_or_else(|| anyhow::anyhow!("the walk did not run"))?
        }
        None if plot => {
            let mut sink = TrajectorySink::new(Model::new(&params), &setup, true, None);
            let w = walk_pipelined(&params, &opts, &z0, steps, &mut sink).map_err(invalid)?;
            sink.drain(true);
            let points = sink.plot_points();
            (w, 0, points)
        }
        None => (walk_pipelined(&params, &opts, &z0, steps, &mut NoObserver).map_err(invalid)?, 0, vec![]),
    };

    if args.json {
        output::print_stdout(&json_lines(&setup, &w)?);
    } else {
        output::print_stdout(&report(&setup, &w));
    }

    if let Some(path) = &args.out {
        eprintln!("wrote {rows} trajectory rows to {}", path.display());
    }
    if let Some(path) = &args.plot {
        plot::draw_fig3(path, &setup, &w, &points)?;
        eprintln!("wrote plot to {}", path.display());
    }
    Ok(())
}

/// Bytes per trajectory row in the Parquet file (snappy), measured on
/// Table II walks (2000 steps at --dt 0.001: 486,275 rows, 87.9 MB): for the
/// size announced before a long write.
const BYTES_PER_ROW: f64 = 181.0;
/// Files expected above this size are announced on stderr.
const ANNOUNCE_BYTES: f64 = 100e6;
/// Trajectory samples buffered before they are written as a batch.
const CHUNK_ROWS: usize = 1 << 16;
/// Most samples the plot keeps of the walk before its last steps (the
/// trunk-angle panel); older samples are thinned to stay below it.
const PLOT_KEEP: usize = 100_000;
/// Steps at the end of the walk the plot keeps at full resolution (the
/// torque panel's gait cycle).
const PLOT_TAIL_STEPS: usize = 4;

/// A [`WalkObserver`] that samples the trajectory ([`TrajectoryRecorder`])
/// and, every [`CHUNK_ROWS`] samples, writes them to the Parquet stream and
/// keeps what the plot needs: the last [`PLOT_TAIL_STEPS`] steps in full
/// and a thinned record of the rest. Memory stays bounded however long the
/// walk (`fmch simulate --steps 100000 --out` held every sample before).
struct TrajectorySink<'a> {
    rec: TrajectoryRecorder,
    out: Option<&'a mut ParquetStream>,
    plot: bool,
    /// Thinned samples before the tail: every `stride`-th.
    early: Vec<fmch_model::TrajectoryPoint>,
    stride: usize,
    seen: usize,
    tail: std::collections::VecDeque<fmch_model::TrajectoryPoint>,
    error: Option<anyhow::Error>,
    steps: usize,
    dt: f64,
    announced: bool,
}

impl<'a> TrajectorySink<'a> {
    fn new(model: Model, setup: &RunSetup, plot: bool, out: Option<&'a mut ParquetStream>) -> Self {
        Self {
            rec: TrajectoryRecorder::new(model, setup.dt),
            out,
            plot,
            early: Vec::new(),
            stride: 1,
            seen: 0,
            tail: Default::default(),
            error: None,
            steps: setup.steps,
            dt: setup.dt,
            announced: false,
        }
    }

    /// After the first step: says how large the file will be when that is
    /// more than [`ANNOUNCE_BYTES`].
    fn announce(&mut self, first_step_rows: usize) {
        self.announced = true;
        if self.out.is_none() {
            return;
        }
        let rows = first_step_rows as f64 * self.steps as f64;
        let bytes = rows * BYTES_PER_ROW;
        if bytes > ANNOUNCE_BYTES {
            eprintln!(
                "simulate: --out will hold about {:.3e} rows, about {:.1} GB ({} steps sampled every {} s); a larger \
                 --dt writes fewer",
                rows,
                bytes / 1e9,
                self.steps,
                self.dt
            );
        }
    }

    /// Writes the buffered samples (all of them when `all`, else when a
    /// chunk is full) and moves them into the plot's record.
    fn drain(&mut self, all: bool) {
        if !all && self.rec.points.len() < CHUNK_ROWS {
            return;
        }
        let points = std::mem::take(&mut self.rec.points);
        if points.is_empty() {
            return;
        }
        if let (Some(out), None) = (self.out.as_deref_mut(), &self.error) {
            let r = output::trajectory_batch(&points).and_then(|b| out.write(&b).map_err(anyhow::Error::new));
            if let Err(e) = r {
                self.error = Some(e);
            }
        }
        if self.plot {
            let last_step = points.last().map_or(0, |p| p.step);
            self.tail.extend(points);
            while self.tail.front().is_some_and(|p| p.step + PLOT_TAIL_STEPS <= last_step) {
                let Some(p) = self.tail.pop_front() else { break };
                if self.seen.is_multiple_of(self.stride) {
                    self.early.push(p);
                }
                self.seen += 1;
                if self.early.len() >= PLOT_KEEP {
                    // Thin the record to every other sample and take every
                    // second one from now on.
                    let mut k = 0;
                    self.early.retain(|_| {
                        k += 1;
                        k % 2 == 1
                    });
                    self.stride *= 2;
                }
            }
        }
    }

    /// The samples the plot draws, in time order.
    fn plot_points(&self) -> Vec<fmch_model::TrajectoryPoint> {
        self.early.iter().chain(self.tail.iter()).copied().collect()
    }
}

impl WalkObserver for TrajectorySink<'_> {
    fn phase_start(
        &mut self,
        ctx: &StepContext,
        phase: Phase,
        feet: [Option<f64>; 2],
        t: f64,
        q: &fmch_model::Body<f64>,
    ) {
        if !self.announced && ctx.index == 1 {
            let rows = self.rec.points.len();
            self.announce(rows);
        }
        self.rec.phase_start(ctx, phase, feet, t, q);
    }
    fn segment(&mut self, ctx: &StepContext, phase: Phase, feet: [Option<f64>; 2], seg: &fmch_model::Segment<6>) {
        self.rec.segment(ctx, phase, feet, seg);
        self.drain(false);
    }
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
    // The rows as bytes, checked as UTF-8 once (they are ASCII).
    let mut rows = Vec::with_capacity(w.steps.len() * 130);
    for r in &w.steps {
        let m = &r.metrics;
        fixed::push_uint(&mut rows, r.index as u64, 5);
        // (value, width, decimals) of each column after the step number.
        let columns = [
            (r.t_start, 9, 4),
            (m.step_length, 10, 4),
            (m.step_time, 9, 4),
            (100.0 * m.ds_fraction, 7, 2),
            (m.mean_speed, 11, 4),
            (m.peak_force_a.max(m.peak_force_b), 10, 1),
            (m.peak_torque_total, 15, 3),
            ((m.phi_min - FRAC_PI_2).to_degrees(), 15, 4),
            ((m.phi_max - FRAC_PI_2).to_degrees(), 15, 4),
            (m.hip_work, 12, 4),
        ];
        for (x, width, prec) in columns {
            rows.push(b' ');
            fixed::push_fixed(&mut rows, x, width, prec);
        }
        rows.push(b'\n');
    }
    // `str::from_utf8` checks ASCII a word at a time (`from_utf8_lossy`
    // went byte by byte).
    match std::str::from_utf8(&rows) {
        Ok(t) => s.push_str(t),
        Err(_) => s.push_str(&String::from_utf8_lossy(&rows)),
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
