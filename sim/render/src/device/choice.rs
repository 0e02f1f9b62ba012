//! Which adapter the renderer draws on, among those wgpu finds.
//!
//! wgpu's own choice (`request_adapter` with no power preference) is the first adapter it
//! enumerates, and on a Linux machine with Mesa's Vulkan drivers beside a GPU's that can be
//! lavapipe (the Vulkan loader reads the drivers' manifests in its own order; with Mesa's
//! drivers installed here, lavapipe was listed first): a GPU user would render on the CPU
//! without knowing. docksim ranks the adapters itself, by device type: a discrete GPU,
//! then an integrated one (the other way round with `WGPU_POWER_PREF=low`), a virtual one,
//! one of unknown type (wgpu's GL backend cannot tell a discrete GPU from others), and
//! last a CPU rasterizer. Among CPU rasterizers Mesa's llvmpipe on GL comes first: it
//! draws a testbed frame faster than lavapipe on Vulkan (the render bench,
//! `cargo bench -p sim --bench render`; figures in the README). Among GPUs of one type
//! Vulkan comes before GL. Ties keep wgpu's order.
//!
//! `WGPU_ADAPTER_NAME` (a case-insensitive substring of the name) and `WGPU_BACKEND`
//! narrow the choice: the best ranked of the adapters so named, on the backends allowed.

/// The power preference `WGPU_POWER_PREF` states (`low`, `high`, `none`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Preference {
    /// A discrete GPU before an integrated one (the default).
    #[default]
    HighPerformance,
    /// An integrated GPU before a discrete one.
    LowPower,
}

impl Preference {
    /// From `WGPU_POWER_PREF`, as wgpu reads it (`low` → low power; anything else, or
    /// nothing, → high performance).
    pub fn from_env() -> Self {
        match wgpu::PowerPreference::from_env() {
            Some(wgpu::PowerPreference::LowPower) => Self::LowPower,
            _ => Self::HighPerformance,
        }
    }
}

/// An adapter's rank (lower first): its device type, then its backend.
fn rank(info: &wgpu::AdapterInfo, preference: Preference) -> (u8, u8) {
    use wgpu::DeviceType as D;
    let kind = match (info.device_type, preference) {
        (D::DiscreteGpu, Preference::HighPerformance)
        | (D::IntegratedGpu, Preference::LowPower) => 0,
        (D::DiscreteGpu | D::IntegratedGpu, _) => 1,
        (D::VirtualGpu, _) => 2,
        (D::Other, _) => 3,
        (D::Cpu, _) => 4,
    };
    let backend = match (info.device_type, info.backend) {
        (D::Cpu, wgpu::Backend::Gl) => 0,
        (D::Cpu, _) => 1,
        (_, wgpu::Backend::Vulkan) => 0,
        (_, wgpu::Backend::Metal | wgpu::Backend::Dx12) => 1,
        (_, _) => 2,
    };
    (kind, backend)
}

/// The index in `adapters` of the one docksim draws on: the first of the best rank (see
/// the module doc); `None` when there is none.
pub fn preferred(adapters: &[wgpu::AdapterInfo], preference: Preference) -> Option<usize> {
    (0..adapters.len()).min_by_key(|&k| (rank(&adapters[k], preference), k))
}

/// What names an adapter's rasterizer for a record: its name, backend and driver (the
/// driver's version included), e.g. `llvmpipe (LLVM 15.0.6, 256 bits) (Gl; 4.5 (Core
/// Profile) Mesa 22.3.6)`. Frames of two adapters, or of two versions of one driver, are
/// not the same pixel for pixel, so a batch or dataset records it and refuses to mix.
pub fn identity(info: &wgpu::AdapterInfo) -> String {
    let driver = driver(info);
    if driver.is_empty() {
        format!("{} ({:?})", info.name, info.backend)
    } else {
        format!("{} ({:?}; {driver})", info.name, info.backend)
    }
}

/// An adapter's driver and its version (`driver`, `driver_info`), comma-separated; empty
/// when wgpu gives neither.
pub fn driver(info: &wgpu::AdapterInfo) -> String {
    [info.driver.as_str(), info.driver_info.as_str()]
        .into_iter()
        .filter(|s| !s.is_empty())
        .collect::<Vec<_>>()
        .join(", ")
}

/// The index of the best ranked adapter whose name holds `wanted` (case-insensitive), if
/// any: llvmpipe's name is the same on GL and on Vulkan (lavapipe).
pub fn named(
    adapters: &[wgpu::AdapterInfo],
    wanted: &str,
    preference: Preference,
) -> Option<usize> {
    let lower = wanted.to_lowercase();
    (0..adapters.len())
        .filter(|&k| adapters[k].name.to_lowercase().contains(&lower))
        .min_by_key(|&k| (rank(&adapters[k], preference), k))
}

