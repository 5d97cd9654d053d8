//! The viewer's on-screen overlay: a few lines of text (frame time, samples, mode, adapter)
//! in a panel at the top left, laid out by egui once for both screens. The GPU screen draws the
//! triangles with `egui-wgpu`; the CPU screen with [`Overlay::draw_rgb`], a small rasterizer of
//! egui's textured triangles into its 8-bit frame.

use egui::epaint::textures::TexturesDelta;
use egui::epaint::{ClippedPrimitive, Color32, ImageData, Primitive, TextureId};
use std::collections::HashMap;

/// The overlay of one frame, tessellated: what a screen draws over the image.
pub struct Painted {
    /// egui's triangles, in points.
    pub primitives: Vec<ClippedPrimitive>,
    /// Textures to upload before drawing (the font atlas the first time) and to free after.
    pub textures: TexturesDelta,
    /// Pixels per point the triangles were made for.
    pub pixels_per_point: f32,
}

/// Lays the overlay out, and keeps the textures the CPU rasterizer samples.
pub struct Overlay {
    ctx: egui::Context,
    /// The textures egui has handed out so far, for [`Overlay::draw_rgb`]: size and RGBA
    /// (premultiplied, gamma-space), as egui's own renderers keep them.
    textures: HashMap<TextureId, ([usize; 2], Vec<Color32>)>,
}

impl Default for Overlay {
    fn default() -> Self {
        Self::new()
    }
}

impl Overlay {
    /// An overlay with egui's default (dark) style.
    pub fn new() -> Self {
        Overlay { ctx: egui::Context::default(), textures: HashMap::new() }
    }

    /// The panel of `lines` for a screen of `width x height` pixels at `pixels_per_point`
    /// (the window's scale factor), tessellated.
    pub fn paint(&self, lines: &[String], (width, height): (u32, u32), pixels_per_point: f32) -> Painted {
        let ppp = if pixels_per_point.is_finite() && pixels_per_point > 0.0 { pixels_per_point } else { 1.0 };
        self.ctx.set_pixels_per_point(ppp);
        let size = egui::vec2(width as f32, height as f32) / ppp;
        let input = egui::RawInput {
            screen_rect: Some(egui::Rect::from_min_size(egui::Pos2::ZERO, size)),
            ..Default::default()
        };
        let out = self.ctx.run_ui(input, |ui| {
            // In the root ui, not an Area: an Area's first frame is an invisible sizing pass.
            egui::Frame::popup(ui.style()).outer_margin(8.0).show(ui, |ui| {
                for line in lines {
                    ui.label(egui::RichText::new(line).monospace());
                }
            });
        });
        Painted {
            primitives: self.ctx.tessellate(out.shapes, out.pixels_per_point),
            textures: out.textures_delta,
            pixels_per_point: out.pixels_per_point,
        }
    }

