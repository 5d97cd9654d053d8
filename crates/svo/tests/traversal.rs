//! Traversal against the reference DDA on many random scenes and rays, and the far-pointer
//! path at the real 2^24 threshold.

use proptest::prelude::*;
use svo::glam::{DVec3, UVec3, Vec3};
use svo::reference::{DenseGrid, RefHit};
use svo::{Hit, Octree, PackOptions, PackedOctree, Ray, Span, Voxel};

/// SplitMix64: a tiny deterministic generator for scene contents and rays.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn f64(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn below(&mut self, n: u32) -> u32 {
        (self.next() % u64::from(n)) as u32
    }
    fn voxel(&mut self) -> Voxel {
        let s = self.next();
        Voxel::new([s as u8, (s >> 8) as u8, (s >> 16) as u8], ((s >> 24) % 253) as u8).unwrap()
    }
    fn unit(&mut self) -> DVec3 {
        loop {
            let v = DVec3::new(self.f64() * 2.0 - 1.0, self.f64() * 2.0 - 1.0, self.f64() * 2.0 - 1.0);
            let l = v.length();
            if l > 1e-3 && l <= 1.0 {
                return v / l;
            }
        }
    }
}

/// A random scene: a dense grid and the pointer octree holding the same voxels.
fn scene(seed: u64, depth: u32, kind: u8, density: f64) -> (DenseGrid, Octree) {
    let mut rng = Rng(seed);
    let n = 1u32 << depth;
    let mut dense = DenseGrid::new(depth);
    let mut tree = Octree::new(depth).unwrap();
    let mut put = |x: u32, y: u32, z: u32, v: Voxel| {
        dense.set(x, y, z, Some(v));
        tree.insert(x, y, z, v).unwrap();
    };
    match kind {
        // One voxel.
        0 => put(rng.below(n), rng.below(n), rng.below(n), rng.voxel()),
        // Uniform random density, from a few voxels to nearly full; capped on big grids.
        1 => {
            let cells = u64::from(n).pow(3);
            let p = (density * density).min(300_000.0 / cells as f64).max(1.0 / cells as f64);
            for z in 0..n {
                for y in 0..n {
                    for x in 0..n {
                        if rng.f64() < p {
                            put(x, y, z, rng.voxel());
                        }
                    }
                }
            }
        }
        // Nearly full: everything but a few holes.
        2 => {
            let holes = 1 + (density * 20.0) as u32;
            let side = n.min(64);
            let hole: Vec<[u32; 3]> = (0..holes).map(|_| [rng.below(side), rng.below(side), rng.below(side)]).collect();
            for z in 0..side {
                for y in 0..side {
                    for x in 0..side {
                        if !hole.contains(&[x, y, z]) {
                            put(x, y, z, rng.voxel());
                        }
                    }
                }
            }
        }
        // Solid boxes.
        _ => {
            for _ in 0..1 + (density * 6.0) as u32 {
                let lo = [rng.below(n), rng.below(n), rng.below(n)];
                let ext = (n / 4).max(1);
                let hi = [0, 1, 2].map(|a| (lo[a] + 1 + rng.below(ext)).min(n));
                let v = rng.voxel();
                for z in lo[2]..hi[2] {
                    for y in lo[1]..hi[1] {
                        for x in lo[0]..hi[0] {
                            put(x, y, z, v);
                        }
                    }
                }
            }
        }
    }
    (dense, tree)
}

