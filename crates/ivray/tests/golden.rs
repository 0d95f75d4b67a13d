//! Golden-image tests: small scenes, one per shape, binding, light type, camera type and
//! shading model, rendered through the library (`ivray::prepare` then `render::render`) at
//! one regular sample per pixel, so every image is deterministic.
//!
//! Each case is checked twice:
//! 1. *Analytic probes*: pixels whose value follows from the spec (§4.12 lighting equation,
//!    §4.7 bindings, §4.10 cameras), derived in the comment next to each probe. They hold
//!    whether or not a reference image exists, so a reference is never blessed from a wrong
//!    render.
//! 2. *Reference image*: `tests/golden/NAME.png`, compared with a tolerance (per channel
//!    |diff| ≤ 2/255 on at least 99.5 % of the pixels, and a mean |diff| of at most 0.5/255),
//!    which catches any change anywhere in the picture.
//!
//! `IVRAY_BLESS=1 cargo test -p ivray --test golden` rewrites the references (after the probes
//! pass); look at the new images before committing them. On a mismatch the rendered image and
//! a difference image are written next to the test's temporary folder, named in the message.
//!
//! Numbers used below (display colour: 8-bit = round(255·c)):
//! - The headlight's direction is (0.2, −0.2, −0.9797959) in camera space; its length is
//!   √1.04 = 1.0198, so with the camera looking down −z the unit vector towards the light is
//!   L = (−0.196116, 0.196116, 0.960769). For N = +z, N·L = 0.960769.
//! - Default material: Kd 0.8, Ka 0.2, Ks 0, Ke 0; global ambient 0.2, so Ka·A = 0.04.
//!   Hence a default surface facing the camera is 0.04 + 0.8·0.960769 = 0.808615 → 206.
//! - Images are 65 pixels wide so that the centre pixel (32, 32) is exactly on the view axis;
//!   with a PerspectiveCamera at (0, 0, 5) (heightAngle π/4, tan(π/8) = 0.414214) pixel i has
//!   x = (2(i + ½)/65 − 1)·0.414214 per unit of depth.

mod common;
use common::{blessing, compare, read_png, stale_references, write_png};
use ivray::{prepare, PrepareOptions};
use render::{Frame, RenderSettings, SamplerKind, Shading};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// A pixel whose value is known without a reference image.
#[derive(Clone, Copy, Debug)]
enum Probe {
    /// Pixel (x, y) is this colour, each channel within ±1 (rounding of the last bit).
    Rgb(u32, u32, [u8; 3]),
    /// Pixel (x, y) is the background (black).
    Background(u32, u32),
    /// Pixel (x, y) shows a surface: some channel is at least 8 (the ambient floor is 10).
    Covered(u32, u32),
}

use Probe::{Background, Covered, Rgb};

/// One golden scene.
struct Case {
    name: &'static str,
    /// ASCII scene body (the header is added).
    scene: &'static str,
    width: u32,
    height: u32,
    shading: Shading,
    /// Whether the viewer's headlight is on.
    headlight: bool,
    /// The one warning the scene must give (a part of its text), if any.
    warning: Option<&'static str>,
    probes: &'static [Probe],
}

const fn case(name: &'static str, scene: &'static str, probes: &'static [Probe]) -> Case {
    Case {
        name,
        scene,
        width: 65,
        height: 65,
        shading: Shading::Phong,
        headlight: true,
        warning: None,
        probes,
    }
}

/// A unit sphere seen from (0, 0, 5): the centre ray hits (0, 0, 1) at t = 4 with N = +z. Its
/// outline has radius tan(asin(1/5))/tan(π/8)·32.5 = 0.204124/0.414214·32.5 = 16.0 pixels.
const SPHERE: &str = "PerspectiveCamera { position 0 0 5 }\nSphere {}\n";

/// The shading-model scene: the sphere of [`SPHERE`] with a brighter ambient colour and some
/// emission, and a small cube behind and to the right (it widens the scene box, so the depth
/// view is not symmetric). Scene box: [−1, 2.7] × [−1, 1] × [−2.5, 1], so its bounding sphere
/// has centre (0.85, 0, −0.75) and radius ½·|(3.7, 2, 3.5)| = 2.735873; the eye is 5.812487
/// from that centre.
const MODELS: &str = "
PerspectiveCamera { position 0 0 5 }
Separator {
    Material { ambientColor 0.4 0.4 0.4 emissiveColor 0.1 0.06 0 }
    Sphere {}
}
Separator {
    Translation { translation 2.2 0 -2 }
    Material { diffuseColor 0.2 0.5 0.9 }
    Cube { width 1 height 1 depth 1 }
}
";

