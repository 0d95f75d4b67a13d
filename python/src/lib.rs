//! The compiled part of the Python package `ivray` (imported as `ivray._ivray`; the package in
//! `python/ivray/` re-exports it). Everything here is a thin layer over the `ivray` crate: the
//! same reading, lowering, camera rules and renderer as the `ivray` command, so an image from
//! Python holds the same numbers as the command's PFM or EXR for the same options.
//!
//! Rules kept throughout: every value from Python is checked here with a `TypeError` or
//! `ValueError` that names the argument, never by a Rust panic; the GIL is released while a
//! scene is read, prepared or rendered, so other Python threads run meanwhile.

use glam::Vec3;
use ivray::inventor::{
    self, Document, Encoding, Format, Location, NodeId, ParseError as IvParseError, ReadOptions,
    Value,
};
use ivray::output::Aov;
use ivray::render::{
    self as core, Aovs, Camera, ColorMode, Frame, RenderControl, RenderError, RenderSettings,
    SamplerKind, Shading,
};
use ivray::{CameraOverride, PrepareOptions, Prepared, ShortPolygons};
use pyo3::create_exception;
use pyo3::exceptions::{
    PyMemoryError, PyOSError, PyRuntimeError, PyTypeError, PyUserWarning, PyValueError,
};
use pyo3::prelude::*;
use pyo3::types::{PyByteArray, PyBytes, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::Duration;

create_exception!(
    ivray,
    ParseError,
    PyValueError,
    "A scene file that cannot be read: bad syntax, a truncated file, an unknown node or field,\n\
     a bad include.\n\n\
     Attributes: ``file`` (the file the error is in, an include when it is in one; None for\n\
     text given in memory), ``line`` and ``column`` (1-based, ASCII files; else None),\n\
     ``offset`` (byte offset, or None), ``reason`` (the message without its place) and\n\
     ``message`` (what ``ivray`` prints after ``error:``: place, reason, and the offending\n\
     line with a caret under the column; also ``str(error)``)."
);
create_exception!(
    ivray,
    SceneError,
    PyValueError,
    "A scene that was read but cannot be rendered: nothing to draw, too large once expanded,\n\
     a degenerate camera, a bad environment file."
);
create_exception!(
    ivray,
    SceneWarning,
    PyUserWarning,
    "A problem that did not stop reading or lowering the scene (an unknown class skipped, a\n\
     texture file not found...): what ``ivray`` prints as ``warning:``."
);

/// The largest width or height accepted: the renderer has its own cap on the pixel count; this
/// one only keeps the numbers in `u32` range with room to spare.
const MAX_SIDE: i64 = 1 << 20;
/// The most worker threads accepted (each gets a large, mostly untouched stack).
const MAX_THREADS: i64 = 1024;

/// Where a scene comes from: a file, or its bytes held in memory.
enum Source {
    Path(PathBuf),
    Bytes(Vec<u8>),
}

/// True for a string that is a scene's text rather than a path: it starts with a header.
fn is_scene_text(s: &str) -> bool {
    s.starts_with("#Inventor") || s.starts_with("#VRML")
}

/// The scene argument: a path (`str` or `os.PathLike`), a scene's text (`str` starting with
/// `#Inventor` or `#VRML`) or its bytes (`bytes` or `bytearray`: ASCII, binary or gzip).
fn source_arg(obj: &Bound<'_, PyAny>) -> PyResult<Source> {
    if let Ok(s) = obj.cast::<PyString>() {
        let s = s.to_cow()?;
        return Ok(if is_scene_text(&s) {
            Source::Bytes(s.as_bytes().to_vec())
        } else {
            Source::Path(PathBuf::from(s.as_ref()))
        });
    }
    if let Ok(b) = obj.cast::<PyBytes>() {
        return Ok(Source::Bytes(b.as_bytes().to_vec()));
    }
    if let Ok(b) = obj.cast::<PyByteArray>() {
        return Ok(Source::Bytes(b.to_vec()));
    }
    if let Ok(p) = obj.extract::<PathBuf>() {
        return Ok(Source::Path(p));
    }
    Err(PyTypeError::new_err(format!(
        "scene: expected a path (str or os.PathLike), the text of a scene (a str starting \
         with #Inventor or #VRML) or its bytes, found {}",
        type_name(obj)
    )))
}

/// The Python type name of `obj`, for messages.
fn type_name(obj: &Bound<'_, PyAny>) -> String {
    obj.get_type()
        .name()
        .map(|n| n.to_string())
        .unwrap_or_else(|_| "an object".to_string())
}

/// An `OSError` (Python picks the subclass from the errno: `FileNotFoundError`...) carrying
/// the path, with the CLI's wording.
fn io_error(path: &Path, e: &std::io::Error, hint: &str) -> PyErr {
    let msg = format!("{}: cannot read the file: {e}{hint}", path.display());
    match e.raw_os_error() {
        Some(errno) => PyOSError::new_err((errno, msg, path.display().to_string())),
        None => PyOSError::new_err(msg),
    }
}

/// `ivray.ParseError` for a reader error, with its place as attributes.
fn parse_error(py: Python<'_>, e: &IvParseError) -> PyErr {
    let message = e.report();
    let err = ParseError::new_err(message.clone());
    let value = err.value(py);
    let (line, column, offset) = match e.location {
        Location::Text {
            offset,
            line,
            column,
        } => (Some(line), Some(column), Some(offset)),
        Location::Binary { offset } => (None, None, Some(offset)),
        Location::File => (None, None, None),
    };
    let file = e.path.as_ref().map(|p| p.display().to_string());
    let included_from: Vec<String> = e
        .included_from
        .iter()
        .map(|p| p.display().to_string())
        .collect();
    // Setting attributes on a fresh exception instance cannot fail in practice; if it did,
    // the error itself is still the right one to raise.
    let _ = value.setattr("file", file);
    let _ = value.setattr("line", line);
    let _ = value.setattr("column", column);
    let _ = value.setattr("offset", offset);
    let _ = value.setattr("reason", e.kind.to_string());
    let _ = value.setattr("message", message);
    let _ = value.setattr("included_from", included_from);
    err
}

/// The Python exception for an error of the facade.
fn facade_error(py: Python<'_>, e: &ivray::Error) -> PyErr {
    match e {
        ivray::Error::Parse(p) => parse_error(py, p),
        other => SceneError::new_err(other.to_string()),
    }
}

/// The Python exception for a renderer error: bad settings are a `ValueError`.
fn render_error(e: &RenderError) -> PyErr {
    match e {
        RenderError::OutOfMemory { .. } => PyMemoryError::new_err(e.to_string()),
        RenderError::ThreadPool(_) => PyRuntimeError::new_err(e.to_string()),
        RenderError::Camera(_) => SceneError::new_err(format!("camera: {e}")),
        _ => PyValueError::new_err(e.to_string()),
    }
}

/// Issues each message as a `SceneWarning` (Python's warning filters decide what shows).
fn warn_all(py: Python<'_>, warnings: &[String]) -> PyResult<()> {
    let category = py.get_type::<SceneWarning>();
    for w in warnings {
        let msg = std::ffi::CString::new(w.replace('\0', " "))
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        PyErr::warn(py, &category, &msg, 1)?;
    }
    Ok(())
}

/// How to read a scene: the CLI's `--allow-outside-includes` and `--search-path`.
fn read_options(
    allow_outside_includes: bool,
    search_paths: Option<&Bound<'_, PyAny>>,
) -> PyResult<ReadOptions> {
    let mut paths = Vec::new();
    if let Some(obj) = search_paths {
        if obj.is_instance_of::<PyString>() {
            return Err(PyTypeError::new_err(
                "search_paths: expected a list of folders, found one str (wrap it in a list)",
            ));
        }
        for item in obj.try_iter().map_err(|_| {
            PyTypeError::new_err(format!(
                "search_paths: expected a list of folders, found {}",
                type_name(obj)
            ))
        })? {
            let item = item?;
            let p: PathBuf = item.extract().map_err(|_| {
                PyTypeError::new_err(format!(
                    "search_paths: expected folder paths (str or os.PathLike), found {}",
                    type_name(&item)
                ))
            })?;
            paths.push(p);
        }
    }
    Ok(ReadOptions {
        allow_outside_includes,
        search_paths: paths,
        ..ReadOptions::default()
    })
}

/// Reads a document as `ivray cat`, `info` and `render` do (the GIL released meanwhile).
/// Returns it with the path it was read from.
fn read_document(
    py: Python<'_>,
    source: Source,
    opts: &ReadOptions,
) -> PyResult<(Document, Option<PathBuf>)> {
    match source {
        Source::Path(path) => {
            let bytes = match py.detach(|| std::fs::read(&path)) {
                Ok(b) => b,
                Err(e) => {
                    // A scene's text that lost its header reads as a path: say what a text
                    // must start with.
                    let s = path.to_string_lossy();
                    let hint = if s.contains('\n') || s.contains('{') {
                        " (the text of a scene must start with #Inventor or #VRML)"
                    } else {
                        ""
                    };
                    return Err(io_error(&path, &e, hint));
                }
            };
            let doc = py
                .detach(|| inventor::parse_named(&bytes, Some(&path), opts))
                .map_err(|e| parse_error(py, &e))?;
            Ok((doc, Some(path)))
        }
        Source::Bytes(bytes) => {
            let doc = py
                .detach(|| inventor::parse(&bytes, opts))
                .map_err(|e| parse_error(py, &e))?;
            Ok((doc, None))
        }
    }
}

/// A Python string argument that must be one of `options`.
fn choice<T: Copy>(obj: &Bound<'_, PyAny>, name: &str, options: &[(&str, T)]) -> PyResult<T> {
    let all = || {
        options
            .iter()
            .map(|(n, _)| format!("\"{n}\""))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let s = obj.cast::<PyString>().map_err(|_| {
        PyTypeError::new_err(format!(
            "{name}: expected a str, one of {}, found {}",
            all(),
            type_name(obj)
        ))
    })?;
    let s = s.to_cow()?;
    options
        .iter()
        .find(|(n, _)| *n == s)
        .map(|(_, v)| *v)
        .ok_or_else(|| {
            PyValueError::new_err(format!("{name}: expected one of {}, found {s:?}", all()))
        })
}

/// A Python int argument in `min..=max`.
fn int_arg(obj: &Bound<'_, PyAny>, name: &str, min: i64, max: i64) -> PyResult<i64> {
    // `True` is an int to Python, but never a meant count.
    if !obj.is_instance_of::<PyInt>() || obj.is_instance_of::<pyo3::types::PyBool>() {
        // numpy integers are not `int` but convert through `__index__`.
        if let Ok(index) = obj.call_method0("__index__") {
            if index.is_instance_of::<PyInt>() && !obj.is_instance_of::<pyo3::types::PyBool>() {
                return int_arg(&index, name, min, max);
            }
        }
        return Err(PyTypeError::new_err(format!(
            "{name}: expected an int, found {}",
            type_name(obj)
        )));
    }
    let out_of_range = || {
        PyValueError::new_err(format!(
            "{name}: expected an int from {min} to {max}, found {obj}"
        ))
    };
    let v: i64 = obj.extract().map_err(|_| out_of_range())?;
    if (min..=max).contains(&v) {
        Ok(v)
    } else {
        Err(out_of_range())
    }
}

/// A Python number argument that must be finite.
fn float_arg(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<f32> {
    if obj.is_instance_of::<PyString>() {
        return Err(PyTypeError::new_err(format!(
            "{name}: expected a number, found str"
        )));
    }
    let v: f64 = obj.extract().map_err(|_| {
        PyTypeError::new_err(format!(
            "{name}: expected a number, found {}",
            type_name(obj)
        ))
    })?;
    let f = v as f32;
    if !f.is_finite() {
        return Err(PyValueError::new_err(format!(
            "{name}: expected a finite number, found {v}"
        )));
    }
    Ok(f)
}

/// A sequence of exactly `N` numbers (tuple, list, numpy array...).
fn floats_arg<const N: usize>(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<[f32; N]> {
    let wrong = || {
        PyTypeError::new_err(format!(
            "{name}: expected a sequence of {N} numbers, found {}",
            type_name(obj)
        ))
    };
    if obj.is_instance_of::<PyString>() {
        return Err(wrong());
    }
    let mut out = [0.0f32; N];
    let mut n = 0;
    for item in obj.try_iter().map_err(|_| wrong())? {
        let item = item?;
        if n == N {
            return Err(PyValueError::new_err(format!(
                "{name}: expected {N} numbers, found more"
            )));
        }
        out[n] = float_arg(&item, name)?;
        n += 1;
    }
    if n != N {
        return Err(PyValueError::new_err(format!(
            "{name}: expected {N} numbers, found {n}"
        )));
    }
    Ok(out)
}

/// The image size `(width, height)`.
fn size_arg(obj: &Bound<'_, PyAny>) -> PyResult<(u32, u32)> {
    let wrong = || {
        PyTypeError::new_err(format!(
            "size: expected (width, height), two ints, found {}",
            type_name(obj)
        ))
    };
    if obj.is_instance_of::<PyString>() {
        return Err(wrong());
    }
    let items: Vec<Bound<'_, PyAny>> = obj
        .try_iter()
        .map_err(|_| wrong())?
        .take(3)
        .collect::<PyResult<_>>()?;
    let [w, h] = items.as_slice() else {
        return Err(PyValueError::new_err(format!(
            "size: expected (width, height), found {} values",
            items.len()
        )));
    };
    let w = int_arg(w, "size: width", 1, MAX_SIDE)?;
    let h = int_arg(h, "size: height", 1, MAX_SIDE)?;
    // Both are in 1..=2^20, so they fit.
    Ok((w as u32, h as u32))
}

/// The camera argument: None, a dict, or an object with the attributes.
fn camera_arg(obj: Option<&Bound<'_, PyAny>>) -> PyResult<CameraOverride> {
    const KEYS: [&str; 6] = ["eye", "look_at", "up", "fov", "azimuth", "elevation"];
    let Some(obj) = obj.filter(|o| !o.is_none()) else {
        return Ok(CameraOverride::default());
    };
    let get = |key: &str| -> PyResult<Option<Bound<'_, PyAny>>> {
        let v = if let Ok(d) = obj.cast::<PyDict>() {
            d.get_item(key)?
        } else if obj.hasattr(key)? {
            Some(obj.getattr(key)?)
        } else {
            None
        };
        Ok(v.filter(|v| !v.is_none()))
    };
    if let Ok(d) = obj.cast::<PyDict>() {
        for k in d.keys() {
            let known = k
                .cast::<PyString>()
                .ok()
                .and_then(|s| s.to_cow().ok().map(|s| KEYS.contains(&s.as_ref())))
                .unwrap_or(false);
            if !known {
                return Err(PyValueError::new_err(format!(
                    "camera: unknown key {}: expected {}",
                    k.repr().map(|r| r.to_string()).unwrap_or_default(),
                    KEYS.join(", ")
                )));
            }
        }
    } else if !KEYS.iter().any(|k| obj.hasattr(*k).unwrap_or(false)) {
        return Err(PyTypeError::new_err(format!(
            "camera: expected None, a dict or an object with {}, found {}",
            KEYS.join(", "),
            type_name(obj)
        )));
    }
    let vec = |key: &str| -> PyResult<Option<Vec3>> {
        get(key)?
            .map(|v| floats_arg::<3>(&v, &format!("camera {key}")).map(Vec3::from))
            .transpose()
    };
    let num = |key: &str| -> PyResult<Option<f32>> {
        get(key)?
            .map(|v| float_arg(&v, &format!("camera {key}")))
            .transpose()
    };
    let over = CameraOverride {
        eye: vec("eye")?,
        look_at: vec("look_at")?,
        up: vec("up")?,
        fov_deg: num("fov")?,
        azimuth: num("azimuth")?,
        elevation: num("elevation")?,
    };
    if over.eye.is_none() && (over.look_at.is_some() || over.up.is_some()) {
        return Err(PyValueError::new_err(
            "camera: look_at and up place the camera only with an eye",
        ));
    }
    if over.eye.is_some() && (over.azimuth.is_some() || over.elevation.is_some()) {
        return Err(PyValueError::new_err(
            "camera: give an eye (with look_at, up) or an orbit (azimuth, elevation), not both",
        ));
    }
    if let Some(f) = over.fov_deg {
        if !(f > 0.0 && f < 180.0) {
            return Err(PyValueError::new_err(format!(
                "camera fov: expected degrees between 0 and 180, found {f}"
            )));
        }
    }
    Ok(over)
}

/// The AOVs asked for: any of "depth", "normal", "id", "albedo" (a lone str is one name).
fn aovs_arg(obj: Option<&Bound<'_, PyAny>>) -> PyResult<Vec<Aov>> {
    const NAMES: [(&str, Aov); 4] = [
        ("depth", Aov::Depth),
        ("normal", Aov::Normal),
        ("id", Aov::Id),
        ("albedo", Aov::Albedo),
    ];
    let Some(obj) = obj.filter(|o| !o.is_none()) else {
        return Ok(Vec::new());
    };
    let mut out = Vec::new();
    if obj.is_instance_of::<PyString>() {
        out.push(choice(obj, "aovs", &NAMES)?);
        return Ok(out);
    }
    let iter = obj.try_iter().map_err(|_| {
        PyTypeError::new_err(format!(
            "aovs: expected a list of names (depth, normal, id, albedo), found {}",
            type_name(obj)
        ))
    })?;
    for item in iter {
        let aov = choice(&item?, "aovs", &NAMES)?;
        if !out.contains(&aov) {
            out.push(aov);
        }
    }
    Ok(out)
}

/// Everything `render` takes besides the scene and camera, checked.
#[allow(clippy::too_many_arguments)]
fn settings_arg(
    size: &Bound<'_, PyAny>,
    spp: &Bound<'_, PyAny>,
    shading: &Bound<'_, PyAny>,
    aovs: &[Aov],
    sampler: &Bound<'_, PyAny>,
    seed: &Bound<'_, PyAny>,
    threads: Option<&Bound<'_, PyAny>>,
    color: &Bound<'_, PyAny>,
    background: &Bound<'_, PyAny>,
    max_depth: &Bound<'_, PyAny>,
    min_weight: &Bound<'_, PyAny>,
) -> PyResult<RenderSettings> {
    let (width, height) = size_arg(size)?;
    let spp = int_arg(spp, "spp", 1, i64::from(u32::MAX))? as u32;
    let shading = choice(
        shading,
        "shading",
        &[
            ("phong", Shading::Phong),
            ("raytrace", Shading::Raytrace),
            ("flat", Shading::Flat),
            ("normal", Shading::Normal),
            ("ambient", Shading::Ambient),
            ("depth", Shading::Depth),
            ("p", Shading::Phong),
            ("r", Shading::Raytrace),
            ("f", Shading::Flat),
            ("n", Shading::Normal),
            ("a", Shading::Ambient),
            ("d", Shading::Depth),
        ],
    )?;
    let sampler = choice(
        sampler,
        "sampler",
        &[
            ("regular", SamplerKind::Regular),
            ("jittered", SamplerKind::Jittered),
            ("random", SamplerKind::Random),
        ],
    )?;
    let seed = if seed.is_instance_of::<PyInt>() && !seed.is_instance_of::<pyo3::types::PyBool>() {
        seed.extract::<u64>().map_err(|_| {
            PyValueError::new_err(format!(
                "seed: expected an int from 0 to 2**64 - 1, found {seed}"
            ))
        })?
    } else {
        int_arg(seed, "seed", 0, i64::MAX)? as u64
    };
    let threads = match threads.filter(|t| !t.is_none()) {
        None => None,
        Some(t) => Some(int_arg(t, "threads", 1, MAX_THREADS)? as usize),
    };
    let color = choice(
        color,
        "color",
        &[
            ("display", ColorMode::Display),
            ("linear", ColorMode::Linear),
        ],
    )?;
    let background = Vec3::from(floats_arg::<3>(background, "background")?);
    let max_depth = int_arg(
        max_depth,
        "max_depth",
        0,
        i64::from(RenderSettings::MAX_DEPTH_LIMIT),
    )? as u32;
    let min_weight = float_arg(min_weight, "min_weight")?;
    if min_weight < 0.0 {
        return Err(PyValueError::new_err(format!(
            "min_weight: expected a number ≥ 0, found {min_weight}"
        )));
    }
    Ok(RenderSettings {
        width,
        height,
        spp,
        sampler,
        seed,
        threads,
        shading,
        background,
        color,
        aovs: Aovs {
            depth: aovs.contains(&Aov::Depth),
            normal: aovs.contains(&Aov::Normal),
            id: aovs.contains(&Aov::Id),
            albedo: aovs.contains(&Aov::Albedo),
        },
        max_depth,
        min_weight,
    })
}

/// A numpy array of `shape` over `data` (copied once into a bytearray, so the array is
/// writable and owns its memory).
fn to_numpy<'py, T: Copy, const B: usize>(
    py: Python<'py>,
    data: &[T],
    to_bytes: fn(T) -> [u8; B],
    dtype: &str,
    shape: &[usize],
) -> PyResult<Bound<'py, PyAny>> {
    let np = py.import("numpy").map_err(|e| {
        PyErr::new::<pyo3::exceptions::PyImportError, _>(format!(
            "ivray returns numpy arrays, and numpy cannot be imported: {e} (pip install numpy)"
        ))
    })?;
    let buf = PyByteArray::new_with(py, data.len() * B, |bytes| {
        for (chunk, v) in bytes.chunks_exact_mut(B).zip(data) {
            chunk.copy_from_slice(&to_bytes(*v));
        }
        Ok(())
    })?;
    let shape = PyTuple::new(py, shape)?;
    np.call_method1("frombuffer", (buf, dtype))?
        .call_method1("reshape", (shape,))
}

/// The colour (and the AOVs asked for) of a frame as numpy arrays.
fn frame_to_python<'py>(
    py: Python<'py>,
    frame: &Frame,
    aovs: &[Aov],
) -> PyResult<Bound<'py, PyAny>> {
    let (w, h) = (frame.width as usize, frame.height as usize);
    let f32_bytes: fn(f32) -> [u8; 4] = f32::to_ne_bytes;
    let missing = |aov: Aov| PyRuntimeError::new_err(format!("the renderer gave no {aov} AOV"));
    let color = to_numpy(
        py,
        frame.color.as_flattened(),
        f32_bytes,
        "float32",
        &[h, w, 3],
    )?;
    if aovs.is_empty() {
        return Ok(color);
    }
    let dict = PyDict::new(py);
    for &aov in aovs {
        let array = match aov {
            Aov::Depth => {
                let d = frame.depth.as_deref().ok_or_else(|| missing(aov))?;
                to_numpy(py, d, f32_bytes, "float32", &[h, w])?
            }
            Aov::Normal => {
                let n = frame.normal.as_deref().ok_or_else(|| missing(aov))?;
                to_numpy(py, n.as_flattened(), f32_bytes, "float32", &[h, w, 3])?
            }
            Aov::Albedo => {
                let a = frame.albedo.as_deref().ok_or_else(|| missing(aov))?;
                to_numpy(py, a.as_flattened(), f32_bytes, "float32", &[h, w, 3])?
            }
            Aov::Id => {
                let i = frame.id.as_deref().ok_or_else(|| missing(aov))?;
                to_numpy(py, i, i32::to_ne_bytes, "int32", &[h, w])?
            }
        };
        dict.set_item(aov.to_string(), array)?;
    }
    Ok(PyTuple::new(py, [color, dict.into_any()])?.into_any())
}

