//! First hits of many rays at once: the fixed-point walk of [`traverse`](crate::traverse), run in
//! SIMD lanes side by side (16 with AVX-512, 8 with AVX2), so that one instruction steps many rays.
//!
//! Each lane walks its own ray exactly as [`PackedOctree::trace`] does (same setup, same float
//! formulas, same descend/advance/pop), so a batch returns the very hits, bit for bit, that the
//! rays traced one by one return. What differs is the schedule:
//!
//! - the rays are set up many at a time (16 with AVX-512, 8 with AVX2, the scalar setup's float
//!   operations in the same order) into per-ray records stored field by field; each walk starts
//!   in the deepest grid its start point shares with the batch's middle ray (rays of a batch
//!   start close together, so the lanes skip most of the steps from the root);
//! - every iteration moves every busy lane by one step: each lane descends to the leaf holding
//!   its position (a loop of masked gathers that runs while some lane stands on a branch), then
//!   a lane on a voxel is finished and a lane on an empty leaf advances to the next cell and pops;
//! - a lane that finishes (hit, left the cube, span over) takes the batch's next ray at once, so
//!   lanes do not wait for the slowest ray of a packet; only the last few rays of a batch run
//!   with idle lanes beside them;
//! - packets of lanes are stepped together (two with AVX-512, four with AVX2), their operations
//!   interleaved, so that the core overlaps one packet's latencies (the cell gathers, above
//!   all) with the others' work;
//! - the ancestor stacks live side by side (`stack[level][lane]`); a lane only ever reads
//!   levels at or below its own.
//!
//! Files: `lanes.rs` (lane state, per-ray records, the driver), `avx2.rs` and `avx512.rs` (the
//! kernels: setup, step, refill), `sse2.rs` (the scalar walk's setup, four rays at a time).
//! `docs/PERFORMANCE.md` has what each part bought.
//!
//! The kernel is chosen at run time (x86-64 only): [`Kernel::current`] is the one
//! `SVORAY_SIMD` forces, else the one a renderer preferred after timing them all on its own rays
//! ([`PackedOctree::time_kernels`], [`Kernel::prefer`]: the widest is not the fastest on every
//! CPU), else the widest. Without AVX2, or for a buffer over 2^31 cells (past 32-bit gather
//! indices), the scalar walk runs: a stretch of 32 rays set up at once (four at a time in SSE2
//! on x86-64), then each walked as [`PackedOctree::trace`] walks it: the same hits either way.

use crate::packed::PackedOctree;
use crate::ray::{Hit, Ray, Span};
use crate::traverse::{Setup, setup};
use std::sync::atomic::{AtomicU8, Ordering};

/// Rays the scalar batch walk sets up before it walks them.
const STRETCH: usize = 32;

#[cfg(target_arch = "x86_64")]
mod avx2;
#[cfg(target_arch = "x86_64")]
mod avx512;
#[cfg(target_arch = "x86_64")]
mod lanes;
#[cfg(target_arch = "x86_64")]
mod sse2;

/// A walk for batches of rays: the scalar walk, one ray at a time, or a SIMD kernel. Every
/// kernel finds the same hits; which is fastest depends on the CPU (gathers are slow on some),
/// so a renderer times them ([`PackedOctree::time_kernels`]) and [`Kernel::prefer`]s the winner.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kernel {
    /// [`PackedOctree::trace`], ray by ray.
    Scalar,
    /// 8 lanes (AVX2).
    Avx2,
    /// 16 lanes (AVX-512 F and CD).
    Avx512,
}

/// The preferred kernel: 0 while none was chosen, else the kernel's index + 1.
static PREFERRED: AtomicU8 = AtomicU8::new(0);

impl Kernel {
    const ALL: [Kernel; 3] = [Kernel::Avx512, Kernel::Avx2, Kernel::Scalar];