#[cfg(test)]
mod tests {
    use super::*;
    use wgpu::{Backend, DeviceType};

    fn info(name: &str, device_type: DeviceType, backend: Backend) -> wgpu::AdapterInfo {
        wgpu::AdapterInfo {
            name: name.into(),
            ..wgpu::AdapterInfo::new(device_type, backend)
        }
    }

    #[test]
    fn a_gpu_is_chosen_over_the_cpu_rasterizers_listed_before_it() {
        // As a GPU machine with Mesa's drivers lists them: lavapipe first on Vulkan.
        let found = [
            info(
                "llvmpipe (LLVM 15.0.6, 256 bits)",
                DeviceType::Cpu,
                Backend::Vulkan,
            ),
            info(
                "NVIDIA H100 80GB HBM3",
                DeviceType::DiscreteGpu,
                Backend::Vulkan,
            ),
            info(
                "llvmpipe (LLVM 15.0.6, 256 bits)",
                DeviceType::Cpu,
                Backend::Gl,
            ),
            info(
                "NVIDIA H100 80GB HBM3/PCIe/SSE2",
                DeviceType::Other,
                Backend::Gl,
            ),
        ];
        assert_eq!(preferred(&found, Preference::HighPerformance), Some(1));
        assert_eq!(preferred(&found, Preference::LowPower), Some(1));
        // Without its Vulkan driver, the GPU on GL (type unknown) before llvmpipe.
        assert_eq!(
            preferred(
                &[found[0].clone(), found[2].clone(), found[3].clone()],
                Preference::default()
            ),
            Some(2)
        );
    }

    #[test]
    fn on_a_machine_without_a_gpu_llvmpipe_on_gl_comes_first() {
        let found = [
            info(
                "llvmpipe (LLVM 15.0.6, 256 bits)",
                DeviceType::Cpu,
                Backend::Vulkan,
            ),
            info(
                "llvmpipe (LLVM 15.0.6, 256 bits)",
                DeviceType::Cpu,
                Backend::Gl,
            ),
        ];
        assert_eq!(preferred(&found, Preference::default()), Some(1));
        assert_eq!(preferred(&found[..1], Preference::default()), Some(0));
        assert_eq!(preferred(&[], Preference::default()), None);
    }

    #[test]
    fn the_power_preference_orders_discrete_and_integrated_gpus() {
        let found = [
            info(
                "Intel(R) UHD Graphics 630",
                DeviceType::IntegratedGpu,
                Backend::Vulkan,
            ),
            info(
                "NVIDIA GeForce RTX 3080",
                DeviceType::DiscreteGpu,
                Backend::Vulkan,
            ),
        ];
        assert_eq!(preferred(&found, Preference::HighPerformance), Some(1));
        assert_eq!(preferred(&found, Preference::LowPower), Some(0));
        // Ties keep wgpu's order; Vulkan before GL for one device type.
        let twins = [
            info("GPU", DeviceType::DiscreteGpu, Backend::Gl),
            info("GPU", DeviceType::DiscreteGpu, Backend::Vulkan),
            info("GPU 2", DeviceType::DiscreteGpu, Backend::Vulkan),
        ];
        assert_eq!(preferred(&twins, Preference::default()), Some(1));
    }

    #[test]
    fn a_name_is_found_case_insensitively() {
        let found = [
            info(
                "llvmpipe (LLVM 15.0.6, 256 bits)",
                DeviceType::Cpu,
                Backend::Gl,
            ),
            info("NVIDIA H100", DeviceType::DiscreteGpu, Backend::Vulkan),
        ];
        let p = Preference::default();
        assert_eq!(named(&found, "nvidia", p), Some(1));
        assert_eq!(named(&found, "LLVMPIPE", p), Some(0));
        assert_eq!(named(&found, "radeon", p), None);
        // One name on two backends: the better ranked (llvmpipe on GL before lavapipe).
        let twice = [
            info(
                "llvmpipe (LLVM 15.0.6, 256 bits)",
                DeviceType::Cpu,
                Backend::Vulkan,
            ),
            info(
                "llvmpipe (LLVM 15.0.6, 256 bits)",
                DeviceType::Cpu,
                Backend::Gl,
            ),
        ];
        assert_eq!(named(&twice, "llvmpipe", p), Some(1));
    }
}
