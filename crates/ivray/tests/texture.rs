//! Textures through the whole pipeline: Texture2 and the texture-coordinate nodes as lowered,
//! texels at known pixels of rendered frames, texture files (found, missing, outside the
//! scene's folder, hostile), and golden images of the SGI samples that use textures.
//!
//! `IVRAY_BLESS=1 cargo test -p ivray --test texture` rewrites the references in
//! `tests/golden-texture/` (look at them first); every run writes its renders to
//! `target/tmp/texture-golden/`. The sample cases need /usr/share/inventor/data/models
//! (CI installs it) and fail loudly without it.

mod common;
use common::{blessing, compare, read_png, stale_references, write_png};
use ivray::render::{self, Frame, RenderSettings, SamplerKind, Shading, TexGen, TextureModel};
use ivray::{LowerOptions, Lowered, PrepareOptions};
use std::path::{Path, PathBuf};

const MODELS: &str = "/usr/share/inventor/data/models";

fn parse(src: &str) -> inventor::Document {
    let text = format!("#Inventor V2.1 ascii\n{src}");
    inventor::parse(text.as_bytes(), &Default::default())
        .unwrap_or_else(|e| panic!("test scene does not parse: {e}"))
}

fn lowered(src: &str) -> Lowered {
    ivray::lower(&parse(src), &LowerOptions::default())
        .unwrap_or_else(|e| panic!("lowering failed: {e}"))
}

fn settings(w: u32, h: u32, shading: Shading) -> RenderSettings {
    RenderSettings {
        width: w,
        height: h,
        spp: 1,
        sampler: SamplerKind::Regular,
        shading,
        ..Default::default()
    }
}

fn render_doc(doc: &inventor::Document, s: &RenderSettings) -> (Frame, Vec<String>) {
    let p = ivray::prepare(
        doc,
        None,
        &PrepareOptions::default(),
        s.width as f32 / s.height as f32,
    )
    .unwrap_or_else(|e| panic!("prepare failed: {e}"));
    let f = render::render(&p.scene, &p.camera, s, &|_| {})
        .unwrap_or_else(|e| panic!("render failed: {e}"));
    (f, p.warnings)
}

fn px(f: &Frame, x: u32, y: u32) -> [u8; 3] {
    let rgb = f.to_rgb8();
    let i = 3 * (y * f.width + x) as usize;
    [rgb[i], rgb[i + 1], rgb[i + 2]]
}

/// A 2×2 RGB texture: bottom row red, green; top row blue, white.
const IMAGE_2X2: &str = "image 2 2 3 0xff0000 0x00ff00 0x0000ff 0xffffff";

/// A unit quad [−1, 1]² in z = 0 with corner coordinates (0,0)…(1,1), seen head-on by an
/// orthographic camera 2 high: with 2×2 pixels each pixel centre is a texel centre.
fn quad_scene(texture: &str, extra: &str) -> String {
    format!(
        "OrthographicCamera {{ position 0 0 5 height 2 }}
         LightModel {{ model BASE_COLOR }}
         BaseColor {{ rgb 1 1 1 }}
         Texture2 {{ {texture} }}
         {extra}
         Coordinate3 {{ point [ -1 -1 0, 1 -1 0, 1 1 0, -1 1 0 ] }}
         TextureCoordinate2 {{ point [ 0 0, 1 0, 1 1, 0 1 ] }}
         IndexedFaceSet {{ coordIndex [ 0, 1, 2, 3, -1 ] }}"
    )
}

