//! Charts as PNG files, for `hil plot`, the studies' reports and identification's evidence:
//! lines against time, dots against a variable, a map over a grid.

use std::path::Path;

use plotters::prelude::*;

#[derive(Debug, thiserror::Error)]
#[error("drawing {path}: {detail}")]
pub struct FigureError {
    pub path: String,
    pub detail: String,
}

type Drawn = Result<(), Box<dyn std::error::Error>>;

fn named(path: &Path, drawn: Drawn) -> Result<(), FigureError> {
    drawn.map_err(|e| FigureError {
        path: path.display().to_string(),
        detail: e.to_string(),
    })
}

/// The colours of successive lines (matplotlib's "tab10").
pub const PALETTE: [RGBColor; 7] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
];

/// A sampled signal as points against time, scaled (e.g. to µm).
pub fn sampled(values: &[f64], dt: f64, scale: f64) -> Vec<(f64, f64)> {
    values
        .iter()
        .enumerate()
        .map(|(k, v)| (k as f64 * dt, v * scale))
        .collect()
}

pub struct Line {
    /// Legend text, with the unit.
    pub label: String,
    pub color: RGBColor,
    pub points: Vec<(f64, f64)>,
}

/// A tick label as a plain number with as many decimals as an axis spanning `span` needs to
/// tell its ticks apart (plotters puts eight to ten on it): `-1100`, `0.25`, `0.0012`, never
/// `-1.100e3`. Callers scale their data to a unit that keeps the numbers short (µm, ms).
pub fn tick_label(value: f64, span: f64) -> String {
    let step = (span.abs() / 8.0).max(f64::MIN_POSITIVE);
    let decimals = (-step.log10().floor()).clamp(0.0, 9.0) as usize;
    // `+ 0.0` turns a negative zero into a positive one: no "-0" tick.
    format!("{:.*}", decimals, value + 0.0)
}

/// The box around the lines' finite points: (x min, x max, y min, y max).
fn extent(lines: &[Line]) -> (f64, f64, f64, f64) {
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for (x, y) in lines.iter().flat_map(|l| l.points.iter()) {
        if x.is_finite() && y.is_finite() {
            x0 = x0.min(*x);
            x1 = x1.max(*x);
            y0 = y0.min(*y);
            y1 = y1.max(*y);
        }
    }
    (x0, x1, y0, y1)
}

/// Lines against `x_desc` (usually time), with a legend.
pub fn draw(path: &Path, title: &str, x_desc: &str, lines: &[Line]) -> Result<(), FigureError> {
    named(path, draw_lines(path, title, x_desc, lines))
}

fn draw_lines(path: &Path, title: &str, x_desc: &str, lines: &[Line]) -> Drawn {
    let root = BitMapBackend::new(path, (1400, 480)).into_drawing_area();
    root.fill(&WHITE)?;
    let (t0, mut t1, y0, y1) = extent(lines);
    if t1 <= t0 {
        t1 = t0 + 1.0;
    }
    let pad = ((y1 - y0) * 0.05).max(1e-12);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 24))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(90)
        .build_cartesian_2d(t0..t1, (y0 - pad)..(y1 + pad))?;
    let (x_span, y_span) = (t1 - t0, y1 - y0 + 2.0 * pad);
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .x_label_formatter(&|v| tick_label(*v, x_span))
        .y_label_formatter(&|v| tick_label(*v, y_span))
        .draw()?;
    for line in lines {
        let color = line.color;
        // A few thousand points per line are all a 1400-pixel-wide picture can show.
        let step = (line.points.len() / 4000).max(1);
        chart
            .draw_series(LineSeries::new(
                line.points.iter().step_by(step).copied(),
                color.stroke_width(2),
            ))?
            .label(line.label.clone())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(3))
            });
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}

/// A map of `value(x, y)` over a grid, red for positive and blue for negative values, white
/// at zero; the caption gives the scale.
pub fn heatmap(
    path: &Path,
    title: &str,
    (x_desc, y_desc): (&str, &str),
    (x_range, y_range): (std::ops::Range<f64>, std::ops::Range<f64>),
    cells: (usize, usize),
    value: impl Fn(f64, f64) -> f64,
) -> Result<(), FigureError> {
    named(
        path,
        draw_heatmap(
            path,
            title,
            (x_desc, y_desc),
            (x_range, y_range),
            cells,
            value,
        ),
    )
}