    /// Its name, as `SVORAY_SIMD` takes it.
    pub fn name(self) -> &'static str {
        match self {
            Kernel::Scalar => "scalar",
            Kernel::Avx2 => "avx2",
            Kernel::Avx512 => "avx512",
        }
    }

    /// Whether this CPU runs it.
    pub fn runs_here(self) -> bool {
        match self {
            Kernel::Scalar => true,
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2 => std::arch::is_x86_feature_detected!("avx2"),
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512 => {
                std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("avx512f")
                    && std::arch::is_x86_feature_detected!("avx512cd")
            }
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// The kernels this CPU runs, widest first; the scalar walk always last.
    pub fn available() -> Vec<Kernel> {
        Self::ALL.into_iter().filter(|k| k.runs_here()).collect()
    }

    /// The kernel `SVORAY_SIMD` forces: `off` or `scalar`, `avx2`, `avx512` (where this CPU
    /// runs it); `None` when it is unset or names nothing this CPU runs.
    pub fn forced() -> Option<Kernel> {
        static FORCED: std::sync::OnceLock<Option<Kernel>> = std::sync::OnceLock::new();
        *FORCED.get_or_init(|| {
            let wish = std::env::var("SVORAY_SIMD").ok()?;
            let k = match wish.as_str() {
                "off" | "scalar" => Kernel::Scalar,
                "avx2" => Kernel::Avx2,
                "avx512" => Kernel::Avx512,
                _ => {
                    eprintln!("SVORAY_SIMD={wish} names no kernel (off, scalar, avx2, avx512): ignored");
                    return None;
                }
            };
            if !k.runs_here() {
                eprintln!("SVORAY_SIMD={wish}: this CPU cannot run that kernel: ignored");
            }
            k.runs_here().then_some(k)
        })
    }

    /// The kernel batches use now: the forced one, else the preferred one, else the widest.
    pub fn current() -> Kernel {
        if let Some(k) = Self::forced() {
            return k;
        }
        match PREFERRED.load(Ordering::Relaxed) {
            0 => Self::available()[0],
            i => Self::ALL[usize::from(i - 1)],
        }
    }

    /// Makes `kernel` the one batches use (unless `SVORAY_SIMD` forces another; ignored where
    /// this CPU does not run it).
    pub fn prefer(kernel: Kernel) {
        if kernel.runs_here() {
            let i = Self::ALL.iter().position(|&k| k == kernel).expect("every kernel is listed");
            PREFERRED.store(i as u8 + 1, Ordering::Relaxed);
        }
    }
}

/// One kernel's time on a set of rays.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KernelTime {
    /// The kernel.
    pub kernel: Kernel,
    /// Its best time over the rounds, in ms.
    pub ms: f64,
}

impl PackedOctree {
    /// The first voxel along each ray within `span`, into `hits` (one per ray): the same hits as
    /// [`PackedOctree::trace`] of each ray, found many rays at a time (see the module doc) with
    /// the [`Kernel::current`] kernel. Coherent rays (a tile of primary rays) gain the most.
    ///
    /// # Panics
    /// If `hits` is not as long as `rays`.
    pub fn trace_batch(&self, rays: &[Ray], span: Span, hits: &mut [Option<Hit>]) {
        assert_eq!(rays.len(), hits.len(), "one hit slot per ray");
        hits.fill(None);
        self.trace_batch_with(rays, span, |i, hit| hits[i] = Some(hit));
    }

    /// [`PackedOctree::trace_batch`] handing each hit to `found_hit(i, hit)` (ray `i` of
    /// `rays` hits, as [`PackedOctree::trace`] would find) as soon as the batch has it, in no
    /// particular order; rays that miss are not reported. Saves a renderer the array of hits.
    pub fn trace_batch_with(&self, rays: &[Ray], span: Span, found_hit: impl FnMut(usize, Hit)) {
        self.trace_batch_using(Kernel::current(), rays, span, found_hit);
    }

