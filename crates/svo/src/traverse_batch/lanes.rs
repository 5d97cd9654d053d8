//! What the SIMD kernels share: the lanes' state as plain arrays, the per-ray start records,
//! the queue of rays and the hits found, and the driver that feeds rays to lanes.

use crate::format::{MAX_DEPTH, decode_voxel, octant_of};
use crate::packed::PackedOctree;
use crate::ray::{Hit, Ray, Span};
use crate::traverse::{Setup, axis_normal, descend, setup, voxel_coord};

/// `axis` of a lane whose ray has not crossed a face yet.
pub(super) const NO_AXIS: u32 = 3;
/// Rows of the lane stacks: one more than the deepest grid level.
pub(super) const STACK_ROWS: usize = MAX_DEPTH as usize + 1;
/// The row after the stack's: where the AVX2 kernel's lanes that do not push write, so that
/// its push has no branch.
pub(super) const SINK_ROW: usize = STACK_ROWS;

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
    /// The cell each lane stood on in the last step (a finished lane's voxel or empty leaf).
    pub cell: [u32; N],
    // Set when a ray is loaded.
    pub origin: [[u32; N]; 3],
    pub dfx: [[f32; N]; 3],
    pub inv: [[f32; N]; 3],
    pub mirror: [u32; N],
    pub t_max: [f32; N],
    /// Index into the batch of each lane's ray.
    pub ray: [u32; N],
    /// All ones for a lane with a ray, zero for an idle one.
    pub busy: [u32; N],
    /// `stack[level][lane]`: the grids holding the lane's current cell, root first (row 0 is
    /// the root for every lane, always), then [`SINK_ROW`].
    pub stack: [[u32; N]; STACK_ROWS + 1],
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
            cell: [0; N],
            origin: [[0; N]; 3],
            dfx: [[0.0; N]; 3],
            inv: [[0.0; N]; 3],
            mirror: [0; N],
            t_max: [0.0; N],
            ray: [0; N],
            busy: [0; N],
            stack: [[0; N]; STACK_ROWS + 1],
        }
    }
}

/// The rays' [`Setup`]s in the form `traverse::march` uses them, field by field (a structure
/// of arrays indexed by ray, so that eight rays' fields are written, and lanes' fields read,
/// as vectors).
pub(super) struct Starts {
    /// The start point, mirrored fixed point.
    pub fx: [Vec<u32>; 3],
    pub mirror: Vec<u32>,
    /// Direction in fixed-point units per `t'`, and its reciprocal.
    pub dfx: [Vec<f32>; 3],
    pub inv: [Vec<f32>; 3],
    pub t_start: Vec<f32>,
    pub t_scale: Vec<f32>,
    /// `t_max - t_start`.
    pub t_max: Vec<f32>,
    /// The entry axis, or [`NO_AXIS`].
    pub axis: Vec<u32>,
    /// The level the ray's walk starts at: the deepest grid of the batch's [`Chain`] that also
    /// holds the ray's start point.
    pub level: Vec<u32>,
}

/// The grids from the root down to the first cell of one ray of the batch (its middle one):
/// every other ray whose start point lies in one of them starts its walk there, not at the
/// root (rays of a batch start close together, so they skip most of the descent).
pub(super) struct Chain {
    /// `grid[l]`: the grid at level `l`.
    pub grid: [u32; STACK_ROWS],
    /// The deepest level.
    pub level: u32,
}

