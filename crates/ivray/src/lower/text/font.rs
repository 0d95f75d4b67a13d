//! The fonts ivray ships and how Inventor font names map onto them.
//!
//! SGI's Inventor names fonts by PostScript name (`Times-Roman`, `Courier-Bold`,
//! `Helvetica-Oblique`; `defaultFont` is Times-Roman). ivray ships the Liberation 2 fonts
//! (SIL Open Font License 1.1, `crates/ivray/fonts/LICENSE-OFL.txt`): Liberation Serif, Sans
//! and Mono are metric-compatible with Times, Helvetica (Arial) and Courier (Courier New), so
//! each of the three PostScript families gets a face whose advance widths match the one SGI
//! named. Regular and bold of each, and Serif Italic; other italics fall back to upright.

use ttf_parser::Face;

/// A font family of the shipped set.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub(crate) enum Family {
    Serif,
    Sans,
    Mono,
}

/// What a Font or FontStyle node asks for, before it is matched to a shipped face.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub(crate) struct FontRequest {
    pub family: Family,
    pub bold: bool,
    pub italic: bool,
}

impl Default for FontRequest {
    fn default() -> Self {
        FontRequest {
            family: Family::Serif,
            bold: false,
            italic: false,
        }
    }
}

/// One embedded face: family, bold, italic, the file's bytes and its name for messages.
struct Shipped {
    family: Family,
    bold: bool,
    italic: bool,
    name: &'static str,
    data: &'static [u8],
}

const SHIPPED: [Shipped; 7] = [
    Shipped {
        family: Family::Serif,
        bold: false,
        italic: false,
        name: "Liberation Serif",
        data: include_bytes!("../../../fonts/LiberationSerif-Regular.ttf"),
    },
    Shipped {
        family: Family::Serif,
        bold: true,
        italic: false,
        name: "Liberation Serif Bold",
        data: include_bytes!("../../../fonts/LiberationSerif-Bold.ttf"),
    },
    Shipped {
        family: Family::Serif,
        bold: false,
        italic: true,
        name: "Liberation Serif Italic",
        data: include_bytes!("../../../fonts/LiberationSerif-Italic.ttf"),
    },
    Shipped {
        family: Family::Sans,
        bold: false,
        italic: false,
        name: "Liberation Sans",
        data: include_bytes!("../../../fonts/LiberationSans-Regular.ttf"),
    },
    Shipped {
        family: Family::Sans,
        bold: true,
        italic: false,
        name: "Liberation Sans Bold",
        data: include_bytes!("../../../fonts/LiberationSans-Bold.ttf"),
    },
    Shipped {
        family: Family::Mono,
        bold: false,
        italic: false,
        name: "Liberation Mono",
        data: include_bytes!("../../../fonts/LiberationMono-Regular.ttf"),
    },
    Shipped {
        family: Family::Mono,
        bold: true,
        italic: false,
        name: "Liberation Mono Bold",
        data: include_bytes!("../../../fonts/LiberationMono-Bold.ttf"),
    },
];

/// Index of a shipped face (into the cache's table of parsed faces).
pub(crate) type FaceId = u8;

/// Number of shipped faces.
pub(crate) const FACES: usize = SHIPPED.len();

/// Parses shipped face `id`. The files are part of the binary and known good, but a parse
/// failure is still an answer (`None`), not a panic.
pub(crate) fn parse(id: FaceId) -> Option<Face<'static>> {
    Face::parse(SHIPPED.get(id as usize)?.data, 0).ok()
}

/// The shipped face's name, for messages.
pub(crate) fn face_name(id: FaceId) -> &'static str {
    SHIPPED.get(id as usize).map_or("?", |s| s.name)
}

/// The face used for a request, and a note when the request could not be met exactly (an
/// italic the set does not have): the same face is then upright.
pub(crate) fn choose(req: FontRequest) -> (FaceId, Option<String>) {
    let find = |bold: bool, italic: bool| {
        SHIPPED
            .iter()
            .position(|s| s.family == req.family && s.bold == bold && s.italic == italic)
    };
    if let Some(i) = find(req.bold, req.italic) {
        return (i as FaceId, None);
    }
    // Only the italic can be missing: every family has regular and bold.
    let i = find(req.bold, false).unwrap_or(0);
    let note = format!(
        "no italic of {} is shipped: text asking for one is drawn upright",
        face_name(i as FaceId)
    );
    (i as FaceId, Some(note))
}

/// Reads a PostScript-style font name (`Times-Roman`, `Courier-Bold`, `Helvetica-Oblique`,
/// Coin's `Arial:Bold Italic`) into a request; the second value is `false` when the family
/// was not recognised (the serif family is used then).
pub(crate) fn from_name(name: &str) -> (FontRequest, bool) {
    let n = name.to_ascii_lowercase();
    let has = |words: &[&str]| words.iter().any(|w| n.contains(w));
    // "sans" before "serif": "sans-serif" is a sans.
    let (family, known) = if has(&["courier", "mono", "typewriter", "fixed", "console"]) {
        (Family::Mono, true)
    } else if has(&["helvetica", "arial", "sans", "gothic", "swiss"]) {
        (Family::Sans, true)
    } else if n.is_empty() || has(&["times", "serif", "roman", "utopia", "defaultfont"]) {
        (Family::Serif, true)
    } else {
        (Family::Serif, false)
    };
    let req = FontRequest {
        family,
        bold: has(&["bold", "black", "heavy", "demi"]),
        italic: has(&["italic", "oblique"]),
    };
    (req, known)
}

/// FontStyle's `family` enum and `style` bitmask (BOLD = 1, ITALIC = 2).
pub(crate) fn from_style(family: &str, style: u32) -> FontRequest {
    FontRequest {
        family: match family {
            "SANS" => Family::Sans,
            "TYPEWRITER" => Family::Mono,
            _ => Family::Serif,
        },
        bold: style & 1 != 0,
        italic: style & 2 != 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn postscript_names_map_to_families_and_styles() {
        let f = |n: &str| from_name(n);
        assert_eq!(f("Times-Roman"), (FontRequest::default(), true));
        assert_eq!(f("defaultFont"), (FontRequest::default(), true));
        assert_eq!(
            f("Courier-Bold").0,
            FontRequest {
                family: Family::Mono,
                bold: true,
                italic: false
            }
        );
        assert_eq!(
            f("Helvetica-Oblique").0,
            FontRequest {
                family: Family::Sans,
                bold: false,
                italic: true
            }
        );
        assert_eq!(f("sans-serif").0.family, Family::Sans);
        assert_eq!(f("Zapf-Chancery"), (FontRequest::default(), false));
    }

    #[test]
    fn every_shipped_face_parses_and_missing_italics_fall_back() {
        for id in 0..FACES as FaceId {
            let face = parse(id).expect("a shipped font must parse");
            assert_eq!(face.units_per_em(), 2048, "{}", face_name(id));
        }
        let (id, note) = choose(FontRequest {
            family: Family::Mono,
            bold: true,
            italic: true,
        });
        assert_eq!(face_name(id), "Liberation Mono Bold");
        assert!(note.is_some());
        let (id, note) = choose(FontRequest {
            family: Family::Serif,
            bold: false,
            italic: true,
        });
        assert_eq!((face_name(id), note), ("Liberation Serif Italic", None));
    }
}
