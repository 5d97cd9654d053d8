//! The `vct` and `vct-indirect` pixels on the CPU: the primary hit's emission, the sun exact
//! (a shadow ray), and the cone-traced indirect light of `svo_light` (six diffuse cones; a
//! specular cone for metal, weighted by metalness). Glass: its transparent share is a
//! reflection cone weighted by Fresnel and the refracted ray traced exactly through the glass
//! (absorbed on the way, reflecting internally where it cannot leave) to the surface behind,
//! which is shaded as any other (glass behind glass as diffuse); its opaque share is diffuse.

use crate::gi::walk_out_of_glass;
use crate::sampling::{fresnel, reflect, refract};
use glam::Vec3;
use std::f32::consts::PI;
use svo::{Hit, Ray, Span};
use svo_core::color::rgb_to_linear;
use svo_core::contract::RAY_EPS;
use svo_light::indirect;
pub use svo_light::{INJECTED_BOUNCES, Radiance};
use svo_scene::{Scene, Surface};

use svo_core::contract::VCT_MAX_INTERNAL;

/// The `vct` radiance of primary ray `ray`'s hit `h` (emission, the exact sun, cone-traced
/// indirect light; through glass, what lies behind), or with `indirect_only` the indirect term
/// alone; `rays` counts the shadow and glass rays.
pub fn shade(radiance: &Radiance, scene: &Scene, ray: &Ray, h: &Hit, indirect_only: bool, rays: &mut u64) -> Vec3 {
    let material = scene.materials.get(h.voxel.material);
    let n = h.normal.as_vec3();
    let Surface::Glass { ior, roughness, transparency } = material.surface else {
        return surface(radiance, scene, ray, h, indirect_only, rays);
    };
    if n == Vec3::ZERO || transparency <= 0.0 {
        return surface(radiance, scene, ray, h, indirect_only, rays);
    }
    let opaque = if transparency < 1.0 { surface(radiance, scene, ray, h, indirect_only, rays) } else { Vec3::ZERO };
    let d = ray.dir.normalize();
    let p = h.point(ray);
    let f = fresnel(-d.dot(n), 1.0, ior);
    let reflected = radiance.cone(&scene.octree, p + n * 0.5, reflect(d, n), roughness.max(0.05));
    let albedo = rgb_to_linear(h.voxel.color);
    let inside = refract(d, n, 1.0 / ior).unwrap_or_else(|| reflect(d, n));
    // The walk out leaves wherever refraction allows (no Fresnel choice at the exit).
    let mut segments = 0;
    let id = h.voxel.material;
    let walk =
        walk_out_of_glass(scene, p - n * RAY_EPS, inside, id, ior, albedo, VCT_MAX_INTERNAL, &mut segments, |_| true);
    *rays += u64::from(segments);
    let transmitted = match walk {
        None => Vec3::ZERO,
        Some((out, tint, entered)) => {
            *rays += 1;
            tint * match entered.or_else(|| scene.octree.trace(&out, Span::default())) {
                Some(behind) => surface(radiance, scene, &out, &behind, indirect_only, rays),
                None => radiance.sky().background(out.dir),
            }
        }
    };
    opaque * (1.0 - transparency) + (reflected * f + transmitted * (1.0 - f)) * transparency
}

/// [`shade`] of an opaque surface (glass as diffuse).
fn surface(radiance: &Radiance, scene: &Scene, ray: &Ray, h: &Hit, indirect_only: bool, rays: &mut u64) -> Vec3 {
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