/// A render's options, checked: the settings, the AOVs asked for and the camera.
struct RenderRequest {
    settings: RenderSettings,
    aovs: Vec<Aov>,
    camera: CameraOverride,
}

/// Checks the render options (each `None` is the CLI's default).
#[allow(clippy::too_many_arguments)]
fn render_request<'py>(
    py: Python<'py>,
    size: Option<&Bound<'py, PyAny>>,
    spp: Option<&Bound<'py, PyAny>>,
    shading: Option<&Bound<'py, PyAny>>,
    camera: Option<&Bound<'py, PyAny>>,
    aovs: Option<&Bound<'py, PyAny>>,
    sampler: Option<&Bound<'py, PyAny>>,
    seed: Option<&Bound<'py, PyAny>>,
    threads: Option<&Bound<'py, PyAny>>,
    color: Option<&Bound<'py, PyAny>>,
    background: Option<&Bound<'py, PyAny>>,
    max_depth: Option<&Bound<'py, PyAny>>,
    min_weight: Option<&Bound<'py, PyAny>>,
) -> PyResult<RenderRequest> {
    let aovs = aovs_arg(aovs)?;
    let or = |v: Option<&Bound<'py, PyAny>>, default: Bound<'py, PyAny>| {
        v.filter(|v| !v.is_none()).cloned().unwrap_or(default)
    };
    let size = or(size, PyTuple::new(py, [512, 512])?.into_any());
    let spp = or(spp, 1i32.into_pyobject(py)?.into_any());
    let shading = or(shading, PyString::new(py, "phong").into_any());
    let sampler = or(sampler, PyString::new(py, "regular").into_any());
    let seed = or(seed, 0i32.into_pyobject(py)?.into_any());
    let color = or(color, PyString::new(py, "display").into_any());
    let background = or(background, PyTuple::new(py, [0.0, 0.0, 0.0])?.into_any());
    let max_depth = or(
        max_depth,
        RenderSettings::DEFAULT_MAX_DEPTH
            .into_pyobject(py)?
            .into_any(),
    );
    let min_weight = or(
        min_weight,
        PyFloat::new(py, f64::from(RenderSettings::DEFAULT_MIN_WEIGHT)).into_any(),
    );
    let settings = settings_arg(
        &size,
        &spp,
        &shading,
        &aovs,
        &sampler,
        &seed,
        threads,
        &color,
        &background,
        &max_depth,
        &min_weight,
    )?;
    let over = camera_arg(camera)?;
    Ok(RenderRequest {
        settings,
        aovs,
        camera: over,
    })
}

