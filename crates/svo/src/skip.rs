//! Empty-space skips: the codes in empty cells' payloads that let a walk leave many cells at once.
//!
//! An octree walk leaves one cell per step, and a ray approaching a surface that no coarse cell
//! boundary lines up with passes through ever smaller empty cells on the way (a face at
//! `x = 81` is reached from `x = 128` through cells of 32, 8, 4, 2 and 1 voxels). An empty
//! cell's payload holds, for each of the eight direction octants a ray can travel in, a code
//! ([`skip_code`](crate::format::skip_code), [`skip_voxels`]): how far past the cell's far faces
//! (as the ray runs) the box from the cell holds no voxel. The walk then leaves that box instead
//! of the cell, in one step, and the pop and descent that follow find the cell it lands in as
//! after any step: the same hits in fewer steps (`crates/svo/tests/traversal.rs`).
//!
//! [`PackedOctree::with_skips`] writes the codes of every empty cell of a plain octree held in
//! memory, from a summed-volume table of which cells of a grid of at most 128 a side hold a
//! voxel: a box's test is eight reads. Up to depth 7 that grid is the voxels themselves and every
//! code the largest true one; deeper, a box counts as full when a coarse cell it touches holds a
//! voxel, so codes are true but may be shorter than they could be. Codes are a property of a
//! cell's place in the whole tree, so the shared-subtree form (where one grid stands in many
//! places) carries none: its builders write zeros, and [`PackedOctree::to_dag`] clears them.

use crate::format::{SKIP_BITS, TYPE_EMPTY, cell_type, skip_voxels};
use crate::packed::{Octant, PackedOctree, ROOT, walk_octants};
use rayon::prelude::*;
use std::sync::atomic::{AtomicU32, Ordering::Relaxed};

/// The largest skip code.
const MAX_CODE: u32 = (1 << SKIP_BITS) - 1;

/// Grids of one level past which the subtrees below them are visited in parallel.
const PARALLEL_ROOTS: usize = 64;

/// An axis-aligned box of voxels, `[lo, hi)`.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Region {
    lo: [i64; 3],
    hi: [i64; 3],
}

impl Region {
    /// The cube of the octant cell `o` of an octree of `depth`.
    fn of(o: &Octant, depth: u32) -> Region {
        let (lo, side) = (o.corner.map(i64::from), 1i64 << (depth - 1 - o.level));
        Region { lo, hi: lo.map(|c| c + side) }
    }

    /// This cell stretched `by` voxels past its far faces in direction octant `m` (bit `a` set:
    /// towards `-a`), clipped to the cube of side `side`.
    fn stretched(&self, m: u32, by: i64, side: i64) -> Region {
        let mut r = *self;
        for a in 0..3 {
            if m >> a & 1 == 1 {
                r.lo[a] = (r.lo[a] - by).max(0);
            } else {
                r.hi[a] = (r.hi[a] + by).min(side);
            }
        }
        r
    }
}

/// Which cells of a grid over the cube hold a voxel, as a summed-volume table (a box's count in
/// eight reads): the voxels themselves up to depth [`Occupancy::MAX_LEVEL`], deeper a coarser
/// grid of that many levels (at most 129^3 sums, 8.6 MB).
struct Occupancy {
    /// Voxels per cell of the grid: `1 << shift` a side.
    shift: u32,
    /// Sums a side: the grid's cells a side, plus one.
    m: usize,
    /// `sums[(z * m + y) * m + x]`: occupied cells below `(x, y, z)` on every axis.
    sums: Vec<u32>,
}

impl Occupancy {
    const MAX_LEVEL: u32 = 7;

    fn of(cells: &[u32], depth: u32) -> Occupancy {
        let level = depth.min(Self::MAX_LEVEL);
        let m = (1usize << level) + 1;
        let mut sums = vec![0u32; m * m * m];
        // Mark the non-empty cells of `level`, then sum along each axis in turn.
        let shift = depth - level;
        walk_octants(
            depth,
            ROOT,
            |i| cells[i],
            |o| {
                if o.level + 1 < level {
                    return true;
                }
                if cell_type(o.cell) != TYPE_EMPTY {
                    let c = o.corner.map(|v| (v >> shift) as usize + 1);
                    sums[(c[2] * m + c[1]) * m + c[0]] = 1;
                }
                false
            },
        );
        for stride in [1, m, m * m] {
            for i in 0..sums.len() {
                if i / stride % m > 0 {
                    sums[i] += sums[i - stride];
                }
            }
        }
        Occupancy { shift, m, sums }
    }

