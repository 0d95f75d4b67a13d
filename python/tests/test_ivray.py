"""Tests of the Python module `ivray` against the `ivray` command.

The command's binary is $IVRAY_BIN, else target/debug/ivray of this checkout (tools/test.sh
runs `cargo test` first, which builds it). Tests that use SGI's sample models need the
`inventor-data` package and fail, naming it, when it is missing.
"""

import os
import pathlib
import signal
import subprocess
import threading
import time
import warnings

import numpy as np
import pytest

import ivray

REPO = pathlib.Path(__file__).resolve().parents[2]
EXAMPLES = REPO / "examples"
LECTURE = EXAMPLES / "lecture.iv"
RAYTRACE = EXAMPLES / "raytrace.iv"
SGI_MODELS = pathlib.Path("/usr/share/inventor/data/models")


def cli():
    """The `ivray` command to compare with; a loud failure when it has not been built."""
    path = pathlib.Path(os.environ.get("IVRAY_BIN", REPO / "target" / "debug" / "ivray"))
    if not path.is_file():
        pytest.fail(
            f"the ivray command is not at {path}: build it with `cargo build -p ivray-cli` "
            "(tools/test.sh does) or set IVRAY_BIN"
        )
    return str(path)


def sgi_model(name):
    """A sample model of SGI's inventor-data package; fails loudly when it is missing."""
    path = SGI_MODELS / name
    if not path.is_file():
        pytest.fail(f"{path} is missing: install SGI's sample models (apt-get install inventor-data)")
    return path


def read_pfm(path):
    """A PFM file as a float32 array (H, W, C) or (H, W), rows from the top."""
    data = pathlib.Path(path).read_bytes()
    parts = data.split(b"\n", 3)
    tag, size, scale, pixels = parts
    width, height = (int(v) for v in size.split())
    channels = {b"PF": 3, b"Pf": 1}[tag]
    dtype = "<f4" if float(scale) < 0 else ">f4"
    array = np.frombuffer(pixels, dtype=dtype).reshape(height, width, channels)[::-1]
    array = array.astype(np.float32)
    return array[:, :, 0] if channels == 1 else array


def cli_render(tmp_path, scene, flags, aovs=()):
    """Runs `ivray render SCENE FLAGS -o color.pfm [--aov k=k.pfm]...`; returns the arrays."""
    out = tmp_path / "color.pfm"
    cmd = [cli(), "render", str(scene), "-o", str(out), "--quiet", *flags]
    for aov in aovs:
        cmd += ["--aov", f"{aov}={tmp_path / aov}.pfm"]
    subprocess.run(cmd, check=True, capture_output=True)
    color = read_pfm(out)
    return color, {aov: read_pfm(tmp_path / f"{aov}.pfm") for aov in aovs}


def test_render_returns_a_float32_image_of_height_width_3():
    image = ivray.render(LECTURE, size=(64, 48))
    assert image.shape == (48, 64, 3)
    assert image.dtype == np.float32
    assert image.flags.writeable and image.flags.c_contiguous
    assert 0.0 <= image.min() and image.max() <= 1.0
    # A picture, not a flat fill: the three shapes and the black background.
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 20
    assert (image == 0).all(axis=2).any()


# Each case: the keyword arguments of ivray.render and the same thing as `ivray render` flags.
CASES = [
    (LECTURE, {}, []),
    (LECTURE, {"size": (40, 30), "shading": "flat"}, ["--size", "40x30", "-s", "flat"]),
    (
        LECTURE,
        {"size": (48, 32), "camera": {"azimuth": 35, "elevation": -20}},
        ["--size", "48x32", "--azimuth", "35", "--elevation", "-20"],
    ),
    (
        LECTURE,
        {"size": (32, 32), "camera": {"eye": (3, 4, 10), "look_at": (0, 0.5, 0), "fov": 30}},
        ["--size", "32x32", "--eye", "3,4,10", "--look-at", "0,0.5,0", "--fov", "30"],
    ),
    (
        LECTURE,
        {"size": (32, 24), "spp": 4, "sampler": "jittered", "seed": 7, "color": "linear",
         "background": (0.2, 0.3, 0.4)},
        ["--size", "32x24", "--spp", "4", "--sampler", "jittered", "--seed", "7",
         "--color", "linear", "--background", "0.2,0.3,0.4"],
    ),
    (
        RAYTRACE,
        {"size": (40, 30), "shading": "raytrace", "spp": 2, "sampler": "random", "seed": 3,
         "max_depth": 3, "min_weight": 0.01},
        ["--size", "40x30", "-s", "raytrace", "--spp", "2", "--sampler", "random", "--seed", "3",
         "--max-depth", "3", "--min-weight", "0.01"],
    ),
    (LECTURE, {"size": (24, 24), "headlight": False, "shading": "p"},
     ["--size", "24x24", "--no-headlight"]),
]


