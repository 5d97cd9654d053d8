//! The pinhole camera, with the conventions of `../shared/peers` (so images compare pixel for
//! pixel with that baseline): the ray goes through the pixel's centre, row 0 is the top, the
//! vertical field of view is given in degrees, and all arithmetic is `f32` in the same order.

use glam::{UVec3, Vec3};
// The baseline writes 3.14159265f, which is this f32 exactly.
use std::f32::consts::PI;
use svo::Ray;

/// A pinhole camera in scene voxel units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// Eye position.
    pub eye: Vec3,
    /// Point looked at.
    pub target: Vec3,
    /// Up direction (need not be orthogonal to the view).
    pub up: Vec3,
    /// Vertical field of view, degrees.
    pub fov_deg: f32,
}

/// The default orbit: around the extent's centre `c`, `eye = c + dist * m * (cos p cos y,
/// cos p sin y, sin p)`, `m` the largest extent, up +z.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Orbit {
    /// Yaw, degrees.
    pub yaw_deg: f32,
    /// Pitch, degrees.
    pub pitch_deg: f32,
    /// Distance in multiples of the largest extent.
    pub dist: f32,
}

impl Default for Orbit {
    fn default() -> Self {
        Orbit { yaw_deg: 35.0, pitch_deg: 30.0, dist: 1.6 }
    }
}

/// The camera's frame for one image size: ray directions per pixel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraBasis {
    eye: Vec3,
    forward: Vec3,
    right: Vec3,
    up: Vec3,
    tan_half: f32,
    aspect: f32,
    width: u32,
    height: u32,
}

/// Why a camera cannot be used.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum CameraError {
    /// Eye and target coincide.
    #[error("the camera's eye and target are the same point")]
    EyeIsTarget,
    /// The up vector is parallel to the view direction.
    #[error("the camera's up vector is parallel to its view direction")]
    UpParallel,
    /// The field of view is not in (0, 180).
    #[error("the field of view must be between 0 and 180 degrees (exclusive)")]
    BadFov,
    /// Non-finite numbers.
    #[error("the camera has non-finite coordinates")]
    NotFinite,
    /// The up vector is zero.
    #[error("the camera's up vector is zero")]
    ZeroUp,
    /// Lengths overflow `f32`.
    #[error("the camera's coordinates are too large (the eye-to-target distance or the up vector's length overflows)")]
    TooLarge,
}

impl Camera {
    /// The orbit camera around an extent, with a 45° field of view.
    pub fn orbit(extent: UVec3, orbit: Orbit) -> Self {
        let m = extent.max_element() as f32;
        let target = extent.as_vec3() * 0.5;
        let (yw, pt) = (orbit.yaw_deg * PI / 180.0, orbit.pitch_deg * PI / 180.0);
        let eye = Vec3::new(
            target.x + orbit.dist * m * pt.cos() * yw.cos(),
            target.y + orbit.dist * m * pt.cos() * yw.sin(),
            target.z + orbit.dist * m * pt.sin(),
        );
        Camera { eye, target, up: Vec3::Z, fov_deg: 45.0 }
    }

    /// The orbit distance, in multiples of the largest extent, at which the whole extent (its
    /// eight corners) just fits a `fov_deg` (vertical) view of aspect `aspect` (width over
    /// height) from the orbit's direction, with a 5% margin: the default view, which frames the
    /// whole scene whatever its shape and the image's. A corner `a` from the centre, at
    /// `(x, y, z)` along the camera's right, up and forward axes, is in view from distance `d`
    /// when `|x| <= (z + d) tan_h` and `|y| <= (z + d) tan_v`.
    pub fn fit_distance(extent: UVec3, yaw_deg: f32, pitch_deg: f32, fov_deg: f32, aspect: f32) -> f32 {
        let m = extent.max_element().max(1) as f32;
        let probe = Camera::orbit(extent, Orbit { yaw_deg, pitch_deg, dist: 1.0 });
        let forward = (probe.target - probe.eye).normalize_or_zero();
        let right = forward.cross(Vec3::Z).normalize_or_zero();
        let up = right.cross(forward);
        let tan_v = (fov_deg * 0.5).to_radians().tan() / 1.05;
        let tan_h = tan_v * aspect;
        if !(tan_v > 0.0 && tan_h > 0.0 && tan_h.is_finite()) || right == Vec3::ZERO {
            return Orbit::default().dist;
        }
        let half = extent.as_vec3() * 0.5;
        let mut d = 0.0f32;
        for i in 0..8 {
            let a = Vec3::new(
                if i & 1 == 0 { -half.x } else { half.x },
                if i & 2 == 0 { -half.y } else { half.y },
                if i & 4 == 0 { -half.z } else { half.z },
            );
            let z = a.dot(forward);
            d = d.max(a.dot(right).abs() / tan_h - z).max(a.dot(up).abs() / tan_v - z);
        }
        // Never inside the box.
        d.max(half.length() * 1.05) / m
    }

