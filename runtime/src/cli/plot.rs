//! `eima plot RECORDING.mcap -o FIG.svg [--signal NAME[+NAME…][:INDEX]]`: a
//! signal of a recorded run against time, with a labelled vertical line at
//! every state change — the paper's Fig. 7.
//!
//! The default signal is the total tactile load: the sum of every value of
//! every recorded `weiss.*` array (both seed platforms carry Weiss arrays:
//! the PG70's pads, the Barrett's fingertips), in counts. `--signal` names
//! one channel or a `+`-joined sum of channels, optionally one value of each
//! (`:INDEX`), e.g. `--signal jr3.wrench:2` for the JR3's force along the
//! tool's z, or `--signal pg70.force`.
//!
//! The figure is SVG written here, its text as SVG text (no font files);
//! the plotting crate the issue names is not available to this build.

use std::{collections::BTreeMap, fmt::Write as _, path::PathBuf};

use eima_runtime::exit;
use serde_json::Value;

use super::{Failure, validate::write_whole};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The recording (`eima run --record`).
    recording: PathBuf,
    /// The figure to write (.svg).
    #[arg(short, long, value_name = "FIG.svg")]
    out: PathBuf,
    /// What to plot: CHANNEL, CHANNEL:INDEX, or a sum A+B…; default: every `weiss.*` array summed.
    #[arg(long, value_name = "NAME")]
    signal: Option<String>,
}

/// What a recording holds for a plot.
struct Series {
    /// (time s, value).
    points: Vec<(f64, f64)>,
    /// (time s, state entered).
    states: Vec<(f64, String)>,
    label: String,
}

/// One term of the signal: a channel and optionally one of its values.
struct Term {
    channel: String,
    index: Option<usize>,
}

fn parse_signal(spec: &str) -> Result<Vec<Term>, String> {
    spec.split('+')
        .map(|t| {
            let t = t.trim();
            let (channel, index) = match t.split_once(':') {
                Some((c, i)) => {
                    (c, Some(i.parse::<usize>().map_err(|_| format!("`{t}`: the index after `:` must be a number"))?))
                }
                None => (t, None),
            };
            if channel.is_empty() {
                return Err(format!("`{spec}` names an empty channel"));
            }
            Ok(Term { channel: channel.to_owned(), index })
        })
        .collect()
}

fn read(bytes: &[u8], signal: Option<&str>) -> Result<Series, String> {
    let terms = signal.map(parse_signal).transpose()?;
    let mut latest: BTreeMap<String, f64> = BTreeMap::new();
    let mut points = Vec::new();
    let mut states = Vec::new();
    let mut seen = std::collections::BTreeSet::new();
    if !bytes.starts_with(mcap::MAGIC) {
        return Err("not an MCAP recording (it does not start with MCAP's magic bytes)".to_owned());
    }
    let stream = mcap::MessageStream::new(bytes).map_err(|e| format!("not an MCAP recording: {e}"))?;
    for message in stream {
        let message = message.map_err(|e| format!("the recording is damaged: {e}"))?;
        let topic = message.channel.topic.as_str();
        let body: Value = serde_json::from_slice(&message.data).map_err(|e| format!("{topic}: not JSON: {e}"))?;
        let time = body["time_s"].as_f64().unwrap_or(message.log_time as f64 * 1e-9);
        if topic == "/state" {
            states.push((time, body["state"].as_str().unwrap_or("?").to_owned()));
            continue;
        }
        let Some(channel) = topic.strip_prefix("/sensor/") else { continue };
        seen.insert(channel.to_owned());
        let values: Vec<f64> =
            body["values"].as_array().map(|v| v.iter().filter_map(Value::as_f64).collect()).unwrap_or_default();
        let part = match &terms {
            None if channel.starts_with("weiss.") => Some(values.iter().sum::<f64>()),
            None => None,
            Some(terms) => terms
                .iter()
                .filter(|t| t.channel == channel)
                .map(|t| match t.index {
                    Some(i) => values.get(i).copied(),
                    None => Some(values.iter().sum()),
                })
                .try_fold(0.0, |a, v| v.map(|v| a + v))
                .filter(|_| terms.iter().any(|t| t.channel == channel)),
        };
        if let Some(v) = part {
            latest.insert(channel.to_owned(), v);
            points.push((time, latest.values().sum()));
        }
    }
    if states.is_empty() {
        return Err("the recording has no /state topic: is it an `eima run --record` recording?".to_owned());
    }
    let label = match (&terms, signal) {
        (Some(terms), Some(spec)) => {
            if let Some(t) = terms.iter().find(|t| !seen.contains(&t.channel)) {
                let known: Vec<&str> = seen.iter().map(String::as_str).collect();
                return Err(format!("no channel `{}` was recorded; recorded: {}", t.channel, known.join(", ")));
            }
            spec.to_owned()
        }
        _ => {
            if points.is_empty() {
                return Err("the recording has no weiss.* tactile arrays: name the signal with --signal".to_owned());
            }
            "total tactile load (counts, all weiss.* arrays)".to_owned()
        }
    };
    Ok(Series { points, states, label })
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// A "nice" tick step for a range.
fn tick_step(span: f64) -> f64 {
    let raw = span / 6.0;
    let p = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 5.0, 10.0].iter().map(|m| m * p).find(|s| *s >= raw).unwrap_or(10.0 * p)
}

