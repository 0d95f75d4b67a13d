//! Polygonal shapes → [`render::Mesh`]: the binding table of spec §4.7, triangulation, and
//! normal generation (§4.8).
//!
//! Each shape kind first produces a [`Soup`]: faces made of corners, each corner naming its
//! coordinate, colour and normal entries as the shape's bindings say. [`finish`] then
//! triangulates the faces, generates normals where none are given, flips clockwise shapes so
//! that triangles are counter-clockwise seen from the front, drops degenerate triangles, and
//! compacts the referenced entries into the mesh.
//!
//! ```text
//! IndexedFaceSet { coordIndex [ 0, 1, 2, 3, -1 ] materialIndex [ 0 ] }   # one quad, 2 triangles
//! ```

use super::normals;
use super::state::{Binding, Coords, MaterialState, Ordering};
use super::triangulate;
use super::ShortPolygons;
use glam::{DVec3, Vec3};
use render::Mesh;
use std::collections::HashMap;

/// "No entry": an OVERALL colour (the material's) or a normal still to be generated.
pub(crate) const NONE: u32 = u32::MAX;

/// Polygons with more vertices than this are fan-triangulated even when concave: ear
/// clipping is quadratic or worse, and such polygons do not occur in real scenes.
const MAX_EAR_CLIP: usize = 4096;

#[derive(Clone, Copy, Debug)]
pub(crate) struct Corner {
    pub coord: u32,
    pub color: u32,
    pub normal: u32,
    /// Index into the texture coordinate list ([`Uvs::List`]), else [`NONE`].
    pub uv: u32,
}

/// Faces (runs of corners) before triangulation.
#[derive(Default, Debug)]
pub(crate) struct Soup {
    pub corners: Vec<Corner>,
    /// (first corner, corner count); every face has at least 3 corners.
    pub faces: Vec<(u32, u32)>,
}

impl Soup {
    /// Appends the face of `corners` (each the coordinate index as the file gives it, its
    /// counters and, for generated normals, its normal's index), or, when an index names no
    /// coordinate, only the count in `issues.no_coords`.
    fn push_face(
        &mut self,
        binds: &Binds,
        n_coords: usize,
        corners: impl IntoIterator<Item = (i64, Counters, Option<u32>)>,
        issues: &mut Issues,
    ) {
        let first = self.corners.len();
        let mut ok = true;
        for (index, counters, normal) in corners {
            match clamp_coord(index, n_coords, issues) {
                Some(ci) => {
                    let mut corner = binds.corner(ci, counters, issues);
                    if let Some(k) = normal {
                        corner.normal = k;
                    }
                    self.corners.push(corner);
                }
                None => ok = false,
            }
        }
        if ok {
            let count = self.corners.len() - first;
            self.faces.push((first as u32, count as u32));
        } else {
            issues.no_coords += 1;
            self.corners.truncate(first);
        }
    }
}

/// Problems met while building one mesh, turned into warnings and stats by the caller.
#[derive(Default, Debug, Clone, Copy)]
pub(crate) struct Issues {
    pub coord_range: u64,
    pub color_range: u64,
    pub normal_range: u64,
    pub uv_range: u64,
    /// A materialIndex or normalIndex list shorter than the shape needs.
    pub index_short: u64,
    pub nan: u64,
    pub degenerate: u64,
    pub zero_normals: u64,
    pub big_polygons: u64,
    /// Polygons dropped because there were no coordinates at all.
    pub no_coords: u64,
    /// IndexedFaceSet polygons with fewer than three indices that more polygons follow
    /// (where SGI's and Coin's readings differ, see [`ShortPolygons`]).
    pub short_polygons: u64,
    /// Polygons not drawn because [`ShortPolygons::EndFaceSet`] ended their face set.
    pub cut_polygons: u64,
}

