//! The shared-subtree form of the packed octree (a sparse voxel DAG, after Kämpe, Sintorn and
//! Assarsson 2013): every distinct subtree is stored once and every octant that holds a copy of
//! it points to that one grid.
//!
//! The cells are the plain format's, read by the same traversal on the CPU and the GPU; what
//! changes is only that a grid may be the child of several octants (`docs/FORMAT.md`,
//! "The shared-subtree form"). Grids are laid out in a topological order, every parent before
//! all of its children, so every branch still points forward and the 24-bit offsets and far
//! pointers keep their meaning; a walk down from the root still ends.
//!
//! Two subtrees are shared when they are equal cell for cell below their root: same shape, same
//! colours, same materials (colours and materials are part of what must be equal; the attribute
//! arrays of Dado et al. 2016 that would let geometry share across colours are not built). Mip
//! cells follow from the subtree, so equal subtrees have equal mip cells. The form carries
//! everything the plain form does except one thing: a cell index no longer names one place in
//! the scene, so per-cell data (the cone tracer's injected radiance, `svo-light`) needs the plain
//! form.
//!
//! [`DagBuilder`] hash-conses grids bottom up: a grid is interned by its level and its eight
//! octants (children named by the builder's ids), so two equal subtrees get the same id however
//! they were reached. Output is deterministic: ids follow the order of the calls.

use crate::error::SvoError;
use crate::format::{
    CELLS_PER_GRID, MAX_GRIDS, MAX_NEAR_OFFSET, PAYLOAD_MASK, TYPE_BRANCH, TYPE_FAR, cell_type, encode_branch,
    encode_far, encode_voxel, is_voxel, octant_cell,
};
use crate::mip::ColorSum;
use crate::octree::check_depth;
use crate::packed::PackedOctree;
use crate::voxel::Voxel;
use crate::writer::{GridWriter, PackOptions, Written};
use hashbrown::HashTable;
use std::hash::{BuildHasher, BuildHasherDefault, Hasher};

/// A grid interned by a [`DagBuilder`]: valid only with the builder that made it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct NodeId(u32);

/// A fast multiply-rotate hasher for the intern table (keys are already well mixed cell words;
/// `SipHash`'s protection against chosen keys is not needed for a build's own grids).
#[derive(Default)]
struct MixHasher(u64);

impl Hasher for MixHasher {
    fn finish(&self) -> u64 {
        // The multiply leaves its best bits high; the table indexes with the low ones.
        self.0 ^ (self.0 >> 31)
    }
    fn write(&mut self, bytes: &[u8]) {
        for b in bytes.chunks(8) {
            let mut w = [0u8; 8];
            w[..b.len()].copy_from_slice(b);
            self.write_u64(u64::from_le_bytes(w));
        }
    }
    fn write_u32(&mut self, i: u32) {
        self.write_u64(u64::from(i));
    }
    fn write_u64(&mut self, i: u64) {
        self.0 = (self.0.rotate_left(23) ^ i).wrapping_mul(0x9e37_79b9_7f4a_7c15);
    }
    fn write_u8(&mut self, i: u8) {
        self.write_u64(u64::from(i));
    }
    fn write_usize(&mut self, i: usize) {
        self.write_u64(i as u64);
    }
}

/// What identifies a grid: its level and its octants (voxel cells in a leaf grid; child id + 1,
/// or 0 for empty, in an interior one).
type Key = (u8, [u32; 8]);

/// Builds the shared-subtree form bottom up, one grid at a time (children before parents).
pub struct DagBuilder {
    depth: u32,
    max_near: u32,
    max_bytes: u64,
    /// Each grid's key, by id.
    keys: Vec<Key>,
    /// Each grid's voxels and their colour, counted with every copy below it.
    sums: Vec<ColorSum>,
    /// Ids, found by the hash of the key they name.
    table: HashTable<u32>,
    /// Interning calls answered with a grid that already existed.
    hits: u64,
}

/// Bytes the builder holds per distinct grid: its key, its colour sum and its table entry (an
/// id and a control byte, at most twice over while the table grows).
const BYTES_PER_NODE: u64 = 36 + 64 + 10;

