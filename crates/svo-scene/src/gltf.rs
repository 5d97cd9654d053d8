//! glTF 2.0 (`.gltf` with its buffers, or `.glb`) into a [`Mesh`]: the default scene's nodes with
//! their transforms, triangle primitives, base colour, emission, metal and transmission.
//!
//! The `gltf` crate parses and validates the JSON; buffers, images and accessors are read here,
//! every size and offset checked against the bytes actually present (with checked arithmetic),
//! so a hostile file is an error, never a panic or an allocation it sized.

use crate::material::{Material, Surface};
use crate::mesh::{Mesh, MeshMaterial, bad, decode_texture, read_beside};
use crate::{Budget, MAX_INSTANCES, SceneError};
use glam::{Mat4, Vec2, Vec3};
use gltf::accessor::{DataType, Dimensions};
use std::path::Path;
use std::sync::Arc;

/// Deepest node hierarchy followed.
const MAX_NODE_DEPTH: usize = 64;

pub(crate) fn parse(bytes: &[u8], path: &Path, budget: &Budget) -> Result<Mesh, SceneError> {
    let err = |p: String| bad(path, &p);
    let invalid = |e: gltf::Error| err(format!("is not a valid glTF file: {e}"));
    let parsed = gltf::Gltf::from_slice_without_validation(bytes).map_err(invalid)?;
    // gltf-json's validation indexes a primitive's POSITION accessor before it checks that the
    // index exists (a panic on a hostile file): check every attribute's index first.
    let json = parsed.document.into_json();
    let accessors = json.accessors.len();
    for (m, mesh) in json.meshes.iter().enumerate() {
        for p in &mesh.primitives {
            let targets = p.targets.iter().flatten().flat_map(|t| [t.positions, t.normals, t.tangents]).flatten();
            if p.attributes.values().copied().chain(p.indices).chain(targets).any(|a| a.value() >= accessors) {
                return Err(err(format!("mesh {m} names an accessor past the {accessors} there are")));
            }
        }
    }
    let doc = &gltf::Document::from_json(json).map_err(invalid)?;
    let blob = parsed.blob;

    let mut buffers: Vec<Vec<u8>> = Vec::new();
    for b in doc.buffers() {
        let data = match b.source() {
            gltf::buffer::Source::Bin => blob
                .clone()
                .ok_or_else(|| err(format!("buffer {} is the GLB's binary chunk, which it lacks", b.index())))?,
            gltf::buffer::Source::Uri(uri) => read_uri(path, uri, budget)?,
        };
        if data.len() < b.length() {
            return Err(err(format!("buffer {} declares {} bytes but holds {}", b.index(), b.length(), data.len())));
        }
        buffers.push(data);
    }
    let view_bytes = |view: &gltf::buffer::View| -> Result<&[u8], SceneError> {
        let data = &buffers[view.buffer().index()];
        view.offset()
            .checked_add(view.length())
            .and_then(|end| data.get(view.offset()..end))
            .ok_or_else(|| err(format!("buffer view {} reaches past its buffer", view.index())))
    };

    let mut mesh = Mesh { materials: vec![MeshMaterial::default_grey()], ..Default::default() };
    // Mesh material index per glTF material (+1: 0 is the default grey).
    let mut textures: Vec<Option<Arc<crate::mesh::Texture>>> = vec![None; doc.textures().len()];
    for m in doc.materials() {
        let pbr = m.pbr_metallic_roughness();
        let f = pbr.base_color_factor();
        let mut color = Vec3::new(f[0], f[1], f[2]).max(Vec3::ZERO);
        let mut texture = None;
        if let Some(info) = pbr.base_color_texture() {
            let t = info.texture();
            if info.tex_coord() != 0 {
                mesh.warnings.push(format!(
                    "material {}: its texture uses coordinate set {}; only set 0 is read",
                    m.index().unwrap_or(0),
                    info.tex_coord()
                ));
            }
            if textures[t.index()].is_none() {
                let img = t.source();
                // From the JSON: `Image::source` unwraps a missing MIME type or URI.
                let json = &doc.as_json().images[img.index()];
                let loaded = match (&json.buffer_view, &json.uri) {
                    (Some(v), _) => match doc.views().nth(v.value()) {
                        Some(view) => view_bytes(&view).map(<[u8]>::to_vec),
                        None => Err(err(format!("image {} names a buffer view that does not exist", img.index()))),
                    },
                    (None, Some(uri)) => read_uri(path, uri, budget),
                    (None, None) => Err(err(format!("image {} has neither a buffer view nor a URI", img.index()))),
                }
                .map_err(|e| e.to_string())
                .and_then(|b| decode_texture(&b, budget));
                match loaded {
                    Ok(tex) => textures[t.index()] = Some(Arc::new(tex)),
                    Err(e) => mesh.warnings.push(format!("image {}: {e}; using the material's colour", img.index())),
                }
            }
            texture = textures[t.index()].clone();
        }
        let e = Vec3::from(m.emissive_factor()) * m.emissive_strength().unwrap_or(1.0);
        let transmission = m.transmission().map(|t| t.transmission_factor()).unwrap_or(0.0);
        let roughness = pbr.roughness_factor().clamp(0.0, 1.0);
        let material = if e.is_finite() && e.max_element() > 0.0 {
            color = e / e.max_element();
            texture = None;
            Material { surface: Surface::Diffuse, emission: e.max_element() }
        } else if transmission > 0.0 {
            let ior = m.ior().filter(|n| n.is_finite() && *n >= 1.0).unwrap_or(1.5);
            Material { surface: Surface::Glass { ior, roughness, transparency: transmission.min(1.0) }, emission: 0.0 }
        } else if pbr.metallic_factor() >= 0.5 {
            Material { surface: Surface::Metal { roughness, metalness: pbr.metallic_factor().min(1.0) }, emission: 0.0 }
        } else {
            Material::DIFFUSE
        };
        if !color.is_finite() {
            color = Vec3::splat(0.8);
        }
        let name = m.name().unwrap_or("unnamed").to_string();
        mesh.materials.push(MeshMaterial { name, color, texture, flip_v: false, material });
    }

    let scene = doc.default_scene().or_else(|| doc.scenes().next()).ok_or_else(|| err("has no scene".into()))?;
    let mut stack: Vec<(gltf::Node, Mat4, usize)> = scene.nodes().map(|n| (n, Mat4::IDENTITY, 0)).collect();
    let mut instances = 0u64;
    while let Some((node, parent, depth)) = stack.pop() {
        instances += 1;
        if depth > MAX_NODE_DEPTH || instances > MAX_INSTANCES {
            return Err(err(format!(
                "its node hierarchy is deeper than {MAX_NODE_DEPTH} or has more than {MAX_INSTANCES} nodes (a cycle?)"
            )));
        }
        let m = parent * Mat4::from_cols_array_2d(&node.transform().matrix());
        if !m.is_finite() {
            return Err(err(format!("node {} has a transform that is not finite", node.index())));
        }
        if let Some(gm) = node.mesh() {
            for prim in gm.primitives() {
                if prim.mode() != gltf::mesh::Mode::Triangles {
                    mesh.warnings.push(format!(
                        "mesh {}: a primitive of mode {:?} is skipped (triangles only)",
                        gm.index(),
                        prim.mode()
                    ));
                    continue;
                }
                let Some(pos) = prim.get(&gltf::Semantic::Positions) else { continue };
                let positions =
                    read_accessor(&pos, &view_bytes, &[DataType::F32], Dimensions::Vec3, budget).map_err(&err)?;
                let positions: Vec<Vec3> =
                    positions.chunks_exact(3).map(|c| Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32)).collect();
                let uvs = match prim.get(&gltf::Semantic::TexCoords(0)) {
                    Some(a) => {
                        let uv = read_accessor(
                            &a,
                            &view_bytes,
                            &[DataType::F32, DataType::U8, DataType::U16],
                            Dimensions::Vec2,
                            budget,
                        )
                        .map_err(&err)?;
                        let uv: Vec<Vec2> = uv.chunks_exact(2).map(|c| Vec2::new(c[0] as f32, c[1] as f32)).collect();
                        (uv.len() == positions.len()).then_some(uv)
                    }
                    None => None,
                };
                let indices: Vec<u32> = match prim.indices() {
                    Some(a) => read_accessor(
                        &a,
                        &view_bytes,
                        &[DataType::U8, DataType::U16, DataType::U32],
                        Dimensions::Scalar,
                        budget,
                    )
                    .map_err(&err)?
                    .into_iter()
                    .map(|i| i as u32)
                    .collect(),
                    None => (0..positions.len() as u32).collect(),
                };
                if let Some(&i) = indices.iter().find(|&&i| i as usize >= positions.len()) {
                    return Err(err(format!(
                        "mesh {}: index {i} names a vertex past the {} there are",
                        gm.index(),
                        positions.len()
                    )));
                }
                let tris: Vec<[u32; 3]> = indices.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
                let total = mesh.triangles.len() as u64 + tris.len() as u64;
                budget
                    .check(total * 40 + (mesh.positions.len() + positions.len()) as u64 * 20, || {
                        format!("{}: {total} triangles after instancing", path.display())
                    })
                    .map_err(&err)?;
                let material = prim.material().index().map_or(0, |i| i as u32 + 1);
                mesh.append_transformed(&positions, uvs.as_deref(), &tris, material, m);
            }
        }
        stack.extend(node.children().map(|c| (c, m, depth + 1)));
    }
    Ok(mesh)
}

