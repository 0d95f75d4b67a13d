//! The table of built-in node classes: every class of SGI Inventor 2.1 with its fields in
//! declaration order (inherited fields first), their types, defaults and enum values.
//!
//! The binary format does not describe built-in fields (spec §1.1), so both readers are driven
//! by this table. The data is `node-fields.json`, dumped at run time from SGI `libInventor.so.1`
//! (see the spec's Appendix A), embedded in the library and decoded once.

use crate::value::{FieldType, Value};
use std::collections::HashMap;
use std::sync::OnceLock;

/// One field of a built-in class.
#[derive(Debug)]
pub struct FieldSpec {
    pub name: String,
    pub ty: FieldType,
    /// The default as SGI writes it in ASCII (`"0.8 0.8 0.8"`, `"AUTO"`, `"[  ]"`).
    pub default_text: String,
    /// Enum or bitmask values: name and number, in table order.
    pub enums: Vec<(String, i32)>,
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
    by_name: HashMap<String, usize>,
}

static SCHEMA: OnceLock<Schema> = OnceLock::new();

fn schema() -> &'static Schema {
    SCHEMA.get_or_init(|| {
        let json: serde_json::Value =
            serde_json::from_str(include_str!("node-fields.json")).expect("embedded table is JSON");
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
                        ty: FieldType::from_name(ty_name).expect("known field type"),
                        default_text: f[2].as_str().unwrap_or("").to_string(),
                        enums,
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
            });
        }
        let by_name = classes
            .iter()
            .enumerate()
            .map(|(i, c)| (c.name.clone(), i))
            .collect();
        Schema { classes, by_name }
    })
}

/// The built-in class called `name` (without the `So` prefix), if there is one.
pub fn class(name: &str) -> Option<&'static NodeClass> {
    let s = schema();
    s.by_name.get(name).map(|&i| &s.classes[i])
}

/// Every built-in class, in table order.
pub fn classes() -> &'static [NodeClass] {
    &schema().classes
}
