//! SVG figures of a set of runs on the same scenario, in degrees:
//! - `attitude.svg`: attitude of every controller against the reference;
//! - `surfaces.svg`: applied surface deflections with their limits;
//! - `estimates_<controller>.svg`: estimated against true attitude, rates,
//!   sensor fault and dynamic disturbance (the lumped residual, with the gust);
//! - `auxiliary_<controller>.svg`: the anti-windup states zeta1, zeta2 and
//!   the saturation excess u - sat(u) that drives them (only for
//!   controllers that have them, and only when they moved).
//!
//! What a reader needs to tell the lines apart: each controller and each
//! role (reference, limit, truth, estimate) has its own colour and its own
//! dash pattern, and one legend per figure sits under its title, outside
//! the data. A panel whose lines are all zero says nothing and is left out.
//! A panel can name the lines it is scaled to (`focus`): the attitude is
//! scaled to the reference and the composite, the deflections to their
//! limits, and a line that leaves that range by more than its span (a run
//! that diverged) is clipped, marked with a triangle where it leaves, and
//! named in the panel's title.
//!
//! Text is left to the SVG viewer's fonts (plotters without a font backend).

use std::io;
use std::path::{Path, PathBuf};

use nalgebra::Vector3;
use plotters::element::DashedPathElement;
use plotters::prelude::*;

use skyhold_control::ControllerKind;
use skyhold_sim::{Sample, Scenario, Trace};

/// A line's dash pattern: `(dash, gap)` in pixels, or solid.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Dash {
    Solid,
    Dashed(u32, u32),
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Style {
    color: RGBColor,
    dash: Dash,
    width: u32,
}

const fn style(r: u8, g: u8, b: u8, dash: Dash, width: u32) -> Style {
    Style {
        color: RGBColor(r, g, b),
        dash,
        width,
    }
}

// Okabe-Ito colours (told apart with any colour vision), each with a dash
// pattern of its own so they stay apart in grey too.
const REFERENCE: Style = style(0, 0, 0, Dash::Dashed(5, 3), 1);
const LIMIT: Style = style(120, 120, 120, Dash::Dashed(12, 4), 1);
const TRUTH: Style = style(70, 70, 70, Dash::Solid, 2);
const ESTIMATE: Style = style(0, 114, 178, Dash::Dashed(7, 3), 2);
const MEASURED: Style = style(230, 159, 0, Dash::Dashed(2, 2), 1);
const GUST: Style = style(204, 121, 167, Dash::Dashed(12, 4), 2);
const EXCESS: Style = style(213, 94, 0, Dash::Solid, 2);
/// Per controller kind, in `ControllerKind::ALL` order, so that a kind
/// looks the same in every figure and every run (sized by the kinds, so
/// a new kind cannot compile without a style).
const CONTROLLERS: [Style; ControllerKind::ALL.len()] = [
    style(0, 114, 178, Dash::Solid, 2),
    style(213, 94, 0, Dash::Dashed(8, 4), 2),
    style(0, 158, 115, Dash::Dashed(2, 3), 2),
    style(117, 112, 179, Dash::Dashed(10, 2), 2),
];
/// A controller with a name that is no kind.
const OTHER: Style = style(204, 121, 167, Dash::Dashed(12, 3), 2);

fn controller_style(name: &str) -> Style {
    name.parse::<ControllerKind>()
        .ok()
        .and_then(|kind| ControllerKind::ALL.iter().position(|&k| k == kind))
        .map_or(OTHER, |i| CONTROLLERS[i])
}

struct Line {
    label: String,
    style: Style,
    /// The panel's scale is made for this line.
    focus: bool,
    points: Vec<(f64, f64)>,
}

impl Line {
    fn focus(mut self) -> Self {
        self.focus = true;
        self
    }

    fn is_zero(&self) -> bool {
        self.points.iter().all(|p| p.1 == 0.0 || !p.1.is_finite())
    }
}

struct Panel {
    title: String,
    unit: &'static str,
    lines: Vec<Line>,
}

impl Panel {
    fn new(title: String, unit: &'static str, lines: Vec<Line>) -> Self {
        Self { title, unit, lines }
    }

