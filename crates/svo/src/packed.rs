//! The packed octree: the flat `u32` buffer that the CPU and GPU renderers trace.
//!
//! See [`crate::format`] for the bits. The buffer uploads unchanged to a std430 storage buffer
//! (`array<u32>`): the root grid is at index 0 and every child grid lies later in the array.

use crate::error::SvoError;
use crate::format::{
    CELLS_PER_GRID, Cell, MAX_DEPTH, Mip, TYPE_BRANCH, TYPE_EMPTY, TYPE_FAR, cell_payload, cell_type, decode,
    decode_mip, decode_voxel, is_voxel, octant_cell, octant_of,
};
use crate::octree::check_depth;
use crate::voxel::Voxel;

/// A packed sparse voxel octree over the cube `[0, 2^depth)^3`.
#[derive(Clone, Debug)]
pub struct PackedOctree {
    depth: u32,
    cells: Cells,
    voxels: u64,
    far_pointers: u64,
    /// Far blocks, when known (the structure check counts them; for a built octree they are
    /// counted when asked).
    far_blocks: std::sync::OnceLock<u64>,
    /// The shared-subtree form ([`crate::dag`]): a grid may be the child of several octants.
    shared: bool,
    /// The outcome of the structure check: set when the octree was built or checked, empty for
    /// cells taken on trust ([`PackedOctree::is_checked`]).
    checked: std::sync::OnceLock<Result<(), SvoError>>,
}

/// Equal octrees have equal cells (the counts follow from them; where the cells live does not
/// matter).
impl PartialEq for PackedOctree {
    fn eq(&self, other: &Self) -> bool {
        self.depth == other.depth && self.cells == other.cells
    }
}

impl Eq for PackedOctree {}

/// Where the cells live: built in memory, or mapped from an octree file ([`crate::file`]).
#[derive(Clone)]
pub(crate) enum Cells {
    Owned(Vec<u32>),
    /// Little-endian `u32`s at a 4-aligned offset of a mapping (page-aligned itself).
    Mapped {
        map: std::sync::Arc<memmap2::Mmap>,
        start: usize,
        len: usize,
    },
}

impl std::ops::Deref for Cells {
    type Target = [u32];
    fn deref(&self) -> &[u32] {
        match self {
            Cells::Owned(v) => v,
            // The file module checked the offset's alignment and the length when it mapped it.
            Cells::Mapped { map, start, len } => bytemuck::cast_slice(&map[*start..*start + *len * 4]),
        }
    }
}

impl PartialEq for Cells {
    fn eq(&self, other: &Self) -> bool {
        **self == **other
    }
}

impl Eq for Cells {}

impl std::fmt::Debug for Cells {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let how = if matches!(self, Cells::Owned(_)) { "owned" } else { "mapped" };
        write!(f, "{} cells ({how})", self.len())
    }
}

/// Size figures of a packed octree.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PackStats {
    /// Levels of grids; the cube's side is `2^depth` voxels.
    pub depth: u32,
    /// Grids in the buffer, far blocks included.
    pub grids: u64,
    /// Far blocks among them (`None` while the structure of cells taken on trust is unchecked).
    pub far_blocks: Option<u64>,
    /// Far pointers (octant cells of type FAR).
    pub far_pointers: u64,
    /// Solid voxels.
    pub voxels: u64,
    /// Size of the buffer in bytes.
    pub bytes: u64,
    /// Bytes per solid voxel (0 for an empty octree).
    pub bytes_per_voxel: f64,
}

/// The magic number that opens a serialized octree (`"SVO1"`, little-endian).
const MAGIC: u32 = u32::from_le_bytes(*b"SVO1");
/// The same for the shared-subtree form (`"SVD1"`).
const MAGIC_SHARED: u32 = u32::from_le_bytes(*b"SVD1");

/// The grids of the last [`PackedOctree::grid_at_from`] descent, from the root down.
#[derive(Clone, Debug)]
pub struct GridCursor {
    at: [u32; 3],
    /// `grids[l]` is the grid at level `l` holding `at`, for `l <= valid`.
    grids: [u32; MAX_DEPTH as usize + 1],
    valid: u32,
}

