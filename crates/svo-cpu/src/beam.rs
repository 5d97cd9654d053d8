//! The beam pre-pass: for a tile of pixels, a distance before which no voxel lies inside the
//! tile's frustum, so the tile's primary rays can start there instead of at the scene's
//! boundary; and tiles whose frustum touches no voxel at all skip traversal entirely.
//!
//! The bound is found by a branch-and-bound descent of the octree: non-empty cells whose box
//! the frustum (four planes through the eye and the tile's corner rays) may touch, nearest first,
//! down to `stop_level`; the answer is the smallest distance from the eye to such a cell's box.
//! Every voxel a tile ray can hit lies in one of those cells, and a unit ray reaches a point no
//! sooner than its distance from the eye, so the bound is conservative.

use glam::Vec3;
use svo::PackedOctree;
use svo::format::{CELLS_PER_GRID, TYPE_EMPTY, cell_type, is_voxel, octant_cell};
use svo_scene::CameraBasis;

/// The frustum of a tile: the eye and the inward normals of its four side planes.
pub(crate) struct Frustum {
    eye: Vec3,
    planes: [Vec3; 4],
}

impl Frustum {
    /// From the eye and the directions through the tile's four corners, in order around it.
    pub(crate) fn new(eye: Vec3, corners: [Vec3; 4]) -> Self {
        let centre = corners.iter().copied().sum::<Vec3>();
        let mut planes = [Vec3::ZERO; 4];
        for i in 0..4 {
            let n = corners[i].cross(corners[(i + 1) % 4]);
            planes[i] = if n.dot(centre) < 0.0 { -n } else { n };
        }
        Frustum { eye, planes }
    }

    /// The frustum of the pixel rectangle `[x0, x1) x [y0, y1)` of a camera: through its corners,
    /// so it holds every ray through the rectangle, jittered ones included.
    pub(crate) fn of_tile(basis: &CameraBasis, x0: u32, y0: u32, x1: u32, y1: u32) -> Self {
        let corner = |x: u32, y: u32| basis.ray_at(x as f32, y as f32).dir;
        Frustum::new(basis.eye(), [corner(x0, y0), corner(x1, y0), corner(x1, y1), corner(x0, y1)])
    }

    /// Whether the box `[lo, hi]` lies wholly outside one of the side planes (then the frustum
    /// misses it; the converse is not exact, which only makes the bound looser).
    fn misses(&self, lo: Vec3, hi: Vec3) -> bool {
        self.planes.iter().any(|n| {
            let far_corner = Vec3::select(n.cmpge(Vec3::ZERO), hi, lo);
            n.dot(far_corner - self.eye) < 0.0
        })
    }

    /// Distance from the eye to the box (0 inside it).
    fn distance(&self, lo: Vec3, hi: Vec3) -> f32 {
        (lo - self.eye).max(self.eye - hi).max(Vec3::ZERO).length()
    }
}

/// Where the rays through the pixel rectangle `[x0, x1) x [y0, y1)` may start: a voxel before the
/// nearest voxel box in its frustum (the margin keeps the start clear of rounding in the
/// fixed-point entry), or `None` when they cannot hit anything. The descent goes down to single
/// voxels: the tightest bound measured fastest (stopping at cells of 2 or 4 voxels gave looser
/// starts that cost more than the shorter descent saved).
pub(crate) fn tile_bound(oct: &PackedOctree, basis: &CameraBasis, x0: u32, y0: u32, x1: u32, y1: u32) -> Option<f32> {
    tile_start(oct, &Frustum::of_tile(basis, x0, y0, x1, y1), oct.depth()).map(|t| (t - 1.0).max(0.0))
}

/// The distance before which no voxel lies in the frustum, or `None` when the frustum touches
/// no non-empty cell (no ray of the tile hits anything).
pub(crate) fn tile_start(oct: &PackedOctree, f: &Frustum, stop_level: u32) -> Option<f32> {
    let mut best = f32::INFINITY;
    let half = (oct.side() / 2) as f32;
    visit(oct, f, stop_level, 0, 0, Vec3::ZERO, half, &mut best);
    best.is_finite().then_some(best)
}

