//! Reading Texture2 `filename` images: resolved like `File` includes, decoded with limits.
//!
//! This is the one part of the lowering that touches the file system, and it runs after
//! [`super::lower`] (which lists the files in [`super::Lowered::texture_files`]), from
//! [`crate::prepare`]. A name resolves against the folder of the file the Texture2 node was
//! read from, then the current folder, then the search paths; a file outside the scene's
//! folder is refused unless [`inventor::ReadOptions::allow_outside_includes`] is set, as for
//! includes. PNG, JPEG, GIF, BMP and TGA go through the `image` crate with its decode limits
//! set; SGI `.rgb`/`.sgi` images (the Inventor era's format, detected by their magic number,
//! whatever the name) through [`decode_sgi`]. Any failure is a warning naming the file, and
//! the shapes it textures show their material.

use inventor::{Document, ReadOptions};
use render::{SceneDesc, Texture};
use std::path::{Path, PathBuf};

use super::TextureFile;

/// Limits on texture files, checked before decoding allocates.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TextureFileLimits {
    /// Largest file read, in bytes.
    pub max_file_bytes: u64,
    /// Most bytes a decoder may allocate.
    pub max_alloc: u64,
}

impl Default for TextureFileLimits {
    fn default() -> Self {
        TextureFileLimits {
            max_file_bytes: 256 << 20,
            max_alloc: 512 << 20,
        }
    }
}

/// A decoded image: `width × height` pixels of `components` bytes (1–4), rows from the
/// bottom up, as Inventor's SFImage stores them.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Decoded {
    pub width: u32,
    pub height: u32,
    pub components: u32,
    pub pixels: Vec<u8>,
}

/// The SGI image file magic number (big-endian 474).
const SGI_MAGIC: [u8; 2] = [0x01, 0xda];

/// Checks a declared size against the texture limits before anything is allocated for it.
fn check_size(width: u64, height: u64) -> Result<(), String> {
    if width == 0 || height == 0 {
        return Err(format!("the image is {width}×{height}"));
    }
    if width > Texture::MAX_SIDE as u64
        || height > Texture::MAX_SIDE as u64
        || width * height > Texture::MAX_TEXELS
    {
        return Err(format!(
            "the image declares {width}×{height} pixels, more than the {}-pixel, {}-per-side \
             limit",
            Texture::MAX_TEXELS,
            Texture::MAX_SIDE
        ));
    }
    Ok(())
}

