//! 3D Perlin noise bit for bit as `noise::Perlin` (0.9) computes it, evaluated over a grid of
//! points: the generators sample whole bricks, and on a grid the per-axis part of the work (the
//! lattice corner, the offsets, the quintic curve) is done once per coordinate instead of once
//! per point, and the eight corner hashes once per lattice cell. Every floating-point operation
//! on a point is the crate's, in the crate's order, so the values (and the scenes) are the same;
//! a test holds them equal.

use noise::permutationtable::{NoiseHasher, PermutationTable};

/// The crate's scale of the unscaled result, 2/sqrt(3).
const SCALE_FACTOR: f64 = 1.154_700_538_379_251_5;

/// Perlin noise with `noise::Perlin::new(seed)`'s permutation.
#[derive(Clone)]
pub(crate) struct GridPerlin {
    perm: [u8; 256],
}

/// One coordinate's share of the work: its lattice corner, its offset in the cell from the lower
/// and the upper corner, and its curve.
#[derive(Clone, Copy, Debug)]
struct Axis {
    corner: isize,
    near: f64,
    far: f64,
    curve: f64,
    one_minus: f64,
}

impl Axis {
    fn new(x: f64) -> Self {
        // The crate's `floor_to_isize`: truncation, one less at and below zero.
        let corner = if x <= 0.0 { x as isize - 1 } else { x as isize };
        let d = x - corner as f64;
        let c = d.clamp(0.0, 1.0);
        let curve = c * c * c * (c * (c * 6.0 - 15.0) + 10.0);
        Axis { corner, near: d - 0.0, far: d - 1.0, curve, one_minus: 1.0 - curve }
    }
}

/// The crate's gradient of each hash (its low four bits) along a row: whether it uses x, x's
/// sign, and which of `[y, -y, z, -z, y + z, -y + z, y - z, -y - z]` is its constant part.
const GRADIENTS: [(bool, f64, u8); 16] = [
    (true, 1.0, 0),
    (true, -1.0, 0),
    (true, 1.0, 1),
    (true, -1.0, 1),
    (true, 1.0, 2),
    (true, -1.0, 2),
    (true, 1.0, 3),
    (true, -1.0, 3),
    (false, 0.0, 4),
    (false, 0.0, 5),
    (false, 0.0, 6),
    (false, 0.0, 7),
    (true, 1.0, 0),
    (true, -1.0, 0),
    (false, 0.0, 5),
    (false, 0.0, 7),
];

/// One row's corner constants (see [`GridPerlin::grid`]) and its y and z curves.
struct Row {
    uses: [bool; 8],
    sign: [f64; 8],
    c: [f64; 8],
    cz: f64,
    oz: f64,
    cy: f64,
    oy: f64,
}

/// The x coordinates' parts, per point of the row.
#[cfg(target_arch = "x86_64")]
struct RowX<'a> {
    near: &'a [f64],
    far: &'a [f64],
    curve: &'a [f64],
    one_minus: &'a [f64],
}

/// Calls `at(k)` for the vectors of `width` points that cover `a..b` (which holds at least
/// `width`): from `a` on in steps of `width`, and where that leaves a remainder, once more for the
/// last `width` points, overlapping the vector before (the row kernels compute the same values
/// for the points done twice, so there is no scalar tail).
#[inline(always)]
pub(crate) fn each_vector(a: usize, b: usize, width: usize, mut at: impl FnMut(usize)) {
    debug_assert!(b - a >= width);
    let mut k = a;
    while k + width <= b {
        at(k);
        k += width;
    }
    if k < b {
        at(b - width);
    }
}

