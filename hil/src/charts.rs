//! Line charts as PNG files, for `hil plot` and the experiment reports.

use std::path::Path;

use plotters::prelude::*;

pub struct Line {
    /// Legend text, with the unit.
    pub label: String,
    pub color: RGBColor,
    pub points: Vec<(f64, f64)>,
}

pub fn draw(path: &Path, title: &str, x_desc: &str, lines: &[Line]) -> anyhow::Result<()> {
    let root = BitMapBackend::new(path, (1400, 480)).into_drawing_area();
    root.fill(&WHITE)?;
    let (mut t0, mut t1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for (t, y) in lines.iter().flat_map(|l| l.points.iter()) {
        if y.is_finite() {
            t0 = t0.min(*t);
            t1 = t1.max(*t);
            y0 = y0.min(*y);
            y1 = y1.max(*y);
        }
    }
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
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_label_formatter(&|v| format!("{v:.3e}"))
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