fn cases() -> Vec<Case> {
    vec![
        // ---- Shapes -------------------------------------------------------------------------
        case(
            "sphere",
            SPHERE,
            &[
                // 0.04 + 0.8·0.960769 = 0.808615 → 206.
                Rgb(32, 32, [206, 206, 206]),
                // 14 pixels from the centre is inside the 16-pixel outline, 18 is outside.
                Covered(46, 32),
                Covered(32, 18),
                Background(50, 32),
                Background(32, 14),
                Background(0, 0),
            ],
        ),
        case(
            "sphere_specular",
            "PerspectiveCamera { position 0 0 5 }
             Material { diffuseColor 0.5 0.5 0.5 specularColor 0.3 0.3 0.3 shininess 0.5 }
             Sphere {}",
            &[
                // H = normalize(L + (0,0,1)) has H_z = 0.990144; exponent 128·0.5 = 64:
                // 0.990144^64 = 0.530500. C = 0.04 + 0.5·0.960769 + 0.3·0.530500 = 0.679534
                // → 173.
                Rgb(32, 32, [173, 173, 173]),
            ],
        ),
        case(
            "cube_per_face",
            "PerspectiveCamera { position 0 0 5 }
             Rotation { rotation 0 1 0  0.5 }
             Material {
                 diffuseColor [ 1 0 0,  0 1 0,  0 0 1,  1 1 0,  0 1 1,  1 0 1 ]
             }
             MaterialBinding { value PER_FACE }
             Cube {}",
            &[
                // The centre ray meets the front face (+z, red), turned 0.5 rad about y:
                // N = (sin 0.5, 0, cos 0.5), N·L = 0.749131; R = 0.04 + 0.749131 → 201,
                // G = B = 0.04 → 10.
                Rgb(32, 32, [201, 10, 10]),
                // Pixel 18 (x = −0.178430 per unit depth) meets the left face (−x, blue) at
                // (−0.772, 0, 0.672), local (−1, 0, 0.22): N = (−cos 0.5, 0, sin 0.5),
                // N·L = 0.632725; B = 0.04 + 0.632725 = 0.672725 → 172.
                Rgb(18, 32, [10, 10, 172]),
            ],
        ),
        case(
            "cone",
            "PerspectiveCamera { position 0 0 5 }\nCone {}",
            &[
                // Apex (0,1,0), base radius 1 at y = −1: at y = 0 the radius is 0.5, so the
                // centre ray hits (0, 0, 0.5). Side normal normalize(0, R/h, 1) =
                // (0, 0.447214, 0.894427); N·L = 0.947044; 0.04 + 0.8·0.947044 = 0.797635
                // → 203.
                Rgb(32, 32, [203, 203, 203]),
            ],
        ),
        case(
            "cylinder_per_part",
            "PerspectiveCamera { position 0 0 5 }
             Rotation { rotation 1 0 0  0.3 }
             Material { diffuseColor [ 0.8 0.8 0.8,  1 0 0,  0 1 0 ] }
             MaterialBinding { value PER_PART }
             Cylinder {}",
            &[
                // Tipped 0.3 rad about x (top towards the camera). The centre ray meets the
                // side (part 0, grey) at local (0, ±0.309, 1): N = (0, −sin 0.3, cos 0.3),
                // N·L = 0.859901; 0.04 + 0.8·0.859901 = 0.727921 → 186.
                Rgb(32, 32, [186, 186, 186]),
                // The top cap's centre (0, cos 0.3, sin 0.3) = (0, 0.955, 0.296) projects to
                // y = 0.955/4.704/0.414214 = 0.490 → row 16.6. Top = part 1, red:
                // N = (0, cos 0.3, sin 0.3), N·L = 0.471259; R = 0.04 + 0.471259 → 130.
                Rgb(32, 16, [130, 10, 10]),
            ],
        ),
        // ---- Bindings -----------------------------------------------------------------------
        Case {
            warning: Some("polygons with fewer than 3 indices skipped"),
            ..case(
                "ifs_per_face",
                "PerspectiveCamera { position 0 0 5 }
             Coordinate3 {
                 point [ -2.2 -1 0,  -0.2 -1 0,  -0.2 1 0,  -2.2 1 0,
                          0.2 -1 0,   2.2 -1 0,   2.2 1 0,   0.2 1 0 ]
             }
             Material { diffuseColor [ 0.8 0 0,  0 0.8 0,  0 0 0.8 ] }
             MaterialBinding { value PER_FACE }
             IndexedFaceSet { coordIndex [ 0, 1, 2, 3, -1,  0, 1, -1,  4, 5, 6, 7, -1 ] }",
                &[
                    // Face 0 is red; the two-index polygon is skipped but still counts (spec
                    // §4.6), so the right quad is face 2, blue, not green. Both face +z
                    // (generated normals): 0.04 + 0.8·0.960769 = 0.808615 → 206. Pixel 13 is at
                    // x = −1.21 on the plane z = 0, pixel 51 at +1.21; the centre is the gap.
                    Rgb(13, 32, [206, 10, 10]),
                    Rgb(51, 32, [10, 10, 206]),
                    Background(32, 32),
                ],
            )
        },
        case(
            "ifs_per_vertex_indexed",
            "PerspectiveCamera { position 0 0 5 }
             Coordinate3 { point [ -1 -1 0,  1 -1 0,  1 1 0,  -1 1 0 ] }
             Material { diffuseColor [ 0.8 0 0,  0 0.8 0,  0 0 0.8,  0.8 0.8 0.8 ] }
             MaterialBinding { value PER_VERTEX_INDEXED }
             Normal { vector [ 0 0 1,  0.6 0 0.8 ] }
             NormalBinding { value PER_VERTEX_INDEXED }
             IndexedFaceSet {
                 coordIndex    [ 0, 1, 2, 3, -1 ]
                 materialIndex [ 2, 0, 3, 1, -1 ]
                 normalIndex   [ 1, 1, 1, 1, -1 ]
             }",
            &[
                // The centre lies on the fan's diagonal v0–v2, so its diffuse colour is
                // ½(colour[2] + colour[3]) = (0.4, 0.4, 0.8). Every normalIndex picks
                // (0.6, 0, 0.8): N·L = 0.650945 (the geometric normal would give 0.960769).
                // R = G = 0.04 + 0.4·0.650945 = 0.300378 → 77; B = 0.04 + 0.8·0.650945 =
                // 0.560756 → 143.
                Rgb(32, 32, [77, 77, 143]),
            ],
        ),
        case(
            "ifs_normal_per_face",
            "PerspectiveCamera { position 0 0 5 }
             Coordinate3 {
                 point [ -2.2 -1 0,  -0.2 -1 0,  -0.2 1 0,  -2.2 1 0,
                          0.2 -1 0,   2.2 -1 0,   2.2 1 0,   0.2 1 0 ]
             }
             Normal { vector [ 0 0 1,  0.6 0 0.8 ] }
             NormalBinding { value PER_FACE }
             IndexedFaceSet { coordIndex [ 0, 1, 2, 3, -1,  4, 5, 6, 7, -1 ] }",
            &[
                // Face 0: N = +z → 206. Face 1: N = (0.6, 0, 0.8), N·L = 0.650945;
                // 0.04 + 0.8·0.650945 = 0.560756 → 143.
                Rgb(13, 32, [206, 206, 206]),
                Rgb(51, 32, [143, 143, 143]),
            ],
        ),
        case(
            "quadmesh_per_vertex",
            "PerspectiveCamera { position 0 0 5 }
             ShapeHints { vertexOrdering COUNTERCLOCKWISE shapeType SOLID }
             Material {
                 diffuseColor [ 0.8 0 0,  0.8 0.8 0,  0 0 0.8,
                                0 0.8 0.8,  0 0.8 0,  0.8 0 0.8,
                                0.8 0.8 0.8,  0.8 0.4 0,  0 0.4 0.8 ]
             }
             MaterialBinding { value PER_VERTEX }
             QuadMesh {
                 vertexProperty VertexProperty {
                     vertex [ -1.5 1.5 0,  0 1.5 0,  1.5 1.5 0,
                              -1.5 0 0,    0 0 0,    1.5 0 0,
                              -1.5 -1.5 0, 0 -1.5 0, 1.5 -1.5 0 ]
                 }
                 verticesPerColumn 3
                 verticesPerRow 3
             }",
            &[
                // Rows run down (−y), columns right (+x): (P[r+1,c] − P[r,c]) × (P[r,c+1] −
                // P[r,c]) = (−y) × (+x) = +z, the front side, so SOLID culling keeps it. The
                // centre ray hits vertex (1,1) = index 4, green (0, 0.8, 0), with the
                // generated normal +z: G = 0.808615 → 206.
                Rgb(32, 32, [10, 206, 10]),
            ],
        ),
        case(
            "tristrip_per_face",
            "PerspectiveCamera { position 0 0 5 }
             ShapeHints { vertexOrdering COUNTERCLOCKWISE shapeType SOLID }
             Coordinate3 { point [ -1.5 1.5 0,  -1.5 -1.5 0,  1.5 1.5 0,  1.5 -1.5 0 ] }
             Material { diffuseColor [ 0.8 0 0,  0 0 0.8 ] }
             MaterialBinding { value PER_FACE }
             TriangleStripSet { numVertices 4 }",
            &[
                // Triangle 0 = (v0, v1, v2), the upper left half, red; triangle 1 (odd, so
                // (v2, v1, v3)) the lower right half, blue. Both wind CCW seen from +z, so
                // SOLID culling keeps them; facing the camera: 206.
                Rgb(20, 20, [206, 10, 10]),
                Rgb(45, 45, [10, 10, 206]),
            ],
        ),
        case(
            "itss_per_part",
            "PerspectiveCamera { position 0 0 5 }
             Coordinate3 {
                 point [ -1.5 1.5 0,  -1.5 0 0,  1.5 1.5 0,  1.5 0 0,
                         -1.5 -0.2 0, -1.5 -1.5 0, 1.5 -0.2 0, 1.5 -1.5 0 ]
             }
             Material { diffuseColor [ 0.8 0.8 0,  0 0.8 0.8 ] }
             MaterialBinding { value PER_PART }
             IndexedTriangleStripSet { coordIndex [ 0, 1, 2, 3, -1,  4, 5, 6, 7, -1 ] }",
            &[
                // Strip 0 (upper band) yellow, strip 1 (lower band) cyan; generated normals +z.
                Rgb(32, 22, [206, 206, 10]),
                Rgb(32, 45, [10, 206, 206]),
            ],
        ),
        // ---- Lights (headlight off) ---------------------------------------------------------
        Case {
            headlight: false,
            ..case(
                "light_directional",
                "PerspectiveCamera { position 0 0 5 }
                 DirectionalLight { direction 0 0 -1  color 1 0.5 0.25  intensity 0.8 }
                 Sphere {}",
                &[
                    // I = colour·intensity = (0.8, 0.4, 0.2), N·L = 1:
                    // 0.04 + 0.8·I = (0.68, 0.36, 0.2) → (173, 92, 51).
                    Rgb(32, 32, [173, 92, 51]),
                ],
            )
        },
        Case {
            headlight: false,
            ..case(
                "light_point",
                "PerspectiveCamera { position 0 0 5 }
                 Environment { attenuation 0.1 0 1 }
                 PointLight { location 0 0 3 }
                 Coordinate3 { point [ -3 -3 0,  3 -3 0,  3 3 0,  -3 3 0 ] }
                 IndexedFaceSet { coordIndex [ 0, 1, 2, 3, -1 ] }",
                &[
                    // Centre (0,0,0): d = 3, N·L = 1, att = 1/(1 + 0.1·9) = 0.526316;
                    // 0.04 + 0.8·0.526316 = 0.461053 → 118.
                    Rgb(32, 32, [118, 118, 118]),
                    // Pixel 55 is at x = 1.465679: d² = 11.148215, N·L = 3/d = 0.898508,
                    // att = 1/(1 + 1.114822) = 0.472853; 0.04 + 0.8·0.898508·0.472853 =
                    // 0.379889 → 97.
                    Rgb(55, 32, [97, 97, 97]),
                ],
            )
        },
        Case {
            headlight: false,
            ..case(
                "light_spot",
                "PerspectiveCamera { position 0 0 5 }
                 SpotLight { location 0 0 3  direction 0 0 -1  cutOffAngle 0.3 }
                 Coordinate3 { point [ -3 -3 0,  3 -3 0,  3 3 0,  -3 3 0 ] }
                 IndexedFaceSet { coordIndex [ 0, 1, 2, 3, -1 ] }",
                &[
                    // dropOffRate 0 → GL exponent 0.01. Centre: γ = 0, spot = 1 → 0.84 → 214.
                    Rgb(32, 32, [214, 214, 214]),
                    // Pixel 40, x = 0.509801: γ = atan(x/3) = 0.168326 < 0.3;
                    // N·L = cos γ = 0.985867, spot = cos γ^0.01 = 0.999858;
                    // 0.04 + 0.8·0.985867·0.999858 = 0.828582 → 211.
                    Rgb(40, 32, [211, 211, 211]),
                    // Pixel 55, x = 1.465679: γ = 0.454453 > 0.3, outside the cone: ambient
                    // only, 0.04 → 10.
                    Rgb(55, 32, [10, 10, 10]),
                ],
            )
        },
        // ---- Cameras ------------------------------------------------------------------------
        case(
            "camera_orthographic",
            "OrthographicCamera { position 0 0 5 height 4 }\nSphere {}",
            &[
                Rgb(32, 32, [206, 206, 206]),
                // Parallel rays: pixel 40 is at x = (81/65 − 1)·2 = 0.492308 for every depth, so
                // N = (0.492308, 0, 0.870420), N·L = 0.739724; 0.04 + 0.8·0.739724 = 0.631779
                // → 161 (a perspective view would hit elsewhere).
                Rgb(40, 32, [161, 161, 161]),
                // The outline has radius 1 world unit = 16.25 pixels: pixel 48 (x = 0.985) is
                // on the sphere, pixel 49 (x = 1.046) is not.
                Covered(48, 32),
                Background(49, 32),
            ],
        ),
        case(
            "camera_leave_alone",
            "OrthographicCamera {
                 position 0 0 5 height 4
                 viewportMapping LEAVE_ALONE aspectRatio 2
             }
             Sphere {}",
            &[
                // LEAVE_ALONE keeps the camera's aspect ratio 2 on a square image: the view is
                // 8 wide and 4 high, so the sphere is squashed to an ellipse 8.1 pixels wide
                // and 16.25 high. Pixel 36 is at x = (73/65 − 1)·4 = 0.492308: the same point
                // as pixel 40 of the orthographic case, 161.
                Rgb(36, 32, [161, 161, 161]),
                Covered(40, 32),
                Background(41, 32),
                Covered(32, 48),
                Background(32, 49),
            ],
        ),
        // CROP_* with aspect 2 on a 65×65 image: the viewport is 65×33 (32.5 rounded), rows
        // 16–48; the orthographic view 8 × 4 world units fills it, so the sphere (radius 1)
        // is about 8 pixels across in both directions, centred on pixel (32, 32) where N is
        // +z: 0.04 + 0.8·0.979796 → 206. SGI's frame grey is 0.38 → 97.
        case(
            "camera_crop_fill",
            "OrthographicCamera {
                 position 0 0 5 height 4
                 viewportMapping CROP_VIEWPORT_FILL_FRAME aspectRatio 2
             }
             Sphere {}",
            &[
                Rgb(32, 32, [206, 206, 206]),
                Covered(32, 39),
                Background(32, 42),
                Covered(39, 32),
                Background(42, 32),
                Background(2, 16),
                Background(2, 48),
                Rgb(2, 15, [97, 97, 97]),
                Rgb(32, 0, [97, 97, 97]),
                Rgb(32, 49, [97, 97, 97]),
                Rgb(62, 64, [97, 97, 97]),
            ],
        ),
        case(
            "camera_crop_line",
            "OrthographicCamera {
                 position 0 0 5 height 4
                 viewportMapping CROP_VIEWPORT_LINE_FRAME aspectRatio 2
             }
             Sphere {}",
            &[
                Rgb(32, 32, [206, 206, 206]),
                // The frame is the one-pixel ring around the viewport: rows 15 and 49 (its
                // columns −1 and 65 are off the image).
                Rgb(2, 15, [97, 97, 97]),
                Rgb(60, 49, [97, 97, 97]),
                Background(2, 14),
                Background(2, 16),
                Background(60, 48),
                Background(60, 50),
                Background(32, 0),
            ],
        ),
        case(
            "camera_crop_no_frame",
            "PerspectiveCamera {
                 position 0 0 5
                 viewportMapping CROP_VIEWPORT_NO_FRAME aspectRatio 0.5
             }
             Sphere {}",
            &[
                // Aspect 0.5: a 33×65 viewport, columns 16–48, heightAngle vertical (no
                // rescaling below 1, unlike ADJUST_CAMERA): the sphere's outline has radius
                // 16 pixels vertically and 0.204124/(0.5·0.414214)·16.5 = 16.3 horizontally.
                Rgb(32, 32, [206, 206, 206]),
                Covered(32, 46),
                Background(32, 50),
                Covered(46, 32),
                Background(50, 32),
                Background(15, 32),
                Background(49, 32),
            ],
        ),
        Case {
            width: 97,
            ..case(
                "camera_perspective_wide",
                SPHERE,
                &[
                    // Aspect 97/65 ≥ 1: heightAngle is vertical, pixels stay square, so the
                    // outline is a circle of radius 16.0 pixels around (48, 32).
                    Rgb(48, 32, [206, 206, 206]),
                    Covered(62, 32),
                    Background(66, 32),
                    Covered(48, 46),
                    Background(48, 50),
                ],
            )
        },
        Case {
            height: 97,
            ..case(
                "camera_perspective_tall",
                SPHERE,
                &[
                    // Aspect 65/97 < 1: the angle applies to the width (ADJUST_CAMERA, spec
                    // §4.10), so the outline is still a circle of radius 16.0 pixels.
                    Rgb(32, 48, [206, 206, 206]),
                    Covered(46, 48),
                    Background(50, 48),
                    Covered(32, 62),
                    Background(32, 66),
                ],
            )
        },
        // ---- Shading models -----------------------------------------------------------------
        Case {
            shading: Shading::Phong,
            ..case(
                "model_phong",
                MODELS,
                &[
                    // Ke + Ka·A + Kd·N·L = (0.1, 0.06, 0) + 0.4·0.2 + 0.8·0.960769 =
                    // (0.948615, 0.908615, 0.848615) → (242, 232, 216).
                    Rgb(32, 32, [242, 232, 216]),
                ],
            )
        },
        Case {
            shading: Shading::Flat,
            ..case(
                "model_flat",
                MODELS,
                &[
                    // Unlit diffuse colour: 0.8 → 204.
                    Rgb(32, 32, [204, 204, 204]),
                ],
            )
        },
        Case {
            shading: Shading::Normal,
            ..case(
                "model_normal",
                MODELS,
                &[
                    // (N + 1)/2 with N = +z: (0.5, 0.5, 1) → (128, 128, 255).
                    Rgb(32, 32, [128, 128, 255]),
                ],
            )
        },
        Case {
            shading: Shading::Ambient,
            ..case(
                "model_ambient",
                MODELS,
                &[
                    // Ke + Ka·A = (0.1, 0.06, 0) + 0.08 = (0.18, 0.14, 0.08) → (46, 36, 20).
                    Rgb(32, 32, [46, 36, 20]),
                ],
            )
        },
        Case {
            shading: Shading::Depth,
            ..case(
                "model_depth",
                MODELS,
                &[
                    // Near = 5.812487 − 2.735873 = 3.076614, far − near = 5.471746; the hit is
                    // at t = 4: 1 − (4 − 3.076614)/5.471746 = 0.831245 → 212.
                    Rgb(32, 32, [212, 212, 212]),
                ],
            )
        },
        // ---- State and appearance -----------------------------------------------------------
        case(
            "separator_scoping",
            "OrthographicCamera { position 0 0 5 height 5.2 }
             Separator {
                 Material { diffuseColor 1 0 0 }
                 Translation { translation -1.2 0 0 }
                 Sphere {}
             }
             Translation { translation 1.2 0 0 }
             Sphere {}",
            &[
                // Half height 2.6: pixel 17 is at x = −1.2 and pixel 47 at +1.2, the sphere
                // centres, where N = +z. The red material and the −1.2 translation stay inside
                // the Separator: left red 0.04 + 0.960769 → 255 (clamped 1.000769), right
                // default grey 206.
                Rgb(17, 32, [255, 10, 10]),
                Rgb(47, 32, [206, 206, 206]),
                Background(32, 32),
            ],
        ),
        case(
            "transform_anisotropic",
            "PerspectiveCamera { position 0 0 5 }
             MatrixTransform { matrix 1 0 0 0  0 1 0 0  0 0 3 0  0 0 -1 1 }
             Rotation { rotation 0 1 0  0.785398 }
             Material { diffuseColor 1 1 1 }
             Coordinate3 { point [ -1 -1 0,  1 -1 0,  1 1 0,  -1 1 0 ] }
             IndexedFaceSet { coordIndex [ 0, 1, 2, 3, -1 ] }",
            &[
                // Row-vector matrix: scale z by 3, then translate by (0, 0, −1) (4th row).
                // The quad's normal, +z turned 45° about y to (0.7071, 0, 0.7071), goes
                // through the inverse transpose diag(1, 1, 1/3): normalize(0.7071, 0, 0.2357)
                // = (0.948683, 0, 0.316228), N·L = 0.117770; 0.04 + 0.117770 → 40. (Scaling
                // the normal like a point would give (0.316, 0, 0.949) and 227.)
                Rgb(32, 32, [40, 40, 40]),
            ],
        ),
        case(
            "transparency",
            "PerspectiveCamera { position 0 0 5 }
             Coordinate3 {
                 point [ -2 -2 0,  2 -2 0,  2 2 0,  -2 2 0,
                         -1 -1 1,  1 -1 1,  1 1 1,  -1 1 1 ]
             }
             IndexedFaceSet { coordIndex [ 0, 1, 2, 3, -1 ] }
             Material { diffuseColor 1 0 0 transparency 0.5 }
             IndexedFaceSet { coordIndex [ 4, 5, 6, 7, -1 ] }",
            &[
                // Front: red, τ 0.5: (min(1, 0.04 + 0.960769), 0.04, 0.04) = (1, 0.04, 0.04);
                // behind it the grey quad, 0.808615. 0.5·front + 0.5·behind =
                // (0.904308, 0.424308, 0.424308) → (231, 108, 108).
                Rgb(32, 32, [231, 108, 108]),
                // Outside the small quad only the grey one: 206 (pixel 6, x = −1.7).
                Rgb(6, 32, [206, 206, 206]),
            ],
        ),
        case(
            "lightmodel_base_color",
            "PerspectiveCamera { position 0 0 5 }
             LightModel { model BASE_COLOR }
             Material { diffuseColor 0.2 0.55 0.85 emissiveColor 0.5 0.5 0.5 }
             Sphere {}",
            &[
                // BASE_COLOR: the diffuse colour as is, no lights, ambient or emission:
                // (0.2, 0.55, 0.85) → (51, 140, 217).
                Rgb(32, 32, [51, 140, 217]),
                Rgb(40, 40, [51, 140, 217]),
            ],
        ),
        case(
            "fog_haze",
            "PerspectiveCamera { position 0 0 5 }
             Environment { fogType HAZE fogColor 1 1 1 fogVisibility 10 }
             Sphere {}",
            &[
                // HAZE: f = (10 − z)/10 at eye depth z = 4, f = 0.6:
                // 0.6·0.808615 + 0.4·1 = 0.885169 → 226. The background is not fogged.
                Rgb(32, 32, [226, 226, 226]),
                Background(0, 0),
            ],
        ),
    ]
}

