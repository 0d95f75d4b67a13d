//! Text3, AsciiText and Text2 through the whole pipeline: lowering (meshes, labels, budget,
//! warnings), ray queries, a ray-traced shadow, and golden images of SGI's two text samples.
//!
//! Hand-computed numbers come from the shipped fonts' own tables, read by hand (a throw-away
//! reader of `cmap`, `hmtx`, `loca` and `glyf` headers), 2048 units per em:
//! - Liberation Serif: advances T 1251, h 1024, e 909, o 1024, i 569; glyph boxes
//!   (xMin, yMin, xMax, yMax) T (37, 0, 1217, 1341), h (20, 0, 997, 1421),
//!   e (80, −20, 838, 965), o (78, −20, 946, 965), i (43, 0, 530, 1356).
//! - Liberation Sans: I advance 569, box (189, 0, 380, 1409).
//!
//! `IVRAY_BLESS=1 cargo test -p ivray --test text` rewrites the golden references in
//! `tests/golden-text/` (look at them first); every run leaves its renders in
//! `target/tmp/text-golden/`.

mod common;
use common::{blessing, compare, read_png, stale_references, write_png};
use glam::Vec3;
use ivray::render::{self, Frame, Ray, RenderSettings, SamplerKind, Shading};
use ivray::{lower, prepare, LowerError, LowerOptions, PrepareOptions};
use std::path::{Path, PathBuf};

const MODELS: &str = "/usr/share/inventor/data/models";

fn parse(body: &str) -> inventor::Document {
    let text = format!("#Inventor V2.1 ascii\n{body}");
    inventor::parse(text.as_bytes(), &Default::default())
        .unwrap_or_else(|e| panic!("scene does not parse: {}", e.report()))
}

fn lowered(body: &str) -> ivray::Lowered {
    lower(&parse(body), &LowerOptions::default()).unwrap_or_else(|e| panic!("{e}"))
}

