//! `radiosity view`: a small HTTP server on the loopback interface that serves the browser
//! viewer (`viewer/index.html`, `viewer/viewer.js`, three.js embedded by build.rs) and one baked
//! `.glb` file as `/scene.glb`.
//!
//! Security model: the server binds 127.0.0.1 only, answers only the fixed routes below (exact
//! matches: no directory listing, no file-system lookup from the URL, so `..` and encoded
//! variants can only ever give 404), refuses requests whose `Host` header is not the loopback
//! address it listens on (DNS-rebinding), and reads the `.glb` afresh on each request so that a
//! re-bake shows on reload.
//!
//! Routes: `GET /` (the page), `GET /viewer.js`, `GET /viewer.css`, `GET /scene.glb`,
//! `GET /vendor/...` (three.js), `POST /camera` (the viewer's `C` key: a camera JSON, validated
//! and printed on stdout so that it can be pasted into `radiosity render --camera`).

use anyhow::{bail, Context as _, Result};
use radiosity::scene::Camera;
use std::io::{Read as _, Write as _};
use std::path::{Path, PathBuf};

mod vendor {
    include!(concat!(env!("OUT_DIR"), "/vendor.rs"));
}

const INDEX_HTML: &str = include_str!("../viewer/index.html");
const VIEWER_JS: &str = include_str!("../viewer/viewer.js");
const VIEWER_CSS: &str = include_str!("../viewer/viewer.css");

/// Largest camera JSON the server accepts.
const MAX_BODY: u64 = 16 * 1024;

/// Reads `path` and checks that it is a binary glTF 2.0 (magic and version), naming the file
/// if not. Returns the PNG's exposure scale recorded in its `extras.radiosity`, if any.
fn check_glb(path: &Path) -> Result<Option<f64>> {
    let bytes = std::fs::read(path)
        .with_context(|| format!("{}: cannot open the baked scene", path.display()))?;
    if bytes.len() < 12 {
        bail!(
            "{}: too short to be a .glb file (truncated?)",
            path.display()
        );
    }
    if &bytes[0..4] != b"glTF" {
        bail!(
            "{}: not a binary glTF (.glb) file; give the NAME.glb that `radiosity render` wrote",
            path.display()
        );
    }
    let version = u32::from_le_bytes(bytes[4..8].try_into().unwrap());
    if version != 2 {
        bail!(
            "{}: glTF version {version}; the viewer reads glTF 2.0",
            path.display()
        );
    }
    let exposure = || -> Option<f64> {
        let len = u32::from_le_bytes(bytes.get(12..16)?.try_into().ok()?) as usize;
        if bytes.get(16..20)? != b"JSON" {
            return None;
        }
        let doc: serde_json::Value = serde_json::from_slice(bytes.get(20..20 + len)?).ok()?;
        doc["extras"]["radiosity"]["exposure_scale"].as_f64()
    };
    Ok(exposure())
}