@pytest.mark.parametrize("scene,kwargs,flags", CASES)
def test_render_holds_the_numbers_the_cli_writes_to_pfm(tmp_path, scene, kwargs, flags):
    expected, _ = cli_render(tmp_path, scene, flags)
    image = ivray.render(scene, **kwargs)
    assert image.shape == expected.shape
    np.testing.assert_array_equal(image, expected)


def test_aovs_hold_the_numbers_of_the_cli_aov_files(tmp_path):
    names = ["depth", "normal", "id", "albedo"]
    color, files = cli_render(tmp_path, LECTURE, ["--size", "40x30"], aovs=names)
    image, aovs = ivray.render(LECTURE, size=(40, 30), aovs=names)
    np.testing.assert_array_equal(image, color)
    assert sorted(aovs) == sorted(names)
    assert aovs["depth"].shape == (30, 40) and aovs["depth"].dtype == np.float32
    assert aovs["id"].shape == (30, 40) and aovs["id"].dtype == np.int32
    assert aovs["normal"].shape == (30, 40, 3) and aovs["albedo"].shape == (30, 40, 3)
    for name in names:
        np.testing.assert_array_equal(aovs[name].astype(np.float32), files[name])
    # Misses: depth +inf and id -1 together; hits name the instances of the scene.
    miss = aovs["id"] == -1
    assert miss.any() and (~miss).any()
    assert np.isinf(aovs["depth"][miss]).all() and np.isfinite(aovs["depth"][~miss]).all()
    scene = ivray.Scene.load(LECTURE)
    labels = {scene.instance_label(int(i)) for i in np.unique(aovs["id"][~miss])}
    assert labels == {"Sphere", "Cube", "IndexedFaceSet"}, labels
    assert scene.instance_label(-1) == "instance -1 (unknown)"


def test_a_single_aov_name_and_the_image_without_aovs():
    image, aovs = ivray.render(LECTURE, size=(16, 12), aovs="depth")
    assert list(aovs) == ["depth"]
    assert isinstance(ivray.render(LECTURE, size=(16, 12), aovs=[]), np.ndarray)


def test_scene_load_renders_many_views_that_differ():
    scene = ivray.Scene.load(LECTURE)
    assert scene.camera_source == "scene"
    views = [scene.render(size=(48, 36), camera={"azimuth": a}) for a in (0, 60, 120, 180)]
    for i, a in enumerate(views):
        for b in views[i + 1:]:
            assert not np.array_equal(a, b)
    # Each view is what a one-call render with the same camera gives.
    np.testing.assert_array_equal(views[1], ivray.render(LECTURE, size=(48, 36), camera={"azimuth": 60}))
    # Without a camera, the scene's own (as ivray render uses it).
    np.testing.assert_array_equal(scene.render(size=(48, 36)), ivray.render(LECTURE, size=(48, 36)))
    # An object with the attributes works as the dict does.
    class Cam:
        eye = (0, 2, 9)
        fov = 40
    np.testing.assert_array_equal(
        scene.render(size=(24, 24), camera=Cam()),
        scene.render(size=(24, 24), camera={"eye": (0, 2, 9), "fov": 40}),
    )
    # Another aspect ratio is another view-all, from the same loaded scene.
    assert scene.render(size=(30, 60)).shape == (60, 30, 3)