    /// Draws `painted` over an RGB8 frame of `width x height` (row-major, top row first),
    /// blending egui's premultiplied colours in gamma space as its GPU renderer does on a
    /// plain 8-bit target. Texels are sampled at the nearest one (the font atlas is drawn 1:1).
    pub fn draw_rgb(&mut self, painted: &Painted, rgb: &mut [u8], width: u32, height: u32) {
        let (w, h) = (width as usize, height as usize);
        assert_eq!(rgb.len(), w * h * 3, "an RGB8 frame of {width}x{height}");
        for (id, deltas) in &painted.textures.set {
            for delta in deltas {
                let ImageData::Color(image) = &delta.image;
                match delta.pos {
                    None => {
                        self.textures.insert(*id, (image.size, image.pixels.clone()));
                    }
                    Some([x0, y0]) => {
                        let Some((size, texels)) = self.textures.get_mut(id) else { continue };
                        for y in 0..image.size[1] {
                            for x in 0..image.size[0] {
                                let (tx, ty) = (x0 + x, y0 + y);
                                if tx < size[0] && ty < size[1] {
                                    texels[ty * size[0] + tx] = image.pixels[y * image.size[0] + x];
                                }
                            }
                        }
                    }
                }
            }
        }
        let ppp = painted.pixels_per_point;
        for clipped in &painted.primitives {
            let Primitive::Mesh(mesh) = &clipped.primitive else { continue };
            let Some((tsize, texels)) = self.textures.get(&mesh.texture_id) else { continue };
            let clip = clipped.clip_rect;
            let (cx0, cy0) = ((clip.min.x * ppp).max(0.0), (clip.min.y * ppp).max(0.0));
            let (cx1, cy1) = ((clip.max.x * ppp).min(w as f32), (clip.max.y * ppp).min(h as f32));
            for tri in mesh.indices.chunks_exact(3) {
                let v = [0, 1, 2].map(|k| &mesh.vertices[tri[k] as usize]);
                let p = v.map(|v| (v.pos.x * ppp, v.pos.y * ppp));
                let area = (p[1].0 - p[0].0) * (p[2].1 - p[0].1) - (p[2].0 - p[0].0) * (p[1].1 - p[0].1);
                if area.abs() < 1e-12 {
                    continue;
                }
                let xs = p.map(|q| q.0);
                let ys = p.map(|q| q.1);
                let x0 = xs.iter().copied().fold(f32::MAX, f32::min).max(cx0).floor() as usize;
                let x1 = xs.iter().copied().fold(f32::MIN, f32::max).min(cx1).ceil() as usize;
                let y0 = ys.iter().copied().fold(f32::MAX, f32::min).max(cy0).floor() as usize;
                let y1 = ys.iter().copied().fold(f32::MIN, f32::max).min(cy1).ceil() as usize;
                for y in y0..y1.min(h) {
                    for x in x0..x1.min(w) {
                        // Barycentric weights of the pixel centre.
                        let (px, py) = (x as f32 + 0.5, y as f32 + 0.5);
                        let edge = |a: (f32, f32), b: (f32, f32)| (b.0 - a.0) * (py - a.1) - (px - a.0) * (b.1 - a.1);
                        let l0 = edge(p[1], p[2]) / area;
                        let l1 = edge(p[2], p[0]) / area;
                        let l2 = 1.0 - l0 - l1;
                        if l0 < 0.0 || l1 < 0.0 || l2 < 0.0 {
                            continue;
                        }
                        let (u, t) = (
                            l0 * v[0].uv.x + l1 * v[1].uv.x + l2 * v[2].uv.x,
                            l0 * v[0].uv.y + l1 * v[1].uv.y + l2 * v[2].uv.y,
                        );
                        let tx = ((u * tsize[0] as f32) as usize).min(tsize[0] - 1);
                        let ty = ((t * tsize[1] as f32) as usize).min(tsize[1] - 1);
                        let tex = texels[ty * tsize[0] + tx].to_array().map(|c| f32::from(c) / 255.0);
                        let col = [0, 1, 2, 3].map(|c| {
                            let vc = |k: usize| f32::from(v[k].color.to_array()[c]) / 255.0;
                            (l0 * vc(0) + l1 * vc(1) + l2 * vc(2)) * tex[c]
                        });
                        let at = (y * w + x) * 3;
                        for c in 0..3 {
                            let dst = f32::from(rgb[at + c]) / 255.0;
                            rgb[at + c] = ((col[c] + dst * (1.0 - col[3])).clamp(0.0, 1.0) * 255.0 + 0.5) as u8;
                        }
                    }
                }
            }
        }
        for id in &painted.textures.free {
            self.textures.remove(id);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_is_drawn_in_a_panel_at_the_top_left() {
        let (w, h) = (320u32, 180u32);
        let mut overlay = Overlay::new();
        let lines = vec!["trace 12.5 ms".to_string(), "filter 3.1 ms".to_string()];
        let painted = overlay.paint(&lines, (w, h), 1.0);
        assert!(!painted.textures.set.is_empty(), "the first frame hands out the font atlas");
        let mut rgb = vec![255u8; (w * h * 3) as usize];
        overlay.draw_rgb(&painted, &mut rgb, w, h);
        let changed = |rgb: &[u8], x0: u32, x1: u32, y0: u32, y1: u32| -> Vec<(u32, u32)> {
            let mut v = Vec::new();
            for y in y0..y1 {
                for x in x0..x1 {
                    let at = ((y * w + x) * 3) as usize;
                    if rgb[at..at + 3] != [255, 255, 255] {
                        v.push((x, y));
                    }
                }
            }
            v
        };
        let panel = changed(&rgb, 0, w / 2, 0, h / 3).len();
        assert!(panel > 2000, "a dark panel at the top left ({panel} pixels)");
        assert_eq!(changed(&rgb, w / 2, w, 0, h).len() + changed(&rgb, 0, w, h / 2, h).len(), 0, "nothing elsewhere");
        // The text shows: inside the panel, pixels of more than one shade.
        let mut shades: Vec<u8> =
            changed(&rgb, 0, w / 2, 0, h / 3).into_iter().map(|(x, y)| rgb[((y * w + x) * 3) as usize]).collect();
        shades.sort_unstable();
        shades.dedup();
        assert!(shades.len() > 8, "glyphs anti-aliased over the panel ({} shades)", shades.len());

        // The next frame reuses the atlas egui handed out, and draws the same pixels.
        let again = overlay.paint(&lines, (w, h), 1.0);
        let mut rgb2 = vec![255u8; (w * h * 3) as usize];
        overlay.draw_rgb(&again, &mut rgb2, w, h);
        assert_eq!(rgb, rgb2);
        // Other text, other pixels.
        let other = overlay.paint(&["present 1.0 ms".to_string()], (w, h), 1.0);
        let mut rgb3 = vec![255u8; (w * h * 3) as usize];
        overlay.draw_rgb(&other, &mut rgb3, w, h);
        assert_ne!(rgb, rgb3);
    }
}
