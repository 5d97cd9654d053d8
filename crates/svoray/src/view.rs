//! `svoray view`: the interactive viewer. A winit window shows the GPU renderer's frames; the
//! camera flies (WASD, Q/E, right-drag to look, scroll for speed) or orbits (left-drag, scroll
//! to zoom); keys switch modes, toggle denoising, reset accumulation, save screenshots and print
//! the camera as `svoray render` flags. `--frames N --screenshot out.png` renders N frames and
//! exits, for tests; `--spin DEG` turns the orbit every frame.
//!
//! `gi` shows the spatiotemporal filter (SVGF, `svo_cpu::denoise::Svgf`) by default: one
//! sample a frame while the camera moves, history reprojected from frame to frame; the tracer
//! keeps accumulating while it stays, and the filtered image tends to the accumulated one. `T`
//! toggles it, `N` toggles à-trous (without it), `-` and `=` change the exposure, `[` and `]`
//! turn the sun. `C` switches the cone filter of `vct` and `vct-indirect` (nearest, smooth).
//! The title shows the frame time split into trace, filter and present.

use crate::backend::Chosen;
use crate::cli::ViewArgs;
use crate::config::Config;
use anyhow::{Context, Result};
use glam::Vec3;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;
use svo_core::{
    AtrousParams, Backend, Denoiser, Frame, GiSettings, Look, Progressive, RenderOptions, Screen, Shown, SvgfParams,
    Technique, Uploaded,
};
use svo_core::{Mode, Sky};
use svo_scene::{Camera, Orbit, Scene, SceneSpec};
use winit::application::ApplicationHandler;
use winit::dpi::PhysicalSize;
use winit::event::{ElementState, MouseButton, MouseScrollDelta, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::keyboard::{KeyCode, PhysicalKey};
use winit::window::{Window, WindowId};

/// The camera: orbiting the scene's centre (as `svoray render`'s orbit flags), or flying.
#[derive(Clone, Copy, Debug)]
struct CameraState {
    orbit: bool,
    extent: glam::UVec3,
    yaw: f32,
    pitch: f32,
    dist: f32,
    eye: Vec3,
    speed: f32,
    fov: f32,
}

impl CameraState {
    fn new(scene: &Scene, o: Orbit, fov: f32) -> Self {
        let cam = Camera::orbit(scene.extent, o);
        CameraState {
            orbit: true,
            extent: scene.extent,
            yaw: o.yaw_deg,
            pitch: o.pitch_deg,
            dist: o.dist,
            eye: cam.eye,
            speed: scene.extent.max_element() as f32 * 0.5,
            fov,
        }
    }

    /// Unit direction from the eye towards where it looks.
    fn forward(&self) -> Vec3 {
        let (y, p) = (self.yaw.to_radians(), self.pitch.to_radians());
        // The orbit eye sits at +dir from the centre, so the view looks along -dir.
        -Vec3::new(p.cos() * y.cos(), p.cos() * y.sin(), p.sin())
    }

    fn camera(&self) -> Camera {
        if self.orbit {
            // Exactly the camera `svoray render` makes from the same orbit flags.
            let mut c = Camera::orbit(self.extent, Orbit { yaw_deg: self.yaw, pitch_deg: self.pitch, dist: self.dist });
            c.fov_deg = self.fov;
            c
        } else {
            Camera { eye: self.eye, target: self.eye + self.forward(), up: Vec3::Z, fov_deg: self.fov }
        }
    }

    /// The camera as `svoray render` flags.
    fn flags(&self) -> String {
        let c = self.camera();
        format!(
            "--eye {:.3},{:.3},{:.3} --target {:.3},{:.3},{:.3} --up 0,0,1 --fov {}",
            c.eye.x, c.eye.y, c.eye.z, c.target.x, c.target.y, c.target.z, c.fov_deg
        )
    }
}

/// Everything that lives while the window is open (`'b`: the backend's borrow).
struct Viewer<'b> {
    /// The scene as named on the command line (or dropped), for printed camera flags.
    spec: String,
    window: Arc<Window>,
    /// The renderer the device flags chose.
    backend: &'b dyn Backend,
    /// The window's pixels, of the kind the backend draws into.
    screen: Box<dyn Screen>,
    /// The scene, as the backend holds it.
    uploaded: Box<dyn Uploaded<'b> + 'b>,
    /// The path tracer of `gi`: restarted when the view changes, made again for a new size or
    /// scene.
    tracer: Option<Box<dyn Progressive + 'b>>,
    scene: Arc<Scene>,
    cam: CameraState,
    mode: Technique,
    denoise: bool,
    /// Whether gi shows the spatiotemporal filter (key T); its history lives in the tracer.
    temporal: bool,
    /// Exposure of gi in stops (keys - and =).
    exposure: f32,
    /// Whether the on-screen overlay shows (key H).
    overlay: bool,
    /// Degrees of yaw the orbit turns every frame (`--spin`).
    spin: f32,
    /// The last gi frame's time in trace, filter and present, ms.
    split: Option<(f64, f64, f64)>,
    /// The sun's azimuth from the default sun's, in degrees (`[` and `]` turn it).
    sun_turn: f32,
    /// The single-hit modes' frame options (`cli::FrameArgs`) as the keys leave them: the cone
    /// filter (key C), the diffuse cones (key K), the rays per edge pixel (key M; 1: off).
    frame: RenderOptions,
    /// The count key M turns on: `--aa`'s, or 4.
    aa_on: u32,
    /// The view changed since gi last accumulated.
    restart: bool,
    keys: std::collections::HashSet<KeyCode>,
    drag: Option<MouseButton>,
    cursor: Option<(f64, f64)>,
    last_frame: Instant,
    frame_ms: f64,
    /// Every frame's time, for the summary `--frames` prints.
    times: Vec<f64>,
    frames: u32,
    message: Option<String>,
    /// The memory budget dropped files are built within.
    budget: svo_scene::Budget,
    /// How dropped meshes are voxelized.
    mesh: crate::cli::SceneArgs,
}

