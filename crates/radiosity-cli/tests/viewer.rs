//! End-to-end tests of `radiosity view`: the server's routes and refusals (raw HTTP, so that
//! `..` reaches the server unnormalised), and the viewer page in Debian's headless Chromium
//! driven by `tools/viewer-test.mjs` (playwright-core): colours at known screen positions for
//! each display mode, key-driven movement, the `C` camera JSON rendered as a still, and the
//! screenshot against the PNG of the same camera and exposure.

use glam::DVec3;
use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{channel, Receiver};
use std::time::Duration;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_radiosity"))
}

/// A running `radiosity view`, killed on drop; its stdout lines arrive on `lines`.
struct Server {
    child: Child,
    addr: SocketAddr,
    lines: Receiver<String>,
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Server {
    fn start(glb: &Path) -> Server {
        Server::spawn(&["view", glb.to_str().unwrap()])
    }

    /// Runs the binary with `args` and waits for the line with the viewer's URL.
    fn spawn(args: &[&str]) -> Server {
        let mut child = bin()
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("the binary runs");
        let stdout = child.stdout.take().unwrap();
        let (tx, lines) = channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        let first = lines
            .iter()
            .find(|l| l.starts_with("viewer: "))
            .expect("the server prints its URL");
        let url = first
            .strip_prefix("viewer: http://")
            .and_then(|u| u.strip_suffix('/'))
            .unwrap_or_else(|| panic!("unexpected first line {first:?}"));
        Server {
            child,
            addr: url.parse().expect("an address"),
            lines,
        }
    }

    fn url(&self) -> String {
        format!("http://{}/", self.addr)
    }

    /// Sends a raw request line (and Host header) and returns (status, body).
    fn raw(&self, method: &str, target: &str, host: &str) -> (u16, Vec<u8>) {
        let mut s = TcpStream::connect(self.addr).unwrap();
        write!(
            s,
            "{method} {target} HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\nContent-Length: 0\r\n\r\n"
        )
        .unwrap();
        let mut buf = Vec::new();
        s.read_to_end(&mut buf).unwrap();
        let end = buf
            .windows(4)
            .position(|w| w == b"\r\n\r\n")
            .expect("a header");
        let head = String::from_utf8_lossy(&buf[..end]).to_string();
        let status: u16 = head.split(' ').nth(1).unwrap().parse().unwrap();
        (status, buf[end + 4..].to_vec())
    }

    fn get(&self, target: &str) -> (u16, Vec<u8>) {
        self.raw("GET", target, &self.addr.to_string())
    }
}

fn bake(out: &Path, extra: &[&str]) {
    let o = bin()
        .args([
            "render",
            "--out",
            out.to_str().unwrap(),
            "--display",
            "smooth",
        ])
        .args(extra)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn server_serves_only_its_routes_on_loopback() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("out");
    bake(
        &out,
        &["--patches", "120", "--width", "16", "--height", "16"],
    );
    let glb = out.join("cornell-box.glb");
    // A secret next to the baked file must stay out of reach.
    std::fs::write(out.join("secret.txt"), "do not serve").unwrap();
    let s = Server::start(&glb);
    assert!(s.addr.ip().is_loopback(), "bound to {}", s.addr);

    let (code, body) = s.get("/");
    assert_eq!(code, 200);
    assert!(String::from_utf8_lossy(&body).contains("viewer.js"));
    let (code, body) = s.get("/scene.glb");
    assert_eq!(code, 200);
    assert_eq!(body, std::fs::read(&glb).unwrap());
    let (code, body) = s.get("/vendor/three.module.js");
    assert_eq!(code, 200);
    assert!(body.len() > 10_000);

    for bad in [
        "/../Cargo.toml",
        "/vendor/../../Cargo.toml",
        "/%2e%2e/Cargo.toml",
        "/..%2fCargo.toml",
        "/secret.txt",
        "/cornell-box.glb",
        "/etc/passwd",
        "//etc/passwd",
        "/vendor/",
        "/vendor/../index.html",
        "/nonexistent.js",
    ] {
        let (code, body) = s.get(bad);
        assert_eq!(code, 404, "{bad} gave {code}");
        assert!(!String::from_utf8_lossy(&body).contains("do not serve"));
    }
    assert_eq!(s.raw("DELETE", "/scene.glb", &s.addr.to_string()).0, 405);
    assert_eq!(s.raw("POST", "/camera", &s.addr.to_string()).0, 400);
    // DNS rebinding: a page from another origin that resolves to 127.0.0.1 sends its own Host.
    assert_eq!(s.raw("GET", "/scene.glb", "evil.example:80").0, 403);
    assert_eq!(
        s.raw("GET", "/", &format!("localhost:{}", s.addr.port())).0,
        200
    );

    // Not reachable through another interface of this machine (when it has one).
    let routed = std::net::UdpSocket::bind("0.0.0.0:0")
        .and_then(|u| u.connect("10.255.255.255:9").map(|_| u))
        .and_then(|u| u.local_addr());
    match routed {
        Ok(a) if !a.ip().is_loopback() && !a.ip().is_unspecified() => {
            let other = SocketAddr::new(a.ip(), s.addr.port());
            assert!(
                TcpStream::connect_timeout(&other, Duration::from_secs(2)).is_err(),
                "the viewer answers on {other}"
            );
        }
        _ => eprintln!("no non-loopback interface here: the bind address check above stands"),
    }
}

#[test]
fn render_view_bakes_then_serves() {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("out");
    let s = Server::spawn(&[
        "render",
        "--out",
        out.to_str().unwrap(),
        "--patches",
        "120",
        "--width",
        "16",
        "--height",
        "16",
        "--spp",
        "1",
        "--view",
    ]);
    let (code, body) = s.get("/scene.glb");
    assert_eq!(code, 200);
    assert_eq!(body, std::fs::read(out.join("cornell-box.glb")).unwrap());
}

#[test]
fn view_refuses_bad_files() {
    let t = tempfile::tempdir().unwrap();
    let missing = t.path().join("missing.glb");
    let o = bin()
        .args(["view", missing.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("missing.glb"));
    for (name, bytes) in [
        ("short.glb", &b"glT"[..]),
        ("text.glb", &b"this is not a binary glTF file"[..]),
        ("v1.glb", &b"glTF\x01\x00\x00\x00\x0c\x00\x00\x00"[..]),
    ] {
        let p = t.path().join(name);
        std::fs::write(&p, bytes).unwrap();
        let o = bin().args(["view", p.to_str().unwrap()]).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{name} was accepted");
        assert!(err.contains(name), "{name}: {err}");
    }
}

// ---- the page in Chromium ----

struct Png {
    w: u32,
    h: u32,
    px: Vec<[f64; 3]>,
}

fn load_png(p: &Path) -> Png {
    let img = image::open(p)
        .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
        .to_rgb8();
    Png {
        w: img.width(),
        h: img.height(),
        px: img
            .pixels()
            .map(|p| [p[0] as f64, p[1] as f64, p[2] as f64])
            .collect(),
    }
}

impl Png {
    /// Mean colour of the 5x5 block around (x, y).
    fn at(&self, (x, y): (f64, f64)) -> [f64; 3] {
        let (x, y) = (x.round() as i64, y.round() as i64);
        let mut s = [0.0; 3];
        let mut n = 0.0;
        for dy in -2..=2 {
            for dx in -2..=2 {
                let (px, py) = (x + dx, y + dy);
                assert!(
                    px >= 0 && py >= 0 && px < self.w as i64 && py < self.h as i64,
                    "({x}, {y}) is off the {}x{} screen",
                    self.w,
                    self.h
                );
                let c = self.px[(py as u32 * self.w + px as u32) as usize];
                for k in 0..3 {
                    s[k] += c[k];
                }
                n += 1.0;
            }
        }
        s.map(|v| v / n)
    }
    fn mean(&self) -> [f64; 3] {
        let mut s = [0.0; 3];
        for c in &self.px {
            for k in 0..3 {
                s[k] += c[k];
            }
        }
        s.map(|v| v / self.px.len() as f64)
    }
    fn mean_abs_diff(&self, o: &Png) -> f64 {
        assert_eq!((self.w, self.h), (o.w, o.h));
        let s: f64 = self
            .px
            .iter()
            .zip(&o.px)
            .map(|(a, b)| (0..3).map(|k| (a[k] - b[k]).abs()).sum::<f64>())
            .sum();
        s / (3.0 * self.px.len() as f64)
    }
}

fn luma(c: [f64; 3]) -> f64 {
    0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]
}

/// Pixel position of world point `p` for camera JSON `cam`.
fn project(cam: &serde_json::Value, p: [f64; 3]) -> (f64, f64) {
    let v = |k: &str| {
        DVec3::from(
            <[f64; 3]>::try_from(serde_json::from_value::<Vec<f64>>(cam[k].clone()).unwrap())
                .unwrap(),
        )
    };
    let (eye, at, up) = (v("eye"), v("look_at"), v("up"));
    let forward = (at - eye).normalize();
    let right = forward.cross(up).normalize();
    let up = right.cross(forward);
    let (w, h) = (
        cam["width"].as_f64().unwrap(),
        cam["height"].as_f64().unwrap(),
    );
    let t = (0.5 * cam["fov_y_deg"].as_f64().unwrap().to_radians()).tan();
    let d = DVec3::from(p) - eye;
    let z = d.dot(forward);
    let x = d.dot(right) / (z * t * w / h);
    let y = d.dot(up) / (z * t);
    ((x + 1.0) * 0.5 * w, (1.0 - y) * 0.5 * h)
}

#[test]
fn viewer_in_headless_chromium_shows_the_solution() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let tools = root.join("tools");
    assert!(
        tools.join("node_modules/playwright-core").exists(),
        "playwright-core is not installed: run `npm ci --prefix tools` (scripts/test does this)"
    );
    let chromium = std::env::var("CHROMIUM").unwrap_or_else(|_| "/usr/bin/chromium".into());
    assert!(
        Path::new(&chromium).exists(),
        "{chromium} is missing: install Debian's chromium package (scripts/test does this as root)"
    );
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("out");
    bake(&out, &[]);
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("cornell-box.json")).unwrap()).unwrap();
    let cam = report["camera"].clone();
    let (w, h) = (
        cam["width"].as_u64().unwrap(),
        cam["height"].as_u64().unwrap(),
    );

    let server = Server::start(&out.join("cornell-box.glb"));
    let shots = t.path().join("shots");
    std::fs::create_dir_all(&shots).unwrap();
    let o = Command::new("node")
        .arg(tools.join("viewer-test.mjs"))
        .args([
            &server.url(),
            shots.to_str().unwrap(),
            &w.to_string(),
            &h.to_string(),
        ])
        .env("CHROMIUM", &chromium)
        .output()
        .expect("node runs");
    assert!(
        o.status.success(),
        "viewer-test.mjs failed:\n{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    let result: serde_json::Value =
        serde_json::from_slice(&std::fs::read(shots.join("result.json")).unwrap()).unwrap();
    assert_eq!(result["errors"], serde_json::json!([]), "page errors");
    if let Ok(keep) = std::env::var("RADIOSITY_KEEP_SHOTS") {
        // For the docs: RADIOSITY_KEEP_SHOTS=docs/viewer cargo test --release viewer_in
        std::fs::create_dir_all(&keep).unwrap();
        for f in std::fs::read_dir(&shots).unwrap().flatten() {
            std::fs::copy(f.path(), Path::new(&keep).join(f.file_name())).unwrap();
        }
    }

    let smooth = load_png(&shots.join("smooth.png"));
    assert_eq!((smooth.w as u64, smooth.h as u64), (w, h));
    // Known screen positions of the Cornell box (world points projected with the camera).
    let red = smooth.at(project(&cam, [0.556, 0.3, 0.35]));
    let green = smooth.at(project(&cam, [0.0, 0.3, 0.35]));
    let light = smooth.at(project(&cam, [0.278, 0.5488, 0.279]));
    let back = smooth.at(project(&cam, [0.3, 0.4, 0.559]));
    let floor_near = smooth.at(project(&cam, [0.35, 0.0, 0.20]));
    let floor_far = smooth.at(project(&cam, [0.50, 0.0, 0.03]));
    eprintln!("red {red:?} green {green:?} light {light:?} back {back:?} floor near {floor_near:?} far {floor_far:?}");
    assert!(
        red[0] > 2.5 * red[1] && red[0] > 2.5 * red[2],
        "left wall {red:?}"
    );
    assert!(
        green[1] > 1.3 * green[0] && green[1] > 2.0 * green[2],
        "right wall {green:?}"
    );
    assert!(light.iter().all(|&c| c >= 250.0), "light {light:?}");
    assert!(
        luma(back) > 60.0 && luma(back) < luma(light),
        "back wall {back:?}"
    );
    assert!(
        luma(floor_near) > 1.1 * luma(floor_far),
        "floor near the light {floor_near:?}, far {floor_far:?}"
    );

    // The PNG still of the same camera and exposure.
    let still = load_png(&out.join("cornell-box.png"));
    let (ms, mp) = (smooth.mean(), still.mean());
    eprintln!(
        "mean colour: viewer {ms:?}, PNG {mp:?}, mean abs diff {:.3}",
        smooth.mean_abs_diff(&still)
    );
    for k in 0..3 {
        assert!(
            (ms[k] - mp[k]).abs() < 1.5,
            "mean colour viewer {ms:?} vs PNG {mp:?}"
        );
    }
    assert!(smooth.mean_abs_diff(&still) < 1.5);

    // Flat patches: a different picture with the same overall light.
    let flat = load_png(&shots.join("flat.png"));
    let mf = flat.mean();
    assert!(flat.mean_abs_diff(&smooth) > 1.0, "flat looks like smooth");
    for k in 0..3 {
        assert!(
            (mf[k] - ms[k]).abs() < 0.05 * ms[k] + 2.0,
            "flat mean {mf:?} vs smooth {ms:?}"
        );
    }
    let fred = flat.at(project(&cam, [0.556, 0.3, 0.35]));
    assert!(fred[0] > 2.5 * fred[1], "flat left wall {fred:?}");
    // Wireframe: dark patch outlines across the back wall (patches ~30 pixels wide there).
    let wire = load_png(&shots.join("wireframe.png"));
    let (a, b) = (
        project(&cam, [0.45, 0.45, 0.559]),
        project(&cam, [0.1, 0.1, 0.559]),
    );
    let (mut darker, mut all) = (0, 0);
    for y in a.1 as u32..b.1 as u32 {
        for x in a.0 as u32..b.0 as u32 {
            let i = (y * wire.w + x) as usize;
            all += 1;
            if luma(wire.px[i]) < 0.6 * luma(smooth.px[i]) {
                darker += 1;
            }
        }
    }
    let share = darker as f64 / all as f64;
    eprintln!("share of the back wall darkened by outlines: {share:.3}");
    assert!(share > 0.03, "no outlines ({share})");
    // False colour: the light is the top of the scale (red), the red wall is not red any more.
    let fc = load_png(&shots.join("falsecolour.png"));
    let flight = fc.at(project(&cam, [0.278, 0.5488, 0.279]));
    let fwall = fc.at(project(&cam, [0.556, 0.3, 0.35]));
    eprintln!("false colour: light {flight:?}, left wall {fwall:?}");
    assert!(
        flight[0] > 180.0 && flight[0] > 1.8 * flight[1] && flight[2] < 60.0,
        "light {flight:?}"
    );
    assert!(fwall[2] > fwall[0], "left wall in false colour {fwall:?}");

    // Movement with W: the view changed, and the printed camera says where it went.
    let moved = load_png(&shots.join("moved.png"));
    assert!(
        moved.mean_abs_diff(&smooth) > 3.0,
        "W did not move the camera"
    );
    // recv_timeout, not iter(): a server that never prints must fail the test, not hang it.
    let printed = std::iter::from_fn(|| server.lines.recv_timeout(Duration::from_secs(10)).ok())
        .find_map(|l| l.strip_prefix("camera: ").map(str::to_string))
        .expect("the server printed the camera");
    let new_cam: serde_json::Value = serde_json::from_str(&printed).unwrap();
    for key in ["eye", "look_at", "up"] {
        for k in 0..3 {
            let (a, b) = (new_cam[key][k].as_f64(), result["camera"][key][k].as_f64());
            assert_eq!(
                a, b,
                "{key}: server printed {new_cam}, page has {}",
                result["camera"]
            );
        }
    }
    let z = |c: &serde_json::Value| c["eye"][2].as_f64().unwrap();
    assert!(
        z(&new_cam) > z(&cam) + 0.05,
        "eye {} -> {}",
        cam["eye"],
        new_cam["eye"]
    );
    for k in 0..2 {
        assert!(
            (new_cam["eye"][k].as_f64().unwrap() - cam["eye"][k].as_f64().unwrap()).abs() < 1e-3
        );
    }
    // ... and it renders as the same still.
    let cam_file = t.path().join("moved.camera.json");
    std::fs::write(&cam_file, &printed).unwrap();
    let out2 = t.path().join("out2");
    let scale = report["exposure_scale"].as_f64().unwrap().to_string();
    bake(
        &out2,
        &[
            "--camera",
            cam_file.to_str().unwrap(),
            "--exposure-scale",
            &scale,
        ],
    );
    let still2 = load_png(&out2.join("cornell-box.png"));
    let d = moved.mean_abs_diff(&still2);
    eprintln!("moved view vs still from the printed camera: mean abs diff {d:.3}");
    assert!(d < 1.5, "the printed camera renders another view ({d})");
}

