//! The window target: a wgpu surface that shows frames, and reads back what it showed.

use crate::device::{GpuDevice, GpuError};
use bytemuck::{Pod, Zeroable};
use wgpu::util::DeviceExt;

/// The blit shader.
pub const BLIT_WGSL: &str = include_str!("../shaders/blit.wgsl");

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct Blit {
    width: u32,
    height: u32,
    srgb_surface: u32,
    pad: u32,
}

/// A window's surface, configured for a device.
pub struct WindowTarget {
    /// The device it was configured for (frames drawn into it must come from it).
    gpu: GpuDevice,
    surface: wgpu::Surface<'static>,
    config: wgpu::SurfaceConfiguration,
    layout: wgpu::BindGroupLayout,
    pipeline: wgpu::RenderPipeline,
    copy_src: bool,
    /// The text over each frame.
    overlay: OverlayKit,
}

/// The text over each frame (none when empty), its layout, and egui's renderer for it (made
/// with the first text).
#[derive(Default)]
struct OverlayKit {
    lines: Vec<String>,
    pixels_per_point: f32,
    drawn: Option<(svo_core::overlay::Overlay, egui_wgpu::Renderer)>,
}

impl WindowTarget {
    /// Makes a surface for `window` (anything wgpu can draw into: a winit window in an `Arc`).
    pub fn new(
        gpu: &GpuDevice,
        window: impl Into<wgpu::SurfaceTarget<'static>>,
        width: u32,
        height: u32,
    ) -> Result<Self, GpuError> {
        let err = |reason: String| GpuError::Wgpu { adapter: gpu.summary.name.clone(), reason };
        let surface =
            gpu.instance.create_surface(window).map_err(|e| err(format!("cannot make a window surface: {e}")))?;
        if !gpu.adapter.is_surface_supported(&surface) {
            return Err(err("the adapter cannot present to this window".into()));
        }
        let caps = surface.get_capabilities(&gpu.adapter);
        // Prefer a plain 8-bit format: the frames are already sRGB bytes.
        let format = caps
            .formats
            .iter()
            .copied()
            .find(|f| matches!(f, wgpu::TextureFormat::Bgra8Unorm | wgpu::TextureFormat::Rgba8Unorm))
            .or(caps.formats.first().copied())
            .ok_or_else(|| err("the window surface offers no format".into()))?;
        let copy_src = caps.usages.contains(wgpu::TextureUsages::COPY_SRC);
        let mut config = surface
            .get_default_config(&gpu.adapter, width.max(1), height.max(1))
            .ok_or_else(|| err("the window surface cannot be configured".into()))?;
        config.format = format;
        if copy_src {
            config.usage |= wgpu::TextureUsages::COPY_SRC;
        }
        config.present_mode = wgpu::PresentMode::AutoVsync;
        surface.configure(&gpu.device, &config);
        let device = &gpu.device;
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("blit"),
            source: wgpu::ShaderSource::Wgsl(format!("{}\n{BLIT_WGSL}", crate::CONTRACT_WGSL).into()),
        });
        let entry = |binding, ty| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::FRAGMENT,
            ty: wgpu::BindingType::Buffer { ty, has_dynamic_offset: false, min_binding_size: None },
            count: None,
        };
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("blit"),
            entries: &[
                entry(0, wgpu::BufferBindingType::Uniform),
                entry(1, wgpu::BufferBindingType::Storage { read_only: true }),
            ],
        });
        let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("blit"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("blit"),
            layout: Some(&pl),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("fs"),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::ColorTargetState { format, blend: None, write_mask: wgpu::ColorWrites::ALL })],
            }),
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: None,
            multisample: wgpu::MultisampleState::default(),
            multiview_mask: None,
            cache: None,
        });
        Ok(WindowTarget {
            gpu: gpu.clone(),
            surface,
            config,
            layout,
            pipeline,
            copy_src,
            overlay: OverlayKit { pixels_per_point: 1.0, ..Default::default() },
        })
    }

    /// The surface's size.
    pub fn size(&self) -> (u32, u32) {
        (self.config.width, self.config.height)
    }

    /// Follows a window resize.
    pub fn resize(&mut self, width: u32, height: u32) {
        if width > 0 && height > 0 {
            self.config.width = width;
            self.config.height = height;
            self.surface.configure(&self.gpu.device, &self.config);
        }
    }

    /// Shows an RGB8 frame of the surface's size (packed and uploaded first: frames made on
    /// the CPU). With `screenshot`, returns the RGB8 pixels read back from the surface texture
    /// that was presented.
    pub fn present(&mut self, rgb: &[u8], screenshot: bool) -> Result<Option<Vec<u8>>, GpuError> {
        let gpu = &self.gpu;
        let err = |reason: String| GpuError::Wgpu { adapter: gpu.summary.name.clone(), reason };
        let (w, h) = self.size();
        if rgb.len() != (w * h * 3) as usize {
            return Err(err(format!("a frame of {} bytes for a {w}x{h} surface", rgb.len())));
        }
        let packed: Vec<u32> =
            rgb.chunks_exact(3).map(|p| u32::from(p[0]) | u32::from(p[1]) << 8 | u32::from(p[2]) << 16).collect();
        let pixels = gpu.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("frame"),
            contents: bytemuck::cast_slice(&packed),
            usage: wgpu::BufferUsages::STORAGE,
        });
        let enc = gpu.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("present") });
        self.present_pixels(&pixels, enc, screenshot)
    }

    /// Shows a GPU buffer of packed RGBA8 pixels of the surface's size (as the render pass
    /// writes them), blitting it in `enc` after whatever `enc` already holds, then submitting and
    /// presenting: a frame rendered on the GPU never leaves it. With `screenshot`, returns the
    /// presented pixels.
    pub fn present_pixels(
        &mut self,
        pixels: &wgpu::Buffer,
        mut enc: wgpu::CommandEncoder,
        screenshot: bool,
    ) -> Result<Option<Vec<u8>>, GpuError> {
        let gpu = &self.gpu;
        let err = |reason: String| GpuError::Wgpu { adapter: gpu.summary.name.clone(), reason };
        let (w, h) = self.size();
        if pixels.size() < u64::from(w) * u64::from(h) * 4 {
            return Err(err(format!("a frame of {} bytes for a {w}x{h} surface", pixels.size())));
        }
        let frame = match self.surface.get_current_texture() {
            wgpu::CurrentSurfaceTexture::Success(t) | wgpu::CurrentSurfaceTexture::Suboptimal(t) => t,
            wgpu::CurrentSurfaceTexture::Outdated | wgpu::CurrentSurfaceTexture::Lost => {
                self.surface.configure(&gpu.device, &self.config);
                return Ok(None);
            }
            other => return Err(err(format!("cannot get the window's next frame: {other:?}"))),
        };
        let device = &gpu.device;
        let srgb_surface = u32::from(self.config.format.is_srgb());
        let uniform = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("blit"),
            contents: bytemuck::bytes_of(&Blit { width: w, height: h, srgb_surface, pad: 0 }),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let bind = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("blit"),
            layout: &self.layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: uniform.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: pixels.as_entire_binding() },
            ],
        });
        let view = frame.texture.create_view(&wgpu::TextureViewDescriptor::default());
        {
            let mut pass = colour_pass(&mut enc, &view, "blit", wgpu::LoadOp::Clear(wgpu::Color::BLACK));
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, &bind, &[]);
            pass.draw(0..3, 0..1);
        }
        let row = (w * 4).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let readback = (screenshot && self.copy_src).then(|| {
            let buf = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("screenshot"),
                size: u64::from(row) * u64::from(h),
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            enc.copy_texture_to_buffer(
                wgpu::TexelCopyTextureInfo {
                    texture: &frame.texture,
                    mip_level: 0,
                    origin: wgpu::Origin3d::ZERO,
                    aspect: wgpu::TextureAspect::All,
                },
                wgpu::TexelCopyBufferInfo {
                    buffer: &buf,
                    layout: wgpu::TexelCopyBufferLayout {
                        offset: 0,
                        bytes_per_row: Some(row),
                        rows_per_image: Some(h),
                    },
                },
                wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 },
            );
            buf
        });
        // The overlay goes on after the screenshot's copy: screenshots are of the frame.
        let mut buffers = self.overlay.draw(gpu, self.config.format, (w, h), &mut enc, &view);
        buffers.push(enc.finish());
        gpu.queue.submit(buffers);
        let shot = match readback {
            None if screenshot => return Err(err("this surface cannot be read back (no COPY_SRC)".into())),
            None => None,
            Some(buf) => {
                let data = gpu.read_mapped(&buf)?;
                let bgra =
                    matches!(self.config.format, wgpu::TextureFormat::Bgra8Unorm | wgpu::TextureFormat::Bgra8UnormSrgb);
                let mut out = Vec::with_capacity((w * h * 3) as usize);
                for y in 0..h as usize {
                    for p in data[y * row as usize..][..w as usize * 4].chunks_exact(4) {
                        if bgra {
                            out.extend_from_slice(&[p[2], p[1], p[0]]);
                        } else {
                            out.extend_from_slice(&p[..3]);
                        }
                    }
                }
                Some(out)
            }
        };
        gpu.queue.present(frame);
        Ok(shot)
    }
}

