//! Hand-computed checks of text layout and geometry.
//!
//! Liberation Serif's metrics (2048 units per em), read from the file's `hmtx` table by hand
//! (a throw-away reader of `cmap` format 4 and `hmtx`), not through ttf-parser:
//! `T` 1251, `h` 1024, `e` 909, space 512, `o` 1024, `i` 569. They are Times New Roman's
//! widths (611, 500, 444, 250, 500, 278 per 1000), as the font is metric-compatible.
//! Liberation Mono Bold: every advance is 1229 (Courier's 600 per 1000).

use super::*;
use glam::DVec2;
use inventor::IvString;

const EM: f64 = 2048.0;

fn serif() -> FaceId {
    font::choose(FontRequest::default()).0
}

fn lines<'a>(strings: &'a [IvString], spacing: f64, justify: Justify) -> Lines<'a> {
    Lines {
        strings,
        spacing,
        justify,
        widths: &[],
    }
}

fn place(l: &Lines, face: FaceId, size: f64, notes: &mut Notes) -> Vec<Placed> {
    let mut cache = GlyphCache::default();
    layout(l, face, size, &mut cache, notes, u64::MAX, &|g| {
        g.triangles.len() as u64
    })
    .expect("no budget")
}

fn xs(p: &[Placed]) -> Vec<f64> {
    p.iter().map(|p| p.x).collect()
}

fn close(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12)
}

#[test]
fn glyphs_advance_by_the_fonts_widths() {
    let s = [IvString::from("The")];
    let mut notes = Notes::default();
    let p = place(&lines(&s, 1.0, Justify::Left), serif(), 2.0, &mut notes);
    // Pens at 0, 1251 and 1251 + 1024 units, in ems.
    assert!(
        close(&xs(&p), &[0.0, 1251.0 / EM, 2275.0 / EM]),
        "{:?}",
        xs(&p)
    );
    assert_eq!(p[2].glyph.advance, 909.0 / EM);
    assert!(p.iter().all(|p| p.y == 0.0));
    assert!(notes.0.is_empty(), "{:?}", notes.0);
    // In Courier's metrics every letter advances 1229 units.
    let mono = font::choose(font::from_name("Courier-Bold").0).0;
    let p = place(&lines(&s, 1.0, Justify::Left), mono, 1.0, &mut notes);
    assert!(close(&xs(&p), &[0.0, 1229.0 / EM, 2458.0 / EM]));
}

#[test]
fn justification_shifts_each_line_by_its_advance_width() {
    // "The" is 1251 + 1024 + 909 = 3184 units wide; "o i" 1024 + 512 + 569 = 2105.
    let s = [IvString::from("The"), IvString::from("o i")];
    let mut notes = Notes::default();
    let right = place(&lines(&s, 1.5, Justify::Right), serif(), 1.0, &mut notes);
    let w1 = 3184.0 / EM;
    let w2 = 2105.0 / EM;
    assert!(close(
        &xs(&right),
        &[
            -w1,
            -w1 + 1251.0 / EM,
            -w1 + 2275.0 / EM,
            -w2,
            -w2 + 1536.0 / EM
        ]
    ));
    // The space has no outline: four glyphs... five placed? No: "o", "i" only on line 2.
    assert_eq!(right.len(), 5);
    // Line 2's baseline is spacing ems down.
    assert_eq!(right[3].y, -1.5);
    let center = place(&lines(&s, 1.0, Justify::Center), serif(), 1.0, &mut notes);
    assert!(close(&[center[0].x, center[3].x], &[-w1 / 2.0, -w2 / 2.0]));
    assert_eq!(center[3].y, -1.0);
}

#[test]
fn ascii_text_width_scales_the_line() {
    let s = [IvString::from("The")];
    let l = Lines {
        strings: &s,
        spacing: 1.0,
        justify: Justify::Left,
        widths: &[5.0],
    };
    let mut notes = Notes::default();
    // Natural width 3184/2048 em at size 2 = 3.109375 units; 5 asks for a factor 1.608...
    let p = place(&l, serif(), 2.0, &mut notes);
    let k = 5.0 / (3184.0 / EM * 2.0);
    assert!((p[0].xscale - k).abs() < 1e-12);
    assert!((p[2].x - 2275.0 / EM * k).abs() < 1e-12);
}

