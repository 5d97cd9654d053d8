//! The library in a few lines: build an octree, pack it, trace rays, read the mip cells.
//!
//! `cargo run --release -p svo --example trace_a_sphere`

use svo::glam::Vec3;
use svo::{Octree, PackedOctree, Ray, Span, Voxel};

fn main() -> Result<(), svo::SvoError> {
    // A ball of radius 20 in a 64^3 cube, coloured by height.
    let mut tree = Octree::new(6)?;
    for z in 0..64u32 {
        for y in 0..64u32 {
            for x in 0..64u32 {
                let p = Vec3::new(x as f32, y as f32, z as f32) + 0.5 - Vec3::splat(32.0);
                if p.length() < 20.0 {
                    tree.insert(x, y, z, Voxel::rgb((z * 4) as u8, 120, 255 - (z * 4) as u8))?;
                }
            }
        }
    }
    let packed = PackedOctree::from_octree(&tree)?;
    let s = packed.stats();
    println!("{} voxels in {} grids, {} bytes ({:.2} bytes/voxel)", s.voxels, s.grids, s.bytes, s.bytes_per_voxel);

    // A ray from outside along +x through the centre hits the ball's surface at x = 12.
    let ray = Ray::new(Vec3::new(-10.0, 32.0, 32.0), Vec3::X);
    if let Some(hit) = packed.trace(&ray, Span::default()) {
        println!("hit voxel {} at t = {} (normal {}), {} steps", hit.coord, hit.t, hit.normal, hit.steps);
    }
    // A shadow query and the exit from inside the ball.
    println!(
        "occluded towards +z from the centre: {}",
        packed.occluded(&Ray::new(Vec3::splat(32.0), Vec3::Z), Span::default())
    );
    if let Some(exit) = packed.trace_exit(&Ray::new(Vec3::splat(32.0), Vec3::Z), Span::default(), |_| true) {
        println!("a ray from the centre leaves the ball at t = {} through {}", exit.t, exit.normal);
    }
    let m = packed.root_mip();
    println!("root mip: average colour {:?}, coverage {}/255", m.color, m.coverage);
    Ok(())
}
