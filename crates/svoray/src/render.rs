//! `svoray render`: scene, camera, CPU render, PNG.

use crate::cli::{CameraArgs, RenderArgs};
use crate::output::{check_output, write_frame};
use anyhow::{Context, Result};
use std::path::Path;
use std::time::Instant;
use svo_cpu::{RenderOptions, Sky};
use svo_scene::{Camera, Orbit, Scene, SceneSpec};

/// The camera the flags describe for a scene.
pub fn camera(args: &CameraArgs, scene: &Scene) -> Camera {
    let mut cam = Camera::orbit(scene.extent, Orbit { yaw_deg: args.yaw, pitch_deg: args.pitch, dist: args.dist });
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
pub fn run(args: RenderArgs) -> Result<()> {
    let spec = match &args.scene {
        Some(s) => SceneSpec::parse(s)?,
        None => SceneSpec::default_scene(),
    };
    let protect = match &spec {
        SceneSpec::File(p) => Some(p.as_path()),
        _ => None,
    };
    let ext = check_output(&args.output, &["png", "exr"], protect)?;
    let start = Instant::now();
    let scene = svo_scene::load(&spec)?;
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
    let cam = camera(&args.camera, &scene);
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
    let opts = RenderOptions { width: args.size.0, height: args.size.1, mode: args.mode, sky, linear: ext == "exr" };
    let mut pool = rayon::ThreadPoolBuilder::new();
    if let Some(n) = args.threads {
        anyhow::ensure!(n >= 1, "--threads must be at least 1");
        pool = pool.num_threads(n);
    }
    let pool = pool.build().context("cannot start the worker threads")?;
    let start = Instant::now();
    let frame = pool.install(|| svo_cpu::render(&scene, &cam, &opts))?;
    let took = start.elapsed();
    write_frame(&args.output, &frame, protect)?;
    let s = frame.stats;
    println!(
        "rendered {}x{} {} on the CPU ({} threads) in {:.1} ms: {:.2} Mrays/s, {:.1}% hit, {:.1} steps/ray (max {})",
        frame.width,
        frame.height,
        args.mode.name(),
        pool.current_num_threads(),
        took.as_secs_f64() * 1e3,
        s.rays as f64 / took.as_secs_f64() / 1e6,
        100.0 * s.hits as f64 / (frame.width as f64 * frame.height as f64),
        s.steps as f64 / (frame.width as f64 * frame.height as f64),
        s.max_steps
    );
    println!("wrote {}", display(&args.output));
    Ok(())
}

fn display(p: &Path) -> String {
    p.display().to_string()
}
