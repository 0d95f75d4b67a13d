//! Lowering tests: small ASCII scenes with exact expected results, and every sample model.

// Corner loops index several parallel per-triangle arrays by corner number, and the corner
// tuples are local to the binding tests.
#![allow(clippy::needless_range_loop, clippy::type_complexity)]

use glam::{Affine3A, Vec3};
use inventor::{Document, Node, NodeId, Span};
use ivray::{lower, read_env, LowerError, LowerOptions, Lowered, ShortPolygons};
use render::{LightKind, Lighting, Mesh, Shape, Sidedness};
use std::path::{Path, PathBuf};

const MODELS: &str = "/usr/share/inventor/data/models";

fn parse(src: &str) -> Document {
    let text = format!("#Inventor V2.1 ascii\n{src}");
    inventor::parse(text.as_bytes(), &Default::default())
        .unwrap_or_else(|e| panic!("test scene does not parse: {e}\n{src}"))
}

fn run(src: &str) -> Lowered {
    lower(&parse(src), &LowerOptions::default()).unwrap_or_else(|e| panic!("lowering failed: {e}"))
}

fn run_err(src: &str, opts: &LowerOptions) -> LowerError {
    match lower(&parse(src), opts) {
        Ok(l) => panic!(
            "expected an error, got {} instances",
            l.desc.instances.len()
        ),
        Err(e) => e,
    }
}

fn close(a: Vec3, b: Vec3) -> bool {
    (a - b).abs().max_element() < 1e-5
}

#[track_caller]
fn assert_close(a: Vec3, b: Vec3) {
    assert!(close(a, b), "{a} != {b}");
}

fn xf(l: &Lowered, i: usize) -> Affine3A {
    l.desc.instances[i].world_from_object
}

fn origin_of(l: &Lowered, i: usize) -> Vec3 {
    xf(l, i).transform_point3(Vec3::ZERO)
}

fn only_mesh(l: &Lowered) -> &Mesh {
    assert_eq!(l.desc.meshes.len(), 1, "expected exactly one mesh");
    &l.desc.meshes[0]
}

/// Every triangle corner of a mesh: (position, colour or None, normal).
fn corners(m: &Mesh) -> Vec<(Vec3, Option<[f32; 4]>, Vec3)> {
    let mut out = Vec::new();
    for (t, tri) in m.triangles.iter().enumerate() {
        for k in 0..3 {
            let p = m.positions[tri[k] as usize];
            let c = m.corner_colors.get(t).map(|cc| m.colors[cc[k] as usize]);
            let n = m.normals[m.corner_normals[t][k] as usize];
            out.push((p, c, n));
        }
    }
    out
}

fn area(m: &Mesh) -> f32 {
    m.triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| m.positions[i as usize]);
            0.5 * (b - a).cross(c - a).length()
        })
        .sum()
}

fn centroid(m: &Mesh, t: usize) -> Vec3 {
    let [a, b, c] = m.triangles[t].map(|i| m.positions[i as usize]);
    (a + b + c) / 3.0
}

/// Eight distinct colours: entry k is (k/10, 1 − k/10, 0.5).
const COLORS8: &str = "Material { diffuseColor [ 0 1 0.5, 0.1 0.9 0.5, 0.2 0.8 0.5, 0.3 0.7 0.5, \
                       0.4 0.6 0.5, 0.5 0.5 0.5, 0.6 0.4 0.5, 0.7 0.3 0.5 ] }";

fn color_index(c: Option<[f32; 4]>) -> usize {
    let c = c.expect("corner colours");
    let k = (c[0] * 10.0).round() as usize;
    assert!(
        (c[1] - (1.0 - k as f32 / 10.0)).abs() < 1e-6 && c[2] == 0.5 && c[3] == 0.0,
        "{c:?}"
    );
    k
}

// ---------------------------------------------------------------- transforms

#[test]
fn transform_applies_center_and_scale_orientation_in_inventor_order() {
    // M = T(t)·T(c)·R(r)·R(so)·S(s)·R(so)⁻¹·T(−c). With t = (10,0,0), c = (1,0,0), r = 90° about
    // z, s = (2,1,1), no scaleOrientation: (2,0,0) −c→ (1,0,0) ·s→ (2,0,0) ·r→ (0,2,0)
    // +c→ (1,2,0) +t→ (11,2,0).
    let l = run(
        "Transform { translation 10 0 0 rotation 0 0 1 1.5707963 scaleFactor 2 1 1 \
                 center 1 0 0 } Sphere { }",
    );
    assert_close(
        xf(&l, 0).transform_point3(Vec3::new(2.0, 0.0, 0.0)),
        Vec3::new(11.0, 2.0, 0.0),
    );
    assert_close(
        xf(&l, 0).transform_point3(Vec3::new(1.0, 0.0, 0.0)),
        Vec3::new(11.0, 0.0, 0.0),
    );

    // scaleOrientation 30° about z turns a scale along x into a scale by 2 along
    // d = (cos 30°, sin 30°): p + (p·d)·d, so (1,0,0) → (1 + 0.75, 0.433, 0).
    let l = run("Transform { scaleFactor 2 1 1 scaleOrientation 0 0 1 0.52359878 } Sphere { }");
    let (c, s) = (30f32.to_radians().cos(), 30f32.to_radians().sin());
    assert_close(
        xf(&l, 0).transform_point3(Vec3::X),
        Vec3::new(1.0 + c * c, c * s, 0.0),
    );

    // Ignored components are skipped.
    let l = run("Transform { translation 5 0 0 ~ scaleFactor 3 3 3 } Sphere { }");
    assert_close(
        xf(&l, 0).transform_point3(Vec3::X),
        Vec3::new(3.0, 0.0, 0.0),
    );
}

#[test]
fn later_transforms_act_first_on_geometry() {
    // world = T · S: (1,0,0) → S → (2,0,0) → T → (3,0,0), not (4,0,0).
    let l = run("Translation { translation 1 0 0 } Scale { scaleFactor 2 2 2 } Sphere { }");
    assert_close(
        xf(&l, 0).transform_point3(Vec3::X),
        Vec3::new(3.0, 0.0, 0.0),
    );
    // RotationXYZ and Rotation with an unnormalised axis; a zero axis is the identity.
    let l = run(
        "RotationXYZ { axis Z angle 1.5707963 } Rotation { rotation 0 0 5 1.5707963 } \
                 Rotation { rotation 0 0 0 1 } Sphere { }",
    );
    assert_close(
        xf(&l, 0).transform_point3(Vec3::X),
        Vec3::new(-1.0, 0.0, 0.0),
    );
    // ResetTransform and Units (centimetres: 100 units are 1 m).
    let l = run(
        "Translation { translation 7 7 7 } ResetTransform { } Units { units CENTIMETERS } \
                 Sphere { }",
    );
    assert_close(xf(&l, 0).transform_point3(Vec3::splat(100.0)), Vec3::ONE);
}

#[test]
fn matrix_transform_is_row_major_with_translation_in_the_fourth_row() {
    // p' = p·M: the first row is where x goes ((0,1,0)), the fourth row is the translation.
    let l = run("MatrixTransform { matrix 0 1 0 0  -1 0 0 0  0 0 1 0  5 6 7 1 } Sphere { }");
    assert_close(
        xf(&l, 0).transform_point3(Vec3::X),
        Vec3::new(5.0, 7.0, 7.0),
    );
    assert_close(
        xf(&l, 0).transform_point3(Vec3::Y),
        Vec3::new(4.0, 6.0, 7.0),
    );
}

#[test]
fn separator_scopes_state_and_group_leaks_it() {
    let l =
        run("Group { Translation { translation 1 0 0 } Material { diffuseColor 1 0 0 } } Cube { }");
    assert_close(origin_of(&l, 0), Vec3::X);
    assert_eq!(
        l.desc.materials[l.desc.instances[0].material.0 as usize].diffuse,
        Vec3::X
    );

    let l = run(
        "Separator { Translation { translation 1 0 0 } Material { diffuseColor 1 0 0 } } Cube { }",
    );
    assert_close(origin_of(&l, 0), Vec3::ZERO);
    assert_eq!(l.desc.materials[0].diffuse, Vec3::splat(0.8));

    // TransformSeparator keeps only the matrix.
    let l = run(
        "TransformSeparator { Translation { translation 1 0 0 } Material { diffuseColor 1 0 0 } } \
                 Cube { }",
    );
    assert_close(origin_of(&l, 0), Vec3::ZERO);
    assert_eq!(l.desc.materials[0].diffuse, Vec3::X);

    // File children leak like a Group; Annotation and WWWAnchor scope like a Separator; LOD
    // draws child 0.
    let l = run("Annotation { Translation { translation 1 0 0 } } WWWAnchor { Translation { translation 1 0 0 } } \
                 LOD { Cube { } Sphere { } } File { } Sphere { }");
    assert_eq!(l.desc.instances.len(), 2);
    assert!(matches!(l.desc.instances[0].shape, Shape::Cuboid { .. }));
    assert_close(origin_of(&l, 1), Vec3::ZERO);
}

// ---------------------------------------------------------------- grouping

fn shape_names(l: &Lowered) -> Vec<&'static str> {
    l.desc
        .instances
        .iter()
        .map(|i| match i.shape {
            Shape::Sphere { .. } => "sphere",
            Shape::Cuboid { .. } => "cube",
            Shape::Cone(_) => "cone",
            Shape::Cylinder(_) => "cylinder",
            Shape::Mesh(_) => "mesh",
        })
        .collect()
}

