//! The `RayMaterial` extension node: mirror reflectance k_r and index of refraction η for the
//! recursive model, scoped like Material, with Whitted's fallbacks; and its round trip through
//! the writer and SGI's `ivcat`.

use glam::Vec3;
use inventor::{Document, Value};
use ivray::{lower, LowerOptions, Lowered};
use render::Material;
use std::path::PathBuf;
use std::process::Command;

fn parse(src: &str) -> Document {
    let text = format!("#Inventor V2.1 ascii\n{src}");
    inventor::parse(text.as_bytes(), &Default::default())
        .unwrap_or_else(|e| panic!("test scene does not parse: {e}\n{src}"))
}

fn lower_doc(doc: &Document) -> Lowered {
    lower(doc, &LowerOptions::default()).unwrap_or_else(|e| panic!("lowering failed: {e}"))
}

fn run(src: &str) -> Lowered {
    lower_doc(&parse(src))
}

/// The material of instance `i`.
fn mat(l: &Lowered, i: usize) -> &Material {
    &l.desc.materials[l.desc.instances[i].material.0 as usize]
}

/// (k_r, η) of every instance, in order.
fn ray(l: &Lowered) -> Vec<(Vec3, f32)> {
    (0..l.desc.instances.len())
        .map(|i| (mat(l, i).reflective, mat(l, i).ior))
        .collect()
}

const BOTH: &str = "fields [ SFColor reflectiveColor, SFFloat indexOfRefraction ]";
const KR: &str = "fields [ SFColor reflectiveColor ]";
const ETA: &str = "fields [ SFFloat indexOfRefraction ]";

#[test]
fn reflective_colour_and_index_reach_every_kind_of_shape() {
    let l = run(&format!(
        "Material {{ specularColor 0.1 0.2 0.3 }}
         RayMaterial {{ {BOTH} reflectiveColor 0.8 0.7 0.6 indexOfRefraction 1.5 }}
         Sphere {{ }}
         Cube {{ }}
         Coordinate3 {{ point [ 0 0 0, 1 0 0, 0 1 0 ] }}
         IndexedFaceSet {{ coordIndex [ 0, 1, 2, -1 ] }}
         ShapeKit {{ }}"
    ));
    assert_eq!(l.desc.instances.len(), 4);
    for (i, (kr, eta)) in ray(&l).into_iter().enumerate() {
        assert_eq!(kr, Vec3::new(0.8, 0.7, 0.6), "instance {i}");
        assert_eq!(eta, 1.5, "instance {i}");
        // The rest of the material is untouched.
        assert_eq!(
            mat(&l, i).specular,
            Vec3::new(0.1, 0.2, 0.3),
            "instance {i}"
        );
    }
    assert!(l.warnings.is_empty(), "{:?}", l.warnings);
}

#[test]
fn the_lines_of_the_glass_benchmark_read_without_warnings() {
    // Exactly as /work/shared/bench/glass.iv writes its mirrors and its glass.
    let doc = parse(&format!(
        "Separator {{ Material {{ diffuseColor 0.1794 0.06 0.051 }} RayMaterial {{ {KR} reflectiveColor 0.8 0.8 0.8 }} Sphere {{ radius 0.4298 }} }}
         Separator {{ Material {{ diffuseColor 0.632 0.274 0.596 transparency 0.9 }} RayMaterial {{ {ETA} indexOfRefraction 1.5 }} Sphere {{ radius 0.3561 }} }}
         Separator {{ Material {{ diffuseColor 0.618 0.428 0.344 }} Sphere {{ radius 0.4298 }} }}"
    ));
    assert!(doc.warnings.is_empty(), "reader: {:?}", doc.warnings);
    let l = lower_doc(&doc);
    assert!(l.warnings.is_empty(), "lowering: {:?}", l.warnings);
    assert_eq!(
        ray(&l),
        [
            (Vec3::splat(0.8), 1.0),
            // Glass: k_r is its (default black) specular colour.
            (Vec3::ZERO, 1.5),
            (Vec3::ZERO, 1.0),
        ]
    );
    assert_eq!(mat(&l, 1).transparency, 0.9);
}