impl Default for GridCursor {
    fn default() -> Self {
        GridCursor { at: [0; 3], grids: [0; MAX_DEPTH as usize + 1], valid: 0 }
    }
}

impl PackedOctree {
    pub(crate) fn from_parts(depth: u32, cells: Vec<u32>, voxels: u64, far_pointers: u64) -> Self {
        PackedOctree {
            depth,
            cells: Cells::Owned(cells),
            voxels,
            far_pointers,
            far_blocks: Default::default(),
            shared: false,
            checked: std::sync::OnceLock::from(Ok(())),
        }
    }

    /// The cells to write in place, where they are held in memory (not mapped from a file).
    pub(crate) fn owned_cells_mut(&mut self) -> Option<&mut [u32]> {
        match &mut self.cells {
            Cells::Owned(v) => Some(v),
            Cells::Mapped { .. } => None,
        }
    }

    pub(crate) fn from_parts_shared(depth: u32, cells: Vec<u32>, voxels: u64, far_pointers: u64) -> Self {
        PackedOctree { shared: true, ..Self::from_parts(depth, cells, voxels, far_pointers) }
    }

    /// Wraps an existing buffer after checking every cell ([`PackedOctree::validate`]'s rules).
    pub fn from_cells(depth: u32, cells: Vec<u32>) -> Result<Self, SvoError> {
        Self::from_checked(depth, Cells::Owned(cells), false)
    }

    /// Wraps a buffer of the shared-subtree form ([`crate::dag`]) after checking every cell.
    pub fn from_cells_shared(depth: u32, cells: Vec<u32>) -> Result<Self, SvoError> {
        Self::from_checked(depth, Cells::Owned(cells), true)
    }

    pub(crate) fn from_checked(depth: u32, cells: Cells, shared: bool) -> Result<Self, SvoError> {
        check_depth(depth)?;
        let (voxels, far_pointers, far_blocks) = validate(depth, &cells, shared)?;
        Ok(PackedOctree {
            depth,
            cells,
            voxels,
            far_pointers,
            far_blocks: std::sync::OnceLock::from(far_blocks),
            shared,
            checked: std::sync::OnceLock::from(Ok(())),
        })
    }

    /// Cells taken on trust, with the counts their source declares: nothing is read until
    /// [`PackedOctree::check`]. Every ray walk is safe on such cells (reads stay in the buffer,
    /// descents stop at the leaf level); what walks the whole tree checks it first.
    /// `cells` holds at least one grid, a whole number of them.
    pub(crate) fn from_unchecked(depth: u32, cells: Cells, shared: bool, voxels: u64, far_pointers: u64) -> Self {
        debug_assert!(cells.len() >= CELLS_PER_GRID && cells.len().is_multiple_of(CELLS_PER_GRID));
        PackedOctree {
            depth,
            cells,
            voxels,
            far_pointers,
            far_blocks: Default::default(),
            shared,
            checked: Default::default(),
        }
    }

    /// Whether the structure is known good: built here, or checked ([`PackedOctree::check`]).
    pub fn is_checked(&self) -> bool {
        matches!(self.checked.get(), Some(Ok(())))
    }

    /// The structure check's outcome if it has run (or was not needed), without waiting for a
    /// check under way on another thread.
    pub fn check_outcome(&self) -> Option<Result<(), SvoError>> {
        self.checked.get().cloned()
    }

    /// Checks the structure of cells taken on trust ([`PackedOctree::validate`]'s rules, one
    /// parallel pass over the cells) and that they hold the counts their source declared; at
    /// once for an octree built or already checked. The outcome is kept: a second call does
    /// not read the cells again.
    pub fn check(&self) -> Result<(), SvoError> {
        self.checked
            .get_or_init(|| {
                let (voxels, far_pointers, far_blocks) = validate(self.depth, &self.cells, self.shared)?;
                if voxels != self.voxels || far_pointers != self.far_pointers {
                    return Err(SvoError::CountsDiffer {
                        voxels,
                        far_pointers,
                        declared_voxels: self.voxels,
                        declared_far_pointers: self.far_pointers,
                    });
                }
                let _ = self.far_blocks.set(far_blocks);
                Ok(())
            })
            .clone()
    }

