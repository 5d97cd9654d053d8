//! The two builders of the packed format: from the pointer octree, and straight from voxels in
//! Morton order without building a pointer tree. Both feed the same [`GridWriter`], so equal
//! voxel sets give bit-identical buffers.

use crate::error::SvoError;
use crate::format::encode_voxel;
use crate::morton;
use crate::octree::{Node, Octree, check_depth};
use crate::packed::PackedOctree;
use crate::voxel::Voxel;
use crate::writer::{GridSink, GridWriter, PackOptions, Subtree, Written};

impl PackedOctree {
    /// Packs a pointer octree with the default options.
    pub fn from_octree(tree: &Octree) -> Result<Self, SvoError> {
        Self::from_octree_with(tree, PackOptions::default())
    }

    /// Packs a pointer octree.
    pub fn from_octree_with(tree: &Octree, opts: PackOptions) -> Result<Self, SvoError> {
        let mut w = GridWriter::new(tree.depth(), opts);
        let root = match tree.root() {
            Some(r) => Some(emit(tree, &mut w, r, 0)?),
            None => None,
        };
        w.finish(root)
    }

    /// Packs voxels given as `(Morton code, voxel)` in strictly increasing code order
    /// ([`crate::morton::encode`]), streaming: memory is the output plus one pending grid per
    /// level.
    pub fn from_morton_sorted<I>(depth: u32, voxels: I, opts: PackOptions) -> Result<Self, SvoError>
    where
        I: IntoIterator<Item = (u64, Voxel)>,
    {
        check_depth(depth)?;
        MortonBuilder::fed(depth, GridWriter::new(depth, opts), voxels)?.finish()
    }

    /// [`PackedOctree::from_morton_sorted`] into the shared-subtree form ([`crate::dag`]): each
    /// grid is hash-consed as it closes, so memory is the distinct grids (and the intern table),
    /// never the tree. Gives what [`PackedOctree::to_dag`] gives for the same voxels.
    pub fn from_morton_sorted_shared<I>(depth: u32, voxels: I, opts: PackOptions) -> Result<Self, SvoError>
    where
        I: IntoIterator<Item = (u64, Voxel)>,
    {
        MortonBuilder::fed(depth, crate::DagBuilder::new(depth, opts)?, voxels)?.finish()
    }

    /// Packs voxels in any order (sorted here by Morton code; a later duplicate replaces an
    /// earlier one), without building a pointer tree. Memory: 16 bytes per voxel for the coded
    /// list (sorted in place) plus the packer's output, within [`PackOptions::max_bytes`]; an
    /// allocation the system refuses is an [`SvoError::OverBudget`], not an abort.
    pub fn from_voxels<I>(depth: u32, voxels: I, opts: PackOptions) -> Result<Self, SvoError>
    where
        I: IntoIterator<Item = ([u32; 3], Voxel)>,
    {
        check_depth(depth)?;
        let side = 1u64 << depth;
        // (Morton code, arrival order, voxel): 16 bytes, as (code, voxel) alone would be padded
        // to; sorting on both fields in place orders duplicates by arrival without a stable
        // sort's scratch buffer.
        let mut coded: Vec<(u64, u32, Voxel)> = Vec::new();
        let over = |n: usize| SvoError::OverBudget { bytes: 16 * n as u64, budget: opts.max_bytes };
        let voxels = voxels.into_iter();
        let hint = voxels.size_hint().0;
        if 16 * hint as u64 > opts.max_bytes {
            return Err(over(hint));
        }
        coded.try_reserve_exact(hint).map_err(|_| over(hint))?;
        for ([x, y, z], v) in voxels {
            if u64::from(x) >= side || u64::from(y) >= side || u64::from(z) >= side {
                return Err(SvoError::OutOfBounds { x, y, z, side });
            }
            v.check()?;
            let n = coded.len();
            if n == coded.capacity() {
                let more = n.max(1024);
                if 16 * (n + more) as u64 > opts.max_bytes {
                    return Err(over(n + more));
                }
                coded.try_reserve_exact(more).map_err(|_| over(n + more))?;
            }
            let order = u32::try_from(n).map_err(|_| SvoError::TooManyVoxels { listed: n as u64 + 1 })?;
            coded.push((morton::encode(x, y, z), order, v));
        }
        coded.sort_unstable_by_key(|&(m, order, _)| (m, order));
        // Keep the last of each run of equal codes: `later` is dropped into the run's first
        // entry, which takes its voxel.
        coded.dedup_by(|later, kept| {
            let same = later.0 == kept.0;
            if same {
                kept.2 = later.2;
            }
            same
        });
        let budget = opts.max_bytes.saturating_sub(16 * coded.len() as u64);
        Self::from_morton_sorted(
            depth,
            coded.into_iter().map(|(m, _, v)| (m, v)),
            PackOptions { max_bytes: budget, ..opts },
        )
    }
}

