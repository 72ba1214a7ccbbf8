//! GPU tests of the Vulkan backend on lavapipe (or `VASTWORLD_DEVICE`), validation on.

mod common;

use std::sync::atomic::Ordering;

use anyhow::{Context, ensure};
use vastworld::gpu::command::{Scope, barrier};
use vastworld::gpu::device::{self, REQUIRED_FEATURES};
use vastworld::gpu::testing::{Outcome, gpu_test, gpu_test_with, run_validated, test_options};
use vastworld::gpu::{
    AdoptedHandles, Binding, Buffer, DescriptorSet, DescriptorSetLayout, GpuContext, GpuError, GpuTimer,
    LAVAPIPE_LOOP_LIMIT, LoopGuard, MemoryLocation, TexelView, vk,
};
use vastworld::passes::selftest::compact::{Predicate, compact_reference, test_values};
use vastworld::passes::selftest::gpu_compact::CompactPass;
use vastworld::passes::selftest::run::{MAX_DEPTH_ERROR, MIN_COVERAGE_AGREEMENT, run_selftest};

const PRED: Predicate = Predicate {
    modulus: 7,
    keep_below: 3,
};

/// Compute: ≥ 1M elements through the atomic queue and an indirect dispatch, compared with
/// the CPU element by element (results) and as a sorted list (queue).
/// Raster: 256² ids identical on ≥ 99.9 % of pixels, depth within 1e-5 where they agree.
#[test]
fn reference_pipelines_match_cpu() {
    gpu_test("reference_pipelines_match_cpu", |ctx| {
        let r = run_selftest(ctx, 256, 256)?;
        assert!(r.compact_n >= 1 << 20);
        assert_eq!(r.compact_mismatches, 0, "compute results differ from the CPU");
        assert!(
            r.raster_id_agreement >= MIN_COVERAGE_AGREEMENT,
            "ids agree on {}",
            r.raster_id_agreement
        );
        assert!(
            r.raster_max_depth_error <= MAX_DEPTH_ERROR,
            "depth error {}",
            r.raster_max_depth_error
        );
        assert!(r.failures().is_empty(), "{:?}", r.failures());
        // Every pass reported a GPU time.
        assert_eq!(r.timings.len(), 4);
        assert!(r.timings.iter().all(|t| t.ms.is_finite() && t.ms >= 0.0));
        Ok(())
    });
}

/// The same compute pass with every upload and readback forced through staging buffers.
#[test]
fn staging_path_is_used_and_correct() {
    let mut opts = test_options();
    opts.force_staging = true;
    gpu_test_with("staging_path_is_used_and_correct", &opts, |ctx| {
        let values = test_values(100_003, 3);
        let before = ctx.staging_transfers.load(Ordering::Relaxed);
        let out = CompactPass::new(ctx)?.run(ctx, &values, PRED)?;
        let used = ctx.staging_transfers.load(Ordering::Relaxed) - before;
        assert!(used >= 4, "staging path used only {used} times");
        let (q, r) = compact_reference(&values, PRED);
        let mut got = out.queue.clone();
        got.sort_unstable();
        assert_eq!(got, q);
        assert_eq!(out.result, r);

        // Partial upload/readback at an offset, through staging.
        let mut b = Buffer::new(
            ctx,
            "offset test",
            64,
            vk::BufferUsageFlags::STORAGE_BUFFER,
            MemoryLocation::GpuOnly,
        )?;
        ctx.upload(&mut b, 0, &[0u32; 16])?;
        ctx.upload(&mut b, 8, &[7u32, 8, 9])?;
        assert_eq!(ctx.readback::<u32>(&mut b, 4, 5)?, vec![0, 7, 8, 9, 0]);
        // Out-of-range access is an error, not a crash.
        assert!(matches!(ctx.upload(&mut b, 60, &[1u32, 2]), Err(GpuError::Invalid(_))));
        assert!(matches!(ctx.readback::<u32>(&mut b, 0, 17), Err(GpuError::Invalid(_))));
        Ok(())
    });
}

