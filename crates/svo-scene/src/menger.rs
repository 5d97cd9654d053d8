//! `menger:L`: the Menger sponge of level `L` in a cube of side `3^L`, built straight into the
//! shared-subtree form ([`svo::dag`]) without listing its `20^L` voxels (level 8: 6561^3,
//! 2.56e10 voxels).
//!
//! Voxel `(x, y, z)` of the sponge is solid unless, at some base-3 digit position, two or more of
//! its coordinates have the digit 1. Write `M(v)` for the set of digit positions where `v` has
//! a 1: the voxel is solid exactly when `M(x)`, `M(y)` and `M(z)` are pairwise disjoint. An
//! octree node is a cube `[a, a+s)` on each axis, so its content is fixed by the three *windows*
//! `M(a), ..., M(a+s-1)`; and a digit position that only one axis's window ever sets (or that
//! none does) cannot empty any voxel, so dropping it from all three windows leaves the content as
//! it was. Nodes are memoised by their three windows with those positions dropped: the builder
//! visits each distinct window triple once, however many places of the sponge it occurs at,
//! and the [`DagBuilder`] merges whatever equal subtrees the windows still tell apart.
//!
//! Colours depend only on the two lowest digits (kept in every window), so they share as the
//! shape does: which of the 27 sub-cubes of its 3x3x3 block a voxel is, at the two finest scales.

use crate::{Budget, MaterialTable, Scene, SceneError};
use glam::UVec3;
use std::collections::HashMap;
use svo::{DagBuilder, NodeId, Voxel};

/// Deepest level: `3^12 = 531441` fits an octree of depth 20 ([`svo::MAX_DEPTH`]).
pub const MAX_MENGER_LEVEL: u32 = 12;

/// Marks a position past the sponge's side in a window (kills the voxel whatever the rest).
const OUTSIDE: u16 = 1 << 15;
/// Digit positions kept in every window: the colours read them.
const KEEP: u16 = 0b11;

/// The digit positions where `v` has a base-3 digit 1, as bits.
fn ones(mut v: u32, level: u32) -> u16 {
    let mut m = 0u16;
    for d in 0..level {
        if v % 3 == 1 {
            m |= 1 << d;
        }
        v /= 3;
    }
    m
}

/// Whether the voxel with these digit sets is solid.
fn solid(x: u16, y: u16, z: u16) -> bool {
    (x | y | z) & OUTSIDE == 0 && x & y == 0 && x & z == 0 && y & z == 0
}

/// The voxel's colour: which sub-cube it is at the two finest scales (a corner, or the middle of
/// an edge, of its 3x3x3 block).
fn color(x: u16, y: u16, z: u16) -> Voxel {
    let edges = |bit: u16| [x, y, z].iter().filter(|&&m| m & bit != 0).count();
    match (edges(1), edges(2)) {
        (0, 0) => Voxel::rgb(214, 186, 140),
        (1, 0) => Voxel::rgb(176, 132, 96),
        (0, _) => Voxel::rgb(150, 158, 172),
        _ => Voxel::rgb(98, 108, 138),
    }
}

/// Per level of the octree, each aligned window's digit sets: `any[i]` (set somewhere in the
/// window) and `all[i]` (set at every position of the window inside the sponge), `i` the
/// window's index along the axis; `inside[i]` whether any of it lies inside.
struct Windows {
    any: Vec<u16>,
    all: Vec<u16>,
    inside: Vec<bool>,
}

struct Menger {
    level: u32,
    side: u32,
    depth: u32,
    /// `ones` of every coordinate inside the sponge.
    digits: Vec<u16>,
    /// By octree level (0: the root).
    windows: Vec<Windows>,
    /// (octree level, window start, kept digit positions) -> window id.
    window_ids: HashMap<(u32, u32, u16), u32>,
    /// Window contents -> id (a window's masks, kept positions only).
    window_table: HashMap<Vec<u16>, u32>,
    /// (octree level, window ids) -> node.
    nodes: HashMap<(u32, [u32; 3]), Option<NodeId>>,
    dag: DagBuilder,
}

impl Menger {
    fn new(level: u32, budget: &Budget) -> Result<Self, SceneError> {
        let side = 3u32.pow(level);
        let depth = crate::depth_for(UVec3::splat(side)).expect("3^12 fits the deepest octree");
        let digits: Vec<u16> = (0..side).map(|v| ones(v, level)).collect();
        // Windows of side 1 (the voxels), then doubling up to the root.
        let mut per_side =
            vec![Windows { any: digits.clone(), all: digits.clone(), inside: vec![true; side as usize] }];
        for _ in 0..depth {
            let w = per_side.last().expect("one level at least");
            let n = w.any.len().div_ceil(2);
            let mut next = Windows { any: vec![0; n], all: vec![0; n], inside: vec![false; n] };
            for i in 0..n {
                let (lo, hi) = (2 * i, 2 * i + 1);
                let hi_in = hi < w.any.len() && w.inside[hi];
                next.inside[i] = w.inside[lo] || hi_in;
                next.any[i] = w.any[lo] | if hi_in { w.any[hi] } else { 0 };
                next.all[i] = if hi_in { w.all[lo] & w.all[hi] } else { w.all[lo] };
            }
            per_side.push(next);
        }
        // per_side[k] has windows of side 2^k, octree level depth - k.
        per_side.reverse();
        Ok(Menger {
            level,
            side,
            depth,
            digits,
            windows: per_side,
            window_ids: HashMap::new(),
            window_table: HashMap::new(),
            nodes: HashMap::new(),
            dag: DagBuilder::new(depth, budget.pack_options())?,
        })
    }

