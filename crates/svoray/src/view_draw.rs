//! How the viewer's frames reach its window: on the GPU (single-hit frames rendered into the
//! window's pixel buffer, path-traced ones tone mapped into it, and blitted: never read back), or on the CPU into a `softbuffer`
//! surface where no GPU adapter exists (or `--cpu`). The device rule is `render`'s
//! (`backend.rs`): `auto` takes a hardware GPU adapter, else the CPU.

use crate::backend::gpu_device;
use crate::cli::DeviceArgs;
use anyhow::{Context, Result, anyhow};
use std::sync::Arc;
use svo_core::{AtrousParams, Frame, GiSettings, RenderOptions, Technique};
use svo_cpu::{CpuBackend, PathTracer};
use svo_gpu::{GpuPathTracer, GpuRenderer, GpuScene, WindowTarget};
use svo_scene::{Camera, Scene};
use winit::dpi::PhysicalSize;
use winit::window::Window;

/// The viewer's renderer and window surface.
// One Drawer exists per window: the size difference between the variants costs nothing.
#[allow(clippy::large_enum_variant)]
pub enum Drawer {
    /// The GPU renderer and a wgpu surface.
    Gpu {
        /// One device for the program's life: the renderer, the path tracer and the surface
        /// share it (leaked so the path tracer can borrow it).
        renderer: &'static GpuRenderer,
        /// The window's surface.
        target: WindowTarget,
        /// The scene in GPU buffers.
        uploaded: GpuScene,
        /// The path tracer of `gi`, bound to `uploaded`'s buffers: restarted when the view
        /// changes, rebuilt for a new size or scene.
        tracer: Option<GpuPathTracer<'static>>,
    },
    /// The CPU renderer and a software surface.
    Cpu {
        /// The renderer and its threads.
        backend: CpuBackend,
        /// The window's pixels.
        surface: softbuffer::Surface<Arc<Window>, Arc<Window>>,
        /// The path tracer of `gi`, with the scene it borrows.
        tracer: Option<CpuGi>,
        /// The last frame's size.
        size: (u32, u32),
    },
}

/// A CPU path tracer together with the scene it borrows.
pub struct CpuGi {
    // Declared before `_scene`, so it is dropped first.
    tracer: PathTracer<'static>,
    _scene: Arc<Scene>,
}

impl CpuGi {
    fn new(scene: &Arc<Scene>, camera: &Camera, width: u32, height: u32) -> Result<Self> {
        // SAFETY: the tracer borrows the octree and materials inside the `Arc`'s allocation,
        // which never moves and which `_scene` keeps alive until after `tracer` is dropped
        // (fields drop in declaration order). The `'static` borrow never leaves this struct.
        let shared: &'static Scene = unsafe { &*Arc::as_ptr(scene) };
        let tracer = PathTracer::new(shared, camera, width, height, GiSettings::default())?;
        Ok(CpuGi { tracer, _scene: scene.clone() })
    }
}

impl Drawer {
    /// Opens what the device flags ask for on `window`, with `scene` uploaded.
    pub fn open(args: &DeviceArgs, window: Arc<Window>, scene: &Arc<Scene>) -> Result<Drawer> {
        let gpu = gpu_device(args).context("svoray view --gpu needs a GPU adapter")?;
        let size = window.inner_size();
        match gpu {
            Some(d) => {
                let renderer: &'static GpuRenderer = Box::leak(Box::new(GpuRenderer::new(d)?));
                let target = WindowTarget::new(renderer.device(), window, size.width, size.height)?;
                let uploaded = renderer.upload(scene)?;
                Ok(Drawer::Gpu { renderer, target, uploaded, tracer: None })
            }
            None => {
                let backend = CpuBackend::new(None).map_err(anyhow::Error::from_boxed)?;
                let context = softbuffer::Context::new(window.clone())
                    .map_err(|e| anyhow!("cannot draw into the window on the CPU: {e}"))?;
                let surface = softbuffer::Surface::new(&context, window)
                    .map_err(|e| anyhow!("cannot draw into the window on the CPU: {e}"))?;
                Ok(Drawer::Cpu { backend, surface, tracer: None, size: (size.width, size.height) })
            }
        }
    }

    /// Takes a new scene (a dropped file); the path tracer starts again.
    pub fn take(&mut self, scene: Arc<Scene>) -> Result<Arc<Scene>> {
        match self {
            Drawer::Gpu { renderer, uploaded, tracer, .. } => {
                *uploaded = renderer.upload(&scene)?;
                *tracer = None;
            }
            Drawer::Cpu { tracer, .. } => *tracer = None,
        }
        Ok(scene)
    }

