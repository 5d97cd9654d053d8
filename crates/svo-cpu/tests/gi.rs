//! Physical checks of the path tracer, statistical with fixed seeds: a furnace with an analytic
//! answer, energy conservation of metal and glass, convergence like 1/sqrt(spp), denoisers that
//! bring a noisy image closer to the converged one, and thread-count independence.

use svo::glam::{UVec3, Vec3};
use svo::{PackOptions, PackedOctree, Voxel};
use svo_core::{Denoiser, GiSettings, Sky};
use svo_cpu::denoise;
use svo_cpu::gi::PathTracer;
use svo_scene::{Camera, Orbit, Scene, SceneSpec};
use svo_scene::{Material, MaterialTable, Surface};

fn srgb_to_linear(c: u8) -> f32 {
    let c = c as f32 / 255.0;
    if c <= 0.04045 { c / 12.92 } else { ((c + 0.055) / 1.055).powf(2.4) }
}

fn scene_of(depth: u32, voxels: Vec<([u32; 3], Voxel)>, materials: MaterialTable, extent: UVec3) -> Scene {
    let octree = PackedOctree::from_voxels(depth, voxels, PackOptions::default()).unwrap();
    Scene { name: "test".into(), octree, extent, materials }
}

fn render(scene: &Scene, cam: &Camera, w: u32, h: u32, spp: u32, settings: GiSettings) -> Vec<Vec3> {
    let mut t = PathTracer::new(scene, cam, w, h, settings).unwrap();
    for _ in 0..spp {
        t.add_sample();
    }
    t.radiance()
}

fn mean(v: &[Vec3]) -> Vec3 {
    v.iter().copied().sum::<Vec3>() / v.len() as f32
}

fn rmse(a: &[Vec3], b: &[Vec3]) -> f64 {
    let s: f64 = a.iter().zip(b).map(|(x, y)| f64::from((*x - *y).length_squared())).sum();
    (s / (3 * a.len()) as f64).sqrt()
}

/// A closed 16^3 box of diffuse voxels of albedo `a` that also emit `Le = a_lin * e`: every path
/// gathers Le + a Le + a^2 Le + ... = Le / (1 - a).
#[test]
fn furnace_converges_to_the_analytic_radiance() {
    let byte = 188u8;
    let a = srgb_to_linear(byte);
    let e = 0.75;
    let mut table = MaterialTable::default();
    let glow = table.intern(Material { surface: Surface::Diffuse, emission: e }).unwrap();
    let mut voxels = Vec::new();
    for z in 0..16 {
        for y in 0..16 {
            for x in 0..16 {
                if [x, y, z].iter().any(|&c| c == 0 || c == 15) {
                    voxels.push(([x, y, z], Voxel { color: [byte; 3], material: glow }));
                }
            }
        }
    }
    let scene = scene_of(4, voxels, table, UVec3::splat(16));
    let cam = Camera { eye: Vec3::new(5.0, 6.0, 7.0), target: Vec3::new(12.0, 9.0, 4.0), up: Vec3::Z, fov_deg: 80.0 };
    let settings = GiSettings { max_bounces: 400, ..GiSettings::default() };
    let l = mean(&render(&scene, &cam, 32, 24, 64, settings));
    let expected = a * e / (1.0 - a);
    for c in l.to_array() {
        assert!((c - expected).abs() < 0.01 * expected, "furnace radiance {c}, analytic {expected}");
    }
}