/// Post-order emission of a pointer-tree node.
fn emit(tree: &Octree, w: &mut GridWriter, node: u32, level: u32) -> Result<Written, SvoError> {
    match tree.node(node) {
        Node::Leaf(cells) => w.push_leaf(cells),
        Node::Branch(children) => {
            let mut written = [None; 8];
            for (o, &c) in children.iter().enumerate() {
                if c != u32::MAX {
                    written[o] = Some(emit(tree, w, c, level + 1)?);
                }
            }
            w.push_branch(level, &written)
        }
        Node::Free => unreachable!("a live node points at a freed node"),
    }
}

/// Streaming bottom-up builder over Morton-sorted voxels, writing to a plain or a shared sink.
struct MortonBuilder<S: GridSink> {
    depth: u32,
    w: S,
    /// Encoded voxels of the open leaf grid.
    leaf: [u32; 8],
    /// Written children of the open grid at each interior level `0..depth-1`.
    open: Vec<[Option<S::Node>; 8]>,
    /// Morton code of the last voxel.
    last: Option<u64>,
}

impl<S: GridSink> MortonBuilder<S> {
    fn new(depth: u32, w: S) -> Self {
        MortonBuilder { depth, w, leaf: [0; 8], open: vec![[None; 8]; depth as usize - 1], last: None }
    }

    /// A builder writing to `w` that has taken every one of `voxels`.
    fn fed(depth: u32, w: S, voxels: impl IntoIterator<Item = (u64, Voxel)>) -> Result<Self, SvoError> {
        let mut b = Self::new(depth, w);
        for (code, v) in voxels {
            b.push(code, v)?;
        }
        Ok(b)
    }

    fn push(&mut self, code: u64, v: Voxel) -> Result<(), SvoError> {
        v.check()?;
        if code >> (3 * self.depth) != 0 {
            return Err(SvoError::MortonOutOfRange { code, depth: self.depth });
        }
        if let Some(prev) = self.last {
            if code <= prev {
                return Err(SvoError::NotMortonSorted { previous: prev, code });
            }
            if prev >> 3 != code >> 3 {
                self.close(prev >> 3, Some(code >> 3))?;
            }
        }
        self.leaf[(code & 7) as usize] = encode_voxel(v);
        self.last = Some(code);
        Ok(())
    }

    /// Writes the open leaf grid `leaf_prefix` and every open ancestor that `next` (the next
    /// leaf's prefix, `None` at the end) no longer falls in. Returns the root when `next` is `None`.
    fn close(&mut self, leaf_prefix: u64, next: Option<u64>) -> Result<Option<S::Node>, SvoError> {
        let child = self.w.leaf(&std::mem::take(&mut self.leaf))?;
        self.climb(self.depth - 1, leaf_prefix, child, next)
    }

