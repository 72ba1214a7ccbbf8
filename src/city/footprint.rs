//! Building footprints: the union of a mesh's triangles projected to the ground (world
//! x, z), courtyards kept as holes, simplified to a vertex budget.
//!
//! Rings are stored with exteriors counter-clockwise and holes clockwise (positive /
//! negative shoelace area in (x, z)), which is how [`to_multipolygon`] tells them apart.

use geo::{Area, BooleanOps, BoundingRect, Coord, LineString, MultiPolygon, Polygon, Simplify, Validation};

use super::Footprint;
use crate::mesh::Mesh;

/// Default vertex budget of a footprint (all rings together).
pub const DEFAULT_MAX_VERTICES: usize = 64;
/// Projected triangles smaller than this (m²) add nothing: walls project to slivers.
const MIN_TRIANGLE_AREA: f64 = 1e-6;
/// Triangles with area / (longest edge)² below this are slivers (near-vertical walls).
const SLIVER_RATIO: f64 = 1e-5;
/// Pieces and holes of the union smaller than this (m²) are numerical crumbs.
const MIN_PIECE_AREA: f64 = 0.01;
/// Always-applied simplification (m): removes collinear points along shared edges.
const BASE_TOLERANCE: f64 = 1e-3;

/// The ground projections (x, z) of a mesh's triangles that have area.
pub fn ground_triangles(mesh: &Mesh) -> Vec<[[f64; 2]; 3]> {
    let mut out = Vec::with_capacity(mesh.indices.len() / 3);
    for t in mesh.indices.chunks_exact(3) {
        let Some(p) = t
            .iter()
            .map(|&i| {
                mesh.vertices
                    .get(i as usize)
                    .map(|v| [v.position[0] as f64, v.position[2] as f64])
            })
            .collect::<Option<Vec<_>>>()
        else {
            continue;
        };
        let tri = [p[0], p[1], p[2]];
        if let Some(tri) = oriented_if_solid(tri) {
            out.push(tri);
        }
    }
    out
}

/// The triangle counter-clockwise in (x, z), or None when it is (nearly) degenerate.
fn oriented_if_solid([a, b, c]: [[f64; 2]; 3]) -> Option<[[f64; 2]; 3]> {
    let cross = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
    let area = 0.5 * cross.abs();
    let d2 = |p: [f64; 2], q: [f64; 2]| (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2);
    let longest = d2(a, b).max(d2(b, c)).max(d2(c, a));
    if !area.is_finite() || area < MIN_TRIANGLE_AREA || area < SLIVER_RATIO * longest {
        return None;
    }
    Some(if cross > 0.0 { [a, b, c] } else { [a, c, b] })
}

fn ring(points: &[[f64; 2]]) -> LineString<f64> {
    LineString::from(points.iter().map(|p| Coord { x: p[0], y: p[1] }).collect::<Vec<_>>())
}

/// Unsigned area enclosed by a closed ring (`Area` gives 0 for line strings).
fn ring_area(r: &LineString<f64>) -> f64 {
    Polygon::new(r.clone(), vec![]).unsigned_area()
}

/// Union of the triangles (all counter-clockwise), without crumbs.
pub fn union_of_triangles(tris: &[[[f64; 2]; 3]]) -> MultiPolygon<f64> {
    let polys: Vec<Polygon<f64>> = tris.iter().map(|t| Polygon::new(ring(t), vec![])).collect();
    clean(geo::unary_union(&polys))
}

/// Drops tiny pieces and holes and collinear points.
fn clean(mp: MultiPolygon<f64>) -> MultiPolygon<f64> {
    let mp = mp.simplify(BASE_TOLERANCE);
    MultiPolygon::new(
        mp.into_iter()
            .filter(|p| p.exterior().0.len() >= 4 && ring_area(p.exterior()) >= MIN_PIECE_AREA)
            .map(|p| {
                let (ext, holes) = p.into_inner();
                let holes = holes
                    .into_iter()
                    .filter(|h| h.0.len() >= 4 && ring_area(h) >= MIN_PIECE_AREA)
                    .collect();
                Polygon::new(ext, holes)
            })
            .collect(),
    )
}

/// Vertices of all rings (closing points not counted).
pub fn vertex_count(mp: &MultiPolygon<f64>) -> usize {
    mp.iter()
        .map(|p| {
            std::iter::once(p.exterior())
                .chain(p.interiors())
                .map(|r| r.0.len().saturating_sub(1))
                .sum::<usize>()
        })
        .sum()
}

