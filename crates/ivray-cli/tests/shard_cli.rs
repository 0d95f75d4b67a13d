//! End-to-end tests of sharded renders and long renders through the binary: `render --tile`
//! and `--crop` then `merge` give the bytes of one whole render; `--frames`/`--frame` split an
//! orbit by frame; SIGINT and SIGTERM write the finished tiles as a partial file and exit
//! non-zero; `--progress json` prints parseable lines; bad input gets a clear error.
//!
//! The overlay (lines) case renders SGI's `simple/axis.iv`, which CI installs
//! (inventor-data); without it that test fails loudly.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::{stderr, workspace_root, Scratch, BIN};

fn example(name: &str) -> String {
    let path = workspace_root().join("examples").join(name);
    assert!(path.is_file(), "{} is missing", path.display());
    path.to_string_lossy().into_owned()
}

fn axis_model() -> String {
    let path = Path::new("/usr/share/inventor/data/models/simple/axis.iv");
    assert!(
        path.is_file(),
        "the sample models are missing: {} does not exist; install inventor-data \
         (tools/test.sh does)",
        path.display()
    );
    path.to_string_lossy().into_owned()
}

/// Runs `ivray` in `dir` and returns its output.
fn run_in(dir: &Path, args: &[&str]) -> Output {
    Command::new(BIN)
        .args(args)
        .current_dir(dir)
        .output()
        .expect("run ivray")
}

/// Runs `ivray` in `dir` and fails the test with its stderr unless it succeeds.
fn ok_in(dir: &Path, args: &[&str]) {
    let o = run_in(dir, args);
    assert!(o.status.success(), "ivray {args:?} failed: {}", stderr(&o));
}

/// Runs `ivray` in `dir`, expects it to fail, and returns its stderr.
fn fails_in(dir: &Path, args: &[&str]) -> String {
    let o = run_in(dir, args);
    assert!(!o.status.success(), "ivray {args:?} succeeded");
    let e = stderr(&o);
    assert!(e.contains("error"), "no error message for {args:?}: {e}");
    assert!(!e.contains("panicked"), "ivray {args:?} panicked: {e}");
    e
}

