//! What the CPU can do, for the kernels that pick an AVX2 build at run time (the MLPs of the
//! driver model and the RL policy's linear layers). The standard library detects a feature once
//! and caches it, so asking in a hot loop costs an atomic load.

/// AVX2 (the RL policy's layers).
#[cfg(target_arch = "x86_64")]
pub fn avx2() -> bool {
    is_x86_feature_detected!("avx2")
}

/// AVX2 and fused multiply-add (the driver model's MLPs).
#[cfg(target_arch = "x86_64")]
pub fn avx2_fma() -> bool {
    avx2() && is_x86_feature_detected!("fma")
}
