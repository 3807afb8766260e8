//! The figures of `fmch vpp-fit --plot DIR`, after the paper's:
//!
//! * `tau_over_f.png` (Fig. 4): `tau / F` against `psi`, the samples and
//!   the fitted FMCH line of every group;
//! * `hip_torque.png` (Fig. 6): measured and FMCH-predicted hip torque
//!   (`c F (psi - psi0)`, eq. 12), normalised to `m g l_mean` when the body
//!   mass is known, over each single-support phase (0–100 %);
//! * `grf_rays.png` (Fig. 7): the GRF as rays from the centre of pressure
//!   in the trunk frame (CoM at the origin, trunk axis up), with the CoM,
//!   the hip and the estimated VPP (and the true one of a simulated VPP
//!   walk).
//!
//! The font is the CLI's embedded one ([`crate::plot::register_font`]).

use super::{GroupFit, Truth, group_label};
use crate::output::write_atomically;
use crate::plot::{FONT_NAME as FONT, padded_range as padded, register_font, tick};
use anyhow::anyhow;
use fmch_sweep::vpp::{self, Sample};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// At most this many groups get a panel in Figs. 6 and 7.
const MAX_PANELS: usize = 12;

/// A point of a chart.
type Pt = (f64, f64);
/// A figure's drawing function.
type Draw = fn(&Path, &PlotContext) -> anyhow::Result<()>;

/// What the figures need.
pub struct PlotContext<'a> {
    /// Grouping columns.
    pub group_by: &'a [String],
    /// The groups' fits and samples.
    pub fits: &'a [GroupFit],
    /// Hip distance below the CoM, m.
    pub r_h: f64,
    /// Body mass, kg, if known.
    pub mass: Option<f64>,
    /// Gravitational acceleration, m/s^2.
    pub g: f64,
    /// The simulation's truth, if the input is a simulated walk.
    pub truth: Option<Truth>,
}

const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
];

fn e(err: &dyn std::fmt::Display) -> anyhow::Error {
    anyhow!("{err}")
}

/// Every `k`-th index so that at most `max` remain.
fn thin(n: usize, max: usize) -> impl Iterator<Item = usize> {
    let k = n.div_ceil(max.max(1)).max(1);
    (0..n).step_by(k)
}

/// Draws all three figures into `dir`; returns the files written.
pub fn draw_all(dir: &Path, ctx: &PlotContext) -> anyhow::Result<Vec<PathBuf>> {
    register_font()?;
    if ctx.fits.len() > MAX_PANELS {
        eprintln!(
            "note: {} groups; Figs. 6 and 7 show the first {MAX_PANELS} (Fig. 4 and the table have all)",
            ctx.fits.len()
        );
    }
    let figs: [(&str, Draw); 3] = [("tau_over_f.png", fig4), ("hip_torque.png", fig6), ("grf_rays.png", fig7)];
    let mut out = Vec::new();
    for (name, draw) in figs {
        let path = dir.join(name);
        write_atomically(&path, |tmp| draw(tmp, ctx))
            .map_err(|x| anyhow!("writing plot `{}`: {x:#}", path.display()))?;
        out.push(path);
    }
    Ok(out)
}

fn short_label(ctx: &PlotContext, f: &GroupFit) -> String {
    if ctx.group_by.is_empty() { String::new() } else { format!("{}: ", group_label(ctx.group_by, &f.key)) }
}

