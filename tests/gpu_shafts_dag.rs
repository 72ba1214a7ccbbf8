//! Light shafts over a voxel DAG on lavapipe, validation on: the DAG's shadow map (ray cast
//! from the light, orthographic) and camera G-buffer against their CPU twins, and a whole
//! frame over the DAG whose visibility matches the CPU reference on the GPU's own inputs.

mod common;

use glam::{Vec3, Vec4};
use vastworld::camera::{Camera, frame_bounds};
use vastworld::gpu::testing::gpu_test;
use vastworld::gpu::{Buffer, Frame, vk};
use vastworld::passes::shafts::dag_source::{dag_bounds, dag_gbuffer_cpu, dag_shadow_cpu};
use vastworld::passes::shafts::frame::ShaftFrame;
use vastworld::passes::shafts::gpu_dag_source::{DagShaftPasses, DagShaftScene};
use vastworld::passes::shafts::gpu_map::GpuMap;
use vastworld::passes::shafts::gpu_raster::GBuffer;
use vastworld::passes::shafts::map::Map;
use vastworld::passes::shafts::render::{ShaftOptions, ShaftRenderer, ShaftSource, Visibility};
use vastworld::passes::shafts::scatter::visibility_naive;
use vastworld::passes::shafts::shadow_map::ShadowMap;

fn close(a: &[f32], b: &[f32], tol: f32) -> f64 {
    a.iter().zip(b).filter(|(x, y)| (*x - *y).abs() <= tol).count() as f64 / a.len() as f64
}

fn frame(dag: &vastworld::dag::Dag, w: u32, h: u32) -> ShaftFrame {
    let (lo, hi) = dag_bounds(dag);
    let (eye, target) = frame_bounds(lo, hi, 55.0, w, h);
    let cam = Camera::look_at(eye, target, Vec3::Y, 55.0, w, h).unwrap();
    let mut f = ShaftFrame::new(cam, Vec3::new(0.4, 0.8, -0.3), lo, hi).unwrap();
    f.medium.sigma_t = 0.75 / (hi - lo).length();
    f
}

#[test]
fn dag_shadow_map_and_gbuffer_match_their_cpu_twins() {
    let dag = common::vox_dag("teapot.vox");
    let (w, h, size) = (80u32, 56u32, 96u32);
    let f = frame(&dag, w, h);
    let cpu_shadow = dag_shadow_cpu(&dag, &f.light, size);
    let (cpu_depth, cpu_albedo, cpu_normal) = dag_gbuffer_cpu(&dag, &f);
    let hits = cpu_depth.data.iter().filter(|&&d| d < 1.0).count();
    let lit = cpu_shadow.data.iter().filter(|&&d| d < 1.0).count();
    assert!(hits > 300 && hits < (w * h) as usize, "camera hits {hits}");
    assert!(lit > 500 && lit < (size * size) as usize, "shadow-map hits {lit}");
    gpu_test("dag_shadow_map_and_gbuffer_match_their_cpu_twins", |ctx| {
        let passes = DagShaftPasses::new(ctx)?;
        let scene = DagShaftScene::upload(ctx, &dag)?;
        let mut st = passes.prepare(ctx, &scene, &f, size)?;
        let mut shadow = GpuMap::new(ctx, "dag shadow", size, size)?;
        let mut g = GBuffer::new(ctx, w, h)?;
        let frame_buf: Buffer = ctx.buffer_from(
            "frame",
            vk::BufferUsageFlags::STORAGE_BUFFER,
            std::slice::from_ref(&f.gpu(size, 1, false)),
        )?;
        let done = Frame::run(ctx, |fr| {
            passes.record_shadow(fr, &scene, &st, &shadow)?;
            passes.record_gbuffer(fr, &scene, &st, &frame_buf, &g)
        })?;
        st.check(ctx)?;
        let names: Vec<&str> = done.timings.iter().map(|t| t.name.as_str()).collect();
        anyhow::ensure!(
            names == ["shadow map (DAG ray casting)", "gbuffer", "G-buffer conversion"],
            "{names:?}"
        );
        let gpu_shadow = shadow.download(ctx)?;
        let a = close(&gpu_shadow.data, &cpu_shadow.data, 1e-5);
        anyhow::ensure!(a >= 0.999, "shadow map agreement {a}");
        let gd = g.depth.download(ctx)?;
        let a = close(&gd.data, &cpu_depth.data, 1e-5);
        anyhow::ensure!(a >= 0.999, "G-buffer depth agreement {a}");
        let n = (w * h) as usize;
        let v4 = |b: &mut Buffer| -> anyhow::Result<Vec<Vec4>> {
            Ok(ctx.readback::<[f32; 4]>(b, 0, n)?.into_iter().map(Vec4::from).collect())
        };
        let (ga, gn) = (v4(&mut g.albedo)?, v4(&mut g.normal)?);
        let same = |x: &[Vec4], y: &[Vec4]| {
            x.iter()
                .zip(y)
                .filter(|(p, q)| (**p - **q).abs().max_element() <= 1e-5)
                .count() as f64
                / x.len() as f64
        };
        anyhow::ensure!(same(&ga, &cpu_albedo) >= 0.999 && same(&gn, &cpu_normal) >= 0.999);
        Ok(())
    });
}

