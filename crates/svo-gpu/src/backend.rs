//! [`GpuRenderer`] behind `svo_core::Backend`: the scene's cells and materials uploaded once,
//! frames and path tracers on the device.

use crate::{GpuPathTracer, GpuRenderer, GpuScene, WindowTarget};
use glam::Vec3;
use std::sync::Arc;
use svo_core::{
    AtrousParams, Backend, BackendError, Features, GiSettings, Look, Presented, Progressive, RenderOptions, Rendered,
    Screen, Uploaded, draw_as_pixels, present_as_pixels,
};
use svo_scene::{Camera, Scene};

impl Backend for GpuRenderer {
    fn label(&self) -> String {
        self.device().summary.label()
    }

    fn is_cpu(&self) -> bool {
        false
    }

    fn upload<'b>(&'b self, scene: Arc<Scene>) -> Result<Box<dyn Uploaded<'b> + 'b>, BackendError> {
        let t0 = std::time::Instant::now();
        let uploaded = GpuRenderer::upload(self, &scene)?;
        Ok(Box::new(OnGpu {
            renderer: self,
            scene: uploaded,
            source: scene,
            upload_ms: t0.elapsed().as_secs_f64() * 1e3,
        }))
    }
}

/// A scene in GPU buffers.
struct OnGpu<'b> {
    renderer: &'b GpuRenderer,
    scene: GpuScene,
    /// The scene on the CPU, which the cone tracer's light is injected into.
    source: Arc<Scene>,
    upload_ms: f64,
}

impl OnGpu<'_> {
    /// Injects (on the CPU, `svo_light`) and uploads the cone tracer's radiance when a
    /// cone-traced mode asks for a sky it does not have yet; says what that took, if it did.
    fn prepare(&self, opts: &RenderOptions) -> Result<String, BackendError> {
        if !opts.mode.cone_traced() || self.scene.radiance_sky() == Some(opts.sky) {
            return Ok(String::new());
        }
        let r = svo_light::Radiance::inject(&self.source, &opts.sky, svo_light::INJECTED_BOUNCES)?;
        let inject_ms = r.inject_ms;
        let words = r.gpu_entries()?;
        drop(r);
        self.scene.set_radiance(self.renderer.device(), opts.sky, &words)?;
        let bytes = std::mem::size_of_val(words.as_slice()) as f64;
        let bindings = self.scene.radiance_bindings().unwrap_or(0);
        Ok(format!(
            "; radiance injected in {inject_ms:.1} ms ({:.1} MiB on the GPU over {bindings} binding{}, {:.2} bytes/voxel)",
            bytes / (1 << 20) as f64,
            if bindings == 1 { "" } else { "s" },
            bytes / self.source.octree.voxel_count().max(1) as f64
        ))
    }
}

impl<'b> Uploaded<'b> for OnGpu<'b> {
    fn render(&self, camera: &Camera, opts: &RenderOptions) -> Result<Rendered, BackendError> {
        let injected = self.prepare(opts)?;
        let out = self.renderer.render_uploaded(&self.scene, camera, opts)?;
        let t = out.timings;
        Ok(Rendered {
            frame: out.frame,
            pass_ms: t.gpu_ms,
            detail: format!(
                "scene upload {:.1} ms, frame buffers {:.1} ms, dispatch and readback {:.1} ms{injected}",
                self.upload_ms, t.upload_ms, t.dispatch_and_readback_ms
            ),
        })
    }

    fn path_tracer(
        &self,
        camera: &Camera,
        width: u32,
        height: u32,
        settings: GiSettings,
    ) -> Result<Box<dyn Progressive + 'b>, BackendError> {
        Ok(Box::new(GpuPathTracer::new(self.renderer.device(), &self.scene, camera, width, height, settings)?))
    }

    /// Into a window surface of this device: rendered into its pixel buffer and blitted, never
    /// read back (only with `screenshot`).
    fn draw(
        &self,
        camera: &Camera,
        opts: &RenderOptions,
        screen: &mut dyn Screen,
        screenshot: bool,
    ) -> Result<Option<Vec<u8>>, BackendError> {
        self.prepare(opts)?;
        match screen.as_any_mut().downcast_mut::<WindowTarget>() {
            Some(target) => {
                let (width, height) = target.size();
                let opts = RenderOptions { width, height, ..*opts };
                Ok(self.renderer.render_into(&self.scene, camera, &opts, target, screenshot)?)
            }
            None => draw_as_pixels(self, camera, opts, screen, screenshot),
        }
    }
}

impl Progressive for GpuPathTracer<'_> {
    fn add_sample(&mut self) -> Result<(), BackendError> {
        GpuPathTracer::add_sample(self);
        Ok(())
    }

    fn spp(&self) -> u32 {
        GpuPathTracer::spp(self)
    }

    fn size(&self) -> (u32, u32) {
        (self.width(), self.height())
    }

    fn rays(&self) -> Option<u64> {
        None
    }

    fn restart(&mut self, camera: &Camera, seed: u64) -> Result<(), BackendError> {
        Ok(GpuPathTracer::restart(self, camera, seed)?)
    }

    fn radiance(&self) -> Result<Vec<Vec3>, BackendError> {
        Ok(GpuPathTracer::radiance(self)?)
    }

    fn features(&self) -> Result<Features, BackendError> {
        Ok(GpuPathTracer::features(self)?)
    }

    fn atrous(&self, params: &AtrousParams) -> Result<Vec<Vec3>, BackendError> {
        Ok(self.denoised(params)?)
    }

    fn svgf(&mut self, params: &svo_core::SvgfParams) -> Result<Vec<Vec3>, BackendError> {
        Ok(GpuPathTracer::svgf(self, params)?)
    }

    /// Into a window surface of this device: filtered and tone mapped on the GPU into its
    /// pixels, never read back (only with `screenshot`).
    fn present(&mut self, screen: &mut dyn Screen, look: &Look, screenshot: bool) -> Result<Presented, BackendError> {
        match screen.as_any_mut().downcast_mut::<WindowTarget>() {
            Some(target) => Ok(self.present_into(target, look, screenshot)?),
            None => present_as_pixels(self, screen, look, screenshot),
        }
    }
}
