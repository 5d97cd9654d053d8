//! The pointer-based octree: the editable form, one node per non-empty grid.
//!
//! Nodes live in an arena and point at their children by index; a leaf node holds the eight
//! voxels of one 2x2x2 block. Nodes are allocated when the first voxel below them is inserted
//! and freed (to a free list) when the last one is removed. Packing turns this into the
//! runtime format ([`crate::PackedOctree::from_octree`]).

use crate::error::SvoError;
use crate::format::{MAX_DEPTH, decode_voxel, encode_voxel, octant_of};
use crate::voxel::Voxel;

/// "No node".
const NIL: u32 = u32::MAX;

#[derive(Clone, Debug)]
pub(crate) enum Node {
    /// Interior node: child node per octant, or `NIL`.
    Branch([u32; 8]),
    /// Leaf node: an encoded voxel cell per octant, 0 where empty.
    Leaf([u32; 8]),
    /// On the free list.
    Free,
}

/// An editable sparse voxel octree over the cube `[0, 2^depth)^3` of integer voxel coordinates.
#[derive(Clone, Debug)]
pub struct Octree {
    depth: u32,
    nodes: Vec<Node>,
    free: Vec<u32>,
    root: u32,
    voxels: u64,
}

/// Checks that `depth` is supported.
pub(crate) fn check_depth(depth: u32) -> Result<(), SvoError> {
    if depth == 0 || depth > MAX_DEPTH {
        return Err(SvoError::UnsupportedDepth { depth, max: MAX_DEPTH });
    }
    Ok(())
}

impl Octree {
    /// An empty octree of side `2^depth`, `depth` in `1..=MAX_DEPTH`.
    pub fn new(depth: u32) -> Result<Self, SvoError> {
        check_depth(depth)?;
        Ok(Octree { depth, nodes: Vec::new(), free: Vec::new(), root: NIL, voxels: 0 })
    }

    /// Number of levels of grids: voxels are the cells of level `depth - 1`.
    pub fn depth(&self) -> u32 {
        self.depth
    }

    /// Side of the cube in voxels.
    pub fn side(&self) -> u64 {
        1u64 << self.depth
    }

    /// Number of voxels stored.
    pub fn len(&self) -> u64 {
        self.voxels
    }

    /// Whether no voxel is stored.
    pub fn is_empty(&self) -> bool {
        self.voxels == 0
    }

    /// Number of live nodes (allocated and not freed).
    pub fn node_count(&self) -> usize {
        self.nodes.len() - self.free.len()
    }

    fn check(&self, x: u32, y: u32, z: u32) -> Result<(), SvoError> {
        let side = self.side();
        if u64::from(x) >= side || u64::from(y) >= side || u64::from(z) >= side {
            return Err(SvoError::OutOfBounds { x, y, z, side });
        }
        Ok(())
    }

    /// The octant of `(x, y, z)` at tree level `level`.
    #[inline]
    fn octant(&self, x: u32, y: u32, z: u32, level: u32) -> usize {
        octant_of(x, y, z, self.depth - 1 - level) as usize
    }

    fn alloc(&mut self, node: Node) -> u32 {
        if let Some(i) = self.free.pop() {
            self.nodes[i as usize] = node;
            i
        } else {
            self.nodes.push(node);
            (self.nodes.len() - 1) as u32
        }
    }

    fn new_node(&mut self, level: u32) -> u32 {
        let node = if level + 1 == self.depth { Node::Leaf([0; 8]) } else { Node::Branch([NIL; 8]) };
        self.alloc(node)
    }

