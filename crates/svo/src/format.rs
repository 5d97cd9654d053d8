//! The packed cell layout: the single source of truth for every bit of the runtime format.
//!
//! The packed octree is a flat array of `u32`, grouped in *grids* of [`CELLS_PER_GRID`] cells.
//! Cell 0 of a grid is its *mip cell*; cells 1..=8 are its octants, octant `o = x | y << 1 | z << 2`
//! (x, y, z the child's bit on each axis) at cell `1 + o`. Every other cell is
//! `type << 24 | payload`:
//!
//! | type byte | meaning | payload (low 24 bits) |
//! |-----------|---------|------------------------|
//! | 0 | [`TYPE_EMPTY`]: nothing below | eight 3-bit skip codes, one per direction octant ([`skip_code`]); 0: no skip |
//! | 1 | [`TYPE_BRANCH`]: a child grid | child grid index minus this grid's index (≥ 1) |
//! | 2 | [`TYPE_FAR`]: a child grid too far for 24 bits | offset (in grids, ≥ 1) to a *far block* grid whose cell `1 + o` holds the child's absolute grid index |
//! | 3..=255 | [`TYPE_VOXEL_BASE`] + material id: a voxel | `0xRRGGBB`, sRGB |
//!
//! A mip cell is `coverage << 24 | 0xRRGGBB`: the average colour of the voxels below the grid
//! (averaged in linear light, stored sRGB) and the fraction of the grid's volume they fill, in
//! 1/255 steps, rounded up so that a non-empty grid never reads 0. `docs/FORMAT.md` draws it all.
//!
//! The WGSL side reads the same constants from [`wgsl_prelude`], generated from this module.

use crate::voxel::Voxel;

/// Cells in one grid: the mip cell and eight octants.
pub const CELLS_PER_GRID: usize = 9;
/// Index of the mip cell within a grid.
pub const MIP_CELL: usize = 0;
/// Bit position of the type byte.
pub const TYPE_SHIFT: u32 = 24;
/// Mask of the 24-bit payload.
pub const PAYLOAD_MASK: u32 = 0x00FF_FFFF;
/// Type byte of an empty cell.
pub const TYPE_EMPTY: u32 = 0;
/// Type byte of a branch to a child grid at a relative offset.
pub const TYPE_BRANCH: u32 = 1;
/// Type byte of a far branch, through a far block holding a 32-bit index.
pub const TYPE_FAR: u32 = 2;
/// Type byte of a voxel of material 0; material `m` is `TYPE_VOXEL_BASE + m`.
pub const TYPE_VOXEL_BASE: u32 = 3;
/// Number of material ids a voxel cell can carry (0..=252).
pub const MAX_MATERIALS: u32 = 256 - TYPE_VOXEL_BASE;
/// Largest offset, in grids, that a branch payload holds; farther children use [`TYPE_FAR`].
pub const MAX_NEAR_OFFSET: u32 = PAYLOAD_MASK;
/// Bits of each skip code in an empty cell's payload: eight codes, for the eight direction
/// octants a ray can travel in (octant `m`: bit `a` set when the ray runs toward `-a`).
pub const SKIP_BITS: u32 = 3;
/// Deepest octree supported: voxels keep 2^(32-20) = 4096 fixed-point steps of sub-voxel position.
pub const MAX_DEPTH: u32 = 20;
/// Most grids a packed octree may hold: every cell index must fit in a `u32`.
pub const MAX_GRIDS: u64 = (u32::MAX as u64) / CELLS_PER_GRID as u64;

/// The octant (0..8) holding position `(x, y, z)` in a grid whose octant bit is bit `b` of the
/// coordinates: bit 0 from x, bit 1 from y, bit 2 from z. Voxel coordinates, fixed-point
/// positions and float bit patterns all pick octants this way, each with its own `b`.
#[inline]
pub const fn octant_of(x: u32, y: u32, z: u32, b: u32) -> u32 {
    ((x >> b) & 1) | ((y >> b) & 1) << 1 | ((z >> b) & 1) << 2
}

