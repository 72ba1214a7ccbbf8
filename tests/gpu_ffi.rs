//! The C ABI (src/ffi, include/vastworld.h) called as a C host calls it: the same image as
//! the Rust API, a host engine's adopted device with frames recorded into the host's own
//! command buffers, and named errors for bad arguments. tests/ffi_header.rs checks the
//! header against the code; scripts/cpp-example builds and runs a C++ host.

mod common;

use std::ffi::{CStr, CString};
use std::path::{Path, PathBuf};
use std::ptr::{null, null_mut};

use ash::vk;
use glam::Vec3;
use vastworld::camera::Camera;
use vastworld::dag::encode::EncodeOptions;
use vastworld::dag::format::{self, FileEncoding};
use vastworld::ffi::*;
use vastworld::gpu::testing::{allow_no_gpu, gpu_test};
use vastworld::passes::dag_raycast::{AttrLayout, DagRaycastPass, GpuDag, TraceOptions};
use vastworld::voxel::{GridTransform, VoxSource};

/// monument.vox built and saved compressed (all geometry options, palettes).
fn scene_file(dir: &Path) -> (PathBuf, vastworld::dag::Dag) {
    let p = common::data("vox/monument.vox");
    let vastworld::scene::SceneData::Voxels(v) = vastworld::scene::load(&p).unwrap().data else {
        panic!("not voxels")
    };
    let src = VoxSource::new(&v, None).unwrap();
    let l = vastworld::voxel::LeafSource::levels(&src);
    let dag = vastworld::dag::build::build(&src, GridTransform::identity(l), &Default::default()).unwrap();
    let path = dir.join("monument.vwdag");
    let enc = FileEncoding {
        geometry: Some(EncodeOptions::all()),
        palette: true,
    };
    format::save_encoded(&dag, &path, enc).unwrap();
    (path, dag)
}

fn last_error() -> String {
    unsafe { CStr::from_ptr(vw_last_error()) }
        .to_string_lossy()
        .into_owned()
}

fn device() -> CString {
    CString::new(std::env::var("VASTWORLD_DEVICE").unwrap_or_else(|_| "auto".into())).unwrap()
}

/// The description of a context on the test device (`dev` from [`device`]).
fn context_desc(dev: &CString, validation: u32) -> VwContextDesc {
    VwContextDesc {
        struct_size: size_of::<VwContextDesc>() as u32,
        device: dev.as_ptr(),
        validation,
        force_staging: 0,
        frames_in_flight: 0,
    }
}

/// A validated context of the library's own, or None (skipped loudly) without a device
/// when VASTWORLD_ALLOW_NO_GPU=1.
fn context(name: &str) -> Option<*mut VwContext> {
    let dev = device();
    let desc = context_desc(&dev, 1);
    let mut ctx = null_mut();
    let s = unsafe { vw_context_create(&desc, &mut ctx) };
    if s != VwStatus::Ok {
        let e = last_error();
        assert!(allow_no_gpu(), "GPU test `{name}`: vw_context_create: {s:?}: {e}");
        eprintln!("!!!!! SKIPPED GPU TEST `{name}`: {e} (VASTWORLD_ALLOW_NO_GPU=1) !!!!!");
        return None;
    }
    Some(ctx)
}

fn load(ctx: *const VwContext, path: &Path) -> *mut VwScene {
    let p = CString::new(path.to_str().unwrap()).unwrap();
    let mut scene = null_mut();
    let s = unsafe { vw_scene_load(ctx, p.as_ptr(), &mut scene) };
    assert_eq!(s, VwStatus::Ok, "{}", last_error());
    scene
}

/// Grid space, as the Rust tests of the ray caster look at monument.
fn camera(w: u32, h: u32) -> VwCamera {
    VwCamera {
        struct_size: size_of::<VwCamera>() as u32,
        grid_space: 1,
        eye: [120.0, 100.0, 130.0],
        target: [40.0, 55.0, 40.0],
        up: [0.0, 1.0, 0.0],
        fovy_degrees: 50.0,
        width: w,
        height: h,
    }
}

fn empty_info(struct_size: u32) -> VwSceneInfo {
    VwSceneInfo {
        struct_size,
        levels: 0,
        voxels: 0,
        svo_nodes: 0,
        dag_nodes: 0,
        gpu_bytes: 0,
        grid_origin: [0.0; 3],
        grid_scale: 0.0,
    }
}

fn options() -> VwTraceOptions {
    let mut o = VwTraceOptions {
        struct_size: 0,
        lod_pixels: 0.0,
        light_dir: [0.0; 3],
        ambient: 0.0,
        background: [0.0; 3],
        shadows: 0,
        reflections: 0,
        gi_samples: 0,
    };
    unsafe { vw_trace_options_default(&mut o) };
    assert_eq!(o.struct_size as usize, size_of::<VwTraceOptions>());
    o.shadows = 1;
    o.gi_samples = 4;
    o
}

/// vw_render's image is the Rust API's, bit for bit; vw_scene_info reports the file's DAG.
#[test]
fn gpu_ffi_renders_what_the_rust_api_renders() {
    let dir = tempfile::tempdir().unwrap();
    let (path, dag) = scene_file(dir.path());
    let (w, h) = (64u32, 48u32);
    // The Rust API, validated, on the same device.
    let Some(want) = gpu_test("gpu_ffi_renders_what_the_rust_api_renders (Rust API)", |ctx| {
        let (dag, enc, compressed) =
            format::from_bytes_compressed(&std::fs::read(&path)?).map_err(anyhow::Error::msg)?;
        let gdag = GpuDag::upload_with(ctx, &dag, enc.geometry.unwrap(), AttrLayout::Palette, &compressed)?;
        let cam = Camera::look_at(
            Vec3::new(120.0, 100.0, 130.0),
            Vec3::new(40.0, 55.0, 40.0),
            Vec3::Y,
            50.0,
            w,
            h,
        )?;
        let opts = TraceOptions {
            shadows: true,
            gi_samples: 4,
            ..Default::default()
        };
        Ok(DagRaycastPass::new(ctx)?.render(ctx, &gdag, &cam, &opts)?)
    }) else {
        return;
    };
    let Some(ctx) = context("gpu_ffi_renders_what_the_rust_api_renders") else {
        return;
    };
    let name = unsafe { CStr::from_ptr(vw_context_device_name(ctx)) }
        .to_string_lossy()
        .into_owned();
    assert!(!name.is_empty());
    let scene = load(ctx, &path);
    let mut info = empty_info(size_of::<VwSceneInfo>() as u32);
    assert_eq!(
        unsafe { vw_scene_info(scene, &mut info) },
        VwStatus::Ok,
        "{}",
        last_error()
    );
    assert_eq!(
        (info.levels, info.voxels, info.svo_nodes, info.grid_scale),
        (dag.levels, dag.voxel_count(), dag.svo_node_count(), 1.0)
    );
    assert!(info.dag_nodes > 0 && info.dag_nodes < info.svo_nodes && info.gpu_bytes > 0);
    let n = (w * h) as usize;
    let (mut rgba, mut depth) = (vec![0u32; n], vec![0f32; n]);
    let (cam, opts) = (camera(w, h), options());
    let s = unsafe { vw_render(scene, &cam, &opts, rgba.as_mut_ptr(), depth.as_mut_ptr(), n) };
    assert_eq!(s, VwStatus::Ok, "{}", last_error());
    assert_eq!(last_error(), "");
    assert_eq!(rgba, want.color);
    let want_depth: Vec<f32> = want.hits.iter().map(|h| h.map_or(-1.0, |h| h.3)).collect();
    assert_eq!(depth, want_depth);
    let hits = depth.iter().filter(|&&d| d > 0.0).count();
    assert!(hits > n / 4 && hits < n, "{hits} of {n} pixels hit");
    // The context goes first: the scene keeps it alive and still renders.
    let messages = unsafe { vw_context_validation_messages(ctx) };
    unsafe { vw_context_destroy(ctx) };
    let mut again = vec![0u32; n];
    let s = unsafe { vw_render(scene, &cam, &opts, again.as_mut_ptr(), null_mut(), n) };
    assert_eq!(s, VwStatus::Ok, "{}", last_error());
    assert_eq!(again, rgba);
    unsafe { vw_scene_destroy(scene) };
    assert_eq!(messages, 0, "validation messages through the C ABI");
}

