// The spatiotemporal variance-guided filter of crates/svo-cpu/src/denoise/svgf.rs as GPU passes,
// step for step (that file explains the algorithm): `reproject` (on a camera change) takes the
// history of the pixels that saw the same face plane, `integrate` weighs it against the
// tracer's mean, `variance` estimates each pixel's noise, `filter_pass` runs one 3x3
// variance-guided à-trous pass (steps 1, 2, 4, 8, 16, ping-ponging `a` and `b`), `finish`
// multiplies the albedo back; this frame's `now` is the next one's `hist`.

struct SvgfParams {
    width: u32,
    height: u32,
    step: u32,
    spp: f32,
    cap: f32,
    min_history: f32,
    sigma_color: f32,
    sigma_normal: f32,
    sigma_depth: f32,
    pad0: f32,
    pad1: f32,
    pad2: f32,
    // This frame's camera and the last one's (the generated contract's FrameConstants).
    cur: FrameConstants,
    prev: FrameConstants,
}

@group(0) @binding(0) var<uniform> sp: SvgfParams;
// The tracer's sums: (radiance, luminance²) and (albedo, depth), (normal, plane).
@group(0) @binding(1) var<storage, read> accum: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> feats: array<vec4<f32>>;
// Per pixel, 3 vec4: (colour, length), (m1, m2, plane, 0), (normal, depth): the guides the
// filter's taps read sit in one vec4 beside the colour. `hist` is the last frame's, `now` this
// frame's (the host swaps the two buffers from frame to frame); `base` (2 vec4) the history reprojected at the camera change.
@group(0) @binding(3) var<storage, read_write> hist: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> base: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read_write> now: array<vec4<f32>>;
// The filtered signal (demodulated colour, variance), ping-ponged.
@group(0) @binding(6) var<storage, read_write> a: array<vec4<f32>>;
@group(0) @binding(7) var<storage, read_write> b: array<vec4<f32>>;

fn pixel(gid: vec3<u32>) -> i32 {
    if gid.x >= sp.width || gid.y >= sp.height {
        return -1;
    }
    return i32(gid.y * sp.width + gid.x);
}

fn k_spp() -> f32 {
    return 1.0 / max(sp.spp, 1.0);
}

fn albedo_of(i: u32) -> vec3<f32> {
    return feats[2u * i].xyz * k_spp();
}

fn depth_of(i: u32) -> f32 {
    return feats[2u * i].w * k_spp();
}

fn normal_of(i: u32) -> vec3<f32> {
    return feats[2u * i + 1u].xyz * k_spp();
}

fn plane_of(i: u32) -> f32 {
    return feats[2u * i + 1u].w * k_spp();
}

