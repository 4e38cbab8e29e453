//! `radiosity view`: a small HTTP server on the loopback interface that serves the browser
//! viewer (`viewer/index.html`, `viewer/viewer.js`, three.js embedded by build.rs) and one baked
//! `.glb` file as `/scene.glb`.
//!
//! Routes: `GET /` (the page), `GET /viewer.js`, `GET /viewer.css`, `GET /scene.glb`,
//! `GET /vendor/...` (three.js), `POST /camera` (the viewer's `C` key: a camera JSON, validated
//! and printed on stdout so that it can be pasted into `radiosity render --camera`). `HEAD`
//! works wherever `GET` does. Every answer closes its connection.
//!
//! Security model: the server binds 127.0.0.1 only and answers only the fixed routes above
//! (exact matches: no directory listing, no file-system lookup from the URL, so `..` and encoded
//! variants can only ever give 404). It refuses requests whose `Host` header is not the
//! loopback address it listens on (DNS rebinding), and a `POST /camera` whose `Origin`, when
//! sent, is not the page's own (another site's page posting cameras into the terminal). The
//! `.glb` is read afresh on each request so that a re-bake shows on reload, but only while it is
//! still a regular file at the path resolved at start-up that starts with the glTF magic: a
//! symbolic link swapped in later (to /etc/passwd, say) is refused, not followed.
//!
//! No client can stall or exhaust it. This is a hand-written server on `std::net` rather than
//! tiny_http, which read request bodies on its single dispatching thread without a timeout (one
//! stalled POST blocked every client), buffered headers without a limit, and started a thread
//! per connection (a flood of idle connections made it fail to start threads and panic, leaving
//! a dead listener in a live process). Here:
//! - a fixed pool of [`WORKERS`] threads, started up front (the command fails if they cannot
//!   be), handles one connection each, so requests are served concurrently with bounded threads;
//! - the request head (at most [`MAX_HEAD`] bytes, else 431) and the body (POST /camera only, at
//!   most [`MAX_BODY`] bytes from its `Content-Length`, else 413) must both arrive within
//!   [`READ_TIME`] of the connection's start (else 408): a deadline for the whole request, not a
//!   per-read timeout, so that a client trickling one byte at a time is dropped as well;
//! - at most [`WORKERS`] connections are open at once; when a new one arrives at that limit, the
//!   oldest connection still sending its request is closed to make room (idle and slow clients
//!   are the ones a flood consists of; a normal request is read in microseconds). Only when
//!   every slot is busy answering is the newcomer closed instead;
//! - answers are written with a per-write timeout and an overall [`WRITE_TIME`] deadline, in
//!   chunks streamed from the embedded files or the `.glb` (no copy of the `.glb` in memory).