impl Scene {
    /// Renders one checked request (the GIL released meanwhile).
    fn render_view<'py>(
        &self,
        py: Python<'py>,
        request: &RenderRequest,
    ) -> PyResult<Bound<'py, PyAny>> {
        let settings = &request.settings;
        let aspect = settings.width as f32 / settings.height as f32;
        let camera = self
            .prepared
            .camera_for(&request.camera, aspect)
            .map_err(|e| facade_error(py, &e))?;
        let frame = render_interruptibly(py, &self.prepared.scene, &camera, settings)?;
        frame_to_python(py, &frame, &request.aovs)
    }
}

/// How often a render without the GIL looks whether Python has a signal to handle.
const SIGNAL_POLL: Duration = Duration::from_millis(50);

/// Renders on a worker thread with the GIL released, looking every [`SIGNAL_POLL`] whether
/// Python has a signal pending (Ctrl-C): its handler runs, and when it raises (KeyboardInterrupt)
/// the render is cancelled between tiles and the exception propagates. Without this a long
/// render could only be stopped by killing the interpreter.
fn render_interruptibly(
    py: Python<'_>,
    scene: &core::Scene,
    camera: &Camera,
    settings: &RenderSettings,
) -> PyResult<Frame> {
    let cancel = AtomicBool::new(false);
    std::thread::scope(|s| {
        let (done, mut result) = mpsc::channel();
        let cancel = &cancel;
        s.spawn(move || {
            let control = RenderControl {
                window: None,
                cancel,
                progress: &|_| {},
            };
            // A send fails only when the receiver is gone, which it is not before the join.
            let _ = done.send(core::render_region(scene, camera, settings, &control));
        });
        loop {
            // The receiver is Send, not Sync: it goes into the GIL-free wait and comes back.
            let (back, answer) = py.detach(move || {
                let answer = result.recv_timeout(SIGNAL_POLL);
                (result, answer)
            });
            result = back;
            match answer {
                Ok(region) => {
                    let region = region.map_err(|e| render_error(&e))?;
                    return Ok(region.frame);
                }
                Err(mpsc::RecvTimeoutError::Timeout) => {
                    if let Err(e) = py.check_signals() {
                        cancel.store(true, Ordering::SeqCst);
                        // The scope joins the worker, which stops at its next tile.
                        return Err(e);
                    }
                }
                Err(mpsc::RecvTimeoutError::Disconnected) => {
                    return Err(PyRuntimeError::new_err("the render failed unexpectedly"));
                }
            }
        }
    })
}

