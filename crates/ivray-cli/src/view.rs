//! `ivray view`: a live viewer in the browser. The scene is read, lowered and built once; a
//! small HTTP server on loopback serves a page (`view/index.html`, `view/viewer.js`) that asks
//! `/render` for images of the camera the mouse moves, small ones while it moves and more
//! samples while it rests.
//!
//! Endpoints: `GET /` the page, `GET /viewer.js` its script, `GET /scene?aspect=A` the scene's
//! name, initial camera and limits as JSON, `GET /render?width=&height=&spp=&shading=&eye=&
//! look-at=&up=&fov=` a PNG (400 with a plain-text message when a parameter is bad).
//!
//! One thread takes requests and answers everything but renders; renders go to one worker
//! through a one-slot mailbox: a render request that arrives while another waits replaces it
//! (the waiting one gets 409), so requests never pile up behind a long render and the image
//! rendered next is always the newest asked for. Renders use every core, so there is nothing
//! to gain from running two at once.

mod query;

use crate::common::{self, parse_vec3, Failure, PrepareArgs, ReadArgs};
use crate::render::ColorArg;
use glam::Vec3;
use ivray::output::{self, ImageFormat};
use ivray::render::{
    render_region, Camera, ColorMode, Projection, RenderControl, RenderSettings, SamplerKind,
};
use ivray::{CameraOverride, Prepared};
use query::{RenderQuery, ViewCamera};
use std::io::Write as _;
use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::Instant;
use tiny_http::{Header, Method, Request, Response, Server};

const INDEX_HTML: &str = include_str!("view/index.html");
const VIEWER_JS: &str = include_str!("view/viewer.js");

/// Arguments of `ivray view`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The scene file (`.iv`, ASCII, binary or gzip; VRML 1.0); `-` reads stdin.
    pub scene: PathBuf,
    /// TCP port to serve on; 0 picks a free one (the URL is printed either way).
    #[arg(long, default_value_t = 0)]
    pub port: u16,
    /// Address to listen on. The default serves this machine only; another address (e.g.
    /// 0.0.0.0) lets other machines see the scene, without any authentication.
    #[arg(long, value_name = "ADDR", default_value_t = IpAddr::V4(Ipv4Addr::LOCALHOST))]
    pub bind: IpAddr,
    /// Open the page in the desktop's browser (xdg-open).
    #[arg(long)]
    pub open: bool,
    /// Worker threads of each render (default: one per core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Raytrace: the deepest reflected or transmitted ray (at most 256).
    #[arg(long, value_name = "N", default_value_t = RenderSettings::DEFAULT_MAX_DEPTH)]
    pub max_depth: u32,
    /// Raytrace: do not trace a secondary ray whose accumulated weight is below W.
    #[arg(long, value_name = "W", default_value_t = RenderSettings::DEFAULT_MIN_WEIGHT)]
    pub min_weight: f32,
    /// Colour encoding: display-referred (as Inventor's OpenGL showed it) or linear.
    #[arg(long, value_enum, default_value_t = ColorArg::Display)]
    pub color: ColorArg,
    /// Background colour as R,G,B in 0..1.
    #[arg(long, value_parser = parse_vec3, default_value = "0,0,0")]
    pub background: Vec3,
    #[command(flatten)]
    pub prepare: PrepareArgs,
    #[command(flatten)]
    pub read: ReadArgs,
}

/// What every request handler reads: the prepared scene and the fixed render settings.
struct Viewer {
    prepared: Prepared,
    /// The scene's name as the page shows it and `copy camera` writes it.
    scene_name: String,
    /// The command line's camera flags: the initial camera, as `ivray render` would use them.
    initial: CameraOverride,
    threads: Option<usize>,
    max_depth: u32,
    min_weight: f32,
    background: Vec3,
    color: ColorMode,
}

