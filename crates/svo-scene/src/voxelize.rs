//! The mesh voxelizer: a [`Mesh`] to a packed octree, conservative (every voxel a triangle
//! touches is set, so no ray that hits the mesh passes between voxels), in parallel and
//! streaming, without a dense N^3 grid.
//!
//! Placement follows `../shared/peers` exactly, so that its Embree images of the mesh's own
//! triangles are the reference for holes: `p' = (p - bbox_min) * (N / longest_extent)` in `f32`,
//! the grid `max(1, ceil(extent * N / longest_extent))` per axis, the mesh's axes as stored (z up)
//! unless [`UpAxis::Y`] turns a y-up file upright first.
//!
//! How it runs:
//! 1. Each triangle is binned into the bricks ([`BRICK`]^3 voxels) it overlaps, by the same
//!    triangle/box test as the voxels; the `(brick, triangle)` pairs are sorted into Morton order.
//! 2. Bricks are voxelized in parallel batches, each on a thread's bounded scratch: for every
//!    triangle of the brick, the voxels along its dominant axis that its plane crosses are
//!    tested with the separating axis theorem (Akenine-Möller 2001: the box's three axes, the
//!    triangle's normal, and the nine edge x axis cross products), the box grown by
//!    [`EPSILON`] so rounding never drops a touching voxel. Each voxel's colour is the average
//!    over its triangles of the colour (material times texture) at the triangle's closest point
//!    to the voxel's centre; its material is the nearest triangle's.
//! 3. With `solid`, a closed mesh's inside is filled: along every z column through voxel
//!    centres, the signed crossings with the triangles give the winding number, and voxels whose
//!    centre has a non-zero winding are set (coloured like the surface where the column enters).
//! 4. Each brick's voxels are packed into its subtree on the pool ([`PackedOctree::subtree`]),
//!    and the subtrees stitched in Morton order ([`PackedOctree::from_subtrees`]), bit for bit
//!    what [`PackedOctree::from_morton_sorted`] gives for all the voxels.

use crate::material::MaterialTable;
use crate::mesh::{Mesh, linear_to_srgb};
use crate::{Budget, Scene, SceneError};
use glam::{DVec2, UVec3, Vec2, Vec3};
use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, Ordering};
use svo::{PackedOctree, Voxel, morton};

/// The resolution meshes get when none is given.
pub const DEFAULT_RESOLUTION: u32 = 256;
/// The largest resolution accepted (a 65536-voxel side; depth 16).
pub const MAX_RESOLUTION: u32 = 1 << 16;
/// Side of a voxelization brick.
pub const BRICK: u32 = 32;
/// How much the triangle/box test grows each box, in voxels: rounding in `f32` can then only
/// add a voxel that touches a triangle within this distance, never drop one that touches it.
pub const EPSILON: f32 = 1e-3;
/// Bricks voxelized per parallel batch.
const BATCH: usize = 256;
/// Bytes the packed output needs per voxel at the least (`svoray info` measures 5 to 14).
const MIN_PACKED_BYTES_PER_VOXEL: u64 = 5;

/// Which file axis points up.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum UpAxis {
    /// +z, as svoray's scenes (the mesh's axes as stored).
    #[default]
    Z,
    /// +y, as glTF and most OBJ exporters: turned 90 degrees about x, `(x, y, z) -> (x, -z, y)`.
    Y,
}

/// Which voxels count as touched by a triangle.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Coverage {
    /// Every voxel the triangle overlaps (separating axis test): no ray passes between voxels.
    #[default]
    Conservative,
    /// Only voxels whose centre line along the triangle's dominant axis crosses it, as a GPU
    /// rasterizing voxelizer samples pixel centres: thin, with holes at grazing angles. Kept to
    /// show, in tests, the holes the conservative rule closes.
    DominantAxisCentres,
    /// Only the voxels holding the triangle's vertices. Kept for the same tests.
    Vertices,
}

/// How to voxelize a mesh.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeshOptions {
    /// Voxels along the mesh's longest side.
    pub resolution: u32,
    /// Which file axis points up.
    pub up: UpAxis,
    /// Fill the inside of a closed mesh.
    pub solid: bool,
    /// Which voxels a triangle sets.
    pub coverage: Coverage,
}

