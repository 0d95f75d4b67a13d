//! The recursive model (`Shading::Raytrace`) against hand-derived values: the law of
//! reflection, Snell's law through a slab, total internal reflection, invisible clear
//! glass, shadow transmittance, depth and weight limits, robust secondary rays at scene
//! scales 1e-4 to 1e4, no light through closed meshes, and frames that do not depend on the
//! thread count or on bundling.

use glam::{Affine3A, Quat, Vec3};
use render::{
    reflect, refract, render, trace_pixel, Aovs, Camera, Cone, Cylinder, Frame, Instance, Light,
    LightKind, LightSetId, Material, MaterialId, Mesh, MeshId, Projection, RayKind, RenderSettings,
    SamplerKind, Scene, SceneDesc, Shading, Shape, Sidedness,
};

fn no_progress(_: u64) {}

/// A material that shows only what it reflects and transmits (no ambient, no diffuse).
fn clear(tau: f32, kr: f32, ior: f32) -> Material {
    Material {
        ambient: Vec3::ZERO,
        diffuse: Vec3::ZERO,
        transparency: tau,
        reflective: Vec3::splat(kr),
        ior,
        ..Material::default()
    }
}

fn inst(shape: Shape, m: Affine3A, material: u32) -> Instance {
    Instance {
        shape,
        world_from_object: m,
        material: MaterialId(material),
        lights: LightSetId(0),
        sidedness: Sidedness::AsIs,
    }
}

fn build(desc: SceneDesc) -> Scene {
    Scene::build(desc).expect("scene builds")
}

/// An orthographic camera at `position` looking along `dir`, view height `height`.
fn ortho(position: Vec3, dir: Vec3, height: f32) -> Camera {
    Camera {
        position,
        orientation: Quat::from_rotation_arc(Vec3::NEG_Z, dir.normalize()),
        projection: Projection::Orthographic { height },
        ..Camera::inventor_default()
    }
}

/// The same view under the viewer's model.
fn phong_frame(scene: &Scene, cam: &Camera, s: &RenderSettings) -> Frame {
    let s = RenderSettings {
        shading: Shading::Phong,
        ..s.clone()
    };
    render(scene, cam, &s, &no_progress).unwrap()
}

fn settings(w: u32, h: u32) -> RenderSettings {
    RenderSettings {
        width: w,
        height: h,
        shading: Shading::Raytrace,
        threads: Some(1),
        ..RenderSettings::default()
    }
}

#[track_caller]
fn close_v(a: Vec3, b: Vec3, tol: f32) {
    assert!((a - b).abs().max_element() <= tol, "{a} vs {b}");
}

fn point_light(p: Vec3) -> Light {
    Light {
        kind: LightKind::Point { position: p },
        color: Vec3::ONE,
    }
}

#[test]
fn reflect_and_refract_obey_the_laws() {
    let n = Vec3::Y;
    for deg in [0.0f32, 10.0, 30.0, 45.0, 80.0] {
        let th = deg.to_radians();
        let d = Vec3::new(th.sin(), -th.cos(), 0.0);
        let r = reflect(d, n);
        // Angle of incidence = angle of reflection, in the plane of d and n.
        assert!((r.dot(n) - (-d).dot(n)).abs() < 1e-6, "{deg}: {r}");
        close_v(r, Vec3::new(th.sin(), th.cos(), 0.0), 1e-6);
        // Snell: sin θt = sin θi / 1.5, bending towards the normal.
        let t = refract(d, n, 1.0 / 1.5).expect("air to glass never reflects totally");
        assert!((t.length() - 1.0).abs() < 1e-6);
        let sin_t = t.x;
        assert!((sin_t - th.sin() / 1.5).abs() < 1e-6, "{deg}: {t}");
        assert!(t.y < 0.0);
    }
    // η ratio 1: the direction is unchanged, bit for bit.
    let d = Vec3::new(0.3, -0.8, 0.1).normalize();
    assert_eq!(refract(d, Vec3::Y, 1.0), Some(d));
}