/// Decodes an SGI image file (Haeberli, "The SGI Image File Format", version 1.00): a 512-byte
/// big-endian header (magic 474, storage 0 verbatim or 1 RLE, 1 byte per channel, dimension
/// 1–3, x, y and z sizes, colormap 0), then the channels one after another, each as rows from
/// the bottom up; RLE rows are found through tables of row offsets and lengths, and each is
/// runs of a count byte (high bit set: that many literal bytes follow; clear: the next byte
/// repeats that many times; 0 ends the row). 1–4 channels of 8 bits are read.
///
/// # Errors
/// A message for anything else (16-bit channels, colour-mapped files, more than 4 channels),
/// for a declared size over the texture limits (checked before allocating), and for data that
/// does not fit the header (truncated rows, offsets past the end, runs past the row).
pub fn decode_sgi(bytes: &[u8]) -> Result<Decoded, String> {
    let u16_at = |o: usize| -> Result<u16, String> {
        bytes
            .get(o..o + 2)
            .map(|b| u16::from_be_bytes([b[0], b[1]]))
            .ok_or_else(|| "the SGI header is truncated".to_string())
    };
    let u32_at = |o: usize| -> Result<u32, String> {
        bytes
            .get(o..o + 4)
            .map(|b| u32::from_be_bytes([b[0], b[1], b[2], b[3]]))
            .ok_or_else(|| "an SGI offset table is truncated".to_string())
    };
    if bytes.len() < 512 || bytes[..2] != SGI_MAGIC {
        return Err("not an SGI image (no 512-byte header with magic 474)".into());
    }
    let storage = bytes[2];
    let bpc = bytes[3];
    let dimension = u16_at(4)?;
    let (x, y, z) = (u16_at(6)? as u64, u16_at(8)? as u64, u16_at(10)? as u64);
    let colormap = u32_at(104)?;
    if bpc != 1 {
        return Err(format!(
            "SGI images of {bpc} bytes per channel are not read (8-bit only)"
        ));
    }
    if colormap != 0 {
        return Err(format!(
            "colour-mapped SGI images (colormap {colormap}) are not read"
        ));
    }
    let (y, z) = match dimension {
        1 => (1, 1),
        2 => (y, 1),
        3 => (y, z),
        d => return Err(format!("SGI dimension {d} (1, 2 or 3 expected)")),
    };
    if !(1..=4).contains(&z) {
        return Err(format!("an SGI image of {z} channels (1 to 4 are read)"));
    }
    check_size(x, y)?;
    let (w, h, c) = (x as usize, y as usize, z as usize);
    // Channel planes, each h rows of w bytes, bottom row first.
    let mut planes = vec![0u8; w * h * c];
    match storage {
        0 => {
            let data = bytes
                .get(512..512 + w * h * c)
                .ok_or("the SGI image data is truncated")?;
            planes.copy_from_slice(data);
        }
        1 => {
            let rows = h * c;
            for r in 0..rows {
                let start = u32_at(512 + 4 * r)? as usize;
                let len = u32_at(512 + 4 * (rows + r))? as usize;
                let src = bytes
                    .get(start..start.saturating_add(len))
                    .ok_or("an SGI RLE row lies past the end of the file")?;
                let out = &mut planes[r * w..(r + 1) * w];
                let mut o = 0usize;
                let mut i = 0usize;
                while let Some(&b) = src.get(i) {
                    i += 1;
                    let count = (b & 0x7f) as usize;
                    if count == 0 {
                        break;
                    }
                    let dst = out
                        .get_mut(o..o + count)
                        .ok_or("an SGI RLE run is longer than its row")?;
                    if b & 0x80 != 0 {
                        let lit = src.get(i..i + count).ok_or("an SGI RLE row is truncated")?;
                        dst.copy_from_slice(lit);
                        i += count;
                    } else {
                        let v = *src.get(i).ok_or("an SGI RLE row is truncated")?;
                        dst.fill(v);
                        i += 1;
                    }
                    o += count;
                }
            }
        }
        s => return Err(format!("SGI storage {s} (0 verbatim or 1 RLE expected)")),
    }
    // Interleave: pixel (i, j) channel k is planes[k][j][i].
    let mut pixels = vec![0u8; w * h * c];
    for (k, plane) in planes.chunks_exact(w * h).enumerate() {
        for (p, &v) in plane.iter().enumerate() {
            pixels[p * c + k] = v;
        }
    }
    Ok(Decoded {
        width: w as u32,
        height: h as u32,
        components: c as u32,
        pixels,
    })
}

