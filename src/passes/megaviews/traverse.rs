//! The pair-queue traversal (seed §3.3.2, Fig. 3.2; DESIGN Appendix B) on the CPU, and the two
//! baselines: ManyLoDs (the same traversal with one single-view tree per view, i.e. only the
//! scene hierarchy is shared) and brute force (every leaf into every view, no hierarchy).

use std::collections::BTreeMap;
use std::f32::consts::PI;

use glam::Vec3;

use super::MegaViewsError;
use super::exact;
use super::hierarchy::SceneHierarchy;
use super::paraboloid::DualParaboloidMap;
use super::scene_tree::SceneNode;
use super::view_tree::{View, ViewNode, ViewTree, check_views};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TraversalOptions {
    /// Map resolution R (R×R per hemisphere); the CLI's `--view-res`.
    pub res: u32,
    /// View equivalence threshold in pixels (seed: 1). 0 renders only leaf × leaf pairs.
    pub pixel: f32,
    /// Culling on/off (off = every pair is kept; for tests and the seed's culling gain).
    pub cull: bool,
    /// Largest queue length of one iteration; beyond it the traversal fails instead of
    /// dropping pairs (the multi-pass split of seed §3.6 is not done here).
    pub max_pairs: usize,
}

impl Default for TraversalOptions {
    fn default() -> Self {
        TraversalOptions {
            res: 16,
            pixel: 1.0,
            cull: true,
            max_pairs: 1 << 26,
        }
    }
}

/// What one iteration (one GPU dispatch) did with its queue.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct IterationCounts {
    /// Pairs in the queue (= culled + rendered + subdivided).
    pub pairs: u64,
    pub culled: u64,
    pub rendered: u64,
    pub subdivided: u64,
    /// Rendered leaf × leaf pairs that project to more than a pixel, splatted into a coarser
    /// mip level (seed: "multi-pixel filling").
    pub multi_pixel: u64,
}

#[derive(Clone, Debug, PartialEq)]
pub struct TraversalResult {
    /// Maps of the view nodes that received renderings (allocated on demand).
    pub maps: BTreeMap<u32, DualParaboloidMap>,
    pub iterations: Vec<IterationCounts>,
    /// Every rendered (scene node, view node) pair, in traversal order.
    pub rendered: Vec<(u32, u32)>,
    pub res: u32,
}

/// Seed Fig. 3.4 for a pair: the scene node's bounding sphere ([`exact::cull`]), else the
/// tighter box of its leaves ([`exact::cull_box`]); and a leaf × point-view pair (which
/// renders without an equivalence test) by brute force's rule, the leaf's center
/// ([`exact::leaf_center_culled`]), so that a rendering is only made where it is valid.
pub fn cull(s: &SceneNode, v: &ViewNode) -> bool {
    exact::cull(s.center, s.radius, v.center, v.radius, v.normal, v.cos_theta, v.cos_phi)
        || (s.is_leaf()
            && is_point(v)
            && exact::leaf_center_culled(s.center, v.center, v.radius, v.normal, v.cos_theta, v.cos_phi))
        || exact::cull_box(
            s.box_lo(),
            s.box_hi(),
            v.center,
            v.radius,
            v.normal,
            v.cos_theta,
            v.cos_phi,
        )
}

/// Seed Fig. 3.6 for the dual paraboloid: the scene node's projected size from anywhere in
/// the view node ([`exact::projected_size`]) is below `pixel`, and the view cell is no larger
/// than the scene cell (the seed's validity condition, which the subdivision keeps). A shared
/// rendering may lie outside the frustum of some views that share it; the fusion leaves
/// every texel outside a view's frustum empty ([`super::fusion::texel_in_frustum`]), so each
/// view keeps only the part valid for it.
/// Leaf × leaf pairs are always rendered (they cannot subdivide); a view node of radius 0
/// counts as a leaf ([`is_point`]).
/// Returns (render, projected size in pixels).
pub fn equivalent(s: &SceneNode, v: &ViewNode, res: u32, pixel: f32) -> (bool, f32) {
    let size = exact::projected_size(s.center, s.radius, v.center, v.radius, res);
    let point = is_point(v);
    let leaves = s.is_leaf() && point;
    let shared = size < pixel && (point || v.side <= s.side);
    (leaves || shared, size)
}

/// A view node whose views all sit at one position (radius 0: a single view, or duplicates)
/// renders exactly like a leaf: subdividing it would only walk a chain of nodes with the same
/// views, and no parallax can arise, so the cell-size rule is moot.
pub fn is_point(v: &ViewNode) -> bool {
    v.is_leaf() || v.radius == 0.0
}

/// Where a rendered pair lands: leaf × leaf pairs larger than a pixel go to the mip level that
/// holds them (multi-pixel filling, seed Fig. 3.9); shared renderings are below a pixel.
pub fn render_level(s: &SceneNode, v: &ViewNode, res: u32) -> u32 {
    if s.is_leaf() && is_point(v) {
        exact::leaf_splat_level(s.center, s.side, v.center, v.radius, res)
    } else {
        0
    }
}

