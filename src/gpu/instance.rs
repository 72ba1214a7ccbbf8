//! Vulkan instance: loader, optional Khronos validation (+ synchronization validation) and a
//! debug-utils messenger that counts and keeps validation warnings and errors.

use std::ffi::{CStr, c_void};
use std::sync::{Arc, Mutex};

use ash::{ext, vk};

use super::error::{GpuError, GpuResult, VkContext};

const VALIDATION_LAYER: &CStr = c"VK_LAYER_KHRONOS_validation";

/// The Vulkan API version vastworld asks for and requires of devices.
pub const API_VERSION: u32 = vk::API_VERSION_1_3;

/// How an instance is created.
#[derive(Clone, Debug, Default)]
pub struct InstanceOptions {
    /// Enable VK_LAYER_KHRONOS_validation (an error if the layer is missing).
    pub validation: bool,
    /// Also enable synchronization validation (needs `validation`).
    pub sync_validation: bool,
    /// More instance extensions (a window's surface extensions, for presenting); an error
    /// names any the loader does not offer.
    pub extensions: Vec<&'static CStr>,
}

/// One message of the validation layer.
#[derive(Clone, Debug)]
pub struct ValidationMessage {
    pub severity: vk::DebugUtilsMessageSeverityFlagsEXT,
    pub id_name: String,
    pub text: String,
}

impl std::fmt::Display for ValidationMessage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let sev = if self.severity.contains(vk::DebugUtilsMessageSeverityFlagsEXT::ERROR) {
            "ERROR"
        } else {
            "WARNING"
        };
        write!(f, "[{sev}] {}: {}", self.id_name, self.text)
    }
}

/// Validation warnings and errors seen so far. Shared with the messenger callback; it
/// outlives the instance so messages emitted during teardown (leaked objects) are kept.
#[derive(Debug, Default)]
pub struct ValidationLog {
    messages: Mutex<Vec<ValidationMessage>>,
}

impl ValidationLog {
    pub fn count(&self) -> usize {
        self.lock().len()
    }
    pub fn messages(&self) -> Vec<ValidationMessage> {
        self.lock().clone()
    }
    /// Removes and returns every message.
    pub fn take(&self) -> Vec<ValidationMessage> {
        std::mem::take(&mut *self.lock())
    }
    fn lock(&self) -> std::sync::MutexGuard<'_, Vec<ValidationMessage>> {
        // A panic while holding the lock cannot corrupt a Vec of messages.
        self.messages.lock().unwrap_or_else(|e| e.into_inner())
    }
    /// Adds a message (the messenger's; also the CLI's fault injection in tests).
    pub fn push(&self, m: ValidationMessage) {
        self.lock().push(m);
    }
}

unsafe extern "system" fn messenger_callback(
    severity: vk::DebugUtilsMessageSeverityFlagsEXT,
    kind: vk::DebugUtilsMessageTypeFlagsEXT,
    data: *const vk::DebugUtilsMessengerCallbackDataEXT<'_>,
    user: *mut c_void,
) -> vk::Bool32 {
    // Only VALIDATION-type messages count: the loader adds GENERAL warnings when layers are
    // enabled through the environment, and those are not misuse of the API.
    if !kind.contains(vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION) || user.is_null() || data.is_null() {
        return vk::FALSE;
    }
    // SAFETY: `user` is the pointer of an `Arc<ValidationLog>` kept alive by the instance
    // until after vkDestroyInstance; `data` is valid for the duration of the callback.
    let (log, data) = unsafe { (&*(user as *const ValidationLog), &*data) };
    let cstr = |p: *const std::ffi::c_char| {
        if p.is_null() {
            String::new()
        } else {
            unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
        }
    };
    log.push(ValidationMessage {
        severity,
        id_name: cstr(data.p_message_id_name),
        text: cstr(data.p_message),
    });
    vk::FALSE
}

/// Creates a messenger create-info that reports into `log`.
pub(crate) fn messenger_info(log: &Arc<ValidationLog>) -> vk::DebugUtilsMessengerCreateInfoEXT<'static> {
    vk::DebugUtilsMessengerCreateInfoEXT::default()
        .message_severity(vk::DebugUtilsMessageSeverityFlagsEXT::WARNING | vk::DebugUtilsMessageSeverityFlagsEXT::ERROR)
        .message_type(
            vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION
                | vk::DebugUtilsMessageTypeFlagsEXT::GENERAL
                | vk::DebugUtilsMessageTypeFlagsEXT::PERFORMANCE,
        )
        .pfn_user_callback(Some(messenger_callback))
        .user_data(Arc::as_ptr(log) as *mut c_void)
}

/// A messenger attached to some instance (ours or adopted); destroyed before the instance.
pub(crate) struct Messenger {
    loader: ext::debug_utils::Instance,
    raw: vk::DebugUtilsMessengerEXT,
}

impl Messenger {
    pub(crate) fn new(entry: &ash::Entry, instance: &ash::Instance, log: &Arc<ValidationLog>) -> GpuResult<Self> {
        let loader = ext::debug_utils::Instance::new(entry, instance);
        let raw = unsafe { loader.create_debug_utils_messenger(&messenger_info(log), None) }
            .vk("vkCreateDebugUtilsMessengerEXT")?;
        Ok(Self { loader, raw })
    }
    pub(crate) fn destroy(&mut self) {
        if self.raw != vk::DebugUtilsMessengerEXT::null() {
            unsafe { self.loader.destroy_debug_utils_messenger(self.raw, None) };
            self.raw = vk::DebugUtilsMessengerEXT::null();
        }
    }
}