    /// The frame for a `width x height` image.
    pub fn basis(&self, width: u32, height: u32) -> Result<CameraBasis, CameraError> {
        if ![self.eye, self.target, self.up].iter().all(|v| v.is_finite()) || !self.fov_deg.is_finite() {
            return Err(CameraError::NotFinite);
        }
        let f = self.target - self.eye;
        if f.length() == 0.0 {
            return Err(CameraError::EyeIsTarget);
        }
        let up_length = self.up.length();
        if up_length == 0.0 {
            return Err(CameraError::ZeroUp);
        }
        if !f.length().is_finite() || !up_length.is_finite() {
            return Err(CameraError::TooLarge);
        }
        if !(self.fov_deg > 0.0 && self.fov_deg < 180.0) {
            return Err(CameraError::BadFov);
        }
        let forward = f / f.length();
        let r = forward.cross(self.up);
        if r.length() < 1e-6 * up_length {
            return Err(CameraError::UpParallel);
        }
        let right = r / r.length();
        let up = right.cross(forward);
        Ok(CameraBasis {
            eye: self.eye,
            forward,
            right,
            up,
            tan_half: (self.fov_deg * 0.5 * PI / 180.0).tan(),
            aspect: width as f32 / height as f32,
            width,
            height,
        })
    }
}

impl CameraBasis {
    /// The ray through the centre of pixel `(px, py)`, row 0 at the top; unit direction.
    #[inline]
    pub fn ray(&self, px: u32, py: u32) -> Ray {
        self.ray_at(px as f32 + 0.5, py as f32 + 0.5)
    }

    /// The ray through image position `(x, y)` in pixels (`(0, 0)` the top-left corner).
    #[inline]
    pub fn ray_at(&self, x: f32, y: f32) -> Ray {
        self.ray_through(self.screen_x(x), self.screen_y(y))
    }

    /// The horizontal screen coordinate of image column position `x` (pixels).
    #[inline]
    pub fn screen_x(&self, x: f32) -> f32 {
        (2.0 * x / self.width as f32 - 1.0) * self.tan_half * self.aspect
    }

    /// The vertical screen coordinate of image row position `y` (pixels, 0 at the top).
    #[inline]
    pub fn screen_y(&self, y: f32) -> f32 {
        (1.0 - 2.0 * y / self.height as f32) * self.tan_half
    }

    /// The ray through screen coordinates from [`CameraBasis::screen_x`] and
    /// [`CameraBasis::screen_y`] (a renderer can compute those once per column and row).
    #[inline]
    pub fn ray_through(&self, sx: f32, sy: f32) -> Ray {
        let d = self.forward + self.right * sx + self.up * sy;
        Ray::new(self.eye, d * (1.0 / d.length()))
    }

