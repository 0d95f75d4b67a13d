//! The table of built-in node classes: every class of SGI Inventor 2.1 and of Coin 4.0 with
//! its fields in declaration order (inherited fields first), their types, defaults and enum
//! values.
//!
//! The binary format does not describe built-in fields (spec §1.1), so both readers are driven
//! by this table. It is two dumps embedded in the library and decoded once:
//! `node-fields.json`, dumped at run time from SGI `libInventor.so.1` (the spec's Appendix A),
//! and `coin-node-fields.json`, Coin 4.0's table dumped the same way from libCoin (with the
//! node-valued defaults of nodekit parts, dragger geometry that no reader needs, cut to `NULL`).
//!
//! SGI's table is the oracle: a class SGI knows keeps SGI's parent, field order, defaults and
//! enum numbers, and gains only what Coin adds to it: fields SGI lacks (appended, e.g.
//! `VertexProperty.texCoord3`) and enum names SGI lacks (e.g. `PickStyle.style SHAPE_ON_TOP`).
//! Where the two disagree on a value SGI also has (Coin maps `MaterialBinding DEFAULT` to 2,
//! SGI to 0; Coin lists Cone's default `parts` as `(SIDES | BOTTOM)`, SGI as `ALL`), SGI's
//! stands. Classes only Coin has come in whole, marked [`NodeClass::coin_only`].

use crate::value::{FieldType, Value};
use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};
use std::sync::OnceLock;

/// One field of a built-in class.
#[derive(Debug)]
pub struct FieldSpec {
    pub name: String,
    pub ty: FieldType,
    /// The default as SGI writes it in ASCII (`"0.8 0.8 0.8"`, `"AUTO"`, `"[  ]"`).
    pub default_text: String,
    /// Enum or bitmask values: name and number, in table order (SGI's first, then Coin's
    /// additions).
    pub enums: Vec<(String, i32)>,
    /// A field that only Coin has (of a Coin-only class, or added by Coin to an SGI class).
    pub coin_only: bool,
    default: OnceLock<Value>,
}

impl FieldSpec {
    /// The default value. Node-valued defaults (nodekit parts) are `NULL` here: kits build
    /// their default parts on demand, and no reader needs them.
    pub fn default_value(&self) -> &Value {
        self.default.get_or_init(|| {
            if matches!(
                self.ty.single(),
                FieldType::SFNode | FieldType::SFPath | FieldType::SFEngine
            ) {
                return Value::zero(self.ty);
            }
            crate::ascii::parse_value_text(self.ty, &self.default_text, &self.enums)
                .unwrap_or_else(|e| panic!("built-in default of {} does not parse: {e}", self.name))
        })
    }

    /// The number of an enum or bitmask value name.
    pub fn enum_value(&self, name: &str) -> Option<i32> {
        self.enums.iter().find(|(n, _)| n == name).map(|&(_, v)| v)
    }

    /// The table's own text of the enum or bitmask value name spelled `name`, if it is one.
    pub(crate) fn enum_text(&self, name: &[u8]) -> Option<&str> {
        self.enums
            .iter()
            .find(|(n, _)| n.as_bytes() == name)
            .map(|(n, _)| n.as_str())
    }
}

/// One built-in node class.
#[derive(Debug)]
pub struct NodeClass {
    pub name: String,
    pub parent: Option<String>,
    pub is_abstract: bool,
    /// SoGroup subclasses: they have children (and in binary a child count).
    pub is_group: bool,
    pub fields: Vec<FieldSpec>,
    /// A class that SGI Inventor 2.1 does not have: SGI's readers reject it.
    pub coin_only: bool,
}

impl NodeClass {
    /// The field called `name`.
    pub fn field(&self, name: &str) -> Option<&FieldSpec> {
        self.fields.iter().find(|f| f.name == name)
    }

    /// True when this class is `ancestor` or derives from it.
    pub fn is_a(&self, ancestor: &str) -> bool {
        let mut cur = Some(self);
        while let Some(c) = cur {
            if c.name == ancestor {
                return true;
            }
            cur = c.parent.as_deref().and_then(class);
        }
        false
    }
}

struct Schema {
    classes: Vec<NodeClass>,
    /// Keyed by the name's bytes, so that the binary reader can look a class up before it
    /// has checked that the bytes are text.
    by_name: HashMap<Box<[u8]>, usize, BuildHasherDefault<NameHasher>>,
}

/// A hasher for short names (FxHash's word-at-a-time multiply-rotate): readers look up a
/// class for every node, and SipHash's flood resistance buys nothing for a fixed key set.
#[derive(Default)]
struct NameHasher(u64);

