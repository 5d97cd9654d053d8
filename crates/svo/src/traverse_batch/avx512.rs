//! The AVX-512 kernel: sixteen lanes in 512-bit registers. AVX-512 has what the walk needs as
//! single instructions (unsigned conversions, leading-zero counts, masked gathers and
//! scatters, mask registers for every selection), so this step is the AVX2 one with each
//! emulation replaced by the instruction it emulates.

use super::lanes::{Lanes, STACK_ROWS};
use crate::format::{MAX_DEPTH, PAYLOAD_MASK, TYPE_FAR, TYPE_SHIFT};
use crate::packed::PackedOctree;
use crate::ray::{Hit, Ray, Span};
use std::arch::x86_64::*;

const LANES: usize = 16;
type U = [u32; LANES];
type F = [f32; LANES];

/// The AVX-512 kernel.
pub(super) struct Kernel;

impl super::lanes::Kernel<LANES> for Kernel {
    #[inline]
    unsafe fn step(cells: &[u32], s: &mut Lanes<LANES>) -> (u32, u32, U) {
        // SAFETY: the caller guarantees the features.
        unsafe { step(cells, s) }
    }

    #[inline]
    unsafe fn put(field: &mut U, lane: usize, v: u32) {
        // SAFETY: the caller guarantees AVX-512 F.
        unsafe { put(field, lane, v) }
    }
}

/// The batch walk with this kernel.
#[target_feature(enable = "avx512f,avx512cd")]
pub(super) fn trace_all(oct: &PackedOctree, rays: &[Ray], span: Span, hits: &mut [Option<Hit>]) {
    // SAFETY: compiled for (and only called on CPUs with) the kernel's features; the caller
    // checked the buffer's size.
    unsafe { super::lanes::drive::<Kernel, LANES>(oct, rays, span, hits) }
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

/// One step of every busy lane (see [`super::lanes::Kernel::step`]): first every lane descends
/// to the leaf cell holding its position (a short loop of gathers that runs only as long as
/// some lane still stands on a branch), then every lane on an empty leaf advances.
#[target_feature(enable = "avx512f,avx512cd")]
fn step(cells: &[u32], s: &mut Lanes<LANES>) -> (u32, u32, U) {
    let one = splat(1);
    let busy = _mm512_test_epi32_mask(ld(&s.busy), ld(&s.busy));
    let mut level = ld(&s.level);
    let mut grid = ld(&s.grid);
    let pos = [ld(&s.pos[0]), ld(&s.pos[1]), ld(&s.pos[2])];
    let origin = [ld(&s.origin[0]), ld(&s.origin[1]), ld(&s.origin[2])];
    let mirror = ld(&s.mirror);
    let stack = s.stack.as_mut_ptr().cast::<i32>();
    let slot = |row: __m512i| {
        _mm512_add_epi32(_mm512_slli_epi32::<4>(_mm512_min_epu32(row, splat(MAX_DEPTH))), lane_index())
    };
    const _: () = assert!(STACK_ROWS == MAX_DEPTH as usize + 1);
    // Indices clamped into the buffer (under 2^31 cells, checked by `trace_batch`), so that
    // idle lanes and damaged buffers cannot read outside it.
    let last = splat((cells.len() - 1) as u32);
    let cell_index = |grid: __m512i, octant: __m512i| {
        let index = _mm512_add_epi32(_mm512_add_epi32(_mm512_slli_epi32::<3>(grid), grid), _mm512_add_epi32(octant, one));
        _mm512_min_epu32(index, last)
    };

    // Descend to the leaf holding each lane's position.
    let cell = loop {
        let b = _mm512_sub_epi32(splat(31), level);
        let bit = |p: __m512i| _mm512_and_si512(_mm512_srlv_epi32(p, b), one);
        let octant = _mm512_or_si512(
            bit(pos[0]),
            _mm512_or_si512(_mm512_slli_epi32::<1>(bit(pos[1])), _mm512_slli_epi32::<2>(bit(pos[2]))),
        );
        let octant = _mm512_xor_si512(octant, mirror);
        // SAFETY: every index is at most `cells.len() - 1`.
        let cell = unsafe { _mm512_i32gather_epi32::<4>(cell_index(grid, octant), cells.as_ptr().cast()) };
        let ty = _mm512_srli_epi32::<{ TYPE_SHIFT }>(cell);
        let is_far = _mm512_cmpeq_epi32_mask(ty, splat(TYPE_FAR)) & busy;
        let descends = (_mm512_cmpeq_epi32_mask(ty, one) & busy) | is_far;
        if descends == 0 {
            break cell;
        }
        let mut child = _mm512_add_epi32(grid, _mm512_and_si512(cell, splat(PAYLOAD_MASK)));
        if is_far != 0 {
            let index = cell_index(child, octant);
            // SAFETY: as above.
            child = unsafe { _mm512_mask_i32gather_epi32::<4>(child, is_far, index, cells.as_ptr().cast()) };
        }
        level = _mm512_mask_add_epi32(level, descends, level, one);
        grid = _mm512_mask_mov_epi32(grid, descends, child);
        // SAFETY: `slot` is `row * 16 + lane` with `row <= MAX_DEPTH`, inside `stack`.
        unsafe { _mm512_mask_i32scatter_epi32::<4>(stack, descends, slot(level), child) };
    };
    let is_voxel = _mm512_cmpgt_epu32_mask(_mm512_srli_epi32::<{ TYPE_SHIFT }>(cell), splat(TYPE_FAR));

    // Advance: leave the cell of side 2^(31 - level) through its exit face.
    let next_level = _mm512_add_epi32(level, one);
    let mask = _mm512_srlv_epi32(splat(u32::MAX), next_level);
    let hi = [_mm512_or_si512(pos[0], mask), _mm512_or_si512(pos[1], mask), _mm512_or_si512(pos[2], mask)];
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
    let popped_grid = unsafe { _mm512_mask_i32gather_epi32::<4>(grid, pops, slot(popped), stack.cast_const()) };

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
    let mut cell_out = [0u32; LANES];
    st(&mut cell_out, cell);
    (u32::from(stops | leaves), u32::from(stops), cell_out)
}
