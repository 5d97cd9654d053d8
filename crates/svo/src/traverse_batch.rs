//! First hits of many rays at once: the fixed-point walk of [`traverse`](crate::traverse), run in
//! eight lanes side by side so that the CPU's vector units step eight rays per instruction.
//!
//! Each lane walks its own ray exactly as [`PackedOctree::trace`] does (same setup, same float
//! formulas, same descend/advance/pop), so a batch returns the very hits, bit for bit, that the
//! rays traced one by one return. What differs is the schedule:
//!
//! - every iteration moves every busy lane by one step: a lane on a branch descends one level, a
//!   lane on an empty cell advances to the next cell and pops, a lane on a voxel is finished;
//! - a lane that finishes (hit, left the cube, span over) takes the batch's next ray at once, so
//!   lanes do not wait for the slowest ray of a packet; only the last few rays of a batch run
//!   with idle lanes beside them;
//! - the ancestor stacks live side by side (`stack[level][lane]`), written one level above the
//!   lane's current one on every step, which is harmless: a lane only ever reads levels at or
//!   below its own.
//!
//! The lanes are AVX2 registers (x86-64, detected at run time). Where AVX2 is missing, or the
//! buffer is too large for 32-bit gather indices (over 2^31 cells), the rays are traced one by
//! one with [`PackedOctree::trace`]: the same hits either way.

use crate::packed::PackedOctree;
use crate::ray::{Hit, Ray, Span};