#[test]
fn total_internal_reflection_starts_at_the_critical_angle() {
    // From glass (1.5) into air: θc = asin(1/1.5) = 41.8103°.
    let critical = (1.0f32 / 1.5).asin();
    let at = |th: f32| Vec3::new(th.sin(), -th.cos(), 0.0);
    let below = refract(at(critical - 1e-3), Vec3::Y, 1.5).expect("below θc it refracts");
    // Just below the critical angle the ray leaves almost along the surface.
    assert!(below.x > 0.99, "{below}");
    assert_eq!(refract(at(critical + 1e-3), Vec3::Y, 1.5), None);
    assert_eq!(refract(at(1.2), Vec3::Y, 1.5), None);

    // End to end: a camera inside a wide glass box looks up at 60° from the normal of the
    // top face. The ray meets the face from inside (back side), reflects totally, and the
    // transmitted share follows the mirror direction (sin 60°, −cos 60°, 0).
    let desc = SceneDesc {
        materials: vec![clear(1.0, 0.0, 1.5)],
        light_sets: vec![vec![]],
        instances: vec![inst(
            Shape::Cuboid {
                half: Vec3::new(50.0, 1.0, 50.0),
            },
            Affine3A::IDENTITY,
            0,
        )],
        ..SceneDesc::default()
    };
    let th = 60f32.to_radians();
    let d = Vec3::new(th.sin(), th.cos(), 0.0);
    let cam = ortho(Vec3::ZERO, d, 1e-3);
    let scene = build(desc);
    let traced = trace_pixel(&scene, &cam, &settings(1, 1), 0, 0).unwrap();
    let tree = &traced.samples[0];
    let first = tree[0].hit.as_ref().expect("the top face");
    assert!(!first.entering && first.total_internal_reflection);
    assert_eq!(tree[1].kind, RayKind::Reflected);
    close_v(tree[1].dir, Vec3::new(th.sin(), -th.cos(), 0.0), 1e-5);

    // With k_r 0.5 as well, the mirror and the transmitted shares are one ray of weight
    // k_r + τ = 1.5 a bounce: inside the slab every bounce reflects totally, so the tree is
    // a chain of max_depth rays, not 2^max_depth.
    let mut desc = scene.desc().clone();
    desc.materials[0].reflective = Vec3::splat(0.5);
    let s = RenderSettings {
        max_depth: 12,
        min_weight: 0.0,
        ..settings(1, 1)
    };
    let traced = trace_pixel(&build(desc), &cam, &s, 0, 0).unwrap();
    let tree = &traced.samples[0];
    assert_eq!(tree.len(), 13, "{tree:#?}");
    for (k, r) in tree.iter().enumerate().skip(1) {
        assert_eq!((r.kind, r.depth), (RayKind::Reflected, k as u32));
        close_v(
            r.weight,
            Vec3::splat(1.5f32.powi(k as i32)),
            1e-3 * 1.5f32.powi(k as i32),
        );
    }
    assert_eq!(traced.counts.transmitted, 0);
}

#[test]
fn a_mirror_reflects_at_the_angle_it_is_met() {
    // A mirror (k_r 0.5, black) at y = 0 seen along (1, −1, 0)/√2 from (−5, 5.05, 0): the
    // ray meets the top face (y = 0.05) at the origin's column and leaves along (1, 1, 0)/√2
    // towards an emissive red sphere at (5, 5.05, 0). No lights, no ambient: the pixel is
    // k_r·red = (0.5, 0, 0).
    let red = Material {
        ambient: Vec3::ZERO,
        diffuse: Vec3::ZERO,
        emissive: Vec3::X,
        ..Material::default()
    };
    let desc = SceneDesc {
        materials: vec![clear(0.0, 0.5, 1.0), red],
        light_sets: vec![vec![]],
        instances: vec![
            inst(
                Shape::Cuboid {
                    half: Vec3::new(10.0, 0.05, 10.0),
                },
                Affine3A::IDENTITY,
                0,
            ),
            inst(
                Shape::Sphere { radius: 1.0 },
                Affine3A::from_translation(Vec3::new(5.0, 5.05, 0.0)),
                1,
            ),
        ],
        ..SceneDesc::default()
    };
    let d = Vec3::new(1.0, -1.0, 0.0).normalize();
    let cam = ortho(Vec3::new(-5.0, 5.05, 0.0), d, 1e-3);
    let scene = build(desc);
    let traced = trace_pixel(&scene, &cam, &settings(1, 1), 0, 0).unwrap();
    let tree = &traced.samples[0];
    let mirror = tree[0].hit.as_ref().expect("the mirror");
    close_v(mirror.p, Vec3::new(0.0, 0.05, 0.0), 1e-4);
    let r = &tree[1];
    assert_eq!(
        (r.kind, r.depth, r.parent),
        (RayKind::Reflected, 1, Some(0))
    );
    close_v(r.dir, Vec3::new(1.0, 1.0, 0.0).normalize(), 1e-6);
    assert!((r.dir.dot(Vec3::Y) - (-d).dot(Vec3::Y)).abs() < 1e-6);
    assert_eq!(r.hit.as_ref().map(|h| h.instance), Some(1));
    close_v(traced.color, Vec3::new(0.5, 0.0, 0.0), 1e-6);
    // The frame has the same pixel.
    let f = render(&scene, &cam, &settings(1, 1), &no_progress).unwrap();
    assert_eq!(f.pixel(0, 0), Some(traced.color.to_array()));
}

