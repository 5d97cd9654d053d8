//! The AVX2 kernel: eight lanes in 256-bit registers, and its eight-ray setup.
//! AVX2 lacks unsigned conversions, leading-zero counts and scatters; the helpers below build
//! them from what it has, exactly where exactness matters.

use super::lanes::{Chain, Found, Lanes, NO_AXIS, Queue, SINK_ROW, Starts};
use crate::format::{MAX_DEPTH, PAYLOAD_MASK, SKIP_BITS, TYPE_FAR, TYPE_SHIFT};
use crate::packed::{PackedOctree, cell_at};
use crate::ray::{Ray, Span};
use std::arch::x86_64::*;

const LANES: usize = 8;
/// Packets stepped in turn: four (Zen 3, minimum of 20 frames, four alternating rounds against
/// two: menger 0.9 5-11% faster, monu1 0.7 2-7%, monu3 0.9 1-6%).
const PACKETS: usize = 4;
type U = [u32; LANES];
type F = [f32; LANES];

/// The AVX2 kernel.
pub(super) struct Kernel;

impl super::lanes::Kernel<LANES, PACKETS> for Kernel {
    #[inline]
    unsafe fn step(cells: &[u32], leaf: u32, s: &mut [Lanes<LANES>; PACKETS]) -> [(u32, u32); PACKETS] {
        // SAFETY: the caller guarantees the features.
        unsafe { step(cells, leaf, s) }
    }

    #[inline]
    unsafe fn setup(rays: &[Ray], span: Span, depth: u32, out: &mut Starts, at: usize) -> u32 {
        // SAFETY: the caller guarantees AVX2.
        unsafe { setup8(rays, span, depth, out, at) }
    }

    #[inline]
    unsafe fn put(field: &mut U, lane: usize, v: u32) {
        // SAFETY: the caller guarantees AVX2.
        unsafe { put(field, lane, v) }
    }

    #[inline]
    unsafe fn refill(s: &mut Lanes<LANES>, done: u32, queue: &mut Queue, starts: &Starts, chain: &Chain) -> u32 {
        // SAFETY: the caller guarantees AVX2.
        unsafe { refill(s, done, queue, starts, chain) }
    }

    #[inline]
    unsafe fn retire(s: &Lanes<LANES>, hit: u32, found: &mut Found) {
        // SAFETY: the caller guarantees AVX2 and room in `found`.
        unsafe { retire(s, hit, found) }
    }
}

/// For each mask of eight lanes, one byte per position: the lane whose value goes there, the
/// mask's lanes first, in order (AVX-512's compressing store, done by a permutation).
const COMPRESS: [u64; 256] = lane_table(true);

/// Appends the lanes of `hit` to `found`: each field's lanes permuted to the front and stored
/// as a whole vector (the lanes past the hits land in the fields' slack, and the next retire
/// writes over them), with no branch on the hits.
///
/// # Safety
/// `found` has room for `hit.count_ones()` more hits.
#[target_feature(enable = "avx2")]
unsafe fn retire(s: &Lanes<LANES>, hit: u32, found: &mut Found) {
    let at = found.len;
    let order = _mm256_cvtepu8_epi32(_mm_cvtsi64_si128(COMPRESS[hit as usize & 0xFF] as i64));
    let put = |field: &mut [u32], v: &U| {
        let room: &mut U = (&mut field[at..at + LANES]).try_into().expect("eight lanes of slack");
        st(room, _mm256_permutevar8x32_epi32(ld(v), order));
    };
    put(&mut found.ray, &s.ray);
    put(&mut found.cell, &s.cell);
    for a in 0..3 {
        put(&mut found.pos[a], &s.pos[a]);
    }
    put(&mut found.axis, &s.axis);
    put(&mut found.steps, &s.steps);
    let (t, s_t): (&mut [u32], &U) = (bytemuck::cast_slice_mut(&mut found.t[..]), bytemuck::cast_ref(&s.t));
    put(t, s_t);
    found.len += hit.count_ones() as usize;
}

/// Refills of up to this many lanes whose rays are not consecutive go lane by lane.
const LANE_BY_LANE: usize = 2;

/// For each mask of eight lanes, one byte per lane: the lane's rank among the mask's lanes
/// (what AVX-512's expanding loads do in one instruction, done here by a permutation).
const EXPAND: [u64; 256] = lane_table(false);

/// [`EXPAND`] (`compress` false: byte `lane` holds the lane's rank) or [`COMPRESS`] (true:
/// byte `rank` holds the lane).
const fn lane_table(compress: bool) -> [u64; 256] {
    let mut table = [0u64; 256];
    let mut mask = 0;
    while mask < 256 {
        let (mut rank, mut lane) = (0u64, 0u64);
        while lane < 8 {
            if mask & (1 << lane) != 0 {
                table[mask] |= if compress { lane << (8 * rank) } else { rank << (8 * lane) };
                rank += 1;
            }
            lane += 1;
        }
        mask += 1;
    }
    table
}

