//! Lines and points in object space: LineSet, IndexedLineSet, PointSet, and the edges or
//! vertices GL draws for a shape under DrawStyle LINES or POINTS. The traversal transforms
//! them to world space and hands them to the renderer's overlay ([`render::Overlay`]).
//!
//! Bindings follow spec §4.7's line-set columns: PER_PART is per *segment*, PER_FACE per
//! *polyline*, PER_VERTEX per vertex (the coordinate index for LineSet), with materialIndex /
//! normalIndex for the indexed kinds (the `[-1]` rule gives coordIndex). PointSet binds every
//! binding but OVERALL per point, as SGI's SoPointSet does.
//!
//! Lighting (SGI's and Coin's rule): a line or point set is lit when it has normals (a Normal
//! node or VertexProperty normals in the state) and drawn in its base colour otherwise; SGI's
//! SoLineSet/SoPointSet turn lighting off when no normals are there instead of generating
//! any. Shapes under DrawStyle LINES/POINTS keep the normals they would be shaded with filled
//! (given or generated), so they are lit.
//!
//! Analytic shapes under LINES draw the tessellation SGI's GL render uses at the default
//! Complexity (OBJECT_SPACE, 0.5): Cube one quad per face; Sphere SGI's octahedral
//! subdivision of depth 5 (each octant a triangular grid of 5 rows, vertices pushed onto the
//! sphere); Cylinder and Cone 16 sides and one section, caps as a fan of 16 triangles. Every
//! triangle edge of those strips and fans is drawn, as glPolygonMode(GL_LINE) draws them.

use std::collections::HashSet;

use glam::Vec3;
use render::{Cone, Cylinder, Mesh, Shape};

use super::shapes::{non_indexed, Attrs, Issues, Soup};
use super::state::{Binding, Coords};

/// One line end or point in object space.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct WireVertex {
    pub p: Vec3,
    /// Object-space normal; `None`: unlit.
    pub n: Option<Vec3>,
    /// Diffuse colour and transparency.
    pub color: [f32; 4],
}

/// Segments (with their depth slack, object space) and points of one shape.
#[derive(Clone, Debug, Default)]
pub(crate) struct Wire {
    pub segments: Vec<([WireVertex; 2], f32)>,
    pub points: Vec<WireVertex>,
}

/// GL clamps colour inputs to [0, 1]; NaN is 0.
fn clamp_color(c: [f32; 4]) -> [f32; 4] {
    c.map(|x| if x.is_nan() { 0.0 } else { x.clamp(0.0, 1.0) })
}

/// Resolves one binding of a line or point set to an entry of its list.
struct LineBind<'a> {
    binding: Binding,
    index: &'a [i32],
    len: usize,
}

/// Inventor's counters for one vertex of a line set.
#[derive(Clone, Copy)]
struct At {
    segment: usize,
    polyline: usize,
    vertex: usize,
    pos: usize,
}

impl LineBind<'_> {
    /// The entry for a vertex, clamped into the list (and counted) when out of range; `None`
    /// for an empty list.
    fn at(&self, c: At, range: &mut u64, short: &mut u64) -> Option<usize> {
        if self.len == 0 {
            return None;
        }
        let lookup = |i: usize, short: &mut u64| -> i64 {
            match self.index.get(i).or(self.index.last()) {
                Some(&v) => {
                    if i >= self.index.len() {
                        *short += 1;
                    }
                    v as i64
                }
                None => 0,
            }
        };
        let raw: i64 = match self.binding {
            Binding::Overall => 0,
            Binding::PerPart => c.segment as i64,
            Binding::PerFace => c.polyline as i64,
            Binding::PerVertex => c.vertex as i64,
            Binding::PerPartIndexed => lookup(c.segment, short),
            Binding::PerFaceIndexed => lookup(c.polyline, short),
            Binding::PerVertexIndexed => lookup(c.pos, short),
        };
        if raw < 0 || raw as u64 >= self.len as u64 {
            *range += 1;
            return Some(if raw < 0 { 0 } else { self.len - 1 });
        }
        Some(raw as usize)
    }
}