// ---- faults: hostile or careless clients (issue 15) ----

/// Sends `bytes` to `addr` and reads the whole answer, all within `limit`: (status, body), or
/// the I/O error (a timeout included) that stopped it. The deadline is what the fault tests
/// assert: another client must not be able to make this one wait.
fn exchange(addr: SocketAddr, bytes: &[u8], limit: Duration) -> std::io::Result<(u16, Vec<u8>)> {
    let start = std::time::Instant::now();
    let mut s = TcpStream::connect_timeout(&addr, limit)?;
    s.set_write_timeout(Some(limit))?;
    s.write_all(bytes)?;
    let mut buf = Vec::new();
    let mut chunk = [0u8; 64 * 1024];
    loop {
        let left = limit.saturating_sub(start.elapsed());
        if left.is_zero() {
            return Err(std::io::ErrorKind::TimedOut.into());
        }
        s.set_read_timeout(Some(left))?;
        match s.read(&mut chunk)? {
            0 => break,
            n => buf.extend_from_slice(&chunk[..n]),
        }
    }
    let end = buf
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .ok_or(std::io::ErrorKind::InvalidData)?;
    let head = String::from_utf8_lossy(&buf[..end]).to_string();
    let status = head
        .split(' ')
        .nth(1)
        .and_then(|c| c.parse().ok())
        .ok_or(std::io::ErrorKind::InvalidData)?;
    Ok((status, buf[end + 4..].to_vec()))
}