impl Viewer<'_> {
    /// The sky, with the sun turned by `sun_turn` about the vertical.
    fn sky(&self) -> Sky {
        let mut sky = Sky::default();
        sky.sun_dir = glam::Quat::from_rotation_z(self.sun_turn.to_radians()) * sky.sun_dir;
        sky
    }

    /// Something changed the view: gi starts accumulating again (same pipeline and buffers).
    fn invalidate(&mut self) {
        self.restart = true;
    }

    fn load(&mut self, path: PathBuf) {
        let mut spec = if svo_scene::mesh::Mesh::is_mesh_path(&path) {
            SceneSpec::Mesh { path: path.clone(), options: Default::default() }
        } else {
            SceneSpec::File(path.clone())
        };
        let loaded = crate::config::apply_mesh_flags(&mut spec, &self.mesh)
            .and_then(|()| crate::config::build_scene(&spec, &self.budget))
            .map(Arc::new)
            .and_then(|s| Ok((self.backend.upload(s.clone()).map_err(anyhow::Error::from_boxed)?, s)));
        match loaded {
            Ok((uploaded, s)) => {
                self.tracer = None;
                self.uploaded = uploaded;
                self.spec = path.display().to_string();
                let size = self.window.inner_size();
                let (yaw, pitch) = (Orbit::default().yaw_deg, Orbit::default().pitch_deg);
                let dist = Camera::fit_distance(
                    s.extent,
                    yaw,
                    pitch,
                    self.cam.fov,
                    size.width as f32 / size.height.max(1) as f32,
                );
                self.cam = CameraState::new(&s, Orbit { dist, ..Orbit::default() }, self.cam.fov);
                self.scene = s;
                self.message = None;
            }
            Err(e) => {
                eprintln!("error: {e:#}");
                self.message = Some(format!("could not load {}: {e}", path.display()));
            }
        }
    }

    /// Renders one frame into the window; returns the presented pixels when asked.
    fn frame(&mut self, screenshot: bool) -> Result<Option<Vec<u8>>> {
        let cam = self.cam.camera();
        let start = Instant::now();
        let restart = std::mem::take(&mut self.restart);
        let boxed = anyhow::Error::from_boxed;
        let sky = self.sky();
        let shot = match self.mode {
            Technique::Direct(mode) => {
                let opts = RenderOptions { mode, sky, ..self.frame };
                match self.uploaded.draw(&cam, &opts, self.screen.as_mut(), screenshot) {
                    Ok(shot) => shot,
                    // A mode this backend lacks (vct on the GPU): say so and go back to shaded.
                    Err(e) if mode != Mode::Shaded => {
                        self.message = Some(e.to_string());
                        self.mode = Technique::Direct(Mode::Shaded);
                        return self.frame(screenshot);
                    }
                    Err(e) => return Err(boxed(e)),
                }
            }
            Technique::PathTrace => {
                let size = self.screen.size();
                match &mut self.tracer {
                    Some(t) if t.size() == size => {
                        if restart {
                            // A new seed every frame: noise that changes is what the
                            // spatiotemporal filter averages (the same as render --orbit-frames).
                            let seed = GiSettings::default().seed.wrapping_add(u64::from(self.frames));
                            t.restart(&cam, seed).map_err(boxed)?;
                        }
                    }
                    stale => {
                        let settings = GiSettings { sky, ..GiSettings::default() };
                        *stale = Some(self.uploaded.path_tracer(&cam, size.0, size.1, settings).map_err(boxed)?)
                    }
                }
                let t = self.tracer.as_mut().expect("made above");
                let t0 = Instant::now();
                t.add_sample().map_err(boxed)?;
                let traced = t0.elapsed().as_secs_f64() * 1e3;
                let filter = if self.temporal {
                    Shown::Svgf(SvgfParams::default())
                } else if self.denoise {
                    Shown::Atrous(AtrousParams::default())
                } else {
                    Shown::Plain
                };
                // Filtered, exposed and tone mapped where the tracer runs (on the GPU, into the
                // window's pixels without leaving the device).
                let t1 = Instant::now();
                let shown = t.present(self.screen.as_mut(), &Look { filter, exposure: self.exposure }, screenshot);
                let shown = shown.map_err(boxed)?;
                let rest = t1.elapsed().as_secs_f64() * 1e3 - shown.filter_ms;
                self.split = Some((traced, shown.filter_ms, rest.max(0.0)));
                shown.screenshot
            }
        };
        self.frame_ms = start.elapsed().as_secs_f64() * 1e3;
        self.times.push(self.frame_ms);
        self.frames += 1;
        let (title, lines) = self.status();
        self.window.set_title(&title);
        let shown: &[String] = if self.overlay { &lines } else { &[] };
        self.screen.set_overlay(shown, self.window.scale_factor() as f32);
        Ok(shot)
    }

    /// What the title and the overlay say of the last frame: the scene, the mode and its
    /// filter, the frame time (for gi split into trace, filter and present), samples per pixel,
    /// exposure, the adapter, and any message.
    fn status(&self) -> (String, Vec<String>) {
        let gi = self.mode == Technique::PathTrace;
        let spp = self.tracer.as_ref().map(|t| t.spp()).filter(|_| gi);
        let cones = matches!(self.mode, Technique::Direct(m) if m.cone_traced());
        // The filter on what the mode shows: gi's denoiser, or the cones' filter.
        let filter = match (gi, self.temporal, self.denoise) {
            (true, true, _) => " + svgf".to_string(),
            (true, false, true) => " + à-trous".to_string(),
            _ if cones => format!(", {} {} cones", self.frame.cones, self.frame.cone_filter.name()),
            _ => String::new(),
        };
        let aa = self.frame.aa;
        let filter = match self.mode {
            Technique::Direct(m) if svo_core::antialias::active(m, aa) => format!("{filter}, --aa {aa}"),
            _ => filter,
        };
        let split = self.split.filter(|_| gi);
        let fps = 1e3 / self.frame_ms.max(1e-3);
        let exposure = (gi && self.exposure != 0.0).then(|| format!("{:+.1} EV", self.exposure));
        let mut title =
            format!("svoray — {} — {}{filter} — {:.1} ms", self.scene.name, self.mode.name(), self.frame_ms);
        if let Some((t, f, p)) = split {
            title += &format!(" (trace {t:.1}, filter {f:.1}, present {p:.1})");
        }
        title += &format!(" ({fps:.0} fps)");
        if let Some(n) = spp {
            title += &format!(" — {n} spp");
        }
        if let Some(e) = &exposure {
            title += &format!(" — {e}");
        }
        title += &format!(" — {}", self.backend.label());
        let mut lines = vec![
            format!("{} — {}{filter}", self.scene.name, self.mode.name()),
            format!("frame   {:7.1} ms  {fps:5.1} fps", self.frame_ms),
        ];
        if let Some((t, f, p)) = split {
            lines.push(format!("trace   {t:7.1} ms"));
            lines.push(format!("filter  {f:7.1} ms"));
            lines.push(format!("present {p:7.1} ms"));
        }
        if let Some(n) = spp {
            lines.push(format!("{n} spp{}", exposure.map_or(String::new(), |e| format!(", {e}"))));
        }
        lines.push(self.backend.label());
        if let Some(m) = &self.message {
            title += &format!(" — {m}");
            lines.push(m.clone());
        }
        (title, lines)
    }

    fn key(&mut self, code: KeyCode) {
        if let Some(&(_, m)) = DIGITS.iter().position(|k| *k == code).and_then(|i| Technique::ALL.get(i)) {
            self.mode = m;
            self.invalidate();
            return;
        }
        match code {
            KeyCode::KeyN => self.denoise = !self.denoise,
            KeyCode::KeyT => self.temporal = !self.temporal,
            KeyCode::KeyC => {
                let all = svo_core::ConeFilter::ALL;
                let at = all.iter().position(|&f| f == self.frame.cone_filter).unwrap_or(0);
                self.frame.cone_filter = all[(at + 1) % all.len()];
            }
            // The diffuse cones of a gather: six, 16, 32 (docs/CONE_TRACING.md, session 20).
            KeyCode::KeyK => {
                self.frame.cones = match self.frame.cones {
                    svo_core::contract::DEFAULT_CONES => 16,
                    16 => 32,
                    _ => svo_core::contract::DEFAULT_CONES,
                };
            }
            KeyCode::KeyH => self.overlay = !self.overlay,
            // Anti-aliasing off, or on with --aa's count (4 when it was not given).
            KeyCode::KeyM => {
                self.frame.aa = if self.frame.aa > 1 { 1 } else { self.aa_on };
            }
            KeyCode::Minus => self.exposure -= 0.5,
            KeyCode::Equal => self.exposure += 0.5,
            KeyCode::BracketLeft | KeyCode::BracketRight => {
                // The sun turns about the vertical; gi starts again under the new sun, vct
                // injects its light again.
                self.sun_turn += if code == KeyCode::BracketLeft { -10.0 } else { 10.0 };
                // A new tracer: the spatiotemporal filter's history goes with the old one (the
                // lighting changed).
                self.tracer = None;
                self.invalidate();
            }
            KeyCode::KeyR => self.invalidate(),
            KeyCode::Tab => {
                if self.cam.orbit {
                    self.cam.eye = self.cam.camera().eye;
                }
                self.cam.orbit = !self.cam.orbit;
                self.invalidate();
            }
            KeyCode::KeyP => println!("svoray render {} {}", self.spec, self.cam.flags()),
            KeyCode::F12 => match self.frame(true) {
                Ok(Some(rgb)) => {
                    let (w, h) = self.screen.size();
                    let name = format!("svoray-{}.png", std::process::id() as u64 * 1000 + u64::from(self.frames));
                    match image::save_buffer(&name, &rgb, w, h, image::ColorType::Rgb8) {
                        Ok(()) => println!("saved {name}"),
                        Err(e) => eprintln!("error: {name}: {e}"),
                    }
                }
                Ok(None) => {}
                Err(e) => eprintln!("error: {e:#}"),
            },
            _ => {}
        }
    }

    /// Moves a flying camera by the keys held, scaled by the time since the last frame.
    fn fly(&mut self) {
        let dt = self.last_frame.elapsed().as_secs_f32().min(0.1);
        self.last_frame = Instant::now();
        if self.cam.orbit {
            return;
        }
        let f = self.cam.forward();
        let right = f.cross(Vec3::Z).normalize_or(Vec3::X);
        let mut v = Vec3::ZERO;
        for (k, d) in [
            (KeyCode::KeyW, f),
            (KeyCode::KeyS, -f),
            (KeyCode::KeyD, right),
            (KeyCode::KeyA, -right),
            (KeyCode::KeyE, Vec3::Z),
            (KeyCode::KeyQ, -Vec3::Z),
        ] {
            if self.keys.contains(&k) {
                v += d;
            }
        }
        if v != Vec3::ZERO {
            self.cam.eye += v.normalize() * self.cam.speed * dt;
            self.invalidate();
        }
    }
}

