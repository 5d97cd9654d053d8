//! The AVX-512 kernel: sixteen lanes in 512-bit registers. AVX-512 has what the walk needs as
//! single instructions (unsigned conversions, leading-zero counts, masked gathers and
//! scatters, mask registers for every selection), so this step is the AVX2 one with each
//! emulation replaced by the instruction it emulates.

use super::lanes::{Chain, Found, Lanes, NO_AXIS, Queue, STACK_ROWS, Starts};
use crate::format::{MAX_DEPTH, PAYLOAD_MASK, SKIP_BITS, TYPE_FAR, TYPE_SHIFT};
use crate::packed::PackedOctree;
use crate::ray::{Ray, Span};
use std::arch::x86_64::*;

const LANES: usize = 16;
/// Packets stepped in turn: two (on the AVX-512 machine it was tuned on, one or three were
/// slower).
const PACKETS: usize = 2;
/// Refills of up to this many lanes go lane by lane.
const LANE_BY_LANE: usize = 2;
type U = [u32; LANES];
type F = [f32; LANES];

/// The AVX-512 kernel.
pub(super) struct Kernel;

impl super::lanes::Kernel<LANES, PACKETS> for Kernel {
    #[inline]
    unsafe fn step(cells: &[u32], leaf: u32, s: &mut [Lanes<LANES>; PACKETS]) -> [(u32, u32); PACKETS] {
        // SAFETY: the caller guarantees the features.
        unsafe { step(cells, leaf, s) }
    }

    #[inline]
    unsafe fn put(field: &mut U, lane: usize, v: u32) {
        // SAFETY: the caller guarantees AVX-512 F.
        unsafe { put(field, lane, v) }
    }

    #[inline]
    unsafe fn setup(rays: &[Ray], span: Span, depth: u32, out: &mut Starts, at: usize) -> u32 {
        // SAFETY: the caller guarantees AVX-512 F.
        unsafe { setup16(rays, span, depth, out, at) }
    }

    #[inline]
    unsafe fn retire(s: &Lanes<LANES>, hit: u32, found: &mut Found) {
        // SAFETY: the caller guarantees AVX-512 F and room in `found`.
        unsafe { retire(s, hit as __mmask16, found) }
    }

    #[inline]
    unsafe fn refill(s: &mut Lanes<LANES>, done: u32, queue: &mut Queue, starts: &Starts, chain: &Chain) -> u32 {
        // SAFETY: the caller guarantees AVX-512 F.
        unsafe { refill(s, done as __mmask16, queue, starts, chain) }
    }
}

/// Appends the lanes of `hit` to `found`, each field compressed into place by one instruction.
///
/// # Safety
/// `found` has room for `hit.count_ones()` more hits.
#[target_feature(enable = "avx512f")]
unsafe fn retire(s: &Lanes<LANES>, hit: __mmask16, found: &mut Found) {
    if hit == 0 {
        return;
    }
    let at = found.len;
    let n = hit.count_ones() as usize;
    let put = |field: &mut Vec<u32>, v: __m512i| {
        let room = &mut field[at..at + n];
        // SAFETY: writes exactly `n` values, into `room`.
        unsafe { _mm512_mask_compressstoreu_epi32(room.as_mut_ptr().cast(), hit, v) }
    };
    put(&mut found.ray, ld(&s.ray));
    put(&mut found.cell, ld(&s.cell));
    for a in 0..3 {
        put(&mut found.pos[a], ld(&s.pos[a]));
    }
    put(&mut found.axis, ld(&s.axis));
    put(&mut found.steps, ld(&s.steps));
    let t = &mut found.t[at..at + n];
    // SAFETY: as above.
    unsafe { _mm512_mask_compressstoreu_ps(t.as_mut_ptr().cast(), hit, ldf(&s.t)) };
    found.len += n;
}

