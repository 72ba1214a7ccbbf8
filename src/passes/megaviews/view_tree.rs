//! The view hierarchy (seed §3.3.1, Fig. 3.3): an octree over view positions, refined until
//! every leaf cell is at most `leaf_size` wide (the seed refines "down to the deepest level,
//! such that the view ends up in a leaf node"). Views are sorted by the octree (Morton order
//! of their leaf cell) so every node owns a contiguous range `offset..offset + count`.
//! Per node: a bounding sphere of its views' positions, a normal cone (n, θ) containing
//! their directions, and φ = the largest half field of view among them.

use glam::Vec3;

use super::MegaViewsError;
use super::octree::group_sorted;
use crate::voxel::morton;

/// One camera: position (grid units), view direction, half field of view φ (π = omni).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    pub pos: Vec3,
    pub dir: Vec3,
    pub phi: f32,
}

impl View {
    pub fn cos_phi(&self) -> f32 {
        self.phi.cos()
    }
    pub fn omni(pos: Vec3) -> View {
        View {
            pos,
            dir: Vec3::X,
            phi: std::f32::consts::PI,
        }
    }
}

/// One view node v_j = (p_j, n_j, θ_j, φ_j) with its bound.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewNode {
    /// Center of the bounding sphere (center of its views' bounding box); the node's map is
    /// rendered from here.
    pub center: Vec3,
    /// Largest distance from `center` to one of its views (0 for a single view).
    pub radius: f32,
    /// Octree cell side; the subdivision rule compares it with the scene node's.
    pub side: f32,
    pub level: u32,
    /// Cone axis n and half angle θ bounding the view directions.
    pub normal: Vec3,
    pub theta: f32,
    pub phi: f32,
    pub cos_theta: f32,
    pub cos_phi: f32,
    /// Views `offset..offset + count` of [`ViewTree::views`].
    pub offset: u32,
    pub count: u32,
    pub first_child: u32,
    pub child_mask: u8,
    pub parent: u32,
}

impl ViewNode {
    pub fn is_leaf(&self) -> bool {
        self.child_mask == 0
    }
    pub fn children(&self) -> impl Iterator<Item = u32> + '_ {
        (0..self.child_mask.count_ones()).map(move |r| self.first_child + r)
    }
}

/// TEMP shim until the GPU view tree lands.
pub fn check_views(views: &[View]) -> Result<Vec<View>, MegaViewsError> {
    let t = ViewTree::new(views, 1.0)?;
    let mut out = views.to_vec();
    for (si, &ci) in t.order.iter().enumerate() {
        out[ci as usize] = t.views[si];
    }
    Ok(out)
}

/// The view hierarchy; node 0 is the root.
#[derive(Clone, Debug, PartialEq)]
pub struct ViewTree {
    pub nodes: Vec<ViewNode>,
    /// Views sorted by the octree (directions normalized).
    pub views: Vec<View>,
    /// `order[i]`: index in the caller's array of sorted view i.
    pub order: Vec<u32>,
    /// `rank[i]`: sorted index of the caller's view i (inverse of `order`).
    pub rank: Vec<u32>,
    /// Leaf node of each sorted view.
    pub leaf_of: Vec<u32>,
    pub depth: u32,
}

