use std::fs;

use serde_json::Value;

use crate::support::*;

/// The colours the figure is drawn in (its `plot.rs`): the signal, the
/// dashed state-change lines.
const SIGNAL: [u8; 3] = [0x1f, 0x5f, 0xbf];
const STATE_CHANGE: [u8; 3] = [0x88, 0x88, 0x88];

/// Whether an SVG colour attribute (`#rrggbb`, either case) is `rgb`.
fn is_colour(attribute: Option<&str>, rgb: [u8; 3]) -> bool {
    attribute.is_some_and(|a| a.eq_ignore_ascii_case(&format!("#{:02x}{:02x}{:02x}", rgb[0], rgb[1], rgb[2])))
}

/// The points of every `<polyline>` of the SVG stroked in `rgb`.
fn polylines(doc: &roxmltree::Document<'_>, rgb: [u8; 3]) -> Vec<Vec<(f64, f64)>> {
    doc.descendants()
        .filter(|n| n.has_tag_name("polyline") && is_colour(n.attribute("stroke"), rgb))
        .map(|n| {
            n.attribute("points")
                .unwrap()
                .split_whitespace()
                .map(|p| {
                    let (x, y) = p.split_once(',').unwrap();
                    (x.parse().unwrap(), y.parse().unwrap())
                })
                .collect()
        })
        .collect()
}

/// The x of each dashed state-change line of the SVG, left to right: its
/// dashes are vertical polylines in the state-change grey.
fn state_change_xs(doc: &roxmltree::Document<'_>) -> Vec<f64> {
    let mut xs: Vec<f64> = polylines(doc, STATE_CHANGE)
        .into_iter()
        .map(|dash| {
            assert!(dash.iter().all(|p| p.0 == dash[0].0), "a state-change dash is vertical: {dash:?}");
            dash[0].0
        })
        .collect();
    xs.sort_by(f64::total_cmp);
    xs.dedup();
    xs
}

/// How many messages of the recording are on a `/sensor/weiss.*` topic: the
/// samples of the default signal, each one point of the plotted line.
fn weiss_samples(mcap: &std::path::Path) -> usize {
    let bytes = fs::read(mcap).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(Result::unwrap)
        .filter(|m| m.channel.topic.starts_with("/sensor/weiss."))
        .count()
}

/// A recorded heavy-bottle run on the Melfa, plotted: a valid SVG with one
/// dashed line per state change (as many as the report's states less the
/// initial one), each labelled with the state entered; the signal one line
/// through every tactile sample of the recording; and the tactile load rising
/// at the grasp — low before it, high once the pads squeeze (the paper's
/// Fig. 7).
#[test]
fn a_recording_is_plotted_with_a_line_per_state_change_and_the_grasp_force_rising() {
    let dir = tempfile::tempdir().unwrap();
    let svg = dir.path().join("heavy.svg");
    let (mcap, report) = heavy_bottle_recording(dir.path());
    let plotted: Run = eima().arg("plot").arg(&mcap).arg("-o").arg(&svg).output().unwrap().into();
    assert_eq!(plotted.code, 0, "{}", plotted.stderr);
    let text = fs::read_to_string(&svg).unwrap();
    let doc = roxmltree::Document::parse(&text).expect("valid SVG (XML)");
    assert_eq!(doc.root_element().tag_name().name(), "svg");
    let states = report["states"].as_array().unwrap();
    let lines = state_change_xs(&doc);
    assert_eq!(lines.len(), states.len() - 1, "state-change lines at x = {lines:?}");
    // Each state entered is named beside its line, the text turned upright.
    let texts: Vec<(&str, roxmltree::Node<'_, '_>)> =
        doc.descendants().filter(|n| n.has_tag_name("text")).filter_map(|n| Some((n.text()?.trim(), n))).collect();
    for state in &states[1..] {
        let name = state["name"].as_str().unwrap();
        let label = texts.iter().find(|(t, _)| *t == name).map(|(_, n)| *n);
        let label = label.unwrap_or_else(|| panic!("no label `{name}` in the SVG"));
        assert!(label.attribute("transform").is_some_and(|t| t.starts_with("rotate(")), "`{name}` is drawn upright");
    }
    assert!(texts.iter().any(|(t, _)| *t == "time (s)"), "the time axis is described");
    assert!(texts.iter().any(|(t, _)| t.starts_with("total tactile load")), "the value axis is described");
    assert!(texts.iter().any(|(t, _)| *t == "heavy"), "the title: the recording's name");

    // The signal: one polyline through every sample.
    let signal = polylines(&doc, SIGNAL);
    assert_eq!(signal.len(), 1, "one line for the signal");
    let points = &signal[0];
    assert_eq!(points.len(), weiss_samples(&mcap));
    assert!(points.len() > 100);
    // x of the grasp line (the second state change), from the SVG itself.
    let grasp_x = lines[1];
    let height = |pred: &dyn Fn(f64) -> bool| {
        let ys: Vec<f64> = points.iter().filter(|p| pred(p.0)).map(|p| p.1).collect();
        ys.iter().sum::<f64>() / ys.len() as f64
    };
    let before = height(&|x| x < grasp_x - 5.0);
    let peak = points.iter().filter(|p| p.0 > grasp_x).map(|p| p.1).fold(f64::INFINITY, f64::min);
    assert!(peak < before - 150.0, "the load rises at the grasp (SVG y: {before:.0} before, {peak:.0} at its peak)");
}

