//! Lines and points: what the lowering hands the overlay (bindings, lighting, DrawStyle
//! LINES/POINTS outlines, tessellations, widths, bad input), and golden images of the SGI
//! samples with wireframes, coastlines and axes.
//!
//! `IVRAY_BLESS=1 cargo test -p ivray --test lines` rewrites the references in
//! `tests/golden-lines/` (look at them before committing). The sample cases need the models
//! under /usr/share/inventor/data/models and fail loudly without them.

mod common;
use common::{blessing, compare, read_png, stale_references, write_png};
use glam::Vec3;
use ivray::{lower, LowerOptions, PrepareOptions};
use render::{Overlay, RenderSettings, SamplerKind};
use std::path::{Path, PathBuf};

fn lowered(body: &str) -> ivray::Lowered {
    let text = format!("#Inventor V2.1 ascii\n{body}");
    let doc = inventor::parse(text.as_bytes(), &Default::default()).expect("scene parses");
    lower(&doc, &LowerOptions::default()).expect("scene lowers")
}

fn overlay(body: &str) -> Overlay {
    lowered(body).desc.overlay
}

fn rgb(c: [f32; 4]) -> [f32; 3] {
    [c[0], c[1], c[2]]
}

const SQUARE: &str = "Coordinate3 { point [ 0 0 0, 1 0 0, 1 1 0, 0 1 0 ] }";

#[test]
fn line_set_segments_and_per_part_colours() {
    // Two polylines of 3 and 2 vertices: segments 0–1, 1–2 and 3–4 (the segment counter runs
    // over the whole set); PER_PART gives colours 0, 1, 2 to the three segments.
    let o = overlay(
        "Coordinate3 { point [ 0 0 0, 1 0 0, 1 1 0, 0 1 0, 0 2 0 ] }
         Material { diffuseColor [ 1 0 0, 0 1 0, 0 0 1 ] }
         MaterialBinding { value PER_PART }
         LineSet { numVertices [ 3, 2 ] }",
    );
    assert_eq!(o.lines.len(), 3);
    let ends: Vec<[Vec3; 2]> = o
        .lines
        .iter()
        .map(|l| [l.ends[0].position, l.ends[1].position])
        .collect();
    assert_eq!(
        ends,
        vec![
            [Vec3::ZERO, Vec3::X],
            [Vec3::X, Vec3::new(1.0, 1.0, 0.0)],
            [Vec3::Y, Vec3::new(0.0, 2.0, 0.0)],
        ]
    );
    let colours: Vec<[[f32; 3]; 2]> = o
        .lines
        .iter()
        .map(|l| [rgb(l.ends[0].color), rgb(l.ends[1].color)])
        .collect();
    assert_eq!(
        colours,
        vec![
            [[1.0, 0.0, 0.0]; 2],
            [[0.0, 1.0, 0.0]; 2],
            [[0.0, 0.0, 1.0]; 2]
        ]
    );
    // Without normals the lines are unlit; width 0 is kept (the overlay draws 1 pixel).
    assert!(o
        .lines
        .iter()
        .all(|l| l.ends.iter().all(|e| e.normal.is_none())));
    assert!(o.lines.iter().all(|l| l.width == 0.0));
}

