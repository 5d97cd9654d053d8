//! Procedural scenes: the design's 3D Perlin-noise test scene, a terrain with caves, and a
//! room of materials for global illumination.
//!
//! The first two are generated brick by brick (64^3 voxels), bricks in Morton order and voxels
//! within a brick in Morton order, so the stream is globally Morton-sorted and goes straight
//! into the streaming packer: no pointer tree, no dense grid, memory bounded by the output. Bricks of a
//! batch are evaluated in parallel (rayon) while the packer takes the batch before (a channel of
//! two batches between them). Each brick samples its field with a one-voxel apron so colours can
//! use the field's gradient (the surface's slope); the Perlin scene samples its noise over the
//! brick's grid (`grid_noise.rs`: the `noise` crate's values, bit for bit, a few times
//! faster), so the scenes are what they were.

use crate::grid_noise::GridPerlin;
use crate::{Budget, Form, Scene, SceneError};
use glam::{UVec3, Vec3};
use noise::{NoiseFn, Perlin};
use rayon::prelude::*;
use svo::format::{decode_voxel, encode_voxel};
use svo::{PackedOctree, Voxel, morton};

/// Largest side a procedural scene may have (2048^3 is already billions of voxel slots).
pub const MAX_PROCEDURAL_SIZE: u32 = 2048;
/// Side of a generation brick.
const BRICK: u32 = 64;
/// `morton::encode(x, 0, 0)` of every coordinate in a brick: a slot's code within its brick
/// is `SPREAD[x] | SPREAD[y] << 1 | SPREAD[z] << 2`.
static SPREAD: std::sync::LazyLock<[usize; BRICK as usize]> =
    std::sync::LazyLock::new(|| std::array::from_fn(|x| morton::encode(x as u32, 0, 0) as usize));

/// Bricks evaluated per parallel batch.
const BATCH: usize = 64;

