//! The paper's Fig. 3: hip torques of both legs and their sum over one gait
//! cycle, and the trunk angle over the whole walk.
//!
//! The font is embedded (`assets/fonts/DejaVuSans.ttf`) and registered with
//! plotters' `ab_glyph` backend, so no system font library is needed.

use crate::output::write_atomically;
use crate::simulate::{RunSetup, describe_controller};
use anyhow::anyhow;
use fmch_model::{Phase, TrajectoryPoint, Walk};
use plotters::prelude::*;
use std::f64::consts::FRAC_PI_2;
use std::path::Path;

/// DejaVu Sans, registered as plotters' `sans-serif` family.
static FONT: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");
pub const FONT_NAME: &str = "sans-serif";

/// The samples `(t, f(p))` as a line, or, with more than 4 samples per
/// bin of `bins` equal time bins, each bin's minimum and maximum in time
/// order (the line then covers the range of every bin, as drawing all
/// samples would, with 2 points per bin).
fn trunk_envelope(
    points: &[TrajectoryPoint],
    t0: f64,
    t1: f64,
    bins: usize,
    f: &dyn Fn(&TrajectoryPoint) -> f64,
) -> Vec<(f64, f64)> {
    if points.len() <= 4 * bins || t1 <= t0 {
        return points.iter().map(|p| (p.t, f(p))).collect();
    }
    let w = (t1 - t0) / bins as f64;
    let mut out = Vec::with_capacity(2 * bins);
    let mut i = 0;
    while i < points.len() {
        let b = (((points[i].t - t0) / w) as usize).min(bins - 1);
        let (mut lo, mut hi) = ((points[i].t, f(&points[i])), (points[i].t, f(&points[i])));
        while i < points.len() && (((points[i].t - t0) / w) as usize).min(bins - 1) == b {
            let v = f(&points[i]);
            if v < lo.1 {
                lo = (points[i].t, v);
            }
            if v > hi.1 {
                hi = (points[i].t, v);
            }
            i += 1;
        }
        if lo.0 <= hi.0 {
            out.extend([lo, hi]);
        } else {
            out.extend([hi, lo]);
        }
    }
    out
}

/// Registers the embedded font (idempotent).
pub fn register_font() -> anyhow::Result<()> {
    plotters::style::register_font(FONT_NAME, FontStyle::Normal, FONT)
        .map_err(|_| anyhow!("the embedded font is not a valid TrueType font"))
}

/// The time window of the torque panel.
#[derive(Debug, Clone, PartialEq)]
pub struct CycleWindow {
    /// Start (a touchdown, or the first sample), s.
    pub t0: f64,
    /// End (exclusive: the next touchdown of the same leg, or the last
    /// sample), s.
    pub t1: f64,
    /// Whether samples at `t1` belong to the window (no next touchdown).
    pub include_end: bool,
    /// Human-readable description for the panel title.
    pub label: String,
}

/// Touchdowns as `(time, global leg 0 or 1)`, from the events the model
/// returns with each completed step. In step `k` the leg touching down is
/// leg `(k + 1) % 2` (leg A of step `k` is `k % 2`).
fn touchdowns(w: &Walk) -> Vec<(f64, usize)> {
    w.steps.iter().map(|r| (r.t_start + r.step.events.t_td, (r.index + 1) % 2)).collect()
}

/// The last complete gait cycle (touchdown of a leg to just before its next
/// touchdown), preferring cycles that start with leg 1; with fewer than two
/// touchdowns of one leg, from the first touchdown (or the first sample) to
/// the end. `None` without samples.
pub fn cycle_window(w: &Walk, points: &[TrajectoryPoint]) -> Option<CycleWindow> {
    let first = points.first()?;
    let last = points.last()?;
    let tds = touchdowns(w);
    let step_of = |t: f64| w.steps.iter().rev().find(|r| r.t_start <= t).map_or(0, |r| r.index);
    let pair = |leg: Option<usize>| {
        tds.windows(3).rev().find(|x| x[0].1 == x[2].1 && leg.is_none_or(|l| x[0].1 == l)).map(|x| (x[0], x[2]))
    };
    if let Some(((t0, leg), (t1, _))) = pair(Some(0)).or_else(|| pair(None)) {
        return Some(CycleWindow {
            t0,
            t1,
            include_end: false,
            label: format!(
                "gait cycle from touchdown of leg {} (step {}, t = {:.3} s) to its next touchdown",
                leg + 1,
                step_of(t0),
                t0
            ),
        });
    }
    if let Some(&(t0, leg)) = tds.first() {
        return Some(CycleWindow {
            t0,
            t1: last.t,
            include_end: true,
            label: format!("from touchdown of leg {} (t = {:.3} s) to the end: no complete gait cycle", leg + 1, t0),
        });
    }
    Some(CycleWindow {
        t0: first.t,
        t1: last.t,
        include_end: true,
        label: "whole walk: no touchdown reached".to_string(),
    })
}

