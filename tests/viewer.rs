//! `vastworld view` in a real window: each test starts its own Xvfb (Debian's `xvfb`) and
//! runs the viewer on lavapipe's X11 WSI with validation and synchronization validation
//! on (`--validation`: any message fails the run). Playback screenshots are compared with
//! `vastworld render` / `city render` of the same cameras, bit for bit; the window is
//! resized and closed from outside, as a window manager would.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use x11rb::connection::Connection;
use x11rb::protocol::xproto::{
    AtomEnum, ClientMessageEvent, ConfigureWindowAux, ConnectionExt as _, EventMask, Window,
};

fn vastworld() -> Command {
    Command::new(env!("CARGO_BIN_EXE_vastworld"))
}

fn text(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).to_string() + &String::from_utf8_lossy(&o.stderr)
}

/// An X server of the test's own; killed on drop.
struct Xvfb {
    child: Child,
    display: String,
}

impl Drop for Xvfb {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A fresh Xvfb on a display number it picks itself (`-displayfd`: no race with other
/// tests or runs for a number), or None (skipped loudly) when there is no Xvfb and
/// VASTWORLD_ALLOW_NO_GPU=1; without that, a missing Xvfb fails the test.
fn xvfb() -> Option<Xvfb> {
    use std::io::Read;
    use std::os::fd::FromRawFd;
    let exe = ["/usr/bin/Xvfb", "/usr/local/bin/Xvfb"]
        .into_iter()
        .find(|p| Path::new(p).exists());
    let Some(exe) = exe else {
        if vastworld::gpu::testing::allow_no_gpu() {
            eprintln!("SKIPPED: no Xvfb (Debian's xvfb) and VASTWORLD_ALLOW_NO_GPU=1");
            return None;
        }
        panic!("the viewer's tests need Xvfb: run scripts/install-deps (Debian package xvfb)");
    };
    let mut fds = [0i32; 2];
    assert_eq!(unsafe { libc::pipe(fds.as_mut_ptr()) }, 0, "pipe");
    let child = Command::new(exe)
        .args([
            "-displayfd",
            &fds[1].to_string(),
            "-screen",
            "0",
            "1024x768x24",
            "-nolisten",
            "tcp",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start Xvfb");
    // Only the server keeps the write end: its exit ends the read below.
    unsafe { libc::close(fds[1]) };
    let mut reader = unsafe { std::fs::File::from_raw_fd(fds[0]) };
    let mut number = String::new();
    let mut byte = [0u8; 1];
    while reader.read(&mut byte).unwrap_or(0) == 1 && byte[0] != b'\n' {
        number.push(byte[0] as char);
    }
    let n: u32 = number
        .trim()
        .parse()
        .unwrap_or_else(|_| panic!("Xvfb gave no display number (`{number}`)"));
    let x = Xvfb {
        child,
        display: format!(":{n}"),
    };
    assert!(
        x11rb::connect(Some(&x.display)).is_ok(),
        "Xvfb on {} takes no connection",
        x.display
    );
    Some(x)
}

/// The embedded courtyard at L = 8 (a second to build).
fn courtyard(dir: &Path) -> PathBuf {
    let dag = dir.join("courtyard.vwdag");
    let o = vastworld()
        .args(["build", "@courtyard", "--levels", "8", "--palette", "-o"])
        .arg(&dag)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    dag
}

fn pixels(p: &Path) -> (u32, u32, Vec<u8>) {
    let img = image::open(p)
        .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
        .to_rgba8();
    (img.width(), img.height(), img.into_raw())
}

fn assert_same_images(a: &Path, b: &Path) {
    let (pa, pb) = (pixels(a), pixels(b));
    assert_eq!((pa.0, pa.1), (pb.0, pb.1), "{} vs {}", a.display(), b.display());
    let differ = pa.2.chunks(4).zip(pb.2.chunks(4)).filter(|(x, y)| x != y).count();
    assert_eq!(
        differ,
        0,
        "{} and {} differ in {differ} pixels",
        a.display(),
        b.display()
    );
}

const PATH: &str = "8,5,9,0,0.8,0\n7,4,8,0,0.8,0,50\n-6,3,7,0,1,0\n5,6,-8,0,0.5,0,70\n0.5,9,0.5,0,0,0\n";

/// A 5-frame camera path played back with a screenshot per frame: every screenshot is the
/// image `vastworld render` writes for that camera, with shadows, reflections and color
/// bleeding, whether the frame stays on the GPU (`--frame-path gpu`) or is read back
/// (`--frame-path host`); `--record` writes the cameras it showed.
#[test]
fn playback_screenshots_equal_render_bit_for_bit() {
    let Some(x) = xvfb() else { return };
    let dir = tempfile::tempdir().unwrap();
    let dag = courtyard(dir.path());
    let path = dir.path().join("path.csv");
    std::fs::write(&path, PATH).unwrap();
    let shots = dir.path().join("shots");
    let rec = dir.path().join("recorded.csv");
    let effects = ["--shadows", "--reflections", "--gi-samples", "2", "--lod-pixels", "2"];
    let o = vastworld()
        .env("DISPLAY", &x.display)
        .env_remove("WAYLAND_DISPLAY")
        .arg("view")
        .arg(&dag)
        .args([
            "--validation",
            "--no-overlay",
            "--render-scale",
            "1",
            "--size",
            "160x120",
        ])
        .args(["--frame-path", "gpu", "--frames", "5", "--camera-path"])
        .arg(&path)
        .arg("--screenshot-dir")
        .arg(&shots)
        .arg("--record")
        .arg(&rec)
        .args(effects)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("5 frame(s) shown"), "{}", text(&o));
    let out = dir.path().join("r.png");
    let o = vastworld()
        .arg("render")
        .arg(&dag)
        .args(["--size", "160x120", "--camera-path"])
        .arg(&path)
        .args(effects)
        .arg("-o")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    for i in 0..5 {
        assert_same_images(
            &shots.join(format!("view_{i:04}.png")),
            &dir.path().join(format!("r_{i:04}.png")),
        );
    }
    assert!(!shots.join("view_0005.png").exists());
    // Frames read back and copied up again (the path light shafts and cities take) are the
    // same images as frames kept on the GPU.
    let shots2 = dir.path().join("shots_read_back");
    let o = vastworld()
        .env("DISPLAY", &x.display)
        .arg("view")
        .arg(&dag)
        .args([
            "--validation",
            "--no-overlay",
            "--render-scale",
            "1",
            "--size",
            "160x120",
            "--frame-path",
            "host",
        ])
        .args(["--frames", "5", "--camera-path"])
        .arg(&path)
        .arg("--screenshot-dir")
        .arg(&shots2)
        .args(effects)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    for i in 0..5 {
        let n = format!("view_{i:04}.png");
        assert_same_images(&shots2.join(&n), &shots.join(&n));
    }
    // The recording is the path it played (the 6-number lines with the default fovy).
    let rec = std::fs::read_to_string(&rec).unwrap();
    let want: Vec<Vec<f32>> = PATH
        .lines()
        .map(|l| {
            let mut v: Vec<f32> = l.split(',').map(|x| x.parse().unwrap()).collect();
            if v.len() == 6 {
                v.push(60.0);
            }
            v
        })
        .collect();
    let got: Vec<Vec<f32>> = rec
        .lines()
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    assert_eq!(got, want);
}

/// Light shafts over the ray-cast DAG, and a city's canonical view, as their commands make
/// them.
#[test]
fn shafts_and_city_frames_equal_their_commands() {
    let Some(x) = xvfb() else { return };
    let dir = tempfile::tempdir().unwrap();
    let dag = courtyard(dir.path());
    let path = dir.path().join("path.csv");
    std::fs::write(&path, "8,5,9,0,0.8,0\n-6,3,7,0,1,0\n").unwrap();
    let view = |scene: &Path, path: &Path, shots: &Path, extra: &[&str]| {
        let o = vastworld()
            .env("DISPLAY", &x.display)
            .arg("view")
            .arg(scene)
            .args([
                "--validation",
                "--no-overlay",
                "--render-scale",
                "1",
                "--size",
                "128x96",
            ])
            .args(["--frames", "2", "--camera-path"])
            .arg(path)
            .arg("--screenshot-dir")
            .arg(shots)
            .args(extra)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", text(&o));
    };
    let shafts = [
        "--shafts",
        "--fill",
        "2",
        "--epipolar-dilate",
        "4",
        "--shadow-size",
        "128",
    ];
    view(&dag, &path, &dir.path().join("s"), &shafts);
    let o = vastworld()
        .arg("render")
        .arg(&dag)
        .args(["--size", "128x96", "--camera-path"])
        .arg(&path)
        .args(shafts)
        .arg("-o")
        .arg(dir.path().join("rs.png"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));

    let city = common::data("city/delft.json");
    let cpath = dir.path().join("city.csv");
    std::fs::write(&cpath, "30,90,70,0,0,-10\n-40,60,50,0,0,0\n").unwrap();
    view(&city, &cpath, &dir.path().join("c"), &[]);
    let o = vastworld()
        .args(["city", "render"])
        .arg(&city)
        .args(["--size", "128x96", "--camera-path"])
        .arg(&cpath)
        .arg("-o")
        .arg(dir.path().join("rc.png"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    for i in 0..2 {
        let n = format!("view_{i:04}.png");
        assert_same_images(
            &dir.path().join("s").join(&n),
            &dir.path().join(format!("rs_{i:04}.png")),
        );
        assert_same_images(
            &dir.path().join("c").join(&n),
            &dir.path().join(format!("rc_{i:04}.png")),
        );
    }
}

/// The viewer's top-level window (by its title).
fn find_window(conn: &impl Connection, root: Window) -> Option<Window> {
    let tree = conn.query_tree(root).ok()?.reply().ok()?;
    for &w in &tree.children {
        let name = conn
            .get_property(false, w, AtomEnum::WM_NAME, AtomEnum::ANY, 0, 256)
            .ok()?
            .reply()
            .ok()?;
        if String::from_utf8_lossy(&name.value).contains("vastworld") {
            return Some(w);
        }
        if let Some(c) = find_window(conn, w) {
            return Some(c);
        }
    }
    None
}

/// The newest screenshot's size, once one newer than `after` frames exists.
fn shot_size(dir: &Path, after: usize) -> Option<(usize, (u32, u32))> {
    let mut n: Vec<usize> = std::fs::read_dir(dir)
        .ok()?
        .filter_map(|e| {
            let name = e.ok()?.file_name().into_string().ok()?;
            name.strip_prefix("view_")?.strip_suffix(".png")?.parse().ok()
        })
        .collect();
    n.sort();
    // The newest may still be being written: read the one before it.
    let i = *n.iter().rev().nth(1)?;
    if i <= after {
        return None;
    }
    let d = image::image_dimensions(dir.join(format!("view_{i:04}.png"))).ok()?;
    Some((i, d))
}

fn wait_for<T>(what: &str, child: &mut Child, mut f: impl FnMut() -> Option<T>) -> T {
    let t0 = Instant::now();
    loop {
        if let Some(v) = f() {
            return v;
        }
        if let Ok(Some(status)) = child.try_wait() {
            panic!("the viewer exited ({status}) while waiting for {what}");
        }
        assert!(t0.elapsed() < Duration::from_secs(120), "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// With the overlay on and frames kept on the GPU, the window is resized from outside mid-run (the swapchain is
/// recreated: later frames have the new size), minimized (unmapped) and shown again, then
/// closed as a window manager closes it
/// (WM_DELETE_WINDOW): the viewer exits cleanly, without a validation message.
#[test]
fn resize_mid_run_then_close_the_window() {
    let Some(x) = xvfb() else { return };
    let dir = tempfile::tempdir().unwrap();
    let dag = courtyard(dir.path());
    let shots = dir.path().join("shots");
    let mut child = vastworld()
        .env("DISPLAY", &x.display)
        .arg("view")
        .arg(&dag)
        .args([
            "--validation",
            "--size",
            "240x160",
            "--render-scale",
            "0.5",
            "--frames",
            "100000",
            "--frame-path",
            "gpu",
        ])
        .arg("--screenshot-dir")
        .arg(&shots)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let (conn, screen) = x11rb::connect(Some(&x.display)).unwrap();
    let root = conn.setup().roots[screen].root;
    let (first, size) = wait_for("the first frames", &mut child, || shot_size(&shots, 0));
    assert_eq!(size, (240, 160));
    let win = wait_for("the window", &mut child, || find_window(&conn, root));
    conn.configure_window(win, &ConfigureWindowAux::new().width(180).height(100))
        .unwrap();
    conn.flush().unwrap();
    let (at, resized) = wait_for("a frame at the new size", &mut child, || {
        shot_size(&shots, first).filter(|(_, d)| *d == (180, 100))
    });
    assert_eq!(resized, (180, 100));
    // Minimized (unmapped) for a while, then shown again: the viewer goes on drawing.
    conn.unmap_window(win).unwrap();
    conn.flush().unwrap();
    std::thread::sleep(Duration::from_millis(700));
    assert!(child.try_wait().unwrap().is_none(), "the viewer exited while minimized");
    conn.map_window(win).unwrap();
    conn.flush().unwrap();
    let hidden = shot_size(&shots, at).map_or(at, |(i, _)| i);
    wait_for("a frame after being shown again", &mut child, || {
        shot_size(&shots, hidden + 2)
    });
    let atom = |name: &[u8]| conn.intern_atom(false, name).unwrap().reply().unwrap().atom;
    let (protocols, delete) = (atom(b"WM_PROTOCOLS"), atom(b"WM_DELETE_WINDOW"));
    let ev = ClientMessageEvent::new(32, win, protocols, [delete, 0, 0, 0, 0]);
    conn.send_event(false, win, EventMask::NO_EVENT, ev).unwrap();
    conn.flush().unwrap();
    let t0 = Instant::now();
    while child.try_wait().unwrap().is_none() {
        assert!(t0.elapsed() < Duration::from_secs(60), "the viewer did not close");
        std::thread::sleep(Duration::from_millis(50));
    }
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("frame(s) shown"), "{}", text(&o));
    assert!(!text(&o).contains("validation"), "{}", text(&o));
}

/// A scene that fails to load: the error, naming the file, and a non-zero exit, before a
/// window opens. Without any display: a message naming DISPLAY and WAYLAND_DISPLAY.
#[test]
fn bad_scene_and_no_display_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("broken.vwdag");
    std::fs::write(&bad, b"VWDAG not really a DAG file").unwrap();
    let o = vastworld()
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .arg("view")
        .arg(&bad)
        .output()
        .unwrap();
    assert!(!o.status.success());
    let t = text(&o);
    assert!(t.contains("DISPLAY") && t.contains("WAYLAND_DISPLAY"), "{t}");
    assert!(!t.contains("panicked"), "{t}");

    let Some(x) = xvfb() else { return };
    for scene in [bad.clone(), dir.path().join("missing.vwdag")] {
        let o = vastworld()
            .env("DISPLAY", &x.display)
            .arg("view")
            .arg(&scene)
            .args(["--validation", "--frames", "1"])
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(1), "{}", text(&o));
        let t = text(&o);
        assert!(t.contains(&scene.display().to_string()), "{t}");
        assert!(!t.contains("panicked") && !t.contains("frame(s) shown"), "{t}");
    }
}

/// The keycode the server maps to `keysym` (first column).
fn keycode(conn: &impl Connection, keysym: u32) -> u8 {
    let setup = conn.setup();
    let (min, max) = (setup.min_keycode, setup.max_keycode);
    let map = conn.get_keyboard_mapping(min, max - min + 1).unwrap().reply().unwrap();
    let per = map.keysyms_per_keycode as usize;
    let i = map
        .keysyms
        .chunks(per)
        .position(|k| k.first() == Some(&keysym))
        .unwrap_or_else(|| panic!("no keycode for keysym {keysym:#x}"));
    min + i as u8
}

/// A key pressed and released through XTEST, as a keyboard would.
fn tap(conn: &impl Connection, root: Window, code: u8, hold: Duration) {
    use x11rb::protocol::xtest::ConnectionExt as _;
    conn.xtest_fake_input(2, code, 0, root, 0, 0, 0).unwrap(); // KeyPress
    conn.flush().unwrap();
    std::thread::sleep(hold);
    conn.xtest_fake_input(3, code, 0, root, 0, 0, 0).unwrap(); // KeyRelease
    conn.flush().unwrap();
}

fn parse_line(l: &str) -> Vec<f32> {
    l.split(',').map(|x| x.trim().parse().unwrap()).collect()
}

/// Keys drive the viewer: W flies forward, C saves the camera as a --camera-path line,
/// P takes a screenshot, G and L toggle color bleeding and shafts, Esc quits; --record
/// has every frame's camera.
#[test]
fn keys_fly_save_the_camera_take_a_screenshot_and_quit() {
    let Some(x) = xvfb() else { return };
    let dir = tempfile::tempdir().unwrap();
    let dag = courtyard(dir.path());
    let (shots, cams, rec) = (
        dir.path().join("shots"),
        dir.path().join("cams.csv"),
        dir.path().join("rec.csv"),
    );
    std::fs::create_dir(&shots).unwrap();
    let mut child = vastworld()
        .env("DISPLAY", &x.display)
        .arg("view")
        .arg(&dag)
        .args([
            "--validation",
            "--size",
            "160x120",
            "--eye",
            "8,5,9",
            "--target",
            "0,0.8,0",
        ])
        .args(["--speed", "4", "--gi-samples", "2", "--shadow-size", "64"])
        .arg("--screenshot-dir")
        .arg(&shots)
        .arg("--save-camera")
        .arg(&cams)
        .arg("--record")
        .arg(&rec)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let (conn, screen) = x11rb::connect(Some(&x.display)).unwrap();
    let root = conn.setup().roots[screen].root;
    let win = wait_for("the window", &mut child, || find_window(&conn, root));
    // Keys go to the focused window; the pointer is moved off the overlay's panel.
    conn.set_input_focus(x11rb::protocol::xproto::InputFocus::POINTER_ROOT, win, 0u32)
        .unwrap();
    conn.warp_pointer(x11rb::NONE, win, 0, 0, 0, 0, 150, 110).unwrap();
    conn.flush().unwrap();
    std::thread::sleep(Duration::from_millis(500));
    let key = |sym: u32| keycode(&conn, sym);
    tap(&conn, root, key(0x77), Duration::from_millis(800)); // w
    tap(&conn, root, key(0x63), Duration::from_millis(50)); // c
    wait_for("the saved camera", &mut child, || std::fs::read_to_string(&cams).ok());
    tap(&conn, root, key(0x70), Duration::from_millis(50)); // p
    wait_for("the screenshot", &mut child, || {
        image::image_dimensions(shots.join("view_0000.png")).ok()
    });
    tap(&conn, root, key(0x67), Duration::from_millis(50)); // g
    tap(&conn, root, key(0x6c), Duration::from_millis(50)); // l
    std::thread::sleep(Duration::from_millis(600));
    tap(&conn, root, key(0xff1b), Duration::from_millis(50)); // Escape
    let t0 = Instant::now();
    while child.try_wait().unwrap().is_none() {
        assert!(t0.elapsed() < Duration::from_secs(120), "Escape did not quit");
        std::thread::sleep(Duration::from_millis(50));
    }
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", text(&o));
    assert!(!text(&o).contains("validation"), "{}", text(&o));

    let saved = std::fs::read_to_string(&cams).unwrap();
    let saved: Vec<Vec<f32>> = saved.lines().map(parse_line).collect();
    assert_eq!(saved.len(), 1, "{saved:?}");
    let (start, target) = (glam::Vec3::new(8.0, 5.0, 9.0), glam::Vec3::new(0.0, 0.8, 0.0));
    let eye = glam::Vec3::new(saved[0][0], saved[0][1], saved[0][2]);
    let moved = eye - start;
    let forward = (target - start).normalize();
    assert!(moved.length() > 0.5, "W moved the eye by {moved:?}");
    assert!(moved.normalize().dot(forward) > 0.999, "along the view: {moved:?}");
    let rec: Vec<Vec<f32>> = std::fs::read_to_string(&rec).unwrap().lines().map(parse_line).collect();
    assert_eq!(rec[0], vec![8.0, 5.0, 9.0, 0.0, 0.8, 0.0, 60.0]);
    assert!(rec.contains(&saved[0]), "the saved camera is one the recording shows");
    assert_eq!(
        image::image_dimensions(shots.join("view_0000.png")).unwrap(),
        (160, 120)
    );
}