impl OverlayKit {
    /// Records the text (if any) over `view`, a `w x h` surface texture of `format`, in `enc`;
    /// returns the command buffers egui's renderer needs submitted first.
    fn draw(
        &mut self,
        gpu: &GpuDevice,
        format: wgpu::TextureFormat,
        (w, h): (u32, u32),
        enc: &mut wgpu::CommandEncoder,
        view: &wgpu::TextureView,
    ) -> Vec<wgpu::CommandBuffer> {
        if self.lines.is_empty() {
            return Vec::new();
        }
        let (device, queue) = (&gpu.device, &gpu.queue);
        let (layout, renderer) = self.drawn.get_or_insert_with(|| {
            (svo_core::overlay::Overlay::new(), egui_wgpu::Renderer::new(device, format, Default::default()))
        });
        let painted = layout.paint(&self.lines, (w, h), self.pixels_per_point);
        for (id, deltas) in &painted.textures.set {
            for delta in deltas {
                renderer.update_texture(device, queue, *id, delta);
            }
        }
        let screen = egui_wgpu::ScreenDescriptor { size_in_pixels: [w, h], pixels_per_point: painted.pixels_per_point };
        let buffers = renderer.update_buffers(device, queue, enc, &painted.primitives, &screen);
        {
            let pass = colour_pass(enc, view, "overlay", wgpu::LoadOp::Load);
            renderer.render(&mut pass.forget_lifetime(), &painted.primitives, &screen);
        }
        for id in &painted.textures.free {
            renderer.free_texture(id);
        }
        buffers
    }
}

