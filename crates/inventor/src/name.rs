//! [`Name`]: the text of node class names, field names and enum or bitmask value names.

use std::borrow::Borrow;
use std::fmt;
use std::hash::{Hash, Hasher};
use std::ops::Deref;

/// A class, field or enum value name.
///
/// Reading a scene makes one name per node, per field and per enum value. Names that the class
/// table ([`crate::schema`], decoded once for the whole program) knows borrow its text, so
/// reading them allocates nothing; only names it does not know (extension classes and their
/// fields, names made by a program) own a copy. Which of the two a name is never shows:
/// names compare, hash, order and print as their text.
///
/// ```
/// use inventor::Name;
/// let a = Name::from_static("Cube");
/// let b = Name::from(String::from("Cube"));
/// assert_eq!(a, b);
/// assert_eq!(a, "Cube");
/// assert_eq!(b.as_str(), "Cube");
/// assert!(a.is_static() && !b.is_static());
/// ```
#[derive(Clone)]
pub struct Name(Repr);

#[derive(Clone)]
enum Repr {
    Static(&'static str),
    Owned(Box<str>),
}

impl Name {
    /// A name that borrows `text` (no allocation).
    pub const fn from_static(text: &'static str) -> Name {
        Name(Repr::Static(text))
    }

    /// The name's text.
    pub fn as_str(&self) -> &str {
        match &self.0 {
            Repr::Static(s) => s,
            Repr::Owned(s) => s,
        }
    }

    /// True when the name borrows static text rather than owning a copy (for tests and
    /// memory accounting; it does not change how the name behaves).
    pub fn is_static(&self) -> bool {
        matches!(self.0, Repr::Static(_))
    }

    /// Heap bytes the name owns: 0 for a static name, the text's length for an owned one.
    pub fn heap_size(&self) -> usize {
        match &self.0 {
            Repr::Static(_) => 0,
            Repr::Owned(s) => s.len(),
        }
    }
}

impl Default for Name {
    /// The empty name.
    fn default() -> Name {
        Name::from_static("")
    }
}

impl Deref for Name {
    type Target = str;
    fn deref(&self) -> &str {
        self.as_str()
    }
}

impl AsRef<str> for Name {
    fn as_ref(&self) -> &str {
        self.as_str()
    }
}

impl AsRef<[u8]> for Name {
    fn as_ref(&self) -> &[u8] {
        self.as_str().as_bytes()
    }
}

impl Borrow<str> for Name {
    fn borrow(&self) -> &str {
        self.as_str()
    }
}

impl From<&str> for Name {
    /// An owned copy of `text` (use [`Name::from_static`] to borrow static text).
    fn from(text: &str) -> Name {
        Name(Repr::Owned(text.into()))
    }
}

impl From<String> for Name {
    fn from(text: String) -> Name {
        Name(Repr::Owned(text.into_boxed_str()))
    }
}

impl From<Box<str>> for Name {
    fn from(text: Box<str>) -> Name {
        Name(Repr::Owned(text))
    }
}

impl From<Name> for String {
    fn from(name: Name) -> String {
        match name.0 {
            Repr::Static(s) => s.to_string(),
            Repr::Owned(s) => s.into_string(),
        }
    }
}

impl PartialEq for Name {
    fn eq(&self, other: &Name) -> bool {
        self.as_str() == other.as_str()
    }
}

impl Eq for Name {}

impl PartialEq<str> for Name {
    fn eq(&self, other: &str) -> bool {
        self.as_str() == other
    }
}

impl PartialEq<&str> for Name {
    fn eq(&self, other: &&str) -> bool {
        self.as_str() == *other
    }
}

impl PartialEq<String> for Name {
    fn eq(&self, other: &String) -> bool {
        self.as_str() == other.as_str()
    }
}

impl PartialEq<Name> for str {
    fn eq(&self, other: &Name) -> bool {
        self == other.as_str()
    }
}

impl PartialEq<Name> for &str {
    fn eq(&self, other: &Name) -> bool {
        *self == other.as_str()
    }
}

impl PartialEq<Name> for String {
    fn eq(&self, other: &Name) -> bool {
        self.as_str() == other.as_str()
    }
}

impl Hash for Name {
    fn hash<H: Hasher>(&self, state: &mut H) {
        self.as_str().hash(state);
    }
}

impl PartialOrd for Name {
    fn partial_cmp(&self, other: &Name) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Name {
    fn cmp(&self, other: &Name) -> std::cmp::Ordering {
        self.as_str().cmp(other.as_str())
    }
}

impl fmt::Display for Name {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(self.as_str(), f)
    }
}

impl fmt::Debug for Name {
    /// As the text's `Debug` (quoted), like a `String`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Debug::fmt(self.as_str(), f)
    }
}

#[cfg(test)]
mod tests {
    use super::Name;
    use std::collections::HashMap;

    #[test]
    fn static_and_owned_names_are_the_same_name() {
        let a = Name::from_static("Separator");
        let b: Name = "Separator".into();
        let c: Name = String::from("Separator").into();
        assert!(a.is_static() && !b.is_static() && !c.is_static());
        assert_eq!(a, b);
        assert_eq!(b, c);
        assert_eq!(a.heap_size(), 0);
        assert_eq!(b.heap_size(), 9);
        assert_eq!(format!("{a} {b:?}"), "Separator \"Separator\"");
        assert_eq!(format!("{a:>10}|"), " Separator|");
        let mut m = HashMap::new();
        m.insert(b.clone(), 1);
        assert_eq!(m.get("Separator"), Some(&1));
        assert_eq!(m.get(&a), Some(&1));
        // Both sides of each comparison, through every impl.
        let owned = String::from("Separator");
        assert_eq!(a, "Separator");
        assert_eq!("Separator", a);
        assert_eq!(*"Separator", a);
        assert_eq!(a, *"Separator");
        assert_eq!(owned, a);
        assert_eq!(a, owned);
        assert_ne!(a, Name::from_static("Group"));
        let (x, y) = (Name::from_static("A"), Name::from("B"));
        assert!(x < y);
        assert_eq!(String::from(c), "Separator");
        assert_eq!(Name::default(), "");
    }
}