/// A scene read, lowered and built once, ready to render many views.
///
/// Make one with ``Scene.load(path)`` (or ``Scene.load(text)``); ``scene.render(...)`` then
/// renders a view in the time of the render alone. Rendering releases the GIL, so several
/// Python threads can render views of one scene at once.
#[pyclass(module = "ivray", frozen)]
struct Scene {
    doc: Document,
    prepared: Prepared,
    path: Option<PathBuf>,
}

#[pymethods]
impl Scene {
    /// Scene.load(scene, *, headlight=True, no_cull=False, text=True, short_polygons="skip",
    /// env=None, allow_outside_includes=False, search_paths=None)
    ///
    /// Reads, lowers and builds a scene once.
    ///
    /// ``scene`` is a path (str or os.PathLike), the text of a scene (a str that starts with
    /// ``#Inventor`` or ``#VRML``) or its bytes (ASCII, binary or gzip). The options are the
    /// ``ivray render`` flags of the same names: ``headlight=False`` is ``--no-headlight``,
    /// ``no_cull`` never culls back faces, ``text=False`` leaves Text2/Text3/AsciiText out,
    /// ``short_polygons`` is "skip" (SGI) or "end" (Coin), ``env`` a SceneViewer ``.env`` file
    /// (camera, Environment, lights, headlight), and the last two say where ``File``
    /// includes may come from.
    ///
    /// Warnings (as ``ivray`` prints them) are issued as ``ivray.SceneWarning`` and kept in
    /// ``scene.warnings``.
    ///
    /// Raises ``ivray.ParseError`` (a ValueError with ``file``, ``line``, ``column``) for a file
    /// that cannot be read, ``ivray.SceneError`` for a scene that cannot be rendered, OSError
    /// for a file that cannot be opened, TypeError/ValueError for bad arguments.
    #[staticmethod]
    #[pyo3(signature = (scene, *, headlight=true, no_cull=false, text=true, short_polygons=None, env=None, allow_outside_includes=false, search_paths=None))]
    #[allow(clippy::too_many_arguments)]
    fn load(
        py: Python<'_>,
        scene: &Bound<'_, PyAny>,
        headlight: bool,
        no_cull: bool,
        text: bool,
        short_polygons: Option<&Bound<'_, PyAny>>,
        env: Option<PathBuf>,
        allow_outside_includes: bool,
        search_paths: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Scene> {
        let source = source_arg(scene)?;
        let read = read_options(allow_outside_includes, search_paths)?;
        let mut opts = PrepareOptions {
            read: read.clone(),
            env,
            no_cull,
            ..PrepareOptions::default()
        };
        if !headlight {
            opts.lower.headlight = None;
        }
        opts.lower.text = text;
        if let Some(sp) = short_polygons.filter(|o| !o.is_none()) {
            opts.lower.short_polygons = choice(
                sp,
                "short_polygons",
                &[
                    ("skip", ShortPolygons::Skip),
                    ("end", ShortPolygons::EndFaceSet),
                ],
            )?;
        }
        let (doc, path) = read_document(py, source, &read)?;
        let reader_warnings: Vec<String> = doc
            .warnings
            .iter()
            .map(|w| format!("{}: {}", w.location, w.message))
            .collect();
        // As `ivray::prepare_file` does after its read; the document is kept for
        // `instance_label`. The aspect only shapes `prepared.camera`, which `render` does not
        // use: each view's camera comes from `camera_for` at that view's aspect.
        let mut prepared = py
            .detach(|| ivray::prepare(&doc, path.as_deref(), &opts, 1.0))
            .map_err(|e| facade_error(py, &e))?;
        prepared.warnings.splice(0..0, reader_warnings);
        warn_all(py, &prepared.warnings)?;
        Ok(Scene {
            doc,
            prepared,
            path,
        })
    }

    /// render(*, size=(512, 512), spp=1, shading="phong", camera=None, aovs=None,
    /// sampler="regular", seed=0, threads=None, color="display", background=(0, 0, 0),
    /// max_depth=5, min_weight=0.001)
    ///
    /// Renders one view; returns a float32 numpy array of shape (height, width, 3), rows from
    /// the top, the numbers ``ivray render`` writes to a PFM or EXR file with the same flags.
    ///
    /// ``camera`` is None (the scene's camera, else the viewer's view-all), or a dict (or an
    /// object with these attributes): ``eye``, ``look_at`` (default the view-all target),
    /// ``up`` (default +y), ``fov`` (vertical, degrees), or ``azimuth`` / ``elevation``
    /// (degrees; an orbit around the view-all target, as ``--azimuth``/``--elevation``).
    ///
    /// ``aovs``: any of "depth" (float32 (H, W), inf for a miss), "normal" and "albedo"
    /// (float32 (H, W, 3)), "id" (int32 (H, W), the instance hit, -1 for a miss; see
    /// ``instance_label``), from the ray through each pixel centre. With aovs the result is a
    /// tuple ``(image, {name: array})``.
    ///
    /// ``shading``: "phong", "raytrace", "flat", "normal", "ambient", "depth" (or p r f n a d).
    /// ``sampler``: "regular", "jittered", "random"; ``color``: "display" or "linear";
    /// ``threads``: worker threads (None: one per core; the image does not depend on it).
    /// The GIL is released while rendering.
    #[pyo3(signature = (*, size=None, spp=None, shading=None, camera=None, aovs=None, sampler=None, seed=None, threads=None, color=None, background=None, max_depth=None, min_weight=None))]
    #[allow(clippy::too_many_arguments)]
    fn render<'py>(
        &self,
        py: Python<'py>,
        size: Option<&Bound<'py, PyAny>>,
        spp: Option<&Bound<'py, PyAny>>,
        shading: Option<&Bound<'py, PyAny>>,
        camera: Option<&Bound<'py, PyAny>>,
        aovs: Option<&Bound<'py, PyAny>>,
        sampler: Option<&Bound<'py, PyAny>>,
        seed: Option<&Bound<'py, PyAny>>,
        threads: Option<&Bound<'py, PyAny>>,
        color: Option<&Bound<'py, PyAny>>,
        background: Option<&Bound<'py, PyAny>>,
        max_depth: Option<&Bound<'py, PyAny>>,
        min_weight: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let request = render_request(
            py, size, spp, shading, camera, aovs, sampler, seed, threads, color, background,
            max_depth, min_weight,
        )?;
        self.render_view(py, &request)
    }