#[test]
fn indexed_line_set_bindings() {
    let scene = |binding: &str, extra: &str| {
        overlay(&format!(
            "{SQUARE}
             Material {{ diffuseColor [ 1 0 0, 0 1 0, 0 0 1, 1 1 1 ] }}
             MaterialBinding {{ value {binding} }}
             IndexedLineSet {{ coordIndex [ 0, 1, 2, -1, 3, 0 ] {extra} }}"
        ))
    };
    let colours = |o: &Overlay| -> Vec<[[f32; 3]; 2]> {
        o.lines
            .iter()
            .map(|l| [rgb(l.ends[0].color), rgb(l.ends[1].color)])
            .collect()
    };
    const R: [f32; 3] = [1.0, 0.0, 0.0];
    const G: [f32; 3] = [0.0, 1.0, 0.0];
    const B: [f32; 3] = [0.0, 0.0, 1.0];
    const W: [f32; 3] = [1.0, 1.0, 1.0];
    // PER_FACE is per polyline: the first two segments red, the last green.
    assert_eq!(
        colours(&scene("PER_FACE", "")),
        vec![[R, R], [R, R], [G, G]]
    );
    // PER_VERTEX: the vertex counter (−1 not counted): 0, 1, 1, 2 | 3, 4→clamped to 3.
    assert_eq!(
        colours(&scene("PER_VERTEX", "")),
        vec![[R, G], [G, B], [W, W]]
    );
    // PER_VERTEX_INDEXED with the default materialIndex: coordIndex positions.
    assert_eq!(
        colours(&scene("PER_VERTEX_INDEXED", "")),
        vec![[R, G], [G, B], [W, R]]
    );
    // PER_PART_INDEXED: materialIndex per segment.
    assert_eq!(
        colours(&scene("PER_PART_INDEXED", "materialIndex [ 3, 2, 1 ]")),
        vec![[W, W], [B, B], [G, G]]
    );
    // OVERALL: the first colour everywhere.
    assert_eq!(colours(&scene("OVERALL", "")), vec![[R, R]; 3]);
}

#[test]
fn line_sets_with_normals_are_lit_and_carry_width() {
    let o = overlay(&format!(
        "{SQUARE}
         DrawStyle {{ lineWidth 3 pointSize 5 }}
         Normal {{ vector [ 0 0 1 ] }}
         NormalBinding {{ value OVERALL }}
         LineSet {{ numVertices [ 2 ] }}
         PointSet {{ numPoints 2 startIndex 2 }}"
    ));
    assert_eq!(o.lines.len(), 1);
    assert_eq!(o.lines[0].width, 3.0);
    assert!(o.lines[0].ends.iter().all(|e| e.normal == Some(Vec3::Z)));
    assert_eq!(o.points.len(), 2);
    assert_eq!(o.points[0].vertex.position, Vec3::new(1.0, 1.0, 0.0));
    assert_eq!(o.points[0].size, 5.0);
    assert!(o.points.iter().all(|p| p.vertex.normal == Some(Vec3::Z)));
}

#[test]
fn lines_are_placed_in_world_space() {
    // Scale 2 then translation (1, 0, 0): (1, 0, 0) lands at (3, 0, 0); a normal under a
    // non-uniform scale goes by the inverse transpose.
    let o = overlay(&format!(
        "Translation {{ translation 1 0 0 }}
         Scale {{ scaleFactor 2 1 1 }}
         {SQUARE}
         Normal {{ vector [ 1 1 0 ] }}
         NormalBinding {{ value OVERALL }}
         LineSet {{ numVertices [ 2 ] }}"
    ));
    let l = &o.lines[0];
    assert_eq!(l.ends[0].position, Vec3::new(1.0, 0.0, 0.0));
    assert_eq!(l.ends[1].position, Vec3::new(3.0, 0.0, 0.0));
    assert_eq!(l.ends[0].normal, Some(Vec3::new(0.5, 1.0, 0.0)));
}

