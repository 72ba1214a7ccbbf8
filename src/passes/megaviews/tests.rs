//! Cross-module tests: MegaViews against brute force and ManyLoDs on small random scenes.

use std::collections::HashSet;

use glam::Vec3;

use super::paraboloid::{direction_to_pixel, pixel_angle_bound, pixel_to_direction};
use super::view_tree::tests::{Rng, random_views};
use super::*;

/// A 2^4 scene: a floor, a wall and random voxels.
fn random_scene(rng: &mut Rng) -> SceneTree {
    let mut v = Vec::new();
    for x in 0..16 {
        for z in 0..16 {
            v.push(Voxel {
                pos: [x, 0, z],
                color: Vec3::ONE,
                normal: Vec3::Y,
            });
            if x > 4 {
                v.push(Voxel {
                    pos: [x, z, 15],
                    color: Vec3::X,
                    normal: -Vec3::Z,
                });
            }
        }
    }
    for _ in 0..120 {
        let p = rng.v3(0.0, 15.999);
        v.push(Voxel {
            pos: [p.x as u32, p.y as u32, p.z as u32],
            color: Vec3::Y,
            normal: Vec3::X,
        });
    }
    SceneTree::from_voxels(4, &v).unwrap()
}

fn angle(a: Vec3, b: Vec3) -> f32 {
    a.normalize().dot(b.normalize()).clamp(-1.0, 1.0).acos()
}

/// The rendered pair covering (leaf node, caller view), if any (at most one may exist).
fn covering(
    scene: &SceneTree,
    tree: &ViewTree,
    rendered: &HashSet<(u32, u32)>,
    leaf: u32,
    view: usize,
) -> Vec<(u32, u32)> {
    let path = tree.path(tree.rank[view]);
    let mut out = Vec::new();
    let mut s = leaf;
    while s != u32::MAX {
        for &v in &path {
            if rendered.contains(&(s, v)) {
                out.push((s, v));
            }
        }
        s = scene.nodes[s as usize].parent;
    }
    out
}

#[test]
fn leaf_only_traversal_of_omni_singleton_views_equals_brute_force() {
    // Pixel threshold 0: only leaf × leaf pairs render; views at distinct cell centers make
    // every leaf view node a single view at its center, so no correction and no sharing.
    let mut rng = Rng(11);
    let scene = random_scene(&mut rng);
    let mut cells = HashSet::new();
    let views: Vec<View> = (0..40)
        .filter_map(|_| {
            let p = rng.v3(0.0, 15.999).floor();
            cells
                .insert(p.to_array().map(|c| c as i32))
                .then(|| View::omni(p + 0.5))
        })
        .collect();
    let tree = ViewTree::new(&views, 4).unwrap();
    let opts = TraversalOptions {
        pixel: 0.0,
        ..Default::default()
    };
    let r = megaviews(&scene, &tree, &opts).unwrap();
    let fused = fuse(&tree, &r, Fusion::SeedHoleFill);
    let bf = brute_force(&scene, &views, opts.res).unwrap();
    let (ml, _) = manylods(&scene, &views, &opts).unwrap();
    for i in 0..views.len() {
        let bf = bf[i].push_down();
        assert_eq!(fused[i].map.source, bf.source, "view {i}");
        assert_eq!(ml[i].push_down().source, bf.source, "view {i}");
        for p in 0..bf.depth.len() {
            assert!((fused[i].map.depth[p] - bf.depth[p]).abs() < 1e-3 || bf.depth[p] == EMPTY);
        }
    }
    assert_eq!(r.rendered.len(), views.len() * scene.leaves.len());
}

struct Case {
    scene: SceneTree,
    views: Vec<View>,
    tree: ViewTree,
    result: TraversalResult,
    bf: Vec<DualParaboloidMap>,
}

fn case(seed: u64, n: usize) -> Case {
    let mut rng = Rng(seed);
    let scene = random_scene(&mut rng);
    let views = random_views(&mut rng, n, 0.5, 15.5);
    case_of(scene, views)
}

