//! `kestrel plot LOG.mcap OUT_DIR`: a flight log's figures as PNG files, those the
//! paper draws for its cases (Zhao et al.): from a case-1 log its Figs. 4–9 (position,
//! position error, attitude, attitude error, thrust and torques, ŝ), from case 2 its
//! Figs. 10–11 (the two errors), from case 3 its Figs. 12–17 (the x–y path, position
//! and error, attitude, attitude error, thrust and torques, ŝ); and for every log the
//! rotor forces and the x–y path. The error figures draw the scenario's bounds and
//! shade the time before the metrics window; the ŝ figure draws the plant's true K
//! (what ŝ estimates); the x–y path is coloured by its horizontal error.
//!
//! Every figure is drawn by the pure-Rust bitmap backend of `plotters` into an RGB
//! buffer and written by the `png` crate ([`write_png`]); text uses the DejaVu Sans
//! font embedded in the binary, so no system font library is needed.
//! Each series is decimated to at most [`MAX_POINTS`] points by keeping the minimum
//! and maximum of each bucket, so short spikes (Case 3's bumps) survive.

use kestrel_common::metrics::{attitude_error_rad, position_error_m};
use kestrel_flightlog::LogContents;
use plotters::chart::MeshStyle;
use plotters::coord::ranged1d::ValueFormatter;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::error::Error;
use std::path::{Path, PathBuf};

/// Figure size, px.
pub const WIDTH: u32 = 1000;
pub const HEIGHT: u32 = 700;
/// At most this many points are drawn per series.
pub const MAX_POINTS: usize = 4000;

/// The file names [`plot`] writes, in order.
pub const FIGURES: [&str; 8] = [
    "position.png",
    "position_error.png",
    "attitude.png",
    "attitude_error.png",
    "thrust_torque.png",
    "rotor_forces.png",
    "adaptive_estimates.png",
    "trajectory_xy.png",
];

const FONT: &str = "sans-serif";

/// Every figure's axes: the labels' fonts and the grid's two greys.
fn house_style<'m, 'a, 'b, X, Y, XT, YT, DB>(mesh: &'m mut MeshStyle<'a, 'b, X, Y, DB>) -> &'m mut MeshStyle<'a, 'b, X, Y, DB>
where
    X: Ranged<ValueType = XT> + ValueFormatter<XT>,
    Y: Ranged<ValueType = YT> + ValueFormatter<YT>,
    DB: DrawingBackend,
{
    mesh.label_style((FONT, 13))
        .axis_desc_style((FONT, 15))
        .light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(205, 205, 205))
}
const DESIRED: RGBColor = RGBColor(214, 39, 40);
const ACTUAL: RGBColor = RGBColor(31, 119, 180);
const PALETTE: [RGBColor; 4] = [RGBColor(31, 119, 180), RGBColor(214, 39, 40), RGBColor(44, 160, 44), RGBColor(148, 103, 189)];

type DynResult = Result<(), Box<dyn Error>>;
/// A figure's drawing area: the whole bitmap.
type Figure<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

/// Draws one figure into an RGB buffer and writes it to `path` as an 8-bit RGB PNG.
/// The `png` crate encodes it: plotters' own file output would bring in the `image`
/// crate and its image codecs (JPEG, BMP) that no figure needs.
fn write_png(path: &Path, draw: impl FnOnce(&Figure) -> DynResult) -> DynResult {
    let mut rgb = vec![0u8; WIDTH as usize * HEIGHT as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (WIDTH, HEIGHT)).into_drawing_area();
        draw(&root)?;
        root.present()?;
    }
    let mut png = png::Encoder::new(std::io::BufWriter::new(std::fs::File::create(path)?), WIDTH, HEIGHT);
    png.set_color(png::ColorType::Rgb);
    png.set_depth(png::BitDepth::Eight);
    let mut w = png.write_header()?;
    w.write_image_data(&rgb)?;
    w.finish()?;
    Ok(())
}
type Pts = Vec<(f64, f64)>;

/// One line of a panel.
#[derive(Clone)]
struct Series {
    label: String,
    color: RGBColor,
    dashed: bool,
    pts: Pts,
}

/// One stacked panel of a figure.
struct Panel {
    y_label: String,
    series: Vec<Series>,
    /// Shade t before this: outside the metrics window (the error figures).
    shade_before_s: Option<f64>,
}

impl Panel {
    fn new(y_label: String, series: Vec<Series>) -> Self {
        Self { y_label, series, shade_before_s: None }
    }
}

const GUIDE: RGBColor = RGBColor(110, 110, 110);

