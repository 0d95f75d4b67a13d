//! Golden-image tests of the `raytrace` shading model (recursive ray tracing: shadows per light,
//! the headlight's included, mirror reflection with k_r, refraction with η), on
//! examples/raytrace.iv and on SGI samples with lights, rendered through the library
//! (`ivray::prepare_file` then `render::render`) with jittered samples and a fixed seed, so
//! every image is deterministic (the sampler is a pure function of seed, pixel and sample, and
//! the image does not depend on the thread count).
//!
//! Each case renders the same view three times: `raytrace` (the image under test), `phong`
//! (the Inventor viewer's image: the same lighting equation without shadows, reflections or
//! refraction) and `raytrace` with `max_depth` 0 (shadows only). Then:
//! 1. *Properties that need no reference*:
//!    - shadow rays were traced, and reflected or transmitted rays exactly where the scene
//!      has mirrors (k_r, which falls back to the specular colour) or transparency;
//!    - shadows only take light away: the depth-0 image is nowhere brighter than the phong
//!      image (per channel, 1/255 for rounding). A brighter pixel is a light leak;
//!    - shadows appear: enough pixels are darker under `raytrace` than under `phong`, and
//!      where the scene has mirrors or glass, enough differ the other way too;
//!    - named regions (a shadow on the floor, the mirror) are darker or brighter as they
//!      must be.
//! 2. *Reference image*: `tests/golden-raytrace/NAME.png`, compared with the tolerance of
//!    tests/golden.rs (per channel |diff| ≤ 2/255 on at least 99.5 % of the pixels, and a
//!    mean |diff| of at most 0.5/255).
//!
//! `IVRAY_BLESS=1 cargo test -p ivray --test raytrace_golden` rewrites the references (after
//! the properties hold); look at the new images, and at the phong images next to them, before
//! committing them. Every run writes the three renders of each case (and, on a mismatch, a
//! difference image) to `target/tmp/raytrace-golden/`.
//!
//! The SGI cases need the sample models under /usr/share/inventor/data/models (installed by
//! CI, inventor-data) and fail loudly without them.
//!
//! Speed (test profile, opt-level 1, 2 cores shared with other builds): the whole file takes
//! 3.6-5.3 s, the slowest case (chesschairs with its env file: three renders of 277
//! instances) 2.5-3.8 s.
//!
//! What the references show, and what is known to look odd in them (a fix in the renderer
//! that changes these is expected to need a re-bless):
//! - example_raytrace: along the near edge of each blue tile a few pixels are darker than
//!   under phong. The blue tiles lie 0.002 above the white floor, so a camera ray grazing a
//!   tile's edge meets the white floor under the tile, which the tile shadows. Geometrically
//!   right; the scene's raised tiles cause it.
//! - slot_machine: the coin tray's opening shows red instead of black. The camera ray meets
//!   the inside of the cabinet; its mirror rays bounce inside the closed box and meet the
//!   back side of the front wall, which is shaded as its front side (one-sided lighting, as
//!   phong does for surfaces not marked two-sided) with S = 1, because the shadow ray starts
//!   on the lit side of the wall it sits on.

mod common;
use common::{blessing, compare, read_png, stale_references, write_png};
use ivray::render::{self, Frame, RayCounts, RenderSettings, SamplerKind, Shading};
use ivray::PrepareOptions;
use std::path::{Path, PathBuf};
use std::time::Instant;

const MODELS: &str = "/usr/share/inventor/data/models";
const SEED: u64 = 7;

