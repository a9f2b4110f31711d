//! Rendered images on the host and their encodings (docs/MODEL.md §7): PNG as 8-bit linear
//! RGB, the pixel as rendered over its background, `round(clamp(x, 0, 1) * 255)`, with no
//! gAMA, sRGB or iCCP chunk, and optionally the coverage `1 - T` as alpha ([`PngAlpha`]); EXR
//! as 32-bit float linear RGBA, unclamped, alpha = `1 - T`. Files are written whole or not at
//! all ([`mod@file`]).

pub mod file;

use std::path::Path;

use file::{write_file, FileFormat};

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

    /// The PNG file's bytes: 8-bit linear RGB, or RGBA with `alpha`'s coverage. The encoder
    /// writes no colour-space chunk (gAMA, sRGB, iCCP, cHRM), so viewers show the stored
    /// values as they are.
    pub fn encode_png(&self, alpha: PngAlpha) -> std::result::Result<Vec<u8>, String> {
        use image::ImageEncoder as _;
        let (channels, colour) = match alpha {
            PngAlpha::Opaque => (3, image::ExtendedColorType::Rgb8),
            PngAlpha::Coverage => (4, image::ExtendedColorType::Rgba8),
        };
        let bytes: Vec<u8> = self
            .pixels
            .iter()
            .flat_map(|p| p[..channels].iter().map(|&x| encode_unorm8(x)))
            .collect();
        let mut png = Vec::new();
        image::codecs::png::PngEncoder::new(&mut png)
            .write_image(&bytes, self.width, self.height, colour)
            .map_err(|e| e.to_string())?;
        Ok(png)
    }

    /// The OpenEXR file's bytes: 32-bit float linear RGBA.
    pub fn encode_exr(&self) -> std::result::Result<Vec<u8>, String> {
        let floats = self.pixels.iter().flatten().copied().collect();
        let image = image::Rgba32FImage::from_raw(self.width, self.height, floats)
            .ok_or_else(|| "pixel count does not match the size".to_owned())?;
        let mut exr = std::io::Cursor::new(Vec::new());
        image::DynamicImage::ImageRgba32F(image)
            .write_to(&mut exr, image::ImageFormat::OpenExr)
            .map_err(|e| e.to_string())?;
        Ok(exr.into_inner())
    }

    /// Writes the PNG of [`Self::encode_png`] whole or not at all.
    pub fn write_png(&self, path: &Path, alpha: PngAlpha) -> Result<()> {
        let png = self.encode_png(alpha).map_err(|message| Error::Output {
            path: path.to_path_buf(),
            message,
        })?;
        write_file(path, FileFormat::Png, png)
    }

    /// Writes the EXR of [`Self::encode_exr`] whole or not at all.
    pub fn write_exr(&self, path: &Path) -> Result<()> {
        let exr = self.encode_exr().map_err(|message| Error::Output {
            path: path.to_path_buf(),
            message,
        })?;
        write_file(path, FileFormat::Exr, exr)
    }
}

/// What a PNG's alpha channel holds (docs/MODEL.md §7).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum PngAlpha {
    /// No alpha channel: RGB, the pixel as rendered over its background (the default).
    #[default]
    Opaque,
    /// Alpha = coverage `1 - T`, for compositing (`dvr render --png-alpha`); the colour still
    /// holds the background, so render over a black one to get premultiplied colour.
    Coverage,
}

/// `round(clamp(x, 0, 1) * 255)`; NaN encodes as 0.
pub fn encode_unorm8(x: f32) -> u8 {
    if x.is_nan() {
        0
    } else {
        (x.clamp(0.0, 1.0) * 255.0).round() as u8
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The PNG's chunk types, in order.
    fn chunks(png: &[u8]) -> Vec<String> {
        let mut names = Vec::new();
        let mut at = 8;
        while at + 8 <= png.len() {
            let length = u32::from_be_bytes([png[at], png[at + 1], png[at + 2], png[at + 3]]);
            names.push(String::from_utf8_lossy(&png[at + 4..at + 8]).into_owned());
            at += 12 + length as usize;
        }
        names
    }

    #[test]
    fn png_is_opaque_rgb_without_colour_space_chunks() {
        let mut image = FloatImage::filled(3, 2, [0.25, 1.5, f32::NAN, 0.5]);
        image.pixels[1] = [-1.0, 0.5, 1.0, 1.0];
        for (alpha, colour_type, channels) in
            [(PngAlpha::Opaque, 2u8, 3usize), (PngAlpha::Coverage, 6, 4)]
        {
            let png = image.encode_png(alpha).expect("encode");
            let names = chunks(&png);
            assert_eq!(names.first().map(String::as_str), Some("IHDR"), "{names:?}");
            for unwanted in ["gAMA", "sRGB", "iCCP", "cHRM"] {
                assert!(!names.iter().any(|n| n == unwanted), "{names:?}");
            }
            // IHDR: width, height, bit depth, colour type.
            assert_eq!(&png[16..26], &[0, 0, 0, 3, 0, 0, 0, 2, 8, colour_type]);
            let decoded = image::load_from_memory(&png).expect("decode");
            let bytes = decoded.as_bytes();
            assert_eq!(bytes.len(), 6 * channels);
            let expected: [u8; 4] = [64, 255, 0, 128];
            assert_eq!(&bytes[..channels], &expected[..channels]);
            assert_eq!(
                &bytes[channels..2 * channels],
                &[0, 128, 255, 255][..channels]
            );
        }
    }
}
