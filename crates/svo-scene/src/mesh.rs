//! Triangle meshes as scene sources: Wavefront OBJ (with its MTL) and glTF 2.0, loaded into one
//! [`Mesh`] that [`crate::voxelize`] turns into voxels.
//!
//! Every file is read through [`crate::read_regular_file`] within the [`Budget`] (the MTL, the
//! glTF buffers and the textures too), and the mesh is checked before it sizes anything:
//! finite positions, indices in range, at least one triangle.
//!
//! Materials map onto svoray's ([`Material`]) as `docs/MESHES.md` lists:
//! - OBJ: `Kd` (times `map_Kd`) is the colour; `Ke` makes it emissive (colour `Ke` normalised,
//!   emission its largest component); `d < 1` or `illum` 4/6/7/9 makes it glass (`Ni` its index
//!   of refraction, `1 - d` its transparency when `d < 1`); `Pm > 0` makes it metal (`Pr` its
//!   roughness, else from `Ns`). No material: grey (180, 180, 180), as `../shared/peers`.
//! - glTF: `baseColorFactor` (times `baseColorTexture`) is the colour; `emissiveFactor` (times
//!   `KHR_materials_emissive_strength`) makes it emissive; `KHR_materials_transmission` makes it
//!   glass (`KHR_materials_ior`, roughness); `metallicFactor >= 0.5` makes it metal.

use crate::material::{Material, Surface};
use crate::{Budget, SceneError};
use glam::{Mat4, Vec2, Vec3};
use std::path::{Path, PathBuf};

/// The colour a triangle without a material gets (sRGB 180, the peers' grey).
pub const DEFAULT_COLOR: [u8; 3] = [180, 180, 180];

/// Most triangles a mesh may have (the voxelizer indexes them with `u32`).
pub const MAX_TRIANGLES: usize = u32::MAX as usize / 2;

/// An RGBA8 texture, sampled by nearest texel with wrap-around.
#[derive(Clone, Debug)]
pub struct Texture {
    width: u32,
    height: u32,
    /// Linear RGB per texel, row 0 at the top of the image.
    texels: Vec<[f32; 3]>,
}

impl Texture {
    /// The linear colour at texture coordinate `uv` (v up, as OBJ and glTF differ: see
    /// [`MeshMaterial::flip_v`]).
    pub fn sample(&self, uv: Vec2) -> Vec3 {
        let u = uv.x - uv.x.floor();
        let v = uv.y - uv.y.floor();
        let x = ((u * self.width as f32) as u32).min(self.width - 1);
        let y = ((v * self.height as f32) as u32).min(self.height - 1);
        Vec3::from(self.texels[(y * self.width + x) as usize])
    }

    /// Width and height in texels.
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }
}

/// A mesh material: a colour, an optional texture and what the surface does.
#[derive(Clone, Debug)]
pub struct MeshMaterial {
    /// Its name in the file.
    pub name: String,
    /// Linear colour (multiplies the texture).
    pub color: Vec3,
    /// The colour texture, if any.
    pub texture: Option<std::sync::Arc<Texture>>,
    /// Whether texture row 0 is v = 1 (OBJ) rather than v = 0 (glTF).
    pub flip_v: bool,
    /// Surface and emission.
    pub material: Material,
}

impl MeshMaterial {
    /// The grey diffuse material of triangles that name none.
    pub fn default_grey() -> Self {
        MeshMaterial {
            name: "default".into(),
            color: Vec3::from(DEFAULT_COLOR.map(srgb_to_linear)),
            texture: None,
            flip_v: false,
            material: Material::DIFFUSE,
        }
    }

    /// The linear colour at texture coordinate `uv`.
    pub fn color_at(&self, uv: Vec2) -> Vec3 {
        match &self.texture {
            Some(t) => self.color * t.sample(if self.flip_v { Vec2::new(uv.x, 1.0 - uv.y) } else { uv }),
            None => self.color,
        }
    }
}

/// A triangle mesh: positions in the file's units, optional texture coordinates per vertex, and
/// a material per triangle.
#[derive(Clone, Debug, Default)]
pub struct Mesh {
    /// Vertex positions.
    pub positions: Vec<Vec3>,
    /// Texture coordinates, one per position, or empty.
    pub uvs: Vec<Vec2>,
    /// Triangles as indices into `positions`.
    pub triangles: Vec<[u32; 3]>,
    /// Each triangle's index into `materials`.
    pub triangle_materials: Vec<u32>,
    /// The materials (at least one).
    pub materials: Vec<MeshMaterial>,
    /// Warnings met loading (a missing texture, a material mapped to a simpler one).
    pub warnings: Vec<String>,
}

