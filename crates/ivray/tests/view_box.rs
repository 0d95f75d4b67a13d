//! The box the viewer frames (`Lowered::view_box`) against Coin3D's SoGetBoundingBoxAction
//! on every SGI sample model: the table in `tests/data/coin-view-boxes.tsv` was made by
//! `tools/coinbbox/make-table.sh` with Debian's libCoin.

use std::path::Path;

const MODELS: &str = "/usr/share/inventor/data/models";

/// Models whose box is known to differ from Coin's, each with the reason. The test checks
/// that they still differ, so an entry goes when the reason does.
const KNOWN: &[(&str, &str)] = &[
    (
        "simple/text.iv",
        "Coin boxes Text2 on screen (through its viewport); ivray gives Text2 no box",
    ),
    (
        "simple/text3.iv",
        "Coin boxes Text3 by advances and font height, 1 deep whatever the profile (z to -2); \
         ivray by the glyph outlines and the profile (z to -1.3)",
    ),
    (
        "toys/jackInTheBox.iv",
        "the ? is Liberation Serif's outline in ivray, Coin's own font's (top 3.4502 vs 3.4506)",
    ),
];

fn coin_table() -> Vec<(String, Option<[f64; 6]>)> {
    let text = include_str!("data/coin-view-boxes.tsv");
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.is_empty())
        .map(|l| {
            let mut cols = l.split('\t');
            let name = cols.next().expect("a name column").to_string();
            let nums: Vec<f64> = cols
                .flat_map(|c| c.split_whitespace())
                .filter_map(|x| x.parse().ok())
                .collect();
            (name, nums.try_into().ok())
        })
        .collect()
}

fn view_box(path: &Path) -> Option<[f64; 6]> {
    let read = inventor::ReadOptions {
        allow_outside_includes: true,
        ..Default::default()
    };
    let doc =
        inventor::read_file(path, &read).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let lowered = ivray::lower(&doc, &ivray::LowerOptions::default())
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let (lo, hi) = lowered.view_box?;
    Some([lo.x, lo.y, lo.z, hi.x, hi.y, hi.z].map(f64::from))
}

/// Largest corner difference relative to the box's diagonal.
fn relative_difference(a: &[f64; 6], b: &[f64; 6]) -> f64 {
    let diag = (0..3)
        .map(|i| (b[i + 3] - b[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    let d = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    d / diag.max(f64::MIN_POSITIVE)
}

#[test]
fn view_boxes_match_coins_bounding_box_action() {
    assert!(
        Path::new(MODELS).is_dir(),
        "{MODELS} is missing: apt-get install -y inventor-data (CI installs it)"
    );
    let table = coin_table();
    assert!(table.len() > 90, "the Coin table has {} rows", table.len());
    let mut failures = Vec::new();
    let mut compared = 0;
    for (name, coin) in &table {
        let Some(coin) = coin else {
            // Coin cannot read it (robots/kitMan.iv: its binary extension node); nothing to
            // compare against.
            continue;
        };
        let ours = view_box(&Path::new(MODELS).join(name));
        let diff = ours.map_or(f64::INFINITY, |o| relative_difference(&o, coin));
        let known = KNOWN.iter().find(|(k, _)| k == name);
        match known {
            Some((_, why)) if diff <= 1e-4 => failures.push(format!(
                "{name} now matches Coin: remove it from KNOWN (\"{why}\")"
            )),
            Some(_) => {}
            None if diff > 1e-4 => failures.push(format!(
                "{name}: ours {ours:?}, Coin's {coin:?} (relative difference {diff:.3e})"
            )),
            None => compared += 1,
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    assert!(compared >= 90, "only {compared} models compared");
}