/// Decodes an image file's bytes: SGI by its magic number, else PNG, JPEG, GIF, BMP or TGA
/// by their signatures (TGA, which has none, by the name's extension), with the decoder's
/// limits set so that a file declaring a huge size fails before allocating. Greyscale stays
/// 1 component, grey+alpha 2, RGB 3 and RGBA 4; other layouts (16-bit) become 8-bit RGBA.
///
/// # Errors
/// A message when the format is unknown, the data is invalid, or the size is over the limits.
pub fn read_image(bytes: &[u8], name: &str, limits: &TextureFileLimits) -> Result<Decoded, String> {
    if bytes.starts_with(&SGI_MAGIC) {
        return decode_sgi(bytes);
    }
    let mut reader = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| e.to_string())?;
    if reader.format().is_none() {
        let ext = Path::new(name)
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        if matches!(
            ext.as_deref(),
            Some("tga") | Some("icb") | Some("vda") | Some("vst")
        ) {
            reader.set_format(image::ImageFormat::Tga);
        } else {
            return Err("not an image in a known format (PNG, JPEG, GIF, BMP, TGA, SGI)".into());
        }
    }
    let mut l = image::Limits::default();
    l.max_image_width = Some(Texture::MAX_SIDE);
    l.max_image_height = Some(Texture::MAX_SIDE);
    l.max_alloc = Some(limits.max_alloc);
    reader.limits(l);
    let img = reader.decode().map_err(|e| e.to_string())?;
    check_size(img.width() as u64, img.height() as u64)?;
    let (w, h) = (img.width(), img.height());
    let (components, mut pixels) = match img {
        image::DynamicImage::ImageLuma8(b) => (1, b.into_raw()),
        image::DynamicImage::ImageLumaA8(b) => (2, b.into_raw()),
        image::DynamicImage::ImageRgb8(b) => (3, b.into_raw()),
        other => (4, other.into_rgba8().into_raw()),
    };
    // Image files store the top row first; Inventor's images start at the bottom.
    let row = w as usize * components;
    if let Some(rows) = pixels.len().checked_div(row) {
        for r in 0..rows / 2 {
            let (top, bottom) = pixels.split_at_mut((rows - 1 - r) * row);
            top[r * row..(r + 1) * row].swap_with_slice(&mut bottom[..row]);
        }
    }
    Ok(Decoded {
        width: w,
        height: h,
        components: components as u32,
        pixels,
    })
}

/// Where `name` resolves from a Texture2 read from `including` (as includes resolve).
fn resolve(name: &str, including: Option<&Path>, opts: &ReadOptions) -> Option<PathBuf> {
    let path = Path::new(name);
    let mut candidates = Vec::new();
    if path.is_absolute() {
        candidates.push(path.to_path_buf());
    } else {
        let dir = including
            .and_then(Path::parent)
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        candidates.push(dir.join(path));
        candidates.push(Path::new(".").join(path));
    }
    for s in &opts.search_paths {
        candidates.push(s.join(path.strip_prefix("/").unwrap_or(path)));
    }
    candidates.into_iter().find(|c| c.is_file())
}

/// Reads and decodes one texture file for the Texture2 node of `file`.
fn load_one(
    file: &TextureFile,
    doc: &Document,
    opts: &ReadOptions,
    root: &Path,
    limits: &TextureFileLimits,
) -> Result<Decoded, String> {
    let including = doc
        .nodes
        .get(file.node.index())
        .and_then(|n| doc.sources.get(n.span.source.0 as usize))
        .and_then(|s| s.path.as_deref());
    let found = resolve(&file.name, including, opts).ok_or("not found")?;
    let canonical = found.canonicalize().map_err(|e| e.to_string())?;
    if !opts.allow_outside_includes && !canonical.starts_with(root) {
        return Err(format!(
            "it resolves to {}, outside the scene's folder {}; allow this with \
             --allow-outside-includes",
            found.display(),
            root.display()
        ));
    }
    let size = std::fs::metadata(&found).map_err(|e| e.to_string())?.len();
    if size > limits.max_file_bytes {
        return Err(format!(
            "{size} bytes, more than the {}-byte limit",
            limits.max_file_bytes
        ));
    }
    let bytes = std::fs::read(&found).map_err(|e| e.to_string())?;
    read_image(&bytes, &file.name, limits)
}

