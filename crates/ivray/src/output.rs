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
//! The OpenEXR writer is written here from the file-layout description (magic, version,
//! header attributes, line-offset table, one scanline per chunk) instead of pulling in the
//! `exr` crate: the uncompressed single-part case is ~80 lines, while the crate and its
//! dependencies would roughly double the workspace's compile time on a 2-core machine.

use std::fmt;
use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

use render::{ColorMode, Frame};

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
        }
    }
}

impl std::error::Error for OutputError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            OutputError::Create { source, .. } | OutputError::Write { source, .. } => Some(source),
            _ => None,
        }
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
    if is_stdout(path) {
        let wrap = |source| OutputError::Write {
            path: path.to_path_buf(),
            source,
        };
        write_color(frame, ImageFormat::Png, stdout).map_err(wrap)?;
        return stdout.flush().map_err(wrap);
    }
    let format = ImageFormat::from_path(path)?;
    check_len(frame, frame.color.len())?;
    with_file(path, |w| write_color(frame, format, w))
}

/// Saves one AOV: depth and id as single-channel float (`.exr`, `.pfm`); normal and albedo
/// as three channels, also in 8-bit formats (normal mapped to (N + 1)/2).
///
/// # Errors
/// Unknown or unsuitable extension, the AOV wasn't rendered, `-` given, or I/O failure.
pub fn save_aov(frame: &Frame, aov: Aov, path: &Path) -> Result<(), OutputError> {
    let format = aov_format(aov, path)?;
    let len = match aov {
        Aov::Depth => frame.depth.as_ref().map(Vec::len),
        Aov::Normal => frame.normal.as_ref().map(Vec::len),
        Aov::Id => frame.id.as_ref().map(Vec::len),
        Aov::Albedo => frame.albedo.as_ref().map(Vec::len),
    }
    .ok_or(OutputError::MissingAov { aov })?;
    check_len(frame, len)?;
    with_file(path, |w| write_aov(frame, aov, format, w))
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

/// Creates `path`, runs `body` on a buffered writer, flushes; errors carry the path.
fn with_file(
    path: &Path,
    body: impl FnOnce(&mut dyn Write) -> io::Result<()>,
) -> Result<(), OutputError> {
    let file = File::create(path).map_err(|source| OutputError::Create {
        path: path.to_path_buf(),
        source,
    })?;
    let mut w = BufWriter::new(file);
    body(&mut w)
        .and_then(|()| w.flush())
        .map_err(|source| OutputError::Write {
            path: path.to_path_buf(),
            source,
        })
}

/// Writes the colour image in `format`: 8-bit formats get [`Frame::to_rgb8`] (display
/// values straight, or sRGB-encoded in linear mode); float formats the values as they are.
///
/// # Errors
/// The writer's I/O errors; PNG encoder errors as `io::Error`s.
pub fn write_color(frame: &Frame, format: ImageFormat, out: &mut dyn Write) -> io::Result<()> {
    let (w, h) = (frame.width, frame.height);
    match format {
        ImageFormat::Png => write_png_rgb8(out, w, h, &frame.to_rgb8()),
        ImageFormat::Ppm => write_ppm(out, w, h, &frame.to_rgb8()),
        ImageFormat::Pfm => write_pfm(out, w, h, 3, frame.color.as_flattened()),
        ImageFormat::Exr => write_exr(out, w, h, &["R", "G", "B"], frame.color.as_flattened()),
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
    let (w, h) = (frame.width, frame.height);
    let three = |v: &Option<Vec<[f32; 3]>>| v.as_deref().unwrap_or(&[]).as_flattened().to_vec();
    let (channels, data): (&[&str], Vec<f32>) = match aov {
        Aov::Depth => (&["Z"], frame.depth.clone().unwrap_or_default()),
        Aov::Id => (
            &["Y"],
            frame
                .id
                .as_deref()
                .unwrap_or(&[])
                .iter()
                .map(|&i| i as f32)
                .collect(),
        ),
        Aov::Normal => (&["R", "G", "B"], three(&frame.normal)),
        Aov::Albedo => (&["R", "G", "B"], three(&frame.albedo)),
    };
    match format {
        ImageFormat::Pfm => write_pfm(out, w, h, channels.len(), &data),
        ImageFormat::Exr => write_exr(out, w, h, channels, &data),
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
                write_png_rgb8(out, w, h, &bytes)
            } else {
                write_ppm(out, w, h, &bytes)
            }
        }
    }
}

/// 8-bit RGB PNG, rows from the top.
///
/// # Errors
/// The writer's I/O errors; encoder errors (e.g. size mismatch) as `InvalidData`.
pub fn write_png_rgb8(out: &mut dyn Write, width: u32, height: u32, rgb: &[u8]) -> io::Result<()> {
    let mut encoder = png::Encoder::new(out, width, height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let to_io = |e: png::EncodingError| match e {
        png::EncodingError::IoError(e) => e,
        other => io::Error::new(io::ErrorKind::InvalidData, other.to_string()),
    };
    let mut writer = encoder.write_header().map_err(to_io)?;
    writer.write_image_data(rgb).map_err(to_io)?;
    writer.finish().map_err(to_io)
}

/// Binary PPM (`P6`, maxval 255), rows from the top.
///
/// # Errors
/// The writer's I/O errors.
pub fn write_ppm(out: &mut dyn Write, width: u32, height: u32, rgb: &[u8]) -> io::Result<()> {
    write!(out, "P6\n{width} {height}\n255\n")?;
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
    let (w, h) = (width as usize, height as usize);
    if data.len() != w * h * nc {
        return Err(invalid("EXR data length does not match the image size"));
    }
    let (Ok(x_max), Ok(y_max)) = (i32::try_from(width), i32::try_from(height)) else {
        return Err(invalid("EXR image too large"));
    };
    if width == 0 || height == 0 {
        return Err(invalid("EXR image must have pixels"));
    }
    let (x_max, y_max) = (x_max - 1, y_max - 1);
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
    let window: Vec<u8> = [0, 0, x_max, y_max]
        .iter()
        .flat_map(|v: &i32| v.to_le_bytes())
        .collect();
    exr_attribute(&mut header, "channels", "chlist", &chlist);
    exr_attribute(&mut header, "compression", "compression", &[0]); // NO_COMPRESSION
    exr_attribute(&mut header, "dataWindow", "box2i", &window);
    exr_attribute(&mut header, "displayWindow", "box2i", &window);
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
    for (y, row) in data.chunks(w * nc).enumerate() {
        line.clear();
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
}
