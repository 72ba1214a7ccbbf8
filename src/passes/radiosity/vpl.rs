//! VPL generation, CPU reference (the GPU twin is glsl/radiosity/vpl.comp): light rays from
//! a directional light or a spot light into the DAG, one VPL per hit and per bounce. The
//! rules are in the module doc of [`super`]; the numbers that define them are computed here
//! once ([`LightFrame`]) and handed to the GPU as they are, so both trace the same rays.

use glam::{UVec3, Vec3};

use super::{MAX_VIEWS, RadiosityError, bad, non_negative};
use crate::dag::Dag;
use crate::dag::attr::{unpack_color, unpack_normal};
use crate::dag::trace::{cosine_dir, sample};
use crate::passes::megaviews::View;

/// A spot light's place and cone; its axis is `-Light::to_light`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Spot {
    /// Position, grid units (it may lie outside the grid).
    pub pos: Vec3,
    /// Half angle of the cone in radians, in (0, π] (π: a point light).
    pub half_angle: f32,
}

/// The light of a frame.
/// - Without `spot`: a directional light (a sun); `to_light` is the unit direction towards
///   it and `color` the irradiance (linear RGB) it gives a surface facing it.
/// - With `spot`: a spot light at `spot.pos` shining along `-to_light` inside its cone (a
///   hard edge); `color` is its radiant intensity, i.e. the irradiance it gives a facing
///   surface at distance d is color / d² (grid units).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Light {
    pub to_light: Vec3,
    pub color: Vec3,
    pub spot: Option<Spot>,
}

impl Default for Light {
    fn default() -> Self {
        Self {
            to_light: Vec3::new(0.4, 0.8, 0.3).normalize(),
            color: Vec3::ONE,
            spot: None,
        }
    }
}

/// The light as seen from one surface point (see [`Light::towards`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightSample {
    /// Unit direction from the point towards the light.
    pub dir: Vec3,
    /// Distance to the light (+inf for a sun): a shadow ray hit nearer than it occludes.
    pub dist: f32,
    /// Irradiance factor of a facing surface: 1 for a sun, 1 / max(d², 1) for a spot, 0
    /// outside the spot's cone.
    pub scale: f32,
}

impl Light {
    /// A spot at `pos` shining along `axis` (any length) with cone half angle `half_angle`.
    pub fn spot(pos: Vec3, axis: Vec3, half_angle: f32, intensity: Vec3) -> Light {
        Light {
            to_light: -axis,
            color: intensity,
            spot: Some(Spot { pos, half_angle }),
        }
    }

    /// The light with a unit direction, or a clear error (NaN, zero direction, negative
    /// color, a spot's position not finite or its angle outside (0, π]).
    pub fn checked(&self) -> Result<Light, RadiosityError> {
        if !self.to_light.is_finite() {
            return bad("light direction", self.to_light, "finite");
        }
        let Some(to_light) = self.to_light.try_normalize() else {
            return bad("light direction", self.to_light, "a non-zero vector");
        };
        if !(self.color.is_finite() && self.color.min_element() >= 0.0) {
            return bad("light color", self.color, "finite and ≥ 0 per channel");
        }
        if let Some(s) = &self.spot {
            if !s.pos.is_finite() {
                return bad("spot position", s.pos, "finite");
            }
            if !(s.half_angle > 0.0 && s.half_angle <= std::f32::consts::PI) {
                return bad("spot half angle", s.half_angle, "in (0, π] radians");
            }
        }
        Ok(Light { to_light, ..*self })
    }

    /// Direction, distance and irradiance factor of the light at `x` (`self` checked).
    pub fn towards(&self, x: Vec3) -> LightSample {
        let Some(s) = &self.spot else {
            return LightSample {
                dir: self.to_light,
                dist: f32::INFINITY,
                scale: 1.0,
            };
        };
        let l = s.pos - x;
        let d2 = l.length_squared();
        let dist = d2.sqrt();
        let dir = if dist > 0.0 { l / dist } else { self.to_light };
        // Inside the cone when the angle between the axis (−to_light) and x − pos is ≤ α.
        let inside = dir.dot(self.to_light) >= s.half_angle.cos();
        LightSample {
            dir,
            dist,
            scale: if inside { 1.0 / d2.max(1.0) } else { 0.0 },
        }
    }
}

