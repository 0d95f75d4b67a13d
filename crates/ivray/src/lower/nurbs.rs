//! NURBS surfaces: B-spline evaluation from the knot vectors and tessellation into a mesh.
//!
//! Every sample surface is a single-span Bézier patch, but the evaluation is the general one
//! (Cox–de Boor basis functions and their first derivatives, rational through homogeneous
//! control points), so multi-span and non-uniform surfaces come out right too.
//!
//! ```text
//! Coordinate3 { point [ ... 16 points, u fastest ... ] }
//! NurbsSurface { numUControlPoints 4 numVControlPoints 4
//!                uKnotVector [ 0, 0, 0, 0, 1, 1, 1, 1 ] vKnotVector [ 0, 0, 0, 0, 1, 1, 1, 1 ] }
//! ```

use glam::{DVec3, DVec4, Vec3};
use render::Mesh;

/// Most samples per parameter direction, whatever the span count.
const MAX_SAMPLES: usize = 2048;

/// One parameter direction: knots, control point count and degree.
pub(crate) struct Dir<'a> {
    pub knots: &'a [f32],
    pub count: usize,
}

/// Why a surface cannot be evaluated.
pub(crate) fn check(d: &Dir) -> Result<usize, String> {
    if d.count < 2 {
        return Err(format!(
            "{} control points in a direction (at least 2)",
            d.count
        ));
    }
    if d.knots.len() <= d.count {
        return Err(format!(
            "{} knots for {} control points (the order is knots − control points, at least 2)",
            d.knots.len(),
            d.count
        ));
    }
    let order = d.knots.len() - d.count;
    if order < 2 {
        return Err("order below 2".into());
    }
    if !d.knots.iter().all(|k| k.is_finite()) || d.knots.windows(2).any(|w| w[1] < w[0]) {
        return Err("the knot vector is not a non-decreasing list of numbers".into());
    }
    let p = order - 1;
    if d.knots[p] >= d.knots[d.count] {
        return Err("the knot vector has an empty parameter range".into());
    }
    Ok(p)
}

/// The parameter samples of a direction: per non-empty knot span, `segments` steps (a
/// quarter of them for a linear direction), each with its span index.
fn samples(d: &Dir, p: usize, segments: usize) -> Vec<(f64, usize)> {
    let k = d.knots;
    let spans: Vec<usize> = (p..d.count).filter(|&s| k[s] < k[s + 1]).collect();
    // A linear direction is exact between knots along itself, but its quads are bilinear
    // (twisted when the rulings are not coplanar): a quarter of the segments covers that.
    let mut seg = if p == 1 {
        (segments / 4).max(1)
    } else {
        segments.max(1)
    };
    if spans.len() * seg > MAX_SAMPLES {
        seg = (MAX_SAMPLES / spans.len().max(1)).max(1);
    }
    let mut out = Vec::with_capacity(spans.len() * seg + 1);
    for (si, &s) in spans.iter().enumerate() {
        let (a, b) = (k[s] as f64, k[s + 1] as f64);
        for i in usize::from(si > 0)..=seg {
            out.push((a + (b - a) * i as f64 / seg as f64, s));
        }
    }
    out
}

/// Number of triangles [`tessellate`] makes (for the budget check before building).
pub(crate) fn triangle_count(u: &Dir, pu: usize, v: &Dir, pv: usize, segments: usize) -> u64 {
    let nu = samples(u, pu, segments).len() as u64;
    let nv = samples(v, pv, segments).len() as u64;
    2 * nu.saturating_sub(1) * nv.saturating_sub(1)
}

/// The p+1 non-zero basis functions of degree `p` at `u` in span `s` (Cox–de Boor).
fn basis(k: &[f32], s: usize, p: usize, u: f64) -> Vec<f64> {
    let mut n = vec![0.0; p + 1];
    let mut left = vec![0.0; p + 1];
    let mut right = vec![0.0; p + 1];
    n[0] = 1.0;
    for j in 1..=p {
        left[j] = u - k[s + 1 - j] as f64;
        right[j] = k[s + j] as f64 - u;
        let mut saved = 0.0;
        for r in 0..j {
            let denom = right[r + 1] + left[j - r];
            let temp = if denom != 0.0 { n[r] / denom } else { 0.0 };
            n[r] = saved + right[r + 1] * temp;
            saved = left[j - r] * temp;
        }
        n[j] = saved;
    }
    n
}

