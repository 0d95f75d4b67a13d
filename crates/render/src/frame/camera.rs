//! Primary rays from a [`Camera`] (spec §4.10), the viewer's `viewAll` (§4.13), and camera
//! construction helpers (look-at, orbit, auto-clipping).
//!
//! Pixel `(x, y)` has `y = 0` at the top; a sample at `(x + u, y + v)` is given to
//! [`RayGenerator::ray`] in pixel units, so the centre of pixel `(0, 0)` is `(0.5, 0.5)`.

use std::fmt;

use glam::{Mat3, Quat, Vec3};

use crate::ray::Ray;
use crate::scene::{Camera, CropFrame, Projection, ViewportMapping};

/// Why a camera cannot produce rays.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CameraError {
    /// Position, orientation or a projection parameter is NaN or infinite.
    NonFinite,
    /// The orientation quaternion has (near) zero length, so it names no rotation.
    SingularOrientation,
    /// `height_angle` must lie in (0, π); orthographic `height` must be positive.
    BadProjection(Projection),
    /// [`ViewportMapping::LeaveAlone`] and [`ViewportMapping::Crop`] need a positive, finite
    /// `aspect_ratio`.
    BadAspectRatio(f32),
    /// The image has no pixels.
    EmptyImage { width: u32, height: u32 },
    /// Look-at: the eye and the target coincide, so there is no view direction.
    EyeAtTarget,
    /// Look-at: the up vector is zero or parallel to the view direction.
    UpParallelToView,
}

impl fmt::Display for CameraError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CameraError::NonFinite => write!(f, "camera has a NaN or infinite parameter"),
            CameraError::SingularOrientation => {
                write!(f, "camera orientation is a zero-length quaternion")
            }
            CameraError::BadProjection(Projection::Perspective { height_angle }) => write!(
                f,
                "perspective heightAngle {height_angle} is outside (0, π) radians"
            ),
            CameraError::BadProjection(Projection::Orthographic { height }) => {
                write!(f, "orthographic height {height} is not positive")
            }
            CameraError::BadAspectRatio(a) => {
                write!(
                    f,
                    "camera aspectRatio {a} is not positive (LEAVE_ALONE and CROP_* mappings use it)"
                )
            }
            CameraError::EmptyImage { width, height } => {
                write!(f, "image size {width}×{height} has no pixels")
            }
            CameraError::EyeAtTarget => write!(f, "look-at eye and target are the same point"),
            CameraError::UpParallelToView => {
                write!(
                    f,
                    "look-at up vector is zero or parallel to the view direction"
                )
            }
        }
    }
}

impl std::error::Error for CameraError {}

/// The rectangle of the image the camera's view fills, in pixels (`y0` from the top).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Viewport {
    pub x0: u32,
    pub y0: u32,
    pub width: u32,
    pub height: u32,
}

impl Viewport {
    /// Whether pixel `(x, y)` lies inside.
    pub fn contains(&self, x: u32, y: u32) -> bool {
        x >= self.x0 && y >= self.y0 && x - self.x0 < self.width && y - self.y0 < self.height
    }

    /// Whether pixel `(x, y)` lies on the one-pixel ring just outside (SGI's line frame).
    pub fn on_ring(&self, x: u32, y: u32) -> bool {
        let (x, y) = (x as i64, y as i64);
        let (x0, y0) = (self.x0 as i64 - 1, self.y0 as i64 - 1);
        let (x1, y1) = (
            self.x0 as i64 + self.width as i64,
            self.y0 as i64 + self.height as i64,
        );
        let inside_outer = x >= x0 && x <= x1 && y >= y0 && y <= y1;
        inside_outer && (x == x0 || x == x1 || y == y0 || y == y1)
    }
}

/// Precomputed primary-ray generation for one camera and one image size.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RayGenerator {
    position: Vec3,
    /// World images of the camera's +x, +y and −z axes.
    right: Vec3,
    up: Vec3,
    forward: Vec3,
    half_w: f32,
    half_h: f32,
    /// The viewport's origin and size in pixels, as floats for the mapping.
    vp_x0: f32,
    vp_y0: f32,
    width: f32,
    height: f32,
    viewport: Viewport,
    frame: Option<CropFrame>,
    orthographic: bool,
}

impl RayGenerator {
    /// The primary ray through image point `(px, py)` in pixel units (`y` down from the top
    /// edge). The direction is unit length, so the ray parameter is a world distance: from
    /// the eye for perspective, from the image plane for orthographic.
    pub fn ray(&self, px: f32, py: f32) -> Ray {
        // §4.10: x = (2·px/W − 1)·half_w, y = (1 − 2·py/H)·half_h, with px, py and W, H
        // those of the viewport (the whole image but for the CROP_* mappings).
        let x = (2.0 * (px - self.vp_x0) / self.width - 1.0) * self.half_w;
        let y = (1.0 - 2.0 * (py - self.vp_y0) / self.height) * self.half_h;
        if self.orthographic {
            Ray::new(self.position + x * self.right + y * self.up, self.forward)
        } else {
            let dir = x * self.right + y * self.up + self.forward;
            Ray::new(self.position, dir.normalize())
        }
    }

