//! Geometric core: analytic shapes against hand-derived values, surface invariants, BVH =
//! brute force, watertightness, culling, ties and scene building.

use glam::{Affine3A, Mat3, Vec3};
use proptest::prelude::*;
use render::fixtures::SplitMix64;
use render::{
    Cone, Cylinder, Hit, Instance, LightSetId, Material, MaterialId, Mesh, MeshId, Ray, Scene,
    SceneDesc, SceneError, Shape, Sidedness, SkipReason,
};

const INF: f32 = f32::INFINITY;

fn inst(shape: Shape, world_from_object: Affine3A) -> Instance {
    Instance {
        shape,
        world_from_object,
        material: MaterialId(0),
        lights: LightSetId(0),
        sidedness: Sidedness::AsIs,
    }
}

fn desc(meshes: Vec<Mesh>, instances: Vec<Instance>) -> SceneDesc {
    SceneDesc {
        meshes,
        materials: vec![Material::default()],
        instances,
        ..SceneDesc::default()
    }
}

fn scene(instances: Vec<Instance>) -> Scene {
    Scene::build(desc(vec![], instances)).expect("scene builds")
}

fn one(shape: Shape, m: Affine3A) -> Scene {
    scene(vec![inst(shape, m)])
}

fn ray(o: [f32; 3], d: [f32; 3]) -> Ray {
    Ray::new(Vec3::from(o), Vec3::from(d))
}

#[track_caller]
fn close(a: f32, b: f32, tol: f32) {
    assert!((a - b).abs() <= tol * b.abs().max(1.0), "{a} vs {b}");
}

#[track_caller]
fn close_v(a: Vec3, b: Vec3, tol: f32) {
    assert!(
        (a - b).abs().max_element() <= tol * b.abs().max_element().max(1.0),
        "{a} vs {b}"
    );
}

/// Intersects and builds the interaction; panics on a miss.
#[track_caller]
fn shoot(s: &Scene, r: Ray) -> (Hit, render::Interaction) {
    let h = s.intersect(&r, 0.0, INF).expect("hit");
    (h, s.interaction(&r, &h))
}

const SPHERE1: Shape = Shape::Sphere { radius: 1.0 };

// ---------------------------------------------------------------- analytic, hand-derived

#[test]
fn sphere_translated() {
    // Radius 2 centred at (0,0,−5); from the origin along −z the ray enters at z = −3: t = 3,
    // outward normal +z.
    let s = one(
        Shape::Sphere { radius: 2.0 },
        Affine3A::from_translation(Vec3::new(0.0, 0.0, -5.0)),
    );
    let (h, i) = shoot(&s, ray([0.0; 3], [0.0, 0.0, -1.0]));
    assert_eq!((h.t, h.instance, h.prim), (3.0, 0, 0));
    close_v(i.p, Vec3::new(0.0, 0.0, -3.0), 1e-6);
    close_v(i.n_geom, Vec3::Z, 1e-6);
    close_v(i.n_shading, Vec3::Z, 1e-6);
    // A direction of length 2 halves t.
    let (h, _) = shoot(&s, ray([0.0; 3], [0.0, 0.0, -2.0]));
    assert_eq!(h.t, 1.5);
}

#[test]
fn sphere_anisotropic_scale() {
    // Unit sphere scaled (2,1,1): the ellipsoid x²/4 + y² + z² = 1. From (−5, 0.5, 0) along
    // +x: x²/4 = 1 − 0.25, x = −√3, t = 5 − √3. Normal ∝ gradient (x/2, 2y, 2z) =
    // (−√3/2, 1, 0), which is what the inverse transpose gives: S⁻¹·(p/|p|) with p_obj =
    // (−√3/2, 0.5, 0) → (−√3/4, 0.5, 0).
    let s = one(SPHERE1, Affine3A::from_scale(Vec3::new(2.0, 1.0, 1.0)));
    let (h, i) = shoot(&s, ray([-5.0, 0.5, 0.0], [1.0, 0.0, 0.0]));
    let r3 = 3f32.sqrt();
    close(h.t, 5.0 - r3, 1e-6);
    close_v(i.p, Vec3::new(-r3, 0.5, 0.0), 1e-6);
    close_v(i.n_geom, Vec3::new(-r3 / 2.0, 1.0, 0.0).normalize(), 1e-6);
    // Unnormalised direction (2,0,0): t halves, the point does not move.
    let (h2, i2) = shoot(&s, ray([-5.0, 0.5, 0.0], [2.0, 0.0, 0.0]));
    close(h2.t, (5.0 - r3) / 2.0, 1e-6);
    close_v(i2.p, i.p, 1e-6);
}

#[test]
fn sphere_shear() {
    // world = (x + k·y, y, z), k = 1: columns (1,0,0), (1,1,0), (0,0,1). From (−5, 0.5, 0)
    // along +x the object-space origin is (−5.5, 0.5, 0); the hit is at x_obj = −√3/2, so
    // x_world = −√3/2 + 0.5 and t = 5.5 − √3/2. Implicit (x − ky)² + y² + z² = 1 has gradient
    // (2(x−ky), −2k(x−ky) + 2y, 2z) = (−√3, √3 + 1, 0).
    let m = Affine3A::from_mat3(Mat3::from_cols(Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Z));
    let s = one(SPHERE1, m);
    let (h, i) = shoot(&s, ray([-5.0, 0.5, 0.0], [1.0, 0.0, 0.0]));
    let r3 = 3f32.sqrt();
    close(h.t, 5.5 - r3 / 2.0, 1e-6);
    close_v(i.p, Vec3::new(0.5 - r3 / 2.0, 0.5, 0.0), 1e-6);
    close_v(i.n_geom, Vec3::new(-r3, r3 + 1.0, 0.0).normalize(), 1e-6);
}

#[test]
fn sphere_from_inside_and_grazing() {
    let s = one(Shape::Sphere { radius: 2.0 }, Affine3A::IDENTITY);
    // From the centre the ray meets the far (only) side at t = r = 2; the normal stays
    // outward (+x) although the ray sees the inside.
    let (h, i) = shoot(&s, ray([0.0; 3], [1.0, 0.0, 0.0]));
    assert_eq!(h.t, 2.0);
    close_v(i.n_geom, Vec3::X, 1e-6);
    // From (1,0,0), inside, along −x: far side at x = −2, t = 3.
    assert_eq!(
        s.intersect(&ray([1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]), 0.0, INF)
            .unwrap()
            .t,
        3.0
    );
    // Tangent ray y = 2 from x = −5: Δ = 0, the double root t = 5 touches (0, 2, 0).
    let h = s
        .intersect(&ray([-5.0, 2.0, 0.0], [1.0, 0.0, 0.0]), 0.0, INF)
        .expect("grazing hit");
    assert_eq!(h.t, 5.0);
    // Just above: miss.
    assert!(s
        .intersect(&ray([-5.0, 2.0001, 0.0], [1.0, 0.0, 0.0]), 0.0, INF)
        .is_none());
}

