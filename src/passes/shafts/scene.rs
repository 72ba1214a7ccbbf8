//! A scene as the light-shaft raster passes read it: triangles with uv and material, and
//! the textures' texels packed in one array, so the shadow map can honour alpha-cutout
//! materials (leaf cards) exactly as the CPU reference does. `.vox` scenes become meshes
//! of their exposed voxel faces.
//!
//! Texture lookups are nearest-texel (`floor(uv·size)`, wrapped) on both sides so the
//! alpha test is decided by the same texel; albedo comes from the same texel.

use glam::{Vec2, Vec3, Vec4};

use crate::scene::{AlphaMode, SceneData, TriangleScene, VoxelScene, Wrap};

/// One vertex (binding 0, 48 bytes).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct ShaftVertex {
    pub position: [f32; 3],
    pub normal: [f32; 3],
    pub uv: [f32; 2],
    /// Linear RGB: vertex color × the material's base color.
    pub color: [f32; 3],
    pub material: u32,
}
const _: () = assert!(std::mem::size_of::<ShaftVertex>() == 48);

/// std430 material record.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct ShaftMaterial {
    /// Alpha cutoff; < 0 for opaque.
    pub cutoff: f32,
    /// Base-color alpha factor (times vertex alpha).
    pub alpha: f32,
    /// Texture index, or −1.
    pub texture: i32,
    pub pad: u32,
}

/// std430 texture record: texels at `offset..offset + width·height` of the texel array.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct ShaftTexture {
    pub offset: u32,
    pub width: u32,
    pub height: u32,
    /// Wrap modes: bits 0–1 s, bits 2–3 t (0 repeat, 1 clamp, 2 mirrored).
    pub wrap: u32,
}

#[derive(Clone, Debug, Default)]
pub struct ShaftScene {
    pub vertices: Vec<ShaftVertex>,
    pub indices: Vec<u32>,
    pub materials: Vec<ShaftMaterial>,
    pub textures: Vec<ShaftTexture>,
    /// Linear RGBA8 texels of every texture (r in the low byte).
    pub texels: Vec<u32>,
}

/// The most texels the packed array takes (a 128 MiB storage binding holds 32 M).
pub const MAX_TEXELS: usize = 32 << 20;
/// The most (unindexed) vertices a shaft scene takes: 11 M triangles, 1.5 GiB. Checked as
/// they are made, so a small file of many exposed voxels cannot claim tens of gigabytes.
pub const MAX_VERTICES: usize = 1 << 25;

fn room_for(s: &ShaftScene, more: usize, limit: usize) -> Result<(), String> {
    if s.vertices.len() + more > limit {
        return Err(format!(
            "the scene makes more than {limit} vertices ({} triangles)",
            limit / 3
        ));
    }
    Ok(())
}

fn wrap_code(w: Wrap) -> u32 {
    match w {
        Wrap::Repeat => 0,
        Wrap::ClampToEdge => 1,
        Wrap::MirroredRepeat => 2,
    }
}

fn wrap(i: i64, n: u32, code: u32) -> u32 {
    let n = n as i64;
    (match code {
        0 => i.rem_euclid(n),
        1 => i.clamp(0, n - 1),
        _ => {
            let p = i.rem_euclid(2 * n);
            if p < n { p } else { 2 * n - 1 - p }
        }
    }) as u32
}

