//! The edge-avoiding à-trous wavelet filter (Dammertz, Sewtz, Hanika and Lensch, 2010).
//!
//! Five passes of a 5x5 B3-spline kernel whose taps spread 1, 2, 4, 8, 16 pixels apart, each tap
//! weighted down where the guides differ: normal, depth (relative), albedo, and the filtered
//! signal itself. The signal's edge-stopping width follows the pixel's remaining noise, as in
//! SVGF (Schied et al. 2017) rather than the paper's fixed width: it is `sigma_color` times the
//! standard deviation of the pixel's mean luminance, halved every pass as the noise falls. The
//! signal is the radiance divided by the first-hit albedo, so textures are kept and only
//! lighting is smoothed; the albedo is multiplied back at the end.
//!
//! [`pass`] is the one pass both this filter and the spatiotemporal filter (`svgf.rs`) run. It
//! is written for speed: planes of floats with a border of [`PAD`] pixels whose guides weigh
//! nothing (so no tap is bounds-checked), eight pixels of a row at a time (vectorised by the
//! compiler, with AVX2 and FMA where the CPU has them), one exponential per tap (the four
//! edge-stopping terms summed in its exponent, by a polynomial [`exp_neg`] rather than libm),
//! a row per task.

use glam::Vec3;
use rayon::prelude::*;
use svo_core::color::luminance;
use svo_core::contract::ATROUS_OWN_VARIANCE_SPP;
use svo_core::{AtrousParams, Features};

const KERNEL: [f32; 5] = [1.0 / 16.0, 1.0 / 4.0, 3.0 / 8.0, 1.0 / 4.0, 1.0 / 16.0];
/// The 3x3 kernel (`Stops::taps` 3): the B1 spline, for the spatiotemporal filter, where
/// temporal accumulation has already done part of the smoothing.
const KERNEL3: [f32; 3] = [1.0 / 4.0, 1.0 / 2.0, 1.0 / 4.0];

/// The border around the planes, in pixels: twice the widest step (16), plus a chunk's overhang.
pub(crate) const PAD: usize = 40;
/// Pixels filtered together.
const LANES: usize = 8;

/// A `w x h` image stored with a border of [`PAD`] pixels on each side.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Layout {
    pub w: usize,
    pub h: usize,
}

impl Layout {
    /// Floats per row, border included.
    pub fn stride(&self) -> usize {
        self.w + 2 * PAD
    }
    /// Floats in a plane.
    pub fn len(&self) -> usize {
        self.stride() * (self.h + 2 * PAD)
    }
    /// Where pixel `(x, y)` is.
    pub fn at(&self, x: usize, y: usize) -> usize {
        (y + PAD) * self.stride() + x + PAD
    }
    /// A plane of `value` (border included).
    pub fn plane(&self, value: f32) -> Plane {
        Plane::new(self.len(), value)
    }
    /// A plane from a value per pixel, row-major; the border is 0.
    pub fn plane_of(&self, f: impl Fn(usize) -> f32 + Sync) -> Plane {
        let mut out = self.plane(0.0);
        self.fill(&mut out, f);
        out
    }
    /// Sets a plane's pixels (not its border) from a value per pixel, row-major.
    pub fn fill(&self, plane: &mut [f32], f: impl Fn(usize) -> f32 + Sync) {
        let stride = self.stride();
        plane.par_chunks_mut(stride).enumerate().skip(PAD).take(self.h).for_each(|(py, row)| {
            let y = py - PAD;
            for (x, v) in row[PAD..PAD + self.w].iter_mut().enumerate() {
                *v = f(y * self.w + x);
            }
        });
    }
    /// The pixels of a plane, row-major, without the border.
    pub fn unpad<T: Send>(&self, f: impl Fn(usize) -> T + Sync) -> Vec<T> {
        (0..self.w * self.h).into_par_iter().map(|i| f(self.at(i % self.w, i / self.w))).collect()
    }
}

