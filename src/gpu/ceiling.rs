//! The card's own arithmetic ceiling for a grain-step, measured rather than estimated:
//! [`measure`] runs the kernel `sqrt_div_ceiling` (`shaders/ceiling.wgsl`), which does
//! per grain and step only the square root and the division that every Hertz contact
//! needs, in the integrators' layout. `gchain bench --compare` divides the Verlet
//! kernel's rate by it, the fraction of the ceiling reached, as it does on the CPU with
//! `throughput::measure_sqrt_div_ceiling`.

use std::time::Instant;

use wgpu::util::DeviceExt;

use crate::error::{Error, Result};
use crate::gpu::context::{GpuContext, KernelTimer};
use crate::real::{Precision, Real};

pub const CEILING: &str = include_str!("../../shaders/ceiling.wgsl");

/// The kernel's entry point, named like its CPU twin [`sqrt_div_ceiling`].
pub const ENTRY_POINT: &str = "sqrt_div_ceiling";

/// The additive constant of the kernel's map (`U0` in `shaders/ceiling.wgsl`).
const U0: f64 = 1e-3;

/// The complete WGSL source for `grains_per_thread` grains in each of `workgroup_size`
/// threads per workgroup.
pub fn source(precision: Precision, grains_per_thread: u32, workgroup_size: u32) -> String {
    format!(
        "// Assembled by gchain: the sqrt+division ceiling in {real}, {g} grains per thread, {wg} threads per \
         workgroup.\nalias real = {real};\nconst G: u32 = {g}u;\nconst WG: u32 = {wg}u;\n\n{CEILING}",
        real = precision.name(),
        g = grains_per_thread,
        wg = workgroup_size,
    )
}

/// CPU twin of the kernel `sqrt_div_ceiling`, for one grain: `steps` iterations of
/// `x <- U0 + x / (sqrt(d + x) + sd + 1)`, in the kernel's order of operations.
pub fn sqrt_div_ceiling<T: Real>(x: T, d: T, sd: T, steps: u32) -> T {
    let (u0, one) = (T::of(U0), T::one());
    let mut x = x;
    for _ in 0..steps {
        x = u0 + x / ((d + x).sqrt() + sd + one);
    }
    x
}

/// Start value, d and sd of grain `k`: overlaps of the size the benchmark chain's contacts
/// have (1e-3 to 1e-1), varied from grain to grain.
pub fn grain_inputs(k: usize) -> (f64, f64, f64) {
    let d = 1e-3 * (1.0 + (k % 997) as f64 / 10.0);
    (1e-6 * (1 + k % 13) as f64, d, d.sqrt())
}

/// One timed run of the ceiling kernel.
#[derive(Clone, Debug)]
pub struct CeilingRun {
    /// Grains in all: workgroups x threads per workgroup x grains per thread.
    pub grains: usize,
    pub steps: u32,
    /// From submission to the results being readable \[s\].
    pub wall_s: f64,
    /// Kernel time from timestamp queries \[s\], where the adapter has them.
    pub device_s: Option<f64>,
    /// Every grain's final value, for the check against [`sqrt_div_ceiling`].
    pub values: Vec<f64>,
}

impl CeilingRun {
    /// Grain-steps per second of kernel time where measured, else of wall time.
    pub fn rate(&self) -> f64 {
        self.grains as f64 * self.steps as f64 / self.device_s.unwrap_or(self.wall_s)
    }
}

/// Runs `steps` steps of the ceiling kernel on `workgroups` workgroups of
/// `layout = (threads per workgroup, grains per thread)`, after an untimed one-step run
/// that compiles the kernel and touches every buffer.
pub fn measure(
    ctx: &GpuContext,
    precision: Precision,
    workgroups: u32,
    layout: (u32, u32),
    steps: u32,
) -> Result<CeilingRun> {
    if precision == Precision::F64 && !ctx.supports_f64() {
        return Err(Error::Gpu(format!("adapter {} has no SHADER_F64", ctx.info.name)));
    }
    let limit = ctx.device.limits().max_compute_workgroups_per_dimension;
    if workgroups == 0 || workgroups > limit {
        return Err(Error::invalid(
            "chains",
            format!("{workgroups} workgroups: the device runs 1..={limit}"),
        ));
    }
    crate::with_real!(precision, T => measure_in::<T>(ctx, workgroups, layout, steps))
}

