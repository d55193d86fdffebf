//! `cargo +nightly fuzz run bval_bvec`: see ../README.md and ../common/harness.rs.
#![no_main]

#[allow(dead_code)]
#[path = "../common/harness.rs"]
mod harness;

libfuzzer_sys::fuzz_target!(|data: &[u8]| harness::bval_bvec(data));