/// Seed Fig. 3.8 with cell sizes instead of levels: subdivide the scene node while its
/// children stay at least as large as the view node, else the view node; so the view cell
/// never exceeds the scene cell (for equal roots this alternates, view first, like DESIGN's
/// `s.level < v.level`).
fn subdivide_scene(s: &SceneNode, v: &ViewNode) -> bool {
    if s.is_leaf() {
        false
    } else if is_point(v) {
        true
    } else {
        s.side * 0.5 >= v.side
    }
}

/// MegaViews: the concurrent traversal from (scene root, view root), one iteration per level
/// of the double hierarchy, ping-ponging two queues. The scene is the expanded
/// [`super::SceneTree`] or the DAG itself ([`super::scene_dag::DagScene`]).
pub fn megaviews<S: SceneHierarchy>(
    scene: &S,
    views: &ViewTree,
    opts: &TraversalOptions,
) -> Result<TraversalResult, MegaViewsError> {
    megaviews_from(scene, views, opts, vec![(scene.root(), 0)])
}

fn megaviews_from<S: SceneHierarchy>(
    scene: &S,
    views: &ViewTree,
    opts: &TraversalOptions,
    seeds: Vec<(S::Entry, u32)>,
) -> Result<TraversalResult, MegaViewsError> {
    DualParaboloidMap::new(opts.res)?;
    let mut out = TraversalResult {
        maps: BTreeMap::new(),
        iterations: Vec::new(),
        rendered: Vec::new(),
        res: opts.res,
    };
    let mut queue = seeds;
    let mut next = Vec::new();
    let mut kids = Vec::with_capacity(8);
    while !queue.is_empty() {
        if queue.len() > opts.max_pairs {
            return Err(MegaViewsError::QueueOverflow {
                pairs: queue.len(),
                max: opts.max_pairs,
            });
        }
        let mut c = IterationCounts {
            pairs: queue.len() as u64,
            ..Default::default()
        };
        for &(se, vi) in &queue {
            let (s, v) = (&scene.node(&se), &views.nodes[vi as usize]);
            if opts.cull && cull(s, v) {
                c.culled += 1;
                continue;
            }
            let (render, _) = equivalent(s, v, opts.res, opts.pixel);
            if render {
                let vs = exact::sub3(s.center, v.center);
                let level = render_level(s, v, opts.res);
                let si = scene.id(&se);
                let map = out
                    .maps
                    .entry(vi)
                    .or_insert_with(|| DualParaboloidMap::new(opts.res).expect("checked"));
                map.splat_level(vs, exact::dot3(vs, vs).sqrt(), si, level);
                out.rendered.push((si, vi));
                c.rendered += 1;
                c.multi_pixel += (level > 0) as u64;
            } else {
                c.subdivided += 1;
                if subdivide_scene(s, v) {
                    kids.clear();
                    scene.children(&se, s, &mut kids);
                    next.extend(kids.iter().map(|&ch| (ch, vi)));
                } else {
                    next.extend(v.children().map(|ch| (se, ch)));
                }
            }
        }
        out.iterations.push(c);
        std::mem::swap(&mut queue, &mut next);
        next.clear();
    }
    Ok(out)
}

/// ManyLoDs [HREB11]: for each view separately, the traversal of the scene hierarchy
/// against that single view (a one-node view tree: radius 0, centered on the view).
/// Returns one map per view (caller order) and the pair counts summed per iteration.
pub fn manylods<S: SceneHierarchy>(
    scene: &S,
    views: &[View],
    opts: &TraversalOptions,
) -> Result<(Vec<DualParaboloidMap>, Vec<IterationCounts>), MegaViewsError> {
    check_views(views)?; // the same view checks as MegaViews
    let mut maps = Vec::with_capacity(views.len());
    let mut total: Vec<IterationCounts> = Vec::new();
    for v in views {
        let tree = ViewTree::single(v)?;
        let mut r = megaviews_from(scene, &tree, opts, vec![(scene.root(), 0)])?;
        for (i, c) in r.iterations.iter().enumerate() {
            if total.len() <= i {
                total.push(IterationCounts::default());
            }
            let t = &mut total[i];
            t.pairs += c.pairs;
            t.culled += c.culled;
            t.rendered += c.rendered;
            t.subdivided += c.subdivided;
            t.multi_pixel += c.multi_pixel;
        }
        maps.push(r.maps.remove(&0).unwrap_or(DualParaboloidMap::new(opts.res)?));
    }
    Ok((maps, total))
}

/// Whether a point at offset `vs` from a view is inside its frustum (cone of half angle φ).
pub fn in_frustum(v: &View, vs: Vec3) -> bool {
    exact::in_frustum(v.dir.normalize_or(Vec3::X), v.cos_phi(), v.phi >= PI, vs)
}

