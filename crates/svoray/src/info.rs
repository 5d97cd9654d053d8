//! `svoray info`: builds a scene and prints what its octree holds.

use crate::cli::InfoArgs;
use anyhow::Result;
use std::time::Instant;

/// Runs `svoray info`.
pub fn run(args: InfoArgs, budget: &svo_scene::Budget, mesh: &crate::cli::SceneArgs) -> Result<()> {
    let spec = crate::config::spec(Some(&args.scene), mesh)?;
    let start = Instant::now();
    // An octree file is opened and, here, its cells' checksum checked too.
    let svo_file = spec.octree_file();
    let scene = match svo_file {
        Some(p) => {
            let scene = svo_scene::open_svo(p, true)?;
            // `--form` applies to an octree file too (the file itself is only read).
            match &spec {
                svo_scene::SceneSpec::InForm { form, .. } => {
                    let (scene, note) = form.give(scene, budget)?;
                    if let Some(n) = note {
                        eprintln!("{n}");
                    }
                    scene
                }
                _ => scene,
            }
        }
        None => crate::config::build_scene(&spec, budget)?,
    };
    let build = start.elapsed();
    let s = scene.octree.stats();
    let e = scene.extent;
    println!("scene           {}", scene.name);
    println!("extent          {} x {} x {} voxels", e.x, e.y, e.z);
    println!("depth           {} (cube of side {})", s.depth, scene.octree.side());
    println!("voxels          {}", s.voxels);
    println!("grids           {}", s.grids);
    // `info` opens a file with its structure checked: far blocks are known.
    let far_blocks = s.far_blocks.map_or_else(|| "unknown".to_string(), |n| n.to_string());
    println!("far pointers    {} (in {far_blocks} far blocks)", s.far_pointers);
    println!("bytes           {} ({:.1} MiB)", s.bytes, s.bytes as f64 / (1024.0 * 1024.0));
    println!("bytes per voxel {:.3} ({:.3} bits)", s.bytes_per_voxel, s.bytes_per_voxel * 8.0);
    match scene.octree.skip_counts() {
        Some((empty, coded)) if coded > 0 => {
            println!("skip codes      in {coded} of {empty} empty cells (walks leave boxes of empty space at once)")
        }
        Some((empty, _)) => println!(
            "skip codes      none in {empty} empty cells{}",
            if svo_file.is_some() { " (a file written before them: `svoray build` writes them again)" } else { "" }
        ),
        None => {}
    }
    if scene.octree.is_shared() {
        let tree = scene.octree.tree_size()?;
        println!(
            "form            dag: shared subtrees; as a tree {} grids, {} bytes ({:.1}x this)",
            tree.grids,
            tree.grids * 36,
            (tree.grids * 36) as f64 / s.bytes as f64
        );
        if args.shapes {
            let start = Instant::now();
            let shape = scene.octree.shape_dag(budget.pack_options())?;
            let b = shape.stats().bytes;
            println!(
                "shape only      {} grids, {} bytes, {:.4} bits per voxel ({:.1} ms; every voxel one colour)",
                shape.grid_count(),
                b,
                b as f64 * 8.0 / s.voxels.max(1) as f64,
                start.elapsed().as_secs_f64() * 1e3
            );
        }
    } else {
        println!("form            plain (a tree)");
    }
    if svo_file.is_some() {
        println!(
            "open time       {:.1} ms (mapped; structure and checksum checked at {:.0} MB/s)",
            build.as_secs_f64() * 1e3,
            s.bytes as f64 / build.as_secs_f64() / 1e6
        );
    } else {
        println!(
            "build time      {:.1} ms ({:.1} M voxels/s)",
            build.as_secs_f64() * 1e3,
            s.voxels as f64 / build.as_secs_f64() / 1e6
        );
    }
    if let Some(peak) = peak_memory() {
        println!("peak memory     {} (resident, the whole run)", svo_scene::Bytes(peak));
    }
    println!("memory budget   {}", svo_scene::Bytes(budget.bytes));
    Ok(())
}

/// The process's peak resident memory (`VmHWM`), where the system reports it.
fn peak_memory() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let kb = status.lines().find_map(|l| l.strip_prefix("VmHWM:"))?.trim().trim_end_matches("kB").trim();
    kb.parse::<u64>().ok().map(|k| k * 1024)
}