/// The folder of the reference images.
fn golden_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden")
}

/// Where rendered and difference images of failing cases go.
fn failure_dir() -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR")).join("golden-failures")
}

fn render_case(case: &Case) -> Frame {
    let text = format!("#Inventor V2.1 ascii\n{}", case.scene);
    let doc = inventor::parse(text.as_bytes(), &Default::default())
        .unwrap_or_else(|e| panic!("{}: scene does not parse: {}", case.name, e.report()));
    let mut opts = PrepareOptions::default();
    if !case.headlight {
        opts.lower.headlight = None;
    }
    let prepared = prepare(&doc, None, &opts, case.width as f32 / case.height as f32)
        .unwrap_or_else(|e| panic!("{}: prepare failed: {e}", case.name));
    match case.warning {
        None => assert!(
            prepared.warnings.is_empty(),
            "{}: unexpected warnings {:?}",
            case.name,
            prepared.warnings
        ),
        Some(w) => assert!(
            matches!(prepared.warnings.as_slice(), [only] if only.contains(w)),
            "{}: expected one warning containing {w:?}, got {:?}",
            case.name,
            prepared.warnings
        ),
    }
    let settings = RenderSettings {
        width: case.width,
        height: case.height,
        spp: 1,
        sampler: SamplerKind::Regular,
        shading: case.shading,
        ..RenderSettings::default()
    };
    render::render(&prepared.scene, &prepared.camera, &settings, &|_| {})
        .unwrap_or_else(|e| panic!("{}: render failed: {e}", case.name))
}