fn unorm8(v: f32) -> u32 {
    (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u32
}

impl ShaftScene {
    pub fn from_scene(data: &SceneData) -> Result<Self, String> {
        match data {
            SceneData::Triangles(t) => Self::from_triangles(t),
            SceneData::Voxels(v) => Self::from_voxels(v),
        }
    }

    pub fn from_triangles(t: &TriangleScene) -> Result<Self, String> {
        Self::from_triangles_within(t, MAX_VERTICES)
    }

    fn from_triangles_within(t: &TriangleScene, limit: usize) -> Result<Self, String> {
        let mut s = ShaftScene::default();
        for tex in &t.textures {
            if s.texels.len() + tex.texels.len() > MAX_TEXELS {
                return Err(format!("the textures hold more than {MAX_TEXELS} texels"));
            }
            s.textures.push(ShaftTexture {
                offset: s.texels.len() as u32,
                width: tex.width,
                height: tex.height,
                wrap: wrap_code(tex.wrap_s) | (wrap_code(tex.wrap_t) << 2),
            });
            s.texels.extend(
                tex.texels
                    .iter()
                    .map(|c| unorm8(c.x) | (unorm8(c.y) << 8) | (unorm8(c.z) << 16) | (unorm8(c.w) << 24)),
            );
        }
        for m in &t.materials {
            let texture = match m.texture {
                Some(k) if k < t.textures.len() => k as i32,
                Some(k) => {
                    return Err(format!(
                        "material `{}` names texture {k} of {}",
                        m.name,
                        t.textures.len()
                    ));
                }
                None => -1,
            };
            s.materials.push(ShaftMaterial {
                cutoff: match m.alpha {
                    AlphaMode::Opaque => -1.0,
                    AlphaMode::Cutoff(c) => c,
                },
                alpha: m.base_color.w,
                texture,
                pad: 0,
            });
        }
        if s.materials.is_empty() {
            s.materials.push(ShaftMaterial {
                cutoff: -1.0,
                alpha: 1.0,
                texture: -1,
                pad: 0,
            });
        }
        let n = t.positions.len();
        for (k, tri) in t.triangles.iter().enumerate() {
            let m = t.triangle_material.get(k).copied().unwrap_or(0) as usize;
            if m >= s.materials.len() {
                return Err(format!("triangle {k} names material {m} of {}", s.materials.len()));
            }
            let base = t.materials.get(m).map(|m| m.base_color).unwrap_or(Vec4::ONE);
            room_for(&s, 3, limit)?;
            for &i in tri {
                let i = i as usize;
                if i >= n {
                    return Err(format!("triangle {k} names vertex {i} of {n}"));
                }
                let c = t.colors.get(i).copied().unwrap_or(Vec4::ONE) * base;
                s.indices.push(s.vertices.len() as u32);
                s.vertices.push(ShaftVertex {
                    position: t.positions[i].into(),
                    normal: t.normals.get(i).copied().unwrap_or(Vec3::Y).into(),
                    uv: t.uvs.get(i).copied().unwrap_or(Vec2::ZERO).into(),
                    color: c.truncate().into(),
                    material: m as u32,
                });
            }
        }
        s.check()?;
        Ok(s)
    }

    /// The exposed faces of every voxel as unit quads in grid space (+Y up).
    pub fn from_voxels(v: &VoxelScene) -> Result<Self, String> {
        Self::from_voxels_within(v, MAX_VERTICES)
    }

    fn from_voxels_within(v: &VoxelScene, limit: usize) -> Result<Self, String> {
        let filled: rustc_hash::FxHashSet<[u32; 3]> = v.voxels.iter().map(|(p, _)| *p).collect();
        let mut s = ShaftScene {
            materials: vec![ShaftMaterial {
                cutoff: -1.0,
                alpha: 1.0,
                texture: -1,
                pad: 0,
            }],
            ..Default::default()
        };
        for (p, color) in &v.voxels {
            let o = Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32);
            for axis in 0..3 {
                for side in [0u32, 1] {
                    let mut q = *p;
                    let exposed = if side == 1 {
                        q[axis] += 1;
                        !filled.contains(&q)
                    } else {
                        q[axis] == 0 || {
                            q[axis] -= 1;
                            !filled.contains(&q)
                        }
                    };
                    if !exposed {
                        continue;
                    }
                    let mut n = Vec3::ZERO;
                    n[axis] = if side == 1 { 1.0 } else { -1.0 };
                    let (u, w) = ((axis + 1) % 3, (axis + 2) % 3);
                    let corner = |a: f32, b: f32| {
                        let mut c = o;
                        c[axis] += side as f32;
                        c[u] += a;
                        c[w] += b;
                        c
                    };
                    let quad = [corner(0.0, 0.0), corner(1.0, 0.0), corner(1.0, 1.0), corner(0.0, 1.0)];
                    room_for(&s, 6, limit)?;
                    for k in [0, 1, 2, 0, 2, 3] {
                        s.indices.push(s.vertices.len() as u32);
                        s.vertices.push(ShaftVertex {
                            position: quad[k].into(),
                            normal: n.into(),
                            uv: [0.0; 2],
                            color: (*color).into(),
                            material: 0,
                        });
                    }
                }
            }
        }
        s.check()?;
        Ok(s)
    }

    fn check(&self) -> Result<(), String> {
        if self.indices.is_empty() {
            return Err("the scene has no triangles".into());
        }
        if self.vertices.len() > u32::MAX as usize / 2 {
            return Err(format!("{} vertices: too many", self.vertices.len()));
        }
        if let Some(k) = self
            .vertices
            .iter()
            .position(|v| !v.position.iter().all(|c| c.is_finite()))
        {
            return Err(format!("vertex {k} has a non-finite position"));
        }
        Ok(())
    }

    pub fn bounds(&self) -> (Vec3, Vec3) {
        let mut lo = Vec3::splat(f32::INFINITY);
        let mut hi = Vec3::splat(f32::NEG_INFINITY);
        for v in &self.vertices {
            lo = lo.min(v.position.into());
            hi = hi.max(v.position.into());
        }
        (lo, hi)
    }

    /// The texel of texture `t` at `uv` (nearest), as linear RGBA.
    pub fn texel(&self, t: usize, uv: Vec2) -> Vec4 {
        let tex = &self.textures[t];
        let x = (uv.x * tex.width as f32).floor();
        let y = (uv.y * tex.height as f32).floor();
        let clamp = |v: f32| if v.is_finite() { v.clamp(-1e9, 1e9) as i64 } else { 0 };
        let x = wrap(clamp(x), tex.width, tex.wrap & 3);
        let y = wrap(clamp(y), tex.height, (tex.wrap >> 2) & 3);
        let p = self.texels[tex.offset as usize + (y * tex.width + x) as usize];
        Vec4::new(
            (p & 255) as f32,
            ((p >> 8) & 255) as f32,
            ((p >> 16) & 255) as f32,
            (p >> 24) as f32,
        ) / 255.0
    }

    /// Albedo (rgb) and coverage alpha of triangle `tri` at barycentrics `b`; `None` when
    /// an alpha-cutout material discards it (the shaders' `shaft_surface`).
    pub fn surface(&self, tri: usize, b: Vec3) -> Option<Vec3> {
        let v = |k: usize| &self.vertices[self.indices[3 * tri + k] as usize];
        let (v0, v1, v2) = (v(0), v(1), v(2));
        let uv = Vec2::from(v0.uv) * b.x + Vec2::from(v1.uv) * b.y + Vec2::from(v2.uv) * b.z;
        let color = Vec3::from(v0.color) * b.x + Vec3::from(v1.color) * b.y + Vec3::from(v2.color) * b.z;
        let m = &self.materials[v0.material as usize];
        let t = if m.texture >= 0 {
            self.texel(m.texture as usize, uv)
        } else {
            Vec4::ONE
        };
        if m.cutoff >= 0.0 && t.w * m.alpha < m.cutoff {
            return None;
        }
        Some(color * t.truncate())
    }
}