    /// Stores `voxel` at `(x, y, z)`, returning the voxel it replaced.
    pub fn insert(&mut self, x: u32, y: u32, z: u32, voxel: Voxel) -> Result<Option<Voxel>, SvoError> {
        self.check(x, y, z)?;
        voxel.check()?;
        if self.root == NIL {
            self.root = self.new_node(0);
        }
        let mut node = self.root;
        for level in 0..self.depth {
            let o = self.octant(x, y, z, level);
            match &mut self.nodes[node as usize] {
                Node::Leaf(cells) => {
                    let old = std::mem::replace(&mut cells[o], encode_voxel(voxel));
                    if old == 0 {
                        self.voxels += 1;
                        return Ok(None);
                    }
                    return Ok(Some(decode_voxel(old)));
                }
                Node::Branch(children) => {
                    let child = children[o];
                    node = if child == NIL {
                        let c = self.new_node(level + 1);
                        if let Node::Branch(children) = &mut self.nodes[node as usize] {
                            children[o] = c;
                        }
                        c
                    } else {
                        child
                    };
                }
                Node::Free => unreachable!("a live node points at a freed node"),
            }
        }
        unreachable!("the walk ends at a leaf at level depth - 1")
    }

    /// The voxel at `(x, y, z)`, if any.
    pub fn get(&self, x: u32, y: u32, z: u32) -> Result<Option<Voxel>, SvoError> {
        self.check(x, y, z)?;
        let mut node = self.root;
        let mut level = 0;
        while node != NIL {
            let o = self.octant(x, y, z, level);
            match &self.nodes[node as usize] {
                Node::Leaf(cells) => return Ok((cells[o] != 0).then(|| decode_voxel(cells[o]))),
                Node::Branch(children) => node = children[o],
                Node::Free => unreachable!("a live node points at a freed node"),
            }
            level += 1;
        }
        Ok(None)
    }

    /// Removes the voxel at `(x, y, z)`, returning it. Nodes left empty are freed.
    pub fn remove(&mut self, x: u32, y: u32, z: u32) -> Result<Option<Voxel>, SvoError> {
        self.check(x, y, z)?;
        let mut path = [(NIL, 0usize); MAX_DEPTH as usize];
        let mut node = self.root;
        let mut level = 0u32;
        let removed = loop {
            if node == NIL {
                return Ok(None);
            }
            let o = self.octant(x, y, z, level);
            path[level as usize] = (node, o);
            match &mut self.nodes[node as usize] {
                Node::Leaf(cells) => {
                    let old = std::mem::take(&mut cells[o]);
                    if old == 0 {
                        return Ok(None);
                    }
                    break decode_voxel(old);
                }
                Node::Branch(children) => node = children[o],
                Node::Free => unreachable!("a live node points at a freed node"),
            }
            level += 1;
        };
        self.voxels -= 1;
        // Free the nodes that became empty, bottom up.
        for l in (0..=level as usize).rev() {
            let (n, _) = path[l];
            let empty = match &self.nodes[n as usize] {
                Node::Leaf(cells) => cells.iter().all(|&c| c == 0),
                Node::Branch(children) => children.iter().all(|&c| c == NIL),
                Node::Free => unreachable!(),
            };
            if !empty {
                break;
            }
            self.nodes[n as usize] = Node::Free;
            self.free.push(n);
            if l == 0 {
                self.root = NIL;
            } else {
                let (parent, po) = path[l - 1];
                if let Node::Branch(children) = &mut self.nodes[parent as usize] {
                    children[po] = NIL;
                }
            }
        }
        Ok(Some(removed))
    }

    /// The root node, if the octree is not empty.
    pub(crate) fn root(&self) -> Option<u32> {
        (self.root != NIL).then_some(self.root)
    }

    /// A node by index.
    pub(crate) fn node(&self, i: u32) -> &Node {
        &self.nodes[i as usize]
    }

    /// Every voxel with its coordinates, in Morton order.
    pub fn voxels(&self) -> Vec<([u32; 3], Voxel)> {
        let mut out = Vec::with_capacity(self.voxels as usize);
        if let Some(r) = self.root() {
            self.collect(r, [0; 3], 0, &mut out);
        }
        out
    }

