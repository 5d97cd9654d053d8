//! # svo-light — light in the octree, for cone tracing
//!
//! Voxel cone tracing (`vct`, `vct-indirect`) is the design's approximate global illumination,
//! built on the octree's levels as Crassin et al.'s mipmapped bricks are. This crate owns what
//! both renderers read: the injected and pre-filtered [`Radiance`] of a scene, and the cone
//! march over it ([`Radiance::cone`], [`indirect`]); `svo-cpu` shades pixels with it and
//! `svo-gpu` uploads its entries ([`Radiance::gpu_entries`]) for the same march in WGSL.
//!
//! **Light injection** ([`Radiance::inject`]): every voxel gets the radiance it sends out under
//! the current sun: for each of its exposed faces (no voxel beside it, and not on the cube's
//! boundary, which faces out of the cube where no cone goes) the Lambertian reflection of the
//! sun, `albedo * sun * max(0, n.l) / pi`, where a shadow ray from the face's centre reaches the
//! sky; the voxel's value is the mean over its exposed faces (isotropic), plus its emission
//! (`albedo * emission`). Glass and metal voxels inject as diffuse ones.
//!
//! **Upward filtering**: the values live beside the packed cells, one entry of six floats per
//! cell (24 bytes on the CPU, `Radiance::bytes`: half floats' conversion made the CPU's frames
//! 1.5x slower; 12 on the GPU, which stores them as halves, [`Radiance::gpu_entries`]; every
//! value is rounded to half precision after the last pass, so both read the same numbers):
//! radiance (RGB) and the opacity to rays along x, y and z. An octant cell holds its voxel's
//! radiance, opaque every way, nothing when empty, or for a branch the filtered entry of its child grid. A grid's entry is the opacity-weighted
//! mean radiance of its eight octants and, per axis, the mean over the four columns of two
//! octants along that axis of the pair's combined opacity `1 - (1 - a)(1 - b)`: a wall one voxel
//! thick stays opaque, at every level, to cones that cross it (isotropic opacity, the mean of
//! the eight, let the sky leak through thin walls; docs/CONE_TRACING.md has the numbers).
//! Voxels with no exposed face are opaque but lend no colour. A coarse cell stands for
//! everything below it. A second injection pass (`INJECTED_BOUNCES`) adds to each exposed
//! voxel what its faces gather through their own six diffuse cones from the first.
//!
//! **Cones** ([`Radiance::cone`]): marched front to back from just off the surface, each step
//! half the cone's diameter there; the sample is the entry of the cell containing the point at
//! the level whose cell size matches the diameter, blended between the two nearest levels
//! (colours weighted by their opacity); its opacity is corrected for the step length
//! (`1 - (1 - a)^(step / size)`) and composited front to back until the cone is opaque or
//! leaves the cube, where the rest sees the sky. A cone leaving a surface
//! ([`Radiance::cone_from_face`]) never samples a cell that holds the voxels behind the face it
//! leaves: the level is capped where a cell would reach back to that layer, and the step
//! shrinks to half the capped cell (otherwise a coarse cell holding the surface itself hides the
//! sky: on an open plane the six diffuse cones saw 9-30% of it). How a sample reads a level is the
//! frame's [`ConeFilter`]: the cell holding it (`Nearest`, one read for both levels), or
//! (`Smooth`) trilinear between the eight cells around it and the same weights over their
//! parents, leaving out cells outside the cube and cells holding the face's layer: light
//! without steps at cell boundaries, for about twice the frame. Injection's own gathers read
//! the nearest cell.
//!
//! **A pixel** (`svo_cpu::cone::shade`, and `cone.wgsl` on the GPU): the primary hit's emission, the sun exact (a shadow ray, as the path
//! tracer's next-event estimation), and the indirect light of six 60-degree cones over the
//! hemisphere (one along the normal, five at 60 degrees; weights 1/4 and 3/20, cosine-weighted),
//! or as many narrower cones as the frame asks for ([`indirect`], [`spiral_cone`]);
//! metal blends in a specular cone along the mirror direction whose half-angle's tangent is its
//! roughness (at least 0.05), in proportion to its metalness; glass reflects a cone and refracts
//! a ray traced exactly to what lies behind. `vct-indirect` shows the indirect term alone. The CPU shares the diffuse cones'
//! light between the pixels of a small block whose hits lie on one face close together
//! (`svo_core::RenderOptions::gather_block`); the GPU shares them in the same blocks within
//! each workgroup.

use glam::Vec3;
use rayon::prelude::*;
use std::f32::consts::PI;
use svo::format::{CELLS_PER_GRID, Cell, decode, octant_cell, octant_of};
use svo::{GridCursor, PackedOctree, Ray, Span};
use svo_core::color::rgb_to_linear;
use svo_core::contract::RAY_EPS;
use svo_core::{ConeFilter, RenderError, Sky};
use svo_scene::Scene;

use svo_core::contract::{
    CONE_COVERAGE, CONE_DIFFUSE_TAN as DIFFUSE_TAN, CONE_GOLDEN_ANGLE, CONE_OPAQUE as OPAQUE, CONE_START as START,
    CONE_STEP as STEP, CONE_W_NORMAL as W_NORMAL, DEFAULT_CONES,
};

/// Weight of each of the five side cones.
const W_SIDE: f32 = (1.0 - W_NORMAL) / 5.0;

/// 32-bit words per entry on the GPU ([`Radiance::gpu_entries`]): six halves.
pub const RADIANCE_WORDS: usize = 3;

/// The smallest normal half float, 2^-14 (about 6e-5: far under one level of an 8-bit image).
const HALF_MIN_NORMAL: f32 = 6.103_515_6e-5;
/// The largest finite half float.
const HALF_MAX: f32 = 65504.0;

/// `x` rounded to the nearest half float (ties to even), as an `f32`, for a radiance or an
/// opacity: at most the largest finite half (so no infinity; NaN becomes 0), and 0 below the
/// smallest normal one, so no GPU meets a subnormal half it might flush. Integer steps on the
/// bits: the entries of a whole octree are rounded at every injection.
fn round_half(x: f32) -> f32 {
    if x.is_nan() || x.abs() < HALF_MIN_NORMAL {
        return 0.0;
    }
    let b = x.clamp(-HALF_MAX, HALF_MAX).to_bits();
    // Keep 10 of the 23 mantissa bits, to nearest, ties to even; a carry moves the exponent.
    f32::from_bits((b + 0x0fff + ((b >> 13) & 1)) & !0x1fff)
}

/// The bits of the half float `x` rounds to ([`round_half`]).
fn to_half(x: f32) -> u16 {
    let r = round_half(x);
    if r == 0.0 {
        return 0;
    }
    let b = r.to_bits();
    // A normal half: the f32's exponent rebiased (127 to 15; within 1..=30 here), its top 10
    // mantissa bits (the rest are 0).
    let exponent = ((b >> 23) & 0xff) - 127 + 15;
    (((b >> 16) & 0x8000) | (exponent << 10) | ((b >> 13) & 0x3ff)) as u16
}