/// Under a uniform white sky of radiance 1, white metal, white glass and white diffuse voxels
/// can at most pass that radiance on: no pixel may exceed 1 (no Russian roulette, whose
/// reweighting could). Pure white diffuse and clear glass lose little.
#[test]
fn metal_and_glass_never_add_energy() {
    let mut table = MaterialTable::default();
    let metal =
        table.intern(Material { surface: Surface::Metal { roughness: 0.4, metalness: 1.0 }, emission: 0.0 }).unwrap();
    let glass = table
        .intern(Material { surface: Surface::Glass { ior: 1.5, roughness: 0.1, transparency: 1.0 }, emission: 0.0 })
        .unwrap();
    let mut voxels = Vec::new();
    for z in 0..6 {
        for y in 0..8 {
            for x in 0..24 {
                let m = [0, metal, glass][(x / 8) as usize];
                voxels.push(([x + 4, y + 12, z + 4], Voxel { color: [255; 3], material: m }));
            }
        }
    }
    let scene = scene_of(5, voxels, table, UVec3::new(32, 32, 14));
    let white = Sky { sun_dir: Vec3::Z, sun: Vec3::ZERO, zenith: Vec3::ONE, horizon: Vec3::ONE };
    let settings = GiSettings { max_bounces: 64, russian_roulette: false, seed: 3, sky: white };
    let cam = Camera::orbit(scene.extent, Orbit::default());
    let img = render(&scene, &cam, 48, 32, 32, settings);
    let max = img.iter().map(|c| c.max_element()).fold(0.0f32, f32::max);
    assert!(max <= 1.0 + 1e-4, "a pixel gathered {max} > 1 under a sky of radiance 1");
    let m = mean(&img).x;
    assert!(m > 0.9, "white surfaces under a white sky lose little (mean {m})");
}

/// `--bounces B` counts every light up to B scattering events: at B = 1 a diffuse floor under a
/// uniform sky of radiance 1 and no sun sees the sky from its first hit, radiance = its albedo
/// (the sky's irradiance pi times albedo / pi). Once the sky was counted only up to B - 1 events,
/// and this floor was black. With B = 0 only the camera rays' own hits remain: black, no emission.
#[test]
fn one_bounce_gathers_the_sky_like_the_sun() {
    let byte = 200u8;
    let mut voxels = Vec::new();
    for y in 0..64 {
        for x in 0..64 {
            voxels.push(([x, y, 0], Voxel::rgb(byte, byte, byte)));
        }
    }
    let scene = scene_of(6, voxels, MaterialTable::default(), UVec3::new(64, 64, 1));
    let sky = Sky { sun_dir: Vec3::Z, sun: Vec3::ZERO, zenith: Vec3::ONE, horizon: Vec3::ONE };
    let cam =
        Camera { eye: Vec3::new(32.0, 20.0, 40.0), target: Vec3::new(32.0, 32.0, 0.0), up: Vec3::Z, fov_deg: 40.0 };
    let settings = |max_bounces| GiSettings { max_bounces, russian_roulette: false, seed: 5, sky };
    let l = mean(&render(&scene, &cam, 32, 24, 64, settings(1))).x;
    let a = srgb_to_linear(byte);
    assert!((l - a).abs() < 0.02 * a, "floor radiance {l} at one bounce, albedo {a}");
    let l0 = mean(&render(&scene, &cam, 8, 6, 4, settings(0))).x;
    assert_eq!(l0, 0.0, "no scattering event: the floor reflects nothing");
}

/// The error against a 1024-spp reference falls like 1/sqrt(spp): from 4 to 64 spp by about
/// 4x (accepted: 2.8x to 5.7x, i.e. the exponent within 0.5 ± 0.13).
#[test]
fn error_falls_like_one_over_sqrt_spp() {
    let scene = svo_scene::load(&SceneSpec::Perlin { size: 32, seed: 4 }).unwrap();
    let cam = Camera::orbit(scene.extent, Orbit { dist: 1.1, ..Orbit::default() });
    let settings = GiSettings { seed: 11, ..GiSettings::default() };
    let reference = render(&scene, &cam, 24, 16, 1024, GiSettings { seed: 999, ..settings });
    let e4 = rmse(&render(&scene, &cam, 24, 16, 4, settings), &reference);
    let e64 = rmse(&render(&scene, &cam, 24, 16, 64, settings), &reference);
    let ratio = e4 / e64;
    eprintln!("rmse 4 spp {e4:.4}, 64 spp {e64:.4}, ratio {ratio:.2} (ideal 4)");
    assert!((2.8..=5.7).contains(&ratio), "rmse ratio {ratio}");
}

/// The 32^3 room of glass, metal and a ceiling lamp (`room:32`): mostly indirect light, the
/// case denoisers are for.
fn room() -> (Scene, Camera) {
    let scene = svo_scene::procedural::room(32, &svo_scene::Budget::machine_default()).unwrap();
    (scene, svo_scene::procedural::room_camera(32))
}

