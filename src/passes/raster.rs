//! CPU reference rasterizer for the raster pass: the same clip transform, near-plane
//! clipping, vertices snapped to the device's sub-pixel grid, exact integer edge functions
//! with the top-left fill rule, depth interpolated linearly in screen space, LESS test.

use glam::{Mat4, Vec3, Vec4};

use crate::mesh::Mesh;

/// What the reference rasterizer produced per pixel (row-major, j = 0 on top).
pub struct CpuRaster {
    pub width: u32,
    pub height: u32,
    /// Triangle index covering the pixel, or `u32::MAX`.
    pub ids: Vec<u32>,
    /// Depth in [0, 1], 1.0 where nothing was drawn.
    pub depth: Vec<f32>,
}

/// Background id (matches the clear value of the GPU id target).
pub const NO_TRIANGLE: u32 = u32::MAX;

/// Clips a polygon (clip-space vertices, each with its barycentric coordinates in the
/// original triangle) against z ≥ 0 (Vulkan's near plane).
fn clip_near(poly: &[(Vec4, Vec3)]) -> Vec<(Vec4, Vec3)> {
    let mut out = Vec::with_capacity(poly.len() + 1);
    for k in 0..poly.len() {
        let (a, b) = (poly[k], poly[(k + 1) % poly.len()]);
        let (da, db) = (a.0.z, b.0.z);
        if da >= 0.0 {
            out.push(a);
        }
        if (da >= 0.0) != (db >= 0.0) {
            let t = da / (da - db);
            out.push((a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t));
        }
    }
    out
}

/// Rasterizes `mesh` under `view_proj` into a `width`×`height` target with
/// `subpixel_bits` of vertex precision (VkPhysicalDeviceLimits::subPixelPrecisionBits).
pub fn rasterize(mesh: &Mesh, view_proj: Mat4, width: u32, height: u32, subpixel_bits: u32) -> CpuRaster {
    let (w, h) = (width as usize, height as usize);
    let mut ids = vec![NO_TRIANGLE; w * h];
    let mut depth = vec![1.0f32; w * h];
    let clip: Vec<[Vec4; 3]> = mesh
        .indices
        .chunks_exact(3)
        .map(|idx| idx_clip(mesh, idx, view_proj))
        .collect();
    rasterize_fragments(&clip, width, height, subpixel_bits, |tri, o, z| {
        if z < depth[o] {
            depth[o] = z;
            ids[o] = tri as u32;
        }
    });
    CpuRaster {
        width,
        height,
        ids,
        depth,
    }
}

fn idx_clip(mesh: &Mesh, idx: &[u32], view_proj: Mat4) -> [Vec4; 3] {
    let p = |k: usize| view_proj * glam::Vec3::from(mesh.vertices[idx[k] as usize].position).extend(1.0);
    [p(0), p(1), p(2)]
}

/// Rasterizes clip-space triangles in order and calls `frag(triangle, pixel, depth)` for
/// every covered pixel center (pixel = j·width + i) whose depth lies in [0, 1], in API
/// order like the GPU; the caller does its own depth test (or a custom one).
pub fn rasterize_fragments(
    triangles: &[[Vec4; 3]],
    width: u32,
    height: u32,
    subpixel_bits: u32,
    mut frag: impl FnMut(usize, usize, f32),
) {
    rasterize_fragments_bary(triangles, width, height, subpixel_bits, |t, o, z, _| frag(t, o, z));
}

