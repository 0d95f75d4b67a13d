//! Saving frames: colour and AOVs, the format chosen by the file extension.
//!
//! | extension | contents | notes |
//! |---|---|---|
//! | `.png` | 8-bit RGB | display values straight, or sRGB-encoded in linear mode |
//! | `.ppm` | 8-bit RGB, binary `P6` | same bytes as PNG |
//! | `.pfm` | 32-bit float, `PF` (RGB) or `Pf` (grey) | little-endian, rows bottom to top |
//! | `.exr` | 32-bit float, scanline, uncompressed | channels `R G B`, `Z` (depth) or `Y` (id) |
//!
//! `-` as the colour path writes PNG to the writer the caller passes (standard output).
//!
//! Files are written to a temporary file beside the target (`.NAME.PID.tmp`) and renamed over
//! it once complete, so a failed or interrupted write never leaves a truncated image under the
//! name asked for.
//!
//! A part of the image (a shard, `ivray render --tile/--crop`) is written only as OpenEXR: its
//! `dataWindow` is the part and its `displayWindow` the full image, the format's own way of
//! saying where a part lies, and string attributes `ivrayImage`, `ivrayColorMode` and
//! `ivrayRender` (a fingerprint of the render's settings) let [`read_shard`] and `ivray merge`
//! check the parts belong together. PFM, PNG and PPM have no room for a window (PFM's header
//! is three fixed lines), so they are refused for parts.
//!
//! An interrupted render ([`Placement::partial`]) says so inside the file where the format
//! has room: an EXR `comments` attribute and `ivrayPartial`, a PNG `tEXt` comment, a PPM `#`
//! comment line; a PFM cannot, and the caller's `.partial` file name carries it.
//!
//! The OpenEXR writer is written here from the file-layout description (magic, version,
//! header attributes, line-offset table, one scanline per chunk) instead of pulling in the
//! `exr` crate: the uncompressed single-part case is ~80 lines, while the crate and its
//! dependencies would roughly double the workspace's compile time on a 2-core machine.

use std::fmt;
use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

use render::{ColorMode, Frame, Window};

/// A file format for images.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ImageFormat {
    Png,
    Ppm,
    Pfm,
    Exr,
}

impl ImageFormat {
    /// The format named by a path's extension (case-insensitive).
    ///
    /// # Errors
    /// [`OutputError::UnknownExtension`].
    pub fn from_path(path: &Path) -> Result<ImageFormat, OutputError> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("png") => Ok(ImageFormat::Png),
            Some("ppm") => Ok(ImageFormat::Ppm),
            Some("pfm") => Ok(ImageFormat::Pfm),
            Some("exr") => Ok(ImageFormat::Exr),
            _ => Err(OutputError::UnknownExtension {
                path: path.to_path_buf(),
            }),
        }
    }

    /// Whether the format stores floats (so it can hold depth and ids).
    pub fn is_float(self) -> bool {
        matches!(self, ImageFormat::Pfm | ImageFormat::Exr)
    }
}

/// An arbitrary output variable of a [`Frame`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Aov {
    /// Single channel: distance to the first hit, +∞ for a miss.
    Depth,
    /// Three channels: world shading normal.
    Normal,
    /// Single channel: instance index, −1 for a miss (exact as float up to 2²⁴).
    Id,
    /// Three channels: diffuse colour.
    Albedo,
}

impl fmt::Display for Aov {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Aov::Depth => "depth",
            Aov::Normal => "normal",
            Aov::Id => "id",
            Aov::Albedo => "albedo",
        })
    }
}

/// Why an image could not be saved.
#[derive(Debug)]
pub enum OutputError {
    /// The extension names no supported format.
    UnknownExtension { path: PathBuf },
    /// Depth and id need a float format (`.exr` or `.pfm`).
    NeedsFloatFormat { path: PathBuf, aov: Aov },
    /// `-` (standard output) is only for the colour image.
    AovToStdout { aov: Aov },
    /// The frame was rendered without this AOV.
    MissingAov { aov: Aov },
    /// The frame's buffers don't match its size.
    BadFrame { expected: usize, actual: usize },
    /// The file could not be created.
    Create { path: PathBuf, source: io::Error },
    /// Writing failed part-way (`path` is `-` for standard output).
    Write { path: PathBuf, source: io::Error },
    /// A part of the image can only be written as OpenEXR (it records the window).
    WindowNeedsExr { path: PathBuf },
    /// A file given as a shard could not be read.
    Read { path: PathBuf, source: io::Error },
    /// A file given as a shard is not one that `ivray render --tile/--crop` writes.
    NotAShard { path: PathBuf, why: String },
}

impl fmt::Display for OutputError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            OutputError::UnknownExtension { path } => write!(
                f,
                "{}: unknown image extension (use .png, .ppm, .pfm or .exr)",
                path.display()
            ),
            OutputError::NeedsFloatFormat { path, aov } => write!(
                f,
                "{}: the {aov} AOV needs a float format (.exr or .pfm)",
                path.display()
            ),
            OutputError::AovToStdout { aov } => {
                write!(f, "the {aov} AOV can't be written to standard output")
            }
            OutputError::MissingAov { aov } => {
                write!(f, "the frame was rendered without the {aov} AOV")
            }
            OutputError::BadFrame { expected, actual } => write!(
                f,
                "frame buffer holds {actual} values where its size needs {expected}"
            ),
            OutputError::Create { path, source } => {
                write!(f, "{}: cannot create: {source}", path.display())
            }
            OutputError::Write { path, source } => {
                write!(f, "{}: cannot write: {source}", path.display())
            }
            OutputError::WindowNeedsExr { path } => write!(
                f,
                "{}: a part of the image (--tile, --crop) is written as .exr, which records \
                 where the part lies; `ivray merge` turns the parts into any format",
                path.display()
            ),
            OutputError::Read { path, source } => {
                write!(f, "{}: cannot read: {source}", path.display())
            }
            OutputError::NotAShard { path, why } => write!(
                f,
                "{}: not a shard written by `ivray render --tile/--crop`: {why}",
                path.display()
            ),
        }
    }
}

impl std::error::Error for OutputError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            OutputError::Create { source, .. }
            | OutputError::Write { source, .. }
            | OutputError::Read { source, .. } => Some(source),
            _ => None,
        }
    }
}

/// Which image of a render a file holds: the colour or one AOV.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Layer {
    Color,
    Aov(Aov),
}

impl Layer {
    /// The name stored in a shard's `ivrayImage` attribute.
    pub fn name(self) -> &'static str {
        match self {
            Layer::Color => "color",
            Layer::Aov(Aov::Depth) => "depth",
            Layer::Aov(Aov::Normal) => "normal",
            Layer::Aov(Aov::Id) => "id",
            Layer::Aov(Aov::Albedo) => "albedo",
        }
    }

    fn from_name(name: &str) -> Option<Layer> {
        Some(match name {
            "color" => Layer::Color,
            "depth" => Layer::Aov(Aov::Depth),
            "normal" => Layer::Aov(Aov::Normal),
            "id" => Layer::Aov(Aov::Id),
            "albedo" => Layer::Aov(Aov::Albedo),
            _ => return None,
        })
    }

    /// The channels a float file of this layer holds, in the order its data interleaves them.
    pub fn channels(self) -> &'static [&'static str] {
        match self {
            Layer::Aov(Aov::Depth) => &["Z"],
            Layer::Aov(Aov::Id) => &["Y"],
            _ => &["R", "G", "B"],
        }
    }
}

