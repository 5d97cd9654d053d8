//! Octree files opened without reading their cells ([`svo::file::open_deferred`]): every ray
//! walk on cells that lie stays in bounds and ends (no panic, no endless loop, no read outside
//! the mapping), the structure check still finds what is wrong, and what walks the whole tree
//! refuses cells that fail it. A valid file opened this way traces exactly as one checked first.

use std::path::{Path, PathBuf};
use svo::file::{self, FileMeta};
use svo::format::{CELLS_PER_GRID, PAYLOAD_MASK, TYPE_BRANCH, TYPE_FAR, TYPE_SHIFT, TYPE_VOXEL_BASE};
use svo::glam::Vec3;
use svo::{Kernel, PackOptions, PackedOctree, Ray, Span, Voxel};

/// xorshift64*: deterministic corruption and rays.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
    fn f32(&mut self) -> f32 {
        (self.next() >> 40) as f32 / (1u64 << 24) as f32
    }
}

const DEPTH: u32 = 6;

/// A scene with far pointers (a tiny near-offset limit forces them) and every walk's cases:
/// solid runs, holes, single voxels.
fn scene() -> PackedOctree {
    let side = 1u32 << DEPTH;
    let voxels = (0..side * side * side).filter_map(|i| {
        let (x, y, z) = (i % side, i / side % side, i / (side * side));
        let h = x.wrapping_mul(0x9e37_79b9) ^ y.wrapping_mul(0x85eb_ca6b) ^ z.wrapping_mul(0xc2b2_ae35);
        let solid = (x + 2 * z) % 17 < 3 || h % 29 == 0 || (y < 5 && x % 9 != 0);
        solid.then(|| ([x, y, z], Voxel::new([x as u8 * 4, y as u8 * 4, z as u8 * 4], (h % 3) as u8).unwrap()))
    });
    let opts = PackOptions { max_near_offset: 6, ..PackOptions::default() };
    let tree = PackedOctree::from_voxels(DEPTH, voxels, opts).unwrap();
    assert!(tree.far_pointer_count() > 0, "the scene exercises far pointers");
    tree
}

