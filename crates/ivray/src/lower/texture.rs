//! Texture nodes read into the traversal state (spec §4.4–§4.7, §5): Texture2's image, wrap
//! modes, model and blend colour; Texture2Transform's matrix; the default texture coordinates
//! of vertex shapes (SGI's bounding-box rule).
//!
//! Images given by `filename` are not read here (lowering does no I/O): the traversal gives
//! them a placeholder texture and lists them in [`super::Lowered::texture_files`], and
//! [`super::load_texture_files`] reads them the way includes are read.

use super::fields::View;
use glam::{Affine2, Vec2, Vec3};
use inventor::{Image, Value};
use render::{TextureModel, Wrap};

/// What a Texture2 node holds.
pub(crate) struct Texture2<'a> {
    pub image: Option<&'a Image>,
    /// A non-empty `filename`: read in place of the image (as SGI does, whose reader replaces
    /// the image field with the file's contents).
    pub filename: Option<String>,
    pub wrap_s: Wrap,
    pub wrap_t: Wrap,
    pub model: TextureModel,
    pub blend_color: Vec3,
}

fn wrap(v: &View, name: &str) -> Wrap {
    match v.enum_name(name) {
        Some("CLAMP") => Wrap::Clamp,
        _ => Wrap::Repeat,
    }
}

/// Reads a Texture2 node. Fields with the ignore flag keep their defaults.
pub(crate) fn texture2<'a>(v: &View<'a>) -> Texture2<'a> {
    let image = match v.prop("image") {
        Some(Value::Image(i)) if i.width > 0 && i.height > 0 => Some(i),
        _ => None,
    };
    let filename = match v.prop("filename") {
        Some(Value::String(s)) if !s.0.is_empty() => {
            Some(String::from_utf8_lossy(&s.0).into_owned())
        }
        _ => None,
    };
    let model = match v.enum_prop("model") {
        Some("DECAL") => TextureModel::Decal,
        Some("BLEND") => TextureModel::Blend,
        _ => TextureModel::Modulate,
    };
    let blend_color = if v.prop("blendColor").is_some() {
        Vec3::from(v.vec3_or("blendColor", [0.0; 3]))
    } else {
        Vec3::ZERO
    };
    Texture2 {
        image,
        filename,
        wrap_s: if v.ignored("wrapS") {
            Wrap::Repeat
        } else {
            wrap(v, "wrapS")
        },
        wrap_t: if v.ignored("wrapT") {
            Wrap::Repeat
        } else {
            wrap(v, "wrapT")
        },
        model,
        blend_color,
    }
}

fn vec2_or(v: &View, name: &str, fallback: [f32; 2]) -> Vec2 {
    match v.prop(name) {
        Some(Value::Vec2(x)) => Vec2::from(*x),
        _ => Vec2::from(fallback),
    }
}

/// A Texture2Transform's matrix (SGI's `SoTexture2Transform::getMatrix`): scale, then rotate
/// (radians, counter-clockwise), both about `center`, then translate:
/// uv′ = T(translation)·T(center)·R·S·T(−center)·uv.
pub(crate) fn texture2_transform(v: &View) -> Affine2 {
    let t = vec2_or(v, "translation", [0.0, 0.0]);
    let c = vec2_or(v, "center", [0.0, 0.0]);
    let s = vec2_or(v, "scaleFactor", [1.0, 1.0]);
    let r = if v.prop("rotation").is_some() {
        v.f32_or("rotation", 0.0)
    } else {
        0.0
    };
    let m = Affine2::from_translation(t + c)
        * Affine2::from_angle(r)
        * Affine2::from_scale(s)
        * Affine2::from_translation(-c);
    if m.is_finite() {
        m
    } else {
        Affine2::IDENTITY
    }
}

/// A TextureCoordinatePlane's directions.
pub(crate) fn plane(v: &View) -> (Vec3, Vec3) {
    let s = if v.prop("directionS").is_some() {
        v.vec3_or("directionS", [1.0, 0.0, 0.0])
    } else {
        [1.0, 0.0, 0.0]
    };
    let t = if v.prop("directionT").is_some() {
        v.vec3_or("directionT", [0.0, 1.0, 0.0])
    } else {
        [0.0, 1.0, 0.0]
    };
    (Vec3::from(s), Vec3::from(t))
}