/// Two values as halves in one word, `a` in the low 16 bits.
fn half_pair(a: f32, b: f32) -> u32 {
    u32::from(to_half(a)) | (u32::from(to_half(b)) << 16)
}

/// What a cell holds for cones: the mean radiance of what fills it, and its opacity to rays
/// along each axis.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Entry {
    /// Mean outgoing radiance of the voxels below, weighted by their opacity.
    color: Vec3,
    /// Opacity to a ray crossing the cell along x, y and z.
    opacity: Vec3,
}

impl Entry {
    const ZERO: Entry = Entry { color: Vec3::ZERO, opacity: Vec3::ZERO };

    /// Rounds every value to the half float the GPU stores ([`round_half`]).
    fn round_to_half(&mut self) {
        self.color = self.color.to_array().map(round_half).into();
        self.opacity = self.opacity.to_array().map(round_half).into();
    }

    fn solid(color: Vec3) -> Entry {
        Entry { color, opacity: Vec3::ONE }
    }

    /// Opacity to a ray along unit `dir`: the axes' opacities weighted by `dir`'s squared
    /// components.
    fn opacity_along(&self, dir: Vec3) -> f32 {
        self.opacity.dot(dir * dir)
    }
}

/// A cone's sample between two levels, `f` of the way from `fine` to `coarse`, seen along
/// `dir`: its radiance and opacity. The colours blend weighted by their opacity (premultiplied),
/// so an empty fine cell dims nothing: the sample has the coarse cell's colour at `f` of its
/// opacity.
fn blend(fine: &Entry, coarse: &Entry, f: f32, dir: Vec3) -> (Vec3, f32) {
    mix_levels((fine.color, fine.opacity_along(dir)), (coarse.color, coarse.opacity_along(dir)), f)
}

/// [`blend`] of two samples given as (radiance, opacity along the cone).
fn mix_levels(fine: (Vec3, f32), coarse: (Vec3, f32), f: f32) -> (Vec3, f32) {
    let (wf, wc) = (fine.1 * (1.0 - f), coarse.1 * f);
    let opacity = wf + wc;
    if opacity > 0.0 { ((fine.0 * wf + coarse.0 * wc) / opacity, opacity) } else { (Vec3::ZERO, 0.0) }
}

/// The face a cone leaves: the axis of its normal and the coordinate along it of the voxels
/// behind the face. A cone never samples a cell that holds this layer: such a cell would hold
/// the surface the cone starts from, which cannot block it.
#[derive(Clone, Copy, Debug)]
struct Leaving {
    axis: usize,
    layer: u32,
}

impl Leaving {
    /// The face through point `p` with axis-aligned unit normal `n`.
    fn face(p: Vec3, n: Vec3) -> Leaving {
        let axis = n.abs().max_position();
        // The middle of the voxel behind the face, along the axis.
        let layer = (p[axis] - 0.5 * n[axis]).floor().max(0.0) as u32;
        Leaving { axis, layer }
    }

    /// The largest level `j` whose cell of size `2^j` around `p` does not reach the layer: the
    /// highest bit in which `p`'s coordinate and the layer's differ.
    fn level_cap(self, p: Vec3) -> u32 {
        let x = (p[self.axis] as u32) ^ self.layer;
        x.checked_ilog2().unwrap_or(0)
    }
}

/// `n` copies of `value`, or an error instead of an abort when the memory is not there.
fn filled<T: Clone>(n: usize, value: T, what: &'static str) -> Result<Vec<T>, RenderError> {
    let mut v = Vec::new();
    v.try_reserve_exact(n)
        .map_err(|_| RenderError::OutOfMemory { what, bytes: n.saturating_mul(std::mem::size_of::<T>()) as u64 })?;
    v.resize(n, value);
    Ok(v)
}

/// Pre-filtered radiance and opacity of every cell of a packed octree, for one sun.
pub struct Radiance {
    /// Per packed cell (same index): radiance and directional opacity.
    cells: Vec<Entry>,
    /// The filtered entry of the root grid (the whole cube).
    root: Entry,
    /// The sky it was injected under.
    sky: Sky,
    /// How long injection and filtering took, in ms.
    pub inject_ms: f64,
}

/// A voxel with at least one exposed face, as injection sees it.
struct Lit {
    /// Its cell.
    index: u32,
    /// Its minimum corner.
    at: Vec3,
    albedo: Vec3,
    /// Emission plus the sun over its exposed faces (their mean).
    direct: Vec3,
    /// The normals of its exposed faces.
    faces: Vec<Vec3>,
}

/// Light bounces carried by the injected radiance by default: the direct light, then once more
/// what the voxels receive from each other and the sky through their own cones.
pub const INJECTED_BOUNCES: u32 = 2;

impl Radiance {
    /// Injects the light of `sky`'s sun and of emissive voxels into `scene`'s voxels, then
    /// filters it upward (see the module doc); `bounces` above 1 cone-trace each exposed face's
    /// indirect light from the previous pass and inject again.
    pub fn inject(scene: &Scene, sky: &Sky, bounces: u32) -> Result<Radiance, RenderError> {
        let start = std::time::Instant::now();
        let octree = &scene.octree;
        if octree.is_shared() {
            return Err(RenderError::NeedsPlainForm { technique: "cone tracing (injected radiance per voxel cell)" });
        }
        // A walk over the whole tree: cells taken on trust (a file opened without reading it)
        // are checked first, before their voxel count sizes anything.
        octree.check()?;
        // Every voxel with its cell index and coordinates.
        let mut voxels: Vec<(u32, [u32; 3], svo::Voxel)> = Vec::new();
        let count = octree.voxel_count() as usize;
        voxels.try_reserve_exact(count).map_err(|_| RenderError::OutOfMemory {
            what: "the cone tracer's voxel list",
            bytes: count.saturating_mul(std::mem::size_of::<(u32, [u32; 3], svo::Voxel)>()) as u64,
        })?;
        octree.for_each_voxel(|index, at, v| voxels.push((index as u32, at, v)));
        let sun_dir = sky.sun_direction();
        let lit: Vec<Lit> = voxels
            .par_iter()
            .map_init(GridCursor::default, |cursor, &(index, at, v)| {
                lit_voxel(scene, cursor, index, at, v, sun_dir, sky)
            })
            .flatten()
            .collect();
        let mut pass = Self::filtered(octree, &lit, |_| Vec3::ZERO, sky)?;
        for _ in 1..bounces {
            let bounced: Vec<Vec3> = lit
                .par_iter()
                .map(|l| {
                    let gathered: Vec3 = l
                        .faces
                        .iter()
                        .map(|&n| indirect(&pass, octree, l.at + 0.5 + n * 0.5, n, ConeFilter::Nearest, DEFAULT_CONES))
                        .sum::<Vec3>()
                        / l.faces.len() as f32;
                    l.albedo * gathered
                })
                .collect();
            pass = Self::filtered(octree, &lit, |i| bounced[i], sky)?;
        }
        // The GPU reads halves: the CPU reads the same values.
        pass.cells.par_iter_mut().for_each(Entry::round_to_half);
        pass.root.round_to_half();
        pass.inject_ms = start.elapsed().as_secs_f64() * 1e3;
        Ok(pass)
    }