/// Where a case's scene comes from.
enum Source {
    /// A file under the workspace's examples/ folder.
    Example(&'static str),
    /// A sample model under [`MODELS`]: its path, its SceneViewer `.env` file, and whether its
    /// `File` includes may leave its folder (chesschairs includes ../chess/chessboard.iv).
    Model {
        path: &'static str,
        env: Option<&'static str>,
        allow_outside_includes: bool,
    },
}

/// A rectangle `[x0, x1) × [y0, y1)` of pixels whose mean brightness (R + G + B, 8-bit) must
/// differ between the raytrace and the phong image by at least `by` in the stated direction.
#[derive(Clone, Copy, Debug)]
enum Region {
    /// Raytrace at least `by` darker: a shadow.
    Darker {
        what: &'static str,
        rect: [u32; 4],
        by: f64,
    },
    /// Raytrace at least `by` brighter: a reflection or a refraction adds light.
    Brighter {
        what: &'static str,
        rect: [u32; 4],
        by: f64,
    },
}

/// One golden scene.
struct Case {
    name: &'static str,
    source: Source,
    width: u32,
    height: u32,
    spp: u32,
    /// The scene has transparent surfaces: transmitted rays must be traced (else none may be).
    transparent: bool,
    /// Smallest fraction of the pixels that must be darker under raytrace than under phong
    /// (some channel lower by more than [`DIFF`]).
    min_darker: f64,
    /// Smallest fraction of the pixels that must be brighter under raytrace (some channel
    /// higher by more than [`DIFF`]): reflections and refraction.
    min_brighter: f64,
    regions: &'static [Region],
}

/// A difference (8-bit) well above sampling noise and rounding.
const DIFF: u8 = 8;

fn cases() -> Vec<Case> {
    vec![
        // A mirror, a glass ball (η 1.5), a green glass cube (η 1.5), a red cone and a gold
        // sphere on a checkered floor; one point light at (4, 9, 6) (front right, high) and the
        // headlight.
        Case {
            name: "example_raytrace",
            source: Source::Example("raytrace.iv"),
            width: 160,
            height: 120,
            spp: 4,
            transparent: true,
            min_darker: 0.02,
            min_brighter: 0.05,
            regions: &[
                // The light is to the front right, so the glass ball's shadow falls left of
                // it on the floor; through the ball's two surfaces (τ 0.9 each) the floor
                // keeps S = 0.81 of the point light's term there (measured: −56).
                Region::Darker {
                    what: "the glass ball's shadow on the floor",
                    rect: [18, 58, 31, 65],
                    by: 25.0,
                },
                // Left of the cube's base: S = 0.85² = 0.72 through the glass cube (−106).
                Region::Darker {
                    what: "the glass cube's shadow on the floor",
                    rect: [84, 58, 94, 64],
                    by: 50.0,
                },
                // Rays entering the cube's front face bend down, are totally internally
                // reflected at its bottom face and leave through its back face upward, into
                // the black sky; phong shows the floor through the cube there (−283).
                Region::Darker {
                    what: "the lower band of the glass cube (total internal reflection)",
                    rect: [100, 62, 125, 68],
                    by: 120.0,
                },
                // The mirror shows the top of the glass ball (and the floor through it);
                // phong shows the mirror's own dark grey there (+398).
                Region::Brighter {
                    what: "the glass ball reflected in the mirror",
                    rect: [40, 20, 52, 27],
                    by: 150.0,
                },
                // A glass ball turns the view upside down: its upper half shows the floor in
                // front of it; phong shows a faint veil over the dark mirror behind (+319).
                Region::Brighter {
                    what: "the floor refracted through the upper half of the glass ball",
                    rect: [40, 34, 60, 44],
                    by: 150.0,
                },
            ],
        },
        // SGI's chess scene with its SceneViewer environment (camera, one directional light),
        // under a SpotLight at (−0.7, 10.22, 0) pointing down. The checkered floor, the board
        // and the pieces have specular colours, so they are mirrors (k_r = specular colour).
        Case {
            name: "chesschairs_env",
            source: Source::Model {
                path: "scenes/chesschairs.iv",
                env: Some("scenes/chesschairs.env"),
                allow_outside_includes: true,
            },
            width: 160,
            height: 120,
            spp: 4,
            transparent: false,
            min_darker: 0.05,
            min_brighter: 0.02,
            regions: &[
                // The table top shadows the floor below it from the spot light (−453).
                Region::Darker {
                    what: "the table's shadow on the floor",
                    rect: [66, 92, 76, 100],
                    by: 200.0,
                },
                // The slatted seat of the left chair shadows the floor below it (−266).
                Region::Darker {
                    what: "the left chair's shadow on the floor",
                    rect: [34, 84, 50, 92],
                    by: 120.0,
                },
                // SGI put the spot light at y = 10.22, above the lamp shade (y ≈ 5): the
                // shade's shadow covers the table top and most of the board (−203).
                Region::Darker {
                    what: "the chessboard in the lamp shade's shadow",
                    rect: [64, 68, 88, 74],
                    by: 100.0,
                },
                // The floor mirrors the table's underside and pedestal (+65).
                Region::Brighter {
                    what: "the table mirrored in the floor",
                    rect: [60, 104, 76, 116],
                    by: 30.0,
                },
            ],
        },
        // Two dancers before a red curtain, with the environment's camera and four lights.
        Case {
            name: "stagedancers_env",
            source: Source::Model {
                path: "scenes/stagedancers.iv",
                env: Some("scenes/stagedancers.env"),
                allow_outside_includes: false,
            },
            width: 160,
            height: 120,
            spp: 4,
            transparent: false,
            min_darker: 0.03,
            min_brighter: 0.05,
            regions: &[
                // The left dancer's skirt (a cone) shadows the curtain from light 1 (−49).
                Region::Darker {
                    what: "a dancer's shadow on the curtain",
                    rect: [21, 52, 27, 58],
                    by: 25.0,
                },
                // The purple disc behind the left dancer's head mirrors the yellow head
                // (+154).
                Region::Brighter {
                    what: "the head mirrored in the disc behind it",
                    rect: [40, 17, 46, 23],
                    by: 70.0,
                },
                // The stage floor mirrors the left dancer's leg (+26).
                Region::Brighter {
                    what: "a leg mirrored in the floor",
                    rect: [37, 100, 44, 110],
                    by: 12.0,
                },
            ],
        },
        // The slot machine under one point light at (1, 1, 5) and the headlight.
        Case {
            name: "slot_machine",
            source: Source::Model {
                path: "slotMachine.iv",
                env: None,
                allow_outside_includes: false,
            },
            width: 128,
            height: 128,
            spp: 4,
            transparent: false,
            min_darker: 0.02,
            min_brighter: 0.01,
            regions: &[
                // The window frame shadows the right reel from the point light (−223).
                Region::Darker {
                    what: "the window frame's shadow on the right reel",
                    rect: [70, 55, 76, 61],
                    by: 100.0,
                },
                // The coin tray's front (k_r = its specular colour 0.7 0.6 0.6) mirrors the
                // grey base plate (+63).
                Region::Brighter {
                    what: "the base plate mirrored in the coin tray",
                    rect: [44, 108, 70, 112],
                    by: 30.0,
                },
            ],
        },
        // The lava lamp: a point light at (0, 0.15, 0), inside the top blob (an opaque
        // ellipsoid), a glass body with transparency 0.75 (η 1: rays pass it unbent) and the
        // headlight.
        Case {
            name: "lava_lamp",
            source: Source::Model {
                path: "toys/lavalamp.iv",
                env: None,
                allow_outside_includes: false,
            },
            width: 128,
            height: 128,
            spp: 4,
            transparent: true,
            min_darker: 0.02,
            min_brighter: 0.0,
            regions: &[
                // The point light sits inside the opaque top blob, so nothing outside that
                // blob receives it; under phong it lit the top of the lower blob (−76).
                Region::Darker {
                    what: "the top of the lower blob, lit only by the enclosed light under phong",
                    rect: [56, 70, 70, 74],
                    by: 35.0,
                },
                // The base, lit from inside by the point light under phong (GL has no
                // shadows), keeps only the headlight (−24).
                Region::Darker {
                    what: "the lamp's base",
                    rect: [55, 95, 75, 125],
                    by: 10.0,
                },
            ],
        },
    ]
}

fn models_dir() -> PathBuf {
    let dir = PathBuf::from(MODELS);
    assert!(
        dir.is_dir(),
        "the sample models are missing: {MODELS} does not exist; install them \
         (apt-get install inventor-data) — this test must not pass without them"
    );
    dir
}

/// The folder of the reference images.
fn golden_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden-raytrace")
}

