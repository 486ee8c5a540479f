//! `eima plot RECORDING.mcap -o FIG.svg|FIG.png [--signal NAME[+NAME…][:INDEX]]
//! [--from T|STATE] [--to T|STATE]`: a signal of a recorded run against time,
//! with a labelled vertical line at every state change — the paper's Fig. 7.
//!
//! `--from` and `--to` plot a window of the run: each a number, seconds of
//! the recording's time, or else the name of a state of its `/state` topic,
//! the time that state was first entered — for `--to` too, so `--from grasp
//! --to fail_end` runs from the grasp's entry to the failure's. A missing
//! bound is the recording's start or end. The window is the plot, its tick
//! labels as fine as its span needs, and beneath it, a fifth of the figure's
//! height, the whole run as an overview with the window shaded on it; both
//! have the state-change lines. A state the run never entered (the
//! recording's states are listed, the closest suggested), a window that
//! does not start before it ends, or a time outside the recording is a
//! usage error (exit 2), and nothing is written.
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
    /// The window's start: seconds of the recording's time, or a state, the time it was first entered; default: the start.
    #[arg(long, value_name = "T|STATE", allow_negative_numbers = true)]
    from: Option<Bound>,
    /// The window's end: seconds, or a state, the time it was first entered (`--from grasp --to fail_end`); default: the end.
    #[arg(long, value_name = "T|STATE", allow_negative_numbers = true)]
    to: Option<Bound>,
}

/// One end of a plot's window, as given: a time or a state's entry.
#[derive(Debug, Clone, PartialEq)]
pub enum Bound {
    /// Seconds of the recording's time.
    Seconds(f64),
    /// The state whose first entry it is.
    State(String),
}

impl std::str::FromStr for Bound {
    type Err = String;

    /// A number is seconds; anything else names a state.
    fn from_str(text: &str) -> Result<Bound, String> {
        let text = text.trim();
        match text.parse::<f64>() {
            Ok(t) if t.is_finite() => Ok(Bound::Seconds(t)),
            Ok(_) => Err(format!("`{text}` is not a finite number of seconds")),
            Err(_) if text.is_empty() => Err("give a time in seconds or a state's name".to_owned()),
            Err(_) => Ok(Bound::State(text.to_owned())),
        }
    }
}

/// The part of a recording to plot (`--from`, `--to`): without either
/// bound, the whole run; a missing bound is the recording's start or end.
#[derive(Debug, Clone, Default)]
pub struct Window {
    /// `--from`: where the window starts.
    pub from: Option<Bound>,
    /// `--to`: where it ends.
    pub to: Option<Bound>,
}