    /// Whether this is the shared-subtree form ([`crate::dag`]), where one grid may stand for
    /// several places of the scene (so a cell index is not a place).
    pub fn is_shared(&self) -> bool {
        self.shared
    }

    /// Whether the cells are mapped from a file rather than held in memory.
    pub fn is_mapped(&self) -> bool {
        matches!(self.cells, Cells::Mapped { .. })
    }

    /// Levels of grids; the cube's side is `2^depth` voxels.
    pub fn depth(&self) -> u32 {
        self.depth
    }

    /// Side of the cube in voxels.
    pub fn side(&self) -> u64 {
        1u64 << self.depth
    }

    /// The buffer, ready to upload as `array<u32>`.
    pub fn cells(&self) -> &[u32] {
        &self.cells
    }

    /// Number of grids.
    pub fn grid_count(&self) -> u64 {
        (self.cells.len() / CELLS_PER_GRID) as u64
    }

    /// Number of solid voxels.
    pub fn voxel_count(&self) -> u64 {
        self.voxels
    }

    /// Number of far pointers (octant cells of type FAR).
    pub fn far_pointer_count(&self) -> u64 {
        self.far_pointers
    }

    /// The root's mip cell: average colour and coverage of the whole scene.
    pub fn root_mip(&self) -> Mip {
        decode_mip(self.cells[0])
    }

    /// The cell at `index`; an empty cell past the buffer's end (which only cells taken on trust
    /// can point to).
    #[inline(always)]
    pub(crate) fn cell(&self, index: usize) -> u32 {
        cell_at(&self.cells, index)
    }

    /// Size figures. Far blocks are known once the structure is checked (for cells taken on
    /// trust, `None` until [`PackedOctree::check`] has passed).
    pub fn stats(&self) -> PackStats {
        let bytes = (self.cells.len() * 4) as u64;
        PackStats {
            depth: self.depth,
            grids: self.grid_count(),
            far_blocks: if self.far_pointers == 0 {
                Some(0)
            } else if let Some(&n) = self.far_blocks.get() {
                Some(n)
            } else if self.is_checked() {
                Some(*self.far_blocks.get_or_init(|| self.count_far_blocks()))
            } else {
                None
            },
            far_pointers: self.far_pointers,
            voxels: self.voxels,
            bytes,
            bytes_per_voxel: if self.voxels == 0 { 0.0 } else { bytes as f64 / self.voxels as f64 },
        }
    }

    /// Far blocks, found by the structure check's walk: only grids reached as grids are read
    /// as grids (a far block's slots hold grid indices, which past 2^25 look like FAR cells).
    fn count_far_blocks(&self) -> u64 {
        validate(self.depth, &self.cells, self.shared).map_or(0, |(_, _, blocks)| blocks)
    }

    /// The grid that octant cell `cell` of grid `grid` points to, following a far pointer if needed.
    /// `cell` must hold a branch or a far branch.
    #[inline]
    pub fn child_grid(&self, grid: u32, octant: u32, cell: u32) -> u32 {
        child_of(&self.cells, grid, octant, cell)
    }

    /// The voxel at `(x, y, z)`, found by descending from the root. `None` outside the cube.
    pub fn get(&self, x: u32, y: u32, z: u32) -> Option<Voxel> {
        self.voxel_in(self.grid_at(x, y, z, self.depth - 1)?, x, y, z)
    }

    /// [`PackedOctree::get`] resuming from `cursor`'s last descent ([`PackedOctree::grid_at_from`]):
    /// for queries near each other, as a voxel's neighbours.
    pub fn get_from(&self, cursor: &mut GridCursor, x: u32, y: u32, z: u32) -> Option<Voxel> {
        self.voxel_in(self.grid_at_from(cursor, x, y, z, self.depth - 1)?, x, y, z)
    }

    /// The voxel `(x, y, z)` in leaf-level `grid`, if its octant holds one.
    fn voxel_in(&self, grid: u32, x: u32, y: u32, z: u32) -> Option<Voxel> {
        match decode(self.cell(grid as usize * CELLS_PER_GRID + octant_cell(octant_of(x, y, z, 0)))) {
            Cell::Voxel(v) => Some(v),
            _ => None,
        }
    }

