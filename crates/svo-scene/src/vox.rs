//! MagicaVoxel `.vox` scenes.
//!
//! The file's chunk structure is walked here, with bounds checked against the file's length, so
//! that a truncated or malformed file gets an error naming the chunk and byte offset. Voxel data
//! (`SIZE` with `XYZI`, or Teardown's zlib-compressed dense `TDCZ`), the palette (`RGBA`; entries
//! a short palette lacks fall back to MagicaVoxel's default) and the old `MATT` materials are read
//! here. `IMAP` only orders MagicaVoxel's palette view: voxel indices address `RGBA` entries
//! directly, which is how `teardown.vox`, whose `IMAP` is not the identity, shows its colours.
//! `MATL` materials, the scene graph (`nTRN`, `nGRP`, `nSHP`) and layers come from `dot_vox`,
//! which drops what it does not know.
//!
//! Frame: voxel `(i, j, k)` fills `[i, i+1] x [j, j+1] x [k, k+1]`, z up. A single-model file
//! keeps the model's own indices. With a scene graph, a model of size `s` placed by rotation `R`
//! (a signed permutation) and translation `t` puts its voxel `v` at `floor(R (v - floor(s/2) +
//! 1/2) + t)`, MagicaVoxel's rule (the model's pivot is `floor(s/2)`; for odd sizes and rotated
//! models the half-voxel offset decides the rounding). The scene is then shifted so that the
//! bounding box of the models' declared sizes, placed the same way, starts at 0.
//!
//! Hostile files: everything read from the file is checked before it sizes an allocation or
//! enters arithmetic (placement is done in `i64`); chunk nesting below MAIN's children is never
//! handed to `dot_vox`, whose parser recurses once per level (only the childless chunks it is
//! needed for reach it); the scene graph's expansion is counted, instances and voxels, before it
//! is expanded; and the whole build is held to a [`Budget`]. Chunk ids in messages are escaped.
//!
//! Materials (MATL `_type`, or MATT for old files), per palette index:
//! `_diffuse` → diffuse; `_metal` → metal (`_rough` as fuzz, `_metal` as metalness);
//! `_glass` → glass (`_ri`, or `_ior` + 1 when `_ior` < 1 as MagicaVoxel stores n − 1; `_trans`,
//! `_rough`); `_emit` → diffuse with emission `4 · _emit · 2^_flux` times the voxel's colour;
//! `_blend` → glass if `_trans` ≥ 0.5, else metal if `_metal` > 0, else diffuse; `_media` →
//! glass (its scattering medium is not modelled). Files without materials are diffuse.

use crate::budget::{BUILD_BYTES_PER_VOXEL, Budget, MAX_INSTANCES};
use crate::{Material, MaterialTable, Surface};
use crate::{Scene, SceneError};
use glam::{I64Vec3, UVec3};
use std::collections::HashMap;
use std::io::Read;
use std::path::Path;
use svo::{MAX_DEPTH, PackedOctree, Voxel};

/// Largest side a model may declare (MagicaVoxel's own limit is 256; other tools go further).
const MAX_MODEL_SIDE: u32 = 2048;
/// Largest dense `TDCZ` model, in voxels.
const MAX_DENSE_VOXELS: u64 = 512 * 512 * 512;
/// Deepest scene graph followed.
const MAX_GRAPH_DEPTH: usize = 64;
/// Most node visits the scene graph's expansion may take (paths through groups that place
/// nothing cost time too).
const MAX_GRAPH_VISITS: u64 = 4 * MAX_INSTANCES;

/// Loads a `.vox` file within the machine's default [`Budget`].
pub fn load_vox(path: &Path) -> Result<Scene, SceneError> {
    load_vox_with(path, &Budget::machine_default())
}

/// Loads a `.vox` file within `budget`. Only a regular file is opened: a directory, FIFO, socket
/// or device is refused before it is read (a FIFO would block forever).
pub fn load_vox_with(path: &Path, budget: &Budget) -> Result<Scene, SceneError> {
    let file = path.display().to_string();
    let bytes = crate::read_regular_file(path, budget, "a .vox file")?;
    parse_vox_with(&bytes, &file, budget)
}