fn read(p: PathBuf) -> Vec<u8> {
    std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// Renders `scene` whole and as `shards` shards (`--tile I/N`), colour and each AOV, merges
/// each image to every output format, and compares the merged files with the whole render's.
fn tiles_merge_to_the_whole_render(
    tag: &str,
    scene: &str,
    flags: &[&str],
    aovs: &[&str],
    shards: u32,
) {
    let dir = Scratch::new("shard", tag);
    let d = &dir.0;
    for ext in ["pfm", "png", "exr"] {
        let out = format!("full.{ext}");
        let mut args = vec!["render", scene, "-q", "-o", &out];
        args.extend_from_slice(flags);
        let aov_args: Vec<String> = aovs.iter().map(|a| format!("{a}=full_{a}.{ext}")).collect();
        for a in &aov_args {
            // Depth and id need a float format: PNG gets only the colour.
            if ext != "png" || !(a.starts_with("depth") || a.starts_with("id")) {
                args.extend(["--aov", a.as_str()]);
            }
        }
        ok_in(d, &args);
    }
    for i in 0..shards {
        let tile = format!("{i}/{shards}");
        let out = format!("s{i}.exr");
        let mut args = vec!["render", scene, "-q", "--tile", &tile, "-o", &out];
        args.extend_from_slice(flags);
        let aov_args: Vec<String> = aovs.iter().map(|a| format!("{a}={a}{i}.exr")).collect();
        for a in &aov_args {
            args.extend(["--aov", a.as_str()]);
        }
        ok_in(d, &args);
    }
    let shard_names = |prefix: &str| -> Vec<String> {
        (0..shards)
            .rev()
            .map(|i| format!("{prefix}{i}.exr"))
            .collect()
    };
    for ext in ["pfm", "png", "exr"] {
        // Shards in reverse order: merge places them by their windows, not by the order given.
        let mut args = vec!["merge".to_string()];
        args.extend(shard_names("s"));
        args.extend(["-o".into(), format!("m.{ext}")]);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        ok_in(d, &args);
        assert!(
            read(d.join(format!("m.{ext}"))) == read(d.join(format!("full.{ext}"))),
            "{tag}: merged m.{ext} differs from full.{ext}"
        );
        for a in aovs {
            if ext == "png" && (*a == "depth" || *a == "id") {
                continue;
            }
            let mut args = vec!["merge".to_string()];
            args.extend(shard_names(a));
            args.extend(["-o".into(), format!("m_{a}.{ext}")]);
            let args: Vec<&str> = args.iter().map(String::as_str).collect();
            ok_in(d, &args);
            assert!(
                read(d.join(format!("m_{a}.{ext}"))) == read(d.join(format!("full_{a}.{ext}"))),
                "{tag}: merged {a} AOV in .{ext} differs from the whole render's"
            );
        }
    }
}

#[test]
fn tiles_of_a_phong_scene_with_aovs_merge_to_the_same_bytes() {
    // 72 rows are 5 tile rows: four shards of 1, 1, 1 and 2 rows, the last one clipped.
    tiles_merge_to_the_whole_render(
        "phong",
        &example("lecture.iv"),
        &["--size", "64x72"],
        &["depth", "normal"],
        4,
    );
}

#[test]
fn tiles_of_an_overlay_scene_jittered_merge_to_the_same_bytes() {
    tiles_merge_to_the_whole_render(
        "lines",
        &axis_model(),
        &[
            "--size",
            "64x64",
            "--spp",
            "4",
            "--sampler",
            "jittered",
            "--seed",
            "3",
        ],
        &["albedo"],
        4,
    );
}

#[test]
fn tiles_of_a_raytraced_scene_merge_to_the_same_bytes() {
    tiles_merge_to_the_whole_render(
        "raytrace",
        &example("raytrace.iv"),
        &[
            "--size",
            "48x64",
            "-s",
            "raytrace",
            "--spp",
            "2",
            "--sampler",
            "random",
            "--color",
            "linear",
        ],
        &["id", "depth"],
        4,
    );
}

#[test]
fn crops_off_the_tile_grid_merge_to_the_same_bytes() {
    let dir = Scratch::new("shard", "crops");
    let d = &dir.0;
    let scene = example("transparency.iv");
    let flags = ["--size", "50x40", "--spp", "4", "--sampler", "jittered"];
    let mut full = vec!["render", scene.as_str(), "-q", "-o", "full.png"];
    full.extend(flags);
    ok_in(d, &full);
    // Three crops that cut through tiles: a left strip and the right part in two.
    let crops = ["0,0,23,40", "23,0,50,7", "23,7,50,40"];
    for (i, c) in crops.iter().enumerate() {
        let out = format!("c{i}.exr");
        let mut args = vec!["render", scene.as_str(), "-q", "--crop", c, "-o", &out];
        args.extend(flags);
        ok_in(d, &args);
    }
    ok_in(d, &["merge", "c0.exr", "c1.exr", "c2.exr", "-o", "m.png"]);
    assert!(
        read(d.join("m.png")) == read(d.join("full.png")),
        "merged crops differ"
    );
    // A missing crop: the gap is named.
    let e = fails_in(d, &["merge", "c0.exr", "c2.exr", "-o", "m2.png"]);
    assert!(e.contains("missing") && e.contains("pixel 23,0"), "{e}");
    assert!(!d.join("m2.png").exists());
}

#[test]
fn frames_split_by_frame_are_the_frames_of_one_run() {
    let dir = Scratch::new("shard", "frames");
    let d = &dir.0;
    let scene = example("shapes.iv");
    ok_in(
        d,
        &[
            "render",
            &scene,
            "-q",
            "--size",
            "32x32",
            "--frames",
            "3",
            "-o",
            "f_%03d.pfm",
            "--aov",
            "depth=z%d.exr",
        ],
    );
    let mut names = dir.entries();
    names.sort();
    assert_eq!(
        names,
        [
            "f_000.pfm",
            "f_001.pfm",
            "f_002.pfm",
            "z0.exr",
            "z1.exr",
            "z2.exr"
        ]
    );
    assert!(
        read(d.join("f_000.pfm")) != read(d.join("f_001.pfm")),
        "the orbit does not move"
    );
    // Another process, one frame: the same bytes.
    ok_in(
        d,
        &[
            "render",
            &scene,
            "-q",
            "--size",
            "32x32",
            "--frames",
            "3",
            "--frame",
            "1",
            "-o",
            "g_%03d.pfm",
        ],
    );
    assert!(read(d.join("g_001.pfm")) == read(d.join("f_001.pfm")));
    assert!(!d.join("g_000.pfm").exists());
    // A range, and tiles of one frame merged.
    ok_in(
        d,
        &[
            "render", &scene, "-q", "--size", "32x32", "--frames", "3", "--frame", "1-2", "-o",
            "h_%d.pfm",
        ],
    );
    assert!(read(d.join("h_2.pfm")) == read(d.join("f_002.pfm")));
    for i in 0..2 {
        let tile = format!("{i}/2");
        let out = format!("t{i}_%d.exr");
        ok_in(
            d,
            &[
                "render", &scene, "-q", "--size", "32x32", "--frames", "3", "--frame", "2",
                "--tile", &tile, "-o", &out,
            ],
        );
    }
    ok_in(d, &["merge", "t0_2.exr", "t1_2.exr", "-o", "t.pfm"]);
    assert!(read(d.join("t.pfm")) == read(d.join("f_002.pfm")));
    // Shards of different frames are different renders.
    ok_in(
        d,
        &[
            "render", &scene, "-q", "--size", "32x32", "--frames", "3", "--frame", "1", "--tile",
            "1/2", "-o", "u_%d.exr",
        ],
    );
    let e = fails_in(d, &["merge", "t0_2.exr", "u_1.exr", "-o", "bad.pfm"]);
    assert!(e.contains("another render"), "{e}");
    // Bad frame flags.
    let e = fails_in(
        d,
        &[
            "render", &scene, "--size", "32x32", "--frames", "3", "--frame", "3", "-o", "x_%d.png",
        ],
    );
    assert!(e.contains("numbered 0 to 2"), "{e}");
    let e = fails_in(
        d,
        &[
            "render", &scene, "--size", "32x32", "--frames", "3", "-o", "x.png",
        ],
    );
    assert!(e.contains("needs a frame number"), "{e}");
    let e = fails_in(
        d,
        &[
            "render",
            &scene,
            "--size",
            "32x32",
            "--frames",
            "3",
            "-o",
            "x_%d_%d.png",
        ],
    );
    assert!(e.contains("more than one"), "{e}");
    let e = fails_in(d, &["render", &scene, "--frames", "0", "-o", "x_%d.png"]);
    assert!(e.contains("frames"), "{e}");
    let e = fails_in(
        d,
        &[
            "render", &scene, "--frames", "2", "--eye", "0,0,5", "-o", "x_%d.png",
        ],
    );
    assert!(e.contains("--eye"), "{e}");
    let e = fails_in(d, &["render", &scene, "--frame", "1", "-o", "x_%d.png"]);
    assert!(e.contains("--frames"), "{e}");
}

#[test]
fn bad_shards_and_bad_tiles_get_clear_errors() {
    let dir = Scratch::new("shard", "bad");
    let d = &dir.0;
    let scene = example("lecture.iv");
    let sz = ["--size", "40x40"];
    let render = |extra: &[&str]| -> Vec<String> {
        let mut v: Vec<String> = vec!["render".into(), scene.clone(), "-q".into()];
        v.extend(sz.iter().map(|s| s.to_string()));
        v.extend(extra.iter().map(|s| s.to_string()));
        v
    };
    for (flags, want) in [
        (vec!["--tile", "5/4", "-o", "x.exr"], "does not exist"),
        (vec!["--tile", "0/0", "-o", "x.exr"], "at least 1"),
        (vec!["--tile", "a/4", "-o", "x.exr"], "bad shard index"),
        (vec!["--tile", "0/4", "-o", "x.exr"], "at most 3"),
        (
            vec!["--crop", "0,0,41,10", "-o", "x.exr"],
            "reaches past the 40×40",
        ),
        (vec!["--crop", "5,5,5,10", "-o", "x.exr"], "empty"),
        (vec!["--crop", "1,2,3", "-o", "x.exr"], "X0,Y0,X1,Y1"),
        (vec!["--tile", "0/2", "-o", "x.pfm"], "written as .exr"),
        (
            vec!["--tile", "0/2", "-o", "x.exr", "--aov", "normal=n.png"],
            "written as .exr",
        ),
        (
            vec!["--tile", "0/2", "--crop", "0,0,1,1", "-o", "x.exr"],
            "cannot be used with",
        ),
    ] {
        let e = fails_in(d, &strs(&render(&flags)));
        assert!(e.contains(want), "{flags:?}: wanted `{want}` in: {e}");
    }
    assert!(
        dir.entries().is_empty(),
        "a failed render wrote {:?}",
        dir.entries()
    );
    ok_in(d, &strs(&render(&["--tile", "0/2", "-o", "a0.exr"])));
    ok_in(d, &strs(&render(&["--tile", "1/2", "-o", "a1.exr"])));
    ok_in(
        d,
        &strs(&render(&["--tile", "1/2", "-o", "b1.exr", "--spp", "4"])),
    );
    ok_in(
        d,
        &strs(&render(&[
            "--tile", "1/2", "-o", "l1.exr", "--color", "linear",
        ])),
    );
    ok_in(
        d,
        &[
            "render", &scene, "-q", "--size", "40x48", "--tile", "1/2", "-o", "big1.exr",
        ],
    );
    ok_in(d, &strs(&render(&["-o", "whole.exr"])));
    ok_in(d, &strs(&render(&["-o", "whole.png"])));
    std::fs::write(d.join("junk.exr"), b"v/1\x01 not really").expect("write junk");
    for (args, want) in [
        (
            vec!["merge", "a0.exr", "b1.exr", "-o", "m.png"],
            "another render",
        ),
        (vec!["merge", "a0.exr", "l1.exr", "-o", "m.png"], "--color"),
        (vec!["merge", "a0.exr", "big1.exr", "-o", "m.png"], "40×48"),
        (
            vec!["merge", "a0.exr", "a0.exr", "a1.exr", "-o", "m.png"],
            "given twice",
        ),
        (vec!["merge", "a0.exr", "-o", "m.png"], "missing"),
        (
            vec!["merge", "a0.exr", "whole.exr", "-o", "m.png"],
            "no ivrayRender",
        ),
        (
            vec!["merge", "a0.exr", "whole.png", "-o", "m.png"],
            "not an OpenEXR",
        ),
        (
            vec!["merge", "a0.exr", "junk.exr", "-o", "m.png"],
            "not a shard",
        ),
        (
            vec!["merge", "a0.exr", "nothere.exr", "-o", "m.png"],
            "cannot read",
        ),
        (
            vec!["merge", "a0.exr", "a1.exr", "-o", "m.jpg"],
            "unknown image extension",
        ),
        (vec!["merge", "-o", "m.png"], "required"),
    ] {
        let e = fails_in(d, &args);
        assert!(e.contains(want), "{args:?}: wanted `{want}` in: {e}");
    }
    assert!(!d.join("m.png").exists(), "a failed merge wrote m.png");
    ok_in(d, &["merge", "a1.exr", "a0.exr", "-o", "m.png"]);
    assert!(read(d.join("m.png")) == read(d.join("whole.png")));
}

/// The strings of `v` as `&str`s.
fn strs(v: &[String]) -> Vec<&str> {
    v.iter().map(String::as_str).collect()
}

/// Parses every line of `text` as a JSON object.
fn json_lines(text: &str) -> Vec<serde_json::Value> {
    text.lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("not a JSON line: `{l}`: {e}")))
        .collect()
}