/// A host engine creates instance and device; vastworld adopts them, and a frame recorded
/// into the host's own command buffer, submitted and awaited by the host, reads back the
/// image vw_render gives. The host's objects outlive the library's.
#[test]
fn gpu_ffi_adopts_a_host_device_and_records_into_its_command_buffer() {
    let dir = tempfile::tempdir().unwrap();
    let (path, _) = scene_file(dir.path());
    let Some(common::Host {
        entry,
        instance,
        info,
        device: dev,
        queue,
        family,
    }) = common::host("gpu_ffi_adopts_a_host_device_and_records_into_its_command_buffer")
    else {
        return;
    };
    let mut optional = 0;
    for f in &info.optional {
        optional |= match f {
            vastworld::gpu::Feature::GeometryShader => VW_FEATURE_GEOMETRY_SHADER,
            vastworld::gpu::Feature::VertexPipelineStoresAndAtomics => VW_FEATURE_VERTEX_STORES_AND_ATOMICS,
            _ => 0,
        };
    }
    let desc = VwAdoptDesc {
        struct_size: size_of::<VwAdoptDesc>() as u32,
        get_instance_proc_addr: Some(entry.static_fn().get_instance_proc_addr),
        instance: instance.handle(),
        physical_device: info.raw,
        device: dev.handle(),
        queue_family: family,
        queue,
        attach_messenger: 1,
        optional_features: optional,
        force_staging: 1,
        frames_in_flight: 0,
    };
    let mut ctx = null_mut();
    let wrong_family = VwAdoptDesc {
        queue_family: 99,
        ..desc
    };
    assert_eq!(
        unsafe { vw_context_adopt(&wrong_family, &mut ctx) },
        VwStatus::InvalidArgument
    );
    assert!(last_error().contains("queue family 99"), "{}", last_error());
    assert!(ctx.is_null());
    assert_eq!(
        unsafe { vw_context_adopt(&desc, &mut ctx) },
        VwStatus::Ok,
        "{}",
        last_error()
    );
    let scene = load(ctx, &path);
    let (w, h) = (48u32, 40u32);
    let n = (w * h) as usize;
    let (cam, opts) = (camera(w, h), options());
    let (mut want, mut want_depth) = (vec![0u32; n], vec![0f32; n]);
    let s = unsafe { vw_render(scene, &cam, &opts, want.as_mut_ptr(), want_depth.as_mut_ptr(), n) };
    assert_eq!(s, VwStatus::Ok, "{}", last_error());

    let mut frame = null_mut();
    assert_eq!(
        unsafe { vw_frame_create(scene, &cam, &opts, &mut frame) },
        VwStatus::Ok,
        "{}",
        last_error()
    );
    let (mut rgba, mut depth) = (vec![0u32; n], vec![0f32; n]);
    assert_eq!(
        unsafe { vw_frame_read(frame, rgba.as_mut_ptr(), null_mut(), n) },
        VwStatus::InvalidArgument
    );
    assert!(last_error().contains("not been recorded"), "{}", last_error());
    let (mut buffer, mut size) = (vk::Buffer::null(), 0u64);
    assert_eq!(unsafe { vw_frame_output(frame, &mut buffer, &mut size) }, VwStatus::Ok);
    assert!(buffer != vk::Buffer::null() && size == 32 * n as u64);
    // The host's command buffer, submission and fence.
    unsafe {
        let pool = dev
            .create_command_pool(&vk::CommandPoolCreateInfo::default().queue_family_index(family), None)
            .unwrap();
        let cmd = dev
            .allocate_command_buffers(
                &vk::CommandBufferAllocateInfo::default()
                    .command_pool(pool)
                    .command_buffer_count(1),
            )
            .unwrap()[0];
        dev.begin_command_buffer(cmd, &vk::CommandBufferBeginInfo::default())
            .unwrap();
        assert_eq!(vw_frame_record(frame, cmd), VwStatus::Ok, "{}", last_error());
        assert_eq!(vw_frame_record(frame, cmd), VwStatus::InvalidArgument);
        assert!(last_error().contains("has not completed"), "{}", last_error());
        // Recorded, not yet submitted: an error, not a wait for timestamps never written.
        assert_eq!(
            vw_frame_read(frame, rgba.as_mut_ptr(), null_mut(), n),
            VwStatus::InvalidArgument
        );
        assert!(last_error().contains("not been submitted"), "{}", last_error());
        dev.end_command_buffer(cmd).unwrap();
        let fence = dev.create_fence(&vk::FenceCreateInfo::default(), None).unwrap();
        let cmds = [cmd];
        dev.queue_submit(queue, &[vk::SubmitInfo::default().command_buffers(&cmds)], fence)
            .unwrap();
        dev.wait_for_fences(&[fence], true, u64::MAX).unwrap();
        assert_eq!(
            vw_frame_read(frame, rgba.as_mut_ptr(), depth.as_mut_ptr(), n),
            VwStatus::Ok,
            "{}",
            last_error()
        );
        vw_frame_destroy(frame);
        dev.destroy_fence(fence, None);
        dev.destroy_command_pool(pool, None);
    }
    assert_eq!(rgba, want);
    assert_eq!(depth, want_depth);
    assert!(want.iter().any(|&c| c & 0xff_ffff != 0), "something is lit");
    unsafe { vw_scene_destroy(scene) };
    let messages = unsafe { vw_context_validation_messages(ctx) };
    unsafe { vw_context_destroy(ctx) };
    assert_eq!(messages, 0, "validation messages on the adopted device");
    // The host's device is intact: the library destroyed none of it.
    unsafe {
        dev.device_wait_idle().expect("host device still valid");
        dev.destroy_device(None);
        instance.destroy_instance(None);
    }
}

