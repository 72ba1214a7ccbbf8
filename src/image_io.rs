//! Image output: PNG (8-bit, sRGB-encoded) and EXR (linear f32 RGBA, single-channel depth).
//! Every writer goes through a temporary file in the target directory that is renamed into
//! place only when complete, so a failed run never leaves a half-written file.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Errors of image output.
#[derive(Debug, thiserror::Error)]
pub enum ImageIoError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: PNG encoding failed: {source}")]
    Png {
        path: PathBuf,
        #[source]
        source: image::ImageError,
    },
    #[error("{path}: EXR encoding failed: {source}")]
    Exr {
        path: PathBuf,
        #[source]
        source: exr::error::Error,
    },
    #[error("{path}: image of {width}x{height} needs {expected} values, got {got}")]
    Size {
        path: PathBuf,
        width: u32,
        height: u32,
        expected: usize,
        got: usize,
    },
}

/// Linear → sRGB transfer function (IEC 61966-2-1), for one channel in [0, 1].
pub fn linear_to_srgb(c: f32) -> f32 {
    let c = if c.is_nan() { 0.0 } else { c.clamp(0.0, 1.0) };
    if c <= 0.003_130_8 {
        c * 12.92
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

/// sRGB → linear transfer function, for one channel in [0, 1].
pub fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.040_45 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// Encodes a linear value in [0, 1] as an 8-bit sRGB code.
pub fn encode_srgb8(c: f32) -> u8 {
    (linear_to_srgb(c) * 255.0 + 0.5) as u8
}

/// A temporary file in `path`'s directory (so the final rename stays on one file system),
/// to be persisted onto `path`. Its mode is 0666 less the umask, like any file the user
/// creates, not tempfile's private 0600: outputs stay readable as the user expects.
pub fn temp_beside(path: &Path) -> std::io::Result<tempfile::NamedTempFile> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let mut b = tempfile::Builder::new();
    b.prefix(".vastworld-").suffix(".tmp");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        b.permissions(std::fs::Permissions::from_mode(0o666));
    }
    b.tempfile_in(dir)
}

/// Writes to `path` atomically: `write` fills a temporary file in the same directory,
/// which is then renamed over `path`. On any error the temporary file is removed.
pub fn write_atomic<E>(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<&mut tempfile::NamedTempFile>) -> Result<(), E>,
    wrap: impl FnOnce(E) -> ImageIoError,
) -> Result<(), ImageIoError> {
    let io = |source| ImageIoError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut tmp = temp_beside(path).map_err(io)?;
    {
        let mut w = BufWriter::new(&mut tmp);
        write(&mut w).map_err(wrap)?;
        w.flush().map_err(io)?;
    }
    tmp.as_file().sync_all().map_err(io)?;
    tmp.persist(path).map_err(|e| io(e.error))?;
    Ok(())
}

fn check_len(path: &Path, width: u32, height: u32, per_pixel: usize, got: usize) -> Result<(), ImageIoError> {
    let expected = width as usize * height as usize * per_pixel;
    if got != expected || width == 0 || height == 0 {
        return Err(ImageIoError::Size {
            path: path.to_path_buf(),
            width,
            height,
            expected,
            got,
        });
    }
    Ok(())
}

/// Writes 8-bit RGBA that is already sRGB-encoded (e.g. read back from an `_SRGB` target).
pub fn write_png_rgba8(path: &Path, width: u32, height: u32, rgba: &[u8]) -> Result<(), ImageIoError> {
    check_len(path, width, height, 4, rgba.len())?;
    let p = path.to_path_buf();
    write_atomic(
        path,
        |w| {
            image::write_buffer_with_format(
                w,
                rgba,
                width,
                height,
                image::ExtendedColorType::Rgba8,
                image::ImageFormat::Png,
            )
        },
        |source| ImageIoError::Png { path: p, source },
    )
}

/// Writes linear RGBA floats as an sRGB-encoded 8-bit PNG (alpha stays linear).
pub fn write_png_linear(path: &Path, width: u32, height: u32, rgba: &[[f32; 4]]) -> Result<(), ImageIoError> {
    check_len(path, width, height, 1, rgba.len())?;
    write_png_rgba8(path, width, height, &linear_to_srgb8(rgba))
}

/// Linear f32 RGBA → sRGB-encoded RGBA8 (alpha linear), as [`write_png_linear`] stores it.
pub fn linear_to_srgb8(rgba: &[[f32; 4]]) -> Vec<u8> {
    rgba.iter()
        .flat_map(|p| {
            [
                encode_srgb8(p[0]),
                encode_srgb8(p[1]),
                encode_srgb8(p[2]),
                (p[3].clamp(0.0, 1.0) * 255.0 + 0.5) as u8,
            ]
        })
        .collect()
}