#[test]
fn progress_json_lines_parse_and_add_up() {
    let dir = Scratch::new("shard", "json");
    let d = &dir.0;
    let scene = example("lecture.iv");
    let o = run_in(
        d,
        &[
            "render",
            &scene,
            "--size",
            "64x48",
            "--progress",
            "json",
            "--tile",
            "1/3",
            "--frames",
            "2",
            "-o",
            "x%d.exr",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let lines = json_lines(&stderr(&o));
    let events: Vec<&str> = lines
        .iter()
        .map(|l| l["event"].as_str().expect("an event"))
        .collect();
    assert_eq!(events.first(), Some(&"start"));
    assert_eq!(events.last(), Some(&"end"));
    // Per frame: start, progress…, end; one tile row of 64 pixels: 1024 pixels.
    for frame in 0..2u64 {
        let of: Vec<&serde_json::Value> = lines.iter().filter(|l| l["frame"] == frame).collect();
        assert_eq!(
            of.first().map(|l| &l["event"]),
            Some(&"start".into()),
            "{of:?}"
        );
        assert_eq!(of[0]["pixels"], 1024);
        assert_eq!(of[0]["frames"], 2);
        assert_eq!(of[0]["window"], serde_json::json!([0, 16, 64, 32]));
        let end = of.last().expect("an end line");
        assert_eq!(end["event"], "end");
        assert_eq!(end["status"], "done");
        assert_eq!(end["pixels_done"], 1024);
        assert_eq!(end["outputs"], serde_json::json!([format!("x{frame}.exr")]));
        let done: Vec<u64> = of
            .iter()
            .filter(|l| l["event"] == "progress")
            .map(|l| l["pixels_done"].as_u64().expect("pixels_done"))
            .collect();
        assert!(
            !done.is_empty() && done.windows(2).all(|w| w[0] < w[1]),
            "{done:?}"
        );
        assert_eq!(done.last(), Some(&1024));
        assert!(of
            .iter()
            .all(|l| l["event"] == "start" || l["elapsed_s"].as_f64().is_some()));
    }
    // The bar's default stays off a pipe; `none` prints nothing at all.
    let o = run_in(
        d,
        &[
            "render",
            &scene,
            "--size",
            "16x16",
            "--progress",
            "none",
            "-o",
            "y.png",
        ],
    );
    assert!(o.status.success() && o.stderr.is_empty(), "{}", stderr(&o));
}

/// Starts a long render (one thread, many samples) with JSON progress, waits for its first
/// progress line, sends `signal`, and returns its exit status, stderr and the time the
/// signal took to stop it.
fn interrupt(
    dir: &Path,
    signal: libc::c_int,
    extra: &[&str],
) -> (std::process::ExitStatus, String, Duration) {
    let scene = example("lecture.iv");
    let mut args = vec![
        "render",
        scene.as_str(),
        "--size",
        "512x512",
        "--spp",
        "64",
        "--threads",
        "1",
        "--progress",
        "json",
    ];
    args.extend_from_slice(extra);
    let mut child = Command::new(BIN)
        .args(&args)
        .current_dir(dir)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start ivray");
    let mut reader = BufReader::new(child.stderr.take().expect("stderr is piped"));
    let mut text = String::new();
    loop {
        let mut line = String::new();
        let n = reader.read_line(&mut line).expect("read stderr");
        assert!(n > 0, "ivray ended before any progress: {text}");
        text.push_str(&line);
        if line.contains("\"progress\"") {
            break;
        }
    }
    let sent = Instant::now();
    let pid = libc::pid_t::try_from(child.id()).expect("a pid fits pid_t");
    // SAFETY: kill(2) only sends a signal; `pid` is our own child, still running (not
    // waited for, so its id cannot have been reused).
    let sent_ok = unsafe { libc::kill(pid, signal) } == 0;
    assert!(sent_ok, "kill({pid}, {signal}) failed");
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut reader, &mut rest).expect("read stderr");
    text.push_str(&rest);
    let status = child.wait().expect("ivray ends");
    (status, text, sent.elapsed())
}

#[test]
fn sigint_writes_the_finished_tiles_as_a_partial_file_and_fails() {
    let dir = Scratch::new("shard", "sigint");
    let d = &dir.0;
    let (status, text, took) =
        interrupt(d, libc::SIGINT, &["-o", "out.pfm", "--aov", "depth=z.exr"]);
    assert_eq!(status.code(), Some(1), "{text}");
    assert!(took < Duration::from_secs(30), "took {took:?} to stop");
    assert!(
        text.contains("error: interrupted:") && text.contains("out.partial.pfm"),
        "{text}"
    );
    let mut names = dir.entries();
    names.sort();
    // Nothing under the names asked for, no temporary files: the partial files only.
    assert_eq!(names, ["out.partial.pfm", "z.partial.exr"]);
    let pfm = read(d.join("out.partial.pfm"));
    let header = b"PF\n512 512\n-1.0\n";
    assert!(pfm.starts_with(header));
    assert_eq!(pfm.len(), header.len() + 512 * 512 * 12);
    // The top rows (stored last) are rendered, the bottom rows (stored first) are black.
    let values: Vec<f32> = pfm[header.len()..]
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    // One worker takes the tiles in order, so the last row of tiles was never started.
    assert!(
        values[..512 * 3].iter().all(|&v| v == 0.0),
        "the last row was rendered"
    );
    let json: Vec<serde_json::Value> = text
        .lines()
        .filter(|l| l.starts_with('{'))
        .map(|l| serde_json::from_str(l).expect("a JSON line"))
        .collect();
    let end = json.last().expect("an end line");
    assert_eq!(end["event"], "end");
    assert_eq!(end["status"], "interrupted");
    let done = end["tiles_done"].as_u64().expect("tiles_done");
    assert!((1..1024).contains(&done), "{end}");
    // The depth AOV says, inside the file, that it is partial.
    let z = read(d.join("z.partial.exr"));
    let z_text = String::from_utf8_lossy(&z[..z.len().min(4096)]).into_owned();
    assert!(
        z_text.contains(&format!("interrupted with {done} of 1024 tiles")),
        "no partial note in the EXR"
    );
}

#[test]
fn sigterm_of_a_shard_writes_a_partial_shard_that_merge_refuses() {
    let dir = Scratch::new("shard", "sigterm");
    let d = &dir.0;
    let (status, text, _) = interrupt(d, libc::SIGTERM, &["--tile", "0/2", "-o", "s0.exr"]);
    assert_eq!(status.code(), Some(1), "{text}");
    assert!(text.contains("interrupted"), "{text}");
    assert_eq!(dir.entries(), ["s0.partial.exr"]);
    let e = fails_in(d, &["merge", "s0.partial.exr", "-o", "m.png"]);
    assert!(e.contains("partial shard"), "{e}");
}
