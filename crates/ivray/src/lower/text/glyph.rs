//! One glyph as polygons: its outline flattened into closed contours (quadratic and cubic
//! Bézier segments subdivided to a tolerance relative to the em), each contour oriented by its
//! nesting (outer boundaries counter-clockwise, holes clockwise), and the filled region
//! triangulated with its holes (holes bridged into their outer boundary, then ear clipping).

use super::super::triangulate::ear_clip;
use glam::{DVec2, DVec3};
use ttf_parser::{Face, GlyphId, OutlineBuilder};

/// Largest distance, in ems, between a flattened curve and the true one: 1/2000 em keeps the
/// error of a 100-pixel-high letter near a twentieth of a pixel.
pub(crate) const TOLERANCE_EM: f64 = 1.0 / 2000.0;

/// Most segments one Bézier segment is cut into, whatever its control points say.
const MAX_PIECES: usize = 64;

/// Most contour points a glyph may have after flattening; a font whose outline goes past it is
/// not one the project ships, and such a glyph is dropped.
const MAX_POINTS: usize = 20_000;

/// A glyph in em units (1 em = the font size), origin at the pen position on the baseline.
#[derive(Clone, Debug, Default)]
pub(crate) struct Glyph {
    /// Horizontal advance in ems.
    pub advance: f64,
    /// Closed contours (first point not repeated): outer boundaries counter-clockwise, holes
    /// clockwise, so the filled side is always on the left.
    pub contours: Vec<Vec<DVec2>>,
    /// Filled region, counter-clockwise seen from +z; indices into the contours' points taken
    /// in order.
    pub triangles: Vec<[u32; 3]>,
    /// Holes no bridge could be found for (left filled); 0 for any sane outline.
    pub unbridged: u32,
}

impl Glyph {
    /// Points over all contours: the number of side edges per profile segment.
    pub fn points(&self) -> usize {
        self.contours.iter().map(Vec::len).sum()
    }
}

/// Collects flattened contours from ttf-parser's outline callbacks.
struct Flattener {
    scale: f64,
    tol: f64,
    contours: Vec<Vec<DVec2>>,
    cur: Vec<DVec2>,
    last: DVec2,
    points: usize,
}

impl Flattener {
    fn push(&mut self, p: DVec2) {
        if self.points >= MAX_POINTS {
            return;
        }
        if self.cur.last() != Some(&p) {
            self.cur.push(p);
            self.points += 1;
        }
        self.last = p;
    }

    fn end(&mut self) {
        let mut c = std::mem::take(&mut self.cur);
        while c.len() > 1 && c.first() == c.last() {
            c.pop();
        }
        if c.len() >= 3 {
            self.contours.push(c);
        }
    }

    fn pt(&self, x: f32, y: f32) -> DVec2 {
        DVec2::new(x as f64, y as f64) * self.scale
    }

    /// Pieces for a curve whose second differences are at most `d` (in ems): a uniform split
    /// into n pieces is within d/(8n²)·(curve constant) of the curve; 1/4 for a quadratic
    /// (d = |p0 − 2p1 + p2|), 3/4 for a cubic (d the larger of its two second differences).
    fn pieces(&self, d: f64, k: f64) -> usize {
        let n = (k * d / self.tol).sqrt().ceil();
        if n.is_finite() {
            (n as usize).clamp(1, MAX_PIECES)
        } else {
            1
        }
    }
}

impl OutlineBuilder for Flattener {
    fn move_to(&mut self, x: f32, y: f32) {
        self.end();
        let p = self.pt(x, y);
        self.push(p);
    }

    fn line_to(&mut self, x: f32, y: f32) {
        let p = self.pt(x, y);
        self.push(p);
    }

    fn quad_to(&mut self, x1: f32, y1: f32, x: f32, y: f32) {
        let (p0, p1, p2) = (self.last, self.pt(x1, y1), self.pt(x, y));
        let n = self.pieces((p0 - 2.0 * p1 + p2).length(), 0.25);
        for i in 1..=n {
            let t = i as f64 / n as f64;
            let u = 1.0 - t;
            self.push(p0 * (u * u) + p1 * (2.0 * u * t) + p2 * (t * t));
        }
    }