fn hash(key: &Key) -> u64 {
    BuildHasherDefault::<MixHasher>::default().hash_one(key)
}

impl DagBuilder {
    /// A builder for an octree of `depth` levels; `opts` bounds its memory and its near offsets.
    pub fn new(depth: u32, opts: PackOptions) -> Result<Self, SvoError> {
        check_depth(depth)?;
        Ok(DagBuilder {
            depth,
            max_near: opts.max_near_offset.clamp(1, MAX_NEAR_OFFSET),
            max_bytes: opts.max_bytes,
            keys: Vec::new(),
            sums: Vec::new(),
            table: HashTable::new(),
            hits: 0,
        })
    }

    /// The octree's depth.
    pub fn depth(&self) -> u32 {
        self.depth
    }

    /// Distinct grids so far.
    pub fn grids(&self) -> u64 {
        self.keys.len() as u64
    }

    /// Calls that found their grid already interned.
    pub fn shared_hits(&self) -> u64 {
        self.hits
    }

    /// Solid voxels below `node`, every copy counted.
    pub fn voxels(&self, node: NodeId) -> u64 {
        self.sums[node.0 as usize].count
    }

    fn intern(&mut self, key: Key, sum: impl FnOnce(&Self) -> ColorSum) -> Result<NodeId, SvoError> {
        let h = hash(&key);
        if let Some(&id) = self.table.find(h, |&id| self.keys[id as usize] == key) {
            self.hits += 1;
            return Ok(NodeId(id));
        }
        let n = self.keys.len() as u64;
        if n + 1 > MAX_GRIDS {
            return Err(SvoError::TooLarge { grids: n + 1, max: MAX_GRIDS });
        }
        let bytes = (n + 1) * BYTES_PER_NODE;
        let over = || SvoError::OverBudget { bytes, budget: self.max_bytes };
        if bytes > self.max_bytes {
            return Err(over());
        }
        if self.keys.len() == self.keys.capacity() {
            let more = self.keys.len().max(1024);
            self.keys.try_reserve(more).map_err(|_| over())?;
            self.sums.try_reserve(more).map_err(|_| over())?;
        }
        if self.table.len() == self.table.capacity() {
            let keys = &self.keys;
            self.table.try_reserve(self.table.len().max(1024), |&id| hash(&keys[id as usize])).map_err(|_| over())?;
        }
        let s = sum(self);
        self.keys.push(key);
        self.sums.push(s);
        let keys = &self.keys;
        self.table.insert_unique(h, n as u32, |&id| hash(&keys[id as usize]));
        Ok(NodeId(n as u32))
    }

    /// Interns a leaf grid (level `depth - 1`) of voxels; `None` when all eight are empty.
    pub fn leaf(&mut self, voxels: &[Option<Voxel>; 8]) -> Result<Option<NodeId>, SvoError> {
        let mut cells = [0u32; 8];
        for (c, v) in cells.iter_mut().zip(voxels) {
            if let Some(v) = v {
                v.check()?;
                *c = encode_voxel(*v);
            }
        }
        self.leaf_cells(cells)
    }

    /// [`DagBuilder::leaf`] from encoded voxel cells (0 where empty).
    pub(crate) fn leaf_cells(&mut self, cells: [u32; 8]) -> Result<Option<NodeId>, SvoError> {
        if cells == [0; 8] {
            return Ok(None);
        }
        debug_assert!(cells.iter().all(|&c| c == 0 || is_voxel(c)));
        let level = (self.depth - 1) as u8;
        self.intern((level, cells), |_| {
            let mut sum = ColorSum::default();
            for &c in cells.iter().filter(|&&c| c != 0) {
                sum.add(&ColorSum::of([(c >> 16) as u8, (c >> 8) as u8, c as u8]));
            }
            sum
        })
        .map(Some)
    }

