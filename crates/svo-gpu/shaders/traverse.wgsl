// Ray traversal of the packed octree in 32-bit fixed point: the same steps, in the same order and
// with the same float formulas, as crates/svo/src/traverse.rs (setup, descend, stop?, advance,
// pop). Expects the generated format constants (shaders/generated/format.wgsl) before it, and
// cells.wgsl (`cell_at`, the packed octree).

const BIG: f32 = 1e30;
// The largest f32 below 2^32.
const MAX_FX: f32 = 4294967040.0;

const STOP_AT_VOXEL: u32 = 0u;  // first hit / any hit
const STOP_LEAVING: u32 = 1u;   // exit query: stop at the first cell that is not voxel `stay`

struct Setup {
    ok: bool,
    mirror: u32,
    dir: vec3<f32>,
    t_scale: f32,
    t_start: f32,
    t_max: f32,
    start_fx: vec3<u32>,
    entry_axis: i32,
}

// Clips the ray to the cube [0, 2^depth]^3 and mirrors it so every direction component is >= 0.
fn setup(o: vec3<f32>, d: vec3<f32>, t_min: f32, t_max: f32, depth: u32) -> Setup {
    var s: Setup;
    s.ok = false;
    let n = f32(1u << depth);
    let m = max(abs(d.x), max(abs(d.y), abs(d.z)));
    if !(m > 0.0) {
        return s;
    }
    let dn = d / m;
    let t_lo = t_min * m;
    let t_hi = min(t_max * m, BIG);
    var near = -BIG;
    var far = BIG;
    var near_axis = -1;
    for (var a = 0; a < 3; a++) {
        if dn[a] != 0.0 {
            let inv = 1.0 / dn[a];
            let t0 = (0.0 - o[a]) * inv;
            let t1 = (n - o[a]) * inv;
            let tn = select(t1, t0, dn[a] > 0.0);
            let tf = select(t0, t1, dn[a] > 0.0);
            if tn > near {
                near = tn;
                near_axis = a;
            }
            far = min(far, tf);
        } else if !(o[a] >= 0.0 && o[a] < n) {
            return s;
        }
    }
    let entry = select(-1, near_axis, near >= t_lo);
    let t_start = max(near, t_lo);
    if t_start >= far || t_start > t_hi {
        return s;
    }
    let scale = exp2(f32(32u - depth));
    var mirror = 0u;
    var start = vec3<u32>(0u);
    for (var a = 0; a < 3; a++) {
        let w = (o[a] + dn[a] * t_start) * scale;
        var fx: f32;
        if dn[a] < 0.0 {
            mirror |= 1u << u32(a);
            fx = 4294967296.0 - ceil(w);
        } else {
            fx = floor(w);
        }
        start[a] = u32(clamp(fx, 0.0, MAX_FX));
        if entry == a {
            start[a] = 0u;
        }
    }
    s.ok = true;
    s.mirror = mirror;
    s.dir = abs(dn);
    s.t_scale = m;
    s.t_start = t_start;
    s.t_max = t_hi;
    s.start_fx = start;
    s.entry_axis = entry;
    return s;
}

const STOPPED: u32 = 0u;
const LEFT_CUBE: u32 = 1u;
const BEYOND: u32 = 2u;

struct Outcome {
    kind: u32,
    t: f32,          // t' (divide by t_scale for the ray's own t)
    cell: u32,
    pos: vec3<u32>,
    axis: i32,
    steps: u32,
}

fn child_of(grid: u32, octant: u32, cell: u32) -> u32 {
    let target_grid = grid + (cell & PAYLOAD_MASK);
    if (cell >> TYPE_SHIFT) == TYPE_FAR {
        return cell_at(target_grid * CELLS_PER_GRID + 1u + octant);
    }
    return target_grid;
}

fn is_voxel(cell: u32) -> bool {
    return (cell >> TYPE_SHIFT) >= TYPE_VOXEL_BASE;
}

fn stops(cell: u32, mode: u32, stay: u32) -> bool {
    if mode == STOP_AT_VOXEL {
        return is_voxel(cell);
    }
    return !(is_voxel(cell) && (cell >> TYPE_SHIFT) - TYPE_VOXEL_BASE == stay);
}