#[allow(clippy::too_many_arguments)]
fn visit(oct: &PackedOctree, f: &Frustum, stop: u32, grid: u32, level: u32, base: Vec3, half: f32, best: &mut f32) {
    let cells = oct.cells();
    let mut children: [(f32, u32, Vec3, bool); 8] = [(0.0, 0, Vec3::ZERO, false); 8];
    let mut n = 0;
    for o in 0..8u32 {
        // Past the end (cells taken on trust can point there): empty. The recursion stops at
        // `stop`, at most the leaf level, whatever the cells say.
        let cell = cells.get(grid as usize * CELLS_PER_GRID + octant_cell(o)).copied().unwrap_or(0);
        if cell_type(cell) == TYPE_EMPTY {
            continue;
        }
        let lo = base + Vec3::new((o & 1) as f32, (o >> 1 & 1) as f32, (o >> 2 & 1) as f32) * half;
        let hi = lo + Vec3::splat(half);
        if f.misses(lo, hi) {
            continue;
        }
        let d = f.distance(lo, hi);
        if d >= *best {
            continue;
        }
        if is_voxel(cell) || level + 1 >= stop {
            *best = d;
        } else {
            children[n] = (d, oct.child_grid(grid, o, cell), lo, true);
            n += 1;
        }
    }
    let children = &mut children[..n];
    children.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
    for &(d, child, lo, _) in children.iter() {
        if d < *best {
            visit(oct, f, stop, child, level + 1, lo, half / 2.0, best);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use svo::{Ray, Span};
    use svo_scene::{Camera, Orbit, SceneSpec};

    /// No primary ray of a tile hits anything before the tile's bound, and a tile with no bound
    /// has no hits at all: on scenes seen from outside, from close by, and from inside.
    #[test]
    fn the_bound_is_conservative() {
        let scene = svo_scene::load(&SceneSpec::Terrain { size: 64, seed: 3 }).unwrap();
        let cams = [
            Camera::orbit(scene.extent, Orbit::default()),
            Camera::orbit(scene.extent, Orbit { yaw_deg: 200.0, pitch_deg: 10.0, dist: 0.6 }),
            Camera { eye: Vec3::new(20.0, 30.0, 25.0), target: Vec3::new(40.0, 40.0, 5.0), up: Vec3::Z, fov_deg: 70.0 },
        ];
        let (w, h, tile) = (96u32, 64u32, 16u32);
        let (mut tiles_with_hits, mut empty_tiles) = (0, 0);
        for cam in cams {
            let b = cam.basis(w, h).unwrap();
            for ty in (0..h).step_by(tile as usize) {
                for tx in (0..w).step_by(tile as usize) {
                    let f = Frustum::of_tile(&b, tx, ty, tx + tile, ty + tile);
                    let start = tile_start(&scene.octree, &f, scene.octree.depth());
                    let mut any = false;
                    for y in ty..ty + tile {
                        for x in tx..tx + tile {
                            // The centre and corners of the pixel: all inside the frustum.
                            for (dx, dy) in [(0.5, 0.5), (0.0, 0.0), (1.0, 1.0), (0.999, 0.001)] {
                                let ray: Ray = b.ray_at(x as f32 + dx, y as f32 + dy);
                                if let Some(hit) = scene.octree.trace(&ray, Span::default()) {
                                    any = true;
                                    let s = start.expect("a tile with a hit has a bound");
                                    assert!(hit.t >= s, "hit at {} before the bound {s}", hit.t);
                                }
                            }
                        }
                    }
                    if any {
                        tiles_with_hits += 1;
                    } else if start.is_none() {
                        empty_tiles += 1;
                    }
                }
            }
        }
        assert!(tiles_with_hits > 10 && empty_tiles > 0, "{tiles_with_hits} tiles with hits, {empty_tiles} skipped");
    }
}
