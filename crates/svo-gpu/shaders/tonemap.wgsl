// A path tracer's radiance (sums times `scale`) tone mapped to packed RGBA8 pixels on the GPU,
// as svo-core's Frame::from_radiance does on the CPU (ACES, then sRGB bytes): what the viewer
// shows of gi without reading the image back.

struct Tonemap {
    width: u32,
    height: u32,
    scale: f32,
    pad: u32,
}

@group(0) @binding(0) var<uniform> tm: Tonemap;
@group(0) @binding(1) var<storage, read> src: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read_write> dst: array<u32>;

@compute @workgroup_size(WORKGROUP_X, WORKGROUP_Y)
fn tonemap(@builtin(global_invocation_id) gid: vec3<u32>) {
    if gid.x >= tm.width || gid.y >= tm.height {
        return;
    }
    let i = gid.y * tm.width + gid.x;
    let c = aces(src[i].xyz * tm.scale);
    dst[i] = pack(vec3<u32>(linear_to_srgb_byte(c.x), linear_to_srgb_byte(c.y), linear_to_srgb_byte(c.z)));
}