/// Bad input: not a recording, an unknown signal (the recorded ones are
/// listed), a figure that is neither SVG nor PNG — each with its exit code, no
/// figure left.
#[test]
fn plot_refuses_what_it_cannot_plot() {
    let dir = tempfile::tempdir().unwrap();
    let junk = dir.path().join("junk.mcap");
    fs::write(&junk, "not an mcap").unwrap();
    let out = dir.path().join("fig.svg");
    let r: Run = eima().arg("plot").arg(&junk).arg("-o").arg(&out).output().unwrap().into();
    assert_eq!(r.code, 65, "{}", r.stderr);
    assert!(r.stderr.contains("not an MCAP recording"), "{}", r.stderr);
    assert!(!out.exists());
    let pdf: Run = eima().arg("plot").arg(&junk).arg("-o").arg(dir.path().join("fig.pdf")).output().unwrap().into();
    assert_eq!(pdf.code, 2, "{}", pdf.stderr);

    let mcap = dir.path().join("run.mcap");
    let run: Run = eima()
        .arg("run")
        .arg("--manifest")
        .arg(repo().join("manifests/pa10_barrett_jr3.toml"))
        .arg(repo().join("actions/grasp_lift.xml"))
        .arg("--record")
        .arg(&mcap)
        .output()
        .unwrap()
        .into();
    assert_eq!(run.code, 0, "{}", run.stderr);
    let r: Run =
        eima().arg("plot").arg(&mcap).arg("-o").arg(&out).args(["--signal", "jr3.wrnch:2"]).output().unwrap().into();
    assert_eq!(r.code, 65);
    assert!(r.stderr.contains("no channel `jr3.wrnch`") && r.stderr.contains("jr3.wrench"), "{}", r.stderr);
    let ok: Run =
        eima().arg("plot").arg(&mcap).arg("-o").arg(&out).args(["--signal", "jr3.wrench:2"]).output().unwrap().into();
    assert_eq!(ok.code, 0, "{}", ok.stderr);
    assert!(fs::read_to_string(&out).unwrap().contains("jr3.wrench:2"));
}

