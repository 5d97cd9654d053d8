// Voxel cone tracing over svo-light's entries: crates/svo-light/src/lib.rs (Radiance::cone,
// indirect) and crates/svo-cpu/src/cone.rs (the pixel) on the GPU, step for step. Expects
// cells.wgsl and `radiance_words` (three words per packed cell, then the root's entry: six
// halves, two to a word, the first in the low bits: red, green; blue, the opacity along x; the
// opacity along y, z), `materials`, format.wgsl and traverse.wgsl.

struct ConeEntry {
    color: vec3<f32>,
    opacity: vec3<f32>,
}

struct ConePair {
    fine: ConeEntry,
    coarse: ConeEntry,
}

fn cone_entry(index: u32) -> ConeEntry {
    let w = radiance_words(index);
    let rg = unpack2x16float(w.x);
    let bx = unpack2x16float(w.y);
    let yz = unpack2x16float(w.z);
    return ConeEntry(vec3<f32>(rg, bx.x), vec3<f32>(bx.y, yz));
}

fn cone_zero() -> ConeEntry {
    return ConeEntry(vec3<f32>(0.0), vec3<f32>(0.0));
}

fn cone_root() -> ConeEntry {
    return cone_entry(cell_layout.count);
}

fn octant_at(p: vec3<u32>, b: u32) -> u32 {
    return ((p.x >> b) & 1u) | (((p.y >> b) & 1u) << 1u) | (((p.z >> b) & 1u) << 2u);
}

fn is_branch(c: u32) -> bool {
    let ty = c >> TYPE_SHIFT;
    return ty == TYPE_BRANCH || ty == TYPE_FAR;
}

// The entry of the cell of size 2^j holding p, or zero for the empty cell above it.
fn cone_lookup(p: vec3<u32>, j: u32, depth: u32) -> ConeEntry {
    if j >= depth {
        return cone_root();
    }
    let grid = cone_grid_at(p, j, depth);
    if grid == CONE_NO_GRID {
        return cone_zero();
    }
    return cone_entry(grid * 9u + 1u + octant_at(p, j));
}

// The entries at sizes 2^j and 2^(j+1), in one descent.
fn cone_pair(p: vec3<u32>, j: u32, depth: u32) -> ConePair {
    if j + 1u >= depth {
        return ConePair(cone_lookup(p, j, depth), cone_root());
    }
    // Down to the grid whose octants are of size 2^(j+1), then one more step.
    let grid = cone_grid_at(p, j + 1u, depth);
    if grid == CONE_NO_GRID {
        return ConePair(cone_zero(), cone_zero());
    }
    let o = octant_at(p, j + 1u);
    let index = grid * 9u + 1u + o;
    let c = cell_at(index);
    var fine = cone_zero();
    if is_branch(c) {
        fine = cone_entry(child_of(grid, o, c) * 9u + 1u + octant_at(p, j));
    }
    return ConePair(fine, cone_entry(index));
}

// No grid: cone_grid_at's answer where an empty cell holds the point.
const CONE_NO_GRID: u32 = 0xffffffffu;

// The grid holding voxel p's cell of size 2^j (j < depth) as an octant (at level depth - 1 - j),
// or CONE_NO_GRID where an empty cell above it holds p.
fn cone_grid_at(p: vec3<u32>, j: u32, depth: u32) -> u32 {
    var grid = 0u;
    for (var l = 0u; l < depth - 1u - j; l++) {
        let o = octant_at(p, depth - 1u - l);
        let c = cell_at(grid * 9u + 1u + o);
        if !is_branch(c) {
            return CONE_NO_GRID;
        }
        grid = child_of(grid, o, c);
    }
    return grid;
}

// Two levels' samples mixed f of the way, colours weighted by their opacity (svo_light's
// mix_levels): .xyz radiance, .w opacity along the cone.
fn cone_mix(fine: vec4<f32>, coarse: vec4<f32>, f: f32) -> vec4<f32> {
    let wf = fine.w * (1.0 - f);
    let wc = coarse.w * f;
    let o = wf + wc;
    if o > 0.0 {
        return vec4<f32>((fine.xyz * wf + coarse.xyz * wc) / o, o);
    }
    return vec4<f32>(0.0);
}