/// Where every run leaves its renders (and difference images of failures).
fn output_dir() -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR")).join("raytrace-golden")
}

fn prepare_case(case: &Case) -> ivray::Prepared {
    let aspect = case.width as f32 / case.height as f32;
    let mut opts = PrepareOptions::default();
    let (path, is_example) = match case.source {
        Source::Example(file) => (
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../../examples")
                .join(file),
            true,
        ),
        Source::Model {
            path,
            env,
            allow_outside_includes,
        } => {
            let models = models_dir();
            opts.env = env.map(|e| models.join(e));
            opts.read.allow_outside_includes = allow_outside_includes;
            (models.join(path), false)
        }
    };
    let prepared = ivray::prepare_file(&path, &opts, aspect)
        .unwrap_or_else(|e| panic!("{}: prepare failed: {e}", case.name));
    if is_example {
        assert!(
            prepared.warnings.is_empty(),
            "{}: unexpected warnings {:?}",
            case.name,
            prepared.warnings
        );
    }
    prepared
}

fn render_with(case: &Case, prepared: &ivray::Prepared, shading: Shading, max_depth: u32) -> Frame {
    let settings = RenderSettings {
        width: case.width,
        height: case.height,
        spp: case.spp,
        sampler: SamplerKind::Jittered,
        seed: SEED,
        shading,
        max_depth,
        ..RenderSettings::default()
    };
    render::render(&prepared.scene, &prepared.camera, &settings, &|_| {})
        .unwrap_or_else(|e| panic!("{}: {shading:?} render failed: {e}", case.name))
}