    /// The node an ``id`` AOV value names: ``Sphere "ball"`` (a shape's DEF name), ``Cube in
    /// Separator "table"`` (its nearest named ancestor) or ``Cone``; ``instance N (unknown)``
    /// for a number that names no instance (such as -1, a miss).
    fn instance_label(&self, instance: i64) -> String {
        match u32::try_from(instance) {
            Ok(i) => self.prepared.instance_label(&self.doc, i),
            Err(_) => format!("instance {instance} (unknown)"),
        }
    }

    /// The warnings of reading and lowering the scene, as ``ivray`` prints them.
    #[getter]
    fn warnings(&self) -> Vec<String> {
        self.prepared.warnings.clone()
    }

    /// The file the scene was read from (None for text or bytes).
    #[getter]
    fn path(&self) -> Option<String> {
        self.path.as_ref().map(|p| p.display().to_string())
    }

    /// The box that the view-all frames, as ``((xmin, ymin, zmin), (xmax, ymax, zmax))``.
    #[getter]
    fn bounds(&self) -> ([f32; 3], [f32; 3]) {
        let (lo, hi) = self.prepared.scene_box;
        (lo.to_array(), hi.to_array())
    }

    /// Where the default camera comes from: "scene", "env file" or "view all".
    #[getter]
    fn camera_source(&self) -> &'static str {
        if self.prepared.file_camera.is_some() {
            self.prepared.camera_source
        } else {
            "view all"
        }
    }

    /// Counts of the lowering: instances, triangles, meshes... as a dict.
    #[getter]
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = &self.prepared.stats;
        let d = PyDict::new(py);
        d.set_item("instances", s.instances)?;
        d.set_item("unique_shapes", s.unique_shapes)?;
        d.set_item("unique_meshes", s.unique_meshes)?;
        d.set_item("triangles", s.triangles)?;
        d.set_item("triangles_rendered", s.triangles_rendered)?;
        d.set_item("shape_visits", s.shape_visits)?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        let name = self
            .path
            .as_ref()
            .map_or_else(|| "<text>".to_string(), |p| p.display().to_string());
        format!(
            "<ivray.Scene {name}: {} instances, {} triangles>",
            self.prepared.stats.instances, self.prepared.stats.triangles
        )
    }
}