impl fmt::Display for Layer {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Layer::Color => f.write_str("colour"),
            Layer::Aov(aov) => write!(f, "{aov} AOV"),
        }
    }
}

/// Where a frame lies in the full image, and what else its file records.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Placement {
    /// The frame's pixels in the full image (the frame is this window's size).
    pub window: Window,
    pub full_width: u32,
    pub full_height: u32,
    /// `Some`: the file is a shard for `ivray merge`, tagged with this fingerprint of the
    /// render's settings (equal fingerprints: parts of one image). Needs EXR.
    pub render_id: Option<u64>,
    /// `Some((done, total))`: the render was interrupted with `done` of its `total` tiles
    /// rendered; the others hold the starting values (0, depth +∞, id −1).
    pub partial: Option<(u32, u32)>,
}

impl Placement {
    /// The whole image of `frame`, untagged and complete: how [`save_color`] writes.
    pub fn whole(frame: &Frame) -> Placement {
        Placement {
            window: Window::full(frame.width, frame.height),
            full_width: frame.width,
            full_height: frame.height,
            render_id: None,
            partial: None,
        }
    }

    /// Whether the window is the full image.
    pub fn is_whole(&self) -> bool {
        self.window == Window::full(self.full_width, self.full_height)
    }

    /// The sentence an interrupted file carries.
    fn partial_note(&self) -> Option<String> {
        self.partial.map(|(done, total)| {
            format!(
                "partial render: interrupted with {done} of {total} tiles finished; the \
                 unfinished pixels are 0 (depth +inf, id -1)"
            )
        })
    }

    /// The string attributes an EXR of `layer` gets: the partial note, and the shard tags.
    fn exr_attributes(&self, layer: Layer, mode: ColorMode) -> Vec<(&'static str, String)> {
        let mut attrs = Vec::new();
        if let (Some(note), Some((done, total))) = (self.partial_note(), self.partial) {
            attrs.push(("comments", note));
            attrs.push(("ivrayPartial", format!("{done}/{total}")));
        }
        if let Some(id) = self.render_id {
            attrs.push(("ivrayColorMode", color_mode_tag(mode).to_string()));
            attrs.push(("ivrayImage", layer.name().to_string()));
            attrs.push(("ivrayRender", format!("{id:016x}")));
        }
        attrs
    }

    /// The window must be the frame's size, and a part of the image needs EXR.
    fn check(&self, frame: &Frame, format: ImageFormat, path: &Path) -> Result<(), OutputError> {
        if (self.window.width(), self.window.height()) != (frame.width, frame.height)
            || !self.window.fits(self.full_width, self.full_height)
        {
            return Err(OutputError::BadFrame {
                expected: self.window.pixels() as usize,
                actual: frame.width as usize * frame.height as usize,
            });
        }
        if (!self.is_whole() || self.render_id.is_some()) && format != ImageFormat::Exr {
            return Err(OutputError::WindowNeedsExr {
                path: path.to_path_buf(),
            });
        }
        Ok(())
    }
}

fn color_mode_tag(mode: ColorMode) -> &'static str {
    match mode {
        ColorMode::Display => "display",
        ColorMode::Linear => "linear",
    }
}

/// Whether a path means standard output.
fn is_stdout(path: &Path) -> bool {
    path.as_os_str() == "-"
}

/// Saves the colour image, the format chosen by the extension; `-` writes PNG to `stdout`.
///
/// # Errors
/// Unknown extension, the file can't be created, or writing fails.
pub fn save_color(frame: &Frame, path: &Path, stdout: &mut dyn Write) -> Result<(), OutputError> {
    save_color_at(frame, &Placement::whole(frame), path, stdout)
}

/// Saves the colour image of `frame`, placed as `placement` says: a part of the image (or a
/// shard) as EXR with its windows and tags, an interrupted render with its note.
///
/// # Errors
/// As [`save_color`], and [`OutputError::WindowNeedsExr`] for a part in another format.
pub fn save_color_at(
    frame: &Frame,
    placement: &Placement,
    path: &Path,
    stdout: &mut dyn Write,
) -> Result<(), OutputError> {
    if is_stdout(path) {
        placement.check(frame, ImageFormat::Png, path)?;
        let wrap = |source| OutputError::Write {
            path: path.to_path_buf(),
            source,
        };
        write_color_at(frame, ImageFormat::Png, placement, stdout).map_err(wrap)?;
        return stdout.flush().map_err(wrap);
    }
    let format = ImageFormat::from_path(path)?;
    check_len(frame, frame.color.len())?;
    placement.check(frame, format, path)?;
    with_file(path, |w| write_color_at(frame, format, placement, w))
}

/// Saves one AOV: depth and id as single-channel float (`.exr`, `.pfm`); normal and albedo
/// as three channels, also in 8-bit formats (normal mapped to (N + 1)/2).
///
/// # Errors
/// Unknown or unsuitable extension, the AOV wasn't rendered, `-` given, or I/O failure.
pub fn save_aov(frame: &Frame, aov: Aov, path: &Path) -> Result<(), OutputError> {
    save_aov_at(frame, aov, &Placement::whole(frame), path)
}

/// Saves one AOV of `frame`, placed as `placement` says (see [`save_color_at`]).
///
/// # Errors
/// As [`save_aov`], and [`OutputError::WindowNeedsExr`] for a part in another format.
pub fn save_aov_at(
    frame: &Frame,
    aov: Aov,
    placement: &Placement,
    path: &Path,
) -> Result<(), OutputError> {
    let format = aov_format(aov, path)?;
    let len = match aov {
        Aov::Depth => frame.depth.as_ref().map(Vec::len),
        Aov::Normal => frame.normal.as_ref().map(Vec::len),
        Aov::Id => frame.id.as_ref().map(Vec::len),
        Aov::Albedo => frame.albedo.as_ref().map(Vec::len),
    }
    .ok_or(OutputError::MissingAov { aov })?;
    check_len(frame, len)?;
    placement.check(frame, format, path)?;
    with_file(path, |w| write_aov_at(frame, aov, format, placement, w))
}

/// Checks, before anything is rendered, that the colour image can be written to `path`:
/// `-` (PNG on stdout) or a known extension.
///
/// # Errors
/// [`OutputError::UnknownExtension`].
pub fn check_color_path(path: &Path) -> Result<(), OutputError> {
    if is_stdout(path) {
        return Ok(());
    }
    ImageFormat::from_path(path).map(|_| ())
}

/// The format an AOV is written in at `path`: a known extension that can hold it (depth and
/// id need a float format), never stdout. Used to check the paths before rendering.
///
/// # Errors
/// [`OutputError::AovToStdout`], [`OutputError::UnknownExtension`] or
/// [`OutputError::NeedsFloatFormat`].
pub fn aov_format(aov: Aov, path: &Path) -> Result<ImageFormat, OutputError> {
    if is_stdout(path) {
        return Err(OutputError::AovToStdout { aov });
    }
    let format = ImageFormat::from_path(path)?;
    if matches!(aov, Aov::Depth | Aov::Id) && !format.is_float() {
        return Err(OutputError::NeedsFloatFormat {
            path: path.to_path_buf(),
            aov,
        });
    }
    Ok(format)
}

/// Buffers hold exactly width·height entries; a mismatch would misplace rows.
fn check_len(frame: &Frame, actual: usize) -> Result<(), OutputError> {
    let expected = frame.width as usize * frame.height as usize;
    if actual == expected {
        Ok(())
    } else {
        Err(OutputError::BadFrame { expected, actual })
    }
}

