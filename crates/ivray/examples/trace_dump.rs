//! Kernel benchmark for peer comparisons (bench/embree_compare.py): the world-space triangles
//! and the rays of a scene, dumped as raw little-endian files, and ivray's own build time and
//! throughput on exactly those triangles and rays.
//!
//! ```text
//! cargo run --release -p ivray --example trace_dump -- SCENE.iv --size 1024x1024 --dump DIR
//! cargo run --release -p ivray --example trace_dump -- --raw DIR      # triangles + rays of DIR
//! cargo run --release -p ivray --example trace_dump -- --sphere 500   # the trace bench's mesh
//! ```
//!
//! Three kinds of rays are timed, each on one thread and on all cores:
//! * camera rays (closest hit), through `Scene::intersect` one by one and through
//!   `Scene::intersect_many` in batches of one 16×16 tile (`packet_*` keys);
//! * shadow rays from each camera ray's hit point toward a point light above the scene's box
//!   (`dir = light − origin`, `t` in `(SHADOW_T_MIN, 1)`), through `Scene::occluded_many` in
//!   batches of 256 (`shadow_*`) and `Scene::occluded` one by one (`shadow1_*`);
//! * incoherent rays: seeded random origins in the triangles' bounding sphere and uniformly
//!   random directions, as many as camera rays, through `Scene::intersect` (`random_*`) and
//!   `Scene::intersect_many` (`random_packet_*`).
//!
//! `--build-only` stops after the build figures (the script's builds pinned to one core).
//! `--only KIND` (camera, packet, shadow, shadow1, random, random_packet) builds once and times
//! only that kind, on one thread: a profile (`perf record`, callgrind) of one kernel.
//! `--sphere LAT` generates the render crate's trace-bench mesh (`benches/trace.rs`: a unit
//! sphere of LAT rings, ≈ 4·LAT² triangles, displaced by seeded sines; its camera at
//! (0, 0.3, 3.2), 40° field of view), the same triangles and rays as that bench's dump for
//! the same LAT and a square image, so that the scaling table can vary the triangle count.
//!
//! With a scene: it is prepared as `ivray render` does (viewer camera, `--allow-outside-includes`
//! to follow chesschairs' absolute includes), every mesh instance is flattened into one
//! world-space triangle list (analytic shapes are left out: a peer that only knows triangles
//! gets the same triangles), and one ray is generated through each pixel centre, in 16×16
//! tiles as the renderer traces them. With `--raw DIR` (for instance a dump of
//! `cargo bench -p render --bench trace -- --dump DIR`) the triangles and rays are read back.
//!
//! The flattened triangles become a one-mesh scene (identity transform, no culling), which is
//! built `--reps` times and traced `--reps` times on one thread and on all cores. The prepared
//! scene itself (two-level BVH, analytic shapes, culling as the file says) is traced too, as
//! the renderer sees it. Results are `key value` lines on stdout, times are medians, per pass
//! over the rays. A timing repeats its pass until it lasts 20 ms (the first, shorter one only
//! counts the passes); `BENCH_PASSES=N` in the environment fixes N passes a timing instead, as
//! counting instructions wants (`BENCH_PASSES=1 valgrind --tool=callgrind
//! --toggle-collect='*trace_with*' trace_dump --raw DIR --reps 1 --only KIND`: one pass).
//!
//! Files written to `--dump DIR` (the format of the render crate's trace bench): `vertices.f32`
//! (n×3), `indices.u32` (m×3), `rays.f32` (k×6: origin, unit direction), `hit_t.f32` (k; +inf
//! on a miss), `hit_prim.u32` (k; 0xFFFFFFFF on a miss), `meta.txt`; and the derived rays:
//! `shadow.f32` (s×6: origin, unnormalized direction to the light), `shadow_range.f32` (t_min,
//! t_max), `shadow_blocked.u8` (s; ivray's answers), `random.f32` (k×6), `random_hit_t.f32` and
//! `random_hit_prim.u32` (k).

