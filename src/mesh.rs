//! Indexed triangle meshes for the raster passes, and the procedural demo mesh.

use glam::{Mat3, Vec3};

/// One vertex as the raster pipelines read it (binding 0, stride 36).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Vertex {
    pub position: [f32; 3],
    pub normal: [f32; 3],
    /// Linear RGB albedo.
    pub color: [f32; 3],
}

const _: () = assert!(std::mem::size_of::<Vertex>() == 36);

/// An indexed triangle list.
#[derive(Clone, Debug, Default)]
pub struct Mesh {
    pub vertices: Vec<Vertex>,
    pub indices: Vec<u32>,
}

impl Mesh {
    pub fn triangle_count(&self) -> usize {
        self.indices.len() / 3
    }

    /// Checks that indices are in range and form whole triangles, positions are finite.
    pub fn validate(&self) -> Result<(), String> {
        if self.indices.len() % 3 != 0 {
            return Err(format!("{} indices do not form whole triangles", self.indices.len()));
        }
        if let Some((k, &i)) = self
            .indices
            .iter()
            .enumerate()
            .find(|&(_, &i)| i as usize >= self.vertices.len())
        {
            return Err(format!(
                "index {k} = {i} is out of range ({} vertices)",
                self.vertices.len()
            ));
        }
        if let Some(v) = self
            .vertices
            .iter()
            .position(|v| !v.position.iter().all(|c| c.is_finite()))
        {
            return Err(format!("vertex {v} has a non-finite position"));
        }
        Ok(())
    }

    /// The mesh as a scene for the voxelizer (vertex colors carry the albedo).
    pub fn to_scene(&self) -> crate::scene::TriangleScene {
        use glam::Vec2;
        let v = &self.vertices;
        crate::scene::TriangleScene {
            positions: v.iter().map(|v| Vec3::from(v.position)).collect(),
            normals: v.iter().map(|v| Vec3::from(v.normal)).collect(),
            uvs: vec![Vec2::ZERO; v.len()],
            colors: v.iter().map(|v| Vec3::from(v.color).extend(1.0)).collect(),
            triangles: self.indices.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect(),
            triangle_material: vec![0; self.indices.len() / 3],
            materials: vec![crate::scene::Material::default()],
            textures: vec![],
        }
    }

    fn push(&mut self, p: Vec3, n: Vec3, c: Vec3) -> u32 {
        self.vertices.push(Vertex {
            position: p.into(),
            normal: n.normalize_or_zero().into(),
            color: c.into(),
        });
        (self.vertices.len() - 1) as u32
    }

    /// Appends a (u, v) parametric surface of `nu`×`nv` quads, two triangles each.
    fn surface(&mut self, nu: u32, nv: u32, f: impl Fn(f32, f32) -> (Vec3, Vec3, Vec3)) {
        let base = self.vertices.len() as u32;
        for j in 0..=nv {
            for i in 0..=nu {
                let (p, n, c) = f(i as f32 / nu as f32, j as f32 / nv as f32);
                self.push(p, n, c);
            }
        }
        let row = nu + 1;
        for j in 0..nv {
            for i in 0..nu {
                let a = base + j * row + i;
                let (b, c, d) = (a + 1, a + row, a + row + 1);
                self.indices.extend_from_slice(&[a, c, b, b, c, d]);
            }
        }
    }

    /// The procedural demo scene: a checkered ground, a sphere, a torus and a tilted box,
    /// all within |x|, |z| ≤ 3 and 0 ≤ y ≤ 2.
    pub fn demo() -> Self {
        let mut m = Mesh::default();
        // Ground: 12×12 checkered cells with their own vertices (colors do not blend).
        for cj in 0..12 {
            for ci in 0..12 {
                let c = if (ci + cj) % 2 == 0 {
                    Vec3::splat(0.55)
                } else {
                    Vec3::splat(0.22)
                };
                let (x0, z0) = (-3.0 + 0.5 * ci as f32, -3.0 + 0.5 * cj as f32);
                m.surface(1, 1, |u, v| (Vec3::new(x0 + 0.5 * u, 0.0, z0 + 0.5 * v), Vec3::Y, c));
            }
        }
        // Sphere of radius 0.9 at (0, 0.9, 0), colored by latitude.
        let center = Vec3::new(0.0, 0.9, 0.0);
        m.surface(40, 20, |u, v| {
            let (phi, theta) = (u * std::f32::consts::TAU, v * std::f32::consts::PI);
            let n = Vec3::new(theta.sin() * phi.cos(), theta.cos(), theta.sin() * phi.sin());
            (center + 0.9 * n, n, Vec3::new(0.8, 0.25 + 0.5 * v, 0.1))
        });
        // Torus at (1.9, 0.35, 1.2), major 0.7, minor 0.28, lying flat.
        let tc = Vec3::new(1.9, 0.35, 1.2);
        m.surface(36, 14, |u, v| {
            let (a, b) = (u * std::f32::consts::TAU, v * std::f32::consts::TAU);
            let ring = Vec3::new(a.cos(), 0.0, a.sin());
            let n = ring * b.cos() + Vec3::Y * b.sin();
            (tc + ring * 0.7 + n * 0.28, n, Vec3::new(0.1, 0.35, 0.85))
        });
        // A box rotated 30° about Y and tilted 10° about X.
        let rot = Mat3::from_rotation_y(30f32.to_radians()) * Mat3::from_rotation_x(10f32.to_radians());
        let bc = Vec3::new(-1.8, 0.7, -1.0);
        let half = Vec3::new(0.5, 0.6, 0.45);
        for axis in 0..3 {
            for sign in [-1.0f32, 1.0] {
                let mut n = Vec3::ZERO;
                n[axis] = sign;
                let (ua, va) = ((axis + 1) % 3, (axis + 2) % 3);
                m.surface(2, 2, |u, v| {
                    let mut p = n * half;
                    p[ua] = (2.0 * u - 1.0) * half[ua] * sign;
                    p[va] = (2.0 * v - 1.0) * half[va];
                    (bc + rot * p, rot * n, Vec3::new(0.9, 0.85, 0.7))
                });
            }
        }
        m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn demo_mesh_is_valid() {
        let m = Mesh::demo();
        m.validate().unwrap();
        assert!(m.triangle_count() > 2000);
        let ymin = m.vertices.iter().map(|v| v.position[1]).fold(f32::MAX, f32::min);
        assert!(ymin > -0.2);
    }

    #[test]
    fn validate_rejects_bad_meshes() {
        let mut m = Mesh::demo();
        m.indices.push(0);
        assert!(m.validate().is_err());
        let mut m = Mesh::demo();
        let last = m.indices.len() - 1;
        m.indices[last] = u32::MAX;
        assert!(m.validate().unwrap_err().contains("out of range"));
        let mut m = Mesh::demo();
        m.vertices[3].position[1] = f32::NAN;
        assert!(m.validate().is_err());
    }
}