/// Parses the bytes of a `.vox` file within the machine's default [`Budget`]; `file` names it in
/// errors.
pub fn parse_vox(bytes: &[u8], file: &str) -> Result<Scene, SceneError> {
    parse_vox_with(bytes, file, &Budget::machine_default())
}

/// Parses the bytes of a `.vox` file within `budget`; `file` names it in errors.
pub fn parse_vox_with(bytes: &[u8], file: &str, budget: &Budget) -> Result<Scene, SceneError> {
    let err = |problem: String| SceneError::Vox { file: file.to_string(), problem };
    let chunks = walk_chunks(bytes).map_err(err)?;
    let raw = read_raw(&chunks, budget).map_err(err)?;
    let data = dot_vox::load_bytes(&for_dot_vox(bytes, &chunks)).map_err(|e| err(format!("dot_vox: {e}")))?;
    let instances = if data.scenes.is_empty() {
        // No scene graph: the first model (animation frames and extra models are not placed).
        if raw.models.is_empty() {
            Vec::new()
        } else {
            vec![Instance { model: 0, rot: IDENTITY, t: I64Vec3::ZERO, graph: false }]
        }
    } else {
        check_expansion(count_graph(&data, &raw).map_err(err)?, budget).map_err(err)?;
        let mut out = Vec::new();
        walk_graph(&data, &raw, 0, IDENTITY, I64Vec3::ZERO, 0, &mut out).map_err(err)?;
        out
    };
    if !instances.is_empty() && data.scenes.is_empty() {
        let e = Expansion { visits: 1, instances: 1, voxels: raw.models[0].voxel_count };
        check_expansion(e, budget).map_err(err)?;
    }
    let materials = palette_materials(&data, &raw);
    build_scene(file, &raw, &instances, &materials, budget).map_err(err)
}

/// Refuses a scene whose instances or listed voxels pass the limits, before they are expanded.
fn check_expansion(e: Expansion, budget: &Budget) -> Result<(), String> {
    let Expansion { visits, instances, voxels } = e;
    if instances > MAX_INSTANCES {
        return Err(format!(
            "the scene graph expands to {instances} model instances, more than the {MAX_INSTANCES} taken"
        ));
    }
    if visits > MAX_GRAPH_VISITS {
        return Err(format!("the scene graph expands to {visits} node visits, more than the {MAX_GRAPH_VISITS} taken"));
    }
    budget.check(voxels.saturating_mul(BUILD_BYTES_PER_VOXEL), || {
        format!("building the scene's {voxels} voxels ({instances} model instances)")
    })
}

/// The chunks `dot_vox` is asked to parse (materials, scene graph, layers), as a file of their
/// own: only MAIN's childless children, so its recursive chunk parser never sees nesting, nor
/// voxel data it would copy for nothing. `dot_vox` turns a chunk with children into an unknown
/// chunk, so leaving those out changes nothing it returns.
fn for_dot_vox(bytes: &[u8], chunks: &[Chunk]) -> Vec<u8> {
    let wanted = |c: &&Chunk| c.children == 0 && matches!(&c.id, b"MATL" | b"nTRN" | b"nGRP" | b"nSHP" | b"LAYR");
    let body: usize = chunks.iter().filter(wanted).map(|c| 12 + c.content.len()).sum();
    let mut out = Vec::with_capacity(20 + body);
    out.extend_from_slice(&bytes[..8]);
    out.extend_from_slice(b"MAIN");
    out.extend_from_slice(&0u32.to_le_bytes());
    out.extend_from_slice(&(body as u32).to_le_bytes());
    for c in chunks.iter().filter(wanted) {
        out.extend_from_slice(&c.id);
        out.extend_from_slice(&(c.content.len() as u32).to_le_bytes());
        out.extend_from_slice(&0u32.to_le_bytes());
        out.extend_from_slice(c.content);
    }
    out
}

/// A chunk id as it may be printed: bytes outside printable ASCII escaped.
fn shown(id: &[u8; 4]) -> String {
    id.escape_ascii().to_string()
}

/// One chunk: its id, content, and where it starts in the file.
struct Chunk<'a> {
    id: [u8; 4],
    content: &'a [u8],
    /// Bytes of child chunks (skipped).
    children: usize,
    offset: usize,
}