/// What a shape binds and to which lists.
#[derive(Clone, Copy)]
pub(crate) struct Attrs<'a> {
    pub coords: Coords<'a>,
    /// Empty: generate.
    pub normals: &'a [[f32; 3]],
    pub normal_binding: Binding,
    pub material: MaterialState<'a>,
    pub material_binding: Binding,
    /// Where texture coordinates come from (only textured shapes have them).
    pub uvs: Uvs<'a>,
    /// TextureCoordinateBinding (PER_VERTEX or PER_VERTEX_INDEXED).
    pub uv_binding: Binding,
    /// The shape's textureCoordIndex (indexed shapes; `[-1]` means coordIndex).
    pub uv_index: &'a [i32],
}

/// A mesh's texture coordinates.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Uvs<'a> {
    /// None: the shape is not textured, or a texture function computes them.
    None,
    /// A TextureCoordinate2 (or VertexProperty texCoord) list, by the binding.
    List(&'a [[f32; 2]]),
    /// SGI's default: the bounding-box rule ([`super::texture::BoxRule`]).
    BoundingBox,
}

impl Attrs<'_> {
    /// True when normals come from the given list (else they are generated).
    pub fn has_normals(&self) -> bool {
        !self.normals.is_empty()
    }

    /// True when colours vary over the shape (else the instance material carries them).
    pub fn has_colors(&self) -> bool {
        self.material_binding != Binding::Overall
    }
}

/// Inventor's counters for one corner (spec §4.7): part, face, vertex and index position.
#[derive(Clone, Copy)]
struct Counters {
    part: usize,
    face: usize,
    vertex: usize,
    pos: usize,
}

/// One binding resolved against its lists.
struct Bind<'a> {
    binding: Binding,
    /// The effective index list for *_INDEXED bindings (coordIndex through the `[-1]` rule).
    index: &'a [i32],
    /// Length of the bound list (colours or normals).
    len: usize,
}

#[derive(Clone, Copy)]
enum What {
    Color,
    Normal,
    Uv,
}

impl Bind<'_> {
    fn at(&self, c: Counters, what: What, issues: &mut Issues) -> u32 {
        let raw: i64 = match self.binding {
            Binding::Overall => 0,
            Binding::PerPart => c.part as i64,
            Binding::PerFace => c.face as i64,
            Binding::PerVertex => c.vertex as i64,
            Binding::PerPartIndexed => self.lookup(c.part, issues),
            Binding::PerFaceIndexed => self.lookup(c.face, issues),
            Binding::PerVertexIndexed => self.lookup(c.pos, issues),
        };
        if self.len == 0 {
            return 0;
        }
        if raw < 0 || raw as u64 >= self.len as u64 {
            match what {
                What::Color => issues.color_range += 1,
                What::Normal => issues.normal_range += 1,
                What::Uv => issues.uv_range += 1,
            }
            return if raw < 0 { 0 } else { (self.len - 1) as u32 };
        }
        raw as u32
    }

    fn lookup(&self, i: usize, issues: &mut Issues) -> i64 {
        match self.index.get(i).or(self.index.last()) {
            Some(&v) => {
                if i >= self.index.len() {
                    issues.index_short += 1;
                }
                v as i64
            }
            None => 0,
        }
    }
}

/// The `[-1]` rule: an index list that is empty or a single negative value means "use
/// coordIndex" (spec §4.6).
fn effective_index<'a>(list: &'a [i32], coord_index: &'a [i32]) -> &'a [i32] {
    if list.is_empty() || (list.len() == 1 && list[0] < 0) {
        coord_index
    } else {
        list
    }
}

/// Non-indexed shapes treat every *_INDEXED binding as the non-indexed one.
pub(super) fn non_indexed(b: Binding) -> Binding {
    match b {
        Binding::PerPartIndexed => Binding::PerPart,
        Binding::PerFaceIndexed => Binding::PerFace,
        Binding::PerVertexIndexed => Binding::PerVertex,
        other => other,
    }
}

struct Binds<'a> {
    color: Option<Bind<'a>>,
    normal: Option<Bind<'a>>,
    uv: Option<Bind<'a>>,
}

