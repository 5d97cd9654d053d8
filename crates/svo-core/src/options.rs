//! What a frame is asked for beyond its technique: size and single-hit options, path-tracing
//! settings, the guide buffers and the denoiser, and the limits every renderer checks.

use crate::Mode;
use crate::light::Sky;
use glam::Vec3;
use svo_scene::CameraError;
use thiserror::Error;

/// Largest image, in pixels, that a render accepts (1 GiB of 8-bit RGB would be far past it).
pub const MAX_PIXELS: u64 = 1 << 28;

/// How to render.
#[derive(Clone, Copy, Debug)]
pub struct RenderOptions {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// What each pixel shows.
    pub mode: Mode,
    /// Sun and sky, for the `shaded` mode.
    pub sky: Sky,
    /// Also keep the linear float image ([`Frame::linear`]), for EXR output.
    pub linear: bool,
    /// Trace primary rays with the float-coordinate walk ([`svo::PackedOctree::trace_float`])
    /// instead of the fixed-point one, to compare the two (shadow rays stay fixed point).
    pub float_traversal: bool,
    /// The cone-traced modes: within each block of this many pixels square, a pixel whose hit
    /// lies on the face of an earlier gather of the block, within [`SHARE_RADIUS`] voxels of
    /// it, takes that gather's diffuse light instead of marching its own six cones. 1 gathers
    /// at every pixel. The GPU's blocks lie within its 8x8 workgroups: of sizes that divide 8
    /// (1, 2, 4, 8) they are the CPU's; others are cut at the workgroups' edges.
    pub gather_block: u32,
    /// The cone-traced modes: how a cone's samples read the pre-filtered radiance.
    pub cone_filter: ConeFilter,
    /// The cone-traced modes: how many diffuse cones a gather marches, from 1 to
    /// [`crate::contract::MAX_CONES`]. [`crate::contract::DEFAULT_CONES`] (6) is the classic
    /// layout: one along the normal and five at 60 degrees, 60-degree cones weighted 1/4 and
    /// 3/20. Any other count spreads that many equal cones by a spiral on the disk lifted to
    /// the hemisphere (Malley's method, so cosine-weighted), together covering
    /// [`crate::contract::CONE_COVERAGE`] of it: narrower cones over-occlude less where coarse
    /// cells are partly full (docs/CONE_TRACING.md, session 20), for a longer frame. The
    /// injected bounce keeps the six.
    pub cones: u32,
    /// Adaptive anti-aliasing in the modes that show light ([`crate::antialias`]): pixels at an
    /// edge of the frame's one ray per pixel are traced again with this many rays spread over
    /// the pixel and show their mean. 1 is off; otherwise a square up to
    /// [`crate::antialias::MAX_AA`] ([`crate::antialias::valid`]). Both renderers build it.
    pub aa: u32,
}

/// How a cone's samples read a level of the pre-filtered radiance (docs/CONE_TRACING.md has
/// what each costs and what it gets right).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ConeFilter {
    /// The cell that holds the sample: one read per level. The light steps where neighbouring
    /// cones' samples fall in different coarse cells (blocks of light from a lamp in a room).
    #[default]
    Nearest,
    /// Trilinear between the eight cells around the sample, at both levels: continuous light
    /// for about twice the frame.
    Smooth,
}

impl ConeFilter {
    /// Every filter, in the order `--cone-filter` lists them.
    pub const ALL: [ConeFilter; 2] = [ConeFilter::Nearest, ConeFilter::Smooth];

    /// The name `--cone-filter` takes.
    pub fn name(self) -> &'static str {
        match self {
            ConeFilter::Nearest => "nearest",
            ConeFilter::Smooth => "smooth",
        }
    }

    /// The filter called `name`, if any.
    pub fn from_name(name: &str) -> Option<ConeFilter> {
        Self::ALL.into_iter().find(|f| f.name() == name)
    }
}

/// How far apart, in voxels, two primary hits on one face may be for the diffuse light gathered
/// at one to stand for the other's ([`RenderOptions::gather_block`]). Measured
/// (docs/CONE_TRACING.md): at 2, the five comparison scenes' FLIP against the path-traced
/// references moved by at most 0.002; 1 shared half as often.
pub const SHARE_RADIUS: f32 = 2.0;

