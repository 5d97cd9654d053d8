//! A rendered frame: 8-bit sRGB pixels, row 0 at the top, and what it cost.

/// Counters of one frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FrameStats {
    /// Rays traced (primary and shadow).
    pub rays: u64,
    /// Primary rays that hit a voxel.
    pub hits: u64,
    /// Traversal steps of the primary rays.
    pub steps: u64,
    /// Most steps one primary ray took.
    pub max_steps: u32,
}

impl FrameStats {
    /// Adds another tile's counters.
    pub fn add(&mut self, o: &FrameStats) {
        self.rays += o.rays;
        self.hits += o.hits;
        self.steps += o.steps;
        self.max_steps = self.max_steps.max(o.max_steps);
    }
}

/// An RGB8 image.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height * 3` bytes, row-major from the top.
    pub rgb: Vec<u8>,
    /// The linear values behind the pixels, 3 floats each, when asked for: radiance in
    /// `shaded`, distance in `depth`, the normal in `normals`, steps in `steps`.
    pub linear: Option<Vec<f32>>,
    /// What the frame cost.
    pub stats: FrameStats,
}

impl Frame {
    /// A black frame.
    pub fn new(width: u32, height: u32) -> Self {
        let n = width as usize * height as usize * 3;
        Frame { width, height, rgb: vec![0; n], linear: None, stats: FrameStats::default() }
    }

    /// A frame from linear radiance: ACES filmic tone mapping, then sRGB; the radiance is kept
    /// as the linear values when `keep_linear`.
    pub fn from_radiance(width: u32, height: u32, radiance: &[glam::Vec3], keep_linear: bool) -> Self {
        let rgb = radiance.iter().flat_map(|&l| crate::color::linear_to_rgb(crate::color::aces(l))).collect();
        let linear = keep_linear.then(|| radiance.iter().flat_map(|l| l.to_array()).collect());
        Frame { width, height, rgb, linear, stats: FrameStats::default() }
    }

    /// The pixel at `(x, y)`.
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 3] {
        let i = (y as usize * self.width as usize + x as usize) * 3;
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }

    /// Copies a tile of width `w` (rows of `w * 3` values) to `(x0, y0)`; `linear` is empty
    /// unless the frame keeps linear values.
    pub fn blit(&mut self, x0: u32, y0: u32, w: u32, rgb: &[u8], linear: &[f32]) {
        let row = w as usize * 3;
        for (j, src) in rgb.chunks_exact(row).enumerate() {
            let at = ((y0 as usize + j) * self.width as usize + x0 as usize) * 3;
            self.rgb[at..at + row].copy_from_slice(src);
            if let Some(dst) = &mut self.linear {
                dst[at..at + row].copy_from_slice(&linear[j * row..(j + 1) * row]);
            }
        }
    }
}
