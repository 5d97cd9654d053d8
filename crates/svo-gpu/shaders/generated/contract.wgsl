// Generated from svo-core's contract.rs: do not edit (SVORAY_BLESS=1 cargo test -p svo-gpu rewrites it).
const MODE_SHADED: u32 = 0u;
const MODE_PRIMARY: u32 = 1u;
const MODE_NORMALS: u32 = 2u;
const MODE_DEPTH: u32 = 3u;
const MODE_ALBEDO: u32 = 4u;
const MODE_MASK: u32 = 5u;
const MODE_STEPS: u32 = 6u;
const MATERIAL_DIFFUSE: u32 = 0u;
const MATERIAL_METAL: u32 = 1u;
const MATERIAL_GLASS: u32 = 2u;
const RAY_EPS: f32 = 0.001;
const SKY_AMBIENT: f32 = 0.55;
fn luminance(c: vec3<f32>) -> f32 {
    return dot(c, vec3<f32>(0.2126, 0.7152, 0.0722));
}