/// The `[-1]` rule: an empty index list or a single negative value means coordIndex.
fn effective<'a>(list: &'a [i32], coord_index: &'a [i32]) -> &'a [i32] {
    if list.is_empty() || (list.len() == 1 && list[0] < 0) {
        coord_index
    } else {
        list
    }
}

/// The attributes of one line or point set, resolved vertex by vertex.
struct Resolver<'a, 'b> {
    a: &'b Attrs<'a>,
    color: LineBind<'b>,
    normal: LineBind<'b>,
}

impl Resolver<'_, '_> {
    fn vertex(&self, coord: usize, c: At, issues: &mut Issues) -> WireVertex {
        let ci = self
            .color
            .at(c, &mut issues.color_range, &mut issues.index_short)
            .unwrap_or(0);
        let n = self
            .normal
            .at(c, &mut issues.normal_range, &mut issues.index_short)
            .and_then(|k| self.a.normals.get(k))
            .map(|&n| Vec3::from(n));
        WireVertex {
            p: self.a.coords.point(coord),
            n,
            color: clamp_color(self.a.material.entry(ci)),
        }
    }
}

/// The fields of a LineSet or IndexedLineSet that say where its polylines are.
#[derive(Clone, Copy)]
pub(crate) struct LineFields<'a> {
    /// IndexedLineSet (else LineSet: `coord_index` is not read).
    pub indexed: bool,
    pub coord_index: &'a [i32],
    pub material_index: &'a [i32],
    pub normal_index: &'a [i32],
    pub start: i32,
    pub num_vertices: &'a [i32],
}

/// Polylines of a LineSet (`coord_index` empty: runs of `num_vertices` from `start`) or an
/// IndexedLineSet (runs of coordIndex separated by −1).
pub(crate) fn line_set(a: &Attrs, f: &LineFields, issues: &mut Issues) -> Wire {
    let LineFields {
        indexed,
        coord_index,
        material_index,
        normal_index,
        start,
        num_vertices,
    } = *f;
    let fix = |b: Binding| if indexed { b } else { non_indexed(b) };
    let r = Resolver {
        a,
        color: LineBind {
            binding: fix(a.material_binding),
            index: effective(material_index, coord_index),
            len: a.material.len(),
        },
        normal: LineBind {
            binding: fix(a.normal_binding),
            index: effective(normal_index, coord_index),
            len: a.normals.len(),
        },
    };
    let n = a.coords.len();
    let mut wire = Wire::default();
    if n == 0 {
        issues.no_coords += 1;
        return wire;
    }
    // Each polyline as (coordinate, position in coordIndex, vertex counter) triples.
    let mut runs: Vec<Vec<(usize, usize, usize)>> = Vec::new();
    if indexed {
        let mut run = Vec::new();
        let mut v = 0usize;
        for (i, &k) in coord_index.iter().enumerate() {
            if k < 0 {
                runs.push(std::mem::take(&mut run));
                continue;
            }
            let coord = if k as usize >= n {
                issues.coord_range += 1;
                n - 1
            } else {
                k as usize
            };
            run.push((coord, i, v));
            v += 1;
        }
        if !run.is_empty() {
            runs.push(run);
        }
    } else {
        let mut v = start.max(0) as usize;
        for &count in num_vertices {
            let avail = n.saturating_sub(v);
            let mut c = if count < 0 { avail } else { count as usize };
            if c > avail {
                issues.coord_range += 1;
                c = avail;
            }
            runs.push((v..v + c).map(|k| (k, k, k)).collect());
            v = v.saturating_add(c);
        }
    }
    let mut segment = 0usize;
    for (polyline, run) in runs.iter().enumerate() {
        for pair in run.windows(2) {
            let ends = [pair[0], pair[1]].map(|(coord, pos, vertex)| {
                r.vertex(
                    coord,
                    At {
                        segment,
                        polyline,
                        vertex,
                        pos,
                    },
                    issues,
                )
            });
            if ends.iter().all(|e| e.p.is_finite()) {
                wire.segments.push((ends, 0.0));
            } else {
                issues.nan += 1;
            }
            segment += 1;
        }
    }
    wire
}

