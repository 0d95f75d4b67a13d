//! End-to-end tests of `ivray render -s raytrace` through the binary: the shading-model
//! aliases, `--max-depth`, `--min-weight`, `--pixel X,Y` (the ray tree) and `--stats`.
//!
//! Most tests use `examples/raytrace.iv` (a mirror, a glass ball, a glass cube, an opaque cone
//! and a gold sphere) at 32×24 pixels, where pixel 10,10 sees the glass ball.

use std::path::Path;
use std::process::{Command, Output};

mod common;
use common::{ivray, ivray_stdin, stderr, Scratch, BIN};

/// The glass ball's pixel at 32×24: its tree refracts through the ball, meets the ball's back
/// side, and reaches the mirror (a `Cube`) and the floor.
const BALL: &str = "10,10";

fn example() -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/raytrace.iv");
    assert!(path.is_file(), "{} is missing", path.display());
    path.to_str().expect("utf-8 path").to_string()
}

fn ivray_in(dir: &Path, args: &[&str]) -> Output {
    Command::new(BIN)
        .args(args)
        .current_dir(dir)
        .output()
        .expect("run ivray")
}

fn stdout(o: &Output) -> String {
    String::from_utf8(o.stdout.clone()).expect("UTF-8 text on stdout")
}

/// Renders `scene` at 32×24 as a PNG on stdout with the extra arguments.
fn png(scene: &str, extra: &[&str]) -> Vec<u8> {
    let mut args = vec!["render", scene, "-o", "-", "--size", "32x24", "-q"];
    args.extend_from_slice(extra);
    let o = ivray(&args);
    assert!(o.status.success(), "{args:?}: {}", stderr(&o));
    assert_eq!(&o.stdout[..8], b"\x89PNG\r\n\x1a\n", "{args:?}");
    o.stdout
}

/// The ray tree of one pixel (`--pixel`), as printed.
fn tree_text(scene: &str, pixel: &str, extra: &[&str]) -> String {
    let mut args = vec!["render", scene, "-s", "raytrace", "--size", "32x24"];
    args.extend_from_slice(&["--pixel", pixel]);
    args.extend_from_slice(extra);
    let o = ivray(&args);
    assert!(o.status.success(), "{args:?}: {}", stderr(&o));
    stdout(&o)
}

// ---------------------------------------------------------------------------------------
// A reader of the `--pixel` text, so that the tests can check its arithmetic.

fn floats(s: &str) -> Vec<f32> {
    s.split(',')
        .map(|p| {
            p.trim()
                .parse::<f32>()
                .unwrap_or_else(|_| panic!("a number in `{s}`"))
        })
        .collect()
}

/// The `(a, b, c)` after `key` in `line`.
fn triple_after(line: &str, key: &str) -> [f32; 3] {
    let at = line
        .find(key)
        .unwrap_or_else(|| panic!("`{key}` in `{line}`"));
    let rest = &line[at + key.len()..];
    let open = rest.find('(').expect("a `(`");
    let close = rest.find(')').expect("a `)`");
    let v = floats(&rest[open + 1..close]);
    assert_eq!(v.len(), 3, "three numbers in `{line}`");
    [v[0], v[1], v[2]]
}

/// The number after `key` in `line`, up to the next `,`, `;`, `)` or space.
fn number_after(line: &str, key: &str) -> f32 {
    let at = line
        .find(key)
        .unwrap_or_else(|| panic!("`{key}` in `{line}`"));
    let rest = &line[at + key.len()..];
    let end = rest.find([',', ';', ' ', ')']).unwrap_or(rest.len());
    rest[..end]
        .trim()
        .parse()
        .unwrap_or_else(|_| panic!("a number after `{key}` in `{line}`"))
}

#[derive(Debug)]
struct HitInfo {
    class: String,
    front: bool,
    local: [f32; 3],
    /// Shadow transmittance per light, in the printed order.
    shadows: Vec<f32>,
    /// How many of them are lights behind the surface (S = 0 without a shadow ray).
    behind: usize,
    kr: [f32; 3],
    tau: f32,
    eta: f32,
    /// Total internal reflection: the one mirror ray carries k_r + τ.
    tir: bool,
}

#[derive(Debug)]
struct TreeNode {
    kind: String,
    depth: u32,
    weight: [f32; 3],
    hit: Option<HitInfo>,
    returns: [f32; 3],
    children: Vec<TreeNode>,
}

