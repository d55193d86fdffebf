//! Instance, device selection and the logical device: everything made once per run.

use std::ffi::{c_char, CStr, CString};
use std::mem::ManuallyDrop;
use std::sync::{Arc, Mutex, MutexGuard};

use ash::vk;
use gpu_allocator::vulkan::{Allocator, AllocatorCreateDesc};

use super::api_path::{ApiPath, ApiRequest, Commands13, V1_2_EXTENSIONS};
use super::debug::{debug_callback, ValidationLog};
use crate::error::{Error, Result, VkResultExt};

const VALIDATION_LAYER: &CStr = c"VK_LAYER_KHRONOS_validation";

/// How to make a [`Context`].
#[derive(Debug, Clone, Default)]
pub struct ContextOptions {
    /// Case-insensitive substring of the device name; `None` picks by type.
    pub device: Option<String>,
    /// Turn on `VK_LAYER_KHRONOS_validation` (with synchronization validation).
    pub validation: bool,
    /// Extra instance extensions (a window surface needs some).
    pub instance_extensions: Vec<CString>,
    /// Extra device extensions (the swapchain for a window).
    pub device_extensions: Vec<CString>,
}

/// What was chosen, in the words that go into every result file.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct DeviceInfo {
    /// The device's name as the driver reports it.
    pub name: String,
    /// `discrete`, `integrated`, `virtual`, `cpu` or `other`.
    #[serde(rename = "type")]
    pub kind: String,
    /// Driver name and version string as the driver reports them.
    pub driver: String,
    /// Vulkan API version of the device, `major.minor.patch`.
    pub api: String,
    /// The API path taken (`vk::api_path`): `"1.3"` (core) or `"1.2"` (with the KHR
    /// extensions 1.3 made core). Files written before it existed took 1.3.
    #[serde(default = "api_path_before_1_2")]
    pub api_path: String,
    /// PCI vendor id (`VkPhysicalDeviceProperties::vendorID`: 0x10de NVIDIA, 0x1002 AMD,
    /// 0x8086 Intel, 0x10005 Mesa's CPU drivers); 0 in files written before it existed.
    #[serde(default)]
    pub vendor_id: u32,
    /// The vendor's device id (`deviceID`).
    #[serde(default)]
    pub device_id: u32,
    /// `driverVersion` as the driver encodes it (vendor-specific; Mesa and most use
    /// VK_MAKE_API_VERSION, NVIDIA 10.8.8.6 bits): with `driver`'s text it names the build.
    #[serde(default)]
    pub driver_version: u32,
    /// maxImageDimension2D: the largest target side.
    #[serde(skip)]
    pub max_image_dimension: u32,
    /// The largest single memory allocation the device allows (maxMemoryAllocationSize,
    /// at most the largest heap): bigger buffers are refused before asking the driver.
    #[serde(skip)]
    pub max_allocation_bytes: u64,
    /// Nanoseconds per timestamp tick.
    #[serde(skip)]
    pub timestamp_period_ns: f32,
    /// Valid bits of the graphics queue's timestamps (0: none).
    #[serde(skip)]
    pub timestamp_valid_bits: u32,
    /// Pipeline statistics queries are available (vertex, clipping, fragment counts).
    #[serde(skip)]
    pub pipeline_statistics: bool,
    /// Buffer device addresses, 64-bit integers and floats in shaders and 64-bit atomics on
    /// storage buffers: what the compute visibility path (`splat`) needs. Optional.
    #[serde(skip)]
    pub compute_visibility: bool,
    /// Buffer device addresses, 64-bit integers and 64-bit storage-buffer atomics in fragment
    /// shaders (`fragmentStoresAndAtomics`): what antialiasing (`--effects aa`) needs. Optional.
    #[serde(skip)]
    pub antialiasing: bool,
    /// Buffer device addresses and `drawIndirectFirstInstance`: what GPU occlusion culling
    /// (`--cull occlusion`) needs. Optional.
    #[serde(skip)]
    pub occlusion_culling: bool,
    /// Buffer device addresses, 64-bit integers and floats and 64-bit storage-buffer atomics,
    /// enabled together (what `splat` and `--cull occlusion` build on). Optional.
    #[serde(skip)]
    pub buffer_device_address: bool,
    /// Subgroup shuffles in compute shaders (Vulkan 1.1 core, optional): the splat hands each
    /// glyph's set-up to the lanes that test its pixels with them.
    #[serde(skip)]
    pub subgroup_shuffle: bool,
    /// `independentBlend` (optional): a pipeline may blend its colour attachment and write the
    /// others as they are (antialiasing by coverage in one pass with the debug attachment).
    #[serde(skip)]
    pub independent_blend: bool,
}

