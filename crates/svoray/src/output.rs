//! Writing images without leaving partial files or overwriting inputs.

use anyhow::{Context, Result, bail};
use std::path::Path;

/// Writes an RGB8 PNG atomically: to a temporary file beside `path`, then renamed over it, so a
/// failed write leaves nothing behind. Refuses to write over `protect` (the scene file).
pub fn write_png(path: &Path, width: u32, height: u32, rgb: &[u8], protect: Option<&Path>) -> Result<()> {
    if let Some(p) = protect
        && let (Ok(a), Ok(b)) = (path.canonicalize(), p.canonicalize())
        && a == b
    {
        bail!("{}: refusing to overwrite the input scene with the rendered image", path.display());
    }
    if path.is_dir() {
        bail!("{}: is a directory, not an image file", path.display());
    }
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    if ext.as_deref() != Some("png") {
        bail!("{}: output must be a .png file", path.display());
    }
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let name = path.file_name().context("output path has no file name")?.to_string_lossy();
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let result =
        image::save_buffer_with_format(&tmp, rgb, width, height, image::ColorType::Rgb8, image::ImageFormat::Png)
            .with_context(|| format!("{}: cannot write the image", path.display()))
            .and_then(|()| {
                std::fs::rename(&tmp, path)
                    .with_context(|| format!("{}: cannot move the image into place", path.display()))
            });
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}