fn svg(series: &Series, title: &str) -> String {
    let (w, h, left, right, top, bottom) = (960.0, 420.0, 70.0, 20.0, 40.0, 50.0);
    let t_end =
        series.points.iter().map(|p| p.0).chain(series.states.iter().map(|s| s.0)).fold(0.0, f64::max).max(1e-3);
    let v_max = series.points.iter().map(|p| p.1).fold(0.0, f64::max).max(1e-9) * 1.1;
    let v_min = series.points.iter().map(|p| p.1).fold(0.0, f64::min).min(0.0);
    let x = |t: f64| left + (w - left - right) * t / t_end;
    let y = |v: f64| h - bottom - (h - top - bottom) * (v - v_min) / (v_max - v_min);
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" font-family=\"sans-serif\" font-size=\"12\">\n\
         <rect width=\"{w}\" height=\"{h}\" fill=\"white\"/>\n<text x=\"{left}\" y=\"22\" font-size=\"14\">{}</text>\n",
        escape(title)
    );
    // Axes and ticks.
    let _ = writeln!(
        s,
        "<line x1=\"{left}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"black\"/><line x1=\"{left}\" y1=\"{top}\" x2=\"{left}\" y2=\"{}\" stroke=\"black\"/>",
        h - bottom,
        w - right,
        h - bottom,
        h - bottom
    );
    let dt = tick_step(t_end);
    let mut t = 0.0;
    while t <= t_end + 1e-9 {
        let _ = writeln!(s, "<text x=\"{:.1}\" y=\"{}\" text-anchor=\"middle\">{t:.1}</text>", x(t), h - bottom + 16.0);
        t += dt;
    }
    let dv = tick_step(v_max - v_min);
    let mut v = (v_min / dv).ceil() * dv;
    while v <= v_max + 1e-9 {
        let _ = writeln!(s, "<text x=\"{}\" y=\"{:.1}\" text-anchor=\"end\">{v}</text>", left - 6.0, y(v) + 4.0);
        v += dv;
    }
    let _ = writeln!(
        s,
        "<text x=\"{:.1}\" y=\"{}\" text-anchor=\"middle\">time (s)</text>",
        (left + w - right) / 2.0,
        h - 12.0
    );
    let _ = writeln!(
        s,
        "<text x=\"16\" y=\"{:.1}\" text-anchor=\"middle\" transform=\"rotate(-90 16 {:.1})\">{}</text>",
        (top + h - bottom) / 2.0,
        (top + h - bottom) / 2.0,
        escape(&series.label)
    );
    // State changes (every entry after the initial state's).
    for (t, name) in series.states.iter().skip(1) {
        let _ = writeln!(
            s,
            "<line class=\"state-change\" x1=\"{0:.1}\" y1=\"{top}\" x2=\"{0:.1}\" y2=\"{1}\" stroke=\"#888\" stroke-dasharray=\"4 3\"/>\
             <text x=\"{2:.1}\" y=\"{3}\" transform=\"rotate(-90 {2:.1} {3})\" text-anchor=\"end\" font-size=\"11\" fill=\"#444\">{4}</text>",
            x(*t),
            h - bottom,
            x(*t) + 11.0,
            top + 4.0,
            escape(name)
        );
    }
    // The signal, thinned to at most ~3000 points.
    let stride = (series.points.len() / 3000).max(1);
    let mut path = String::new();
    for (i, (t, v)) in series.points.iter().enumerate() {
        if i % stride == 0 || i + 1 == series.points.len() {
            let _ = write!(path, "{:.1},{:.1} ", x(*t), y(*v));
        }
    }
    let _ = writeln!(
        s,
        "<polyline class=\"signal\" fill=\"none\" stroke=\"#1f5fbf\" stroke-width=\"1.5\" points=\"{}\"/>",
        path.trim_end()
    );
    s.push_str("</svg>\n");
    s
}

pub fn run(args: &Args) -> Result<u8, Failure> {
    if args.out.extension().is_none_or(|e| e != "svg") {
        return Err(Failure::new(
            exit::USAGE,
            format!("{}: eima plot writes SVG; name the figure *.svg", args.out.display()),
        ));
    }
    plot_file(&args.recording, &args.out, args.signal.as_deref())?;
    Ok(exit::SUCCESS)
}

/// Plots `signal` (default: the total tactile load) of `recording` into `out`.
pub fn plot_file(recording: &std::path::Path, out: &std::path::Path, signal: Option<&str>) -> Result<(), Failure> {
    let bytes = std::fs::read(recording)
        .map_err(|e| Failure::new(exit::DATA_ERROR, format!("{}: cannot read: {e}", recording.display())))?;
    let series =
        read(&bytes, signal).map_err(|e| Failure::new(exit::DATA_ERROR, format!("{}: {e}", recording.display())))?;
    let title = recording.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    write_whole(out, svg(&series, &title).as_bytes())
}