    /// The mip cell of the grid at tree level `level` holding voxel `(x, y, z)`, if that grid exists.
    pub fn mip_at(&self, x: u32, y: u32, z: u32, level: u32) -> Option<Mip> {
        if level >= self.depth {
            return None;
        }
        self.grid_at(x, y, z, level).map(|g| decode_mip(self.cell(g as usize * CELLS_PER_GRID)))
    }

    /// The grid at tree level `level` (0: the root) holding voxel `(x, y, z)`; `None` outside the
    /// cube or where an empty cell (or a voxel, above the leaf level) ends the descent first.
    pub fn grid_at(&self, x: u32, y: u32, z: u32, level: u32) -> Option<u32> {
        if u64::from(x.max(y).max(z)) >= self.side() {
            return None;
        }
        let mut grid = 0u32;
        for l in 0..level {
            let o = octant_of(x, y, z, self.depth - 1 - l);
            let c = self.cell(grid as usize * CELLS_PER_GRID + octant_cell(o));
            match decode(c) {
                Cell::Branch { .. } | Cell::Far { .. } => grid = self.child_grid(grid, o, c),
                _ => return None,
            }
        }
        Some(grid)
    }

    /// [`PackedOctree::grid_at`] resuming from `cursor`'s last descent: only the levels below the
    /// deepest grid that holds both its last voxel and this one are walked (queries that move a
    /// little at a time, as a cone's samples, skip most of the descent). The same answers.
    pub fn grid_at_from(&self, cursor: &mut GridCursor, x: u32, y: u32, z: u32, level: u32) -> Option<u32> {
        if u64::from(x.max(y).max(z)) >= self.side() {
            return None;
        }
        let [cx, cy, cz] = cursor.at;
        let diff = (x ^ cx) | (y ^ cy) | (z ^ cz);
        // The grids of levels 0..=shared hold both voxels: level l's grid is fixed by the
        // coordinates' bits above depth - l.
        let shared = if diff == 0 { self.depth } else { (self.depth - 1).saturating_sub(31 - diff.leading_zeros()) };
        let known = shared.min(cursor.valid);
        let mut l = known.min(level);
        let mut grid = cursor.grids[l as usize];
        let found = loop {
            if l == level {
                break Some(grid);
            }
            let o = octant_of(x, y, z, self.depth - 1 - l);
            let c = self.cell(grid as usize * CELLS_PER_GRID + octant_cell(o));
            match decode(c) {
                Cell::Branch { .. } | Cell::Far { .. } => {
                    grid = self.child_grid(grid, o, c);
                    l += 1;
                    cursor.grids[l as usize] = grid;
                }
                _ => break None,
            }
        };
        cursor.at = [x, y, z];
        cursor.valid = l.max(known);
        found
    }

    /// Every voxel with its coordinates, in octant order (depth first from the root). (Of the
    /// shared form, every copy: see [`PackedOctree::voxel_count`] before asking.) Cells taken on
    /// trust are checked first; cells that fail have no voxels to list.
    pub fn voxels(&self) -> Vec<([u32; 3], Voxel)> {
        if self.check().is_err() {
            return Vec::new();
        }
        let mut out = Vec::with_capacity(self.voxels as usize);
        self.for_each_voxel(|_, at, v| out.push((at, v)));
        out
    }

    /// Calls `f(cell, coordinates, voxel)` for every voxel, `cell` being its index in
    /// [`PackedOctree::cells`], in the order of [`PackedOctree::voxels`]. Cells taken on trust
    /// are checked first (a tree walk over cells that lie could revisit grids without end);
    /// cells that fail have no voxels to visit.
    pub fn for_each_voxel(&self, mut f: impl FnMut(usize, [u32; 3], Voxel)) {
        if self.check().is_err() {
            return;
        }
        walk_octants(
            self.depth,
            ROOT,
            |i| self.cells[i],
            |o| {
                if is_voxel(o.cell) {
                    f(o.index, o.corner, decode_voxel(o.cell));
                }
                true
            },
        );
    }