    /// Appends to `out` the primary rays through pixel `(x, y)`'s samples `(x + o.x, y + o.y)`, in order, each
    /// bit for bit the one [`RayGenerator::ray`] gives. With `AVX` (only from a function
    /// compiled with AVX enabled, after checking the CPU) a perspective camera makes them
    /// eight at a time: the same operations in the same order lane by lane, IEEE division and
    /// square root included, so that the divisions and the normalisation of neighbouring
    /// samples overlap instead of waiting on each other.
    #[inline(always)]
    pub(crate) fn pixel_rays<const AVX: bool>(
        &self,
        x: u32,
        y: u32,
        offsets: &[glam::Vec2],
        out: &mut Vec<Ray>,
    ) {
        out.reserve(offsets.len());
        let (fx, fy) = (x as f32, y as f32);
        #[allow(unused_mut)]
        let mut rest = offsets;
        #[cfg(target_arch = "x86_64")]
        if AVX && !self.orthographic {
            use crate::simd::avx::F8;
            let mut chunks = offsets.chunks_exact(8);
            for c in &mut chunks {
                let (mut sx, mut sy) = ([0.0f32; 8], [0.0f32; 8]);
                for (i, o) in c.iter().enumerate() {
                    sx[i] = fx + o.x;
                    sy[i] = fy + o.y;
                }
                let (one, two) = (F8::splat(1.0), F8::splat(2.0));
                let px = two
                    .mul(F8::from_array(&sx).sub(F8::splat(self.vp_x0)))
                    .div(F8::splat(self.width))
                    .sub(one)
                    .mul(F8::splat(self.half_w));
                let py = one
                    .sub(
                        two.mul(F8::from_array(&sy).sub(F8::splat(self.vp_y0)))
                            .div(F8::splat(self.height)),
                    )
                    .mul(F8::splat(self.half_h));
                // x·right + y·up + forward, then the direction over its length.
                let axis = |a: usize| {
                    px.mul(F8::splat(self.right[a]))
                        .add(py.mul(F8::splat(self.up[a])))
                        .add(F8::splat(self.forward[a]))
                };
                let (dx, dy, dz) = (axis(0), axis(1), axis(2));
                let len = dx.mul(dx).add(dy.mul(dy)).add(dz.mul(dz)).sqrt();
                let recip = one.div(len);
                let (dx, dy, dz) = (
                    dx.mul(recip).to_array(),
                    dy.mul(recip).to_array(),
                    dz.mul(recip).to_array(),
                );
                // A plain loop, not `array::from_fn`: its closure could be left out of line,
                // without AVX.
                let mut eight = [Ray::new(self.position, Vec3::ZERO); 8];
                for (i, r) in eight.iter_mut().enumerate() {
                    r.dir = Vec3::new(dx[i], dy[i], dz[i]);
                }
                out.extend_from_slice(&eight);
            }
            rest = chunks.remainder();
        }
        out.extend(rest.iter().map(|o| self.ray(fx + o.x, fy + o.y)));
    }

    /// Camera-space depth of a world point: its distance in front of the eye along the view
    /// axis (OpenGL's |z_eye|), used for fog.
    pub fn view_depth(&self, p: Vec3) -> f32 {
        (p - self.position).dot(self.forward)
    }

    /// The world position of the eye (perspective) or of the image plane's centre
    /// (orthographic).
    pub fn position(&self) -> Vec3 {
        self.position
    }

    /// Unit world direction the camera looks along (its local −z).
    pub fn forward(&self) -> Vec3 {
        self.forward
    }

    /// Unit world direction of the camera's backward axis (its local +z): OpenGL's
    /// non-local viewer vector V′ (§4.12).
    pub fn backward(&self) -> Vec3 {
        -self.forward
    }

    /// Whether the rays are parallel (orthographic projection).
    pub fn is_orthographic(&self) -> bool {
        self.orthographic
    }

    /// The rotation from camera to world space.
    pub fn world_from_camera(&self) -> Mat3 {
        Mat3::from_cols(self.right, self.up, -self.forward)
    }

    /// Half extents of the image plane at distance 1 (perspective) or in world units
    /// (orthographic), after the viewport mapping.
    pub fn half_extent(&self) -> (f32, f32) {
        (self.half_w, self.half_h)
    }

    /// The part of the image the view fills: all of it, but for the CROP_* mappings.
    pub fn viewport(&self) -> Viewport {
        self.viewport
    }

    /// What is drawn outside the viewport: `None` when the view fills the image.
    pub fn frame(&self) -> Option<CropFrame> {
        self.frame
    }
}

/// The largest rectangle of aspect ratio `aspect` centred in a `width × height` image (SGI's
/// `getViewportBounds`: one side kept, the other scaled about the centre), rounded to whole
/// pixels and at least one pixel wide and high.
fn cropped(width: u32, height: u32, aspect: f32) -> Viewport {
    let image_aspect = width as f64 / height as f64;
    let a = aspect as f64;
    let (w, h) = if a > image_aspect {
        let h = (width as f64 / a).round().clamp(1.0, height as f64) as u32;
        (width, h)
    } else {
        let w = (height as f64 * a).round().clamp(1.0, width as f64) as u32;
        (w, height)
    };
    Viewport {
        x0: (width - w) / 2,
        y0: (height - h) / 2,
        width: w,
        height: h,
    }
}

