//! The light both renderers use: the sun and the sky, and the depth and steps ranges the
//! single-hit modes map to colours.

use glam::Vec3;

/// Cosine of the sun disc's angular radius (1°) as seen by specular paths.
pub const SUN_COS: f32 = 0.999_847_7;

/// Sun and sky of the `shaded` mode, linear RGB.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sky {
    /// Direction towards the sun (normalised when used).
    pub sun_dir: Vec3,
    /// Sun radiance times its solid angle: the irradiance on a surface facing it.
    pub sun: Vec3,
    /// Sky colour at the zenith: ambient light from above and the background.
    pub zenith: Vec3,
    /// Sky colour at the horizon.
    pub horizon: Vec3,
}

impl Default for Sky {
    fn default() -> Self {
        Sky {
            sun_dir: Vec3::new(0.45, 0.25, 0.85),
            sun: Vec3::new(2.6, 2.4, 2.1),
            zenith: Vec3::new(0.22, 0.38, 0.78),
            horizon: Vec3::new(0.62, 0.72, 0.86),
        }
    }
}

impl Sky {
    /// The unit direction towards the sun (straight up for a zero vector).
    #[inline]
    pub fn sun_direction(&self) -> Vec3 {
        self.sun_dir.normalize_or(Vec3::Z)
    }

    /// The radiance of the sun's disc as specular paths see it: the irradiance over the disc's
    /// solid angle (half-angle `acos(SUN_COS)`).
    #[inline]
    pub fn sun_radiance(&self) -> Vec3 {
        self.sun / (2.0 * std::f32::consts::PI * (1.0 - SUN_COS))
    }

    /// The background seen along a direction.
    #[inline]
    pub fn background(&self, dir: Vec3) -> Vec3 {
        let t = dir.normalize_or_zero().z.clamp(0.0, 1.0).sqrt();
        self.horizon + (self.zenith - self.horizon) * t
    }
}

/// The distances the `depth` mode maps to white and black: the scene's bounding sphere seen
/// from `eye`.
#[inline]
pub fn depth_range(extent: glam::UVec3, eye: Vec3) -> (f32, f32) {
    let centre = extent.as_vec3() * 0.5;
    let radius = centre.length();
    let d = eye.distance(centre);
    ((d - radius).max(0.0), d + radius)
}

/// The step count at the top of the `steps` heat map for an octree of `depth`.
#[inline]
pub fn steps_scale(depth: u32) -> f32 {
    (4 * depth + 16) as f32 * 2.0
}
