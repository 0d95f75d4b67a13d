//! Helpers shared by the golden-image tests: PNG files in and out, and the comparison of a
//! render with its reference (per channel |diff| ≤ 2/255 on at least 99.5 % of the pixels and
//! a mean |diff| of at most 0.5/255).

use std::path::Path;

/// `IVRAY_BLESS=1`: rewrite the reference images instead of comparing against them.
pub fn blessing() -> bool {
    std::env::var_os("IVRAY_BLESS").is_some_and(|v| v == "1")
}

/// The `.png` files in `dir` that are none of `names`: references no case checks. Panics
/// when `dir` cannot be read.
pub fn stale_references(dir: &Path, names: &[String]) -> Vec<String> {
    let entries = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e} (run with IVRAY_BLESS=1 first)", dir.display()));
    entries
        .flatten()
        .map(|entry| entry.file_name().to_string_lossy().into_owned())
        .filter(|name| name.ends_with(".png") && !names.contains(name))
        .collect()
}

/// Reads an 8-bit RGB PNG: (width, height, pixels).
pub fn read_png(path: &Path) -> Result<(u32, u32, Vec<u8>), String> {
    let file = std::fs::File::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let decoder = png::Decoder::new(std::io::BufReader::new(file));
    let mut reader = decoder
        .read_info()
        .map_err(|e| format!("{}: {e}", path.display()))?;
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader
        .next_frame(&mut buf)
        .map_err(|e| format!("{}: {e}", path.display()))?;
    if info.color_type != png::ColorType::Rgb || info.bit_depth != png::BitDepth::Eight {
        return Err(format!(
            "{}: expected 8-bit RGB, found {:?} {:?}",
            path.display(),
            info.color_type,
            info.bit_depth
        ));
    }
    buf.truncate(info.buffer_size());
    Ok((info.width, info.height, buf))
}

/// Writes an 8-bit RGB PNG; panics naming the file when it cannot.
pub fn write_png(path: &Path, width: u32, height: u32, rgb: &[u8]) {
    let mut out = Vec::new();
    ivray::output::write_png_rgb8(&mut out, width, height, rgb)
        .unwrap_or_else(|e| panic!("{}: cannot encode: {e}", path.display()));
    std::fs::write(path, out).unwrap_or_else(|e| panic!("{}: cannot write: {e}", path.display()));
}

/// Compares a render with its reference; `None` when within tolerance.
pub fn compare(name: &str, rgb: &[u8], reference: &[u8]) -> Option<String> {
    let mut over = 0usize; // pixels with some channel off by more than 2
    let mut sum = 0u64;
    let mut max = 0u8;
    for (a, b) in rgb.chunks(3).zip(reference.chunks(3)) {
        let d = a.iter().zip(b).map(|(x, y)| x.abs_diff(*y));
        max = max.max(d.clone().max().unwrap_or(0));
        if d.clone().any(|d| d > 2) {
            over += 1;
        }
        sum += d.map(u64::from).sum::<u64>();
    }
    let pixels = rgb.len() / 3;
    let mean = sum as f64 / rgb.len() as f64;
    // At least 99.5 % of the pixels within 2/255, mean |diff| at most 0.5/255.
    if (over as f64) <= 0.005 * pixels as f64 && mean <= 0.5 {
        return None;
    }
    Some(format!(
        "{name}: differs from its reference: {over} of {pixels} pixels off by more than 2/255, \
         mean |diff| {mean:.3}/255, max {max}/255"
    ))
}