impl Server {
    /// `GET target`, answered completely within one second (or the test fails).
    fn get_within_a_second(&self, target: &str) -> (u16, Vec<u8>) {
        let req = format!(
            "GET {target} HTTP/1.1\r\nHost: {}\r\nConnection: close\r\n\r\n",
            self.addr
        );
        let start = std::time::Instant::now();
        let answer = exchange(self.addr, req.as_bytes(), Duration::from_secs(1))
            .unwrap_or_else(|e| panic!("GET {target} not answered within a second: {e}"));
        eprintln!("GET {target}: {:?}", start.elapsed());
        answer
    }

    /// `POST /camera` with `body` and, when given, an `Origin` header.
    fn post_camera(&self, body: &str, origin: Option<&str>) -> (u16, Vec<u8>) {
        let origin = origin
            .map(|o| format!("Origin: {o}\r\n"))
            .unwrap_or_default();
        let req = format!(
            "POST /camera HTTP/1.1\r\nHost: {}\r\n{origin}Content-Type: application/json\r\n\
             Content-Length: {}\r\nConnection: close\r\n\r\n{body}",
            self.addr,
            body.len()
        );
        exchange(self.addr, req.as_bytes(), Duration::from_secs(5)).expect("an answer")
    }

    /// Threads of the server process (Linux), to see that a flood does not grow them.
    fn threads(&self) -> Option<usize> {
        let status = std::fs::read_to_string(format!("/proc/{}/status", self.child.id())).ok()?;
        status
            .lines()
            .find_map(|l| l.strip_prefix("Threads:"))
            .and_then(|n| n.trim().parse().ok())
    }
}

