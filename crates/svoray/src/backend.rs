//! The one device rule of `render` and `bench`: which [`Backend`] draws the frames.
//!
//! `--device auto` (the default) takes a hardware GPU adapter when there is one and otherwise the
//! CPU, with a note on standard error saying why; `gpu` (or `--gpu`) takes any adapter, software
//! Vulkan included, and fails without one; `cpu` (or `--cpu`) the CPU. `--adapter NAME` picks an
//! adapter by part of its name and implies `gpu`.

use crate::cli::DeviceArgs;
use anyhow::Result;
use svo_core::Backend;
use svo_cpu::CpuBackend;
use svo_gpu::{GpuDevice, GpuError, GpuRenderer};

/// What the device flags ask for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Device {
    /// A hardware GPU if there is one, else the CPU.
    Auto,
    /// Any GPU adapter.
    Gpu,
    /// The CPU.
    Cpu,
}

impl DeviceArgs {
    /// The device the flags name.
    pub fn device(&self) -> Device {
        if self.gpu || self.adapter.is_some() {
            Device::Gpu
        } else if self.cpu {
            Device::Cpu
        } else {
            match self.device.as_str() {
                "gpu" => Device::Gpu,
                "cpu" => Device::Cpu,
                _ => Device::Auto,
            }
        }
    }
}

/// A note for the user, on standard error (standard output may be JSON).
pub fn note(why: impl std::fmt::Display) {
    eprintln!("note: {why}; rendering on the CPU instead");
}

/// The GPU device the flags ask for, or `None` for the CPU (with a note where `auto` fell back).
pub fn gpu_device(args: &DeviceArgs) -> Result<Option<GpuDevice>, GpuError> {
    let device = args.device();
    if device == Device::Cpu {
        return Ok(None);
    }
    match GpuDevice::open(args.adapter.as_deref()) {
        Ok(d) if device == Device::Gpu || !d.summary.is_software() => Ok(Some(d)),
        Ok(d) => {
            note(GpuError::OnlySoftware(d.summary.label()));
            Ok(None)
        }
        Err(e) if device == Device::Gpu => Err(e),
        Err(e) => {
            note(e);
            Ok(None)
        }
    }
}

/// The backend the flags chose: used as a [`Backend`] (it derefs to one); only the viewer looks
/// inside, to open the window surface that backend draws into (`view_draw.rs`).
pub enum Chosen {
    /// The GPU renderer.
    Gpu(GpuRenderer),
    /// The CPU renderer.
    Cpu(CpuBackend),
}

impl std::ops::Deref for Chosen {
    type Target = dyn Backend;
    fn deref(&self) -> &(dyn Backend + 'static) {
        match self {
            Chosen::Gpu(r) => r,
            Chosen::Cpu(c) => c,
        }
    }
}

/// The backend the flags ask for, the CPU one on `threads` workers.
pub fn choose(args: &DeviceArgs, threads: Option<usize>) -> Result<Chosen> {
    Ok(match gpu_device(args)? {
        Some(d) => Chosen::Gpu(GpuRenderer::new(d)?),
        None => Chosen::Cpu(CpuBackend::new(threads).map_err(anyhow::Error::from_boxed)?),
    })
}