#[test]
fn a_2x2_texture_shows_its_texels_at_known_pixels() {
    let (f, warnings) = render_doc(
        &parse(&quad_scene(IMAGE_2X2, "")),
        &settings(2, 2, Shading::Phong),
    );
    assert!(warnings.is_empty(), "{warnings:?}");
    // Image rows run bottom-up; frame rows top-down.
    assert_eq!(px(&f, 0, 1), [255, 0, 0]);
    assert_eq!(px(&f, 1, 1), [0, 255, 0]);
    assert_eq!(px(&f, 0, 0), [0, 0, 255]);
    assert_eq!(px(&f, 1, 0), [255, 255, 255]);
    // The recursive model textures its camera rays with the same footprints.
    let doc = parse(&quad_scene(IMAGE_2X2, ""));
    let (rt, _) = render_doc(&doc, &settings(2, 2, Shading::Raytrace));
    assert_eq!(rt.to_rgb8(), f.to_rgb8());
    // 4×4 pixels: centres at s = 1/8, 3/8, 5/8, 7/8. With CLAMP the outer ones are the edge
    // texels; s = 3/8 is ¾ of texel 0 and ¼ of texel 1 (bilinear): red 191, green 64.
    let doc = parse(&quad_scene(
        &format!("{IMAGE_2X2} wrapS CLAMP wrapT CLAMP"),
        "",
    ));
    let (f, _) = render_doc(&doc, &settings(4, 4, Shading::Phong));
    assert_eq!(px(&f, 0, 3), [255, 0, 0]);
    assert_eq!(px(&f, 1, 3), [191, 64, 0]);
    assert_eq!(px(&f, 3, 0), [255, 255, 255]);
    // REPEAT blends the far column in at the edge: s = 1/8 is ¾ texel 0, ¼ texel 1 (wrapped).
    let doc = parse(&quad_scene(&format!("{IMAGE_2X2} wrapT CLAMP"), ""));
    let (f, _) = render_doc(&doc, &settings(4, 4, Shading::Phong));
    assert_eq!(px(&f, 0, 3), [191, 64, 0]);
}

#[test]
fn a_minified_checkerboard_is_grey_not_aliased() {
    // A 64×64 one-texel checkerboard on the quad, seen by 8×8 pixels of one sample: each
    // pixel's footprint is 8 texels, level 3, whose texels each average an 8×8 block of the
    // checkerboard: 0.5 (stored as 128). Point sampling would give black and white.
    let texels: Vec<String> = (0..64 * 64)
        .map(|i| {
            if (i % 64 + i / 64) % 2 == 0 {
                "0x0"
            } else {
                "0xff"
            }
            .to_string()
        })
        .collect();
    let image = format!("image 64 64 1 {}", texels.join(" "));
    let (f, _) = render_doc(
        &parse(&quad_scene(&image, "")),
        &settings(8, 8, Shading::Phong),
    );
    for y in 0..8 {
        for x in 0..8 {
            assert_eq!(px(&f, x, y), [128; 3], "pixel {x}, {y}");
        }
    }
    // At 32×32 a pixel spans 2 texels: level 1, still grey.
    let (f, _) = render_doc(
        &parse(&quad_scene(&image, "")),
        &settings(32, 32, Shading::Phong),
    );
    assert_eq!(px(&f, 5, 9), [128; 3]);
    // At 64×64 a pixel is a texel: level 0, black and white again.
    let (f, _) = render_doc(
        &parse(&quad_scene(&image, "")),
        &settings(64, 64, Shading::Phong),
    );
    let (a, b) = (px(&f, 0, 63), px(&f, 1, 63));
    assert_eq!((a, b), ([0; 3], [255; 3]));
}