/// What [`generate_vpls_cpu`] and the GPU generation need.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VplOptions {
    pub light: Light,
    /// VPL budget: s × s light rays with s = ⌊√(vpl_count / bounces)⌋.
    pub vpl_count: u32,
    /// VPLs per light ray at most (1..=4): the hit, then one per bounce.
    pub bounces: u32,
    /// Offset of a VPL from its hit point along the normal (grid units).
    pub push_off: f32,
    /// VPL buffer capacity (default `vpl_count`); the rest is counted as overflow.
    pub capacity: Option<u32>,
    pub seed: u32,
}

impl Default for VplOptions {
    fn default() -> Self {
        super::RadiosityOptions::default().vpl_options()
    }
}

impl VplOptions {
    pub fn check(&self) -> Result<(), RadiosityError> {
        self.light.checked()?;
        if !(1..=4).contains(&self.bounces) {
            return bad("bounces", self.bounces, "1..=4");
        }
        if self.vpl_count < self.bounces {
            return bad("vpl_count", self.vpl_count, "≥ bounces (at least one light ray)");
        }
        if self.vpl_count > MAX_VIEWS {
            return bad("vpl_count", self.vpl_count, "≤ 2^24");
        }
        if let Some(c) = self.capacity
            && !(1..=MAX_VIEWS).contains(&c)
        {
            return bad("vpl_capacity", c, "1..=2^24");
        }
        non_negative("push_off", self.push_off)?;
        if self.push_off > 4.0 {
            return bad("push_off", self.push_off, "≤ 4 grid units");
        }
        Ok(())
    }

    pub fn capacity(&self) -> u32 {
        self.capacity.unwrap_or(self.vpl_count)
    }
}

/// One virtual point light (or particle): a MegaViews view plus its radiance. The layout is
/// the GPU's (`RtVpl` in glsl/radiosity/common.glsl, std430, 64 bytes): the MegaViews GPU
/// traversal can read views straight from the buffer — position at byte 0, φ at 12,
/// direction at 16.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Vpl {
    pub pos: [f32; 3],
    /// Half field of view: π/2 for VPLs, π for particles.
    pub phi: f32,
    /// Unit view direction (the surface normal; +x for particles).
    pub normal: [f32; 3],
    /// Light-ray slot (VPLs) or particle index.
    pub ray: u32,
    /// Radiance scale: contribution = radiance · cos θ_vpl · cos θ / d² (linear RGB).
    pub radiance: [f32; 3],
    /// 0 = hit by the light ray, k = after k bounces.
    pub bounce: u32,
    /// The hit voxel (grid coordinates; particles: the cell they are in).
    pub voxel: [u32; 3],
    pub pad: u32,
}
const _: () = assert!(std::mem::size_of::<Vpl>() == 64);
const _: () = assert!(std::mem::offset_of!(Vpl, normal) == 16);
const _: () = assert!(std::mem::offset_of!(Vpl, radiance) == 32);
const _: () = assert!(std::mem::offset_of!(Vpl, voxel) == 48);

impl Vpl {
    pub fn view(&self) -> View {
        View {
            pos: Vec3::from(self.pos),
            dir: Vec3::from(self.normal),
            phi: self.phi,
        }
    }
}

/// The MegaViews views of VPLs (or particles), in their order.
pub fn views(vpls: &[Vpl]) -> Vec<View> {
    vpls.iter().map(Vpl::view).collect()
}

/// The light-ray grid, computed once on the CPU and passed to the GPU unchanged.
/// - A sun: parallel rays from an s × s grid of cells on a plane ⊥ the light.
/// - A spot: rays from its position, one per cell of an s × s grid over (u, v) ∈ [0, 1)²
///   mapped to the cone uniformly in solid angle: cos θ = 1 − u (1 − cos α), azimuth 2π v.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightFrame {
    /// Sun: corner of the grid on the plane ⊥ the light, outside the scene. Spot: its position.
    pub corner: Vec3,
    /// Sun: one cell along each grid axis. Spot: unit axes ⊥ the cone's axis.
    pub du: Vec3,
    pub dv: Vec3,
    /// Sun: the ray direction (−to_light). Spot: the cone's axis (−to_light).
    pub dir: Vec3,
    /// Some(cos α) for a spot.
    pub spot_cos: Option<f32>,
    /// Grid side s (s × s rays).
    pub side: u32,
    /// 8 × 8 tiles per grid row.
    pub tiles_x: u32,
    /// Ray slots (tiles · 64 ≥ s²; slots outside the grid trace nothing).
    pub slots: u32,
    /// Cross-section of one ray (grid units²; a spot: its solid angle, sr).
    pub area: f32,
    /// Radiance of a first-hit VPL before the albedo: color · area / π (the flux per ray
    /// over π: a sun's irradiance × cross-section, a spot's intensity × solid angle).
    pub flux: Vec3,
    /// hash32(seed): xor-ed into the slot for the sample streams.
    pub seed_mix: u32,
    /// The largest f32 below 2^levels: VPL positions are clamped to [0, grid_max]³, inside
    /// the scene grid the MegaViews view tree spans.
    pub grid_max: f32,
}

