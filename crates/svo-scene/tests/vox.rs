//! .vox loading: real files (through `SVORAY_VOX_CORPUS`), files written here, and broken ones.

use std::path::PathBuf;
use svo_scene::SceneError;
use svo_scene::vox::{load_vox, parse_vox};

/// The corpus directory, if the environment names one.
fn corpus() -> Option<PathBuf> {
    match std::env::var_os("SVORAY_VOX_CORPUS") {
        Some(d) => Some(PathBuf::from(d)),
        None => {
            eprintln!("SVORAY_VOX_CORPUS is not set: skipping the tests on real .vox files");
            None
        }
    }
}

fn corpus_files(dir: &PathBuf) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for sub in std::fs::read_dir(dir).unwrap() {
        let sub = sub.unwrap().path();
        if sub.is_dir() {
            for f in std::fs::read_dir(&sub).unwrap() {
                let f = f.unwrap().path();
                if f.extension().is_some_and(|e| e == "vox") {
                    out.push(f);
                }
            }
        }
    }
    out.sort();
    out
}

/// The voxel count in the first XYZI chunk, read straight from the bytes.
fn first_xyzi_count(bytes: &[u8]) -> Option<u32> {
    let at = bytes.windows(4).position(|w| w == b"XYZI")?;
    Some(u32::from_le_bytes(bytes[at + 12..at + 16].try_into().unwrap()))
}

/// A small two-model scene graph written with dot_vox: model 0 (3x2x1, odd sizes) as is at
/// (10, 0, 0), model 1 rotated 90° about z at (0, 0, 0).
fn written_scene() -> Vec<u8> {
    use dot_vox::*;
    let m0 = Model {
        size: Size { x: 3, y: 2, z: 1 },
        voxels: vec![Voxel { x: 0, y: 0, z: 0, i: 0 }, Voxel { x: 2, y: 1, z: 0, i: 1 }],
    };
    let m1 = Model { size: Size { x: 4, y: 1, z: 1 }, voxels: (0..4).map(|x| Voxel { x, y: 0, z: 0, i: 2 }).collect() };
    let tr = |t: &str, r: Option<&str>, child: u32| {
        let mut d = Dict::new();
        d.insert("_t".into(), t.into());
        if let Some(r) = r {
            d.insert("_r".into(), r.into());
        }
        SceneNode::Transform { attributes: Dict::new(), frames: vec![Frame::new(d)], child, layer_id: 0 }
    };
    let shape = |id: u32| SceneNode::Shape {
        attributes: Dict::new(),
        models: vec![ShapeModel { model_id: id, attributes: Dict::new() }],
    };
    // Rotation byte for (x, y) -> (-y, x): row 0 = (0, -1, 0), row 1 = (1, 0, 0), row 2 = (0, 0, 1).
    let rz90 = (1 | (1 << 4)).to_string(); // row 0 index 1, row 1 index 0, row 0 negative
    let data = DotVoxData {
        version: 150,
        index_map: DEFAULT_INDEX_MAP.to_vec(),
        models: vec![m0, m1],
        palette: DEFAULT_PALETTE.to_vec(),
        materials: vec![],
        scenes: vec![
            tr("0 0 0", None, 1),
            SceneNode::Group { attributes: Dict::new(), children: vec![2, 4] },
            tr("10 0 0", None, 3),
            shape(0),
            tr("0 0 0", Some(&rz90), 5),
            shape(1),
        ],
        layers: vec![],
    };
    let mut out = Vec::new();
    data.write_vox(&mut out).unwrap();
    out
}

#[test]
fn scene_graph_placement_and_frame() {
    let s = parse_vox(&written_scene(), "written.vox").unwrap();
    // Model 0 (3x2x1, pivot (1,1,0)) at t=(10,0,0) covers x 9..=11, y -1..=0.
    // Model 1 (4x1x1, pivot (2,0,0)) rotated: local x -2..=1 becomes world y, covering
    // y -2..=1 at x = -1 (the rotated voxel centre (−0.5) floors to −1). Box: x -1..=11, y -2..=1.
    assert_eq!(s.extent.to_array(), [13, 4, 1]);
    assert_eq!(s.octree.voxel_count(), 6);
    // Shifted by (1, 2, 0): model 0's voxel (0,0,0) lands at (9,-1)+(1,2) = (10, 1).
    let c0 = dot_vox::DEFAULT_PALETTE[0];
    assert_eq!(s.octree.get(10, 1, 0).map(|v| v.color), Some([c0.r, c0.g, c0.b]));
    assert!(s.octree.get(12, 2, 0).is_some(), "model 0's voxel (2,1,0)");
    for y in 0..4 {
        assert!(s.octree.get(0, y, 0).is_some(), "rotated model 1 fills the column x=0");
    }
}

