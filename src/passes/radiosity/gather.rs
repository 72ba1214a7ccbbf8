//! Gathering VPL light per pixel, the cross bilateral filter and the composite: the CPU
//! references of glsl/radiosity/{gbuffer,groups,gather,bilateral}.comp. The rules are in
//! the module doc of [`super`].

use glam::Vec3;

use super::vpl::{Light, Vpl, surface};
use super::{RadiosityError, RadiosityOptions, bad, maps, positive};
use crate::camera::Camera;
use crate::dag::Dag;
use crate::dag::trace::sample;
use crate::passes::megaviews::paraboloid::{direction_to_pixel, pixel_angle_bound};

/// One G-buffer pixel (`RtPixel` in glsl/radiosity/common.glsl, std430, 64 bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct GPixel {
    /// The point just before the hit on the camera ray (t − 10⁻³), grid units.
    pub pos: [f32; 3],
    /// Hit distance along the unit camera ray (−1 on a miss).
    pub t: f32,
    /// Unit normal (the voxel's attribute).
    pub normal: [f32; 3],
    /// max(0, N·L), zeroed by the shadow ray.
    pub direct: f32,
    pub albedo: [f32; 3],
    /// 1 on a hit, 0 on a miss.
    pub hit: u32,
    /// The hit voxel.
    pub voxel: [u32; 3],
    pub pad: u32,
}
const _: () = assert!(std::mem::size_of::<GPixel>() == 64);

impl GPixel {
    pub fn is_hit(&self) -> bool {
        self.hit != 0
    }
    /// Center of the hit voxel: the receiver point of the visibility test.
    pub fn voxel_center(&self) -> Vec3 {
        glam::UVec3::from(self.voxel).as_vec3() + 0.5
    }
}

/// Per-pixel surfaces of a camera view, row-major, j = 0 on top.
#[derive(Clone, Debug)]
pub struct GBuffer {
    pub camera: Camera,
    pub pixels: Vec<GPixel>,
}

impl GBuffer {
    pub fn width(&self) -> u32 {
        self.camera.width
    }
    pub fn height(&self) -> u32 {
        self.camera.height
    }
}

/// The G-buffer of `camera` on the CPU: [`Dag::trace`] to the leaves (no level of detail),
/// the hit's attributes and a shadow ray towards the light from the point before the hit
/// (for a spot, only hits nearer than the light occlude). `light` must pass
/// [`Light::checked`] (the callers check it); only its direction is normalized here.
pub fn gbuffer_cpu(dag: &Dag, camera: &Camera, light: &Light) -> GBuffer {
    use rayon::prelude::*;
    let light = Light {
        to_light: light.to_light.normalize_or(Vec3::Y),
        ..*light
    };
    let (w, h) = (camera.width, camera.height);
    let pixels = (0..w * h)
        .into_par_iter()
        .map(|p| {
            let dir = camera.ray_dir(p % w, p / w);
            let Some(hit) = dag.trace(camera.eye, dir, 0.0, 0.0) else {
                return GPixel {
                    t: -1.0,
                    ..Default::default()
                };
            };
            let (albedo, n) = surface(dag, hit.node.index);
            let x = camera.eye + dir * (hit.t - 1e-3);
            let l = light.towards(x);
            let mut direct = n.dot(l.dir).max(0.0) * l.scale;
            if direct > 0.0 && dag.trace(x, l.dir, 0.0, 0.0).is_some_and(|s| s.t < l.dist) {
                direct = 0.0;
            }
            GPixel {
                pos: x.to_array(),
                t: hit.t,
                normal: n.to_array(),
                direct,
                albedo: albedo.to_array(),
                hit: 1,
                voxel: hit.coords,
                pad: 0,
            }
        })
        .collect();
    GBuffer {
        camera: *camera,
        pixels,
    }
}

/// Bounds of a group of views (`RtBounds` in GLSL, std430, 64 bytes): a sphere around
/// their positions, the cone (axis, half angle ψ = θ + φ) holding their frusta, and for
/// hemispherical views (φ ≤ π/2) the lowest position along the axis.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Bounds {
    pub center: [f32; 3],
    pub radius: f32,
    pub axis: [f32; 3],
    /// min(π, θ + φ): π means "all directions", no cone culling.
    pub psi: f32,
    /// Members: views `first..first + count` (groups) or groups (super-groups).
    pub first: u32,
    pub count: u32,
    /// Views below (= count for groups).
    pub views: u32,
    /// 1 when every view below has φ ≤ π/2 (the half-space test applies).
    pub hemi: u32,
    /// ≤ min over the views of axis · position.
    pub plane: f32,
    /// 2 sin(θ/2) ≥ |n − axis| for every view direction n below.
    pub spread: f32,
    pub pad: [u32; 2],
}
const _: () = assert!(std::mem::size_of::<Bounds>() == 64);

