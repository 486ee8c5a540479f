//! The font every figure of the command (`eima plot`, `eima sweep`'s map)
//! sets its text in, compiled in: no system font needed.

use plotters::style::FontStyle;

/// DejaVu Sans, the font every text is laid out in and the PNG's glyphs
/// are drawn from (its licence: `runtime/assets/`).
static FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
/// The family every text of a figure is set in (the name the SVG's text
/// asks its viewer for).
pub const FAMILY: &str = "sans-serif";

/// Registers [`FONT`] as [`FAMILY`] with plotters, once per process.
pub fn register() -> Result<(), String> {
    static REGISTERED: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| plotters::style::register_font(FAMILY, FontStyle::Normal, FONT).is_ok());
    if ok { Ok(()) } else { Err("the bundled font cannot be read".to_owned()) }
}