/// Fig. 4: tau / F against psi with the fitted lines.
fn fig4(file: &Path, ctx: &PlotContext) -> anyhow::Result<()> {
    let root = BitMapBackend::new(file, (1000, 700)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let all = || ctx.fits.iter().flat_map(|f| f.samples.iter());
    let (xlo, xhi) = padded(all().map(|s| s.psi), 0.02);
    let (ylo, yhi) = padded(all().filter(|s| s.force > 0.0).map(|s| s.tau / s.force), 0.01);
    let yhi = yhi + 0.08 * ctx.fits.len().min(8) as f64 * (yhi - ylo);
    let mut chart = ChartBuilder::on(&root)
        .caption("Hip torque over leg force against hip angle in single support (paper's Fig. 4)", (FONT, 19))
        .margin(14)
        .x_label_area_size(50)
        .y_label_area_size(80)
        .build_cartesian_2d(xlo..xhi, ylo..yhi)
        .map_err(|x| e(&x))?;
    chart
        .configure_mesh()
        .x_desc("hip angle psi [rad]")
        .y_desc("tau / F [m]")
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 16))
        .max_light_lines(1)
        .light_line_style(RGBColor(242, 242, 242))
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&|v| tick(*v))
        .draw()
        .map_err(|x| e(&x))?;
    for (k, f) in ctx.fits.iter().enumerate() {
        let color = PALETTE[k % PALETTE.len()];
        let used: Vec<&Sample> = f.samples.iter().filter(|s| s.force > 0.0 && s.force >= f.est.min_force).collect();
        let pts: Vec<(f64, f64)> = thin(used.len(), 600).map(|i| (used[i].psi, used[i].tau / used[i].force)).collect();
        let series =
            chart.draw_series(pts.iter().map(|&p| Circle::new(p, 2, color.mix(0.55).filled()))).map_err(|x| e(&x))?;
        let label = match (f.est.c, f.est.psi0, f.est.line) {
            (Some(c), Some(p), Some(l)) => format!(
                "{}c = {:.4} m, psi0 = {:.4} rad, r2 = {:.4} (n = {})",
                short_label(ctx, f),
                c.value,
                p.value,
                l.r2,
                f.est.n_samples
            ),
            _ => format!("{}{}", short_label(ctx, f), f.est.status.name()),
        };
        series.label(label).legend(move |(x, y)| Circle::new((x + 10, y), 4, color.filled()));
        if let (Some(line), Some((lo, hi))) = (f.est.line, f.est.psi_range) {
            let pts = (0..=20).map(|i| {
                let x = lo + (hi - lo) * i as f64 / 20.0;
                (x, line.intercept + line.slope * x)
            });
            chart.draw_series(DashedLineSeries::new(pts, 8, 5, BLACK.stroke_width(2))).map_err(|x| e(&x))?;
        }
    }
    let black = BLACK.stroke_width(2);
    chart
        .draw_series(std::iter::once(PathElement::new(vec![(xlo, ylo), (xlo, ylo)], black)))
        .map_err(|x| e(&x))?
        .label("least-squares line, tau/F = c (psi - psi0) (eq. 12)")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], black));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.5))
        .label_font((FONT, 14))
        .draw()
        .map_err(|x| e(&x))?;
    root.present().map_err(|x| e(&x))?;
    Ok(())
}

/// A grid of panels for the first [`MAX_PANELS`] groups.
fn panels<'a>(root: &DrawingArea<BitMapBackend<'a>, Shift>, n: usize) -> Vec<DrawingArea<BitMapBackend<'a>, Shift>> {
    let n = n.clamp(1, MAX_PANELS);
    let cols = if n <= 3 { n } else { n.div_ceil(n.div_ceil(4)) };
    let rows = n.div_ceil(cols);
    root.split_evenly((rows, cols)).into_iter().take(n).collect()
}

/// The single-support phases of a group to draw: the complete ones, or
/// all when none is complete (a table of measured single support).
fn phases(f: &GroupFit) -> Vec<Vec<usize>> {
    let any_complete = f.stance.iter().any(|s| s.1);
    let mut out: Vec<(i64, Vec<usize>)> = Vec::new();
    for (i, &(label, complete)) in f.stance.iter().enumerate() {
        if any_complete && !complete {
            continue;
        }
        match out.last_mut() {
            Some((l, v)) if *l == label => v.push(i),
            _ => out.push((label, vec![i])),
        }
    }
    // Within a phase, split further at time gaps (a table without `step`).
    let mut split = Vec::new();
    for (_, idx) in out {
        let t: Vec<f64> = idx.iter().map(|&i| f.samples[i].t).collect();
        for r in vpp::segments(&t, None) {
            if r.len() >= 2 {
                split.push(idx[r].to_vec());
            }
        }
    }
    split
}