/// render(scene, *, size=(512, 512), spp=1, shading="phong", camera=None, aovs=None,
/// sampler="regular", seed=0, threads=None, color="display", background=(0, 0, 0),
/// max_depth=5, min_weight=0.001, headlight=True, no_cull=False, text=True,
/// short_polygons="skip", env=None, allow_outside_includes=False, search_paths=None)
///
/// Renders a scene in one call: ``Scene.load(scene, <load options>).render(<render
/// options>)``, see those for every argument. Returns a float32 numpy array (height, width,
/// 3), or ``(image, {aov: array})`` when ``aovs`` are asked for.
///
/// >>> ivray.render("examples/lecture.iv", size=(64, 48)).shape
/// (48, 64, 3)
#[pyfunction]
#[pyo3(signature = (scene, *, size=None, spp=None, shading=None, camera=None, aovs=None, sampler=None, seed=None, threads=None, color=None, background=None, max_depth=None, min_weight=None, headlight=true, no_cull=false, text=true, short_polygons=None, env=None, allow_outside_includes=false, search_paths=None))]
#[allow(clippy::too_many_arguments)]
fn render<'py>(
    py: Python<'py>,
    scene: &Bound<'py, PyAny>,
    size: Option<&Bound<'py, PyAny>>,
    spp: Option<&Bound<'py, PyAny>>,
    shading: Option<&Bound<'py, PyAny>>,
    camera: Option<&Bound<'py, PyAny>>,
    aovs: Option<&Bound<'py, PyAny>>,
    sampler: Option<&Bound<'py, PyAny>>,
    seed: Option<&Bound<'py, PyAny>>,
    threads: Option<&Bound<'py, PyAny>>,
    color: Option<&Bound<'py, PyAny>>,
    background: Option<&Bound<'py, PyAny>>,
    max_depth: Option<&Bound<'py, PyAny>>,
    min_weight: Option<&Bound<'py, PyAny>>,
    headlight: bool,
    no_cull: bool,
    text: bool,
    short_polygons: Option<&Bound<'py, PyAny>>,
    env: Option<PathBuf>,
    allow_outside_includes: bool,
    search_paths: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    // Check the render options before the scene is read, so a typo costs no load.
    let request = render_request(
        py, size, spp, shading, camera, aovs, sampler, seed, threads, color, background, max_depth,
        min_weight,
    )?;
    let loaded = Scene::load(
        py,
        scene,
        headlight,
        no_cull,
        text,
        short_polygons,
        env,
        allow_outside_includes,
        search_paths,
    )?;
    loaded.render_view(py, &request)
}

/// One node of a document read by ``ivray.read``: its class, DEF name, the fields written in
/// the file (with their values) and its children. A node used twice (``USE``) is the same
/// ``Node`` object in both places.
///
/// Values: numbers are int/float, vectors, colours, rotations (axis x, y, z, angle in radians)
/// and planes are tuples, a matrix is a tuple of 4 rows, enums are their names (str), a bit
/// mask a tuple of names, strings str (bytes when not UTF-8), SFNode a Node or None, an
/// image a dict (width, height, components, pixels as bytes), MF fields lists of these.
#[pyclass(module = "ivray", frozen, get_all)]
struct Node {
    /// The class name without the ``So`` prefix, e.g. "Separator".
    class_name: String,
    /// The DEF name without a writer's ``+n`` suffix, or None.
    name: Option<String>,
    /// The DEF name exactly as written (``A+0`` included), or None.
    def_name: Option<String>,
    /// The fields written in the file, in order: {name: value}.
    fields: Py<PyDict>,
    /// The type of each written field: {name: "SFVec3f"...}.
    field_types: Py<PyDict>,
    /// Child nodes (for a ``File`` node, the included file's top-level nodes).
    children: Py<PyList>,
    /// True for a class that is not built in (declared with ``fields [...]``).
    is_extension: bool,
}

#[pymethods]
impl Node {
    fn __repr__(&self, py: Python<'_>) -> String {
        let name = self
            .def_name
            .as_ref()
            .map_or_else(String::new, |n| format!(" {n:?}"));
        format!(
            "<ivray.Node {}{name}: {} fields, {} children>",
            self.class_name,
            self.fields.bind(py).len(),
            self.children.bind(py).len()
        )
    }

    /// The nodes below this one (itself first, then its children depth first, each shared
    /// node once) whose class is ``class_name`` (any class when None) and whose DEF name is
    /// ``name`` (any when None).
    #[pyo3(signature = (class_name=None, name=None))]
    fn find<'py>(
        slf: &Bound<'py, Node>,
        class_name: Option<&str>,
        name: Option<&str>,
    ) -> PyResult<Vec<Bound<'py, Node>>> {
        let py = slf.py();
        let mut seen = std::collections::HashSet::new();
        let mut out = Vec::new();
        let mut stack = vec![slf.clone()];
        while let Some(node) = stack.pop() {
            if !seen.insert(node.as_ptr() as usize) {
                continue;
            }
            let n = node.get();
            if class_name.is_none_or(|c| c == n.class_name)
                && name.is_none_or(|want| n.name.as_deref() == Some(want))
            {
                out.push(node.clone());
            }
            let children = n.children.bind(py);
            for child in children.iter().rev() {
                stack.push(child.cast_into::<Node>()?);
            }
        }
        Ok(out)
    }
}