/// Why a window cannot be plotted: a usage error (exit 2), found once the
/// recording is read and before anything is drawn or written.
#[derive(Debug, thiserror::Error)]
enum WindowError {
    /// A bound names a state the run never entered.
    #[error(
        "--{flag} {name}: no state `{name}` was entered in this recording; its states, in the order entered: {}{}",
        .states.join(", "),
        .hint.as_ref().map(|h| format!("; {h}")).unwrap_or_default()
    )]
    NotEntered { flag: &'static str, name: String, states: Vec<String>, hint: Option<String> },
    /// A time bound outside the recording's time.
    #[error("--{flag} {at} s is outside the recording, which spans 0 to {end:.3} s")]
    Outside { flag: &'static str, at: f64, end: f64 },
    /// The start is not before the end.
    #[error("the window is empty: --from {from} is not before --to {to}")]
    Empty { from: String, to: String },
}

/// A window resolved on a recording: its times, and how each was given
/// (`grasp (3.215 s)`, `the end (5.453 s)`), for messages and the title.
#[derive(Debug, Clone, PartialEq)]
struct Span {
    from: f64,
    to: f64,
    from_text: String,
    to_text: String,
}

/// The shortest window drawn: plotters' axes need a span they can divide.
const MIN_WINDOW_S: f64 = 1e-6;

impl Window {
    /// The window's times in a run that entered `states` (time, name) and
    /// whose recording ends at `end`; `None` for the whole run.
    fn resolve(&self, states: &[(f64, String)], end: f64) -> Result<Option<Span>, WindowError> {
        if self.from.is_none() && self.to.is_none() {
            return Ok(None);
        }
        let (from, from_text) = match &self.from {
            None => (0.0, "the start (0 s)".to_owned()),
            Some(b) => bound("from", b, states, end)?,
        };
        let (to, to_text) = match &self.to {
            None => (end, format!("the end ({end:.3} s)")),
            Some(b) => bound("to", b, states, end)?,
        };
        if to - from < MIN_WINDOW_S {
            return Err(WindowError::Empty { from: from_text, to: to_text });
        }
        Ok(Some(Span { from, to, from_text, to_text }))
    }
}

/// The time `bound` (of `--{flag}`) stands for in a run that entered
/// `states` and whose recording ends at `end`, and how it reads.
fn bound(flag: &'static str, bound: &Bound, states: &[(f64, String)], end: f64) -> Result<(f64, String), WindowError> {
    match bound {
        Bound::Seconds(at) if (0.0..=end).contains(at) => Ok((*at, format!("{at} s"))),
        Bound::Seconds(at) => Err(WindowError::Outside { flag, at: *at, end }),
        Bound::State(name) => match states.iter().find(|(_, s)| s == name) {
            Some((t, _)) => Ok((*t, format!("{name} ({t:.3} s)"))),
            None => {
                let mut entered: Vec<String> = Vec::new();
                for (_, s) in states {
                    if !entered.contains(s) {
                        entered.push(s.clone());
                    }
                }
                let hint = eima_runtime::suggest_closest(name, entered.iter().map(String::as_str))
                    .map(|c| format!("did you mean `{c}`?"));
                Err(WindowError::NotEntered { flag, name: name.clone(), states: entered, hint })
            }
        },
    }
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
    let window = Window { from: args.from.clone(), to: args.to.clone() };
    plot_file(&args.recording, &args.out, args.signal.as_deref(), &window)?;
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
/// an SVG or a PNG by its extension (anything else: exit 2, nothing read),
/// over `window` of the run (a window the recording does not have: exit 2).
/// Nothing is written unless the whole figure is drawn.
pub fn plot_file(recording: &Path, out: &Path, signal: Option<&str>, window: &Window) -> Result<(), Failure> {
    let format = Format::of(out)?;
    let (series, title) = load(recording, signal)?;
    let data_error = |e: String| Failure::new(exit::DATA_ERROR, format!("{}: {e}", recording.display()));
    let full = figure::Ranges::of(&series).map_err(data_error)?;
    let span = window
        .resolve(&series.states, full.t_end())
        .map_err(|e| Failure::new(exit::USAGE, format!("{}: {e}", recording.display())))?;
    let figure = figure::Figure::new(&series, full, span.as_ref(), title).map_err(data_error)?;
    let bytes = match format {
        Format::Svg => figure::svg(&figure).map(String::into_bytes),
        Format::Png => figure::png(&figure),
    }
    .map_err(|e| Failure::new(exit::IO_ERROR, format!("{}: cannot draw the figure: {e}", out.display())))?;
    write_whole(out, &bytes)
}

/// The samples of `points` (time-ordered) within `from..=to`, with the line
/// between two samples cut where it crosses either end, so that the plotted
/// line runs from edge to edge of the window.
fn within(points: &[(f64, f64)], from: f64, to: f64) -> Vec<(f64, f64)> {
    // (A weighted mean, which cannot overflow between finite values.)
    let cut = |a: (f64, f64), b: (f64, f64), t: f64| {
        let f = (t - a.0) / (b.0 - a.0);
        (t, a.1 * (1.0 - f) + b.1 * f)
    };
    let mut kept = Vec::new();
    for (i, &p) in points.iter().enumerate() {
        let previous = i.checked_sub(1).map(|j| points[j]);
        if let Some(q) = previous.filter(|q| q.0 < from && p.0 > from) {
            kept.push(cut(q, p, from));
        }
        if (from..=to).contains(&p.0) {
            kept.push(p);
        }
        if let Some(q) = previous.filter(|q| q.0 < to && p.0 > to) {
            kept.push(cut(q, p, to));
        }
    }
    kept
}

/// The figure, drawn with `plotters`: one drawing for both formats.
mod figure {
    use std::borrow::Cow;

    use plotters::{
        coord::{Shift, types::RangedCoordf64},
        element::DashedPathElement,
        prelude::*,
        style::{
            FontTransform,
            text_anchor::{HPos, Pos, VPos},
        },
    };

    use super::{Series, Span, within};
    use crate::cli::font::{FAMILY, register as register_font};

    /// The plot's size in pixels (the whole figure's, without a window).
    const SIZE: (u32, u32) = (960, 420);
    /// The plot's margins (left, right, top, bottom).
    const MARGIN: (u32, u32, u32, u32) = (70, 20, 40, 50);
    /// With a window, the overview strip beneath the plot (the whole run):
    /// its height, the gap above its box and the room for its tick labels.
    const OVERVIEW: (u32, u32, u32) = (120, 14, 30);
    /// How many time labels an axis has at most.
    const TIME_LABELS: usize = 8;
    /// The colours of the signal, of a state-change line and of its label.
    const SIGNAL: RGBColor = RGBColor(0x1f, 0x5f, 0xbf);
    const STATE_CHANGE: RGBColor = RGBColor(0x88, 0x88, 0x88);
    const STATE_LABEL: RGBColor = RGBColor(0x44, 0x44, 0x44);
    /// The window's colour on the overview: its outline, and its shade at
    /// [`SHADE_OPACITY`].
    const WINDOW: RGBColor = RGBColor(0xe0, 0x8a, 0x00);
    const SHADE_OPACITY: f64 = 0.2;
    /// What a figure shows: the plot (the whole run, or a window of it),
    /// and with a window the whole run beneath it as an overview.
    pub struct Figure<'a> {
        series: &'a Series,
        title: String,
        /// The plot's ranges and the part of the signal it draws.
        plot: Ranges,
        points: Cow<'a, [(f64, f64)]>,
        /// With a window: the whole run's ranges, for the overview.
        overview: Option<Ranges>,
    }

    impl<'a> Figure<'a> {
        /// The figure of `series` over `span` (`None`: the whole run, whose
        /// ranges are `whole`), titled `title` and the span.
        pub fn new(series: &'a Series, whole: Ranges, span: Option<&Span>, title: String) -> Result<Self, String> {
            let Some(span) = span else {
                return Ok(Figure {
                    series,
                    title,
                    plot: whole,
                    points: Cow::Borrowed(&series.points),
                    overview: None,
                });
            };
            let points = within(&series.points, span.from, span.to);
            let plot = Ranges::over(span.from, span.to, &points, &series.label)?;
            let title = format!("{title}: {} to {}", span.from_text, span.to_text);
            Ok(Figure { series, title, plot, points: Cow::Owned(points), overview: Some(whole) })
        }

        /// Its size in pixels.
        fn size(&self) -> (u32, u32) {
            match self.overview {
                None => SIZE,
                Some(_) => (SIZE.0, SIZE.1 + OVERVIEW.0),
            }
        }
    }

    /// `figure` drawn as an SVG document.
    pub fn svg(figure: &Figure<'_>) -> Result<String, String> {
        register_font()?;
        let mut text = String::new();
        {
            let root = SVGBackend::with_string(&mut text, figure.size()).into_drawing_area();
            draw(&root, figure).map_err(|e| e.to_string())?;
            root.present().map_err(|e| e.to_string())?;
        }
        Ok(text)
    }

    /// `figure` drawn as a PNG file's bytes.
    pub fn png(figure: &Figure<'_>) -> Result<Vec<u8>, String> {
        register_font()?;
        let (w, h) = figure.size();
        let mut rgb = vec![0u8; w as usize * h as usize * 3];
        {
            let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
            draw(&root, figure).map_err(|e| e.to_string())?;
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

    /// The axes' ranges: a span of time (all of it, for the whole run), the
    /// value from 0 (or below) to a tenth above its maximum there.
    #[derive(Debug, Clone, Copy)]
    pub struct Ranges {
        t_start: f64,
        t_end: f64,
        v_min: f64,
        v_max: f64,
    }

    impl Ranges {
        /// The ranges of the whole of `series`, if it can be drawn: plotters'
        /// axes loop forever over an infinite span (a sum of huge recorded
        /// values can overflow), so such a signal is refused.
        pub fn of(series: &Series) -> Result<Ranges, String> {
            let t_end = series
                .points
                .iter()
                .map(|p| p.0)
                .chain(series.states.iter().map(|s| s.0))
                .fold(0.0, f64::max)
                .max(1e-3);
            if !t_end.is_finite() {
                return Err("its times are too large to plot".to_owned());
            }
            Ranges::over(0.0, t_end, &series.points, &series.label)
        }

        /// The ranges of `points` of the signal `label` from `t_start` to
        /// `t_end`, refused if its values overflow.
        fn over(t_start: f64, t_end: f64, points: &[(f64, f64)], label: &str) -> Result<Ranges, String> {
            let v_max = points.iter().map(|p| p.1).fold(0.0, f64::max).max(1e-9) * 1.1;
            let v_min = points.iter().map(|p| p.1).fold(0.0, f64::min).min(0.0);
            if !(v_max - v_min).is_finite() {
                return Err(format!("its signal ({label}) is too large to plot: its values overflow"));
            }
            Ok(Ranges { t_start, t_end, v_min, v_max })
        }

        /// Where its time ends, s: for the whole run, the recording's end.
        pub fn t_end(&self) -> f64 {
            self.t_end
        }

        /// The state changes of `series` in its span of time: every entry
        /// after the initial state's.
        fn changes<'s>(&self, series: &'s Series) -> impl Iterator<Item = &'s (f64, String)> {
            let (from, to) = (self.t_start, self.t_end);
            series.states.iter().skip(1).filter(move |(t, _)| (from..=to).contains(t))
        }
    }

    /// The decimals a time label needs on an axis from `from` to `to`: those
    /// of the step between its ticks (plotters' own, 1, 2 or 5 × 10ⁿ), at
    /// least one (`2.0`, as ever on the whole run's axis).
    fn decimals(from: f64, to: f64) -> usize {
        let ticks = RangedCoordf64::from(from..to).key_points(TIME_LABELS);
        let step = ticks.windows(2).map(|w| w[1] - w[0]).fold(f64::INFINITY, f64::min);
        if !(step.is_finite() && step > 0.0) {
            return 1;
        }
        // (The step is a power of ten times 1, 2 or 5, up to rounding.)
        (-(step.log10() + 1e-9).floor()).clamp(1.0, 15.0) as usize
    }

    /// The figure, on any of plotters' backends: the plot, and with a window
    /// the overview beneath it.
    fn draw<DB: DrawingBackend>(
        root: &DrawingArea<DB, Shift>,
        figure: &Figure<'_>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        root.fill(&WHITE)?;
        let title = (FAMILY, 14).into_font().color(&BLACK);
        root.draw(&Text::new(figure.title.as_str(), (MARGIN.0 as i32, 10), title))?;
        match &figure.overview {
            None => plot(root, figure),
            Some(whole) => {
                let (upper, lower) = root.split_vertically(SIZE.1);
                plot(&upper, figure)?;
                overview(&lower, figure.series, whole, &figure.plot)
            }
        }
    }

    /// The plot: the signal over its span, a labelled dashed line at every
    /// state change there.
    fn plot<DB: DrawingBackend>(
        area: &DrawingArea<DB, Shift>,
        figure: &Figure<'_>,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let (left, right, top, bottom) = MARGIN;
        let Ranges { t_start, t_end, v_min, v_max } = figure.plot;
        let places = decimals(t_start, t_end);
        // The y axis's description is drawn a little left of its box (where
        // ab_glyph puts a glyph's top): keep it clear of the image's edge.
        let edge = 4;
        let mut chart = ChartBuilder::on(area)
            .margin_top(top)
            .margin_right(right)
            .margin_left(edge)
            .y_label_area_size(left - edge)
            .x_label_area_size(bottom)
            .build_cartesian_2d(t_start..t_end, v_min..v_max)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_labels(TIME_LABELS)
            .y_labels(6)
            .x_label_formatter(&|t| format!("{t:.places$}"))
            .y_label_formatter(&|v| format!("{}", (v * 1e6).round() / 1e6))
            .label_style((FAMILY, 12))
            .axis_desc_style((FAMILY, 12))
            .x_desc("time (s)")
            .y_desc(figure.series.label.as_str())
            .draw()?;
        chart.draw_series(LineSeries::new(figure.points.iter().copied(), SIGNAL.stroke_width(2)))?;
        // The labels, then the dashed lines over them, so each line stays
        // whole where a neighbour's label runs close.
        let label = (FAMILY, 11)
            .into_font()
            .transform(FontTransform::Rotate270)
            .color(&STATE_LABEL)
            .pos(Pos::new(HPos::Right, VPos::Top));
        for (t, name) in figure.plot.changes(figure.series) {
            let (x, _) = chart.backend_coord(&(*t, v_max));
            area.draw_text(name, &label, (x + 3, top as i32 + 4))?;
        }
        chart.draw_series(
            figure
                .plot
                .changes(figure.series)
                .map(|(t, _)| DashedPathElement::new([(*t, v_max), (*t, v_min)], 4, 3, STATE_CHANGE.stroke_width(1))),
        )?;
        Ok(())
    }

    /// The overview strip: the whole run's signal and state changes (not
    /// labelled), in a box, the window shaded and outlined on it.
    fn overview<DB: DrawingBackend>(
        area: &DrawingArea<DB, Shift>,
        series: &Series,
        whole: &Ranges,
        window: &Ranges,
    ) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        let (left, right, _, _) = MARGIN;
        let (height, gap, labels) = OVERVIEW;
        let Ranges { t_start, t_end, v_min, v_max } = *whole;
        let places = decimals(t_start, t_end);
        let edge = 4;
        let mut chart = ChartBuilder::on(area)
            .margin_top(gap)
            .margin_right(right)
            .margin_left(edge)
            .y_label_area_size(left - edge)
            .x_label_area_size(labels)
            .build_cartesian_2d(t_start..t_end, v_min..v_max)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .disable_y_axis()
            .x_labels(TIME_LABELS)
            .x_label_formatter(&|t| format!("{t:.places$}"))
            .label_style((FAMILY, 11))
            .draw()?;
        let shown = [(window.t_start, v_min), (window.t_end, v_max)];
        chart.draw_series([Rectangle::new(shown, WINDOW.mix(SHADE_OPACITY).filled())])?;
        chart.draw_series(LineSeries::new(series.points.iter().copied(), SIGNAL.stroke_width(1)))?;
        chart.draw_series(
            whole
                .changes(series)
                .map(|(t, _)| DashedPathElement::new([(*t, v_max), (*t, v_min)], 4, 3, STATE_CHANGE.stroke_width(1))),
        )?;
        chart.draw_series([Rectangle::new(shown, WINDOW.stroke_width(2))])?;
        chart.draw_series([Rectangle::new([(t_start, v_min), (t_end, v_max)], BLACK.stroke_width(1))])?;
        let caption = (FAMILY, 11).into_font().color(&STATE_LABEL).pos(Pos::new(HPos::Right, VPos::Center));
        area.draw_text("whole run", &caption, (left as i32 - 8, ((gap + height - labels) / 2) as i32))?;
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
            let figure = figure::Figure::new(&s, ranges, None, "t".to_owned()).unwrap();
            assert!(figure::svg(&figure).is_ok_and(|svg| svg.contains("grasp")), "{points:?}");
            assert!(figure::png(&figure).is_ok_and(|png| png.starts_with(b"\x89PNG")), "{points:?}");
        }
    }

    fn states() -> Vec<(f64, String)> {
        ["approach", "grasp", "lift_and_move", "grasp", "fail_end"]
            .iter()
            .zip([0.0, 1.5, 2.0, 2.5, 3.0])
            .map(|(s, t)| (t, (*s).to_owned()))
            .collect()
    }

    fn window(from: Option<&str>, to: Option<&str>) -> Window {
        let bound = |b: &str| b.parse::<Bound>().unwrap();
        Window { from: from.map(bound), to: to.map(bound) }
    }

    /// A number is seconds, a name a state (its first entry); no bound at
    /// all is the whole run, a missing one the recording's start or end.
    #[test]
    fn a_window_is_given_in_seconds_or_by_states_first_entries() {
        assert_eq!("1.25".parse::<Bound>(), Ok(Bound::Seconds(1.25)));
        assert_eq!(" grasp ".parse::<Bound>(), Ok(Bound::State("grasp".to_owned())));
        assert!("inf".parse::<Bound>().is_err() && "NaN".parse::<Bound>().is_err() && "".parse::<Bound>().is_err());
        let span = |w: Window| w.resolve(&states(), 3.2).unwrap().map(|s| (s.from, s.to));
        assert_eq!(span(Window::default()), None);
        assert_eq!(span(window(Some("grasp"), None)), Some((1.5, 3.2)));
        assert_eq!(span(window(Some("grasp"), Some("fail_end"))), Some((1.5, 3.0)));
        assert_eq!(span(window(None, Some("lift_and_move"))), Some((0.0, 2.0)));
        assert_eq!(span(window(Some("0.5"), Some("3.2"))), Some((0.5, 3.2)));
        let titled = window(Some("grasp"), None).resolve(&states(), 3.2).unwrap().unwrap();
        assert_eq!((titled.from_text.as_str(), titled.to_text.as_str()), ("grasp (1.500 s)", "the end (3.200 s)"));
    }

    /// A state never entered (the entered ones listed once each, the closest
    /// suggested), a time outside the recording, an empty window: refused.
    #[test]
    fn a_window_the_recording_does_not_have_is_refused() {
        let error = |w: Window| w.resolve(&states(), 3.2).unwrap_err().to_string();
        let e = error(window(Some("grsp"), None));
        assert!(e.contains("no state `grsp`") && e.contains("approach, grasp, lift_and_move, fail_end;"), "{e}");
        assert!(e.ends_with("did you mean `grasp`?"), "{e}");
        assert!(!error(window(None, Some("success_end"))).contains("did you mean"));
        assert!(error(window(Some("-0.1"), None)).contains("outside the recording, which spans 0 to 3.200 s"));
        assert!(error(window(None, Some("3.3"))).contains("--to 3.3 s is outside"));
        for (from, to) in [("fail_end", "grasp"), ("2", "2"), ("fail_end", "3.0000000001")] {
            assert!(error(window(Some(from), Some(to))).contains("is not before --to"), "{from}..{to}");
        }
        assert!(error(window(Some("3.2"), None)).contains("--from 3.2 s is not before --to the end (3.200 s)"));
    }

    /// The window's part of a signal runs from edge to edge: the line cut
    /// where it crosses either end, the samples within kept as they are.
    #[test]
    fn a_window_keeps_its_samples_and_cuts_the_line_at_its_edges() {
        let points = [(0.0, 0.0), (1.0, 10.0), (2.0, 20.0), (3.0, 0.0)];
        assert_eq!(within(&points, 0.5, 2.5), [(0.5, 5.0), (1.0, 10.0), (2.0, 20.0), (2.5, 10.0)]);
        assert_eq!(within(&points, 1.0, 2.0), [(1.0, 10.0), (2.0, 20.0)]);
        assert_eq!(within(&points, 1.25, 1.5), [(1.25, 12.5), (1.5, 15.0)]);
        assert_eq!(within(&points, 4.0, 5.0), []);
        // Huge values stay finite between the samples.
        let cut = within(&[(0.0, f64::MAX), (1.0, -f64::MAX)], 0.25, 0.75);
        assert!(cut.len() == 2 && cut.iter().all(|p| p.1.is_finite()), "{cut:?}");
    }
}
