//! The view hierarchy (seed §3.3.1, Fig. 3.3): an octree over view positions on the scene
//! grid [0, 2^levels)³ (grid units), refined to the scene's voxel: every leaf cell is one grid
//! unit and every leaf is at depth `levels` (fixed, not data dependent), so a view node of
//! level l has the side 2^(levels − l) of a scene node of the same level. Grids of more than
//! [`MAX_LEVELS`] levels (DAG scenes up to 17) stop the tree at depth [`MAX_LEVELS`]: its
//! leaf cells are 2^(levels − 11) grid units, and a leaf holding views at several positions
//! is a view node of nonzero radius (its renderings are shared and corrected by the fusion). Views are sorted by
//! (Morton code of their leaf cell `floor(pos)`, caller index), so every node owns a contiguous
//! range `offset..offset + count`; nodes are the distinct code prefixes of each level,
//! breadth first, children contiguous ([`group_sorted`]).
//!
//! Per node: a bounding sphere of its views' positions, a normal cone (n, cos θ) containing
//! their directions and cos φ = the cosine of the largest half field of view among them. Every
//! node value is a min/max over the node's views of terms computed with +, −, ×, / and sqrt
//! only, in a fixed operation order, so any evaluation order (the GPU build of
//! `gpu_view_tree.rs`) gives the same bits:
//! - center = (lo + hi)·0.5 of the bounding box of the positions, radius = max |pos − center|
//!   (`sqrt(dx·dx + dy·dy + dz·dz)`, in that order);
//! - m = (dlo + dhi)·0.5 of the bounding box of the directions, n = m·(1 / |m|) (+X and
//!   cos θ = −1 when |m| = 0), cos θ = min n·d (`n.x·d.x + n.y·d.y + n.z·d.z`) clamped to
//!   [−1, 1];
//! - cos φ = min over the views of [`View::cos_phi`] (computed once per view on the CPU).
//!
//! Min and max use the IEEE total order (−0 < +0), as the GPU's order-preserving integer
//! keys do. The checked views ([`check_views`]) have normalized directions, and position and
//! direction components of magnitude below [`SNAP`] set to +0: then no intermediate above is
//! subnormal (|d| ≥ 2^−44, |n_i·d_i| ≥ 2^−89 when nonzero), so devices that flush
//! subnormals to zero still compute the same bits.

use glam::Vec3;

use super::MegaViewsError;
use super::octree::group_sorted;
use crate::voxel::morton;

/// Largest depth of a view tree: the Morton code of a leaf cell (3·depth bits) and the
/// caller index (31 bits) share the GPU build's 64-bit sort key.
pub const MAX_LEVELS: u32 = 11;

/// Largest grid of a view tree (the DAG scene's largest, 128K³).
pub const MAX_GRID_LEVELS: u32 = 17;

/// The depth of a view tree over a 2^levels grid, and the shift from grid units to its leaf
/// cells.
pub fn depth_and_shift(levels: u32) -> (u32, u32) {
    let depth = levels.min(MAX_LEVELS);
    (depth, levels - depth)
}

/// Position and direction components of smaller magnitude (2^−20 grid units) are snapped to
/// +0 by [`check_views`] (see the module doc).
pub const SNAP: f32 = 1.0 / (1u32 << 20) as f32;

/// Direction components of smaller magnitude (2^−60) are set to +0 before the direction is
/// normalized, so that its squared length is 0 or a normal float: a device that flushes
/// subnormal products then normalizes to the same bits (glsl/megaviews/view_check.comp).
pub const TINY_DIRECTION: f32 = 1.0 / (1u64 << 60) as f32;

/// One camera: position (grid units), view direction, half field of view φ (π = omni).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    pub pos: Vec3,
    pub dir: Vec3,
    pub phi: f32,
}

impl View {
    pub fn omni(pos: Vec3) -> View {
        View {
            pos,
            dir: Vec3::X,
            phi: std::f32::consts::PI,
        }
    }

