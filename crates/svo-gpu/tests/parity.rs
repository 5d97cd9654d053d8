//! GPU against CPU: the same packed octree, the same camera, the same images. On a machine
//! without an adapter these tests are skipped with a message, except under CI (`CI` set), where a
//! missing adapter fails them: CI installs Mesa's lavapipe for them.

use svo::PackOptions;
use svo_core::{Mode, RenderOptions};
use svo_gpu::GpuRenderer;
use svo_scene::{Camera, Orbit, Scene, SceneSpec};

mod common;

fn gpu() -> Option<GpuRenderer> {
    common::gpu_device().map(|d| GpuRenderer::new(d).expect("the render pipeline builds"))
}

/// Fraction of pixels whose colours differ by more than `tol` in any channel.
fn differing(a: &[u8], b: &[u8], tol: u8) -> f64 {
    let n = a
        .chunks_exact(3)
        .zip(b.chunks_exact(3))
        .filter(|(p, q)| p.iter().zip(*q).any(|(x, y)| x.abs_diff(*y) > tol))
        .count();
    n as f64 / (a.len() / 3) as f64
}

fn both(g: &GpuRenderer, scene: &Scene, cam: &Camera, mode: Mode, w: u32, h: u32) -> (Vec<u8>, Vec<u8>) {
    let opts = RenderOptions { width: w, height: h, mode, ..Default::default() };
    let cpu = svo_cpu::render(scene, cam, &opts).unwrap();
    let gpu = g.render(scene, cam, &opts).unwrap();
    // Agreement must not be the agreement of two blank images.
    let first = &cpu.rgb[..3];
    assert!(cpu.rgb.chunks_exact(3).any(|p| p != first), "{} {}: the CPU image is uniform", scene.name, mode.name());
    (cpu.rgb, gpu.frame.rgb)
}

fn scenes() -> Vec<(Scene, Camera)> {
    let mut out = Vec::new();
    for spec in [SceneSpec::Perlin { size: 64, seed: 3 }, SceneSpec::Terrain { size: 96, seed: 5 }] {
        let s = svo_scene::load(&spec).unwrap();
        let c = Camera::orbit(s.extent, Orbit::default());
        out.push((s, c));
    }
    if let Some(dir) = std::env::var_os("SVORAY_VOX_CORPUS") {
        let s =
            svo_scene::load(&SceneSpec::File(std::path::Path::new(&dir).join("magicavoxel-models/monu1.vox"))).unwrap();
        let c = Camera::orbit(s.extent, Orbit { dist: 0.7, ..Orbit::default() });
        out.push((s, c));
    }
    out
}

/// [`scenes`] and the room, which adds glass, fuzzy metal (its specular cone) and a lamp, shared
/// for the backend trait's upload.
fn with_room() -> Vec<(std::sync::Arc<Scene>, Camera)> {
    let room = svo_scene::procedural::room(32, &svo_scene::Budget::machine_default()).unwrap();
    let all = scenes().into_iter().chain([(room, svo_scene::procedural::room_camera(32))]);
    all.map(|(scene, cam)| (std::sync::Arc::new(scene), cam)).collect()
}

#[test]
fn mask_normals_depth_primary_agree() {
    let Some(g) = gpu() else { return };
    for (scene, cam) in scenes() {
        for mode in [Mode::Mask, Mode::Normals, Mode::Depth, Mode::Primary, Mode::Albedo] {
            let (c, gp) = both(&g, &scene, &cam, mode, 320, 200);
            let d = differing(&c, &gp, if mode == Mode::Depth { 1 } else { 0 });
            eprintln!("{} {}: {:.4}% of pixels differ", scene.name, mode.name(), 100.0 * d);
            assert!(d <= 0.0005, "{} {}: {:.4}% of pixels differ", scene.name, mode.name(), 100.0 * d);
        }
    }
}

