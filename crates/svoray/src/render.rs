//! `svoray render`: scene, camera, a GPU or CPU render (single-hit modes or path tracing), image.

use crate::backend::Device;
use crate::cli::{CameraArgs, GiArgs, RenderArgs};
use crate::output::{check_output, write_frame};
use anyhow::Result;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;
use svo_core::{Backend, Denoiser, Frame, GiSettings, RenderOptions, Sky, Technique};
use svo_cpu::CpuBackend;
use svo_scene::{Camera, Scene, SceneSpec};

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
    let scene = Arc::new(svo_scene::load_with(&spec, budget)?);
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
    let (w, h) = args.size;
    let start = Instant::now();
    let backend = crate::backend::choose(&args.device, args.threads)?;
    let setup_ms = start.elapsed().as_secs_f64() * 1e3;
    let frame = match args.mode {
        Technique::Direct(mode) => {
            let opts = RenderOptions { width: w, height: h, mode, sky, linear: ext == "exr", float_traversal: false };
            match single(&*backend, &scene, &cam, &opts, setup_ms) {
                Ok(frame) => frame,
                // `auto` only took a hardware GPU; if it fails, the CPU still can.
                Err(e) if !backend.is_cpu() && args.device.device() == Device::Auto => {
                    crate::backend::note(&e);
                    let cpu = CpuBackend::new(args.threads).map_err(anyhow::Error::from_boxed)?;
                    single(&cpu, &scene, &cam, &opts, 0.0)?
                }
                Err(e) => return Err(e),
            }
        }
        Technique::PathTrace => gi(&*backend, &scene, &cam, &args.gi, sky, (w, h), ext == "exr")?,
    };
    write_frame(&args.output, &frame, protect)?;
    println!("wrote {}", display(&args.output));
    Ok(())
}

/// One single-hit frame on `backend`, with what it cost printed.
fn single(
    backend: &dyn Backend,
    scene: &Arc<Scene>,
    cam: &Camera,
    opts: &RenderOptions,
    setup_ms: f64,
) -> Result<Frame> {
    let uploaded = backend.upload(scene.clone()).map_err(anyhow::Error::from_boxed)?;
    let start = Instant::now();
    let out = uploaded.render(cam, opts).map_err(anyhow::Error::from_boxed)?;
    let took = start.elapsed();
    let (w, h) = (opts.width, opts.height);
    let s = out.frame.stats;
    if backend.is_cpu() {
        println!(
            "rendered {w}x{h} {} on {} in {:.1} ms: {:.2} Mrays/s, {:.1}% hit, {:.1} steps/ray (max {})",
            opts.mode.name(),
            backend.label(),
            took.as_secs_f64() * 1e3,
            s.rays as f64 / took.as_secs_f64() / 1e6,
            100.0 * s.hits as f64 / (f64::from(w) * f64::from(h)),
            s.steps as f64 / (f64::from(w) * f64::from(h)),
            s.max_steps
        );
    } else {
        let pass = out.pass_ms.map_or("no timestamp queries".to_string(), |g| format!("GPU pass {g:.2} ms"));
        println!(
            "rendered {w}x{h} {} on {} ({pass}; {}; device and pipeline {setup_ms:.0} ms)",
            opts.mode.name(),
            backend.label(),
            out.detail
        );
    }
    Ok(out.frame)
}

/// Path traces progressively on `backend` (with a progress bar on a terminal), then denoises,
/// then applies the exposure.
fn gi(
    backend: &dyn Backend,
    scene: &Arc<Scene>,
    cam: &Camera,
    g: &GiArgs,
    sky: Sky,
    (w, h): (u32, u32),
    linear: bool,
) -> Result<Frame> {
    let settings = GiSettings { max_bounces: g.bounces, seed: g.seed, sky, ..GiSettings::default() };
    if g.denoise == Denoiser::Oidn && !cfg!(feature = "oidn") {
        // Fail before spending the render time.
        return Err(svo_cpu::DenoiseError::OidnMissing.into());
    }
    let boxed = anyhow::Error::from_boxed;
    let uploaded = backend.upload(scene.clone()).map_err(boxed)?;
    let mut tracer = uploaded.path_tracer(cam, w, h, settings).map_err(boxed)?;
    let bar = match g.time {
        Some(_) => ProgressBar::new_spinner(),
        None => ProgressBar::new(u64::from(g.spp)),
    };
    bar.set_style(
        ProgressStyle::with_template("{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} spp  {msg}  eta {eta}")
            .expect("a valid template"),
    );
    let start = Instant::now();
    let px = f64::from(w) * f64::from(h);
    // Samples until the budget (count or time) is spent.
    let spp = loop {
        tracer.add_sample().map_err(boxed)?;
        let spp = tracer.spp();
        bar.set_position(u64::from(spp));
        let secs = start.elapsed().as_secs_f64().max(1e-9);
        bar.set_message(match tracer.rays() {
            Some(r) => format!("{:.2} Mrays/s", r as f64 / secs / 1e6),
            None => format!("{:.1} spp/s", f64::from(spp) / secs),
        });
        let done = match g.time {
            Some(t) => start.elapsed().as_secs_f64() >= t,
            None => spp >= g.spp,
        };
        if done {
            break spp;
        }
    };
    bar.finish_and_clear();
    let took = start.elapsed().as_secs_f64();
    match tracer.rays() {
        Some(rays) => println!(
            "path traced {w}x{h} at {spp} spp on {} in {took:.2} s: {:.2} Mrays/s ({rays} rays, {} bounces max)",
            backend.label(),
            rays as f64 / took / 1e6,
            g.bounces
        ),
        None => println!(
            "path traced {w}x{h} at {spp} spp on {} in {took:.2} s: {:.2} M samples/s",
            backend.label(),
            px * f64::from(spp) / took / 1e6
        ),
    }
    let t_denoise = Instant::now();
    let radiance = match g.denoise {
        Denoiser::None => tracer.radiance().map_err(boxed)?,
        Denoiser::Atrous => tracer.atrous(&svo_core::AtrousParams::default()).map_err(boxed)?,
        Denoiser::Oidn => {
            let (r, f) = (tracer.radiance().map_err(boxed)?, tracer.features().map_err(boxed)?);
            svo_cpu::denoise(Denoiser::Oidn, &r, &f, w, h)?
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
