//! Spatiotemporal variance-guided filtering (Schied et al. 2017, "SVGF") of a progressive path
//! tracer's image while the camera moves, converging to the tracer's own accumulated image
//! while it stays.
//!
//! Each frame the filter takes the tracer's mean radiance (one sample per pixel after a camera
//! change, `spp` samples when the camera has stayed for `spp` frames), its first-hit guides
//! ([`Features`]: albedo, normal, depth, face plane, variance) and the camera, and:
//!
//! 1. **Reprojects** on a camera change: each pixel's surface point (its centre ray meets the
//!    face plane it saw) is projected into the previous frame's camera; of the four pixels
//!    around that position (bilinear weights) those that saw the *same face plane* (normal and
//!    plane, exact on voxel faces, which is the voxel scene's identity test: a disoccluded pixel
//!    saw another surface) give the history: demodulated colour, the first two moments of its
//!    luminance, and its length in frames, capped at `1/α − 1` (SVGF's α = 0.2).
//! 2. **Integrates**: history (length `h`, frozen while the camera stays) and the tracer's mean
//!    of `spp` samples, weighted `h : spp`. While moving `spp` is 1 and this is SVGF's
//!    exponential average with α; standing still, the history's share falls as `1/spp` and the
//!    result tends to the tracer's accumulated image, exactly.
//! 3. **Estimates variance**: of the luminance from the moments, spatially (a 5x5 bilateral
//!    estimate over the same surface) where history is shorter than `min_history` frames; the
//!    variance of the estimate is that over `h + spp`.
//! 4. **Filters spatially**: variance-guided à-trous passes (`atrous.rs`'s pass: 3x3 or 5x5
//!    taps 1, 2, 4, 8, 16 apart), the luminance weight's width `sigma_color` times the standard
//!    deviation from a 3x3 blur of the variance, the variance carried through the weights pass
//!    by pass. The signal is the radiance divided by the albedo; the albedo is multiplied back.
//!
//! Unlike Schied et al., the history is the integrated colour before the spatial filter, not
//! the output of its first pass: that is what makes the still image converge to the
//! accumulated one.
//!
//! `svo-gpu`'s `shaders/svgf.wgsl` runs the same passes on the GPU tracer's buffers (a test
//! compares the two); each backend's `Progressive::svgf` keeps the history with its tracer.

use super::atrous::{Guides, Layout, PAD, Plane, Signal, Stops, neighbourhood_variance, pass};
use glam::Vec3;
use rayon::prelude::*;
use std::time::Instant;
use svo_core::color::luminance;
use svo_core::{Features, SKY_DEPTH, SvgfParams};
use svo_scene::CameraBasis;

/// Where a frame's filtering time went, and how much history it found.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SvgfStats {
    /// Reprojection and integration, ms.
    pub temporal_ms: f64,
    /// Variance estimation, ms.
    pub variance_ms: f64,
    /// The à-trous passes and remodulation, ms.
    pub spatial_ms: f64,
    /// Pixels that see a surface.
    pub surface_pixels: usize,
    /// Of those, pixels whose history was accepted at the last camera change.
    pub history_pixels: usize,
}

impl SvgfStats {
    /// All three stages, ms.
    pub fn total_ms(&self) -> f64 {
        self.temporal_ms + self.variance_ms + self.spatial_ms
    }
}

/// One pixel's integrated estimate.
#[derive(Clone, Copy, Debug, Default)]
struct Integrated {
    /// Demodulated colour.
    color: Vec3,
    /// First and second moment of its luminance (per sample).
    m1: f32,
    m2: f32,
    /// Frames (samples) behind it.
    length: f32,
}

/// The last frame, kept for reprojection.
struct Last {
    basis: CameraBasis,
    px: Vec<Integrated>,
    normal: Vec<Vec3>,
    plane: Vec<f32>,
}

/// The filter's state along a sequence of frames of one size.
pub struct Svgf {
    l: Layout,
    params: SvgfParams,
    /// History reprojected at the last camera change, frozen while the camera stays.
    base: Vec<Integrated>,
    /// Surface pixels and those with history at the last camera change.
    found: (usize, usize),
    last: Option<Last>,
    last_spp: u32,
    /// The spatial filter's planes, made once.
    work: Option<Work>,
}

struct Work {
    signal: Signal,
    next: Signal,
    guides: Guides,
    inv_width: Plane,
}

impl Svgf {
    /// A filter for `width x height` frames, with no history.
    pub fn new(width: u32, height: u32, params: SvgfParams) -> Self {
        let l = Layout { w: width as usize, h: height as usize };
        Svgf {
            l,
            params,
            base: vec![Integrated::default(); l.w * l.h],
            found: (0, 0),
            last: None,
            last_spp: 0,
            work: None,
        }
    }

    /// Its settings.
    pub fn params(&self) -> &SvgfParams {
        &self.params
    }

    /// The image size it filters.
    pub fn size(&self) -> (u32, u32) {
        (self.l.w as u32, self.l.h as u32)
    }