/// A small baked scene in a fresh folder: (folder guard, the .glb).
fn small_glb() -> (tempfile::TempDir, PathBuf) {
    let t = tempfile::tempdir().unwrap();
    let out = t.path().join("out");
    bake(
        &out,
        &[
            "--patches",
            "60",
            "--width",
            "8",
            "--height",
            "8",
            "--spp",
            "1",
        ],
    );
    let glb = out.join("cornell-box.glb");
    (t, glb)
}

/// True when the peer has closed `s` (EOF or reset), waiting at most `wait`.
fn closed_by_peer(s: &TcpStream, wait: Duration) -> bool {
    s.set_read_timeout(Some(wait)).unwrap();
    let mut buf = [0u8; 4096];
    let mut r = s;
    loop {
        match r.read(&mut buf) {
            Ok(0) => return true,
            // An error answer before the close is fine: keep reading to the close.
            Ok(_) => continue,
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                return false
            }
            Err(_) => return true,
        }
    }
}

#[test]
fn stalled_post_does_not_block_other_clients() {
    let (_t, glb) = small_glb();
    let s = Server::start(&glb);
    // A body announced and never sent, and a request line never finished.
    let mut stalled_body = TcpStream::connect(s.addr).unwrap();
    write!(
        stalled_body,
        "POST /camera HTTP/1.1\r\nHost: {}\r\nContent-Length: 10000\r\n\r\n{{",
        s.addr
    )
    .unwrap();
    let mut stalled_head = TcpStream::connect(s.addr).unwrap();
    write!(stalled_head, "GET / HT").unwrap();
    std::thread::sleep(Duration::from_millis(200));
    for _ in 0..3 {
        let (code, body) = s.get_within_a_second("/");
        assert_eq!(code, 200);
        assert!(String::from_utf8_lossy(&body).contains("viewer.js"));
        let (code, body) = s.get_within_a_second("/scene.glb");
        assert_eq!(code, 200);
        assert_eq!(body, std::fs::read(&glb).unwrap());
    }
    // A body over the limit is refused from its Content-Length, without waiting for it.
    let req = format!(
        "POST /camera HTTP/1.1\r\nHost: {}\r\nContent-Length: 100000000\r\n\r\n",
        s.addr
    );
    let (code, _) = exchange(s.addr, req.as_bytes(), Duration::from_secs(1))
        .expect("an oversized body refused at once");
    assert_eq!(code, 413);
    // The stalled clients are dropped once their time is up (the server's read timeout).
    let start = std::time::Instant::now();
    assert!(
        closed_by_peer(&stalled_body, Duration::from_secs(15)),
        "a stalled body is held open"
    );
    assert!(
        closed_by_peer(&stalled_head, Duration::from_secs(15)),
        "a stalled header is held open"
    );
    eprintln!("stalled clients closed after {:?} more", start.elapsed());
    assert_eq!(s.get_within_a_second("/").0, 200);
}

