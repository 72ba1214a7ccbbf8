//! Pipeline layouts checked against the SPIR-V: each shader's descriptor bindings and push
//! constant block are reflected (spirq) at pipeline creation and compared with the Rust
//! declaration, so a binding, type, count, size or member offset that drifts apart fails
//! with an error naming the shader and both sides, not with garbage on the GPU.

use ash::vk;
use spirq::prelude::*;

use super::error::{GpuError, GpuResult};

/// One member of a push-constant struct on the Rust side.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Member {
    pub name: &'static str,
    pub offset: usize,
    pub size: usize,
    /// The Rust type (`u32`, `[f32; 4]`, …); its scalar kind is compared with the GLSL one.
    pub ty: &'static str,
}

/// A push-constant struct whose members the pipeline checks against the shader's block.
/// Implement it with [`push_constants!`](crate::push_constants).
pub trait PushConstants: bytemuck::Pod {
    fn members() -> Vec<Member>;
}

/// A push block of N 32-bit words (GLSL `uvec4 pc;` and the like): one member.
macro_rules! word_arrays {
    ($($n:literal),*) => {$(
        impl PushConstants for [u32; $n] {
            fn members() -> Vec<Member> {
                vec![Member { name: "words", offset: 0, size: 4 * $n, ty: "[u32; N]" }]
            }
        }
    )*};
}
word_arrays!(1, 2, 3, 4);

impl PushConstants for u32 {
    fn members() -> Vec<Member> {
        vec![Member {
            name: "word",
            offset: 0,
            size: 4,
            ty: "u32",
        }]
    }
}

/// The Rust declaration of a pipeline's push-constant block: its size and members.
#[derive(Clone, Debug, Default)]
pub struct PushBlock {
    pub size: u32,
    pub members: Vec<Member>,
    /// The Rust type, so that pushing another type of the same size is refused.
    pub type_id: Option<std::any::TypeId>,
    pub type_name: &'static str,
}

impl PushBlock {
    /// No push constants.
    pub fn none() -> Self {
        Self::default()
    }

    /// The block of push-constant type `P`.
    pub fn of<P: PushConstants + 'static>() -> Self {
        Self {
            size: std::mem::size_of::<P>() as u32,
            members: P::members(),
            type_id: Some(std::any::TypeId::of::<P>()),
            type_name: std::any::type_name::<P>(),
        }
    }
}

/// Implements [`PushConstants`] for a `#[repr(C)]` Pod struct from its field list, in
/// declaration order: `push_constants!(Push { n, modulus, pad });`.
#[macro_export]
macro_rules! push_constants {
    ($ty:ty { $($field:ident),* $(,)? }) => {
        impl $crate::gpu::reflect::PushConstants for $ty {
            fn members() -> Vec<$crate::gpu::reflect::Member> {
                let z: $ty = ::bytemuck::Zeroable::zeroed();
                vec![$($crate::gpu::reflect::Member {
                    name: stringify!($field),
                    offset: ::std::mem::offset_of!($ty, $field),
                    size: ::std::mem::size_of_val(&z.$field),
                    ty: $crate::gpu::reflect::type_name_of(&z.$field),
                }),*]
            }
        }
    };
}

/// `std::any::type_name` of a value (for [`push_constants!`]).
pub fn type_name_of<T>(_: &T) -> &'static str {
    std::any::type_name::<T>()
}

/// What a shader declares at one binding.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ReflectedBinding {
    pub set: u32,
    pub binding: u32,
    pub ty: vk::DescriptorType,
    pub count: u32,
    /// Whether the shader may write through it (storage buffers/images not `readonly`).
    pub writes: bool,
    /// Whether the shader may read through it (everything but `writeonly`).
    pub reads: bool,
    pub name: String,
}

/// A push-constant member as the shader lays it out.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ReflectedMember {
    pub name: String,
    pub offset: usize,
    pub size: usize,
    /// Scalar kind (`u32`, `i32`, `f32`, `u64`, …) when the member is a scalar, vector,
    /// matrix or array of one; None for structs.
    pub scalar: Option<&'static str>,
}

/// A shader's (or a pipeline's stages') interface.
#[derive(Clone, Debug, Default)]
pub struct Reflection {
    pub bindings: Vec<ReflectedBinding>,
    /// The push-constant block's members and its size; None when the shader has none.
    pub push: Option<(Vec<ReflectedMember>, usize)>,
}

