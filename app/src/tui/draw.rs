//! Small drawing helpers shared by the screens: number formats, Beta-pdf sparklines,
//! scaled series and the density chart.

use ratatui::layout::Rect;
use ratatui::style::{Color, Style};
use ratatui::symbols::Marker;
use ratatui::text::Line;
use ratatui::widgets::{Axis, Block, Chart, Dataset, GraphType};
use ratatui::Frame;
use uapa_core::diagnostics::BetaPosterior;

const BARS: [char; 8] = ['▁', '▂', '▃', '▄', '▅', '▆', '▇', '█'];

/// A number in at most `w` characters, `—` when missing.
pub fn num(x: f64, prec: usize) -> String {
    // No "-0.00": a value that rounds to zero prints as zero.
    let x = if x.abs() < 0.5 * 10f64.powi(-(prec as i32)) && x.abs() < 1e-12 {
        0.0
    } else {
        x
    };
    if x.is_nan() {
        "—".into()
    } else if x != 0.0 && (x.abs() >= 1e5 || x.abs() < 10f64.powi(-(prec as i32))) {
        format!("{x:.1e}")
    } else {
        format!("{x:.prec$}")
    }
}

/// The Beta density drawn in `width` block characters over (0, 1), scaled to its peak.
pub fn pdf_spark(p: &BetaPosterior, width: usize) -> String {
    let ys: Vec<f64> = (0..width)
        .map(|i| p.pdf((i as f64 + 0.5) / width as f64))
        .map(|y| if y.is_finite() { y } else { 0.0 })
        .collect();
    let top = ys.iter().cloned().fold(0.0, f64::max);
    ys.iter()
        .map(|&y| {
            if top <= 0.0 {
                ' '
            } else {
                BARS[((y / top) * 7.0).round().clamp(0.0, 7.0) as usize]
            }
        })
        .collect()
}

/// A series of values as one line of block characters, on a shared scale `lo..hi`, at
/// most `width` wide (averaging neighbours when longer).
pub fn series_spark(xs: &[f64], lo: f64, hi: f64, width: usize) -> String {
    if xs.is_empty() || width == 0 {
        return String::new();
    }
    let n = xs.len().min(width);
    (0..n)
        .map(|i| {
            let (a, b) = (
                i * xs.len() / n,
                ((i + 1) * xs.len() / n).max(i * xs.len() / n + 1),
            );
            let v = xs[a..b].iter().sum::<f64>() / (b - a) as f64;
            let t = if hi > lo { (v - lo) / (hi - lo) } else { 0.5 };
            BARS[(t * 7.0).round().clamp(0.0, 7.0) as usize]
        })
        .collect()
}

/// Colours of the series in charts, in order.
pub const COLORS: [Color; 6] = [
    Color::Cyan,
    Color::Magenta,
    Color::Yellow,
    Color::Green,
    Color::Red,
    Color::Blue,
];

/// Beta densities in one chart over (0, 1).
pub fn pdf_chart(f: &mut Frame, area: Rect, title: &str, ps: &[(String, BetaPosterior)]) {
    let pts: Vec<Vec<(f64, f64)>> = ps
        .iter()
        .map(|(_, p)| {
            (1..100)
                .map(|i| {
                    let x = i as f64 / 100.0;
                    let y = p.pdf(x);
                    (x, if y.is_finite() { y.min(50.0) } else { 50.0 })
                })
                .collect()
        })
        .collect();
    let top = pts
        .iter()
        .flatten()
        .map(|p| p.1)
        .fold(0.0, f64::max)
        .max(1e-9);
    let data = ps
        .iter()
        .zip(&pts)
        .enumerate()
        .map(|(i, ((name, _), p))| {
            Dataset::default()
                .name(name.clone())
                .marker(Marker::Braille)
                .graph_type(GraphType::Line)
                .style(Style::default().fg(COLORS[i % COLORS.len()]))
                .data(p)
        })
        .collect();
    line_chart(f, area, title, data, [0.0, 1.0], [0.0, top * 1.05], "φ");
}

/// A line chart with numeric axis labels at both ends.
pub fn line_chart(
    f: &mut Frame,
    area: Rect,
    title: &str,
    data: Vec<Dataset>,
    x: [f64; 2],
    y: [f64; 2],
    x_name: &str,
) {
    let lab = |v: f64| Line::from(num(v, 2));
    let chart = Chart::new(data)
        .block(Block::bordered().title(title.to_string()))
        .x_axis(
            Axis::default()
                .title(x_name.to_string())
                .bounds(x)
                .labels(vec![lab(x[0]), lab(x[1])]),
        )
        .y_axis(Axis::default().bounds(y).labels(vec![lab(y[0]), lab(y[1])]));
    f.render_widget(chart, area);
}

/// Bounds of finite values, widened a little; `[0, 1]` when there are none.
pub fn bounds(xs: impl Iterator<Item = f64>) -> [f64; 2] {
    let (lo, hi) = xs
        .filter(|x| x.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
            (a.min(x), b.max(x))
        });
    if !lo.is_finite() {
        return [0.0, 1.0];
    }
    let pad = ((hi - lo) * 0.05).max(1e-9);
    [lo - pad, hi + pad]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sparks() {
        let p = BetaPosterior::new(5.0, 5.0).unwrap();
        let s = pdf_spark(&p, 10);
        assert_eq!(s.chars().count(), 10);
        // Symmetric and peaked in the middle.
        let c: Vec<char> = s.chars().collect();
        assert_eq!(c[4], '█');
        assert_eq!(c[0], c[9]);
        assert_eq!(series_spark(&[0.0, 1.0, 2.0], 0.0, 2.0, 10), "▁▅█");
        assert_eq!(series_spark(&[0.0, 0.0, 2.0, 2.0], 0.0, 2.0, 2), "▁█");
        assert_eq!(num(f64::NAN, 2), "—");
        assert_eq!(num(0.5, 2), "0.50");
        assert_eq!(num(123456.0, 1), "1.2e5");
        assert_eq!(bounds([1.0, f64::NAN, 3.0].into_iter()), [0.9, 3.1]);
    }
}