#[test]
fn unwritten_fields_fall_back_to_the_specular_colour_and_one() {
    let l = run(&format!(
        "Material {{ specularColor 0.4 0.5 0.6 }}
         Sphere {{ }}
         RayMaterial {{ {BOTH} reflectiveColor 0.9 0.9 0.9 indexOfRefraction 1.33 }}
         Sphere {{ }}
         RayMaterial {{ {ETA} indexOfRefraction 2.4 }}
         Sphere {{ }}
         RayMaterial {{ {KR} reflectiveColor 0.3 0.3 0.3 }}
         Sphere {{ }}
         RayMaterial {{ {BOTH} }}
         Sphere {{ }}
         RayMaterial {{ {ETA} indexOfRefraction 1.7 }}
         Material {{ specularColor 0 1 0 }}
         Sphere {{ }}"
    ));
    let spec = Vec3::new(0.4, 0.5, 0.6);
    assert_eq!(
        ray(&l),
        [
            // No RayMaterial: Whitted's k_r = k_s, and η = 1.
            (spec, 1.0),
            (Vec3::splat(0.9), 1.33),
            // Each RayMaterial replaces both: the earlier k_r does not survive.
            (spec, 2.4),
            (Vec3::splat(0.3), 1.0),
            // Declared but not written: both fall back.
            (spec, 1.0),
            // The fallback is the specular colour the shape sees, set after the RayMaterial.
            (Vec3::Y, 1.7),
        ]
    );
}

#[test]
fn separators_scope_a_ray_material_and_groups_leak_it() {
    let l = run(&format!(
        "Separator {{ RayMaterial {{ {BOTH} reflectiveColor 1 1 1 indexOfRefraction 1.5 }} Sphere {{ }} }}
         Sphere {{ }}
         Group {{ RayMaterial {{ {BOTH} reflectiveColor 0.5 0.5 0.5 indexOfRefraction 1.2 }} }}
         Sphere {{ }}
         TransformSeparator {{ RayMaterial {{ {ETA} indexOfRefraction 1.9 }} }}
         Sphere {{ }}
         Separator {{ RayMaterial {{ {ETA} indexOfRefraction 3 }} Separator {{ Sphere {{ }} }} }}
         Sphere {{ }}"
    ));
    assert_eq!(
        ray(&l),
        [
            (Vec3::ONE, 1.5),
            // The sibling after the Separator is untouched.
            (Vec3::ZERO, 1.0),
            // A Group leaks its RayMaterial to later siblings.
            (Vec3::splat(0.5), 1.2),
            // A TransformSeparator saves only the matrix, as for Material.
            (Vec3::ZERO, 1.9),
            // Inherited into nested Separators, and popped after.
            (Vec3::ZERO, 3.0),
            (Vec3::ZERO, 1.9),
        ]
    );
}

#[test]
fn ignored_fields_keep_the_state() {
    let l = run(&format!(
        "RayMaterial {{ {BOTH} reflectiveColor 0.2 0.2 0.2 indexOfRefraction 1.5 }}
         RayMaterial {{ {BOTH} reflectiveColor 0.9 0.9 0.9 ~ indexOfRefraction 2 ~ }}
         Sphere {{ }}"
    ));
    assert_eq!(ray(&l), [(Vec3::splat(0.2), 1.5)]);
}

#[test]
fn ray_materials_make_distinct_render_materials() {
    let l = run(&format!(
        "Sphere {{ }}
         Separator {{ RayMaterial {{ {KR} reflectiveColor 0.5 0.5 0.5 }} Sphere {{ }} }}
         Separator {{ RayMaterial {{ {ETA} indexOfRefraction 1.5 }} Sphere {{ }} }}
         Separator {{ RayMaterial {{ {ETA} indexOfRefraction 1.5 }} Sphere {{ }} }}"
    ));
    let ids: Vec<u32> = l.desc.instances.iter().map(|i| i.material.0).collect();
    assert_eq!(ids, [0, 1, 2, 2]);
    assert_eq!(l.desc.materials.len(), 3);
}