/// Generates and packs a scene of the given extent: a voxel wherever `field` (sampled at voxel
/// centres) is positive, coloured by `paint` from the brick's sampled field a row at a time.
fn generate<F, P>(
    name: String,
    extent: UVec3,
    budget: &Budget,
    form: Form,
    field: F,
    paint: P,
) -> Result<Scene, SceneError>
where
    F: Field,
    P: Paint,
{
    let depth = crate::depth_for(extent).ok_or_else(|| SceneError::BadSpec(format!("{name} is too large")))?;
    let side = 1u32 << depth;
    let b = BRICK.min(side);
    let per_axis = u64::from(side / b);
    let bricks: Vec<u64> = (0..per_axis.pow(3))
        .filter(|&c| {
            let o = UVec3::from(morton::decode(c)) * b;
            o.x < extent.x && o.y < extent.y && o.z < extent.z
        })
        .collect();
    let shift = 3 * b.trailing_zeros();
    // A brick's slots in Morton order (codes relative to the brick) into `scratch.cells`, each
    // a voxel cell of the packed format or 0; returns how many are solid. The brick's colours are
    // painted row by row (x fastest, as the field is sampled and as rows vectorise), each
    // written to its slot's place in Morton order.
    let fill = |c: u64, scratch: &mut Scratch| -> usize {
        let origin = UVec3::from(morton::decode(c)) * b;
        let sampled = Apron::sample(origin, b, &field, std::mem::take(&mut scratch.apron));
        let n = b as usize;
        let spread = &*SPREAD;
        // The row's length inside the extent.
        let inside = (extent.x - origin.x).min(b) as usize;
        let cells = &mut scratch.cells;
        cells.clear();
        cells.resize(n * n * n, 0);
        let mut solid = vec![false; n];
        let mut colours = vec![0u32; n];
        let mut count = 0;
        for z in 0..n.min((extent.z - origin.z) as usize) {
            for y in 0..n.min((extent.y - origin.y) as usize) {
                let mut any = false;
                for (x, s) in solid.iter_mut().enumerate() {
                    *s = x < inside && sampled.at(x + 1, y + 1, z + 1) > 0.0;
                    any |= *s;
                }
                if !any {
                    continue;
                }
                paint.row(&sampled, origin, [y, z], &solid, &mut colours);
                let row = spread[y] << 1 | spread[z] << 2;
                for ((&colour, &s), &at) in colours.iter().zip(&solid).zip(spread) {
                    cells[row | at] = if s { colour | VOXEL } else { 0 };
                    count += usize::from(s);
                }
            }
        }
        scratch.apron = sampled.v;
        count
    };
    let opts = budget.pack_options();
    let k = b.trailing_zeros();
    // The packer takes bricks in order on this thread while the next batches are evaluated on
    // the pool: a thread sends evaluated batches through a channel of two (which bounds what is
    // in flight) and stops when the packer stops taking them. For the plain form each brick is
    // also packed on the pool from its dense slots (`PackedOctree::subtree_of_cells`) and only
    // stitched here; the shared form hash-conses on this thread as the voxels arrive.
    let built = std::thread::scope(|s| {
        let batches = bricks.chunks(BATCH);
        match form {
            Form::Plain => {
                let (send, receive) = std::sync::mpsc::sync_channel(2);
                s.spawn(move || {
                    for batch in batches {
                        let packed: Vec<Result<Option<(u64, svo::Subtree)>, svo::SvoError>> = batch
                            .par_iter()
                            .map_init(Scratch::default, |scratch, &c| {
                                if fill(c, scratch) == 0 {
                                    return Ok(None);
                                }
                                Ok(PackedOctree::subtree_of_cells(k, &scratch.cells, opts)?.map(|t| (c, t)))
                            })
                            .collect();
                        if send.send(packed).is_err() {
                            break;
                        }
                    }
                });
                // The first error stops the stream and is the build's.
                let stream = receive.into_iter().flatten().filter_map(Result::transpose);
                PackedOctree::try_from_subtrees(depth, k, stream, opts)
            }
            Form::Shared => {
                let (send, receive) = std::sync::mpsc::sync_channel(2);
                s.spawn(move || {
                    for batch in batches {
                        let batch: Vec<(u64, Vec<(u64, Voxel)>)> = batch
                            .par_iter()
                            .map_init(Scratch::default, |scratch, &c| {
                                let count = fill(c, scratch);
                                let mut out = Vec::with_capacity(count);
                                out.extend(solid_voxels(&scratch.cells));
                                (c, out)
                            })
                            .collect();
                        if send.send(batch).is_err() {
                            break;
                        }
                    }
                });
                let stream = receive
                    .into_iter()
                    .flatten()
                    .flat_map(|(c, voxels)| voxels.into_iter().map(move |(local, v)| ((c << shift) | local, v)));
                PackedOctree::from_morton_sorted_shared(depth, stream, opts)
            }
        }
    });
    let octree = built.map_err(|e| match e {
        svo::SvoError::OverBudget { .. } => SceneError::BadSpec(format!(
            "{name}: {e} (--max-memory sets the budget; the default is 3/4 of the available memory)"
        )),
        e => e.into(),
    })?;
    Ok(Scene { name, octree, extent, materials: crate::MaterialTable::default() })
}

/// The solid slots of a brick's cells, as (code in the brick, voxel).
fn solid_voxels(cells: &[u32]) -> impl Iterator<Item = (u64, Voxel)> + '_ {
    cells.iter().enumerate().filter(|&(_, &cell)| cell != 0).map(|(local, &cell)| (local as u64, decode_voxel(cell)))
}

/// A brick's working space, kept from brick to brick on a thread.
#[derive(Default)]
struct Scratch {
    /// The sampled field's values ([`Apron`]).
    apron: Vec<f32>,
    /// The brick's slots in Morton order.
    cells: Vec<u32>,
}

/// A voxel cell of material 0 and colour 0: a solid slot of a brick is this with its colour.
const VOXEL: u32 = encode_voxel(Voxel { color: [0, 0, 0], material: 0 });

/// How a generator colours its voxels, a row of a brick at a time.
trait Paint: Sync {
    /// Colours of the voxels `origin + (x, y, z)` (`[y, z]` given) into `out[x]` as a packed
    /// voxel cell holds them (`r << 16 | g << 8 | b`, [`pack`]), wherever `solid[x]`; the other
    /// entries are left to be cleared.
    fn row(&self, field: &Apron, origin: UVec3, yz: [usize; 2], solid: &[bool], out: &mut [u32]);
}

/// Paint given voxel by voxel: the brick's field, the voxel's index in the brick, its position.
struct PerVoxel<C>(C);

impl<C: Fn(&Apron, [usize; 3], UVec3) -> Vec3 + Sync> Paint for PerVoxel<C> {
    fn row(&self, field: &Apron, origin: UVec3, [y, z]: [usize; 2], solid: &[bool], out: &mut [u32]) {
        for (x, (o, &s)) in out.iter_mut().zip(solid).enumerate() {
            if s {
                let p = origin + UVec3::new(x as u32, y as u32, z as u32);
                *o = pack(to_voxel((self.0)(field, [x, y, z], p), 0).color);
            }
        }
    }
}

