//! Writing output files without leaving partial files or overwriting inputs.

use anyhow::{Context, Result, bail};
use std::path::Path;

/// Checks an output path before any work: the right extension, not a directory, not the input.
pub fn check_output(path: &Path, extension: &str, protect: Option<&Path>) -> Result<()> {
    if let Some(p) = protect
        && let (Ok(a), Ok(b)) = (path.canonicalize(), p.canonicalize())
        && a == b
    {
        bail!("{}: refusing to overwrite the input scene", path.display());
    }
    if path.is_dir() {
        bail!("{}: is a directory, not a file", path.display());
    }
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    if ext.as_deref() != Some(extension) {
        bail!("{}: output must be a .{extension} file", path.display());
    }
    Ok(())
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

/// Writes an RGB8 PNG atomically, after [`check_output`].
pub fn write_png(path: &Path, width: u32, height: u32, rgb: &[u8], protect: Option<&Path>) -> Result<()> {
    check_output(path, "png", protect)?;
    write_atomically(path, |tmp| {
        image::save_buffer_with_format(tmp, rgb, width, height, image::ColorType::Rgb8, image::ImageFormat::Png)
            .with_context(|| format!("{}: cannot write the image", path.display()))
    })
}

/// Writes bytes atomically, after [`check_output`].
pub fn write_bytes(path: &Path, extension: &str, bytes: &[u8], protect: Option<&Path>) -> Result<()> {
    check_output(path, extension, protect)?;
    write_atomically(path, |tmp| {
        std::fs::write(tmp, bytes).with_context(|| format!("{}: cannot write", path.display()))
    })
}