impl Default for MeshOptions {
    fn default() -> Self {
        MeshOptions { resolution: DEFAULT_RESOLUTION, up: UpAxis::Z, solid: false, coverage: Coverage::Conservative }
    }
}

/// What a voxelization did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct VoxelizeStats {
    /// Triangles in the mesh.
    pub triangles: u64,
    /// Voxels set by triangles.
    pub surface_voxels: u64,
    /// Voxels set by the solid fill (not also surface voxels).
    pub interior_voxels: u64,
    /// Voxels whose centre is inside the mesh, surface voxels included (the solid fill's
    /// estimate of the mesh's volume, in voxels).
    pub inside_centres: u64,
    /// Bricks holding at least one triangle.
    pub bricks: u64,
}

/// The mesh's positions in grid coordinates (the peers' placement, `up` applied) and the grid's
/// extent.
pub fn grid_positions(mesh: &Mesh, resolution: u32, up: UpAxis) -> Result<(Vec<Vec3>, UVec3), String> {
    if !(1..=MAX_RESOLUTION).contains(&resolution) {
        return Err(format!("a mesh resolution must be from 1 to {MAX_RESOLUTION}, got {resolution}"));
    }
    let oriented: Vec<Vec3> = match up {
        UpAxis::Z => mesh.positions.clone(),
        UpAxis::Y => mesh.positions.iter().map(|p| Vec3::new(p.x, -p.z, p.y)).collect(),
    };
    let (lo, hi) = oriented.iter().fold((Vec3::splat(1e30), Vec3::splat(-1e30)), |(lo, hi), &p| (lo.min(p), hi.max(p)));
    let ext = (hi - lo).max_element();
    if ext.is_nan() || ext <= 0.0 || !ext.is_finite() {
        return Err("has no extent (all its vertices are at one point)".into());
    }
    let s = resolution as f32 / ext;
    if !s.is_finite() {
        return Err("is too small to scale to the grid".into());
    }
    let grid: Vec<Vec3> = oriented.iter().map(|&p| (p - lo) * s).collect();
    let dims = ((hi - lo) * s).to_array().map(|e| (e.ceil() as u32).clamp(1, resolution + 1));
    Ok((grid, UVec3::from(dims)))
}

/// A triangle ready for box tests: its vertices, and for each separating axis the interval of
/// its projection, all relative to its first vertex (so that the tests stay exact far from the
/// origin).
struct Prepared {
    v0: Vec3,
    e: [Vec3; 2],
    n: Vec3,
    /// The nine edge x axis cross products, with the projection interval of the triangle.
    axes: [(Vec3, f32, f32); 9],
    lo: Vec3,
    hi: Vec3,
    /// The dominant axis of the normal.
    w: usize,
}

impl Prepared {
    fn new(v: [Vec3; 3]) -> Self {
        let e0 = v[1] - v[0];
        let e1 = v[2] - v[0];
        let e2 = v[2] - v[1];
        let n = e0.cross(e1);
        let pts = [Vec3::ZERO, e0, e1];
        let mut axes = [(Vec3::ZERO, 0.0, 0.0); 9];
        for (i, edge) in [e0, e2, e1].iter().enumerate() {
            for (j, unit) in [Vec3::X, Vec3::Y, Vec3::Z].iter().enumerate() {
                let a = edge.cross(*unit);
                let p = pts.map(|q| a.dot(q));
                axes[i * 3 + j] = (a, p[0].min(p[1]).min(p[2]), p[0].max(p[1]).max(p[2]));
            }
        }
        let na = n.abs();
        let w = if na.x >= na.y && na.x >= na.z {
            0
        } else if na.y >= na.z {
            1
        } else {
            2
        };
        Prepared { v0: v[0], e: [e0, e1], n, axes, lo: v[0].min(v[1]).min(v[2]), hi: v[0].max(v[1]).max(v[2]), w }
    }

    /// Whether the box of centre `c` and half side `h` overlaps the triangle (grown by
    /// [`EPSILON`]).
    fn overlaps(&self, c: Vec3, h: f32) -> bool {
        let h = h + EPSILON;
        if (c - h).cmpgt(self.hi).any() || (c + h).cmplt(self.lo).any() {
            return false;
        }
        let c = c - self.v0;
        if self.n.dot(c).abs() > h * self.n.abs().element_sum() {
            return false;
        }
        self.axes.iter().all(|&(a, lo, hi)| {
            let p = a.dot(c);
            let r = h * a.abs().element_sum();
            p - r <= hi && p + r >= lo
        })
    }