/// The RGB of pixel (x, y) of an 8-bit buffer `width` wide.
fn pixel(rgb: &[u8], width: u32, x: u32, y: u32) -> [u8; 3] {
    let i = 3 * (y as usize * width as usize + x as usize);
    [rgb[i], rgb[i + 1], rgb[i + 2]]
}

/// Every probe that fails, as a line of text.
fn check_probes(case: &Case, rgb: &[u8]) -> Vec<String> {
    let mut errors = Vec::new();
    for probe in case.probes {
        let (x, y) = match *probe {
            Rgb(x, y, _) | Background(x, y) | Covered(x, y) => (x, y),
        };
        assert!(
            x < case.width && y < case.height,
            "{}: probe {probe:?} is outside the image",
            case.name
        );
        let got = pixel(rgb, case.width, x, y);
        let ok = match *probe {
            Rgb(_, _, want) => got.iter().zip(want).all(|(&g, w)| g.abs_diff(w) <= 1),
            Background(..) => got == [0, 0, 0],
            Covered(..) => got.iter().any(|&c| c >= 8),
        };
        if !ok {
            errors.push(format!("{}: probe {probe:?} found {got:?}", case.name));
        }
    }
    errors
}

/// Saves the render and an amplified difference image of a failing case; returns their paths.
fn save_failure(case: &Case, rgb: &[u8], reference: Option<&[u8]>) -> String {
    let dir = failure_dir();
    if let Err(e) = std::fs::create_dir_all(&dir) {
        return format!("(could not create {}: {e})", dir.display());
    }
    let actual = dir.join(format!("{}.png", case.name));
    write_png(&actual, case.width, case.height, rgb);
    let mut note = format!("rendered image: {}", actual.display());
    if let Some(reference) = reference {
        let diff: Vec<u8> = rgb
            .iter()
            .zip(reference)
            .map(|(a, b)| a.abs_diff(*b).saturating_mul(16))
            .collect();
        let path = dir.join(format!("{}.diff.png", case.name));
        write_png(&path, case.width, case.height, &diff);
        let _ = write!(note, "; difference ×16: {}", path.display());
    }
    note
}