    /// Where frames are drawn, for the title.
    pub fn label(&self) -> String {
        match self {
            Drawer::Gpu { renderer, .. } => renderer.device().summary.label(),
            Drawer::Cpu { backend, .. } => format!("CPU ({} threads)", backend.threads()),
        }
    }

    /// The size frames are drawn at.
    pub fn size(&self) -> (u32, u32) {
        match self {
            Drawer::Gpu { target, .. } => target.size(),
            Drawer::Cpu { size, .. } => *size,
        }
    }

    /// Samples per pixel of the path tracer, if there is one.
    pub fn spp(&self) -> Option<u32> {
        match self {
            Drawer::Gpu { tracer, .. } => tracer.as_ref().map(|t| t.spp()),
            Drawer::Cpu { tracer, .. } => tracer.as_ref().map(|t| t.tracer.spp()),
        }
    }

    /// Follows a window resize.
    pub fn resize(&mut self, width: u32, height: u32) {
        if let Drawer::Gpu { renderer, target, .. } = self {
            target.resize(renderer.device(), width, height);
        }
    }

    /// Draws one frame of `technique` (for `gi`, one more sample, or the first after `restart`);
    /// returns the presented pixels with `screenshot`.
    #[allow(clippy::too_many_arguments)]
    pub fn frame(
        &mut self,
        scene: &Arc<Scene>,
        cam: &Camera,
        technique: Technique,
        denoise: bool,
        restart: bool,
        screenshot: bool,
        window: PhysicalSize<u32>,
    ) -> Result<Option<Vec<u8>>> {
        match self {
            Drawer::Gpu { renderer, target, uploaded, tracer } => {
                let (w, h) = target.size();
                match technique {
                    Technique::Direct(mode) => {
                        // Rendered into the window's pixel buffer on the GPU: no readback.
                        let opts = RenderOptions { width: w, height: h, mode, ..Default::default() };
                        Ok(renderer.render_into(uploaded, cam, &opts, target, screenshot)?)
                    }
                    Technique::PathTrace => {
                        if tracer.as_ref().is_none_or(|t| t.width() != w || t.height() != h) {
                            let settings = GiSettings::default();
                            *tracer = Some(GpuPathTracer::new(renderer.device(), uploaded, cam, w, h, settings)?);
                        } else if restart {
                            tracer.as_mut().expect("checked above").restart(cam, GiSettings::default().seed)?;
                        }
                        let t = tracer.as_mut().expect("made above");
                        t.add_sample();
                        // Tone mapped on the GPU into the window's pixels: no readback.
                        let atrous = AtrousParams::default();
                        Ok(t.present_into(target, denoise.then_some(&atrous), screenshot)?)
                    }
                }
            }
            Drawer::Cpu { backend, surface, tracer, size } => {
                let (w, h) = (window.width.max(1), window.height.max(1));
                *size = (w, h);
                let rgb = match technique {
                    Technique::Direct(mode) => {
                        let opts = RenderOptions { width: w, height: h, mode, ..Default::default() };
                        backend.install(|| svo_cpu::render(scene, cam, &opts))?.rgb
                    }
                    Technique::PathTrace => {
                        let stale = tracer.as_ref().is_none_or(|t| t.tracer.width() != w || t.tracer.height() != h);
                        if stale || restart {
                            *tracer = Some(CpuGi::new(scene, cam, w, h)?);
                        }
                        let t = &mut tracer.as_mut().expect("made above").tracer;
                        backend.install(|| t.add_sample());
                        let radiance = if denoise {
                            let atrous = svo_cpu::denoise::atrous;
                            backend.install(|| atrous(&t.radiance(), &t.features(), w, h, &AtrousParams::default()))
                        } else {
                            t.radiance()
                        };
                        Frame::from_radiance(w, h, &radiance, false).rgb
                    }
                };
                let (nw, nh) = (
                    std::num::NonZeroU32::new(w).expect("at least 1"),
                    std::num::NonZeroU32::new(h).expect("at least 1"),
                );
                surface.resize(nw, nh).map_err(|e| anyhow!("cannot resize the window's pixels: {e}"))?;
                let mut buffer = surface.buffer_mut().map_err(|e| anyhow!("cannot draw into the window: {e}"))?;
                for (dst, p) in buffer.iter_mut().zip(rgb.chunks_exact(3)) {
                    *dst = u32::from(p[0]) << 16 | u32::from(p[1]) << 8 | u32::from(p[2]);
                }
                buffer.present().map_err(|e| anyhow!("cannot show the frame: {e}"))?;
                // What was shown is exactly these pixels.
                Ok(screenshot.then_some(rgb))
            }
        }
    }
}