/// The run's first and last tick times, s.
fn span_s(c: &LogContents) -> (f64, f64) {
    let dt = c.cfg.run.dt_s;
    let k = |k: Option<&u64>| k.map_or(0.0, |k| *k as f64 * dt);
    (k(c.truth.keys().next()), k(c.truth.keys().next_back()))
}

/// ±`b` over the run, dashed grey, labelled once.
fn bound_lines(c: &LogContents, b: f64, unit: &str) -> [Series; 2] {
    let (t0, t1) = span_s(c);
    let line = |label: String, y: f64| Series { label, color: GUIDE, dashed: true, pts: vec![(t0, y), (t1, y)] };
    [line(format!("bound ±{b} {unit}"), b), line(String::new(), -b)]
}

/// An error panel: the error, the scenario's bound on it, the metrics window.
fn error_panel(c: &LogContents, y_label: String, error: Series, bound: Option<f64>, unit: &str) -> Panel {
    let mut series = vec![error];
    series.extend(bound.into_iter().flat_map(|b| bound_lines(c, b, unit)));
    Panel { y_label, series, shade_before_s: Some(c.cfg.run.window_start_s) }
}

/// Draw the figures of the log at `log` into `out_dir` (created if missing) and return
/// the paths written, in the order of [`FIGURES`]. A figure whose topic holds no
/// sample is left out; a log without `plant/truth` samples is an error.
/// Why a figure was not drawn.
#[derive(Debug)]
pub enum PlotError {
    /// The log would not read.
    Log(String),
    NoTruth { log: PathBuf },
    /// A file or directory could not be written, or a figure drawn.
    Write { path: PathBuf, error: String },
    Font,
}

impl std::fmt::Display for PlotError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PlotError::Log(e) => f.write_str(e),
            PlotError::NoTruth { log } => write!(f, "{}: no plant/truth samples to plot", log.display()),
            PlotError::Write { path, error } => write!(f, "{}: {error}", path.display()),
            PlotError::Font => f.write_str("plot: the embedded DejaVu Sans font failed to load"),
        }
    }
}

impl std::error::Error for PlotError {}

fn write_err(path: &Path) -> impl FnOnce(Box<dyn std::error::Error>) -> PlotError + '_ {
    move |e| PlotError::Write { path: path.to_path_buf(), error: e.to_string() }
}

/// The figures of a log.
pub fn plot(log: &Path, out_dir: &Path) -> Result<Vec<PathBuf>, PlotError> {
    let c = LogContents::load(log).map_err(|e| PlotError::Log(e.to_string()))?;
    plot_contents(log, &c, out_dir)
}

/// The figures of a log already read (`log` names it).
pub fn plot_contents(log: &Path, c: &LogContents, out_dir: &Path) -> Result<Vec<PathBuf>, PlotError> {
    if c.truth.is_empty() {
        return Err(PlotError::NoTruth { log: log.to_path_buf() });
    }
    std::fs::create_dir_all(out_dir).map_err(|e| PlotError::Write { path: out_dir.to_path_buf(), error: e.to_string() })?;
    register_font()?;

    let mut written = Vec::new();
    let mut emit = |name: &str, title: String, panels: Option<Vec<Panel>>| -> Result<(), PlotError> {
        let Some(panels) = panels else { return Ok(()) };
        let path = out_dir.join(name);
        write_png(&path, |root| draw_stacked(root, &title, &panels)).map_err(write_err(&path))?;
        written.push(path);
        Ok(())
    };
    let case = format!("{} ({})", c.cfg.scenario, c.cfg.controller.as_str());
    emit(FIGURES[0], format!("Position — {case}"), position(&c))?;
    emit(FIGURES[1], format!("Position error — {case}"), position_error(&c))?;
    emit(FIGURES[2], format!("Attitude — {case}"), attitude(&c))?;
    emit(FIGURES[3], format!("Attitude error — {case}"), attitude_error(&c))?;
    emit(FIGURES[4], format!("Thrust and torques — {case}"), thrust_torque(&c))?;
    emit(FIGURES[5], format!("Rotor forces — {case}"), rotor_forces(&c))?;
    emit(FIGURES[6], format!("Adaptive estimates — {case}"), adaptive(&c))?;
    if !c.setpoint.is_empty() {
        let path = out_dir.join(FIGURES[7]);
        write_png(&path, |root| draw_xy(root, &format!("x–y trajectory — {case}"), &c)).map_err(write_err(&path))?;
        written.push(path);
    }
    Ok(written)
}

fn register_font() -> Result<(), PlotError> {
    static ONCE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *ONCE.get_or_init(|| plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular()).is_ok());
    if ok {
        Ok(())
    } else {
        Err(PlotError::Font)
    }
}

// ---------------------------------------------------------------- the figures