/// Gives the lanes of `done` the queue's next rays: their indices expanded into those lanes by
/// one load, each field then gathered for just those lanes. Lanes left over go idle; returns
/// how many.
#[target_feature(enable = "avx512f")]
fn refill(s: &mut Lanes<LANES>, done: __mmask16, queue: &mut Queue, starts: &Starts, chain: &Chain) -> u32 {
    // When the next rays are consecutive, each field's values are consecutive too, and one
    // expanding load per field puts them into the lanes.
    let (fill, next, consecutive) = super::lanes::refill_plan(u32::from(done), &queue.rays, queue.next);
    let (fill, n) = (fill as __mmask16, next.len());
    if !consecutive && n <= LANE_BY_LANE {
        // A lane or two: cheaper one by one than with a gather per field (measured: going lane
        // by lane up to 5 lanes, or always, was slower).
        // SAFETY: the caller guarantees AVX-512 F.
        return unsafe {
            super::lanes::refill_lane_by_lane::<Kernel, LANES, PACKETS>(s, u32::from(done), queue, starts, chain)
        };
    }
    // SAFETY: reads exactly `n` indices, from `next`.
    let index = unsafe { _mm512_maskz_expandloadu_epi32(fill, next.as_ptr().cast()) };
    let first = next.first().map_or(0, |&r| r as usize);
    queue.next += n;
    // Every index is a ray of the batch, inside every field of `starts`.
    let gather = |old: &U, field: &Vec<u32>| {
        if consecutive {
            let run = &field[first..first + n];
            // SAFETY: reads exactly `n` values, from `run`.
            unsafe { _mm512_mask_expandloadu_epi32(ld(old), fill, run.as_ptr().cast()) }
        } else {
            // SAFETY: the lanes of `fill` hold ray indices below `field.len()`.
            unsafe { _mm512_mask_i32gather_epi32::<4>(ld(old), fill, index, field.as_ptr().cast()) }
        }
    };
    let gather_f = |old: &F, field: &Vec<f32>| {
        if consecutive {
            let run = &field[first..first + n];
            // SAFETY: as above.
            unsafe { _mm512_mask_expandloadu_ps(ldf(old), fill, run.as_ptr()) }
        } else {
            // SAFETY: as above.
            unsafe { _mm512_mask_i32gather_ps::<4>(ldf(old), fill, index, field.as_ptr()) }
        }
    };
    for a in 0..3 {
        let fx = gather(&s.pos[a], &starts.fx[a]);
        st(&mut s.pos[a], fx);
        let origin = _mm512_mask_mov_epi32(ld(&s.origin[a]), fill, fx);
        st(&mut s.origin[a], origin);
        let dfx = gather_f(&s.dfx[a], &starts.dfx[a]);
        stf(&mut s.dfx[a], dfx);
        let inv = gather_f(&s.inv[a], &starts.inv[a]);
        stf(&mut s.inv[a], inv);
    }
    let mirror = gather(&s.mirror, &starts.mirror);
    st(&mut s.mirror, mirror);
    let t_max = gather_f(&s.t_max, &starts.t_max);
    stf(&mut s.t_max, t_max);
    let axis = gather(&s.axis, &starts.axis);
    st(&mut s.axis, axis);
    let zero = _mm512_setzero_si512();
    let ray = _mm512_mask_mov_epi32(ld(&s.ray), fill, index);
    st(&mut s.ray, ray);
    // The start level, its grid, and the chain's grids above it.
    let level = gather(&s.level, &starts.level);
    st(&mut s.level, level);
    // SAFETY: start levels are at most `chain.level < STACK_ROWS`.
    let grid = unsafe { _mm512_mask_i32gather_epi32::<4>(ld(&s.grid), fill, level, chain.grid.as_ptr().cast()) };
    st(&mut s.grid, grid);
    for row in 1..=chain.level as usize {
        let below = fill & _mm512_cmpge_epu32_mask(level, splat(row as u32));
        let v = _mm512_mask_mov_epi32(ld(&s.stack[row]), below, splat(chain.grid[row]));
        st(&mut s.stack[row], v);
    }
    for field in [&mut s.steps, super::lanes::bits_of(&mut s.t)] {
        let v = _mm512_mask_mov_epi32(ld(field), fill, zero);
        st(field, v);
    }
    let busy = _mm512_mask_mov_epi32(_mm512_mask_mov_epi32(ld(&s.busy), done, zero), fill, splat(u32::MAX));
    st(&mut s.busy, busy);
    (done & !fill).count_ones()
}

