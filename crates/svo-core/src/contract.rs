//! The shader contract: the numbers the WGSL shaders share with the Rust code, defined once here
//! and emitted by [`wgsl`] into `svo-gpu/shaders/generated/contract.wgsl`, which every GPU pass
//! includes after the format constants (`svo-gpu`'s staleness test fails when the checked-in
//! file differs; `SVORAY_BLESS=1` rewrites it). Mode ids, material kinds, the ray offset, the
//! shaded mode's sky weight, the luminance weights and the sRGB curve; the CPU renderer uses
//! the same constants. And [`FrameConstants`], the block every pass binds first: declared once
//! here in Rust, emitted as a WGSL struct from its field table (whose offsets come from the Rust
//! struct itself; svo-gpu's tests check naga lays the WGSL struct out at the same offsets).

use crate::{ConeFilter, Mode, Sky};
use std::mem::offset_of;
use svo_scene::CameraBasis;

/// What every GPU pass knows of the frame: the camera, the image size, the octree's depth, the
/// sun and the sky. 128 bytes, as WGSL's uniform layout rules place it (each `vec3` on 16 bytes,
/// followed by one 4-byte scalar).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct FrameConstants {
    /// Camera position.
    pub eye: [f32; 3],
    /// Tangent of half the vertical field of view.
    pub tan_half: f32,
    /// Unit view direction.
    pub forward: [f32; 3],
    /// Width over height.
    pub aspect: f32,
    /// Unit right vector of the image plane.
    pub right: [f32; 3],
    /// Image width.
    pub width: u32,
    /// Unit up vector of the image plane.
    pub up: [f32; 3],
    /// Image height.
    pub height: u32,
    /// Unit direction towards the sun.
    pub sun_dir: [f32; 3],
    /// The octree's depth.
    pub depth: u32,
    /// Sun irradiance.
    pub sun: [f32; 3],
    /// How cones read the radiance: [`ConeFilter::index`].
    pub cone_filter: u32,
    /// Sky at the zenith.
    pub zenith: [f32; 3],
    /// Rays per edge pixel of the single-hit modes' adaptive anti-aliasing
    /// ([`crate::RenderOptions::aa`]; 0 or 1: off).
    pub aa: u32,
    /// Sky at the horizon.
    pub horizon: [f32; 3],
    /// Pixels along a side of the blocks whose primary hits share the cone tracer's diffuse
    /// gathers ([`crate::RenderOptions::gather_block`]; 0 or 1: every pixel gathers).
    pub gather_block: u32,
}
const _: () = assert!(std::mem::size_of::<FrameConstants>() == 128);

impl FrameConstants {
    /// The block for a camera basis, a sky and an octree of `depth`.
    pub fn new(basis: &CameraBasis, sky: &Sky, depth: u32) -> Self {
        FrameConstants {
            eye: basis.eye().to_array(),
            tan_half: basis.tan_half(),
            forward: basis.forward().to_array(),
            aspect: basis.aspect(),
            right: basis.right().to_array(),
            width: basis.width(),
            up: basis.up().to_array(),
            height: basis.height(),
            sun_dir: sky.sun_direction().to_array(),
            depth,
            sun: sky.sun.to_array(),
            zenith: sky.zenith.to_array(),
            horizon: sky.horizon.to_array(),
            ..Default::default()
        }
    }

    /// Moves the camera: a new basis (of the same image size); sun, sky and depth kept.
    pub fn set_camera(&mut self, basis: &CameraBasis) {
        self.eye = basis.eye().to_array();
        self.tan_half = basis.tan_half();
        self.forward = basis.forward().to_array();
        self.aspect = basis.aspect();
        self.right = basis.right().to_array();
        self.up = basis.up().to_array();
        self.width = basis.width();
        self.height = basis.height();
    }
}

/// [`FrameConstants`]' fields: name, WGSL type, offset in the Rust struct.
pub const FRAME_FIELDS: [(&str, &str, usize); 16] = [
    ("eye", "vec3<f32>", offset_of!(FrameConstants, eye)),
    ("tan_half", "f32", offset_of!(FrameConstants, tan_half)),
    ("forward", "vec3<f32>", offset_of!(FrameConstants, forward)),
    ("aspect", "f32", offset_of!(FrameConstants, aspect)),
    ("right", "vec3<f32>", offset_of!(FrameConstants, right)),
    ("width", "u32", offset_of!(FrameConstants, width)),
    ("up", "vec3<f32>", offset_of!(FrameConstants, up)),
    ("height", "u32", offset_of!(FrameConstants, height)),
    ("sun_dir", "vec3<f32>", offset_of!(FrameConstants, sun_dir)),
    ("depth", "u32", offset_of!(FrameConstants, depth)),
    ("sun", "vec3<f32>", offset_of!(FrameConstants, sun)),
    ("cone_filter", "u32", offset_of!(FrameConstants, cone_filter)),
    ("zenith", "vec3<f32>", offset_of!(FrameConstants, zenith)),
    ("aa", "u32", offset_of!(FrameConstants, aa)),
    ("horizon", "vec3<f32>", offset_of!(FrameConstants, horizon)),
    ("gather_block", "u32", offset_of!(FrameConstants, gather_block)),
];