// Radiance::smooth_sample: trilinear over the eight cells of size 2^j around p, and the same
// weights over their parents; cells outside the cube, or holding the face's layer, left out.
fn cone_smooth(p: vec3<f32>, j: u32, f: f32, dir: vec3<f32>, depth: u32, axis: u32, layer: u32) -> vec4<f32> {
    let sq = dir * dir;
    if j >= depth {
        let r = cone_root();
        return cone_mix(vec4<f32>(r.color, dot(r.opacity, sq)), vec4<f32>(r.color, dot(r.opacity, sq)), f);
    }
    let per_side = i32((1u << depth) >> j);
    let q = p / f32(1u << j) - 0.5;
    let base_f = floor(q);
    let frac = q - base_f;
    let base = vec3<i32>(base_f);
    var sum_c = array<vec3<f32>, 2>(vec3<f32>(0.0), vec3<f32>(0.0));
    var sum_a = array<f32, 2>(0.0, 0.0);
    var sum_w = array<f32, 2>(0.0, 0.0);
    for (var corner = 0u; corner < 8u; corner++) {
        let bits = vec3<u32>(corner & 1u, (corner >> 1u) & 1u, (corner >> 2u) & 1u);
        let cell = base + vec3<i32>(bits);
        if any(cell < vec3<i32>(0)) || any(cell >= vec3<i32>(per_side)) {
            continue;
        }
        let wv = select(1.0 - frac, frac, bits == vec3<u32>(1u));
        let w = wv.x * wv.y * wv.z;
        let c = u32(cell[axis]);
        let clear = vec2<bool>(c != (layer >> j), (c >> 1u) != (layer >> (j + 1u)));
        if w == 0.0 || !any(clear) {
            continue;
        }
        let uc = vec3<u32>(cell);
        let grid = cone_grid_at(uc << vec3<u32>(j), j, depth);
        for (var level = 0u; level < 2u; level++) {
            if !clear[level] {
                continue;
            }
            sum_w[level] += w;
            if grid == CONE_NO_GRID {
                continue;
            }
            var e: ConeEntry;
            if level == 0u {
                let octant = (uc.x & 1u) | ((uc.y & 1u) << 1u) | ((uc.z & 1u) << 2u);
                e = cone_entry(grid * 9u + 1u + octant);
            } else if j + 1u >= depth {
                e = cone_root();
            } else {
                // The parent's entry is its child grid's filter, in the grid's mip cell.
                e = cone_entry(grid * 9u);
            }
            let a = dot(e.opacity, sq) * w;
            sum_c[level] += e.color * a;
            sum_a[level] += a;
        }
    }
    var out = array<vec4<f32>, 2>(vec4<f32>(0.0), vec4<f32>(0.0));
    for (var level = 0u; level < 2u; level++) {
        if sum_a[level] > 0.0 {
            out[level] = vec4<f32>(sum_c[level] / sum_a[level], sum_a[level] / sum_w[level]);
        }
    }
    return cone_mix(out[0], out[1], f);
}

// The highest level whose cell around coordinate `c` does not reach `layer`
// (svo_light's Leaving::level_cap).
fn cone_level_cap(c: u32, layer: u32) -> u32 {
    let x = c ^ layer;
    return select(0u, firstLeadingBit(x), x != 0u);
}

// Radiance::cone_from_face: from half a voxel off the face at p with axis-aligned normal n,
// never sampling a cell that holds the voxels behind the face.
fn cone_from_face(p: vec3<f32>, n: vec3<f32>, dir: vec3<f32>, tan_half: f32, depth: u32) -> vec3<f32> {
    let an = abs(n);
    var axis = 0u;
    if an.y > an.x && an.y >= an.z {
        axis = 1u;
    } else if an.z > an.x && an.z > an.y {
        axis = 2u;
    }
    let layer = u32(max(floor(p[axis] - 0.5 * n[axis]), 0.0));
    return cone_march_from(p + n * 0.5, dir, tan_half, depth, axis, layer);
}