/// `avx2::setup8` for sixteen rays: the scalar setup's float operations in the same order, with
/// AVX-512's mask registers and native f64-to-u32 conversion. Writes `out` at `at..at + 16` and
/// returns the mask of rays that reach the cube within the span.
#[target_feature(enable = "avx512f")]
fn setup16(rays: &[Ray], span: Span, depth: u32, out: &mut Starts, at: usize) -> u32 {
    let inf = _mm512_set1_ps(f32::INFINITY);
    let abs = |v: __m512| _mm512_castsi512_ps(_mm512_and_si512(_mm512_castps_si512(v), splat(0x7FFF_FFFF)));
    let (o, d) = if rays.len() == LANES {
        const STRIDE: usize = size_of::<Ray>() / 4;
        const _: () = assert!(size_of::<Ray>().is_multiple_of(4) && size_of::<glam::Vec3>() == 12);
        let index = _mm512_mullo_epi32(lane_index(), splat(STRIDE as u32));
        let base = rays.as_ptr().cast::<f32>();
        // SAFETY: `index` picks component `a` of each of the sixteen rays, inside `rays`.
        let component = |offset: usize, a: usize| unsafe { _mm512_i32gather_ps::<4>(index, base.add(offset / 4 + a)) };
        let (oo, od) = (std::mem::offset_of!(Ray, origin), std::mem::offset_of!(Ray, dir));
        ([component(oo, 0), component(oo, 1), component(oo, 2)], [component(od, 0), component(od, 1), component(od, 2)])
    } else {
        let (o, d) = super::lanes::components::<LANES>(rays);
        ([ldf(&o[0]), ldf(&o[1]), ldf(&o[2])], [ldf(&d[0]), ldf(&d[1]), ldf(&d[2])])
    };
    let m = _mm512_max_ps(_mm512_max_ps(abs(d[0]), abs(d[1])), abs(d[2]));
    let dn = [_mm512_div_ps(d[0], m), _mm512_div_ps(d[1], m), _mm512_div_ps(d[2], m)];
    let zero = _mm512_setzero_ps();
    let mut usual: __mmask16 = 0xFFFF;
    for a in 0..3 {
        usual &= _mm512_cmp_ps_mask::<_CMP_LT_OQ>(abs(o[a]), inf)
            & _mm512_cmp_ps_mask::<_CMP_LT_OQ>(abs(d[a]), inf)
            // Zero after the division too (an underflow): the scalar code's parallel-axis case.
            & _mm512_cmp_ps_mask::<_CMP_NEQ_OQ>(dn[a], zero);
    }
    let t_lo = _mm512_mul_ps(_mm512_set1_ps(span.t_min), m);
    let t_hi = _mm512_mul_ps(_mm512_set1_ps(span.t_max), m);
    let n = _mm512_set1_ps((1u64 << depth) as f32);
    let (mut near, mut far, mut near_axis) = (_mm512_set1_ps(f32::NEG_INFINITY), inf, splat(NO_AXIS));
    let mut negative: [__mmask16; 3] = [0; 3];
    for a in 0..3 {
        let inv = _mm512_div_ps(_mm512_set1_ps(1.0), dn[a]);
        let t0 = _mm512_mul_ps(_mm512_sub_ps(zero, o[a]), inv);
        let t1 = _mm512_mul_ps(_mm512_sub_ps(n, o[a]), inv);
        let up = _mm512_cmp_ps_mask::<_CMP_GT_OQ>(dn[a], zero);
        negative[a] = _mm512_cmp_ps_mask::<_CMP_LT_OQ>(dn[a], zero);
        let tn = _mm512_mask_blend_ps(up, t1, t0);
        let tf = _mm512_mask_blend_ps(up, t0, t1);
        // `tn > near` and `tf < far` as the scalar code compares them, NaN included.
        let nearer = _mm512_cmp_ps_mask::<_CMP_GT_OQ>(tn, near);
        near = _mm512_mask_mov_ps(near, nearer, tn);
        near_axis = _mm512_mask_mov_epi32(near_axis, nearer, splat(a as u32));
        far = _mm512_mask_mov_ps(far, _mm512_cmp_ps_mask::<_CMP_LT_OQ>(tf, far), tf);
    }
    let entry = _mm512_mask_mov_epi32(splat(NO_AXIS), _mm512_cmp_ps_mask::<_CMP_GE_OQ>(near, t_lo), near_axis);
    let t_start = _mm512_mask_blend_ps(_mm512_cmp_ps_mask::<_CMP_GT_OQ>(near, t_lo), t_lo, near);
    let misses = _mm512_cmp_ps_mask::<_CMP_GE_OQ>(t_start, far) | _mm512_cmp_ps_mask::<_CMP_GT_OQ>(t_start, t_hi);

    // The start point in f64, eight lanes at a time, mirrored in fixed point.
    let scale = _mm512_set1_pd(f64::from(1u32 << (31 - depth)) * 2.0);
    let full = _mm512_set1_pd((1u64 << 32) as f64);
    let low_half = |v: __m512| _mm512_castps512_ps256(v);
    let high_half = |v: __m512| _mm256_castpd_ps(_mm512_extractf64x4_pd::<1>(_mm512_castps_pd(v)));
    let mut fx = [_mm512_setzero_si512(); 3];
    for a in 0..3 {
        let half = |h: __m256, hd: __m256, ht: __m256, neg: __mmask8| {
            let w = _mm512_add_pd(_mm512_cvtps_pd(h), _mm512_mul_pd(_mm512_cvtps_pd(hd), _mm512_cvtps_pd(ht)));
            let w = _mm512_min_pd(_mm512_max_pd(_mm512_mul_pd(w, scale), _mm512_setzero_pd()), full);
            let down = _mm512_roundscale_pd::<{ _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC }>(w);
            let up = _mm512_roundscale_pd::<{ _MM_FROUND_TO_POS_INF | _MM_FROUND_NO_EXC }>(w);
            let v = _mm512_mask_blend_pd(neg, down, _mm512_sub_pd(full, up));
            _mm512_cvttpd_epu32(_mm512_min_pd(v, _mm512_set1_pd(u32::MAX as f64)))
        };
        let lo = half(low_half(o[a]), low_half(dn[a]), low_half(t_start), negative[a] as __mmask8);
        let hi = half(high_half(o[a]), high_half(dn[a]), high_half(t_start), (negative[a] >> 8) as __mmask8);
        let v = _mm512_inserti64x4::<1>(_mm512_castsi256_si512(lo), hi);
        // The entry face's coordinate is exactly the cube's boundary.
        fx[a] = _mm512_mask_mov_epi32(v, _mm512_cmpeq_epi32_mask(entry, splat(a as u32)), _mm512_setzero_si512());
    }
    let bit = |k: __mmask16, b: u32| _mm512_maskz_mov_epi32(k, splat(b));
    let mirror = _mm512_or_si512(bit(negative[0], 1), _mm512_or_si512(bit(negative[1], 2), bit(negative[2], 4)));
    let scale_fx = _mm512_set1_ps((1u64 << (32 - depth)) as f32);
    let dfx =
        [_mm512_mul_ps(abs(dn[0]), scale_fx), _mm512_mul_ps(abs(dn[1]), scale_fx), _mm512_mul_ps(abs(dn[2]), scale_fx)];
    let one_f = _mm512_set1_ps(1.0);
    let inv = [_mm512_div_ps(one_f, dfx[0]), _mm512_div_ps(one_f, dfx[1]), _mm512_div_ps(one_f, dfx[2])];

    let put = |field: &mut Vec<u32>, v: __m512i| st((&mut field[at..at + LANES]).try_into().expect("sixteen lanes"), v);
    let put_f =
        |field: &mut Vec<f32>, v: __m512| stf((&mut field[at..at + LANES]).try_into().expect("sixteen lanes"), v);
    for a in 0..3 {
        put(&mut out.fx[a], fx[a]);
        put_f(&mut out.dfx[a], dfx[a]);
        put_f(&mut out.inv[a], inv[a]);
    }
    put(&mut out.mirror, mirror);
    put(&mut out.axis, entry);
    put_f(&mut out.t_start, t_start);
    put_f(&mut out.t_scale, m);
    put_f(&mut out.t_max, _mm512_sub_ps(t_hi, t_start));
    let (usual, reached) = (u32::from(usual), u32::from(!misses));
    super::lanes::set_up_the_rest(rays, span, depth, out, at, usual, reached)
}

