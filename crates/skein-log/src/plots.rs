//! Flight plots as PNG and SVG: trajectories (top and side views), the closest pair over
//! time against r_min, and controller step time per round.

use std::path::{Path, PathBuf};

use plotters::{
    coord::Shift,
    prelude::*,
    style::{FontStyle, register_font},
};

use crate::LogError;

/// The font every plot uses (DejaVu Sans, shipped in `assets/`, Bitstream Vera licence).
pub(crate) static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// What the plots show.
#[derive(Debug, Clone, Default)]
pub struct PlotData {
    /// Flight name, in titles.
    pub title: String,
    /// Drone names.
    pub names: Vec<String>,
    /// Per drone, its positions (m) over the flight.
    pub tracks: Vec<Vec<[f64; 3]>>,
    /// Start of each drone (m).
    pub starts: Vec<[f64; 3]>,
    /// Goal of each drone (m).
    pub goals: Vec<[f64; 3]>,
    /// (time s, smallest pairwise distance m) over the flight.
    pub min_distance: Vec<(f64, f64)>,
    /// The safety distance (m).
    pub r_min_m: f64,
    /// Label of the distance metric (Euclidean or ellipsoidal).
    pub distance_label: String,
    /// (time s, median us, max us) of the controller steps of each round.
    pub step_us: Vec<(f64, f64, f64)>,
    /// Per drone, (time s, battery V) as it reported.
    pub battery_v: Vec<Vec<(f64, f64)>>,
    /// Per drone, (time s, link quality %) as it reported.
    pub link_quality_pct: Vec<Vec<(f64, f64)>>,
}

/// Write every plot into `dir` as `<name>.png` and `<name>.svg`; returns the files written.
pub fn write_plots(data: &PlotData, dir: &Path) -> Result<Vec<PathBuf>, LogError> {
    std::fs::create_dir_all(dir).map_err(|e| LogError::Io(dir.display().to_string(), e.to_string()))?;
    // Registering twice is harmless; failing means the shipped font is corrupt.
    register_font("sans-serif", FontStyle::Normal, FONT).map_err(|_| LogError::Missing("a usable plot font".into()))?;
    let mut written = Vec::new();
    let mut plots = vec![Kind::Top, Kind::Side, Kind::MinDistance, Kind::StepTime];
    // Telemetry plots where the drones reported it.
    if data.battery_v.iter().any(|s| !s.is_empty()) {
        plots.push(Kind::Battery);
    }
    if data.link_quality_pct.iter().any(|s| !s.is_empty()) {
        plots.push(Kind::LinkQuality);
    }
    for plot in plots {
        let name = plot.file_name();
        let png = dir.join(format!("{name}.png"));
        let svg = dir.join(format!("{name}.svg"));
        let err = |p: &Path, e: String| LogError::Io(p.display().to_string(), e);
        {
            let area = BitMapBackend::new(&png, (1200, 800)).into_drawing_area();
            plot.draw(data, &area).map_err(|e| err(&png, e))?;
            area.present().map_err(|e| err(&png, e.to_string()))?;
        }
        {
            let area = SVGBackend::new(&svg, (1200, 800)).into_drawing_area();
            plot.draw(data, &area).map_err(|e| err(&svg, e))?;
            area.present().map_err(|e| err(&svg, e.to_string()))?;
        }
        written.extend([png, svg]);
    }
    Ok(written)
}

type Area<'a, DB> = DrawingArea<DB, Shift>;

/// The plots.
#[derive(Debug, Clone, Copy)]
enum Kind {
    Top,
    Side,
    MinDistance,
    StepTime,
    Battery,
    LinkQuality,
}

impl Kind {
    fn file_name(self) -> &'static str {
        match self {
            Kind::Top => "trajectories_top",
            Kind::Side => "trajectories_side",
            Kind::MinDistance => "min_distance",
            Kind::StepTime => "step_time",
            Kind::Battery => "battery",
            Kind::LinkQuality => "link_quality",
        }
    }

    fn draw<DB: DrawingBackend>(self, d: &PlotData, area: &Area<'_, DB>) -> Result<(), String> {
        match self {
            Kind::Top => trajectories(d, area, (0, 1), "x (m)", "y (m)", "top view"),
            Kind::Side => trajectories(d, area, (0, 2), "x (m)", "z (m)", "side view"),
            Kind::MinDistance => min_distance(d, area),
            Kind::StepTime => step_time(d, area),
            Kind::Battery => per_drone(d, area, "battery", "battery (V)", &d.battery_v),
            Kind::LinkQuality => per_drone(d, area, "link quality", "packets through (%)", &d.link_quality_pct),
        }
    }
}

fn colour(i: usize) -> RGBColor {
    let (r, g, b) = Palette99::pick(i).to_rgba().rgb();
    RGBColor(r, g, b)
}

fn bounds(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| (l.min(v), h.max(v)));
    if !lo.is_finite() || !hi.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(0.05);
    (lo - pad, hi + pad)
}