/// Serves the viewer until the process is stopped.
///
/// # Errors
/// A [`Failure`] when the scene cannot be read or prepared (before anything is served, with
/// the message `ivray render` gives), the address cannot be bound, or the server stops.
pub fn run(args: &Args) -> Result<(), Failure> {
    if args.max_depth > RenderSettings::MAX_DEPTH_LIMIT {
        return Err(Failure(format!(
            "--max-depth {} is more than the limit of {}",
            args.max_depth,
            RenderSettings::MAX_DEPTH_LIMIT
        )));
    }
    if !(args.min_weight.is_finite() && args.min_weight >= 0.0) {
        return Err(Failure(format!(
            "--min-weight must be a finite number ≥ 0, found {}",
            args.min_weight
        )));
    }
    let loaded = common::load(&args.scene, &args.read)?;
    let opts = args.prepare.options(&args.read);
    let scene_path = (!common::is_dash(&args.scene)).then_some(args.scene.as_path());
    // 4:3 only for this first camera; the page asks for its own aspect ratio.
    let prepared = ivray::prepare(&loaded.doc, scene_path, &opts, 4.0 / 3.0)
        .map_err(|e| Failure(e.to_string()))?;
    for w in &prepared.warnings {
        eprintln!("warning: {w}");
    }
    let viewer = Viewer {
        prepared,
        scene_name: args.scene.display().to_string(),
        initial: opts.camera,
        threads: args.threads,
        max_depth: args.max_depth,
        min_weight: args.min_weight,
        background: args.background,
        color: match args.color {
            ColorArg::Display => ColorMode::Display,
            ColorArg::Linear => ColorMode::Linear,
        },
    };

    let server = Server::http(SocketAddr::new(args.bind, args.port)).map_err(|e| {
        Failure(format!(
            "cannot listen on {}: {e}",
            SocketAddr::new(args.bind, args.port)
        ))
    })?;
    let addr = server
        .server_addr()
        .to_ip()
        .ok_or_else(|| Failure("the server has no IP address".into()))?;
    let url = format!("http://{}/", url_host(addr));
    {
        let mut out = std::io::stdout().lock();
        // Tests and scripts read the URL from this line, so it goes out at once.
        let _ = writeln!(out, "ivray view: serving {} at {url} (Ctrl-C stops)", viewer.scene_name);
        let _ = out.flush();
    }
    if args.open {
        open_browser(&url);
    }
    serve(&server, addr, Arc::new(viewer))
}

/// `host:port` as a URL writes it (IPv6 in brackets; an unspecified address as loopback, where
/// this machine's browser reaches it).
fn url_host(addr: SocketAddr) -> String {
    let ip = match addr.ip() {
        IpAddr::V4(v4) if v4.is_unspecified() => IpAddr::V4(Ipv4Addr::LOCALHOST),
        IpAddr::V6(v6) if v6.is_unspecified() => IpAddr::V6(std::net::Ipv6Addr::LOCALHOST),
        ip => ip,
    };
    SocketAddr::new(ip, addr.port()).to_string()
}

/// Starts the desktop's browser on `url`; says so when it cannot (the server goes on).
fn open_browser(url: &str) {
    let child = std::process::Command::new("xdg-open")
        .arg(url)
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn();
    match child {
        Ok(mut child) => {
            eprintln!("ivray view: opening {url} with xdg-open");
            let url = url.to_string();
            // xdg-open may take a while to hand over; the server does not wait for it.
            std::thread::spawn(move || match child.wait() {
                Ok(status) if status.success() => {}
                Ok(status) => eprintln!(
                    "note: xdg-open could not open a browser ({status}): open {url} yourself"
                ),
                Err(e) => eprintln!("note: xdg-open: {e}: open {url} yourself"),
            });
        }
        Err(e) => eprintln!("note: cannot start xdg-open ({e}): open {url} yourself"),
    }
}

/// The render request waiting for the worker, if any, and the flag that stops the render
/// the worker is busy with when a newer request arrives.
struct Mailbox {
    slot: Mutex<Option<(Request, RenderQuery)>>,
    ready: Condvar,
    /// Set (under `slot`'s lock) by every new render request; cleared (under the same lock)
    /// when the worker takes a request. A render sees it between tiles and stops, so a drag
    /// never waits for the refinement step of a camera that has moved on.
    cancel: AtomicBool,
}

fn serve(server: &Server, addr: SocketAddr, viewer: Arc<Viewer>) -> Result<(), Failure> {
    let mailbox = Arc::new(Mailbox {
        slot: Mutex::new(None),
        ready: Condvar::new(),
        cancel: AtomicBool::new(false),
    });
    {
        let mailbox = Arc::clone(&mailbox);
        let viewer = Arc::clone(&viewer);
        std::thread::spawn(move || render_worker(&viewer, &mailbox));
    }
    loop {
        let request = server
            .recv()
            .map_err(|e| Failure(format!("the server stopped: {e}")))?;
        handle(request, addr, &viewer, &mailbox);
    }
}

