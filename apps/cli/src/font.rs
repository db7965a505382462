//! The font of the plots, bundled so that a plot looks the same on every machine.

static FONT: &[u8] = include_bytes!("../../../assets/DejaVuSans.ttf");

/// Registers the bundled DejaVu Sans as plotters' "sans-serif".
pub fn register_font() -> anyhow::Result<()> {
    plotters::style::register_font("sans-serif", plotters::style::FontStyle::Normal, FONT)
        .map_err(|_| anyhow::anyhow!("the bundled font could not be loaded"))
}