#[test]
fn truncated_files_are_errors_at_every_length() {
    let bytes = written_scene();
    for len in 0..bytes.len() {
        let r = parse_vox(&bytes[..len], "cut.vox");
        match r {
            Err(SceneError::Vox { file, problem }) => {
                assert_eq!(file, "cut.vox");
                assert!(!problem.is_empty());
            }
            Err(e) => panic!("cut at {len}: unexpected error kind {e}"),
            // Cutting inside trailing optional chunks can leave a valid shorter file only if
            // the cut lands exactly between chunks; that must still parse as a proper scene.
            Ok(s) => assert!(s.octree.voxel_count() <= 6, "cut at {len}"),
        }
    }
}

#[test]
fn absurd_and_foreign_files_are_errors() {
    let mut bytes = written_scene();
    let at = bytes.windows(4).position(|w| w == b"SIZE").unwrap();
    bytes[at + 12..at + 16].copy_from_slice(&1_000_000u32.to_le_bytes());
    let e = parse_vox(&bytes, "huge.vox").unwrap_err().to_string();
    assert!(e.contains("huge.vox") && e.contains("absurd"), "{e}");
    let e = parse_vox(b"PNG\x89 not a vox file at all", "x.vox").unwrap_err().to_string();
    assert!(e.contains("not a MagicaVoxel .vox file"), "{e}");
    let e = load_vox(std::path::Path::new("/no/such/file.vox")).unwrap_err().to_string();
    assert!(e.contains("/no/such/file.vox"), "{e}");
    let e = load_vox(&std::env::temp_dir()).unwrap_err().to_string();
    assert!(e.contains("directory"), "{e}");
}

#[test]
fn a_shape_naming_a_missing_model_is_an_error() {
    let mut bytes = written_scene();
    // The last nSHP names model 1: make it name model 7.
    let at = bytes.windows(4).rposition(|w| w == b"nSHP").unwrap();
    // nSHP content: node id, dict (empty: 4 bytes), model count, model id.
    let id_at = at + 12 + 4 + 4 + 4;
    bytes[id_at..id_at + 4].copy_from_slice(&7u32.to_le_bytes());
    let e = parse_vox(&bytes, "bad.vox").unwrap_err().to_string();
    assert!(e.contains("model 7") && e.contains("2 models"), "{e}");
}

#[test]
fn every_corpus_file_loads_except_the_invalid_one() {
    let Some(dir) = corpus() else { return };
    let files = corpus_files(&dir);
    assert!(files.len() >= 15, "expected the shared corpus, found {files:?}");
    for f in files {
        let r = load_vox(&f);
        if f.ends_with("not_a.vox") {
            let e = r.expect_err("not_a.vox must not load").to_string();
            assert!(e.contains("not_a.vox"), "{e}");
            continue;
        }
        let s = r.unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        assert!(s.octree.voxel_count() > 0, "{} has voxels", f.display());
        s.octree.validate().unwrap();
        let bytes = std::fs::read(&f).unwrap();
        let models = bytes.windows(4).filter(|w| *w == b"XYZI").count();
        if models == 1 {
            assert_eq!(Some(s.octree.voxel_count() as u32), first_xyzi_count(&bytes), "{}", f.display());
        }
    }
}

#[test]
fn corpus_special_cases() {
    let Some(dir) = corpus() else { return };
    // Teardown chunks only: 8 dense models.
    let t = load_vox(&dir.join("vengi/teardown.vox")).unwrap();
    assert!(t.octree.voxel_count() > 9000);
    assert!(t.materials.len() > 1, "teardown has metal, glass or emissive materials");
    // monu3: the densest sample, counted as dot_vox counts it.
    let m = load_vox(&dir.join("magicavoxel-models/monu3.vox")).unwrap();
    assert_eq!(m.octree.voxel_count(), 848_469);
    // T-Rex: 255 old MATT chunks, all of type 0 (diffuse): one material.
    let r = load_vox(&dir.join("magicavoxel-models/T-Rex.vox")).unwrap();
    assert_eq!(r.materials.len(), 1, "MATT diffuse maps to the default material");
    // The rotated and translated models of test-transform stay inside the declared box.
    let s = load_vox(&dir.join("vengi/test-transform.vox")).unwrap();
    let side = s.octree.side() as u32;
    for (x, y, z) in [(s.extent.x, 0, 0), (0, s.extent.y, 0), (0, 0, s.extent.z)] {
        if x < side && y < side && z < side {
            assert_eq!(s.octree.get(x, y, z), None);
        }
    }
    // Its floor is one 128^2 plate, 6 thick, placed four times by translations (three of the
    // copies also turned or mirrored about z: _r 52, 36, 20): together they must cover the
    // 256 x 256 floor, 6 voxels thick everywhere. (The plate is symmetric under those flips, so
    // this checks the translations and the pivot; the odd-size rounding of rotated models is
    // the unit test `placement_rounds_about_the_pivot`.)

    let all = s.octree.voxels();
    let floor = all.iter().map(|(p, _)| p[2]).min().unwrap();
    let mut per_column = std::collections::HashMap::new();
    for ([x, y, z], _) in &all {
        if (floor..floor + 6).contains(z) {
            *per_column.entry((*x, *y)).or_insert(0u32) += 1;
        }
    }
    assert_eq!(per_column.len(), 256 * 256, "the floor covers 256 x 256 columns without gaps");
    let counts: std::collections::HashSet<u32> = per_column.values().copied().collect();
    assert_eq!(counts, std::collections::HashSet::from([6]), "the floor is 6 voxels thick everywhere");
    // Metal and glass in dot_vox's material file.
    let g = load_vox(&dir.join("dot_vox/metal-material.vox")).unwrap();
    assert!(g.materials.len() >= 2);
}