/// The instance plus what must die with it. Destroyed when the last device using it is.
pub struct Instance {
    pub entry: ash::Entry,
    pub raw: ash::Instance,
    pub(crate) messenger: Option<Messenger>,
    pub log: Arc<ValidationLog>,
    pub validation: bool,
    /// False when adopted from a host engine: then we never destroy it.
    owned: bool,
}

impl Instance {
    /// Loads libvulkan and creates an instance.
    pub fn new(opts: &InstanceOptions) -> GpuResult<Arc<Self>> {
        let entry = unsafe { ash::Entry::load() }.map_err(|e| GpuError::Loader(e.to_string()))?;
        let log = Arc::new(ValidationLog::default());

        let layers_avail =
            unsafe { entry.enumerate_instance_layer_properties() }.vk("vkEnumerateInstanceLayerProperties")?;
        let has_validation = layers_avail
            .iter()
            .any(|l| l.layer_name_as_c_str().is_ok_and(|n| n == VALIDATION_LAYER));
        if opts.validation && !has_validation {
            return Err(GpuError::ValidationLayerMissing);
        }
        let exts_avail = unsafe { entry.enumerate_instance_extension_properties(None) }
            .vk("vkEnumerateInstanceExtensionProperties")?;
        let has_debug_utils = exts_avail
            .iter()
            .any(|e| e.extension_name_as_c_str().is_ok_and(|n| n == ext::debug_utils::NAME));

        let app = vk::ApplicationInfo::default()
            .application_name(c"vastworld")
            .engine_name(c"vastworld")
            .api_version(API_VERSION);
        let layers: Vec<*const std::ffi::c_char> = if opts.validation {
            vec![VALIDATION_LAYER.as_ptr()]
        } else {
            vec![]
        };
        let use_messenger = opts.validation && has_debug_utils;
        let mut exts: Vec<*const std::ffi::c_char> = if use_messenger {
            vec![ext::debug_utils::NAME.as_ptr()]
        } else {
            vec![]
        };
        for want in &opts.extensions {
            if !exts_avail.iter().any(|e| e.extension_name_as_c_str() == Ok(*want)) {
                return Err(GpuError::Invalid(format!(
                    "the Vulkan loader offers no instance extension {} (needed to present to a window)",
                    want.to_string_lossy()
                )));
            }
            exts.push(want.as_ptr());
        }
        let enables = [vk::ValidationFeatureEnableEXT::SYNCHRONIZATION_VALIDATION];
        let mut features = vk::ValidationFeaturesEXT::default().enabled_validation_features(&enables);
        // Chained messenger: catches messages of vkCreateInstance/vkDestroyInstance too.
        let mut chained = messenger_info(&log);
        let mut info = vk::InstanceCreateInfo::default()
            .application_info(&app)
            .enabled_layer_names(&layers)
            .enabled_extension_names(&exts);
        if use_messenger {
            info = info.push_next(&mut chained);
        }
        if opts.validation && opts.sync_validation {
            info = info.push_next(&mut features);
        }
        let raw = match unsafe { entry.create_instance(&info, None) } {
            Ok(i) => i,
            // The loader found no driver at all: the same as having no device.
            Err(vk::Result::ERROR_INCOMPATIBLE_DRIVER) => return Err(GpuError::NoDevice),
            Err(result) => {
                return Err(GpuError::Vk {
                    call: "vkCreateInstance",
                    result,
                });
            }
        };
        let messenger = if use_messenger {
            match Messenger::new(&entry, &raw, &log) {
                Ok(m) => Some(m),
                Err(e) => {
                    unsafe { raw.destroy_instance(None) };
                    return Err(e);
                }
            }
        } else {
            None
        };
        Ok(Arc::new(Self {
            entry,
            raw,
            messenger,
            log,
            validation: opts.validation,
            owned: true,
        }))
    }

    /// Wraps a host engine's instance. If `attach_messenger` is set (the host enabled
    /// VK_EXT_debug_utils and the validation layer) our messenger collects its messages.
    ///
    /// # Safety
    /// `raw` must be a valid instance created from `entry` with API version ≥ 1.3, and it
    /// must outlive every object created from the returned value.
    pub unsafe fn adopt(entry: ash::Entry, raw: ash::Instance, attach_messenger: bool) -> GpuResult<Arc<Self>> {
        let log = Arc::new(ValidationLog::default());
        let messenger = if attach_messenger {
            Some(Messenger::new(&entry, &raw, &log)?)
        } else {
            None
        };
        Ok(Arc::new(Self {
            entry,
            raw,
            messenger,
            log,
            validation: attach_messenger,
            owned: false,
        }))
    }

    pub fn is_owned(&self) -> bool {
        self.owned
    }
}

impl Drop for Instance {
    fn drop(&mut self) {
        if let Some(m) = &mut self.messenger {
            m.destroy();
        }
        if self.owned {
            unsafe { self.raw.destroy_instance(None) };
        }
    }
}
