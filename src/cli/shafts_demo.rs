//! `make demo`'s light shafts: the courtyard mesh, physically based and stylized, and the
//! courtyard as a voxel DAG.

use std::path::PathBuf;

use anyhow::Result;
use glam::Vec3;
use vastworld::gpu::DeviceSelector;

use super::shafts_cmds::{ShaftArgs, ShaftStyle, shafts_cmd};
use super::voxel_cmds::RenderArgs;

/// examples/shafts/sunset_tf.json, the demo's stylized transfer function.
const SUNSET_TF: &str = include_str!("../../examples/shafts/sunset_tf.json");

/// `make demo`: light shafts of the embedded courtyard, sun through the trees and arches:
/// physically based (out/courtyard_shafts.png) and stylized — holes filled, silhouettes
/// dilated along epipolar lines, noise holes, a sunset transfer function
/// (out/courtyard_shafts_stylized.png); the courtyard as a voxel DAG with shafts
/// (out/courtyard_dag_shafts.png), and its ray-cast frame composed with them
/// (out/courtyard_render_shafts.png).
pub fn demo_shafts(device: &DeviceSelector, dag: &std::path::Path, out: &std::path::Path) -> Result<()> {
    // The TF is compiled in and written beside the images (an example to edit), so the
    // demo needs no file of the source tree.
    let tf = out.join("sunset_tf.json");
    super::write_together(vec![(
        tf.clone(),
        Box::new(|p: &std::path::Path| Ok(std::fs::write(p, SUNSET_TF)?)),
    )])?;
    let base = ShaftArgs {
        scene: PathBuf::from("@courtyard"),
        light_dir: Vec3::new(0.5, 0.8, -0.4),
        eye: Some(Vec3::new(8.0, 3.0, 9.0)),
        target: Some(Vec3::new(0.0, 2.0, 0.0)),
        up: Vec3::Y,
        fovy: 60.0,
        size: (480, 320),
        style: ShaftStyle {
            shadow_size: 1024,
            naive: None,
            minmax_2d: false,
            epipolar_slices: None,
            sigma_t: Some(0.12),
            albedo: 0.8,
            g: 0.6,
            light_radiance: 5.0,
            sun: 2.5,
            bias: 2e-3,
            fill: None,
            epipolar_dilate: None,
            epipolar_close: None,
            holes: None,
            holes_grid: 8.0,
            holes_seed: 1,
            holes_angle: None,
            tf: None,
            time: 0.0,
        },
        holes_materials: vec![],
        probe: vec![],
        hetero: None,
        hetero_steps: 64,
        hetero_res: 2,
        hetero_size: 128,
        hetero_blend: Vec3::new(0.5, 1.0, 1.0),
        lightmap_strokes: None,
        camera_path: None,
        light_path: None,
        device: device.clone(),
        validation: true,
        timings: false,
        stage_wall: true,
        exr: None,
        output: out.join("courtyard_shafts.png"),
    };
    shafts_cmd(&base)?;
    let stylized = ShaftStyle {
        fill: Some(2.0),
        epipolar_dilate: Some(10),
        holes: Some((2.0, 4, 0.5, 0.35)),
        tf: Some(tf.clone()),
        ..base.style.clone()
    };
    shafts_cmd(&ShaftArgs {
        style: stylized,
        output: out.join("courtyard_shafts_stylized.png"),
        ..base.clone()
    })?;
    // The same courtyard as a voxel DAG: its shadow map and G-buffer ray cast; the frame is
    // in grid units, so σt per voxel is the mesh's per world unit over the grid scale.
    let scale = vastworld::dag::format::load(dag)?.grid.scale;
    let dag_style = ShaftStyle {
        sigma_t: base.style.sigma_t.map(|s| (s as f64 / scale) as f32),
        fill: Some(2.0),
        tf: Some(tf),
        ..base.style.clone()
    };
    shafts_cmd(&ShaftArgs {
        scene: dag.to_path_buf(),
        style: dag_style.clone(),
        output: out.join("courtyard_dag_shafts.png"),
        ..base.clone()
    })?;
    // Systems composed in one frame: the DAG ray cast with shadows and color bleeding, and
    // its light shafts, in one submission.
    super::voxel_cmds::render_cmd(&RenderArgs {
        shafts: true,
        shaft: dag_style,
        light_dir: Some(base.light_dir),
        shadows: true,
        gi_samples: 8,
        eye: base.eye,
        target: base.target,
        fovy: base.fovy,
        size: base.size,
        background: Vec3::new(0.55, 0.7, 0.9),
        validation: true,
        timings: true,
        ..RenderArgs::new(dag, out.join("courtyard_render_shafts.png"), device)
    })
}
