//! The spatiotemporal variance-guided filter on the GPU (`shaders/svgf.wgsl`): the algorithm of
//! `svo-cpu`'s `denoise::Svgf`, pass for pass, on a [`GpuPathTracer`]'s buffers, with its history
//! kept on the device from frame to frame.

use crate::device::GpuError;
use crate::gi::GpuPathTracer;
use crate::{Bind, SVGF_WGSL, WORKGROUP, buffer_layout, compute_pipeline, shader};
use bytemuck::{Pod, Zeroable};
use glam::Vec3;
use svo_core::SvgfParams;
use svo_core::contract::FrameConstants;
use svo_scene::CameraBasis;
use wgpu::util::DeviceExt;

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct SvgfUniform {
    width: u32,
    height: u32,
    step: u32,
    spp: f32,
    cap: f32,
    min_history: f32,
    sigma_color: f32,
    sigma_normal: f32,
    sigma_depth: f32,
    pad: [f32; 3],
    /// This frame's camera and the last one's, as the generated contract lays them out.
    cur: FrameConstants,
    prev: FrameConstants,
}
const _: () = assert!(std::mem::size_of::<SvgfUniform>() == 48 + 2 * 128);

/// The contract's camera fields for `basis` (the rest, sky and depth, unused here).
fn camera(basis: &CameraBasis) -> FrameConstants {
    let mut f = FrameConstants::zeroed();
    f.set_camera(basis);
    f
}

/// The filter's pipelines, buffers and history for one tracer.
pub(crate) struct SvgfKit {
    layout: wgpu::BindGroupLayout,
    reproject: wgpu::ComputePipeline,
    integrate: wgpu::ComputePipeline,
    variance: wgpu::ComputePipeline,
    filter: wgpu::ComputePipeline,
    finish: wgpu::ComputePipeline,
    /// The integrated frames, this one's and the last one's: `integrated[now]` is written,
    /// the other one read as history; they trade places each frame.
    integrated: [wgpu::Buffer; 2],
    now: usize,
    base: wgpu::Buffer,
    a: wgpu::Buffer,
    b: wgpu::Buffer,
    /// The camera and sample count of the last filtered frame, when there was one.
    last: Option<(CameraBasis, u32)>,
}

impl SvgfKit {
    pub(crate) fn new(device: &wgpu::Device, pixels: u64) -> Self {
        let buf = |label, vec4s: u64| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: pixels * 16 * vec4s,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        };
        let layout = buffer_layout(
            device,
            "svgf",
            &[
                Bind::Uniform,
                Bind::Read,
                Bind::Read,
                Bind::ReadWrite,
                Bind::ReadWrite,
                Bind::ReadWrite,
                Bind::ReadWrite,
                Bind::ReadWrite,
            ],
        );
        let module = shader(device, "svgf", SVGF_WGSL);
        let pipe = |entry| compute_pipeline(device, "svgf", &module, &layout, entry);
        SvgfKit {
            reproject: pipe("reproject"),
            integrate: pipe("integrate"),
            variance: pipe("variance"),
            filter: pipe("filter_pass"),
            finish: pipe("finish"),
            layout,
            integrated: [buf("svgf integrated 0", 3), buf("svgf integrated 1", 3)],
            now: 0,
            base: buf("svgf reprojected history", 2),
            a: buf("svgf a", 1),
            b: buf("svgf b", 1),
            last: None,
        }
    }

    /// Filters the tracer's image at camera `basis`; returns the buffer holding the result
    /// (linear radiance, one vec4 a pixel).
    pub(crate) fn run(
        &mut self,
        tracer: &GpuPathTracer<'_>,
        basis: &CameraBasis,
        p: &SvgfParams,
    ) -> Result<&wgpu::Buffer, GpuError> {
        let gpu = tracer.gpu();
        let device = &gpu.device;
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let (w, h) = (tracer.width(), tracer.height());
        let spp = tracer.spp();
        let restarted = self.last.is_none_or(|(b, s)| spp <= s || b != *basis);
        let cap = (1.0 / p.alpha.clamp(1e-3, 1.0) - 1.0).max(0.0);
        let prev = self.last.map_or(*basis, |(b, _)| b);
        let uniform = |step: u32| SvgfUniform {
            width: w,
            height: h,
            step,
            spp: spp.max(1) as f32,
            cap,
            min_history: p.min_history,
            sigma_color: p.atrous.sigma_color,
            sigma_normal: p.atrous.sigma_normal,
            sigma_depth: p.atrous.sigma_depth,
            pad: [0.0; 3],
            cur: camera(basis),
            prev: camera(&prev),
        };
        let bind = |step: u32, swapped: bool| {
            let ubuf = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("svgf params"),
                contents: bytemuck::bytes_of(&uniform(step)),
                usage: wgpu::BufferUsages::UNIFORM,
            });
            let (a, b) = if swapped { (&self.b, &self.a) } else { (&self.a, &self.b) };
            let (hist, now) = (&self.integrated[1 - self.now], &self.integrated[self.now]);
            let buffers = [tracer.accum(), tracer.feats(), hist, &self.base, now, a, b];
            let mut entries = vec![wgpu::BindGroupEntry { binding: 0, resource: ubuf.as_entire_binding() }];
            for (k, buf) in buffers.iter().enumerate() {
                entries.push(wgpu::BindGroupEntry { binding: k as u32 + 1, resource: buf.as_entire_binding() });
            }
            device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("svgf"),
                layout: &self.layout,
                entries: &entries,
            })
        };
        let mut enc = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("svgf") });
        let dispatch = |enc: &mut wgpu::CommandEncoder, pipe: &wgpu::ComputePipeline, group: &wgpu::BindGroup| {
            let mut pass =
                enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("svgf"), timestamp_writes: None });
            pass.set_pipeline(pipe);
            pass.set_bind_group(0, group, &[]);
            pass.dispatch_workgroups(w.div_ceil(WORKGROUP.0), h.div_ceil(WORKGROUP.1), 1);
        };
        if restarted {
            match self.last {
                Some(_) => dispatch(&mut enc, &self.reproject, &bind(0, false)),
                None => enc.clear_buffer(&self.base, 0, None),
            }
        }
        let plain = bind(0, false);
        dispatch(&mut enc, &self.integrate, &plain);
        dispatch(&mut enc, &self.variance, &plain);
        // Pass k reads `a` and writes `b`: bindings swapped every other pass.
        let passes = p.atrous.passes.min(5);
        for k in 0..passes {
            dispatch(&mut enc, &self.filter, &bind(1 << k, k % 2 == 1));
        }
        // The last output is in the second buffer after an odd number of passes.
        let last_in_b = passes % 2 == 1;
        dispatch(&mut enc, &self.finish, &bind(0, last_in_b));
        gpu.queue.submit([enc.finish()]);
        self.now = 1 - self.now;
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Wgpu { adapter: gpu.summary.name.clone(), reason: e.to_string() });
        }
        self.last = Some((*basis, spp));
        // finish wrote the other buffer than the one it read.
        Ok(if last_in_b { &self.a } else { &self.b })
    }
}

/// Reads a result buffer of `run` as radiance.
pub(crate) fn radiance_of(tracer: &GpuPathTracer<'_>, buf: &wgpu::Buffer) -> Result<Vec<Vec3>, GpuError> {
    Ok(tracer.read(buf)?.iter().map(|c| Vec3::new(c[0], c[1], c[2])).collect())
}