/// Denoised 4-spp images are closer to a 256-spp reference than the noisy one.
#[test]
fn denoisers_bring_4_spp_closer_to_the_reference() {
    let (scene, cam) = room();
    let (w, h) = (96, 64);
    let settings = GiSettings { seed: 5, ..GiSettings::default() };
    let reference = render(&scene, &cam, w, h, 256, GiSettings { seed: 77, ..settings });
    let mut t = PathTracer::new(&scene, &cam, w, h, settings).unwrap();
    for _ in 0..4 {
        t.add_sample();
    }
    let noisy = t.radiance();
    let e_noisy = rmse(&noisy, &reference);
    let mut kinds = vec![Denoiser::Atrous];
    if cfg!(feature = "oidn") {
        kinds.push(Denoiser::Oidn);
    }
    for kind in kinds {
        let out = denoise(kind, &noisy, &t.features(), w, h).unwrap();
        let e = rmse(&out, &reference);
        eprintln!("rmse against 256 spp: noisy 4 spp {e_noisy:.4}, {kind:?} {e:.4}");
        assert!(e < 0.8 * e_noisy, "{kind:?} rmse {e} is not clearly below the noisy {e_noisy}");
    }
}

/// À-trous gets closer to the reference as samples add up, with no step back where the noise
/// estimate turns from the neighbours' spread to the pixel's own (4 spp), and at every count it
/// is below the noisy image. Two samples that agree used to say "no noise": the room at 2 spp
/// came out nearly unfiltered, worse than at 1.
#[test]
fn atrous_improves_with_every_sample() {
    let (scene, cam) = room();
    let (w, h) = (96, 64);
    let settings = GiSettings { seed: 9, ..GiSettings::default() };
    let reference = render(&scene, &cam, w, h, 256, GiSettings { seed: 78, ..settings });
    let mut t = PathTracer::new(&scene, &cam, w, h, settings).unwrap();
    let mut last = f64::INFINITY;
    for spp in [1, 2, 3, 4, 6, 8] {
        while t.spp() < spp {
            t.add_sample();
        }
        let noisy = t.radiance();
        let out = denoise(Denoiser::Atrous, &noisy, &t.features(), w, h).unwrap();
        let (e, e_noisy) = (rmse(&out, &reference), rmse(&noisy, &reference));
        eprintln!("{spp} spp: rmse noisy {e_noisy:.4}, à-trous {e:.4}");
        assert!(e < 0.8 * e_noisy, "{spp} spp: à-trous {e:.4} is not clearly below the noisy {e_noisy:.4}");
        assert!(e < 1.02 * last, "{spp} spp: à-trous {e:.4} is worse than with fewer samples ({last:.4})");
        last = e;
    }
}

#[test]
fn oidn_without_the_feature_says_how_to_get_it() {
    if cfg!(feature = "oidn") {
        return;
    }
    let f = svo_core::Features {
        albedo: vec![Vec3::ONE],
        normal: vec![Vec3::Z],
        depth: vec![1.0],
        plane: vec![1.0],
        variance: vec![0.0],
        samples: 1,
    };
    let e = denoise(Denoiser::Oidn, &[Vec3::ONE], &f, 1, 1).unwrap_err().to_string();
    assert!(e.contains("--features oidn") && e.contains("pyoidn"), "{e}");
}

/// The same seed gives a bit-identical image on 1 and 2 threads.
#[test]
fn deterministic_whatever_the_thread_count() {
    let scene = svo_scene::load(&SceneSpec::Perlin { size: 24, seed: 1 }).unwrap();
    let cam = Camera::orbit(scene.extent, Orbit::default());
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| render(&scene, &cam, 40, 30, 3, GiSettings::default()))
    };
    let (a, b) = (run(1), run(2));
    assert!(a.iter().zip(&b).all(|(x, y)| x.to_array().map(f32::to_bits) == y.to_array().map(f32::to_bits)));
    assert!(mean(&a).x > 0.0);
}
