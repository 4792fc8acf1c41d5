//! Rasterising sim2d's SVG pictures (resvg / tiny-skia) into RGB images.

use crate::error::value_error;
use pyo3::PyResult;

/// An RGB image, row-major, `height x width x 3`.
pub struct Rgb {
    pub height: usize,
    pub width: usize,
    pub data: Vec<u8>,
}

/// Rasterises `svg` (text elements are not drawn: no fonts are loaded).
pub fn rasterise(svg: &str) -> PyResult<Rgb> {
    let tree = resvg::usvg::Tree::from_str(svg, &resvg::usvg::Options::default())
        .map_err(|e| value_error(format!("rendering: bad SVG: {e}")))?;
    let size = tree.size().to_int_size();
    let mut pixmap = resvg::tiny_skia::Pixmap::new(size.width(), size.height())
        .ok_or_else(|| value_error("rendering: empty picture"))?;
    pixmap.fill(resvg::tiny_skia::Color::WHITE);
    resvg::render(
        &tree,
        resvg::tiny_skia::Transform::identity(),
        &mut pixmap.as_mut(),
    );
    // The background is opaque white, so premultiplied RGBA is plain RGBA with alpha 255.
    let data = pixmap
        .data()
        .chunks_exact(4)
        .flat_map(|p| [p[0], p[1], p[2]])
        .collect();
    Ok(Rgb {
        height: size.height() as usize,
        width: size.width() as usize,
        data,
    })
}