    /// A panel of the truth and `estimate`; an estimate that is 0 all run
    /// long is one the controller does not make, and is said so rather
    /// than drawn as a line at 0.
    fn estimated(title: String, unit: &'static str, mut lines: Vec<Line>, estimate: Line) -> Self {
        if estimate.is_zero() {
            return Self::new(format!("{title} (no estimate)"), unit, lines);
        }
        lines.push(estimate);
        Self::new(title, unit, lines)
    }
}

/// Points kept per line: the lowest and highest of each of this many time
/// buckets, so noise bands stay visible while the files stay small.
const BUCKETS: usize = 300;

fn line(
    label: impl Into<String>,
    style: Style,
    samples: &[Sample],
    f: impl Fn(&Sample) -> f64,
) -> Line {
    let all: Vec<(f64, f64)> = samples.iter().map(|s| (s.t, f(s))).collect();
    Line {
        label: label.into(),
        style,
        focus: false,
        points: decimate(&all),
    }
}

fn decimate(points: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let per = points.len().div_ceil(BUCKETS).max(1);
    if per <= 2 {
        return points.to_vec();
    }
    let mut out = Vec::with_capacity(2 * BUCKETS);
    for chunk in points.chunks(per) {
        let lo = chunk.iter().min_by(|a, b| a.1.total_cmp(&b.1)).copied();
        let hi = chunk.iter().max_by(|a, b| a.1.total_cmp(&b.1)).copied();
        if let (Some(lo), Some(hi)) = (lo, hi) {
            if lo.0 <= hi.0 {
                out.extend([lo, hi])
            } else {
                out.extend([hi, lo])
            }
        }
    }
    out
}

fn constant(label: &str, value: f64, duration: f64) -> Line {
    Line {
        label: label.into(),
        style: LIMIT,
        focus: false,
        points: vec![(0.0, value), (duration, value)],
    }
}

fn other<E: std::fmt::Display>(e: E) -> io::Error {
    io::Error::other(e.to_string())
}

/// The lowest and highest finite value of `lines`.
fn hull<'a>(lines: impl Iterator<Item = &'a Line>) -> Option<(f64, f64)> {
    let (lo, hi) = lines
        .flat_map(|l| l.points.iter().map(|p| p.1))
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    lo.is_finite().then_some((lo, hi))
}

/// Smallest span a focused scale grows to before a line counts as off it.
const MIN_ALLOWANCE: f64 = 5.0;

/// The y range of a panel, and the lines that are off it. Without focused
/// lines every line fits; with them, a line is off the scale when it
/// leaves the focused lines' range by more than that range's span.
fn y_range(panel: &Panel) -> ((f64, f64), Vec<bool>) {
    let focused = panel.lines.iter().filter(|l| l.focus);
    let Some((flo, fhi)) = hull(focused) else {
        let (lo, hi) = hull(panel.lines.iter()).unwrap_or((-1.0, 1.0));
        return ((lo, hi), vec![false; panel.lines.len()]);
    };
    let allowance = (fhi - flo).max(MIN_ALLOWANCE);
    let (mut lo, mut hi) = (flo, fhi);
    let off: Vec<bool> = panel
        .lines
        .iter()
        .map(|l| match hull(std::iter::once(l)) {
            Some((llo, lhi)) if llo >= flo - allowance && lhi <= fhi + allowance => {
                (lo, hi) = (lo.min(llo), hi.max(lhi));
                false
            }
            Some(_) => true,
            None => false,
        })
        .collect();
    ((lo, hi), off)
}