/// The name of a shader in the build's table, or a placeholder for SPIR-V from elsewhere.
pub fn shader_name(spirv: &[u32]) -> String {
    super::shaders::ALL
        .iter()
        .find(|(_, _, words)| std::ptr::eq(words.as_ptr(), spirv.as_ptr()) || *words == spirv)
        .map(|(_, path, _)| format!("glsl/{path}"))
        .unwrap_or_else(|| format!("<SPIR-V of {} words>", spirv.len()))
}

fn descriptor_type(d: &DescriptorType) -> (vk::DescriptorType, bool, bool) {
    let rw = |a: &AccessType| match a {
        AccessType::ReadOnly => (true, false),
        AccessType::WriteOnly => (false, true),
        AccessType::ReadWrite => (true, true),
    };
    match d {
        DescriptorType::StorageBuffer(a) => {
            let (r, w) = rw(a);
            (vk::DescriptorType::STORAGE_BUFFER, r, w)
        }
        DescriptorType::StorageImage(a) => {
            let (r, w) = rw(a);
            (vk::DescriptorType::STORAGE_IMAGE, r, w)
        }
        DescriptorType::StorageTexelBuffer(a) => {
            let (r, w) = rw(a);
            (vk::DescriptorType::STORAGE_TEXEL_BUFFER, r, w)
        }
        DescriptorType::UniformBuffer() => (vk::DescriptorType::UNIFORM_BUFFER, true, false),
        DescriptorType::UniformTexelBuffer() => (vk::DescriptorType::UNIFORM_TEXEL_BUFFER, true, false),
        DescriptorType::CombinedImageSampler() => (vk::DescriptorType::COMBINED_IMAGE_SAMPLER, true, false),
        DescriptorType::SampledImage() => (vk::DescriptorType::SAMPLED_IMAGE, true, false),
        DescriptorType::Sampler() => (vk::DescriptorType::SAMPLER, true, false),
        DescriptorType::InputAttachment(_) => (vk::DescriptorType::INPUT_ATTACHMENT, true, false),
        DescriptorType::AccelStruct() => (vk::DescriptorType::ACCELERATION_STRUCTURE_KHR, true, false),
    }
}

fn scalar_kind(s: &spirq::ty::ScalarType) -> Option<&'static str> {
    use spirq::ty::ScalarType as S;
    Some(match *s {
        S::Integer {
            bits: 32,
            is_signed: false,
        } => "u32",
        S::Integer {
            bits: 32,
            is_signed: true,
        } => "i32",
        S::Integer {
            bits: 64,
            is_signed: false,
        } => "u64",
        S::Integer {
            bits: 64,
            is_signed: true,
        } => "i64",
        S::Integer {
            bits: 16,
            is_signed: false,
        } => "u16",
        S::Integer {
            bits: 16,
            is_signed: true,
        } => "i16",
        S::Float { bits: 32 } => "f32",
        S::Float { bits: 64 } => "f64",
        S::Float { bits: 16 } => "f16",
        _ => return None,
    })
}

fn type_scalar(ty: &Type) -> Option<&'static str> {
    match ty {
        Type::Scalar(s) => scalar_kind(s),
        Type::Vector(v) => scalar_kind(&v.scalar_ty),
        Type::Matrix(m) => scalar_kind(&m.vector_ty.scalar_ty),
        Type::Array(a) => type_scalar(&a.element_ty),
        // Buffer references are 64-bit addresses.
        Type::DevicePointer(_) | Type::DeviceAddress(_) => Some("u64"),
        _ => None,
    }
}

/// `spirv` with every OpSpecConstantOp replaced by an OpUndef of its type: spirq's constant
/// evaluator lacks some operations (Select, UGreaterThan), and no binding or push-constant
/// layout here depends on such a constant.
fn without_spec_constant_ops(spirv: &[u32]) -> Vec<u32> {
    const OP_UNDEF: u32 = 1;
    const OP_SPEC_CONSTANT_OP: u32 = 52;
    let mut out = spirv[..5.min(spirv.len())].to_vec();
    let mut i = 5; // after the header
    while i < spirv.len() {
        let count = ((spirv[i] >> 16) as usize).max(1);
        let end = (i + count).min(spirv.len());
        if spirv[i] & 0xffff == OP_SPEC_CONSTANT_OP && count >= 4 && end - i == count {
            out.extend_from_slice(&[(3 << 16) | OP_UNDEF, spirv[i + 1], spirv[i + 2]]);
        } else {
            out.extend_from_slice(&spirv[i..end]);
        }
        i = end;
    }
    out
}

