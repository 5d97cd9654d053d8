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

