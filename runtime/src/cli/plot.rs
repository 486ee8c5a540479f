//! `eima plot RECORDING.mcap -o FIG.svg|FIG.png [--signal NAME[+NAME…][:INDEX]]`:
//! a signal of a recorded run against time, with a labelled vertical line at
//! every state change — the paper's Fig. 7.
//!
//! The default signal is the total tactile load: the sum of every value of
//! every recorded `weiss.*` array (both seed platforms carry Weiss arrays:
//! the PG70's pads, the Barrett's fingertips), in counts. `--signal` names
//! one channel or a `+`-joined sum of channels, optionally one value of each
//! (`:INDEX`), e.g. `--signal jr3.wrench:2` for the JR3's force along the
//! tool's z, or `--signal pg70.force`.
//!
//! The figure's extension picks its format. Both are drawn by one function
//! with `plotters`, on its SVG backend or on its bitmap backend: the same
//! layout, ticks, colours and labels. Text is laid out with DejaVu Sans
//! compiled into the binary (`runtime/assets/`), so no system font is needed:
//! the PNG's glyphs are that font's, the SVG's are SVG text in the viewer's
//! `sans-serif`. Both are drawn from the same [`Series`], read once by
//! [`load`], and both are written whole: to a temporary file beside the
//! figure, then renamed.

use std::{
    collections::BTreeMap,
    path::{Path, PathBuf},
};

use eima_runtime::exit;
use serde_json::Value;

use super::{Failure, validate::write_whole};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The recording (`eima run --record`).
    recording: PathBuf,
    /// The figure to write: .svg or .png.
    #[arg(short, long, value_name = "FIG.svg|FIG.png")]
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

/// The formats `eima plot` writes, named by the figure's extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Format {
    Svg,
    Png,
}

impl Format {
    fn of(out: &Path) -> Result<Format, Failure> {
        match out.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() {
            Some("svg") => Ok(Format::Svg),
            Some("png") => Ok(Format::Png),
            _ => Err(Failure::new(
                exit::USAGE,
                format!("{}: eima plot writes SVG or PNG; name the figure *.svg or *.png", out.display()),
            )),
        }
    }
}

pub fn run(args: &Args) -> Result<u8, Failure> {
    plot_file(&args.recording, &args.out, args.signal.as_deref())?;
    Ok(exit::SUCCESS)
}

/// Reads what `recording` holds for a plot of `signal` (default: the total
/// tactile load), and the figure's title (the recording's file stem): the one
/// reading both formats draw from.
fn load(recording: &Path, signal: Option<&str>) -> Result<(Series, String), Failure> {
    let bytes = std::fs::read(recording)
        .map_err(|e| Failure::new(exit::DATA_ERROR, format!("{}: cannot read: {e}", recording.display())))?;
    let series =
        read(&bytes, signal).map_err(|e| Failure::new(exit::DATA_ERROR, format!("{}: {e}", recording.display())))?;
    let title = recording.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    Ok((series, title))
}

/// Plots `signal` (default: the total tactile load) of `recording` into `out`,
/// an SVG or a PNG by its extension (anything else: exit 2, nothing read).
pub fn plot_file(recording: &Path, out: &Path, signal: Option<&str>) -> Result<(), Failure> {
    let format = Format::of(out)?;
    let (series, title) = load(recording, signal)?;
    let ranges = figure::Ranges::of(&series)
        .map_err(|e| Failure::new(exit::DATA_ERROR, format!("{}: {e}", recording.display())))?;
    let bytes = match format {
        Format::Svg => figure::svg(&series, &ranges, &title).map(String::into_bytes),
        Format::Png => figure::png(&series, &ranges, &title),
    }
    .map_err(|e| Failure::new(exit::IO_ERROR, format!("{}: cannot draw the figure: {e}", out.display())))?;
    write_whole(out, &bytes)
}