/// Shaded uses pow/exp in shading and a shadow ray: within 2 levels per channel on at least
/// 99.5% of pixels (float differences in the transcendental functions and in shadow-ray starts).
#[test]
fn shaded_and_steps_agree_within_tolerance() {
    let Some(g) = gpu() else { return };
    for (scene, cam) in scenes() {
        let (c, gp) = both(&g, &scene, &cam, Mode::Shaded, 320, 200);
        let d = differing(&c, &gp, 2);
        eprintln!("{} shaded: {:.4}% of pixels differ by more than 2", scene.name, 100.0 * d);
        assert!(d <= 0.005, "{} shaded: {:.3}% of pixels differ by more than 2", scene.name, 100.0 * d);
        let (c, gp) = both(&g, &scene, &cam, Mode::Steps, 320, 200);
        let d = differing(&c, &gp, 0);
        eprintln!("{} steps: {:.4}% of pixels differ", scene.name, 100.0 * d);
        assert!(d <= 0.0005);
    }
}

/// Far pointers everywhere (packed with a tiny near-offset limit) give the same image.
#[test]
fn far_pointers_on_the_gpu() {
    let Some(g) = gpu() else { return };
    let near = svo_scene::load(&SceneSpec::Perlin { size: 64, seed: 8 }).unwrap();
    let far_octree = svo::PackedOctree::from_voxels(
        near.octree.depth(),
        near.octree.voxels(),
        PackOptions { max_near_offset: 2, ..Default::default() },
    )
    .unwrap();
    assert!(far_octree.stats().far_pointers > 100);
    let far = Scene { octree: far_octree, ..near.clone() };
    let cam = Camera::orbit(near.extent, Orbit::default());
    let opts = RenderOptions { width: 200, height: 150, mode: Mode::Normals, ..Default::default() };
    let a = g.render(&near, &cam, &opts).unwrap().frame.rgb;
    let b = g.render(&far, &cam, &opts).unwrap().frame.rgb;
    assert_eq!(a, b);
    assert_eq!(a, svo_cpu::render(&far, &cam, &opts).unwrap().rgb);
}

/// The shared-subtree form (`svo::dag`) is read by the same shaders: a scene built as a dag
/// (menger:4) and one made a dag after it was built (perlin:64's shape, with far pointers) render on the
/// GPU the very images of their plain forms, single-hit modes and a path-traced sample alike,
/// and the CPU's.
#[test]
fn the_shared_form_renders_as_the_plain_one() {
    let Some(dev) = common::gpu_device() else { return };
    let g = GpuRenderer::new(dev.clone()).unwrap();
    let menger = svo_scene::load(&SceneSpec::Menger { level: 4 }).unwrap();
    let perlin = svo_scene::load(&SceneSpec::Perlin { size: 64, seed: 3 }).unwrap();
    let far = PackOptions { max_near_offset: 3, ..Default::default() };
    let pairs = [
        (Scene { octree: menger.octree.to_plain(PackOptions::default()).unwrap(), ..menger.clone() }, menger),
        // Its colours are jittered voxel by voxel, so only its shape shares.
        (
            Scene { octree: perlin.octree.shape_dag(far).unwrap().to_plain(far).unwrap(), ..perlin.clone() },
            Scene { octree: perlin.octree.shape_dag(far).unwrap(), ..perlin },
        ),
    ];
    assert!(pairs[1].1.octree.far_pointer_count() > 0, "far pointers into shared grids");
    for (plain, dag) in &pairs {
        assert!(dag.octree.is_shared() && !plain.octree.is_shared());
        assert!(dag.octree.grid_count() < plain.octree.grid_count(), "{}: something is shared", dag.name);
        let cam = Camera::orbit(plain.extent, Orbit { dist: 0.9, ..Orbit::default() });
        for mode in [Mode::Mask, Mode::Normals, Mode::Depth, Mode::Shaded, Mode::Steps] {
            let opts = RenderOptions { width: 160, height: 100, mode, ..Default::default() };
            let a = g.render(plain, &cam, &opts).unwrap().frame.rgb;
            let b = g.render(dag, &cam, &opts).unwrap().frame.rgb;
            assert_eq!(a, b, "{} {}: the dag renders another image", dag.name, mode.name());
            if matches!(mode, Mode::Mask | Mode::Normals) {
                assert_eq!(b, svo_cpu::render(dag, &cam, &opts).unwrap().rgb, "{} {}", dag.name, mode.name());
            }
        }
        let settings = svo_core::GiSettings { seed: 7, ..Default::default() };
        let trace = |scene: &Scene| {
            let up = svo_gpu::GpuScene::upload(&dev, scene).unwrap();
            let mut t = svo_gpu::GpuPathTracer::new(&dev, &up, &cam, 64, 40, settings).unwrap();
            t.add_sample();
            t.radiance().unwrap()
        };
        assert_eq!(trace(plain), trace(dag), "{}: gi", dag.name);
    }
}