    /// Whether `region` (inside the cube) may hold a voxel: a cell of the grid it touches does.
    fn may_hold(&self, region: &Region) -> bool {
        let round = (1i64 << self.shift) - 1;
        let lo = region.lo.map(|v| (v >> self.shift) as usize);
        let hi = region.hi.map(|v| ((v + round) >> self.shift) as usize);
        let at = |x: usize, y: usize, z: usize| i64::from(self.sums[(z * self.m + y) * self.m + x]);
        let count =
            at(hi[0], hi[1], hi[2]) - at(lo[0], hi[1], hi[2]) - at(hi[0], lo[1], hi[2]) - at(hi[0], hi[1], lo[2])
                + at(lo[0], lo[1], hi[2])
                + at(lo[0], hi[1], lo[2])
                + at(hi[0], lo[1], lo[2])
                - at(lo[0], lo[1], lo[2]);
        count > 0
    }

    /// The payload of the empty cell `cell` in a cube of side `side`: its eight codes, each the
    /// largest whose box holds no voxel by this table, and short of the side (a longer skip
    /// could only leave the cube, which a skip to its face does as well).
    fn payload(&self, cell: Region, side: i64) -> u32 {
        let empty = |m: u32, code: u32| {
            let by = i64::from(skip_voxels(code));
            by < side && !self.may_hold(&cell.stretched(m, by, side))
        };
        (0..8u32).fold(0, |payload, m| {
            // Most cells lie beside a voxel in most directions: code 1 first, then a binary
            // search (a longer box holds what a shorter one holds).
            let code = if !empty(m, 1) {
                0
            } else {
                let (mut good, mut bad) = (1, MAX_CODE + 1);
                while bad - good > 1 {
                    let mid = (good + bad) / 2;
                    if empty(m, mid) { good = mid } else { bad = mid }
                }
                good
            };
            payload | code << (SKIP_BITS * m)
        })
    }
}

/// Gives the empty octant cell `o` its codes, in place. Parallel walks write only the empty
/// cells of their own subtrees (the plain form is a tree), so no two touch one cell, and no list
/// of changes as long as the tree is kept.
fn write_codes(cells: &[AtomicU32], depth: u32, occupancy: &Occupancy, o: &Octant) {
    if cell_type(o.cell) == TYPE_EMPTY {
        cells[o.index].store(occupancy.payload(Region::of(o, depth), 1i64 << depth), Relaxed);
    }
}

/// `cells` as atomics, for the parallel visits' reads and writes in place.
fn as_atomic(cells: &mut [u32]) -> &[AtomicU32] {
    const _: () = assert!(align_of::<AtomicU32>() == align_of::<u32>() && size_of::<AtomicU32>() == size_of::<u32>());
    // SAFETY: the two types have the same size and alignment (asserted above) and every bit
    // pattern is valid for both; the exclusive borrow leaves the atomics the only access to the
    // cells while they live.
    unsafe { &*(cells as *mut [u32] as *const [AtomicU32]) }
}

impl PackedOctree {
    /// The same octree with the skip codes of every empty cell written (`crate::skip`): the walks
    /// find the same hits in fewer steps. Only a plain octree held in memory takes them; a shared
    /// or mapped one (whose cells a file holds) is returned as it is. Its cells are checked
    /// first, as before any pass over the whole tree; cells that fail are left as they are.
    pub fn with_skips(mut self) -> PackedOctree {
        if self.is_shared() || self.check().is_err() {
            return self;
        }
        let depth = self.depth();
        let Some(cells) = self.owned_cells_mut() else { return self };
        let occupancy = Occupancy::of(cells, depth);
        let cells = as_atomic(cells);
        let read = |i: usize| cells.get(i).map_or(0, |c| c.load(Relaxed));
        // The top levels grid by grid, until there are enough subtrees to share out; then those
        // in parallel, each depth first. (The table was made first: the codes change no type.)
        let mut frontier = vec![ROOT];
        while frontier.len() < PARALLEL_ROOTS && !frontier.is_empty() {
            let mut next = Vec::new();
            for &grid in &frontier {
                walk_octants(depth, grid, read, |o| {
                    write_codes(cells, depth, &occupancy, o);
                    next.extend(o.child);
                    false
                });
            }
            frontier = next;
        }
        frontier.into_par_iter().for_each(|grid| {
            walk_octants(depth, grid, read, |o| {
                write_codes(cells, depth, &occupancy, o);
                true
            })
        });
        self
    }
}

