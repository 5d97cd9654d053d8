// The path tracer of crates/svo-cpu/src/gi.rs on the GPU: one sample per pixel per dispatch,
// added into float accumulation buffers. The same materials, sky, sun and next-event
// estimation; the random numbers are a per-pixel PCG hash stream (Jarzynski and Olano 2020), not
// the CPU's PCG32, so the two agree in distribution, not bit for bit.
// Expects format.wgsl, common.wgsl and traverse.wgsl.

struct GiParams {
    frame: FrameConstants,
    sun_radiance: vec3<f32>,
    sun_cos: f32,
    pad_a: f32,
    seed: u32,
    max_bounces: u32,
    russian_roulette: u32,
    sample_index: u32,
    pad0: u32,
    pad1: u32,
    pad2: u32,
}

@group(0) @binding(0) var<uniform> gp: GiParams;
// Two vec4 per material id: (kind, p0, p1, p2), (emission, 0, 0, 0). Kind 0 diffuse,
// 1 metal (roughness, metalness), 2 glass (ior, roughness, transparency).
@group(0) @binding(1) var<storage, read> materials: array<vec4<f32>>;
// Per pixel: radiance sum (rgb) and squared-luminance sum (a).
@group(0) @binding(2) var<storage, read_write> accum: array<vec4<f32>>;
// Per pixel, two vec4: albedo sum (rgb) and depth sum (a); normal sum (rgb).
@group(0) @binding(3) var<storage, read_write> feats: array<vec4<f32>>;

const PI: f32 = 3.14159265;
const MAX_INTERNAL: u32 = 32u;

var<private> rng_state: u32;