#[test]
fn real_files_cut_at_many_lengths_are_errors() {
    let Some(dir) = corpus() else { return };
    for name in
        ["vengi/teardown.vox", "bevy_vox_scene/test.vox", "magicavoxel-models/chr_knight.vox", "dot_vox/axes.vox"]
    {
        let bytes = std::fs::read(dir.join(name)).unwrap();
        let step = (bytes.len() / 300).max(1);
        for len in (0..bytes.len()).step_by(step) {
            match parse_vox(&bytes[..len], name) {
                Err(SceneError::Vox { file, .. }) => assert_eq!(file, name),
                Err(e) => panic!("{name} cut at {len}: unexpected error {e}"),
                Ok(_) => panic!("{name} cut at {len} of {} loaded", bytes.len()),
            }
        }
    }
}

/// Voxels sorted by position, for comparing scenes.
fn sorted(s: &svo_scene::Scene) -> Vec<([u32; 3], svo::Voxel)> {
    let mut v = s.octree.voxels();
    v.sort_by_key(|&(p, _)| p);
    v
}

#[test]
fn written_files_load_back_the_same_scene() {
    // A scene with materials and fewer than 255 colours: an exact round trip.
    let mut table = svo_scene::MaterialTable::default();
    let glass = table
        .intern(svo_scene::Material {
            surface: svo_scene::Surface::Glass { ior: 1.45, roughness: 0.0, transparency: 0.9 },
            emission: 0.0,
        })
        .unwrap();
    let lamp = table.intern(svo_scene::Material { surface: svo_scene::Surface::Diffuse, emission: 12.0 }).unwrap();
    let voxels: Vec<_> = (0..40u32)
        .map(|i| {
            (
                [i, i % 7, i % 3],
                svo::Voxel { color: [i as u8 * 6, 10, 200], material: [0, glass, lamp][i as usize % 3] },
            )
        })
        .collect();
    let octree = svo::PackedOctree::from_voxels(6, voxels, svo::PackOptions::default()).unwrap();
    let scene =
        svo_scene::Scene { name: "made".into(), octree, extent: svo::glam::UVec3::new(40, 7, 3), materials: table };
    let back = parse_vox(&svo_scene::write_vox(&scene).unwrap(), "made.vox").unwrap();
    assert_eq!(back.extent, scene.extent);
    let (a, b) = (sorted(&scene), sorted(&back));
    assert_eq!(a.len(), b.len());
    for ((pa, va), (pb, vb)) in a.iter().zip(&b) {
        assert_eq!((pa, va.color), (pb, vb.color));
        assert_eq!(scene.materials.get(va.material), back.materials.get(vb.material), "material of {pa:?}");
    }
}

#[test]
fn wide_scenes_are_written_as_several_models() {
    let scene = svo_scene::procedural::terrain(300, 2).unwrap();
    assert_eq!(scene.extent.to_array(), [300, 300, 150]);
    let bytes = svo_scene::write_vox(&scene).unwrap();
    assert_eq!(bytes.windows(4).filter(|w| *w == b"XYZI").count(), 4, "2 x 2 x 1 models of at most 256^3");
    let back = parse_vox(&bytes, "wide.vox").unwrap();
    assert_eq!(back.extent, scene.extent);
    let (a, b) = (sorted(&scene), sorted(&back));
    assert_eq!(a.len(), b.len());
    // More than 255 colours: positions are exact, colours quantized to the palette.
    for ((pa, va), (pb, vb)) in a.iter().zip(&b) {
        assert_eq!(pa, pb);
        for k in 0..3 {
            assert!(va.color[k].abs_diff(vb.color[k]) <= 16, "{pa:?}: {:?} vs {:?}", va.color, vb.color);
        }
    }
}