/// The keys that choose a technique: `1` the first of `Technique::ALL`, and so on to `0`.
const DIGITS: [KeyCode; 10] = [
    KeyCode::Digit1,
    KeyCode::Digit2,
    KeyCode::Digit3,
    KeyCode::Digit4,
    KeyCode::Digit5,
    KeyCode::Digit6,
    KeyCode::Digit7,
    KeyCode::Digit8,
    KeyCode::Digit9,
    KeyCode::Digit0,
];

/// The winit application: opens the window on `resumed`.
struct App<'b> {
    /// What the flags resolved to: the scene, its orbit, the technique, the denoiser.
    config: Config,
    /// `--frames`.
    frames: Option<u32>,
    /// `--screenshot`.
    screenshot: Option<PathBuf>,
    /// Whether gi starts with the spatiotemporal filter (not `--no-temporal`).
    temporal: bool,
    /// Whether the overlay starts shown (not `--no-overlay`).
    overlay: bool,
    /// `--spin`.
    spin: f32,
    budget: svo_scene::Budget,
    /// How dropped meshes are voxelized.
    mesh: crate::cli::SceneArgs,
    /// The backend, chosen before the event loop starts.
    chosen: &'b Chosen,
    viewer: Option<Viewer<'b>>,
    error: Option<anyhow::Error>,
    /// An octree file opened without reading its cells, checked on a thread of its own beside
    /// the first frames: until its outcome is seen.
    pending_check: bool,
}

