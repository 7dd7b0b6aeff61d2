//! The font of PNG figures: DejaVu Sans, located on the machine (Debian's
//! `fonts-dejavu-core`, which `make setup` installs) or named by `UAPA_FONT`. SVG figures
//! carry their text as text, laid out with the same font's metrics.

use std::path::PathBuf;
use std::sync::OnceLock;

/// The font family name figures use.
pub const FAMILY: &str = "sans-serif";

const CANDIDATES: [&str; 4] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/local/share/fonts/DejaVuSans.ttf",
];

/// Where the font was found, or why not.
pub fn locate() -> Result<PathBuf, String> {
    if let Some(p) = std::env::var_os("UAPA_FONT") {
        let p = PathBuf::from(p);
        return if p.is_file() {
            Ok(p)
        } else {
            Err(format!("UAPA_FONT={} is not a file", p.display()))
        };
    }
    CANDIDATES
        .iter()
        .map(PathBuf::from)
        .find(|p| p.is_file())
        .ok_or_else(|| {
            format!(
                "no DejaVuSans.ttf found (looked in {}); install `fonts-dejavu-core` (make setup does) or set UAPA_FONT to a TTF file",
                CANDIDATES.join(", ")
            )
        })
}

/// Registers the font with plotters once; later calls return the first outcome.
pub fn ensure() -> Result<(), String> {
    static DONE: OnceLock<Result<(), String>> = OnceLock::new();
    DONE.get_or_init(|| {
        let p = locate()?;
        let bytes = std::fs::read(&p).map_err(|e| format!("{}: {e}", p.display()))?;
        // plotters keeps the bytes for the process lifetime.
        let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
        plotters::style::register_font(FAMILY, plotters::style::FontStyle::Normal, bytes)
            .map_err(|_| format!("{}: not a usable TTF font", p.display()))
    })
    .clone()
}