impl Mesh {
    /// Whether `path` names a mesh file this module reads (by its extension).
    pub fn is_mesh_path(path: &Path) -> bool {
        matches!(extension(path).as_deref(), Some("obj" | "gltf" | "glb"))
    }

    /// Loads an OBJ, glTF or GLB file, checked.
    pub fn load(path: &Path, budget: &Budget) -> Result<Mesh, SceneError> {
        if !Self::is_mesh_path(path) {
            return Err(bad(path, "is not a mesh (.obj, .gltf or .glb)"));
        }
        let bytes = crate::read_regular_file(path, budget, "a mesh")?;
        Self::from_bytes(&bytes, path, budget)
    }

    /// Parses a mesh file's bytes, checked; `path` gives the format (by its extension), the name
    /// in messages and the directory the files it names (MTL, textures, buffers) are read from.
    pub fn from_bytes(bytes: &[u8], path: &Path, budget: &Budget) -> Result<Mesh, SceneError> {
        let mesh = match extension(path).as_deref() {
            Some("obj") => parse_obj(bytes, path, budget)?,
            Some("gltf" | "glb") => crate::gltf::parse(bytes, path, budget)?,
            _ => return Err(bad(path, "is not a mesh (.obj, .gltf or .glb)")),
        };
        mesh.check().map_err(|problem| bad(path, &problem))?;
        Ok(mesh)
    }

    /// Checks what the voxelizer relies on: finite positions and coordinates, indices in range,
    /// at least one triangle, a material for every triangle.
    pub fn check(&self) -> Result<(), String> {
        if self.triangles.is_empty() {
            return Err("has no triangles".into());
        }
        if self.triangles.len() > MAX_TRIANGLES {
            return Err(format!("has {} triangles, more than {MAX_TRIANGLES}", self.triangles.len()));
        }
        if let Some(i) = self.positions.iter().position(|p| !p.is_finite()) {
            return Err(format!("vertex {} has a position that is not a finite number ({})", i + 1, self.positions[i]));
        }
        if !self.uvs.is_empty() && self.uvs.len() != self.positions.len() {
            return Err("has texture coordinates for some vertices only".into());
        }
        if let Some(i) = self.uvs.iter().position(|p| !p.is_finite()) {
            return Err(format!("vertex {} has a texture coordinate that is not a finite number", i + 1));
        }
        let n = self.positions.len() as u64;
        if let Some(t) = self.triangles.iter().position(|t| t.iter().any(|&i| u64::from(i) >= n)) {
            return Err(format!("triangle {} names a vertex past the {n} there are", t + 1));
        }
        if self.triangle_materials.len() != self.triangles.len()
            || self.triangle_materials.iter().any(|&m| m as usize >= self.materials.len())
        {
            return Err("has a triangle without a material".into());
        }
        Ok(())
    }

    /// The smallest and largest corner of the box around every position.
    pub fn bounds(&self) -> (Vec3, Vec3) {
        self.positions
            .iter()
            .fold((Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)), |(lo, hi), &p| (lo.min(p), hi.max(p)))
    }

    /// Appends another mesh's triangles, transformed by `m` (glTF nodes).
    pub(crate) fn append_transformed(
        &mut self,
        positions: &[Vec3],
        uvs: Option<&[Vec2]>,
        tris: &[[u32; 3]],
        material: u32,
        m: Mat4,
    ) {
        let base = self.positions.len() as u32;
        self.positions.extend(positions.iter().map(|&p| m.transform_point3(p)));
        if uvs.is_some() || !self.uvs.is_empty() {
            // Keep uvs aligned with positions once any part has them.
            self.uvs.resize(base as usize, Vec2::ZERO);
            match uvs {
                Some(uv) => {
                    self.uvs.extend(uv.iter().copied().chain(std::iter::repeat(Vec2::ZERO)).take(positions.len()))
                }
                None => self.uvs.resize(self.positions.len(), Vec2::ZERO),
            }
        }
        self.triangles.extend(tris.iter().map(|t| t.map(|i| i + base)));
        self.triangle_materials.extend(std::iter::repeat_n(material, tris.len()));
    }
}

fn extension(path: &Path) -> Option<String> {
    path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase())
}

pub(crate) fn bad(path: &Path, problem: &str) -> SceneError {
    SceneError::Vox { file: path.display().to_string(), problem: problem.to_string() }
}

