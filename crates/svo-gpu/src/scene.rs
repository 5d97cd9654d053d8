//! A scene on the GPU: the packed octree uploaded unchanged (over up to
//! [`CELL_BINDINGS`] storage bindings where one is too small: `shaders/cells.wgsl`), and the
//! material tables the shaders read, uploaded once for many frames; and for the cone tracer,
//! once per sky, its light (`svo_light::Radiance::gpu_entries`, halves) over up to
//! [`RADIANCE_BINDINGS`] (`crate::radiance_wgsl`).

use crate::device::{GpuDevice, GpuError};
use glam::UVec3;
use svo::MAX_MATERIALS;
use svo_core::contract::CELL_BINDINGS;
use svo_scene::Scene;
use wgpu::util::DeviceExt;

/// A scene's buffers on the GPU.
pub struct GpuScene {
    /// The packed octree's cells and their layout, as bind group 1 of the passes that trace.
    pub(crate) cell_group: wgpu::BindGroup,
    /// How many bindings the cells took.
    bindings: usize,
    /// How many cells.
    cells: usize,
    /// Two `vec4` per material id, for every pass: (kind, p0, p1, p2), (emission, 0, 0, 0).
    pub(crate) materials: wgpu::Buffer,
    /// The octree's depth.
    pub(crate) depth: u32,
    /// The scene's declared extent.
    pub(crate) extent: UVec3,
    /// The cone tracer's entries (`svo_light::Radiance::gpu_entries`) as bind group 2 of the
    /// render pass, and the sky they were injected under; `no_radiance` stands in for the other
    /// modes.
    pub(crate) radiance: std::sync::Mutex<Option<UploadedRadiance>>,
    pub(crate) no_radiance: wgpu::BindGroup,
}

/// The most storage bindings the cone tracer's entries are split over (`crate::radiance_wgsl`;
/// a device with fewer storage bindings to spare gets fewer).
pub const RADIANCE_BINDINGS: u32 = 8;

/// The cone tracer's entries on the GPU.
#[derive(Clone)]
pub(crate) struct UploadedRadiance {
    /// The sky they were injected under.
    pub(crate) sky: svo_core::Sky,
    /// Bind group 2 of the render pass.
    pub(crate) group: wgpu::BindGroup,
    /// How many bindings they take (1 where they fit one).
    pub(crate) bindings: usize,
}

impl GpuScene {
    /// How many storage bindings the cells are split over (1 where they fit one).
    pub fn cell_bindings(&self) -> usize {
        self.bindings
    }

    /// The sky the cone tracer's entries were uploaded for, if any.
    pub fn radiance_sky(&self) -> Option<svo_core::Sky> {
        self.radiance.lock().unwrap_or_else(|e| e.into_inner()).as_ref().map(|r| r.sky)
    }

    /// How many storage bindings the cone tracer's entries are split over (1 where they fit
    /// one), if uploaded.
    pub fn radiance_bindings(&self) -> Option<usize> {
        self.radiance.lock().unwrap_or_else(|e| e.into_inner()).as_ref().map(|r| r.bindings)
    }

    /// Uploads the cone tracer's entries (`svo_light::Radiance::gpu_entries`: one per packed
    /// cell and the root's) injected under `sky`, split over as many of the device's storage
    /// bindings as they need, up to its radiance bindings ([`RADIANCE_BINDINGS`] on most);
    /// more is refused, naming both sizes.
    pub fn set_radiance(&self, gpu: &GpuDevice, sky: svo_core::Sky, words: &[u32]) -> Result<(), GpuError> {
        let mut held = self.radiance.lock().unwrap_or_else(|e| e.into_inner());
        // The light of the old sky goes first, so the two are never on the device together.
        *held = None;
        let (group, bindings) = radiance_group(gpu, words, self.cells + 1)?;
        *held = Some(UploadedRadiance { sky, group, bindings });
        Ok(())
    }