fn api_path_before_1_2() -> String {
    ApiPath::V1_3.as_str().into()
}

impl DeviceInfo {
    /// One line for people: name, type, driver, API version and the API path taken.
    pub fn summary(&self) -> String {
        format!(
            "{} ({}), driver {}, Vulkan {}, API path {}",
            self.name, self.kind, self.driver, self.api, self.api_path
        )
    }

    /// Whether the device's memory is the host's (a CPU driver such as lavapipe, an
    /// integrated GPU): then data the GPU reads is written in place, without a staging copy.
    pub fn unified_memory(&self) -> bool {
        matches!(self.kind.as_str(), "cpu" | "integrated")
    }
}

/// The Vulkan instance, the chosen device, its one queue and the memory allocator.
pub struct Context {
    _entry: ash::Entry,
    pub(crate) instance: ash::Instance,
    messenger: Option<(ash::ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT)>,
    debug_device: Option<ash::ext::debug_utils::Device>,
    /// Kept for surface-support queries (window presentation).
    pub(crate) physical: vk::PhysicalDevice,
    pub(crate) device: ash::Device,
    /// The commands that differ between the 1.3 and 1.2 paths.
    pub(crate) commands13: Commands13,
    /// The one queue. Vulkan requires host access to a queue (submit, present, wait idle) to be
    /// externally synchronized; the context is shareable, so every such use goes through
    /// [`Context::with_queue`], which holds `queue_lock`.
    queue: vk::Queue,
    queue_lock: Mutex<()>,
    pub(crate) queue_family: u32,
    allocator: ManuallyDrop<Mutex<Allocator>>,
    /// What was chosen, for result files and for feature checks.
    pub info: DeviceInfo,
    validation: Box<ValidationLog>,
}

/// A device as `--list-devices` reports it.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ListedDevice {
    /// What a context on it would record in result files.
    #[serde(flatten)]
    pub info: DeviceInfo,
    /// Whether glyphmarch can run on it (an API path and a graphics queue).
    pub usable: bool,
    /// Why not, when it cannot.
    pub unusable: Option<String>,
}

/// One physical device as seen during selection.
struct Candidate {
    physical: vk::PhysicalDevice,
    info: DeviceInfo,
    rank: u32,
    queue_family: Option<u32>,
    /// The API path the device can take for the request, `None` if it cannot be used.
    path: Option<ApiPath>,
    /// It lists VK_KHR_portability_subset (MoltenVK): then it must be enabled.
    portability_subset: bool,
}

impl Context {
    /// Opens the Vulkan loader, makes an instance (with validation if asked), chooses a device
    /// and makes it. Errors name what is missing (loader, layer, device, feature).
    pub fn new(options: &ContextOptions) -> Result<Arc<Self>> {
        let ctx = {
            let _loader = loader_lock();
            Self::create(options)?
        };
        ctx.set_name(ctx.queue, "main queue");
        Ok(Arc::new(ctx))
    }

