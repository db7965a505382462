//! Helpers shared by the `needle` and `catheter` binaries (included by `#[path]`: not a target).

use std::path::Path;

static FONT: &[u8] = include_bytes!("../../../assets/DejaVuSans.ttf");

/// Registers the bundled DejaVu Sans as plotters' "sans-serif".
pub(crate) fn register_font() -> anyhow::Result<()> {
    plotters::style::register_font("sans-serif", plotters::style::FontStyle::Normal, FONT)
        .map_err(|_| anyhow::anyhow!("the bundled font could not be loaded"))
}

/// Writes `value` as pretty JSON to `target` (`-` = stdout), creating its folder.
pub(crate) fn write_json(target: &Path, value: &serde_json::Value) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(value)?;
    if target.as_os_str() == "-" {
        println!("{text}");
    } else {
        if let Some(dir) = target.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)?;
        }
        std::fs::write(target, text + "\n")?;
    }
    Ok(())
}