/// Reflects one SPIR-V module (all resources, used or not).
pub fn reflect(spirv: &[u32]) -> GpuResult<Reflection> {
    let name = || shader_name(spirv);
    let run = |words: &[u32]| {
        ReflectConfig::new()
            .spv(words)
            .ref_all_rscs(true)
            .combine_img_samplers(true)
            .reflect()
    };
    let entries = run(spirv)
        .or_else(|_| run(&without_spec_constant_ops(spirv)))
        .map_err(|e| GpuError::Invalid(format!("reflecting {}: {e}", name())))?;
    let mut out = Reflection::default();
    for ep in entries.iter().filter(|e| e.name == "main") {
        for var in &ep.vars {
            match var {
                Variable::Descriptor {
                    name: var_name,
                    desc_bind,
                    desc_ty,
                    nbind,
                    ty,
                } => {
                    // An anonymous block (`buffer B { … };`) is named by its block type.
                    let block = match ty {
                        Type::Struct(s) => s.name().map(str::to_string),
                        _ => None,
                    };
                    let var_name = var_name.clone().filter(|n| !n.is_empty()).or(block);
                    let (ty, reads, writes) = descriptor_type(desc_ty);
                    let b = ReflectedBinding {
                        set: desc_bind.set(),
                        binding: desc_bind.bind(),
                        ty,
                        count: *nbind,
                        reads,
                        writes,
                        name: var_name.unwrap_or_default(),
                    };
                    if !out.bindings.contains(&b) {
                        out.bindings.push(b);
                    }
                }
                Variable::PushConstant { ty, .. } => {
                    let Type::Struct(s) = ty else {
                        return Err(GpuError::Invalid(format!(
                            "{}: push constant block is not a struct",
                            name()
                        )));
                    };
                    let members: Vec<ReflectedMember> = s
                        .members
                        .iter()
                        .map(|m| ReflectedMember {
                            name: m.name.clone().unwrap_or_default(),
                            offset: m.offset.unwrap_or(0),
                            size: m.ty.nbyte().unwrap_or(0),
                            scalar: type_scalar(&m.ty),
                        })
                        .collect();
                    let size = members.iter().map(|m| m.offset + m.size).max().unwrap_or(0);
                    out.push = Some((members, size));
                }
                _ => {}
            }
        }
    }
    out.bindings.sort_by_key(|b| (b.set, b.binding));
    Ok(out)
}

/// Reflects every stage of a pipeline and merges them: a binding seen by several stages is
/// one binding (its accesses joined); their push blocks must agree.
pub fn reflect_stages(stages: &[&[u32]]) -> GpuResult<Reflection> {
    let mut merged = Reflection::default();
    for spirv in stages {
        let r = reflect(spirv)?;
        for b in r.bindings {
            match merged
                .bindings
                .iter_mut()
                .find(|m| (m.set, m.binding) == (b.set, b.binding))
            {
                Some(m) if m.ty == b.ty && m.count == b.count => {
                    m.reads |= b.reads;
                    m.writes |= b.writes;
                }
                Some(m) => {
                    return Err(GpuError::Invalid(format!(
                        "{}: set {} binding {} is a {:?}×{} here, a {:?}×{} in another stage",
                        shader_name(spirv),
                        b.set,
                        b.binding,
                        b.ty,
                        b.count,
                        m.ty,
                        m.count
                    )));
                }
                None => merged.bindings.push(b),
            }
        }
        // Stages may each declare only the members they use; keep the widest block.
        if let Some(p) = r.push
            && merged.push.as_ref().is_none_or(|m| m.1 < p.1)
        {
            merged.push = Some(p);
        }
    }
    merged.bindings.sort_by_key(|b| (b.set, b.binding));
    Ok(merged)
}

/// The scalar kind of a Rust type name: `u32`, `[f32; 4]` → `f32`, `glam::f32::vec4::Vec4`
/// → `f32`; None when it cannot tell.
fn rust_scalar(ty: &str) -> Option<&'static str> {
    let t = ty.trim_start_matches('[');
    let base = t.split(';').next().unwrap_or(t).trim().trim_end_matches(']');
    for k in ["u64", "i64", "u32", "i32", "f32", "f64", "u16", "i16"] {
        if base == k {
            return Some(k);
        }
    }
    let last = base.rsplit("::").next().unwrap_or(base);
    match last {
        "Vec2" | "Vec3" | "Vec4" | "Vec3A" | "Mat4" | "Mat3" => Some("f32"),
        "UVec2" | "UVec3" | "UVec4" => Some("u32"),
        "IVec2" | "IVec3" | "IVec4" => Some("i32"),
        _ => None,
    }
}