/// Fig. 6: measured against predicted hip torque over single support.
fn fig6(file: &Path, ctx: &PlotContext) -> anyhow::Result<()> {
    let n = ctx.fits.len().min(MAX_PANELS);
    let cols = if n <= 3 { n } else { n.div_ceil(n.div_ceil(4)) };
    let rows = n.div_ceil(cols.max(1));
    let root = BitMapBackend::new(file, ((560 * cols.max(1)) as u32, (60 + 420 * rows) as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let (header, body) = root.split_vertically(50);
    let norm_desc = match ctx.mass {
        Some(m) => format!("hip torque / (m g l_mean), m = {m} kg"),
        None => "hip torque [N m] (no body mass: --mass to normalise)".to_string(),
    };
    header.titled("Hip torque in single support, measured and FMCH (Fig. 6)", (FONT, 17)).map_err(|x| e(&x))?;
    for (k, (area, f)) in panels(&body, n).into_iter().zip(ctx.fits).enumerate() {
        let scale = match (ctx.mass, f.est.l_mean) {
            (Some(m), Some(l)) => 1.0 / (m * ctx.g * l),
            _ => 1.0,
        };
        let phases = phases(f);
        let color = PALETTE[k % PALETTE.len()];
        let mut curves: Vec<(Vec<Pt>, Option<Vec<Pt>>)> = Vec::new();
        for idx in &phases {
            let (t0, t1) = (f.samples[idx[0]].t, f.samples[idx[idx.len() - 1]].t);
            let span = (t1 - t0).max(f64::MIN_POSITIVE);
            let pct = |s: &Sample| 100.0 * (s.t - t0) / span;
            let meas: Vec<(f64, f64)> = idx.iter().map(|&i| (pct(&f.samples[i]), scale * f.samples[i].tau)).collect();
            let pred: Option<Vec<(f64, f64)>> = idx
                .iter()
                .map(|&i| f.est.predicted_torque(&f.samples[i]).map(|p| (pct(&f.samples[i]), scale * p)))
                .collect();
            curves.push((meas, pred));
        }
        let (ylo, yhi) = padded(
            curves.iter().flat_map(|(m, p)| m.iter().chain(p.iter().flatten()).map(|q| q.1)),
            if ctx.mass.is_some() { 0.002 } else { 1.0 },
        );
        let yhi = yhi + 0.25 * (yhi - ylo);
        let title = format!(
            "{}{}",
            if ctx.group_by.is_empty() { "all samples".into() } else { group_label(ctx.group_by, &f.key) },
            f.est.line.map_or_else(|| format!(" ({})", f.est.status.name()), |l| format!(", r2 = {:.4}", l.r2))
        );
        let mut chart = ChartBuilder::on(&area)
            .caption(title, (FONT, 15))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..100.0, ylo..yhi)
            .map_err(|x| e(&x))?;
        chart
            .configure_mesh()
            .x_desc("single support [%]")
            .y_desc(norm_desc.as_str())
            .label_style((FONT, 12))
            .axis_desc_style((FONT, 12))
            .max_light_lines(1)
            .light_line_style(RGBColor(242, 242, 242))
            .x_label_formatter(&|v| tick(*v))
            .y_label_formatter(&|v| tick(*v))
            .draw()
            .map_err(|x| e(&x))?;
        let width = if curves.len() > 8 { 1 } else { 2 };
        for (i, (meas, pred)) in curves.iter().enumerate() {
            let s = chart
                .draw_series(LineSeries::new(meas.iter().copied(), color.stroke_width(width)))
                .map_err(|x| e(&x))?;
            if i == 0 {
                s.label("measured")
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
            }
            if let Some(p) = pred {
                let s = chart
                    .draw_series(DashedLineSeries::new(p.iter().copied(), 6, 4, BLACK.stroke_width(width)))
                    .map_err(|x| e(&x))?;
                if i == 0 {
                    s.label("FMCH, c F (psi - psi0)")
                        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2)));
                }
            }
        }
        if !curves.is_empty() {
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK.mix(0.5))
                .label_font((FONT, 12))
                .draw()
                .map_err(|x| e(&x))?;
        }
    }
    root.present().map_err(|x| e(&x))?;
    Ok(())
}