/// The Perlin scene's paint: by height and slope (the density's gradient), with a per-voxel
/// jitter; every voxel of a row at once, branch-free (eight at a time in AVX2 where the CPU
/// has it).
struct PerlinPaint {
    size: u32,
}

impl Paint for PerlinPaint {
    fn row(&self, field: &Apron, origin: UVec3, yz: [usize; 2], _: &[bool], out: &mut [u32]) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked above).
            return unsafe { self.row_avx2(field, origin, yz, out) };
        }
        self.row_of(field, origin, yz, out)
    }
}

impl PerlinPaint {
    /// [`Self::row_of`] eight voxels at a time: the same operations on the same values in the
    /// same order, so the same bytes (rows shorter than eight go the scalar way). The colour's
    /// height terms are the row's; per voxel remain the slope, its mix with rock and the jitter.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn row_avx2(&self, field: &Apron, origin: UVec3, [y, z]: [usize; 2], out: &mut [u32]) {
        use std::arch::x86_64::*;
        let len = out.len();
        if len < 8 {
            return self.row_of(field, origin, [y, z], out);
        }
        let Around { mid, south, north, below, above, height, py, pz } = self.around(field, origin, [y, z], len);
        let (top, rock) = (landscape_by_height(height), Vec3::new(0.50, 0.46, 0.42));
        let towards_rock = rock - top;
        let splat = _mm256_set1_ps;
        let (half, one, zero, inf) = (splat(0.5), splat(1.0), splat(0.0), splat(f32::INFINITY));
        let abs = _mm256_castsi256_ps(_mm256_set1_epi32(0x7fff_ffff));
        // The jitter's hash of (x, py, pz) less its x term, which the lanes add.
        let hyz = _mm256_set1_epi32((py.wrapping_mul(0xd816_3841) ^ pz.wrapping_mul(0xcb1a_b31f)) as i32);
        let lanes = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
        let at = |x: usize| {
            // SAFETY: x + 8 <= len, and the rows hold len + 2 values.
            let load = |r: &[f32], k: usize| unsafe { _mm256_loadu_ps(r.as_ptr().add(x + k)) };
            let gx = _mm256_mul_ps(_mm256_sub_ps(load(mid, 2), load(mid, 0)), half);
            let gy = _mm256_mul_ps(_mm256_sub_ps(load(north, 1), load(south, 1)), half);
            let gz = _mm256_mul_ps(_mm256_sub_ps(load(above, 1), load(below, 1)), half);
            // |d.z| / |d| for d = -g: the squares and |d.z| are g's.
            let dot = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(gx, gx), _mm256_mul_ps(gy, gy)), _mm256_mul_ps(gz, gz));
            let rcp = _mm256_div_ps(one, _mm256_sqrt_ps(dot));
            let finite = _mm256_cmp_ps::<_CMP_LT_OQ>(rcp, inf);
            let nz = _mm256_blendv_ps(one, _mm256_mul_ps(_mm256_and_ps(gz, abs), rcp), finite);
            let slope = _mm256_sub_ps(one, nz);
            let t = _mm256_mul_ps(_mm256_sub_ps(slope, splat(0.45)), splat(4.0));
            let t = _mm256_min_ps(_mm256_max_ps(t, zero), one);
            // jitter(origin.x + x + lane, py, pz)
            let px = _mm256_add_epi32(_mm256_set1_epi32((origin.x + x as u32) as i32), lanes);
            let mut h = _mm256_xor_si256(_mm256_mullo_epi32(px, _mm256_set1_epi32(0x8da6_b343_u32 as i32)), hyz);
            h = _mm256_xor_si256(h, _mm256_srli_epi32::<13>(h));
            h = _mm256_mullo_epi32(h, _mm256_set1_epi32(0x5bd1_e995));
            h = _mm256_xor_si256(h, _mm256_srli_epi32::<15>(h));
            let low = _mm256_cvtepi32_ps(_mm256_and_si256(h, _mm256_set1_epi32(0xffff)));
            let j = _mm256_sub_ps(_mm256_div_ps(low, splat(65535.0)), half);
            let shade = _mm256_add_ps(one, _mm256_mul_ps(splat(0.12), j));
            let byte = |a: f32, d: f32| {
                let c = _mm256_mul_ps(_mm256_add_ps(splat(a), _mm256_mul_ps(splat(d), t)), shade);
                let c = _mm256_mul_ps(_mm256_min_ps(_mm256_max_ps(c, zero), one), splat(255.0));
                // round_byte
                let i = _mm256_cvttps_epi32(c);
                let up = _mm256_cmp_ps::<_CMP_GE_OQ>(_mm256_sub_ps(c, _mm256_cvtepi32_ps(i)), half);
                _mm256_sub_epi32(i, _mm256_castps_si256(up))
            };
            let (r, g, b) = (byte(top.x, towards_rock.x), byte(top.y, towards_rock.y), byte(top.z, towards_rock.z));
            let rgb = _mm256_or_si256(_mm256_slli_epi32::<16>(r), _mm256_or_si256(_mm256_slli_epi32::<8>(g), b));
            // SAFETY: as the loads.
            unsafe { _mm256_storeu_si256(out.as_mut_ptr().add(x).cast(), rgb) };
        };
        crate::grid_noise::each_vector(0, len, 8, at);
    }

    /// What row `[y, z]` of the brick at `origin` reads to colour `len` voxels.
    fn around<'a>(&self, field: &'a Apron, origin: UVec3, [y, z]: [usize; 2], len: usize) -> Around<'a> {
        let n = field.n;
        let row = |dy: usize, dz: usize| &field.v[((z + dz) * n + y + dy) * n..][..len + 2];
        Around {
            mid: row(1, 1),
            south: row(0, 1),
            north: row(2, 1),
            below: row(1, 0),
            above: row(1, 2),
            height: (origin.z + z as u32) as f32 / self.size as f32,
            py: origin.y + y as u32,
            pz: origin.z + z as u32,
        }
    }

    /// The row's colours voxel by voxel.
    fn row_of(&self, field: &Apron, origin: UVec3, yz: [usize; 2], out: &mut [u32]) {
        let Around { mid, south, north, below, above, height, py, pz } = self.around(field, origin, yz, out.len());
        for (x, o) in out.iter_mut().enumerate() {
            // Apron::gradient, negated and normalised as `normalize_or(Vec3::Z)` does, of
            // which the slope needs z alone.
            let g = Vec3::new(mid[x + 2] - mid[x], north[x + 1] - south[x + 1], above[x + 1] - below[x + 1]) * 0.5;
            let d = -g;
            let rcp = 1.0 / d.dot(d).sqrt();
            let nz = if rcp.is_finite() && rcp > 0.0 { d.z * rcp } else { 1.0 };
            let c = landscape_color(height, 1.0 - nz.abs(), jitter(UVec3::new(origin.x + x as u32, py, pz)));
            *o = pack(to_voxel(c, 0).color);
        }
    }
}

