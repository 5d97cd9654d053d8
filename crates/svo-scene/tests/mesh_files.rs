//! Mesh files: OBJ with MTL (colours, textures, emission, glass, metal), glTF with node
//! transforms and materials, and hostile files, each an error naming the file, never a panic.

use glam::Vec3;
use std::path::PathBuf;
use svo_scene::material::Surface;
use svo_scene::mesh::Mesh;
use svo_scene::voxelize::{MeshOptions, UpAxis, voxelize};
use svo_scene::{Budget, SceneSpec, load_with_notes};

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("svoray-mesh-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A unit cube as OBJ faces (quads), material `mat` on the faces listed in `first`, `rest` on the
/// others.
fn cube_obj(first: &str, rest: &str) -> String {
    let mut s = String::from("mtllib m.mtl\n");
    for z in [0, 1] {
        for y in [0, 1] {
            for x in [0, 1] {
                s += &format!("v {x} {y} {z}\nvt {x} {y}\n");
            }
        }
    }
    // Vertex index: 1 + x + 2y + 4z.
    s += &format!("usemtl {first}\nf 1/1 3/3 4/4 2/2\n");
    s += &format!(
        "usemtl {rest}\nf 5/5 6/6 8/8 7/7\nf 1/1 2/2 6/6 5/5\nf 3/3 7/7 8/8 4/4\nf 1/1 5/5 7/7 3/3\nf 2/2 4/4 8/8 6/6\n"
    );
    s
}

#[test]
fn obj_materials_map_to_colours_and_surfaces() {
    let d = scratch("mtl");
    std::fs::write(d.join("cube.obj"), cube_obj("lamp", "red")).unwrap();
    std::fs::write(
        d.join("m.mtl"),
        "newmtl red\nKd 1 0 0\nnewmtl lamp\nKd 1 1 1\nKe 4 2 0\nnewmtl glass\nKd 1 1 1\nd 0.2\nNi 1.4\nnewmtl steel\nKd 0.5 0.5 0.5\nPm 1\nPr 0.3\n",
    )
    .unwrap();
    let mesh = Mesh::load(&d.join("cube.obj"), &Budget::machine_default()).unwrap();
    assert_eq!(mesh.triangles.len(), 12);
    let by_name = |n: &str| mesh.materials.iter().find(|m| m.name == n).unwrap();
    assert_eq!(by_name("red").color, Vec3::new(1.0, 0.0, 0.0));
    assert_eq!(by_name("lamp").material.emission, 4.0);
    assert_eq!(by_name("lamp").color, Vec3::new(1.0, 0.5, 0.0));
    assert_eq!(by_name("glass").material.surface, Surface::Glass { ior: 1.4, roughness: 0.0, transparency: 0.8 });
    assert_eq!(by_name("steel").material.surface, Surface::Metal { roughness: 0.3, metalness: 1.0 });

    let (scene, stats) = voxelize(
        "cube".into(),
        &mesh,
        &MeshOptions { resolution: 16, ..Default::default() },
        &Budget::machine_default(),
    )
    .unwrap();
    assert!(stats.surface_voxels > 0);
    // The bottom face (z = 0) is the lamp, the top one red; interior voxels are empty.
    let at = |x, y, z| {
        scene.octree.trace(&svo::Ray::new(Vec3::new(x, y, z), Vec3::Z), svo::Span::default()).map(|h| h.voxel)
    };
    let bottom = at(8.5, 8.5, -1.0).expect("the bottom face");
    assert_eq!(bottom.color, [255, 188, 0], "Ke 4 2 0 normalised, sRGB");
    assert!(scene.materials.get(bottom.material).is_emissive());
    let top =
        scene.octree.trace(&svo::Ray::new(Vec3::new(8.5, 8.5, 20.0), -Vec3::Z), svo::Span::default()).unwrap().voxel;
    assert_eq!(top.color, [255, 0, 0]);
    assert_eq!(scene.extent, glam::UVec3::splat(16));
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn textures_colour_voxels_and_a_missing_one_warns() {
    let d = scratch("tex");
    std::fs::write(d.join("cube.obj"), cube_obj("tex", "tex")).unwrap();
    std::fs::write(d.join("m.mtl"), "newmtl tex\nKd 1 1 1\nmap_Kd checker.png\n").unwrap();
    // Left half blue, right half yellow.
    let img =
        image::RgbImage::from_fn(8, 8, |x, _| if x < 4 { image::Rgb([0, 0, 255]) } else { image::Rgb([255, 255, 0]) });
    img.save(d.join("checker.png")).unwrap();
    let budget = Budget::machine_default();
    let mesh = Mesh::load(&d.join("cube.obj"), &budget).unwrap();
    assert!(mesh.warnings.is_empty(), "{:?}", mesh.warnings);
    let (scene, _) =
        voxelize("tex".into(), &mesh, &MeshOptions { resolution: 16, ..Default::default() }, &budget).unwrap();
    let top = |x: f32| {
        scene.octree.trace(&svo::Ray::new(Vec3::new(x, 8.5, 20.0), -Vec3::Z), svo::Span::default()).unwrap().voxel.color
    };
    assert_eq!(top(2.5), [0, 0, 255]);
    assert_eq!(top(13.5), [255, 255, 0]);

    std::fs::remove_file(d.join("checker.png")).unwrap();
    let (scene, notes) =
        load_with_notes(&SceneSpec::parse(d.join("cube.obj").to_str().unwrap()).unwrap(), &budget).unwrap();
    assert!(notes.iter().any(|n| n.contains("warning") && n.contains("checker.png")), "{notes:?}");
    assert!(scene.octree.voxel_count() > 0);
    std::fs::remove_dir_all(&d).ok();
}

/// A glTF of one triangle-pair quad, its buffer a data URI, under a node that moves and scales
/// it, with an emissive and a glass material.
fn gltf_quad(buffer_uri: &str, extra_node: &str) -> String {
    format!(
        r#"{{"asset":{{"version":"2.0"}},"scene":0,"scenes":[{{"nodes":[0]}}],
"nodes":[{{"children":[1],"translation":[10,0,0]}},{{"mesh":0,"scale":[2,2,2]}}{extra_node}],
"meshes":[{{"primitives":[{{"attributes":{{"POSITION":0}},"indices":1,"material":0}}]}}],
"materials":[{{"name":"lamp","emissiveFactor":[1,1,1],"extensions":{{"KHR_materials_emissive_strength":{{"emissiveStrength":5}}}}}}],
"extensionsUsed":["KHR_materials_emissive_strength"],
"buffers":[{{"byteLength":60,"uri":"{buffer_uri}"}}],
"bufferViews":[{{"buffer":0,"byteOffset":0,"byteLength":48}},{{"buffer":0,"byteOffset":48,"byteLength":12}}],
"accessors":[{{"bufferView":0,"componentType":5126,"count":4,"type":"VEC3","min":[0,0,0],"max":[1,1,0]}},
{{"bufferView":1,"componentType":5123,"count":6,"type":"SCALAR"}}]}}"#
    )
}

