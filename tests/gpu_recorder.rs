//! The frame recorder (src/gpu/frame.rs) on lavapipe with validation and synchronization
//! validation: layouts checked against the SPIR-V, barriers derived from declared accesses
//! (a missing one is a synchronization-validation error, which fails the test), frames in a
//! host's command buffer completed through a timeline semaphore, and the scan that keeps raw
//! Vulkan out of the passes.

use anyhow::ensure;
use vastworld::gpu::testing::gpu_test;
use vastworld::gpu::{
    Buffer, ComputePipeline, DescriptorSetLayout, Frame, GpuContext, MemoryLocation, PushBlock, Specialization,
    shaders, vk,
};

/// glsl/shafts/compose.comp's push block, as declared correctly.
type ComposePush = [u32; 4];

/// The push block with `height` declared as a float: a wrong kind at the right offset.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct FloatHeight {
    width: u32,
    height: f32,
    take_max: u32,
    pad: u32,
}
vastworld::push_constants!(FloatHeight {
    width,
    height,
    take_max,
    pad
});

/// The push block without its last two members.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Short {
    width: u32,
    height: u32,
}
vastworld::push_constants!(Short { width, height });

fn compose(ctx: &GpuContext) -> anyhow::Result<ComputePipeline> {
    Ok(ComputePipeline::over_storage_buffers(
        ctx,
        shaders::SHAFTS_COMPOSE_COMP,
        3,
        PushBlock::of::<ComposePush>(),
    )?)
}

fn map(ctx: &GpuContext, name: &str, values: &[f32]) -> anyhow::Result<Buffer> {
    Ok(ctx.buffer_from(name, vk::BufferUsageFlags::STORAGE_BUFFER, values)?)
}

#[test]
fn pipeline_layouts_are_checked_against_the_spirv() {
    gpu_test("pipeline_layouts_are_checked_against_the_spirv", |ctx| {
        let st = vk::ShaderStageFlags::COMPUTE;
        let none = Specialization::default();
        let spirv = shaders::SHAFTS_COMPOSE_COMP;
        let err = |r: Result<ComputePipeline, vastworld::gpu::GpuError>| match r {
            Ok(_) => "created".to_string(),
            Err(e) => e.to_string(),
        };
        // A binding of the wrong type.
        let ub = vk::DescriptorType::UNIFORM_BUFFER;
        let sb = vk::DescriptorType::STORAGE_BUFFER;
        let wrong = DescriptorSetLayout::new(ctx, &[(0, sb), (1, ub), (2, sb)], st)?;
        let e = err(ComputePipeline::new(
            ctx,
            spirv,
            &[&wrong],
            PushBlock::of::<ComposePush>(),
            &none,
        ));
        ensure!(
            e.contains("glsl/shafts/compose.comp")
                && e.contains(
                    "set 0 binding 1 (`B`) is a STORAGE_BUFFER in the shader, a UNIFORM_BUFFER in the Rust layout"
                ),
            "{e}"
        );
        // A binding missing from the Rust layout, and one the shader lacks.
        let two = DescriptorSetLayout::storage_buffers(ctx, 2, st)?;
        let e = err(ComputePipeline::new(
            ctx,
            spirv,
            &[&two],
            PushBlock::of::<ComposePush>(),
            &none,
        ));
        ensure!(
            e.contains("set 0 binding 2 (`Out`") && e.contains("not in the Rust layout"),
            "{e}"
        );
        let four = DescriptorSetLayout::storage_buffers(ctx, 4, st)?;
        let e = err(ComputePipeline::new(
            ctx,
            spirv,
            &[&four],
            PushBlock::of::<ComposePush>(),
            &none,
        ));
        ensure!(
            e.contains("set 0 binding 3") && e.contains("the shader has no such binding"),
            "{e}"
        );
        // Push constants: a wrong member kind, too short a block, none at all.
        let e = err(ComputePipeline::over_storage_buffers(
            ctx,
            spirv,
            3,
            PushBlock::of::<FloatHeight>(),
        ));
        ensure!(
            e.contains("glsl/shafts/compose.comp: push constants")
                && e.contains("GLSL member `height` at byte 4 is u32, Rust `height` (f32) is f32"),
            "{e}"
        );
        let e = err(ComputePipeline::over_storage_buffers(
            ctx,
            spirv,
            3,
            PushBlock::of::<Short>(),
        ));
        ensure!(
            e.contains("the shader's block has 16 bytes") && e.contains("Short` 8"),
            "{e}"
        );
        let e = err(ComputePipeline::over_storage_buffers(ctx, spirv, 3, PushBlock::none()));
        ensure!(e.contains("the Rust pipeline declares none"), "{e}");
        // The right declaration passes; pushing another type of the same size is refused.
        let good = compose(ctx)?;
        let a = map(ctx, "a", &[1.0; 4])?;
        let r = Frame::run(ctx, |f| {
            let wrong_type = FloatHeight {
                width: 2,
                height: 2.0,
                take_max: 1,
                pad: 0,
            };
            f.compute(&good)
                .buffer(0, &a)
                .buffer(1, &a)
                .buffer(2, &a)
                .push(&wrong_type)
                .dispatch(1, 1, 1)
        });
        let e = r.err().map(|e| e.to_string()).unwrap_or_default();
        ensure!(
            e.contains("pushed `gpu_recorder::FloatHeight`") && e.contains("declares `[u32; 4]`"),
            "{e}"
        );
        // And a binding the shader does not have.
        let r = Frame::run(ctx, |f| {
            f.compute(&good)
                .buffer(0, &a)
                .buffer(1, &a)
                .buffer(2, &a)
                .buffer(5, &a)
                .push(&[1u32, 1, 1, 0])
                .dispatch(1, 1, 1)
        });
        let e = r.err().map(|e| e.to_string()).unwrap_or_default();
        ensure!(
            e.contains("set 0 binding 5 is bound, the shader has no such binding"),
            "{e}"
        );
        Ok(())
    });
}

