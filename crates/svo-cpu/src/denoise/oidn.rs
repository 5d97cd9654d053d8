//! Intel Open Image Denoise (the denoiser the design used), fed the same albedo and normal
//! guides as the à-trous filter. Built only with the cargo feature `oidn`.

use super::DenoiseError;
use glam::Vec3;
use svo_core::Features;

/// Denoises HDR radiance with OIDN's ray-tracing filter on the CPU device.
pub fn denoise(radiance: &[Vec3], f: &Features, width: u32, height: u32) -> Result<Vec<Vec3>, DenoiseError> {
    let err = |e: oidn::Error| DenoiseError::Oidn(format!("{e:?}"));
    let flat = |v: &[Vec3]| v.iter().flat_map(|c| c.to_array()).collect::<Vec<f32>>();
    let color = flat(radiance);
    let albedo = flat(&f.albedo);
    // OIDN wants normals in [-1, 1] and zero where there is no surface, as the tracer gives.
    let normal = flat(&f.normal);
    let mut output = vec![0f32; color.len()];
    let device = oidn::Device::cpu().map_err(err)?;
    oidn::RayTracing::try_new(&device)
        .map_err(err)?
        .hdr(true)
        .srgb(false)
        .image_dimensions(width as usize, height as usize)
        .albedo_normal(&albedo, &normal)
        .filter(&color, &mut output)
        .map_err(err)?;
    device.get_error().map_err(err)?;
    Ok(output.chunks_exact(3).map(|c| Vec3::new(c[0], c[1], c[2])).collect())
}