use anyhow::{bail, Context as _, Result};
use radiosity::scene::Camera;
use std::collections::HashMap;
use std::fs::File;
use std::io::{ErrorKind, Read, Write};
use std::net::{Shutdown, TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::sync::mpsc::{sync_channel, Receiver};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

mod vendor {
    include!(concat!(env!("OUT_DIR"), "/vendor.rs"));
}

const INDEX_HTML: &str = include_str!("../viewer/index.html");
const VIEWER_JS: &str = include_str!("../viewer/viewer.js");
const VIEWER_CSS: &str = include_str!("../viewer/viewer.css");

/// Largest camera JSON the server accepts (a real one is about 200 bytes).
const MAX_BODY: usize = 16 * 1024;
/// Largest request line plus headers (a browser sends well under 2 KiB).
const MAX_HEAD: usize = 16 * 1024;
/// Worker threads, which is also the number of connections open at once: a browser opens about
/// six at a time, so this leaves room for several tabs and scripts.
const WORKERS: usize = 32;
/// Time from accepting a connection to having its whole request (head and body).
const READ_TIME: Duration = Duration::from_secs(10);
/// Time to write a whole answer (the `.glb` can be tens of MB; loopback takes milliseconds).
const WRITE_TIME: Duration = Duration::from_secs(60);
/// Longest a single write may block, so that the [`WRITE_TIME`] deadline is checked in time.
const WRITE_STEP: Duration = Duration::from_secs(5);
/// How long the listener may keep failing (out of file descriptors, say) before the command
/// gives up with an error rather than lingering as a process that no longer serves.
const ACCEPT_GIVE_UP: Duration = Duration::from_secs(60);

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

/// Opens the served `.glb` for one request without trusting what happened to the path since
/// start-up: it must be a regular file itself (not a symbolic link, directory or FIFO: those
/// are checked before opening, since opening a FIFO would block), the file opened must be that
/// same file (device and inode, so a swap between the check and the open is caught), and it
/// must start with the glTF magic. Returns the file positioned after the magic, and its length.
fn open_glb(path: &Path) -> std::result::Result<(File, u64), (u16, &'static str)> {
    const CANNOT: (u16, &str) = (500, "cannot read the baked scene file\n");
    let link = std::fs::symlink_metadata(path).map_err(|_| CANNOT)?;
    if link.file_type().is_symlink() {
        return Err((
            403,
            "forbidden: the baked scene file is now a symbolic link\n",
        ));
    }
    if !link.is_file() {
        return Err((
            403,
            "forbidden: the baked scene file is not a regular file\n",
        ));
    }
    let mut file = File::open(path).map_err(|_| CANNOT)?;
    let meta = file.metadata().map_err(|_| CANNOT)?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt as _;
        if (meta.dev(), meta.ino()) != (link.dev(), link.ino()) {
            return Err((
                403,
                "forbidden: the baked scene file changed while opening\n",
            ));
        }
    }
    if !meta.is_file() {
        return Err((
            403,
            "forbidden: the baked scene file is not a regular file\n",
        ));
    }
    let mut magic = [0u8; 4];
    if file.read_exact(&mut magic).is_err() || &magic != b"glTF" {
        return Err((500, "the baked scene file is not a .glb file (any more)\n"));
    }
    Ok((file, meta.len()))
}