fn measure_in<T: Real>(
    ctx: &GpuContext,
    workgroups: u32,
    (threads, grains_per_thread): (u32, u32),
    steps: u32,
) -> Result<CeilingRun> {
    let grains = workgroups as usize * threads as usize * grains_per_thread as usize;
    let (start, consts): (Vec<T>, Vec<T>) = {
        let inputs: Vec<(f64, f64, f64)> = (0..grains).map(grain_inputs).collect();
        (
            inputs.iter().map(|&(x, _, _)| T::of(x)).collect(),
            inputs.iter().flat_map(|&(_, d, sd)| [T::of(d), T::of(sd)]).collect(),
        )
    };
    let kernel = CeilingKernel::new(ctx, workgroups, (threads, grains_per_thread), &start, &consts)?;
    kernel.dispatch(ctx, 1)?;
    let _: Vec<T> = GpuContext::take(&kernel.values_read)?;
    // The timed run starts from the same values as the CPU twin.
    ctx.queue.write_buffer(&kernel.values, 0, bytemuck::cast_slice(&start));
    let (wall_s, device_s) = kernel.dispatch(ctx, steps)?;
    let values: Vec<T> = GpuContext::take(&kernel.values_read)?;
    Ok(CeilingRun { grains, steps, wall_s, device_s, values: values.iter().map(|v| v.f64()).collect() })
}

/// The ceiling kernel compiled for one layout, with its buffers.
struct CeilingKernel {
    pipeline: wgpu::ComputePipeline,
    layout: wgpu::BindGroupLayout,
    workgroups: u32,
    consts: wgpu::Buffer,
    values: wgpu::Buffer,
    values_read: wgpu::Buffer,
    bytes: u64,
    timer: Option<KernelTimer>,
}

impl CeilingKernel {
    /// Compiles the kernel and uploads the grains' start values and constants; refuses
    /// values the device cannot bind.
    fn new<T: Real>(
        ctx: &GpuContext,
        workgroups: u32,
        (threads, grains_per_thread): (u32, u32),
        start: &[T],
        consts: &[T],
    ) -> Result<CeilingKernel> {
        let (pipeline, layout) =
            ctx.compile(ENTRY_POINT, &source(T::PRECISION, grains_per_thread, threads))?;
        let bytes = std::mem::size_of_val(start) as u64;
        let max_binding = ctx.device.limits().max_storage_buffer_binding_size;
        if 2 * bytes > max_binding {
            return Err(Error::Gpu(format!(
                "the ceiling kernel's {} grains need {} bytes, more than the device's largest binding ({max_binding})",
                start.len(),
                2 * bytes
            )));
        }
        Ok(CeilingKernel {
            pipeline,
            layout,
            workgroups,
            consts: ctx.storage(
                "ceiling constants",
                bytemuck::cast_slice(consts),
                wgpu::BufferUsages::empty(),
            ),
            values: ctx.storage(
                "ceiling values",
                bytemuck::cast_slice(start),
                wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
            ),
            values_read: ctx.readback("ceiling values readback", bytes),
            bytes,
            timer: KernelTimer::new(ctx),
        })
    }

    /// Runs `steps` steps over the values in place and maps them for reading; returns
    /// the wall time from submission and, where the adapter has timestamps, the kernel's.
    fn dispatch(&self, ctx: &GpuContext, steps: u32) -> Result<(f64, Option<f64>)> {
        let device = &ctx.device;
        // The uniform is padded to the 16 bytes a uniform binding may need.
        let params = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("ceiling params"),
            contents: bytemuck::cast_slice(&[steps, 0, 0, 0]),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("ceiling"),
            layout: &self.layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: params.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 1, resource: self.consts.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 2, resource: self.values.as_entire_binding() },
            ],
        });
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None });
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some(ENTRY_POINT),
                timestamp_writes: self.timer.as_ref().map(KernelTimer::pass_writes),
            });
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, &bind_group, &[]);
            pass.dispatch_workgroups(self.workgroups, 1, 1);
        }
        encoder.copy_buffer_to_buffer(&self.values, 0, &self.values_read, 0, self.bytes);
        if let Some(timer) = &self.timer {
            timer.resolve(&mut encoder);
        }
        let started = Instant::now();
        let submission = ctx.queue.submit([encoder.finish()]);
        let mut mapped = vec![&self.values_read];
        if let Some(timer) = &self.timer {
            mapped.push(&timer.read);
        }
        ctx.map_all(&mapped, submission)?;
        let wall_s = started.elapsed().as_secs_f64();
        let device_s = self.timer.as_ref().map(|t| t.seconds(ctx)).transpose()?;
        Ok((wall_s, device_s))
    }
}