#[test]
fn a_slab_shifts_a_ray_sideways_and_keeps_its_direction() {
    // Glass slab of thickness h = 1 (η 1.5, τ 1) met at θ = 40°. Inside, sin θt = sin θ/1.5;
    // the exit ray is parallel to the entry ray, displaced sideways by
    // h·sin(θ − θt)/cos θt = 0.2305 (by hand: θt = 25.374°, sin 14.626° = 0.25250,
    // cos θt = 0.90353 → 0.27946·... see below, computed in f64).
    let h = 1.0f64;
    let th = 40f64.to_radians();
    let tht = (th.sin() / 1.5).asin();
    let shift = h * (th - tht).sin() / tht.cos();
    let desc = SceneDesc {
        materials: vec![clear(1.0, 0.0, 1.5)],
        light_sets: vec![vec![]],
        instances: vec![inst(
            Shape::Cuboid {
                half: Vec3::new(50.0, 0.5, 50.0),
            },
            Affine3A::IDENTITY,
            0,
        )],
        ..SceneDesc::default()
    };
    let d = Vec3::new(th.sin() as f32, -th.cos() as f32, 0.0);
    let o = Vec3::new(0.0, 0.5, 0.0) - 4.0 * d;
    let traced = trace_pixel(&build(desc), &ortho(o, d, 1e-3), &settings(1, 1), 0, 0).unwrap();
    let tree = &traced.samples[0];
    assert_eq!(tree.len(), 3, "{tree:#?}");
    let inside = &tree[1];
    assert_eq!(inside.kind, RayKind::Transmitted);
    assert!((inside.dir.x as f64 - tht.sin()).abs() < 1e-6);
    let back = inside.hit.as_ref().expect("the bottom face, from inside");
    assert!(!back.entering);
    let out = &tree[2];
    close_v(out.dir, d, 1e-6);
    // Distance between the parallel entry and exit lines.
    let lateral = (out.origin - tree[0].origin).cross(d).length() as f64;
    assert!(
        (lateral - shift).abs() < 1e-5,
        "shift {lateral} vs {shift} by hand"
    );
    assert!(out.hit.is_none());
}

/// Floor (top at y = 0, grey), a point light at (0, 5, 0), and `extra` instances.
fn floor_scene(extra: Vec<Instance>, materials: Vec<Material>) -> SceneDesc {
    let mut all = vec![Material {
        diffuse: Vec3::splat(0.6),
        ..Material::default()
    }];
    all.extend(materials);
    let mut instances = vec![inst(
        Shape::Cuboid {
            half: Vec3::new(10.0, 0.5, 10.0),
        },
        Affine3A::from_translation(Vec3::new(0.0, -0.5, 0.0)),
        0,
    )];
    instances.extend(extra);
    SceneDesc {
        materials: all,
        light_sets: vec![vec![point_light(Vec3::new(0.0, 5.0, 0.0))]],
        instances,
        ..SceneDesc::default()
    }
}

#[test]
fn shadow_rays_multiply_the_transparency_of_what_they_cross() {
    // A sphere of τ 0.5 at (0, 2, 0) between the floor point (0, 0, 0) and the light: the
    // shadow ray crosses two walls, S = 0.5² = 0.25. The camera looks at that point from the
    // side, below the sphere.
    let sphere = |m| {
        inst(
            Shape::Sphere { radius: 0.5 },
            Affine3A::from_translation(Vec3::new(0.0, 2.0, 0.0)),
            m,
        )
    };
    let half = Material {
        transparency: 0.5,
        ..Material::default()
    };
    let d = Vec3::new(5.0, -1.0, 0.0).normalize();
    let cam = ortho(Vec3::new(-5.0, 1.0, 0.0), d, 1e-3);
    let s_of = |desc: SceneDesc| {
        let t = trace_pixel(&build(desc), &cam, &settings(1, 1), 0, 0).unwrap();
        let hit = t.samples[0][0].hit.clone().expect("the floor");
        assert_eq!(hit.instance, 0);
        assert_eq!(hit.shadows.len(), 1, "one light, facing it");
        (hit.shadows[0].transmittance, hit.local, t.counts.shadow)
    };
    let (s, lit_half, rays) = s_of(floor_scene(vec![sphere(1)], vec![half.clone()]));
    assert_eq!(s, 0.25);
    assert_eq!(rays, 3, "two walls crossed, then the light");
    let (s, lit_full, _) = s_of(floor_scene(vec![], vec![]));
    assert_eq!(s, 1.0);
    let (s, lit_none, rays) = s_of(floor_scene(vec![sphere(1)], vec![Material::default()]));
    assert_eq!((s, rays), (0.0, 1), "an opaque surface ends the shadow ray");
    // Ambient is never shadowed: local = Ka·A + S·light term.
    let ambient = Vec3::splat(0.04);
    close_v(lit_none, ambient, 1e-6);
    close_v(lit_half, ambient + 0.25 * (lit_full - ambient), 1e-6);
}

#[test]
fn a_clear_sphere_of_index_one_is_invisible() {
    // τ 1, η 1, k_r 0: the sphere bends nothing and its local colour has weight 0; its
    // shadow lets all light through. The frame equals the frame without it.
    let with = floor_scene(
        vec![inst(
            Shape::Sphere { radius: 1.0 },
            Affine3A::from_translation(Vec3::new(0.3, 1.5, 0.2)),
            1,
        )],
        vec![clear(1.0, 0.0, 1.0)],
    );
    let without = floor_scene(vec![], vec![]);
    let cam = Camera {
        position: Vec3::new(0.0, 4.0, 6.0),
        orientation: Quat::from_rotation_x(-0.6),
        ..Camera::inventor_default()
    };
    let s = settings(24, 24);
    let a = render(&build(with), &cam, &s, &no_progress).unwrap();
    let b = render(&build(without), &cam, &s, &no_progress).unwrap();
    assert!(a.stats.ray_counts.transmitted > 0, "the sphere is in view");
    for (p, q) in a.color.iter().zip(&b.color) {
        close_v(Vec3::from(*p), Vec3::from(*q), 1e-5);
    }
}

