//! `svoray render`: scene, camera, a GPU or CPU render (single-hit modes or path tracing), image.

use crate::backend::Device;
use crate::cli::{GiArgs, RenderArgs};
use crate::config::Config;
use crate::output::{check_output, write_frame};
use anyhow::Result;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::Path;
use std::time::Instant;
use svo_core::{Backend, Denoiser, Frame, Progressive, Shown, SvgfParams, Technique};
use svo_cpu::CpuBackend;
use svo_scene::{Camera, Orbit};

/// Runs `svoray render`.
pub fn run(args: RenderArgs, budget: &svo_scene::Budget, mesh: &crate::cli::SceneArgs) -> Result<()> {
    let spec = crate::config::spec(args.scene.as_deref(), mesh)?;
    let mut linear = false;
    for (i, path) in args.output.iter().enumerate() {
        linear |= check_output(path, &["png", "exr"], spec.file())? == "exr";
        anyhow::ensure!(!args.output[..i].contains(path), "{}: named twice as an output", path.display());
    }
    let protect = spec.file().map(Path::to_path_buf);
    let config = Config::for_render(&args, spec, budget, linear)?;
    let scene = &config.scene;
    let stats = scene.octree.stats();
    println!(
        "scene {}: {} voxels, {} grids, {:.1} MiB ({:.2} bytes/voxel), {} in {:.1} ms",
        scene.name,
        stats.voxels,
        stats.grids,
        stats.bytes as f64 / (1024.0 * 1024.0),
        stats.bytes_per_voxel,
        if scene.octree.is_mapped() { "opened (mapped)" } else { "built" },
        config.build_ms
    );
    let start = Instant::now();
    let backend = config.backend()?;
    let setup_ms = start.elapsed().as_secs_f64() * 1e3;
    if let Some(frames) = args.orbit_frames {
        anyhow::ensure!(
            args.camera.eye.is_none(),
            "--orbit-frames moves the camera along the orbit: it cannot be used with --eye"
        );
        // Frames are written as they are made: an octree file is checked before the first.
        crate::config::check_file(&config.spec, scene)?;
        return orbit(&*backend, &config, &args, frames, protect.as_deref());
    }
    if config.denoiser == Denoiser::Svgf && config.technique != Technique::PathTrace {
        anyhow::bail!("--denoise svgf filters path-traced frames: use it with --mode gi");
    }
    let frame = match config.technique {
        Technique::Direct(_) => match single(&*backend, &config, setup_ms) {
            Ok(frame) => frame,
            // `auto` only took a hardware GPU; if it fails, the CPU still can.
            Err(e) if !backend.is_cpu() && config.device.device() == Device::Auto => {
                crate::backend::note(&e);
                let cpu = CpuBackend::new(config.threads).map_err(anyhow::Error::from_boxed)?;
                single(&cpu, &config, 0.0)?
            }
            Err(e) => return Err(e),
        },
        Technique::PathTrace => gi(&*backend, &config, &args.gi)?,
    };
    // An octree file was traced before its cells were checked (rays are safe on any cells):
    // nothing is written from one that fails.
    crate::config::check_file(&config.spec, scene)?;
    for path in &args.output {
        write_frame(path, &frame, protect.as_deref())?;
        println!("wrote {}", display(path));
    }
    Ok(())
}