fn trajectories<DB: DrawingBackend>(
    d: &PlotData,
    area: &Area<'_, DB>,
    (a, b): (usize, usize),
    xl: &str,
    yl: &str,
    view: &str,
) -> Result<(), String> {
    area.fill(&WHITE).map_err(|e| e.to_string())?;
    let all = || d.tracks.iter().flatten().chain(&d.starts).chain(&d.goals);
    let (x0, x1) = bounds(all().map(|p| p[a]));
    let (y0, y1) = bounds(all().map(|p| p[b]));
    let mut chart = ChartBuilder::on(area)
        .caption(format!("{}: trajectories, {view} (o start, x goal)", d.title), ("sans-serif", 28))
        .margin(15)
        .x_label_area_size(50)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| e.to_string())?;
    chart.configure_mesh().x_desc(xl).y_desc(yl).label_style(("sans-serif", 18)).draw().map_err(|e| e.to_string())?;
    for (i, track) in d.tracks.iter().enumerate() {
        let c = colour(i);
        let name = d.names.get(i).cloned().unwrap_or_default();
        chart
            .draw_series(LineSeries::new(track.iter().map(|p| (p[a], p[b])), c.stroke_width(2)))
            .map_err(|e| e.to_string())?
            .label(name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(3)));
        if let Some(s) = d.starts.get(i) {
            chart.draw_series([Circle::new((s[a], s[b]), 6, c.stroke_width(2))]).map_err(|e| e.to_string())?;
        }
        if let Some(g) = d.goals.get(i) {
            chart.draw_series([Cross::new((g[a], g[b]), 7, c.stroke_width(2))]).map_err(|e| e.to_string())?;
        }
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 16))
        .draw()
        .map_err(|e| e.to_string())
}

fn min_distance<DB: DrawingBackend>(d: &PlotData, area: &Area<'_, DB>) -> Result<(), String> {
    area.fill(&WHITE).map_err(|e| e.to_string())?;
    let t1 = d.min_distance.last().map_or(1.0, |p| p.0.max(1e-3));
    let y1 = d.min_distance.iter().map(|p| p.1).fold(d.r_min_m, f64::max) * 1.1;
    let mut chart = ChartBuilder::on(area)
        .caption(format!("{}: closest pair over time", d.title), ("sans-serif", 28))
        .margin(15)
        .x_label_area_size(50)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..t1, 0.0..y1)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc("time (s)")
        .y_desc(format!("smallest pairwise distance (m), {}", d.distance_label))
        .label_style(("sans-serif", 18))
        .draw()
        .map_err(|e| e.to_string())?;
    chart
        .draw_series(LineSeries::new(d.min_distance.iter().copied(), BLUE.stroke_width(2)))
        .map_err(|e| e.to_string())?
        .label("closest pair")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE.stroke_width(3)));
    let r = d.r_min_m;
    chart
        .draw_series(LineSeries::new([(0.0, r), (t1, r)], RED.stroke_width(2)))
        .map_err(|e| e.to_string())?
        .label(format!("r_min = {r} m"))
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED.stroke_width(3)));
    chart.configure_series_labels().border_style(BLACK).label_font(("sans-serif", 16)).draw().map_err(|e| e.to_string())
}

fn step_time<DB: DrawingBackend>(d: &PlotData, area: &Area<'_, DB>) -> Result<(), String> {
    area.fill(&WHITE).map_err(|e| e.to_string())?;
    let t1 = d.step_us.last().map_or(1.0, |p| p.0.max(1e-3));
    let y1 = d.step_us.iter().map(|p| p.2).fold(1.0, f64::max) * 1.1;
    let mut chart = ChartBuilder::on(area)
        .caption(format!("{}: controller step time per round", d.title), ("sans-serif", 28))
        .margin(15)
        .x_label_area_size(50)
        .y_label_area_size(80)
        .build_cartesian_2d(0.0..t1, 0.0..y1)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc("time (s)")
        .y_desc("step time (us): check + QP build + solve")
        .label_style(("sans-serif", 18))
        .draw()
        .map_err(|e| e.to_string())?;
    for (label, pick, c) in [("median over drones", 1, BLUE), ("slowest drone", 2, RED)] {
        let pts = d.step_us.iter().map(move |p| (p.0, if pick == 1 { p.1 } else { p.2 }));
        chart
            .draw_series(LineSeries::new(pts, c.stroke_width(2)))
            .map_err(|e| e.to_string())?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(3)));
    }
    chart.configure_series_labels().border_style(BLACK).label_font(("sans-serif", 16)).draw().map_err(|e| e.to_string())
}

/// One line per drone of `series` (time s, value) over the flight.
fn per_drone<DB: DrawingBackend>(
    d: &PlotData,
    area: &Area<'_, DB>,
    what: &str,
    y_desc: &str,
    series: &[Vec<(f64, f64)>],
) -> Result<(), String> {
    area.fill(&WHITE).map_err(|e| e.to_string())?;
    let all = || series.iter().flatten();
    let t1 = all().map(|p| p.0).fold(1e-3, f64::max);
    let (y0, y1) = bounds(all().map(|p| p.1));
    let mut chart = ChartBuilder::on(area)
        .caption(format!("{}: {what} over time", d.title), ("sans-serif", 28))
        .margin(15)
        .x_label_area_size(50)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..t1, y0..y1)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc("time (s)")
        .y_desc(y_desc)
        .label_style(("sans-serif", 18))
        .draw()
        .map_err(|e| e.to_string())?;
    for (i, s) in series.iter().enumerate() {
        let c = colour(i);
        let name = d.names.get(i).cloned().unwrap_or_default();
        chart
            .draw_series(LineSeries::new(s.iter().copied(), c.stroke_width(2)))
            .map_err(|e| e.to_string())?
            .label(name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(3)));
    }
    chart.configure_series_labels().border_style(BLACK).label_font(("sans-serif", 16)).draw().map_err(|e| e.to_string())
}