/// sRGB byte to linear.
pub(crate) fn srgb_to_linear(c: u8) -> f32 {
    let c = f32::from(c) / 255.0;
    if c <= 0.04045 { c / 12.92 } else { ((c + 0.055) / 1.055).powf(2.4) }
}

/// Linear to the nearest sRGB byte: the byte whose encoded range holds `l`, by the 255 linear
/// values halfway between neighbouring bytes (exact, and no `powf` per voxel). A table over
/// 4096 linear buckets gives where to start looking.
pub(crate) fn linear_to_srgb(l: f32) -> u8 {
    struct Tables {
        midpoints: [f32; 256],
        start: [u8; 4097],
    }
    static T: std::sync::LazyLock<Tables> = std::sync::LazyLock::new(|| {
        let midpoints = std::array::from_fn(|i| {
            let c = (i as f64 + 0.5) / 255.0;
            if i == 255 {
                f32::INFINITY
            } else {
                (if c <= 0.04045 { c / 12.92 } else { ((c + 0.055) / 1.055).powf(2.4) }) as f32
            }
        });
        let start = std::array::from_fn(|b| midpoints.partition_point(|&m| m < b as f32 / 4096.0) as u8);
        Tables { midpoints, start }
    });
    let t = &*T;
    let l = l.clamp(0.0, 1.0);
    let mut i = t.start[(l * 4096.0) as usize] as usize;
    while t.midpoints[i] < l {
        i += 1;
    }
    i as u8
}

/// Decodes a texture image (PNG or JPEG) within the budget: its size is read from the header and
/// checked before the pixels are.
pub(crate) fn decode_texture(bytes: &[u8], budget: &Budget) -> Result<Texture, String> {
    let reader = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| format!("cannot read the image: {e}"))?;
    let mut limits = image::Limits::default();
    limits.max_alloc = Some(budget.bytes.min(1 << 32));
    limits.max_image_width = Some(1 << 15);
    limits.max_image_height = Some(1 << 15);
    let mut reader = reader;
    reader.limits(limits);
    let img = reader.decode().map_err(|e| format!("cannot decode the image: {e}"))?;
    let rgb = img.to_rgb8();
    let (width, height) = rgb.dimensions();
    if width == 0 || height == 0 {
        return Err("the image is empty".into());
    }
    let texels = rgb.pixels().map(|p| p.0.map(srgb_to_linear)).collect();
    Ok(Texture { width, height, texels })
}

/// Reads a file that a mesh names (MTL, texture, buffer), relative to the mesh's directory.
pub(crate) fn read_beside(mesh: &Path, name: &str, budget: &Budget) -> Result<(PathBuf, Vec<u8>), SceneError> {
    let path = mesh.parent().unwrap_or(Path::new("")).join(name.trim());
    let bytes = crate::read_regular_file(&path, budget, "a file the mesh names")?;
    Ok((path, bytes))
}

fn parse_obj(bytes: &[u8], path: &Path, budget: &Budget) -> Result<Mesh, SceneError> {
    let mut warnings = Vec::new();
    let mtl_errors = std::cell::RefCell::new(Vec::new());
    let opts = tobj::LoadOptions { triangulate: true, single_index: true, ignore_points: true, ignore_lines: true };
    let (models, materials) = tobj::load_obj_buf(&mut std::io::Cursor::new(bytes), &opts, |mtl| {
        match read_beside(path, &mtl.to_string_lossy(), budget) {
            Ok((_, b)) => tobj::load_mtl_buf(&mut std::io::Cursor::new(b)),
            Err(e) => {
                mtl_errors.borrow_mut().push(e.to_string());
                Err(tobj::LoadError::OpenFileFailed)
            }
        }
    })
    .map_err(|e| bad(path, &format!("is not a valid OBJ file: {e}")))?;
    for e in mtl_errors.into_inner() {
        warnings.push(format!("{e}; its materials are grey"));
    }
    let materials = materials.unwrap_or_default();
    let mut mesh = Mesh { materials: vec![MeshMaterial::default_grey()], ..Default::default() };
    for m in &materials {
        let (mm, w) = obj_material(path, m, budget);
        warnings.extend(w);
        mesh.materials.push(mm);
    }
    for model in &models {
        let m = &model.mesh;
        if m.positions.len() % 3 != 0 || m.indices.len() % 3 != 0 {
            return Err(bad(path, &format!("object '{}' is not made of triangles", model.name)));
        }
        let positions: Vec<Vec3> = m.positions.chunks_exact(3).map(|c| Vec3::new(c[0], c[1], c[2])).collect();
        let uvs: Option<Vec<Vec2>> = (m.texcoords.len() == 2 * positions.len() && !positions.is_empty())
            .then(|| m.texcoords.chunks_exact(2).map(|c| Vec2::new(c[0], c[1])).collect());
        let tris: Vec<[u32; 3]> = m.indices.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let n = positions.len() as u32;
        if let Some(t) = tris.iter().position(|t| t.iter().any(|&i| i >= n)) {
            return Err(bad(
                path,
                &format!("object '{}': face {} names a vertex that does not exist", model.name, t + 1),
            ));
        }
        let material = match m.material_id {
            Some(id) if id < materials.len() => id as u32 + 1,
            _ => 0,
        };
        mesh.append_transformed(&positions, uvs.as_deref(), &tris, material, Mat4::IDENTITY);
    }
    mesh.warnings = warnings;
    Ok(mesh)
}