def test_the_image_does_not_depend_on_threads():
    a = ivray.render(RAYTRACE, size=(32, 24), shading="raytrace", threads=1)
    b = ivray.render(RAYTRACE, size=(32, 24), shading="raytrace", threads=3)
    np.testing.assert_array_equal(a, b)


def test_rendering_releases_the_gil():
    scene = ivray.Scene.load(RAYTRACE)
    done = threading.Event()
    result = {}

    def work():
        result["image"] = scene.render(size=(160, 120), spp=16, shading="raytrace", threads=1)
        done.set()

    ticks = 0
    thread = threading.Thread(target=work)
    start = time.perf_counter()
    thread.start()
    while not done.is_set():
        ticks += 1
        time.sleep(0.001)
    thread.join()
    elapsed = time.perf_counter() - start
    assert result["image"].shape == (120, 160, 3)
    # With the GIL held for the whole render this loop would run about once.
    assert elapsed > 0.05, "the render was too quick to tell"
    assert ticks > 10, f"the main thread ran {ticks} times in {elapsed:.2f} s of rendering"


def test_ctrl_c_stops_a_render():
    scene = ivray.Scene.load(RAYTRACE)
    # SIGINT to this process while the render runs, as Ctrl-C in a terminal or a notebook's
    # interrupt sends it: the render stops at its next tile and KeyboardInterrupt propagates.
    timer = threading.Timer(0.3, lambda: os.kill(os.getpid(), signal.SIGINT))
    start = time.perf_counter()
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            # Minutes of work on one thread when not stopped.
            scene.render(size=(1024, 1024), spp=256, shading="raytrace", threads=1)
    finally:
        timer.cancel()
    elapsed = time.perf_counter() - start
    assert elapsed < 10, f"the render took {elapsed:.1f} s to stop"
    # The scene is still usable afterwards.
    assert scene.render(size=(8, 6)).shape == (6, 8, 3)


def test_text_bytes_and_pathlike_inputs_give_the_same_image(tmp_path):
    text = LECTURE.read_text()
    by_path = ivray.render(str(LECTURE), size=(32, 24))
    np.testing.assert_array_equal(ivray.render(LECTURE, size=(32, 24)), by_path)
    np.testing.assert_array_equal(ivray.render(text, size=(32, 24)), by_path)
    np.testing.assert_array_equal(ivray.render(text.encode(), size=(32, 24)), by_path)
    # A binary file as bytes: read as the command reads it.
    binary = sgi_model("diamond.iv")
    np.testing.assert_array_equal(
        ivray.render(binary.read_bytes(), size=(24, 24)), ivray.render(binary, size=(24, 24))
    )


def test_read_gives_classes_fields_def_names_and_shared_nodes():
    doc = ivray.read(
        "#Inventor V2.1 ascii\n"
        "DEF top Separator {\n"
        "  Material { diffuseColor [ 1 0 0, 0 1 0 ] transparency 0.5 }\n"
        "  DEF ball+0 Sphere { radius 2.5 }\n"
        "  DrawStyle { style LINES }\n"
        "  Coordinate3 { point [ 0 0 0, 1 0 0, 0 1 0 ] }\n"
        "  IndexedFaceSet { coordIndex [ 0, 1, 2, -1 ] }\n"
        "  Info { string \"caf\u00e9\" }\n"
        "  Separator { USE ball+0 }\n"
        "}\n"
    )
    assert doc.header == "#Inventor V2.1 ascii"
    assert (doc.format, doc.version, doc.encoding, doc.gzipped) == ("Inventor", 21, "ascii", False)
    assert doc.path is None
    (top,) = doc.roots
    assert top.class_name == "Separator" and top.name == "top"
    classes = [c.class_name for c in top.children]
    assert classes == ["Material", "Sphere", "DrawStyle", "Coordinate3", "IndexedFaceSet", "Info", "Separator"]
    material, ball, style, coords, faces, info, inner = top.children
    assert material.fields == {"diffuseColor": [(1.0, 0.0, 0.0), (0.0, 1.0, 0.0)], "transparency": [0.5]}
    assert material.field_types == {"diffuseColor": "MFColor", "transparency": "MFFloat"}
    assert ball.fields == {"radius": 2.5} and ball.def_name == "ball+0" and ball.name == "ball"
    assert style.fields == {"style": "LINES"}
    assert coords.fields["point"][1] == (1.0, 0.0, 0.0)
    assert faces.fields == {"coordIndex": [0, 1, 2, -1]}
    assert info.fields == {"string": "caf\u00e9"}
    # A string that is not UTF-8 (Latin-1, as old files have) comes back as its bytes.
    latin = ivray.read(b'#Inventor V2.1 ascii\nInfo { string "caf\xe9" }\n')
    assert latin.roots[0].fields == {"string": b"caf\xe9"}
    # USE is the same object, not a copy.
    assert inner.children[0] is ball
    assert doc.defs["ball"] is ball and doc.defs["top"] is top
    assert [n.class_name for n in doc.find("Sphere")] == ["Sphere"]
    assert doc.find(name="ball") == [ball]
    assert len(doc.nodes) == 8
    assert "Sphere" in repr(ball) and "ball" in repr(ball)


