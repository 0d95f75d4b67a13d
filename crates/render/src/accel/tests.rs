use super::*;
use crate::fixtures::SplitMix64;
use crate::scene::{Instance, LightSetId, Material, MaterialId};
use glam::{Mat3, Quat};

thread_local! {
    /// Shadow rays [`Scene::occluded_cached`] answered from its cache, on this thread.
    pub(super) static CACHE_HITS: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
}

/// One instance of `shape` under `m`, with its placed record.
fn single(shape: Shape, m: Affine3A, sidedness: Sidedness) -> Scene {
    let desc = SceneDesc {
        materials: vec![Material::default()],
        instances: vec![Instance {
            shape,
            world_from_object: m,
            material: MaterialId(0),
            lights: LightSetId(0),
            sidedness,
        }],
        ..SceneDesc::default()
    };
    Scene::build(desc).expect("scene builds")
}

type Answer = Option<(f32, u32)>;

/// The fast world-space answer and the general object-space one for `ray`.
fn both(s: &Scene, ray: &Ray, t_min: f32) -> (Answer, Answer) {
    let p = &s.placed[0];
    let fast = intersect_fast(p, ray, t_min, f32::INFINITY).expect("has a fast form");
    let Kind::Analytic(a) = p.kind else {
        panic!("analytic instance expected")
    };
    let o = p.object_from_world.transform_point3(ray.origin);
    let d = p.object_from_world.transform_vector3(ray.dir);
    (fast, a.intersect(o, d, t_min, f32::INFINITY, p.cull_back))
}

#[track_caller]
fn same(fast: Answer, general: Answer) {
    match (fast, general) {
        (Some((tf, pf)), Some((tg, pg))) => {
            assert_eq!(pf, pg, "part: {fast:?} vs {general:?}");
            assert!((tf - tg).abs() <= 1e-4 * tg.abs().max(1.0), "{tf} vs {tg}");
        }
        (None, None) => {}
        _ => panic!("fast {fast:?} vs general {general:?}"),
    }
}

#[test]
fn world_sphere_equals_object_space_sphere_under_similarities() {
    let mut rng = SplitMix64(7);
    let sides = [Sidedness::AsIs, Sidedness::CullBack];
    for i in 0..300 {
        let axis = rng.vec3(-1.0, 1.0).normalize_or(Vec3::Y);
        let rot = Mat3::from_quat(Quat::from_axis_angle(axis, rng.range(-3.0, 3.0)));
        // Every third a reflection: still a similarity.
        let flip = if i % 3 == 0 { -1.0 } else { 1.0 };
        let m = Affine3A::from_mat3_translation(
            rot * Mat3::from_diagonal(Vec3::new(flip, 1.0, 1.0)) * rng.range(0.2, 3.0),
            rng.vec3(-10.0, 10.0),
        );
        let radius = rng.range(0.2, 2.0);
        let s = single(Shape::Sphere { radius }, m, sides[i % 2]);
        assert!(matches!(s.placed[0].fast, Fast::Sphere { .. }), "{m:?}");
        let centre: Vec3 = m.translation.into();
        for _ in 0..20 {
            let o = rng.vec3(-20.0, 20.0);
            // Aim well inside or well outside the silhouette: grazing rays may round
            // either way in either path.
            let world_r = match s.placed[0].fast {
                Fast::Sphere { radius, .. } => radius,
                _ => unreachable!(),
            };
            let target: Vec3 = centre + rng.vec3(-0.6, 0.6) * world_r * (1 + i % 2) as f32;
            let ray = Ray::new(o, (target - o).normalize_or(Vec3::X) * rng.range(0.5, 2.0));
            let (fast, general) = both(&s, &ray, 0.0);
            if let (Some(f), Some(g)) = (fast, general) {
                same(Some(f), Some(g));
            } else if fast.is_some() != general.is_some() {
                // Only a grazing ray may differ: its closest approach is at the radius.
                let oc = ray.origin - centre;
                let d = ray.dir.normalize();
                let miss = (oc - oc.dot(d) * d).length();
                assert!(
                    (miss - world_r).abs() < 1e-3 * world_r,
                    "{fast:?} vs {general:?}"
                );
            }
            // From the inside too: only the far side.
            let inside = Ray::new(centre + rng.vec3(-0.3, 0.3) * world_r, ray.dir);
            let (fast, general) = both(&s, &inside, 0.0);
            same(fast, general);
        }
    }
}

#[test]
fn world_box_equals_object_space_cuboid_under_scale_and_translation() {
    let mut rng = SplitMix64(11);
    let sides = [Sidedness::AsIs, Sidedness::CullBack];
    for i in 0..300 {
        let m = Affine3A::from_scale_rotation_translation(
            rng.vec3(0.2, 3.0),
            Quat::IDENTITY,
            rng.vec3(-10.0, 10.0),
        );
        let half = rng.vec3(0.1, 1.5);
        let s = single(Shape::Cuboid { half }, m, sides[i % 2]);
        let Fast::Cuboid { centre, half: wh } = s.placed[0].fast else {
            panic!("no fast form for {m:?}")
        };
        for _ in 0..20 {
            let o = rng.vec3(-20.0, 20.0);
            let target = centre + rng.vec3(-0.9, 0.9) * wh * (1 + i % 2) as f32;
            let ray = Ray::new(o, (target - o).normalize_or(Vec3::X));
            let (fast, general) = both(&s, &ray, 0.0);
            if fast.is_some() == general.is_some() {
                same(fast, general);
            }
            let inside = Ray::new(centre + rng.vec3(-0.8, 0.8) * wh, ray.dir);
            let (fast, general) = both(&s, &inside, 0.0);
            same(fast, general);
        }
    }
}