fn meta() -> FileMeta {
    FileMeta { extent: [64, 64, 64], materials: vec![[0.0; 5]], name: "untrusted".into() }
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("svo-untrusted-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn rays(rng: &mut Rng, n: usize) -> Vec<Ray> {
    let side = (1u32 << DEPTH) as f32;
    (0..n)
        .map(|_| {
            let o = Vec3::new(rng.f32(), rng.f32(), rng.f32()) * 2.0 * side - Vec3::splat(0.5 * side);
            let d = Vec3::new(rng.f32() - 0.5, rng.f32() - 0.5, rng.f32() - 0.5);
            // Axis-aligned and nearly so, as well as general directions.
            let d = match rng.below(4) {
                0 => Vec3::new(d.x, 0.0, 0.0),
                1 => Vec3::new(d.x, d.y * 1e-6, 0.0),
                _ => d,
            };
            Ray::new(o, if d.length() > 1e-6 { d.normalize() } else { Vec3::X })
        })
        .collect()
}

/// Every ray walk over `oct`, for `rays`; the scalar walk's hits (to compare a trusted walk
/// with a checked one). With `same`, every SIMD kernel must find the same hits (on valid cells;
/// on cells that lie, the kernels read what lies past the buffer differently, and only safety
/// is asked of them).
fn walk_everything(oct: &PackedOctree, rays: &[Ray], rng: &mut Rng, same: bool) -> Vec<Option<(u32, [u32; 3])>> {
    let mut hits = Vec::with_capacity(rays.len());
    for ray in rays {
        let hit = oct.trace(ray, Span::default());
        let _ = oct.trace_float(ray, Span::default());
        let _ = oct.trace_exit(ray, Span::default(), |_| true);
        let _ = oct.occluded(ray, Span::up_to(40.0));
        let _ = oct.trace_steps(ray, Span::default());
        hits.push(hit.map(|h| {
            (
                u32::from_le_bytes([h.voxel.color[0], h.voxel.color[1], h.voxel.color[2], h.voxel.material]),
                h.coord.to_array(),
            )
        }));
    }
    for kernel in Kernel::available() {
        let mut batch = vec![None; rays.len()];
        oct.trace_batch_using(kernel, rays, Span::default(), |i, h| batch[i] = Some(h.coord.to_array()));
        // Every kernel finds the scalar walk's hits, on any cells.
        let scalar: Vec<_> = hits.iter().map(|h| h.map(|(_, c)| c)).collect();
        if same {
            assert_eq!(batch, scalar, "kernel {} against the scalar walk", kernel.name());
        }
    }
    let side = 1u64 << DEPTH;
    for _ in 0..64 {
        let [x, y, z] = [0; 3].map(|_| rng.below(side + 2) as u32);
        let _ = oct.get(x, y, z);
        for level in 0..=DEPTH {
            let _ = oct.mip_at(x, y, z, level);
            let _ = oct.grid_at(x, y, z, level);
        }
    }
    let _ = oct.root_mip();
    let _ = oct.stats();
    hits
}

fn write_cells(path: &Path, good: &[u8], start: usize, cells: &[u32]) {
    let mut b = good.to_vec();
    for (i, c) in cells.iter().enumerate() {
        b[start + 4 * i..start + 4 * i + 4].copy_from_slice(&c.to_le_bytes());
    }
    std::fs::write(path, b).unwrap();
}

/// A valid file opened on trust traces as the checked one, and passes the check afterwards.
#[test]
fn a_valid_file_opened_on_trust_traces_as_when_checked() {
    let d = scratch("valid");
    let path = d.join("good.svo");
    let tree = scene();
    file::write(&path, &tree, &meta()).unwrap();
    let trusted = file::open_deferred(&path).unwrap();
    assert!(!trusted.octree.is_checked());
    assert_eq!(trusted.octree.stats().far_blocks, None, "far blocks are unknown before the check");
    assert_eq!(trusted.octree.voxel_count(), tree.voxel_count());
    let mut rng = Rng(7);
    let rays = rays(&mut rng, 2000);
    let a = walk_everything(&trusted.octree, &rays, &mut Rng(1), true);
    let b = walk_everything(&tree, &rays, &mut Rng(1), true);
    assert_eq!(a, b);
    let hit = a.iter().filter(|h| h.is_some()).count();
    assert!(hit > 300, "the rays hit the scene: {hit} of 2000");
    trusted.check().unwrap();
    assert!(trusted.octree.is_checked());
    assert_eq!(trusted.octree.stats(), tree.stats());
    assert_eq!(trusted.octree.voxels(), tree.voxels());
    std::fs::remove_dir_all(&d).ok();
}

/// Cells that lie in every way the format allows (branches to themselves, to the last grid,
/// past the end, far pointers to anything, branches at the leaf level, voxels above it, random
/// words, whole grids of branches): every walk ends, in bounds; the check names the problem;
/// what walks the whole tree refuses them.
#[test]
fn lying_cells_never_crash_a_walk_and_fail_the_check() {
    let d = scratch("lies");
    let good_path = d.join("good.svo");
    let tree = scene();
    file::write(&good_path, &tree, &meta()).unwrap();
    let good = std::fs::read(&good_path).unwrap();
    let start = u32::from_le_bytes(good[20..24].try_into().unwrap()) as usize;
    let cells = tree.cells().to_vec();
    let n = cells.len() as u64;
    let grids = n / CELLS_PER_GRID as u64;
    let path = d.join("bad.svo");
    let mut rng = Rng(0x5eed);
    let ray_set = rays(&mut rng, 300);
    let (mut refused, mut trials) = (0, 0);
    for trial in 0..120u32 {
        let mut bad = cells.clone();
        let lies = 1 + rng.below(6);
        for _ in 0..lies {
            let grid = rng.below(grids);
            let at = (grid * CELLS_PER_GRID as u64 + 1 + rng.below(8)) as usize;
            let payload = |rng: &mut Rng| match rng.below(5) {
                0 => 0,
                1 => (grids - grid - 1) as u32 & PAYLOAD_MASK,
                2 => (grids - grid) as u32 & PAYLOAD_MASK,
                3 => PAYLOAD_MASK,
                _ => rng.next() as u32 & PAYLOAD_MASK,
            };
            bad[at] = match rng.below(6) {
                0 => TYPE_BRANCH << TYPE_SHIFT | payload(&mut rng),
                1 => TYPE_FAR << TYPE_SHIFT | payload(&mut rng),
                2 => (TYPE_VOXEL_BASE + rng.below(200) as u32) << TYPE_SHIFT | rng.next() as u32 & PAYLOAD_MASK,
                3 => rng.next() as u32,
                // A far block's slot (or any cell) made a grid index past the end.
                4 => (n + rng.below(1 << 30)) as u32,
                _ => {
                    // A whole grid of branches to itself: the deepest, widest lie.
                    let base = grid as usize * CELLS_PER_GRID;
                    for c in &mut bad[base + 1..base + CELLS_PER_GRID] {
                        *c = TYPE_BRANCH << TYPE_SHIFT;
                    }
                    TYPE_BRANCH << TYPE_SHIFT
                }
            };
        }
        if trial == 0 {
            // Every cell a branch to its own grid.
            bad.iter_mut().for_each(|c| *c = TYPE_BRANCH << TYPE_SHIFT);
        }
        write_cells(&path, &good, start, &bad);
        let opened = file::open_deferred(&path).unwrap();
        walk_everything(&opened.octree, &ray_set, &mut rng, false);
        trials += 1;
        match opened.check() {
            Ok(()) => assert!(opened.octree.is_checked()),
            Err(e) => {
                refused += 1;
                let e = e.to_string();
                assert!(e.contains("not a valid octree") || e.contains("header says"), "{e}");
                assert!(!opened.octree.is_checked());
                assert!(opened.octree.voxels().is_empty(), "no voxels are listed from cells that fail");
                let mut visited = 0;
                opened.octree.for_each_voxel(|_, _, _| visited += 1);
                assert_eq!(visited, 0);
                assert!(opened.octree.to_dag(PackOptions::default()).is_err());
                assert!(opened.octree.tree_size().is_err());
                let copy = d.join("copy.svo");
                assert!(file::write(&copy, &opened.octree, &meta()).is_err(), "a file is not written from them");
                assert!(!copy.exists());
                // The outcome is kept: asked again, the same.
                assert_eq!(opened.check().unwrap_err().to_string(), e);
            }
        }
    }
    assert!(refused * 10 >= trials * 9, "most lies are structural: {refused} of {trials} refused");
    std::fs::remove_dir_all(&d).ok();
}

/// Skip codes that lie (any bits in empty cells' payloads, in a file whose structure is sound):
/// the check accepts them (no code can make a walk loop or read outside the cells, only skip
/// voxels), every walk ends, every kernel reads them as the scalar walk does, and a file holding
/// the true codes (`with_skips`) traces the voxels as one without.
#[test]
fn skip_codes_of_any_value_are_safe_to_walk() {
    let d = scratch("skips");
    let tree = scene();
    let cells = tree.cells().to_vec();
    let mut rng = Rng(0x5c1b);
    let ray_set = rays(&mut rng, 400);
    let plain = walk_everything(&tree, &ray_set, &mut Rng(3), true);
    // The true codes, written to a file and opened on trust: the same voxels hit.
    let skipped = tree.clone().with_skips();
    assert_ne!(skipped.cells(), tree.cells(), "the scene has empty space to skip");
    let path = d.join("skipped.svo");
    file::write(&path, &skipped, &meta()).unwrap();
    let opened = file::open_deferred(&path).unwrap();
    opened.check().unwrap();
    let true_codes = walk_everything(&opened.octree, &ray_set, &mut Rng(3), true);
    let differ = plain.iter().zip(&true_codes).filter(|(a, b)| a != b).count();
    assert!(differ <= 4, "true skips changed {differ} of {} hits", ray_set.len());
    for trial in 0..8u64 {
        let mut lying = cells.clone();
        let mut rng = Rng(trial + 11);
        // The empty octant cells (those the true codes changed: a far block's slots are not
        // cells, and may look empty), half of them given random codes.
        for (c, &s) in lying.iter_mut().zip(skipped.cells()) {
            if s != *c && rng.below(2) == 0 {
                *c = rng.next() as u32 & PAYLOAD_MASK;
            }
        }
        let lies = PackedOctree::from_cells(DEPTH, lying).expect("skip codes of any value pass the check");
        walk_everything(&lies, &ray_set, &mut rng, true);
    }
    std::fs::remove_dir_all(&d).ok();
}
