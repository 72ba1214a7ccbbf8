//! A procedural city: a grid of blocks between streets, each block with a few box and
//! L-shaped buildings of varied heights (towers beside low buildings, seed Fig. 4.7).
//! Streets have a known width along known center lines, for tests of the views.

use super::flat::{pastel, push_box, push_ground_quad};
use super::{Building, City, footprint};
use crate::mesh::Mesh;

/// Side of a square block between streets (m).
pub const BLOCK_SIZE: f32 = 60.0;
/// Street width (m).
pub const STREET_WIDTH: f32 = 12.0;
/// Gap between lots inside a block, and lot inset (m): buildings never touch.
const LOT_GAP: f32 = 4.0;
const LOT_INSET: f32 = 2.0;

/// A generated city and where its streets run.
#[derive(Clone, Debug)]
pub struct GridCity {
    pub city: City,
    /// x of the center lines of the streets running along z (`blocks_x + 1` of them).
    pub street_x: Vec<f32>,
    /// z of the center lines of the streets running along x (`blocks_z + 1` of them).
    pub street_z: Vec<f32>,
    pub street_width: f32,
}

/// Street center lines for `blocks` blocks, centered on 0.
pub fn street_centers(blocks: u32) -> Vec<f32> {
    let pitch = BLOCK_SIZE + STREET_WIDTH;
    (0..=blocks).map(|i| (i as f32 - blocks as f32 / 2.0) * pitch).collect()
}

/// splitmix64: small, deterministic, good enough for layout.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    /// Uniform in [lo, hi).
    fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * ((self.next() >> 40) as f32 / (1u64 << 24) as f32)
    }
    fn chance(&mut self, p: f32) -> bool {
        self.range(0.0, 1.0) < p
    }
}

/// A `blocks_x` × `blocks_z` grid city, the same for the same seed.
pub fn grid_city(blocks_x: u32, blocks_z: u32, seed: u64) -> GridCity {
    let street_x = street_centers(blocks_x);
    let street_z = street_centers(blocks_z);
    let mut rng = Rng(seed ^ 0x5eed_c17e);
    let half = STREET_WIDTH / 2.0;
    let lot = (BLOCK_SIZE - LOT_GAP) / 2.0;
    let mut buildings = Vec::new();
    for (bi, &sx) in street_x[..blocks_x as usize].iter().enumerate() {
        for (bj, &sz) in street_z[..blocks_z as usize].iter().enumerate() {
            let (bx, bz) = (sx + half, sz + half);
            for k in 0..4 {
                if rng.chance(0.1) {
                    continue; // an empty lot (a square)
                }
                let x0 = bx + (k % 2) as f32 * (lot + LOT_GAP) + LOT_INSET;
                let z0 = bz + (k / 2) as f32 * (lot + LOT_GAP) + LOT_INSET;
                let size = lot - 2.0 * LOT_INSET;
                let (w, d) = (rng.range(0.6, 1.0) * size, rng.range(0.6, 1.0) * size);
                let height = if rng.chance(0.25) {
                    rng.range(40.0, 120.0)
                } else {
                    rng.range(6.0, 20.0)
                };
                let name = format!("block_{bi}_{bj}_lot_{k}");
                let color = pastel(&name);
                let mut mesh = Mesh::default();
                if rng.chance(0.25) {
                    // L: a full-width wing and a narrow wing touching it.
                    let (wa, wb) = (rng.range(0.3, 0.5) * d, rng.range(0.3, 0.5) * w);
                    push_box(&mut mesh, [x0, 0.0, z0], [x0 + w, height, z0 + wa], color);
                    push_box(&mut mesh, [x0, 0.0, z0 + wa], [x0 + wb, height, z0 + d], color);
                } else {
                    push_box(&mut mesh, [x0, 0.0, z0], [x0 + w, height, z0 + d], color);
                }
                let mut b = Building {
                    name,
                    footprint: footprint::footprint_of_mesh(&mesh, footprint::DEFAULT_MAX_VERTICES),
                    mesh,
                    ..Default::default()
                };
                b.update_bbox();
                buildings.push(b);
            }
        }
    }
    let mut context = Mesh::default();
    let (xa, xb) = (street_x[0] - half, street_x[street_x.len() - 1] + half);
    let (za, zb) = (street_z[0] - half, street_z[street_z.len() - 1] + half);
    push_ground_quad(&mut context, xa, za, xb, zb, 0.0, [0.55, 0.58, 0.5]);
    // Streets just above the ground (no z-fighting), darker.
    let street = [0.16, 0.16, 0.17];
    for &x in &street_x {
        push_ground_quad(&mut context, x - half, za, x + half, zb, 0.15, street);
    }
    for &z in &street_z {
        push_ground_quad(&mut context, xa, z - half, xb, z + half, 0.15, street);
    }
    GridCity {
        city: City {
            buildings,
            context,
            origin: [0.0; 3],
        },
        street_x,
        street_z,
        street_width: STREET_WIDTH,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deterministic_varied_and_off_the_streets() {
        let g = grid_city(3, 2, 7);
        let again = grid_city(3, 2, 7);
        assert_eq!(g.city.buildings.len(), again.city.buildings.len());
        assert!(
            g.city
                .buildings
                .iter()
                .zip(&again.city.buildings)
                .all(|(a, b)| a.mesh.vertices == b.mesh.vertices)
        );
        let other = grid_city(3, 2, 8);
        assert!(
            other
                .city
                .buildings
                .iter()
                .zip(&g.city.buildings)
                .any(|(a, b)| a.bbox_max != b.bbox_max)
        );
        assert_eq!(g.street_x.len(), 4);
        assert_eq!(g.street_z.len(), 3);
        assert!(g.city.buildings.len() >= 12);
        let heights: Vec<f32> = g.city.buildings.iter().map(|b| b.bbox_max[1]).collect();
        assert!(heights.iter().any(|&h| h > 40.0) && heights.iter().any(|&h| h < 20.0));
        let mut l_shapes = 0;
        for b in &g.city.buildings {
            assert_eq!(b.bbox_min[1], 0.0);
            assert!(!b.footprint.rings.is_empty());
            let box_area = (b.bbox_max[0] - b.bbox_min[0]) as f64 * (b.bbox_max[2] - b.bbox_min[2]) as f64;
            let a = footprint::area(&b.footprint);
            if a < 0.9 * box_area {
                l_shapes += 1;
                assert_eq!(b.footprint.rings[0].len(), 6);
            }
            for p in b.footprint.rings.iter().flatten() {
                assert!(g.street_x.iter().all(|x| (p[0] - x).abs() > g.street_width / 2.0));
                assert!(g.street_z.iter().all(|z| (p[1] - z).abs() > g.street_width / 2.0));
            }
        }
        assert!(l_shapes > 0);
    }
}