#[test]
fn plane_mapping_and_texture_matrix_on_a_cube() {
    // The front face of a default Cube fills the view. TextureCoordinatePlane s = x/2,
    // t = y/2 (no offset in SGI's plane): pixel centres (±0.5, ±0.5) get s, t = ±0.25, which
    // REPEAT takes to 0.25 or 0.75.
    let scene = |extra: &str| {
        format!(
            "OrthographicCamera {{ position 0 0 5 height 2 }}
             LightModel {{ model BASE_COLOR }} BaseColor {{ rgb 1 1 1 }}
             Texture2 {{ {IMAGE_2X2} }} {extra} Cube {{ }}"
        )
    };
    let plane = "TextureCoordinatePlane { directionS 0.5 0 0 directionT 0 0.5 0 }";
    let (f, _) = render_doc(&parse(&scene(plane)), &settings(2, 2, Shading::Phong));
    // Bottom left (s, t) = (0.75, 0.75): white; bottom right (0.25, 0.75): blue; top left
    // (0.75, 0.25): green; top right (0.25, 0.25): red.
    assert_eq!(px(&f, 0, 1), [255, 255, 255]);
    assert_eq!(px(&f, 1, 1), [0, 0, 255]);
    assert_eq!(px(&f, 0, 0), [0, 255, 0]);
    assert_eq!(px(&f, 1, 0), [255, 0, 0]);
    // Without the plane the Cube's own mapping: the whole image on the face, upright.
    let (f, _) = render_doc(&parse(&scene("")), &settings(2, 2, Shading::Phong));
    assert_eq!(px(&f, 0, 1), [255, 0, 0]);
    assert_eq!(px(&f, 1, 0), [255, 255, 255]);
    // A Texture2Transform translating by (0.5, 0) swaps the columns.
    let (f, _) = render_doc(
        &parse(&scene("Texture2Transform { translation 0.5 0 }")),
        &settings(2, 2, Shading::Phong),
    );
    assert_eq!(px(&f, 0, 1), [0, 255, 0]);
    assert_eq!(px(&f, 1, 1), [255, 0, 0]);
}

#[test]
fn models_on_a_lit_colour() {
    // BASE_COLOR with rgb 0.5 0.5 0.5 under each model, texel (1, 0, 0) at the bottom left.
    let scene = |model: &str| {
        quad_scene(
            &format!("{IMAGE_2X2} model {model} blendColor 0 0 1"),
            "BaseColor { rgb 0.5 0.5 0.5 }",
        )
    };
    let at = |model: &str| {
        px(
            &render_doc(&parse(&scene(model)), &settings(2, 2, Shading::Phong)).0,
            0,
            1,
        )
    };
    // MODULATE: 0.5·(1, 0, 0).
    assert_eq!(at("MODULATE"), [128, 0, 0]);
    // DECAL (RGB): the texel.
    assert_eq!(at("DECAL"), [255, 0, 0]);
    // BLEND: 0.5·(1 − C_t) + (0, 0, 1)·C_t = (0, 0.5, 0.5).
    assert_eq!(at("BLEND"), [0, 128, 128]);
}

#[test]
fn texture_alpha_is_transparency() {
    // A 1×1 luminance-alpha texture (white, alpha 0x40) on a quad in front of a red one:
    // MODULATE takes A = 1·0.25, so the pixel is 0.25·white + 0.75·red.
    let src = "OrthographicCamera { position 0 0 5 height 2 }
         LightModel { model BASE_COLOR }
         Separator { BaseColor { rgb 1 0 0 } Translation { translation 0 0 -1 } Cube { width 4 height 4 depth 0.1 } }
         BaseColor { rgb 1 1 1 }
         Texture2 { image 1 1 2 0xff40 }
         Coordinate3 { point [ -1 -1 0, 1 -1 0, 1 1 0, -1 1 0 ] }
         IndexedFaceSet { coordIndex [ 0, 1, 2, 3, -1 ] }";
    let (f, _) = render_doc(&parse(src), &settings(2, 2, Shading::Phong));
    let want = (0.25f32 * 255.0 + 0.75 * 255.0).round() as u8;
    let g = (0.25f32 * 255.0).round() as u8;
    assert_eq!(px(&f, 0, 0), [want, g, g]);
    // The recursive model sees the same τ (and shadows through it would too).
    let (f, _) = render_doc(&parse(src), &settings(2, 2, Shading::Raytrace));
    assert_eq!(px(&f, 0, 0), [want, g, g]);
}