    /// Instance, device selection and device: run under the loader lock. Each object made is
    /// held by a [`Guard`] until the context takes it, so an error at any later step destroys
    /// what exists, in reverse order, with no cleanup written per failure point.
    fn create(options: &ContextOptions) -> Result<Self> {
        // SAFETY: loading the system Vulkan loader; failure is reported, not assumed.
        let entry = unsafe { ash::Entry::load() }.map_err(|e| Error::Loader(e.to_string()))?;
        let support = InstanceSupport::query(&entry)?;
        let request = ApiRequest::from_env()?;
        if options.validation && !support.validation_layer {
            return Err(Error::NoValidationLayer);
        }
        let instance = Guard::new(
            Self::create_instance(&entry, options, &support, request)?,
            // SAFETY: the guard drops after every child of the instance (declared later).
            |instance| unsafe { instance.destroy_instance(None) },
        );
        let validation = Box::<ValidationLog>::default();
        let messenger = match support.debug_utils && options.validation {
            true => Some(Guard::new(
                Self::create_messenger(&entry, instance.get(), &validation)?,
                // SAFETY: made from this instance; dropped before it.
                |(loader, m)| unsafe { loader.destroy_debug_utils_messenger(*m, None) },
            )),
            false => None,
        };
        let (candidate, device, queue_family) =
            Self::open_device(instance.get(), options, request)?;
        let device = Guard::new(
            device,
            // SAFETY: nothing else was created from the device when this runs on an error.
            |device| unsafe { device.destroy_device(None) },
        );
        // SAFETY: the queue family was requested with one queue at device creation.
        let queue = unsafe { device.get().get_device_queue(queue_family, 0) };
        let allocator = Allocator::new(&AllocatorCreateDesc {
            instance: instance.get().clone(),
            device: device.get().clone(),
            physical_device: candidate.physical,
            debug_settings: Default::default(),
            buffer_device_address: candidate.info.buffer_device_address,
            allocation_sizes: Default::default(),
        })
        .map_err(|e| Error::Allocation {
            what: "the allocator".into(),
            message: e.to_string(),
        })?;

        // Nothing can fail from here on: the context takes the objects (and destroys them in
        // its Drop).
        let (device, messenger, instance) =
            (device.take(), messenger.map(Guard::take), instance.take());
        let debug_device = support
            .debug_utils
            .then(|| ash::ext::debug_utils::Device::new(&instance, &device));
        let path = candidate.path.unwrap_or(ApiPath::V1_3);
        let commands13 = Commands13::new(path, &instance, &device);
        Ok(Context {
            _entry: entry,
            instance,
            messenger,
            debug_device,
            physical: candidate.physical,
            device,
            commands13,
            queue,
            queue_lock: Mutex::new(()),
            queue_family,
            allocator: ManuallyDrop::new(Mutex::new(allocator)),
            info: candidate.info,
            validation,
        })
    }

    /// The instance: the caller's extensions plus debug utils and portability enumeration
    /// where the loader has them, the validation layer (with synchronization validation) when
    /// asked for.
    fn create_instance(
        entry: &ash::Entry,
        options: &ContextOptions,
        support: &InstanceSupport,
        request: ApiRequest,
    ) -> Result<ash::Instance> {
        let mut layer_ptrs: Vec<*const c_char> = Vec::new();
        if options.validation {
            layer_ptrs.push(VALIDATION_LAYER.as_ptr());
        }
        let mut ext_ptrs: Vec<*const c_char> = options
            .instance_extensions
            .iter()
            .map(|e| e.as_ptr())
            .collect();
        if support.debug_utils {
            ext_ptrs.push(ash::ext::debug_utils::NAME.as_ptr());
        }
        if support.portability {
            ext_ptrs.push(ash::khr::portability_enumeration::NAME.as_ptr());
        }

        let app = vk::ApplicationInfo::default()
            .application_name(c"glyphmarch")
            .engine_name(c"glyphmarch")
            .api_version(request.instance_version());
        // Synchronization validation catches missing barriers that the core checks do not.
        let enabled_features = [vk::ValidationFeatureEnableEXT::SYNCHRONIZATION_VALIDATION];
        let mut validation_features =
            vk::ValidationFeaturesEXT::default().enabled_validation_features(&enabled_features);
        let flags = if support.portability {
            vk::InstanceCreateFlags::ENUMERATE_PORTABILITY_KHR
        } else {
            vk::InstanceCreateFlags::empty()
        };
        let mut create = vk::InstanceCreateInfo::default()
            .flags(flags)
            .application_info(&app)
            .enabled_layer_names(&layer_ptrs)
            .enabled_extension_names(&ext_ptrs);
        if options.validation {
            create = create.push_next(&mut validation_features);
        }
        // SAFETY: every pointer in `create` points into locals that outlive the call.
        unsafe { entry.create_instance(&create, None) }.vk_call("vkCreateInstance")
    }