/// Fill, compute, compute reading the previous output and overwriting an input (read after
/// write, write after read), a copy: every hazard gets its barrier from the declared
/// accesses alone, or synchronization validation fails the test.
#[test]
fn derived_barriers_order_a_chain_of_dependent_commands() {
    gpu_test("derived_barriers_order_a_chain_of_dependent_commands", |ctx| {
        let pipe = compose(ctx)?;
        let (w, h) = (16u32, 8u32);
        let n = (w * h) as usize;
        let b_vals: Vec<f32> = (0..n).map(|i| (i % 7) as f32).collect();
        let a = map(ctx, "a", &vec![0.0; n])?;
        let b = map(ctx, "b", &b_vals)?;
        let c = map(ctx, "c", &vec![0.0; n])?;
        let mut d = Buffer::new(
            ctx,
            "d",
            n as u64 * 4,
            vk::BufferUsageFlags::STORAGE_BUFFER,
            MemoryLocation::GpuOnly,
        )?;
        let push = |take_max: u32| [w, h, take_max, 0];
        let done = Frame::run(ctx, |f| {
            f.fill(&a, 3.0f32.to_bits());
            let s = f.begin_span("max")?;
            // c = max(a, b)
            f.compute(&pipe)
                .buffer(0, &a)
                .buffer(1, &b)
                .buffer(2, &c)
                .push(&push(1))
                .dispatch_for((w as u64, h as u64), (8, 8))?;
            f.end_span(s);
            // a = min(c, b): reads c (after its write), overwrites a (after its read)
            f.compute(&pipe)
                .buffer(0, &c)
                .buffer(1, &b)
                .buffer(2, &a)
                .push(&push(0))
                .dispatch_for((w as u64, h as u64), (8, 8))?;
            f.copy_buffer(&a, 0, &d, 0, n as u64 * 4);
            Ok(())
        })?;
        ensure!(
            done.timings.len() == 1 && done.timings[0].name == "max",
            "{:?}",
            done.timings
        );
        let got: Vec<f32> = ctx.readback(&mut d, 0, n)?;
        for (i, (&g, &bv)) in got.iter().zip(&b_vals).enumerate() {
            ensure!(g == 3.0f32.max(bv).min(bv), "texel {i}: {g}");
        }
        Ok(())
    });
}