/// Bad arguments are named errors, never a crash; NULL handles are ignored by destroy.
#[test]
fn gpu_ffi_bad_input_is_an_error_not_a_crash() {
    assert_eq!(vw_abi_version(), 2);
    let v = unsafe { CStr::from_ptr(vw_version()) }.to_str().unwrap();
    assert_eq!(v, env!("CARGO_PKG_VERSION"));
    unsafe {
        vw_context_destroy(null_mut());
        vw_scene_destroy(null_mut());
        vw_frame_destroy(null_mut());
        vw_trace_options_default(null_mut());
    }
    let mut ctx = null_mut();
    let expect = |s: VwStatus, status: VwStatus, words: &str| {
        assert_eq!(s, status, "{}", last_error());
        assert!(last_error().contains(words), "`{}` lacks `{words}`", last_error());
    };
    expect(
        unsafe { vw_context_create(null(), &mut ctx) },
        VwStatus::InvalidArgument,
        "VwContextDesc is NULL",
    );
    let bad = VwContextDesc {
        struct_size: 8,
        device: null(),
        validation: 0,
        force_staging: 0,
        frames_in_flight: 0,
    };
    expect(
        unsafe { vw_context_create(&bad, &mut ctx) },
        VwStatus::InvalidArgument,
        "struct_size 8",
    );
    let many = VwContextDesc {
        frames_in_flight: 65,
        ..context_desc(&device(), 0)
    };
    expect(
        unsafe { vw_context_create(&many, &mut ctx) },
        VwStatus::InvalidArgument,
        "frames_in_flight 65",
    );
    let adopt = VwAdoptDesc {
        struct_size: size_of::<VwAdoptDesc>() as u32,
        get_instance_proc_addr: None,
        instance: vk::Instance::null(),
        physical_device: vk::PhysicalDevice::null(),
        device: vk::Device::null(),
        queue_family: 0,
        queue: vk::Queue::null(),
        attach_messenger: 0,
        optional_features: 0,
        force_staging: 0,
        frames_in_flight: 0,
    };
    expect(
        unsafe { vw_context_adopt(&adopt, &mut ctx) },
        VwStatus::InvalidArgument,
        "must all be set",
    );
    let p = c"x.vwdag";
    expect(
        unsafe { vw_scene_load(null(), p.as_ptr(), &mut null_mut()) },
        VwStatus::InvalidArgument,
        "context is NULL",
    );

    let Some(ctx) = context("gpu_ffi_bad_input_is_an_error_not_a_crash") else {
        return;
    };
    let dev = device();
    let good = context_desc(&dev, 0);
    expect(
        unsafe { vw_context_create(&good, null_mut()) },
        VwStatus::InvalidArgument,
        "output handle",
    );
    // A device name that names no device: the caller's argument, not a GPU failure.
    let nowhere = CString::new("no such device anywhere").unwrap();
    let mut other = null_mut();
    expect(
        unsafe { vw_context_create(&context_desc(&nowhere, 0), &mut other) },
        VwStatus::InvalidArgument,
        "no such device anywhere",
    );
    assert!(other.is_null());
    let dir = tempfile::tempdir().unwrap();
    let mut scene = null_mut();
    expect(
        unsafe { vw_scene_load(ctx, null(), &mut scene) },
        VwStatus::InvalidArgument,
        "path is NULL",
    );
    expect(
        unsafe { vw_scene_load(ctx, c"/nonexistent/x.vwdag".as_ptr(), &mut scene) },
        VwStatus::Io,
        "/nonexistent/x.vwdag",
    );
    let junk = dir.path().join("junk.vwdag");
    std::fs::write(&junk, b"VWDAG\0\0\0 not really").unwrap();
    let junk_c = CString::new(junk.to_str().unwrap()).unwrap();
    expect(
        unsafe { vw_scene_load(ctx, junk_c.as_ptr(), &mut scene) },
        VwStatus::Format,
        "junk.vwdag",
    );
    assert!(scene.is_null(), "no handle from a failed load");

    let (path, _) = scene_file(dir.path());
    let scene = load(ctx, &path);
    let (w, h) = (16u32, 8u32);
    let n = (w * h) as usize;
    let mut rgba = vec![0u32; n];
    let render = |cam: &VwCamera, opts: &VwTraceOptions, rgba: *mut u32, pixels: usize| unsafe {
        vw_render(scene, cam, opts, rgba, null_mut(), pixels)
    };
    let (cam, opts) = (camera(w, h), options());
    let mut c = camera(w, h);
    c.eye[1] = f32::NAN;
    expect(
        render(&c, &opts, rgba.as_mut_ptr(), n),
        VwStatus::InvalidArgument,
        "VwCamera",
    );
    let mut c = camera(w, h);
    c.width = 0;
    expect(
        render(&c, &opts, rgba.as_mut_ptr(), 0),
        VwStatus::InvalidArgument,
        "VwCamera",
    );
    let mut c = camera(w, h);
    c.target = c.eye;
    expect(
        render(&c, &opts, rgba.as_mut_ptr(), n),
        VwStatus::InvalidArgument,
        "VwCamera",
    );
    let mut c = camera(w, h);
    c.struct_size += 4;
    expect(
        render(&c, &opts, rgba.as_mut_ptr(), n),
        VwStatus::InvalidArgument,
        "header and library differ",
    );
    expect(
        render(&cam, &opts, rgba.as_mut_ptr(), n - 1),
        VwStatus::InvalidArgument,
        "127 pixels",
    );
    expect(
        render(&cam, &opts, null_mut(), n),
        VwStatus::InvalidArgument,
        "rgba is NULL",
    );
    let mut o = options();
    o.gi_samples = 5000;
    expect(
        render(&cam, &o, rgba.as_mut_ptr(), n),
        VwStatus::InvalidArgument,
        "gi_samples 5000",
    );
    let mut o = options();
    o.light_dir = [0.0; 3];
    expect(
        render(&cam, &o, rgba.as_mut_ptr(), n),
        VwStatus::InvalidArgument,
        "light_dir",
    );
    let mut o = options();
    o.lod_pixels = f32::INFINITY;
    expect(
        render(&cam, &o, rgba.as_mut_ptr(), n),
        VwStatus::InvalidArgument,
        "lod_pixels",
    );
    assert_eq!(
        render(&cam, &opts, rgba.as_mut_ptr(), n),
        VwStatus::Ok,
        "{}",
        last_error()
    );
    assert_eq!(last_error(), "", "a success clears the last error");

    let mut frame = null_mut();
    expect(
        unsafe { vw_frame_create(scene, &cam, &opts, null_mut()) },
        VwStatus::InvalidArgument,
        "output handle",
    );
    assert_eq!(unsafe { vw_frame_create(scene, &cam, &opts, &mut frame) }, VwStatus::Ok);
    expect(
        unsafe { vw_frame_record(frame, vk::CommandBuffer::null()) },
        VwStatus::InvalidArgument,
        "VK_NULL_HANDLE",
    );
    expect(
        unsafe { vw_frame_record(null_mut(), vk::CommandBuffer::null()) },
        VwStatus::InvalidArgument,
        "frame is NULL",
    );
    expect(
        unsafe { vw_frame_output(frame, null_mut(), null_mut()) },
        VwStatus::InvalidArgument,
        "NULL",
    );
    unsafe { vw_frame_destroy(frame) };
    let mut info = empty_info(4);
    expect(
        unsafe { vw_scene_info(scene, &mut info) },
        VwStatus::InvalidArgument,
        "VwSceneInfo: struct_size 4",
    );
    expect(
        unsafe { vw_scene_info(null(), &mut info) },
        VwStatus::InvalidArgument,
        "scene is NULL",
    );
    unsafe { vw_scene_destroy(scene) };
    let messages = unsafe { vw_context_validation_messages(ctx) };
    unsafe { vw_context_destroy(ctx) };
    assert_eq!(messages, 0);
}

/// The adoption of a test host's device: its messenger counted, no optional features,
/// the default frames in flight.
fn adopt_desc(h: &common::Host) -> VwAdoptDesc {
    VwAdoptDesc {
        struct_size: size_of::<VwAdoptDesc>() as u32,
        get_instance_proc_addr: Some(h.entry.static_fn().get_instance_proc_addr),
        instance: h.instance.handle(),
        physical_device: h.info.raw,
        device: h.device.handle(),
        queue_family: h.family,
        queue: h.queue,
        attach_messenger: 1,
        optional_features: 0,
        force_staging: 0,
        frames_in_flight: 0,
    }
}

/// A host's image with its own memory (device-local where it can).
struct HostImg {
    image: vk::Image,
    memory: vk::DeviceMemory,
}

fn host_image(h: &common::Host, format: vk::Format, w: u32, h_: u32, usage: vk::ImageUsageFlags) -> HostImg {
    let dev = &h.device;
    let info = vk::ImageCreateInfo::default()
        .image_type(vk::ImageType::TYPE_2D)
        .format(format)
        .extent(vk::Extent3D {
            width: w,
            height: h_,
            depth: 1,
        })
        .mip_levels(1)
        .array_layers(1)
        .samples(vk::SampleCountFlags::TYPE_1)
        .tiling(vk::ImageTiling::OPTIMAL)
        .usage(usage);
    unsafe {
        let image = dev.create_image(&info, None).unwrap();
        let req = dev.get_image_memory_requirements(image);
        let memory = dev
            .allocate_memory(
                &vk::MemoryAllocateInfo::default()
                    .allocation_size(req.size)
                    .memory_type_index(req.memory_type_bits.trailing_zeros()),
                None,
            )
            .unwrap();
        dev.bind_image_memory(image, memory, 0).unwrap();
        HostImg { image, memory }
    }
}

