//! End-to-end tests of the `ivray` binary: `render`, `cat` and `info`, files and stdin, and errors.

use ivray::inventor;
use std::path::{Path, PathBuf};

mod common;
use common::{ivray, ivray_stdin, stderr, Scratch};

fn lecture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/lecture.iv")
}

#[test]
fn cat_writes_canonical_ascii_that_reads_back_the_same() {
    let path = lecture();
    let out = ivray(&["cat", path.to_str().expect("utf-8 path")]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(out.stdout.starts_with(b"#Inventor V2.1 ascii\n\n"));
    let text = String::from_utf8(out.stdout.clone()).expect("ASCII output");
    assert!(text.contains("PerspectiveCamera {"), "{text}");
    assert!(text.contains("coordIndex [ 0, 1, 2, 3, 4, -1 ]"), "{text}");
    let original = inventor::read_file(&path, &Default::default()).expect("lecture.iv reads");
    let again = inventor::parse(&out.stdout, &Default::default()).expect("cat output reads");
    assert_eq!(original, again);
}

#[test]
fn cat_reads_stdin_and_writes_a_file() {
    let path = lecture();
    let bytes = std::fs::read(&path).expect("read lecture.iv");
    let from_file = ivray(&["cat", path.to_str().expect("utf-8 path")]);
    let from_stdin = ivray_stdin(&["cat", "-"], &bytes);
    assert!(from_stdin.status.success(), "{}", stderr(&from_stdin));
    assert_eq!(from_stdin.stdout, from_file.stdout);

    let scratch = Scratch::new("cli", "cat");
    let out_path = scratch.join("out.iv");
    let out_arg = out_path.to_str().expect("utf-8 path");
    let to_file = ivray_stdin(&["cat", "-", "-o", out_arg], &bytes);
    assert!(to_file.status.success(), "{}", stderr(&to_file));
    assert!(to_file.stdout.is_empty());
    assert_eq!(
        std::fs::read(&out_path).expect("output written"),
        from_file.stdout
    );
}

#[test]
fn info_json_has_the_counts() {
    let path = lecture();
    let out = ivray(&["info", "--json", path.to_str().expect("utf-8 path")]);
    assert!(out.status.success(), "{}", stderr(&out));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    // Camera, light, 3 Separators; Transform+Material+Sphere, MatrixTransform+Material+Cube,
    // Transform+Material+Coordinate3+IndexedFaceSet: 5 + 3 + 3 + 4 = 15.
    assert_eq!(v["nodes"], 15);
    assert_eq!(v["defs"], 0);
    assert_eq!(v["uses"], 0);
    assert_eq!(v["shapes"], 3);
    assert_eq!(v["includes"], 0);
    assert_eq!(v["encoding"], "ascii");
    assert_eq!(v["version"], "2.1");
    assert_eq!(v["gzipped"], false);
    assert_eq!(v["header"], "#Inventor V2.1 ascii");
    let size = std::fs::metadata(&path).expect("stat").len();
    assert_eq!(v["size_bytes"], size);
    let classes = v["classes"].as_array().expect("classes is a list");
    assert_eq!(classes[0]["class"], "Material");
    assert_eq!(classes[0]["count"], 3);
    let total: u64 = classes
        .iter()
        .map(|c| c["count"].as_u64().expect("a count"))
        .sum();
    assert_eq!(total, 15);
}

#[test]
fn info_text_names_the_encoding() {
    let path = lecture();
    let out = ivray(&["info", path.to_str().expect("utf-8 path")]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("ascii, version 2.1"), "{text}");
    assert!(text.contains("IndexedFaceSet"), "{text}");
}

/// The smallest binary sample with DEF and USE (SGI `inventor-data`): 46 nodes, 3 of them
/// DEF'd, 5 further references (`sample-files.tsv`).
#[test]
fn info_json_on_a_binary_sample() {
    let path = Path::new("/usr/share/inventor/data/models/buildings/windmill.iv");
    if !path.is_file() {
        panic!(
            "\n\n*** {} not found ***\nInstall the SGI samples: sudo apt-get install -y inventor-data inventor-clients\n\n",
            path.display()
        );
    }
    let out = ivray(&["info", "--json", path.to_str().expect("utf-8 path")]);
    assert!(out.status.success(), "{}", stderr(&out));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    assert_eq!(v["encoding"], "binary");
    assert_eq!(v["version"], "2.1");
    assert_eq!(v["size_bytes"], 2844);
    assert_eq!(v["nodes"], 46);
    assert_eq!(v["defs"], 3);
    assert_eq!(v["uses"], 5);
}

#[test]
fn a_broken_file_fails_with_its_location_and_a_caret() {
    let scratch = Scratch::new("cli", "broken");
    let path = scratch.join("broken.iv");
    std::fs::write(
        &path,
        "#Inventor V2.1 ascii\n\nSeparator {\n    Cube { widht 2 }\n}\n",
    )
    .expect("write broken.iv");
    let out = ivray(&["cat", path.to_str().expect("utf-8 path")]);
    assert_eq!(out.status.code(), Some(1));
    assert!(out.stdout.is_empty());
    let err = stderr(&out);
    assert!(err.starts_with("error: "), "{err}");
    // `widht` is on line 4 at column 12.
    assert!(err.contains("broken.iv:4:12:"), "{err}");
    assert!(err.contains("widht"), "{err}");
    let lines: Vec<&str> = err.lines().collect();
    let at = lines
        .iter()
        .position(|l| {
            l.trim_end() == "    Cube { widht 2 }".trim_end() || l.ends_with("Cube { widht 2 }")
        })
        .unwrap_or_else(|| panic!("the offending line is shown: {err}"));
    let caret = lines
        .get(at + 1)
        .unwrap_or_else(|| panic!("a caret line: {err}"));
    let text_col = lines[at]
        .find("widht")
        .expect("the token is on the shown line");
    assert_eq!(
        caret.find('^'),
        Some(text_col),
        "caret under `widht`:\n{err}"
    );
}

#[test]
fn a_missing_file_fails() {
    let out = ivray(&["info", "/nonexistent/scene.iv"]);
    assert_eq!(out.status.code(), Some(1));
    let err = stderr(&out);
    assert!(err.starts_with("error: "), "{err}");
    assert!(err.contains("/nonexistent/scene.iv"), "{err}");
}

#[test]
fn render_writes_a_png_of_the_asked_size() {
    let dir = Scratch::new("cli", "render-png");
    let out = dir.join("lecture.png");
    let o = ivray(&[
        "render",
        lecture().to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--size",
        "40x30",
        "-q",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let bytes = std::fs::read(&out).expect("the PNG exists");
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    // IHDR: width and height are the first two big-endian words after the chunk type.
    assert_eq!(u32::from_be_bytes(bytes[16..20].try_into().unwrap()), 40);
    assert_eq!(u32::from_be_bytes(bytes[20..24].try_into().unwrap()), 30);
}

#[test]
fn render_to_stdout_is_the_same_png_for_any_thread_count() {
    let scene = lecture();
    let run = |threads: &str| {
        let o = ivray(&[
            "render",
            scene.to_str().unwrap(),
            "-o",
            "-",
            "--size",
            "48x48",
            "--spp",
            "4",
            "--sampler",
            "jittered",
            "--seed",
            "7",
            "--threads",
            threads,
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        o.stdout
    };
    let one = run("1");
    assert_eq!(&one[..4], b"\x89PNG");
    assert_eq!(one, run("2"), "the image depends on the thread count");
}

#[test]
fn render_refuses_a_bad_output_before_rendering() {
    let o = ivray(&["render", lecture().to_str().unwrap(), "-o", "out.xyz"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("out.xyz: unknown image extension"),
        "{}",
        stderr(&o)
    );
    let o = ivray(&[
        "render",
        lecture().to_str().unwrap(),
        "-o",
        "-",
        "--aov",
        "depth=d.png",
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("the depth AOV needs a float format"),
        "{}",
        stderr(&o)
    );
    assert!(
        o.stdout.is_empty(),
        "nothing is rendered when an output path is wrong"
    );
}

#[test]
fn render_of_a_scene_without_surfaces_says_why() {
    let o = ivray_stdin(
        &["render", "-", "-o", "-"],
        b"#Inventor V2.1 ascii\nSeparator { DrawStyle { style INVISIBLE } Cube { } }\n",
    );
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("no surfaces to render"),
        "{}",
        stderr(&o)
    );
    // Lines alone are drawn (by the overlay).
    let o = ivray_stdin(
        &["render", "-", "-o", "-"],
        b"#Inventor V2.1 ascii\nSeparator { Coordinate3 { point [ 0 0 0, 1 1 1 ] } LineSet { } }\n",
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
}

#[test]
fn short_polygons_flag_chooses_sgi_or_coin_reading() {
    // A big quad after an empty polygon `-1, -1`: SGI (the default) draws it, Coin (`end`)
    // ends the face set before it (a sphere out of view keeps the scene from being empty).
    // Flat shading on a white background.
    let scene = b"#Inventor V2.1 ascii
        PerspectiveCamera { position 0 0 5 }
        Coordinate3 { point [ -9 -9 0, 9 -9 0, 9 9 0, -9 9 0 ] }
        Material { diffuseColor 1 0 0 }
        IndexedFaceSet { coordIndex [ -1, -1, 0, 1, 2, 3, -1 ] }
        Translation { translation 100 0 0 } Sphere {}";
    let dir = Scratch::new("cli", "short-polygons");
    let run = |rule: &str| {
        let out = dir.join(&format!("{rule}.ppm"));
        let o = ivray_stdin(
            &[
                "render",
                "-",
                "-o",
                out.to_str().unwrap(),
                "--size",
                "8x8",
                "-s",
                "flat",
                "--background",
                "1,1,1",
                "--short-polygons",
                rule,
                "-q",
            ],
            scene,
        );
        assert!(o.status.success(), "{}", stderr(&o));
        let ppm = std::fs::read(&out).expect("the PPM exists");
        // Binary PPM: a text header, then the 8·8 RGB pixels.
        let pixels = ppm[ppm.len() - 8 * 8 * 3..].to_vec();
        (pixels, stderr(&o))
    };
    let (skip, skip_err) = run("skip");
    let (end, end_err) = run("end");
    assert!(
        skip.chunks(3).all(|p| p == [255, 0, 0]),
        "the quad covers the view"
    );
    assert!(end.chunks(3).all(|p| p == [255, 255, 255]), "nothing drawn");
    assert!(
        skip_err.contains("fewer than 3 indices skipped"),
        "{skip_err}"
    );
    assert!(end_err.contains("face set ended"), "{end_err}");
}