#[test]
fn idle_connection_flood_leaves_the_server_serving() {
    let (_t, glb) = small_glb();
    let s = Server::start(&glb);
    let before = s.threads();
    // A few hundred idle connections: no byte sent (the kind that exhausted tiny_http at
    // ~1,570); kept within a default soft fd limit of 1024 for this test process.
    let idle: Vec<TcpStream> = (0..400)
        .map(|i| {
            TcpStream::connect_timeout(&s.addr, Duration::from_secs(2))
                .unwrap_or_else(|e| panic!("connection {i}: {e}"))
        })
        .collect();
    std::thread::sleep(Duration::from_millis(300));
    let during = s.threads();
    for _ in 0..3 {
        assert_eq!(s.get_within_a_second("/").0, 200);
        assert_eq!(s.get_within_a_second("/scene.glb").0, 200);
    }
    eprintln!("server threads: {before:?} before the flood, {during:?} during it");
    if let (Some(b), Some(d)) = (before, during) {
        assert!(d <= b + 8, "threads grew with the flood: {b} -> {d}");
    }
    // The server holds a bounded number of them: the others were closed on its side.
    let open = idle
        .iter()
        .filter(|c| !closed_by_peer(c, Duration::from_millis(5)))
        .count();
    eprintln!("idle connections still open on the server: {open} of 400");
    assert!(open <= 64, "{open} idle connections held");
    drop(idle);
    assert_eq!(s.get_within_a_second("/").0, 200);
}

#[test]
fn glb_swapped_for_a_symlink_is_refused() {
    let (t, baked) = small_glb();
    let dir = t.path().join("serve");
    std::fs::create_dir_all(&dir).unwrap();
    let glb = dir.join("scene.glb");
    std::fs::copy(&baked, &glb).unwrap();
    // A secret that even looks like a .glb, so that only the symlink check can refuse it.
    let secret = t.path().join("secret.glb");
    std::fs::write(&secret, b"glTF\x02\x00\x00\x00 do not serve").unwrap();
    let s = Server::start(&glb);
    assert_eq!(s.get("/scene.glb").0, 200);

    for target in [secret.as_path(), Path::new("/etc/passwd")] {
        let link = dir.join("link.tmp");
        std::os::unix::fs::symlink(target, &link).unwrap();
        std::fs::rename(&link, &glb).unwrap();
        let (code, body) = s.get("/scene.glb");
        assert!(code >= 400, "{} served through a symlink", target.display());
        let body = String::from_utf8_lossy(&body);
        assert!(
            !body.contains("do not serve") && !body.contains("root:"),
            "{body}"
        );
    }
    // Something that is not a glTF any more (a half-written file, a directory) is refused too.
    std::fs::remove_file(&glb).unwrap();
    std::fs::write(&glb, b"not a glb").unwrap();
    assert!(s.get("/scene.glb").0 >= 400);
    std::fs::remove_file(&glb).unwrap();
    std::fs::create_dir(&glb).unwrap();
    assert!(s.get("/scene.glb").0 >= 400);
    std::fs::remove_dir(&glb).unwrap();
    // A re-bake (a new regular file renamed into place) is served again.
    let fresh = dir.join("fresh.tmp");
    std::fs::copy(&baked, &fresh).unwrap();
    std::fs::rename(&fresh, &glb).unwrap();
    let (code, body) = s.get("/scene.glb");
    assert_eq!(code, 200);
    assert_eq!(body, std::fs::read(&baked).unwrap());
}

