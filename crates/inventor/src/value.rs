//! Field types and typed field values.
//!
//! Inventor has one SF and one MF class per value kind (`SFFloat`, `MFFloat`, ...). The binary
//! format does not describe built-in fields, so the type always comes from the class table
//! ([`crate::schema`]) or from an extension node's `fields [ ... ]` declaration.

use crate::document::NodeId;
use crate::name::Name;

macro_rules! field_types {
    ($($name:ident),* $(,)?) => {
        /// Every field class of Inventor 2.1 (spec §3.11), and those of Coin's that its node
        /// table uses or that its writers declare for extension nodes.
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
        #[allow(clippy::upper_case_acronyms)]
        pub enum FieldType { $($name),* }

        impl FieldType {
            /// All field types, SF first then MF, in the order of this enum.
            pub const ALL: &'static [FieldType] = &[$(FieldType::$name),*];

            /// The type name as written in files (`"SFFloat"`).
            pub fn name(self) -> &'static str {
                match self { $(FieldType::$name => stringify!($name)),* }
            }

            /// Parses a type name as written in `fields [ ... ]` or a binary description.
            pub fn from_name(name: &str) -> Option<FieldType> {
                match name { $(stringify!($name) => Some(FieldType::$name),)* _ => None }
            }
        }
    };
}

// SGI's field classes, then Coin's additions: those coin-node-fields.json uses (SFVec3d,
// SFVec2s, SFImage3, the int32 vectors...) and their siblings that Coin's writers may declare
// in an extension node's `fields [...]` (SFDouble, SFVec2d/4d, the 3- and 4-short vectors,
// SFColorRGBA).
#[rustfmt::skip]
field_types!(
    SFBitMask, SFBool, SFColor, SFEngine, SFEnum, SFFloat, SFImage, SFInt32, SFLong, SFMatrix,
    SFName, SFNode, SFPath, SFPlane, SFRotation, SFShort, SFString, SFTime, SFTrigger, SFUInt32,
    SFULong, SFUShort, SFVec2f, SFVec3f, SFVec4f, SFColorRGBA, SFDouble, SFImage3, SFVec2d, SFVec3d,
    SFVec4d, SFVec2i32, SFVec3i32, SFVec4i32, SFVec2s, SFVec3s, SFVec4s, MFBitMask, MFBool, MFColor,
    MFEngine, MFEnum, MFFloat, MFInt32, MFLong, MFMatrix, MFName, MFNode, MFPath, MFPlane,
    MFRotation, MFShort, MFString, MFTime, MFUInt32, MFULong, MFUShort, MFVec2f, MFVec3f, MFVec4f,
    MFColorRGBA, MFDouble, MFVec2d, MFVec3d, MFVec4d, MFVec2i32, MFVec3i32, MFVec4i32, MFVec2s,
    MFVec3s, MFVec4s,
);

impl FieldType {
    /// True for the multiple-value (`MF...`) types.
    pub fn is_multi(self) -> bool {
        self.name().starts_with("MF")
    }

    /// The single-value type of an MF type (`MFVec3f` → `SFVec3f`); SF types map to themselves.
    pub fn single(self) -> FieldType {
        if self.is_multi() {
            FieldType::from_name(&format!("SF{}", &self.name()[2..])).expect("every MF has an SF")
        } else {
            self
        }
    }

    /// The multiple-value type of an SF type (`SFVec3f` → `MFVec3f`), if one exists.
    pub fn multi(self) -> Option<FieldType> {
        if self.is_multi() {
            Some(self)
        } else {
            FieldType::from_name(&format!("MF{}", &self.name()[2..]))
        }
    }
}

/// A byte string as stored in a file. Inventor strings are bytes, not text: they are kept
/// exactly, so that a file with a Latin-1 `Info` string is written back unchanged.
#[derive(Clone, Default, PartialEq, Eq, Hash)]
pub struct IvString(pub Vec<u8>);

impl IvString {
    /// The string as UTF-8, if it is valid UTF-8.
    pub fn as_str(&self) -> Option<&str> {
        std::str::from_utf8(&self.0).ok()
    }

    /// The string with invalid UTF-8 sequences replaced by U+FFFD.
    pub fn to_string_lossy(&self) -> String {
        String::from_utf8_lossy(&self.0).into_owned()
    }
}

impl std::fmt::Debug for IvString {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:?}", self.to_string_lossy())
    }
}

