//! PNG plots of a sweep, drawn with plotters' bitmap backend into a buffer and encoded with
//! the `image` crate:
//! - error (RMSE, log axis) against GPU time per method, with the Pareto front over all
//!   methods marked;
//! - GPU time against the number of volume samples per frame, per method.
//!
//! Text needs a font. plotters' `ab_glyph` backend is given the first TrueType font found at
//! `$DVR_PLOT_FONT` or in the usual system places (DejaVu, Liberation, FreeFont); without one
//! the plots are drawn without any text (no captions, tick labels or legend) rather than not
//! at all.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::prelude::*;

use super::stats::{pareto_front, SweepRow};
use dvr::error::{Error, Result};

const SIZE: (u32, u32) = (900, 600);

/// Font files tried, in order, after `$DVR_PLOT_FONT`.
const FONT_PATHS: [&str; 4] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/usr/share/fonts/truetype/freefont/FreeSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
];

/// Whether a font is registered for plot text (looked up once per process).
pub fn font_available() -> bool {
    static FONT: OnceLock<bool> = OnceLock::new();
    *FONT.get_or_init(|| {
        let from_env = std::env::var_os("DVR_PLOT_FONT").map(PathBuf::from);
        from_env
            .into_iter()
            .chain(FONT_PATHS.iter().map(PathBuf::from))
            .filter_map(|path| std::fs::read(path).ok())
            .any(|bytes| {
                // Registered fonts live as long as the process: plotters keeps `&'static`.
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok()
            })
    })
}

/// One series: a label and its points.
struct Series {
    label: String,
    points: Vec<(f64, f64)>,
}

/// Groups `(x, y)` of rows by label, in order of first appearance; drops points that a log
/// axis cannot show.
fn group(rows: &[&SweepRow], point: impl Fn(&SweepRow) -> Option<(f64, f64)>) -> Vec<Series> {
    let mut series: Vec<Series> = Vec::new();
    for row in rows {
        let Some((x, y)) = point(row) else { continue };
        if !(x.is_finite() && y.is_finite() && x > 0.0 && y > 0.0) {
            continue;
        }
        match series.iter_mut().find(|s| s.label == row.label) {
            Some(s) => s.points.push((x, y)),
            None => series.push(Series {
                label: row.label.clone(),
                points: vec![(x, y)],
            }),
        }
    }
    for s in &mut series {
        s.points.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    series
}

/// One axis: its words, and whether it is logarithmic (points are then drawn at `log10` of
/// their value and ticks are labelled with the value).
#[derive(Clone, Copy)]
struct AxisSpec<'a> {
    label: &'a str,
    log: bool,
}

impl AxisSpec<'_> {
    fn map(&self, v: f64) -> f64 {
        if self.log {
            v.log10()
        } else {
            v
        }
    }

    /// The drawn range around `values` (already mapped), padded by 8 % each side; a linear
    /// axis of positive values starts at 0.
    fn range(&self, values: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
        let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
        if !(lo.is_finite() && hi.is_finite()) {
            return 0.0..1.0;
        }
        let span = (hi - lo).max(if self.log { 0.5 } else { hi.abs() * 0.1 + 1e-9 });
        let lo = if !self.log && lo >= 0.0 {
            0.0
        } else {
            lo - 0.08 * span
        };
        lo..hi + 0.08 * span
    }

    fn tick(&self, v: f64) -> String {
        let value = if self.log { 10f64.powf(v) } else { v };
        let magnitude = value.abs();
        if magnitude == 0.0 {
            "0".to_string()
        } else if self.log || !(1e-2..1e4).contains(&magnitude) {
            format!("{value:.1e}")
        } else if magnitude >= 100.0 {
            format!("{value:.0}")
        } else {
            format!("{value:.2}")
        }
    }
}

/// A plot's words and axes.
struct Layout<'a> {
    caption: &'a str,
    x: AxisSpec<'a>,
    y: AxisSpec<'a>,
    /// Join each series' points (sorted by x) with lines.
    lines: bool,
}

fn plot_error(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Output {
        path: path.to_path_buf(),
        message: format!("cannot draw the plot: {e}"),
    }
}

