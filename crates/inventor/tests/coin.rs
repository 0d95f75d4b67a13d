//! Files as Coin 4.0 writes and reads them: its end-of-line string rule, its classes, fields,
//! field types and enum values (its whole class table), `NULL` in child lists, integer values
//! of undeclared enums, and two files that Coin's own writer produced (ASCII and binary).
//!
//! The behaviour tested here was checked against Coin 4.0 (`SoDB::readAll` on a buffer, with
//! the programs under `tests/coin-check/`); each test says what Coin and SGI do.

use inventor::{
    parse, schema, write_ascii, Document, ErrorKind, FieldType, Image3, IvString, Node, ParseError,
    ReadOptions, Value,
};

/// Coin's own class table as embedded in the library: the oracle for "every class, field and
/// enum value Coin has is read".
const COIN_TABLE: &str = include_str!("../src/coin-node-fields.json");
const SGI_TABLE: &str = include_str!("../src/node-fields.json");

fn parse21(body: &[u8]) -> Result<Document, ParseError> {
    parse(
        &[b"#Inventor V2.1 ascii\n", body].concat(),
        &ReadOptions::default(),
    )
}

fn doc(body: &str) -> Document {
    parse21(body.as_bytes()).unwrap_or_else(|e| panic!("{}\n{body}", e.report()))
}

fn err(body: &str) -> ParseError {
    match parse21(body.as_bytes()) {
        Ok(d) => panic!("expected an error, got {:?}", d.nodes),
        Err(e) => e,
    }
}

fn root(d: &Document, i: usize) -> &Node {
    d.node(d.roots[i])
}

fn string_of(n: &Node) -> Vec<u8> {
    match n.value("string") {
        Some(Value::String(s)) => s.0.clone(),
        Some(Value::MString(v)) if v.len() == 1 => v[0].0.clone(),
        other => panic!("no single string: {other:?}"),
    }
}

/// The document written and read again: it must be the same document.
fn round_trip(d: &Document) -> Document {
    let text = write_ascii(d);
    let again = parse(&text, &ReadOptions::default()).unwrap_or_else(|e| {
        panic!(
            "{}\n--- written:\n{}",
            e.report(),
            String::from_utf8_lossy(&text)
        )
    });
    assert_eq!(&again, d, "{}", String::from_utf8_lossy(&text));
    again
}

// ---------------------------------------------------------------------------------------------
// The end-of-line string rule

#[test]
fn backslash_quote_before_a_line_feed_ends_the_string() {
    // Coin writes the string `C:\temp\` as "C:\temp\" at the end of its line.
    let d = doc("Info { string \"C:\\temp\\\"\n}\n");
    assert_eq!(string_of(root(&d, 0)), b"C:\\temp\\");
    assert!(
        d.warnings
            .iter()
            .any(|w| w.message.contains("Coin") && w.location.ends_with(":2:23")),
        "{:?}",
        d.warnings
    );
    // A single MF value (Coin writes one value without brackets) and a two-backslash end.
    let d = doc("Text2 { string \"D:\\models\\\"\n}\nInfo { string \"a\\\\\"\n}");
    assert_eq!(string_of(root(&d, 0)), b"D:\\models\\");
    assert_eq!(string_of(root(&d, 1)), b"a\\\\");
    // Quoted DEF names go through the same reader.
    let d = doc("DEF \"n\\\"\nInfo { }");
    assert_eq!(root(&d, 0).def_name.as_deref(), Some("n\\"));
}