    /// cos φ, computed once per view on the CPU (the GPU evaluates no transcendental).
    pub fn cos_phi(&self) -> f32 {
        self.phi.cos()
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
    /// Octree cell side 2^(levels − level) (leaf cells: 1); the subdivision rule compares it
    /// with the scene node's.
    pub side: f32,
    pub level: u32,
    /// Cone axis n and cosine of the half angle θ bounding the view directions.
    pub normal: Vec3,
    pub cos_theta: f32,
    /// cos φ of the widest view of the node (min of their cos φ).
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

/// The view hierarchy; node 0 is the root.
#[derive(Clone, Debug, PartialEq)]
pub struct ViewTree {
    pub nodes: Vec<ViewNode>,
    /// Views sorted by the octree (checked: directions normalized, see [`check_views`]).
    pub views: Vec<View>,
    /// `order[i]`: index in the caller's array of sorted view i.
    pub order: Vec<u32>,
    /// `rank[i]`: sorted index of the caller's view i (inverse of `order`).
    pub rank: Vec<u32>,
    /// Leaf node of each sorted view.
    pub leaf_of: Vec<u32>,
    /// Depth of every leaf (= `levels` up to [`MAX_LEVELS`]; 0 for [`ViewTree::single`]).
    pub depth: u32,
}

/// Checks the views (at least one; finite position and direction, nonzero direction,
/// φ in (0, π]) and returns them with normalized directions (glam `try_normalize`, after
/// components below [`TINY_DIRECTION`] are set to +0) and components of magnitude below
/// [`SNAP`] set to +0. Needs no grid: ManyLoDs and brute force
/// use it as is.
pub fn check_views(views: &[View]) -> Result<Vec<View>, MegaViewsError> {
    if views.is_empty() {
        return Err(MegaViewsError::NoViews);
    }
    let snap = |v: Vec3| v.map(|c| if c.abs() < SNAP { 0.0 } else { c });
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
        let dir = v
            .dir
            .map(|c| if c.abs() < TINY_DIRECTION { 0.0 } else { c })
            .try_normalize()
            .ok_or(MegaViewsError::ZeroDirection { index })?;
        clean.push(View {
            pos: snap(v.pos),
            dir: snap(dir),
            phi: v.phi,
        });
    }
    Ok(clean)
}

/// Morton code of the leaf cell `floor(pos)` of a checked view inside the grid.
pub fn leaf_code(pos: Vec3, shift: u32) -> u64 {
    let c = |x: f32| (x.floor() as u32) >> shift;
    morton::encode(c(pos.x), c(pos.y), c(pos.z))
}

/// Minimum and maximum in the IEEE total order (−0 < +0), as the GPU's integer keys.
fn tmin(a: f32, b: f32) -> f32 {
    if b.total_cmp(&a).is_lt() { b } else { a }
}
fn tmax(a: f32, b: f32) -> f32 {
    if b.total_cmp(&a).is_gt() { b } else { a }
}
fn vmin(a: Vec3, b: Vec3) -> Vec3 {
    Vec3::new(tmin(a.x, b.x), tmin(a.y, b.y), tmin(a.z, b.z))
}
fn vmax(a: Vec3, b: Vec3) -> Vec3 {
    Vec3::new(tmax(a.x, b.x), tmax(a.y, b.y), tmax(a.z, b.z))
}

/// The bound of a node over its (checked, non-empty) views, exactly as the module doc says:
/// (center, radius, normal, cos θ, cos φ).
fn node_bound(vs: &[View]) -> (Vec3, f32, Vec3, f32, f32) {
    let (mut lo, mut hi) = (vs[0].pos, vs[0].pos);
    let (mut dlo, mut dhi) = (vs[0].dir, vs[0].dir);
    let mut cos_phi = vs[0].cos_phi();
    for v in &vs[1..] {
        lo = vmin(lo, v.pos);
        hi = vmax(hi, v.pos);
        dlo = vmin(dlo, v.dir);
        dhi = vmax(dhi, v.dir);
        cos_phi = tmin(cos_phi, v.cos_phi());
    }
    let center = (lo + hi) * 0.5;
    let radius = vs.iter().fold(0.0, |r, v| {
        let d = v.pos - center;
        tmax(r, (d.x * d.x + d.y * d.y + d.z * d.z).sqrt())
    });
    let m = (dlo + dhi) * 0.5;
    let len = (m.x * m.x + m.y * m.y + m.z * m.z).sqrt();
    let same = |a: Vec3, b: Vec3| a.to_array().map(f32::to_bits) == b.to_array().map(f32::to_bits);
    let (normal, cos_theta) = if same(dlo, dhi) {
        // Every view looks along one direction: the cone is that direction exactly, so a
        // node of one view decides as brute force does (exact::leaf_center_culled).
        (dlo, 1.0)
    } else if len == 0.0 || !len.is_finite() {
        (Vec3::X, -1.0)
    } else {
        let n = m * (1.0 / len);
        let c = vs[1..].iter().fold(dot(n, vs[0].dir), |c, v| tmin(c, dot(n, v.dir)));
        (n, c.clamp(-1.0, 1.0))
    };
    (center, radius, normal, cos_theta, cos_phi)
}

/// `n.x·d.x + n.y·d.y + n.z·d.z`, in that order.
fn dot(n: Vec3, d: Vec3) -> f32 {
    n.x * d.x + n.y * d.y + n.z * d.z
}

impl ViewTree {
    /// The input checks of [`ViewTree::new`] (also run by the GPU upload): `levels` in
    /// 1..=[`MAX_GRID_LEVELS`], [`check_views`], every position inside [0, 2^levels)³.
    /// Returns the checked views.
    pub fn check(views: &[View], levels: u32) -> Result<Vec<View>, MegaViewsError> {
        if !(1..=MAX_GRID_LEVELS).contains(&levels) {
            return Err(MegaViewsError::BadViewLevels(levels));
        }
        let clean = check_views(views)?;
        let size = (1u32 << levels) as f32;
        for (index, v) in views.iter().enumerate() {
            if !v.pos.to_array().iter().all(|&c| (0.0..size).contains(&c)) {
                return Err(MegaViewsError::ViewOutside {
                    index,
                    pos: v.pos.to_array(),
                    levels,
                });
            }
        }
        Ok(clean)
    }

