//! The C ABI (`include/vastworld.h`): a context (ours, or adopted from a host engine's
//! VkInstance/VkDevice/queue), scenes loaded from .vwdag files and ray cast on the GPU,
//! either in one call or as frames recorded into the host's own command buffers.
//!
//! Every entry point checks its pointers and sizes, returns a [`VwStatus`], and leaves the
//! message of a failure in [`vw_last_error`] (per thread). A panic never crosses the
//! boundary: it is caught and reported as `VW_ERROR_INTERNAL`. Handles are reference
//! counted inside, so a scene or frame keeps its context alive whatever the order in which
//! the host destroys them.

mod city;
mod context;
mod images;
mod render;
mod scene;
mod shafts;
mod views;

pub use city::*;
pub use context::*;
pub use images::*;
pub use render::*;
pub use scene::*;
pub use shafts::*;
pub use views::*;

use std::cell::RefCell;
use std::ffi::{CStr, CString, c_char};
use std::panic::{AssertUnwindSafe, catch_unwind};

/// Bumped whenever a struct or signature of the header changes.
pub const VW_ABI_VERSION: u32 = 2;

/// The result of every fallible call.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VwStatus {
    Ok = 0,
    /// A null pointer, a wrong `struct_size`, a non-finite or out-of-range value.
    InvalidArgument = 1,
    /// A file could not be read.
    Io = 2,
    /// A file is not a valid .vwdag.
    Format = 3,
    /// Vulkan, device memory or a device limit.
    Gpu = 4,
    /// A bug, caught at the boundary.
    Internal = 5,
}

/// A failure: its status and the message [`vw_last_error`] returns.
pub(crate) struct Fail(VwStatus, String);

pub(crate) fn invalid(m: impl Into<String>) -> Fail {
    Fail(VwStatus::InvalidArgument, m.into())
}

impl From<crate::gpu::GpuError> for Fail {
    fn from(e: crate::gpu::GpuError) -> Self {
        let status = match e {
            // A device name that names no device is the caller's argument, not a GPU failure.
            crate::gpu::GpuError::Invalid(_) | crate::gpu::GpuError::DeviceNotFound { .. } => VwStatus::InvalidArgument,
            _ => VwStatus::Gpu,
        };
        Fail(status, e.to_string())
    }
}

thread_local! {
    static LAST_ERROR: RefCell<CString> = RefCell::new(CString::default());
}

fn set_error(m: &str) {
    let c = CString::new(m.replace('\0', " ")).unwrap_or_default();
    LAST_ERROR.with(|e| *e.borrow_mut() = c);
}

/// Runs one entry point: its error (or panic) becomes the thread's last error.
pub(crate) fn call(f: impl FnOnce() -> Result<(), Fail>) -> VwStatus {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(())) => {
            set_error("");
            VwStatus::Ok
        }
        Ok(Err(Fail(status, m))) => {
            set_error(&m);
            status
        }
        Err(p) => {
            let what = p
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| p.downcast_ref::<String>().cloned())
                .unwrap_or_default();
            set_error(&format!("internal error (please report): {what}"));
            VwStatus::Internal
        }
    }
}

/// `p` as a reference, or an error naming `what`.
pub(crate) unsafe fn non_null<'a, T>(p: *const T, what: &str) -> Result<&'a T, Fail> {
    unsafe { p.as_ref() }.ok_or_else(|| invalid(format!("{what} is NULL")))
}

/// Checks a caller's struct for NULL and for the `struct_size` this library was built with
/// (`struct_size` is the first field of every struct the host fills). Only its first 4
/// bytes are read, so a smaller struct of another header version is never read past.
pub(crate) unsafe fn check_size<T>(p: *const T, what: &str) -> Result<(), Fail> {
    if p.is_null() {
        return Err(invalid(format!("{what} is NULL")));
    }
    let size = unsafe { std::ptr::read_unaligned(p as *const u32) } as usize;
    if size != std::mem::size_of::<T>() {
        return Err(invalid(format!(
            "{what}: struct_size {size}, this library's is {} (header and library differ)",
            std::mem::size_of::<T>()
        )));
    }
    Ok(())
}

/// A caller's filled struct, once [`check_size`] has passed.
pub(crate) unsafe fn desc<'a, T>(p: *const T, what: &str) -> Result<&'a T, Fail> {
    unsafe { check_size(p, what)? };
    Ok(unsafe { &*p })
}

/// Sets a handle out-parameter to NULL first, so a failed call never leaves a stale one.
pub(crate) unsafe fn clear<T>(out: *mut *mut T) {
    if !out.is_null() {
        unsafe { *out = std::ptr::null_mut() };
    }
}

/// Drops a handle for a destroy function: never sets the last error, never unwinds.
pub(crate) unsafe fn destroy<T>(p: *mut T) {
    if !p.is_null() {
        let _ = catch_unwind(AssertUnwindSafe(|| drop(unsafe { Box::from_raw(p) })));
    }
}

/// A NUL-terminated UTF-8 string argument.
pub(crate) unsafe fn string<'a>(p: *const c_char, what: &str) -> Result<&'a str, Fail> {
    if p.is_null() {
        return Err(invalid(format!("{what} is NULL")));
    }
    unsafe { CStr::from_ptr(p) }
        .to_str()
        .map_err(|_| invalid(format!("{what} is not UTF-8")))
}

/// Stores `v` in the handle out-parameter `out`.
pub(crate) unsafe fn give<T>(out: *mut *mut T, v: T) -> Result<(), Fail> {
    if out.is_null() {
        return Err(invalid("the output handle pointer is NULL"));
    }
    unsafe { *out = Box::into_raw(Box::new(v)) };
    Ok(())
}

/// The ABI version the library was built with ([`VW_ABI_VERSION`]).
#[unsafe(no_mangle)]
pub extern "C" fn vw_abi_version() -> u32 {
    VW_ABI_VERSION
}

/// The library's version, e.g. "0.1.0".
#[unsafe(no_mangle)]
pub extern "C" fn vw_version() -> *const c_char {
    static V: &CStr = match CStr::from_bytes_with_nul(concat!(env!("CARGO_PKG_VERSION"), "\0").as_bytes()) {
        Ok(v) => v,
        Err(_) => c"",
    };
    V.as_ptr()
}

/// The message of this thread's last failed call ("" after a successful one). Valid until
/// the thread's next call into the library.
#[unsafe(no_mangle)]
pub extern "C" fn vw_last_error() -> *const c_char {
    LAST_ERROR.with(|e| e.borrow().as_ptr())
}