@compute @workgroup_size(WORKGROUP_X, WORKGROUP_Y)
fn reproject(@builtin(global_invocation_id) gid: vec3<u32>) {
    let ii = pixel(gid);
    if ii < 0 {
        return;
    }
    let i = u32(ii);
    base[2u * i] = vec4<f32>(0.0);
    base[2u * i + 1u] = vec4<f32>(0.0);
    let n = normal_of(i);
    if all(n == vec3<f32>(0.0)) {
        return;
    }
    // The pixel centre's ray meets the face plane it saw (its depth where grazing).
    let dir = frame_ray_dir(sp.cur, f32(gid.x) + 0.5, f32(gid.y) + 0.5);
    let plane = plane_of(i);
    let dn = dot(n, dir);
    var t = depth_of(i);
    if abs(dn) > 1e-4 {
        let tp = (plane - dot(n, sp.cur.eye)) / dn;
        if tp > 0.0 && tp < 3.0e38 {
            t = tp;
        }
    }
    let p = sp.cur.eye + dir * t;
    let e = p - sp.prev.eye;
    let z = dot(e, sp.prev.forward);
    if !(z > 1e-6 * length(e)) {
        return;
    }
    let px = (dot(e, sp.prev.right) / z / (sp.prev.tan_half * sp.prev.aspect) + 1.0) * 0.5 * f32(sp.width);
    let py = (1.0 - dot(e, sp.prev.up) / z / sp.prev.tan_half) * 0.5 * f32(sp.height);
    let fx = px - 0.5;
    let fy = py - 0.5;
    let x0 = floor(fx);
    let y0 = floor(fy);
    let ax = fx - x0;
    let ay = fy - y0;
    var c = vec4<f32>(0.0);
    var m = vec4<f32>(0.0);
    var wsum = 0.0;
    for (var k = 0; k < 4; k++) {
        let dx = k & 1;
        let dy = k >> 1u;
        var wt = select(1.0 - ax, ax, dx == 1) * select(1.0 - ay, ay, dy == 1);
        let qx = i32(x0) + dx;
        let qy = i32(y0) + dy;
        if wt <= 0.0 || qx < 0 || qy < 0 || qx >= i32(sp.width) || qy >= i32(sp.height) {
            continue;
        }
        let q = u32(qy) * sp.width + u32(qx);
        let h0 = hist[3u * q];
        let h1 = hist[3u * q + 1u];
        if dot(hist[3u * q + 2u].xyz, n) < 0.9 || abs(h1.z - plane) > 0.1 || h0.w <= 0.0 {
            continue;
        }
        c += h0 * wt;
        m += vec4<f32>(h1.xy, 0.0, 0.0) * wt;
        wsum += wt;
    }
    if wsum < 1e-3 {
        return;
    }
    let inv = 1.0 / wsum;
    base[2u * i] = vec4<f32>(c.xyz * inv, min(c.w * inv, sp.cap));
    base[2u * i + 1u] = m * inv;
}

@compute @workgroup_size(WORKGROUP_X, WORKGROUP_Y)
fn integrate(@builtin(global_invocation_id) gid: vec3<u32>) {
    let ii = pixel(gid);
    if ii < 0 {
        return;
    }
    let i = u32(ii);
    let n = max(sp.spp, 1.0);
    let acc = accum[i];
    let mean = acc.xyz * k_spp();
    let lm = luminance(mean);
    let variance = max(acc.w * k_spp() - lm * lm, 0.0) / max(sp.spp - 1.0, 1.0);
    let al = max(albedo_of(i), vec3<f32>(1e-3));
    let la = max(luminance(al), 1e-3);
    let color = mean / al;
    let m1 = luminance(color);
    let spread = variance * (n - 1.0) / (la * la);
    let b0 = base[2u * i];
    let b1 = base[2u * i + 1u];
    let total = b0.w + n;
    let c = (b0.xyz * b0.w + color * n) / total;
    now[3u * i] = vec4<f32>(c, total);
    now[3u * i + 1u] =
        vec4<f32>((b1.x * b0.w + m1 * n) / total, (b1.y * b0.w + (m1 * m1 + spread) * n) / total, plane_of(i), 0.0);
    now[3u * i + 2u] = vec4<f32>(normal_of(i), depth_of(i));
    a[i] = vec4<f32>(c, 0.0);
}

@compute @workgroup_size(WORKGROUP_X, WORKGROUP_Y)
fn variance(@builtin(global_invocation_id) gid: vec3<u32>) {
    let ii = pixel(gid);
    if ii < 0 {
        return;
    }
    let i = u32(ii);
    let p0 = now[3u * i];
    let p1 = now[3u * i + 1u];
    let own = max(p1.y - p1.x * p1.x, 0.0);
    var spread = own;
    let gp = now[3u * i + 2u];
    let np = gp.xyz;
    if p0.w < sp.min_history && any(np != vec3<f32>(0.0)) {
        // 5x5 around the pixel, on the same surface.
        let zp = gp.w;
        let iz = 1.0 / (sp.sigma_depth * max(zp, 1e-3));
        let isn = 1.0 / (sp.sigma_normal * sp.sigma_normal);
        var s1 = 0.0;
        var s2 = 0.0;
        var ws = 0.0;
        for (var qy = max(i32(gid.y) - 2, 0); qy < min(i32(gid.y) + 3, i32(sp.height)); qy++) {
            for (var qx = max(i32(gid.x) - 2, 0); qx < min(i32(gid.x) + 3, i32(sp.width)); qx++) {
                let q = u32(qy) * sp.width + u32(qx);
                let g = now[3u * q + 2u];
                let dz = (g.w - zp) * iz;
                let dn = g.xyz - np;
                let wt = exp(-(dot(dn, dn) * isn + dz * dz));
                let m = now[3u * q + 1u];
                s1 += wt * m.x;
                s2 += wt * m.y;
                ws += wt;
            }
        }
        let m1 = s1 / ws;
        spread = max(s2 / ws - m1 * m1, own);
    }
    a[i] = vec4<f32>(a[i].xyz, spread / max(p0.w, 1.0));
}