/// PointSet: `num_points` coordinates from `start` (−1: all that remain).
pub(crate) fn point_set(a: &Attrs, start: i32, num_points: i32, issues: &mut Issues) -> Wire {
    // SoPointSet binds PER_PART, PER_FACE and PER_VERTEX (indexed or not) per point.
    let per_point = |b: Binding| match b {
        Binding::Overall => Binding::Overall,
        _ => Binding::PerVertex,
    };
    let r = Resolver {
        a,
        color: LineBind {
            binding: per_point(a.material_binding),
            index: &[],
            len: a.material.len(),
        },
        normal: LineBind {
            binding: per_point(a.normal_binding),
            index: &[],
            len: a.normals.len(),
        },
    };
    let n = a.coords.len();
    let first = start.max(0) as usize;
    let avail = n.saturating_sub(first);
    let count = if num_points < 0 {
        avail
    } else if num_points as usize > avail {
        issues.coord_range += 1;
        avail
    } else {
        num_points as usize
    };
    let mut wire = Wire::default();
    for k in first..first + count {
        let at = At {
            segment: k,
            polyline: k,
            vertex: k,
            pos: k,
        };
        let v = r.vertex(k, at, issues);
        if v.p.is_finite() {
            wire.points.push(v);
        } else {
            issues.nan += 1;
        }
    }
    wire
}

/// A position's identity for matching and deduplication: its bits, with −0 taken as +0 (the
/// sphere's octants meet on coordinate planes that some compute as −0).
fn key(p: Vec3) -> [u32; 3] {
    p.to_array().map(|x| (x + 0.0).to_bits())
}

/// The corners of a finished mesh as wire vertices: (triangle, corner) → vertex.
fn mesh_vertex(mesh: &Mesh, t: usize, k: usize, base: [f32; 4]) -> Option<WireVertex> {
    let tri = mesh.triangles.get(t)?;
    let p = *mesh.positions.get(*tri.get(k)? as usize)?;
    let n = mesh
        .corner_normals
        .get(t)
        .and_then(|c| mesh.normals.get(c[k] as usize))
        .copied();
    let color = mesh
        .corner_colors
        .get(t)
        .and_then(|c| mesh.colors.get(c[k] as usize))
        .copied()
        .unwrap_or(base);
    Some(WireVertex {
        p,
        n,
        color: clamp_color(color),
    })
}

/// The edges GL's line mode draws for a polygonal shape: the outline of every polygon of the
/// soup (for a QuadMesh, whose soup holds each quad as two triangles, the quad's four sides),
/// taken from the finished mesh so that they carry its normals (given or generated) and
/// colours. The mesh is compacted, so its edges are matched to the soup's by position (bit
/// for bit: both come from the same `Coords::point`). Each edge is drawn once, with the
/// attributes of the first triangle that has it.
pub(crate) fn mesh_edges(
    soup: &Soup,
    coords: Coords,
    mesh: &Mesh,
    quads: bool,
    base: [f32; 4],
) -> Wire {
    let unordered = |a: [u32; 3], b: [u32; 3]| if a <= b { (a, b) } else { (b, a) };
    let corner_key = |c: u32| -> Option<[u32; 3]> {
        let coord = soup.corners.get(c as usize)?.coord as usize;
        (coord < coords.len()).then(|| key(coords.point(coord)))
    };
    let mut allowed: HashSet<([u32; 3], [u32; 3])> = HashSet::new();
    for (f, &(s, l)) in soup.faces.iter().enumerate() {
        for k in 0..l {
            // A QuadMesh's triangles (P[r,c], P[r+1,c], P[r+1,c+1]) and
            // (P[r,c], P[r+1,c+1], P[r,c+1]) share the diagonal: corners 2–0 of the first,
            // 0–1 of the second.
            if quads && ((f % 2 == 0 && k == 2) || (f % 2 == 1 && k == 0)) {
                continue;
            }
            let (a, b) = (s + k, s + (k + 1) % l);
            if let (Some(pa), Some(pb)) = (corner_key(a), corner_key(b)) {
                allowed.insert(unordered(pa, pb));
            }
        }
    }
    let mut drawn: HashSet<([u32; 3], [u32; 3])> = HashSet::new();
    let mut wire = Wire::default();
    for t in 0..mesh.triangles.len() {
        for k in 0..3 {
            let (Some(a), Some(b)) = (
                mesh_vertex(mesh, t, k, base),
                mesh_vertex(mesh, t, (k + 1) % 3, base),
            ) else {
                continue;
            };
            let e = unordered(key(a.p), key(b.p));
            if allowed.contains(&e) && drawn.insert(e) {
                wire.segments.push(([a, b], 0.0));
            }
        }
    }
    wire
}

