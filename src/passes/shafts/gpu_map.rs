//! A [`Map`] on the GPU: a storage buffer of `width·height` f32 (row-major, j = 0 on top),
//! the currency of the light-shaft compute passes (shadow maps, hole maps, visibility).

use crate::gpu::{Buffer, GpuContext, GpuError, GpuResult, MemoryLocation, vk};

use super::Map;

pub struct GpuMap {
    pub buffer: Buffer,
    pub width: u32,
    pub height: u32,
}

impl GpuMap {
    /// An uninitialized device-local map.
    pub fn new(ctx: &GpuContext, name: &str, width: u32, height: u32) -> GpuResult<Self> {
        if width == 0 || height == 0 || width > super::map::MAX_SIDE || height > super::map::MAX_SIDE {
            return Err(GpuError::Invalid(format!(
                "map `{name}` of {width}x{height}: each side must be 1..={}",
                super::map::MAX_SIDE
            )));
        }
        let bytes = width as u64 * height as u64 * 4;
        let buffer = Buffer::new(
            ctx,
            name,
            bytes,
            vk::BufferUsageFlags::STORAGE_BUFFER,
            MemoryLocation::GpuOnly,
        )?;
        Ok(Self { buffer, width, height })
    }

    pub fn upload(ctx: &GpuContext, name: &str, map: &Map) -> GpuResult<Self> {
        let mut m = Self::new(ctx, name, map.width, map.height)?;
        ctx.upload(&mut m.buffer, 0, &map.data)?;
        Ok(m)
    }

    /// Reads the map back after all submitted work.
    pub fn download(&mut self, ctx: &GpuContext) -> GpuResult<Map> {
        let n = self.texels();
        let data = ctx.readback::<f32>(&mut self.buffer, 0, n)?;
        Ok(Map {
            width: self.width,
            height: self.height,
            data,
        })
    }

    pub fn texels(&self) -> usize {
        self.width as usize * self.height as usize
    }
}
