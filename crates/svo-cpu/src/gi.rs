//! The Monte Carlo path tracer (`--mode gi`): diffuse, fuzzy metal, glass with refraction and
//! emissive voxels, lit by a sky and a sun, accumulated progressively.
//!
//! Each sample of each pixel draws from its own random stream (seeded by seed, pixel and sample
//! index) and adds into that pixel's sum in sample order, so the image is bit-identical whatever
//! the thread count. Paths:
//! - **emission** is added at every voxel hit (emissive voxels are reached only by scattering, so
//!   nothing is counted twice);
//! - **diffuse**: next-event estimation towards the sun with a shadow ray (the any-hit query),
//!   then a cosine-weighted bounce (Duff et al.'s branchless basis);
//! - **metal**: with probability `metalness` a mirror reflection blurred by `roughness`
//!   (absorbed if it points into the surface), else the diffuse lobe;
//! - **glass**: Fresnel chooses reflection or refraction; a refracted ray walks the inside of the
//!   glass with the octree's inverse traversal until it leaves, absorbing by the voxel colour
//!   (Beer–Lambert, [`ABSORPTION_LENGTH`]), reflecting internally when Fresnel or total internal
//!   reflection says so; `1 - transparency` of hits scatter diffusely instead;
//! - the **sky** is seen by rays that miss; the sun's disc ([`SUN_COS`]) only after a specular
//!   event (after diffuse hits the sun came through next-event estimation);
//! - **Russian roulette** from bounce 3, and a maximum bounce count `B` (`--bounces`), which
//!   means one thing for every light: light that reaches the camera after at most `B`
//!   scattering events. The sun comes by next-event estimation at each of the first `B`
//!   scattering vertices; the sky and emissive voxels along the rays that leave them (so a ray
//!   scattered at the `B`-th vertex is still traced, but scatters no further). At `B = 1` this is
//!   direct light: the sun with its shadows and the sky seen from every first hit. Passing
//!   through glass (in, internal reflections, out) is one scattering event.
//!
//! Shadow rays treat glass as opaque (no caustics through next-event estimation).

use crate::TILE;
use crate::beam::tile_bound;
use crate::rng::Pcg32;
use crate::sampling::{cosine_hemisphere, fresnel, in_unit_ball, reflect, refract};
use glam::Vec3;
use rayon::prelude::*;
use std::f32::consts::PI;
use std::sync::Arc;
use svo::{Hit, Ray, Span};
use svo_core::color::{luminance, rgb_to_linear};
use svo_core::{ABSORPTION_LENGTH, Features, GiSettings, RenderError, SKY_DEPTH, SUN_COS, check_size};
use svo_scene::{Camera, CameraBasis, Scene, Surface};

use svo_core::contract::RAY_EPS as EPS;
/// Most reflections inside one glass body before the path is dropped.
const MAX_INTERNAL: u32 = 32;

/// The scene a tracer reads: borrowed, or shared (a tracer that outlives any borrow, as a
/// backend's).
enum SceneRef<'a> {
    Borrowed(&'a Scene),
    Shared(Arc<Scene>),
}

impl std::ops::Deref for SceneRef<'_> {
    type Target = Scene;
    fn deref(&self) -> &Scene {
        match self {
            SceneRef::Borrowed(s) => s,
            SceneRef::Shared(s) => s,
        }
    }
}

/// A progressive path-traced image.
pub struct PathTracer<'a> {
    scene: SceneRef<'a>,
    basis: CameraBasis,
    settings: GiSettings,
    sun_dir: Vec3,
    /// Sun radiance on its disc: irradiance over the disc's solid angle.
    sun_radiance: Vec3,
    /// Each tile's beam bound for camera rays (see `beam.rs`).
    tile_starts: Vec<Option<f32>>,
    /// Per pixel, the sums over its samples.
    sums: Vec<PixelSums>,
    spp: u32,
    rays: u64,
}

/// A pixel's sums over its samples.
#[derive(Clone, Copy, Debug, Default)]
struct PixelSums {
    radiance: Vec3,
    /// Squared luminance, for the variance.
    lum_sq: f32,
    albedo: Vec3,
    normal: Vec3,
    depth: f32,
    plane: f32,
}

/// One sample's result.
struct Sample {
    radiance: Vec3,
    albedo: Vec3,
    normal: Vec3,
    depth: f32,
    plane: f32,
    rays: u32,
}

