//! GPU timestamps: named spans recorded in a command buffer, read back in milliseconds.

use std::sync::Arc;

use ash::vk;

use super::context::{DeviceShared, GpuContext};
use super::error::{GpuError, GpuResult, VkContext};

/// One named GPU span.
#[derive(Clone, Debug, PartialEq)]
pub struct Timing {
    pub name: String,
    pub ms: f64,
}

/// A timestamp query pool for up to `capacity` spans.
pub struct GpuTimer {
    pool: vk::QueryPool,
    capacity: u32,
    names: Vec<String>,
    period_ns: f64,
    valid_mask: u64,
    shared: Arc<DeviceShared>,
}

impl GpuTimer {
    pub fn new(ctx: &GpuContext, capacity: u32) -> GpuResult<Self> {
        let info = ctx.info();
        if info.timestamp_valid_bits == 0 || info.limits.timestamp_compute_and_graphics == vk::FALSE {
            return Err(GpuError::MissingFeature {
                device: info.name.clone(),
                feature: "timestamp queries on the graphics+compute queue".into(),
            });
        }
        let qi = vk::QueryPoolCreateInfo::default()
            .query_type(vk::QueryType::TIMESTAMP)
            .query_count(capacity * 2);
        let pool = unsafe { ctx.device().create_query_pool(&qi, None) }.vk("vkCreateQueryPool")?;
        let timer = Self {
            pool,
            capacity,
            names: Vec::new(),
            period_ns: info.limits.timestamp_period as f64,
            valid_mask: if info.timestamp_valid_bits >= 64 {
                u64::MAX
            } else {
                (1u64 << info.timestamp_valid_bits) - 1
            },
            shared: ctx.shared.clone(),
        };
        // hostQueryReset (Vulkan 1.2) is a required feature.
        unsafe { ctx.device().reset_query_pool(pool, 0, capacity * 2) };
        Ok(timer)
    }

    /// Starts span `name` after all previously recorded work; returns its slot.
    pub fn begin(&mut self, cmd: vk::CommandBuffer, name: &str) -> GpuResult<u32> {
        let slot = self.names.len() as u32;
        if slot >= self.capacity {
            return Err(GpuError::Invalid(format!(
                "GPU timer holds only {} spans",
                self.capacity
            )));
        }
        self.names.push(name.to_string());
        unsafe {
            self.shared
                .raw
                .cmd_write_timestamp2(cmd, vk::PipelineStageFlags2::ALL_COMMANDS, self.pool, slot * 2)
        };
        Ok(slot)
    }

    /// Ends span `slot` once all previously recorded work has finished.
    pub fn end(&self, cmd: vk::CommandBuffer, slot: u32) {
        unsafe {
            self.shared
                .raw
                .cmd_write_timestamp2(cmd, vk::PipelineStageFlags2::ALL_COMMANDS, self.pool, slot * 2 + 1)
        };
    }

    /// Whether every span recorded so far has been written by the device (never waits).
    pub fn available(&self) -> GpuResult<bool> {
        let n = self.names.len() as u32;
        if n == 0 {
            return Ok(true);
        }
        let mut raw = vec![0u64; (n * 2) as usize];
        match unsafe {
            self.shared
                .raw
                .get_query_pool_results(self.pool, 0, &mut raw, vk::QueryResultFlags::TYPE_64)
        } {
            Ok(()) => Ok(true),
            Err(vk::Result::NOT_READY) => Ok(false),
            Err(result) => Err(GpuError::Vk {
                call: "vkGetQueryPoolResults",
                result,
            }),
        }
    }

    /// Reads every span (the submission must have completed) and resets the timer.
    pub fn results(&mut self) -> GpuResult<Vec<Timing>> {
        let n = self.names.len() as u32;
        let mut raw = vec![0u64; (n * 2) as usize];
        if n > 0 {
            unsafe {
                self.shared.raw.get_query_pool_results(
                    self.pool,
                    0,
                    &mut raw,
                    vk::QueryResultFlags::TYPE_64 | vk::QueryResultFlags::WAIT,
                )
            }
            .vk("vkGetQueryPoolResults")?;
            unsafe { self.shared.raw.reset_query_pool(self.pool, 0, n * 2) };
        }
        let out = self
            .names
            .drain(..)
            .enumerate()
            .map(|(i, name)| {
                let (a, b) = (raw[2 * i] & self.valid_mask, raw[2 * i + 1] & self.valid_mask);
                Timing {
                    name,
                    ms: (b.wrapping_sub(a) & self.valid_mask) as f64 * self.period_ns * 1e-6,
                }
            })
            .collect();
        Ok(out)
    }
}

impl Drop for GpuTimer {
    fn drop(&mut self) {
        unsafe { self.shared.raw.destroy_query_pool(self.pool, None) };
    }
}