    /// [`PackedOctree::trace_batch_with`] with a given kernel (the scalar walk where this CPU
    /// does not run it, or for a buffer over 2^31 cells, past 32-bit gather indices).
    pub fn trace_batch_using(&self, kernel: Kernel, rays: &[Ray], span: Span, mut found_hit: impl FnMut(usize, Hit)) {
        #[cfg(target_arch = "x86_64")]
        if self.cells().len() <= i32::MAX as usize && kernel.runs_here() && kernel != Kernel::Scalar {
            lanes::with_scratch(|scratch| {
                match kernel {
                    // SAFETY: the kernel's features were detected (`runs_here`).
                    Kernel::Avx512 => unsafe { avx512::walk_all(self, rays, span, scratch) },
                    // SAFETY: as above.
                    Kernel::Avx2 => unsafe { avx2::walk_all(self, rays, span, scratch) },
                    Kernel::Scalar => unreachable!("the scalar walk needs no buffers"),
                }
                // The one place that calls `found_hit` after a SIMD walk (so LLVM inlines it,
                // and drops what of the hit it does not read: a call per hit, with the whole
                // `Hit` built for it, was several percent of a primary frame).
                for k in 0..lanes::hits_found(scratch) {
                    let (i, hit) = lanes::hit_of(scratch, self.depth(), k);
                    found_hit(i, hit);
                }
            });
            return;
        }
        // The scalar walk: the rays set up a stretch at a time, then walked, so that the setups'
        // long chains of divisions overlap from ray to ray (set up between two walks, each waited
        // for the one before: a fifth of a frame).
        let depth = self.depth();
        let mut stretch = Stretch::new();
        for (c, chunk) in rays.chunks(STRETCH).enumerate() {
            set_up_stretch(chunk, span, depth, &mut stretch);
            let mut reached = stretch.reached;
            while reached != 0 {
                let i = reached.trailing_zeros() as usize;
                reached &= reached - 1;
                if let Some(hit) = self.trace_from(&stretch.setup(i)) {
                    found_hit(c * STRETCH + i, hit);
                }
            }
        }
    }

    /// Times every kernel this CPU runs on the same batches of rays (each traced within its
    /// span, as a renderer's tiles are), `rounds` times in alternation (so that a slow moment
    /// hurts all alike), and returns each one's best time, fastest first.
    pub fn time_kernels(&self, batches: &[(Vec<Ray>, Span)], rounds: u32) -> Vec<KernelTime> {
        let mut best: Vec<KernelTime> =
            Kernel::available().into_iter().map(|kernel| KernelTime { kernel, ms: f64::INFINITY }).collect();
        for _ in 0..rounds.max(1) {
            for t in &mut best {
                let mut hits = 0u32;
                let start = std::time::Instant::now();
                for (rays, span) in batches {
                    self.trace_batch_using(t.kernel, rays, *span, |_, _| hits += 1);
                }
                std::hint::black_box(hits);
                t.ms = t.ms.min(start.elapsed().as_secs_f64() * 1e3);
            }
        }
        best.sort_by(|a, b| a.ms.total_cmp(&b.ms));
        best
    }
}

/// The setups of a stretch of up to [`STRETCH`] rays, field by field (so that the SSE2 setup
/// stores them as whole vectors), and which of the rays reach the cube.
pub(super) struct Stretch {
    /// Bit `i` for ray `i` of the stretch that reaches the cube within the span.
    pub reached: u32,
    pub mirror: [u32; STRETCH],
    pub dir: [[f32; STRETCH]; 3],
    pub t_scale: [f32; STRETCH],
    pub t_start: [f32; STRETCH],
    pub t_max: [f32; STRETCH],
    pub start_fx: [[u32; STRETCH]; 3],
    /// The entry axis, or 3 for none.
    pub entry: [u32; STRETCH],
}

impl Stretch {
    fn new() -> Self {
        let (u, f) = ([0; STRETCH], [0.0; STRETCH]);
        Stretch { reached: 0, mirror: u, dir: [f; 3], t_scale: f, t_start: f, t_max: f, start_fx: [u; 3], entry: u }
    }

    /// Stores ray `i`'s setup (`None`: it misses the cube).
    pub(super) fn set(&mut self, i: usize, s: Option<Setup>) {
        let Some(s) = s else {
            self.reached &= !(1 << i);
            return;
        };
        self.reached |= 1 << i;
        self.mirror[i] = s.mirror;
        for a in 0..3 {
            self.dir[a][i] = s.dir[a];
            self.start_fx[a][i] = s.start_fx[a];
        }
        (self.t_scale[i], self.t_start[i], self.t_max[i]) = (s.t_scale, s.t_start, s.t_max);
        self.entry[i] = s.entry_axis.map_or(3, |a| a as u32);
    }