/// A random ray of one of several kinds meant to find edge cases.
/// Returns the ray, its span and whether it is generic (random origin and direction, where
/// ties are expected essentially never).
fn random_ray(rng: &mut Rng, n: f64) -> (Ray, Span, bool) {
    let c = DVec3::splat(n / 2.0);
    let inside = |rng: &mut Rng| DVec3::new(rng.f64() * n, rng.f64() * n, rng.f64() * n);
    let lattice = |rng: &mut Rng, lo: i64, hi: i64| {
        let mut p = [0.0; 3];
        for v in &mut p {
            *v = (lo + (rng.next() % (hi - lo) as u64) as i64) as f64;
        }
        DVec3::from_array(p)
    };
    let kind = rng.below(7);
    let (o, d) = match kind {
        // From outside, at a point inside.
        0 => {
            let o = c + rng.unit() * n * (1.0 + rng.f64() * 3.0);
            (o, inside(rng) - o)
        }
        // From inside, anywhere.
        1 => (inside(rng), rng.unit()),
        // Axis-parallel, often on voxel boundaries.
        2 => {
            let mut o = inside(rng);
            if rng.below(2) == 0 {
                o = o.floor();
            }
            let mut d = DVec3::ZERO;
            d[rng.below(3) as usize] = if rng.below(2) == 0 { 1.0 } else { -1.0 };
            if rng.below(2) == 0 {
                o -= d * n * 1.5;
            }
            (o, d)
        }
        // Lattice point to lattice point: through voxel edges and corners.
        3 => {
            let o = lattice(rng, -2, n as i64 + 3);
            let t = lattice(rng, 0, n as i64 + 1);
            (o, t - o)
        }
        // Tiny and huge direction components.
        4 => {
            let mut d = rng.unit();
            let a = rng.below(3) as usize;
            d[a] *= [1e-7, 1e-20, 1e-30, 0.0][rng.below(4) as usize];
            let huge = [1.0, 1e20, 1e-20][rng.below(3) as usize];
            let o = if rng.below(2) == 0 { inside(rng) } else { c - d.normalize() * n * 1.2 };
            (o, d * huge)
        }
        // In a boundary plane, moving within it.
        5 => {
            let mut o = inside(rng);
            let a = rng.below(3) as usize;
            o[a] = o[a].floor();
            let mut d = rng.unit();
            d[a] = 0.0;
            if d.length() == 0.0 {
                d[(a + 1) % 3] = 1.0;
            }
            (o, d)
        }
        // Diagonals through corners.
        _ => {
            let o = lattice(rng, 0, n as i64 + 1);
            let s = [1.0, -1.0];
            let d = DVec3::new(s[rng.below(2) as usize], s[rng.below(2) as usize], s[rng.below(2) as usize]);
            (o - d * n, d)
        }
    };
    let ray = Ray::new(o.as_vec3(), d.as_vec3());
    let span = if rng.below(5) == 0 {
        Span { t_min: 0.0, t_max: (rng.f64() * 2.0 * n / d.length()) as f32 }
    } else {
        Span::default()
    };
    (ray, span, kind <= 1)
}

/// The interval of the ray inside voxel `v`, in f64 (`None` if it misses the voxel's box).
fn voxel_interval(ray: &Ray, v: UVec3) -> Option<(f64, f64)> {
    let o = ray.origin.as_dvec3();
    let d = ray.dir.as_dvec3();
    let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
    for a in 0..3 {
        let (lo, hi) = (f64::from(v[a]), f64::from(v[a]) + 1.0);
        if d[a] == 0.0 {
            if o[a] < lo || o[a] > hi {
                return None;
            }
        } else {
            let (ta, tb) = ((lo - o[a]) / d[a], (hi - o[a]) / d[a]);
            t0 = t0.max(ta.min(tb));
            t1 = t1.min(ta.max(tb));
        }
    }
    (t0 <= t1).then_some((t0, t1))
}

/// How a comparison of one ray came out.
#[derive(Debug, PartialEq)]
enum Agreement {
    Same,
    /// Both defensible: a tie at an edge or corner, or a voxel the ray only grazes.
    Tie,
}

/// Distance from `p` to the surface of voxel `v`'s box.
fn surface_distance(p: DVec3, v: UVec3) -> f64 {
    let lo = v.as_dvec3();
    let hi = lo + 1.0;
    let outside = (lo - p).max(p - hi).max(DVec3::ZERO);
    if outside != DVec3::ZERO {
        return outside.length();
    }
    (p - lo).min(hi - p).min_element()
}

