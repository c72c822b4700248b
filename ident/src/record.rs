//! A record: the columns identification reads from a CSV file or an MCAP recording of `hil up`,
//! checked (a fixed sample time, finite values, enough samples) and reduced to position,
//! drive force, and the optional load, reference and input disturbance.

use std::path::Path;

use hil_scenarios::table::Table;

use crate::{IdentError, IdentOptions, IdentResult};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum InputHold {
    /// Held from its sample to the next (a drive's zero-order hold; the loop's contract).
    #[default]
    Zoh,
    /// Taken at its sample alone, as the EMPS benchmark's IDIM-LS does.
    None,
}

/// A record reduced to what identification needs, at its own sample rate.
#[derive(Debug, Clone)]
pub struct Record {
    pub name: String,
    pub dt_s: f64,
    pub position: Vec<f64>,
    pub force: Vec<f64>,
    pub load: Option<Vec<f64>>,
    pub reference: Option<Vec<f64>>,
    pub input_disturbance: Option<Vec<f64>>,
    pub input_gain: f64,
    /// Samples at its start that the open-loop simulation's rms leaves out.
    pub init_window: usize,
    /// How its input acts between samples.
    pub input_hold: InputHold,
}

impl Record {
    /// A record of one period of a periodic steady state (a multisine's), twice over: a
    /// simulation from its measured start settles over the first period (a hysteresis's state,
    /// a resonance's transient) and is judged on the second, which the initialisation window
    /// then covers the first of.
    pub fn one_period_twice(&self) -> Record {
        let twice = |v: &[f64]| [v, v].concat();
        Record {
            name: self.name.clone(),
            position: twice(&self.position),
            force: twice(&self.force),
            load: self.load.as_deref().map(twice),
            reference: self.reference.as_deref().map(twice),
            input_disturbance: self.input_disturbance.as_deref().map(twice),
            init_window: self.position.len(),
            ..*self
        }
    }
}

/// The columns `names` of the record; the first is its time unless `timed` is false.
fn read_columns(path: &Path, names: &[&str], timed: bool) -> IdentResult<(Vec<Vec<f64>>, String)> {
    let shown = path.display().to_string();
    if path.extension().is_some_and(|e| e == "mcap") {
        let rec = hil_recording::Recording::read(path).map_err(IdentError::input)?;
        // Each column with the ticks of its stream's messages.
        let mut picked: Vec<(&str, &[u64], &[f64])> = Vec::new();
        for name in names {
            let found = if timed && (*name == "time_s" || *name == "t_s") {
                rec.channels
                    .first()
                    .map(|c| (c.stream(), c.ticks.as_slice(), c.columns[0].as_slice()))
            } else {
                let (stream, field) = name.split_once('.').ok_or_else(|| {
                    IdentError::Input(format!(
                        "{shown}: column `{name}`: expected <stream>.<field>"
                    ))
                })?;
                rec.channel(stream)
                    .and_then(|c| c.column(field).map(|v| (c.stream(), c.ticks.as_slice(), v)))
            };
            picked.push(found.ok_or_else(|| {
                let available: Vec<String> = rec
                    .channels
                    .iter()
                    .flat_map(|c| c.fields.iter().map(move |f| format!("{}.{f}", c.stream())))
                    .collect();
                IdentError::Input(format!(
                    "{shown}: no column `{name}` (available: {})",
                    available.join(", ")
                ))
            })?);
        }
        // The streams are joined on the tick: every one must hold ticks 0, 1, 2, … without a
        // gap; a stream that ends early (a writer that died) shortens the record to it.
        for (stream, ticks, _) in &picked {
            if let Some(i) = ticks.iter().enumerate().position(|(i, t)| *t != i as u64) {
                return Err(IdentError::Input(format!(
                    "{shown}: stream `{stream}` has tick {} where tick {i} belongs: a gap or a \
                     repeat, the streams cannot be joined",
                    ticks[i]
                )));
            }
        }
        let common = picked.iter().map(|p| p.1.len()).min().unwrap_or(0);
        let out = picked
            .iter()
            .map(|(_, _, values)| values[..common].to_vec())
            .collect();
        Ok((out, shown))
    } else {
        let table = Table::read(path).map_err(IdentError::input)?;
        let mut out = Vec::new();
        for (i, name) in names.iter().enumerate() {
            let column = if i == 0 && timed {
                table.time_column(name)
            } else {
                table.column(name)
            }
            .map_err(IdentError::input)?;
            out.push(column.to_vec());
        }
        Ok((out, shown))
    }
}