fn u32_at(b: &[u8], at: usize) -> Option<u32> {
    b.get(at..at + 4).map(|s| u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
}

/// The children of the MAIN chunk, bounds-checked.
fn walk_chunks(bytes: &[u8]) -> Result<Vec<Chunk<'_>>, String> {
    if bytes.len() < 8 || &bytes[..4] != b"VOX " {
        return Err("not a MagicaVoxel .vox file (it does not start with 'VOX ')".into());
    }
    if bytes.len() < 20 || &bytes[8..12] != b"MAIN" {
        return Err(format!("truncated or malformed: no MAIN chunk at byte 8 (the file has {} bytes)", bytes.len()));
    }
    let main_content = u32_at(bytes, 12).unwrap() as usize;
    let main_children = u32_at(bytes, 16).unwrap() as usize;
    let start = 20usize.saturating_add(main_content);
    let end = start.saturating_add(main_children);
    if end > bytes.len() {
        return Err(format!("truncated: the MAIN chunk declares {end} bytes, the file has {}", bytes.len()));
    }
    let mut out = Vec::new();
    let mut at = start;
    while at < end {
        if at + 12 > end {
            return Err(format!("truncated chunk header at byte {at}"));
        }
        let id = [bytes[at], bytes[at + 1], bytes[at + 2], bytes[at + 3]];
        let n = u32_at(bytes, at + 4).unwrap() as usize;
        let m = u32_at(bytes, at + 8).unwrap() as usize;
        let next = (at + 12).saturating_add(n).saturating_add(m);
        if next > end {
            return Err(format!(
                "truncated: chunk '{}' at byte {at} declares {} bytes, only {} remain",
                shown(&id),
                n.saturating_add(m),
                end - at - 12
            ));
        }
        out.push(Chunk { id, content: &bytes[at + 12..at + 12 + n], children: m, offset: at });
        at = next;
    }
    Ok(out)
}

/// A model: its declared size and voxels (x, y, z, palette index 1..=255).
struct Model {
    size: UVec3,
    voxels: Vec<[u8; 4]>,
    /// For TDCZ models, whose coordinates can exceed 255.
    dense: Option<Vec<u8>>,
    /// Voxels the model holds (non-zero indices).
    voxel_count: u64,
}

/// What the chunk walk reads itself.
struct Raw {
    models: Vec<Model>,
    /// RGBA entries: `palette[i]` is the colour of index `i + 1`.
    palette: Vec<[u8; 3]>,
    /// Old MATT materials by palette index.
    matt: HashMap<u32, Material>,
}

fn read_raw(chunks: &[Chunk], budget: &Budget) -> Result<Raw, String> {
    let mut raw = Raw { models: Vec::new(), palette: Vec::new(), matt: HashMap::new() };
    let mut size: Option<UVec3> = None;
    // Bytes of dense TDCZ arrays inflated so far: the budget covers them all together.
    let mut dense_bytes = 0u64;
    for c in chunks {
        let at = c.offset;
        match &c.id {
            b"SIZE" => {
                let (Some(x), Some(y), Some(z)) = (u32_at(c.content, 0), u32_at(c.content, 4), u32_at(c.content, 8))
                else {
                    return Err(format!("SIZE chunk at byte {at} is shorter than 12 bytes"));
                };
                if [x, y, z].iter().any(|&d| d == 0 || d > MAX_MODEL_SIDE) {
                    return Err(format!(
                        "SIZE chunk at byte {at} declares an absurd model size {x} x {y} x {z} (each side must be 1 to {MAX_MODEL_SIDE})"
                    ));
                }
                size = Some(UVec3::new(x, y, z));
            }
            b"XYZI" => {
                let s = size.take().ok_or_else(|| format!("XYZI chunk at byte {at} has no SIZE chunk before it"))?;
                let n = u32_at(c.content, 0).ok_or_else(|| format!("XYZI chunk at byte {at} is empty"))? as usize;
                if c.content.len() < 4 + n.saturating_mul(4) {
                    return Err(format!(
                        "XYZI chunk at byte {at} claims {n} voxels but holds {} bytes",
                        c.content.len()
                    ));
                }
                let voxels: Vec<[u8; 4]> =
                    c.content[4..4 + n * 4].chunks_exact(4).map(|v| [v[0], v[1], v[2], v[3]]).collect();
                if let Some(v) =
                    voxels.iter().find(|v| UVec3::new(v[0].into(), v[1].into(), v[2].into()).cmpge(s).any())
                {
                    return Err(format!(
                        "XYZI chunk at byte {at}: voxel ({}, {}, {}) lies outside its model's size {} x {} x {}",
                        v[0], v[1], v[2], s.x, s.y, s.z
                    ));
                }
                let voxel_count = voxels.iter().filter(|v| v[3] != 0).count() as u64;
                raw.models.push(Model { size: s, voxels, dense: None, voxel_count });
            }
            b"TDCZ" => {
                size = None;
                let model = read_tdcz(c, budget, dense_bytes)?;
                dense_bytes += model.dense.as_ref().map_or(0, |d| d.len() as u64);
                raw.models.push(model);
            }
            b"RGBA" => {
                raw.palette = c.content.chunks_exact(4).map(|p| [p[0], p[1], p[2]]).collect();
            }
            b"MATT" => {
                if let Some((id, m)) = read_matt(c.content) {
                    raw.matt.insert(id, m);
                }
            }
            _ => {}
        }
    }
    Ok(raw)
}