/// A host-visible buffer the host reads its images back through.
fn host_buffer(h: &common::Host, bytes: u64) -> (vk::Buffer, vk::DeviceMemory) {
    let dev = &h.device;
    unsafe {
        let buffer = dev
            .create_buffer(
                &vk::BufferCreateInfo::default()
                    .size(bytes)
                    .usage(vk::BufferUsageFlags::TRANSFER_DST),
                None,
            )
            .unwrap();
        let req = dev.get_buffer_memory_requirements(buffer);
        let props = h.instance.get_physical_device_memory_properties(h.info.raw);
        let want = vk::MemoryPropertyFlags::HOST_VISIBLE | vk::MemoryPropertyFlags::HOST_COHERENT;
        let index = (0..props.memory_type_count)
            .find(|&i| {
                req.memory_type_bits & (1 << i) != 0 && props.memory_types[i as usize].property_flags.contains(want)
            })
            .expect("host-visible memory");
        let memory = dev
            .allocate_memory(
                &vk::MemoryAllocateInfo::default()
                    .allocation_size(req.size)
                    .memory_type_index(index),
                None,
            )
            .unwrap();
        dev.bind_buffer_memory(buffer, memory, 0).unwrap();
        (buffer, memory)
    }
}

/// Records the host's copies of its color and depth images (TRANSFER_SRC_OPTIMAL, w × h)
/// into `readback`, color first, then makes them visible to the host.
fn record_readback(
    dev: &ash::Device,
    cmd: vk::CommandBuffer,
    (color, depth): (vk::Image, vk::Image),
    readback: vk::Buffer,
    (w, h): (u32, u32),
) {
    let layers = |aspect| vk::ImageSubresourceLayers::default().aspect_mask(aspect).layer_count(1);
    let extent = vk::Extent3D {
        width: w,
        height: h,
        depth: 1,
    };
    let n = w as u64 * h as u64;
    for (img, aspect, offset) in [
        (color, vk::ImageAspectFlags::COLOR, 0),
        (depth, vk::ImageAspectFlags::DEPTH, 4 * n),
    ] {
        let region = vk::BufferImageCopy::default()
            .buffer_offset(offset)
            .image_subresource(layers(aspect))
            .image_extent(extent);
        unsafe { dev.cmd_copy_image_to_buffer(cmd, img, vk::ImageLayout::TRANSFER_SRC_OPTIMAL, readback, &[region]) };
    }
    let to_host = vk::MemoryBarrier2::default()
        .src_stage_mask(vk::PipelineStageFlags2::COPY)
        .src_access_mask(vk::AccessFlags2::TRANSFER_WRITE)
        .dst_stage_mask(vk::PipelineStageFlags2::HOST)
        .dst_access_mask(vk::AccessFlags2::HOST_READ);
    unsafe { dev.cmd_pipeline_barrier2(cmd, &vk::DependencyInfo::default().memory_barriers(&[to_host])) };
}

/// The grid-space camera of [`camera`] as a host holds it: glam's look-at and a Vulkan
/// perspective (y flipped) with planes `near`..`far`.
fn matrices(w: u32, h: u32, near: f32, far: f32) -> VwMatrixCamera {
    let c = camera(w, h);
    let view = glam::Mat4::look_at_rh(Vec3::from(c.eye), Vec3::from(c.target), Vec3::from(c.up));
    let mut proj = glam::Mat4::perspective_rh(c.fovy_degrees.to_radians(), w as f32 / h as f32, near, far);
    proj.y_axis.y = -proj.y_axis.y;
    VwMatrixCamera {
        struct_size: size_of::<VwMatrixCamera>() as u32,
        grid_space: 1,
        view: view.to_cols_array(),
        proj: proj.to_cols_array(),
        width: w,
        height: h,
    }
}