fn is_padding(name: &str) -> bool {
    name.starts_with('_') || name.starts_with("pad")
}

/// Checks the Rust push block against the shader's. Every GLSL member must start and end
/// on Rust member boundaries, or inside a Rust array at a multiple of its own size (a
/// `[u32; 4]` may hold four `uint`s); scalar kinds must agree where both are known; every
/// Rust member that is not padding must overlap a GLSL member; sizes must fit.
pub fn check_push(shader: &str, rust: &PushBlock, glsl: Option<&(Vec<ReflectedMember>, usize)>) -> GpuResult<()> {
    let fail = |msg: String| Err(GpuError::Invalid(format!("{shader}: push constants: {msg}")));
    let Some((members, glsl_size)) = glsl else {
        if rust.size != 0 {
            return fail(format!(
                "Rust declares {} bytes ({}), the shader has no push-constant block",
                rust.size, rust.type_name
            ));
        }
        return Ok(());
    };
    if rust.size == 0 {
        return fail(format!(
            "the shader's block has {glsl_size} bytes, the Rust pipeline declares none"
        ));
    }
    if (rust.size as usize) < *glsl_size {
        return fail(format!(
            "the shader's block has {glsl_size} bytes, Rust `{}` {}",
            rust.type_name, rust.size
        ));
    }
    // Declared without members (a size only): nothing more to compare.
    if rust.members.is_empty() {
        return Ok(());
    }
    let containing = |at: usize| rust.members.iter().find(|r| r.offset <= at && at < r.offset + r.size);
    for g in members {
        let end = g.offset + g.size;
        let on_boundary = |at: usize, start: bool| {
            rust.members
                .iter()
                .any(|r| if start { r.offset == at } else { r.offset + r.size == at })
        };
        let inside_array = containing(g.offset).filter(|r| {
            let scalar = if matches!(g.scalar, Some("u64" | "i64" | "f64")) {
                8
            } else {
                4
            };
            r.ty.starts_with('[') && (g.offset - r.offset) % scalar == 0 && end <= r.offset + r.size
        });
        let starts = on_boundary(g.offset, true) || inside_array.is_some();
        let ends = on_boundary(end, false) || inside_array.is_some();
        if !starts || !ends {
            let here = containing(g.offset)
                .map(|r| format!("Rust `{}` at {}..{}", r.name, r.offset, r.offset + r.size))
                .unwrap_or_else(|| "no Rust member".into());
            return fail(format!(
                "GLSL member `{}` at bytes {}..{end} does not line up with `{}`: {here}",
                g.name, g.offset, rust.type_name
            ));
        }
        if let (Some(gk), Some(r)) = (g.scalar, containing(g.offset))
            && let Some(rk) = rust_scalar(r.ty)
            && rk != gk
        {
            return fail(format!(
                "GLSL member `{}` at byte {} is {gk}, Rust `{}` ({}) is {rk}",
                g.name, g.offset, r.name, r.ty
            ));
        }
    }
    for r in rust.members.iter().filter(|r| !is_padding(r.name)) {
        let overlaps = members
            .iter()
            .any(|g| g.offset < r.offset + r.size && r.offset < g.offset + g.size);
        if !overlaps {
            return fail(format!(
                "Rust member `{}` at bytes {}..{} of `{}` is not in the shader's block ({glsl_size} bytes)",
                r.name,
                r.offset,
                r.offset + r.size,
                rust.type_name
            ));
        }
    }
    Ok(())
}