/// R + G + B of pixel (x, y).
fn brightness(rgb: &[u8], width: u32, x: u32, y: u32) -> u32 {
    let i = 3 * (y as usize * width as usize + x as usize);
    rgb[i..i + 3].iter().map(|&c| u32::from(c)).sum()
}

/// Every property of a case that holds without a reference, as lines of text.
fn check_properties(
    case: &Case,
    counts: &RayCounts,
    depth0_counts: &RayCounts,
    rt: &[u8],
    phong: &[u8],
    depth0: &[u8],
) -> Vec<String> {
    let name = case.name;
    let mut errors = Vec::new();
    if counts.shadow == 0 {
        errors.push(format!("{name}: no shadow rays were traced"));
    }
    if counts.reflected == 0 {
        errors.push(format!(
            "{name}: no reflected rays, though the scene has mirrors (specular colours)"
        ));
    }
    match (case.transparent, counts.transmitted) {
        (true, 0) => errors.push(format!(
            "{name}: no transmitted rays, though the scene has transparent surfaces"
        )),
        (false, n) if n > 0 => errors.push(format!(
            "{name}: {n} transmitted rays in a scene without transparency"
        )),
        _ => {}
    }
    if depth0_counts.reflected + depth0_counts.transmitted > 0 || depth0_counts.shadow == 0 {
        errors.push(format!(
            "{name}: max_depth 0 must trace shadow rays and no secondary rays, got {depth0_counts:?}"
        ));
    }

    // Shadows only take light away: nowhere is the depth-0 image brighter than phong.
    let mut leaks = 0usize;
    let mut first_leak = None;
    for (i, (d, p)) in depth0.chunks(3).zip(phong.chunks(3)).enumerate() {
        if d.iter().zip(p).any(|(&d, &p)| d > p.saturating_add(1)) {
            leaks += 1;
            if first_leak.is_none() {
                let x = i as u32 % case.width;
                let y = i as u32 / case.width;
                first_leak = Some(format!("({x}, {y}): depth 0 {d:?}, phong {p:?}"));
            }
        }
    }
    if let Some(first) = first_leak {
        errors.push(format!(
            "{name}: {leaks} pixel(s) brighter with shadows than without (a light leak), \
             first {first}"
        ));
    }

    // Shadows appear, and mirrors and glass change the picture.
    let pixels = rt.len() / 3;
    let mut darker = 0usize;
    let mut brighter = 0usize;
    for (r, p) in rt.chunks(3).zip(phong.chunks(3)) {
        if r.iter().zip(p).any(|(&r, &p)| r.saturating_add(DIFF) < p) {
            darker += 1;
        }
        if r.iter().zip(p).any(|(&r, &p)| r > p.saturating_add(DIFF)) {
            brighter += 1;
        }
    }
    let darker = darker as f64 / pixels as f64;
    let brighter = brighter as f64 / pixels as f64;
    println!(
        "{name}: {:.1} % of the pixels darker than phong, {:.1} % brighter; rays {counts:?}",
        100.0 * darker,
        100.0 * brighter
    );
    if darker < case.min_darker {
        errors.push(format!(
            "{name}: only {:.2} % of the pixels are darker than phong (shadows), need {:.1} %",
            100.0 * darker,
            100.0 * case.min_darker
        ));
    }
    if brighter < case.min_brighter {
        errors.push(format!(
            "{name}: only {:.2} % of the pixels are brighter than phong (reflections, \
             refraction), need {:.1} %",
            100.0 * brighter,
            100.0 * case.min_brighter
        ));
    }

    for region in case.regions {
        let (what, rect, by, want_darker) = match *region {
            Region::Darker { what, rect, by } => (what, rect, by, true),
            Region::Brighter { what, rect, by } => (what, rect, by, false),
        };
        let [x0, y0, x1, y1] = rect;
        assert!(
            x0 < x1 && y0 < y1 && x1 <= case.width && y1 <= case.height,
            "{name}: region {region:?} is empty or outside the image"
        );
        let mut sum = 0i64;
        for y in y0..y1 {
            for x in x0..x1 {
                sum += i64::from(brightness(rt, case.width, x, y))
                    - i64::from(brightness(phong, case.width, x, y));
            }
        }
        let mean = sum as f64 / f64::from((x1 - x0) * (y1 - y0));
        let ok = if want_darker { -mean >= by } else { mean >= by };
        if !ok {
            errors.push(format!(
                "{name}: {what} ({rect:?}): raytrace minus phong brightness is {mean:.1} on \
                 average, want {} {by}",
                if want_darker { "≤ −" } else { "≥" }
            ));
        }
    }
    errors
}