fn case_of(scene: SceneTree, views: Vec<View>) -> Case {
    let tree = ViewTree::new(&views, 4).unwrap();
    let result = megaviews(&scene, &tree, &TraversalOptions::default()).unwrap();
    let bf = brute_force(&scene, &views, 16).unwrap();
    Case {
        scene,
        views,
        tree,
        result,
        bf,
    }
}

/// Every (leaf, view) that brute force draws (leaf center inside the view's frustum) is
/// covered by exactly one rendered pair (s ∋ leaf, v ∋ view), whose pixel Q is filled in the
/// fused map and lies within asin((r_s + r_v)/t) + 2·(2√2/R) of the brute-force pixel P
/// (the parallax of a shared rendering plus both pixels' extents); t = |c_s − c_v|.
/// Returns (brute-force pixels, those filled at the same pixel).
fn assert_covered(c: &Case, label: &str) -> (u32, u32) {
    let rendered: HashSet<(u32, u32)> = c.result.rendered.iter().copied().collect();
    assert_eq!(rendered.len(), c.result.rendered.len(), "a pair rendered twice");
    let fused = fuse(&c.tree, &c.result, Fusion::SeedHoleFill);
    let (mut bf_pixels, mut same_pixel) = (0, 0);
    for (i, v) in c.views.iter().enumerate() {
        for &l in &c.scene.leaf_nodes {
            let vs = c.scene.nodes[l as usize].center - v.pos;
            if !traverse::in_frustum(v, vs) {
                continue;
            }
            let cov = covering(&c.scene, &c.tree, &rendered, l, i);
            assert_eq!(cov.len(), 1, "{label} view {i} leaf {l}: {cov:?}");
            let (s, vn) = cov[0];
            let (sn, nn) = (&c.scene.nodes[s as usize], &c.tree.nodes[vn as usize]);
            let q = direction_to_pixel(sn.center - nn.center, 16);
            // Filled, unless the shared rendering landed outside this view's frustum (a
            // leaf near its edge seen from the view node's center), where the fusion leaves
            // the view's map empty.
            let seen = texel_in_frustum(&c.tree.views[c.tree.rank[i] as usize], q, 16);
            assert!(
                !seen || fused[i].map.depth[q as usize] != EMPTY,
                "{label} view {i} leaf {l}"
            );
            let t = (sn.center - nn.center).length();
            let allowed = ((sn.radius + nn.radius) / t).min(1.0).asin() + 2.0 * pixel_angle_bound(16) + 1e-4;
            let p = direction_to_pixel(vs, 16);
            assert!(angle(pixel_to_direction(p, 16), pixel_to_direction(q, 16)) <= allowed);
        }
        for p in 0..c.bf[i].depth.len() {
            if c.bf[i].depth[p] != EMPTY {
                bf_pixels += 1;
                same_pixel += (fused[i].map.depth[p] != EMPTY) as u32;
            }
        }
    }
    (bf_pixels, same_pixel)
}

/// Culling is conservative, exactly ([`assert_covered`]), for random views.
#[test]
fn culling_is_conservative() {
    for seed in [1, 2, 3] {
        let c = case(seed, 96);
        let (bf_pixels, same_pixel) = assert_covered(&c, &format!("seed {seed}"));
        let culled: u64 = c.result.iterations.iter().map(|k| k.culled).sum();
        assert!(culled > 0, "the test must exercise culling");
        println!(
            "seed {seed}: {culled} pairs culled; {same_pixel}/{bf_pixels} brute-force pixels filled at the same pixel"
        );
    }
}