#[test]
fn backslash_quote_elsewhere_is_an_escaped_quote_as_in_sgi() {
    // Mid-line: an escaped quote (SGI and Coin).
    let d = doc("Info { string \"a\\\"b\" }");
    assert_eq!(string_of(root(&d, 0)), b"a\"b");
    assert!(d.warnings.is_empty(), "{:?}", d.warnings);
    // Spaces before the line end: still an escaped quote, and the string goes on (Coin reads
    // `C:\temp"  ` and a line feed, checked).
    let d = doc("Info { string \"C:\\temp\\\"  \n\" }");
    assert_eq!(string_of(root(&d, 0)), b"C:\\temp\"  \n");
    // Before CR LF, a comment or the end of the file Coin reads an escaped quote too, and the
    // string then has no end: an error in Coin 4.0 and here.
    for body in [
        "Info { string \"C:\\temp\\\"\r\n}\n",
        "Info { string \"C:\\temp\\\"# note\n}\n",
        "Info { string \"C:\\temp\\\"",
    ] {
        let e = err(body);
        assert!(
            matches!(&e.kind, ErrorKind::Expected { expected, .. } if expected.contains("closing the string")),
            "{body:?}: {e:?}"
        );
    }
    // In an MF list Coin writes `"D:\models\",`: the quote is not at the line end, so it is
    // an escape for Coin too and the string runs on to the next quote (Coin misreads its own
    // output the same way: `D:\models",` and a line feed; then a bare string, which ends at
    // the comma here and at the space in Coin, which reads `plain",`).
    let d = doc("Text2 { string [ \"D:\\models\\\",\n \"plain\" ] }");
    match root(&d, 0).value("string") {
        Some(Value::MString(v)) => {
            assert_eq!(v[0].0, b"D:\\models\",\n ");
            assert_eq!(v[1].0, b"plain\"");
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn strings_ending_in_a_backslash_are_written_so_that_they_read_back() {
    let mut d = doc("Info { string \"C:\\temp\\\"\n}\nText2 { string \"x\" }");
    // Put backslash-ended strings where a value is followed by more on its line: an MF
    // list, an ignore flag, a quoted DEF name.
    let text = IvString(b"D:\\a\\".to_vec());
    let t = d.roots[1].index();
    if let Some(f) = d.nodes[t].fields.iter_mut().find(|f| f.name == "string") {
        f.value = Value::MString(vec![text.clone(), IvString(b"b".to_vec()), text]);
    }
    if let Some(f) = d.nodes[d.roots[0].index()].fields.first_mut() {
        f.ignored = true;
    }
    d.nodes[t].def_name = Some("t\\".into());
    let written = String::from_utf8(write_ascii(&d)).unwrap();
    assert!(written.contains("string \"C:\\temp\\\"\n ~\n"), "{written}");
    let again = round_trip(&d);
    assert_eq!(string_of(root(&again, 0)), b"C:\\temp\\");
}

// ---------------------------------------------------------------------------------------------
// Coin's classes, fields and enum values

/// Every class of Coin's table is known with every field, its type and its enum names; SGI's
/// classes keep SGI's parent, field order, defaults and enum numbers.
#[test]
fn the_schema_is_coins_table_over_sgis() {
    let coin: serde_json::Value = serde_json::from_str(COIN_TABLE).unwrap();
    let sgi: serde_json::Value = serde_json::from_str(SGI_TABLE).unwrap();
    let (coin, sgi) = (coin.as_object().unwrap(), sgi.as_object().unwrap());
    assert_eq!(coin.len(), 283);
    let (mut fields, mut names) = (0, 0);
    for (name, entry) in coin {
        let class = schema::class(name).unwrap_or_else(|| panic!("class {name} unknown"));
        let in_sgi = sgi.get(name);
        assert_eq!(class.coin_only, in_sgi.is_none(), "{name}");
        if in_sgi.is_none() {
            assert_eq!(class.parent.as_deref(), entry["parent"].as_str(), "{name}");
        }
        assert_eq!(class.is_group, entry["group"].as_bool().unwrap(), "{name}");
        for f in entry["fields"].as_array().unwrap() {
            let f = f.as_array().unwrap();
            let fname = f[0].as_str().unwrap();
            let spec = class
                .field(fname)
                .unwrap_or_else(|| panic!("{name}.{fname} unknown"));
            assert_eq!(spec.ty.name(), f[1].as_str().unwrap(), "{name}.{fname}");
            for e in f.get(3).and_then(|e| e.as_array()).into_iter().flatten() {
                let (n, _) = e.as_str().unwrap().split_once('=').unwrap();
                assert!(spec.enum_value(n).is_some(), "{name}.{fname} {n}");
                names += 1;
            }
            fields += 1;
        }
    }
    assert!(
        fields > 1600 && names > 800,
        "{fields} fields, {names} names"
    );
    // SGI's classes: SGI's field order first, SGI's numbers where both have a name.
    for (name, entry) in sgi {
        let class = schema::class(name).unwrap();
        assert!(!class.coin_only);
        let order: Vec<&str> = entry["fields"]
            .as_array()
            .unwrap()
            .iter()
            .map(|f| f[0].as_str().unwrap())
            .collect();
        let ours: Vec<&str> = class.fields.iter().map(|f| f.name.as_str()).collect();
        assert_eq!(&ours[..order.len()], &order[..], "{name}");
        assert!(
            class.fields[order.len()..].iter().all(|f| f.coin_only),
            "{name}"
        );
    }
    let binding = schema::class("MaterialBinding")
        .unwrap()
        .field("value")
        .unwrap();
    assert_eq!(binding.enum_value("DEFAULT"), Some(0)); // Coin says 2
    let cone = schema::class("Cone").unwrap().field("parts").unwrap();
    assert_eq!(cone.default_value(), &Value::BitMask(vec!["ALL".into()]));
    assert_eq!(
        schema::class("Texture2").unwrap().parent.as_deref(),
        Some("Node")
    );
    let pick = schema::class("PickStyle").unwrap().field("style").unwrap();
    assert_eq!(pick.enum_value("SHAPE_ON_TOP"), Some(3));
}

/// Every concrete Coin class reads with no fields, and with every non-node field written as
/// its default text; every enum name of every SF enum field reads.
#[test]
fn every_coin_class_field_and_enum_value_reads() {
    let coin: serde_json::Value = serde_json::from_str(COIN_TABLE).unwrap();
    let mut checked = 0;
    for (name, entry) in coin.as_object().unwrap() {
        if entry["abstract"].as_bool().unwrap() {
            continue;
        }
        let d = doc(&format!("{name} {{ }}"));
        assert_eq!(root(&d, 0).class, name.as_str());
        let class = schema::class(name).unwrap();
        let mut body = String::new();
        for f in &class.fields {
            if matches!(
                f.ty.single(),
                FieldType::SFNode | FieldType::SFPath | FieldType::SFEngine
            ) {
                continue;
            }
            body += &format!("  {} {}\n", f.name, f.default_text);
            if matches!(f.ty, FieldType::SFEnum) {
                for (e, _) in &f.enums {
                    let d = doc(&format!("{name} {{ {} {e} }}", f.name));
                    assert_eq!(
                        root(&d, 0).value(&f.name),
                        Some(&Value::Enum(e.as_str().into()))
                    );
                    checked += 1;
                }
            }
        }
        let d = doc(&format!("{name} {{\n{body}}}"));
        for f in &root(&d, 0).fields {
            let spec = class.field(&f.name).unwrap();
            assert_eq!(&f.value, spec.default_value(), "{name}.{}", f.name);
        }
        round_trip(&d);
    }
    assert!(checked > 500, "{checked}");
}

#[test]
fn coin_fields_and_values_of_sgi_classes() {
    let d = doc("PickStyle { style SHAPE_ON_TOP }
         VertexProperty { vertex [ 0 0 0, 1 0 0 ] texCoord3 [ 0 0 0, 1 0 0.5 ] textureUnit 0 }
         DrawStyle { linePatternScaleFactor 2 }
         Texture2 { model REPLACE enableCompressedTexture TRUE }
         TextureCoordinatePlane { directionR 0 0 1 }");
    assert_eq!(
        root(&d, 0).value("style"),
        Some(&Value::Enum("SHAPE_ON_TOP".into()))
    );
    assert_eq!(
        root(&d, 1).value("texCoord3"),
        Some(&Value::MVec3(vec![[0.0; 3], [1.0, 0.0, 0.5]]))
    );
    assert_eq!(
        root(&d, 2).value("linePatternScaleFactor"),
        Some(&Value::Int32(2))
    );
    assert_eq!(
        root(&d, 3).value("model"),
        Some(&Value::Enum("REPLACE".into()))
    );
    round_trip(&d);
}

#[test]
fn coin_field_types_read_and_write_back() {
    let d = doc("GeoSeparator { geoCoords 1.5 -2.25 1e10 }
         SceneTexture2 { size 64 70000 }
         Texture3 { images 2 1 2 3 0xff0000 0x00ff00 0x0000ff 255 wrapR CLAMP }
         Ext { fields [ SFDouble a, MFVec2d b, SFVec4d c, MFVec3i32 d, SFColorRGBA e,
                        MFVec4s f, MFDouble g ]
               a 0.1 b [ 1 2, 3 4 ] c 1 2 3 4 d [ 1 2 3, -4 5 6 ] e 1 0 0 0.5 f 1 2 3 4 g [ ] }");
    assert_eq!(
        root(&d, 0).value("geoCoords"),
        Some(&Value::Vec3d([1.5, -2.25, 1e10]))
    );
    // SFVec2s narrows like SFShort: 70000 is 4464.
    assert_eq!(root(&d, 1).value("size"), Some(&Value::Vec2i([64, 4464])));
    assert_eq!(
        root(&d, 2).value("images"),
        Some(&Value::Image3(Image3 {
            width: 2,
            height: 1,
            depth: 2,
            components: 3,
            pixels: vec![255, 0, 0, 0, 255, 0, 0, 0, 255, 0, 0, 255],
        }))
    );
    let e = root(&d, 3);
    assert_eq!(e.value("a"), Some(&Value::Double(0.1)));
    assert_eq!(
        e.value("b"),
        Some(&Value::MVec2d(vec![[1.0, 2.0], [3.0, 4.0]]))
    );
    assert_eq!(
        e.value("d"),
        Some(&Value::MVec3i(vec![[1, 2, 3], [-4, 5, 6]]))
    );
    assert_eq!(e.value("e"), Some(&Value::Vec4([1.0, 0.0, 0.0, 0.5])));
    assert_eq!(e.value("f"), Some(&Value::MVec4i(vec![[1, 2, 3, 4]])));
    round_trip(&d);
}

#[test]
fn an_unknown_field_of_a_coin_class_is_an_error() {
    // As in SGI ("Unknown field") and Coin ("Unknown field "frob" in "Cube"").
    for (class, body) in [
        ("PolygonOffset", "PolygonOffset { frob 1 }"),
        ("VRMLBox", "VRMLBox { size 1 2 3 radius 2 }"),
        ("Cube", "Cube { frob 1 }"),
    ] {
        let e = err(body);
        assert!(
            matches!(&e.kind, ErrorKind::UnknownField { class: c, .. } if c == class),
            "{e:?}"
        );
    }
    // An enum name neither table has stays an error too.
    let e = err("PickStyle { style ON_TOP }");
    assert!(matches!(e.kind, ErrorKind::UnknownEnum { .. }), "{e:?}");
}

// ---------------------------------------------------------------------------------------------
// Constructs SGI or Coin accept

#[test]
fn null_in_a_child_list_is_skipped() {
    // SGI and Coin end a child list at NULL; both read these two the same way.
    let d = doc("Separator { Cube { } NULL }");
    assert_eq!(root(&d, 0).children.len(), 1);
    let d = doc("Separator { NULL }");
    assert!(root(&d, 0).children.is_empty());
    // After a NULL both expect `}`; ivray reads on (a superset).
    let d = doc("Separator { NULL Cube { } NULL Sphere { } }");
    assert_eq!(root(&d, 0).children.len(), 2);
    // Last at the top level: Coin reads it; before more nodes Coin stops reading there and
    // SGI fails, so ivray reads on and says so.
    let d = doc("Cube { } NULL");
    assert_eq!(d.roots.len(), 1);
    assert!(d.warnings.is_empty(), "{:?}", d.warnings);
    let d = doc("NULL Cube { }");
    assert_eq!(d.roots.len(), 1);
    assert!(d.warnings[0].message.contains("top-level `NULL`"));
    // Extension nodes have (hidden) children too; a V1.0 file does not take it as a field.
    let d = doc("Ext { fields [ SFFloat a ] a 1 NULL Cube { } }");
    assert_eq!(root(&d, 0).children.len(), 1);
    let d = parse(
        b"#Inventor V1.0 ascii\nSeparator { NULL Cube { } }",
        &ReadOptions::default(),
    )
    .unwrap();
    assert_eq!(root(&d, 0).children.len(), 1);
    assert!(d.warnings.is_empty(), "{:?}", d.warnings);
    // The writer leaves skipped NULLs out.
    round_trip(&doc("Separator { NULL Cube { } }"));
}

#[test]
fn integer_values_of_an_undeclared_enum() {
    // Coin takes `e 3` for an extension node's SFEnum or MFEnum (no names declared); SGI
    // fails. Kept as the name `3` and written back as `3`.
    let d = doc("MyNode { fields [ SFEnum e, MFEnum m ] e 3 m [ 1, -2, NAMED ] }");
    let n = root(&d, 0);
    assert_eq!(n.value("e"), Some(&Value::Enum("3".into())));
    assert_eq!(
        n.value("m"),
        Some(&Value::MEnum(vec!["1".into(), "-2".into(), "NAMED".into()]))
    );
    let text = String::from_utf8(write_ascii(&d)).unwrap();
    assert!(text.contains("    e 3\n"), "{text}");
    round_trip(&d);
    // A built-in enum takes only its names, in SGI and Coin alike.
    let e = err("DrawStyle { style 1 }");
    assert!(matches!(e.kind, ErrorKind::Expected { .. }), "{e:?}");
    // An integer must fit in 32 bits.
    let e = err("MyNode { fields [ SFEnum e ] e 99999999999 }");
    assert!(matches!(e.kind, ErrorKind::BadNumber { .. }), "{e:?}");
}

// ---------------------------------------------------------------------------------------------
// Files Coin wrote

/// `tests/data/coin-written.iv` is Coin 4.0's `SoWriteAction` output for a scene with each
/// construct (`tests/coin-check/coin-sample.iv` read by `coinread`), and
/// `coin-written-binary.iv` the same scene written by Coin in binary (`coinbin`).
#[test]
fn a_file_coin_wrote_reads() {
    let text = std::fs::read("tests/data/coin-written.iv").unwrap();
    let d = parse(&text, &ReadOptions::default()).unwrap_or_else(|e| panic!("{}", e.report()));
    let top = root(&d, 0);
    let child = |i: usize| d.node(top.children[i]);
    let classes: Vec<&str> = top.children.iter().map(|&c| &*d.node(c).class).collect();
    assert_eq!(
        classes,
        [
            "Info",
            "Text2",
            "Text2",
            "PickStyle",
            "DrawStyle",
            "VertexProperty",
            "PolygonOffset",
            "TransparencyType",
            "MarkerSet",
            "Texture3",
            "Texture2",
            "ShaderProgram",
            "GeoSeparator",
            "SceneTexture2",
            "VRMLTransform",
            "Selection",
            "Cube"
        ]
    );
    assert_eq!(string_of(child(0)), b"C:\\temp\\");
    assert_eq!(string_of(child(2)), b"D:\\models\\");
    assert_eq!(
        child(6).value("styles"),
        Some(&Value::BitMask(vec!["FILLED".into(), "LINES".into()]))
    );
    let Some(Value::MNode(objects)) = child(11).value("shaderObject") else {
        panic!("no shader objects")
    };
    let vertex = d.node(objects[0].unwrap());
    assert_eq!(vertex.class, "VertexShader");
    let Some(Value::MNode(params)) = vertex.value("parameter") else {
        panic!("no parameters")
    };
    assert_eq!(
        d.node(params[1].unwrap()).value("value"),
        Some(&Value::Vec3([1.0, 2.0, 3.0]))
    );
    // Coin names the VRMLShape `_+0` (it is both a child and in `children`).
    let Some(Value::MNode(kids)) = child(14).value("children") else {
        panic!("no VRML children")
    };
    assert_eq!(d.node(kids[0].unwrap()).def_name.as_deref(), Some("_+0"));
    round_trip(&d);

    // The binary file Coin wrote of the same scene is the same document.
    let bin = std::fs::read("tests/data/coin-written-binary.iv").unwrap();
    let b = parse(&bin, &ReadOptions::default()).unwrap_or_else(|e| panic!("{}", e.report()));
    assert_eq!(b, d);
}

/// Hostile input in Coin's syntax (the hand-made inputs in `tests/fuzz-regressions/`, replayed
/// there for panics and time) is refused before anything is allocated, with its place.
#[test]
fn hostile_coin_input_is_an_error_with_its_place() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz-regressions");
    for (file, place) in [
        ("hand-coin-image3-huge.iv", "2:19"),
        ("hand-coin-enum-int.iv", "2:125045"),
        ("hand-coin-image3-huge-binary.iv", "byte 180"),
        ("hand-coin-image3-negative-binary.iv", "byte 180"),
        ("hand-coin-mfvec3d-count-huge.iv", "byte 92"),
        ("hand-coin-eol-strings.iv", "10002:19"),
    ] {
        let bytes = std::fs::read(dir.join(file)).unwrap();
        let e = parse(&bytes, &ReadOptions::default()).expect_err(file);
        let report = e.report();
        assert!(report.contains(place), "{file}: {report}");
    }
    // 20,000 NULL children and 2,000 top-level NULLs: read, with one warning.
    let bytes = std::fs::read(dir.join("hand-coin-null-children.iv")).unwrap();
    let d = parse(&bytes, &ReadOptions::default()).unwrap();
    assert_eq!(d.roots.len(), 2);
    assert_eq!(d.warnings.len(), 1, "{:?}", d.warnings);
}
