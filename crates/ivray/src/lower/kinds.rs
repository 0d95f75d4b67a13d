//! What each node class does in the traversal, shared by the budget estimate and the
//! traversal itself so that both walk exactly the same graph.

use super::fields::View;
use inventor::schema;
use inventor::{Document, NodeId, Value};

/// The behaviour of a node class. Subclasses take their ancestor's kind (Rotor is a Rotation,
/// Blinker a Switch, Selection a Separator), and an extension node the kind of its `isA`
/// class.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Kind {
    Separator,
    TransformSeparator,
    Group,
    Switch,
    Array,
    MultipleCopy,
    /// LOD and LevelOfDetail: child 0 for a still image.
    Lod,
    WwwInline,
    Transform,
    Translation,
    Rotation,
    RotationXyz,
    Scale,
    MatrixTransform,
    ResetTransform,
    Units,
    Material,
    /// ivray's `RayMaterial` extension node: mirror reflectance and index of refraction for
    /// the recursive model. Declared with `fields [...]` in files so that SGI's and Coin's
    /// readers accept and ignore it.
    RayMaterial,
    BaseColor,
    PackedColor,
    MaterialBinding,
    NormalBinding,
    Coordinate3,
    Coordinate4,
    Normal,
    VertexProperty,
    ShapeHints,
    LightModel,
    DrawStyle,
    Environment,
    Texture,
    /// TextureCoordinate2, TextureCoordinateBinding, TextureCoordinatePlane,
    /// TextureCoordinateEnvironment, TextureCoordinateDefault, Texture2Transform.
    TextureCoordinate2,
    TextureCoordinateBinding,
    TextureCoordinatePlane,
    TextureCoordinateEnvironment,
    TextureCoordinateDefault,
    Texture2Transform,
    Sphere,
    Cube,
    Cone,
    Cylinder,
    IndexedFaceSet,
    FaceSet,
    TriangleStripSet,
    IndexedTriangleStripSet,
    QuadMesh,
    NurbsSurface,
    IndexedNurbsSurface,
    /// 3D text (a mesh, see `lower::text`).
    Text3,
    /// VRML 1.0 AsciiText: Text3's front faces.
    AsciiText,
    /// Screen-aligned text: an overlay label.
    Text2,
    /// Font and FontStyle.
    Font,
    /// ProfileCoordinate2 and ProfileCoordinate3.
    ProfileCoordinate,
    /// LinearProfile and NurbsProfile.
    Profile,
    /// LineSet, IndexedLineSet, PointSet: drawn by the overlay (`lower::lines`).
    LineSet,
    IndexedLineSet,
    PointSet,
    /// Curves and markers: never drawn.
    NonSurface,
    DirectionalLight,
    PointLight,
    SpotLight,
    Camera,
    ShapeKit,
    SeparatorKit,
    WrapperKit,
    SceneKit,
    LightKit,
    CameraKit,
    AppearanceKit,
    NodeKitListPart,
    /// Anything else: a group's children are traversed, other nodes do nothing.
    Other {
        group: bool,
    },
}

impl Kind {
    /// True for shapes that can be drawn.
    pub fn is_surface(self) -> bool {
        matches!(
            self,
            Kind::Sphere
                | Kind::Cube
                | Kind::Cone
                | Kind::Cylinder
                | Kind::IndexedFaceSet
                | Kind::FaceSet
                | Kind::TriangleStripSet
                | Kind::IndexedTriangleStripSet
                | Kind::QuadMesh
                | Kind::NurbsSurface
                | Kind::IndexedNurbsSurface
                | Kind::Text3
                | Kind::AsciiText
                | Kind::LineSet
                | Kind::IndexedLineSet
                | Kind::PointSet
        )
    }
}