/// A frame from the host's matrices recorded into the host's own color and depth images on
/// its adopted device (validation with synchronization validation), completion reported by
/// the host's timeline semaphore: the images hold what the Rust API computes (camera from
/// the same matrices, ray caster, resolve reference), bit for bit. Misuse of a frame in
/// flight and wrong images are named errors.
#[test]
fn gpu_ffi_records_into_the_hosts_images() {
    use vastworld::passes::dag_raycast::resolve::{ResolvePush, reference};
    let dir = tempfile::tempdir().unwrap();
    let (path, dag) = scene_file(dir.path());
    let Some(host) = common::host("gpu_ffi_records_into_the_hosts_images") else {
        return;
    };
    let dev = host.device.clone();
    let desc = VwAdoptDesc {
        frames_in_flight: 1,
        ..adopt_desc(&host)
    };
    let mut ctx = null_mut();
    assert_eq!(
        unsafe { vw_context_adopt(&desc, &mut ctx) },
        VwStatus::Ok,
        "{}",
        last_error()
    );
    let scene = load(ctx, &path);
    let (w, h) = (48u32, 40u32);
    let n = (w * h) as usize;
    let (near, far) = (2.0f32, 400.0f32);
    let m = matrices(w, h, near, far);
    let opts = options();

    // Wrong matrices are refused.
    let mut frame = null_mut();
    let mut bad = m;
    bad.view[5] = f32::NAN;
    assert_eq!(
        unsafe { vw_frame_create_from_matrices(scene, &bad, &opts, &mut frame) },
        VwStatus::InvalidArgument
    );
    assert!(last_error().contains("finite"), "{}", last_error());
    let mut bad = m;
    bad.view[0] *= 2.0;
    assert_eq!(
        unsafe { vw_frame_create_from_matrices(scene, &bad, &opts, &mut frame) },
        VwStatus::InvalidArgument
    );
    assert!(last_error().contains("rigid"), "{}", last_error());
    let mut bad = m;
    bad.proj[8] = 0.1; // off-center
    assert_eq!(
        unsafe { vw_frame_create_from_matrices(scene, &bad, &opts, &mut frame) },
        VwStatus::InvalidArgument
    );
    assert!(last_error().contains("symmetric"), "{}", last_error());
    let bad = VwMatrixCamera { width: 2 * w, ..m };
    assert_eq!(
        unsafe { vw_frame_create_from_matrices(scene, &bad, &opts, &mut frame) },
        VwStatus::InvalidArgument
    );
    assert!(last_error().contains("aspect"), "{}", last_error());
    let bad = VwMatrixCamera { struct_size: 8, ..m };
    assert_eq!(
        unsafe { vw_frame_create_from_matrices(scene, &bad, &opts, &mut frame) },
        VwStatus::InvalidArgument
    );
    assert!(last_error().contains("struct_size"), "{}", last_error());
    assert!(frame.is_null());
    assert_eq!(
        unsafe { vw_frame_create_from_matrices(scene, &m, &opts, &mut frame) },
        VwStatus::Ok,
        "{}",
        last_error()
    );

    let usage = vk::ImageUsageFlags::TRANSFER_DST | vk::ImageUsageFlags::TRANSFER_SRC;
    let color = host_image(
        &host,
        vk::Format::B8G8R8A8_UNORM,
        w,
        h,
        usage | vk::ImageUsageFlags::COLOR_ATTACHMENT,
    );
    let depth = host_image(
        &host,
        vk::Format::D32_SFLOAT,
        w,
        h,
        usage | vk::ImageUsageFlags::DEPTH_STENCIL_ATTACHMENT,
    );
    let (readback, readback_mem) = host_buffer(&host, 8 * n as u64);
    let target = |image: vk::Image, format| VwImageTarget {
        struct_size: size_of::<VwImageTarget>() as u32,
        image,
        format,
        width: w,
        height: h,
        usage,
        layout: vk::ImageLayout::UNDEFINED,
        stage: vk::PipelineStageFlags2::NONE,
        access: vk::AccessFlags2::NONE,
        final_layout: vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
        final_stage: vk::PipelineStageFlags2::COPY,
        final_access: vk::AccessFlags2::TRANSFER_READ,
    };
    let (tc, td) = (
        target(color.image, vk::Format::B8G8R8A8_UNORM),
        target(depth.image, vk::Format::D32_SFLOAT),
    );
    let range = VwDepthRange {
        struct_size: size_of::<VwDepthRange>() as u32,
        near_plane: near,
        far_plane: far,
        reversed_z: 0,
    };
    unsafe {
        let pool = dev
            .create_command_pool(
                &vk::CommandPoolCreateInfo::default()
                    .queue_family_index(host.family)
                    .flags(vk::CommandPoolCreateFlags::RESET_COMMAND_BUFFER),
                None,
            )
            .unwrap();
        let cmd = dev
            .allocate_command_buffers(
                &vk::CommandBufferAllocateInfo::default()
                    .command_pool(pool)
                    .command_buffer_count(1),
            )
            .unwrap()[0];
        dev.begin_command_buffer(cmd, &vk::CommandBufferBeginInfo::default())
            .unwrap();
        // Wrong images and arguments, each named, nothing recorded.
        let cases: [(VwImageTarget, *const VwImageTarget, *const VwDepthRange, &str); 7] = [
            (
                VwImageTarget {
                    format: vk::Format::R16G16B16A16_SFLOAT,
                    ..tc
                },
                null(),
                null(),
                "format",
            ),
            (
                VwImageTarget {
                    usage: vk::ImageUsageFlags::SAMPLED,
                    ..tc
                },
                null(),
                null(),
                "TRANSFER_DST",
            ),
            (
                VwImageTarget { width: w - 1, ..tc },
                null(),
                null(),
                "smaller than the camera",
            ),
            (
                VwImageTarget {
                    final_layout: vk::ImageLayout::from_raw(777),
                    ..tc
                },
                null(),
                null(),
                "final layout",
            ),
            (VwImageTarget { struct_size: 4, ..tc }, null(), null(), "struct_size"),
            (tc, &tc, null(), "depth image: format"),
            (tc, &td, &range, "projection sets the depth"),
        ];
        for (c, d, r, needle) in cases {
            assert_eq!(
                vw_frame_record_images(frame, cmd, &c, d, r),
                VwStatus::InvalidArgument,
                "{needle}"
            );
            assert!(last_error().contains(needle), "{needle}: {}", last_error());
        }
        assert_eq!(
            vw_frame_record_images(frame, cmd, null(), null(), null()),
            VwStatus::InvalidArgument
        );
        assert!(last_error().contains("NULL"), "{}", last_error());

        assert_eq!(
            vw_frame_record_images(frame, cmd, &tc, &td, null()),
            VwStatus::Ok,
            "{}",
            last_error()
        );
        // In flight: recording again is an error, not a wait.
        assert_eq!(
            vw_frame_record_images(frame, cmd, &tc, &td, null()),
            VwStatus::InvalidArgument
        );
        assert!(last_error().contains("has not completed"), "{}", last_error());
        // The context was made for one frame in flight: a second frame is refused until the
        // first is reported complete (its re-recording below succeeds).
        let mut second = null_mut();
        assert_eq!(
            vw_frame_create_from_matrices(scene, &m, &opts, &mut second),
            VwStatus::Ok,
            "{}",
            last_error()
        );
        assert_eq!(
            vw_frame_record_images(second, cmd, &tc, &td, null()),
            VwStatus::InvalidArgument
        );
        assert!(last_error().contains("1 frame(s) in flight"), "{}", last_error());
        vw_frame_destroy(second);
        // The host's own copies of its images, after the frame handed them over.
        record_readback(&dev, cmd, (color.image, depth.image), readback, (w, h));
        dev.end_command_buffer(cmd).unwrap();
        let mut tl = vk::SemaphoreTypeCreateInfo::default().semaphore_type(vk::SemaphoreType::TIMELINE);
        let sem = dev
            .create_semaphore(&vk::SemaphoreCreateInfo::default().push_next(&mut tl), None)
            .unwrap();
        assert_eq!(vw_frame_completed_timeline(frame, sem, 1), VwStatus::InvalidArgument);
        assert!(last_error().contains("timeline is at 0"), "{}", last_error());
        let signal = [vk::SemaphoreSubmitInfo::default()
            .semaphore(sem)
            .value(1)
            .stage_mask(vk::PipelineStageFlags2::ALL_COMMANDS)];
        let cmds = [vk::CommandBufferSubmitInfo::default().command_buffer(cmd)];
        let submit = vk::SubmitInfo2::default()
            .command_buffer_infos(&cmds)
            .signal_semaphore_infos(&signal);
        dev.queue_submit2(host.queue, &[submit], vk::Fence::null()).unwrap();
        let sems = [sem];
        let values = [1u64];
        dev.wait_semaphores(
            &vk::SemaphoreWaitInfo::default().semaphores(&sems).values(&values),
            u64::MAX,
        )
        .unwrap();
        assert_eq!(
            vw_frame_completed_timeline(frame, sem, 1),
            VwStatus::Ok,
            "{}",
            last_error()
        );
        assert_eq!(vw_frame_completed(frame), VwStatus::InvalidArgument);
        assert!(last_error().contains("already completed"), "{}", last_error());
        let p = dev
            .map_memory(readback_mem, 0, 8 * n as u64, vk::MemoryMapFlags::empty())
            .unwrap();
        let words = std::slice::from_raw_parts(p as *const u32, 2 * n).to_vec();
        dev.unmap_memory(readback_mem);
        let (got_c, got_d) = (&words[..n], &words[n..]);

        // The Rust API, on a context of its own: the camera from the same matrices.
        let o = TraceOptions {
            shadows: true,
            gi_samples: 4,
            ..Default::default()
        };
        let (cam, conv) = vastworld::ffi::camera_from_matrices(&m, |v| v).unwrap();
        gpu_test("gpu_ffi_records_into_the_hosts_images (Rust API)", |rctx| {
            let pass = DagRaycastPass::new(rctx)?;
            let gdag = GpuDag::upload(rctx, &dag, EncodeOptions::all(), AttrLayout::Palette)?;
            let img = pass.render(rctx, &gdag, &cam, &o)?;
            let words: Vec<u32> = img
                .color
                .iter()
                .zip(&img.hits)
                .flat_map(|(&c, hit)| match hit {
                    Some((v, l, i, t)) => [c, v[0], v[1], v[2], *l, *i as u32, (*i >> 32) as u32, t.to_bits()],
                    None => [c, 0, 0, 0, u32::MAX, 0, 0, 0],
                })
                .collect();
            let (want_c, want_d) = reference(&words, &ResolvePush::new(&cam, 1.0, &conv, true));
            assert_eq!(got_c, &want_c[..], "color");
            let want_d: Vec<u32> = want_d.iter().map(|d| d.to_bits()).collect();
            assert_eq!(got_d, &want_d[..], "depth");
            assert!(want_d.iter().any(|&d| d != 1f32.to_bits()), "something is hit");
            Ok(())
        });
        // The matrices' camera is the eye/target one.
        let eye_target = Camera::look_at(
            Vec3::from(camera(w, h).eye),
            Vec3::from(camera(w, h).target),
            Vec3::Y,
            camera(w, h).fovy_degrees,
            w,
            h,
        )
        .unwrap();
        assert!((cam.eye - eye_target.eye).length() < 1e-3 && (cam.forward - eye_target.forward).length() < 1e-5);
        assert!(
            (cam.up - eye_target.up).length() < 1e-5,
            "Vulkan's flipped y is the image's up"
        );

        // Completed: it may be recorded again (color only).
        dev.reset_command_buffer(cmd, vk::CommandBufferResetFlags::empty())
            .unwrap();
        dev.begin_command_buffer(cmd, &vk::CommandBufferBeginInfo::default())
            .unwrap();
        let again = VwImageTarget {
            layout: vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
            stage: vk::PipelineStageFlags2::COPY,
            access: vk::AccessFlags2::TRANSFER_READ,
            ..tc
        };
        assert_eq!(
            vw_frame_record_images(frame, cmd, &again, null(), null()),
            VwStatus::Ok,
            "{}",
            last_error()
        );
        dev.end_command_buffer(cmd).unwrap();
        let fence = dev.create_fence(&vk::FenceCreateInfo::default(), None).unwrap();
        dev.queue_submit2(
            host.queue,
            &[vk::SubmitInfo2::default().command_buffer_infos(&cmds)],
            fence,
        )
        .unwrap();
        dev.wait_for_fences(&[fence], true, u64::MAX).unwrap();
        assert_eq!(vw_frame_completed(frame), VwStatus::Ok, "{}", last_error());
        vw_frame_destroy(frame);
        dev.destroy_fence(fence, None);
        dev.destroy_semaphore(sem, None);
        dev.destroy_command_pool(pool, None);
        for i in [&color, &depth] {
            dev.destroy_image(i.image, None);
            dev.free_memory(i.memory, None);
        }
        dev.destroy_buffer(readback, None);
        dev.free_memory(readback_mem, None);
    }
    unsafe { vw_scene_destroy(scene) };
    let messages = unsafe { vw_context_validation_messages(ctx) };
    unsafe { vw_context_destroy(ctx) };
    assert_eq!(messages, 0, "validation messages on the adopted device");
    unsafe {
        dev.device_wait_idle().expect("host device still valid");
        dev.destroy_device(None);
        host.instance.destroy_instance(None);
    }
}

