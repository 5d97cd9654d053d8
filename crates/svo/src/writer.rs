//! Emits packed grids in post-order and lays them out parent-first: the one place that decides
//! the packed layout, shared by both builders so that they produce identical buffers.
//!
//! Children are written before their parent, so when a parent is written every child's
//! position is known and each offset can be checked against the 24-bit payload. Reversing the
//! grid order at the end turns "child before parent" into "child later than parent" without
//! changing any relative offset. The final order is a depth-first pre-order that visits octants
//! 7 down to 0: a parent, its far block if it needs one, then its children's subtrees.

use crate::error::SvoError;
use crate::format::{CELLS_PER_GRID, MAX_GRIDS, MAX_NEAR_OFFSET, PAYLOAD_MASK, encode_branch, encode_far, octant_cell};
use crate::mip::ColorSum;
use crate::packed::PackedOctree;

/// Marks an unused far-block slot until the final layout is known.
const UNUSED_SLOT: u32 = u32::MAX;

/// Options of the packer.
#[derive(Clone, Copy, Debug)]
pub struct PackOptions {
    /// Largest offset (in grids) written as a near branch; farther children get far pointers.
    /// The format allows up to [`MAX_NEAR_OFFSET`]; smaller values exist to exercise far
    /// pointers on small scenes (tests, or a renderer that wants them).
    pub max_near_offset: u32,
    /// Most bytes the packer may hold: the grids as they are written, which become the output
    /// in place ([`GridWriter::finish`] reverses their order without a copy). Past it packing
    /// stops with [`SvoError::OverBudget`] instead of allocating; an allocation the system
    /// refuses gives the same error, never an abort.
    pub max_bytes: u64,
}

impl Default for PackOptions {
    fn default() -> Self {
        PackOptions { max_near_offset: MAX_NEAR_OFFSET, max_bytes: u64::MAX }
    }
}

/// Where the streaming builder ([`crate::build`]'s Morton builder) sends grids, children
/// before parents: the plain writer ([`GridWriter`]) or the shared-subtree builder
/// ([`crate::DagBuilder`]). It never sends an empty grid.
pub(crate) trait GridSink {
    /// What a written grid is called by its parent.
    type Node: Copy;
    /// A leaf grid of encoded voxel cells, 0 where empty (not all empty).
    fn leaf(&mut self, voxels: &[u32; 8]) -> Result<Self::Node, SvoError>;
    /// An interior grid at `level` over children already sent (not all empty).
    fn branch(&mut self, level: u32, children: &[Option<Self::Node>; 8]) -> Result<Self::Node, SvoError>;
    /// The octree, with `root` (`None`: empty).
    fn finish(self, root: Option<Self::Node>) -> Result<PackedOctree, SvoError>;
}

impl GridSink for GridWriter {
    type Node = Written;
    fn leaf(&mut self, voxels: &[u32; 8]) -> Result<Written, SvoError> {
        self.push_leaf(voxels)
    }
    fn branch(&mut self, level: u32, children: &[Option<Written>; 8]) -> Result<Written, SvoError> {
        self.push_branch(level, children)
    }
    fn finish(self, root: Option<Written>) -> Result<PackedOctree, SvoError> {
        GridWriter::finish(self, root)
    }
}

/// The grids of one cube's subtree in post-order, packed apart from the rest of the octree
/// (on another thread), to be appended where the streaming builder reaches that cube.
#[derive(Debug)]
pub struct Subtree {
    /// The cube's side is `2^k`.
    k: u32,
    cells: Vec<u32>,
    /// Post-order indices of its far blocks, whose used slots hold post-order indices.
    far_blocks: Vec<u32>,
    far_pointers: u64,
    root: Written,
}

impl Subtree {
    /// The cube's side, as a power of two.
    pub fn side_log2(&self) -> u32 {
        self.k
    }

    /// Solid voxels in it.
    pub fn voxels(&self) -> u64 {
        self.root.sum.count
    }

    /// Bytes of its grids.
    pub fn bytes(&self) -> u64 {
        self.cells.len() as u64 * 4
    }
}