/// The batch walk with this kernel, its hits left in `scratch` (`lanes::hit_of`).
#[target_feature(enable = "avx512f,avx512cd")]
pub(super) fn walk_all(oct: &PackedOctree, rays: &[Ray], span: Span, scratch: &mut super::lanes::Scratch) {
    // SAFETY: compiled for (and only called on CPUs with) the kernel's features; the caller
    // checked the buffer's size.
    unsafe { super::lanes::walk::<Kernel, LANES, PACKETS>(oct, rays, span, scratch) }
}

/// `v`, hidden from the optimiser, so that a store of it stays a whole-vector store. (LLVM would
/// turn a store of `select(mask, new, load(p))` to `p` into a masked store, and the next
/// step's load of `p` cannot take its data from a masked store: it waits until the store is
/// done.)
#[inline]
#[target_feature(enable = "avx512f")]
fn opaque(mut v: __m512i) -> __m512i {
    // SAFETY: an empty template: nothing runs.
    unsafe { std::arch::asm!("/* {0} */", inout(zmm_reg) v, options(pure, nomem, nostack, preserves_flags)) };
    v
}

/// [`opaque`] for float lanes.
#[inline]
#[target_feature(enable = "avx512f")]
fn opaque_f(mut v: __m512) -> __m512 {
    // SAFETY: as above.
    unsafe { std::arch::asm!("/* {0} */", inout(zmm_reg) v, options(pure, nomem, nostack, preserves_flags)) };
    v
}

