//! [`CpuBackend`]: the CPU renderer behind `svo_core::Backend`, on a rayon pool of its own.

use crate::cone::Radiance;
use crate::denoise::{Svgf, atrous};
use crate::{PathTracer, render_with};
use glam::Vec3;
use std::sync::Arc;
use svo::{Kernel, KernelTime};
use svo_core::{
    AtrousParams, Backend, BackendError, Features, GiSettings, Progressive, RenderOptions, Rendered, SvgfParams,
    Uploaded,
};
use svo_scene::{Camera, Scene};

/// The CPU renderer with its worker threads.
pub struct CpuBackend {
    pool: rayon::ThreadPool,
}

impl CpuBackend {
    /// A backend on `threads` workers (default: all cores).
    pub fn new(threads: Option<usize>) -> Result<Self, BackendError> {
        let mut pool = rayon::ThreadPoolBuilder::new();
        if let Some(n) = threads {
            if n == 0 {
                return Err("the CPU renderer needs at least one thread".into());
            }
            pool = pool.num_threads(n);
        }
        Ok(CpuBackend { pool: pool.build()? })
    }

    /// Its worker threads.
    pub fn threads(&self) -> usize {
        self.pool.current_num_threads()
    }

    /// Runs `f` on the backend's workers.
    pub fn install<R: Send>(&self, f: impl FnOnce() -> R + Send) -> R {
        self.pool.install(f)
    }
}

impl Backend for CpuBackend {
    fn label(&self) -> String {
        format!("the CPU ({} threads)", self.threads())
    }

    fn is_cpu(&self) -> bool {
        true
    }

    fn upload<'b>(&'b self, scene: Arc<Scene>) -> Result<Box<dyn Uploaded<'b> + 'b>, BackendError> {
        Ok(Box::new(CpuScene {
            backend: self,
            scene,
            kernels: std::sync::OnceLock::new(),
            radiance: std::sync::Mutex::new(None),
        }))
    }
}

/// A scene on the CPU: shared as it is, not copied.
struct CpuScene<'b> {
    backend: &'b CpuBackend,
    scene: Arc<Scene>,
    /// The batch kernels' times on the first frame that traced batches (`choose_kernel`),
    /// which chose the kernel for every frame after.
    kernels: std::sync::OnceLock<Vec<KernelTime>>,
    /// The pre-filtered radiance of the cone-traced modes, for the sky it was injected under:
    /// made again only when the sun or sky changes.
    radiance: std::sync::Mutex<Option<Arc<Radiance>>>,
}

impl<'b> Uploaded<'b> for CpuScene<'b> {
    fn render(&self, camera: &Camera, opts: &RenderOptions) -> Result<Rendered, BackendError> {
        if self.kernels.get().is_none() {
            let times = crate::choose_kernel(&self.scene, camera, opts)?;
            if !times.is_empty() {
                let _ = self.kernels.set(times);
            }
        }
        let mut injected = String::new();
        let radiance = if opts.mode.cone_traced() {
            let mut held = self.radiance.lock().unwrap_or_else(|e| e.into_inner());
            if held.as_ref().is_none_or(|r| *r.sky() != opts.sky) {
                let r =
                    self.backend.install(|| Radiance::inject(&self.scene, &opts.sky, crate::cone::INJECTED_BOUNCES))?;
                injected = format!(
                    "; radiance injected in {:.1} ms ({:.1} MiB, {:.2} bytes/voxel)",
                    r.inject_ms,
                    r.bytes() as f64 / (1 << 20) as f64,
                    r.bytes() as f64 / self.scene.octree.voxel_count().max(1) as f64
                );
                *held = Some(Arc::new(r));
            }
            held.clone()
        } else {
            None
        };
        let frame = self.backend.install(|| render_with(&self.scene, camera, opts, radiance.as_deref()))?;
        let detail = match self.kernels.get() {
            _ if opts.mode == svo_core::Mode::Steps || opts.float_traversal => "rays traced one by one".to_string(),
            Some(times) => {
                let list: Vec<String> = times.iter().map(|t| format!("{} {:.2} ms", t.kernel.name(), t.ms)).collect();
                let forced = if Kernel::forced().is_some() { ", forced by SVORAY_SIMD" } else { "" };
                format!("batch kernel {}{forced} (timed on this scene: {})", Kernel::current().name(), list.join(", "))
            }
            None => format!("batch kernel {}", Kernel::current().name()),
        };
        Ok(Rendered { frame, pass_ms: None, detail: detail + &injected })
    }

    fn path_tracer(
        &self,
        camera: &Camera,
        width: u32,
        height: u32,
        settings: GiSettings,
    ) -> Result<Box<dyn Progressive + 'b>, BackendError> {
        let tracer = PathTracer::shared(self.scene.clone(), camera, width, height, settings)?;
        Ok(Box::new(CpuTracer { backend: self.backend, scene: self.scene.clone(), tracer, settings, svgf: None }))
    }
}

/// A path tracer on the CPU.
struct CpuTracer<'b> {
    backend: &'b CpuBackend,
    scene: Arc<Scene>,
    tracer: PathTracer<'static>,
    settings: GiSettings,
    /// The spatiotemporal filter's state, kept across restarts.
    svgf: Option<Svgf>,
}

impl Progressive for CpuTracer<'_> {
    fn add_sample(&mut self) -> Result<(), BackendError> {
        let tracer = &mut self.tracer;
        self.backend.install(|| tracer.add_sample());
        Ok(())
    }

    fn spp(&self) -> u32 {
        self.tracer.spp()
    }

    fn size(&self) -> (u32, u32) {
        (self.tracer.width(), self.tracer.height())
    }

    fn rays(&self) -> Option<u64> {
        Some(self.tracer.rays())
    }

    fn restart(&mut self, camera: &Camera, seed: u64) -> Result<(), BackendError> {
        let settings = GiSettings { seed, ..self.settings };
        let (w, h) = (self.tracer.width(), self.tracer.height());
        self.tracer = PathTracer::shared(self.scene.clone(), camera, w, h, settings)?;
        Ok(())
    }

    fn radiance(&self) -> Result<Vec<Vec3>, BackendError> {
        Ok(self.tracer.radiance())
    }

    fn features(&self) -> Result<Features, BackendError> {
        Ok(self.tracer.features())
    }

    fn atrous(&self, params: &AtrousParams) -> Result<Vec<Vec3>, BackendError> {
        let (w, h) = (self.tracer.width(), self.tracer.height());
        Ok(self.backend.install(|| atrous(&self.tracer.radiance(), &self.tracer.features(), w, h, params)))
    }

    fn svgf(&mut self, params: &SvgfParams) -> Result<Vec<Vec3>, BackendError> {
        let (w, h) = (self.tracer.width(), self.tracer.height());
        let svgf = match &mut self.svgf {
            Some(s) if s.params() == params => s,
            stale => stale.insert(Svgf::new(w, h, *params)),
        };
        let tracer = &self.tracer;
        Ok(self.backend.install(|| svgf.filter(tracer.basis(), &tracer.radiance(), &tracer.features(), tracer.spp()).0))
    }
}
