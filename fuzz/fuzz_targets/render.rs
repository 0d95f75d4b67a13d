//! Fuzz target: any bytes read as a scene, lowered, built and rendered at 12×10 pixels with
//! 4 jittered samples (so ray bundles are used) and every AOV. Each step must return Ok or Err,
//! never panic, hang or exhaust memory. Budgets are small so that a slow input stays under
//! libFuzzer's per-input timeout; the CROP mappings, transparency layers, NURBS and every
//! binding are reached through the scene text alone.
#![no_main]

use ivray::render::{self, Aovs, RenderSettings, SamplerKind, Shading};
use ivray::{LowerOptions, PrepareOptions, ShortPolygons};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let read = inventor::ReadOptions {
        resolve_includes: false,
        max_decompressed: 16 << 20,
        ..Default::default()
    };
    let Ok(doc) = inventor::parse(data, &read) else {
        return;
    };
    // The first byte picks the face-set rule, so both readings are fuzzed.
    let short_polygons = if data.first().is_some_and(|b| b & 1 == 1) {
        ShortPolygons::EndFaceSet
    } else {
        ShortPolygons::Skip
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
    let Ok(prepared) = ivray::prepare(&doc, None, &opts, 1.2) else {
        return;
    };
    let settings = RenderSettings {
        width: 12,
        height: 10,
        spp: 4,
        sampler: SamplerKind::Jittered,
        shading: Shading::Phong,
        threads: Some(1),
        aovs: Aovs {
            depth: true,
            normal: true,
            id: true,
            albedo: true,
        },
        ..RenderSettings::default()
    };
    let _ = render::render(&prepared.scene, &prepared.camera, &settings, &|_| {});
});
