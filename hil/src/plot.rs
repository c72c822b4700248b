//! `hil plot`: the standard views of a recording as PNG files, for reports and for looking at a
//! run without a viewer.

use std::path::Path;
use std::process::ExitCode;

use anyhow::Context;
use hil_logger::Recording;
use hil_loop::views::{View, standard_views, unit};
use hil_services::settings::BadInput;
use plotters::prelude::*;

struct Line {
    label: String,
    color: RGBColor,
    points: Vec<(f64, f64)>,
}

pub fn plot(mcap: &Path, out: &Path) -> anyhow::Result<ExitCode> {
    let recording = Recording::read(mcap).map_err(BadInput::from_display)?;
    let models = recording.loop_models().map_err(BadInput::from_display)?;
    let views = standard_views(&models.layouts, models.plant.inputs(), models.tracked);
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let mut written = 0;
    for (i, view) in views.iter().enumerate() {
        let lines = lines_of(&recording, view, models.tracked);
        if lines.iter().all(|l| l.points.is_empty()) {
            continue;
        }
        let path = out.join(format!("{:02}-{}.png", i + 1, slug(&view.name)));
        draw(&path, &view.name, &lines).with_context(|| format!("drawing {}", path.display()))?;
        println!("{}", path.display());
        written += 1;
    }
    if written == 0 {
        return Err(BadInput(format!("{}: nothing to plot", mcap.display())).into());
    }
    Ok(ExitCode::SUCCESS)
}

fn lines_of(recording: &Recording, view: &View, tracked: (usize, usize)) -> Vec<Line> {
    view.series
        .iter()
        .map(|s| {
            let color = RGBColor(s.color[0], s.color[1], s.color[2]);
            let points = match s.source {
                // columns[0] is time_s, the signals follow.
                Some((stream, index)) => recording
                    .channel(stream.name())
                    .map(|c| {
                        c.columns[0]
                            .iter()
                            .zip(&c.columns[index + 1])
                            .map(|(t, v)| (*t, *v))
                            .collect()
                    })
                    .unwrap_or_default(),
                None => match (recording.channel("reference"), recording.channel("sensor")) {
                    (Some(r), Some(y)) => r.columns[0]
                        .iter()
                        .zip(
                            r.columns[tracked.1 + 1]
                                .iter()
                                .zip(&y.columns[tracked.0 + 1]),
                        )
                        .map(|(t, (r, y))| (*t, r - y))
                        .collect(),
                    _ => Vec::new(),
                },
            };
            Line {
                label: s.label.clone(),
                color,
                points,
            }
        })
        .collect()
}

fn draw(path: &Path, title: &str, lines: &[Line]) -> anyhow::Result<()> {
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
        .x_desc("time [s]")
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
            .label(format!("{} [{}]", line.label, unit(&line.label)))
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

fn slug(name: &str) -> String {
    let mut s: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '-'
            }
        })
        .collect();
    while s.contains("--") {
        s = s.replace("--", "-");
    }
    s.trim_matches('-').to_string()
}
