//! End-to-end tests of `ivray view`: the binary serves on a free port, and plain HTTP over a
//! `TcpStream` asks it for the page, the scene, renders and bad requests.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

mod common;
use common::{ivray, stderr, workspace_root, Scratch, BIN};

/// A running `ivray view`, stopped when dropped.
struct Viewer {
    child: Child,
    addr: SocketAddr,
}

impl Viewer {
    /// Starts `ivray view` with `args` (ending in the scene) and waits for its URL line.
    fn start(args: &[&str]) -> Viewer {
        let mut child = Command::new(BIN)
            .arg("view")
            .args(args)
            .current_dir(workspace_root())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("run ivray view");
        let stdout = child.stdout.take().expect("stdout is piped");
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            let mut line = String::new();
            let _ = BufReader::new(stdout).read_line(&mut line);
            let _ = tx.send(line);
        });
        let line = match rx.recv_timeout(Duration::from_secs(60)) {
            Ok(line) => line,
            Err(_) => {
                let _ = child.kill();
                panic!("ivray view printed no URL within 60 s");
            }
        };
        let url = line
            .split_whitespace()
            .find(|w| w.starts_with("http://"))
            .unwrap_or_else(|| panic!("no URL in `{line}`"));
        let addr: SocketAddr = url
            .trim_start_matches("http://")
            .trim_end_matches('/')
            .parse()
            .unwrap_or_else(|e| panic!("bad address in `{url}`: {e}"));
        Viewer { child, addr }
    }

    fn get(&self, path: &str) -> Reply {
        request_to(
            self.addr,
            &format!("GET {path} HTTP/1.1\r\nHost: {}\r\n", self.addr),
        )
    }
}

impl Drop for Viewer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

#[derive(Debug)]
struct Reply {
    status: u16,
    headers: Vec<(String, String)>,
    body: Vec<u8>,
}

impl Reply {
    fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(k, _)| k.eq_ignore_ascii_case(name))
            .map(|(_, v)| v.as_str())
    }

    fn text(&self) -> String {
        String::from_utf8_lossy(&self.body).into_owned()
    }
}

/// Sends `head` (request line and headers, without the blank line) to `addr` and reads the
/// whole reply (`Connection: close`).
fn request_to(addr: SocketAddr, head: &str) -> Reply {
    let mut stream = TcpStream::connect(addr).unwrap_or_else(|e| panic!("connect {addr}: {e}"));
    stream
        .set_read_timeout(Some(Duration::from_secs(120)))
        .expect("set a read timeout");
    stream
        .write_all(format!("{head}Connection: close\r\n\r\n").as_bytes())
        .expect("send the request");
    let mut raw = Vec::new();
    stream.read_to_end(&mut raw).expect("read the reply");
    parse_reply(&raw)
}

fn parse_reply(raw: &[u8]) -> Reply {
    let split = raw
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .unwrap_or_else(|| panic!("no header end in {:?}", String::from_utf8_lossy(raw)));
    let head = String::from_utf8_lossy(&raw[..split]).into_owned();
    let mut lines = head.split("\r\n");
    let status_line = lines.next().unwrap_or_default();
    let status: u16 = status_line
        .split_whitespace()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("bad status line `{status_line}`"));
    let headers = lines
        .filter_map(|l| l.split_once(':'))
        .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
        .collect();
    Reply {
        status,
        headers,
        body: raw[split + 4..].to_vec(),
    }
}

/// Width and height from a PNG's IHDR chunk.
fn png_size(bytes: &[u8]) -> (u32, u32) {
    assert!(
        bytes.starts_with(b"\x89PNG\r\n\x1a\n"),
        "not a PNG: {:?}",
        &bytes[..bytes.len().min(32)]
    );
    assert_eq!(&bytes[12..16], b"IHDR");
    let be = |b: &[u8]| u32::from_be_bytes([b[0], b[1], b[2], b[3]]);
    (be(&bytes[16..20]), be(&bytes[20..24]))
}

