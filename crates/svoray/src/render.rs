//! `svoray render`: scene, camera, a GPU or CPU render (single-hit modes or path tracing), image.

use crate::backend::Device;
use crate::cli::{GiArgs, RenderArgs};
use crate::config::Config;
use crate::output::{check_output, write_frame};
use anyhow::Result;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::Path;
use std::time::Instant;
use svo_core::{Backend, Denoiser, Frame, Technique};
use svo_cpu::CpuBackend;

/// Runs `svoray render`.
pub fn run(args: RenderArgs, budget: &svo_scene::Budget, mesh: &crate::cli::MeshArgs) -> Result<()> {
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
    let radiance = match config.denoiser {
        Denoiser::None => tracer.radiance().map_err(boxed)?,
        Denoiser::Atrous => tracer.atrous(&svo_core::AtrousParams::default()).map_err(boxed)?,
        Denoiser::Oidn => {
            let (r, f) = (tracer.radiance().map_err(boxed)?, tracer.features().map_err(boxed)?);
            svo_cpu::denoise(Denoiser::Oidn, &r, &f, w, h)?
        }
    };
    if config.denoiser != Denoiser::None {
        println!("denoised ({:?}) in {:.1} ms", config.denoiser, t_denoise.elapsed().as_secs_f64() * 1e3);
    }
    let scale = g.exposure.exp2();
    let radiance: Vec<_> = radiance.into_iter().map(|l| l * scale).collect();
    Ok(Frame::from_radiance(w, h, &radiance, linear))
}

fn display(p: &Path) -> String {
    p.display().to_string()
}