impl Camera {
    /// Inventor's default PerspectiveCamera: at (0, 0, 1) looking down −z, heightAngle π/4,
    /// near 1, far 10, ADJUST_CAMERA.
    pub fn inventor_default() -> Camera {
        Camera {
            position: Vec3::new(0.0, 0.0, 1.0),
            orientation: Quat::IDENTITY,
            projection: Projection::Perspective {
                height_angle: std::f32::consts::FRAC_PI_4,
            },
            mapping: ViewportMapping::AdjustCamera,
            aspect_ratio: 1.0,
            near: 1.0,
            far: 10.0,
        }
    }

    /// The normalised orientation.
    ///
    /// # Errors
    /// [`CameraError::NonFinite`] or [`CameraError::SingularOrientation`].
    pub fn rotation(&self) -> Result<Quat, CameraError> {
        let q = self.orientation;
        if !q.is_finite() {
            return Err(CameraError::NonFinite);
        }
        let len = q.length();
        if len < 1e-6 {
            return Err(CameraError::SingularOrientation);
        }
        Ok(q / len)
    }

    /// Prepares primary-ray generation for a `width × height` image (§4.10).
    ///
    /// ADJUST_CAMERA uses the image aspect a = W/H; when a < 1 the height angle (or
    /// orthographic height) applies to the image width, as SGI's `computeView` scales the
    /// view volume by 1/a. LEAVE_ALONE uses the camera's own aspect ratio and stretches.
    ///
    /// # Errors
    /// A non-finite or singular camera, a bad projection or aspect ratio, or an empty image.
    pub fn ray_generator(&self, width: u32, height: u32) -> Result<RayGenerator, CameraError> {
        if width == 0 || height == 0 {
            return Err(CameraError::EmptyImage { width, height });
        }
        if !self.position.is_finite() {
            return Err(CameraError::NonFinite);
        }
        let rot = Mat3::from_quat(self.rotation()?);
        let image_aspect = width as f32 / height as f32;
        let full = Viewport {
            x0: 0,
            y0: 0,
            width,
            height,
        };
        let camera_aspect = || {
            let a = self.aspect_ratio;
            if a.is_finite() && a > 0.0 {
                Ok(a)
            } else {
                Err(CameraError::BadAspectRatio(a))
            }
        };
        // SGI's computeView: ADJUST_CAMERA takes the viewport's aspect (and rescales below 1);
        // LEAVE_ALONE and CROP_* take the camera's, CROP_* on a viewport cut to match it.
        let (aspect, adjust, viewport, frame) = match self.mapping {
            ViewportMapping::AdjustCamera => (image_aspect, true, full, None),
            ViewportMapping::LeaveAlone => (camera_aspect()?, false, full, None),
            ViewportMapping::Crop(f) => {
                let a = camera_aspect()?;
                (a, false, cropped(width, height, a), Some(f))
            }
        };
        // `half` is the half extent of the side the angle/height applies to.
        let (half, orthographic) = match self.projection {
            Projection::Perspective { height_angle } => {
                if !height_angle.is_finite() {
                    return Err(CameraError::NonFinite);
                }
                if !(height_angle > 0.0 && height_angle < std::f32::consts::PI) {
                    return Err(CameraError::BadProjection(self.projection));
                }
                ((height_angle * 0.5).tan(), false)
            }
            Projection::Orthographic { height } => {
                if !height.is_finite() {
                    return Err(CameraError::NonFinite);
                }
                if height <= 0.0 {
                    return Err(CameraError::BadProjection(self.projection));
                }
                (height * 0.5, true)
            }
        };
        let (half_w, half_h) = if adjust && aspect < 1.0 {
            (half, half / aspect)
        } else {
            (aspect * half, half)
        };
        Ok(RayGenerator {
            position: self.position,
            right: rot.x_axis,
            up: rot.y_axis,
            forward: -rot.z_axis,
            half_w,
            half_h,
            vp_x0: viewport.x0 as f32,
            vp_y0: viewport.y0 as f32,
            width: viewport.width as f32,
            height: viewport.height as f32,
            viewport,
            frame,
            orthographic,
        })
    }

    /// The viewer's default camera fitted to a box: SGI `viewAll` with slack 1 (§4.13) on a
    /// camera with identity orientation (looking down −z) and the given projection.
    ///
    /// An empty or non-finite box (min > max on some axis) is replaced by the unit sphere at
    /// the origin, as SGI does; a box of zero size gets radius 1 around its centre, since a
    /// zero radius would put the eye inside the geometry with a zero-depth view volume.
    pub fn view_all(
        bounds_min: Vec3,
        bounds_max: Vec3,
        projection: Projection,
        aspect: f32,
    ) -> Camera {
        let camera = Camera {
            projection,
            ..Camera::inventor_default()
        };
        camera.fit(bounds_min, bounds_max, aspect)
    }

