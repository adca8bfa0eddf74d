# Instruction-set settings that emulate other x86-64 CPUs on this one (sourced by run.sh and probe.sh).
#   native:  whatever this CPU offers
#   avx2:    an AVX2 CPU without AVX-512 (e.g. Intel Haswell..Comet Lake, AMD Zen 1-3)
#   generic: an x86-64 CPU without AVX (torch's DEFAULT kernels, numba's generic target, SSE-only MKL/OpenBLAS)
declare -A SETTINGS=(
  [native]=""
  [avx2]="ATEN_CPU_CAPABILITY=avx2 MKL_ENABLE_INSTRUCTIONS=AVX2 NUMBA_CPU_NAME=haswell OPENBLAS_CORETYPE=Haswell"
  [generic]="ATEN_CPU_CAPABILITY=default MKL_ENABLE_INSTRUCTIONS=SSE4_2 NUMBA_CPU_NAME=generic OPENBLAS_CORETYPE=Nehalem"
)
# nofma: generic, and glibc's maths (exp, sin, atan2 ...) in its variants for CPUs without FMA and AVX2
SETTINGS[nofma]="${SETTINGS[generic]} GLIBC_TUNABLES=glibc.cpu.hwcaps=-AVX2,-FMA,-AVX512F"
