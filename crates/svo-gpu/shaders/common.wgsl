// Helpers shared by render.wgsl and gi.wgsl (svo-core's color.rs on the CPU; srgb_to_linear
// comes from the generated contract).

// The linear colour of a voxel cell's sRGB payload.
fn voxel_albedo(cell: u32) -> vec3<f32> {
    let c = vec3<f32>(f32((cell >> 16u) & 255u), f32((cell >> 8u) & 255u), f32(cell & 255u)) / 255.0;
    return vec3<f32>(srgb_to_linear(c.x), srgb_to_linear(c.y), srgb_to_linear(c.z));
}

// Linear [0, 1] to an sRGB byte (svo-core color::linear_to_srgb).
fn linear_to_srgb_byte(l: f32) -> u32 {
    let x = clamp(l, 0.0, 1.0);
    var c: f32;
    if x <= 0.0031308 {
        c = x * 12.92;
    } else {
        c = 1.055 * pow(x, 1.0 / 2.4) - 0.055;
    }
    return u32(c * 255.0 + 0.5);
}

// The ACES filmic curve (svo-core color::aces).
fn aces(x0: vec3<f32>) -> vec3<f32> {
    let x = x0 * 0.8;
    return clamp((x * (x * 2.51 + 0.03)) / (x * (x * 2.43 + 0.59) + 0.14), vec3<f32>(0.0), vec3<f32>(1.0));
}

// RGB bytes packed as the pixel buffers and the window blit hold them.
fn pack(c: vec3<u32>) -> u32 {
    return (min(c.x, 255u)) | (min(c.y, 255u) << 8u) | (min(c.z, 255u) << 16u);
}

// The RGB bytes of a packed pixel.
fn unpack(p: u32) -> vec3<u32> {
    return vec3<u32>(p & 255u, (p >> 8u) & 255u, (p >> 16u) & 255u);
}