    /// Puts `child`, the grid of level `child_level` at Morton prefix `cur`, into its open
    /// parent and writes every open ancestor that `next` (the next prefix of that level, `None`
    /// at the end) no longer falls in. Returns the root when `next` is `None`.
    fn climb(
        &mut self,
        child_level: u32,
        cur: u64,
        mut child: S::Node,
        next: Option<u64>,
    ) -> Result<Option<S::Node>, SvoError> {
        let (mut cur, mut nxt) = (cur, next);
        for level in (0..child_level).rev() {
            self.open[level as usize][(cur & 7) as usize] = Some(child);
            cur >>= 3;
            nxt = nxt.map(|n| n >> 3);
            if nxt == Some(cur) {
                return Ok(None);
            }
            let children = std::mem::take(&mut self.open[level as usize]);
            child = self.w.branch(level, &children)?;
        }
        Ok(Some(child))
    }

    fn finish(self) -> Result<PackedOctree, SvoError> {
        let (w, root) = self.close_all()?;
        w.finish(root)
    }

    /// Writes every open grid; the sink and the root.
    fn close_all(mut self) -> Result<(S, Option<S::Node>), SvoError> {
        let root = match self.last {
            Some(last) => self.close(last >> 3, None)?,
            None => None,
        };
        Ok((self.w, root))
    }
}

impl PackedOctree {
    /// Packs the voxels of one cube of side `2^k` (Morton codes relative to its corner, strictly
    /// increasing, as [`PackedOctree::from_morton_sorted`] takes them) into a [`Subtree`] for
    /// [`PackedOctree::from_subtrees`]; `None` when there are none. Cubes are independent, so
    /// many can be packed at once on many threads.
    pub fn subtree<I>(k: u32, voxels: I, opts: PackOptions) -> Result<Option<Subtree>, SvoError>
    where
        I: IntoIterator<Item = (u64, Voxel)>,
    {
        check_depth(k)?;
        let (w, root) = MortonBuilder::fed(k, GridWriter::new(k, opts), voxels)?.close_all()?;
        Ok(root.map(|r| w.into_subtree(r, k)))
    }

    /// [`PackedOctree::subtree`] of a dense cube: `cells` holds all `8^k` slots of the cube in
    /// Morton order, each 0 (empty) or a voxel cell ([`crate::format::encode_voxel`]). The same
    /// subtree, bit for bit, as the voxels listed one by one give, built without a per-voxel
    /// step: every eight slots are a leaf grid, written in the post-order the streaming builder
    /// writes them. Other cells are refused with [`SvoError::InvalidPacked`] (naming the slot
    /// as grid `slot / 8`, cell `slot % 8`).
    pub fn subtree_of_cells(k: u32, cells: &[u32], opts: PackOptions) -> Result<Option<Subtree>, SvoError> {
        check_depth(k)?;
        if cells.len() as u64 != 1u64 << (3 * k) {
            return Err(SvoError::InvalidBytes("a dense cube's slots are not 8^k"));
        }
        let mut w = GridWriter::new(k, opts);
        let root = dense_node(&mut w, k, 0, cells, 0)?;
        Ok(root.map(|r| w.into_subtree(r, k)))
    }

    /// [`PackedOctree::from_subtrees`] of subtrees packed on other threads, each of which may
    /// have failed: the first error stops the stitching and is the result.
    pub fn try_from_subtrees<I>(depth: u32, k: u32, subtrees: I, opts: PackOptions) -> Result<Self, SvoError>
    where
        I: IntoIterator<Item = Result<(u64, Subtree), SvoError>>,
    {
        let mut failed = None;
        let stitched = Self::from_subtrees(
            depth,
            k,
            subtrees.into_iter().map_while(|r| r.map_err(|e| failed = Some(e)).ok()),
            opts,
        );
        match failed {
            Some(e) => Err(e),
            None => stitched,
        }
    }

