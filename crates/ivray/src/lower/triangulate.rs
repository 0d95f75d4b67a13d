//! Triangulation of possibly concave polygons (ShapeHints faceType UNKNOWN_FACE_TYPE) by ear
//! clipping in the polygon's plane (Meisters' two-ears theorem: every simple polygon with more
//! than three vertices has two non-overlapping ears).

use glam::{DVec2, DVec3};

fn orient(a: DVec2, b: DVec2, c: DVec2) -> f64 {
    (b - a).perp_dot(c - a)
}

/// Triangulates the polygon `points` (in order) whose Newell normal is `normal`, appending
/// index triples into `points` to `out`, in the polygon's own winding.
///
/// The polygon is projected onto a basis (u, v) with u × v = normal, where it winds
/// counter-clockwise. An ear is a strictly convex vertex whose triangle contains no other
/// vertex (points on its boundary count as inside, so a diagonal never passes through a
/// vertex; only reflex and flat vertices need testing). When no ear exists, a collinear vertex is removed (it adds no area), and a
/// self-intersecting polygon that has neither falls back to clipping any convex vertex. The
/// triangle areas of a simple polygon therefore sum to its area and none lies outside it.
pub(crate) fn ear_clip(points: &[DVec3], normal: DVec3, out: &mut Vec<[usize; 3]>) {
    let n = points.len();
    if n < 3 {
        return;
    }
    let len = normal.length();
    if n == 3 || !(len > 0.0 && len.is_finite()) {
        out.extend((1..n - 1).map(|k| [0, k, k + 1]));
        return;
    }
    let z = normal / len;
    let u = z.any_orthonormal_vector();
    let v = z.cross(u);
    let p: Vec<DVec2> = points
        .iter()
        .map(|q| DVec2::new(q.dot(u), q.dot(v)))
        .collect();
    let (mut lo, mut hi) = (p[0], p[0]);
    for q in &p {
        lo = lo.min(*q);
        hi = hi.max(*q);
    }
    let extent = (hi - lo).max_element();
    // Areas below this are zero at the precision of the coordinates.
    let eps = extent * extent * 1e-12;

    let mut next: Vec<usize> = (0..n).map(|i| (i + 1) % n).collect();
    let mut prev: Vec<usize> = (0..n).map(|i| (i + n - 1) % n).collect();
    let mut remaining = n;
    let mut cur = 0usize;
    let mut misses = 0usize;

    // Only reflex (or flat) vertices can lie inside a candidate ear when no vertex of a simple
    // polygon does otherwise, so only they are tested. Clipping an ear only makes its
    // neighbours more convex, so the set only shrinks; `watch[k]` drops k from it.
    let mut watch: Vec<bool> = (0..n)
        .map(|k| orient(p[prev[k]], p[k], p[next[k]]) <= eps)
        .collect();
    let mut watched: Vec<usize> = (0..n).filter(|&k| watch[k]).collect();

    let is_ear = |a: usize, b: usize, c: usize, watch: &[bool], watched: &[usize]| -> bool {
        if orient(p[a], p[b], p[c]) <= eps {
            return false;
        }
        watched.iter().all(|&k| {
            if !watch[k] || k == a || k == b || k == c {
                return true;
            }
            let q = p[k];
            let coincident = q == p[a] || q == p[b] || q == p[c];
            coincident
                || orient(p[a], p[b], q) < 0.0
                || orient(p[b], p[c], q) < 0.0
                || orient(p[c], p[a], q) < 0.0
        })
    };
    // After removing a vertex: it leaves the set, and its neighbours leave it once convex.
    let update = |k: usize, prev: &[usize], next: &[usize], watch: &mut [bool]| {
        if watch[k] && orient(p[prev[k]], p[k], p[next[k]]) > eps {
            watch[k] = false;
        }
    };

    while remaining > 3 {
        let (a, b, c) = (prev[cur], cur, next[cur]);
        if is_ear(a, b, c, &watch, &watched) {
            out.push([a, b, c]);
            next[a] = c;
            prev[c] = a;
            watch[b] = false;
            update(a, &prev, &next, &mut watch);
            update(c, &prev, &next, &mut watch);
            remaining -= 1;
            cur = a;
            misses = 0;
            if watched.len() > 32 && watched.len() > 2 * remaining {
                watched.retain(|&k| watch[k]);
            }
            continue;
        }
        cur = c;
        misses += 1;
        if misses < remaining {
            continue;
        }
        // A full turn without an ear: drop a collinear vertex, else clip any convex one.
        misses = 0;
        let mut k = cur;
        let mut removed = false;
        for pass in 0..2 {
            let turn = remaining;
            for _ in 0..turn {
                let (a, b, c) = (prev[k], k, next[k]);
                let area = orient(p[a], p[b], p[c]);
                let take = if pass == 0 {
                    area.abs() <= eps
                } else {
                    area > eps
                };
                if take {
                    if pass == 1 {
                        out.push([a, b, c]);
                    }
                    next[a] = c;
                    prev[c] = a;
                    watch[b] = false;
                    update(a, &prev, &next, &mut watch);
                    update(c, &prev, &next, &mut watch);
                    remaining -= 1;
                    cur = a;
                    removed = true;
                    break;
                }
                k = next[k];
            }
            if removed {
                break;
            }
        }
        if !removed {
            // Every vertex reflex: not a polygon in this plane at all. Fan what is left.
            let first = cur;
            let mut k = next[first];
            while next[k] != first {
                out.push([first, k, next[k]]);
                k = next[k];
            }
            return;
        }
    }
    out.push([prev[cur], cur, next[cur]]);
}