/// vw_views_render's fused maps are the Rust API's, bit for bit, for MegaViews, ManyLoDs
/// and brute force; world-space views get world-unit depths; bad views are named errors.
#[test]
fn gpu_ffi_views_render_what_the_rust_api_renders() {
    use vastworld::passes::megaviews::View;
    use vastworld::passes::megaviews::gpu_traverse::{
        GpuOptions, GpuScene, GpuSceneDag, GpuViews, MegaViewsGpu, Method,
    };
    use vastworld::passes::megaviews::gpu_view_tree::GpuViewTreeBuilder;
    let dir = tempfile::tempdir().unwrap();
    let (path, dag) = scene_file(dir.path());
    let Some(ctx) = context("gpu_ffi_views_render_what_the_rust_api_renders") else {
        return;
    };
    let scene = load(ctx, &path);
    let size = (1u32 << dag.levels) as f32;
    let n = 12usize;
    let positions: Vec<f32> = (0..n)
        .flat_map(|k| {
            [
                size * (0.1 + 0.07 * k as f32),
                size * 0.8,
                size * (0.15 + 0.06 * k as f32),
            ]
        })
        .collect();
    let directions: Vec<f32> = (0..n).flat_map(|_| [0.0f32, -1.0, 0.0]).collect();
    let r = 16u32;
    let floats = n * 2 * (r * r) as usize;
    let views = |dirs: bool| VwViews {
        struct_size: size_of::<VwViews>() as u32,
        grid_space: 1,
        count: n as u32,
        positions: positions.as_ptr(),
        directions: if dirs { directions.as_ptr() } else { null() },
        phi: null(),
    };
    let vo = |method| VwViewsOptions {
        struct_size: size_of::<VwViewsOptions>() as u32,
        method,
        resolution: r,
    };
    let mut got: Vec<Vec<f32>> = Vec::new();
    for (method, dirs) in [
        (VW_VIEWS_MEGAVIEWS, false),
        (VW_VIEWS_MANYLODS, false),
        (VW_VIEWS_BRUTE_FORCE, false),
        (VW_VIEWS_MEGAVIEWS, true),
    ] {
        let mut maps = vec![0f32; floats];
        let s = unsafe { vw_views_render(scene, &views(dirs), &vo(method), maps.as_mut_ptr(), floats) };
        assert_eq!(s, VwStatus::Ok, "{}", last_error());
        got.push(maps);
    }
    let seen = got[0].iter().filter(|d| d.is_finite()).count();
    assert!(
        seen > floats / 10 && seen < floats,
        "the maps see something: {seen} of {floats}"
    );
    // The same views in world space: world-unit depths (this scene's grid is the identity,
    // so they are the same numbers), through the world → grid transform.
    let mut world = vec![0f32; floats];
    let wv = VwViews {
        grid_space: 0,
        ..views(false)
    };
    assert_eq!(
        unsafe { vw_views_render(scene, &wv, &vo(VW_VIEWS_MEGAVIEWS), world.as_mut_ptr(), floats) },
        VwStatus::Ok,
        "{}",
        last_error()
    );
    let scale = dag.grid.scale as f32;
    assert!(world.iter().zip(&got[0]).all(|(w, g)| w.to_bits()
        == if g.is_finite() {
            (g / scale).to_bits()
        } else {
            g.to_bits()
        }));

    // Bad views and options.
    let mut maps = vec![0f32; floats];
    let mut bad_pos = positions.clone();
    bad_pos[4] = f32::NAN;
    let outside: Vec<f32> = positions.iter().map(|p| p + 2.0 * size).collect();
    let phi_bad = vec![0.0f32; n];
    let cases: Vec<(VwViews, VwViewsOptions, usize, &str)> = vec![
        (
            VwViews {
                count: 0,
                ..views(false)
            },
            vo(0),
            floats,
            "count is 0",
        ),
        (
            VwViews {
                positions: null(),
                ..views(false)
            },
            vo(0),
            floats,
            "positions is NULL",
        ),
        (
            VwViews {
                positions: bad_pos.as_ptr(),
                ..views(false)
            },
            vo(0),
            floats,
            "finite",
        ),
        (
            VwViews {
                positions: outside.as_ptr(),
                ..views(false)
            },
            vo(0),
            floats,
            "VwViews",
        ),
        (
            VwViews {
                phi: phi_bad.as_ptr(),
                ..views(true)
            },
            vo(0),
            floats,
            "phi[0]",
        ),
        (
            VwViews {
                struct_size: 3,
                ..views(false)
            },
            vo(0),
            floats,
            "struct_size",
        ),
        (views(false), vo(7), floats, "method 7"),
        (
            views(false),
            VwViewsOptions {
                resolution: 24,
                ..vo(0)
            },
            floats,
            "resolution 24",
        ),
        (views(false), vo(0), floats - 1, "need"),
    ];
    for (v, o, fl, needle) in cases {
        assert_eq!(
            unsafe { vw_views_render(scene, &v, &o, maps.as_mut_ptr(), fl) },
            VwStatus::InvalidArgument,
            "{needle}"
        );
        assert!(last_error().contains(needle), "{needle}: {}", last_error());
    }
    assert_eq!(
        unsafe { vw_views_render(scene, &views(false), &vo(0), null_mut(), floats) },
        VwStatus::InvalidArgument
    );
    unsafe { vw_scene_destroy(scene) };
    let messages = unsafe { vw_context_validation_messages(ctx) };
    unsafe { vw_context_destroy(ctx) };
    assert_eq!(messages, 0);

    // The Rust API.
    let list: Vec<View> = positions.chunks(3).map(|p| View::omni(Vec3::from_slice(p))).collect();
    let hemis: Vec<View> = positions
        .chunks(3)
        .map(|p| View {
            pos: Vec3::from_slice(p),
            dir: Vec3::NEG_Y,
            phi: std::f32::consts::FRAC_PI_2,
        })
        .collect();
    gpu_test("gpu_ffi_views_render_what_the_rust_api_renders (Rust API)", |rctx| {
        let pass = MegaViewsGpu::new(rctx)?;
        let builder = GpuViewTreeBuilder::new(rctx)?;
        let scene: GpuScene = GpuSceneDag::upload(rctx, &dag, EncodeOptions::all(), true)?.into();
        let opts = GpuOptions {
            res: r,
            ..Default::default()
        };
        for (i, (method, views)) in [
            (Method::MegaViews, &list),
            (Method::ManyLods, &list),
            (Method::BruteForce, &list),
            (Method::MegaViews, &hemis),
        ]
        .into_iter()
        .enumerate()
        {
            let gv = match method {
                Method::MegaViews => {
                    GpuViews::build(rctx, &builder, views, scene.levels()).map_err(|e| anyhow::anyhow!("{e}"))?
                }
                _ => GpuViews::flat(rctx, views)?,
            };
            let mut frame = match method {
                Method::BruteForce => pass.brute_force(rctx, &scene, &gv, &opts)?,
                m => pass.traverse_and_fuse(rctx, &scene, &gv, &opts, m)?,
            };
            let want = frame.read_fused(rctx)?;
            let same = want.iter().zip(&got[i]).all(|(a, b)| a.to_bits() == b.to_bits());
            assert!(same, "{} maps differ from the Rust API's", method.name());
        }
        Ok(())
    });
}

