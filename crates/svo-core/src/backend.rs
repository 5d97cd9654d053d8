//! The backend trait: what the command line, the bench and the viewer drive, whichever renderer
//! runs. `svo-cpu` (`CpuBackend`) and `svo-gpu` (`GpuRenderer`) implement it.
//!
//! A [`Backend`] takes a scene once ([`Backend::upload`]: the CPU shares it, the GPU copies its
//! cells and materials into buffers); the [`Uploaded`] scene renders single-hit frames and
//! starts [`Progressive`] path tracers, which add samples, restart for a new camera, hand back
//! their radiance and guide buffers, and filter them with the à-trous denoiser where they run.
//! Denoisers that run elsewhere (Open Image Denoise, on the CPU) take the radiance and
//! [`Features`] from any backend.
//!
//! A [`Screen`] is a window's pixels. [`Uploaded::draw`] and [`Progressive::present`] show a
//! frame on one: by default as 8-bit pixels ([`Screen::show`]); a backend whose own kind of
//! screen it is (the GPU renderer and its wgpu surface) draws into it without the pixels
//! leaving the device. Uploaded scenes and path tracers borrow only the backend (`'b`), never
//! each other, so a viewer can hold a scene and its tracer side by side.

use crate::{AtrousParams, Features, Frame, GiSettings, RenderOptions, SvgfParams};
use glam::Vec3;
use std::any::Any;
use std::sync::Arc;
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
    fn upload<'b>(&'b self, scene: Arc<Scene>) -> Result<Box<dyn Uploaded<'b> + 'b>, BackendError>;
}

/// A scene a backend holds (`'b`: the backend's borrow).
pub trait Uploaded<'b> {
    /// One single-hit frame.
    fn render(&self, camera: &Camera, opts: &RenderOptions) -> Result<Rendered, BackendError>;
    /// A path tracer for a `width x height` image, with no samples yet.
    fn path_tracer(
        &self,
        camera: &Camera,
        width: u32,
        height: u32,
        settings: GiSettings,
    ) -> Result<Box<dyn Progressive + 'b>, BackendError>;
    /// Renders a single-hit frame at the screen's size (`opts`' width and height are replaced)
    /// and shows it; with `screenshot`, returns the pixels shown (RGB8).
    fn draw(
        &self,
        camera: &Camera,
        opts: &RenderOptions,
        screen: &mut dyn Screen,
        screenshot: bool,
    ) -> Result<Option<Vec<u8>>, BackendError> {
        draw_as_pixels(self, camera, opts, screen, screenshot)
    }
}

/// [`Uploaded::draw`] through 8-bit pixels: what a backend does with a screen it cannot draw
/// into directly.
pub fn draw_as_pixels<'b, U: Uploaded<'b> + ?Sized>(
    uploaded: &U,
    camera: &Camera,
    opts: &RenderOptions,
    screen: &mut dyn Screen,
    screenshot: bool,
) -> Result<Option<Vec<u8>>, BackendError> {
    let (width, height) = screen.size();
    let frame = uploaded.render(camera, &RenderOptions { width, height, ..*opts })?.frame;
    screen.show(&frame.rgb, screenshot)
}

/// A progressive path-traced image.
pub trait Progressive {
    /// Adds one sample per pixel.
    fn add_sample(&mut self) -> Result<(), BackendError>;
    /// Samples per pixel so far.
    fn spp(&self) -> u32;
    /// The image's width and height.
    fn size(&self) -> (u32, u32);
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
    /// The image through the spatiotemporal filter (SVGF), on this backend. The filter's
    /// history lives with the tracer and outlives [`Progressive::restart`]: a restart at
    /// another camera takes the history of the last filtered frame (reprojected); samples
    /// added at the same camera add up.
    fn svgf(&mut self, params: &SvgfParams) -> Result<Vec<Vec3>, BackendError>;
    /// Shows the image as `look` says (its filter, then its exposure), tone mapped, on a screen
    /// of the image's size; with `screenshot`, the pixels shown (RGB8) come back.
    fn present(&mut self, screen: &mut dyn Screen, look: &Look, screenshot: bool) -> Result<Presented, BackendError> {
        present_as_pixels(self, screen, look, screenshot)
    }
}

/// What [`Progressive::present`] shows of a path tracer's image.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shown {
    /// The mean radiance as it is.
    Plain,
    /// Through the à-trous filter.
    Atrous(AtrousParams),
    /// Through the spatiotemporal filter ([`Progressive::svgf`]).
    Svgf(SvgfParams),
}

impl Shown {
    /// The tracer's image through this filter, run where the tracer runs.
    pub fn image<P: Progressive + ?Sized>(&self, tracer: &mut P) -> Result<Vec<Vec3>, BackendError> {
        match self {
            Shown::Plain => tracer.radiance(),
            Shown::Atrous(params) => tracer.atrous(params),
            Shown::Svgf(params) => tracer.svgf(params),
        }
    }
}

/// How a path tracer's image is shown: a filter and an exposure.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Look {
    /// The filter.
    pub filter: Shown,
    /// Exposure in stops: the radiance is scaled by `2^exposure` before tone mapping.
    pub exposure: f32,
}

/// What showing a frame gave back.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Presented {
    /// The pixels shown (RGB8), when asked for.
    pub screenshot: Option<Vec<u8>>,
    /// The time the filter took, ms (with the image's readback, where it is read back).
    pub filter_ms: f64,
}

/// [`Progressive::present`] through 8-bit pixels, filtered where the tracer runs and tone
/// mapped on the CPU.
pub fn present_as_pixels<P: Progressive + ?Sized>(
    tracer: &mut P,
    screen: &mut dyn Screen,
    look: &Look,
    screenshot: bool,
) -> Result<Presented, BackendError> {
    let (w, h) = tracer.size();
    if screen.size() != (w, h) {
        return Err(format!("a {w}x{h} image for a {}x{} screen", screen.size().0, screen.size().1).into());
    }
    let start = std::time::Instant::now();
    let mut radiance = look.filter.image(tracer)?;
    let filter_ms = start.elapsed().as_secs_f64() * 1e3;
    if look.exposure != 0.0 {
        let scale = look.exposure.exp2();
        radiance.iter_mut().for_each(|l| *l *= scale);
    }
    let screenshot = screen.show(&Frame::from_radiance(w, h, &radiance, false).rgb, screenshot)?;
    Ok(Presented { screenshot, filter_ms })
}

/// A window's pixels that frames are shown on.
pub trait Screen: Any {
    /// The size frames are drawn at.
    fn size(&self) -> (u32, u32);
    /// Follows a window resize (sizes of 0 are ignored).
    fn resize(&mut self, width: u32, height: u32);
    /// Shows an RGB8 frame of the screen's size; with `screenshot`, returns the pixels shown.
    fn show(&mut self, rgb: &[u8], screenshot: bool) -> Result<Option<Vec<u8>>, BackendError>;
    /// The text drawn over every frame shown from now on (none when empty), laid out at
    /// `pixels_per_point` (the window's scale factor). Screenshots are of the frame beneath it.
    fn set_overlay(&mut self, lines: &[String], pixels_per_point: f32);
    /// The screen as `Any`, for a backend to recognise its own kind of screen.
    fn as_any_mut(&mut self) -> &mut dyn Any;
}