#[test]
fn drawstyle_lines_draws_polygon_outlines_not_diagonals() {
    // A quad and a triangle: 4 + 3 edges (the quad's triangulation diagonal is not drawn),
    // lit with the generated face normal +z, and no surface instance.
    let l = lowered(
        "DrawStyle { style LINES }
         Coordinate3 { point [ 0 0 0, 1 0 0, 1 1 0, 0 1 0, 2 0 0 ] }
         IndexedFaceSet { coordIndex [ 0, 1, 2, 3, -1, 1, 4, 2, -1 ] }",
    );
    assert!(l.desc.instances.is_empty());
    let o = &l.desc.overlay;
    // The edge 1–2 is shared by both polygons: drawn once.
    assert_eq!(o.lines.len(), 6);
    assert!(o
        .lines
        .iter()
        .all(|s| s.ends.iter().all(|e| e.normal.is_some_and(|n| n.z > 0.99))));
    let diagonal = |a: Vec3, b: Vec3| {
        o.lines.iter().any(|s| {
            let (p, q) = (s.ends[0].position, s.ends[1].position);
            (p == a && q == b) || (p == b && q == a)
        })
    };
    assert!(!diagonal(Vec3::ZERO, Vec3::new(1.0, 1.0, 0.0)));
    assert!(diagonal(Vec3::ZERO, Vec3::X));
    // POINTS: the five vertices.
    let o = overlay(
        "DrawStyle { style POINTS }
         Coordinate3 { point [ 0 0 0, 1 0 0, 1 1 0, 0 1 0, 2 0 0 ] }
         IndexedFaceSet { coordIndex [ 0, 1, 2, 3, -1, 1, 4, 2, -1 ] }",
    );
    assert_eq!((o.lines.len(), o.points.len()), (0, 5));
}

#[test]
fn quad_mesh_and_strips_under_lines() {
    // A 3×2 QuadMesh (3 rows of 2): 2 quads, grid edges 3 horizontal + 2·2 vertical = 7.
    let o = overlay(
        "DrawStyle { style LINES }
         Coordinate3 { point [ 0 0 0, 1 0 0, 0 1 0, 1 1 0, 0 2 0, 1 2 0 ] }
         QuadMesh { verticesPerRow 2 verticesPerColumn 3 }",
    );
    assert_eq!(o.lines.len(), 7);
    // A strip of 4 vertices: two triangles, every triangle edge: 5.
    let o = overlay(
        "DrawStyle { style LINES }
         Coordinate3 { point [ 0 0 0, 1 0 0, 0 1 0, 1 1 0 ] }
         TriangleStripSet { numVertices [ 4 ] }",
    );
    assert_eq!(o.lines.len(), 5);
}

#[test]
fn analytic_shapes_under_lines_use_sgi_tessellation() {
    // Cube: 6 quads, 12 distinct edges.
    assert_eq!(overlay("DrawStyle { style LINES } Cube {}").lines.len(), 12);
    assert_eq!(
        overlay("DrawStyle { style POINTS } Cube {}").points.len(),
        8
    );
    // Cylinder, 16 sides, one section: per side a vertical edge, a diagonal, a top and a
    // bottom rim edge and a spoke on each cap: 16·6 = 96 edges; vertices 2·16 + 2 centres.
    assert_eq!(
        overlay("DrawStyle { style LINES } Cylinder {}").lines.len(),
        96
    );
    assert_eq!(
        overlay("DrawStyle { style POINTS } Cylinder {}")
            .points
            .len(),
        34
    );
    // Cone: side edges apex–rim (16), rim (16), bottom spokes (16).
    assert_eq!(overlay("DrawStyle { style LINES } Cone {}").lines.len(), 48);
    // Sphere, depth 5: each octant's triangular grid has 3·5·6/2 = 45 edges, of which the
    // 3·5 on its border are shared with a neighbour: 8·(45 − 15) + 12·5 = 300 edges, and
    // 4·5² + 2 = 102 vertices.
    let s = overlay("DrawStyle { style LINES } Sphere { radius 2 }");
    assert_eq!(s.lines.len(), 300);
    assert_eq!(
        overlay("DrawStyle { style POINTS } Sphere {}").points.len(),
        102
    );
    // Every vertex is on the sphere; chords lie inside it by their slack.
    for l in &s.lines {
        for e in &l.ends {
            assert!((e.position.length() - 2.0).abs() < 1e-5);
        }
        let mid = 0.5 * (l.ends[0].position + l.ends[1].position);
        let sagitta = 2.0 - mid.length();
        assert!(
            (sagitta - l.depth_slack).abs() < 1e-5,
            "{sagitta} vs {}",
            l.depth_slack
        );
    }
    // Per-part colours: a cube with PER_FACE colours has red front edges.
    let o = overlay(
        "Material { diffuseColor [ 1 0 0, 0 1 0, 0 0 1, 1 1 0, 0 1 1, 1 0 1 ] }
         MaterialBinding { value PER_FACE }
         DrawStyle { style LINES }
         Cube {}",
    );
    assert_eq!(rgb(o.lines[0].ends[0].color), [1.0, 0.0, 0.0]);
}