// The 3x3 B-spline kernel's weight at offset k in -1..=1 (a select: an indexed constant array
// is slow on some drivers).
fn k3(k: i32) -> f32 {
    return select(0.25, 0.5, k == 0);
}

// One pass from `a` into `b`; the host swaps the two bindings between passes.
@compute @workgroup_size(WORKGROUP_X, WORKGROUP_Y)
fn filter_pass(@builtin(global_invocation_id) gid: vec3<u32>) {
    let ii = pixel(gid);
    if ii < 0 {
        return;
    }
    let i = u32(ii);
    let x = i32(gid.x);
    let y = i32(gid.y);
    // The luminance weight's width: sigma_color standard deviations from a 3x3 blur of the
    // variance.
    var v = 0.0;
    var vw = 0.0;
    for (var dy = -1; dy <= 1; dy++) {
        for (var dx = -1; dx <= 1; dx++) {
            let qx = x + dx;
            let qy = y + dy;
            if qx < 0 || qy < 0 || qx >= i32(sp.width) || qy >= i32(sp.height) {
                continue;
            }
            let wt = k3(dx) * k3(dy);
            v += wt * a[u32(qy) * sp.width + u32(qx)].w;
            vw += wt;
        }
    }
    let iw = 1.0 / (sp.sigma_color * sqrt(max(v / vw, 0.0)) + 1e-6);
    let cp = a[i];
    let lp = luminance(cp.xyz);
    let gp = now[3u * i + 2u];
    let np = gp.xyz;
    let zp = gp.w;
    let iz = 1.0 / (sp.sigma_depth * max(zp, 1e-3));
    let isn = 1.0 / (sp.sigma_normal * sp.sigma_normal);
    let step = i32(sp.step);
    var sum = vec3<f32>(0.0);
    var var_sum = 0.0;
    var wsum = 0.0;
    for (var ky = -1; ky <= 1; ky++) {
        let qy = y + ky * step;
        if qy < 0 || qy >= i32(sp.height) {
            continue;
        }
        for (var kx = -1; kx <= 1; kx++) {
            let qx = x + kx * step;
            if qx < 0 || qx >= i32(sp.width) {
                continue;
            }
            let q = u32(qy) * sp.width + u32(qx);
            let cq = a[q];
            let dc = abs(luminance(cq.xyz) - lp) * iw;
            let g = now[3u * q + 2u];
            let dn = g.xyz - np;
            let dz = (g.w - zp) * iz;
            let wt = k3(kx) * k3(ky) * exp(-(dc + dot(dn, dn) * isn + dz * dz));
            sum += cq.xyz * wt;
            var_sum += wt * wt * cq.w;
            wsum += wt;
        }
    }
    b[i] = vec4<f32>(sum / wsum, var_sum / (wsum * wsum));
}

// The result, from `a` (the last pass's output) into `b`.
@compute @workgroup_size(WORKGROUP_X, WORKGROUP_Y)
fn finish(@builtin(global_invocation_id) gid: vec3<u32>) {
    let ii = pixel(gid);
    if ii < 0 {
        return;
    }
    let i = u32(ii);
    let n = normal_of(i);
    if all(n == vec3<f32>(0.0)) && depth_of(i) >= SKY_DEPTH * 0.5 {
        b[i] = vec4<f32>(accum[i].xyz * k_spp(), 0.0);
        return;
    }
    b[i] = vec4<f32>(a[i].xyz * max(albedo_of(i), vec3<f32>(1e-3)), 0.0);
}