#[test]
fn cuboid_faces_scale_and_inside() {
    // Half extents (1,1,1) scaled (1,2,3): the box [−1,1]×[−2,2]×[−3,3].
    let s = one(
        Shape::Cuboid { half: Vec3::ONE },
        Affine3A::from_scale(Vec3::new(1.0, 2.0, 3.0)),
    );
    // From z = 10 along −z: +z face (0) at z = 3, t = 7.
    // (t carries the rounding of 1/3 in object_from_world: compare with a tolerance.)
    let (h, i) = shoot(&s, ray([0.2, 0.3, 10.0], [0.0, 0.0, -1.0]));
    assert_eq!(h.prim, 0);
    close(h.t, 7.0, 1e-6);
    close_v(i.n_geom, Vec3::Z, 1e-6);
    close_v(i.p, Vec3::new(0.2, 0.3, 3.0), 1e-6);
    // From inside along +y: leaves through +y (4) at y = 2.
    let (h, i) = shoot(&s, ray([0.0; 3], [0.0, 1.0, 0.0]));
    assert_eq!((h.t, h.prim), (2.0, 4));
    close_v(i.n_geom, Vec3::Y, 1e-6);
    // Every face from outside: +z 0, −z 1, −x 2, +x 3, +y 4, −y 5.
    let cases = [
        ([0.0, 0.0, 9.0], [0.0, 0.0, -1.0], 0, 6.0),
        ([0.0, 0.0, -9.0], [0.0, 0.0, 1.0], 1, 6.0),
        ([-9.0, 0.0, 0.0], [1.0, 0.0, 0.0], 2, 8.0),
        ([9.0, 0.0, 0.0], [-1.0, 0.0, 0.0], 3, 8.0),
        ([0.0, 9.0, 0.0], [0.0, -1.0, 0.0], 4, 7.0),
        ([0.0, -9.0, 0.0], [0.0, 1.0, 0.0], 5, 7.0),
    ];
    for (o, d, face, t) in cases {
        let h = s.intersect(&ray(o, d), 0.0, INF).unwrap();
        assert_eq!(h.prim, face, "{o:?}");
        close(h.t, t, 1e-6);
    }
}

#[test]
fn cuboid_shear() {
    // world = (x, y, z + k·x), k = 0.5. The object +z face z = 1 becomes the plane
    // z = 1 + 0.5·x. From (0.5, 0, 10) along −z: hits z = 1.25, t = 8.75. Its normal is
    // (−k, 0, 1) normalised (inverse transpose of the shear applied to +z).
    let m = Affine3A::from_mat3(Mat3::from_cols(Vec3::new(1.0, 0.0, 0.5), Vec3::Y, Vec3::Z));
    let s = one(Shape::Cuboid { half: Vec3::ONE }, m);
    let (h, i) = shoot(&s, ray([0.5, 0.0, 10.0], [0.0, 0.0, -1.0]));
    assert_eq!(h.prim, 0);
    close(h.t, 8.75, 1e-6);
    close_v(i.p, Vec3::new(0.5, 0.0, 1.25), 1e-6);
    close_v(i.n_geom, Vec3::new(-0.5, 0.0, 1.0).normalize(), 1e-6);
}

#[test]
fn cuboid_grazing_face_plane_counts_as_hit() {
    // A ray in the plane y = 1 of the unit cube's top face (parallel to it): the slab test is
    // inclusive, so it enters the −x face at t = 4.
    let s = one(Shape::Cuboid { half: Vec3::ONE }, Affine3A::IDENTITY);
    let h = s
        .intersect(&ray([-5.0, 1.0, 0.0], [1.0, 0.0, 0.0]), 0.0, INF)
        .unwrap();
    assert_eq!((h.t, h.prim), (4.0, 2));
}

const CONE: Cone = Cone {
    bottom_radius: 1.0,
    height: 2.0,
    parts: Cone::SIDES | Cone::BOTTOM,
};

#[test]
fn cone_side_apex_and_bottom() {
    let s = one(Shape::Cone(CONE), Affine3A::IDENTITY);
    // Radius at height y is R·(h/2 − y)/h = (1 − y)/2: 0.5 at y = 0. From (0,0,5) along −z:
    // hit z = 0.5, t = 4.5, normal normalize(x/ρ, R/h, z/ρ) = normalize(0, 0.5, 1).
    let (h, i) = shoot(&s, ray([0.0, 0.0, 5.0], [0.0, 0.0, -1.0]));
    assert_eq!((h.t, h.prim), (4.5, 0));
    close_v(i.p, Vec3::new(0.0, 0.0, 0.5), 1e-6);
    close_v(i.n_geom, Vec3::new(0.0, 0.5, 1.0).normalize(), 1e-6);
    // From below along +y: the base disk (part 1) at y = −1, t = 4, normal −y.
    let (h, i) = shoot(&s, ray([0.25, -5.0, 0.0], [0.0, 1.0, 0.0]));
    assert_eq!((h.t, h.prim), (4.0, 1));
    close_v(i.n_geom, Vec3::NEG_Y, 1e-6);
    // From above down the axis: the apex (0,1,0) at t = 4, normal (0,1,0).
    let (h, i) = shoot(&s, ray([0.0, 5.0, 0.0], [0.0, -1.0, 0.0]));
    assert_eq!((h.t, h.prim), (4.0, 0));
    close_v(i.n_geom, Vec3::Y, 1e-6);
}

