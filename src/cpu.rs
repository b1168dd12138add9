//! What the CPU this runs on can do, for the hot paths that are compiled a second time for it.
//!
//! The release build targets baseline x86-64 (SSE2) so that one binary runs anywhere; the
//! renderer and the frame conversion, plain integer and `f32` code the compiler vectorises, are
//! also compiled for the x86-64-v3 level (AVX2, FMA, BMI2: every x86 CPU since about 2015) and
//! chosen at run time. The vectorised code does the same operations in the same order, so the
//! frames are the same bit for bit on either path (the tests compare them).

/// Whether the CPU has the x86-64-v3 features (`avx2`, `fma`, `bmi1`, `bmi2`, `lzcnt`, `f16c`,
/// `movbe`); the answer is cached by the standard library after the first call.
#[inline]
pub fn has_x86_64_v3() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
            && std::arch::is_x86_feature_detected!("fma")
            && std::arch::is_x86_feature_detected!("bmi1")
            && std::arch::is_x86_feature_detected!("bmi2")
            && std::arch::is_x86_feature_detected!("lzcnt")
            && std::arch::is_x86_feature_detected!("f16c")
            && std::arch::is_x86_feature_detected!("movbe")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}