/// The parts of `points` inside `[lo, hi]`, cut where the line crosses an
/// edge, and the points where it leaves (with `true` for the top edge).
#[allow(clippy::type_complexity)]
fn clip(
    points: &[(f64, f64)],
    lo: f64,
    hi: f64,
) -> (Vec<Vec<(f64, f64)>>, Vec<((f64, f64), bool)>) {
    let inside = |y: f64| (lo..=hi).contains(&y);
    let mut runs = vec![Vec::new()];
    let mut exits = Vec::new();
    for pair in points.windows(2) {
        let ((x0, y0), (x1, y1)) = (pair[0], pair[1]);
        if !(y0.is_finite() && y1.is_finite()) {
            runs.push(Vec::new());
            continue;
        }
        let at = |edge: f64| (x0 + (x1 - x0) * (edge - y0) / (y1 - y0), edge);
        let run = runs.last_mut().expect("never empty");
        match (inside(y0), inside(y1)) {
            (true, true) => {
                if run.is_empty() {
                    run.push((x0, y0));
                }
                run.push((x1, y1));
            }
            (true, false) => {
                let edge = if y1 > hi { hi } else { lo };
                if run.is_empty() {
                    run.push((x0, y0));
                }
                run.push(at(edge));
                exits.push((at(edge), y1 > hi));
                runs.push(Vec::new());
            }
            (false, true) => {
                let edge = if y0 > hi { hi } else { lo };
                run.push(at(edge));
                run.push((x1, y1));
            }
            (false, false) => {}
        }
    }
    runs.retain(|r| r.len() > 1);
    (runs, exits)
}

fn draw_line<DB: DrawingBackend>(
    chart: &mut ChartContext<
        '_,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    points: Vec<(f64, f64)>,
    s: Style,
) -> io::Result<()> {
    let stroke = s.color.stroke_width(s.width);
    match s.dash {
        Dash::Solid => chart
            .draw_series(LineSeries::new(points, stroke))
            .map(|_| ())
            .map_err(other),
        Dash::Dashed(dash, gap) => chart
            .draw_series(DashedLineSeries::new(points, dash, gap, stroke))
            .map(|_| ())
            .map_err(other),
    }
}

/// Height of the legend strip under a figure's title.
const LEGEND_ROW: u32 = 24;

/// The figure's legend: every distinct (label, style) of its panels, in
/// the order they first appear, laid out in rows under the title.
fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    entries: &[(String, Style)],
) -> io::Result<()> {
    let (width, _) = area.dim_in_pixel();
    let (mut x, mut y) = (16i32, LEGEND_ROW as i32 / 2);
    for (label, s) in entries {
        // About 7 px per character at 13 px.
        let advance = 34 + 7 * label.chars().count() as i32 + 24;
        if x + advance > width as i32 && x > 16 {
            (x, y) = (16, y + LEGEND_ROW as i32);
        }
        let stroke = s.color.stroke_width(s.width);
        let sample = vec![(x, y), (x + 28, y)];
        match s.dash {
            Dash::Solid => area.draw(&PathElement::new(sample, stroke)),
            Dash::Dashed(dash, gap) => {
                area.draw(&DashedPathElement::new(sample, dash, gap, stroke))
            }
        }
        .map_err(other)?;
        area.draw(&Text::new(
            label.clone(),
            (x + 34, y - 7),
            ("sans-serif", 13).into_font(),
        ))
        .map_err(other)?;
        x += advance;
    }
    Ok(())
}

fn legend_rows(width: u32, entries: &[(String, Style)]) -> u32 {
    let mut rows = 1;
    let mut x = 16;
    for (label, _) in entries {
        let advance = 34 + 7 * label.chars().count() as u32 + 24;
        if x + advance > width && x > 16 {
            rows += 1;
            x = 16;
        }
        x += advance;
    }
    rows
}

