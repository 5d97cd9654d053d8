//! Ray traversal of the packed octree in 32-bit fixed-point coordinates.
//!
//! The ray is mirrored so that every direction component is non-negative (mirroring an axis is
//! `!x` in fixed point, which maps cells onto cells exactly), moved to where it enters the
//! cube, and then walked cell by cell:
//!
//! 1. **descend**: from the deepest ancestor grid still on the stack, follow branches to the
//!    largest cell that holds the current position: an empty cell or a voxel;
//! 2. **stop?**: the query decides whether this cell ends the walk (a voxel for a first hit,
//!    the first cell that is not a voxel it stays in for an exit query);
//! 3. **advance**: leave the cell through its exit face: the exit axis's coordinate becomes the
//!    cell's far boundary exactly, the other two follow the ray (clamped into the cell, so the
//!    walk only ever steps into a face neighbour and cannot slip past a voxel). An empty cell's
//!    skip code (`crate::skip`) stretches it first into a larger box that holds no voxel, and
//!    the walk leaves that;
//! 4. **pop**: the highest bit that differs between the old and the new position names the
//!    deepest grid holding both; the walk resumes there instead of at the root.
//!
//! Fixed point: bit `k` of a coordinate is worth `2^-(k+1)` of the cube's side, so at tree level
//! `L` the octant bit is bit `31 - L`. Only the ray parameter `t` and the cross-axis positions
//! are computed in `f32`, always relative to the entry point so that precision does not depend
//! on how far away the ray started. `crates/svo-gpu/shaders/traverse.wgsl` repeats these steps
//! with the same names.

use crate::format::{
    CELLS_PER_GRID, MAX_DEPTH, TYPE_BRANCH, TYPE_FAR, cell_type, decode_voxel, is_voxel, octant_cell, octant_of,
    skip_code, skip_voxels,
};
use crate::packed::{PackedOctree, cell_at, child_of};
use crate::ray::{Exit, Hit, Ray, Span};
use crate::voxel::Voxel;
use glam::{IVec3, UVec3};

/// Per-ray constants in the mirrored frame, where every direction component is `>= 0`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Setup {
    /// Bit `a` set when axis `a` is mirrored.
    pub mirror: u32,
    /// Direction in voxel units per unit of `t'`, all components in `[0, 1]`, the largest 1.
    pub dir: [f32; 3],
    /// `t = t' / t_scale`.
    pub t_scale: f32,
    /// `t'` where the walk starts (entry into the cube, or the span's start).
    pub t_start: f32,
    /// Largest `t'` of the span.
    pub t_max: f32,
    /// The start point in mirrored fixed point.
    pub start_fx: [u32; 3],
    /// The axis whose face the ray entered the cube through, if it started outside.
    pub entry_axis: Option<usize>,
}

/// Clips the ray to the cube `[0, 2^depth]^3` and mirrors it; `None` if it misses the cube
/// within the span or is degenerate (zero, infinite or NaN direction or origin).
///
/// The clipping runs in the ray's own frame, so an origin a hair inside a face stays inside;
/// the start position is then formed in `f64` and mirrored in fixed point: a mirrored axis
/// takes `2^32 - ceil(x)`, so a ray on a boundary plane is in the cell it moves into.
pub(crate) fn setup(ray: &Ray, span: Span, depth: u32) -> Option<Setup> {
    let n = (1u64 << depth) as f32;
    let d = ray.dir.to_array();
    let o = ray.origin.to_array();
    let m = d[0].abs().max(d[1].abs()).max(d[2].abs());
    if !(m > 0.0 && m.is_finite() && o.iter().all(|v| v.is_finite())) {
        return None;
    }
    let dn = d.map(|c| c / m);
    let (t_lo, t_hi) = (span.t_min * m, span.t_max * m);
    let (mut near, mut far, mut near_axis) = (f32::NEG_INFINITY, f32::INFINITY, None);
    for a in 0..3 {
        if dn[a] != 0.0 {
            // One division per axis (the shader does the same).
            let inv = 1.0 / dn[a];
            let (t0, t1) = ((0.0 - o[a]) * inv, (n - o[a]) * inv);
            let (tn, tf) = if dn[a] > 0.0 { (t0, t1) } else { (t1, t0) };
            if tn > near {
                near = tn;
                near_axis = Some(a);
            }
            // Not `f32::min`/`max`, which may return either zero of a tie: these choices are
            // the SIMD setups' selections, exactly.
            if tf < far {
                far = tf;
            }
        } else if !(o[a] >= 0.0 && o[a] < n) {
            return None;
        }
    }
    let entry_axis = if near >= t_lo { near_axis } else { None };
    let t_start = if near > t_lo { near } else { t_lo };
    if t_start.is_nan() || t_start >= far || t_start > t_hi {
        return None;
    }
    let scale = f64::from(1u32 << (31 - depth)) * 2.0;
    let full = (1u64 << 32) as f64;
    let mut mirror = 0;
    let mut start_fx = [0u32; 3];
    for a in 0..3 {
        // Negative positions clamp to 0 either way; for w >= 0, truncation is floor, and ceil
        // is one more unless w is whole (no libm calls on the hot path). `0 <= w <= 2^32`, so
        // the conversions go through `i64`, which x86-64 converts in one instruction (its
        // `u64` conversions are branchy sequences: a third of this function).
        let w = ((f64::from(o[a]) + f64::from(dn[a]) * f64::from(t_start)) * scale).clamp(0.0, full);
        let floor = w as i64 as u64;
        let fx = if dn[a] < 0.0 {
            mirror |= 1 << a;
            let ceil = if (floor as i64 as f64) < w { floor + 1 } else { floor };
            (1u64 << 32).saturating_sub(ceil)
        } else {
            floor
        };
        start_fx[a] = fx.min(u64::from(u32::MAX)) as u32;
        if entry_axis == Some(a) {
            start_fx[a] = 0;
        }
    }
    let dir = dn.map(f32::abs);
    Some(Setup { mirror, dir, t_scale: m, t_start, t_max: t_hi, start_fx, entry_axis })
}