/// Writes `path` through `body`: into a temporary file beside it (same folder, so the rename
/// cannot cross file systems), renamed over `path` only once everything is written and
/// flushed; on failure the temporary file is removed. Errors carry `path`.
fn with_file(
    path: &Path,
    body: impl FnOnce(&mut dyn Write) -> io::Result<()>,
) -> Result<(), OutputError> {
    let temp = temp_path(path);
    let file = File::create(&temp).map_err(|source| OutputError::Create {
        path: path.to_path_buf(),
        source,
    })?;
    let mut w = BufWriter::new(file);
    let written = body(&mut w)
        .and_then(|()| w.flush())
        .and_then(|()| std::fs::rename(&temp, path));
    if let Err(source) = written {
        drop(w);
        // Best effort: the write already failed, and that is the error worth reporting.
        let _ = std::fs::remove_file(&temp);
        return Err(OutputError::Write {
            path: path.to_path_buf(),
            source,
        });
    }
    Ok(())
}

/// `.NAME.PID.tmp` in the folder of `path`: hidden, and distinct per process so that two
/// renders writing the same name do not share one.
fn temp_path(path: &Path) -> PathBuf {
    let name = path.file_name().map_or_else(
        || "ivray-output".into(),
        |n| n.to_string_lossy().into_owned(),
    );
    path.with_file_name(format!(".{name}.{}.tmp", std::process::id()))
}

/// Writes the colour image in `format`: 8-bit formats get [`Frame::to_rgb8`] (display
/// values straight, or sRGB-encoded in linear mode); float formats the values as they are.
///
/// # Errors
/// The writer's I/O errors; PNG encoder errors as `io::Error`s.
pub fn write_color(frame: &Frame, format: ImageFormat, out: &mut dyn Write) -> io::Result<()> {
    write_color_at(frame, format, &Placement::whole(frame), out)
}

/// [`write_color`] of a frame placed as `placement` says: EXR gets its windows and
/// attributes, PNG and PPM the partial note. [`save_color_at`] checks the placement first.
///
/// # Errors
/// As [`write_color`].
pub fn write_color_at(
    frame: &Frame,
    format: ImageFormat,
    placement: &Placement,
    out: &mut dyn Write,
) -> io::Result<()> {
    let (w, h) = (frame.width, frame.height);
    let note = placement.partial_note();
    match format {
        ImageFormat::Png => write_png_rgb8_noted(out, w, h, &frame.to_rgb8(), note.as_deref()),
        ImageFormat::Ppm => write_ppm_noted(out, w, h, &frame.to_rgb8(), note.as_deref()),
        ImageFormat::Pfm => write_pfm(out, w, h, 3, frame.color.as_flattened()),
        ImageFormat::Exr => write_exr_image(
            out,
            &ExrImage {
                placement,
                names: Layer::Color.channels(),
                data: frame.color.as_flattened(),
                attributes: &placement.exr_attributes(Layer::Color, frame.color_mode),
            },
        ),
    }
}

/// Writes one AOV in `format` (missing AOVs write as an empty buffer; [`save_aov`] checks).
///
/// # Errors
/// The writer's I/O errors; depth or id in an 8-bit format is `InvalidInput`.
pub fn write_aov(
    frame: &Frame,
    aov: Aov,
    format: ImageFormat,
    out: &mut dyn Write,
) -> io::Result<()> {
    write_aov_at(frame, aov, format, &Placement::whole(frame), out)
}

/// [`write_aov`] of a frame placed as `placement` says (see [`write_color_at`]).
///
/// # Errors
/// As [`write_aov`].
pub fn write_aov_at(
    frame: &Frame,
    aov: Aov,
    format: ImageFormat,
    placement: &Placement,
    out: &mut dyn Write,
) -> io::Result<()> {
    let (w, h) = (frame.width, frame.height);
    let three = |v: &Option<Vec<[f32; 3]>>| v.as_deref().unwrap_or(&[]).as_flattened().to_vec();
    let layer = Layer::Aov(aov);
    let channels = layer.channels();
    let data: Vec<f32> = match aov {
        Aov::Depth => frame.depth.clone().unwrap_or_default(),
        Aov::Id => frame
            .id
            .as_deref()
            .unwrap_or(&[])
            .iter()
            .map(|&i| i as f32)
            .collect(),
        Aov::Normal => three(&frame.normal),
        Aov::Albedo => three(&frame.albedo),
    };
    let note = placement.partial_note();
    match format {
        ImageFormat::Pfm => write_pfm(out, w, h, channels.len(), &data),
        ImageFormat::Exr => write_exr_image(
            out,
            &ExrImage {
                placement,
                names: channels,
                data: &data,
                attributes: &placement.exr_attributes(layer, frame.color_mode),
            },
        ),
        ImageFormat::Png | ImageFormat::Ppm => {
            if channels.len() != 3 {
                return Err(io::Error::new(
                    io::ErrorKind::InvalidInput,
                    format!("the {aov} AOV needs a float format"),
                ));
            }
            let bytes: Vec<u8> = data
                .iter()
                .map(|&c| match aov {
                    Aov::Normal => render::quantize(0.5 * (c + 1.0)),
                    _ => render::quantize(c),
                })
                .collect();
            if format == ImageFormat::Png {
                write_png_rgb8_noted(out, w, h, &bytes, note.as_deref())
            } else {
                write_ppm_noted(out, w, h, &bytes, note.as_deref())
            }
        }
    }
}

/// 8-bit RGB PNG, rows from the top.
///
/// # Errors
/// The writer's I/O errors; encoder errors (e.g. size mismatch) as `InvalidData`.
pub fn write_png_rgb8(out: &mut dyn Write, width: u32, height: u32, rgb: &[u8]) -> io::Result<()> {
    write_png_rgb8_noted(out, width, height, rgb, None)
}

/// [`write_png_rgb8`] with an optional `tEXt` chunk `Comment` (ASCII) before the pixels.
fn write_png_rgb8_noted(
    out: &mut dyn Write,
    width: u32,
    height: u32,
    rgb: &[u8],
    note: Option<&str>,
) -> io::Result<()> {
    let mut encoder = png::Encoder::new(out, width, height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let to_io = |e: png::EncodingError| match e {
        png::EncodingError::IoError(e) => e,
        other => io::Error::new(io::ErrorKind::InvalidData, other.to_string()),
    };
    if let Some(note) = note {
        encoder
            .add_text_chunk("Comment".into(), note.into())
            .map_err(to_io)?;
    }
    let mut writer = encoder.write_header().map_err(to_io)?;
    writer.write_image_data(rgb).map_err(to_io)?;
    writer.finish().map_err(to_io)
}

/// Binary PPM (`P6`, maxval 255), rows from the top.
///
/// # Errors
/// The writer's I/O errors.
pub fn write_ppm(out: &mut dyn Write, width: u32, height: u32, rgb: &[u8]) -> io::Result<()> {
    write_ppm_noted(out, width, height, rgb, None)
}

/// [`write_ppm`] with an optional `#` comment line after the magic (one line: newlines in
/// `note` become spaces, as a comment ends at the line's end).
fn write_ppm_noted(
    out: &mut dyn Write,
    width: u32,
    height: u32,
    rgb: &[u8],
    note: Option<&str>,
) -> io::Result<()> {
    match note {
        Some(note) => write!(
            out,
            "P6\n# {}\n{width} {height}\n255\n",
            note.replace(['\n', '\r'], " ")
        )?,
        None => write!(out, "P6\n{width} {height}\n255\n")?,
    }
    out.write_all(rgb)
}

/// Portable float map: `PF` (3 channels) or `Pf` (1 channel), scale −1 (little-endian),
/// rows from the bottom as the format requires. `data` is interleaved, rows from the top.
///
/// # Errors
/// The writer's I/O errors; a channel count other than 1 or 3, or a short buffer, is
/// `InvalidInput`.
pub fn write_pfm(
    out: &mut dyn Write,
    width: u32,
    height: u32,
    channels: usize,
    data: &[f32],
) -> io::Result<()> {
    let tag = match channels {
        1 => "Pf",
        3 => "PF",
        _ => return Err(invalid("PFM holds 1 or 3 channels")),
    };
    let row_len = width as usize * channels;
    if data.len() != row_len * height as usize {
        return Err(invalid("PFM data length does not match the image size"));
    }
    write!(out, "{tag}\n{width} {height}\n-1.0\n")?;
    let mut bytes = Vec::with_capacity(row_len * 4);
    // `rchunks` walks rows bottom first; a zero width has no rows to write.
    if row_len > 0 {
        for row in data.rchunks(row_len) {
            bytes.clear();
            bytes.extend(row.iter().flat_map(|v| v.to_le_bytes()));
            out.write_all(&bytes)?;
        }
    }
    Ok(())
}

fn invalid(msg: &str) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidInput, msg)
}