    fn curve_to(&mut self, x1: f32, y1: f32, x2: f32, y2: f32, x: f32, y: f32) {
        let (p0, p1, p2, p3) = (self.last, self.pt(x1, y1), self.pt(x2, y2), self.pt(x, y));
        let d = (p0 - 2.0 * p1 + p2)
            .length()
            .max((p1 - 2.0 * p2 + p3).length());
        let n = self.pieces(d, 0.75);
        for i in 1..=n {
            let t = i as f64 / n as f64;
            let u = 1.0 - t;
            self.push(
                p0 * (u * u * u)
                    + p1 * (3.0 * u * u * t)
                    + p2 * (3.0 * u * t * t)
                    + p3 * (t * t * t),
            );
        }
    }

    fn close(&mut self) {
        self.end();
    }
}

/// Twice the signed area (positive counter-clockwise).
fn area2(c: &[DVec2]) -> f64 {
    let n = c.len();
    (0..n).map(|i| c[i].perp_dot(c[(i + 1) % n])).sum()
}

/// Even-odd point in polygon.
fn inside(p: DVec2, c: &[DVec2]) -> bool {
    let mut inside = false;
    let n = c.len();
    for i in 0..n {
        let (a, b) = (c[i], c[(i + 1) % n]);
        if (a.y > p.y) != (b.y > p.y) {
            let x = a.x + (p.y - a.y) / (b.y - a.y) * (b.x - a.x);
            if p.x < x {
                inside = !inside;
            }
        }
    }
    inside
}

/// Loads glyph `id` of `face`: advance, oriented contours and triangles.
pub(crate) fn load(face: &Face, id: GlyphId) -> Glyph {
    let upem = face.units_per_em().max(1) as f64;
    let advance = face.glyph_hor_advance(id).unwrap_or(0) as f64 / upem;
    let mut f = Flattener {
        scale: 1.0 / upem,
        tol: TOLERANCE_EM,
        contours: Vec::new(),
        cur: Vec::new(),
        last: DVec2::ZERO,
        points: 0,
    };
    face.outline_glyph(id, &mut f);
    f.end();
    let mut g = from_contours(f.contours);
    g.advance = advance;
    g
}

/// Orients contours by nesting and triangulates the filled region.
pub(crate) fn from_contours(mut contours: Vec<Vec<DVec2>>) -> Glyph {
    contours.retain(|c| c.len() >= 3 && area2(c).abs() > 0.0 && area2(c).is_finite());
    let n = contours.len();
    // Nesting depth: how many other contours contain this one (tested at its first point;
    // contours of a font outline do not cross).
    let depth: Vec<usize> = (0..n)
        .map(|i| {
            (0..n)
                .filter(|&j| j != i && inside(contours[i][0], &contours[j]))
                .count()
        })
        .collect();
    for (c, d) in contours.iter_mut().zip(&depth) {
        let want_ccw = d.is_multiple_of(2);
        if (area2(c) > 0.0) != want_ccw {
            c.reverse();
        }
    }
    // Each hole belongs to the smallest outer contour containing it one level up.
    let mut holes_of: Vec<Vec<usize>> = vec![Vec::new(); n];
    for i in (0..n).filter(|&i| !depth[i].is_multiple_of(2)) {
        let parent = (0..n)
            .filter(|&j| depth[j] + 1 == depth[i] && inside(contours[i][0], &contours[j]))
            .min_by(|&a, &b| area2(&contours[a]).total_cmp(&area2(&contours[b])));
        if let Some(p) = parent {
            holes_of[p].push(i);
        }
    }
    let mut start = Vec::with_capacity(n);
    let mut total = 0usize;
    for c in &contours {
        start.push(total);
        total += c.len();
    }
    let mut triangles = Vec::new();
    let mut unbridged = 0u32;
    for o in (0..n).filter(|&i| depth[i].is_multiple_of(2)) {
        let holes: Vec<(usize, &[DVec2])> = holes_of[o]
            .iter()
            .map(|&h| (start[h], contours[h].as_slice()))
            .collect();
        let (tris, missed) = triangulate(start[o], &contours[o], &holes);
        unbridged += missed;
        triangles.extend(tris);
    }
    Glyph {
        advance: 0.0,
        contours,
        triangles,
        unbridged,
    }
}