    /// The octree of depth `depth` whose cubes of side `2^k` are `subtrees`, given as (the cube's
    /// Morton index among the `8^(depth-k)` cubes, its subtree) in strictly increasing index
    /// order, each packed with the same `opts`; cubes not listed are empty. The buffer is bit
    /// for bit what [`PackedOctree::from_morton_sorted`] gives for all their voxels: the
    /// subtrees' grids land in the post-order where the serial packer would write them, with
    /// the upper levels written between them.
    pub fn from_subtrees<I>(depth: u32, k: u32, subtrees: I, opts: PackOptions) -> Result<Self, SvoError>
    where
        I: IntoIterator<Item = (u64, Subtree)>,
    {
        check_depth(depth)?;
        if k == 0 || k > depth {
            return Err(SvoError::UnsupportedDepth { depth: k, max: depth });
        }
        let level = depth - k;
        let mut b = MortonBuilder::new(depth, GridWriter::new(depth, opts));
        let mut pending: Option<(u64, Written)> = None;
        for (code, sub) in subtrees {
            if sub.side_log2() != k {
                return Err(SvoError::UnsupportedDepth { depth: sub.side_log2(), max: k });
            }
            if code >> (3 * level) != 0 {
                return Err(SvoError::MortonOutOfRange { code, depth: level });
            }
            if let Some((prev, root)) = pending.take() {
                if code <= prev {
                    return Err(SvoError::NotMortonSorted { previous: prev, code });
                }
                b.climb(level, prev, root, Some(code))?;
            }
            pending = Some((code, b.w.append(sub)?));
        }
        let root = match pending {
            Some((prev, root)) => b.climb(level, prev, root, None)?,
            None => None,
        };
        b.w.finish(root)
    }
}