    /// The id of the window of octree level `l` starting at `start`, with only the digit
    /// positions `keep` (plus [`OUTSIDE`]).
    fn window(&mut self, l: u32, start: u32, keep: u16) -> u32 {
        if let Some(&id) = self.window_ids.get(&(l, start, keep)) {
            return id;
        }
        let len = 1u32 << (self.depth - l);
        let masks: Vec<u16> = (start..start + len)
            .map(|v| if v < self.side { self.digits[v as usize] & keep } else { OUTSIDE })
            .collect();
        let next = self.window_table.len() as u32;
        let id = *self.window_table.entry(masks).or_insert(next);
        self.window_ids.insert((l, start, keep), id);
        id
    }

    /// The node of octree level `l` whose cube starts at `at`.
    fn node(&mut self, l: u32, at: [u32; 3]) -> Result<Option<NodeId>, SceneError> {
        let shift = self.depth - l;
        let w = &self.windows[l as usize];
        let idx = at.map(|a| (a >> shift) as usize);
        if idx.iter().any(|&i| i >= w.inside.len() || !w.inside[i]) {
            return Ok(None);
        }
        let [ax, ay, az] = idx.map(|i| w.any[i]);
        let [cx, cy, cz] = idx.map(|i| w.all[i]);
        if (cx & cy) | (cx & cz) | (cy & cz) != 0 {
            return Ok(None);
        }
        let keep = (ax & ay) | (ax & az) | (ay & az) | KEEP;
        let ids = [0, 1, 2].map(|a| self.window(l, at[a], keep));
        if let Some(&n) = self.nodes.get(&(l, ids)) {
            return Ok(n);
        }
        let half = 1u32 << (shift - 1);
        let node = if l + 1 == self.depth {
            let mut voxels = [None; 8];
            for (o, v) in voxels.iter_mut().enumerate() {
                let p = [0, 1, 2].map(|a| at[a] + (o as u32 >> a & 1) * half);
                let m = p.map(|c| if c < self.side { self.digits[c as usize] } else { OUTSIDE });
                if solid(m[0], m[1], m[2]) {
                    *v = Some(color(m[0], m[1], m[2]));
                }
            }
            self.dag.leaf(&voxels)?
        } else {
            let mut children = [None; 8];
            for (o, c) in children.iter_mut().enumerate() {
                let p = [0, 1, 2].map(|a| at[a] + (o as u32 >> a & 1) * half);
                *c = self.node(l + 1, p)?;
            }
            self.dag.branch(l, &children)?
        };
        self.nodes.insert((l, ids), node);
        Ok(node)
    }
}

/// Builds `menger:level` (1 to [`MAX_MENGER_LEVEL`]) in the shared-subtree form, within `budget`.
pub fn menger(level: u32, budget: &Budget) -> Result<Scene, SceneError> {
    if !(1..=MAX_MENGER_LEVEL).contains(&level) {
        return Err(SceneError::BadSpec(format!(
            "menger:L expects a level L from 1 to {MAX_MENGER_LEVEL}, got {level}"
        )));
    }
    let mut m = Menger::new(level, budget)?;
    let root = m.node(0, [0; 3])?;
    let side = m.side;
    let octree = m.dag.finish(root)?;
    debug_assert_eq!(octree.voxel_count(), 20u64.pow(m.level));
    Ok(Scene {
        name: format!("menger:{level}"),
        octree,
        extent: UVec3::splat(side),
        materials: MaterialTable::default(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The sponge by its definition: no digit position with two or more 1s.
    fn by_definition(x: u32, y: u32, z: u32, level: u32) -> bool {
        let (mut x, mut y, mut z) = (x, y, z);
        for _ in 0..level {
            if [x % 3, y % 3, z % 3].iter().filter(|&&d| d == 1).count() >= 2 {
                return false;
            }
            (x, y, z) = (x / 3, y / 3, z / 3);
        }
        true
    }

    #[test]
    fn every_voxel_is_where_the_definition_puts_it() {
        for level in 1..=4u32 {
            let s = menger(level, &Budget::unlimited()).unwrap();
            let o = &s.octree;
            assert!(o.is_shared());
            assert_eq!(o.voxel_count(), 20u64.pow(level));
            let side = 3u32.pow(level);
            for z in 0..o.side() as u32 {
                for y in 0..o.side() as u32 {
                    for x in 0..o.side() as u32 {
                        let want = x < side && y < side && z < side && by_definition(x, y, z, level);
                        let got = o.get(x, y, z);
                        assert_eq!(got.is_some(), want, "level {level} ({x}, {y}, {z})");
                        if let Some(v) = got {
                            let m = [x, y, z].map(|c| ones(c, level));
                            assert_eq!(v, color(m[0], m[1], m[2]));
                        }
                    }
                }
            }
            // The same voxels as the plain builder packs from the list, bit for bit.
            let plain = o.to_plain(Default::default()).unwrap();
            let listed = svo::PackedOctree::from_voxels(o.depth(), o.voxels(), Default::default()).unwrap();
            assert_eq!(plain, listed);
            assert_eq!(o.to_dag(Default::default()).unwrap().grid_count(), o.grid_count(), "nothing left to share");
        }
    }

    #[test]
    fn deep_levels_stay_small() {
        let s = menger(7, &Budget::unlimited()).unwrap();
        assert_eq!(s.octree.voxel_count(), 20u64.pow(7));
        // 1.28e9 voxels; its plain form would hold hundreds of millions of grids.
        let tree = s.octree.tree_size().unwrap();
        assert!(
            s.octree.grid_count() * 500 < tree.grids,
            "{} grids for a tree of {}",
            s.octree.grid_count(),
            tree.grids
        );
        assert!(menger(0, &Budget::unlimited()).is_err() && menger(13, &Budget::unlimited()).is_err());
    }
}
