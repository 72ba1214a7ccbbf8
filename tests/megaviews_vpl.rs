//! MegaViews against brute force on VPL views (hemispheres half a voxel off the surface
//! that a light hits), the distribution the outside check found wrong: leaves whose box
//! straddles a VPL's horizon plane while their centers are behind it were rendered (brute
//! force draws a leaf by its center), near and so at a coarse mip level over much of the
//! hemisphere; and values a view node shares with views of other normals showed outside a
//! view's frustum, where brute force has none (the fusion now leaves those texels empty).
//!
//! Error bound, as for random views: empty/non-empty agree with brute force on ≥ 99 % of
//! the texels (the rest are shared renderings of sub-pixel nodes landing in a neighboring
//! pixel, seed §3.3.2), and no hemisphere that brute force leaves mostly empty (< 50 %) is
//! filled more than 10 % of its texels beyond brute force. On the CPU reference, which the
//! GPU matches bit for bit on lavapipe (tests/gpu_megaviews.rs).

mod common;

use glam::Vec3;
use vastworld::passes::megaviews::{
    EMPTY, Fusion, SceneTree, TraversalOptions, View, ViewTree, brute_force, fuse, megaviews, texel_in_frustum,
    view_map,
};
use vastworld::passes::radiosity::vpl::{Light, VplOptions, generate_vpls_cpu, views};

const RES: u32 = 16;

/// `n` VPL views of `bounces` bounces from a sun (every k-th of the VPLs a 4n-ray grid
/// or a denser one makes), or with `bounces` 0 `n` omnidirectional views at the centers of empty cells.
fn make_views(dag: &vastworld::dag::Dag, scene: &SceneTree, bounces: u32, n: usize) -> Vec<View> {
    if bounces == 0 {
        let occupied: std::collections::HashSet<[u32; 3]> = scene.leaves.iter().map(|l| l.pos).collect();
        let side = 1u64 << dag.levels;
        let mut r = 0x2545_f491_4f6c_dd1du64;
        let mut out = Vec::new();
        while out.len() < n {
            let mut c = [0u32; 3];
            for x in &mut c {
                r ^= r << 13;
                r ^= r >> 7;
                r ^= r << 17;
                *x = (r % side) as u32;
            }
            if !occupied.contains(&c) {
                out.push(View::omni(Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32) + 0.5));
            }
        }
        return out;
    }
    // Light rays miss: a denser grid until there are enough (as `views` does).
    let mut rays = 4 * n as u32;
    let all = loop {
        assert!(
            rays < 1 << 24,
            "the sun makes fewer than {n} VPLs even with {rays} light rays"
        );
        let opts = VplOptions {
            light: Light {
                to_light: Vec3::new(0.35, 1.0, 0.25).normalize(),
                color: Vec3::ONE,
                spot: None,
            },
            vpl_count: rays,
            bounces,
            ..Default::default()
        };
        let all = views(&generate_vpls_cpu(dag, &opts).unwrap().vpls);
        if all.len() >= n {
            break all;
        }
        rays *= 4;
    };
    let step = all.len() / n;
    all.into_iter().step_by(step).take(n).collect()
}

struct Agreement {
    /// Texels empty in both or filled in both.
    same: f64,
    /// The same over the texels inside each view's frustum only (outside, both are empty).
    same_in_frustum: f64,
    /// Hemispheres brute force leaves mostly empty that MegaViews fills > 10 % beyond it.
    filled_hemispheres: usize,
    /// Largest MegaViews fill − brute-force fill of one hemisphere (fractions of R²).
    worst_excess: f32,
}

fn agreement(name: &str, bounces: u32) -> Agreement {
    agreement_of(name, &common::vox_dag(name), bounces)
}