#[test]
fn golden_images() {
    let bless = blessing();
    let cases = cases();
    let dir = golden_dir();
    if bless {
        std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    }
    let mut errors = Vec::new();
    for case in &cases {
        let frame = render_case(case);
        let rgb = frame.to_rgb8();
        let probe_errors = check_probes(case, &rgb);
        let path = dir.join(format!("{}.png", case.name));
        if !probe_errors.is_empty() {
            let note = save_failure(case, &rgb, None);
            errors.extend(probe_errors);
            errors.push(format!("{}: {note}", case.name));
            continue;
        }
        if bless {
            write_png(&path, case.width, case.height, &rgb);
            continue;
        }
        match read_png(&path) {
            Err(e) => errors.push(format!(
                "{}: no usable reference ({e}); run with IVRAY_BLESS=1 to create it",
                case.name
            )),
            Ok((w, h, _)) if (w, h) != (case.width, case.height) => errors.push(format!(
                "{}: reference is {w}×{h}, the case renders {}×{}",
                case.name, case.width, case.height
            )),
            Ok((_, _, reference)) => {
                if let Some(e) = compare(case.name, &rgb, &reference) {
                    let note = save_failure(case, &rgb, Some(&reference));
                    errors.push(format!("{e}; {note}"));
                }
            }
        }
    }
    assert!(
        errors.is_empty(),
        "{} golden problem(s):\n{}",
        errors.len(),
        errors.join("\n")
    );
}

/// Every reference image belongs to a case, so a renamed or removed case leaves no stale
/// file behind that nothing checks.
#[test]
fn no_stale_references() {
    if blessing() {
        // Blessing runs beside this test and may still be writing the folder.
        return;
    }
    let names: Vec<String> = cases().iter().map(|c| format!("{}.png", c.name)).collect();
    let stale = stale_references(&golden_dir(), &names);
    assert!(stale.is_empty(), "references without a case: {stale:?}");
}

/// Case names are unique (they name the files).
#[test]
fn case_names_are_unique() {
    let cases = cases();
    for (i, a) in cases.iter().enumerate() {
        assert!(
            cases[i + 1..].iter().all(|b| b.name != a.name),
            "duplicate case {}",
            a.name
        );
    }
}