fn quad_buffer() -> Vec<u8> {
    let mut b = Vec::new();
    for p in [[0f32, 0., 0.], [1., 0., 0.], [1., 1., 0.], [0., 1., 0.]] {
        for c in p {
            b.extend(c.to_le_bytes());
        }
    }
    for i in [0u16, 1, 2, 0, 2, 3] {
        b.extend(i.to_le_bytes());
    }
    b
}

fn base64(b: &[u8]) -> String {
    const T: &[u8] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::new();
    for c in b.chunks(3) {
        let n =
            (u32::from(c[0]) << 16) | (u32::from(*c.get(1).unwrap_or(&0)) << 8) | u32::from(*c.get(2).unwrap_or(&0));
        for k in 0..=c.len() {
            s.push(T[((n >> (18 - 6 * k)) & 63) as usize] as char);
        }
    }
    s
}

#[test]
fn gltf_nodes_transform_and_materials_map() {
    let d = scratch("gltf");
    let uri = format!("data:application/octet-stream;base64,{}", base64(&quad_buffer()));
    std::fs::write(d.join("quad.gltf"), gltf_quad(&uri, "")).unwrap();
    // The same with the buffer in a file beside it.
    std::fs::write(d.join("quad.bin"), quad_buffer()).unwrap();
    std::fs::write(d.join("file.gltf"), gltf_quad("quad.bin", "")).unwrap();
    for f in ["quad.gltf", "file.gltf"] {
        let mesh = Mesh::load(&d.join(f), &Budget::machine_default()).unwrap();
        assert_eq!(mesh.triangles.len(), 2, "{f}");
        let (lo, hi) = mesh.bounds();
        assert_eq!((lo, hi), (Vec3::new(10.0, 0.0, 0.0), Vec3::new(12.0, 2.0, 0.0)), "{f}: translate(10) * scale(2)");
        let lamp = &mesh.materials[mesh.triangle_materials[0] as usize];
        assert_eq!(lamp.material.emission, 5.0, "{f}");
        let (scene, stats) = voxelize(
            f.into(),
            &mesh,
            &MeshOptions { resolution: 8, up: UpAxis::Z, ..Default::default() },
            &Budget::machine_default(),
        )
        .unwrap();
        // A flat quad at z = 0: one layer of 8 x 8 voxels.
        assert_eq!(stats.surface_voxels, 64, "{f}");
        assert_eq!(scene.extent, glam::UVec3::new(8, 8, 1));
    }
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn hostile_meshes_are_errors_naming_the_file() {
    let d = scratch("hostile");
    let budget = Budget::machine_default();
    let uri = format!("data:application/octet-stream;base64,{}", base64(&quad_buffer()));
    let cases: Vec<(&str, String, &str)> = vec![
        ("empty.obj", String::new(), "no triangles"),
        ("points.obj", "v 0 0 0\nv 1 0 0\n".into(), "no triangles"),
        ("nan.obj", "v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n".into(), "not a finite"),
        ("inf.obj", "v 0 0 0\nv 1e39 0 0\nv 0 1 0\nf 1 2 3\n".into(), "not a finite"),
        ("index.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n".into(), "OBJ"),
        ("flat.obj", "v 0 0 0\nv 0 0 0\nv 0 0 0\nf 1 2 3\n".into(), "no extent"),
        ("binary.obj", "\u{0}\u{1}\u{2}garbage\u{ff}".into(), "no triangles"),
        ("bad.gltf", "{not json".into(), "glTF"),
        ("short.gltf", gltf_quad(&uri, "").replace("\"byteLength\":60", "\"byteLength\":600"), "holds"),
        (
            "view.gltf",
            gltf_quad(&uri, "").replace("\"byteOffset\":48,\"byteLength\":12", "\"byteOffset\":50,\"byteLength\":12"),
            "past",
        ),
        ("count.gltf", gltf_quad(&uri, "").replace("\"count\":6", "\"count\":4000000000"), "past"),
        ("index.gltf", gltf_quad(&uri, "").replace("\"count\":4,", "\"count\":2,"), "vertex"),
        ("net.gltf", gltf_quad("http://example.com/x.bin", ""), "not a local file"),
        ("dev.gltf", gltf_quad("/dev/zero", ""), "is a device"),
        ("missing.gltf", gltf_quad("nothere.bin", ""), "nothere.bin"),
    ];
    for (name, text, expect) in cases {
        let path = d.join(name);
        std::fs::write(&path, text).unwrap();
        let e = Mesh::load(&path, &budget).and_then(|m| {
            voxelize(name.into(), &m, &MeshOptions::default(), &budget)
                .map(|_| ())
                .map_err(|e| svo_scene::SceneError::Vox { file: path.display().to_string(), problem: e.to_string() })
        });
        let msg = e.expect_err(name).to_string();
        assert!(msg.contains(name), "{name}: the message names the file: {msg}");
        assert!(msg.contains(expect), "{name}: expected '{expect}' in: {msg}");
    }
    // Absurd resolutions.
    std::fs::write(d.join("ok.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    let m = Mesh::load(&d.join("ok.obj"), &budget).unwrap();
    for r in [0, svo_scene::voxelize::MAX_RESOLUTION + 1] {
        let e = voxelize("ok".into(), &m, &MeshOptions { resolution: r, ..Default::default() }, &budget).unwrap_err();
        assert!(e.to_string().contains("resolution"), "{e}");
    }
    // Many huge overlapping triangles: refused by the estimate, not run for hours.
    let mut s = String::from("v 0 0 0\nv 1 0 0\nv 0 1 1\n");
    for _ in 0..200_000 {
        s += "f 1 2 3\n";
    }
    std::fs::write(d.join("stack.obj"), s).unwrap();
    let m = Mesh::load(&d.join("stack.obj"), &budget).unwrap();
    let e =
        voxelize("stack".into(), &m, &MeshOptions { resolution: 8192, ..Default::default() }, &Budget::bytes(1 << 30))
            .unwrap_err();
    assert!(e.to_string().contains("memory budget"), "{e}");
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn glb_reads_its_binary_chunk() {
    let d = scratch("glb");
    let json = gltf_quad("", "").replace(",\"uri\":\"\"", "");
    let mut json = json.into_bytes();
    while !json.len().is_multiple_of(4) {
        json.push(b' ');
    }
    let mut bin = quad_buffer();
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let total = 12 + 8 + json.len() + 8 + bin.len();
    let mut glb = Vec::new();
    glb.extend(b"glTF");
    glb.extend(2u32.to_le_bytes());
    glb.extend((total as u32).to_le_bytes());
    glb.extend((json.len() as u32).to_le_bytes());
    glb.extend(b"JSON");
    glb.extend(&json);
    glb.extend((bin.len() as u32).to_le_bytes());
    glb.extend(b"BIN\0");
    glb.extend(&bin);
    std::fs::write(d.join("quad.glb"), &glb).unwrap();
    let mesh = Mesh::load(&d.join("quad.glb"), &Budget::machine_default()).unwrap();
    assert_eq!(mesh.triangles.len(), 2);
    assert_eq!(mesh.bounds().1, Vec3::new(12.0, 2.0, 0.0));
    // Cut anywhere, it is an error naming the file, never a panic.
    for cut in (0..glb.len()).step_by(7) {
        std::fs::write(d.join("cut.glb"), &glb[..cut]).unwrap();
        let e = Mesh::load(&d.join("cut.glb"), &Budget::machine_default()).expect_err("a cut GLB");
        assert!(e.to_string().contains("cut.glb"), "{e}");
    }
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn gltf_textures_metal_glass_and_the_node_hierarchy() {
    // tests/data/mesh/quad.gltf and .glb: one mesh of two primitives (a textured metal, a glass)
    // under a node rotated, scaled and moved, and again at the root.
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/mesh");
    for f in ["quad.gltf", "quad.glb"] {
        let mesh = Mesh::load(&dir.join(f), &Budget::machine_default()).unwrap();
        assert!(mesh.warnings.is_empty(), "{f}: {:?}", mesh.warnings);
        assert_eq!(mesh.triangles.len(), 8, "{f}");
        let metal = &mesh.materials[1];
        assert_eq!(metal.material.surface, Surface::Metal { roughness: 0.3, metalness: 0.8 }, "{f}");
        let texel = metal.color_at(glam::Vec2::new(0.5, 0.5));
        let linear = |c: f32| ((c / 255.0 + 0.055) / 1.055).powf(2.4);
        assert!(
            (texel - Vec3::new(linear(200.0), linear(30.0), linear(30.0))).abs().max_element() < 1e-4,
            "{f}: {texel}"
        );
        assert_eq!(
            mesh.materials[2].material.surface,
            Surface::Glass { ior: 1.33, roughness: 1.0, transparency: 0.9 },
            "{f}"
        );
        // The rotated copy: translate (3, 0, 0) * rotate 90 degrees about z * scale 2, after the
        // child's lift by 1 in z: its quad spans x in [1, 3], y in [0, 2], z = 2.
        let (lo, hi) = mesh.bounds();
        assert!(
            (lo - Vec3::new(0.0, 0.0, 0.0)).length() < 1e-5 && (hi - Vec3::new(3.0, 2.0, 2.0)).length() < 1e-5,
            "{f}: {lo} {hi}"
        );
    }
}

#[test]
fn octree_files_keep_the_scene_its_extent_and_materials() {
    let d = scratch("svo");
    let budget = Budget::machine_default();
    let room = svo_scene::load_with(&SceneSpec::parse("room:32").unwrap(), &budget).unwrap();
    assert!(room.materials.len() > 2, "the room has glass, metal and a lamp");
    let path = d.join("room.svo");
    svo_scene::write_svo(&path, &room).unwrap();
    let back = svo_scene::load_with(&SceneSpec::parse(path.to_str().unwrap()).unwrap(), &budget).unwrap();
    assert!(back.octree.is_mapped());
    assert_eq!(back.octree, room.octree);
    assert_eq!(back.extent, room.extent);
    assert_eq!(back.materials, room.materials);
    // A material table the renderers do not know is refused.
    let mut bytes = std::fs::read(&path).unwrap();
    bytes[76 + 20] = 0x7f; // material 1's kind, in the header: the header checksum catches it
    std::fs::write(&path, &bytes).unwrap();
    let e = svo_scene::open_svo(&path, false).unwrap_err().to_string();
    assert!(e.contains("room.svo") && e.contains("checksum"), "{e}");
    std::fs::remove_dir_all(&d).ok();
}