impl Chain {
    /// The chain of the middle ray of `queue`, and the level each of the batch's `rays` rays
    /// starts at (`starts.level`).
    #[inline(always)]
    fn new(cells: &[u32], depth: u32, queue: &[u32], rays: usize, starts: &mut Starts) -> Self {
        let mut chain = Chain { grid: [0; STACK_ROWS], level: 0 };
        let Some(&reference) = queue.get(queue.len() / 2) else {
            return chain;
        };
        let r = reference as usize;
        let p = [starts.fx[0][r], starts.fx[1][r], starts.fx[2][r]];
        let mirror = starts.mirror[r];
        let mut stack = [0u32; MAX_DEPTH as usize];
        descend(cells, depth - 1, &mut stack, &mut chain.level, |l| octant_of(p[0], p[1], p[2], 31 - l) ^ mirror);
        chain.grid[..MAX_DEPTH as usize].copy_from_slice(&stack);
        // Every ray's level (also those that miss the cube: never read), in one pass over the
        // fields that the compiler vectorises.
        let n = rays;
        let fields = starts.fx[0][..n].iter().zip(&starts.fx[1][..n]).zip(&starts.fx[2][..n]).zip(&starts.mirror[..n]);
        for (level, (((x, y), z), m)) in starts.level[..n].iter_mut().zip(fields) {
            let diff = (x ^ p[0]) | (y ^ p[1]) | (z ^ p[2]);
            *level = if *m == mirror { diff.leading_zeros().min(chain.level) } else { 0 };
        }
        chain
    }
}

impl Starts {
    /// Room for `n` rays, rounded up to whole groups of sixteen (the old contents stay: every
    /// field of a ray is written before it is read).
    fn make_room(&mut self, n: usize) {
        let n = n.div_ceil(16) * 16;
        let [x, y, z] = &mut self.fx;
        for v in [x, y, z, &mut self.mirror, &mut self.axis, &mut self.level] {
            v.resize(n, 0);
        }
        let ([dx, dy, dz], [ix, iy, iz]) = (&mut self.dfx, &mut self.inv);
        for v in [dx, dy, dz, ix, iy, iz, &mut self.t_start, &mut self.t_scale, &mut self.t_max] {
            v.resize(n, 0.0);
        }
    }

    fn new() -> Self {
        let u = Vec::new;
        let f = Vec::new;
        Starts {
            fx: [u(), u(), u()],
            mirror: u(),
            dfx: [f(), f(), f()],
            inv: [f(), f(), f()],
            t_start: f(),
            t_scale: f(),
            t_max: f(),
            axis: u(),
            level: u(),
        }
    }

    /// Stores ray `i`'s scalar [`Setup`].
    pub(super) fn set(&mut self, i: usize, s: &Setup, depth: u32) {
        let (dfx, inv) = s.fixed_point_dir(depth);
        for a in 0..3 {
            self.fx[a][i] = s.start_fx[a];
            self.dfx[a][i] = dfx[a];
            self.inv[a][i] = inv[a];
        }
        self.mirror[i] = s.mirror;
        self.t_start[i] = s.t_start;
        self.t_scale[i] = s.t_scale;
        self.t_max[i] = s.t_max - s.t_start;
        self.axis[i] = s.entry_axis.map_or(NO_AXIS, |a| a as u32);
    }
}

/// The origins and directions of up to `N` rays, axis by axis (zero past the last ray): how
/// the setups read a short, last group.
pub(super) fn components<const N: usize>(rays: &[Ray]) -> ([[f32; N]; 3], [[f32; N]; 3]) {
    let (mut o, mut d) = ([[0f32; N]; 3], [[0f32; N]; 3]);
    for (i, r) in rays.iter().enumerate() {
        for a in 0..3 {
            o[a][i] = r.origin[a];
            d[a][i] = r.dir[a];
        }
    }
    (o, d)
}

/// The end of a vector setup: the rays outside `usual` (those the vector code does not handle
/// exactly) set up by the scalar `setup`; returns `reached` with those that reach the cube.
pub(super) fn set_up_the_rest(
    rays: &[Ray],
    span: Span,
    depth: u32,
    out: &mut Starts,
    at: usize,
    usual: u32,
    reached: u32,
) -> u32 {
    let lanes = u32::MAX >> (32 - rays.len().max(1));
    let mut reached = reached & usual;
    // Only the rays outside `usual` (most groups have none).
    let mut rest = !usual & lanes;
    while rest != 0 {
        let i = rest.trailing_zeros() as usize;
        rest &= rest - 1;
        if let Some(s) = setup(&rays[i], span, depth) {
            out.set(at + i, &s, depth);
            reached |= 1 << i;
        }
    }
    reached & lanes
}

