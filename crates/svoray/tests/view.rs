//! `svoray view` under Xvfb, on the GPU (whatever adapter there is: lavapipe in CI) and on the
//! CPU (a softbuffer window): the frames it presents match the headless renders of the same
//! camera, mode and device. Skipped with a message where Xvfb (or, for the GPU half, an adapter)
//! is missing, except under CI (`CI` set), which installs both.

use std::process::Command;

fn svoray() -> Command {
    Command::new(env!("CARGO_BIN_EXE_svoray"))
}

/// Whether Xvfb and a GPU adapter are there.
fn available() -> (bool, bool) {
    let xvfb = Command::new("xvfb-run").arg("--help").output().is_ok();
    let gpus = svoray().arg("gpus").output().expect("run svoray");
    let adapter = !String::from_utf8_lossy(&gpus.stdout).starts_with("no GPU adapters");
    if std::env::var_os("CI").is_some() {
        assert!(xvfb && adapter, "CI needs xvfb-run ({xvfb}) and a GPU adapter ({adapter})");
    }
    if !(xvfb && adapter) {
        eprintln!("skipping parts of the viewer test: xvfb-run {xvfb}, GPU adapter {adapter}");
    }
    (xvfb, adapter)
}

#[test]
fn screenshots_match_headless_renders() {
    let (xvfb, adapter) = available();
    if !xvfb {
        return;
    }
    let dir = std::env::temp_dir().join(format!("svoray-view-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let devices: &[&str] = if adapter { &["--gpu", "--cpu"] } else { &["--cpu"] };
    for device in devices {
        // gi shows the spatiotemporal filter by default: a still camera's 3 frames are the
        // filter on 3 samples, as `render --spp 3 --denoise svgf`. vct with the smooth cone
        // filter and with 16 cones, and shaded anti-aliased: the viewer passes `--cone-filter`,
        // `--cones` and `--aa` on to the renderer.
        let smooth = ["--cone-filter", "smooth"];
        let cones = ["--cones", "16"];
        let aa = ["--aa", "4"];
        for (i, (mode, extra, view_extra)) in [
            ("shaded", vec![], vec![]),
            ("steps", vec![], vec![]),
            ("gi", vec!["--spp", "3", "--denoise", "svgf"], vec![]),
            ("vct", smooth.to_vec(), smooth.to_vec()),
            ("vct", cones.to_vec(), cones.to_vec()),
            ("shaded", aa.to_vec(), aa.to_vec()),
        ]
        .into_iter()
        .enumerate()
        {
            let shot = dir.join(format!("{mode}{i}{device}-view.png"));
            let o = Command::new("xvfb-run")
                .args(["-a", "-s", "-screen 0 1024x768x24"])
                .arg(env!("CARGO_BIN_EXE_svoray"))
                .args(["view", "terrain:64:4", "--mode", mode, "--size", "240x160", "--yaw", "120", "--frames", "3"])
                .arg(device)
                .args(&view_extra)
                .arg("--screenshot")
                .arg(&shot)
                .env("XDG_RUNTIME_DIR", std::env::temp_dir())
                .output()
                .unwrap();
            assert!(o.status.success(), "{mode} {device}: {}", String::from_utf8_lossy(&o.stderr));
            let out = String::from_utf8_lossy(&o.stdout);
            assert!(out.contains("3 frames of"), "{mode} {device}: the frame-time summary: {out}");
            let headless = dir.join(format!("{mode}{i}{device}-render.png"));
            let mut r = svoray();
            r.args(["render", "terrain:64:4", "--mode", mode, "--size", "240x160", "--yaw", "120", device, "-o"]);
            r.arg(&headless).args(&extra);
            let o = r.output().unwrap();
            assert!(o.status.success(), "{mode} {device}: {}", String::from_utf8_lossy(&o.stderr));
            let (a, b) = (image::open(&shot).unwrap().to_rgb8(), image::open(&headless).unwrap().to_rgb8());
            assert_eq!(a.dimensions(), (240, 160), "{mode} {device}: the window has the asked size");
            let differ = a.pixels().zip(b.pixels()).filter(|(p, q)| p != q).count();
            assert_eq!(differ, 0, "{mode} {device}: {differ} pixels of the presented frame differ from the render");
            assert!(a.pixels().any(|p| p != a.get_pixel(0, 0)), "{mode} {device}: not a blank frame");
        }
    }
}

/// A moving camera with the spatiotemporal filter on: four frames of `view --spin 3` (one
/// sample each, history reprojected from frame to frame) present exactly the last frame of
/// `render --orbit-frames 4 --orbit-step 3 --spp 1 --denoise svgf`.
#[test]
fn a_spinning_view_with_svgf_matches_the_rendered_orbit() {
    let (xvfb, adapter) = available();
    if !xvfb {
        return;
    }
    let dir = std::env::temp_dir().join(format!("svoray-view-spin-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let devices: &[&str] = if adapter { &["--gpu", "--cpu"] } else { &["--cpu"] };
    for device in devices {
        let shot = dir.join(format!("spin{device}-view.png"));
        let o = Command::new("xvfb-run")
            .args(["-a", "-s", "-screen 0 1024x768x24"])
            .arg(env!("CARGO_BIN_EXE_svoray"))
            .args(["view", "terrain:64:4", "--mode", "gi", "--size", "240x160", "--yaw", "120", "--frames", "4"])
            .args(["--spin", "3", device, "--screenshot"])
            .arg(&shot)
            .env("XDG_RUNTIME_DIR", std::env::temp_dir())
            .output()
            .unwrap();
        assert!(o.status.success(), "{device}: {}", String::from_utf8_lossy(&o.stderr));
        let base = dir.join(format!("spin{device}-render.png"));
        let o = svoray()
            .args(["render", "terrain:64:4", "--mode", "gi", "--size", "240x160", "--yaw", "120", device])
            .args(["--orbit-frames", "4", "--orbit-step", "3", "--spp", "1", "--denoise", "svgf", "-o"])
            .arg(&base)
            .output()
            .unwrap();
        assert!(o.status.success(), "{device}: {}", String::from_utf8_lossy(&o.stderr));
        let last = dir.join(format!("spin{device}-render-0003.png"));
        let (a, b) = (image::open(&shot).unwrap().to_rgb8(), image::open(&last).unwrap().to_rgb8());
        let differ = a.pixels().zip(b.pixels()).filter(|(p, q)| p != q).count();
        assert_eq!(differ, 0, "{device}: {differ} pixels of the spinning view differ from the rendered orbit");
        // And the filter did filter: the raw last frame (one sample) is another image.
        let raw = dir.join(format!("spin{device}-raw.png"));
        let o = svoray()
            .args(["render", "terrain:64:4", "--mode", "gi", "--size", "240x160", "--yaw", "129", device])
            .args(["--spp", "1", "--seed", "4", "-o"])
            .arg(&raw)
            .output()
            .unwrap();
        assert!(o.status.success(), "{device}: {}", String::from_utf8_lossy(&o.stderr));
        let r = image::open(&raw).unwrap().to_rgb8();
        let changed = a.pixels().zip(r.pixels()).filter(|(p, q)| p != q).count();
        assert!(changed > 1000, "{device}: the filtered frame differs from the raw one ({changed} pixels)");
    }
}