/// A city through the ABI: vw_city_render is `CityPass::render`, bit for bit, canonical and
/// plain; recorded into the host's own color and depth images (adopted device, validation
/// with synchronization validation) it is the Rust API's view with the host's depth planes;
/// images the city cannot write are named errors.
#[test]
fn gpu_ffi_city_views() {
    use vastworld::passes::city::frame::CityView;
    use vastworld::passes::city::gpu_view::{CityPass, GpuCity};
    let Some(host) = common::host("gpu_ffi_city_views") else {
        return;
    };
    let dev = host.device.clone();
    let desc = adopt_desc(&host);
    let mut ctx = null_mut();
    assert_eq!(
        unsafe { vw_context_adopt(&desc, &mut ctx) },
        VwStatus::Ok,
        "{}",
        last_error()
    );
    let json = common::data("city/delft.json");
    let p = CString::new(json.to_str().unwrap()).unwrap();
    let mut city = null_mut();
    assert_eq!(
        unsafe { vw_city_load(ctx, p.as_ptr(), &mut city) },
        VwStatus::Ok,
        "{}",
        last_error()
    );
    let missing = CString::new("/nonexistent/city.vwcity").unwrap();
    let mut none = null_mut();
    assert_eq!(
        unsafe { vw_city_load(ctx, missing.as_ptr(), &mut none) },
        VwStatus::Format
    );
    assert!(
        none.is_null() && last_error().contains("city.vwcity"),
        "{}",
        last_error()
    );
    let (w, h) = (64u32, 48u32);
    let n = (w * h) as usize;
    let cv = |canonical| VwCityView {
        struct_size: size_of::<VwCityView>() as u32,
        eye: [30.0, 90.0, 70.0],
        target: [0.0, 0.0, -10.0],
        up: [0.0, 1.0, 0.0],
        fovy_degrees: 60.0,
        width: w,
        height: h,
        canonical,
        canonical_angle: 0.3,
    };
    let mut got = [vec![0u32; n], vec![0u32; n]];
    for (c, g) in got.iter_mut().enumerate() {
        assert_eq!(
            unsafe { vw_city_render(city, &cv(c as u32), g.as_mut_ptr(), n) },
            VwStatus::Ok,
            "{}",
            last_error()
        );
    }
    let bad = VwCityView {
        canonical_angle: 2.0,
        ..cv(1)
    };
    assert_eq!(
        unsafe { vw_city_render(city, &bad, got[0].as_mut_ptr(), n) },
        VwStatus::InvalidArgument
    );
    assert!(last_error().contains("canonical angle"), "{}", last_error());
    assert_eq!(
        unsafe { vw_city_render(city, &cv(1), got[0].as_mut_ptr(), n - 1) },
        VwStatus::InvalidArgument
    );

    let usage = vk::ImageUsageFlags::TRANSFER_DST | vk::ImageUsageFlags::TRANSFER_SRC;
    let color = host_image(&host, vk::Format::R8G8B8A8_UNORM, w, h, usage);
    let depth = host_image(
        &host,
        vk::Format::D32_SFLOAT,
        w,
        h,
        usage | vk::ImageUsageFlags::DEPTH_STENCIL_ATTACHMENT,
    );
    let (readback, readback_mem) = host_buffer(&host, 8 * n as u64);
    let target = |image: vk::Image, format| VwImageTarget {
        struct_size: size_of::<VwImageTarget>() as u32,
        image,
        format,
        width: w,
        height: h,
        usage,
        layout: vk::ImageLayout::UNDEFINED,
        stage: vk::PipelineStageFlags2::NONE,
        access: vk::AccessFlags2::NONE,
        final_layout: vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
        final_stage: vk::PipelineStageFlags2::COPY,
        final_access: vk::AccessFlags2::TRANSFER_READ,
    };
    let (tc, td) = (
        target(color.image, vk::Format::R8G8B8A8_UNORM),
        target(depth.image, vk::Format::D32_SFLOAT),
    );
    let range = VwDepthRange {
        struct_size: size_of::<VwDepthRange>() as u32,
        near_plane: 1.0,
        far_plane: 500.0,
        reversed_z: 0,
    };
    let words = unsafe {
        let pool = dev
            .create_command_pool(
                &vk::CommandPoolCreateInfo::default().queue_family_index(host.family),
                None,
            )
            .unwrap();
        let cmd = dev
            .allocate_command_buffers(
                &vk::CommandBufferAllocateInfo::default()
                    .command_pool(pool)
                    .command_buffer_count(1),
            )
            .unwrap()[0];
        dev.begin_command_buffer(cmd, &vk::CommandBufferBeginInfo::default())
            .unwrap();
        let mut frame = null_mut();
        let reversed = VwDepthRange { reversed_z: 1, ..range };
        let cases: [(VwImageTarget, *const VwImageTarget, *const VwDepthRange, &str); 3] = [
            (
                VwImageTarget {
                    format: vk::Format::B8G8R8A8_UNORM,
                    ..tc
                },
                null(),
                null(),
                "R8G8B8A8",
            ),
            (tc, &td, null(), "VwDepthRange"),
            (tc, &td, &reversed, "reversed Z"),
        ];
        for (c, d, r, needle) in cases {
            assert_eq!(
                vw_city_record_images(city, &cv(1), cmd, &c, d, r, &mut frame),
                VwStatus::InvalidArgument,
                "{needle}"
            );
            assert!(
                last_error().contains(needle) && frame.is_null(),
                "{needle}: {}",
                last_error()
            );
        }
        assert_eq!(
            vw_city_record_images(city, &cv(1), cmd, &tc, &td, &range, &mut frame),
            VwStatus::Ok,
            "{}",
            last_error()
        );
        record_readback(&dev, cmd, (color.image, depth.image), readback, (w, h));
        dev.end_command_buffer(cmd).unwrap();
        let fence = dev.create_fence(&vk::FenceCreateInfo::default(), None).unwrap();
        let cmds = [vk::CommandBufferSubmitInfo::default().command_buffer(cmd)];
        dev.queue_submit2(
            host.queue,
            &[vk::SubmitInfo2::default().command_buffer_infos(&cmds)],
            fence,
        )
        .unwrap();
        dev.wait_for_fences(&[fence], true, u64::MAX).unwrap();
        vw_city_frame_destroy(frame);
        let m = dev
            .map_memory(readback_mem, 0, 8 * n as u64, vk::MemoryMapFlags::empty())
            .unwrap();
        let words = std::slice::from_raw_parts(m as *const u32, 2 * n).to_vec();
        dev.unmap_memory(readback_mem);
        dev.destroy_fence(fence, None);
        dev.destroy_command_pool(pool, None);
        for i in [&color, &depth] {
            dev.destroy_image(i.image, None);
            dev.free_memory(i.memory, None);
        }
        dev.destroy_buffer(readback, None);
        dev.free_memory(readback_mem, None);
        words
    };
    unsafe { vw_city_destroy(city) };
    let messages = unsafe { vw_context_validation_messages(ctx) };
    unsafe { vw_context_destroy(ctx) };
    assert_eq!(messages, 0, "validation messages on the adopted device");

    // The Rust API.
    let c = vastworld::city::prep::prepare(&json, &Default::default()).unwrap().0;
    let cam = Camera::look_at(
        Vec3::new(30.0, 90.0, 70.0),
        Vec3::new(0.0, 0.0, -10.0),
        Vec3::Y,
        60.0,
        w,
        h,
    )
    .unwrap();
    gpu_test("gpu_ffi_city_views (Rust API)", |rctx| {
        let pass = CityPass::new(rctx)?;
        let gc = GpuCity::upload(rctx, &c)?;
        let packed = |v: &[u8]| -> Vec<u32> {
            v.chunks_exact(4)
                .map(|p| u32::from_le_bytes([p[0], p[1], p[2], p[3]]))
                .collect()
        };
        for canonical in [false, true] {
            let mut v = CityView::new(cam, canonical);
            v.canonical_angle = 0.3;
            let img = pass.render(rctx, &gc, &v)?;
            assert_eq!(packed(&img.color), got[canonical as usize], "canonical {canonical}");
        }
        // With the host's planes: its color, and its depth read from the city pass.
        let mut v = CityView::new(cam, true);
        v.canonical_angle = 0.3;
        v.planes = Some((1.0, 500.0));
        let t = vastworld::passes::city::gpu_view::CityTargets::new(rctx, w, h)?;
        let mut f = vastworld::gpu::Frame::begin(rctx)?;
        pass.record(&mut f, &gc, &v, &t)?;
        f.submit()?;
        let want_c: Vec<u32> = packed(&rctx.read_image::<u8>(
            &t.color,
            vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL,
            vastworld::gpu::Scope::COLOR_WRITE,
        )?);
        let want_d: Vec<u32> = rctx.read_image::<u32>(
            &t.depth,
            vk::ImageLayout::DEPTH_ATTACHMENT_OPTIMAL,
            vastworld::gpu::Scope::DEPTH_WRITE,
        )?;
        assert_eq!(&words[..n], &want_c[..], "recorded color");
        assert_eq!(&words[n..], &want_d[..], "recorded depth");
        assert!(want_d.iter().any(|&d| f32::from_bits(d) < 1.0), "something is drawn");
        Ok(())
    });
    unsafe {
        dev.device_wait_idle().unwrap();
        dev.destroy_device(None);
        host.instance.destroy_instance(None);
    }
}

