//! Silhouette enhancement by 1D epipolar dilation of the shadow map (seed §5.4.1, Eq. 5.3)
//! and the 1D epipolar closure.
//!
//! The epipole l = (u_l, v_l, z_l) is the camera position in the shadow map's texel space
//! ([`epipole`]). For texel t (center c_t), the kernel takes `kernel` samples
//! s_k = c_t + k·(l − c_t)/|l − c_t|, k = 0 … kernel − 1, one texel apart toward the epipole
//! (nearest-texel lookup; the walk stops at the map edge or before passing l), and Eq. 5.3
//! z'_t = min(z_t, min_k [dis(t, l)/dis(s_k, l) · (z_s − z_l) + z_l]):
//! each sample is moved along the view ray from the camera through it to t's distance from
//! the epipole, so occluders are extruded away from the camera, behind themselves.

use glam::Vec3;

use super::error::{ShaftsError, param};
use super::map::Map;
use super::shadow_map::ShadowMap;

/// The camera position `eye` projected into `sm`'s texel space (u, v, depth z_l).
pub fn epipole(sm: &ShadowMap, eye: Vec3) -> Vec3 {
    sm.to_texel(eye)
}

pub(crate) fn check(map: &Map, l: Vec3, kernel: u32) -> Result<(), ShaftsError> {
    if !l.is_finite() {
        return param(format!("epipole {l} is not finite"));
    }
    if kernel == 0 || kernel > map.width.max(map.height) {
        return param(format!(
            "epipolar kernel {kernel} must lie in 1..={} (the map side)",
            map.width.max(map.height)
        ));
    }
    Ok(())
}

/// Walks from texel (i, j) `kernel − 1` texels toward (`sign` = 1) or away from (−1) the
/// epipole; calls `f(value, dist(texel, l), dist(sample, l))` for every in-map sample.
fn walk(map: &Map, l: Vec3, kernel: u32, i: u32, j: u32, sign: f32, mut f: impl FnMut(f32, f32, f32)) {
    let c = glam::Vec2::new(i as f32 + 0.5, j as f32 + 0.5);
    let to_l = l.truncate() - c;
    let d = to_l.length();
    if d < 1e-6 {
        return;
    }
    let u = to_l / d * sign;
    for k in 1..kernel {
        let ds = d - sign * k as f32;
        if ds <= 1e-6 {
            break;
        }
        let p = c + u * k as f32;
        let Some(z) = map.at_point(p.x, p.y) else { break };
        f(z, d, ds);
    }
}

/// Eq. 5.3: 1D epipolar dilation with a sloped kernel of `kernel` samples.
pub fn epipolar_dilate(map: &Map, l: Vec3, kernel: u32) -> Result<Map, ShaftsError> {
    check(map, l, kernel)?;
    let mut out = map.clone();
    for j in 0..map.height {
        for i in 0..map.width {
            let mut z = map.get(i, j);
            walk(map, l, kernel, i, j, 1.0, |zs, dt, ds| {
                z = z.min(dt / ds * (zs - l.z) + l.z)
            });
            out.set(i, j, z);
        }
    }
    Ok(out)
}

/// The erosion adjoint to [`epipolar_dilate`]: texel s takes the maximum over the texels
/// t whose kernel holds s (those up to `kernel − 1` texels farther from l on the same
/// line), each mapped back along its view ray: z_l + dis(s, l)/dis(t, l) · (z_t − z_l).
/// Being the adjoint makes erosion ∘ dilation a closing: on exact epipolar lines it never
/// returns farther depths than the input and fills gaps shorter than the kernel.
pub fn epipolar_erode(map: &Map, l: Vec3, kernel: u32) -> Result<Map, ShaftsError> {
    check(map, l, kernel)?;
    let mut out = map.clone();
    for j in 0..map.height {
        for i in 0..map.width {
            let mut z = map.get(i, j);
            walk(map, l, kernel, i, j, -1.0, |zt, ds, dt| {
                z = z.max(ds / dt * (zt - l.z) + l.z)
            });
            out.set(i, j, z);
        }
    }
    Ok(out)
}