/// Teardown's dense chunk: three u32 sizes, then a zlib stream of `x * y * z` palette indices,
/// x fastest, then y, then z.
/// `held` bytes of earlier dense models are already in memory.
fn read_tdcz(c: &Chunk, budget: &Budget, held: u64) -> Result<Model, String> {
    let at = c.offset;
    let (Some(x), Some(y), Some(z)) = (u32_at(c.content, 0), u32_at(c.content, 4), u32_at(c.content, 8)) else {
        return Err(format!("TDCZ chunk at byte {at} is shorter than its 12-byte header"));
    };
    let total = u64::from(x) * u64::from(y) * u64::from(z);
    if total == 0 || total > MAX_DENSE_VOXELS || x.max(y).max(z) > MAX_MODEL_SIDE {
        return Err(format!("TDCZ chunk at byte {at} declares an absurd size {x} x {y} x {z}"));
    }
    budget.check(held + total, || {
        format!("TDCZ chunk at byte {at} ({x} x {y} x {z} dense voxels, after {held} bytes of earlier ones)")
    })?;
    let mut dense = Vec::new();
    dense
        .try_reserve_exact(total as usize)
        .map_err(|_| format!("TDCZ chunk at byte {at}: no memory for its {total} dense voxels"))?;
    dense.resize(total as usize, 0u8);
    let mut decoder = flate2::read::ZlibDecoder::new(&c.content[12..]);
    let mut filled = 0;
    // Teardown's streams may lack their final checksum: read until the array is full.
    while filled < dense.len() {
        match decoder.read(&mut dense[filled..]) {
            Ok(0) => break,
            Ok(k) => filled += k,
            Err(e) if filled < dense.len() => return Err(format!("TDCZ chunk at byte {at}: bad zlib data ({e})")),
            Err(_) => break,
        }
    }
    if filled < dense.len() {
        return Err(format!("TDCZ chunk at byte {at}: holds {filled} voxels of the {total} it declares"));
    }
    let voxel_count = dense.iter().filter(|&&i| i != 0).count() as u64;
    Ok(Model { size: UVec3::new(x, y, z), voxels: Vec::new(), dense: Some(dense), voxel_count })
}

/// An old MATT chunk: id, type (0 diffuse, 1 metal, 2 glass, 3 emissive), weight, then property
/// bits and values, which are not needed here.
fn read_matt(b: &[u8]) -> Option<(u32, Material)> {
    let id = u32_at(b, 0)?;
    let kind = u32_at(b, 4)?;
    let weight = f32::from_bits(u32_at(b, 8)?);
    let weight = if weight.is_finite() { weight.clamp(0.0, 1.0) } else { 1.0 };
    let m = match kind {
        1 => Material { surface: Surface::Metal { roughness: 0.1, metalness: weight }, emission: 0.0 },
        2 => Material {
            surface: Surface::Glass { ior: 1.5, roughness: 0.0, transparency: weight.max(0.05) },
            emission: 0.0,
        },
        3 => Material { surface: Surface::Diffuse, emission: 4.0 * weight },
        _ => return None,
    };
    Some((id, m))
}