/// Simplifies (Ramer–Douglas–Peucker, growing tolerance) until at most `max_vertices`
/// remain and the result is valid; rings that collapse are dropped. Falls back to the
/// bounding rectangle.
pub fn simplify_to(mp: MultiPolygon<f64>, max_vertices: usize) -> MultiPolygon<f64> {
    if vertex_count(&mp) <= max_vertices || mp.0.is_empty() {
        return mp;
    }
    let Some(rect) = mp.bounding_rect() else { return mp };
    let mut eps = 0.02;
    let extent = rect.width().max(rect.height());
    while eps < extent {
        let s = MultiPolygon::new(
            mp.simplify(eps)
                .into_iter()
                .filter(|p| p.exterior().0.len() >= 4 && ring_area(p.exterior()) > 0.0)
                .map(|p| {
                    let (e, h) = p.into_inner();
                    Polygon::new(
                        e,
                        h.into_iter().filter(|h| h.0.len() >= 4 && ring_area(h) > 0.0).collect(),
                    )
                })
                .collect(),
        );
        if !s.0.is_empty() && vertex_count(&s) <= max_vertices && s.is_valid() {
            return s;
        }
        eps *= 1.5;
    }
    MultiPolygon::new(vec![rect.to_polygon()])
}

/// Footprint rings from polygons: exteriors counter-clockwise, holes clockwise, in f32.
pub fn from_multipolygon(mp: &MultiPolygon<f64>) -> Footprint {
    let mut rings = Vec::new();
    for p in mp {
        for (k, r) in std::iter::once(p.exterior()).chain(p.interiors()).enumerate() {
            let mut pts: Vec<[f32; 2]> = r.0.iter().map(|c| [c.x as f32, c.y as f32]).collect();
            if pts.len() > 1 && pts.first() == pts.last() {
                pts.pop();
            }
            pts.dedup();
            if pts.len() < 3 {
                continue;
            }
            let ccw = signed_area(&pts) > 0.0;
            if ccw != (k == 0) {
                pts.reverse();
            }
            rings.push(pts);
        }
    }
    Footprint { rings }
}

/// Shoelace area, positive for counter-clockwise rings in (x, z).
pub fn signed_area(r: &[[f32; 2]]) -> f64 {
    let mut a = 0.0;
    for k in 0..r.len() {
        let (p, q) = (r[k], r[(k + 1) % r.len()]);
        a += p[0] as f64 * q[1] as f64 - q[0] as f64 * p[1] as f64;
    }
    0.5 * a
}

/// Area of a footprint (exteriors minus holes).
pub fn area(f: &Footprint) -> f64 {
    f.rings.iter().map(|r| signed_area(r)).sum()
}

/// Polygons from footprint rings (by orientation; each hole goes to the smallest
/// exterior holding one of its points).
pub fn to_multipolygon(f: &Footprint) -> MultiPolygon<f64> {
    let as64 = |r: &[[f32; 2]]| r.iter().map(|p| [p[0] as f64, p[1] as f64]).collect::<Vec<_>>();
    let mut exteriors: Vec<(usize, f64)> = Vec::new();
    let mut holes: Vec<usize> = Vec::new();
    for (i, r) in f.rings.iter().enumerate() {
        let a = signed_area(r);
        if a > 0.0 {
            exteriors.push((i, a));
        } else if a < 0.0 {
            holes.push(i);
        }
    }
    let mut interiors: Vec<Vec<LineString<f64>>> = vec![Vec::new(); exteriors.len()];
    for h in holes {
        let hole = &f.rings[h];
        let owner = exteriors
            .iter()
            .enumerate()
            .filter(|(_, (e, _))| {
                let one = Footprint {
                    rings: vec![f.rings[*e].clone()],
                };
                hole.iter().any(|&p| one.contains(p))
            })
            .min_by(|a, b| a.1.1.total_cmp(&b.1.1))
            .map(|(k, _)| k);
        if let Some(k) = owner {
            interiors[k].push(ring(&as64(hole)));
        }
    }
    MultiPolygon::new(
        exteriors
            .iter()
            .zip(interiors)
            .map(|(&(e, _), holes)| Polygon::new(ring(&as64(&f.rings[e])), holes))
            .collect(),
    )
}

/// The footprint of a mesh: union of its ground-projected triangles, at most
/// `max_vertices` vertices. Empty when the mesh has no area seen from above.
pub fn footprint_of_mesh(mesh: &Mesh, max_vertices: usize) -> Footprint {
    let mp = union_of_triangles(&ground_triangles(mesh));
    from_multipolygon(&simplify_to(mp, max_vertices))
}

/// Union of two footprints, simplified to `max_vertices`.
pub fn union(a: &Footprint, b: &Footprint, max_vertices: usize) -> Footprint {
    let u = clean(to_multipolygon(a).union(&to_multipolygon(b)));
    from_multipolygon(&simplify_to(u, max_vertices))
}