/// One single-hit frame on `backend`, with what it cost printed.
fn single(backend: &dyn Backend, config: &Config, setup_ms: f64) -> Result<Frame> {
    let opts = &config.render;
    let uploaded = backend.upload(config.scene.clone()).map_err(anyhow::Error::from_boxed)?;
    let start = Instant::now();
    let out = uploaded.render(&config.camera, opts).map_err(anyhow::Error::from_boxed)?;
    let took = start.elapsed();
    let (w, h) = (opts.width, opts.height);
    let s = out.frame.stats;
    if backend.is_cpu() {
        println!(
            "rendered {w}x{h} {} on {} in {:.1} ms: {:.2} Mrays/s, {:.1}% hit, {:.1} steps/ray (max {}); {}",
            opts.mode.name(),
            backend.label(),
            took.as_secs_f64() * 1e3,
            s.rays as f64 / took.as_secs_f64() / 1e6,
            100.0 * s.hits as f64 / (f64::from(w) * f64::from(h)),
            s.steps as f64 / (f64::from(w) * f64::from(h)),
            s.max_steps,
            out.detail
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
/// `g` gives the sample budget (`--spp`, `--time`) and the exposure.
fn gi(backend: &dyn Backend, config: &Config, g: &GiArgs) -> Result<Frame> {
    let ((w, h), settings, cam, linear) = (config.size, config.gi, &config.camera, config.render.linear);
    if config.denoiser == Denoiser::Oidn && !cfg!(feature = "oidn") {
        // Fail before spending the render time.
        return Err(svo_cpu::DenoiseError::OidnMissing.into());
    }
    let boxed = anyhow::Error::from_boxed;
    let uploaded = backend.upload(config.scene.clone()).map_err(boxed)?;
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
            settings.max_bounces
        ),
        None => println!(
            "path traced {w}x{h} at {spp} spp on {} in {took:.2} s: {:.2} M samples/s",
            backend.label(),
            px * f64::from(spp) / took / 1e6
        ),
    }
    let t_denoise = Instant::now();
    let radiance = filtered(&mut *tracer, config.denoiser, &svgf_params(g))?;
    if config.denoiser != Denoiser::None {
        println!("denoised ({}) in {:.1} ms", config.denoiser.name(), t_denoise.elapsed().as_secs_f64() * 1e3);
    }
    let scale = g.exposure.exp2();
    let radiance: Vec<_> = radiance.into_iter().map(|l| l * scale).collect();
    Ok(Frame::from_radiance(w, h, &radiance, linear))
}

/// The tracer's image through `denoiser` (SVGF with `svgf`, keeping its history in the tracer).
pub fn filtered(tracer: &mut dyn Progressive, denoiser: Denoiser, svgf: &SvgfParams) -> Result<Vec<glam::Vec3>> {
    let boxed = anyhow::Error::from_boxed;
    let (w, h) = tracer.size();
    let shown = match denoiser {
        Denoiser::None => Shown::Plain,
        Denoiser::Atrous => Shown::Atrous(svo_core::AtrousParams::default()),
        Denoiser::Svgf => Shown::Svgf(*svgf),
        // Open Image Denoise runs on the CPU, on any tracer's image and guides.
        Denoiser::Oidn => {
            let (r, f) = (tracer.radiance().map_err(boxed)?, tracer.features().map_err(boxed)?);
            return Ok(svo_cpu::denoise(Denoiser::Oidn, &r, &f, w, h)?);
        }
    };
    shown.image(tracer).map_err(boxed)
}

/// The spatiotemporal filter's settings from the flags.
fn svgf_params(g: &GiArgs) -> SvgfParams {
    SvgfParams { alpha: g.svgf_alpha, ..SvgfParams::default() }
}

/// The camera of frame `k` of `--orbit-frames`: the orbit's yaw advanced by `k * step`
/// degrees, about the point looked at, with the flags' up and field of view.
pub fn orbit_camera(config: &Config, k: u32, step: f32) -> Camera {
    let orbit = Orbit { yaw_deg: config.orbit.yaw_deg + k as f32 * step, ..config.orbit };
    let centre = Camera::orbit(config.scene.extent, config.orbit).target;
    let mut cam = Camera::orbit(config.scene.extent, orbit);
    cam.eye += config.camera.target - centre;
    Camera { target: config.camera.target, up: config.camera.up, fov_deg: config.camera.fov_deg, ..cam }
}

/// `path` numbered for frame `k`: `render.png` → `render-0007.png`.
fn numbered(path: &Path, k: u32) -> std::path::PathBuf {
    let stem = path.file_stem().map_or_else(|| "frame".into(), |s| s.to_string_lossy().into_owned());
    let ext = path.extension().map_or_else(String::new, |e| format!(".{}", e.to_string_lossy()));
    path.with_file_name(format!("{stem}-{k:04}{ext}"))
}

/// `--orbit-frames`: `frames` frames along the orbit, each written to the numbered outputs.
fn orbit(backend: &dyn Backend, config: &Config, args: &RenderArgs, frames: u32, protect: Option<&Path>) -> Result<()> {
    let boxed = anyhow::Error::from_boxed;
    let ((w, h), settings, linear) = (config.size, config.gi, config.render.linear);
    if config.denoiser == Denoiser::Oidn && !cfg!(feature = "oidn") {
        return Err(svo_cpu::DenoiseError::OidnMissing.into());
    }
    let uploaded = backend.upload(config.scene.clone()).map_err(boxed)?;
    let path_traced = config.technique == Technique::PathTrace;
    if config.denoiser == Denoiser::Svgf && !path_traced {
        anyhow::bail!("--denoise svgf filters path-traced frames: use it with --mode gi");
    }
    let mut tracer: Option<Box<dyn Progressive + '_>> = None;
    let params = svgf_params(&args.gi);
    let (mut trace_s, mut filter_s) = (0.0, 0.0);
    let bar = ProgressBar::new(u64::from(frames));
    bar.set_style(ProgressStyle::with_template(
        "{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} frames  eta {eta}",
    )?);
    for k in 0..frames {
        let cam = orbit_camera(config, k, args.orbit_step);
        let frame = if path_traced {
            let t0 = Instant::now();
            // A new seed each frame: the noise must change for frames to add up.
            let seed = settings.seed.wrapping_add(u64::from(k));
            let t = match tracer.as_mut() {
                Some(t) => {
                    t.restart(&cam, seed).map_err(boxed)?;
                    t
                }
                None => tracer.insert(
                    uploaded.path_tracer(&cam, w, h, svo_core::GiSettings { seed, ..settings }).map_err(boxed)?,
                ),
            };
            for _ in 0..args.gi.spp {
                t.add_sample().map_err(boxed)?;
            }
            let t1 = Instant::now();
            let radiance = filtered(&mut **t, config.denoiser, &params)?;
            trace_s += (t1 - t0).as_secs_f64();
            filter_s += t1.elapsed().as_secs_f64();
            let scale = args.gi.exposure.exp2();
            let radiance: Vec<_> = radiance.into_iter().map(|l| l * scale).collect();
            Frame::from_radiance(w, h, &radiance, linear)
        } else {
            let t0 = Instant::now();
            let f = uploaded.render(&cam, &config.render).map_err(boxed)?.frame;
            trace_s += t0.elapsed().as_secs_f64();
            f
        };
        for path in &args.output {
            write_frame(&numbered(path, k), &frame, protect)?;
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    let n = f64::from(frames);
    println!(
        "rendered {frames} frames of {w}x{h} along the orbit ({} degrees a frame) on {}: {:.1} ms a frame tracing{}",
        args.orbit_step,
        backend.label(),
        trace_s / n * 1e3,
        if config.denoiser != Denoiser::None && path_traced {
            format!(", {:.1} ms filtering ({})", filter_s / n * 1e3, config.denoiser.name())
        } else {
            String::new()
        }
    );
    for path in &args.output {
        println!("wrote {} .. {}", display(&numbered(path, 0)), display(&numbered(path, frames - 1)));
    }
    Ok(())
}

fn display(p: &Path) -> String {
    p.display().to_string()
}