/// The field around a row of voxels, as [`PerlinPaint`] reads it: the row's own apron row and
/// its four neighbours (each from the apron's x = 0, two longer than the row), its height in the
/// scene (0 to 1) and its voxels' y and z.
struct Around<'a> {
    mid: &'a [f32],
    south: &'a [f32],
    north: &'a [f32],
    below: &'a [f32],
    above: &'a [f32],
    height: f32,
    py: u32,
    pz: u32,
}

/// A colour's bytes as a voxel cell holds them.
fn pack(color: [u8; 3]) -> u32 {
    Voxel { color, material: 0 }.rgb24()
}

/// A scalar field sampled over grids of points (per-axis coordinates), as a brick samples it.
trait Field: Sync {
    /// The field at every `(xs[i], ys[j], zs[k])`, into `out[(k * ys.len() + j) * xs.len() + i]`.
    fn grid(&self, xs: &[f32], ys: &[f32], zs: &[f32], out: &mut [f32]);
}

/// A field given point by point.
struct Pointwise<F>(F);

impl<F: Fn(Vec3) -> f32 + Sync> Field for Pointwise<F> {
    fn grid(&self, xs: &[f32], ys: &[f32], zs: &[f32], out: &mut [f32]) {
        let mut at = 0;
        for &z in zs {
            for &y in ys {
                for &x in xs {
                    out[at] = (self.0)(Vec3::new(x, y, z));
                    at += 1;
                }
            }
        }
    }
}

/// The Perlin scene's density: two octaves of noise at `freq` per voxel, less a threshold.
struct PerlinDensity {
    noise: GridPerlin,
    freq: f64,
}