/// A scene larger than one storage binding is split over several (`cells.wgsl`): with the
/// device's largest binding made small, scenes of 2, 3 and 4 bindings render the very images
/// they render in one, and one past four bindings is an error naming both sizes.
#[test]
fn scenes_split_over_bindings_agree() {
    let Some(dev) = common::gpu_device() else { return };
    let whole = GpuRenderer::new(dev.clone()).unwrap();
    let perlin = svo_scene::load(&SceneSpec::Perlin { size: 64, seed: 3 }).unwrap();
    let terrain = svo_scene::load(&SceneSpec::Terrain { size: 96, seed: 5 }).unwrap();
    for (scene, limit, expected) in [(&terrain, 256 << 10, 4), (&perlin, 256 << 10, 3), (&terrain, 512 << 10, 2)] {
        let bytes = scene.octree.stats().bytes;
        assert!(bytes > limit, "{}: {bytes} bytes fit one binding of {limit}", scene.name);
        let small = dev.clone().with_binding_limit(limit);
        assert_eq!(svo_gpu::GpuScene::upload(&small, scene).unwrap().cell_bindings(), expected, "{}", scene.name);
        let split = GpuRenderer::new(small.clone()).unwrap();
        let cam = Camera::orbit(scene.extent, Orbit::default());
        for mode in [Mode::Mask, Mode::Normals, Mode::Depth, Mode::Shaded] {
            let opts = RenderOptions { width: 160, height: 100, mode, ..Default::default() };
            let a = whole.render(scene, &cam, &opts).unwrap().frame.rgb;
            let b = split.render(scene, &cam, &opts).unwrap().frame.rgb;
            assert_eq!(a, b, "{} {} over {expected} bindings", scene.name, mode.name());
            if mode != Mode::Shaded {
                let c = svo_cpu::render(scene, &cam, &opts).unwrap().rgb;
                let d = differing(&c, &b, u8::from(mode == Mode::Depth));
                assert!(d <= 0.0005, "{} {}: {:.4}% differ from the CPU", scene.name, mode.name(), 100.0 * d);
            }
        }
        // The path tracer reads the same cells.
        let settings = svo_core::GiSettings { seed: 7, ..Default::default() };
        let trace = |d: &svo_gpu::GpuDevice| {
            let up = svo_gpu::GpuScene::upload(d, scene).unwrap();
            let mut t = svo_gpu::GpuPathTracer::new(d, &up, &cam, 64, 40, settings).unwrap();
            t.add_sample();
            t.radiance().unwrap()
        };
        assert_eq!(trace(&dev), trace(&small), "{}: gi over {expected} bindings", scene.name);
    }
    // Past four bindings: refused, naming the scene's size and what the device can bind.
    let tiny = dev.with_binding_limit(64 << 10);
    let bytes = perlin.octree.stats().bytes;
    let e = svo_gpu::GpuScene::upload(&tiny, &perlin).err().expect("too large for four bindings of 64 KiB");
    assert!(matches!(e, svo_gpu::GpuError::TooLarge { .. }), "{e}");
    let msg = e.to_string();
    assert!(msg.contains(&bytes.to_string()) && msg.contains(&(4u64 * (64 << 10)).to_string()), "{msg}");
}