/// Two mirrors facing each other across z = 0 and a camera between them looking down −z.
fn mirrors(kr: f32) -> Scene {
    let wall = |z: f32| {
        inst(
            Shape::Cuboid {
                half: Vec3::new(5.0, 5.0, 0.1),
            },
            Affine3A::from_translation(Vec3::new(0.0, 0.0, z)),
            0,
        )
    };
    build(SceneDesc {
        materials: vec![clear(0.0, kr, 1.0)],
        light_sets: vec![vec![]],
        instances: vec![wall(-2.0), wall(2.0)],
        ..SceneDesc::default()
    })
}

#[test]
fn depth_counts_bounces_between_two_mirrors() {
    let scene = mirrors(1.0);
    let cam = ortho(Vec3::ZERO, Vec3::NEG_Z, 1e-3);
    for max_depth in [0, 1, 3, 5, 9] {
        let s = RenderSettings {
            max_depth,
            min_weight: 0.0,
            ..settings(1, 1)
        };
        let t = trace_pixel(&scene, &cam, &s, 0, 0).unwrap();
        let tree = &t.samples[0];
        // The camera ray and one reflection per level, each from the previous one.
        assert_eq!(tree.len() as u32, max_depth + 1);
        for (k, r) in tree.iter().enumerate() {
            assert_eq!(r.depth as usize, k);
            assert_eq!(r.parent, k.checked_sub(1));
            assert!(r.hit.is_some(), "every ray meets a mirror");
        }
        assert_eq!(t.counts.reflected, u64::from(max_depth));
        let f = render(&scene, &cam, &s, &no_progress).unwrap();
        assert_eq!(f.stats.ray_counts.reflected, u64::from(max_depth));
    }
    // k_r 0.5 and a minimum weight of 0.1: weights 0.5, 0.25, 0.125 are traced, 0.0625 is
    // not, however deep the limit.
    let s = RenderSettings {
        max_depth: 20,
        min_weight: 0.1,
        ..settings(1, 1)
    };
    let t = trace_pixel(&mirrors(0.5), &cam, &s, 0, 0).unwrap();
    assert_eq!(t.counts.reflected, 3);

    // The deepest allowed path, 256 perfect reflections, runs (the recursion has the stack
    // for it, in the frame's workers and in the ray tree's thread); one more is refused.
    let deepest = RenderSettings {
        max_depth: RenderSettings::MAX_DEPTH_LIMIT,
        min_weight: 0.0,
        ..settings(2, 1)
    };
    let f = render(&scene, &cam, &deepest, &no_progress).unwrap();
    assert_eq!(f.stats.ray_counts.reflected, 2 * 256);
    let t = trace_pixel(&scene, &cam, &deepest, 0, 0).unwrap();
    assert_eq!(t.samples[0].len(), 257);
    let too_deep = RenderSettings {
        max_depth: RenderSettings::MAX_DEPTH_LIMIT + 1,
        ..deepest
    };
    assert!(matches!(
        render(&scene, &cam, &too_deep, &no_progress),
        Err(render::RenderError::DepthTooLarge {
            depth: 257,
            max: 256
        })
    ));
    assert!(trace_pixel(&scene, &cam, &too_deep, 0, 0).is_err());
}

#[test]
fn many_mirrors_and_glass_terminate_by_depth_and_weight() {
    // 8000 spheres that reflect and refract (k_r 0.9, τ 0.9, η 1.5) in a 20³ grid: every
    // hit spawns two rays, so a camera ray has at most 2^(d+1) − 2 descendants.
    let mut instances = Vec::new();
    for i in 0..20 {
        for j in 0..20 {
            for k in 0..20 {
                let c = Vec3::new(i as f32, j as f32, k as f32) - Vec3::splat(9.5);
                instances.push(inst(
                    Shape::Sphere { radius: 0.45 },
                    Affine3A::from_translation(c),
                    0,
                ));
            }
        }
    }
    let scene = build(SceneDesc {
        materials: vec![clear(0.9, 0.9, 1.5)],
        light_sets: vec![vec![]],
        instances,
        ..SceneDesc::default()
    });
    let cam = Camera {
        position: Vec3::new(0.0, 0.0, 0.3),
        ..Camera::inventor_default()
    };
    for max_depth in [3u32, 5] {
        let s = RenderSettings {
            max_depth,
            min_weight: 0.0,
            ..settings(12, 12)
        };
        let f = render(&scene, &cam, &s, &no_progress).unwrap();
        let c = f.stats.ray_counts;
        assert_eq!(c.primary, 144);
        let bound = c.primary * ((1 << (max_depth + 1)) - 2);
        assert!(c.reflected + c.transmitted <= bound, "{c:?}");
        assert!(c.reflected + c.transmitted > c.primary, "{c:?}");
    }
}

