//! # svo — the sparse voxel octree
//!
//! Owns the octree and nothing else: no rendering, and no file I/O but its own file form.
//!
//! - [`Octree`]: the editable pointer-based octree (insert, get, remove voxels).
//! - [`PackedOctree`]: the runtime format, a flat `u32` array of 9-cell grids (bits in
//!   [`format`](mod@format), drawn in `docs/FORMAT.md`), built from an [`Octree`] or straight from voxels in
//!   Morton order; it uploads unchanged to a GPU storage buffer.
//! - Traversal of the packed octree: [`PackedOctree::trace`] (first hit),
//!   [`PackedOctree::occluded`] (any hit, for shadows), [`PackedOctree::trace_exit`] (where a ray
//!   inside solid voxels leaves them), in 32-bit fixed point ([`traverse`]);
//!   [`PackedOctree::trace_batch`], the same first hits for many rays, walked 16 (AVX-512) or 8
//!   (AVX2) at a time in SIMD lanes; and
//!   [`PackedOctree::trace_float`], the float-coordinate variant kept for comparison. Every walk
//!   but the float one leaves a box of empty space at once where an empty cell's skip codes say
//!   so ([`PackedOctree::with_skips`] writes them; `format::skip_code`).
//! - [`dag`]: the shared-subtree form (a sparse voxel DAG): every distinct subtree stored once,
//!   in the same cells, so the same traversal reads it; built by hash-consing
//!   ([`DagBuilder`], [`PackedOctree::to_dag`]).
//! - [`file`]: the octree file (`.svo`): a versioned, checksummed header and the cells as they
//!   lie in memory, written atomically and opened by a memory map, its structure checked at
//!   once ([`file::open`]) or later ([`file::open_deferred`], [`PackedOctree::check`]): every
//!   walk is safe on cells taken on trust, and what walks the whole tree checks them first.
//! - `reference` (feature `reference`, on in this crate's tests): a dense grid and an
//!   Amanatides–Woo DDA, the oracle the traversal tests check against.
//!
//! Coordinates: voxel `(i, j, k)` fills `[i, i+1] x [j, j+1] x [k, k+1]` of a cube of side
//! `2^depth`, `depth` in `1..=MAX_DEPTH`.

mod build;
pub mod dag;
mod error;
pub mod file;
pub mod format;
mod mip;
pub mod morton;
mod octree;
mod packed;
mod ray;
#[cfg(any(test, feature = "reference"))]
pub mod reference;
mod skip;
#[cfg(test)]
mod test_rng;
pub mod traverse;
mod traverse_batch;
mod traverse_float;
mod voxel;
mod writer;

pub use dag::{DagBuilder, NodeId, TreeSize};
pub use error::SvoError;
pub use format::MAX_GRIDS;
pub use format::{MAX_DEPTH, MAX_MATERIALS, Mip};
pub use glam;
pub use mip::ColorSum;
pub use octree::Octree;
pub use packed::{GridCursor, PackStats, PackedOctree};
pub use ray::{Exit, Hit, Ray, Span};
pub use traverse_batch::{Kernel, KernelTime};
pub use voxel::Voxel;
pub use writer::{PackOptions, Subtree};