impl PathTracer<'static> {
    /// A tracer that holds its scene by a shared handle, so that it borrows nothing.
    pub fn shared(
        scene: Arc<Scene>,
        camera: &Camera,
        width: u32,
        height: u32,
        settings: GiSettings,
    ) -> Result<Self, RenderError> {
        Self::with(SceneRef::Shared(scene), camera, width, height, settings)
    }
}

impl<'a> PathTracer<'a> {
    /// A tracer for a `width x height` image, with no samples yet.
    pub fn new(
        scene: &'a Scene,
        camera: &Camera,
        width: u32,
        height: u32,
        settings: GiSettings,
    ) -> Result<Self, RenderError> {
        Self::with(SceneRef::Borrowed(scene), camera, width, height, settings)
    }

    fn with(
        scene: SceneRef<'a>,
        camera: &Camera,
        width: u32,
        height: u32,
        settings: GiSettings,
    ) -> Result<Self, RenderError> {
        check_size(width, height)?;
        let basis = camera.basis(width, height)?;
        let n = width as usize * height as usize;
        let mut tile_starts = Vec::new();
        for ty in (0..height).step_by(TILE as usize) {
            for tx in (0..width).step_by(TILE as usize) {
                let (x1, y1) = ((tx + TILE).min(width), (ty + TILE).min(height));
                tile_starts.push(tile_bound(&scene.octree, &basis, tx, ty, x1, y1));
            }
        }
        Ok(PathTracer {
            scene,
            basis,
            settings,
            sun_dir: settings.sky.sun_direction(),
            sun_radiance: settings.sky.sun_radiance(),
            tile_starts,
            sums: vec![PixelSums::default(); n],
            spp: 0,
            rays: 0,
        })
    }

    /// Samples per pixel so far.
    pub fn spp(&self) -> u32 {
        self.spp
    }

    /// Rays traced so far (path segments, glass walks and shadow rays).
    pub fn rays(&self) -> u64 {
        self.rays
    }

    /// Image width.
    pub fn width(&self) -> u32 {
        self.basis.width()
    }

    /// The camera the samples are taken at.
    pub fn basis(&self) -> &CameraBasis {
        &self.basis
    }

    /// Image height.
    pub fn height(&self) -> u32 {
        self.basis.height()
    }

    /// Adds one sample to every pixel.
    pub fn add_sample(&mut self) {
        let w = self.basis.width() as usize;
        let tiles_x = self.basis.width().div_ceil(TILE) as usize;
        let s = self.spp;
        // Each pixel adds its own sample into its own sums, in sample order: thread-count proof.
        let mut sums = std::mem::take(&mut self.sums);
        let this = &*self;
        let rays: u64 = sums
            .par_iter_mut()
            .enumerate()
            .map(|(i, acc)| {
                let mut rng = Pcg32::for_sample(this.settings.seed, i as u64, u64::from(s));
                let (px, py) = (i % w, i / w);
                let (x, y) = (px as f32 + rng.next_f32(), py as f32 + rng.next_f32());
                let start = this.tile_starts[py / TILE as usize * tiles_x + px / TILE as usize];
                let smp = this.path(this.basis.ray_at(x, y), start, &mut rng);
                acc.radiance += smp.radiance;
                acc.lum_sq += luminance(smp.radiance).powi(2);
                acc.albedo += smp.albedo;
                acc.normal += smp.normal;
                acc.depth += smp.depth;
                acc.plane += smp.plane;
                u64::from(smp.rays)
            })
            .sum();
        self.sums = sums;
        self.rays += rays;
        self.spp += 1;
    }

    /// The mean radiance per pixel (linear), row-major from the top.
    pub fn radiance(&self) -> Vec<Vec3> {
        let k = 1.0 / self.spp.max(1) as f32;
        self.sums.par_iter().map(|p| p.radiance * k).collect()
    }

    /// The guide buffers, averaged over the samples so far.
    pub fn features(&self) -> Features {
        let n = self.spp.max(1) as f32;
        let k = 1.0 / n;
        let variance = self
            .sums
            .par_iter()
            .map(|p| {
                let m = luminance(p.radiance) * k;
                (p.lum_sq * k - m * m).max(0.0) / (n - 1.0).max(1.0)
            })
            .collect();
        Features {
            albedo: self.sums.par_iter().map(|p| p.albedo * k).collect(),
            normal: self.sums.par_iter().map(|p| p.normal * k).collect(),
            depth: self.sums.par_iter().map(|p| p.depth * k).collect(),
            plane: self.sums.par_iter().map(|p| p.plane * k).collect(),
            variance,
            samples: self.spp,
        }
    }