/// Clips the segment `a + s (b - a)`, `s` in [0, 1], to the box
/// (Liang–Barsky); `None` when it misses.
fn clip(a: (f64, f64), b: (f64, f64), x: (f64, f64), y: (f64, f64)) -> Option<((f64, f64), (f64, f64))> {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let (mut s0, mut s1) = (0.0_f64, 1.0_f64);
    for (p, q) in [(-dx, a.0 - x.0), (dx, x.1 - a.0), (-dy, a.1 - y.0), (dy, y.1 - a.1)] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                s0 = s0.max(r);
            } else {
                s1 = s1.min(r);
            }
        }
    }
    (s0 <= s1).then_some(((a.0 + s0 * dx, a.1 + s0 * dy), (a.0 + s1 * dx, a.1 + s1 * dy)))
}

/// Fig. 7: GRF rays from the centre of pressure in the trunk frame.
fn fig7(file: &Path, ctx: &PlotContext) -> anyhow::Result<()> {
    let n = ctx.fits.len().min(MAX_PANELS);
    let cols = if n <= 3 { n } else { n.div_ceil(n.div_ceil(4)) }.max(1);
    let rows = n.div_ceil(cols);
    let true_vpp = match ctx.truth {
        Some(Truth::Vpp { r_vpp, gamma }) => Some(vpp::vpp_point(r_vpp, gamma)),
        _ => None,
    };
    // One frame for all panels, equal scales in x and y.
    let rays: Vec<Vec<(Pt, Pt)>> = ctx
        .fits
        .iter()
        .take(n)
        .map(|f| {
            let idx: Vec<usize> = phases(f).into_iter().flatten().collect();
            let idx = if idx.is_empty() { (0..f.samples.len()).collect() } else { idx };
            thin(idx.len(), 45).map(|i| vpp::grf_ray(&f.samples[idx[i]], ctx.r_h)).collect()
        })
        .collect();
    let cops = || rays.iter().flatten().map(|r| r.0);
    let vpps: Vec<(f64, f64)> = ctx.fits.iter().filter_map(|f| f.est.vpp_point()).chain(true_vpp).collect();
    let y_lo = cops().map(|p| p.1).fold(-ctx.r_h - 0.5, f64::min) - 0.05;
    let y_hi = vpps.iter().map(|p| p.1).fold(0.2, f64::max) + 0.25;
    let half = cops().chain(vpps.iter().copied()).map(|p| p.0.abs()).fold(0.2, f64::max) + 0.1;
    let (pw, ph) = (420u32, (420.0 * (y_hi - y_lo) / (2.0 * half)).round().clamp(300.0, 1400.0) as u32);
    let root = BitMapBackend::new(file, (pw * cols as u32 + 20, ph * rows as u32 + 110)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let (header, body) = root.split_vertically(60);
    header.titled("GRF rays from the CoP, trunk frame (Fig. 7)", (FONT, 15)).map_err(|x| e(&x))?;
    for (k, (area, f)) in panels(&body, n).into_iter().zip(ctx.fits).enumerate() {
        let title = match f.est.vpp_point() {
            Some(_) => format!(
                "{}r_vpp = {:.3} m, gamma = {:.3} rad",
                short_label(ctx, f),
                f.est.r_vpp.map_or(f64::NAN, |x| x.value),
                f.est.gamma.map_or(f64::NAN, |x| x.value)
            ),
            None => format!("{}{}", short_label(ctx, f), f.est.status.name()),
        };
        let mut chart = ChartBuilder::on(&area)
            .caption(title, (FONT, 13))
            .margin(8)
            .x_label_area_size(36)
            .y_label_area_size(48)
            .build_cartesian_2d(-half..half, y_lo..y_hi)
            .map_err(|x| e(&x))?;
        chart
            .configure_mesh()
            .x_desc("forward [m]")
            .y_desc("up the trunk axis [m]")
            .label_style((FONT, 11))
            .axis_desc_style((FONT, 12))
            .max_light_lines(1)
            .light_line_style(RGBColor(242, 242, 242))
            .x_label_formatter(&|v| tick(*v))
            .y_label_formatter(&|v| tick(*v))
            .draw()
            .map_err(|x| e(&x))?;
        let gray = RGBColor(90, 90, 90);
        for &(cop, dir) in &rays[k] {
            if dir.1 <= 0.0 {
                continue;
            }
            let s = (y_hi - cop.1) / dir.1;
            if let Some((a, b)) = clip(cop, (cop.0 + s * dir.0, y_hi), (-half, half), (y_lo, y_hi)) {
                chart
                    .draw_series(DashedLineSeries::new([a, b], 5, 4, gray.mix(0.7).stroke_width(1)))
                    .map_err(|x| e(&x))?;
            }
        }
        // Trunk axis from the hip up.
        chart
            .draw_series(std::iter::once(PathElement::new(vec![(0.0, -ctx.r_h), (0.0, y_hi)], BLACK.mix(0.25))))
            .map_err(|x| e(&x))?;
        let green = RGBColor(44, 160, 44);
        chart
            .draw_series(std::iter::once(Circle::new((0.0, 0.0), 6, green.filled())))
            .map_err(|x| e(&x))?
            .label("CoM")
            .legend(move |(x, y)| Circle::new((x + 10, y), 5, green.filled()));
        chart
            .draw_series(std::iter::once(Circle::new((0.0, -ctx.r_h), 4, BLACK.filled())))
            .map_err(|x| e(&x))?
            .label("hip")
            .legend(|(x, y)| Circle::new((x + 10, y), 4, BLACK.filled()));
        if let Some(p) = f.est.vpp_point() {
            let red = RGBColor(214, 39, 40);
            chart
                .draw_series(std::iter::once(Circle::new(p, 7, red.stroke_width(3))))
                .map_err(|x| e(&x))?
                .label("VPP estimated (eq. 19)")
                .legend(move |(x, y)| Circle::new((x + 10, y), 5, red.stroke_width(2)));
        }
        if let Some(p) = true_vpp {
            let blue = RGBColor(31, 119, 180);
            chart
                .draw_series(std::iter::once(Cross::new(p, 6, blue.stroke_width(2))))
                .map_err(|x| e(&x))?
                .label("VPP simulated")
                .legend(move |(x, y)| Cross::new((x + 10, y), 5, blue.stroke_width(2)));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.5))
            .label_font((FONT, 11))
            .draw()
            .map_err(|x| e(&x))?;
    }
    root.present().map_err(|x| e(&x))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clipping_keeps_the_inside_part_of_a_segment() {
        // A vertical segment from y = -2 to 2 through a unit box: the part
        // inside is y in [-1, 1].
        let c = clip((0.5, -2.0), (0.5, 2.0), (-1.0, 1.0), (-1.0, 1.0)).unwrap();
        assert_eq!(c, ((0.5, -1.0), (0.5, 1.0)));
        assert_eq!(clip((2.0, -2.0), (2.0, 2.0), (-1.0, 1.0), (-1.0, 1.0)), None);
    }
}