/// Answers one request, or hands a render to the worker.
fn handle(request: Request, addr: SocketAddr, viewer: &Viewer, mailbox: &Mailbox) {
    if !host_allowed(&request, addr) {
        // A page of another site that reaches this port through DNS rebinding names its own
        // host; a browser that came for this server names the address it connected to.
        respond(
            request,
            text(403, "this server answers only requests addressed to it by its own address or localhost\n"),
        );
        return;
    }
    if *request.method() != Method::Get && *request.method() != Method::Head {
        respond(request, text(405, "only GET is served\n"));
        return;
    }
    let url = request.url().to_string();
    let (path, query) = url.split_once('?').unwrap_or((url.as_str(), ""));
    match path {
        "/" | "/index.html" => respond(request, body(200, "text/html; charset=utf-8", INDEX_HTML)),
        "/viewer.js" => respond(
            request,
            body(200, "text/javascript; charset=utf-8", VIEWER_JS),
        ),
        "/scene" => match scene_json(viewer, query) {
            Ok(json) => respond(request, body(200, "application/json", &json)),
            Err(msg) => respond(request, text(400, &format!("{msg}\n"))),
        },
        "/render" => match query::parse_render_query(query) {
            Ok(q) => {
                let superseded = {
                    let mut slot = mailbox.slot.lock().unwrap_or_else(|p| p.into_inner());
                    let old = slot.replace((request, q));
                    mailbox.cancel.store(true, Ordering::SeqCst);
                    mailbox.ready.notify_one();
                    old
                };
                // Answered after the lock is let go: a slow client must not hold the worker.
                if let Some((old, _)) = superseded {
                    respond(old, text(409, "superseded by a newer render request\n"));
                }
            }
            Err(msg) => respond(request, text(400, &format!("{msg}\n"))),
        },
        "/favicon.ico" => respond(request, Response::from_data(Vec::new()).with_status_code(204)),
        _ => respond(request, text(404, &format!("no such page: {}\n", clip_path(path)))),
    }
}

/// Whether the request's Host header names this server: always when it listens on a
/// non-loopback address (whoever chose `--bind` chose to be reached by any name).
fn host_allowed(request: &Request, addr: SocketAddr) -> bool {
    if !addr.ip().is_loopback() {
        return true;
    }
    let Some(host) = request
        .headers()
        .iter()
        .find(|h| h.field.equiv("Host"))
        .map(|h| h.value.as_str().to_ascii_lowercase())
    else {
        // HTTP/1.0 clients may send none; no browser does.
        return true;
    };
    let port = addr.port();
    [
        addr.to_string(),
        format!("localhost:{port}"),
        format!("127.0.0.1:{port}"),
        format!("[::1]:{port}"),
    ]
    .contains(&host)
}

fn clip_path(path: &str) -> String {
    path.chars().take(80).collect()
}

fn render_worker(viewer: &Viewer, mailbox: &Mailbox) {
    loop {
        let (request, q) = {
            let mut slot = mailbox.slot.lock().unwrap_or_else(|p| p.into_inner());
            loop {
                if let Some(job) = slot.take() {
                    mailbox.cancel.store(false, Ordering::SeqCst);
                    break job;
                }
                slot = mailbox.ready.wait(slot).unwrap_or_else(|p| p.into_inner());
            }
        };
        // A render never panics on checked input; should one all the same, the request gets
        // a 500 and the viewer keeps serving.
        let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            render_png(viewer, &q, &mailbox.cancel)
        }));
        let response = match result {
            Ok(Ok(None)) => text(409, "superseded by a newer render request\n"),
            Ok(Ok(Some((png, spp, ms)))) => {
                let r = Response::from_data(png).with_status_code(200);
                let r = with_header(r, "Content-Type", "image/png");
                let r = with_header(r, "Cache-Control", "no-store");
                let r = with_header(r, "X-Ivray-Spp", &spp.to_string());
                with_header(r, "X-Ivray-Render-Ms", &format!("{ms:.1}"))
            }
            Ok(Err(msg)) => text(400, &format!("{msg}\n")),
            Err(_) => text(500, "the render failed unexpectedly\n"),
        };
        respond(request, response);
    }
}