/// VPL-like views: hemispheres (φ = π/2) half a voxel off the floor and the wall, facing
/// away from them, in clusters (so view nodes hold several) and alone. The surface under a
/// view is on its horizon plane: only the leaf-box test can cull it, and culling must stay
/// exactly conservative.
#[test]
fn box_culling_removes_the_surface_under_hemispheres_and_is_conservative() {
    let mut rng = Rng(5);
    let scene = random_scene(&mut rng);
    let mut views = Vec::new();
    for k in 0..48 {
        let (x, z) = (rng.f() * 15.0 + 0.5, rng.f() * 15.0 + 0.5);
        let dir = if k % 6 == 5 {
            Vec3::new(0.1, 1.0, 0.05).normalize()
        } else {
            Vec3::Y
        };
        views.push(View {
            pos: Vec3::new(x, 1.5, z),
            dir,
            phi: std::f32::consts::FRAC_PI_2,
        });
        let (x, y) = (rng.f() * 10.0 + 5.5, rng.f() * 14.0 + 1.0);
        views.push(View {
            pos: Vec3::new(x, y, 14.5),
            dir: -Vec3::Z,
            phi: std::f32::consts::FRAC_PI_2,
        });
    }
    let c = case_of(scene, views);
    let (bf_pixels, same_pixel) = assert_covered(&c, "hemispheres");
    // Pairs culled by the box but not by the sphere, re-decided from the rendered set's view:
    // count over every (leaf, view node) the tree holds.
    let by_box = c
        .scene
        .nodes
        .iter()
        .flat_map(|s| c.tree.nodes.iter().map(move |v| (s, v)))
        .filter(|(s, v)| {
            traverse::cull(s, v)
                && !exact::cull(s.center, s.radius, v.center, v.radius, v.normal, v.cos_theta, v.cos_phi)
        })
        .count();
    assert!(by_box > 0, "the box test never culled");
    // A 4-voxel floor node (cell y ∈ [0, 4], leaves y ∈ [0, 1]) under a single upward view
    // is culled; its sphere reaches above the view's horizon plane.
    let floor = (c.scene.nodes.iter())
        .find(|n| n.side == 4.0 && n.lo[1] == 0 && n.hi[1] == 1)
        .expect("a floor-only node");
    let up = ViewTree::single(&View {
        pos: Vec3::new(floor.center.x, 1.5, floor.center.z),
        dir: Vec3::Y,
        phi: std::f32::consts::FRAC_PI_2,
    })
    .unwrap();
    let v = &up.nodes[0];
    assert!(traverse::cull(floor, v));
    assert!(!exact::cull(
        floor.center,
        floor.radius,
        v.center,
        v.radius,
        v.normal,
        v.cos_theta,
        v.cos_phi
    ));
    println!("{by_box} (scene node, view node) pairs culled by the box only; {same_pixel}/{bf_pixels} same pixel");
}

/// Depth error bound. For a fused value D at pixel Q of the view at p, written by scene node s
/// into view node v (t = |c_s − c_v|): D = |c_v + t·d_Q − p| and |c_v + t·d_Q − c_s| ≤ t·a
/// (a = 2√2/R, the pixel's angular bound; the chord is below the angle), while every leaf
/// center x of s has |x − c_s| ≤ r_s. Hence |D − |x − p|| ≤ r_s + t·a for every leaf of s:
/// the shared rendering is off by at most the scene-node radius at the level rendered plus
/// the pixel discretization. Against the brute-force map (min fusion): if brute force has
/// depth b at pixel P from leaf x covered by (s, v) landing at Q, then v's stored value at Q
/// is t' ≤ t and |c_v − p| ≤ r_v, so fused(Q) ≤ t' + r_v ≤ t + r_v ≤ b + r_s + 2·r_v + t·a.
#[test]
fn depth_error_within_the_sharing_bound() {
    let a = pixel_angle_bound(16);
    for seed in [4, 5] {
        let c = case(seed, 96);
        let rendered: HashSet<(u32, u32)> = c.result.rendered.iter().copied().collect();
        for rule in [Fusion::SeedHoleFill, Fusion::MinDepth] {
            let fused = fuse(&c.tree, &c.result, rule);
            let mut worst = 0.0f32;
            for (i, v) in c.views.iter().enumerate() {
                let f = &fused[i];
                for q in 0..f.map.depth.len() {
                    if f.map.depth[q] == EMPTY {
                        continue;
                    }
                    let sn = &c.scene.nodes[f.map.source[q] as usize];
                    let t = (sn.center - c.tree.nodes[f.origin[q] as usize].center).length();
                    // A value pushed down from mip level l: the leaf's direction and this
                    // pixel's are both inside one level-l pixel.
                    let l = f.level[q] as u32;
                    let a = if l == 0 { a } else { 2.0 * pixel_angle_bound(16 >> l) };
                    for leaf in &c.scene.leaf_nodes[sn.leaf_begin as usize..sn.leaf_end as usize] {
                        let x = c.scene.nodes[*leaf as usize].center;
                        let err = (f.map.depth[q] - (x - v.pos).length()).abs();
                        worst = worst.max(err / (sn.radius + t * a));
                        assert!(err <= sn.radius + t * a + 1e-3, "seed {seed} view {i}");
                    }
                }
                if rule == Fusion::MinDepth {
                    for p in 0..c.bf[i].depth.len() {
                        let b = c.bf[i].depth[p];
                        if b == EMPTY {
                            continue;
                        }
                        let l = c.bf[i].source[p];
                        let (s, vn) = covering(&c.scene, &c.tree, &rendered, l, i)[0];
                        let (sn, nn) = (&c.scene.nodes[s as usize], &c.tree.nodes[vn as usize]);
                        let t = (sn.center - nn.center).length();
                        let q = direction_to_pixel(sn.center - nn.center, 16);
                        if !texel_in_frustum(&c.tree.views[c.tree.rank[i] as usize], q, 16) {
                            continue; // left empty by the fusion (outside the view's frustum)
                        }
                        assert!(f.map.depth[q as usize] <= b + sn.radius + 2.0 * nn.radius + t * a + 1e-3);
                    }
                }
            }
            println!("seed {seed} {rule:?}: worst error / bound = {worst:.3}");
        }
    }
}