/// Negative test: a fill followed by a dispatch writing the same buffer with no barrier is
/// a write-after-write hazard; the harness must report it and fail the test.
#[test]
fn harness_catches_missing_barrier() {
    let hazard = |ctx: &GpuContext| -> anyhow::Result<()> {
        let values = test_values(4096, 1);
        let pass = CompactPass::new(ctx)?;
        // Run once correctly to have pipelines; then record the misuse by hand.
        pass.run(ctx, &values, PRED)?;
        let buf = Buffer::new(
            ctx,
            "hazard",
            4096,
            vk::BufferUsageFlags::STORAGE_BUFFER,
            MemoryLocation::GpuOnly,
        )?;
        ctx.one_shot(|cmd| {
            ctx.cmd_fill(cmd, &buf, 1);
            ctx.cmd_fill(cmd, &buf, 2); // no barrier between the two writes
            Ok(())
        })?;
        Ok(())
    };
    match run_validated(&test_options(), hazard) {
        Outcome::NoDevice(why) => {
            assert!(vastworld::gpu::testing::allow_no_gpu(), "no Vulkan device: {why}");
            return;
        }
        Outcome::Ran { result, messages } => {
            result.expect("the closure itself succeeds");
            assert!(
                messages
                    .iter()
                    .any(|m| m.id_name.contains("SYNC-HAZARD-WRITE-AFTER-WRITE")),
                "expected a WRITE_AFTER_WRITE hazard, got {messages:?}"
            );
        }
    }
    // And gpu_test turns that into a failure.
    let panicked = std::panic::catch_unwind(|| gpu_test("hazard", hazard));
    let msg = panicked.expect_err("the harness must fail a test with a hazard");
    let text = msg
        .downcast_ref::<String>()
        .cloned()
        .or_else(|| msg.downcast_ref::<&str>().map(|s| s.to_string()))
        .unwrap_or_default();
    assert!(text.contains("validation message"), "panic text: {text}");
}

/// Negative test: an object left alive at device destruction is reported at teardown.
#[test]
fn harness_catches_leaked_objects() {
    let leak = |ctx: &GpuContext| -> anyhow::Result<()> {
        let info = vk::BufferCreateInfo::default()
            .size(256)
            .usage(vk::BufferUsageFlags::STORAGE_BUFFER);
        // Deliberately never destroyed.
        let _raw = unsafe { ctx.device().create_buffer(&info, None) }?;
        Ok(())
    };
    match run_validated(&test_options(), leak) {
        Outcome::NoDevice(why) => assert!(vastworld::gpu::testing::allow_no_gpu(), "no Vulkan device: {why}"),
        Outcome::Ran { result, messages } => {
            result.unwrap();
            assert!(
                messages
                    .iter()
                    .any(|m| m.text.contains("VkBuffer") && m.text.contains("destroy")),
                "expected a leaked-object report, got {messages:?}"
            );
        }
    }
}

/// A host engine creates instance, device and queue; vastworld adopts them, runs a pass,
/// and leaves the host's objects alive.
#[test]
fn adopts_a_host_engine_device() {
    let Some(common::Host {
        entry,
        instance,
        info,
        device: dev,
        queue,
        family,
    }) = common::host("adopts_a_host_engine_device")
    else {
        return;
    };

    let ctx = unsafe {
        GpuContext::adopt(
            AdoptedHandles {
                entry: entry.clone(),
                instance: instance.handle(),
                physical_device: info.raw,
                device: dev.handle(),
                queue_family: family,
                queue,
                attach_messenger: true,
                optional_features: info.optional.clone(),
            },
            false,
        )
    }
    .expect("adopt");
    let log = ctx.validation_log();
    let values = test_values(50_000, 9);
    let out = CompactPass::new(&ctx).unwrap().run(&ctx, &values, PRED).unwrap();
    let (q, r) = compact_reference(&values, PRED);
    let mut got = out.queue.clone();
    got.sort_unstable();
    assert_eq!(got, q);
    assert_eq!(out.result, r);
    drop(ctx);
    let messages = log.take();
    assert!(messages.is_empty(), "validation messages: {messages:?}");

    // The host's device is still alive and usable: vastworld destroyed none of it.
    unsafe {
        dev.device_wait_idle().expect("host device still valid");
        let fence = dev.create_fence(&vk::FenceCreateInfo::default(), None).unwrap();
        dev.destroy_fence(fence, None);
        dev.destroy_device(None);
        instance.destroy_instance(None);
    }
}

/// Timestamps: named spans in order, non-negative, with an error past capacity.
#[test]
fn timestamps_are_named_spans() {
    gpu_test("timestamps_are_named_spans", |ctx| {
        let mut timer = GpuTimer::new(ctx, 2)?;
        let buf = Buffer::new(
            ctx,
            "t",
            1 << 20,
            vk::BufferUsageFlags::STORAGE_BUFFER,
            MemoryLocation::GpuOnly,
        )?;
        ctx.one_shot(|cmd| {
            let a = timer.begin(cmd, "fill a")?;
            ctx.cmd_fill(cmd, &buf, 1);
            timer.end(cmd, a);
            barrier(ctx.device(), cmd, Scope::CLEAR_WRITE, Scope::CLEAR_WRITE);
            let b = timer.begin(cmd, "fill b")?;
            ctx.cmd_fill(cmd, &buf, 2);
            timer.end(cmd, b);
            assert!(timer.begin(cmd, "too many").is_err());
            Ok(())
        })?;
        let t = timer.results()?;
        ensure!(t.len() == 2 && t[0].name == "fill a" && t[1].name == "fill b", "{t:?}");
        ensure!(t.iter().all(|t| t.ms >= 0.0 && t.ms < 10_000.0), "{t:?}");
        Ok(())
    });
}