    /// Uploads a scene, refusing an octree larger than [`CELL_BINDINGS`] of the adapter's
    /// largest storage bindings.
    pub fn upload(gpu: &GpuDevice, scene: &Scene) -> Result<Self, GpuError> {
        let device = &gpu.device;
        let cells = scene.octree.cells();
        let (shift, bindings) = split(gpu, cells.len(), 4, CELL_BINDINGS)?;
        let chunk = 1usize << shift;
        let oom = device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let mut materials: Vec<[f32; 4]> = Vec::with_capacity(2 * MAX_MATERIALS as usize);
        for id in 0..MAX_MATERIALS {
            let m = scene.materials.get(id as u8);
            materials.push(m.surface.record());
            materials.push([m.emission, 0.0, 0.0, 0.0]);
        }
        let init = |label, contents: &[u8]| storage(device, label, contents);
        let chunks: Vec<wgpu::Buffer> = if cells.is_empty() {
            vec![init("octree", &[0u8; 4])]
        } else {
            cells.chunks(chunk).map(|c| init("octree", bytemuck::cast_slice(c))).collect()
        };
        let cell_group =
            split_group(device, "cells", &gpu.cells_layout, [shift, cells.len() as u32, 0, 0], chunks, CELL_BINDINGS);
        let uploaded = GpuScene {
            cell_group,
            bindings,
            materials: init("materials", bytemuck::cast_slice(&materials)),
            depth: scene.octree.depth(),
            extent: scene.extent,
            radiance: std::sync::Mutex::new(None),
            // One zero entry: no cone reads it, but the render pass binds group 2 in every mode.
            no_radiance: radiance_group(gpu, &[0; svo_light::RADIANCE_WORDS], 1)?.0,
            cells: cells.len(),
        };
        if let Some(e) = pollster::block_on(oom.pop()) {
            return Err(GpuError::Wgpu { adapter: gpu.summary.name.clone(), reason: format!("out of memory: {e}") });
        }
        Ok(uploaded)
    }
}

/// The bind group of the cone tracer's `words` for `entries` entries (`crate::radiance_wgsl`)
/// and how many bindings they took: the largest power of two of entries that fits the device's
/// largest binding per binding, and the first bound again at the places past the last.
fn radiance_group(gpu: &GpuDevice, words: &[u32], entries: usize) -> Result<(wgpu::BindGroup, usize), GpuError> {
    const WORDS: usize = svo_light::RADIANCE_WORDS;
    if words.len() != entries * WORDS {
        return Err(GpuError::Wgpu {
            adapter: gpu.summary.name.clone(),
            reason: format!("{} words of cone radiance for {entries} entries of {WORDS}", words.len()),
        });
    }
    let (shift, bindings) = split(gpu, entries, (WORDS * 4) as u64, gpu.radiance_bindings)?;
    let chunk = 1usize << shift;
    let device = &gpu.device;
    let oom = device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
    let chunks =
        words.chunks(chunk * WORDS).map(|c| storage(device, "cone radiance", bytemuck::cast_slice(c))).collect();
    let header = [shift, (entries - 1) as u32, 0, 0];
    let group = split_group(device, "cone radiance", &gpu.radiance_layout, header, chunks, gpu.radiance_bindings);
    if let Some(e) = pollster::block_on(oom.pop()) {
        return Err(GpuError::Wgpu { adapter: gpu.summary.name.clone(), reason: format!("out of memory: {e}") });
    }
    Ok((group, bindings))
}

/// How `items` items of `item_bytes` each split over the device's largest storage bindings: log2
/// of the items per binding (the largest power of two that fits one, at most 2^30, so that four
/// address every u32 index) and how many bindings they take; more than `places` is refused,
/// naming the data's size and what `places` bindings hold.
fn split(gpu: &GpuDevice, items: usize, item_bytes: u64, places: u32) -> Result<(u32, usize), GpuError> {
    let per_binding = (gpu.max_binding() / item_bytes).max(1);
    let shift = (63 - per_binding.leading_zeros()).min(30);
    let bindings = items.div_ceil(1usize << shift).max(1);
    if bindings > places as usize {
        let (bytes, limit) = (items as u64 * item_bytes, u64::from(places) * (1u64 << shift) * item_bytes);
        return Err(GpuError::TooLarge { bytes, limit, adapter: gpu.summary.name.clone() });
    }
    Ok((shift, bindings))
}

/// A storage buffer holding `contents`.
fn storage(device: &wgpu::Device, label: &str, contents: &[u8]) -> wgpu::Buffer {
    device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some(label),
        contents,
        usage: wgpu::BufferUsages::STORAGE,
    })
}

/// The bind group of data split into `chunks`, as `cells.wgsl` and `crate::radiance_wgsl` read
/// it: binding 0 the uniform `header` (log2 of the items per binding, their count), then the
/// chunks at `places` bindings, those past the data's end bound to its first (never read, but
/// every one is bound).
fn split_group(
    device: &wgpu::Device,
    label: &str,
    layout: &wgpu::BindGroupLayout,
    header: [u32; 4],
    mut chunks: Vec<wgpu::Buffer>,
    places: u32,
) -> wgpu::BindGroup {
    while chunks.len() < places as usize {
        chunks.push(chunks[0].clone());
    }
    let header = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some(label),
        contents: bytemuck::cast_slice(&header),
        usage: wgpu::BufferUsages::UNIFORM,
    });
    let mut entries = vec![wgpu::BindGroupEntry { binding: 0, resource: header.as_entire_binding() }];
    for (k, c) in chunks.iter().enumerate() {
        entries.push(wgpu::BindGroupEntry { binding: k as u32 + 1, resource: c.as_entire_binding() });
    }
    device.create_bind_group(&wgpu::BindGroupDescriptor { label: Some(label), layout, entries: &entries })
}