/// The scene as `ivray view` is started with it (from the workspace root).
const LECTURE: &str = "examples/lecture.iv";

/// The same scene for commands run from the test's own folder.
fn lecture_path() -> String {
    workspace_root()
        .join(LECTURE)
        .to_string_lossy()
        .into_owned()
}

#[test]
fn serves_the_page_its_script_and_the_scene() {
    let v = Viewer::start(&[LECTURE, "--port", "0"]);
    assert!(v.addr.ip().is_loopback(), "{}", v.addr);
    let page = v.get("/");
    assert_eq!(page.status, 200, "{}", page.text());
    assert_eq!(
        page.header("Content-Type"),
        Some("text/html; charset=utf-8")
    );
    assert!(
        page.text().contains("<script src=\"viewer.js\">"),
        "{}",
        page.text()
    );
    let js = v.get("/viewer.js");
    assert_eq!(js.status, 200);
    assert!(js.text().contains("'render?'"));

    let scene = v.get("/scene?aspect=1.5");
    assert_eq!(scene.status, 200, "{}", scene.text());
    let json: serde_json::Value = serde_json::from_slice(&scene.body).expect("JSON");
    assert_eq!(json["scene"], LECTURE);
    // lecture.iv has its own camera at (0, 1.6, 12) with heightAngle 0.785398.
    assert_eq!(json["camera_source"], "scene");
    let eye: Vec<f64> = serde_json::from_value(json["camera"]["eye"].clone()).expect("eye");
    assert_eq!(eye, [0.0, 1.600000023841858, 12.0]);
    assert!((json["camera"]["fov"].as_f64().unwrap_or(0.0) - 45.0).abs() < 1e-3);
    let shadings: Vec<String> = serde_json::from_value(json["shadings"].clone()).expect("names");
    assert_eq!(
        shadings,
        ["phong", "raytrace", "flat", "normal", "ambient", "depth"]
    );

    assert_eq!(v.get("/nothing-here").status, 404);
    assert_eq!(v.get("/scene?aspect=0").status, 400);
}

#[test]
fn render_returns_a_png_of_the_asked_size_as_ivray_render_draws_it() {
    let v = Viewer::start(&[LECTURE, "--port", "0"]);
    let scratch = Scratch::new("view", "render");

    // No camera in the query: the camera `ivray render` uses (the file's here).
    let r = v.get("/render?width=64&height=48&spp=4&shading=phong");
    assert_eq!(r.status, 200, "{}", r.text());
    assert_eq!(r.header("Content-Type"), Some("image/png"));
    assert_eq!(r.header("X-Ivray-Spp"), Some("4"));
    assert_eq!(png_size(&r.body), (64, 48));
    let out = scratch.join("initial.png");
    let cli = ivray(&[
        "render",
        &lecture_path(),
        "--size",
        "64x48",
        "--spp",
        "4",
        "-o",
        out.to_str().expect("utf-8 path"),
    ]);
    assert!(cli.status.success(), "{}", stderr(&cli));
    assert_eq!(
        r.body,
        std::fs::read(&out).expect("render wrote"),
        "initial camera"
    );

    // A camera from the page: the same image as the flags "copy camera" shows.
    let q = "/render?width=40&height=30&spp=2&shading=raytrace&eye=3.5%2C2%2C9&look-at=0,0.1,0&up=0,1,0.1&fov=38.5";
    let r = v.get(q);
    assert_eq!(r.status, 200, "{}", r.text());
    // The regular sampler rounds 2 up to a 2×2 grid, and the header says so.
    assert_eq!(r.header("X-Ivray-Spp"), Some("4"));
    assert_eq!(png_size(&r.body), (40, 30));
    let out = scratch.join("moved.png");
    let cli = ivray(&[
        "render",
        &lecture_path(),
        "--size",
        "40x30",
        "--spp",
        "2",
        "-s",
        "raytrace",
        "--eye",
        "3.5,2,9",
        "--look-at",
        "0,0.1,0",
        "--up",
        "0,1,0.1",
        "--fov",
        "38.5",
        "-o",
        out.to_str().expect("utf-8 path"),
    ]);
    assert!(cli.status.success(), "{}", stderr(&cli));
    assert_eq!(
        r.body,
        std::fs::read(&out).expect("render wrote"),
        "page camera"
    );

    // Shading changes the image.
    let flat = v.get("/render?width=40&height=30&shading=flat&eye=3.5,2,9");
    let normal = v.get("/render?width=40&height=30&shading=n&eye=3.5,2,9");
    assert_eq!((flat.status, normal.status), (200, 200));
    assert_ne!(flat.body, normal.body);
}