    /// The radiance with each exposed voxel's direct light plus `extra(i)` (for `lit[i]`) in
    /// its cell, filtered upward; voxels without an exposed face are opaque but lend no colour.
    fn filtered(
        octree: &PackedOctree,
        lit: &[Lit],
        extra: impl Fn(usize) -> Vec3,
        sky: &Sky,
    ) -> Result<Radiance, RenderError> {
        let n = octree.cells().len();
        let mut entries = filled(n, Entry::ZERO, "the cone tracer's radiance")?;
        let mut weights = filled(n, 0.0f32, "the cone tracer's filter weights")?;
        for (i, l) in lit.iter().enumerate() {
            entries[l.index as usize] = Entry::solid(l.direct + extra(i));
            weights[l.index as usize] = 1.0;
        }
        let root = filter(octree, 0, &mut entries, &mut weights).0;
        Ok(Radiance { cells: entries, root, sky: *sky, inject_ms: 0.0 })
    }

    /// The sky it was injected under.
    pub fn sky(&self) -> &Sky {
        &self.sky
    }

    /// The entries as the GPU reads them ([`RADIANCE_WORDS`] words per packed cell, then the
    /// root's entry): the six values as halves, two to a word, the first in the low 16 bits
    /// (WGSL's `unpack2x16float`): (red, green), (blue, opacity along x), (opacity along y, z).
    /// They hold exactly the values the CPU reads: those were rounded to half precision.
    /// Memory it cannot get is an error, not an abort.
    pub fn gpu_entries(&self) -> Result<Vec<u32>, RenderError> {
        let mut out = filled((self.cells.len() + 1) * RADIANCE_WORDS, 0u32, "the cone tracer's radiance as halves")?;
        for (w, e) in out.chunks_exact_mut(RADIANCE_WORDS).zip(self.cells.iter().chain(std::iter::once(&self.root))) {
            let (c, o) = (e.color, e.opacity);
            w.copy_from_slice(&[half_pair(c.x, c.y), half_pair(c.z, o.x), half_pair(o.y, o.z)]);
        }
        Ok(out)
    }

    /// Bytes it takes beside the packed cells.
    pub fn bytes(&self) -> usize {
        std::mem::size_of_val(self.cells.as_slice())
    }

    /// The entry (premultiplied radiance, opacity) of the cell of size `2^j` voxels holding
    /// `p` (inside the cube), or of the coarser empty cell that holds it.
    fn lookup(&self, octree: &PackedOctree, p: Vec3, j: u32) -> Entry {
        let depth = octree.depth();
        if j >= depth {
            return self.root;
        }
        let [x, y, z] = p.to_array().map(|c| c as u32);
        // The cell of size 2^j is an octant of the grid at level depth-1-j.
        match octree.grid_at(x, y, z, depth - 1 - j) {
            Some(grid) => self.cells[grid as usize * CELLS_PER_GRID + octant_cell(octant_of(x, y, z, j))],
            None => Entry::ZERO,
        }
    }

    /// [`Radiance::lookup`] at sizes `2^j` and `2^(j+1)` together, in one descent, resumed from
    /// the last one in `cursor`.
    fn lookup_pair(&self, octree: &PackedOctree, cursor: &mut GridCursor, p: Vec3, j: u32) -> (Entry, Entry) {
        let depth = octree.depth();
        if j + 1 >= depth {
            return (self.lookup(octree, p, j), self.root);
        }
        let cells = octree.cells();
        let [x, y, z] = p.to_array().map(|c| c as u32);
        // Down to the grid whose octants are of size 2^(j+1), then one more step.
        let Some(grid) = octree.grid_at_from(cursor, x, y, z, depth - 2 - j) else {
            return (Entry::ZERO, Entry::ZERO);
        };
        let o = octant_of(x, y, z, j + 1);
        let index = grid as usize * CELLS_PER_GRID + octant_cell(o);
        let coarse = self.cells[index];
        let c = cells[index];
        let fine = match decode(c) {
            Cell::Branch { .. } | Cell::Far { .. } => {
                let child = octree.child_grid(grid, o, c);
                self.cells[child as usize * CELLS_PER_GRID + octant_cell(octant_of(x, y, z, j))]
            }
            _ => Entry::ZERO,
        };
        (fine, coarse)
    }

