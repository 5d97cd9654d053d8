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
        for (mode, extra) in [("shaded", vec![]), ("steps", vec![]), ("gi", vec!["--spp", "3"])] {
            let shot = dir.join(format!("{mode}{device}-view.png"));
            let o = Command::new("xvfb-run")
                .args(["-a", "-s", "-screen 0 1024x768x24"])
                .arg(env!("CARGO_BIN_EXE_svoray"))
                .args(["view", "terrain:64:4", "--mode", mode, "--size", "240x160", "--yaw", "120", "--frames", "3"])
                .arg(device)
                .arg("--screenshot")
                .arg(&shot)
                .env("XDG_RUNTIME_DIR", std::env::temp_dir())
                .output()
                .unwrap();
            assert!(o.status.success(), "{mode} {device}: {}", String::from_utf8_lossy(&o.stderr));
            let out = String::from_utf8_lossy(&o.stdout);
            assert!(out.contains("3 frames of"), "{mode} {device}: the frame-time summary: {out}");
            let headless = dir.join(format!("{mode}{device}-render.png"));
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
