//! Formation benchmark plots as PNG and SVG, from plain series (this crate does not know the
//! formation simulator): per run, the average relative formation error `e(k)` (eq. 4.2), the
//! formation maintenance error `e_ij(k)` of every follower pair (eq. 4.3) and the degradation
//! probability `P_ij(eps)` over a range of thresholds (eq. 4.4); and `e(k)` of every run on one
//! chart, like the report's Figures 4.2-4.4.

use std::path::{Path, PathBuf};

use plotters::{
    coord::Shift,
    prelude::*,
    style::{FontStyle, register_font},
};

use crate::{LogError, plots::FONT};

/// One follower pair's series.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PairSeries {
    /// Legend label, e.g. `F1-L` for the pair (1, 0).
    pub label: String,
    /// `e_ij(k)` (m), one per sample of [`FormationPlotData::time_s`].
    pub errors_m: Vec<f64>,
    /// `P_ij(eps)` in `[0, 1]`, one per threshold of [`FormationPlotData::eps_m`].
    pub degradation: Vec<f64>,
}

/// What the plots of one run show.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FormationPlotData {
    /// Run name (e.g. the controller), in titles and file names.
    pub name: String,
    /// Subtitle (e.g. the channel and seed).
    pub subtitle: String,
    /// Time of every sample (s).
    pub time_s: Vec<f64>,
    /// `e(k)`, one per sample.
    pub step_errors: Vec<f64>,
    /// Every follower pair.
    pub pairs: Vec<PairSeries>,
    /// Degradation thresholds `eps` (m).
    pub eps_m: Vec<f64>,
}

/// One line chart, drawn to both backends (PNG and SVG) by [`write_line_charts`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LineChart {
    /// File stem.
    pub file: String,
    /// Title.
    pub caption: String,
    /// X axis label.
    pub x_desc: String,
    /// Y axis label.
    pub y_desc: String,
    /// `(legend label, points)` per line.
    pub series: Vec<(String, Vec<(f64, f64)>)>,
    /// Fixed y range (else from the data, from 0).
    pub y_range: Option<(f64, f64)>,
}

type Chart = LineChart;

/// Write, into `dir`, `<name>_error`, `<name>_pair_errors` and `<name>_degradation` for every run
/// and `error_all` (every run's `e(k)`), each as `.png` and `.svg`; returns the files written.
pub fn write_formation_plots(runs: &[FormationPlotData], dir: &Path) -> Result<Vec<PathBuf>, LogError> {
    write_line_charts(&charts(runs), dir)
}

/// Write each chart into `dir` as `<file>.png` and `<file>.svg`; returns the files written.
pub fn write_line_charts(charts: &[LineChart], dir: &Path) -> Result<Vec<PathBuf>, LogError> {
    std::fs::create_dir_all(dir).map_err(|e| LogError::Io(dir.display().to_string(), e.to_string()))?;
    // Registering twice is harmless; failing means the shipped font is corrupt.
    register_font("sans-serif", FontStyle::Normal, FONT).map_err(|_| LogError::Missing("a usable plot font".into()))?;
    let mut written = Vec::new();
    for chart in charts {
        let png = dir.join(format!("{}.png", file_stem(&chart.file)));
        let svg = dir.join(format!("{}.svg", file_stem(&chart.file)));
        let err = |p: &Path, e: String| LogError::Io(p.display().to_string(), e);
        {
            let area = BitMapBackend::new(&png, (1200, 800)).into_drawing_area();
            draw(chart, &area).map_err(|e| err(&png, e))?;
            area.present().map_err(|e| err(&png, e.to_string()))?;
        }
        {
            let area = SVGBackend::new(&svg, (1200, 800)).into_drawing_area();
            draw(chart, &area).map_err(|e| err(&svg, e))?;
            area.present().map_err(|e| err(&svg, e.to_string()))?;
        }
        written.extend([png, svg]);
    }
    Ok(written)
}

/// A name safe in a file name: ASCII letters, digits, `-` and `_`; anything else becomes `_`.
fn file_stem(name: &str) -> String {
    name.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c } else { '_' }).collect()
}

fn zip(x: &[f64], y: &[f64]) -> Vec<(f64, f64)> {
    x.iter().copied().zip(y.iter().copied()).collect()
}

