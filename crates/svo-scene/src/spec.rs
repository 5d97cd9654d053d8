//! Scene specs as typed on the command line.

use crate::mesh::Mesh;
use crate::procedural::{self, MAX_PROCEDURAL_SIZE};
use crate::voxelize::MeshOptions;
use crate::{Budget, Scene, SceneError};
use std::path::PathBuf;
use svo::PackedOctree;

/// A scene the user named.
#[derive(Clone, Debug, PartialEq)]
pub enum SceneSpec {
    /// `perlin:N[:seed]`: 3D Perlin noise on an N^3 grid.
    Perlin {
        /// Grid side.
        size: u32,
        /// Noise seed.
        seed: u32,
    },
    /// `terrain:N[:seed]`: a height field with caves on an N x N x N/2 grid.
    Terrain {
        /// Grid side.
        size: u32,
        /// Noise seed.
        seed: u32,
    },
    /// `room:N`: a room of glass, metal and a lamp on an N^3 grid ([`procedural::room`]).
    Room {
        /// Grid side.
        size: u32,
    },
    /// `menger:L`: the Menger sponge of level L, in the shared-subtree form ([`crate::menger`]).
    Menger {
        /// Level: the side is 3^L.
        level: u32,
    },
    /// A `.vox` file.
    File(PathBuf),
    /// A triangle mesh (`.obj`, `.gltf`, `.glb`), voxelized with `options`.
    Mesh {
        /// The file.
        path: PathBuf,
        /// Resolution, up axis, solid fill.
        options: MeshOptions,
    },
    /// Another scene, its octree turned into `form` after it is built (`--form`).
    InForm {
        /// The scene.
        scene: Box<SceneSpec>,
        /// The form it is given.
        form: Form,
    },
}

/// The two forms of the packed octree (`docs/FORMAT.md`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Form {
    /// A tree: the design's format.
    Plain,
    /// Shared subtrees ([`svo::dag`]): every distinct subtree stored once.
    Shared,
}

impl Form {
    /// The form of `octree`.
    pub fn of(octree: &PackedOctree) -> Self {
        if octree.is_shared() { Form::Shared } else { Form::Plain }
    }

    /// `plain` or `dag`, as `--form` spells it.
    pub fn name(self) -> &'static str {
        match self {
            Form::Plain => "plain",
            Form::Shared => "dag",
        }
    }

    /// `octree` in this form, within `budget` (the same octree when it already is).
    pub fn apply(self, octree: PackedOctree, budget: &Budget) -> Result<PackedOctree, svo::SvoError> {
        match (self, octree.is_shared()) {
            (Form::Shared, false) => octree.to_dag(budget.pack_options()),
            (Form::Plain, true) => octree.to_plain(budget.pack_options()),
            _ => Ok(octree),
        }
    }

    /// `scene` with its octree in this form, within `budget`, and what the user should be told
    /// when it changed (grids before and after, the time); past the budget, an error naming
    /// `--max-memory`.
    pub fn give(self, mut scene: Scene, budget: &Budget) -> Result<(Scene, Option<String>), SceneError> {
        if Form::of(&scene.octree) == self {
            return Ok((scene, None));
        }
        let start = std::time::Instant::now();
        let grids = scene.octree.grid_count();
        let name = scene.name.clone();
        scene.octree = self.apply(scene.octree, budget).map_err(|e| match e {
            svo::SvoError::OverBudget { .. } => SceneError::BadSpec(format!(
                "{name} in the {} form: {e} (--max-memory sets the budget; the default is 3/4 of the available memory)",
                self.name()
            )),
            e => e.into(),
        })?;
        let note = format!(
            "{name}: {grids} grids made {} in the {} form in {:.2} s",
            scene.octree.grid_count(),
            self.name(),
            start.elapsed().as_secs_f64()
        );
        Ok((scene, Some(note)))
    }
}

impl SceneSpec {
    /// The scene `svoray render` shows when none is named.
    pub fn default_scene() -> Self {
        SceneSpec::Terrain { size: 256, seed: 7 }
    }

    /// The named scene, or the default one when none is named.
    pub fn parse_or_default(s: Option<&str>) -> Result<Self, SceneError> {
        s.map_or(Ok(Self::default_scene()), Self::parse)
    }

    /// The file the scene is read from, if it is one (so outputs never overwrite it).
    pub fn file(&self) -> Option<&std::path::Path> {
        match self {
            SceneSpec::File(p) | SceneSpec::Mesh { path: p, .. } => Some(p),
            SceneSpec::InForm { scene, .. } => scene.file(),
            _ => None,
        }
    }