/// A recording whose tactile arrays sum past the largest finite number (each
/// value huge, the sum infinite) is refused as bad data, promptly, and no
/// figure of either format is left behind; the same recording with values a
/// little smaller is drawn.
#[test]
fn a_signal_that_overflows_is_refused_not_drawn() {
    let dir = tempfile::tempdir().unwrap();
    let record = |name: &str, value: f64| {
        let mut w = mcap::Writer::new(std::io::Cursor::new(Vec::new())).unwrap();
        let none = Default::default();
        let state = w.add_channel(0, "/state", "json", &none).unwrap();
        let pads = w.add_channel(0, "/sensor/weiss.left", "json", &none).unwrap();
        let mut sequence = 0;
        let mut write = |w: &mut mcap::Writer<_>, channel_id, t: f64, body: Value| {
            sequence += 1;
            let ns = (t * 1e9) as u64;
            let header = mcap::records::MessageHeader { channel_id, sequence, log_time: ns, publish_time: ns };
            w.write_to_known_channel(&header, body.to_string().as_bytes()).unwrap();
        };
        write(&mut w, state, 0.0, serde_json::json!({ "time_s": 0.0, "state": "approach" }));
        for i in 0..10 {
            let t = f64::from(i) * 0.01;
            write(&mut w, pads, t, serde_json::json!({ "time_s": t, "values": [value, value, value] }));
        }
        write(&mut w, state, 0.05, serde_json::json!({ "time_s": 0.05, "state": "grasp" }));
        w.finish().unwrap();
        let path = dir.path().join(name);
        fs::write(&path, w.into_inner().into_inner()).unwrap();
        path
    };
    let huge = record("huge.mcap", 0.5 * f64::MAX);
    for figure in ["huge.svg", "huge.png"] {
        let out = dir.path().join(figure);
        let started = std::time::Instant::now();
        let r: Run = eima().arg("plot").arg(&huge).arg("-o").arg(&out).output().unwrap().into();
        assert_eq!(r.code, 65, "{figure}: {}", r.stderr);
        assert!(r.stderr.contains("too large to plot"), "{}", r.stderr);
        assert!(started.elapsed() < std::time::Duration::from_secs(20), "refused at once");
        assert!(!out.exists(), "{figure}");
    }
    let large = record("large.mcap", 0.1 * f64::MAX);
    let out = dir.path().join("large.svg");
    let r: Run = eima().arg("plot").arg(&large).arg("-o").arg(&out).output().unwrap().into();
    assert_eq!(r.code, 0, "{}", r.stderr);
    let text = fs::read_to_string(&out).unwrap();
    let doc = roxmltree::Document::parse(&text).expect("valid SVG (XML)");
    assert_eq!(polylines(&doc, SIGNAL).iter().map(Vec::len).sum::<usize>(), 10, "the ten samples");
    assert_eq!(state_change_xs(&doc).len(), 1);
}

/// The heavy bottle's recording on the Melfa, run for `dir`: the recording
/// and the run's JSON report.
fn heavy_bottle_recording(dir: &std::path::Path) -> (std::path::PathBuf, Value) {
    let mcap = dir.join("heavy.mcap");
    let r: Run = eima()
        .arg("run")
        .arg("--manifest")
        .arg(repo().join("manifests/melfa_rv3sb_pg70.toml"))
        .arg(repo().join("actions/grasp_lift.xml"))
        .arg("--scenario")
        .arg(repo().join("scenarios/heavy_bottle.toml"))
        .arg("--record")
        .arg(&mcap)
        .arg("--json")
        .output()
        .unwrap()
        .into();
    assert_eq!(r.code, 1, "{}", r.stderr);
    (mcap, serde_json::from_str(&r.stdout).unwrap())
}

/// A decoded RGB image: width, height, 3 bytes a pixel, row by row.
struct Rgb {
    width: usize,
    height: usize,
    pixels: Vec<u8>,
}

impl Rgb {
    fn decode(bytes: &[u8]) -> Rgb {
        assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n"), "a PNG file's signature");
        let mut reader = png::Decoder::new(bytes).read_info().expect("a valid PNG header");
        let mut pixels = vec![0; reader.output_buffer_size()];
        let frame = reader.next_frame(&mut pixels).expect("valid PNG image data");
        assert_eq!((frame.color_type, frame.bit_depth), (png::ColorType::Rgb, png::BitDepth::Eight));
        pixels.truncate(frame.buffer_size());
        Rgb { width: frame.width as usize, height: frame.height as usize, pixels }
    }

    fn at(&self, x: usize, y: usize) -> [u8; 3] {
        let i = (y * self.width + x) * 3;
        [self.pixels[i], self.pixels[i + 1], self.pixels[i + 2]]
    }

