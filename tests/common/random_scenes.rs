//! Scenes made from proptest's random inputs, shared by the DAG build tests.

use std::collections::BTreeMap;

use glam::{Vec2, Vec3, Vec4};
use vastworld::scene::{Material, TriangleScene, VoxelScene};

/// A sparse voxel grid of 2^levels per side from (x, y, z, color byte) points (wrapped into
/// the grid); one corner voxel pins the extent so `min_levels` is `levels`.
#[allow(dead_code)]
pub fn voxel_scene(levels: u32, points: &[(u32, u32, u32, u8)]) -> VoxelScene {
    let side = 1u32 << levels;
    let mut map = BTreeMap::new();
    for &(x, y, z, c) in points {
        let color = Vec3::new(c as f32 / 255.0, (255 - c) as f32 / 255.0, (c / 2) as f32 / 255.0);
        map.insert([x % side, y % side, z % side], color);
    }
    map.entry([side - 1, 0, 0]).or_insert(Vec3::ONE);
    VoxelScene {
        size: [side; 3],
        voxels: map.into_iter().collect(),
    }
}

/// A triangle soup: each item is a triangle's three corners (9 coordinates), with normals
/// and vertex colors derived from them.
#[allow(dead_code)]
pub fn triangle_soup(tris: &[[f32; 9]]) -> TriangleScene {
    let mut s = TriangleScene::default();
    for (t, c) in tris.iter().enumerate() {
        for k in 0..3 {
            s.positions.push(Vec3::new(c[3 * k], c[3 * k + 1], c[3 * k + 2]));
            s.normals.push(Vec3::new(c[k], 1.0, c[3 + k]).normalize());
            s.uvs.push(Vec2::ZERO);
            s.colors
                .push(Vec4::new(0.2 + 0.1 * k as f32, (t % 5) as f32 / 5.0, 0.7, 1.0));
        }
        s.triangles.push([3 * t as u32, 3 * t as u32 + 1, 3 * t as u32 + 2]);
        s.triangle_material.push(0);
    }
    s.materials.push(Material::default());
    s
}