    /// [`ConeFilter::Smooth`]'s sample at `p` between sizes `2^j` and `2^(j+1)`, `f` of the way
    /// (radiance and opacity along `dir`): at the fine level trilinear between the eight cells
    /// whose centres surround `p`, at the coarse level the same weights over those cells'
    /// parents (continuous in `p`, one descent per distinct parent). Cells outside the cube do
    /// not count (a wall on its face stays opaque), nor, for a cone leaving a face, cells that
    /// hold the face's layer.
    #[allow(clippy::too_many_arguments)]
    fn smooth_sample(
        &self,
        octree: &PackedOctree,
        cursor: &mut GridCursor,
        p: Vec3,
        j: u32,
        f: f32,
        dir: Vec3,
        leaving: Option<Leaving>,
    ) -> (Vec3, f32) {
        let depth = octree.depth();
        if j >= depth {
            return blend(&self.root, &self.root, f, dir);
        }
        let per_side = (octree.side() >> j) as i64;
        let q = p / (1u32 << j) as f32 - 0.5;
        let base = q.floor();
        let frac = q - base;
        let base = [base.x as i64, base.y as i64, base.z as i64];
        let squared = dir * dir;
        // Per level: premultiplied radiance, opacity and weight summed over the cells that count.
        let mut sums = [(Vec3::ZERO, 0.0f32, 0.0f32); 2];
        // The parents' grids found so far: the fine cells' grid, holding them as octants.
        let mut parents: [([i64; 3], Option<u32>); 8] = [([0; 3], None); 8];
        let mut found = 0;
        for corner in 0..8 {
            let bit = |a: usize| (corner >> a) & 1;
            let cell: [i64; 3] = std::array::from_fn(|a| base[a] + bit(a) as i64);
            if cell.iter().any(|&c| c < 0 || c >= per_side) {
                continue;
            }
            let w: f32 = (0..3).map(|a| if bit(a) == 1 { frac[a] } else { 1.0 - frac[a] }).product();
            // Whether the fine cell and its parent keep clear of the face's layer.
            let clear = match leaving {
                Some(l) => {
                    let c = cell[l.axis] as u32;
                    [c != l.layer >> j, c >> 1 != l.layer >> (j + 1)]
                }
                None => [true; 2],
            };
            if w == 0.0 || clear == [false; 2] {
                continue;
            }
            let parent = cell.map(|c| c >> 1);
            let grid = match parents[..found].iter().find(|e| e.0 == parent) {
                Some(e) => e.1,
                None => {
                    let [x, y, z] = cell.map(|c| (c as u32) << j);
                    let g = octree.grid_at_from(cursor, x, y, z, depth - 1 - j);
                    parents[found] = (parent, g);
                    found += 1;
                    g
                }
            };
            for (level, sum) in sums.iter_mut().enumerate() {
                if !clear[level] {
                    continue;
                }
                sum.2 += w;
                let Some(grid) = grid else { continue };
                let e = match level {
                    0 => {
                        let octant = (cell[0] & 1) | (cell[1] & 1) << 1 | (cell[2] & 1) << 2;
                        &self.cells[grid as usize * CELLS_PER_GRID + octant_cell(octant as u32)]
                    }
                    // The parent's entry is its child grid's filter, in the grid's mip cell.
                    _ if j + 1 >= depth => &self.root,
                    _ => &self.cells[grid as usize * CELLS_PER_GRID],
                };
                let a = e.opacity.dot(squared) * w;
                sum.0 += e.color * a;
                sum.1 += a;
            }
        }
        let [fine, coarse] = sums.map(|(c, a, w)| if a > 0.0 { (c / a, a / w) } else { (Vec3::ZERO, 0.0) });
        mix_levels(fine, coarse, f)
    }

    /// The radiance a cone gathers from `origin` along unit `dir`, whose radius grows by
    /// `tan_half` per unit of distance: composited front to back from [`START`] voxels out, the
    /// sky's background behind whatever it leaves transparent.
    pub fn cone(&self, octree: &PackedOctree, origin: Vec3, dir: Vec3, tan_half: f32) -> Vec3 {
        self.march(octree, origin, dir, tan_half, None, ConeFilter::Nearest)
    }

    /// [`Radiance::cone`] leaving a surface: from half a voxel off the face at `p` with
    /// axis-aligned unit normal `n`. Its samples never take a cell that holds the voxels behind
    /// the face (a coarse cell holding the surface would hide the sky from a cone that leaves it:
    /// on an open plane the six diffuse cones saw 9-30% of the sky); where that caps the level
    /// below the diameter's, the steps shrink to half the capped cell. `filter`: how its samples
    /// read each level.
    pub fn cone_from_face(
        &self,
        octree: &PackedOctree,
        p: Vec3,
        n: Vec3,
        dir: Vec3,
        tan_half: f32,
        filter: ConeFilter,
    ) -> Vec3 {
        self.march(octree, p + n * 0.5, dir, tan_half, Some(Leaving::face(p, n)), filter)
    }

    fn march(
        &self,
        octree: &PackedOctree,
        origin: Vec3,
        dir: Vec3,
        tan_half: f32,
        leaving: Option<Leaving>,
        filter: ConeFilter,
    ) -> Vec3 {
        let side = octree.side() as f32;
        let depth = octree.depth() as f32;
        let (mut color, mut alpha) = (Vec3::ZERO, 0.0f32);
        let mut t = START;
        // Once the diameter passes one voxel, each step multiplies the distance (and so the
        // diameter) by `growth`: its log2 grows by a constant, with no log per step.
        let growth = (1.0 + 2.0 * tan_half * STEP).log2();
        let mut log_diameter: Option<f32> = None;
        // Consecutive samples are near each other: each descent starts where the last one's
        // path and its own part.
        let mut cursor = GridCursor::default();
        while alpha < OPAQUE {
            let p = origin + dir * t;
            if p.min_element() < 0.0 || p.max_element() >= side {
                break;
            }
            let raw = 2.0 * t * tan_half;
            // The level is capped where the diameter's would exceed the face's cap (no log
            // needed to tell).
            let cap = leaving.map(|l| l.level_cap(p)).filter(|&cap| raw > (1u32 << cap) as f32 && cap < octree.depth());
            let (size, k) = if let Some(cap) = cap {
                ((1u32 << cap) as f32, cap as f32)
            } else if raw <= 1.0 {
                (1.0, 0.0)
            } else {
                let lg = *log_diameter.get_or_insert_with(|| raw.log2());
                (raw, lg.min(depth))
            };
            // k >= 0: truncation is the floor.
            let j0 = k as u32;
            let f = k - j0 as f32;
            let (c, opacity) = match filter {
                ConeFilter::Nearest => {
                    let (fine, coarse) = self.lookup_pair(octree, &mut cursor, p, j0);
                    blend(&fine, &coarse, f, dir)
                }
                ConeFilter::Smooth => self.smooth_sample(octree, &mut cursor, p, j0, f, dir, leaving),
            };
            if opacity > 0.0 {
                // Opacity over this step's length relative to the sample's size, STEP = 1/2:
                // 1 - (1 - a)^(1/2).
                let a = 1.0 - (1.0 - opacity.min(1.0)).sqrt();
                color += (1.0 - alpha) * c * a;
                alpha += (1.0 - alpha) * a;
            }
            // Half the sample's size: the diameter, or the capped cell's.
            t += size * STEP;
            if cap.is_some() {
                // The step was not a fixed share of the diameter: its log starts again.
                log_diameter = None;
            } else if let Some(lg) = log_diameter.as_mut() {
                *lg += growth;
            }
        }
        color + (1.0 - alpha) * self.sky.background(dir)
    }
}