/// Compares an octree hit with the reference's, allowing only what the precision of the inputs
/// cannot decide.
///
/// Positions carry about 1e-6 of the scene's extent (f32 inputs, 32-bit fixed point). Where a
/// ray runs that close to a voxel face, a shift of the ray within that precision changes which
/// voxel it meets first or where along the face it crosses: the problem's conditioning, not the
/// walk's error. So besides exact agreement (same voxel, same `t` within 1e-4 relative), this
/// accepts: a voxel the ray only grazes (its chord inside the voxel hugs a face within the
/// precision) being hit by one and missed by the other; a different voxel entered at the same
/// `t` (an edge or corner tie); and the same voxel entered at a point on its surface within the
/// precision.
fn compare(ray: &Ray, span: Span, dense: &DenseGrid, r: Option<RefHit>, h: Option<Hit>) -> Result<Agreement, String> {
    let len = ray.dir.as_dvec3().length();
    let eps = 1e-6 * (ray.origin.as_dvec3().length() + f64::from(dense.side()));
    let tol = |t: f64| 1e-4 * (t.abs() * len).max(1.0) / len;
    let span_t0 = f64::from(span.t_min);
    let point = |t: f64| ray.origin.as_dvec3() + ray.dir.as_dvec3() * t;
    let grazed = |v: UVec3| match voxel_interval(ray, v) {
        None => true,
        Some((t0, t1)) => {
            let (p0, p1) = (point(t0.max(span_t0)), point(t1));
            (p1 - p0).length() < eps
                || (0..3).any(|a| {
                    let faces = [f64::from(v[a]), f64::from(v[a]) + 1.0];
                    faces.iter().any(|f| (p0[a] - f).abs() <= eps && (p1[a] - f).abs() <= eps)
                })
        }
    };
    match (r, h) {
        (None, None) => Ok(Agreement::Same),
        (Some(r), None) if grazed(r.coord) => Ok(Agreement::Tie),
        (None, Some(h)) if grazed(h.coord) => Ok(Agreement::Tie),
        (Some(r), Some(h)) => {
            let dt = (f64::from(h.t) - r.t).abs();
            if dense.get(h.coord.x, h.coord.y, h.coord.z) != Some(h.voxel) {
                return Err(format!("octree hit {h:?} is not that voxel in the grid"));
            }
            let on_surface = surface_distance(point(f64::from(h.t)), h.coord) <= eps;
            if h.coord == r.coord {
                if dt <= tol(r.t) {
                    // At an edge or corner several faces are entered at once: any of them, facing
                    // the ray and holding the hit point, is right.
                    let p = point(f64::from(h.t));
                    let face_ok = (0..3).all(|a| match h.normal[a] {
                        0 => true,
                        n => {
                            let plane = f64::from(h.coord[a]) + if n > 0 { 1.0 } else { 0.0 };
                            (p[a] - plane).abs() <= eps && f64::from(n) * ray.dir.as_dvec3()[a] < 0.0
                        }
                    });
                    if h.normal != r.normal && !grazed(r.coord) && r.t > span_t0 + tol(r.t) && !face_ok {
                        return Err(format!("same voxel, normal differs: ref {r:?}, octree {h:?}"));
                    }
                    return Ok(Agreement::Same);
                }
                if on_surface || f64::from(h.t) <= span_t0 + tol(r.t) {
                    return Ok(Agreement::Tie);
                }
                return Err(format!("same voxel, t differs: ref {r:?}, octree {h:?}"));
            }
            let entered = voxel_interval(ray, h.coord).map(|(t0, _)| t0.max(span_t0));
            let tie = dt <= tol(r.t) && entered.is_some_and(|t0| (t0 - r.t).abs() <= tol(r.t));
            // A voxel touched only within the precision (at a corner, say) may be reported before
            // the reference's; the reference's own voxel may be skipped only if it is grazed.
            let touched_first = grazed(h.coord) && on_surface && f64::from(h.t) <= r.t + tol(r.t);
            if tie || touched_first || grazed(r.coord) && on_surface {
                Ok(Agreement::Tie)
            } else {
                Err(format!("different voxel: ref {r:?}, octree {h:?}"))
            }
        }
        (r, h) => Err(format!("hit/miss differ: ref {r:?}, octree {h:?}")),
    }
}

