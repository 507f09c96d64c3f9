//! The bundled DejaVu Sans, registered once with plotters: without font-kit plotters knows no
//! fonts, and the report's figures and the environment's frames must draw text on machines
//! without fontconfig.

use std::sync::Once;

use plotters::style::FontStyle;

/// Registers "sans-serif" (regular and bold); idempotent.
pub fn register() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The bytes are the crate's bundled TTFs, so parsing cannot fail in practice; if it
        // did, text would fail to draw and that error is reported by whoever draws.
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            dejavu::sans::regular(),
        );
        let _ = plotters::style::register_font("sans-serif", FontStyle::Bold, dejavu::sans::bold());
    });
}