#[test]
fn query_matches_seed_fusion() {
    let c = case(6, 48);
    let fused = fuse(&c.tree, &c.result, Fusion::SeedHoleFill);
    let mut checked = 0;
    for (i, f) in fused.iter().enumerate() {
        for p in 0..f.map.depth.len() as u32 {
            let dir = pixel_to_direction(p, 16);
            // Corner pixels whose center lies outside the paraboloid disk map elsewhere.
            if direction_to_pixel(dir, 16) != p {
                continue;
            }
            let d = f.map.depth[p as usize];
            let want = (d != EMPTY).then_some((d, f.map.source[p as usize]));
            assert_eq!(query(&c.tree, &c.result, i, dir), want);
            checked += (d != EMPTY) as u32;
        }
    }
    assert!(checked > 0);
    assert_eq!(query(&c.tree, &c.result, 10_000, Vec3::X), None);
}

#[test]
fn pair_counts_per_iteration_and_sharing() {
    let c = case(8, 256);
    let it = &c.result.iterations;
    assert_eq!(it[0].pairs, 1);
    for w in it.windows(2) {
        assert!(w[1].pairs <= 8 * w[0].subdivided);
    }
    for k in it {
        assert_eq!(k.pairs, k.culled + k.rendered + k.subdivided);
    }
    assert_eq!(
        it.iter().map(|k| k.rendered).sum::<u64>() as usize,
        c.result.rendered.len()
    );
    // Shared rendering happens: some pairs render into nodes holding several views.
    let shared = c
        .result
        .rendered
        .iter()
        .filter(|(_, v)| c.tree.nodes[*v as usize].count > 1)
        .count();
    assert!(shared > 0);
    let (_, ml) = manylods(&c.scene, &c.views, &TraversalOptions::default()).unwrap();
    let total = |v: &[IterationCounts]| v.iter().map(|k| k.pairs).sum::<u64>();
    println!(
        "MegaViews pairs per iteration: {:?}",
        it.iter().map(|k| k.pairs).collect::<Vec<_>>()
    );
    println!(
        "MegaViews {} pairs, ManyLoDs {} pairs, shared renders {shared}",
        total(it),
        total(&ml)
    );
    let brute = (c.views.len() * c.scene.leaves.len()) as u64;
    println!("brute force {brute} leaf × view pairs");
}

