//! The shader contract: the numbers the WGSL shaders share with the Rust code, defined once here
//! and emitted by [`wgsl`] into `svo-gpu/shaders/generated/contract.wgsl`, which every GPU pass
//! includes after the format constants (`svo-gpu`'s staleness test fails when the checked-in
//! file differs; `SVORAY_BLESS=1` rewrites it). Mode ids, material kinds, the ray offset, the
//! shaded mode's sky weight and the luminance weights; the CPU renderer uses the same constants.

use crate::Mode;

/// How far new rays start off a surface, in voxels (shadow rays, scattered rays).
pub const RAY_EPS: f32 = 1e-3;
/// Rec. 709 luminance weights of linear RGB.
pub const LUMINANCE: [f32; 3] = [0.2126, 0.7152, 0.0722];
/// Weight of the sky's ambient term in the `shaded` mode.
pub const SKY_AMBIENT: f32 = 0.55;

/// A material's kind as the GPU's material table stores it (the first float of its record).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MaterialKind {
    /// Lambertian.
    Diffuse = 0,
    /// Fuzzy metal.
    Metal = 1,
    /// Refracting glass.
    Glass = 2,
}

impl MaterialKind {
    /// Every kind with its WGSL name.
    pub const ALL: [(&'static str, MaterialKind); 3] =
        [("DIFFUSE", MaterialKind::Diffuse), ("METAL", MaterialKind::Metal), ("GLASS", MaterialKind::Glass)];

    /// The kind of a surface.
    pub fn of(surface: &svo::Surface) -> MaterialKind {
        match surface {
            svo::Surface::Diffuse => MaterialKind::Diffuse,
            svo::Surface::Metal { .. } => MaterialKind::Metal,
            svo::Surface::Glass { .. } => MaterialKind::Glass,
        }
    }
}

impl Mode {
    /// The mode's id in the shaders (`MODE_*`).
    pub const fn index(self) -> u32 {
        self as u32
    }
}

/// The contract as WGSL.
pub fn wgsl() -> String {
    let mut out = String::from(
        "// Generated from svo-core's contract.rs: do not edit (SVORAY_BLESS=1 cargo test -p svo-gpu rewrites it).\n",
    );
    for (name, m) in Mode::ALL {
        out += &format!("const MODE_{}: u32 = {}u;\n", name.to_ascii_uppercase(), m.index());
    }
    for (name, k) in MaterialKind::ALL {
        out += &format!("const MATERIAL_{name}: u32 = {}u;\n", k as u32);
    }
    out += &format!("const RAY_EPS: f32 = {:?};\n", RAY_EPS);
    out += &format!("const SKY_AMBIENT: f32 = {:?};\n", SKY_AMBIENT);
    let [r, g, b] = LUMINANCE;
    out += &format!("fn luminance(c: vec3<f32>) -> f32 {{\n    return dot(c, vec3<f32>({r:?}, {g:?}, {b:?}));\n}}\n");
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mode_ids_are_distinct_and_in_the_contract() {
        let w = wgsl();
        for (i, (name, m)) in Mode::ALL.iter().enumerate() {
            assert_eq!(m.index() as usize, i);
            assert!(w.contains(&format!("const MODE_{}: u32 = {i}u;", name.to_ascii_uppercase())), "{w}");
        }
        assert!(w.contains("const MATERIAL_GLASS: u32 = 2u;") && w.contains("const RAY_EPS: f32 = 0.001;"), "{w}");
        // Every float prints back to the same f32.
        assert_eq!("0.2126".parse::<f32>().unwrap(), LUMINANCE[0]);
    }
}