#[test]
fn bad_requests_get_400_with_a_message_and_the_server_keeps_serving() {
    let v = Viewer::start(&[LECTURE, "--port", "0"]);
    let cases = [
        ("/render", "missing parameter `width`"),
        (
            "/render?width=0&height=10",
            "`width` must be a whole number of pixels from 1 to 4096",
        ),
        ("/render?width=100000&height=10", "from 1 to 4096"),
        (
            "/render?width=4096&height=4096&spp=1024",
            "more than the limit",
        ),
        ("/render?width=10&height=10&spp=0", "`spp`"),
        (
            "/render?width=10&height=10&shading=wireframe",
            "unknown shading `wireframe`: expected phong, raytrace",
        ),
        (
            "/render?width=10&height=10&eye=NaN,0,0",
            "`eye` must be three finite numbers",
        ),
        ("/render?width=10&height=10&eye=1,2", "`eye` must be X,Y,Z"),
        (
            "/render?width=10&height=10&fov=200",
            "`fov` must be degrees",
        ),
        ("/render?width=10&height=10&up=0,1,0", "need `eye`"),
        (
            "/render?width=10&height=10&bogus=1",
            "unknown parameter `bogus`",
        ),
        ("/render?width=10&height=10&eye=%zz", "bad %-escape"),
        // A camera the core refuses: eye on the look-at point, up along the view.
        (
            "/render?width=10&height=10&eye=1,1,1&look-at=1,1,1",
            "camera:",
        ),
        (
            "/render?width=10&height=10&eye=0,5,0&look-at=0,0,0&up=0,1,0",
            "camera:",
        ),
    ];
    for (path, expected) in cases {
        let r = v.get(path);
        assert_eq!(r.status, 400, "{path}: {}", r.text());
        assert!(
            r.text().contains(expected),
            "{path}: `{}` lacks `{expected}`",
            r.text()
        );
        assert_eq!(r.header("Content-Type"), Some("text/plain; charset=utf-8"));
    }
    // A huge query string and garbage instead of HTTP: answered or dropped, never a crash.
    let long = format!("/render?width=10&height=10&eye={}", "9".repeat(200_000));
    let r = v.get(&long);
    assert_eq!(r.status, 400, "{}", &r.text()[..r.text().len().min(300)]);
    assert!(r.body.len() < 1000, "the message quotes a clipped value");
    let mut raw = TcpStream::connect(v.addr).expect("connect");
    raw.set_read_timeout(Some(Duration::from_secs(30)))
        .expect("timeout");
    raw.write_all(b"\x00\x01 garbage \xff\r\n\r\n")
        .expect("send garbage");
    let mut sink = Vec::new();
    let _ = raw.read_to_end(&mut sink);
    let post = request_to(
        v.addr,
        &format!(
            "POST /render?width=8&height=8 HTTP/1.1\r\nHost: {}\r\nContent-Length: 0\r\n",
            v.addr
        ),
    );
    assert_eq!(post.status, 405);

    let ok = v.get("/render?width=8&height=6");
    assert_eq!(ok.status, 200, "{}", ok.text());
    assert_eq!(png_size(&ok.body), (8, 6));
}