/// 1D epipolar closure: epipolar erosion of the epipolar dilation (hole filling along the
/// epipolar lines, seed Table 5.2).
pub fn epipolar_closing(map: &Map, l: Vec3, kernel: u32) -> Result<Map, ShaftsError> {
    epipolar_erode(&epipolar_dilate(map, l, kernel)?, l, kernel)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Camera;
    use crate::mesh::Mesh;
    use crate::passes::raster::rasterize;
    use crate::passes::shafts::scatter::{MinMaxMips, ray_lengths_from_depth, visibility_minmax};

    fn single(z: f32) -> Map {
        let mut m = Map::new(16, 16, 1.0).unwrap();
        m.set(6, 8, z);
        m
    }

    #[test]
    fn single_texel_extrudes_along_the_view_ray_away_from_the_epipole() {
        // Epipole at the center of texel (2, 8), camera depth 0: texel (i, 8) is i − 2
        // from l, the occluder 4: Eq. 5.3 gives (i − 2)/4 · 0.5 = (i − 2)/8.
        let l = Vec3::new(2.5, 8.5, 0.0);
        let d = epipolar_dilate(&single(0.5), l, 16).unwrap();
        let row: Vec<f32> = (0..16).map(|i| d.get(i, 8)).collect();
        assert_eq!(&row[..7], &[1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.5]);
        assert_eq!(&row[7..], &[0.625, 0.75, 0.875, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]);
        // Kernel 3 reaches 2 texels: only (7, 8), (8, 8).
        let d3 = epipolar_dilate(&single(0.5), l, 3).unwrap();
        assert_eq!((d3.get(8, 8), d3.get(9, 8)), (0.75, 1.0));
        // Nothing toward the epipole changes; every changed texel lies in the wedge
        // behind the occluder (i > 6, within the cone seen from l).
        for j in 0..16 {
            for i in 0..16 {
                if d.get(i, j) != single(0.5).get(i, j) {
                    assert!(i > 6, "({i}, {j})");
                    let (dx, dy) = (i as f32 + 0.5 - l.x, j as f32 + 0.5 - l.y);
                    assert!(dy.abs() / dx <= 0.5 / 3.5 + 0.1, "({i}, {j}) outside the wedge");
                }
            }
        }
        // A camera farther from the light than the occluder (z_l = 1): the view ray rises
        // toward the light behind it: 1 − (i − 2)/8.
        let d = epipolar_dilate(&single(0.5), Vec3::new(2.5, 8.5, 1.0), 5).unwrap();
        let row: Vec<f32> = (6..11).map(|i| d.get(i, 8)).collect();
        assert_eq!(row, vec![0.5, 0.375, 0.25, 0.125, 0.0]);
    }

    #[test]
    fn epipolar_closure_fills_gaps_shorter_than_the_kernel() {
        let mut m = Map::new(16, 16, 1.0).unwrap();
        m.set(6, 8, 0.5);
        m.set(9, 8, 0.5);
        let l = Vec3::new(2.5, 8.5, 0.5);
        let c = epipolar_closing(&m, l, 3).unwrap();
        assert_eq!((c.get(7, 8), c.get(8, 8)), (0.5, 0.5), "gap of 2 closed by kernel 3");
        assert_eq!((c.get(5, 8), c.get(6, 8), c.get(9, 8)), (1.0, 0.5, 0.5));
        let c = epipolar_closing(&m, l, 2).unwrap();
        assert_eq!(c.get(8, 8), 1.0, "kernel 2 reaches one texel: the gap stays");
        for i in 0..16 {
            assert!(c.get(i, 8) <= m.get(i, 8));
        }
    }

    #[test]
    fn sphere_volumetric_shadow_grows() {
        let mesh = Mesh::demo();
        let light = Vec3::new(0.3, 1.0, 0.2);
        let sm = ShadowMap::render(&mesh, light, 128).unwrap();
        let cam = Camera::look_at(
            Vec3::new(0.5, 0.6, 5.0),
            Vec3::new(0.0, 0.8, 0.0),
            Vec3::Y,
            50.0,
            48,
            32,
        )
        .unwrap();
        let (near, far) = (0.1, 20.0);
        let r = rasterize(&mesh, cam.view_proj(near, far).unwrap(), 48, 32, 8);
        let depth = Map {
            width: 48,
            height: 32,
            data: r.depth,
        };
        let rays = ray_lengths_from_depth(&cam, &depth, near, far);
        let l = epipole(&sm, cam.eye);
        let dilated = ShadowMap {
            depth: epipolar_dilate(&sm.depth, l, 24).unwrap(),
            ..sm.clone()
        };
        let v0 = visibility_minmax(&sm, &MinMaxMips::build(&sm.depth), &cam, &rays, 1e-3).unwrap();
        let v1 = visibility_minmax(&dilated, &MinMaxMips::build(&dilated.depth), &cam, &rays, 1e-3).unwrap();
        let shadow = |v: &Map| v.data.iter().map(|x| 1.0 - x).sum::<f32>();
        assert!(
            v1.data.iter().zip(&v0.data).all(|(a, b)| a <= &(b + 1e-6)),
            "never brighter"
        );
        // (The ground's own shadow is part of both sums: +7 % overall here.)
        assert!(shadow(&v1) > 1.05 * shadow(&v0), "{} vs {}", shadow(&v1), shadow(&v0));
        let darker = v1.data.iter().zip(&v0.data).filter(|(a, b)| **a < **b - 0.01).count();
        assert!(darker > 50, "{darker} pixels darker");
    }

    #[test]
    fn bad_kernel_is_an_error() {
        let m = single(0.5);
        assert!(epipolar_dilate(&m, Vec3::ZERO, 0).is_err());
        assert!(
            epipolar_dilate(&m, Vec3::ZERO, 17)
                .unwrap_err()
                .to_string()
                .contains("map side")
        );
        assert!(epipolar_closing(&m, Vec3::splat(f32::NAN), 3).is_err());
    }
}
