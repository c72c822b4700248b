//! `hil plot`: the standard views of a recording as PNG files, for reports and for looking at a
//! run without a viewer.

use std::path::Path;
use std::process::ExitCode;

use anyhow::Context;
use hil_recording::Recording;
use hil_recording::views::{View, standard_views};
use hil_runtime::cli::BadInput;
use plotters::prelude::RGBColor;

use hil_figures::{Line, draw};

pub fn plot(mcap: &Path, out: &Path) -> anyhow::Result<ExitCode> {
    let recording = Recording::read(mcap).map_err(BadInput::from_display)?;
    let plan = recording.plan().map_err(BadInput::from_display)?;
    let views = standard_views(&plan.layouts, plan.inputs, plan.tracked);
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let mut written = 0;
    for (i, view) in views.iter().enumerate() {
        let lines = lines_of(&recording, view, plan.tracked);
        if lines.iter().all(|l| l.points.is_empty()) {
            continue;
        }
        let path = out.join(format!("{:02}-{}.png", i + 1, slug(&view.name)));
        draw(&path, &view.name, "time [s]", &lines)
            .with_context(|| format!("drawing {}", path.display()))?;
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
                label: format!("{} [{}]", s.label, s.unit),
                color,
                points,
            }
        })
        .collect()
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