#[test]
fn texture_nodes_lower_into_the_material() {
    let l = lowered(
        "Texture2 { image 1 1 1 0x80 model DECAL blendColor 0.1 0.2 0.3 wrapS CLAMP }
         Texture2Transform { translation 0.5 0 scaleFactor 2 2 }
         Texture2Transform { rotation 1.5707964 }
         Sphere { }
         TextureCoordinatePlane { directionS 0 0 1 directionT 1 0 0 }
         Cube { }
         TextureCoordinateEnvironment { }
         Cone { }
         TextureCoordinateDefault { }
         Texture2 { }
         Cylinder { }",
    );
    let tex = |i: usize| l.desc.materials[l.desc.instances[i].material.0 as usize].texture;
    let t = tex(0).expect("the sphere is textured");
    assert_eq!(t.model, TextureModel::Decal);
    assert_eq!(t.blend_color.to_array(), [0.1, 0.2, 0.3]);
    assert_eq!(t.coords, TexGen::Shape);
    assert_eq!(l.desc.textures.len(), 1);
    assert_eq!(l.desc.textures[0].wrap_s, render::Wrap::Clamp);
    assert_eq!(l.desc.textures[0].wrap_t, render::Wrap::Repeat);
    // The matrices accumulate, the later applied first: (1, 0) rotates to (0, 1), then
    // scales to (0, 2), then moves to (0.5, 2).
    let p = t.matrix.transform_point2(glam::Vec2::new(1.0, 0.0));
    assert!((p - glam::Vec2::new(0.5, 2.0)).length() < 1e-5, "{p}");
    assert_eq!(
        tex(1).map(|t| t.coords),
        Some(TexGen::Plane {
            s: glam::Vec3::Z,
            t: glam::Vec3::X
        })
    );
    assert_eq!(tex(2).map(|t| t.coords), Some(TexGen::SphereMap));
    // An empty Texture2 turns texturing off.
    assert_eq!(tex(3), None);
}

#[test]
fn texture_coordinates_of_vertex_shapes() {
    // PER_VERTEX_INDEXED (the default) through textureCoordIndex.
    let l = lowered(
        "Texture2 { image 1 1 1 0xff }
         Coordinate3 { point [ 0 0 0, 1 0 0, 1 1 0 ] }
         TextureCoordinate2 { point [ 0.1 0.2, 0.3 0.4, 0.5 0.6 ] }
         IndexedFaceSet { coordIndex [ 0, 1, 2, -1 ] textureCoordIndex [ 2, 1, 0, -1 ] }",
    );
    let m = &l.desc.meshes[0];
    let corner = |k: usize| m.uvs[m.corner_uvs[0][k] as usize];
    assert_eq!(m.triangles[0], [0, 1, 2]);
    assert_eq!(
        [corner(0), corner(1), corner(2)],
        [[0.5, 0.6], [0.3, 0.4], [0.1, 0.2]]
    );
    // PER_VERTEX: the running vertex counter; a VertexProperty's texCoord overrides the state.
    let l = lowered(
        "Texture2 { image 1 1 1 0xff }
         TextureCoordinateBinding { value PER_VERTEX }
         TextureCoordinate2 { point [ 9 9, 9 9, 9 9 ] }
         IndexedFaceSet { coordIndex [ 2, 1, 0, -1 ]
           vertexProperty VertexProperty { vertex [ 0 0 0, 1 0 0, 1 1 0 ] texCoord [ 0 0, 1 0, 1 1 ] } }",
    );
    let m = &l.desc.meshes[0];
    let corner = |k: usize| m.uvs[m.corner_uvs[0][k] as usize];
    assert_eq!(
        [corner(0), corner(1), corner(2)],
        [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]
    );
    // No coordinates: SGI's box rule. The box is 4 (x) × 1 (y) × 2 (z) from (0, 0, 0): s = x/4,
    // t = z/4.
    let l = lowered(
        "Texture2 { image 1 1 1 0xff }
         Coordinate3 { point [ 0 0 0, 4 0 0, 4 1 2 ] }
         FaceSet { numVertices 3 }",
    );
    let m = &l.desc.meshes[0];
    let mut got: Vec<[f32; 2]> = (0..3).map(|k| m.uvs[m.corner_uvs[0][k] as usize]).collect();
    got.sort_by(|a, b| a.partial_cmp(b).unwrap());
    assert_eq!(got, [[0.0, 0.0], [1.0, 0.0], [1.0, 0.5]]);
    // Untextured meshes carry no coordinates.
    let l = lowered("Coordinate3 { point [ 0 0 0, 1 0 0, 1 1 0 ] } FaceSet { numVertices 3 }");
    assert!(l.desc.meshes[0].uvs.is_empty() && l.desc.meshes[0].corner_uvs.is_empty());
}

