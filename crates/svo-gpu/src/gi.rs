//! The path tracer on the GPU (`shaders/gi.wgsl`) and the à-trous denoiser as GPU passes
//! (`shaders/atrous.wgsl`): the same materials, sky and guides as `svo-cpu`'s path tracer, accumulated in
//! float buffers on the device.

use crate::device::{GpuDevice, GpuError};
use crate::scene::GpuScene;
use crate::window::WindowTarget;
use crate::{
    ATROUS_WGSL, Bind, CELLS_WGSL, COMMON_WGSL, GI_WGSL, OPTICS_WGSL, TONEMAP_WGSL, TRAVERSE_WGSL, WORKGROUP,
    buffer_layout, compute_pipeline, compute_pipeline_of, shader, source,
};
use bytemuck::{Pod, Zeroable};
use glam::Vec3;
use svo_core::contract::FrameConstants;
use svo_core::{AtrousParams, Features, GiSettings, SUN_COS};
use svo_scene::Camera;
use wgpu::util::DeviceExt;

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct GiParams {
    frame: FrameConstants,
    sun_radiance: [f32; 3],
    sun_cos: f32,
    /// Unused (the absorption length is the contract's `ABSORPTION_LENGTH`).
    pad_a: f32,
    seed: u32,
    max_bounces: u32,
    russian_roulette: u32,
    sample_index: u32,
    pad: [u32; 3],
}
const _: () = assert!(std::mem::size_of::<GiParams>() == 176);

/// The shader's 32-bit seed from the settings' 64-bit one.
fn fold_seed(seed: u64) -> u32 {
    seed as u32 ^ (seed >> 32) as u32
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct AtrousUniform {
    width: u32,
    height: u32,
    step: u32,
    spp: f32,
    sigma_color: f32,
    sigma_normal: f32,
    sigma_depth: f32,
    sigma_albedo: f32,
    falloff: f32,
    pad: [f32; 3],
}

fn gi_body() -> String {
    format!("{COMMON_WGSL}\n{GI_WGSL}\n{CELLS_WGSL}\n{TRAVERSE_WGSL}\n{OPTICS_WGSL}")
}

/// The WGSL source of the path tracer (for validation without a device).
pub fn gi_shader_source() -> String {
    source(&gi_body())
}

/// The WGSL source of the denoiser passes.
pub fn atrous_shader_source() -> String {
    source(ATROUS_WGSL)
}

/// A progressive path-traced image on the GPU.
pub struct GpuPathTracer<'a> {
    gpu: &'a GpuDevice,
    params: GiParams,
    params_buf: wgpu::Buffer,
    accum: wgpu::Buffer,
    feats: wgpu::Buffer,
    bind: wgpu::BindGroup,
    pipeline: wgpu::ComputePipeline,
    /// The scene's cells (bind group 1).
    cells: wgpu::BindGroup,
    spp: u32,
    /// The denoiser's pipelines and buffers, made on the first [`GpuPathTracer::denoised`] and
    /// kept (they once were compiled again on every call).
    atrous: std::cell::OnceCell<AtrousKit>,
    /// The tone-mapping pass, made on the first [`GpuPathTracer::present_into`].
    tonemap: std::cell::OnceCell<TonemapKit>,
    /// The camera the samples are taken at.
    basis: svo_scene::CameraBasis,
    /// The spatiotemporal filter and its history, made on the first [`GpuPathTracer::svgf`],
    /// kept across restarts.
    svgf: Option<crate::svgf::SvgfKit>,
}

/// What the à-trous passes need besides their uniforms: made once per tracer.
struct AtrousKit {
    layout: wgpu::BindGroupLayout,
    prepare: wgpu::ComputePipeline,
    filter: wgpu::ComputePipeline,
    finish: wgpu::ComputePipeline,
    a: wgpu::Buffer,
    b: wgpu::Buffer,
    guide: wgpu::Buffer,
}