/// Fills the entries of `grid`'s octants from their voxels (already there) and child grids, and
/// returns the grid's own filtered entry: the opacity-weighted mean radiance, and per axis the
/// mean over the four columns of octants along it of the pair's combined opacity (a wall one
/// voxel thick stays opaque to rays crossing it at every level: no light leaks through).
fn filter(octree: &PackedOctree, grid: u32, entries: &mut [Entry], weights: &mut [f32]) -> (Entry, f32) {
    let cells = octree.cells();
    let mut children = [(Entry::ZERO, 0.0f32); 8];
    for (o, child) in children.iter_mut().enumerate() {
        let index = grid as usize * CELLS_PER_GRID + octant_cell(o as u32);
        let c = cells[index];
        match decode(c) {
            // Solid either way; its colour counts only where it has an exposed face.
            Cell::Voxel(_) => *child = (Entry { opacity: Vec3::ONE, ..entries[index] }, weights[index]),
            Cell::Branch { .. } | Cell::Far { .. } => {
                let e = filter(octree, octree.child_grid(grid, o as u32, c), entries, weights);
                entries[index] = e.0;
                *child = e;
            }
            _ => {}
        }
    }
    let (mut color, mut weight) = (Vec3::ZERO, 0.0);
    for (e, w) in &children {
        color += e.color * *w;
        weight += *w;
    }
    let mut opacity = [0.0f32; 3];
    for (axis, a) in opacity.iter_mut().enumerate() {
        let bit = 1usize << axis;
        for o in (0..8).filter(|o| o & bit == 0) {
            let (near, far) = (children[o].0.opacity[axis], children[o | bit].0.opacity[axis]);
            *a += (1.0 - (1.0 - near) * (1.0 - far)) / 4.0;
        }
    }
    let e = Entry { color: if weight > 0.0 { color / weight } else { Vec3::ZERO }, opacity: Vec3::from_array(opacity) };
    // The grid's mip cell gets its own entry too.
    entries[grid as usize * CELLS_PER_GRID] = e;
    (e, weight / 8.0)
}

/// Voxel `v` at `at` as injection sees it, `None` when no face of it is exposed: its direct
/// light is its emission plus the mean over its exposed faces of the sun they reflect.
fn lit_voxel(
    scene: &Scene,
    cursor: &mut GridCursor,
    index: u32,
    at: [u32; 3],
    v: svo::Voxel,
    sun_dir: Vec3,
    sky: &Sky,
) -> Option<Lit> {
    let octree = &scene.octree;
    let albedo = rgb_to_linear(v.color);
    let emission = albedo * scene.materials.get(v.material).emission;
    let side = octree.side();
    let corner = Vec3::new(at[0] as f32, at[1] as f32, at[2] as f32);
    let (mut sum, mut faces) = (Vec3::ZERO, Vec::new());
    for axis in 0..3 {
        for sign in [-1i64, 1] {
            let mut n = [0i64; 3];
            n[axis] = sign;
            let q = [at[0] as i64 + n[0], at[1] as i64 + n[1], at[2] as i64 + n[2]];
            // A face on the cube's boundary looks out of it, where no cone goes: it lends no
            // light (a wall there, sunlit outside, would otherwise glow inside).
            if !q.iter().all(|&c| c >= 0 && (c as u64) < side)
                || octree.get_from(cursor, q[0] as u32, q[1] as u32, q[2] as u32).is_some()
            {
                continue;
            }
            let normal = Vec3::new(n[0] as f32, n[1] as f32, n[2] as f32);
            faces.push(normal);
            let cos = normal.dot(sun_dir);
            if cos <= 0.0 {
                continue;
            }
            let centre = corner + 0.5 + normal * (0.5 + RAY_EPS);
            if !octree.occluded(&Ray::new(centre, sun_dir), Span::default()) {
                sum += albedo * sky.sun * (cos / PI);
            }
        }
    }
    if faces.is_empty() {
        return None;
    }
    let direct = sum / faces.len() as f32 + emission;
    Some(Lit { index, at: corner, albedo, direct, faces })
}

/// Duff et al.'s branchless orthonormal basis: two unit tangents of unit normal `n`.
fn tangents(n: Vec3) -> (Vec3, Vec3) {
    let s = 1.0f32.copysign(n.z);
    let a = -1.0 / (s + n.z);
    let b = n.x * n.y * a;
    (Vec3::new(1.0 + s * n.x * n.x * a, s * b, -s * n.x), Vec3::new(b, s + n.y * n.y * a, -n.y))
}

/// The six diffuse cones around unit normal `n`: directions and weights.
fn diffuse_cones(n: Vec3) -> [(Vec3, f32); 6] {
    let (t, u) = tangents(n);
    let mut out = [(n, W_NORMAL); 6];
    let (sin60, cos60) = (0.866_025_4, 0.5);
    for (i, slot) in out.iter_mut().enumerate().skip(1) {
        let phi = (i - 1) as f32 * (2.0 * PI / 5.0);
        let d = n * cos60 + (t * phi.cos() + u * phi.sin()) * sin60;
        *slot = (d, W_SIDE);
    }
    out
}

/// The half-angle tangent of each of `count` spiral cones ([`spiral_cone`]): together they
/// cover [`CONE_COVERAGE`] of the hemisphere, `2 pi CONE_COVERAGE / count` steradians each.
pub fn spiral_tan(count: u32) -> f32 {
    let cos = 1.0 - CONE_COVERAGE / count as f32;
    (1.0 - cos * cos).sqrt() / cos
}

/// Cone `i` of `count` around the unit normal `n` with tangents `(t, u)`: the `i`-th point of a
/// Fibonacci spiral on the unit disk (radius `sqrt((i + 1/2) / count)`, turning by
/// [`CONE_GOLDEN_ANGLE`]) lifted to the hemisphere. The points cover the disk evenly, so the
/// directions are cosine-distributed (Malley's method) and the cones weigh `1 / count` each.
pub fn spiral_cone(n: Vec3, (t, u): (Vec3, Vec3), i: u32, count: u32) -> Vec3 {
    let r2 = (i as f32 + 0.5) / count as f32;
    let phi = i as f32 * CONE_GOLDEN_ANGLE;
    n * (1.0 - r2).sqrt() + (t * phi.cos() + u * phi.sin()) * r2.sqrt()
}

/// The indirect light a surface at `p` with normal `n` receives (radiance to multiply by its
/// albedo) through `cones` diffuse cones ([`svo_core::RenderOptions::cones`]): the six of the
/// classic layout at [`DEFAULT_CONES`], otherwise that many spiral cones ([`spiral_cone`]).
pub fn indirect(radiance: &Radiance, octree: &PackedOctree, p: Vec3, n: Vec3, filter: ConeFilter, cones: u32) -> Vec3 {
    if cones == DEFAULT_CONES {
        return diffuse_cones(n)
            .iter()
            .map(|&(d, w)| w * radiance.cone_from_face(octree, p, n, d, DIFFUSE_TAN, filter))
            .sum();
    }
    let (basis, tan) = (tangents(n), spiral_tan(cones));
    let sum: Vec3 =
        (0..cones).map(|i| radiance.cone_from_face(octree, p, n, spiral_cone(n, basis, i, cones), tan, filter)).sum();
    sum / cones as f32
}

#[cfg(test)]
mod tests {
    use super::*;
    use half::f16;
    use svo::{PackOptions, Voxel};
    use svo_scene::{MaterialTable, Surface};

    fn scene_of(depth: u32, voxels: Vec<([u32; 3], Voxel)>) -> Scene {
        let side = 1u32 << depth;
        let octree = PackedOctree::from_voxels(depth, voxels, PackOptions::default()).unwrap();
        Scene { name: "test".into(), octree, extent: glam::UVec3::splat(side), materials: MaterialTable::default() }
    }