    /// The rays [`CameraBasis::ray_through`] gives for screen coordinates `(sx, sy)`, each `sx` of
    /// `xs` in turn, appended to `out`: the same rays bit for bit, in a loop the compiler can
    /// vectorise (a renderer's row of pixels): four rays at a time in `Vec4`s, component by
    /// component, with the same operations in the same order (IEEE square roots and divisions
    /// round alike in vector and scalar form). A loop over `Ray`s, or over arrays, stayed scalar:
    /// 6% of a close-up frame.
    pub fn rays_through(&self, xs: &[f32], sy: f32, out: &mut Vec<Ray>) {
        use glam::Vec4;
        let up = self.up * sy;
        let s = |v: Vec3, a: usize| Vec4::splat(v[a]);
        out.reserve(xs.len());
        for chunk in xs.chunks(4) {
            let mut sx = [0f32; 4];
            sx[..chunk.len()].copy_from_slice(chunk);
            let sx = Vec4::from_array(sx);
            let d = |a| s(self.forward, a) + s(self.right, a) * sx + s(up, a);
            let (x, y, z) = (d(0), d(1), d(2));
            let inv = Vec4::ONE / (x * x + y * y + z * z).sqrt();
            let (x, y, z) = ((x * inv).to_array(), (y * inv).to_array(), (z * inv).to_array());
            out.extend((0..chunk.len()).map(|i| Ray::new(self.eye, Vec3::new(x[i], y[i], z[i]))));
        }
    }

    /// Where point `p` appears on the image, in pixels (`(0, 0)` the top-left corner, as
    /// [`CameraBasis::ray_at`] takes them): the inverse of `ray_at`. `None` for a point behind
    /// the eye or on its plane; positions outside the image are returned as they are.
    pub fn project(&self, p: Vec3) -> Option<glam::Vec2> {
        let d = p - self.eye;
        let z = d.dot(self.forward);
        if z.is_nan() || z <= 1e-6 * d.length() {
            return None;
        }
        let (sx, sy) = (d.dot(self.right) / z, d.dot(self.up) / z);
        let x = (sx / (self.tan_half * self.aspect) + 1.0) * 0.5 * self.width as f32;
        let y = (1.0 - sy / self.tan_half) * 0.5 * self.height as f32;
        (x.is_finite() && y.is_finite()).then_some(glam::Vec2::new(x, y))
    }

    /// Image width.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Image height.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The eye.
    pub fn eye(&self) -> Vec3 {
        self.eye
    }

    /// Unit view direction.
    pub fn forward(&self) -> Vec3 {
        self.forward
    }

    /// Unit right vector.
    pub fn right(&self) -> Vec3 {
        self.right
    }

    /// Unit up vector, orthogonal to the view.
    pub fn up(&self) -> Vec3 {
        self.up
    }

    /// Tangent of half the vertical field of view.
    pub fn tan_half(&self) -> f32 {
        self.tan_half
    }