/// Draws `panels` (the non-empty ones) in `cols` columns into `path`;
/// `None` when every panel is empty, and nothing is written.
fn draw(
    path: &Path,
    title: &str,
    cols: usize,
    duration: f64,
    panels: Vec<Panel>,
) -> io::Result<Option<PathBuf>> {
    let panels: Vec<Panel> = panels
        .into_iter()
        .filter(|p| !p.lines.iter().all(Line::is_zero))
        .collect();
    if panels.is_empty() {
        return Ok(None);
    }
    let cols = cols.min(panels.len());
    let rows = panels.len().div_ceil(cols);
    let mut entries: Vec<(String, Style)> = Vec::new();
    for l in panels.iter().flat_map(|p| &p.lines) {
        if !l.label.is_empty()
            && !entries
                .iter()
                .any(|(label, s)| *label == l.label && *s == l.style)
        {
            entries.push((l.label.clone(), l.style));
        }
    }
    let width = 420 * cols as u32;
    let legend_height = LEGEND_ROW * legend_rows(width, &entries);
    let at = |e: io::Error| io::Error::new(e.kind(), format!("{}: {e}", path.display()));
    let root =
        SVGBackend::new(path, (width, 260 * rows as u32 + 40 + legend_height)).into_drawing_area();
    root.fill(&WHITE).map_err(other).map_err(at)?;
    let root = root
        .titled(title, ("sans-serif", 20))
        .map_err(other)
        .map_err(at)?;
    let (legend, grid) = root.split_vertically(legend_height);
    draw_legend(&legend, &entries).map_err(at)?;
    for (panel, area) in panels.iter().zip(grid.split_evenly((rows, cols))) {
        draw_panel(&area, panel, duration).map_err(at)?;
    }
    root.present().map_err(other).map_err(at)?;
    Ok(Some(path.to_owned()))
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    panel: &Panel,
    duration: f64,
) -> io::Result<()> {
    let ((lo, hi), off) = y_range(panel);
    let pad = ((hi - lo) * 0.08).max(1e-3);
    let (lo, hi) = (lo - pad, hi + pad);
    let off_names: Vec<&str> = panel
        .lines
        .iter()
        .zip(&off)
        .filter(|(_, off)| **off)
        .map(|(l, _)| l.label.as_str())
        .collect();
    let caption = if off_names.is_empty() {
        panel.title.clone()
    } else {
        format!("{}: {} off scale", panel.title, off_names.join(", "))
    };
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 15))
        .margin(6)
        // Room for the last x label, centred on the right edge.
        .margin_right(18)
        .x_label_area_size(36)
        .y_label_area_size(52)
        .build_cartesian_2d(0.0..duration, lo..hi)
        .map_err(other)?;
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc(panel.unit)
        .x_label_formatter(&|x| format!("{x}"))
        .max_light_lines(0)
        .draw()
        .map_err(other)?;
    for (l, &off) in panel.lines.iter().zip(&off) {
        let (runs, exits) = clip(&l.points, lo, hi);
        for run in runs {
            draw_line(&mut chart, run, l.style)?;
        }
        if off {
            chart
                .draw_series(exits.into_iter().map(|(p, up)| {
                    TriangleMarker::new(p, if up { 6 } else { -6 }, l.style.color.filled())
                }))
                .map_err(other)?;
        }
    }
    Ok(())
}

const AXES: [&str; 3] = ["roll", "pitch", "yaw"];
const SURFACES: [&str; 3] = ["aileron", "elevator", "rudder"];
const RATES: [&str; 3] = ["p", "q", "r"];

fn deg(v: &Vector3<f64>, i: usize) -> f64 {
    v[i].to_degrees()
}

/// What `write_all` did: the files written, and why any was not.
pub struct Figures {
    pub written: Vec<PathBuf>,
    pub notes: Vec<String>,
}

/// Writes every figure into `dir`.
pub fn write_all(dir: &Path, scenario: &Scenario, traces: &[&Trace]) -> io::Result<Figures> {
    let mut figures = Figures {
        written: Vec::new(),
        notes: Vec::new(),
    };
    figures
        .written
        .extend(attitude_figure(dir, scenario, traces)?);
    figures
        .written
        .extend(surfaces_figure(dir, scenario, traces)?);
    for t in traces {
        figures.written.extend(estimates_figure(dir, scenario, t)?);
        if has_auxiliary(t) {
            match auxiliary_figure(dir, scenario, t)? {
                Some(path) => figures.written.push(path),
                None => figures.notes.push(format!(
                    "auxiliary_{}.svg not written: no surface saturated, so zeta1, zeta2 and u - sat(u) stayed 0",
                    t.controller
                )),
            }
        }
    }
    Ok(figures)
}