/// The cell of octant `octant` (0..8) within a grid.
#[inline]
pub const fn octant_cell(octant: u32) -> usize {
    1 + octant as usize
}

/// A decoded octant cell.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cell {
    /// Nothing below.
    Empty,
    /// A child grid `offset` grids later.
    Branch {
        /// Child grid index minus this grid's index.
        offset: u32,
    },
    /// A child grid named by a far block `offset` grids later.
    Far {
        /// Far block grid index minus this grid's index.
        offset: u32,
    },
    /// A voxel.
    Voxel(Voxel),
}

/// The type byte of a cell.
#[inline]
pub const fn cell_type(cell: u32) -> u32 {
    cell >> TYPE_SHIFT
}

/// The 24-bit payload of a cell.
#[inline]
pub const fn cell_payload(cell: u32) -> u32 {
    cell & PAYLOAD_MASK
}

/// Whether a cell is a voxel (of any material).
#[inline]
pub const fn is_voxel(cell: u32) -> bool {
    cell_type(cell) >= TYPE_VOXEL_BASE
}

/// Encodes a voxel cell. The material id must be `< MAX_MATERIALS` (see [`Voxel::check`]).
#[inline]
pub const fn encode_voxel(v: Voxel) -> u32 {
    ((TYPE_VOXEL_BASE + v.material as u32) << TYPE_SHIFT) | v.rgb24()
}

/// Decodes a voxel cell; the caller has checked [`is_voxel`].
#[inline]
pub const fn decode_voxel(cell: u32) -> Voxel {
    Voxel {
        color: [(cell >> 16) as u8, (cell >> 8) as u8, cell as u8],
        material: (cell_type(cell) - TYPE_VOXEL_BASE) as u8,
    }
}

/// Encodes a branch cell; `offset` must be in `1..=MAX_NEAR_OFFSET`.
#[inline]
pub const fn encode_branch(offset: u32) -> u32 {
    debug_assert!(offset >= 1 && offset <= MAX_NEAR_OFFSET);
    (TYPE_BRANCH << TYPE_SHIFT) | offset
}

/// Encodes a far cell pointing at a far block `offset` grids later.
#[inline]
pub const fn encode_far(offset: u32) -> u32 {
    debug_assert!(offset >= 1 && offset <= MAX_NEAR_OFFSET);
    (TYPE_FAR << TYPE_SHIFT) | offset
}

/// The skip code an octant cell holds for a ray travelling in direction octant `mirror` (bit `a`
/// set when the ray runs toward `-a`, as the walk mirrors it): 0 for every cell but an empty
/// one, whose payload holds a code per octant. Code `c` says that the box reaching
/// [`skip_voxels`]`(c)` voxels past the cell's far faces (far on each axis as the ray runs) holds
/// no voxel, cells outside the cube counting as empty: a ray in the cell may leave that box at
/// once. Any code is safe to walk (a wrong one skips voxels, it cannot make a walk loop or read
/// outside the cells); `crate::skip` writes the largest true ones.
#[inline]
pub const fn skip_code(cell: u32, mirror: u32) -> u32 {
    if cell_type(cell) == TYPE_EMPTY { (cell >> (SKIP_BITS * mirror)) & ((1 << SKIP_BITS) - 1) } else { 0 }
}

/// Voxels past an empty cell's far faces that skip code `code` (0..8) clears: 0, 1, 2, 4 ... 64.
#[inline]
pub const fn skip_voxels(code: u32) -> u32 {
    (1 << code) >> 1
}

/// Decodes an octant cell. Total: every type byte value has a meaning.
pub const fn decode(cell: u32) -> Cell {
    match cell_type(cell) {
        TYPE_EMPTY => Cell::Empty,
        TYPE_BRANCH => Cell::Branch { offset: cell_payload(cell) },
        TYPE_FAR => Cell::Far { offset: cell_payload(cell) },
        _ => Cell::Voxel(decode_voxel(cell)),
    }
}

