//! [`GpuContext`]: the adapter, device and queue, created once, the compiled pipelines,
//! cached by [`KernelKey`], and the readback every kernel's results go through
//! ([`GpuContext::map_all`], [`KernelTimer`]). Inner functions take the context (or its
//! device), so tests can bring their own.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use bytemuck::Pod;
use wgpu::util::DeviceExt;

use crate::error::{Error, Result};
use crate::gpu::shaders::{self, KernelKey};

/// Which adapters may be chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AdapterChoice {
    /// Hardware GPUs only (discrete, integrated, virtual); software rasterisers excluded.
    Hardware,
    /// Any adapter wgpu offers, Mesa's lavapipe (a Vulkan driver on the CPU) included.
    Any,
}

/// A compiled kernel with its bind group layout.
pub struct Kernel {
    pub key: KernelKey,
    pub pipeline: wgpu::ComputePipeline,
    pub layout: wgpu::BindGroupLayout,
}

/// Device, queue and pipelines of one adapter.
pub struct GpuContext {
    pub adapter: wgpu::Adapter,
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
    kernels: Mutex<HashMap<KernelKey, Arc<Kernel>>>,
    lost: Arc<Mutex<Option<String>>>,
}

/// The APIs searched: Vulkan, Metal, DX12 (wgpu's primary backends, all with compute and
/// f64 where the driver has it), or what WGPU_BACKEND names (e.g. "vulkan", "gl").
fn backends() -> wgpu::Backends {
    wgpu::Backends::from_env().unwrap_or(wgpu::Backends::PRIMARY)
}

fn instance() -> wgpu::Instance {
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
    desc.backends = backends();
    wgpu::Instance::new(desc)
}

/// Every adapter wgpu can see on the searched backends.
pub fn all_adapters() -> Vec<wgpu::Adapter> {
    let instance = instance();
    pollster::block_on(instance.enumerate_adapters(backends()))
}

/// What `gchain info` (and Python's `gchain.info()`) reports of one adapter.
#[derive(Clone, Debug, serde::Serialize)]
pub struct AdapterSummary {
    pub name: String,
    /// [`describe`]'s line: name, type, API, driver.
    pub description: String,
    /// Used by `--backend auto` (a hardware GPU), or only by `--backend gpu`.
    pub hardware: bool,
    /// Whether `--forces auto` takes the small-strain kernels there
    /// ([`skips_untaken_branches`]).
    pub small_strain_kernels: bool,
    pub shader_f64: bool,
    pub timestamp_query: bool,
    pub subgroup: bool,
    pub subgroup_sizes: (u32, u32),
    pub max_workgroup_invocations: u32,
    pub workgroup_memory_bytes: u32,
    pub max_storage_binding_bytes: u64,
    pub max_buffer_bytes: u64,
    pub max_workgroups_per_dimension: u32,
}

/// Every adapter wgpu sees, summarised.
pub fn adapter_summaries() -> Vec<AdapterSummary> {
    all_adapters()
        .iter()
        .map(|a| {
            let (info, f, l) = (a.get_info(), a.features(), a.limits());
            AdapterSummary {
                name: info.name.clone(),
                description: describe(&info),
                hardware: is_hardware(&info),
                small_strain_kernels: skips_untaken_branches(&info),
                shader_f64: f.contains(wgpu::Features::SHADER_F64),
                timestamp_query: f.contains(wgpu::Features::TIMESTAMP_QUERY),
                subgroup: f.contains(wgpu::Features::SUBGROUP),
                subgroup_sizes: (info.subgroup_min_size, info.subgroup_max_size),
                max_workgroup_invocations: l.max_compute_invocations_per_workgroup,
                workgroup_memory_bytes: l.max_compute_workgroup_storage_size,
                max_storage_binding_bytes: l.max_storage_buffer_binding_size,
                max_buffer_bytes: l.max_buffer_size,
                max_workgroups_per_dimension: l.max_compute_workgroups_per_dimension,
            }
        })
        .collect()
}

pub fn is_hardware(info: &wgpu::AdapterInfo) -> bool {
    matches!(
        info.device_type,
        wgpu::DeviceType::DiscreteGpu | wgpu::DeviceType::IntegratedGpu | wgpu::DeviceType::VirtualGpu
    )
}

/// Whether the adapter skips a branch side that no lane of a subgroup takes, as the
/// small-strain kernels need to gain: every hardware GPU (a warp branches as one), and
/// lavapipe from Mesa 25, which tests the lanes' mask before each side. Older lavapipe runs
/// both sides under the mask, so there the polynomial costs on top of the exact form
/// (BENCHMARKS.md, "Small-strain kernels on lavapipe", whole runs: Mesa 22.3 0.75x in
/// f64 and 0.97x in f32, Mesa 25.0 1.58x and 1.55x); Mesa 23 and 24 are unmeasured and
/// keep the exact kernels.
pub fn skips_untaken_branches(info: &wgpu::AdapterInfo) -> bool {
    is_hardware(info) || (info.driver == "llvmpipe" && mesa_major(&info.driver_info).is_some_and(|v| v >= 25))
}