impl App<'_> {
    fn open(&mut self, el: &ActiveEventLoop) -> Result<()> {
        let scene = self.config.scene.clone();
        let (w, h) = self.config.size;
        let attrs = Window::default_attributes()
            .with_title(format!("svoray — {}", scene.name))
            .with_inner_size(PhysicalSize::new(w, h));
        let window = Arc::new(el.create_window(attrs).context("cannot open a window")?);
        let screen = crate::view_draw::open_screen(self.chosen, window.clone())?;
        let backend: &dyn Backend = &**self.chosen;
        let uploaded = backend.upload(scene.clone()).map_err(anyhow::Error::from_boxed)?;
        let mode = self.config.technique;
        self.viewer = Some(Viewer {
            spec: self.config.spec.to_string(),
            window,
            backend,
            screen,
            uploaded,
            tracer: None,
            cam: CameraState::new(&scene, self.config.orbit, self.config.camera.fov_deg),
            scene,
            mode,
            denoise: self.config.denoiser == Denoiser::Atrous,
            temporal: self.temporal,
            overlay: self.overlay,
            exposure: 0.0,
            spin: self.spin,
            split: None,
            sun_turn: 0.0,
            frame: self.config.render,
            aa_on: self.config.render.aa.max(4),
            restart: false,
            keys: Default::default(),
            drag: None,
            cursor: None,
            last_frame: Instant::now(),
            frame_ms: 0.0,
            times: Vec::new(),
            frames: 0,
            message: None,
            budget: self.budget,
            mesh: self.mesh.clone(),
        });
        Ok(())
    }

    fn fail(&mut self, el: &ActiveEventLoop, e: anyhow::Error) {
        self.error = Some(e);
        el.exit();
    }
}

