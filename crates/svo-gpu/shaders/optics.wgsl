// Reflection, refraction, Fresnel and the walk out of glass: what the path tracer (gi.wgsl)
// and the cone tracer's glass (cone.wgsl) share; crates/svo-cpu/src/sampling.rs and
// PackedOctree::trace_exit on the CPU. Expects traverse.wgsl.

fn reflect_about(d: vec3<f32>, n: vec3<f32>) -> vec3<f32> {
    return d - n * (2.0 * dot(d, n));
}

struct Refracted {
    ok: bool,
    dir: vec3<f32>,
}

fn refract_through(d: vec3<f32>, n: vec3<f32>, eta: f32) -> Refracted {
    var r: Refracted;
    let cos_i = -dot(d, n);
    let sin2_t = eta * eta * (1.0 - cos_i * cos_i);
    r.ok = sin2_t <= 1.0;
    if r.ok {
        r.dir = d * eta + n * (eta * cos_i - sqrt(1.0 - sin2_t));
    }
    return r;
}

fn fresnel(cos_i0: f32, n_from: f32, n_to: f32) -> f32 {
    let cos_i = clamp(cos_i0, 0.0, 1.0);
    let eta = n_from / n_to;
    let sin2_t = eta * eta * (1.0 - cos_i * cos_i);
    if sin2_t >= 1.0 {
        return 1.0;
    }
    let cos_t = sqrt(1.0 - sin2_t);
    let rs = (n_from * cos_i - n_to * cos_t) / (n_from * cos_i + n_to * cos_t);
    let rp = (n_from * cos_t - n_to * cos_i) / (n_from * cos_t + n_to * cos_i);
    return 0.5 * (rs * rs + rp * rp);
}

// Where a ray inside glass of material `id` leaves it (PackedOctree::trace_exit).
struct Exit {
    ok: bool,
    t: f32,
    normal: vec3<f32>,
    entered: bool,
    cell: u32,
    coord: vec3<u32>,
}

fn trace_exit(o: vec3<f32>, d: vec3<f32>, id: u32, depth: u32) -> Exit {
    var e: Exit;
    e.ok = false;
    e.entered = false;
    let s = setup(o, d, 0.0, BIG, depth);
    if !s.ok {
        return e;
    }
    let r = march(s, depth, STOP_LEAVING, id);
    if r.kind == BEYOND {
        return e;
    }
    e.ok = true;
    e.t = r.t / s.t_scale;
    if r.kind == STOPPED {
        e.normal = select(axis_normal(r.axis, s.mirror, 1.0), vec3<f32>(0.0), r.steps == 1u);
        if is_voxel(r.cell) {
            e.entered = true;
            e.cell = r.cell;
            e.coord = voxel_coord(r.pos, s.mirror, depth);
        }
    } else {
        e.normal = axis_normal(r.axis, s.mirror, 1.0);
    }
    return e;
}


// One segment of a refracted ray walking out of glass of material `id` (the loop body of
// svo_cpu::gi::walk_out_of_glass): where it meets the glass's boundary, the transmittance on
// the way, and the ray that leaves there if refraction allows. The caller decides whether it
// leaves (the path tracer by Fresnel, the cone tracer always) or reflects inside.
struct GlassSegment {
    // An exit was found (false: the walk left the cube inside the glass).
    ok: bool,
    // The exit point, on the face plane where there is a face.
    q: vec3<f32>,
    // The exit face's outward normal; zero where the ray was not inside after all.
    normal: vec3<f32>,
    tint: vec3<f32>,
    // The refracted direction out, when there is one (no total internal reflection).
    refracts: bool,
    out_dir: vec3<f32>,
    // The voxel entered directly through the face, hit at the out ray's start.
    entered: bool,
    hit: Hit,
}

fn glass_segment(o: vec3<f32>, d: vec3<f32>, id: u32, ior: f32, albedo: vec3<f32>, depth: u32) -> GlassSegment {
    var g: GlassSegment;
    let e = trace_exit(o, d, id, depth);
    g.ok = e.ok;
    if !e.ok {
        return g;
    }
    g.q = o + d * e.t;
    g.tint = pow(albedo, vec3<f32>(e.t / ABSORPTION_LENGTH));
    g.normal = e.normal;
    if all(e.normal == vec3<f32>(0.0)) {
        return g;
    }
    // Snap the exit point onto the face plane.
    for (var a = 0; a < 3; a++) {
        if e.normal[a] != 0.0 {
            g.q[a] = round(g.q[a]);
        }
    }
    let r = refract_through(d, -e.normal, ior);
    g.refracts = r.ok;
    g.out_dir = r.dir;
    g.entered = e.entered;
    if e.entered {
        g.hit.hit = true;
        g.hit.t = 0.0;
        g.hit.cell = e.cell;
        g.hit.coord = e.coord;
        g.hit.normal = -e.normal;
        g.hit.steps = 0u;
    }
    return g;
}