    /// Re-checks every cell; a buffer that passes can be traced without out-of-range reads.
    pub fn validate(&self) -> Result<(), SvoError> {
        validate(self.depth, &self.cells, self.shared).map(|_| ())
    }

    /// Serializes: magic `"SVO1"` (`"SVD1"` for the shared-subtree form), depth, cell count
    /// (three little-endian u32), then the cells.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(12 + self.cells.len() * 4);
        let magic = if self.shared { MAGIC_SHARED } else { MAGIC };
        for w in [magic, self.depth, self.cells.len() as u32] {
            out.extend_from_slice(&w.to_le_bytes());
        }
        for c in self.cells.iter() {
            out.extend_from_slice(&c.to_le_bytes());
        }
        out
    }

    /// Reads what [`PackedOctree::to_bytes`] wrote, validating it.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, SvoError> {
        let word = |i: usize| -> Option<u32> {
            bytes.get(i * 4..i * 4 + 4).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        };
        let shared = match word(0) {
            Some(MAGIC) => false,
            Some(MAGIC_SHARED) => true,
            _ => return Err(SvoError::InvalidBytes("missing SVO1 (or SVD1) magic")),
        };
        let depth = word(1).ok_or(SvoError::InvalidBytes("truncated header"))?;
        let n = word(2).ok_or(SvoError::InvalidBytes("truncated header"))? as usize;
        if bytes.len() != 12 + n * 4 {
            return Err(SvoError::InvalidBytes("length does not match the cell count"));
        }
        let cells = bytes[12..].chunks_exact(4).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
        Self::from_checked(depth, Cells::Owned(cells), shared)
    }
}

/// The child grid of octant `octant` of `grid`, whose cell is `cell` (a branch or far branch).
#[inline]
pub(crate) fn child_of(cells: &[u32], grid: u32, octant: u32, cell: u32) -> u32 {
    // What is read is bounded by `cell_at`.
    child_read(|i| cell_at(cells, i), grid, octant, cell)
}

/// [`child_of`] with the cells read by `read` (a far branch reads its far block's slot).
#[inline(always)]
fn child_read(read: impl Fn(usize) -> u32, grid: u32, octant: u32, cell: u32) -> u32 {
    // Wrapping: cells taken on trust may point anywhere.
    let target = grid.wrapping_add(cell_payload(cell));
    if cell_type(cell) == TYPE_FAR { read(target as usize * CELLS_PER_GRID + octant_cell(octant)) } else { target }
}

/// A grid a walk down the tree reaches: its index, its level and the corner of its cube (voxels).
pub(crate) type GridAt = (u32, u32, [u32; 3]);

/// The root grid as a walk down the tree starts from it.
pub(crate) const ROOT: GridAt = (0, 0, [0; 3]);

/// An octant cell as [`walk_octants`] shows it.
pub(crate) struct Octant {
    /// Its index in the cells.
    pub index: usize,
    pub cell: u32,
    /// The level of its grid: the cell's cube has side `2^(depth - 1 - level)`.
    pub level: u32,
    /// The corner of the cell's cube, in voxels.
    pub corner: [u32; 3],
    /// For a branch above the leaf level, its child grid.
    pub child: Option<GridAt>,
}

/// Every octant cell of every grid reached from `from`, depth first, cells read by `read`: `f`
/// sees each and answers, for a branch, whether to walk below it. No walk goes below the leaf
/// level. (On cells taken on trust the walk may be endless: check them first.)
pub(crate) fn walk_octants(depth: u32, from: GridAt, read: impl Fn(usize) -> u32, mut f: impl FnMut(&Octant) -> bool) {
    let mut todo = vec![from];
    while let Some((grid, level, base)) = todo.pop() {
        let half = 1u32 << (depth - 1 - level);
        for o in 0..8u32 {
            let index = grid as usize * CELLS_PER_GRID + octant_cell(o);
            let cell = read(index);
            let corner = [0, 1, 2].map(|a| base[a] + (o >> a & 1) * half);
            let branch = matches!(cell_type(cell), TYPE_BRANCH | TYPE_FAR) && level + 1 < depth;
            let child = branch.then(|| (child_read(&read, grid, o, cell), level + 1, corner));
            if f(&Octant { index, cell, level, corner, child })
                && let Some(child) = child
            {
                todo.push(child);
            }
        }
    }
}

