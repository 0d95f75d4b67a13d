//! Camera nodes → [`render::Camera`] (spec §4.10), the model matrix at the node applied.
//!
//! ```text
//! PerspectiveCamera { position 0 0 10 orientation 0 1 0 0.3 heightAngle 0.6 }
//! ```

use super::fields::View;
use super::xform::rotation;
use glam::{DMat4, DQuat, DVec3, Quat};
use render::{Camera, CropFrame, Projection, ViewportMapping};

/// The camera of a PerspectiveCamera or OrthographicCamera node under `model`, and a note
/// when its viewport mapping is one the renderer only approximates.
pub(crate) fn camera(v: &View, model: DMat4) -> (Camera, Option<String>) {
    let p = v.vec3_or("position", [0.0, 0.0, 1.0]);
    let local_pos = DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64);
    let local_rot = rotation(v.rotation_or("orientation", [0.0, 0.0, 1.0, 0.0]));

    // The camera frame moves with the model matrix; a scale in it changes distances by the
    // mean scale factor and leaves the view direction a pure rotation.
    let (scale, rot, _) = model.to_scale_rotation_translation();
    let (scale, rot) = if scale.is_finite() && rot.is_finite() && scale.abs().min_element() > 0.0 {
        (scale.abs().element_sum() / 3.0, rot)
    } else {
        (1.0, DQuat::IDENTITY)
    };
    let position = model.transform_point3(local_pos);
    let position = if position.is_finite() {
        position
    } else {
        local_pos
    };
    let orientation: Quat = (rot * local_rot).normalize().as_quat();

    let orthographic = v.is_a("OrthographicCamera");
    let projection = if orthographic {
        Projection::Orthographic {
            height: (v.f32_or("height", 2.0) as f64 * scale) as f32,
        }
    } else {
        Projection::Perspective {
            height_angle: v.f32_or("heightAngle", std::f32::consts::FRAC_PI_4),
        }
    };
    let (mapping, note) = match v.enum_name("viewportMapping").unwrap_or("ADJUST_CAMERA") {
        "LEAVE_ALONE" => (ViewportMapping::LeaveAlone, None),
        "ADJUST_CAMERA" => (ViewportMapping::AdjustCamera, None),
        "CROP_VIEWPORT_FILL_FRAME" => (ViewportMapping::Crop(CropFrame::Fill), None),
        "CROP_VIEWPORT_LINE_FRAME" => (ViewportMapping::Crop(CropFrame::Line), None),
        "CROP_VIEWPORT_NO_FRAME" => (ViewportMapping::Crop(CropFrame::None), None),
        other => (
            ViewportMapping::AdjustCamera,
            Some(format!(
                "camera viewportMapping {other} is unknown; rendered as ADJUST_CAMERA"
            )),
        ),
    };
    let cam = Camera {
        position: position.as_vec3(),
        orientation,
        projection,
        mapping,
        aspect_ratio: v.f32_or("aspectRatio", 1.0),
        near: (v.f32_or("nearDistance", 1.0) as f64 * scale) as f32,
        far: (v.f32_or("farDistance", 10.0) as f64 * scale) as f32,
    };
    (cam, note)
}
