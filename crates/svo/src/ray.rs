//! Rays and what tracing them returns.

use crate::voxel::Voxel;
use glam::{IVec3, UVec3, Vec3};

/// A ray in the octree's voxel coordinates: the cube spans `[0, 2^depth]` on each axis and voxel
/// `(i, j, k)` fills `[i, i+1] x [j, j+1] x [k, k+1]`. Points on the ray are `origin + t * dir`;
/// `dir` need not be normalised and `t` is measured in units of `dir`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    /// Where the ray starts.
    pub origin: Vec3,
    /// Its direction (any non-zero length).
    pub dir: Vec3,
}

impl Ray {
    /// A ray from `origin` along `dir`.
    pub fn new(origin: Vec3, dir: Vec3) -> Self {
        Ray { origin, dir }
    }

    /// The point at parameter `t`.
    pub fn at(&self, t: f32) -> Vec3 {
        self.origin + self.dir * t
    }
}

/// The part of a ray that a query looks at: `t` in `[t_min, t_max]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Span {
    /// Nearest `t` considered.
    pub t_min: f32,
    /// Farthest `t` considered (may be infinite).
    pub t_max: f32,
}

impl Default for Span {
    fn default() -> Self {
        Span { t_min: 0.0, t_max: f32::INFINITY }
    }
}

impl Span {
    /// `[0, t_max]`.
    pub fn up_to(t_max: f32) -> Self {
        Span { t_min: 0.0, t_max }
    }
}

/// The first voxel a ray hits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Ray parameter where the ray enters the voxel (or `t_min` if it starts inside).
    pub t: f32,
    /// The voxel.
    pub voxel: Voxel,
    /// Its integer coordinates.
    pub coord: UVec3,
    /// Outward normal of the face the ray entered through: one axis, ±1. Zero when the ray
    /// starts inside the voxel and crosses no face.
    pub normal: IVec3,
    /// Traversal steps: cells visited (empty cells skipped plus the hit cell).
    pub steps: u32,
}

impl Hit {
    /// The hit point on the entered face, with the face's coordinate exact (so that a ray
    /// started from it, offset along the normal, cannot start inside the voxel).
    pub fn point(&self, ray: &Ray) -> Vec3 {
        let mut p = ray.at(self.t);
        for a in 0..3 {
            match self.normal[a] {
                1 => p[a] = (self.coord[a] + 1) as f32,
                -1 => p[a] = self.coord[a] as f32,
                _ => p[a] = p[a].clamp(self.coord[a] as f32, (self.coord[a] + 1) as f32),
            }
        }
        p
    }
}

/// Where a ray that starts inside solid voxels leaves them ([`crate::PackedOctree::trace_exit`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Exit {
    /// Ray parameter of the exit.
    pub t: f32,
    /// Outward normal of the solid at the exit face (one axis, ±1), or zero when the ray did not
    /// start inside a solid voxel it stays in.
    pub normal: IVec3,
    /// The voxel the ray enters at the exit, if it is a voxel the ray does not stay in;
    /// `None` when it enters empty space or leaves the cube.
    pub entered: Option<(Voxel, UVec3)>,
    /// Traversal steps.
    pub steps: u32,
}