#[test]
fn bad_input_is_clamped_or_skipped_with_warnings() {
    // Indices out of range clamp to the last coordinate (with a warning); a LineSet with no
    // coordinates draws nothing; NaN points are dropped; huge widths warn.
    let l = lowered(&format!(
        "{SQUARE}
         DrawStyle {{ lineWidth 1e30 }}
         IndexedLineSet {{ coordIndex [ 0, 99, -1, -7, 1 ] }}
         Coordinate4 {{ point [ 0 0 0 1, 1 0 0 0, 1 1 1 1 ] }}
         LineSet {{ numVertices [ 3, 9 ] }}
         Coordinate3 {{ point [ ] }}
         LineSet {{ }}
         PointSet {{ numPoints 5 }}
         IndexedLineSet {{ coordIndex [ 0, 1 ] }}"
    ));
    let o = &l.desc.overlay;
    let w = l.warnings.join("\n");
    assert!(w.contains("coordinate index out of range"), "{w}");
    assert!(w.contains("above the 64 pixels"), "{w}");
    assert!(w.contains("NaN"), "{w}");
    // The first set: 0–(99 → 3), then −7 ends the polyline (as any negative index ends a
    // polygon) and 1 is alone. The LineSet's segments both touch the point at infinity
    // (w = 0) and are dropped; its run of 9 has no coordinates left. The rest have none.
    assert_eq!(o.lines.len(), 1);
    assert!(o
        .lines
        .iter()
        .all(|s| s.ends.iter().all(|e| e.position.is_finite())));
}

#[test]
fn a_scene_of_lines_only_renders() {
    let doc = inventor::parse(
        format!(
            "#Inventor V2.1 ascii\n\
             PerspectiveCamera {{ position 0.5 0.5 3 }}\n\
             {SQUARE} DrawStyle {{ lineWidth 2 }} BaseColor {{ rgb 1 1 0 }}\n\
             LineSet {{ numVertices [ 4 ] }}"
        )
        .as_bytes(),
        &Default::default(),
    )
    .expect("parses");
    let p = ivray::prepare(&doc, None, &PrepareOptions::default(), 1.0).expect("prepares");
    let s = RenderSettings {
        width: 64,
        height: 64,
        ..RenderSettings::default()
    };
    let f = render::render(&p.scene, &p.camera, &s, &|_| {}).expect("renders");
    let yellow = f.color.iter().filter(|c| **c == [1.0, 1.0, 0.0]).count();
    assert!(yellow > 40, "{yellow} yellow pixels");
}

// ---- Golden images of the samples -------------------------------------------------------

const MODELS: &str = "/usr/share/inventor/data/models";

fn golden_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden-lines")
}