/// A model placed in the world.
struct Instance {
    model: usize,
    rot: [[i32; 3]; 3],
    /// Translation: the sum of up to [`MAX_GRAPH_DEPTH`] `i32` translations, so `i64` holds it.
    t: I64Vec3,
    /// Placed by a scene graph (else: the model's own indices).
    graph: bool,
}

const IDENTITY: [[i32; 3]; 3] = [[1, 0, 0], [0, 1, 0], [0, 0, 1]];

fn mat_mul(a: &[[i32; 3]; 3], b: &[[i32; 3]; 3]) -> [[i32; 3]; 3] {
    let mut m = [[0; 3]; 3];
    for (i, row) in m.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    m
}

/// `a v` for a signed permutation `a`, in `i64` (no product of file values can overflow).
fn mat_vec(a: &[[i32; 3]; 3], v: I64Vec3) -> I64Vec3 {
    let row = |r: &[i32; 3]| i64::from(r[0]) * v.x + i64::from(r[1]) * v.y + i64::from(r[2]) * v.z;
    I64Vec3::new(row(&a[0]), row(&a[1]), row(&a[2]))
}

/// MagicaVoxel's rotation byte: row indices of the non-zero entries and their signs.
fn decode_rotation(byte: u8) -> Option<[[i32; 3]; 3]> {
    let (r0, r1) = ((byte & 3) as usize, ((byte >> 2) & 3) as usize);
    if r0 > 2 || r1 > 2 || r0 == r1 {
        return None;
    }
    let r2 = 3 - r0 - r1;
    let mut m = [[0; 3]; 3];
    for (row, (col, bit)) in [(r0, 4), (r1, 5), (r2, 6)].into_iter().enumerate() {
        m[row][col] = if byte >> bit & 1 == 1 { -1 } else { 1 };
    }
    Some(m)
}

fn hidden(attrs: &dot_vox::Dict) -> bool {
    attrs.get("_hidden").is_some_and(|v| v == "1")
}

/// Whether a transform node is skipped: it or its layer is hidden.
fn transform_hidden(data: &dot_vox::DotVoxData, attributes: &dot_vox::Dict, layer_id: u32) -> bool {
    hidden(attributes) || data.layers.get(layer_id as usize).is_some_and(|l| l.hidden())
}

/// The model a shape node shows: the one of frame 0, else its first.
fn shape_model(models: &[dot_vox::ShapeModel]) -> Option<&dot_vox::ShapeModel> {
    models.iter().find(|m| m.frame_index().unwrap_or(0) == 0).or(models.first())
}

/// What the scene graph expands to, before it is expanded.
#[derive(Clone, Copy, Debug, Default)]
struct Expansion {
    /// Nodes the walk visits (one per path from the root).
    visits: u64,
    /// Model instances placed.
    instances: u64,
    /// Voxels those instances list.
    voxels: u64,
}

impl Expansion {
    fn add(self, o: Expansion) -> Expansion {
        Expansion {
            visits: self.visits.saturating_add(o.visits),
            instances: self.instances.saturating_add(o.instances),
            voxels: self.voxels.saturating_add(o.voxels),
        }
    }
}

