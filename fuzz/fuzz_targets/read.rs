//! Fuzz target: any bytes through `inventor::parse` (ASCII, binary, gzip), includes off.
//! The reader must return Ok or Err, never panic, hang or exhaust memory.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let opts = inventor::ReadOptions {
        resolve_includes: false,
        // gzip bombs: keep the decompressed size small enough for libFuzzer's RSS limit.
        max_decompressed: 64 << 20,
        ..Default::default()
    };
    let _ = inventor::parse(data, &opts);
});