fn obj_material(path: &Path, m: &tobj::Material, budget: &Budget) -> (MeshMaterial, Vec<String>) {
    let mut warnings = Vec::new();
    let param = |k: &str| m.unknown_param.get(k).and_then(|v| v.trim().parse::<f32>().ok()).filter(|v| v.is_finite());
    let finite3 = |c: Option<[f32; 3]>| c.map(Vec3::from).filter(|c| c.is_finite()).map(|c| c.max(Vec3::ZERO));
    let mut color = finite3(m.diffuse).unwrap_or(Vec3::splat(0.8));
    let texture = m.diffuse_texture.as_deref().and_then(|name| {
        let loaded = read_beside(path, name, budget)
            .map_err(|e| e.to_string())
            .and_then(|(p, b)| decode_texture(&b, budget).map_err(|e| format!("{}: {e}", p.display())));
        match loaded {
            Ok(t) => Some(std::sync::Arc::new(t)),
            Err(e) => {
                warnings.push(format!("material '{}': texture {e}; using its colour", m.name));
                None
            }
        }
    });
    let emissive = finite3(m.emissive).filter(|e| e.max_element() > 0.0);
    let dissolve = m.dissolve.filter(|d| d.is_finite()).map(|d| d.clamp(0.0, 1.0)).unwrap_or(1.0);
    let illum_glass = matches!(m.illumination_model, Some(4 | 6 | 7 | 9));
    let material = if let Some(e) = emissive {
        let peak = e.max_element();
        color = e / peak;
        Material { surface: Surface::Diffuse, emission: peak }
    } else if dissolve < 1.0 || illum_glass {
        let ior = m.optical_density.filter(|n| n.is_finite() && *n >= 1.0).unwrap_or(1.5);
        let transparency = if dissolve < 1.0 { 1.0 - dissolve } else { 1.0 };
        Material { surface: Surface::Glass { ior, roughness: 0.0, transparency }, emission: 0.0 }
    } else if let Some(pm) = param("Pm").filter(|p| *p > 0.0) {
        let roughness = param("Pr")
            .or_else(|| m.shininess.filter(|s| s.is_finite() && *s >= 0.0).map(|ns| (2.0 / (ns + 2.0)).sqrt()))
            .unwrap_or(0.5);
        Material {
            surface: Surface::Metal { roughness: roughness.clamp(0.0, 1.0), metalness: pm.min(1.0) },
            emission: 0.0,
        }
    } else {
        Material::DIFFUSE
    };
    let mm = MeshMaterial { name: m.name.clone(), color, texture, flip_v: true, material };
    (mm, warnings)
}

#[cfg(test)]
mod tests {
    #[test]
    fn srgb_encoding_is_the_nearest_byte() {
        for i in 0..=255u8 {
            let l = super::srgb_to_linear(i);
            assert_eq!(super::linear_to_srgb(l), i);
        }
        for k in 0..=100_000 {
            let l = k as f32 / 100_000.0;
            let c = if l <= 0.003_130_8 { l * 12.92 } else { 1.055 * l.powf(1.0 / 2.4) - 0.055 };
            let want = (c * 255.0 + 0.5) as u8;
            let got = super::linear_to_srgb(l);
            assert!(got.abs_diff(want) <= 1, "{l}: {got} vs {want}");
        }
        assert_eq!(super::linear_to_srgb(-1.0), 0);
        assert_eq!(super::linear_to_srgb(7.0), 255);
    }
}
