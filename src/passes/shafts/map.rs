//! A single-channel f32 image (row-major, j = 0 on top): shadow maps, depth buffers,
//! visibility and hole maps.

use super::error::{ShaftsError, param};

/// The largest side any map may have (the Vulkan image limit the project uses).
pub const MAX_SIDE: u32 = 16384;

#[derive(Clone, Debug, PartialEq)]
pub struct Map {
    pub width: u32,
    pub height: u32,
    pub data: Vec<f32>,
}

impl Map {
    /// A `width`×`height` map filled with `value`; sides must be in 1..=16384.
    pub fn new(width: u32, height: u32, value: f32) -> Result<Self, ShaftsError> {
        check_size(width, height)?;
        Ok(Self {
            width,
            height,
            data: vec![value; width as usize * height as usize],
        })
    }

    /// A map whose texel (i, j) is `f(i, j)`.
    pub fn from_fn(width: u32, height: u32, f: impl Fn(u32, u32) -> f32) -> Result<Self, ShaftsError> {
        check_size(width, height)?;
        let data = (0..height)
            .flat_map(|j| (0..width).map(move |i| (i, j)))
            .map(|(i, j)| f(i, j))
            .collect();
        Ok(Self { width, height, data })
    }

    pub fn get(&self, i: u32, j: u32) -> f32 {
        self.data[j as usize * self.width as usize + i as usize]
    }

    pub fn set(&mut self, i: u32, j: u32, v: f32) {
        self.data[j as usize * self.width as usize + i as usize] = v;
    }

    /// Texel (i, j) with signed coordinates, `None` outside the map.
    pub fn get_signed(&self, i: i64, j: i64) -> Option<f32> {
        if i < 0 || j < 0 || i >= self.width as i64 || j >= self.height as i64 {
            return None;
        }
        Some(self.get(i as u32, j as u32))
    }

    /// The texel containing the continuous point (u, v) (texel (i, j) covers
    /// [i, i+1)×[j, j+1)), `None` outside.
    pub fn at_point(&self, u: f32, v: f32) -> Option<f32> {
        if !(u >= 0.0 && v >= 0.0) {
            return None;
        }
        self.get_signed(u.floor() as i64, v.floor() as i64)
    }
}

pub(crate) fn check_size(width: u32, height: u32) -> Result<(), ShaftsError> {
    if width == 0 || height == 0 || width > MAX_SIDE || height > MAX_SIDE {
        return param(format!(
            "map size {width}x{height} must be at least 1x1 and at most {MAX_SIDE}x{MAX_SIDE}"
        ));
    }
    Ok(())
}
