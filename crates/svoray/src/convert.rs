//! `svoray convert`: any scene to a MagicaVoxel .vox file.

use crate::cli::ConvertArgs;
use crate::output::{check_output, write_bytes};
use anyhow::Result;

/// Runs `svoray convert`.
pub fn run(args: ConvertArgs, budget: &svo_scene::Budget, mesh: &crate::cli::MeshArgs) -> Result<()> {
    let spec = crate::config::spec(Some(&args.scene), mesh)?;
    let protect = spec.file();
    check_output(&args.output, &["vox"], protect)?;
    let scene = crate::config::build_scene(&spec, budget)?;
    let bytes = svo_scene::write_vox(&scene)?;
    write_bytes(&args.output, "vox", &bytes, protect)?;
    println!(
        "wrote {} ({} voxels, extent {} x {} x {}, {} bytes)",
        args.output.display(),
        scene.octree.voxel_count(),
        scene.extent.x,
        scene.extent.y,
        scene.extent.z,
        bytes.len()
    );
    Ok(())
}