/// The cone tracer's entries (three words a cell) split over bindings as the cells are: with the
/// device's largest binding made small, entries over 2, 4 and 8 bindings (the cells over one to
/// four) give the very `vct` and `vct-indirect` images of one binding, and entries past the
/// device's radiance bindings are refused, naming both sizes.
#[test]
fn cone_radiance_split_over_bindings_agrees() {
    let Some(dev) = common::gpu_device() else { return };
    let scene = svo_scene::load(&SceneSpec::Terrain { size: 96, seed: 5 }).unwrap();
    let cam = Camera::orbit(scene.extent, Orbit::default());
    let whole = GpuRenderer::new(dev.clone()).unwrap();
    let sky = RenderOptions::default().sky;
    let words = svo_light::Radiance::inject(&scene, &sky, svo_light::INJECTED_BOUNCES).unwrap().gpu_entries().unwrap();
    let entries = words.len() / svo_light::RADIANCE_WORDS;
    assert_eq!(entries, scene.octree.cells().len() + 1);
    let render = |g: &GpuRenderer, up: &svo_gpu::GpuScene, mode| {
        let opts = RenderOptions { width: 160, height: 100, mode, ..Default::default() };
        g.render_uploaded(up, &cam, &opts).unwrap().frame.rgb
    };
    let one = whole.upload(&scene).unwrap();
    one.set_radiance(whole.device(), sky, &words).unwrap();
    assert_eq!(one.radiance_bindings(), Some(1));
    let reference = [Mode::Vct, Mode::VctIndirect].map(|m| render(&whole, &one, m));
    for rgb in &reference {
        assert!(rgb.chunks_exact(3).any(|p| p != &rgb[..3]), "uniform image");
    }
    // Bindings of 2^s entries, for each s that needs more than one and at most the device's
    // radiance bindings (on terrain:96 and lavapipe's eight, 2, 4 and 8 of them).
    let most = dev.radiance_bindings() as usize;
    let mut seen = Vec::new();
    let mut chunk = entries.next_power_of_two() / 2;
    while entries.div_ceil(chunk) <= most {
        let k = entries.div_ceil(chunk);
        let small = dev.clone().with_binding_limit(chunk as u64 * 12);
        let split = GpuRenderer::new(small.clone()).unwrap();
        let up = split.upload(&scene).unwrap();
        up.set_radiance(&small, sky, &words).unwrap();
        assert_eq!(up.radiance_bindings(), Some(k));
        for (mode, want) in [Mode::Vct, Mode::VctIndirect].into_iter().zip(&reference) {
            let got = render(&split, &up, mode);
            assert!(got == *want, "{} over {k} bindings (cells over {})", mode.name(), up.cell_bindings());
        }
        seen.push(k);
        chunk /= 2;
    }
    assert!(seen.len() >= 3 && seen.contains(&most), "binding counts tried: {seen:?}");
    // Past the device's radiance bindings: refused, with the entries' size and what it binds.
    // Bindings of 4 * 2^s bytes, 2^s the fewest cells that four of them hold: the cells fit,
    // but radiance bindings hold a power of two of 12-byte entries, 2^s / 4 of them, and eight
    // hold only 2 * 2^s (at most half of the cells' four: lavapipe's 128 MiB bindings are such).
    let cells_per_binding = (entries - 1).div_ceil(4).next_power_of_two();
    let tiny = dev.with_binding_limit(cells_per_binding as u64 * 4);
    let up = svo_gpu::GpuScene::upload(&tiny, &scene).unwrap();
    let e = up.set_radiance(&tiny, sky, &words).expect_err("too large for the radiance bindings");
    assert!(matches!(e, svo_gpu::GpuError::TooLarge { .. }), "{e}");
    let (bytes, limit) = (words.len() * 4, most * (cells_per_binding / 4) * 12);
    let msg = e.to_string();
    assert!(msg.contains(&bytes.to_string()) && msg.contains(&limit.to_string()), "{msg}");
    assert_eq!(up.radiance_bindings(), None, "nothing uploaded");
}