    /// The longest run of `colour` down column `x`: (first row, last row).
    fn longest_run(&self, x: usize, colour: [u8; 3]) -> (usize, usize) {
        let (mut best, mut start) = ((0, 0), None);
        for y in 0..=self.height {
            match (y < self.height && self.at(x, y) == colour, start) {
                (true, None) => start = Some(y),
                (false, Some(s)) => {
                    if y - s > best.1 + 1 - best.0 {
                        best = (s, y - 1);
                    }
                    start = None;
                }
                _ => {}
            }
        }
        best
    }
}

/// The same recording plotted as a PNG (the SVG's drawing, on plotters'
/// bitmap backend, its text in the bundled font): a valid 8-bit RGB PNG of
/// the SVG's size; the y axis a black line; one column in the state-change
/// grey over most of the plot's height for each state change of the run's
/// report (its states less the initial one), at the SVG's dashed lines'
/// columns; the signal in its blue; text (tick labels, axis descriptions)
/// left of the axis.
#[test]
fn a_recording_is_plotted_as_a_png_with_a_line_per_state_change() {
    let dir = tempfile::tempdir().unwrap();
    let (mcap, report) = heavy_bottle_recording(dir.path());
    let (png_path, svg_path) = (dir.path().join("heavy.png"), dir.path().join("heavy.svg"));
    for out in [&png_path, &svg_path] {
        let plotted: Run = eima().arg("plot").arg(&mcap).arg("-o").arg(out).output().unwrap().into();
        assert_eq!(plotted.code, 0, "{}", plotted.stderr);
    }
    let image = Rgb::decode(&fs::read(&png_path).unwrap());
    let svg_text = fs::read_to_string(&svg_path).unwrap();
    let svg = roxmltree::Document::parse(&svg_text).unwrap();
    let size = |a: &str| svg.root_element().attribute(a).unwrap().parse::<usize>().unwrap();
    assert_eq!((image.width, image.height), (size("width"), size("height")));

    // The plot's extent: the y axis, the column with the longest black run.
    let (axis_x, (top, bottom)) =
        (0..image.width).map(|x| (x, image.longest_run(x, [0, 0, 0]))).max_by_key(|(_, (a, b))| b - a).unwrap();
    let plot_height = bottom - top + 1;
    assert!(plot_height > image.height / 2, "the y axis spans rows {top}..={bottom}");

    let transitions = report["states"].as_array().unwrap().len() - 1;
    assert!(transitions >= 3, "the heavy bottle goes through several states: {report}");
    let state_lines: Vec<usize> = (axis_x + 1..image.width)
        .filter(|&x| (top..=bottom).filter(|&y| image.at(x, y) == STATE_CHANGE).count() * 2 > plot_height)
        .collect();
    assert_eq!(state_lines.len(), transitions, "state-change columns: {state_lines:?}");
    // Drawn as the SVG's: the same columns.
    let svg_lines: Vec<usize> = state_change_xs(&svg).iter().map(|x| *x as usize).collect();
    assert_eq!(state_lines, svg_lines);

    let blue = image.pixels.chunks(3).filter(|p| *p == SIGNAL).count();
    assert!(blue > 1000, "the signal is drawn ({blue} pixels of its blue)");
    let dark_left_of_axis = (0..axis_x)
        .flat_map(|x| (0..image.height).map(move |y| (x, y)))
        .filter(|&(x, y)| image.at(x, y)[0] < 128)
        .count();
    assert!(dark_left_of_axis > 200, "the y axis's labels are drawn ({dark_left_of_axis} dark pixels)");
}