/// A scene file as ``ivray.read`` returns it, for inspection.
#[pyclass(module = "ivray", frozen, get_all)]
struct SceneDocument {
    /// The top-level nodes (the children of the file's implicit Separator).
    roots: Py<PyList>,
    /// Every node read, in file order (each shared node once).
    nodes: Py<PyList>,
    /// {DEF name: Node} (the last node of each name; ``+n`` suffixes removed).
    defs: Py<PyDict>,
    /// The header line as written, e.g. "#Inventor V2.1 ascii".
    header: String,
    /// "Inventor" or "VRML".
    format: &'static str,
    /// 10, 20 or 21 (V1.0, V2.0, V2.1; VRML 1.0 reads as 21).
    version: u32,
    /// "ascii" or "binary".
    encoding: &'static str,
    /// True when the file was gzip-compressed.
    gzipped: bool,
    /// The file read (None for text or bytes).
    path: Option<String>,
    /// Every file that contributed nodes: the one read, then each ``File`` include.
    sources: Vec<Option<String>>,
    /// The reader's warnings, as ``ivray`` prints them.
    warnings: Vec<String>,
}

#[pymethods]
impl SceneDocument {
    fn __repr__(&self, py: Python<'_>) -> String {
        format!(
            "<ivray.SceneDocument {} {}: {} nodes, {} top-level>",
            self.path.as_deref().unwrap_or("<text>"),
            self.header,
            self.nodes.bind(py).len(),
            self.roots.bind(py).len()
        )
    }

    /// The nodes of the whole document, depth first from the roots (each shared node once),
    /// of class ``class_name`` and DEF name ``name`` (None: any).
    #[pyo3(signature = (class_name=None, name=None))]
    fn find<'py>(
        &self,
        py: Python<'py>,
        class_name: Option<&str>,
        name: Option<&str>,
    ) -> PyResult<Vec<Bound<'py, Node>>> {
        let mut seen = std::collections::HashSet::new();
        let mut out = Vec::new();
        for root in self.roots.bind(py).iter() {
            let root = root.cast_into::<Node>()?;
            for n in Node::find(&root, class_name, name)? {
                if seen.insert(n.as_ptr() as usize) {
                    out.push(n);
                }
            }
        }
        Ok(out)
    }
}

/// An `f32` as the Python float with the same shortest decimal form (`1.6`, not
/// `1.600000023841858`): what the file says, for people reading the values.
fn short_float(f: f32) -> f64 {
    format!("{f}").parse().unwrap_or(f64::from(f))
}

/// A string value: str when it is UTF-8, else its bytes.
fn iv_string<'py>(py: Python<'py>, s: &inventor::IvString) -> Bound<'py, PyAny> {
    match s.as_str() {
        Some(t) => PyString::new(py, t).into_any(),
        None => PyBytes::new(py, &s.0).into_any(),
    }
}

/// Converts one field value; `nodes` are the Node objects by id.
fn value_to_python<'py>(
    py: Python<'py>,
    value: &Value,
    nodes: &[Bound<'py, Node>],
) -> PyResult<Bound<'py, PyAny>> {
    let node = |id: &Option<NodeId>| -> Bound<'py, PyAny> {
        id.and_then(|id| nodes.get(id.index()))
            .map_or_else(|| py.None().into_bound(py), |n| n.clone().into_any())
    };
    let names = |v: &[inventor::Name]| -> PyResult<Bound<'py, PyAny>> {
        Ok(PyTuple::new(py, v.iter().map(|n| n.to_string()))?.into_any())
    };
    let matrix = |m: &[f32; 16]| -> PyResult<Bound<'py, PyAny>> {
        let rows: Vec<Bound<'py, PyTuple>> = m
            .chunks_exact(4)
            .map(|r| PyTuple::new(py, r.iter().map(|&f| short_float(f))))
            .collect::<PyResult<_>>()?;
        Ok(PyTuple::new(py, rows)?.into_any())
    };
    let image =
        |w: u32, h: u32, d: Option<u32>, c: u32, px: &[u8]| -> PyResult<Bound<'py, PyAny>> {
            let dict = PyDict::new(py);
            dict.set_item("width", w)?;
            dict.set_item("height", h)?;
            if let Some(d) = d {
                dict.set_item("depth", d)?;
            }
            dict.set_item("components", c)?;
            dict.set_item("pixels", PyBytes::new(py, px))?;
            Ok(dict.into_any())
        };
    fn list<'py, T>(
        py: Python<'py>,
        v: &[T],
        f: impl Fn(&T) -> PyResult<Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let items: Vec<Bound<'py, PyAny>> = v.iter().map(f).collect::<PyResult<_>>()?;
        Ok(PyList::new(py, items)?.into_any())
    }
    fn tuple<'py, T: Copy + IntoPyObject<'py>, const N: usize>(
        py: Python<'py>,
        v: &[T; N],
    ) -> PyResult<Bound<'py, PyAny>> {
        Ok(PyTuple::new(py, *v)?.into_any())
    }
    fn ftuple<'py, const N: usize>(py: Python<'py>, v: &[f32; N]) -> PyResult<Bound<'py, PyAny>> {
        Ok(PyTuple::new(py, v.map(short_float))?.into_any())
    }
    Ok(match value {
        Value::Bool(b) => b.into_pyobject(py)?.to_owned().into_any(),
        Value::Int32(i) => i.into_pyobject(py)?.into_any(),
        Value::UInt32(u) => u.into_pyobject(py)?.into_any(),
        Value::Float(f) => short_float(*f).into_pyobject(py)?.into_any(),
        Value::Time(t) | Value::Double(t) => t.into_pyobject(py)?.into_any(),
        Value::Vec2(v) => ftuple(py, v)?,
        Value::Vec3(v) | Value::Color(v) => ftuple(py, v)?,
        Value::Vec4(v) | Value::Rotation(v) | Value::Plane(v) => ftuple(py, v)?,
        Value::Vec2d(v) => tuple(py, v)?,
        Value::Vec3d(v) => tuple(py, v)?,
        Value::Vec4d(v) => tuple(py, v)?,
        Value::Vec2i(v) => tuple(py, v)?,
        Value::Vec3i(v) => tuple(py, v)?,
        Value::Vec4i(v) => tuple(py, v)?,
        Value::Matrix(m) => matrix(m)?,
        Value::Enum(n) => PyString::new(py, n).into_any(),
        Value::BitMask(v) => names(v)?,
        Value::String(s) | Value::Name(s) => iv_string(py, s),
        Value::Image(i) => image(i.width, i.height, None, i.components, &i.pixels)?,
        Value::Image3(i) => image(i.width, i.height, Some(i.depth), i.components, &i.pixels)?,
        Value::Node(id) => node(id),
        Value::Trigger => py.None().into_bound(py),
        Value::MBool(v) => list(py, v, |b| Ok(b.into_pyobject(py)?.to_owned().into_any()))?,
        Value::MInt32(v) => list(py, v, |i| Ok(i.into_pyobject(py)?.into_any()))?,
        Value::MUInt32(v) => list(py, v, |i| Ok(i.into_pyobject(py)?.into_any()))?,
        Value::MFloat(v) => list(py, v, |f| Ok(short_float(*f).into_pyobject(py)?.into_any()))?,
        Value::MTime(v) | Value::MDouble(v) => {
            list(py, v, |f| Ok(f.into_pyobject(py)?.into_any()))?
        }
        Value::MVec2(v) => list(py, v, |x| ftuple(py, x))?,
        Value::MVec3(v) | Value::MColor(v) => list(py, v, |x| ftuple(py, x))?,
        Value::MVec4(v) | Value::MRotation(v) | Value::MPlane(v) => list(py, v, |x| ftuple(py, x))?,
        Value::MVec2d(v) => list(py, v, |x| tuple(py, x))?,
        Value::MVec3d(v) => list(py, v, |x| tuple(py, x))?,
        Value::MVec4d(v) => list(py, v, |x| tuple(py, x))?,
        Value::MVec2i(v) => list(py, v, |x| tuple(py, x))?,
        Value::MVec3i(v) => list(py, v, |x| tuple(py, x))?,
        Value::MVec4i(v) => list(py, v, |x| tuple(py, x))?,
        Value::MMatrix(v) => list(py, v, |m| matrix(m))?,
        Value::MEnum(v) => list(py, v, |n| Ok(PyString::new(py, n).into_any()))?,
        Value::MBitMask(v) => list(py, v, |m| names(m))?,
        Value::MString(v) | Value::MName(v) => list(py, v, |s| Ok(iv_string(py, s)))?,
        Value::MNode(v) => list(py, v, |id| Ok(node(id)))?,
    })
}