/// A render pass drawing into `view` alone, its colour first loaded as `load`.
fn colour_pass<'e>(
    enc: &'e mut wgpu::CommandEncoder,
    view: &wgpu::TextureView,
    label: &str,
    load: wgpu::LoadOp<wgpu::Color>,
) -> wgpu::RenderPass<'e> {
    enc.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: Some(label),
        color_attachments: &[Some(wgpu::RenderPassColorAttachment {
            view,
            depth_slice: None,
            resolve_target: None,
            ops: wgpu::Operations { load, store: wgpu::StoreOp::Store },
        })],
        depth_stencil_attachment: None,
        timestamp_writes: None,
        occlusion_query_set: None,
        multiview_mask: None,
    })
}

impl svo_core::Screen for WindowTarget {
    fn size(&self) -> (u32, u32) {
        WindowTarget::size(self)
    }

    fn resize(&mut self, width: u32, height: u32) {
        WindowTarget::resize(self, width, height);
    }

    fn show(&mut self, rgb: &[u8], screenshot: bool) -> Result<Option<Vec<u8>>, svo_core::BackendError> {
        Ok(self.present(rgb, screenshot)?)
    }

    fn set_overlay(&mut self, lines: &[String], pixels_per_point: f32) {
        self.overlay.lines = lines.to_vec();
        self.overlay.pixels_per_point = pixels_per_point;
    }

    fn as_any_mut(&mut self) -> &mut dyn std::any::Any {
        self
    }
}