/// A decoded mip cell.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Mip {
    /// Average colour of the voxels below, sRGB (averaged in linear light).
    pub color: [u8; 3],
    /// Fraction of the grid's volume that is solid, in 1/255 steps, rounded up.
    pub coverage: u8,
}

/// Encodes a mip cell.
#[inline]
pub const fn encode_mip(m: Mip) -> u32 {
    ((m.coverage as u32) << TYPE_SHIFT) | ((m.color[0] as u32) << 16) | ((m.color[1] as u32) << 8) | m.color[2] as u32
}

/// Decodes a mip cell.
#[inline]
pub const fn decode_mip(cell: u32) -> Mip {
    Mip { color: [(cell >> 16) as u8, (cell >> 8) as u8, cell as u8], coverage: (cell >> TYPE_SHIFT) as u8 }
}

/// The WGSL declarations of this module's constants, generated so that the shaders cannot drift
/// from the Rust side. Shaders include it ahead of their own source.
pub fn wgsl_prelude() -> String {
    let consts: [(&str, u32); 11] = [
        ("CELLS_PER_GRID", CELLS_PER_GRID as u32),
        ("MIP_CELL", MIP_CELL as u32),
        ("TYPE_SHIFT", TYPE_SHIFT),
        ("PAYLOAD_MASK", PAYLOAD_MASK),
        ("TYPE_EMPTY", TYPE_EMPTY),
        ("TYPE_BRANCH", TYPE_BRANCH),
        ("TYPE_FAR", TYPE_FAR),
        ("TYPE_VOXEL_BASE", TYPE_VOXEL_BASE),
        ("MAX_NEAR_OFFSET", MAX_NEAR_OFFSET),
        ("MAX_DEPTH", MAX_DEPTH),
        ("SKIP_BITS", SKIP_BITS),
    ];
    let mut s =
        String::from("// Generated by svo::format::wgsl_prelude() from crates/svo/src/format.rs. Do not edit.\n");
    for (name, value) in consts {
        s.push_str(&format!("const {name}: u32 = {value}u;\n"));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn voxel_round_trips_every_material() {
        for m in 0..MAX_MATERIALS as u8 {
            let v = Voxel { color: [1, 2, 3], material: m };
            let c = encode_voxel(v);
            assert!(is_voxel(c));
            assert_eq!(decode(c), Cell::Voxel(v));
        }
    }

    #[test]
    fn golden_bits() {
        assert_eq!(encode_voxel(Voxel::rgb(0x12, 0x34, 0x56)), 0x0312_3456);
        assert_eq!(encode_voxel(Voxel { color: [0xff; 3], material: 252 }), 0xffff_ffff);
        assert_eq!(encode_branch(5), 0x0100_0005);
        assert_eq!(encode_far(1), 0x0200_0001);
        assert_eq!(encode_mip(Mip { color: [0xaa, 0xbb, 0xcc], coverage: 0x80 }), 0x80aa_bbcc);
        assert_eq!(decode(0), Cell::Empty);
        // An empty cell's skip codes: octant 0 in the low bits, octant 7 in the high ones.
        assert_eq!(decode(0x00e0_0005), Cell::Empty);
        assert_eq!(skip_code(0x00e0_0005, 0), 5);
        assert_eq!(skip_code(0x00e0_0005, 7), 7);
        assert_eq!(skip_code(0x00e0_0005, 3), 0);
        assert_eq!(skip_code(encode_branch(5), 0), 0);
        assert_eq!(skip_code(0x03ff_ffff, 7), 0);
        assert_eq!([0, 1, 2, 3, 7].map(skip_voxels), [0, 1, 2, 4, 64]);
        assert_eq!(decode(0x0100_0007), Cell::Branch { offset: 7 });
    }

    #[test]
    fn prelude_names_every_type() {
        let p = wgsl_prelude();
        assert!(p.contains("const TYPE_VOXEL_BASE: u32 = 3u;"));
        assert!(p.contains("const PAYLOAD_MASK: u32 = 16777215u;"));
    }
}