/// A plane of floats. Its start is skewed by a different number of cache lines from plane to
/// plane: planes of the same size would otherwise all begin at the same offset in a page, the
/// filter's dozen loads at one pixel index would fall into one set of the L1 cache, and a pass
/// would run slower (measured: 1.5x, a 5x5 pass at 1280x720 on a 2-core Skylake-SP).
pub(crate) struct Plane {
    data: Vec<f32>,
    skew: usize,
}

impl Plane {
    fn new(len: usize, value: f32) -> Self {
        static NEXT: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        // 80 floats (5 cache lines) further each time, modulo a page: 64 different starts.
        let skew = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed) % 64 * 80 % 1024;
        Plane { data: vec![value; len + skew], skew }
    }
}

impl std::ops::Deref for Plane {
    type Target = [f32];
    fn deref(&self) -> &[f32] {
        &self.data[self.skew..]
    }
}

impl std::ops::DerefMut for Plane {
    fn deref_mut(&mut self) -> &mut [f32] {
        &mut self.data[self.skew..]
    }
}

/// The guides, a plane each: face normal, depth, albedo, and 1 inside the image (0 in the
/// border, so that taps there weigh nothing).
pub(crate) struct Guides {
    pub n: [Plane; 3],
    pub z: Plane,
    pub a: [Plane; 3],
    pub inside: Plane,
}

impl Guides {
    /// The guides of `f`, for an image of layout `l`.
    pub fn of(l: Layout, normal: &[Vec3], depth: &[f32], albedo: &[Vec3]) -> Self {
        Guides {
            n: [0, 1, 2].map(|c| l.plane_of(|i| normal[i][c])),
            z: l.plane_of(|i| depth[i]),
            a: [0, 1, 2].map(|c| l.plane_of(|i| albedo[i][c])),
            inside: l.plane_of(|_| 1.0),
        }
    }

    /// Sets the normal and depth guides of a new frame (the albedo is left as it is).
    pub fn set_geometry(&mut self, l: Layout, normal: &[Vec3], depth: &[f32]) {
        for (c, plane) in self.n.iter_mut().enumerate() {
            l.fill(plane, |i| normal[i][c]);
        }
        l.fill(&mut self.z, |i| depth[i]);
    }
}

/// The signal being filtered: RGB and a variance carried through the weights.
pub(crate) struct Signal {
    pub c: [Plane; 4],
}

impl Signal {
    pub fn zeros(l: Layout) -> Self {
        Signal { c: [0; 4].map(|_| l.plane(0.0)) }
    }
}

/// The guides' edge-stopping constants, as the inner loop uses them.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Stops {
    /// 1 / sigma_normal².
    pub normal: f32,
    /// 1 / sigma_albedo² (0: albedo ignored).
    pub albedo: f32,
    /// 1 / sigma_depth (relative depth).
    pub depth: f32,
    /// Taps per side: 5 (the 5x5 B3 spline) or 3 (3x3).
    pub taps: usize,
}

impl Stops {
    pub fn of(p: &AtrousParams) -> Self {
        Stops {
            normal: 1.0 / (p.sigma_normal * p.sigma_normal),
            albedo: 1.0 / (p.sigma_albedo * p.sigma_albedo),
            depth: 1.0 / p.sigma_depth,
            taps: 5,
        }
    }
}

/// `e^x` for `x <= 0` (clamped at `e^-86`), relative error under 1e-5 (filter weights need no
/// more): `2^t` rounded to an integer `i` by the 1.5·2^23 trick, put into the exponent bits,
/// times a degree-5 polynomial for `2^(t - i)` on [-0.5, 0.5]. Branch-free, so it vectorises.
#[inline(always)]
pub(crate) fn exp_neg(x: f32) -> f32 {
    exp_neg_with::<false>(x)
}

/// `a * b + c`, fused where `F` (the caller runs with FMA; elsewhere `mul_add` is a libm call).
#[inline(always)]
fn madd<const F: bool>(a: f32, b: f32, c: f32) -> f32 {
    if F { a.mul_add(b, c) } else { a * b + c }
}