/// [`RenderOptions::gather_block`] unless asked otherwise: blocks of 4x4 pixels (measured on
/// terrain:256 at 1280x720: a 2x faster `vct` frame than gathering at every pixel; 6 and 8
/// were no faster).
pub const DEFAULT_GATHER_BLOCK: u32 = 4;

/// The largest [`RenderOptions::gather_block`].
pub const MAX_GATHER_BLOCK: u32 = 8;

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            width: 1280,
            height: 720,
            mode: Mode::Shaded,
            sky: Sky::default(),
            linear: false,
            float_traversal: false,
            gather_block: DEFAULT_GATHER_BLOCK,
            cone_filter: ConeFilter::Nearest,
            cones: crate::contract::DEFAULT_CONES,
            aa: 1,
        }
    }
}

/// Why a render could not start.
#[derive(Debug, Error, PartialEq)]
pub enum RenderError {
    /// Zero or too many pixels.
    #[error(
        "image size {width}x{height} is not renderable: each side must be at least 1 and the image at most {max} pixels"
    )]
    BadSize {
        /// Width asked for.
        width: u32,
        /// Height asked for.
        height: u32,
        /// Largest pixel count.
        max: u64,
    },
    /// The camera is degenerate.
    #[error(transparent)]
    Camera(#[from] CameraError),
    /// [`RenderOptions::aa`] is no ray count anti-aliasing lays out
    /// ([`crate::antialias::valid`]).
    #[error("{aa} rays per pixel cannot be anti-aliased: 1 (off) or a square from 4 to {max}")]
    BadAa {
        /// The count asked for.
        aa: u32,
        /// The largest.
        max: u32,
    },
    /// [`RenderOptions::cones`] out of its range.
    #[error("{cones} diffuse cones: a gather marches from 1 to {max}")]
    BadCones {
        /// The count asked for.
        cones: u32,
        /// The largest.
        max: u32,
    },
    /// The technique needs per-cell data that the shared-subtree form cannot hold (one cell
    /// stands for many places there).
    #[error(
        "{technique} needs the plain octree form, where each cell is one place of the scene; this scene is in the shared-subtree (dag) form: use --form plain"
    )]
    NeedsPlainForm {
        /// What asked.
        technique: &'static str,
    },
    /// The octree's cells, taken on trust from a file, failed the structure check that a pass
    /// over the whole tree needs first.
    #[error("the octree is not valid: {0}")]
    InvalidOctree(#[from] svo::SvoError),
    /// A buffer the frame needs could not be allocated.
    #[error("{what} needs {bytes} bytes, more memory than this machine gave")]
    OutOfMemory {
        /// What the buffer is for.
        what: &'static str,
        /// Its size.
        bytes: u64,
    },
}

impl RenderOptions {
    /// Checks what a single-hit frame asks for: its size ([`check_size`]) and its
    /// anti-aliasing.
    pub fn check(&self) -> Result<(), RenderError> {
        check_size(self.width, self.height)?;
        if !crate::antialias::valid(self.aa) {
            return Err(RenderError::BadAa { aa: self.aa, max: crate::antialias::MAX_AA });
        }
        if !(1..=crate::contract::MAX_CONES).contains(&self.cones) {
            return Err(RenderError::BadCones { cones: self.cones, max: crate::contract::MAX_CONES });
        }
        Ok(())
    }
}

/// Checks an image size.
pub fn check_size(width: u32, height: u32) -> Result<(), RenderError> {
    if width == 0 || height == 0 || u64::from(width) * u64::from(height) > MAX_PIXELS {
        return Err(RenderError::BadSize { width, height, max: MAX_PIXELS });
    }
    Ok(())
}

/// Distance (in voxels) over which glass transmits its colour once: transmittance is
/// `colour ^ (distance / ABSORPTION_LENGTH)`.
pub const ABSORPTION_LENGTH: f32 = 8.0;
/// Path tracer settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GiSettings {
    /// Most scattering events on a path.
    pub max_bounces: u32,
    /// Russian roulette from the third bounce on (off: paths run to `max_bounces`).
    pub russian_roulette: bool,
    /// Seed of every random stream.
    pub seed: u64,
    /// Sun and sky.
    pub sky: Sky,
}

impl Default for GiSettings {
    fn default() -> Self {
        GiSettings { max_bounces: 8, russian_roulette: true, seed: 1, sky: Sky::default() }
    }
}