#[inline]
#[target_feature(enable = "avx512f")]
fn ld(a: &U) -> __m512i {
    // SAFETY: `a` is 64 readable bytes.
    unsafe { _mm512_loadu_epi32(a.as_ptr().cast()) }
}

#[inline]
#[target_feature(enable = "avx512f")]
fn st(a: &mut U, v: __m512i) {
    let v = opaque(v);
    // SAFETY: `a` is 64 writable bytes.
    unsafe { _mm512_storeu_epi32(a.as_mut_ptr().cast(), v) }
}

#[inline]
#[target_feature(enable = "avx512f")]
fn ldf(a: &F) -> __m512 {
    // SAFETY: `a` is 64 readable bytes.
    unsafe { _mm512_loadu_ps(a.as_ptr()) }
}

#[inline]
#[target_feature(enable = "avx512f")]
fn stf(a: &mut F, v: __m512) {
    let v = opaque_f(v);
    // SAFETY: `a` is 64 writable bytes.
    unsafe { _mm512_storeu_ps(a.as_mut_ptr(), v) }
}

#[inline]
#[target_feature(enable = "avx512f")]
fn splat(v: u32) -> __m512i {
    _mm512_set1_epi32(v as i32)
}

#[inline]
#[target_feature(enable = "avx512f")]
fn put(field: &mut U, lane: usize, v: u32) {
    st(field, _mm512_mask_mov_epi32(ld(field), 1 << lane, splat(v)));
}