/// Reverses the order of the grids of `cells` in place (each grid's cells kept in order), on the
/// thread pool: grid `i` changes places with grid `n - 1 - i`. In place, so a build holds its
/// output once, and no fresh pages are faulted in for a copy.
fn reverse_grids(cells: &mut [u32]) {
    use rayon::prelude::*;
    /// Grids a task swaps (each with its mirror).
    const TASK: usize = 1 << 14;
    let n = cells.len() / CELLS_PER_GRID;
    let (front, back) = cells.split_at_mut(n / 2 * CELLS_PER_GRID);
    // The back's last n / 2 grids mirror the front's (an odd middle grid stays).
    let back = &mut back[(n % 2) * CELLS_PER_GRID..];
    front.par_chunks_mut(TASK * CELLS_PER_GRID).zip(back.par_rchunks_mut(TASK * CELLS_PER_GRID)).for_each(|(a, b)| {
        // Grid t of `a` mirrors grid len - 1 - t of `b` (both hold the same number of grids).
        for (x, y) in a.chunks_exact_mut(CELLS_PER_GRID).zip(b.chunks_exact_mut(CELLS_PER_GRID).rev()) {
            x.swap_with_slice(y);
        }
    });
}

/// A grid already written: its post-order index and what lies below it.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Written {
    index: u32,
    sum: ColorSum,
}

/// Writes grids in post-order.
pub(crate) struct GridWriter {
    depth: u32,
    max_near: u32,
    cells: Vec<u32>,
    /// Most cells `cells` may hold (from [`PackOptions::max_bytes`]).
    max_cells: usize,
    max_bytes: u64,
    far_blocks: Vec<u32>,
    far_pointers: u64,
    voxels: u64,
}

impl GridWriter {
    pub(crate) fn new(depth: u32, opts: PackOptions) -> Self {
        GridWriter {
            depth,
            max_near: opts.max_near_offset.clamp(1, MAX_NEAR_OFFSET),
            cells: Vec::new(),
            max_cells: usize::try_from(opts.max_bytes / 4).unwrap_or(usize::MAX),
            max_bytes: opts.max_bytes,
            far_blocks: Vec::new(),
            far_pointers: 0,
            voxels: 0,
        }
    }

    fn grids(&self) -> u64 {
        (self.cells.len() / CELLS_PER_GRID) as u64
    }

    /// Appends a grid, checking the size limit.
    fn push_grid(&mut self, grid: [u32; CELLS_PER_GRID]) -> Result<u32, SvoError> {
        let index = self.grids();
        if index >= MAX_GRIDS {
            return Err(SvoError::TooLarge { grids: index + 1, max: MAX_GRIDS });
        }
        if self.cells.len() + CELLS_PER_GRID > self.cells.capacity() {
            self.grow()?;
        }
        self.cells.extend_from_slice(&grid);
        Ok(index as u32)
    }

    /// Makes room for at least one more grid: doubling, but never past the budget, and with an
    /// allocation failure reported rather than aborting.
    fn grow(&mut self) -> Result<(), SvoError> {
        let len = self.cells.len();
        let over = || SvoError::OverBudget { bytes: 4 * (len as u64 + CELLS_PER_GRID as u64), budget: self.max_bytes };
        let want = len.saturating_mul(2).max(1024 * CELLS_PER_GRID).min(self.max_cells);
        if want < len + CELLS_PER_GRID {
            return Err(over());
        }
        self.cells.try_reserve_exact(want - len).map_err(|_| over())
    }

    /// Writes a leaf grid (level `depth - 1`) of encoded voxel cells, 0 where empty.
    pub(crate) fn push_leaf(&mut self, voxels: &[u32; 8]) -> Result<Written, SvoError> {
        let mut sum = ColorSum::default();
        let mut grid = [0u32; CELLS_PER_GRID];
        for (o, &c) in voxels.iter().enumerate() {
            if c != 0 {
                sum.add(&ColorSum::of([(c >> 16) as u8, (c >> 8) as u8, c as u8]));
                grid[octant_cell(o as u32)] = c;
            }
        }
        self.voxels += sum.count;
        grid[0] = sum.mip_cell(1);
        Ok(Written { index: self.push_grid(grid)?, sum })
    }