/// Why a request was not read to its end, and the status to answer (if the client is still
/// there to hear it).
#[derive(Debug)]
enum ReadFail {
    /// The client closed or reset the connection, or was closed to make room: nothing to say.
    Gone,
    /// 400, 408, 411, 413 or 431 with a one-line reason.
    Status(u16, &'static str),
}

fn io_fail(e: std::io::Error) -> ReadFail {
    match e.kind() {
        ErrorKind::WouldBlock | ErrorKind::TimedOut => {
            ReadFail::Status(408, "request not received in time\n")
        }
        _ => ReadFail::Gone,
    }
}

/// Sets the socket's read timeout to what is left until `deadline`.
fn until(stream: &TcpStream, deadline: Instant) -> std::result::Result<(), ReadFail> {
    let left = deadline.saturating_duration_since(Instant::now());
    if left.is_zero() {
        return Err(ReadFail::Status(408, "request not received in time\n"));
    }
    stream.set_read_timeout(Some(left)).map_err(io_fail)
}

/// A parsed request head. Header names are lower-cased; values are trimmed.
struct Head {
    method: String,
    target: String,
    headers: Vec<(String, String)>,
}

impl Head {
    /// The one value of header `name` (lower case), `None` if absent; sent twice, 400: two
    /// `Host` or `Content-Length` values could otherwise be read differently by two checks.
    fn one(&self, name: &str) -> std::result::Result<Option<&str>, ReadFail> {
        let mut it = self.headers.iter().filter(|(n, _)| n == name);
        let first = it.next().map(|(_, v)| v.as_str());
        if it.next().is_some() {
            return Err(ReadFail::Status(400, "a header is repeated\n"));
        }
        Ok(first)
    }
}

/// Reads the request head (up to the blank line) within `deadline` and at most [`MAX_HEAD`]
/// bytes. Returns it and the bytes read past it (the start of a body).
fn read_head(
    stream: &TcpStream,
    deadline: Instant,
) -> std::result::Result<(Head, Vec<u8>), ReadFail> {
    let mut buf: Vec<u8> = Vec::with_capacity(2048);
    let mut chunk = [0u8; 4096];
    // `Read` is implemented for `&TcpStream`: a mutable copy of the reference reads.
    let mut src = stream;
    let end = loop {
        until(stream, deadline)?;
        let n = match src.read(&mut chunk) {
            Ok(0) => return Err(ReadFail::Gone),
            Ok(n) => n,
            Err(e) if e.kind() == ErrorKind::Interrupted => continue,
            Err(e) => return Err(io_fail(e)),
        };
        let from = buf.len().saturating_sub(3);
        buf.extend_from_slice(&chunk[..n]);
        if let Some(p) = buf[from..].windows(4).position(|w| w == b"\r\n\r\n") {
            break from + p;
        }
        if buf.len() >= MAX_HEAD {
            return Err(ReadFail::Status(431, "request header too large\n"));
        }
    };
    if end > MAX_HEAD {
        return Err(ReadFail::Status(431, "request header too large\n"));
    }
    let rest = buf.split_off(end + 4);
    const BAD: ReadFail = ReadFail::Status(400, "malformed request\n");
    let text = std::str::from_utf8(&buf[..end]).map_err(|_| BAD)?;
    let mut lines = text.split("\r\n");
    let line = lines.next().unwrap_or("");
    let mut parts = line.split(' ');
    let (Some(method), Some(target), Some(version), None) =
        (parts.next(), parts.next(), parts.next(), parts.next())
    else {
        return Err(BAD);
    };
    if method.is_empty() || target.is_empty() || !version.starts_with("HTTP/1.") {
        return Err(BAD);
    }
    let mut headers = Vec::new();
    for l in lines {
        // No obsolete line folding (a line starting with white space): refused, not guessed.
        let (name, value) = l.split_once(':').ok_or(BAD)?;
        if name.is_empty()
            || name
                .bytes()
                .any(|b| b.is_ascii_whitespace() || b.is_ascii_control())
        {
            return Err(BAD);
        }
        headers.push((name.to_ascii_lowercase(), value.trim().to_string()));
    }
    Ok((
        Head {
            method: method.to_string(),
            target: target.to_string(),
            headers,
        },
        rest,
    ))
}

/// Reads a body of exactly `len` (at most [`MAX_BODY`]) bytes, `rest` being what came with the
/// head.
fn read_body(
    stream: &TcpStream,
    mut rest: Vec<u8>,
    len: usize,
    deadline: Instant,
) -> std::result::Result<Vec<u8>, ReadFail> {
    rest.truncate(len);
    let mut chunk = [0u8; 4096];
    let mut src = stream;
    while rest.len() < len {
        until(stream, deadline)?;
        let want = (len - rest.len()).min(chunk.len());
        match src.read(&mut chunk[..want]) {
            Ok(0) => return Err(ReadFail::Gone),
            Ok(n) => rest.extend_from_slice(&chunk[..n]),
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(e) => return Err(io_fail(e)),
        }
    }
    Ok(rest)
}

fn reason(status: u16) -> &'static str {
    match status {
        200 => "OK",
        400 => "Bad Request",
        403 => "Forbidden",
        404 => "Not Found",
        405 => "Method Not Allowed",
        408 => "Request Timeout",
        411 => "Length Required",
        413 => "Content Too Large",
        431 => "Request Header Fields Too Large",
        500 => "Internal Server Error",
        _ => "",
    }
}