fn draw_heatmap(
    path: &Path,
    title: &str,
    (x_desc, y_desc): (&str, &str),
    (x_range, y_range): (std::ops::Range<f64>, std::ops::Range<f64>),
    cells: (usize, usize),
    value: impl Fn(f64, f64) -> f64,
) -> Drawn {
    let root = BitMapBackend::new(path, (1200, 700)).into_drawing_area();
    root.fill(&WHITE)?;
    let (nx, ny) = cells;
    let dx = (x_range.end - x_range.start) / nx as f64;
    let dy = (y_range.end - y_range.start) / ny as f64;
    let grid: Vec<(f64, f64, f64)> = (0..nx)
        .flat_map(|i| (0..ny).map(move |j| (i, j)))
        .map(|(i, j)| {
            let x = x_range.start + (i as f64 + 0.5) * dx;
            let y = y_range.start + (j as f64 + 0.5) * dy;
            (x, y, value(x, y))
        })
        .collect();
    let top = grid
        .iter()
        .fold(0.0_f64, |m, c| m.max(c.2.abs()))
        .max(1e-300);
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!("{title} (full colour = ±{top:.3})"),
            ("sans-serif", 22),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(x_range.clone(), y_range.clone())?;
    let (x_span, y_span) = (x_range.end - x_range.start, y_range.end - y_range.start);
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .x_label_formatter(&|v| tick_label(*v, x_span))
        .y_label_formatter(&|v| tick_label(*v, y_span))
        .draw()?;
    chart.draw_series(grid.iter().map(|&(x, y, v)| {
        let s = (v / top).clamp(-1.0, 1.0);
        let fade = |full: u8| (255.0 - (255.0 - full as f64) * s.abs()) as u8;
        let color = if s >= 0.0 {
            RGBColor(255, fade(40), fade(40))
        } else {
            RGBColor(fade(40), fade(40), 255)
        };
        Rectangle::new(
            [(x - dx / 2.0, y - dy / 2.0), (x + dx / 2.0, y + dy / 2.0)],
            color.filled(),
        )
    }))?;
    root.present()?;
    Ok(())
}

/// Points as dots, one colour per series: a residual against what might explain it.
pub fn scatter(
    path: &Path,
    title: &str,
    axes: (&str, &str),
    series: &[Line],
) -> Result<(), FigureError> {
    named(path, draw_scatter(path, title, axes, series))
}

fn draw_scatter(
    path: &Path,
    title: &str,
    (x_desc, y_desc): (&str, &str),
    series: &[Line],
) -> Drawn {
    let root = BitMapBackend::new(path, (1000, 640)).into_drawing_area();
    root.fill(&WHITE)?;
    let (x0, mut x1, y0, mut y1) = extent(series);
    if x1 <= x0 {
        x1 = x0 + 1.0;
    }
    if y1 <= y0 {
        y1 = y0 + 1.0;
    }
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .x_label_formatter(&|v| tick_label(*v, x1 - x0))
        .y_label_formatter(&|v| tick_label(*v, y1 - y0))
        .draw()?;
    for line in series {
        let color = line.color;
        chart
            .draw_series(
                line.points
                    .iter()
                    .filter(|(x, y)| x.is_finite() && y.is_finite())
                    .map(|&p| Circle::new(p, 2, color.mix(0.6).filled())),
            )?
            .label(line.label.clone())
            .legend(move |(x, y)| Circle::new((x + 10, y), 4, color.filled()));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}
pub use plotters::style::RGBColor;

#[cfg(test)]
mod tests {
    use super::tick_label;

    #[test]
    fn tick_labels_are_plain_numbers_with_the_decimals_their_axis_needs() {
        // A force axis from -1200 N to 0: ticks every 100 or 200.
        assert_eq!(tick_label(-1100.0, 1200.0), "-1100");
        assert_eq!(tick_label(-100.0, 1200.0), "-100");
        assert_eq!(tick_label(0.0, 1200.0), "0");
        assert_eq!(tick_label(-0.0, 1200.0), "0", "no negative zero");
        // Seconds over 0.5 s, micrometres over 0.02.
        assert_eq!(tick_label(0.25, 0.5), "0.25");
        assert_eq!(tick_label(0.125, 0.5), "0.12");
        assert_eq!(tick_label(0.0125, 0.02), "0.013");
        assert_eq!(tick_label(42.0, 100.0), "42");
        assert_eq!(tick_label(7.5, 30.0), "8", "ticks 3 apart need no decimals");
        // Ten seconds of a run (a hair short of 10): whole seconds.
        assert_eq!(tick_label(1.0, 9.999), "1");
        assert_eq!(tick_label(0.0008, 0.0018), "0.0008");
        // Degenerate spans still give a number.
        assert_eq!(tick_label(3.0, 0.0), "3.000000000");
    }
}
