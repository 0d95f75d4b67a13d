//! Lowering nodes that only Coin has: kept in the document, never an error, drawn as their SGI
//! ancestor where that is what Coin does, and otherwise skipped with one warning per class.

use ivray::{lower, LowerOptions, Lowered};

fn run(src: &str) -> Lowered {
    let text = format!("#Inventor V2.1 ascii\n{src}");
    let doc = inventor::parse(text.as_bytes(), &Default::default())
        .unwrap_or_else(|e| panic!("{}", e.report()));
    lower(&doc, &LowerOptions::default()).unwrap_or_else(|e| panic!("lowering failed: {e}"))
}

/// The warnings that name `class` as a Coin node.
fn about<'a>(l: &'a Lowered, class: &str) -> Vec<&'a String> {
    let prefix = format!("{class} (a Coin node)");
    l.warnings
        .iter()
        .filter(|w| w.starts_with(&prefix))
        .collect()
}

#[test]
fn coin_only_nodes_warn_once_per_class() {
    let l = run("Separator {
        PolygonOffset { factor 2 }
        PolygonOffset { units 3 }
        TransparencyType { value SORTED_OBJECT_BLEND }
        Texture3 { images 1 1 1 3 0xff0000 }
        Texture3 { wrapR CLAMP }
        ShaderProgram { shaderObject [ FragmentShader { sourceProgram \"f.glsl\" } ] }
        CacheHint { }
        CacheHint { }
        CacheHint { }
        VRMLTransform { children [ VRMLShape { geometry VRMLBox { } } ] }
        Selection { Cube { } }
        GeoSeparator { Sphere { } }
        TrackballManip { translation 5 0 0 }
        Cone { }
    }");
    // Every Coin node the picture misses is named once, however often it occurs.
    for (class, what) in [
        ("PolygonOffset", "not drawn"),
        ("TransparencyType", "not drawn"),
        ("Texture3", "not drawn"),
        ("ShaderProgram", "not drawn"),
        ("VRMLTransform", "not drawn"),
        ("CacheHint", "no effect"),
        ("GeoSeparator", "drawn as a Separator"),
        ("TrackballManip", "its transform or light is applied"),
    ] {
        let w = about(&l, class);
        assert_eq!(w.len(), 1, "{class}: {:?}", l.warnings);
        assert!(w[0].contains(what), "{class}: {}", w[0]);
    }
    assert!(about(&l, "PolygonOffset")[0].ends_with("(2 times)"));
    assert!(about(&l, "CacheHint")[0].ends_with("(3 times)"));
    // A Selection is a Separator in Coin: drawn, no warning. The nodes inside shader and
    // VRML fields are not traversed, so they say nothing either.
    for class in ["Selection", "FragmentShader", "VRMLShape", "VRMLBox"] {
        assert!(about(&l, class).is_empty(), "{class}: {:?}", l.warnings);
    }
    // Cube (in Selection), Sphere (in GeoSeparator) and Cone, the Cone moved by the manip's
    // transform.
    assert_eq!(l.desc.instances.len(), 3);
    let cone = l.desc.instances[2].world_from_object.translation;
    assert_eq!(cone.x, 5.0);
}

#[test]
fn sgi_classes_with_coin_values_lower_without_coin_warnings() {
    // Coin's additions to SGI classes read; the lowering uses what it knows of them.
    let l = run("PickStyle { style SHAPE_ON_TOP }
        DrawStyle { linePatternScaleFactor 2 }
        Coordinate3 { point [ 0 0 0, 1 0 0, 0 1 0 ] }
        VertexProperty { texCoord3 [ 0 0 0, 1 0 0, 0 1 0 ] }
        FaceSet { numVertices 3 }");
    assert!(
        l.warnings.iter().all(|w| !w.contains("Coin node")),
        "{:?}",
        l.warnings
    );
    assert_eq!(l.desc.instances.len(), 1);
}

#[test]
fn a_file_coin_wrote_lowers() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../inventor/tests/data/coin-written.iv"
    );
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let doc = inventor::parse(&bytes, &Default::default()).unwrap();
    let l = lower(&doc, &LowerOptions::default()).unwrap();
    // The two Cubes (one in the Selection) are drawn.
    assert_eq!(l.desc.instances.len(), 2, "{:?}", l.warnings);
    for class in [
        "PolygonOffset",
        "TransparencyType",
        "Texture3",
        "ShaderProgram",
    ] {
        assert_eq!(about(&l, class).len(), 1, "{class}: {:?}", l.warnings);
    }
}