/// Writes a whole answer: the head, then `len` bytes of `body` (none for HEAD), by chunks,
/// giving up at [`WRITE_TIME`]. Errors mean the client went away or is too slow: nothing to do
/// but close, so they are not reported.
fn send(
    stream: &TcpStream,
    status: u16,
    content_type: &str,
    len: u64,
    body: &mut dyn Read,
    head_only: bool,
) -> std::io::Result<()> {
    let deadline = Instant::now() + WRITE_TIME;
    stream.set_write_timeout(Some(WRITE_STEP))?;
    let mut out = stream;
    // A Content-Length, never chunked transfer: simpler for clients, and every length is known.
    write!(
        out,
        "HTTP/1.1 {status} {}\r\nContent-Type: {content_type}\r\nContent-Length: {len}\r\n\
         Cache-Control: no-store\r\nX-Content-Type-Options: nosniff\r\nConnection: close\r\n\r\n",
        reason(status)
    )?;
    if head_only {
        return Ok(());
    }
    let mut chunk = vec![0u8; 64 * 1024];
    let mut left = len;
    while left > 0 {
        if Instant::now() >= deadline {
            return Err(ErrorKind::TimedOut.into());
        }
        let want = left.min(chunk.len() as u64) as usize;
        let n = body.read(&mut chunk[..want])?;
        if n == 0 {
            // The file shrank under us: the client sees a short body and can reload.
            return Err(ErrorKind::UnexpectedEof.into());
        }
        out.write_all(&chunk[..n])?;
        left -= n as u64;
    }
    out.flush()
}

fn send_bytes(stream: &TcpStream, status: u16, content_type: &str, body: &[u8], head_only: bool) {
    let mut r = body;
    let _ = send(
        stream,
        status,
        content_type,
        body.len() as u64,
        &mut r,
        head_only,
    );
}

fn send_text(stream: &TcpStream, status: u16, msg: &str) {
    send_bytes(stream, status, "text/plain", msg.as_bytes(), false);
}

/// What the server needs to answer a request.
struct Site {
    /// The `.glb`, resolved once at start-up (a link named on the command line is the user's).
    glb: PathBuf,
    exposure_scale: f64,
    /// `127.0.0.1:PORT` and `localhost:PORT`: the only `Host` values answered.
    hosts: [String; 2],
    /// `http://` and each of `hosts`: the only `Origin` values a camera may come from.
    origins: [String; 2],
}

/// The static route table: exact paths only.
fn static_page(path: &str) -> Option<(&'static str, &'static [u8])> {
    Some(match path {
        "/" | "/index.html" => ("text/html; charset=utf-8", INDEX_HTML.as_bytes()),
        "/viewer.js" => ("text/javascript; charset=utf-8", VIEWER_JS.as_bytes()),
        "/viewer.css" => ("text/css; charset=utf-8", VIEWER_CSS.as_bytes()),
        _ => {
            let (p, bytes) = vendor::VENDOR.iter().find(|(p, _)| *p == path)?;
            let ct = if p.ends_with(".js") {
                "text/javascript; charset=utf-8"
            } else {
                "text/plain; charset=utf-8"
            };
            (ct, *bytes)
        }
    })
}