/// Area (m²) of the intersection of two footprints.
pub fn intersection_area(a: &Footprint, b: &Footprint) -> f64 {
    to_multipolygon(a).intersection(&to_multipolygon(b)).unsigned_area()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::Vertex;

    /// A flat mesh from ground polygons given as triangles in (x, z).
    fn mesh_of(tris: &[[[f32; 2]; 3]]) -> Mesh {
        let mut m = Mesh::default();
        for t in tris {
            for p in t {
                m.indices.push(m.vertices.len() as u32);
                m.vertices.push(Vertex {
                    position: [p[0], 3.0, p[1]],
                    normal: [0.0, 1.0, 0.0],
                    color: [1.0; 3],
                });
            }
        }
        m
    }

    fn quad(x0: f32, z0: f32, x1: f32, z1: f32) -> [[[f32; 2]; 3]; 2] {
        [[[x0, z0], [x1, z0], [x1, z1]], [[x0, z0], [x1, z1], [x0, z1]]]
    }

    #[test]
    fn l_shape_is_not_its_hull() {
        let mut tris = Vec::new();
        tris.extend(quad(0.0, 0.0, 10.0, 4.0));
        tris.extend(quad(0.0, 4.0, 4.0, 10.0));
        let f = footprint_of_mesh(&mesh_of(&tris), 64);
        assert_eq!(f.rings.len(), 1);
        assert_eq!(f.rings[0].len(), 6, "{:?}", f.rings);
        assert!((area(&f) - 64.0).abs() < 1e-3, "area {}", area(&f));
        assert!(!f.contains([8.0, 8.0]));
        assert!(f.contains([2.0, 8.0]));
    }

    #[test]
    fn courtyard_stays_a_hole() {
        let mut tris = Vec::new();
        tris.extend(quad(0.0, 0.0, 10.0, 3.0));
        tris.extend(quad(0.0, 7.0, 10.0, 10.0));
        tris.extend(quad(0.0, 3.0, 3.0, 7.0));
        tris.extend(quad(7.0, 3.0, 10.0, 7.0));
        let f = footprint_of_mesh(&mesh_of(&tris), 64);
        assert_eq!(f.rings.len(), 2, "{:?}", f.rings);
        assert!((area(&f) - 84.0).abs() < 1e-3);
        assert!(!f.contains([5.0, 5.0]));
        assert!(f.contains([1.0, 5.0]));
        let back = from_multipolygon(&to_multipolygon(&f));
        assert_eq!(back, f, "ring orientation round trip");
    }

    #[test]
    fn walls_only_give_an_empty_footprint() {
        let mut m = Mesh::default();
        for (k, p) in [[0.0, 0.0, 0.0], [5.0, 0.0, 0.0], [5.0, 3.0, 0.0]].iter().enumerate() {
            m.indices.push(k as u32);
            m.vertices.push(Vertex {
                position: *p,
                normal: [0.0; 3],
                color: [0.0; 3],
            });
        }
        assert!(footprint_of_mesh(&m, 64).rings.is_empty());
    }

    #[test]
    fn simplification_respects_the_limit() {
        // A 200-gon (circle of radius 10).
        let n = 200;
        let pts: Vec<[f32; 2]> = (0..n)
            .map(|k| {
                let a = k as f32 / n as f32 * std::f32::consts::TAU;
                [10.0 * a.cos(), 10.0 * a.sin()]
            })
            .collect();
        let tris: Vec<[[f32; 2]; 3]> = (0..n).map(|k| [[0.0, 0.0], pts[k], pts[(k + 1) % n]]).collect();
        let m = mesh_of(&tris);
        for limit in [64, 16, 5, 3] {
            let f = footprint_of_mesh(&m, limit);
            assert!(f.edge_count() <= limit.max(4), "{limit}: {}", f.edge_count());
            assert!(f.rings.iter().all(|r| r.len() >= 3));
            assert!(area(&f) > 200.0, "{limit}: area {}", area(&f));
        }
        assert!(footprint_of_mesh(&m, 1000).edge_count() > 150);
    }

    #[test]
    fn overlap_area() {
        let a = footprint_of_mesh(&mesh_of(&quad(0.0, 0.0, 4.0, 4.0)), 64);
        let b = footprint_of_mesh(&mesh_of(&quad(3.0, 0.0, 7.0, 4.0)), 64);
        let c = footprint_of_mesh(&mesh_of(&quad(4.0, 0.0, 8.0, 4.0)), 64);
        assert!((intersection_area(&a, &b) - 4.0).abs() < 1e-6);
        assert!(intersection_area(&a, &c) < 1e-9);
        assert!((area(&union(&a, &b, 64)) - 28.0).abs() < 1e-6);
    }
}