impl PerlinDensity {
    /// At one point (what [`Field::grid`] gives at every point of a grid).
    #[cfg(test)]
    fn at(&self, p: Vec3) -> f32 {
        let q = [p.x as f64 * self.freq, p.y as f64 * self.freq, p.z as f64 * self.freq];
        let q2 = q.map(|c| c * 2.13 + 17.0);
        (self.noise.get(q) + 0.5 * self.noise.get(q2)) as f32 - 0.18
    }
}

impl Field for PerlinDensity {
    fn grid(&self, xs: &[f32], ys: &[f32], zs: &[f32], out: &mut [f32]) {
        let q = |v: &[f32]| -> Vec<f64> { v.iter().map(|&c| c as f64 * self.freq).collect() };
        let (qx, qy, qz) = (q(xs), q(ys), q(zs));
        let q2 = |v: &[f64]| -> Vec<f64> { v.iter().map(|&c| c * 2.13 + 17.0).collect() };
        thread_local! {
            /// The two octaves' values, kept from grid to grid on a thread (every one is
            /// written before it is read).
            static OCTAVES: std::cell::RefCell<[Vec<f64>; 2]> = const { std::cell::RefCell::new([Vec::new(), Vec::new()]) };
        }
        OCTAVES.with_borrow_mut(|[first, second]| {
            first.resize(out.len(), 0.0);
            second.resize(out.len(), 0.0);
            self.noise.grid(&qx, &qy, &qz, first);
            self.noise.grid(&q2(&qx), &q2(&qy), &q2(&qz), second);
            for ((o, &a), &b) in out.iter_mut().zip(first.iter()).zip(second.iter()) {
                *o = (a + 0.5 * b) as f32 - 0.18;
            }
        });
    }
}

/// Samples `f` on the brick at `origin` with a one-voxel apron: index `(x+1, y+1, z+1)` holds
/// voxel `origin + (x, y, z)`'s centre.
struct Apron {
    n: usize,
    v: Vec<f32>,
}

impl Apron {
    /// Samples into `v` (its contents are dropped, its allocation kept).
    fn sample(origin: UVec3, side: u32, f: &impl Field, mut v: Vec<f32>) -> Self {
        let n = side as usize + 2;
        let axis = |o: u32| -> Vec<f32> { (0..n).map(|i| (o as f32 + i as f32) - 0.5).collect() };
        // Every value is written by the field.
        v.resize(n * n * n, 0.0);
        f.grid(&axis(origin.x), &axis(origin.y), &axis(origin.z), &mut v);
        Apron { n, v }
    }

    fn at(&self, x: usize, y: usize, z: usize) -> f32 {
        self.v[(z * self.n + y) * self.n + x]
    }
}

/// A small per-voxel hash for colour variation.
fn jitter(p: UVec3) -> f32 {
    let mut h = p.x.wrapping_mul(0x8da6_b343) ^ p.y.wrapping_mul(0xd816_3841) ^ p.z.wrapping_mul(0xcb1a_b31f);
    h ^= h >> 13;
    h = h.wrapping_mul(0x5bd1_e995);
    h ^= h >> 15;
    (h & 0xffff) as f32 / 65535.0 - 0.5
}

fn mix(a: Vec3, b: Vec3, t: f32) -> Vec3 {
    a + (b - a) * t.clamp(0.0, 1.0)
}

fn to_voxel(c: Vec3, material: u8) -> Voxel {
    let c = c.clamp(Vec3::ZERO, Vec3::ONE) * 255.0;
    Voxel { color: [round_byte(c.x), round_byte(c.y), round_byte(c.z)], material }
}

/// `x.round() as u8` for `x` in `[0, 255]` (or NaN, which gives 0 as the cast does), without
/// the library call `round` is on x86-64 without SSE4.1: `x - trunc(x)` is exact there. The
/// truncation goes through `i32`, which is the same there and one instruction (also in a
/// vector), where a saturating cast to `u8` is several.
fn round_byte(x: f32) -> u8 {
    let t = x as i32;
    (t + i32::from(x - t as f32 >= 0.5)) as u8
}

/// Colour by height (0 bottom .. 1 top) and slope (0 flat .. 1 vertical): sand, grass, rock, snow.
fn landscape_color(height: f32, slope: f32, j: f32) -> Vec3 {
    let rock = Vec3::new(0.50, 0.46, 0.42);
    let c = mix(landscape_by_height(height), rock, (slope - 0.45) * 4.0);
    c * (1.0 + 0.12 * j)
}