impl TreeNode {
    fn all<'a>(&'a self, out: &mut Vec<&'a TreeNode>) {
        out.push(self);
        for c in &self.children {
            c.all(out);
        }
    }
}

/// One pixel's printed trees: the header's colour, the `rays:` counts and each sample's rays.
#[derive(Debug)]
struct Traced {
    color: [f32; 3],
    counts: [u64; 4],
    samples: Vec<Vec<TreeNode>>,
}

impl Traced {
    fn nodes(&self) -> Vec<&TreeNode> {
        let mut out = Vec::new();
        for s in &self.samples {
            for r in s {
                r.all(&mut out);
            }
        }
        out
    }
}

fn pad(indent: usize) -> String {
    "  ".repeat(indent)
}

fn is_ray_line(line: &str, indent: usize) -> bool {
    line.strip_prefix(&pad(indent))
        .is_some_and(|rest| !rest.starts_with(' ') && rest.contains(" ray, depth "))
}

fn parse_ray(lines: &[&str], i: &mut usize, indent: usize) -> TreeNode {
    let line = lines[*i];
    assert!(
        is_ray_line(line, indent),
        "a ray at indent {indent}: `{line}`"
    );
    let rest = line.trim_start();
    let kind = rest.split(' ').next().expect("the ray's kind").to_string();
    let depth = number_after(line, "depth ") as u32;
    let weight = triple_after(line, "weight ");
    *i += 1;
    let inner = pad(indent + 1);
    let line = lines[*i];
    let body = line
        .strip_prefix(&inner)
        .unwrap_or_else(|| panic!("the ray's body at indent {}: `{line}`", indent + 1));
    if body.starts_with("miss: background") {
        *i += 1;
        return TreeNode {
            kind,
            depth,
            weight,
            hit: None,
            returns: triple_after(line, "background "),
            children: Vec::new(),
        };
    }
    assert!(body.starts_with("hit "), "a hit or a miss: `{line}`");
    let class = body[4..]
        .split(' ')
        .next()
        .expect("the node's class")
        .to_string();
    let front = if body.ends_with("front side") {
        true
    } else {
        assert!(body.ends_with("back side"), "the side: `{line}`");
        false
    };
    *i += 1;
    let local_line = lines[*i];
    assert!(
        local_line.starts_with(&format!("{inner}local (")),
        "{local_line}"
    );
    let local = triple_after(local_line, "local ");
    let shadows: Vec<f32> = local_line
        .match_indices("S=")
        .map(|(at, _)| number_after(&local_line[at..], "S="))
        .collect();
    let behind = local_line.matches("(behind the surface)").count();
    *i += 1;
    let k_line = lines[*i];
    assert!(k_line.starts_with(&format!("{inner}k_r (")), "{k_line}");
    let kr = triple_after(k_line, "k_r ");
    let tau = number_after(k_line, "τ ");
    let eta = number_after(k_line, "η ");
    let tir = k_line.ends_with("total internal reflection");
    *i += 1;
    let mut children = Vec::new();
    while is_ray_line(lines[*i], indent + 1) {
        children.push(parse_ray(lines, i, indent + 1));
    }
    let ret_line = lines[*i];
    assert!(
        ret_line.starts_with(&format!("{inner}returns (")),
        "the ray's colour: `{ret_line}`"
    );
    *i += 1;
    TreeNode {
        kind,
        depth,
        weight,
        hit: Some(HitInfo {
            class,
            front,
            local,
            shadows,
            behind,
            kr,
            tau,
            eta,
            tir,
        }),
        returns: triple_after(ret_line, "returns "),
        children,
    }
}

