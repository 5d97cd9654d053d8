//! `svoray info`: builds a scene and prints what its octree holds.

use crate::cli::InfoArgs;
use anyhow::Result;
use std::time::Instant;
use svo_scene::SceneSpec;

/// Runs `svoray info`.
pub fn run(args: InfoArgs) -> Result<()> {
    let spec = SceneSpec::parse(&args.scene)?;
    let start = Instant::now();
    let scene = svo_scene::load(&spec)?;
    let build = start.elapsed();
    let s = scene.octree.stats();
    let e = scene.extent;
    println!("scene           {}", scene.name);
    println!("extent          {} x {} x {} voxels", e.x, e.y, e.z);
    println!("depth           {} (cube of side {})", s.depth, scene.octree.side());
    println!("voxels          {}", s.voxels);
    println!("grids           {}", s.grids);
    println!("far pointers    {} (in {} far blocks)", s.far_pointers, s.far_blocks);
    println!("bytes           {} ({:.1} MiB)", s.bytes, s.bytes as f64 / (1024.0 * 1024.0));
    println!("bytes per voxel {:.3}", s.bytes_per_voxel);
    println!(
        "build time      {:.1} ms ({:.1} M voxels/s)",
        build.as_secs_f64() * 1e3,
        s.voxels as f64 / build.as_secs_f64() / 1e6
    );
    Ok(())
}