/// Checks the Rust set layouts (`sets[i]` = set i's (binding, type) list) against the
/// shader's bindings: the same bindings, types and counts (1) on both sides.
pub fn check_bindings(shader: &str, sets: &[&[(u32, vk::DescriptorType)]], glsl: &[ReflectedBinding]) -> GpuResult<()> {
    for g in glsl {
        let rust = sets
            .get(g.set as usize)
            .and_then(|s| s.iter().find(|&&(b, _)| b == g.binding));
        match rust {
            None => {
                return Err(GpuError::Invalid(format!(
                    "{shader}: set {} binding {} (`{}`, a {:?}) is not in the Rust layout",
                    g.set, g.binding, g.name, g.ty
                )));
            }
            Some(&(_, ty)) if ty != g.ty => {
                return Err(GpuError::Invalid(format!(
                    "{shader}: set {} binding {} (`{}`) is a {:?} in the shader, a {ty:?} in the Rust layout",
                    g.set, g.binding, g.name, g.ty
                )));
            }
            Some(_) if g.count != 1 => {
                return Err(GpuError::Invalid(format!(
                    "{shader}: set {} binding {} (`{}`) has {} descriptors in the shader, 1 in the Rust layout",
                    g.set, g.binding, g.name, g.count
                )));
            }
            Some(_) => {}
        }
    }
    for (set, bindings) in sets.iter().enumerate() {
        for &(b, ty) in bindings.iter() {
            if !glsl.iter().any(|g| g.set == set as u32 && g.binding == b) {
                return Err(GpuError::Invalid(format!(
                    "{shader}: the Rust layout declares set {set} binding {b} ({ty:?}), the shader has no such binding"
                )));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[repr(C)]
    #[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
    struct Good {
        eye: [f32; 4],
        n: u32,
        counts: [u32; 3],
    }
    crate::push_constants!(Good { eye, n, counts });

    fn glsl(members: &[(&str, usize, usize, &'static str)]) -> (Vec<ReflectedMember>, usize) {
        let m: Vec<_> = members
            .iter()
            .map(|&(name, offset, size, k)| ReflectedMember {
                name: name.into(),
                offset,
                size,
                scalar: Some(k),
            })
            .collect();
        let size = m.iter().map(|m| m.offset + m.size).max().unwrap_or(0);
        (m, size)
    }

    #[test]
    fn matching_blocks_pass_and_arrays_may_hold_several_members() {
        let rust = PushBlock::of::<Good>();
        let g = glsl(&[
            ("eye", 0, 16, "f32"),
            ("n", 16, 4, "u32"),
            ("a", 20, 4, "u32"),
            ("b", 24, 8, "u32"),
        ]);
        check_push("t", &rust, Some(&g)).unwrap();
    }

    #[test]
    fn a_shifted_member_a_wrong_kind_and_a_missing_block_are_refused() {
        let rust = PushBlock::of::<Good>();
        let shifted = glsl(&[("eye", 0, 16, "f32"), ("n", 18, 4, "u32")]);
        let e = check_push("glsl/x.comp", &rust, Some(&shifted))
            .unwrap_err()
            .to_string();
        assert!(e.contains("glsl/x.comp") && e.contains("`n` at bytes 18..22"), "{e}");
        let kind = glsl(&[("eye", 0, 16, "f32"), ("n", 16, 4, "f32"), ("c", 20, 12, "u32")]);
        let e = check_push("t", &rust, Some(&kind)).unwrap_err().to_string();
        assert!(e.contains("is f32, Rust `n` (u32) is u32"), "{e}");
        let e = check_push("t", &rust, None).unwrap_err().to_string();
        assert!(e.contains("no push-constant block"), "{e}");
        let short = glsl(&[("eye", 0, 16, "f32")]);
        let e = check_push("t", &rust, Some(&short)).unwrap_err().to_string();
        assert!(e.contains("Rust member `n`"), "{e}");
    }

    #[test]
    fn bindings_must_agree_in_number_type_and_count() {
        let g = vec![ReflectedBinding {
            set: 0,
            binding: 1,
            ty: vk::DescriptorType::STORAGE_BUFFER,
            count: 1,
            reads: true,
            writes: true,
            name: "Out".into(),
        }];
        let sb = vk::DescriptorType::STORAGE_BUFFER;
        check_bindings("t", &[&[(1, sb)]], &g).unwrap();
        let e = check_bindings("t", &[&[(0, sb)]], &g).unwrap_err().to_string();
        assert!(e.contains("binding 1 (`Out`"), "{e}");
        let e = check_bindings("t", &[&[(1, vk::DescriptorType::UNIFORM_BUFFER)]], &g)
            .unwrap_err()
            .to_string();
        assert!(e.contains("STORAGE_BUFFER in the shader, a UNIFORM_BUFFER"), "{e}");
        let e = check_bindings("t", &[&[(1, sb), (2, sb)]], &g).unwrap_err().to_string();
        assert!(e.contains("binding 2"), "{e}");
    }

    #[test]
    fn every_shader_reflects() {
        let mut failed = Vec::new();
        for (name, _, spirv) in super::super::shaders::ALL {
            match reflect(spirv) {
                Ok(r) => {
                    for b in &r.bindings {
                        assert!(b.reads || b.writes, "{name}: {b:?}");
                    }
                }
                Err(e) => failed.push(format!("{name}: {e}")),
            }
        }
        assert!(failed.is_empty(), "{}", failed.join("\n"));
    }
}