/// Gives the lanes of `done` the queue's next rays, as the AVX-512 kernel does: the lanes'
/// ranks among `done` permute the next `n` values of each field into place (loaded as they
/// lie when the rays are consecutive, gathered otherwise). A lane or two of rays apart go
/// lane by lane. Lanes left over go idle; returns how many.
#[target_feature(enable = "avx2")]
fn refill(s: &mut Lanes<LANES>, done: u32, queue: &mut Queue, starts: &Starts, chain: &Chain) -> u32 {
    let (fill, next, consecutive) = super::lanes::refill_plan(done, &queue.rays, queue.next);
    let n = next.len();
    if !consecutive && n <= LANE_BY_LANE {
        // SAFETY: compiled with AVX2.
        return unsafe { super::lanes::refill_lane_by_lane::<Kernel, LANES, PACKETS>(s, done, queue, starts, chain) };
    }
    queue.next += n;
    let lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    let bits = _mm256_sllv_epi32(splat(1), lane);
    let of_mask = |m: u32| _mm256_cmpeq_epi32(_mm256_and_si256(splat(m), bits), bits);
    let (fillv, donev) = (of_mask(fill), of_mask(done));
    let rank = _mm256_cvtepu8_epi32(_mm_cvtsi64_si128(EXPAND[fill as usize] as i64));
    let first_n = _mm256_cmpgt_epi32(splat(n as u32), lane);
    // The `n` values of `field` from `from` on, in the lanes of `fill`.
    let head = |field: &[u32], from: usize| {
        debug_assert!(from + n <= field.len());
        // SAFETY: loads only the first `n` lanes, `field[from..from + n]`.
        let v = unsafe { _mm256_maskload_epi32(field.as_ptr().add(from).cast(), first_n) };
        _mm256_permutevar8x32_epi32(v, rank)
    };
    let index = head(next, 0);
    let first = next.first().map_or(0, |&r| r as usize);
    // Every index is a ray of the batch, inside every field of `starts`.
    let get = |old: &U, field: &[u32]| {
        let v = if consecutive {
            head(field, first)
        } else {
            // SAFETY: the lanes of `fill` hold ray indices below `field.len()`.
            unsafe { _mm256_mask_i32gather_epi32::<4>(ld(old), field.as_ptr().cast(), index, fillv) }
        };
        select(fillv, v, ld(old))
    };
    let bits_f = |field: &[f32]| {
        // SAFETY: `f32` and `u32` have the same size and alignment.
        unsafe { std::slice::from_raw_parts(field.as_ptr().cast::<u32>(), field.len()) }
    };
    for a in 0..3 {
        let fx = get(&s.pos[a], &starts.fx[a]);
        st(&mut s.pos[a], fx);
        let origin = select(fillv, fx, ld(&s.origin[a]));
        st(&mut s.origin[a], origin);
        let dfx = get(super::lanes::bits_of(&mut s.dfx[a]), bits_f(&starts.dfx[a]));
        st(super::lanes::bits_of(&mut s.dfx[a]), dfx);
        let inv = get(super::lanes::bits_of(&mut s.inv[a]), bits_f(&starts.inv[a]));
        st(super::lanes::bits_of(&mut s.inv[a]), inv);
    }
    let mirror = get(&s.mirror, &starts.mirror);
    st(&mut s.mirror, mirror);
    let t_max = get(super::lanes::bits_of(&mut s.t_max), bits_f(&starts.t_max));
    st(super::lanes::bits_of(&mut s.t_max), t_max);
    let axis = get(&s.axis, &starts.axis);
    st(&mut s.axis, axis);
    let ray = select(fillv, index, ld(&s.ray));
    st(&mut s.ray, ray);
    // The start level, its grid, and the chain's grids above it.
    let level = get(&s.level, &starts.level);
    st(&mut s.level, level);
    // Start levels are at most `chain.level`: each lane's grid is the last row it takes (by
    // selections: a gather from `chain.grid` waited on the loads of `level`).
    let mut grid = select(fillv, splat(chain.grid[0]), ld(&s.grid));
    for row in 1..=chain.level as usize {
        let below = _mm256_and_si256(fillv, _mm256_cmpgt_epi32(level, splat(row as u32 - 1)));
        let v = select(below, splat(chain.grid[row]), ld(&s.stack[row]));
        st(&mut s.stack[row], v);
        grid = select(below, splat(chain.grid[row]), grid);
    }
    st(&mut s.grid, grid);
    let zero = _mm256_setzero_si256();
    for field in [&mut s.steps, super::lanes::bits_of(&mut s.t)] {
        let v = select(fillv, zero, ld(field));
        st(field, v);
    }
    let busy = select(fillv, splat(u32::MAX), _mm256_andnot_si256(donev, ld(&s.busy)));
    st(&mut s.busy, busy);
    (done & !fill).count_ones()
}