/// OpenEXR magic number 20000630, little-endian.
const EXR_MAGIC: [u8; 4] = [0x76, 0x2f, 0x31, 0x01];
/// Version 2, flags 0: single-part scanline file with short names.
const EXR_VERSION: [u8; 4] = [2, 0, 0, 0];
/// Channel pixel type FLOAT (32-bit).
const EXR_FLOAT: i32 = 2;

/// Uncompressed single-part scanline OpenEXR with 32-bit float channels.
///
/// `names` are the channel names and `data` interleaves them per pixel in that order, rows
/// from the top. Channels are stored in the header and in each scanline in ascending name
/// order, as the format requires, whatever order `names` has.
///
/// Layout: magic, version, header (attributes `name\0 type\0 size value`, ended by `\0`),
/// one u64 offset per scanline, then per scanline `y: i32, size: i32` and each channel's
/// row of little-endian floats.
///
/// # Errors
/// The writer's I/O errors; an empty, unsorted-duplicate or overlong channel list, a short
/// buffer, or an image too large for the format is `InvalidInput`.
pub fn write_exr(
    out: &mut dyn Write,
    width: u32,
    height: u32,
    names: &[&str],
    data: &[f32],
) -> io::Result<()> {
    let placement = Placement {
        window: Window::full(width, height),
        full_width: width,
        full_height: height,
        render_id: None,
        partial: None,
    };
    write_exr_image(
        out,
        &ExrImage {
            placement: &placement,
            names,
            data,
            attributes: &[],
        },
    )
}

/// What [`write_exr_image`] writes: the data of `placement.window` (its `dataWindow`) in an
/// image of the full size (its `displayWindow`), and extra string attributes.
struct ExrImage<'a> {
    placement: &'a Placement,
    names: &'a [&'a str],
    data: &'a [f32],
    /// `(name, value)` string attributes, written after the required ones.
    attributes: &'a [(&'a str, String)],
}

/// [`write_exr`] of a window of a larger image, with extra attributes.
fn write_exr_image(out: &mut dyn Write, img: &ExrImage<'_>) -> io::Result<()> {
    let names = img.names;
    let win = img.placement.window;
    let nc = names.len();
    if nc == 0
        || names
            .iter()
            .any(|n| n.is_empty() || n.len() > 31 || n.contains('\0'))
    {
        return Err(invalid("EXR channel names must be 1 to 31 bytes"));
    }
    let mut order: Vec<usize> = (0..nc).collect();
    order.sort_by_key(|&i| names[i]);
    if order.windows(2).any(|w| names[w[0]] == names[w[1]]) {
        return Err(invalid("EXR channel names must differ"));
    }
    let (w, h) = (win.width() as usize, win.height() as usize);
    if img.data.len() != w * h * nc {
        return Err(invalid("EXR data length does not match the image size"));
    }
    let (full_w, full_h) = (img.placement.full_width, img.placement.full_height);
    if w == 0 || h == 0 || !win.fits(full_w, full_h) {
        return Err(invalid(
            "EXR image must have pixels inside its display window",
        ));
    }
    let box2i = |x0: u32, y0: u32, x1: u32, y1: u32| -> io::Result<Vec<u8>> {
        // Inclusive bounds, as the format stores them.
        let mut v = Vec::with_capacity(16);
        for c in [x0, y0, x1 - 1, y1 - 1] {
            let c = i32::try_from(c).map_err(|_| invalid("EXR image too large"))?;
            v.extend_from_slice(&c.to_le_bytes());
        }
        Ok(v)
    };
    let data_window = box2i(win.x0, win.y0, win.x1, win.y1)?;
    let display_window = box2i(0, 0, full_w, full_h)?;
    let line_bytes = w * nc * 4;
    let Ok(line_size) = i32::try_from(line_bytes) else {
        return Err(invalid("EXR scanline too large"));
    };

    let mut header = Vec::new();
    header.extend_from_slice(&EXR_MAGIC);
    header.extend_from_slice(&EXR_VERSION);
    let mut chlist = Vec::new();
    for &i in &order {
        chlist.extend_from_slice(names[i].as_bytes());
        chlist.push(0);
        chlist.extend_from_slice(&EXR_FLOAT.to_le_bytes());
        chlist.extend_from_slice(&[0, 0, 0, 0]); // pLinear 0, three reserved bytes
        chlist.extend_from_slice(&1i32.to_le_bytes()); // xSampling
        chlist.extend_from_slice(&1i32.to_le_bytes()); // ySampling
    }
    chlist.push(0);
    exr_attribute(&mut header, "channels", "chlist", &chlist);
    exr_attribute(&mut header, "compression", "compression", &[0]); // NO_COMPRESSION
    exr_attribute(&mut header, "dataWindow", "box2i", &data_window);
    exr_attribute(&mut header, "displayWindow", "box2i", &display_window);
    exr_attribute(&mut header, "lineOrder", "lineOrder", &[0]); // INCREASING_Y
    exr_attribute(
        &mut header,
        "pixelAspectRatio",
        "float",
        &1.0f32.to_le_bytes(),
    );
    exr_attribute(&mut header, "screenWindowCenter", "v2f", &[0; 8]);
    exr_attribute(
        &mut header,
        "screenWindowWidth",
        "float",
        &1.0f32.to_le_bytes(),
    );
    for (name, value) in img.attributes {
        exr_attribute(&mut header, name, "string", value.as_bytes());
    }
    header.push(0);
    out.write_all(&header)?;

    // Offsets from the start of the file: header, then the table, then equal-size chunks.
    let chunk = 8 + line_bytes as u64;
    let first = header.len() as u64 + 8 * h as u64;
    let mut table = Vec::with_capacity(8 * h);
    for y in 0..h as u64 {
        table.extend_from_slice(&(first + y * chunk).to_le_bytes());
    }
    out.write_all(&table)?;

    let mut line = Vec::with_capacity(8 + line_bytes);
    for (y, row) in (win.y0..).zip(img.data.chunks(w * nc)) {
        line.clear();
        // The window fits an image whose size passed `i32`, so `y` does too.
        line.extend_from_slice(&(y as i32).to_le_bytes());
        line.extend_from_slice(&line_size.to_le_bytes());
        for &c in &order {
            line.extend(row.iter().skip(c).step_by(nc).flat_map(|v| v.to_le_bytes()));
        }
        out.write_all(&line)?;
    }
    Ok(())
}