impl<'a> Binds<'a> {
    /// An indexed shape's bindings: its materialIndex and normalIndex, each standing for
    /// the coordIndex when it is `[-1]` or empty.
    fn indexed(
        a: &Attrs<'a>,
        coord_index: &'a [i32],
        material_index: &'a [i32],
        normal_index: &'a [i32],
    ) -> Self {
        Binds::new(
            a,
            effective_index(material_index, coord_index),
            effective_index(normal_index, coord_index),
            coord_index,
            true,
        )
    }

    /// A non-indexed shape's bindings (FaceSet, TriangleStripSet, QuadMesh).
    fn non_indexed(a: &Attrs<'a>) -> Self {
        Binds::new(a, &[], &[], &[], false)
    }

    /// `coord_index`: the shape's coordIndex, for the `[-1]` rule of the textureCoordIndex
    /// (empty for non-indexed shapes).
    fn new(
        a: &Attrs<'a>,
        mat_index: &'a [i32],
        norm_index: &'a [i32],
        coord_index: &'a [i32],
        indexed: bool,
    ) -> Self {
        let fix = |b: Binding| if indexed { b } else { non_indexed(b) };
        Binds {
            color: a.has_colors().then(|| Bind {
                binding: fix(a.material_binding),
                index: mat_index,
                len: a.material.len(),
            }),
            normal: a.has_normals().then(|| Bind {
                binding: fix(a.normal_binding),
                index: norm_index,
                len: a.normals.len(),
            }),
            uv: match a.uvs {
                Uvs::List(list) => Some(Bind {
                    binding: fix(a.uv_binding),
                    index: effective_index(a.uv_index, coord_index),
                    len: list.len(),
                }),
                _ => None,
            },
        }
    }

    fn corner(&self, coord: u32, c: Counters, issues: &mut Issues) -> Corner {
        Corner {
            coord,
            color: self
                .color
                .as_ref()
                .map_or(NONE, |b| b.at(c, What::Color, issues)),
            normal: self
                .normal
                .as_ref()
                .map_or(NONE, |b| b.at(c, What::Normal, issues)),
            uv: self.uv.as_ref().map_or(NONE, |b| b.at(c, What::Uv, issues)),
        }
    }
}

/// Clamps a coordinate index into the list (spec §4.7: clamp to the last entry and warn).
fn clamp_coord(i: i64, len: usize, issues: &mut Issues) -> Option<u32> {
    if len == 0 {
        return None;
    }
    if i < 0 || i as u64 >= len as u64 {
        issues.coord_range += 1;
        return Some(if i < 0 { 0 } else { (len - 1) as u32 });
    }
    Some(i as u32)
}

/// IndexedFaceSet: polygons are runs of coordIndex separated by −1. A polygon with fewer than
/// three indices is skipped, or under [`ShortPolygons::EndFaceSet`] ends the face set.
pub(crate) fn indexed_face_set(
    a: &Attrs,
    coord_index: &[i32],
    material_index: &[i32],
    normal_index: &[i32],
    short: ShortPolygons,
    issues: &mut Issues,
) -> Soup {
    let binds = Binds::indexed(a, coord_index, material_index, normal_index);
    let n = a.coords.len();
    let mut soup = Soup::default();
    let (mut f, mut v) = (0usize, 0usize);
    let mut i = 0usize;
    while i < coord_index.len() {
        let start = soup.corners.len();
        let first = i;
        let mut dropped = false;
        while i < coord_index.len() && coord_index[i] >= 0 {
            let c = Counters {
                part: f,
                face: f,
                vertex: v,
                pos: i,
            };
            v += 1;
            match clamp_coord(coord_index[i] as i64, n, issues) {
                Some(ci) => {
                    let repeat = soup.corners.len() > start
                        && soup.corners.last().is_some_and(|l| l.coord == ci);
                    if !repeat {
                        soup.corners.push(binds.corner(ci, c, issues));
                    }
                }
                None => dropped = true,
            }
            i += 1;
        }
        // A closing vertex equal to the first adds nothing but a zero-length edge.
        if soup.corners.len() - start > 3
            && soup.corners.last().map(|c| c.coord) == soup.corners.get(start).map(|c| c.coord)
        {
            soup.corners.pop();
        }
        let len = soup.corners.len() - start;
        let more = i + 1 < coord_index.len();
        if i - first < 3 && more {
            issues.short_polygons += 1;
            if short == ShortPolygons::EndFaceSet {
                soup.corners.truncate(start);
                issues.cut_polygons += coord_index[i + 1..]
                    .split(|&k| k < 0)
                    .filter(|p| !p.is_empty())
                    .count() as u64;
                break;
            }
        }
        if dropped {
            issues.no_coords += 1;
            soup.corners.truncate(start);
        } else if len >= 3 {
            soup.faces.push((start as u32, len as u32));
        } else {
            soup.corners.truncate(start);
        }
        f += 1;
        i += 1; // the −1 (or the end)
    }
    soup
}