#[test]
fn switch_inherit_picks_the_child_set_by_an_earlier_switch() {
    // The chessboard trick: a Switch with one Label child only sets the switch state; a USE'd
    // Switch with whichChild −2 then selects by it. The state is scoped by Separators.
    let l = run("DEF PIECES Switch { whichChild -2 Cube { } Sphere { } }
                 Separator { Switch { whichChild 1 Label { } } USE PIECES }
                 Separator { Switch { whichChild 0 Label { } } USE PIECES }
                 Separator { Switch { whichChild 4 Label { } } USE PIECES }
                 USE PIECES
                 Switch { whichChild 0 ~ Cone { } }
                 Switch { whichChild -3 Cone { } Cylinder { } }
                 Switch { whichChild 7 Cone { } }");
    // The first PIECES sees the default −1 (nothing); 4 mod 2 = 0; the bare USE after the
    // Separators sees −1 again; an ignored whichChild is −1; 7 is out of range.
    assert_eq!(
        shape_names(&l),
        ["sphere", "cube", "cube", "cone", "cylinder"]
    );
}

#[test]
fn array_center_offsets_and_switch_state_per_copy() {
    let l = run(
        "Array { numElements1 3 separation1 2 0 0 numElements2 2 separation2 0 4 0 origin CENTER \
                 Sphere { } }",
    );
    let got: Vec<Vec3> = (0..6).map(|i| origin_of(&l, i)).collect();
    let want: Vec<Vec3> = [
        (-2., -2.),
        (0., -2.),
        (2., -2.),
        (-2., 2.),
        (0., 2.),
        (2., 2.),
    ]
    .iter()
    .map(|&(x, y)| Vec3::new(x, y, 0.0))
    .collect();
    for (g, w) in got.iter().zip(&want) {
        assert_close(*g, *w);
    }
    let l = run("Array { numElements1 3 origin LAST Switch { whichChild -2 Cube { } Sphere { } Cone { } } }");
    assert_eq!(shape_names(&l), ["cube", "sphere", "cone"]);
    assert_close(origin_of(&l, 0), Vec3::new(-2.0, 0.0, 0.0));
    // Each copy is in its own push/pop: a Translation inside does not accumulate.
    let l = run("Array { numElements1 2 separation1 10 0 0 Translation { translation 0 1 0 } Cube { } } Cube { }");
    assert_close(origin_of(&l, 1), Vec3::new(10.0, 1.0, 0.0));
    assert_close(origin_of(&l, 2), Vec3::ZERO);
    // MultipleCopy: each matrix in its own push/pop.
    let l = run("MultipleCopy { matrix [ 1 0 0 0 0 1 0 0 0 0 1 0 3 0 0 1, 1 0 0 0 0 1 0 0 0 0 1 0 0 3 0 1 ] \
                 Sphere { } }");
    assert_close(origin_of(&l, 1), Vec3::new(0.0, 3.0, 0.0));
}

#[test]
fn shape_kit_parts_follow_the_catalog_order() {
    // Child kits inherit `transform` but not `localTransform`.
    let l = run("ShapeKit {
                   transform Transform { translation 1 0 0 }
                   localTransform Transform { scaleFactor 2 2 2 }
                   shape Sphere { }
                   childList NodeKitListPart { containerNode Separator { ShapeKit { shape Cone { } } } }
                 }
                 ShapeKit { appearance AppearanceKit { material Material { diffuseColor 0 0 1 } } }
                 Cube { }");
    assert_eq!(shape_names(&l), ["cone", "sphere", "cube", "cube"]);
    assert_close(
        xf(&l, 0).transform_point3(Vec3::X),
        Vec3::new(2.0, 0.0, 0.0),
    );
    assert_close(
        xf(&l, 1).transform_point3(Vec3::X),
        Vec3::new(3.0, 0.0, 0.0),
    );
    // A ShapeKit without a shape part draws its default Cube, and its appearance stays inside.
    let mat = |i: usize| l.desc.materials[l.desc.instances[i].material.0 as usize].diffuse;
    assert_eq!(mat(2), Vec3::Z);
    assert_eq!(mat(3), Vec3::splat(0.8));
}

#[test]
fn extension_nodes_use_alternate_rep_or_is_a() {
    let l = run("Fancy { fields [ SFNode alternateRep, SFFloat size ] size 3 alternateRep Cone { } }
                 MyGroup { fields [ MFString isA ] isA [ \"Group\" ] Translation { translation 1 0 0 } }
                 MySep { fields [ MFString isA ] isA [ \"NoSuchClass\", \"Separator\" ] Translation { translation 0 5 0 } }
                 Mystery { fields [ SFFloat x ] x 1 }
                 Cube { }");
    assert_eq!(shape_names(&l), ["cone", "cube"]);
    assert_close(origin_of(&l, 1), Vec3::X);
    assert!(
        l.warnings.iter().any(|w| w.contains("Mystery")),
        "{:?}",
        l.warnings
    );
}

// ---------------------------------------------------------------- appearance

#[test]
fn material_fields_apply_only_when_present_and_not_ignored() {
    // Material 2 has an empty diffuse list (keeps red) and writes shininess; its unwritten
    // fields are at their defaults and do apply (SGI: every non-ignored, non-empty field), so
    // the specular green of material 1 is reset. Material 3's diffuse is ignored.
    let l = run(
        "Material { diffuseColor 1 0 0 specularColor 0 1 0 emissiveColor 0 0 1 }
                 Material { diffuseColor [ ] shininess 0.7 emissiveColor 0.5 0.5 0.5 ~ }
                 Cube { }
                 Material { diffuseColor 0 0 1 ~ transparency [ ] ambientColor 0.1 0.2 0.3 }
                 Cube { }",
    );
    let m = &l.desc.materials[l.desc.instances[0].material.0 as usize];
    assert_eq!(
        m.diffuse,
        Vec3::X,
        "an empty diffuseColor leaves the state alone"
    );
    assert_eq!(
        m.emissive,
        Vec3::Z,
        "an ignored emissiveColor leaves the state alone"
    );
    assert_eq!(m.shininess, 0.7);
    assert_eq!(
        m.specular,
        Vec3::ZERO,
        "an unwritten field applies its default"
    );
    let m = &l.desc.materials[l.desc.instances[1].material.0 as usize];
    assert_eq!(
        m.diffuse,
        Vec3::X,
        "an ignored diffuseColor leaves the state alone"
    );
    assert_eq!(m.ambient, Vec3::new(0.1, 0.2, 0.3));
    assert_eq!(m.emissive, Vec3::ZERO);
    assert_eq!(m.shininess, 0.2);
    assert_eq!(m.transparency, 0.0);
    // BaseColor sets the diffuse only; PackedColor sets diffuse and transparency.
    let l = run("Material { specularColor 1 1 1 } BaseColor { rgb 0 1 0 } Cube { } PackedColor { orderedRGBA 0xff000080 } Cube { }");
    assert_eq!(l.desc.materials[0].diffuse, Vec3::Y);
    assert_eq!(l.desc.materials[0].specular, Vec3::ONE);
    let packed = &l.desc.materials[1];
    assert_eq!(packed.diffuse, Vec3::X);
    assert!((packed.transparency - (1.0 - 128.0 / 255.0)).abs() < 1e-6);
    // LightModel BASE_COLOR; DrawStyle LINES draws a shape's edges in the overlay (the
    // sphere's 300), INVISIBLE skips it.
    let l = run(
        "LightModel { model BASE_COLOR } Cube { } DrawStyle { style LINES } Sphere { } \
                 DrawStyle { style INVISIBLE } Sphere { }",
    );
    assert_eq!(l.desc.instances.len(), 1);
    assert_eq!(l.desc.materials[0].lighting, Lighting::BaseColor);
    assert_eq!(l.desc.overlay.lines.len(), 300);
    assert_eq!(l.stats.drawstyle_skipped, 1);
    assert_eq!(l.stats.shape_visits, 3);
}

#[test]
fn primitive_part_colours_follow_their_bindings() {
    let six = "Material { diffuseColor [ 1 0 0, 0 1 0, 0 0 1, 1 1 0, 0 1 1, 1 0 1 ] transparency [ 0, 0.5 ] }";
    let l = run(&format!(
        "{six} MaterialBinding {{ value PER_FACE }} Cube {{ }} Cone {{ }} Sphere {{ }}
         MaterialBinding {{ value PER_PART_INDEXED }} Cylinder {{ }} Cone {{ }}"
    ));
    let parts = |i: usize| {
        l.desc.materials[l.desc.instances[i].material.0 as usize]
            .part_colors
            .clone()
    };
    let cube = parts(0);
    assert_eq!(cube.len(), 6);
    // Transparency is per entry only when its list is as long as the diffuse list.
    assert_eq!(cube[1], [0.0, 1.0, 0.0, 0.0]);
    assert_eq!(cube[5], [1.0, 0.0, 1.0, 0.0]);
    assert!(
        parts(1).is_empty(),
        "Cone is per part only for PER_PART(_INDEXED)"
    );
    assert!(parts(2).is_empty());
    assert_eq!(parts(3).len(), 3);
    assert_eq!(parts(3)[2], [0.0, 0.0, 1.0, 0.0]);
    assert_eq!(parts(4).len(), 2);
    // Cylinder parts: bitmask, and ignored means ALL.
    let l =
        run("Cylinder { parts ( SIDES | TOP ) } Cylinder { parts BOTTOM ~ } Cone { parts BOTTOM }");
    let p: Vec<u8> = l
        .desc
        .instances
        .iter()
        .map(|i| match i.shape {
            Shape::Cylinder(c) => c.parts,
            Shape::Cone(c) => c.parts,
            _ => 0,
        })
        .collect();
    assert_eq!(p, [3, 7, 2]);
}

#[test]
fn shape_hints_give_sidedness() {
    let l = run(
        "Cube { } ShapeHints { vertexOrdering COUNTERCLOCKWISE } Cube { } \
                 ShapeHints { vertexOrdering CLOCKWISE shapeType SOLID } Cube { }",
    );
    let s: Vec<Sidedness> = l.desc.instances.iter().map(|i| i.sidedness).collect();
    assert_eq!(
        s,
        [Sidedness::AsIs, Sidedness::TwoSided, Sidedness::CullBack]
    );
}

#[test]
fn environment_sets_ambient_attenuation_and_fog() {
    let l = run(
        "Environment { ambientIntensity 0.5 ambientColor 1 0.5 0 attenuation 1 2 3 fogType HAZE \
                 fogColor 0.8 0.8 0.9 fogVisibility 100 } Cube { }",
    );
    let e = l.desc.environment;
    assert_eq!(e.ambient, Vec3::new(0.5, 0.25, 0.0));
    assert_eq!(e.attenuation, Vec3::new(1.0, 2.0, 3.0));
    assert_eq!(e.fog, render::FogKind::Haze);
    assert_eq!(e.fog_visibility, 100.0);
    let l = run("Cube { }");
    assert_eq!(l.desc.environment.ambient, Vec3::splat(0.2));
}

// ---------------------------------------------------------------- bindings

/// Eight distinct unit normals: entry k is (sin 0.1k, 0, cos 0.1k).
fn normals8() -> String {
    let list: Vec<String> = (0..8)
        .map(|k| {
            let a = 0.1 * k as f64;
            format!("{} 0 {}", a.sin(), a.cos())
        })
        .collect();
    format!("Normal {{ vector [ {} ] }}", list.join(", "))
}

fn normal_index(n: Vec3) -> usize {
    let k = (n.x.atan2(n.z) / 0.1).round() as usize;
    let a = 0.1 * k as f32;
    assert!(
        close(n, Vec3::new(a.sin(), 0.0, a.cos())),
        "{n} is not one of the test normals"
    );
    k
}

/// Two quads sharing an edge: A = (0,1,2,3), B = (1,4,5,2) in coordIndex positions 0–3 and 5–8.
const TWO_QUADS: &str = "Coordinate3 { point [ 0 0 0, 1 0 0, 1 1 0, 0 1 0, 2 0 0, 2 1 0 ] }";
const TWO_QUADS_INDEX: &str = "coordIndex [ 0, 1, 2, 3, -1, 1, 4, 5, 2, -1 ]";
const QUAD_COORDS: [[f32; 2]; 6] = [[0., 0.], [1., 0.], [1., 1.], [0., 1.], [2., 0.], [2., 1.]];

/// For each corner of the two-quad IFS: (face, corner within face, coordinate index).
fn ifs_corners(m: &Mesh) -> Vec<(usize, usize, usize, Option<[f32; 4]>, Vec3)> {
    let faces = [[0usize, 1, 2, 3], [1, 4, 5, 2]];
    let mut out = Vec::new();
    for (t, tri) in m.triangles.iter().enumerate() {
        let f = usize::from(centroid(m, t).x > 1.0);
        for k in 0..3 {
            let p = m.positions[tri[k] as usize];
            let ci = QUAD_COORDS
                .iter()
                .position(|c| c[0] == p.x && c[1] == p.y)
                .expect("a known coordinate");
            let corner = faces[f]
                .iter()
                .position(|&c| c == ci)
                .expect("corner of its face");
            let color = m.corner_colors.get(t).map(|cc| m.colors[cc[k] as usize]);
            let normal = m.normals[m.corner_normals[t][k] as usize];
            out.push((f, corner, ci, color, normal));
        }
    }
    assert_eq!(out.len(), 12, "two quads are four triangles");
    out
}

#[test]
fn indexed_face_set_material_bindings() {
    type Rule = fn(usize, usize, usize) -> usize;
    let cases: [(&str, &str, Rule); 6] = [
        ("PER_FACE", "", |f, _, _| f),
        ("PER_PART", "", |f, _, _| f),
        ("PER_FACE_INDEXED", "materialIndex [ 3, 6 ]", |f, _, _| {
            [3, 6][f]
        }),
        ("PER_VERTEX", "", |f, k, _| 4 * f + k),
        ("PER_VERTEX_INDEXED", "", |_, _, ci| ci),
        (
            "PER_VERTEX_INDEXED",
            "materialIndex [ 7, 6, 5, 4, -1, 3, 2, 1, 0, -1 ]",
            |f, k, _| [[7, 6, 5, 4], [3, 2, 1, 0]][f][k],
        ),
    ];
    for (binding, extra, rule) in cases {
        let l = run(&format!(
            "{TWO_QUADS} {COLORS8} MaterialBinding {{ value {binding} }} \
             IndexedFaceSet {{ {TWO_QUADS_INDEX} {extra} }}"
        ));
        for (f, k, ci, color, _) in ifs_corners(only_mesh(&l)) {
            assert_eq!(
                color_index(color),
                rule(f, k, ci),
                "{binding} {extra}: face {f} corner {k}"
            );
        }
        assert!(l.warnings.is_empty(), "{binding}: {:?}", l.warnings);
    }
    // OVERALL (and DEFAULT, NONE): no corner colours, the material carries entry 0.
    for binding in ["OVERALL", "DEFAULT", "NONE"] {
        let l = run(&format!(
            "{TWO_QUADS} {COLORS8} MaterialBinding {{ value {binding} }} IndexedFaceSet {{ {TWO_QUADS_INDEX} }}"
        ));
        assert!(only_mesh(&l).corner_colors.is_empty());
        assert_eq!(l.desc.materials[0].diffuse, Vec3::new(0.0, 1.0, 0.5));
    }
}

#[test]
fn indexed_face_set_normal_bindings() {
    type Rule = fn(usize, usize, usize) -> usize;
    let cases: [(&str, &str, Rule); 6] = [
        ("OVERALL", "", |_, _, _| 0),
        ("PER_FACE", "", |f, _, _| f),
        ("PER_FACE_INDEXED", "normalIndex [ 5, 2 ]", |f, _, _| {
            [5, 2][f]
        }),
        ("PER_VERTEX", "", |f, k, _| 4 * f + k),
        ("PER_VERTEX_INDEXED", "", |_, _, ci| ci),
        (
            "DEFAULT",
            "normalIndex [ 7, 6, 5, 4, -1, 3, 2, 1, 0, -1 ]",
            |f, k, _| [[7, 6, 5, 4], [3, 2, 1, 0]][f][k],
        ),
    ];
    for (binding, extra, rule) in cases {
        let l = run(&format!(
            "{TWO_QUADS} {} NormalBinding {{ value {binding} }} IndexedFaceSet {{ {TWO_QUADS_INDEX} {extra} }}",
            normals8()
        ));
        for (f, k, ci, _, n) in ifs_corners(only_mesh(&l)) {
            assert_eq!(
                normal_index(n),
                rule(f, k, ci),
                "{binding} {extra}: face {f} corner {k}"
            );
        }
    }
}

#[test]
fn out_of_range_indices_clamp_to_the_last_entry_with_a_counted_warning() {
    let l = run(&format!(
        "{TWO_QUADS} Material {{ diffuseColor [ 1 0 0, 0 1 0 ] }} MaterialBinding {{ value PER_FACE }} \
         IndexedFaceSet {{ coordIndex [ 0, 1, 9, -1, 0, 2, 3, -1, 0, 3, 2, -1 ] }}"
    ));
    let m = only_mesh(&l);
    assert_eq!(m.triangles.len(), 3);
    // Coordinate 9 became 5 (the last), face 2 took colour 1 (the last).
    assert!(m.positions.contains(&Vec3::new(2.0, 1.0, 0.0)));
    assert_eq!(
        m.colors[m.corner_colors[2][0] as usize],
        [0.0, 1.0, 0.0, 0.0]
    );
    assert!(
        l.warnings
            .iter()
            .any(|w| w.contains("coordinate index out of range")),
        "{:?}",
        l.warnings
    );
    assert!(
        l.warnings
            .iter()
            .any(|w| w.contains("material index out of range")),
        "{:?}",
        l.warnings
    );
}

#[test]
fn face_counter_counts_short_polygons_and_repeats_count_as_vertices() {
    // Face 1 has two vertices: skipped, but it still takes colour 1. Face 2 repeats index 5,
    // which is dropped but still counts in the vertex counter.
    let l = run(&format!(
        "{TWO_QUADS} {COLORS8} MaterialBinding {{ value PER_FACE }} \
         IndexedFaceSet {{ coordIndex [ 0, 1, 3, -1, 1, 2, -1, 1, 4, 5, 5, 2 ] }}"
    ));
    let m = only_mesh(&l);
    assert_eq!(m.triangles.len(), 3);
    let cols: Vec<usize> = corners(m).iter().map(|c| color_index(c.1)).collect();
    assert_eq!(cols, [0, 0, 0, 2, 2, 2, 2, 2, 2]);
    let l = run(&format!(
        "{TWO_QUADS} {COLORS8} MaterialBinding {{ value PER_VERTEX }} \
         IndexedFaceSet {{ coordIndex [ 0, 1, 3, -1, 1, 4, 4, 5, 2 ] }}"
    ));
    let c = corners(only_mesh(&l));
    // Second face: 1 (v3), 4 (v4), 4 dropped (v5), 5 (v6), 2 (v7); fan (1,4,5), (1,5,2).
    let cols: Vec<usize> = c.iter().map(|c| color_index(c.1)).collect();
    assert_eq!(cols, [0, 1, 2, 3, 4, 6, 3, 6, 7]);
}

#[test]
fn short_polygons_are_skipped_as_sgi_does_or_end_the_face_set_as_coin_does() {
    // An empty polygon (`-1, -1`) and a two-index one, each followed by a real polygon, then a
    // trailing empty one (which no reading draws anything after).
    let src = format!(
        "{TWO_QUADS} IndexedFaceSet {{ coordIndex [ 0, 1, 3, -1, -1, 1, 4, 3, -1, 1, 2, -1, 4, 5, 2, -1, -1 ] }}"
    );
    let doc = parse(&src);
    let sgi = lower(&doc, &LowerOptions::default()).expect("lowers");
    assert_eq!(only_mesh(&sgi).triangles.len(), 3);
    assert!(
        sgi.warnings
            .iter()
            .any(|w| w.contains("fewer than 3 indices skipped") && w.contains("2 times")),
        "{:?}",
        sgi.warnings
    );
    let opts = LowerOptions {
        short_polygons: ShortPolygons::EndFaceSet,
        ..LowerOptions::default()
    };
    let coin = lower(&doc, &opts).expect("lowers");
    let m = only_mesh(&coin);
    assert_eq!(m.triangles.len(), 1);
    let tri: Vec<Vec3> = m.triangles[0]
        .iter()
        .map(|&k| m.positions[k as usize])
        .collect();
    assert_eq!(tri, [Vec3::ZERO, Vec3::X, Vec3::Y]);
    assert!(
        coin.warnings
            .iter()
            // The three polygons after the empty one are not drawn.
            .any(|w| w.contains("face set ended") && w.contains("3 times")),
        "{:?}",
        coin.warnings
    );
    // Nothing short before the end: both readings agree and nothing is said.
    let plain =
        format!("{TWO_QUADS} IndexedFaceSet {{ coordIndex [ 0, 1, 3, -1, 1, 4, 3, -1, -1 ] }}");
    for o in [LowerOptions::default(), opts] {
        let l = lower(&parse(&plain), &o).expect("lowers");
        assert_eq!(only_mesh(&l).triangles.len(), 2);
        assert!(
            !l.warnings.iter().any(|w| w.contains("fewer than 3")),
            "{:?}",
            l.warnings
        );
    }
}

/// Two strips of two triangles: (0,1,2), (2,1,3) and (2,3,4), (4,3,5) over a zigzag.
const STRIP_COORDS: &str = "Coordinate3 { point [ 0 0 0, 0 1 0, 1 0 0, 1 1 0, 2 0 0, 2 1 0 ] }";
const STRIP_INDEX: &str = "coordIndex [ 0, 1, 2, 3, -1, 2, 3, 4, 5, -1 ]";

#[test]
fn indexed_triangle_strip_set_bindings() {
    // For each corner: (strip s, triangle t, strip position q).
    type Rule = fn(usize, usize, usize) -> usize;
    let cases: [(&str, &str, Rule); 6] = [
        ("PER_PART", "", |s, _, _| s),
        ("PER_PART_INDEXED", "materialIndex [ 6, 3 ]", |s, _, _| {
            [6, 3][s]
        }),
        ("PER_FACE", "", |_, t, _| t),
        (
            "PER_FACE_INDEXED",
            "materialIndex [ 5, 4, 3, 2 ]",
            |_, t, _| [5, 4, 3, 2][t],
        ),
        ("PER_VERTEX", "", |s, _, q| 4 * s + q),
        ("PER_VERTEX_INDEXED", "", |s, _, q| 2 * s + q),
    ];
    let centroids = [
        (1.0 / 3.0, 1.0 / 3.0),
        (2.0 / 3.0, 2.0 / 3.0),
        (4.0 / 3.0, 1.0 / 3.0),
        (5.0 / 3.0, 2.0 / 3.0),
    ];
    for (binding, extra, rule) in cases {
        for normals in [false, true] {
            let (attr, bind) = if normals {
                (normals8(), "NormalBinding")
            } else {
                (COLORS8.to_string(), "MaterialBinding")
            };
            let l = run(&format!(
                "{STRIP_COORDS} {attr} {bind} {{ value {binding} }} IndexedTriangleStripSet {{ {STRIP_INDEX} {} }}",
                extra.replace("materialIndex", if normals { "normalIndex" } else { "materialIndex" })
            ));
            let m = only_mesh(&l);
            assert_eq!(m.triangles.len(), 4);
            for (ti, tri) in m.triangles.iter().enumerate() {
                let c = centroid(m, ti);
                let t = centroids
                    .iter()
                    .position(|&(x, y)| (c.x - x).abs() < 1e-5 && (c.y - y).abs() < 1e-5)
                    .expect("a known triangle");
                let s = t / 2;
                // Every triangle keeps the strip's orientation (here −z).
                let [a, b, cc] = tri.map(|i| m.positions[i as usize]);
                assert!((b - a).cross(cc - a).z < 0.0, "triangle {t} flipped");
                for k in 0..3 {
                    let p = m.positions[tri[k] as usize];
                    let ci = (2.0 * p.x + p.y) as usize;
                    let q = ci - 2 * s;
                    let got = if normals {
                        normal_index(m.normals[m.corner_normals[ti][k] as usize])
                    } else {
                        color_index(Some(m.colors[m.corner_colors[ti][k] as usize]))
                    };
                    assert_eq!(
                        got,
                        rule(s, t, q),
                        "{binding} normals={normals}: triangle {t} corner {q}"
                    );
                }
            }
        }
    }
}

#[test]
fn face_set_and_triangle_strip_set_count_from_start_index() {
    // startIndex 1: face 0 = coordinates 1–4 (a quad), face 1 = 5–7.
    let coords =
        "Coordinate3 { point [ 9 9 9, 0 0 0, 1 0 0, 1 1 0, 0 1 0, 2 0 0, 2 1 0, 1.5 2 0 ] }";
    for (binding, per_face) in [
        ("PER_FACE", true),
        ("PER_PART_INDEXED", true),
        ("PER_VERTEX", false),
        ("PER_VERTEX_INDEXED", false),
    ] {
        let l = run(&format!(
            "{coords} {COLORS8} MaterialBinding {{ value {binding} }} FaceSet {{ startIndex 1 numVertices [ 4, 3 ] }}"
        ));
        let m = only_mesh(&l);
        assert_eq!(m.triangles.len(), 3);
        for (t, tri) in m.triangles.iter().enumerate() {
            let f = usize::from(centroid(m, t).x > 1.2);
            for k in 0..3 {
                let p = m.positions[tri[k] as usize];
                let ci = [
                    [0., 0.],
                    [1., 0.],
                    [1., 1.],
                    [0., 1.],
                    [2., 0.],
                    [2., 1.],
                    [1.5, 2.],
                ]
                .iter()
                .position(|c| c[0] == p.x && c[1] == p.y)
                .expect("known")
                    + 1;
                let want = if per_face { f } else { ci };
                assert_eq!(
                    color_index(Some(m.colors[m.corner_colors[t][k] as usize])),
                    want,
                    "{binding}"
                );
            }
        }
    }
    // numVertices −1: all remaining coordinates; strips per part and per triangle.
    let l = run(&format!(
        "{STRIP_COORDS} {COLORS8} MaterialBinding {{ value PER_FACE }} TriangleStripSet {{ numVertices [ 4, -1 ] }}"
    ));
    let m = only_mesh(&l);
    // Strip 0 = coordinates 0–3 (2 triangles), strip 1 = 4–5 (too short).
    assert_eq!(m.triangles.len(), 2);
    let cols: Vec<usize> = corners(m).iter().map(|c| color_index(c.1)).collect();
    assert_eq!(cols, [0, 0, 0, 1, 1, 1]);
}

#[test]
fn quad_mesh_bindings_by_row_quad_and_vertex() {
    // 3 × 3 vertices, vertex (r, c) at (c, r): quads (r, c) for r, c in 0..2.
    let coords =
        "Coordinate3 { point [ 0 0 0, 1 0 0, 2 0 0, 0 1 0, 1 1 0, 2 1 0, 0 2 0, 1 2 0, 2 2 0 ] }";
    let mut colors = String::from("Material { diffuseColor [ ");
    for k in 0..9 {
        colors += &format!("{} {} 0.5, ", k as f32 / 10.0, 1.0 - k as f32 / 10.0);
    }
    colors += "] }";
    type Rule = fn(usize, usize, usize) -> usize;
    let cases: [(&str, Rule); 4] = [
        ("PER_PART", |r, _, _| r),
        ("PER_FACE", |r, c, _| 2 * r + c),
        ("PER_FACE_INDEXED", |r, c, _| 2 * r + c),
        ("PER_VERTEX", |_, _, v| v),
    ];
    for (binding, rule) in cases {
        let l = run(&format!(
            "{coords} {colors} MaterialBinding {{ value {binding} }} QuadMesh {{ verticesPerColumn 3 verticesPerRow 3 }}"
        ));
        let m = only_mesh(&l);
        assert_eq!(m.triangles.len(), 8);
        for (t, tri) in m.triangles.iter().enumerate() {
            let cen = centroid(m, t);
            let (r, c) = (cen.y.floor() as usize, cen.x.floor() as usize);
            for k in 0..3 {
                let p = m.positions[tri[k] as usize];
                let v = (3.0 * p.y + p.x) as usize;
                let got = color_index(Some(m.colors[m.corner_colors[t][k] as usize]));
                assert_eq!(got, rule(r, c, v), "{binding}: quad ({r},{c}) vertex {v}");
            }
        }
    }
    // The split of quad (r,c) along P[r,c]–P[r+1,c+1]: (P[r,c], P[r+1,c], P[r+1,c+1]) and
    // (P[r,c], P[r+1,c+1], P[r,c+1]).
    let l = run("Coordinate3 { point [ 0 0 0, 1 0 0, 0 1 0, 1 1 0 ] } QuadMesh { verticesPerColumn 2 verticesPerRow 2 }");
    let m = only_mesh(&l);
    let tris: Vec<[Vec3; 3]> = m
        .triangles
        .iter()
        .map(|t| t.map(|i| m.positions[i as usize]))
        .collect();
    assert_eq!(tris[0], [Vec3::ZERO, Vec3::Y, Vec3::new(1.0, 1.0, 0.0)]);
    assert_eq!(tris[1], [Vec3::ZERO, Vec3::new(1.0, 1.0, 0.0), Vec3::X]);
    // Its generated normals point along (P[r+1,c] − P[r,c]) × (P[r,c+1] − P[r,c]) = y × x = −z.
    for (_, _, n) in corners(m) {
        assert_close(n, -Vec3::Z);
    }
}

#[test]
fn vertex_property_rules() {
    // orderedRGBA replaces the colours with its own binding; vertex replaces the coordinates;
    // normal comes with its own binding. Only that shape is affected.
    let l = run("Coordinate3 { point [ 5 5 5, 6 5 5, 6 6 5 ] }
                 Material { diffuseColor [ 0 0 1, 0 1 0 ] } MaterialBinding { value PER_VERTEX }
                 IndexedFaceSet { coordIndex [ 0, 1, 2 ]
                   vertexProperty VertexProperty {
                     vertex [ 0 0 0, 1 0 0, 0 1 0 ]
                     normal [ 0 0 1 ] normalBinding OVERALL
                     orderedRGBA [ 0xff000000, 0x00ff00ff ] materialBinding PER_FACE } }
                 IndexedFaceSet { coordIndex [ 0, 1, 2 ] vertexProperty VertexProperty { } }");
    assert_eq!(l.desc.meshes.len(), 2);
    let m = &l.desc.meshes[0];
    assert!(m.positions.contains(&Vec3::X));
    // PER_FACE: face 0 takes 0xff000000: red, alpha 0, transparency 1.
    for (_, c, n) in corners(m) {
        assert_eq!(c, Some([1.0, 0.0, 0.0, 1.0]));
        assert_eq!(n, Vec3::Z);
    }
    // The second shape uses the state: coordinates 5 5 5 …, Material colours PER_VERTEX.
    let m = &l.desc.meshes[1];
    assert!(m.positions.contains(&Vec3::splat(5.0)));
    let cols: Vec<Option<[f32; 4]>> = corners(m).iter().map(|c| c.1).collect();
    assert_eq!(cols[0], Some([0.0, 0.0, 1.0, 0.0]));
    assert_eq!(cols[1], Some([0.0, 1.0, 0.0, 0.0]));
    assert_eq!(
        cols[2],
        Some([0.0, 1.0, 0.0, 0.0]),
        "clamped to the last colour"
    );
    // An empty vp with state normals keeps the state normals and binding.
    let l = run(
        "Normal { vector [ 1 0 0, 0 1 0 ] } NormalBinding { value PER_FACE }
                 IndexedFaceSet { coordIndex [ 0, 1, 2, -1, 0, 2, 3 ]
                   vertexProperty VertexProperty { vertex [ 0 0 0, 1 0 0, 1 1 0, 0 1 0 ] } }",
    );
    let n: Vec<Vec3> = corners(only_mesh(&l)).iter().map(|c| c.2).collect();
    assert_eq!(n, [Vec3::X, Vec3::X, Vec3::X, Vec3::Y, Vec3::Y, Vec3::Y]);
}

// ---------------------------------------------------------------- triangulation and normals

/// Twice the signed area of a polygon in the xy plane.
fn shoelace(p: &[[f32; 2]]) -> f32 {
    (0..p.len())
        .map(|i| {
            let (a, b) = (p[i], p[(i + 1) % p.len()]);
            a[0] * b[1] - b[0] * a[1]
        })
        .sum()
}

fn polygon_scene(points: &[[f32; 2]], hints: &str) -> String {
    let pts: Vec<String> = points
        .iter()
        .map(|p| format!("{} {} 0", p[0], p[1]))
        .collect();
    let idx: Vec<String> = (0..points.len()).map(|i| i.to_string()).collect();
    format!(
        "{hints} Coordinate3 {{ point [ {} ] }} IndexedFaceSet {{ coordIndex [ {} ] }}",
        pts.join(", "),
        idx.join(", ")
    )
}

/// True when `q` lies inside or on the polygon (crossing test plus an on-edge check).
fn inside(poly: &[[f32; 2]], q: Vec3) -> bool {
    let mut c = false;
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
        if ((a[1] > q.y) != (b[1] > q.y))
            && q.x < (b[0] - a[0]) * (q.y - a[1]) / (b[1] - a[1]) + a[0]
        {
            c = !c;
        }
    }
    c
}

#[test]
fn concave_polygons_are_ear_clipped() {
    let l_shape = [[0., 0.], [2., 0.], [2., 1.], [1., 1.], [1., 2.], [0., 2.]];
    // The same L with collinear points on its edges, and starting at the reflex corner.
    let l_collinear = [
        [1., 1.],
        [1., 1.5],
        [1., 2.],
        [0., 2.],
        [0., 1.],
        [0., 0.],
        [1., 0.],
        [2., 0.],
        [2., 0.5],
        [2., 1.],
    ];
    // The L again, starting at a convex corner that cannot see the whole polygon.
    let l_convex_start = [[2., 0.], [2., 1.], [1., 1.], [1., 2.], [0., 2.], [0., 0.]];
    for poly in [&l_shape[..], &l_collinear[..], &l_convex_start[..]] {
        let l = run(&polygon_scene(
            poly,
            "ShapeHints { faceType UNKNOWN_FACE_TYPE }",
        ));
        let m = only_mesh(&l);
        assert!((area(m) - 3.0).abs() < 1e-6, "area {}", area(m));
        for t in 0..m.triangles.len() {
            let c = centroid(m, t);
            assert!(inside(poly, c), "triangle {t} centroid {c} outside the L");
            // Every triangle winds like the polygon (+z).
            let [a, b, cc] = m.triangles[t].map(|i| m.positions[i as usize]);
            assert!((b - a).cross(cc - a).z > 0.0);
        }
    }
    // CONVEX (the default) fans from the first vertex, which overlaps for this start: the
    // test above therefore really exercises the clipper.
    let l = run(&polygon_scene(&l_convex_start, ""));
    assert!((area(only_mesh(&l)) - 4.0).abs() < 1e-6);
}

#[test]
fn random_star_polygons_triangulate_to_their_area() {
    // Star-shaped (hence simple) polygons with random radii; a small LCG keeps it reproducible.
    let mut seed = 12345u64;
    let mut rnd = move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((seed >> 33) as f64 / (1u64 << 31) as f64) as f32
    };
    for case in 0..40 {
        let n = 4 + case % 17;
        let poly: Vec<[f32; 2]> = (0..n)
            .map(|i| {
                let a = i as f32 / n as f32 * std::f32::consts::TAU;
                let r = 0.2 + rnd();
                [
                    (r * a.cos() * 64.0).round() / 64.0,
                    (r * a.sin() * 64.0).round() / 64.0,
                ]
            })
            .collect();
        let l = run(&polygon_scene(
            &poly,
            "ShapeHints { faceType UNKNOWN_FACE_TYPE }",
        ));
        let m = only_mesh(&l);
        let want = 0.5 * shoelace(&poly);
        assert!(
            (area(m) - want).abs() < 1e-4 * want.max(1.0),
            "case {case}: {} vs {want}",
            area(m)
        );
        for t in 0..m.triangles.len() {
            let [a, b, c] = m.triangles[t].map(|i| m.positions[i as usize]);
            assert!(
                (b - a).cross(c - a).z >= 0.0,
                "case {case}: triangle {t} flipped"
            );
        }
    }
}

#[test]
fn a_large_saw_tooth_polygon_triangulates_exactly_and_quickly() {
    // (0,0), (N,0), then the teeth back to x = 0 at heights alternating 2 and 1: area 1.5·N.
    let n = 3000usize;
    let mut poly = vec![[0.0f32, 0.0], [n as f32, 0.0]];
    poly.extend((0..=n).rev().map(|i| [i as f32, 1.0 + (i % 2) as f32]));
    let start = std::time::Instant::now();
    let l = run(&polygon_scene(
        &poly,
        "ShapeHints { faceType UNKNOWN_FACE_TYPE }",
    ));
    let m = only_mesh(&l);
    assert!((area(m) - 1.5 * n as f32).abs() < 1e-2, "area {}", area(m));
    assert!(start.elapsed().as_secs() < 10, "took {:?}", start.elapsed());
}

/// Two unit quads meeting along x = 1, the second tilted up by `angle` radians.
fn roof(angle: f32, crease: f32) -> Lowered {
    let (c, s) = (angle.cos(), angle.sin());
    run(&format!(
        "ShapeHints {{ creaseAngle {crease} }}
         Coordinate3 {{ point [ 0 0 0, 1 0 0, 1 1 0, 0 1 0, {x} 0 {s}, {x} 1 {s} ] }}
         IndexedFaceSet {{ coordIndex [ 0, 1, 2, 3, -1, 1, 4, 5, 2, -1 ] }}",
        x = 1.0 + c
    ))
}

#[test]
fn crease_angle_smooths_shared_edges_by_position() {
    let angle = 0.3f32;
    let n_a = Vec3::Z;
    let n_b = Vec3::new(-angle.sin(), 0.0, angle.cos());
    let smooth = (n_a + n_b).normalize();
    // Crease 0: facet normals.
    for (crease, shared) in [(0.0f32, None), (0.2, None), (0.5, Some(smooth))] {
        let l = roof(angle, crease);
        let m = only_mesh(&l);
        for (t, tri) in m.triangles.iter().enumerate() {
            let own = if centroid(m, t).x < 1.0 { n_a } else { n_b };
            for k in 0..3 {
                let p = m.positions[tri[k] as usize];
                let n = m.normals[m.corner_normals[t][k] as usize];
                let want = if p.x == 1.0 {
                    shared.unwrap_or(own)
                } else {
                    own
                };
                assert!(
                    close(n, want),
                    "crease {crease}: corner {p} has {n}, want {want}"
                );
            }
        }
    }
    // Clockwise ordering negates generated normals and flips the triangles so that they wind
    // counter-clockwise around the (negated) front.
    let l = run("ShapeHints { vertexOrdering CLOCKWISE }
                 Coordinate3 { point [ 0 0 0, 1 0 0, 0 1 0 ] } IndexedFaceSet { coordIndex [ 0, 1, 2 ] }");
    let m = only_mesh(&l);
    let [a, b, c] = m.triangles[0].map(|i| m.positions[i as usize]);
    assert!((b - a).cross(c - a).z < 0.0);
    assert_close(m.normals[m.corner_normals[0][0] as usize], -Vec3::Z);
    assert_eq!(l.desc.instances[0].sidedness, Sidedness::TwoSided);
}

#[test]
fn zero_normals_and_non_finite_points_are_counted() {
    let l = run("Normal { vector [ 0 0 0 ] } NormalBinding { value OVERALL }
                 Coordinate4 { point [ 0 0 0 1, 2 0 0 2, 0 1 0 1, 1 1 0 0 ] }
                 IndexedFaceSet { coordIndex [ 0, 1, 2, -1, 1, 3, 2 ] }");
    let m = only_mesh(&l);
    // Coordinate4 divides by w: (2,0,0,2) is (1,0,0); w = 0 makes the second face infinite.
    assert!(m.positions.contains(&Vec3::X));
    assert_eq!(m.triangles.len(), 1);
    assert_close(m.normals[m.corner_normals[0][0] as usize], Vec3::Z);
    assert_eq!(l.stats.degenerate_skipped, 1);
    assert!(
        l.warnings.iter().any(|w| w.contains("zero-length normals")),
        "{:?}",
        l.warnings
    );
    assert!(
        l.warnings.iter().any(|w| w.contains("NaN or infinite")),
        "{:?}",
        l.warnings
    );
}

// ---------------------------------------------------------------- NURBS

fn bernstein3(t: f32) -> [f32; 4] {
    let s = 1.0 - t;
    [s * s * s, 3.0 * s * s * t, 3.0 * s * t * t, t * t * t]
}

#[test]
fn nurbs_teapot_patch_lies_on_the_bezier_surface() {
    // The teapot's first patch, knots as in household/teapot.iv (u domain [0, 0.03125]).
    let ctrl: [[f32; 3]; 16] = [
        [0.0672, 0.1152, 0.0],
        [0.0672, 0.1152, 0.037632],
        [0.037632, 0.1152, 0.0672],
        [0.0, 0.1152, 0.0672],
        [0.0642, 0.1215, 0.0],
        [0.0642, 0.1215, 0.035952],
        [0.035952, 0.1215, 0.0642],
        [0.0, 0.1215, 0.0642],
        [0.069, 0.1215, 0.0],
        [0.069, 0.1215, 0.03864],
        [0.03864, 0.1215, 0.069],
        [0.0, 0.1215, 0.069],
        [0.072, 0.1152, 0.0],
        [0.072, 0.1152, 0.04032],
        [0.04032, 0.1152, 0.072],
        [0.0, 0.1152, 0.072],
    ];
    let pts: Vec<String> = ctrl
        .iter()
        .map(|p| format!("{} {} {}", p[0], p[1], p[2]))
        .collect();
    let l = run(&format!(
        "Coordinate3 {{ point [ {} ] }}
         NurbsSurface {{ numUControlPoints 4 numVControlPoints 4
           uKnotVector [ 0, 0, 0, 0, 0.03125, 0.03125, 0.03125, 0.03125 ]
           vKnotVector [ 0, 0, 0, 0, 0.25, 0.25, 0.25, 0.25 ] }}",
        pts.join(", ")
    ));
    let m = only_mesh(&l);
    let n = 33; // 32 segments per span
    assert_eq!(m.positions.len(), n * n);
    assert!(m.triangles.len() >= 2 * 32 * 32 - 64);
    let eval = |u: f32, v: f32| {
        let (bu, bv) = (bernstein3(u), bernstein3(v));
        let mut p = Vec3::ZERO;
        for j in 0..4 {
            for i in 0..4 {
                p += Vec3::from(ctrl[j * 4 + i]) * bu[i] * bv[j];
            }
        }
        p
    };
    for j in 0..n {
        for i in 0..n {
            let (u, v) = (i as f32 / 32.0, j as f32 / 32.0);
            let got = m.positions[j * n + i];
            assert!(
                (got - eval(u, v)).length() < 1e-6,
                "({u},{v}): {got} vs {}",
                eval(u, v)
            );
            // Normals are ∂S/∂u × ∂S/∂v (finite differences agree).
            if (0.05..0.95).contains(&u) && (0.05..0.95).contains(&v) {
                let h = 1e-3;
                let du = eval(u + h, v) - eval(u - h, v);
                let dv = eval(u, v + h) - eval(u, v - h);
                let want = du.cross(dv).normalize();
                let got_n = m.normals[j * n + i];
                assert!(
                    got_n.dot(want) > 0.9999,
                    "normal at ({u},{v}): {got_n} vs {want}"
                );
            }
        }
    }
    assert_eq!(l.stats.nurbs_surfaces, 1);
    assert_eq!(l.desc.instances[0].sidedness, Sidedness::AsIs);
}

#[test]
fn rational_nurbs_from_coordinate4_is_exact_on_a_circle() {
    // A quarter cylinder: rational quadratic in u (weights 1, √½, 1), linear in v.
    let w = std::f32::consts::FRAC_1_SQRT_2;
    let l = run(&format!(
        "Coordinate4 {{ point [ 1 0 0 1, {w} {w} 0 {w}, 0 1 0 1, 1 0 1 1, {w} {w} {w} {w}, 0 1 1 1 ] }}
         NurbsSurface {{ numUControlPoints 3 numVControlPoints 2
           uKnotVector [ 0, 0, 0, 1, 1, 1 ] vKnotVector [ 0, 0, 1, 1 ] }}"
    ));
    let m = only_mesh(&l);
    assert_eq!(
        m.positions.len(),
        33 * 9,
        "a linear direction takes a quarter of the segments"
    );
    for p in &m.positions {
        assert!(
            (p.x.hypot(p.y) - 1.0).abs() < 1e-6,
            "{p} is off the unit circle"
        );
    }
    for n in &m.normals {
        assert!(n.z.abs() < 1e-5);
    }
    // IndexedNurbsSurface takes its control points through coordIndex.
    let plain = run("Coordinate3 { point [ 0 0 0, 1 0 0, 0 1 0, 1 1 1 ] }
                     NurbsSurface { numUControlPoints 2 numVControlPoints 2 uKnotVector [ 0, 0, 1, 1 ] vKnotVector [ 0, 0, 1, 1 ] }");
    let indexed = run("Coordinate3 { point [ 1 1 1, 0 1 0, 1 0 0, 0 0 0 ] }
                       IndexedNurbsSurface { numUControlPoints 2 numVControlPoints 2 coordIndex [ 3, 2, 1, 0 ]
                         uKnotVector [ 0, 0, 1, 1 ] vKnotVector [ 0, 0, 1, 1 ] }");
    assert_eq!(only_mesh(&plain).positions, only_mesh(&indexed).positions);
    // That bilinear patch is twisted: its middle sample lies on the surface, not on a facet.
    assert!(only_mesh(&plain)
        .positions
        .contains(&Vec3::new(0.5, 0.5, 0.25)));
    // Invalid knots are skipped with a warning, not a panic.
    let l = run("Coordinate3 { point [ 0 0 0, 1 0 0, 0 1 0, 1 1 0 ] }
                 NurbsSurface { numUControlPoints 2 numVControlPoints 2 uKnotVector [ 1, 0, 0, 1 ] vKnotVector [ 0, 0, 1, 1 ] }
                 Cube { }");
    assert_eq!(l.desc.instances.len(), 1);
    assert!(
        l.warnings
            .iter()
            .any(|w| w.contains("NurbsSurface skipped")),
        "{:?}",
        l.warnings
    );
}

// ---------------------------------------------------------------- sharing, lights, camera

#[test]
fn used_meshes_are_stored_once_per_geometry_state() {
    let l = run("Coordinate3 { point [ 0 0 0, 1 0 0, 0 1 0 ] }
                 DEF TRI IndexedFaceSet { coordIndex [ 0, 1, 2 ] }
                 Material { diffuseColor 1 0 0 } Translation { translation 2 0 0 } USE TRI
                 Separator { Material { diffuseColor 0 1 0 } USE TRI }
                 Separator { Coordinate3 { point [ 0 0 0, 2 0 0, 0 2 0 ] } USE TRI }
                 Separator { MaterialBinding { value PER_FACE } USE TRI Material { diffuseColor 0 0 1 } USE TRI }");
    // Instances 1–3 share mesh 0 (OVERALL colours live in the material); new coordinates and
    // per-face colours from two different Materials make three more meshes.
    assert_eq!(l.stats.instances, 6);
    assert_eq!(l.stats.unique_meshes, 4);
    assert_eq!(l.stats.unique_shapes, 4);
    let mesh = |i: usize| match l.desc.instances[i].shape {
        Shape::Mesh(m) => m.0,
        _ => panic!("not a mesh"),
    };
    assert_eq!([mesh(0), mesh(1), mesh(2)], [0, 0, 0]);
    assert_eq!(l.stats.triangles, 4);
    assert_eq!(l.stats.triangles_rendered, 6);
    // Instances of the shared mesh differ by material and transform only.
    assert_eq!(l.desc.materials.len(), 4);
    assert_close(origin_of(&l, 1), Vec3::new(2.0, 0.0, 0.0));
}

#[test]
fn lego_dog_draws_four_unique_shapes_86_times() {
    let path = Path::new(MODELS).join("toys/legoDog.iv");
    assert!(
        path.is_file(),
        "sample model {} is missing (install the Inventor data)",
        path.display()
    );
    let doc = inventor::read_file(&path, &Default::default()).expect("legoDog reads");
    let l = lower(&doc, &LowerOptions::default()).expect("legoDog lowers");
    assert_eq!(l.stats.shape_visits, 86);
    assert_eq!(l.stats.instances, 86);
    assert_eq!(l.stats.unique_shapes, 4);
    // Binary enums decode: its ShapeHints are COUNTERCLOCKWISE + SOLID.
    assert!(l
        .desc
        .instances
        .iter()
        .all(|i| i.sidedness == Sidedness::CullBack));
}

#[test]
fn lights_are_scoped_by_separators_and_transformed() {
    let l = run("Separator { DirectionalLight { direction 0 0 -2 color 1 0.5 0 intensity 0.5 } Cube { } }
                 Cube { }
                 PointLight { location 0 5 0 }
                 Separator { Translation { translation 1 0 0 } RotationXYZ { axis Y angle 1.5707963 }
                   SpotLight { location 0 0 0 direction 0 0 -1 dropOffRate 0.5 cutOffAngle 0.3 }
                   SpotLight { dropOffRate 0 } DirectionalLight { on FALSE } Cube { } }
                 Cube { }
                 Separator { Cube { } }");
    let sets: Vec<u32> = l.desc.instances.iter().map(|i| i.lights.0).collect();
    let set = |i: usize| &l.desc.light_sets[sets[i] as usize];
    assert_eq!(set(0).len(), 1);
    assert_eq!(set(0)[0].color, Vec3::new(0.5, 0.25, 0.0));
    assert!(
        matches!(set(0)[0].kind, LightKind::Directional { direction } if close(direction, -Vec3::Z))
    );
    assert!(set(1).is_empty());
    assert_eq!(set(2).len(), 3);
    match set(2)[1].kind {
        LightKind::Spot {
            position,
            direction,
            exponent,
            cut_off,
        } => {
            assert_close(position, Vec3::X);
            assert_close(direction, -Vec3::X);
            assert_eq!(exponent, 64.0);
            assert_eq!(cut_off, 0.3);
        }
        k => panic!("expected a spot light, got {k:?}"),
    }
    assert!(matches!(set(2)[2].kind, LightKind::Spot { exponent, .. } if exponent == 0.01));
    assert_eq!(set(3).len(), 1);
    // Identical sets are stored once.
    assert_eq!(sets[3], sets[4]);
    assert_eq!(l.desc.light_sets.len(), 4);
    // The headlight: on by default, off on request.
    assert_eq!(l.desc.headlight, Some(LowerOptions::default_headlight()));
    let opts = LowerOptions {
        headlight: None,
        ..Default::default()
    };
    assert_eq!(
        lower(&parse("Cube { }"), &opts)
            .expect("lowers")
            .desc
            .headlight,
        None
    );
}

#[test]
fn first_camera_in_traversal_order_with_its_model_matrix() {
    let l = run("Switch { PerspectiveCamera { position 9 9 9 } }
                 Translation { translation 1 0 0 }
                 PerspectiveCamera { position 0 0 5 heightAngle 0.5 orientation 0 1 0 1.5707963
                                     viewportMapping LEAVE_ALONE aspectRatio 2 }
                 OrthographicCamera { }
                 Cube { }");
    let c = l.camera.expect("a camera");
    assert_close(c.position, Vec3::new(1.0, 0.0, 5.0));
    assert_eq!(
        c.projection,
        render::Projection::Perspective { height_angle: 0.5 }
    );
    assert_eq!(c.mapping, render::ViewportMapping::LeaveAlone);
    assert_eq!(c.aspect_ratio, 2.0);
    // Looking along local −z rotated 90° about +y: along −x.
    assert_close(c.orientation * -Vec3::Z, -Vec3::X);
    for (name, frame) in [
        ("CROP_VIEWPORT_FILL_FRAME", render::CropFrame::Fill),
        ("CROP_VIEWPORT_LINE_FRAME", render::CropFrame::Line),
        ("CROP_VIEWPORT_NO_FRAME", render::CropFrame::None),
    ] {
        let l = run(&format!(
            "OrthographicCamera {{ viewportMapping {name} aspectRatio 1.5 }} Cube {{ }}"
        ));
        let c = l.camera.expect("a camera");
        assert_eq!(c.mapping, render::ViewportMapping::Crop(frame));
        assert!(l.warnings.is_empty(), "{:?}", l.warnings);
    }
    let l = run("Cube { }");
    assert!(l.camera.is_none());
}

#[test]
fn env_files_set_camera_environment_and_headlight() {
    let env = read_env(&parse(
        "Label { label \"SoSceneViewer Environment v3.0\" }
         PerspectiveCamera { position 1 2 3 heightAngle 0.4 }
         Environment { ambientIntensity 1 ambientColor 0.2 0.3 0.4 fogType SMOKE }
         Group { Switch { whichChild 0 PointLight { location 0 1 0 } } Switch { PointLight { } } }
         DirectionalLight { intensity 0.5 direction 0 0 -1 }",
    ))
    .expect("an env file");
    assert_close(
        env.camera.expect("camera").position,
        Vec3::new(1.0, 2.0, 3.0),
    );
    let e = env.environment.expect("environment");
    assert_eq!(e.ambient, Vec3::new(0.2, 0.3, 0.4));
    assert_eq!(e.fog, render::FogKind::Smoke);
    assert_eq!(env.lights.len(), 1);
    let h = env.headlight.expect("headlight");
    assert_eq!(h.color, Vec3::splat(0.5));
    // No final DirectionalLight: headlight off. No label: not an env file.
    let env = read_env(&parse(
        "Label { label \"SoSceneViewer Environment v3.0\" } PerspectiveCamera { }",
    ))
    .expect("an env file");
    assert_eq!(env.headlight, None);
    assert!(matches!(
        read_env(&parse("PerspectiveCamera { }")),
        Err(LowerError::NotAnEnvFile { .. })
    ));
    // The sample env files.
    for name in ["chesschairs.env", "glider.env", "stagedancers.env"] {
        let path = Path::new(MODELS).join("scenes").join(name);
        assert!(
            path.is_file(),
            "sample {} is missing (install the Inventor data)",
            path.display()
        );
        let doc = inventor::read_file(&path, &Default::default()).expect("env reads");
        let env = read_env(&doc).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(
            env.camera.is_some() && env.environment.is_some() && env.headlight.is_some(),
            "{name}"
        );
    }
    let doc = inventor::read_file(
        &Path::new(MODELS).join("scenes/chesschairs.env"),
        &Default::default(),
    )
    .expect("reads");
    let h = read_env(&doc).expect("env").headlight.expect("headlight");
    assert!((h.color.x - 0.662791).abs() < 1e-6);
    assert!(
        matches!(h.kind, LightKind::Directional { direction } if close(direction, Vec3::new(-0.285346, -0.0991256, -0.953285).normalize()))
    );
}

// ---------------------------------------------------------------- budgets and errors

fn doubling_chain(levels: usize, group: &str, leaf: &str) -> String {
    let mut s = format!("DEF L0 {group} {{ {leaf} }}\n");
    for i in 1..=levels {
        s += &format!("DEF L{i} {group} {{ USE L{p} USE L{p} }}\n", p = i - 1);
    }
    s
}

#[test]
fn budgets_are_checked_before_expanding() {
    let opts = LowerOptions::default();
    let e = run_err(
        "Array { numElements1 1000 numElements2 1000 numElements3 1000 Sphere { } }",
        &opts,
    );
    assert_eq!(
        e,
        LowerError::TooLarge {
            what: "instances",
            needed: 1_000_000_000,
            limit: opts.max_instances
        }
    );
    let start = std::time::Instant::now();
    let e = run_err(&doubling_chain(40, "Group", "Sphere { }"), &opts);
    assert!(
        matches!(e, LowerError::TooLarge { what: "instances", needed, .. } if needed >= 1 << 40),
        "{e}"
    );
    // A wide fan-out of Groups that only set state is bounded by node visits.
    let e = run_err(&doubling_chain(40, "Group", "Translation { }"), &opts);
    assert!(
        matches!(
            e,
            LowerError::TooLarge {
                what: "node visits",
                ..
            }
        ),
        "{e}"
    );
    // Separators that cannot affect anything are not walked at all.
    let l = run(&(doubling_chain(40, "Separator", "Material { }") + "Cube { }"));
    assert_eq!(l.stats.instances, 1);
    assert!(
        start.elapsed().as_secs() < 20,
        "budget checks took {:?}",
        start.elapsed()
    );
    // Triangles stored in meshes.
    let small = LowerOptions {
        max_triangles: 2,
        ..Default::default()
    };
    let e = run_err(
        &polygon_scene(&[[0., 0.], [1., 0.], [1., 1.], [0.5, 2.], [0., 1.]], ""),
        &small,
    );
    assert!(
        matches!(
            e,
            LowerError::TooLarge {
                what: "triangles",
                limit: 2,
                ..
            }
        ),
        "{e}"
    );
    let few = LowerOptions {
        max_instances: 3,
        ..Default::default()
    };
    let e = run_err("Array { numElements1 4 Cube { } }", &few);
    assert!(
        matches!(
            e,
            LowerError::TooLarge {
                what: "instances",
                needed: 4,
                limit: 3
            }
        ),
        "{e}"
    );
}

fn bare(class: &str, children: Vec<NodeId>) -> Node {
    Node {
        class: class.into(),
        def_name: Some("LOOP".to_string()),
        fields: Vec::new(),
        children,
        extension: None,
        span: Span::default(),
    }
}

#[test]
fn cycles_and_deep_chains_are_errors_not_hangs() {
    let mut doc = Document::default();
    let sep = doc.push(bare("Separator", Vec::new()));
    let cube = doc.push(bare("Cube", Vec::new()));
    doc.nodes[sep.index()].children = vec![cube, sep];
    doc.roots = vec![sep];
    let e = lower(&doc, &LowerOptions::default()).expect_err("a cycle");
    assert_eq!(
        e,
        LowerError::Cycle {
            class: "Separator".into(),
            name: Some("LOOP".into())
        }
    );

    let chain = |n: usize| {
        let mut doc = Document::default();
        let mut prev = doc.push(bare("Sphere", Vec::new()));
        for _ in 0..n {
            prev = doc.push(bare("Group", vec![prev]));
        }
        doc.roots = vec![prev];
        doc
    };
    assert!(lower(&chain(900), &LowerOptions::default()).is_ok());
    assert!(matches!(
        lower(&chain(5000), &LowerOptions::default()),
        Err(LowerError::TooDeep { .. })
    ));
}

#[test]
fn scenes_without_surfaces_say_what_was_skipped() {
    // Lines, points and Text2 labels are drawn by the overlay: a scene of only those lowers.
    let l = run(
        "Text2 { string \"a\" } Text2 { string \"b\" } Coordinate3 { point [ 0 0 0, 1 0 0 ] } \
         IndexedLineSet { coordIndex [ 0, 1 ] }",
    );
    assert!(l.desc.instances.is_empty());
    assert_eq!(l.desc.overlay.lines.len(), 1);
    assert_eq!(l.desc.overlay.labels.len(), 2);
    // Curves are not drawn at all.
    let e = run_err(
        "Coordinate3 { point [ 0 0 0, 1 0 0 ] } NurbsCurve { numControlPoints 2 }",
        &LowerOptions::default(),
    );
    let msg = e.to_string();
    assert!(
        msg.starts_with("the scene has no surfaces to render:"),
        "{msg}"
    );
    assert!(msg.contains("NurbsCurve"), "{msg}");
    assert!(matches!(
        run_err("Separator { Material { } }", &LowerOptions::default()),
        LowerError::NoGeometry { .. }
    ));
    // Warnings are distinct, with counts.
    let l = run("Text2 { string \"\u{1F600}\" } Text2 { string \"\u{1F600}\" } Cube { }");
    assert_eq!(
        l.warnings,
        ["characters that Liberation Serif has no glyph for were skipped (2 times)"]
    );
}

// ---------------------------------------------------------------- the sample models

fn sample_files() -> Vec<PathBuf> {
    let root = Path::new(MODELS);
    assert!(
        root.is_dir(),
        "the Inventor sample models are missing: install them at {MODELS} (CI does)"
    );
    let mut out = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for e in std::fs::read_dir(&dir).expect("readable models folder") {
            let p = e.expect("dir entry").path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "iv") {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

#[test]
fn the_teapot_is_32_outward_facing_nurbs_patches() {
    let path = Path::new(MODELS).join("household/teapot.iv");
    assert!(
        path.is_file(),
        "sample model {} is missing (install the Inventor data)",
        path.display()
    );
    let doc = inventor::read_file(&path, &Default::default()).expect("teapot reads");
    let l = lower(&doc, &LowerOptions::default()).expect("teapot lowers");
    assert_eq!(l.stats.nurbs_surfaces, 32);
    assert_eq!(l.stats.instances, 32);
    // Normals point away from the teapot's centre on most of its surface (the handle and spout
    // are tubes whose own axes are elsewhere): ∂S/∂u × ∂S/∂v is the outside.
    let all: Vec<(Vec3, Vec3)> = l
        .desc
        .instances
        .iter()
        .flat_map(|i| {
            let Shape::Mesh(id) = i.shape else {
                panic!("a mesh")
            };
            let m = &l.desc.meshes[id.0 as usize];
            m.triangles
                .iter()
                .zip(&m.corner_normals)
                .map(|(t, n)| (m.positions[t[0] as usize], m.normals[n[0] as usize]))
                .collect::<Vec<_>>()
        })
        .collect();
    let centre = all.iter().map(|(p, _)| *p).sum::<Vec3>() / all.len() as f32;
    let outward = all.iter().filter(|(p, n)| n.dot(*p - centre) > 0.0).count();
    assert!(
        outward as f32 > 0.7 * all.len() as f32,
        "{outward} of {}",
        all.len()
    );
}

#[test]
fn every_sample_lowers() {
    let opts = inventor::ReadOptions {
        allow_outside_includes: true,
        ..Default::default()
    };
    let files = sample_files();
    assert!(files.len() >= 90, "only {} sample files found", files.len());
    let mut failures = Vec::new();
    for f in &files {
        let doc = inventor::read_file(f, &opts).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        match ivray::lower(&doc, &ivray::LowerOptions::default()) {
            Ok(l) => {
                let s = &l.stats;
                println!(
                    "{}\tvisits {}\tinst {}\tuniq {}\tmeshes {}\ttris {}\trendered {}\tdegen {}\twarn {:?}",
                    f.strip_prefix(MODELS).unwrap_or(f).display(),
                    s.shape_visits,
                    s.instances,
                    s.unique_shapes,
                    s.unique_meshes,
                    s.triangles,
                    s.triangles_rendered,
                    s.degenerate_skipped,
                    l.warnings
                );
            }
            Err(e) => failures.push(format!("{}: {e}", f.display())),
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn quad_mesh_splits_along_the_r_c_to_r1_c1_diagonal() {
    // One non-planar quad: P[0,0] = (0,0,0), P[0,1] = (1,0,1), P[1,0] = (0,1,1),
    // P[1,1] = (1,1,0). Split along P[0,0]–P[1,1] (Coin's choice, which the visibility check
    // against Coin needs), both triangles contain vertices 0 and 3 and keep the winding of
    // (P[1,0] − P[0,0]) × (P[0,1] − P[0,0]) = (0,1,1) × (1,0,1) = (1, 1, −1).
    let l = run("Coordinate3 { point [ 0 0 0, 1 0 1, 0 1 1, 1 1 0 ] } \
                 QuadMesh { verticesPerColumn 2 verticesPerRow 2 }");
    let m = only_mesh(&l);
    assert_eq!(m.triangles.len(), 2);
    let reference = glam::Vec3::new(1.0, 1.0, -1.0);
    for tri in &m.triangles {
        let idx: Vec<glam::Vec3> = tri.iter().map(|&i| m.positions[i as usize]).collect();
        assert!(idx.contains(&glam::Vec3::ZERO), "{idx:?} lacks P[0,0]");
        assert!(
            idx.contains(&glam::Vec3::new(1.0, 1.0, 0.0)),
            "{idx:?} lacks P[1,1]"
        );
        let n = (idx[1] - idx[0]).cross(idx[2] - idx[0]);
        assert!(n.dot(reference) > 0.0, "winding flipped: {n}");
    }
}

#[test]
fn material_colours_are_clamped_before_lighting() {
    // GL 1.x clamps glMaterial colours to [0, 1] when they are specified (toys/legoDog.iv has
    // diffuseColor 1.7): out-of-range channels, per-vertex colours included. (The ASCII
    // reader refuses NaN; `lower::state::unit` maps it to 0 for binary files.)
    let l = run(
        "Material { ambientColor 2 -1 0.5 diffuseColor 1.7 0.5 -0.2 \
                 specularColor 3 3 3 emissiveColor -1 0 0.3 transparency 1.5 } Sphere { }",
    );
    let m = &l.desc.materials[l.desc.instances[0].material.0 as usize];
    assert_eq!(m.ambient, Vec3::new(1.0, 0.0, 0.5));
    assert_eq!(m.diffuse, Vec3::new(1.0, 0.5, 0.0));
    assert_eq!(m.specular, Vec3::ONE);
    assert_eq!(m.emissive, Vec3::new(0.0, 0.0, 0.3));
    assert_eq!(m.transparency, 1.0);
    let l = run(
        "Material { diffuseColor [ 2 0 0, 0 -3 0.25 ] } MaterialBinding { value PER_VERTEX } \
                 Coordinate3 { point [ 0 0 0, 1 0 0, 0 1 0 ] } FaceSet { numVertices 3 }",
    );
    let colors = &l.desc.meshes[0].colors;
    assert!(colors.contains(&[1.0, 0.0, 0.0, 0.0]), "{colors:?}");
    assert!(colors.contains(&[0.0, 0.0, 0.25, 0.0]), "{colors:?}");
}
