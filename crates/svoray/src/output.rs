//! Writing output files without leaving partial files or overwriting inputs.

use anyhow::{Context, Result, bail};
use std::path::Path;

/// Checks an output path before any work: one of the allowed extensions (returned, lower case),
/// not a directory, not the input.
pub fn check_output(path: &Path, extensions: &[&str], protect: Option<&Path>) -> Result<String> {
    if let Some(p) = protect
        && let (Ok(a), Ok(b)) = (path.canonicalize(), p.canonicalize())
        && a == b
    {
        bail!("{}: refusing to overwrite the input scene", path.display());
    }
    if path.is_dir() {
        bail!("{}: is a directory, not a file", path.display());
    }
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).unwrap_or_default();
    if !extensions.contains(&ext.as_str()) {
        let names: Vec<String> = extensions.iter().map(|e| format!(".{e}")).collect();
        bail!("{}: output must be a {} file", path.display(), names.join(" or "));
    }
    Ok(ext)
}

/// Writes a file atomically: to a temporary file beside `path`, then renamed over it, so that a
/// failed write leaves nothing behind.
fn write_atomically(path: &Path, write: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let name = path.file_name().context("output path has no file name")?.to_string_lossy();
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let result = write(&tmp).and_then(|()| {
        std::fs::rename(&tmp, path).with_context(|| format!("{}: cannot move the file into place", path.display()))
    });
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Writes a frame atomically: 8-bit sRGB PNG for `.png`, linear 32-bit float OpenEXR for
/// `.exr` (the frame must then hold linear values).
pub fn write_frame(path: &Path, frame: &svo_core::Frame, protect: Option<&Path>) -> Result<()> {
    let ext = check_output(path, &["png", "exr"], protect)?;
    let (w, h) = (frame.width, frame.height);
    write_atomically(path, |tmp| {
        let result = if ext == "exr" {
            let linear = frame.linear.clone().context("internal: no linear values were kept for EXR output")?;
            let img = image::Rgb32FImage::from_raw(w, h, linear).context("internal: linear buffer size")?;
            img.save_with_format(tmp, image::ImageFormat::OpenExr)
        } else {
            image::save_buffer_with_format(tmp, &frame.rgb, w, h, image::ColorType::Rgb8, image::ImageFormat::Png)
        };
        result.with_context(|| format!("{}: cannot write the image", path.display()))
    })
}

/// Writes bytes atomically, after [`check_output`].
pub fn write_bytes(path: &Path, extension: &str, bytes: &[u8], protect: Option<&Path>) -> Result<()> {
    check_output(path, &[extension], protect)?;
    write_atomically(path, |tmp| {
        std::fs::write(tmp, bytes).with_context(|| format!("{}: cannot write", path.display()))
    })
}

/// A linear RGB image read from an EXR file, with its size.
fn read_linear(path: &Path, budget: &svo_scene::Budget) -> Result<(u32, u32, Vec<f32>)> {
    let bytes = svo_scene::read_regular_file(path, budget, "an image")?;
    let img = image::load_from_memory_with_format(&bytes, image::ImageFormat::OpenExr)
        .with_context(|| format!("{}: not a readable EXR image", path.display()))?
        .into_rgb32f();
    Ok((img.width(), img.height(), img.into_raw()))
}

/// Relative MSE of `test` against `reference`: the mean over pixels and channels of
/// `(t - r)^2 / (r^2 + 0.01)`.
pub fn rel_mse(test: &[f32], reference: &[f32]) -> f64 {
    let sum: f64 = test
        .iter()
        .zip(reference)
        .map(|(&t, &r)| {
            let (t, r) = (f64::from(t), f64::from(r));
            (t - r).powi(2) / (r * r + 0.01)
        })
        .sum();
    sum / reference.len().max(1) as f64
}

/// `svoray compare`: each image's relative MSE against the reference.
pub fn compare(args: &crate::cli::CompareArgs, budget: &svo_scene::Budget) -> Result<()> {
    let (w, h, reference) = read_linear(&args.reference, budget)?;
    for path in &args.images {
        let (tw, th, test) = read_linear(path, budget)?;
        anyhow::ensure!(
            (tw, th) == (w, h),
            "{}: {tw}x{th}, but the reference {} is {w}x{h}",
            path.display(),
            args.reference.display()
        );
        println!("{}\trelmse {:.6}", path.display(), rel_mse(&test, &reference));
    }
    Ok(())
}