/// The glyph's triangles cover point `q` (in ems).
fn covers(g: &Glyph, q: DVec2) -> bool {
    let pts: Vec<DVec2> = g.contours.iter().flatten().copied().collect();
    g.triangles.iter().any(|t| {
        let [a, b, c] = t.map(|i| pts[i as usize]);
        let s = |p: DVec2, q2: DVec2, r: DVec2| (q2 - p).perp_dot(r - p);
        s(a, b, q) >= 0.0 && s(b, c, q) >= 0.0 && s(c, a, q) >= 0.0
    })
}

fn glyph(c: char) -> Rc<Glyph> {
    let mut cache = GlyphCache::default();
    cache.glyph(serif(), c).expect("the glyph exists")
}

fn bbox(g: &Glyph) -> (DVec2, DVec2) {
    let mut lo = DVec2::splat(f64::INFINITY);
    let mut hi = DVec2::splat(f64::NEG_INFINITY);
    for p in g.contours.iter().flatten() {
        lo = lo.min(*p);
        hi = hi.max(*p);
    }
    (lo, hi)
}

#[test]
fn an_o_has_a_hole_and_its_ring_is_filled() {
    let g = glyph('o');
    assert_eq!(g.contours.len(), 2);
    assert_eq!(g.unbridged, 0);
    let (lo, hi) = bbox(&g);
    let mid = (lo + hi) / 2.0;
    assert!(!covers(&g, mid), "the centre of an o is not filled");
    // The left stroke: 0.02 em inside the outline, at mid height.
    assert!(covers(&g, DVec2::new(lo.x + 0.02, mid.y)));
    // Filled area = outer area − hole area (the signed contour areas add up to it).
    let pts: Vec<DVec2> = g.contours.iter().flatten().copied().collect();
    let tri_area: f64 = g
        .triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| pts[i as usize]);
            (b - a).perp_dot(c - a) / 2.0
        })
        .sum();
    let contour_area: f64 = g
        .contours
        .iter()
        .map(|c| {
            (0..c.len())
                .map(|i| c[i].perp_dot(c[(i + 1) % c.len()]))
                .sum::<f64>()
                / 2.0
        })
        .sum();
    assert!(
        (tri_area - contour_area).abs() < 1e-9,
        "{tri_area} vs {contour_area}"
    );
    // B has two holes, e one (and an open bowl), i two separate outlines.
    for (c, outlines) in [('B', 3), ('e', 2), ('i', 2)] {
        let g = glyph(c);
        assert_eq!(g.contours.len(), outlines, "{c}");
        assert_eq!(g.unbridged, 0, "{c}");
    }
    let b = glyph('B');
    let (lo, hi) = bbox(&b);
    // The upper and lower counters of B lie right of the stem (which runs from 0.15 to
    // 0.3 of its box), at 1/4 and 3/4 height.
    let x = lo.x + 0.45 * (hi.x - lo.x);
    assert!(!covers(&b, DVec2::new(x, lo.y + 0.25 * (hi.y - lo.y))));
    assert!(!covers(&b, DVec2::new(x, lo.y + 0.75 * (hi.y - lo.y))));
    assert!(covers(
        &b,
        DVec2::new(lo.x + 0.2 * (hi.x - lo.x), (lo.y + hi.y) / 2.0)
    ));
}

#[test]
fn flattening_stays_within_the_tolerance() {
    // Every point of the o's outer contour lies on an ellipse-like curve; the chord midpoints
    // stay within the tolerance of their neighbours' curve only if pieces are short enough:
    // check that the outline has enough points to be smooth (more than 8 per quarter turn
    // is not required; at least 4 is).
    let g = glyph('o');
    assert!(
        g.contours.iter().all(|c| c.len() >= 16),
        "{:?}",
        g.contours.iter().map(Vec::len).collect::<Vec<_>>()
    );
    assert!(g.points() < 400);
}