/// The major version of a Mesa driver from its `driver_info` ("Mesa 25.0.7-2~bpo12+1
/// (LLVM 15.0.6)").
fn mesa_major(driver_info: &str) -> Option<u32> {
    let version = driver_info.split_whitespace().skip_while(|w| *w != "Mesa").nth(1)?;
    version.split('.').next()?.parse().ok()
}

fn preference(info: &wgpu::AdapterInfo) -> u32 {
    match info.device_type {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Cpu => 3,
        wgpu::DeviceType::Other => 4,
    }
}

/// "name (type, backend)".
pub fn describe(info: &wgpu::AdapterInfo) -> String {
    format!(
        "{} ({:?}, {:?}, driver {} {})",
        info.name, info.device_type, info.backend, info.driver, info.driver_info
    )
}

impl GpuContext {
    /// Opens the best adapter allowed by `choice` whose name contains `name` (or the
    /// WGPU_ADAPTER_NAME environment variable), case-insensitively.
    pub fn open(choice: AdapterChoice, name: Option<&str>) -> Result<GpuContext> {
        let env_name = std::env::var("WGPU_ADAPTER_NAME").ok();
        let wanted = name.map(str::to_string).or(env_name).map(|s| s.to_lowercase());
        let mut candidates: Vec<wgpu::Adapter> = all_adapters()
            .into_iter()
            .filter(|a| {
                let info = a.get_info();
                (choice == AdapterChoice::Any || is_hardware(&info))
                    && wanted.as_ref().is_none_or(|w| info.name.to_lowercase().contains(w))
            })
            .collect();
        candidates.sort_by_key(|a| preference(&a.get_info()));
        let Some(adapter) = candidates.into_iter().next() else {
            let seen: Vec<String> = all_adapters().iter().map(|a| describe(&a.get_info())).collect();
            return Err(Error::Gpu(format!(
                "no {}adapter{} found (adapters seen: {}); install a Vulkan driver (for a software one: \
                 apt-get install mesa-vulkan-drivers) or use --backend cpu",
                if choice == AdapterChoice::Hardware { "hardware " } else { "" },
                wanted.map(|w| format!(" matching {w:?}")).unwrap_or_default(),
                if seen.is_empty() { "none".to_string() } else { seen.join("; ") }
            )));
        };
        GpuContext::from_adapter(adapter)
    }

