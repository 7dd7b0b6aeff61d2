//! Figures as data, drawn with plotters to SVG (text) or PNG (through the located font).
//!
//! Every figure has a title and labelled axes (with units where there are any); colours come
//! from the Okabe–Ito palette, which stays readable for colour-blind readers and in print.
//! Rendering is deterministic: the same figure gives the same bytes.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::font::{ensure, FAMILY};

/// Okabe–Ito colours.
pub const PALETTE: [RGBColor; 8] = [
    RGBColor(0, 114, 178),
    RGBColor(230, 159, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(86, 180, 233),
    RGBColor(213, 94, 0),
    RGBColor(240, 228, 66),
    RGBColor(0, 0, 0),
];

/// A named series of points.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend name.
    pub name: String,
    /// (x, y) points, drawn in order.
    pub points: Vec<(f64, f64)>,
    /// Optional ± band around y per point (same length as `points`).
    pub band: Option<Vec<f64>>,
}

/// What a figure shows.
#[derive(Debug, Clone, PartialEq)]
pub enum Plot {
    /// Lines (with optional bands), vertical markers at `vlines` (e.g. round boundaries) and
    /// optionally the diagonal y = x.
    Lines {
        /// Series.
        series: Vec<Series>,
        /// x positions of vertical markers.
        vlines: Vec<f64>,
        /// Draw y = x.
        diagonal: bool,
    },
    /// Grouped bars with error bars: categories on x, one bar per series in each.
    Bars {
        /// Category names.
        categories: Vec<String>,
        /// (series name, (mean, std) per category).
        series: Vec<(String, Vec<(f64, f64)>)>,
    },
    /// Histograms of one or more samples over shared bins.
    Histogram {
        /// (name, values).
        series: Vec<(String, Vec<f64>)>,
        /// Number of bins.
        bins: usize,
    },
    /// Points, optionally coloured by a value (colour bar label in `color_label`).
    Scatter {
        /// (name, (x, y) points) groups, each in its own colour when `values` is absent.
        groups: Vec<(String, Vec<(f64, f64)>)>,
        /// Optional colour value per point of the first group.
        values: Option<Vec<f64>>,
        /// Label of the colour value.
        color_label: String,
    },
}

/// A figure: file stem, title, axis labels and the plot.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// File stem (`beta_pdfs` → `beta_pdfs.svg`, `beta_pdfs.png`).
    pub name: String,
    /// Title drawn on the figure.
    pub title: String,
    /// x axis label.
    pub x_label: String,
    /// y axis label.
    pub y_label: String,
    /// What to draw.
    pub plot: Plot,
}

/// Figure size in pixels (PNG) / user units (SVG).
pub const SIZE: (u32, u32) = (800, 520);

type DrawResult<T> = Result<T, String>;

fn e<E: std::fmt::Debug>(x: E) -> String {
    format!("{x:?}")
}

fn range(vals: impl Iterator<Item = f64>, include_zero: bool) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in vals.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if include_zero {
        lo = lo.min(0.0);
        hi = hi.max(0.0);
    }
    if hi - lo < 1e-12 {
        return (lo - 0.5, hi + 0.5);
    }
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