impl AtrousKit {
    fn new(device: &wgpu::Device, pixels: u64) -> Self {
        let rw = |label| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: pixels * 16,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            })
        };
        let (a, b) = (rw("atrous a"), rw("atrous b"));
        let guide = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("atrous guide"),
            size: pixels * 32,
            usage: wgpu::BufferUsages::STORAGE,
            mapped_at_creation: false,
        });
        let layout = buffer_layout(
            device,
            "atrous",
            &[Bind::Uniform, Bind::Read, Bind::Read, Bind::ReadWrite, Bind::ReadWrite, Bind::ReadWrite],
        );
        let module = shader(device, "atrous", ATROUS_WGSL);
        let prepare = compute_pipeline(device, "atrous prepare", &module, &layout, "prepare");
        let filter = compute_pipeline(device, "atrous filter", &module, &layout, "filter_pass");
        let finish = compute_pipeline(device, "atrous finish", &module, &layout, "finish");
        AtrousKit { layout, prepare, filter, finish, a, b, guide }
    }
}

impl<'a> GpuPathTracer<'a> {
    /// Uploads the scene and builds the pipeline.
    pub fn new(
        gpu: &'a GpuDevice,
        scene: &GpuScene,
        camera: &Camera,
        width: u32,
        height: u32,
        settings: GiSettings,
    ) -> Result<Self, GpuError> {
        let err = |reason: String| GpuError::Wgpu { adapter: gpu.summary.name.clone(), reason };
        svo_core::check_size(width, height)?;
        let basis = camera.basis(width, height).map_err(svo_core::RenderError::from)?;
        let device = &gpu.device;
        let pixels = u64::from(width) * u64::from(height);
        let limit = gpu.max_binding().min(device.limits().max_buffer_size);
        if pixels * 32 > limit {
            return Err(err(format!(
                "a {width}x{height} image needs {} bytes of buffers, over the {limit}-byte binding",
                pixels * 32
            )));
        }
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let sky = settings.sky;
        let params = GiParams {
            frame: FrameConstants::new(&basis, &sky, scene.depth),
            sun_radiance: sky.sun_radiance().to_array(),
            sun_cos: SUN_COS,
            pad_a: 0.0,
            seed: fold_seed(settings.seed),
            max_bounces: settings.max_bounces,
            russian_roulette: u32::from(settings.russian_roulette),
            sample_index: 0,
            pad: [0; 3],
        };
        let init = |label, contents: &[u8], usage| {
            device.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: Some(label), contents, usage })
        };
        let params_buf =
            init("gi params", bytemuck::bytes_of(&params), wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST);
        let zeroed = |label, size| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        };
        let accum = zeroed("accumulation", pixels * 16);
        let feats = zeroed("guides", pixels * 32);
        let layout = buffer_layout(device, "gi", &[Bind::Uniform, Bind::Read, Bind::ReadWrite, Bind::ReadWrite]);
        let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("gi"),
            layout: &layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: params_buf.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: scene.materials.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 2, resource: accum.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 3, resource: feats.as_entire_binding() },
            ],
        });
        let module = shader(device, "gi", &gi_body());
        let pipeline = compute_pipeline_of(
            device,
            "gi",
            &module,
            &[&layout, &gpu.cells_layout],
            "main",
            &crate::cell_constants(scene.cell_bindings() > 1),
        );
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(err(e.to_string()));
        }
        Ok(GpuPathTracer {
            gpu,
            params,
            params_buf,
            accum,
            feats,
            bind,
            pipeline,
            cells: scene.cell_group.clone(),
            spp: 0,
            atrous: std::cell::OnceCell::new(),
            tonemap: std::cell::OnceCell::new(),
            basis,
            svgf: None,
        })
    }

    /// Starts over from a new camera (or the same one) and seed, at 0 samples, keeping the
    /// pipeline and buffers: what a viewer does when the view changes.
    pub fn restart(&mut self, camera: &Camera, seed: u64) -> Result<(), GpuError> {
        let basis =
            camera.basis(self.params.frame.width, self.params.frame.height).map_err(svo_core::RenderError::from)?;
        self.params.frame.set_camera(&basis);
        self.basis = basis;
        self.params.seed = fold_seed(seed);
        let mut enc =
            self.gpu.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("gi restart") });
        enc.clear_buffer(&self.accum, 0, None);
        enc.clear_buffer(&self.feats, 0, None);
        self.gpu.queue.submit([enc.finish()]);
        self.spp = 0;
        Ok(())
    }

    /// Samples per pixel so far.
    pub fn spp(&self) -> u32 {
        self.spp
    }

    /// Image width.
    pub fn width(&self) -> u32 {
        self.params.frame.width
    }

    /// Image height.
    pub fn height(&self) -> u32 {
        self.params.frame.height
    }

    /// Queues one more sample per pixel.
    pub fn add_sample(&mut self) {
        self.params.sample_index = self.spp;
        self.gpu.queue.write_buffer(&self.params_buf, 0, bytemuck::bytes_of(&self.params));
        let mut enc = self.gpu.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("gi") });
        {
            let mut pass =
                enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("gi"), timestamp_writes: None });
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, &self.bind, &[]);
            pass.set_bind_group(1, &self.cells, &[]);
            pass.dispatch_workgroups(
                self.params.frame.width.div_ceil(WORKGROUP.0),
                self.params.frame.height.div_ceil(WORKGROUP.1),
                1,
            );
        }
        self.gpu.queue.submit([enc.finish()]);
        // Wait, so that progress and time budgets see real work, not queued work.
        let _ = self.gpu.device.poll(wgpu::PollType::wait_indefinitely());
        self.spp += 1;
    }

    /// The spatiotemporal filter (SVGF) of the image so far, as GPU passes: history from the
    /// previous call's frame where the camera changed (a restart), the tracer's own samples
    /// added up where it did not.
    pub fn svgf(&mut self, p: &svo_core::SvgfParams) -> Result<Vec<Vec3>, GpuError> {
        self.with_svgf(p, |tracer, buf| crate::svgf::radiance_of(tracer, buf))
    }

    /// Runs the spatiotemporal filter (its kit made on the first call) and hands `then` the
    /// buffer holding the result.
    fn with_svgf<R>(
        &mut self,
        p: &svo_core::SvgfParams,
        then: impl FnOnce(&Self, &wgpu::Buffer) -> Result<R, GpuError>,
    ) -> Result<R, GpuError> {
        let pixels = u64::from(self.width()) * u64::from(self.height());
        let mut kit = self.svgf.take().unwrap_or_else(|| crate::svgf::SvgfKit::new(&self.gpu.device, pixels));
        let basis = self.basis;
        let out = kit.run(self, &basis, p).and_then(|buf| then(self, buf));
        self.svgf = Some(kit);
        out
    }

    pub(crate) fn gpu(&self) -> &GpuDevice {
        self.gpu
    }

    pub(crate) fn accum(&self) -> &wgpu::Buffer {
        &self.accum
    }

    pub(crate) fn feats(&self) -> &wgpu::Buffer {
        &self.feats
    }

    pub(crate) fn read(&self, buf: &wgpu::Buffer) -> Result<Vec<[f32; 4]>, GpuError> {
        let device = &self.gpu.device;
        let staging = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("gi readback"),
            size: buf.size(),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut enc = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("gi readback") });
        enc.copy_buffer_to_buffer(buf, 0, &staging, 0, buf.size());
        self.gpu.queue.submit([enc.finish()]);
        Ok(bytemuck::cast_slice::<u8, [f32; 4]>(&self.gpu.read_mapped(&staging)?).to_vec())
    }

    /// The mean radiance per pixel.
    pub fn radiance(&self) -> Result<Vec<Vec3>, GpuError> {
        let k = 1.0 / self.spp.max(1) as f32;
        Ok(self.read(&self.accum)?.iter().map(|a| Vec3::new(a[0], a[1], a[2]) * k).collect())
    }

    /// The guides, averaged, with each pixel's luminance variance.
    pub fn features(&self) -> Result<Features, GpuError> {
        let n = self.spp.max(1) as f32;
        let k = 1.0 / n;
        let acc = self.read(&self.accum)?;
        let f = self.read(&self.feats)?;
        let lum = svo_core::color::luminance;
        Ok(Features {
            albedo: f.chunks_exact(2).map(|p| Vec3::new(p[0][0], p[0][1], p[0][2]) * k).collect(),
            depth: f.chunks_exact(2).map(|p| p[0][3] * k).collect(),
            normal: f.chunks_exact(2).map(|p| Vec3::new(p[1][0], p[1][1], p[1][2]) * k).collect(),
            plane: f.chunks_exact(2).map(|p| p[1][3] * k).collect(),
            variance: acc
                .iter()
                .map(|a| {
                    let m = lum(Vec3::new(a[0], a[1], a[2]) * k);
                    (a[3] * k - m * m).max(0.0) / (n - 1.0).max(1.0)
                })
                .collect(),
            samples: self.spp,
        })
    }

    /// The mean radiance denoised by the à-trous filter, run on the GPU.
    pub fn denoised(&self, p: &AtrousParams) -> Result<Vec<Vec3>, GpuError> {
        let out = self.run_atrous(p)?;
        Ok(self.read(out)?.iter().map(|c| Vec3::new(c[0], c[1], c[2])).collect())
    }

    /// Shows the image in a window as `look` says: the mean radiance, its à-trous filtering or
    /// the spatiotemporal filter, each run on the GPU, then scaled by the exposure and tone
    /// mapped on the GPU as `Frame::from_radiance` does on the CPU, into the window's pixel
    /// buffer, with no readback (only with `screenshot`, of the presented pixels).
    pub fn present_into(
        &mut self,
        target: &mut WindowTarget,
        look: &svo_core::Look,
        screenshot: bool,
    ) -> Result<svo_core::Presented, GpuError> {
        let start = std::time::Instant::now();
        let exposure = look.exposure.exp2();
        let filter_ms = |gpu: &GpuDevice| {
            // Wait for the filter, so that its time is its own.
            let _ = gpu.device.poll(wgpu::PollType::wait_indefinitely());
            start.elapsed().as_secs_f64() * 1e3
        };
        let (screenshot, filter_ms) = match &look.filter {
            svo_core::Shown::Plain => {
                let scale = exposure / self.spp.max(1) as f32;
                (self.tonemap_into(target, &self.accum, scale, screenshot)?, 0.0)
            }
            svo_core::Shown::Atrous(p) => {
                let src = self.run_atrous(p)?;
                let ms = filter_ms(self.gpu);
                (self.tonemap_into(target, src, exposure, screenshot)?, ms)
            }
            svo_core::Shown::Svgf(p) => self.with_svgf(p, |tracer, src| {
                let ms = filter_ms(tracer.gpu);
                Ok((tracer.tonemap_into(target, src, exposure, screenshot)?, ms))
            })?,
        };
        Ok(svo_core::Presented { screenshot, filter_ms })
    }

    /// Tone maps `src` (vec4 radiance per pixel, times `scale`) into the window's pixels and
    /// presents them.
    fn tonemap_into(
        &self,
        target: &mut WindowTarget,
        src: &wgpu::Buffer,
        scale: f32,
        screenshot: bool,
    ) -> Result<Option<Vec<u8>>, GpuError> {
        let device = &self.gpu.device;
        let (w, h) = (self.params.frame.width, self.params.frame.height);
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let kit = self.tonemap.get_or_init(|| TonemapKit::new(device, u64::from(w) * u64::from(h)));
        let uniform = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("tonemap"),
            contents: bytemuck::cast_slice(&[w, h, scale.to_bits(), 0]),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("tonemap"),
            layout: &kit.layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: uniform.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: src.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 2, resource: kit.pixels.as_entire_binding() },
            ],
        });
        let mut enc = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("tonemap") });
        {
            let mut pass =
                enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("tonemap"), timestamp_writes: None });
            pass.set_pipeline(&kit.pipeline);
            pass.set_bind_group(0, &bind, &[]);
            pass.dispatch_workgroups(w.div_ceil(WORKGROUP.0), h.div_ceil(WORKGROUP.1), 1);
        }
        let shot = target.present_pixels(&kit.pixels, enc, screenshot);
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Wgpu { adapter: self.gpu.summary.name.clone(), reason: e.to_string() });
        }
        shot
    }

    /// Runs the à-trous passes on the GPU; returns the buffer holding the result.
    fn run_atrous(&self, p: &AtrousParams) -> Result<&wgpu::Buffer, GpuError> {
        let device = &self.gpu.device;
        let err = |reason: String| GpuError::Wgpu { adapter: self.gpu.summary.name.clone(), reason };
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let (w, h) = (self.params.frame.width, self.params.frame.height);
        let pixels = u64::from(w) * u64::from(h);
        let AtrousKit { layout, prepare, filter, finish, a, b, guide } =
            self.atrous.get_or_init(|| AtrousKit::new(device, pixels));
        let uniform = |step: u32, falloff: f32| AtrousUniform {
            width: w,
            height: h,
            step,
            spp: self.spp.max(1) as f32,
            sigma_color: p.sigma_color,
            sigma_normal: p.sigma_normal,
            sigma_depth: p.sigma_depth,
            sigma_albedo: p.sigma_albedo,
            falloff,
            pad: [0.0; 3],
        };
        // One uniform buffer and bind group per dispatch: prepare, the passes, finish.
        let mut steps = vec![(0u32, 1.0f32)];
        steps.extend((0..p.passes).map(|i| (1u32 << i, (1u32 << i) as f32)));
        steps.push((0, 1.0));
        let mut enc = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("atrous") });
        let mut current_is_a = true;
        for (k, &(step, falloff)) in steps.iter().enumerate() {
            let ubuf = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("atrous params"),
                contents: bytemuck::bytes_of(&uniform(step, falloff)),
                usage: wgpu::BufferUsages::UNIFORM,
            });
            // prepare writes `src` (a); every later dispatch reads the current buffer and writes
            // the other.
            let (src, dst) = if k == 0 || current_is_a { (a, b) } else { (b, a) };
            let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("atrous"),
                layout,
                entries: &[
                    wgpu::BindGroupEntry { binding: 0, resource: ubuf.as_entire_binding() },
                    wgpu::BindGroupEntry { binding: 1, resource: self.accum.as_entire_binding() },
                    wgpu::BindGroupEntry { binding: 2, resource: self.feats.as_entire_binding() },
                    wgpu::BindGroupEntry { binding: 3, resource: src.as_entire_binding() },
                    wgpu::BindGroupEntry { binding: 4, resource: dst.as_entire_binding() },
                    wgpu::BindGroupEntry { binding: 5, resource: guide.as_entire_binding() },
                ],
            });
            let pipe = if k == 0 {
                prepare
            } else if k == steps.len() - 1 {
                finish
            } else {
                filter
            };
            let mut pass =
                enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("atrous"), timestamp_writes: None });
            pass.set_pipeline(pipe);
            pass.set_bind_group(0, &bind, &[]);
            pass.dispatch_workgroups(w.div_ceil(WORKGROUP.0), h.div_ceil(WORKGROUP.1), 1);
            drop(pass);
            if k > 0 {
                current_is_a = !current_is_a;
            }
        }
        self.gpu.queue.submit([enc.finish()]);
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(err(e.to_string()));
        }
        Ok(if current_is_a { a } else { b })
    }
}

/// The tone-mapping pass of [`GpuPathTracer::present_into`]: made once per tracer.
struct TonemapKit {
    layout: wgpu::BindGroupLayout,
    pipeline: wgpu::ComputePipeline,
    /// Packed RGBA8 pixels, as the window blit reads them.
    pixels: wgpu::Buffer,
}

impl TonemapKit {
    fn new(device: &wgpu::Device, pixels: u64) -> Self {
        let layout = buffer_layout(device, "tonemap", &[Bind::Uniform, Bind::Read, Bind::ReadWrite]);
        let module = shader(device, "tonemap", &tonemap_body());
        let pipeline = compute_pipeline(device, "tonemap", &module, &layout, "tonemap");
        let pixels = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("tonemapped pixels"),
            size: pixels * 4,
            usage: wgpu::BufferUsages::STORAGE,
            mapped_at_creation: false,
        });
        TonemapKit { layout, pipeline, pixels }
    }
}

fn tonemap_body() -> String {
    format!("{COMMON_WGSL}\n{TONEMAP_WGSL}")
}

/// The WGSL source of the tone-mapping pass.
pub fn tonemap_shader_source() -> String {
    source(&tonemap_body())
}
