"""Where a record came from: the host facts that decide its floating-point bits, and a key to compare hosts.

The simulator, the map and the grasp sampler are deterministic on one host, but their bits depend on the CPU's
vector instructions (torch's ATen kernels are chosen at run time: AVX-512, AVX2 or the default; numba compiles
for the host CPU; MKL and OpenBLAS pick kernels per CPU) and on the library versions. Every benchmark record
carries :func:`host_facts`; two records can be expected to agree bit for bit only when their
:func:`bits_key` agree. ``docs/benchmark.md`` ("Across hosts") says what was measured to differ.
"""
from __future__ import annotations

import functools
import hashlib
import json
import os
import platform
from typing import Any

ISA_FLAGS = ("sse4_2", "avx", "fma", "avx2", "avx512f", "avx512_bf16", "avx512_vnni", "amx_tile")
"""CPU flags summarised in the facts (the vector widths and fused operations that kernels dispatch on)."""
ENV_SETTINGS = ("ATEN_CPU_CAPABILITY", "NUMBA_CPU_NAME", "NUMBA_CPU_FEATURES", "MKL_ENABLE_INSTRUCTIONS", "MKL_CBWR",
                "OPENBLAS_CORETYPE")
"""Environment variables that change which kernels run (recorded when set)."""
BITS_FIELDS = ("machine", "cpu_vendor", "isa", "aten_capability", "numba_cpu", "blas", "torch_threads", "versions",
               "settings")
"""The facts that decide bits: the ``bits_key`` hashes these. The CPU model name is recorded but left out, so
two machines of one vendor and instruction set compare equal (an assumption: see docs/benchmark.md)."""


def _cpuinfo() -> tuple[str, str, list[str]]:
    """(model name, vendor, flags) of the first CPU in /proc/cpuinfo; elsewhere what ``platform`` knows."""
    info: dict[str, str] = {}
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            for line in f:
                key, _, value = line.partition(":")
                info.setdefault(key.strip(), value.strip())
                if not line.strip():  # the end of the first CPU's block
                    break
    except OSError:  # not Linux
        pass
    return (info.get("model name") or platform.processor() or "unknown", info.get("vendor_id", "unknown"),
            info.get("flags", "").split())


def _version(dist: str) -> str | None:
    from importlib import metadata

    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def _blas() -> str:
    """numpy's BLAS and the kernel family it picked (e.g. ``openblas:Haswell``)."""
    try:
        from threadpoolctl import threadpool_info

        for lib in threadpool_info():
            if lib.get("user_api") == "blas" and "numpy" in str(lib.get("filepath", "")):
                return f"{lib.get('internal_api')}:{lib.get('architecture') or '?'}"
    except Exception:  # threadpoolctl missing or failing: not worth failing a record for
        pass
    return "unknown"


@functools.lru_cache(maxsize=None)
def _static_facts() -> tuple[tuple[str, Any], ...]:
    import torch

    model, vendor, flags = _cpuinfo()
    try:
        import llvmlite.binding as llvm

        numba_cpu = os.environ.get("NUMBA_CPU_NAME") or llvm.get_host_cpu_name()
    except Exception:
        numba_cpu = os.environ.get("NUMBA_CPU_NAME", "unknown")
    facts = {
        "cpu_model": model,
        "cpu_vendor": vendor,
        "machine": platform.machine(),
        "isa": [f for f in ISA_FLAGS if f in flags],
        "aten_capability": str(torch.backends.cpu.get_cpu_capability()),
        "numba_cpu": numba_cpu,
        "blas": _blas(),
        "versions": {name: _version(name) for name in ("torch", "numpy", "numba", "llvmlite", "pybullet")}
        | {"python": platform.python_version()},
        "settings": {k: os.environ[k] for k in ENV_SETTINGS if k in os.environ},
    }
    return tuple(facts.items())


def host_facts() -> dict[str, Any]:
    """The facts of this process: CPU model, vendor and vector flags; the kernels torch, numba and numpy picked;
    library versions; torch's intra-op thread count; the kernel-selecting environment variables that are set."""
    import torch

    facts = dict(_static_facts())
    facts["torch_threads"] = int(torch.get_num_threads())
    facts["bits_key"] = bits_key(facts)
    return json.loads(json.dumps(facts))  # plain, independent copies


def bits_key(facts: dict[str, Any] | None) -> str | None:
    """A 12-hex-digit key of the bit-deciding facts (``BITS_FIELDS``); None for a record without facts."""
    if not facts:
        return None
    sub = {k: facts.get(k) for k in BITS_FIELDS}
    return hashlib.sha256(json.dumps(sub, sort_keys=True).encode()).hexdigest()[:12]


def record_bits_key(record: dict) -> str | None:
    """The ``bits_key`` of the host that made ``record`` (None: written before records carried host facts)."""
    host = record.get("host_facts")
    return host.get("bits_key") or bits_key(host) if isinstance(host, dict) else None


def describe(facts: dict[str, Any] | None) -> str:
    """One line for a report: ``AMD EPYC (AuthenticAMD, avx512f, ATen AVX512, numba znver5, torch 2.13.0, 1 thread)``."""
    if not facts:
        return "unrecorded host (records written before host facts were kept)"
    isa = facts.get("isa") or []
    widest = next((f for f in ("avx512f", "avx2", "avx", "sse4_2") if f in isa), "no AVX")
    v = facts.get("versions") or {}
    settings = facts.get("settings") or {}
    extra = "".join(f", {k}={val}" for k, val in settings.items())
    n = facts.get("torch_threads")
    return (f"{facts.get('cpu_model')} ({facts.get('cpu_vendor')}, {widest}, ATen {facts.get('aten_capability')}, "
            f"numba {facts.get('numba_cpu')}, {facts.get('blas')}, torch {v.get('torch')}, pybullet {v.get('pybullet')}, "
            f"{n} thread{'s' if n != 1 else ''}{extra}) [{facts.get('bits_key') or bits_key(facts)}]")


def host_facts_for(threads: int | None) -> dict:
    """This host's facts as a worker with ``threads`` torch threads will record them (the parent may run with
    another thread count)."""
    import torch

    old = torch.get_num_threads()
    if threads:
        torch.set_num_threads(int(threads))
    try:
        return host_facts()
    finally:
        torch.set_num_threads(old)