    /// The setup of ray `i`, which reaches the cube.
    fn setup(&self, i: usize) -> Setup {
        Setup {
            mirror: self.mirror[i],
            dir: [self.dir[0][i], self.dir[1][i], self.dir[2][i]],
            t_scale: self.t_scale[i],
            t_start: self.t_start[i],
            t_max: self.t_max[i],
            start_fx: [self.start_fx[0][i], self.start_fx[1][i], self.start_fx[2][i]],
            entry_axis: (self.entry[i] != 3).then_some(self.entry[i] as usize),
        }
    }

    /// The setup of ray `i`, or `None` where it misses.
    #[cfg(all(test, target_arch = "x86_64"))]
    pub(super) fn get(&self, i: usize) -> Option<Setup> {
        (self.reached >> i & 1 == 1).then(|| self.setup(i))
    }
}

/// The [`setup`]s of up to [`STRETCH`] rays into `out`: four at a time in SSE2 on x86-64
/// ([`sse2::setup4`], the same setups bit for bit).
fn set_up_stretch(rays: &[Ray], span: Span, depth: u32, out: &mut Stretch) {
    out.reached = 0;
    let mut done = 0;
    #[cfg(target_arch = "x86_64")]
    for four in rays.chunks_exact(4) {
        sse2::setup4(four.try_into().expect("four rays"), span, depth, out, done);
        done += 4;
    }
    for (i, ray) in rays.iter().enumerate().skip(done) {
        out.set(i, setup(ray, span, depth));
    }
}