/// Basis functions N_{s−p+r,p} (r = 0..=p) and their first derivatives at `u`.
fn basis_and_derivative(k: &[f32], s: usize, p: usize, u: f64) -> (Vec<f64>, Vec<f64>) {
    let n = basis(k, s, p, u);
    // N'_{i,p} = p·N_{i,p−1}/(k[i+p] − k[i]) − p·N_{i+1,p−1}/(k[i+p+1] − k[i+1]); the
    // lower-degree functions that are non-zero in span s are i = s−p+1 ..= s.
    let lower = basis(k, s, p - 1, u);
    let low = |i: usize| -> f64 {
        if i + p < s + 1 || i > s {
            0.0
        } else {
            lower[i + p - 1 - s]
        }
    };
    let mut d = vec![0.0; p + 1];
    for (r, dr) in d.iter_mut().enumerate() {
        let i = s - p + r;
        let mut v = 0.0;
        let a = k[i + p] as f64 - k[i] as f64;
        if a != 0.0 {
            v += p as f64 * low(i) / a;
        }
        let b = k[i + p + 1] as f64 - k[i + 1] as f64;
        if b != 0.0 {
            v -= p as f64 * low(i + 1) / b;
        }
        *dr = v;
    }
    (n, d)
}

/// A surface ready to evaluate.
pub(crate) struct Surface<'a> {
    pub u: Dir<'a>,
    pub v: Dir<'a>,
    pub pu: usize,
    pub pv: usize,
    /// Homogeneous control point (i, j), u fastest.
    pub ctrl: &'a dyn Fn(usize, usize) -> [f64; 4],
}

impl Surface<'_> {
    /// Point and partial derivatives at (u, v) in spans (su, sv).
    fn eval(&self, u: f64, su: usize, v: f64, sv: usize) -> (DVec3, DVec3, DVec3) {
        let (nu, du) = basis_and_derivative(self.u.knots, su, self.pu, u);
        let (nv, dv) = basis_and_derivative(self.v.knots, sv, self.pv, v);
        let (mut s, mut s_u, mut s_v) = (DVec4::ZERO, DVec4::ZERO, DVec4::ZERO);
        for (b, (&nvb, &dvb)) in nv.iter().zip(&dv).enumerate() {
            let j = sv - self.pv + b;
            for (a, (&nua, &dua)) in nu.iter().zip(&du).enumerate() {
                let i = su - self.pu + a;
                let c = DVec4::from((self.ctrl)(i, j));
                s += c * (nua * nvb);
                s_u += c * (dua * nvb);
                s_v += c * (nua * dvb);
            }
        }
        let w = s.w;
        let p = s.truncate() / w;
        // Quotient rule: ∂(A/w) = (∂A − (A/w)·∂w) / w.
        let pu = (s_u.truncate() - p * s_u.w) / w;
        let pv = (s_v.truncate() - p * s_v.w) / w;
        (p, pu, pv)
    }

    /// The surface normal ∂S/∂u × ∂S/∂v (OpenGL's GL_AUTO_NORMAL) at a sample. Where it
    /// vanishes (a pole, where a row of control points collapses), the normal is taken a
    /// little way into the span instead.
    fn normal(&self, u: f64, su: usize, v: f64, sv: usize, scale: f64) -> DVec3 {
        let (_, pu, pv) = self.eval(u, su, v, sv);
        let n = pu.cross(pv);
        if n.length() > 1e-12 * scale * scale {
            return n.normalize();
        }
        let ku = self.u.knots;
        let kv = self.v.knots;
        let (u0, u1) = (ku[su] as f64, ku[su + 1] as f64);
        let (v0, v1) = (kv[sv] as f64, kv[sv + 1] as f64);
        let towards = |x: f64, a: f64, b: f64| x + (0.5 * (a + b) - x) * 1e-3;
        let (_, pu, pv) = self.eval(towards(u, u0, u1), su, towards(v, v0, v1), sv);
        let n = pu.cross(pv);
        if n.length() > 0.0 && n.is_finite() {
            n.normalize()
        } else {
            DVec3::ZERO
        }
    }
}