    /// A full 16^3 block of one emissive colour, no sun: every coarser entry of the region
    /// holds the same radiance as its voxels, at full opacity.
    #[test]
    fn filtering_a_uniform_full_region_keeps_its_radiance() {
        let mut table = MaterialTable::default();
        let glow = table.intern(svo_scene::Material { surface: Surface::Diffuse, emission: 2.0 }).unwrap();
        let mut v = Vec::new();
        for z in 0..16 {
            for y in 0..16 {
                for x in 0..16 {
                    v.push(([x, y, z], Voxel { color: [200, 100, 50], material: glow }));
                }
            }
        }
        // In the corner of a cube of side 32: its faces at 15 look into the cube.
        let mut scene = scene_of(5, v);
        scene.materials = table;
        let r = Radiance::inject(&scene, &Sky { sun: Vec3::ZERO, ..Sky::default() }, 1).unwrap();
        let expect = rgb_to_linear([200, 100, 50]) * 2.0;
        for j in 0..=4 {
            // On the block's face at x = 15 (inner voxels, and faces on the cube's boundary,
            // lend no colour).
            let e = r.lookup(&scene.octree, Vec3::new(15.5, 9.5, 3.5), j);
            assert!((e.color - expect).abs().max_element() < 0.01 * expect.max_element(), "level {j}: {e:?}");
            assert!((e.opacity - Vec3::ONE).abs().max_element() < 1e-3, "level {j}: {e:?}");
        }
        // Half of a region filled (x < 8): opaque to rays along x, half opaque along y and z,
        // the same colour.
        let half: Vec<_> = (0..16u32)
            .flat_map(|z| {
                (0..16u32).flat_map(move |y| {
                    (0..8u32).map(move |x| ([x, y, z], Voxel { color: [200, 100, 50], material: glow }))
                })
            })
            .collect();
        let mut scene = scene_of(4, half);
        scene.materials = r_table(glow);
        let r = Radiance::inject(&scene, &Sky { sun: Vec3::ZERO, ..Sky::default() }, 1).unwrap();
        let e = r.lookup(&scene.octree, Vec3::new(5.5, 9.5, 3.5), 4);
        assert!((e.opacity - Vec3::new(1.0, 0.5, 0.5)).abs().max_element() < 1e-3, "{e:?}");
        assert!((e.color - expect).abs().max_element() < 0.01 * expect.max_element(), "{e:?}");
    }

    /// The GPU's words hold the very values the CPU's entries hold (each was rounded to half
    /// precision once filtered), two halves a word, low half first; the rounding saturates,
    /// flushes what is below the smallest normal half to 0 and rounds ties to even.
    #[test]
    fn gpu_words_hold_the_cpu_values() {
        let scene = svo_scene::load(&svo_scene::SceneSpec::Terrain { size: 32, seed: 2 }).unwrap();
        let r = Radiance::inject(&scene, &Sky::default(), INJECTED_BOUNCES).unwrap();
        let words = r.gpu_entries().unwrap();
        assert_eq!(words.len(), (r.cells.len() + 1) * RADIANCE_WORDS);
        let half = |w: u32| f16::from_bits(w as u16).to_f32();
        let mut lit = 0;
        for (e, w) in r.cells.iter().chain([&r.root]).zip(words.chunks_exact(RADIANCE_WORDS)) {
            let gpu = [half(w[0]), half(w[0] >> 16), half(w[1]), half(w[1] >> 16), half(w[2]), half(w[2] >> 16)];
            let cpu = [e.color.x, e.color.y, e.color.z, e.opacity.x, e.opacity.y, e.opacity.z];
            assert_eq!(gpu.map(f32::to_bits), cpu.map(f32::to_bits), "{e:?}");
            lit += usize::from(e.color.max_element() > 0.0);
        }
        assert!(lit > r.cells.len() / 4, "{lit} of {} entries lit", r.cells.len());
        // 1 + 2^-11 lies halfway between 1 and the next half up: to even, 1.
        assert_eq!(to_half(1.0 + 1.0 / 2048.0), 0x3c00);
        assert_eq!(to_half(1.0 + 3.0 / 2048.0), 0x3c02);
        // Against the `half` crate, over values spread across the range and beyond it.
        let mut state = 0x9e37_79b9u32;
        for _ in 0..200_000 {
            state ^= state << 13;
            state ^= state >> 17;
            state ^= state << 5;
            let x = f32::from_bits(state & 0x7fff_ffff) % 70000.0;
            if x.is_nan() || x < HALF_MIN_NORMAL {
                continue;
            }
            let want = f16::from_f32(x.min(HALF_MAX));
            assert_eq!(to_half(x), want.to_bits(), "{x}");
            assert_eq!(round_half(x).to_bits(), want.to_f32().to_bits(), "{x}");
        }
        assert_eq!(to_half(1e9), f16::MAX.to_bits());
        assert_eq!(to_half(f32::INFINITY), f16::MAX.to_bits());
        assert_eq!(to_half(f32::NAN), 0);
        assert_eq!(to_half(5e-5), 0, "below the smallest normal half");
        assert_eq!(to_half(7e-5), f16::from_f32(7e-5).to_bits());
        assert_eq!(half_pair(1.0, 2.0), 0x4000_3c00);
    }

    fn r_table(_glow: u8) -> MaterialTable {
        let mut table = MaterialTable::default();
        table.intern(svo_scene::Material { surface: Surface::Diffuse, emission: 2.0 }).unwrap();
        table
    }

    /// One descent for two levels, resumed from the last, finds what two descents from the
    /// root find.
    #[test]
    fn paired_lookups_match_single_ones() {
        let scene = svo_scene::load(&svo_scene::SceneSpec::Perlin { size: 32, seed: 4 }).unwrap();
        let r = Radiance::inject(&scene, &Sky::default(), 1).unwrap();
        let mut cursor = GridCursor::default();
        for i in 0..200u32 {
            let p = Vec3::new((i * 7 % 32) as f32 + 0.3, (i * 13 % 32) as f32 + 0.6, (i * 29 % 32) as f32 + 0.1);
            for j in 0..5 {
                let (fine, coarse) = r.lookup_pair(&scene.octree, &mut cursor, p, j);
                assert_eq!(fine, r.lookup(&scene.octree, p, j), "{p} {j}");
                assert_eq!(coarse, r.lookup(&scene.octree, p, j + 1), "{p} {j}");
            }
        }
    }