def test_read_a_binary_sample_and_its_header():
    doc = ivray.read(sgi_model("diamond.iv"))
    assert doc.encoding == "binary" and doc.version == 21
    assert doc.path.endswith("diamond.iv")
    assert doc.nodes and all(isinstance(n, ivray.Node) for n in doc.nodes)


@pytest.mark.parametrize("scene", [LECTURE, RAYTRACE, "bird.iv", "diamond.iv", "chair.iv"])
def test_cat_is_what_the_cli_prints(scene):
    path = scene if isinstance(scene, pathlib.Path) else sgi_model(scene)
    expected = subprocess.run([cli(), "cat", str(path)], check=True, capture_output=True).stdout
    text = ivray.cat(path)
    assert text.startswith("#Inventor V2.1 ascii\n")
    assert text.encode("utf-8", "surrogateescape") == expected


def truncated(tmp_path, source, length, suffix=".iv"):
    path = tmp_path / f"truncated{suffix}"
    path.write_bytes(source.read_bytes()[:length])
    return path


def cli_error(*args):
    """The command's error message (what follows `error: `) for `ivray ARGS`."""
    run = subprocess.run([cli(), *args], capture_output=True)
    assert run.returncode == 1, run
    stderr = run.stderr.decode()
    assert stderr.startswith("error: "), stderr
    return stderr[len("error: "):].rstrip("\n")


@pytest.mark.parametrize("call", ["render", "load", "read", "cat"])
def test_a_truncated_file_raises_parse_error_with_file_line_column(tmp_path, call):
    source = LECTURE.read_bytes()
    cut = source.index(b"diffuseColor") + len(b"diffuseColor 0.8")
    path = truncated(tmp_path, LECTURE, cut)
    functions = {
        "render": lambda: ivray.render(path, size=(8, 8)),
        "load": lambda: ivray.Scene.load(path),
        "read": lambda: ivray.read(path),
        "cat": lambda: ivray.cat(path),
    }
    with pytest.raises(ivray.ParseError) as info:
        functions[call]()
    e = info.value
    assert isinstance(e, ValueError)
    assert e.file == str(path)
    assert e.line == source[:cut].count(b"\n") + 1
    assert e.column == cut - source[:cut].rindex(b"\n")
    assert e.offset == cut
    assert "ends" in e.reason or "end of file" in e.reason, e.reason
    # The message is the command's, place, offending line and caret included.
    assert str(e) == e.message == cli_error("cat", str(path))
    assert e.message.startswith(f"{path}:{e.line}:{e.column}: ")
    assert e.message.rstrip().endswith("^")