fn orient(a: DVec2, b: DVec2, c: DVec2) -> f64 {
    (b - a).perp_dot(c - a)
}

/// True when segments pq and rs cross or touch (collinear overlaps included).
fn segments_meet(p: DVec2, q: DVec2, r: DVec2, s: DVec2) -> bool {
    let d1 = orient(p, q, r);
    let d2 = orient(p, q, s);
    let d3 = orient(r, s, p);
    let d4 = orient(r, s, q);
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
    {
        return true;
    }
    let on = |a: DVec2, b: DVec2, c: DVec2, d: f64| {
        d == 0.0
            && c.x >= a.x.min(b.x)
            && c.x <= a.x.max(b.x)
            && c.y >= a.y.min(b.y)
            && c.y <= a.y.max(b.y)
    };
    on(p, q, r, d1) || on(p, q, s, d2) || on(r, s, p, d3) || on(r, s, q, d4)
}

/// True when direction m − p leaves vertex p (neighbours a before, b after, counter-clockwise
/// ring) into the polygon's interior.
fn in_cone(a: DVec2, p: DVec2, b: DVec2, m: DVec2) -> bool {
    if orient(a, p, b) >= 0.0 {
        orient(p, b, m) > 0.0 && orient(a, p, m) > 0.0
    } else {
        orient(p, b, m) > 0.0 || orient(a, p, m) > 0.0
    }
}