impl ApplicationHandler for App<'_> {
    fn resumed(&mut self, el: &ActiveEventLoop) {
        if self.viewer.is_none()
            && let Err(e) = self.open(el)
        {
            self.fail(el, e);
        }
    }

    fn window_event(&mut self, el: &ActiveEventLoop, _id: WindowId, event: WindowEvent) {
        let Some(v) = self.viewer.as_mut() else { return };
        match event {
            WindowEvent::CloseRequested => el.exit(),
            WindowEvent::Resized(size) => {
                v.screen.resize(size.width, size.height);
                v.invalidate();
            }
            WindowEvent::DroppedFile(path) => v.load(path),
            WindowEvent::KeyboardInput { event, .. } => {
                if let PhysicalKey::Code(code) = event.physical_key {
                    match event.state {
                        ElementState::Pressed => {
                            if !event.repeat {
                                v.key(code);
                            }
                            v.keys.insert(code);
                        }
                        ElementState::Released => {
                            v.keys.remove(&code);
                        }
                    }
                    if code == KeyCode::Escape {
                        el.exit();
                    }
                }
            }
            WindowEvent::MouseInput { state, button, .. } => {
                v.drag = (state == ElementState::Pressed).then_some(button);
            }
            WindowEvent::CursorMoved { position, .. } => {
                let p = (position.x, position.y);
                if let (Some(b), Some(last)) = (v.drag, v.cursor) {
                    let (dx, dy) = ((p.0 - last.0) as f32, (p.1 - last.1) as f32);
                    let look = (b == MouseButton::Left && v.cam.orbit) || (b == MouseButton::Right && !v.cam.orbit);
                    if look {
                        v.cam.yaw -= dx * 0.3;
                        v.cam.pitch = (v.cam.pitch + dy * 0.3).clamp(-89.0, 89.0);
                        v.invalidate();
                    }
                }
                v.cursor = Some(p);
            }
            WindowEvent::MouseWheel { delta, .. } => {
                let s = match delta {
                    MouseScrollDelta::LineDelta(_, y) => y,
                    MouseScrollDelta::PixelDelta(p) => p.y as f32 / 40.0,
                };
                if v.cam.orbit {
                    v.cam.dist = (v.cam.dist * 0.9f32.powf(s)).clamp(0.05, 20.0);
                } else {
                    v.cam.speed = (v.cam.speed * 1.2f32.powf(s)).max(0.1);
                }
                v.invalidate();
            }
            WindowEvent::RedrawRequested => {
                v.fly();
                if v.spin != 0.0 && v.frames > 0 {
                    v.cam.yaw += v.spin;
                    v.invalidate();
                }
                let last = self.frames.is_some_and(|n| v.frames + 1 >= n);
                let shot = last && self.screenshot.is_some();
                // The file's check: a failure ends the viewer as a bad file named at start does;
                // a screenshot waits for it (nothing is written from a file that fails).
                if self.pending_check && (shot || self.config.scene.octree.check_outcome().is_some()) {
                    self.pending_check = false;
                    if let Err(e) = crate::config::check_file(&self.config.spec, &self.config.scene) {
                        return self.fail(el, e);
                    }
                }
                match v.frame(shot) {
                    Ok(Some(rgb)) => {
                        let (w, h) = v.screen.size();
                        let path = self.screenshot.clone().expect("asked for");
                        let mut shot = Frame::new(w, h);
                        shot.rgb = rgb;
                        if let Err(e) = crate::output::write_frame(&path, &shot, None) {
                            return self.fail(el, e);
                        }
                        println!("wrote {}", path.display());
                    }
                    Ok(None) => {}
                    Err(e) => return self.fail(el, e),
                }
                if last {
                    let mut ms = v.times.clone();
                    ms.sort_by(f64::total_cmp);
                    if let Some(median) = ms.get(ms.len() / 2) {
                        println!(
                            "{} frames of {} at {}x{}: median {median:.2} ms, min {:.2} ms (frame and present, {})",
                            ms.len(),
                            v.mode.name(),
                            v.screen.size().0,
                            v.screen.size().1,
                            ms[0],
                            v.backend.label()
                        );
                    }
                    el.exit();
                }
            }
            _ => {}
        }
    }

    fn about_to_wait(&mut self, _el: &ActiveEventLoop) {
        if let Some(v) = &self.viewer {
            v.window.request_redraw();
        }
    }
}