    /// Opens a device on `adapter` with its full limits and the features gchain can use.
    pub fn from_adapter(adapter: wgpu::Adapter) -> Result<GpuContext> {
        let wanted = wgpu::Features::SHADER_F64 | wgpu::Features::TIMESTAMP_QUERY | wgpu::Features::SUBGROUP;
        let features = adapter.features() & wanted;
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("gchain"),
            required_features: features,
            required_limits: adapter.limits(),
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|e| Error::Gpu(format!("could not open a device on {}: {e}", adapter.get_info().name)))?;
        let lost = Arc::new(Mutex::new(None));
        let flag = lost.clone();
        device.set_device_lost_callback(move |reason, message| {
            *flag.lock().unwrap() = Some(format!("device lost ({reason:?}): {message}"));
        });
        // Without a handler wgpu panics on an error; record it and fail the run instead.
        let flag = lost.clone();
        device.on_uncaptured_error(Arc::new(move |error: wgpu::Error| {
            flag.lock().unwrap().get_or_insert_with(|| format!("device error: {error}"));
        }));
        let info = adapter.get_info();
        Ok(GpuContext { adapter, device, queue, info, kernels: Mutex::new(HashMap::new()), lost })
    }

    pub fn supports_f64(&self) -> bool {
        self.device.features().contains(wgpu::Features::SHADER_F64)
    }

    pub fn supports_timestamps(&self) -> bool {
        self.device.features().contains(wgpu::Features::TIMESTAMP_QUERY)
    }

    pub fn is_hardware(&self) -> bool {
        is_hardware(&self.info)
    }

    /// [`skips_untaken_branches`] of this adapter.
    pub fn skips_untaken_branches(&self) -> bool {
        skips_untaken_branches(&self.info)
    }

    /// The lanes of every subgroup, where the device has subgroup operations and all its
    /// subgroups have one size (8 on lavapipe, 32 on NVIDIA): a workgroup of a whole
    /// number of them may then exchange halos by shuffles within each.
    pub fn subgroup_size(&self) -> Option<u32> {
        let (min, max) = (self.info.subgroup_min_size, self.info.subgroup_max_size);
        (self.has_subgroups() && min == max).then_some(min)
    }

    /// Whether the device has subgroup operations (shuffles, the subgroup builtins).
    pub fn has_subgroups(&self) -> bool {
        self.device.features().contains(wgpu::Features::SUBGROUP)
    }

    pub fn describe(&self) -> String {
        describe(&self.info)
    }

    /// Why the device was lost or failed, if it was.
    pub fn lost(&self) -> Option<String> {
        self.lost.lock().unwrap().clone()
    }

    /// The compiled kernel for `key`, compiling it on first use.
    pub fn kernel(&self, key: KernelKey) -> Result<Arc<Kernel>> {
        if let Some(k) = self.kernels.lock().unwrap().get(&key) {
            return Ok(k.clone());
        }
        let (pipeline, layout) = self
            .compile(key.entry_point(), &shaders::source(&key))
            .map_err(|e| Error::Gpu(format!("kernel {key:?} failed to compile: {e}")))?;
        let kernel = Arc::new(Kernel { key, pipeline, layout });
        self.kernels.lock().unwrap().insert(key, kernel.clone());
        Ok(kernel)
    }

    /// Validates `source` with naga and compiles its `entry_point` into a pipeline.
    pub fn compile(
        &self,
        entry_point: &str,
        source: &str,
    ) -> Result<(wgpu::ComputePipeline, wgpu::BindGroupLayout)> {
        shaders::validate(source)?;
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let desc = wgpu::ShaderModuleDescriptor {
            label: Some(entry_point),
            source: wgpu::ShaderSource::Wgsl(source.into()),
        };
        // Neither naga's loop bounds nor its index clamps. The loop bounds put a counter and
        // an exit test in every loop, the per-grain loops over G included: on lavapipe that
        // made the resident Verlet kernels 7-29% slower (RK4: within 4%; BENCHMARKS.md). The
        // index clamps, a `min(i, G - 1)` on every access to a private array, made lavapipe
        // (Mesa 22.3) compute wrong values with 26 or more grains per thread, once the chain
        // had run a few hundred steps (`resident_kernels_at_the_largest_grains_per_thread_
        // match_the_cpu` in tests/gpu_engine.rs). Buffer accesses stay bounded by the
        // driver's robust buffer access, which wgpu enables wherever the device offers it.
        let checks = wgpu::ShaderRuntimeChecks::unchecked();
        // SAFETY: without loop bounding the driver may assume that every loop ends. Every
        // loop in shaders/ runs over the constant G, the workgroup's share of the chain's
        // grains, the probes, or the dispatch's steps, each a count fixed before the
        // dispatch (`loops_in_kernels_are_bounded_by_counts` in tests/gpu_shaders.rs).
        // Without index clamps an index past an array's end is undefined behaviour. Every
        // index into a private or workgroup array is a loop counter below the array's
        // length, a constant, or clamped in the source itself
        // (`array_indices_in_kernels_are_in_bounds_by_construction`, same file).
        let module = unsafe { self.device.create_shader_module_trusted(desc, checks) };
        let pipeline = self.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(entry_point),
            layout: None,
            module: &module,
            entry_point: Some(entry_point),
            compilation_options: wgpu::PipelineCompilationOptions::default(),
            cache: None,
        });
        if let Some(err) = pollster::block_on(scope.pop()) {
            return Err(Error::Gpu(err.to_string()));
        }
        let layout = pipeline.get_bind_group_layout(0);
        Ok((pipeline, layout))
    }

    /// A storage buffer holding `bytes`, with the `extra` usages.
    pub fn storage(&self, label: &str, bytes: &[u8], extra: wgpu::BufferUsages) -> wgpu::Buffer {
        self.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents: bytes,
            usage: wgpu::BufferUsages::STORAGE | extra,
        })
    }

    /// A buffer of `size` bytes to copy results into and map for reading ([`GpuContext::map_all`]).
    pub fn readback(&self, label: &str, size: u64) -> wgpu::Buffer {
        self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    /// Maps `buffers` for reading and waits until `submission` (which fills them) is done.
    pub fn map_all(&self, buffers: &[&wgpu::Buffer], submission: wgpu::SubmissionIndex) -> Result<()> {
        let (tx, rx) = std::sync::mpsc::channel();
        for buffer in buffers {
            let tx = tx.clone();
            buffer.slice(..).map_async(wgpu::MapMode::Read, move |r| {
                let _ = tx.send(r);
            });
        }
        self.device
            .poll(wgpu::PollType::Wait { submission_index: Some(submission), timeout: None })
            .map_err(|e| Error::Gpu(format!("waiting for the device failed: {e}")))?;
        for _ in buffers {
            let mapped = rx.recv().map_err(|_| Error::Gpu("buffer mapping was dropped".into()))?;
            mapped.map_err(|e| Error::Gpu(format!("could not read back results: {e}")))?;
        }
        if let Some(why) = self.lost() {
            for buffer in buffers {
                buffer.unmap();
            }
            return Err(Error::Gpu(format!(
                "{why}; no results of this batch are kept, rerun with --backend cpu"
            )));
        }
        Ok(())
    }

    /// The contents of a buffer mapped by [`GpuContext::map_all`], which it unmaps.
    pub fn take<P: Pod>(buffer: &wgpu::Buffer) -> Result<Vec<P>> {
        let data = {
            let view =
                buffer.slice(..).get_mapped_range().map_err(|e| Error::Gpu(format!("mapped range: {e}")))?;
            bytemuck::cast_slice::<u8, P>(&view).to_vec()
        };
        buffer.unmap();
        Ok(data)
    }
}