/// The largest f32 below 2^levels.
pub fn grid_max(levels: u32) -> f32 {
    f32::from_bits(((1u64 << levels) as f32).to_bits() - 1)
}

/// The occupied voxels' bounding box [lo, hi) in grid units, by a bottom-up pass over the
/// DAG nodes (identical subtrees share their box); None for an empty scene.
pub fn occupied_bounds(dag: &Dag) -> Option<(UVec3, UVec3)> {
    let l = dag.levels as usize;
    if l == 0 || dag.nodes.first().is_none_or(|n| n.is_empty()) {
        return None;
    }
    // boxes[d][node] = (lo, hi) relative to the node's cell, in leaves.
    let mut below: Vec<(UVec3, UVec3)> = Vec::new();
    for d in (0..l).rev() {
        let level = &dag.nodes[d];
        let half = 1u32 << (l - d - 1);
        let mut boxes = Vec::with_capacity(level.len());
        for node in 0..level.len() as u32 {
            let (mut lo, mut hi) = (UVec3::MAX, UVec3::ZERO);
            for k in 0..8u32 {
                let Some((child, _)) = dag.child(d as u32, node, k) else {
                    continue;
                };
                let off = UVec3::new(k & 1, k >> 1 & 1, k >> 2 & 1) * half;
                let (clo, chi) = if d + 1 == l {
                    (UVec3::ZERO, UVec3::ONE)
                } else {
                    below.get(child as usize).copied().unwrap_or((UVec3::ZERO, UVec3::ZERO))
                };
                lo = lo.min(off + clo);
                hi = hi.max(off + chi);
            }
            boxes.push((lo, hi));
        }
        below = boxes;
    }
    let (lo, hi) = below[0];
    (lo.cmplt(hi).all()).then_some((lo, hi))
}

/// The grid of light rays for `opts` over the occupied voxels of `dag`.
pub fn light_frame(dag: &Dag, opts: &VplOptions) -> Result<LightFrame, RadiosityError> {
    opts.check()?;
    let light = opts.light.checked()?;
    let (lo, hi) = occupied_bounds(dag).ok_or(RadiosityError::EmptyScene)?;
    let (lo, hi) = (lo.as_vec3(), hi.as_vec3());
    let l = light.to_light;
    let a = if l.y.abs() < 0.9 { Vec3::Y } else { Vec3::X };
    let t = a.cross(l).normalize();
    let b = l.cross(t);
    let side = ((opts.vpl_count / opts.bounces) as f64).sqrt().floor().max(1.0) as u32;
    let tiles_x = side.div_ceil(8);
    let (corner, du, dv, spot_cos, area) = if let Some(s) = light.spot {
        // Rays from the spot; `area` is each ray's share of the cone's solid angle.
        let cos = s.half_angle.cos();
        let area = std::f32::consts::TAU * (1.0 - cos) / (side as f32 * side as f32);
        (s.pos, t, b, Some(cos), area)
    } else {
        // Bounding square of the box's corners in the (t, b) plane; the plane lies one unit
        // beyond the farthest corner towards the light.
        let (mut u0, mut u1, mut v0, mut v1, mut w1) = (f32::MAX, f32::MIN, f32::MAX, f32::MIN, f32::MIN);
        for k in 0..8 {
            let c = Vec3::new(
                if k & 1 == 0 { lo.x } else { hi.x },
                if k & 2 == 0 { lo.y } else { hi.y },
                if k & 4 == 0 { lo.z } else { hi.z },
            );
            let (u, v, w) = (c.dot(t), c.dot(b), c.dot(l));
            u0 = u0.min(u);
            u1 = u1.max(u);
            v0 = v0.min(v);
            v1 = v1.max(v);
            w1 = w1.max(w);
        }
        let size = (u1 - u0).max(v1 - v0);
        let (uc, vc) = ((u0 + u1) * 0.5, (v0 + v1) * 0.5);
        let cell = size / side as f32;
        let corner = t * (uc - size * 0.5) + b * (vc - size * 0.5) + l * (w1 + 1.0);
        (corner, t * cell, b * cell, None, cell * cell)
    };
    Ok(LightFrame {
        corner,
        du,
        dv,
        dir: -l,
        spot_cos,
        side,
        tiles_x,
        slots: tiles_x * tiles_x * 64,
        area,
        flux: light.color * (area / std::f32::consts::PI),
        seed_mix: crate::hash::hash32(opts.seed),
        grid_max: grid_max(dag.levels),
    })
}

