//! Render core throughput: BVH build time and primary-ray Mrays/s on a generated ~1M-triangle
//! displaced sphere, single-threaded and on all cores.
//!
//! ```text
//! cargo bench -p render --bench trace                       # default: 1M triangles, 1024² rays
//! cargo bench -p render --bench trace -- --dump /tmp/ivb    # also write mesh, rays and hits
//! cargo bench -p render --bench trace -- --lat 250 --image 512   # smaller
//! cargo bench -p render --bench trace -- --instances 1000 --lat 20  # many small instances
//! ```
//!
//! Everything is seeded, so the mesh and the rays are the same on every run. `--dump DIR`
//! writes raw little-endian files that an Embree script can load with numpy:
//! `vertices.f32` (n×3), `indices.u32` (m×3, CCW), `rays.f32` (k×6: origin, unit direction; 16×16 tiles in order),
//! `hit_t.f32` (k; +inf on a miss) and `hit_prim.u32` (k; 0xFFFFFFFF on a miss), plus
//! `meta.txt` with the counts.

use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

use glam::{Affine3A, Vec3};
use rayon::prelude::*;
use render::fixtures::{displaced_sphere, sphere_view_rays, SplitMix64};
use render::{
    Instance, LightSetId, Material, MaterialId, Mesh, MeshId, Ray, Scene, SceneDesc, Shape,
    Sidedness,
};

struct Args {
    lat: u32,
    image: u32,
    dump: Option<PathBuf>,
    reps: u32,
    no_avx: bool,
    instances: u32,
}

fn args() -> Args {
    let mut a = Args {
        lat: 500,
        image: 1024,
        dump: None,
        reps: 3,
        no_avx: false,
        instances: 0,
    };
    let mut it = std::env::args().skip(1);
    while let Some(s) = it.next() {
        let mut num = |name: &str| -> u32 {
            it.next()
                .and_then(|v| v.parse().ok())
                .unwrap_or_else(|| panic!("{name} needs a number"))
        };
        match s.as_str() {
            "--lat" => a.lat = num("--lat").max(3),
            "--image" => a.image = num("--image").max(1),
            "--reps" => a.reps = num("--reps").max(1),
            "--no-avx" => a.no_avx = true,
            "--instances" => a.instances = num("--instances"),
            "--dump" => a.dump = Some(PathBuf::from(it.next().expect("--dump needs a folder"))),
            // cargo bench passes --bench; ignore flags meant for the libtest harness.
            _ => {}
        }
    }
    a
}

/// The Inventor-like case: `n` placed shapes inside the unit ball the camera looks at, a
/// quarter analytic (sphere, cube, cone, cylinder in turn) and the rest instances of the one
/// mesh, each with a seeded random rotation, anisotropic scale and position.
fn instanced_scene(mesh: Mesh, n: u32) -> SceneDesc {
    let mut rng = SplitMix64(0xC0FFEE);
    let mut instances = Vec::with_capacity(n as usize);
    let size = 0.9 / (n as f32).cbrt();
    for i in 0..n {
        let mut v = || Vec3::new(rng.unit(), rng.unit(), rng.unit());
        let pos = (v() * 2.0 - Vec3::ONE) * 0.9;
        let axis = (v() - Vec3::splat(0.5)).normalize_or(Vec3::Y);
        let scale = size * (Vec3::splat(0.5) + v());
        let angle = 6.0 * v().x;
        let shape = match i % 16 {
            0 => Shape::Sphere { radius: 1.0 },
            1 => Shape::Cuboid { half: Vec3::ONE },
            2 => Shape::Cone(render::Cone {
                bottom_radius: 1.0,
                height: 2.0,
                parts: 3,
            }),
            3 => Shape::Cylinder(render::Cylinder {
                radius: 1.0,
                height: 2.0,
                parts: 7,
            }),
            _ => Shape::Mesh(MeshId(0)),
        };
        instances.push(Instance {
            shape,
            world_from_object: Affine3A::from_scale_rotation_translation(
                scale,
                glam::Quat::from_axis_angle(axis, angle),
                pos,
            ),
            material: MaterialId(0),
            lights: LightSetId(0),
            sidedness: Sidedness::AsIs,
        });
    }
    SceneDesc {
        meshes: vec![mesh],
        materials: vec![Material::default()],
        instances,
        ..SceneDesc::default()
    }
}

fn best_of<F: FnMut() -> f64>(reps: u32, mut f: F) -> f64 {
    (0..reps).map(|_| f()).fold(f64::INFINITY, f64::min)
}

/// CPU time of the whole process (all threads) in seconds, from /proc (10 ms resolution).
fn process_cpu_s() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the command name (which is in parentheses): utime is field 14, stime 15.
    let rest = s.rsplit_once(')')?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

