//! Helpers for the tests that run the `glyphmarch` binary: targets of the viewer package
//! only, since CARGO_BIN_EXE_glyphmarch exists there alone. Included as
//! `#[path = "common/binary.rs"] mod binary;` beside `mod common;`.
#![allow(dead_code)]

use std::process::{Command, Output};

/// The path of the `glyphmarch` binary under test.
pub const BIN: &str = env!("CARGO_BIN_EXE_glyphmarch");

/// The profile the binary was built in, as its outputs record it: the tests' own (`cargo test`
/// builds both in debug, `cargo test --release` both in release).
pub const PROFILE: &str = if cfg!(debug_assertions) {
    "debug"
} else {
    "release"
};

/// The `glyphmarch` binary under test, as a command to add arguments to.
pub fn bin() -> Command {
    Command::new(BIN)
}

/// What a command printed, stdout then stderr, for messages and assertions.
pub fn output_text(out: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

/// Asserts that a command succeeded; its stderr (shown when it did not).
pub fn assert_succeeded(out: &Output) -> String {
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "{stderr}");
    stderr
}

/// Asserts a clean failure of a command: exit status 1 (or 2 for argument errors), no panic,
/// and `needle` in the error message.
pub fn assert_fails_with(out: &Output, needle: &str) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success(),
        "expected failure, got success; stderr: {stderr}"
    );
    assert!(!stderr.contains("panicked"), "panic: {stderr}");
    assert!(
        matches!(out.status.code(), Some(1) | Some(2)),
        "exit status {:?}: {stderr}",
        out.status
    );
    assert!(stderr.contains(needle), "expected {needle:?} in: {stderr}");
}