#[test]
fn bad_input_is_a_clear_error() {
    let mut rng = Rng(9);
    let scene = random_scene(&mut rng);
    let opts = TraversalOptions::default();
    assert_eq!(brute_force(&scene, &[], 16).err(), Some(MegaViewsError::NoViews));
    assert_eq!(manylods(&scene, &[], &opts).err(), Some(MegaViewsError::NoViews));
    let nan = [View::omni(Vec3::new(0.0, f32::NAN, 0.0))];
    assert!(matches!(
        brute_force(&scene, &nan, 16),
        Err(MegaViewsError::NonFinite { .. })
    ));
    let tree = ViewTree::new(&[View::omni(Vec3::ONE)], 4).unwrap();
    let bad_res = TraversalOptions { res: 0, ..opts };
    assert_eq!(
        megaviews(&scene, &tree, &bad_res).err(),
        Some(MegaViewsError::BadResolution(0))
    );
    let tiny = TraversalOptions { max_pairs: 4, ..opts };
    assert!(matches!(
        megaviews(&scene, &tree, &tiny),
        Err(MegaViewsError::QueueOverflow { .. })
    ));
}

/// `n` random voxels of a 2^levels grid (positions deduplicated, colors by position).
pub(crate) fn scattered(levels: u32, n: usize, seed: u64) -> Vec<([u32; 3], Vec3)> {
    let mut rng = Rng(seed);
    let size = (1u32 << levels) as f32;
    let cells: std::collections::BTreeMap<[u32; 3], Vec3> = (0..n)
        .map(|i| {
            let p = rng.v3(0.0, size - 0.001);
            ([p.x as u32, p.y as u32, p.z as u32], Vec3::splat((i % 7) as f32 / 7.0))
        })
        .collect();
    cells.into_iter().collect()
}

/// The DAG of voxels in a 2^levels grid (with attributes).
pub(crate) fn dag_of(levels: u32, voxels: &[([u32; 3], Vec3)]) -> crate::dag::Dag {
    use crate::scene::VoxelScene;
    use crate::voxel::{GridTransform, VoxSource};
    let size = 1u32 << levels;
    let src = VoxSource::new(
        &VoxelScene {
            size: [size; 3],
            voxels: voxels.to_vec(),
        },
        None,
    )
    .unwrap();
    crate::dag::build::build(&src, GridTransform::identity(levels), &Default::default()).unwrap()
}

/// A Menger sponge of 3^3 = 27 cells per side inside a 2^5 grid: much sharing.
pub(crate) fn menger(levels: u32) -> Vec<([u32; 3], Vec3)> {
    let size = 1u32 << levels;
    let mut v = Vec::new();
    for x in 0..size.min(27) {
        for y in 0..size.min(27) {
            for z in 0..size.min(27) {
                let hole = (0..3).any(|d| {
                    let p = 3u32.pow(d);
                    [x, y, z].iter().filter(|&&c| c / p % 3 == 1).count() >= 2
                });
                if !hole {
                    v.push(([x, y, z], Vec3::new(x as f32 / 27.0, 0.5, 0.5)));
                }
            }
        }
    }
    v
}

/// One motif repeated in every cell of side 4: the DAG has one node per level above it.
pub(crate) fn instanced(levels: u32) -> Vec<([u32; 3], Vec3)> {
    let size = 1u32 << levels;
    let motif = [[0, 0, 0], [1, 2, 3], [3, 3, 0], [2, 1, 1]];
    let mut v = Vec::new();
    for x in (0..size).step_by(4) {
        for y in (0..size).step_by(4) {
            for z in (0..size).step_by(4) {
                v.extend(motif.iter().map(|m| ([x + m[0], y + m[1], z + m[2]], Vec3::ONE)));
            }
        }
    }
    v
}

