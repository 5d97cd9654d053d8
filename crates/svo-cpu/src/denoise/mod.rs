//! Denoisers for path-traced images, guided by the first-hit [`Features`].
//!
//! - [`Denoiser::Atrous`]: built in, the edge-avoiding à-trous wavelet filter of Dammertz et al.
//!   (2010), in `atrous.rs`.
//! - [`Denoiser::Oidn`]: Intel Open Image Denoise, with the cargo feature `oidn` (`oidn.rs`).

mod atrous;
#[cfg(feature = "oidn")]
mod oidn;

use crate::gi::Features;
use glam::Vec3;
use thiserror::Error;

pub use atrous::{AtrousParams, atrous};

/// A denoiser choice.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Denoiser {
    /// Leave the image as it is.
    None,
    /// The edge-avoiding à-trous wavelet filter.
    Atrous,
    /// Intel Open Image Denoise (feature `oidn`).
    Oidn,
}

impl Denoiser {
    /// Every denoiser with its command-line name.
    pub const ALL: [(&'static str, Denoiser); 3] =
        [("none", Denoiser::None), ("atrous", Denoiser::Atrous), ("oidn", Denoiser::Oidn)];

    /// The denoiser of a name.
    pub fn from_name(name: &str) -> Option<Denoiser> {
        Self::ALL.iter().find(|(n, _)| *n == name).map(|&(_, d)| d)
    }
}

/// Why denoising failed.
#[derive(Debug, Error, PartialEq)]
pub enum DenoiseError {
    /// This build has no OIDN.
    #[error(
        "this svoray was built without Open Image Denoise: rebuild with `--features oidn` (see README: \
         the libraries come from the PyPI wheel pyoidn; set OIDN_DIR and LD_LIBRARY_PATH), or use --denoise atrous"
    )]
    OidnMissing,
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
        #[cfg(feature = "oidn")]
        Denoiser::Oidn => oidn::denoise(radiance, features, width, height),
        #[cfg(not(feature = "oidn"))]
        Denoiser::Oidn => Err(DenoiseError::OidnMissing),
    }
}