use std::error::Error;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use glam::{Affine3A, Vec3};
use ivray::render::fixtures::{displaced_sphere, sphere_view_rays, SplitMix64};
use ivray::render::{
    Hit, Instance, LightSetId, Material, MaterialId, Mesh, MeshId, Ray, Scene, SceneDesc, Shape,
    Sidedness,
};
use ivray::{prepare_file, PrepareOptions};

type Res<T> = Result<T, Box<dyn Error>>;

struct Args {
    scene: Option<PathBuf>,
    raw: Option<PathBuf>,
    dump: Option<PathBuf>,
    size: (u32, u32),
    reps: usize,
    outside: bool,
    sphere: Option<u32>,
    build_only: bool,
    only: Option<String>,
}

fn parse_args() -> Res<Args> {
    let mut a = Args {
        scene: None,
        raw: None,
        dump: None,
        size: (1024, 1024),
        reps: 5,
        outside: false,
        sphere: None,
        build_only: false,
        only: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(s) = it.next() {
        let mut value = |name: &str| it.next().ok_or_else(|| format!("{name} needs a value"));
        match s.as_str() {
            "--raw" => a.raw = Some(PathBuf::from(value("--raw")?)),
            "--dump" => a.dump = Some(PathBuf::from(value("--dump")?)),
            "--reps" => a.reps = value("--reps")?.parse::<usize>()?.max(1),
            "--size" => {
                let v = value("--size")?;
                let (w, h) = v.split_once('x').ok_or("--size wants WxH")?;
                a.size = (w.parse()?, h.parse()?);
                if a.size.0 == 0 || a.size.1 == 0 {
                    return Err("--size must be at least 1x1".into());
                }
            }
            "--allow-outside-includes" => a.outside = true,
            "--build-only" => a.build_only = true,
            "--only" => {
                let k = value("--only")?;
                if !KINDS.contains(&k.as_str()) {
                    return Err(format!("--only wants one of {}", KINDS.join(", ")).into());
                }
                a.only = Some(k);
            }
            "--sphere" => {
                let lat = value("--sphere")?.parse::<u32>()?;
                if !(3..=5000).contains(&lat) {
                    return Err("--sphere wants 3 to 5000 rings".into());
                }
                a.sphere = Some(lat);
            }
            _ if s.starts_with("--") => return Err(format!("unknown option {s}").into()),
            _ => a.scene = Some(PathBuf::from(s)),
        }
    }
    let sources = [a.scene.is_some(), a.raw.is_some(), a.sphere.is_some()];
    if sources.iter().filter(|&&x| x).count() != 1 {
        return Err("give one of a scene file, --raw DIR or --sphere LAT".into());
    }
    Ok(a)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

/// CPU time of the calling thread in seconds (Linux), which a loaded machine distorts less
/// than wall time; `None` elsewhere. `clock_gettime(CLOCK_THREAD_CPUTIME_ID)` is exact to the
/// nanosecond, where `/proc/thread-self/schedstat` lags by up to a scheduler tick (4 ms, a
/// tenth of a 40 ms trace).
fn thread_cpu_s() -> Option<f64> {
    cpu_clock_s(3) // CLOCK_THREAD_CPUTIME_ID
}

/// CPU time of the whole process (all threads) in seconds: the work of a parallel build,
/// which its wall time on a shared machine does not tell.
fn process_cpu_s() -> Option<f64> {
    cpu_clock_s(2) // CLOCK_PROCESS_CPUTIME_ID
}

#[cfg(all(target_os = "linux", target_pointer_width = "64"))]
fn cpu_clock_s(clock: i32) -> Option<f64> {
    #[repr(C)]
    struct Timespec {
        sec: i64,
        nsec: i64,
    }
    extern "C" {
        fn clock_gettime(clock: i32, ts: *mut Timespec) -> i32;
    }
    let mut ts = Timespec { sec: 0, nsec: 0 };
    // SAFETY: `ts` is a valid, writable timespec (two 64-bit fields on 64-bit Linux).
    let rc = unsafe { clock_gettime(clock, &mut ts) };
    (rc == 0).then_some(ts.sec as f64 + ts.nsec as f64 * 1e-9)
}

#[cfg(not(all(target_os = "linux", target_pointer_width = "64")))]
fn cpu_clock_s(_clock: i32) -> Option<f64> {
    None
}

/// A `/proc/self/status` field in bytes (VmRSS, VmHWM, RssAnon).
fn status_kib(field: &str) -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with(field))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// Returns freed heap to the system (so that a later trim cannot make a build look smaller),
/// then resets the peak resident set (VmHWM) to the current one, so that the next VmHWM
/// reading is the peak of what follows.
fn reset_peak() -> bool {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        extern "C" {
            fn malloc_trim(pad: usize) -> i32;
        }
        // SAFETY: glibc's malloc_trim only releases free heap pages; it takes no pointers.
        unsafe {
            malloc_trim(0);
        }
    }
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

fn read_f32s(path: &Path) -> Res<Vec<f32>> {
    let b = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    if b.len() % 4 != 0 {
        return Err(format!("{}: size is not a multiple of 4", path.display()).into());
    }
    Ok(b.chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect())
}

fn read_u32s(path: &Path) -> Res<Vec<u32>> {
    Ok(read_f32s(path)?.into_iter().map(f32::to_bits).collect())
}

fn write_file(dir: &Path, name: &str, bytes: &[u8]) -> Res<()> {
    let path = dir.join(name);
    let mut f = std::fs::File::create(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    f.write_all(bytes)?;
    Ok(())
}

/// A one-mesh scene over world-space triangles: identity transform, no culling.
fn flat_desc(positions: Vec<Vec3>, triangles: Vec<[u32; 3]>) -> SceneDesc {
    SceneDesc {
        meshes: vec![Mesh {
            positions,
            triangles,
            ..Mesh::default()
        }],
        materials: vec![Material::default()],
        instances: vec![Instance {
            shape: Shape::Mesh(MeshId(0)),
            world_from_object: Affine3A::IDENTITY,
            material: MaterialId(0),
            lights: LightSetId(0),
            sidedness: Sidedness::AsIs,
        }],
        ..SceneDesc::default()
    }
}

/// Every mesh instance's triangles in world space, in instance order (indices out of range are
/// dropped; degenerate triangles are kept, as a peer would get them).
fn flatten(scene: &Scene) -> (Vec<Vec3>, Vec<[u32; 3]>, usize) {
    let desc = scene.desc();
    let skipped: Vec<u32> = scene.skipped().iter().map(|s| s.instance).collect();
    let mut positions = Vec::new();
    let mut triangles = Vec::new();
    let mut analytic = 0;
    for (i, inst) in desc.instances.iter().enumerate() {
        if skipped.contains(&(i as u32)) {
            continue;
        }
        let Shape::Mesh(id) = inst.shape else {
            analytic += 1;
            continue;
        };
        let Some(m) = desc.meshes.get(id.0 as usize) else {
            continue;
        };
        let base = positions.len() as u32;
        positions.extend(
            m.positions
                .iter()
                .map(|&p| inst.world_from_object.transform_point3(p)),
        );
        let n = m.positions.len() as u32;
        triangles.extend(
            m.triangles
                .iter()
                .filter(|t| t.iter().all(|&k| k < n))
                .map(|t| t.map(|k| k + base)),
        );
    }
    (positions, triangles, analytic)
}

/// One ray through each pixel centre of the camera, in 16×16 tiles, rows within a tile.
fn primary_rays(gen: &ivray::render::RayGenerator, w: u32, h: u32) -> Vec<Ray> {
    const TILE: u32 = 16;
    let mut rays = Vec::with_capacity(w as usize * h as usize);
    for ty in (0..h).step_by(TILE as usize) {
        for tx in (0..w).step_by(TILE as usize) {
            for y in ty..(ty + TILE).min(h) {
                for x in tx..(tx + TILE).min(w) {
                    rays.push(gen.ray(x as f32 + 0.5, y as f32 + 0.5));
                }
            }
        }
    }
    rays
}

/// Shadow rays start this far along `light − origin` (a ten-thousandth of the way to the
/// light), so that the surface they leave does not shadow them; both peers get the same range.
const SHADOW_T_MIN: f32 = 1e-4;

/// A point light above the box: over its centre, half a diagonal above its top.
fn light_above(lo: Vec3, hi: Vec3) -> Vec3 {
    let c = 0.5 * (lo + hi);
    Vec3::new(c.x, hi.y + 0.5 * (hi - lo).length(), c.z)
}

/// One shadow ray toward `light` from each camera ray's hit point, in camera-ray order (so
/// a tile's shadow rays stay neighbours).
fn shadow_rays(rays: &[Ray], hits: &[Option<Hit>], light: Vec3) -> Vec<Ray> {
    rays.iter()
        .zip(hits)
        .filter_map(|(r, h)| {
            let p = r.at(h.as_ref()?.t);
            Some(Ray::new(p, light - p))
        })
        .collect()
}

/// `n` incoherent rays: origins uniform in the ball around the box (centre, half diagonal),
/// directions uniform on the unit sphere; seeded, so both peers and every run get the same.
fn random_rays(lo: Vec3, hi: Vec3, n: usize) -> Vec<Ray> {
    let mut rng = SplitMix64(0x5EED_0009);
    let (c, r) = (0.5 * (lo + hi), 0.5 * (hi - lo).length());
    (0..n)
        .map(|_| {
            let o = loop {
                let p = Vec3::new(rng.unit(), rng.unit(), rng.unit()) * 2.0 - Vec3::ONE;
                if p.length_squared() <= 1.0 {
                    break c + r * p;
                }
            };
            let z = 2.0 * rng.unit() - 1.0;
            let phi = std::f32::consts::TAU * rng.unit();
            let s = (1.0 - z * z).max(0.0).sqrt();
            Ray::new(o, Vec3::new(s * phi.cos(), s * phi.sin(), z))
        })
        .collect()
}

/// How a kind of ray is traced: one call a ray, or through the batch calls, one call per
/// `BATCH` neighbouring rays.
#[derive(Clone, Copy, Debug)]
enum Query {
    Closest,
    ClosestMany,
    Occluded,
    OccludedMany,
}

/// A timed kind of rays: key prefix, how it is traced, the rays, their `(t_min, t_max)`.
type Kind<'a> = (&'static str, Query, &'a [Ray], (f32, f32));

/// The kinds `--only` takes, in the order of the timed table below.
const KINDS: [&str; 6] = [
    "camera",
    "packet",
    "shadow",
    "shadow1",
    "random",
    "random_packet",
];

/// Rays per batch call: one 16×16 tile of camera rays.
const BATCH: usize = 256;
/// Rays a thread takes from the shared counter at a time (all-core runs).
const CHUNK: usize = 1024;

/// Traces `rays` with `q` in `(t_min, t_max)`; returns a checksum of the answers, so that
/// the work cannot be left out.
fn trace_with(scene: &Scene, q: Query, rays: &[Ray], t_min: f32, t_max: f32) -> u32 {
    let mut acc = 0u32;
    let mut hits = [None; BATCH];
    let mut blocked = [false; BATCH];
    match q {
        Query::Closest => {
            for r in rays {
                acc = acc.wrapping_add(scene.intersect(r, t_min, t_max).map_or(0, |h| h.prim));
            }
        }
        Query::Occluded => {
            for r in rays {
                acc = acc.wrapping_add(u32::from(scene.occluded(r, t_min, t_max)));
            }
        }
        Query::ClosestMany => {
            for batch in rays.chunks(BATCH) {
                let out = &mut hits[..batch.len()];
                scene.intersect_many(batch, t_min, t_max, out);
                for h in out.iter() {
                    acc = acc.wrapping_add(h.map_or(0, |h| h.prim));
                }
            }
        }
        Query::OccludedMany => {
            for batch in rays.chunks(BATCH) {
                let out = &mut blocked[..batch.len()];
                scene.occluded_many(batch, t_min, t_max, out);
                acc = acc.wrapping_add(out.iter().map(|&b| u32::from(b)).sum::<u32>());
            }
        }
    }
    acc
}

struct TraceTimes {
    single_wall: f64,
    single_cpu: f64,
    multi_wall: f64,
    threads: usize,
}

/// Median wall (and thread CPU) time of one pass tracing all rays with `q`, on one thread
/// and on every core ([`multi_pass`]); each timing repeats the pass until it lasts at least
/// [`MIN_TIMING_S`].
fn time_query(
    scene: &Scene,
    q: Query,
    rays: &[Ray],
    (t_min, t_max): (f32, f32),
    reps: usize,
    all_cores: bool,
) -> TraceTimes {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    // A timing shorter than MIN_TIMING_S is noise: the first one, if it is, only says how
    // many passes the others repeat. BENCH_PASSES fixes the count instead (1 for counting
    // instructions under callgrind: one pass a rep, and no first pass to throw away).
    let fixed = fixed_passes();
    let mut passes = fixed.unwrap_or(1);
    let mut walls = Vec::new();
    let mut cpus = Vec::new();
    while walls.len() < reps {
        let c0 = thread_cpu_s();
        let t = Instant::now();
        for _ in 0..passes {
            std::hint::black_box(trace_with(scene, q, rays, t_min, t_max));
        }
        let wall = t.elapsed().as_secs_f64();
        if fixed.is_none() && passes == 1 && walls.is_empty() && wall < MIN_TIMING_S {
            passes = (MIN_TIMING_S / wall.max(1e-7)).ceil().min(10_000.0) as usize;
            continue;
        }
        walls.push(wall / passes as f64);
        if let (Some(c0), Some(c1)) = (c0, thread_cpu_s()) {
            cpus.push((c1 - c0) / passes as f64);
        }
    }
    let mut multi = Vec::new();
    for _ in 0..if all_cores { reps } else { 0 } {
        let t = Instant::now();
        for _ in 0..passes {
            multi_pass(scene, q, rays, (t_min, t_max), threads);
        }
        multi.push(t.elapsed().as_secs_f64() / passes as f64);
    }
    TraceTimes {
        single_wall: median(walls),
        single_cpu: if cpus.is_empty() {
            f64::NAN
        } else {
            median(cpus)
        },
        multi_wall: median(multi),
        threads,
    }
}

/// Each timing covers at least this long, repeating the pass: a pass over a sample's few
/// thousand shadow rays takes about a millisecond, and runs minutes apart gave medians of
/// such single passes 1.5× apart.
const MIN_TIMING_S: f64 = 0.02;

/// The passes a timing repeats when the environment's `BENCH_PASSES` says so (a positive
/// count; `bench/embree_direct.c` reads the same variable).
fn fixed_passes() -> Option<usize> {
    std::env::var("BENCH_PASSES")
        .ok()?
        .parse::<usize>()
        .ok()
        .filter(|&n| n > 0)
}

/// One pass over `rays` on `threads` threads: chunks of [`CHUNK`] rays handed out by an
/// atomic counter, as a work queue.
fn multi_pass(scene: &Scene, q: Query, rays: &[Ray], (t_min, t_max): (f32, f32), threads: usize) {
    let next = AtomicUsize::new(0);
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| {
                let mut acc = 0u32;
                loop {
                    let i = next.fetch_add(CHUNK, Ordering::Relaxed);
                    let Some(chunk) = rays.get(i..(i + CHUNK).min(rays.len())) else {
                        break;
                    };
                    if chunk.is_empty() {
                        break;
                    }
                    acc = acc.wrapping_add(trace_with(scene, q, chunk, t_min, t_max));
                }
                std::hint::black_box(acc);
            });
        }
    });
}