/// A PNG is never left half-written: a figure that cannot be read from or
/// written to leaves nothing behind (no figure, no temporary file beside it);
/// any other extension is refused, exit 2, naming both formats.
#[test]
fn a_png_that_cannot_be_made_leaves_nothing_behind() {
    let dir = tempfile::tempdir().unwrap();
    let names = || {
        let mut n: Vec<String> =
            fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        n.sort();
        n
    };
    let junk = dir.path().join("junk.mcap");
    fs::write(&junk, "not an mcap").unwrap();
    let r: Run = eima().arg("plot").arg(&junk).arg("-o").arg(dir.path().join("fig.png")).output().unwrap().into();
    assert_eq!(r.code, 65, "{}", r.stderr);
    assert!(r.stderr.contains("not an MCAP recording"), "{}", r.stderr);
    assert_eq!(names(), ["junk.mcap"]);

    let (mcap, _) = heavy_bottle_recording(dir.path());
    let jpg: Run = eima().arg("plot").arg(&mcap).arg("-o").arg(dir.path().join("fig.jpg")).output().unwrap().into();
    assert_eq!(jpg.code, 2, "{}", jpg.stderr);
    assert!(jpg.stderr.contains("SVG or PNG") && jpg.stderr.contains("*.png"), "{}", jpg.stderr);
    assert_eq!(names(), ["heavy.mcap", "junk.mcap"]);

    // The figure's name is taken by a directory: the PNG is drawn, its
    // temporary file written, the rename refused — and the temporary removed.
    let taken = dir.path().join("taken.png");
    fs::create_dir(&taken).unwrap();
    fs::write(taken.join("keep"), "").unwrap();
    let r: Run = eima().arg("plot").arg(&mcap).arg("-o").arg(&taken).output().unwrap().into();
    assert_eq!(r.code, 74, "{}", r.stderr);
    assert!(r.stderr.contains("cannot write"), "{}", r.stderr);
    assert_eq!(names(), ["heavy.mcap", "junk.mcap", "taken.png"]);
    assert!(taken.join("keep").exists());
}

/// The window's colour on the overview (its shade and outline, `plot.rs`).
const WINDOW: [u8; 3] = [0xe0, 0x8a, 0x00];

/// One time axis of a figure, read from its SVG: its tick labels (value, x
/// of the label's centre), left to right, and the axis line's ends (x).
#[derive(Debug)]
struct TimeAxis {
    ticks: Vec<(f64, f64)>,
    line: (f64, f64),
}

impl TimeAxis {
    /// The time at `x`, by the line through the first and last tick.
    fn time_at(&self, x: f64) -> f64 {
        let ((t0, x0), (t1, x1)) = (self.ticks[0], self.ticks[self.ticks.len() - 1]);
        t0 + (x - x0) * (t1 - t0) / (x1 - x0)
    }

    /// Seconds per pixel.
    fn resolution(&self) -> f64 {
        self.time_at(1.0) - self.time_at(0.0)
    }

    /// The times at the axis line's ends.
    fn span(&self) -> (f64, f64) {
        (self.time_at(self.line.0), self.time_at(self.line.1))
    }
}

/// The figure's time axes, top to bottom: each a row of upright numeric
/// labels centred under ticks (a y axis's labels are right-aligned, one a
/// row), and the horizontal black line just above the row. The ticks are
/// checked to lie on one line (a linear axis) and to read distinct values.
fn time_axes(doc: &roxmltree::Document<'_>) -> Vec<TimeAxis> {
    let number = |a: &str, n: roxmltree::Node<'_, '_>| n.attribute(a).unwrap().parse::<f64>().unwrap();
    let mut rows: std::collections::BTreeMap<i64, Vec<(f64, f64)>> = Default::default();
    for n in doc.descendants().filter(|n| n.has_tag_name("text") && n.attribute("text-anchor") == Some("middle")) {
        let Some(value) = n.text().and_then(|t| t.trim().parse::<f64>().ok()) else { continue };
        assert!(n.attribute("transform").is_none());
        rows.entry(number("y", n) as i64).or_default().push((value, number("x", n)));
    }
    let lines: Vec<(f64, f64, f64)> = polylines(doc, [0, 0, 0])
        .into_iter()
        .filter(|l| l.len() == 2 && l[0].1 == l[1].1 && l[1].0 - l[0].0 > 100.0)
        .map(|l| (l[0].1, l[0].0, l[1].0))
        .collect();
    rows.into_iter()
        .filter(|(_, ticks)| ticks.len() >= 3)
        .map(|(y, mut ticks)| {
            ticks.sort_by(|a, b| a.1.total_cmp(&b.1));
            let (y0, x0, x1) = *lines
                .iter()
                .filter(|l| l.0 < y as f64)
                .max_by(|a, b| a.0.total_cmp(&b.0))
                .unwrap_or_else(|| panic!("no axis line above the labels at y = {y}"));
            assert!(y as f64 - y0 < 20.0, "the labels at y = {y} are the axis's at y = {y0}");
            let axis = TimeAxis { ticks, line: (x0, x1) };
            for w in axis.ticks.windows(2) {
                assert!(w[1].0 > w[0].0, "distinct, increasing tick labels: {:?}", axis.ticks);
            }
            for &(t, x) in &axis.ticks {
                assert!((axis.time_at(x) - t).abs() < 1.01 * axis.resolution(), "a linear axis: {:?}", axis.ticks);
            }
            axis
        })
        .collect()
}