/// Reads the texture files a lowering listed into `desc.textures`, replacing their
/// placeholders. A file that is missing, outside the scene's folder (without
/// `allow_outside_includes`), too large or undecodable gives a warning naming it, and every
/// material that uses it loses its texture (those shapes show their material, as SGI draws
/// them when a texture file cannot be read). Returns the warnings.
pub fn load_texture_files(
    desc: &mut SceneDesc,
    files: &[TextureFile],
    doc: &Document,
    opts: &ReadOptions,
) -> Vec<String> {
    let mut warnings = Vec::new();
    if files.is_empty() {
        return warnings;
    }
    let limits = TextureFileLimits::default();
    let top_dir = doc
        .sources
        .first()
        .and_then(|s| s.path.as_deref())
        .and_then(Path::parent)
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let root = top_dir
        .canonicalize()
        .unwrap_or_else(|_| top_dir.to_path_buf());
    for file in files {
        let slot = file.id.0 as usize;
        let Some(placeholder) = desc.textures.get(slot) else {
            continue;
        };
        let (wrap_s, wrap_t) = (placeholder.wrap_s, placeholder.wrap_t);
        let result = load_one(file, doc, opts, &root, &limits).and_then(|d| {
            Texture::new(d.width, d.height, d.components, &d.pixels, wrap_s, wrap_t)
                .map_err(|e| e.to_string())
        });
        match result {
            Ok(t) => desc.textures[slot] = t,
            Err(reason) => {
                warnings.push(format!(
                    "texture file \"{}\" not used: {reason}; the shapes it textures show their \
                     material",
                    file.name
                ));
                for m in &mut desc.materials {
                    if m.texture.is_some_and(|t| t.texture == file.id) {
                        m.texture = None;
                    }
                }
            }
        }
    }
    warnings
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 512-byte SGI header.
    fn header(storage: u8, dimension: u16, x: u16, y: u16, z: u16) -> Vec<u8> {
        let mut h = vec![0u8; 512];
        h[0..2].copy_from_slice(&SGI_MAGIC);
        h[2] = storage;
        h[3] = 1;
        h[4..6].copy_from_slice(&dimension.to_be_bytes());
        h[6..8].copy_from_slice(&x.to_be_bytes());
        h[8..10].copy_from_slice(&y.to_be_bytes());
        h[10..12].copy_from_slice(&z.to_be_bytes());
        h[16..20].copy_from_slice(&255u32.to_be_bytes()); // pixmax
        h
    }

    #[test]
    fn verbatim_rgb_written_by_hand() {
        // 2×2 RGB, planes R, G, B, each bottom row first.
        let mut f = header(0, 3, 2, 2, 3);
        f.extend_from_slice(&[10, 20, 30, 40]); // R: bottom (10, 20), top (30, 40)
        f.extend_from_slice(&[50, 60, 70, 80]); // G
        f.extend_from_slice(&[90, 100, 110, 120]); // B
        let d = decode_sgi(&f).unwrap();
        assert_eq!((d.width, d.height, d.components), (2, 2, 3));
        assert_eq!(
            d.pixels,
            [10, 50, 90, 20, 60, 100, 30, 70, 110, 40, 80, 120]
        );
    }

    #[test]
    fn rle_grey_alpha_written_by_hand() {
        // 4×1, two channels: grey is a run of 4 × 200; alpha literals 1, 2, 3, 4.
        let mut f = header(1, 3, 4, 1, 2);
        let table = 512 + 2 * 4 * 2; // starts and lengths of 2 rows
        let grey: Vec<u8> = vec![0x04, 200, 0x00];
        let alpha: Vec<u8> = vec![0x84, 1, 2, 3, 4, 0x00];
        let (g0, a0) = (table, table + grey.len());
        for v in [g0 as u32, a0 as u32, grey.len() as u32, alpha.len() as u32] {
            f.extend_from_slice(&v.to_be_bytes());
        }
        f.extend_from_slice(&grey);
        f.extend_from_slice(&alpha);
        let d = decode_sgi(&f).unwrap();
        assert_eq!((d.width, d.height, d.components), (4, 1, 2));
        assert_eq!(d.pixels, [200, 1, 200, 2, 200, 3, 200, 4]);
        // Through read_image too (detected by the magic, whatever the name).
        assert_eq!(
            read_image(&f, "x.png", &TextureFileLimits::default()).unwrap(),
            d
        );
    }

    #[test]
    fn hostile_sgi_files_are_errors_without_allocating() {
        // 65535 × 65535 × 4 declared with no data: refused by the size check, before the
        // 17 GB of planes would be allocated.
        let f = header(0, 3, 65535, 65535, 4);
        let e = decode_sgi(&f).unwrap_err();
        assert!(e.contains("65535×65535"), "{e}");
        // Truncated verbatim data, RLE offsets past the end, runs past the row.
        assert!(decode_sgi(&header(0, 3, 2, 2, 3)).is_err());
        let mut f = header(1, 2, 2, 1, 1);
        f.extend_from_slice(&9999u32.to_be_bytes());
        f.extend_from_slice(&3u32.to_be_bytes());
        assert!(decode_sgi(&f).is_err());
        let mut f = header(1, 2, 2, 1, 1);
        f.extend_from_slice(&520u32.to_be_bytes());
        f.extend_from_slice(&3u32.to_be_bytes());
        f.extend_from_slice(&[0x7f, 1, 0]);
        assert!(decode_sgi(&f).unwrap_err().contains("longer than its row"));
        // Not SGI at all; 16-bit; 5 channels.
        assert!(decode_sgi(b"hello").is_err());
        let mut f = header(0, 3, 1, 1, 1);
        f[3] = 2;
        assert!(decode_sgi(&f).is_err());
        assert!(decode_sgi(&header(0, 3, 1, 1, 5)).is_err());
    }

    #[test]
    fn random_sgi_files_never_panic() {
        // Headers with random storage, sizes and channel counts, followed by random tables
        // and data: every outcome is Ok or Err, never a panic or an allocation past the
        // limits (sizes stay small here so that the test is fast).
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        for _ in 0..2000 {
            let r = next();
            let x = (r % 9) as u16;
            let y = ((r >> 8) % 9) as u16;
            let z = ((r >> 16) % 6) as u16;
            let mut f = header((r >> 24) as u8 % 3, 1 + ((r >> 32) % 3) as u16, x, y, z);
            let extra = (next() % 200) as usize;
            for _ in 0..extra {
                f.push(next() as u8);
            }
            let _ = decode_sgi(&f);
            let _ = read_image(&f, "r.rgb", &TextureFileLimits::default());
            // Truncations of it too.
            let cut = (next() as usize) % (f.len() + 1);
            let _ = decode_sgi(&f[..cut]);
        }
    }

    #[test]
    fn hostile_png_declaring_a_huge_size_is_an_error() {
        // A PNG signature and an IHDR claiming 100000 × 100000 RGBA (40 GB), nothing else:
        // the decoder's limits refuse it from the header.
        let mut f = vec![0x89, b'P', b'N', b'G', 0x0d, 0x0a, 0x1a, 0x0a];
        let mut ihdr = Vec::new();
        ihdr.extend_from_slice(b"IHDR");
        ihdr.extend_from_slice(&100_000u32.to_be_bytes());
        ihdr.extend_from_slice(&100_000u32.to_be_bytes());
        ihdr.extend_from_slice(&[8, 6, 0, 0, 0]);
        f.extend_from_slice(&13u32.to_be_bytes());
        f.extend_from_slice(&ihdr);
        f.extend_from_slice(&crc32(&ihdr).to_be_bytes());
        let e = read_image(&f, "huge.png", &TextureFileLimits::default()).unwrap_err();
        assert!(!e.is_empty());
        assert!(read_image(b"GIF89a", "x.gif", &TextureFileLimits::default()).is_err());
        assert!(read_image(b"plain text", "x.txt", &TextureFileLimits::default()).is_err());
    }

    /// CRC-32 (ISO 3309, as PNG uses) of `data`.
    fn crc32(data: &[u8]) -> u32 {
        let mut c = 0xffff_ffffu32;
        for &b in data {
            c ^= b as u32;
            for _ in 0..8 {
                c = if c & 1 != 0 {
                    0xedb8_8320 ^ (c >> 1)
                } else {
                    c >> 1
                };
            }
        }
        !c
    }

    #[test]
    fn png_rows_come_bottom_up() {
        // A 1×2 grey PNG, top row 10, bottom row 200, written with the png crate.
        let mut out = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut out, 1, 2);
            enc.set_color(png::ColorType::Grayscale);
            enc.set_depth(png::BitDepth::Eight);
            let mut w = enc.write_header().unwrap();
            w.write_image_data(&[10, 200]).unwrap();
        }
        let d = read_image(&out, "a.png", &TextureFileLimits::default()).unwrap();
        assert_eq!((d.width, d.height, d.components), (1, 2, 1));
        assert_eq!(d.pixels, [200, 10]);
    }
}