#[test]
fn a_textured_nurbs_surface_takes_its_parameters() {
    let l = lowered(
        "Texture2 { image 1 1 1 0xff }
         Coordinate3 { point [ 0 0 0, 2 0 0, 0 1 0, 2 1 0 ] }
         NurbsSurface { numUControlPoints 2 numVControlPoints 2
                        uKnotVector [ 0, 0, 4, 4 ] vKnotVector [ 1, 1, 2, 2 ] }",
    );
    let m = &l.desc.meshes[0];
    assert_eq!(m.corner_uvs.len(), m.triangles.len());
    // A bilinear patch: u along x over [0, 2], v along y; the parameters, normalised to
    // [0, 1], are the texture coordinates, so each vertex's s = x/2 and t = y.
    for (p, uv) in m.positions.iter().zip(&m.uvs) {
        assert!(
            (uv[0] - p.x / 2.0).abs() < 1e-5 && (uv[1] - p.y).abs() < 1e-5,
            "{p} {uv:?}"
        );
    }
}

/// A scratch folder under target/tmp.
fn scratch(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("texture-files")
        .join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap_or_else(|e| panic!("{}: {e}", d.display()));
    d
}

fn png_2x2() -> Vec<u8> {
    // Top row blue, white; bottom row red, green (PNG rows run top-down).
    let mut out = Vec::new();
    let mut enc = png::Encoder::new(&mut out, 2, 2);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut w = enc.write_header().unwrap();
    w.write_image_data(&[0, 0, 255, 255, 255, 255, 255, 0, 0, 0, 255, 0])
        .unwrap();
    drop(w);
    out
}

fn prepare_file(path: &Path, allow_outside: bool) -> ivray::Prepared {
    let mut opts = PrepareOptions::default();
    opts.read.allow_outside_includes = allow_outside;
    ivray::prepare_file(path, &opts, 1.0).unwrap_or_else(|e| panic!("prepare failed: {e}"))
}

#[test]
fn texture_files_resolve_like_includes() {
    let dir = scratch("resolve");
    std::fs::create_dir_all(dir.join("scene/maps")).unwrap();
    std::fs::write(dir.join("scene/maps/checker.png"), png_2x2()).unwrap();
    std::fs::write(dir.join("outside.png"), png_2x2()).unwrap();
    let scene = |name: &str| quad_scene(&format!("filename \"{name}\""), "");
    let write = |file: &str, name: &str| {
        let p = dir.join("scene").join(file);
        std::fs::write(&p, format!("#Inventor V2.1 ascii\n{}", scene(name))).unwrap();
        p
    };
    let s = settings(2, 2, Shading::Phong);
    // Found relative to the scene's folder: the image's texels, bottom row first.
    let p = prepare_file(&write("a.iv", "maps/checker.png"), false);
    assert!(p.warnings.is_empty(), "{:?}", p.warnings);
    let f = render::render(&p.scene, &p.camera, &s, &|_| {}).unwrap();
    assert_eq!(px(&f, 0, 1), [255, 0, 0]);
    assert_eq!(px(&f, 1, 0), [255, 255, 255]);
    // Missing: a warning naming the file, and the material's white.
    let p = prepare_file(&write("b.iv", "maps/none.png"), false);
    assert!(
        p.warnings
            .iter()
            .any(|w| w.contains("maps/none.png") && w.contains("not found")),
        "{:?}",
        p.warnings
    );
    let f = render::render(&p.scene, &p.camera, &s, &|_| {}).unwrap();
    assert_eq!(px(&f, 0, 1), [255, 255, 255]);
    // Outside the scene's folder: refused without the opt-in, read with it.
    let p = prepare_file(&write("c.iv", "../outside.png"), false);
    assert!(
        p.warnings
            .iter()
            .any(|w| w.contains("../outside.png") && w.contains("outside")),
        "{:?}",
        p.warnings
    );
    let p = prepare_file(&write("c.iv", "../outside.png"), true);
    assert!(p.warnings.is_empty(), "{:?}", p.warnings);
    // Not an image: a warning, no panic.
    std::fs::write(dir.join("scene/maps/bad.png"), b"\x89PNG\r\n\x1a\nnonsense").unwrap();
    let p = prepare_file(&write("d.iv", "maps/bad.png"), false);
    assert!(
        p.warnings.iter().any(|w| w.contains("maps/bad.png")),
        "{:?}",
        p.warnings
    );
}

