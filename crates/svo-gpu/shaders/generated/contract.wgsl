// Generated from svo-core's contract.rs: do not edit (SVORAY_BLESS=1 cargo test -p svo-gpu rewrites it).
const MODE_SHADED: u32 = 0u;
const MODE_PRIMARY: u32 = 1u;
const MODE_NORMALS: u32 = 2u;
const MODE_DEPTH: u32 = 3u;
const MODE_ALBEDO: u32 = 4u;
const MODE_MASK: u32 = 5u;
const MODE_STEPS: u32 = 6u;
const MODE_VCT: u32 = 7u;
const MODE_VCT_INDIRECT: u32 = 8u;
const MATERIAL_DIFFUSE: u32 = 0u;
const MATERIAL_METAL: u32 = 1u;
const MATERIAL_GLASS: u32 = 2u;
const CONE_FILTER_NEAREST: u32 = 0u;
const CONE_FILTER_SMOOTH: u32 = 1u;
const CELL_BINDINGS: u32 = 4u;
const RAY_EPS: f32 = 0.001;
const ABSORPTION_LENGTH: f32 = 8.0;
const SKY_DEPTH: f32 = 1000000.0;
const VCT_MAX_INTERNAL: u32 = 8u;
const VCT_GLASS_LAYERS: u32 = 4u;
const DEFAULT_CONES: u32 = 6u;
const ATROUS_OWN_VARIANCE_SPP: u32 = 4u;
const SKY_AMBIENT: f32 = 0.55;
const SHARE_RADIUS: f32 = 2.0;
const SHARE_PLANE: f32 = 0.001;
const CONE_OPAQUE: f32 = 0.97;
const CONE_START: f32 = 1.0;
const CONE_STEP: f32 = 0.5;
const CONE_DIFFUSE_TAN: f32 = 0.5773503;
const CONE_W_NORMAL: f32 = 0.25;
const CONE_COVERAGE: f32 = 0.5;
const CONE_GOLDEN_ANGLE: f32 = 2.3999634;
const EDGE_LEVELS: u32 = 13u;
fn edge_luma(rgb: vec3<u32>) -> u32 {
    return 54u * rgb.x + 183u * rgb.y + 19u * rgb.z;
}
fn aa_offset(n: u32, i: u32) -> vec2<f32> {
    if n == 4u {
        switch i % 4u {
            case 0u: { return vec2<f32>(0.375, 0.125); }
            case 1u: { return vec2<f32>(0.875, 0.375); }
            case 2u: { return vec2<f32>(0.625, 0.875); }
            default: { return vec2<f32>(0.125, 0.625); }
        }
    }
    let k = max(u32(round(sqrt(f32(n)))), 1u);
    return vec2<f32>((f32(i % k) + 0.5) / f32(k), (f32(i / k % k) + 0.5) / f32(k));
}
fn luminance(c: vec3<f32>) -> f32 {
    return dot(c, vec3<f32>(0.2126, 0.7152, 0.0722));
}
fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        return c / 12.92;
    }
    return pow((c + 0.055) / 1.055, 2.4);
}
// The frame block every pass binds first (svo_core::contract::FrameConstants).
struct FrameConstants {
    eye: vec3<f32>,
    tan_half: f32,
    forward: vec3<f32>,
    aspect: f32,
    right: vec3<f32>,
    width: u32,
    up: vec3<f32>,
    height: u32,
    sun_dir: vec3<f32>,
    depth: u32,
    sun: vec3<f32>,
    cone_filter: u32,
    zenith: vec3<f32>,
    aa: u32,
    horizon: vec3<f32>,
    gather_block: u32,
}
// The unit direction of the camera ray through image point (px, py), in pixels (svo_scene::CameraBasis::ray_at).
fn frame_ray_dir(f: FrameConstants, px: f32, py: f32) -> vec3<f32> {
    let sx = (2.0 * px / f32(f.width) - 1.0) * f.tan_half * f.aspect;
    let sy = (1.0 - 2.0 * py / f32(f.height)) * f.tan_half;
    let d0 = f.forward + f.right * sx + f.up * sy;
    return d0 * (1.0 / length(d0));
}