impl ViewTree {
    /// Checks the views and builds the octree with leaf cells of at most `leaf_size`.
    pub fn new(views: &[View], leaf_size: f32) -> Result<ViewTree, MegaViewsError> {
        if views.is_empty() {
            return Err(MegaViewsError::NoViews);
        }
        if !(leaf_size.is_finite() && leaf_size > 0.0) {
            return Err(MegaViewsError::BadLeafSize(leaf_size));
        }
        let mut clean = Vec::with_capacity(views.len());
        for (index, v) in views.iter().enumerate() {
            if !v.pos.is_finite() {
                return Err(MegaViewsError::NonFinite {
                    index,
                    what: "position",
                });
            }
            if !v.dir.is_finite() {
                return Err(MegaViewsError::NonFinite {
                    index,
                    what: "direction",
                });
            }
            if !(v.phi > 0.0 && v.phi <= std::f32::consts::PI) {
                return Err(MegaViewsError::BadFov { index, phi: v.phi });
            }
            let dir = v.dir.try_normalize().ok_or(MegaViewsError::ZeroDirection { index })?;
            clean.push(View { dir, ..*v });
        }
        let lo = clean.iter().fold(Vec3::INFINITY, |a, v| a.min(v.pos));
        let hi = clean.iter().fold(Vec3::NEG_INFINITY, |a, v| a.max(v.pos));
        let extent = (hi - lo).max_element();
        let mut depth = 0;
        while leaf_size * (1u64 << depth) as f32 <= extent {
            depth += 1;
            if depth > 21 {
                return Err(MegaViewsError::ViewsTooSpread {
                    extent,
                    leaf: leaf_size,
                });
            }
        }
        let cells_max = (1u32 << depth) - 1;
        let mut keyed: Vec<(u64, u32)> = clean
            .iter()
            .enumerate()
            .map(|(i, v)| {
                let c = |x: f32| ((x / leaf_size).floor().max(0.0) as u32).min(cells_max);
                (
                    morton::encode(c(v.pos.x - lo.x), c(v.pos.y - lo.y), c(v.pos.z - lo.z)),
                    i as u32,
                )
            })
            .collect();
        keyed.sort_unstable();
        let codes: Vec<u64> = keyed.iter().map(|k| k.0).collect();
        let order: Vec<u32> = keyed.iter().map(|k| k.1).collect();
        let sorted: Vec<View> = order.iter().map(|&i| clean[i as usize]).collect();

        let groups = group_sorted(&codes, depth);
        let mut leaf_of = vec![0u32; sorted.len()];
        let nodes = groups
            .iter()
            .enumerate()
            .map(|(ni, g)| {
                let vs = &sorted[g.begin as usize..g.end as usize];
                let a = vs.iter().fold(Vec3::INFINITY, |a, v| a.min(v.pos));
                let b = vs.iter().fold(Vec3::NEG_INFINITY, |a, v| a.max(v.pos));
                let center = (a + b) * 0.5;
                let radius = vs.iter().map(|v| (v.pos - center).length()).fold(0.0, f32::max);
                // Cone axis: the mean direction; θ from the views themselves (tight, O(n·depth)).
                let (normal, theta) = match vs.iter().map(|v| v.dir).sum::<Vec3>().try_normalize() {
                    Some(n) => {
                        let t = vs
                            .iter()
                            .map(|v| n.dot(v.dir).clamp(-1.0, 1.0).acos())
                            .fold(0.0, f32::max);
                        (n, t)
                    }
                    None => (Vec3::X, std::f32::consts::PI),
                };
                let phi = vs.iter().map(|v| v.phi).fold(0.0, f32::max);
                if g.child_mask == 0 {
                    for l in &mut leaf_of[g.begin as usize..g.end as usize] {
                        *l = ni as u32;
                    }
                }
                ViewNode {
                    center,
                    radius,
                    side: leaf_size * (1u64 << (depth - g.level)) as f32,
                    level: g.level,
                    normal,
                    theta,
                    phi,
                    cos_theta: theta.cos(),
                    cos_phi: vs.iter().map(|v| v.cos_phi()).fold(1.0, f32::min),
                    offset: g.begin,
                    count: g.end - g.begin,
                    first_child: g.first_child,
                    child_mask: g.child_mask,
                    parent: g.parent,
                }
            })
            .collect();
        let mut rank = vec![0u32; order.len()];
        for (sorted_index, &caller) in order.iter().enumerate() {
            rank[caller as usize] = sorted_index as u32;
        }
        Ok(ViewTree {
            nodes,
            views: sorted,
            order,
            rank,
            leaf_of,
            depth,
        })
    }

    /// TEMP shim: a one-node tree at the view (ManyLoDs).
    pub fn single(view: &View) -> Result<ViewTree, MegaViewsError> {
        let v = check_views(std::slice::from_ref(view))?[0];
        Ok(ViewTree {
            nodes: vec![ViewNode {
                center: v.pos,
                radius: 0.0,
                side: 1.0,
                level: 0,
                normal: v.dir,
                theta: 0.0,
                phi: v.phi,
                cos_theta: 1.0,
                cos_phi: v.cos_phi(),
                offset: 0,
                count: 1,
                first_child: 0,
                child_mask: 0,
                parent: u32::MAX,
            }],
            views: vec![v],
            order: vec![0],
            rank: vec![0],
            leaf_of: vec![0],
            depth: 0,
        })
    }