    /// Checks the views and builds the octree over the scene grid [0, 2^levels)³ with leaf
    /// cells of one grid unit at depth `levels` (of 2^(levels − 11) at depth 11 beyond).
    pub fn new(views: &[View], levels: u32) -> Result<ViewTree, MegaViewsError> {
        let clean = Self::check(views, levels)?;
        let (depth, shift) = depth_and_shift(levels);
        let mut keyed: Vec<(u64, u32)> = clean
            .iter()
            .enumerate()
            .map(|(i, v)| (leaf_code(v.pos, shift), i as u32))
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
                let (center, radius, normal, cos_theta, cos_phi) =
                    node_bound(&sorted[g.begin as usize..g.end as usize]);
                if g.child_mask == 0 {
                    for l in &mut leaf_of[g.begin as usize..g.end as usize] {
                        *l = ni as u32;
                    }
                }
                ViewNode {
                    center,
                    radius,
                    side: (1u32 << (levels - g.level)) as f32,
                    level: g.level,
                    normal,
                    cos_theta,
                    cos_phi,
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

    /// A one-node tree for a single view (ManyLoDs): a leaf of side 1 centered on the view,
    /// radius 0, normal = its direction, cos θ = 1.
    pub fn single(view: &View) -> Result<ViewTree, MegaViewsError> {
        let v = check_views(std::slice::from_ref(view))?[0];
        Ok(ViewTree {
            nodes: vec![ViewNode {
                center: v.pos,
                radius: 0.0,
                side: 1.0,
                level: 0,
                normal: v.dir,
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

    /// Every sorted view is inside its nodes' bounds, exactly (the bound is a min/max of the
    /// same expressions).
    fn check_bounds(t: &ViewTree, levels: u32) {
        for (ni, n) in t.nodes.iter().enumerate() {
            assert_eq!(n.side, (1u32 << (levels - n.level)) as f32);
            let vs = &t.views[n.offset as usize..(n.offset + n.count) as usize];
            for v in vs {
                let d = v.pos - n.center;
                assert!((d.x * d.x + d.y * d.y + d.z * d.z).sqrt() <= n.radius, "node {ni}");
                assert!((v.pos - n.center).length() <= n.radius + 1e-4);
                // A node of one direction has that direction as its cone (cos θ = 1), which
                // the rounded dot product of a unit vector with itself may fall just below.
                let own =
                    n.cos_theta == 1.0 && n.normal.to_array().map(f32::to_bits) == v.dir.to_array().map(f32::to_bits);
                if !own {
                    assert!(dot(n.normal, v.dir) >= n.cos_theta, "node {ni}");
                    assert!(n.normal.dot(v.dir).clamp(-1.0, 1.0).acos() <= n.cos_theta.acos() + 1e-4);
                }
                assert!(v.cos_phi() >= n.cos_phi && v.phi <= n.cos_phi.acos() + 1e-6);
            }
            // Some view attains each bound.
            assert!(vs.iter().any(|v| v.cos_phi() == n.cos_phi));
            assert!(n.radius == 0.0 || vs.iter().any(|v| (v.pos - n.center).length() >= n.radius * 0.999));
            // The children partition the node's range.
            if !n.is_leaf() {
                let sum: u32 = n.children().map(|c| t.nodes[c as usize].count).sum();
                assert_eq!(sum, n.count);
                assert_eq!(t.nodes[n.first_child as usize].offset, n.offset);
                assert!(n.children().all(|c| t.nodes[c as usize].parent == ni as u32));
            } else {
                assert_eq!((n.level, n.side), (levels, 1.0));
                // One leaf cell: every view of it has the same floor(pos).
                assert!(vs.iter().all(|v| v.pos.floor() == vs[0].pos.floor()));
            }
        }
        for (i, &l) in t.leaf_of.iter().enumerate() {
            let n = &t.nodes[l as usize];
            assert!(n.is_leaf() && n.offset as usize <= i && i < (n.offset + n.count) as usize);
        }
    }

    #[test]
    fn every_view_once_and_nodes_bound_their_views() {
        let mut rng = Rng(7);
        for (levels, n) in [(4, 300), (6, 1000), (1, 17)] {
            let size = (1u32 << levels) as f32;
            let views = random_views(&mut rng, n, 0.0, size * 0.9999);
            let t = ViewTree::new(&views, levels).unwrap();
            let mut seen = t.order.clone();
            seen.sort_unstable();
            assert_eq!(seen, (0..n as u32).collect::<Vec<u32>>());
            assert_eq!(t.depth, levels);
            assert_eq!(t.nodes[0].count, n as u32);
            assert_eq!(t.nodes[0].side, size);
            for (caller, &r) in t.rank.iter().enumerate() {
                assert_eq!(t.order[r as usize] as usize, caller);
            }
            // Sorted by (leaf code, caller index).
            assert!(
                t.order
                    .windows(2)
                    .zip(t.views.windows(2))
                    .all(|(o, v)| { (leaf_code(v[0].pos, 0), o[0]) < (leaf_code(v[1].pos, 0), o[1]) })
            );
            check_bounds(&t, levels);
        }
    }

    #[test]
    fn nodes_do_not_depend_on_the_input_order() {
        let mut rng = Rng(3);
        let mut views = random_views(&mut rng, 200, 4.0, 9.0);
        views.extend_from_within(..50); // duplicates
        let a = ViewTree::new(&views, 5).unwrap();
        views.reverse();
        let b = ViewTree::new(&views, 5).unwrap();
        assert_eq!(a.nodes, b.nodes);
        check_bounds(&a, 5);
    }

    #[test]
    fn one_cell_and_degenerate_cones() {
        // All views in one cell; two opposite directions give m = 0: normal +X, cos θ = −1.
        let p = Vec3::new(3.25, 2.25, 6.25);
        let views = [
            View {
                pos: p,
                dir: Vec3::Z,
                phi: 0.6,
            },
            View {
                pos: p + 0.5,
                dir: -Vec3::Z,
                phi: std::f32::consts::FRAC_PI_2,
            },
        ];
        let t = ViewTree::new(&views, 3).unwrap();
        assert_eq!(t.nodes.len(), 4);
        assert!(
            t.nodes
                .iter()
                .all(|n| n.count == 2 && n.normal == Vec3::X && n.cos_theta == -1.0)
        );
        assert_eq!(t.nodes[0].center, p + 0.25);
        check_bounds(&t, 3);
        let s = ViewTree::single(&views[0]).unwrap();
        assert_eq!(s.nodes.len(), 1);
        let n = s.nodes[0];
        assert!(n.is_leaf() && n.radius == 0.0 && n.cos_theta == 1.0 && n.side == 1.0 && n.center == p);
        assert_eq!(n.cos_phi, 0.6f32.cos());
    }

    #[test]
    fn checked_views_are_normalized_and_snapped() {
        let v = View {
            pos: Vec3::new(1e-9, -0.0, 2.0),
            dir: Vec3::new(3.0, 1e-8, -4.0),
            phi: 1.0,
        };
        let c = check_views(&[v]).unwrap()[0];
        assert_eq!(c.pos.to_array().map(f32::to_bits), [0, 0, 2.0f32.to_bits()]);
        assert_eq!(c.dir.to_array().map(f32::to_bits)[1], 0);
        assert!((c.dir.length() - 1.0).abs() < 1e-6);
    }

    /// Past 11 levels the tree stops at depth 11 with leaf cells of 2^(levels − 11) units.
    #[test]
    fn grids_past_eleven_levels_have_coarser_leaves() {
        let mut rng = Rng(3);
        let views = random_views(&mut rng, 500, 0.0, 8191.0);
        let t = ViewTree::new(&views, 13).unwrap();
        assert_eq!(t.depth, 11);
        for n in &t.nodes {
            assert_eq!(n.side, (1u32 << (13 - n.level)) as f32);
            let lo = (n.center / n.side).floor() * n.side;
            for v in &t.views[n.offset as usize..(n.offset + n.count) as usize] {
                assert!((v.pos - n.center).length() <= n.radius * (1.0 + 1e-6) + 1e-3);
                assert!(v.pos.cmpge(lo).all() && v.pos.cmplt(lo + n.side).all() || n.level == 0);
            }
        }
        assert!(
            t.nodes
                .iter()
                .filter(|n| n.is_leaf())
                .all(|n| n.level == 11 && n.side == 4.0)
        );
    }

    #[test]
    fn bad_views_are_clear_errors() {
        assert_eq!(ViewTree::new(&[], 4), Err(MegaViewsError::NoViews));
        let nan = View::omni(Vec3::new(f32::NAN, 0.0, 0.0));
        assert_eq!(
            ViewTree::new(&[View::omni(Vec3::ZERO), nan], 4),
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
            ViewTree::new(&[zero], 4),
            Err(MegaViewsError::ZeroDirection { index: 0 })
        );
        assert!(matches!(
            ViewTree::new(
                &[View {
                    phi: 4.0,
                    ..View::omni(Vec3::ZERO)
                }],
                4
            ),
            Err(MegaViewsError::BadFov { .. })
        ));
        for levels in [0, 18] {
            assert_eq!(
                ViewTree::new(&[View::omni(Vec3::ZERO)], levels),
                Err(MegaViewsError::BadViewLevels(levels))
            );
        }
        for pos in [Vec3::new(0.0, 16.0, 1.0), Vec3::new(-1e-3, 1.0, 1.0), Vec3::splat(1e30)] {
            let views = [View::omni(Vec3::ONE), View::omni(pos)];
            assert_eq!(
                ViewTree::new(&views, 4),
                Err(MegaViewsError::ViewOutside {
                    index: 1,
                    pos: pos.to_array(),
                    levels: 4
                })
            );
        }
        let msg = MegaViewsError::ViewOutside {
            index: 1,
            pos: [0.0, 16.0, 1.0],
            levels: 4,
        }
        .to_string();
        assert!(msg.contains("view 1") && msg.contains("2^4"), "{msg}");
        assert!(ViewTree::new(&[View::omni(Vec3::splat(15.999))], 4).is_ok());
        assert_eq!(check_views(&[]), Err(MegaViewsError::NoViews));
        assert!(ViewTree::single(&zero).is_err());
    }
}
