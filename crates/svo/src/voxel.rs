//! A voxel: an RGB8 colour and a material id.

use crate::error::SvoError;
use crate::format::MAX_MATERIALS;

/// One solid voxel: an sRGB-encoded 8-bit colour and a material id.
///
/// Material ids index a material table owned by whoever renders the octree; the packed format
/// stores them in the cell's type byte, so only ids `0..MAX_MATERIALS` (0..=252) exist.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Voxel {
    /// Red, green, blue, sRGB-encoded.
    pub color: [u8; 3],
    /// Material id, `< MAX_MATERIALS`.
    pub material: u8,
}

impl Voxel {
    /// A voxel of material 0 (the default diffuse material).
    pub const fn rgb(r: u8, g: u8, b: u8) -> Self {
        Voxel { color: [r, g, b], material: 0 }
    }

    /// A voxel with the given colour and material, checking that the material id fits the format.
    pub fn new(color: [u8; 3], material: u8) -> Result<Self, SvoError> {
        let v = Voxel { color, material };
        v.check()?;
        Ok(v)
    }

    /// Errors when the material id does not fit in a packed cell.
    pub fn check(&self) -> Result<(), SvoError> {
        if u32::from(self.material) >= MAX_MATERIALS {
            return Err(SvoError::MaterialOutOfRange { material: self.material });
        }
        Ok(())
    }

    /// The colour as 24 bits, `0xRRGGBB`.
    pub const fn rgb24(&self) -> u32 {
        ((self.color[0] as u32) << 16) | ((self.color[1] as u32) << 8) | self.color[2] as u32
    }
}
