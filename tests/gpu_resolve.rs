//! A ray-cast frame recorded into a host's color and depth images (lavapipe, validation
//! on): the images hold exactly what the CPU reference of the resolve computes from the ray
//! caster's own output, in RGBA and BGRA byte order and in standard and reversed Z; wrong
//! images are refused before anything is recorded.

use glam::Vec3;
use vastworld::camera::Camera;
use vastworld::dag::encode::EncodeOptions;
use vastworld::gpu::frame::RawImage;
use vastworld::gpu::testing::gpu_test;
use vastworld::gpu::{Frame, GpuContext, Image, Scope, vk};
use vastworld::passes::dag_raycast::gpu_resolve::{HostImage, ResolvePass};
use vastworld::passes::dag_raycast::resolve::{DepthConvention, ResolvePush, reference, to_bgra};
use vastworld::passes::dag_raycast::{AttrLayout, DagRaycastPass, GpuDag, GpuImage, TraceOptions};

fn scene() -> (vastworld::dag::Dag, Camera) {
    let scene = vastworld::mesh::Mesh::demo().to_scene();
    let src = vastworld::voxel::MeshSource::new(&scene, 7).unwrap();
    let dag = vastworld::dag::build::build(&src, src.grid, &Default::default()).unwrap();
    let g = |v: Vec3| dag.grid.to_grid(v.as_dvec3()).as_vec3();
    let cam = Camera::look_at(
        g(Vec3::new(4.2, 3.4, 5.2)),
        g(Vec3::new(0.0, 0.5, 0.0)),
        Vec3::Y,
        45.0,
        72,
        56,
    )
    .unwrap();
    (dag, cam)
}

fn host(img: &Image, layout: vk::ImageLayout, final_layout: vk::ImageLayout) -> HostImage {
    HostImage {
        image: RawImage {
            image: img.raw,
            view: img.view,
            format: img.format,
            extent: img.extent,
        },
        usage: vk::ImageUsageFlags::TRANSFER_DST | vk::ImageUsageFlags::TRANSFER_SRC,
        layout,
        before: Scope::NONE,
        final_layout,
        after: Scope::TRANSFER_READ,
    }
}

/// The ray caster's output words rebuilt from its image (color, level, t).
fn words(img: &GpuImage) -> Vec<u32> {
    img.color
        .iter()
        .zip(&img.hits)
        .flat_map(|(&c, h)| match h {
            Some((v, level, index, t)) => [
                c,
                v[0],
                v[1],
                v[2],
                *level,
                *index as u32,
                (*index >> 32) as u32,
                t.to_bits(),
            ],
            None => [c, 0, 0, 0, u32::MAX, 0, 0, 0],
        })
        .collect()
}

#[test]
fn frames_resolve_into_host_images_as_the_cpu_reference() {
    let (dag, cam) = scene();
    gpu_test(
        "frames_resolve_into_host_images_as_the_cpu_reference",
        |ctx: &GpuContext| -> anyhow::Result<()> {
            let pass = DagRaycastPass::new(ctx)?;
            let resolve = ResolvePass::new(ctx)?;
            let gdag = GpuDag::upload(ctx, &dag, EncodeOptions::all(), AttrLayout::Palette)?;
            let opts = TraceOptions {
                shadows: true,
                ..Default::default()
            };
            let want = pass.render(ctx, &gdag, &cam, &opts)?;
            let hits = want.hits.iter().filter(|h| h.is_some()).count();
            assert!(
                hits > 500 && hits < want.hits.len(),
                "a view with hits and misses: {hits}"
            );
            let scale = dag.grid.scale as f32;
            let conventions = [
                (
                    vk::Format::R8G8B8A8_UNORM,
                    DepthConvention::new(0.05, 40.0, false).unwrap(),
                ),
                (
                    vk::Format::B8G8R8A8_SRGB,
                    DepthConvention::new(0.05, f32::INFINITY, true).unwrap(),
                ),
            ];
            for (format, conv) in conventions {
                // The color image is larger than the camera: its corner is written.
                let color = Image::new_2d(
                    ctx,
                    "host color",
                    format,
                    cam.width + 8,
                    cam.height + 3,
                    vk::ImageUsageFlags::SAMPLED,
                )?;
                let depth = Image::new_2d(
                    ctx,
                    "host depth",
                    vk::Format::D32_SFLOAT,
                    cam.width,
                    cam.height,
                    vk::ImageUsageFlags::DEPTH_STENCIL_ATTACHMENT,
                )?;
                let push = ResolvePush::new(&cam, scale, &conv, false);
                let rf = pass.prepare(ctx, &gdag, &cam, &opts)?;
                let src = vk::ImageLayout::TRANSFER_SRC_OPTIMAL;
                let mut f = Frame::begin(ctx)?;
                resolve.record_to_images(
                    &mut f,
                    &pass,
                    &gdag,
                    &rf,
                    &push,
                    &host(&color, vk::ImageLayout::UNDEFINED, src),
                    Some(&host(&depth, vk::ImageLayout::UNDEFINED, src)),
                )?;
                f.submit()?;
                let got_c: Vec<u32> = ctx.read_image(&color, src, Scope::TRANSFER_WRITE)?;
                let got_d: Vec<f32> = ctx.read_image(&depth, src, Scope::TRANSFER_WRITE)?;
                let bgra = format == vk::Format::B8G8R8A8_SRGB;
                let (ref_c, ref_d) = reference(
                    &words(&want),
                    &ResolvePush {
                        bgra: bgra as u32,
                        ..push
                    },
                );
                let w = color.extent.width as usize;
                for y in 0..cam.height as usize {
                    for x in 0..cam.width as usize {
                        let i = y * cam.width as usize + x;
                        let c = want.color[i];
                        assert_eq!(got_c[y * w + x], if bgra { to_bgra(c) } else { c }, "color at {x},{y}");
                        assert_eq!(got_c[y * w + x], ref_c[i]);
                    }
                }
                let same = got_d
                    .iter()
                    .zip(&ref_d)
                    .filter(|(a, b)| a.to_bits() == b.to_bits())
                    .count();
                assert_eq!(
                    same,
                    ref_d.len(),
                    "depth equals the CPU reference bit for bit ({conv:?})"
                );
                let far = conv.far_value();
                let misses = ref_d.iter().filter(|&&d| d == far).count();
                assert_eq!(misses, want.hits.iter().filter(|h| h.is_none()).count());
                // Standard Z grows with distance, reversed Z shrinks: the nearest hit is the
                // smallest depth in one and the largest in the other.
                let hit_depths: Vec<f32> = ref_d.iter().copied().filter(|&d| d != far).collect();
                assert!(hit_depths.iter().all(|d| (0.0..=1.0).contains(d)));
                assert!(hit_depths.iter().any(|&d| d > 0.0 && d < 1.0));
            }
            Ok(())
        },
    );
}