impl PackedOctree {
    /// The empty octant cells of a plain octree and how many carry skip codes (`svoray info`
    /// says whether an octree file was written with them); `None` for the shared form, which
    /// carries none, or cells that fail the check.
    pub fn skip_counts(&self) -> Option<(u64, u64)> {
        if self.is_shared() || self.check().is_err() {
            return None;
        }
        let (mut empty, mut coded) = (0u64, 0u64);
        walk_octants(
            self.depth(),
            ROOT,
            |i| self.cell(i),
            |o| {
                if cell_type(o.cell) == TYPE_EMPTY {
                    empty += 1;
                    coded += u64::from(o.cell != 0);
                }
                true
            },
        );
        Some((empty, coded))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Voxel;
    use crate::format::skip_code;
    use crate::reference::DenseGrid;
    use crate::test_rng::Rng;

    /// Whether the dense grid has a voxel in `r`.
    fn dense_holds(dense: &DenseGrid, r: &Region) -> bool {
        (r.lo[2]..r.hi[2]).any(|z| {
            (r.lo[1]..r.hi[1]).any(|y| (r.lo[0]..r.hi[0]).any(|x| dense.get(x as u32, y as u32, z as u32).is_some()))
        })
    }

    /// Every empty cell of `oct` and its cube, depth first.
    fn empty_cells(oct: &PackedOctree) -> Vec<(u32, Region)> {
        let mut out = Vec::new();
        walk_octants(
            oct.depth(),
            ROOT,
            |i| oct.cells()[i],
            |o| {
                if cell_type(o.cell) == TYPE_EMPTY {
                    out.push((o.cell, Region::of(o, oct.depth())));
                }
                true
            },
        );
        out
    }

    /// Every code is true (its box holds no voxel of the dense grid) and, up to depth 7 where
    /// the table is exact, the largest true one below the cube's side; deeper, codes are true
    /// and the coarse table still finds long skips in open space.
    #[test]
    fn codes_are_true_and_as_long_as_they_can_be() {
        let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
        for (depth, count) in [(3, 6), (5, 40), (6, 300), (8, 200)] {
            let side = 1u32 << depth;
            let mut voxels: Vec<([u32; 3], Voxel)> = Vec::new();
            // A few clusters, so that some cells have long empty boxes and some short ones.
            for _ in 0..count {
                let p = [0; 3].map(|_| (rng.next() % u64::from(side)) as u32);
                voxels.push((p, Voxel::rgb(200, 100, 50)));
            }
            voxels.sort_by_key(|(p, _)| *p);
            voxels.dedup_by_key(|(p, _)| *p);
            let mut dense = DenseGrid::new(depth);
            for &([x, y, z], v) in &voxels {
                dense.set(x, y, z, Some(v));
            }
            let plain = PackedOctree::from_voxels(depth, voxels.iter().copied(), Default::default()).unwrap();
            let skipped = plain.clone().with_skips();
            skipped.validate().unwrap();
            assert_eq!(skipped.voxel_count(), plain.voxel_count());
            let (mut long, mut total) = (0, 0);
            for (cell, region) in empty_cells(&skipped) {
                for m in 0..8u32 {
                    let code = skip_code(cell, m);
                    let by = i64::from(skip_voxels(code));
                    assert!(by < i64::from(side), "depth {depth}: a skip of {by} in a cube of {side}");
                    let stretched = region.stretched(m, by, i64::from(side));
                    assert!(!dense_holds(&dense, &stretched), "depth {depth}: {region:?} octant {m} code {code}");
                    let longer = skip_voxels(code + 1).into();
                    if depth <= Occupancy::MAX_LEVEL && code < MAX_CODE && longer < i64::from(side) {
                        let more = region.stretched(m, longer, i64::from(side));
                        assert!(
                            dense_holds(&dense, &more),
                            "depth {depth}: {region:?} octant {m}: code {code} is short"
                        );
                    }
                    total += 1;
                    long += usize::from(code >= 3);
                }
            }
            assert!(long * 10 >= total, "depth {depth}: only {long} of {total} codes skip 4 voxels or more");
            // Asked again, the same codes (they are rewritten, not added to).
            assert_eq!(skipped.clone().with_skips(), skipped);
            let (empty, coded) = skipped.skip_counts().unwrap();
            assert_eq!(empty, empty_cells(&skipped).len() as u64);
            assert!(coded > 0 && coded <= empty);
            assert_eq!(plain.skip_counts(), Some((empty, 0)));
            assert_eq!(skipped.to_dag(Default::default()).unwrap().skip_counts(), None);
        }
    }
}
