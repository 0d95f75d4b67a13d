//! The scene's bounding box as Inventor's `SoGetBoundingBoxAction` computes it, for the
//! viewer's view-all.
//!
//! Each shape contributes the box of its own object space (its size fields, or the points it
//! uses) kept *with* its model matrix, as an `SbXfBox3f`. Merging two such boxes tries both
//! spaces: the first box grown by the second's eight corners mapped into the first's space,
//! and the other way round, and keeps the one of smaller volume (volume in world units: box
//! volume × |det M|). A Separator merges its children into a box of their own first, then
//! merges that box into its parent's. Only at the end is the box projected: the world-axis box
//! of its eight transformed corners.
//!
//! With rotated parts this is larger than the box of the transformed triangles, and it is what
//! the viewer frames: Coin's box is 5 % larger on machines/windTunnel.iv and 66 % on
//! simple/texture.iv. Shapes count whether or not they are drawn (lines, points, text, a
//! DrawStyle of LINES, POINTS or INVISIBLE), as they do in the action.

use super::fields::View;
use super::kinds::Kind;
use super::state::Coords;
use glam::{DMat3, DMat4, DVec3};

/// What a shape contributes in its object space: a box from its size fields, or the points of
/// `coords` (the state's, after the shape's VertexProperty) it uses.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum ObjectBox {
    /// `[min, max]`; empty (min > max) when no finite point was used.
    Box(DVec3, DVec3),
    /// Text, whose box is its glyphs': added where the text is built.
    Later,
}

/// The box of the finite points.
fn points_box(points: impl Iterator<Item = DVec3>) -> ObjectBox {
    let mut min = DVec3::INFINITY;
    let mut max = DVec3::NEG_INFINITY;
    for p in points.filter(|p| p.is_finite()) {
        min = min.min(p);
        max = max.max(p);
    }
    ObjectBox::Box(min, max)
}

/// The object-space box of a shape, as each class's `computeBBox` defines it: the full
/// primitive for Sphere, Cube, Cone and Cylinder whatever their parts; for indexed shapes the
/// points their `coordIndex` names; for the others the run of points from `startIndex` that
/// their counts use (all the rest for a count of −1); for NURBS their control points.
pub(crate) fn object_box(v: &View, kind: Kind, coords: &Coords) -> ObjectBox {
    let n = coords.len();
    let point = |i: usize| {
        let p = coords.point(i);
        DVec3::new(p.x as f64, p.y as f64, p.z as f64)
    };
    let run = |start: i32, count: Option<usize>| {
        let start = (start.max(0) as usize).min(n);
        let end = count.map_or(n, |c| start.saturating_add(c).min(n));
        points_box((start..end).map(point))
    };
    // A list of counts with −1 meaning "the rest".
    let counts = |name: &str| -> Option<usize> {
        let list = v.mint(name);
        if list.is_empty() || list.contains(&-1) {
            return None;
        }
        Some(
            list.iter()
                .map(|&c| c.max(0) as usize)
                .fold(0usize, usize::saturating_add),
        )
    };
    match kind {
        Kind::Sphere => {
            let r = v.f32_or("radius", 1.0).abs() as f64;
            ObjectBox::Box(DVec3::splat(-r), DVec3::splat(r))
        }
        Kind::Cube => {
            let h = DVec3::new(
                v.f32_or("width", 2.0) as f64,
                v.f32_or("height", 2.0) as f64,
                v.f32_or("depth", 2.0) as f64,
            )
            .abs()
                * 0.5;
            ObjectBox::Box(-h, h)
        }
        Kind::Cone | Kind::Cylinder => {
            let r = if kind == Kind::Cone {
                v.f32_or("bottomRadius", 1.0)
            } else {
                v.f32_or("radius", 1.0)
            }
            .abs() as f64;
            let h = (v.f32_or("height", 2.0).abs() * 0.5) as f64;
            ObjectBox::Box(DVec3::new(-r, -h, -r), DVec3::new(r, h, r))
        }
        // Indexed shapes (their coordIndex defaults to [0]).
        _ if v.value("coordIndex").is_some() => points_box(
            v.mint("coordIndex")
                .iter()
                .filter_map(|&i| usize::try_from(i).ok().filter(|&i| i < n))
                .map(point),
        ),
        Kind::QuadMesh => {
            let rows = v.i32_or("verticesPerColumn", 1).max(0) as usize;
            let cols = v.i32_or("verticesPerRow", 1).max(0) as usize;
            run(v.i32_or("startIndex", 0), Some(rows.saturating_mul(cols)))
        }
        Kind::NurbsSurface => {
            let u = v.i32_or("numUControlPoints", 0).max(0) as usize;
            let w = v.i32_or("numVControlPoints", 0).max(0) as usize;
            run(0, Some(u.saturating_mul(w)))
        }
        _ => match v.class {
            "Text2" | "Text3" | "AsciiText" => ObjectBox::Later,
            "PointSet" | "MarkerSet" => {
                let count = v.i32_or("numPoints", -1);
                run(v.i32_or("startIndex", 0), usize::try_from(count).ok())
            }
            "NurbsCurve" => run(0, Some(v.i32_or("numControlPoints", 0).max(0) as usize)),
            _ => run(v.i32_or("startIndex", 0), counts("numVertices")),
        },
    }
}

