// The single-hit render modes, one invocation per pixel: crates/svo-cpu/src/shade.rs on the GPU.
// Expects format.wgsl, common.wgsl and traverse.wgsl.

struct Params {
    frame: FrameConstants,
    near: f32,
    far: f32,
    steps_scale: f32,
    mode: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
// Two vec4 per material id, as the path tracer reads them: (kind, p0, p1, p2), (emission, ...).
@group(0) @binding(1) var<storage, read> materials: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read_write> pixels: array<u32>;
@group(0) @binding(3) var<storage, read_write> linear_out: array<f32>;
// The cone tracer's entries (svo-light): six floats per packed cell, then the root's.
@group(0) @binding(4) var<storage, read> radiance: array<f32>;


fn voxel_rgb(cell: u32) -> vec3<u32> {
    return vec3<u32>((cell >> 16u) & 255u, (cell >> 8u) & 255u, cell & 255u);
}

fn turbo(t0: f32) -> vec3<u32> {
    let t = clamp(t0, 0.0, 1.0);
    let r = 0.13572138 + t * (4.6153926 + t * (-42.66032 + t * (132.13108 + t * (-152.9424 + t * 59.28638))));
    let g = 0.09140261 + t * (2.1941884 + t * (4.8429666 + t * (-14.185033 + t * (4.2772986 + t * 2.829566))));
    let b = 0.1066733 + t * (12.641946 + t * (-60.58205 + t * (110.36277 + t * (-89.90311 + t * 27.34825))));
    return vec3<u32>(clamp(vec3<f32>(r, g, b), vec3<f32>(0.0), vec3<f32>(1.0)) * 255.0 + 0.5);
}

fn background(dir: vec3<f32>) -> vec3<f32> {
    let t = sqrt(clamp(normalize(dir).z, 0.0, 1.0));
    return params.frame.horizon + (params.frame.zenith - params.frame.horizon) * t;
}

// The radiance a primary hit shows in the modes that show light (shaded, vct, vct-indirect).
fn light(o: vec3<f32>, dir: vec3<f32>, h: Hit) -> vec3<f32> {
    if !h.hit {
        return background(dir);
    }
    if params.mode == MODE_VCT || params.mode == MODE_VCT_INDIRECT {
        return vct_radiance(o, dir, h, params.mode == MODE_VCT_INDIRECT);
    }
    // shaded
    let albedo = voxel_albedo(h.cell);
    let glow = albedo * materials[2u * ((h.cell >> TYPE_SHIFT) - TYPE_VOXEL_BASE) + 1u].x;
    let n = h.normal;
    if all(n == vec3<f32>(0.0)) {
        return albedo * params.frame.zenith + glow;
    }
    let ndl = dot(n, params.frame.sun_dir);
    var sky = (params.frame.zenith * (0.5 + 0.5 * n.z) + params.frame.horizon * (0.5 - 0.5 * n.z)) * SKY_AMBIENT;
    if ndl > 0.0 {
        let p = hit_point(o, dir, h) + n * RAY_EPS;
        if !occluded(p, params.frame.sun_dir, BIG, params.frame.depth) {
            sky += params.frame.sun * ndl;
        }
    }
    return albedo * sky + glow;
}

// Radiance as the 8-bit sRGB colour shown (ACES, then sRGB).
fn encoded(radiance: vec3<f32>) -> vec3<u32> {
    let m = aces(radiance);
    return vec3<u32>(linear_to_srgb_byte(m.x), linear_to_srgb_byte(m.y), linear_to_srgb_byte(m.z));
}

@compute @workgroup_size(WORKGROUP_X, WORKGROUP_Y)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    if gid.x >= params.frame.width || gid.y >= params.frame.height {
        return;
    }
    let i = gid.y * params.frame.width + gid.x;
    let dir = frame_ray_dir(params.frame, f32(gid.x) + 0.5, f32(gid.y) + 0.5);
    let o = params.frame.eye;
    let h = trace(o, dir, 0.0, BIG, params.frame.depth);
    var rgb = vec3<u32>(0u);
    var lin = vec3<f32>(0.0);
    switch params.mode {
        case MODE_STEPS: {
            if h.steps > 0u {
                rgb = turbo(f32(h.steps) / params.steps_scale);
            }
            lin = vec3<f32>(f32(h.steps));
        }
        case MODE_PRIMARY: {
            rgb = vec3<u32>(40u, 40u, 50u);
            if h.hit {
                let s = 0.35 + 0.65 * abs(dot(h.normal, vec3<f32>(0.4, 0.3, 0.866)));
                rgb = vec3<u32>(vec3<f32>(voxel_rgb(h.cell)) * s);
            }
            lin = vec3<f32>(rgb) / 255.0;
        }
        case MODE_MASK: {
            if h.hit {
                rgb = vec3<u32>(255u);
            }
            lin = vec3<f32>(rgb) / 255.0;
        }
        case MODE_ALBEDO: {
            if h.hit {
                rgb = voxel_rgb(h.cell);
                lin = voxel_albedo(h.cell);
            }
        }
        case MODE_NORMALS: {
            if h.hit {
                rgb = vec3<u32>((h.normal * 0.5 + 0.5) * 255.0 + 0.5);
                lin = h.normal;
            }
        }
        case MODE_DEPTH: {
            if h.hit {
                let v = 1.0 - (h.t - params.near) / (params.far - params.near);
                rgb = vec3<u32>(u32(clamp(v, 0.0, 1.0) * 255.0 + 0.5));
                lin = vec3<f32>(h.t);
            }
        }
        default: {
            // shaded, vct, vct-indirect
            lin = light(o, dir, h);
            rgb = encoded(lin);
        }
    }
    pixels[i] = pack(rgb);
    linear_out[3u * i] = lin.x;
    linear_out[3u * i + 1u] = lin.y;
    linear_out[3u * i + 2u] = lin.z;
}