/// [`rasterize_fragments`] that also passes the fragment's perspective-correct
/// barycentric coordinates in its original triangle (what interpolated varyings see).
pub fn rasterize_fragments_bary(
    triangles: &[[Vec4; 3]],
    width: u32,
    height: u32,
    subpixel_bits: u32,
    mut frag: impl FnMut(usize, usize, f32, Vec3),
) {
    let (w, h) = (width as usize, height as usize);
    let scale = (1i64 << subpixel_bits) as f64;
    let half = 1i64 << subpixel_bits.saturating_sub(1); // pixel center offset in grid units
    let one = 1i64 << subpixel_bits;

    for (tri, clip) in triangles.iter().enumerate() {
        let poly = clip_near(&[(clip[0], Vec3::X), (clip[1], Vec3::Y), (clip[2], Vec3::Z)]);
        if poly.len() < 3 {
            continue;
        }
        // Screen-space vertices: fixed-point x, y and depth z/w.
        let verts: Vec<(i64, i64, f64)> = poly
            .iter()
            .map(|(c, _)| {
                let (x, y, z) = (
                    c.x as f64 / c.w as f64,
                    c.y as f64 / c.w as f64,
                    c.z as f64 / c.w as f64,
                );
                let sx = (x + 1.0) * 0.5 * width as f64;
                let sy = (y + 1.0) * 0.5 * height as f64;
                ((sx * scale).round() as i64, (sy * scale).round() as i64, z)
            })
            .collect();
        // Fan triangulation of the clipped polygon.
        for k in 1..verts.len() - 1 {
            let (mut a, mut b, c) = (verts[0], verts[k], verts[k + 1]);
            // Barycentrics in the original triangle and 1/w of the three vertices.
            let (mut pa, mut pb, pc) = (poly[0], poly[k], poly[k + 1]);
            let area = (b.0 - a.0) * (c.1 - a.1) - (b.1 - a.1) * (c.0 - a.0);
            if area == 0 {
                continue;
            }
            if area < 0 {
                std::mem::swap(&mut a, &mut b);
                std::mem::swap(&mut pa, &mut pb);
            }
            let inv_w = [1.0 / pa.0.w as f64, 1.0 / pb.0.w as f64, 1.0 / pc.0.w as f64];
            let area = area.abs();
            let edges = [(b, c), (c, a), (a, b)]; // edge k is opposite vertex k
            // Bounding box in pixels, clamped to the target.
            let minx = a.0.min(b.0).min(c.0);
            let maxx = a.0.max(b.0).max(c.0);
            let miny = a.1.min(b.1).min(c.1);
            let maxy = a.1.max(b.1).max(c.1);
            let i0 = ((minx - half).div_euclid(one)).max(0);
            let i1 = ((maxx - half).div_euclid(one) + 1).min(w as i64 - 1);
            let j0 = ((miny - half).div_euclid(one)).max(0);
            let j1 = ((maxy - half).div_euclid(one) + 1).min(h as i64 - 1);
            for j in j0..=j1 {
                let py = j * one + half;
                for i in i0..=i1 {
                    let px = i * one + half;
                    let mut e = [0i64; 3];
                    let mut inside = true;
                    for (k, &(p, q)) in edges.iter().enumerate() {
                        let (dx, dy) = (q.0 - p.0, q.1 - p.1);
                        // cross(q − p, pixel − p): > 0 inside for this winding, 0 on the edge.
                        let v = (py - p.1) * dx - (px - p.0) * dy;
                        // Top-left rule (y down): a left edge (interior at +x: dy < 0) or a
                        // top edge (horizontal, interior below: dy == 0, dx > 0) owns the
                        // pixels exactly on it.
                        let owns = dy < 0 || (dy == 0 && dx > 0);
                        if v < 0 || (v == 0 && !owns) {
                            inside = false;
                            break;
                        }
                        e[k] = v;
                    }
                    if !inside {
                        continue;
                    }
                    // Edge function k is twice the area of the sub-triangle opposite vertex
                    // k: the barycentric weight of vertex k is e[k] / area.
                    let z = (e[0] as f64 * a.2 + e[1] as f64 * b.2 + e[2] as f64 * c.2) / area as f64;
                    if !(0.0..=1.0).contains(&z) {
                        continue;
                    }
                    // Perspective-correct: screen weights divided by w, renormalized.
                    let q = [e[0] as f64 * inv_w[0], e[1] as f64 * inv_w[1], e[2] as f64 * inv_w[2]];
                    let sum = q[0] + q[1] + q[2];
                    let bary = (pa.1.as_dvec3() * q[0] + pb.1.as_dvec3() * q[1] + pc.1.as_dvec3() * q[2]) / sum;
                    frag(tri, j as usize * w + i as usize, z as f32, bary.as_vec3());
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::{Mesh, Vertex};

    fn quad(z: f32, x0: f32, x1: f32) -> Vec<Vertex> {
        let v = |x: f32, y: f32| Vertex {
            position: [x, y, z],
            normal: [0.0, 0.0, 1.0],
            color: [1.0; 3],
        };
        vec![v(x0, -1.0), v(x1, -1.0), v(x1, 1.0), v(x0, 1.0)]
    }

    #[test]
    fn shared_edges_are_covered_exactly_once_and_depth_test_orders() {
        // Two quads in NDC (identity transform): a back one covering all, a front half.
        let mut m = Mesh::default();
        m.vertices.extend(quad(0.5, -1.0, 1.0));
        m.vertices.extend(quad(0.25, -1.0, 0.0));
        m.indices = vec![0, 1, 2, 0, 2, 3, 4, 5, 6, 4, 6, 7];
        let r = rasterize(&m, Mat4::IDENTITY, 16, 16, 8);
        assert!(r.ids.iter().all(|&id| id != NO_TRIANGLE), "full coverage, no cracks");
        for j in 0..16 {
            for i in 0..16 {
                let o = j * 16 + i;
                if i < 8 {
                    assert!(r.ids[o] >= 2 && (r.depth[o] - 0.25).abs() < 1e-6);
                } else {
                    assert!(r.ids[o] < 2 && (r.depth[o] - 0.5).abs() < 1e-6);
                }
            }
        }
        // The diagonal of each quad is owned by exactly one of its two triangles: count.
        let back: usize = r.ids.iter().filter(|&&id| id < 2).count();
        assert_eq!(back, 8 * 16);
    }

    #[test]
    fn near_plane_clips_and_winding_does_not_matter() {
        let mut m = Mesh::default();
        // A triangle crossing z = 0 with both windings.
        let v = |x: f32, y: f32, z: f32| Vertex {
            position: [x, y, z],
            normal: [0.0; 3],
            color: [0.0; 3],
        };
        m.vertices = vec![v(-1.0, -1.0, -0.5), v(1.0, -1.0, 0.5), v(0.0, 1.0, 0.5)];
        m.indices = vec![0, 1, 2];
        let r1 = rasterize(&m, Mat4::IDENTITY, 32, 32, 8);
        m.indices = vec![0, 2, 1];
        let r2 = rasterize(&m, Mat4::IDENTITY, 32, 32, 8);
        assert_eq!(
            r1.ids.iter().filter(|&&i| i == 0).count(),
            r2.ids.iter().filter(|&&i| i == 0).count()
        );
        assert!(r1.depth.iter().all(|&d| (0.0..=1.0).contains(&d)));
        let covered = r1.ids.iter().filter(|&&i| i == 0).count();
        assert!(covered > 50 && covered < 32 * 32 / 2, "clipped part only: {covered}");
    }
}