/// The camera of a request: the page's, or the initial one (the command line's flags, else the
/// file's camera, else view-all) when it names none.
fn camera_for(viewer: &Viewer, cam: &ViewCamera, aspect: f32) -> Result<Camera, String> {
    let over = if cam.eye.is_some() || cam.fov_deg.is_some() {
        CameraOverride {
            eye: cam.eye,
            look_at: cam.look_at,
            up: cam.up,
            fov_deg: cam.fov_deg,
            ..CameraOverride::default()
        }
    } else {
        viewer.initial
    };
    viewer
        .prepared
        .camera_for(&over, aspect)
        .map_err(|e| e.to_string())
}

/// A rendered request: PNG bytes, the spp used (the regular sampler rounds up to a square) and
/// the render time in milliseconds.
type Rendered = (Vec<u8>, u32, f64);

/// Renders one request to PNG bytes, or `None` when `cancel` stopped it (a newer request came).
fn render_png(
    viewer: &Viewer,
    q: &RenderQuery,
    cancel: &AtomicBool,
) -> Result<Option<Rendered>, String> {
    let camera = camera_for(viewer, &q.camera, q.width as f32 / q.height as f32)?;
    let settings = RenderSettings {
        width: q.width,
        height: q.height,
        spp: q.spp,
        sampler: SamplerKind::Regular,
        seed: 0,
        threads: viewer.threads,
        shading: q.shading,
        background: viewer.background,
        color: viewer.color,
        max_depth: viewer.max_depth,
        min_weight: viewer.min_weight,
        ..RenderSettings::default()
    };
    let start = Instant::now();
    let control = RenderControl {
        window: None,
        cancel,
        progress: &|_| {},
    };
    let region = render_region(&viewer.prepared.scene, &camera, &settings, &control)
        .map_err(|e| e.to_string())?;
    if !region.is_complete() {
        return Ok(None);
    }
    let frame = region.frame;
    let ms = start.elapsed().as_secs_f64() * 1e3;
    let mut png = Vec::new();
    output::write_color(&frame, ImageFormat::Png, &mut png)
        .map_err(|e| format!("cannot encode the PNG: {e}"))?;
    Ok(Some((png, frame.stats.spp, ms)))
}

/// `/scene`: what the page needs before its first render, for its aspect ratio.
fn scene_json(viewer: &Viewer, query: &str) -> Result<String, String> {
    let mut aspect = 4.0 / 3.0;
    for pair in query.split('&').filter(|p| !p.is_empty()) {
        match pair.split_once('=') {
            Some(("aspect", v)) => {
                aspect = query::percent_decode(v)?
                    .trim()
                    .parse::<f32>()
                    .ok()
                    .filter(|a| a.is_finite() && (1e-3..=1e3).contains(a))
                    .ok_or("`aspect` must be a width/height ratio between 0.001 and 1000")?;
            }
            _ => return Err("`/scene` takes only `aspect`".into()),
        }
    }
    let camera = camera_for(viewer, &ViewCamera::default(), aspect)?;
    let (min, max) = viewer.prepared.scene_box;
    let (target, radius) = ivray::render::bounding_sphere(min, max);
    let view = camera_view(&camera, target, radius);
    let json = serde_json::json!({
        "scene": viewer.scene_name,
        "camera_source": viewer.prepared.camera_source,
        "camera": {
            "eye": view.eye.to_array(),
            "look_at": view.look_at.to_array(),
            "up": view.up.to_array(),
            "fov": view.fov_deg,
            "orthographic": view.orthographic,
        },
        "target": target.to_array(),
        "radius": radius,
        "shadings": query::SHADINGS.iter().map(|(n, _, _)| *n).collect::<Vec<_>>(),
        "max_side": query::MAX_SIDE,
        "max_spp": query::MAX_SPP,
        "max_samples": query::MAX_SAMPLES,
    });
    Ok(json.to_string())
}

/// A camera as eye, look-at point, up and field of view: the page's orbit state and what
/// `ivray render --eye --look-at --up --fov` takes.
#[derive(Debug, PartialEq)]
struct CameraView {
    eye: Vec3,
    look_at: Vec3,
    up: Vec3,
    fov_deg: f32,
    orthographic: bool,
}

