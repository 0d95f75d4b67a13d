//! Typed access to a node's fields: the value written in the file, else the class default from
//! the schema table, else a fallback given by the caller.
//!
//! A [`inventor::Node`] stores only the fields that were written; everything else is at its
//! default. Values of the wrong type (an extension node declaring `radius` as `MFFloat`) are
//! treated as absent rather than trusted.

use inventor::schema::{self, FieldSpec};
use inventor::{Field, Node, NodeId, Value};

/// One node as the traversal sees it: its id, its data and the class whose semantics apply.
#[derive(Clone, Copy)]
pub(crate) struct View<'a> {
    pub id: NodeId,
    pub node: &'a Node,
    /// The built-in class used for defaults and behaviour: the node's own class, or for an
    /// extension node the first class of its `isA` list that exists (spec §2.9).
    pub class: &'static str,
}

impl<'a> View<'a> {
    fn spec(&self, name: &str) -> Option<&'static FieldSpec> {
        schema::class(self.class)?.field(name)
    }

    /// The field as written, if it was.
    pub fn written(&self, name: &str) -> Option<&'a Field> {
        self.node.field(name)
    }

    /// True when the field carries the ignore flag `~`.
    pub fn ignored(&self, name: &str) -> bool {
        self.written(name).is_some_and(|f| f.ignored)
    }

    /// The field's value (written or default), ignore flag or not: what shapes read.
    pub fn value(&self, name: &str) -> Option<&'a Value> {
        match self.written(name) {
            Some(f) => Some(&f.value),
            None => self.spec(name).map(|s| s.default_value()),
        }
    }

    /// The value a property node applies to the state: `None` when the field is ignored.
    pub fn prop(&self, name: &str) -> Option<&'a Value> {
        if self.ignored(name) {
            None
        } else {
            self.value(name)
        }
    }

    pub fn f32_or(&self, name: &str, fallback: f32) -> f32 {
        as_f32(self.value(name)).unwrap_or(fallback)
    }

    pub fn i32_or(&self, name: &str, fallback: i32) -> i32 {
        as_i32(self.value(name)).unwrap_or(fallback)
    }

    pub fn bool_or(&self, name: &str, fallback: bool) -> bool {
        match self.value(name) {
            Some(Value::Bool(b)) => *b,
            _ => fallback,
        }
    }

    pub fn vec3_or(&self, name: &str, fallback: [f32; 3]) -> [f32; 3] {
        as_vec3(self.value(name)).unwrap_or(fallback)
    }

    pub fn rotation_or(&self, name: &str, fallback: [f32; 4]) -> [f32; 4] {
        match self.value(name) {
            Some(Value::Rotation(r)) => *r,
            _ => fallback,
        }
    }

    /// The name of an enum value (written or default), mapping a binary number back to its
    /// name through the schema.
    pub fn enum_name(&self, name: &str) -> Option<&'a str> {
        self.enum_of(self.value(name), name)
    }

    /// Like [`View::enum_name`] but `None` when the field is ignored.
    pub fn enum_prop(&self, name: &str) -> Option<&'a str> {
        self.enum_of(self.prop(name), name)
    }

    fn enum_of(&self, v: Option<&'a Value>, name: &str) -> Option<&'a str> {
        match v? {
            Value::Enum(s) => Some(s.as_str()),
            Value::Int32(n) => {
                let spec = self.spec(name)?;
                spec.enums
                    .iter()
                    .find(|(_, num)| num == n)
                    .map(|(s, _)| s.as_str())
            }
            _ => None,
        }
    }

    /// A bitmask as its number: names ORed through the schema's values.
    pub fn bitmask(&self, name: &str) -> Option<u32> {
        match self.value(name)? {
            Value::BitMask(names) => {
                let spec = self.spec(name)?;
                let mut bits = 0u32;
                for n in names {
                    bits |= spec.enum_value(n)? as u32;
                }
                Some(bits)
            }
            Value::Enum(n) => self.spec(name)?.enum_value(n).map(|b| b as u32),
            Value::Int32(n) => Some(*n as u32),
            Value::UInt32(n) => Some(*n),
            _ => None,
        }
    }

    pub fn mvec3(&self, name: &str) -> &'a [[f32; 3]] {
        as_mvec3(self.value(name))
    }

    pub fn mvec4(&self, name: &str) -> &'a [[f32; 4]] {
        match self.value(name) {
            Some(Value::MVec4(v)) => v,
            _ => &[],
        }
    }

    pub fn mfloat(&self, name: &str) -> &'a [f32] {
        as_mfloat(self.value(name))
    }

    pub fn mint(&self, name: &str) -> &'a [i32] {
        match self.value(name) {
            Some(Value::MInt32(v)) => v,
            _ => &[],
        }
    }

    pub fn muint(&self, name: &str) -> &'a [u32] {
        as_muint(self.value(name))
    }

    pub fn mmatrix(&self, name: &str) -> &'a [[f32; 16]] {
        match self.value(name) {
            Some(Value::MMatrix(v)) => v,
            _ => &[],
        }
    }

    /// An `SFNode` field's node, if set.
    pub fn node(&self, name: &str) -> Option<NodeId> {
        match self.value(name)? {
            Value::Node(n) => *n,
            _ => None,
        }
    }

    /// True when the node's class or an ancestor is `ancestor`.
    pub fn is_a(&self, ancestor: &str) -> bool {
        schema::class(self.class).is_some_and(|c| c.is_a(ancestor))
    }
}

pub(crate) fn as_f32(v: Option<&Value>) -> Option<f32> {
    match v? {
        Value::Float(f) => Some(*f),
        Value::Int32(i) => Some(*i as f32),
        Value::UInt32(i) => Some(*i as f32),
        _ => None,
    }
}

pub(crate) fn as_i32(v: Option<&Value>) -> Option<i32> {
    match v? {
        Value::Int32(i) => Some(*i),
        Value::UInt32(i) => i32::try_from(*i).ok(),
        _ => None,
    }
}

pub(crate) fn as_vec3(v: Option<&Value>) -> Option<[f32; 3]> {
    match v? {
        Value::Vec3(x) | Value::Color(x) => Some(*x),
        _ => None,
    }
}

pub(crate) fn as_mvec3(v: Option<&Value>) -> &[[f32; 3]] {
    match v {
        Some(Value::MVec3(x)) | Some(Value::MColor(x)) => x,
        _ => &[],
    }
}

pub(crate) fn as_mfloat(v: Option<&Value>) -> &[f32] {
    match v {
        Some(Value::MFloat(x)) => x,
        _ => &[],
    }
}

pub(crate) fn as_muint(v: Option<&Value>) -> &[u32] {
    match v {
        Some(Value::MUInt32(x)) => x,
        _ => &[],
    }
}