    /// The debug messenger that feeds validation messages into `validation`.
    fn create_messenger(
        entry: &ash::Entry,
        instance: &ash::Instance,
        validation: &ValidationLog,
    ) -> Result<(ash::ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT)> {
        let loader = ash::ext::debug_utils::Instance::new(entry, instance);
        let info = vk::DebugUtilsMessengerCreateInfoEXT::default()
            .message_severity(
                vk::DebugUtilsMessageSeverityFlagsEXT::ERROR
                    | vk::DebugUtilsMessageSeverityFlagsEXT::WARNING,
            )
            .message_type(
                vk::DebugUtilsMessageTypeFlagsEXT::GENERAL
                    | vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION
                    | vk::DebugUtilsMessageTypeFlagsEXT::PERFORMANCE,
            )
            .pfn_user_callback(Some(debug_callback))
            .user_data(validation as *const ValidationLog as *mut _);
        // SAFETY: the log is boxed by the caller (stable address) and outlives the messenger
        // (both end up in the Context, which destroys the messenger first).
        let messenger = unsafe { loader.create_debug_utils_messenger(&info, None) }
            .vk_call("vkCreateDebugUtilsMessengerEXT")?;
        Ok((loader, messenger))
    }

    /// Every device the loader reports, as a context would see it, with whether it can be used
    /// (and why not): what `glyphmarch --list-devices` prints. Makes and destroys an instance
    /// of its own, under the loader lock.
    pub fn list_devices() -> Result<Vec<ListedDevice>> {
        let _loader = loader_lock();
        // SAFETY: loading the system Vulkan loader; failure is reported, not assumed.
        let entry = unsafe { ash::Entry::load() }.map_err(|e| Error::Loader(e.to_string()))?;
        let support = InstanceSupport::query(&entry)?;
        let request = ApiRequest::from_env()?;
        let options = ContextOptions::default();
        let instance = Guard::new(
            Self::create_instance(&entry, &options, &support, request)?,
            // SAFETY: nothing else is made from this instance.
            |instance| unsafe { instance.destroy_instance(None) },
        );
        // SAFETY: enumeration on a live instance.
        let physicals = unsafe { instance.get().enumerate_physical_devices() }
            .vk_call("vkEnumeratePhysicalDevices")?;
        Ok(physicals
            .into_iter()
            .map(|p| {
                let c = describe(instance.get(), p, request);
                let unusable = match (c.path, c.queue_family) {
                    (None, _) => Some(request.refusal().to_string()),
                    (_, None) => Some("no graphics queue".to_string()),
                    _ => None,
                };
                ListedDevice {
                    info: c.info,
                    usable: unusable.is_none(),
                    unusable,
                }
            })
            .collect())
    }