/// A box in its own space: the points `m · p` for `min ≤ p ≤ max`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct XfBox {
    min: DVec3,
    max: DVec3,
    /// world_from_box.
    m: DMat4,
}

impl XfBox {
    /// A box in the space of `m`; `None` when it is empty or not finite, or `m` cannot be
    /// inverted (such a shape is not drawn either).
    pub fn new(min: DVec3, max: DVec3, m: DMat4) -> Option<XfBox> {
        let ok = min.is_finite() && max.is_finite() && min.cmple(max).all() && m.is_finite();
        let det = DMat3::from_mat4(m).determinant();
        (ok && det.is_finite() && det != 0.0).then_some(XfBox { min, max, m })
    }

    fn corners(&self) -> impl Iterator<Item = DVec3> + '_ {
        (0..8).map(move |i| {
            DVec3::new(
                if i & 4 != 0 { self.max.x } else { self.min.x },
                if i & 2 != 0 { self.max.y } else { self.min.y },
                if i & 1 != 0 { self.max.z } else { self.min.z },
            )
        })
    }

    /// This box grown by `other`'s corners mapped into this box's space.
    fn grown_by(&self, other: &XfBox) -> XfBox {
        let into_self = self.m.inverse() * other.m;
        let (mut min, mut max) = (self.min, self.max);
        for c in other.corners() {
            let p = into_self.transform_point3(c);
            min = min.min(p);
            max = max.max(p);
        }
        XfBox {
            min,
            max,
            m: self.m,
        }
    }

    /// The extents along the box's axes in world units.
    fn world_spans(&self) -> DVec3 {
        let s = self.max - self.min;
        DVec3::new(
            s.x * self.m.x_axis.truncate().length(),
            s.y * self.m.y_axis.truncate().length(),
            s.z * self.m.z_axis.truncate().length(),
        )
    }

    fn volume(&self) -> f64 {
        let s = self.max - self.min;
        (s.x * s.y * s.z * DMat3::from_mat4(self.m).determinant()).abs()
    }

    /// The union kept in whichever of the two spaces gives the smaller box. Flat boxes (a
    /// plane, a line) have no volume: then the products of their non-zero world extents are
    /// compared. On a tie the second box's space wins.
    pub fn merged(&self, other: &XfBox) -> XfBox {
        let a = self.grown_by(other);
        let b = other.grown_by(self);
        let (va, vb) = (a.volume(), b.volume());
        let a_smaller = if va != 0.0 || vb != 0.0 {
            va < vb
        } else {
            let flat = |s: DVec3| {
                s.to_array()
                    .iter()
                    .map(|&x| if x != 0.0 { x.abs() } else { 1.0 })
                    .product::<f64>()
            };
            flat(a.world_spans()) < flat(b.world_spans())
        };
        let r = if a_smaller { a } else { b };
        // Mapping through an inverse can overflow for near-singular matrices: fall back to the
        // world box of both, which is always finite for finite inputs.
        if r.min.is_finite() && r.max.is_finite() {
            r
        } else {
            let (min, max) = self.world().union(other.world());
            XfBox {
                min,
                max,
                m: DMat4::IDENTITY,
            }
        }
    }

    /// The world-axis box of the eight transformed corners.
    pub fn world(&self) -> WorldBox {
        let mut min = DVec3::INFINITY;
        let mut max = DVec3::NEG_INFINITY;
        for c in self.corners() {
            let p = self.m.transform_point3(c);
            min = min.min(p);
            max = max.max(p);
        }
        WorldBox { min, max }
    }
}