    /// Node indices from the root down to the leaf of sorted view `view`.
    pub fn path(&self, view: u32) -> Vec<u32> {
        let mut p = vec![self.leaf_of[view as usize]];
        while let Some(&n) = p.last() {
            let parent = self.nodes[n as usize].parent;
            if parent == u32::MAX {
                break;
            }
            p.push(parent);
        }
        p.reverse();
        p
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Small deterministic generator for the tests (xorshift).
    pub(crate) struct Rng(pub u64);
    impl Rng {
        pub(crate) fn f(&mut self) -> f32 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            (self.0 >> 40) as f32 / (1u64 << 24) as f32
        }
        pub(crate) fn v3(&mut self, lo: f32, hi: f32) -> Vec3 {
            Vec3::new(self.f(), self.f(), self.f()) * (hi - lo) + lo
        }
    }

    pub(crate) fn random_views(rng: &mut Rng, n: usize, lo: f32, hi: f32) -> Vec<View> {
        (0..n)
            .map(|i| View {
                pos: rng.v3(lo, hi),
                dir: rng.v3(-1.0, 1.0) + Vec3::X * 0.01,
                phi: [std::f32::consts::PI, std::f32::consts::FRAC_PI_2, 0.6][i % 3],
            })
            .collect()
    }

    #[test]
    fn every_view_once_and_nodes_bound_their_views() {
        let mut rng = Rng(7);
        let views = random_views(&mut rng, 300, 0.0, 16.0);
        let t = ViewTree::new(&views, 1.0).unwrap();
        let mut seen = t.order.clone();
        seen.sort_unstable();
        assert_eq!(seen, (0..300).collect::<Vec<u32>>());
        assert_eq!(t.nodes[0].count, 300);
        for n in &t.nodes {
            let vs = &t.views[n.offset as usize..(n.offset + n.count) as usize];
            for v in vs {
                assert!((v.pos - n.center).length() <= n.radius + 1e-4);
                assert!(n.normal.dot(v.dir).clamp(-1.0, 1.0).acos() <= n.theta + 1e-4);
                assert!(v.phi <= n.phi);
            }
            // The children partition the node's range.
            if !n.is_leaf() {
                let sum: u32 = n.children().map(|c| t.nodes[c as usize].count).sum();
                assert_eq!(sum, n.count);
            } else {
                assert!(n.side <= 1.0);
            }
        }
        for (i, &l) in t.leaf_of.iter().enumerate() {
            let n = &t.nodes[l as usize];
            assert!(n.is_leaf() && n.offset as usize <= i && i < (n.offset + n.count) as usize);
        }
    }

    #[test]
    fn bad_views_are_clear_errors() {
        assert_eq!(ViewTree::new(&[], 1.0), Err(MegaViewsError::NoViews));
        let nan = View::omni(Vec3::new(f32::NAN, 0.0, 0.0));
        assert_eq!(
            ViewTree::new(&[View::omni(Vec3::ZERO), nan], 1.0),
            Err(MegaViewsError::NonFinite {
                index: 1,
                what: "position"
            })
        );
        let zero = View {
            dir: Vec3::ZERO,
            ..View::omni(Vec3::ZERO)
        };
        assert_eq!(
            ViewTree::new(&[zero], 1.0),
            Err(MegaViewsError::ZeroDirection { index: 0 })
        );
        assert!(matches!(
            ViewTree::new(
                &[View {
                    phi: 4.0,
                    ..View::omni(Vec3::ZERO)
                }],
                1.0
            ),
            Err(MegaViewsError::BadFov { .. })
        ));
        assert_eq!(
            ViewTree::new(&[View::omni(Vec3::ZERO)], 0.0),
            Err(MegaViewsError::BadLeafSize(0.0))
        );
        let far = [View::omni(Vec3::ZERO), View::omni(Vec3::splat(1e30))];
        assert!(matches!(
            ViewTree::new(&far, 1.0),
            Err(MegaViewsError::ViewsTooSpread { .. })
        ));
    }
}