const XYZ: [&str; 3] = ["x", "y", "z"];
const ANGLES: [&str; 3] = ["φ", "θ", "ψ"];

fn position(c: &LogContents) -> Option<Vec<Panel>> {
    let dt = c.cfg.run.dt_s;
    Some(
        (0..3)
            .map(|i| {
                Panel::new(
                    format!("{} [m]", XYZ[i]),
                    vec![
                        desired(format!("{}_d", XYZ[i]), c.setpoint.iter().map(|(k, s)| (*k as f64 * dt, s.xi_d_m[i]))),
                        actual(XYZ[i].to_string(), c.truth.iter().map(|(k, s)| (*k as f64 * dt, s.pos_m[i]))),
                    ],
                )
            })
            .collect(),
    )
}

fn position_error(c: &LogContents) -> Option<Vec<Panel>> {
    if c.setpoint.is_empty() {
        return None;
    }
    let dt = c.cfg.run.dt_s;
    Some(
        (0..3)
            .map(|i| {
                let pts = c.ticks.iter().map(|j| (j.truth.header.seq as f64 * dt, position_error_m(&j.truth, &j.setpoint)[i]));
                let bound = c.cfg.bounds.as_ref().and_then(|b| b.pos_err_max_m).map(|b| b[i]);
                error_panel(c, format!("e_{} [m]", XYZ[i]), actual(format!("e_{}", XYZ[i]), pts), bound, "m")
            })
            .collect(),
    )
}

fn attitude(c: &LogContents) -> Option<Vec<Panel>> {
    let dt = c.cfg.run.dt_s;
    Some(
        (0..3)
            .map(|i| {
                Panel::new(
                    format!("{} [deg]", ANGLES[i]),
                    vec![
                        desired(format!("{}_d", ANGLES[i]), c.actuator.iter().map(|(k, s)| (*k as f64 * dt, s.eta_d_rad[i].to_degrees()))),
                        actual(ANGLES[i].to_string(), c.truth.iter().map(|(k, s)| (*k as f64 * dt, s.eta_rad[i].to_degrees()))),
                    ],
                )
            })
            .collect(),
    )
}

fn attitude_error(c: &LogContents) -> Option<Vec<Panel>> {
    if c.actuator.is_empty() {
        return None;
    }
    let dt = c.cfg.run.dt_s;
    Some(
        (0..3)
            .map(|i| {
                let pts = c.ticks.iter().map(|j| (j.truth.header.seq as f64 * dt, attitude_error_rad(&j.truth, &j.actuator)[i].to_degrees()));
                let bound = c.cfg.bounds.as_ref().and_then(|b| b.att_err_max_deg).map(|b| b[i]);
                error_panel(c, format!("e_{} [deg]", ANGLES[i]), actual(format!("e_{}", ANGLES[i]), pts), bound, "°")
            })
            .collect(),
    )
}

fn thrust_torque(c: &LogContents) -> Option<Vec<Panel>> {
    if c.actuator.is_empty() {
        return None;
    }
    let dt = c.cfg.run.dt_s;
    let mut panels = vec![Panel::new("u_t [N]".into(), vec![actual("u_t".into(), c.actuator.iter().map(|(k, a)| (*k as f64 * dt, a.thrust_n)))])];
    for i in 0..3 {
        let tau = actual(format!("τ{}", i + 1), c.actuator.iter().map(|(k, a)| (*k as f64 * dt, a.tau_n[i])));
        panels.push(Panel::new(format!("τ{} [N·m]", i + 1), vec![tau]));
    }
    Some(panels)
}

fn rotor_forces(c: &LogContents) -> Option<Vec<Panel>> {
    let dt = c.cfg.run.dt_s;
    let series = (0..4)
        .map(|i| Series {
            label: format!("f{}", i + 1),
            color: PALETTE[i],
            dashed: false,
            pts: decimate(c.truth.iter().map(|(k, s)| (*k as f64 * dt, s.motor_force_n[i])).collect()),
        })
        .collect();
    Some(vec![Panel::new("rotor force [N]".into(), series)])
}

fn adaptive(c: &LogContents) -> Option<Vec<Panel>> {
    if c.setpoint.is_empty() {
        return None;
    }
    let dt = c.cfg.run.dt_s;
    // ŝ estimates s = (K1, K2, K3): the plant's true drag, after its profile.
    let k_true = kestrel_plant::PlantParams::from_config(&c.cfg.plant).drag;
    let (t0, t1) = span_s(c);
    Some(
        (0..3)
            .map(|i| {
                let s_hat = actual(format!("ŝ{}", i + 1), c.setpoint.iter().map(|(k, s)| (*k as f64 * dt, s.s_hat[i])));
                let truth = Series { label: format!("K{} (the plant's)", i + 1), color: DESIRED, dashed: true, pts: vec![(t0, k_true[i]), (t1, k_true[i])] };
                Panel::new(format!("ŝ{} [N·s/m]", i + 1), vec![s_hat, truth])
            })
            .collect(),
    )
}

