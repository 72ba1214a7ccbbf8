//! GPU test harness: a context with the Khronos validation layer and synchronization
//! validation, and a check after each test (teardown included, so leaked objects count)
//! that fails on any validation warning or error.
//!
//! Without a Vulkan device a GPU test fails, unless `VASTWORLD_ALLOW_NO_GPU=1`, in which
//! case it prints a loud SKIPPED line and returns. `VASTWORLD_DEVICE=NAME|INDEX` selects
//! the device (e.g. a real GPU); `VASTWORLD_FORCE_STAGING=1` forces the staging path.

use super::context::{ContextOptions, GpuContext};
use super::device::DeviceSelector;
use super::error::GpuError;
use super::instance::{InstanceOptions, ValidationMessage};

/// The options every GPU test uses: validation + sync validation on.
pub fn test_options() -> ContextOptions {
    ContextOptions {
        instance: InstanceOptions {
            validation: true,
            sync_validation: true,
            ..Default::default()
        },
        device: std::env::var("VASTWORLD_DEVICE")
            .ok()
            .map(|s| s.parse().unwrap_or_default())
            .unwrap_or(DeviceSelector::Auto),
        force_staging: std::env::var("VASTWORLD_FORCE_STAGING").is_ok_and(|v| v == "1"),
        ..Default::default()
    }
}

/// What a validated run produced.
#[derive(Debug)]
pub enum Outcome<T> {
    /// The closure ran; `messages` are every validation warning/error, teardown included.
    Ran {
        result: anyhow::Result<T>,
        messages: Vec<ValidationMessage>,
    },
    /// No Vulkan device (or no loader) on this machine.
    NoDevice(String),
}

fn is_no_device(e: &GpuError) -> bool {
    matches!(e, GpuError::NoDevice | GpuError::Loader(_))
}

/// Creates a context with `opts`, runs `f`, destroys the context and collects messages.
pub fn run_validated<T>(opts: &ContextOptions, f: impl FnOnce(&GpuContext) -> anyhow::Result<T>) -> Outcome<T> {
    let ctx = match GpuContext::new(opts) {
        Ok(c) => c,
        Err(e) if is_no_device(&e) => return Outcome::NoDevice(e.to_string()),
        Err(e) => {
            return Outcome::Ran {
                result: Err(anyhow::Error::new(e).context("creating the GPU context")),
                messages: vec![],
            };
        }
    };
    let log = ctx.validation_log();
    let result = f(&ctx);
    drop(ctx); // teardown: the layer reports leaked objects here
    Outcome::Ran {
        result,
        messages: log.take(),
    }
}

/// True when GPU tests may skip for lack of a device.
pub fn allow_no_gpu() -> bool {
    std::env::var("VASTWORLD_ALLOW_NO_GPU").is_ok_and(|v| v == "1")
}

/// Runs a GPU test: panics on an error, on any validation message, or (unless allowed)
/// when no device exists. Returns `None` when skipped.
pub fn gpu_test<T>(name: &str, f: impl FnOnce(&GpuContext) -> anyhow::Result<T>) -> Option<T> {
    gpu_test_with(name, &test_options(), f)
}

/// [`gpu_test`] with explicit context options (validation is forced on).
pub fn gpu_test_with<T>(
    name: &str,
    opts: &ContextOptions,
    f: impl FnOnce(&GpuContext) -> anyhow::Result<T>,
) -> Option<T> {
    let mut opts = opts.clone();
    opts.instance.validation = true;
    match run_validated(&opts, f) {
        Outcome::NoDevice(why) => {
            if allow_no_gpu() {
                eprintln!("!!!!! SKIPPED GPU TEST `{name}`: {why} (VASTWORLD_ALLOW_NO_GPU=1) !!!!!");
                None
            } else {
                panic!(
                    "GPU test `{name}`: {why}. Install mesa-vulkan-drivers (lavapipe) or set \
                     VASTWORLD_ALLOW_NO_GPU=1 to skip GPU tests"
                );
            }
        }
        Outcome::Ran { result, messages } => {
            let report = messages.iter().map(|m| format!("  {m}\n")).collect::<String>();
            match result {
                Err(e) => panic!("GPU test `{name}` failed: {e:#}\nvalidation messages:\n{report}"),
                Ok(_) if !messages.is_empty() => {
                    panic!("GPU test `{name}`: {} validation message(s):\n{report}", messages.len())
                }
                Ok(v) => Some(v),
            }
        }
    }
}
