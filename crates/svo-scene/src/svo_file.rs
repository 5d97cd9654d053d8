//! Scenes as octree files (`.svo`, [`svo::file`]): written by `svoray build`, opened by a memory
//! map wherever a scene is taken. The header carries the scene's extent, name and material table
//! (each material as its [`Surface::record`] and emission).

use crate::material::{Material, MaterialTable, Surface};
use crate::{Scene, SceneError};
use glam::UVec3;
use std::path::Path;
use svo::file::{FileError, FileMeta};

/// Writes `scene` to `path` atomically; returns the bytes written.
pub fn write_svo(path: &Path, scene: &Scene) -> Result<u64, SceneError> {
    let materials = scene
        .materials
        .iter()
        .map(|m| {
            let r = m.surface.record();
            [r[0], r[1], r[2], r[3], m.emission]
        })
        .collect();
    let meta = FileMeta { extent: scene.extent.to_array(), materials, name: scene.name.clone() };
    svo::file::write(path, &scene.octree, &meta).map_err(|e| error(path, e))
}

fn error(path: &Path, e: FileError) -> SceneError {
    match e {
        FileError::Io(error) => SceneError::Io { file: path.display().to_string(), error },
        FileError::Invalid(problem) => SceneError::Vox { file: path.display().to_string(), problem },
    }
}

/// Opens an octree file as a scene (its cells mapped, its structure checked); with `verify`, the
/// cells' checksum too (reading every page).
pub fn open_svo(path: &Path, verify: bool) -> Result<Scene, SceneError> {
    let opened = svo::file::open(path).map_err(|e| error(path, e))?;
    if verify {
        opened.verify_cells().map_err(|e| error(path, e))?;
    }
    scene_of(path, opened)
}

/// Opens an octree file as a scene without reading its cells ([`svo::file::open_deferred`]):
/// the header and material table are checked, the cells are taken on trust until
/// [`check_svo`]. Rays traced meanwhile are safe whatever the cells hold; what walks the whole
/// tree checks it first.
pub fn open_svo_deferred(path: &Path) -> Result<Scene, SceneError> {
    let opened = svo::file::open_deferred(path).map_err(|e| error(path, e))?;
    scene_of(path, opened)
}

/// Checks the structure of a scene opened from `path` by [`open_svo_deferred`] (one parallel
/// pass over its cells, once: at once when already checked), naming the file if it fails.
pub fn check_svo(path: &Path, scene: &Scene) -> Result<(), SceneError> {
    svo::file::check(&scene.octree).map_err(|e| error(path, e))
}

fn scene_of(path: &Path, opened: svo::file::Opened) -> Result<Scene, SceneError> {
    let bad = |problem: String| SceneError::Vox { file: path.display().to_string(), problem };
    let mut materials = MaterialTable::default();
    for (i, r) in opened.meta.materials.iter().enumerate() {
        let surface = Surface::from_record([r[0], r[1], r[2], r[3]])
            .ok_or_else(|| bad(format!("material {i} is not one svoray knows")))?;
        let m = Material { surface, emission: if r[4].is_finite() { r[4].max(0.0) } else { 0.0 } };
        if i == 0 {
            continue; // id 0 is always plain diffuse
        }
        if materials.intern(m) != Some(i as u8) {
            return Err(bad(format!("material {i} repeats an earlier one (corrupt table)")));
        }
    }
    let side = opened.octree.side();
    let e = opened.meta.extent;
    if e.iter().any(|&x| x == 0 || u64::from(x) > side) {
        return Err(bad(format!("declares an extent {e:?} outside its octree of side {side}")));
    }
    let name = path.file_name().map_or_else(|| opened.meta.name.clone(), |n| n.to_string_lossy().into_owned());
    Ok(Scene { name, octree: opened.octree, extent: UVec3::from(e), materials })
}
