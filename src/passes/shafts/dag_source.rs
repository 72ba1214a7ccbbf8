//! Light shafts over a voxel DAG, the CPU side: the scene bounds and the CPU twins of the
//! two stages that turn a DAG into what the light-shaft frame reads (a light-depth shadow
//! map and a camera G-buffer), in grid units. The GPU stages are in
//! [`super::gpu_dag_source`]; every later stage is the mesh frame's.

use glam::{Vec3, Vec4};

use super::frame::ShaftFrame;
use super::map::Map;
use super::shadow_map::LightView;
use crate::dag::Dag;
use crate::passes::radiosity::{Light, gbuffer_cpu};

/// The occupied box of `dag` in grid units (the whole grid when it is empty).
pub fn dag_bounds(dag: &Dag) -> (Vec3, Vec3) {
    let side = (1u64 << dag.levels) as f32;
    let f = |v: [u32; 3]| Vec3::new(v[0] as f32, v[1] as f32, v[2] as f32);
    dag.occupied_box(6)
        .map_or((Vec3::ZERO, Vec3::splat(side)), |(lo, hi)| (f(lo), f(hi)))
}

/// CPU twin of dag_shadow.comp: the light depth of the nearest voxel along each texel's
/// orthographic ray (1 where none is hit).
pub fn dag_shadow_cpu(dag: &Dag, light: &LightView, size: u32) -> Map {
    use rayon::prelude::*;
    let e = light.max - light.min;
    let data = (0..size * size)
        .into_par_iter()
        .map(|p| {
            let (i, j) = (p % size, p / size);
            let u = (i as f32 + 0.5) / size as f32;
            let v = (j as f32 + 0.5) / size as f32;
            let rx = light.min.x + u * e.x;
            let uy = light.min.y + (1.0 - v) * e.y;
            let o = light.right * rx + light.up * uy + light.forward * light.min.z;
            match dag.trace(o, light.forward, 0.0, 0.0) {
                Some(h) => (h.t / e.z).min(1.0),
                None => 1.0,
            }
        })
        .collect();
    Map {
        width: size,
        height: size,
        data,
    }
}

/// CPU twin of the G-buffer stage: the radiosity G-buffer's CPU reference converted as
/// dag_gbuffer.comp converts it. Returns (depth z/w, albedo, normal) per pixel.
pub fn dag_gbuffer_cpu(dag: &Dag, frame: &ShaftFrame) -> (Map, Vec<Vec4>, Vec<Vec4>) {
    let cam = &frame.camera;
    let light = Light {
        to_light: frame.light.dir,
        ..Default::default()
    };
    let gb = gbuffer_cpu(dag, cam, &light);
    let (w, h) = (cam.width, cam.height);
    let n = (w * h) as usize;
    let (mut depth, mut albedo, mut normal) = (vec![1.0; n], vec![Vec4::ZERO; n], vec![Vec4::ZERO; n]);
    for (p, px) in gb.pixels.iter().enumerate() {
        if px.hit == 0 {
            continue;
        }
        let dir: Vec3 = cam.ray_dir(p as u32 % w, p as u32 / w);
        let d = (px.t * dir.dot(cam.forward)).max(frame.near);
        depth[p] = (frame.far * (d - frame.near) / (d * (frame.far - frame.near))).clamp(0.0, 1.0);
        albedo[p] = Vec3::from(px.albedo).extend(1.0);
        normal[p] = Vec3::from(px.normal).extend(1.0);
    }
    (
        Map {
            width: w,
            height: h,
            data: depth,
        },
        albedo,
        normal,
    )
}