/// A new sky (the viewer's sun keys) injects and uploads the light again, replacing the old:
/// the frame after the change is the frame of a scene uploaded under the new sky, and differs
/// from the old sky's.
#[test]
fn a_new_sky_replaces_the_cone_tracers_light() {
    use svo_core::Backend;
    let Some(g) = gpu() else { return };
    let scene = std::sync::Arc::new(svo_scene::load(&SceneSpec::Terrain { size: 64, seed: 4 }).unwrap());
    let cam = Camera::orbit(scene.extent, Orbit::default());
    let morning = RenderOptions { width: 160, height: 100, mode: Mode::Vct, ..Default::default() };
    let evening =
        RenderOptions { sky: svo_core::Sky { sun_dir: glam::Vec3::new(-0.8, 0.3, 0.25), ..morning.sky }, ..morning };
    let moved = Backend::upload(&g, scene.clone()).unwrap();
    let first = moved.render(&cam, &morning).unwrap().frame.rgb;
    let after = moved.render(&cam, &evening).unwrap().frame.rgb;
    let fresh = Backend::upload(&g, scene.clone()).unwrap().render(&cam, &evening).unwrap().frame.rgb;
    assert!(after == fresh, "the frame after the sky moved is not the new sky's");
    assert!(differing(&first, &after, 8) > 0.05, "the sun moved and the image did not");
}

/// A scene of more than 300 MB of cells (perlin:640, about 340 MB: three of lavapipe's
/// 128 MiB bindings) renders on the GPU with the CPU's mask, normals and depth.
#[test]
fn a_scene_of_300_mb_renders_as_on_the_cpu() {
    let Some(dev) = common::gpu_device() else { return };
    let scene = svo_scene::load(&SceneSpec::Perlin { size: 640, seed: 1 }).unwrap();
    let bytes = scene.octree.stats().bytes;
    assert!(bytes > 300_000_000, "{bytes} bytes");
    let up = svo_gpu::GpuScene::upload(&dev, &scene).unwrap();
    eprintln!("{} bytes of cells over {} bindings of at most {}", bytes, up.cell_bindings(), dev.max_binding());
    drop(up);
    let g = GpuRenderer::new(dev).unwrap();
    let cam = Camera::orbit(scene.extent, Orbit { dist: 0.9, ..Orbit::default() });
    for mode in [Mode::Mask, Mode::Normals, Mode::Depth] {
        let (c, gp) = both(&g, &scene, &cam, mode, 320, 200);
        let d = differing(&c, &gp, u8::from(mode == Mode::Depth));
        assert!(d <= 0.0005, "{} {}: {:.4}% of pixels differ", scene.name, mode.name(), 100.0 * d);
    }
}

/// A frame that cannot be rendered is refused with the CPU renderer's own error, not a wgpu one.
#[test]
fn bad_frames_get_the_cpu_renderers_errors() {
    let Some(g) = gpu() else { return };
    let (scene, cam) = scenes().remove(0);
    let flat = Camera { target: cam.eye, ..cam };
    let opts = RenderOptions { width: 8, height: 8, ..Default::default() };
    let cpu = svo_cpu::render(&scene, &flat, &opts).unwrap_err();
    match g.render(&scene, &flat, &opts) {
        Err(svo_gpu::GpuError::Render(e)) => assert_eq!(e, cpu),
        Err(e) => panic!("expected the render error {cpu}, got {e}"),
        Ok(_) => panic!("rendered with eye = target"),
    }
    let huge = RenderOptions { width: 1 << 15, height: 1 << 15, ..Default::default() };
    assert!(matches!(g.render(&scene, &cam, &huge), Err(svo_gpu::GpuError::Render(_))));
}

/// The cone tracer's tolerance between CPU and GPU images: at most 0.2% of the pixels differ at
/// all, 0.01% by more than 2 of 255.
fn assert_cone_parity(what: &str, cpu: &[u8], gpu: &[u8]) {
    let (d0, d2) = (differing(cpu, gpu, 0), differing(cpu, gpu, 2));
    eprintln!("{what}: {:.3}% differ at all, {:.3}% by more than 2", 100.0 * d0, 100.0 * d2);
    assert!(
        d0 <= 0.002 && d2 <= 0.0001,
        "{what}: {:.3}% of pixels differ, {:.3}% by more than 2",
        100.0 * d0,
        100.0 * d2
    );
}