    fn open_device(
        instance: &ash::Instance,
        options: &ContextOptions,
        request: ApiRequest,
    ) -> Result<(Candidate, ash::Device, u32)> {
        // SAFETY: enumeration on a live instance.
        let physicals = unsafe { instance.enumerate_physical_devices() }
            .vk_call("vkEnumeratePhysicalDevices")?;
        let candidates: Vec<Candidate> = physicals
            .into_iter()
            .map(|p| describe(instance, p, request))
            .collect();
        let found = if candidates.is_empty() {
            "the loader reports no devices at all (is mesa-vulkan-drivers installed?)".to_string()
        } else {
            candidates
                .iter()
                .map(|c| {
                    let mut s = format!("{} ({}, Vulkan {})", c.info.name, c.info.kind, c.info.api);
                    if c.path.is_none() {
                        s.push_str(&format!(" [{}]", request.refusal()));
                    } else if c.queue_family.is_none() {
                        s.push_str(" [no graphics queue]");
                    }
                    s
                })
                .collect::<Vec<_>>()
                .join(", ")
        };
        let wanted = options.device.as_ref().map(|w| w.to_lowercase());
        let chosen = candidates
            .into_iter()
            .filter(|c| c.path.is_some() && c.queue_family.is_some())
            .filter(|c| match &wanted {
                Some(w) => c.info.name.to_lowercase().contains(w.as_str()),
                None => true,
            })
            .min_by_key(|c| c.rank)
            .ok_or_else(|| Error::NoDevice {
                wanted: options.device.clone(),
                found,
            })?;
        let family = chosen.queue_family.unwrap_or(0);

        let path = chosen.path.unwrap_or(ApiPath::V1_3);

        // Required features: dynamic rendering, synchronization2 and maintenance4 (1.3 core, or
        // the KHR extensions on the 1.2 path; maintenance4 lets a fragment shader ignore vertex
        // outputs it does not need), host query reset (1.2). Pipeline statistics are optional
        // (counts are reported as absent without them).
        let mut f12 = vk::PhysicalDeviceVulkan12Features::default();
        let mut f13 = vk::PhysicalDeviceVulkan13Features::default();
        let mut f_dr = vk::PhysicalDeviceDynamicRenderingFeatures::default();
        let mut f_s2 = vk::PhysicalDeviceSynchronization2Features::default();
        let mut f_m4 = vk::PhysicalDeviceMaintenance4Features::default();
        let mut f2 = vk::PhysicalDeviceFeatures2::default().push_next(&mut f12);
        // The 1.3 structure is only valid to query where 1.3 is in use.
        f2 = match path {
            ApiPath::V1_3 => f2.push_next(&mut f13),
            ApiPath::V1_2 => f2
                .push_next(&mut f_dr)
                .push_next(&mut f_s2)
                .push_next(&mut f_m4),
        };
        // SAFETY: query into structs that live through the call.
        unsafe { instance.get_physical_device_features2(chosen.physical, &mut f2) };
        let features2 = f2.features;
        let stats = features2.pipeline_statistics_query == vk::TRUE;
        let first_instance = features2.draw_indirect_first_instance == vk::TRUE;
        let fragment_atomics = features2.fragment_stores_and_atomics == vk::TRUE;
        let independent_blend = features2.independent_blend == vk::TRUE;
        let visibility = features2.shader_int64 == vk::TRUE
            && features2.shader_float64 == vk::TRUE
            && f12.buffer_device_address == vk::TRUE
            && f12.shader_buffer_int64_atomics == vk::TRUE;
        let (dr, s2, m4) = match path {
            ApiPath::V1_3 => (
                f13.dynamic_rendering,
                f13.synchronization2,
                f13.maintenance4,
            ),
            ApiPath::V1_2 => (
                f_dr.dynamic_rendering,
                f_s2.synchronization2,
                f_m4.maintenance4,
            ),
        };
        for (ok, what) in [
            (dr, "dynamicRendering"),
            (s2, "synchronization2"),
            (m4, "maintenance4"),
            (f12.host_query_reset, "hostQueryReset"),
        ] {
            if ok != vk::TRUE {
                return Err(Error::MissingFeature(format!(
                    "{what} (device {}, Vulkan {} path)",
                    chosen.info.name,
                    path.as_str()
                )));
            }
        }

        let priorities = [1.0f32];
        let queues = [vk::DeviceQueueCreateInfo::default()
            .queue_family_index(family)
            .queue_priorities(&priorities)];
        let features = vk::PhysicalDeviceFeatures::default()
            .pipeline_statistics_query(stats)
            .shader_int64(visibility)
            .shader_float64(visibility)
            .draw_indirect_first_instance(first_instance)
            .fragment_stores_and_atomics(visibility && fragment_atomics)
            .independent_blend(independent_blend);
        let mut e12 = vk::PhysicalDeviceVulkan12Features::default()
            .host_query_reset(true)
            .buffer_device_address(visibility)
            .shader_buffer_int64_atomics(visibility);
        let mut e13 = vk::PhysicalDeviceVulkan13Features::default()
            .dynamic_rendering(true)
            .synchronization2(true)
            .maintenance4(true);
        let mut e_dr =
            vk::PhysicalDeviceDynamicRenderingFeatures::default().dynamic_rendering(true);
        let mut e_s2 = vk::PhysicalDeviceSynchronization2Features::default().synchronization2(true);
        let mut e_m4 = vk::PhysicalDeviceMaintenance4Features::default().maintenance4(true);
        let mut ext_ptrs: Vec<*const c_char> = options
            .device_extensions
            .iter()
            .map(|e| e.as_ptr())
            .collect();
        if path == ApiPath::V1_2 {
            ext_ptrs.extend(V1_2_EXTENSIONS.iter().map(|e| e.as_ptr()));
        }
        if chosen.portability_subset {
            ext_ptrs.push(ash::khr::portability_subset::NAME.as_ptr());
        }
        let mut create = vk::DeviceCreateInfo::default()
            .queue_create_infos(&queues)
            .enabled_features(&features)
            .enabled_extension_names(&ext_ptrs)
            .push_next(&mut e12);
        create = match path {
            ApiPath::V1_3 => create.push_next(&mut e13),
            ApiPath::V1_2 => create
                .push_next(&mut e_dr)
                .push_next(&mut e_s2)
                .push_next(&mut e_m4),
        };
        // SAFETY: all pointers in `create` point at locals alive for the call.
        let device = unsafe { instance.create_device(chosen.physical, &create, None) }
            .vk_call("vkCreateDevice")?;
        let mut chosen = chosen;
        chosen.info.pipeline_statistics = stats;
        chosen.info.buffer_device_address = visibility;
        chosen.info.compute_visibility = visibility && chosen.info.subgroup_shuffle;
        chosen.info.occlusion_culling = visibility && first_instance;
        chosen.info.antialiasing = visibility && fragment_atomics;
        chosen.info.independent_blend = independent_blend;
        Ok((chosen, device, family))
    }

