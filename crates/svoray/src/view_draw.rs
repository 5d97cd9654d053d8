//! The viewer's screens: the window surface a chosen backend draws into. The GPU renderer gets
//! a wgpu surface of its own device (`svo_gpu::WindowTarget`: frames rendered or tone mapped
//! into it on the GPU and blitted, never read back); the CPU renderer a `softbuffer` surface
//! that its 8-bit frames are copied into. Everything else the viewer does goes through
//! `svo_core`'s `Backend`, `Uploaded`, `Progressive` and `Screen` traits.

use crate::backend::Chosen;
use anyhow::{Result, anyhow};
use std::sync::Arc;
use svo_core::{BackendError, Screen};
use svo_gpu::WindowTarget;
use winit::window::Window;

/// Opens the screen the chosen backend draws into, on `window`.
pub fn open_screen(chosen: &Chosen, window: Arc<Window>) -> Result<Box<dyn Screen>> {
    let size = window.inner_size();
    Ok(match chosen {
        Chosen::Gpu(renderer) => Box::new(WindowTarget::new(renderer.device(), window, size.width, size.height)?),
        Chosen::Cpu(_) => Box::new(SoftScreen::new(window)?),
    })
}

/// A window's pixels on the CPU.
struct SoftScreen {
    surface: softbuffer::Surface<Arc<Window>, Arc<Window>>,
    size: (u32, u32),
    /// The overlay's layout and the text it shows (none when empty).
    overlay: svo_core::overlay::Overlay,
    lines: Vec<String>,
    pixels_per_point: f32,
}

impl SoftScreen {
    fn new(window: Arc<Window>) -> Result<Self> {
        let size = window.inner_size();
        let context = softbuffer::Context::new(window.clone())
            .map_err(|e| anyhow!("cannot draw into the window on the CPU: {e}"))?;
        let surface = softbuffer::Surface::new(&context, window)
            .map_err(|e| anyhow!("cannot draw into the window on the CPU: {e}"))?;
        Ok(SoftScreen {
            surface,
            size: (size.width.max(1), size.height.max(1)),
            overlay: svo_core::overlay::Overlay::new(),
            lines: Vec::new(),
            pixels_per_point: 1.0,
        })
    }
}

impl Screen for SoftScreen {
    fn size(&self) -> (u32, u32) {
        self.size
    }

    fn resize(&mut self, width: u32, height: u32) {
        if width > 0 && height > 0 {
            self.size = (width, height);
        }
    }

    fn show(&mut self, rgb: &[u8], screenshot: bool) -> Result<Option<Vec<u8>>, BackendError> {
        let (w, h) = self.size;
        if rgb.len() != w as usize * h as usize * 3 {
            return Err(format!("a frame of {} bytes for a {w}x{h} window", rgb.len()).into());
        }
        let (nw, nh) = (
            std::num::NonZeroU32::new(w).expect("sizes are at least 1"),
            std::num::NonZeroU32::new(h).expect("sizes are at least 1"),
        );
        self.surface.resize(nw, nh).map_err(|e| format!("cannot resize the window's pixels: {e}"))?;
        let mut buffer = self.surface.buffer_mut().map_err(|e| format!("cannot draw into the window: {e}"))?;
        let with_overlay;
        let shown = if self.lines.is_empty() {
            rgb
        } else {
            let painted = self.overlay.paint(&self.lines, (w, h), self.pixels_per_point);
            let mut frame = rgb.to_vec();
            self.overlay.draw_rgb(&painted, &mut frame, w, h);
            with_overlay = frame;
            &with_overlay
        };
        for (dst, p) in buffer.iter_mut().zip(shown.chunks_exact(3)) {
            *dst = u32::from(p[0]) << 16 | u32::from(p[1]) << 8 | u32::from(p[2]);
        }
        buffer.present().map_err(|e| format!("cannot show the frame: {e}"))?;
        // What was shown is exactly these pixels, under the overlay.
        Ok(screenshot.then(|| rgb.to_vec()))
    }

    fn set_overlay(&mut self, lines: &[String], pixels_per_point: f32) {
        self.lines = lines.to_vec();
        self.pixels_per_point = pixels_per_point;
    }

    fn as_any_mut(&mut self) -> &mut dyn std::any::Any {
        self
    }
}