#[test]
fn symlink_given_at_start_is_served() {
    // A link the user names on the command line is theirs: it is resolved once at start-up.
    let (t, baked) = small_glb();
    let link = t.path().join("link.glb");
    std::os::unix::fs::symlink(&baked, &link).unwrap();
    let s = Server::start(&link);
    let (code, body) = s.get("/scene.glb");
    assert_eq!(code, 200);
    assert_eq!(body, std::fs::read(&baked).unwrap());
}

#[test]
fn huge_header_is_refused_and_the_server_keeps_serving() {
    let (_t, glb) = small_glb();
    let s = Server::start(&glb);
    let mut req = format!("GET / HTTP/1.1\r\nHost: {}\r\nX-Big: ", s.addr).into_bytes();
    req.resize(req.len() + (1 << 20), b'a');
    req.extend_from_slice(b"\r\n\r\n");
    // Refused: a 431 answer, or the connection closed under the client while it writes.
    match exchange(s.addr, &req, Duration::from_secs(5)) {
        Ok((code, _)) => assert_eq!(code, 431),
        Err(e) => {
            assert!(
                matches!(
                    e.kind(),
                    std::io::ErrorKind::ConnectionReset | std::io::ErrorKind::BrokenPipe
                ),
                "{e}"
            );
        }
    }
    // Many small header lines add up to the same limit.
    let mut req = format!("GET / HTTP/1.1\r\nHost: {}\r\n", s.addr);
    for i in 0..20_000 {
        req.push_str(&format!("X-{i}: a\r\n"));
    }
    req.push_str("\r\n");
    if let Ok((code, _)) = exchange(s.addr, req.as_bytes(), Duration::from_secs(5)) {
        assert_eq!(code, 431);
    }
    assert_eq!(s.get_within_a_second("/").0, 200);
}

#[test]
fn cross_origin_camera_post_is_refused() {
    let (_t, glb) = small_glb();
    let report = glb.with_extension("json");
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(report).unwrap()).unwrap();
    let cam = report["camera"].to_string();
    let s = Server::start(&glb);
    let port = s.addr.port();
    for evil in [
        "http://evil.example".to_string(),
        "null".to_string(),
        format!("http://127.0.0.1:{}", port.wrapping_add(1)),
        format!("https://127.0.0.1:{port}"),
        format!("http://127.0.0.1:{port}.evil.example"),
    ] {
        let (code, _) = s.post_camera(&cam, Some(&evil));
        assert_eq!(code, 403, "Origin {evil} accepted");
    }
    // The page's own origin (either name) and a client that sends none (curl) are accepted;
    // only they print a camera.
    for origin in [
        Some(format!("http://127.0.0.1:{port}")),
        Some(format!("http://localhost:{port}")),
        None,
    ] {
        let (code, body) = s.post_camera(&cam, origin.as_deref());
        assert_eq!(
            code,
            200,
            "Origin {origin:?}: {}",
            String::from_utf8_lossy(&body)
        );
    }
    let printed: Vec<String> =
        std::iter::from_fn(|| s.lines.recv_timeout(Duration::from_secs(2)).ok())
            .filter(|l| l.starts_with("camera: "))
            .collect();
    assert_eq!(printed.len(), 3, "{printed:?}");
}