    /// The octree file (`.svo`) the scene is opened from, if it is one.
    pub fn octree_file(&self) -> Option<&std::path::Path> {
        match self {
            SceneSpec::File(p) if p.extension().is_some_and(|e| e.eq_ignore_ascii_case("svo")) => Some(p),
            SceneSpec::InForm { scene, .. } => scene.octree_file(),
            _ => None,
        }
    }

    /// The voxelizer's options, for a mesh; `None` for any other scene.
    pub fn mesh_options_mut(&mut self) -> Option<&mut MeshOptions> {
        match self {
            SceneSpec::Mesh { options, .. } => Some(options),
            SceneSpec::InForm { scene, .. } => scene.mesh_options_mut(),
            _ => None,
        }
    }

    /// This scene, its octree given `form` once built.
    pub fn in_form(self, form: Form) -> Self {
        match self {
            SceneSpec::InForm { scene, .. } => SceneSpec::InForm { scene, form },
            scene => SceneSpec::InForm { scene: Box::new(scene), form },
        }
    }

    /// Parses `perlin:N[:seed]`, `terrain:N[:seed]`, `room:N`, `menger:L` or a path.
    pub fn parse(s: &str) -> Result<Self, SceneError> {
        let generator = |name: &str, rest: &str| -> Result<(u32, u32), SceneError> {
            let usage = || format!("{name}:N[:seed] expects a size N from 2 to {MAX_PROCEDURAL_SIZE}, got '{s}'");
            let mut parts = rest.split(':');
            let size: u32 = parts.next().and_then(|p| p.parse().ok()).ok_or_else(|| SceneError::BadSpec(usage()))?;
            if !(2..=MAX_PROCEDURAL_SIZE).contains(&size) {
                return Err(SceneError::BadSpec(usage()));
            }
            let seed = match parts.next() {
                None => 1,
                Some(p) => p.parse().map_err(|_| SceneError::BadSpec(format!("{name}: seed '{p}' is not a number")))?,
            };
            if parts.next().is_some() {
                return Err(SceneError::BadSpec(usage()));
            }
            Ok((size, seed))
        };
        if let Some(rest) = s.strip_prefix("perlin:") {
            let (size, seed) = generator("perlin", rest)?;
            Ok(SceneSpec::Perlin { size, seed })
        } else if let Some(rest) = s.strip_prefix("terrain:") {
            let (size, seed) = generator("terrain", rest)?;
            Ok(SceneSpec::Terrain { size, seed })
        } else if let Some(rest) = s.strip_prefix("room:") {
            let size = rest.parse().map_err(|_| {
                SceneError::BadSpec(format!(
                    "room:N expects a size N from 8 to {}, got '{s}'",
                    procedural::MAX_ROOM_SIZE
                ))
            })?;
            Ok(SceneSpec::Room { size })
        } else if let Some(rest) = s.strip_prefix("menger:") {
            let max = crate::menger::MAX_MENGER_LEVEL;
            match rest.parse() {
                Ok(level) if (1..=max).contains(&level) => Ok(SceneSpec::Menger { level }),
                _ => Err(SceneError::BadSpec(format!("menger:L expects a level L from 1 to {max}, got '{s}'"))),
            }
        } else if s.is_empty() {
            Err(SceneError::BadSpec("empty scene name".into()))
        } else if Mesh::is_mesh_path(std::path::Path::new(s)) {
            Ok(SceneSpec::Mesh { path: PathBuf::from(s), options: MeshOptions::default() })
        } else {
            Ok(SceneSpec::File(PathBuf::from(s)))
        }
    }
}

impl std::fmt::Display for SceneSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SceneSpec::Perlin { size, seed } => write!(f, "perlin:{size}:{seed}"),
            SceneSpec::Terrain { size, seed } => write!(f, "terrain:{size}:{seed}"),
            SceneSpec::Room { size } => write!(f, "room:{size}"),
            SceneSpec::Menger { level } => write!(f, "menger:{level}"),
            SceneSpec::File(p) => write!(f, "{}", p.display()),
            SceneSpec::Mesh { path, options } => write!(f, "{}@{}", path.display(), options.resolution),
            SceneSpec::InForm { scene, .. } => write!(f, "{scene}"),
        }
    }
}

/// Makes the scene a spec names, within the machine's default [`Budget`].
pub fn load(spec: &SceneSpec) -> Result<Scene, SceneError> {
    load_with(spec, &Budget::machine_default())
}

/// Makes the scene a spec names, within `budget`.
pub fn load_with(spec: &SceneSpec, budget: &Budget) -> Result<Scene, SceneError> {
    load_with_notes(spec, budget).map(|(scene, _)| scene)
}

