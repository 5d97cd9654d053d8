//! The spatiotemporal filter (`denoise::Svgf`): it converges to the accumulated image when the
//! camera stays, rejects history where a surface is uncovered (checked with independent rays),
//! and brings a moving 1-spp sequence closer to the converged image than filtering each frame
//! alone.

use svo::glam::{Quat, UVec3, Vec3};
use svo::{PackOptions, PackedOctree, Ray, Span, Voxel};
use svo_core::{AtrousParams, GiSettings, SvgfParams};
use svo_cpu::denoise::{Svgf, atrous};
use svo_cpu::gi::PathTracer;
use svo_scene::{Camera, Material, MaterialTable, Scene, Surface};

fn room() -> (Scene, Camera) {
    let scene = svo_scene::procedural::room(32, &svo_scene::Budget::machine_default()).unwrap();
    (scene, svo_scene::procedural::room_camera(32))
}

/// `cam` turned by `deg` degrees about the vertical through the point it looks at.
fn turned(cam: &Camera, deg: f32) -> Camera {
    let q = Quat::from_rotation_z(deg.to_radians());
    Camera { eye: cam.target + q * (cam.eye - cam.target), ..*cam }
}

fn mean_abs(a: &[Vec3], b: &[Vec3]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (*x - *y).abs().element_sum() / 3.0).sum::<f32>() / a.len() as f32
}

fn rmse(a: &[Vec3], b: &[Vec3]) -> f32 {
    (a.iter().zip(b).map(|(x, y)| (*x - *y).length_squared() / 3.0).sum::<f32>() / a.len() as f32).sqrt()
}

/// After moving, the camera stops: the filtered image tends to the tracer's accumulated one.
/// The temporal half alone (no spatial passes) gives history a share of `h / (h + spp)`; with
/// the spatial passes the gap is the noise they remove, which falls like 1/sqrt(spp) with the
/// accumulated image's own noise.
#[test]
fn a_still_camera_converges_to_the_accumulated_image() {
    for passes in [0, 5] {
        let gaps = still_gaps(SvgfParams {
            atrous: AtrousParams { passes, ..SvgfParams::default().atrous },
            ..SvgfParams::default()
        });
        eprintln!("{passes} passes: mean |filtered - accumulated| / mean radiance at 2, 16, 256 spp: {gaps:?}");
        assert!(gaps[0] > 0.05, "the filter does something at 2 spp ({})", gaps[0]);
        if passes == 0 {
            assert!(gaps[2] < 0.015, "at 256 spp history is at most 4/260 of the image: {gaps:?}");
            assert!(gaps[2] < 0.15 * gaps[1], "the history's share falls as 1/spp: {gaps:?}");
        } else {
            assert!(gaps[1] < 0.6 * gaps[0] && gaps[2] < 0.4 * gaps[1], "the gap closes like 1/sqrt(spp): {gaps:?}");
        }
    }
}

fn still_gaps(params: SvgfParams) -> Vec<f32> {
    let (scene, cam0) = room();
    let (w, h) = (64, 48);
    let mut t = PathTracer::new(&scene, &cam0, w, h, GiSettings { seed: 3, ..GiSettings::default() }).unwrap();
    let mut svgf = Svgf::new(w, h, params);
    let mut cam = cam0;
    for k in 0..4 {
        cam = turned(&cam0, k as f32);
        t = PathTracer::new(&scene, &cam, w, h, GiSettings { seed: 10 + k, ..GiSettings::default() }).unwrap();
        t.add_sample();
        svgf.filter(&cam.basis(w, h).unwrap(), &t.radiance(), &t.features(), t.spp());
    }
    assert!(svgf.history().iter().filter(|&&l| l > 0.0).count() > (w * h / 2) as usize, "history was kept");
    let scale = t.radiance().iter().map(|c| c.element_sum() / 3.0).sum::<f32>() / (w * h) as f32;
    let mut gaps = Vec::new();
    for spp in 2..=256 {
        t.add_sample();
        let (out, _) = svgf.filter(&cam.basis(w, h).unwrap(), &t.radiance(), &t.features(), t.spp());
        if [2, 16, 256].contains(&spp) {
            gaps.push(mean_abs(&out, &t.radiance()) / scale);
        }
    }
    gaps
}

