//! Writing scenes as MagicaVoxel `.vox` files, so generated scenes open in MagicaVoxel.
//!
//! Scenes up to 256 voxels a side become one model in its own indices. Wider scenes are cut into
//! models of at most 256^3, each placed by a transform node so that it lands where it was (the
//! translation is the model's origin plus `floor(size / 2)`, MagicaVoxel's pivot); every tile of
//! the extent gets a model, empty or not, so the reloaded bounding box is the scene's extent.
//!
//! The palette holds at most 255 entries of (colour, material). A scene with more distinct
//! colours is quantized: channels lose low bits until the entries fit. Non-diffuse materials are
//! written as `MATL` chunks (`_metal`, `_glass`, `_emit`), the inverse of the loader's mapping.

use crate::{Material, Surface};
use crate::{Scene, SceneError};
use dot_vox::{Color, DotVoxData, Frame, Model, SceneNode, ShapeModel, Size};
use std::collections::HashMap;
use svo::Voxel;

/// Side of the models a wide scene is cut into.
const TILE: u32 = 256;

/// Encodes a scene as a `.vox` file.
pub fn write_vox(scene: &Scene) -> Result<Vec<u8>, SceneError> {
    let voxels = scene.octree.voxels();
    let (palette, index_of) = build_palette(&voxels);
    let tiles = scene.extent.map(|e| e.div_ceil(TILE).max(1));
    let tile_index = |p: [u32; 3]| -> usize {
        let t = p.map(|c| c / TILE);
        ((t[2] * tiles.y + t[1]) * tiles.x + t[0]) as usize
    };
    let mut models: Vec<Model> = Vec::new();
    for tz in 0..tiles.z {
        for ty in 0..tiles.y {
            for tx in 0..tiles.x {
                let o = [tx, ty, tz].map(|t| t * TILE);
                let size = [0, 1, 2].map(|a| (scene.extent[a] - o[a]).min(TILE));
                models.push(Model { size: Size { x: size[0], y: size[1], z: size[2] }, voxels: Vec::new() });
            }
        }
    }
    for (p, v) in &voxels {
        let m = &mut models[tile_index(*p)];
        let l = p.map(|c| (c % TILE) as u8);
        m.voxels.push(dot_vox::Voxel { x: l[0], y: l[1], z: l[2], i: index_of[&key(v)] });
    }
    let scenes = if models.len() == 1 { Vec::new() } else { scene_graph(&models, tiles.to_array()) };
    let materials =
        palette.iter().enumerate().filter_map(|(i, (_, m))| matl(i as u32 + 1, &scene.materials.get(*m))).collect();
    let mut rgba: Vec<Color> = palette.iter().map(|(c, _)| Color { r: c[0], g: c[1], b: c[2], a: 255 }).collect();
    rgba.resize(256, Color { r: 0, g: 0, b: 0, a: 255 });
    let data = DotVoxData {
        version: 150,
        index_map: dot_vox::DEFAULT_INDEX_MAP.to_vec(),
        models,
        palette: rgba,
        materials,
        scenes,
        layers: Vec::new(),
    };
    let mut out = Vec::new();
    data.write_vox(&mut out).map_err(|e| SceneError::Io { file: scene.name.clone(), error: e })?;
    Ok(out)
}

/// A palette entry: colour and material id.
type Key = ([u8; 3], u8);

fn key(v: &Voxel) -> Key {
    (v.color, v.material)
}

/// At most 255 (colour, material) entries, and each voxel key's 0-based index.
fn build_palette(voxels: &[([u32; 3], Voxel)]) -> (Vec<Key>, HashMap<Key, u8>) {
    let mut drop = 0u32;
    loop {
        let q = |c: [u8; 3]| c.map(|x| ((x >> drop) << drop) | if drop > 0 { 1 << (drop - 1) } else { 0 });
        let mut entries: Vec<Key> = Vec::new();
        let mut index: HashMap<Key, u8> = HashMap::new();
        let mut seen: HashMap<Key, u8> = HashMap::new();
        let mut fits = true;
        for (_, v) in voxels {
            let k = key(v);
            if index.contains_key(&k) {
                continue;
            }
            let qk = (q(k.0), k.1);
            let i = match seen.get(&qk) {
                Some(&i) => i,
                None => {
                    if entries.len() == 255 {
                        fits = false;
                        break;
                    }
                    entries.push(qk);
                    seen.insert(qk, (entries.len() - 1) as u8);
                    (entries.len() - 1) as u8
                }
            };
            index.insert(k, i);
        }
        if fits {
            return (entries, index);
        }
        drop += 1;
    }
}

/// Root transform, a group, and a transform and shape per model.
fn scene_graph(models: &[Model], tiles: [u32; 3]) -> Vec<SceneNode> {
    let transform = |t: [i32; 3], child: u32| {
        let mut d = dot_vox::Dict::new();
        d.insert("_t".into(), format!("{} {} {}", t[0], t[1], t[2]));
        SceneNode::Transform { attributes: dot_vox::Dict::new(), frames: vec![Frame::new(d)], child, layer_id: 0 }
    };
    let n = models.len() as u32;
    let mut nodes = vec![
        transform([0; 3], 1),
        SceneNode::Group { attributes: dot_vox::Dict::new(), children: (0..n).map(|i| 2 + 2 * i).collect() },
    ];
    for (i, m) in models.iter().enumerate() {
        let i = i as u32;
        let tile = [i % tiles[0], (i / tiles[0]) % tiles[1], i / (tiles[0] * tiles[1])];
        let size = [m.size.x, m.size.y, m.size.z];
        let t = [0, 1, 2].map(|a| (tile[a] * TILE + size[a] / 2) as i32);
        nodes.push(transform(t, 3 + 2 * i));
        nodes.push(SceneNode::Shape {
            attributes: dot_vox::Dict::new(),
            models: vec![ShapeModel { model_id: i, attributes: dot_vox::Dict::new() }],
        });
    }
    nodes
}

/// The MATL chunk of a non-diffuse material.
fn matl(id: u32, m: &Material) -> Option<dot_vox::Material> {
    let mut p = dot_vox::Dict::new();
    let mut set = |k: &str, v: String| {
        p.insert(k.to_string(), v);
    };
    if m.is_emissive() {
        set("_type", "_emit".into());
        set("_emit", format!("{}", (m.emission / 4.0).min(1.0)));
        set("_flux", format!("{}", (m.emission / 4.0).max(1.0).log2()));
    } else {
        match m.surface {
            Surface::Diffuse => return None,
            Surface::Metal { roughness, metalness } => {
                set("_type", "_metal".into());
                set("_rough", roughness.to_string());
                set("_metal", metalness.to_string());
            }
            Surface::Glass { ior, roughness, transparency } => {
                set("_type", "_glass".into());
                set("_ri", ior.to_string());
                set("_ior", (ior - 1.0).to_string());
                set("_rough", roughness.to_string());
                set("_trans", transparency.to_string());
            }
        }
    }
    Some(dot_vox::Material { id, properties: p })
}
