//! # svo-core — what both renderers share
//!
//! The CPU renderer (`svo-cpu`) and the GPU renderer (`svo-gpu`) are siblings: each takes a
//! [`svo_scene::Scene`] and a [`svo_scene::Camera`] and returns a [`Frame`], and both speak the
//! vocabulary defined here, which neither owns:
//!
//! - [`Technique`] and [`Mode`]: what a frame is asked to be (a single-hit mode, or path
//!   tracing), with the names the command line and the viewer use.
//! - [`RenderOptions`], [`GiSettings`], [`Denoiser`], [`AtrousParams`]: how, and [`check_size`]
//!   with [`MAX_PIXELS`], the limit every renderer checks.
//! - [`Sky`] and [`SUN_COS`]: the sun and the sky; [`depth_range`] and [`steps_scale`], what the
//!   `depth` and `steps` modes map to colours.
//! - [`antialias`]: which pixels adaptive anti-aliasing traces again, and where their rays go.
//! - [`color`]: sRGB encoding, luminance, the ACES tone curve and the Turbo ramp.
//! - [`contract`]: the constants the WGSL shaders share with Rust, emitted as WGSL.
//! - [`Frame`] and [`FrameStats`]: the 8-bit image that comes back, its linear values, and what
//!   it cost; [`Features`], the first-hit guide buffers of a path-traced image.
//!
//! - [`Backend`], [`Uploaded`], [`Progressive`]: what both renderers implement, so that the
//!   command line and the bench choose one once and drive it the same way.
//! - [`overlay`]: the viewer's on-screen text, laid out once for the GPU and the CPU screen.
//!
//! Data flows one way: scene source (`svo-scene`) → octree (`svo`) → renderer → [`Frame`].

pub mod antialias;
mod backend;
pub mod color;
pub mod contract;
mod frame;
mod light;
mod options;
pub mod overlay;
mod technique;

pub use backend::{
    Backend, BackendError, Look, Presented, Progressive, Rendered, Screen, Shown, Uploaded, draw_as_pixels,
    present_as_pixels,
};
pub use frame::{Frame, FrameStats};
pub use light::{SUN_COS, Sky, depth_range, steps_scale};
pub use options::{
    ABSORPTION_LENGTH, AtrousParams, ConeFilter, DEFAULT_GATHER_BLOCK, Denoiser, Features, GiSettings,
    MAX_GATHER_BLOCK, MAX_PIXELS, RenderError, RenderOptions, SHARE_RADIUS, SKY_DEPTH, SvgfParams, check_size,
};
pub use technique::{Mode, Technique};