    /// Calls `f` with every cell of side `s` (cells `[i s, (i+1) s]`) within `[cell_lo,
    /// cell_hi]` (inclusive) that the triangle overlaps. Walks the columns along the dominant
    /// axis and only the cells near the plane in each, so the work follows the triangle's area,
    /// not its bounding box's volume.
    fn for_each_cell(&self, s: f32, cell_lo: UVec3, cell_hi: UVec3, mut f: impl FnMut(UVec3)) {
        let grown = EPSILON + s * 1e-6;
        let first = ((self.lo - grown) / s).floor().max(cell_lo.as_vec3());
        let last = ((self.hi + grown) / s).floor().min(cell_hi.as_vec3());
        if first.cmpgt(last).any() {
            return;
        }
        let (first, last) = (first.as_uvec3(), last.as_uvec3());
        let w = self.w;
        let (u, v) = ((w + 1) % 3, (w + 2) % 3);
        let h = s * 0.5;
        let r = (h + EPSILON) * self.n.abs().element_sum();
        for iu in first[u]..=last[u] {
            for iv in first[v]..=last[v] {
                let cu = (iu as f32 + 0.5) * s - self.v0[u];
                let cv = (iv as f32 + 0.5) * s - self.v0[v];
                let (mut k0, mut k1) = (first[w], last[w]);
                let nw = self.n[w];
                if nw != 0.0 {
                    let a = self.n[u] * cu + self.n[v] * cv;
                    let (z0, z1) = ((-r - a) / nw, (r - a) / nw);
                    let (z0, z1) = (z0.min(z1) + self.v0[w], z0.max(z1) + self.v0[w]);
                    // The cells whose centre lies in [z0, z1] (which already holds the box's
                    // growth), and a hundredth of a cell for rounding: the exact test decides.
                    let lo = (z0 / s - 0.51).ceil().max(k0 as f32);
                    let hi = (z1 / s - 0.49).floor().min(k1 as f32);
                    if lo > hi {
                        continue;
                    }
                    (k0, k1) = (lo as u32, hi as u32);
                }
                for k in k0..=k1 {
                    let mut cell = UVec3::ZERO;
                    cell[u] = iu;
                    cell[v] = iv;
                    cell[w] = k;
                    if self.overlaps((cell.as_vec3() + 0.5) * s, h) {
                        f(cell);
                    }
                }
            }
        }
    }

    /// A cheap bound on the cells of side `s` that [`Prepared::for_each_cell`] visits.
    fn cells_estimate(&self, s: f32) -> u64 {
        let d = ((self.hi - self.lo) / s).floor() + 2.0;
        let (u, v) = ((self.w + 1) % 3, (self.w + 2) % 3);
        (d[u] as u64) * (d[v] as u64) * 3
    }

    /// Barycentric coordinates of the triangle's closest point to `p` (Ericson, "Real-Time
    /// Collision Detection", 5.1.5) and its squared distance.
    fn closest(&self, p: Vec3) -> (Vec3, f32) {
        let [ab, ac] = self.e;
        let ap = p - self.v0;
        let (d1, d2) = (ab.dot(ap), ac.dot(ap));
        let bary = if d1 <= 0.0 && d2 <= 0.0 {
            Vec3::X
        } else {
            let bp = ap - ab;
            let (d3, d4) = (ab.dot(bp), ac.dot(bp));
            let cp = ap - ac;
            let (d5, d6) = (ab.dot(cp), ac.dot(cp));
            let vc = d1 * d4 - d3 * d2;
            let vb = d5 * d2 - d1 * d6;
            let va = d3 * d6 - d5 * d4;
            if d3 >= 0.0 && d4 <= d3 {
                Vec3::Y
            } else if d6 >= 0.0 && d5 <= d6 {
                Vec3::Z
            } else if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
                let t = d1 / (d1 - d3);
                Vec3::new(1.0 - t, t, 0.0)
            } else if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
                let t = d2 / (d2 - d6);
                Vec3::new(1.0 - t, 0.0, t)
            } else if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
                let t = (d4 - d3) / ((d4 - d3) + (d5 - d6));
                Vec3::new(0.0, 1.0 - t, t)
            } else {
                let denom = va + vb + vc;
                if denom.abs() > 0.0 && denom.is_finite() {
                    let (v, w) = (vb / denom, vc / denom);
                    Vec3::new(1.0 - v - w, v, w)
                } else {
                    Vec3::X
                }
            }
        };
        let q = ab * bary.y + ac * bary.z;
        (bary, (ap - q).length_squared())
    }
}

