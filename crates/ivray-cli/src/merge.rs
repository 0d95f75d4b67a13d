//! `ivray merge`: put the shards of `ivray render --tile/--crop` back into one image.
//!
//! A shard is an EXR whose `dataWindow` is its part of the `displayWindow` (the full image),
//! tagged by `ivray render` with the image it holds (colour or an AOV), its colour mode and a
//! fingerprint of the render's settings ([`ivray::output::read_shard`]). Merging checks that
//! the shards are parts of one image (same fingerprint, size, image and mode), that none is
//! partial, and that together they cover the image exactly once; then the image is written as
//! `ivray render -o` writes a whole one, so the file is byte-identical to a single render.

use crate::common::Failure;
use ivray::output::{self, Layer, Shard};
use ivray::render::{Frame, RenderStats, Window};
use std::path::{Path, PathBuf};

/// Arguments of `ivray merge`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The shards: .exr files written by `ivray render --tile I/N` or `--crop`, in any order.
    #[arg(required = true, value_name = "SHARD")]
    pub shards: Vec<PathBuf>,
    /// The merged image: .png (8-bit), .ppm, .exr or .pfm by extension; `-` writes PNG to
    /// stdout (colour only).
    #[arg(short, long, value_name = "FILE")]
    pub output: PathBuf,
}

/// `x0..x1 × y0..y1` in words, for messages.
fn describe(w: &Window) -> String {
    format!("columns {}..{}, rows {}..{}", w.x0, w.x1, w.y0, w.y1)
}

/// Whether two windows share a pixel.
fn overlap(a: &Window, b: &Window) -> bool {
    a.x0 < b.x1 && b.x0 < a.x1 && a.y0 < b.y1 && b.y0 < a.y1
}

/// A pixel no window covers, found on the rows where coverage can change (the top row and
/// each window's edges), so that it costs no scan of the whole image.
fn uncovered(windows: &[Window], width: u32, height: u32) -> Option<(u32, u32)> {
    let mut rows: Vec<u32> = vec![0];
    for w in windows {
        rows.extend([w.y0, w.y1]);
    }
    rows.retain(|&y| y < height);
    rows.sort_unstable();
    rows.dedup();
    for y in rows {
        let mut spans: Vec<(u32, u32)> = windows
            .iter()
            .filter(|w| w.y0 <= y && y < w.y1)
            .map(|w| (w.x0, w.x1))
            .collect();
        spans.sort_unstable();
        let mut x = 0;
        for (x0, x1) in spans {
            if x0 > x {
                return Some((x, y));
            }
            x = x.max(x1);
        }
        if x < width {
            return Some((x, y));
        }
    }
    None
}

/// Checks that `shards` are the parts of one complete image, naming the file at fault.
fn check(shards: &[(PathBuf, Shard)]) -> Result<(), Failure> {
    let Some((first_path, first)) = shards.first() else {
        return Err(Failure("merge needs at least one shard".into()));
    };
    let (fp, f) = (first_path.display(), &first.placement);
    for (path, s) in shards {
        let p = &s.placement;
        if let Some((done, total)) = p.partial {
            return Err(Failure(format!(
                "{}: a partial shard (its render was interrupted with {done} of {total} tiles \
                 done): render that shard again",
                path.display()
            )));
        }
        if (p.full_width, p.full_height) != (f.full_width, f.full_height) {
            return Err(Failure(format!(
                "{} is a part of a {}×{} image, {fp} of a {}×{} one: the shards must come from \
                 renders of one --size",
                path.display(),
                p.full_width,
                p.full_height,
                f.full_width,
                f.full_height
            )));
        }
        if s.layer != first.layer {
            return Err(Failure(format!(
                "{} holds the {}, {fp} the {}: merge the shards of one image at a time",
                path.display(),
                s.layer,
                first.layer
            )));
        }
        if s.color_mode != first.color_mode {
            return Err(Failure(format!(
                "{} and {fp} were rendered with different --color",
                path.display()
            )));
        }
        if p.render_id != f.render_id {
            return Err(Failure(format!(
                "{} comes from another render than {fp} (fingerprints {:016x} and {:016x}): \
                 every shard must be rendered from the same scene with the same flags (and, \
                 for --frames, the same frame)",
                path.display(),
                p.render_id.unwrap_or(0),
                f.render_id.unwrap_or(0)
            )));
        }
    }
    for (i, (pa, a)) in shards.iter().enumerate() {
        for (pb, b) in &shards[i + 1..] {
            let (wa, wb) = (&a.placement.window, &b.placement.window);
            if overlap(wa, wb) {
                let same = if pa == pb { " (the same file given twice)" } else { "" };
                return Err(Failure(format!(
                    "{} ({}) overlaps {} ({}){same}: each pixel must come from one shard",
                    pa.display(),
                    describe(wa),
                    pb.display(),
                    describe(wb)
                )));
            }
        }
    }
    // No overlaps, and every window inside the image: full coverage is a pixel count.
    let (width, height) = (f.full_width, f.full_height);
    let covered: u64 = shards.iter().map(|(_, s)| s.placement.window.pixels()).sum();
    let total = u64::from(width) * u64::from(height);
    if covered != total {
        let windows: Vec<Window> = shards.iter().map(|(_, s)| s.placement.window).collect();
        let example = uncovered(&windows, width, height)
            .map(|(x, y)| format!(", e.g. pixel {x},{y}"))
            .unwrap_or_default();
        return Err(Failure(format!(
            "the shards cover {covered} of the {width}×{height} image's {total} pixels: some \
             are missing{example} (give every shard, e.g. all of --tile 0/N … N-1/N)"
        )));
    }
    Ok(())
}