/// Brute force, the ground truth: every leaf voxel whose center is in a view's frustum is
/// splatted (center direction, distance) into that view's map, at the mip level its size
/// needs (the leaf × leaf rule of MegaViews with a view of radius 0). Caller order; the
/// map's source is the leaf's scene node. Views are normalized as the hierarchy does.
pub fn brute_force<S: SceneHierarchy>(
    scene: &S,
    views: &[View],
    res: u32,
) -> Result<Vec<DualParaboloidMap>, MegaViewsError> {
    let views = check_views(views)?;
    let leaves = scene.leaves();
    let mut maps = Vec::with_capacity(views.len());
    for v in &views {
        let mut m = DualParaboloidMap::new(res)?;
        for (ln, s) in &leaves {
            let ln = *ln;
            let vs = exact::sub3(s.center, v.pos);
            if exact::in_frustum(v.dir, v.cos_phi(), v.phi >= PI, vs) {
                let level = exact::leaf_splat_level(s.center, s.side, v.pos, 0.0, res);
                m.splat_level(vs, exact::dot3(vs, vs).sqrt(), ln, level);
            }
        }
        maps.push(m);
    }
    Ok(maps)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::passes::megaviews::view_tree::tests::{Rng, random_views};
    use crate::passes::megaviews::{Voxel, scene_tree::SceneTree};

    /// The (u, v) of a direction on its paraboloid and its hemisphere.
    fn uv(d: Vec3) -> (bool, f32, f32) {
        let d = d.normalize();
        let s = 1.0 + d.x.abs();
        (d.x >= 0.0, d.y / s, d.z / s)
    }

    /// Every pair the traversal renders without being forced (leaf × leaf) projects, from any
    /// sampled position in the view node's sphere, to at most `pixel` pixels per axis.
    #[test]
    fn equivalent_pairs_project_below_a_pixel_from_anywhere_in_the_view_node() {
        let mut rng = Rng(21);
        let voxels: Vec<Voxel> = (0..400)
            .map(|_| {
                let p = rng.v3(0.0, 63.999);
                Voxel {
                    pos: [p.x as u32, p.y as u32, p.z as u32],
                    color: Vec3::ONE,
                    normal: Vec3::Y,
                }
            })
            .collect();
        let scene = SceneTree::from_voxels(6, &voxels).unwrap();
        let views = random_views(&mut rng, 64, 20.0, 44.0);
        let tree = ViewTree::new(&views, 6).unwrap();
        let res = 16;
        let r = megaviews(&scene, &tree, &TraversalOptions::default()).unwrap();
        let mut checked = 0;
        for &(si, vi) in r.rendered.iter().step_by(7) {
            let (s, v) = (&scene.nodes[si as usize], &tree.nodes[vi as usize]);
            if s.is_leaf() && is_point(v) {
                continue; // forced: a leaf pair
            }
            assert!(v.side <= s.side || v.radius == 0.0);
            for _ in 0..8 {
                let eye = v.center + rng.v3(-1.0, 1.0).clamp_length_max(1.0) * v.radius;
                let pts: Vec<_> = (0..64)
                    .map(|_| uv(s.center + rng.v3(-1.0, 1.0).normalize_or(Vec3::X) * s.radius - eye))
                    .collect();
                if pts.iter().any(|p| p.0 != pts[0].0) {
                    continue; // straddles the two hemispheres
                }
                let span = |f: fn(&(bool, f32, f32)) -> f32| {
                    let (lo, hi) = pts
                        .iter()
                        .map(f)
                        .fold((f32::MAX, f32::MIN), |a, x| (a.0.min(x), a.1.max(x)));
                    (hi - lo) * res as f32 * 0.5
                };
                assert!(
                    span(|p| p.1) <= 1.0 + 1e-4 && span(|p| p.2) <= 1.0 + 1e-4,
                    "pair ({si}, {vi})"
                );
                checked += 1;
            }
        }
        assert!(checked > 100, "{checked}");
    }

    #[test]
    fn culling_removes_pairs_outside_narrow_frusta() {
        let scene = SceneTree::from_voxels(
            4,
            &[
                Voxel {
                    pos: [15, 8, 8],
                    color: Vec3::ONE,
                    normal: Vec3::X,
                },
                Voxel {
                    pos: [0, 8, 8],
                    color: Vec3::ONE,
                    normal: Vec3::X,
                },
            ],
        )
        .unwrap();
        // A narrow view looking at +x from the middle sees only the first voxel.
        let view = View {
            pos: Vec3::new(8.0, 8.5, 8.5),
            dir: Vec3::X,
            phi: 0.3,
        };
        let tree = ViewTree::new(&[view], 4).unwrap();
        let r = megaviews(&scene, &tree, &TraversalOptions::default()).unwrap();
        assert!(r.iterations.iter().map(|c| c.culled).sum::<u64>() > 0);
        assert!(r.rendered.iter().all(|&(s, _)| scene.nodes[s as usize].center.x > 8.0));
        let off = megaviews(
            &scene,
            &tree,
            &TraversalOptions {
                cull: false,
                ..Default::default()
            },
        )
        .unwrap();
        assert!(off.rendered.len() > r.rendered.len());
    }
}
