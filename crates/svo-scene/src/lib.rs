//! # svo-scene — where octrees come from, and where they are seen from
//!
//! - [`SceneSpec`]: what the user names on the command line (`perlin:N[:seed]`,
//!   `terrain:N[:seed]`, or a file), parsed with clear errors.
//! - [`procedural`]: the design's 3D Perlin-noise test scene and a terrain with caves,
//!   generated in parallel straight into Morton order and packed without a pointer tree.
//! - [`vox`]: MagicaVoxel `.vox` files: models, palette, materials, scene graph, Teardown chunks.
//! - [`Camera`]: a pinhole camera, with the orbit default shared with `../shared/peers`.
//!
//! A [`Scene`] is a packed octree plus the extent it was declared with (which default cameras
//! frame), in voxel units: voxel `(i, j, k)` fills `[i, i+1] x [j, j+1] x [k, k+1]`, z up.

mod camera;
pub mod procedural;
mod spec;
pub mod vox;
mod vox_write;

pub use camera::{Camera, CameraBasis, CameraError, Orbit};
pub use spec::{SceneSpec, load};
pub use vox_write::write_vox;

use glam::UVec3;
use svo::PackedOctree;
use thiserror::Error;

/// The depth of the smallest octree holding `extent` (at least 1), or `None` past
/// [`svo::MAX_DEPTH`].
pub fn depth_for(extent: UVec3) -> Option<u32> {
    let side = extent.max_element().next_power_of_two().max(2);
    let depth = side.trailing_zeros();
    (depth <= svo::MAX_DEPTH).then_some(depth)
}

/// A scene ready to render.
#[derive(Clone, Debug)]
pub struct Scene {
    /// A short description (`perlin:256:1`, a file name).
    pub name: String,
    /// The voxels.
    pub octree: PackedOctree,
    /// The declared extent in voxels (at most the octree's side on each axis); cameras frame it.
    pub extent: UVec3,
    /// What the voxels' material ids mean.
    pub materials: svo::MaterialTable,
}

/// What can go wrong making a scene.
#[derive(Debug, Error)]
pub enum SceneError {
    /// The scene spec could not be understood.
    #[error("{0}")]
    BadSpec(String),
    /// The octree refused the scene.
    #[error(transparent)]
    Octree(#[from] svo::SvoError),
    /// A file could not be read.
    #[error("{file}: {source}")]
    Io {
        /// The file.
        file: String,
        /// Why.
        source: std::io::Error,
    },
    /// A `.vox` file is not valid.
    #[error("{file}: {problem}")]
    Vox {
        /// The file.
        file: String,
        /// What is wrong with it.
        problem: String,
    },
}