#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use super::Kernel;
    use crate::test_rng::Rng;
    use crate::{Hit, Octree, PackOptions, PackedOctree, Ray, Span, Voxel};
    use glam::Vec3;

    /// Rays of the kinds that reach every branch of the setup and the walk: from outside and
    /// inside, axis-parallel (zero components), along boundary planes, tiny and huge.
    fn rays(rng: &mut Rng, n: f32, count: usize) -> Vec<Ray> {
        (0..count)
            .map(|i| {
                let mut o = Vec3::new(rng.unit(), rng.unit(), rng.unit()) * n * 3.0 - n;
                let mut d = Vec3::new(rng.unit(), rng.unit(), rng.unit()) * 2.0 - 1.0;
                match i % 6 {
                    1 => d[i % 3] = 0.0,
                    2 => o = o.floor(),
                    3 => d *= 1e-30,
                    4 => d *= 1e20,
                    _ => {}
                }
                if i % 5 == 0 {
                    d = (Vec3::splat(n / 2.0) - o) + d;
                }
                Ray::new(o, d)
            })
            .collect()
    }

    /// A batch traced from inside another batch's `found_hit` (a shadow ray per hit, say)
    /// works, and finds what `trace` finds.
    #[test]
    fn batches_nest() {
        let mut tree = Octree::new(4).unwrap();
        for x in 0..16 {
            for y in 0..16 {
                tree.insert(x, y, 0, Voxel::rgb(1, 2, 3)).unwrap();
            }
        }
        tree.insert(5, 6, 8, Voxel::rgb(9, 9, 9)).unwrap();
        let oct = PackedOctree::from_octree(&tree).unwrap();
        let down: Vec<Ray> =
            (0..40).map(|i| Ray::new(Vec3::new(0.5 + (i % 16) as f32, 5.5, 15.5), Vec3::NEG_Z)).collect();
        let up = |i: usize, hit: &Hit| Ray::new(hit.point(&down[i]) + Vec3::Z * 1e-3, Vec3::new(0.0, 0.125, 1.0));
        let mut shadowed = Vec::new();
        oct.trace_batch_with(&down, Span::default(), |i, hit| {
            let mut blocked = false;
            oct.trace_batch_with(&[up(i, &hit)], Span::default(), |_, _| blocked = true);
            shadowed.push((i, hit, blocked));
        });
        assert_eq!(shadowed.len(), 40);
        let blocked = shadowed.iter().filter(|s| s.2).count();
        assert!(blocked > 0 && blocked < 40, "{blocked} of 40 blocked");
        for (i, hit, blocked) in shadowed {
            assert_eq!(Some(hit), oct.trace(&down[i], Span::default()));
            assert_eq!(blocked, oct.trace(&up(i, &hit), Span::default()).is_some(), "ray {i}");
        }
    }

    /// Every kernel this CPU runs finds, bit for bit, the hits `trace` finds ray by ray.
    #[test]
    fn every_kernel_matches_single_rays() {
        // The scalar batch walk (its setups four at a time) and every SIMD kernel this CPU runs,
        // through the one entry point renderers call.
        let kernels = Kernel::available();
        let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
        let (mut checked, mut hits) = (0, 0);
        for scene in 0..24 {
            let depth = 1 + scene % 7;
            let side = 1u32 << depth;
            let density = [0.02, 0.2, 0.6][scene as usize % 3];
            let mut tree = Octree::new(depth).unwrap();
            for x in 0..side {
                for y in 0..side {
                    for z in 0..side {
                        if rng.unit() < density {
                            tree.insert(x, y, z, Voxel::new([x as u8, y as u8, z as u8], (x % 3) as u8).unwrap())
                                .unwrap();
                        }
                    }
                }
            }
            let near = PackedOctree::from_octree(&tree).unwrap();
            let far = PackedOctree::from_octree_with(&tree, PackOptions { max_near_offset: 2, ..Default::default() })
                .unwrap();
            let rays = rays(&mut rng, side as f32, 300);
            let clipped = Span { t_min: side as f32 * 0.3, t_max: side as f32 * 2.0 };
            for oct in [&near, &far] {
                for span in [Span::default(), clipped, Span { t_min: f32::NEG_INFINITY, t_max: f32::NAN }] {
                    let want: Vec<Option<Hit>> = rays.iter().map(|r| oct.trace(r, span)).collect();
                    hits += want.iter().flatten().count();
                    for &kernel in &kernels {
                        for len in [rays.len(), 5] {
                            let mut got = vec![None; len];
                            oct.trace_batch_using(kernel, &rays[..len], span, |i, h| got[i] = Some(h));
                            for i in 0..len {
                                assert_eq!(
                                    got[i], want[i],
                                    "{kernel:?}, depth {depth}, ray {i} {:?} {span:?}",
                                    rays[i]
                                );
                            }
                            checked += len;
                        }
                    }
                }
            }
        }
        assert!(hits > 5000, "only {hits} hits to compare");
        assert!(checked > 0);
    }

    /// Every kernel this CPU runs is timed, fastest first; a preferred kernel becomes the
    /// current one unless `SVORAY_SIMD` forces another.
    #[test]
    fn kernels_are_timed_and_the_preferred_one_is_used() {
        let mut t = Octree::new(5).unwrap();
        for i in 0..32u32 {
            t.insert(i, (i * 7) % 32, (i * 3) % 32, Voxel { color: [1, 2, 3], material: 0 }).unwrap();
        }
        let oct = PackedOctree::from_octree(&t).unwrap();
        let rays = rays(&mut Rng(9), 32.0, 300);
        let times = oct.time_kernels(&[(rays, Span::default())], 2);
        assert_eq!(times.len(), super::Kernel::available().len());
        assert_eq!(*super::Kernel::available().last().unwrap(), super::Kernel::Scalar);
        assert!(times.windows(2).all(|w| w[0].ms <= w[1].ms) && times.iter().all(|t| t.ms.is_finite()), "{times:?}");
        if super::Kernel::forced().is_none() {
            super::Kernel::prefer(super::Kernel::Scalar);
            assert_eq!(super::Kernel::current(), super::Kernel::Scalar);
            super::Kernel::prefer(times[0].kernel);
            assert_eq!(super::Kernel::current(), times[0].kernel);
        }
    }
}