fn by_name(name: &str) -> Option<Kind> {
    Some(match name {
        "Separator" => Kind::Separator,
        "TransformSeparator" => Kind::TransformSeparator,
        "Group" | "File" => Kind::Group,
        "Switch" => Kind::Switch,
        "Array" => Kind::Array,
        "MultipleCopy" => Kind::MultipleCopy,
        "LOD" | "LevelOfDetail" => Kind::Lod,
        "WWWInline" => Kind::WwwInline,
        "Transform" => Kind::Transform,
        "Translation" => Kind::Translation,
        "Rotation" => Kind::Rotation,
        "RotationXYZ" => Kind::RotationXyz,
        "Scale" => Kind::Scale,
        "MatrixTransform" => Kind::MatrixTransform,
        "ResetTransform" => Kind::ResetTransform,
        "Units" => Kind::Units,
        "Material" => Kind::Material,
        "BaseColor" => Kind::BaseColor,
        "PackedColor" => Kind::PackedColor,
        "MaterialBinding" => Kind::MaterialBinding,
        "NormalBinding" => Kind::NormalBinding,
        "Coordinate3" => Kind::Coordinate3,
        "Coordinate4" => Kind::Coordinate4,
        "Normal" => Kind::Normal,
        "VertexProperty" => Kind::VertexProperty,
        "ShapeHints" => Kind::ShapeHints,
        "LightModel" => Kind::LightModel,
        "DrawStyle" => Kind::DrawStyle,
        "Environment" => Kind::Environment,
        "Texture2" => Kind::Texture,
        "TextureCoordinate2" => Kind::TextureCoordinate2,
        "TextureCoordinateBinding" => Kind::TextureCoordinateBinding,
        "TextureCoordinatePlane" => Kind::TextureCoordinatePlane,
        "TextureCoordinateEnvironment" => Kind::TextureCoordinateEnvironment,
        "TextureCoordinateDefault" => Kind::TextureCoordinateDefault,
        "Texture2Transform" => Kind::Texture2Transform,
        "Sphere" => Kind::Sphere,
        "Cube" => Kind::Cube,
        "Cone" => Kind::Cone,
        "Cylinder" => Kind::Cylinder,
        "IndexedFaceSet" => Kind::IndexedFaceSet,
        "FaceSet" => Kind::FaceSet,
        "TriangleStripSet" => Kind::TriangleStripSet,
        "IndexedTriangleStripSet" => Kind::IndexedTriangleStripSet,
        "QuadMesh" => Kind::QuadMesh,
        "NurbsSurface" => Kind::NurbsSurface,
        "IndexedNurbsSurface" => Kind::IndexedNurbsSurface,
        "Text3" => Kind::Text3,
        "AsciiText" => Kind::AsciiText,
        "Text2" => Kind::Text2,
        "Font" => Kind::Font,
        "ProfileCoordinate2" | "ProfileCoordinate3" => Kind::ProfileCoordinate,
        "LinearProfile" | "NurbsProfile" => Kind::Profile,
        "LineSet" => Kind::LineSet,
        "IndexedLineSet" => Kind::IndexedLineSet,
        "PointSet" => Kind::PointSet,
        "NurbsCurve" | "IndexedNurbsCurve" | "MarkerSet" | "IndexedMarkerSet" => Kind::NonSurface,
        "DirectionalLight" => Kind::DirectionalLight,
        "PointLight" => Kind::PointLight,
        "SpotLight" => Kind::SpotLight,
        "PerspectiveCamera" | "OrthographicCamera" => Kind::Camera,
        "ShapeKit" => Kind::ShapeKit,
        "SeparatorKit" => Kind::SeparatorKit,
        "WrapperKit" => Kind::WrapperKit,
        "SceneKit" => Kind::SceneKit,
        "LightKit" => Kind::LightKit,
        "CameraKit" => Kind::CameraKit,
        "AppearanceKit" => Kind::AppearanceKit,
        "NodeKitListPart" => Kind::NodeKitListPart,
        _ => return None,
    })
}

/// What a node id stands for.
pub(crate) enum Resolved<'a> {
    Node(View<'a>, Kind),
    /// An extension node drawn as its `alternateRep`.
    AlternateRep(NodeId),
    /// An extension node with neither `alternateRep` nor a known `isA` class (or a bad id).
    Nothing,
}

/// The class name of ivray's own extension node (see [`Kind::RayMaterial`]).
pub(crate) const RAY_MATERIAL: &str = "RayMaterial";