/// vw_render_shafts is the Rust API's composed frame bit for bit, and with the default
/// options plus a stylization it is the PNG `vastworld render --shafts` writes; bad shaft
/// options and transfer functions are named errors.
#[test]
fn gpu_ffi_light_shafts() {
    use vastworld::passes::shafts::dag_source::dag_bounds;
    use vastworld::passes::shafts::gpu_dag_source::DagShaftScene;
    use vastworld::passes::shafts::gpu_over_raycast::RaycastShaftsPass;
    let dir = tempfile::tempdir().unwrap();
    let (path, dag) = scene_file(dir.path());
    let Some(ctx) = context("gpu_ffi_light_shafts") else {
        return;
    };
    let scene = load(ctx, &path);
    let (w, h) = (40u32, 32u32);
    let n = (w * h) as usize;
    // World space (this scene's grid is the identity), as the CLI's --eye/--target.
    let cam = VwCamera {
        grid_space: 0,
        ..camera(w, h)
    };
    let mut trace = options();
    trace.gi_samples = 0;
    let mut so = VwShaftOptions {
        struct_size: 0,
        shadow_size: 0,
        sigma_t: 0.0,
        albedo: 0.0,
        g: 0.0,
        light_radiance: 0.0,
        sun: 0.0,
        bias: 0.0,
        fill: 0.0,
        epipolar_dilate: 0,
        epipolar_close: 0,
        holes_octaves: 0,
        holes_frequency: 0.0,
        holes_persistence: 0.0,
        holes_threshold: 0.0,
        holes_grid: 0.0,
        holes_seed: 0,
    };
    unsafe { vw_shaft_options_default(&mut so) };
    so.shadow_size = 128;
    so.fill = 2.0;
    so.epipolar_dilate = 4;
    let mut got = vec![0u32; n];
    let s = unsafe { vw_render_shafts(scene, &cam, &trace, &so, null(), 0.0, got.as_mut_ptr(), n) };
    assert_eq!(s, VwStatus::Ok, "{}", last_error());
    let tf = CString::new(
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/shafts/sunset_tf.json")).unwrap(),
    )
    .unwrap();
    let mut tinted = vec![0u32; n];
    let s = unsafe { vw_render_shafts(scene, &cam, &trace, &so, tf.as_ptr(), 0.0, tinted.as_mut_ptr(), n) };
    assert_eq!(s, VwStatus::Ok, "{}", last_error());
    assert_ne!(got, tinted, "the transfer function tints the scattering");

    let mut out = vec![0u32; n];
    let bad_json = c"{ not json";
    let cases: Vec<(VwShaftOptions, *const std::ffi::c_char, &str)> = vec![
        (VwShaftOptions { shadow_size: 8, ..so }, null(), "shadow_size 8"),
        (
            VwShaftOptions {
                epipolar_close: 3,
                ..so
            },
            null(),
            "exclude each other",
        ),
        (
            VwShaftOptions {
                holes_octaves: 99,
                ..so
            },
            null(),
            "holes",
        ),
        (VwShaftOptions { fill: f32::NAN, ..so }, null(), "fill"),
        (VwShaftOptions { struct_size: 12, ..so }, null(), "struct_size"),
        (so, bad_json.as_ptr(), "tf_json"),
    ];
    for (o, tfp, needle) in cases {
        assert_eq!(
            unsafe { vw_render_shafts(scene, &cam, &trace, &o, tfp, 0.0, out.as_mut_ptr(), n) },
            VwStatus::InvalidArgument,
            "{needle}"
        );
        assert!(last_error().contains(needle), "{needle}: {}", last_error());
    }
    unsafe { vw_scene_destroy(scene) };
    let messages = unsafe { vw_context_validation_messages(ctx) };
    unsafe { vw_context_destroy(ctx) };
    assert_eq!(messages, 0);

    // The CLI: the same frame, written as a PNG.
    let png = dir.path().join("shafts.png");
    let v = |a: [f32; 3]| format!("{},{},{}", a[0], a[1], a[2]);
    let c = camera(w, h);
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_vastworld"))
        .arg("render")
        .arg(&path)
        .args([
            "--eye",
            &v(c.eye),
            "--target",
            &v(c.target),
            "--fovy",
            &c.fovy_degrees.to_string(),
        ])
        .args([
            "--size",
            &format!("{w}x{h}"),
            "--shadows",
            "--shafts",
            "--fill",
            "2",
            "--epipolar-dilate",
            "4",
        ])
        .args(["--shadow-size", "128", "-o"])
        .arg(&png)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let img = image::open(&png).unwrap().to_rgba8();
    let cli: Vec<u32> = img
        .into_raw()
        .chunks_exact(4)
        .map(|p| u32::from_le_bytes([p[0], p[1], p[2], p[3]]))
        .collect();
    assert_eq!(cli, got, "vw_render_shafts is `render --shafts`");

    // The Rust API.
    let t = TraceOptions {
        shadows: true,
        ..Default::default()
    };
    gpu_test("gpu_ffi_light_shafts (Rust API)", |rctx| {
        let pass = RaycastShaftsPass::new(rctx)?;
        let gdag = GpuDag::upload(rctx, &dag, EncodeOptions::all(), AttrLayout::Palette)?;
        let ds = DagShaftScene::upload(rctx, &dag)?;
        let rcam = Camera::look_at(Vec3::from(c.eye), Vec3::from(c.target), Vec3::Y, c.fovy_degrees, w, h)?;
        let frame =
            vastworld::ffi::shaft_frame(rcam, t.light_dir, dag_bounds(&dag), &so).map_err(anyhow::Error::msg)?;
        let mut opts = vastworld::passes::shafts::render::ShaftOptions {
            shadow_size: 128,
            visibility: vastworld::passes::shafts::render::Visibility::Epipolar(256),
            ..Default::default()
        };
        opts.occluders.fill = Some(2.0);
        opts.occluders.epipolar = Some(vastworld::passes::shafts::render::Epipolar::Dilate(4));
        let r = pass.render(rctx, &gdag, &ds, &frame, &t, &opts, None)?;
        let linear: Vec<[f32; 4]> = r.shafts.color.iter().map(|c| c.to_array()).collect();
        let want: Vec<u32> = vastworld::image_io::linear_to_srgb8(&linear)
            .chunks_exact(4)
            .map(|p| u32::from_le_bytes([p[0], p[1], p[2], p[3]]))
            .collect();
        assert_eq!(want, got, "vw_render_shafts is the Rust API's frame");
        Ok(())
    });
}
