#pragma once
// A few hot loops are worth compiling for wider vectors than the build's
// own target (plain x86-64, 4-wide SSE): IIC_VECTOR_CLONES before such a
// function makes GCC or Clang compile it also for AVX2 and AVX-512 and pick
// the CPU's best at load time. Elsewhere (another architecture or
// compiler) it is nothing and the function is compiled once. The files
// that use it are built without fused multiply-adds (-ffp-contract=off), so
// every clone rounds as the plain one does.
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#define IIC_VECTOR_CLONES __attribute__((target_clones("avx512f", "avx2", "default")))
#else
#define IIC_VECTOR_CLONES
#endif