/// Per triangle: its colour source and its voxel material id.
struct Shading<'m> {
    mesh: &'m Mesh,
    /// Voxel material id per mesh material.
    ids: Vec<u8>,
    /// Whether a voxel's colour or material depends on where its triangles are closest to it
    /// (a texture, or more than one material); if not, the closest points are not computed.
    varies: bool,
}

impl Shading<'_> {
    fn color(&self, tri: usize, bary: Vec3) -> Vec3 {
        let m = &self.mesh.materials[self.mesh.triangle_materials[tri] as usize];
        if m.texture.is_none() || self.mesh.uvs.is_empty() {
            return m.color;
        }
        let [a, b, c] = self.mesh.triangles[tri].map(|i| self.mesh.uvs[i as usize]);
        m.color_at(a * bary.x + b * bary.y + c * bary.z)
    }

    fn material(&self, tri: usize) -> u8 {
        self.ids[self.mesh.triangle_materials[tri] as usize]
    }
}

/// A run of inside voxels in one column: `z` from `k0` to `k1` (exclusive), coloured as the
/// surface where the column enters.
#[derive(Clone, Copy)]
struct Run {
    k0: u32,
    k1: u32,
    voxel: Voxel,
}

/// The inside runs of every column of one brick column (`BRICK^2` columns), as offsets into one
/// list.
struct ColumnRuns {
    offsets: Vec<u32>,
    runs: Vec<Run>,
}

/// A thread's scratch for one brick.
struct Scratch {
    sum: Vec<Vec3>,
    count: Vec<u32>,
    best: Vec<f32>,
    material: Vec<u8>,
    touched: Vec<u32>,
}

impl Scratch {
    fn new() -> Self {
        let n = (BRICK * BRICK * BRICK) as usize;
        Scratch {
            sum: vec![Vec3::ZERO; n],
            count: vec![0; n],
            best: vec![f32::INFINITY; n],
            material: vec![0; n],
            touched: Vec::new(),
        }
    }
}