/// What a request gets back.
enum Reply {
    Bytes(&'static str, Vec<u8>),
    Static(&'static str, &'static [u8]),
    Status(u16, &'static str),
}

/// The route table: exact paths only.
fn route(method: &tiny_http::Method, path: &str, glb: &Path) -> Reply {
    use tiny_http::Method::{Get, Head};
    if !matches!(method, Get | Head) {
        return Reply::Status(405, "method not allowed\n");
    }
    match path {
        "/" | "/index.html" => Reply::Static("text/html; charset=utf-8", INDEX_HTML.as_bytes()),
        "/viewer.js" => Reply::Static("text/javascript; charset=utf-8", VIEWER_JS.as_bytes()),
        "/viewer.css" => Reply::Static("text/css; charset=utf-8", VIEWER_CSS.as_bytes()),
        "/scene.glb" => match std::fs::read(glb) {
            Ok(b) => Reply::Bytes("model/gltf-binary", b),
            Err(_) => Reply::Status(500, "cannot read the baked scene file\n"),
        },
        _ => match vendor::VENDOR.iter().find(|(p, _)| *p == path) {
            Some((p, bytes)) => Reply::Static(
                if p.ends_with(".js") {
                    "text/javascript; charset=utf-8"
                } else {
                    "text/plain; charset=utf-8"
                },
                bytes,
            ),
            None => Reply::Status(404, "not found\n"),
        },
    }
}

fn header(name: &str, value: &str) -> tiny_http::Header {
    tiny_http::Header::from_bytes(name.as_bytes(), value.as_bytes()).expect("ASCII header")
}

fn respond(req: tiny_http::Request, status: u16, content_type: &str, body: &[u8]) {
    // A Content-Length instead of chunked transfer for large bodies: simpler for clients.
    let r = tiny_http::Response::from_data(body.to_vec())
        .with_chunked_threshold(usize::MAX)
        .with_status_code(status)
        .with_header(header("Content-Type", content_type))
        .with_header(header("Cache-Control", "no-store"))
        .with_header(header("X-Content-Type-Options", "nosniff"));
    // A client that went away is not an error of the server.
    let _ = req.respond(r);
}

/// Serves the viewer for `glb` on 127.0.0.1:`port` (0: a free port) until the process is
/// stopped. Prints the URL (and every camera the viewer sends) on stdout.
pub fn serve(glb: &Path, port: u16) -> Result<()> {
    let exposure_scale = check_glb(glb)?.unwrap_or(1.0);
    if let Some(why) = vendor::MISSING {
        bail!(
            "this radiosity binary was built without the viewer's three.js files ({why}); \
             install Node.js with npm and rebuild (cargo build --release)"
        );
    }
    let glb: PathBuf = glb.to_path_buf();
    let server = tiny_http::Server::http(("127.0.0.1", port)).map_err(|e| {
        anyhow::anyhow!("cannot listen on 127.0.0.1:{port}: {e}; choose another --port or 0")
    })?;
    let addr = server
        .server_addr()
        .to_ip()
        .context("the server has no IP address")?;
    let allowed_hosts = [
        format!("127.0.0.1:{}", addr.port()),
        format!("localhost:{}", addr.port()),
    ];
    say!("viewer: http://{addr}/");
    say!("serving {} (Ctrl-C stops)", glb.display());
    for mut req in server.incoming_requests() {
        let host_ok = req
            .headers()
            .iter()
            .find(|h| h.field.equiv("Host"))
            .is_some_and(|h| allowed_hosts.iter().any(|a| h.value.as_str() == a));
        if !host_ok {
            respond(
                req,
                403,
                "text/plain",
                b"forbidden: unexpected Host header\n",
            );
            continue;
        }
        let path = req.url().split(['?', '#']).next().unwrap_or("").to_string();
        if path == "/camera" && *req.method() == tiny_http::Method::Post {
            let mut body = String::new();
            let read = req.as_reader().take(MAX_BODY + 1).read_to_string(&mut body);
            if read.is_err() || body.len() as u64 > MAX_BODY {
                respond(
                    req,
                    400,
                    "text/plain",
                    b"camera JSON too long or not UTF-8\n",
                );
                continue;
            }
            match Camera::from_json(&body, "camera from the viewer") {
                Ok(cam) => {
                    let json = serde_json::to_string(&cam).expect("plain data");
                    say!("camera: {json}");
                    say!(
                        "  (save it as view.camera.json, then: radiosity render --camera view.camera.json \
                         --exposure-scale {exposure_scale} for a still with the viewer's exposure at 0 EV)"
                    );
                    let _ = std::io::stdout().flush();
                    respond(req, 200, "application/json", json.as_bytes());
                }
                Err(e) => respond(req, 400, "text/plain", format!("{e}\n").as_bytes()),
            }
            continue;
        }
        // tiny_http sends no body for HEAD itself.
        match route(req.method(), &path, &glb) {
            Reply::Bytes(ct, b) => respond(req, 200, ct, &b),
            Reply::Static(ct, b) => respond(req, 200, ct, b),
            Reply::Status(code, msg) => respond(req, code, "text/plain", msg.as_bytes()),
        }
    }
    Ok(())
}