/// A wall in front of a floor; the camera slides sideways, so floor the wall hid comes into
/// view. Where a pixel's surface was hidden from the previous eye (an independent shadow-ray
/// test from that eye), no history is taken; where it was in view, history is.
#[test]
fn uncovered_surfaces_take_no_history() {
    let mut table = MaterialTable::default();
    let lamp = table.intern(Material { surface: Surface::Diffuse, emission: 4.0 }).unwrap();
    let mut voxels = Vec::new();
    for y in 0..128u32 {
        for x in 0..128u32 {
            voxels.push(([x, y, 0], Voxel { color: [60, 200, 60], material: 0 }));
        }
    }
    for z in 1..10u32 {
        for x in 60..68u32 {
            for y in 50..52u32 {
                voxels.push(([x, y, z], Voxel { color: [250, 250, 250], material: lamp }));
            }
        }
    }
    let octree = PackedOctree::from_voxels(7, voxels, PackOptions::default()).unwrap();
    let scene = Scene { name: "wall".into(), octree, extent: UVec3::new(128, 128, 10), materials: table };
    let (w, h) = (96, 64);
    let a = Camera { eye: Vec3::new(64.0, 38.0, 6.0), target: Vec3::new(64.0, 80.0, 0.0), up: Vec3::Z, fov_deg: 60.0 };
    let b = Camera { eye: a.eye + Vec3::new(10.0, 0.0, 0.0), target: a.target + Vec3::new(10.0, 0.0, 0.0), ..a };
    let mut svgf = Svgf::new(w, h, SvgfParams::default());
    for (k, cam) in [a, b].iter().enumerate() {
        let mut t = PathTracer::new(&scene, cam, w, h, GiSettings { seed: k as u64, ..GiSettings::default() }).unwrap();
        t.add_sample();
        svgf.filter(&cam.basis(w, h).unwrap(), &t.radiance(), &t.features(), 1);
    }
    let history = svgf.history();
    let (basis, basis_a) = (b.basis(w, h).unwrap(), a.basis(w, h).unwrap());
    // Per pixel of frame 2: its centre ray's hit on the floor, and whether eye A saw that point.
    let floor_seen_from_a = |px: u32, py: u32| -> Option<bool> {
        let ray = basis.ray(px, py);
        let hit = scene.octree.trace(&ray, Span::default())?;
        if hit.normal != svo::glam::IVec3::Z || hit.coord.z != 0 {
            return None;
        }
        let p = hit.point(&ray) + Vec3::Z * 1e-3;
        let q = basis_a.project(p)?;
        if q.x < 2.0 || q.y < 2.0 || q.x > w as f32 - 2.0 || q.y > h as f32 - 2.0 {
            return None; // outside the previous view
        }
        let to_a = a.eye - p;
        Some(!scene.octree.occluded(&Ray::new(p, to_a.normalize()), Span { t_min: 0.0, t_max: to_a.length() }))
    };
    let (mut uncovered, mut uncovered_with_history, mut seen, mut seen_with_history) = (0, 0, 0, 0);
    for py in 1..h - 1 {
        for px in 1..w - 1 {
            // Only pixels whose whole 3x3 neighbourhood agrees (a jittered sample may cross an edge).
            let around: Vec<Option<bool>> = (0..9).map(|k| floor_seen_from_a(px + k % 3 - 1, py + k / 3 - 1)).collect();
            let i = (py * w + px) as usize;
            if around.iter().all(|s| *s == Some(false)) {
                uncovered += 1;
                uncovered_with_history += usize::from(history[i] > 0.0);
            } else if around.iter().all(|s| *s == Some(true)) {
                seen += 1;
                seen_with_history += usize::from(history[i] > 0.0);
            }
        }
    }
    eprintln!(
        "uncovered floor: {uncovered} pixels, {uncovered_with_history} with history; floor in view: {seen}, {seen_with_history} with history"
    );
    assert!(uncovered > 100, "the slide uncovers floor ({uncovered} pixels)");
    assert_eq!(uncovered_with_history, 0, "no history where the floor was hidden from the previous eye");
    assert!(seen_with_history as f32 > 0.95 * seen as f32, "history kept where the floor was in view");
}

/// Eight frames of a turning camera at 1 spp: the filtered last frame is closer to the
/// converged image at its camera than the same frame filtered alone, by à-trous or by SVGF's
/// spatial half (no history).
#[test]
fn history_makes_a_moving_sequence_closer_to_the_converged_image() {
    let (scene, cam0) = room();
    let (w, h) = (64, 48);
    let mut svgf = Svgf::new(w, h, SvgfParams::default());
    let mut last = None;
    for k in 0..8 {
        let cam = turned(&cam0, 0.5 * k as f32);
        let mut t = PathTracer::new(&scene, &cam, w, h, GiSettings { seed: 100 + k, ..GiSettings::default() }).unwrap();
        t.add_sample();
        let (out, _) = svgf.filter(&cam.basis(w, h).unwrap(), &t.radiance(), &t.features(), 1);
        last = Some((cam, t, out));
    }
    let (cam, t, temporal) = last.unwrap();
    let mut reference = PathTracer::new(&scene, &cam, w, h, GiSettings { seed: 999, ..GiSettings::default() }).unwrap();
    for _ in 0..512 {
        reference.add_sample();
    }
    let reference = reference.radiance();
    let (noisy, f) = (t.radiance(), t.features());
    let spatial = Svgf::new(w, h, SvgfParams::default()).filter(&cam.basis(w, h).unwrap(), &noisy, &f, 1).0;
    let plain = atrous(&noisy, &f, w, h, &AtrousParams::default());
    let (e_noisy, e_plain, e_spatial, e_temporal) =
        (rmse(&noisy, &reference), rmse(&plain, &reference), rmse(&spatial, &reference), rmse(&temporal, &reference));
    eprintln!(
        "rmse against 512 spp: 1 spp {e_noisy:.4}, à-trous {e_plain:.4}, svgf spatial {e_spatial:.4}, svgf {e_temporal:.4}"
    );
    assert!(e_temporal < 0.85 * e_spatial && e_temporal < 0.85 * e_plain, "history helps");
    assert!(e_spatial < e_noisy, "the spatial filter alone helps too");
}