/// Tick labels without trailing zeros: `30`, `0.25`, `1.5e4` stays readable.
fn tick(v: &f64) -> String {
    if v.abs() < 1e-9 {
        "0".into()
    } else if (v - v.round()).abs() < 1e-9 {
        format!("{:.0}", v)
    } else {
        // Four significant digits below 1, so ticks of a narrow small range (variances of
        // 0.0027–0.0040) stay distinct; three decimals above.
        let d = (3 - v.abs().log10().floor() as i32).clamp(3, 12) as usize;
        let s = format!("{v:.d$}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

/// Integer ticks only, for axes whose values are all integers (rounds, counts).
fn int_tick(v: &f64) -> String {
    if v.abs() < 1e-9 {
        "0".into()
    } else if (v - v.round()).abs() < 1e-9 {
        format!("{:.0}", v)
    } else {
        String::new()
    }
}

fn viridis(t: f64) -> RGBColor {
    // A few anchors of the viridis map, linearly interpolated.
    const A: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let t = t.clamp(0.0, 1.0) * 4.0;
    let i = (t.floor() as usize).min(3);
    let f = t - i as f64;
    let mix = |a: f64, b: f64| (a + (b - a) * f).round() as u8;
    RGBColor(
        mix(A[i].0, A[i + 1].0),
        mix(A[i].1, A[i + 1].1),
        mix(A[i].2, A[i + 1].2),
    )
}

type Xy =
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>;

/// Axes with the figure's labels, light grid lines and the given tick formatters.
fn mesh<DB>(
    chart: &mut ChartContext<'_, DB, Xy>,
    f: &Figure,
    font: &FontDesc<'_>,
    x_ticks: &dyn Fn(&f64) -> String,
    y_ticks: &dyn Fn(&f64) -> String,
) -> DrawResult<()>
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
{
    chart
        .configure_mesh()
        .x_desc(&f.x_label)
        .y_desc(&f.y_label)
        .label_style(font.clone())
        .axis_desc_style(font.clone())
        .light_line_style(RGBColor(235, 235, 235))
        .x_label_formatter(x_ticks)
        .y_label_formatter(y_ticks)
        .draw()
        .map_err(e)
}

fn legend<'a, DB, CT>(chart: &mut ChartContext<'a, DB, CT>, font: FontDesc<'_>) -> DrawResult<()>
where
    DB: DrawingBackend + 'a,
    DB::ErrorType: 'static,
    CT: CoordTranslate,
{
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(180, 180, 180))
        .label_font(font)
        .draw()
        .map_err(e)
}

fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, f: &Figure) -> DrawResult<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(e)?;
    let title = (FAMILY, 22).into_font();
    let label = (FAMILY, 15).into_font();
    let mut builder = ChartBuilder::on(root);
    builder
        .caption(&f.title, title)
        .margin(14)
        .x_label_area_size(48)
        .y_label_area_size(70);
    match &f.plot {
        Plot::Lines {
            series,
            vlines,
            diagonal,
        } => {
            let xs = series.iter().flat_map(|s| s.points.iter().map(|p| p.0));
            let (x0, x1) = range(xs, false);
            let ys = series.iter().flat_map(|s| {
                s.points.iter().enumerate().flat_map(move |(i, p)| {
                    let b = s.band.as_ref().map_or(0.0, |b| b[i]);
                    [p.1 - b, p.1 + b]
                })
            });
            let (y0, y1) = if *diagonal {
                (0.0, 1.0)
            } else {
                range(ys, false)
            };
            let int_x = series
                .iter()
                .all(|s| s.points.iter().all(|p| (p.0 - p.0.round()).abs() < 1e-9))
                && x1 - x0 <= 30.0;
            let mut chart = builder.build_cartesian_2d(x0..x1, y0..y1).map_err(e)?;
            mesh(
                &mut chart,
                f,
                &label,
                if int_x { &int_tick } else { &tick },
                &tick,
            )?;
            for (i, &v) in vlines.iter().enumerate() {
                let s = chart
                    .draw_series(DashedLineSeries::new(
                        [(v, y0), (v, y1)],
                        6,
                        4,
                        RGBColor(90, 90, 90).stroke_width(1),
                    ))
                    .map_err(e)?;
                if i == 0 {
                    s.label("round boundary").legend(|(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], RGBColor(90, 90, 90))
                    });
                }
            }
            if *diagonal {
                chart
                    .draw_series(LineSeries::new(
                        [(0.0, 0.0), (1.0, 1.0)],
                        RGBColor(120, 120, 120).stroke_width(1),
                    ))
                    .map_err(e)?
                    .label("perfect calibration")
                    .legend(|(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], RGBColor(120, 120, 120))
                    });
            }
            for (k, s) in series.iter().enumerate() {
                let c = PALETTE[k % PALETTE.len()];
                if let Some(b) = &s.band {
                    let upper: Vec<(f64, f64)> = s
                        .points
                        .iter()
                        .zip(b)
                        .map(|(p, d)| (p.0, p.1 + d))
                        .collect();
                    let lower: Vec<(f64, f64)> = s
                        .points
                        .iter()
                        .zip(b)
                        .rev()
                        .map(|(p, d)| (p.0, p.1 - d))
                        .collect();
                    let poly: Vec<(f64, f64)> = upper.into_iter().chain(lower).collect();
                    chart
                        .draw_series(std::iter::once(Polygon::new(poly, c.mix(0.2).filled())))
                        .map_err(e)?;
                }
                chart
                    .draw_series(LineSeries::new(s.points.iter().copied(), c.stroke_width(2)))
                    .map_err(e)?
                    .label(&s.name)
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                    });
                if s.points.len() <= 40 {
                    chart
                        .draw_series(s.points.iter().map(|&p| Circle::new(p, 3, c.filled())))
                        .map_err(e)?;
                }
            }
            legend(&mut chart, label)?;
        }
        Plot::Bars { categories, series } => {
            let n = categories.len().max(1) as f64;
            let ys = series
                .iter()
                .flat_map(|(_, v)| v.iter().flat_map(|(m, s)| [m - s, m + s]));
            let (y0, y1) = range(ys, true);
            let cats = categories.clone();
            let mut chart = builder.build_cartesian_2d(0.0..n, y0..y1).map_err(e)?;
            chart
                .configure_mesh()
                .x_desc(&f.x_label)
                .y_desc(&f.y_label)
                .label_style(label.clone())
                .axis_desc_style(label.clone())
                .disable_x_mesh()
                .y_label_formatter(&tick)
                .x_labels(categories.len() * 2 + 1)
                .x_label_formatter(&move |x: &f64| {
                    let i = x.floor() as usize;
                    if (x - i as f64 - 0.5).abs() < 1e-6 && i < cats.len() {
                        cats[i].clone()
                    } else {
                        String::new()
                    }
                })
                .draw()
                .map_err(e)?;
            let k = series.len().max(1) as f64;
            let w = 0.8 / k;
            for (j, (name, vals)) in series.iter().enumerate() {
                let c = PALETTE[j % PALETTE.len()];
                let x = |i: usize| i as f64 + 0.1 + w * j as f64;
                chart
                    .draw_series(vals.iter().enumerate().map(|(i, &(m, _))| {
                        Rectangle::new([(x(i), 0.0), (x(i) + w * 0.9, m)], c.filled())
                    }))
                    .map_err(e)?
                    .label(name)
                    .legend(move |(x, y)| {
                        Rectangle::new([(x, y - 5), (x + 14, y + 5)], c.filled())
                    });
                // Error bars only where there is a spread to show.
                chart
                    .draw_series(vals.iter().enumerate().filter(|(_, v)| v.1 > 0.0).map(
                        |(i, &(m, s))| {
                            let xc = x(i) + w * 0.45;
                            ErrorBar::new_vertical(xc, m - s, m, m + s, BLACK.stroke_width(1), 8)
                        },
                    ))
                    .map_err(e)?;
            }
            // One series is what the title names; its legend box would only hide a bar.
            if series.len() > 1 {
                legend(&mut chart, label)?;
            }
        }
        Plot::Histogram { series, bins } => {
            let bins = (*bins).max(1);
            let (x0, x1) = range(series.iter().flat_map(|(_, v)| v.iter().copied()), false);
            let width = (x1 - x0) / bins as f64;
            let counts: Vec<Vec<usize>> = series
                .iter()
                .map(|(_, v)| {
                    let mut c = vec![0usize; bins];
                    for &x in v.iter().filter(|x| x.is_finite()) {
                        let b = (((x - x0) / width) as usize).min(bins - 1);
                        c[b] += 1;
                    }
                    c
                })
                .collect();
            let ymax = counts.iter().flatten().copied().max().unwrap_or(1) as f64 * 1.08;
            let mut chart = builder
                .build_cartesian_2d(x0..x1, 0.0..ymax.max(1.0))
                .map_err(e)?;
            mesh(&mut chart, f, &label, &tick, &int_tick)?;
            for (j, ((name, _), c)) in series.iter().zip(&counts).enumerate() {
                let col = PALETTE[j % PALETTE.len()];
                chart
                    .draw_series(c.iter().enumerate().map(|(b, &n)| {
                        let l = x0 + b as f64 * width;
                        Rectangle::new([(l, 0.0), (l + width, n as f64)], col.mix(0.55).filled())
                    }))
                    .map_err(e)?
                    .label(name)
                    .legend(move |(x, y)| {
                        Rectangle::new([(x, y - 5), (x + 14, y + 5)], col.mix(0.55).filled())
                    });
            }
            legend(&mut chart, label)?;
        }
        Plot::Scatter {
            groups,
            values,
            color_label,
        } => {
            let (x0, x1) = range(
                groups.iter().flat_map(|(_, p)| p.iter().map(|q| q.0)),
                false,
            );
            let (y0, y1) = range(
                groups.iter().flat_map(|(_, p)| p.iter().map(|q| q.1)),
                false,
            );
            let mut chart = builder.build_cartesian_2d(x0..x1, y0..y1).map_err(e)?;
            mesh(&mut chart, f, &label, &tick, &tick)?;
            match values {
                Some(v) if !groups.is_empty() => {
                    let (lo, hi) = range(v.iter().copied(), false);
                    let pts = &groups[0].1;
                    chart
                        .draw_series(pts.iter().zip(v).map(|(&p, &val)| {
                            Circle::new(p, 3, viridis((val - lo) / (hi - lo)).filled())
                        }))
                        .map_err(e)?;
                    for (t, name) in [
                        (0.0, format!("{color_label} {lo:.0}")),
                        (1.0, format!("{color_label} {hi:.0}")),
                    ] {
                        let c = viridis(t);
                        chart
                            .draw_series(std::iter::once(Circle::new(
                                (f64::NAN, f64::NAN),
                                0,
                                c.filled(),
                            )))
                            .map_err(e)?
                            .label(name)
                            .legend(move |(x, y)| Circle::new((x + 7, y), 5, c.filled()));
                    }
                }
                _ => {
                    for (j, (name, pts)) in groups.iter().enumerate() {
                        let c = PALETTE[j % PALETTE.len()];
                        chart
                            .draw_series(
                                pts.iter().map(|&p| Circle::new(p, 3, c.mix(0.8).filled())),
                            )
                            .map_err(e)?
                            .label(name)
                            .legend(move |(x, y)| Circle::new((x + 7, y), 5, c.filled()));
                    }
                }
            }
            legend(&mut chart, label)?;
        }
    }
    root.present().map_err(e)?;
    Ok(())
}