#[test]
fn sphere_pre_rejection_only_drops_misses() {
    let mut rng = SplitMix64(5);
    for _ in 0..2000 {
        let centre = rng.vec3(-10.0, 10.0);
        let radius = rng.range(0.05, 2.0);
        let s = single(
            Shape::Sphere { radius },
            Affine3A::from_translation(centre),
            Sidedness::AsIs,
        );
        let d = rng.vec3(-1.0, 1.0).normalize_or(Vec3::X) * rng.range(0.5, 2.0);
        // A point at the grazing distance (within a few parts in a million) from the
        // centre, perpendicular to d, and an origin far back along the ray.
        let side = d.any_orthonormal_vector();
        let graze = radius * (1.0 + rng.range(-3e-6, 3e-6));
        let o = centre + side * graze - d * rng.range(1.0, 30.0);
        let ray = Ray::new(o, d);
        let fast = intersect_fast(&s.placed[0], &ray, 0.0, f32::INFINITY).expect("fast");
        let exact = Analytic::Sphere { radius }.intersect(o - centre, d, 0.0, f32::INFINITY, false);
        assert_eq!(fast, exact, "{ray:?} {centre} {radius}");
    }
}

#[test]
fn fast_interactions_match_the_object_space_record() {
    let mut rng = SplitMix64(3);
    for i in 0..200 {
        let rot = Mat3::from_quat(Quat::from_axis_angle(
            rng.vec3(-1.0, 1.0).normalize_or(Vec3::Y),
            rng.range(-3.0, 3.0),
        ));
        let (shape, m) = if i % 2 == 0 {
            let m = Affine3A::from_mat3_translation(rot * rng.range(0.2, 3.0), rng.vec3(-5.0, 5.0));
            (
                Shape::Sphere {
                    radius: rng.range(0.2, 2.0),
                },
                m,
            )
        } else {
            let m = Affine3A::from_scale_rotation_translation(
                rng.vec3(0.2, 3.0),
                Quat::IDENTITY,
                rng.vec3(-5.0, 5.0),
            );
            (
                Shape::Cuboid {
                    half: rng.vec3(0.1, 1.5),
                },
                m,
            )
        };
        let mut s = single(shape, m, Sidedness::AsIs);
        assert_ne!(s.placed[0].fast, Fast::General);
        let centre: Vec3 = m.translation.into();
        let o = centre + rng.vec3(-20.0, 20.0);
        let ray = Ray::new(o, (centre + rng.vec3(-0.05, 0.05) - o).normalize());
        let hit = s
            .intersect(&ray, 0.0, f32::INFINITY)
            .expect("aimed at the centre");
        let fast = s.interaction(&ray, &hit);
        s.placed[0].fast = Fast::General;
        let general = s.interaction(&ray, &hit);
        let scale = fast.p.abs().max_element().max(1.0);
        assert!(
            (fast.p - general.p).length() <= 1e-5 * scale,
            "{fast:?} {general:?}"
        );
        // The hit point's f32 rounding (~1e-7 of a distance up to ~35) seen from a surface
        // as small as 0.04 tilts either path's normal by up to ~1e-4.
        assert!(
            (fast.n_geom - general.n_geom).length() <= 3e-4,
            "{fast:?} {general:?}"
        );
        assert_eq!(fast.n_shading, fast.n_geom);
    }
}