/// Voxelizes `mesh` into a scene named `name`, within `budget`.
pub fn voxelize(
    name: String,
    mesh: &Mesh,
    opts: &MeshOptions,
    budget: &Budget,
) -> Result<(Scene, VoxelizeStats), SceneError> {
    let bad = |problem: String| SceneError::Vox { file: name.clone(), problem };
    mesh.check().map_err(bad)?;
    let (grid, extent) = grid_positions(mesh, opts.resolution, opts.up).map_err(bad)?;
    let depth = crate::depth_for(extent).ok_or_else(|| bad(format!("grid {extent} is too large")))?;
    let side = 1u32 << depth;
    let b = BRICK.min(side);
    let bricks_per_axis = (extent + (b - 1)) / b;

    let prepared: Vec<Prepared> =
        mesh.triangles.par_iter().map(|t| Prepared::new(t.map(|i| grid[i as usize]))).collect();

    // What the work will cost, before any of it is allocated: triangles whose voxels overlap a
    // lot (or hostile ones that all span the grid) are refused here rather than run for hours.
    let voxel_visits: u64 = prepared.par_iter().map(|p| p.cells_estimate(1.0)).sum();
    let brick_visits: u64 = prepared.par_iter().map(|p| p.cells_estimate(b as f32)).sum();
    budget
        .check(voxel_visits.saturating_mul(MIN_PACKED_BYTES_PER_VOXEL), || {
            format!(
                "voxelizing {} triangles at resolution {} (up to {voxel_visits} voxels)",
                mesh.triangles.len(),
                opts.resolution
            )
        })
        .map_err(bad)?;
    budget
        .check(brick_visits.saturating_mul(16), || format!("binning {} triangles into bricks", mesh.triangles.len()))
        .map_err(bad)?;

    let mut table = MaterialTable::default();
    let mut ids = Vec::with_capacity(mesh.materials.len());
    for m in &mesh.materials {
        ids.push(table.intern(m.material).unwrap_or(0));
    }
    let textured = !mesh.uvs.is_empty() && mesh.materials.iter().any(|m| m.texture.is_some());
    let mut used: Vec<u32> = mesh.triangle_materials.clone();
    used.sort_unstable();
    used.dedup();
    let varies = textured || used.len() > 1;
    let shading = Shading { mesh, ids, varies };

    // 1. (brick, triangle) pairs in brick Morton order.
    let last_brick = bricks_per_axis - 1;
    let mut pairs: Vec<(u64, u32)> = prepared
        .par_iter()
        .enumerate()
        .fold(Vec::new, |mut out, (t, p)| {
            p.for_each_cell(b as f32, UVec3::ZERO, last_brick, |c| out.push((morton::encode(c.x, c.y, c.z), t as u32)));
            out
        })
        .reduce(Vec::new, |mut a, mut b| {
            if a.len() < b.len() {
                std::mem::swap(&mut a, &mut b);
            }
            a.extend(b);
            a
        });
    pairs.par_sort_unstable();

    // 3's column runs, when filling.
    let runs = if opts.solid {
        check_closed(mesh, &grid).map_err(bad)?;
        Some(column_runs(&prepared, &shading, extent, b, budget).map_err(bad)?)
    } else {
        None
    };

    // Bricks to visit: those with triangles (each with its run of pairs), and those the inside
    // runs cross.
    let pair_starts: Vec<(u64, usize, usize)> = pairs
        .chunk_by(|a, b| a.0 == b.0)
        .scan(0, |start, run| {
            let s = *start;
            *start += run.len();
            Some((run[0].0, s, *start))
        })
        .collect();
    let mut bricks: Vec<u64> = pair_starts.iter().map(|p| p.0).collect();
    let stats_bricks = bricks.len() as u64;
    if let Some(runs) = &runs {
        for (col, cr) in runs.iter().enumerate() {
            let (bx, by) = (col as u32 % bricks_per_axis.x, col as u32 / bricks_per_axis.x);
            let (mut k0, mut k1) = (u32::MAX, 0);
            for r in &cr.runs {
                k0 = k0.min(r.k0);
                k1 = k1.max(r.k1);
            }
            if k0 < k1 {
                for bz in k0 / b..=(k1 - 1) / b {
                    bricks.push(morton::encode(bx, by, bz));
                }
            }
        }
        bricks.par_sort_unstable();
        bricks.dedup();
    }

    let surface = AtomicU64::new(0);
    let interior = AtomicU64::new(0);
    let shift = 3 * b.trailing_zeros();
    // Local Morton code -> linear index in the brick, once.
    let local: Vec<u32> = (0..u64::from(b).pow(3))
        .map(|c| {
            let [x, y, z] = morton::decode(c);
            x + b * (y + b * z)
        })
        .collect();
    let triangles_of = |code: u64| -> &[(u64, u32)] {
        match pair_starts.binary_search_by_key(&code, |p| p.0) {
            Ok(i) => &pairs[pair_starts[i].1..pair_starts[i].2],
            Err(_) => &[],
        }
    };
    // Each brick's voxels are packed into its subtree on the pool too; this thread only
    // stitches the subtrees (bit for bit the serial packer's buffer).
    let pack = budget.pack_options();
    let k = b.trailing_zeros();
    let local_mask = (1u64 << shift) - 1;
    let stream = bricks.chunks(BATCH).flat_map(|batch| {
        let done: Vec<Result<Option<(u64, svo::Subtree)>, svo::SvoError>> = batch
            .par_iter()
            .map_init(Scratch::new, |s, &code| {
                let origin = UVec3::from(morton::decode(code)) * b;
                let cell_hi = (origin + (b - 1)).min(extent - 1);
                for &(_, t) in triangles_of(code) {
                    let t = t as usize;
                    let p = &prepared[t];
                    let set = |cell: UVec3, s: &mut Scratch| {
                        let l = cell - origin;
                        let li = (l.x + b * (l.y + b * l.z)) as usize;
                        let (bary, d2) = if shading.varies { p.closest(cell.as_vec3() + 0.5) } else { (Vec3::X, 0.0) };
                        if s.count[li] == 0 {
                            s.touched.push(li as u32);
                        }
                        s.count[li] += 1;
                        s.sum[li] += shading.color(t, bary);
                        if d2 < s.best[li] {
                            s.best[li] = d2;
                            s.material[li] = shading.material(t);
                        }
                    };
                    match opts.coverage {
                        Coverage::Conservative => p.for_each_cell(1.0, origin, cell_hi, |c| set(c, s)),
                        Coverage::DominantAxisCentres => centres(p, origin, cell_hi, |c| set(c, s)),
                        Coverage::Vertices => {
                            for q in [p.v0, p.v0 + p.e[0], p.v0 + p.e[1]] {
                                let c = q.floor().max(Vec3::ZERO).as_uvec3().min(extent - 1);
                                if c.cmpge(origin).all() && c.cmple(cell_hi).all() {
                                    set(c, s);
                                }
                            }
                        }
                    }
                }
                let mut out: Vec<(u64, Voxel)> = Vec::new();
                let voxel_at = |s: &Scratch, li: usize| {
                    let c = s.sum[li] / s.count[li] as f32;
                    Voxel { color: c.to_array().map(linear_to_srgb), material: s.material[li] }
                };
                surface.fetch_add(s.touched.len() as u64, Ordering::Relaxed);
                // With the fill, the inside voxels of the brick's columns that no triangle set,
                // marked in `count` with u32::MAX and listed with their colour.
                let mut inside: Vec<(u32, Voxel)> = Vec::new();
                if let Some(runs) = &runs {
                    let cr = &runs[(origin.x / b + origin.y / b * bricks_per_axis.x) as usize];
                    for ly in 0..b {
                        for lx in 0..b {
                            let col = (lx + ly * b) as usize;
                            for r in &cr.runs[cr.offsets[col] as usize..cr.offsets[col + 1] as usize] {
                                for z in r.k0.max(origin.z)..r.k1.min(origin.z + b) {
                                    let li = lx + b * (ly + b * (z - origin.z));
                                    if s.count[li as usize] == 0 {
                                        inside.push((li, r.voxel));
                                        s.count[li as usize] = u32::MAX;
                                    }
                                }
                            }
                        }
                    }
                    interior.fetch_add(inside.len() as u64, Ordering::Relaxed);
                }
                if inside.is_empty() {
                    // Surface voxels only: sort the few set ones into Morton order.
                    let mut codes: Vec<(u64, u32)> =
                        s.touched.iter().map(|&li| (morton::encode(li % b, (li / b) % b, li / (b * b)), li)).collect();
                    codes.sort_unstable();
                    out.extend(codes.iter().map(|&(m, li)| ((code << shift) | m, voxel_at(s, li as usize))));
                } else {
                    // Many voxels: walk the brick in Morton order.
                    inside.sort_unstable_by_key(|x| x.0);
                    for (m, &li) in local.iter().enumerate() {
                        let v = match s.count[li as usize] {
                            0 => continue,
                            u32::MAX => inside[inside.binary_search_by_key(&li, |x| x.0).expect("marked inside")].1,
                            _ => voxel_at(s, li as usize),
                        };
                        out.push(((code << shift) | m as u64, v));
                    }
                    for &(li, _) in &inside {
                        s.count[li as usize] = 0;
                    }
                }
                for &li in &s.touched {
                    let li = li as usize;
                    s.count[li] = 0;
                    s.sum[li] = Vec3::ZERO;
                    s.best[li] = f32::INFINITY;
                }
                s.touched.clear();
                let sub = PackedOctree::subtree(k, out.iter().map(|&(c, v)| (c & local_mask, v)), pack)?;
                Ok(sub.map(|t| (code, t)))
            })
            .collect();
        done
    });
    // The first error stops the stream and is the build's.
    let octree = PackedOctree::try_from_subtrees(depth, k, stream.filter_map(Result::transpose), pack);
    let octree = octree.map_err(|e| match e {
        svo::SvoError::OverBudget { .. } => {
            bad(format!("{e} (--max-memory sets the budget; the default is 3/4 of the available memory)"))
        }
        e => e.into(),
    })?;
    let inside_centres =
        runs.as_ref().map_or(0, |r| r.iter().flat_map(|c| &c.runs).map(|r| u64::from(r.k1 - r.k0)).sum());
    let stats = VoxelizeStats {
        inside_centres,
        triangles: mesh.triangles.len() as u64,
        surface_voxels: surface.into_inner(),
        interior_voxels: interior.into_inner(),
        bricks: stats_bricks,
    };
    Ok((Scene { name, octree, extent, materials: table }, stats))
}