/// Counts the scene graph's expansion with each node counted once (memoised), so 16 edges to the
/// same node on each of 8 levels costs 8 steps, not 16^8. The counts follow [`walk_graph`]'s rules
/// (hidden nodes and layers add nothing below them) and saturate; nodes on the current path
/// detect cycles.
fn count_graph(data: &dot_vox::DotVoxData, raw: &Raw) -> Result<Expansion, String> {
    #[derive(Clone, Copy)]
    enum Memo {
        Unseen,
        OnPath,
        Done(Expansion),
    }
    fn count(
        data: &dot_vox::DotVoxData,
        raw: &Raw,
        node: u32,
        depth: usize,
        memo: &mut [Memo],
    ) -> Result<Expansion, String> {
        if depth > MAX_GRAPH_DEPTH {
            return Err(format!("the scene graph is deeper than {MAX_GRAPH_DEPTH} nodes (a cycle?)"));
        }
        let slot = node as usize;
        let n = data
            .scenes
            .get(slot)
            .ok_or_else(|| format!("the scene graph names node {node}, which the file does not have"))?;
        match memo[slot] {
            Memo::Done(e) => return Ok(e),
            Memo::OnPath => return Err(format!("the scene graph has a cycle through node {node}")),
            Memo::Unseen => memo[slot] = Memo::OnPath,
        }
        let mut e = Expansion { visits: 1, ..Default::default() };
        match n {
            dot_vox::SceneNode::Transform { attributes, child, layer_id, .. } => {
                if !transform_hidden(data, attributes, *layer_id) {
                    e = e.add(count(data, raw, *child, depth + 1, memo)?);
                }
            }
            dot_vox::SceneNode::Group { attributes, children } => {
                if !hidden(attributes) {
                    for c in children {
                        e = e.add(count(data, raw, *c, depth + 1, memo)?);
                    }
                }
            }
            dot_vox::SceneNode::Shape { attributes, models } => {
                if let Some(m) = shape_model(models).filter(|_| !hidden(attributes)) {
                    e.instances = 1;
                    e.voxels = raw.models.get(m.model_id as usize).map_or(0, |model| model.voxel_count);
                }
            }
        }
        memo[slot] = Memo::Done(e);
        Ok(e)
    }
    count(data, raw, 0, 0, &mut vec![Memo::Unseen; data.scenes.len()])
}

fn walk_graph(
    data: &dot_vox::DotVoxData,
    raw: &Raw,
    node: u32,
    rot: [[i32; 3]; 3],
    t: I64Vec3,
    depth: usize,
    out: &mut Vec<Instance>,
) -> Result<(), String> {
    if depth > MAX_GRAPH_DEPTH {
        return Err(format!("the scene graph is deeper than {MAX_GRAPH_DEPTH} nodes (a cycle?)"));
    }
    let n = data
        .scenes
        .get(node as usize)
        .ok_or_else(|| format!("the scene graph names node {node}, which the file does not have"))?;
    match n {
        dot_vox::SceneNode::Transform { attributes, frames, child, layer_id } => {
            if transform_hidden(data, attributes, *layer_id) {
                return Ok(());
            }
            let frame = frames.iter().find(|f| f.frame_index().unwrap_or(0) == 0).or(frames.first());
            let local_r = match frame.and_then(|f| f.attributes.get("_r")) {
                None => IDENTITY,
                Some(s) => s
                    .trim()
                    .parse::<u8>()
                    .ok()
                    .and_then(decode_rotation)
                    .ok_or_else(|| format!("transform node {node} has an invalid rotation '{s}'"))?,
            };
            let local_t = frame
                .and_then(|f| f.position())
                .map_or(I64Vec3::ZERO, |p| I64Vec3::new(p.x.into(), p.y.into(), p.z.into()));
            walk_graph(data, raw, *child, mat_mul(&rot, &local_r), mat_vec(&rot, local_t) + t, depth + 1, out)
        }
        dot_vox::SceneNode::Group { attributes, children } => {
            if hidden(attributes) {
                return Ok(());
            }
            for c in children {
                walk_graph(data, raw, *c, rot, t, depth + 1, out)?;
            }
            Ok(())
        }
        dot_vox::SceneNode::Shape { attributes, models } => {
            if hidden(attributes) {
                return Ok(());
            }
            if let Some(m) = shape_model(models) {
                let id = m.model_id as usize;
                if id >= raw.models.len() {
                    return Err(format!(
                        "shape node {node} names model {id}, but the file has {} models",
                        raw.models.len()
                    ));
                }
                out.push(Instance { model: id, rot, t, graph: true });
            }
            Ok(())
        }
    }
}

/// Where an instance puts a model voxel.
fn place(inst: &Instance, size: UVec3, v: UVec3) -> I64Vec3 {
    if !inst.graph {
        return v.as_i64vec3();
    }
    let c = v.as_i64vec3() - (size / 2).as_i64vec3();
    let w = mat_vec(&inst.rot, c * 2 + 1);
    I64Vec3::new((w.x - 1).div_euclid(2), (w.y - 1).div_euclid(2), (w.z - 1).div_euclid(2)) + inst.t
}