/// Renders one case, checks its properties and its reference (or rewrites the reference when
/// blessing); panics with every problem found.
fn run(name: &str) {
    let cases = cases();
    let case = cases
        .iter()
        .find(|c| c.name == name)
        .unwrap_or_else(|| panic!("no case {name}"));
    let start = Instant::now();
    let prepared = prepare_case(case);
    let rt = render_with(
        case,
        &prepared,
        Shading::Raytrace,
        RenderSettings::DEFAULT_MAX_DEPTH,
    );
    let phong = render_with(case, &prepared, Shading::Phong, 0);
    let depth0 = render_with(case, &prepared, Shading::Raytrace, 0);
    let (rt8, phong8, depth08) = (rt.to_rgb8(), phong.to_rgb8(), depth0.to_rgb8());
    println!(
        "{name}: {}×{} at {} spp, three renders in {:.2} s (raytrace {:.2} s)",
        case.width,
        case.height,
        case.spp,
        start.elapsed().as_secs_f64(),
        rt.stats.render_time.as_secs_f64()
    );

    let out = output_dir();
    std::fs::create_dir_all(&out).unwrap_or_else(|e| panic!("{}: {e}", out.display()));
    let (w, h) = (case.width, case.height);
    write_png(&out.join(format!("{name}.png")), w, h, &rt8);
    write_png(&out.join(format!("{name}.phong.png")), w, h, &phong8);
    write_png(&out.join(format!("{name}.depth0.png")), w, h, &depth08);
    let note = format!("renders in {}", out.display());

    let mut errors = check_properties(
        case,
        &rt.stats.ray_counts,
        &depth0.stats.ray_counts,
        &rt8,
        &phong8,
        &depth08,
    );
    if !errors.is_empty() {
        panic!("{}\n{note}", errors.join("\n"));
    }

    let dir = golden_dir();
    let path = dir.join(format!("{name}.png"));
    if blessing() {
        std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
        write_png(&path, w, h, &rt8);
        return;
    }
    match read_png(&path) {
        Err(e) => errors.push(format!(
            "{name}: no usable reference ({e}); run with IVRAY_BLESS=1 to create it"
        )),
        Ok((rw, rh, _)) if (rw, rh) != (w, h) => errors.push(format!(
            "{name}: reference is {rw}×{rh}, the case renders {w}×{h}"
        )),
        Ok((_, _, reference)) => {
            if let Some(e) = compare(name, &rt8, &reference) {
                let diff: Vec<u8> = rt8
                    .iter()
                    .zip(&reference)
                    .map(|(a, b)| a.abs_diff(*b).saturating_mul(16))
                    .collect();
                let diff_path = out.join(format!("{name}.diff.png"));
                write_png(&diff_path, w, h, &diff);
                errors.push(format!("{e}; difference ×16: {}", diff_path.display()));
            }
        }
    }
    assert!(errors.is_empty(), "{}\n{note}", errors.join("\n"));
}

#[test]
fn example_raytrace() {
    run("example_raytrace");
}

#[test]
fn chesschairs_env() {
    run("chesschairs_env");
}

#[test]
fn stagedancers_env() {
    run("stagedancers_env");
}

#[test]
fn slot_machine() {
    run("slot_machine");
}

#[test]
fn lava_lamp() {
    run("lava_lamp");
}

/// Every case has a test above (a case without one would never run) and a unique name.
#[test]
fn every_case_has_a_test() {
    let source = include_str!("raytrace_golden.rs");
    let cases = cases();
    for (i, case) in cases.iter().enumerate() {
        assert!(
            source.contains(&format!("    run(\"{}\");", case.name)),
            "case {} has no #[test] calling run",
            case.name
        );
        assert!(
            cases[i + 1..].iter().all(|b| b.name != case.name),
            "duplicate case {}",
            case.name
        );
    }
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