/// The vertices GL's point mode draws for a polygonal shape: each position once, with the
/// attributes of its first corner in the mesh.
pub(crate) fn mesh_points(mesh: &Mesh, base: [f32; 4]) -> Wire {
    let mut seen: HashSet<[u32; 3]> = HashSet::new();
    let mut wire = Wire::default();
    for t in 0..mesh.triangles.len() {
        for k in 0..3 {
            if let Some(v) = mesh_vertex(mesh, t, k, base) {
                if seen.insert(key(v.p)) {
                    wire.points.push(v);
                }
            }
        }
    }
    wire
}

/// SGI's object-space sphere tessellation depth at Complexity 0.5 (`-20 + 50·0.5`).
pub(crate) const SPHERE_DEPTH: usize = 5;
/// SGI's sides of a cylinder or cone at Complexity 0.5 (`0.5·26 + 3`), in one section.
pub(crate) const RING_SIDES: usize = 16;

/// Edges (`points` false) or vertices of an analytic shape's GL tessellation, in object
/// space, with per-part colours from `part_color(part)` (Cube faces +z, −z, −x, +x, +y, −y;
/// Cone sides, bottom; Cylinder sides, top, bottom). Each segment's slack is how far its
/// midpoint lies inside the true surface (the chord error), so that the wireframe still
/// shows over the same shape cast filled.
pub(crate) fn analytic(
    shape: &Shape,
    points: bool,
    part_color: &dyn Fn(usize) -> [f32; 4],
) -> Wire {
    let mut tris: Vec<([Vec3; 3], [Vec3; 3], usize)> = Vec::new();
    let mut quads: Vec<([Vec3; 4], Vec3, usize)> = Vec::new();
    // How far a segment's midpoint lies inside the true surface.
    let mut slack_of: Box<dyn Fn(Vec3, Vec3) -> f32> = Box::new(|_, _| 0.0);
    match *shape {
        Shape::Sphere { radius } => {
            sphere_triangles(radius, &mut tris);
            slack_of =
                Box::new(move |a: Vec3, b: Vec3| (radius - (0.5 * (a + b)).length()).max(0.0));
        }
        Shape::Cuboid { half } => {
            let h = half;
            // (normal, two tangent axes) per face in part order.
            let faces = [
                (Vec3::Z, Vec3::X, Vec3::Y),
                (Vec3::NEG_Z, Vec3::Y, Vec3::X),
                (Vec3::NEG_X, Vec3::Z, Vec3::Y),
                (Vec3::X, Vec3::Y, Vec3::Z),
                (Vec3::Y, Vec3::Z, Vec3::X),
                (Vec3::NEG_Y, Vec3::X, Vec3::Z),
            ];
            for (part, (n, u, v)) in faces.into_iter().enumerate() {
                let c = n * h;
                let (u, v) = (u * h, v * h);
                quads.push(([c - u - v, c + u - v, c + u + v, c - u + v], n, part));
            }
        }
        Shape::Cylinder(Cylinder {
            radius,
            height,
            parts,
        }) => {
            let y = 0.5 * height;
            let ring = ring();
            for k in 0..RING_SIDES {
                let (a, b) = (ring[k], ring[(k + 1) % RING_SIDES]);
                let (pa, pb) = (
                    Vec3::new(a.x * radius, 0.0, a.y * radius),
                    Vec3::new(b.x * radius, 0.0, b.y * radius),
                );
                let (na, nb) = (Vec3::new(a.x, 0.0, a.y), Vec3::new(b.x, 0.0, b.y));
                if parts & Cylinder::SIDES != 0 {
                    let (ta, tb, ba, bb) = (
                        pa + Vec3::Y * y,
                        pb + Vec3::Y * y,
                        pa - Vec3::Y * y,
                        pb - Vec3::Y * y,
                    );
                    tris.push(([ba, ta, bb], [na, na, nb], 0));
                    tris.push(([ta, bb, tb], [na, nb, nb], 0));
                }
                if parts & Cylinder::TOP != 0 {
                    let c = Vec3::Y * y;
                    tris.push(([c, pa + c, pb + c], [Vec3::Y; 3], 1));
                }
                if parts & Cylinder::BOTTOM != 0 {
                    let c = -Vec3::Y * y;
                    tris.push(([c, pb + c, pa + c], [Vec3::NEG_Y; 3], 2));
                }
            }
            slack_of = Box::new(move |a: Vec3, b: Vec3| rim_chord(a, b, radius));
        }
        Shape::Cone(Cone {
            bottom_radius,
            height,
            parts,
        }) => {
            let y = 0.5 * height;
            let ring = ring();
            // The side normal leans up by the half angle: (cos φ·x, sin φ, cos φ·z) with
            // tan φ = r / h.
            let slope = (bottom_radius / height).atan();
            for k in 0..RING_SIDES {
                let (a, b) = (ring[k], ring[(k + 1) % RING_SIDES]);
                let pa = Vec3::new(a.x * bottom_radius, -y, a.y * bottom_radius);
                let pb = Vec3::new(b.x * bottom_radius, -y, b.y * bottom_radius);
                let n =
                    |d: glam::Vec2| Vec3::new(slope.cos() * d.x, slope.sin(), slope.cos() * d.y);
                if parts & Cone::SIDES != 0 {
                    let apex = Vec3::Y * y;
                    tris.push(([pa, apex, pb], [n(a), n(a), n(b)], 0));
                }
                if parts & Cone::BOTTOM != 0 {
                    let c = -Vec3::Y * y;
                    tris.push(([c, pb, pa], [Vec3::NEG_Y; 3], 1));
                }
            }
            slack_of = Box::new(move |a: Vec3, b: Vec3| rim_chord(a, b, bottom_radius));
        }
        Shape::Mesh(_) => {}
    }
    let mut wire = Wire::default();
    let vertex = |p: Vec3, n: Vec3, part: usize| WireVertex {
        p,
        n: Some(n),
        color: clamp_color(part_color(part)),
    };
    if points {
        let mut seen: HashSet<[u32; 3]> = HashSet::new();
        for (p, n, part) in tris
            .iter()
            .flat_map(|(p, n, part)| (0..3).map(move |k| (p[k], n[k], *part)))
            .chain(
                quads
                    .iter()
                    .flat_map(|(p, n, part)| (0..4).map(move |k| (p[k], *n, *part))),
            )
        {
            if seen.insert(key(p)) {
                wire.points.push(vertex(p, n, part));
            }
        }
        return wire;
    }
    let mut drawn: HashSet<([u32; 3], [u32; 3])> = HashSet::new();
    let mut edge = |a: (Vec3, Vec3), b: (Vec3, Vec3), part: usize, wire: &mut Wire| {
        let (ka, kb) = (key(a.0), key(b.0));
        let e = if ka <= kb {
            (ka, kb, part)
        } else {
            (kb, ka, part)
        };
        if drawn.insert((e.0, e.1)) {
            let slack = slack_of(a.0, b.0);
            wire.segments
                .push(([vertex(a.0, a.1, part), vertex(b.0, b.1, part)], slack));
        }
    };
    for (p, n, part) in &tris {
        for k in 0..3 {
            let j = (k + 1) % 3;
            edge((p[k], n[k]), (p[j], n[j]), *part, &mut wire);
        }
    }
    for (p, n, part) in &quads {
        for k in 0..4 {
            let j = (k + 1) % 4;
            edge((p[k], *n), (p[j], *n), *part, &mut wire);
        }
    }
    wire
}

