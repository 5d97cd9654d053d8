//! The reference the octree is checked against: a dense voxel grid and the Amanatides–Woo
//! digital differential analyser, in `f64`. Plain on purpose: no hierarchy, no fixed point.

use crate::format::{decode_voxel, encode_voxel};
use crate::ray::{Ray, Span};
use crate::voxel::Voxel;
use glam::{DVec3, IVec3, UVec3};

/// A dense grid of side `2^depth`, one encoded cell per voxel.
#[derive(Clone, Debug)]
pub struct DenseGrid {
    depth: u32,
    cells: Vec<u32>,
}

/// A hit found by the reference.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RefHit {
    /// Ray parameter of the entry into the voxel (or the span's start when the ray starts inside).
    pub t: f64,
    /// The voxel's coordinates.
    pub coord: UVec3,
    /// The voxel.
    pub voxel: Voxel,
    /// Outward normal of the entered face; zero when the ray starts inside the voxel.
    pub normal: IVec3,
}

impl DenseGrid {
    /// An empty grid. Meant for small depths: it holds `8^depth` cells.
    pub fn new(depth: u32) -> Self {
        DenseGrid { depth, cells: vec![0; 1usize << (3 * depth)] }
    }

    /// Side in voxels.
    pub fn side(&self) -> u32 {
        1 << self.depth
    }

    fn index(&self, x: u32, y: u32, z: u32) -> usize {
        let n = self.side() as usize;
        (z as usize * n + y as usize) * n + x as usize
    }

    /// Sets a voxel (`None` clears it).
    pub fn set(&mut self, x: u32, y: u32, z: u32, v: Option<Voxel>) {
        let i = self.index(x, y, z);
        self.cells[i] = v.map_or(0, encode_voxel);
    }

    /// The voxel at `(x, y, z)`.
    pub fn get(&self, x: u32, y: u32, z: u32) -> Option<Voxel> {
        let c = self.cells[self.index(x, y, z)];
        (c != 0).then(|| decode_voxel(c))
    }

    /// Every voxel with its coordinates.
    pub fn voxels(&self) -> Vec<([u32; 3], Voxel)> {
        let n = self.side();
        let mut out = Vec::new();
        for z in 0..n {
            for y in 0..n {
                for x in 0..n {
                    if let Some(v) = self.get(x, y, z) {
                        out.push(([x, y, z], v));
                    }
                }
            }
        }
        out
    }

    /// The first solid voxel along the ray within `span`, stepping voxel by voxel. A zero or
    /// non-finite direction finds nothing.
    ///
    /// Conventions shared with the octree: a ray on a boundary plane is in the voxel it moves
    /// into; along an axis it does not move on, a coordinate on a boundary belongs to the voxel
    /// above it. Ties between axes go to x, then y, then z.
    pub fn trace(&self, ray: &Ray, span: Span) -> Option<RefHit> {
        let n = f64::from(self.side());
        let o = ray.origin.as_dvec3();
        let d = ray.dir.as_dvec3();
        if d == DVec3::ZERO || !d.is_finite() || !o.is_finite() {
            return None;
        }
        let (mut near, mut far, mut near_axis) = (f64::NEG_INFINITY, f64::INFINITY, None);
        for a in 0..3 {
            if d[a] != 0.0 {
                let (t0, t1) = ((0.0 - o[a]) / d[a], (n - o[a]) / d[a]);
                let (tn, tf) = if t0 < t1 { (t0, t1) } else { (t1, t0) };
                if tn > near {
                    near = tn;
                    near_axis = Some(a);
                }
                far = far.min(tf);
            } else if !(o[a] >= 0.0 && o[a] < n) {
                return None;
            }
        }
        let t_lo = f64::from(span.t_min);
        let t_hi = f64::from(span.t_max);
        let entry_axis = if near >= t_lo { near_axis } else { None };
        let mut t = near.max(t_lo);
        if t.is_nan() || t >= far || t > t_hi {
            return None;
        }
        let p = o + d * t;
        let mut v = [0i64; 3];
        let step = [d.x.signum() as i64, d.y.signum() as i64, d.z.signum() as i64];
        for a in 0..3 {
            let c = if d[a] < 0.0 { p[a].ceil() - 1.0 } else { p[a].floor() };
            v[a] = (c as i64).clamp(0, self.side() as i64 - 1);
        }
        if let Some(a) = entry_axis {
            v[a] = if d[a] > 0.0 { 0 } else { self.side() as i64 - 1 };
        }
        let mut normal = IVec3::ZERO;
        if let Some(a) = entry_axis {
            normal[a] = -step[a] as i32;
        }
        let boundary_t = |a: usize, va: i64| -> f64 {
            if d[a] == 0.0 {
                f64::INFINITY
            } else {
                let b = if d[a] > 0.0 { va + 1 } else { va } as f64;
                (b - o[a]) / d[a]
            }
        };
        let side = self.side() as i64;
        loop {
            let (x, y, z) = (v[0] as u32, v[1] as u32, v[2] as u32);
            if let Some(voxel) = self.get(x, y, z) {
                return Some(RefHit { t, coord: UVec3::new(x, y, z), voxel, normal });
            }
            let tb = [boundary_t(0, v[0]), boundary_t(1, v[1]), boundary_t(2, v[2])];
            let a = if tb[0] <= tb[1] && tb[0] <= tb[2] {
                0
            } else if tb[1] <= tb[2] {
                1
            } else {
                2
            };
            t = tb[a];
            if t > t_hi {
                return None;
            }
            v[a] += step[a];
            if v[a] < 0 || v[a] >= side {
                return None;
            }
            normal = IVec3::ZERO;
            normal[a] = -step[a] as i32;
        }
    }

    /// The hit point of a reference hit.
    pub fn hit_point(ray: &Ray, hit: &RefHit) -> DVec3 {
        ray.origin.as_dvec3() + ray.dir.as_dvec3() * hit.t
    }
}