impl Setup {
    /// The direction in fixed-point units per `t'`, and its reciprocal, per axis, in an octree
    /// of `depth`: what the walk steps with (the batch walk's lanes take the very same values).
    #[inline]
    pub(crate) fn fixed_point_dir(&self, depth: u32) -> ([f32; 3], [f32; 3]) {
        let scale = (1u64 << (32 - depth)) as f32;
        let dfx = self.dir.map(|d| d * scale);
        (dfx, dfx.map(|d| 1.0 / d))
    }
}

/// How a walk ended.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Outcome {
    /// The query stopped at `cell`, entered at `t'` through `axis` (none: the start cell).
    Stopped { t: f32, cell: u32, pos: [u32; 3], axis: Option<usize> },
    /// The ray left the cube at `t'` through `axis`.
    LeftCube { t: f32, axis: usize },
    /// The span ended first.
    Beyond,
}

/// Follows branches from `stack[*level]` down to the largest empty or voxel cell holding the
/// position whose octant at each level `octant_at(level)` gives (already un-mirrored). Never
/// below `leaf` (the octree's depth - 1): a branch there, which only cells taken on trust can
/// hold, is read as empty, and reads past the buffer as empty cells, so that no buffer makes
/// it loop, overflow the stack or read outside the cells.
#[inline(always)]
pub(crate) fn descend(
    cells: &[u32],
    leaf: u32,
    stack: &mut [u32; MAX_DEPTH as usize],
    level: &mut u32,
    octant_at: impl Fn(u32) -> u32,
) -> u32 {
    loop {
        let grid = stack[*level as usize];
        let octant = octant_at(*level);
        let cell = cell_at(cells, grid as usize * CELLS_PER_GRID + octant_cell(octant));
        let t = cell_type(cell);
        if t != TYPE_BRANCH && t != TYPE_FAR {
            return cell;
        }
        if *level >= leaf {
            return 0;
        }
        *level += 1;
        stack[*level as usize] = child_of(cells, grid, octant, cell);
    }
}

/// The integer walk. `stop` sees each non-branch cell the ray enters, in order.
pub(crate) fn march(oct: &PackedOctree, s: &Setup, mut stop: impl FnMut(u32) -> bool) -> (Outcome, u32) {
    let cells = oct.cells();
    let leaf = oct.depth() - 1;
    let origin = s.start_fx;
    let (dfx, inv) = s.fixed_point_dir(oct.depth());
    let t_max = s.t_max - s.t_start;
    let mirror = s.mirror;
    let mut stack = [0u32; MAX_DEPTH as usize];
    let mut level = 0u32;
    let mut pos = origin;
    let mut t = 0f32;
    let mut axis = s.entry_axis;
    let mut steps = 0u32;
    let fx_shift = 32 - oct.depth();
    loop {
        steps += 1;
        let cell = descend(cells, leaf, &mut stack, &mut level, |l| octant_of(pos[0], pos[1], pos[2], 31 - l) ^ mirror);
        if stop(cell) {
            return (Outcome::Stopped { t: s.t_start + t, cell, pos, axis }, steps);
        }
        // Leave the cell of side 2^(31 - level) through its exit face.
        // An empty cell's skip code for this direction stretches the cell into a box that
        // holds no voxel (`crate::skip`): the walk leaves the box. The stretch in fixed point
        // drops what passes 32 bits, as the SIMD walks' shifts do; the box's far faces saturate
        // at the cube's.
        let mask = u32::MAX >> (level + 1);
        let stretch = skip_voxels(skip_code(cell, mirror)) << fx_shift;
        let hi = pos.map(|p| (p | mask).saturating_add(stretch));
        // `hi >= origin` always; `+ 1` in float so that the far face (2^32) needs no 64 bits,
        // exactly as the shader computes it.
        let tx = ((hi[0] - origin[0]) as f32 + 1.0) * inv[0];
        let ty = ((hi[1] - origin[1]) as f32 + 1.0) * inv[1];
        let tz = ((hi[2] - origin[2]) as f32 + 1.0) * inv[2];
        let (a, t_next) = if tx <= ty && tx <= tz {
            (0, tx)
        } else if ty <= tz {
            (1, ty)
        } else {
            (2, tz)
        };
        if t_next > t_max {
            return (Outcome::Beyond, steps);
        }
        if hi[a] == u32::MAX {
            return (Outcome::LeftCube { t: s.t_start + t_next, axis: a }, steps);
        }
        let mut next = pos;
        for b in 0..3 {
            next[b] = if b == a {
                hi[a] + 1
            } else {
                origin[b].saturating_add((t_next * dfx[b]) as u32).clamp(pos[b], hi[b])
            };
        }
        let diff = (pos[0] ^ next[0]) | (pos[1] ^ next[1]) | (pos[2] ^ next[2]);
        // The deepest grid holding both positions is at level = leading zeros of the difference.
        level = level.min(diff.leading_zeros());
        pos = next;
        t = t_next;
        axis = Some(a);
    }
}

