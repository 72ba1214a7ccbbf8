//! Whether the device rounds `sqrt`, division and reciprocal as the CPU does (to nearest,
//! correctly). The passes' CPU twins repeat their shaders operation for operation, so where
//! these three round correctly (lavapipe) GPU and CPU agree bit for bit. Vulkan allows more
//! error (sqrt and division 2.5 ULP or more), GPUs use it, and there the tests compare within
//! tolerances instead. Measured, not looked up by device name.

use crate::gpu::{ComputePipeline, GpuContext, GpuError, GpuResult, MemoryLocation, shaders, vk};

/// Inputs per probe: random values in every binade of [2^-40, 2^40), and values within two ULP
/// of perfect squares (where a sqrt is closest to a rounding boundary).
pub const PROBE_INPUTS: u32 = 1 << 16;

/// What the probe found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RoundingReport {
    pub inputs: u32,
    /// Inputs whose sqrt / quotient / reciprocal differ from the correctly rounded f32.
    pub sqrt_differ: u32,
    pub div_differ: u32,
    pub recip_differ: u32,
}

impl RoundingReport {
    /// All three operations rounded correctly on every input.
    pub fn exact(&self) -> bool {
        self.sqrt_differ == 0 && self.div_differ == 0 && self.recip_differ == 0
    }
}

impl std::fmt::Display for RoundingReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.exact() {
            write!(
                f,
                "sqrt, division, reciprocal correctly rounded on {} inputs",
                self.inputs
            )
        } else {
            write!(
                f,
                "not correctly rounded: of {} inputs, sqrt differs on {}, division on {}, reciprocal on {}",
                self.inputs, self.sqrt_differ, self.div_differ, self.recip_differ
            )
        }
    }
}

/// The probe's inputs: (a, b) pairs, deterministic.
fn inputs() -> (Vec<f32>, Vec<f32>) {
    let n = PROBE_INPUTS as usize;
    let (mut a, mut b) = (Vec::with_capacity(n), Vec::with_capacity(n));
    for i in 0..n {
        let h = |k: u32| crate::hash::hash32(k.wrapping_mul(0x9E37_79B9) ^ 0x5EED) as u64;
        let r = h(2 * i as u32) << 32 | h(2 * i as u32 + 1);
        // Random mantissa and an exponent in [-40, 40); every eighth input within two ULP of a
        // perfect square (its sqrt is within an ULP of an integer: approximations miss there).
        let f = |bits: u64| {
            let e = ((bits >> 23) % 80) as i32 - 40;
            f32::from_bits((((127 + e) as u32) << 23) | (bits as u32 & 0x7F_FFFF))
        };
        let (mut x, y) = (f(r), f(r >> 30));
        if i % 8 == 0 {
            let k = (r % 4096) as f32 + 1.0;
            x = f32::from_bits((k * k).to_bits().wrapping_add((r >> 40) as u32 % 5).wrapping_sub(2));
        }
        a.push(x);
        b.push(y);
    }
    (a, b)
}

/// Runs the probe on `ctx`'s device.
pub fn probe_rounding(ctx: &GpuContext) -> GpuResult<RoundingReport> {
    #[repr(C)]
    #[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
    struct Push {
        a: u64,
        b: u64,
        out: u64,
        n: u32,
        pad: u32,
    }
    crate::push_constants!(Push { a, b, out, n, pad });
    let (a, b) = inputs();
    let n = a.len();
    let usage = vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::SHADER_DEVICE_ADDRESS;
    let ab = ctx.buffer_from("rounding probe a", usage, &a)?;
    let bb = ctx.buffer_from("rounding probe b", usage, &b)?;
    let mut out = crate::gpu::Buffer::new(ctx, "rounding probe out", 12 * n as u64, usage, MemoryLocation::GpuOnly)?;
    let push = Push {
        a: ab.device_address()?,
        b: bb.device_address()?,
        out: out.device_address()?,
        n: n as u32,
        pad: 0,
    };
    let pipeline = ComputePipeline::new(
        ctx,
        shaders::SELFTEST_ROUNDING_COMP,
        &[],
        crate::gpu::PushBlock::of::<Push>(),
        &Default::default(),
    )?;
    let mut f = crate::gpu::Frame::begin(ctx)?;
    f.compute(&pipeline)
        .reads(&ab)
        .reads(&bb)
        .writes(&out)
        .push(&push)
        .dispatch((n as u32).div_ceil(64), 1, 1)?;
    f.submit()?;
    let got: Vec<f32> = ctx.readback(&mut out, 0, 3 * n)?;
    Ok(compare(&a, &b, &got))
}

/// Whether GPU-vs-CPU comparisons on `ctx` can be bit for bit: the probe's verdict, printed.
/// Lavapipe rounds these operations correctly, so there an inexact verdict is an error (a
/// broken probe or driver): tests cannot fall back to tolerances on it unnoticed.
pub fn bit_exact_device(ctx: &GpuContext) -> GpuResult<bool> {
    let r = probe_rounding(ctx)?;
    println!("rounding on {}: {r}", ctx.info().name);
    if ctx.info().driver_id == vk::DriverId::MESA_LLVMPIPE && !r.exact() {
        return Err(GpuError::Invalid(format!(
            "lavapipe ({}) rounds sqrt and division correctly, but the probe found it {r}",
            ctx.info().name
        )));
    }
    Ok(r.exact())
}

/// `got` (sqrt a, a / b, 1 / b per input) against the CPU's correctly rounded results.
fn compare(a: &[f32], b: &[f32], got: &[f32]) -> RoundingReport {
    let differ = |k: usize, want: &dyn Fn(usize) -> f32| {
        (0..a.len())
            .filter(|&i| got[3 * i + k].to_bits() != want(i).to_bits())
            .count() as u32
    };
    RoundingReport {
        inputs: a.len() as u32,
        sqrt_differ: differ(0, &|i| a[i].sqrt()),
        div_differ: differ(1, &|i| a[i] / b[i]),
        recip_differ: differ(2, &|i| 1.0 / b[i]),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_ulp_off_is_seen() {
        let (a, b) = inputs();
        assert!(a.iter().chain(&b).all(|x| x.is_finite() && *x > 0.0));
        let mut got: Vec<f32> = (0..a.len())
            .flat_map(|i| [a[i].sqrt(), a[i] / b[i], 1.0 / b[i]])
            .collect();
        assert!(compare(&a, &b, &got).exact());
        got[3 * 5] = f32::from_bits(got[3 * 5].to_bits() + 1);
        got[3 * 9 + 1] = f32::from_bits(got[3 * 9 + 1].to_bits() - 1);
        let r = compare(&a, &b, &got);
        assert_eq!((r.sqrt_differ, r.div_differ, r.recip_differ), (1, 1, 0));
        assert!(!r.exact() && r.to_string().contains("sqrt differs on 1"), "{r}");
    }
}