/// The shaded window on the overview: the `<rect>` filled in its colour,
/// (x, y, width).
fn shaded_window(doc: &roxmltree::Document<'_>) -> (f64, f64, f64) {
    let shades: Vec<(f64, f64, f64)> = doc
        .descendants()
        .filter(|n| n.has_tag_name("rect") && is_colour(n.attribute("fill"), WINDOW))
        .map(|n| {
            let a = |k: &str| n.attribute(k).unwrap().parse::<f64>().unwrap();
            (a("x"), a("y"), a("width"))
        })
        .collect();
    assert_eq!(shades.len(), 1, "one shaded window");
    shades[0]
}

/// `eima plot` of `mcap` into `out` with `args`.
fn plot(mcap: &std::path::Path, out: &std::path::Path, args: &[&str]) -> Run {
    eima().arg("plot").arg(mcap).arg("-o").arg(out).args(args).output().unwrap().into()
}

/// When `state` was first entered, by the run's report.
fn entered(report: &Value, state: &str) -> f64 {
    let states = report["states"].as_array().unwrap();
    let visit = states.iter().find(|s| s["name"] == state).unwrap_or_else(|| panic!("{state}: {report}"));
    visit["entered_at"].as_f64().unwrap()
}

/// A window in seconds: the plot's time axis runs from `--from` to `--to`
/// (read from its tick labels, at the ends of its axis line), every label
/// within it; beneath it the overview's axis runs over the whole recording,
/// the window shaded on it where those times are; the PNG is the SVG's size.
#[test]
fn a_window_in_seconds_is_the_plots_time_axis_with_the_whole_run_beneath() {
    let dir = tempfile::tempdir().unwrap();
    let (mcap, report) = heavy_bottle_recording(dir.path());
    let end = report["sim_time_s"].as_f64().unwrap();
    let (from, to) = (1.5, 4.25);
    let svg_path = dir.path().join("window.svg");
    let r = plot(&mcap, &svg_path, &["--from", "1.5", "--to", "4.25"]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let text = fs::read_to_string(&svg_path).unwrap();
    let doc = roxmltree::Document::parse(&text).expect("valid SVG (XML)");
    let axes = time_axes(&doc);
    assert_eq!(axes.len(), 2, "the plot's time axis and the overview's: {axes:?}");
    let (main, overview) = (&axes[0], &axes[1]);
    let close = |axis: &TimeAxis, got: f64, want: f64| (got - want).abs() <= 1.5 * axis.resolution();
    let (t0, t1) = main.span();
    assert!(close(main, t0, from) && close(main, t1, to), "the plot spans {t0}..{t1} s, not {from}..{to} s");
    assert!(main.ticks.iter().all(|(t, _)| (from..=to).contains(t)), "{:?}", main.ticks);
    assert!(main.ticks.len() >= 4, "{:?}", main.ticks);
    let (o0, o1) = overview.span();
    assert!(close(overview, o0, 0.0) && close(overview, o1, end), "the overview spans {o0}..{o1} s, not 0..{end} s");
    let (x, box_top, width) = shaded_window(&doc);
    let (s0, s1) = (overview.time_at(x), overview.time_at(x + width));
    assert!(close(overview, s0, from) && close(overview, s1, to), "the shade covers {s0}..{s1} s");
    // The plot's signal runs from edge to edge of its axis, and no further;
    // the overview's is the whole run's.
    let (plotted, whole): (Vec<_>, Vec<_>) =
        polylines(&doc, SIGNAL).into_iter().partition(|line| line.iter().all(|p| p.1 < box_top));
    assert_eq!((plotted.len(), whole.len()), (1, 1), "one signal line in each");
    let xs = |line: &[(f64, f64)]| {
        line.iter().map(|p| p.0).fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(x), b.max(x)))
    };
    let ((a, b), (c, d)) = (xs(&plotted[0]), xs(&whole[0]));
    assert!((a - main.line.0).abs() <= 1.0 && (b - main.line.1).abs() <= 1.0, "the plot's line spans x {a}..{b}");
    assert!(
        c >= overview.line.0 - 1.0 && d <= overview.line.1 + 1.0 && d - c > 0.9 * (overview.line.1 - overview.line.0)
    );
    // The title says which part of the run it is.
    assert!(text.contains("heavy: 1.5 s to 4.25 s"), "the title names the window");

    let png_path = dir.path().join("window.png");
    let r = plot(&mcap, &png_path, &["--from", "1.5", "--to", "4.25"]);
    assert_eq!(r.code, 0, "{}", r.stderr);
    let image = Rgb::decode(&fs::read(&png_path).unwrap());
    let size = |a: &str| doc.root_element().attribute(a).unwrap().parse::<usize>().unwrap();
    assert_eq!((image.width, image.height), (size("width"), size("height")));
    assert!(image.height > 420, "the overview is drawn beneath the plot");
}