/// Resolves a node to its class and kind (spec §2.9 for extension nodes).
pub(crate) fn resolve(doc: &Document, id: NodeId) -> Resolved<'_> {
    let Some(node) = doc.nodes.get(id.index()) else {
        return Resolved::Nothing;
    };
    let class = match schema::class(&node.class) {
        Some(c) => c,
        // Recognised by name before alternateRep and isA: ivray knows what it means, and its
        // fields are read from the node itself (there is no schema class for defaults).
        None if node.class == RAY_MATERIAL => {
            return Resolved::Node(
                View {
                    id,
                    node,
                    class: RAY_MATERIAL,
                },
                Kind::RayMaterial,
            );
        }
        None => {
            if let Some(Value::Node(Some(alt))) = node.value("alternateRep") {
                return Resolved::AlternateRep(*alt);
            }
            let is_a = match node.value("isA") {
                Some(Value::MString(names)) => names
                    .iter()
                    .find_map(|n| n.as_str().and_then(schema::class)),
                _ => None,
            };
            match is_a {
                Some(c) => c,
                None => return Resolved::Nothing,
            }
        }
    };
    let mut kind = None;
    let mut cur = Some(class);
    while let Some(c) = cur {
        if let Some(k) = by_name(&c.name) {
            kind = Some(k);
            break;
        }
        cur = c.parent.as_deref().and_then(schema::class);
    }
    let kind = kind.unwrap_or(Kind::Other {
        group: class.is_group,
    });
    Resolved::Node(
        View {
            id,
            node,
            class: class.name.as_str(),
        },
        kind,
    )
}

/// Part order of SeparatorKit's topSeparator (spec §4.2.8).
pub(crate) const SEPARATOR_KIT_PARTS: &[&str] = &[
    "pickStyle",
    "appearance",
    "units",
    "transform",
    "texture2Transform",
    "childList",
];

/// Part order of ShapeKit's topSeparator, before its shapeSeparator { shape }.
pub(crate) const SHAPE_KIT_PARTS: &[&str] = &[
    "pickStyle",
    "appearance",
    "units",
    "transform",
    "texture2Transform",
    "materialBinding",
    "normalBinding",
    "textureCoordinateBinding",
    "shapeHints",
    "coordinate3",
    "coordinate4",
    "normal",
    "textureCoordinate2",
    "profileCoordinate2",
    "profileCoordinate3",
    "profileList",
    "childList",
    "textureCoordinateFunction",
    "localTransform",
];

/// WrapperKit: SeparatorKit's parts, then localTransform and contents.
pub(crate) const WRAPPER_KIT_PARTS: &[&str] = &[
    "pickStyle",
    "appearance",
    "units",
    "transform",
    "texture2Transform",
    "childList",
    "localTransform",
    "contents",
];

pub(crate) const SCENE_KIT_PARTS: &[&str] = &["cameraList", "lightList", "childList"];

/// AppearanceKit parts, traversed like a Group (they set state for the kit around them).
pub(crate) const APPEARANCE_KIT_PARTS: &[&str] = &[
    "lightModel",
    "environment",
    "drawStyle",
    "material",
    "complexity",
    "texture2",
    "font",
];

/// LightKit and CameraKit: a TransformSeparator over these parts.
pub(crate) const LIGHT_KIT_PARTS: &[&str] = &["transform", "light", "icon"];
pub(crate) const CAMERA_KIT_PARTS: &[&str] = &["transform", "camera"];

/// The nodes a kit traverses, in order, for kits without a shape part.
pub(crate) fn kit_parts(kind: Kind) -> &'static [&'static str] {
    match kind {
        Kind::ShapeKit => SHAPE_KIT_PARTS,
        Kind::SeparatorKit => SEPARATOR_KIT_PARTS,
        Kind::WrapperKit => WRAPPER_KIT_PARTS,
        Kind::SceneKit => SCENE_KIT_PARTS,
        Kind::AppearanceKit => APPEARANCE_KIT_PARTS,
        Kind::LightKit => LIGHT_KIT_PARTS,
        Kind::CameraKit => CAMERA_KIT_PARTS,
        _ => &[],
    }
}

/// The children of a NodeKitListPart: its container node, or (if it has none) its own
/// children.
pub(crate) fn list_part_children(v: &View) -> Vec<NodeId> {
    match v.node("containerNode") {
        Some(c) => vec![c],
        None => v.node.children.clone(),
    }
}

/// Whether a ShapeKit draws its default Cube: the `shape` part was never written.
pub(crate) fn kit_default_cube(v: &View) -> bool {
    v.written("shape").is_none()
}