    /// The validation layer's record (empty counts when validation is off).
    pub fn validation(&self) -> &ValidationLog {
        &self.validation
    }

    /// Names a Vulkan object for validation messages and debuggers; a no-op without debug utils.
    pub fn set_name<H: vk::Handle>(&self, handle: H, name: &str) {
        let Some(debug) = &self.debug_device else {
            return;
        };
        let Ok(name) = CString::new(name) else {
            return;
        };
        let info = vk::DebugUtilsObjectNameInfoEXT::default()
            .object_handle(handle)
            .object_name(&name);
        let _loader = loader_lock();
        // SAFETY: the handle belongs to this device; naming cannot affect rendering.
        let _ = unsafe { debug.set_debug_utils_object_name(&info) };
    }

    /// Debug label region around commands, shown in captures; a no-op without debug utils.
    pub(crate) fn begin_label(&self, cmd: vk::CommandBuffer, name: &str) {
        let (Some(debug), Ok(name)) = (&self.debug_device, CString::new(name)) else {
            return;
        };
        let label = vk::DebugUtilsLabelEXT::default().label_name(&name);
        // SAFETY: cmd is in the recording state (callers record between begin and end).
        unsafe { debug.cmd_begin_debug_utils_label(cmd, &label) };
    }

    pub(crate) fn end_label(&self, cmd: vk::CommandBuffer) {
        if let Some(debug) = &self.debug_device {
            // SAFETY: paired with begin_label on the same recording command buffer.
            unsafe { debug.cmd_end_debug_utils_label(cmd) };
        }
    }

    pub(crate) fn allocator(&self) -> MutexGuard<'_, Allocator> {
        // A poisoned lock only means another thread panicked mid-allocation; the allocator's
        // own state is still consistent enough to free memory on the way out.
        match self.allocator.lock() {
            Ok(a) => a,
            Err(p) => p.into_inner(),
        }
    }

    /// The API path this device runs on.
    pub fn api_path(&self) -> ApiPath {
        match &self.commands13 {
            Commands13::Core => ApiPath::V1_3,
            Commands13::Khr { .. } => ApiPath::V1_2,
        }
    }

    /// Runs `f` with the queue while holding its lock (Vulkan's external synchronization of
    /// vkQueueSubmit, vkQueuePresentKHR and vkQueueWaitIdle), so two threads sharing the
    /// context never use it at once.
    pub(crate) fn with_queue<R>(&self, f: impl FnOnce(vk::Queue) -> R) -> R {
        // A poisoned lock only means another thread panicked while submitting; the queue
        // handle itself is still valid.
        let _guard = self
            .queue_lock
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner());
        f(self.queue)
    }

    /// Waits until the device is idle (used before tearing things down or replacing a target).
    pub fn wait_idle(&self) -> Result<()> {
        // SAFETY: a plain wait on the owned device, with the queue's lock held (vkDeviceWaitIdle
        // needs every queue externally synchronized).
        self.with_queue(|_| unsafe { self.device.device_wait_idle() })
            .vk_call("vkDeviceWaitIdle")
    }
}

