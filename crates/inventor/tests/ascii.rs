//! Tests of the ASCII reader (spec §2) through the public API: syntax cases with exact
//! values, the bad-input catalog with the exact error each gives, the SGI samples, includes.

use inventor::ascii::parse_value_text;
use inventor::{
    parse, parse_named, read_file, schema, Document, ErrorKind, FieldType, Image, IvString,
    Location, Node, NodeId, ParseError, ReadOptions, Value, IDENTITY,
};
use std::path::{Path, PathBuf};

const MODELS: &str = "/usr/share/inventor/data/models";

fn opts() -> ReadOptions {
    ReadOptions::default()
}

/// Parses a V2.1 body.
fn doc(body: &str) -> Document {
    parse_v(21, body.as_bytes()).unwrap_or_else(|e| panic!("{}", e.report()))
}

fn parse_v(version: u32, body: &[u8]) -> Result<Document, ParseError> {
    let header: &[u8] = match version {
        10 => b"#Inventor V1.0 ascii\n",
        20 => b"#Inventor V2.0 ascii\n",
        _ => b"#Inventor V2.1 ascii\n",
    };
    parse(&[header, body].concat(), &opts())
}

/// Parses a V2.1 body that must fail.
fn err(body: &str) -> ParseError {
    err_bytes(body.as_bytes())
}

fn err_bytes(body: &[u8]) -> ParseError {
    match parse_v(21, body) {
        Ok(d) => panic!("expected an error, got {:?}", d.nodes),
        Err(e) => e,
    }
}

/// Line and column of an ASCII error (the header is line 1, so a body starts at line 2).
fn line_col(e: &ParseError) -> (usize, usize) {
    match e.location {
        Location::Text { line, column, .. } => (line, column),
        ref other => panic!("not a text location: {other:?} ({e})"),
    }
}

fn root(d: &Document, i: usize) -> &Node {
    d.node(d.roots[i])
}

fn child(n: &Node, i: usize) -> NodeId {
    n.children[i]
}

fn value<'d>(d: &'d Document, i: usize, field: &str) -> &'d Value {
    root(d, i)
        .value(field)
        .unwrap_or_else(|| panic!("no field {field}"))
}

fn s(text: &str) -> IvString {
    IvString::from(text)
}

fn models() -> PathBuf {
    let p = PathBuf::from(MODELS);
    assert!(
        p.is_dir(),
        "SAMPLE MODELS MISSING: {MODELS} is needed (Debian package inventor-data)"
    );
    p
}

// ---------------------------------------------------------------------------------------------
// Schema defaults (parse_value_text)

#[test]
fn every_schema_default_parses() {
    let mut n = 0;
    for class in schema::classes() {
        for f in &class.fields {
            let v = f.default_value();
            assert!(
                !v.is_empty() || f.ty.is_multi(),
                "{}.{} default is empty",
                class.name,
                f.name
            );
            n += 1;
        }
    }
    assert!(n > 300, "only {n} fields in the table");
}

fn default_of(class: &str, field: &str) -> &'static Value {
    schema::class(class)
        .and_then(|c| c.field(field))
        .unwrap_or_else(|| panic!("{class}.{field} not in the table"))
        .default_value()
}

#[test]
fn schema_defaults_have_the_right_values() {
    assert_eq!(
        default_of("Material", "diffuseColor"),
        &Value::MColor(vec![[0.8, 0.8, 0.8]])
    );
    assert_eq!(
        default_of("Cylinder", "parts"),
        &Value::BitMask(vec!["ALL".into()])
    );
    assert_eq!(
        default_of("DrawStyle", "linePattern"),
        &Value::Int32(0xffff)
    );
    assert_eq!(
        default_of("PackedColor", "orderedRGBA"),
        &Value::MUInt32(vec![0xccccccff])
    );
    assert_eq!(default_of("LOD", "range"), &Value::MFloat(vec![]));
    assert_eq!(
        default_of("MultipleCopy", "matrix"),
        &Value::MMatrix(vec![IDENTITY])
    );
    assert_eq!(
        default_of("MatrixTransform", "matrix"),
        &Value::Matrix(IDENTITY)
    );
    assert_eq!(
        default_of("File", "name"),
        &Value::String(s("<Undefined file>"))
    );
    assert_eq!(
        default_of("AsciiText", "string"),
        &Value::MString(vec![s("")])
    );
    assert_eq!(
        default_of("Texture2", "image"),
        &Value::Image(Image::default())
    );
    assert_eq!(
        default_of("ClipPlane", "plane"),
        &Value::Plane([1.0, 0.0, 0.0, 0.0])
    );
    assert_eq!(
        default_of("PerspectiveCamera", "heightAngle"),
        // SGI's table writes π/4 to six digits.
        &Value::Float("0.785398".parse().unwrap())
    );
    assert_eq!(default_of("FaceSet", "vertexProperty"), &Value::Node(None));
    assert_eq!(
        default_of("Separator", "renderCaching"),
        &Value::Enum("AUTO".into())
    );
    assert_eq!(default_of("ClipPlane", "on"), &Value::Bool(true));
}

#[test]
fn parse_value_text_cases() {
    let parts: Vec<(String, i32)> = vec![("SIDES".into(), 1), ("TOP".into(), 2)];
    assert_eq!(
        parse_value_text(FieldType::SFBitMask, "(SIDES | TOP)", &parts).unwrap(),
        Value::BitMask(vec!["SIDES".into(), "TOP".into()])
    );
    assert_eq!(
        parse_value_text(FieldType::SFBitMask, "(SIDES|TOP)", &parts).unwrap(),
        Value::BitMask(vec!["SIDES".into(), "TOP".into()])
    );
    assert_eq!(
        parse_value_text(FieldType::MFVec3f, "[  ]", &[]).unwrap(),
        Value::MVec3(vec![])
    );
    assert_eq!(
        parse_value_text(FieldType::SFString, "\"<Undefined file>\"", &[]).unwrap(),
        Value::String(s("<Undefined file>"))
    );
    assert_eq!(
        parse_value_text(FieldType::SFNode, "NULL", &[]).unwrap(),
        Value::Node(None)
    );
    let e = parse_value_text(FieldType::SFFloat, "1 2", &[]).unwrap_err();
    assert_eq!(
        e.kind,
        ErrorKind::Expected {
            expected: "the end of the value".into(),
            found: "`2`".into()
        }
    );
    let e = parse_value_text(FieldType::SFBitMask, "(SIDES | BOTTOM)", &parts).unwrap_err();
    assert_eq!(
        e.kind,
        ErrorKind::UnknownEnum {
            field: "value".into(),
            value: "BOTTOM".into(),
            expected: vec!["SIDES".into(), "TOP".into()]
        }
    );
}

// ---------------------------------------------------------------------------------------------
// Samples