/// Tessellates the surface into a grid mesh with normals from the partial derivatives.
/// Triangles wind counter-clockwise around ∂S/∂u × ∂S/∂v. Returns the mesh and the number of
/// triangles dropped because a point was not finite (zero-area triangles at poles are
/// tessellation artefacts and are dropped silently).
///
/// With `uvs`, each vertex also gets its texture coordinates: the parameters (u, v) mapped
/// from the knot range to [0, 1] (s along u, t along v), SGI's default for a textured surface.
pub(crate) fn tessellate(s: &Surface, segments: usize, uvs: bool) -> (Mesh, u64) {
    let us = samples(&s.u, s.pu, segments);
    let vs = samples(&s.v, s.pv, segments);
    // The parameter range of a direction: knots[p] to knots[count] (checked non-empty).
    let range = |d: &Dir, p: usize| {
        let a = d.knots.get(p).copied().unwrap_or(0.0) as f64;
        let b = d.knots.get(d.count).copied().unwrap_or(1.0) as f64;
        (a, if b > a { 1.0 / (b - a) } else { 0.0 })
    };
    let (u0, du) = range(&s.u, s.pu);
    let (v0, dv) = range(&s.v, s.pv);
    let (nu, nv) = (us.len(), vs.len());
    let mut mesh = Mesh::default();
    let mut scale = 0.0f64;
    for j in 0..s.v.count {
        for i in 0..s.u.count {
            let c = (s.ctrl)(i, j);
            if c[3] != 0.0 {
                let p = DVec3::new(c[0], c[1], c[2]) / c[3];
                if p.is_finite() {
                    scale = scale.max(p.abs().max_element());
                }
            }
        }
    }
    let scale = scale.max(1e-30);
    for &(v, sv) in &vs {
        for &(u, su) in &us {
            let (p, _, _) = s.eval(u, su, v, sv);
            mesh.positions.push(p.as_vec3());
            mesh.normals.push(s.normal(u, su, v, sv, scale).as_vec3());
            if uvs {
                mesh.uvs
                    .push([((u - u0) * du) as f32, ((v - v0) * dv) as f32]);
            }
        }
    }
    let mut nan = 0u64;
    let at = |i: usize, j: usize| (j * nu + i) as u32;
    for j in 0..nv.saturating_sub(1) {
        for i in 0..nu.saturating_sub(1) {
            for t in [
                [at(i, j), at(i + 1, j), at(i, j + 1)],
                [at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)],
            ] {
                let p = t.map(|k| mesh.positions[k as usize]);
                if !p.iter().all(|q| q.is_finite()) {
                    nan += 1;
                    continue;
                }
                if (p[1] - p[0]).cross(p[2] - p[0]) == Vec3::ZERO {
                    continue;
                }
                mesh.triangles.push(t);
            }
        }
    }
    // A zero normal (a collapsed patch) falls back to the triangle's geometric normal.
    let mut corner_normals = Vec::with_capacity(mesh.triangles.len());
    for t in &mesh.triangles {
        let mut cn = *t;
        if t.iter().any(|&k| mesh.normals[k as usize] == Vec3::ZERO) {
            let p = t.map(|k| mesh.positions[k as usize]);
            mesh.normals
                .push((p[1] - p[0]).cross(p[2] - p[0]).normalize_or_zero());
            let g = (mesh.normals.len() - 1) as u32;
            for c in cn.iter_mut() {
                if mesh.normals[*c as usize] == Vec3::ZERO {
                    *c = g;
                }
            }
        }
        corner_normals.push(cn);
    }
    mesh.corner_normals = corner_normals;
    if uvs {
        // Vertex k's coordinates are entry k, like its position.
        mesh.corner_uvs = mesh.triangles.clone();
    }
    (mesh, nan)
}