impl PackedOctree {
    /// The first voxel along each ray within `span`, into `hits` (one per ray): the same hits as
    /// [`PackedOctree::trace`] of each ray, found eight rays at a time (see the module doc).
    /// Coherent rays (a tile of primary rays) gain the most.
    ///
    /// # Panics
    /// If `hits` is not as long as `rays`.
    pub fn trace_batch(&self, rays: &[Ray], span: Span, hits: &mut [Option<Hit>]) {
        assert_eq!(rays.len(), hits.len(), "one hit slot per ray");
        #[cfg(target_arch = "x86_64")]
        if self.cells().len() <= i32::MAX as usize && std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: AVX2 was detected just above.
            unsafe { avx2::trace_all(self, rays, span, hits) };
            return;
        }
        for (ray, hit) in rays.iter().zip(hits) {
            *hit = self.trace(ray, span);
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use crate::format::{MAX_DEPTH, PAYLOAD_MASK, TYPE_FAR, TYPE_SHIFT, decode_voxel};
    use crate::packed::PackedOctree;
    use crate::ray::{Hit, Ray, Span};
    use crate::traverse::{Setup, axis_normal, setup, voxel_coord};
    use std::arch::x86_64::*;

    const LANES: usize = 8;
    /// Packets of lanes stepped in turn.
    const PACKETS: usize = 2;
    /// `axis` of a lane whose ray has not crossed a face yet.
    const NO_AXIS: u32 = 3;
    /// Rows of the lane stacks: one more than the deepest grid level, for the harmless write
    /// above a lane's own level.
    const STACK_ROWS: usize = MAX_DEPTH as usize + 1;

    type U = [u32; LANES];
    type F = [f32; LANES];

    /// The walk state of eight rays, one per lane, as arrays that load into AVX2 registers.
    #[repr(C, align(32))]
    struct Lanes {
        // Changed by every step.
        pos: [U; 3],
        level: U,
        grid: U,
        t: F,
        axis: U,
        steps: U,
        // Set when a ray is loaded.
        origin: [U; 3],
        dfx: [F; 3],
        inv: [F; 3],
        mirror: U,
        t_max: F,
        /// All ones for a lane with a ray, zero for an idle one.
        busy: U,
        /// Index into the batch of each lane's ray.
        ray: [usize; LANES],
        /// `stack[level][lane]`: the grids holding the lane's current cell, root first.
        stack: [U; STACK_ROWS],
    }

    impl Lanes {
        fn new() -> Self {
            Lanes {
                pos: [[0; LANES]; 3],
                level: [0; LANES],
                grid: [0; LANES],
                t: [0.0; LANES],
                axis: [NO_AXIS; LANES],
                steps: [0; LANES],
                origin: [[0; LANES]; 3],
                dfx: [[0.0; LANES]; 3],
                inv: [[0.0; LANES]; 3],
                mirror: [0; LANES],
                t_max: [0.0; LANES],
                busy: [0; LANES],
                ray: [0; LANES],
                stack: [[0; LANES]; STACK_ROWS],
            }
        }

        /// Puts ray `index` (set up as `s`) into `lane` at the root, as `traverse::march` starts.
        fn load(&mut self, lane: usize, index: usize, s: &Setup, scale: f32) {
            self.ray[lane] = index;
            self.busy[lane] = u32::MAX;
            for a in 0..3 {
                self.pos[a][lane] = s.start_fx[a];
                self.origin[a][lane] = s.start_fx[a];
                self.dfx[a][lane] = s.dir[a] * scale;
                self.inv[a][lane] = 1.0 / self.dfx[a][lane];
            }
            self.mirror[lane] = s.mirror;
            self.level[lane] = 0;
            self.grid[lane] = 0;
            self.t[lane] = 0.0;
            self.t_max[lane] = s.t_max - s.t_start;
            self.axis[lane] = s.entry_axis.map_or(NO_AXIS, |a| a as u32);
            self.steps[lane] = 0;
        }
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
        let exponent =
            _mm256_and_si256(_mm256_srli_epi32::<23>(_mm256_castps_si256(_mm256_cvtepi32_ps(v))), splat(0xFF));
        let lz = _mm256_sub_epi32(splat(158), exponent);
        // Lanes with the top bit set read as negative: no leading zeros.
        select(_mm256_cmpgt_epi32(_mm256_setzero_si256(), v), _mm256_setzero_si256(), lz)
    }

    /// One step of every busy lane: `traverse::march`'s loop body, its branches turned into
    /// selections. Returns the lanes that finished (bit `i` for lane `i`), those of them that
    /// stopped on a voxel, and the cell each lane stood on.
    #[target_feature(enable = "avx2")]
    fn step(cells: &[u32], s: &mut Lanes) -> (u32, u32, U) {
        let one = splat(1);
        let busy = ld(&s.busy);
        let level = ld(&s.level);
        let grid = ld(&s.grid);
        let pos = [ld(&s.pos[0]), ld(&s.pos[1]), ld(&s.pos[2])];
        let origin = [ld(&s.origin[0]), ld(&s.origin[1]), ld(&s.origin[2])];

        // Descend one level, or find the cell the lane stands on.
        let b = _mm256_sub_epi32(splat(31), level);
        let bit = |p: __m256i| _mm256_and_si256(_mm256_srlv_epi32(p, b), one);
        let octant = _mm256_or_si256(
            bit(pos[0]),
            _mm256_or_si256(_mm256_slli_epi32::<1>(bit(pos[1])), _mm256_slli_epi32::<2>(bit(pos[2]))),
        );
        let octant = _mm256_xor_si256(octant, ld(&s.mirror));
        // Indices clamped into the buffer (which `trace_batch` keeps under 2^31 cells), so that
        // idle lanes and damaged buffers cannot read outside it.
        let last = splat((cells.len() - 1) as u32);
        let index =
            _mm256_add_epi32(_mm256_add_epi32(_mm256_slli_epi32::<3>(grid), grid), _mm256_add_epi32(octant, one));
        let index = _mm256_min_epu32(index, last);
        // SAFETY: every index is at most `cells.len() - 1`.
        let cell = unsafe { _mm256_i32gather_epi32::<4>(cells.as_ptr().cast(), index) };
        let ty = _mm256_srli_epi32::<{ TYPE_SHIFT as i32 }>(cell);
        let is_far = _mm256_cmpeq_epi32(ty, splat(TYPE_FAR));
        let is_branch = _mm256_or_si256(_mm256_cmpeq_epi32(ty, one), is_far);
        let is_voxel = _mm256_cmpgt_epi32(ty, splat(TYPE_FAR));
        let mut child = _mm256_add_epi32(grid, _mm256_and_si256(cell, splat(PAYLOAD_MASK)));
        let far_lanes = _mm256_movemask_ps(_mm256_castsi256_ps(_mm256_and_si256(is_far, busy))) as u32;
        if far_lanes != 0 {
            let (mut c, mut o) = ([0u32; LANES], [0u32; LANES]);
            st(&mut c, child);
            st(&mut o, octant);
            for i in 0..LANES {
                if far_lanes >> i & 1 == 1 {
                    c[i] = cells[c[i] as usize * 9 + 1 + o[i] as usize];
                }
            }
            child = ld(&c);
        }

        // Advance: leave the cell of side 2^(31 - level) through its exit face.
        let next_level = _mm256_add_epi32(level, one);
        let mask = _mm256_srlv_epi32(splat(u32::MAX), next_level);
        let hi = [_mm256_or_si256(pos[0], mask), _mm256_or_si256(pos[1], mask), _mm256_or_si256(pos[2], mask)];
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

        // The lane stacks: push the child one level up (dead data for lanes that do not
        // descend), then read the grid each lane pops to.
        let (mut up, mut c) = ([0u32; LANES], [0u32; LANES]);
        st(&mut up, _mm256_min_epu32(next_level, splat(MAX_DEPTH)));
        st(&mut c, child);
        for i in 0..LANES {
            s.stack[up[i] as usize][i] = c[i];
        }
        // Scalar loads, not a gather: they take their data straight from the stores above.
        let mut row = [0u32; LANES];
        st(&mut row, _mm256_min_epu32(popped, splat(MAX_DEPTH)));
        let mut g = [0u32; LANES];
        for i in 0..LANES {
            g[i] = s.stack[row[i] as usize][i];
        }
        let popped_grid = ld(&g);

        let descends = _mm256_and_si256(busy, is_branch);
        let visits = _mm256_andnot_si256(is_branch, busy);
        let stops = _mm256_and_si256(visits, is_voxel);
        let empty = _mm256_andnot_si256(is_voxel, visits);
        let leaves = _mm256_and_si256(empty, ends);
        let advances = _mm256_andnot_si256(ends, empty);
        let steps = _mm256_sub_epi32(ld(&s.steps), visits);
        st(&mut s.steps, steps);
        st(&mut s.grid, select(descends, child, select(advances, popped_grid, grid)));
        st(&mut s.level, select(descends, next_level, select(advances, popped, level)));
        for a in 0..3 {
            st(&mut s.pos[a], select(advances, next[a], pos[a]));
        }
        let t = select_ps(advances, t_next, ldf(&s.t));
        stf(&mut s.t, t);
        let axis = select(advances, axis, ld(&s.axis));
        st(&mut s.axis, axis);
        let done = _mm256_movemask_ps(_mm256_castsi256_ps(_mm256_or_si256(stops, leaves))) as u32;
        let hit = _mm256_movemask_ps(_mm256_castsi256_ps(stops)) as u32;
        let mut cell_out = [0u32; LANES];
        st(&mut cell_out, cell);
        (done, hit, cell_out)
    }

    /// The batch walk: lanes take rays in order and take the next one as soon as theirs ends.
    #[target_feature(enable = "avx2")]
    pub(super) fn trace_all(oct: &PackedOctree, rays: &[Ray], span: Span, hits: &mut [Option<Hit>]) {
        let depth = oct.depth();
        let cells = oct.cells();
        let scale = (1u64 << (32 - depth)) as f32;
        let setups: Vec<Option<Setup>> = rays.iter().map(|r| setup(r, span, depth)).collect();
        hits.fill(None);
        let mut packets: [Lanes; PACKETS] = std::array::from_fn(|_| Lanes::new());
        let mut queue = setups.iter().enumerate().filter_map(|(i, s)| s.as_ref().map(|s| (i, s)));
        let mut busy = 0;
        for lanes in &mut packets {
            for lane in 0..LANES {
                if let Some((i, s)) = queue.next() {
                    lanes.load(lane, i, s, scale);
                    busy += 1;
                }
            }
        }
        while busy > 0 {
            // The packets are independent: their steps overlap in the out-of-order core.
            for lanes in &mut packets {
                let (mut done, hit, cell) = step(cells, lanes);
                while done != 0 {
                    let lane = done.trailing_zeros() as usize;
                    done &= done - 1;
                    let index = lanes.ray[lane];
                    if hit >> lane & 1 == 1 {
                        let s = setups[index].as_ref().expect("a busy lane has a set-up ray");
                        let pos = [lanes.pos[0][lane], lanes.pos[1][lane], lanes.pos[2][lane]];
                        let axis = lanes.axis[lane];
                        let axis = (axis != NO_AXIS).then_some(axis as usize);
                        hits[index] = Some(Hit {
                            t: (s.t_start + lanes.t[lane]) / s.t_scale,
                            voxel: decode_voxel(cell[lane]),
                            coord: voxel_coord(pos, s.mirror, depth),
                            normal: axis_normal(axis, s.mirror, -1),
                            steps: lanes.steps[lane],
                        });
                    }
                    match queue.next() {
                        Some((i, s)) => lanes.load(lane, i, s, scale),
                        None => {
                            lanes.busy[lane] = 0;
                            busy -= 1;
                        }
                    }
                }
            }
        }
    }
}
