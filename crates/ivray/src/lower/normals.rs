//! Default normal generation (spec §4.8): Inventor's `SoNormalGenerator` for polygons and
//! strips, and QuadMesh's own always-smooth generator.

use glam::{DVec3, Vec3};
use std::collections::HashMap;

/// Below this crease angle (radians) every corner takes its face normal (facet shading).
const FACET_CREASE: f32 = 0.01;

/// One normal per corner, in corner order.
///
/// `face_normals` are unit Newell normals (or zero for degenerate faces); they are negated
/// for clockwise ordering. With a crease angle of at least 0.01 rad, a corner's normal is the
/// normalised sum of its own face normal and the face normals of the corners of other faces at
/// the same position (componentwise within 1/10000 of the bounding box's |Δx|+|Δy|+|Δz|) that
/// make an angle below the crease angle with it; a degenerate own face takes all of them.
pub(crate) fn generate(
    pos: &[Vec3],
    faces: &[(u32, u32)],
    face_normals: &[DVec3],
    crease_angle: f32,
    clockwise: bool,
) -> Vec<Vec3> {
    let sign = if clockwise { -1.0 } else { 1.0 };
    let mut face_of = vec![0u32; pos.len()];
    for (fi, &(s, l)) in faces.iter().enumerate() {
        for c in s..s + l {
            if let Some(slot) = face_of.get_mut(c as usize) {
                *slot = fi as u32;
            }
        }
    }
    let fnorm = |c: usize| {
        face_normals
            .get(face_of[c] as usize)
            .copied()
            .unwrap_or(DVec3::ZERO)
            * sign
    };
    // NaN compares false: treated as facet shading too.
    if crease_angle.is_nan() || crease_angle < FACET_CREASE {
        return (0..pos.len()).map(|c| fnorm(c).as_vec3()).collect();
    }

    let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
    for p in pos.iter().filter(|p| p.is_finite()) {
        lo = lo.min(p.as_dvec3());
        hi = hi.max(p.as_dvec3());
    }
    let d = hi - lo;
    let tol = if d.is_finite() {
        (d.x + d.y + d.z) / 10000.0
    } else {
        0.0
    };
    // Cells at least as large as the tolerance, so that matching points are in neighbouring
    // cells; a zero tolerance (all points equal) uses one cell.
    let cell = if tol > 0.0 { tol } else { 1.0 };
    let key = |p: DVec3| -> [i64; 3] {
        let q = ((p - lo) / cell).floor();
        [q.x as i64, q.y as i64, q.z as i64]
    };
    let mut grid: HashMap<[i64; 3], Vec<u32>> = HashMap::new();
    for (c, p) in pos.iter().enumerate() {
        if p.is_finite() {
            grid.entry(key(p.as_dvec3())).or_default().push(c as u32);
        }
    }
    let cos_crease = (crease_angle as f64).cos();
    let mut used_faces: Vec<u32> = Vec::new();
    let mut out = Vec::with_capacity(pos.len());
    for (c, p) in pos.iter().enumerate() {
        let own = fnorm(c);
        if !p.is_finite() {
            out.push(own.as_vec3());
            continue;
        }
        let p = p.as_dvec3();
        let own_degenerate = own.length_squared() < 1e-24;
        let mut sum = own;
        used_faces.clear();
        used_faces.push(face_of[c]);
        let k = key(p);
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let Some(list) = grid.get(&[k[0] + dx, k[1] + dy, k[2] + dz]) else {
                        continue;
                    };
                    for &d in list {
                        let f = face_of[d as usize];
                        if used_faces.contains(&f) {
                            continue;
                        }
                        let q = pos[d as usize].as_dvec3();
                        if (q - p).abs().max_element() > tol {
                            continue;
                        }
                        let n = fnorm(d as usize);
                        if own_degenerate || own.dot(n) > cos_crease {
                            sum += n;
                            used_faces.push(f);
                        }
                    }
                }
            }
        }
        let len = sum.length();
        out.push(if len > 0.0 && len.is_finite() {
            (sum / len).as_vec3()
        } else {
            Vec3::ZERO
        });
    }
    out
}

/// QuadMesh's generator: N(r,c) = normalize((P[r+1,c] − P[r−1,c]) × (P[r,c+1] − P[r,c−1])),
/// a missing neighbour at the border replaced by the vertex itself, wrapping around when the
/// first and last rows (or columns) coincide exactly; negated for clockwise ordering. One
/// normal per vertex, row by row.
pub(crate) fn quad_mesh(
    p: &dyn Fn(usize, usize) -> Vec3,
    rows: usize,
    cols: usize,
    clockwise: bool,
) -> Vec<Vec3> {
    if rows == 0 || cols == 0 {
        return Vec::new();
    }
    let wrap_rows = rows > 2 && (0..cols).all(|c| p(0, c) == p(rows - 1, c));
    let wrap_cols = cols > 2 && (0..rows).all(|r| p(r, 0) == p(r, cols - 1));
    let next = |i: usize, n: usize, wrap: bool| {
        if i + 1 < n {
            i + 1
        } else if wrap {
            1
        } else {
            i
        }
    };
    let prev = |i: usize, n: usize, wrap: bool| {
        if i > 0 {
            i - 1
        } else if wrap {
            n - 2
        } else {
            i
        }
    };
    let sign = if clockwise { -1.0 } else { 1.0 };
    let mut out = Vec::with_capacity(rows * cols);
    for r in 0..rows {
        for c in 0..cols {
            let dr = p(next(r, rows, wrap_rows), c) - p(prev(r, rows, wrap_rows), c);
            let dc = p(r, next(c, cols, wrap_cols)) - p(r, prev(c, cols, wrap_cols));
            let n = dr.as_dvec3().cross(dc.as_dvec3()) * sign;
            let len = n.length();
            out.push(if len > 0.0 && len.is_finite() {
                (n / len).as_vec3()
            } else {
                Vec3::ZERO
            });
        }
    }
    out
}