/// Views per group and groups per super-group.
pub const GROUP: u32 = 64;

/// The two-level grouping of a view array.
#[derive(Clone, Debug, PartialEq)]
pub struct Hierarchy {
    pub groups: Vec<Bounds>,
    pub supers: Vec<Bounds>,
}

/// Bounds of views `first..first + count` (the GPU's groups.comp, mode 0).
pub fn group_bounds(views: &[Vpl], first: u32, count: u32) -> Bounds {
    let m = &views[first as usize..(first + count) as usize];
    let (mut lo, mut hi, mut nsum, mut phi) = (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN), Vec3::ZERO, 0f32);
    for v in m {
        lo = lo.min(Vec3::from(v.pos));
        hi = hi.max(Vec3::from(v.pos));
        nsum += Vec3::from(v.normal);
        phi = phi.max(v.phi);
    }
    let c = (lo + hi) * 0.5;
    let r = m.iter().map(|v| (Vec3::from(v.pos) - c).length()).fold(0.0, f32::max);
    let len = nsum.length();
    let mut b = Bounds {
        center: c.to_array(),
        radius: r,
        axis: [1.0, 0.0, 0.0],
        psi: std::f32::consts::PI,
        first,
        count,
        views: count,
        ..Default::default()
    };
    if len > 1e-3 * count as f32 {
        let a = nsum / len;
        let theta = m
            .iter()
            .map(|v| a.dot(Vec3::from(v.normal)).clamp(-1.0, 1.0).acos())
            .fold(0.0, f32::max);
        b.axis = a.to_array();
        b.psi = (theta + phi).min(std::f32::consts::PI);
        b.hemi = (phi <= std::f32::consts::FRAC_PI_2) as u32;
        b.plane = m.iter().map(|v| a.dot(Vec3::from(v.pos))).fold(f32::MAX, f32::min);
        b.spread = 2.0 * (0.5 * theta).sin();
    }
    b
}

/// Bounds of groups `first..first + count` (groups.comp, mode 1).
pub fn super_bounds(groups: &[Bounds], first: u32, count: u32) -> Bounds {
    let m = &groups[first as usize..(first + count) as usize];
    let (mut lo, mut hi, mut nsum, mut views) = (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN), Vec3::ZERO, 0u32);
    let (mut open, mut hemi) = (false, true);
    for g in m {
        let (c, r) = (Vec3::from(g.center), g.radius);
        lo = lo.min(c - r);
        hi = hi.max(c + r);
        nsum += Vec3::from(g.axis) * g.views as f32;
        open |= g.psi >= std::f32::consts::PI;
        hemi &= g.hemi != 0;
        views += g.views;
    }
    let c = (lo + hi) * 0.5;
    let r = m
        .iter()
        .map(|g| (Vec3::from(g.center) - c).length() + g.radius)
        .fold(0.0, f32::max);
    let len = nsum.length();
    let mut b = Bounds {
        center: c.to_array(),
        radius: r,
        axis: [1.0, 0.0, 0.0],
        psi: std::f32::consts::PI,
        first,
        count,
        views,
        ..Default::default()
    };
    if !open && len > 1e-3 * views as f32 {
        let a = nsum / len;
        let (mut psi, mut theta) = (0f32, 0f32);
        for g in m {
            let angle = a.dot(Vec3::from(g.axis)).clamp(-1.0, 1.0).acos();
            psi = psi.max(angle + g.psi);
            // The group's directions lie within θ_g = 2 asin(spread / 2) of its axis.
            theta = theta.max(angle + 2.0 * (0.5 * g.spread).min(1.0).asin());
        }
        b.axis = a.to_array();
        b.psi = psi.min(std::f32::consts::PI);
        if hemi && theta < std::f32::consts::PI {
            b.hemi = 1;
            b.plane = m
                .iter()
                .map(|g| a.dot(Vec3::from(g.center)) - g.radius)
                .fold(f32::MAX, f32::min);
            b.spread = 2.0 * (0.5 * theta).sin();
        }
    }
    b
}