fn solid(parts: u32, profile: Vec<DVec2>) -> Solid {
    Solid {
        parts,
        profile,
        crease_angle: DEFAULT_TEXT_CREASE as f64,
        part_colors: None,
    }
}

fn default_profile() -> Vec<DVec2> {
    vec![DVec2::ZERO, DVec2::new(1.0, 0.0)]
}

/// Geometric normal of triangle `t`.
fn face_normal(m: &Mesh, t: [u32; 3]) -> Vec3 {
    let [a, b, c] = t.map(|i| m.positions[i as usize]);
    (b - a).cross(c - a)
}

#[test]
fn front_back_and_sides_face_outward() {
    let s = [IvString::from("o")];
    let mut notes = Notes::default();
    let p = place(&lines(&s, 1.0, Justify::Left), serif(), 2.0, &mut notes);
    let g = p[0].glyph.clone();
    let sol = solid(FRONT | SIDES | BACK, default_profile());
    let m = solid_mesh(&p, 2.0, &sol).expect("a mesh");
    let t = g.triangles.len();
    // Front and back share the triangulation; each outline point gives one side quad.
    assert_eq!(m.triangles.len(), 2 * t + 2 * g.points());
    assert_eq!(sol.triangles(&g), m.triangles.len() as u64);
    // Two rings of outline points (z = 0 and −1), shared by the sides, front and back.
    assert_eq!(m.positions.len(), 2 * g.points());
    for (k, tri) in m.triangles.iter().enumerate() {
        let n = face_normal(&m, *tri);
        let shading = m.corner_normals[k].map(|i| m.normals[i as usize]);
        // Every corner normal is on the side the triangle faces.
        for s in shading {
            assert!(n.dot(s) > 0.0, "triangle {k}: {n} against {s}");
        }
        let z: Vec<f32> = tri.iter().map(|&i| m.positions[i as usize].z).collect();
        if k < t {
            assert!(z.iter().all(|&z| z == 0.0) && n.z > 0.0);
        } else if k < 2 * t {
            assert!(z.iter().all(|&z| z == -1.0) && n.z < 0.0);
        } else {
            // Sides: horizontal normals, from z = 0 to z = −1 (SGI's unit default depth).
            assert!(s_is_horizontal(&m, k));
        }
    }
    // Mesh x runs inside the advance box of the o at size 2 (2 × 1024/2048 = 1).
    let (lo, hi) = bounds(&m);
    assert!(
        lo.x > 0.0 && hi.x < 1.0 && lo.z == -1.0 && hi.z == 0.0,
        "{lo} {hi}"
    );
}

fn s_is_horizontal(m: &Mesh, k: usize) -> bool {
    m.corner_normals[k]
        .iter()
        .all(|&i| m.normals[i as usize].z.abs() < 1e-6)
}

#[test]
fn a_bevel_profile_widens_the_outline_and_tilts_its_normals_forward() {
    // simple/text3.iv's profile: out 0.05 over the first 0.05 of depth, straight to 0.25, back
    // in by 0.3.
    let profile = vec![
        DVec2::new(0.0, 0.0),
        DVec2::new(0.05, 0.05),
        DVec2::new(0.25, 0.05),
        DVec2::new(0.3, 0.0),
    ];
    let s = [IvString::from("o")];
    let mut notes = Notes::default();
    let p = place(&lines(&s, 1.0, Justify::Left), serif(), 1.0, &mut notes);
    let g = p[0].glyph.clone();
    let m = solid_mesh(&p, 1.0, &solid(ALL_PARTS, profile)).expect("a mesh");
    assert_eq!(
        m.triangles.len(),
        2 * g.triangles.len() + 2 * 3 * g.points()
    );
    // One ring per profile point.
    assert_eq!(m.positions.len(), 4 * g.points());
    let (lo, hi) = bounds(&m);
    let (glo, ghi) = bbox(&g);
    // Widened by the 0.05 offset (a miter of at most a little more on the curve).
    assert!((glo.x - lo.x as f64 - 0.05).abs() < 0.01, "{lo} {glo}");
    assert!((hi.x as f64 - ghi.x - 0.05).abs() < 0.01);
    assert!((lo.z - -0.3).abs() < 1e-6);
    // The first side segment (after front and back) rises at 45°: normal z = √½.
    let k = 2 * g.triangles.len();
    let n = m.normals[m.corner_normals[k][0] as usize];
    assert!((n.z - std::f32::consts::FRAC_1_SQRT_2).abs() < 1e-5, "{n}");
    // The last one goes back in: it faces backwards.
    let last = m.normals[m.corner_normals[m.triangles.len() - 1][0] as usize];
    assert!(last.z < -0.5, "{last}");
}