    /// Interns an interior grid at tree level `level` (0: the root) over children at level
    /// `level + 1`; `None` when all eight are empty.
    pub fn branch(&mut self, level: u32, children: &[Option<NodeId>; 8]) -> Result<Option<NodeId>, SvoError> {
        if level + 1 >= self.depth {
            return Err(SvoError::InvalidPacked { grid: 0, cell: 0, problem: "a branch at the leaf level" });
        }
        let mut cells = [0u32; 8];
        for (c, child) in cells.iter_mut().zip(children) {
            if let Some(NodeId(id)) = *child {
                if u32::from(self.keys[id as usize].0) != level + 1 {
                    return Err(SvoError::InvalidPacked {
                        grid: u64::from(id),
                        cell: 0,
                        problem: "a child grid of another level",
                    });
                }
                *c = id + 1;
            }
        }
        if cells == [0; 8] {
            return Ok(None);
        }
        self.intern((level as u8, cells), |b| {
            let mut sum = ColorSum::default();
            for &c in cells.iter().filter(|&&c| c != 0) {
                sum.add(&b.sums[c as usize - 1]);
            }
            sum
        })
        .map(Some)
    }

    /// Lays the grids reachable from `root` out parent-first and returns the octree in the
    /// shared-subtree form. `root` is a grid of level 0, or `None` for an empty scene.
    pub fn finish(self, root: Option<NodeId>) -> Result<PackedOctree, SvoError> {
        let Some(NodeId(root)) = root else {
            return Ok(PackedOctree::from_parts_shared(self.depth, vec![0; CELLS_PER_GRID], 0, 0));
        };
        if self.keys[root as usize].0 != 0 {
            return Err(SvoError::InvalidPacked { grid: 0, cell: 0, problem: "the root is not a grid of level 0" });
        }
        let leaf_level = (self.depth - 1) as u8;
        let children = |id: u32| {
            let (level, cells) = self.keys[id as usize];
            (level != leaf_level).then_some(cells)
        };
        // The grids the root reaches; ids count up from children to parents, so one pass down
        // from the root's id sees every parent before its children.
        let mut reached = vec![false; root as usize + 1];
        reached[root as usize] = true;
        for id in (0..=root).rev() {
            if reached[id as usize]
                && let Some(cells) = children(id)
            {
                for c in cells.into_iter().filter(|&c| c != 0) {
                    reached[c as usize - 1] = true;
                }
            }
        }
        // The layout: reached ids from the root down, each grid followed by its far block when it
        // needs one. Whether it does depends on the grids after it (a far block pushes everything
        // after it one grid on), so the choice is made as the plain writer makes it (a grid needs
        // a block when a child lies more than `max_near` grids past it, its own block not
        // counted) and repeated until nothing changes; blocks only ever get added, so this ends.
        let order: Vec<u32> = (0..=root).rev().filter(|&id| reached[id as usize]).collect();
        let mut far = vec![false; root as usize + 1];
        let mut pos = vec![0u64; root as usize + 1];
        loop {
            let mut at = 0u64;
            for &id in &order {
                pos[id as usize] = at;
                at += 1 + u64::from(far[id as usize]);
            }
            if at > MAX_GRIDS {
                return Err(SvoError::TooLarge { grids: at, max: MAX_GRIDS });
            }
            let mut changed = false;
            for &id in &order {
                if far[id as usize] {
                    continue;
                }
                let Some(cells) = children(id) else { continue };
                let here = pos[id as usize];
                if cells.iter().any(|&c| c != 0 && pos[c as usize - 1] - here > u64::from(self.max_near)) {
                    far[id as usize] = true;
                    changed = true;
                }
            }
            if !changed {
                break;
            }
        }
        let grids = order.len() + far.iter().filter(|&&f| f).count();
        let len = grids * CELLS_PER_GRID;
        let bytes = len as u64 * 4;
        if bytes > self.max_bytes {
            return Err(SvoError::OverBudget { bytes, budget: self.max_bytes });
        }
        let mut out: Vec<u32> = Vec::new();
        out.try_reserve_exact(len).map_err(|_| SvoError::OverBudget { bytes, budget: self.max_bytes })?;
        out.resize(len, 0);
        let mut far_pointers = 0u64;
        for &id in &order {
            let here = pos[id as usize];
            let base = here as usize * CELLS_PER_GRID;
            let (level, cells) = self.keys[id as usize];
            out[base] = self.sums[id as usize].mip_cell(self.depth - u32::from(level));
            for (o, &c) in cells.iter().enumerate() {
                let cell = base + octant_cell(o as u32);
                if c == 0 {
                    continue;
                }
                if level == leaf_level {
                    out[cell] = c;
                    continue;
                }
                let child = pos[c as usize - 1];
                let offset = child - here;
                if offset <= u64::from(self.max_near) {
                    debug_assert!(offset <= u64::from(PAYLOAD_MASK));
                    out[cell] = encode_branch(offset as u32);
                } else {
                    debug_assert!(far[id as usize]);
                    out[cell] = encode_far(1);
                    out[base + CELLS_PER_GRID + octant_cell(o as u32)] = child as u32;
                    far_pointers += 1;
                }
            }
        }
        let voxels = self.sums[root as usize].count;
        Ok(PackedOctree::from_parts_shared(self.depth, out, voxels, far_pointers))
    }
}