impl Record {
    /// The external force at sample `k` (zero without `--load`).
    pub fn load_at(&self, k: usize) -> f64 {
        self.load.as_ref().map_or(0.0, |l| l[k])
    }
}

/// Reads a record, only `rows` of it if given; `disturbance`: the column added to the
/// controller's output, if any.
pub fn read_record(
    path: &Path,
    args: &IdentOptions,
    rows: Option<std::ops::Range<usize>>,
    disturbance: Option<&String>,
) -> IdentResult<Record> {
    let timed = args.sample_rate_hz.is_none();
    let mut names = vec![
        args.time.as_str(),
        args.input.as_str(),
        args.output.as_str(),
    ];
    let mut optional = Vec::new();
    for column in [args.load.as_ref(), args.reference.as_ref(), disturbance] {
        optional.push(column.map(|c| {
            names.push(c);
            names.len() - 1
        }));
    }
    // Without a time column its place is filled from the sample rate.
    let read: Vec<&str> = if timed {
        names.clone()
    } else {
        names[1..].to_vec()
    };
    let (mut columns, shown) = read_columns(path, &read, timed)?;
    if let Some(hz) = args.sample_rate_hz {
        if !(hz.is_finite() && hz > 0.0) {
            return Err(IdentError::Input(format!(
                "--sample-rate-hz {hz}: not a positive rate"
            )));
        }
        let n = columns.first().map_or(0, Vec::len);
        columns.insert(0, (0..n).map(|k| k as f64 / hz).collect());
    }
    if let Some(rows) = rows {
        let n = columns[0].len();
        if rows.end > n {
            return Err(IdentError::Input(format!(
                "{shown}: rows {}..{}: the record has {n} rows",
                rows.start, rows.end
            )));
        }
        for c in &mut columns {
            *c = c[rows.clone()].to_vec();
        }
    }
    let t = &columns[0];
    if t.len() < 200 {
        return Err(IdentError::Input(format!(
            "{shown}: {} samples: need at least 200",
            t.len()
        )));
    }
    let dt = (t[t.len() - 1] - t[0]) / (t.len() - 1) as f64;
    if !(dt.is_finite() && dt > 0.0) {
        return Err(IdentError::Input(format!(
            "{shown}: `{}` does not increase",
            args.time
        )));
    }
    // Identification differentiates at a fixed sample time: a record with gaps or a changing
    // rate must be resampled first.
    if let Some(k) = t
        .windows(2)
        .position(|w| ((w[1] - w[0]) - dt).abs() > 0.01 * dt)
    {
        return Err(IdentError::Input(format!(
            "{shown}: `{}` row {}: step {:.6e} s where the record's sample time is {dt:.6e} s",
            args.time,
            k + 2,
            t[k + 1] - t[k]
        )));
    }
    for (name, c) in names.iter().zip(&columns) {
        if let Some(i) = c.iter().position(|v| !v.is_finite()) {
            return Err(IdentError::Input(format!(
                "{shown}: `{name}` row {}: not a number",
                i + 1
            )));
        }
    }
    Ok(Record {
        name: shown,
        dt_s: dt,
        position: columns[2].clone(),
        force: columns[1].iter().map(|v| v * args.input_gain).collect(),
        load: optional[0].map(|i| columns[i].iter().map(|v| v * args.load_gain).collect()),
        reference: optional[1].map(|i| columns[i].clone()),
        input_disturbance: optional[2].map(|i| columns[i].clone()),
        input_gain: args.input_gain,
        init_window: args.init_window,
        input_hold: args.input_hold,
    })
}