/// Writes linear f32 RGBA as an EXR.
pub fn write_exr_rgba(path: &Path, width: u32, height: u32, rgba: &[[f32; 4]]) -> Result<(), ImageIoError> {
    use exr::prelude::*;
    check_len(path, width, height, 1, rgba.len())?;
    let p = path.to_path_buf();
    let w = width as usize;
    write_atomic(
        path,
        |out| {
            let channels = SpecificChannels::rgba(|Vec2(x, y): Vec2<usize>| {
                let c = rgba[y * w + x];
                (c[0], c[1], c[2], c[3])
            });
            // One block after another: the same image always gives the same file (blocks
            // compressed in parallel are written in the order they finish).
            Image::from_channels((width as usize, height as usize), channels)
                .write()
                .non_parallel()
                .to_buffered(out)
        },
        |source| ImageIoError::Exr { path: p, source },
    )
}

/// Writes one f32 channel (named `Z` as the EXR depth convention) as an EXR.
pub fn write_exr_depth(path: &Path, width: u32, height: u32, depth: &[f32]) -> Result<(), ImageIoError> {
    use exr::prelude::*;
    check_len(path, width, height, 1, depth.len())?;
    let p = path.to_path_buf();
    write_atomic(
        path,
        |out| {
            let z = AnyChannel::new("Z", FlatSamples::F32(depth.to_vec()));
            let layer = Layer::new(
                (width as usize, height as usize),
                LayerAttributes::named("depth"),
                Encoding::FAST_LOSSLESS,
                AnyChannels::sort(vec![z].into()),
            );
            Image::from_layer(layer).write().non_parallel().to_buffered(out) // deterministic bytes
        },
        |source| ImageIoError::Exr { path: p, source },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_round_trip() {
        for i in 0..=255u32 {
            let c = i as f32 / 255.0;
            assert!((srgb_to_linear(linear_to_srgb(c)) - c).abs() < 1e-5);
        }
        assert_eq!(encode_srgb8(0.0), 0);
        assert_eq!(encode_srgb8(1.0), 255);
        assert_eq!(encode_srgb8(f32::NAN), 0);
        assert_eq!(encode_srgb8(0.5), 188); // 0.7354 * 255
    }

    #[test]
    fn png_and_exr_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let (w, h) = (5u32, 3u32);
        let px: Vec<[f32; 4]> = (0..w * h).map(|i| [i as f32 / 15.0, 0.25, 1.0, 1.0]).collect();
        let png = dir.path().join("a.png");
        write_png_linear(&png, w, h, &px).unwrap();
        let back = image::open(&png).unwrap().to_rgba8();
        assert_eq!(back.dimensions(), (w, h));
        assert_eq!(
            back.get_pixel(1, 0).0,
            [encode_srgb8(1.0 / 15.0), encode_srgb8(0.25), 255, 255]
        );

        let exr_path = dir.path().join("a.exr");
        write_exr_rgba(&exr_path, w, h, &px).unwrap();
        let img = exr::prelude::read_first_rgba_layer_from_file(
            &exr_path,
            |res, _| vec![[0f32; 4]; res.width() * res.height()],
            |buf, pos, (r, g, b, a): (f32, f32, f32, f32)| buf[pos.y() * 5 + pos.x()] = [r, g, b, a],
        )
        .unwrap();
        assert_eq!(img.layer_data.channel_data.pixels, px);

        let z_path = dir.path().join("z.exr");
        let z: Vec<f32> = (0..w * h).map(|i| i as f32 * 0.5).collect();
        write_exr_depth(&z_path, w, h, &z).unwrap();
        let zi = exr::prelude::read_all_flat_layers_from_file(&z_path).unwrap();
        let ch = &zi.layer_data[0].channel_data.list[0];
        assert_eq!(ch.name.to_string(), "Z");
        let vals: Vec<f32> = ch.sample_data.values_as_f32().collect();
        assert_eq!(vals, z);
    }

    #[test]
    fn failed_write_keeps_the_old_file_and_leaves_no_temp() {
        let dir = tempfile::tempdir().unwrap();
        let png = dir.path().join("keep.png");
        std::fs::write(&png, b"precious").unwrap();
        // Wrong pixel count: rejected before anything is written.
        assert!(matches!(
            write_png_rgba8(&png, 4, 4, &[0u8; 7]),
            Err(ImageIoError::Size { .. })
        ));
        // An encoder failure midway: the temporary file is dropped, the old file stays.
        let r = write_atomic(
            &png,
            |w| {
                w.write_all(b"half")?;
                Err(std::io::Error::other("encoder failed"))
            },
            |source| ImageIoError::Io {
                path: png.clone(),
                source,
            },
        );
        assert!(r.is_err());
        assert_eq!(std::fs::read(&png).unwrap(), b"precious");
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .flatten()
            .map(|e| e.file_name())
            .collect();
        assert_eq!(names.len(), 1, "temporary file left behind: {names:?}");
    }

    #[cfg(unix)]
    #[test]
    fn written_files_get_the_mode_of_any_new_file() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let plain = dir.path().join("plain.txt");
        std::fs::write(&plain, b"x").unwrap();
        let png = dir.path().join("out.png");
        write_png_rgba8(&png, 1, 1, &[0u8; 4]).unwrap();
        let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
        // 0666 less the umask, as for std::fs::write; not the temporary file's 0600 (with
        // the usual umask 022: 0644 against 0600).
        assert_eq!(mode(&png), mode(&plain));
    }
}