/// The figure, drawn with `plotters`: one drawing for both formats.
mod figure {
    use plotters::{
        coord::Shift,
        element::DashedPathElement,
        prelude::*,
        style::{
            FontStyle, FontTransform,
            text_anchor::{HPos, Pos, VPos},
        },
    };

    use super::Series;

    /// The figure's size in pixels.
    const SIZE: (u32, u32) = (960, 420);
    /// The plot's margins (left, right, top, bottom).
    const MARGIN: (u32, u32, u32, u32) = (70, 20, 40, 50);
    /// The colours of the signal, of a state-change line and of its label.
    const SIGNAL: RGBColor = RGBColor(0x1f, 0x5f, 0xbf);
    const STATE_CHANGE: RGBColor = RGBColor(0x88, 0x88, 0x88);
    const STATE_LABEL: RGBColor = RGBColor(0x44, 0x44, 0x44);
    /// DejaVu Sans, the font every text is laid out in and the PNG's glyphs
    /// are drawn from (its licence: `runtime/assets/`).
    static FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
    /// The family every text of the figure is set in (the name the SVG's
    /// text asks its viewer for).
    const FAMILY: &str = "sans-serif";

    /// Registers [`FONT`] as [`FAMILY`] with plotters, once per process.
    fn register_font() -> Result<(), String> {
        static REGISTERED: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
        let ok = *REGISTERED.get_or_init(|| plotters::style::register_font(FAMILY, FontStyle::Normal, FONT).is_ok());
        if ok { Ok(()) } else { Err("the bundled font cannot be read".to_owned()) }
    }

    /// `series` drawn as an SVG document.
    pub fn svg(series: &Series, ranges: &Ranges, title: &str) -> Result<String, String> {
        register_font()?;
        let mut text = String::new();
        {
            let root = SVGBackend::with_string(&mut text, SIZE).into_drawing_area();
            draw(&root, series, ranges, title).map_err(|e| e.to_string())?;
            root.present().map_err(|e| e.to_string())?;
        }
        Ok(text)
    }

    /// `series` drawn as a PNG file's bytes.
    pub fn png(series: &Series, ranges: &Ranges, title: &str) -> Result<Vec<u8>, String> {
        register_font()?;
        let (w, h) = SIZE;
        let mut rgb = vec![0u8; w as usize * h as usize * 3];
        {
            let root = BitMapBackend::with_buffer(&mut rgb, SIZE).into_drawing_area();
            draw(&root, series, ranges, title).map_err(|e| e.to_string())?;
            root.present().map_err(|e| e.to_string())?;
        }
        let mut bytes = Vec::new();
        let mut encoder = png::Encoder::new(&mut bytes, w, h);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header().map_err(|e| e.to_string())?;
        writer.write_image_data(&rgb).map_err(|e| e.to_string())?;
        writer.finish().map_err(|e| e.to_string())?;
        Ok(bytes)
    }

    /// The axes' ranges: all of time, the value from 0 (or below) to a
    /// tenth above its maximum.
    pub struct Ranges {
        t_end: f64,
        v_min: f64,
        v_max: f64,
    }

    impl Ranges {
        /// The ranges of `series`, if it can be drawn: plotters' axes loop
        /// forever over an infinite span (a sum of huge recorded values can
        /// overflow), so such a signal is refused.
        pub fn of(series: &Series) -> Result<Ranges, String> {
            let t_end = series
                .points
                .iter()
                .map(|p| p.0)
                .chain(series.states.iter().map(|s| s.0))
                .fold(0.0, f64::max)
                .max(1e-3);
            let v_max = series.points.iter().map(|p| p.1).fold(0.0, f64::max).max(1e-9) * 1.1;
            let v_min = series.points.iter().map(|p| p.1).fold(0.0, f64::min).min(0.0);
            if !t_end.is_finite() {
                return Err("its times are too large to plot".to_owned());
            }
            if !(v_max - v_min).is_finite() {
                return Err(format!("its signal ({}) is too large to plot: its values overflow", series.label));
            }
            Ok(Ranges { t_end, v_min, v_max })
        }
    }

