//! `svoray render`: scene, camera, a GPU or CPU render (single-hit modes or path tracing), image.

use crate::cli::{CameraArgs, GiArgs, RenderArgs};
use crate::output::{check_output, write_frame};
use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::Path;
use std::time::Instant;
use svo_core::{Denoiser, Frame, GiSettings, RenderOptions, Sky, Technique};
use svo_cpu::PathTracer;
use svo_gpu::{GpuDevice, GpuError, GpuPathTracer, GpuRenderer, GpuScene};
use svo_scene::{Camera, Scene, SceneSpec};

/// A pool of `threads` workers (default: all cores).
pub fn thread_pool(threads: Option<usize>) -> Result<rayon::ThreadPool> {
    let mut pool = rayon::ThreadPoolBuilder::new();
    if let Some(n) = threads {
        anyhow::ensure!(n >= 1, "--threads must be at least 1");
        pool = pool.num_threads(n);
    }
    pool.build().context("cannot start the worker threads")
}

/// The camera the flags describe for a scene and an image of `size`; without `--dist` the orbit
/// stands at `default_dist`, or where it frames the whole scene when that is `None`.
pub fn camera(args: &CameraArgs, scene: &Scene, size: (u32, u32), default_dist: Option<f32>) -> Camera {
    let mut orbit = args.orbit.orbit(scene.extent, args.fov, size.0 as f32 / size.1 as f32);
    if let (None, Some(d)) = (args.orbit.dist, default_dist) {
        orbit.dist = d;
    }
    let mut cam = Camera::orbit(scene.extent, orbit);
    if let Some(eye) = args.eye {
        cam.eye = eye;
    }
    if let Some(target) = args.target {
        cam.target = target;
    }
    cam.up = args.up;
    cam.fov_deg = args.fov;
    cam
}

/// Runs `svoray render`.
pub fn run(args: RenderArgs, budget: &svo_scene::Budget) -> Result<()> {
    let spec = SceneSpec::parse_or_default(args.scene.as_deref())?;
    let protect = spec.file();
    let ext = check_output(&args.output, &["png", "exr"], protect)?;
    let start = Instant::now();
    let scene = svo_scene::load_with(&spec, budget)?;
    let build = start.elapsed();
    let stats = scene.octree.stats();
    println!(
        "scene {}: {} voxels, {} grids, {:.1} MiB ({:.2} bytes/voxel), built in {:.1} ms",
        scene.name,
        stats.voxels,
        stats.grids,
        stats.bytes as f64 / (1024.0 * 1024.0),
        stats.bytes_per_voxel,
        build.as_secs_f64() * 1e3
    );
    let cam = camera(&args.camera, &scene, args.size, None);
    let mut sky = Sky::default();
    if let Some(sun) = args.sun {
        anyhow::ensure!(sun.length() > 0.0, "--sun must be a non-zero direction");
        sky.sun_dir = sun;
    }
    if let Some(zenith) = args.sky {
        anyhow::ensure!(zenith.min_element() >= 0.0, "--sky must be a non-negative colour");
        sky.zenith = zenith;
        sky.horizon = zenith * 0.4 + 0.6 * glam::Vec3::splat(zenith.max_element());
    }
    let pool = thread_pool(args.threads)?;
    let threads = pool.current_num_threads();
    let (w, h) = args.size;
    // Naming an adapter asks for the GPU.
    let device = if args.gpu || args.adapter.is_some() {
        "gpu"
    } else if args.cpu {
        "cpu"
    } else {
        args.device.as_str()
    };
    let gpu = choose_gpu(device, args.adapter.as_deref())?;
    let frame = match args.mode {
        Technique::Direct(mode) => {
            let opts = RenderOptions { width: w, height: h, mode, sky, linear: ext == "exr", float_traversal: false };
            let on_gpu = match gpu {
                None => None,
                Some(d) => match render_gpu(d, &scene, &cam, &opts) {
                    Ok(frame) => Some(frame),
                    Err(e) if device == "gpu" => return Err(e.into()),
                    Err(e) => {
                        println!("note: {e}; rendering on the CPU instead");
                        None
                    }
                },
            };
            match on_gpu {
                Some(frame) => frame,
                None => {
                    let start = Instant::now();
                    let frame = pool.install(|| svo_cpu::render(&scene, &cam, &opts))?;
                    let took = start.elapsed();
                    let s = frame.stats;
                    println!(
                        "rendered {w}x{h} {} on the CPU ({threads} threads) in {:.1} ms: {:.2} Mrays/s, {:.1}% hit, {:.1} steps/ray (max {})",
                        mode.name(),
                        took.as_secs_f64() * 1e3,
                        s.rays as f64 / took.as_secs_f64() / 1e6,
                        100.0 * s.hits as f64 / (f64::from(w) * f64::from(h)),
                        s.steps as f64 / (f64::from(w) * f64::from(h)),
                        s.max_steps
                    );
                    frame
                }
            }
        }
        Technique::PathTrace => pool.install(|| gi(&scene, &cam, &args.gi, sky, (w, h), ext == "exr", gpu.as_ref()))?,
    };
    write_frame(&args.output, &frame, protect)?;
    println!("wrote {}", display(&args.output));
    Ok(())
}