/// `attitude.svg`: every controller's true attitude against the reference,
/// scaled to the reference and the composite.
fn attitude_figure(
    dir: &Path,
    scenario: &Scenario,
    traces: &[&Trace],
) -> io::Result<Option<PathBuf>> {
    let attitude: Vec<Panel> = (0..3)
        .map(|i| {
            let mut lines: Vec<Line> = traces
                .iter()
                .map(|t| {
                    let l = line(
                        t.controller.as_str(),
                        controller_style(&t.controller),
                        &t.samples,
                        |s| deg(&s.attitude, i),
                    );
                    if t.controller == ControllerKind::Composite.name() {
                        l.focus()
                    } else {
                        l
                    }
                })
                .collect();
            // Drawn last, so it stays visible on top of a controller that follows it.
            lines.push(
                line("reference", REFERENCE, &traces[0].samples, |s| {
                    deg(&s.reference, i)
                })
                .focus(),
            );
            Panel::new(format!("{} (true attitude)", AXES[i]), "deg", lines)
        })
        .collect();
    draw(
        &dir.join("attitude.svg"),
        "Attitude against the reference",
        3,
        scenario.duration,
        attitude,
    )
}

/// `surfaces.svg`: applied deflections of every controller with the limits.
fn surfaces_figure(
    dir: &Path,
    scenario: &Scenario,
    traces: &[&Trace],
) -> io::Result<Option<PathBuf>> {
    let d = scenario.duration;
    let l = traces.first().map_or_else(
        || skyhold_control::AirframeModel::aerosonde().surfaces,
        |t| t.limits,
    );
    let limits = [l.aileron, l.elevator, l.rudder];
    let surfaces: Vec<Panel> = (0..3)
        .map(|i| {
            let mut lines: Vec<Line> = traces
                .iter()
                .map(|t| {
                    line(
                        t.controller.as_str(),
                        controller_style(&t.controller),
                        &t.samples,
                        |s| deg(&s.applied, i),
                    )
                })
                .collect();
            // After the controllers, so that a controller at its limit shows the limit.
            lines.push(constant("limit", limits[i].max.to_degrees(), d).focus());
            lines.push(constant("limit", limits[i].min.to_degrees(), d).focus());
            Panel::new(format!("{} deflection", SURFACES[i]), "deg", lines)
        })
        .collect();
    draw(
        &dir.join("surfaces.svg"),
        "Surface deflections and their limits",
        3,
        d,
        surfaces,
    )
}

/// `estimates_<controller>.svg`: attitude, rates, sensor fault and dynamic
/// disturbance, estimated against the truth.
fn estimates_figure(dir: &Path, scenario: &Scenario, t: &Trace) -> io::Result<Option<PathBuf>> {
    let s = &t.samples;
    let mut panels = Vec::new();
    for (i, axis) in AXES.iter().enumerate() {
        panels.push(Panel::estimated(
            format!("{axis} attitude"),
            "deg",
            vec![
                line("true", TRUTH, s, |x| deg(&x.attitude, i)),
                line("measured", MEASURED, s, |x| deg(&x.measurement, i)),
            ],
            line("estimate", ESTIMATE, s, |x| {
                deg(&x.output.estimates.attitude, i)
            }),
        ));
    }
    for (i, rate) in RATES.iter().enumerate() {
        panels.push(Panel::estimated(
            format!("{rate} rate"),
            "deg/s",
            vec![line("true", TRUTH, s, |x| deg(&x.rates, i))],
            line("estimate", ESTIMATE, s, |x| {
                deg(&x.output.estimates.rates, i)
            }),
        ));
    }
    for (i, axis) in AXES.iter().enumerate() {
        panels.push(Panel::estimated(
            format!("{axis} sensor fault"),
            "deg",
            vec![line("true", TRUTH, s, |x| deg(&x.fault, i))],
            line("estimate", ESTIMATE, s, |x| {
                deg(&x.output.estimates.sensor_fault, i)
            }),
        ));
    }
    for (i, rate) in RATES.iter().enumerate() {
        panels.push(Panel::estimated(
            format!("{rate}' dynamic disturbance (true: lumped)"),
            "rad/s^2",
            vec![
                line("true", TRUTH, s, |x| x.lumped_disturbance[i]),
                line("gust", GUST, s, |x| x.gust[i]),
            ],
            line("estimate", ESTIMATE, s, |x| {
                x.output.estimates.dynamic_disturbance[i]
            }),
        ));
    }
    draw(
        &dir.join(format!("estimates_{}.svg", t.controller)),
        &format!("{}: estimates against the truth", t.controller),
        3,
        scenario.duration,
        panels,
    )
}