#[test]
fn another_site_naming_its_own_host_is_refused() {
    let v = Viewer::start(&[LECTURE, "--port", "0"]);
    let r = request_to(v.addr, "GET / HTTP/1.1\r\nHost: attacker.example:80\r\n");
    assert_eq!(r.status, 403, "{}", r.text());
    let port = v.addr.port();
    let r = request_to(
        v.addr,
        &format!("GET / HTTP/1.1\r\nHost: localhost:{port}\r\n"),
    );
    assert_eq!(r.status, 200);
}

#[test]
fn a_newer_render_request_stops_the_running_one() {
    let v = Viewer::start(&[LECTURE, "--port", "0", "--threads", "1"]);
    let addr = v.addr;
    let get = move |path: String| {
        std::thread::spawn(move || {
            request_to(addr, &format!("GET {path} HTTP/1.1\r\nHost: {addr}\r\n"))
        })
    };
    // A slow render holds the worker; a request that arrives meanwhile stops it between
    // tiles (409) and runs in its place.
    // 1024² at 64 spp: the most samples a request may ask for, so that the render is still
    // running half a second later even in a release build on a fast core (400² at 64 spp
    // was not, in release on the AMD core measured).
    let slow = get("/render?width=1024&height=1024&spp=64&shading=raytrace".into());
    std::thread::sleep(Duration::from_millis(500));
    let sent = std::time::Instant::now();
    let newer = get("/render?width=9&height=9&spp=1".into());
    let slow = slow.join().expect("slow request");
    let stopped_after = sent.elapsed();
    let newer = newer.join().expect("newer request");
    // 1024² at 64 spp under raytrace on one thread takes many seconds: it was still running.
    assert_eq!(slow.status, 409, "{}", slow.text());
    assert!(slow.text().contains("superseded"));
    assert!(
        stopped_after < Duration::from_secs(3),
        "the superseded render took {stopped_after:?} to stop"
    );
    assert_eq!(newer.status, 200, "{}", newer.text());
    assert_eq!(png_size(&newer.body), (9, 9));
    // The page is served while a render runs: the worker is not the thread that answers.
    // 1024² at 64 spp: the most samples a request may ask for, so that the render is still
    // running half a second later even in a release build on a fast core (400² at 64 spp
    // was not, in release on the AMD core measured).
    let slow = get("/render?width=1024&height=1024&spp=64&shading=raytrace".into());
    std::thread::sleep(Duration::from_millis(300));
    let started = std::time::Instant::now();
    assert_eq!(v.get("/").status, 200);
    let page_time = started.elapsed();
    let slow = slow.join().expect("slow request");
    assert_eq!(slow.status, 200);
    assert!(
        page_time < Duration::from_millis(1500),
        "the page took {page_time:?} while a render ran"
    );
}

#[test]
fn binds_to_loopback_unless_told_otherwise() {
    // 127.0.0.2 is this machine too (all of 127/8 is loopback on Linux), but a server bound
    // to 127.0.0.1 alone does not answer there, while one bound to 0.0.0.0 would.
    let v = Viewer::start(&[LECTURE, "--port", "0"]);
    assert_eq!(v.addr.ip().to_string(), "127.0.0.1");
    let other: SocketAddr = format!("127.0.0.2:{}", v.addr.port())
        .parse()
        .expect("address");
    assert!(TcpStream::connect(other).is_err(), "answered on {other}");

    let v = Viewer::start(&[LECTURE, "--port", "0", "--bind", "127.0.0.2"]);
    assert_eq!(v.addr.ip().to_string(), "127.0.0.2");
    assert_eq!(v.get("/").status, 200);
    let loopback: SocketAddr = format!("127.0.0.1:{}", v.addr.port())
        .parse()
        .expect("address");
    assert!(
        TcpStream::connect(loopback).is_err(),
        "answered on {loopback}"
    );
}