fn parse_tree(text: &str) -> Traced {
    let lines: Vec<&str> = text.lines().collect();
    assert!(lines.len() >= 4, "a header, counts and a tree:\n{text}");
    assert!(lines[0].starts_with("pixel "), "{text}");
    let color = triple_after(lines[0], "colour ");
    let c = lines[1]
        .strip_prefix("rays: ")
        .unwrap_or_else(|| panic!("the counts line: {text}"));
    let counts: Vec<u64> = c
        .split(", ")
        .map(|p| {
            p.split(' ')
                .next()
                .and_then(|n| n.parse().ok())
                .unwrap_or_else(|| panic!("a count in `{c}`"))
        })
        .collect();
    assert!(c.contains("primary") && c.contains("shadow"), "{c}");
    assert!(c.contains("reflected") && c.contains("transmitted"), "{c}");
    assert_eq!(counts.len(), 4, "{c}");
    let mut samples = Vec::new();
    let mut i = 2;
    while i < lines.len() {
        assert!(
            lines[i].starts_with("sample "),
            "a sample at line {i}: {text}"
        );
        i += 1;
        let mut roots = Vec::new();
        while i < lines.len() && is_ray_line(lines[i], 1) {
            roots.push(parse_ray(&lines, &mut i, 1));
        }
        samples.push(roots);
    }
    Traced {
        color,
        counts: [counts[0], counts[1], counts[2], counts[3]],
        samples,
    }
}

fn close(a: f32, b: f32, tol: f32) -> bool {
    (a - b).abs() <= tol
}

/// Every hit's colour is C = clamp((1 − τ)·C_local + k_r∘C(reflected) + τ·C(transmitted)),
/// every child's weight is its parent's times k_r or τ, depths count up to `max_depth` and no
/// secondary ray weighs less than `min_weight` (printed values have 4 decimals).
fn check_tree_arithmetic(t: &Traced, max_depth: u32, min_weight: f32) {
    for node in t.nodes() {
        assert!(node.depth <= max_depth, "{node:#?}");
        if node.kind == "primary" {
            assert_eq!(node.depth, 0);
            assert_eq!(node.weight, [1.0; 3]);
        } else {
            let w = node.weight.iter().copied().fold(0.0f32, f32::max);
            assert!(w + 5e-5 >= min_weight, "below --min-weight: {node:#?}");
        }
        let Some(h) = &node.hit else {
            assert!(node.children.is_empty());
            continue;
        };
        for s in &h.shadows {
            assert!((0.0..=1.0).contains(s), "S in 0..1: {node:#?}");
        }
        assert!(h.behind <= h.shadows.len(), "{node:#?}");
        let mut sum = h.local.map(|l| (1.0 - h.tau) * l);
        for c in &node.children {
            assert_eq!(c.depth, node.depth + 1, "{node:#?}");
            let factor = match c.kind.as_str() {
                "reflected" if h.tir => h.kr.map(|k| k + h.tau),
                "reflected" => h.kr,
                "transmitted" => [h.tau; 3],
                other => panic!("a child ray of kind `{other}`"),
            };
            for ch in 0..3 {
                let want = node.weight[ch] * factor[ch];
                assert!(
                    close(c.weight[ch], want, 2e-4 + 1e-3 * want),
                    "child weight {} ≠ {} · {}: {node:#?}",
                    c.weight[ch],
                    node.weight[ch],
                    factor[ch]
                );
                sum[ch] += factor[ch] * c.returns[ch];
            }
        }
        for (ch, s) in sum.iter().enumerate() {
            let want = s.clamp(0.0, 1.0);
            assert!(
                close(node.returns[ch], want, 1e-3),
                "returned {} ≠ {want} in channel {ch}: {node:#?}",
                node.returns[ch]
            );
        }
    }
    // The counts line counts the printed rays (shadow rays are counted per segment, so at
    // least one per printed S=, except for lights behind the surface, which need none).
    let nodes = t.nodes();
    let count = |kind: &str| nodes.iter().filter(|n| n.kind == kind).count() as u64;
    assert_eq!(t.counts[0], count("primary"));
    assert_eq!(t.counts[0], t.samples.len() as u64);
    assert_eq!(t.counts[2], count("reflected"));
    assert_eq!(t.counts[3], count("transmitted"));
    let printed_shadows: usize = nodes
        .iter()
        .filter_map(|n| n.hit.as_ref())
        .map(|h| h.shadows.len() - h.behind)
        .sum();
    assert!(t.counts[1] >= printed_shadows as u64, "{t:#?}");
    // The pixel's colour is the mean of its samples' primary rays.
    for ch in 0..3 {
        let roots: Vec<f32> = t.samples.iter().flatten().map(|r| r.returns[ch]).collect();
        let mean = roots.iter().sum::<f32>() / roots.len() as f32;
        assert!(close(t.color[ch], mean, 1e-3), "{t:#?}");
    }
}

// ---------------------------------------------------------------------------------------