/// Corner `q` of strip triangle `k` in strip order: (k, k+1, k+2) for even k, (k+1, k, k+2)
/// for odd k, so all triangles of a strip keep one orientation.
fn strip_corners(k: usize) -> [usize; 3] {
    if k.is_multiple_of(2) {
        [k, k + 1, k + 2]
    } else {
        [k + 1, k, k + 2]
    }
}

/// IndexedTriangleStripSet: strips are runs of coordIndex separated by −1.
pub(crate) fn indexed_triangle_strip_set(
    a: &Attrs,
    coord_index: &[i32],
    material_index: &[i32],
    normal_index: &[i32],
    issues: &mut Issues,
) -> Soup {
    let binds = Binds::indexed(a, coord_index, material_index, normal_index);
    let n = a.coords.len();
    let mut soup = Soup::default();
    let (mut s, mut t, mut v) = (0usize, 0usize, 0usize);
    let mut i = 0usize;
    while i < coord_index.len() {
        let start = i;
        while i < coord_index.len() && coord_index[i] >= 0 {
            i += 1;
        }
        let len = i - start;
        for k in 0..len.saturating_sub(2) {
            let corners = strip_corners(k).map(|q| {
                let pos = start + q;
                let c = Counters {
                    part: s,
                    face: t,
                    vertex: v + q,
                    pos,
                };
                (i64::from(coord_index[pos]), c, None)
            });
            soup.push_face(&binds, n, corners, issues);
            t += 1;
        }
        s += 1;
        v += len;
        i += 1;
    }
    soup
}

/// The vertex counts of a FaceSet or TriangleStripSet: −1 means "all remaining coordinates".
/// A count that runs past the end of the coordinates is cut there (and counted): the missing
/// vertices would all clamp to the last coordinate and draw nothing.
fn runs(num_vertices: &[i32], start: usize, n_coords: usize, issues: &mut Issues) -> Vec<usize> {
    let mut out = Vec::with_capacity(num_vertices.len());
    let mut v = start;
    for &nv in num_vertices {
        let avail = n_coords.saturating_sub(v);
        let mut count = if nv < 0 { avail } else { nv as usize };
        if count > avail {
            issues.coord_range += 1;
            count = avail;
        }
        out.push(count);
        v = v.saturating_add(count);
    }
    out
}

/// FaceSet: face i takes the next numVertices[i] coordinates from startIndex on.
pub(crate) fn face_set(
    a: &Attrs,
    start_index: i32,
    num_vertices: &[i32],
    issues: &mut Issues,
) -> Soup {
    let binds = Binds::non_indexed(a);
    let n = a.coords.len();
    let mut soup = Soup::default();
    let mut v = start_index.max(0) as usize;
    for (f, count) in runs(num_vertices, v, n, issues).into_iter().enumerate() {
        if count >= 3 {
            let corners = (v..v + count).map(|vk| {
                let c = Counters {
                    part: f,
                    face: f,
                    vertex: vk,
                    pos: vk,
                };
                (vk as i64, c, None)
            });
            soup.push_face(&binds, n, corners, issues);
        }
        v = v.saturating_add(count);
    }
    soup
}