    /// The figure, on any of plotters' backends.
    fn draw<DB: DrawingBackend>(
        root: &DrawingArea<DB, Shift>,
        series: &Series,
        ranges: &Ranges,
        title: &str,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let (left, right, top, bottom) = MARGIN;
        let Ranges { t_end, v_min, v_max } = *ranges;

        root.fill(&WHITE)?;
        root.draw(&Text::new(title, (left as i32, 10), (FAMILY, 14).into_font().color(&BLACK)))?;
        // The y axis's description is drawn a little left of its box (where
        // ab_glyph puts a glyph's top): keep it clear of the image's edge.
        let edge = 4;
        let mut chart = ChartBuilder::on(root)
            .margin_top(top)
            .margin_right(right)
            .margin_left(edge)
            .y_label_area_size(left - edge)
            .x_label_area_size(bottom)
            .build_cartesian_2d(0.0..t_end, v_min..v_max)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_labels(8)
            .y_labels(6)
            .x_label_formatter(&|t| format!("{t:.1}"))
            .y_label_formatter(&|v| format!("{}", (v * 1e6).round() / 1e6))
            .label_style((FAMILY, 12))
            .axis_desc_style((FAMILY, 12))
            .x_desc("time (s)")
            .y_desc(series.label.as_str())
            .draw()?;
        chart.draw_series(LineSeries::new(series.points.iter().copied(), SIGNAL.stroke_width(2)))?;
        // State changes (every entry after the initial state's): the labels,
        // then the dashed lines over them, so each line stays whole where a
        // neighbour's label runs close.
        let changes = || series.states.iter().skip(1);
        let label = (FAMILY, 11)
            .into_font()
            .transform(FontTransform::Rotate270)
            .color(&STATE_LABEL)
            .pos(Pos::new(HPos::Right, VPos::Top));
        for (t, name) in changes() {
            let (x, _) = chart.backend_coord(&(*t, v_max));
            root.draw_text(name, &label, (x + 3, top as i32 + 4))?;
        }
        chart
            .draw_series(changes().map(|(t, _)| {
                DashedPathElement::new([(*t, v_max), (*t, v_min)], 4, 3, STATE_CHANGE.stroke_width(1))
            }))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A signal whose values overflow (a sum of huge recorded values) is
    /// refused as the recording's fault, before plotters could loop over an
    /// infinite axis; huge but finite values are drawn.
    #[test]
    fn a_signal_too_large_to_plot_is_refused_not_drawn() {
        let series = |points: Vec<(f64, f64)>| Series {
            points,
            states: vec![(0.0, "approach".to_owned()), (0.5, "grasp".to_owned())],
            label: "weiss.left".to_owned(),
        };
        for points in [
            vec![(0.0, 1.0), (1.0, f64::INFINITY)],
            vec![(0.0, 1.0), (1.0, f64::MAX)],
            vec![(0.0, -f64::MAX), (1.0, 0.9 * f64::MAX)],
            vec![(0.0, 1.0), (f64::INFINITY, 1.0)],
        ] {
            let e = figure::Ranges::of(&series(points.clone())).err();
            assert!(e.is_some_and(|e| e.contains("too large to plot")), "{points:?}");
        }
        for points in [vec![(0.0, 1.0), (1.0, 1e300)], vec![(0.0, -1e300), (1e300, 1.0)], vec![(0.0, 1e-300)]] {
            let s = series(points.clone());
            let ranges = figure::Ranges::of(&s).unwrap_or_else(|e| panic!("{points:?}: {e}"));
            assert!(figure::svg(&s, &ranges, "t").is_ok_and(|svg| svg.contains("grasp")), "{points:?}");
            assert!(figure::png(&s, &ranges, "t").is_ok_and(|png| png.starts_with(b"\x89PNG")), "{points:?}");
        }
    }
}
