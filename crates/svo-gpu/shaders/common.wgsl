// Helpers shared by render.wgsl and gi.wgsl (svo-core's color.rs on the CPU; srgb_to_linear
// comes from the generated contract).

// The linear colour of a voxel cell's sRGB payload.
fn voxel_albedo(cell: u32) -> vec3<f32> {
    let c = vec3<f32>(f32((cell >> 16u) & 255u), f32((cell >> 8u) & 255u), f32(cell & 255u)) / 255.0;
    return vec3<f32>(srgb_to_linear(c.x), srgb_to_linear(c.y), srgb_to_linear(c.z));
}