/// TriangleStripSet: strip i takes the next numVertices[i] coordinates from startIndex on.
pub(crate) fn triangle_strip_set(
    a: &Attrs,
    start_index: i32,
    num_vertices: &[i32],
    issues: &mut Issues,
) -> Soup {
    let binds = Binds::non_indexed(a);
    let n = a.coords.len();
    let mut soup = Soup::default();
    let mut v = start_index.max(0) as usize;
    let mut t = 0usize;
    for (s, count) in runs(num_vertices, v, n, issues).into_iter().enumerate() {
        for k in 0..count.saturating_sub(2) {
            let corners = strip_corners(k).map(|q| {
                let vk = v + q;
                let c = Counters {
                    part: s,
                    face: t,
                    vertex: vk,
                    pos: vk,
                };
                (vk as i64, c, None)
            });
            soup.push_face(&binds, n, corners, issues);
            t += 1;
        }
        v = v.saturating_add(count);
    }
    soup
}

/// QuadMesh: `rows` × `cols` vertices from startIndex, row by row; quad (r, c) splits along
/// its P[r,c]–P[r+1,c+1] diagonal into (P[r,c], P[r+1,c], P[r+1,c+1]) and
/// (P[r,c], P[r+1,c+1], P[r,c+1]), with the winding of (P[r+1,c] − P[r,c]) × (P[r,c+1] − P[r,c]).
///
/// Why this diagonal: a non-planar quad's surface depends on it. SGI drew quad strips, whose
/// split is up to the GL driver (the spec's §4.6 reads the other diagonal from SGI's primitive
/// generator); Coin, the independent implementation we check visibility against, picks this
/// one, and with the other the CyberHeads faces disagree with Coin's depth on most pixels.
///
/// With `generate`, corner normals index the QuadMesh generator's per-vertex list by vertex
/// number (r·cols + c). Returns the soup and the number of rows actually used.
pub(crate) fn quad_mesh(
    a: &Attrs,
    start_index: i32,
    rows: usize,
    cols: usize,
    generate: bool,
    issues: &mut Issues,
) -> (Soup, usize) {
    let binds = Binds::non_indexed(a);
    let n = a.coords.len();
    let start = start_index.max(0) as usize;
    let mut soup = Soup::default();
    // Rows past the end of the coordinates are cut (and counted), as for FaceSet.
    let avail_rows = n.saturating_sub(start) / cols.max(1);
    let rows = if rows > avail_rows {
        issues.coord_range += 1;
        avail_rows
    } else {
        rows
    };
    if rows < 2 || cols < 2 {
        return (soup, rows);
    }
    for r in 0..rows - 1 {
        for c in 0..cols - 1 {
            let quad = r * (cols - 1) + c;
            for tri in [
                [(r, c), (r + 1, c), (r + 1, c + 1)],
                [(r, c), (r + 1, c + 1), (r, c + 1)],
            ] {
                let corners = tri.map(|(rr, cc)| {
                    let local = rr * cols + cc;
                    let vk = start + local;
                    let counters = Counters {
                        part: r,
                        face: quad,
                        vertex: vk,
                        pos: vk,
                    };
                    (vk as i64, counters, generate.then_some(local as u32))
                });
                soup.push_face(&binds, n, corners, issues);
            }
        }
    }
    (soup, rows)
}

/// Where a mesh's normals come from.
pub(crate) enum NormalSource<'a> {
    /// The shape's normal list, indexed by [`Corner::normal`].
    Given(&'a [[f32; 3]]),
    /// A list computed for the shape (QuadMesh's generator), indexed the same way.
    Computed(Vec<Vec3>),
    /// The polygon generator of spec §4.8.
    Generate,
}