// Adaptive anti-aliasing (svo_core::antialias), the pass after `main` when params.frame.aa > 1
// in a mode that shows light: a pixel whose displayed luminance differs from one of its eight
// neighbours' by more than EDGE_LEVELS is traced again with `aa` rays spread over it, and its
// linear value becomes their mean radiance. It reads only `pixels` (main's), so no pixel sees
// another's new value; `encode` then writes the colours.
@compute @workgroup_size(WORKGROUP_X, WORKGROUP_Y)
fn refine(@builtin(global_invocation_id) gid: vec3<u32>) {
    let w = params.frame.width;
    let h = params.frame.height;
    if gid.x >= w || gid.y >= h {
        return;
    }
    let i = gid.y * w + gid.x;
    let l = edge_luma(unpack(pixels[i]));
    var edge = false;
    for (var y = max(gid.y, 1u) - 1u; y <= min(gid.y + 1u, h - 1u); y++) {
        for (var x = max(gid.x, 1u) - 1u; x <= min(gid.x + 1u, w - 1u); x++) {
            let n = edge_luma(unpack(pixels[y * w + x]));
            if max(n, l) - min(n, l) > EDGE_LEVELS * 256u {
                edge = true;
            }
        }
    }
    if !edge {
        return;
    }
    let n = params.frame.aa;
    let o = params.frame.eye;
    var sum = vec3<f32>(0.0);
    for (var k = 0u; k < n; k++) {
        let at = aa_offset(n, k);
        let dir = frame_ray_dir(params.frame, f32(gid.x) + at.x, f32(gid.y) + at.y);
        sum += light(o, dir, trace(o, dir, 0.0, BIG, params.frame.depth));
    }
    let mean = sum / f32(n);
    linear_out[3u * i] = mean.x;
    linear_out[3u * i + 1u] = mean.y;
    linear_out[3u * i + 2u] = mean.z;
}

// After `refine`: every pixel's colour from its linear value (the same bytes as `main` wrote
// where `refine` left the pixel alone).
@compute @workgroup_size(WORKGROUP_X, WORKGROUP_Y)
fn encode(@builtin(global_invocation_id) gid: vec3<u32>) {
    if gid.x >= params.frame.width || gid.y >= params.frame.height {
        return;
    }
    let i = gid.y * params.frame.width + gid.x;
    pixels[i] = pack(encoded(vec3<f32>(linear_out[3u * i], linear_out[3u * i + 1u], linear_out[3u * i + 2u])));
}