const RAYS_PER_SCENE: usize = 250;

/// `trace_batch` returns, bit for bit, the hits of `trace` ray by ray (steps included), with the
/// whole span and with a shared clipped one, near and far pointers.
fn batch_matches_single_rays(
    packed: &PackedOctree,
    far: &PackedOctree,
    n: f64,
    seed: u64,
) -> Result<(), TestCaseError> {
    let mut rng = Rng(seed ^ 0xba7c4);
    let rays: Vec<Ray> = (0..RAYS_PER_SCENE).map(|_| random_ray(&mut rng, n).0).collect();
    let clipped = Span { t_min: (rng.f64() * n * 0.5) as f32, t_max: (rng.f64() * n * 3.0) as f32 };
    for span in [Span::default(), clipped] {
        for oct in [packed, far] {
            // Batch lengths that leave lanes idle at the end, and one shorter than the lanes.
            for len in [rays.len(), 5] {
                let mut hits = vec![None; len];
                oct.trace_batch(&rays[..len], span, &mut hits);
                for (i, (ray, hit)) in rays.iter().zip(&hits).enumerate() {
                    prop_assert_eq!(*hit, oct.trace(ray, span), "ray {} {:?} {:?}", i, ray, span);
                }
            }
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 50, ..ProptestConfig::default() })]

    /// The octree (integer walk, float walk, any-hit, both builders, near and far pointers)
    /// finds what the DDA finds.
    #[test]
    fn octree_matches_reference_dda(seed in any::<u64>(), depth in 1u32..=8, kind in 0u8..4, density in 0.0f64..1.0) {
        let (dense, tree) = scene(seed, depth, kind, density);
        let packed = PackedOctree::from_octree(&tree).unwrap();
        let streamed = PackedOctree::from_voxels(depth, tree.voxels(), PackOptions::default()).unwrap();
        prop_assert_eq!(&packed, &streamed, "the two builders disagree");
        let far_opts = PackOptions { max_near_offset: 2, ..Default::default() };
        let far = PackedOctree::from_octree_with(&tree, far_opts).unwrap();
        far.validate().unwrap();
        // The shared-subtree form, of these voxels and of the same shapes in one colour (which
        // share far more), with near and far pointers: the same walk must give the same hits.
        let dag = packed.to_dag(PackOptions::default()).unwrap();
        let mono_voxels = tree.voxels().into_iter().map(|(p, _)| (p, Voxel::rgb(90, 90, 90)));
        let mono = PackedOctree::from_voxels(depth, mono_voxels, PackOptions::default()).unwrap();
        let mono_dag = mono.to_dag(far_opts).unwrap();
        for d in [&dag, &mono_dag] {
            prop_assert!(d.is_shared());
            PackedOctree::from_cells_shared(depth, d.cells().to_vec()).unwrap();
        }
        let grids = |o: &PackedOctree| o.grid_count() - o.stats().far_blocks.unwrap();
        prop_assert!(grids(&mono_dag) <= grids(&mono), "sharing added grids");
        // Empty-space skips: the same voxels and structure, the same hits in at most as many
        // steps; the shared form drops them (its grids stand in many places).
        let (skipped, far_skipped) = (packed.clone().with_skips(), far.clone().with_skips());
        skipped.validate().unwrap();
        far_skipped.validate().unwrap();
        prop_assert_eq!(skipped.to_dag(PackOptions::default()).unwrap(), dag.clone(), "skips reach the shared form");
        let (mut steps, mut skipped_steps, mut differ) = (0u64, 0u64, 0usize);
        let n = f64::from(dense.side());
        let mut rng = Rng(seed ^ 0x5eed);
        let (mut ties, mut generic) = (0, 0);
        for i in 0..RAYS_PER_SCENE {
            let (ray, span, is_generic) = random_ray(&mut rng, n);
            generic += usize::from(is_generic);
            let r = dense.trace(&ray, span);
            let h = packed.trace(&ray, span);
            let verdict = compare(&ray, span, &dense, r, h)
                .map_err(|e| TestCaseError::fail(format!("ray {i} {ray:?} {span:?}: {e}")))?;
            ties += usize::from(verdict == Agreement::Tie && is_generic);
            prop_assert_eq!(far.trace(&ray, span), h, "far pointers change the walk");
            // A skip leaves a box, not a cell: where the ray crosses an edge or corner inside the
            // box, it moves on from where it is rather than from the cell it left, so a tie (a
            // voxel touched at a corner, say) may go the other way. The DDA judges both walks.
            let plain_steps = packed.trace_steps(&ray, span);
            steps += u64::from(plain_steps);
            for (oct, what, counted) in [(&skipped, "skips", true), (&far_skipped, "skips with far pointers", false)] {
                let s = oct.trace(&ray, span);
                compare(&ray, span, &dense, r, s)
                    .map_err(|e| TestCaseError::fail(format!("{what}, ray {i} {ray:?} {span:?}: {e}")))?;
                let oct_steps = oct.trace_steps(&ray, span);
                if counted {
                    skipped_steps += u64::from(oct_steps);
                }
                let unstepped = |h: Option<Hit>| h.map(|h| Hit { steps: 0, ..h });
                if unstepped(s) == unstepped(h) {
                    prop_assert!(oct_steps <= plain_steps, "{} add steps", what);
                } else {
                    // Both right by the DDA (an edge entered through the other face, a `t` within
                    // its precision, a tie): rare on generic rays, counted below.
                    differ += usize::from(is_generic);
                }
                prop_assert_eq!(oct.occluded(&ray, span), s.is_some());
            }
            prop_assert_eq!(dag.trace(&ray, span), h, "the shared form changes the walk");
            prop_assert_eq!(mono_dag.trace(&ray, span), mono.trace(&ray, span), "the shared form changes the walk");
            prop_assert_eq!(mono_dag.occluded(&ray, span), mono.trace(&ray, span).is_some());
            prop_assert_eq!(packed.occluded(&ray, span), h.is_some());
            let f = packed.trace_float(&ray, span);
            compare(&ray, span, &dense, r, f)
                .map_err(|e| TestCaseError::fail(format!("float walk, ray {i} {ray:?} {span:?}: {e}")))?;
        }
        prop_assert!(ties * 100 <= generic.max(100), "{} of {} generic rays were ties", ties, generic);
        prop_assert!(differ * 100 <= 2 * generic.max(100), "skips changed {} of {} generic rays' hits", differ, generic);
        // Skips must shorten walks: over 250 rays through a scene of much empty space (one voxel,
        // a few boxes; dense noise may leave no empty cell a voxel's width from every voxel).
        if depth >= 4 && (kind == 0 || kind == 3) {
            prop_assert!(skipped_steps < steps, "skips saved no step: {} against {}", skipped_steps, steps);
        }
        batch_matches_single_rays(&packed, &far, n, seed)?;
        batch_matches_single_rays(&skipped, &far_skipped, n, seed)?;
        batch_matches_single_rays(&dag, &mono_dag, n, seed)?;
    }

    /// The inverse walk leaves solid voxels where the first-hit walk of the complement scene
    /// enters solid ones.
    #[test]
    fn exit_matches_the_complement(seed in any::<u64>(), depth in 1u32..=5, density in 0.3f64..1.0) {
        let (dense, tree) = scene(seed, depth, 1, density);
        let packed = PackedOctree::from_octree(&tree).unwrap();
        let n = dense.side();
        let mut complement = DenseGrid::new(depth);
        for z in 0..n {
            for y in 0..n {
                for x in 0..n {
                    if dense.get(x, y, z).is_none() {
                        complement.set(x, y, z, Some(Voxel::rgb(1, 1, 1)));
                    }
                }
            }
        }
        let mut rng = Rng(seed);
        for _ in 0..200 {
            // In f32, strictly inside the cube (rounding must not push it onto the far face).
            let o = (DVec3::new(rng.f64(), rng.f64(), rng.f64()) * f64::from(n)).as_vec3().min(Vec3::splat(n as f32 - 1e-3));
            let ray = Ray::new(o, rng.unit().as_vec3());
            let start = o.floor().as_uvec3();
            if dense.get(start.x, start.y, start.z).is_none() {
                continue;
            }
            let exit = packed.trace_exit(&ray, Span::default(), |_| true);
            prop_assert!(exit.is_some(), "no exit for {:?}", ray);
            let exit = exit.unwrap();
            let c = complement.trace(&ray, Span::default());
            let t_ref = match c {
                Some(c) => c.t,
                None => cube_exit(&ray, n),
            };
            let tol = 1e-4 * t_ref.max(1.0);
            if (f64::from(exit.t) - t_ref).abs() > tol {
                // Only an edge tie may differ.
                let grazing = c.is_some_and(|c| voxel_interval(&ray, c.coord).is_none_or(|(a, b)| b - a < 1e-3));
                prop_assert!(grazing, "exit {:?} vs complement {:?} for {:?}", exit, c, ray);
            } else if let Some(c) = c {
                prop_assert_eq!(exit.entered, None);
                prop_assert_eq!(-exit.normal, c.normal, "exit normal is the outward face");
            }
        }
    }
}