#[test]
fn cone_without_bottom_shows_its_inside() {
    // parts = SIDES: from below at x = 0.25 the ray enters the open base and meets the
    // inside of the side where (1 − y)/2 = 0.25, y = 0.5: t = 5.5. The normal is the outward
    // one, normalize(1, 0.5, 0), pointing away from the viewer.
    let c = Cone {
        parts: Cone::SIDES,
        ..CONE
    };
    let s = one(Shape::Cone(c), Affine3A::IDENTITY);
    let (h, i) = shoot(&s, ray([0.25, -5.0, 0.0], [0.0, 1.0, 0.0]));
    assert_eq!(h.prim, 0);
    close(h.t, 5.5, 1e-6);
    close_v(i.n_geom, Vec3::new(1.0, 0.5, 0.0).normalize(), 1e-6);
    // CullBack hides that inside surface.
    let mut i0 = inst(Shape::Cone(c), Affine3A::IDENTITY);
    i0.sidedness = Sidedness::CullBack;
    assert!(scene(vec![i0])
        .intersect(&ray([0.25, -5.0, 0.0], [0.0, 1.0, 0.0]), 0.0, INF)
        .is_none());
}

const CYL: Cylinder = Cylinder {
    radius: 1.0,
    height: 2.0,
    parts: Cylinder::SIDES | Cylinder::TOP | Cylinder::BOTTOM,
};

#[test]
fn cylinder_parts() {
    let s = one(Shape::Cylinder(CYL), Affine3A::IDENTITY);
    // From (0, 5, 0) along (0.2, −1, 0): the top (part 1) at y = 1, t = 4, x = 0.8.
    let (h, i) = shoot(&s, ray([0.0, 5.0, 0.0], [0.2, -1.0, 0.0]));
    assert_eq!((h.t, h.prim), (4.0, 1));
    close_v(i.p, Vec3::new(0.8, 1.0, 0.0), 1e-6);
    close_v(i.n_geom, Vec3::Y, 1e-6);
    // From below: the bottom (part 2), t = 4, normal −y.
    let (h, i) = shoot(&s, ray([0.5, -5.0, 0.0], [0.0, 1.0, 0.0]));
    assert_eq!((h.t, h.prim), (4.0, 2));
    close_v(i.n_geom, Vec3::NEG_Y, 1e-6);
    // From the side: x = 1 at t = 4, part 0, normal +x.
    let (h, i) = shoot(&s, ray([5.0, 0.3, 0.0], [-1.0, 0.0, 0.0]));
    assert_eq!((h.t, h.prim), (4.0, 0));
    close_v(i.n_geom, Vec3::X, 1e-6);
    // From inside along +x: the far wall at t = 1.
    assert_eq!(
        s.intersect(&ray([0.0; 3], [1.0, 0.0, 0.0]), 0.0, INF)
            .unwrap()
            .t,
        1.0
    );
}

#[test]
fn cylinder_sides_only_seen_from_inside() {
    // parts = SIDES: the same ray as above passes the open top and meets the inside of the
    // wall at x = 0.2·t = 1, t = 5, y = 0.
    let c = Cylinder {
        parts: Cylinder::SIDES,
        ..CYL
    };
    let s = one(Shape::Cylinder(c), Affine3A::IDENTITY);
    let (h, i) = shoot(&s, ray([0.0, 5.0, 0.0], [0.2, -1.0, 0.0]));
    assert_eq!(h.prim, 0);
    close(h.t, 5.0, 1e-6);
    close_v(i.p, Vec3::new(1.0, 0.0, 0.0), 1e-6);
    close_v(i.n_geom, Vec3::X, 1e-6);
    // Straight down the axis nothing is hit.
    assert!(s
        .intersect(&ray([0.0, 5.0, 0.0], [0.0, -1.0, 0.0]), 0.0, INF)
        .is_none());
    // CullBack hides the inside of the wall.
    let mut i0 = inst(Shape::Cylinder(c), Affine3A::IDENTITY);
    i0.sidedness = Sidedness::CullBack;
    assert!(scene(vec![i0])
        .intersect(&ray([0.0, 5.0, 0.0], [0.2, -1.0, 0.0]), 0.0, INF)
        .is_none());
}

#[test]
fn t_range_is_open() {
    let s = one(
        Shape::Sphere { radius: 2.0 },
        Affine3A::from_translation(Vec3::new(0.0, 0.0, -5.0)),
    );
    let r = ray([0.0; 3], [0.0, 0.0, -1.0]);
    // Hits at t = 3 and t = 7.
    assert!(s.intersect(&r, 0.0, 3.0).is_none());
    assert_eq!(s.intersect(&r, 3.0, INF).unwrap().t, 7.0);
    assert!(s.intersect(&r, 7.0, INF).is_none());
    assert!(!s.occluded(&r, 0.0, 3.0));
    assert!(s.occluded(&r, 0.0, 3.001));
}

// ---------------------------------------------------------------- surfaces (proptest)

fn affine() -> impl Strategy<Value = Affine3A> {
    (
        prop::array::uniform9(-2.0f32..2.0),
        prop::array::uniform3(-3.0f32..3.0),
    )
        .prop_filter("well conditioned", |(m, _)| {
            Mat3::from_cols_array(m).determinant().abs() > 0.2
        })
        .prop_map(|(m, t)| {
            Affine3A::from_mat3_translation(Mat3::from_cols_array(&m), Vec3::from(t))
        })
}

fn analytic_shape() -> impl Strategy<Value = Shape> {
    let size = 0.2f32..2.0;
    prop_oneof![
        size.clone().prop_map(|radius| Shape::Sphere { radius }),
        prop::array::uniform3(size.clone()).prop_map(|h| Shape::Cuboid {
            half: Vec3::from(h)
        }),
        (size.clone(), size.clone(), 1u8..4).prop_map(|(r, h, parts)| Shape::Cone(Cone {
            bottom_radius: r,
            height: h,
            parts
        })),
        (size.clone(), size, 1u8..8).prop_map(|(r, h, parts)| Shape::Cylinder(Cylinder {
            radius: r,
            height: h,
            parts
        })),
    ]
}