/// The batch walk with this kernel, its hits left in `scratch` (`lanes::hit_of`).
#[target_feature(enable = "avx2")]
pub(super) fn walk_all(oct: &PackedOctree, rays: &[Ray], span: Span, scratch: &mut super::lanes::Scratch) {
    // SAFETY: compiled for (and only called on CPUs with) the kernel's features; the caller
    // checked the buffer's size.
    unsafe { super::lanes::walk::<Kernel, LANES, PACKETS>(oct, rays, span, scratch) }
}

#[target_feature(enable = "avx2")]
fn put(field: &mut U, lane: usize, v: u32) {
    let here = _mm256_cmpeq_epi32(_mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7), splat(lane as u32));
    st(field, select(here, splat(v), ld(field)));
}

/// `v`, hidden from the optimiser, so that a store of it stays a whole-vector store. (LLVM would
/// turn a store of `select(mask, new, load(p))` to `p` into a masked store, and the next
/// step's load of `p` cannot take its data from a masked store: it waits until the store is
/// done.)
#[inline]
#[target_feature(enable = "avx2")]
fn opaque(mut v: __m256i) -> __m256i {
    // SAFETY: an empty template: nothing runs.
    unsafe { std::arch::asm!("/* {0} */", inout(ymm_reg) v, options(pure, nomem, nostack, preserves_flags)) };
    v
}

/// [`opaque`] for float lanes.
#[inline]
#[target_feature(enable = "avx2")]
fn opaque_f(mut v: __m256) -> __m256 {
    // SAFETY: as above.
    unsafe { std::arch::asm!("/* {0} */", inout(ymm_reg) v, options(pure, nomem, nostack, preserves_flags)) };
    v
}

#[inline]
#[target_feature(enable = "avx2")]
fn ld(a: &U) -> __m256i {
    // SAFETY: `a` is 32 readable bytes.
    unsafe { _mm256_loadu_si256(a.as_ptr().cast()) }
}

#[inline]
#[target_feature(enable = "avx2")]
fn st(a: &mut U, v: __m256i) {
    let v = opaque(v);
    // SAFETY: `a` is 32 writable bytes.
    unsafe { _mm256_storeu_si256(a.as_mut_ptr().cast(), v) }
}

#[inline]
#[target_feature(enable = "avx2")]
fn ldf(a: &F) -> __m256 {
    // SAFETY: `a` is 32 readable bytes.
    unsafe { _mm256_loadu_ps(a.as_ptr()) }
}

#[inline]
#[target_feature(enable = "avx2")]
fn stf(a: &mut F, v: __m256) {
    let v = opaque_f(v);
    // SAFETY: `a` is 32 writable bytes.
    unsafe { _mm256_storeu_ps(a.as_mut_ptr(), v) }
}

#[inline]
#[target_feature(enable = "avx2")]
fn splat(v: u32) -> __m256i {
    _mm256_set1_epi32(v as i32)
}

/// `a ? b : c` lane by lane, for masks of all ones or zeros.
#[inline]
#[target_feature(enable = "avx2")]
fn select(mask: __m256i, b: __m256i, c: __m256i) -> __m256i {
    _mm256_blendv_epi8(c, b, mask)
}

#[inline]
#[target_feature(enable = "avx2")]
fn select_ps(mask: __m256i, b: __m256, c: __m256) -> __m256 {
    _mm256_blendv_ps(c, b, _mm256_castsi256_ps(mask))
}

/// `v as f32` for unsigned lanes, rounded as the scalar conversion rounds: both halves
/// convert exactly and the one addition rounds once.
#[inline]
#[target_feature(enable = "avx2")]
fn u32_to_f32(v: __m256i) -> __m256 {
    let hi = _mm256_cvtepi32_ps(_mm256_srli_epi32::<16>(v));
    let lo = _mm256_cvtepi32_ps(_mm256_and_si256(v, splat(0xFFFF)));
    _mm256_add_ps(_mm256_mul_ps(hi, _mm256_set1_ps(65536.0)), lo)
}

/// `x as u32` for lanes `x >= 0` (not NaN): truncated, saturating at `u32::MAX`.
#[inline]
#[target_feature(enable = "avx2")]
fn f32_to_u32(x: __m256) -> __m256i {
    let two31 = _mm256_set1_ps(2147483648.0);
    let big = _mm256_castps_si256(_mm256_cmp_ps::<_CMP_GE_OQ>(x, two31));
    let huge = _mm256_castps_si256(_mm256_cmp_ps::<_CMP_GE_OQ>(x, _mm256_set1_ps(4294967296.0)));
    let low = _mm256_sub_ps(x, _mm256_and_ps(_mm256_castsi256_ps(big), two31));
    let v = _mm256_xor_si256(_mm256_cvttps_epi32(low), _mm256_and_si256(big, splat(1 << 31)));
    _mm256_or_si256(v, huge)
}