/// The GPU that `--device` (with `--adapter`) asks for, or `None` for the CPU. `auto` passes
/// over software adapters (lavapipe, llvmpipe: a GPU emulated on the same cores is slower than the
/// CPU renderer) and notes why it falls back; `gpu` takes any adapter and fails without one.
fn choose_gpu(device: &str, adapter: Option<&str>) -> Result<Option<GpuDevice>> {
    if device == "cpu" {
        return Ok(None);
    }
    let fallback = |why: String| {
        println!("note: {why}; rendering on the CPU instead");
        Ok(None)
    };
    match GpuDevice::open(adapter) {
        Ok(d) if device == "gpu" || !d.summary.is_software() => Ok(Some(d)),
        Ok(d) => fallback(GpuError::OnlySoftware(d.summary.label()).to_string()),
        Err(e) if device == "gpu" => Err(e.into()),
        Err(e) => fallback(e.to_string()),
    }
}

/// One frame on the GPU, with its timings printed.
fn render_gpu(gpu: GpuDevice, scene: &Scene, cam: &Camera, opts: &RenderOptions) -> Result<Frame, GpuError> {
    let start = Instant::now();
    let renderer = GpuRenderer::new(gpu)?;
    let setup = start.elapsed();
    let out = renderer.render(scene, cam, opts)?;
    let t = out.timings;
    let pass = t.gpu_ms.map_or("no timestamp queries".to_string(), |g| format!("GPU pass {g:.2} ms"));
    println!(
        "rendered {}x{} {} on {} ({pass}; upload {:.1} ms, dispatch and readback {:.1} ms; device and pipeline {:.0} ms)",
        opts.width,
        opts.height,
        opts.mode.name(),
        renderer.device().summary.label(),
        t.upload_ms,
        t.dispatch_and_readback_ms,
        setup.as_secs_f64() * 1e3
    );
    Ok(out.frame)
}

/// Path traces progressively (with a progress bar on a terminal) on the CPU or, given a device,
/// the GPU; then denoises, then applies the exposure.
fn gi(
    scene: &Scene,
    cam: &Camera,
    g: &GiArgs,
    sky: Sky,
    (w, h): (u32, u32),
    linear: bool,
    gpu: Option<&GpuDevice>,
) -> Result<Frame> {
    let settings = GiSettings { max_bounces: g.bounces, seed: g.seed, sky, ..GiSettings::default() };
    if g.denoise == Denoiser::Oidn && !cfg!(feature = "oidn") {
        // Fail before spending the render time.
        return Err(svo_cpu::DenoiseError::OidnMissing.into());
    }
    let bar = match g.time {
        Some(_) => ProgressBar::new_spinner(),
        None => ProgressBar::new(u64::from(g.spp)),
    };
    bar.set_style(
        ProgressStyle::with_template("{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} spp  {msg}  eta {eta}")
            .expect("a valid template"),
    );
    let start = Instant::now();
    // Adds samples until the budget (count or time) is spent; `rate` describes the speed so far.
    let run = |add: &mut dyn FnMut() -> u32, rate: &dyn Fn(f64) -> String| loop {
        let spp = add();
        bar.set_position(u64::from(spp));
        bar.set_message(rate(start.elapsed().as_secs_f64()));
        let done = match g.time {
            Some(t) => start.elapsed().as_secs_f64() >= t,
            None => spp >= g.spp,
        };
        if done {
            break spp;
        }
    };
    let t_denoise;
    let radiance = match gpu {
        Some(dev) => {
            let uploaded = GpuScene::upload(dev, scene)?;
            let mut tracer = GpuPathTracer::new(dev, &uploaded, cam, w, h, settings)?;
            let px = f64::from(w) * f64::from(h);
            let done = std::cell::Cell::new(0u32);
            let spp = run(
                &mut || {
                    tracer.add_sample();
                    done.set(tracer.spp());
                    tracer.spp()
                },
                &|secs| format!("{:.1} spp/s", f64::from(done.get()) / secs.max(1e-9)),
            );
            bar.finish_and_clear();
            let took = start.elapsed().as_secs_f64();
            println!(
                "path traced {w}x{h} at {spp} spp on {} in {took:.2} s: {:.2} M samples/s",
                dev.summary.label(),
                px * f64::from(spp) / took / 1e6
            );
            t_denoise = Instant::now();
            match g.denoise {
                Denoiser::None => tracer.radiance()?,
                Denoiser::Atrous => tracer.denoised(&svo_core::AtrousParams::default())?,
                Denoiser::Oidn => svo_cpu::denoise(Denoiser::Oidn, &tracer.radiance()?, &tracer.features()?, w, h)?,
            }
        }
        None => {
            let mut tracer = PathTracer::new(scene, cam, w, h, settings)?;
            let rays = std::cell::Cell::new(0u64);
            let spp = run(
                &mut || {
                    tracer.add_sample();
                    rays.set(tracer.rays());
                    tracer.spp()
                },
                &|secs| format!("{:.2} Mrays/s", rays.get() as f64 / secs.max(1e-9) / 1e6),
            );
            bar.finish_and_clear();
            let took = start.elapsed().as_secs_f64();
            println!(
                "path traced {w}x{h} at {spp} spp on the CPU in {took:.2} s: {:.2} Mrays/s ({} rays, {} bounces max)",
                tracer.rays() as f64 / took / 1e6,
                tracer.rays(),
                g.bounces
            );
            t_denoise = Instant::now();
            svo_cpu::denoise(g.denoise, &tracer.radiance(), &tracer.features(), w, h)?
        }
    };
    if g.denoise != Denoiser::None {
        println!("denoised ({:?}) in {:.1} ms", g.denoise, t_denoise.elapsed().as_secs_f64() * 1e3);
    }
    let scale = g.exposure.exp2();
    let radiance: Vec<_> = radiance.into_iter().map(|l| l * scale).collect();
    Ok(Frame::from_radiance(w, h, &radiance, linear))
}

fn display(p: &Path) -> String {
    p.display().to_string()
}