    /// The sky's radiance along `dir`, with the sun's disc when `with_sun`.
    fn sky(&self, dir: Vec3, with_sun: bool) -> Vec3 {
        let d = dir.normalize_or_zero();
        let mut l = self.settings.sky.background(d);
        if with_sun && d.dot(self.sun_dir) >= SUN_COS {
            l += self.sun_radiance;
        }
        l
    }

    /// One path from a camera ray.
    /// One path from a camera ray; `start` is its tile's beam bound (`None`: it hits nothing).
    fn path(&self, mut ray: Ray, start: Option<f32>, rng: &mut Pcg32) -> Sample {
        let mut out = Sample {
            radiance: Vec3::ZERO,
            albedo: Vec3::ONE,
            normal: Vec3::ZERO,
            depth: SKY_DEPTH,
            plane: 0.0,
            rays: 0,
        };
        let mut throughput = Vec3::ONE;
        let mut specular = true;
        let mut pending: Option<Hit> = None;
        // Segment `bounce` leaves the bounce-th scattering event (0: the camera). The last one,
        // after `max_bounces` events, only gathers what it sees (sky, emission): every light
        // counts up to the same number of scattering events.
        for bounce in 0..=self.settings.max_bounces {
            let hit = match pending.take() {
                Some(h) => Some(h),
                None if bounce == 0 => start.and_then(|t_min| {
                    out.rays += 1;
                    self.scene.octree.trace(&ray, Span { t_min, t_max: f32::INFINITY })
                }),
                None => {
                    out.rays += 1;
                    self.scene.octree.trace(&ray, Span::default())
                }
            };
            let Some(h) = hit else {
                out.radiance += throughput * self.sky(ray.dir, specular);
                break;
            };
            let n = h.normal.as_vec3();
            let albedo = rgb_to_linear(h.voxel.color);
            if bounce == 0 {
                out.albedo = albedo;
                out.normal = n;
                out.depth = h.t * ray.dir.length();
                out.plane = n.dot(h.point(&ray));
            }
            let material = self.scene.materials.get(h.voxel.material);
            out.radiance += throughput * albedo * material.emission;
            if bounce == self.settings.max_bounces {
                break;
            }
            if n == Vec3::ZERO {
                // The ray started inside a voxel: nothing sensible to scatter.
                break;
            }
            let p = h.point(&ray);
            let d = ray.dir.normalize();
            match material.surface {
                Surface::Glass { ior, roughness, transparency } if rng.next_f32() < transparency => {
                    let cos_i = -d.dot(n);
                    let fuzz = |v: Vec3, rng: &mut Pcg32| (v + in_unit_ball(rng) * roughness).normalize_or(v);
                    if rng.next_f32() < fresnel(cos_i, 1.0, ior) {
                        ray = Ray::new(p + n * EPS, fuzz(reflect(d, n), rng));
                    } else {
                        let inside = refract(d, n, 1.0 / ior).map_or(reflect(d, n), |t| fuzz(t, rng));
                        match self.through_glass(p - n * EPS, inside, h.voxel.material, ior, albedo, rng, &mut out) {
                            None => break,
                            Some((r, tint, next)) => {
                                throughput *= tint;
                                ray = r;
                                pending = next;
                            }
                        }
                    }
                    specular = true;
                }
                Surface::Metal { roughness, metalness } if rng.next_f32() < metalness => {
                    let r = reflect(d, n) + in_unit_ball(rng) * roughness;
                    if r.dot(n) <= 0.0 {
                        break;
                    }
                    throughput *= albedo;
                    ray = Ray::new(p + n * EPS, r.normalize());
                    specular = true;
                }
                _ => {
                    // Diffuse: the sun by next-event estimation, then a cosine-weighted bounce.
                    let origin = p + n * EPS;
                    let cos = n.dot(self.sun_dir);
                    if cos > 0.0 {
                        out.rays += 1;
                        if !self.scene.octree.occluded(&Ray::new(origin, self.sun_dir), Span::default()) {
                            out.radiance += throughput * albedo * (self.settings.sky.sun * (cos / PI));
                        }
                    }
                    throughput *= albedo;
                    ray = Ray::new(origin, cosine_hemisphere(n, rng));
                    specular = false;
                }
            }
            if self.settings.russian_roulette && bounce >= 2 {
                let q = throughput.max_element().clamp(0.05, 0.95);
                if rng.next_f32() >= q {
                    break;
                }
                throughput /= q;
            }
        }
        out
    }