#[inline(always)]
fn exp_neg_with<const F: bool>(x: f32) -> f32 {
    const ROUND: f32 = 12_582_912.0;
    let t = (x * std::f32::consts::LOG2_E).max(-125.0);
    let r = t + ROUND;
    let f = t - (r - ROUND);
    let i = (r.to_bits() as i32).wrapping_sub(ROUND.to_bits() as i32);
    let mut p = madd::<F>(f, 0.001_333_355_8, 0.009_618_129);
    p = madd::<F>(f, p, 0.055_504_11);
    p = madd::<F>(f, p, 0.240_226_5);
    p = madd::<F>(f, p, std::f32::consts::LN_2);
    p = madd::<F>(f, p, 1.0);
    f32::from_bits((i.wrapping_add(127) as u32) << 23) * p
}

#[inline(always)]
fn lanes(p: &[f32], at: usize) -> &[f32; LANES] {
    p[at..at + LANES].try_into().expect("inside the padded plane")
}

/// One à-trous pass over an image of layout `l`, taps `step` pixels apart (at most 16), from
/// `src` into `dst`: channels 0-2 are the signal, channel 3 a variance carried through the
/// weights (`Σ w² v / (Σ w)²`, as SVGF propagates it). `inv_width` holds each pixel's inverse
/// width of the luminance weight.
pub(crate) fn pass(
    l: Layout,
    src: &Signal,
    g: &Guides,
    inv_width: &[f32],
    step: usize,
    stops: Stops,
    dst: &mut Signal,
) {
    const { assert!(2 * 16 + LANES - 1 <= PAD) };
    assert!(step <= 16, "taps at most 16 pixels apart");
    assert!(inv_width.len() == l.len() && src.c.iter().chain(&dst.c).all(|p| p.len() == l.len()));
    #[cfg(target_arch = "x86_64")]
    let wide = std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma");
    #[cfg(not(target_arch = "x86_64"))]
    let wide = false;
    let stride = l.stride();
    let [d0, d1, d2, d3] = &mut dst.c;
    let rows = d0
        .par_chunks_mut(stride)
        .zip(d1.par_chunks_mut(stride))
        .zip(d2.par_chunks_mut(stride))
        .zip(d3.par_chunks_mut(stride))
        .enumerate()
        .skip(PAD)
        .take(l.h);
    rows.for_each(|(py, (((o0, o1), o2), o3))| {
        let mut out = [o0, o1, o2, o3];
        #[cfg(target_arch = "x86_64")]
        if wide {
            // SAFETY: the CPU has AVX2 and FMA, checked above.
            unsafe { row_avx2(l, src, g, inv_width, py, step, stops, &mut out) };
            return;
        }
        let _ = wide;
        match stops.taps {
            3 => row::<false, true, 3>(l, src, g, inv_width, py, step, stops, KERNEL3, &mut out),
            _ => row::<false, true, 5>(l, src, g, inv_width, py, step, stops, KERNEL, &mut out),
        }
    });
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
fn row_avx2(
    l: Layout,
    src: &Signal,
    g: &Guides,
    inv_width: &[f32],
    py: usize,
    step: usize,
    stops: Stops,
    out: &mut [&mut [f32]; 4],
) {
    match (stops.albedo == 0.0, stops.taps) {
        (true, 3) => row::<true, false, 3>(l, src, g, inv_width, py, step, stops, KERNEL3, out),
        (false, 3) => row::<true, true, 3>(l, src, g, inv_width, py, step, stops, KERNEL3, out),
        (true, _) => row::<true, false, 5>(l, src, g, inv_width, py, step, stops, KERNEL, out),
        (false, _) => row::<true, true, 5>(l, src, g, inv_width, py, step, stops, KERNEL, out),
    }
}

/// One row (`py`, border included) of a pass.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn row<const F: bool, const A: bool, const N: usize>(
    l: Layout,
    src: &Signal,
    g: &Guides,
    inv_width: &[f32],
    py: usize,
    step: usize,
    stops: Stops,
    kernel: [f32; N],
    out: &mut [&mut [f32]; 4],
) {
    let stride = l.stride();
    for x0 in (0..l.w).step_by(LANES) {
        let v = chunk::<F, A, N>(src, g, inv_width, py * stride + PAD + x0, step, stride, stops, kernel);
        let (n, at) = (LANES.min(l.w - x0), PAD + x0);
        for (o, v) in out.iter_mut().zip(&v) {
            o[at..at + n].copy_from_slice(&v[..n]);
        }
    }
}

