//! Getting a GPU: adapters, the device, limits, errors.

use crate::RADIANCE_BINDINGS;
use svo_core::contract::CELL_BINDINGS;
use thiserror::Error;

/// What can go wrong on the GPU side.
#[derive(Debug, Error)]
pub enum GpuError {
    /// No adapter at all.
    #[error(
        "no GPU adapter found (on Linux, software Vulkan comes with `apt-get install mesa-vulkan-drivers libvulkan1`)"
    )]
    NoAdapter,
    /// Only a software adapter, where a hardware one was wanted.
    #[error("the only GPU adapter is software ({0}); --device gpu uses it anyway")]
    OnlySoftware(String),
    /// `--adapter NAME` matched nothing.
    #[error("no GPU adapter matches '{name}'; available: {available}")]
    AdapterNotFound {
        /// The name asked for.
        name: String,
        /// The adapters there are.
        available: String,
    },
    /// The device could not be created.
    #[error("cannot open the GPU device {adapter}: {reason}")]
    Device {
        /// The adapter.
        adapter: String,
        /// Why.
        reason: String,
    },
    /// The scene does not fit the storage bindings the device has for it.
    #[error(
        "the scene needs {bytes} bytes of storage, more than {limit} bytes this adapter can bind for it ({adapter})"
    )]
    TooLarge {
        /// Buffer size.
        bytes: u64,
        /// The adapter's limit.
        limit: u64,
        /// The adapter.
        adapter: String,
    },
    /// wgpu reported an error (shader compilation, validation, out of memory).
    #[error("GPU error on {adapter}: {reason}")]
    Wgpu {
        /// The adapter.
        adapter: String,
        /// The message.
        reason: String,
    },
    /// The frame asked for cannot be rendered (image size, camera): the same errors as the CPU
    /// renderer's, not wgpu's.
    #[error(transparent)]
    Render(#[from] svo_core::RenderError),
    /// The device was lost mid-render.
    #[error("the GPU device {0} was lost")]
    DeviceLost(String),
}

/// An adapter, as listed by `svoray gpus`.
#[derive(Clone, Debug)]
pub struct AdapterSummary {
    /// Its name.
    pub name: String,
    /// Kind: discrete, integrated, virtual, CPU (software) or other.
    pub device_type: wgpu::DeviceType,
    /// Graphics API.
    pub backend: wgpu::Backend,
    /// Driver and version.
    pub driver: String,
}

impl AdapterSummary {
    fn of(a: &wgpu::Adapter) -> Self {
        let i = a.get_info();
        AdapterSummary {
            name: i.name,
            device_type: i.device_type,
            backend: i.backend,
            driver: format!("{} {}", i.driver, i.driver_info).trim().to_string(),
        }
    }

    /// Whether this is a software rasteriser (lavapipe, llvmpipe, WARP).
    pub fn is_software(&self) -> bool {
        self.device_type == wgpu::DeviceType::Cpu
    }

    /// A label for reports: the name, marked when it is software Vulkan.
    pub fn label(&self) -> String {
        if self.is_software() { format!("{} (software {:?})", self.name, self.backend) } else { self.name.clone() }
    }
}

fn instance() -> wgpu::Instance {
    wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle().with_env())
}

/// Every adapter wgpu can see.
pub fn list_adapters() -> Vec<AdapterSummary> {
    let inst = instance();
    pollster::block_on(inst.enumerate_adapters(wgpu::Backends::all())).iter().map(AdapterSummary::of).collect()
}

/// An opened GPU (cloning shares the same device).
#[derive(Clone)]
pub struct GpuDevice {
    /// The instance the adapter came from (window surfaces are made from it).
    pub instance: wgpu::Instance,
    /// The adapter.
    pub adapter: wgpu::Adapter,
    /// Its device.
    pub device: wgpu::Device,
    /// Its queue.
    pub queue: wgpu::Queue,
    /// What it is.
    pub summary: AdapterSummary,
    /// Whether timestamp queries are enabled.
    pub timestamps: bool,
    /// The layout of a scene's cells (bind group 1 of the passes that trace: `cells.wgsl`).
    pub(crate) cells_layout: wgpu::BindGroupLayout,
    /// The layout of a scene's cone-tracer entries (bind group 2 of the render pass: a uniform
    /// and `radiance_bindings` storage bindings; `crate::radiance_wgsl`).
    pub(crate) radiance_layout: wgpu::BindGroupLayout,
    /// How many storage bindings the cone tracer's entries may take on this device.
    pub(crate) radiance_bindings: u32,
    /// A smaller largest storage binding than the device's, when set
    /// ([`GpuDevice::with_binding_limit`]).
    binding_limit: Option<u64>,
}