/// The sagitta of a chord between two rim points of radius `r` about the y axis (the side
/// between them bulges out by it); 0 for segments that are not such chords (spokes on a cap,
/// a cone's generators, a cylinder's verticals lie on the surface).
fn rim_chord(a: Vec3, b: Vec3, r: f32) -> f32 {
    let radial = |p: Vec3| Vec3::new(p.x, 0.0, p.z).length();
    let on_rim = |p: Vec3| (radial(p) - r).abs() <= 1e-5 * r;
    if on_rim(a) && on_rim(b) {
        (r - radial(0.5 * (a + b))).max(0.0)
    } else {
        0.0
    }
}

/// SGI's ring of a cylinder or cone: (sin θ, −cos θ) for θ = 2πk/16, as (x, z).
fn ring() -> Vec<glam::Vec2> {
    (0..RING_SIDES)
        .map(|k| {
            let t = std::f32::consts::TAU * k as f32 / RING_SIDES as f32;
            glam::Vec2::new(t.sin(), -t.cos())
        })
        .collect()
}

/// SGI's sphere: each octant's face of the octahedron |x| + |y| + |z| = 1 cut into a
/// triangular grid of `SPHERE_DEPTH` rows, every grid point pushed onto the sphere (its
/// normal is its direction).
fn sphere_triangles(radius: f32, out: &mut Vec<([Vec3; 3], [Vec3; 3], usize)>) {
    let d = SPHERE_DEPTH;
    for octant in 0..8 {
        let sx = if octant & 1 == 0 { 1.0 } else { -1.0 };
        let sy = if octant & 2 == 0 { 1.0 } else { -1.0 };
        let sz = if octant & 4 == 0 { 1.0 } else { -1.0 };
        // Grid point (row i from the equator, k along the row): y = i/d, and x, z share
        // the rest, x = (1 − y)·k/(d − i).
        let point = |i: usize, k: usize| -> Vec3 {
            let y = i as f32 / d as f32;
            let w = 1.0 - y;
            let x = if d == i {
                0.0
            } else {
                w * k as f32 / (d - i) as f32
            };
            Vec3::new(sx * x, sy * y, sz * (w - x)).normalize()
        };
        for i in 0..d {
            let n = d - i;
            for k in 0..n {
                let (a, b, c) = (point(i, k), point(i, k + 1), point(i + 1, k));
                out.push(([a * radius, b * radius, c * radius], [a, b, c], 0));
                if k + 1 < n {
                    let e = point(i + 1, k + 1);
                    out.push(([b * radius, e * radius, c * radius], [b, e, c], 0));
                }
            }
        }
    }
}

impl Wire {
    /// The vertices of the segments, each position once: what GL's point mode draws of
    /// a line set.
    pub(crate) fn into_points(self) -> Wire {
        let mut seen: HashSet<[u32; 3]> = HashSet::new();
        let mut points = self.points;
        for (ends, _) in self.segments {
            for e in ends {
                if seen.insert(key(e.p)) {
                    points.push(e);
                }
            }
        }
        Wire {
            segments: Vec::new(),
            points,
        }
    }
}
