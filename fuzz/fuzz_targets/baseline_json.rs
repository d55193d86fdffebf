//! `cargo +nightly fuzz run baseline_json`: see ../README.md and ../common/harness.rs.
#![no_main]

#[allow(dead_code)]
#[path = "../common/harness.rs"]
mod harness;

libfuzzer_sys::fuzz_target!(|data: &[u8]| harness::baseline_json(data));