/// Groups of [`GROUP`] consecutive views, super-groups of [`GROUP`] groups.
pub fn build_hierarchy(views: &[Vpl]) -> Hierarchy {
    let n = views.len() as u32;
    let groups: Vec<Bounds> = (0..n.div_ceil(GROUP))
        .map(|g| group_bounds(views, g * GROUP, GROUP.min(n - g * GROUP)))
        .collect();
    let ng = groups.len() as u32;
    let supers = (0..ng.div_ceil(GROUP))
        .map(|s| super_bounds(&groups, s * GROUP, GROUP.min(ng - s * GROUP)))
        .collect();
    Hierarchy { groups, supers }
}

/// Whether no view of `b` can light the point `x` with normal `n` within `cutoff`: the
/// sphere wholly behind the tangent plane, wholly beyond the cutoff, `x` outside the cone ψ
/// widened by the sphere (seed Fig. 3.4), or — for hemispherical views — `x` behind every
/// view's plane: n_v · (x − p) ≤ axis · x − plane + spread · (|x − c| + r) ≤ 0.
pub fn culled(b: &Bounds, x: Vec3, n: Vec3, cutoff: f32) -> bool {
    let c = Vec3::from(b.center);
    let vs = x - c;
    let len = vs.length();
    if n.dot(c - x) + b.radius <= 0.0 {
        return true;
    }
    if len - b.radius > cutoff {
        return true;
    }
    if b.psi < std::f32::consts::PI && len > 0.0 {
        let a = Vec3::from(b.axis);
        let alpha = a.dot(vs / len).clamp(-1.0, 1.0).acos();
        if alpha > b.psi && (alpha - b.psi).sin() * len > b.radius + 1e-4 * len.max(1.0) {
            return true;
        }
        if b.hemi != 0 && a.dot(x) - b.plane + b.spread * (len + b.radius) + 1e-4 * len.max(1.0) <= 0.0 {
            return true;
        }
    }
    false
}

/// Shadow-map visibility: the receiver's voxel center `q` seen from view `k` at `p`.
#[allow(clippy::too_many_arguments)]
pub fn visible(maps: &[f32], k: u32, res: u32, p: Vec3, q: Vec3, cos_x: f32, depth_bias: f32, slope_bias: f32) -> bool {
    let w = q - p;
    let dq = w.length();
    let pixel = direction_to_pixel(w, res);
    let depth = maps[(k as u64 * 2 * res as u64 * res as u64 + pixel as u64) as usize];
    let tan = (1.0 - cos_x * cos_x).max(0.0).sqrt() / cos_x.max(1e-4);
    dq <= depth + depth_bias + slope_bias * dq * pixel_angle_bound(res) * tan.min(4.0)
}

/// Parameters of the gather, checked and in the form the shader gets them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GatherParams {
    pub samples: u32,
    pub cutoff: f32,
    pub clamp2: f32,
    pub depth_bias: f32,
    pub slope_bias: f32,
    pub culling: bool,
    pub res: u32,
    pub seed_mix: u32,
}

impl GatherParams {
    pub fn from_options(opts: &RadiosityOptions) -> Result<Self, RadiosityError> {
        opts.check()?;
        Ok(Self {
            samples: opts.vpl_samples,
            cutoff: opts.distance_cutoff.unwrap_or(f32::INFINITY),
            clamp2: opts.clamp_distance * opts.clamp_distance,
            depth_bias: opts.depth_bias,
            slope_bias: opts.slope_bias,
            culling: opts.culling,
            res: opts.map_res,
            // A stream apart from the VPL generation's (which uses hash32(seed)).
            seed_mix: crate::hash::hash32(opts.seed ^ 0x5bd1_e995),
        })
    }
}