/// A buffer's bytes from its URI: a base64 `data:` URI, or a file beside the glTF.
fn read_uri(path: &Path, uri: &str, budget: &Budget) -> Result<Vec<u8>, SceneError> {
    if let Some(rest) = uri.strip_prefix("data:") {
        let (_, data) = rest.split_once(";base64,").ok_or_else(|| bad(path, "has a data URI that is not base64"))?;
        return base64(data).ok_or_else(|| bad(path, "has a data URI whose base64 is not valid"));
    }
    if uri.contains("://") {
        return Err(bad(path, &format!("names '{uri}', which is not a local file")));
    }
    let name = percent_decode(uri);
    read_beside(path, &name, budget).map(|(_, b)| b).map_err(|e| bad(path, &format!("names {e}")))
}

fn percent_decode(s: &str) -> String {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%'
            && i + 2 < b.len()
            && let Ok(v) = u8::from_str_radix(std::str::from_utf8(&b[i + 1..i + 3]).unwrap_or("zz"), 16)
        {
            out.push(v);
            i += 3;
            continue;
        }
        out.push(b[i]);
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

/// Decodes standard base64 (padding optional); `None` on any other character.
fn base64(s: &str) -> Option<Vec<u8>> {
    let mut out = Vec::with_capacity(s.len() / 4 * 3);
    let mut acc = 0u32;
    let mut bits = 0;
    for c in s.bytes() {
        let v = match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' => 62,
            b'/' => 63,
            b'=' => break,
            _ => return None,
        };
        acc = (acc << 6) | u32::from(v);
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
        }
    }
    Some(out)
}

