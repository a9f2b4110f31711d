//! Rendered images on the host and their encodings (SPEC §7): PNG as 8-bit linear RGBA with
//! `round(clamp(x, 0, 1) * 255)`, EXR as 32-bit float linear RGBA, unclamped. Alpha is `1 - T`
//! in both (docs/CONVENTIONS.md).

use std::path::Path;

use crate::error::{Error, Result};

/// A linear RGBA float image, row 0 at the top.
#[derive(Clone, Debug, PartialEq)]
pub struct FloatImage {
    pub width: u32,
    pub height: u32,
    /// `width * height` pixels, row-major from the top-left.
    pub pixels: Vec<[f32; 4]>,
}

impl FloatImage {
    /// An image filled with `value`.
    pub fn filled(width: u32, height: u32, value: [f32; 4]) -> Self {
        Self {
            width,
            height,
            pixels: vec![value; width as usize * height as usize],
        }
    }

    /// The pixel at `(x, y)` (NaN outside the image).
    pub fn get(&self, x: u32, y: u32) -> [f32; 4] {
        if x >= self.width || y >= self.height {
            return [f32::NAN; 4];
        }
        self.pixels
            .get(y as usize * self.width as usize + x as usize)
            .copied()
            .unwrap_or([f32::NAN; 4])
    }

    /// The 8-bit encoding of SPEC §7.
    pub fn to_rgba8(&self) -> image::RgbaImage {
        let bytes = self
            .pixels
            .iter()
            .flat_map(|p| p.map(encode_unorm8))
            .collect();
        image::RgbaImage::from_raw(self.width, self.height, bytes)
            .unwrap_or_else(|| image::RgbaImage::new(self.width, self.height))
    }

    /// Writes an 8-bit linear RGBA PNG.
    pub fn write_png(&self, path: &Path) -> Result<()> {
        self.to_rgba8()
            .save_with_format(path, image::ImageFormat::Png)
            .map_err(|e| Error::Output {
                path: path.to_path_buf(),
                message: e.to_string(),
            })
    }

    /// Writes a 32-bit float linear RGBA OpenEXR file.
    pub fn write_exr(&self, path: &Path) -> Result<()> {
        let floats = self.pixels.iter().flatten().copied().collect();
        let output_error = |message: String| Error::Output {
            path: path.to_path_buf(),
            message,
        };
        let image = image::Rgba32FImage::from_raw(self.width, self.height, floats)
            .ok_or_else(|| output_error("pixel count does not match the size".into()))?;
        image::DynamicImage::ImageRgba32F(image)
            .save_with_format(path, image::ImageFormat::OpenExr)
            .map_err(|e| output_error(e.to_string()))
    }
}

/// `round(clamp(x, 0, 1) * 255)`; NaN encodes as 0.
pub fn encode_unorm8(x: f32) -> u8 {
    if x.is_nan() {
        0
    } else {
        (x.clamp(0.0, 1.0) * 255.0).round() as u8
    }
}