/// One VPL's irradiance at a G-buffer pixel.
fn contribution(px: &GPixel, v: &Vpl, k: u32, maps: &[f32], g: &GatherParams) -> Vec3 {
    let (x, nx, p, nv) = (
        Vec3::from(px.pos),
        Vec3::from(px.normal),
        Vec3::from(v.pos),
        Vec3::from(v.normal),
    );
    let w = x - p;
    let d2 = w.dot(w);
    if d2 <= 0.0 {
        return Vec3::ZERO;
    }
    let d = d2.sqrt();
    let dir = w / d;
    let (cv, cx) = (nv.dot(dir), -nx.dot(dir));
    if cv <= 0.0 || cx <= 0.0 || d > g.cutoff {
        return Vec3::ZERO;
    }
    if !visible(maps, k, g.res, p, px.voxel_center(), cx, g.depth_bias, g.slope_bias) {
        return Vec3::ZERO;
    }
    Vec3::from(v.radiance) * (cv * cx / d2.max(g.clamp2))
}

/// Indirect irradiance at one pixel and the number of VPLs that survived culling.
pub fn gather_pixel(
    px: &GPixel,
    pixel: u32,
    vpls: &[Vpl],
    h: &Hierarchy,
    maps: &[f32],
    g: &GatherParams,
) -> (Vec3, u32) {
    if !px.is_hit() || vpls.is_empty() {
        return (Vec3::ZERO, 0);
    }
    let (x, n) = (Vec3::from(px.pos), Vec3::from(px.normal));
    let keep = |b: &Bounds| !g.culling || !culled(b, x, n, g.cutoff);
    let survivors = || {
        h.supers
            .iter()
            .filter(|s| keep(s))
            .flat_map(|s| h.groups[s.first as usize..(s.first + s.count) as usize].iter())
            .filter(|b| keep(b))
    };
    let c: u32 = survivors().map(|b| b.count).sum();
    if c == 0 {
        return (Vec3::ZERO, 0);
    }
    let mut e = Vec3::ZERO;
    if c <= g.samples {
        for b in survivors() {
            for k in b.first..b.first + b.count {
                e += contribution(px, &vpls[k as usize], k, maps, g);
            }
        }
        return (e, c);
    }
    let key = pixel ^ g.seed_mix;
    let target = |s: u32| ((((s as f32 + sample(key, s, 0)) / g.samples as f32) * c as f32) as u32).min(c - 1);
    let (mut s, mut t, mut base) = (0u32, target(0), 0u32);
    'walk: for b in survivors() {
        while t < base + b.count {
            let k = b.first + (t - base);
            e += contribution(px, &vpls[k as usize], k, maps, g);
            s += 1;
            if s == g.samples {
                break 'walk;
            }
            t = target(s);
        }
        base += b.count;
    }
    (e * (c as f32 / g.samples as f32), c)
}

/// Indirect irradiance of every pixel: rgb, and w = the VPLs that survived culling.
pub fn gather_cpu(gb: &GBuffer, vpls: &[Vpl], maps: &[f32], g: &GatherParams) -> Result<Vec<[f32; 4]>, RadiosityError> {
    use rayon::prelude::*;
    maps::check_maps(maps.len() as u64, vpls.len() as u64, g.res)?;
    let h = build_hierarchy(vpls);
    Ok(gb
        .pixels
        .par_iter()
        .enumerate()
        .map(|(p, px)| {
            let (e, c) = gather_pixel(px, p as u32, vpls, &h, maps, g);
            [e.x, e.y, e.z, c as f32]
        })
        .collect())
}

/// The cross bilateral filter: a (2·radius + 1)² window, weights
/// exp(−(Δi² + Δj²) / 2σ_s²) · exp(−½ ((t_q − t_p) / (σ_d · t_p))²) · max(0, n_p·n_q)^power.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BilateralOptions {
    pub radius: u32,
    /// Spatial σ in pixels.
    pub sigma_spatial: f32,
    /// Depth σ relative to the center pixel's depth.
    pub sigma_depth: f32,
    pub normal_power: f32,
}

impl Default for BilateralOptions {
    fn default() -> Self {
        Self {
            radius: 3,
            sigma_spatial: 2.0,
            sigma_depth: 0.05,
            normal_power: 16.0,
        }
    }
}

impl BilateralOptions {
    pub fn check(&self) -> Result<(), RadiosityError> {
        if self.radius > 16 {
            return bad("bilateral radius", self.radius, "≤ 16 pixels");
        }
        positive("bilateral sigma_spatial", self.sigma_spatial)?;
        positive("bilateral sigma_depth", self.sigma_depth)?;
        positive("bilateral normal_power", self.normal_power)?;
        Ok(())
    }
}

