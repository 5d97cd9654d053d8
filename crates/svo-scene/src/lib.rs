//! # svo-scene — where octrees come from, and where they are seen from
//!
//! - [`SceneSpec`]: what the user names on the command line (`perlin:N[:seed]`,
//!   `terrain:N[:seed]`, `room:N`, `menger:L`, or a file), parsed with clear errors.
//! - [`procedural`]: the design's 3D Perlin-noise test scene and a terrain with caves,
//!   generated in parallel straight into Morton order and packed without a pointer tree; a
//!   room of materials for global illumination.
//! - [`menger`]: `menger:L`, the Menger sponge of level L (up to 3^12 on a side), built straight
//!   into the shared-subtree form: the scene of ten billion voxels and more.
//! - [`material`]: what a voxel's material id means (diffuse, metal, glass, emission).
//! - [`vox`]: MagicaVoxel `.vox` files: models, palette, materials, scene graph, Teardown chunks.
//! - [`mesh`], [`voxelize`]: OBJ and glTF triangle meshes, voxelized conservatively (no holes),
//!   optionally filled, in parallel bricks streamed into the packer.
//! - [`write_svo`], [`open_svo`]: scenes as octree files, opened by a memory map.
//! - [`Camera`]: a pinhole camera, with the orbit default shared with `../shared/peers`.
//! - [`Budget`]: the memory a scene build may hold; every source estimates its cost against it
//!   before allocating.
//!
//! A [`Scene`] is a packed octree plus the extent it was declared with (which default cameras
//! frame), in voxel units: voxel `(i, j, k)` fills `[i, i+1] x [j, j+1] x [k, k+1]`, z up.

mod budget;
mod camera;
mod gltf;
mod grid_noise;
pub mod material;
pub mod menger;
pub mod mesh;
pub mod procedural;
mod spec;
mod svo_file;
pub mod vox;
mod vox_write;
pub mod voxelize;

pub use budget::{BUILD_BYTES_PER_VOXEL, Budget, Bytes, MAX_INSTANCES};
pub use camera::{Camera, CameraBasis, CameraError, Orbit};
pub use material::{Material, MaterialTable, Surface};
pub use spec::{Form, SceneSpec, load, load_with, load_with_notes};
pub use svo_file::{check_svo, open_svo, open_svo_deferred, write_svo};
pub use vox_write::write_vox;

use glam::UVec3;
use svo::PackedOctree;
use thiserror::Error;

/// The depth of the smallest octree holding `extent` (at least 1), or `None` past
/// [`svo::MAX_DEPTH`].
pub fn depth_for(extent: UVec3) -> Option<u32> {
    let side = extent.max_element().checked_next_power_of_two()?.max(2);
    let depth = side.trailing_zeros();
    (depth <= svo::MAX_DEPTH).then_some(depth)
}

/// Reads a scene file: only a regular file (a directory, FIFO, socket or device is refused before
/// it is opened, so nothing blocks), and only one whose size fits `budget`.
pub fn read_regular_file(path: &std::path::Path, budget: &Budget, what: &str) -> Result<Vec<u8>, SceneError> {
    use std::io::Read;
    let file = path.display().to_string();
    let io = |e: std::io::Error| SceneError::Io { file: file.clone(), error: e };
    let meta = std::fs::metadata(path).map_err(io)?;
    let kind = meta.file_type();
    if !kind.is_file() {
        let is = if kind.is_dir() { "a directory" } else { special_file_kind(&kind) };
        return Err(SceneError::Vox { file, problem: format!("is {is}, not {what}") });
    }
    budget
        .check(meta.len(), || format!("reading the {}-byte file", meta.len()))
        .map_err(|problem| SceneError::Vox { file: file.clone(), problem })?;
    let f = std::fs::File::open(path).map_err(io)?;
    // Checked again on the open file: the path may have been replaced in between.
    if !f.metadata().map_err(io)?.is_file() {
        return Err(SceneError::Vox { file, problem: format!("is not a regular file, not {what}") });
    }
    let mut bytes = Vec::new();
    bytes.try_reserve_exact(meta.len() as usize).map_err(|_| SceneError::Vox {
        file: file.clone(),
        problem: format!("no memory to read its {} bytes", meta.len()),
    })?;
    f.take(meta.len()).read_to_end(&mut bytes).map_err(io)?;
    Ok(bytes)
}

#[cfg(unix)]
fn special_file_kind(kind: &std::fs::FileType) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    if kind.is_fifo() {
        "a FIFO"
    } else if kind.is_socket() {
        "a socket"
    } else if kind.is_block_device() || kind.is_char_device() {
        "a device"
    } else {
        "not a regular file"
    }
}

#[cfg(not(unix))]
fn special_file_kind(_: &std::fs::FileType) -> &'static str {
    "not a regular file"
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
    pub materials: MaterialTable,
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
    /// A file could not be read. (The I/O error is part of the message, not a separate cause,
    /// so that a chain of causes prints it once.)
    #[error("{file}: {error}")]
    Io {
        /// The file.
        file: String,
        /// Why.
        error: std::io::Error,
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