/// [`Coverage::DominantAxisCentres`]: the voxels whose centre line along the dominant axis
/// crosses the triangle, at the voxel the crossing falls in.
fn centres(p: &Prepared, cell_lo: UVec3, cell_hi: UVec3, mut f: impl FnMut(UVec3)) {
    let w = p.w;
    let (u, v) = ((w + 1) % 3, (w + 2) % 3);
    if p.n[w] == 0.0 {
        return;
    }
    let a = [Vec2::ZERO, Vec2::new(p.e[0][u], p.e[0][v]), Vec2::new(p.e[1][u], p.e[1][v])];
    let first = p.lo.floor().max(cell_lo.as_vec3()).as_uvec3();
    let last = p.hi.floor().min(cell_hi.as_vec3()).as_uvec3();
    if first.cmpgt(last).any() {
        return;
    }
    let cross = |o: Vec2, a: Vec2, b: Vec2| (a - o).perp_dot(b - o);
    let area = cross(a[0], a[1], a[2]);
    for iu in first[u]..=last[u] {
        for iv in first[v]..=last[v] {
            let q = Vec2::new(iu as f32 + 0.5 - p.v0[u], iv as f32 + 0.5 - p.v0[v]);
            let (w0, w1, w2) = (cross(a[1], a[2], q), cross(a[2], a[0], q), cross(a[0], a[1], q));
            let inside =
                if area > 0.0 { w0 >= 0.0 && w1 >= 0.0 && w2 >= 0.0 } else { w0 <= 0.0 && w1 <= 0.0 && w2 <= 0.0 };
            if !inside {
                continue;
            }
            let zw = p.v0[w] - (p.n[u] * q.x + p.n[v] * q.y) / p.n[w];
            let k = zw.floor();
            if k < cell_lo[w] as f32 || k > cell_hi[w] as f32 {
                continue;
            }
            let mut c = UVec3::ZERO;
            c[u] = iu;
            c[v] = iv;
            c[w] = k as u32;
            f(c);
        }
    }
}