/// A closed box as a triangle mesh (12 triangles, CCW outward), half size 1.
fn box_mesh() -> Mesh {
    let p = |i: u32| {
        Vec3::new(
            if i & 1 == 0 { -1.0 } else { 1.0 },
            if i & 2 == 0 { -1.0 } else { 1.0 },
            if i & 4 == 0 { -1.0 } else { 1.0 },
        )
    };
    let quads = [
        [0, 2, 3, 1], // −z
        [4, 5, 7, 6], // +z
        [0, 1, 5, 4], // −y
        [2, 6, 7, 3], // +y
        [0, 4, 6, 2], // −x
        [1, 3, 7, 5], // +x
    ];
    let mut triangles = Vec::new();
    for q in quads {
        triangles.push([q[0], q[1], q[2]]);
        triangles.push([q[0], q[2], q[3]]);
    }
    Mesh {
        positions: (0..8).map(p).collect(),
        triangles,
        ..Mesh::default()
    }
}

#[test]
fn convex_shapes_never_shadow_or_reflect_themselves_at_any_scale() {
    // One convex shape alone, lit by the headlight and a point light, with k_r 0.5 and a
    // black background: shadow rays (only cast where N·L > 0) can meet nothing and mirror
    // rays must leave into the background, so the raytraced frame equals the Phong frame bit
    // for bit. A self-hit anywhere darkens a pixel. Scales 1e-4 to 1e4, far from the origin,
    // under similarities (world-space tests) and under rotation with anisotropic scale
    // (object-space tests).
    let shapes = [
        Shape::Sphere { radius: 1.0 },
        Shape::Cuboid { half: Vec3::ONE },
        Shape::Cone(Cone {
            bottom_radius: 1.0,
            height: 2.0,
            parts: Cone::SIDES | Cone::BOTTOM,
        }),
        Shape::Cylinder(Cylinder {
            radius: 1.0,
            height: 2.0,
            parts: Cylinder::SIDES | Cylinder::TOP | Cylinder::BOTTOM,
        }),
        Shape::Mesh(MeshId(0)),
    ];
    let shiny = Material {
        specular: Vec3::splat(0.5),
        reflective: Vec3::splat(0.5),
        ..Material::default()
    };
    for scale in [1e-4f32, 1.0, 1e4] {
        for shape in shapes {
            for skew in [false, true] {
                let centre = Vec3::new(300.0, -200.0, 100.0) * scale;
                let linear = if skew {
                    Affine3A::from_quat(Quat::from_euler(glam::EulerRot::XYZ, 0.4, 0.7, 0.2))
                        * Affine3A::from_scale(Vec3::new(1.0, 0.6, 1.7))
                } else {
                    Affine3A::IDENTITY
                };
                let m = Affine3A::from_translation(centre)
                    * Affine3A::from_scale(Vec3::splat(scale))
                    * linear;
                let desc = SceneDesc {
                    meshes: vec![box_mesh()],
                    materials: vec![shiny.clone()],
                    light_sets: vec![vec![point_light(centre + Vec3::new(3.0, 4.0, 5.0) * scale)]],
                    instances: vec![inst(shape, m, 0)],
                    headlight: Some(Light {
                        kind: LightKind::Directional {
                            direction: Vec3::new(0.2, -0.2, -0.9798),
                        },
                        color: Vec3::ONE,
                    }),
                    ..SceneDesc::default()
                };
                let scene = build(desc);
                let cam = Camera {
                    position: centre + Vec3::new(1.0, 2.0, 6.0) * scale,
                    orientation: Quat::from_rotation_arc(
                        Vec3::NEG_Z,
                        -Vec3::new(1.0, 2.0, 6.0).normalize(),
                    ),
                    ..Camera::inventor_default()
                };
                let s = RenderSettings {
                    spp: 4,
                    sampler: SamplerKind::Jittered,
                    ..settings(40, 40)
                };
                let traced = render(&scene, &cam, &s, &no_progress).unwrap();
                let phong = phong_frame(&scene, &cam, &s);
                let differ = differing(&traced, &phong);
                assert!(
                    differ.is_empty(),
                    "{shape:?} at scale {scale}, skew {skew}: {} pixels differ, e.g. {:?}",
                    differ.len(),
                    differ.first()
                );
                assert!(traced.stats.ray_counts.shadow > 0);
                assert!(traced.stats.ray_counts.reflected > 0);
            }
        }
    }
}

/// Pixels whose colours differ: (index, traced, phong).
fn differing(a: &Frame, b: &Frame) -> Vec<(usize, [f32; 3], [f32; 3])> {
    a.color
        .iter()
        .zip(&b.color)
        .enumerate()
        .filter(|(_, (p, q))| p != q)
        .map(|(i, (p, q))| (i, *p, *q))
        .collect()
}

