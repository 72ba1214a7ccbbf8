//! The world → grid transform (DESIGN.md §2): a uniform scale and offset that fit the scene
//! bounds into the 2^L cube, the longest axis filling it.

use glam::{DVec3, Vec3};

/// Highest supported level count (2^17 = 131072 voxels per side).
pub const MAX_LEVELS: u32 = 17;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridTransform {
    pub levels: u32,
    /// grid = (world − origin) · scale
    pub origin: DVec3,
    pub scale: f64,
}

impl GridTransform {
    /// Fits the box [lo, hi] into 2^levels voxels per side.
    pub fn fit(lo: Vec3, hi: Vec3, levels: u32) -> Result<Self, String> {
        check_levels(levels)?;
        let (lo, hi) = (lo.as_dvec3(), hi.as_dvec3());
        if !lo.is_finite() || !hi.is_finite() {
            return Err("scene bounds are not finite".into());
        }
        let extent = (hi - lo).max_element();
        if extent <= 0.0 || !extent.is_finite() {
            return Err("scene bounds have zero extent".into());
        }
        Ok(Self {
            levels,
            origin: lo,
            scale: (1u64 << levels) as f64 / extent,
        })
    }

    /// The identity transform of a voxel scene (grid = world).
    pub fn identity(levels: u32) -> Self {
        Self {
            levels,
            origin: DVec3::ZERO,
            scale: 1.0,
        }
    }

    pub fn side(&self) -> u32 {
        1 << self.levels
    }

    pub fn to_grid(&self, w: DVec3) -> DVec3 {
        (w - self.origin) * self.scale
    }

    pub fn to_world(&self, g: DVec3) -> DVec3 {
        g / self.scale + self.origin
    }
}

/// L must be 1..=17.
pub fn check_levels(levels: u32) -> Result<(), String> {
    if levels == 0 || levels > MAX_LEVELS {
        return Err(format!("levels = {levels}: must be 1..={MAX_LEVELS}"));
    }
    Ok(())
}
