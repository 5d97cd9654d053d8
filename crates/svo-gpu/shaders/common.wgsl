// Helpers shared by render.wgsl and gi.wgsl (crates/svo-cpu/src/color.rs on the CPU).

fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        return c / 12.92;
    }
    return pow((c + 0.055) / 1.055, 2.4);
}

// The linear colour of a voxel cell's sRGB payload.
fn voxel_albedo(cell: u32) -> vec3<f32> {
    let c = vec3<f32>(f32((cell >> 16u) & 255u), f32((cell >> 8u) & 255u), f32(cell & 255u)) / 255.0;
    return vec3<f32>(srgb_to_linear(c.x), srgb_to_linear(c.y), srgb_to_linear(c.z));
}