/// Triangulation and normal settings of one mesh (from ShapeHints).
pub(crate) struct Finish<'a> {
    pub coords: Coords<'a>,
    pub normals: NormalSource<'a>,
    /// The colour lists when corners carry colours.
    pub colors: Option<MaterialState<'a>>,
    pub convex: bool,
    pub ordering: Ordering,
    pub crease_angle: f32,
    /// Texture coordinates to store (none for untextured shapes).
    pub uvs: Uvs<'a>,
}

/// Newell's face normal: Σ (p_i − p_0) × (p_{i+1} − p_0) over the polygon, not normalised.
pub(crate) fn newell(points: &[DVec3]) -> DVec3 {
    let mut n = DVec3::ZERO;
    if let Some(&p0) = points.first() {
        for w in points.windows(2).skip(1) {
            n += (w[0] - p0).cross(w[1] - p0);
        }
    }
    n
}

/// Compacts entries referenced by index into a new list.
struct Remap {
    map: HashMap<u32, u32>,
}

impl Remap {
    fn new() -> Self {
        Remap {
            map: HashMap::new(),
        }
    }

    fn get<T>(&mut self, key: u32, out: &mut Vec<T>, make: impl FnOnce() -> T) -> u32 {
        *self.map.entry(key).or_insert_with(|| {
            out.push(make());
            (out.len() - 1) as u32
        })
    }
}

