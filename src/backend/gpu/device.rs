//! The device: acquiring an adapter, or wrapping the caller's, with the
//! pipelines of each mode built on first use.

use std::sync::OnceLock;

use super::pipelines::Pipelines;
use crate::backend::GpuMode;
use crate::error::{Error, Result};

/// What to install when there is no adapter.
pub(crate) const NO_ADAPTER_HELP: &str = "no GPU adapter found (Vulkan, Metal or DX12). \
On Linux without a GPU, install Mesa's software Vulkan driver: \
apt-get install mesa-vulkan-drivers libvulkan1";

/// A device and queue for the GPU backend, with the pipelines built on it.
pub struct Gpu {
    /// The device.
    pub device: wgpu::Device,
    /// Its queue.
    pub queue: wgpu::Queue,
    /// The adapter it came from.
    pub info: wgpu::AdapterInfo,
    exact: OnceLock<Pipelines>,
    portable: OnceLock<Pipelines>,
}

impl std::fmt::Debug for Gpu {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Gpu({} on {:?})", self.info.name, self.info.backend)
    }
}

impl Gpu {
    /// Acquires the default adapter (any backend but GL, whose `R32Float`
    /// and storage support the bake cannot rely on) and a device with every
    /// feature the exact mode and the timings can use.
    ///
    /// # Errors
    /// [`Error::Gpu`] saying what to install when there is no adapter.
    pub fn acquire() -> Result<Gpu> {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        desc.backends &= wgpu::Backends::PRIMARY;
        if desc.backends.is_empty() {
            desc.backends = wgpu::Backends::PRIMARY;
        }
        let instance = wgpu::Instance::new(desc);
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: None,
            ..Default::default()
        }))
        .map_err(|e| Error::Gpu(format!("{NO_ADAPTER_HELP} ({e})")))?;
        let wanted = wgpu::Features::SHADER_F64
            | wgpu::Features::SHADER_INT64
            | wgpu::Features::TIMESTAMP_QUERY;
        let features = adapter.features() & wanted;
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("dispbake"),
            required_features: features,
            required_limits: adapter.limits(),
            ..Default::default()
        }))
        .map_err(|e| {
            Error::Gpu(format!(
                "cannot open a device on {}: {e}",
                adapter.get_info().name
            ))
        })?;
        Ok(Gpu::from_device(device, queue, adapter.get_info()))
    }

    /// Wraps a device the caller already has. The exact mode needs it to
    /// have `SHADER_F64` and `SHADER_INT64`; GPU time needs `TIMESTAMP_QUERY`.
    #[must_use]
    pub fn from_device(device: wgpu::Device, queue: wgpu::Queue, info: wgpu::AdapterInfo) -> Gpu {
        Gpu {
            device,
            queue,
            info,
            exact: OnceLock::new(),
            portable: OnceLock::new(),
        }
    }

    /// Whether the exact mode can run on this device.
    #[must_use]
    pub fn supports_exact(&self) -> bool {
        self.device
            .features()
            .contains(wgpu::Features::SHADER_F64 | wgpu::Features::SHADER_INT64)
    }

    /// A one-line description: adapter, backend, driver.
    #[must_use]
    pub fn describe(&self) -> String {
        format!(
            "{} ({:?}, {} {})",
            self.info.name, self.info.backend, self.info.driver, self.info.driver_info
        )
    }

    pub(crate) fn pipelines(&self, mode: GpuMode) -> &Pipelines {
        let cell = match mode {
            GpuMode::Exact => &self.exact,
            GpuMode::Portable => &self.portable,
        };
        cell.get_or_init(|| Pipelines::new(&self.device, mode))
    }

    /// Waits for the queue's work to finish.
    pub(crate) fn wait(&self) -> Result<()> {
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map(|_| ())
            .map_err(|e| Error::Gpu(format!("device lost: {e}")))
    }
}
