//! `svoray bench`: timed frames of one configuration, or the design's Table 1 (`--table`) with
//! its figure 4 (frame time per pixel against pixel count, log-log, as SVG).

use crate::cli::{BenchArgs, BenchMode};
use crate::render::camera;
use anyhow::{Result, bail};
use std::time::Instant;
use svo_core::{AtrousParams, Denoiser, GiSettings, Mode, RenderOptions};
use svo_cpu::PathTracer;
use svo_gpu::{GpuDevice, GpuPathTracer, GpuRenderer, GpuScene};
use svo_scene::{Camera, Scene, SceneSpec};

/// The resolutions of the design's Table 1.
const TABLE_SIZES: [(u32, u32); 4] = [(1280, 720), (1920, 1080), (2560, 1440), (3840, 2160)];

/// Timings of one configuration.
#[derive(Clone, Debug)]
struct Timing {
    median_ms: f64,
    min_ms: f64,
    max_ms: f64,
    /// Rays per frame (primary rays for single-hit modes; every ray for gi on the CPU).
    rays: f64,
    /// The GPU pass alone (timestamp queries), median, where measured.
    gpu_ms: Option<f64>,
}

fn summarize(mut ms: Vec<f64>, rays: f64, gpu: Vec<f64>) -> Timing {
    ms.sort_by(f64::total_cmp);
    let median =
        |v: &[f64]| if v.len() % 2 == 1 { v[v.len() / 2] } else { (v[v.len() / 2 - 1] + v[v.len() / 2]) / 2.0 };
    let mut gpu = gpu;
    gpu.sort_by(f64::total_cmp);
    Timing {
        median_ms: median(&ms),
        min_ms: ms[0],
        max_ms: ms[ms.len() - 1],
        rays,
        gpu_ms: (!gpu.is_empty()).then(|| median(&gpu)),
    }
}

/// Where frames run.
enum Where<'a> {
    Cpu,
    /// The renderer (and its device) with the scene already uploaded: the upload is not part of
    /// a frame.
    Gpu(&'a GpuRenderer, &'a GpuScene),
}

/// How a configuration is traced: the walk of primary rays, the denoiser of `gi-denoise`.
#[derive(Clone, Copy)]
struct Variant {
    float: bool,
    denoiser: Denoiser,
}

/// The fixed-point walk and the à-trous denoiser.
const PLAIN: Variant = Variant { float: false, denoiser: Denoiser::Atrous };

/// Runs one warm-up frame and `frames` timed ones. GPU path tracing builds its pipeline in the
/// warm-up frame and restarts it for each timed one.
fn time_frames(
    scene: &Scene,
    cam: &Camera,
    mode: BenchMode,
    (w, h): (u32, u32),
    frames: u32,
    at: &Where,
    variant: Variant,
) -> Result<Timing> {
    let mut ms = Vec::new();
    let mut gpu_ms = Vec::new();
    let mut rays = 0.0;
    let single =
        |m: Mode| RenderOptions { width: w, height: h, mode: m, float_traversal: variant.float, ..Default::default() };
    let mut gpu_tracer: Option<GpuPathTracer> = None;
    for i in 0..=frames {
        let start = Instant::now();
        let frame_rays = match (mode, at) {
            (BenchMode::Primary | BenchMode::Shaded, Where::Cpu) => {
                let m = if mode == BenchMode::Primary { Mode::Primary } else { Mode::Shaded };
                svo_cpu::render(scene, cam, &single(m))?.stats.rays as f64
            }
            (BenchMode::Primary | BenchMode::Shaded, Where::Gpu(r, uploaded)) => {
                let m = if mode == BenchMode::Primary { Mode::Primary } else { Mode::Shaded };
                let out = r.render_uploaded(uploaded, cam, &single(m))?;
                if i > 0
                    && let Some(g) = out.timings.gpu_ms
                {
                    gpu_ms.push(g);
                }
                out.frame.stats.rays as f64
            }
            (BenchMode::Gi | BenchMode::GiDenoise, Where::Cpu) => {
                let mut t =
                    PathTracer::new(scene, cam, w, h, GiSettings { seed: u64::from(i), ..GiSettings::default() })?;
                t.add_sample();
                if mode == BenchMode::GiDenoise {
                    svo_cpu::denoise(variant.denoiser, &t.radiance(), &t.features(), w, h)?;
                }
                t.rays() as f64
            }
            (BenchMode::Gi | BenchMode::GiDenoise, Where::Gpu(r, uploaded)) => {
                let t = match &mut gpu_tracer {
                    Some(t) => {
                        t.restart(cam, u64::from(i))?;
                        t
                    }
                    None => gpu_tracer.insert(GpuPathTracer::new(
                        r.device(),
                        uploaded,
                        cam,
                        w,
                        h,
                        GiSettings { seed: u64::from(i), ..GiSettings::default() },
                    )?),
                };
                t.add_sample();
                if mode == BenchMode::GiDenoise {
                    t.denoised(&AtrousParams::default())?;
                } else {
                    t.radiance()?;
                }
                f64::from(w) * f64::from(h)
            }
        };
        if i > 0 {
            ms.push(start.elapsed().as_secs_f64() * 1e3);
            rays = frame_rays;
        }
    }
    Ok(summarize(ms, rays, gpu_ms))
}