impl From<&str> for IvString {
    fn from(s: &str) -> Self {
        IvString(s.as_bytes().to_vec())
    }
}

/// An `SFImage`: `width × height` pixels of `components` bytes (1 = grey, 2 = grey+alpha,
/// 3 = RGB, 4 = RGBA), row by row, first row at the bottom.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    pub components: u32,
    /// `width * height * components` bytes.
    pub pixels: Vec<u8>,
}

/// A Coin `SFImage3`: `width × height × depth` pixels of `components` bytes, slice by slice,
/// each slice row by row (a 3-D texture's data).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Image3 {
    pub width: u32,
    pub height: u32,
    pub depth: u32,
    pub components: u32,
    /// `width * height * depth * components` bytes.
    pub pixels: Vec<u8>,
}

/// A typed field value. Integer-like SF types (`SFInt32`, `SFShort`, `SFLong`, `SFUShort`) share
/// [`Value::Int32`]; the exact type is kept in [`crate::Field::ty`].
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    Bool(bool),
    Int32(i32),
    UInt32(u32),
    Float(f32),
    Time(f64),
    Vec2([f32; 2]),
    Vec3([f32; 3]),
    /// `SFVec4f`, and Coin's `SFColorRGBA` (r g b a).
    Vec4([f32; 4]),
    Color([f32; 3]),
    /// Coin's `SFDouble`.
    Double(f64),
    /// Coin's `SFVec2d`, `SFVec3d`, `SFVec4d`.
    Vec2d([f64; 2]),
    Vec3d([f64; 3]),
    Vec4d([f64; 4]),
    /// Coin's integer vectors: `SFVec2i32`/`SFVec2s` (shorts are narrowed on reading, as
    /// `SFShort` is), and the 3- and 4-element ones.
    Vec2i([i32; 2]),
    Vec3i([i32; 3]),
    Vec4i([i32; 4]),
    /// Coin's `SFImage3`.
    Image3(Image3),
    /// Axis x, y, z and angle in radians, as written (the axis is not normalised here).
    Rotation([f32; 4]),
    /// Normal x, y, z and distance.
    Plane([f32; 4]),
    /// 16 values row by row, as written (Inventor's row-vector layout: translation in row 4).
    Matrix([f32; 16]),
    /// The enum value's name as written, e.g. `PER_VERTEX_INDEXED`.
    Enum(Name),
    /// The names ORed together, in the order written (`( SIDES | TOP )`).
    BitMask(Vec<Name>),
    String(IvString),
    Name(IvString),
    Image(Image),
    /// `SFNode` (and `SFPath`, `SFEngine`): `None` is `NULL`.
    Node(Option<NodeId>),
    Trigger,
    MBool(Vec<bool>),
    MInt32(Vec<i32>),
    MUInt32(Vec<u32>),
    MFloat(Vec<f32>),
    MTime(Vec<f64>),
    MVec2(Vec<[f32; 2]>),
    MVec3(Vec<[f32; 3]>),
    /// `MFVec4f` and Coin's `MFColorRGBA`.
    MVec4(Vec<[f32; 4]>),
    MColor(Vec<[f32; 3]>),
    MDouble(Vec<f64>),
    MVec2d(Vec<[f64; 2]>),
    MVec3d(Vec<[f64; 3]>),
    MVec4d(Vec<[f64; 4]>),
    MVec2i(Vec<[i32; 2]>),
    MVec3i(Vec<[i32; 3]>),
    MVec4i(Vec<[i32; 4]>),
    MRotation(Vec<[f32; 4]>),
    MPlane(Vec<[f32; 4]>),
    MMatrix(Vec<[f32; 16]>),
    MEnum(Vec<Name>),
    MBitMask(Vec<Vec<Name>>),
    MString(Vec<IvString>),
    MName(Vec<IvString>),
    /// `MFNode` (and `MFPath`, `MFEngine`): `None` entries are `NULL`.
    MNode(Vec<Option<NodeId>>),
}