/// Triangulates an outer contour (counter-clockwise, its points numbered from `base`) with its
/// holes (clockwise, each with its own first number): every hole is joined to the ring by a
/// bridge from its rightmost point to the nearest ring point it can see (two coincident edges,
/// which the ear clipper accepts), rightmost holes first so later bridges may land on earlier
/// holes. Returns the triangles and the number of holes that found no bridge.
fn triangulate(base: usize, outer: &[DVec2], holes: &[(usize, &[DVec2])]) -> (Vec<[u32; 3]>, u32) {
    // The ring as (point, original number).
    let mut ring: Vec<(DVec2, usize)> = outer
        .iter()
        .enumerate()
        .map(|(i, &p)| (p, base + i))
        .collect();
    let rightmost = |h: &[DVec2]| {
        (0..h.len())
            .max_by(|&a, &b| h[a].x.total_cmp(&h[b].x).then(h[b].y.total_cmp(&h[a].y)))
            .unwrap_or(0)
    };
    let mut order: Vec<usize> = (0..holes.len()).collect();
    order.sort_by(|&a, &b| {
        let (ha, hb) = (holes[a].1, holes[b].1);
        hb[rightmost(hb)].x.total_cmp(&ha[rightmost(ha)].x)
    });
    let mut merged = vec![false; holes.len()];
    let mut missed = 0u32;
    for &h in &order {
        let (hbase, hole) = holes[h];
        let mi = rightmost(hole);
        let m = hole[mi];
        let mut cand: Vec<usize> = (0..ring.len()).collect();
        cand.sort_by(|&a, &b| {
            (ring[a].0 - m)
                .length_squared()
                .total_cmp(&(ring[b].0 - m).length_squared())
        });
        let blocked = |p: DVec2, a: DVec2, b: DVec2| {
            // Edges that end at either end of the bridge do not block it.
            a != p && b != p && a != m && b != m && segments_meet(m, p, a, b)
        };
        let ok = |k: usize| {
            let n = ring.len();
            let p = ring[k].0;
            if p == m {
                return false;
            }
            let (a, b) = (ring[(k + n - 1) % n].0, ring[(k + 1) % n].0);
            if !in_cone(a, p, b, m) {
                return false;
            }
            let ring_clear = (0..n).all(|i| !blocked(p, ring[i].0, ring[(i + 1) % n].0));
            let holes_clear = order.iter().filter(|&&o| !merged[o]).all(|&o| {
                let c = holes[o].1;
                (0..c.len()).all(|i| !blocked(p, c[i], c[(i + 1) % c.len()]))
            });
            ring_clear && holes_clear
        };
        let Some(k) = cand.into_iter().find(|&k| ok(k)) else {
            missed += 1;
            merged[h] = true;
            continue;
        };
        // ring[..=k], hole from m around back to m, ring[k] again, rest of the ring.
        let mut spliced = Vec::with_capacity(ring.len() + hole.len() + 2);
        spliced.extend_from_slice(&ring[..=k]);
        for j in 0..=hole.len() {
            let i = (mi + j) % hole.len();
            spliced.push((hole[i], hbase + i));
        }
        spliced.push(ring[k]);
        spliced.extend_from_slice(&ring[k + 1..]);
        ring = spliced;
        merged[h] = true;
    }
    let pts: Vec<DVec3> = ring.iter().map(|(p, _)| p.extend(0.0)).collect();
    let mut local = Vec::new();
    ear_clip(&pts, DVec3::Z, &mut local);
    let tris = local
        .into_iter()
        .map(|t| t.map(|i| ring[i].1 as u32))
        .filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2])
        .collect();
    (tris, missed)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(x0: f64, y0: f64, s: f64, ccw: bool) -> Vec<DVec2> {
        let mut v = vec![
            DVec2::new(x0, y0),
            DVec2::new(x0 + s, y0),
            DVec2::new(x0 + s, y0 + s),
            DVec2::new(x0, y0 + s),
        ];
        if !ccw {
            v.reverse();
        }
        v
    }

    fn filled_area(g: &Glyph) -> f64 {
        let pts: Vec<DVec2> = g.contours.iter().flatten().copied().collect();
        g.triangles
            .iter()
            .map(|t| orient(pts[t[0] as usize], pts[t[1] as usize], pts[t[2] as usize]) / 2.0)
            .sum()
    }

    #[test]
    fn a_square_with_a_square_hole_has_the_area_of_the_ring() {
        // Given clockwise (as TrueType draws outer contours) and the hole counter-clockwise:
        // nesting, not the file's winding, decides.
        let g = from_contours(vec![
            square(0.0, 0.0, 4.0, false),
            square(1.0, 1.0, 2.0, true),
        ]);
        assert!(area2(&g.contours[0]) > 0.0 && area2(&g.contours[1]) < 0.0);
        assert_eq!(g.unbridged, 0);
        // 16 − 4, every triangle counter-clockwise.
        assert!((filled_area(&g) - 12.0).abs() < 1e-9, "{}", filled_area(&g));
        let pts: Vec<DVec2> = g.contours.iter().flatten().copied().collect();
        for t in &g.triangles {
            assert!(orient(pts[t[0] as usize], pts[t[1] as usize], pts[t[2] as usize]) > 0.0);
        }
        // Ring of 8 points with one bridge: 8 + 2 − 2 = 8 triangles.
        assert_eq!(g.triangles.len(), 8);
    }

    #[test]
    fn two_holes_and_an_island_inside_a_hole() {
        let g = from_contours(vec![
            vec![
                DVec2::new(0.0, 0.0),
                DVec2::new(10.0, 0.0),
                DVec2::new(10.0, 4.0),
                DVec2::new(0.0, 4.0),
            ],
            square(1.0, 1.0, 2.0, true),
            square(5.0, 0.5, 3.0, true),
            square(6.0, 1.5, 1.0, true),
        ]);
        assert_eq!(g.unbridged, 0);
        // 40 − 4 − 9 + 1.
        assert!((filled_area(&g) - 28.0).abs() < 1e-9, "{}", filled_area(&g));
    }
}