/// Builds the mesh from a soup.
pub(crate) fn finish(soup: &Soup, fin: &Finish, issues: &mut Issues) -> Mesh {
    let corners = &soup.corners;
    let pos: Vec<Vec3> = corners
        .iter()
        .map(|c| fin.coords.point(c.coord as usize))
        .collect();
    let pos64: Vec<DVec3> = pos.iter().map(|p| p.as_dvec3()).collect();

    // Face normals (Newell), unit length or zero.
    let face_normals: Vec<DVec3> = soup
        .faces
        .iter()
        .map(|&(s, l)| {
            let n = newell(&pos64[s as usize..(s + l) as usize]);
            let len = n.length();
            if len.is_finite() && len > 0.0 {
                n / len
            } else {
                DVec3::ZERO
            }
        })
        .collect();

    // Triangles as corner triples.
    let mut tris: Vec<[u32; 3]> = Vec::with_capacity(corners.len());
    let mut local: Vec<[usize; 3]> = Vec::new();
    for (fi, &(s, l)) in soup.faces.iter().enumerate() {
        let (s, l) = (s as usize, l as usize);
        if l == 3 || fin.convex {
            for k in 1..l - 1 {
                tris.push([s as u32, (s + k) as u32, (s + k + 1) as u32]);
            }
        } else if l > MAX_EAR_CLIP {
            issues.big_polygons += 1;
            for k in 1..l - 1 {
                tris.push([s as u32, (s + k) as u32, (s + k + 1) as u32]);
            }
        } else {
            local.clear();
            triangulate::ear_clip(&pos64[s..s + l], face_normals[fi], &mut local);
            tris.extend(
                local
                    .iter()
                    .map(|t| [(s + t[0]) as u32, (s + t[1]) as u32, (s + t[2]) as u32]),
            );
        }
    }

    let clockwise = fin.ordering == Ordering::Clockwise;
    let generated: Vec<Vec3> = match fin.normals {
        NormalSource::Generate => normals::generate(
            &pos,
            &soup.faces,
            &face_normals,
            fin.crease_angle,
            clockwise,
        ),
        _ => Vec::new(),
    };

    let mut mesh = Mesh::default();
    let mut pos_map = Remap::new();
    let mut normal_map = Remap::new();
    let mut generated_map: HashMap<[u32; 3], u32> = HashMap::new();
    let mut color_map = Remap::new();
    let mut uv_map = Remap::new();
    // The default coordinates' box: the corners the triangles use (SGI's box of the
    // coordinates the shape references).
    let box_rule = matches!(fin.uvs, Uvs::BoundingBox)
        .then(|| super::texture::BoxRule::new(tris.iter().flatten().map(|&c| pos[c as usize])));
    for t in tris {
        let p = [pos[t[0] as usize], pos[t[1] as usize], pos[t[2] as usize]];
        if !p.iter().all(|q| q.is_finite()) {
            issues.nan += 1;
            continue;
        }
        let mut order = t;
        if clockwise {
            order.swap(1, 2);
        }
        let (p0, p1, p2) = (
            pos[order[0] as usize],
            pos[order[1] as usize],
            pos[order[2] as usize],
        );
        let geometric = (p1 - p0).cross(p2 - p0);
        if !geometric.is_finite() {
            issues.nan += 1;
            continue;
        }
        if geometric == Vec3::ZERO {
            issues.degenerate += 1;
            continue;
        }
        let geometric_unit = geometric.normalize();
        let mut tri = [0u32; 3];
        let mut tri_normals = [0u32; 3];
        let mut tri_colors = [0u32; 3];
        let mut tri_uvs = [0u32; 3];
        for (k, &ci) in order.iter().enumerate() {
            let corner = corners[ci as usize];
            tri[k] = pos_map.get(corner.coord, &mut mesh.positions, || pos[ci as usize]);
            let normal = match &fin.normals {
                NormalSource::Given(list) => list
                    .get(corner.normal as usize)
                    .map(|&n| Vec3::from(n))
                    .filter(|n| n.is_finite() && *n != Vec3::ZERO)
                    .map(|_| {
                        normal_map.get(corner.normal, &mut mesh.normals, || {
                            Vec3::from(list[corner.normal as usize])
                        })
                    }),
                NormalSource::Computed(list) => list
                    .get(corner.normal as usize)
                    .filter(|n| n.is_finite() && **n != Vec3::ZERO)
                    .map(|&n| normal_map.get(corner.normal, &mut mesh.normals, || n)),
                NormalSource::Generate => generated
                    .get(ci as usize)
                    .filter(|n| n.is_finite() && **n != Vec3::ZERO)
                    .map(|&n| {
                        let key = n.to_array().map(f32::to_bits);
                        *generated_map.entry(key).or_insert_with(|| {
                            mesh.normals.push(n);
                            (mesh.normals.len() - 1) as u32
                        })
                    }),
            };
            tri_normals[k] = match normal {
                Some(i) => i,
                None => {
                    issues.zero_normals += 1;
                    mesh.normals.push(geometric_unit);
                    (mesh.normals.len() - 1) as u32
                }
            };
            if let Some(m) = &fin.colors {
                let key = if corner.color == NONE {
                    0
                } else {
                    corner.color
                };
                tri_colors[k] = color_map.get(key, &mut mesh.colors, || m.entry(key as usize));
            }
            match (fin.uvs, &box_rule) {
                (Uvs::List(list), _) => {
                    let key = if corner.uv == NONE { 0 } else { corner.uv };
                    tri_uvs[k] = uv_map.get(key, &mut mesh.uvs, || {
                        list.get(key as usize).copied().unwrap_or([0.0; 2])
                    });
                }
                (Uvs::BoundingBox, Some(rule)) => {
                    tri_uvs[k] =
                        uv_map.get(corner.coord, &mut mesh.uvs, || rule.at(pos[ci as usize]));
                }
                _ => {}
            }
        }
        mesh.triangles.push(tri);
        mesh.corner_normals.push(tri_normals);
        if fin.colors.is_some() {
            mesh.corner_colors.push(tri_colors);
        }
        if !matches!(fin.uvs, Uvs::None) {
            mesh.corner_uvs.push(tri_uvs);
        }
    }
    mesh
}

/// An upper bound of the triangles an indexed shape makes: fewer than its index count.
pub(crate) fn estimate_indexed(coord_index: &[i32]) -> u64 {
    coord_index.len() as u64
}

/// An upper bound of the triangles of a FaceSet or TriangleStripSet.
pub(crate) fn estimate_runs(num_vertices: &[i32], start: i32, n_coords: usize) -> u64 {
    runs(
        num_vertices,
        start.max(0) as usize,
        n_coords,
        &mut Issues::default(),
    )
    .iter()
    .map(|&c| c as u64)
    .sum()
}