    /// A wide cone towards a wall one voxel thick sees the wall, not the sky behind it: coarse
    /// levels keep the wall opaque to rays that cross it.
    #[test]
    fn no_light_leaks_through_a_thin_wall() {
        let mut v = Vec::new();
        for z in 0..32 {
            for y in 0..32 {
                v.push(([16, y, z], Voxel { color: [10, 10, 10], material: 0 }));
            }
        }
        let scene = scene_of(5, v);
        let sky = Sky { sun: Vec3::ZERO, ..Sky::default() };
        let r = Radiance::inject(&scene, &sky, 1).unwrap();
        let got = r.cone(&scene.octree, Vec3::new(6.5, 16.5, 16.5), Vec3::X, 0.5);
        // The wall is black (no sun, no emission); what the cone returns is sky that leaked.
        assert!(got.max_element() < 0.05 * sky.background(Vec3::X).max_element(), "{got}");
    }

    /// A cone through empty space sees the sky (narrow enough that no cell it samples holds
    /// the scene's one voxel, in the far corner).
    #[test]
    fn a_cone_through_empty_space_returns_the_sky() {
        let scene = scene_of(5, vec![([0, 0, 0], Voxel { color: [255, 255, 255], material: 0 })]);
        let sky = Sky::default();
        let r = Radiance::inject(&scene, &sky, 1).unwrap();
        let dir = Vec3::new(0.2, 0.3, 0.9).normalize();
        let got = r.cone(&scene.octree, Vec3::new(20.0, 20.0, 4.0), dir, 0.1);
        assert!((got - sky.background(dir)).abs().max_element() < 1e-6, "{got}");
    }

    /// On an open plane (a slab of any thickness across the whole cube, so at every alignment
    /// to the levels' cells) a surface's diffuse cones, six or 16, see the whole sky: no cell they
    /// sample holds the plane they leave. (Without the cap they saw 9% to 30% of it.)
    #[test]
    fn cones_leaving_an_open_plane_see_the_whole_sky() {
        let sky = Sky { sun: Vec3::ZERO, ..Sky::default() };
        let six: Vec3 = diffuse_cones(Vec3::Z).iter().map(|&(d, w)| w * sky.background(d)).sum();
        let basis = tangents(Vec3::Z);
        let sixteen = (0..16).map(|i| sky.background(spiral_cone(Vec3::Z, basis, i, 16))).sum::<Vec3>() / 16.0;
        for h in [1u32, 2, 3, 5, 8, 13] {
            let v = (0..h)
                .flat_map(|z| (0..64u32).flat_map(move |y| (0..64u32).map(move |x| [x, y, z])))
                .map(|at| (at, Voxel { color: [90, 90, 90], material: 0 }))
                .collect();
            let scene = scene_of(6, v);
            let r = Radiance::inject(&scene, &sky, 1).unwrap();
            for i in 0..16 {
                let p = Vec3::new(24.0 + (i % 4) as f32 * 4.3 + 0.37, 24.0 + (i / 4) as f32 * 3.7 + 0.61, h as f32);
                for filter in ConeFilter::ALL {
                    for (cones, open) in [(DEFAULT_CONES, six), (16, sixteen)] {
                        let got = indirect(&r, &scene.octree, p, Vec3::Z, filter, cones);
                        let err = (got - open).abs().max_element();
                        assert!(
                            err < 1e-3 * open.max_element(),
                            "slab {h} at {p}, {filter:?}, {cones}: {got} of {open}"
                        );
                    }
                }
            }
        }
    }

    /// Every spiral layout is cosine-weighted: its directions are unit, above the surface, and
    /// average `cos = 2/3` with no lean to a side, as cosine-distributed directions do.
    #[test]
    fn spiral_cones_are_cosine_weighted() {
        for n in [Vec3::Z, Vec3::NEG_X, Vec3::new(0.3, -0.5, 0.81).normalize()] {
            let basis = tangents(n);
            for count in [1u32, 7, 16, 32, 64] {
                let dirs: Vec<Vec3> = (0..count).map(|i| spiral_cone(n, basis, i, count)).collect();
                assert!(dirs.iter().all(|d| (d.length() - 1.0).abs() < 1e-5 && d.dot(n) > 0.0), "{count}: {dirs:?}");
                if count >= 16 {
                    let mean = dirs.iter().sum::<Vec3>() / count as f32;
                    let cos = mean.dot(n);
                    assert!((cos - 2.0 / 3.0).abs() < 0.01, "{count} cones around {n}: mean cos {cos}");
                    assert!((mean - n * cos).length() < 0.04, "{count} cones around {n} lean: {mean}");
                }
            }
            // Each cone's solid angle, 2 pi (1 - cos a), sums to CONE_COVERAGE of the hemisphere.
            let tan = spiral_tan(16);
            let cos = 1.0 / (1.0 + tan * tan).sqrt();
            assert!((16.0 * (1.0 - cos) - CONE_COVERAGE).abs() < 1e-4);
        }
    }

    /// Against exact rays: under a uniform sky, over black blocky hills, what the diffuse cones
    /// gather is the cosine-weighted share of the sky a point sees, which rays traced through
    /// the octree measure independently (4096 of them on a grid, cosine-distributed by their own
    /// mapping). Narrower cones come closer to it (their samples fall in
    /// cells less often partly full): the mean error of 32 spiral cones is under half the six's.
    /// (Measured over 28 points: six 0.102 of the sky, 16 cones 0.053, 32 0.038, 64 0.031.)
    #[test]
    fn more_cones_come_closer_to_the_sky_rays_see() {
        let black = Voxel { color: [0, 0, 0], material: 0 };
        let height = |x: u32, y: u32| 2 + ((x / 6) * 7 + (y / 5) * 13 + (x / 6) * (y / 5)) % 11;
        let v = (0..64u32)
            .flat_map(|y| (0..64u32).map(move |x| (x, y)))
            .flat_map(|(x, y)| (0..height(x, y)).map(move |z| ([x, y, z], black)))
            .collect();
        let scene = scene_of(6, v);
        let sky = Sky { sun: Vec3::ZERO, zenith: Vec3::ONE, horizon: Vec3::ONE, ..Sky::default() };
        let r = Radiance::inject(&scene, &sky, 1).unwrap();
        // Points on hill tops and on the sides facing -x and +y, away from the cube's faces.
        let mut points = Vec::new();
        for i in 0..24u32 {
            let (x, y) = (14 + (i * 7) % 36, 14 + (i * 11) % 36);
            let (fx, fy) = (x as f32 + 0.31 + (i % 3) as f32 * 0.17, y as f32 + 0.57 - (i % 2) as f32 * 0.2);
            points.push((Vec3::new(fx, fy, height(x, y) as f32), Vec3::Z));
            let z = height(x, y) as f32 - 0.5;
            if height(x - 1, y) < height(x, y) {
                points.push((Vec3::new(x as f32, fy, z.max(2.5)), Vec3::NEG_X));
            }
            if height(x, y + 1) < height(x, y) {
                points.push((Vec3::new(fx, (y + 1) as f32, z.max(2.5)), Vec3::Y));
            }
        }
        assert!(points.len() > 20, "{}", points.len());
        // Cosine-distributed rays of their own: a 64x64 grid on the unit square, mapped to the
        // disk by radius sqrt(u) and angle 2 pi v, lifted to the hemisphere.
        let side = 64u32;
        let seen = |p: Vec3, n: Vec3| {
            let (t, u) = tangents(n);
            let open = (0..side * side)
                .filter(|&i| {
                    let (r2, phi) =
                        (((i % side) as f32 + 0.5) / side as f32, ((i / side) as f32 + 0.5) / side as f32 * 2.0 * PI);
                    let d = n * (1.0 - r2).sqrt() + (t * phi.cos() + u * phi.sin()) * r2.sqrt();
                    !scene.octree.occluded(&Ray::new(p + n * RAY_EPS, d), Span::default())
                })
                .count();
            open as f32 / (side * side) as f32
        };
        let error = |cones| {
            points
                .iter()
                .map(|&(p, n)| (indirect(&r, &scene.octree, p, n, ConeFilter::Nearest, cones).x - seen(p, n)).abs())
                .sum::<f32>()
                / points.len() as f32
        };
        let (six, sixteen, many) = (error(DEFAULT_CONES), error(16), error(32));
        assert!(many < 0.5 * six && sixteen < 0.75 * six && many < 0.05, "six {six}, 16 {sixteen}, 32 {many}");
    }