/// Where a ray starting inside the cube leaves it.
fn cube_exit(ray: &Ray, n: u32) -> f64 {
    let o = ray.origin.as_dvec3();
    let d = ray.dir.as_dvec3();
    (0..3)
        .filter(|&a| d[a] != 0.0)
        .map(|a| if d[a] > 0.0 { (f64::from(n) - o[a]) / d[a] } else { -o[a] / d[a] })
        .fold(f64::INFINITY, f64::min)
}

/// Rays aimed exactly at the seams of a solid wall never pass between its voxels.
#[test]
fn no_ray_slips_between_adjacent_voxels() {
    let depth = 6;
    let n = 1u32 << depth;
    let mut tree = Octree::new(depth).unwrap();
    for y in 0..n {
        for z in 0..n {
            tree.insert(20, y, z, Voxel::rgb(200, 10, 10)).unwrap();
        }
    }
    let plain = PackedOctree::from_octree(&tree).unwrap();
    // With skips too: rays arrive from boxes of empty space, not cell by cell.
    let skipped = plain.clone().with_skips();
    assert_ne!(skipped.cells(), plain.cells());
    for packed in [&plain, &skipped] {
        let mut rng = Rng(42);
        for i in 0..20_000 {
            // Aim at a seam line or a corner of the wall's front face x = 20.
            let seam_y = rng.below(n - 1) as f32 + 1.0;
            let seam_z = rng.below(n - 1) as f32 + 1.0;
            let target = match i % 3 {
                0 => Vec3::new(20.0, seam_y, rng.f64() as f32 * n as f32),
                1 => Vec3::new(20.0, rng.f64() as f32 * n as f32, seam_z),
                _ => Vec3::new(20.0, seam_y, seam_z),
            };
            let dir = Vec3::new(1.0, (rng.f64() as f32 - 0.5) * 4.0, (rng.f64() as f32 - 0.5) * 4.0);
            let origin = target - dir * (1.0 + rng.f64() as f32 * 15.0);
            let ray = Ray::new(origin, dir);
            let hit = packed.trace(&ray, Span::default());
            if hit.is_none() {
                // Only a ray that reaches the wall's plane outside the cube may miss.
                let inside = (0.0..n as f32).contains(&target.y) && (0.0..n as f32).contains(&target.z);
                let ahead = origin.y >= 0.0 && origin.y < n as f32 && origin.z >= 0.0 && origin.z < n as f32;
                assert!(!(inside && ahead), "ray {i} slipped through the wall: {ray:?}");
                continue;
            }
            let hit = hit.unwrap();
            assert_eq!(hit.coord.x, 20, "ray {i} hit {hit:?}");
        }
    }
}