/// The look-at point is where the view axis passes nearest the scene's centre, so that the
/// page orbits about the scene as the examiner viewer did while the first image stays the
/// camera's own; a scene behind the camera puts it one radius ahead.
fn camera_view(camera: &Camera, target: Vec3, radius: f32) -> CameraView {
    let forward = (camera.orientation * Vec3::NEG_Z).normalize_or(Vec3::NEG_Z);
    let up = (camera.orientation * Vec3::Y).normalize_or(Vec3::Y);
    let ahead = (target - camera.position).dot(forward);
    let min = (radius * 1e-3).max(1e-6);
    let distance = if ahead.is_finite() && ahead > min {
        ahead
    } else {
        radius.max(min)
    };
    let (fov_deg, orthographic) = match camera.projection {
        Projection::Perspective { height_angle } => (height_angle.to_degrees(), false),
        // The page orbits with a perspective camera; 45° is the viewer's default.
        Projection::Orthographic { .. } => (45.0, true),
    };
    CameraView {
        eye: camera.position,
        look_at: camera.position + forward * distance,
        up,
        fov_deg,
        orthographic,
    }
}

/// `response` with one more header; names and values are fixed ASCII made here, so
/// `from_bytes` takes them (were one refused, the response would go out without it).
fn with_header<R: std::io::Read>(mut response: Response<R>, name: &str, value: &str) -> Response<R> {
    if let Ok(h) = Header::from_bytes(name.as_bytes(), value.as_bytes()) {
        response.add_header(h);
    }
    response
}

fn body(status: u16, content_type: &str, data: &str) -> Response<std::io::Cursor<Vec<u8>>> {
    let r = Response::from_data(data.as_bytes().to_vec()).with_status_code(status);
    with_header(with_header(r, "Content-Type", content_type), "Cache-Control", "no-store")
}

fn text(status: u16, message: &str) -> Response<std::io::Cursor<Vec<u8>>> {
    body(status, "text/plain; charset=utf-8", message)
}

/// Sends a response; a client that went away is not the server's error.
fn respond<R: std::io::Read>(request: Request, response: Response<R>) {
    let _ = request.respond(response);
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Quat;

    #[test]
    fn camera_view_keeps_the_view_axis_and_looks_at_the_nearest_point_to_the_centre() {
        let camera = Camera::look_at(
            Vec3::new(0.0, 0.0, 10.0),
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::Y,
            Projection::Perspective {
                height_angle: 0.5,
            },
        )
        .unwrap_or_else(|e| panic!("{e}"));
        let v = camera_view(&camera, Vec3::new(1.0, 0.0, 0.0), 1.0);
        assert!((v.eye - Vec3::new(0.0, 0.0, 10.0)).length() < 1e-5);
        assert!((v.look_at - Vec3::ZERO).length() < 1e-4, "{v:?}");
        assert!((v.up - Vec3::Y).length() < 1e-5);
        assert!((v.fov_deg - 0.5f32.to_degrees()).abs() < 1e-4);
        assert!(!v.orthographic);
    }

    #[test]
    fn a_scene_behind_the_camera_puts_the_look_at_point_one_radius_ahead() {
        let camera = Camera {
            position: Vec3::ZERO,
            orientation: Quat::IDENTITY,
            projection: Projection::Orthographic { height: 2.0 },
            mapping: ivray::render::ViewportMapping::AdjustCamera,
            aspect_ratio: 1.0,
            near: 0.1,
            far: 10.0,
        };
        let v = camera_view(&camera, Vec3::new(0.0, 0.0, 5.0), 2.0);
        assert!((v.look_at - Vec3::new(0.0, 0.0, -2.0)).length() < 1e-5, "{v:?}");
        assert!(v.orthographic);
        assert_eq!(v.fov_deg, 45.0);
    }

    #[test]
    fn url_hosts_bracket_ipv6_and_name_loopback_for_unspecified() {
        let v4: SocketAddr = "0.0.0.0:80".parse().unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(url_host(v4), "127.0.0.1:80");
        let v6: SocketAddr = "[::]:81".parse().unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(url_host(v6), "[::1]:81");
        let other: SocketAddr = "127.0.0.2:82".parse().unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(url_host(other), "127.0.0.2:82");
    }
}