impl crate::writer::GridSink for DagBuilder {
    type Node = NodeId;
    fn leaf(&mut self, voxels: &[u32; 8]) -> Result<NodeId, SvoError> {
        self.leaf_cells(*voxels)?.ok_or(SvoError::InvalidPacked { grid: 0, cell: 0, problem: "an empty leaf grid" })
    }
    fn branch(&mut self, level: u32, children: &[Option<NodeId>; 8]) -> Result<NodeId, SvoError> {
        DagBuilder::branch(self, level, children)?.ok_or(SvoError::InvalidPacked {
            grid: 0,
            cell: 0,
            problem: "an empty interior grid",
        })
    }
    fn finish(self, root: Option<NodeId>) -> Result<PackedOctree, SvoError> {
        DagBuilder::finish(self, root)
    }
}

/// What a shared-subtree octree would cost as a plain tree.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TreeSize {
    /// Grids of the tree, far blocks not counted.
    pub grids: u64,
    /// Solid voxels.
    pub voxels: u64,
}

impl PackedOctree {
    /// The same voxels in the shared-subtree form: every distinct subtree once. Works on either
    /// form (a shared octree is shared again, possibly more). A tree with nothing to share gives
    /// the plain buffer, cell for cell, flagged as the shared form.
    pub fn to_dag(&self, opts: PackOptions) -> Result<PackedOctree, SvoError> {
        self.shared_with(opts, |c| c)
    }

    /// The shape alone in the shared-subtree form: every voxel made one grey diffuse voxel, so
    /// only geometry tells subtrees apart (the figure the SVDAG paper reports).
    pub fn shape_dag(&self, opts: PackOptions) -> Result<PackedOctree, SvoError> {
        let grey = encode_voxel(Voxel::rgb(128, 128, 128));
        self.shared_with(opts, |_| grey)
    }

    /// `voxel`: what each voxel cell becomes.
    fn shared_with(&self, opts: PackOptions, voxel: impl Fn(u32) -> u32) -> Result<PackedOctree, SvoError> {
        // A pass over every grid trusts the structure: cells taken on trust are checked first.
        self.check()?;
        let depth = self.depth();
        let cells = self.cells();
        let levels = self.grid_levels();
        let mut b = DagBuilder::new(depth, opts)?;
        let mut ids = vec![u32::MAX; levels.len()];
        let leaf = (depth - 1) as u8;
        for g in (0..levels.len()).rev() {
            let level = levels[g];
            if level == u8::MAX {
                continue;
            }
            let base = g * CELLS_PER_GRID;
            let id = if level == leaf {
                // Voxels only: empty cells' skip codes depend on where a grid lies (`crate::skip`).
                let octants: [u32; 8] = std::array::from_fn(|o| {
                    let c = cells[base + octant_cell(o as u32)];
                    if is_voxel(c) { voxel(c) } else { 0 }
                });
                b.leaf_cells(octants)?
            } else {
                let mut children = [None; 8];
                for (o, child) in children.iter_mut().enumerate() {
                    let c = cells[base + octant_cell(o as u32)];
                    if matches!(cell_type(c), TYPE_BRANCH | TYPE_FAR) {
                        *child = Some(NodeId(ids[self.child_grid(g as u32, o as u32, c) as usize]));
                    }
                }
                b.branch(u32::from(level), &children)?
            };
            if let Some(NodeId(id)) = id {
                ids[g] = id;
            }
        }
        let root = (ids[0] != u32::MAX).then_some(NodeId(ids[0]));
        b.finish(root)
    }

