//! Writing pictures: SVG as is, PNG rasterised with resvg using the bundled DejaVu Sans,
//! so the text looks the same on every machine.

use crate::CliError;
use resvg::{tiny_skia, usvg};
use std::path::Path;
use std::sync::Arc;

const FONT: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");

pub fn write(svg: &str, output: &Path, scale: f32) -> Result<(), CliError> {
    let io = |source| CliError::Io {
        path: output.to_path_buf(),
        source,
    };
    match output.extension().and_then(|e| e.to_str()) {
        Some("svg") => std::fs::write(output, svg).map_err(io),
        Some("png") => {
            let png = rasterise(svg, scale)?;
            std::fs::write(output, png).map_err(io)
        }
        _ => Err(CliError::Usage(format!(
            "{}: the output must end in .svg or .png",
            output.display()
        ))),
    }
}

/// SVG → PNG bytes at `scale` pixels per SVG unit.
pub fn rasterise(svg: &str, scale: f32) -> Result<Vec<u8>, CliError> {
    if !(scale > 0.0 && scale <= 8.0) {
        return Err(CliError::Usage(format!(
            "--scale {scale} must be in (0, 8]"
        )));
    }
    let mut options = usvg::Options {
        font_family: "DejaVu Sans".into(),
        ..usvg::Options::default()
    };
    Arc::make_mut(&mut options.fontdb).load_font_data(FONT.to_vec());
    let tree = usvg::Tree::from_str(svg, &options)
        .map_err(|e| CliError::Picture(format!("SVG parse: {e}")))?;
    let size = tree.size();
    let (w, h) = (
        (size.width() * scale).ceil() as u32,
        (size.height() * scale).ceil() as u32,
    );
    let mut pixmap = tiny_skia::Pixmap::new(w, h)
        .ok_or_else(|| CliError::Picture(format!("cannot allocate a {w}×{h} picture")))?;
    resvg::render(
        &tree,
        tiny_skia::Transform::from_scale(scale, scale),
        &mut pixmap.as_mut(),
    );
    pixmap
        .encode_png()
        .map_err(|e| CliError::Picture(format!("PNG encode: {e}")))
}