/// The ASCII samples: files whose first bytes are an ASCII header.
fn ascii_samples() -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![models()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).expect("readable models folder") {
            let p = entry.expect("dir entry").path();
            if p.is_dir() {
                stack.push(p);
                continue;
            }
            let ext = p.extension().and_then(|e| e.to_str()).unwrap_or("");
            if ext != "iv" && ext != "env" {
                continue;
            }
            let head = std::fs::read(&p).expect("readable sample");
            let head = &head[..head.len().min(30)];
            let ascii = (head.starts_with(b"#Inventor V")
                && head.windows(5).any(|w| w == b"ascii"))
                || head.starts_with(b"#VRML");
            if ascii {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// Counts from `shared/spec/sample-files.tsv`: nodes, DEFs, USEs.
const SAMPLE_COUNTS: &[(&str, usize, usize, usize)] = &[
    ("bird.iv", 47, 0, 0),
    ("scenes/chesschairs.env", 5, 0, 0),
    ("scenes/glider.env", 5, 0, 0),
    ("scenes/stagedancers.env", 5, 0, 0),
    ("simple/10by10.iv", 3, 0, 0),
    ("simple/axis.iv", 28, 0, 0),
    ("simple/cone.iv", 2, 0, 0),
    ("simple/cube.iv", 2, 0, 0),
    ("simple/cylinder.iv", 2, 0, 0),
    ("simple/faceSet.iv", 3, 0, 0),
    ("simple/indexedFaceSet.iv", 6, 0, 0),
    ("simple/indexedTriangleMesh.iv", 8, 1, 1),
    ("simple/quadMesh.iv", 9, 1, 1),
    ("simple/sphere.iv", 2, 0, 0),
    ("simple/star.iv", 3, 0, 0),
    ("simple/tet.iv", 3, 0, 0),
    ("simple/text.iv", 35, 0, 0),
    ("simple/text3.iv", 37, 0, 0),
    ("simple/texture.iv", 21, 0, 0),
    ("simple/three.iv", 22, 3, 0),
    ("simple/tri.iv", 3, 0, 0),
    ("simple/triangleStripSet.iv", 9, 1, 1),
];

/// Node references in the graph (roots, children, node-valued fields) beyond one per node:
/// the number of USEs.
fn use_count(d: &Document) -> usize {
    let mut refs = d.roots.len();
    for n in &d.nodes {
        refs += n.children.len();
        for f in &n.fields {
            match &f.value {
                Value::Node(Some(_)) => refs += 1,
                Value::MNode(v) => refs += v.iter().flatten().count(),
                _ => {}
            }
        }
    }
    refs - d.nodes.len()
}

#[test]
fn all_ascii_samples_parse_with_the_expected_counts() {
    let samples = ascii_samples();
    let iv = samples
        .iter()
        .filter(|p| p.extension().is_some_and(|e| e == "iv"))
        .count();
    assert_eq!(iv, 19, "expected 19 ASCII .iv samples, found {samples:?}");
    assert_eq!(samples.len(), SAMPLE_COUNTS.len());
    for p in &samples {
        let d = read_file(p, &opts()).unwrap_or_else(|e| panic!("{}", e.report()));
        let rel = p.strip_prefix(MODELS).unwrap().to_str().unwrap();
        let &(_, nodes, defs, uses) = SAMPLE_COUNTS
            .iter()
            .find(|c| c.0 == rel)
            .unwrap_or_else(|| panic!("{rel} not in the count table"));
        assert_eq!(d.nodes.len(), nodes, "{rel}: nodes");
        let def_count = d.nodes.iter().filter(|n| n.def_name.is_some()).count();
        assert_eq!(def_count, defs, "{rel}: DEFs");
        assert_eq!(use_count(&d), uses, "{rel}: USEs");
        assert!(
            d.warnings.is_empty(),
            "{rel}: unexpected warnings {:?}",
            d.warnings
        );
    }
}

#[test]
fn texture_sample_values() {
    let d = read_file(&models().join("simple/texture.iv"), &opts()).unwrap();
    let sep = root(&d, 0);
    let tex = d.node(child(sep, 0));
    assert_eq!(tex.class, "Texture2");
    let Some(Value::Image(img)) = tex.value("image") else {
        panic!("no image")
    };
    assert_eq!((img.width, img.height, img.components), (4, 2, 3));
    // 0xffffff 0xff0000 0xff00 0xff 0x80 0x8080f 0x800000 0x8000, high byte first.
    assert_eq!(
        img.pixels,
        vec![
            255, 255, 255, 255, 0, 0, 0, 255, 0, 0, 0, 255, 0, 0, 0x80, 0x08, 0x08, 0x0f, 0x80, 0,
            0, 0, 0x80, 0
        ]
    );
    let cx = d.node(child(sep, 1));
    let value = cx.field("value").unwrap();
    assert!(value.ignored && value.is_default);
    assert_eq!(value.value, Value::Float(0.5));
    assert_eq!(cx.value("textureQuality"), Some(&Value::Float(0.2)));
}

#[test]
fn bird_v1_sample() {
    let d = read_file(&models().join("bird.iv"), &opts()).unwrap();
    assert_eq!(d.header().unwrap().version, 10);
    let lm = d.nodes.iter().find(|n| n.class == "LightModel").unwrap();
    assert_eq!(lm.value("model"), Some(&Value::Enum("PHONG".into())));
}

// ---------------------------------------------------------------------------------------------
// Structure: headers, top level, ids, DEF/USE

#[test]
fn headers_and_top_level() {
    for h in [
        "#Inventor V2.1 ascii",
        "#Inventor V2.0 ascii",
        "#Inventor V1.0 ascii",
        "#VRML V1.0 ascii",
        "#Inventor V2.1 ascii  trailing text",
    ] {
        let text = format!("{h}\r\nCube {{}} Sphere{{radius 2}}\r\n# end\n");
        let d = parse(text.as_bytes(), &opts()).unwrap_or_else(|e| panic!("{h}: {e}"));
        assert_eq!(d.roots.len(), 2, "{h}");
        assert_eq!(root(&d, 1).value("radius"), Some(&Value::Float(2.0)));
    }
    let d = doc("");
    assert!(d.roots.is_empty() && d.nodes.is_empty());
    let d = doc("  # only a comment");
    assert!(d.roots.is_empty());
}

#[test]
fn node_ids_are_pre_order() {
    let d = doc(
        "Separator { DEF A Cube { } IndexedFaceSet { vertexProperty VertexProperty { } } \
         Sphere { } } Cone { }",
    );
    let classes: Vec<&str> = d.nodes.iter().map(|n| n.class.as_str()).collect();
    assert_eq!(
        classes,
        [
            "Separator",
            "Cube",
            "IndexedFaceSet",
            "VertexProperty",
            "Sphere",
            "Cone"
        ]
    );
    assert_eq!(d.roots, vec![NodeId(0), NodeId(5)]);
    assert_eq!(d.nodes[0].children, vec![NodeId(1), NodeId(2), NodeId(4)]);
    assert_eq!(
        d.nodes[2].value("vertexProperty"),
        Some(&Value::Node(Some(NodeId(3))))
    );
}

#[test]
fn def_use_shares_and_redefines() {
    let d = doc(
        "Separator { DEF A+0 Cube { width 1 } USE A+0 DEF A+0 Sphere { } USE A+0 \
         DEF \"quoted name\" Cone { } USE \"quoted name\" }",
    );
    let sep = root(&d, 0);
    assert_eq!(sep.children.len(), 6);
    assert_eq!(sep.children[0], sep.children[1]);
    assert_eq!(sep.children[2], sep.children[3]);
    assert_ne!(sep.children[0], sep.children[2]);
    assert_eq!(sep.children[4], sep.children[5]);
    assert_eq!(d.nodes.len(), 4);
    let cube = d.node(sep.children[0]);
    assert_eq!(cube.def_name.as_deref(), Some("A+0"));
    assert_eq!(cube.name(), Some("A"));
    assert_eq!(
        d.node(sep.children[4]).def_name.as_deref(),
        Some("quoted name")
    );
}

#[test]
fn def_use_names_end_at_punctuation() {
    let d = doc("Separator { DEF a Cube{} Group { USE a} Group{USE a} }");
    let sep = root(&d, 0);
    let g1 = d.node(sep.children[1]);
    let g2 = d.node(sep.children[2]);
    assert_eq!(g1.children, vec![sep.children[0]]);
    assert_eq!(g2.class, "Group");
    // `USE a,` inside a group: the name ends at `,`, and the `,` is not a node.
    let e = doc_err_kind("Separator { DEF a Cube{} Group{USE a,} }");
    assert!(matches!(e, ErrorKind::Expected { .. }), "{e:?}");
}

fn doc_err_kind(body: &str) -> ErrorKind {
    err(body).kind
}

#[test]
fn v1_underscore_digit_names_do_not_name_the_node() {
    let d = parse_v(
        10,
        b"Separator { DEF _12 Cube { } USE _12 DEF _x Sphere {} }",
    )
    .unwrap();
    let sep = root(&d, 0);
    assert_eq!(sep.children[0], sep.children[1]);
    assert_eq!(d.node(sep.children[0]).def_name, None);
    assert_eq!(d.node(sep.children[2]).def_name.as_deref(), Some("_x"));
    // In 2.1 files the name is kept.
    let d = doc("DEF _12 Cube { }");
    assert_eq!(root(&d, 0).def_name.as_deref(), Some("_12"));
}

#[test]
fn self_use_is_an_error() {
    let e = err("DEF A Separator {\n  Cube { }\n  USE A\n}");
    assert_eq!(e.kind, ErrorKind::SelfUse { name: "A".into() });
    assert_eq!(line_col(&e), (4, 3));
    // Deeper: a grandchild that uses its ancestor.
    let e = err("DEF A Separator { Group { USE A } }");
    assert_eq!(e.kind, ErrorKind::SelfUse { name: "A".into() });
    // Through an SFNode field.
    let e = err("DEF V VertexProperty { } DEF S IndexedFaceSet { vertexProperty USE S }");
    assert_eq!(e.kind, ErrorKind::SelfUse { name: "S".into() });
    // After the node is closed, USE is fine.
    let d = doc("DEF A Separator { } Separator { USE A }");
    assert_eq!(root(&d, 1).children, vec![d.roots[0]]);
}

#[test]
fn undefined_use_is_an_error() {
    let e = err("Separator {\n    USE nothing\n}");
    assert_eq!(
        e.kind,
        ErrorKind::UndefinedName {
            name: "nothing".into()
        }
    );
    assert_eq!(line_col(&e), (3, 5));
    let e = err("USE");
    assert_eq!(
        e.kind,
        ErrorKind::Expected {
            expected: "a name after `USE`".into(),
            found: "end of file".into()
        }
    );
}

#[test]
fn fields_then_children_and_repeated_fields() {
    let d = doc("Separator { renderCaching ON Cube { width 2 height 3 width 4 } pickCulling OFF }");
    let sep = root(&d, 0);
    let names: Vec<&str> = sep.fields.iter().map(|f| f.name.as_str()).collect();
    assert_eq!(names, ["renderCaching", "pickCulling"]);
    let cube = d.node(sep.children[0]);
    let names: Vec<&str> = cube.fields.iter().map(|f| f.name.as_str()).collect();
    assert_eq!(names, ["width", "height"]);
    assert_eq!(cube.value("width"), Some(&Value::Float(4.0)));
    assert!(!cube.fields[0].ignored && !cube.fields[0].is_default);
}

#[test]
fn unknown_field_is_an_error_with_location() {
    let e = err("Separator {\n  Cube { widht 2 }\n}");
    assert_eq!(
        e.kind,
        ErrorKind::UnknownField {
            class: "Cube".into(),
            field: "widht".into()
        }
    );
    assert_eq!(line_col(&e), (3, 10));
    // In a group an unknown name starts a child, which then lacks its `{`.
    let e = err("Separator { renderCachin ON }");
    assert_eq!(
        e.kind,
        ErrorKind::Expected {
            expected: "`{` after class name `renderCachin`".into(),
            found: "`ON`".into()
        }
    );
    let e = err("Cube width 2");
    assert_eq!(
        e.kind,
        ErrorKind::Expected {
            expected: "`{` after class name `Cube`".into(),
            found: "`width`".into()
        }
    );
    assert_eq!(line_col(&e), (2, 6));
    let e = err("Cube { 5 }");
    assert_eq!(
        e.kind,
        ErrorKind::Expected {
            expected: "a field name of `Cube` or `}`".into(),
            found: "`5`".into()
        }
    );
}

// ---------------------------------------------------------------------------------------------
// Field values

#[test]
fn integers_are_lenient() {
    let d = doc(
        "IndexedFaceSet { coordIndex [ 10, 010, 0x1F, +5, -0x2, -7, 0, 0xffffffff, -2147483648 ] }",
    );
    assert_eq!(
        value(&d, 0, "coordIndex"),
        &Value::MInt32(vec![10, 8, 31, 5, -2, -7, 0, -1, i32::MIN])
    );
    let d = doc("PackedColor { orderedRGBA [ 0xff0000ff 0xffffffff 255 ] }");
    assert_eq!(
        value(&d, 0, "orderedRGBA"),
        &Value::MUInt32(vec![0xff0000ff, 0xffffffff, 255])
    );
    // Shorts truncate like a C cast.
    let d = doc("Array { numElements1 70000 numElements2 -1 } DrawStyle { linePattern 0x1ffff }");
    assert_eq!(value(&d, 0, "numElements1"), &Value::Int32(4464));
    assert_eq!(value(&d, 0, "numElements2"), &Value::Int32(-1));
    assert_eq!(value(&d, 1, "linePattern"), &Value::Int32(0xffff));
}

#[test]
fn bad_integers() {
    let cases: &[(&str, &str, &str)] = &[
        (
            "PointSet { numPoints 0x100000000 }",
            "0x100000000",
            "a 32-bit integer",
        ),
        (
            "PointSet { numPoints -2147483649 }",
            "-2147483649",
            "a 32-bit integer",
        ),
        ("PointSet { numPoints 09 }", "09", "a 32-bit integer"),
        ("PointSet { numPoints 1.5 }", "1.5", "a 32-bit integer"),
        (
            "PackedColor { orderedRGBA -1 }",
            "-1",
            "an unsigned 32-bit integer",
        ),
    ];
    for &(body, text, expected) in cases {
        let e = err(body);
        assert_eq!(
            e.kind,
            ErrorKind::BadNumber {
                text: text.into(),
                expected: expected.into()
            },
            "{body}"
        );
    }
}

#[test]
fn reals_are_lenient() {
    let d = doc("Coordinate3 { point [ .5 5. -1e2, +2 1E-1 -.25, 0 007 3.5e+1 ] }");
    assert_eq!(
        value(&d, 0, "point"),
        &Value::MVec3(vec![
            [0.5, 5.0, -100.0],
            [2.0, 0.1, -0.25],
            [0.0, 7.0, 35.0]
        ])
    );
    // Long mantissas and large exponents go through the slow, correctly rounded path.
    let d = doc("Cube { width 3.14159265358979323846 height 1e30 depth 1.17549435e-38 }");
    assert_eq!(value(&d, 0, "width"), &Value::Float(std::f32::consts::PI));
    assert_eq!(value(&d, 0, "height"), &Value::Float(1e30));
    assert_eq!(value(&d, 0, "depth"), &Value::Float(f32::MIN_POSITIVE));
    let d = doc("Cube { width 0.1 height 123.456 depth 16777216 }");
    assert_eq!(value(&d, 0, "width"), &Value::Float(0.1));
    assert_eq!(value(&d, 0, "height"), &Value::Float(123.456));
    assert_eq!(value(&d, 0, "depth"), &Value::Float(16777216.0));
}

#[test]
fn non_finite_and_malformed_reals_are_bad_numbers() {
    for tok in [
        "nan", "NaN", "inf", "-inf", "Infinity", "0x1p3", "1e50", "1.2.3", "1e", "-", ".",
    ] {
        let e = err(&format!("Cube {{\n  width {tok}\n}}"));
        assert_eq!(
            e.kind,
            ErrorKind::BadNumber {
                text: tok.into(),
                expected: "a finite number".into()
            },
            "{tok}"
        );
        assert_eq!(line_col(&e), (3, 9), "{tok}");
    }
    let e = err("Cube { width }");
    assert_eq!(
        e.kind,
        ErrorKind::Expected {
            expected: "a finite number".into(),
            found: "`}`".into()
        }
    );
    // Underflow is no error: it rounds to zero.
    let d = doc("Cube { width 1e-999999 }");
    assert_eq!(value(&d, 0, "width"), &Value::Float(0.0));
}

#[test]
fn every_sf_type_via_extension_fields() {
    let d = doc(
        "Thing { fields [ SFBool b, SFInt32 i, SFLong l, SFShort sh, SFUShort us, SFUInt32 u, \
         SFULong ul, SFFloat f, SFTime t, SFVec2f v2, SFVec3f v3, SFVec4f v4, SFColor c, \
         SFRotation r, SFPlane p, SFMatrix m, SFEnum e, SFBitMask bm, SFString s, SFName n, \
         SFImage img, SFNode node, SFPath path, SFEngine eng, SFTrigger trig ]
         b TRUE i -3 l 4 sh -5 us 65535 u 0xffffffff ul 7 f 1.5 t 1234567890.25 v2 1 2 \
         v3 1 2 3 v4 1 2 3 4 c 0.1 0.2 0.3 r 0 1 0  2.5 p 0 0 1 5 \
         m 1 0 0 0 0 1 0 0 0 0 1 0 4 5 6 1 e ANY bm ( A | B ) s \"str\" n bare \
         img 1 1 2 0xabcd node Cube { } path NULL eng NULL trig }",
    );
    let t = root(&d, 0);
    assert_eq!(t.class, "Thing");
    let ext = t.extension.as_ref().unwrap();
    assert_eq!(ext.declarations.len(), 25);
    assert!(!ext.is_engine);
    let expect: Vec<(&str, Value)> = vec![
        ("b", Value::Bool(true)),
        ("i", Value::Int32(-3)),
        ("l", Value::Int32(4)),
        ("sh", Value::Int32(-5)),
        ("us", Value::Int32(65535)),
        ("u", Value::UInt32(u32::MAX)),
        ("ul", Value::UInt32(7)),
        ("f", Value::Float(1.5)),
        ("t", Value::Time(1234567890.25)),
        ("v2", Value::Vec2([1.0, 2.0])),
        ("v3", Value::Vec3([1.0, 2.0, 3.0])),
        ("v4", Value::Vec4([1.0, 2.0, 3.0, 4.0])),
        ("c", Value::Color([0.1, 0.2, 0.3])),
        ("r", Value::Rotation([0.0, 1.0, 0.0, 2.5])),
        ("p", Value::Plane([0.0, 0.0, 1.0, 5.0])),
        (
            "m",
            Value::Matrix([
                1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 4.0, 5.0, 6.0, 1.0,
            ]),
        ),
        ("e", Value::Enum("ANY".into())),
        ("bm", Value::BitMask(vec!["A".into(), "B".into()])),
        ("s", Value::String(s("str"))),
        ("n", Value::Name(s("bare"))),
        (
            "img",
            Value::Image(Image {
                width: 1,
                height: 1,
                components: 2,
                pixels: vec![0xab, 0xcd],
            }),
        ),
        ("node", Value::Node(Some(NodeId(1)))),
        ("path", Value::Node(None)),
        ("eng", Value::Node(None)),
        ("trig", Value::Trigger),
    ];
    assert_eq!(t.fields.len(), expect.len());
    for (name, v) in expect {
        assert_eq!(t.value(name), Some(&v), "{name}");
    }
    assert_eq!(d.node(NodeId(1)).class, "Cube");
}

#[test]
fn every_mf_type_via_extension_fields() {
    let d = doc(
        "DEF Q Sphere { } Thing { fields [ MFBool b, MFInt32 i, MFShort sh, MFUShort us, \
         MFUInt32 u, MFFloat f, MFTime t, MFVec2f v2, MFVec3f v3, MFVec4f v4, MFColor c, \
         MFRotation r, MFPlane p, MFMatrix m, MFEnum e, MFBitMask bm, MFString s, MFName n, \
         MFNode nodes, MFLong l, MFULong ul ]
         b [ TRUE, 0, 1 FALSE ] i [ 1 2, 3, ] sh [ 70000 ] us -1 u [ ] f [1,2,3] t 0.5 \
         v2 [ 1 2, 3 4 ] v3 [ 1 2 3 ] v4 [ 1 2 3 4 ] c [ 1 0 0 ] r [ 0 0 1 0, 1 0 0 1 ] \
         p [ 0 1 0 2 ] m [ 1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1 ] e [ X, Y ] bm [ A, ( B | C ) ] \
         s [ \"a\", \"b c\" ] n [ x y ] nodes [ Cube { }, NULL, USE Q ] l -1 ul [ 1 2 ] }",
    );
    let t = root(&d, 1);
    let expect: Vec<(&str, Value)> = vec![
        ("b", Value::MBool(vec![true, false, true, false])),
        ("i", Value::MInt32(vec![1, 2, 3])),
        ("sh", Value::MInt32(vec![4464])),
        ("us", Value::MInt32(vec![65535])),
        ("u", Value::MUInt32(vec![])),
        ("f", Value::MFloat(vec![1.0, 2.0, 3.0])),
        ("t", Value::MTime(vec![0.5])),
        ("v2", Value::MVec2(vec![[1.0, 2.0], [3.0, 4.0]])),
        ("v3", Value::MVec3(vec![[1.0, 2.0, 3.0]])),
        ("v4", Value::MVec4(vec![[1.0, 2.0, 3.0, 4.0]])),
        ("c", Value::MColor(vec![[1.0, 0.0, 0.0]])),
        (
            "r",
            Value::MRotation(vec![[0.0, 0.0, 1.0, 0.0], [1.0, 0.0, 0.0, 1.0]]),
        ),
        ("p", Value::MPlane(vec![[0.0, 1.0, 0.0, 2.0]])),
        ("m", Value::MMatrix(vec![IDENTITY])),
        ("e", Value::MEnum(vec!["X".into(), "Y".into()])),
        (
            "bm",
            Value::MBitMask(vec![vec!["A".into()], vec!["B".into(), "C".into()]]),
        ),
        ("s", Value::MString(vec![s("a"), s("b c")])),
        ("n", Value::MName(vec![s("x"), s("y")])),
        (
            "nodes",
            Value::MNode(vec![Some(NodeId(2)), None, Some(NodeId(0))]),
        ),
        ("l", Value::MInt32(vec![-1])),
        ("ul", Value::MUInt32(vec![1, 2])),
    ];
    assert_eq!(t.fields.len(), expect.len());
    for (name, v) in expect {
        assert_eq!(t.value(name), Some(&v), "{name}");
    }
}

#[test]
fn mf_values() {
    let d = doc("Coordinate3 { point 1 2 3 } Coordinate3 { point [ ] } \
         Coordinate3 { point [ 1 2 3, 4 5 6, ] } Coordinate3 { point [ 1 2 3 4 5 6 ] } \
         Coordinate3 { point [1 2 3,4 5 6] }");
    assert_eq!(value(&d, 0, "point"), &Value::MVec3(vec![[1.0, 2.0, 3.0]]));
    assert_eq!(value(&d, 1, "point"), &Value::MVec3(vec![]));
    for i in 2..5 {
        assert_eq!(
            value(&d, i, "point"),
            &Value::MVec3(vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]),
            "{i}"
        );
    }
    let e = err("Coordinate3 {\n point [ 1 2 3, 4 5 }");
    assert_eq!(
        e.kind,
        ErrorKind::Expected {
            expected: "a finite number".into(),
            found: "`}`".into()
        }
    );
    let e = err("Coordinate3 { point [ 1 2 3");
    assert!(
        matches!(&e.kind, ErrorKind::Expected { expected, found }
            if expected.starts_with("`]` closing the values of field `point`") && found == "end of file"),
        "{:?}",
        e.kind
    );
}

#[test]
fn mf_node_values() {
    let d = doc(
        "Thing { fields [ MFNode kids, SFNode one ] kids [ Cube { }, NULL, DEF Q Sphere { } USE Q ] \
         one NULL }",
    );
    assert_eq!(
        value(&d, 0, "kids"),
        &Value::MNode(vec![
            Some(NodeId(1)),
            None,
            Some(NodeId(2)),
            Some(NodeId(2))
        ])
    );
    assert_eq!(value(&d, 0, "one"), &Value::Node(None));
    let d = doc("Thing { fields [ MFNode kids ] kids Cube { } }");
    assert_eq!(value(&d, 0, "kids"), &Value::MNode(vec![Some(NodeId(1))]));
}

#[test]
fn bools() {
    let d =
        doc("ClipPlane { on FALSE } ClipPlane { on 1 } ClipPlane { on 0 } ClipPlane { on TRUE }");
    let got: Vec<&Value> = (0..4).map(|i| value(&d, i, "on")).collect();
    assert_eq!(
        got,
        [
            &Value::Bool(false),
            &Value::Bool(true),
            &Value::Bool(false),
            &Value::Bool(true)
        ]
    );
    for bad in ["2", "true", "yes"] {
        let e = err(&format!("ClipPlane {{ on {bad} }}"));
        assert_eq!(
            e.kind,
            ErrorKind::Expected {
                expected: "TRUE, FALSE, 0 or 1".into(),
                found: format!("`{bad}`")
            }
        );
    }
}

#[test]
fn enums_and_bitmasks() {
    let d = doc(
        "MaterialBinding { value PER_FACE } Cylinder { parts ( SIDES|TOP ) } \
         Cone { parts BOTTOM } Cylinder { parts (SIDES) }",
    );
    assert_eq!(value(&d, 0, "value"), &Value::Enum("PER_FACE".into()));
    assert_eq!(
        value(&d, 1, "parts"),
        &Value::BitMask(vec!["SIDES".into(), "TOP".into()])
    );
    assert_eq!(
        value(&d, 2, "parts"),
        &Value::BitMask(vec!["BOTTOM".into()])
    );
    assert_eq!(value(&d, 3, "parts"), &Value::BitMask(vec!["SIDES".into()]));
    // Built-in class, field and enum names are borrowed from the class table, not copied.
    for n in &d.nodes {
        assert!(n.class.is_static(), "{}", n.class);
        for f in &n.fields {
            assert!(f.name.is_static(), "{}", f.name);
            match &f.value {
                Value::Enum(e) => assert!(e.is_static(), "{e}"),
                Value::BitMask(b) => assert!(b.iter().all(|e| e.is_static()), "{b:?}"),
                v => panic!("{v:?}"),
            }
        }
    }

    let e = err("Separator {\n  DrawStyle { style DOTTED }\n}");
    assert_eq!(
        e.kind,
        ErrorKind::UnknownEnum {
            field: "style".into(),
            value: "DOTTED".into(),
            expected: vec![
                "FILLED".into(),
                "LINES".into(),
                "POINTS".into(),
                "INVISIBLE".into()
            ]
        }
    );
    assert_eq!(line_col(&e), (3, 21));
    let e = err("Cylinder { parts ( SIDES | LID ) }");
    assert!(
        matches!(&e.kind, ErrorKind::UnknownEnum { field, value, .. } if field == "parts" && value == "LID"),
        "{:?}",
        e.kind
    );
    let e = err("Cylinder { parts ( SIDES TOP ) }");
    assert_eq!(
        e.kind,
        ErrorKind::Expected {
            expected: "`|` or `)` in the value of field `parts`".into(),
            found: "`TOP`".into()
        }
    );
    let e = err("MaterialBinding { value \"PER_FACE\" }");
    assert!(matches!(e.kind, ErrorKind::Expected { .. }), "{:?}", e.kind);
}

#[test]
fn images() {
    let d = doc(
        "Texture2 { image 2 1 1 0xff 12 } Texture2 { image 1 1 4 0x11223344 } \
         Texture2 { image 0 0 0 }",
    );
    let img = |i: usize| match value(&d, i, "image") {
        Value::Image(img) => img.clone(),
        v => panic!("{v:?}"),
    };
    assert_eq!(img(0).pixels, vec![0xff, 12]);
    assert_eq!(img(1).pixels, vec![0x11, 0x22, 0x33, 0x44]);
    assert_eq!(img(2), Image::default());
    let _ = img;
}

#[test]
fn image_count_bombs_are_errors_not_allocations() {
    let e = err("Texture2 {\n  image 100000 100000 4 0xff }");
    assert!(
        matches!(
            e.kind,
            ErrorKind::CountTooLarge {
                count: 10_000_000_000,
                ..
            }
        ),
        "{:?}",
        e.kind
    );
    assert_eq!(line_col(&e), (3, 9));
    let e = err("Texture2 { image 4294967295 4294967295 4 }");
    assert!(
        matches!(e.kind, ErrorKind::CountTooLarge { .. }),
        "{:?}",
        e.kind
    );
    let e = err("Texture2 { image 1 1 5 0 }");
    assert_eq!(
        e.kind,
        ErrorKind::BadNumber {
            text: "5".into(),
            expected: "an image component count from 0 to 4".into()
        }
    );
    let e = err("Texture2 { image -1 1 1 0 }");
    assert!(
        matches!(e.kind, ErrorKind::BadNumber { .. }),
        "{:?}",
        e.kind
    );
}

#[test]
fn strings() {
    let d = doc(
        "Info { string \"a \\\"quoted\\\" \\\\ word\nsecond # not a comment\" } \
         Label { label unquoted } Info { string \"\" } AsciiText { string [ \"x\", y, \"z w\" ] }",
    );
    assert_eq!(
        value(&d, 0, "string"),
        &Value::String(s("a \"quoted\" \\\\ word\nsecond # not a comment"))
    );
    assert_eq!(value(&d, 1, "label"), &Value::Name(s("unquoted")));
    assert_eq!(value(&d, 2, "string"), &Value::String(s("")));
    assert_eq!(
        value(&d, 3, "string"),
        &Value::MString(vec![s("x"), s("y"), s("z w")])
    );
    let e = err("Info {\n string \"never closed }\n");
    assert_eq!(
        e.kind,
        ErrorKind::Expected {
            expected: "`\"` closing the string that starts at 3:9".into(),
            found: "end of file".into()
        }
    );
}

#[test]
fn non_utf8_strings_are_kept_as_bytes() {
    let mut body = b"Info { string \"caf".to_vec();
    body.extend_from_slice(&[0xe9, 0xff]);
    body.extend_from_slice(b"\" } Label { label na\xefve }");
    let d = parse_v(21, &body).unwrap();
    assert_eq!(
        value(&d, 0, "string"),
        &Value::String(IvString(b"caf\xe9\xff".to_vec()))
    );
    assert_eq!(
        value(&d, 1, "label"),
        &Value::Name(IvString(b"na\xefve".to_vec()))
    );
}

#[test]
fn comments_and_whitespace_everywhere() {
    let d = doc(
        "# top\rSeparator # after class\n{ # after brace\n Coordinate3 { point [ # in list\n \
         1 2 3, # between values\n 4 5 6 ] # after list\n } Material { diffuseColor 1 # mid \
         value\n 0 0 }\r\n}# tail",
    );
    let sep = root(&d, 0);
    let c = d.node(sep.children[0]);
    assert_eq!(
        c.value("point"),
        Some(&Value::MVec3(vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]))
    );
    let m = d.node(sep.children[1]);
    assert_eq!(
        m.value("diffuseColor"),
        Some(&Value::MColor(vec![[1.0, 0.0, 0.0]]))
    );
}

#[test]
fn ignore_flag() {
    let d = doc("Material { diffuseColor 1 0 0 ~ shininess ~ transparency [ 0.5 ] }");
    let m = root(&d, 0);
    let dc = m.field("diffuseColor").unwrap();
    assert!(dc.ignored && !dc.is_default);
    assert_eq!(dc.value, Value::MColor(vec![[1.0, 0.0, 0.0]]));
    let sh = m.field("shininess").unwrap();
    assert!(sh.ignored && sh.is_default);
    assert_eq!(sh.value, Value::MFloat(vec![0.2]));
    let tr = m.field("transparency").unwrap();
    assert!(!tr.ignored && !tr.is_default);
    assert!(d.warnings.is_empty());
}

// ---------------------------------------------------------------------------------------------
// Connections and engines

#[test]
fn connections_to_nodes() {
    let d = doc("Separator { DEF T Transform { translation 1 2 3 } \
         Transform { translation 0 0 0 = USE T.translation rotation ~ = USE T . rotation \
         scaleFactor = DEF S Scale { } .scaleFactor center 1 1 1 ~ = USE T.center } }");
    let t2 = d.node(root(&d, 0).children[1]);
    let tr = t2.field("translation").unwrap();
    assert_eq!(tr.value, Value::Vec3([0.0, 0.0, 0.0]));
    let c = tr.connection.as_ref().unwrap();
    assert_eq!((c.source, c.output.as_str()), (NodeId(1), "translation"));
    let rot = t2.field("rotation").unwrap();
    assert!(rot.ignored && rot.is_default);
    assert_eq!(rot.connection.as_ref().unwrap().output, "rotation");
    let sf = t2.field("scaleFactor").unwrap();
    assert!(sf.is_default && !sf.ignored);
    assert_eq!(sf.value, Value::Vec3([1.0, 1.0, 1.0]));
    let src = sf.connection.as_ref().unwrap().source;
    assert_eq!(d.node(src).class, "Scale");
    assert_eq!(src, NodeId(3), "connection sources get ids in file order");
    let center = t2.field("center").unwrap();
    assert!(center.ignored && !center.is_default);
    assert_eq!(center.value, Value::Vec3([1.0, 1.0, 1.0]));
    let conn_warnings = d
        .warnings
        .iter()
        .filter(|w| w.message.contains("parsed, not evaluated"))
        .count();
    assert_eq!(conn_warnings, 4);
    assert_eq!(d.warnings[0].location, "<input>:2:83");
}

#[test]
fn connection_from_a_sibling_field_is_not_a_cycle() {
    let d = doc("DEF T Transform { translation 0 0 0 center 0 0 0 = USE T.translation }");
    let c = root(&d, 0)
        .field("center")
        .unwrap()
        .connection
        .clone()
        .unwrap();
    assert_eq!(c.source, d.roots[0]);
}

#[test]
fn declared_engines_and_unknown_engines() {
    let d = doc(
        "Transform { rotation = DEF E Calculator { inputs [ SFFloat a, MFFloat b ] \
         outputs [ SFRotation oRot ] a 0.5 } . oRot \
         translation = ElapsedTime { timeIn 0 } .timeOut }",
    );
    let t = root(&d, 0);
    let rot = t.field("rotation").unwrap();
    let e = d.node(rot.connection.as_ref().unwrap().source);
    assert_eq!(e.class, "Calculator");
    assert_eq!(e.def_name.as_deref(), Some("E"));
    let ext = e.extension.as_ref().unwrap();
    assert!(ext.is_engine);
    assert_eq!(
        ext.declarations,
        vec![
            (FieldType::SFFloat, "a".to_string()),
            (FieldType::MFFloat, "b".to_string())
        ]
    );
    assert_eq!(
        ext.outputs,
        vec![(FieldType::SFRotation, "oRot".to_string())]
    );
    assert_eq!(e.value("a"), Some(&Value::Float(0.5)));
    let tr = t.field("translation").unwrap();
    assert!(tr.connection.is_none());
    assert!(tr.is_default);
    assert_eq!(d.nodes.len(), 2, "the undeclared engine makes no node");
    assert!(d
        .warnings
        .iter()
        .any(|w| w.message.contains("`ElapsedTime`")));
    assert!(d.warnings.iter().any(|w| w.message.contains("dropped")));
}

#[test]
fn bad_connections() {
    let e = err("Transform { translation = USE T.translation }");
    assert_eq!(e.kind, ErrorKind::UndefinedName { name: "T".into() });
    let e = err("DEF T Transform { } Transform { translation = USE T }");
    assert_eq!(
        e.kind,
        ErrorKind::Expected {
            expected: "`.` and an output name after the connection source".into(),
            found: "`}`".into()
        }
    );
    let e = err("DEF T Transform { } Transform { translation = USE T. }");
    assert_eq!(
        e.kind,
        ErrorKind::Expected {
            expected: "a field or output name after `.`".into(),
            found: "`}`".into()
        }
    );
}

// ---------------------------------------------------------------------------------------------
// Extension and unknown nodes

#[test]
fn extension_nodes() {
    let d = doc(
        "Separator { DEF X MyCone { fields [ SFFloat radius, MFString isA, SFNode alternateRep ] \
         isA [ \"Cone\" ] radius 2 alternateRep Cone { } Cube { } } USE X }",
    );
    let sep = root(&d, 0);
    assert_eq!(sep.children[0], sep.children[1]);
    let x = d.node(sep.children[0]);
    assert_eq!(x.class, "MyCone");
    let ext = x.extension.as_ref().unwrap();
    assert_eq!(ext.declarations.len(), 3);
    let names: Vec<&str> = x.fields.iter().map(|f| f.name.as_str()).collect();
    assert_eq!(names, ["isA", "radius", "alternateRep"]);
    assert_eq!(x.value("isA"), Some(&Value::MString(vec![s("Cone")])));
    assert_eq!(x.value("alternateRep"), Some(&Value::Node(Some(NodeId(2)))));
    assert_eq!(x.children, vec![NodeId(3)]);
    assert_eq!(d.node(NodeId(3)).class, "Cube");
    // A field of an extension node that is not declared starts its hidden children.
    let e = err("MyCone { fields [ SFFloat radius ] height 2 }");
    assert_eq!(
        e.kind,
        ErrorKind::Expected {
            expected: "`{` after class name `height`".into(),
            found: "`2`".into()
        }
    );
    let e = err("MyCone { fields [ SFWhatever radius ] }");
    assert_eq!(
        e.kind,
        ErrorKind::Expected {
            expected: "a field type such as `SFFloat` or `MFVec3f`, or `]`".into(),
            found: "`SFWhatever`".into()
        }
    );
}

#[test]
fn builtin_with_field_declarations() {
    let d = doc("Cube { fields [ SFFloat width, SFFloat height ] width 2 }");
    let c = root(&d, 0);
    assert!(c.extension.is_none());
    assert_eq!(c.value("width"), Some(&Value::Float(2.0)));
    assert!(d.warnings.is_empty());
    // A declared field the class lacks is read by its type and dropped with a warning.
    let d = doc("Cube { fields [ SFFloat width, MFVec3f extra ] extra [ 1 2 3 ] width 2 }");
    let c = root(&d, 0);
    assert_eq!(c.fields.len(), 1);
    assert_eq!(d.warnings.len(), 1);
}

#[test]
fn unknown_classes_are_skipped_with_a_warning() {
    let d = doc(
        "Separator {\n  Cube { }\n  DEF W Wibble { a { b } \"}\" # }\n c }\n  Sphere { }\n  USE W\n}",
    );
    let sep = root(&d, 0);
    let classes: Vec<&str> = sep
        .children
        .iter()
        .map(|&c| d.node(c).class.as_str())
        .collect();
    assert_eq!(classes, ["Cube", "Sphere"]);
    assert_eq!(d.nodes.len(), 3);
    assert_eq!(d.warnings.len(), 2, "{:?}", d.warnings);
    assert!(d.warnings[0].message.contains("`Wibble`"));
    assert_eq!(d.warnings[0].location, "<input>:4:3");
    // A skipped node in an SFNode field is NULL; at the top level it is left out.
    let d = doc("Wibble { } IndexedFaceSet { vertexProperty Wobble { x } }");
    assert_eq!(d.roots.len(), 1);
    assert_eq!(
        root(&d, 0).value("vertexProperty"),
        Some(&Value::Node(None))
    );
    // Abstract classes cannot be instantiated either.
    let d = doc("Shape { }");
    assert!(d.roots.is_empty());
    let e = err("Wibble { { }");
    assert!(
        matches!(&e.kind, ErrorKind::Expected { found, .. } if found == "end of file"),
        "{:?}",
        e.kind
    );
}

// ---------------------------------------------------------------------------------------------
// V1.0 upgrades

#[test]
fn v1_shape_hints() {
    let d = parse_v(
        10,
        b"ShapeHints { hints ( SOLID | ORDERED | CONVEX ) creaseAngle 0.5 } \
          ShapeHints { hints SURFACE } ShapeHints { creaseAngle 1 }",
    )
    .unwrap();
    let names = |i: usize| -> Vec<(inventor::Name, Value)> {
        root(&d, i)
            .fields
            .iter()
            .map(|f| (f.name.clone(), f.value.clone()))
            .collect()
    };
    let e = |v: &str| Value::Enum(v.into());
    assert_eq!(
        names(0),
        vec![
            ("vertexOrdering".into(), e("COUNTERCLOCKWISE")),
            ("shapeType".into(), e("SOLID")),
            ("faceType".into(), e("CONVEX")),
            ("creaseAngle".into(), Value::Float(0.5)),
        ]
    );
    assert_eq!(
        names(1),
        vec![
            ("vertexOrdering".into(), e("UNKNOWN_ORDERING")),
            ("shapeType".into(), e("UNKNOWN_SHAPE_TYPE")),
            ("faceType".into(), e("UNKNOWN_FACE_TYPE")),
        ]
    );
    assert_eq!(names(2), vec![("creaseAngle".into(), Value::Float(1.0))]);
    // In 2.1 files `hints` is no field.
    let e = err("ShapeHints { hints SOLID }");
    assert!(matches!(e.kind, ErrorKind::UnknownField { .. }));
}

#[test]
fn v1_packed_color_light_model_material() {
    let d = parse_v(
        10,
        b"PackedColor { rgba [ 0xff0000cc, 0x11223344 ] } LightModel { model DEPTH } \
          LightModel { model BASE_COLOR } Material { shininess 0 } Material { }",
    )
    .unwrap();
    let pc = root(&d, 0);
    assert_eq!(pc.fields.len(), 1);
    assert_eq!(
        pc.value("orderedRGBA"),
        Some(&Value::MUInt32(vec![0xcc0000ff, 0x44332211]))
    );
    let env = root(&d, 1);
    assert_eq!(env.class, "Environment");
    let fields: Vec<(&str, &Value)> = env
        .fields
        .iter()
        .map(|f| (f.name.as_str(), &f.value))
        .collect();
    assert_eq!(
        fields,
        vec![
            ("fogType", &Value::Enum("HAZE".into())),
            ("fogColor", &Value::Color([0.0, 0.0, 0.0]))
        ]
    );
    assert_eq!(root(&d, 2).class, "LightModel");
    assert_eq!(value(&d, 3, "shininess"), &Value::MFloat(vec![0.0]));
    assert!(root(&d, 4).fields.is_empty());
    // DEPTH is V1-only.
    let e = err("LightModel { model DEPTH }");
    assert!(matches!(e.kind, ErrorKind::UnknownEnum { .. }));
}

#[test]
fn v1_only_fields_are_dropped_with_a_warning() {
    let d = parse_v(
        10,
        b"Separator { Texture2 { filename \"a.rgb\" minFilter NEAREST magFilter [ 1 2 ] wrapS CLAMP } \
          Cube { oldField 1 2 3 width 2 } }",
    )
    .unwrap();
    let sep = root(&d, 0);
    let tex = d.node(sep.children[0]);
    let names: Vec<&str> = tex.fields.iter().map(|f| f.name.as_str()).collect();
    assert_eq!(names, ["filename", "wrapS"]);
    let cube = d.node(sep.children[1]);
    assert_eq!(cube.value("width"), Some(&Value::Float(2.0)));
    assert_eq!(d.warnings.len(), 3, "{:?}", d.warnings);
    assert!(d.warnings[0].message.contains("minFilter"));
}

// ---------------------------------------------------------------------------------------------
// File includes

/// A fresh scratch folder under the system temp folder.
fn scratch(tag: &str) -> PathBuf {
    use std::sync::atomic::{AtomicUsize, Ordering};
    static N: AtomicUsize = AtomicUsize::new(0);
    let dir = std::env::temp_dir().join(format!(
        "inventor-ascii-{tag}-{}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch folder");
    dir
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    if let Some(parent) = p.parent() {
        std::fs::create_dir_all(parent).unwrap();
    }
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn file_include() {
    let dir = scratch("include");
    write(
        &dir,
        "parts/leg.iv",
        "#Inventor V2.1 ascii\nDEF A Cube { width 5 } Sphere { }\n",
    );
    let main = write(
        &dir,
        "main.iv",
        "#Inventor V2.1 ascii\nSeparator { DEF A Cone { } File { name \"parts/leg.iv\" } USE A }\n",
    );
    let d = read_file(&main, &opts()).unwrap_or_else(|e| panic!("{}", e.report()));
    let sep = root(&d, 0);
    let file = d.node(sep.children[1]);
    assert_eq!(file.class, "File");
    let inc: Vec<&str> = file
        .children
        .iter()
        .map(|&c| d.node(c).class.as_str())
        .collect();
    assert_eq!(inc, ["Cube", "Sphere"]);
    // Each file has its own dictionary: the include's `DEF A` does not replace ours.
    assert_eq!(d.node(sep.children[2]).class, "Cone");
    assert_eq!(d.sources.len(), 2);
    // Includes are off: no children.
    let o = ReadOptions {
        resolve_includes: false,
        ..opts()
    };
    let d = read_file(&main, &o).unwrap();
    assert!(d.node(root(&d, 0).children[1]).children.is_empty());
    // A File without a name includes nothing.
    let d = parse_named(b"#Inventor V2.1 ascii\nFile { }", Some(&main), &opts()).unwrap();
    assert!(root(&d, 0).children.is_empty() && d.warnings.is_empty());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn file_include_cycle() {
    let dir = scratch("cycle");
    write(
        &dir,
        "b.iv",
        "#Inventor V2.1 ascii\nGroup { File { name \"a.iv\" } }\n",
    );
    let a = write(
        &dir,
        "a.iv",
        "#Inventor V2.1 ascii\nSeparator {\n  File { name \"b.iv\" }\n}\n",
    );
    let e = read_file(&a, &opts()).unwrap_err();
    match &e.kind {
        ErrorKind::IncludeCycle { chain } => {
            let names: Vec<_> = chain
                .iter()
                .map(|p| p.file_name().unwrap().to_str().unwrap().to_string())
                .collect();
            assert_eq!(names, ["a.iv", "b.iv", "a.iv"]);
        }
        k => panic!("{k:?}"),
    }
    // The error is at b.iv's File node, which is included from a.iv.
    assert_eq!(line_col(&e), (2, 9));
    assert_eq!(e.path.as_deref(), Some(dir.join("b.iv").as_path()));
    assert_eq!(e.included_from.len(), 1);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Cycles are found by canonical path, through a symlinked file and a symlinked folder
/// alike (the reader canonicalises folders once and files by folder plus name).
#[test]
fn file_include_cycle_through_symlinks() {
    let dir = scratch("cycle-links");
    let a = write(
        &dir,
        "a.iv",
        "#Inventor V2.1 ascii\nSeparator { File { name \"link.iv\" } }\n",
    );
    std::os::unix::fs::symlink(&a, dir.join("link.iv")).unwrap();
    std::os::unix::fs::symlink(&dir, dir.join("here")).unwrap();
    let b = write(
        &dir,
        "b.iv",
        "#Inventor V2.1 ascii\nSeparator { File { name \"here/b.iv\" } }\n",
    );
    for (main, via) in [(&a, "link.iv"), (&b, "here/b.iv")] {
        let e = read_file(main, &opts()).unwrap_err();
        match &e.kind {
            ErrorKind::IncludeCycle { chain } => {
                assert_eq!(chain.len(), 2, "{via}: {chain:?}");
                assert_eq!(chain[0], chain[1], "{via}: {chain:?}");
                assert_eq!(chain[0], main.canonicalize().unwrap(), "{via}");
            }
            k => panic!("{via}: {k:?}"),
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn missing_include_is_a_warning() {
    let dir = scratch("missing");
    let main = write(
        &dir,
        "main.iv",
        "#Inventor V2.1 ascii\nSeparator { File { name \"nowhere.iv\" } Cube { } }\n",
    );
    let d = read_file(&main, &opts()).unwrap();
    assert!(d.node(root(&d, 0).children[0]).children.is_empty());
    assert_eq!(d.warnings.len(), 1);
    assert!(d.warnings[0].message.contains("nowhere.iv"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn include_errors_name_the_included_file() {
    let dir = scratch("inc-err");
    write(
        &dir,
        "bad.iv",
        "#Inventor V2.1 ascii\nCube {\n  bogus 1\n}\n",
    );
    let main = write(
        &dir,
        "main.iv",
        "#Inventor V2.1 ascii\nFile { name \"bad.iv\" }\n",
    );
    let e = read_file(&main, &opts()).unwrap_err();
    assert_eq!(
        e.kind,
        ErrorKind::UnknownField {
            class: "Cube".into(),
            field: "bogus".into()
        }
    );
    assert_eq!(line_col(&e), (3, 3));
    assert_eq!(e.path.as_deref(), Some(dir.join("bad.iv").as_path()));
    assert_eq!(e.included_from, vec![main.clone()]);
    let _ = std::fs::remove_dir_all(&dir);
}

// ---------------------------------------------------------------------------------------------
// Bad-input catalog

#[test]
fn deep_nesting_is_too_deep_not_a_stack_overflow() {
    let n = 100_000;
    let mut body = "Separator {\n".repeat(n);
    body.push_str(&"}\n".repeat(n));
    let e = err(&body);
    assert_eq!(e.kind, ErrorKind::TooDeep { limit: 256 });
    // The 257th Separator, on line 1 + 257.
    assert_eq!(line_col(&e), (258, 1));
    // The same through SFNode values.
    let mut body = String::new();
    for _ in 0..n {
        body.push_str("Thing { fields [ SFNode n ] n ");
    }
    let e = err(&body);
    assert_eq!(e.kind, ErrorKind::TooDeep { limit: 256 });
    // And through connection sources.
    let body = "Transform { translation = ".repeat(n);
    let e = err(&body);
    assert_eq!(e.kind, ErrorKind::TooDeep { limit: 256 });
}

#[test]
fn depth_limit_is_exact() {
    let o = ReadOptions {
        max_depth: 3,
        ..opts()
    };
    let ok = b"#Inventor V2.1 ascii\nSeparator { Separator { Cube { } } }";
    assert!(parse(ok, &o).is_ok());
    let deep = b"#Inventor V2.1 ascii\nSeparator { Separator { Group { Cube { } } } }";
    assert_eq!(
        parse(deep, &o).unwrap_err().kind,
        ErrorKind::TooDeep { limit: 3 }
    );
}

#[test]
fn truncated_input() {
    let e = err("Separator {\n  Cube {\n    width 2");
    assert_eq!(
        e.kind,
        ErrorKind::Expected {
            expected: "`}` closing `Cube` that starts at 3:3".into(),
            found: "end of file".into()
        }
    );
    assert_eq!(line_col(&e), (4, 12));
    let e = err("Separator {\n  Cube {\n    width");
    assert_eq!(
        e.kind,
        ErrorKind::Expected {
            expected: "a finite number".into(),
            found: "end of file".into()
        }
    );
    let e = err("DEF");
    assert_eq!(
        e.kind,
        ErrorKind::Expected {
            expected: "a name after `DEF`".into(),
            found: "end of file".into()
        }
    );
    let e = err("DEF x");
    assert_eq!(
        e.kind,
        ErrorKind::Expected {
            expected: "a class name after `DEF x`".into(),
            found: "end of file".into()
        }
    );
}

#[test]
fn every_prefix_of_a_rich_file_fails_cleanly_or_parses() {
    let text =
        "DEF R Separator { renderCaching ON # c\n Material { diffuseColor [ 1 0 0, .5 .5 .5 ] \
                shininess ~ } Texture2 { image 2 1 3 0xff0000 0x00ff00 } \
                Info { string \"a \\\"b\\\" {\" } Cylinder { parts ( SIDES | TOP ) } \
                MyNode { fields [ SFFloat f, MFNode k ] f 1 k [ Cube { }, NULL ] Sphere { } } \
                Unknown { x { y } \"}\" } Transform { translation 0 0 0 = USE R.renderCaching } \
                IndexedFaceSet { vertexProperty DEF V VertexProperty { vertex [ 0 0 0 ] } \
                coordIndex [ 0, -1 ] } USE V }";
    let full = doc(text);
    assert!(!full.nodes.is_empty());
    for cut in 0..text.len() {
        // Must return (Ok or Err), never panic.
        let _ = parse_v(21, &text.as_bytes()[..cut]);
    }
}

#[test]
fn mutated_inputs_never_panic() {
    let base = std::fs::read(models().join("simple/texture.iv")).unwrap();
    let mut seed: u64 = 0x9e3779b97f4a7c15;
    let mut next = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        seed
    };
    let interesting = b"{}[]()|~=,.\"#0x-+e \n\x00\xffDEFUSENULL";
    for _ in 0..3000 {
        let mut bytes = base.clone();
        for _ in 0..(next() % 6 + 1) {
            let i = 21 + (next() as usize) % (bytes.len() - 21);
            match next() % 3 {
                0 => bytes[i] = interesting[(next() as usize) % interesting.len()],
                1 => {
                    bytes.remove(i);
                }
                _ => bytes.insert(i, interesting[(next() as usize) % interesting.len()]),
            }
        }
        let _ = parse(&bytes, &opts());
    }
}

#[test]
fn a_header_that_lies() {
    let mut bytes = b"#Inventor V2.1 ascii\n".to_vec();
    bytes.extend_from_slice(&[0, 0, 0, 9]);
    bytes.extend_from_slice(b"Separator\0\0\0\0\0\0\0\x02");
    let e = parse(&bytes, &opts()).unwrap_err();
    assert_eq!(
        e.kind,
        ErrorKind::Expected {
            expected: "a node (a class name, `DEF` or `USE`)".into(),
            found: "byte 0x00".into()
        }
    );
    assert_eq!(line_col(&e), (2, 1));
    // The binary sample read as ASCII.
    let mut bin = std::fs::read(models().join("chess/chessboard.iv")).unwrap();
    bin.splice(..21, b"#Inventor V2.1 ascii\n".iter().copied());
    let e = parse(&bin, &opts()).unwrap_err();
    assert!(matches!(e.kind, ErrorKind::Expected { .. }), "{:?}", e.kind);
}

#[test]
fn null_and_stray_tokens() {
    // NULL in a child list is skipped (coin.rs tests it); a node without children has none.
    let e = err("Cube { NULL }");
    assert_eq!(
        e.kind,
        ErrorKind::UnknownField {
            class: "Cube".into(),
            field: "NULL".into()
        }
    );
    let e = err("Separator { Cube { } ] }");
    assert_eq!(
        e.kind,
        ErrorKind::Expected {
            expected: "a node (a class name, `DEF` or `USE`)".into(),
            found: "`]`".into()
        }
    );
    let e = err("}");
    assert_eq!(line_col(&e), (2, 1));
    let e = err("DEF a USE b");
    assert_eq!(
        e.kind,
        ErrorKind::Expected {
            expected: "a class name after `DEF a`".into(),
            found: "`b`".into()
        }
    );
}

#[test]
fn spans_cover_nodes_and_fields() {
    let text = b"#Inventor V2.1 ascii\nCube { width 2 }";
    let d = parse(text, &opts()).unwrap();
    let c = root(&d, 0);
    assert_eq!((c.span.start, c.span.end), (21, 37));
    let w = &c.fields[0];
    assert_eq!((w.span.start, w.span.end), (28, 35));
}

/// Token soup and raw bytes after a valid header: the reader returns, never panics.
mod never_panics {
    use super::*;
    use proptest::prelude::*;

    const VOCAB: &[&str] = &[
        "Separator",
        "{",
        "}",
        "[",
        "]",
        "(",
        ")",
        "|",
        "~",
        "=",
        ".",
        ",",
        "DEF",
        "USE",
        "NULL",
        "a",
        "a.b",
        "Cube",
        "width",
        "1",
        "-0x2",
        "0.5e3",
        "nan",
        "\"s\"",
        "\"",
        "#c\n",
        "Texture2",
        "image",
        "2",
        "1",
        "3",
        "0xff",
        "fields",
        "inputs",
        "outputs",
        "SFFloat",
        "MFNode",
        "k",
        "Thing",
        "Unknown",
        "File",
        "name",
        "Cylinder",
        "parts",
        "SIDES",
        "Material",
        "diffuseColor",
        "IndexedFaceSet",
        "vertexProperty",
        "VertexProperty",
        "Transform",
        "translation",
        "\u{e9}",
        "\r",
        "\0",
    ];

    proptest! {
        #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

        #[test]
        fn token_soup(toks in prop::collection::vec(prop::sample::select(VOCAB), 0..80)) {
            let body = toks.join(" ");
            let _ = parse_v(21, body.as_bytes());
            let _ = parse_v(10, body.as_bytes());
        }

        #[test]
        fn raw_bytes(bytes in prop::collection::vec(any::<u8>(), 0..300)) {
            let _ = parse_v(21, &bytes);
        }
    }
}