#[test]
fn a_hostile_image_file_is_a_warning_without_allocating() {
    // An SGI header declaring 65535 × 65535 × 4 (17 GB) and nothing else.
    let dir = scratch("hostile");
    let mut h = vec![0u8; 512];
    h[0..2].copy_from_slice(&[0x01, 0xda]);
    h[3] = 1;
    h[4..6].copy_from_slice(&3u16.to_be_bytes());
    for (o, v) in [(6, 65535u16), (8, 65535), (10, 4)] {
        h[o..o + 2].copy_from_slice(&v.to_be_bytes());
    }
    std::fs::write(dir.join("huge.rgb"), &h).unwrap();
    let p = dir.join("s.iv");
    std::fs::write(
        &p,
        format!(
            "#Inventor V2.1 ascii\n{}",
            quad_scene("filename \"huge.rgb\"", "")
        ),
    )
    .unwrap();
    let prepared = prepare_file(&p, false);
    assert!(
        prepared
            .warnings
            .iter()
            .any(|w| w.contains("huge.rgb") && w.contains("65535×65535")),
        "{:?}",
        prepared.warnings
    );
}

/// A golden case: a sample model at 160² with 4 jittered samples.
struct Case {
    name: &'static str,
    path: &'static str,
}

const CASES: &[Case] = &[
    Case {
        name: "texture",
        path: "simple/texture.iv",
    },
    Case {
        name: "table",
        path: "furniture/table.iv",
    },
    Case {
        name: "top",
        path: "toys/top.iv",
    },
    Case {
        name: "glider",
        path: "scenes/glider.iv",
    },
];

#[test]
fn golden_images_of_the_textured_samples() {
    let models = Path::new(MODELS);
    assert!(
        models.is_dir(),
        "{MODELS} is missing: install the SGI sample models (inventor-data) to run this test"
    );
    let refs = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden-texture");
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("texture-golden");
    std::fs::create_dir_all(&out).unwrap();
    if blessing() {
        std::fs::create_dir_all(&refs).unwrap();
    }
    let mut failures = Vec::new();
    for case in CASES {
        let p = ivray::prepare_file(&models.join(case.path), &PrepareOptions::default(), 1.0)
            .unwrap_or_else(|e| panic!("{}: {e}", case.path));
        let s = RenderSettings {
            width: 160,
            height: 160,
            spp: 4,
            sampler: SamplerKind::Jittered,
            seed: 3,
            shading: Shading::Phong,
            ..Default::default()
        };
        let f = render::render(&p.scene, &p.camera, &s, &|_| {}).unwrap();
        assert!(
            !p.scene.desc().textures.is_empty(),
            "{}: no texture lowered",
            case.path
        );
        let rgb = f.to_rgb8();
        let file = format!("{}.png", case.name);
        write_png(&out.join(&file), f.width, f.height, &rgb);
        if blessing() {
            write_png(&refs.join(&file), f.width, f.height, &rgb);
            continue;
        }
        match read_png(&refs.join(&file)) {
            Ok((w, h, reference)) if (w, h) == (f.width, f.height) => {
                if let Some(msg) = compare(case.name, &rgb, &reference) {
                    failures.push(msg);
                }
            }
            Ok((w, h, _)) => failures.push(format!("{}: reference is {w}×{h}", case.name)),
            Err(e) => failures.push(format!("{e} (bless with IVRAY_BLESS=1)")),
        }
    }
    if !blessing() {
        let names: Vec<String> = CASES.iter().map(|c| format!("{}.png", c.name)).collect();
        let stale = stale_references(&refs, &names);
        assert!(stale.is_empty(), "references no case checks: {stale:?}");
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