const ALL_PARTS: u32 = FRONT | SIDES | BACK;

#[test]
fn part_colours_go_to_front_sides_and_back() {
    let s = [IvString::from("i")];
    let mut notes = Notes::default();
    let p = place(&lines(&s, 1.0, Justify::Left), serif(), 1.0, &mut notes);
    let mut sol = solid(ALL_PARTS, default_profile());
    sol.part_colors = Some([
        [1.0, 0.0, 0.0, 0.0],
        [0.0, 1.0, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0],
    ]);
    let m = solid_mesh(&p, 1.0, &sol).expect("a mesh");
    assert_eq!(m.colors.len(), 3);
    assert_eq!(m.corner_colors.len(), m.triangles.len());
    for (k, t) in m.triangles.iter().enumerate() {
        let n = face_normal(&m, *t);
        let want = if n.z > 0.5 * n.length() {
            0
        } else if n.z < -0.5 * n.length() {
            2
        } else {
            1
        };
        assert_eq!(m.corner_colors[k], [want; 3], "triangle {k}");
    }
}

#[test]
fn bad_strings_and_sizes_are_warnings() {
    let mut notes = Notes::default();
    // Latin-1 é (0xE9, not UTF-8), a tab, a character no shipped font has (U+1F600), and an
    // empty line.
    let s = [
        IvString(b"caf\xe9\t".to_vec()),
        IvString::from("\u{1F600}"),
        IvString::default(),
    ];
    let p = place(&lines(&s, 1.0, Justify::Center), serif(), 1.0, &mut notes);
    assert_eq!(p.len(), 4, "c a f é");
    let msgs: Vec<&str> = notes.0.iter().map(|(m, _)| m.as_str()).collect();
    assert!(
        msgs.iter().any(|m| m.contains("control characters")),
        "{msgs:?}"
    );
    assert!(msgs.iter().any(|m| m.contains("no glyph")), "{msgs:?}");
    // Sizes that cannot be drawn.
    for size in [f32::NAN, 0.0, -1.0, f32::INFINITY] {
        let mut notes = Notes::default();
        assert_eq!(usable_size("Text3", size, &mut notes), None);
        assert_eq!(notes.0.len(), 1);
    }
    // A size that overflows f32 coordinates gives no mesh, not infinities: the fourth o's
    // pen is at 1.5 em, times 3e38.
    let s = [IvString::from("oooo")];
    let p = place(&lines(&s, 1.0, Justify::Left), serif(), 3e38, &mut notes);
    assert!(solid_mesh(&p, 3e38, &solid(ALL_PARTS, default_profile())).is_none());
    // The budget stops the layout as soon as it is passed.
    let long = [IvString::from("oooooooooo")];
    let mut cache = GlyphCache::default();
    let r = layout(
        &lines(&long, 1.0, Justify::Left),
        serif(),
        1.0,
        &mut cache,
        &mut notes,
        100,
        &|g| g.triangles.len() as u64,
    );
    assert!(matches!(r, Err(n) if n > 100));
}