/// An axis-aligned world box.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct WorldBox {
    pub min: DVec3,
    pub max: DVec3,
}

impl WorldBox {
    fn union(self, o: WorldBox) -> (DVec3, DVec3) {
        (self.min.min(o.min), self.max.max(o.max))
    }
}

/// The box of the action while the graph is traversed: one box per open Separator.
#[derive(Clone, Debug)]
pub(crate) struct Accumulator {
    stack: Vec<Option<XfBox>>,
}

impl Default for Accumulator {
    fn default() -> Self {
        Accumulator { stack: vec![None] }
    }
}

impl Accumulator {
    /// A shape's object-space box `[min, max]` under the model matrix `m`. Empty, non-finite
    /// or singular boxes are ignored.
    pub fn shape(&mut self, min: DVec3, max: DVec3, m: DMat4) {
        if let Some(b) = XfBox::new(min, max, m) {
            self.add(b);
        }
    }

    fn add(&mut self, b: XfBox) {
        if let Some(top) = self.stack.last_mut() {
            *top = Some(match top {
                Some(t) => t.merged(&b),
                None => b,
            });
        }
    }

    /// A Separator starts: its children get a box of their own.
    pub fn open(&mut self) {
        self.stack.push(None);
    }

    /// The Separator ends: its box is merged into the enclosing one.
    pub fn close(&mut self) {
        if self.stack.len() > 1 {
            if let Some(Some(b)) = self.stack.pop() {
                self.add(b);
            }
        }
    }

