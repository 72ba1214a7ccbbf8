//! Exact triangle/box overlap (separating axis theorem, Akenine-Möller 2001: 3 box axes,
//! the triangle normal, 9 edge cross products) and the clipped triangle area inside a box.
//! Conservative: touching counts as overlap, which gives a 26-separating surface.

use glam::DVec3;

/// True when triangle (a, b, c) intersects the closed box [lo, hi].
pub fn tri_box_overlap(a: DVec3, b: DVec3, c: DVec3, lo: DVec3, hi: DVec3) -> bool {
    let center = (lo + hi) * 0.5;
    let h = (hi - lo) * 0.5;
    let (v0, v1, v2) = (a - center, b - center, c - center);
    // Box axes.
    let mn = v0.min(v1).min(v2);
    let mx = v0.max(v1).max(v2);
    if mn.x > h.x || mx.x < -h.x || mn.y > h.y || mx.y < -h.y || mn.z > h.z || mx.z < -h.z {
        return false;
    }
    let edges = [v1 - v0, v2 - v1, v0 - v2];
    // Triangle normal.
    let n = edges[0].cross(edges[1]);
    let r = h.x * n.x.abs() + h.y * n.y.abs() + h.z * n.z.abs();
    let d = n.dot(v0);
    if d > r || d < -r {
        return false;
    }
    // Edge × box-axis cross products.
    let axes = [DVec3::X, DVec3::Y, DVec3::Z];
    for e in edges {
        for u in axes {
            let ax = u.cross(e);
            if ax == DVec3::ZERO {
                continue;
            }
            let (p0, p1, p2) = (ax.dot(v0), ax.dot(v1), ax.dot(v2));
            let r = h.x * ax.x.abs() + h.y * ax.y.abs() + h.z * ax.z.abs();
            if p0.min(p1).min(p2) > r || p0.max(p1).max(p2) < -r {
                return false;
            }
        }
    }
    true
}

/// Clips the triangle to the box; returns (area of the part inside, its centroid).
/// The centroid is the triangle's own centroid when the inside part has zero area.
pub fn clipped_area(a: DVec3, b: DVec3, c: DVec3, lo: DVec3, hi: DVec3) -> (f64, DVec3) {
    let mut poly: Vec<DVec3> = vec![a, b, c];
    let mut next = Vec::with_capacity(9);
    for axis in 0..3 {
        for (bound, keep_above) in [(lo[axis], true), (hi[axis], false)] {
            next.clear();
            let inside = |p: &DVec3| if keep_above { p[axis] >= bound } else { p[axis] <= bound };
            for k in 0..poly.len() {
                let (p, q) = (poly[k], poly[(k + 1) % poly.len()]);
                let (ip, iq) = (inside(&p), inside(&q));
                if ip {
                    next.push(p);
                }
                if ip != iq {
                    let t = (bound - p[axis]) / (q[axis] - p[axis]);
                    let mut x = p + (q - p) * t;
                    x[axis] = bound;
                    next.push(x);
                }
            }
            std::mem::swap(&mut poly, &mut next);
            if poly.len() < 3 {
                return (0.0, (a + b + c) / 3.0);
            }
        }
    }
    // Fan: area-weighted centroid of the convex polygon.
    let (mut area, mut cen) = (0.0, DVec3::ZERO);
    for k in 1..poly.len() - 1 {
        let t = (poly[k] - poly[0]).cross(poly[k + 1] - poly[0]).length() * 0.5;
        area += t;
        cen += (poly[0] + poly[k] + poly[k + 1]) / 3.0 * t;
    }
    if area > 0.0 {
        (area, cen / area)
    } else {
        (0.0, (a + b + c) / 3.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn d(x: f64, y: f64, z: f64) -> DVec3 {
        DVec3::new(x, y, z)
    }

    #[test]
    fn overlap_cases() {
        let (lo, hi) = (DVec3::ZERO, DVec3::ONE);
        // Inside, crossing, touching a face, separated by the normal, by an edge axis.
        assert!(tri_box_overlap(
            d(0.2, 0.2, 0.5),
            d(0.8, 0.2, 0.5),
            d(0.5, 0.8, 0.5),
            lo,
            hi
        ));
        assert!(tri_box_overlap(
            d(-5.0, -5.0, 0.5),
            d(5.0, -5.0, 0.5),
            d(0.0, 5.0, 0.5),
            lo,
            hi
        ));
        assert!(tri_box_overlap(
            d(1.0, 0.0, 0.0),
            d(2.0, 0.0, 0.0),
            d(1.0, 1.0, 0.0),
            lo,
            hi
        ));
        assert!(!tri_box_overlap(
            d(0.0, 0.0, 1.5),
            d(1.0, 0.0, 1.5),
            d(0.0, 1.0, 1.5),
            lo,
            hi
        ));
        // A slanted triangle passing near a corner but not touching it (edge axis separates).
        assert!(!tri_box_overlap(
            d(2.1, 0.0, 0.0),
            d(0.0, 2.1, 0.0),
            d(2.1, 0.0, 1.0),
            lo,
            hi
        ));
    }

    #[test]
    fn clipped_area_sums_to_the_triangle_area() {
        let (a, b, c) = (d(0.3, 0.2, 0.1), d(3.7, 0.9, 2.2), d(1.1, 3.3, 0.7));
        let total = (b - a).cross(c - a).length() * 0.5;
        let mut sum = 0.0;
        for x in 0..4 {
            for y in 0..4 {
                for z in 0..3 {
                    let lo = d(x as f64, y as f64, z as f64);
                    let (ar, _) = clipped_area(a, b, c, lo, lo + DVec3::ONE);
                    if ar > 0.0 {
                        assert!(tri_box_overlap(a, b, c, lo, lo + DVec3::ONE));
                    }
                    sum += ar;
                }
            }
        }
        assert!((sum - total).abs() < 1e-9 * total.max(1.0), "{sum} vs {total}");
    }
}