/// [`landscape_color`]'s colour before slope and jitter: sand, grass, dry grass, snow.
fn landscape_by_height(height: f32) -> Vec3 {
    let sand = Vec3::new(0.86, 0.78, 0.55);
    let grass = Vec3::new(0.30, 0.55, 0.20);
    let dry = Vec3::new(0.55, 0.60, 0.28);
    let snow = Vec3::new(0.95, 0.96, 0.98);
    let c = mix(sand, grass, (height - 0.12) * 12.0);
    let c = mix(c, dry, (height - 0.45) * 5.0);
    mix(c, snow, (height - 0.78) * 10.0)
}

/// The design's test scene: 3D Perlin noise sampled on an `size^3` grid, a voxel wherever the
/// (two-octave) density passes a threshold; coloured by height and slope.
pub fn perlin(size: u32, seed: u32) -> Result<Scene, SceneError> {
    perlin_within(size, seed, &Budget::machine_default())
}

/// [`perlin`], packed within `budget`.
pub fn perlin_within(size: u32, seed: u32, budget: &Budget) -> Result<Scene, SceneError> {
    perlin_in_form(size, seed, budget, Form::Plain)
}

/// [`perlin`], packed within `budget` straight into `form`.
pub fn perlin_in_form(size: u32, seed: u32, budget: &Budget, form: Form) -> Result<Scene, SceneError> {
    // A fixed number of features across the grid, whatever its resolution.
    let density = PerlinDensity { noise: GridPerlin::new(seed), freq: 3.0 / size as f64 };
    perlin_of(size, seed, budget, form, density)
}

/// The Perlin scene of `density`.
fn perlin_of(size: u32, seed: u32, budget: &Budget, form: Form, density: impl Field) -> Result<Scene, SceneError> {
    let extent = UVec3::splat(size);
    // The surface normal points down the density gradient.
    generate(format!("perlin:{size}:{seed}"), extent, budget, form, density, PerlinPaint { size })
}

/// Largest side of [`room`].
pub const MAX_ROOM_SIZE: u32 = 256;

/// A room of side `size` (8 to [`MAX_ROOM_SIZE`]) for global illumination: open at the front
/// (-y), a red wall at x = 0 and a green one at x = size - 1, white floor, ceiling and back; an
/// emissive panel in the ceiling, a glass block on the left and a fuzzy metal block on the
/// right. The camera that looks into it is [`room_camera`]. Its proportions are fixed: at
/// every size the same room, sampled finer.
pub fn room(size: u32, budget: &Budget) -> Result<Scene, SceneError> {
    if !(8..=MAX_ROOM_SIZE).contains(&size) {
        return Err(SceneError::BadSpec(format!("room:N expects a size N from 8 to {MAX_ROOM_SIZE}, got {size}")));
    }
    use crate::{Material, MaterialTable, Surface};
    let mut table = MaterialTable::default();
    let mut intern = |m| table.intern(m).expect("three materials fit");
    let lamp = intern(Material { surface: Surface::Diffuse, emission: 6.0 });
    let glass =
        intern(Material { surface: Surface::Glass { ior: 1.5, roughness: 0.05, transparency: 0.9 }, emission: 0.0 });
    let metal = intern(Material { surface: Surface::Metal { roughness: 0.3, metalness: 1.0 }, emission: 0.0 });
    let n = size;
    let last = n - 1;
    // A range given on the 32-voxel room, at this size.
    let span = |a: u32, b: u32, c: u32| (a * n / 32..b * n / 32).contains(&c);
    let mut voxels = Vec::new();
    for z in 0..n {
        for y in 0..n {
            for x in 0..n {
                let wall = x == 0 || x == last || y == last || z == 0 || z == last;
                let (color, material) = if z == last && span(12, 20, x) && span(12, 20, y) {
                    ([255, 240, 220], lamp)
                } else if span(5, 13, x) && span(13, 21, y) && z > 0 && span(0, 10, z) {
                    ([170, 230, 255], glass)
                } else if span(18, 27, x) && span(8, 16, y) && z > 0 && span(0, 7, z) {
                    ([230, 190, 120], metal)
                } else if wall {
                    match x {
                        0 => ([200, 40, 40], 0),
                        _ if x == last => ([40, 200, 60], 0),
                        _ => ([210, 210, 205], 0),
                    }
                } else {
                    continue;
                };
                voxels.push(([x, y, z], Voxel { color, material }));
            }
        }
    }
    let depth = crate::depth_for(UVec3::splat(n)).expect("rooms are small");
    let octree = PackedOctree::from_voxels(depth, voxels, budget.pack_options())?;
    Ok(Scene { name: format!("room:{n}"), octree, extent: UVec3::splat(n), materials: table })
}

