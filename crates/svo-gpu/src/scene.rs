//! A scene on the GPU: the packed octree uploaded unchanged (over up to
//! [`CELL_BINDINGS`] storage bindings where one is too small: `shaders/cells.wgsl`), and the
//! material tables the shaders read, uploaded once for many frames.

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
    /// Two `vec4` per material id, for every pass: (kind, p0, p1, p2), (emission, 0, 0, 0).
    pub(crate) materials: wgpu::Buffer,
    /// The octree's depth.
    pub(crate) depth: u32,
    /// The scene's declared extent.
    pub(crate) extent: UVec3,
    /// The cone tracer's entries (`svo_light::Radiance::gpu_entries`) and the sky they were
    /// injected under; `no_radiance` stands in for the other modes.
    pub(crate) radiance: std::sync::Mutex<Option<(svo_core::Sky, wgpu::Buffer)>>,
    pub(crate) no_radiance: wgpu::Buffer,
}

impl GpuScene {
    /// How many storage bindings the cells are split over (1 where they fit one).
    pub fn cell_bindings(&self) -> usize {
        self.bindings
    }

    /// The sky the cone tracer's entries were uploaded for, if any.
    pub fn radiance_sky(&self) -> Option<svo_core::Sky> {
        self.radiance.lock().unwrap_or_else(|e| e.into_inner()).as_ref().map(|(s, _)| *s)
    }

    /// Uploads the cone tracer's entries (`svo_light::Radiance::gpu_entries`) injected under
    /// `sky`, refusing more than the adapter's largest storage binding.
    pub fn set_radiance(&self, gpu: &GpuDevice, sky: svo_core::Sky, entries: &[f32]) -> Result<(), GpuError> {
        let bytes = std::mem::size_of_val(entries) as u64;
        let limit = gpu.max_binding();
        if bytes > limit {
            return Err(GpuError::TooLarge { bytes, limit, adapter: gpu.summary.name.clone() });
        }
        let buf = gpu.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("cone radiance"),
            contents: bytemuck::cast_slice(entries),
            usage: wgpu::BufferUsages::STORAGE,
        });
        *self.radiance.lock().unwrap_or_else(|e| e.into_inner()) = Some((sky, buf));
        Ok(())
    }

    /// Uploads a scene, refusing an octree larger than [`CELL_BINDINGS`] of the adapter's
    /// largest storage bindings.
    pub fn upload(gpu: &GpuDevice, scene: &Scene) -> Result<Self, GpuError> {
        let device = &gpu.device;
        let cells = scene.octree.cells();
        let bytes = std::mem::size_of_val(cells) as u64;
        // Cells per binding: the largest power of two that fits one (at most 2^30: four of them
        // address every u32 cell index).
        let per_binding = (gpu.max_binding() / 4).max(1);
        let shift = (63 - per_binding.leading_zeros()).min(30);
        let chunk = 1usize << shift;
        let bindings = cells.len().div_ceil(chunk).max(1);
        if bindings > CELL_BINDINGS as usize {
            let limit = u64::from(CELL_BINDINGS) * (chunk as u64) * 4;
            return Err(GpuError::TooLarge { bytes, limit, adapter: gpu.summary.name.clone() });
        }
        let oom = device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let mut materials: Vec<[f32; 4]> = Vec::with_capacity(2 * MAX_MATERIALS as usize);
        for id in 0..MAX_MATERIALS {
            let m = scene.materials.get(id as u8);
            materials.push(m.surface.record());
            materials.push([m.emission, 0.0, 0.0, 0.0]);
        }
        let init = |label, contents: &[u8]| {
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents,
                usage: wgpu::BufferUsages::STORAGE,
            })
        };
        let mut chunks: Vec<wgpu::Buffer> = if cells.is_empty() {
            vec![init("octree", &[0u8; 4])]
        } else {
            cells.chunks(chunk).map(|c| init("octree", bytemuck::cast_slice(c))).collect()
        };
        let layout = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("cell layout"),
            contents: bytemuck::cast_slice(&[shift, cells.len() as u32, 0, 0]),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        // Bindings past the scene's end repeat its first: never read, but every one is bound.
        while chunks.len() < CELL_BINDINGS as usize {
            chunks.push(chunks[0].clone());
        }
        let mut entries = vec![wgpu::BindGroupEntry { binding: 0, resource: layout.as_entire_binding() }];
        for (k, c) in chunks.iter().enumerate() {
            entries.push(wgpu::BindGroupEntry { binding: k as u32 + 1, resource: c.as_entire_binding() });
        }
        let cell_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("cells"),
            layout: &gpu.cells_layout,
            entries: &entries,
        });
        let uploaded = GpuScene {
            cell_group,
            bindings,
            materials: init("materials", bytemuck::cast_slice(&materials)),
            depth: scene.octree.depth(),
            extent: scene.extent,
            radiance: std::sync::Mutex::new(None),
            no_radiance: init("no radiance", bytemuck::cast_slice(&[0.0f32; 6])),
        };
        if let Some(e) = pollster::block_on(oom.pop()) {
            return Err(GpuError::Wgpu { adapter: gpu.summary.name.clone(), reason: format!("out of memory: {e}") });
        }
        Ok(uploaded)
    }
}