    /// The level of every grid the root reaches (`u8::MAX` for far blocks and anything no branch
    /// reaches), by one pass in order: every parent lies before its children.
    fn grid_levels(&self) -> Vec<u8> {
        let depth = self.depth();
        let cells = self.cells();
        let mut levels = vec![u8::MAX; self.grid_count() as usize];
        levels[0] = 0;
        for g in 0..levels.len() {
            let level = levels[g];
            if level == u8::MAX || u32::from(level) + 1 >= depth {
                continue;
            }
            for o in 0..8u32 {
                let c = cells[g * CELLS_PER_GRID + octant_cell(o)];
                if matches!(cell_type(c), TYPE_BRANCH | TYPE_FAR) {
                    levels[self.child_grid(g as u32, o, c) as usize] = level + 1;
                }
            }
        }
        levels
    }

    /// What this octree holds as a plain tree: every shared grid counted once per place it
    /// occurs (for a plain octree, its own grids). Cells taken on trust are checked first.
    pub fn tree_size(&self) -> Result<TreeSize, SvoError> {
        self.check()?;
        let depth = self.depth();
        let cells = self.cells();
        let levels = self.grid_levels();
        let mut grids = vec![0u64; levels.len()];
        for g in (0..levels.len()).rev() {
            if levels[g] == u8::MAX {
                continue;
            }
            let mut n = 1u64;
            if u32::from(levels[g]) + 1 < depth {
                for o in 0..8u32 {
                    let c = cells[g * CELLS_PER_GRID + octant_cell(o)];
                    if matches!(cell_type(c), TYPE_BRANCH | TYPE_FAR) {
                        n = n.saturating_add(grids[self.child_grid(g as u32, o, c) as usize]);
                    }
                }
            }
            grids[g] = n;
        }
        Ok(TreeSize { grids: if self.voxel_count() == 0 { 1 } else { grids[0] }, voxels: self.voxel_count() })
    }

    /// The same voxels as a plain tree, bit for bit what the builders give for them: every
    /// shared grid copied into each place it occurs. Refused with [`SvoError::OverBudget`] before
    /// anything is written when the tree would not fit `opts.max_bytes`.
    pub fn to_plain(&self, opts: PackOptions) -> Result<PackedOctree, SvoError> {
        if !self.is_shared() {
            return Ok(self.clone());
        }
        let size = self.tree_size()?;
        // The writer holds the grids, which become the output in place.
        let bytes = size.grids.saturating_mul(4 * CELLS_PER_GRID as u64);
        if bytes > opts.max_bytes {
            return Err(SvoError::OverBudget { bytes, budget: opts.max_bytes });
        }
        if size.grids > MAX_GRIDS {
            return Err(SvoError::TooLarge { grids: size.grids, max: MAX_GRIDS });
        }
        let mut w = GridWriter::new(self.depth(), opts);
        let root = if self.voxel_count() == 0 { None } else { Some(self.expand(&mut w, 0, 0)?) };
        w.finish(root)
    }