/// The document as Python objects. Two passes, no recursion: one `Node` per document node
/// first (empty containers), then their fields and children, which may point at any of them.
fn document_to_python(
    py: Python<'_>,
    doc: &Document,
    path: Option<&Path>,
) -> PyResult<SceneDocument> {
    let mut nodes = Vec::with_capacity(doc.nodes.len());
    for n in &doc.nodes {
        let node = Node {
            class_name: n.class.to_string(),
            name: n.name().map(str::to_string),
            def_name: n.def_name.clone(),
            fields: PyDict::new(py).unbind(),
            field_types: PyDict::new(py).unbind(),
            children: PyList::empty(py).unbind(),
            is_extension: n.extension.is_some(),
        };
        nodes.push(Bound::new(py, node)?);
    }
    let defs = PyDict::new(py);
    for (n, obj) in doc.nodes.iter().zip(&nodes) {
        let o = obj.get();
        let fields = o.fields.bind(py);
        let types = o.field_types.bind(py);
        for f in &n.fields {
            fields.set_item(f.name.to_string(), value_to_python(py, &f.value, &nodes)?)?;
            types.set_item(f.name.to_string(), f.ty.name())?;
        }
        let children = o.children.bind(py);
        for c in &n.children {
            if let Some(child) = nodes.get(c.index()) {
                children.append(child)?;
            }
        }
        if let Some(name) = n.name() {
            defs.set_item(name, obj)?;
        }
    }
    let roots: Vec<&Bound<'_, Node>> = doc
        .roots
        .iter()
        .filter_map(|id| nodes.get(id.index()))
        .collect();
    let header = doc.header();
    Ok(SceneDocument {
        roots: PyList::new(py, roots)?.unbind(),
        nodes: PyList::new(py, &nodes)?.unbind(),
        defs: defs.unbind(),
        header: header.map(|h| h.text.clone()).unwrap_or_default(),
        format: match header.map(|h| h.format) {
            Some(Format::Vrml1) => "VRML",
            _ => "Inventor",
        },
        version: header.map_or(21, |h| h.version),
        encoding: match header.map(|h| h.encoding) {
            Some(Encoding::Binary) => "binary",
            _ => "ascii",
        },
        gzipped: header.is_some_and(|h| h.gzipped),
        path: path.map(|p| p.display().to_string()),
        sources: doc
            .sources
            .iter()
            .map(|s| s.path.as_ref().map(|p| p.display().to_string()))
            .collect(),
        warnings: doc
            .warnings
            .iter()
            .map(|w| format!("{}: {}", w.location, w.message))
            .collect(),
    })
}

/// read(scene, *, allow_outside_includes=False, search_paths=None)
///
/// Reads a scene file (a path, a scene's text or its bytes; ASCII, binary, gzip, VRML 1.0,
/// ``File`` includes resolved) and returns an ``ivray.SceneDocument``: ``roots``, ``nodes``,
/// ``defs``, the header, and for each ``Node`` its ``class_name``, DEF ``name``, ``fields``
/// {name: value} and ``children``.
///
/// Raises ``ivray.ParseError`` (with ``file``, ``line``, ``column``) or OSError.
#[pyfunction]
#[pyo3(signature = (scene, *, allow_outside_includes=false, search_paths=None))]
fn read(
    py: Python<'_>,
    scene: &Bound<'_, PyAny>,
    allow_outside_includes: bool,
    search_paths: Option<&Bound<'_, PyAny>>,
) -> PyResult<SceneDocument> {
    let source = source_arg(scene)?;
    let opts = read_options(allow_outside_includes, search_paths)?;
    let (doc, path) = read_document(py, source, &opts)?;
    let warnings: Vec<String> = doc
        .warnings
        .iter()
        .map(|w| format!("{}: {}", w.location, w.message))
        .collect();
    warn_all(py, &warnings)?;
    document_to_python(py, &doc, path.as_deref())
}

/// cat(scene, *, allow_outside_includes=False, search_paths=None)
///
/// The scene as canonical ``#Inventor V2.1 ascii`` text: exactly what ``ivray cat`` prints
/// (``File`` includes are read, so errors in them show, and written as the File node). Bytes
/// that are not UTF-8 (a Latin-1 Info string) are kept with the "surrogateescape" error
/// handler: ``text.encode("utf-8", "surrogateescape")`` gives the exact bytes.
///
/// Raises ``ivray.ParseError`` (with ``file``, ``line``, ``column``) or OSError.
#[pyfunction]
#[pyo3(signature = (scene, *, allow_outside_includes=false, search_paths=None))]
fn cat<'py>(
    py: Python<'py>,
    scene: &Bound<'py, PyAny>,
    allow_outside_includes: bool,
    search_paths: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    let source = source_arg(scene)?;
    let opts = read_options(allow_outside_includes, search_paths)?;
    let (doc, _) = read_document(py, source, &opts)?;
    let warnings: Vec<String> = doc
        .warnings
        .iter()
        .map(|w| format!("{}: {}", w.location, w.message))
        .collect();
    warn_all(py, &warnings)?;
    let text = py.detach(|| inventor::write_ascii(&doc));
    PyBytes::new(py, &text).call_method1("decode", ("utf-8", "surrogateescape"))
}

/// Render, read and convert Open Inventor (.iv) and VRML 1.0 scenes with the ivray ray
/// caster. See the package ``ivray`` for the documentation.
#[pymodule]
fn _ivray(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add_function(wrap_pyfunction!(render, m)?)?;
    m.add_function(wrap_pyfunction!(read, m)?)?;
    m.add_function(wrap_pyfunction!(cat, m)?)?;
    m.add_class::<Scene>()?;
    m.add_class::<Node>()?;
    m.add_class::<SceneDocument>()?;
    m.add("ParseError", py.get_type::<ParseError>())?;
    m.add("SceneError", py.get_type::<SceneError>())?;
    m.add("SceneWarning", py.get_type::<SceneWarning>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
