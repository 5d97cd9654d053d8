//! What the GPU test files share.

use svo_gpu::GpuDevice;

/// The default adapter, or `None` (with a message) where there is none; under CI (`CI` set),
/// which installs lavapipe, a missing adapter fails the test.
pub fn gpu_device() -> Option<GpuDevice> {
    match GpuDevice::open(None) {
        Ok(d) => {
            eprintln!("GPU tests on {}", d.summary.label());
            Some(d)
        }
        Err(e) if std::env::var_os("CI").is_some() => panic!("CI needs a GPU adapter (lavapipe): {e}"),
        Err(e) => {
            eprintln!("skipping GPU test: {e}");
            None
        }
    }
}
