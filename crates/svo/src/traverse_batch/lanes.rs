//! What the SIMD kernels share: the lanes' state as plain arrays, the per-ray start records,
//! the start-cell descent and the driver that feeds rays to lanes and collects hits.

use crate::format::{MAX_DEPTH, decode_voxel};
use crate::packed::PackedOctree;
use crate::ray::{Hit, Ray, Span};
use crate::traverse::{Setup, axis_normal, descend, setup, voxel_coord};

/// Packets of lanes stepped in turn.
const PACKETS: usize = 2;
/// `axis` of a lane whose ray has not crossed a face yet.
pub(super) const NO_AXIS: u32 = 3;
/// Rows of the lane stacks: one more than the deepest grid level.
pub(super) const STACK_ROWS: usize = MAX_DEPTH as usize + 1;

/// The instruction sets there is a kernel for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Isa {
    Avx512,
    Avx2,
}

impl Isa {
    /// The widest kernel this CPU runs (`SVORAY_SIMD=avx2` or `=off` asks for less, to compare).
    pub(super) fn detect() -> Option<Isa> {
        static CHOICE: std::sync::OnceLock<Option<Isa>> = std::sync::OnceLock::new();
        *CHOICE.get_or_init(|| {
            let wish = std::env::var("SVORAY_SIMD").unwrap_or_default();
            let avx2 = std::arch::is_x86_feature_detected!("avx2");
            let avx512 = avx2
                && std::arch::is_x86_feature_detected!("avx512f")
                && std::arch::is_x86_feature_detected!("avx512cd");
            match wish.as_str() {
                "off" => None,
                "avx2" => avx2.then_some(Isa::Avx2),
                _ if avx512 => Some(Isa::Avx512),
                _ => avx2.then_some(Isa::Avx2),
            }
        })
    }
}

/// The walk state of `N` rays, one per lane, as arrays that load into vector registers.
#[repr(C, align(64))]
pub(super) struct Lanes<const N: usize> {
    // Changed by every step.
    pub pos: [[u32; N]; 3],
    pub level: [u32; N],
    pub grid: [u32; N],
    pub t: [f32; N],
    pub axis: [u32; N],
    pub steps: [u32; N],
    // Set when a ray is loaded.
    pub origin: [[u32; N]; 3],
    pub dfx: [[f32; N]; 3],
    pub inv: [[f32; N]; 3],
    pub mirror: [u32; N],
    pub t_max: [f32; N],
    /// All ones for a lane with a ray, zero for an idle one.
    pub busy: [u32; N],
    /// `stack[level][lane]`: the grids holding the lane's current cell, root first.
    pub stack: [[u32; N]; STACK_ROWS],
    /// Index into the batch of each lane's ray.
    pub ray: [usize; N],
}

impl<const N: usize> Lanes<N> {
    fn new() -> Self {
        Lanes {
            pos: [[0; N]; 3],
            level: [0; N],
            grid: [0; N],
            t: [0.0; N],
            axis: [NO_AXIS; N],
            steps: [0; N],
            origin: [[0; N]; 3],
            dfx: [[0.0; N]; 3],
            inv: [[0.0; N]; 3],
            mirror: [0; N],
            t_max: [0.0; N],
            busy: [0; N],
            stack: [[0; N]; STACK_ROWS],
            ray: [0; N],
        }
    }
}

/// What a lane needs of a ray: [`Setup`] in the form `traverse::march` uses it.
#[derive(Clone, Copy, Default)]
pub(super) struct RayStart {
    /// The start point, mirrored fixed point.
    pub fx: [u32; 3],
    pub mirror: u32,
    /// Direction in fixed-point units per `t'`, and its reciprocal.
    pub dfx: [f32; 3],
    pub inv: [f32; 3],
    pub t_start: f32,
    pub t_scale: f32,
    /// `t_max - t_start`.
    pub t_max: f32,
    /// The entry axis, or [`NO_AXIS`].
    pub axis: u32,
}

impl RayStart {
    pub(super) fn new(s: &Setup, depth: u32) -> Self {
        let scale = (1u64 << (32 - depth)) as f32;
        let dfx = s.dir.map(|d| d * scale);
        RayStart {
            fx: s.start_fx,
            mirror: s.mirror,
            dfx,
            inv: dfx.map(|d| 1.0 / d),
            t_start: s.t_start,
            t_scale: s.t_scale,
            t_max: s.t_max - s.t_start,
            axis: s.entry_axis.map_or(NO_AXIS, |a| a as u32),
        }
    }
}

/// The first cell of a ray's walk and the grids above it, found by a scalar descent that
/// starts from the deepest grid the previous ray's first cell shares with it.
pub(super) struct StartCell {
    pub stack: [u32; MAX_DEPTH as usize],
    pub level: u32,
    start_fx: [u32; 3],
    mirror: u32,
}

impl StartCell {
    fn new() -> Self {
        StartCell { stack: [0; MAX_DEPTH as usize], level: 0, start_fx: [0; 3], mirror: u32::MAX }
    }

    /// Moves to the first cell of ray `s`.
    #[inline]
    fn find(&mut self, cells: &[u32], s: &RayStart) {
        let p = s.fx;
        if s.mirror == self.mirror {
            let diff = (p[0] ^ self.start_fx[0]) | (p[1] ^ self.start_fx[1]) | (p[2] ^ self.start_fx[2]);
            self.level = self.level.min(diff.leading_zeros());
        } else {
            self.level = 0;
        }
        let mirror = s.mirror;
        descend(cells, &mut self.stack, &mut self.level, |l| {
            let b = 31 - l;
            (((p[0] >> b) & 1) | ((p[1] >> b) & 1) << 1 | ((p[2] >> b) & 1) << 2) ^ mirror
        });
        self.start_fx = p;
        self.mirror = mirror;
    }
}