#[test]
fn bad_index_of_refraction_warns_with_the_node_and_uses_one() {
    let l = run(&format!(
        "Separator {{ DEF glass RayMaterial {{ {ETA} indexOfRefraction -1.5 }} Sphere {{ }} }}
         Separator {{ RayMaterial {{ {ETA} indexOfRefraction 0 }} Sphere {{ }} }}"
    ));
    assert_eq!(ray(&l), [(Vec3::ZERO, 1.0), (Vec3::ZERO, 1.0)]);
    assert!(
        l.warnings
            .iter()
            .any(|w| w.starts_with("RayMaterial \"glass\": indexOfRefraction -1.5")),
        "{:?}",
        l.warnings
    );
    assert!(
        l.warnings
            .iter()
            .any(|w| w.starts_with("RayMaterial: indexOfRefraction 0 ")),
        "{:?}",
        l.warnings
    );

    // NaN and infinity cannot be written in ASCII (the reader refuses them) but can come from
    // a binary file: set them in the document.
    for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        let mut doc = parse(&format!(
            "DEF glass RayMaterial {{ {ETA} indexOfRefraction 1.5 }} Sphere {{ }}"
        ));
        let node = doc
            .nodes
            .iter_mut()
            .find(|n| n.class == "RayMaterial")
            .expect("RayMaterial read");
        node.fields[0].value = Value::Float(bad);
        let l = lower_doc(&doc);
        assert_eq!(ray(&l), [(Vec3::ZERO, 1.0)], "η = {bad}");
        assert_eq!(l.warnings.len(), 1, "η = {bad}: {:?}", l.warnings);
        assert!(
            l.warnings[0].starts_with("RayMaterial \"glass\": indexOfRefraction")
                && l.warnings[0].ends_with("is not a positive finite number; 1 is used"),
            "{:?}",
            l.warnings
        );
    }
}

#[test]
fn reflective_colour_is_clamped_with_a_warning() {
    let l = run(&format!(
        "DEF mirror RayMaterial {{ {KR} reflectiveColor 1.5 -0.25 0.5 }} Sphere {{ }}
         RayMaterial {{ {KR} reflectiveColor 0.5 0.25 1 }} Sphere {{ }}"
    ));
    assert_eq!(
        ray(&l),
        [
            (Vec3::new(1.0, 0.0, 0.5), 1.0),
            (Vec3::new(0.5, 0.25, 1.0), 1.0)
        ]
    );
    // Only the first one was changed, so only it warns.
    assert_eq!(
        l.warnings,
        ["RayMaterial \"mirror\": reflectiveColor 1.5 -0.25 0.5 is outside [0, 1]; 1 0 0.5 is used"]
    );

    let mut doc = parse(&format!(
        "RayMaterial {{ {KR} reflectiveColor 0.5 0.5 0.5 }} Sphere {{ }}"
    ));
    let node = doc
        .nodes
        .iter_mut()
        .find(|n| n.class == "RayMaterial")
        .expect("RayMaterial read");
    node.fields[0].value = Value::Color([f32::NAN, 0.5, f32::INFINITY]);
    let l = lower_doc(&doc);
    assert_eq!(ray(&l), [(Vec3::new(0.0, 0.5, 1.0), 1.0)]);
    assert_eq!(l.warnings.len(), 1, "{:?}", l.warnings);
}