/// Binding more than maxStorageBufferRange in one descriptor is refused with a clear error;
/// the same buffer can be bound in ranges.
#[test]
fn descriptor_ranges_respect_the_storage_limit() {
    gpu_test("descriptor_ranges_respect_the_storage_limit", |ctx| {
        let max = ctx.limits().max_storage_buffer_range as u64;
        let size = max + 65536;
        if size > ctx.info().max_memory_allocation_size {
            return Ok(()); // a device whose allocation limit is below its binding limit
        }
        let buf = Buffer::new(
            ctx,
            "big",
            size,
            vk::BufferUsageFlags::STORAGE_BUFFER,
            MemoryLocation::GpuOnly,
        )?;
        let layout = DescriptorSetLayout::storage_buffers(ctx, 1, vk::ShaderStageFlags::COMPUTE)?;
        let err = DescriptorSet::new(ctx, &layout, &[Binding::Buffer(&buf)])
            .err()
            .context("whole-buffer binding should fail")?;
        ensure!(err.to_string().contains("maxStorageBufferRange"), "{err}");
        let align = ctx.limits().min_storage_buffer_offset_alignment.max(1);
        let offset = (size - max) / align * align;
        DescriptorSet::new(ctx, &layout, &[Binding::Range(&buf, offset, size - offset)])?;
        DescriptorSet::new(ctx, &layout, &[Binding::Range(&buf, 0, max)])?;
        Ok(())
    });
}

/// Texel views: refused without the usage flag or bound to another descriptor type; a
/// valid one binds.
#[test]
fn texel_views_check_usage_and_binding_type() {
    gpu_test("texel_views_check_usage_and_binding_type", |ctx| {
        let plain = ctx.buffer_from("plain", vk::BufferUsageFlags::STORAGE_BUFFER, &[0u32; 4])?;
        let err = TexelView::new(ctx, &plain, vk::Format::R32_UINT, 4)
            .err()
            .context("a view of a buffer without texel usage should fail")?;
        ensure!(err.to_string().contains("UNIFORM_TEXEL_BUFFER"), "{err}");
        let usage = vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::UNIFORM_TEXEL_BUFFER;
        let texel = ctx.buffer_from("texel", usage, &[0u32; 4])?;
        let view = TexelView::new(ctx, &texel, vk::Format::R32G32_UINT, 8)?;
        ensure!(view.texels == 2, "{} texels", view.texels);
        let storage = DescriptorSetLayout::storage_buffers(ctx, 1, vk::ShaderStageFlags::COMPUTE)?;
        let err = DescriptorSet::new(ctx, &storage, &[Binding::Texel(&view)])
            .err()
            .context("a texel view in a storage-buffer binding should fail")?;
        ensure!(err.to_string().contains("texel view"), "{err}");
        let layout = DescriptorSetLayout::new(
            ctx,
            &[(0, vk::DescriptorType::UNIFORM_TEXEL_BUFFER)],
            vk::ShaderStageFlags::COMPUTE,
        )?;
        DescriptorSet::new(ctx, &layout, &[Binding::Texel(&view)])?;
        Ok(())
    });
}

/// Device selection by index and by name, and a clear error naming what exists.
#[test]
fn device_selection() {
    gpu_test("device_selection", |ctx| {
        let instance = &ctx.shared.instance.raw;
        let list = device::enumerate(instance, REQUIRED_FEATURES)?;
        let me = ctx.info();
        let by_index = device::select(&list, &me.index.to_string().parse()?)?;
        ensure!(by_index.name == me.name);
        let fragment: String = me.name.chars().take(6).collect::<String>().to_uppercase();
        let by_name = device::select(&list, &fragment.parse()?)?;
        ensure!(by_name.name.to_uppercase().contains(&fragment));
        let err = device::select(&list, &"no-such-gpu-xyz".parse()?).unwrap_err();
        ensure!(
            err.to_string().contains("no-such-gpu-xyz") && err.to_string().contains(&me.name),
            "{err}"
        );
        let err = device::select(&list, &"99".parse()?).unwrap_err();
        ensure!(matches!(err, GpuError::DeviceNotFound { .. }), "{err}");
        Ok(())
    });
}

/// Run by `no_device_fails_unless_allowed` in a child process without any Vulkan driver.
#[test]
#[ignore = "run as a child process by no_device_fails_unless_allowed"]
fn probe_no_device() {
    gpu_test("probe_no_device", |_| Ok(()));
}

