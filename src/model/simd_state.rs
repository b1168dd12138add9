//! Clearing the upper halves of the AVX registers after faer's x86 GEMM kernels.
//!
//! faer's large matrix products run hand-written AVX-512 kernels that return with the upper
//! register halves still dirty (no `vzeroupper`). On Intel cores every later non-VEX SSE
//! instruction on that thread then pays a penalty: the `exp` loop after the kernel product ran
//! 17x slower (1.35 s against 0.08 s for 18 million values at n = 6000), and so would the
//! feature extractor on any rayon worker that had run a GEMM. Every faer call is therefore
//! followed by [`clear_upper`] (this thread) or [`clear_upper_all`] (every thread of the pool).

/// `vzeroupper` on a CPU known to have AVX.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
fn vzeroupper() {
    core::arch::x86_64::_mm256_zeroupper();
}

/// Clears the upper halves of the vector registers on the calling thread (a no-op without AVX).
#[inline]
pub fn clear_upper() {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx") {
        // SAFETY: the CPU has AVX, checked just above.
        unsafe { vzeroupper() }
    }
}

/// [`clear_upper`] on the calling thread and on every thread of the current rayon pool.
pub fn clear_upper_all() {
    clear_upper();
    rayon::broadcast(|_| clear_upper());
}

/// Clears after a faer call that ran with `par`: this thread only for [`faer::Par::Seq`],
/// the whole pool otherwise.
#[inline]
pub fn after(par: faer::Par) {
    match par {
        faer::Par::Seq => clear_upper(),
        _ => clear_upper_all(),
    }
}