/// Writes the grid of tree level `level` (of `k`) over the dense slots `cells` (starting at
/// slot `first` of the cube), its children first; `None` when all are empty.
fn dense_node(
    w: &mut GridWriter,
    k: u32,
    level: u32,
    cells: &[u32],
    first: usize,
) -> Result<Option<Written>, SvoError> {
    if level + 1 == k {
        let leaf: &[u32; 8] = cells.try_into().expect("a leaf's eight slots");
        if leaf.iter().all(|&c| c == 0) {
            return Ok(None);
        }
        if let Some(o) = leaf.iter().position(|&c| c != 0 && !crate::format::is_voxel(c)) {
            return Err(SvoError::InvalidPacked {
                grid: (first / 8) as u64,
                cell: o as u32,
                problem: "a dense cube's slot is neither empty nor a voxel",
            });
        }
        return w.leaf(leaf).map(Some);
    }
    let part = cells.len() / 8;
    let mut children = [None; 8];
    for (o, child) in children.iter_mut().enumerate() {
        *child = dense_node(w, k, level + 1, &cells[o * part..][..part], first + o * part)?;
    }
    if children.iter().all(Option::is_none) {
        return Ok(None);
    }
    w.branch(level, &children).map(Some)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::format::{MAX_NEAR_OFFSET, decode_mip};

    /// A xorshift generator of `u32`s from a nonzero seed.
    fn xorshift(mut h: u32) -> impl FnMut() -> u32 {
        move || {
            h ^= h << 13;
            h ^= h >> 17;
            h ^= h << 5;
            h
        }
    }

    /// Cubes packed apart and stitched give the serial packer's buffer bit for bit, with far
    /// pointers inside the cubes and above them, cubes left empty, and a single cube as the
    /// whole octree; indices out of order or range, and a cube of another size, are errors.
    #[test]
    fn stitched_subtrees_are_the_serial_build() {
        let mut next = xorshift(0x2545_f491);
        let depth = 6;
        let mut coded: Vec<(u64, Voxel)> = (0..3000)
            .map(|_| {
                let (x, y, z) = (next() % 64, next() % 40, next() % 64);
                (morton::encode(x, y, z), Voxel::rgb(x as u8 * 4, y as u8, 7))
            })
            .collect();
        coded.sort_by_key(|c| c.0);
        coded.dedup_by_key(|c| c.0);
        for near in [MAX_NEAR_OFFSET, 3] {
            let opts = PackOptions { max_near_offset: near, ..Default::default() };
            let serial = PackedOctree::from_morton_sorted(depth, coded.iter().copied(), opts).unwrap();
            for k in [1, 3, 4, 6] {
                let shift = 3 * k;
                let (mut cubes, mut dense) = (Vec::new(), Vec::new());
                for cube in 0..1u64 << (3 * (depth - k)) {
                    let inside =
                        coded.iter().filter(|c| c.0 >> shift == cube).map(|&(c, v)| (c & ((1 << shift) - 1), v));
                    let mut slots = vec![0u32; 1 << shift];
                    for (c, v) in inside.clone() {
                        slots[c as usize] = encode_voxel(v);
                    }
                    if let Some(sub) = PackedOctree::subtree(k, inside, opts).unwrap() {
                        cubes.push((cube, sub));
                    }
                    if let Some(sub) = PackedOctree::subtree_of_cells(k, &slots, opts).unwrap() {
                        dense.push((cube, sub));
                    }
                }
                assert!(cubes.len() > 1 || k == depth);
                assert_eq!(cubes.len(), dense.len());
                let stitched = PackedOctree::from_subtrees(depth, k, cubes, opts).unwrap();
                assert_eq!(stitched, serial, "cubes of side 2^{k}, near {near}");
                let of_cells = PackedOctree::from_subtrees(depth, k, dense, opts).unwrap();
                assert_eq!(of_cells, serial, "dense cubes of side 2^{k}, near {near}");
                assert_eq!(of_cells.far_pointer_count(), serial.far_pointer_count());
                assert_eq!(stitched.far_pointer_count(), serial.far_pointer_count());
                assert_eq!(stitched.voxel_count(), serial.voxel_count());
                stitched.validate().unwrap();
            }
            assert!(near == MAX_NEAR_OFFSET || serial.far_pointer_count() > 0);
        }
        let mut slots = vec![0u32; 64];
        assert!(PackedOctree::subtree_of_cells(2, &slots, PackOptions::default()).unwrap().is_none());
        slots[9] = crate::format::encode_branch(1);
        match PackedOctree::subtree_of_cells(2, &slots, PackOptions::default()) {
            Err(SvoError::InvalidPacked { grid: 1, cell: 1, .. }) => {}
            other => panic!("a branch cell among a dense cube's voxels: {other:?}"),
        }
        assert!(PackedOctree::subtree_of_cells(2, &slots[..63], PackOptions::default()).is_err(), "63 slots");
        let sub = |k| PackedOctree::subtree(k, [(0u64, Voxel::rgb(1, 1, 1))], PackOptions::default()).unwrap().unwrap();
        let opts = PackOptions::default();
        assert!(PackedOctree::from_subtrees(depth, 2, [(5, sub(2)), (5, sub(2))], opts).is_err(), "a repeated cube");
        assert!(PackedOctree::from_subtrees(depth, 2, [(1 << 12, sub(2))], opts).is_err(), "past the last cube");
        assert!(PackedOctree::from_subtrees(depth, 2, [(0, sub(3))], opts).is_err(), "a cube of another side");
        let failing = [Ok((0, sub(2))), Err(SvoError::InvalidBytes("a cube that failed")), Ok((9, sub(2)))];
        match PackedOctree::try_from_subtrees(depth, 2, failing, opts) {
            Err(SvoError::InvalidBytes(what)) => assert_eq!(what, "a cube that failed"),
            other => panic!("a failed cube stops the stitching: {other:?}"),
        }
        let fine = [Ok((0, sub(2))), Ok((9, sub(2)))];
        let both = PackedOctree::from_subtrees(depth, 2, [(0, sub(2)), (9, sub(2))], opts).unwrap();
        assert_eq!(PackedOctree::try_from_subtrees(depth, 2, fine, opts).unwrap(), both);
        let empty = PackedOctree::from_subtrees(depth, 2, std::iter::empty(), opts).unwrap();
        assert_eq!(empty.voxel_count(), 0);
    }

    fn two_voxel_tree() -> Octree {
        let mut t = Octree::new(2).unwrap();
        t.insert(0, 0, 0, Voxel::rgb(255, 0, 0)).unwrap();
        t.insert(3, 3, 3, Voxel::rgb(0, 0, 255)).unwrap();
        t
    }

    #[test]
    fn golden_bytes_of_a_tiny_tree() {
        let p = PackedOctree::from_octree(&two_voxel_tree()).unwrap();
        #[rustfmt::skip]
        let expected = [
            // root: mip (coverage 8/255 of 64 slots, linear average of red and blue), octant 0
            // two grids on, octant 7 one grid on.
            0x08bc_00bc, 0x0100_0002, 0, 0, 0, 0, 0, 0, 0x0100_0001,
            // leaf of octant 7: the blue voxel in its octant 7.
            0x2000_00ff, 0, 0, 0, 0, 0, 0, 0, 0x0300_00ff,
            // leaf of octant 0: the red voxel in its octant 0.
            0x20ff_0000, 0x03ff_0000, 0, 0, 0, 0, 0, 0, 0,
        ];
        assert_eq!(p.cells(), &expected);
        assert_eq!(p.voxel_count(), 2);
        let s = p.stats();
        assert_eq!((s.grids, s.bytes, s.far_pointers), (3, 108, 0));
        assert_eq!(s.bytes_per_voxel, 54.0);
    }

    #[test]
    fn builders_agree_and_far_pointers_work_at_a_small_threshold() {
        let mut t = Octree::new(5).unwrap();
        let mut s = 7u64;
        for _ in 0..3000 {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let (x, y, z) = ((s >> 33) as u32 % 32, (s >> 43) as u32 % 32, (s >> 53) as u32 % 32);
            t.insert(x, y, z, Voxel::new([x as u8 * 8, y as u8 * 8, z as u8 * 8], (s % 253) as u8).unwrap()).unwrap();
        }
        for max_near_offset in [1, 2, 5, 40, MAX_NEAR_OFFSET] {
            let opts = PackOptions { max_near_offset, ..Default::default() };
            let a = PackedOctree::from_octree_with(&t, opts).unwrap();
            let b = PackedOctree::from_voxels(5, t.voxels(), opts).unwrap();
            assert_eq!(a, b, "builders disagree at max_near_offset {max_near_offset}");
            a.validate().unwrap();
            assert_eq!(a.voxel_count(), t.len());
            if max_near_offset < 40 {
                assert!(a.stats().far_pointers > 0);
            }
            for ([x, y, z], v) in t.voxels() {
                assert_eq!(a.get(x, y, z), Some(v));
            }
            let mut listed = a.voxels();
            listed.sort_by_key(|&([x, y, z], _)| crate::morton::encode(x, y, z));
            assert_eq!(listed, t.voxels(), "the packed octree lists the same voxels");
            assert_eq!(PackedOctree::from_bytes(&a.to_bytes()).unwrap(), a);
        }
    }

    #[test]
    fn empty_and_full_trees() {
        let empty = PackedOctree::from_octree(&Octree::new(3).unwrap()).unwrap();
        assert_eq!(empty.cells(), &[0; 9]);
        assert_eq!(PackedOctree::from_voxels(3, [], PackOptions::default()).unwrap(), empty);
        let full: Vec<_> = (0..64u64).map(|m| (crate::morton::decode(m), Voxel::rgb(9, 9, 9))).collect();
        let p = PackedOctree::from_voxels(2, full, PackOptions::default()).unwrap();
        assert_eq!(decode_mip(p.cells()[0]).coverage, 255);
        assert_eq!(p.grid_count(), 9);
    }

    #[test]
    fn morton_builder_rejects_bad_input() {
        let v = Voxel::rgb(1, 1, 1);
        let o = PackOptions::default();
        assert!(matches!(
            PackedOctree::from_morton_sorted(2, [(5, v), (5, v)], o),
            Err(SvoError::NotMortonSorted { .. })
        ));
        assert!(matches!(PackedOctree::from_morton_sorted(2, [(64, v)], o), Err(SvoError::MortonOutOfRange { .. })));
        assert!(matches!(PackedOctree::from_voxels(2, [([4, 0, 0], v)], o), Err(SvoError::OutOfBounds { .. })));
        assert!(matches!(PackedOctree::from_voxels(0, [], o), Err(SvoError::UnsupportedDepth { .. })));
    }

    #[test]
    fn a_later_duplicate_replaces_an_earlier_one() {
        let (a, b, c) = (Voxel::rgb(1, 0, 0), Voxel::rgb(0, 2, 0), Voxel::rgb(0, 0, 3));
        let p = PackedOctree::from_voxels(2, [([1, 1, 1], a), ([0, 0, 0], c), ([1, 1, 1], b)], PackOptions::default())
            .unwrap();
        assert_eq!((p.get(1, 1, 1), p.get(0, 0, 0), p.voxel_count()), (Some(b), Some(c), 2));
    }

    #[test]
    fn packing_stops_at_its_memory_budget() {
        let voxels: Vec<_> = (0..4096u64).map(|m| (crate::morton::decode(m * 8), Voxel::rgb(5, 5, 5))).collect();
        let fits = PackedOctree::from_voxels(5, voxels.clone(), PackOptions::default()).unwrap();
        let bytes = 4 * fits.cells().len() as u64;
        let exact = PackOptions { max_bytes: bytes + 100_000, ..Default::default() };
        assert_eq!(PackedOctree::from_voxels(5, voxels.clone(), exact).unwrap(), fits);
        let tight = PackOptions { max_bytes: bytes / 2, ..Default::default() };
        match PackedOctree::from_voxels(5, voxels, tight) {
            Err(SvoError::OverBudget { bytes: b, budget }) => assert!(b > budget && budget <= bytes / 2),
            other => panic!("expected OverBudget, got {other:?}"),
        }
    }

    #[test]
    fn validation_rejects_corrupt_buffers() {
        let good = PackedOctree::from_octree(&two_voxel_tree()).unwrap();
        let mut cells = good.cells().to_vec();
        assert!(PackedOctree::from_cells(2, cells.clone()).is_ok());
        cells[1] = crate::format::encode_branch(9); // past the end
        assert!(PackedOctree::from_cells(2, cells.clone()).is_err());
        let mut cells = good.cells().to_vec();
        cells[8] = 0x0300_00ff; // a voxel above the leaf level is fine at level 0 only for depth 1
        assert!(PackedOctree::from_cells(2, cells).is_err());
        assert!(PackedOctree::from_cells(2, vec![0; 10]).is_err());
        assert!(PackedOctree::from_bytes(b"nope").is_err());
        let mut bytes = good.to_bytes();
        bytes.pop();
        assert!(PackedOctree::from_bytes(&bytes).is_err());
    }

    /// A plain buffer large enough that the check walks its lower levels depth first (a level
    /// of more than [`crate::packed`]'s 256 grids): valid, it gives the builder's counts, with
    /// far pointers too; a branch at the leaf level, a voxel above it and two branches to one
    /// grid, deep in the tree, are refused.
    #[test]
    fn validation_walks_large_trees_depth_first() {
        use crate::format::{CELLS_PER_GRID, TYPE_BRANCH, cell_payload, cell_type, encode_branch};
        let mut next = xorshift(0x1234_5677);
        let depth = 7;
        let mut coded: Vec<(u64, Voxel)> =
            (0..20_000).map(|_| (u64::from(next()) % (1 << 21), Voxel::rgb(next() as u8, 3, 4))).collect();
        coded.sort_by_key(|c| c.0);
        coded.dedup_by_key(|c| c.0);
        for near in [MAX_NEAR_OFFSET, 3] {
            let opts = PackOptions { max_near_offset: near, ..Default::default() };
            let p = PackedOctree::from_morton_sorted(depth, coded.iter().copied(), opts).unwrap();
            let q = PackedOctree::from_cells(depth, p.cells().to_vec()).unwrap();
            assert_eq!((q.voxel_count(), q.far_pointer_count()), (p.voxel_count(), p.far_pointer_count()));
            assert!(near == MAX_NEAR_OFFSET || q.far_pointer_count() > 0);
        }
        let p = PackedOctree::from_morton_sorted(depth, coded.iter().copied(), PackOptions::default()).unwrap();
        // Each grid's level, from its parent's (parents come first; no far pointers here).
        let cells = p.cells().to_vec();
        let grids = cells.len() / CELLS_PER_GRID;
        let mut level = vec![0u32; grids];
        let mut per_level = vec![0usize; depth as usize];
        for g in 0..grids {
            per_level[level[g] as usize] += 1;
            for c in &cells[g * CELLS_PER_GRID + 1..][..8] {
                if cell_type(*c) == TYPE_BRANCH {
                    level[g + cell_payload(*c) as usize] = level[g] + 1;
                }
            }
        }
        assert!(per_level.iter().any(|&n| n > 256), "levels of {per_level:?} grids");
        let last_of = |l: u32| (0..grids).rev().find(|&g| level[g] == l).unwrap();
        let refused = |cells: Vec<u32>, what: &str| {
            let e = PackedOctree::from_cells(depth, cells).unwrap_err().to_string();
            assert!(e.contains(what), "{e}");
        };
        let leaf = last_of(depth - 1);
        let full = (1..9).find(|&o| cells[leaf * CELLS_PER_GRID + o] != 0).unwrap();
        let mut bad = cells.clone();
        bad[leaf * CELLS_PER_GRID + full] = encode_branch(1);
        refused(bad, "a branch at the leaf level");
        let above = last_of(depth - 2);
        let branch = (1..9).find(|&o| cells[above * CELLS_PER_GRID + o] != 0).unwrap();
        let mut bad = cells.clone();
        bad[above * CELLS_PER_GRID + branch] = 0x0300_00ff;
        refused(bad, "a voxel above the leaf level");
        // Two branches of one deep grid to the same child.
        let twice = (0..grids)
            .rev()
            .find(|&g| {
                level[g] == depth - 2 && cells[g * CELLS_PER_GRID + 1..][..8].iter().filter(|&&c| c != 0).count() > 1
            })
            .unwrap();
        let slots: Vec<usize> = (1..9).filter(|&o| cells[twice * CELLS_PER_GRID + o] != 0).collect();
        let mut bad = cells.clone();
        bad[twice * CELLS_PER_GRID + slots[1]] = bad[twice * CELLS_PER_GRID + slots[0]];
        refused(bad, "another branch reaches");
    }

    #[test]
    fn shared_grids_are_refused_in_linear_time() {
        // A chain of 20 grids whose eight octants all branch to the next: as a tree walk it
        // would visit 8^19 grids; the check refuses the second branch to a grid at once.
        let depth = 20;
        use crate::format::CELLS_PER_GRID;
        let mut cells = vec![0u32; 20 * CELLS_PER_GRID];
        for g in 0..19 {
            for o in 0..8 {
                cells[g * CELLS_PER_GRID + 1 + o] = crate::format::encode_branch(1);
            }
        }
        for o in 0..8 {
            cells[19 * CELLS_PER_GRID + 1 + o] = 0x0300_00ff;
        }
        let start = std::time::Instant::now();
        let e = PackedOctree::from_cells(depth, cells).unwrap_err();
        assert!(e.to_string().contains("another branch reaches"), "{e}");
        assert!(start.elapsed().as_secs() < 5);
    }

    #[test]
    fn mip_cells_summarise_their_subtree() {
        let p = PackedOctree::from_octree(&two_voxel_tree()).unwrap();
        let leaf = p.mip_at(3, 3, 3, 1).unwrap();
        assert_eq!((leaf.color, leaf.coverage), ([0, 0, 255], 32));
        assert_eq!(p.mip_at(0, 3, 0, 1), None, "no grid there");
        assert_eq!(p.root_mip().color, [188, 0, 188]);
    }
}