/// Grid cell (i, j) of ray slot `slot`: 8 × 8 tiles, row-major tiles, row-major inside.
pub fn slot_cell(slot: u32, tiles_x: u32) -> (u32, u32) {
    let (tile, w) = (slot >> 6, slot & 63);
    ((tile % tiles_x) * 8 + (w & 7), (tile / tiles_x) * 8 + (w >> 3))
}

/// Origin and direction of the light ray of grid cell (i, j) with jitter (ju, jv) ∈ [0, 1)².
pub fn light_ray(f: &LightFrame, i: u32, j: u32, ju: f32, jv: f32) -> (Vec3, Vec3) {
    let Some(cos_max) = f.spot_cos else {
        return (f.corner + f.du * (i as f32 + ju) + f.dv * (j as f32 + jv), f.dir);
    };
    let u = (i as f32 + ju) / f.side as f32;
    let v = (j as f32 + jv) / f.side as f32;
    let c = 1.0 - u * (1.0 - cos_max);
    let s = (1.0 - c * c).max(0.0).sqrt();
    let az = std::f32::consts::TAU * v;
    (f.corner, f.dir * c + f.du * (s * az.cos()) + f.dv * (s * az.sin()))
}

/// Albedo (linear) and unit normal of attribute `index`.
pub fn surface(dag: &Dag, index: u64) -> (Vec3, Vec3) {
    let (c, n) = dag.attributes_at(index).unwrap_or((0, 0));
    (unpack_color(c), unpack_normal(n))
}

/// The VPLs of one light-ray slot (0..=bounces of them), as the GPU traces them.
pub fn trace_slot(dag: &Dag, f: &LightFrame, bounces: u32, push_off: f32, slot: u32) -> Vec<Vpl> {
    let mut out = Vec::new();
    let (i, j) = slot_cell(slot, f.tiles_x);
    if i >= f.side || j >= f.side {
        return out;
    }
    let key = slot ^ f.seed_mix;
    let ju = sample(key, 0, 0);
    let jv = sample(key, 0, 1);
    let (mut o, mut d) = light_ray(f, i, j, ju, jv);
    let mut radiance = f.flux;
    for b in 0..bounces {
        let Some(h) = dag.trace(o, d, 0.0, 0.0) else {
            break;
        };
        let (albedo, n) = surface(dag, h.node.index);
        if n.dot(-d) <= 0.0 {
            break;
        }
        radiance *= albedo;
        if radiance.max_element() <= 0.0 {
            break;
        }
        let x = o + d * h.t;
        let p = (x + n * push_off).clamp(Vec3::ZERO, Vec3::splat(f.grid_max));
        out.push(Vpl {
            pos: p.to_array(),
            phi: super::gpu_vpl::VPL_PHI,
            normal: n.to_array(),
            ray: slot,
            radiance: radiance.to_array(),
            bounce: b,
            voxel: h.coords,
            pad: 0,
        });
        // The next ray leaves from just before the hit (leaf size 1), like Dag::shade.
        o += d * (h.t - 1e-3);
        d = cosine_dir(n, sample(key, b + 1, 0), sample(key, b + 1, 1));
    }
    out
}

/// A generated VPL set.
#[derive(Clone, Debug, PartialEq)]
pub struct VplSet {
    /// In (light-ray slot, bounce) order, at most `capacity` of them.
    pub vpls: Vec<Vpl>,
    /// VPLs made before the capacity cut.
    pub total: u32,
    /// total − kept.
    pub overflow: u32,
    pub frame: LightFrame,
}

/// VPL generation on the CPU (the reference of the GPU pass).
pub fn generate_vpls_cpu(dag: &Dag, opts: &VplOptions) -> Result<VplSet, RadiosityError> {
    use rayon::prelude::*;
    let f = light_frame(dag, opts)?;
    let per: Vec<Vec<Vpl>> = (0..f.slots)
        .into_par_iter()
        .map(|s| trace_slot(dag, &f, opts.bounces, opts.push_off, s))
        .collect();
    let mut vpls: Vec<Vpl> = per.into_iter().flatten().collect();
    let total = vpls.len() as u32;
    vpls.truncate(opts.capacity() as usize);
    Ok(VplSet {
        overflow: total - vpls.len() as u32,
        total,
        vpls,
        frame: f,
    })
}
