//! Queries and fusion (seed §3.3.2, "Image Queries").
//!
//! Our reading of the seed:
//! - A view node's map stores, per pixel, the distance from the node's *center* to the scene
//!   node rendered there ("we use the distance to the center of v_j as the depth value").
//! - A query (view, direction) maps the direction to its pixel, descends the view hierarchy
//!   from the root to the view's leaf and keeps the *last non-empty* value, i.e. the deepest
//!   node that has one ([`Fusion::SeedHoleFill`]).
//! - Fusion does the same for every pixel of every leaf view at once, top-down: the child's
//!   map wins, the parent only fills its holes.
//! - The depth correction "taking the actual positions of v and v_j into account": the value
//!   t stored by node v_j at pixel P stands for the point y = c_j + t·d_P (d_P = the pixel's
//!   center direction); the view at p gets |y − p|. Both the correction and the choice are
//!   made per view, so a query and the fused map agree exactly.
//!
//! - Texels outside a view's frustum stay empty ([`texel_in_frustum`]), in every method.
//!
//! [`Fusion::MinDepth`] is our variant for depth maps: the nearest corrected value along the
//! path wins (a near occluder shared at a coarse node is not hidden by a farther one found
//! deeper); its error bound against brute force is stated in the tests.

use glam::Vec3;

use std::f32::consts::PI;

use super::MegaViewsError;
use super::exact::{self, dot3};
use super::paraboloid::{DualParaboloidMap, EMPTY, direction_to_pixel, pixel_to_direction};
use super::traverse::TraversalResult;
use super::view_tree::{View, ViewTree, check_views};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fusion {
    /// The seed: deepest non-empty value along the root→leaf path.
    SeedHoleFill,
    /// The smallest corrected depth along the path.
    MinDepth,
}

/// One complete map per view with the view node each value came from.
#[derive(Clone, Debug, PartialEq)]
pub struct FusedMap {
    /// Corrected depths (to the view's own position); `source` = the scene node.
    pub map: DualParaboloidMap,
    /// View node whose map supplied each pixel (`u32::MAX` when empty).
    pub origin: Vec<u32>,
    /// Mip level of that node's map the value was pushed down from (0 = splatted there).
    pub level: Vec<u8>,
}

/// Depth stored by node `center` at `pixel`, corrected to a view at `pos` (op for op the
/// shader's): |c + t·d − p|.
pub fn corrected(center: Vec3, pixel: u32, depth: f32, pos: Vec3, res: u32) -> f32 {
    let d = pixel_to_direction(pixel, res);
    let y = Vec3::new(
        center.x + depth * d.x - pos.x,
        center.y + depth * d.y - pos.y,
        center.z + depth * d.z - pos.z,
    );
    dot3(y, y).sqrt()
}

/// (depth, scene node, view node, mip level) of pixel `pixel` for sorted view `sorted`; each
/// node map is read after the push of its coarser levels.
fn lookup(
    tree: &ViewTree,
    result: &TraversalResult,
    sorted: u32,
    pixel: u32,
    rule: Fusion,
) -> Option<(f32, u32, u32, u32)> {
    let pos = tree.views[sorted as usize].pos;
    let mut best: Option<(f32, u32, u32, u32)> = None;
    for n in tree.path(sorted) {
        let Some(m) = result.maps.get(&n) else { continue };
        let Some((t, source, level)) = m.pushed(pixel) else {
            continue;
        };
        let d = corrected(tree.nodes[n as usize].center, pixel, t, pos, result.res);
        let take = match (rule, best) {
            (_, None) | (Fusion::SeedHoleFill, _) => true,
            (Fusion::MinDepth, Some((b, ..))) => d < b,
        };
        if take {
            best = Some((d, source, n, level));
        }
    }
    best
}

/// Whether view `v` (checked: unit direction) sees texel `pixel`: its center direction is in
/// the view's frustum. A view's map is its rendering of its frustum only; every texel outside
/// is empty in every method's output. MegaViews shares a node's map among views whose frusta
/// differ (VPL hemispheres with other normals), and a value there that is valid for one view
/// must not appear in another's map outside its frustum, where brute force has none.
pub fn texel_in_frustum(v: &View, pixel: u32, res: u32) -> bool {
    exact::in_frustum(v.dir, v.cos_phi(), v.phi >= PI, pixel_to_direction(pixel, res))
}

/// A view's own map (ManyLoDs, brute force) as the fusion writes it: the push applied, the
/// texels outside the view's frustum empty. `view` is checked here as the hierarchy does.
pub fn view_map(map: &DualParaboloidMap, view: &View) -> Result<Vec<f32>, MegaViewsError> {
    let v = check_views(std::slice::from_ref(view))?[0];
    let mut depth = map.push_down().depth;
    for (p, d) in depth.iter_mut().enumerate() {
        if !texel_in_frustum(&v, p as u32, map.res) {
            *d = EMPTY;
        }
    }
    Ok(depth)
}

/// Query: the corrected depth and scene node seen by view `view` (caller index) in direction
/// `dir`, with the seed's rule (last non-empty value from the root down); `None` = empty, also
/// outside the view's frustum (as the fused map has it).
pub fn query(tree: &ViewTree, result: &TraversalResult, view: usize, dir: Vec3) -> Option<(f32, u32)> {
    let sorted = *tree.rank.get(view)?;
    let pixel = direction_to_pixel(dir, result.res);
    if !texel_in_frustum(&tree.views[sorted as usize], pixel, result.res) {
        return None;
    }
    lookup(tree, result, sorted, pixel, Fusion::SeedHoleFill).map(|(d, s, ..)| (d, s))
}

/// Fusion into one complete map per view, in the caller's view order.
pub fn fuse(tree: &ViewTree, result: &TraversalResult, rule: Fusion) -> Vec<FusedMap> {
    let res = result.res;
    (0..tree.views.len())
        .map(|caller| {
            let sorted = tree.rank[caller];
            let mut map = DualParaboloidMap::new(res).expect("res checked by the traversal");
            let mut origin = vec![u32::MAX; map.depth.len()];
            let mut levels = vec![0u8; map.depth.len()];
            let view = &tree.views[sorted as usize];
            for p in 0..map.depth.len() as u32 {
                if !texel_in_frustum(view, p, res) {
                    continue;
                }
                if let Some((d, s, n, l)) = lookup(tree, result, sorted, p, rule) {
                    map.depth[p as usize] = d;
                    map.source[p as usize] = s;
                    origin[p as usize] = n;
                    levels[p as usize] = l as u8;
                }
            }
            FusedMap {
                map,
                origin,
                level: levels,
            }
        })
        .collect()
}