/// Whether the controller has anti-windup states (the composite does, even
/// in a run where they stay 0).
fn has_auxiliary(t: &Trace) -> bool {
    t.controller == ControllerKind::Composite.name()
        || t.samples.iter().any(|x| {
            x.output.estimates.zeta1 != Vector3::zeros()
                || x.output.estimates.zeta2 != Vector3::zeros()
        })
}

/// `auxiliary_<controller>.svg`: the anti-windup states zeta1, zeta2 and the
/// saturation excess that drives them; `None` when all of them stayed 0.
fn auxiliary_figure(dir: &Path, scenario: &Scenario, t: &Trace) -> io::Result<Option<PathBuf>> {
    let s = &t.samples;
    let mut aux = Vec::new();
    for (i, axis) in AXES.iter().enumerate() {
        aux.push(Panel::new(
            format!("zeta1 {axis}"),
            "deg",
            vec![line("auxiliary state", ESTIMATE, s, |x| {
                deg(&x.output.estimates.zeta1, i)
            })],
        ));
    }
    for (i, rate) in RATES.iter().enumerate() {
        aux.push(Panel::new(
            format!("zeta2 {rate}"),
            "deg/s",
            vec![line("auxiliary state", ESTIMATE, s, |x| {
                deg(&x.output.estimates.zeta2, i)
            })],
        ));
    }
    for (i, surface) in SURFACES.iter().enumerate() {
        aux.push(Panel::new(
            format!("{surface} u - sat(u)"),
            "deg",
            vec![line("saturation excess", EXCESS, s, |x| {
                (x.output.unsaturated[i] - x.output.command[i]).to_degrees()
            })],
        ));
    }
    draw(
        &dir.join(format!("auxiliary_{}.svg", t.controller)),
        &format!("{}: auxiliary (anti-windup) states", t.controller),
        3,
        scenario.duration,
        aux,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_line_leaving_the_range_is_cut_at_the_edge_and_marked() {
        let points = [(0.0, 0.0), (1.0, 2.0), (2.0, 0.0), (3.0, -4.0), (4.0, 0.0)];
        let (runs, exits) = clip(&points, -1.0, 1.0);
        assert_eq!(runs.len(), 3);
        assert_eq!(runs[0], [(0.0, 0.0), (0.5, 1.0)]);
        assert_eq!(runs[1], [(1.5, 1.0), (2.0, 0.0), (2.25, -1.0)]);
        assert_eq!(exits, [((0.5, 1.0), true), ((2.25, -1.0), false)]);
    }

    #[test]
    fn the_scale_follows_the_focused_lines_and_drops_a_diverging_one() {
        let l = |v: f64, focus| Line {
            label: String::new(),
            style: TRUTH,
            focus,
            points: vec![(0.0, 0.0), (1.0, v)],
        };
        let panel = Panel::new(
            "p".into(),
            "deg",
            vec![l(20.0, true), l(38.0, false), l(117.0, false)],
        );
        let ((lo, hi), off) = y_range(&panel);
        assert_eq!((lo, hi), (0.0, 38.0));
        assert_eq!(off, [false, false, true]);
    }

    #[test]
    fn every_kind_has_its_own_style() {
        let styles: Vec<Style> = ControllerKind::ALL
            .iter()
            .map(|k| controller_style(k.name()))
            .collect();
        for (i, a) in styles.iter().enumerate() {
            for b in &styles[i + 1..] {
                assert!(a.color != b.color && a.dash != b.dash);
            }
            for role in [REFERENCE, LIMIT] {
                assert!(a.color != role.color && a.dash != role.dash);
            }
        }
    }
}
