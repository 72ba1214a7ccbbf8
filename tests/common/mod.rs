//! Shared by the integration tests: the fixtures they read (all inside the repository or
//! generated), and a host engine's Vulkan objects.

use std::path::{Path, PathBuf};

pub mod random_scenes;
pub mod views;
pub mod vox_fixtures;

/// `rel` under tests/data, the fixtures the repository holds; `.vox` names are the generated
/// scenes of [`vox_fixtures`] (`vox/teapot.vox`, `vox/monument.vox`, …). Test binaries run
/// away from their source tree (scripts/device-check) set `VASTWORLD_TEST_DATA` to it.
#[allow(dead_code)]
pub fn data(rel: &str) -> PathBuf {
    if let Some(name) = rel.strip_prefix("vox/") {
        return vox_fixtures::path(name);
    }
    let base = std::env::var_os("VASTWORLD_TEST_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data"));
    let p = base.join(rel);
    assert!(
        p.exists(),
        "test fixture {} is missing from the repository",
        p.display()
    );
    p
}

/// A generated .vox scene (`teapot.vox`, `monument.vox`, …) built into a DAG at the smallest
/// level count that holds it, with the default options.
#[allow(dead_code)]
pub fn vox_dag(name: &str) -> vastworld::dag::Dag {
    let p = vox_fixtures::path(name);
    let scene = vastworld::scene::load(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    let vastworld::scene::SceneData::Voxels(v) = scene.data else {
        panic!("{name} is not voxels")
    };
    let src = vastworld::voxel::VoxSource::new(&v, None).unwrap();
    let l = vastworld::voxel::LeafSource::levels(&src);
    vastworld::dag::build::build(&src, vastworld::voxel::GridTransform::identity(l), &Default::default()).unwrap()
}

/// The full data set of the benchmarks (`$VASTWORLD_DATA`), for the `#[ignore]`d tests
/// that check every real file; they say what is missing rather than pass without it.
#[allow(dead_code)]
pub fn bench_data(rel: &str) -> PathBuf {
    let base = std::env::var_os("VASTWORLD_DATA").unwrap_or_else(|| {
        panic!("this test reads the benchmarks' data set: set VASTWORLD_DATA (see the README, \"Data\")")
    });
    let p = PathBuf::from(base).join(rel);
    assert!(p.exists(), "{} is missing (VASTWORLD_DATA)", p.display());
    p
}

/// Rewrites one section of a valid file (fixing its checksum) to test the semantic checks.
#[allow(dead_code)]
pub fn patch_section(bytes: &[u8], kind: u32, mut f: impl FnMut(&mut Vec<u8>)) -> Vec<u8> {
    let count = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
    let mut sections = Vec::new();
    for i in 0..count {
        let e = 32 + 32 * i;
        let k = u32::from_le_bytes(bytes[e..e + 4].try_into().unwrap());
        let off = u64::from_le_bytes(bytes[e + 8..e + 16].try_into().unwrap()) as usize;
        let len = u64::from_le_bytes(bytes[e + 16..e + 24].try_into().unwrap()) as usize;
        let mut s = bytes[off..off + len].to_vec();
        if k == kind {
            f(&mut s);
        }
        sections.push((k, s));
    }
    let mut table = Vec::new();
    let mut offset = 32 + 32 * count;
    for (k, s) in &sections {
        table.extend_from_slice(&k.to_le_bytes());
        table.extend_from_slice(&0u32.to_le_bytes());
        table.extend_from_slice(&(offset as u64).to_le_bytes());
        table.extend_from_slice(&(s.len() as u64).to_le_bytes());
        table.extend_from_slice(&crc32fast::hash(s).to_le_bytes());
        table.extend_from_slice(&0u32.to_le_bytes());
        offset += s.len().next_multiple_of(8);
    }
    let mut out = bytes[..32].to_vec();
    out[16..24].copy_from_slice(&(offset as u64).to_le_bytes());
    out[24..28].copy_from_slice(&crc32fast::hash(&table).to_le_bytes());
    out.extend_from_slice(&table);
    for (_, s) in sections {
        out.extend_from_slice(&s);
        while out.len() % 8 != 0 {
            out.push(0);
        }
    }
    out
}

/// A host engine's Vulkan objects, as the adoption tests make them: an instance with the
/// validation layer and debug utils, and a device with vastworld's required features on
/// the test device (`VASTWORLD_DEVICE`).
#[allow(dead_code)]
pub struct Host {
    pub entry: ash::Entry,
    pub instance: ash::Instance,
    pub info: vastworld::gpu::DeviceInfo,
    pub device: ash::Device,
    pub queue: ash::vk::Queue,
    pub family: u32,
}

/// Makes a [`Host`] for GPU test `name`. Without a loader, instance or device it fails the
/// test, or with `VASTWORLD_ALLOW_NO_GPU=1` says loudly that it skips and returns None.
#[allow(dead_code)]
pub fn host(name: &str) -> Option<Host> {
    match make_host() {
        Ok(h) => Some(h),
        Err(e) => {
            assert!(vastworld::gpu::testing::allow_no_gpu(), "GPU test `{name}`: {e}");
            eprintln!("!!!!! SKIPPED GPU TEST `{name}`: {e} (VASTWORLD_ALLOW_NO_GPU=1) !!!!!");
            None
        }
    }
}

#[allow(dead_code)]
fn make_host() -> Result<Host, String> {
    use ash::vk;
    use vastworld::gpu::device::{self, REQUIRED_FEATURES};
    let entry = unsafe { ash::Entry::load() }.map_err(|e| format!("no Vulkan loader: {e}"))?;
    let app = vk::ApplicationInfo::default().api_version(vk::API_VERSION_1_3);
    let layers = [c"VK_LAYER_KHRONOS_validation".as_ptr()];
    let exts = [ash::ext::debug_utils::NAME.as_ptr()];
    // The host validates as the library's own contexts do: synchronization validation on.
    let enables = [vk::ValidationFeatureEnableEXT::SYNCHRONIZATION_VALIDATION];
    let mut features = vk::ValidationFeaturesEXT::default().enabled_validation_features(&enables);
    let ci = vk::InstanceCreateInfo::default()
        .application_info(&app)
        .enabled_layer_names(&layers)
        .enabled_extension_names(&exts)
        .push_next(&mut features);
    let instance = unsafe { entry.create_instance(&ci, None) }.map_err(|e| format!("no Vulkan instance: {e}"))?;
    let picked = device::enumerate(&instance, REQUIRED_FEATURES)
        .and_then(|list| device::select(&list, &vastworld::gpu::testing::test_options().device));
    let info = match picked {
        Ok(i) => i,
        Err(e) => {
            unsafe { instance.destroy_instance(None) };
            return Err(format!("no device: {e}"));
        }
    };
    let (device, queue, family) =
        device::create_device(&instance, &info, REQUIRED_FEATURES).map_err(|e| format!("host device: {e}"))?;
    Ok(Host {
        entry,
        instance,
        info,
        device,
        queue,
        family,
    })
}