/// Makes the scene a spec names, within `budget`, with what the user should be told about it:
/// warnings met loading (a missing texture) and, for a mesh, what the voxelizer did.
pub fn load_with_notes(spec: &SceneSpec, budget: &Budget) -> Result<(Scene, Vec<String>), SceneError> {
    let (mut scene, notes) = make(spec, budget)?;
    // A plain tree built here gets its empty cells' skip codes (`PackedOctree::with_skips`):
    // the same hits in fewer steps. An octree file keeps what it holds (`svoray build` wrote
    // them from a scene made here), the shared form holds none.
    scene.octree = scene.octree.with_skips();
    Ok((scene, notes))
}

/// The scene of `spec`, as its source makes it.
fn make(spec: &SceneSpec, budget: &Budget) -> Result<(Scene, Vec<String>), SceneError> {
    let scene = match spec {
        // The generators hash-cons as they stream: the tree is never held.
        SceneSpec::InForm { scene, form: Form::Shared } if let SceneSpec::Perlin { size, seed } = **scene => {
            procedural::perlin_in_form(size, seed, budget, Form::Shared)?
        }
        SceneSpec::InForm { scene, form: Form::Shared } if let SceneSpec::Terrain { size, seed } = **scene => {
            procedural::terrain_in_form(size, seed, budget, Form::Shared)?
        }
        SceneSpec::InForm { scene, form } => {
            let (built, mut notes) = make(scene, budget)?;
            // A conversion walks the whole tree: a file's cells are checked first, named if bad.
            if let Some(p) = scene.octree_file() {
                crate::check_svo(p, &built)?;
            }
            let (built, note) = form.give(built, budget)?;
            notes.extend(note);
            return Ok((built, notes));
        }
        SceneSpec::Perlin { size, seed } => procedural::perlin_within(*size, *seed, budget)?,
        SceneSpec::Terrain { size, seed } => procedural::terrain_within(*size, *seed, budget)?,
        SceneSpec::Room { size } => procedural::room(*size, budget)?,
        SceneSpec::Menger { level } => crate::menger::menger(*level, budget)?,
        SceneSpec::File(p) if spec.octree_file().is_some() => crate::open_svo_deferred(p)?,
        SceneSpec::File(p) => crate::vox::load_vox_with(p, budget)?,
        SceneSpec::Mesh { path, options } => {
            let start = std::time::Instant::now();
            let mesh = Mesh::load(path, budget)?;
            let loaded = start.elapsed().as_secs_f64();
            let mut notes: Vec<String> =
                mesh.warnings.iter().map(|w| format!("warning: {}: {w}", path.display())).collect();
            let (scene, stats) =
                crate::voxelize::voxelize(spec.to_string(), &mesh, options, budget).map_err(|e| match e {
                    SceneError::Vox { problem, .. } => SceneError::Vox { file: path.display().to_string(), problem },
                    e => e,
                })?;
            let total = start.elapsed().as_secs_f64();
            notes.push(format!(
                "{}: {} triangles read in {:.2} s, voxelized at {} in {:.2} s: {} surface voxels{}",
                path.display(),
                stats.triangles,
                loaded,
                options.resolution,
                total - loaded,
                stats.surface_voxels,
                if options.solid { format!(", {} inside", stats.interior_voxels) } else { String::new() }
            ));
            return Ok((scene, notes));
        }
    };
    Ok((scene, Vec::new()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_generators_and_paths() {
        assert_eq!(SceneSpec::parse("perlin:64").unwrap(), SceneSpec::Perlin { size: 64, seed: 1 });
        assert_eq!(SceneSpec::parse("terrain:128:9").unwrap(), SceneSpec::Terrain { size: 128, seed: 9 });
        assert_eq!(SceneSpec::parse("a/b.vox").unwrap(), SceneSpec::File("a/b.vox".into()));
        for bad in ["perlin:", "perlin:0", "perlin:x", "perlin:64:y", "perlin:64:1:2", "terrain:99999999", ""] {
            assert!(SceneSpec::parse(bad).is_err(), "{bad} should be rejected");
        }
        assert_eq!(SceneSpec::parse("perlin:64:3").unwrap().to_string(), "perlin:64:3");
        assert_eq!(SceneSpec::parse("room:32").unwrap(), SceneSpec::Room { size: 32 });
        assert_eq!(SceneSpec::parse("room:32").unwrap().to_string(), "room:32");
        assert!(SceneSpec::parse("room:x").is_err());
        for bad in [0, 7, 257] {
            assert!(load_with(&SceneSpec::Room { size: bad }, &Budget::machine_default()).is_err(), "room:{bad}");
        }
    }
}