/// A scene of many small shapes of every kind (fast spheres and boxes, general
/// transforms, meshes), as a field of them a bundle looks into.
fn field(seed: u64) -> Scene {
    let mut rng = SplitMix64(seed);
    let mut mesh = Mesh::default();
    for i in 0..60u32 {
        let c = rng.vec3(-1.0, 1.0);
        mesh.positions
            .extend([c, c + rng.vec3(-0.4, 0.4), c + rng.vec3(-0.4, 0.4)]);
        mesh.triangles.push([3 * i, 3 * i + 1, 3 * i + 2]);
    }
    let sides = [Sidedness::AsIs, Sidedness::TwoSided, Sidedness::CullBack];
    let instances = (0..300)
        .map(|i| {
            let at = rng.vec3(-8.0, 8.0);
            let (shape, m) = match i % 6 {
                0 => (
                    Shape::Sphere {
                        radius: rng.range(0.1, 0.8),
                    },
                    Affine3A::from_translation(at),
                ),
                1 => (
                    Shape::Cuboid {
                        half: rng.vec3(0.1, 0.6),
                    },
                    Affine3A::from_translation(at),
                ),
                2 => (
                    Shape::Cylinder(Cylinder {
                        radius: rng.range(0.1, 0.6),
                        height: rng.range(0.2, 1.0),
                        parts: 7,
                    }),
                    Affine3A::from_mat3_translation(
                        Mat3::from_cols(
                            rng.vec3(-1.0, 1.0),
                            rng.vec3(-1.0, 1.0),
                            rng.vec3(-1.0, 1.0),
                        ),
                        at,
                    ),
                ),
                3 => (
                    Shape::Sphere {
                        radius: rng.range(0.1, 0.8),
                    },
                    // Sheared: the general object-space test.
                    Affine3A::from_mat3_translation(
                        Mat3::from_cols(Vec3::X, Vec3::new(0.4, 1.0, 0.2), Vec3::Z),
                        at,
                    ),
                ),
                4 => (
                    Shape::Cuboid {
                        half: rng.vec3(0.1, 0.6),
                    },
                    // Turned and scaled unevenly: the general object-space test.
                    Affine3A::from_scale_rotation_translation(
                        rng.vec3(0.5, 1.5),
                        Quat::from_axis_angle(
                            rng.vec3(-1.0, 1.0).normalize(),
                            rng.range(-3.0, 3.0),
                        ),
                        at,
                    ),
                ),
                _ => (
                    Shape::Mesh(crate::scene::MeshId(0)),
                    Affine3A::from_scale_rotation_translation(
                        Vec3::splat(rng.range(0.3, 1.2)),
                        Quat::from_rotation_y(rng.range(-3.0, 3.0)),
                        at,
                    ),
                ),
            };
            Instance {
                shape,
                world_from_object: m,
                material: MaterialId(0),
                lights: LightSetId(0),
                sidedness: sides[i % 3],
            }
        })
        .collect();
    let desc = SceneDesc {
        materials: vec![Material::default()],
        meshes: vec![mesh],
        instances,
        ..SceneDesc::default()
    };
    Scene::build(desc).expect("scene builds")
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn prepare_beam_avx(s: &Scene, beam: &mut Beam) {
    s.prepare_beam::<true>(beam)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn intersect_beam_avx(s: &Scene, beam: &Beam, i: usize, t_min: f32) -> Option<Hit> {
    s.intersect_beam::<true>(beam, i, t_min, f32::INFINITY, Filter::ALL)
}

#[test]
fn beam_answers_equal_single_rays() {
    let avx = cfg!(target_arch = "x86_64") && crate::simd::wide_simd();
    let mut rng = SplitMix64(11);
    let (mut used, mut bundles, mut hits, mut rays, mut meshes) = (0, 0, 0, 0, 0);
    let mut beam = Beam::default();
    for seed in 0..3 {
        let s = field(seed);
        for b in 0..400 {
            // Pinhole pixels of several sizes, orthographic pixels (parallel rays from a
            // small square), and directions with a component at or across zero.
            let eye = rng.vec3(-20.0, 20.0) * Vec3::new(1.0, 0.5, 1.0) + Vec3::Z * 14.0;
            let target = rng.vec3(-8.0, 8.0);
            let mut axis = target - eye;
            if b % 7 == 0 {
                axis.x = 0.0;
            }
            let spread = [1e-4, 2e-3, 3e-2, 0.4][b % 4];
            let ortho = b % 3 == 0;
            let side = axis.any_orthonormal_vector();
            let up = axis.normalize().cross(side);
            beam.fill((0..16).map(|_| {
                let (u, v) = (rng.range(-1.0, 1.0), rng.range(-1.0, 1.0));
                if ortho {
                    Ray::new(eye + (side * u + up * v) * spread * 10.0, axis)
                } else {
                    Ray::new(eye, axis + (side * u + up * v) * spread * axis.length())
                }
            }));
            bundles += 1;
            for use_avx in [false, true] {
                if use_avx && !avx {
                    continue;
                }
                if use_avx {
                    // SAFETY: the CPU has AVX (checked above).
                    #[cfg(target_arch = "x86_64")]
                    unsafe {
                        prepare_beam_avx(&s, &mut beam)
                    };
                } else {
                    s.prepare_beam::<false>(&mut beam);
                }
                used += beam.used() as u32;
                meshes += beam.meshes_gathered();
                for i in 0..beam.rays().len() {
                    let ray = beam.rays()[i];
                    for t_min in [0.0, rng.range(0.0, 25.0)] {
                        let want = s.intersect_no_uv(&ray, t_min, f32::INFINITY);
                        let got = if use_avx {
                            // SAFETY: as above.
                            #[cfg(target_arch = "x86_64")]
                            unsafe {
                                intersect_beam_avx(&s, &beam, i, t_min)
                            }
                            #[cfg(not(target_arch = "x86_64"))]
                            unreachable!()
                        } else {
                            s.intersect_beam::<false>(&beam, i, t_min, f32::INFINITY, Filter::ALL)
                        };
                        assert_eq!(got, want, "seed {seed} bundle {b} ray {i} t_min {t_min}");
                        hits += want.is_some() as u32;
                        rays += 1;
                    }
                }
            }
        }
    }
    // Not vacuous: most bundles went through the leaves, and many rays hit something.
    let runs = bundles * if avx { 2 } else { 1 };
    assert!(used * 2 > runs, "beam used in {used} of {runs} bundles");
    assert!(
        used < runs,
        "wide bundles should overflow the cap sometimes"
    );
    assert!(hits * 8 > rays, "{hits} hits of {rays} rays");
    assert!(
        meshes > 500,
        "only {meshes} mesh candidates got their own leaves"
    );
    eprintln!("beam used in {used} of {runs} bundles ({meshes} mesh leaf lists); {hits} hits of {rays} rays");
}

#[test]
fn beam_of_one_instance_and_of_bad_rays() {
    let s = single(
        Shape::Sphere { radius: 1.0 },
        Affine3A::IDENTITY,
        Sidedness::AsIs,
    );
    let mut beam = Beam::default();
    beam.fill([Ray::new(Vec3::Z * 5.0, Vec3::new(1e-3, 2e-3, -1.0)); 4]);
    s.prepare_beam::<false>(&mut beam);
    assert!(beam.used());
    let want = s.intersect_no_uv(&beam.rays()[0], 0.0, f32::INFINITY);
    assert!(want.is_some());
    assert_eq!(
        s.intersect_beam::<false>(&beam, 0, 0.0, f32::INFINITY, Filter::ALL),
        want
    );
    // A non-finite ray in a bundle: not gathered, and that ray misses.
    let f = field(1);
    beam.fill([
        Ray::new(Vec3::Z * 30.0, -Vec3::Z),
        Ray::new(Vec3::Z * 30.0, Vec3::new(f32::NAN, 0.0, -1.0)),
    ]);
    f.prepare_beam::<false>(&mut beam);
    assert!(!beam.used());
    assert_eq!(
        f.intersect_beam::<false>(&beam, 1, 0.0, f32::INFINITY, Filter::ALL),
        None
    );
    // An index past the rays is no ray.
    assert_eq!(
        f.intersect_beam::<false>(&beam, 2, 0.0, f32::INFINITY, Filter::ALL),
        None
    );
}

/// An n × n grid of quads, two triangles each, its vertex (x, y) at `at(x, y)`.
fn grid(n: u32, at: impl Fn(f32, f32) -> Vec3) -> Mesh {
    let mut mesh = Mesh::default();
    for y in 0..=n {
        for x in 0..=n {
            mesh.positions.push(at(x as f32, y as f32));
        }
    }
    let v = |x: u32, y: u32| y * (n + 1) + x;
    for y in 0..n {
        for x in 0..n {
            mesh.triangles.push([v(x, y), v(x + 1, y), v(x + 1, y + 1)]);
            mesh.triangles.push([v(x, y), v(x + 1, y + 1), v(x, y + 1)]);
        }
    }
    mesh
}

/// Exact ties everywhere: a grid of shared-edge triangles placed twice at the same
/// transform (equal t, instances decide), once rotated, and spheres and boxes doubled.
fn ties() -> Scene {
    let mesh = grid(8, |x, y| Vec3::new(x * 0.5 - 2.0, y * 0.5 - 2.0, 0.0));
    let inst = |shape, m, sidedness| Instance {
        shape,
        world_from_object: m,
        material: MaterialId(0),
        lights: LightSetId(0),
        sidedness,
    };
    let grid = Shape::Mesh(crate::scene::MeshId(0));
    let mut instances = vec![
        inst(grid, Affine3A::IDENTITY, Sidedness::AsIs),
        inst(grid, Affine3A::IDENTITY, Sidedness::TwoSided),
        inst(grid, Affine3A::from_rotation_x(0.7), Sidedness::CullBack),
    ];
    for k in 0..6 {
        let c = Vec3::new(k as f32 - 2.5, 0.5, 1.5);
        for _ in 0..2 {
            instances.push(inst(
                Shape::Sphere { radius: 0.3 },
                Affine3A::from_translation(c),
                Sidedness::AsIs,
            ));
            instances.push(inst(
                Shape::Cuboid {
                    half: Vec3::splat(0.2),
                },
                Affine3A::from_translation(c - Vec3::Y),
                Sidedness::AsIs,
            ));
        }
    }
    let desc = SceneDesc {
        materials: vec![Material::default()],
        meshes: vec![mesh],
        instances,
        ..SceneDesc::default()
    };
    Scene::build(desc).expect("scene builds")
}

/// `got` is `want` but for the surface chosen among (near) ties, hit at the same `t` or
/// within an ulp or two of it: a tree walk can cull the box of such a surface when the
/// box's computed entry rounds past the hit found first, so which one it reports depends
/// on the order boxes are visited in, and a packet (like the scalar beam walk before it)
/// visits them in the beam's order, not the single ray's.
#[track_caller]
fn same_but_tie(got: Option<Hit>, want: Option<Hit>, ctx: &str) {
    let (Some(g), Some(w)) = (got, want) else {
        panic!("{got:?} vs {want:?}: {ctx}");
    };
    let ulps = (i64::from(g.t.to_bits()) - i64::from(w.t.to_bits())).abs();
    assert!(ulps <= 2, "{g:?} vs {w:?}: {ctx}");
    assert!(
        ulps > 0 || (g.instance, g.prim) != (w.instance, w.prim),
        "{ctx}"
    );
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn packet_avx(
    s: &Scene,
    beam: &Beam,
    q: &Query,
    hits: &mut [Option<Hit>],
    uv_hits: &mut [Option<Hit>],
    blocked: &mut [bool],
) -> u32 {
    s.intersect_packet::<true, false>(beam, q, hits);
    s.intersect_packet::<true, true>(beam, q, uv_hits);
    s.occluded_packet::<true>(beam, q, blocked);
    let mut best = [Best::new(0.0); LANES];
    s.packet::<true, false>(beam, q, &mut best)
}

#[test]
fn packets_equal_single_rays() {
    assert!(
        !cfg!(target_arch = "x86_64") || crate::simd::wide_simd(),
        "the packet kernels need AVX, which this x86_64 CPU lacks: nothing would be tested"
    );
    #[cfg(target_arch = "x86_64")]
    {
        let mut rng = SplitMix64(23);
        let mut beam = Beam::default();
        let (mut lanes, mut packed, mut hits, mut edge_rays) = (0u32, 0u32, 0u32, 0u32);
        let mut tie_splits = 0u32;
        let scenes = [field(0), field(1), ties()];
        for (si, s) in scenes.iter().enumerate() {
            let n_inst = s.desc().instances.len() as u32;
            for b in 0..300 {
                let tie_scene = si == 2;
                let eye = if tie_scene {
                    Vec3::new(
                        rng.range(-1.0, 1.0),
                        rng.range(-1.0, 1.0),
                        rng.range(3.0, 6.0),
                    )
                } else {
                    rng.vec3(-20.0, 20.0) * Vec3::new(1.0, 0.5, 1.0) + Vec3::Z * 14.0
                };
                let target = if tie_scene {
                    Vec3::new(rng.range(-1.5, 1.5), rng.range(-1.5, 1.5), 0.0)
                } else {
                    rng.vec3(-8.0, 8.0)
                };
                let mut axis = target - eye;
                match b % 6 {
                    0 => axis.x = 0.0,
                    // Near a diagonal: the lanes' dominant axes (permutations) differ.
                    1 => axis = Vec3::new(1.0, 1.0, rng.range(-0.01, 0.01)) * axis.length(),
                    _ => {}
                }
                let spread = [1e-4, 2e-3, 3e-2, 0.2][b % 4];
                let ortho = b % 3 == 0;
                let side = axis.any_orthonormal_vector();
                let up = axis.normalize().cross(side);
                beam.fill((0..16).map(|k| {
                    if tie_scene && k % 2 == 0 {
                        // Through a grid vertex or edge midpoint: edge functions 0.
                        let (gx, gy) = ((rng.next_u64() % 9) as f32, (rng.next_u64() % 17) as f32);
                        let p = Vec3::new(gx * 0.5 - 2.0, gy * 0.25 - 2.0, 0.0);
                        edge_rays += 1;
                        return Ray::new(eye, p - eye);
                    }
                    let (u, v) = (rng.range(-1.0, 1.0), rng.range(-1.0, 1.0));
                    if ortho {
                        Ray::new(eye + (side * u + up * v) * spread * 10.0, axis)
                    } else {
                        Ray::new(eye, axis + (side * u + up * v) * spread * axis.length())
                    }
                }));
                let far = if b % 5 == 0 {
                    rng.range(1.0, 30.0)
                } else {
                    f32::INFINITY
                };
                if far.is_finite() {
                    beam.set_far(far);
                }
                // SAFETY: the CPU has AVX (asserted above).
                unsafe { prepare_beam_avx(s, &mut beam) };
                for first in [0, LANES] {
                    let mut q = Query::uniform(first, LANES, 0.0, far);
                    for l in 0..LANES {
                        if rng.next_u64().is_multiple_of(3) {
                            q.t_min[l] = rng.range(0.0, 20.0);
                        }
                        if rng.next_u64().is_multiple_of(3) {
                            q.t_max[l] = rng.range(0.0, far.min(40.0));
                        }
                        if rng.next_u64().is_multiple_of(4) {
                            q.filter[l] = Filter {
                                skip: (rng.next_u64() % u64::from(n_inst)) as u32,
                            };
                        }
                    }
                    // One packet in four is short.
                    if b % 4 == 1 {
                        q.n = 1 + (rng.next_u64() % LANES as u64) as usize;
                    }
                    let mut got = [None; LANES];
                    let mut got_uv = [None; LANES];
                    let mut got_any = [false; LANES];
                    // SAFETY: as above.
                    let done =
                        unsafe { packet_avx(s, &beam, &q, &mut got, &mut got_uv, &mut got_any) };
                    packed += done.count_ones();
                    for l in 0..q.n {
                        let ray = beam.rays()[first + l];
                        let (t0, t1, f) = (q.t_min[l], q.t_max[l], q.filter[l]);
                        let want = s.intersect_from(&ray, t0, t1, f);
                        let ctx = format!("scene {si} bundle {b} lane {l} of {first}: {q:?}");
                        // The frames' reference: the scalar walk of the same beam.
                        let scalar = s.intersect_beam::<false>(&beam, first + l, t0, t1, f);
                        assert_eq!(got[l], scalar, "{ctx}");
                        if !tie_scene {
                            assert_eq!(got[l], want, "{ctx}");
                        } else if got[l] != want {
                            tie_splits += 1;
                            same_but_tie(got[l], want, &ctx);
                        }
                        let want_uv = s.closest::<true>(&ray, t0, t1, f);
                        if got[l] == want {
                            assert_eq!(got_uv[l], want_uv, "{ctx}");
                        }
                        assert_eq!(got_any[l], s.occluded_from(&ray, t0, t1, f), "{ctx}");
                        hits += want.is_some() as u32;
                        lanes += 1;
                    }
                }
            }
        }
        // Not vacuous: most lanes went through packets, many of them hit something.
        assert!(packed * 2 > lanes, "{packed} of {lanes} lanes in packets");
        assert!(hits * 4 > lanes, "{hits} hits of {lanes} lanes");
        assert!(edge_rays > 1000);
        // Exact ties across boxes are what the tie scene is made of, yet most of them
        // are decided alike.
        assert!(
            tie_splits * 20 < hits,
            "{tie_splits} ties split of {hits} hits"
        );
        eprintln!(
            "{packed} of {lanes} lanes in packets, {hits} hits, {tie_splits} ties decided \
             differently from the single ray's traversal"
        );
    }
}

#[test]
fn any_hit_walk_agrees_with_closest_hit() {
    // The any-hit walk visits children unordered and stops at the first hit: it must
    // still say "blocked" exactly when a closest hit exists in the same open range, on
    // incoherent rays (origins inside and outside the field, every direction, axis-aligned
    // and grazing ones) with and without the wide node test.
    let mut rng = SplitMix64(11);
    let mut s = field(3);
    let (mut blocked, mut rays) = (0, 0);
    for wide in [true, false] {
        s.set_wide_simd(wide);
        for k in 0..20_000 {
            let origin = rng.vec3(-12.0, 12.0);
            let mut dir = rng.vec3(-1.0, 1.0);
            // Axis-aligned directions: infinite reciprocals in the slab test.
            match k % 7 {
                0 => dir = Vec3::new(dir.x, 0.0, 0.0),
                1 => dir = Vec3::new(0.0, dir.y, dir.z),
                _ => {}
            }
            let ray = Ray::new(origin, dir);
            let (t_min, t_max) = match k % 3 {
                0 => (0.0, f32::INFINITY),
                1 => (rng.range(0.0, 5.0), rng.range(5.0, 30.0)),
                _ => (0.0, rng.range(0.0, 3.0)),
            };
            let want = s.intersect(&ray, t_min, t_max).is_some();
            assert_eq!(
                s.occluded(&ray, t_min, t_max),
                want,
                "ray {k} wide {wide}: {ray:?}"
            );
            blocked += want as u32;
            rays += 1;
        }
    }
    // Not vacuous: a share of the rays is blocked (about 8 %), most are not.
    assert!(
        blocked * 20 > rays && blocked * 2 < rays,
        "{blocked} of {rays}"
    );
}

#[test]
fn batches_equal_single_rays() {
    let mut rng = SplitMix64(5);
    for (k, s) in [field(2), ties()].iter().enumerate() {
        let mut rays: Vec<Ray> = (0..1000)
            .map(|k| {
                let eye = Vec3::new(0.5, 0.3, 14.0);
                let d = Vec3::new(k as f32 % 32.0 - 16.0, (k / 32) as f32 - 16.0, -30.0);
                Ray::new(eye, d + rng.vec3(-0.01, 0.01))
            })
            .collect();
        // Bad rays and degenerate directions in the batch: they hit nothing, and their
        // neighbours are still answered.
        rays[3].dir = Vec3::ZERO;
        rays[40].dir.x = f32::NAN;
        rays[41].origin.y = f32::INFINITY;
        rays[77].dir = Vec3::new(0.0, 0.0, -1.0);
        for (t_min, t_max) in [(0.0, f32::INFINITY), (2.0, 15.0), (0.0, 0.5)] {
            let mut hits = vec![None; rays.len() + 3];
            let mut blocked = vec![true; rays.len()];
            s.intersect_many(&rays, t_min, t_max, &mut hits);
            s.occluded_many(&rays, t_min, t_max, &mut blocked);
            for (i, r) in rays.iter().enumerate() {
                let want = s.intersect(r, t_min, t_max);
                // Exactly the single ray's answer, ties included (scene {k}).
                assert_eq!(hits[i], want, "scene {k} ray {i}");
                assert_eq!(blocked[i], s.occluded(r, t_min, t_max), "ray {i}");
            }
            assert!(hits[rays.len()..].iter().all(Option::is_none));
        }
        assert!(s.intersect(&rays[3], 0.0, f32::INFINITY).is_none());
    }
}

/// One bumpy mesh of 20,000 triangles as the only instance (the packet walk of a deep
/// mesh tree without the top level), with shared edges and vertices that rays of a grid
/// pass exactly through.
fn one_mesh() -> Scene {
    let mesh = grid(100, |x, y| {
        let (x, y) = (x / 10.0 - 5.0, y / 10.0 - 5.0);
        Vec3::new(x, y, (x * 1.3).sin() * (y * 0.7).cos())
    });
    let desc = SceneDesc {
        materials: vec![Material::default()],
        meshes: vec![mesh],
        instances: vec![Instance {
            shape: Shape::Mesh(crate::scene::MeshId(0)),
            world_from_object: Affine3A::from_rotation_z(0.3),
            material: MaterialId(0),
            lights: LightSetId(0),
            sidedness: Sidedness::TwoSided,
        }],
        ..SceneDesc::default()
    };
    Scene::build(desc).expect("scene builds")
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn forms_packet(rays: &[Ray]) -> bool {
    let o: [Vec3; LANES] = std::array::from_fn(|l| rays[l].origin);
    let d: [Vec3; LANES] = std::array::from_fn(|l| rays[l].dir);
    crate::bvh::packet::BoxRay8::new(&o, &d, 0xff).is_some()
}

#[test]
fn batch_packets_equal_single_rays() {
    assert!(
        !cfg!(target_arch = "x86_64") || crate::simd::wide_simd(),
        "the packet walk needs AVX, which this x86_64 CPU lacks: nothing would be tested"
    );
    let mut rng = SplitMix64(77);
    let (mut packets, mut hit) = (0usize, 0usize);
    for (k, s) in [one_mesh(), field(3), ties()].iter().enumerate() {
        for e in 0..6 {
            // Camera rays of a 64×64 block, row by row (eight neighbours a packet), from
            // eyes around the scene; every third eye's rays run exactly along the grid.
            let eye = Vec3::new(
                rng.range(-3.0, 3.0),
                rng.range(-3.0, 3.0),
                rng.range(6.0, 14.0),
            );
            let look = -eye + rng.vec3(-1.0, 1.0);
            let (right, up) = (Vec3::X * 0.02, Vec3::Y * 0.02);
            let rays: Vec<Ray> = (0..64 * 64)
                .map(|i| {
                    let (x, y) = ((i % 64) as f32 - 32.0, (i / 64) as f32 - 32.0);
                    let d = look + right * x + up * y;
                    Ray::new(
                        eye,
                        if e % 3 == 0 {
                            d
                        } else {
                            d + rng.vec3(-1e-3, 1e-3)
                        },
                    )
                })
                .collect();
            #[cfg(target_arch = "x86_64")]
            for chunk in rays.chunks(LANES) {
                // SAFETY: AVX checked above.
                packets += unsafe { forms_packet(chunk) } as usize;
            }
            for (t_min, t_max) in [(0.0, f32::INFINITY), (5.0, 11.0)] {
                let mut hits = vec![None; rays.len()];
                s.intersect_many(&rays, t_min, t_max, &mut hits);
                for (i, r) in rays.iter().enumerate() {
                    let want = s.intersect(r, t_min, t_max);
                    hit += want.is_some() as usize;
                    // Exactly the single ray's answer: t, instance, prim, u, v.
                    assert_eq!(hits[i], want, "scene {k} eye {e} ray {i}");
                }
            }
        }
    }
    // Most batches were packets, and rays hit: the packet walk was what answered.
    assert!(
        packets > 8000 && hit > 40_000,
        "{packets} packets, {hit} hits"
    );
}

/// Every leaf child of `bvh`: its parent reference (node index · 8 + slot).
fn leaf_refs(bvh: &Bvh8) -> Vec<u32> {
    let mut out = Vec::new();
    for (i, n) in bvh.nodes.iter().enumerate() {
        for (slot, &c) in n.child.as_flattened().iter().enumerate() {
            if c != NONE && c & crate::bvh::wide::LEAF != 0 {
                out.push((i as u32) << 3 | slot as u32);
            }
        }
    }
    out
}

/// Whether `admits` says of every leaf of `bvh` exactly whether the full any-hit walk of
/// `(o, d)` over `[t_min, t_max]` reaches it; the number of leaves it reaches.
fn admits_matches_walk<const AVX: bool>(
    bvh: &Bvh8,
    leaves: &[u32],
    o: Vec3,
    d: Vec3,
    t_min: f32,
    t_max: f32,
) -> usize {
    let ray = BoxRay4::new(o, d);
    let mut seen = std::collections::HashSet::new();
    bvh.traverse_any::<_, AVX, true>(&ray, t_min, t_max, |first, count, node| {
        assert!(
            seen.insert(bvh.leaf_ref(node, first, count)),
            "a leaf seen twice"
        );
        false
    });
    assert!(
        !seen.contains(&NONE),
        "a visited leaf not found under its node"
    );
    for &l in leaves {
        let admitted = bvh.admits::<AVX>(l, &ray, t_min, t_max);
        assert_eq!(
            admitted,
            seen.contains(&l),
            "leaf {l:#x}, ray {o} {d} [{t_min}, {t_max}]"
        );
    }
    seen.len()
}

#[test]
fn a_leaf_box_test_decides_whether_the_walk_reaches_the_leaf() {
    // `WideBvh::admits` tests only a leaf's own box: the walk must reach exactly the
    // leaves it admits (boxes nest, the slab test is monotone in the planes), on a mesh
    // tree and on a top-level tree, for rays from inside and outside, axis-aligned ones
    // (infinite reciprocals) included, with both node tests.
    let mut rng = SplitMix64(5);
    let (mesh_scene, top_scene) = (one_mesh(), field(3));
    let trees = [&mesh_scene.meshes[0].bvh, &top_scene.top];
    let mut reached = 0;
    for bvh in trees {
        let leaves = leaf_refs(bvh);
        assert!(leaves.len() > 20, "{} leaves", leaves.len());
        let (lo, hi) = (bvh.bounds.min, bvh.bounds.max);
        for k in 0..3000 {
            let o = lo + (hi - lo) * rng.vec3(-0.2, 1.2);
            // Mostly toward a point of the tree's box, so that rays meet leaves.
            let mut d = lo + (hi - lo) * rng.vec3(0.0, 1.0) - o;
            match k % 5 {
                0 => d = Vec3::new(d.x, 0.0, 0.0),
                1 => d = Vec3::new(0.0, d.y, d.z),
                // Origins exactly on a corner plane of the tree's box.
                2 => d = Vec3::new(0.0, d.y, 0.0) + Vec3::Z * (o.x - lo.x).signum(),
                _ => {}
            }
            let (t_min, t_max) = match k % 3 {
                0 => (0.0, f32::INFINITY),
                1 => (1e-4, 1.0),
                _ => (rng.range(0.0, 2.0), rng.range(2.0, 40.0)),
            };
            reached += admits_matches_walk::<false>(bvh, &leaves, o, d, t_min, t_max);
            #[cfg(target_arch = "x86_64")]
            if crate::simd::wide_simd() {
                admits_matches_walk::<true>(bvh, &leaves, o, d, t_min, t_max);
            }
        }
    }
    assert!(reached > 5000, "only {reached} leaves reached");
}

/// [`Scene::occluded_cached`] over `[0, 1]`, with the AVX walk when `wide` and the CPU
/// has AVX.
fn cached_query(s: &Scene, wide: bool, r: &Ray, f: Filter, cache: &mut ShadowCache) -> bool {
    #[cfg(target_arch = "x86_64")]
    if wide && crate::simd::wide_simd() {
        return s.occluded_cached::<true>(r, 0.0, 1.0, f, cache);
    }
    let _ = wide;
    s.occluded_cached::<false>(r, 0.0, 1.0, f, cache)
}

#[test]
fn cached_blockers_give_the_walks_answers() {
    // Shadow rays from the hits of camera rays, in row order, toward lights around the
    // scene: `occluded_many` (which tries the last blocker first) and the frames' cached
    // query with a filter must answer each exactly as the ray's own walk does, and the
    // cache must have answered many of them.
    let mut rng = SplitMix64(31);
    let (mut blocked, mut shadow) = (0, 0);
    CACHE_HITS.with(|c| c.set(0));
    for (k, mut s) in [one_mesh(), field(3), ties()].into_iter().enumerate() {
        for wide in [true, false] {
            s.set_wide_simd(wide);
            for e in 0..4 {
                let eye = Vec3::new(
                    rng.range(-3.0, 3.0),
                    rng.range(-3.0, 3.0),
                    rng.range(6.0, 14.0),
                );
                let look = -eye + rng.vec3(-1.0, 1.0);
                let light = rng.vec3(-10.0, 10.0) + Vec3::Z * 4.0;
                let mut rays = Vec::new();
                let mut filters = Vec::new();
                for i in 0..48 * 48 {
                    let (x, y) = ((i % 48) as f32 - 24.0, (i / 48) as f32 - 24.0);
                    let r = Ray::new(eye, look + Vec3::new(x, y, 0.0) * 0.03);
                    if let Some(h) = s.intersect(&r, 0.0, f32::INFINITY) {
                        let p = r.at(h.t);
                        rays.push(Ray::new(p, light - p));
                        filters.push(if i % 2 == 0 {
                            Filter::ALL
                        } else {
                            Filter { skip: h.instance }
                        });
                    }
                }
                let mut many = vec![false; rays.len()];
                s.occluded_many(&rays, 1e-4, 1.0, &mut many);
                let mut cache = ShadowCache::default();
                for (i, r) in rays.iter().enumerate() {
                    let want = s.occluded(r, 1e-4, 1.0);
                    assert_eq!(many[i], want, "scene {k} eye {e} ray {i}");
                    blocked += want as usize;
                    let f = filters[i];
                    let cached = cached_query(&s, wide, r, f, &mut cache);
                    assert_eq!(
                        cached,
                        s.occluded_from(r, 0.0, 1.0, f),
                        "scene {k} eye {e} ray {i}, filtered"
                    );
                }
                shadow += rays.len();
            }
        }
    }
    let hits = CACHE_HITS.with(|c| c.get());
    assert!(
        blocked > shadow / 10 && hits > blocked / 4,
        "{shadow} shadow rays, {blocked} blocked, {hits} from the cache"
    );
}

#[test]
fn only_closed_convex_solids_are_skipped_by_rays_leaving_them() {
    // A ray leaving the top of each shape upward may skip it only when the shape is a
    // closed convex solid: an open cone or cylinder can be met again from outside
    // (through its open end), a mesh is not known to be convex.
    let cone = |parts| {
        Shape::Cone(Cone {
            bottom_radius: 1.0,
            height: 2.0,
            parts,
        })
    };
    let cyl = |parts| {
        Shape::Cylinder(Cylinder {
            radius: 1.0,
            height: 2.0,
            parts,
        })
    };
    let all = Cylinder::SIDES | Cylinder::TOP | Cylinder::BOTTOM;
    for (shape, convex) in [
        (Shape::Sphere { radius: 1.0 }, true),
        (Shape::Cuboid { half: Vec3::ONE }, true),
        (cone(Cone::SIDES | Cone::BOTTOM), true),
        (cone(Cone::SIDES), false),
        (cyl(all), true),
        (cyl(Cylinder::SIDES | Cylinder::TOP), false),
    ] {
        let s = single(
            shape,
            Affine3A::from_scale(Vec3::new(2.0, 1.0, 0.5)),
            Sidedness::AsIs,
        );
        let ray = Ray::new(Vec3::new(0.05, 5.0, 0.02), Vec3::NEG_Y);
        let hit = s
            .intersect(&ray, 0.0, f32::INFINITY)
            .expect("hit from above");
        let it = s.interaction(&ray, &hit);
        let out = s.leaves_convex(&it, Vec3::Y);
        assert_eq!(out != Filter::ALL, convex, "{shape:?}");
        // Going back in never skips.
        assert_eq!(s.leaves_convex(&it, Vec3::NEG_Y), Filter::ALL);
        if convex {
            assert!(s
                .intersect_from(&it.spawn(Vec3::Y), 0.0, f32::INFINITY, out)
                .is_none());
            assert!(!s.occluded_from(&it.spawn(Vec3::Y), 0.0, f32::INFINITY, out));
        }
    }
}

#[test]
fn only_similarities_and_axis_scales_get_a_fast_form() {
    let shear = Affine3A::from_mat3(Mat3::from_cols(Vec3::X, Vec3::new(0.3, 1.0, 0.0), Vec3::Z));
    let squash = Affine3A::from_scale(Vec3::new(1.0, 2.0, 1.0));
    let turn = Affine3A::from_rotation_y(0.5);
    let mirror = Affine3A::from_scale(Vec3::new(-1.0, 1.0, 1.0));
    let sphere = Shape::Sphere { radius: 1.0 };
    let cube = Shape::Cuboid { half: Vec3::ONE };
    let form = |shape, m| single(shape, m, Sidedness::AsIs).placed[0].fast;
    assert_eq!(form(sphere, shear), Fast::General);
    assert_eq!(form(sphere, squash), Fast::General);
    assert!(matches!(form(sphere, turn), Fast::Sphere { .. }));
    assert!(matches!(form(sphere, mirror), Fast::Sphere { .. }));
    assert_eq!(form(cube, shear), Fast::General);
    assert_eq!(form(cube, turn), Fast::General);
    // A mirrored box would swap its faces' part numbers: left to the general path.
    assert_eq!(form(cube, mirror), Fast::General);
    assert!(matches!(form(cube, squash), Fast::Cuboid { .. }));
}