/// SGI's default texture coordinates of a vertex shape (SoTextureCoordinateBundle): s runs
/// from 0 to 1 along the longest side of the shape's bounding box, t along the second
/// longest with the same scale (so from 0 to second/longest), both from the box's minimum
/// corner. SGI compares the sides with strict `>`, so ties go to the *later* axis: x is s
/// only when longer than both y and z, else y when longer than z, else z (a box with x = z
/// takes s along z); t likewise among the other two.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct BoxRule {
    min: Vec3,
    s_axis: usize,
    t_axis: usize,
    /// 1 / the longest side (0 for a box of no size).
    inv: f32,
}

impl BoxRule {
    /// The rule for the box of `points` (non-finite points are left out).
    pub fn new(points: impl Iterator<Item = Vec3>) -> BoxRule {
        let (mut min, mut max) = (Vec3::INFINITY, Vec3::NEG_INFINITY);
        for p in points.filter(|p| p.is_finite()) {
            min = min.min(p);
            max = max.max(p);
        }
        if min.x > max.x {
            (min, max) = (Vec3::ZERO, Vec3::ZERO);
        }
        let size = max - min;
        let (s_axis, t_axis) = if size.x > size.y && size.x > size.z {
            (0, if size.y > size.z { 1 } else { 2 })
        } else if size.y > size.z {
            (1, if size.x > size.z { 0 } else { 2 })
        } else {
            (2, if size.x > size.y { 0 } else { 1 })
        };
        let longest = size[s_axis];
        BoxRule {
            min,
            s_axis,
            t_axis,
            inv: if longest > 0.0 { 1.0 / longest } else { 0.0 },
        }
    }

    /// The coordinates of point `p`.
    pub fn at(&self, p: Vec3) -> [f32; 2] {
        let d = p - self.min;
        [d[self.s_axis] * self.inv, d[self.t_axis] * self.inv]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounding_box_rule_by_hand() {
        // A box 4 wide (x), 1 high (y), 2 deep (z), from (−1, 0, 3): s along x over 4, t
        // along z (the second longest) with the same scale, so t ∈ [0, 0.5].
        let pts = [
            Vec3::new(-1.0, 0.0, 3.0),
            Vec3::new(3.0, 1.0, 5.0),
            Vec3::new(1.0, 0.5, 4.0),
        ];
        let r = BoxRule::new(pts.into_iter());
        assert_eq!(r.at(pts[0]), [0.0, 0.0]);
        assert_eq!(r.at(pts[1]), [1.0, 0.5]);
        assert_eq!(r.at(pts[2]), [0.5, 0.25]);
        // Tallest along y, then x: s = y, t = x.
        let r = BoxRule::new([Vec3::ZERO, Vec3::new(1.0, 2.0, 0.5)].into_iter());
        assert_eq!(r.at(Vec3::new(1.0, 2.0, 0.5)), [1.0, 0.5]);
        // A cube: ties go to the later axis, z (s) then y (t).
        let r = BoxRule::new([Vec3::ZERO, Vec3::ONE].into_iter());
        assert_eq!(r.at(Vec3::new(0.25, 0.5, 0.75)), [0.75, 0.5]);
        // Longest along z, x and y tie for second: t along y.
        let r = BoxRule::new([Vec3::ZERO, Vec3::new(1.0, 1.0, 4.0)].into_iter());
        assert_eq!(r.at(Vec3::new(1.0, 0.5, 2.0)), [0.5, 0.125]);
        // x and z tie for longest (a body of revolution about y, toys/top.iv): s along z,
        // t along x.
        let r = BoxRule::new([Vec3::ZERO, Vec3::new(2.0, 1.0, 2.0)].into_iter());
        assert_eq!(r.at(Vec3::new(0.5, 0.0, 1.0)), [0.5, 0.25]);
        // A point: all zero, no NaN.
        let r = BoxRule::new([Vec3::ONE].into_iter());
        assert_eq!(r.at(Vec3::ONE), [0.0, 0.0]);
    }
}
