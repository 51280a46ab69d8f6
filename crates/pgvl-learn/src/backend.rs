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

/// Makes this thread flush subnormal floats to zero (x86-64's FTZ and DAZ flags), as
/// `torch.set_flush_denormal(True)` does. Once a loss is near zero, gradients and Adam's moments
/// underflow into subnormal numbers, which x86 CPUs process many times slower: measured here,
/// π_mp's training fell from 267k to 60k samples/s over 30 epochs without it. Call it on every
/// thread that runs tensor code (the CLI does so for the main thread and rayon's workers).
pub fn flush_denormals() {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: setting MXCSR's FTZ (bit 15) and DAZ (bit 6) flags only changes how this thread
    // rounds subnormal results and inputs; no memory is touched.
    #[allow(deprecated)]
    unsafe {
        use std::arch::x86_64::{_mm_getcsr, _mm_setcsr};
        _mm_setcsr(_mm_getcsr() | 0x8040);
    }
}