/// Eight pixels from `at`: the filtered signal and variance (`F`: with fused multiply-adds;
/// `A`: with the albedo weight). Plain loops over fixed-size
/// arrays only (no closures, which would not inherit the caller's AVX2), so that each `k` loop
/// becomes vector instructions.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn chunk<const F: bool, const A: bool, const N: usize>(
    src: &Signal,
    g: &Guides,
    inv_width: &[f32],
    at: usize,
    step: usize,
    stride: usize,
    stops: Stops,
    kernel: [f32; N],
) -> [[f32; LANES]; 4] {
    let (pr, pg, pb) = (lanes(&src.c[0], at), lanes(&src.c[1], at), lanes(&src.c[2], at));
    let iw = lanes(inv_width, at);
    let (pnx, pny, pnz) = (lanes(&g.n[0], at), lanes(&g.n[1], at), lanes(&g.n[2], at));
    let (pax, pay, paz) = (lanes(&g.a[0], at), lanes(&g.a[1], at), lanes(&g.a[2], at));
    let pz = lanes(&g.z, at);
    let mut lp = [0.0f32; LANES];
    let mut iz = [0.0f32; LANES];
    for k in 0..LANES {
        lp[k] = 0.2126 * pr[k] + 0.7152 * pg[k] + 0.0722 * pb[k];
        iz[k] = stops.depth / pz[k].max(1e-3);
    }
    let mut acc = [[0.0f32; LANES]; 5];
    let half = N / 2 * step;
    for (ky, hy) in kernel.iter().enumerate() {
        for (kx, hx) in kernel.iter().enumerate() {
            let q = at + ky * step * stride + kx * step - half * stride - half;
            let hw = hx * hy;
            let (c0, c1, c2, c3) = (lanes(&src.c[0], q), lanes(&src.c[1], q), lanes(&src.c[2], q), lanes(&src.c[3], q));
            let (nx, ny, nz) = (lanes(&g.n[0], q), lanes(&g.n[1], q), lanes(&g.n[2], q));
            let (ax, ay, az) = (lanes(&g.a[0], q), lanes(&g.a[1], q), lanes(&g.a[2], q));
            let (qz, inside) = (lanes(&g.z, q), lanes(&g.inside, q));
            for k in 0..LANES {
                let ql = madd::<F>(0.2126, c0[k], madd::<F>(0.7152, c1[k], 0.0722 * c2[k]));
                let dc = (ql - lp[k]).abs() * iw[k];
                let (ex, ey, ez) = (nx[k] - pnx[k], ny[k] - pny[k], nz[k] - pnz[k]);
                let dn = madd::<F>(ex, ex, madd::<F>(ey, ey, ez * ez));
                let dz = (qz[k] - pz[k]) * iz[k];
                let mut e = madd::<F>(dn, stops.normal, madd::<F>(dz, dz, dc));
                if A {
                    let (bx, by, bz) = (ax[k] - pax[k], ay[k] - pay[k], az[k] - paz[k]);
                    e = madd::<F>(madd::<F>(bx, bx, madd::<F>(by, by, bz * bz)), stops.albedo, e);
                }
                let wt = hw * inside[k] * exp_neg_with::<F>(-e);
                acc[0][k] = madd::<F>(wt, c0[k], acc[0][k]);
                acc[1][k] = madd::<F>(wt, c1[k], acc[1][k]);
                acc[2][k] = madd::<F>(wt, c2[k], acc[2][k]);
                acc[3][k] = madd::<F>(wt * wt, c3[k], acc[3][k]);
                acc[4][k] += wt;
            }
        }
    }
    let mut out = [[0.0f32; LANES]; 4];
    for k in 0..LANES {
        // The centre tap weighs at least 9/64 inside the image; border lanes give 0, unused.
        let inv = 1.0 / acc[4][k].max(1e-30);
        out[0][k] = acc[0][k] * inv;
        out[1][k] = acc[1][k] * inv;
        out[2][k] = acc[2][k] * inv;
        out[3][k] = acc[3][k] * inv * inv;
    }
    out
}

