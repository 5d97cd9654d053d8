//! Materials: what a voxel's material id means to a renderer.
//!
//! The packed format stores only an id per voxel (0..=252); a [`MaterialTable`] beside the
//! octree gives each id its surface. Id 0 is always plain diffuse.
//!
//! A new kind of surface is a [`Surface`] variant with its name in [`Surface::KINDS`] and its
//! [`Surface::record`] (the generated shader contract and the GPU's material table follow
//! from them), then its scattering in the two path tracers (`svo-cpu/src/gi.rs`,
//! `svo-gpu/shaders/gi.wgsl`); and its `.vox` mapping (`vox.rs`) if `.vox` files can name it.

use svo::MAX_MATERIALS;

/// How a surface scatters light.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Surface {
    /// Lambertian, albedo = the voxel's colour.
    Diffuse,
    /// Mirror reflection tinted by the voxel's colour, blurred by `roughness` (0 mirror .. 1 very
    /// fuzzy), blended with diffuse by `metalness` (1 pure metal).
    Metal {
        /// Fuzz of the reflection, 0..1.
        roughness: f32,
        /// Share of metal against diffuse, 0..1.
        metalness: f32,
    },
    /// Dielectric: refraction with Fresnel, absorption by the voxel's colour.
    Glass {
        /// Index of refraction.
        ior: f32,
        /// Fuzz of reflection and refraction, 0..1.
        roughness: f32,
        /// Share of light transmitted against reflected diffusely, 0..1.
        transparency: f32,
    },
}

impl Surface {
    /// Every kind's name in the shader contract (`MATERIAL_<NAME>`), in the order of its id.
    pub const KINDS: [&'static str; 3] = ["DIFFUSE", "METAL", "GLASS"];

    /// The kind's id: its index in [`Surface::KINDS`].
    pub fn kind(&self) -> u32 {
        match self {
            Surface::Diffuse => 0,
            Surface::Metal { .. } => 1,
            Surface::Glass { .. } => 2,
        }
    }

    /// The surface a [`Surface::record`] describes; `None` for an unknown kind or parameters
    /// that are not finite.
    pub fn from_record(r: [f32; 4]) -> Option<Surface> {
        if !r.iter().all(|x| x.is_finite()) {
            return None;
        }
        let unit = |x: f32| x.clamp(0.0, 1.0);
        match r[0] as i32 {
            0 if r[0] == 0.0 => Some(Surface::Diffuse),
            1 if r[0] == 1.0 => Some(Surface::Metal { roughness: unit(r[1]), metalness: unit(r[2]) }),
            2 if r[0] == 2.0 => {
                Some(Surface::Glass { ior: r[1].max(1.0), roughness: unit(r[2]), transparency: unit(r[3]) })
            }
            _ => None,
        }
    }

    /// The surface as the renderers' material tables store it: the kind's id, then up to three
    /// parameters (metal: roughness, metalness; glass: ior, roughness, transparency).
    pub fn record(&self) -> [f32; 4] {
        let k = self.kind() as f32;
        match *self {
            Surface::Diffuse => [k, 0.0, 0.0, 0.0],
            Surface::Metal { roughness, metalness } => [k, roughness, metalness, 0.0],
            Surface::Glass { ior, roughness, transparency } => [k, ior, roughness, transparency],
        }
    }
}

/// A voxel material: a surface and an optional emission.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Material {
    /// How it scatters.
    pub surface: Surface,
    /// Emitted radiance as a multiple of the voxel's linear colour (0: not a light).
    pub emission: f32,
}

impl Material {
    /// Plain diffuse, not emissive.
    pub const DIFFUSE: Material = Material { surface: Surface::Diffuse, emission: 0.0 };

    /// Whether the material emits light.
    pub fn is_emissive(&self) -> bool {
        self.emission > 0.0
    }
}

/// The materials of a scene, indexed by voxel material id; id 0 is [`Material::DIFFUSE`].
#[derive(Clone, Debug, PartialEq)]
pub struct MaterialTable {
    materials: Vec<Material>,
}

impl Default for MaterialTable {
    fn default() -> Self {
        MaterialTable { materials: vec![Material::DIFFUSE] }
    }
}

impl MaterialTable {
    /// The id of `m`, adding it if new; `None` when all [`MAX_MATERIALS`] ids are taken.
    pub fn intern(&mut self, m: Material) -> Option<u8> {
        if let Some(i) = self.materials.iter().position(|x| *x == m) {
            return Some(i as u8);
        }
        if self.materials.len() as u32 >= MAX_MATERIALS {
            return None;
        }
        self.materials.push(m);
        Some((self.materials.len() - 1) as u8)
    }

    /// The material of an id (diffuse for an id the table does not have).
    pub fn get(&self, id: u8) -> Material {
        self.materials.get(id as usize).copied().unwrap_or(Material::DIFFUSE)
    }

    /// The materials in id order.
    pub fn iter(&self) -> impl Iterator<Item = &Material> {
        self.materials.iter()
    }

    /// Number of materials.
    pub fn len(&self) -> usize {
        self.materials.len()
    }

    /// Whether only the default material is present.
    pub fn is_empty(&self) -> bool {
        self.materials.len() <= 1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kinds_are_named_in_id_order_and_records_lead_with_them() {
        let surfaces = [
            Surface::Diffuse,
            Surface::Metal { roughness: 0.25, metalness: 0.75 },
            Surface::Glass { ior: 1.5, roughness: 0.125, transparency: 0.5 },
        ];
        assert_eq!(surfaces.len(), Surface::KINDS.len());
        for (i, s) in surfaces.iter().enumerate() {
            assert_eq!(s.kind() as usize, i, "{s:?}");
            assert_eq!(s.record()[0], i as f32);
        }
        assert_eq!(surfaces[1].record(), [1.0, 0.25, 0.75, 0.0]);
        assert_eq!(surfaces[2].record(), [2.0, 1.5, 0.125, 0.5]);
    }

    #[test]
    fn interning_dedupes_and_fills_up() {
        let mut t = MaterialTable::default();
        assert_eq!(t.intern(Material::DIFFUSE), Some(0));
        let glass = Material { surface: Surface::Glass { ior: 1.5, roughness: 0.0, transparency: 1.0 }, emission: 0.0 };
        assert_eq!(t.intern(glass), Some(1));
        assert_eq!(t.intern(glass), Some(1));
        for i in 2..MAX_MATERIALS {
            let m = Material { surface: Surface::Diffuse, emission: i as f32 };
            assert_eq!(t.intern(m), Some(i as u8));
        }
        assert_eq!(t.intern(Material { surface: Surface::Diffuse, emission: 9999.0 }), None);
        assert_eq!(t.get(1), glass);
        assert_eq!(t.get(255), Material::DIFFUSE);
    }
}