/// The figure as an SVG document.
pub fn svg(f: &Figure) -> DrawResult<String> {
    // Text is laid out with the font's metrics in SVG too.
    ensure()?;
    let mut s = String::new();
    {
        let root = SVGBackend::with_string(&mut s, SIZE).into_drawing_area();
        draw(&root, f)?;
    }
    Ok(s)
}

/// Writes the figure as a PNG file at `path` (which must end in `.png`).
pub fn png(f: &Figure, path: &Path) -> DrawResult<()> {
    ensure()?;
    let root = BitMapBackend::new(path, SIZE).into_drawing_area();
    draw(&root, f)
}

#[cfg(test)]
mod tests {
    use super::{svg, tick, Figure, Plot};

    #[test]
    fn a_bar_chart_of_one_series_has_no_legend_box_over_its_bars() {
        // Regression: the UAPA − CPL figure's single-series legend covered its last bar.
        let fig = |series: Vec<(String, Vec<(f64, f64)>)>| Figure {
            name: "bars".into(),
            title: "t".into(),
            x_label: "x".into(),
            y_label: "y".into(),
            plot: Plot::Bars {
                categories: vec!["a".into(), "b".into()],
                series,
            },
        };
        let one = svg(&fig(vec![(
            "only series".into(),
            vec![(1.0, 0.5), (-1.0, 0.5)],
        )]))
        .expect("svg");
        assert!(!one.contains("only series"), "a legend was drawn");
        let two = svg(&fig(vec![
            ("first".into(), vec![(1.0, 0.5), (2.0, 0.5)]),
            ("second".into(), vec![(1.5, 0.5), (2.5, 0.5)]),
        ]))
        .expect("svg");
        assert!(two.contains("first") && two.contains("second"));
    }

    #[test]
    fn ticks_of_a_narrow_small_range_stay_distinct() {
        // Regression: 0.0036 and 0.0037 both printed as "0.004".
        assert_eq!(tick(&0.0036), "0.0036");
        assert_eq!(tick(&0.0037), "0.0037");
        assert_eq!(tick(&0.25), "0.25");
        assert_eq!(tick(&30.5), "30.5");
        assert_eq!(tick(&1234.5678), "1234.568");
        assert_eq!(tick(&-0.125), "-0.125");
        assert_eq!(tick(&40.0), "40");
        assert_eq!(tick(&0.0), "0");
    }
}