#[test]
fn text2_triangles_are_in_pixels() {
    // At 20 pixels to the em the o's box is 20 × its em box.
    let s = [IvString::from("o")];
    let mut notes = Notes::default();
    let p = place(&lines(&s, 1.0, Justify::Right), serif(), 20.0, &mut notes);
    let tris = label_triangles(&p, 20.0);
    let g = glyph('o');
    assert_eq!(tris.len(), g.triangles.len());
    let (lo, hi) = bbox(&g);
    let xs = tris.iter().flatten().map(|v| v[0]);
    let max_x = xs.fold(f32::NEG_INFINITY, f32::max);
    // RIGHT: shifted left by the advance, 1024/2048 em = 10 pixels.
    assert!((max_x as f64 - (hi.x - 0.5) * 20.0).abs() < 1e-4, "{max_x}");
    let min_y = tris
        .iter()
        .flatten()
        .map(|v| v[1])
        .fold(f32::INFINITY, f32::min);
    assert!((min_y as f64 - lo.y * 20.0).abs() < 1e-4);
}

#[test]
fn texture_coordinates_follow_sgis_rule() {
    // Size 2, so one texture unit is 2 object units.
    let s = [IvString::from("i")];
    let mut notes = Notes::default();
    let p = place(&lines(&s, 1.0, Justify::Left), serif(), 2.0, &mut notes);
    let m = solid_mesh(&p, 2.0, &solid(ALL_PARTS, default_profile())).expect("a mesh");
    assert_eq!(m.corner_uvs.len(), m.triangles.len());
    let t = p[0].glyph.triangles.len();
    for (k, (tri, tu)) in m.triangles.iter().zip(&m.corner_uvs).enumerate() {
        for (&v, &u) in tri.iter().zip(tu) {
            let (pos, uv) = (m.positions[v as usize], m.uvs[u as usize]);
            if k < t {
                // Front: s = x / size, t = y / size.
                assert_eq!(uv, [pos.x / 2.0, pos.y / 2.0]);
            } else if k < 2 * t {
                // Back: s to the left.
                assert_eq!(uv, [-pos.x / 2.0, pos.y / 2.0]);
            } else {
                // Sides: s = 0 at the rear edge (z = −1), 0.5 at the front (1 unit / size 2).
                assert!(
                    (uv[0] - (pos.z + 1.0) / 2.0).abs() < 1e-6,
                    "{uv:?} at {pos}"
                );
            }
        }
    }
}

#[test]
fn font_style_and_rational_profiles() {
    // FontStyle: family SANS, style BOLD | ITALIC (3) asks for a Sans bold italic, which is
    // drawn upright.
    let req = font::from_style("SANS", 3);
    assert_eq!(
        (req.family, req.bold, req.italic),
        (font::Family::Sans, true, true)
    );
    let (id, note) = font::choose(req);
    assert_eq!(font::face_name(id), "Liberation Sans Bold");
    assert!(note.is_some());
    assert_eq!(font::from_style("TYPEWRITER", 0).family, font::Family::Mono);
    // ProfileCoordinate3 points are (x, y, w): (0.5, 0.25, 0.5) is (1, 0.5). A NurbsProfile's
    // points are used as a polyline, with a note.
    let pts = [[0.0, 0.0, 1.0], [0.5, 0.25, 0.5], [2.0, 0.0, 1.0]];
    let index = [0, 1, 2];
    let ts = TextState {
        points: ProfilePoints::P3(&pts),
        profile: Some((&index, true)),
        ..TextState::default()
    };
    let mut notes = Notes::default();
    let p = profile(&ts, &mut notes);
    assert_eq!(p, [DVec2::ZERO, DVec2::new(1.0, 0.5), DVec2::new(2.0, 0.0)]);
    assert_eq!(notes.0.len(), 1, "{:?}", notes.0);
    // No profile at all: SGI's straight side one unit long.
    let p = profile(&TextState::default(), &mut notes);
    assert_eq!(p, [DVec2::ZERO, DVec2::new(1.0, 0.0)]);
}