#[test]
fn wrong_host_images_are_refused_before_recording() {
    let (dag, cam) = scene();
    gpu_test(
        "wrong_host_images_are_refused_before_recording",
        |ctx: &GpuContext| -> anyhow::Result<()> {
            let pass = DagRaycastPass::new(ctx)?;
            let resolve = ResolvePass::new(ctx)?;
            let gdag = GpuDag::upload(ctx, &dag, EncodeOptions::all(), AttrLayout::Plain)?;
            let rf = pass.prepare(ctx, &gdag, &cam, &TraceOptions::default())?;
            let conv = DepthConvention::new(0.1, 100.0, false).unwrap();
            let push = ResolvePush::new(&cam, dag.grid.scale as f32, &conv, false);
            let color = Image::new_2d(
                ctx,
                "c",
                vk::Format::R8G8B8A8_UNORM,
                cam.width,
                cam.height,
                vk::ImageUsageFlags::SAMPLED,
            )?;
            let small = Image::new_2d(
                ctx,
                "s",
                vk::Format::R8G8B8A8_UNORM,
                cam.width - 1,
                cam.height,
                vk::ImageUsageFlags::SAMPLED,
            )?;
            let float = Image::new_2d(
                ctx,
                "f",
                vk::Format::R32_SFLOAT,
                cam.width,
                cam.height,
                vk::ImageUsageFlags::SAMPLED,
            )?;
            let ok = host(
                &color,
                vk::ImageLayout::UNDEFINED,
                vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL,
            );
            let cases: Vec<(HostImage, Option<HostImage>, &str)> = vec![
                (
                    host(&float, vk::ImageLayout::UNDEFINED, vk::ImageLayout::GENERAL),
                    None,
                    "format",
                ),
                (
                    host(&small, vk::ImageLayout::UNDEFINED, vk::ImageLayout::GENERAL),
                    None,
                    "smaller than the camera",
                ),
                (
                    HostImage {
                        usage: vk::ImageUsageFlags::SAMPLED,
                        ..ok
                    },
                    None,
                    "TRANSFER_DST",
                ),
                (
                    HostImage {
                        final_layout: vk::ImageLayout::from_raw(12345),
                        ..ok
                    },
                    None,
                    "final layout",
                ),
                (
                    HostImage {
                        layout: vk::ImageLayout::DEPTH_ATTACHMENT_OPTIMAL,
                        ..ok
                    },
                    None,
                    "layout",
                ),
                (ok, Some(ok), "depth image: format"),
            ];
            for (c, d, needle) in cases {
                let mut f = Frame::begin(ctx)?;
                let e = resolve
                    .record_to_images(&mut f, &pass, &gdag, &rf, &push, &c, d.as_ref())
                    .expect_err(needle)
                    .to_string();
                assert!(e.contains(needle), "{needle}: {e}");
                // Nothing was recorded: the frame submits empty.
                f.submit()?;
            }
            Ok(())
        },
    );
}