fn desired(label: String, pts: impl Iterator<Item = (f64, f64)>) -> Series {
    Series { label, color: DESIRED, dashed: true, pts: decimate(pts.collect()) }
}

fn actual(label: String, pts: impl Iterator<Item = (f64, f64)>) -> Series {
    Series { label, color: ACTUAL, dashed: false, pts: decimate(pts.collect()) }
}

// ---------------------------------------------------------------- drawing

/// Keep at most [`MAX_POINTS`] points: the first, then per bucket its minimum and
/// maximum in time order, then the last. Non-finite points are dropped.
fn decimate(mut pts: Pts) -> Pts {
    pts.retain(|(x, y)| x.is_finite() && y.is_finite());
    decimate_to(pts, MAX_POINTS)
}

fn decimate_to(pts: Pts, max: usize) -> Pts {
    if pts.len() <= max {
        return pts;
    }
    let buckets = (max.saturating_sub(2) / 2).max(1);
    let size = pts.len().div_ceil(buckets);
    let mut out = Vec::with_capacity(max);
    out.push(pts[0]);
    for chunk in pts[1..pts.len() - 1].chunks(size) {
        let (mut lo, mut hi) = (0, 0);
        for (j, p) in chunk.iter().enumerate() {
            if p.1 < chunk[lo].1 {
                lo = j;
            }
            if p.1 > chunk[hi].1 {
                hi = j;
            }
        }
        let (a, b) = if lo <= hi { (lo, hi) } else { (hi, lo) };
        out.push(chunk[a]);
        if b != a {
            out.push(chunk[b]);
        }
    }
    out.push(pts[pts.len() - 1]);
    out
}

/// The data range of some series, padded by 5 % (and widened when flat).
fn range(series: &[Series], axis: impl Fn(&(f64, f64)) -> f64) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for p in series.iter().flat_map(|s| s.pts.iter()) {
        lo = lo.min(axis(p));
        hi = hi.max(axis(p));
    }
    if !lo.is_finite() || !hi.is_finite() {
        return (-1.0, 1.0);
    }
    let span = hi - lo;
    if span <= 1e-12 * lo.abs().max(hi.abs()).max(1e-12) {
        let pad = (lo.abs() * 0.1).max(1e-3);
        return (lo - pad, hi + pad);
    }
    (lo - 0.05 * span, hi + 0.05 * span)
}

fn draw_stacked(root: &Figure, title: &str, panels: &[Panel]) -> DynResult {
    root.fill(&WHITE)?;
    let root = root.titled(title, (FONT, 22))?;
    let areas = root.split_evenly((panels.len(), 1));
    let t_range = {
        let all: Vec<&Series> = panels.iter().flat_map(|p| p.series.iter()).collect();
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for p in all.iter().flat_map(|s| s.pts.iter()) {
            lo = lo.min(p.0);
            hi = hi.max(p.0);
        }
        if lo.is_finite() && hi > lo {
            (lo, hi)
        } else {
            (0.0, 1.0)
        }
    };
    let last = panels.len() - 1;
    for (n, (panel, area)) in panels.iter().zip(areas.iter()).enumerate() {
        draw_panel(area, panel, t_range, n == last)?;
    }
    Ok(())
}

fn draw_panel(area: &DrawingArea<BitMapBackend, Shift>, panel: &Panel, t: (f64, f64), bottom: bool) -> DynResult {
    let y = range(&panel.series, |p| p.1);
    let mut chart = ChartBuilder::on(area)
        .margin_left(10)
        .margin_right(20)
        .margin_top(4)
        .margin_bottom(4)
        .x_label_area_size(if bottom { 40 } else { 20 })
        .y_label_area_size(80)
        .build_cartesian_2d(t.0..t.1, y.0..y.1)?;
    let (fx, fy) = (|v: &f64| format_tick(*v, t.1 - t.0), |v: &f64| format_tick(*v, y.1 - y.0));
    let mut mesh = chart.configure_mesh();
    house_style(&mut mesh)
        .y_desc(panel.y_label.as_str())
        .y_labels(5)
        .x_label_formatter(&fx)
        .y_label_formatter(&fy);
    if bottom {
        mesh.x_desc("t [s]");
    }
    mesh.draw()?;
    if let Some(w) = panel.shade_before_s.filter(|w| *w > t.0) {
        let shade = RGBColor(0, 0, 0).mix(0.07).filled();
        chart
            .draw_series(std::iter::once(Rectangle::new([(t.0, y.0), (w.min(t.1), y.1)], shade)))?
            .label(format!("before the metrics window (t < {w} s)"))
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 20, y + 5)], shade));
    }
    draw_series(&mut chart, &panel.series)?;
    Ok(())
}