#[test]
fn no_light_leaks_out_of_a_closed_mesh() {
    // A point light inside a closed box mesh that stands on the floor: every floor pixel
    // (found by the id AOV) keeps the ambient colour only, Ka·A = 0.2·0.2 = 0.04.
    for scale in [1e-4f32, 1.0, 1e4] {
        let mut desc = floor_scene(
            vec![inst(
                Shape::Mesh(MeshId(0)),
                Affine3A::from_translation(Vec3::new(0.0, 1.0, 0.0))
                    * Affine3A::from_rotation_y(0.3),
                1,
            )],
            vec![Material::default()],
        );
        desc.meshes = vec![box_mesh()];
        desc.light_sets = vec![vec![point_light(Vec3::new(0.1, 1.2, -0.1))]];
        for i in &mut desc.instances {
            i.world_from_object = Affine3A::from_scale(Vec3::splat(scale)) * i.world_from_object;
        }
        if let Some(Light {
            kind: LightKind::Point { position },
            ..
        }) = desc.light_sets[0].first_mut()
        {
            *position *= scale;
        }
        let cam = Camera {
            position: Vec3::new(0.0, 5.0, 7.0) * scale,
            orientation: Quat::from_rotation_x(-0.6),
            ..Camera::inventor_default()
        };
        let s = RenderSettings {
            aovs: Aovs {
                id: true,
                ..Aovs::default()
            },
            ..settings(48, 48)
        };
        let f = render(&build(desc), &cam, &s, &no_progress).unwrap();
        let ids = f.id.as_ref().unwrap();
        let floor: Vec<_> = (0..ids.len()).filter(|&i| ids[i] == 0).collect();
        assert!(floor.len() > 500, "the floor fills most of the view");
        for i in floor {
            close_v(Vec3::from(f.color[i]), Vec3::splat(0.04), 1e-6);
        }
    }
}

/// A small scene with everything: floor, mirror, glass ball, glass box, opaque cone, two
/// lights and the headlight.
fn mixed_scene() -> Scene {
    let mut desc = floor_scene(
        vec![
            inst(
                Shape::Cuboid {
                    half: Vec3::new(3.0, 2.0, 0.05),
                },
                Affine3A::from_translation(Vec3::new(0.0, 2.0, -3.0))
                    * Affine3A::from_rotation_y(0.3),
                1,
            ),
            inst(
                Shape::Sphere { radius: 0.8 },
                Affine3A::from_translation(Vec3::new(-1.0, 0.8, 0.0)),
                2,
            ),
            inst(
                Shape::Mesh(MeshId(0)),
                Affine3A::from_translation(Vec3::new(1.5, 0.7, 0.5))
                    * Affine3A::from_rotation_y(0.5)
                    * Affine3A::from_scale(Vec3::splat(0.7)),
                2,
            ),
            inst(
                Shape::Cone(Cone {
                    bottom_radius: 0.5,
                    height: 1.2,
                    parts: Cone::SIDES | Cone::BOTTOM,
                }),
                Affine3A::from_translation(Vec3::new(0.3, 0.6, -1.2)),
                3,
            ),
        ],
        vec![
            Material {
                diffuse: Vec3::splat(0.05),
                reflective: Vec3::splat(0.85),
                ..Material::default()
            },
            Material {
                specular: Vec3::splat(0.8),
                shininess: 0.9,
                transparency: 0.85,
                reflective: Vec3::splat(0.1),
                ior: 1.5,
                ..Material::default()
            },
            Material {
                diffuse: Vec3::new(0.8, 0.2, 0.1),
                ..Material::default()
            },
        ],
    );
    desc.meshes = vec![box_mesh()];
    desc.light_sets[0].push(Light {
        kind: LightKind::Directional {
            direction: Vec3::new(-0.3, -1.0, -0.2),
        },
        color: Vec3::splat(0.5),
    });
    desc.headlight = Some(Light {
        kind: LightKind::Directional {
            direction: Vec3::new(0.2, -0.2, -0.9798),
        },
        color: Vec3::ONE,
    });
    build(desc)
}

fn mixed_camera() -> Camera {
    Camera {
        position: Vec3::new(0.0, 3.0, 7.0),
        orientation: Quat::from_rotation_x(-0.35),
        ..Camera::inventor_default()
    }
}

#[test]
fn frames_do_not_depend_on_threads_and_bundles_answer_as_single_rays() {
    let scene = mixed_scene();
    let cam = mixed_camera();
    let frame = |threads, spp| {
        let s = RenderSettings {
            spp,
            sampler: SamplerKind::Jittered,
            seed: 5,
            threads: Some(threads),
            ..settings(37, 29)
        };
        (render(&scene, &cam, &s, &no_progress).unwrap(), s)
    };
    for spp in [1, 4, 16] {
        let (a, s) = frame(1, spp);
        let (b, _) = frame(3, spp);
        let bits = |f: &Frame| {
            f.color
                .iter()
                .flatten()
                .map(|c| c.to_bits())
                .collect::<Vec<_>>()
        };
        assert_eq!(bits(&a), bits(&b), "{spp} spp");
        assert_eq!(a.stats.ray_counts, b.stats.ray_counts);
        let c = a.stats.ray_counts;
        assert!(
            c.shadow > 0 && c.reflected > 0 && c.transmitted > 0,
            "{c:?}"
        );
        // The frame traces camera and shadow rays in bundles; the ray tree traces each ray
        // alone. Same colour, bit for bit, on every pixel of a few rows.
        for y in [3, 14, 22] {
            for x in 0..37 {
                let t = trace_pixel(&scene, &cam, &s, x, y).unwrap();
                assert_eq!(
                    a.pixel(x, y),
                    Some(t.color.to_array()),
                    "pixel {x},{y} at {spp} spp"
                );
            }
        }
    }
    assert!(trace_pixel(&scene, &cam, &settings(37, 29), 37, 0).is_err());
}