/// The rays that reach the cube, in the order lanes take them.
pub(super) struct Queue {
    pub rays: Vec<u32>,
    pub next: usize,
}

/// Values past room for the hits in each field of [`Found`]: a vector's lanes.
pub(super) const FOUND_SLACK: usize = 16;

/// The hits found so far, in the order lanes found them, field by field.
pub(super) struct Found {
    pub ray: Vec<u32>,
    pub t: Vec<f32>,
    pub cell: Vec<u32>,
    pub pos: [Vec<u32>; 3],
    pub axis: Vec<u32>,
    pub steps: Vec<u32>,
    pub len: usize,
}

impl Found {
    fn new() -> Self {
        Found {
            ray: Vec::new(),
            t: Vec::new(),
            cell: Vec::new(),
            pos: Default::default(),
            axis: Vec::new(),
            steps: Vec::new(),
            len: 0,
        }
    }

    /// Empty, with room for `n` hits and [`FOUND_SLACK`] more values (a kernel may store a
    /// whole vector of lanes past the last hit).
    fn make_room(&mut self, n: usize) {
        let n = n + FOUND_SLACK;
        let [x, y, z] = &mut self.pos;
        for v in [&mut self.ray, &mut self.cell, x, y, z, &mut self.axis, &mut self.steps] {
            v.resize(n, 0);
        }
        self.t.resize(n, 0.0);
        self.len = 0;
    }
}

/// The buffers of a batch, kept per thread from one batch to the next (a renderer traces
/// thousands of small batches a frame; allocating them each time cost several percent).
pub(super) struct Scratch {
    starts: Starts,
    queue: Queue,
    found: Found,
}

impl Scratch {
    fn new() -> Self {
        Scratch { starts: Starts::new(), queue: Queue { rays: Vec::new(), next: 0 }, found: Found::new() }
    }
}

thread_local! {
    static SCRATCH: std::cell::RefCell<Scratch> = std::cell::RefCell::new(Scratch::new());
}

/// A SIMD kernel of `N` lanes, stepped `P` packets of them in turn (the packets' operations
/// interleaved, so that one packet's gathers wait while another's compute).
pub(super) trait Kernel<const N: usize, const P: usize> {
    /// One step of every busy lane of every packet: `traverse::march`'s loop body, its branches
    /// turned into selections. Returns, per packet, the lanes that finished (bit `i` for lane
    /// `i`) and those of them that stopped on a voxel; the cell each lane stood on is left in
    /// its `cell`.
    ///
    /// # Safety
    /// The CPU has the kernel's instruction set; `cells.len() <= i32::MAX`. No lane descends
    /// below level `leaf` (the octree's depth - 1), whatever the cells hold.
    unsafe fn step(cells: &[u32], leaf: u32, s: &mut [Lanes<N>; P]) -> [(u32, u32); P];

    /// Sets up rays `rays` (at most `N`, the batch's rays `at..`) into `out`; returns the mask of
    /// those that reach the cube within `span`. The same starts as the scalar `setup`, bit for
    /// bit.
    ///
    /// # Safety
    /// The CPU has the kernel's instruction set; `out` has room for `at + N` rays.
    unsafe fn setup(rays: &[Ray], span: Span, depth: u32, out: &mut Starts, at: usize) -> u32;

    /// Sets `field[lane]` to `v`, writing the whole vector (a blend of the new lane into the
    /// old ones): the next step's vector loads then take it straight from the store, where a
    /// single-lane store would stall them.
    ///
    /// # Safety
    /// The CPU has the kernel's instruction set.
    unsafe fn put(field: &mut [u32; N], lane: usize, v: u32);

    /// Appends the lanes of `hit` to `found`.
    ///
    /// # Safety
    /// The CPU has the kernel's instruction set; `found` has room for the lanes.
    unsafe fn retire(s: &Lanes<N>, hit: u32, found: &mut Found);

