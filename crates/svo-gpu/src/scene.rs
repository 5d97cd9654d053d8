//! A scene on the GPU: the packed octree uploaded unchanged, and the material tables the
//! shaders read, uploaded once for many frames.

use crate::device::{GpuDevice, GpuError};
use glam::UVec3;
use svo::MAX_MATERIALS;
use svo_scene::Scene;
use wgpu::util::DeviceExt;

/// A scene's buffers on the GPU.
pub struct GpuScene {
    /// The packed octree, as `array<u32>`.
    pub(crate) cells: wgpu::Buffer,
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
    /// The sky the cone tracer's entries were uploaded for, if any.
    pub fn radiance_sky(&self) -> Option<svo_core::Sky> {
        self.radiance.lock().unwrap_or_else(|e| e.into_inner()).as_ref().map(|(s, _)| *s)
    }

    /// Uploads the cone tracer's entries (`svo_light::Radiance::gpu_entries`) injected under
    /// `sky`, refusing more than the adapter's largest storage binding.
    pub fn set_radiance(&self, gpu: &GpuDevice, sky: svo_core::Sky, entries: &[f32]) -> Result<(), GpuError> {
        let bytes = std::mem::size_of_val(entries) as u64;
        let limit = gpu.max_binding().min(gpu.device.limits().max_buffer_size);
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

    /// Uploads a scene, refusing an octree larger than the adapter's largest storage binding.
    pub fn upload(gpu: &GpuDevice, scene: &Scene) -> Result<Self, GpuError> {
        let device = &gpu.device;
        let cells = scene.octree.cells();
        let bytes = std::mem::size_of_val(cells) as u64;
        let limit = gpu.max_binding().min(device.limits().max_buffer_size);
        if bytes > limit {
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
        let uploaded = GpuScene {
            cells: init("octree", bytemuck::cast_slice(cells)),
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