/// Whether the mesh is closed: with positions welded where equal, every edge used once in each
/// direction (as many times forward as back).
fn check_closed(mesh: &Mesh, grid: &[Vec3]) -> Result<(), String> {
    use std::collections::HashMap;
    let mut weld: HashMap<[u32; 3], u32> = HashMap::with_capacity(grid.len());
    let ids: Vec<u32> = grid
        .iter()
        .map(|p| {
            let n = weld.len() as u32;
            *weld.entry(p.to_array().map(f32::to_bits)).or_insert(n)
        })
        .collect();
    let mut edges: HashMap<(u32, u32), i64> = HashMap::with_capacity(mesh.triangles.len() * 3);
    for t in &mesh.triangles {
        let v = t.map(|i| ids[i as usize]);
        if v[0] == v[1] || v[1] == v[2] || v[0] == v[2] {
            continue;
        }
        for (a, b) in [(v[0], v[1]), (v[1], v[2]), (v[2], v[0])] {
            let (key, d) = if a < b { ((a, b), 1) } else { ((b, a), -1) };
            *edges.entry(key).or_insert(0) += d;
        }
    }
    let open = edges.values().filter(|&&d| d != 0).count();
    if open > 0 {
        return Err(format!(
            "is not a closed, consistently oriented mesh ({open} edges have no opposite edge), so it has no inside to fill; voxelize its surface (without --solid)"
        ));
    }
    Ok(())
}