/// The camera that looks into [`room`] of side `size` through its open front.
pub fn room_camera(size: u32) -> crate::Camera {
    let s = size as f32 / 32.0;
    crate::Camera {
        eye: Vec3::new(16.0, -20.0, 15.0) * s,
        target: Vec3::new(16.0, 16.0, 11.0) * s,
        up: Vec3::Z,
        fov_deg: 50.0,
    }
}

/// A terrain: a two-octave Perlin height field over `size x size`, at most `size/2` high, with
/// caves carved by 3D noise; grass, rock and snow on top, dirt and stone below.
pub fn terrain(size: u32, seed: u32) -> Result<Scene, SceneError> {
    terrain_within(size, seed, &Budget::machine_default())
}

/// [`terrain`], packed within `budget`.
pub fn terrain_within(size: u32, seed: u32, budget: &Budget) -> Result<Scene, SceneError> {
    terrain_in_form(size, seed, budget, Form::Plain)
}

/// [`terrain`], packed within `budget` straight into `form`.
pub fn terrain_in_form(size: u32, seed: u32, budget: &Budget, form: Form) -> Result<Scene, SceneError> {
    let height_noise = Perlin::new(seed);
    let cave_noise = Perlin::new(seed.wrapping_add(101));
    let f = 2.5 / size as f64;
    let top = (size / 2).max(1);
    let height = move |x: f32, y: f32| -> f32 {
        let q = [x as f64 * f, y as f64 * f];
        let h = height_noise.get(q) + 0.45 * height_noise.get([q[0] * 2.7 + 5.0, q[1] * 2.7 - 3.0]);
        (top as f32 * (0.42 + 0.38 * h as f32).min(1.0)).max(1.0)
    };
    let fc = 6.0 / size as f64;
    let cave = move |p: Vec3| -> f32 {
        let q = [p.x as f64 * fc, p.y as f64 * fc, p.z as f64 * fc * 1.6];
        cave_noise.get(q).abs() as f32
    };
    let extent = UVec3::new(size, size, top);
    // Solid where below the height field and outside a cave; positive is solid.
    let solid = |p: Vec3| {
        let h = height(p.x, p.y) - p.z;
        if h > 3.0 && p.z > 1.0 && cave(p) < 0.07 { -1.0 } else { h }
    };
    let paint = PerVoxel(move |_: &Apron, _, p: UVec3| {
        let c = p.as_vec3() + Vec3::splat(0.5);
        let h = height(c.x, c.y);
        let depth_below = h - c.z;
        let j = jitter(p);
        if depth_below < 1.5 {
            let gx = height(c.x + 1.0, c.y) - height(c.x - 1.0, c.y);
            let gy = height(c.x, c.y + 1.0) - height(c.x, c.y - 1.0);
            let slope = 1.0 - 1.0 / (1.0 + 0.25 * (gx * gx + gy * gy)).sqrt();
            landscape_color(c.z / top as f32, slope, j)
        } else if depth_below < 5.0 {
            Vec3::new(0.45, 0.32, 0.20) * (1.0 + 0.15 * j)
        } else {
            Vec3::new(0.42, 0.41, 0.43) * (1.0 + 0.2 * j)
        }
    });
    generate(format!("terrain:{size}:{seed}"), extent, budget, form, Pointwise(solid), paint)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The grid sampler gives the scene the noise crate gives point by point, bit for bit.
    #[test]
    fn grid_sampling_builds_the_pointwise_scene() {
        for (size, seed) in [(48u32, 3u32), (70, 11)] {
            let noise = Perlin::new(seed);
            let freq = 3.0 / size as f64;
            let pointwise = Pointwise(move |p: Vec3| -> f32 {
                let q = [p.x as f64 * freq, p.y as f64 * freq, p.z as f64 * freq];
                let q2 = q.map(|c| c * 2.13 + 17.0);
                (noise.get(q) + 0.5 * noise.get(q2)) as f32 - 0.18
            });
            let grid = PerlinDensity { noise: GridPerlin::new(seed), freq };
            for p in [Vec3::new(-0.5, -0.5, -0.5), Vec3::new(10.5, 3.5, 47.5), Vec3::new(33.5, 0.5, 16.5)] {
                assert_eq!(grid.at(p).to_bits(), (pointwise.0)(p).to_bits());
            }
            let budget = Budget::unlimited();
            let a = perlin_of(size, seed, &budget, Form::Plain, pointwise).unwrap();
            let b = perlin(size, seed).unwrap();
            assert_eq!(a.octree, b.octree, "perlin:{size}:{seed}");
        }
    }

    /// The Perlin paint's rows (eight voxels at a time where the CPU has AVX2) are its voxel by
    /// voxel colours: on noise, on flat stretches (no gradient, so the normal's fallback), at
    /// every height band and on rows shorter than a vector.
    #[test]
    fn perlin_paint_rows_are_its_voxels() {
        let mut h = 0x9e37_79b9u32;
        let mut next = move || {
            h ^= h << 13;
            h ^= h >> 17;
            h ^= h << 5;
            h
        };
        for side in [64usize, 16, 8, 4] {
            let n = side + 2;
            let mut v: Vec<f32> = (0..n * n * n).map(|_| (next() % 2001) as f32 / 1000.0 - 1.0).collect();
            // A flat stretch: the same value around a run of voxels of one row.
            for z in 1..4 {
                for y in 1..4 {
                    v[(z * n + y) * n..][..n].fill(0.25);
                }
            }
            let field = Apron { n, v };
            let paint = PerlinPaint { size: 4 * side as u32 };
            for (z, y) in [(0, 0), (1, 1), (side - 1, side / 2), (side / 3, side - 1)] {
                for origin in [UVec3::ZERO, UVec3::new(64, 128, side as u32 * 2), UVec3::new(7, 3, 3 * side as u32)] {
                    let mut rows = vec![0u32; side];
                    paint.row(&field, origin, [y, z], &vec![true; side], &mut rows);
                    let mut one_by_one = vec![0u32; side];
                    paint.row_of(&field, origin, [y, z], &mut one_by_one);
                    assert_eq!(rows, one_by_one, "side {side}, row ({y}, {z}), origin {origin}");
                }
            }
        }
    }

    /// Every float from 0 to 255 (and NaN) rounds as `round` does.
    #[test]
    fn round_byte_is_round() {
        let mut x = 0.0f32;
        while x <= 255.0 {
            assert_eq!(round_byte(x), x.round() as u8, "{x}");
            x = f32::from_bits(x.to_bits() + 1).max(x + 1e-4);
        }
        for x in [0.5, 1.5, 254.5, 255.0, 0.499_999_97, 127.499_99, 127.5] {
            assert_eq!(round_byte(x), x.round() as u8, "{x}");
        }
        assert_eq!(round_byte(f32::NAN), 0);
    }

    #[test]
    fn perlin_is_seeded_and_deterministic() {
        let a = perlin(48, 3).unwrap();
        let b = perlin(48, 3).unwrap();
        let c = perlin(48, 4).unwrap();
        assert_eq!(a.octree, b.octree);
        assert_ne!(a.octree, c.octree);
        let n = a.octree.voxel_count();
        let cells = 48u64.pow(3);
        assert!(n > cells / 10 && n < cells * 6 / 10, "solid fraction {n}/{cells}");
        assert_eq!(a.extent, UVec3::splat(48));
        assert_eq!(a.octree.depth(), 6);
    }

    #[test]
    fn voxels_stay_inside_the_extent() {
        let t = terrain(40, 1).unwrap();
        assert_eq!(t.extent, UVec3::new(40, 40, 20));
        for z in 0..64 {
            for y in 0..64 {
                for x in 0..64 {
                    if x >= 40 || y >= 40 || z >= 20 {
                        assert_eq!(t.octree.get(x, y, z), None);
                    }
                }
            }
        }
        // The ground floor is solid everywhere (caves stop above it).
        for y in 0..40 {
            for x in 0..40 {
                assert!(t.octree.get(x, y, 0).is_some());
            }
        }
    }

    #[test]
    fn generation_matches_a_pointer_tree_of_the_same_voxels() {
        let s = perlin(32, 9).unwrap();
        let mut tree = svo::Octree::new(s.octree.depth()).unwrap();
        for z in 0..32 {
            for y in 0..32 {
                for x in 0..32 {
                    if let Some(v) = s.octree.get(x, y, z) {
                        tree.insert(x, y, z, v).unwrap();
                    }
                }
            }
        }
        assert_eq!(PackedOctree::from_octree(&tree).unwrap(), s.octree);
    }
}