    /// Writes an interior grid at tree level `level` over children already written.
    pub(crate) fn push_branch(&mut self, level: u32, children: &[Option<Written>; 8]) -> Result<Written, SvoError> {
        let here = self.grids();
        let max_near = u64::from(self.max_near);
        let too_far = |parent: u64, c: &Written| parent - u64::from(c.index) > max_near;
        let needs_far = children.iter().flatten().any(|c| too_far(here, c));
        let mut far_block = None;
        if needs_far {
            let mut block = [UNUSED_SLOT; CELLS_PER_GRID];
            block[0] = 0;
            far_block = Some(self.push_grid(block)?);
            self.far_blocks.push(far_block.unwrap());
        }
        let parent = self.grids();
        let mut grid = [0u32; CELLS_PER_GRID];
        let mut sum = ColorSum::default();
        for (o, c) in children.iter().enumerate() {
            let Some(c) = c else { continue };
            sum.add(&c.sum);
            let cell = octant_cell(o as u32);
            if too_far(parent, c) {
                let block = far_block.expect("a far child implies a far block") as usize;
                self.cells[block * CELLS_PER_GRID + cell] = c.index;
                // In the final layout the far block directly follows its parent.
                grid[cell] = encode_far(1);
                self.far_pointers += 1;
            } else {
                let offset = (parent - u64::from(c.index)) as u32;
                debug_assert!(offset <= PAYLOAD_MASK);
                grid[cell] = encode_branch(offset);
            }
        }
        grid[0] = sum.mip_cell(self.depth - level);
        Ok(Written { index: self.push_grid(grid)?, sum })
    }

    /// The grids written so far, still in post-order, and the last one written: a
    /// [`Subtree`] to append to another writer.
    pub(crate) fn into_subtree(self, root: Written, k: u32) -> Subtree {
        debug_assert_eq!(self.depth, k);
        Subtree { k, cells: self.cells, far_blocks: self.far_blocks, far_pointers: self.far_pointers, root }
    }

    /// Appends a subtree packed on its own (by a writer of the same options, for a cube whose
    /// grids have the levels they have here) as if its grids had been written here one by one:
    /// its relative offsets hold wherever it lands, and its far blocks' slots are shifted to
    /// this writer's post-order indices. Returns its root.
    pub(crate) fn append(&mut self, sub: Subtree) -> Result<Written, SvoError> {
        let base = self.grids();
        let n = (sub.cells.len() / CELLS_PER_GRID) as u64;
        if base + n > MAX_GRIDS {
            return Err(SvoError::TooLarge { grids: base + n, max: MAX_GRIDS });
        }
        let need = self.cells.len() + sub.cells.len();
        if need > self.max_cells {
            return Err(SvoError::OverBudget { bytes: 4 * need as u64, budget: self.max_bytes });
        }
        if need > self.cells.capacity() {
            let want = need.max(self.cells.len().saturating_mul(2)).min(self.max_cells);
            self.cells
                .try_reserve_exact(want - self.cells.len())
                .map_err(|_| SvoError::OverBudget { bytes: 4 * want as u64, budget: self.max_bytes })?;
        }
        let start = self.cells.len();
        self.cells.extend_from_slice(&sub.cells);
        let base = base as u32;
        for &f in &sub.far_blocks {
            let at = start + f as usize * CELLS_PER_GRID;
            for slot in &mut self.cells[at + 1..at + CELLS_PER_GRID] {
                if *slot != UNUSED_SLOT {
                    *slot += base;
                }
            }
            self.far_blocks.push(f + base);
        }
        self.far_pointers += sub.far_pointers;
        self.voxels += sub.root.sum.count;
        Ok(Written { index: sub.root.index + base, sum: sub.root.sum })
    }

    /// Writes an empty root (for an octree with no voxels).
    fn push_empty_root(&mut self) -> Result<Written, SvoError> {
        Ok(Written { index: self.push_grid([0; CELLS_PER_GRID])?, sum: ColorSum::default() })
    }

    /// Lays the grids out parent-first, the root at index 0.
    pub(crate) fn finish(mut self, root: Option<Written>) -> Result<PackedOctree, SvoError> {
        let root = match root {
            Some(r) => r,
            None => self.push_empty_root()?,
        };
        let n = self.grids() as u32;
        debug_assert_eq!(root.index, n - 1, "the root is written last");
        let mut out = std::mem::take(&mut self.cells);
        reverse_grids(&mut out);
        out.shrink_to_fit();
        for &f in &self.far_blocks {
            let at = (n - 1 - f) as usize * CELLS_PER_GRID;
            for slot in &mut out[at + 1..at + CELLS_PER_GRID] {
                *slot = if *slot == UNUSED_SLOT { 0 } else { n - 1 - *slot };
            }
        }
        Ok(PackedOctree::from_parts(self.depth, out, self.voxels, self.far_pointers))
    }
}