#[test]
fn a_frame_over_a_dag_scatters_like_the_cpu_reference() {
    let dag = common::vox_dag("teapot.vox");
    let (w, h, size) = (64u32, 48u32, 128u32);
    let f = frame(&dag, w, h);
    gpu_test("a_frame_over_a_dag_scatters_like_the_cpu_reference", |ctx| {
        let r = ShaftRenderer::new(ctx)?;
        let passes = DagShaftPasses::new(ctx)?;
        let scene = DagShaftScene::upload(ctx, &dag)?;
        let opts = ShaftOptions {
            shadow_size: size,
            visibility: Visibility::Naive(64),
            intermediates: true,
            ..Default::default()
        };
        let source = ShaftSource::Dag {
            passes: &passes,
            scene: &scene,
        };
        let out = r.render_source(ctx, source, &f, &opts, &Default::default())?;
        // The frame's shadow map is the DAG's.
        let gpu_shadow = out.shadow.unwrap();
        let a = close(&gpu_shadow.data, &dag_shadow_cpu(&dag, &f.light, size).data, 1e-5);
        anyhow::ensure!(a >= 0.999, "shadow map agreement {a}");
        // Visibility from the GPU's own shadow map and depth, as in the mesh frame's test.
        let gd = out.depth.unwrap();
        let sm = ShadowMap {
            light: f.light,
            depth: gpu_shadow,
        };
        let ray_len = Map::from_fn(w, h, |i, j| f.ray_length(i, j, gd.get(i, j))).unwrap();
        let cv = visibility_naive(&sm, &f.camera, &ray_len, 64, f.bias).unwrap();
        let gv = out.visibility.unwrap();
        let a = close(&gv.data, &cv.data, 1.01 / 64.0);
        anyhow::ensure!(a >= 0.99, "visibility agreement {a}");
        // Light shafts: some view rays are partly shadowed by the teapot.
        let partly = gv.data.iter().filter(|&&v| v > 0.05 && v < 0.95).count();
        anyhow::ensure!(partly > 10, "{partly} partly shadowed rays");
        anyhow::ensure!(out.color.iter().all(|c| c.is_finite()));
        Ok(())
    });
}