/// The cone tracer on the GPU (through the backend trait, which injects the light on the CPU
/// and uploads it) against the CPU's, metal's specular cone included: the same march in WGSL, so
/// all but a few pixels agree to within 2 of 255 (float rounding of sin, cos and log2 differs
/// between the two; a cone capped below the face it leaves takes a log2 at every step, so up to
/// 0.2% of pixels may differ at all: room:32 0.116%).
#[test]
fn cone_tracing_agrees_within_tolerance() {
    use svo_core::Backend;
    let Some(g) = gpu() else { return };
    for (scene, cam) in with_room() {
        let uploaded = Backend::upload(&g, scene.clone()).unwrap();
        let smooth = svo_core::ConeFilter::Smooth;
        for (mode, cone_filter) in
            [(Mode::Vct, Default::default()), (Mode::VctIndirect, Default::default()), (Mode::Vct, smooth)]
        {
            // Gathering at every pixel (shared gathers: `shared_gathers_agree`).
            let opts =
                RenderOptions { width: 320, height: 200, mode, gather_block: 1, cone_filter, ..Default::default() };
            let cpu = svo_cpu::render(&scene, &cam, &opts).unwrap();
            let gpu = uploaded.render(&cam, &opts).unwrap().frame;
            let first = &cpu.rgb[..3];
            assert!(cpu.rgb.chunks_exact(3).any(|p| p != first), "{} {}: uniform", scene.name, mode.name());
            assert_cone_parity(&format!("{} {} {}", scene.name, mode.name(), cone_filter.name()), &cpu.rgb, &gpu.rgb);
        }
    }
}

/// The GPU shares the diffuse gathers between the pixels of a block as the CPU does
/// (`render.wgsl`'s `share_gathers`, `RenderOptions::gather_block`): in blocks of 2, 4 and 8
/// pixels the two agree as closely as when every pixel gathers, and sharing is not ignored
/// (the images differ from gathering at every pixel).
#[test]
fn shared_gathers_agree() {
    use svo_core::Backend;
    let Some(g) = gpu() else { return };
    for (scene, cam) in with_room() {
        let uploaded = Backend::upload(&g, scene.clone()).unwrap();
        for mode in [Mode::Vct, Mode::VctIndirect] {
            let opts =
                |gather_block| RenderOptions { width: 320, height: 200, mode, gather_block, ..Default::default() };
            let every = uploaded.render(&cam, &opts(1)).unwrap().frame.rgb;
            for block in [2, 4, 8] {
                let cpu = svo_cpu::render(&scene, &cam, &opts(block)).unwrap().rgb;
                let gpu = uploaded.render(&cam, &opts(block)).unwrap().frame.rgb;
                let what = format!("{} {} blocks of {block}", scene.name, mode.name());
                assert_cone_parity(&what, &cpu, &gpu);
                let shared = differing(&every, &gpu, 0);
                eprintln!("{what}: {:.2}% differ from a gather per pixel", 100.0 * shared);
                assert!(
                    shared > 0.0,
                    "{} {} blocks of {block}: no pixel took a shared gather",
                    scene.name,
                    mode.name()
                );
            }
        }
    }
}

/// Other diffuse cone counts than the six (`RenderOptions::cones`: spiral cones, `cone.wgsl`'s
/// `cone_indirect`): the GPU's images agree with the CPU's as closely as with the six, and the
/// count is not ignored (the images differ from the six's).
#[test]
fn spiral_cones_agree() {
    use svo_core::Backend;
    let Some(g) = gpu() else { return };
    for (scene, cam) in with_room() {
        let uploaded = Backend::upload(&g, scene.clone()).unwrap();
        let opts = |cones| RenderOptions { width: 320, height: 200, mode: Mode::Vct, cones, ..Default::default() };
        let six = uploaded.render(&cam, &opts(svo_core::contract::DEFAULT_CONES)).unwrap().frame.rgb;
        for cones in [1, 16] {
            let cpu = svo_cpu::render(&scene, &cam, &opts(cones)).unwrap().rgb;
            let gpu = uploaded.render(&cam, &opts(cones)).unwrap().frame.rgb;
            let what = format!("{} vct, {cones} cones", scene.name);
            assert_cone_parity(&what, &cpu, &gpu);
            let moved = differing(&six, &gpu, 0);
            eprintln!("{what}: {:.2}% of pixels differ from the six cones'", 100.0 * moved);
            assert!(moved > 0.01, "{what}: the count made no difference ({:.4}% of pixels)", 100.0 * moved);
        }
    }
}

