//! The SIMD layer of the CPU kernels: eight f32 lanes ([`Simd`]) as AVX2 + FMA registers
//! ([`Avx2`], x86-64 CPUs that have them) or as arrays computed lane by lane with the same
//! single-rounding operations ([`Portable`]), so that both give the same bits; and the run-time
//! choice between them ([`has_avx2_fma`], which tests can overrule with [`with_portable`]).

/// Lanes per vector.
pub(crate) const L: usize = 8;

/// Eight f32 lanes and the operations the kernels need. Every method is unsafe: pointers must
/// be valid for eight floats (one for `bcast`).
pub(crate) trait Simd: Copy {
    type V: Copy;
    unsafe fn zero() -> Self::V;
    unsafe fn load(p: *const f32) -> Self::V;
    unsafe fn bcast(p: *const f32) -> Self::V;
    unsafe fn store(p: *mut f32, v: Self::V);
    /// `a · b + c`, one rounding.
    unsafe fn fma(a: Self::V, b: Self::V, c: Self::V) -> Self::V;
    unsafe fn add(a: Self::V, b: Self::V) -> Self::V;
    unsafe fn max0(a: Self::V) -> Self::V;
    /// Lane `r` of the result is `((a0 + a1) + (a2 + a3)) + ((a4 + a5) + (a6 + a7))` of `a[r]`.
    unsafe fn hsum8(a: &[Self::V; L]) -> Self::V;
}

#[derive(Clone, Copy)]
pub(crate) struct Portable;

impl Simd for Portable {
    type V = [f32; L];
    #[inline(always)]
    unsafe fn zero() -> Self::V {
        [0.0; L]
    }
    #[inline(always)]
    unsafe fn load(p: *const f32) -> Self::V {
        unsafe { p.cast::<[f32; L]>().read_unaligned() }
    }
    #[inline(always)]
    unsafe fn bcast(p: *const f32) -> Self::V {
        [unsafe { *p }; L]
    }
    #[inline(always)]
    unsafe fn store(p: *mut f32, v: Self::V) {
        unsafe { p.cast::<[f32; L]>().write_unaligned(v) }
    }
    #[inline(always)]
    unsafe fn fma(a: Self::V, b: Self::V, c: Self::V) -> Self::V {
        let mut r = c;
        for l in 0..L {
            r[l] = a[l].mul_add(b[l], c[l]);
        }
        r
    }
    #[inline(always)]
    unsafe fn add(a: Self::V, b: Self::V) -> Self::V {
        let mut r = a;
        for l in 0..L {
            r[l] = a[l] + b[l];
        }
        r
    }
    #[inline(always)]
    unsafe fn max0(a: Self::V) -> Self::V {
        let mut r = a;
        for l in 0..L {
            r[l] = a[l].max(0.0);
        }
        r
    }
    #[inline(always)]
    unsafe fn hsum8(a: &[Self::V; L]) -> Self::V {
        let mut r = [0.0; L];
        for (r, a) in r.iter_mut().zip(a) {
            *r = ((a[0] + a[1]) + (a[2] + a[3])) + ((a[4] + a[5]) + (a[6] + a[7]));
        }
        r
    }
}

#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
pub(crate) struct Avx2;

#[cfg(target_arch = "x86_64")]
impl Simd for Avx2 {
    type V = std::arch::x86_64::__m256;
    #[inline(always)]
    unsafe fn zero() -> Self::V {
        unsafe { std::arch::x86_64::_mm256_setzero_ps() }
    }
    #[inline(always)]
    unsafe fn load(p: *const f32) -> Self::V {
        unsafe { std::arch::x86_64::_mm256_loadu_ps(p) }
    }
    #[inline(always)]
    unsafe fn bcast(p: *const f32) -> Self::V {
        unsafe { std::arch::x86_64::_mm256_broadcast_ss(&*p) }
    }
    #[inline(always)]
    unsafe fn store(p: *mut f32, v: Self::V) {
        unsafe { std::arch::x86_64::_mm256_storeu_ps(p, v) }
    }
    #[inline(always)]
    unsafe fn fma(a: Self::V, b: Self::V, c: Self::V) -> Self::V {
        unsafe { std::arch::x86_64::_mm256_fmadd_ps(a, b, c) }
    }
    #[inline(always)]
    unsafe fn add(a: Self::V, b: Self::V) -> Self::V {
        unsafe { std::arch::x86_64::_mm256_add_ps(a, b) }
    }
    #[inline(always)]
    unsafe fn max0(a: Self::V) -> Self::V {
        // max(a, 0) takes the second operand for NaN, as f32::max(NaN, 0) gives 0.
        unsafe { std::arch::x86_64::_mm256_max_ps(a, std::arch::x86_64::_mm256_setzero_ps()) }
    }
    #[inline(always)]
    unsafe fn hsum8(a: &[Self::V; L]) -> Self::V {
        use std::arch::x86_64::*;
        unsafe {
            // Pairs, then pairs of pairs within each 128-bit half, then the halves.
            let h0 = _mm256_hadd_ps(a[0], a[1]);
            let h1 = _mm256_hadd_ps(a[2], a[3]);
            let h2 = _mm256_hadd_ps(a[4], a[5]);
            let h3 = _mm256_hadd_ps(a[6], a[7]);
            let g0 = _mm256_hadd_ps(h0, h1);
            let g1 = _mm256_hadd_ps(h2, h3);
            _mm256_add_ps(_mm256_permute2f128_ps(g0, g1, 0x20), _mm256_permute2f128_ps(g0, g1, 0x31))
        }
    }
}

/// Whether this CPU runs the AVX2 + FMA build (and the portable one is not forced).
#[cfg(target_arch = "x86_64")]
pub(crate) fn has_avx2_fma() -> bool {
    #[cfg(test)]
    if FORCE_PORTABLE.load(std::sync::atomic::Ordering::Relaxed) {
        return false;
    }
    std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")
}

/// Set by tests to run the portable kernels on a CPU that has AVX2 and FMA.
#[cfg(test)]
static FORCE_PORTABLE: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Runs `f` with the portable kernels, whatever the CPU has (tests only). The switch is global:
/// kernels that other tests run meanwhile take the portable lanes too, which give the same
/// values, so they are checked on that path as well.
#[cfg(test)]
pub(crate) fn with_portable<T>(f: impl FnOnce() -> T) -> T {
    use std::sync::atomic::Ordering;
    static USERS: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _one = USERS.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    FORCE_PORTABLE.store(true, Ordering::Relaxed);
    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    FORCE_PORTABLE.store(false, Ordering::Relaxed);
    r.unwrap_or_else(|p| std::panic::resume_unwind(p))
}