    /// Gives the lanes of `done` the queue's next rays, at their start level of `chain`; lanes
    /// left over go idle ([`refill_lane_by_lane`] does it one lane at a time). Returns how many
    /// went idle.
    ///
    /// # Safety
    /// The CPU has the kernel's instruction set.
    unsafe fn refill(s: &mut Lanes<N>, done: u32, queue: &mut Queue, starts: &Starts, chain: &Chain) -> u32;
}

/// What a vector refill of the lanes of `done` from a queue of `rays` at `next` takes: the
/// lanes that get a ray (the lowest ones, as many as the queue has rays left), those rays (the
/// queue's next, in ray order), and whether they are consecutive rays of the batch (every ray
/// of the stretch reaches the cube).
#[inline(always)]
pub(super) fn refill_plan(done: u32, rays: &[u32], next: usize) -> (u32, &[u32], bool) {
    let left = rays.len() - next;
    let mut fill = done;
    while fill.count_ones() as usize > left {
        fill &= !(1 << (31 - fill.leading_zeros()));
    }
    let n = fill.count_ones() as usize;
    let next = &rays[next..next + n];
    (fill, next, n > 0 && (next[n - 1] - next[0]) as usize == n - 1)
}

/// [`Kernel::refill`] one lane at a time, each field written with [`Kernel::put`].
///
/// # Safety
/// The CPU has the kernel's instruction set.
#[inline(always)]
pub(super) unsafe fn refill_lane_by_lane<K: Kernel<N, P> + ?Sized, const N: usize, const P: usize>(
    s: &mut Lanes<N>,
    done: u32,
    queue: &mut Queue,
    starts: &Starts,
    chain: &Chain,
) -> u32 {
    let mut done = done;
    let mut idle = 0;
    // SAFETY: the caller guarantees the features.
    let put = |field: &mut [u32; N], lane: usize, v: u32| unsafe { K::put(field, lane, v) };
    let put_f = |field: &mut [f32; N], lane: usize, v: f32| put(bits_of(field), lane, v.to_bits());
    while done != 0 {
        let lane = done.trailing_zeros() as usize;
        done &= done - 1;
        let Some(&i) = queue.rays.get(queue.next) else {
            put(&mut s.busy, lane, 0);
            idle += 1;
            continue;
        };
        queue.next += 1;
        let r = i as usize;
        put(&mut s.ray, lane, i);
        put(&mut s.busy, lane, u32::MAX);
        for a in 0..3 {
            put(&mut s.pos[a], lane, starts.fx[a][r]);
            put(&mut s.origin[a], lane, starts.fx[a][r]);
            put_f(&mut s.dfx[a], lane, starts.dfx[a][r]);
            put_f(&mut s.inv[a], lane, starts.inv[a][r]);
        }
        put(&mut s.mirror, lane, starts.mirror[r]);
        let level = starts.level[r];
        put(&mut s.level, lane, level);
        put(&mut s.grid, lane, chain.grid[level as usize]);
        for (row, &grid) in s.stack.iter_mut().zip(&chain.grid).take(level as usize + 1).skip(1) {
            row[lane] = grid;
        }
        put_f(&mut s.t, lane, 0.0);
        put_f(&mut s.t_max, lane, starts.t_max[r]);
        put(&mut s.axis, lane, starts.axis[r]);
        put(&mut s.steps, lane, 0);
    }
    idle
}

/// The `u32` lanes holding the bits of `f32` lanes.
#[inline(always)]
pub(super) fn bits_of<const N: usize>(field: &mut [f32; N]) -> &mut [u32; N] {
    // SAFETY: `f32` and `u32` have the same size and alignment, and every bit pattern is valid
    // for both.
    unsafe { &mut *(field as *mut [f32; N]).cast::<[u32; N]>() }
}

/// Runs `f` with the thread's batch buffers, or with buffers of its own for a batch traced
/// from inside another's `found_hit` (a shadow ray per hit, say).
pub(super) fn with_scratch<R>(f: impl FnOnce(&mut Scratch) -> R) -> R {
    SCRATCH.with(|cell| match cell.try_borrow_mut() {
        Ok(mut scratch) => f(&mut scratch),
        Err(_) => f(&mut Scratch::new()),
    })
}