    /// SGI `viewAll` on this camera: keeps orientation and (for perspective) the height
    /// angle; moves the camera back from the bounding sphere's centre and sets near and far
    /// (§4.13). `aspect` is the image's W/H; a non-positive or non-finite one counts as 1.
    pub fn fit(&self, bounds_min: Vec3, bounds_max: Vec3, aspect: f32) -> Camera {
        let (centre, radius) = bounding_sphere(bounds_min, bounds_max);
        let aspect = if aspect.is_finite() && aspect > 0.0 {
            aspect
        } else {
            1.0
        };
        let rot = self.rotation().unwrap_or(Quat::IDENTITY);
        let mut out = Camera {
            orientation: rot,
            ..*self
        };
        match self.projection {
            Projection::Perspective { height_angle } => {
                let mut t = (height_angle * 0.5).tan();
                // SGI quirk kept for fidelity: a portrait viewport moves the camera back by 1/a.
                if aspect < 1.0 {
                    t *= aspect;
                }
                let d = radius / t;
                out.position = centre + rot * Vec3::new(0.0, 0.0, d);
                let near = d - radius;
                out.near = if near < 0.01 * d { 0.01 * d } else { near };
                out.far = d + radius;
            }
            Projection::Orthographic { .. } => {
                out.position = centre + rot * Vec3::new(0.0, 0.0, radius);
                out.near = 0.0;
                out.far = 2.0 * radius;
                let height = if aspect < 1.0 {
                    2.0 * radius / aspect
                } else {
                    2.0 * radius
                };
                out.projection = Projection::Orthographic { height };
            }
        }
        out
    }

    /// A camera at `eye` looking at `target`, with `up` tilted into the image's vertical.
    /// Near and far are set to 0.01·d and 2·d for the eye–target distance d; call
    /// [`Camera::auto_clip`] to fit them to a scene.
    ///
    /// # Errors
    /// Non-finite input, `eye == target`, or `up` zero or parallel to the view direction.
    pub fn look_at(
        eye: Vec3,
        target: Vec3,
        up: Vec3,
        projection: Projection,
    ) -> Result<Camera, CameraError> {
        if !(eye.is_finite() && target.is_finite() && up.is_finite()) {
            return Err(CameraError::NonFinite);
        }
        let to_target = target - eye;
        let distance = to_target.length();
        if distance == 0.0 || !distance.is_finite() {
            return Err(CameraError::EyeAtTarget);
        }
        let forward = to_target / distance;
        let side = forward.cross(up);
        // Relative test: |f × up| = |up|·sin(angle); below ~1e-6 rad the frame is unstable.
        if side.length() <= 1e-6 * up.length() {
            return Err(CameraError::UpParallelToView);
        }
        let right = side.normalize();
        let true_up = right.cross(forward);
        let orientation = Quat::from_mat3(&Mat3::from_cols(right, true_up, -forward)).normalize();
        Ok(Camera {
            position: eye,
            orientation,
            projection,
            mapping: ViewportMapping::AdjustCamera,
            aspect_ratio: 1.0,
            near: 0.01 * distance,
            far: 2.0 * distance,
        })
    }

    /// Orbits the camera around `target` (typically the view-all centre), keeping its
    /// distance: `azimuth_deg` swings it about the world +y axis (positive moves it from +z
    /// towards +x), then `elevation_deg` raises it about its own right axis (positive looks
    /// down from above). The camera ends up looking at `target`; near and far are kept.
    ///
    /// # Errors
    /// A non-finite argument or camera, or a singular orientation.
    pub fn orbit(
        &self,
        target: Vec3,
        azimuth_deg: f32,
        elevation_deg: f32,
    ) -> Result<Camera, CameraError> {
        if !(target.is_finite()
            && azimuth_deg.is_finite()
            && elevation_deg.is_finite()
            && self.position.is_finite())
        {
            return Err(CameraError::NonFinite);
        }
        let rot = self.rotation()?;
        let distance = (self.position - target).length();
        // Rx(−e) tilts the backward axis (0,0,1) up to (0, sin e, cos e); Ry(a) swings
        // (0,0,1) to (sin a, 0, cos a). Tilting in camera space and swinging in world space
        // keeps the horizon level.
        let swing = Quat::from_rotation_y(azimuth_deg.to_radians());
        let tilt = Quat::from_rotation_x(-elevation_deg.to_radians());
        let orientation = (swing * rot * tilt).normalize();
        Ok(Camera {
            position: target + orientation * Vec3::new(0.0, 0.0, distance),
            orientation,
            ..*self
        })
    }

    /// Viewer-style auto-clipping: near and far from the box's bounding sphere along the
    /// view axis; near never below 0.001·far (a perspective depth range can't start at 0).
    /// A camera that can't be oriented is returned unchanged.
    pub fn auto_clip(&self, bounds_min: Vec3, bounds_max: Vec3) -> Camera {
        let Ok(rot) = self.rotation() else {
            return *self;
        };
        let (centre, radius) = bounding_sphere(bounds_min, bounds_max);
        let forward = rot * Vec3::NEG_Z;
        let z = (centre - self.position).dot(forward);
        let far = (z + radius).max(f32::MIN_POSITIVE);
        let near = (z - radius).max(0.001 * far);
        Camera { near, far, ..*self }
    }
}