impl Value {
    /// The empty or zero value of a type: what an extension field holds before it is written.
    pub fn zero(ty: FieldType) -> Value {
        use FieldType::*;
        match ty {
            SFBool => Value::Bool(false),
            SFInt32 | SFLong | SFShort | SFUShort => Value::Int32(0),
            SFUInt32 | SFULong => Value::UInt32(0),
            SFFloat => Value::Float(0.0),
            SFTime => Value::Time(0.0),
            SFVec2f => Value::Vec2([0.0; 2]),
            SFVec3f => Value::Vec3([0.0; 3]),
            SFVec4f | SFColorRGBA => Value::Vec4([0.0; 4]),
            SFDouble => Value::Double(0.0),
            SFVec2d => Value::Vec2d([0.0; 2]),
            SFVec3d => Value::Vec3d([0.0; 3]),
            SFVec4d => Value::Vec4d([0.0; 4]),
            SFVec2i32 | SFVec2s => Value::Vec2i([0; 2]),
            SFVec3i32 | SFVec3s => Value::Vec3i([0; 3]),
            SFVec4i32 | SFVec4s => Value::Vec4i([0; 4]),
            SFImage3 => Value::Image3(Image3::default()),
            SFColor => Value::Color([0.0; 3]),
            SFRotation => Value::Rotation([0.0, 0.0, 1.0, 0.0]),
            SFPlane => Value::Plane([0.0, 0.0, 1.0, 0.0]),
            SFMatrix => Value::Matrix(IDENTITY),
            SFEnum => Value::Enum(Name::default()),
            SFBitMask => Value::BitMask(Vec::new()),
            SFString => Value::String(IvString::default()),
            SFName => Value::Name(IvString::default()),
            SFImage => Value::Image(Image::default()),
            SFNode | SFPath | SFEngine => Value::Node(None),
            SFTrigger => Value::Trigger,
            MFBool => Value::MBool(Vec::new()),
            MFInt32 | MFLong | MFShort | MFUShort => Value::MInt32(Vec::new()),
            MFUInt32 | MFULong => Value::MUInt32(Vec::new()),
            MFFloat => Value::MFloat(Vec::new()),
            MFTime => Value::MTime(Vec::new()),
            MFVec2f => Value::MVec2(Vec::new()),
            MFVec3f => Value::MVec3(Vec::new()),
            MFVec4f | MFColorRGBA => Value::MVec4(Vec::new()),
            MFDouble => Value::MDouble(Vec::new()),
            MFVec2d => Value::MVec2d(Vec::new()),
            MFVec3d => Value::MVec3d(Vec::new()),
            MFVec4d => Value::MVec4d(Vec::new()),
            MFVec2i32 | MFVec2s => Value::MVec2i(Vec::new()),
            MFVec3i32 | MFVec3s => Value::MVec3i(Vec::new()),
            MFVec4i32 | MFVec4s => Value::MVec4i(Vec::new()),
            MFColor => Value::MColor(Vec::new()),
            MFRotation => Value::MRotation(Vec::new()),
            MFPlane => Value::MPlane(Vec::new()),
            MFMatrix => Value::MMatrix(Vec::new()),
            MFEnum => Value::MEnum(Vec::new()),
            MFBitMask => Value::MBitMask(Vec::new()),
            MFString => Value::MString(Vec::new()),
            MFName => Value::MName(Vec::new()),
            MFNode | MFPath | MFEngine => Value::MNode(Vec::new()),
        }
    }

    /// Number of values of an MF value (1 for SF values).
    pub fn len(&self) -> usize {
        match self {
            Value::MBool(v) => v.len(),
            Value::MInt32(v) => v.len(),
            Value::MUInt32(v) => v.len(),
            Value::MFloat(v) => v.len(),
            Value::MTime(v) => v.len(),
            Value::MVec2(v) => v.len(),
            Value::MVec3(v) => v.len(),
            Value::MVec4(v) => v.len(),
            Value::MDouble(v) => v.len(),
            Value::MVec2d(v) => v.len(),
            Value::MVec3d(v) => v.len(),
            Value::MVec4d(v) => v.len(),
            Value::MVec2i(v) => v.len(),
            Value::MVec3i(v) => v.len(),
            Value::MVec4i(v) => v.len(),
            Value::MColor(v) => v.len(),
            Value::MRotation(v) => v.len(),
            Value::MPlane(v) => v.len(),
            Value::MMatrix(v) => v.len(),
            Value::MEnum(v) => v.len(),
            Value::MBitMask(v) => v.len(),
            Value::MString(v) => v.len(),
            Value::MName(v) => v.len(),
            Value::MNode(v) => v.len(),
            _ => 1,
        }
    }

    /// True for an MF value with no entries.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// The 4×4 identity, row by row.
pub const IDENTITY: [f32; 16] = [
    1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
];
