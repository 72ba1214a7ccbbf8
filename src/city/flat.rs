//! Flat-shaded mesh building: every triangle gets its own three vertices so the face
//! normal is exact (buildings read as crisp boxes), and soft per-building colors.

use crate::mesh::{Mesh, Vertex};

/// Appends one triangle with its face normal (+Y when degenerate).
pub fn push_triangle(mesh: &mut Mesh, p: [[f32; 3]; 3], color: [f32; 3]) {
    let e1 = [0, 1, 2].map(|k| p[1][k] - p[0][k]);
    let e2 = [0, 1, 2].map(|k| p[2][k] - p[0][k]);
    let n = [
        e1[1] * e2[2] - e1[2] * e2[1],
        e1[2] * e2[0] - e1[0] * e2[2],
        e1[0] * e2[1] - e1[1] * e2[0],
    ];
    let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    let normal = if len > 0.0 && len.is_finite() {
        n.map(|c| c / len)
    } else {
        [0.0, 1.0, 0.0]
    };
    for position in p {
        mesh.indices.push(mesh.vertices.len() as u32);
        mesh.vertices.push(Vertex {
            position,
            normal,
            color,
        });
    }
}

/// Appends an axis-aligned box (12 outward-facing triangles).
pub fn push_box(mesh: &mut Mesh, lo: [f32; 3], hi: [f32; 3], color: [f32; 3]) {
    let c = |i: usize| {
        [
            if i & 1 != 0 { hi[0] } else { lo[0] },
            if i & 2 != 0 { hi[1] } else { lo[1] },
            if i & 4 != 0 { hi[2] } else { lo[2] },
        ]
    };
    // Faces as corner quads (counter-clockwise seen from outside).
    for q in [
        [0, 4, 6, 2],
        [1, 3, 7, 5],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 2, 3, 1],
        [4, 5, 7, 6],
    ] {
        push_triangle(mesh, [c(q[0]), c(q[1]), c(q[2])], color);
        push_triangle(mesh, [c(q[0]), c(q[2]), c(q[3])], color);
    }
}

/// Appends a horizontal quad at height `y` (normal +Y).
pub fn push_ground_quad(mesh: &mut Mesh, x0: f32, z0: f32, x1: f32, z1: f32, y: f32, color: [f32; 3]) {
    push_triangle(mesh, [[x0, y, z0], [x0, y, z1], [x1, y, z1]], color);
    push_triangle(mesh, [[x0, y, z0], [x1, y, z1], [x1, y, z0]], color);
}

/// A light pastel linear-RGB color hashed from a name (stable across runs).
pub fn pastel(name: &str) -> [f32; 3] {
    // FNV-1a: deterministic, no dependency on the std hasher's seed.
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in name.bytes() {
        h = (h ^ b as u64).wrapping_mul(0x0100_0000_01b3);
    }
    [0, 1, 2].map(|k| 0.55 + 0.35 * (((h >> (k * 16)) & 0xffff) as f32 / 65535.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_normals_point_outwards() {
        let mut m = Mesh::default();
        push_box(&mut m, [0.0; 3], [1.0, 2.0, 3.0], [1.0; 3]);
        assert_eq!(m.triangle_count(), 12);
        for t in m.indices.chunks_exact(3) {
            let v = &m.vertices[t[0] as usize];
            let c = [0.5, 1.0, 1.5];
            let d: f32 = (0..3).map(|k| (v.position[k] - c[k]) * v.normal[k]).sum();
            assert!(d > 0.0);
        }
        assert_eq!(pastel("a"), pastel("a"));
        assert_ne!(pastel("a"), pastel("b"));
    }
}