    /// Along a wall the smooth filter's light changes in far smaller steps than the nearest
    /// cell's (the room's back wall, lit by the lamp through coarse cells): its largest step and
    /// the variation it makes in steps of over 2% of the mean are at most half the nearest
    /// cell's (measured: 0.10 against 0.34 of the mean, 0.58 against 1.79; what is left is the
    /// march's own: where a cone's last sample before the cube's face falls).
    #[test]
    fn the_smooth_filter_has_smaller_steps_along_a_wall() {
        let scene = svo_scene::procedural::room(32, &svo_scene::Budget::machine_default()).unwrap();
        let r = Radiance::inject(&scene, &Sky::default(), INJECTED_BOUNCES).unwrap();
        // Across the back wall's inner face (y = 31, facing -y), 1/32 of a voxel at a time.
        let steps = |filter| {
            let light: Vec<f32> = (0..32 * 16)
                .map(|i| {
                    let p = Vec3::new(8.0 + i as f32 / 32.0, 31.0, 14.3);
                    indirect(&r, &scene.octree, p, Vec3::NEG_Y, filter, DEFAULT_CONES).element_sum()
                })
                .collect();
            let mean = light.iter().sum::<f32>() / light.len() as f32;
            let jumps: Vec<f32> = light.windows(2).map(|w| (w[1] - w[0]).abs() / mean).collect();
            (jumps.iter().copied().fold(0.0, f32::max), jumps.iter().filter(|&&j| j > 0.02).sum::<f32>())
        };
        let (nearest, smooth) = (steps(ConeFilter::Nearest), steps(ConeFilter::Smooth));
        assert!(nearest.0 > 0.1, "the nearest cell's light should step here: {nearest:?}");
        assert!(smooth.0 < 0.5 * nearest.0 && smooth.1 < 0.5 * nearest.1, "nearest {nearest:?}, smooth {smooth:?}");
    }

    /// A wall on the cube's boundary, sunlit on its outer face, lends that light to nothing:
    /// cones inside see its dark inner face (the room's ceiling glowed with the sun outside).
    #[test]
    fn faces_on_the_cube_boundary_lend_no_light() {
        let v = (0..32u32)
            .flat_map(|y| (0..32u32).map(move |x| ([x, y, 31], Voxel { color: [255, 255, 255], material: 0 })))
            .collect();
        let scene = scene_of(5, v);
        let sky = Sky { sun_dir: Vec3::Z, ..Sky::default() };
        let r = Radiance::inject(&scene, &sky, 1).unwrap();
        let got = r.cone(&scene.octree, Vec3::new(16.5, 16.5, 20.5), Vec3::Z, 0.3);
        // The ceiling is black from below; what leaked would be the lit face's albedo * sun / pi.
        assert!(got.max_element() < 1e-3, "{got}");
    }

    /// Between two levels, colours blend weighted by their opacity: an empty fine cell makes the
    /// sample less opaque, not darker.
    #[test]
    fn blending_levels_weights_colour_by_opacity() {
        let coarse = Entry { color: Vec3::new(0.8, 0.4, 0.2), opacity: Vec3::new(1.0, 0.5, 0.5) };
        let (c, o) = blend(&Entry::ZERO, &coarse, 0.25, Vec3::X);
        assert!((c - coarse.color).abs().max_element() < 1e-6 && (o - 0.25).abs() < 1e-6, "{c} {o}");
        let fine = Entry::solid(Vec3::new(0.0, 1.0, 0.0));
        let (c, o) = blend(&fine, &coarse, 0.5, Vec3::Y);
        // Weights 0.5 * 1 and 0.5 * 0.5.
        let expect = (fine.color * 0.5 + coarse.color * 0.25) / 0.75;
        assert!((c - expect).abs().max_element() < 1e-6 && (o - 0.75).abs() < 1e-6, "{c} {o}");
        assert_eq!(blend(&Entry::ZERO, &Entry::ZERO, 0.5, Vec3::Z), (Vec3::ZERO, 0.0));
    }

    /// A cone of tiny aperture returns the radiance of the first voxel a ray would hit (here a
    /// lit wall of emissive voxels behind an empty gap).
    #[test]
    fn a_thin_cone_returns_the_first_voxel_a_ray_hits() {
        let mut table = MaterialTable::default();
        let glow = table.intern(svo_scene::Material { surface: Surface::Diffuse, emission: 3.0 }).unwrap();
        let mut v = Vec::new();
        for z in 0..32 {
            for y in 0..32 {
                v.push(([20, y, z], Voxel { color: [40, 200, 90], material: glow }));
                v.push(([26, y, z], Voxel { color: [250, 10, 10], material: glow }));
            }
        }
        let mut scene = scene_of(5, v);
        scene.materials = table;
        let sky = Sky { sun: Vec3::ZERO, ..Sky::default() };
        let r = Radiance::inject(&scene, &sky, 1).unwrap();
        let origin = Vec3::new(4.5, 16.5, 16.5);
        let got = r.cone(&scene.octree, origin, Vec3::X, 1e-4);
        let hit = scene.octree.trace(&Ray::new(origin, Vec3::X), Span::default()).unwrap();
        let expect = rgb_to_linear(hit.voxel.color) * 3.0;
        assert!((got - expect).abs().max_element() < 0.02 * expect.max_element(), "{got} against {expect}");
    }
}