    /// Per pixel, the frames of history accepted at the last camera change (0 where none was:
    /// a disoccluded pixel, the sky, the first frame), row-major.
    pub fn history(&self) -> Vec<f32> {
        self.base.iter().map(|b| b.length).collect()
    }

    /// Forgets all history (a new scene).
    pub fn reset(&mut self) {
        self.last = None;
        self.last_spp = 0;
    }

    /// Filters the tracer's image: `radiance` its mean over `spp` samples taken at camera
    /// `basis` (a restart, when `spp` did not grow or the camera changed), `f` its guides.
    pub fn filter(&mut self, basis: &CameraBasis, radiance: &[Vec3], f: &Features, spp: u32) -> (Vec<Vec3>, SvgfStats) {
        let (w, h) = (self.l.w, self.l.h);
        assert!((basis.width() as usize, basis.height() as usize) == (w, h), "a frame of another size");
        assert!(radiance.len() == w * h && f.albedo.len() == w * h && f.plane.len() == w * h);
        let mut stats = SvgfStats::default();
        let t0 = Instant::now();
        let restarted = spp <= self.last_spp || self.last.as_ref().is_none_or(|l| l.basis != *basis);
        if restarted {
            self.reproject(basis, f);
        }
        (stats.surface_pixels, stats.history_pixels) = self.found;
        let n = spp.max(1) as f32;
        let floor = Vec3::splat(1e-3);
        let mut now: Vec<Integrated> = (0..w * h)
            .into_par_iter()
            .map(|i| {
                let a = f.albedo[i].max(floor);
                let la = luminance(a).max(1e-3);
                let color = radiance[i] / a;
                let m1 = luminance(color);
                // The tracer's variance of the mean, as the samples' spread (demodulated).
                let spread = f.variance.get(i).copied().unwrap_or(0.0) * (n - 1.0) / (la * la);
                let b = self.base[i];
                let total = b.length + n;
                Integrated {
                    color: (b.color * b.length + color * n) / total,
                    m1: (b.m1 * b.length + m1 * n) / total,
                    m2: (b.m2 * b.length + (m1 * m1 + spread) * n) / total,
                    length: total,
                }
            })
            .collect();
        stats.temporal_ms = ms(t0);

        let t1 = Instant::now();
        let var = self.variance(&now, f);
        stats.variance_ms = ms(t1);

        let t2 = Instant::now();
        let l = self.l;
        let mut work = self.work.take().unwrap_or_else(|| Work {
            signal: Signal::zeros(l),
            next: Signal::zeros(l),
            guides: Guides::of(l, &f.normal, &f.depth, &f.albedo),
            inv_width: l.plane(0.0),
        });
        work.guides.set_geometry(l, &f.normal, &f.depth);
        {
            let [r, g, b, v] = &mut work.signal.c;
            l.fill(r, |i| now[i].color.x);
            l.fill(g, |i| now[i].color.y);
            l.fill(b, |i| now[i].color.z);
            l.fill(v, |i| var[i]);
        }
        let stops = Stops { albedo: 0.0, taps: self.params.taps as usize, ..Stops::of(&self.params.atrous) };
        for k in 0..self.params.atrous.passes.min(5) {
            let Work { signal, next, guides, inv_width } = &mut work;
            self.edge_widths(signal, guides, inv_width);
            pass(l, signal, guides, inv_width, 1 << k, stops, next);
            std::mem::swap(signal, next);
        }
        let signal = &work.signal;
        let out = (0..w * h)
            .into_par_iter()
            .map(|i| {
                if f.normal[i] == Vec3::ZERO && f.depth[i] >= SKY_DEPTH * 0.5 {
                    // The sky seen directly: nothing to filter.
                    return radiance[i];
                }
                let at = l.at(i % w, i / w);
                Vec3::new(signal.c[0][at], signal.c[1][at], signal.c[2][at]) * f.albedo[i].max(floor)
            })
            .collect();
        self.work = Some(work);
        stats.spatial_ms = ms(t2);

        // Keep this frame for the next camera change; the integrated colour (not the filtered
        // one) is the history.
        let last = self.last.get_or_insert_with(|| Last {
            basis: *basis,
            px: Vec::new(),
            normal: Vec::new(),
            plane: Vec::new(),
        });
        last.basis = *basis;
        std::mem::swap(&mut last.px, &mut now);
        last.normal.clone_from(&f.normal);
        last.plane.clone_from(&f.plane);
        self.last_spp = spp;
        (out, stats)
    }