/// The spread `E[m2] − E[m1]²` of a quantity with first and second moments `m1`, `m2` over the
/// 5x5 pixels around pixel `i`, weighted by how alike their normal and depth are to `i`'s
/// (the same surface): the noise estimate of a pixel with too few samples of its own (the
/// one-frame filter at 1 spp, SVGF where history is short; Schied et al. 2017, 4.2).
pub(super) fn neighbourhood_variance(
    l: Layout,
    i: usize,
    m1: impl Fn(usize) -> f32,
    m2: impl Fn(usize) -> f32,
    f: &Features,
    stops: &Stops,
) -> f32 {
    let (w, h) = (l.w, l.h);
    let (x, y) = ((i % w) as i64, (i / w) as i64);
    let (np, zp) = (f.normal[i], f.depth[i]);
    let iz = stops.depth / zp.max(1e-3);
    let (mut s1, mut s2, mut ws) = (0.0, 0.0, 0.0);
    for qy in (y - 2).max(0)..(y + 3).min(h as i64) {
        for qx in (x - 2).max(0)..(x + 3).min(w as i64) {
            let q = qy as usize * w + qx as usize;
            let dz = (f.depth[q] - zp) * iz;
            let wt = exp_neg(-(f.normal[q].distance_squared(np) * stops.normal + dz * dz));
            s1 += wt * m1(q);
            s2 += wt * m2(q);
            ws += wt;
        }
    }
    let mean = s1 / ws;
    (s2 / ws - mean * mean).max(0.0)
}

/// The mean of `v` over the 3x3 pixels around pixel `i` (row-major, no border), weighted by the
/// B1 spline (1/4, 1/2, 1/4 on each axis) and renormalised over the pixels inside the image.
fn gaussian3(l: Layout, i: usize, v: impl Fn(usize) -> f32) -> f32 {
    let (x, y) = (i % l.w, i / l.w);
    let (mut s, mut ws) = (0.0, 0.0);
    for qy in y.saturating_sub(1)..(y + 2).min(l.h) {
        for qx in x.saturating_sub(1)..(x + 2).min(l.w) {
            let k = KERNEL3[qx + 1 - x] * KERNEL3[qy + 1 - y];
            s += k * v(qy * l.w + qx);
            ws += k;
        }
    }
    s / ws
}