/// Runs `svoray bench`.
pub fn run(args: BenchArgs, budget: &svo_scene::Budget) -> Result<()> {
    let spec = SceneSpec::parse_or_default(args.scene.as_deref())?;
    let start = Instant::now();
    let scene = svo_scene::load_with(&spec, budget)?;
    let build_ms = start.elapsed().as_secs_f64() * 1e3;
    // The camera of ../shared/peers by default, so rows compare with Embree's; the table's
    // sizes share it.
    let cam = camera(&args.camera, &scene, args.size, Some(svo_scene::Orbit::default().dist));
    let pool = crate::render::thread_pool(args.threads)?;
    let threads = pool.current_num_threads();
    let stats = scene.octree.stats();
    if args.table {
        return pool.install(|| table(&args, &scene, &cam, build_ms, threads));
    }
    let gpu = match args.device.as_str() {
        "gpu" => {
            let r = GpuRenderer::new(GpuDevice::open(args.adapter.as_deref())?)?;
            let uploaded = r.upload(&scene)?;
            Some((r, uploaded))
        }
        _ => None,
    };
    let at = match &gpu {
        Some((r, u)) => Where::Gpu(r, u),
        None => Where::Cpu,
    };
    let device_label = gpu.as_ref().map_or(format!("CPU ({threads} threads)"), |(r, _)| r.device().summary.label());
    let t = pool.install(|| {
        time_frames(&scene, &cam, args.mode, args.size, args.frames, &at, Variant { float: args.float, ..PLAIN })
    })?;
    let (w, h) = args.size;
    let mrays = t.rays / (t.median_ms / 1e3) / 1e6;
    if args.json {
        let v = serde_json::json!({
            "scene": scene.name,
            "mode": args.mode.name(),
            "traversal": if args.float { "float" } else { "fixed-point" },
            "device": device_label,
            "threads": threads,
            "width": w,
            "height": h,
            "frames": args.frames,
            "median_ms": t.median_ms,
            "min_ms": t.min_ms,
            "max_ms": t.max_ms,
            "gpu_pass_ms": t.gpu_ms,
            "mrays_per_s": mrays,
            "build_ms": build_ms,
            "voxels": stats.voxels,
            "bytes_per_voxel": stats.bytes_per_voxel,
        });
        println!("{v}");
    } else {
        println!(
            "{} {} {w}x{h} on {device_label}, {} frames after 1 warm-up: median {:.2} ms, min {:.2}, max {:.2}; {:.2} Mrays/s{}",
            scene.name,
            args.mode.name(),
            args.frames,
            t.median_ms,
            t.min_ms,
            t.max_ms,
            mrays,
            t.gpu_ms.map_or(String::new(), |g| format!("; GPU pass {g:.2} ms"))
        );
        println!(
            "octree: {} voxels, {:.2} bytes/voxel, built in {build_ms:.1} ms ({:.1} M voxels/s)",
            stats.voxels,
            stats.bytes_per_voxel,
            stats.voxels as f64 / build_ms * 1e-3
        );
    }
    Ok(())
}

/// A column of the table: how to time one resolution.
type Column<'a> = Box<dyn Fn((u32, u32)) -> Result<Timing> + 'a>;

