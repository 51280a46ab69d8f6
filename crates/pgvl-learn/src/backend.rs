//! The compute device. The backend is a cargo feature (`flex`, default; `tch`, `wgpu`, `cuda`);
//! the code is the same for all of them.

use burn::tensor::Device;

/// The device to train on, with autodiff enabled: burn's default device among the enabled
/// backends (GPUs before CPUs), unless the `BURN_DEVICE` environment variable names one.
pub fn device() -> Device {
    Device::default().autodiff()
}

/// The name of the backend this build uses, for reports.
pub fn backend_name() -> &'static str {
    if cfg!(feature = "cuda") {
        "cuda"
    } else if cfg!(feature = "wgpu") {
        "wgpu"
    } else if cfg!(feature = "tch") {
        "tch"
    } else {
        "flex"
    }
}