/// Runs `svoray view`.
pub fn run(args: ViewArgs, budget: &svo_scene::Budget, mesh: &crate::cli::SceneArgs) -> Result<()> {
    let spec = crate::config::spec(args.scene.as_deref(), mesh)?;
    if let Some(p) = &args.screenshot {
        crate::output::check_output(p, &["png"], spec.file())?;
    }
    let config = Config::for_view(&args, spec, budget)?;
    let pending_check = !config.scene.octree.is_checked();
    if pending_check {
        let scene = config.scene.clone();
        // Its outcome is kept in the octree; the event loop looks at it.
        std::thread::spawn(move || scene.octree.check());
    }
    let chosen = config.backend().context("svoray view --gpu needs a GPU adapter")?;
    let event_loop =
        EventLoop::new().context("cannot open a window: no display (set DISPLAY, or run under xvfb-run)")?;
    event_loop.set_control_flow(ControlFlow::Poll);
    let (frames, screenshot, temporal, spin) = (args.frames, args.screenshot, !args.no_temporal, args.spin);
    let mut app = App {
        config,
        frames,
        screenshot,
        temporal,
        overlay: !args.no_overlay,
        spin,
        budget: *budget,
        mesh: mesh.clone(),
        chosen: &chosen,
        viewer: None,
        error: None,
        pending_check,
    };
    event_loop.run_app(&mut app).context("the window's event loop failed")?;
    match app.error {
        Some(e) => Err(e),
        None => Ok(()),
    }
}
