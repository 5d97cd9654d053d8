//! The GPU path tracer against the CPU one: mean radiance per image region within statistical
//! error, and the GPU à-trous and SVGF passes against the CPU filters on the same input.

use svo::glam::Vec3;
use svo_core::color::luminance;
use svo_core::{AtrousParams, GiSettings, SvgfParams};
use svo_cpu::denoise::{Svgf, atrous};
use svo_cpu::gi::PathTracer;
use svo_gpu::{GpuDevice, GpuPathTracer, GpuScene};
use svo_scene::{Camera, Orbit, Scene, SceneSpec};

mod common;

fn gpu() -> Option<GpuDevice> {
    common::gpu_device()
}

/// The 32^3 room of glass, metal and a ceiling lamp (`room:32`).
fn materials_room() -> (Scene, Camera) {
    let scene = svo_scene::procedural::room(32, &svo_scene::Budget::machine_default()).unwrap();
    (scene, svo_scene::procedural::room_camera(32))
}

/// Region means of luminance and their variances, from pixel means and pixel variances.
fn regions(l: &[Vec3], var: &[f32], w: u32, h: u32, block: u32) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    for by in 0..h / block {
        for bx in 0..w / block {
            let (mut m, mut v) = (0.0, 0.0);
            for y in by * block..(by + 1) * block {
                for x in bx * block..(bx + 1) * block {
                    let i = (y * w + x) as usize;
                    m += f64::from(luminance(l[i]));
                    v += f64::from(var[i]);
                }
            }
            let n = f64::from(block * block);
            out.push((m / n, v / (n * n)));
        }
    }
    out
}

#[test]
fn gpu_and_cpu_path_tracers_agree_per_region() {
    let Some(g) = gpu() else { return };
    let perlin = svo_scene::load(&SceneSpec::Perlin { size: 32, seed: 6 }).unwrap();
    let perlin_cam = Camera::orbit(perlin.extent, Orbit { dist: 1.2, ..Orbit::default() });
    for (scene, cam) in [(perlin, perlin_cam), materials_room()] {
        let (w, h, spp) = (48, 32, 64);
        let settings = GiSettings { seed: 9, ..GiSettings::default() };
        let mut c = PathTracer::new(&scene, &cam, w, h, settings).unwrap();
        let up = GpuScene::upload(&g, &scene).unwrap();
        let mut gt = GpuPathTracer::new(&g, &up, &cam, w, h, settings).unwrap();
        for _ in 0..spp {
            c.add_sample();
            gt.add_sample();
        }
        let rc = regions(&c.radiance(), &c.features().variance, w, h, 8);
        let rg = regions(&gt.radiance().unwrap(), &gt.features().unwrap().variance, w, h, 8);
        let mut worst = 0.0f64;
        for (i, ((mc, vc), (mg, vg))) in rc.iter().zip(&rg).enumerate() {
            let sigma = (vc + vg).sqrt();
            let z = (mc - mg).abs() / (sigma + 1e-6);
            worst = worst.max(z);
            assert!(
                (mc - mg).abs() <= 4.0 * sigma + 1e-4,
                "{} region {i}: CPU {mc:.5} GPU {mg:.5} sigma {sigma:.5}",
                scene.name
            );
        }
        eprintln!("{}: {} regions agree, worst difference {worst:.2} sigma", scene.name, rc.len());
        assert!(rc.iter().any(|r| r.0 > 0.01), "the image is not black");
    }
}