/// The storage bindings a scene's cells are split over on the GPU (`cells.wgsl`): a scene may
/// be this many times the device's largest binding.
pub const CELL_BINDINGS: u32 = 4;
/// Internal reflections the cone tracer's refracted rays may take inside glass.
pub const VCT_MAX_INTERNAL: u32 = 8;
/// Panes of glass a cone-traced pixel's ray passes through, one after another; glass past them
/// is shaded as diffuse.
pub const VCT_GLASS_LAYERS: u32 = 4;
/// How far new rays start off a surface, in voxels (shadow rays, scattered rays).
pub const RAY_EPS: f32 = 1e-3;
/// Rec. 709 luminance weights of linear RGB.
pub const LUMINANCE: [f32; 3] = [0.2126, 0.7152, 0.0722];
/// Samples per pixel from which the à-trous filter takes a pixel's noise from its own samples;
/// below, from its neighbours' spread on the same surface (SVGF's four frames of history,
/// Schied et al. 2017). Measured: docs/CONE_TRACING.md, session 17.
pub const ATROUS_OWN_VARIANCE_SPP: u32 = 4;
/// How far off a gather's plane, along its normal, a hit may lie and still be served by it
/// (`svo_cpu::cone::Gathered::serves`, `render.wgsl`'s `share_serves`): float rounding only.
pub const SHARE_PLANE: f32 = 1e-3;
/// Weight of the sky's ambient term in the `shaded` mode.
pub const SKY_AMBIENT: f32 = 0.55;
/// Cones stop once this opaque (`vct`).
pub const CONE_OPAQUE: f32 = 0.97;
/// Where cones start, in voxels along the cone from their origin (half a voxel off the face).
pub const CONE_START: f32 = 1.0;
/// Cone steps as a share of the diameter (the step's opacity correction is a square root for
/// this value).
pub const CONE_STEP: f32 = 0.5;
/// tan(30 degrees): the half-angle of the six diffuse cones.
pub const CONE_DIFFUSE_TAN: f32 = 0.577_350_3;
/// Weight of the diffuse cone along the normal; each of the five side cones has
/// `(1 - CONE_W_NORMAL) / 5`.
pub const CONE_W_NORMAL: f32 = 0.25;
/// The diffuse cones of a gather unless asked otherwise ([`crate::RenderOptions::cones`]): the
/// six above.
pub const DEFAULT_CONES: u32 = 6;
/// The most diffuse cones a gather may march ([`crate::RenderOptions::cones`]).
pub const MAX_CONES: u32 = 64;
/// Other counts than [`DEFAULT_CONES`]: the share of the hemisphere's solid angle that the `N`
/// cones cover together, each `2 pi CONE_COVERAGE / N` steradians (the six 60-degree cones
/// cover 0.80). Measured at 16 cones (docs/CONE_TRACING.md, session 20): 0.5 against 0.3 and
/// 0.8.
pub const CONE_COVERAGE: f32 = 0.5;
/// `pi (3 - sqrt 5)`: the angle between successive cones of a spiral layout.
pub const CONE_GOLDEN_ANGLE: f32 = 2.399_963_3;

/// The sRGB curve: below this encoded value it is linear...
pub const SRGB_KNEE: f32 = 0.04045;
/// ... with this slope (encoded over linear);
pub const SRGB_SLOPE: f32 = 12.92;
/// above it, `((c + SRGB_OFFSET) / (1 + SRGB_OFFSET)) ^ SRGB_GAMMA`.
pub const SRGB_OFFSET: f32 = 0.055;
/// The curve's exponent.
pub const SRGB_GAMMA: f32 = 2.4;

impl Mode {
    /// The mode's id in the shaders (`MODE_*`).
    pub const fn index(self) -> u32 {
        self as u32
    }
}

