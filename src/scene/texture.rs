//! Textures decoded to linear RGBA with bilinear filtering and glTF wrap modes.

use glam::{Vec2, Vec4};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Wrap {
    #[default]
    Repeat,
    ClampToEdge,
    MirroredRepeat,
}

/// A 2D texture in linear RGBA (color channels sRGB-decoded, alpha linear).
#[derive(Clone, Debug)]
pub struct Texture {
    pub width: u32,
    pub height: u32,
    pub texels: Vec<Vec4>,
    pub wrap_s: Wrap,
    pub wrap_t: Wrap,
}

fn wrap(i: i64, n: u32, mode: Wrap) -> u32 {
    let n = n as i64;
    (match mode {
        Wrap::Repeat => i.rem_euclid(n),
        Wrap::ClampToEdge => i.clamp(0, n - 1),
        Wrap::MirroredRepeat => {
            let p = i.rem_euclid(2 * n);
            if p < n { p } else { 2 * n - 1 - p }
        }
    }) as u32
}

/// Most texels one texture may have (8192 × 4096). A file declaring more is refused from
/// its header, before decoding: a compressed file of kilobytes can claim gigabytes.
pub const MAX_TEXTURE_TEXELS: u64 = 1 << 25;
/// Most texels the textures of one scene may hold together (16 bytes each once decoded).
pub const MAX_SCENE_TEXELS: u64 = 1 << 27;

/// Decodes an encoded image (PNG or JPEG) into a texture. `used` texels are already held by
/// the scene's other textures; the image's size is checked against both limits first.
pub fn decode_image(bytes: &[u8], used: u64, wrap_s: Wrap, wrap_t: Wrap) -> Result<Texture, String> {
    let reader = || {
        image::ImageReader::new(std::io::Cursor::new(bytes))
            .with_guessed_format()
            .map_err(|e| e.to_string())
    };
    let (w, h) = reader()?.into_dimensions().map_err(|e| e.to_string())?;
    let n = w as u64 * h as u64;
    if n > MAX_TEXTURE_TEXELS {
        return Err(format!(
            "{w} × {h} texels exceed the limit of {MAX_TEXTURE_TEXELS} per texture"
        ));
    }
    if used + n > MAX_SCENE_TEXELS {
        return Err(format!(
            "{w} × {h} texels would bring the scene's textures past {MAX_SCENE_TEXELS} texels"
        ));
    }
    let img = reader()?.decode().map_err(|e| e.to_string())?.to_rgba8();
    if img.dimensions() != (w, h) {
        return Err(format!("decoded {:?}, the header says {w} × {h}", img.dimensions()));
    }
    Texture::from_srgb8(w, h, img.as_raw(), wrap_s, wrap_t).ok_or_else(|| "empty image".into())
}

/// Texels held by `textures`.
pub fn texel_count(textures: &[Texture]) -> u64 {
    textures.iter().map(|t| t.texels.len() as u64).sum()
}

impl Texture {
    /// Builds a texture from sRGB-encoded 8-bit RGBA rows (top row first).
    pub fn from_srgb8(width: u32, height: u32, rgba: &[u8], wrap_s: Wrap, wrap_t: Wrap) -> Option<Self> {
        if width == 0 || height == 0 || rgba.len() != width as usize * height as usize * 4 {
            return None;
        }
        let lut: Vec<f32> = (0..256)
            .map(|c| crate::image_io::srgb_to_linear(c as f32 / 255.0))
            .collect();
        let texels = rgba
            .chunks_exact(4)
            .map(|p| {
                Vec4::new(
                    lut[p[0] as usize],
                    lut[p[1] as usize],
                    lut[p[2] as usize],
                    p[3] as f32 / 255.0,
                )
            })
            .collect();
        Some(Self {
            width,
            height,
            texels,
            wrap_s,
            wrap_t,
        })
    }

    fn texel(&self, x: i64, y: i64) -> Vec4 {
        let (x, y) = (wrap(x, self.width, self.wrap_s), wrap(y, self.height, self.wrap_t));
        self.texels[y as usize * self.width as usize + x as usize]
    }

