//! Fuzz target: any bytes read as a scene, lowered, built and rendered at 12×10 pixels with
//! 4 jittered samples (so ray bundles are used) and every AOV, under Phong or recursive ray
//! tracing; under ray tracing one pixel's ray tree is traced too. Each step must return Ok or
//! Err, never panic, hang or exhaust memory. Budgets are small so that a slow input stays
//! under libFuzzer's per-input timeout; the CROP mappings, transparency layers, NURBS, every
//! binding, mirrors and glass (RayMaterial), and the overlay's lines, points and Text2 labels
//! (LineSet, PointSet, DrawStyle LINES/POINTS with any lineWidth, segments crossing the eye
//! plane) are reached through the scene text alone.
//!
//! The input's last byte chooses the settings (a parseable input's first byte is always `#`
//! or gzip's 0x1f, but its last one is free: a trailing comment may end in any byte):
//!   bit 0      the face-set rule for short polygons (SGI skip or Coin end)
//!   bit 1      the shading model: Phong or ray tracing
//!   bits 2..4  ray tracing: --max-depth, 0..=6 (the value mod 7)
//!   bit 5      ray tracing: --min-weight 0 (trace every ray) or the default
//!   bits 6..7  ray tracing: the traced pixel's row offset (its column comes from the length)
#![no_main]

use ivray::render::{self, Aovs, RenderSettings, SamplerKind, Shading};
use ivray::{LowerOptions, PrepareOptions, ShortPolygons};
use libfuzzer_sys::fuzz_target;

const WIDTH: u32 = 12;
const HEIGHT: u32 = 10;

fuzz_target!(|data: &[u8]| {
    let read = inventor::ReadOptions {
        resolve_includes: false,
        max_decompressed: 16 << 20,
        ..Default::default()
    };
    let Ok(doc) = inventor::parse(data, &read) else {
        return;
    };
    let choice = data.last().copied().unwrap_or(0);
    let short_polygons = if choice & 1 == 1 {
        ShortPolygons::EndFaceSet
    } else {
        ShortPolygons::Skip
    };
    let raytrace = choice & 2 != 0;
    let max_depth = u32::from((choice >> 2) & 7) % 7;
    let min_weight = if choice & 0x20 != 0 {
        0.0
    } else {
        RenderSettings::DEFAULT_MIN_WEIGHT
    };
    let opts = PrepareOptions {
        read,
        lower: LowerOptions {
            max_instances: 20_000,
            max_triangles: 200_000,
            max_node_visits: 200_000,
            nurbs_segments: 4,
            short_polygons,
            ..LowerOptions::default()
        },
        ..PrepareOptions::default()
    };
    let Ok(prepared) = ivray::prepare(&doc, None, &opts, WIDTH as f32 / HEIGHT as f32) else {
        return;
    };
    let settings = RenderSettings {
        width: WIDTH,
        height: HEIGHT,
        spp: 4,
        sampler: SamplerKind::Jittered,
        shading: if raytrace {
            Shading::Raytrace
        } else {
            Shading::Phong
        },
        threads: Some(1),
        aovs: Aovs {
            depth: true,
            normal: true,
            id: true,
            albedo: true,
        },
        max_depth,
        min_weight,
        ..RenderSettings::default()
    };
    let _ = render::render(&prepared.scene, &prepared.camera, &settings, &|_| {});
    if raytrace {
        // The single-ray path with its tree (the render above goes through bundles).
        let x = (data.len() % WIDTH as usize) as u32;
        let y = ((usize::from(choice >> 6) + data.len() / WIDTH as usize) % HEIGHT as usize) as u32;
        let _ = render::trace_pixel(&prepared.scene, &prepared.camera, &settings, x, y);
    }
});