/// CPU time of the calling thread in seconds (Linux), so that single-thread figures stay
/// meaningful on a loaded machine; `None` elsewhere.
fn thread_cpu_s() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: f64 = s.split_whitespace().next()?.parse().ok()?;
    Some(ns * 1e-9)
}

fn write_raw(dir: &std::path::Path, name: &str, bytes: &[u8]) {
    let mut f = std::fs::File::create(dir.join(name)).expect("create dump file");
    f.write_all(bytes).expect("write dump file");
}

fn main() {
    let a = args();
    let t0 = Instant::now();
    let mesh = displaced_sphere(a.lat);
    let gen_s = t0.elapsed().as_secs_f64();
    let tris = mesh.triangles.len();
    let rays = sphere_view_rays(a.image, a.image);

    let desc = if a.instances > 0 {
        instanced_scene(mesh, a.instances)
    } else {
        SceneDesc {
            meshes: vec![mesh],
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
    };
    let mut build_s = f64::INFINITY;
    let mut build_cpu = f64::INFINITY;
    let mut scene = None;
    for _ in 0..a.reps {
        let d = desc.clone();
        let c = process_cpu_s();
        let t = Instant::now();
        let s = Scene::build(d).expect("bench scene builds");
        build_s = build_s.min(t.elapsed().as_secs_f64());
        if let (Some(c0), Some(c1)) = (c, process_cpu_s()) {
            build_cpu = build_cpu.min(c1 - c0);
        }
        scene = Some(s);
    }
    let mut scene = scene.expect("built at least once");
    // `--no-avx`: the 8-wide node test in two 128-bit halves, for comparison.
    scene.set_wide_simd(!a.no_avx);
    let st = *scene.stats();

    let trace_one = |r: &Ray| scene.intersect(r, 0.0, f32::INFINITY);
    // Warm up caches and the rayon pool once.
    let hits: Vec<_> = rays.par_iter().map(trace_one).collect();
    let n_hit = hits.iter().filter(|h| h.is_some()).count();
    let sum_t: f64 = hits.iter().flatten().map(|h| h.t as f64).sum();

    let mut single_cpu = f64::INFINITY;
    let single = best_of(a.reps, || {
        let c = thread_cpu_s();
        let t = Instant::now();
        let mut acc = 0u32;
        for r in &rays {
            acc = acc.wrapping_add(trace_one(r).map_or(0, |h| h.prim));
        }
        std::hint::black_box(acc);
        let wall = t.elapsed().as_secs_f64();
        if let (Some(c0), Some(c1)) = (c, thread_cpu_s()) {
            single_cpu = single_cpu.min(c1 - c0);
        }
        wall
    });
    let multi = best_of(a.reps, || {
        let t = Instant::now();
        let acc: u64 = rays
            .par_chunks(1024)
            .map(|c| {
                c.iter()
                    .map(|r| trace_one(r).map_or(0, |h| h.prim as u64))
                    .sum::<u64>()
            })
            .sum();
        std::hint::black_box(acc);
        t.elapsed().as_secs_f64()
    });
    let occl_single = best_of(a.reps, || {
        let t = Instant::now();
        let n = rays
            .iter()
            .filter(|r| scene.occluded(r, 0.0, f32::INFINITY))
            .count();
        std::hint::black_box(n);
        t.elapsed().as_secs_f64()
    });

    // The same rays through the batch API: closest hits as packets (consecutive rays of a
    // tile row as bundles, eight to a packet), any hits one walk a ray (`occluded_many`).
    let mut batch_hits = vec![None; rays.len()];
    let mut packet_cpu = f64::INFINITY;
    let packet = best_of(a.reps, || {
        let c = thread_cpu_s();
        let t = Instant::now();
        scene.intersect_many(&rays, 0.0, f32::INFINITY, &mut batch_hits);
        std::hint::black_box(&batch_hits);
        let wall = t.elapsed().as_secs_f64();
        if let (Some(c0), Some(c1)) = (c, thread_cpu_s()) {
            packet_cpu = packet_cpu.min(c1 - c0);
        }
        wall
    });
    let differ = batch_hits.iter().zip(&hits).filter(|(a, b)| a != b).count();
    let mut blocked = vec![false; rays.len()];
    let occl_packet = best_of(a.reps, || {
        let t = Instant::now();
        scene.occluded_many(&rays, 0.0, f32::INFINITY, &mut blocked);
        std::hint::black_box(&blocked);
        t.elapsed().as_secs_f64()
    });
    // Shadow rays toward a point light from the camera rays' hits (in the same order, so
    // neighbours stay neighbours), leaving the surface by a small offset along the ray.
    let light = Vec3::new(2.0, 4.0, 3.0);
    let shadow: Vec<Ray> = rays
        .iter()
        .zip(&hits)
        .filter_map(|(r, h)| {
            let h = (*h)?;
            let p = r.at(h.t * (1.0 - 1e-4));
            Some(Ray::new(p, light - p))
        })
        .collect();
    let mut shadow_blocked = vec![false; shadow.len()];
    let shadow_single = best_of(a.reps, || {
        let t = Instant::now();
        let n = shadow
            .iter()
            .filter(|r| scene.occluded(r, 0.0, 1.0))
            .count();
        std::hint::black_box(n);
        t.elapsed().as_secs_f64()
    });
    let shadow_packet = best_of(a.reps, || {
        let t = Instant::now();
        scene.occluded_many(&shadow, 0.0, 1.0, &mut shadow_blocked);
        std::hint::black_box(&shadow_blocked);
        t.elapsed().as_secs_f64()
    });
    let shadow_differ = shadow
        .iter()
        .zip(&shadow_blocked)
        .filter(|(r, b)| scene.occluded(r, 0.0, 1.0) != **b)
        .count();

    let mr = |s: f64| rays.len() as f64 / s / 1e6;
    let mr_shadow = |s: f64| shadow.len() as f64 / s / 1e6;
    println!(
        "render core trace bench (displaced sphere, --lat {}, --image {}, --instances {})",
        a.lat, a.image, a.instances
    );
    println!(
        "  instances        {} ({} analytic)",
        st.instances, st.analytic_instances
    );
    println!(
        "  triangles        {tris} ({} kept, {} degenerate)",
        st.triangles_unique, st.degenerate_triangles
    );
    println!("  mesh generation  {:.1} ms", gen_s * 1e3);
    println!(
        "  BVH build        {:.1} ms (best of {}, {} threads; {:.0} ms CPU)",
        build_s * 1e3,
        a.reps,
        rayon::current_num_threads(),
        build_cpu * 1e3
    );
    println!(
        "  BVH nodes        {} (depth {})",
        st.mesh_nodes, st.max_depth
    );
    println!(
        "  bytes/triangle   {:.1}",
        st.accel_bytes as f64 / st.triangles_unique.max(1) as f64
    );
    println!(
        "  rays             {} ({} hit, mean t {:.6})",
        rays.len(),
        n_hit,
        sum_t / n_hit.max(1) as f64
    );
    println!(
        "  closest hit, 1 thread   {:.2} Mrays/s ({:.2} per CPU second)",
        mr(single),
        mr(single_cpu)
    );
    println!(
        "  closest hit, {} threads  {:.2} Mrays/s",
        rayon::current_num_threads(),
        mr(multi)
    );
    println!("  any hit, 1 thread       {:.2} Mrays/s", mr(occl_single));
    println!(
        "  packets, closest hit, 1 thread  {:.2} Mrays/s ({:.2} per CPU second; {differ} \
         answers differ from single rays)",
        mr(packet),
        mr(packet_cpu)
    );
    println!(
        "  batch, any hit, 1 thread        {:.2} Mrays/s",
        mr(occl_packet)
    );
    println!(
        "  shadow rays ({} toward a point light), 1 thread: single {:.2}, batch {:.2} \
         Mrays/s ({shadow_differ} answers differ)",
        shadow.len(),
        mr_shadow(shadow_single),
        mr_shadow(shadow_packet)
    );

    if let Some(dir) = a.dump {
        std::fs::create_dir_all(&dir).expect("create dump folder");
        let m = &scene.desc().meshes[0];
        let f32s = |v: &mut Vec<u8>, x: f32| v.extend_from_slice(&x.to_le_bytes());
        let mut b = Vec::new();
        for p in &m.positions {
            for c in p.to_array() {
                f32s(&mut b, c);
            }
        }
        write_raw(&dir, "vertices.f32", &b);
        let mut b = Vec::new();
        for t in &m.triangles {
            for i in t {
                b.extend_from_slice(&i.to_le_bytes());
            }
        }
        write_raw(&dir, "indices.u32", &b);
        let mut b = Vec::new();
        for r in &rays {
            for c in r.origin.to_array().into_iter().chain(r.dir.to_array()) {
                f32s(&mut b, c);
            }
        }
        write_raw(&dir, "rays.f32", &b);
        let mut bt = Vec::new();
        let mut bp = Vec::new();
        for h in &hits {
            f32s(&mut bt, h.map_or(f32::INFINITY, |h| h.t));
            bp.extend_from_slice(&h.map_or(u32::MAX, |h| h.prim).to_le_bytes());
        }
        write_raw(&dir, "hit_t.f32", &bt);
        write_raw(&dir, "hit_prim.u32", &bp);
        let meta = format!(
            "vertices {}\ntriangles {}\nrays {}\nray_layout ox oy oz dx dy dz (f32 le), t in (0, inf)\n",
            m.positions.len(),
            m.triangles.len(),
            rays.len()
        );
        write_raw(&dir, "meta.txt", meta.as_bytes());
        println!("  dumped to {}", dir.display());
    }
}