#[inline]
#[target_feature(enable = "avx512f")]
fn lane_index() -> __m512i {
    _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15)
}

/// One step of every busy lane of every packet (see [`super::lanes::Kernel::step`]): first
/// every lane descends to the leaf cell holding its position (a short loop of gathers that runs
/// only while some lane still stands on a branch), then every lane on an empty leaf advances.
/// The packets' operations are interleaved, statement by statement, so that the core overlaps
/// one packet's latencies (gathers, conversions) with the other's work.
#[target_feature(enable = "avx512f,avx512cd")]
fn step(cells: &[u32], leaf: u32, s: &mut [Lanes<LANES>; PACKETS]) -> [(u32, u32); PACKETS] {
    use std::array::from_fn;
    let one = splat(1);
    let busy: [__mmask16; PACKETS] = from_fn(|k| _mm512_test_epi32_mask(ld(&s[k].busy), ld(&s[k].busy)));
    let mut level: [__m512i; PACKETS] = from_fn(|k| ld(&s[k].level));
    let mut grid: [__m512i; PACKETS] = from_fn(|k| ld(&s[k].grid));
    let pos: [[__m512i; 3]; PACKETS] = from_fn(|k| from_fn(|a| ld(&s[k].pos[a])));
    let origin: [[__m512i; 3]; PACKETS] = from_fn(|k| from_fn(|a| ld(&s[k].origin[a])));
    let mirror: [__m512i; PACKETS] = from_fn(|k| ld(&s[k].mirror));
    // Fixed-point units per voxel are `1 << fx_shift`.
    const SKIP_CODE_MASK: u32 = (1 << SKIP_BITS) - 1;
    const _: () = assert!(SKIP_BITS == 3, "the code's place is computed as mirror * 3");
    let fx_shift = 31 - leaf;
    let stack: [*mut i32; PACKETS] = from_fn(|k| s[k].stack.as_mut_ptr().cast::<i32>());
    let slot =
        |row: __m512i| _mm512_add_epi32(_mm512_slli_epi32::<4>(_mm512_min_epu32(row, splat(MAX_DEPTH))), lane_index());
    const _: () = assert!(STACK_ROWS == MAX_DEPTH as usize + 1);
    // Indices clamped into the buffer (under 2^31 cells, checked by `trace_batch`), so that
    // idle lanes and damaged buffers cannot read outside it.
    let last = splat((cells.len() - 1) as u32);
    let cell_index = |grid: __m512i, octant: __m512i| {
        let index =
            _mm512_add_epi32(_mm512_add_epi32(_mm512_slli_epi32::<3>(grid), grid), _mm512_add_epi32(octant, one));
        _mm512_min_epu32(index, last)
    };

    // Descend to the leaf holding each lane's position.
    let mut cell = [_mm512_setzero_si512(); PACKETS];
    let mut descending: [__mmask16; PACKETS] = busy;
    while descending.iter().any(|&d| d != 0) {
        let octant: [__m512i; PACKETS] = from_fn(|k| {
            let b = _mm512_sub_epi32(splat(31), level[k]);
            let bit = |p: __m512i| _mm512_and_si512(_mm512_srlv_epi32(p, b), one);
            let o = _mm512_or_si512(
                bit(pos[k][0]),
                _mm512_or_si512(_mm512_slli_epi32::<1>(bit(pos[k][1])), _mm512_slli_epi32::<2>(bit(pos[k][2]))),
            );
            _mm512_xor_si512(o, mirror[k])
        });
        for k in 0..PACKETS {
            // Only lanes still descending load: the others keep the leaf they found.
            // SAFETY: every index is at most `cells.len() - 1`.
            cell[k] = unsafe {
                _mm512_mask_i32gather_epi32::<4>(
                    cell[k],
                    descending[k],
                    cell_index(grid[k], octant[k]),
                    cells.as_ptr().cast(),
                )
            };
        }
        for k in 0..PACKETS {
            let ty = _mm512_srli_epi32::<{ TYPE_SHIFT }>(cell[k]);
            // Never below the leaf level (a branch there, in cells taken on trust, reads as empty).
            let above_leaf = _mm512_cmplt_epu32_mask(level[k], splat(leaf)) & descending[k];
            let is_far = _mm512_cmpeq_epi32_mask(ty, splat(TYPE_FAR)) & above_leaf;
            let descends = (_mm512_cmpeq_epi32_mask(ty, one) & above_leaf) | is_far;
            descending[k] = descends;
            if descends == 0 {
                continue;
            }
            let mut child = _mm512_add_epi32(grid[k], _mm512_and_si512(cell[k], splat(PAYLOAD_MASK)));
            if is_far != 0 {
                let index = cell_index(child, octant[k]);
                // SAFETY: as above.
                child = unsafe { _mm512_mask_i32gather_epi32::<4>(child, is_far, index, cells.as_ptr().cast()) };
            }
            level[k] = _mm512_mask_add_epi32(level[k], descends, level[k], one);
            grid[k] = _mm512_mask_mov_epi32(grid[k], descends, child);
            // SAFETY: `slot` is `row * 16 + lane` with `row <= MAX_DEPTH`, inside `stack`.
            unsafe { _mm512_mask_i32scatter_epi32::<4>(stack[k], descends, slot(level[k]), child) };
        }
    }

    // Advance: leave the cell of side 2^(31 - level) through its exit face. (A loop, not
    // `from_fn`: LLVM kept that closure out of line, called once per packet, as it did in the
    // AVX2 kernel.)
    let mut out = [(0, 0); PACKETS];
    for (k, out) in out.iter_mut().enumerate() {
        let s = &mut s[k];
        let (pos, origin, level, grid, busy) = (pos[k], origin[k], level[k], grid[k], busy[k]);
        let is_voxel = _mm512_cmpgt_epu32_mask(_mm512_srli_epi32::<{ TYPE_SHIFT }>(cell[k]), splat(TYPE_FAR));
        let mask = _mm512_srlv_epi32(splat(u32::MAX), _mm512_add_epi32(level, one));
        // An empty cell's skip code stretches it into a box with no voxel (`format::skip_code`):
        // `(1 << code) >> 1` voxels, shifted into fixed point (bits past 32 dropped, as the
        // scalar walk drops them), added to the far faces with saturation.
        let is_empty = _mm512_cmpeq_epi32_mask(_mm512_srli_epi32::<{ TYPE_SHIFT }>(cell[k]), _mm512_setzero_si512());
        // The code's place: `mirror * SKIP_BITS`, as a shift and an add (SKIP_BITS is 3).
        let code_at = _mm512_add_epi32(_mm512_slli_epi32::<1>(mirror[k]), mirror[k]);
        let code = _mm512_maskz_and_epi32(is_empty, _mm512_srlv_epi32(cell[k], code_at), splat(SKIP_CODE_MASK));
        let stretch = _mm512_sllv_epi32(_mm512_srli_epi32::<1>(_mm512_sllv_epi32(one, code)), splat(fx_shift));
        let far_face = |p: __m512i| {
            let sum = _mm512_add_epi32(_mm512_or_si512(p, mask), stretch);
            _mm512_mask_mov_epi32(sum, _mm512_cmplt_epu32_mask(sum, stretch), splat(u32::MAX))
        };
        let hi = [far_face(pos[0]), far_face(pos[1]), far_face(pos[2])];
        let inv = [ldf(&s.inv[0]), ldf(&s.inv[1]), ldf(&s.inv[2])];
        let exit_t = |a: usize| {
            let d = _mm512_cvtepu32_ps(_mm512_sub_epi32(hi[a], origin[a]));
            _mm512_mul_ps(_mm512_add_ps(d, _mm512_set1_ps(1.0)), inv[a])
        };
        let tt = [exit_t(0), exit_t(1), exit_t(2)];
        let le = |a: __m512, b: __m512| _mm512_cmp_ps_mask::<_CMP_LE_OQ>(a, b);
        let x_first = le(tt[0], tt[1]) & le(tt[0], tt[2]);
        let y_first = !x_first & le(tt[1], tt[2]);
        let z_first = !(x_first | y_first);
        let first = [x_first, y_first, z_first];
        let t_next = _mm512_mask_blend_ps(x_first, _mm512_mask_blend_ps(y_first, tt[2], tt[1]), tt[0]);
        let hi_axis = _mm512_mask_blend_epi32(x_first, _mm512_mask_blend_epi32(y_first, hi[2], hi[1]), hi[0]);
        let axis =
            _mm512_mask_blend_epi32(x_first, _mm512_mask_blend_epi32(y_first, splat(2), one), _mm512_setzero_si512());
        let ends =
            _mm512_cmp_ps_mask::<_CMP_GT_OQ>(t_next, ldf(&s.t_max)) | _mm512_cmpeq_epi32_mask(hi_axis, splat(u32::MAX));
        let dfx = [ldf(&s.dfx[0]), ldf(&s.dfx[1]), ldf(&s.dfx[2])];
        let mut next = [_mm512_setzero_si512(); 3];
        let mut diff = _mm512_setzero_si512();
        for a in 0..3 {
            // `x as u32` saturates like the scalar cast: out of range gives all ones, and the
            // operand (a non-negative time times a non-negative speed) is never NaN or negative.
            let moved = _mm512_cvttps_epu32(_mm512_mul_ps(t_next, dfx[a]));
            let sum = _mm512_add_epi32(origin[a], moved);
            let along = _mm512_mask_mov_epi32(sum, _mm512_cmplt_epu32_mask(sum, origin[a]), splat(u32::MAX));
            let along = _mm512_min_epu32(_mm512_max_epu32(along, pos[a]), hi[a]);
            next[a] = _mm512_mask_blend_epi32(first[a], along, _mm512_add_epi32(hi[a], one));
            diff = _mm512_or_si512(diff, _mm512_xor_si512(pos[a], next[a]));
        }
        // Pop: the deepest grid holding both positions is at level = leading zeros of the difference.
        let popped = _mm512_min_epu32(level, _mm512_lzcnt_epi32(diff));

        let stops = busy & is_voxel;
        let empty = busy & !is_voxel;
        let leaves = empty & ends;
        let advances = empty & !ends;
        // The grid of the lanes that pop above their own level (the others stay in theirs).
        let pops = advances & _mm512_cmplt_epu32_mask(popped, level);
        // SAFETY: as above.
        let popped_grid = unsafe { _mm512_mask_i32gather_epi32::<4>(grid, pops, slot(popped), stack[k].cast_const()) };

        let steps = ld(&s.steps);
        st(&mut s.steps, _mm512_mask_add_epi32(steps, busy, steps, one));
        st(&mut s.grid, _mm512_mask_mov_epi32(grid, advances, popped_grid));
        st(&mut s.level, _mm512_mask_mov_epi32(level, advances, popped));
        for a in 0..3 {
            st(&mut s.pos[a], _mm512_mask_mov_epi32(pos[a], advances, next[a]));
        }
        let t = _mm512_mask_mov_ps(ldf(&s.t), advances, t_next);
        stf(&mut s.t, t);
        let axis = _mm512_mask_mov_epi32(ld(&s.axis), advances, axis);
        st(&mut s.axis, axis);
        st(&mut s.cell, cell[k]);
        *out = (u32::from(stops | leaves), u32::from(stops));
    }
    out
}