/// An axis tick label: no `-0`, no float noise.
pub fn tick(v: f64) -> String {
    let r = (v * 1e6).round() / 1e6;
    format!("{}", if r == 0.0 { 0.0 } else { r })
}

/// `[lo, hi]` of finite values with 5 % padding (and a minimum width).
pub fn padded_range(values: impl Iterator<Item = f64>, min_width: f64) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (-min_width, min_width);
    }
    let mid = 0.5 * (lo + hi);
    let half = (0.5 * (hi - lo)).max(0.5 * min_width) * 1.05;
    (mid - half, mid + half)
}

/// Draws Fig. 3 to `path` (PNG, written atomically).
pub fn draw_fig3(path: &Path, setup: &RunSetup, w: &Walk, points: &[TrajectoryPoint]) -> anyhow::Result<()> {
    register_font()?;
    write_atomically(path, |tmp| draw_to(tmp, setup, w, points))
        .map_err(|e| anyhow!("writing plot `{}`: {e:#}", path.display()))
}

fn draw_to(file: &Path, setup: &RunSetup, w: &Walk, points: &[TrajectoryPoint]) -> anyhow::Result<()> {
    let e = |err: &dyn std::fmt::Display| anyhow!("{err}");
    let root = BitMapBackend::new(file, (1100, 900)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let (header, body) = root.split_vertically(40);
    let subtitle = match &w.failure {
        Some((i, f)) => format!("{}; walk stopped in step {i}: {}", describe_controller(&setup.params), f.reason),
        None => format!("{}; {} steps", describe_controller(&setup.params), w.steps.len()),
    };
    header.titled(&subtitle, (FONT_NAME, 17)).map_err(|x| e(&x))?;
    let (top, bottom) = body.split_vertically(470);

    let Some(win) = cycle_window(w, points) else {
        top.titled("no trajectory: the walk failed before its first phase", (FONT_NAME, 20)).map_err(|x| e(&x))?;
        root.present().map_err(|x| e(&x))?;
        return Ok(());
    };

    // Panel 1: hip torques over the cycle, time from its start.
    let cycle: Vec<&TrajectoryPoint> =
        points.iter().filter(|p| p.t >= win.t0 && (p.t < win.t1 || (win.include_end && p.t <= win.t1))).collect();
    let total = |p: &TrajectoryPoint| p.legs[0].torque + p.legs[1].torque;
    let (ylo, yhi) = padded_range(cycle.iter().flat_map(|p| [p.legs[0].torque, p.legs[1].torque, total(p)]), 1.0);
    // Headroom for the legend.
    let yhi = yhi + 0.22 * (yhi - ylo);
    let span = (win.t1 - win.t0).max(1e-3);
    let mut chart = ChartBuilder::on(&top)
        .caption(format!("Hip torque: {}", win.label), (FONT_NAME, 18))
        .margin(12)
        .x_label_area_size(48)
        .y_label_area_size(72)
        .build_cartesian_2d(0.0..span, ylo..yhi)
        .map_err(|x| e(&x))?;
    chart
        .configure_mesh()
        .x_desc("time since the cycle's first touchdown [s]")
        .y_desc("hip torque on the trunk [N m]")
        .label_style((FONT_NAME, 14))
        .axis_desc_style((FONT_NAME, 16))
        .max_light_lines(1)
        .light_line_style(RGBColor(242, 242, 242))
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&|v| tick(*v))
        .draw()
        .map_err(|x| e(&x))?;
    // Shade double support.
    let ds_color = RGBColor(215, 225, 240);
    let mut ds_runs: Vec<(f64, f64)> = Vec::new();
    let mut in_ds = false;
    for p in &cycle {
        let t = p.t - win.t0;
        if p.phase == Phase::DoubleSupport {
            match ds_runs.last_mut() {
                Some(run) if in_ds => run.1 = t,
                _ => ds_runs.push((t, t)),
            }
            in_ds = true;
        } else {
            in_ds = false;
        }
    }
    let ds_series = chart
        .draw_series(ds_runs.iter().map(|&(a, b)| Rectangle::new([(a, ylo), (b, yhi)], ds_color.filled())))
        .map_err(|x| e(&x))?;
    if !ds_runs.is_empty() {
        ds_series
            .label("double support")
            .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 20, y + 6)], ds_color.filled()));
    }
    let zero = PathElement::new(vec![(0.0, 0.0), (span, 0.0)], BLACK.mix(0.4));
    chart.draw_series(std::iter::once(zero)).map_err(|x| e(&x))?;
    let leg1 = RGBColor(31, 119, 180);
    let leg2 = RGBColor(214, 39, 40);
    for (name, color, width, f) in [
        ("leg 1", leg1, 2, (|p: &TrajectoryPoint| p.legs[0].torque) as fn(&TrajectoryPoint) -> f64),
        ("leg 2", leg2, 2, |p: &TrajectoryPoint| p.legs[1].torque),
        ("total", BLACK, 3, |p: &TrajectoryPoint| p.legs[0].torque + p.legs[1].torque),
    ] {
        let style = color.stroke_width(width);
        chart
            .draw_series(LineSeries::new(cycle.iter().map(|p| (p.t - win.t0, f(p))), style))
            .map_err(|x| e(&x))?
            .label(name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], style));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.5))
        .label_font((FONT_NAME, 14))
        .draw()
        .map_err(|x| e(&x))?;

    // Panel 2: trunk angle over the whole walk.
    let trunk = |p: &TrajectoryPoint| (p.q.phi - FRAC_PI_2).to_degrees();
    let (t_first, t_last) = (points[0].t, points[points.len() - 1].t);
    let (plo, phi_hi) = padded_range(points.iter().map(trunk), 0.02);
    let phi_hi = phi_hi + 0.22 * (phi_hi - plo);
    let mut chart = ChartBuilder::on(&bottom)
        .caption("Trunk angle over the walk", (FONT_NAME, 18))
        .margin(12)
        .x_label_area_size(48)
        .y_label_area_size(72)
        .build_cartesian_2d(t_first..t_last.max(t_first + 1e-3), plo..phi_hi)
        .map_err(|x| e(&x))?;
    chart
        .configure_mesh()
        .x_desc("time [s]")
        .y_desc("trunk angle phi - 90° [deg] (+ = leaning back)")
        .label_style((FONT_NAME, 14))
        .axis_desc_style((FONT_NAME, 16))
        .max_light_lines(1)
        .light_line_style(RGBColor(242, 242, 242))
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&|v| tick(*v))
        .draw()
        .map_err(|x| e(&x))?;
    let band = RGBColor(255, 236, 200);
    chart
        .draw_series(std::iter::once(Rectangle::new([(win.t0, plo), (win.t1, phi_hi)], band.filled())))
        .map_err(|x| e(&x))?
        .label("cycle shown above")
        .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 20, y + 6)], band.filled()));
    // Many samples per pixel column: draw each column's range (a thick
    // line's joins overshoot at the sharp turns of a dense zigzag).
    let line = trunk_envelope(points, t_first, t_last, 1000, &trunk);
    let width = if line.len() < points.len() { 1 } else { 2 };
    chart
        .draw_series(LineSeries::new(line, BLACK.stroke_width(width)))
        .map_err(|x| e(&x))?
        .label("trunk angle")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.5))
        .label_font((FONT_NAME, 14))
        .draw()
        .map_err(|x| e(&x))?;
    root.present().map_err(|x| e(&x))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use fmch_model::{Model, Params, SectionState, SimOptions, TrajectoryRecorder, walk};

    #[test]
    fn cycle_is_the_last_stride_from_a_touchdown_of_leg_1() {
        let p = Params::default();
        let mut rec = TrajectoryRecorder::new(Model::new(&p), 1e-3);
        let w = walk(&p, &SimOptions::default(), &SectionState::default(), 7, &mut rec).unwrap();
        assert_eq!(w.steps.len(), 7);
        let win = cycle_window(&w, &rec.points).unwrap();
        assert!(!win.include_end);
        // Leg 1 (index 0) touches down in odd steps; with steps 0..=6 the
        // last stride is from the touchdown in step 3 to the one in step 5.
        let td = |k: usize| w.steps[k].t_start + w.steps[k].step.events.t_td;
        assert!((win.t0 - td(3)).abs() < 1e-12, "{} vs {}", win.t0, td(3));
        assert!((win.t1 - td(5)).abs() < 1e-12, "{} vs {}", win.t1, td(5));
        assert!(win.label.contains("leg 1"), "{}", win.label);
        // Independently, the sampled trajectory: phase boundaries are
        // sampled, so double support begins with a sample at t0.
        // (the boundary appears as the last sample of single support and
        // the first of double support, both at t0).
        let i = rec.points.iter().position(|q| q.t >= win.t0 - 1e-12 && q.phase == Phase::DoubleSupport).unwrap();
        assert!((rec.points[i].t - win.t0).abs() < 1e-12, "{} vs {}", rec.points[i].t, win.t0);
        assert_ne!(rec.points[i - 1].phase, Phase::DoubleSupport);
    }

    #[test]
    fn short_walk_falls_back_to_first_touchdown() {
        let p = Params::default();
        let mut rec = TrajectoryRecorder::new(Model::new(&p), 1e-3);
        let w = walk(&p, &SimOptions::default(), &SectionState::default(), 1, &mut rec).unwrap();
        let win = cycle_window(&w, &rec.points).unwrap();
        assert!(win.include_end);
        assert!((win.t0 - w.steps[0].step.events.t_td).abs() < 1e-12);
        assert_eq!(cycle_window(&w, &[]), None);
    }

    #[test]
    fn tick_labels_have_no_negative_zero() {
        assert_eq!(tick(-1e-17), "0");
        assert_eq!(tick(0.1 + 0.2), "0.3");
        assert_eq!(tick(-2.5), "-2.5");
    }
}
