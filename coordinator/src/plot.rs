//! Shared plotting helpers for the generated docs: a font for plotters' text, colours, and
//! writing one figure as SVG or PNG.
//!
//! plotters renders text with ab_glyph (pure Rust) from a TrueType font read at run time:
//! `$UPLAN_FONT` when set, else the first of a few usual system paths (Debian's
//! fonts-dejavu-core provides the first one). Nothing about fonts is needed to build; a
//! machine without any font gets an error that says what to install.

use crate::sink::Batch;
use image::ImageEncoder;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use uplan_compiler::{Error, Result};

const FONT_PATHS: [&str; 6] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/usr/share/fonts/truetype/freefont/FreeSans.ttf",
    "/System/Library/Fonts/Supplemental/Arial.ttf",
];

/// Colour-blind-safe colours (Okabe–Ito).
pub const COLOURS: [RGBColor; 7] = [
    RGBColor(0, 114, 178),
    RGBColor(213, 94, 0),
    RGBColor(0, 158, 115),
    RGBColor(204, 121, 167),
    RGBColor(230, 159, 0),
    RGBColor(86, 180, 233),
    RGBColor(0, 0, 0),
];

/// What drawing into a backend `DB` returns.
pub type DrawResult<DB> =
    std::result::Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

/// A figure that can be drawn on any backend.
pub trait Figure {
    fn render<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB>;
}

/// Find and register a font for "sans-serif", once per process.
pub fn font() -> Result<()> {
    static FONT: OnceLock<std::result::Result<PathBuf, String>> = OnceLock::new();
    let found = FONT.get_or_init(|| {
        let wanted = std::env::var_os("UPLAN_FONT").map(PathBuf::from);
        let candidates: Vec<PathBuf> = match wanted {
            Some(p) => vec![p],
            None => FONT_PATHS.iter().map(PathBuf::from).collect(),
        };
        for p in &candidates {
            let Ok(bytes) = std::fs::read(p) else {
                continue;
            };
            let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                return Ok(p.clone());
            }
        }
        Err(format!(
            "no usable TrueType font for the plot's text (tried {}); install one \
             (Debian: apt-get install fonts-dejavu-core) or set UPLAN_FONT=FILE.ttf",
            candidates
                .iter()
                .map(|p| uplan_compiler::error::path(p))
                .collect::<Vec<_>>()
                .join(", ")
        ))
    });
    found
        .as_ref()
        .map(|_| ())
        .map_err(|e| Error::Invalid(e.clone()))
}

/// Draw `fig` for `path` into `batch`: SVG for a `.svg` name, PNG otherwise. The file is
/// replaced when the batch is committed, with the page that shows it.
pub fn save(fig: &impl Figure, path: &Path, size: (u32, u32), batch: &mut Batch) -> Result<()> {
    let bytes = render(fig, path, size)?;
    batch.write(path, &bytes)
}

/// Draw `fig` for `stem.svg` and `stem.png` into `batch`.
pub fn save_both(
    fig: &impl Figure,
    stem: &Path,
    size: (u32, u32),
    batch: &mut Batch,
) -> Result<()> {
    ["svg", "png"]
        .into_iter()
        .try_for_each(|ext| save(fig, &stem.with_extension(ext), size, batch))
}

/// The bytes of `fig` as the file `path` (SVG or PNG by its name) should hold. Drawn in
/// memory, not by the backends into `path`, so that the file is written atomically
/// ([`crate::sink::write`]) and never left half-drawn.
fn render(fig: &impl Figure, path: &Path, size: (u32, u32)) -> Result<Vec<u8>> {
    font()?;
    let shown = path.display().to_string();
    let fail = |e: String| Error::io(&shown, std::io::Error::other(e));
    if path.extension().and_then(|e| e.to_str()) == Some("svg") {
        let mut svg = String::new();
        {
            let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
            fig.render(&root).map_err(|e| fail(e.to_string()))?;
            root.present().map_err(|e| fail(e.to_string()))?;
        }
        return Ok(svg.into_bytes());
    }
    let (w, h) = size;
    let mut rgb = vec![0u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
        fig.render(&root).map_err(|e| fail(e.to_string()))?;
        root.present().map_err(|e| fail(e.to_string()))?;
    }
    // The encoder and settings that plotters' own file target uses (`image`'s default PNG
    // encoder), so the bytes are what drawing into the file made.
    let mut png = Vec::new();
    image::codecs::png::PngEncoder::new(&mut png)
        .write_image(&rgb, w, h, image::ColorType::Rgb8)
        .map_err(|e| fail(e.to_string()))?;
    Ok(png)
}