fn parse_f32(d: &dot_vox::Dict, key: &str) -> Option<f32> {
    d.get(key).and_then(|v| v.trim().parse::<f32>().ok()).filter(|v| v.is_finite())
}

/// The material of each palette index (1..=255), MATL first, then MATT.
fn palette_materials(data: &dot_vox::DotVoxData, raw: &Raw) -> HashMap<u32, Material> {
    let mut out = raw.matt.clone();
    for m in &data.materials {
        let p = &m.properties;
        let f = |k: &str, default: f32| parse_f32(p, k).unwrap_or(default);
        let ior = parse_f32(p, "_ri").or_else(|| parse_f32(p, "_ior").map(|v| if v < 1.0 { v + 1.0 } else { v }));
        let glass = |trans: f32| Surface::Glass {
            ior: ior.unwrap_or(1.5).clamp(1.0, 3.0),
            roughness: f("_rough", 0.0).clamp(0.0, 1.0),
            transparency: trans.clamp(0.0, 1.0),
        };
        let metal = Surface::Metal {
            roughness: f("_rough", 0.1).clamp(0.0, 1.0),
            metalness: f("_metal", f("_weight", 1.0)).clamp(0.0, 1.0),
        };
        let material = match p.get("_type").map(String::as_str) {
            Some("_metal") => Material { surface: metal, emission: 0.0 },
            Some("_glass") => Material { surface: glass(f("_trans", 1.0)), emission: 0.0 },
            Some("_media") => Material { surface: glass(f("_trans", 1.0)), emission: 0.0 },
            Some("_blend") if f("_trans", 0.0) >= 0.5 => Material { surface: glass(f("_trans", 0.0)), emission: 0.0 },
            Some("_blend") if f("_metal", 0.0) > 0.0 => Material { surface: metal, emission: 0.0 },
            Some("_emit") => Material {
                surface: Surface::Diffuse,
                emission: 4.0 * f("_emit", 0.0).clamp(0.0, 1.0) * 2f32.powf(f("_flux", 0.0).clamp(0.0, 8.0)),
            },
            _ => continue,
        };
        out.insert(m.id, material);
    }
    out
}