impl Drop for Context {
    fn drop(&mut self) {
        // SAFETY: teardown in reverse creation order, after the device is idle; resources hold an
        // Arc<Context>, so none outlive this.
        let _loader = loader_lock();
        unsafe {
            let _ = self.device.device_wait_idle();
            ManuallyDrop::drop(&mut self.allocator);
            self.device.destroy_device(None);
            if let Some((loader, m)) = self.messenger.take() {
                loader.destroy_debug_utils_messenger(m, None);
            }
            self.instance.destroy_instance(None);
        }
    }
}

/// What the loader offers before an instance exists.
struct InstanceSupport {
    validation_layer: bool,
    debug_utils: bool,
    /// With it, a current loader also lists portability drivers (MoltenVK); without it, it
    /// hides them.
    portability: bool,
}

impl InstanceSupport {
    fn query(entry: &ash::Entry) -> Result<Self> {
        // SAFETY: plain enumeration calls on a loaded entry.
        let layers = unsafe { entry.enumerate_instance_layer_properties() }
            .vk_call("vkEnumerateInstanceLayerProperties")?;
        // SAFETY: as above.
        let extensions = unsafe { entry.enumerate_instance_extension_properties(None) }
            .vk_call("vkEnumerateInstanceExtensionProperties")?;
        Ok(InstanceSupport {
            validation_layer: layers
                .iter()
                .any(|l| l.layer_name_as_c_str().ok() == Some(VALIDATION_LAYER)),
            debug_utils: lists(&extensions, ash::ext::debug_utils::NAME),
            portability: lists(&extensions, ash::khr::portability_enumeration::NAME),
        })
    }
}

/// Owns a freshly made Vulkan object until [`take`](Guard::take) hands it on; dropped before
/// that (an error path), it destroys the object. Guards declared later drop first: children
/// before their parents.
struct Guard<T> {
    value: Option<T>,
    destroy: fn(&T),
}

impl<T> Guard<T> {
    fn new(value: T, destroy: fn(&T)) -> Self {
        Guard {
            value: Some(value),
            destroy,
        }
    }

    fn get(&self) -> &T {
        match &self.value {
            Some(v) => v,
            None => unreachable!("a guard holds its value until take() consumes it"),
        }
    }

    fn take(mut self) -> T {
        match self.value.take() {
            Some(v) => v,
            None => unreachable!("a guard holds its value until take() consumes it"),
        }
    }
}

impl<T> Drop for Guard<T> {
    fn drop(&mut self) {
        if let Some(v) = &self.value {
            (self.destroy)(v);
        }
    }
}

/// Serialises what makes the Vulkan loader walk or change its process-wide state: making a
/// context (instance creation, device enumeration — which loads every installed driver and
/// unloads the unused ones — and device creation), destroying one, and object naming (the
/// loader's `vkSetDebugUtilsObjectNameEXT` searches every instance's devices). On Debian 13
/// (loader 1.4.309, a dozen Mesa drivers installed) a test binary making contexts on parallel
/// threads crashed in `vkGetDeviceProcAddr` or the naming call while another thread's
/// `vkEnumeratePhysicalDevices` was unloading a driver. Contexts are made rarely, so the lock
/// costs nothing a frame; naming happens at resource creation, uncontended with one context.
fn loader_lock() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// Whether an extension list (instance or device) names `name`.
fn lists(extensions: &[vk::ExtensionProperties], name: &CStr) -> bool {
    extensions
        .iter()
        .any(|e| e.extension_name_as_c_str().ok() == Some(name))
}