    /// Post-order copy of the subtree of `grid` (at `level`) into `w`.
    fn expand(&self, w: &mut GridWriter, grid: u32, level: u32) -> Result<Written, SvoError> {
        let cells = self.cells();
        let base = grid as usize * CELLS_PER_GRID;
        if level + 1 == self.depth() {
            let octants: [u32; 8] = cells[base + 1..base + CELLS_PER_GRID].try_into().expect("8 octants");
            return w.push_leaf(&octants);
        }
        let mut written = [None; 8];
        for (o, slot) in written.iter_mut().enumerate() {
            let c = cells[base + octant_cell(o as u32)];
            if matches!(cell_type(c), TYPE_BRANCH | TYPE_FAR) {
                *slot = Some(self.expand(w, self.child_grid(grid, o as u32, c), level + 1)?);
            }
        }
        w.push_branch(level, &written)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn voxels_of(seed: u32, depth: u32, n: usize, tile: u32) -> Vec<([u32; 3], Voxel)> {
        // A random pattern in a `tile`-wide cube, repeated over the whole octree: shares.
        let mut h = seed.wrapping_mul(0x9e37_79b9) | 1;
        let mut next = move || {
            h ^= h << 13;
            h ^= h >> 17;
            h ^= h << 5;
            h
        };
        let side = 1u32 << depth;
        let mut base = Vec::new();
        for _ in 0..n {
            let p = [next() % tile, next() % tile, next() % tile];
            base.push((p, Voxel { color: [(p[0] * 40) as u8, 200, (p[2] * 30) as u8], material: (p[1] % 2) as u8 }));
        }
        let mut out = Vec::new();
        for tz in 0..side / tile {
            for ty in 0..side / tile {
                for tx in 0..side / tile {
                    if (tx + ty + tz) % 3 == 0 {
                        continue;
                    }
                    for &(p, v) in &base {
                        out.push(([p[0] + tx * tile, p[1] + ty * tile, p[2] + tz * tile], v));
                    }
                }
            }
        }
        out
    }

    #[test]
    fn a_tiled_scene_shares_and_expands_back_to_the_same_tree() {
        for near in [MAX_NEAR_OFFSET, 2] {
            let opts = PackOptions { max_near_offset: near, ..Default::default() };
            let voxels = voxels_of(3, 6, 40, 8);
            let plain = PackedOctree::from_voxels(6, voxels.clone(), opts).unwrap();
            let dag = plain.to_dag(opts).unwrap();
            assert!(dag.is_shared() && !plain.is_shared());
            assert!(dag.grid_count() * 4 < plain.grid_count(), "{} vs {} grids", dag.grid_count(), plain.grid_count());
            assert_eq!(dag.voxel_count(), plain.voxel_count());
            assert_eq!(dag.root_mip(), plain.root_mip());
            assert_eq!(dag.tree_size().unwrap().grids, plain.grid_count() - plain.stats().far_blocks.unwrap());
            // The structure check accepts it and counts the same voxels and far pointers.
            let checked = PackedOctree::from_cells_shared(6, dag.cells().to_vec()).unwrap();
            assert_eq!(checked.voxel_count(), dag.voxel_count());
            assert_eq!(checked.far_pointer_count(), dag.far_pointer_count());
            assert_eq!(near == 2, dag.far_pointer_count() > 0, "far pointers exercised with near {near}");
            // Every voxel is where it was, and the expansion is the builder's tree bit for bit.
            let mut a = plain.voxels();
            let mut b = dag.voxels();
            a.sort_by_key(|e| e.0);
            b.sort_by_key(|e| e.0);
            assert_eq!(a, b);
            assert_eq!(dag.to_plain(opts).unwrap(), plain);
            // The in-memory serialized form keeps the form.
            let back = PackedOctree::from_bytes(&dag.to_bytes()).unwrap();
            assert!(back.is_shared() && back == dag && back.voxel_count() == dag.voxel_count());
            // Sharing what is shared changes nothing.
            assert_eq!(dag.to_dag(opts).unwrap(), dag);
        }
    }

    /// Hash-consing as the streaming builder closes each grid gives the same buffer as packing
    /// the tree and sharing it afterwards.
    #[test]
    fn the_streaming_build_shares_as_the_tree_does() {
        for near in [MAX_NEAR_OFFSET, 2] {
            let opts = PackOptions { max_near_offset: near, ..Default::default() };
            let mut coded: Vec<(u64, Voxel)> =
                voxels_of(9, 6, 50, 16).into_iter().map(|([x, y, z], v)| (crate::morton::encode(x, y, z), v)).collect();
            coded.sort_by_key(|c| c.0);
            coded.dedup_by_key(|c| c.0);
            let tree = PackedOctree::from_morton_sorted(6, coded.iter().copied(), opts).unwrap();
            let streamed = PackedOctree::from_morton_sorted_shared(6, coded.iter().copied(), opts).unwrap();
            assert!(streamed.is_shared());
            assert!(streamed.grid_count() < tree.grid_count());
            assert_eq!(streamed, tree.to_dag(opts).unwrap());
            assert_eq!(streamed.voxel_count(), coded.len() as u64);
        }
    }

    #[test]
    fn a_tree_with_nothing_to_share_keeps_its_cells() {
        // Distinct colours everywhere: no two leaf grids are equal.
        let voxels: Vec<_> = (0..500u32)
            .map(|i| ([i % 32, (i / 32) * 2 % 32, (i * 7) % 32], Voxel::rgb(i as u8, (i >> 8) as u8, 9)))
            .collect();
        let opts = PackOptions { max_near_offset: 3, ..Default::default() };
        let plain = PackedOctree::from_voxels(5, voxels, opts).unwrap();
        let dag = plain.to_dag(opts).unwrap();
        assert_eq!(dag.cells(), plain.cells());
        assert!(plain.far_pointer_count() > 0);
    }

    #[test]
    fn the_builder_refuses_mixed_levels_and_an_empty_scene_is_one_grid() {
        let mut b = DagBuilder::new(3, PackOptions::default()).unwrap();
        let leaf = b.leaf(&[Some(Voxel::rgb(1, 2, 3)), None, None, None, None, None, None, None]).unwrap();
        assert!(b.branch(0, &[leaf, None, None, None, None, None, None, None]).is_err(), "a leaf under the root");
        assert!(b.branch(2, &[leaf; 8]).is_err(), "a branch at the leaf level");
        let mid = b.branch(1, &[leaf; 8]).unwrap();
        let again = b.branch(1, &[leaf; 8]).unwrap();
        assert_eq!(mid, again);
        assert_eq!(b.shared_hits(), 1);
        assert_eq!(b.voxels(mid.unwrap()), 8);
        let empty = DagBuilder::new(3, PackOptions::default()).unwrap().finish(None).unwrap();
        assert_eq!(empty.cells(), &[0; 9]);
        assert_eq!(empty.voxel_count(), 0);
    }

    /// A shared buffer may reach a grid twice from one level, never from two levels (its
    /// level, and so the size of its cube, would be two things); offsets stay forward.
    #[test]
    fn the_structure_check_of_the_shared_form() {
        let voxel = encode_voxel(Voxel::rgb(5, 6, 7));
        // Depth 3: root (0), two level-1 grids sharing one leaf grid.
        let mut cells = vec![0u32; 4 * CELLS_PER_GRID];
        cells[octant_cell(0)] = encode_branch(1);
        cells[octant_cell(7)] = encode_branch(2);
        cells[CELLS_PER_GRID + octant_cell(0)] = encode_branch(2);
        cells[2 * CELLS_PER_GRID + octant_cell(3)] = encode_branch(1);
        cells[3 * CELLS_PER_GRID + octant_cell(5)] = voxel;
        let shared = PackedOctree::from_cells_shared(3, cells.clone()).unwrap();
        assert_eq!(shared.voxel_count(), 2, "the shared leaf counts twice");
        assert_eq!(shared.tree_size().unwrap().grids, 5);
        assert_eq!(shared.voxels().len(), 2);
        let e = PackedOctree::from_cells(3, cells.clone()).unwrap_err().to_string();
        assert!(e.contains("plain format is a tree"), "{e}");
        // The root reaching the leaf grid too: two levels.
        let mut conflict = cells.clone();
        conflict[octant_cell(1)] = encode_branch(3);
        let e = PackedOctree::from_cells_shared(3, conflict).unwrap_err().to_string();
        assert!(e.contains("another level"), "{e}");
        let mut backward = cells;
        backward[2 * CELLS_PER_GRID + octant_cell(3)] = encode_branch(0);
        assert!(PackedOctree::from_cells_shared(3, backward).is_err());
    }

    #[test]
    fn budgets_are_kept() {
        let voxels = voxels_of(5, 6, 60, 16);
        let plain = PackedOctree::from_voxels(6, voxels, PackOptions::default()).unwrap();
        let dag = plain.to_dag(PackOptions::default()).unwrap();
        let tight = PackOptions { max_bytes: 1000, ..Default::default() };
        assert!(matches!(plain.to_dag(tight), Err(SvoError::OverBudget { .. })));
        assert!(matches!(dag.to_plain(tight), Err(SvoError::OverBudget { .. })));
    }
}