/// Sets up every ray (many at a time where that is exact), then walks them in the kernel's
/// lanes, each lane taking the next ray as soon as its own ends; the hits land in
/// `scratch.found` ([`hit_of`] reads them), in no particular order.
///
/// # Safety
/// The CPU has AVX2 and the kernel's instruction set; `oct.cells().len() <= i32::MAX`. Inlined
/// into each kernel's `walk_all`, compiled for that kernel's instruction set.
#[inline(always)]
pub(super) unsafe fn walk<K: Kernel<N, P>, const N: usize, const P: usize>(
    oct: &PackedOctree,
    rays: &[Ray],
    span: Span,
    scratch: &mut Scratch,
) {
    let depth = oct.depth();
    let cells = oct.cells();
    let Scratch { starts, queue, found } = scratch;
    starts.make_room(rays.len());
    // Room for every ray: each is written, and kept (the count moves on) if it reaches the
    // cube, without a branch (a branch per ray mispredicted on the edges of the scene).
    queue.rays.clear();
    queue.rays.resize(rays.len(), 0);
    queue.next = 0;
    let mut queued = 0;
    for (c, chunk) in rays.chunks(N).enumerate() {
        let at = c * N;
        let reached = if span.t_min.is_finite() && !span.t_max.is_nan() {
            // SAFETY: the caller checked the kernel's features; `starts` has room.
            unsafe { K::setup(chunk, span, depth, starts, at) }
        } else {
            // Spans the vector setups do not take: every ray by the scalar setup.
            set_up_the_rest(chunk, span, depth, starts, at, 0, 0)
        };
        for i in 0..chunk.len() {
            queue.rays[queued] = (c * N + i) as u32;
            queued += (reached >> i & 1) as usize;
        }
    }
    queue.rays.truncate(queued);
    let chain = Chain::new(cells, depth, &queue.rays, rays.len(), starts);
    found.make_room(queue.rays.len());
    let mut packets: [Lanes<N>; P] = std::array::from_fn(|_| Lanes::new());
    let mut busy = (P * N) as u32;
    for lanes in &mut packets {
        // SAFETY: the caller checked the kernel's features.
        busy -= unsafe { K::refill(lanes, u32::MAX >> (32 - N), queue, starts, &chain) };
    }
    while busy > 0 {
        // SAFETY: the caller checked the features and the buffer's size.
        let stepped = unsafe { K::step(cells, depth - 1, &mut packets) };
        for (lanes, (done, hit)) in packets.iter_mut().zip(stepped) {
            if done != 0 {
                // SAFETY: as above; every ray is found at most once, so `found` has room.
                unsafe {
                    K::retire(lanes, hit, found);
                    busy -= K::refill(lanes, done, queue, starts, &chain);
                }
            }
        }
    }
}

/// Hit `k` of the batch [`walk`] left in `scratch`: the ray's index and its [`Hit`], as
/// [`PackedOctree::trace`] finds it.
#[inline(always)]
pub(super) fn hit_of(scratch: &Scratch, depth: u32, k: usize) -> (usize, Hit) {
    let (found, starts) = (&scratch.found, &scratch.starts);
    let i = found.ray[k] as usize;
    let mirror = starts.mirror[i];
    let axis = found.axis[k];
    let hit = Hit {
        t: (starts.t_start[i] + found.t[k]) / starts.t_scale[i],
        voxel: decode_voxel(found.cell[k]),
        coord: voxel_coord([found.pos[0][k], found.pos[1][k], found.pos[2][k]], mirror, depth),
        normal: axis_normal((axis != NO_AXIS).then_some(axis as usize), mirror, -1),
        steps: found.steps[k],
    };
    (i, hit)
}

/// How many hits [`walk`] left in `scratch`.
pub(super) fn hits_found(scratch: &Scratch) -> usize {
    scratch.found.len
}