/// `cells[index]`, or an empty cell past the end: the read every walk makes, so that cells taken
/// on trust ([`PackedOctree::check`] not yet run) cannot make it read outside the buffer.
#[inline(always)]
pub(crate) fn cell_at(cells: &[u32], index: usize) -> u32 {
    cells.get(index).copied().unwrap_or(0)
}

/// Grids of one level past which [`validate`] checks the plain form's subtrees depth first.
const DEPTH_FIRST_ROOTS: usize = 256;

/// What checking a chunk of one level's grids found: the next level's grids, the voxels, and
/// the far blocks its far pointers use (one entry per far pointer).
type Checked = (Vec<u32>, u64, Vec<u64>);

/// Checks the structure of a buffer; returns (voxels, far pointers, far blocks). `shared`: the
/// shared-subtree form, where a grid may be reached by several branches, all from one level.
fn validate(depth: u32, cells: &[u32], shared: bool) -> Result<(u64, u64, u64), SvoError> {
    debug_assert!((1..=MAX_DEPTH).contains(&depth));
    let bad = |grid: u64, cell: u32, problem| SvoError::InvalidPacked { grid, cell, problem };
    if cells.is_empty() || !cells.len().is_multiple_of(CELLS_PER_GRID) {
        return Err(bad(0, 0, "the buffer is not a whole number of 9-cell grids"));
    }
    let grids = (cells.len() / CELLS_PER_GRID) as u64;
    if grids > crate::format::MAX_GRIDS {
        return Err(bad(0, 0, "more grids than 32-bit cell indices can address"));
    }
    // Level by level from the root, each level's grids checked in parallel: a grid's level is
    // the round that reaches it. In the plain form each grid may be reached once (an atomic bit
    // per grid): the plain format is a tree, and a file whose branches share grids (which would
    // make a tree walk exponential) is refused. In the shared form a grid may be reached again,
    // but only from the same level (an atomic level byte per grid), and it is checked once. A
    // grid no branch reaches (a far block, or unused space) is never read as a grid, so it is
    // not checked as one.
    use rayon::prelude::*;
    use std::sync::atomic::{AtomicU8, AtomicU64, Ordering};
    let no_memory = || bad(0, 0, "no memory to check the buffer");
    let words = grids.div_ceil(64) as usize;
    let mut reached: Vec<AtomicU64> = Vec::new();
    let mut levels: Vec<AtomicU8> = Vec::new();
    if shared {
        levels.try_reserve_exact(grids as usize).map_err(|_| no_memory())?;
        levels.resize_with(grids as usize, || AtomicU8::new(u8::MAX));
        levels[0].store(0, Ordering::Relaxed);
    } else {
        reached.try_reserve_exact(words).map_err(|_| no_memory())?;
        reached.resize_with(words, || AtomicU64::new(0));
        reached[0].store(1, Ordering::Relaxed);
    }
    // Whether `child`, reached from level `level`, is new (to be checked in the next round).
    let first_visit = |gu: u64, ci: u32, child: u32, level: u32| -> Result<bool, SvoError> {
        if shared {
            let at = (level + 1) as u8;
            match levels[child as usize].compare_exchange(u8::MAX, at, Ordering::Relaxed, Ordering::Relaxed) {
                Ok(_) => Ok(true),
                Err(l) if l == at => Ok(false),
                Err(_) => Err(bad(gu, ci, "a branch to a grid that a branch of another level reaches")),
            }
        } else {
            let bit = 1u64 << (child % 64);
            if reached[child as usize / 64].fetch_or(bit, Ordering::Relaxed) & bit != 0 {
                return Err(bad(gu, ci, "a branch to a grid another branch reaches (the plain format is a tree)"));
            }
            Ok(true)
        }
    };
    // One grid of level `level`: its cells checked, its new children pushed onto `children`,
    // its voxels counted and the far blocks its far pointers use listed.
    let check_grid = |g: u32, level: u32, children: &mut Vec<u32>, voxels: &mut u64, far: &mut Vec<u64>| {
        let leaf = level + 1 == depth;
        let gu = u64::from(g);
        if leaf {
            // Most grids are leaves: their octants need only be voxels or empty, counted without
            // a branch per cell; a bad one is named by the loop below.
            let octants = &cells[g as usize * CELLS_PER_GRID + 1..][..8];
            let (mut ok, mut n) = (true, 0u64);
            for &c in octants {
                // An empty cell (whatever skip codes it holds) or a voxel.
                ok &= cell_type(c) == TYPE_EMPTY || is_voxel(c);
                n += u64::from(is_voxel(c));
            }
            if ok {
                *voxels += n;
                return Ok(());
            }
        }
        for o in 0..8u32 {
            let ci = o + 1;
            let c = cells[g as usize * CELLS_PER_GRID + octant_cell(o)];
            let t = cell_type(c);
            if is_voxel(c) {
                if !leaf {
                    return Err(bad(gu, ci, "a voxel above the leaf level"));
                }
                *voxels += 1;
            } else if t == TYPE_BRANCH || t == TYPE_FAR {
                if leaf {
                    return Err(bad(gu, ci, "a branch at the leaf level"));
                }
                let off = u64::from(cell_payload(c));
                if off == 0 || gu + off >= grids {
                    return Err(bad(gu, ci, "a branch offset outside the buffer or not forward"));
                }
                let next = if t == TYPE_FAR {
                    far.push(gu + off);
                    let slot = cells[(gu + off) as usize * CELLS_PER_GRID + octant_cell(o)];
                    if u64::from(slot) <= gu || u64::from(slot) >= grids {
                        return Err(bad(gu, ci, "a far pointer to a grid outside the buffer or not forward"));
                    }
                    slot
                } else {
                    (gu + off) as u32
                };
                if first_visit(gu, ci, next, level)? {
                    children.push(next);
                }
            }
            // Otherwise empty: any skip codes are safe to walk (`format::skip_code`).
        }
        Ok(())
    };
    let (mut voxels, mut far) = (0u64, Vec::new());
    let mut frontier: Vec<u32> = vec![0];
    // The shared form's grids by level, for counting its voxels with every copy.
    let mut by_level: Vec<Vec<u32>> = Vec::new();
    let mut level = 0;
    // Level by level while the levels are small. The plain form then checks the subtree of
    // each grid of the frontier depth first, in parallel: its layout is a pre-order, so a
    // subtree's grids lie together and a depth-first walk reads them in memory order, where
    // a level-by-level walk of a large level jumps about the buffer (the open of a 10 GB file
    // was this check, at about 2 GB/s).
    while level < depth && !frontier.is_empty() {
        if !shared && frontier.len() >= DEPTH_FIRST_ROOTS {
            let parts: Vec<Result<(u64, Vec<u64>), SvoError>> = frontier
                .par_chunks(16)
                .map(|roots| {
                    let (mut voxels, mut far) = (0u64, Vec::new());
                    let (mut stack, mut children): (Vec<(u32, u32)>, Vec<u32>) = (Vec::new(), Vec::new());
                    for &root in roots {
                        stack.push((root, level));
                        while let Some((g, l)) = stack.pop() {
                            // Children pushed octant 0 first, so octant 7, the nearest in memory,
                            // is checked next.
                            check_grid(g, l, &mut children, &mut voxels, &mut far)?;
                            stack.extend(children.drain(..).map(|c| (c, l + 1)));
                        }
                    }
                    Ok((voxels, far))
                })
                .collect();
            for part in parts {
                let (v, f) = part?;
                voxels += v;
                far.extend(f);
            }
            break;
        }
        let check = |chunk: &[u32]| -> Result<Checked, SvoError> {
            let (mut next, mut voxels, mut far) = (Vec::new(), 0u64, Vec::new());
            for &g in chunk {
                check_grid(g, level, &mut next, &mut voxels, &mut far)?;
            }
            Ok((next, voxels, far))
        };
        let parts: Vec<Result<Checked, SvoError>> = frontier.par_chunks(4096).map(check).collect();
        let mut next = Vec::new();
        for part in parts {
            let (n, v, f) = part?;
            next.extend(n);
            voxels += v;
            far.extend(f);
        }
        if shared {
            by_level.push(std::mem::replace(&mut frontier, next));
        } else {
            frontier = next;
        }
        level += 1;
    }
    if shared {
        voxels = shared_voxels(depth, cells, &by_level).ok_or_else(no_memory)?;
    }
    let far_pointers = far.len() as u64;
    far.sort_unstable();
    far.dedup();
    Ok((voxels, far_pointers, far.len() as u64))
}