#[test]
fn a_bad_scene_fails_before_serving_with_the_usual_error() {
    let scratch = Scratch::new("view", "bad");
    let bad = scratch.join("bad.iv");
    std::fs::write(&bad, "#Inventor V2.1 ascii\nSeparator { Cube { width } }\n").expect("write");
    let out = ivray(&["view", bad.to_str().expect("utf-8 path"), "--port", "0"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        out.stdout.is_empty(),
        "served: {}",
        String::from_utf8_lossy(&out.stdout)
    );
    let err = stderr(&out);
    assert!(err.starts_with("error: "), "{err}");
    assert!(err.contains("bad.iv:2:"), "{err}");
    // The same words as `ivray render`.
    let render = ivray(&["render", bad.to_str().expect("utf-8 path"), "-o", "-"]);
    assert_eq!(stderr(&render), err);

    let missing = ivray(&["view", "no/such/scene.iv", "--port", "0"]);
    assert_eq!(missing.status.code(), Some(1));
    assert!(
        stderr(&missing).contains("no/such/scene.iv: cannot read the file"),
        "{}",
        stderr(&missing)
    );

    let nothing = scratch.join("empty.iv");
    std::fs::write(&nothing, "#Inventor V2.1 ascii\nSeparator { }\n").expect("write");
    let empty = ivray(&["view", nothing.to_str().expect("utf-8 path"), "--port", "0"]);
    assert_eq!(empty.status.code(), Some(1));
    assert!(empty.stdout.is_empty());
}

#[test]
fn a_port_in_use_is_a_clear_error() {
    let v = Viewer::start(&[LECTURE, "--port", "0"]);
    let port = v.addr.port().to_string();
    let out = ivray(&["view", &lecture_path(), "--port", &port]);
    assert_eq!(out.status.code(), Some(1));
    let err = stderr(&out);
    assert!(
        err.contains(&format!("cannot listen on 127.0.0.1:{port}")),
        "{err}"
    );
}

// A fake xdg-open is a shell script with the executable bit: Unix only.
#[cfg(unix)]
#[test]
fn open_starts_xdg_open_with_the_url_and_says_when_it_cannot() {
    use std::os::unix::fs::PermissionsExt;
    let scratch = Scratch::new("view", "open");
    let bin_dir = scratch.join("bin");
    std::fs::create_dir_all(&bin_dir).expect("create bin dir");
    let opened = scratch.join("opened.txt");
    let fake = bin_dir.join("xdg-open");
    std::fs::write(
        &fake,
        format!("#!/bin/sh\necho \"$1\" > '{}'\nexit 3\n", opened.display()),
    )
    .expect("write a fake xdg-open");
    std::fs::set_permissions(&fake, std::fs::Permissions::from_mode(0o755)).expect("chmod");

    let run = |path: &std::path::Path| {
        let mut child = Command::new(BIN)
            .args(["view", LECTURE, "--port", "0", "--open"])
            .current_dir(workspace_root())
            .env("PATH", path)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("run ivray view");
        let mut line = String::new();
        let _ = BufReader::new(child.stdout.take().expect("piped")).read_line(&mut line);
        // The note comes from a thread that waits for xdg-open; give it a moment.
        std::thread::sleep(Duration::from_millis(1500));
        let _ = child.kill();
        let out = child.wait_with_output().expect("ivray view ends");
        (line, String::from_utf8_lossy(&out.stderr).into_owned())
    };

    let (line, err) = run(&bin_dir);
    let url = line
        .split_whitespace()
        .find(|w| w.starts_with("http://"))
        .unwrap_or_else(|| panic!("no URL in `{line}`"));
    assert!(
        err.contains(&format!("opening {url} with xdg-open")),
        "{err}"
    );
    assert!(err.contains("xdg-open could not open a browser"), "{err}");
    let got = std::fs::read_to_string(&opened).expect("the fake xdg-open ran");
    assert_eq!(got.trim(), url);

    let empty = scratch.join("empty");
    std::fs::create_dir_all(&empty).expect("create an empty dir");
    let (line, err) = run(&empty);
    assert!(line.contains("http://127.0.0.1:"), "still serves: {line}");
    assert!(err.contains("cannot start xdg-open"), "{err}");
}