impl Hasher for NameHasher {
    fn write(&mut self, bytes: &[u8]) {
        let mut chunks = bytes.chunks_exact(8);
        for c in &mut chunks {
            let mut w = [0u8; 8];
            w.copy_from_slice(c);
            self.add(u64::from_le_bytes(w));
        }
        let rest = chunks.remainder();
        if !rest.is_empty() {
            let mut w = [0u8; 8];
            w[..rest.len()].copy_from_slice(rest);
            self.add(u64::from_le_bytes(w));
        }
    }

    fn write_usize(&mut self, n: usize) {
        self.add(n as u64);
    }

    fn finish(&self) -> u64 {
        self.0
    }
}

impl NameHasher {
    fn add(&mut self, w: u64) {
        self.0 = (self.0.rotate_left(5) ^ w).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }
}

static SCHEMA: OnceLock<Schema> = OnceLock::new();

/// Decodes one embedded table (trusted data: a malformed table is a build defect).
fn decode(json: &str, coin_only: bool) -> Vec<NodeClass> {
    let json: serde_json::Value = serde_json::from_str(json).expect("embedded table is JSON");
    let mut classes = Vec::new();
    for (name, entry) in json.as_object().expect("table is an object") {
        let fields = entry["fields"]
            .as_array()
            .expect("fields is a list")
            .iter()
            .map(|f| {
                let f = f.as_array().expect("field is a list");
                let ty_name = f[1].as_str().expect("type name");
                let enums = f
                    .get(3)
                    .and_then(|e| e.as_array())
                    .map(|vals| {
                        vals.iter()
                            .filter_map(|v| {
                                let (n, num) = v.as_str()?.split_once('=')?;
                                Some((n.to_string(), num.parse().ok()?))
                            })
                            .collect()
                    })
                    .unwrap_or_default();
                FieldSpec {
                    name: f[0].as_str().expect("field name").to_string(),
                    ty: FieldType::from_name(ty_name)
                        .unwrap_or_else(|| panic!("unknown field type {ty_name}")),
                    default_text: f[2].as_str().unwrap_or("").to_string(),
                    enums,
                    coin_only,
                    default: OnceLock::new(),
                }
            })
            .collect();
        classes.push(NodeClass {
            name: name.clone(),
            parent: entry["parent"].as_str().map(str::to_string),
            is_abstract: entry["abstract"].as_bool().unwrap_or(false),
            is_group: entry["group"].as_bool().unwrap_or(false),
            fields,
            coin_only,
        });
    }
    classes
}

/// SGI's classes with Coin's additions merged in (see the module documentation), then the
/// classes only Coin has.
fn merge(mut classes: Vec<NodeClass>, coin: Vec<NodeClass>) -> Vec<NodeClass> {
    let sgi: HashMap<String, usize> = classes
        .iter()
        .enumerate()
        .map(|(i, c)| (c.name.clone(), i))
        .collect();
    for class in coin {
        let Some(&i) = sgi.get(&class.name) else {
            classes.push(class);
            continue;
        };
        let known = &mut classes[i];
        for field in class.fields {
            match known.fields.iter_mut().find(|f| f.name == field.name) {
                Some(f) => {
                    for (name, number) in field.enums {
                        if f.enum_value(&name).is_none() {
                            f.enums.push((name, number));
                        }
                    }
                }
                None => known.fields.push(field),
            }
        }
    }
    classes
}

fn schema() -> &'static Schema {
    SCHEMA.get_or_init(|| {
        let classes = merge(
            decode(include_str!("node-fields.json"), false),
            decode(include_str!("coin-node-fields.json"), true),
        );
        let by_name = classes
            .iter()
            .enumerate()
            .map(|(i, c)| (Box::from(c.name.as_bytes()), i))
            .collect();
        Schema { classes, by_name }
    })
}

/// The built-in class called `name` (without the `So` prefix), if there is one.
pub fn class(name: &str) -> Option<&'static NodeClass> {
    class_bytes(name.as_bytes())
}

/// [`class`] by the name's bytes (the binary reader looks up before it checks for text).
pub(crate) fn class_bytes(name: &[u8]) -> Option<&'static NodeClass> {
    let s = schema();
    s.by_name.get(name).and_then(|&i| s.classes.get(i))
}

/// Every built-in class: SGI's in its table's order, then Coin's own in its table's.
pub fn classes() -> &'static [NodeClass] {
    &schema().classes
}