#[test]
fn fields_of_the_wrong_type_are_ignored_with_a_warning() {
    let l = run("Material { specularColor 0.3 0.3 0.3 }
         RayMaterial { fields [ SFFloat reflectiveColor, SFString indexOfRefraction ]
                       reflectiveColor 0.5 indexOfRefraction \"glass\" }
         Sphere { }");
    assert_eq!(ray(&l), [(Vec3::splat(0.3), 1.0)]);
    assert_eq!(l.warnings.len(), 2, "{:?}", l.warnings);
    // SFVec3f is as good as SFColor.
    let l = run(
        "RayMaterial { fields [ SFVec3f reflectiveColor ] reflectiveColor 0.5 0.5 0.5 } Sphere { }",
    );
    assert_eq!(ray(&l), [(Vec3::splat(0.5), 1.0)]);
    assert!(l.warnings.is_empty(), "{:?}", l.warnings);
}

#[test]
fn ray_material_is_not_an_unknown_node() {
    // Without RayMaterial's own kind, a node of an unknown class with no isA or alternateRep
    // is reported and ignored; this one is understood, isA or not.
    let l = run(&format!(
        "RayMaterial {{ {BOTH} reflectiveColor 0.5 0.5 0.5 indexOfRefraction 1.5 }}
         RayMaterial {{ fields [ MFString isA, SFFloat indexOfRefraction ] isA [ \"Material\" ]
                       indexOfRefraction 1.25 }}
         Sphere {{ }}"
    ));
    assert!(l.warnings.is_empty(), "{:?}", l.warnings);
    assert_eq!(ray(&l), [(Vec3::ZERO, 1.25)]);
}

/// SGI's `ivcat`, or a panic that says what to install.
fn ivcat() -> &'static str {
    let found = Command::new("ivcat")
        .arg("-h")
        .output()
        .is_ok_and(|o| o.status.code().is_some());
    if !found {
        panic!(
            "\n\n*** SGI `ivcat` not found on PATH ***\n\
             Install it with: sudo apt-get install -y inventor-clients inventor-data\n\n"
        );
    }
    "ivcat"
}

#[test]
fn ray_material_survives_the_writer_and_sgi_ivcat() {
    let doc = parse(&format!(
        "Separator {{
           DEF glass RayMaterial {{ {BOTH} reflectiveColor 0.8 0.7 0.6 indexOfRefraction 1.5 }}
           Sphere {{ }}
         }}
         RayMaterial {{ {ETA} indexOfRefraction 1.33 }}
         Cube {{ }}"
    ));
    let text = inventor::write_ascii(&doc);
    let s = String::from_utf8_lossy(&text);
    assert!(
        s.contains(
            "DEF glass RayMaterial {\n        fields [ SFColor reflectiveColor, SFFloat indexOfRefraction ]"
        ),
        "{s}"
    );
    let back = inventor::parse(&text, &Default::default())
        .unwrap_or_else(|e| panic!("written text does not read back: {e}\n{s}"));
    assert_eq!(back, doc, "{s}");
    assert!(back.warnings.is_empty(), "{:?}", back.warnings);
    assert_eq!(
        ray(&lower_doc(&back)),
        [(Vec3::new(0.8, 0.7, 0.6), 1.5), (Vec3::ZERO, 1.33)]
    );

    // SGI's reader accepts the written file (as an SoUnknownNode) and writes the node back
    // with its declarations, so the RayMaterial is still there after SGI tools.
    let dir = std::env::temp_dir().join(format!("ivray-raymaterial-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path: PathBuf = dir.join("written.iv");
    std::fs::write(&path, &text).expect("write temp file");
    let out = Command::new(ivcat())
        .arg(&path)
        .output()
        .expect("ivcat runs");
    let _ = std::fs::remove_dir_all(&dir);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "ivcat failed: {stderr}\n{s}");
    assert!(
        !stderr.to_lowercase().contains("error"),
        "ivcat complained: {stderr}"
    );
    let from_sgi = inventor::parse(&out.stdout, &Default::default()).unwrap_or_else(|e| {
        panic!(
            "ivcat's output does not read: {e}\n{}",
            String::from_utf8_lossy(&out.stdout)
        )
    });
    assert_eq!(
        ray(&lower_doc(&from_sgi)),
        [(Vec3::new(0.8, 0.7, 0.6), 1.5), (Vec3::ZERO, 1.33)],
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
}