fn exr_attribute(header: &mut Vec<u8>, name: &str, kind: &str, value: &[u8]) {
    header.extend_from_slice(name.as_bytes());
    header.push(0);
    header.extend_from_slice(kind.as_bytes());
    header.push(0);
    // Attribute values here are at most a few hundred bytes.
    header.extend_from_slice(&(value.len() as i32).to_le_bytes());
    header.extend_from_slice(value);
}

/// A shard as [`read_shard`] found it.
#[derive(Clone, Debug, PartialEq)]
pub struct Shard {
    /// The image it holds.
    pub layer: Layer,
    /// How its colour values are to be read (the render's `--color`).
    pub color_mode: ColorMode,
    /// Its window in the full image, its fingerprint (always `Some`) and whether it is
    /// partial.
    pub placement: Placement,
    /// The window's values, interleaved per pixel in [`Layer::channels`] order, rows from the
    /// window's top.
    pub data: Vec<f32>,
}

/// Reads a shard written by [`save_color_at`] or [`save_aov_at`] with a `render_id`: the
/// uncompressed single-part scanline float EXR ivray writes, with its `ivray*` attributes.
///
/// # Errors
/// [`OutputError::Read`] when the file cannot be read; [`OutputError::NotAShard`] naming
/// what is wrong for anything else (not EXR, another EXR layout, no ivray tags, a header
/// that contradicts itself, a truncated file).
pub fn read_shard(path: &Path) -> Result<Shard, OutputError> {
    let bytes = std::fs::read(path).map_err(|source| OutputError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    parse_shard(&bytes).map_err(|why| OutputError::NotAShard {
        path: path.to_path_buf(),
        why,
    })
}

/// A position in a file's bytes; every read is bounds-checked.
struct Cursor<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Cursor<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.bytes.len());
        let Some(end) = end else {
            return Err(format!(
                "the file ends early (at byte {})",
                self.bytes.len()
            ));
        };
        let out = &self.bytes[self.at..end];
        self.at = end;
        Ok(out)
    }

    fn i32(&mut self) -> Result<i32, String> {
        let b = self.take(4)?;
        Ok(i32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    /// A NUL-terminated name of at most 255 bytes (EXR's long-name limit).
    fn name(&mut self) -> Result<&'a str, String> {
        let rest = self.bytes.get(self.at..).unwrap_or(&[]);
        let len = rest
            .iter()
            .take(256)
            .position(|&b| b == 0)
            .ok_or("a header name is unterminated or longer than 255 bytes")?;
        let name =
            std::str::from_utf8(self.take(len)?).map_err(|_| "a header name is not UTF-8")?;
        self.take(1)?;
        Ok(name)
    }
}

/// `box2i` as half-open bounds, `None` when inverted or negative.
fn parse_box2i(v: &[u8]) -> Option<Window> {
    if v.len() != 16 {
        return None;
    }
    let c = |i: usize| i32::from_le_bytes([v[i], v[i + 1], v[i + 2], v[i + 3]]);
    let (x0, y0, x1, y1) = (c(0), c(4), c(8), c(12));
    if x0 < 0 || y0 < 0 || x1 < x0 || y1 < y0 {
        return None;
    }
    // Inclusive maxima below i32::MAX, so +1 fits u32.
    Some(Window {
        x0: x0 as u32,
        y0: y0 as u32,
        x1: x1 as u32 + 1,
        y1: y1 as u32 + 1,
    })
}

fn parse_shard(bytes: &[u8]) -> Result<Shard, String> {
    let mut cur = Cursor { bytes, at: 0 };
    if cur.take(4).ok() != Some(&EXR_MAGIC[..]) {
        return Err("not an OpenEXR file".into());
    }
    if cur.take(4)? != EXR_VERSION {
        return Err(
            "an OpenEXR layout ivray does not write (tiled, deep, multi-part or long names)".into(),
        );
    }
    let mut attrs: Vec<(&str, &str, &[u8])> = Vec::new();
    loop {
        if cur.bytes.get(cur.at) == Some(&0) {
            cur.take(1)?;
            break;
        }
        let name = cur.name()?;
        let kind = cur.name()?;
        let size = usize::try_from(cur.i32()?)
            .map_err(|_| format!("attribute `{name}` has a negative size"))?;
        attrs.push((name, kind, cur.take(size)?));
    }
    let attr = |name: &str, kind: &str| -> Result<&[u8], String> {
        match attrs.iter().find(|a| a.0 == name) {
            Some(&(_, k, v)) if k == kind => Ok(v),
            Some(&(_, k, _)) => Err(format!("attribute `{name}` is a {k}, not a {kind}")),
            None => Err(format!("the header has no `{name}` attribute")),
        }
    };
    let text = |name: &str| -> Result<&str, String> {
        std::str::from_utf8(attr(name, "string")?)
            .map_err(|_| format!("attribute `{name}` is not UTF-8"))
    };
    let render_id = text("ivrayRender")
        .ok()
        .and_then(|t| u64::from_str_radix(t, 16).ok())
        .ok_or(
            "it has no ivrayRender fingerprint (an EXR from elsewhere, or a whole-image render)",
        )?;
    let layer = text("ivrayImage")
        .ok()
        .and_then(Layer::from_name)
        .ok_or("its ivrayImage attribute is missing or names no image ivray writes")?;
    let color_mode = match text("ivrayColorMode")? {
        "display" => ColorMode::Display,
        "linear" => ColorMode::Linear,
        other => return Err(format!("unknown ivrayColorMode `{other}`")),
    };
    let partial = match text("ivrayPartial") {
        Ok(t) => {
            let parsed = t
                .split_once('/')
                .and_then(|(d, n)| Some((d.parse().ok()?, n.parse().ok()?)));
            Some(parsed.ok_or_else(|| format!("bad ivrayPartial `{t}`"))?)
        }
        Err(_) => None,
    };
    if attr("compression", "compression")? != [0] {
        return Err("it is compressed (ivray writes and reads uncompressed EXR)".into());
    }
    if attr("lineOrder", "lineOrder")? != [0] {
        return Err("its scanlines are not in increasing-y order".into());
    }
    let window = parse_box2i(attr("dataWindow", "box2i")?).ok_or("bad dataWindow")?;
    let display = parse_box2i(attr("displayWindow", "box2i")?).ok_or("bad displayWindow")?;
    if (display.x0, display.y0) != (0, 0) {
        return Err("its displayWindow does not start at 0,0".into());
    }
    let (full_width, full_height) = (display.x1, display.y1);
    if !window.fits(full_width, full_height) {
        return Err(format!(
            "its dataWindow {},{},{},{} is not inside its {full_width}×{full_height} \
             displayWindow",
            window.x0, window.y0, window.x1, window.y1
        ));
    }
    // Channels: names in ascending order, each 32-bit float, sampling 1 1.
    let mut ch = Cursor {
        bytes: attr("channels", "chlist")?,
        at: 0,
    };
    let mut stored: Vec<&str> = Vec::new();
    while ch.bytes.get(ch.at).is_some_and(|&b| b != 0) {
        let name = ch.name()?;
        let kind = ch.i32()?;
        ch.take(4)?;
        let (xs, ys) = (ch.i32()?, ch.i32()?);
        if kind != EXR_FLOAT || (xs, ys) != (1, 1) {
            return Err(format!(
                "channel `{name}` is not 32-bit float sampled at every pixel"
            ));
        }
        stored.push(name);
    }
    let want = layer.channels();
    let mut sorted: Vec<&str> = want.to_vec();
    sorted.sort_unstable();
    if stored != sorted {
        return Err(format!(
            "its channels {stored:?} are not the {layer}'s {sorted:?}"
        ));
    }
    // Where each stored channel goes in the interleaved pixel.
    let slot: Vec<usize> = sorted
        .iter()
        .filter_map(|n| want.iter().position(|w| w == n))
        .collect();

    let (w, h, nc) = (
        window.width() as usize,
        window.height() as usize,
        want.len(),
    );
    let line_bytes = w * nc * 4;
    // Everything that follows must be in the file before anything is allocated for it.
    let needed = (h as u64).saturating_mul(16 + line_bytes as u64);
    if needed > (bytes.len() - cur.at) as u64 {
        return Err(format!(
            "the file ends early: a {w}×{h} window needs {needed} bytes after the header"
        ));
    }
    let mut offsets = Vec::with_capacity(h);
    for _ in 0..h {
        let b = cur.take(8)?;
        offsets.push(u64::from_le_bytes([
            b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7],
        ]));
    }
    let mut data = vec![0.0f32; w * h * nc];
    for (row, (&offset, out)) in offsets.iter().zip(data.chunks_mut(w * nc)).enumerate() {
        let at = usize::try_from(offset).map_err(|_| "a scanline offset is out of range")?;
        let mut line = Cursor { bytes, at };
        let y = line.i32()?;
        let size = line.i32()?;
        if i64::from(y) != i64::from(window.y0) + row as i64
            || usize::try_from(size).ok() != Some(line_bytes)
        {
            return Err(format!(
                "scanline {row} of the window is not where its table says"
            ));
        }
        let values = line.take(line_bytes)?;
        for (c, channel) in values.chunks_exact(w * 4).enumerate() {
            let s = slot.get(c).copied().unwrap_or(0);
            for (x, v) in channel.chunks_exact(4).enumerate() {
                if let Some(dst) = out.get_mut(x * nc + s) {
                    *dst = f32::from_le_bytes([v[0], v[1], v[2], v[3]]);
                }
            }
        }
    }
    Ok(Shard {
        layer,
        color_mode,
        placement: Placement {
            window,
            full_width,
            full_height,
            render_id: Some(render_id),
            partial,
        },
        data,
    })
}

