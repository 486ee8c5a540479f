//! The map of a sweep (`eima sweep`'s map.svg): for each platform, the
//! share of runs that succeeded in each cell of two factors, green for all,
//! red for none; the measured success/failure contour (where the share
//! crosses one half, by marching squares between the cells' centres); and
//! DESIGN.md's envelope lines on a mass axis. One panel per platform, side
//! by side, on shared axes.

use plotters::{
    coord::Shift,
    prelude::{
        ChartBuilder, DrawingArea, DrawingBackend, IntoDrawingArea, IntoFont, PathElement, RGBColor, Rectangle,
        SVGBackend, Text, WHITE,
    },
    style::{Color, ShapeStyle},
};

use super::font::{FAMILY, register as register_font};

/// One panel: a platform's share of successes per cell, row-major (`j·nx + i`).
pub struct Panel {
    pub title: String,
    pub nx: usize,
    pub ny: usize,
    pub share: Vec<f64>,
}

/// The two axes: each a label and the cells' centres.
pub struct Axes {
    pub x: (&'static str, Vec<f64>),
    pub y: (&'static str, Vec<f64>),
}

/// A reference line across the panels.
pub struct Line {
    /// Across the x axis at `at` (else across the y axis).
    pub vertical: bool,
    pub at: f64,
    pub label: &'static str,
}

/// One panel's size in pixels, and the legend's height below them.
const PANEL: (u32, u32) = (460, 420);
const LEGEND: u32 = 46;
const SUCCESS: RGBColor = RGBColor(0x3a, 0xa0, 0x4a);
const FAILURE: RGBColor = RGBColor(0xd0, 0x3b, 0x2f);
const NO_RUN: RGBColor = RGBColor(0xcc, 0xcc, 0xcc);
const CONTOUR: RGBColor = RGBColor(0x10, 0x10, 0x10);
const ENVELOPE: RGBColor = RGBColor(0x1f, 0x4f, 0xbf);

/// The map as an SVG document.
pub fn svg(panels: &[Panel], axes: &Axes, lines: &[Line]) -> Result<String, String> {
    register_font()?;
    let size = (PANEL.0 * panels.len().max(1) as u32, PANEL.1 + LEGEND);
    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let (maps, legend) = root.split_vertically(PANEL.1);
        for (area, panel) in maps.split_evenly((1, panels.len().max(1))).iter().zip(panels) {
            draw_panel(area, panel, axes, lines)?;
        }
        let caption = "green: every run of the cell succeeded, red: none did; black: the measured 50 % contour";
        let caption2 = "blue: DESIGN.md's envelope, 1.5× the believed mass holds, 3× slips";
        let font = (FAMILY, 13).into_font();
        legend.draw(&Text::new(caption, (12, 6), font.clone())).map_err(|e| e.to_string())?;
        if !lines.is_empty() {
            legend.draw(&Text::new(caption2, (12, 24), font)).map_err(|e| e.to_string())?;
        }
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(text)
}

/// The half-width of a cell along an axis of `centres`.
fn half_step(centres: &[f64]) -> f64 {
    match centres {
        [a, b, ..] => 0.5 * (b - a),
        [a] => 0.05 * a.abs().max(1.0),
        [] => 0.5,
    }
}

fn colour(share: f64) -> RGBColor {
    if share.is_nan() {
        return NO_RUN;
    }
    let mix = |s: u8, f: u8| (f64::from(f) + (f64::from(s) - f64::from(f)) * share).round() as u8;
    RGBColor(mix(SUCCESS.0, FAILURE.0), mix(SUCCESS.1, FAILURE.1), mix(SUCCESS.2, FAILURE.2))
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
    axes: &Axes,
    lines: &[Line],
) -> Result<(), String> {
    let (xs, ys) = (&axes.x.1, &axes.y.1);
    let (hx, hy) = (half_step(xs), half_step(ys));
    let x_range = xs[0] - hx..xs[xs.len() - 1] + hx;
    let y_range = ys[0] - hy..ys[ys.len() - 1] + hy;
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, (FAMILY, 16))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(52)
        .build_cartesian_2d(x_range, y_range)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(axes.x.0)
        .y_desc(axes.y.0)
        .label_style((FAMILY, 12))
        .axis_desc_style((FAMILY, 13))
        .draw()
        .map_err(|e| e.to_string())?;
    let cells = (0..panel.ny).flat_map(|j| (0..panel.nx).map(move |i| (i, j)));
    chart
        .draw_series(cells.map(|(i, j)| {
            let (x, y) = (xs[i], ys[j]);
            Rectangle::new([(x - hx, y - hy), (x + hx, y + hy)], colour(panel.share[j * panel.nx + i]).filled())
        }))
        .map_err(|e| e.to_string())?;
    let contour = ShapeStyle::from(CONTOUR).stroke_width(2);
    chart
        .draw_series(contour_segments(panel, xs, ys).into_iter().map(|s| PathElement::new(s.to_vec(), contour)))
        .map_err(|e| e.to_string())?;
    for line in lines {
        let ends = if line.vertical {
            [(line.at, ys[0] - hy), (line.at, ys[ys.len() - 1] + hy)]
        } else {
            [(xs[0] - hx, line.at), (xs[xs.len() - 1] + hx, line.at)]
        };
        let inside = if line.vertical {
            (xs[0] - hx..=xs[xs.len() - 1] + hx).contains(&line.at)
        } else {
            (ys[0] - hy..=ys[ys.len() - 1] + hy).contains(&line.at)
        };
        if !inside {
            continue;
        }
        let style = ShapeStyle::from(ENVELOPE).stroke_width(2);
        chart.draw_series(std::iter::once(PathElement::new(ends.to_vec(), style))).map_err(|e| e.to_string())?;
        let at = if line.vertical { (line.at, ys[ys.len() - 1]) } else { (xs[0], line.at) };
        let font = (FAMILY, 12).into_font().color(&ENVELOPE);
        chart.draw_series(std::iter::once(Text::new(line.label, at, font))).map_err(|e| e.to_string())?;
    }
    Ok(())
}

/// The share's one-half contour between the cells' centres, as segments
/// (marching squares, the crossing interpolated along each edge; a cell
/// with a missing corner draws nothing).
pub fn contour_segments(panel: &Panel, xs: &[f64], ys: &[f64]) -> Vec<[(f64, f64); 2]> {
    let at = |i: usize, j: usize| panel.share[j * panel.nx + i];
    let mut segments = Vec::new();
    for j in 0..panel.ny.saturating_sub(1) {
        for i in 0..panel.nx.saturating_sub(1) {
            // Corners counter-clockwise from the lower left, and the edges between them.
            let c = [(i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)];
            let v = c.map(|(i, j)| at(i, j));
            if v.iter().any(|v| v.is_nan()) {
                continue;
            }
            let crossing = |a: usize, b: usize| {
                let ((ia, ja), (ib, jb)) = (c[a], c[b]);
                let t = (0.5 - v[a]) / (v[b] - v[a]);
                (xs[ia] + t * (xs[ib] - xs[ia]), ys[ja] + t * (ys[jb] - ys[ja]))
            };
            let crossed: Vec<(f64, f64)> = (0..4)
                .filter(|&e| (v[e] >= 0.5) != (v[(e + 1) % 4] >= 0.5))
                .map(|e| crossing(e, (e + 1) % 4))
                .collect();
            match crossed.as_slice() {
                [a, b] => segments.push([*a, *b]),
                // A saddle: pair each crossing with its neighbour.
                [a, b, c, d] => segments.extend([[*a, *b], [*c, *d]]),
                _ => {}
            }
        }
    }
    segments
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A step from failure (x < 1.5) to success (x > 1.5) on a 4 × 3 grid:
    /// the contour is the vertical line x = 1.5, cell row by cell row.
    #[test]
    fn the_contour_lies_where_the_share_crosses_one_half() {
        let (xs, ys) = (vec![0.0, 1.0, 2.0, 3.0], vec![0.0, 1.0, 2.0]);
        let share = (0..12).map(|k| if k % 4 >= 2 { 1.0 } else { 0.0 }).collect();
        let panel = Panel { title: String::new(), nx: 4, ny: 3, share };
        let s = contour_segments(&panel, &xs, &ys);
        assert_eq!(s.len(), 2);
        for seg in s {
            assert!(seg.iter().all(|(x, _)| (*x - 1.5).abs() < 1e-12), "{seg:?}");
        }
    }
}
