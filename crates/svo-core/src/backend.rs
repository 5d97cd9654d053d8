//! The backend trait: what the command line, the bench and the viewer drive, whichever renderer
//! runs. `svo-cpu` (`CpuBackend`) and `svo-gpu` (`GpuRenderer`) implement it.
//!
//! A [`Backend`] takes a scene once ([`Backend::upload`]: the CPU borrows it, the GPU copies its
//! cells and materials into buffers); the [`Uploaded`] scene renders single-hit frames and
//! starts [`Progressive`] path tracers, which add samples, restart for a new camera, hand back
//! their radiance and guide buffers, and filter them with the à-trous denoiser where they run.
//! Denoisers that run elsewhere (Open Image Denoise, on the CPU) take the radiance and
//! [`Features`] from any backend.

use crate::{AtrousParams, Features, Frame, GiSettings, RenderOptions};
use glam::Vec3;
use svo_scene::{Camera, Scene};

/// Any backend's error, with its own message.
pub type BackendError = Box<dyn std::error::Error + Send + Sync>;

/// A single-hit frame and what it cost.
#[derive(Clone, Debug)]
pub struct Rendered {
    /// The image.
    pub frame: Frame,
    /// The render pass alone, in ms, where the backend measures it (GPU timestamp queries).
    pub pass_ms: Option<f64>,
    /// Where the rest of the time went, for people (`upload 1.2 ms, ...`); may be empty.
    pub detail: String,
}

/// A renderer that frames can be asked of.
pub trait Backend {
    /// Where frames run, for messages: `CPU (2 threads)`, an adapter's name.
    fn label(&self) -> String;
    /// Whether this backend is the CPU renderer.
    fn is_cpu(&self) -> bool;
    /// Takes a scene for rendering.
    fn upload<'a>(&'a self, scene: &'a Scene) -> Result<Box<dyn Uploaded + 'a>, BackendError>;
}

/// A scene a backend holds.
pub trait Uploaded {
    /// One single-hit frame.
    fn render(&self, camera: &Camera, opts: &RenderOptions) -> Result<Rendered, BackendError>;
    /// A path tracer for a `width x height` image, with no samples yet.
    fn path_tracer<'s>(
        &'s self,
        camera: &Camera,
        width: u32,
        height: u32,
        settings: GiSettings,
    ) -> Result<Box<dyn Progressive + 's>, BackendError>;
}

/// A progressive path-traced image.
pub trait Progressive {
    /// Adds one sample per pixel.
    fn add_sample(&mut self) -> Result<(), BackendError>;
    /// Samples per pixel so far.
    fn spp(&self) -> u32;
    /// Rays traced so far, where the backend counts them (the CPU does, the GPU does not).
    fn rays(&self) -> Option<u64>;
    /// Starts again from no samples, for a new camera and seed.
    fn restart(&mut self, camera: &Camera, seed: u64) -> Result<(), BackendError>;
    /// The mean radiance per pixel, linear.
    fn radiance(&self) -> Result<Vec<Vec3>, BackendError>;
    /// The first-hit guide buffers.
    fn features(&self) -> Result<Features, BackendError>;
    /// The mean radiance filtered by the à-trous denoiser, on this backend.
    fn atrous(&self, params: &AtrousParams) -> Result<Vec<Vec3>, BackendError>;
}
