"""What the benchmarks report about the machine they ran on."""

from __future__ import annotations

import os
import platform
from pathlib import Path


def cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process and its live children (e.g. the hub's tick
    process), s (Linux /proc)."""
    import os

    total = 0.0
    kids = Path(f"/proc/{pid}/task/{pid}/children")
    pids = [pid, *(int(c) for c in kids.read_text().split())] if kids.exists() else [pid]
    for p in pids:
        try:
            fields = Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        total += (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    return total


# The instruction sets that decide which int8 and float kernels run (fbgemm / oneDNN pick theirs
# at run time): AVX-512 VNNI or AVX-VNNI give int8 dot products in one instruction, AMX tiles.
FEATURES = ("avx2", "fma", "avx512f", "avx512bw", "avx512_vnni", "avx_vnni", "amx_int8", "amx_bf16")


def cpu_features() -> dict[str, object]:
    """The CPU's int8-relevant flags (/proc/cpuinfo), torch's dispatch level and its quantised
    engine, for the benchmark tables."""
    import torch

    flags: set[str] = set()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                flags = set(line.split(":", 1)[1].split())
                break
    except OSError:
        pass
    return {
        "flags": [f for f in FEATURES if f in flags],
        "torch_capability": torch.backends.cpu.get_cpu_capability(),
        "quantized_engine": torch.backends.quantized.engine,
        "cores": len(os.sched_getaffinity(0)),
    }