/// `a.saturating_add(b)` for unsigned lanes.
#[inline]
#[target_feature(enable = "avx2")]
fn saturating_add(a: __m256i, b: __m256i) -> __m256i {
    let sum = _mm256_add_epi32(a, b);
    let fits = _mm256_cmpeq_epi32(_mm256_max_epu32(sum, a), sum);
    select(fits, sum, splat(u32::MAX))
}

/// A lower bound on `leading_zeros` of each lane (exact unless rounding to float carries
/// into the next power of two, which can only make it one smaller): from the float
/// exponent. Popping to a shallower ancestor than needed changes nothing but one more
/// descent.
#[inline]
#[target_feature(enable = "avx2")]
fn leading_zeros_at_most(v: __m256i) -> __m256i {
    let exponent = _mm256_and_si256(_mm256_srli_epi32::<23>(_mm256_castps_si256(_mm256_cvtepi32_ps(v))), splat(0xFF));
    let lz = _mm256_sub_epi32(splat(158), exponent);
    // Lanes with the top bit set read as negative: no leading zeros.
    select(_mm256_cmpgt_epi32(_mm256_setzero_si256(), v), _mm256_setzero_si256(), lz)
}

/// One step of every busy lane of every packet (see [`super::lanes::Kernel::step`]), as the
/// AVX-512 kernel takes it: every lane descends to the leaf holding its position (a loop of
/// masked gathers that runs while some lane still stands on a branch), then every lane on an
/// empty leaf advances; the packets' operations interleaved statement by statement.
#[target_feature(enable = "avx2")]
fn step(cells: &[u32], leaf: u32, s: &mut [Lanes<LANES>; PACKETS]) -> [(u32, u32); PACKETS] {
    use std::array::from_fn;
    let one = splat(1);
    let mask_bits = |m: __m256i| _mm256_movemask_ps(_mm256_castsi256_ps(m)) as u32;
    let busy: [__m256i; PACKETS] = from_fn(|k| ld(&s[k].busy));
    let mut level: [__m256i; PACKETS] = from_fn(|k| ld(&s[k].level));
    let mut grid: [__m256i; PACKETS] = from_fn(|k| ld(&s[k].grid));
    let pos: [[__m256i; 3]; PACKETS] = from_fn(|k| from_fn(|a| ld(&s[k].pos[a])));
    let origin: [[__m256i; 3]; PACKETS] = from_fn(|k| from_fn(|a| ld(&s[k].origin[a])));
    let mirror: [__m256i; PACKETS] = from_fn(|k| ld(&s[k].mirror));
    // Fixed-point units per voxel are `1 << fx_shift`.
    const SKIP_CODE_MASK: u32 = (1 << SKIP_BITS) - 1;
    const _: () = assert!(SKIP_BITS == 3, "the code's place is computed as mirror * 3");
    let fx_shift = 31 - leaf;
    // Indices clamped into the buffer (which `trace_batch` keeps under 2^31 cells), so that
    // idle lanes and damaged buffers cannot read outside it.
    let last = splat((cells.len() - 1) as u32);
    let cell_index = |grid: __m256i, octant: __m256i| {
        let index =
            _mm256_add_epi32(_mm256_add_epi32(_mm256_slli_epi32::<3>(grid), grid), _mm256_add_epi32(octant, one));
        _mm256_min_epu32(index, last)
    };

    // Descend to the leaf holding each lane's position.
    let mut cell = [_mm256_setzero_si256(); PACKETS];
    let mut descending = busy;
    while descending.iter().any(|&d| mask_bits(d) != 0) {
        let octant: [__m256i; PACKETS] = from_fn(|k| {
            let b = _mm256_sub_epi32(splat(31), level[k]);
            let bit = |p: __m256i| _mm256_and_si256(_mm256_srlv_epi32(p, b), one);
            let o = _mm256_or_si256(
                bit(pos[k][0]),
                _mm256_or_si256(_mm256_slli_epi32::<1>(bit(pos[k][1])), _mm256_slli_epi32::<2>(bit(pos[k][2]))),
            );
            _mm256_xor_si256(o, mirror[k])
        });
        for k in 0..PACKETS {
            // Only lanes still descending load: the others keep the leaf they found.
            // SAFETY: every index is at most `cells.len() - 1`.
            cell[k] = unsafe {
                _mm256_mask_i32gather_epi32::<4>(
                    cell[k],
                    cells.as_ptr().cast(),
                    cell_index(grid[k], octant[k]),
                    descending[k],
                )
            };
        }
        for k in 0..PACKETS {
            let ty = _mm256_srli_epi32::<{ TYPE_SHIFT as i32 }>(cell[k]);
            let is_far = _mm256_and_si256(_mm256_cmpeq_epi32(ty, splat(TYPE_FAR)), descending[k]);
            let descends = _mm256_or_si256(_mm256_and_si256(_mm256_cmpeq_epi32(ty, one), descending[k]), is_far);
            // Never below the leaf level (a branch there, in cells taken on trust, reads as empty).
            let descends = _mm256_and_si256(descends, _mm256_cmpgt_epi32(splat(leaf), level[k]));
            let is_far = _mm256_and_si256(is_far, descends);
            descending[k] = descends;
            let lanes = mask_bits(descends);
            if lanes == 0 {
                continue;
            }
            let mut child = _mm256_add_epi32(grid[k], _mm256_and_si256(cell[k], splat(PAYLOAD_MASK)));
            let far_lanes = mask_bits(is_far);
            if far_lanes != 0 {
                let (mut c, mut o) = ([0u32; LANES], [0u32; LANES]);
                st(&mut c, child);
                st(&mut o, octant[k]);
                for i in 0..LANES {
                    if far_lanes >> i & 1 == 1 {
                        c[i] = cell_at(cells, c[i] as usize * 9 + 1 + o[i] as usize);
                    }
                }
                child = ld(&c);
            }
            level[k] = _mm256_sub_epi32(level[k], descends);
            grid[k] = select(descends, child, grid[k]);
            // Push the child onto the lane stacks (no scatter in AVX2: lane by lane). Every lane
            // stores, those that did not descend into the sink row: eight stores and no branch
            // (a loop over the descending lanes mispredicted its exit: 14% of the step).
            let (mut row, mut c) = ([0u32; LANES], [0u32; LANES]);
            st(&mut row, select(descends, _mm256_min_epu32(level[k], splat(MAX_DEPTH)), splat(SINK_ROW as u32)));
            st(&mut c, child);
            for i in 0..LANES {
                s[k].stack[row[i] as usize][i] = c[i];
            }
        }
    }

    // Advance: leave the cell of side 2^(31 - level) through its exit face. (A loop, not
    // `from_fn`: LLVM kept that closure out of line.)
    let mut out = [(0, 0); PACKETS];
    for (k, out) in out.iter_mut().enumerate() {
        let (pos, origin, level, grid, busy) = (pos[k], origin[k], level[k], grid[k], busy[k]);
        let s = &mut s[k];
        let is_voxel = _mm256_cmpgt_epi32(_mm256_srli_epi32::<{ TYPE_SHIFT as i32 }>(cell[k]), splat(TYPE_FAR));
        let mask = _mm256_srlv_epi32(splat(u32::MAX), _mm256_add_epi32(level, one));
        // An empty cell's skip code stretches it into a box with no voxel (`format::skip_code`):
        // `(1 << code) >> 1` voxels, shifted into fixed point (bits past 32 dropped, as the
        // scalar walk drops them), added to the far faces with saturation.
        let is_empty = _mm256_cmpeq_epi32(_mm256_srli_epi32::<{ TYPE_SHIFT as i32 }>(cell[k]), _mm256_setzero_si256());
        // The code's place: `mirror * SKIP_BITS`, as a shift and an add (SKIP_BITS is 3).
        let code_at = _mm256_add_epi32(_mm256_slli_epi32::<1>(mirror[k]), mirror[k]);
        let code =
            _mm256_and_si256(_mm256_and_si256(_mm256_srlv_epi32(cell[k], code_at), splat(SKIP_CODE_MASK)), is_empty);
        let stretch = _mm256_sllv_epi32(_mm256_srli_epi32::<1>(_mm256_sllv_epi32(one, code)), splat(fx_shift));
        let far_face = |p: __m256i| saturating_add(_mm256_or_si256(p, mask), stretch);
        let hi = [far_face(pos[0]), far_face(pos[1]), far_face(pos[2])];
        let inv = [ldf(&s.inv[0]), ldf(&s.inv[1]), ldf(&s.inv[2])];
        let exit_t = |a: usize| {
            let d = u32_to_f32(_mm256_sub_epi32(hi[a], origin[a]));
            _mm256_mul_ps(_mm256_add_ps(d, _mm256_set1_ps(1.0)), inv[a])
        };
        let tt = [exit_t(0), exit_t(1), exit_t(2)];
        let le = |a: __m256, b: __m256| _mm256_castps_si256(_mm256_cmp_ps::<_CMP_LE_OQ>(a, b));
        let x_first = _mm256_and_si256(le(tt[0], tt[1]), le(tt[0], tt[2]));
        let y_first = _mm256_andnot_si256(x_first, le(tt[1], tt[2]));
        let z_first = _mm256_andnot_si256(_mm256_or_si256(x_first, y_first), splat(u32::MAX));
        let first = [x_first, y_first, z_first];
        let t_next = select_ps(x_first, tt[0], select_ps(y_first, tt[1], tt[2]));
        let hi_axis = select(x_first, hi[0], select(y_first, hi[1], hi[2]));
        let axis = select(x_first, splat(0), select(y_first, one, splat(2)));
        let beyond = _mm256_castps_si256(_mm256_cmp_ps::<_CMP_GT_OQ>(t_next, ldf(&s.t_max)));
        let ends = _mm256_or_si256(beyond, _mm256_cmpeq_epi32(hi_axis, splat(u32::MAX)));
        let dfx = [ldf(&s.dfx[0]), ldf(&s.dfx[1]), ldf(&s.dfx[2])];
        let mut next = [_mm256_setzero_si256(); 3];
        let mut diff = _mm256_setzero_si256();
        for a in 0..3 {
            let along = saturating_add(origin[a], f32_to_u32(_mm256_mul_ps(t_next, dfx[a])));
            let along = _mm256_min_epu32(_mm256_max_epu32(along, pos[a]), hi[a]);
            next[a] = select(first[a], _mm256_add_epi32(hi[a], one), along);
            diff = _mm256_or_si256(diff, _mm256_xor_si256(pos[a], next[a]));
        }
        // Pop: the deepest grid holding both positions is at level = leading zeros of the difference.
        let popped = _mm256_min_epi32(level, leading_zeros_at_most(diff));

        let stops = _mm256_and_si256(busy, is_voxel);
        let empty = _mm256_andnot_si256(is_voxel, busy);
        let leaves = _mm256_and_si256(empty, ends);
        let advances = _mm256_andnot_si256(ends, empty);
        // The grid of the lanes that pop above their own level (the others stay in theirs).
        let pops = _mm256_and_si256(advances, _mm256_cmpgt_epi32(level, popped));
        let slot = _mm256_add_epi32(
            _mm256_slli_epi32::<3>(_mm256_min_epu32(popped, splat(MAX_DEPTH))),
            _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7),
        );
        // SAFETY: `slot` is `row * 8 + lane` with `row <= MAX_DEPTH`, inside `stack`.
        let popped_grid = unsafe { _mm256_mask_i32gather_epi32::<4>(grid, s.stack.as_ptr().cast(), slot, pops) };

        let steps = _mm256_sub_epi32(ld(&s.steps), busy);
        st(&mut s.steps, steps);
        st(&mut s.grid, select(advances, popped_grid, grid));
        st(&mut s.level, select(advances, popped, level));
        for a in 0..3 {
            st(&mut s.pos[a], select(advances, next[a], pos[a]));
        }
        let t = select_ps(advances, t_next, ldf(&s.t));
        stf(&mut s.t, t);
        let axis = select(advances, axis, ld(&s.axis));
        st(&mut s.axis, axis);
        st(&mut s.cell, cell[k]);
        *out = (mask_bits(_mm256_or_si256(stops, leaves)), mask_bits(stops));
    }
    out
}