impl ConeFilter {
    /// The filter's id in the shaders (`CONE_FILTER_*`, [`FrameConstants::cone_filter`]).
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
        out += &format!("const MODE_{}: u32 = {}u;\n", name.to_ascii_uppercase().replace('-', "_"), m.index());
    }
    // A material's kind is the first float of its record (`svo_scene::Surface::record`).
    for (id, name) in svo_scene::Surface::KINDS.iter().enumerate() {
        out += &format!("const MATERIAL_{name}: u32 = {id}u;\n");
    }
    for f in ConeFilter::ALL {
        out += &format!("const CONE_FILTER_{}: u32 = {}u;\n", f.name().to_ascii_uppercase(), f.index());
    }
    out += &format!("const CELL_BINDINGS: u32 = {CELL_BINDINGS}u;\n");
    out += &format!("const RAY_EPS: f32 = {:?};\n", RAY_EPS);
    out += &format!("const ABSORPTION_LENGTH: f32 = {:?};\n", crate::ABSORPTION_LENGTH);
    out += &format!("const SKY_DEPTH: f32 = {:?};\n", crate::SKY_DEPTH);
    out += &format!("const VCT_MAX_INTERNAL: u32 = {VCT_MAX_INTERNAL}u;\n");
    out += &format!("const VCT_GLASS_LAYERS: u32 = {VCT_GLASS_LAYERS}u;\n");
    out += &format!("const DEFAULT_CONES: u32 = {DEFAULT_CONES}u;\n");
    out += &format!("const ATROUS_OWN_VARIANCE_SPP: u32 = {ATROUS_OWN_VARIANCE_SPP}u;\n");
    out += &format!("const SKY_AMBIENT: f32 = {:?};\n", SKY_AMBIENT);
    out += &format!("const SHARE_RADIUS: f32 = {:?};\n", crate::SHARE_RADIUS);
    out += &format!("const SHARE_PLANE: f32 = {:?};\n", SHARE_PLANE);
    for (name, v) in [
        ("CONE_OPAQUE", CONE_OPAQUE),
        ("CONE_START", CONE_START),
        ("CONE_STEP", CONE_STEP),
        ("CONE_DIFFUSE_TAN", CONE_DIFFUSE_TAN),
        ("CONE_W_NORMAL", CONE_W_NORMAL),
        ("CONE_COVERAGE", CONE_COVERAGE),
        ("CONE_GOLDEN_ANGLE", CONE_GOLDEN_ANGLE),
    ] {
        out += &format!("const {name}: f32 = {v:?};\n");
    }
    // Adaptive anti-aliasing (crate::antialias): its edge test and where its rays go.
    let [lr, lg, lb] = crate::antialias::LUMA_WEIGHTS;
    out += &format!("const EDGE_LEVELS: u32 = {}u;\n", crate::antialias::EDGE_LEVELS);
    out += &format!(
        "fn edge_luma(rgb: vec3<u32>) -> u32 {{\n    return {lr}u * rgb.x + {lg}u * rgb.y + {lb}u * rgb.z;\n}}\n"
    );
    out += "fn aa_offset(n: u32, i: u32) -> vec2<f32> {\n    if n == 4u {\n        switch i % 4u {\n";
    for (i, (u, v)) in crate::antialias::ROTATED.iter().enumerate() {
        let case = if i == 3 { "default".to_string() } else { format!("case {i}u") };
        out += &format!("            {case}: {{ return vec2<f32>({u:?}, {v:?}); }}\n");
    }
    out += "        }\n    }\n";
    out += "    let k = max(u32(round(sqrt(f32(n)))), 1u);\n";
    out += "    return vec2<f32>((f32(i % k) + 0.5) / f32(k), (f32(i / k % k) + 0.5) / f32(k));\n}\n";
    let [r, g, b] = LUMINANCE;
    out += &format!("fn luminance(c: vec3<f32>) -> f32 {{\n    return dot(c, vec3<f32>({r:?}, {g:?}, {b:?}));\n}}\n");
    out += &format!(
        "fn srgb_to_linear(c: f32) -> f32 {{\n    if c <= {SRGB_KNEE:?} {{\n        return c / {SRGB_SLOPE:?};\n    }}\n    return pow((c + {SRGB_OFFSET:?}) / {:?}, {SRGB_GAMMA:?});\n}}\n",
        1.0 + SRGB_OFFSET
    );
    out += "// The frame block every pass binds first (svo_core::contract::FrameConstants).\nstruct FrameConstants {\n";
    for (name, ty, _) in FRAME_FIELDS {
        out += &format!("    {name}: {ty},\n");
    }
    out += "}\n";
    // The camera ray of CameraBasis::ray_at, from the block's camera fields.
    out += "// The unit direction of the camera ray through image point (px, py), in pixels (svo_scene::CameraBasis::ray_at).\n";
    out += "fn frame_ray_dir(f: FrameConstants, px: f32, py: f32) -> vec3<f32> {\n";
    out += "    let sx = (2.0 * px / f32(f.width) - 1.0) * f.tan_half * f.aspect;\n";
    out += "    let sy = (1.0 - 2.0 * py / f32(f.height)) * f.tan_half;\n";
    out += "    let d0 = f.forward + f.right * sx + f.up * sy;\n";
    out += "    return d0 * (1.0 / length(d0));\n";
    out += "}\n";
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
            assert!(
                w.contains(&format!("const MODE_{}: u32 = {i}u;", name.to_ascii_uppercase().replace('-', "_"))),
                "{w}"
            );
        }
        assert!(w.contains("const MATERIAL_GLASS: u32 = 2u;") && w.contains("const RAY_EPS: f32 = 0.001;"), "{w}");
        // Every float prints back to the same f32.
        assert_eq!("0.2126".parse::<f32>().unwrap(), LUMINANCE[0]);
    }
}