impl GpuDevice {
    /// Opens the adapter whose name contains `name` (case-insensitive), or without a name the
    /// first hardware adapter, else the first software one.
    pub fn open(name: Option<&str>) -> Result<Self, GpuError> {
        let inst = instance();
        let adapters = pollster::block_on(inst.enumerate_adapters(wgpu::Backends::all()));
        if adapters.is_empty() {
            return Err(GpuError::NoAdapter);
        }
        let adapter = match name {
            Some(n) => {
                let lower = n.to_lowercase();
                adapters.iter().find(|a| a.get_info().name.to_lowercase().contains(&lower)).cloned().ok_or_else(
                    || GpuError::AdapterNotFound {
                        name: n.to_string(),
                        available: adapters.iter().map(|a| a.get_info().name).collect::<Vec<_>>().join(", "),
                    },
                )?
            }
            None => adapters
                .iter()
                .find(|a| a.get_info().device_type != wgpu::DeviceType::Cpu)
                .or(adapters.first())
                .cloned()
                .ok_or(GpuError::NoAdapter)?,
        };
        let summary = AdapterSummary::of(&adapter);
        let timestamps = adapter.features().contains(wgpu::Features::TIMESTAMP_QUERY);
        let mut required_features = wgpu::Features::empty();
        if timestamps {
            required_features |= wgpu::Features::TIMESTAMP_QUERY;
        }
        // Ask for what the adapter really has, so large scenes can use its largest bindings.
        let required_limits = adapter.limits();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("svoray"),
            required_features,
            required_limits,
            ..Default::default()
        }))
        .map_err(|e| GpuError::Device { adapter: summary.name.clone(), reason: e.to_string() })?;
        let mut kinds = vec![crate::Bind::Uniform];
        kinds.extend([crate::Bind::Read; svo_core::contract::CELL_BINDINGS as usize]);
        let cells_layout = crate::buffer_layout(&device, "cells", &kinds);
        // The render pass binds three storage buffers of its own and the cells' four; the cone
        // tracer's entries get what is left of the device's storage bindings, up to eight.
        let spare = device.limits().max_storage_buffers_per_shader_stage.saturating_sub(3 + CELL_BINDINGS);
        let radiance_bindings = spare.clamp(1, RADIANCE_BINDINGS);
        let mut kinds = vec![crate::Bind::Uniform];
        kinds.extend((0..radiance_bindings).map(|_| crate::Bind::Read));
        let radiance_layout = crate::buffer_layout(&device, "cone radiance", &kinds);
        Ok(GpuDevice {
            instance: inst,
            adapter,
            device,
            queue,
            summary,
            timestamps,
            cells_layout,
            radiance_layout,
            radiance_bindings,
            binding_limit: None,
        })
    }

    /// Waits for the queue and reads a `MAP_READ` buffer's whole contents.
    pub fn read_mapped(&self, buf: &wgpu::Buffer) -> Result<Vec<u8>, GpuError> {
        let lost = || GpuError::DeviceLost(self.summary.name.clone());
        let slice = buf.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.device.poll(wgpu::PollType::wait_indefinitely()).map_err(|_| lost())?;
        rx.recv().map_err(|_| lost())?.map_err(|e| GpuError::Wgpu {
            adapter: self.summary.name.clone(),
            reason: format!("readback failed: {e}"),
        })?;
        let data = slice.get_mapped_range().map_err(|_| lost())?.to_vec();
        buf.unmap();
        Ok(data)
    }

    /// How many storage bindings the cone tracer's entries may be split over on this device
    /// (`GpuScene::set_radiance`): [`RADIANCE_BINDINGS`], or fewer where the device binds fewer
    /// storage buffers to a shader.
    pub fn radiance_bindings(&self) -> u32 {
        self.radiance_bindings
    }

    /// The largest storage buffer binding, in bytes (and in one buffer).
    pub fn max_binding(&self) -> u64 {
        let device = self.device.limits();
        let own = device.max_storage_buffer_binding_size.min(device.max_buffer_size);
        self.binding_limit.map_or(own, |l| l.min(own))
    }

    /// The same device, treating `bytes` as its largest storage binding (at least 4 KiB): how
    /// tests split small scenes over several bindings, as large ones are on real devices.
    pub fn with_binding_limit(mut self, bytes: u64) -> Self {
        self.binding_limit = Some(bytes.max(4096));
        self
    }
}