/// A SIMD kernel of `N` lanes.
pub(super) trait Kernel<const N: usize> {
    /// One step of every busy lane: `traverse::march`'s loop body, its branches turned into
    /// selections. Returns the lanes that finished (bit `i` for lane `i`), those of them that
    /// stopped on a voxel, and the cell each lane stood on.
    ///
    /// # Safety
    /// The CPU has the kernel's instruction set; `cells.len() <= i32::MAX`.
    unsafe fn step(cells: &[u32], s: &mut Lanes<N>) -> (u32, u32, [u32; N]);

    /// Sets `field[lane]` to `v`, writing the whole vector (a blend of the new lane into the
    /// old ones): the next step's vector loads then take it straight from the store, where a
    /// single-lane store would stall them.
    ///
    /// # Safety
    /// The CPU has the kernel's instruction set.
    unsafe fn put(field: &mut [u32; N], lane: usize, v: u32);
}

/// Puts ray `index` (started as `r`) into `lane`, standing in the first cell of its walk.
///
/// # Safety
/// The CPU has the kernel's instruction set.
#[inline(always)]
unsafe fn load<K: Kernel<N>, const N: usize>(
    s: &mut Lanes<N>,
    lane: usize,
    index: usize,
    r: &RayStart,
    start: &StartCell,
) {
    // SAFETY: the caller guarantees the features.
    let put = |field: &mut [u32; N], v: u32| unsafe { K::put(field, lane, v) };
    let put_f = |field: &mut [f32; N], v: f32| put(bytemuck_u32(field), v.to_bits());
    s.ray[lane] = index;
    put(&mut s.busy, u32::MAX);
    for a in 0..3 {
        put(&mut s.pos[a], r.fx[a]);
        put(&mut s.origin[a], r.fx[a]);
        put_f(&mut s.dfx[a], r.dfx[a]);
        put_f(&mut s.inv[a], r.inv[a]);
    }
    put(&mut s.mirror, r.mirror);
    put(&mut s.level, start.level);
    put(&mut s.grid, start.stack[start.level as usize]);
    for (row, &grid) in s.stack.iter_mut().zip(&start.stack[..=start.level as usize]) {
        row[lane] = grid;
    }
    put_f(&mut s.t, 0.0);
    put_f(&mut s.t_max, r.t_max);
    put(&mut s.axis, r.axis);
    put(&mut s.steps, 0);
}

/// The `u32` lanes holding the bits of `f32` lanes.
#[inline(always)]
fn bytemuck_u32<const N: usize>(field: &mut [f32; N]) -> &mut [u32; N] {
    // SAFETY: `f32` and `u32` have the same size and alignment, and every bit pattern is valid
    // for both.
    unsafe { &mut *(field as *mut [f32; N]).cast::<[u32; N]>() }
}

/// Sets up every ray (eight at a time where that is exact), then walks them in the kernel's
/// lanes, each lane taking the next ray as soon as its own ends.
///
/// # Safety
/// The CPU has AVX2 and the kernel's instruction set; `oct.cells().len() <= i32::MAX`. Inlined
/// into each kernel's `trace_all`, compiled for that kernel's instruction set.
#[inline(always)]
pub(super) unsafe fn drive<K: Kernel<N>, const N: usize>(
    oct: &PackedOctree,
    rays: &[Ray],
    span: Span,
    hits: &mut [Option<Hit>],
) {
    let depth = oct.depth();
    let cells = oct.cells();
    let mut starts = vec![RayStart::default(); rays.len()];
    let mut queue = Vec::with_capacity(rays.len());
    let usual_span = span.t_min.is_finite() && !span.t_max.is_nan();
    for (c, (chunk, out)) in rays.chunks(8).zip(starts.chunks_mut(8)).enumerate() {
        let reached = if usual_span {
            // SAFETY: the caller checked for AVX2.
            unsafe { super::avx2::setup8(chunk, span, depth, out) }
        } else {
            let mut reached = 0;
            for (i, (r, ray)) in out.iter_mut().zip(chunk).enumerate() {
                if let Some(s) = setup(ray, span, depth) {
                    *r = RayStart::new(&s, depth);
                    reached |= 1 << i;
                }
            }
            reached
        };
        for i in 0..chunk.len() {
            if reached >> i & 1 == 1 {
                queue.push((c * 8 + i) as u32);
            }
        }
    }
    hits.fill(None);
    let mut queue = queue.into_iter().map(|i| i as usize);
    let mut packets: [Lanes<N>; PACKETS] = std::array::from_fn(|_| Lanes::new());
    let mut start = StartCell::new();
    let mut busy = 0;
    for lanes in &mut packets {
        for lane in 0..N {
            if let Some(i) = queue.next() {
                start.find(cells, &starts[i]);
                // SAFETY: the caller checked the kernel's features.
                unsafe { load::<K, N>(lanes, lane, i, &starts[i], &start) };
                busy += 1;
            }
        }
    }
    while busy > 0 {
        for lanes in &mut packets {
            // SAFETY: the caller checked the features and the buffer's size.
            let (mut done, hit, cell) = unsafe { K::step(cells, lanes) };
            while done != 0 {
                let lane = done.trailing_zeros() as usize;
                done &= done - 1;
                let index = lanes.ray[lane];
                if hit >> lane & 1 == 1 {
                    let s = &starts[index];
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
                    Some(i) => {
                        start.find(cells, &starts[i]);
                        // SAFETY: as above.
                        unsafe { load::<K, N>(lanes, lane, i, &starts[i], &start) };
                    }
                    None => {
                        // SAFETY: as above.
                        unsafe { K::put(&mut lanes.busy, lane, 0) };
                        busy -= 1;
                    }
                }
            }
        }
    }
}
