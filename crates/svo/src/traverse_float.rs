//! The same traversal with floating-point coordinates, kept to measure the fixed-point design
//! against ([`PackedOctree::trace_float`]).
//!
//! Positions live in `[1, 2)`, where an `f32`'s 23 mantissa bits are exactly a fixed-point
//! fraction (the trick of Laine and Karras' efficient SVOs): the octant bit of level `L` is
//! mantissa bit `22 - L`, cell boundaries are built by setting mantissa bits, and the pop uses the
//! highest differing bit of the raw float bits. Boundaries, `t` and positions are all float
//! arithmetic; no integer conversion happens in the loop.

use crate::format::{MAX_DEPTH, decode_voxel, is_voxel, octant_of};
use crate::packed::PackedOctree;
use crate::ray::{Hit, Ray, Span};
use crate::traverse::{axis_normal, descend, setup};
use glam::UVec3;

/// The largest `f32` below 2.
const BELOW_TWO: f32 = 1.999_999_9;

impl PackedOctree {
    /// The first voxel along the ray, by the float-coordinate walk. Returns the same hits as
    /// [`PackedOctree::trace`] up to float rounding at voxel edges.
    pub fn trace_float(&self, ray: &Ray, span: Span) -> Option<Hit> {
        let depth = self.depth();
        let s = setup(ray, span, depth)?;
        let cells = self.cells();
        let n = (1u64 << depth) as f32;
        let mut origin = [0f32; 3];
        let mut du = [0f32; 3];
        let mut inv = [0f32; 3];
        let scale = (1u64 << (32 - depth)) as f32;
        for a in 0..3 {
            origin[a] = (1.0 + s.start_fx[a] as f32 / scale / n).min(BELOW_TWO);
            du[a] = s.dir[a] / n;
            inv[a] = 1.0 / du[a];
        }
        let t_max = s.t_max - s.t_start;
        let mut stack = [0u32; MAX_DEPTH as usize];
        let mut level = 0u32;
        let mut pos = origin;
        let mut t = 0f32;
        let mut axis = s.entry_axis;
        let mut steps = 0u32;
        loop {
            steps += 1;
            let bits = [pos[0].to_bits(), pos[1].to_bits(), pos[2].to_bits()];
            let cell = descend(cells, depth - 1, &mut stack, &mut level, |l| {
                octant_of(bits[0], bits[1], bits[2], 22 - l) ^ s.mirror
            });
            if is_voxel(cell) {
                let shift = 23 - depth;
                let un = |a: usize| {
                    let m = (bits[a] & 0x7f_ffff) >> shift;
                    if s.mirror >> a & 1 == 1 { (1 << depth) - 1 - m } else { m }
                };
                return Some(Hit {
                    t: (s.t_start + t) / s.t_scale,
                    voxel: decode_voxel(cell),
                    coord: UVec3::new(un(0), un(1), un(2)),
                    normal: axis_normal(axis, s.mirror, -1),
                    steps,
                });
            }
            let mask = 0x7f_ffff >> (level + 1);
            let mut hi = [0f32; 3];
            let mut bound = [0f32; 3];
            let mut tt = [0f32; 3];
            for a in 0..3 {
                hi[a] = f32::from_bits(bits[a] | mask);
                bound[a] = f32::from_bits((bits[a] | mask) + 1);
                tt[a] = (bound[a] - origin[a]) * inv[a];
            }
            let a = if tt[0] <= tt[1] && tt[0] <= tt[2] {
                0
            } else if tt[1] <= tt[2] {
                1
            } else {
                2
            };
            let t_next = tt[a];
            if t_next > t_max || bound[a] >= 2.0 {
                return None;
            }
            let mut next = pos;
            for b in 0..3 {
                next[b] = if b == a { bound[a] } else { (origin[b] + t_next * du[b]).clamp(pos[b], hi[b]) };
            }
            let diff = (pos[0].to_bits() ^ next[0].to_bits())
                | (pos[1].to_bits() ^ next[1].to_bits())
                | (pos[2].to_bits() ^ next[2].to_bits());
            level = level.min(diff.leading_zeros() - 9);
            pos = next;
            t = t_next;
            axis = Some(a);
        }
    }
}