/// Maps of the expanded and the DAG traversal: the same depth bits per view node and texel,
/// the same pair counts, and the same rendered (cell, view node) pairs.
fn assert_dag_traversal_equals_expanded(dag: &crate::dag::Dag, views: &[View], opts: &TraversalOptions) {
    let tree_s = SceneTree::from_dag(dag).unwrap();
    let dag_s = DagScene::new(dag).unwrap();
    let vt = ViewTree::new(views, dag.levels).unwrap();
    let a = megaviews(&tree_s, &vt, opts).unwrap();
    let b = megaviews(&dag_s, &vt, opts).unwrap();
    assert_eq!(a.iterations, b.iterations);
    assert!(a.iterations.iter().map(|c| c.rendered).sum::<u64>() > 0);
    let texels = |m: &DualParaboloidMap| {
        (0..paraboloid::map_texels(m.res))
            .map(|t| m.texel(t).to_bits())
            .collect::<Vec<u32>>()
    };
    assert_eq!(a.maps.keys().collect::<Vec<_>>(), b.maps.keys().collect::<Vec<_>>());
    for (k, m) in &a.maps {
        assert_eq!(texels(m), texels(&b.maps[k]), "view node {k}");
    }
    // Sources name the same cells: expanded node → (level, cell); attribute index → (level,
    // cell) by the DAG's pre-order.
    let mut by_attr = std::collections::HashMap::new();
    let mut stack = vec![dag_s.root()];
    let mut kids = Vec::new();
    while let Some(e) = stack.pop() {
        by_attr.insert(e.attr as u32, (e.level, e.cell));
        kids.clear();
        dag_s.children(&e, &dag_s.node(&e), &mut kids);
        stack.extend_from_slice(&kids);
    }
    let cell_a: HashSet<_> = a
        .rendered
        .iter()
        .map(|&(s, v)| ((tree_s.nodes[s as usize].level, tree_s.nodes[s as usize].cell()), v))
        .collect();
    let cell_b: HashSet<_> = b.rendered.iter().map(|&(s, v)| (by_attr[&s], v)).collect();
    assert_eq!(a.rendered.len(), b.rendered.len());
    assert_eq!(cell_a, cell_b);
    // The baselines likewise.
    let (ma, ca) = manylods(&tree_s, views, opts).unwrap();
    let (mb, cb) = manylods(&dag_s, views, opts).unwrap();
    assert_eq!(ca, cb);
    let (ba, bb) = (
        brute_force(&tree_s, views, opts.res).unwrap(),
        brute_force(&dag_s, views, opts.res).unwrap(),
    );
    for i in 0..views.len() {
        assert_eq!(texels(&ma[i]), texels(&mb[i]), "manylods view {i}");
        assert_eq!(texels(&ba[i]), texels(&bb[i]), "brute force view {i}");
    }
}

#[test]
fn the_dag_traversal_equals_the_expanded_one_with_little_and_much_sharing() {
    let mut rng = Rng(5);
    let opts = TraversalOptions::default();
    let room: Vec<_> = random_scene(&mut rng).leaves.iter().map(|v| (v.pos, v.color)).collect();
    for (levels, voxels) in [(5, scattered(5, 400, 3)), (5, menger(5)), (4, room)] {
        let dag = dag_of(levels, &voxels);
        let size = (1u32 << levels) as f32;
        let views = random_views(&mut rng, 48, 0.5, size - 0.5);
        assert_dag_traversal_equals_expanded(&dag, &views, &opts);
        // VPL-like hemispheres on the floor, and a coarser pixel threshold.
        let vpls: Vec<View> = (0..32)
            .map(|_| {
                let p = rng.v3(0.5, size - 0.5);
                View {
                    pos: Vec3::new(p.x, 1.5, p.z),
                    dir: Vec3::Y,
                    phi: std::f32::consts::FRAC_PI_2,
                }
            })
            .collect();
        assert_dag_traversal_equals_expanded(&dag, &vpls, &TraversalOptions { pixel: 2.0, ..opts });
    }
}

#[test]
fn an_instanced_scene_gives_its_expanded_twins_maps() {
    let dag = dag_of(5, &instanced(5));
    // One DAG node per level above the motif's: the sharing is total.
    assert!(
        dag.nodes.iter().take(3).all(|l| l.len() == 1),
        "{:?}",
        dag.nodes.iter().map(|l| l.len()).collect::<Vec<_>>()
    );
    let mut rng = Rng(9);
    let views = random_views(&mut rng, 40, 0.5, 31.5);
    assert_dag_traversal_equals_expanded(&dag, &views, &TraversalOptions::default());
}
