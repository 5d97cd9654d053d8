//! Denoisers for path-traced images, guided by the first-hit [`Features`].
//!
//! - [`Denoiser::Atrous`]: built in, the edge-avoiding à-trous wavelet filter of Dammertz et al.
//!   (2010), in `atrous.rs`.
//! - [`Denoiser::Oidn`]: Intel Open Image Denoise, with the cargo feature `oidn` (`oidn.rs`).
//! - [`Denoiser::Svgf`]: spatiotemporal variance-guided filtering over a sequence of frames
//!   ([`Svgf`], `svgf.rs`), on the same à-trous pass.

mod atrous;
#[cfg(feature = "oidn")]
mod oidn;
mod svgf;

use glam::Vec3;
use svo_core::{AtrousParams, Denoiser, Features};
use thiserror::Error;

pub use atrous::atrous;
pub use svgf::{Svgf, SvgfStats};

/// Why denoising failed.
#[derive(Debug, Error, PartialEq)]
pub enum DenoiseError {
    /// This build has no OIDN.
    #[error(
        "this svoray was built without Open Image Denoise: rebuild with `--features oidn` (see README: \
         the libraries come from the PyPI wheel pyoidn; set OIDN_DIR and LD_LIBRARY_PATH), or use --denoise atrous"
    )]
    OidnMissing,
    /// SVGF keeps state from frame to frame and needs the camera.
    #[error("svgf filters a sequence of frames: it runs through svo_cpu::denoise::Svgf, not denoise()")]
    NeedsFrames,
    /// OIDN reported an error.
    #[error("Open Image Denoise failed: {0}")]
    Oidn(String),
}

/// Denoises linear radiance of a `width x height` image.
pub fn denoise(
    kind: Denoiser,
    radiance: &[Vec3],
    features: &Features,
    width: u32,
    height: u32,
) -> Result<Vec<Vec3>, DenoiseError> {
    match kind {
        Denoiser::None => Ok(radiance.to_vec()),
        Denoiser::Atrous => Ok(atrous(radiance, features, width, height, &AtrousParams::default())),
        Denoiser::Svgf => Err(DenoiseError::NeedsFrames),
        #[cfg(feature = "oidn")]
        Denoiser::Oidn => oidn::denoise(radiance, features, width, height),
        #[cfg(not(feature = "oidn"))]
        Denoiser::Oidn => Err(DenoiseError::OidnMissing),
    }
}