#[test]
fn every_one_letter_alias_renders_the_same_bytes_as_its_long_name() {
    let scene = example();
    let pairs = [
        ("r", "raytrace"),
        ("f", "flat"),
        ("n", "normal"),
        ("a", "ambient"),
        ("p", "phong"),
        ("d", "depth"),
    ];
    let mut images: Vec<(&str, Vec<u8>)> = Vec::new();
    for (short, long) in pairs {
        let by_long = png(&scene, &["-s", long]);
        let by_short = png(&scene, &["-s", short]);
        assert!(
            by_short == by_long,
            "`-s {short}` and `-s {long}` render differently"
        );
        let by_flag = png(&scene, &[&format!("--shading={short}")]);
        assert!(by_flag == by_long, "`--shading={short}` ≠ `-s {long}`");
        images.push((long, by_long));
    }
    // The six models are six different images of this scene, so an alias that named the
    // wrong model could not pass the check above.
    for (i, (a, ia)) in images.iter().enumerate() {
        for (b, ib) in &images[i + 1..] {
            assert!(ia != ib, "`-s {a}` and `-s {b}` give the same image");
        }
    }
    let o = ivray(&["render", &scene, "-o", "-", "--size", "8x8", "-s", "x"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("invalid value 'x'"), "{}", stderr(&o));
}

#[test]
fn raytrace_changes_pixels_and_phong_stays_the_default() {
    let scene = example();
    let default = png(&scene, &[]);
    let phong = png(&scene, &["-s", "phong"]);
    let raytrace = png(&scene, &["-s", "raytrace"]);
    assert!(default == phong, "the default model is not phong");
    assert!(
        raytrace != phong,
        "shadows, the mirror and the glass change nothing"
    );
    // --max-depth and --min-weight belong to raytrace: phong ignores them.
    let phong_depth0 = png(&scene, &["-s", "phong", "--max-depth", "0"]);
    assert!(phong_depth0 == phong, "--max-depth changed a phong image");
    // Under raytrace, depth 0 keeps only the local colours (the glass turns dark).
    let depth0 = png(&scene, &["-s", "raytrace", "--max-depth", "0"]);
    assert!(depth0 != raytrace, "--max-depth 0 changed nothing");
    let depth5 = png(&scene, &["-s", "raytrace", "--max-depth", "5"]);
    assert!(depth5 == raytrace, "the default --max-depth is not 5");
    let weight = png(&scene, &["-s", "raytrace", "--min-weight", "0.001"]);
    assert!(weight == raytrace, "the default --min-weight is not 0.001");
    let coarse = png(&scene, &["-s", "raytrace", "--min-weight", "0.5"]);
    assert!(coarse != raytrace, "--min-weight 0.5 changed nothing");
}

#[test]
fn the_glass_ball_pixel_prints_its_ray_tree() {
    let text = tree_text(&example(), BALL, &[]);
    assert!(
        text.starts_with(
            "pixel 10,10 of 32×24: 1 sample(s) (Regular), max depth 5, min weight 0.001; colour ("
        ),
        "{text}"
    );
    for word in [
        "primary ray, depth 0",
        "reflected ray, depth 1",
        "transmitted ray, depth 1",
        "hit Sphere (instance",
        "hit Cube (instance",
        "front side",
        "back side",
        "S=",
        "headlight S=",
        "light 1 S=",
        "k_r (",
        "τ ",
        "η 1.5000",
        "returns (",
    ] {
        assert!(text.contains(word), "`{word}` missing:\n{text}");
    }
    let t = parse_tree(&text);
    check_tree_arithmetic(&t, 5, 0.001);
    let [root] = &t.samples[..] else {
        panic!("one sample: {text}")
    };
    let [root] = &root[..] else {
        panic!("one camera ray: {text}")
    };
    let h = root.hit.as_ref().expect("the camera ray hits the ball");
    // The ball's RayMaterial and Material (examples/raytrace.iv).
    assert_eq!(h.class, "Sphere");
    assert!(h.front);
    assert_eq!(h.kr, [0.08; 3]);
    assert_eq!(h.tau, 0.9);
    assert_eq!(h.eta, 1.5);
    let kinds: Vec<&str> = root.children.iter().map(|c| c.kind.as_str()).collect();
    assert_eq!(kinds, ["reflected", "transmitted"], "{text}");
    // The refracted ray meets the same ball from inside.
    let inside = root.children[1]
        .hit
        .as_ref()
        .expect("the refracted ray leaves the ball");
    assert_eq!(inside.class, "Sphere");
    assert!(!inside.front, "{text}");
    // Somewhere down the tree the mirror (a Cube with k_r 0.85) is met.
    assert!(
        t.nodes()
            .iter()
            .filter_map(|n| n.hit.as_ref())
            .any(|h| h.class == "Cube" && h.kr == [0.85; 3] && h.tau == 0.0),
        "{text}"
    );
}

#[test]
fn max_depth_0_keeps_only_the_camera_ray() {
    let text = tree_text(&example(), BALL, &["--max-depth", "0"]);
    assert!(text.contains("max depth 0"), "{text}");
    assert!(text.contains("primary ray, depth 0"), "{text}");
    assert!(text.contains("hit Sphere"), "{text}");
    assert!(!text.contains("reflected ray"), "{text}");
    assert!(!text.contains("transmitted ray"), "{text}");
    assert!(
        text.contains("rays: 1 primary, ") && text.contains(", 0 reflected, 0 transmitted"),
        "{text}"
    );
    let t = parse_tree(&text);
    check_tree_arithmetic(&t, 0, 0.001);
    // With nothing traced past the ball, only (1 − τ) of its local colour is left.
    let root = &t.samples[0][0];
    let h = root.hit.as_ref().expect("a hit");
    for ch in 0..3 {
        assert!(close(root.returns[ch], 0.1 * h.local[ch], 2e-4), "{text}");
    }
}

#[test]
fn min_weight_prunes_light_rays_from_the_tree() {
    let full = parse_tree(&tree_text(&example(), BALL, &["--min-weight", "0"]));
    check_tree_arithmetic(&full, 5, 0.0);
    let text = tree_text(&example(), BALL, &["--min-weight", "0.5"]);
    assert!(text.contains("min weight 0.5"), "{text}");
    let pruned = parse_tree(&text);
    check_tree_arithmetic(&pruned, 5, 0.5);
    // The ball's faint reflection (weight 0.08) goes; its refraction (0.9) stays.
    let kinds: Vec<&str> = pruned.samples[0][0]
        .children
        .iter()
        .map(|c| c.kind.as_str())
        .collect();
    assert_eq!(kinds, ["transmitted"], "{text}");
    assert!(
        pruned.nodes().len() < full.nodes().len(),
        "nothing was pruned"
    );
}

#[test]
fn pixel_without_output_prints_the_tree_and_writes_no_file() {
    let dir = Scratch::new("rt", "pixel-only");
    // --stats is printed after a render; without -o there is none.
    let o = ivray_in(
        &dir.0,
        &[
            "render",
            &example(),
            "-s",
            "r",
            "--size",
            "32x24",
            "--pixel",
            BALL,
            "--stats",
        ],
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(
        stdout(&o).contains("primary ray, depth 0"),
        "{}",
        stdout(&o)
    );
    assert!(
        dir.entries().is_empty(),
        "files written: {:?}",
        dir.entries()
    );
    assert!(
        !stderr(&o).contains("render "),
        "a render ran: {}",
        stderr(&o)
    );
    // Without --pixel, -o is required.
    let o = ivray_in(&dir.0, &["render", &example(), "--size", "32x24"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--output"), "{}", stderr(&o));
}

#[test]
fn pixel_with_output_also_renders_and_the_tree_colour_is_that_pixel() {
    let dir = Scratch::new("rt", "pixel-and-image");
    let scene = example();
    let image = dir.join("rt.ppm");
    let common = [
        "-s",
        "raytrace",
        "--size",
        "32x24",
        "--spp",
        "4",
        "--sampler",
        "jittered",
        "--seed",
        "3",
    ];
    // The ball, the glass cube, the gold sphere, the mirror seen directly, the floor.
    for (x, y) in [(10u32, 10u32), (20, 8), (27, 9), (8, 1), (10, 14)] {
        let pixel = format!("{x},{y}");
        let mut args = vec!["render", &scene, "-o", image.to_str().expect("utf-8 path")];
        args.extend_from_slice(&common);
        args.extend_from_slice(&["--pixel", &pixel, "-q"]);
        let o = ivray(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        let text = stdout(&o);
        let t = parse_tree(&text);
        assert_eq!(t.samples.len(), 4, "{text}");
        check_tree_arithmetic(&t, 5, 0.001);
        let ppm = std::fs::read(&image).expect("the image is written too");
        assert!(ppm.starts_with(b"P6\n32 24\n255\n"), "a binary PPM");
        let pixels = &ppm[ppm.len() - 32 * 24 * 3..];
        let at = ((y * 32 + x) * 3) as usize;
        for ch in 0..3 {
            // Display colours, no gamma: the 8-bit value is the colour · 255, rounded.
            let want = t.color[ch] * 255.0;
            let got = f32::from(pixels[at + ch]);
            assert!(
                (got - want).abs() <= 1.01,
                "pixel {x},{y} channel {ch}: image {got}, tree {want}\n{text}"
            );
        }
        std::fs::remove_file(&image).expect("remove the image");
    }
}

#[test]
fn a_pixel_outside_the_image_fails_naming_it_and_the_size() {
    for pixel in ["32,5", "5,24", "4000000000,0"] {
        let o = ivray(&[
            "render",
            &example(),
            "-s",
            "r",
            "--size",
            "32x24",
            "--pixel",
            pixel,
        ]);
        assert_eq!(o.status.code(), Some(1), "{pixel}: {}", stderr(&o));
        let err = stderr(&o);
        assert!(err.contains("error: "), "{err}");
        assert!(err.contains(&format!("pixel {pixel}")), "{err}");
        assert!(err.contains("32×24"), "{err}");
        assert!(o.stdout.is_empty(), "{pixel}: {}", stdout(&o));
    }
}

#[test]
fn malformed_pixel_depth_and_weight_are_refused_by_the_argument_parser() {
    let scene = example();
    let cases: [(&[&str], &str); 11] = [
        (&["--pixel", "3"], "expected X,Y, found `3`"),
        (&["--pixel", "1,x"], "bad pixel row"),
        (&["--pixel", "x,1"], "bad pixel column"),
        (&["--pixel", "3,4,5"], "--pixel"),
        (&["--pixel", "-1,2"], "'-1"),
        (&["--min-weight=-1"], "finite number ≥ 0"),
        (&["--min-weight", "nan"], "finite number ≥ 0"),
        (&["--min-weight", "inf"], "finite number ≥ 0"),
        (&["--min-weight", "heavy"], "bad number"),
        (&["--max-depth", "-1"], "whole number ≥ 0, found `-1`"),
        (&["--max-depth", "257"], "at most 256 (found 257)"),
    ];
    for (extra, message) in cases {
        let mut args = vec!["render", &scene, "-o", "-", "--size", "8x8", "-s", "r"];
        args.extend_from_slice(extra);
        let o = ivray(&args);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{extra:?}: {err}");
        assert!(err.contains(message), "{extra:?}: `{message}` not in {err}");
        assert!(o.stdout.is_empty(), "{extra:?}: something was rendered");
    }
    // `--min-weight -1` (a separate word) gets the same clear message.
    let o = ivray(&["render", &scene, "-o", "-", "--min-weight", "-1"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("finite number ≥ 0"), "{}", stderr(&o));
    assert!(o.stdout.is_empty());
    // The tree goes to stdout, so the image may not: refused before anything is read.
    let o = ivray(&[
        "render", &scene, "-o", "-", "--pixel", "1,1", "--size", "8x8",
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("give -o a file name"), "{}", stderr(&o));
    assert!(o.stdout.is_empty());
}

/// The numbers of `NAME N` pairs in a `--stats` line such as
/// `  primary 768 (0.01 M/s), shadow 2717 (0.04 M/s), …`.
fn stat(line: &str, name: &str) -> u64 {
    let key = format!("{name} ");
    let at = line
        .find(&key)
        .unwrap_or_else(|| panic!("`{name}` in `{line}`"));
    line[at + key.len()..]
        .split(' ')
        .next()
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("a count after `{name}` in `{line}`"))
}

#[test]
fn stats_under_raytrace_count_rays_by_kind() {
    let o = ivray(&[
        "render",
        &example(),
        "-o",
        "-",
        "--size",
        "32x24",
        "-s",
        "raytrace",
        "--stats",
        "-q",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let err = stderr(&o);
    let by_kind = err
        .lines()
        .find(|l| l.contains("shadow") && l.contains("reflected"))
        .unwrap_or_else(|| panic!("no per-kind line:\n{err}"));
    let primary = stat(by_kind, "primary");
    let shadow = stat(by_kind, "shadow");
    let reflected = stat(by_kind, "reflected");
    let transmitted = stat(by_kind, "transmitted");
    assert_eq!(primary, 32 * 24, "{by_kind}");
    // Two lights (the headlight and the point light) on most hits.
    assert!(shadow > primary, "{by_kind}");
    assert!(reflected > 0 && transmitted > 0, "{by_kind}");
    let total = err
        .lines()
        .find(|l| l.starts_with("rays "))
        .unwrap_or_else(|| panic!("no `rays` line:\n{err}"));
    assert_eq!(
        stat(total, "rays"),
        primary + shadow + reflected + transmitted,
        "{total}\n{by_kind}"
    );

    // Phong casts no shadow, mirror or refracted rays (its transparency layers continue
    // camera rays, so it counts at least one ray per pixel).
    let o = ivray(&[
        "render",
        &example(),
        "-o",
        "-",
        "--size",
        "32x24",
        "--stats",
        "-q",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(!err.contains("shadow"), "{err}");
    let total = err
        .lines()
        .find(|l| l.starts_with("rays "))
        .unwrap_or_else(|| panic!("no `rays` line:\n{err}"));
    assert!(stat(total, "rays") >= 32 * 24, "{total}");
}

#[test]
fn raytrace_is_the_same_png_for_any_thread_count() {
    let scene = example();
    let run = |threads: &str| {
        let o = ivray(&[
            "render",
            &scene,
            "-o",
            "-",
            "--size",
            "40x30",
            "-s",
            "raytrace",
            "--spp",
            "4",
            "--sampler",
            "jittered",
            "--seed",
            "11",
            "--threads",
            threads,
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        assert_eq!(&o.stdout[..4], b"\x89PNG");
        o.stdout
    };
    let one = run("1");
    assert!(one == run("2"), "1 and 2 threads differ");
    assert!(one == run("3"), "1 and 3 threads differ");
}

/// A glass slab (τ 0.5) between a light straight above and the floor: the shadow ray crosses
/// two of its faces, so S = 0.5² (an opaque slab: S = 0); the floor's colour is the ambient
/// term plus S times the diffuse term.
#[test]
fn a_shadow_through_a_glass_slab_is_attenuated_by_each_face() {
    let scene = |transparency: &str| {
        format!(
            "#Inventor V2.1 ascii
            Separator {{
              DirectionalLight {{ direction 0 -1 0 }}
              Separator {{
                Translation {{ translation 0 -0.05 0 }}
                Material {{ diffuseColor 0.8 0.8 0.8 }}
                Cube {{ width 10 height 0.1 depth 10 }}
              }}
              Separator {{
                Translation {{ translation 0 2 0 }}
                Material {{ diffuseColor 0.2 0.4 0.9 transparency {transparency} }}
                Cube {{ width 3 height 0.2 depth 3 }}
              }}
            }}"
        )
    };
    let args = [
        "render",
        "-",
        "-s",
        "r",
        "--size",
        "9x9",
        "--no-headlight",
        "--eye",
        "6,1,0",
        "--look-at",
        "0,0,0",
        "--pixel",
        "4,4",
    ];
    for (transparency, s) in [("0.5", 0.25f32), ("0", 0.0), ("1", 1.0)] {
        let o = ivray_stdin(&args, scene(transparency).as_bytes());
        assert!(o.status.success(), "{}", stderr(&o));
        let text = stdout(&o);
        let t = parse_tree(&text);
        check_tree_arithmetic(&t, 5, 0.001);
        let root = &t.samples[0][0];
        let h = root.hit.as_ref().expect("the floor is hit");
        assert_eq!(h.class, "Cube");
        assert_eq!(h.shadows, [s], "{text}");
        if s < 1.0 {
            assert!(text.contains("(first met Cube at t 1.9"), "{text}");
        }
        // Ambient 0.2 · 0.2 (Inventor's defaults) plus S · 0.8 diffuse from straight above.
        let want = 0.04 + s * 0.8;
        for ch in 0..3 {
            assert!(close(h.local[ch], want, 2e-4), "{want}: {text}");
        }
    }
}
