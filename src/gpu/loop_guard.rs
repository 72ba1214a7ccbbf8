//! The host side of glsl/include/loop_guard.glsl. Lavapipe ends every loop of a shader
//! invocation once their iterations total 65,535, silently; a shader that calls
//! `vw_loop_guard(flag)` after its last loop sets the flag when that happened, and
//! [`LoopGuard::check`] turns the flag into [`GpuError::LoopLimit`] naming the pass.

use super::{Buffer, GpuContext, GpuError, GpuResult, vk};

/// Lavapipe's loop iterations per shader invocation (LP_MAX_TGSI_LOOP_ITERATIONS).
pub const LAVAPIPE_LOOP_LIMIT: u32 = 65_535;

/// One u32 flag, zeroed at creation, reached by device address.
pub struct LoopGuard {
    flag: Buffer,
    address: u64,
}

impl LoopGuard {
    pub fn new(ctx: &GpuContext) -> GpuResult<Self> {
        let flag = ctx.buffer_from(
            "loop guard flag",
            vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::SHADER_DEVICE_ADDRESS,
            &[0u32],
        )?;
        let address = flag.device_address()?;
        Ok(Self { flag, address })
    }

    /// The flag's device address, for the shader's `vw_loop_guard`.
    pub fn address(&self) -> u64 {
        self.address
    }

    /// The flag's buffer, declared as written by the guarded dispatches.
    pub fn buffer(&self) -> &super::Buffer {
        &self.flag
    }

    /// Clears the flag, for guarded work that is recorded again (after the last one completed).
    pub fn reset(&mut self, ctx: &GpuContext) -> GpuResult<()> {
        ctx.upload(&mut self.flag, 0, &[0u32])
    }

    /// After the guarded work completed: an error naming `pass` when any invocation ran out of
    /// loop iterations (its results may be cut short, so they must not be used).
    pub fn check(&mut self, ctx: &GpuContext, pass: &str) -> GpuResult<()> {
        let flag = ctx.readback::<u32>(&mut self.flag, 0, 1)?[0];
        if flag != 0 {
            return Err(GpuError::LoopLimit {
                pass: pass.to_string(),
                device: ctx.info().name.clone(),
            });
        }
        Ok(())
    }
}