/// [`GridPerlin::grid`]'s row loop four points at a time: the same multiplications and
/// additions in the same order, so the same bits. Returns where the scalar loop goes on: `b`
/// when the run has four points or more, else `a`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn row_avx(row: &Row, xs: &RowX, a: usize, b: usize, out: &mut [f64]) -> usize {
    use std::arch::x86_64::*;
    assert!(
        b <= xs.near.len() && b <= xs.far.len() && b <= xs.curve.len() && b <= xs.one_minus.len() && b <= out.len()
    );
    let lerp =
        |p: __m256d, q: __m256d, t: __m256d, om: __m256d| _mm256_add_pd(_mm256_mul_pd(q, t), _mm256_mul_pd(p, om));
    let (cz, oz) = (_mm256_set1_pd(row.cz), _mm256_set1_pd(row.oz));
    let (cy, oy) = (_mm256_set1_pd(row.cy), _mm256_set1_pd(row.oy));
    let sign: [__m256d; 8] = std::array::from_fn(|i| _mm256_set1_pd(row.sign[i]));
    let c: [__m256d; 8] = std::array::from_fn(|i| _mm256_set1_pd(row.c[i]));
    let (scale, lo, hi) = (_mm256_set1_pd(SCALE_FACTOR), _mm256_set1_pd(-1.0), _mm256_set1_pd(1.0));
    let at = |k: usize| {
        // SAFETY: k + 4 <= b <= every slice's length (asserted above).
        let (xn, xf, cx, ox) = unsafe {
            (
                _mm256_loadu_pd(xs.near.as_ptr().add(k)),
                _mm256_loadu_pd(xs.far.as_ptr().add(k)),
                _mm256_loadu_pd(xs.curve.as_ptr().add(k)),
                _mm256_loadu_pd(xs.one_minus.as_ptr().add(k)),
            )
        };
        let g = |i: usize, x: __m256d| if row.uses[i] { _mm256_add_pd(_mm256_mul_pd(sign[i], x), c[i]) } else { c[i] };
        let (g000, g100, g010, g110) = (g(0, xn), g(1, xf), g(2, xn), g(3, xf));
        let (g001, g101, g011, g111) = (g(4, xn), g(5, xf), g(6, xn), g(7, xf));
        let result = _mm256_mul_pd(
            lerp(
                lerp(lerp(g000, g001, cz, oz), lerp(g010, g011, cz, oz), cy, oy),
                lerp(lerp(g100, g101, cz, oz), lerp(g110, g111, cz, oz), cy, oy),
                cx,
                ox,
            ),
            scale,
        );
        // clamp(-1, 1): no NaN reaches here, and min and max are exact.
        let clamped = _mm256_max_pd(_mm256_min_pd(result, hi), lo);
        // SAFETY: as the loads.
        unsafe { _mm256_storeu_pd(out.as_mut_ptr().add(k), clamped) };
    };
    if b - a < 4 {
        return a;
    }
    each_vector(a, b, 4, at);
    b
}

/// `linear` of the crate: `b * alpha + a * (1 - alpha)`, with `1 - alpha` given.
#[inline(always)]
fn lerp(a: f64, b: f64, alpha: f64, one_minus: f64) -> f64 {
    b * alpha + a * one_minus
}

impl GridPerlin {
    pub(crate) fn new(seed: u32) -> Self {
        let table = PermutationTable::new(seed);
        // A one-element hash is the table's entry itself.
        GridPerlin { perm: std::array::from_fn(|i| table.hash(&[i as isize]) as u8) }
    }

    /// The crate's hash of a lattice corner.
    fn hash(&self, x: isize, y: isize, z: isize) -> u8 {
        let a = self.perm[(x & 0xff) as usize] as usize ^ (y & 0xff) as usize;
        let b = self.perm[a] as usize ^ (z & 0xff) as usize;
        self.perm[b]
    }

    fn corners(&self, x: isize, y: isize, z: isize) -> [u8; 8] {
        std::array::from_fn(|i| self.hash(x + (i & 1) as isize, y + (i >> 1 & 1) as isize, z + (i >> 2 & 1) as isize))
    }

    /// The noise at one point, as `noise::Perlin::get`.
    #[cfg(test)]
    pub(crate) fn get(&self, p: [f64; 3]) -> f64 {
        let mut out = [0.0];
        self.grid(&[p[0]], &[p[1]], &[p[2]], &mut out);
        out[0]
    }