#[test]
fn a_ray_cast_frame_composed_with_shafts_matches_its_parts() {
    use vastworld::dag::encode::EncodeOptions;
    use vastworld::dag::trace::TraceOptions;
    use vastworld::passes::dag_raycast::{AttrLayout, GpuDag};
    use vastworld::passes::shafts::composite::{CompositeExtras, composite};
    use vastworld::passes::shafts::gpu_over_raycast::RaycastShaftsPass;
    use vastworld::passes::shafts::raster::CpuGBuffer;
    let dag = common::vox_dag("teapot.vox");
    let (w, h, size) = (64u32, 48u32, 128u32);
    let f = frame(&dag, w, h);
    gpu_test("a_ray_cast_frame_composed_with_shafts_matches_its_parts", |ctx| {
        let pass = RaycastShaftsPass::new(ctx)?;
        let gdag = GpuDag::upload(ctx, &dag, EncodeOptions::all(), AttrLayout::Palette)?;
        let scene = DagShaftScene::upload(ctx, &dag)?;
        let trace = TraceOptions {
            light_dir: f.light.dir,
            shadows: true,
            gi_samples: 2,
            background: Vec3::new(0.5, 0.6, 0.8),
            ..Default::default()
        };
        let opts = ShaftOptions {
            shadow_size: size,
            visibility: Visibility::Naive(64),
            intermediates: true,
            ..Default::default()
        };
        let r = pass.render(ctx, &gdag, &scene, &f, &trace, &opts, None)?;
        // One submission: the ray caster's span, then the shafts' stages.
        let names: Vec<&str> = r.shafts.timings.iter().map(|t| t.name.as_str()).collect();
        anyhow::ensure!(
            names.first() == Some(&"dag raycast") && names.last() == Some(&"composite"),
            "{names:?}"
        );
        // The image is the ray caster's alone, bit for bit.
        let alone = pass.raycast.render(ctx, &gdag, &f.camera, &trace)?;
        anyhow::ensure!(r.image.color == alone.color && r.image.hits == alone.hits);
        // The composite from the GPU's own inputs, with the image as the surfaces.
        let out = &r.shafts;
        let g = CpuGBuffer {
            depth: out.depth.clone().unwrap(),
            albedo: out.albedo.clone().unwrap(),
            normal: out.normal.clone().unwrap(),
        };
        let (shadow, vis) = (out.shadow.as_ref().unwrap(), out.visibility.as_ref().unwrap());
        let x = CompositeExtras {
            surface: Some(&r.image.color),
            ..Default::default()
        };
        let cc = composite(&f, shadow, &g, vis, x);
        let bad = out
            .color
            .iter()
            .zip(&cc)
            .filter(|(p, q)| (**p - **q).abs().max_element() > 1e-3 * q.max_element().max(1.0))
            .count();
        anyhow::ensure!(bad * 1000 <= cc.len(), "{bad} composite pixels differ");
        // Not the G-buffer's own shading: the surfaces are the image's (misses included).
        let own = composite(&f, shadow, &g, vis, Default::default());
        let differ = own
            .iter()
            .zip(&cc)
            .filter(|(p, q)| (**p - **q).abs().max_element() > 1e-2)
            .count();
        eprintln!("{differ} of {} pixels differ from the G-buffer's shading", cc.len());
        anyhow::ensure!(
            differ * 4 > cc.len(),
            "only {differ} pixels differ from the G-buffer's shading"
        );
        // The medium attenuates the image and adds light: no pixel is the image's own color.
        let same = out
            .color
            .iter()
            .zip(&r.image.color)
            .filter(|&(c, &p)| {
                let s = |k: u32| vastworld::image_io::srgb_to_linear((p >> k & 0xff) as f32 / 255.0);
                (c.truncate() - Vec3::new(s(0), s(8), s(16))).abs().max_element() < 1e-3
            })
            .count();
        eprintln!("{same} pixels untouched by the medium");
        anyhow::ensure!(same * 100 < cc.len(), "{same} pixels untouched by the medium");
        // A ray caster lit from elsewhere than the shafts' sun is refused.
        let other = TraceOptions {
            light_dir: Vec3::new(-0.3, 0.9, 0.1).normalize(),
            ..trace.clone()
        };
        let e = pass
            .render(ctx, &gdag, &scene, &f, &other, &opts, None)
            .err()
            .map(|e| e.to_string());
        anyhow::ensure!(e.as_deref().is_some_and(|m| m.contains("not the shafts' sun")), "{e:?}");
        Ok(())
    });
}