/// The origins and directions of eight rays (each six floats: origin, then direction), one
/// vector per axis. Each 128-bit half of the quarters loaded below holds four floats of the
/// first four rays (low) and the same four of the last four (high), so that one pattern of
/// shuffles serves both halves.
#[inline]
#[target_feature(enable = "avx2")]
fn transpose_rays(rays: &[Ray]) -> ([__m256; 3], [__m256; 3]) {
    assert_eq!(rays.len(), LANES);
    let base = rays.as_ptr().cast::<f32>();
    // SAFETY: eight rays are 48 floats; quarter `q` reads floats `4q..4q + 4` and `24 + 4q..`.
    let quarter = |q: usize| unsafe {
        let lo = _mm_loadu_ps(base.add(4 * q));
        let hi = _mm_loadu_ps(base.add(24 + 4 * q));
        _mm256_insertf128_ps::<1>(_mm256_castps128_ps256(lo), hi)
    };
    let q: [__m256; 6] = std::array::from_fn(quarter);
    // With `o` the origin and `d` the direction, in each half: q0 = [ox0 oy0 oz0 dx0],
    // q1 = [dy0 dz0 ox1 oy1], q2 = [oz1 dx1 dy1 dz1], and q3..q5 the same for rays 2 and 3.
    let x_y = (_mm256_shuffle_ps::<0xE4>(q[0], q[1]), _mm256_shuffle_ps::<0xE4>(q[3], q[4]));
    let z_dx = (_mm256_shuffle_ps::<0x4E>(q[0], q[2]), _mm256_shuffle_ps::<0x4E>(q[3], q[5]));
    let dy_dz = (_mm256_shuffle_ps::<0xE4>(q[1], q[2]), _mm256_shuffle_ps::<0xE4>(q[4], q[5]));
    let even = |(a, b): (__m256, __m256)| _mm256_shuffle_ps::<0x88>(a, b);
    let odd = |(a, b): (__m256, __m256)| _mm256_shuffle_ps::<0xDD>(a, b);
    ([even(x_y), odd(x_y), even(z_dx)], [odd(z_dx), even(dy_dz), odd(dy_dz)])
}