// Radiance::march leaving a face: the level is capped below the face's `layer` along `axis`
// (every cone on the GPU leaves a face).
fn cone_march_from(origin: vec3<f32>, dir: vec3<f32>, tan_half: f32, depth: u32, axis: u32, layer: u32)
    -> vec3<f32> {
    let side = f32(1u << depth);
    var color = vec3<f32>(0.0);
    var alpha = 0.0;
    var t = CONE_START;
    let growth = log2(1.0 + 2.0 * tan_half * CONE_STEP);
    var lg = 0.0;
    var have_lg = false;
    loop {
        if alpha >= CONE_OPAQUE {
            break;
        }
        let p = origin + dir * t;
        if min(p.x, min(p.y, p.z)) < 0.0 || max(p.x, max(p.y, p.z)) >= side {
            break;
        }
        let raw = 2.0 * t * tan_half;
        let q = vec3<u32>(p);
        // Capped where the diameter's level would exceed the face's cap (no log needed).
        let cap = cone_level_cap(q[axis], layer);
        let capped = raw > f32(1u << cap) && cap < depth;
        var size = 1.0;
        var k = 0.0;
        if capped {
            size = f32(1u << cap);
            k = f32(cap);
        } else if raw > 1.0 {
            if !have_lg {
                lg = log2(raw);
                have_lg = true;
            }
            size = raw;
            k = min(lg, f32(depth));
        }
        let j0 = u32(k);
        let f = k - f32(j0);
        var s: vec4<f32>;
        if params.frame.cone_filter == CONE_FILTER_SMOOTH {
            s = cone_smooth(p, j0, f, dir, depth, axis, layer);
        } else {
            let pair = cone_pair(q, j0, depth);
            // svo_light's blend: colours weighted by their opacity along the cone.
            s = cone_mix(vec4<f32>(pair.fine.color, dot(pair.fine.opacity, dir * dir)),
                         vec4<f32>(pair.coarse.color, dot(pair.coarse.opacity, dir * dir)), f);
        }
        let opacity = s.w;
        if opacity > 0.0 {
            let c = s.xyz;
            let a = 1.0 - sqrt(1.0 - min(opacity, 1.0));
            color += (1.0 - alpha) * c * a;
            alpha += (1.0 - alpha) * a;
        }
        t += size * CONE_STEP;
        if capped {
            have_lg = false;
        } else if have_lg {
            lg += growth;
        }
    }
    return color + (1.0 - alpha) * background(dir);
}

// svo_light::indirect: params.cones diffuse cones around the normal: the classic six (one along
// the normal, five at 60 degrees) at DEFAULT_CONES, otherwise that many equal spiral cones
// (svo_light::spiral_cone) covering CONE_COVERAGE of the hemisphere.
fn cone_indirect(p: vec3<f32>, n: vec3<f32>, depth: u32) -> vec3<f32> {
    let s = select(-1.0, 1.0, n.z >= 0.0);
    let a = -1.0 / (s + n.z);
    let b = n.x * n.y * a;
    let tb = vec3<f32>(1.0 + s * n.x * n.x * a, s * b, -s * n.x);
    let ub = vec3<f32>(b, s + n.y * n.y * a, -n.y);
    let count = params.cones;
    if count != DEFAULT_CONES {
        let c = 1.0 - CONE_COVERAGE / f32(count);
        let tan_half = sqrt(1.0 - c * c) / c;
        var spiral = vec3<f32>(0.0);
        for (var i = 0u; i < count; i++) {
            let r2 = (f32(i) + 0.5) / f32(count);
            let phi = f32(i) * CONE_GOLDEN_ANGLE;
            let d = n * sqrt(1.0 - r2) + (tb * cos(phi) + ub * sin(phi)) * sqrt(r2);
            spiral += cone_from_face(p, n, d, tan_half, depth);
        }
        return spiral / f32(count);
    }
    var sum = CONE_W_NORMAL * cone_from_face(p, n, n, CONE_DIFFUSE_TAN, depth);
    let w_side = (1.0 - CONE_W_NORMAL) / 5.0;
    for (var i = 0u; i < 5u; i++) {
        let phi = f32(i) * (2.0 * 3.14159265 / 5.0);
        let d = n * 0.5 + (tb * cos(phi) + ub * sin(phi)) * 0.8660254;
        sum += w_side * cone_from_face(p, n, d, CONE_DIFFUSE_TAN, depth);
    }
    return sum;
}

