// Draws a packed RGBA8 pixel buffer (as the render pass writes it) onto a window surface.

struct Blit {
    width: u32,
    height: u32,
    // 1 when the surface format is sRGB: the bytes are already sRGB, so decode them first.
    srgb_surface: u32,
    pad: u32,
}

@group(0) @binding(0) var<uniform> blit: Blit;
@group(0) @binding(1) var<storage, read> pixels: array<u32>;

@vertex
fn vs(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    let x = f32((i << 1u) & 2u);
    let y = f32(i & 2u);
    return vec4<f32>(x * 2.0 - 1.0, 1.0 - y * 2.0, 0.0, 1.0);
}

@fragment
fn fs(@builtin(position) p: vec4<f32>) -> @location(0) vec4<f32> {
    let x = min(u32(p.x), blit.width - 1u);
    let y = min(u32(p.y), blit.height - 1u);
    let c = pixels[y * blit.width + x];
    var rgb = vec3<f32>(f32(c & 255u), f32((c >> 8u) & 255u), f32((c >> 16u) & 255u)) / 255.0;
    if blit.srgb_surface == 1u {
        rgb = vec3<f32>(srgb_to_linear(rgb.x), srgb_to_linear(rgb.y), srgb_to_linear(rgb.z));
    }
    return vec4<f32>(rgb, 1.0);
}