    /// Width over height.
    pub fn aspect(&self) -> f32 {
        self.aspect
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orbit_matches_the_baseline_formula() {
        let c = Camera::orbit(UVec3::new(100, 50, 20), Orbit::default());
        assert_eq!(c.target, Vec3::new(50.0, 25.0, 10.0));
        let (y, p) = (35f32.to_radians(), 30f32.to_radians());
        let want = c.target + 160.0 * Vec3::new(p.cos() * y.cos(), p.cos() * y.sin(), p.sin());
        assert!(c.eye.distance(want) < 1e-3);
    }

    #[test]
    fn centre_pixel_looks_at_the_target_and_row_zero_is_up() {
        let c = Camera { eye: Vec3::new(0.0, -10.0, 0.0), target: Vec3::ZERO, up: Vec3::Z, fov_deg: 90.0 };
        let b = c.basis(101, 51).unwrap();
        let mid = b.ray(50, 25);
        assert!(mid.dir.distance(Vec3::Y) < 1e-6);
        assert!(b.ray(50, 0).dir.z > 0.0, "row 0 looks up");
        assert!(b.ray(0, 25).dir.x < 0.0, "column 0 looks left");
        // The top edge of a 90° view is 45° up.
        let top = b.ray_at(50.5, 0.0);
        assert!((top.dir.z - top.dir.y).abs() < 1e-5);
    }

    #[test]
    fn project_inverts_ray_at() {
        let c =
            Camera { eye: Vec3::new(3.0, -20.0, 7.0), target: Vec3::new(1.0, 2.0, -1.0), up: Vec3::Z, fov_deg: 50.0 };
        let b = c.basis(320, 180).unwrap();
        for (x, y) in [(0.0, 0.0), (160.0, 90.0), (319.5, 12.25), (-40.0, 200.0)] {
            let r = b.ray_at(x, y);
            let p = b.project(r.origin + r.dir * 37.0).unwrap();
            assert!((p.x - x).abs() < 1e-3 && (p.y - y).abs() < 1e-3, "{x},{y} came back as {p}");
        }
        assert_eq!(b.project(c.eye - (c.target - c.eye)), None, "behind the eye");
    }

    #[test]
    fn the_fitted_orbit_shows_the_whole_extent_tightly() {
        for (extent, yaw, pitch, fov, (w, h)) in [
            (UVec3::new(256, 256, 128), 35.0, 30.0, 45.0, (1280, 720)),
            (UVec3::new(40, 10, 90), -70.0, 10.0, 30.0, (300, 900)),
            (UVec3::splat(7), 120.0, 60.0, 90.0, (64, 64)),
        ] {
            let dist = Camera::fit_distance(extent, yaw, pitch, fov, w as f32 / h as f32);
            let mut cam = Camera::orbit(extent, Orbit { yaw_deg: yaw, pitch_deg: pitch, dist });
            cam.fov_deg = fov;
            let b = cam.basis(w, h).unwrap();
            // Every corner projects inside the image; the outermost near its border.
            let mut outermost = 0.0f32;
            for i in 0..8u32 {
                let corner = UVec3::new(i & 1, (i >> 1) & 1, (i >> 2) & 1) * extent;
                let v = corner.as_vec3() - b.eye();
                let z = v.dot(b.forward());
                let sx = v.dot(b.right()) / (z * b.tan_half() * b.aspect());
                let sy = v.dot(b.up()) / (z * b.tan_half());
                outermost = outermost.max(sx.abs()).max(sy.abs());
            }
            assert!(
                outermost <= 1.0 && outermost > 0.9,
                "{extent}: outermost corner at {outermost} of the half-screen"
            );
        }
    }

    #[test]
    fn degenerate_cameras_are_errors() {
        let c = Camera { eye: Vec3::ONE, target: Vec3::ONE, up: Vec3::Z, fov_deg: 45.0 };
        assert_eq!(c.basis(4, 4).unwrap_err(), CameraError::EyeIsTarget);
        let c = Camera { eye: Vec3::ZERO, target: Vec3::Z, up: Vec3::Z, fov_deg: 45.0 };
        assert_eq!(c.basis(4, 4).unwrap_err(), CameraError::UpParallel);
        let c = Camera { eye: Vec3::ZERO, target: Vec3::X, up: Vec3::Z, fov_deg: 180.0 };
        assert_eq!(c.basis(4, 4).unwrap_err(), CameraError::BadFov);
        // `--up 0,0,0` once passed the parallel check as 0 < 0.
        let c = Camera { eye: Vec3::ZERO, target: Vec3::X, up: Vec3::ZERO, fov_deg: 45.0 };
        assert_eq!(c.basis(4, 4).unwrap_err(), CameraError::ZeroUp);
        // `--eye 1e30,1e30,1e30`: the distance overflows; that is not a parallel up vector.
        let c = Camera { eye: Vec3::splat(1e30), target: Vec3::ZERO, up: Vec3::Z, fov_deg: 45.0 };
        assert_eq!(c.basis(4, 4).unwrap_err(), CameraError::TooLarge);
        let c = Camera { eye: Vec3::ZERO, target: Vec3::X, up: Vec3::splat(3e38), fov_deg: 45.0 };
        assert_eq!(c.basis(4, 4).unwrap_err(), CameraError::TooLarge);
        let c = Camera { eye: Vec3::ZERO, target: Vec3::X, up: Vec3::new(0.0, 1e-10, 1e-10), fov_deg: 45.0 };
        assert!(c.basis(4, 4).is_ok(), "a tiny up vector is still a direction");
    }
}