#[test]
fn viewer_shows_a_baked_lightmap_as_the_gather_still_shows_the_scene() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let tools = root.join("tools");
    let chromium = std::env::var("CHROMIUM").unwrap_or_else(|_| "/usr/bin/chromium".into());
    assert!(Path::new(&chromium).exists(), "{chromium} is missing");
    let t = tempfile::tempdir().unwrap();
    let run = |args: &[&str]| {
        let o = bin().args(args).output().unwrap();
        assert!(
            o.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    };
    let s = t.path().join("scene");
    run(&[
        "scene",
        "cornell-box",
        "--glb",
        "--out",
        s.to_str().unwrap(),
    ]);
    let input = s.join("cornell-box.glb");
    let b = t.path().join("baked");
    run(&[
        "bake",
        input.to_str().unwrap(),
        "--out",
        b.to_str().unwrap(),
        "--lightmap-size",
        "256",
        "--bake-accuracy",
        "0.05",
        "--bake",
        "both",
    ]);
    // The exposure and camera the viewer starts with, from the baked file.
    let glb = std::fs::read(b.join("cornell-box.glb")).unwrap();
    let json_len = u32::from_le_bytes(glb[12..16].try_into().unwrap()) as usize;
    let doc: serde_json::Value = serde_json::from_slice(&glb[20..20 + json_len]).unwrap();
    let info = &doc["extras"]["radiosity"];
    let exposure = info["exposure_scale"].as_f64().unwrap();
    let cam = info["camera"].clone();
    let (w, h) = (
        cam["width"].as_u64().unwrap(),
        cam["height"].as_u64().unwrap(),
    );
    // The final-gather still of the same scene, camera and exposure.
    let r = t.path().join("still");
    run(&[
        "render",
        input.to_str().unwrap(),
        "--out",
        r.to_str().unwrap(),
        "--display",
        "gather",
        "--exposure-scale",
        &exposure.to_string(),
        "--spp",
        "4",
    ]);
    // A screenshot of the viewer serving `glb` in `mode`.
    let shoot = |glb: &Path, mode: &str| {
        let server = Server::start(glb);
        let png = t.path().join(format!("{mode}.png"));
        let o = Command::new("node")
            .arg(tools.join("viewer-shot.mjs"))
            .args([
                &server.url(),
                mode,
                &w.to_string(),
                &h.to_string(),
                png.to_str().unwrap(),
            ])
            .env("CHROMIUM", &chromium)
            .output()
            .expect("node runs");
        assert!(
            o.status.success(),
            "viewer-shot.mjs failed:\n{}\n{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        let result: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(result["errors"], serde_json::json!([]), "page errors");
        assert_eq!(result["apiError"], serde_json::Value::Null);
        assert_eq!(result["mode"], mode);
        load_png(&png)
    };
    let shots: Vec<Png> = ["lightmap", "irradiance", "vertex"]
        .iter()
        .map(|mode| shoot(&b.join("cornell-box.glb"), mode))
        .collect();
    let still = load_png(&r.join("cornell-box.png"));
    let lit = &shots[0];
    let (ml, ms) = (lit.mean(), still.mean());
    let diff = lit.mean_abs_diff(&still);
    eprintln!("lightmap view {ml:?}, gather still {ms:?}, mean abs diff {diff:.2}");
    for k in 0..3 {
        assert!(
            (ml[k] - ms[k]).abs() < 2.0,
            "mean colour: lightmap view {ml:?} vs gather still {ms:?}"
        );
    }
    assert!(diff < 4.0, "mean abs difference {diff:.2} of 255");
    // Colour bleeding is in the lightmap: the red wall, seen as irradiance (white surfaces),
    // tints the floor next to it red; the raw irradiance view is brighter than the albedo one.
    let floor_by_red = shots[1].at(project(&cam, [0.5, 0.0, 0.3]));
    assert!(
        floor_by_red[0] > floor_by_red[2] * 1.05,
        "floor by the red wall {floor_by_red:?}"
    );
    assert!(
        luma(shots[1].mean()) > luma(ml),
        "irradiance view not brighter than the lit view"
    );
    // The vertex view shows albedo x E / pi at the exposure, E interpolated over each
    // triangle from the vertex bake's _IRRADIANCE: at points of the floor, the value the
    // file's floor vertices give there.
    let bin_at = 20 + json_len + 8;
    let floor = vertex_bake_of(&doc, &glb[bin_at..], "floor");
    let albedo = floor.albedo;
    let srgb = |c: f64| {
        let c = c.clamp(0.0, 1.0);
        255.0
            * if c <= 0.0031308 {
                12.92 * c
            } else {
                1.055 * c.powf(1.0 / 2.4) - 0.055
            }
    };
    let mut checked = 0;
    for p in [
        [0.45, 0.0, 0.1],
        [0.5, 0.0, 0.3],
        [0.05, 0.0, 0.3],
        [0.1, 0.0, 0.05],
    ] {
        let Some(e) = floor.irradiance_at(p) else {
            continue;
        };
        let want: Vec<f64> = (0..3)
            .map(|k| albedo[k] * e[k] * exposure / std::f64::consts::PI)
            .collect();
        if want.iter().any(|&v| v > 0.95) {
            continue; // clipped: nothing to compare
        }
        let got = shots[2].at(project(&cam, p));
        let lit = shots[0].at(project(&cam, p));
        eprintln!(
            "vertex view at {p:?}: {got:?} (the lightmap view {lit:?}), want {want:?} (linear)"
        );
        for k in 0..3 {
            assert!(
                (got[k] - srgb(want[k])).abs() < 3.0,
                "vertex view at {p:?}: {got:?}, the vertex bake gives {:?}",
                want.iter().map(|&v| srgb(v)).collect::<Vec<_>>()
            );
        }
        checked += 1;
    }
    assert!(checked >= 2, "only {checked} floor points to compare");
    // A paged lightmap (the same density in pages of 128 texels: each material reads its
    // page's texture) looks as the one-page lightmap does.
    let texel = 1.0
        / serde_json::from_slice::<serde_json::Value>(
            &std::fs::read(b.join("cornell-box-bake.json")).unwrap(),
        )
        .unwrap()["texels_per_metre"]
            .as_f64()
            .unwrap();
    let pb = t.path().join("paged");
    run(&[
        "bake",
        input.to_str().unwrap(),
        "--out",
        pb.to_str().unwrap(),
        "--texel-size",
        &texel.to_string(),
        "--lightmap-size",
        "128",
        "--bake-accuracy",
        "0.05",
    ]);
    assert!(
        pb.join("cornell-box-lightmap-3.png").is_file(),
        "fewer than 4 pages"
    );
    let paged = shoot(&pb.join("cornell-box.glb"), "lightmap");
    let (mp, diff) = (paged.mean(), paged.mean_abs_diff(lit));
    eprintln!("paged lightmap view {mp:?}, one page {ml:?}, mean abs diff {diff:.2}");
    for k in 0..3 {
        assert!(
            (mp[k] - ml[k]).abs() < 2.0,
            "mean colour: paged {mp:?} vs one page {ml:?}"
        );
    }
    assert!(diff < 4.0, "mean abs difference {diff:.2} of 255");
}

/// A mesh's vertex bake as the .glb holds it: world positions (its node untransformed),
/// _IRRADIANCE per vertex, its triangles and its material's base colour.
struct VertexBake {
    positions: Vec<[f64; 3]>,
    irradiance: Vec<[f64; 3]>,
    triangles: Vec<[usize; 3]>,
    albedo: [f64; 3],
}

impl VertexBake {
    /// E at a point of the mesh (in its plane, found by x and z), interpolated over the
    /// triangle that holds it.
    fn irradiance_at(&self, p: [f64; 3]) -> Option<[f64; 3]> {
        for t in &self.triangles {
            let [a, b, c] = t.map(|i| self.positions[i]);
            let det = (b[0] - a[0]) * (c[2] - a[2]) - (c[0] - a[0]) * (b[2] - a[2]);
            if det.abs() < 1e-12 {
                continue;
            }
            let u = ((p[0] - a[0]) * (c[2] - a[2]) - (c[0] - a[0]) * (p[2] - a[2])) / det;
            let v = ((b[0] - a[0]) * (p[2] - a[2]) - (p[0] - a[0]) * (b[2] - a[2])) / det;
            if u >= 0.0 && v >= 0.0 && u + v <= 1.0 {
                let e = t.map(|i| self.irradiance[i]);
                return Some(
                    [0, 1, 2].map(|k| (1.0 - u - v) * e[0][k] + u * e[1][k] + v * e[2][k]),
                );
            }
        }
        None
    }
}

/// Reads the vertex bake of the mesh of the node named `name` (one primitive).
fn vertex_bake_of(doc: &serde_json::Value, bin: &[u8], name: &str) -> VertexBake {
    let node = doc["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|n| n["name"] == name)
        .unwrap_or_else(|| panic!("no node {name}"));
    for k in ["matrix", "translation", "rotation", "scale"] {
        assert!(node.get(k).is_none(), "node {name} has a {k}");
    }
    let prim = &doc["meshes"][node["mesh"].as_u64().unwrap() as usize]["primitives"][0];
    let floats = |accessor: &serde_json::Value| -> Vec<[f64; 3]> {
        let a = &doc["accessors"][accessor.as_u64().unwrap() as usize];
        assert_eq!(a["componentType"], 5126);
        assert_eq!(a["type"], "VEC3");
        let v = &doc["bufferViews"][a["bufferView"].as_u64().unwrap() as usize];
        let start = v["byteOffset"].as_u64().unwrap_or(0) + a["byteOffset"].as_u64().unwrap_or(0);
        let stride = v["byteStride"].as_u64().unwrap_or(12);
        (0..a["count"].as_u64().unwrap())
            .map(|i| {
                let o = (start + i * stride) as usize;
                [0, 1, 2].map(|k| {
                    f32::from_le_bytes(bin[o + 4 * k..o + 4 * k + 4].try_into().unwrap()) as f64
                })
            })
            .collect()
    };
    let positions = floats(&prim["attributes"]["POSITION"]);
    let irradiance = floats(&prim["attributes"]["_IRRADIANCE"]);
    let a = &doc["accessors"][prim["indices"].as_u64().unwrap() as usize];
    let v = &doc["bufferViews"][a["bufferView"].as_u64().unwrap() as usize];
    let start =
        (v["byteOffset"].as_u64().unwrap_or(0) + a["byteOffset"].as_u64().unwrap_or(0)) as usize;
    let index = |i: usize| -> usize {
        match a["componentType"].as_u64().unwrap() {
            5121 => bin[start + i] as usize,
            5123 => u16::from_le_bytes(bin[start + 2 * i..start + 2 * i + 2].try_into().unwrap())
                as usize,
            5125 => u32::from_le_bytes(bin[start + 4 * i..start + 4 * i + 4].try_into().unwrap())
                as usize,
            c => panic!("index component type {c}"),
        }
    };
    let n = a["count"].as_u64().unwrap() as usize;
    let triangles = (0..n / 3)
        .map(|t| [index(3 * t), index(3 * t + 1), index(3 * t + 2)])
        .collect();
    let m = &doc["materials"][prim["material"].as_u64().unwrap() as usize];
    let f = &m["pbrMetallicRoughness"]["baseColorFactor"];
    let albedo = [0, 1, 2].map(|k| f[k].as_f64().unwrap_or(1.0));
    VertexBake {
        positions,
        irradiance,
        triangles,
        albedo,
    }
}