/// Reads one request from `stream` and answers it. `mark_answering` is called once the request
/// has been read, so that the connection is no longer a candidate for eviction.
fn handle(site: &Site, stream: &TcpStream, accepted: Instant, mark_answering: &dyn Fn()) {
    let deadline = accepted + READ_TIME;
    let answer = (|| -> std::result::Result<(), ReadFail> {
        let (head, rest) = read_head(stream, deadline)?;
        let host_ok = head
            .one("host")?
            .is_some_and(|h| site.hosts.iter().any(|a| h == a));
        if !host_ok {
            mark_answering();
            send_text(stream, 403, "forbidden: unexpected Host header\n");
            return Ok(());
        }
        if head.one("transfer-encoding")?.is_some() {
            return Err(ReadFail::Status(
                411,
                "send the body with a Content-Length\n",
            ));
        }
        let len = match head.one("content-length")? {
            None => None,
            Some(v) if !v.is_empty() && v.bytes().all(|b| b.is_ascii_digit()) => {
                // Too many digits to parse is too large as well.
                Some(v.parse::<usize>().unwrap_or(usize::MAX))
            }
            Some(_) => return Err(ReadFail::Status(400, "malformed Content-Length\n")),
        };
        if len.is_some_and(|l| l > MAX_BODY) {
            return Err(ReadFail::Status(413, "request body too large\n"));
        }
        let path = head.target.split(['?', '#']).next().unwrap_or("");
        let method = head.method.as_str();
        if path == "/camera" && method == "POST" {
            // Browsers send Origin on every cross-origin POST (and on same-origin ones); a
            // request without it comes from a non-browser client such as curl, which is fine.
            if let Some(origin) = head.one("origin")? {
                if !site.origins.iter().any(|o| o == origin) {
                    mark_answering();
                    send_text(stream, 403, "forbidden: camera from another origin\n");
                    return Ok(());
                }
            }
            let Some(len) = len else {
                return Err(ReadFail::Status(
                    411,
                    "send the camera with a Content-Length\n",
                ));
            };
            if head
                .one("expect")?
                .is_some_and(|e| e.eq_ignore_ascii_case("100-continue"))
            {
                let mut out = stream;
                let _ = out.write_all(b"HTTP/1.1 100 Continue\r\n\r\n");
            }
            let body = read_body(stream, rest, len, deadline)?;
            mark_answering();
            let Ok(body) = String::from_utf8(body) else {
                send_text(stream, 400, "camera JSON too long or not UTF-8\n");
                return Ok(());
            };
            match Camera::from_json(&body, "camera from the viewer") {
                Ok(cam) => {
                    let json = serde_json::to_string(&cam).expect("plain data");
                    // One lock for both lines, so that two cameras do not interleave.
                    let mut out = std::io::stdout().lock();
                    let _ = writeln!(out, "camera: {json}");
                    let _ = writeln!(
                        out,
                        "  (save it as view.camera.json, then: radiosity render --camera view.camera.json \
                         --exposure-scale {} for a still with the viewer's exposure at 0 EV)",
                        site.exposure_scale
                    );
                    let _ = out.flush();
                    drop(out);
                    send_bytes(stream, 200, "application/json", json.as_bytes(), false);
                }
                Err(e) => send_text(stream, 400, &format!("{e}\n")),
            }
            return Ok(());
        }
        // A body on another request is read and dropped: closing with unread bytes would make
        // the kernel reset the connection, which can destroy the answer before it is read.
        if let Some(len) = len {
            read_body(stream, rest, len, deadline)?;
        }
        mark_answering();
        let head_only = method == "HEAD";
        if !matches!(method, "GET" | "HEAD") {
            send_text(stream, 405, "method not allowed\n");
        } else if path == "/scene.glb" {
            match open_glb(&site.glb) {
                Ok((file, len)) => {
                    let mut body = (&b"glTF"[..]).chain(file);
                    let _ = send(stream, 200, "model/gltf-binary", len, &mut body, head_only);
                }
                Err((code, msg)) => send_text(stream, code, msg),
            }
        } else if let Some((ct, bytes)) = static_page(path) {
            send_bytes(stream, 200, ct, bytes, head_only);
        } else {
            send_text(stream, 404, "not found\n");
        }
        Ok(())
    })();
    if let Err(ReadFail::Status(code, msg)) = answer {
        mark_answering();
        send_text(stream, code, msg);
    }
}

/// An open connection as the accept loop sees it.
struct Open {
    /// A second handle on the socket, to shut it down when making room.
    stream: TcpStream,
    accepted: Instant,
    /// Still reading the request: such a connection may be closed to make room.
    reading: bool,
}

/// The open connections (at most [`WORKERS`]).
#[derive(Default)]
struct Conns {
    next_id: u64,
    open: HashMap<u64, Open>,
}