/// Keeps the colour-mode semantics in one place for callers that print stats.
pub fn color_mode_name(mode: ColorMode) -> &'static str {
    match mode {
        ColorMode::Display => "display-referred (no gamma, as Inventor's OpenGL)",
        ColorMode::Linear => "linear (sRGB-encoded PNG/PPM, linear EXR/PFM)",
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use render::RenderStats;

    /// 2×2 frame: top row red, green; bottom row blue, (0.5, 0.25, 1.0).
    fn frame() -> Frame {
        Frame {
            width: 2,
            height: 2,
            color: vec![
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [0.0, 0.0, 1.0],
                [0.5, 0.25, 1.0],
            ],
            color_mode: ColorMode::Display,
            depth: Some(vec![1.5, f32::INFINITY, 3.0, 4.25]),
            normal: Some(vec![
                [0.0, 0.0, 1.0],
                [1.0, 0.0, 0.0],
                [0.0, -1.0, 0.0],
                [0.0; 3],
            ]),
            id: Some(vec![0, -1, 7, 2]),
            albedo: None,
            stats: RenderStats::default(),
        }
    }

    fn f32_at(bytes: &[u8], at: usize) -> f32 {
        f32::from_le_bytes(bytes[at..at + 4].try_into().unwrap())
    }

    fn i32_at(bytes: &[u8], at: usize) -> i32 {
        i32::from_le_bytes(bytes[at..at + 4].try_into().unwrap())
    }

    #[test]
    fn ppm_round_trip() {
        // Display values straight: 0.5 → 128, 0.25 → 64 (63.75 rounds up).
        let mut out = Vec::new();
        write_color(&frame(), ImageFormat::Ppm, &mut out).unwrap();
        let header = b"P6\n2 2\n255\n";
        assert_eq!(&out[..header.len()], header);
        let px = &out[header.len()..];
        assert_eq!(px, &[255, 0, 0, 0, 255, 0, 0, 0, 255, 128, 64, 255]);
    }

    #[test]
    fn png_round_trip_and_linear_mode() {
        let mut out = Vec::new();
        write_color(&frame(), ImageFormat::Png, &mut out).unwrap();
        let decoder = png::Decoder::new(out.as_slice());
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!((info.width, info.height), (2, 2));
        assert_eq!(info.color_type, png::ColorType::Rgb);
        assert_eq!(&buf[9..12], &[128, 64, 255]);
        // Linear: sRGB(0.5) = 0.735357 → 188, sRGB(0.25) = 0.537099 → 137.
        let lin = Frame {
            color_mode: ColorMode::Linear,
            ..frame()
        };
        let mut out = Vec::new();
        write_color(&lin, ImageFormat::Png, &mut out).unwrap();
        let mut reader = png::Decoder::new(out.as_slice()).read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size()];
        reader.next_frame(&mut buf).unwrap();
        assert_eq!(&buf[9..12], &[188, 137, 255]);
    }

    #[test]
    fn pfm_round_trip_is_bottom_to_top_little_endian() {
        let mut out = Vec::new();
        write_color(&frame(), ImageFormat::Pfm, &mut out).unwrap();
        let header = b"PF\n2 2\n-1.0\n";
        assert_eq!(&out[..header.len()], header);
        let d = &out[header.len()..];
        assert_eq!(d.len(), 4 * 3 * 4);
        // First stored row is the bottom one: blue, then (0.5, 0.25, 1).
        assert_eq!(f32_at(d, 0), 0.0);
        assert_eq!(f32_at(d, 8), 1.0);
        assert_eq!(f32_at(d, 12), 0.5);
        assert_eq!(f32_at(d, 16), 0.25);
        // Then the top row: red.
        assert_eq!(f32_at(d, 24), 1.0);
        // Depth as single channel: bottom row 3.0, 4.25, top row 1.5, ∞.
        let mut out = Vec::new();
        write_aov(&frame(), Aov::Depth, ImageFormat::Pfm, &mut out).unwrap();
        let header = b"Pf\n2 2\n-1.0\n";
        assert_eq!(&out[..header.len()], header);
        let d = &out[header.len()..];
        let vals: Vec<f32> = (0..4).map(|i| f32_at(d, 4 * i)).collect();
        assert_eq!(vals, vec![3.0, 4.25, 1.5, f32::INFINITY]);
    }

    /// Parses the header of an EXR written by [`write_exr`]: attributes by name, and the
    /// byte offset just past the header.
    fn parse_exr_header(bytes: &[u8]) -> (Vec<(String, String, Vec<u8>)>, usize) {
        assert_eq!(&bytes[..4], &EXR_MAGIC);
        assert_eq!(&bytes[4..8], &[2, 0, 0, 0]);
        let mut at = 8;
        let mut attrs = Vec::new();
        let cstr = |at: &mut usize| {
            let end = bytes[*at..].iter().position(|&b| b == 0).unwrap() + *at;
            let s = String::from_utf8(bytes[*at..end].to_vec()).unwrap();
            *at = end + 1;
            s
        };
        while bytes[at] != 0 {
            let name = cstr(&mut at);
            let kind = cstr(&mut at);
            let size = i32_at(bytes, at) as usize;
            at += 4;
            attrs.push((name, kind, bytes[at..at + size].to_vec()));
            at += size;
        }
        (attrs, at + 1)
    }

    #[test]
    fn exr_round_trip() {
        let mut out = Vec::new();
        write_color(&frame(), ImageFormat::Exr, &mut out).unwrap();
        let (attrs, end) = parse_exr_header(&out);
        let names: Vec<&str> = attrs.iter().map(|a| a.0.as_str()).collect();
        assert_eq!(
            names,
            [
                "channels",
                "compression",
                "dataWindow",
                "displayWindow",
                "lineOrder",
                "pixelAspectRatio",
                "screenWindowCenter",
                "screenWindowWidth"
            ]
        );
        // chlist: B, G, R (sorted), each FLOAT with sampling 1 1; 3·(2 + 16) + 1 = 55 bytes.
        let ch = &attrs[0].2;
        assert_eq!(attrs[0].1, "chlist");
        assert_eq!(ch.len(), 55);
        assert_eq!(&ch[..2], b"B\0");
        assert_eq!(i32_at(ch, 2), 2);
        assert_eq!(&ch[18..20], b"G\0");
        assert_eq!(&ch[36..38], b"R\0");
        assert_eq!(ch[54], 0);
        assert_eq!(attrs[1].2, vec![0]);
        let dw = &attrs[2].2;
        assert_eq!(
            [i32_at(dw, 0), i32_at(dw, 4), i32_at(dw, 8), i32_at(dw, 12)],
            [0, 0, 1, 1]
        );
        // Offset table: 2 scanlines of 8 + 2·3·4 = 32 bytes each, right after the table.
        let off0 = u64::from_le_bytes(out[end..end + 8].try_into().unwrap()) as usize;
        let off1 = u64::from_le_bytes(out[end + 8..end + 16].try_into().unwrap()) as usize;
        assert_eq!(off0, end + 16);
        assert_eq!(off1, off0 + 32);
        assert_eq!(out.len(), off1 + 32);
        // Scanline 1 (bottom): y = 1, size 24; B row (1, 1), G row (0, 0.25), R row (0, 0.5).
        assert_eq!(i32_at(&out, off1), 1);
        assert_eq!(i32_at(&out, off1 + 4), 24);
        let vals: Vec<f32> = (0..6).map(|i| f32_at(&out, off1 + 8 + 4 * i)).collect();
        assert_eq!(vals, vec![1.0, 1.0, 0.0, 0.25, 0.0, 0.5]);
        // Scanline 0: R row is (1, 0).
        assert_eq!(i32_at(&out, off0), 0);
        assert_eq!(f32_at(&out, off0 + 8 + 16), 1.0);
    }

    #[test]
    fn exr_single_channel_aovs() {
        let mut out = Vec::new();
        write_aov(&frame(), Aov::Id, ImageFormat::Exr, &mut out).unwrap();
        let (attrs, end) = parse_exr_header(&out);
        assert_eq!(&attrs[0].2[..2], b"Y\0");
        assert_eq!(attrs[0].2.len(), 19);
        let off0 = u64::from_le_bytes(out[end..end + 8].try_into().unwrap()) as usize;
        let vals: Vec<f32> = (0..2).map(|i| f32_at(&out, off0 + 8 + 4 * i)).collect();
        assert_eq!(vals, vec![0.0, -1.0]);
        let mut out = Vec::new();
        write_aov(&frame(), Aov::Depth, ImageFormat::Exr, &mut out).unwrap();
        let (attrs, _) = parse_exr_header(&out);
        assert_eq!(&attrs[0].2[..2], b"Z\0");
        // Unsorted names are stored sorted: (Y, X) data [1, 2] stores X = 2 first.
        let mut out = Vec::new();
        write_exr(&mut out, 1, 1, &["Y", "X"], &[1.0, 2.0]).unwrap();
        let (attrs, end) = parse_exr_header(&out);
        assert_eq!(&attrs[0].2[..2], b"X\0");
        let off0 = u64::from_le_bytes(out[end..end + 8].try_into().unwrap()) as usize;
        assert_eq!(f32_at(&out, off0 + 8), 2.0);
        assert!(write_exr(&mut Vec::new(), 1, 1, &["R", "R"], &[1.0, 2.0]).is_err());
        assert!(write_exr(&mut Vec::new(), 2, 1, &["R"], &[1.0]).is_err());
    }

    #[test]
    fn normal_aov_in_8_bit_maps_to_half_plus_half() {
        // N = (0,0,1) → (0.5, 0.5, 1) → (128, 128, 255).
        let mut out = Vec::new();
        write_aov(&frame(), Aov::Normal, ImageFormat::Ppm, &mut out).unwrap();
        assert_eq!(&out[11..14], &[128, 128, 255]);
    }

    #[test]
    fn clear_errors() {
        let dir = std::env::temp_dir().join(format!("ivray-output-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = frame();
        let mut sink = Vec::new();
        let e = save_color(&f, &dir.join("a.jpg"), &mut sink).unwrap_err();
        assert!(matches!(e, OutputError::UnknownExtension { .. }), "{e}");
        assert!(e.to_string().contains("a.jpg"));
        let e = save_color(&f, &dir.join("no/such/dir/a.png"), &mut sink).unwrap_err();
        assert!(matches!(e, OutputError::Create { .. }), "{e}");
        let e = save_aov(&f, Aov::Depth, &dir.join("d.png")).unwrap_err();
        assert!(matches!(e, OutputError::NeedsFloatFormat { .. }), "{e}");
        let e = save_aov(&f, Aov::Albedo, &dir.join("a.exr")).unwrap_err();
        assert!(
            matches!(e, OutputError::MissingAov { aov: Aov::Albedo }),
            "{e}"
        );
        let e = save_aov(&f, Aov::Depth, Path::new("-")).unwrap_err();
        assert!(matches!(e, OutputError::AovToStdout { .. }));
        let short = Frame {
            color: vec![[0.0; 3]],
            ..frame()
        };
        let e = save_color(&short, &dir.join("s.png"), &mut sink).unwrap_err();
        assert!(matches!(
            e,
            OutputError::BadFrame {
                expected: 4,
                actual: 1
            }
        ));
        // Stdout: PNG bytes to the given writer.
        save_color(&f, Path::new("-"), &mut sink).unwrap();
        assert_eq!(&sink[1..4], b"PNG");
        // Files by extension, upper case too.
        save_color(&f, &dir.join("c.PFM"), &mut sink).unwrap();
        assert_eq!(&std::fs::read(dir.join("c.PFM")).unwrap()[..2], b"PF");
        save_aov(&f, Aov::Id, &dir.join("id.exr")).unwrap();
        assert_eq!(&std::fs::read(dir.join("id.exr")).unwrap()[..4], &EXR_MAGIC);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A 3×2 window at (1, 1) of a 5×4 image, tagged as a shard.
    fn shard_placement(partial: Option<(u32, u32)>) -> Placement {
        Placement {
            window: Window {
                x0: 1,
                y0: 1,
                x1: 4,
                y1: 3,
            },
            full_width: 5,
            full_height: 4,
            render_id: Some(0xfeed_beef_0123_4567),
            partial,
        }
    }

    fn window_frame() -> Frame {
        let color: Vec<[f32; 3]> = (0..6).map(|i| [i as f32, 0.5 * i as f32, -1.0]).collect();
        Frame {
            width: 3,
            height: 2,
            color,
            color_mode: ColorMode::Linear,
            depth: Some(vec![1.0, 2.0, f32::INFINITY, 4.0, 5.0, 6.0]),
            normal: None,
            id: Some(vec![3, -1, 0, 1, 2, 16_777_216]),
            albedo: None,
            stats: RenderStats::default(),
        }
    }

    #[test]
    fn a_shard_records_its_windows_and_reads_back_exactly() {
        let f = window_frame();
        let place = shard_placement(None);
        let mut out = Vec::new();
        write_color_at(&f, ImageFormat::Exr, &place, &mut out).unwrap();
        let (attrs, _) = parse_exr_header(&out);
        let get = |n: &str| attrs.iter().find(|a| a.0 == n).unwrap().2.clone();
        let dw = get("dataWindow");
        assert_eq!(
            [
                i32_at(&dw, 0),
                i32_at(&dw, 4),
                i32_at(&dw, 8),
                i32_at(&dw, 12)
            ],
            [1, 1, 3, 2]
        );
        let disp = get("displayWindow");
        assert_eq!([i32_at(&disp, 8), i32_at(&disp, 12)], [4, 3]);
        assert_eq!(get("ivrayRender"), b"feedbeef01234567");
        assert_eq!(get("ivrayImage"), b"color");
        assert!(attrs.iter().all(|a| a.0 != "ivrayPartial"));
        let shard = parse_shard(&out).unwrap();
        assert_eq!(shard.layer, Layer::Color);
        assert_eq!(shard.color_mode, ColorMode::Linear);
        assert_eq!(shard.placement, place);
        assert_eq!(shard.data, f.color.as_flattened());
        // Single-channel AOVs, partial: the note and the counts come back.
        let place = shard_placement(Some((1, 4)));
        for aov in [Aov::Depth, Aov::Id] {
            let mut out = Vec::new();
            write_aov_at(&f, aov, ImageFormat::Exr, &place, &mut out).unwrap();
            let shard = parse_shard(&out).unwrap();
            assert_eq!(shard.layer, Layer::Aov(aov));
            assert_eq!(shard.placement.partial, Some((1, 4)));
            let want: Vec<f32> = match aov {
                Aov::Depth => f.depth.clone().unwrap(),
                _ => f.id.iter().flatten().map(|&i| i as f32).collect(),
            };
            assert_eq!(shard.data, want);
            let (attrs, _) = parse_exr_header(&out);
            let comment = &attrs.iter().find(|a| a.0 == "comments").unwrap().2;
            assert!(String::from_utf8_lossy(comment).contains("1 of 4 tiles"));
        }
    }

    #[test]
    fn a_damaged_or_foreign_shard_is_an_error_never_a_panic() {
        let f = window_frame();
        let mut good = Vec::new();
        write_color_at(&f, ImageFormat::Exr, &shard_placement(None), &mut good).unwrap();
        // Every truncation fails, with a reason.
        for len in 0..good.len() {
            assert!(
                parse_shard(&good[..len]).is_err(),
                "prefix {len} read as a shard"
            );
        }
        // Every single-byte change either fails or reads a shard of the same size.
        for at in 0..good.len() {
            for flip in [0x01u8, 0x80, 0xff] {
                let mut bad = good.clone();
                bad[at] ^= flip;
                if let Ok(s) = parse_shard(&bad) {
                    assert_eq!(s.data.len(), s.placement.window.pixels() as usize * 3);
                }
            }
        }
        // A plain EXR (a whole-image render) has no fingerprint.
        let mut plain = Vec::new();
        write_color(&frame(), ImageFormat::Exr, &mut plain).unwrap();
        let e = parse_shard(&plain).unwrap_err();
        assert!(e.contains("ivrayRender"), "{e}");
        assert!(parse_shard(b"PF\n2 2\n-1.0\n")
            .unwrap_err()
            .contains("not an OpenEXR"));
        // A huge window claimed by a short file is refused before any allocation.
        let mut huge = good.clone();
        let pos = good.windows(10).position(|w| w == b"dataWindow").unwrap() + 21;
        let big = [0xfe, 0xff, 0xff, 0x7f, 0xfe, 0xff, 0xff, 0x7f];
        huge[pos + 8..pos + 16].copy_from_slice(&big);
        let pos = good
            .windows(13)
            .position(|w| w == b"displayWindow")
            .unwrap()
            + 24;
        huge[pos + 8..pos + 16].copy_from_slice(&big);
        let e = parse_shard(&huge).unwrap_err();
        assert!(e.contains("ends early"), "{e}");
    }

    #[test]
    fn parts_of_an_image_need_exr_and_a_matching_frame() {
        let dir = std::env::temp_dir().join(format!("ivray-output-part-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = window_frame();
        let place = shard_placement(None);
        let mut sink = Vec::new();
        for name in ["p.png", "p.pfm", "p.ppm", "-"] {
            let path = if name == "-" {
                PathBuf::from("-")
            } else {
                dir.join(name)
            };
            let e = save_color_at(&f, &place, &path, &mut sink).unwrap_err();
            assert!(matches!(e, OutputError::WindowNeedsExr { .. }), "{e}");
        }
        let e = save_aov_at(&f, Aov::Depth, &place, &dir.join("d.pfm")).unwrap_err();
        assert!(matches!(e, OutputError::WindowNeedsExr { .. }), "{e}");
        // A frame of another size than the window is refused.
        let e = save_color_at(&frame(), &place, &dir.join("p.exr"), &mut sink).unwrap_err();
        assert!(matches!(e, OutputError::BadFrame { .. }), "{e}");
        save_color_at(&f, &place, &dir.join("p.exr"), &mut sink).unwrap();
        assert_eq!(read_shard(&dir.join("p.exr")).unwrap().placement, place);
        let e = read_shard(&dir.join("none.exr")).unwrap_err();
        assert!(matches!(e, OutputError::Read { .. }), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn partial_whole_images_say_so_in_png_and_ppm() {
        let f = frame();
        let place = Placement {
            partial: Some((3, 9)),
            ..Placement::whole(&f)
        };
        let mut out = Vec::new();
        write_color_at(&f, ImageFormat::Png, &place, &mut out).unwrap();
        let reader = png::Decoder::new(out.as_slice()).read_info().unwrap();
        let texts = &reader.info().uncompressed_latin1_text;
        assert!(texts
            .iter()
            .any(|t| t.keyword == "Comment" && t.text.contains("3 of 9 tiles")));
        let mut out = Vec::new();
        write_color_at(&f, ImageFormat::Ppm, &place, &mut out).unwrap();
        let text = String::from_utf8_lossy(&out[..80]);
        assert!(
            text.starts_with("P6\n# partial render: interrupted with 3 of 9"),
            "{text}"
        );
        // A complete render has neither.
        let mut out = Vec::new();
        write_color(&f, ImageFormat::Ppm, &mut out).unwrap();
        assert!(out.starts_with(b"P6\n2 2\n"));
    }

    #[test]
    fn writes_go_through_a_temporary_file_that_never_stays() {
        let dir = std::env::temp_dir().join(format!("ivray-output-atomic-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let target = dir.join("img.pfm");
        std::fs::write(&target, b"old").unwrap();
        // A failing body leaves the old file as it was and no temporary file.
        let e = with_file(&target, |w: &mut dyn Write| {
            w.write_all(b"half")?;
            Err(io::Error::other("disk full"))
        })
        .unwrap_err();
        assert!(matches!(e, OutputError::Write { .. }), "{e}");
        assert_eq!(std::fs::read(&target).unwrap(), b"old");
        let names = || -> Vec<String> {
            std::fs::read_dir(&dir)
                .unwrap()
                .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .collect()
        };
        assert_eq!(names(), ["img.pfm"]);
        // A good one replaces it whole.
        save_color(&frame(), &target, &mut Vec::new()).unwrap();
        assert_eq!(&std::fs::read(&target).unwrap()[..2], b"PF");
        assert_eq!(names(), ["img.pfm"]);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