impl ShaftScene {
    /// The triangles whose material is (`keep` = true) or is not in `materials`, for the
    /// separate shadow maps of hole creation restricted to chosen objects.
    pub fn subset(&self, materials: &[u32], keep: bool) -> ShaftScene {
        let mut s = ShaftScene {
            materials: self.materials.clone(),
            textures: self.textures.clone(),
            texels: self.texels.clone(),
            ..Default::default()
        };
        for t in self.indices.chunks_exact(3) {
            let m = self.vertices[t[0] as usize].material;
            if materials.contains(&m) == keep {
                for &i in t {
                    s.indices.push(s.vertices.len() as u32);
                    s.vertices.push(self.vertices[i as usize]);
                }
            }
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn voxels_become_their_exposed_faces() {
        // Two voxels side by side along x: 12 faces minus the 2 they share.
        let v = VoxelScene {
            size: [2, 1, 1],
            voxels: vec![
                ([0, 0, 0], Vec3::new(1.0, 0.0, 0.0)),
                ([1, 0, 0], Vec3::new(0.0, 1.0, 0.0)),
            ],
        };
        let s = ShaftScene::from_voxels(&v).unwrap();
        assert_eq!(s.indices.len(), 10 * 6);
        let (lo, hi) = s.bounds();
        assert_eq!((lo, hi), (Vec3::ZERO, Vec3::new(2.0, 1.0, 1.0)));
        // No face lies on the shared plane x = 1 between them.
        for t in s.indices.chunks_exact(3) {
            let on_shared = t.iter().all(|&i| s.vertices[i as usize].position[0] == 1.0);
            assert!(!on_shared, "an inner face was kept");
        }
    }

    /// Past the vertex limit the scene is an error naming it, not an allocation of
    /// whatever the input implies.
    #[test]
    fn vertex_limit_is_checked_while_building() {
        // Three isolated voxels: 3 × 36 vertices.
        let v = VoxelScene {
            size: [6, 1, 1],
            voxels: (0..3).map(|i| ([2 * i, 0, 0], Vec3::ONE)).collect(),
        };
        assert_eq!(ShaftScene::from_voxels_within(&v, 108).unwrap().vertices.len(), 108);
        let e = ShaftScene::from_voxels_within(&v, 107).unwrap_err();
        assert!(e.contains("more than 107 vertices"), "{e}");
        let t = crate::mesh::Mesh::demo().to_scene();
        let tris = t.triangles.len();
        assert_eq!(
            ShaftScene::from_triangles_within(&t, 3 * tris).unwrap().indices.len(),
            3 * tris
        );
        assert!(ShaftScene::from_triangles_within(&t, 3 * tris - 1).is_err());
    }

    #[test]
    fn alpha_cutout_uses_the_nearest_texel() {
        let mut s = ShaftScene {
            materials: vec![ShaftMaterial {
                cutoff: 0.5,
                alpha: 1.0,
                texture: 0,
                pad: 0,
            }],
            textures: vec![ShaftTexture {
                offset: 0,
                width: 2,
                height: 1,
                wrap: 1,
            }],
            texels: vec![0xff00_00ff, 0x0000_ff00],
            ..Default::default()
        };
        for (k, uv) in [[0.0f32, 0.0], [1.0, 0.0], [1.0, 1.0]].into_iter().enumerate() {
            s.indices.push(k as u32);
            s.vertices.push(ShaftVertex {
                position: [k as f32, 0.0, 0.0],
                normal: [0.0, 1.0, 0.0],
                uv,
                color: [1.0; 3],
                material: 0,
            });
        }
        // u = 0.2 → texel 0 (opaque red); u = 0.8 → texel 1 (alpha 0: cut out).
        let red = s.surface(0, Vec3::new(0.8, 0.2, 0.0)).unwrap();
        assert!((red - Vec3::X).length() < 1e-6);
        assert!(s.surface(0, Vec3::new(0.2, 0.4, 0.4)).is_none());
    }
}