/// Renders a sample at 160×160 with 4 jittered samples (the viewer's view-all camera) and
/// compares it with its reference; returns the frame's 8-bit pixels.
fn golden(name: &str, model: &str) -> Vec<u8> {
    let path = Path::new(MODELS).join(model);
    assert!(
        path.exists(),
        "{} is missing: install the SGI sample models (inventor-data)",
        path.display()
    );
    let p = ivray::prepare_file(&path, &PrepareOptions::default(), 1.0)
        .unwrap_or_else(|e| panic!("{name}: {e}"));
    let s = RenderSettings {
        width: 160,
        height: 160,
        spp: 4,
        sampler: SamplerKind::Jittered,
        seed: 3,
        ..RenderSettings::default()
    };
    let f = render::render(&p.scene, &p.camera, &s, &|_| {}).expect("renders");
    let rgb = f.to_rgb8();
    let reference = golden_dir().join(format!("{name}.png"));
    let out = Path::new(env!("CARGO_TARGET_TMPDIR")).join("lines-golden");
    std::fs::create_dir_all(&out).expect("scratch folder");
    write_png(&out.join(format!("{name}.png")), 160, 160, &rgb);
    if blessing() {
        std::fs::create_dir_all(golden_dir()).expect("golden folder");
        write_png(&reference, 160, 160, &rgb);
    } else {
        let (w, h, want) = read_png(&reference)
            .unwrap_or_else(|e| panic!("{name}: no reference ({e}); bless with IVRAY_BLESS=1"));
        assert_eq!((w, h), (160, 160));
        if let Some(msg) = compare(name, &rgb, &want) {
            panic!("{name}: {msg} (render in {})", out.display());
        }
    }
    rgb
}

fn count(rgb: &[u8], want: [u8; 3]) -> usize {
    rgb.chunks(3).filter(|p| *p == want).count()
}

#[test]
fn golden_three_wireframes() {
    // simple/three.iv: BASE_COLOR, the wireframe copy drawn in BaseColor (1, 0, 0.2) with
    // lineWidth 2: its unlit colour appears on many pixels.
    let rgb = golden("three", "simple/three.iv");
    assert!(count(&rgb, [255, 0, 51]) > 200);
}

#[test]
fn golden_coasts() {
    let rgb = golden("coasts", "geography/coasts.iv");
    assert!(rgb.iter().any(|&c| c > 0));
}

#[test]
fn golden_axis() {
    // simple/axis.iv: the three axes in red, green and blue (PER_PART, unlit), 2 pixels wide;
    // the z axis points almost at the eye, so it is short on screen. Only pixels whose four
    // samples are all covered count (the line edges are partly covered).
    let rgb = golden("axis", "simple/axis.iv");
    for (c, least) in [([255, 0, 0], 40), ([0, 255, 0], 40), ([0, 0, 255], 5)] {
        assert!(count(&rgb, c) >= least, "{c:?}: {}", count(&rgb, c));
    }
}

#[test]
fn every_reference_has_a_case() {
    let names: Vec<String> = ["three", "coasts", "axis"]
        .iter()
        .map(|n| format!("{n}.png"))
        .collect();
    let stale = stale_references(&golden_dir(), &names);
    assert!(stale.is_empty(), "references without a case: {stale:?}");
}

#[test]
fn the_fuzz_seed_of_lines_renders_in_both_models() {
    // fuzz/seeds/render/lines.iv: every binding, widths from 0 to 1e30, a segment through
    // the eye plane, indices out of range, LINES/POINTS over every shape kind.
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/seeds/render/lines.iv");
    let p = ivray::prepare_file(&path, &PrepareOptions::default(), 1.2).expect("prepares");
    assert!(!p.scene.desc().overlay.lines.is_empty());
    assert!(!p.scene.desc().overlay.points.is_empty());
    for shading in [render::Shading::Phong, render::Shading::Raytrace] {
        let s = RenderSettings {
            width: 12,
            height: 10,
            spp: 4,
            sampler: SamplerKind::Jittered,
            shading,
            aovs: render::Aovs {
                depth: true,
                normal: true,
                id: true,
                albedo: true,
            },
            ..RenderSettings::default()
        };
        let f = render::render(&p.scene, &p.camera, &s, &|_| {}).expect("renders");
        assert!(f.color.iter().flatten().all(|c| c.is_finite()));
        render::trace_pixel(&p.scene, &p.camera, &s, 6, 5).expect("traces a pixel");
    }
}