/// Un-mirrors a fixed-point position into voxel coordinates.
#[inline]
pub(crate) fn voxel_coord(pos: [u32; 3], mirror: u32, depth: u32) -> UVec3 {
    let shift = 32 - depth;
    let un = |a: usize| if mirror >> a & 1 == 1 { !pos[a] } else { pos[a] } >> shift;
    UVec3::new(un(0), un(1), un(2))
}

/// The unit normal on `axis` pointing along (`sign = 1`) or against (`-1`) the ray's travel.
#[inline]
pub(crate) fn axis_normal(axis: Option<usize>, mirror: u32, sign: i32) -> IVec3 {
    let mut n = IVec3::ZERO;
    if let Some(a) = axis {
        n[a] = if mirror >> a & 1 == 1 { -sign } else { sign };
    }
    n
}

impl PackedOctree {
    /// The first voxel along the ray within `span`.
    #[inline]
    pub fn trace(&self, ray: &Ray, span: Span) -> Option<Hit> {
        self.trace_from(&setup(ray, span, self.depth())?)
    }

    /// [`PackedOctree::trace`] of a ray already set up.
    #[inline]
    pub(crate) fn trace_from(&self, s: &Setup) -> Option<Hit> {
        match march(self, s, is_voxel) {
            (Outcome::Stopped { t, cell, pos, axis }, steps) => Some(Hit {
                t: t / s.t_scale,
                voxel: decode_voxel(cell),
                coord: voxel_coord(pos, s.mirror, self.depth()),
                normal: axis_normal(axis, s.mirror, -1),
                steps,
            }),
            _ => None,
        }
    }

    /// Traversal steps a ray takes until it hits or leaves (for heat maps; 0 if it misses the cube).
    pub fn trace_steps(&self, ray: &Ray, span: Span) -> u32 {
        match setup(ray, span, self.depth()) {
            Some(s) => march(self, &s, is_voxel).1,
            None => 0,
        }
    }

    /// Whether any voxel lies along the ray within `span` (shadow rays): stops at the first.
    #[inline]
    pub fn occluded(&self, ray: &Ray, span: Span) -> bool {
        match setup(ray, span, self.depth()) {
            Some(s) => matches!(march(self, &s, is_voxel).0, Outcome::Stopped { .. }),
            None => false,
        }
    }

    /// The inverse query: for a ray that starts inside voxels for which `stay` holds (solid glass,
    /// say), where it leaves them: at the first cell that is empty or a voxel `stay` rejects, or
    /// at the cube's boundary. `None` if it is still inside at the end of `span` or misses the
    /// cube. A ray that does not start in such a voxel exits at once, with a zero normal.
    pub fn trace_exit(&self, ray: &Ray, span: Span, stay: impl Fn(Voxel) -> bool) -> Option<Exit> {
        let s = setup(ray, span, self.depth())?;
        let (outcome, steps) = march(self, &s, |c| !(is_voxel(c) && stay(decode_voxel(c))));
        match outcome {
            Outcome::Stopped { t, cell, pos, axis } => Some(Exit {
                t: t / s.t_scale,
                normal: if steps == 1 { IVec3::ZERO } else { axis_normal(axis, s.mirror, 1) },
                entered: is_voxel(cell).then(|| (decode_voxel(cell), voxel_coord(pos, s.mirror, self.depth()))),
                steps,
            }),
            Outcome::LeftCube { t, axis } => {
                Some(Exit { t: t / s.t_scale, normal: axis_normal(Some(axis), s.mirror, 1), entered: None, steps })
            }
            Outcome::Beyond => None,
        }
    }
}