    fn collect(&self, node: u32, base: [u32; 3], level: u32, out: &mut Vec<([u32; 3], Voxel)>) {
        let half = 1u32 << (self.depth - 1 - level);
        let at = |o: usize| {
            [
                base[0] + (o as u32 & 1) * half,
                base[1] + (o as u32 >> 1 & 1) * half,
                base[2] + (o as u32 >> 2 & 1) * half,
            ]
        };
        match &self.nodes[node as usize] {
            Node::Leaf(cells) => {
                for (o, &c) in cells.iter().enumerate() {
                    if c != 0 {
                        out.push((at(o), decode_voxel(c)));
                    }
                }
            }
            Node::Branch(children) => {
                for (o, &c) in children.iter().enumerate() {
                    if c != NIL {
                        self.collect(c, at(o), level + 1, out);
                    }
                }
            }
            Node::Free => unreachable!(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn insert_get_remove() {
        let mut t = Octree::new(4).unwrap();
        let v = Voxel::rgb(1, 2, 3);
        assert_eq!(t.insert(3, 9, 15, v).unwrap(), None);
        assert_eq!(t.get(3, 9, 15).unwrap(), Some(v));
        assert_eq!(t.get(3, 9, 14).unwrap(), None);
        let w = Voxel::new([9, 9, 9], 7).unwrap();
        assert_eq!(t.insert(3, 9, 15, w).unwrap(), Some(v));
        assert_eq!(t.len(), 1);
        assert_eq!(t.node_count(), 4);
        assert_eq!(t.remove(3, 9, 15).unwrap(), Some(w));
        assert_eq!(t.remove(3, 9, 15).unwrap(), None);
        assert_eq!(t.len(), 0);
        assert_eq!(t.node_count(), 0, "removing the last voxel frees every node");
    }

    #[test]
    fn removal_frees_only_empty_nodes() {
        let mut t = Octree::new(3).unwrap();
        t.insert(0, 0, 0, Voxel::rgb(1, 1, 1)).unwrap();
        t.insert(7, 7, 7, Voxel::rgb(2, 2, 2)).unwrap();
        assert_eq!(t.node_count(), 5);
        t.remove(7, 7, 7).unwrap();
        assert_eq!(t.node_count(), 3);
        assert_eq!(t.get(0, 0, 0).unwrap(), Some(Voxel::rgb(1, 1, 1)));
        // Freed nodes are reused.
        t.insert(7, 0, 7, Voxel::rgb(3, 3, 3)).unwrap();
        assert_eq!(t.node_count(), 5);
        assert_eq!(t.nodes.len(), 5);
    }

    #[test]
    fn errors_not_panics() {
        assert!(matches!(Octree::new(0), Err(SvoError::UnsupportedDepth { .. })));
        assert!(matches!(Octree::new(MAX_DEPTH + 1), Err(SvoError::UnsupportedDepth { .. })));
        let mut t = Octree::new(MAX_DEPTH).unwrap();
        let side = 1u32 << MAX_DEPTH;
        assert!(t.insert(side - 1, side - 1, side - 1, Voxel::rgb(1, 1, 1)).is_ok());
        assert!(matches!(t.insert(side, 0, 0, Voxel::rgb(1, 1, 1)), Err(SvoError::OutOfBounds { .. })));
        assert!(matches!(t.get(0, u32::MAX, 0), Err(SvoError::OutOfBounds { .. })));
        assert!(matches!(t.remove(0, 0, side), Err(SvoError::OutOfBounds { .. })));
        let bad = Voxel { color: [0; 3], material: 253 };
        assert!(matches!(t.insert(0, 0, 0, bad), Err(SvoError::MaterialOutOfRange { material: 253 })));
        assert_eq!(t.len(), 1);
    }

    #[test]
    fn depth_one_is_a_single_leaf() {
        let mut t = Octree::new(1).unwrap();
        for (i, (x, y, z)) in [(0, 0, 0), (1, 0, 0), (0, 1, 1), (1, 1, 1)].into_iter().enumerate() {
            t.insert(x, y, z, Voxel::rgb(i as u8, 0, 0)).unwrap();
        }
        assert_eq!(t.node_count(), 1);
        assert_eq!(t.voxels().len(), 4);
    }
}