/// A frame recorded into the host's own command buffer: the host submits it and signals a
/// timeline semaphore; the recorded work's pools are freed once it has reached that value.
#[test]
fn host_command_buffer_frames_complete_on_a_timeline() {
    gpu_test("host_command_buffer_frames_complete_on_a_timeline", |ctx| {
        let pipe = compose(ctx)?;
        let dev = ctx.device();
        let (w, h) = (8u32, 8u32);
        let n = (w * h) as usize;
        let a = map(ctx, "a", &(0..n).map(|i| i as f32).collect::<Vec<_>>())?;
        let b = map(ctx, "b", &vec![20.0; n])?;
        let mut out = map(ctx, "out", &vec![0.0; n])?;
        unsafe {
            let pool = dev.create_command_pool(
                &vk::CommandPoolCreateInfo::default().queue_family_index(ctx.queue_family),
                None,
            )?;
            let cmd = dev.allocate_command_buffers(
                &vk::CommandBufferAllocateInfo::default()
                    .command_pool(pool)
                    .level(vk::CommandBufferLevel::PRIMARY)
                    .command_buffer_count(1),
            )?[0];
            let mut timeline = vk::SemaphoreTypeCreateInfo::default()
                .semaphore_type(vk::SemaphoreType::TIMELINE)
                .initial_value(0);
            let sem = dev.create_semaphore(&vk::SemaphoreCreateInfo::default().push_next(&mut timeline), None)?;
            dev.begin_command_buffer(cmd, &vk::CommandBufferBeginInfo::default())?;
            let mut f = Frame::record_into(ctx, cmd);
            let s = f.begin_span("compose in the host's buffer")?;
            f.compute(&pipe)
                .buffer(0, &a)
                .buffer(1, &b)
                .buffer(2, &out)
                .push(&[w, h, 0, 0])
                .dispatch_for((w as u64, h as u64), (8, 8))?;
            f.end_span(s);
            f.hand_over(&out, vastworld::gpu::Scope::TRANSFER_READ);
            // A frame of the host's is finished, not submitted by us.
            let recorded = f.finish()?;
            dev.end_command_buffer(cmd)?;
            let cmds = [vk::CommandBufferSubmitInfo::default().command_buffer(cmd)];
            let signal = [vk::SemaphoreSubmitInfo::default()
                .semaphore(sem)
                .value(1)
                .stage_mask(vk::PipelineStageFlags2::ALL_COMMANDS)];
            let submit = [vk::SubmitInfo2::default()
                .command_buffer_infos(&cmds)
                .signal_semaphore_infos(&signal)];
            dev.queue_submit2(ctx.queue, &submit, vk::Fence::null())?;
            let done = recorded.wait_timeline(sem, 1)?;
            ensure!(
                done.timings.len() == 1 && done.timings[0].name == "compose in the host's buffer",
                "{:?}",
                done.timings
            );
            dev.destroy_semaphore(sem, None);
            dev.destroy_command_pool(pool, None);
        }
        let got: Vec<f32> = ctx.readback(&mut out, 0, n)?;
        for (i, &g) in got.iter().enumerate() {
            ensure!(g == (i as f32).min(20.0), "texel {i}: {g}");
        }
        // Our own frames refuse to be finished, the host's to be submitted.
        ensure!(Frame::begin(ctx)?.finish().is_err());
        Ok(())
    });
}

/// A render pass clears an image, the frame hands it over in the layout a later user asks
/// for, and that layout is where the next frame starts from.
#[test]
fn images_are_transitioned_and_handed_over_in_the_layout_asked_for() {
    gpu_test(
        "images_are_transitioned_and_handed_over_in_the_layout_asked_for",
        |ctx| {
            let format = vk::Format::R32_UINT;
            let img =
                vastworld::gpu::Image::new_2d(ctx, "target", format, 8, 4, vk::ImageUsageFlags::COLOR_ATTACHMENT)?;
            ensure!(img.layout_before_frame() == vk::ImageLayout::UNDEFINED);
            let src = vk::ImageLayout::TRANSFER_SRC_OPTIMAL;
            Frame::run(ctx, |f| {
                let pass = vastworld::gpu::RenderPass::new(img.extent)
                    .named("clear")
                    .color(&img, vk::ClearColorValue { uint32: [7; 4] });
                f.render(pass)?;
                f.hand_over_image(img.raw, img.aspect, 1, src, vastworld::gpu::Scope::TRANSFER_READ);
                Ok(())
            })?;
            ensure!(img.layout_before_frame() == src, "{:?}", img.layout_before_frame());
            let texels: Vec<u32> = ctx.read_image(&img, src, vastworld::gpu::Scope::TRANSFER_READ)?;
            ensure!(texels.len() == 32 && texels.iter().all(|&t| t == 7), "{texels:?}");
            // The next frame starts from that layout: rendering again transitions from it.
            Frame::run(ctx, |f| {
                let pass =
                    vastworld::gpu::RenderPass::new(img.extent).color(&img, vk::ClearColorValue { uint32: [9; 4] });
                f.render(pass)
            })?;
            let color = vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL;
            ensure!(img.layout_before_frame() == color);
            let texels: Vec<u32> = ctx.read_image(&img, color, vastworld::gpu::Scope::COLOR_WRITE)?;
            ensure!(texels.iter().all(|&t| t == 9), "{texels:?}");
            Ok(())
        },
    );
}

/// No pass records raw Vulkan: no `unsafe`, no `cmd_*` call and no hand-placed barrier in
/// src/passes (the recorder in src/gpu does all of it), and no keep-alive type of its own.
#[test]
fn passes_record_only_through_the_frame_recorder() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src/passes");
    let mut files = Vec::new();
    let mut dirs = vec![root];
    while let Some(d) = dirs.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                dirs.push(p);
            } else if p.extension().is_some_and(|x| x == "rs") {
                files.push(p);
            }
        }
    }
    assert!(files.len() > 40, "{} files", files.len());
    let forbidden = [
        "unsafe",
        "cmd_",
        "barrier(",
        "Barriers::",
        "one_shot(",
        "DescriptorSet::new",
        "KeepAlive",
        "struct Recorded",
        "begin_rendering",
    ];
    let mut found = Vec::new();
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        for (n, line) in text.lines().enumerate() {
            let code = line.split("//").next().unwrap_or("");
            for word in forbidden {
                if code.contains(word) {
                    found.push(format!("{}:{}: `{word}`: {}", f.display(), n + 1, line.trim()));
                }
            }
        }
    }
    assert!(found.is_empty(), "raw Vulkan in src/passes:\n{}", found.join("\n"));
}