fn mesh_bounds(m: &render::Mesh) -> (Vec3, Vec3) {
    m.positions.iter().fold(
        (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
        |(lo, hi), p| (lo.min(*p), hi.max(*p)),
    )
}

fn near(a: f32, b: f64) -> bool {
    (a as f64 - b).abs() < 1e-4
}

#[test]
fn text3_lines_are_placed_by_advances_justification_and_spacing() {
    let l = lowered(
        "Font { name \"Times-Roman\" size 2 }
         Text3 { string [ \"The\", \"oi\" ] justification RIGHT spacing 1.5 parts ALL }",
    );
    assert!(l.warnings.is_empty(), "{:?}", l.warnings);
    assert_eq!(l.desc.instances.len(), 1);
    assert_eq!(l.desc.meshes.len(), 1);
    let (lo, hi) = mesh_bounds(&l.desc.meshes[0]);
    // RIGHT: "The" (3184 units) ends at 0, so T's left edge is at (37 − 3184)/2048 em, and an
    // em is 2 units: −3147/1024.
    assert!(near(lo.x, -3147.0 / 1024.0), "{lo}");
    // "oi" (1593 units) ends at 0 too: i's right edge at (1024 + 530 − 1593)/1024 = −39/1024,
    // right of e's (909 − 3184 + 2275 ... e at −909, edge −909 + 838 = −71).
    assert!(near(hi.x, -39.0 / 1024.0), "{hi}");
    // h is the tallest: 1421/1024. Line 2's baseline is 1.5 × 2 down; o dips 20 units.
    assert!(near(hi.y, 1421.0 / 1024.0), "{hi}");
    assert!(near(lo.y, -3.0 - 20.0 / 1024.0), "{lo}");
    // Front at z = 0, back at SGI's default depth 1.
    assert_eq!((lo.z, hi.z), (-1.0, 0.0));
    // CENTER puts the first line's middle at 0: T's left edge at (37 − 1592)/1024.
    let l = lowered("Font { size 2 } Text3 { string \"The\" justification CENTER }");
    let (lo, hi) = mesh_bounds(&l.desc.meshes[0]);
    assert!(near(lo.x, -1555.0 / 1024.0) && near(hi.x, (-1592.0 + 2275.0 + 838.0) / 1024.0));
    // FRONT only (the default parts): flat, all at z = 0.
    assert_eq!((lo.z, hi.z), (0.0, 0.0));
}

#[test]
fn per_part_materials_are_front_sides_back() {
    let l = lowered(
        "MaterialBinding { value PER_PART }
         Material { diffuseColor [ 1 0 0, 0 1 0, 0 0 1 ] }
         Text3 { string \"i\" parts ALL }",
    );
    let m = &l.desc.meshes[0];
    assert_eq!(
        m.colors,
        [
            [1.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0]
        ]
    );
    // OVERALL: no per-corner colours, the material's first colour.
    let l = lowered("Material { diffuseColor [ 1 0 0, 0 1 0 ] } Text3 { string \"i\" parts ALL }");
    assert!(l.desc.meshes[0].colors.is_empty());
    assert_eq!(l.desc.materials[0].diffuse, Vec3::new(1.0, 0.0, 0.0));
}

fn prepared(body: &str, opts: &PrepareOptions, aspect: f32) -> ivray::Prepared {
    prepare(&parse(body), None, opts, aspect).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn a_ray_through_the_middle_of_an_o_misses_it() {
    // An o of size 2: its box is x 78..946, y −20..965 units, i.e. centre (0.5117, 0.4653).
    let p = prepared(
        "Font { size 2 } Text3 { string \"o\" parts ALL }",
        &PrepareOptions::default(),
        1.0,
    );
    let down = |x: f32, y: f32| {
        p.scene.intersect(
            &Ray::new(Vec3::new(x, y, 5.0), Vec3::NEG_Z),
            0.0,
            f32::INFINITY,
        )
    };
    let (cx, cy) = (524.0 / 1024.0, 472.5 / 1024.0);
    assert!(down(cx, cy).is_none(), "the o's counter is a hole");
    // Through the left stroke, 0.03 units inside the outline: the front at z = 0 (t = 5).
    let hit = down(78.0 / 1024.0 + 0.03, cy).expect("the stroke is solid");
    assert!((hit.t - 5.0).abs() < 1e-4, "{}", hit.t);
    // Left of the o: nothing.
    assert!(down(78.0 / 1024.0 - 0.03, cy).is_none());
}

fn render(p: &ivray::Prepared, w: u32, h: u32, shading: Shading) -> Frame {
    let settings = RenderSettings {
        width: w,
        height: h,
        spp: 1,
        sampler: SamplerKind::Regular,
        shading,
        ..RenderSettings::default()
    };
    render::render(&p.scene, &p.camera, &settings, &|_| {}).unwrap_or_else(|e| panic!("{e}"))
}

fn px(f: &Frame, x: u32, y: u32) -> [u8; 3] {
    let rgb = f.to_rgb8();
    let i = 3 * (y * f.width + x) as usize;
    [rgb[i], rgb[i + 1], rgb[i + 2]]
}

#[test]
fn text3_casts_a_shadow() {
    // A 4-unit Helvetica I lying face up, its front at y = 2 and back at y = 1, over a floor
    // whose top is y = 0; a directional light along (1, −1, 0); seen straight down through an
    // orthographic camera 8 units high.
    //
    // The I's stem spans x = (189 − 284.5 … 380 − 284.5)/2048 × 4 = ±0.1865 (CENTER), and the
    // letter runs from z = 0 to −1409/2048 × 4 = −2.752. Each point of it at height h shadows
    // the floor at x + h, so the shadow covers x ∈ [0.81, 2.19], z ∈ [−2.75, 0].
    //
    // Pixel (c, r) of the 64² image sees x = −4 + (c + ½)/8, z = −4 + (r + ½)/8 (image up is
    // −z). (43, 20) is x = 1.4375, z = −1.4375: in the shadow. (16, 20) is x = −1.9375: lit.
    // Lit floor: ambient 0.2 × 0.2 + 0.8 × N·L with N·L = 1/√2: 0.6057 → 154; in shadow only
    // the ambient 0.04 → 10.
    let scene = "
        OrthographicCamera { position 0 10 0 orientation 1 0 0 -1.5707963 height 8 }
        DirectionalLight { direction 1 -1 0 }
        Separator { Translation { translation 0 -0.05 0 } Cube { width 20 height 0.1 depth 20 } }
        Separator {
            Translation { translation 0 2 0 }
            RotationXYZ { axis X angle -1.5707963 }
            Font { name \"Helvetica\" size 4 }
            Text3 { string \"I\" justification CENTER parts ALL }
        }";
    let mut opts = PrepareOptions::default();
    opts.lower.headlight = None;
    let p = prepared(scene, &opts, 1.0);
    let traced = render(&p, 64, 64, Shading::Raytrace);
    let phong = render(&p, 64, 64, Shading::Phong);
    let close = |a: [u8; 3], v: u8| a.iter().all(|&c| c.abs_diff(v) <= 1);
    assert!(close(px(&phong, 43, 20), 154), "{:?}", px(&phong, 43, 20));
    assert!(close(px(&traced, 43, 20), 10), "{:?}", px(&traced, 43, 20));
    assert!(close(px(&traced, 16, 20), 154), "{:?}", px(&traced, 16, 20));
    // The letter's own top is lit like the floor (same normal), and is not in any shadow.
    assert!(close(px(&traced, 32, 20), 154), "{:?}", px(&traced, 32, 20));
}

#[test]
fn ascii_text_is_flat_and_takes_its_width() {
    // VRML 1.0 AsciiText with FontStyle: only front faces, scaled to width 5.
    let doc = inventor::parse(
        b"#VRML V1.0 ascii\nSeparator { FontStyle { size 2 family SANS } \
          AsciiText { string \"Ii\" width 5 } }",
        &Default::default(),
    )
    .unwrap_or_else(|e| panic!("{}", e.report()));
    let l = lower(&doc, &LowerOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    assert!(l.warnings.is_empty(), "{:?}", l.warnings);
    let (lo, hi) = mesh_bounds(&l.desc.meshes[0]);
    assert_eq!((lo.z, hi.z), (0.0, 0.0));
    // Sans I + i advances 569 + 455 = 1024 units: 1 unit at size 2, stretched 5×, so the I's
    // stem starts at 189/2048 × 2 × 5.
    assert!(near(lo.x, 189.0 / 2048.0 * 10.0), "{lo}");
    assert!(hi.x < 5.0 && hi.x > 4.0, "{hi}");
}

#[test]
fn text2_is_a_label_at_the_projected_origin() {
    let l = lowered(
        "Font { name \"Times-Roman\" size 20 }
         Material { diffuseColor 1 0.5 0 }
         Translation { translation 1 2 3 }
         Text2 { string \"o\" justification RIGHT }
         Cube { }",
    );
    let labels = &l.desc.overlay.labels;
    assert_eq!(labels.len(), 1);
    assert_eq!(labels[0].anchor, Vec3::new(1.0, 2.0, 3.0));
    assert_eq!(labels[0].color, Vec3::new(1.0, 0.5, 0.0));
    // 20 pixels to the em; RIGHT shifts the o left by its advance 1024 units = 10 pixels, so
    // its box is x (78 − 1024 … 946 − 1024) × 20/2048 = −9.238 … −0.762, y −0.195 … 9.424.
    let pts = labels[0].triangles.iter().flatten();
    let (mut lo, mut hi) = ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]);
    for p in pts {
        for k in 0..2 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let s = 20.0 / 2048.0;
    assert!(
        near(lo[0], -946.0 * s) && near(hi[0], -78.0 * s),
        "{lo:?} {hi:?}"
    );
    assert!(
        near(lo[1], -20.0 * s) && near(hi[1], 965.0 * s),
        "{lo:?} {hi:?}"
    );
}

#[test]
fn text2_is_drawn_at_the_projected_origin_in_pixels() {
    // An orthographic camera at z = 5 looking down −z, 2 units high, 64² pixels: world
    // (x, y, 0) projects to raster (32 + 32x, 32 − 32y), so the anchor (0.5, 0.25, 0) is at
    // (48, 24). A 20-pixel Helvetica I: its stem spans x 189…380 and y 0…1409 units of 2048,
    // i.e. 1.846…3.711 pixels right of the anchor and 0…13.76 pixels up. Pixel centres
    // (c + ½, r + ½) inside that: columns 50 and 51, rows 10…23.
    let scene = "
        OrthographicCamera { position 0 0 5 height 2 }
        Separator { Translation { translation -0.8 -0.8 -5 } Cube { width 0.1 height 0.1 depth 0.1 } }
        Font { name \"Helvetica\" size 20 }
        Material { diffuseColor 1 0.5 0 }
        Translation { translation 0.5 0.25 0 }
        Text2 { string \"I\" }";
    let p = prepared(scene, &PrepareOptions::default(), 1.0);
    let f = render(&p, 64, 64, Shading::Phong);
    let label = [255, 128, 0];
    for r in 10..=23 {
        for c in [50, 51] {
            assert_eq!(px(&f, c, r), label, "pixel ({c}, {r})");
        }
    }
    for (c, r) in [(49, 16), (52, 16), (50, 9), (51, 24), (48, 24)] {
        assert_eq!(px(&f, c, r), [0, 0, 0], "pixel ({c}, {r})");
    }
    // A second line goes down by size × spacing = 30 pixels: "I" again at rows 40…53.
    let two = scene.replace(
        "Text2 { string \"I\" }",
        "Text2 { string [ \"\", \"I\" ] spacing 1.5 }",
    );
    let f = render(
        &prepared(&two, &PrepareOptions::default(), 1.0),
        64,
        64,
        Shading::Phong,
    );
    assert_eq!(px(&f, 50, 40), label);
    assert_eq!(px(&f, 50, 53), label);
    assert_eq!(px(&f, 50, 39), [0, 0, 0]);
    assert_eq!(px(&f, 50, 16), [0, 0, 0]);
}

#[test]
fn text_respects_the_triangle_budget() {
    let opts = LowerOptions {
        max_triangles: 500,
        ..LowerOptions::default()
    };
    let doc = parse("Text3 { string \"ooooooooooooooooooooooooooooooo\" parts ALL }");
    match lower(&doc, &opts) {
        Err(LowerError::TooLarge {
            what: "triangles",
            needed,
            limit: 500,
        }) => assert!(needed > 500),
        other => panic!("expected the triangle budget to stop it, got {other:?}"),
    }
    let doc = parse("Text2 { string \"ooooooooooooooooooooooooooooooo\" } Cube { }");
    assert!(matches!(
        lower(&doc, &opts),
        Err(LowerError::TooLarge {
            what: "triangles",
            ..
        })
    ));
}

#[test]
fn bad_text_never_panics_and_says_what_was_dropped() {
    // Empty strings, no strings, control characters, Latin-1 bytes, characters the fonts
    // lack, an unknown font, zero, negative and huge sizes, an empty profile, indices out of
    // range: all lowered, with warnings.
    let mut body = String::from(
        "Text3 { string [ \"\", \"\" ] parts ALL }
         Text3 { string [ ] }
         Font { name \"Zapf-Chancery\" size 1 }
         Text3 { string \"a\tb\" }
         Font { name \"Courier-Oblique\" size 1 }
         Text3 { string \"\u{1F600}x\" parts ALL }
         Font { size 0 } Text3 { string \"x\" }
         Font { size -3 } Text2 { string \"x\" }
         Font { size 1e38 } Text3 { string \"xxxxxxxxxxxxxxx\" parts ALL }
         Font { size 1 }
         ProfileCoordinate2 { point [ ] } LinearProfile { index [ 0, 7, -1 ] }
         Text3 { string \"x\" parts ALL }
         Cube { }",
    );
    body.push('\n');
    let mut bytes = format!("#Inventor V2.1 ascii\n{body}").into_bytes();
    // A Latin-1 é, not UTF-8.
    bytes.extend_from_slice(b"Text3 { string \"caf\xe9\" }\n");
    let doc =
        inventor::parse(&bytes, &Default::default()).unwrap_or_else(|e| panic!("{}", e.report()));
    let l = lower(&doc, &LowerOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    let all = l.warnings.join("\n");
    for want in [
        "control characters",
        "no glyph",
        "Zapf-Chancery",
        "no italic of Liberation Mono",
        "font size 0",
        "font size -3",
        "coordinates overflow",
        "profile indices out of range",
        "fewer than two usable points",
    ] {
        assert!(all.contains(want), "no warning about {want:?} in:\n{all}");
    }
    // What could be drawn was: the a·b, the x (Mono, upright), the profile-less x, café, Cube.
    assert_eq!(l.desc.instances.len(), 5, "{all}");
}

// ------------------------------------------------------------------ golden images

/// One SGI sample rendered with the viewer's default view or an orbit of it.
struct Golden {
    name: &'static str,
    model: &'static str,
    azimuth: Option<f32>,
    elevation: Option<f32>,
}

const GOLDEN: &[Golden] = &[
    // Eight words in Courier-Bold, bevelled by the file's ProfileCoordinate2, around a cube.
    Golden {
        name: "text3_iv",
        model: "simple/text3.iv",
        azimuth: None,
        elevation: None,
    },
    // The question mark is on the back of the open lid, upside down (it reads right when the
    // lid is shut): seen from behind.
    Golden {
        name: "jack_in_the_box_back",
        model: "toys/jackInTheBox.iv",
        azimuth: Some(180.0),
        elevation: Some(15.0),
    },
];

const SIZE: u32 = 256;

fn golden_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden-text")
}

#[test]
fn golden_text_samples() {
    let models = Path::new(MODELS);
    assert!(
        models.is_dir(),
        "the sample models are missing: {MODELS} does not exist; install them \
         (apt-get install inventor-data) — this test must not pass without them"
    );
    let out = Path::new(env!("CARGO_TARGET_TMPDIR")).join("text-golden");
    std::fs::create_dir_all(&out).unwrap_or_else(|e| panic!("{}: {e}", out.display()));
    let dir = golden_dir();
    let bless = blessing();
    if bless {
        std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    }
    let mut errors = Vec::new();
    for g in GOLDEN {
        let mut opts = PrepareOptions::default();
        opts.camera.azimuth = g.azimuth;
        opts.camera.elevation = g.elevation;
        let p = ivray::prepare_file(&models.join(g.model), &opts, 1.0)
            .unwrap_or_else(|e| panic!("{}: {e}", g.name));
        assert!(
            p.warnings.is_empty(),
            "{}: unexpected warnings {:?}",
            g.name,
            p.warnings
        );
        let frame = render(&p, SIZE, SIZE, Shading::Phong);
        let rgb = frame.to_rgb8();
        write_png(&out.join(format!("{}.png", g.name)), SIZE, SIZE, &rgb);
        let path = dir.join(format!("{}.png", g.name));
        if bless {
            write_png(&path, SIZE, SIZE, &rgb);
            continue;
        }
        match read_png(&path) {
            Err(e) => errors.push(format!(
                "{}: no usable reference ({e}); run with IVRAY_BLESS=1 to create it",
                g.name
            )),
            Ok((_, _, reference)) => {
                if let Some(e) = compare(g.name, &rgb, &reference) {
                    errors.push(format!("{e}; the render is in {}", out.display()));
                }
            }
        }
    }
    assert!(errors.is_empty(), "{}", errors.join("\n"));
    let names: Vec<String> = GOLDEN.iter().map(|g| format!("{}.png", g.name)).collect();
    let stale = stale_references(&dir, &names);
    assert!(stale.is_empty(), "references no case checks: {stale:?}");
}

#[test]
fn no_text_leaves_text_out_with_its_box() {
    let doc = parse(
        "Cube { }\n\
         Translation { translation 10 0 0 } Text3 { string \"Hi\" parts ALL }\n\
         Text2 { string \"label\" } AsciiText { string \"x\" }",
    );
    let with = lower(&doc, &LowerOptions::default()).expect("lowers");
    assert_eq!(with.desc.instances.len(), 3, "cube, Text3, AsciiText");
    assert_eq!(with.desc.overlay.labels.len(), 1);
    assert!(with.view_box.expect("a box").1.x > 10.0);
    let opts = LowerOptions {
        text: false,
        ..LowerOptions::default()
    };
    let without = lower(&doc, &opts).expect("lowers");
    assert_eq!(without.desc.instances.len(), 1, "only the cube");
    assert!(without.desc.overlay.labels.is_empty());
    assert_eq!(without.view_box, Some((Vec3::splat(-1.0), Vec3::ONE)));
}