/// Locks `m`, carrying on if a thread panicked while holding it: the data (a table of open
/// connections, a channel end) stays consistent at every step, and refusing to serve after a
/// bug in one request is worse than serving.
fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// One worker: takes connections from `rx` one at a time until the accept loop ends.
fn worker(site: &Site, conns: &Mutex<Conns>, rx: &Mutex<Receiver<(u64, TcpStream, Instant)>>) {
    loop {
        let Ok((id, stream, accepted)) = lock(rx).recv() else {
            return;
        };
        let mark = || {
            if let Some(c) = lock(conns).open.get_mut(&id) {
                c.reading = false;
            }
        };
        // A panic here would be a bug, not client input; it must not cost the pool a thread.
        let _ = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            handle(site, &stream, accepted, &mark)
        }));
        lock(conns).open.remove(&id);
        // Dropping `stream` closes the connection.
    }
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
    // Resolved now, so that a link the user named is followed once and a link put in place of
    // the file later is not (see open_glb).
    let resolved = std::fs::canonicalize(glb)
        .with_context(|| format!("{}: cannot resolve the path", glb.display()))?;
    let listener = TcpListener::bind(("127.0.0.1", port)).map_err(|e| {
        anyhow::anyhow!("cannot listen on 127.0.0.1:{port}: {e}; choose another --port or 0")
    })?;
    let addr = listener.local_addr().context("the server has no address")?;
    let hosts = [
        format!("127.0.0.1:{}", addr.port()),
        format!("localhost:{}", addr.port()),
    ];
    let site = Arc::new(Site {
        glb: resolved,
        exposure_scale,
        origins: hosts.clone().map(|h| format!("http://{h}")),
        hosts,
    });
    let conns = Arc::new(Mutex::new(Conns::default()));
    // Room for every slot: the accept loop never waits on a full queue for long (only for a
    // worker whose connection it just shut down to notice).
    let (tx, rx) = sync_channel::<(u64, TcpStream, Instant)>(WORKERS);
    let rx = Arc::new(Mutex::new(rx));
    for k in 0..WORKERS {
        let (site, conns, rx) = (site.clone(), conns.clone(), rx.clone());
        std::thread::Builder::new()
            .name(format!("view-{k}"))
            .spawn(move || worker(&site, &conns, &rx))
            .context("cannot start the viewer's worker threads")?;
    }
    say!("viewer: http://{addr}/");
    say!("serving {} (Ctrl-C stops)", glb.display());
    let mut failing_since: Option<Instant> = None;
    loop {
        let (stream, _) = match listener.accept() {
            Ok(s) => {
                failing_since = None;
                s
            }
            Err(e) => {
                if matches!(
                    e.kind(),
                    ErrorKind::ConnectionAborted
                        | ErrorKind::ConnectionReset
                        | ErrorKind::Interrupted
                ) {
                    continue;
                }
                // Out of file descriptors or memory: wait for connections to time out, and give
                // up (exit with the error) if that does not help.
                let since = *failing_since.get_or_insert_with(Instant::now);
                if since.elapsed() > ACCEPT_GIVE_UP {
                    bail!("the viewer cannot accept connections any more: {e}");
                }
                std::thread::sleep(Duration::from_millis(50));
                continue;
            }
        };
        let accepted = Instant::now();
        let _ = stream.set_nodelay(true);
        let Ok(handle) = stream.try_clone() else {
            continue; // out of descriptors: this connection is dropped
        };
        let id = {
            let mut c = lock(&conns);
            if c.open.len() >= WORKERS {
                let victim = c
                    .open
                    .iter()
                    .filter(|(_, o)| o.reading)
                    .min_by_key(|(_, o)| o.accepted)
                    .map(|(id, _)| *id);
                match victim {
                    Some(v) => {
                        if let Some(o) = c.open.remove(&v) {
                            // Its worker's read returns at once; the worker then takes the next.
                            let _ = o.stream.shutdown(Shutdown::Both);
                        }
                    }
                    // Every slot is writing an answer (bounded by WRITE_TIME): refuse this one.
                    None => continue,
                }
            }
            let id = c.next_id;
            c.next_id += 1;
            c.open.insert(
                id,
                Open {
                    stream: handle,
                    accepted,
                    reading: true,
                },
            );
            id
        };
        if tx.send((id, stream, accepted)).is_err() {
            bail!("the viewer's worker threads have stopped");
        }
    }
}