fn draw_series<'a>(
    chart: &mut ChartContext<
        'a,
        BitMapBackend<'a>,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    series: &[Series],
) -> DynResult {
    // Actual (solid) lines first, desired (dashed) on top, as in the paper's figures.
    let mut order: Vec<&Series> = series.iter().collect();
    order.sort_by_key(|s| s.dashed);
    for s in order {
        let color = s.color;
        // One-pixel strokes: plotters' bitmap backend draws wider lines as polygons,
        // which leave spikes and gaps on the steep segments of noisy signals.
        let style = color.stroke_width(1);
        let anno = if s.dashed {
            chart.draw_series(DashedLineSeries::new(s.pts.iter().copied(), 8, 5, style))?
        } else {
            chart.draw_series(LineSeries::new(s.pts.iter().copied(), style))?
        };
        if !s.label.is_empty() {
            anno.label(s.label.as_str()).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
        }
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font((FONT, 13))
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(150, 150, 150))
        .draw()?;
    Ok(())
}

/// A compact tick label for an axis spanning `span`: values within a millionth of
/// the span of zero are 0 (no "-1.39e-17"), a few significant digits, no float noise.
fn format_tick(v: f64, span: f64) -> String {
    let a = v.abs();
    if a <= 1e-6 * span.abs() || a == 0.0 {
        return "0".into();
    }
    if !(1e-3..1e5).contains(&a) {
        return format!("{v:.2e}");
    }
    // Enough decimals to tell ticks a tenth of the span apart.
    let step = (span.abs() / 10.0).max(1e-12);
    let digits = (1 - step.log10().floor() as i32).clamp(0, 8) as usize;
    let s = format!("{v:.digits$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// What the x–y path is coloured by, in eight steps: its horizontal error, from the
/// data line's blue (none) to red (the run's largest).
const ERROR_RAMP: [RGBColor; 8] = [
    ACTUAL,
    RGBColor(23, 162, 184),
    RGBColor(44, 160, 44),
    RGBColor(140, 190, 40),
    RGBColor(220, 200, 30),
    RGBColor(255, 160, 20),
    RGBColor(255, 100, 20),
    DESIRED,
];

/// The flown x–y path, at most [`MAX_POINTS`] of its ticks, each with its horizontal
/// error |(e_x, e_y)|, m.
fn xy_with_error(c: &LogContents) -> Vec<((f64, f64), f64)> {
    let step = c.ticks.len().div_ceil(MAX_POINTS).max(1);
    c.ticks
        .iter()
        .step_by(step)
        .map(|j| {
            let e = position_error_m(&j.truth, &j.setpoint);
            ((j.truth.pos_m[0], j.truth.pos_m[1]), e[0].hypot(e[1]))
        })
        .filter(|((x, y), e)| x.is_finite() && y.is_finite() && e.is_finite())
        .collect()
}

fn draw_xy(root: &Figure, title: &str, c: &LogContents) -> DynResult {
    let flown = xy_with_error(c);
    let e_max = flown.iter().map(|(_, e)| *e).fold(0.0, f64::max);
    let des = Series { label: "desired".into(), color: RGBColor(0, 0, 0), dashed: true, pts: decimate(c.setpoint.values().map(|s| (s.xi_d_m[0], s.xi_d_m[1])).collect()) };
    let act = Series { label: String::new(), color: ACTUAL, dashed: false, pts: flown.iter().map(|(p, _)| *p).collect() };
    let series = vec![act, des.clone()];
    root.fill(&WHITE)?;
    let root = root.titled(title, (FONT, 22))?;
    // Equal scales on both axes: widen the narrower range to the plot's aspect ratio.
    let (mut x, mut y) = (range(&series, |p| p.0), range(&series, |p| p.1));
    let (pw, ph) = (WIDTH as f64 - 130.0, HEIGHT as f64 - 110.0);
    let (sx, sy) = ((x.1 - x.0) / pw, (y.1 - y.0) / ph);
    if sx > sy {
        let m = 0.5 * (y.0 + y.1);
        let h = 0.5 * sx * ph;
        y = (m - h, m + h);
    } else {
        let m = 0.5 * (x.0 + x.1);
        let h = 0.5 * sy * pw;
        x = (m - h, m + h);
    }
    let mut chart = ChartBuilder::on(&root)
        .margin(10)
        .margin_right(20)
        .x_label_area_size(40)
        .y_label_area_size(80)
        .build_cartesian_2d(x.0..x.1, y.0..y.1)?;
    house_style(&mut chart.configure_mesh())
        .x_desc("x [m]")
        .y_desc("y [m]")
        .x_label_formatter(&|v| format_tick(*v, x.1 - x.0))
        .y_label_formatter(&|v| format_tick(*v, y.1 - y.0))
        .draw()?;
    let bin = |e: f64| if e_max > 0.0 { ((e / e_max) * 7.999) as usize } else { 0 };
    chart
        .draw_series(flown.windows(2).map(|w| PathElement::new(vec![w[0].0, w[1].0], ERROR_RAMP[bin(w[1].1)].stroke_width(2))))?
        .label(format!("flown, coloured by horizontal error: blue 0 → red {:.1} mm", e_max * 1e3))
        .legend(|(x, y)| {
            let seg = |i: usize| PathElement::new(vec![(x + 3 * i as i32, y), (x + 3 * i as i32 + 3, y)], ERROR_RAMP[i].stroke_width(3));
            EmptyElement::at((0, 0)) + seg(0) + seg(2) + seg(4) + seg(7)
        });
    draw_series(&mut chart, std::slice::from_ref(&des))?;
    Ok(())
}

// ---------------------------------------------------------------- kestrel sweep

/// One run of a sweep, as its figures need it.
#[derive(Debug, Clone)]
pub struct SweepRun {
    pub finite: bool,
    pub pos_err_max_m: [f64; 3],
    pub att_err_max_deg: [f64; 3],
    /// Kept every bound of the scenario.
    pub passed: bool,
    /// Its draws, one per perturbed parameter.
    pub values: Vec<f64>,
}

/// What `kestrel sweep` draws.
#[derive(Debug, Clone)]
pub struct SweepFigures {
    pub title: String,
    pub pos_bound_m: Option<[f64; 3]>,
    pub att_bound_deg: Option<[f64; 3]>,
    /// The perturbed parameters (their field, and their label with "(scale)" where the
    /// draw is a factor), in the order of `SweepRun::values`.
    pub params: Vec<(String, String)>,
    pub runs: Vec<SweepRun>,
}

/// One run's three max errors (position or attitude).
type RunErrors = fn(&SweepRun) -> [f64; 3];

/// The sweep's figure files: the two CDFs, then one per parameter
/// (`param_<field>.png`, the field's non-alphanumerics as `_`).
pub const SWEEP_CDFS: [&str; 2] = ["cdf_position_error.png", "cdf_attitude_error.png"];

/// The file of the scatter figure of the parameter perturbing `field`.
pub fn sweep_param_figure(field: &str) -> String {
    let mut slug = String::new();
    for c in field.chars() {
        let c = if c.is_ascii_alphanumeric() { c } else { '_' };
        if !(c == '_' && slug.ends_with('_')) {
            slug.push(c);
        }
    }
    format!("param_{}.png", slug.trim_matches('_'))
}

/// Draw a sweep's figures into `out_dir`: the CDF of each axis's max position and
/// attitude error against the bounds, and per perturbed parameter the max errors
/// against its draw, runs that broke a bound in red. Diverged runs are left out of
/// the drawing (the CDFs count them, so they end below 1) and named in the titles.
pub fn sweep_figures(out_dir: &Path, f: &SweepFigures) -> Result<Vec<PathBuf>, PlotError> {
    register_font()?;
    let mut written = Vec::new();
    let diverged = f.runs.iter().filter(|r| !r.finite).count();
    let note = if diverged > 0 { format!(" ({diverged} diverged, not drawn)") } else { String::new() };
    let (pos, att): (RunErrors, RunErrors) = (|r| r.pos_err_max_m, |r| r.att_err_max_deg);
    let figs = [(SWEEP_CDFS[0], "position", XYZ, f.pos_bound_m, pos), (SWEEP_CDFS[1], "attitude", ANGLES, f.att_bound_deg, att)];
    for (name, what, axes, bound, get) in figs {
        let unit = if what == "position" { "m" } else { "deg" };
        let path = out_dir.join(name);
        let series: Vec<Series> = (0..3)
            .map(|i| {
                let pts = cdf_points(f.runs.iter().filter(|r| r.finite).map(|r| get(r)[i]), f.runs.len());
                Series { label: format!("max |e_{}|", axes[i]), color: PALETTE[i], dashed: false, pts }
            })
            .collect();
        let title = format!("CDF of the max {what} error — {}{note}", f.title);
        write_png(&path, |root| draw_cdf(root, &title, &format!("max {what} error per run [{unit}]"), &series, bound, unit)).map_err(write_err(&path))?;
        written.push(path);
    }
    for (i, (field, _)) in f.params.iter().enumerate() {
        let path = out_dir.join(sweep_param_figure(field));
        write_png(&path, |root| draw_param_scatter(root, f, i, &note)).map_err(write_err(&path))?;
        written.push(path);
    }
    Ok(written)
}

/// The steps of an empirical CDF over `runs` runs, of the finite `values` among them
/// (a diverged run counts in the share, never reaching it).
fn cdf_points(values: impl Iterator<Item = f64>, runs: usize) -> Pts {
    let mut v: Vec<f64> = values.filter(|x| x.is_finite()).collect();
    v.sort_by(f64::total_cmp);
    let n = runs.max(1) as f64;
    let mut pts = vec![(0.0, 0.0)];
    for (k, x) in v.iter().enumerate() {
        pts.push((*x, k as f64 / n));
        pts.push((*x, (k + 1) as f64 / n));
    }
    pts
}

/// One law's runs in a comparison: its label and, per run, its largest position (m)
/// and attitude (°) error over the axes (+∞ for a run that diverged).
pub struct LawRuns {
    pub label: String,
    pub pos_err_max_m: Vec<f64>,
    pub att_err_max_deg: Vec<f64>,
}

/// `kestrel compare`'s figure: the CDFs of every law's largest position and attitude
/// error per run, on one axis each, with the scenario's tightest bounds.
pub fn compare_figure(path: &Path, title: &str, laws: &[LawRuns], pos_bound_m: Option<f64>, att_bound_deg: Option<f64>) -> Result<(), PlotError> {
    register_font()?;
    let colors = [PALETTE[0], PALETTE[1], PALETTE[2], PALETTE[3], RGBColor(255, 127, 14), RGBColor(140, 86, 75), RGBColor(23, 190, 207)];
    let cdf = |v: &[f64]| cdf_points(v.iter().copied(), v.len());
    let series = |get: fn(&LawRuns) -> &Vec<f64>| -> Vec<Series> {
        laws.iter().enumerate().map(|(i, l)| Series { label: l.label.clone(), color: colors[i % colors.len()], dashed: i >= colors.len(), pts: cdf(get(l)) }).collect()
    };
    let (pos, att) = (series(|l| &l.pos_err_max_m), series(|l| &l.att_err_max_deg));
    write_png(path, |root| {
        let areas = root.split_evenly((2, 1));
        draw_cdf(&areas[0], &format!("CDF of the max position error — {title}"), "max position error per run, worst axis [m]", &pos, pos_bound_m.map(|b| [b; 3]), "m")?;
        draw_cdf(&areas[1], &format!("CDF of the max attitude error — {title}"), "max attitude error per run, worst axis [deg]", &att, att_bound_deg.map(|b| [b; 3]), "deg")
    })
    .map_err(write_err(path))
}

fn draw_cdf(root: &Figure, title: &str, x_desc: &str, series: &[Series], bound: Option<[f64; 3]>, unit: &str) -> DynResult {
    root.fill(&WHITE)?;
    let root = root.titled(title, (FONT, 18))?;
    let mut hi = series.iter().flat_map(|s| s.pts.iter().map(|p| p.0)).fold(0.0, f64::max);
    if let Some(b) = bound {
        hi = hi.max(b.iter().cloned().fold(0.0, f64::max));
    }
    let hi = if hi > 0.0 { hi * 1.05 } else { 1.0 };
    let mut chart = ChartBuilder::on(&root)
        .margin(10)
        .margin_right(20)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..hi, 0.0..1.02)?;
    house_style(&mut chart.configure_mesh())
        .x_desc(x_desc)
        .y_desc("share of runs ≤ x")
        .x_label_formatter(&|v| format_tick(*v, hi))
        .y_label_formatter(&|v| format_tick(*v, 1.0))
        .draw()?;
    let mut all: Vec<Series> = series.to_vec();
    if let Some(b) = bound {
        let mut seen: Vec<f64> = Vec::new();
        for x in b {
            if !seen.contains(&x) {
                seen.push(x);
                all.push(Series { label: format!("bound {x} {unit}"), color: RGBColor(90, 90, 90), dashed: true, pts: vec![(x, 0.0), (x, 1.02)] });
            }
        }
    }
    draw_series(&mut chart, &all)?;
    Ok(())
}

fn draw_param_scatter(root: &Figure, f: &SweepFigures, i: usize, note: &str) -> DynResult {
    root.fill(&WHITE)?;
    let root = root.titled(&format!("Max errors against {} — {}{note}", f.params[i].1, f.title), (FONT, 18))?;
    let areas = root.split_evenly((2, 1));
    let runs: Vec<&SweepRun> = f.runs.iter().filter(|r| r.finite).collect();
    let xs: Vec<f64> = runs.iter().map(|r| r.values[i]).collect();
    let (mut x0, mut x1) = xs.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(*x), b.max(*x)));
    if !(x0.is_finite() && x1.is_finite()) {
        (x0, x1) = (0.0, 1.0);
    }
    let pad = if x1 > x0 { 0.03 * (x1 - x0) } else { (x0.abs() * 0.1).max(1e-3) };
    let (x0, x1) = (x0 - pad, x1 + pad);
    let panels: [(&str, RunErrors, Option<[f64; 3]>); 2] = [
        ("max position error [m]", |r| r.pos_err_max_m, f.pos_bound_m),
        ("max attitude error [deg]", |r| r.att_err_max_deg, f.att_bound_deg),
    ];
    for (n, ((y_desc, get, bound), area)) in panels.into_iter().zip(areas.iter()).enumerate() {
        let ys: Vec<f64> = runs.iter().map(|r| get(r).iter().cloned().fold(0.0, f64::max)).collect();
        let lim = bound.map(|b| b.iter().cloned().fold(f64::INFINITY, f64::min));
        // The axis reaches the largest finite run and the bound, whichever is higher.
        let top = ys.iter().cloned().filter(|y| y.is_finite()).chain(lim).fold(0.0, f64::max);
        let top = if top > 0.0 { top * 1.08 } else { 1.0 };
        let mut chart = ChartBuilder::on(area)
            .margin_left(10)
            .margin_right(20)
            .margin_top(4)
            .margin_bottom(4)
            .x_label_area_size(if n == 1 { 40 } else { 20 })
            .y_label_area_size(80)
            .build_cartesian_2d(x0..x1, 0.0..top)?;
        let (fx, fy) = (|v: &f64| format_tick(*v, x1 - x0), |v: &f64| format_tick(*v, top));
        let mut mesh = chart.configure_mesh();
        house_style(&mut mesh)
            .y_desc(y_desc)
            .y_labels(5)
            .x_label_formatter(&fx)
            .y_label_formatter(&fy);
        if n == 1 {
            mesh.x_desc(f.params[i].1.as_str());
        }
        mesh.draw()?;
        for (pass, color, label) in [(true, ACTUAL, "kept every bound"), (false, DESIRED, "broke a bound")] {
            let pts: Vec<(f64, f64)> = runs.iter().zip(&ys).filter(|(r, y)| r.passed == pass && y.is_finite()).map(|(r, y)| (r.values[i], *y)).collect();
            if pts.is_empty() {
                continue;
            }
            chart
                .draw_series(pts.into_iter().map(|p| Circle::new(p, 2, color.filled())))?
                .label(label)
                .legend(move |(x, y)| Circle::new((x + 10, y), 3, color.filled()));
        }
        if let Some(l) = lim {
            chart
                .draw_series(DashedLineSeries::new([(x0, l), (x1, l)], 8, 5, RGBColor(90, 90, 90).stroke_width(1)))?
                .label(format!("smallest bound {l}"))
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RGBColor(90, 90, 90).stroke_width(2)));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .label_font((FONT, 13))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(150, 150, 150))
            .draw()?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimation_bounds_points_and_keeps_extremes() {
        let pts: Pts = (0..70_000).map(|i| (i as f64, if i == 12_345 { 9.0 } else { (i as f64 * 0.01).sin() })).collect();
        let d = decimate(pts);
        assert!(d.len() <= MAX_POINTS, "{}", d.len());
        assert!(d.iter().any(|p| p.1 == 9.0));
        assert_eq!(d.first().unwrap().0, 0.0);
        assert_eq!(d.last().unwrap().0, 69_999.0);
        assert!(d.windows(2).all(|w| w[0].0 < w[1].0));
        let short: Pts = vec![(0.0, 1.0), (1.0, f64::NAN), (2.0, 3.0)];
        assert_eq!(decimate(short), vec![(0.0, 1.0), (2.0, 3.0)]);
    }

    #[test]
    fn tick_labels_are_compact() {
        assert_eq!(format_tick(0.0, 1.0), "0");
        assert_eq!(format_tick(-1.39e-17, 0.1), "0");
        assert_eq!(format_tick(0.1 + 0.2, 1.0), "0.3");
        assert_eq!(format_tick(12.5, 10.0), "12.5");
        assert_eq!(format_tick(20.0, 140.0), "20");
        assert_eq!(format_tick(-0.0025, 0.01), "-0.0025");
    }
}