    /// Bilinear sample at `uv` (glTF convention: (0, 0) is the top-left of the image).
    /// Filtering happens in linear space. Non-finite coordinates sample texel (0, 0).
    pub fn sample(&self, uv: Vec2) -> Vec4 {
        let uv = if uv.is_finite() { uv } else { Vec2::ZERO };
        let x = uv.x as f64 * self.width as f64 - 0.5;
        let y = uv.y as f64 * self.height as f64 - 0.5;
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = ((x - x0) as f32, (y - y0) as f32);
        // Huge coordinates: keep the integer math in range (the wrap makes it periodic).
        let clamp = |v: f64| v.clamp(-1e15, 1e15) as i64;
        let (x0, y0) = (clamp(x0), clamp(y0));
        let a = self.texel(x0, y0).lerp(self.texel(x0 + 1, y0), fx);
        let b = self.texel(x0, y0 + 1).lerp(self.texel(x0 + 1, y0 + 1), fx);
        a.lerp(b, fy)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_modes() {
        assert_eq!(wrap(-1, 4, Wrap::Repeat), 3);
        assert_eq!(wrap(5, 4, Wrap::ClampToEdge), 3);
        assert_eq!(wrap(-1, 4, Wrap::ClampToEdge), 0);
        assert_eq!(wrap(4, 4, Wrap::MirroredRepeat), 3);
        assert_eq!(wrap(-1, 4, Wrap::MirroredRepeat), 0);
    }

    #[test]
    fn bilinear_is_linear_and_srgb_decoded() {
        // 2×1: black | white (sRGB 255 = linear 1).
        let t = Texture::from_srgb8(
            2,
            1,
            &[0, 0, 0, 255, 255, 255, 255, 255],
            Wrap::ClampToEdge,
            Wrap::ClampToEdge,
        )
        .unwrap();
        assert!((t.sample(Vec2::new(0.25, 0.5)).x - 0.0).abs() < 1e-6);
        assert!((t.sample(Vec2::new(0.75, 0.5)).x - 1.0).abs() < 1e-6);
        assert!((t.sample(Vec2::new(0.5, 0.5)).x - 0.5).abs() < 1e-6);
        assert!(t.sample(Vec2::new(f32::NAN, 0.0)).is_finite());
        assert!(t.sample(Vec2::new(1e30, -1e30)).is_finite());
        let t2 = Texture::from_srgb8(1, 1, &[188, 0, 0, 255], Wrap::Repeat, Wrap::Repeat).unwrap();
        assert!((t2.sample(Vec2::ZERO).x - 0.5).abs() < 0.01);
        assert!(Texture::from_srgb8(2, 2, &[0; 3], Wrap::Repeat, Wrap::Repeat).is_none());
    }

    /// A PNG of `w` × `h` 8-bit gray texels whose pixel data is a few bytes of anything: the
    /// header alone claims the size.
    fn png_claiming(w: u32, h: u32) -> Vec<u8> {
        let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
        let mut chunk = |kind: &[u8; 4], data: &[u8]| {
            png.extend_from_slice(&(data.len() as u32).to_be_bytes());
            let body = [&kind[..], data].concat();
            png.extend_from_slice(&body);
            png.extend_from_slice(&crc32fast::hash(&body).to_be_bytes());
        };
        let ihdr = [&w.to_be_bytes()[..], &h.to_be_bytes(), &[8, 0, 0, 0, 0]].concat();
        chunk(b"IHDR", &ihdr);
        chunk(b"IDAT", &[0x78, 0x9c, 0x03, 0x00]);
        chunk(b"IEND", &[]);
        png
    }

    #[test]
    fn hostile_image_sizes_are_refused_before_decoding() {
        let e = decode_image(&png_claiming(60_000, 60_000), 0, Wrap::Repeat, Wrap::Repeat).unwrap_err();
        assert!(e.contains("60000 × 60000") && e.contains("per texture"), "{e}");
        // A real 4 × 2 image decodes, unless the scene's other textures leave no room.
        let mut bytes = Vec::new();
        image::RgbaImage::from_pixel(4, 2, image::Rgba([188, 0, 0, 255]))
            .write_to(&mut std::io::Cursor::new(&mut bytes), image::ImageFormat::Png)
            .unwrap();
        let t = decode_image(&bytes, 0, Wrap::Repeat, Wrap::ClampToEdge).unwrap();
        assert_eq!(
            (t.width, t.height, t.texels.len(), t.wrap_t),
            (4, 2, 8, Wrap::ClampToEdge)
        );
        assert!((t.sample(Vec2::ZERO).x - 0.5).abs() < 0.01);
        assert_eq!(texel_count(&[t.clone(), t]), 16);
        let e = decode_image(&bytes, MAX_SCENE_TEXELS - 7, Wrap::Repeat, Wrap::Repeat).unwrap_err();
        assert!(e.contains("scene's textures"), "{e}");
        assert!(decode_image(&bytes, MAX_SCENE_TEXELS - 8, Wrap::Repeat, Wrap::Repeat).is_ok());
        assert!(decode_image(&bytes[..20], 0, Wrap::Repeat, Wrap::Repeat).is_err());
    }
}