fn build_scene(
    file: &str,
    raw: &Raw,
    instances: &[Instance],
    materials: &HashMap<u32, Material>,
    budget: &Budget,
) -> Result<Scene, String> {
    // The bounding box of the declared sizes, placed.
    let mut lo = I64Vec3::splat(i64::MAX);
    let mut hi = I64Vec3::splat(i64::MIN);
    for inst in instances {
        let s = raw.models[inst.model].size;
        for corner in [UVec3::ZERO, s - 1] {
            let p = place(inst, s, corner);
            lo = lo.min(p);
            hi = hi.max(p);
        }
    }
    if instances.is_empty() {
        lo = I64Vec3::ZERO;
        hi = I64Vec3::ZERO;
    }
    // Each coordinate is within 2^38 of zero (64 levels of i32 translations), so this is exact.
    let span = hi - lo + 1;
    let too_large = || {
        format!(
            "the scene spans {} x {} x {} voxels (from ({}, {}, {}) to ({}, {}, {})), more than the largest octree (2^{MAX_DEPTH} a side)",
            span.x, span.y, span.z, lo.x, lo.y, lo.z, hi.x, hi.y, hi.z
        )
    };
    if span.max_element() > 1i64 << MAX_DEPTH {
        return Err(too_large());
    }
    let extent = span.as_uvec3();
    let depth = crate::depth_for(extent).ok_or_else(too_large)?;
    let mut table = MaterialTable::default();
    let mut ids: HashMap<u8, u8> = HashMap::new();
    let mut voxel_of = |index: u8| -> Result<Voxel, String> {
        let color = raw.palette.get(index as usize - 1).copied().unwrap_or_else(|| {
            let c = dot_vox::DEFAULT_PALETTE[index as usize - 1];
            [c.r, c.g, c.b]
        });
        let id = match ids.get(&index) {
            Some(&id) => id,
            None => {
                let m = materials.get(&u32::from(index)).copied().unwrap_or(Material::DIFFUSE);
                let id =
                    table.intern(m).ok_or("the file uses more distinct materials than the 253 the format holds")?;
                ids.insert(index, id);
                id
            }
        };
        Ok(Voxel { color, material: id })
    };
    let listed: u64 = instances.iter().map(|i| raw.models[i.model].voxel_count).sum();
    let mut voxels = Vec::new();
    voxels.try_reserve_exact(listed as usize).map_err(|_| format!("no memory to list the scene's {listed} voxels"))?;
    for inst in instances {
        let m = &raw.models[inst.model];
        let mut put = |v: UVec3, index: u8| -> Result<(), String> {
            if index == 0 {
                return Ok(());
            }
            let p = (place(inst, m.size, v) - lo).as_uvec3();
            voxels.push((p.to_array(), voxel_of(index)?));
            Ok(())
        };
        match &m.dense {
            Some(dense) => {
                let (sx, sy) = (m.size.x as usize, m.size.y as usize);
                for (i, &index) in dense.iter().enumerate() {
                    let v = UVec3::new((i % sx) as u32, ((i / sx) % sy) as u32, (i / (sx * sy)) as u32);
                    put(v, index)?;
                }
            }
            None => {
                for v in &m.voxels {
                    put(UVec3::new(v[0].into(), v[1].into(), v[2].into()), v[3])?;
                }
            }
        }
    }
    let octree = PackedOctree::from_voxels(depth, voxels, budget.pack_options()).map_err(|e| e.to_string())?;
    let name = Path::new(file).file_name().map_or(file.to_string(), |n| n.to_string_lossy().into_owned());
    Ok(Scene { name, octree, extent, materials: table })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotation_bytes() {
        // The example of MagicaVoxel's extension document.
        let r = decode_rotation((1 << 0) | (2 << 2) | (1 << 5) | (1 << 6)).unwrap();
        assert_eq!(r, [[0, 1, 0], [0, 0, -1], [-1, 0, 0]]);
        assert_eq!(decode_rotation(4), Some(IDENTITY));
        assert_eq!(decode_rotation(0), None);
        assert_eq!(decode_rotation(3), None);
    }

    #[test]
    fn old_matt_materials() {
        let matt = |id: u32, kind: u32, w: f32| {
            [id.to_le_bytes(), kind.to_le_bytes(), w.to_bits().to_le_bytes(), 0u32.to_le_bytes()].concat()
        };
        assert_eq!(read_matt(&matt(3, 0, 1.0)), None, "diffuse is the default");
        let (id, m) = read_matt(&matt(5, 1, 0.7)).unwrap();
        assert_eq!((id, m.surface), (5, Surface::Metal { roughness: 0.1, metalness: 0.7 }));
        assert!(matches!(read_matt(&matt(6, 2, 0.5)).unwrap().1.surface, Surface::Glass { .. }));
        assert_eq!(read_matt(&matt(7, 3, 0.5)).unwrap().1.emission, 2.0);
        assert_eq!(read_matt(&[1, 2]), None);
    }

    #[test]
    fn placement_rounds_about_the_pivot() {
        let flip_x = Instance { model: 0, rot: [[-1, 0, 0], [0, 1, 0], [0, 0, 1]], t: I64Vec3::ZERO, graph: true };
        // Odd size 3: pivot 1; centres 0, 1, 2 sit at -0.5, 0.5, 1.5 about it and mirror to
        // 0.5, -0.5, -1.5: voxels 0, -1, -2 (floor(M (v - pivot + 1/2))).
        let xs: Vec<i64> = (0..3).map(|x| place(&flip_x, UVec3::new(3, 1, 1), UVec3::new(x, 0, 0)).x).collect();
        assert_eq!(xs, [0, -1, -2]);
        // Even size 4: pivot 2; voxels 0..4 (at -2..2) mirror to 1, 0, -1, -2.
        let xs: Vec<i64> = (0..4).map(|x| place(&flip_x, UVec3::new(4, 1, 1), UVec3::new(x, 0, 0)).x).collect();
        assert_eq!(xs, [1, 0, -1, -2]);
        let id = Instance { model: 0, rot: IDENTITY, t: I64Vec3::new(10, 0, 0), graph: true };
        assert_eq!(place(&id, UVec3::new(4, 1, 1), UVec3::ZERO).x, 8);
    }
}