/// The inside runs of every column, brick column by brick column: the winding number along the
/// z line through each voxel centre (nudged off the grid by an irrational fraction, so that it
/// does not pass exactly through the mesh's vertices or edges, which sit on grid planes when
/// they lie on the bounding box), and the voxels whose centre has a non-zero winding.
fn column_runs(
    prepared: &[Prepared],
    shading: &Shading,
    extent: UVec3,
    b: u32,
    budget: &Budget,
) -> Result<Vec<ColumnRuns>, String> {
    let per = (extent + (b - 1)) / b;
    let columns = u64::from(per.x) * u64::from(per.y);
    budget.check(columns * u64::from(b * b) * 4 * 4, || "the solid fill's column runs".into())?;
    // (brick column, triangle) pairs by the triangles' xy bounds; vertical triangles cross no
    // column.
    let mut pairs: Vec<(u32, u32)> = prepared
        .par_iter()
        .enumerate()
        .fold(Vec::new, |mut out, (t, p)| {
            if p.n.z != 0.0 {
                let lo = (p.lo / b as f32).floor().max(Vec3::ZERO).as_uvec3();
                let hi = (p.hi / b as f32).floor().as_uvec3().min(per - 1);
                for by in lo.y..=hi.y {
                    for bx in lo.x..=hi.x {
                        out.push((bx + by * per.x, t as u32));
                    }
                }
            }
            out
        })
        .reduce(Vec::new, |mut a, b| {
            a.extend(b);
            a
        });
    pairs.par_sort_unstable();
    const NUDGE: DVec2 = DVec2::new(0.318_309_886_183_790_7e-3, 0.577_215_664_901_532_9e-3);
    let runs = (0..columns as u32)
        .into_par_iter()
        .map(|col| {
            let start = pairs.partition_point(|p| p.0 < col);
            let end = pairs.partition_point(|p| p.0 <= col);
            let (bx, by) = (col % per.x, col / per.x);
            let mut offsets = Vec::with_capacity((b * b + 1) as usize);
            let mut runs = Vec::new();
            let mut crossings: Vec<(f64, i32, u32)> = Vec::new();
            offsets.push(0);
            for ly in 0..b {
                for lx in 0..b {
                    let (x, y) = (bx * b + lx, by * b + ly);
                    crossings.clear();
                    let q = DVec2::new(f64::from(x) + 0.5, f64::from(y) + 0.5) + NUDGE;
                    if x < extent.x && y < extent.y {
                        for &(_, t) in &pairs[start..end] {
                            if let Some(c) = crossing(&prepared[t as usize], q) {
                                crossings.push((c.0, c.1, t));
                            }
                        }
                    }
                    crossings.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
                    let mut winding = 0;
                    let mut entry = (0.0, 0);
                    for &(z, d, t) in &crossings {
                        let was = winding;
                        winding += d;
                        if was == 0 && winding != 0 {
                            entry = (z, t);
                        } else if was != 0 && winding == 0 {
                            let k0 = (entry.0 - 0.5).ceil().max(0.0) as u32;
                            let k1 = ((z - 0.5).floor() + 1.0).clamp(0.0, f64::from(extent.z)) as u32;
                            if k0 < k1 {
                                let p = &prepared[entry.1 as usize];
                                let at = Vec3::new(q.x as f32, q.y as f32, entry.0 as f32);
                                let (bary, _) = p.closest(at);
                                let c = shading.color(entry.1 as usize, bary);
                                let voxel = Voxel {
                                    color: c.to_array().map(linear_to_srgb),
                                    material: shading.material(entry.1 as usize),
                                };
                                runs.push(Run { k0, k1, voxel });
                            }
                        }
                    }
                    offsets.push(runs.len() as u32);
                }
            }
            ColumnRuns { offsets, runs }
        })
        .collect();
    Ok(runs)
}

/// Where the z line through `q` crosses the triangle, and the sign of the crossing (the
/// triangle's normal's z), in `f64`.
fn crossing(p: &Prepared, q: DVec2) -> Option<(f64, i32)> {
    let v0 = p.v0.as_dvec3();
    let a = DVec2::new(v0.x, v0.y);
    let b = a + DVec2::new(f64::from(p.e[0].x), f64::from(p.e[0].y));
    let c = a + DVec2::new(f64::from(p.e[1].x), f64::from(p.e[1].y));
    let w0 = (c - b).perp_dot(q - b);
    let w1 = (a - c).perp_dot(q - c);
    let w2 = (b - a).perp_dot(q - a);
    let area = w0 + w1 + w2;
    if area == 0.0 {
        return None;
    }
    let inside = if area > 0.0 { w0 >= 0.0 && w1 >= 0.0 && w2 >= 0.0 } else { w0 <= 0.0 && w1 <= 0.0 && w2 <= 0.0 };
    if !inside {
        return None;
    }
    let (l1, l2) = (w1 / area, w2 / area);
    let z = v0.z + l1 * f64::from(p.e[0].z) + l2 * f64::from(p.e[1].z);
    Some((z, if area > 0.0 { 1 } else { -1 }))
}