/// Bilateral filter of `input` (rgb; w is passed through) guided by `gb`.
pub fn bilateral_cpu(gb: &GBuffer, input: &[[f32; 4]], o: &BilateralOptions) -> Vec<[f32; 4]> {
    use rayon::prelude::*;
    let (w, h) = (gb.width() as i32, gb.height() as i32);
    let r = o.radius as i32;
    (0..w * h)
        .into_par_iter()
        .map(|p| {
            let c = &gb.pixels[p as usize];
            if !c.is_hit() {
                return input[p as usize];
            }
            let (pi, pj) = (p % w, p / w);
            let nc = Vec3::from(c.normal);
            let (mut sum, mut wsum) = (Vec3::ZERO, 0f32);
            for dj in -r..=r {
                for di in -r..=r {
                    let (i, j) = (pi + di, pj + dj);
                    if i < 0 || j < 0 || i >= w || j >= h {
                        continue;
                    }
                    let q = (j * w + i) as usize;
                    let s = &gb.pixels[q];
                    if !s.is_hit() {
                        continue;
                    }
                    let ws = (-((di * di + dj * dj) as f32) / (2.0 * o.sigma_spatial * o.sigma_spatial)).exp();
                    let z = (s.t - c.t) / (o.sigma_depth * c.t.max(1e-3));
                    let wd = (-0.5 * z * z).exp();
                    let nd = nc.dot(Vec3::from(s.normal));
                    let wn = if nd > 0.0 { nd.powf(o.normal_power) } else { 0.0 };
                    let wt = ws * wd * wn;
                    sum += Vec3::new(input[q][0], input[q][1], input[q][2]) * wt;
                    wsum += wt;
                }
            }
            let v = if wsum > 0.0 {
                sum / wsum
            } else {
                Vec3::new(input[p as usize][0], input[p as usize][1], input[p as usize][2])
            };
            [v.x, v.y, v.z, input[p as usize][3]]
        })
        .collect()
}

/// albedo · (light · direct + ambient + indirect); misses get the background.
pub fn composite_pixel(px: &GPixel, indirect: Vec3, light: Vec3, ambient: f32, background: Vec3) -> [f32; 4] {
    if !px.is_hit() {
        return background.extend(1.0).to_array();
    }
    let e = light * px.direct + Vec3::splat(ambient) + indirect;
    (Vec3::from(px.albedo) * e).extend(1.0).to_array()
}

/// A rendered instant-radiosity frame (linear RGB, row-major, j = 0 on top).
#[derive(Clone, Debug, Default)]
pub struct GiImage {
    pub width: u32,
    pub height: u32,
    /// Indirect irradiance as gathered; w = VPLs that survived culling at that pixel.
    pub indirect: Vec<[f32; 4]>,
    /// After the bilateral filter (= `indirect` when it is off).
    pub filtered: Vec<[f32; 4]>,
    /// Final color.
    pub color: Vec<[f32; 4]>,
    /// VPLs gathered from (after the capacity cut).
    pub vpl_count: u32,
    /// Traversal steps of the GPU MegaViews maps (one per level, more when the pair queue
    /// splits levels into chunks); 0 when the maps came from the CPU.
    pub map_steps: u32,
    /// GPU stage times (empty on the CPU).
    pub timings: Vec<crate::gpu::Timing>,
}

/// Gather + filter + composite on the CPU for VPLs `vpls` and their `maps`.
pub fn render_cpu(
    gb: &GBuffer,
    vpls: &[Vpl],
    maps: &[f32],
    opts: &RadiosityOptions,
) -> Result<GiImage, RadiosityError> {
    let g = GatherParams::from_options(opts)?;
    let indirect = gather_cpu(gb, vpls, maps, &g)?;
    let filtered = match &opts.bilateral {
        Some(b) => bilateral_cpu(gb, &indirect, b),
        None => indirect.clone(),
    };
    let light = opts.light.checked()?.color;
    let color = gb
        .pixels
        .iter()
        .zip(&filtered)
        .map(|(px, f)| composite_pixel(px, Vec3::new(f[0], f[1], f[2]), light, opts.ambient, opts.background))
        .collect();
    Ok(GiImage {
        map_steps: 0,
        width: gb.width(),
        height: gb.height(),
        indirect,
        filtered,
        color,
        vpl_count: vpls.len() as u32,
        timings: vec![],
    })
}