/// A window by state names, `--from S` and `--to S` each S's first entry
/// (and no `--to`: the recording's end): the plot's axis spans it, its
/// dashed lines are the state changes within it, at their times; the
/// overview has every state change of the run, at its times. A window of a
/// few tens of milliseconds gets labels fine enough to tell its ticks apart.
#[test]
fn a_window_by_state_names_spans_their_entries_with_their_state_changes() {
    let dir = tempfile::tempdir().unwrap();
    let (mcap, report) = heavy_bottle_recording(dir.path());
    let end = report["sim_time_s"].as_f64().unwrap();
    let changes: Vec<(String, f64)> = report["states"].as_array().unwrap()[1..]
        .iter()
        .map(|s| (s["name"].as_str().unwrap().to_owned(), s["entered_at"].as_f64().unwrap()))
        .collect();
    for (from_state, to_state) in [("grasp_object", None), ("lift_object", Some("fail_end"))] {
        let out = dir.path().join(format!("{from_state}.svg"));
        let mut args = vec!["--from", from_state];
        args.extend(to_state.iter().flat_map(|s| ["--to", *s]));
        let r = plot(&mcap, &out, &args);
        assert_eq!(r.code, 0, "{args:?}: {}", r.stderr);
        let text = fs::read_to_string(&out).unwrap();
        let doc = roxmltree::Document::parse(&text).expect("valid SVG (XML)");
        let axes = time_axes(&doc);
        assert_eq!(axes.len(), 2, "{args:?}: {axes:?}");
        let (main, overview) = (&axes[0], &axes[1]);
        let (from, to) = (entered(&report, from_state), to_state.map_or(end, |s| entered(&report, s)));
        let (t0, t1) = main.span();
        let near = |axis: &TimeAxis, got: f64, want: f64| (got - want).abs() <= 1.5 * axis.resolution();
        assert!(near(main, t0, from) && near(main, t1, to), "{args:?}: {t0}..{t1} s, not {from}..{to} s");

        // The dashed lines: the plot's above the overview's box, the
        // overview's in it.
        let (_, box_top, _) = shaded_window(&doc);
        let (mut above, mut inside) = (Vec::new(), Vec::new());
        for dash in polylines(&doc, STATE_CHANGE) {
            if dash[0].1 < box_top { &mut above } else { &mut inside }.push(dash[0].0);
        }
        for xs in [&mut above, &mut inside] {
            xs.sort_by(f64::total_cmp);
            xs.dedup();
        }
        let within: Vec<f64> = changes.iter().map(|c| c.1).filter(|t| (from - 1e-9..=to + 1e-9).contains(t)).collect();
        let at = |axis: &TimeAxis, xs: &[f64]| xs.iter().map(|x| axis.time_at(*x)).collect::<Vec<f64>>();
        let (drawn, all) = (at(main, &above), at(overview, &inside));
        assert_eq!(drawn.len(), within.len(), "{args:?}: lines at {drawn:?}, changes at {within:?}");
        assert!(drawn.iter().zip(&within).all(|(d, w)| near(main, *d, *w)), "{drawn:?} vs {within:?}");
        assert_eq!(all.len(), changes.len(), "{args:?}: overview lines at {all:?}");
        assert!(all.iter().zip(&changes).all(|(d, c)| near(overview, *d, c.1)), "{all:?} vs {changes:?}");
        // The plot's lines are labelled with the state entered.
        for (name, t) in &changes {
            let labelled = doc.descendants().any(|n| n.has_tag_name("text") && n.text().map(str::trim) == Some(name));
            assert_eq!(labelled, (from - 1e-9..=to + 1e-9).contains(t), "{args:?}: label `{name}`");
        }
    }
}