// The integer walk.
fn march(s: Setup, depth: u32, mode: u32, stay: u32) -> Outcome {
    var out: Outcome;
    let scale = exp2(f32(32u - depth));
    let origin = s.start_fx;
    let dfx = s.dir * scale;
    let inv = select(vec3<f32>(1.0) / dfx, vec3<f32>(3e28), dfx == vec3<f32>(0.0));
    let t_max = s.t_max - s.t_start;
    var stack: array<u32, MAX_DEPTH>;
    var level = 0u;
    stack[0] = 0u;
    var pos = origin;
    var t = 0.0;
    var axis = s.entry_axis;
    var steps = 0u;
    loop {
        steps += 1u;
        // descend
        var cell: u32;
        loop {
            let grid = stack[level];
            let b = 31u - level;
            let octant = (((pos.x >> b) & 1u) | (((pos.y >> b) & 1u) << 1u) | (((pos.z >> b) & 1u) << 2u)) ^ s.mirror;
            cell = cell_at(grid * CELLS_PER_GRID + 1u + octant);
            let ty = cell >> TYPE_SHIFT;
            if ty != TYPE_BRANCH && ty != TYPE_FAR {
                break;
            }
            // Never below the leaf level: a branch there (only cells taken on trust from a file
            // can hold one) reads as empty, as on the CPU, so no buffer makes the walk loop.
            if level + 1u >= depth {
                cell = 0u;
                break;
            }
            level += 1u;
            stack[level] = child_of(grid, octant, cell);
        }
        // stop?
        if stops(cell, mode, stay) {
            out.kind = STOPPED;
            out.t = s.t_start + t;
            out.cell = cell;
            out.pos = pos;
            out.axis = axis;
            out.steps = steps;
            return out;
        }
        // advance: leave the cell of side 2^(31 - level) through its exit face
        // An empty cell's skip code stretches it into a box with no voxel (svo::format::skip_code):
        // `(1 << code) >> 1` voxels in fixed point (bits past 32 dropped, as on the CPU), added
        // to the far faces with saturation.
        let mask = 0xffffffffu >> (level + 1u);
        var code = 0u;
        if (cell >> TYPE_SHIFT) == TYPE_EMPTY {
            code = (cell >> (SKIP_BITS * s.mirror)) & ((1u << SKIP_BITS) - 1u);
        }
        let stretch = ((1u << code) >> 1u) << (32u - depth);
        let near_hi = pos | vec3<u32>(mask);
        let hi = select(near_hi + vec3<u32>(stretch), vec3<u32>(0xffffffffu), near_hi + vec3<u32>(stretch) < near_hi);
        let tt = (vec3<f32>(hi - origin) + 1.0) * inv;
        var a = 2;
        var t_next = tt.z;
        if tt.x <= tt.y && tt.x <= tt.z {
            a = 0;
            t_next = tt.x;
        } else if tt.y <= tt.z {
            a = 1;
            t_next = tt.y;
        }
        if t_next > t_max {
            out.kind = BEYOND;
            out.steps = steps;
            return out;
        }
        if hi[a] == 0xffffffffu {
            out.kind = LEFT_CUBE;
            out.t = s.t_start + t_next;
            out.axis = a;
            out.steps = steps;
            return out;
        }
        var next = pos;
        for (var k = 0; k < 3; k++) {
            if k == a {
                next[k] = hi[a] + 1u;
            } else {
                let disp = u32(min(t_next * dfx[k], MAX_FX));
                var p = origin[k] + disp;
                if p < origin[k] {
                    p = 0xffffffffu;  // saturate
                }
                next[k] = clamp(p, pos[k], hi[k]);
            }
        }
        // pop: the deepest grid holding both positions
        let diff = (pos.x ^ next.x) | (pos.y ^ next.y) | (pos.z ^ next.z);
        level = min(level, countLeadingZeros(diff));
        pos = next;
        t = t_next;
        axis = a;
    }
    return out;  // not reached: every pass of the loop leaves the cell or returns
}

// Voxel coordinates of a fixed-point position.
fn voxel_coord(pos: vec3<u32>, mirror: u32, depth: u32) -> vec3<u32> {
    var c: vec3<u32>;
    for (var a = 0; a < 3; a++) {
        var p = pos[a];
        if ((mirror >> u32(a)) & 1u) == 1u {
            p = ~p;
        }
        c[a] = p >> (32u - depth);
    }
    return c;
}

// Unit normal on `axis` along (sign 1) or against (-1) the ray's travel.
fn axis_normal(axis: i32, mirror: u32, sign: f32) -> vec3<f32> {
    var n = vec3<f32>(0.0);
    if axis >= 0 {
        n[axis] = select(sign, -sign, ((mirror >> u32(axis)) & 1u) == 1u);
    }
    return n;
}

struct Hit {
    hit: bool,
    t: f32,
    cell: u32,
    coord: vec3<u32>,
    normal: vec3<f32>,
    steps: u32,
}

// The first voxel along the ray (PackedOctree::trace).
fn trace(o: vec3<f32>, d: vec3<f32>, t_min: f32, t_max: f32, depth: u32) -> Hit {
    var h: Hit;
    h.hit = false;
    h.steps = 0u;
    let s = setup(o, d, t_min, t_max, depth);
    if !s.ok {
        return h;
    }
    let r = march(s, depth, STOP_AT_VOXEL, 0u);
    h.steps = r.steps;
    if r.kind == STOPPED {
        h.hit = true;
        h.t = r.t / s.t_scale;
        h.cell = r.cell;
        h.coord = voxel_coord(r.pos, s.mirror, depth);
        h.normal = axis_normal(r.axis, s.mirror, -1.0);
    }
    return h;
}

// Any voxel along the ray (PackedOctree::occluded).
fn occluded(o: vec3<f32>, d: vec3<f32>, t_max: f32, depth: u32) -> bool {
    let s = setup(o, d, 0.0, t_max, depth);
    if !s.ok {
        return false;
    }
    return march(s, depth, STOP_AT_VOXEL, 0u).kind == STOPPED;
}

// The hit point with the entered face's coordinate exact (Hit::point).
fn hit_point(o: vec3<f32>, d: vec3<f32>, h: Hit) -> vec3<f32> {
    var p = o + d * h.t;
    for (var a = 0; a < 3; a++) {
        let lo = f32(h.coord[a]);
        if h.normal[a] > 0.5 {
            p[a] = lo + 1.0;
        } else if h.normal[a] < -0.5 {
            p[a] = lo;
        } else {
            p[a] = clamp(p[a], lo, lo + 1.0);
        }
    }
    return p;
}
