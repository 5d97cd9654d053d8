//! The `vct` and `vct-indirect` pixels on the CPU: the primary hit's emission, the sun exact
//! (a shadow ray), and the cone-traced indirect light of `svo_light` (six diffuse cones; a
//! specular cone for metal, weighted by metalness). Glass is shaded as diffuse.

use glam::Vec3;
use std::f32::consts::PI;
use svo::{Hit, Ray, Span};
use svo_core::color::rgb_to_linear;
use svo_core::contract::RAY_EPS;
use svo_light::indirect;
pub use svo_light::{INJECTED_BOUNCES, Radiance};
use svo_scene::{Scene, Surface};

/// The `vct` radiance of primary ray `ray`'s hit `h` (emission, the exact sun, cone-traced
/// indirect light), or with `indirect_only` the indirect term alone; `rays` counts the shadow
/// ray.
pub fn shade(radiance: &Radiance, scene: &Scene, ray: &Ray, h: &Hit, indirect_only: bool, rays: &mut u64) -> Vec3 {
    let octree = &scene.octree;
    let n = h.normal.as_vec3();
    let albedo = rgb_to_linear(h.voxel.color);
    let material = scene.materials.get(h.voxel.material);
    if n == Vec3::ZERO {
        // The eye is inside a voxel.
        return albedo * material.emission;
    }
    let p = h.point(ray);
    let diffuse = albedo * indirect(radiance, octree, p, n);
    let (metal, roughness) = match material.surface {
        Surface::Metal { roughness, metalness } => (metalness, roughness),
        _ => (0.0, 0.0),
    };
    let specular = if metal > 0.0 {
        let d = ray.dir.normalize();
        let r = d - 2.0 * d.dot(n) * n;
        albedo * radiance.cone(octree, p + n * 0.5, r, roughness.max(0.05))
    } else {
        Vec3::ZERO
    };
    let indirect = diffuse * (1.0 - metal) + specular * metal;
    if indirect_only {
        return indirect;
    }
    let sky = radiance.sky();
    let sun_dir = sky.sun_direction();
    let cos = n.dot(sun_dir);
    let mut direct = albedo * material.emission;
    if cos > 0.0 {
        *rays += 1;
        if !octree.occluded(&Ray::new(p + n * RAY_EPS, sun_dir), Span::default()) {
            direct += albedo * sky.sun * (cos / PI) * (1.0 - metal);
        }
    }
    direct + indirect
}