    /// The history at each pixel of a new camera, from the last frame.
    fn reproject(&mut self, basis: &CameraBasis, f: &Features) {
        let (w, h) = (self.l.w, self.l.h);
        let cap = (1.0 / self.params.alpha.clamp(1e-3, 1.0) - 1.0).max(0.0);
        let Some(last) = &self.last else {
            self.base.iter_mut().for_each(|b| *b = Integrated::default());
            self.found = (f.normal.iter().filter(|n| **n != Vec3::ZERO).count(), 0);
            return;
        };
        let found: Vec<(bool, bool)> = self
            .base
            .par_iter_mut()
            .enumerate()
            .map(|(i, b)| {
                *b = Integrated::default();
                let n = f.normal[i];
                if n == Vec3::ZERO {
                    return (false, false);
                }
                let ray = basis.ray(i as u32 % w as u32, i as u32 / w as u32);
                let plane = f.plane[i];
                // Where the pixel's centre ray meets the face plane it saw (its depth if grazing).
                let dn = n.dot(ray.dir);
                let t = if dn.abs() > 1e-4 { (plane - n.dot(ray.origin)) / dn } else { f.depth[i] };
                let t = if t > 0.0 && t.is_finite() { t } else { f.depth[i] };
                let Some(p) = last.basis.project(ray.origin + ray.dir * t) else { return (true, false) };
                let (fx, fy) = (p.x - 0.5, p.y - 0.5);
                let (x0, y0) = (fx.floor(), fy.floor());
                let (ax, ay) = (fx - x0, fy - y0);
                let mut sum = Integrated::default();
                let mut wsum = 0.0;
                for (dx, dy, wt) in
                    [(0, 0, (1.0 - ax) * (1.0 - ay)), (1, 0, ax * (1.0 - ay)), (0, 1, (1.0 - ax) * ay), (1, 1, ax * ay)]
                {
                    let (qx, qy) = (x0 as i64 + dx, y0 as i64 + dy);
                    if wt <= 0.0 || qx < 0 || qy < 0 || qx >= w as i64 || qy >= h as i64 {
                        continue;
                    }
                    let q = qy as usize * w + qx as usize;
                    // The same surface: the same face normal and the same face plane.
                    if last.normal[q].dot(n) < 0.9 || (last.plane[q] - plane).abs() > 0.1 || last.px[q].length <= 0.0 {
                        continue;
                    }
                    let s = last.px[q];
                    sum.color += s.color * wt;
                    sum.m1 += s.m1 * wt;
                    sum.m2 += s.m2 * wt;
                    sum.length += s.length * wt;
                    wsum += wt;
                }
                if wsum < 1e-3 {
                    return (true, false);
                }
                let k = 1.0 / wsum;
                *b = Integrated {
                    color: sum.color * k,
                    m1: sum.m1 * k,
                    m2: sum.m2 * k,
                    length: (sum.length * k).min(cap),
                };
                (true, b.length > 0.0)
            })
            .collect();
        self.found = (found.iter().filter(|f| f.0).count(), found.iter().filter(|f| f.1).count());
    }

    /// The variance of each pixel's estimate: from its moments, or from its neighbours' where
    /// its history is short.
    fn variance(&self, now: &[Integrated], f: &Features) -> Vec<f32> {
        let (w, h) = (self.l.w, self.l.h);
        let stops = Stops::of(&self.params.atrous);
        (0..w * h)
            .into_par_iter()
            .map(|i| {
                let p = now[i];
                let own = (p.m2 - p.m1 * p.m1).max(0.0);
                let spread = if p.length >= self.params.min_history || f.normal[i] == Vec3::ZERO {
                    own
                } else {
                    // 5x5 around the pixel, on the same surface.
                    neighbourhood_variance(self.l, i, |q| now[q].m1, |q| now[q].m2, f, &stops).max(own)
                };
                spread / p.length.max(1.0)
            })
            .collect()
    }

    /// Each pixel's inverse width of the luminance weight: `sigma_color` standard deviations
    /// from a 3x3 blur of the variance.
    fn edge_widths(&self, s: &Signal, g: &Guides, inv_width: &mut [f32]) {
        let l = self.l;
        let stride = l.stride();
        let sigma = self.params.atrous.sigma_color;
        inv_width.par_chunks_mut(stride).enumerate().skip(PAD).take(l.h).for_each(|(py, row)| {
            // Eight pixels at a time, in plain loops over arrays (vectorised).
            for x0 in (0..l.w).step_by(8) {
                let at = py * stride + PAD + x0;
                let (mut v, mut ws) = ([0.0f32; 8], [0.0f32; 8]);
                for (dy, hy) in [(-1isize, 0.25f32), (0, 0.5), (1, 0.25)] {
                    for (dx, hx) in [(-1isize, 0.25f32), (0, 0.5), (1, 0.25)] {
                        let q = (at as isize + dy * stride as isize + dx) as usize;
                        let (var, inside) = (&s.c[3][q..q + 8], &g.inside[q..q + 8]);
                        for k in 0..8 {
                            let wt = hx * hy * inside[k];
                            v[k] += wt * var[k];
                            ws[k] += wt;
                        }
                    }
                }
                let n = 8.min(l.w - x0);
                for k in 0..n {
                    row[PAD + x0 + k] = 1.0 / (sigma * (v[k] / ws[k]).max(0.0).sqrt() + 1e-6);
                }
            }
        });
    }
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}