fn charts(runs: &[FormationPlotData]) -> Vec<Chart> {
    let mut out = Vec::with_capacity(3 * runs.len() + 1);
    for r in runs {
        let stem = file_stem(&r.name);
        let title = if r.subtitle.is_empty() { r.name.clone() } else { format!("{}, {}", r.name, r.subtitle) };
        out.push(Chart {
            file: format!("{stem}_error"),
            caption: format!("e(k), {title}"),
            x_desc: "time (s)".into(),
            y_desc: "average relative formation error e(k) (eq. 4.2)".into(),
            series: vec![("e(k)".into(), zip(&r.time_s, &r.step_errors))],
            y_range: None,
        });
        out.push(Chart {
            file: format!("{stem}_pair_errors"),
            caption: format!("e_ij(k) per follower pair, {title}"),
            x_desc: "time (s)".into(),
            y_desc: "formation maintenance error e_ij(k) (m) (eq. 4.3)".into(),
            series: merge_equal(r.pairs.iter().map(|p| (p.label.clone(), zip(&r.time_s, &p.errors_m))).collect()),
            y_range: None,
        });
        out.push(Chart {
            file: format!("{stem}_degradation"),
            caption: format!("P_ij(eps): share of time e_ij > eps, {title}"),
            x_desc: "threshold eps (m)".into(),
            y_desc: "degradation P_ij(eps) (% of steps) (eq. 4.4)".into(),
            series: merge_equal(
                r.pairs
                    .iter()
                    .map(|p| {
                        let pct: Vec<f64> = p.degradation.iter().map(|d| 100.0 * d).collect();
                        (p.label.clone(), zip(&r.eps_m, &pct))
                    })
                    .collect(),
            ),
            y_range: Some((0.0, 105.0)),
        });
    }
    if let Some(first) = runs.first() {
        // Name the common setting when every run shares it (one run per controller).
        let caption = if !first.subtitle.is_empty() && runs.iter().all(|r| r.subtitle == first.subtitle) {
            format!("e(k) of every run, {}", first.subtitle)
        } else {
            "e(k) of every run".to_string()
        };
        out.push(Chart {
            file: "error_all".into(),
            caption,
            x_desc: "time (s)".into(),
            y_desc: "e(k) (eq. 4.2)".into(),
            series: runs.iter().map(|r| (r.name.clone(), zip(&r.time_s, &r.step_errors))).collect(),
            y_range: None,
        });
    }
    out
}

/// Series identical to an earlier one (e.g. `e_12` and `e_21`, equal by eq. 4.3) are drawn once,
/// labelled `F1-F2 = F2-F1`.
fn merge_equal(series: Vec<(String, Vec<(f64, f64)>)>) -> Vec<(String, Vec<(f64, f64)>)> {
    let mut out: Vec<(String, Vec<(f64, f64)>)> = Vec::with_capacity(series.len());
    for (label, pts) in series {
        match out.iter_mut().find(|(_, p)| *p == pts) {
            Some((l, _)) => *l = format!("{l} = {label}"),
            None => out.push((label, pts)),
        }
    }
    out
}

fn colour(i: usize) -> RGBColor {
    let (r, g, b) = Palette99::pick(i).to_rgba().rgb();
    RGBColor(r, g, b)
}

/// `(lo, hi)` of finite values, `(0, 1)` when there are none; `hi > lo` always.
fn span(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) =
        values.filter(|v| v.is_finite()).fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| (l.min(v), h.max(v)));
    if !lo.is_finite() || !hi.is_finite() {
        return (0.0, 1.0);
    }
    if hi > lo { (lo, hi) } else { (lo, lo + 1.0) }
}

fn draw<DB: DrawingBackend>(c: &Chart, area: &DrawingArea<DB, Shift>) -> Result<(), String> {
    area.fill(&WHITE).map_err(|e| e.to_string())?;
    let points = || c.series.iter().flat_map(|(_, s)| s.iter());
    let (x0, x1) = span(points().map(|p| p.0));
    let (y0, y1) = c.y_range.unwrap_or_else(|| {
        let (_, hi) = span(points().map(|p| p.1));
        (0.0, if hi > 0.0 { hi * 1.1 } else { 1.0 })
    });
    let mut chart = ChartBuilder::on(area)
        .caption(&c.caption, ("sans-serif", 24))
        .margin(15)
        .x_label_area_size(50)
        .y_label_area_size(80)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc(c.x_desc.as_str())
        .y_desc(c.y_desc.as_str())
        .label_style(("sans-serif", 18))
        .draw()
        .map_err(|e| e.to_string())?;
    for (i, (label, pts)) in c.series.iter().enumerate() {
        let col = colour(i);
        let finite = pts.iter().copied().filter(|p| p.0.is_finite() && p.1.is_finite());
        chart
            .draw_series(LineSeries::new(finite, col.stroke_width(2)))
            .map_err(|e| e.to_string())?
            .label(label.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(3)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 16))
        .draw()
        .map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]

    use super::*;

    #[test]
    fn file_stems_are_safe() {
        assert_eq!(file_stem("velocity_sharing"), "velocity_sharing");
        assert_eq!(file_stem("a b/c"), "a_b_c");
    }

    #[test]
    fn spans_are_never_empty() {
        assert_eq!(span([].into_iter()), (0.0, 1.0));
        assert_eq!(span([2.0, 2.0].into_iter()), (2.0, 3.0));
        assert_eq!(span([f64::NAN, 1.0, 3.0].into_iter()), (1.0, 3.0));
    }

    #[test]
    fn equal_series_are_drawn_once() {
        let a = vec![(0.0, 1.0), (1.0, 2.0)];
        let b = vec![(0.0, 1.0), (1.0, 3.0)];
        let merged = merge_equal(vec![("x".into(), a.clone()), ("y".into(), b.clone()), ("z".into(), a.clone())]);
        assert_eq!(merged, vec![("x = z".to_string(), a), ("y".to_string(), b)]);
    }

    #[test]
    fn one_run_gives_four_charts() {
        let run = FormationPlotData {
            name: "x".into(),
            time_s: vec![0.05, 0.1],
            step_errors: vec![0.1, 0.2],
            pairs: vec![PairSeries { label: "F1-L".into(), errors_m: vec![0.1, 0.1], degradation: vec![1.0, 0.0] }],
            eps_m: vec![0.0, 0.5],
            ..FormationPlotData::default()
        };
        let names: Vec<String> = charts(&[run]).into_iter().map(|c| c.file).collect();
        assert_eq!(names, ["x_error", "x_pair_errors", "x_degradation", "error_all"]);
    }
}