/// The voxels of a checked shared-form buffer with every copy counted: each grid's count, from
/// the leaf level up (`by_level[l]`: the grids of level `l`, each once). `None` without memory.
fn shared_voxels(depth: u32, cells: &[u32], by_level: &[Vec<u32>]) -> Option<u64> {
    use rayon::prelude::*;
    let grids = cells.len() / CELLS_PER_GRID;
    let mut count: Vec<u64> = Vec::new();
    count.try_reserve_exact(grids).ok()?;
    count.resize(grids, 0);
    for (level, list) in by_level.iter().enumerate().rev() {
        let leaf = level as u32 + 1 == depth;
        let counted: Vec<u64> = list
            .par_iter()
            .map(|&g| {
                let mut n = 0u64;
                for o in 0..8u32 {
                    let c = cells[g as usize * CELLS_PER_GRID + octant_cell(o)];
                    if leaf {
                        n += u64::from(is_voxel(c));
                    } else if matches!(cell_type(c), TYPE_BRANCH | TYPE_FAR) {
                        n = n.saturating_add(count[child_of(cells, g, o, c) as usize]);
                    }
                }
                n
            })
            .collect();
        for (&g, n) in list.iter().zip(counted) {
            count[g as usize] = n;
        }
    }
    Some(count[0])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::PackOptions;

    /// Resumed descents give what descents from the root give, along walks of small steps and
    /// jumps, at every level, through far pointers too.
    #[test]
    fn resumed_descents_match_descents_from_the_root() {
        let depth = 6u32;
        let side = 1u32 << depth;
        let mut h = 0x9e37_79b9u32;
        let mut next = move || {
            h ^= h << 13;
            h ^= h >> 17;
            h ^= h << 5;
            h
        };
        let mut voxels = Vec::new();
        for _ in 0..3000 {
            let (x, y, z) = (next() % side, next() % (side / 2), next() % side);
            voxels.push(([x, y, z], Voxel::rgb(1, 2, 3)));
        }
        for far in [false, true] {
            let near = PackOptions::default().max_near_offset;
            let options = PackOptions { max_near_offset: if far { 2 } else { near }, ..Default::default() };
            let oct = PackedOctree::from_voxels(depth, voxels.clone(), options).unwrap();
            assert_eq!(oct.stats().far_pointers > 0, far);
            let mut cursor = GridCursor::default();
            let mut p = [0u32; 3];
            let (mut found, mut hits) = (0, 0);
            for step in 0..20_000 {
                if step % 97 == 0 {
                    p = [next() % side, next() % side, next() % side];
                } else {
                    let a = (next() % 3) as usize;
                    p[a] = (p[a] + next() % 3).min(side - 1).saturating_sub(next() % 2);
                }
                let level = next() % depth;
                let want = oct.grid_at(p[0], p[1], p[2], level);
                found += usize::from(want.is_some() && level > 2);
                assert_eq!(oct.grid_at_from(&mut cursor, p[0], p[1], p[2], level), want, "{p:?} level {level}");
                let voxel = oct.get(p[0], p[1], p[2]);
                hits += usize::from(voxel.is_some());
                assert_eq!(oct.get_from(&mut cursor, p[0], p[1], p[2]), voxel, "{p:?}");
            }
            assert!(found > 1000, "the walk goes deep ({found} deep grids found)");
            assert!(hits > 100, "the walk meets voxels ({hits})");
            assert_eq!(oct.grid_at_from(&mut cursor, side, 0, 0, 1), None, "outside the cube");
        }
    }
}
