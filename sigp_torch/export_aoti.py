"""AOTInductor packages of the planner (``sigp export --format aoti``).

::

    sigp export --format aoti --out planner_aoti.pt2 [--parity N]

The ``torch.export`` program of ``export.export_program`` (optimised by
``export_passes``) compiled ahead of time by AOTInductor into a ``.pt2``
package: generated C++ (elementwise chains fused into loops, the rest ATen
calls) built into a shared library by the system's C++ compiler (``g++``;
about 1-2 minutes on two cores). It runs without Python per operation, so a
plan costs less than in any other format (``sigp benchmark``'s
``export_latency``). Load it without ``sigp_torch``::

    runner = torch._inductor.aoti_load_package("planner_aoti.pt2")
    velocity, robot_mean, robot_basis, ped_bases, score, feasible, risk = runner(
        robot_history, robot_goal, peds_history, peds_mask)   # + peds_radius (n,) if compiled with it

(the calling convention and limits of the ``export`` format: star selection,
``m >= history``, ``m_r >= robot_history``, a required ``peds_mask``, the
dtype and configuration fixed, ``n`` dynamic up to ``max_peds``; from C++,
``torch::inductor::AOTIModelPackageLoader``). The kernels are generated for
the thread count at compile time (``sigp export`` compiles on one thread).

Values: fused loops round differently from the eager kernels in the last
bits (the same bases; velocity, mean, score and risk within the parity
tolerance 1e-5 relative, measured within 3e-6 in float32), so the parity
check of this format compares within that tolerance, not bit for bit.
"""
import os
import shutil
import zipfile
from typing import Dict, Optional

import torch


def compiler_missing() -> Optional[str]:
    """Why AOTInductor cannot build here (no C++ compiler on PATH), or None."""
    cxx = os.environ.get("CXX")
    if cxx and shutil.which(cxx):
        return None
    if any(shutil.which(c) for c in ("g++", "c++", "clang++")):
        return None
    return "AOTInductor needs a C++ compiler (g++, c++ or clang++ on PATH, or $CXX); none was found"


def compile_program(program, path: str, metadata: Optional[Dict[str, str]] = None) -> str:
    """Compile a ``torch.export`` program of the planner (``export.export_program``) into the
    AOTInductor package ``path`` (returned), with ``metadata`` stored in it (the runner's
    ``get_metadata()``). ``export.compile_package`` does this for a planner, with its checks,
    error messages and its inputs' description; this module imports nothing of ``sigp_torch``."""
    missing = compiler_missing()
    if missing is not None:
        raise RuntimeError(missing)
    configs = {"aot_inductor.metadata": dict(metadata)} if metadata else None
    return torch._inductor.aoti_compile_and_package(program, package_path=path, inductor_configs=configs)


def is_package(path: str) -> bool:
    """Whether ``path`` is an AOTInductor package (a zip holding compiled model data)."""
    try:
        with zipfile.ZipFile(path) as z:
            return any("/data/aotinductor/" in name for name in z.namelist())
    except (OSError, zipfile.BadZipFile):
        return False


def load_package(path: str):
    """The callable of an AOTInductor package (``torch._inductor.aoti_load_package``)."""
    return torch._inductor.aoti_load_package(path)