fn describe(
    instance: &ash::Instance,
    physical: vk::PhysicalDevice,
    request: ApiRequest,
) -> Candidate {
    let mut driver = vk::PhysicalDeviceDriverProperties::default();
    let mut maintenance3 = vk::PhysicalDeviceMaintenance3Properties::default();
    let mut subgroup = vk::PhysicalDeviceSubgroupProperties::default();
    let mut props2 = vk::PhysicalDeviceProperties2::default()
        .push_next(&mut driver)
        .push_next(&mut maintenance3)
        .push_next(&mut subgroup);
    // SAFETY: query into structs alive for the call.
    unsafe { instance.get_physical_device_properties2(physical, &mut props2) };
    let props = props2.properties;
    // SAFETY: query on a valid physical device.
    let memory = unsafe { instance.get_physical_device_memory_properties(physical) };
    let largest_heap = memory
        .memory_heaps_as_slice()
        .iter()
        .map(|h| h.size)
        .max()
        .unwrap_or(0);
    let max_allocation_bytes = match maintenance3.max_memory_allocation_size {
        0 => largest_heap,
        m => m.min(largest_heap),
    };
    let name = props
        .device_name_as_c_str()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|_| "(unnamed device)".into());
    let driver_name = driver
        .driver_name_as_c_str()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let driver_info = driver
        .driver_info_as_c_str()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let (kind, rank) = match props.device_type {
        vk::PhysicalDeviceType::DISCRETE_GPU => ("discrete", 0),
        vk::PhysicalDeviceType::INTEGRATED_GPU => ("integrated", 1),
        vk::PhysicalDeviceType::VIRTUAL_GPU => ("virtual", 2),
        vk::PhysicalDeviceType::CPU => ("cpu", 3),
        _ => ("other", 4),
    };
    let api = props.api_version;
    // SAFETY: enumeration on a valid physical device; a failure reads as "no extensions".
    let extensions =
        unsafe { instance.enumerate_device_extension_properties(physical) }.unwrap_or_default();
    let has_extension = |name: &CStr| lists(&extensions, name);
    let has_khr = V1_2_EXTENSIONS.iter().all(|e| has_extension(e));
    let path = request.path_for(api, has_khr);
    // SAFETY: query on a valid physical device.
    let families = unsafe { instance.get_physical_device_queue_family_properties(physical) };
    // Timestamps are required on the queue we render with: take the first graphics family that
    // has them, else the first graphics family.
    let graphics: Vec<(u32, &vk::QueueFamilyProperties)> = families
        .iter()
        .enumerate()
        .filter(|(_, f)| f.queue_flags.contains(vk::QueueFlags::GRAPHICS))
        .map(|(i, f)| (i as u32, f))
        .collect();
    let chosen = graphics
        .iter()
        .find(|(_, f)| f.timestamp_valid_bits > 0)
        .or(graphics.first());
    Candidate {
        physical,
        info: DeviceInfo {
            name,
            kind: kind.into(),
            driver: format!("{driver_name} {driver_info}").trim().to_string(),
            api: format!(
                "{}.{}.{}",
                vk::api_version_major(api),
                vk::api_version_minor(api),
                vk::api_version_patch(api)
            ),
            api_path: path.unwrap_or(ApiPath::V1_3).as_str().into(),
            vendor_id: props.vendor_id,
            device_id: props.device_id,
            driver_version: props.driver_version,
            max_image_dimension: props.limits.max_image_dimension2_d,
            max_allocation_bytes,
            timestamp_period_ns: props.limits.timestamp_period,
            timestamp_valid_bits: chosen.map(|(_, f)| f.timestamp_valid_bits).unwrap_or(0),
            pipeline_statistics: false,
            compute_visibility: false,
            antialiasing: false,
            occlusion_culling: false,
            buffer_device_address: false,
            subgroup_shuffle: subgroup
                .supported_stages
                .contains(vk::ShaderStageFlags::COMPUTE)
                && subgroup
                    .supported_operations
                    .contains(vk::SubgroupFeatureFlags::SHUFFLE),
            independent_blend: false,
        },
        rank,
        queue_family: chosen.map(|(i, _)| *i),
        path,
        portability_subset: has_extension(ash::khr::portability_subset::NAME),
    }
}