// The vct radiance of a primary hit (svo_cpu::cone::shade): an opaque surface's, or through
// glass a Fresnel-weighted reflection cone and the refracted ray traced exactly out of the pane
// to what lies behind it, which may be glass again: up to VCT_GLASS_LAYERS panes one after
// another, glass past them as diffuse; a pane's opaque share diffuse.
// `given`: the diffuse light a gather of the pixel's block made for an opaque primary hit
// (.w = 1; render.wgsl's share_gathers), or none (.w = 0).
fn vct_radiance(o0: vec3<f32>, dir0: vec3<f32>, h0: Hit, indirect_only: bool, given0: vec4<f32>) -> vec3<f32> {
    let depth = params.frame.depth;
    var o = o0;
    var dir = dir0;
    var h = h0;
    var given = given0;
    var radiance = vec3<f32>(0.0);
    var throughput = vec3<f32>(1.0);
    for (var layer = 0u; layer < VCT_GLASS_LAYERS; layer++) {
        let id = (h.cell >> TYPE_SHIFT) - TYPE_VOXEL_BASE;
        let m0 = materials[2u * id];
        let n = h.normal;
        let transparency = m0.w;
        if u32(m0.x) != MATERIAL_GLASS || all(n == vec3<f32>(0.0)) || transparency <= 0.0 {
            break;
        }
        if transparency < 1.0 {
            radiance += throughput * (1.0 - transparency) * vct_surface(o, dir, h, indirect_only, vec4<f32>(0.0));
        }
        let ior = m0.y;
        let d = normalize(dir);
        let p = hit_point(o, dir, h);
        let f = fresnel(-dot(d, n), 1.0, ior);
        radiance += throughput * transparency * f * cone_from_face(p, n, reflect_about(d, n), max(m0.z, 0.05), depth);
        let albedo = voxel_albedo(h.cell);
        var inside = reflect_about(d, n);
        let r0 = refract_through(d, n, 1.0 / ior);
        if r0.ok {
            inside = r0.dir;
        }
        // The walk out (svo_cpu::gi::walk_out_of_glass): where it leaves, the ray goes on from
        // there (`out_o`, `out_d`), into the voxel it entered directly or to what it hits.
        var origin = p - n * RAY_EPS;
        var tint = vec3<f32>(1.0);
        var left = false;
        var entered = false;
        var out_o = vec3<f32>(0.0);
        var out_d = vec3<f32>(0.0);
        for (var k = 0u; k < VCT_MAX_INTERNAL; k++) {
            let g = glass_segment(origin, inside, id, ior, albedo, depth);
            if !g.ok {
                break;
            }
            tint *= g.tint;
            if all(g.normal == vec3<f32>(0.0)) {
                left = true;
                out_o = g.q;
                out_d = inside;
                break;
            }
            // It leaves wherever refraction allows.
            if g.refracts {
                left = true;
                out_o = g.q + g.normal * RAY_EPS;
                out_d = g.out_dir;
                if g.entered {
                    entered = true;
                    h = g.hit;
                }
                break;
            }
            inside = reflect_about(inside, g.normal);
            origin = g.q - g.normal * RAY_EPS;
        }
        if !left {
            return radiance;
        }
        throughput *= transparency * (1.0 - f) * tint;
        if !entered {
            h = trace(out_o, out_d, 0.0, BIG, depth);
            if !h.hit {
                return radiance + throughput * background(out_d);
            }
        }
        o = out_o;
        dir = out_d;
        given = vec4<f32>(0.0);
    }
    // An opaque surface, or glass past the last pane passed through (as diffuse).
    return radiance + throughput * vct_surface(o, dir, h, indirect_only, given);
}

// svo_cpu::cone::Gathered::at: whether the diffuse cones gather at primary hit `h` as at an
// opaque surface (not transparent glass, not with the eye inside a voxel).
fn vct_gathers_at(h: Hit) -> bool {
    let m0 = materials[2u * ((h.cell >> TYPE_SHIFT) - TYPE_VOXEL_BASE)];
    return !all(h.normal == vec3<f32>(0.0)) && !(u32(m0.x) == MATERIAL_GLASS && m0.w > 0.0);
}

// The vct radiance of an opaque surface: emission, the sun with a shadow ray, the diffuse cones,
// and for metal a specular cone along the mirror direction (glass as diffuse).
fn vct_surface(o: vec3<f32>, dir: vec3<f32>, h: Hit, indirect_only: bool, given: vec4<f32>) -> vec3<f32> {
    let albedo = voxel_albedo(h.cell);
    let id = (h.cell >> TYPE_SHIFT) - TYPE_VOXEL_BASE;
    let m0 = materials[2u * id];
    let glow = albedo * materials[2u * id + 1u].x;
    let n = h.normal;
    if all(n == vec3<f32>(0.0)) {
        return glow;
    }
    let depth = params.frame.depth;
    let p = hit_point(o, dir, h);
    var metal = 0.0;
    var roughness = 0.0;
    if u32(m0.x) == MATERIAL_METAL {
        roughness = m0.y;
        metal = m0.z;
    }
    var gathered = given.xyz;
    if given.w == 0.0 {
        gathered = cone_indirect(p, n, depth);
    }
    let diffuse = albedo * gathered;
    var specular = vec3<f32>(0.0);
    if metal > 0.0 {
        let r = dir - 2.0 * dot(dir, n) * n;
        specular = albedo * cone_from_face(p, n, r, max(roughness, 0.05), depth);
    }
    let indirect = diffuse * (1.0 - metal) + specular * metal;
    if indirect_only {
        return indirect;
    }
    var direct = glow;
    let cos_sun = dot(n, params.frame.sun_dir);
    if cos_sun > 0.0 && !occluded(p + n * RAY_EPS, params.frame.sun_dir, BIG, depth) {
        direct += albedo * params.frame.sun * (cos_sun / 3.14159265) * (1.0 - metal);
    }
    return direct + indirect;
}