    /// The noise at every point `(xs[i], ys[j], zs[k])`, into `out[(k * ys.len() + j) * xs.len() + i]`.
    ///
    /// Along a row (fixed y and z) inside one lattice cell each corner's gradient is `±x + c`
    /// or a constant `c`, with `c` fixed for the row: the crate's `x + y` is `1 * x + y`, its
    /// `x - y` is `x + (-y)`, both exact in IEEE arithmetic, so the row loop does the crate's
    /// operations with no branch on the hash.
    pub(crate) fn grid(&self, xs: &[f64], ys: &[f64], zs: &[f64], out: &mut [f64]) {
        assert_eq!(out.len(), xs.len() * ys.len() * zs.len(), "one output per point");
        let ax: Vec<Axis> = xs.iter().map(|&x| Axis::new(x)).collect();
        let ay: Vec<Axis> = ys.iter().map(|&y| Axis::new(y)).collect();
        let az: Vec<Axis> = zs.iter().map(|&z| Axis::new(z)).collect();
        // The x coordinates as arrays, and their runs of one lattice cell.
        let near: Vec<f64> = ax.iter().map(|a| a.near).collect();
        let far: Vec<f64> = ax.iter().map(|a| a.far).collect();
        let curve: Vec<f64> = ax.iter().map(|a| a.curve).collect();
        let one_minus: Vec<f64> = ax.iter().map(|a| a.one_minus).collect();
        let mut runs = Vec::new();
        let mut start = 0;
        for i in 1..=ax.len() {
            if i == ax.len() || ax[i].corner != ax[start].corner {
                runs.push((start, i, ax[start].corner));
                start = i;
            }
        }
        let mut cell = (isize::MIN, 0, 0);
        let mut h = [0u8; 8];
        let mut row = 0;
        for z in &az {
            for y in &ay {
                let out = &mut out[row..row + xs.len()];
                row += xs.len();
                for &(a, b, corner) in &runs {
                    if cell != (corner, y.corner, z.corner) {
                        cell = (corner, y.corner, z.corner);
                        h = self.corners(corner, y.corner, z.corner);
                    }
                    // Corner i: (uses x, its sign, the constant part), picked without a
                    // branch on the hash: the constant is one of eight sums of the corner's
                    // y and z offsets.
                    let mut uses = [true; 8];
                    let mut sign = [0.0f64; 8];
                    let mut c = [0.0f64; 8];
                    for i in 0..8 {
                        let yv = if i & 2 == 0 { y.near } else { y.far };
                        let zv = if i & 4 == 0 { z.near } else { z.far };
                        let sums = [yv, -yv, zv, -zv, yv + zv, -yv + zv, yv - zv, -yv - zv];
                        let (u, s, k) = GRADIENTS[usize::from(h[i] & 0b1111)];
                        (uses[i], sign[i], c[i]) = (u, s, sums[usize::from(k)]);
                    }
                    let (cz, oz) = (z.curve, z.one_minus);
                    let (cy, oy) = (y.curve, y.one_minus);
                    let row = Row { uses, sign, c, cz, oz, cy, oy };
                    let mut a = a;
                    #[cfg(target_arch = "x86_64")]
                    if b - a >= 4 && std::arch::is_x86_feature_detected!("avx") {
                        let xs = RowX { near: &near, far: &far, curve: &curve, one_minus: &one_minus };
                        // SAFETY: the CPU has AVX (checked above); the kernel reads and writes
                        // only indices a..b of slices of the row's length.
                        a = unsafe { row_avx(&row, &xs, a, b, out) };
                    }
                    let Row { uses, sign, c, .. } = row;
                    for k in a..b {
                        let (xn, xf) = (near[k], far[k]);
                        let g = |i: usize, x: f64| {
                            let v = sign[i] * x + c[i];
                            if uses[i] { v } else { c[i] }
                        };
                        let (g000, g100, g010, g110) = (g(0, xn), g(1, xf), g(2, xn), g(3, xf));
                        let (g001, g101, g011, g111) = (g(4, xn), g(5, xf), g(6, xn), g(7, xf));
                        let result = lerp(
                            lerp(lerp(g000, g001, cz, oz), lerp(g010, g011, cz, oz), cy, oy),
                            lerp(lerp(g100, g101, cz, oz), lerp(g110, g111, cz, oz), cy, oy),
                            curve[k],
                            one_minus[k],
                        ) * SCALE_FACTOR;
                        out[k] = result.clamp(-1.0, 1.0);
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use noise::{NoiseFn, Perlin};

    /// Bit for bit the crate's values: at random points, at and around lattice points (where
    /// the crate's corner is not the floor), negative ones, and over grids.
    #[test]
    fn the_crate_s_values_exactly() {
        for seed in [0u32, 1, 7, 101, 0xdead_beef] {
            let ours = GridPerlin::new(seed);
            let theirs = Perlin::new(seed);
            let mut h = seed.wrapping_mul(0x9e37_79b9) as u64 | 1;
            let mut next = move || {
                h ^= h << 13;
                h ^= h >> 7;
                h ^= h << 17;
                (h >> 11) as f64 / (1u64 << 53) as f64
            };
            for _ in 0..20_000 {
                let p = [next() * 600.0 - 300.0, next() * 40.0 - 20.0, next() * 3.0];
                assert_eq!(ours.get(p).to_bits(), theirs.get(p).to_bits(), "seed {seed} at {p:?}");
            }
            for p in [[0.0, 0.0, 0.0], [-1.0, 2.0, -0.0], [1.0, -3.0, 255.0], [256.5, -256.5, 1e-300]] {
                assert_eq!(ours.get(p).to_bits(), theirs.get(p).to_bits(), "seed {seed} at {p:?}");
            }
            let xs: Vec<f64> = (0..23).map(|i| i as f64 * 0.137 - 1.0).collect();
            let ys: Vec<f64> = (0..5).map(|i| i as f64 * 0.61 + 0.01).collect();
            let zs: Vec<f64> = (0..7).map(|i| -(i as f64) * 0.3).collect();
            let mut out = vec![0.0; xs.len() * ys.len() * zs.len()];
            ours.grid(&xs, &ys, &zs, &mut out);
            let mut at = 0;
            for &z in &zs {
                for &y in &ys {
                    for &x in &xs {
                        assert_eq!(out[at].to_bits(), theirs.get([x, y, z]).to_bits());
                        at += 1;
                    }
                }
            }
        }
    }
}
