// The edge-avoiding à-trous filter of crates/svo-cpu/src/denoise/atrous.rs as GPU passes:
// `prepare` turns the accumulation buffers into demodulated mean radiance and guides, `filter`
// runs one pass (called with steps 1, 2, 4, 8, 16, ping-ponging two buffers), `finish`
// multiplies the albedo back.

struct AtrousParams {
    width: u32,
    height: u32,
    step: u32,
    spp: f32,
    sigma_color: f32,
    sigma_normal: f32,
    sigma_depth: f32,
    sigma_albedo: f32,
    falloff: f32,
    pad0: f32,
    pad1: f32,
    pad2: f32,
}

@group(0) @binding(0) var<uniform> ap: AtrousParams;
@group(0) @binding(1) var<storage, read> accum: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> feats: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> src: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> dst: array<vec4<f32>>;
// Per pixel: (albedo, depth) and (normal, noise standard deviation of the demodulated signal).
@group(0) @binding(5) var<storage, read_write> guide: array<vec4<f32>>;

fn pixel(gid: vec3<u32>) -> i32 {
    if gid.x >= ap.width || gid.y >= ap.height {
        return -1;
    }
    return i32(gid.y * ap.width + gid.x);
}

// Pixel q's luminance variance of the mean over the samples so far, over its albedo's
// luminance squared (the demodulated signal's), `k` being 1/spp.
fn own_variance(q: u32, k: f32) -> f32 {
    let a = accum[q];
    let m = luminance(a.xyz * k);
    let variance = max(a.w * k - m * m, 0.0) / max(ap.spp - 1.0, 1.0);
    let l = max(luminance(feats[2u * q].xyz * k), 1e-3);
    return variance / (l * l);
}

@compute @workgroup_size(WORKGROUP_X, WORKGROUP_Y)
fn prepare(@builtin(global_invocation_id) gid: vec3<u32>) {
    let ii = pixel(gid);
    if ii < 0 {
        return;
    }
    let i = u32(ii);
    let k = 1.0 / ap.spp;
    let a = accum[i];
    let mean = a.xyz * k;
    let f0 = feats[2u * i] * k;
    let f1 = feats[2u * i + 1u] * k;
    let albedo = max(f0.xyz, vec3<f32>(1e-3));
    var noise = 0.0;
    if ap.spp >= f32(ATROUS_OWN_VARIANCE_SPP) {
        // The tracer's own variance, demodulated, through a 3x3 B1 Gaussian (svo-cpu's
        // gaussian3).
        let x = i32(gid.x);
        let y = i32(gid.y);
        var s = 0.0;
        var ws = 0.0;
        for (var qy = max(y - 1, 0); qy < min(y + 2, i32(ap.height)); qy++) {
            for (var qx = max(x - 1, 0); qx < min(x + 2, i32(ap.width)); qx++) {
                let q = u32(qy) * ap.width + u32(qx);
                let wt = (1.0 - 0.5 * abs(f32(qx - x))) * 0.5 * (1.0 - 0.5 * abs(f32(qy - y))) * 0.5;
                s += wt * own_variance(q, k);
                ws += wt;
            }
        }
        noise = sqrt(s / ws);
    } else {
        // Too few samples to tell their spread: the demodulated luminance's spread over the
        // 5x5 pixels around, weighted by normal and depth (svo-cpu's neighbourhood_variance).
        if any(f1.xyz != vec3<f32>(0.0)) {
            let x = i32(gid.x);
            let y = i32(gid.y);
            let iz = 1.0 / (ap.sigma_depth * max(f0.w, 1e-3));
            let isn = 1.0 / (ap.sigma_normal * ap.sigma_normal);
            var s1 = 0.0;
            var s2 = 0.0;
            var ws = 0.0;
            for (var qy = max(y - 2, 0); qy < min(y + 3, i32(ap.height)); qy++) {
                for (var qx = max(x - 2, 0); qx < min(x + 3, i32(ap.width)); qx++) {
                    let q = u32(qy) * ap.width + u32(qx);
                    let g0 = feats[2u * q] * k;
                    let dn = feats[2u * q + 1u].xyz * k - f1.xyz;
                    let dz = (g0.w - f0.w) * iz;
                    let wt = exp(-(dot(dn, dn) * isn + dz * dz));
                    let l = luminance(accum[q].xyz * k / max(g0.xyz, vec3<f32>(1e-3)));
                    s1 += wt * l;
                    s2 += wt * l * l;
                    ws += wt;
                }
            }
            let m1 = s1 / ws;
            noise = sqrt(max(s2 / ws - m1 * m1, 0.0));
        }
    }
    guide[2u * i] = f0;
    guide[2u * i + 1u] = vec4<f32>(f1.xyz, noise);
    src[i] = vec4<f32>(mean / albedo, 0.0);
}

const KERNEL = array<f32, 5>(1.0 / 16.0, 1.0 / 4.0, 3.0 / 8.0, 1.0 / 4.0, 1.0 / 16.0);

@compute @workgroup_size(WORKGROUP_X, WORKGROUP_Y)
fn filter_pass(@builtin(global_invocation_id) gid: vec3<u32>) {
    let ii = pixel(gid);
    if ii < 0 {
        return;
    }
    let i = u32(ii);
    let x = i32(gid.x);
    let y = i32(gid.y);
    let cp = src[i].xyz;
    let g0 = guide[2u * i];
    let g1 = guide[2u * i + 1u];
    let lp = luminance(cp);
    let width = ap.sigma_color * g1.w / ap.falloff + 1e-4;
    let step = i32(ap.step);
    var sum = vec3<f32>(0.0);
    var wsum = 0.0;
    for (var ky = 0; ky < 5; ky++) {
        let qy = y + (ky - 2) * step;
        if qy < 0 || qy >= i32(ap.height) {
            continue;
        }
        for (var kx = 0; kx < 5; kx++) {
            let qx = x + (kx - 2) * step;
            if qx < 0 || qx >= i32(ap.width) {
                continue;
            }
            let q = u32(qy) * ap.width + u32(qx);
            let cq = src[q].xyz;
            let q0 = guide[2u * q];
            let q1 = guide[2u * q + 1u];
            let dc = abs(luminance(cq) - lp) / width;
            let dn = dot(q1.xyz - g1.xyz, q1.xyz - g1.xyz);
            let dz = (q0.w - g0.w) / (ap.sigma_depth * max(g0.w, 1e-3));
            let da = dot(q0.xyz - g0.xyz, q0.xyz - g0.xyz);
            let w = KERNEL[kx] * KERNEL[ky]
                * exp(-dc - dn / (ap.sigma_normal * ap.sigma_normal) - dz * dz - da / (ap.sigma_albedo * ap.sigma_albedo));
            sum += cq * w;
            wsum += w;
        }
    }
    dst[i] = vec4<f32>(sum / wsum, 0.0);
}

@compute @workgroup_size(WORKGROUP_X, WORKGROUP_Y)
fn finish(@builtin(global_invocation_id) gid: vec3<u32>) {
    let ii = pixel(gid);
    if ii < 0 {
        return;
    }
    let i = u32(ii);
    dst[i] = vec4<f32>(src[i].xyz * max(guide[2u * i].xyz, vec3<f32>(1e-3)), 0.0);
}