    /// The projected box of everything met, `None` when nothing had a box.
    pub fn finish(&self) -> Option<WorldBox> {
        let mut acc: Option<XfBox> = None;
        for b in self.stack.iter().flatten() {
            acc = Some(match acc {
                Some(a) => a.merged(b),
                None => *b,
            });
        }
        acc.map(|b| b.world())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit() -> (DVec3, DVec3) {
        (DVec3::splat(-1.0), DVec3::ONE)
    }

    #[test]
    fn same_space_is_a_plain_union() {
        let mut acc = Accumulator::default();
        let (lo, hi) = unit();
        acc.shape(lo, hi, DMat4::IDENTITY);
        acc.shape(lo, hi, DMat4::from_translation(DVec3::new(3.0, 0.0, 0.0)));
        let w = acc.finish().unwrap();
        assert_eq!(w.min, DVec3::new(-1.0, -1.0, -1.0));
        assert_eq!(w.max, DVec3::new(4.0, 1.0, 1.0));
    }

    #[test]
    fn rotated_parts_keep_the_first_space_and_grow_past_the_corner_box() {
        // A unit cube and a second one rotated 45° about z beside it. Space of the first:
        // the rotated cube's corners reach ±√2 around x = 3, so the box is x ∈ [−1, 3 + √2],
        // y ∈ [−√2, √2]: volume (4 + √2)·2√2·2 ≈ 30.6. Space of the second (rotated): the
        // first cube's corners, shifted and rotated −45°, reach 5/√2, so the box there is
        // (1 + 5/√2)²·2 ≈ 41.1. The first space wins and is projected unchanged.
        let mut acc = Accumulator::default();
        let (lo, hi) = unit();
        acc.shape(lo, hi, DMat4::IDENTITY);
        let r = DMat4::from_translation(DVec3::new(3.0, 0.0, 0.0))
            * DMat4::from_rotation_z(std::f64::consts::FRAC_PI_4);
        acc.shape(lo, hi, r);
        let w = acc.finish().unwrap();
        let s2 = 2f64.sqrt();
        assert!((w.min - DVec3::new(-1.0, -s2, -1.0)).abs().max_element() < 1e-12);
        assert!((w.max - DVec3::new(3.0 + s2, s2, 1.0)).abs().max_element() < 1e-12);
    }

    #[test]
    fn a_separator_keeps_its_rotated_space_until_the_end() {
        // Two cubes rotated 45° about z, side by side along the rotated x axis, inside a
        // Separator: their union stays the rotated box x' ∈ [−1, 3], y' ∈ [−1, 1] and is
        // projected only at the end.
        let rot = DMat4::from_rotation_z(std::f64::consts::FRAC_PI_4);
        let (lo, hi) = unit();
        let mut acc = Accumulator::default();
        acc.open();
        acc.shape(lo, hi, rot);
        acc.shape(
            lo,
            hi,
            rot * DMat4::from_translation(DVec3::new(2.0, 0.0, 0.0)),
        );
        acc.close();
        let w = acc.finish().unwrap();
        // The rotated box x' ∈ [−1, 3], y' ∈ [−1, 1] has world corners (x'−y', x'+y')/√2.
        let s = std::f64::consts::FRAC_1_SQRT_2;
        assert!((w.min.x - (-2.0 * s)).abs() < 1e-12 && (w.max.x - 4.0 * s).abs() < 1e-12);
        assert!((w.min.y - (-2.0 * s)).abs() < 1e-12 && (w.max.y - 4.0 * s).abs() < 1e-12);
    }

    #[test]
    fn flat_boxes_compare_by_area() {
        // Two squares in the plane z = 0, one rotated: both merged boxes have no volume.
        let mut acc = Accumulator::default();
        acc.shape(
            DVec3::new(-1.0, -1.0, 0.0),
            DVec3::new(1.0, 1.0, 0.0),
            DMat4::IDENTITY,
        );
        acc.shape(
            DVec3::new(-1.0, -1.0, 0.0),
            DVec3::new(1.0, 1.0, 0.0),
            DMat4::from_rotation_z(0.3),
        );
        // In either space the other square reaches e = cos 0.3 + sin 0.3: equal areas 4e²,
        // and on a tie the second (rotated) space wins, so the projected box reaches e².
        let w = acc.finish().unwrap();
        let e = 0.3f64.cos() + 0.3f64.sin();
        assert_eq!((w.min.z, w.max.z), (0.0, 0.0));
        assert!((w.max.x - e * e).abs() < 1e-12 && (w.min.y + e * e).abs() < 1e-12);
    }

    #[test]
    fn bad_boxes_are_ignored() {
        let mut acc = Accumulator::default();
        acc.shape(DVec3::ONE, -DVec3::ONE, DMat4::IDENTITY);
        acc.shape(
            -DVec3::ONE,
            DVec3::ONE,
            DMat4::from_scale(DVec3::new(1.0, 0.0, 1.0)),
        );
        acc.shape(DVec3::splat(f64::NAN), DVec3::ONE, DMat4::IDENTITY);
        acc.close();
        assert_eq!(acc.finish(), None);
        let pts = [DVec3::ONE, DVec3::splat(f64::NAN), DVec3::ZERO];
        let ObjectBox::Box(lo, hi) = points_box(pts.into_iter()) else {
            panic!("points give a box")
        };
        acc.shape(lo, hi, DMat4::IDENTITY);
        assert_eq!(
            acc.finish(),
            Some(WorldBox {
                min: DVec3::ZERO,
                max: DVec3::ONE
            })
        );
    }
}