/// Guide buffers from each pixel's first hit, averaged over its samples: what denoisers use.
#[derive(Clone, Debug, Default)]
pub struct Features {
    /// Linear albedo of the first surface (1 where the ray sees the sky).
    pub albedo: Vec<Vec3>,
    /// Its face normal (zero for the sky).
    pub normal: Vec<Vec3>,
    /// Its distance (a large constant for the sky).
    pub depth: Vec<f32>,
    /// Its face's plane: `n · p` for the face normal `n` and any point `p` of the face, an
    /// integer on voxel faces (0 for the sky). With the normal it names the surface a pixel
    /// sees exactly: what the spatiotemporal filter compares to accept history.
    pub plane: Vec<f32>,
    /// Variance of the pixel's mean luminance (sample variance over the sample count): how
    /// noisy it still is.
    pub variance: Vec<f32>,
    /// Samples per pixel behind these buffers. Below 2 the variance is unknown (one sample has
    /// no spread; `variance` is 0): filters estimate the noise from each pixel's neighbours on
    /// the same surface instead.
    pub samples: u32,
}

/// Depth recorded for sky pixels.
pub const SKY_DEPTH: f32 = 1e6;

/// Edge-stopping widths of the filter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AtrousParams {
    /// Passes (kernel spread 2^pass), at most 5.
    pub passes: u32,
    /// Width of the signal weight, in standard deviations of the pixel's noise.
    pub sigma_color: f32,
    /// Width of the normal weight (on |n_p − n_q|²).
    pub sigma_normal: f32,
    /// Width of the depth weight, relative to the pixel's depth.
    pub sigma_depth: f32,
    /// Width of the albedo weight.
    pub sigma_albedo: f32,
}

impl Default for AtrousParams {
    fn default() -> Self {
        AtrousParams { passes: 5, sigma_color: 4.0, sigma_normal: 0.3, sigma_depth: 0.02, sigma_albedo: 1.0 }
    }
}

/// Settings of the spatiotemporal variance-guided filter (SVGF, Schied et al. 2017).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SvgfParams {
    /// Smallest weight of the newest frame in the running averages of colour and moments while
    /// the camera moves (SVGF's α): history counts as at most `1/α − 1` frames. When the camera
    /// stays, the tracer's own samples add up and the history's share falls as `1/spp`.
    pub alpha: f32,
    /// History (in frames) below which a pixel's variance is estimated from its neighbours.
    pub min_history: f32,
    /// Passes and edge-stopping widths of the variance-guided à-trous filter (the albedo weight
    /// is not used: the filter works on demodulated light).
    pub atrous: AtrousParams,
    /// Taps per side of its kernel: 3 (3x3) or 5 (5x5).
    pub taps: u32,
}

impl Default for SvgfParams {
    fn default() -> Self {
        SvgfParams {
            alpha: 0.2,
            min_history: 4.0,
            atrous: AtrousParams {
                passes: 5,
                sigma_color: 4.0,
                sigma_normal: 0.3,
                sigma_depth: 0.02,
                sigma_albedo: 1.0,
            },
            taps: 3,
        }
    }
}

/// A denoiser choice.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Denoiser {
    /// Leave the image as it is.
    None,
    /// The edge-avoiding à-trous wavelet filter.
    Atrous,
    /// Intel Open Image Denoise (feature `oidn`).
    Oidn,
    /// The spatiotemporal variance-guided filter: over frames along a camera path (the viewer,
    /// `render --orbit-frames`), or on one image its spatial half.
    Svgf,
}

impl Denoiser {
    /// Every denoiser with its command-line name.
    pub const ALL: [(&'static str, Denoiser); 4] =
        [("none", Denoiser::None), ("atrous", Denoiser::Atrous), ("oidn", Denoiser::Oidn), ("svgf", Denoiser::Svgf)];

    /// The denoiser of a name.
    pub fn from_name(name: &str) -> Option<Denoiser> {
        Self::ALL.iter().find(|(n, _)| *n == name).map(|&(_, d)| d)
    }

    /// The denoiser's name.
    pub fn name(self) -> &'static str {
        Self::ALL.iter().find(|(_, d)| *d == self).map(|&(n, _)| n).unwrap_or("?")
    }
}