/// The full image from checked shards, as a frame the writers take.
fn assemble(shards: &[(PathBuf, Shard)]) -> Result<Frame, Failure> {
    let Some((_, first)) = shards.first() else {
        return Err(Failure("merge needs at least one shard".into()));
    };
    let (width, height) = (first.placement.full_width, first.placement.full_height);
    let nc = first.layer.channels().len();
    let pixels = width as usize * height as usize;
    let mut data = Vec::new();
    data.try_reserve_exact(pixels * nc)
        .map_err(|_| Failure(format!("cannot allocate a {width}×{height} image")))?;
    data.resize(pixels * nc, 0.0f32);
    for (_, s) in shards {
        let w = &s.placement.window;
        let row = w.width() as usize * nc;
        for (y, src) in (w.y0..w.y1).zip(s.data.chunks_exact(row)) {
            let at = (y as usize * width as usize + w.x0 as usize) * nc;
            if let Some(dst) = data.get_mut(at..at + row) {
                dst.copy_from_slice(src);
            }
        }
    }
    let triples = |v: &[f32]| -> Vec<[f32; 3]> {
        v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
    };
    let mut frame = Frame {
        width,
        height,
        color: Vec::new(),
        color_mode: first.color_mode,
        depth: None,
        normal: None,
        id: None,
        albedo: None,
        stats: RenderStats::default(),
    };
    match first.layer {
        Layer::Color => frame.color = triples(&data),
        Layer::Aov(output::Aov::Depth) => frame.depth = Some(data),
        // Ids were written as floats, exact up to 2²⁴; the cast gives them back.
        Layer::Aov(output::Aov::Id) => frame.id = Some(data.iter().map(|&v| v as i32).collect()),
        Layer::Aov(output::Aov::Normal) => frame.normal = Some(triples(&data)),
        Layer::Aov(output::Aov::Albedo) => frame.albedo = Some(triples(&data)),
    }
    Ok(frame)
}

/// Merges the shards as the arguments say.
///
/// # Errors
/// A [`Failure`] naming the shard at fault (unreadable, not an ivray shard, partial, from
/// another render, overlapping) or the gap in coverage, or the output that cannot be written.
pub fn run(args: &Args) -> Result<(), Failure> {
    output::check_color_path(&args.output).map_err(|e| Failure(e.to_string()))?;
    let shards = args
        .shards
        .iter()
        .map(|p| {
            output::read_shard(p)
                .map(|s| (p.clone(), s))
                .map_err(|e| Failure(e.to_string()))
        })
        .collect::<Result<Vec<_>, Failure>>()?;
    check(&shards)?;
    let frame = assemble(&shards)?;
    let out: &Path = &args.output;
    match shards.first().map(|(_, s)| s.layer) {
        Some(Layer::Aov(aov)) => output::save_aov(&frame, aov, out),
        _ => output::save_color(&frame, out, &mut std::io::stdout().lock()),
    }
    .map_err(|e| Failure(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn w(x0: u32, y0: u32, x1: u32, y1: u32) -> Window {
        Window { x0, y0, x1, y1 }
    }

    #[test]
    fn a_gap_is_found_on_an_edge_row() {
        // Two rows of 16 with a hole at columns 10..20 of the second.
        let ws = [w(0, 0, 40, 16), w(0, 16, 10, 32), w(20, 16, 40, 32)];
        assert_eq!(uncovered(&ws, 40, 32), Some((10, 16)));
        assert_eq!(uncovered(&ws[..1], 40, 32), Some((0, 16)));
        assert_eq!(uncovered(&[w(0, 0, 40, 32)], 40, 32), None);
        assert_eq!(uncovered(&[w(1, 0, 40, 32)], 40, 32), Some((0, 0)));
        assert!(overlap(&w(0, 0, 10, 10), &w(9, 9, 20, 20)));
        assert!(!overlap(&w(0, 0, 10, 10), &w(10, 0, 20, 10)));
    }
}
