//! The one error type of the octree crate.

use thiserror::Error;

/// Everything that can go wrong when building, packing or reading an octree.
#[derive(Debug, Error, Clone, PartialEq, Eq)]
pub enum SvoError {
    /// The requested depth is outside `1..=MAX_DEPTH`.
    #[error("octree depth {depth} is not supported (supported: 1 to {max})")]
    UnsupportedDepth {
        /// The depth asked for.
        depth: u32,
        /// The largest depth supported.
        max: u32,
    },
    /// A voxel coordinate lies outside the cube of side `2^depth`.
    #[error("voxel ({x}, {y}, {z}) is outside the octree's cube of side {side}")]
    OutOfBounds {
        /// X coordinate.
        x: u32,
        /// Y coordinate.
        y: u32,
        /// Z coordinate.
        z: u32,
        /// Side of the cube, `2^depth`.
        side: u64,
    },
    /// A material id that the packed format cannot store.
    #[error(
        "material id {material} does not fit in a packed cell (at most {} materials)",
        crate::format::MAX_MATERIALS
    )]
    MaterialOutOfRange {
        /// The id given.
        material: u8,
    },
    /// Voxels handed to the Morton-order builder were not strictly increasing in Morton code.
    #[error("voxels are not in strictly increasing Morton order (code {code:#x} after {previous:#x})")]
    NotMortonSorted {
        /// The code before.
        previous: u64,
        /// The offending code.
        code: u64,
    },
    /// A Morton code names a voxel outside the cube.
    #[error("Morton code {code:#x} is outside an octree of depth {depth}")]
    MortonOutOfRange {
        /// The code.
        code: u64,
        /// The octree's depth.
        depth: u32,
    },
    /// The packed octree would have more grids than 32-bit cell indices can address.
    #[error("the packed octree would need {grids} grids; at most {max} fit 32-bit cell indices")]
    TooLarge {
        /// Grids needed.
        grids: u64,
        /// Grids allowed.
        max: u64,
    },
    /// Packing would pass its memory budget ([`crate::PackOptions::max_bytes`]), or the system
    /// refused the memory.
    #[error("packing the octree needs more than {bytes} bytes, over its memory budget of {budget} bytes")]
    OverBudget {
        /// Bytes the packer would hold with the next step.
        bytes: u64,
        /// The budget.
        budget: u64,
    },
    /// More voxels were listed than one unsorted build takes.
    #[error("{listed} voxels listed in one build; at most 2^32 are taken (use a Morton-ordered source)")]
    TooManyVoxels {
        /// Voxels listed so far.
        listed: u64,
    },
    /// A packed buffer failed validation.
    #[error("invalid packed octree: grid {grid}, cell {cell}: {problem}")]
    InvalidPacked {
        /// Grid index.
        grid: u64,
        /// Cell index within the grid (0..9).
        cell: u32,
        /// What is wrong.
        problem: &'static str,
    },
    /// Cells taken on trust are a valid octree, but not the one their source declared.
    #[error(
        "the cells hold {voxels} voxels and {far_pointers} far pointers where {declared_voxels} and \
         {declared_far_pointers} are declared"
    )]
    CountsDiffer {
        /// Voxels found.
        voxels: u64,
        /// Far pointers found.
        far_pointers: u64,
        /// Voxels declared.
        declared_voxels: u64,
        /// Far pointers declared.
        declared_far_pointers: u64,
    },
    /// A serialized octree is malformed.
    #[error("invalid serialized octree: {0}")]
    InvalidBytes(&'static str),
}