/// A scene whose root needs a far pointer at the format's real limit (offsets of 2^24 grids):
/// a lattice of 2^24 isolated voxels fills octant 7, one voxel sits in octant 0.
#[test]
fn far_pointers_at_the_real_threshold() {
    let depth = 10;
    let lattice = 1u64 << 24;
    let voxel = Voxel::rgb(90, 160, 220);
    let lone = Voxel::new([250, 40, 40], 3).unwrap();
    let codes = std::iter::once((0u64, lone)).chain((0..lattice).map(|m| {
        let [x, y, z] = svo::morton::decode(m);
        (svo::morton::encode(512 + 2 * x, 512 + 2 * y, 512 + 2 * z), voxel)
    }));
    let packed = PackedOctree::from_morton_sorted(depth, codes, PackOptions::default()).unwrap();
    let stats = packed.stats();
    assert_eq!(stats.voxels, lattice + 1);
    assert!(stats.grids > 1 << 24, "the scene must span more than 2^24 grids ({})", stats.grids);
    assert!(stats.far_pointers >= 1, "the root's octant 0 is more than 2^24 grids away");
    packed.validate().unwrap();
    assert_eq!(packed.get(0, 0, 0), Some(lone));
    assert_eq!(packed.get(1022, 512, 1000), Some(voxel));
    assert_eq!(packed.get(1023, 512, 1000), None);

    // Through the far pointer: hit the lone voxel from both sides.
    let h = packed.trace(&Ray::new(Vec3::new(-10.0, 0.5, 0.5), Vec3::X), Span::default()).unwrap();
    assert_eq!((h.coord, h.voxel, h.t, h.normal.x), (UVec3::ZERO, lone, 10.0, -1));
    let h = packed.trace(&Ray::new(Vec3::new(2000.0, 0.5, 0.5), -Vec3::X), Span::default()).unwrap();
    assert_eq!((h.coord, h.t, h.normal.x), (UVec3::ZERO, 1999.0, 1));
    // Into the lattice, and down an empty column of it.
    let h = packed.trace(&Ray::new(Vec3::new(600.5, 700.5, -10.0), Vec3::Z), Span::default()).unwrap();
    assert_eq!((h.coord, h.t), (UVec3::new(600, 700, 512), 522.0));
    assert!(packed.trace(&Ray::new(Vec3::new(601.5, 700.5, -10.0), Vec3::Z), Span::default()).is_none());
    assert_eq!(
        packed.trace_float(&Ray::new(Vec3::new(-10.0, 0.5, 0.5), Vec3::X), Span::default()).unwrap().coord,
        UVec3::ZERO
    );
}