/// The design's Table 1: frames per second per configuration and resolution, plus the
/// fixed-point against float traversal on the same primary frames, and figure 4.
fn table(args: &BenchArgs, scene: &Scene, cam: &Camera, build_ms: f64, threads: usize) -> Result<()> {
    let sizes: Vec<(u32, u32)> = args.sizes.clone().unwrap_or(TABLE_SIZES.to_vec());
    if sizes.is_empty() {
        bail!("--sizes is empty");
    }
    let gpu = match GpuDevice::open(args.adapter.as_deref()).ok().map(GpuRenderer::new).transpose()? {
        Some(r) => {
            let uploaded = r.upload(scene)?;
            Some((r, uploaded))
        }
        None => None,
    };
    let gpu_label = gpu.as_ref().map_or("no adapter".to_string(), |(r, _)| r.device().summary.label());
    let mut columns: Vec<(String, Column)> = vec![
        (
            "CPU shaded".into(),
            Box::new(|s| time_frames(scene, cam, BenchMode::Shaded, s, args.frames, &Where::Cpu, PLAIN)),
        ),
        (
            "CPU GI 1 spp".into(),
            Box::new(|s| time_frames(scene, cam, BenchMode::Gi, s, args.frames, &Where::Cpu, PLAIN)),
        ),
        (
            "CPU GI + à-trous".into(),
            Box::new(|s| time_frames(scene, cam, BenchMode::GiDenoise, s, args.frames, &Where::Cpu, PLAIN)),
        ),
    ];
    if cfg!(feature = "oidn") {
        let oidn = Variant { denoiser: Denoiser::Oidn, ..PLAIN };
        columns.push((
            "CPU GI + OIDN".into(),
            Box::new(move |s| time_frames(scene, cam, BenchMode::GiDenoise, s, args.frames, &Where::Cpu, oidn)),
        ));
    }
    if let Some((r, u)) = &gpu {
        let at = Where::Gpu(r, u);
        columns.push((
            "GPU shaded".to_string(),
            Box::new(move |s| time_frames(scene, cam, BenchMode::Shaded, s, args.frames, &at, PLAIN)),
        ));
    }
    let mut rows: Vec<Vec<Timing>> = Vec::new();
    let mut int_float = Vec::new();
    for &s in &sizes {
        let mut row = Vec::new();
        for (_, f) in &columns {
            row.push(f(s)?);
        }
        rows.push(row);
        let fixed = time_frames(scene, cam, BenchMode::Primary, s, args.frames, &Where::Cpu, PLAIN)?;
        let float =
            time_frames(scene, cam, BenchMode::Primary, s, args.frames, &Where::Cpu, Variant { float: true, ..PLAIN })?;
        int_float.push((fixed.median_ms, float.median_ms));
    }
    println!(
        "Table 1: frames per second, {} ({threads} CPU threads; GPU: {gpu_label}); build {build_ms:.0} ms",
        scene.name
    );
    print!("{:<11}", "resolution");
    for (name, _) in &columns {
        print!(" | {name:>18}");
    }
    println!(" | primary fixed/float ms");
    for (i, &(w, h)) in sizes.iter().enumerate() {
        print!("{:<11}", format!("{w}x{h}"));
        for t in &rows[i] {
            print!(" | {:>18.2}", 1e3 / t.median_ms);
        }
        let (a, b) = int_float[i];
        println!(" | {a:.1} / {b:.1} ({:+.0}%)", (b / a - 1.0) * 100.0);
    }
    if gpu.is_none() {
        println!("(no GPU adapter: the GPU column is left out)");
    }
    let series: Vec<(String, Vec<(f64, f64)>)> = columns
        .iter()
        .enumerate()
        .map(|(c, (name, _))| {
            let pts = sizes
                .iter()
                .enumerate()
                .map(|(i, &(w, h))| {
                    let px = f64::from(w) * f64::from(h);
                    (px, rows[i][c].median_ms * 1e6 / px)
                })
                .collect();
            (name.clone(), pts)
        })
        .collect();
    let svg = crate::plot::log_log_svg(
        &format!("Frame time per pixel, {}", scene.name),
        "pixels per frame",
        "ns per pixel",
        &series,
    );
    crate::output::write_bytes(&args.figure, "svg", svg.as_bytes(), None)?;
    println!("wrote {}", args.figure.display());
    Ok(())
}