/// Filters `radiance` guided by `features`.
pub fn atrous(radiance: &[Vec3], f: &Features, width: u32, height: u32, p: &AtrousParams) -> Vec<Vec3> {
    let l = Layout { w: width as usize, h: height as usize };
    let floor = Vec3::splat(1e-3);
    let demod = |i: usize| radiance[i] / f.albedo[i].max(floor);
    let mut signal = Signal {
        c: [l.plane_of(|i| demod(i).x), l.plane_of(|i| demod(i).y), l.plane_of(|i| demod(i).z), l.plane(0.0)],
    };
    let guides = Guides::of(l, &f.normal, &f.depth, &f.albedo);
    // Standard deviation of each pixel's demodulated luminance. Below
    // `ATROUS_OWN_VARIANCE_SPP` samples a pixel's own spread says too little (two samples that
    // agree say there is no noise: the room at 2 spp came out nearly unfiltered), so it is its
    // neighbours' spread on the same surface, as SVGF does where history is short; from there
    // on the tracer's own, through SVGF's 3x3 Gaussian (Schied et al. 2017, 4.2 and 4.4).
    let std = if f.samples < ATROUS_OWN_VARIANCE_SPP {
        let lum: Vec<f32> = (0..l.w * l.h).into_par_iter().map(|i| luminance(demod(i))).collect();
        let stops = Stops::of(p);
        l.plane_of(|i| {
            if f.normal[i] == Vec3::ZERO {
                return 0.0;
            }
            neighbourhood_variance(l, i, |q| lum[q], |q| lum[q] * lum[q], f, &stops).sqrt()
        })
    } else {
        let own: Vec<f32> = (0..l.w * l.h)
            .into_par_iter()
            .map(|i| f.variance.get(i).copied().unwrap_or(0.0) / luminance(f.albedo[i]).max(1e-3).powi(2))
            .collect();
        l.plane_of(|i| gaussian3(l, i, |q| own[q]).sqrt())
    };
    let mut next = Signal::zeros(l);
    let mut inv_width = l.plane(0.0);
    for pass_index in 0..p.passes.min(5) {
        let falloff = (1u32 << pass_index) as f32;
        inv_width.par_iter_mut().zip(&std[..]).for_each(|(iw, s)| *iw = 1.0 / (p.sigma_color * s / falloff + 1e-4));
        pass(l, &signal, &guides, &inv_width, 1 << pass_index, Stops::of(p), &mut next);
        std::mem::swap(&mut signal, &mut next);
    }
    l.unpad(|at| Vec3::new(signal.c[0][at], signal.c[1][at], signal.c[2][at]))
        .into_iter()
        .zip(&f.albedo)
        .map(|(s, &a)| s * a.max(floor))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_neg_is_close_to_exp() {
        let mut worst = 0.0f32;
        for k in 0..=40_000 {
            let x = -(k as f32) * 0.002;
            let (got, want) = (exp_neg(x), x.exp());
            worst = worst.max((got - want).abs() / want.max(1e-30));
        }
        assert!(worst < 1e-5, "relative error {worst}");
        assert_eq!(exp_neg(-1e9), exp_neg(-200.0));
        assert!(exp_neg(-1e9) < 1e-37 && exp_neg(-1e9) >= 0.0);
        assert!(exp_neg(f32::NEG_INFINITY) < 1e-37);
    }

    /// The pass (border planes, eight lanes, fast exponential) against a plain bounds-checked
    /// loop with libm's `exp`.
    #[test]
    #[allow(clippy::needless_range_loop)]
    fn pass_matches_a_bounds_checked_loop() {
        let (w, h) = (23usize, 17usize);
        let l = Layout { w, h };
        let val = |i: usize| [(i % 7) as f32, (i % 5) as f32 * 0.5, (i % 3) as f32, (i % 4) as f32];
        let normal: Vec<Vec3> = (0..w * h).map(|i| if i % 9 == 0 { Vec3::X } else { Vec3::Z }).collect();
        let depth: Vec<f32> = (0..w * h).map(|i| 1.0 + (i % 11) as f32 * 0.01).collect();
        let albedo: Vec<Vec3> = (0..w * h).map(|i| Vec3::splat(0.5 + (i % 2) as f32 * 0.1)).collect();
        let iwf = |i: usize| 0.2 + (i % 3) as f32 * 0.1;
        let src = Signal { c: [0, 1, 2, 3].map(|c| l.plane_of(|i| val(i)[c])) };
        let guides = Guides::of(l, &normal, &depth, &albedo);
        let inv_width = l.plane_of(iwf);
        let five = Stops::of(&AtrousParams::default());
        let three = Stops { taps: 3, albedo: 0.0, ..five };
        for (stops, step) in [five, three].into_iter().flat_map(|s| [1, 2, 4, 8, 16].map(|step| (s, step))) {
            let kernel: &[f32] = if stops.taps == 3 { &KERNEL3 } else { &KERNEL };
            let half = (stops.taps / 2) as isize;
            let mut got = Signal::zeros(l);
            pass(l, &src, &guides, &inv_width, step, stops, &mut got);
            for y in 0..h {
                for x in 0..w {
                    let i = y * w + x;
                    let (mut s, mut ws, mut v) = ([0.0f32; 3], 0.0f32, 0.0f32);
                    let lum = |c: [f32; 4]| luminance(Vec3::new(c[0], c[1], c[2]));
                    for ky in 0..stops.taps {
                        for kx in 0..stops.taps {
                            let qx = x as isize + (kx as isize - half) * step as isize;
                            let qy = y as isize + (ky as isize - half) * step as isize;
                            if qx < 0 || qy < 0 || qx >= w as isize || qy >= h as isize {
                                continue;
                            }
                            let q = qy as usize * w + qx as usize;
                            let dn = normal[q].distance_squared(normal[i]);
                            let da = albedo[q].distance_squared(albedo[i]);
                            let dz = (depth[q] - depth[i]) * stops.depth / depth[i];
                            let dc = (lum(val(q)) - lum(val(i))).abs() * iwf(i);
                            let e = dc + dn * stops.normal + dz * dz + da * stops.albedo;
                            let wt = kernel[kx] * kernel[ky] * (-e).exp();
                            for c in 0..3 {
                                s[c] += wt * val(q)[c];
                            }
                            v += wt * wt * val(q)[3];
                            ws += wt;
                        }
                    }
                    let at = l.at(x, y);
                    for c in 0..3 {
                        let want = s[c] / ws;
                        assert!((got.c[c][at] - want).abs() <= 1e-4 * want.abs().max(1.0), "{x},{y} step {step}");
                    }
                    let want = v / (ws * ws);
                    assert!((got.c[3][at] - want).abs() <= 1e-4 * want.max(1.0), "variance at {x},{y} step {step}");
                }
            }
            // The border stays as it was (zero).
            assert_eq!(got.c[0][l.at(0, 0) - 1], 0.0);
        }
    }
}

