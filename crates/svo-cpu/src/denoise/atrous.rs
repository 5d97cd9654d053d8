//! The edge-avoiding à-trous wavelet filter (Dammertz, Sewtz, Hanika and Lensch, 2010).
//!
//! Five passes of a 5x5 B3-spline kernel whose taps spread 1, 2, 4, 8, 16 pixels apart, each tap
//! weighted down where the guides differ: normal, depth (relative), albedo, and the filtered
//! signal itself. The signal's edge-stopping width follows the pixel's remaining noise, as in
//! SVGF (Schied et al. 2017) rather than the paper's fixed width: it is `sigma_color` times the
//! standard deviation of the pixel's mean luminance, halved every pass as the noise falls. The
//! signal is the radiance divided by the first-hit albedo, so textures are kept and only
//! lighting is smoothed; the albedo is multiplied back at the end.

use glam::Vec3;
use rayon::prelude::*;
use svo_core::color::luminance;
use svo_core::{AtrousParams, Features};

const KERNEL: [f32; 5] = [1.0 / 16.0, 1.0 / 4.0, 3.0 / 8.0, 1.0 / 4.0, 1.0 / 16.0];

/// Filters `radiance` guided by `features`.
pub fn atrous(radiance: &[Vec3], f: &Features, width: u32, height: u32, p: &AtrousParams) -> Vec<Vec3> {
    let (w, h) = (width as usize, height as usize);
    let demod = |i: usize| radiance[i] / f.albedo[i].max(Vec3::splat(1e-3));
    let mut signal: Vec<Vec3> = (0..w * h).map(demod).collect();
    // Standard deviation of each pixel's demodulated luminance.
    let std: Vec<f32> =
        (0..w * h).map(|i| f.variance.get(i).map_or(0.0, |v| v.sqrt()) / luminance(f.albedo[i]).max(1e-3)).collect();
    for pass in 0..p.passes {
        let step = 1isize << pass;
        let falloff = (1u32 << pass) as f32;
        let input = &signal;
        signal = (0..w * h)
            .into_par_iter()
            .map(|i| {
                let (x, y) = ((i % w) as isize, (i / w) as isize);
                let (cp, np, zp, ap) = (input[i], f.normal[i], f.depth[i], f.albedo[i]);
                let lp = luminance(cp);
                let width = p.sigma_color * std[i] / falloff + 1e-4;
                let (mut sum, mut wsum) = (Vec3::ZERO, 0.0);
                for (ky, hy) in KERNEL.iter().enumerate() {
                    let qy = y + (ky as isize - 2) * step;
                    if qy < 0 || qy >= h as isize {
                        continue;
                    }
                    for (kx, hx) in KERNEL.iter().enumerate() {
                        let qx = x + (kx as isize - 2) * step;
                        if qx < 0 || qx >= w as isize {
                            continue;
                        }
                        let q = qy as usize * w + qx as usize;
                        let dc = (luminance(input[q]) - lp).abs() / width;
                        let dn = (f.normal[q] - np).length_squared();
                        let dz = (f.depth[q] - zp) / (p.sigma_depth * zp.max(1e-3));
                        let da = (f.albedo[q] - ap).length_squared();
                        let weight = hx
                            * hy
                            * (-dc
                                - dn / (p.sigma_normal * p.sigma_normal)
                                - dz * dz
                                - da / (p.sigma_albedo * p.sigma_albedo))
                                .exp();
                        sum += input[q] * weight;
                        wsum += weight;
                    }
                }
                sum / wsum
            })
            .collect();
    }
    signal.iter().zip(&f.albedo).map(|(&s, &a)| s * a.max(Vec3::splat(1e-3))).collect()
}