/// [`setup`] of eight rays at once, for rays whose origin and direction are finite and
/// whose direction has no zero component (the others, and spans with NaN or infinite
/// `t_min`, go through the scalar `setup`): the same float operations in the same order,
/// so the same starts bit for bit. Writes `out[i]` and returns the mask of rays that
/// reach the cube within the span.
#[target_feature(enable = "avx2")]
pub(super) fn setup8(rays: &[Ray], span: Span, depth: u32, out: &mut Starts, at: usize) -> u32 {
    let scale_fx = (1u64 << (32 - depth)) as f32;
    let inf = _mm256_set1_ps(f32::INFINITY);
    let abs = |v: __m256| _mm256_and_ps(v, _mm256_castsi256_ps(splat(0x7FFF_FFFF)));
    // The rays' components, one vector per axis: for a full group, loaded as they lie and
    // transposed (six gathers of them were a quarter of the setup), copied lane by lane for
    // the last, shorter one.
    let (o, d) = if rays.len() == LANES {
        const _: () = assert!(
            size_of::<Ray>() == 24 && std::mem::offset_of!(Ray, origin) == 0 && std::mem::offset_of!(Ray, dir) == 12
        );
        transpose_rays(rays)
    } else {
        let (o, d) = super::lanes::components::<LANES>(rays);
        ([ldf(&o[0]), ldf(&o[1]), ldf(&o[2])], [ldf(&d[0]), ldf(&d[1]), ldf(&d[2])])
    };
    let m = _mm256_max_ps(_mm256_max_ps(abs(d[0]), abs(d[1])), abs(d[2]));
    let dn = [_mm256_div_ps(d[0], m), _mm256_div_ps(d[1], m), _mm256_div_ps(d[2], m)];
    let mut usual = _mm256_castps_si256(_mm256_cmp_ps::<_CMP_TRUE_UQ>(inf, inf));
    for a in 0..3 {
        let finite =
            _mm256_and_ps(_mm256_cmp_ps::<_CMP_LT_OQ>(abs(o[a]), inf), _mm256_cmp_ps::<_CMP_LT_OQ>(abs(d[a]), inf));
        // Zero after the division too (an underflow): the scalar code's parallel-axis case.
        let nonzero = _mm256_cmp_ps::<_CMP_NEQ_OQ>(dn[a], _mm256_setzero_ps());
        usual = _mm256_and_si256(usual, _mm256_castps_si256(_mm256_and_ps(finite, nonzero)));
    }
    let t_lo = _mm256_mul_ps(_mm256_set1_ps(span.t_min), m);
    let t_hi = _mm256_mul_ps(_mm256_set1_ps(span.t_max), m);
    let n = _mm256_set1_ps((1u64 << depth) as f32);
    let zero = _mm256_setzero_ps();
    let (mut near, mut far, mut near_axis) = (_mm256_set1_ps(f32::NEG_INFINITY), inf, splat(NO_AXIS));
    let mut negative = [_mm256_setzero_si256(); 3];
    for a in 0..3 {
        let inv = _mm256_div_ps(_mm256_set1_ps(1.0), dn[a]);
        let t0 = _mm256_mul_ps(_mm256_sub_ps(zero, o[a]), inv);
        let t1 = _mm256_mul_ps(_mm256_sub_ps(n, o[a]), inv);
        let up = _mm256_castps_si256(_mm256_cmp_ps::<_CMP_GT_OQ>(dn[a], zero));
        negative[a] = _mm256_castps_si256(_mm256_cmp_ps::<_CMP_LT_OQ>(dn[a], zero));
        let tn = select_ps(up, t0, t1);
        let tf = select_ps(up, t1, t0);
        // `tn > near` and `tf < far` as the scalar code compares them, NaN included.
        let nearer = _mm256_castps_si256(_mm256_cmp_ps::<_CMP_GT_OQ>(tn, near));
        near = select_ps(nearer, tn, near);
        near_axis = select(nearer, splat(a as u32), near_axis);
        let closer = _mm256_castps_si256(_mm256_cmp_ps::<_CMP_LT_OQ>(tf, far));
        far = select_ps(closer, tf, far);
    }
    let entered = _mm256_castps_si256(_mm256_cmp_ps::<_CMP_GE_OQ>(near, t_lo));
    let entry = select(entered, near_axis, splat(NO_AXIS));
    let t_start = select_ps(_mm256_castps_si256(_mm256_cmp_ps::<_CMP_GT_OQ>(near, t_lo)), near, t_lo);
    let misses = _mm256_or_ps(_mm256_cmp_ps::<_CMP_GE_OQ>(t_start, far), _mm256_cmp_ps::<_CMP_GT_OQ>(t_start, t_hi));
    let hits = _mm256_andnot_si256(_mm256_castps_si256(misses), usual);

    // The start point in f64, four lanes at a time, mirrored in fixed point.
    let scale = _mm256_set1_pd(f64::from(1u32 << (31 - depth)) * 2.0);
    let full = _mm256_set1_pd((1u64 << 32) as f64);
    let two31 = _mm256_set1_pd(2147483648.0);
    let mut fx = [_mm256_setzero_si256(); 3];
    for a in 0..3 {
        let half = |h: __m128, hd: __m128, ht: __m128, neg: __m128i| {
            let w = _mm256_add_pd(_mm256_cvtps_pd(h), _mm256_mul_pd(_mm256_cvtps_pd(hd), _mm256_cvtps_pd(ht)));
            let w = _mm256_min_pd(_mm256_max_pd(_mm256_mul_pd(w, scale), _mm256_setzero_pd()), full);
            let down = _mm256_round_pd::<{ _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC }>(w);
            let up = _mm256_round_pd::<{ _MM_FROUND_TO_POS_INF | _MM_FROUND_NO_EXC }>(w);
            let neg = _mm256_cvtepi32_epi64(neg);
            let v = _mm256_blendv_pd(down, _mm256_sub_pd(full, up), _mm256_castsi256_pd(neg));
            let v = _mm256_min_pd(v, _mm256_set1_pd(u32::MAX as f64));
            _mm_xor_si128(_mm256_cvttpd_epi32(_mm256_sub_pd(v, two31)), _mm_set1_epi32(i32::MIN))
        };
        let lo = half(
            _mm256_castps256_ps128(o[a]),
            _mm256_castps256_ps128(dn[a]),
            _mm256_castps256_ps128(t_start),
            _mm256_castsi256_si128(negative[a]),
        );
        let hi = half(
            _mm256_extractf128_ps::<1>(o[a]),
            _mm256_extractf128_ps::<1>(dn[a]),
            _mm256_extractf128_ps::<1>(t_start),
            _mm256_extracti128_si256::<1>(negative[a]),
        );
        let v = _mm256_set_m128i(hi, lo);
        // The entry face's coordinate is exactly the cube's boundary.
        fx[a] = _mm256_andnot_si256(_mm256_cmpeq_epi32(entry, splat(a as u32)), v);
    }
    let mirror = _mm256_or_si256(
        _mm256_and_si256(negative[0], splat(1)),
        _mm256_or_si256(_mm256_and_si256(negative[1], splat(2)), _mm256_and_si256(negative[2], splat(4))),
    );
    let scale_fx = _mm256_set1_ps(scale_fx);
    let dfx =
        [_mm256_mul_ps(abs(dn[0]), scale_fx), _mm256_mul_ps(abs(dn[1]), scale_fx), _mm256_mul_ps(abs(dn[2]), scale_fx)];
    let one_f = _mm256_set1_ps(1.0);
    let inv = [_mm256_div_ps(one_f, dfx[0]), _mm256_div_ps(one_f, dfx[1]), _mm256_div_ps(one_f, dfx[2])];

    let put = |field: &mut Vec<u32>, v: __m256i| st((&mut field[at..at + LANES]).try_into().expect("eight lanes"), v);
    let put_f = |field: &mut Vec<f32>, v: __m256| stf((&mut field[at..at + LANES]).try_into().expect("eight lanes"), v);
    for a in 0..3 {
        put(&mut out.fx[a], fx[a]);
        put_f(&mut out.dfx[a], dfx[a]);
        put_f(&mut out.inv[a], inv[a]);
    }
    put(&mut out.mirror, mirror);
    put(&mut out.axis, entry);
    put_f(&mut out.t_start, t_start);
    put_f(&mut out.t_scale, m);
    put_f(&mut out.t_max, _mm256_sub_ps(t_hi, t_start));
    let usual = _mm256_movemask_ps(_mm256_castsi256_ps(usual)) as u32;
    let reached = _mm256_movemask_ps(_mm256_castsi256_ps(hits)) as u32;
    super::lanes::set_up_the_rest(rays, span, depth, out, at, usual, reached)
}