/// Centre and radius of a box's bounding sphere (§4.13): the box centre and half its
/// diagonal. Empty or non-finite boxes become the unit sphere at the origin; a box of zero
/// size keeps its centre with radius 1.
pub fn bounding_sphere(bounds_min: Vec3, bounds_max: Vec3) -> (Vec3, f32) {
    let valid =
        bounds_min.is_finite() && bounds_max.is_finite() && bounds_min.cmple(bounds_max).all();
    if !valid {
        return (Vec3::ZERO, 1.0);
    }
    let centre = 0.5 * (bounds_min + bounds_max);
    let radius = 0.5 * (bounds_max - bounds_min).length();
    if radius > 0.0 && radius.is_finite() {
        (centre, radius)
    } else {
        (centre, 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f32::consts::{FRAC_PI_2, FRAC_PI_4};

    fn close(a: Vec3, b: Vec3) -> bool {
        (a - b).abs().max_element() < 1e-5
    }

    fn persp(ha: f32) -> Camera {
        Camera {
            position: Vec3::ZERO,
            projection: Projection::Perspective { height_angle: ha },
            ..Camera::inventor_default()
        }
    }

    /// Every ray of `pixel_rays::<AVX>` against `ray` for the same sample, bit for bit.
    fn pixel_rays_match<const AVX: bool>(g: &RayGenerator, offsets: &[glam::Vec2]) {
        for (x, y) in [(0, 0), (17, 3), (639, 479), (320, 240)] {
            let mut got = Vec::new();
            g.pixel_rays::<AVX>(x, y, offsets, &mut got);
            let want: Vec<Ray> = offsets
                .iter()
                .map(|o| g.ray(x as f32 + o.x, y as f32 + o.y))
                .collect();
            assert_eq!(got.len(), want.len());
            for (k, (a, b)) in got.iter().zip(&want).enumerate() {
                let bits = |r: &Ray| {
                    (
                        r.origin.to_array().map(f32::to_bits),
                        r.dir.to_array().map(f32::to_bits),
                    )
                };
                assert_eq!(
                    bits(a),
                    bits(b),
                    "pixel ({x}, {y}) sample {k}: {a:?} against {b:?}"
                );
            }
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    unsafe fn pixel_rays_match_avx(g: &RayGenerator, offsets: &[glam::Vec2]) {
        pixel_rays_match::<true>(g, offsets);
    }

    #[test]
    fn pixel_rays_are_the_single_rays_bit_for_bit() {
        // Eleven samples (one group of eight, three left over) at awkward positions, through
        // a tilted perspective camera and an orthographic one, on both paths.
        let mut u = crate::testing::uniforms(41);
        let offsets: Vec<glam::Vec2> = (0..11).map(|_| glam::Vec2::new(u(), u())).collect();
        let tilted = Camera {
            position: Vec3::new(3.25, -1.5, 7.0),
            orientation: Quat::from_axis_angle(Vec3::new(0.3, 1.0, -0.2).normalize(), 0.7),
            ..persp(0.61)
        };
        let ortho = Camera {
            projection: Projection::Orthographic { height: 3.5 },
            ..tilted
        };
        for cam in [tilted, ortho] {
            let g = cam.ray_generator(640, 480).unwrap();
            pixel_rays_match::<false>(&g, &offsets);
            #[cfg(target_arch = "x86_64")]
            if crate::simd::wide_simd() {
                // SAFETY: the CPU has AVX (checked just above).
                unsafe { pixel_rays_match_avx(&g, &offsets) };
            }
        }
    }

    #[test]
    fn pixel_centres_of_a_2x2_square_image() {
        // heightAngle π/2: half_h = tan(π/4) = 1, half_w = 1. Pixel (0,0) centre (0.5, 0.5):
        // x = (2·0.5/2 − 1)·1 = −0.5, y = (1 − 2·0.5/2)·1 = 0.5 → dir ∝ (−0.5, 0.5, −1).
        let g = persp(FRAC_PI_2).ray_generator(2, 2).unwrap();
        let r = g.ray(0.5, 0.5);
        assert!(
            close(r.dir, Vec3::new(-0.5, 0.5, -1.0).normalize()),
            "{r:?}"
        );
        assert_eq!(r.origin, Vec3::ZERO);
        // Pixel (1,1), bottom right: (0.5, −0.5, −1).
        let r = g.ray(1.5, 1.5);
        assert!(close(r.dir, Vec3::new(0.5, -0.5, -1.0).normalize()));
        // Image centre: straight ahead, unit length.
        let r = g.ray(1.0, 1.0);
        assert!(close(r.dir, Vec3::NEG_Z));
        assert!((r.dir.length() - 1.0).abs() < 1e-6);
    }

    #[test]
    fn landscape_widens_and_portrait_applies_the_angle_to_the_width() {
        // Landscape 4×2, a = 2: half_h = 1, half_w = 2. Right edge point (4, 1) → (2, 0, −1).
        let g = persp(FRAC_PI_2).ray_generator(4, 2).unwrap();
        assert_eq!(g.half_extent(), (2.0, 1.0));
        assert!(close(
            g.ray(4.0, 1.0).dir,
            Vec3::new(2.0, 0.0, -1.0).normalize()
        ));
        // Portrait 2×4, a = 0.5: half_w = tan(π/4) = 1, half_h = 1/0.5 = 2.
        let g = persp(FRAC_PI_2).ray_generator(2, 4).unwrap();
        assert_eq!(g.half_extent(), (1.0, 2.0));
        // Top edge centre (1, 0) → (0, 2, −1).
        assert!(close(
            g.ray(1.0, 0.0).dir,
            Vec3::new(0.0, 2.0, -1.0).normalize()
        ));
    }

    #[test]
    fn crop_viewports_keep_the_camera_aspect_centred() {
        let vp = |x0, y0, width, height| Viewport {
            x0,
            y0,
            width,
            height,
        };
        assert_eq!(cropped(100, 50, 1.0), vp(25, 0, 50, 50));
        assert_eq!(cropped(100, 50, 4.0), vp(0, 12, 100, 25));
        assert_eq!(cropped(100, 50, 2.0), vp(0, 0, 100, 50));
        // Extreme aspects keep at least one pixel.
        assert_eq!(cropped(10, 10, 1e-6), vp(4, 0, 1, 10));
        assert_eq!(cropped(10, 10, 1e6), vp(0, 4, 10, 1));

        let cam = |frame| Camera {
            mapping: ViewportMapping::Crop(frame),
            aspect_ratio: 1.0,
            ..persp(FRAC_PI_2)
        };
        let g = cam(CropFrame::Line).ray_generator(100, 50).unwrap();
        assert_eq!(g.viewport(), vp(25, 0, 50, 50));
        assert_eq!(g.frame(), Some(CropFrame::Line));
        // The viewport's centre looks straight ahead; its left edge at 45° (half_w = 1).
        assert!(close(g.ray(50.0, 25.0).dir, Vec3::NEG_Z));
        assert!(close(
            g.ray(25.0, 25.0).dir,
            Vec3::new(-1.0, 0.0, -1.0).normalize()
        ));
        assert!(g.viewport().contains(25, 0) && g.viewport().contains(74, 49));
        assert!(!g.viewport().contains(24, 10) && !g.viewport().contains(75, 10));
        let ring = g.viewport();
        assert!(ring.on_ring(24, 10) && ring.on_ring(75, 49) && ring.on_ring(24, 50));
        assert!(!ring.on_ring(23, 10) && !ring.on_ring(25, 10) && !ring.on_ring(76, 10));
        // The other mappings fill the image.
        let full = persp(FRAC_PI_2).ray_generator(100, 50).unwrap();
        assert_eq!(full.viewport(), vp(0, 0, 100, 50));
        assert_eq!(full.frame(), None);
        // A crop needs a usable aspect ratio.
        let bad = Camera {
            aspect_ratio: 0.0,
            ..cam(CropFrame::Fill)
        };
        assert_eq!(
            bad.ray_generator(10, 10),
            Err(CameraError::BadAspectRatio(0.0))
        );
    }

    #[test]
    fn leave_alone_uses_the_camera_aspect_and_stretches() {
        // aspectRatio 3 on a square image: half_h = 1, half_w = 3, no portrait rule.
        let cam = Camera {
            mapping: ViewportMapping::LeaveAlone,
            aspect_ratio: 3.0,
            ..persp(FRAC_PI_2)
        };
        let g = cam.ray_generator(2, 4).unwrap();
        assert_eq!(g.half_extent(), (3.0, 1.0));
        let bad = Camera {
            aspect_ratio: 0.0,
            ..cam
        };
        assert_eq!(
            bad.ray_generator(2, 2),
            Err(CameraError::BadAspectRatio(0.0))
        );
    }

    #[test]
    fn orthographic_rays_are_parallel_and_offset() {
        // height 4 on 2×2: half = 2. Pixel (0,0) centre → origin (−1, 1, 5), dir −z.
        let cam = Camera {
            position: Vec3::new(0.0, 0.0, 5.0),
            projection: Projection::Orthographic { height: 4.0 },
            ..Camera::inventor_default()
        };
        let g = cam.ray_generator(2, 2).unwrap();
        let r = g.ray(0.5, 0.5);
        assert!(close(r.origin, Vec3::new(-1.0, 1.0, 5.0)), "{r:?}");
        assert_eq!(r.dir, Vec3::NEG_Z);
        // Portrait 2×4 ortho: half_w = 2, half_h = 4; bottom-left corner (0, 4) → (−2, −4).
        let g = cam.ray_generator(2, 4).unwrap();
        assert!(close(g.ray(0.0, 4.0).origin, Vec3::new(-2.0, -4.0, 5.0)));
    }

    #[test]
    fn orientation_rotates_the_frame() {
        // 90° about +y: camera −z maps to world −x.
        let cam = Camera {
            orientation: Quat::from_rotation_y(FRAC_PI_2),
            ..persp(FRAC_PI_2)
        };
        let g = cam.ray_generator(2, 2).unwrap();
        assert!(close(g.ray(1.0, 1.0).dir, Vec3::NEG_X));
        assert!(close(g.backward(), Vec3::X));
        // A non-unit quaternion names the same rotation.
        let scaled = Camera {
            orientation: Quat::from_rotation_y(FRAC_PI_2) * 3.0,
            ..cam
        };
        assert!(close(
            scaled.ray_generator(2, 2).unwrap().ray(1.0, 1.0).dir,
            Vec3::NEG_X
        ));
    }

    #[test]
    fn singular_cameras_are_errors() {
        let zero_q = Camera {
            orientation: Quat::from_xyzw(0.0, 0.0, 0.0, 0.0),
            ..Camera::inventor_default()
        };
        assert_eq!(
            zero_q.ray_generator(4, 4),
            Err(CameraError::SingularOrientation)
        );
        let nan = Camera {
            position: Vec3::new(f32::NAN, 0.0, 0.0),
            ..Camera::inventor_default()
        };
        assert_eq!(nan.ray_generator(4, 4), Err(CameraError::NonFinite));
        let flat = persp(0.0);
        assert!(matches!(
            flat.ray_generator(4, 4),
            Err(CameraError::BadProjection(_))
        ));
        assert!(matches!(
            persp(4.0).ray_generator(4, 4),
            Err(CameraError::BadProjection(_))
        ));
        assert_eq!(
            Camera::inventor_default().ray_generator(0, 4),
            Err(CameraError::EmptyImage {
                width: 0,
                height: 4
            })
        );
        assert_eq!(
            Camera::look_at(Vec3::ONE, Vec3::ONE, Vec3::Y, persp(1.0).projection),
            Err(CameraError::EyeAtTarget)
        );
        assert_eq!(
            Camera::look_at(Vec3::ZERO, Vec3::Y, Vec3::Y, persp(1.0).projection),
            Err(CameraError::UpParallelToView)
        );
        assert_eq!(
            Camera::look_at(Vec3::ZERO, Vec3::X, Vec3::ZERO, persp(1.0).projection),
            Err(CameraError::UpParallelToView)
        );
        assert_eq!(
            Camera::look_at(Vec3::ZERO, Vec3::NAN, Vec3::Y, persp(1.0).projection),
            Err(CameraError::NonFinite)
        );
    }

    #[test]
    fn view_all_on_a_known_box() {
        // Box (−1,−2,−2)..(1,2,2): centre 0, diagonal (2,4,4) of length 6 → r = 3.
        // heightAngle π/4, a = 1: t = tan(π/8) = 0.41421356, d = 3/t = 7.2426405.
        // near = d − r = 4.2426405 (> 0.01·d), far = d + r = 10.2426405.
        let min = Vec3::new(-1.0, -2.0, -2.0);
        let max = Vec3::new(1.0, 2.0, 2.0);
        let p = Projection::Perspective {
            height_angle: FRAC_PI_4,
        };
        let c = Camera::view_all(min, max, p, 1.0);
        assert!(close(c.position, Vec3::new(0.0, 0.0, 7.242_640_5)), "{c:?}");
        assert!((c.near - 4.242_640_5).abs() < 1e-4);
        assert!((c.far - 10.242_640_5).abs() < 1e-4);
        assert_eq!(c.orientation, Quat::IDENTITY);
        // Portrait a = 0.5: t = 0.41421356·0.5 → d = 14.485281.
        let c = Camera::view_all(min, max, p, 0.5);
        assert!((c.position.z - 14.485_281).abs() < 1e-4);
        // Landscape a = 2 is the same as square.
        let c = Camera::view_all(min, max, p, 2.0);
        assert!((c.position.z - 7.242_640_5).abs() < 1e-4);
        // Off-centre box moves the target: centre (10, 0, 0).
        let c = Camera::view_all(min + Vec3::X * 10.0, max + Vec3::X * 10.0, p, 1.0);
        assert!(close(c.position, Vec3::new(10.0, 0.0, 7.242_640_5)));
    }

    #[test]
    fn view_all_near_rule_and_ortho_and_empty_box() {
        // A wide angle puts the eye close: ha = 3 rad, t = tan(1.5) = 14.10142, r = 3,
        // d = 0.2127446; d − r < 0 → near = 0.01·d.
        let min = Vec3::new(-1.0, -2.0, -2.0);
        let max = Vec3::new(1.0, 2.0, 2.0);
        let c = Camera::view_all(min, max, Projection::Perspective { height_angle: 3.0 }, 1.0);
        let d = 3.0 / 1.5f32.tan();
        assert!((c.position.z - d).abs() < 1e-5);
        assert!((c.near - 0.01 * d).abs() < 1e-6);
        // Ortho: position = centre + (0,0,r), near 0, far 2r, height 2r (2r/a for a < 1).
        let o = Projection::Orthographic { height: 1.0 };
        let c = Camera::view_all(min, max, o, 1.0);
        assert!(close(c.position, Vec3::new(0.0, 0.0, 3.0)));
        assert_eq!((c.near, c.far), (0.0, 6.0));
        assert_eq!(c.projection, Projection::Orthographic { height: 6.0 });
        let c = Camera::view_all(min, max, o, 0.5);
        assert_eq!(c.projection, Projection::Orthographic { height: 12.0 });
        // Empty box → unit sphere at the origin: d = 1/tan(π/8) = 2.4142137.
        let p = Projection::Perspective {
            height_angle: FRAC_PI_4,
        };
        let c = Camera::view_all(Vec3::ONE, -Vec3::ONE, p, 1.0);
        assert!(close(c.position, Vec3::new(0.0, 0.0, 2.414_213_7)));
    }

    #[test]
    fn fit_keeps_orientation() {
        // Looking down −x (90° about y): the camera backs off along +x.
        let cam = Camera {
            orientation: Quat::from_rotation_y(FRAC_PI_2),
            ..Camera::inventor_default()
        };
        let c = cam.fit(-Vec3::ONE, Vec3::ONE, 1.0);
        let d = 3.0f32.sqrt() / (FRAC_PI_4 * 0.5).tan();
        assert!(close(c.position, Vec3::new(d, 0.0, 0.0)), "{c:?}");
    }

    #[test]
    fn look_at_builds_the_expected_frame() {
        let p = Projection::Perspective {
            height_angle: FRAC_PI_2,
        };
        let c = Camera::look_at(Vec3::new(0.0, 0.0, 5.0), Vec3::ZERO, Vec3::Y, p).unwrap();
        let g = c.ray_generator(2, 2).unwrap();
        assert!(close(g.forward(), Vec3::NEG_Z));
        // Top-left corner ray goes up and left.
        let r = g.ray(0.0, 0.0);
        assert!(close(r.dir, Vec3::new(-1.0, 1.0, -1.0).normalize()));
        // From +x looking at the origin: right = f × up = (−1,0,0) × (0,1,0) = (0,0,−1).
        let c = Camera::look_at(Vec3::new(3.0, 0.0, 0.0), Vec3::ZERO, Vec3::Y, p).unwrap();
        let g = c.ray_generator(2, 2).unwrap();
        assert!(close(g.forward(), Vec3::NEG_X));
        assert!(close(g.world_from_camera().x_axis, Vec3::NEG_Z));
        assert!((c.near - 0.03).abs() < 1e-6 && (c.far - 6.0).abs() < 1e-6);
    }

    #[test]
    fn orbit_keeps_distance_and_looks_at_the_target() {
        let target = Vec3::new(1.0, 2.0, 3.0);
        let cam = Camera {
            position: target + Vec3::new(0.0, 0.0, 10.0),
            ..Camera::inventor_default()
        };
        // Azimuth 90: camera moves to +x of the target, looking along −x.
        let c = cam.orbit(target, 90.0, 0.0).unwrap();
        assert!(
            close(c.position, target + Vec3::new(10.0, 0.0, 0.0)),
            "{c:?}"
        );
        let g = c.ray_generator(2, 2).unwrap();
        assert!(close(g.forward(), Vec3::NEG_X));
        // Elevation 30: up by 10·sin 30 = 5, back by 10·cos 30 = 8.660254, looking at target.
        let c = cam.orbit(target, 0.0, 30.0).unwrap();
        assert!(close(c.position, target + Vec3::new(0.0, 5.0, 8.660_254)));
        let g = c.ray_generator(2, 2).unwrap();
        assert!(close(g.forward(), (target - c.position).normalize()));
        // Horizon stays level: the camera's right axis has no y component.
        let c = cam.orbit(target, 40.0, 50.0).unwrap();
        let g = c.ray_generator(2, 2).unwrap();
        assert!(g.world_from_camera().x_axis.y.abs() < 1e-6);
        assert!(((c.position - target).length() - 10.0).abs() < 1e-4);
        assert_eq!(
            cam.orbit(target, f32::NAN, 0.0),
            Err(CameraError::NonFinite)
        );
    }

    #[test]
    fn auto_clip_brackets_the_sphere() {
        // Sphere r = √3 at the origin, eye at z = 10: near = 10 − √3, far = 10 + √3.
        let cam = Camera {
            position: Vec3::new(0.0, 0.0, 10.0),
            ..Camera::inventor_default()
        };
        let c = cam.auto_clip(-Vec3::ONE, Vec3::ONE);
        assert!((c.near - (10.0 - 3f32.sqrt())).abs() < 1e-5);
        assert!((c.far - (10.0 + 3f32.sqrt())).abs() < 1e-5);
        // Eye inside the sphere: near = 0.001·far.
        let c = Camera::inventor_default().auto_clip(-Vec3::ONE * 5.0, Vec3::ONE * 5.0);
        assert!((c.near - 0.001 * c.far).abs() < 1e-6);
    }
}