/// An accessor's values as `f64`, one per component, checked: its type among `types`, its
/// dimensions `dims`, every element within its buffer view; normalized integers mapped to
/// `0..=1`.
fn read_accessor<'a>(
    a: &gltf::Accessor,
    view_bytes: &dyn Fn(&gltf::buffer::View) -> Result<&'a [u8], SceneError>,
    types: &[DataType],
    dims: Dimensions,
    budget: &Budget,
) -> Result<Vec<f64>, String> {
    let what = format!("accessor {}", a.index());
    if a.sparse().is_some() {
        return Err(format!("{what} is sparse, which is not supported"));
    }
    if !types.contains(&a.data_type()) || a.dimensions() != dims {
        return Err(format!("{what} is {:?} {:?}, not what its attribute needs", a.data_type(), a.dimensions()));
    }
    let n = a.dimensions().multiplicity();
    let size = a.data_type().size();
    let elem = n * size;
    let count = a.count();
    let Some(view) = a.view() else { return Err(format!("{what} has no buffer view")) };
    let bytes = view_bytes(&view).map_err(|e| e.to_string())?;
    let stride = view.stride().unwrap_or(elem);
    if stride < elem {
        return Err(format!("{what}'s stride {stride} is under its element size {elem}"));
    }
    let end = count
        .checked_sub(1)
        .and_then(|c| c.checked_mul(stride))
        .and_then(|x| x.checked_add(a.offset()))
        .and_then(|x| x.checked_add(elem));
    match end {
        Some(end) if end <= bytes.len() => {}
        _ if count == 0 => return Ok(Vec::new()),
        _ => return Err(format!("{what} reaches past its buffer view")),
    }
    budget.check((count * n * 8) as u64, || format!("{what}'s {count} values"))?;
    let mut out = Vec::with_capacity(count * n);
    let normalized = a.normalized() || (a.data_type() != DataType::F32 && dims == Dimensions::Vec2);
    for i in 0..count {
        let at = a.offset() + i * stride;
        for k in 0..n {
            let b = &bytes[at + k * size..at + (k + 1) * size];
            let v = match a.data_type() {
                DataType::F32 => f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
                DataType::U8 => f64::from(b[0]) / if normalized { 255.0 } else { 1.0 },
                DataType::U16 => f64::from(u16::from_le_bytes([b[0], b[1]])) / if normalized { 65535.0 } else { 1.0 },
                DataType::U32 => f64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]])),
                DataType::I8 => f64::from(b[0] as i8),
                DataType::I16 => f64::from(i16::from_le_bytes([b[0], b[1]])),
            };
            out.push(v);
        }
    }
    Ok(out)
}