#[cfg(test)]
mod timing {
    use super::*;
    #[test]
    #[ignore]
    fn time_pass() {
        let l = Layout { w: 1280, h: 720 };
        let src = Signal { c: [0, 1, 2, 3].map(|c| l.plane_of(|i| ((i + c) % 7) as f32)) };
        let n = vec![Vec3::Z; 1280 * 720];
        let guides = Guides::of(l, &n, &vec![10.0; 1280 * 720], &vec![Vec3::ONE; 1280 * 720]);
        let iw = l.plane(1.0);
        let mut dst = Signal::zeros(l);
        for taps in [5, 3] {
            for step in [1, 2, 4, 8, 16] {
                let t = std::time::Instant::now();
                let stops = Stops { taps, albedo: 0.0, ..Stops::of(&AtrousParams::default()) };
                pass(l, &src, &guides, &iw, step, stops, &mut dst);
                eprintln!("{taps}x{taps} step {step}: {:.1} ms", t.elapsed().as_secs_f64() * 1e3);
            }
        }
        let l = Layout { w: 128, h: 64 };
        let src = Signal { c: [0, 1, 2, 3].map(|c| l.plane_of(|i| ((i + c) % 7) as f32)) };
        let n = vec![Vec3::Z; 128 * 64];
        let guides = Guides::of(l, &n, &vec![10.0; 128 * 64], &vec![Vec3::ONE; 128 * 64]);
        let iw = l.plane(1.0);
        let mut dst = Signal::zeros(l);
        let t = std::time::Instant::now();
        for _ in 0..100 {
            pass(l, &src, &guides, &iw, 1, Stops::of(&AtrousParams::default()), &mut dst);
        }
        eprintln!("small: {:.2} ns per tap", t.elapsed().as_secs_f64() * 1e9 / (100.0 * 25.0 * 128.0 * 64.0));
    }
}