/// The cone tracer through panes of glass one behind another (`VCT_GLASS_LAYERS` of them, and
/// one more, shaded as diffuse): the GPU's images agree with the CPU's within 2 levels, and
/// through every pane but the one past the limit the red wall behind shows in the middle.
#[test]
fn cone_tracing_through_panes_agrees() {
    use svo::Voxel;
    use svo_core::contract::VCT_GLASS_LAYERS;
    use svo_scene::{Material, MaterialTable, Surface};
    let Some(g) = gpu() else { return };
    for panes in 1..=VCT_GLASS_LAYERS + 1 {
        let mut materials = MaterialTable::default();
        let clear = Surface::Glass { ior: 1.5, roughness: 0.1, transparency: 1.0 };
        let glass = materials.intern(Material { surface: clear, emission: 0.0 }).unwrap();
        // Panes across y, two voxels thick and a voxel apart; the wall at y = 27.
        let mut voxels = Vec::new();
        for (x, z) in (0..32).flat_map(|x| (0..32).map(move |z| (x, z))) {
            let rows = (0..panes).flat_map(|k| [3 + 3 * k, 4 + 3 * k]);
            voxels.extend(rows.map(|y| ([x, y, z], Voxel { color: [230, 240, 255], material: glass })));
            voxels.push(([x, 27, z], Voxel::rgb(220, 30, 20)));
        }
        let octree = svo::PackedOctree::from_voxels(5, voxels, PackOptions::default()).unwrap();
        let extent = svo::glam::UVec3::splat(32);
        let scene = Scene { name: format!("{panes} panes"), octree, extent, materials };
        let cam = Camera {
            eye: svo::glam::Vec3::new(13.0, 1.0, 19.0),
            target: svo::glam::Vec3::new(16.0, 30.0, 15.0),
            up: svo::glam::Vec3::Z,
            fov_deg: 40.0,
        };
        let opts = RenderOptions { width: 64, height: 48, mode: Mode::Vct, gather_block: 1, ..Default::default() };
        let cpu = svo_cpu::render(&scene, &cam, &opts).unwrap();
        let uploaded = svo_core::Backend::upload(&g, std::sync::Arc::new(scene)).unwrap();
        let gpu = uploaded.render(&cam, &opts).unwrap().frame;
        let (d0, d2) = (differing(&cpu.rgb, &gpu.rgb, 0), differing(&cpu.rgb, &gpu.rgb, 2));
        eprintln!("{panes} panes: {:.3}% differ at all, {:.3}% by more than 2", 100.0 * d0, 100.0 * d2);
        // No pixel by more than 2 levels (on lavapipe, 2.7% of the pixels differ by 1 or 2 with
        // five panes, 0.2% or fewer with fewer).
        assert!(d0 <= 0.05 && d2 == 0.0, "{panes} panes: {:.3}% differ, {:.3}% by more than 2", 100.0 * d0, 100.0 * d2);
        let centre = &gpu.rgb[(24 * 64 + 32) * 3..][..3];
        let [r, gr, b] = [0, 1, 2].map(|c| u32::from(centre[c]));
        assert_eq!(r > 2 * gr.max(b).max(8), panes <= VCT_GLASS_LAYERS, "{panes} panes: {centre:?}");
    }
}