fn agreement_of(name: &str, dag: &vastworld::dag::Dag, bounces: u32) -> Agreement {
    let dag = dag.clone();
    let scene = SceneTree::from_dag(&dag).unwrap();
    let vs = make_views(&dag, &scene, bounces, 64);
    let tree = ViewTree::new(&vs, dag.levels).unwrap();
    let r = megaviews(
        &scene,
        &tree,
        &TraversalOptions {
            res: RES,
            ..Default::default()
        },
    )
    .unwrap();
    let fused = fuse(&tree, &r, Fusion::SeedHoleFill);
    let bf: Vec<Vec<f32>> = brute_force(&scene, &vs, RES)
        .unwrap()
        .iter()
        .zip(&vs)
        .map(|(m, v)| view_map(m, v).unwrap())
        .collect();
    let (mut same, mut total, mut same_in, mut total_in) = (0u64, 0u64, 0u64, 0u64);
    let hemi = (RES * RES) as usize;
    let (mut filled_hemispheres, mut worst_excess) = (0, 0.0f32);
    for (i, (f, b)) in fused.iter().zip(&bf).enumerate() {
        let view = &tree.views[tree.rank[i] as usize];
        for h in 0..2 {
            let texels = h * hemi..(h + 1) * hemi;
            let mv = texels.clone().filter(|&p| f.map.depth[p] != EMPTY).count() as f32 / hemi as f32;
            let bt = texels.clone().filter(|&p| b[p] != EMPTY).count() as f32 / hemi as f32;
            worst_excess = worst_excess.max(mv - bt);
            filled_hemispheres += (bt < 0.5 && mv > bt + 0.1) as usize;
            for p in texels {
                let agree = ((f.map.depth[p] != EMPTY) == (b[p] != EMPTY)) as u64;
                same += agree;
                total += 1;
                if texel_in_frustum(view, p as u32, RES) {
                    same_in += agree;
                    total_in += 1;
                }
            }
        }
    }
    let a = Agreement {
        same: same as f64 / total as f64,
        same_in_frustum: same_in as f64 / total_in.max(1) as f64,
        filled_hemispheres,
        worst_excess,
    };
    println!(
        "{name} {}: {} views, {:.3} % of texels agree on empty/filled ({:.3} % in the frusta), {} mostly-empty hemispheres filled, worst excess {:.3}",
        if bounces == 0 {
            "random".to_string()
        } else {
            format!("vpl{bounces}")
        },
        vs.len(),
        100.0 * a.same,
        100.0 * a.same_in_frustum,
        a.filled_hemispheres,
        a.worst_excess
    );
    a
}

#[test]
fn vpl_views_agree_with_brute_force_as_random_views_do() {
    for name in ["teapot.vox", "monument.vox"] {
        let random = agreement(name, 0);
        for bounces in [1, 4] {
            let a = agreement(name, bounces);
            assert!(a.same >= 0.99, "{name} vpl{bounces}: {:.4} agree", a.same);
            assert!(
                a.same >= random.same,
                "{name} vpl{bounces}: {:.4} agree, random views {:.4}",
                a.same,
                random.same
            );
            assert_eq!(
                a.filled_hemispheres, 0,
                "{name} vpl{bounces}: worst excess {}",
                a.worst_excess
            );
        }
    }
}

/// The same measure on the real MagicaVoxel scenes of the outside check (teapot, monu1),
/// which the repository cannot hold: the figures of the session note.
#[test]
#[ignore = "reads the benchmarks' data set: VASTWORLD_DATA=… cargo test --release --test megaviews_vpl -- --ignored --nocapture"]
fn vpl_views_on_the_data_set() {
    for name in ["teapot.vox", "monu1.vox"] {
        let p = common::bench_data(&format!("vox/{name}"));
        let vastworld::scene::SceneData::Voxels(v) = vastworld::scene::load(&p).unwrap().data else {
            panic!("{name} is not voxels")
        };
        let src = vastworld::voxel::VoxSource::new(&v, None).unwrap();
        let l = vastworld::voxel::LeafSource::levels(&src);
        let dag = vastworld::dag::build::build(&src, vastworld::voxel::GridTransform::identity(l), &Default::default())
            .unwrap();
        let random = agreement_of(name, &dag, 0);
        for bounces in [1, 4] {
            let a = agreement_of(name, &dag, bounces);
            assert!(
                a.same >= 0.99 && a.same >= random.same,
                "{name} vpl{bounces}: {:.4}",
                a.same
            );
            assert_eq!(a.filled_hemispheres, 0, "{name} vpl{bounces}");
        }
    }
}
