#!/usr/bin/env bash
# The fast tier on the CPU baseline: numpy's SIMD dispatch limited to its baseline (every dispatched feature
# group this CPU has is disabled through NPY_DISABLE_CPU_FEATURES: X86_V3 = AVX2/FMA3, X86_V4 and AVX512_* =
# AVX-512 on x86-64; ASIMD extensions on ARM) and numba compiling for a generic CPU of the architecture
# (NUMBA_CPU_NAME=generic: no FMA contraction, no AVX). Results then round differently from the default run, as
# they do on another machine; a test that passes both ways does not depend on the CPU it was written on.
#
#     bash tests/portability.sh [pytest arguments]
set -euo pipefail
cd "$(dirname "$0")/.."
features=$(python3 -c "
from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
print(' '.join(f for f in __cpu_dispatch__ if __cpu_features__.get(f)))")
echo "portability run: NPY_DISABLE_CPU_FEATURES='${features}' NUMBA_CPU_NAME=generic"
NPY_DISABLE_CPU_FEATURES="${features}" NUMBA_CPU_NAME=generic python3 -m pytest -m "not slow" -q "$@"