/// The shape part of a ShapeKit, when set.
pub(crate) fn kit_shape(v: &View) -> Option<NodeId> {
    match v.written("shape").map(|f| &f.value) {
        Some(Value::Node(n)) => *n,
        _ => None,
    }
}

/// What becomes of a node whose class only Coin has (`coin-node-fields.json`; SGI's classes
/// are drawn or skipped by their kind alone). Coin-only nodes are kept in the document, so
/// `ivray cat` writes them back, and the lowering skips what it cannot draw.
enum CoinOnly {
    /// Drawn as its SGI ancestor draws, as Coin draws it (Selection is a Separator).
    Same,
    /// Drawn as its SGI ancestor; the rest of what Coin does with it is not.
    Partly(&'static str),
    /// Coin draws something for it that ivray does not.
    NotDrawn(&'static str),
    /// Nothing a still image shows (sound, sensors, caching hints).
    NoEffect,
}

fn coin_only(name: &str) -> CoinOnly {
    use CoinOnly::*;
    const NO_EFFECT: &[&str] = &[
        "CacheHint",
        "Listener",
        "TextureScalePolicy",
        "ShadowStyle",
        "ShadowCulling",
        "VertexAttribute",
        "VertexAttributeBinding",
        "VRMLAudioClip",
        "VRMLSound",
        "VRMLScript",
        "VRMLWorldInfo",
        "VRMLNavigationInfo",
    ];
    match name {
        "Selection" | "ExtSelection" => Same,
        "ShadowGroup" => Partly("drawn as a Separator; its shadow settings are not used"),
        "ShadowDirectionalLight" | "ShadowSpotLight" => {
            Partly("used as a plain light; its shadow settings are not used")
        }
        "GeoSeparator" => Partly("drawn as a Separator; its geographic origin is not applied"),
        "ReversePerspectiveCamera" => Partly("used as a PerspectiveCamera"),
        "PolygonOffset" => NotDrawn("a GL depth offset"),
        "TransparencyType" => NotDrawn("a GL transparency mode; ivray blends its own way"),
        "AlphaTest" | "DepthBuffer" => NotDrawn("a GL fragment test"),
        "Image" => NotDrawn("a screen-aligned image"),
        "IndexedPointSet" => NotDrawn("points"),
        "AntiSquish" | "SurroundScale" => NotDrawn("a view-dependent transform"),
        "FrustumCamera" => NotDrawn("a camera ivray does not use"),
        "ClipPlaneManip" => NotDrawn("a clip plane and its dragger"),
        n if NO_EFFECT.contains(&n) || n.starts_with("VRML") && n.contains("Sensor") => NoEffect,
        n if n.starts_with("VRML") && n.ends_with("Interpolator") => NoEffect,
        n if n.ends_with("Manip") => {
            Partly("its transform or light is applied; the dragger Coin draws with it is not")
        }
        n if n.ends_with("Dragger") || n.ends_with("Kit") => NotDrawn("dragger or kit geometry"),
        n if n.starts_with("VRML") => NotDrawn("a VRML97 node"),
        n if n.contains("Shader") => NotDrawn("a shader"),
        n if n.contains("Texture") || n.starts_with("BumpMap") => {
            NotDrawn("a texture feature other than Texture2's")
        }
        n if n.starts_with("Geo") => NotDrawn("geographic coordinates"),
        _ => NotDrawn("a Coin feature ivray does not have"),
    }
}

/// The warning for a node of class `class` reached with `kind`, when the class is one that
/// only Coin has and ivray does not draw it as Coin would. The message names the class only,
/// so the lowering's de-duplicated warnings say it once per class. Line, point and marker
/// classes are left to their own warning.
pub(crate) fn coin_note(class: &str, kind: Kind) -> Option<String> {
    if !schema::class(class)?.coin_only || kind == Kind::NonSurface {
        return None;
    }
    Some(match coin_only(class) {
        CoinOnly::Same => return None,
        CoinOnly::Partly(how) => format!("{class} (a Coin node) {how}"),
        CoinOnly::NotDrawn(why) => format!("{class} (a Coin node) skipped: not drawn ({why})"),
        CoinOnly::NoEffect => {
            format!("{class} (a Coin node) skipped: it has no effect on a still image")
        }
    })
}