/// Anti-aliasing the cone-traced modes with gathers shared in blocks: on both renderers an edge
/// ray takes the first gather of the first pass's block that serves it, or gathers its own
/// (`render.wgsl`'s `kept_gather`, `svo_cpu::antialias::refine`), so the images agree as the
/// first pass's do. (Before, the GPU's edge rays gathered at every ray: monu1's 320x200 `vct
/// --aa 4` then differed from the CPU's on 2.8% of the pixels, 0.5% by more than 2.)
#[test]
fn anti_aliased_edges_take_the_shared_gathers() {
    use svo_core::Backend;
    let Some(g) = gpu() else { return };
    for (scene, cam) in with_room() {
        let uploaded = Backend::upload(&g, scene.clone()).unwrap();
        for (mode, gather_block) in [(Mode::Vct, 4), (Mode::VctIndirect, 2), (Mode::Vct, 8)] {
            let opts = RenderOptions { width: 240, height: 150, mode, gather_block, aa: 4, ..Default::default() };
            let cpu = svo_cpu::render(&scene, &cam, &opts).unwrap().rgb;
            let gpu = uploaded.render(&cam, &opts).unwrap().frame.rgb;
            assert_cone_parity(&format!("{} {} --aa 4, blocks of {gather_block}", scene.name, mode.name()), &cpu, &gpu);
        }
    }
}

/// Adaptive anti-aliasing on the GPU (its `refine` and `encode` passes) against the CPU's: the
/// same edge test on the same bytes and the same rays, so the images agree as the modes' own
/// frames do (`shaded` within 2 levels on 99.5% of pixels; the cone tracer, gathering at every
/// ray, within 2 on all but 0.01%), and they do differ from the frames of one ray per pixel.
/// A ray count the grid cannot lay out is refused with the CPU's error.
#[test]
fn anti_aliasing_agrees() {
    use svo_core::Backend;
    let Some(g) = gpu() else { return };
    for (scene, cam) in with_room() {
        let uploaded = Backend::upload(&g, scene.clone()).unwrap();
        for (mode, aa, tol, at_all, over) in
            [(Mode::Shaded, 4, 2, 0.001, 0.005), (Mode::Shaded, 9, 2, 0.001, 0.005), (Mode::Vct, 4, 2, 0.004, 0.0001)]
        {
            let plain = RenderOptions { width: 240, height: 150, mode, gather_block: 1, ..Default::default() };
            let opts = RenderOptions { aa, ..plain };
            let cpu = svo_cpu::render(&scene, &cam, &opts).unwrap();
            let gpu = uploaded.render(&cam, &opts).unwrap().frame;
            let one = uploaded.render(&cam, &plain).unwrap().frame;
            let changed = differing(&one.rgb, &gpu.rgb, 0);
            let (d0, d2) = (differing(&cpu.rgb, &gpu.rgb, 0), differing(&cpu.rgb, &gpu.rgb, tol));
            let name = format!("{} {} --aa {aa}", scene.name, mode.name());
            eprintln!(
                "{name}: {:.3}% differ at all, {:.3}% by more than {tol}; {:.1}% anti-aliased",
                100.0 * d0,
                100.0 * d2,
                100.0 * changed
            );
            assert!(changed > 0.01, "{name}: only {:.3}% of pixels changed", 100.0 * changed);
            assert!(
                d0 <= at_all && d2 <= over,
                "{name}: {:.3}% differ, {:.3}% by more than {tol}",
                100.0 * d0,
                100.0 * d2
            );
        }
    }
    let (scene, cam) = scenes().remove(0);
    let bad = RenderOptions { width: 8, height: 8, aa: 5, ..Default::default() };
    let cpu = svo_cpu::render(&scene, &cam, &bad).unwrap_err();
    assert!(matches!(cpu, svo_core::RenderError::BadAa { aa: 5, .. }), "{cpu}");
    match g.render(&scene, &cam, &bad) {
        Err(svo_gpu::GpuError::Render(e)) => assert_eq!(e, cpu),
        Err(e) => panic!("expected {cpu}, got {e}"),
        Ok(_) => panic!("rendered --aa 5"),
    }
}