def test_a_truncated_binary_file_has_an_offset_and_no_line(tmp_path):
    binary = sgi_model("diamond.iv")
    path = truncated(tmp_path, binary, binary.stat().st_size // 2)
    with pytest.raises(ivray.ParseError) as info:
        ivray.read(path)
    e = info.value
    assert e.line is None and e.column is None and isinstance(e.offset, int)
    assert str(e) == cli_error("cat", str(path))


def test_errors_in_text_and_in_includes_name_their_place(tmp_path):
    with pytest.raises(ivray.ParseError) as info:
        ivray.read("#Inventor V2.1 ascii\nSeparator {\n  Cube { depth 2 bogus 1 }\n}\n")
    e = info.value
    assert (e.file, e.line, e.column) == (None, 3, 18)
    assert "no field `bogus`" in e.reason
    inner = tmp_path / "inner.iv"
    inner.write_text("#Inventor V2.1 ascii\nSphere { radius oops }\n")
    outer = tmp_path / "outer.iv"
    outer.write_text('#Inventor V2.1 ascii\nSeparator { File { name "inner.iv" } }\n')
    with pytest.raises(ivray.ParseError) as info:
        ivray.render(outer, size=(8, 8))
    e = info.value
    assert e.file == str(inner) and e.line == 2 and e.column == 17
    assert e.included_from == [str(outer)]
    assert str(e) == cli_error("cat", str(outer))


def test_missing_files_scene_errors_and_warnings(tmp_path):
    with pytest.raises(FileNotFoundError) as info:
        ivray.render(tmp_path / "nope.iv")
    assert info.value.filename == str(tmp_path / "nope.iv")
    # A scene's text without its header reads as a path, and the message says why.
    with pytest.raises(FileNotFoundError, match="must start with #Inventor"):
        ivray.read("Separator { Cube { } }")
    with pytest.raises(ivray.SceneError, match="no surfaces"):
        ivray.render("#Inventor V2.1 ascii\nSeparator { }")
    assert issubclass(ivray.SceneError, ValueError)
    with pytest.warns(ivray.SceneWarning, match="unknown node class Foo"):
        scene = ivray.Scene.load("#Inventor V2.1 ascii\nSeparator { Foo { fields [ SFFloat a ] a 1 } Cube { } }")
    assert any("Foo" in w for w in scene.warnings)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ivray.render(LECTURE, size=(4, 4))  # no warning for a clean scene


BAD_ARGUMENTS = [
    ({"size": (0, 10)}, ValueError, "width"),
    ({"size": (10, -1)}, ValueError, "height"),
    ({"size": (64,)}, ValueError, "size"),
    ({"size": "64x48"}, TypeError, "size"),
    ({"size": (6.5, 4)}, TypeError, "width"),
    ({"size": (10**30, 4)}, ValueError, "width"),
    ({"size": (100000, 100000)}, ValueError, "pixels"),
    ({"spp": 0}, ValueError, "spp"),
    ({"spp": 1.5}, TypeError, "spp"),
    ({"spp": True}, TypeError, "spp"),
    ({"shading": "fancy"}, ValueError, "shading"),
    ({"shading": 3}, TypeError, "shading"),
    ({"sampler": "sobol"}, ValueError, "sampler"),
    ({"color": "srgb"}, ValueError, "color"),
    ({"seed": -1}, ValueError, "seed"),
    ({"seed": 2**64}, ValueError, "seed"),
    ({"threads": 0}, ValueError, "threads"),
    ({"threads": "4"}, TypeError, "threads"),
    ({"max_depth": 1000}, ValueError, "max_depth"),
    ({"min_weight": -0.5}, ValueError, "min_weight"),
    ({"min_weight": float("nan")}, ValueError, "min_weight"),
    ({"background": (1, 2)}, ValueError, "background"),
    ({"background": "red"}, TypeError, "background"),
    ({"aovs": ["bogus"]}, ValueError, "aovs"),
    ({"aovs": 5}, TypeError, "aovs"),
    ({"camera": 5}, TypeError, "camera"),
    ({"camera": {"eyes": (0, 0, 5)}}, ValueError, "unknown key"),
    ({"camera": {"eye": (1, 2)}}, ValueError, "eye"),
    ({"camera": {"eye": (float("inf"), 0, 0)}}, ValueError, "eye"),
    ({"camera": {"eye": ("a", 0, 0)}}, TypeError, "eye"),
    ({"camera": {"look_at": (0, 0, 0)}}, ValueError, "look_at"),
    ({"camera": {"eye": (0, 0, 5), "azimuth": 10}}, ValueError, "not both"),
    ({"camera": {"fov": 200}}, ValueError, "fov"),
    ({"camera": {"eye": (0, 0, 0), "look_at": (0, 0, 0)}}, ivray.SceneError, "camera"),
    ({"short_polygons": "maybe"}, ValueError, "short_polygons"),
    ({"search_paths": "dir"}, TypeError, "search_paths"),
    ({"size": (8, 8), "unknown_option": 1}, TypeError, "unknown_option"),
]


@pytest.mark.parametrize("kwargs,error,words", BAD_ARGUMENTS)
def test_bad_arguments_raise_type_or_value_errors_naming_them(kwargs, error, words):
    with pytest.raises(error, match=words):
        ivray.render(LECTURE, **kwargs)


def test_render_options_are_checked_before_the_scene_is_read(tmp_path):
    # A typo in an option is reported before the load (a missing file would say otherwise).
    missing = tmp_path / "missing.iv"
    with pytest.raises(ValueError, match="width"):
        ivray.render(missing, size=(0, 4))
    with pytest.raises(ValueError, match="shading"):
        ivray.render(missing, shading="phongg")
    with pytest.raises(FileNotFoundError):
        ivray.render(missing, size=(4, 4))


def test_bad_scene_arguments():
    for bad in (42, None, 3.5, ["examples/lecture.iv"]):
        with pytest.raises(TypeError, match="scene"):
            ivray.render(bad)
        with pytest.raises(TypeError, match="scene"):
            ivray.read(bad)
    with pytest.raises(TypeError):
        ivray.render(LECTURE, (64, 48))  # options are keyword-only


def test_damaged_files_raise_exceptions_never_panics(tmp_path):
    # Every truncation point class of a text file and a binary one, and bytes flipped: each
    # call either works or raises an ordinary exception. A Rust panic would arrive as
    # pyo3's PanicException, a BaseException that `except Exception` does not catch.
    sources = [LECTURE.read_bytes(), sgi_model("diamond.iv").read_bytes(), RAYTRACE.read_bytes()]
    rng = np.random.default_rng(1)
    cases = []
    for data in sources:
        for cut in rng.integers(0, len(data), 12):
            cases.append(data[:cut])
        for _ in range(12):
            damaged = bytearray(data)
            for at in rng.integers(0, len(data), 4):
                damaged[at] = int(rng.integers(0, 256))
            cases.append(bytes(damaged))
    cases += [b"", b"#Inventor", b"#Inventor V2.1 ascii\n" + b"Separator { " * 5000, b"\x1f\x8b\x08garbage"]
    outcomes = {"ok": 0}
    for data in cases:
        for call in (lambda d: ivray.render(d, size=(8, 6)), ivray.read, ivray.cat):
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    call(data)
                outcomes["ok"] += 1
            except (ivray.ParseError, ivray.SceneError, ValueError) as e:
                outcomes[type(e).__name__] = outcomes.get(type(e).__name__, 0) + 1
    assert outcomes.get("ParseError", 0) > 20, outcomes


def test_every_public_name_is_documented():
    assert ivray.__version__
    assert ivray.__doc__ and "render" in ivray.__doc__
    for name in ivray.__all__:
        if name == "__version__":
            continue
        obj = getattr(ivray, name)
        assert obj.__doc__ and len(obj.__doc__) > 40, name
    for cls, methods in [
        (ivray.Scene, ["load", "render", "instance_label", "warnings", "path", "bounds",
                       "camera_source", "stats"]),
        (ivray.Node, ["class_name", "name", "def_name", "fields", "field_types", "children",
                      "is_extension", "find"]),
        (ivray.SceneDocument, ["roots", "nodes", "defs", "header", "format", "version",
                               "encoding", "gzipped", "path", "sources", "warnings", "find"]),
    ]:
        for m in methods:
            doc = getattr(cls, m).__doc__
            assert doc and doc.strip(), f"{cls.__name__}.{m}"