#[test]
fn gpu_atrous_matches_the_cpu_filter() {
    let Some(g) = gpu() else { return };
    let (scene, cam) = materials_room();
    let (w, h) = (64, 48);
    let up = GpuScene::upload(&g, &scene).unwrap();
    let mut gt = GpuPathTracer::new(&g, &up, &cam, w, h, GiSettings::default()).unwrap();
    // At 1 and 2 spp (noise from the neighbourhood) and at 4 (the tracer's own variance,
    // through a 3x3 Gaussian).
    for spp in [1, 2, 4] {
        while gt.spp() < spp {
            gt.add_sample();
        }
        let p = AtrousParams::default();
        let on_gpu = gt.denoised(&p).unwrap();
        let on_cpu = atrous(&gt.radiance().unwrap(), &gt.features().unwrap(), w, h, &p);
        let noisy = gt.radiance().unwrap();
        let diff: f32 =
            on_gpu.iter().zip(&on_cpu).map(|(a, b)| (*a - *b).abs().max_element()).sum::<f32>() / on_gpu.len() as f32;
        let change: f32 =
            noisy.iter().zip(&on_cpu).map(|(a, b)| (*a - *b).abs().max_element()).sum::<f32>() / noisy.len() as f32;
        eprintln!("{spp} spp: GPU vs CPU à-trous differ by {diff:.2e}; the filter changes pixels by {change:.2e}");
        assert!(change > 0.01, "{spp} spp: the filter does something");
        assert!(diff < 0.01 * change, "{spp} spp: GPU and CPU filters differ by {diff}");
    }
}

/// The GPU's spatiotemporal filter against the CPU's on the same frames (the GPU tracer's,
/// read back): a camera turning for four frames at 1 spp, then standing for three more
/// samples. Both keep their own history; they agree to a small fraction of what they change.
#[test]
fn gpu_svgf_matches_the_cpu_filter() {
    let Some(g) = gpu() else { return };
    let (scene, cam0) = materials_room();
    let (w, h) = (64, 48);
    let up = GpuScene::upload(&g, &scene).unwrap();
    let mut gt = GpuPathTracer::new(&g, &up, &cam0, w, h, GiSettings::default()).unwrap();
    let p = SvgfParams::default();
    let mut cpu = Svgf::new(w, h, p);
    let mut cam = cam0;
    for k in 0..7u32 {
        if k < 4 {
            let q = svo::glam::Quat::from_rotation_z((k as f32).to_radians());
            cam = Camera { eye: cam0.target + q * (cam0.eye - cam0.target), ..cam0 };
            if k > 0 {
                gt.restart(&cam, u64::from(k) + 1).unwrap();
            }
        }
        gt.add_sample();
        let on_gpu = gt.svgf(&p).unwrap();
        let (noisy, f) = (gt.radiance().unwrap(), gt.features().unwrap());
        let (on_cpu, stats) = cpu.filter(&cam.basis(w, h).unwrap(), &noisy, &f, gt.spp());
        let mean = |a: &[Vec3], b: &[Vec3]| {
            a.iter().zip(b).map(|(x, y)| (*x - *y).abs().max_element()).sum::<f32>() / a.len() as f32
        };
        let (diff, change) = (mean(&on_gpu, &on_cpu), mean(&noisy, &on_cpu));
        eprintln!(
            "frame {k}, {} spp: GPU vs CPU svgf {diff:.2e}, the filter changes pixels by {change:.2e}; history on {} of {} pixels",
            gt.spp(),
            stats.history_pixels,
            stats.surface_pixels
        );
        assert!(change > 0.01, "the filter does something");
        assert!(diff < 0.01 * change, "frame {k}: GPU and CPU filters differ by {diff}");
    }
}

/// Restarting from another camera gives exactly what a new tracer from that camera gives.
#[test]
fn restart_equals_a_fresh_tracer() {
    let Some(g) = gpu() else { return };
    let (scene, cam) = materials_room();
    let other = Camera { eye: Vec3::new(6.0, -10.0, 20.0), ..cam };
    let up = GpuScene::upload(&g, &scene).unwrap();
    let settings = GiSettings { seed: 9, ..GiSettings::default() };
    let mut reused = GpuPathTracer::new(&g, &up, &cam, 40, 30, settings).unwrap();
    for _ in 0..3 {
        reused.add_sample();
    }
    reused.restart(&other, 9).unwrap();
    let mut fresh = GpuPathTracer::new(&g, &up, &other, 40, 30, settings).unwrap();
    for _ in 0..3 {
        reused.add_sample();
        fresh.add_sample();
    }
    assert_eq!(reused.spp(), 3);
    assert_eq!(reused.radiance().unwrap(), fresh.radiance().unwrap());
    assert_eq!(reused.features().unwrap().albedo, fresh.features().unwrap().albedo);
}