#[test]
fn raytrace_without_shadows_mirrors_or_glass_is_phong() {
    // Opaque, non-reflective surfaces that cannot shadow one another from these lights: the
    // recursive model is the viewer's model, bit for bit.
    let desc = SceneDesc {
        materials: vec![Material {
            specular: Vec3::ZERO,
            ..Material::default()
        }],
        light_sets: vec![vec![point_light(Vec3::new(0.0, 0.0, 10.0))]],
        instances: vec![
            inst(
                Shape::Sphere { radius: 1.0 },
                Affine3A::from_translation(Vec3::new(-1.2, 0.0, 0.0)),
                0,
            ),
            inst(
                Shape::Sphere { radius: 1.0 },
                Affine3A::from_translation(Vec3::new(1.2, 0.0, 0.0)),
                0,
            ),
        ],
        ..SceneDesc::default()
    };
    let scene = build(desc);
    let cam = Camera {
        position: Vec3::new(0.0, 0.0, 8.0),
        ..Camera::inventor_default()
    };
    let s = settings(32, 32);
    let a = render(&scene, &cam, &s, &no_progress).unwrap();
    let b = phong_frame(&scene, &cam, &s);
    assert_eq!(a.color, b.color);
    assert_eq!(a.stats.ray_counts.reflected, 0);
}

#[test]
fn a_large_floor_through_the_origin_does_not_shadow_itself() {
    // A quad mesh in y = 0: hit points have y exactly 0 and no rounding error across the
    // plane, but the watertight test's error in t grows with the triangle's size, so the
    // shadow rays must still start clear of it. Lit at a low angle by a directional light
    // and the headlight; nothing else in the scene: raytrace = Phong.
    for size in [1e-4f32, 1.0, 1e4] {
        let quad = Mesh {
            positions: vec![
                Vec3::new(-size, 0.0, -size),
                Vec3::new(-size, 0.0, size),
                Vec3::new(size, 0.0, size),
                Vec3::new(size, 0.0, -size),
            ],
            triangles: vec![[0, 1, 2], [0, 2, 3]],
            ..Mesh::default()
        };
        let desc = SceneDesc {
            meshes: vec![quad],
            materials: vec![Material::default()],
            light_sets: vec![vec![Light {
                kind: LightKind::Directional {
                    direction: Vec3::new(-1.0, -0.15, 0.4),
                },
                color: Vec3::ONE,
            }]],
            instances: vec![inst(Shape::Mesh(MeshId(0)), Affine3A::IDENTITY, 0)],
            headlight: Some(Light {
                kind: LightKind::Directional {
                    direction: Vec3::new(0.2, -0.2, -0.9798),
                },
                color: Vec3::ONE,
            }),
            ..SceneDesc::default()
        };
        let scene = build(desc);
        let cam = Camera {
            position: Vec3::new(0.1, 0.3, 0.9) * size,
            orientation: Quat::from_rotation_x(-0.5),
            ..Camera::inventor_default()
        };
        let s = settings(48, 48);
        let a = render(&scene, &cam, &s, &no_progress).unwrap();
        let b = phong_frame(&scene, &cam, &s);
        let differ = differing(&a, &b);
        assert!(
            differ.is_empty(),
            "size {size}: {} pixels differ, e.g. {:?}",
            differ.len(),
            differ.first()
        );
        assert!(a.stats.ray_counts.shadow > 1000);
    }
}

