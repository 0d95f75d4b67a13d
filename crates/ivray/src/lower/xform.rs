//! Transformation nodes as column-vector matrices (spec §4.3).
//!
//! Inventor writes row vectors (p′ = p·M, translation in the 4th row) and post-multiplies,
//! which in column-vector terms is `world_from_local = M_1 · M_2 · … · M_k`, the first node
//! met on the path on the left. Every matrix here is in column form; the traversal composes
//! `model = model · node_matrix`.

use super::fields::View;
use glam::{DMat4, DQuat, DVec3};

/// The rotation of an SFRotation (axis, angle in radians): the axis is normalised; a zero or
/// non-finite axis or angle is the identity.
pub(crate) fn rotation(r: [f32; 4]) -> DQuat {
    let axis = DVec3::new(r[0] as f64, r[1] as f64, r[2] as f64);
    let angle = r[3] as f64;
    let len = axis.length();
    if !(len > 0.0 && len.is_finite() && angle.is_finite()) {
        return DQuat::IDENTITY;
    }
    DQuat::from_axis_angle(axis / len, angle)
}

fn v3(v: [f32; 3]) -> DVec3 {
    DVec3::new(v[0] as f64, v[1] as f64, v[2] as f64)
}

/// Transform: T(t)·T(c)·R(r)·R(so)·S(s)·R(so)⁻¹·T(−c); ignored components are skipped.
pub(crate) fn transform(v: &View) -> DMat4 {
    let vec = |name: &str, default: [f32; 3]| v.prop(name).map(|_| v3(v.vec3_or(name, default)));
    let rot = |name: &str| {
        v.prop(name)
            .map(|_| rotation(v.rotation_or(name, [0.0, 0.0, 1.0, 0.0])))
    };
    let t = vec("translation", [0.0; 3]).unwrap_or(DVec3::ZERO);
    let c = vec("center", [0.0; 3]).unwrap_or(DVec3::ZERO);
    let s = vec("scaleFactor", [1.0; 3]).unwrap_or(DVec3::ONE);
    let r = rot("rotation").unwrap_or(DQuat::IDENTITY);
    let so = rot("scaleOrientation").unwrap_or(DQuat::IDENTITY);
    DMat4::from_translation(t)
        * DMat4::from_translation(c)
        * DMat4::from_quat(r)
        * DMat4::from_quat(so)
        * DMat4::from_scale(s)
        * DMat4::from_quat(so.inverse())
        * DMat4::from_translation(-c)
}

/// Translation.
pub(crate) fn translation(v: &View) -> DMat4 {
    match v.prop("translation") {
        Some(_) => DMat4::from_translation(v3(v.vec3_or("translation", [0.0; 3]))),
        None => DMat4::IDENTITY,
    }
}

/// Rotation (and its subclasses Rotor and Pendulum, taken at their written rotation).
pub(crate) fn rotation_node(v: &View) -> DMat4 {
    match v.prop("rotation") {
        Some(_) => DMat4::from_quat(rotation(v.rotation_or("rotation", [0.0, 0.0, 1.0, 0.0]))),
        None => DMat4::IDENTITY,
    }
}

/// RotationXYZ: `angle` radians about the X, Y or Z axis.
pub(crate) fn rotation_xyz(v: &View) -> DMat4 {
    if v.prop("angle").is_none() {
        return DMat4::IDENTITY;
    }
    let angle = v.f32_or("angle", 0.0) as f64;
    if !angle.is_finite() {
        return DMat4::IDENTITY;
    }
    match v.enum_prop("axis").unwrap_or("X") {
        "Y" => DMat4::from_rotation_y(angle),
        "Z" => DMat4::from_rotation_z(angle),
        _ => DMat4::from_rotation_x(angle),
    }
}

/// Scale.
pub(crate) fn scale(v: &View) -> DMat4 {
    match v.prop("scaleFactor") {
        Some(_) => DMat4::from_scale(v3(v.vec3_or("scaleFactor", [1.0; 3]))),
        None => DMat4::IDENTITY,
    }
}

/// MatrixTransform: the 16 values row by row in Inventor's row-vector layout are, read as
/// columns, the column-vector matrix (the transpose).
pub(crate) fn matrix(m: [f32; 16]) -> DMat4 {
    DMat4::from_cols_array(&m.map(|x| x as f64))
}

/// Metres per unit of each Units enum value.
pub(crate) fn unit_metres(name: &str) -> Option<f64> {
    Some(match name {
        "METERS" => 1.0,
        "CENTIMETERS" => 0.01,
        "MILLIMETERS" => 0.001,
        "MICROMETERS" | "MICRONS" => 1e-6,
        "NANOMETERS" => 1e-9,
        "ANGSTROMS" => 1e-10,
        "KILOMETERS" => 1000.0,
        "FEET" => 0.3048,
        "INCHES" => 0.0254,
        "POINTS" => 0.0254 / 72.0,
        "YARDS" => 0.9144,
        "MILES" => 1609.344,
        "NAUTICAL_MILES" => 1852.0,
        _ => return None,
    })
}