fn report_trace(prefix: &str, rays: usize, t: &TraceTimes) {
    let mr = |s: f64| rays as f64 / s / 1e6;
    println!("{prefix}trace1_s {:.6}", t.single_wall);
    println!("{prefix}trace1_mrays {:.3}", mr(t.single_wall));
    println!("{prefix}trace1_cpu_mrays {:.3}", mr(t.single_cpu));
    println!("{prefix}traceN_s {:.6}", t.multi_wall);
    println!("{prefix}traceN_mrays {:.3}", mr(t.multi_wall));
    println!("{prefix}threads {}", t.threads);
}

fn main() {
    if let Err(e) = run() {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
}

/// Rays as the dump stores them: origin then direction, 6 little-endian f32 each.
fn ray_bytes(rays: &[Ray]) -> Vec<u8> {
    let mut b = Vec::with_capacity(rays.len() * 24);
    for r in rays {
        for c in r.origin.to_array().into_iter().chain(r.dir.to_array()) {
            b.extend_from_slice(&c.to_le_bytes());
        }
    }
    b
}

fn read_rays(path: &Path) -> Res<Vec<Ray>> {
    let r = read_f32s(path)?;
    if r.len() % 6 != 0 {
        return Err(format!("{}: rays need 6 values each", path.display()).into());
    }
    Ok(r.chunks_exact(6)
        .map(|c| Ray::new(Vec3::new(c[0], c[1], c[2]), Vec3::new(c[3], c[4], c[5])))
        .collect())
}

/// Hits as the dump stores them: `t` (+∞ on a miss) and primitive (u32::MAX on a miss).
fn hit_bytes(hits: &[Option<Hit>]) -> (Vec<u8>, Vec<u8>) {
    let mut bt = Vec::with_capacity(hits.len() * 4);
    let mut bp = Vec::with_capacity(hits.len() * 4);
    for h in hits {
        bt.extend_from_slice(&h.map_or(f32::INFINITY, |h| h.t).to_le_bytes());
        bp.extend_from_slice(&h.map_or(u32::MAX, |h| h.prim).to_le_bytes());
    }
    (bt, bp)
}

fn run() -> Res<()> {
    let a = parse_args()?;
    let (positions, triangles, rays) = if let Some(path) = &a.scene {
        let mut opts = PrepareOptions::default();
        opts.read.allow_outside_includes = a.outside;
        let (w, h) = a.size;
        let prepared = prepare_file(path, &opts, w as f32 / h as f32)?;
        let gen = prepared.camera.ray_generator(w, h)?;
        let rays = primary_rays(&gen, w, h);
        let (positions, triangles, analytic) = flatten(&prepared.scene);
        println!("scene {}", path.display());
        println!("camera {}", prepared.camera_source);
        println!("analytic_instances_left_out {analytic}");

        // The scene as the renderer sees it: two-level BVH, analytic shapes, culling.
        let st = *prepared.scene.stats();
        let desc = prepared.scene.desc().clone();
        let mut builds = Vec::new();
        for _ in 0..a.reps {
            let d = desc.clone();
            let t = Instant::now();
            let s = Scene::build(d)?;
            builds.push(t.elapsed().as_secs_f64());
            drop(s);
        }
        println!("scene_instances {}", st.instances);
        println!("scene_triangles_placed {}", st.triangles_instanced);
        println!("scene_triangles_unique {}", st.triangles_unique);
        println!("scene_build_ms {:.3}", median(builds) * 1e3);
        println!("scene_accel_bytes {}", st.accel_bytes);
        let hits = rays
            .iter()
            .filter(|r| prepared.scene.intersect(r, 0.0, f32::INFINITY).is_some())
            .count();
        println!("scene_hits {hits}");
        let t = time_query(
            &prepared.scene,
            Query::Closest,
            &rays,
            (0.0, f32::INFINITY),
            a.reps,
            true,
        );
        report_trace("scene_", rays.len(), &t);
        (positions, triangles, rays)
    } else if let Some(lat) = a.sphere {
        let Mesh {
            positions,
            triangles,
            ..
        } = displaced_sphere(lat);
        println!("sphere {lat}");
        (positions, triangles, sphere_view_rays(a.size.0, a.size.1))
    } else {
        let dir = a.raw.as_deref().ok_or("no --raw folder")?;
        let v = read_f32s(&dir.join("vertices.f32"))?;
        let i = read_u32s(&dir.join("indices.u32"))?;
        if v.len() % 3 != 0 || i.len() % 3 != 0 {
            return Err("raw files: vertices and indices need 3 values each".into());
        }
        let positions = v
            .chunks_exact(3)
            .map(|c| Vec3::new(c[0], c[1], c[2]))
            .collect();
        let triangles = i.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let rays = read_rays(&dir.join("rays.f32"))?;
        println!("raw {}", dir.display());
        (positions, triangles, rays)
    };

    // The flattened triangles: what the peer gets.
    let desc = flat_desc(positions, triangles);
    println!("vertices {}", desc.meshes[0].positions.len());
    println!("triangles {}", desc.meshes[0].triangles.len());
    println!("rays {}", rays.len());

    // Peak resident growth of one build (the description is cloned before the reset, so only
    // the acceleration structures and the builder's scratch count).
    let d = desc.clone();
    let have_peak = reset_peak();
    let (rss0, anon0) = (status_kib("VmRSS:"), status_kib("RssAnon:"));
    let scene = Scene::build(d)?;
    let (hwm, anon1) = (status_kib("VmHWM:"), status_kib("RssAnon:"));
    if let (true, Some(r0), Some(h)) = (have_peak, rss0, hwm) {
        println!("build_peak_rss_bytes {}", h.saturating_sub(r0));
    }
    if let (Some(a0), Some(a1)) = (anon0, anon1) {
        // Anonymous memory only: file-backed pages (the binary's own code) come and go.
        println!("build_kept_rss_bytes {}", a1 as i64 - a0 as i64);
        // And after handing freed heap back: what the allocator kept of the builder's
        // scratch (its worker threads' arenas included) is not in the structure.
        reset_peak();
        if let Some(a2) = status_kib("RssAnon:") {
            println!("build_kept_trimmed_rss_bytes {}", a2 as i64 - a0 as i64);
        }
    }
    let mut builds = Vec::new();
    let mut build_cpus = Vec::new();
    for _ in 0..if a.only.is_some() { 0 } else { a.reps } {
        let d = desc.clone();
        let c0 = process_cpu_s();
        let t = Instant::now();
        let s = Scene::build(d)?;
        builds.push(t.elapsed().as_secs_f64());
        if let (Some(c0), Some(c1)) = (c0, process_cpu_s()) {
            build_cpus.push(c1 - c0);
        }
        drop(s);
    }
    let st = *scene.stats();
    println!("build_ms {:.3}", median(builds) * 1e3);
    if !build_cpus.is_empty() {
        // CPU seconds of every thread: on one core, the build's time without waiting.
        println!("build_cpu_ms {:.3}", median(build_cpus) * 1e3);
    }
    println!(
        "build_threads {}",
        std::thread::available_parallelism().map_or(1, |n| n.get())
    );
    println!("triangles_kept {}", st.triangles_unique);
    println!("accel_bytes {}", st.accel_bytes);
    println!(
        "accel_bytes_per_triangle {:.2}",
        st.accel_bytes as f64 / st.triangles_unique.max(1) as f64
    );

    if a.build_only {
        return Ok(());
    }

    let inf = (0.0, f32::INFINITY);
    let hits: Vec<Option<Hit>> = rays
        .iter()
        .map(|r| scene.intersect(r, inf.0, inf.1))
        .collect();
    let n_hit = hits.iter().filter(|h| h.is_some()).count();
    let sum_t: f64 = hits.iter().flatten().map(|h| f64::from(h.t)).sum();
    println!("hits {n_hit}");
    println!("sum_t {sum_t:.6}");

    // The batch call must give the single ray's answers (it is timed as the same work).
    let mut many = vec![None; rays.len()];
    for (batch, out) in rays.chunks(BATCH).zip(many.chunks_mut(BATCH)) {
        scene.intersect_many(batch, inf.0, inf.1, out);
    }
    // The whole hit: t bit for bit, instance, primitive and surface coordinates.
    let bad = hits.iter().zip(&many).filter(|(a, b)| a != b).count();
    if bad > 0 {
        return Err(format!("intersect_many differs from intersect on {bad} camera rays").into());
    }

    let bounds = scene.bounds();
    let light = light_above(bounds.min, bounds.max);
    let shadow = shadow_rays(&rays, &hits, light);
    let shadow_range = (SHADOW_T_MIN, 1.0);
    let blocked: Vec<bool> = shadow
        .iter()
        .map(|r| scene.occluded(r, shadow_range.0, shadow_range.1))
        .collect();
    let mut blocked_many = vec![false; shadow.len()];
    for (batch, out) in shadow.chunks(BATCH).zip(blocked_many.chunks_mut(BATCH)) {
        scene.occluded_many(batch, shadow_range.0, shadow_range.1, out);
    }
    if blocked != blocked_many {
        return Err("occluded_many differs from occluded on the shadow rays".into());
    }
    let random = random_rays(bounds.min, bounds.max, rays.len());
    let random_hits: Vec<Option<Hit>> = random
        .iter()
        .map(|r| scene.intersect(r, inf.0, inf.1))
        .collect();
    println!("light {} {} {}", light.x, light.y, light.z);
    println!("shadow_rays {}", shadow.len());
    println!("shadow_blocked {}", blocked.iter().filter(|&&b| b).count());
    println!("random_rays {}", random.len());
    println!(
        "random_hits {}",
        random_hits.iter().filter(|h| h.is_some()).count()
    );

    let kinds: [Kind; 6] = [
        ("", Query::Closest, &rays, inf),
        ("packet_", Query::ClosestMany, &rays, inf),
        ("shadow_", Query::OccludedMany, &shadow, shadow_range),
        ("shadow1_", Query::Occluded, &shadow, shadow_range),
        ("random_", Query::Closest, &random, inf),
        ("random_packet_", Query::ClosestMany, &random, inf),
    ];
    for (name, (prefix, q, rs, range)) in KINDS.iter().zip(kinds) {
        if rs.is_empty() || a.only.as_ref().is_some_and(|k| k != name) {
            continue;
        }
        let t = time_query(&scene, q, rs, range, a.reps, a.only.is_none());
        report_trace(prefix, rs.len(), &t);
    }

    if let Some(dir) = &a.dump {
        std::fs::create_dir_all(dir)?;
        let m = &desc.meshes[0];
        let mut b = Vec::with_capacity(m.positions.len() * 12);
        for p in &m.positions {
            for c in p.to_array() {
                b.extend_from_slice(&c.to_le_bytes());
            }
        }
        write_file(dir, "vertices.f32", &b)?;
        let mut b = Vec::with_capacity(m.triangles.len() * 12);
        for k in m.triangles.iter().flatten() {
            b.extend_from_slice(&k.to_le_bytes());
        }
        write_file(dir, "indices.u32", &b)?;
        write_file(dir, "rays.f32", &ray_bytes(&rays))?;
        let (bt, bp) = hit_bytes(&hits);
        write_file(dir, "hit_t.f32", &bt)?;
        write_file(dir, "hit_prim.u32", &bp)?;
        write_file(dir, "shadow.f32", &ray_bytes(&shadow))?;
        let range: Vec<u8> = [shadow_range.0, shadow_range.1]
            .iter()
            .flat_map(|x| x.to_le_bytes())
            .collect();
        write_file(dir, "shadow_range.f32", &range)?;
        let bb: Vec<u8> = blocked.iter().map(|&b| u8::from(b)).collect();
        write_file(dir, "shadow_blocked.u8", &bb)?;
        write_file(dir, "random.f32", &ray_bytes(&random))?;
        let (bt, bp) = hit_bytes(&random_hits);
        write_file(dir, "random_hit_t.f32", &bt)?;
        write_file(dir, "random_hit_prim.u32", &bp)?;
        let meta = format!(
            "vertices {}\ntriangles {}\nrays {}\nray_layout ox oy oz dx dy dz (f32 le), t in (0, inf)\n\
             shadow_rays {}\nshadow_layout ox oy oz dx dy dz (f32 le), dir = light - origin, t in shadow_range.f32\n\
             random_rays {}\n",
            m.positions.len(),
            m.triangles.len(),
            rays.len(),
            shadow.len(),
            random.len()
        );
        write_file(dir, "meta.txt", meta.as_bytes())?;
        println!("dumped {}", dir.display());
    }
    Ok(())
}
