//! The box the viewer frames, as `ivray render --stats` prints it: every shape counts, drawn
//! or not, and rotated parts keep their own space (SoGetBoundingBoxAction's rule).

mod common;

use common::{ivray_stdin, stderr, Scratch};

/// The six numbers of the `scene box (…) to (…)` line.
fn scene_box(name: &str, scene: &str) -> [f32; 6] {
    let dir = Scratch::new("framing", name);
    let png = dir.join("out.png");
    let png = png.to_str().expect("a UTF-8 temp path");
    let out = ivray_stdin(
        &["render", "-", "-o", png, "--size", "8x8", "--stats"],
        scene.as_bytes(),
    );
    let err = stderr(&out);
    assert!(out.status.success(), "{err}");
    let line = err
        .lines()
        .find(|l| l.starts_with("scene box "))
        .unwrap_or_else(|| panic!("no scene box line in:\n{err}"));
    let inner = line
        .trim_start_matches("scene box ")
        .split(", size")
        .next()
        .unwrap_or_default();
    let nums: Vec<f32> = inner
        .split(|c: char| !(c.is_ascii_digit() || c == '.' || c == '-' || c == 'e'))
        .filter(|s| !s.is_empty())
        .map(|s| s.parse().unwrap_or_else(|_| panic!("{s:?} in {line:?}")))
        .collect();
    nums.try_into()
        .unwrap_or_else(|n| panic!("{n:?} from {line:?}"))
}

fn close(a: [f32; 6], b: [f32; 6]) -> bool {
    a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-5)
}

#[test]
fn undrawn_shapes_count_in_the_box() {
    // The drawn cube spans ±1; an invisible sphere at x = 5 and a line set up to y = 3 are
    // not drawn as surfaces but are in the box the viewer frames.
    let scene = "#Inventor V2.1 ascii\n\
        Cube { }\n\
        Separator { DrawStyle { style INVISIBLE } Translation { translation 5 0 0 } Sphere { } }\n\
        Separator { Coordinate3 { point [ 0 0 0, 0 3 0 ] } LineSet { } }\n";
    let b = scene_box("undrawn", scene);
    assert!(close(b, [-1.0, -1.0, -1.0, 6.0, 3.0, 1.0]), "{b:?}");
}

#[test]
fn a_rotated_part_keeps_its_own_space() {
    // A sphere's box is its object-space cube: rotated 45° about z it projects to
    // x, y ∈ ±√2 although the sphere itself stays within ±1 (the BVH's tight box).
    let rotated = "#Inventor V2.1 ascii\n\
        Rotation { rotation 0 0 1 0.785398163 }\n\
        Sphere { }\n";
    let s2 = std::f32::consts::SQRT_2;
    let b = scene_box("rotated", rotated);
    assert!(close(b, [-s2, -s2, -1.0, s2, s2, 1.0]), "{b:?}");
    // A cube, and one rotated 45° about z at x = 3.
    let two = "#Inventor V2.1 ascii\n\
        Cube { }\n\
        Translation { translation 3 0 0 }\n\
        Rotation { rotation 0 0 1 0.785398163 }\n\
        Cube { }\n";
    // Kept in the first cube's space the union is x ∈ [−1, 3 + √2], y ∈ [−√2, √2] (volume
    // ≈ 30.6); in the rotated cube's space it would be ≈ 41.1.
    let b = scene_box("two", two);
    assert!(close(b, [-1.0, -s2, -1.0, 3.0 + s2, s2, 1.0]), "{b:?}");
}