    /// Walks a refracted ray inside glass of material `id` until it leaves. Returns the ray out,
    /// the transmittance on the way, and the voxel it enters directly, if any.
    #[allow(clippy::too_many_arguments)]
    fn through_glass(
        &self,
        origin: Vec3,
        dir: Vec3,
        id: u8,
        ior: f32,
        albedo: Vec3,
        rng: &mut Pcg32,
        out: &mut Sample,
    ) -> Option<(Ray, Vec3, Option<Hit>)> {
        // Fresnel decides at each exit whether the ray leaves or reflects inside.
        let leave = |cos: f32| rng.next_f32() >= fresnel(cos, ior, 1.0);
        walk_out_of_glass(&self.scene, origin, dir, id, ior, albedo, MAX_INTERNAL, &mut out.rays, leave)
    }
}

/// Walks a refracted ray from `origin` along `dir` inside glass of material `id` until it
/// leaves: at each exit face it leaves where refraction allows and `leave(cos)` says so (the
/// path tracer's Fresnel choice; the cone tracer always), else reflects inside; at most
/// `bounces` segments. Returns the ray out, the transmittance on the way (Beer–Lambert with
/// the glass's colour) and the voxel it enters directly, if any; `segments` counts the rays.
#[allow(clippy::too_many_arguments)]
pub(crate) fn walk_out_of_glass(
    scene: &Scene,
    mut origin: Vec3,
    mut dir: Vec3,
    id: u8,
    ior: f32,
    albedo: Vec3,
    bounces: u32,
    segments: &mut u32,
    mut leave: impl FnMut(f32) -> bool,
) -> Option<(Ray, Vec3, Option<Hit>)> {
    let mut tint = Vec3::ONE;
    for _ in 0..bounces {
        *segments += 1;
        let ray = Ray::new(origin, dir);
        let exit = scene.octree.trace_exit(&ray, Span::default(), |v| v.material == id)?;
        let q = ray.at(exit.t);
        tint *= albedo.powf(exit.t / ABSORPTION_LENGTH);
        let n_out = exit.normal.as_vec3();
        if n_out == Vec3::ZERO {
            // Not inside after all (a grazing start): continue outside.
            return Some((Ray::new(q, dir), tint, None));
        }
        // Snap the exit point onto the face plane.
        let mut q = q;
        for a in 0..3 {
            if n_out[a] != 0.0 {
                q[a] = q[a].round();
            }
        }
        let leaves = leave(dir.dot(n_out));
        match refract(dir, -n_out, ior).filter(|_| leaves) {
            Some(t) => {
                let next =
                    exit.entered.map(|(voxel, coord)| Hit { t: 0.0, voxel, coord, normal: -exit.normal, steps: 0 });
                // A directly entered voxel is hit at the new ray's start (t = 0), on the face.
                return Some((Ray::new(q + n_out * EPS, t), tint, next));
            }
            None => {
                dir = reflect(dir, n_out);
                origin = q - n_out * EPS;
            }
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    /// What specular paths see of the sun, integrated over directions around it, is the sun's
    /// irradiance: the disc's radiance and its solid angle agree with `Sky::sun`.
    #[test]
    fn sun_disc_has_the_sun_irradiance() {
        let scene = svo_scene::load(&svo_scene::SceneSpec::Perlin { size: 8, seed: 1 }).unwrap();
        let cam = Camera::orbit(scene.extent, svo_scene::Orbit::default());
        let tracer = PathTracer::new(&scene, &cam, 4, 4, GiSettings::default()).unwrap();
        let sun = tracer.sun_dir;
        let (t, b) = {
            let t = sun.cross(Vec3::X).normalize();
            (t, sun.cross(t))
        };
        // Directions uniform in a cone of 2 degrees around the sun (the disc is 1 degree).
        let cos_max = 2f32.to_radians().cos();
        let cone = 2.0 * PI * (1.0 - cos_max);
        let mut rng = Pcg32::for_sample(7, 1, 0);
        let n = 200_000;
        let mut sum = Vec3::ZERO;
        for _ in 0..n {
            let cos = 1.0 - rng.next_f32() * (1.0 - cos_max);
            let sin = (1.0 - cos * cos).max(0.0).sqrt();
            let phi = 2.0 * PI * rng.next_f32();
            let d = sun * cos + (t * phi.cos() + b * phi.sin()) * sin;
            sum += tracer.sky(d, true) - tracer.sky(d, false);
        }
        let irradiance = sum * (cone / n as f32);
        let want = GiSettings::default().sky.sun;
        for (got, want) in irradiance.to_array().into_iter().zip(want.to_array()) {
            assert!((got - want).abs() < 0.03 * want, "sun disc gives {got}, the sun's irradiance is {want}");
        }
    }
}