/// Draws `series` and `front` (black, thick, circled) and encodes the PNG; `path` names it
/// in errors.
fn draw(
    path: &Path,
    layout: &Layout<'_>,
    series: &[Series],
    front: Option<&[(f64, f64)]>,
    with_text: bool,
) -> Result<Vec<u8>> {
    let with_text = with_text && font_available();
    let (xa, ya) = (layout.x, layout.y);
    let mapped: Vec<Vec<(f64, f64)>> = series
        .iter()
        .map(|s| {
            s.points
                .iter()
                .map(|&(x, y)| (xa.map(x), ya.map(y)))
                .collect()
        })
        .collect();
    let front: Option<Vec<(f64, f64)>> =
        front.map(|f| f.iter().map(|&(x, y)| (xa.map(x), ya.map(y))).collect());
    let x_range = xa.range(mapped.iter().flatten().map(|p| p.0));
    // Room on the right for the legend, so it covers no point.
    let x_range = if with_text {
        x_range.start..x_range.end + 0.3 * (x_range.end - x_range.start)
    } else {
        x_range
    };
    let y_range = ya.range(mapped.iter().flatten().map(|p| p.1));
    let (width, height) = SIZE;
    let mut buffer = vec![0u8; (width * height * 3) as usize];
    {
        let fail = |e: &dyn std::fmt::Display| plot_error(path, e);
        let root = BitMapBackend::with_buffer(&mut buffer, SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(|e| fail(&e))?;
        let mut builder = ChartBuilder::on(&root);
        builder.margin(20);
        if with_text {
            builder
                .caption(layout.caption, ("sans-serif", 22))
                .x_label_area_size(45)
                .y_label_area_size(80);
        }
        let mut chart = builder
            .build_cartesian_2d(x_range, y_range)
            .map_err(|e| fail(&e))?;
        let x_tick = |v: &f64| xa.tick(*v);
        let y_tick = |v: &f64| ya.tick(*v);
        let mut mesh = chart.configure_mesh();
        if with_text {
            mesh.x_desc(xa.label)
                .y_desc(ya.label)
                .x_label_formatter(&x_tick)
                .y_label_formatter(&y_tick);
        } else {
            mesh.x_labels(0).y_labels(0);
        }
        mesh.draw().map_err(|e| fail(&e))?;
        for (i, (s, points)) in series.iter().zip(&mapped).enumerate() {
            let color = Palette99::pick(i).to_rgba();
            if layout.lines {
                chart
                    .draw_series(LineSeries::new(
                        points.iter().copied(),
                        color.stroke_width(1),
                    ))
                    .map_err(|e| fail(&e))?;
            }
            let drawn = chart
                .draw_series(points.iter().map(|&p| Circle::new(p, 5, color.filled())))
                .map_err(|e| fail(&e))?;
            if with_text {
                drawn
                    .label(s.label.as_str())
                    .legend(move |(x, y)| Circle::new((x + 10, y), 5, color.filled()));
            }
        }
        if let Some(front) = &front {
            let drawn = chart
                .draw_series(LineSeries::new(
                    front.iter().copied(),
                    BLACK.stroke_width(2),
                ))
                .map_err(|e| fail(&e))?;
            if with_text {
                drawn.label("Pareto front").legend(|(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], BLACK.stroke_width(2))
                });
            }
            chart
                .draw_series(
                    front
                        .iter()
                        .map(|&p| Circle::new(p, 9, BLACK.stroke_width(2))),
                )
                .map_err(|e| fail(&e))?;
        }
        if with_text && !series.is_empty() {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .position(SeriesLabelPosition::UpperRight)
                .draw()
                .map_err(|e| fail(&e))?;
        }
        root.present().map_err(|e| fail(&e))?;
    }
    let image = image::RgbImage::from_raw(width, height, buffer)
        .ok_or_else(|| plot_error(path, "the plot buffer has the wrong size"))?;
    let mut png = std::io::Cursor::new(Vec::new());
    image
        .write_to(&mut png, image::ImageFormat::Png)
        .map_err(|e| plot_error(path, e))?;
    Ok(png.into_inner())
}

/// Error against GPU time, per method, with the Pareto front over all of them, with text
/// (where a font is available) or without: the PNG, not written; `path` names it in errors.
pub fn error_vs_time_png(rows: &[&SweepRow], path: &Path, with_text: bool) -> Result<Vec<u8>> {
    let series = group(rows, |r| Some((r.gpu_ms.median, r.error.rmse)));
    let points: Vec<(f64, f64)> = series.iter().flat_map(|s| s.points.clone()).collect();
    let front: Vec<(f64, f64)> = pareto_front(&points).iter().map(|&i| points[i]).collect();
    let layout = Layout {
        caption: "Error against GPU time (Pareto front in black)",
        x: AxisSpec {
            label: "GPU time per frame (ms, median)",
            log: false,
        },
        y: AxisSpec {
            label: "RMSE against the CPU reference (RGB, log)",
            log: true,
        },
        lines: false,
    };
    draw(path, &layout, &series, Some(&front), with_text)
}

/// GPU time against volume samples per frame (slice fragments or ray segments), per method,
/// with text or without: the PNG, not written; `path` names it in errors.
pub fn time_vs_samples_png(rows: &[&SweepRow], path: &Path, with_text: bool) -> Result<Vec<u8>> {
    let series = group(rows, |r| r.samples.map(|s| (s as f64, r.gpu_ms.median)));
    let layout = Layout {
        caption: "GPU time against samples per frame",
        x: AxisSpec {
            label: "volume samples per frame (slice fragments or ray segments)",
            log: false,
        },
        y: AxisSpec {
            label: "GPU time per frame (ms, median)",
            log: false,
        },
        lines: true,
    };
    draw(path, &layout, &series, None, with_text)
}