/// Timestamp queries at the start and end of one compute pass, and where they are read
/// back: the kernel time of a dispatch.
pub struct KernelTimer {
    set: wgpu::QuerySet,
    resolve: wgpu::Buffer,
    /// Mapped by the caller (with [`GpuContext::map_all`]) before [`KernelTimer::seconds`].
    pub read: wgpu::Buffer,
}

impl KernelTimer {
    /// A timer on `ctx`, where its adapter has timestamp queries.
    pub fn new(ctx: &GpuContext) -> Option<KernelTimer> {
        ctx.supports_timestamps().then(|| {
            let buffer = |label, usage| {
                ctx.device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some(label),
                    size: 16,
                    usage,
                    mapped_at_creation: false,
                })
            };
            KernelTimer {
                set: ctx.device.create_query_set(&wgpu::QuerySetDescriptor {
                    label: Some("kernel time"),
                    ty: wgpu::QueryType::Timestamp,
                    count: 2,
                }),
                resolve: buffer(
                    "timestamps",
                    wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
                ),
                read: buffer(
                    "timestamps readback",
                    wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                ),
            }
        })
    }

    /// The timestamp writes of the pass to time.
    pub fn pass_writes(&self) -> wgpu::ComputePassTimestampWrites<'_> {
        wgpu::ComputePassTimestampWrites {
            query_set: &self.set,
            beginning_of_pass_write_index: Some(0),
            end_of_pass_write_index: Some(1),
        }
    }

    /// Copies the timestamps to [`KernelTimer::read`], after the pass in `encoder`.
    pub fn resolve(&self, encoder: &mut wgpu::CommandEncoder) {
        encoder.resolve_query_set(&self.set, 0..2, &self.resolve, 0);
        encoder.copy_buffer_to_buffer(&self.resolve, 0, &self.read, 0, 16);
    }

    /// The pass's duration in seconds, from the mapped [`KernelTimer::read`] (unmapped).
    pub fn seconds(&self, ctx: &GpuContext) -> Result<f64> {
        let ticks: Vec<u64> = GpuContext::take(&self.read)?;
        let period = ctx.queue.get_timestamp_period() as f64;
        Ok(ticks[1].saturating_sub(ticks[0]) as f64 * period * 1e-9)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn adapter(device_type: wgpu::DeviceType, driver: &str, driver_info: &str) -> wgpu::AdapterInfo {
        let mut info = wgpu::AdapterInfo::new(device_type, wgpu::Backend::Vulkan);
        (info.driver, info.driver_info) = (driver.into(), driver_info.into());
        info
    }

    #[test]
    fn small_strain_kernels_go_where_untaken_branch_sides_are_skipped() {
        // The drivers measured (BENCHMARKS.md, "Small-strain kernels on lavapipe"): Debian
        // 12's Mesa 22.3 runs both sides under a mask, its backport 25.0 skips.
        let lavapipe = |info: &str| adapter(wgpu::DeviceType::Cpu, "llvmpipe", info);
        assert!(!skips_untaken_branches(&lavapipe("Mesa 22.3.6 (LLVM 15.0.6)")));
        assert!(!skips_untaken_branches(&lavapipe("Mesa 24.2.8-1 (LLVM 19.1.7)")));
        assert!(skips_untaken_branches(&lavapipe("Mesa 25.0.7-2~bpo12+1 (LLVM 15.0.6)")));
        assert!(skips_untaken_branches(&lavapipe("Mesa 26.1.0-devel (git-1234abcd)")));
        assert!(!skips_untaken_branches(&lavapipe("")));
        assert!(!skips_untaken_branches(&adapter(wgpu::DeviceType::Cpu, "SwiftShader", "Mesa 25.0")));
        assert!(skips_untaken_branches(&adapter(wgpu::DeviceType::DiscreteGpu, "NVIDIA", "575.57.08")));
    }
}