fn pcg(v: u32) -> u32 {
    let state = v * 747796405u + 2891336453u;
    let word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

fn rand() -> f32 {
    rng_state = pcg(rng_state);
    return f32(rng_state >> 8u) * (1.0 / 16777216.0);
}

fn background(dir: vec3<f32>) -> vec3<f32> {
    let t = sqrt(clamp(normalize(dir).z, 0.0, 1.0));
    return gp.frame.horizon + (gp.frame.zenith - gp.frame.horizon) * t;
}

fn sky(dir: vec3<f32>, with_sun: bool) -> vec3<f32> {
    let d = normalize(dir);
    var l = background(d);
    if with_sun && dot(d, gp.frame.sun_dir) >= gp.sun_cos {
        l += gp.sun_radiance;
    }
    return l;
}

// Duff et al. 2017.
fn cosine_hemisphere(n: vec3<f32>) -> vec3<f32> {
    let u1 = rand();
    let u2 = rand();
    let r = sqrt(u1);
    let phi = 2.0 * PI * u2;
    let sgn = select(-1.0, 1.0, n.z >= 0.0);
    let a = -1.0 / (sgn + n.z);
    let b = n.x * n.y * a;
    let t = vec3<f32>(1.0 + sgn * n.x * n.x * a, sgn * b, -sgn * n.x);
    let bt = vec3<f32>(b, sgn + n.y * n.y * a, -n.y);
    return t * (r * cos(phi)) + bt * (r * sin(phi)) + n * sqrt(max(1.0 - u1, 0.0));
}

fn in_unit_ball() -> vec3<f32> {
    for (var i = 0; i < 64; i++) {
        let p = vec3<f32>(rand(), rand(), rand()) * 2.0 - 1.0;
        if dot(p, p) <= 1.0 {
            return p;
        }
    }
    return vec3<f32>(0.0);
}

fn fuzz(v: vec3<f32>, roughness: f32) -> vec3<f32> {
    let f = v + in_unit_ball() * roughness;
    if dot(f, f) > 0.0 {
        return normalize(f);
    }
    return v;
}

@compute @workgroup_size(WORKGROUP_X, WORKGROUP_Y)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    if gid.x >= gp.frame.width || gid.y >= gp.frame.height {
        return;
    }
    let i = gid.y * gp.frame.width + gid.x;
    rng_state = pcg(i ^ pcg(gp.sample_index ^ pcg(gp.seed)));
    let px = f32(gid.x) + rand();
    let py = f32(gid.y) + rand();
    var ro = gp.frame.eye;
    var rd = frame_ray_dir(gp.frame, px, py);

    var radiance = vec3<f32>(0.0);
    var first_albedo = vec3<f32>(1.0);
    var first_normal = vec3<f32>(0.0);
    var first_depth = SKY_DEPTH;
    var first_plane = 0.0;
    var throughput = vec3<f32>(1.0);
    var specular = true;
    var pending = false;
    var ph: Hit;
    // Segment `bounce` leaves the bounce-th scattering event (0: the camera); the last one,
    // after max_bounces events, gathers sky and emission only (see svo-cpu's gi.rs).
    for (var bounce = 0u; bounce <= gp.max_bounces; bounce++) {
        var h: Hit;
        if pending {
            h = ph;
            pending = false;
        } else {
            h = trace(ro, rd, 0.0, BIG, gp.frame.depth);
        }
        if !h.hit {
            radiance += throughput * sky(rd, specular);
            break;
        }
        let n = h.normal;
        let albedo = voxel_albedo(h.cell);
        if bounce == 0u {
            first_albedo = albedo;
            first_normal = n;
            first_depth = h.t * length(rd);
            first_plane = dot(n, hit_point(ro, rd, h));
        }
        let id = (h.cell >> TYPE_SHIFT) - TYPE_VOXEL_BASE;
        let m0 = materials[2u * id];
        let m1 = materials[2u * id + 1u];
        radiance += throughput * albedo * m1.x;
        if bounce == gp.max_bounces || all(n == vec3<f32>(0.0)) {
            break;
        }
        let p = hit_point(ro, rd, h);
        let d = normalize(rd);
        let kind = u32(m0.x);
        var scattered = false;
        if kind == MATERIAL_GLASS && rand() < m0.w {
            // glass: ior m0.y, roughness m0.z
            let ior = m0.y;
            let cos_i = -dot(d, n);
            if rand() < fresnel(cos_i, 1.0, ior) {
                ro = p + n * RAY_EPS;
                rd = fuzz(reflect_about(d, n), m0.z);
            } else {
                let rf = refract_through(d, n, 1.0 / ior);
                var inside = reflect_about(d, n);
                if rf.ok {
                    inside = fuzz(rf.dir, m0.z);
                }
                // walk inside the glass
                var o2 = p - n * RAY_EPS;
                var d2 = inside;
                var tint = vec3<f32>(1.0);
                var left = false;
                for (var k = 0u; k < MAX_INTERNAL; k++) {
                    let g = glass_segment(o2, d2, id, ior, albedo, gp.frame.depth);
                    if !g.ok {
                        break;
                    }
                    tint *= g.tint;
                    if all(g.normal == vec3<f32>(0.0)) {
                        ro = g.q;
                        rd = d2;
                        left = true;
                        break;
                    }
                    // Fresnel decides whether it leaves or reflects inside.
                    let leave = rand() >= fresnel(dot(d2, g.normal), ior, 1.0);
                    if leave && g.refracts {
                        ro = g.q + g.normal * RAY_EPS;
                        rd = g.out_dir;
                        if g.entered {
                            ph = g.hit;
                            pending = true;
                        }
                        left = true;
                        break;
                    }
                    d2 = reflect_about(d2, g.normal);
                    o2 = g.q - g.normal * RAY_EPS;
                }
                if !left {
                    break;
                }
                throughput *= tint;
            }
            specular = true;
            scattered = true;
        } else if kind == MATERIAL_METAL && rand() < m0.z {
            // metal: roughness m0.y
            let r = reflect_about(d, n) + in_unit_ball() * m0.y;
            if dot(r, n) <= 0.0 {
                break;
            }
            throughput *= albedo;
            ro = p + n * RAY_EPS;
            rd = normalize(r);
            specular = true;
            scattered = true;
        }
        if !scattered {
            let origin = p + n * RAY_EPS;
            let c = dot(n, gp.frame.sun_dir);
            if c > 0.0 && !occluded(origin, gp.frame.sun_dir, BIG, gp.frame.depth) {
                radiance += throughput * albedo * (gp.frame.sun * (c / PI));
            }
            throughput *= albedo;
            ro = origin;
            rd = cosine_hemisphere(n);
            specular = false;
        }
        if gp.russian_roulette != 0u && bounce >= 2u {
            let q = clamp(max(throughput.x, max(throughput.y, throughput.z)), 0.05, 0.95);
            if rand() >= q {
                break;
            }
            throughput /= q;
        }
    }
    let l = luminance(radiance);
    accum[i] += vec4<f32>(radiance, l * l);
    feats[2u * i] += vec4<f32>(first_albedo, first_depth);
    feats[2u * i + 1u] += vec4<f32>(first_normal, first_plane);
}