/// With no Vulkan driver a GPU test fails; with VASTWORLD_ALLOW_NO_GPU=1 it skips loudly.
#[test]
fn no_device_fails_unless_allowed() {
    let exe = std::env::current_exe().unwrap();
    let run = |allow: bool| {
        let mut c = std::process::Command::new(&exe);
        c.args([
            "--ignored",
            "--exact",
            "probe_no_device",
            "--nocapture",
            "--test-threads=1",
        ])
        .env("VK_ICD_FILENAMES", "/nonexistent/vastworld_no_icd.json")
        .env("VK_DRIVER_FILES", "/nonexistent/vastworld_no_icd.json")
        .env_remove("VASTWORLD_ALLOW_NO_GPU");
        if allow {
            c.env("VASTWORLD_ALLOW_NO_GPU", "1");
        }
        c.output().unwrap()
    };
    let strict = run(false);
    let text = String::from_utf8_lossy(&strict.stdout).to_string() + &String::from_utf8_lossy(&strict.stderr);
    assert!(
        !strict.status.success(),
        "a GPU test without a device must fail:\n{text}"
    );
    assert!(text.contains("no Vulkan device"), "{text}");
    let allowed = run(true);
    let text = String::from_utf8_lossy(&allowed.stdout).to_string() + &String::from_utf8_lossy(&allowed.stderr);
    assert!(allowed.status.success(), "{text}");
    assert!(text.contains("SKIPPED GPU TEST `probe_no_device`"), "{text}");
}

/// The loop guard (glsl/include/loop_guard.glsl): a count of loop trips below lavapipe's
/// limit runs in full with the flag clear; past it, lavapipe cuts the loop short and the
/// guard reports it as `GpuError::LoopLimit`. A device without the limit runs both in full.
#[test]
fn loop_guard_reports_the_lavapipe_loop_limit() {
    gpu_test("loop_guard_reports_the_lavapipe_loop_limit", |ctx| {
        #[repr(C)]
        #[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
        struct Push {
            flag: u64,
            out: u64,
            n: u32,
            pad: u32,
        }
        let pipeline = vastworld::gpu::ComputePipeline::new(
            ctx,
            vastworld::gpu::shaders::SELFTEST_LOOP_LIMIT_COMP,
            &[],
            std::mem::size_of::<Push>() as u32,
            &Default::default(),
        )?;
        let lavapipe = ctx.info().has_loop_limit();
        for n in [1_000u32, 60_000, 70_000] {
            let mut guard = LoopGuard::new(ctx)?;
            let mut out = Buffer::new(
                ctx,
                "trips",
                64,
                vk::BufferUsageFlags::STORAGE_BUFFER,
                MemoryLocation::GpuOnly,
            )?;
            let push = Push {
                flag: guard.address(),
                out: out.address.context("no address")?,
                n,
                pad: 0,
            };
            ctx.one_shot(|cmd| {
                pipeline.bind(cmd, &[]);
                pipeline.layout.push(cmd, &push);
                unsafe { ctx.device().cmd_dispatch(cmd, 2, 1, 1) };
                Ok(())
            })?;
            let trips: Vec<u32> = ctx.readback(&mut out, 0, 16)?;
            let result = guard.check(ctx, "loop limit test");
            let cut = lavapipe && n > LAVAPIPE_LOOP_LIMIT - 2;
            if cut {
                ensure!(
                    matches!(result, Err(GpuError::LoopLimit { .. })),
                    "{n} trips: expected a loop limit error, got {result:?}"
                );
                let msg = result.unwrap_err().to_string();
                ensure!(msg.contains("loop limit test") && msg.contains("65,535"), "{msg}");
                ensure!(trips.iter().all(|&t| t < n), "{n} trips were not cut: {trips:?}");
            } else {
                result?;
                ensure!(trips.iter().all(|&t| t == n), "{n} trips: {trips:?}");
            }
        }
        Ok(())
    });
}

/// The rounding probe runs on every device; lavapipe rounds sqrt, division and reciprocal
/// correctly (as the CPU), which the GPU-vs-CPU tests rely on to compare bit for bit there.
#[test]
fn rounding_probe_finds_lavapipe_exact() {
    use vastworld::passes::selftest::gpu_rounding::{PROBE_INPUTS, bit_exact_device, probe_rounding};
    gpu_test("rounding_probe_finds_lavapipe_exact", |ctx| {
        let r = probe_rounding(ctx)?;
        println!("{}: {r}", ctx.info().name);
        ensure!(r.inputs == PROBE_INPUTS, "{r:?}");
        ensure!(bit_exact_device(ctx)? == r.exact());
        if ctx.info().has_loop_limit() {
            ensure!(r.exact(), "lavapipe: {r}");
        }
        Ok(())
    });
}