/// The files in `dir`, sorted.
fn names(dir: &std::path::Path) -> Vec<String> {
    let mut n: Vec<String> =
        fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    n.sort();
    n
}

/// A state the run never entered (pick-and-place's `grasp` in a
/// grasp-and-lift run, a typo, an end state not reached): exit 2, the
/// recording's states named in the order entered, the closest suggested —
/// and no figure of either format, nor a temporary file.
#[test]
fn a_window_naming_a_state_not_in_the_recording_is_refused_naming_its_states() {
    let dir = tempfile::tempdir().unwrap();
    let (mcap, report) = heavy_bottle_recording(dir.path());
    let states: Vec<&str> = report["states"].as_array().unwrap().iter().map(|s| s["name"].as_str().unwrap()).collect();
    for figure in ["fig.svg", "fig.png"] {
        let out = dir.path().join(figure);
        for (args, hint) in [
            (&["--from", "grasp"][..], None),
            (&["--from", "grasp_object", "--to", "lift_objct"], Some("did you mean `lift_object`?")),
            (&["--to", "success_end"], None),
        ] {
            let r = plot(&mcap, &out, args);
            assert_eq!(r.code, 2, "{args:?}: {}", r.stderr);
            let state = args[args.len() - 1];
            assert!(r.stderr.contains(&format!("no state `{state}` was entered")), "{}", r.stderr);
            assert!(r.stderr.contains(&states.join(", ")), "the recording's states: {}", r.stderr);
            assert_eq!(hint.is_some_and(|h| r.stderr.contains(h)), hint.is_some(), "{}", r.stderr);
            assert!(!r.stderr.contains("panicked"), "{}", r.stderr);
            assert_eq!(names(dir.path()), ["heavy.mcap"], "{args:?}: nothing written");
        }
    }
}

/// A window that is empty (`--from` at or after `--to`, by state or by
/// seconds) or outside the recording (a negative time, one past its end):
/// exit 2, saying which, and nothing written.
#[test]
fn a_window_that_is_empty_or_outside_the_recording_is_refused_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let (mcap, report) = heavy_bottle_recording(dir.path());
    let end = report["sim_time_s"].as_f64().unwrap();
    let after = format!("{}", end + 1.0);
    let out = dir.path().join("fig.svg");
    for (args, says) in [
        (&["--from", "fail_end", "--to", "grasp_object"][..], "is not before --to"),
        (&["--from", "3", "--to", "2"], "is not before --to"),
        (&["--from", "3", "--to", "3"], "is not before --to"),
        (&["--from", "fail_end"], "is not before --to the end"),
        (&["--from", "-1"], "outside the recording"),
        (&["--to", &after], "outside the recording"),
    ] {
        let r = plot(&mcap, &out, args);
        assert_eq!(r.code, 2, "{args:?}: {}", r.stderr);
        assert!(r.stderr.contains(says), "{args:?}: {}", r.stderr);
        assert!(!r.stderr.contains("panicked"), "{}", r.stderr);
        assert_eq!(names(dir.path()), ["heavy.mcap"], "{args:?}: nothing written");
    }
}