#[test]
fn a_light_behind_the_surface_does_not_light_the_side_seen() {
    // From inside a closed box mesh whose normals are used as given (unknown ordering), the
    // wall between the eye and a point light outside faces the light with its outward
    // normal, so the lighting equation alone lights it (as OpenGL did). Under raytrace the
    // wall itself stands between the light and the side seen: ambient only, 0.04, and no
    // shadow ray is traced for it. Under Phong the wall is lit.
    let desc = SceneDesc {
        meshes: vec![box_mesh()],
        materials: vec![Material::default()],
        light_sets: vec![vec![point_light(Vec3::new(0.0, 0.0, -5.0))]],
        instances: vec![inst(
            Shape::Mesh(MeshId(0)),
            Affine3A::from_scale(Vec3::splat(2.0)),
            0,
        )],
        ..SceneDesc::default()
    };
    let scene = build(desc);
    let cam = ortho(Vec3::ZERO, Vec3::NEG_Z, 0.5);
    let s = settings(4, 4);
    let f = render(&scene, &cam, &s, &no_progress).unwrap();
    for c in &f.color {
        close_v(Vec3::from(*c), Vec3::splat(0.04), 1e-6);
    }
    assert_eq!(f.stats.ray_counts.shadow, 0);
    let t = trace_pixel(&scene, &cam, &s, 1, 1).unwrap();
    let hit = t.samples[0][0].hit.clone().expect("the far wall");
    assert!(!hit.entering);
    assert_eq!(hit.shadows.len(), 1);
    assert_eq!(hit.shadows[0].transmittance, 0.0);
    assert!(hit.shadows[0].behind && hit.shadows[0].blocker.is_none());
    let phong = phong_frame(&scene, &cam, &s);
    assert!(phong.color[5][0] > 0.5, "{:?}", phong.color[5]);
}

#[test]
fn fog_applies_to_every_segment() {
    // HAZE with visibility 20: f(z) = (20 − z)/20, C = f·C + (1 − f)·fog. A mirror (k_r 1,
    // black, no ambient) at eye depth 5, tilted 45°, sends the camera ray 4 units sideways
    // onto an emissive red sheet. Camera rays are fogged by eye depth, the others by length:
    //   reflected segment: f(4) = 0.8 → C_r = 0.8·red + 0.2·fog
    //   camera segment:    f(5) = 0.75 → C = 0.75·(1·C_r) + 0.25·fog
    let fog = Vec3::new(0.0, 0.0, 1.0);
    let red = Material {
        ambient: Vec3::ZERO,
        diffuse: Vec3::ZERO,
        emissive: Vec3::X,
        ..Material::default()
    };
    let mirror = Affine3A::from_translation(Vec3::new(0.0, 0.0, -5.0))
        * Affine3A::from_rotation_y(std::f32::consts::FRAC_PI_4);
    let desc = SceneDesc {
        materials: vec![clear(0.0, 1.0, 1.0), red],
        light_sets: vec![vec![]],
        instances: vec![
            inst(
                Shape::Cuboid {
                    half: Vec3::new(1.0, 1.0, 0.001),
                },
                mirror,
                0,
            ),
            // The ray leaves the mirror along +x or −x; a sheet on each side, 4 away.
            inst(
                Shape::Cuboid {
                    half: Vec3::new(0.001, 3.0, 3.0),
                },
                Affine3A::from_translation(Vec3::new(4.001, 0.0, -5.0)),
                1,
            ),
            inst(
                Shape::Cuboid {
                    half: Vec3::new(0.001, 3.0, 3.0),
                },
                Affine3A::from_translation(Vec3::new(-4.001, 0.0, -5.0)),
                1,
            ),
        ],
        environment: render::Environment {
            fog: render::FogKind::Haze,
            fog_color: fog,
            fog_visibility: 20.0,
            ..render::Environment::default()
        },
        ..SceneDesc::default()
    };
    let cam = ortho(Vec3::ZERO, Vec3::NEG_Z, 1e-3);
    let t = trace_pixel(&build(desc), &cam, &settings(1, 1), 0, 0).unwrap();
    let tree = &t.samples[0];
    assert_eq!(tree.len(), 2, "{tree:#?}");
    let hit_t = tree[1].hit.as_ref().expect("a red sheet").t;
    assert!((hit_t - 4.0).abs() < 1e-2, "{hit_t}");
    let fr = (20.0 - hit_t) / 20.0;
    let c_r = fr * Vec3::X + (1.0 - fr) * fog;
    close_v(tree[1].color, c_r, 1e-5);
    let f0 = (20.0 - tree[0].hit.as_ref().unwrap().t) / 20.0;
    close_v(t.color, f0 * c_r + (1.0 - f0) * fog, 1e-5);
    assert!((f0 - 0.75).abs() < 1e-3 && (fr - 0.8).abs() < 1e-3);
}

#[test]
fn outside_a_cropped_viewport_the_tree_is_empty_and_the_colour_the_frames() {
    // A 2:1 camera cropped into an 8×8 image (CROP_VIEWPORT_FILL_FRAME): rows 0–1 and 6–7
    // are SGI's frame grey and trace nothing; the tree says the same.
    let cam = Camera {
        mapping: render::ViewportMapping::Crop(render::CropFrame::Fill),
        aspect_ratio: 2.0,
        ..mixed_camera()
    };
    let scene = mixed_scene();
    let s = settings(8, 8);
    let f = render(&scene, &cam, &s, &no_progress).unwrap();
    for (x, y) in [(0, 0), (5, 7), (3, 4)] {
        let t = trace_pixel(&scene, &cam, &s, x, y).unwrap();
        assert_eq!(f.pixel(x, y), Some(t.color.to_array()), "pixel {x},{y}");
        assert_eq!(t.samples.is_empty(), y != 4, "pixel {x},{y}");
    }
    assert_eq!(f.pixel(0, 0), Some([render::CropFrame::GREY; 3]));
}
