//! The Vulkan contexts the package opens, one per (device filter, validation), and the
//! validation check around each call.

use std::sync::{Arc, Mutex};

use glyphmarch::{Context, ContextOptions, Error};

/// A context made for a (device filter, validation) pair.
struct ContextEntry {
    device: Option<String>,
    validation: bool,
    ctx: Arc<Context>,
}

/// The Vulkan contexts made so far, one per (device filter, validation): made by the first call
/// that needs one (loading the Vulkan loader and driver and making a device takes a good part of
/// a small render on lavapipe) and reused by every later call.
///
/// They are leaked on purpose: a static is never dropped, so a context lives until the process
/// exits, and the operating system takes the device down with it. Destroying it from an
/// `atexit` hook instead would run while the interpreter finalizes, possibly after the driver's
/// own exit handlers (Mesa's) and with its worker threads stopping — an ordering no Vulkan
/// driver promises to survive — for no gain, since nothing is left to flush.
static CONTEXTS: Mutex<Vec<ContextEntry>> = Mutex::new(Vec::new());

/// `GLYPHMARCH_VALIDATION` set to 1 or true: the Khronos validation layer watches every call,
/// and any error it reports fails the call (the command line's `--validation`).
fn validation_on() -> bool {
    std::env::var("GLYPHMARCH_VALIDATION").is_ok_and(|v| v == "1" || v == "true")
}

/// The context for `device` (a case-insensitive substring of the device name, as `--device`;
/// `None` picks by type), made on first use.
pub(crate) fn context(device: Option<&str>) -> Result<Arc<Context>, Error> {
    let validation = validation_on();
    // A panic cannot happen while the lock is held (nothing below panics), but a poisoned lock
    // would still hold valid contexts.
    let mut contexts = CONTEXTS.lock().unwrap_or_else(|p| p.into_inner());
    if let Some(e) = contexts
        .iter()
        .find(|e| e.device.as_deref() == device && e.validation == validation)
    {
        return Ok(e.ctx.clone());
    }
    let ctx = Context::new(&ContextOptions {
        device: device.map(str::to_string),
        validation,
        ..Default::default()
    })?;
    contexts.push(ContextEntry {
        device: device.map(str::to_string),
        validation,
        ctx: ctx.clone(),
    });
    Ok(ctx)
}

/// Runs `work` and fails, as the command line does, when the validation layer reported errors
/// on `ctx` meanwhile.
pub(crate) fn validated<T>(
    ctx: &Context,
    work: impl FnOnce() -> Result<T, Error>,
) -> Result<T, Error> {
    let before = ctx.validation().errors();
    let out = work()?;
    let errors = ctx.validation().errors().saturating_sub(before);
    if errors > 0 {
        return Err(Error::Validation(errors));
    }
    Ok(out)
}