/// The deepest octrees: rays from outside aimed at isolated voxels hit exactly them, at the
/// t where they enter the voxel's box.
#[test]
fn deep_octrees_trace_exactly() {
    for depth in [12, 16, 20] {
        let n = 1u32 << depth;
        let mut rng = Rng(u64::from(depth));
        let mut tree = Octree::new(depth).unwrap();
        let targets: Vec<UVec3> = (0..40).map(|_| UVec3::new(rng.below(n), rng.below(n), rng.below(n))).collect();
        for (i, t) in targets.iter().enumerate() {
            tree.insert(t.x, t.y, t.z, Voxel::rgb(i as u8, 0, 0)).unwrap();
        }
        let packed = PackedOctree::from_octree(&tree).unwrap();
        for (i, t) in targets.iter().enumerate() {
            let centre = t.as_dvec3() + 0.5;
            let origin = centre + rng.unit() * f64::from(n) * 0.01;
            let ray = Ray::new(origin.as_vec3(), (centre - origin).as_vec3());
            let (t0, _) = voxel_interval(&ray, *t).unwrap();
            for hit in [packed.trace(&ray, Span::default()), packed.trace_float(&ray, Span::default())] {
                let hit = hit.unwrap_or_else(|| panic!("depth {depth}: missed voxel {t}"));
                assert_eq!(hit.coord, *t, "depth {depth}");
                assert_eq!(hit.voxel.color[0], i as u8);
                assert!((f64::from(hit.t) - t0).abs() <= 1e-4 * t0, "depth {depth}: t {} vs {t0}", hit.t);
            }
        }
    }
}