/// Distance-like residual of an object-space point from the surface of part `prim`.
fn residual(shape: &Shape, prim: u32, p: Vec3) -> f32 {
    match *shape {
        Shape::Sphere { radius } => p.length() - radius,
        Shape::Cuboid { half } => {
            // On the surface: inside every slab, and on the face's plane.
            let axis = [2, 2, 0, 0, 1, 1][prim as usize];
            let outside = (p.abs() - half).max_element().max(0.0);
            outside + (p[axis].abs() - half[axis]).abs()
        }
        Shape::Cylinder(c) => {
            let rho = (p.x * p.x + p.z * p.z).sqrt();
            let hh = c.height / 2.0;
            match prim {
                0 => (rho - c.radius).abs() + (p.y.abs() - hh).max(0.0),
                1 => (p.y - hh).abs() + (rho - c.radius).max(0.0),
                _ => (p.y + hh).abs() + (rho - c.radius).max(0.0),
            }
        }
        Shape::Cone(c) => {
            let rho = (p.x * p.x + p.z * p.z).sqrt();
            let hh = c.height / 2.0;
            match prim {
                0 => {
                    (rho - c.bottom_radius * (hh - p.y) / c.height).abs()
                        + (p.y.abs() - hh).max(0.0)
                }
                _ => (p.y + hh).abs() + (rho - c.bottom_radius).max(0.0),
            }
        }
        Shape::Mesh(_) => unreachable!(),
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    /// For random rays aimed near random transformed shapes, every hit point maps back onto
    /// the part it reports (residual of the implicit equation ≈ 0 in object space). About
    /// half of the generated rays hit (measured: 931 of 2000).
    #[test]
    fn hit_points_lie_on_their_surface(
        shape in analytic_shape(),
        m in affine(),
        o in prop::array::uniform3(-8.0f32..8.0),
        aim in prop::array::uniform3(-1.5f32..1.5),
        t_scale in 0.3f32..3.0,
    ) {
        let s = one(shape, m);
        let target = m.transform_point3(Vec3::from(aim));
        let r = Ray::new(Vec3::from(o), (target - Vec3::from(o)) * t_scale);
        if let Some(h) = s.intersect(&r, 0.0, INF) {
            let p_obj = m.inverse().transform_point3(r.at(h.t));
            let res = residual(&shape, h.prim, p_obj);
            // f32 rounding of t, of the ray point and of the inverse, amplified by the
            // transform's condition number (determinant ≥ 0.2, entries ≤ 2).
            prop_assert!(res.abs() < 2e-3, "residual {} prim {} p_obj {:?}", res, h.prim, p_obj);
            let i = s.interaction(&r, &h);
            prop_assert!((i.n_geom.length() - 1.0).abs() < 1e-5);
            prop_assert!((m.inverse().transform_point3(i.p) - p_obj).length() < 2e-3);
        }
    }
}

// ---------------------------------------------------------------- BVH = brute force

/// A random invertible affine map (|det| > 0.1 of its linear part).
fn random_affine(rng: &mut SplitMix64) -> Affine3A {
    loop {
        let m = Mat3::from_cols(
            rng.vec3(-1.5, 1.5),
            rng.vec3(-1.5, 1.5),
            rng.vec3(-1.5, 1.5),
        );
        if m.determinant().abs() > 0.1 {
            return Affine3A::from_mat3_translation(m, rng.vec3(-10.0, 10.0));
        }
    }
}

fn random_mesh(rng: &mut SplitMix64, tris: usize) -> Mesh {
    let mut m = Mesh::default();
    for i in 0..tris {
        let c = rng.vec3(-3.0, 3.0);
        for _ in 0..3 {
            m.positions.push(c + rng.vec3(-0.7, 0.7));
        }
        let k = 3 * i as u32;
        m.triangles.push([k, k + 1, k + 2]);
    }
    m
}

fn random_scene(seed: u64) -> Scene {
    let mut rng = SplitMix64(seed);
    let meshes: Vec<Mesh> = (0..3).map(|_| random_mesh(&mut rng, 300)).collect();
    let mut instances = Vec::new();
    let sides = [Sidedness::AsIs, Sidedness::TwoSided, Sidedness::CullBack];
    for i in 0..40 {
        let shape = match rng.next_u64() % 8 {
            0 => Shape::Sphere {
                radius: rng.range(0.2, 2.0),
            },
            1 => Shape::Cuboid {
                half: rng.vec3(0.1, 1.5),
            },
            2 => Shape::Cone(Cone {
                bottom_radius: rng.range(0.2, 2.0),
                height: rng.range(0.2, 2.0),
                parts: 1 + (rng.next_u64() % 3) as u8,
            }),
            3 => Shape::Cylinder(Cylinder {
                radius: rng.range(0.2, 2.0),
                height: rng.range(0.2, 2.0),
                parts: 1 + (rng.next_u64() % 7) as u8,
            }),
            _ => Shape::Mesh(MeshId((rng.next_u64() % 3) as u32)),
        };
        let mut x = inst(shape, random_affine(&mut rng));
        x.sidedness = sides[i % 3];
        instances.push(x);
    }
    // Two exact duplicates to exercise the tie rule: same shape, same transform.
    instances.push(instances[5]);
    instances.push(instances[6]);
    Scene::build(desc(meshes, instances)).expect("random scene builds")
}

#[test]
fn bvh_equals_brute_force_on_random_scenes() {
    // Seeds 0..3 with the default node test (AVX where the CPU has it), 3..6 without.
    for seed in 0..6u64 {
        let mut s = random_scene(seed);
        s.set_wide_simd(seed < 3);
        let mut rng = SplitMix64(1000 + seed);
        let b = s.bounds();
        let mut hits = 0;
        for _ in 0..3000 {
            let o = rng.vec3(-20.0, 20.0);
            let target = b.min + (b.max - b.min) * rng.vec3(0.0, 1.0);
            let r = Ray::new(o, (target - o) * rng.range(0.1, 2.0));
            let t_min = if rng.next_u64() & 3 == 0 {
                rng.range(0.0, 0.5)
            } else {
                0.0
            };
            let fast = s.intersect(&r, t_min, INF);
            let slow = s.intersect_brute_force(&r, t_min, INF);
            assert_eq!(fast, slow, "seed {seed} ray {r:?}");
            assert_eq!(
                s.occluded(&r, t_min, INF),
                slow.is_some(),
                "seed {seed} ray {r:?}"
            );
            if let Some(h) = slow {
                hits += 1;
                // A shorter segment that ends at the hit sees nothing closer.
                assert!(!s.occluded(&r, t_min, h.t), "seed {seed} ray {r:?}");
                assert_eq!(s.intersect(&r, t_min, h.t), None);
            }
        }
        assert!(
            hits > 500,
            "seed {seed}: only {hits} hits, the test is too weak"
        );
    }
}

#[test]
fn rays_grazing_the_scene_box_are_answered_as_without_it() {
    // The scene-box test before the walk must never reject a ray the walk would hit. One
    // mesh under anisotropic scale and a far translation (no rotation: its extreme vertices
    // then lie on the faces of the instance's world box); for the vertex with the
    // smallest and the largest coordinate on each axis (on a face of the scene box), rays
    // that skim that face almost parallel to it and cross a point of the vertex's triangle
    // within 1e-4 of an edge of the vertex: they stay that shallow inside the box.
    for seed in 0..4u64 {
        let mut rng = SplitMix64(77 + seed);
        let mesh = random_mesh(&mut rng, 200);
        let m = Affine3A::from_translation(rng.vec3(-1.0e3, 1.0e3))
            * Affine3A::from_scale(rng.vec3(0.3, 3.0));
        let world: Vec<Vec3> = mesh
            .positions
            .iter()
            .map(|&p| m.transform_point3(p))
            .collect();
        let s = Scene::build(desc(vec![mesh], vec![inst(Shape::Mesh(MeshId(0)), m)]))
            .expect("one mesh builds");
        let size = (s.bounds().max - s.bounds().min).length();
        let (mut hits, mut rays) = (0, 0);
        for a in 0..3 {
            let by = |i: &usize, j: &usize| world[*i][a].total_cmp(&world[*j][a]);
            let ids = 0..world.len();
            for k in [ids.clone().min_by(by), ids.max_by(by)]
                .into_iter()
                .flatten()
            {
                let tri = 3 * (k / 3);
                let others: Vec<Vec3> = (tri..tri + 3)
                    .filter(|&j| j != k)
                    .map(|j| world[j])
                    .collect();
                for _ in 0..300 {
                    let (u, v) = (rng.range(0.0, 1e-4), rng.range(0.0, 1e-4));
                    let p = world[k] + (others[0] - world[k]) * u + (others[1] - world[k]) * v;
                    // A direction in the face's plane, tilted off it by about 1e-7.
                    let mut w = rng.vec3(-1.0, 1.0);
                    w[a] = 0.0;
                    let mut w = w.normalize_or(Vec3::ONE.with_x(0.0)) * size * 3.0;
                    w[a] = size * rng.range(-3e-7, 3e-7);
                    let r = Ray::new(p - w, w);
                    let fast = s.intersect(&r, 0.0, INF);
                    assert_eq!(
                        fast,
                        s.intersect_brute_force(&r, 0.0, INF),
                        "seed {seed} {r:?}"
                    );
                    hits += fast.is_some() as u32;
                    rays += 1;
                }
            }
        }
        // Not vacuous: most of these rays hit the triangle they were aimed at.
        assert!(hits * 2 > rays, "seed {seed}: {hits} hits of {rays}");
    }
}

/// A point on the surface of an analytic shape (object space), from three uniforms.
fn surface_point(shape: &Shape, a: f32, b: f32, c: f32) -> Vec3 {
    let phi = std::f32::consts::TAU * a;
    let ring = Vec3::new(phi.cos(), 0.0, phi.sin());
    match *shape {
        Shape::Sphere { radius } => {
            let y = 2.0 * b - 1.0;
            (ring * (1.0 - y * y).sqrt() + Vec3::Y * y) * radius
        }
        Shape::Cuboid { half } => {
            let axis = (c * 6.0) as usize % 3;
            let mut p = Vec3::new(2.0 * a - 1.0, 2.0 * b - 1.0, 2.0 * c - 1.0) * half;
            p[axis] = if c < 0.5 { half[axis] } else { -half[axis] };
            p
        }
        Shape::Cylinder(cy) => {
            let y = (b - 0.5) * cy.height;
            if c < 0.5 {
                ring * cy.radius + Vec3::Y * y
            } else {
                ring * cy.radius * b + Vec3::Y * (cy.height / 2.0).copysign(c - 0.75)
            }
        }
        Shape::Cone(co) => {
            if c < 0.5 {
                let y = (b - 0.5) * co.height;
                ring * (co.bottom_radius * (co.height / 2.0 - y) / co.height) + Vec3::Y * y
            } else {
                ring * co.bottom_radius * b - Vec3::Y * (co.height / 2.0)
            }
        }
        Shape::Mesh(_) => unreachable!(),
    }
}

#[test]
fn instance_boxes_contain_the_surface() {
    // Rays from far outside aimed at points just inside the surface of randomly transformed
    // shapes (all parts enabled) must hit before reaching the point: if a world box used by
    // the BVH were too tight, the ray would miss. Extreme points (the ones a wrong box formula cuts
    // off) are sampled as densely as any other.
    let mut rng = SplitMix64(4242);
    let shapes = [
        Shape::Sphere { radius: 1.3 },
        Shape::Cuboid {
            half: Vec3::new(0.5, 1.0, 2.0),
        },
        Shape::Cone(Cone {
            bottom_radius: 1.0,
            height: 2.5,
            parts: 3,
        }),
        Shape::Cylinder(Cylinder {
            radius: 0.7,
            height: 1.5,
            parts: 7,
        }),
    ];
    for shape in shapes {
        for _ in 0..20 {
            let m = random_affine(&mut rng);
            let s = one(shape, m);
            for _ in 0..200 {
                let p_obj = surface_point(
                    &shape,
                    rng.range(0.0, 1.0),
                    rng.range(0.0, 1.0),
                    rng.range(0.0, 1.0),
                );
                // Just inside (the shapes are star-shaped around the origin), so that no ray
                // is tangent: a tangent ray may miss by rounding, box or no box.
                let p = m.transform_point3(p_obj * 0.999);
                let dir = rng.vec3(-1.0, 1.0).normalize_or(Vec3::X);
                let o = p - dir * 50.0;
                let h = s.intersect(&Ray::new(o, dir), 0.0, INF);
                let t = h.map_or(INF, |h| h.t);
                assert!(t <= 50.0, "{shape:?} {m:?} point {p} from {o}: t {t}");
            }
        }
    }
}

// ---------------------------------------------------------------- watertightness

/// Icosphere: the icosahedron subdivided `levels` times, vertices on the unit sphere, CCW
/// outward. Edge midpoints are shared through a map so the mesh is closed.
fn icosphere(levels: u32) -> Mesh {
    let t = (1.0 + 5f32.sqrt()) / 2.0;
    let mut pos: Vec<Vec3> = [
        (-1.0, t, 0.0),
        (1.0, t, 0.0),
        (-1.0, -t, 0.0),
        (1.0, -t, 0.0),
        (0.0, -1.0, t),
        (0.0, 1.0, t),
        (0.0, -1.0, -t),
        (0.0, 1.0, -t),
        (t, 0.0, -1.0),
        (t, 0.0, 1.0),
        (-t, 0.0, -1.0),
        (-t, 0.0, 1.0),
    ]
    .iter()
    .map(|&(x, y, z)| Vec3::new(x, y, z).normalize())
    .collect();
    let mut tris: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..levels {
        let mut mid = std::collections::HashMap::new();
        let mut next = Vec::with_capacity(tris.len() * 4);
        for [a, b, c] in tris {
            let mut m = |i: u32, j: u32| {
                *mid.entry((i.min(j), i.max(j))).or_insert_with(|| {
                    pos.push((0.5 * (pos[i as usize] + pos[j as usize])).normalize());
                    pos.len() as u32 - 1
                })
            };
            let (ab, bc, ca) = (m(a, b), m(b, c), m(c, a));
            next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        tris = next;
    }
    Mesh {
        positions: pos,
        triangles: tris,
        ..Mesh::default()
    }
}

/// A cube [−1,1]³ whose faces are n×n grids of quads (two triangles each), CCW outward.
/// Grid lines at 0 put box planes through the origin, where the slab test meets 0·∞.
fn grid_cube(n: u32) -> Mesh {
    let mut m = Mesh::default();
    let axes = [
        (Vec3::X, Vec3::Y, Vec3::Z),
        (Vec3::Y, Vec3::Z, Vec3::X),
        (Vec3::Z, Vec3::X, Vec3::Y),
    ];
    for (u, v, w) in axes {
        for s in [1.0f32, -1.0] {
            let base = m.positions.len() as u32;
            for j in 0..=n {
                for i in 0..=n {
                    let (a, b) = (
                        2.0 * i as f32 / n as f32 - 1.0,
                        2.0 * j as f32 / n as f32 - 1.0,
                    );
                    m.positions.push(s * w + a * u + b * v);
                }
            }
            for j in 0..n {
                for i in 0..n {
                    let k = |i: u32, j: u32| base + j * (n + 1) + i;
                    let (p, q, r, t) = (k(i, j), k(i + 1, j), k(i + 1, j + 1), k(i, j + 1));
                    // u × v = w: CCW seen from +w; flip for the −w face.
                    if s > 0.0 {
                        m.triangles.extend([[p, q, r], [p, r, t]]);
                    } else {
                        m.triangles.extend([[p, r, q], [p, t, r]]);
                    }
                }
            }
        }
    }
    m
}

/// Each of the mesh's edges as vertex pairs (once per triangle side).
fn targets(m: &Mesh, per_edge: usize) -> Vec<Vec3> {
    let mut out = m.positions.clone();
    for t in &m.triangles {
        for e in 0..3 {
            let (a, b) = (
                m.positions[t[e] as usize],
                m.positions[t[(e + 1) % 3] as usize],
            );
            for k in 1..=per_edge {
                let s = k as f32 / (per_edge + 1) as f32;
                out.push(a + s * (b - a));
            }
        }
    }
    out
}

fn assert_watertight(mesh: Mesh, m: Affine3A, origins: &[Vec3], per_edge: usize, want: usize) {
    let tg: Vec<Vec3> = targets(&mesh, per_edge)
        .iter()
        .map(|&p| m.transform_point3(p))
        .collect();
    let mut s = Scene::build(desc(vec![mesh], vec![inst(Shape::Mesh(MeshId(0)), m)])).unwrap();
    let mut shot = 0usize;
    for (k, &o) in origins.iter().enumerate() {
        // Alternate the two node-test paths (they must agree bit for bit anyway).
        s.set_wide_simd(k % 2 == 0);
        let o = m.transform_point3(o);
        for &p in &tg {
            let r = Ray::new(o, p - o);
            assert!(s.intersect(&r, 0.0, INF).is_some(), "leak: ray {r:?}");
            shot += 1;
        }
    }
    assert!(shot >= want, "{shot} rays");
}

#[test]
fn closed_meshes_shot_from_inside_leak_nothing() {
    // Icosphere level 3: 642 vertices, 1280 triangles, 3·1280 triangle sides; 7 points per
    // side plus the vertices = 27 522 targets, from 24 origins = 660 528 rays; with the two
    // cases below, just over 10⁶ rays.
    let origins: Vec<Vec3> = {
        let mut rng = SplitMix64(7);
        let mut o = vec![
            Vec3::ZERO,
            Vec3::new(0.5, 0.0, 0.0),
            Vec3::new(0.0, -0.3, 0.2),
        ];
        while o.len() < 24 {
            o.push(rng.vec3(-0.5, 0.5));
        }
        o
    };
    assert_watertight(icosphere(3), Affine3A::IDENTITY, &origins, 7, 660_000);
    // Grid cube 8×8 per face: 768 triangles, 486 distinct vertices (repeated per face here);
    // from the centre every ray to an edge point has a zero direction component somewhere
    // and origin coordinates on box planes. 486 + 768·3·7 = 16 614 targets × 14 origins = 232 596 rays.
    let mut cube_origins = vec![
        Vec3::ZERO,
        Vec3::new(0.0, 0.0, 0.5),
        Vec3::new(0.25, 0.0, 0.0),
    ];
    let mut rng = SplitMix64(9);
    while cube_origins.len() < 14 {
        cube_origins.push(rng.vec3(-0.9, 0.9));
    }
    assert_watertight(grid_cube(8), Affine3A::IDENTITY, &cube_origins, 7, 230_000);
    // The same under an anisotropic, rotated, translated instance transform: 3 origins.
    let m = Affine3A::from_scale_rotation_translation(
        Vec3::new(3.0, 0.5, 1.7),
        glam::Quat::from_euler(glam::EulerRot::XYZ, 0.3, -1.1, 2.0),
        Vec3::new(10.0, -4.0, 2.5),
    );
    assert_watertight(icosphere(3), m, &origins[..4], 7, 110_000);
}

// ---------------------------------------------------------------- culling, ties, stats

fn square_mesh() -> Mesh {
    // Unit square in z = 0, CCW seen from +z (normal +z).
    Mesh {
        positions: vec![
            Vec3::new(-1.0, -1.0, 0.0),
            Vec3::new(1.0, -1.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(-1.0, 1.0, 0.0),
        ],
        triangles: vec![[0, 1, 2], [0, 2, 3]],
        ..Mesh::default()
    }
}

#[test]
fn cull_back_ignores_back_faces_only() {
    let front = ray([0.3, 0.2, 5.0], [0.0, 0.0, -1.0]);
    let back = ray([0.3, 0.2, -5.0], [0.0, 0.0, 1.0]);
    for side in [Sidedness::AsIs, Sidedness::TwoSided, Sidedness::CullBack] {
        let mut i = inst(Shape::Mesh(MeshId(0)), Affine3A::IDENTITY);
        i.sidedness = side;
        let s = Scene::build(desc(vec![square_mesh()], vec![i])).unwrap();
        assert_eq!(
            s.intersect(&front, 0.0, INF).map(|h| h.t),
            Some(5.0),
            "{side:?}"
        );
        let b = s.intersect(&back, 0.0, INF).map(|h| h.t);
        assert_eq!(
            b,
            if side == Sidedness::CullBack {
                None
            } else {
                Some(5.0)
            },
            "{side:?}"
        );
        assert_eq!(s.occluded(&back, 0.0, INF), side != Sidedness::CullBack);
    }
    // A mirroring transform (z → −z) makes the front face point −z in the world: the side
    // of the object-space CCW normal is the front in every space.
    let mut i = inst(
        Shape::Mesh(MeshId(0)),
        Affine3A::from_scale(Vec3::new(1.0, 1.0, -1.0)),
    );
    i.sidedness = Sidedness::CullBack;
    let s = Scene::build(desc(vec![square_mesh()], vec![i])).unwrap();
    assert!(s.intersect(&front, 0.0, INF).is_none());
    let (h, it) = shoot(&s, back);
    assert_eq!(h.t, 5.0);
    close_v(it.n_geom, Vec3::NEG_Z, 1e-6);
    // Analytic: a sphere culled from inside, seen from outside.
    let mut i = inst(SPHERE1, Affine3A::IDENTITY);
    i.sidedness = Sidedness::CullBack;
    let s = scene(vec![i]);
    assert!(s
        .intersect(&ray([0.0; 3], [1.0, 0.0, 0.0]), 0.0, INF)
        .is_none());
    assert_eq!(
        s.intersect(&ray([-3.0, 0.0, 0.0], [1.0, 0.0, 0.0]), 0.0, INF)
            .unwrap()
            .t,
        2.0
    );
}

#[test]
fn exact_ties_go_to_the_lower_instance() {
    // Five identical spheres: whatever order the BVH visits them in, instance 0 wins; with a
    // closer sphere at the end, that one wins.
    let m = Affine3A::from_translation(Vec3::new(0.0, 0.0, -5.0));
    let s = scene(vec![inst(SPHERE1, m); 5]);
    let r = ray([0.0; 3], [0.0, 0.0, -1.0]);
    assert_eq!(s.intersect(&r, 0.0, INF).unwrap().instance, 0);
    let mut v = vec![inst(SPHERE1, m); 5];
    v.push(inst(
        SPHERE1,
        Affine3A::from_translation(Vec3::new(0.0, 0.0, -4.0)),
    ));
    assert_eq!(scene(v).intersect(&r, 0.0, INF).unwrap().instance, 5);
    // The shared edge of the square's two triangles: both hit at t = 5, triangle 0 wins.
    let s = Scene::build(desc(
        vec![square_mesh()],
        vec![inst(Shape::Mesh(MeshId(0)), Affine3A::IDENTITY)],
    ))
    .unwrap();
    let h = s
        .intersect(&ray([0.25, 0.25, 5.0], [0.0, 0.0, -1.0]), 0.0, INF)
        .unwrap();
    assert_eq!((h.t, h.prim), (5.0, 0));
}

#[test]
fn shared_mesh_is_stored_once_and_degenerates_are_dropped() {
    let mut mesh = square_mesh();
    // Zero area, NaN vertex, index out of range: all dropped.
    mesh.positions.push(Vec3::new(f32::NAN, 0.0, 0.0));
    mesh.triangles.extend([[0, 1, 1], [0, 1, 4], [0, 1, 99]]);
    let instances = vec![
        inst(Shape::Mesh(MeshId(0)), Affine3A::IDENTITY),
        inst(
            Shape::Mesh(MeshId(0)),
            Affine3A::from_translation(Vec3::X * 5.0),
        ),
        inst(
            Shape::Mesh(MeshId(0)),
            Affine3A::from_scale(Vec3::new(1.0, 0.0, 1.0)),
        ),
        inst(
            SPHERE1,
            Affine3A::from_translation(Vec3::new(f32::NAN, 0.0, 0.0)),
        ),
        inst(Shape::Sphere { radius: 0.0 }, Affine3A::IDENTITY),
    ];
    let s = Scene::build(desc(vec![mesh], instances)).unwrap();
    let st = s.stats();
    assert_eq!(st.instances, 2);
    assert_eq!(st.meshes, 1);
    assert_eq!(st.triangles_unique, 2);
    assert_eq!(st.triangles_instanced, 4);
    assert_eq!(st.degenerate_triangles, 3);
    assert_eq!(st.skipped_instances, 3);
    let reasons: Vec<(u32, SkipReason)> =
        s.skipped().iter().map(|k| (k.instance, k.reason)).collect();
    assert_eq!(
        reasons,
        [
            (2, SkipReason::SingularTransform),
            (3, SkipReason::NonFiniteTransform),
            (4, SkipReason::DegenerateShape)
        ]
    );
    // The world box covers both placed squares: x from −1 to 6.
    let b = s.bounds();
    assert_eq!(
        (b.min, b.max),
        (Vec3::new(-1.0, -1.0, 0.0), Vec3::new(6.0, 1.0, 0.0))
    );
    // The second instance answers with its own index.
    let h = s
        .intersect(&ray([5.2, 0.0, 1.0], [0.0, 0.0, -1.0]), 0.0, INF)
        .unwrap();
    assert_eq!(h.instance, 1);
}

#[test]
fn hits_name_the_mesh_triangle_when_earlier_ones_were_dropped() {
    // Unusable triangles before and between the square's two halves: the kept ones keep
    // their own indices in hits, and the walk reads their corners, not a neighbour's.
    let mut mesh = square_mesh();
    mesh.positions.push(Vec3::new(f32::NAN, 0.0, 0.0));
    let [lower, upper] = [mesh.triangles[0], mesh.triangles[1]];
    mesh.triangles = vec![[0, 1, 1], lower, [0, 1, 4], [0, 7, 1], upper];
    let s = Scene::build(desc(
        vec![mesh],
        vec![inst(Shape::Mesh(MeshId(0)), Affine3A::IDENTITY)],
    ))
    .unwrap();
    assert_eq!(s.stats().degenerate_triangles, 3);
    assert_eq!(s.stats().triangles_unique, 2);
    // (0.5, −0.5) lies in the lower right half (0, 1, 2); (−0.5, 0.5) in the upper left one.
    let h = s
        .intersect(&ray([0.5, -0.5, 1.0], [0.0, 0.0, -1.0]), 0.0, INF)
        .unwrap();
    assert_eq!((h.t, h.prim), (1.0, 1));
    let h = s
        .intersect(&ray([-0.5, 0.5, 1.0], [0.0, 0.0, -1.0]), 0.0, INF)
        .unwrap();
    assert_eq!((h.t, h.prim), (1.0, 4));
}

#[test]
fn build_errors_say_what_is_wrong() {
    assert_eq!(
        Scene::build(desc(vec![], vec![])).unwrap_err(),
        SceneError::Empty {
            instances: 0,
            skipped: 0
        }
    );
    let e = Scene::build(desc(
        vec![],
        vec![inst(Shape::Sphere { radius: f32::NAN }, Affine3A::IDENTITY)],
    ))
    .unwrap_err();
    assert_eq!(
        e,
        SceneError::Empty {
            instances: 1,
            skipped: 1
        }
    );
    assert!(e.to_string().contains("1 of 1"), "{e}");
    let e = Scene::build(desc(
        vec![],
        vec![inst(Shape::Mesh(MeshId(3)), Affine3A::IDENTITY)],
    ))
    .unwrap_err();
    assert_eq!(
        e,
        SceneError::MeshOutOfRange {
            instance: 0,
            mesh: 3,
            meshes: 0
        }
    );
    assert!(e.to_string().contains("mesh 3"), "{e}");
    let mut bad = inst(SPHERE1, Affine3A::IDENTITY);
    bad.material = MaterialId(7);
    let e = Scene::build(desc(vec![], vec![bad])).unwrap_err();
    assert_eq!(
        e,
        SceneError::MaterialOutOfRange {
            instance: 0,
            material: 7,
            materials: 1
        }
    );
    let mut m = square_mesh();
    m.corner_normals = vec![[0, 0, 0]];
    let e = Scene::build(desc(
        vec![m],
        vec![inst(Shape::Mesh(MeshId(0)), Affine3A::IDENTITY)],
    ))
    .unwrap_err();
    assert_eq!(
        e,
        SceneError::AttributeCount {
            mesh: 0,
            attribute: "corner_normals",
            expected: 2,
            actual: 1
        }
    );
}

#[test]
fn scene_is_shared_between_threads() {
    fn send_sync<T: Send + Sync>() {}
    send_sync::<Scene>();
}

#[test]
fn degenerate_rays_hit_nothing() {
    let s = one(SPHERE1, Affine3A::IDENTITY);
    for r in [
        ray([0.0, 0.0, 5.0], [0.0, 0.0, 0.0]),
        ray([f32::NAN, 0.0, 5.0], [0.0, 0.0, -1.0]),
        ray([0.0, 0.0, 5.0], [f32::INFINITY, 0.0, -1.0]),
    ] {
        assert!(s.intersect(&r, 0.0, INF).is_none());
        assert!(!s.occluded(&r, 0.0, INF));
    }
}

// ---------------------------------------------------------------- interaction attributes

#[test]
fn interaction_interpolates_normals_and_colours() {
    // Triangle (0,0,0), (1,0,0), (0,1,0); corner normals +x, +y, +z; colours red, green,
    // blue. At (u, v) = (0.25, 0.5) the weights are (0.25, 0.25, 0.5): normal ∝ (1, 1, 2),
    // colour (0.25, 0.25, 0.5). Under scale (2,1,1) the geometric normal stays +z and the
    // shading normal maps by the inverse transpose: (1/2, 1, 2) normalised.
    let mesh = Mesh {
        positions: vec![Vec3::ZERO, Vec3::X, Vec3::Y],
        triangles: vec![[0, 1, 2]],
        normals: vec![Vec3::X, Vec3::Y, Vec3::Z],
        corner_normals: vec![[0, 1, 2]],
        colors: vec![
            [1.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 1.0],
        ],
        corner_colors: vec![[0, 1, 2]],
        ..Mesh::default()
    };
    let m = Affine3A::from_scale(Vec3::new(2.0, 1.0, 1.0));
    let s = Scene::build(desc(vec![mesh], vec![inst(Shape::Mesh(MeshId(0)), m)])).unwrap();
    // World point of (u, v) = (0.25, 0.5): object (0.25, 0.5, 0) → world (0.5, 0.5, 0).
    let (h, i) = shoot(&s, ray([0.5, 0.5, 3.0], [0.0, 0.0, -1.0]));
    close(h.u, 0.25, 1e-6);
    close(h.v, 0.5, 1e-6);
    close_v(i.p, Vec3::new(0.5, 0.5, 0.0), 1e-6);
    close_v(i.n_geom, Vec3::Z, 1e-6);
    close_v(i.n_shading, Vec3::new(0.5, 1.0, 2.0).normalize(), 1e-6);
    let c = i.color;
    close_v(
        Vec3::new(c[0], c[1], c[2]),
        Vec3::new(0.25, 0.25, 0.5),
        1e-6,
    );
    close(c[3], 0.5, 1e-6);
}

#[test]
fn interaction_part_colours() {
    // Cuboid with per-face colours: the +x face (3) gets entry 3; a list of two cycles.
    let colours: Vec<[f32; 4]> = (0..6).map(|k| [k as f32 / 10.0, 0.0, 0.0, 0.0]).collect();
    let mut d = desc(
        vec![],
        vec![inst(Shape::Cuboid { half: Vec3::ONE }, Affine3A::IDENTITY)],
    );
    d.materials[0].part_colors = colours;
    let s = Scene::build(d).unwrap();
    let (h, i) = shoot(&s, ray([5.0, 0.0, 0.0], [-1.0, 0.0, 0.0]));
    assert_eq!(h.prim, 3);
    assert_eq!(i.color, [0.3, 0.0, 0.0, 0.0]);
    // No part colours: the material's diffuse and transparency.
    let mut d = desc(vec![], vec![inst(SPHERE1, Affine3A::IDENTITY)]);
    d.materials[0].diffuse = Vec3::new(0.1, 0.2, 0.3);
    d.materials[0].transparency = 0.4;
    let s = Scene::build(d).unwrap();
    let (_, i) = shoot(&s, ray([5.0, 0.0, 0.0], [-1.0, 0.0, 0.0]));
    assert_eq!(i.color, [0.1, 0.2, 0.3, 0.4]);
}
