"""Portable numerics (``numerics.portable``): the same bits on any x86-64 CPU.

A seed trains other networks on another CPU because the libraries under crestrl pick their
code by the instruction set they find when they are loaded, and the paths round differently:
torch's vectorised kernels (``ATEN_CPU_CAPABILITY``), MKL's matrix products (``MKL_CBWR``),
oneDNN (``ONEDNN_MAX_CPU_ISA``), the OpenBLAS of NumPy and SciPy behind the numba backend's
products (``OPENBLAS_CORETYPE``), NumPy's dispatched ufuncs (``NPY_DISABLE_CPU_FEATURES``),
glibc's libm (its FMA variants of ``exp``, ``sin``, ... chosen through ``GLIBC_TUNABLES``) and
numba's compile target (``NUMBA_CPU_NAME``) with the FMA contraction the field kernels allow.
Portable mode fixes each of them to a path every x86-64 CPU that NumPy runs on has, and
compiles the field kernels without contraction.

Every one of these is read once, when its library loads (glibc's when the process starts), so
the mode is a property of the process: :func:`environment` is what it sets,
:func:`active` whether this process was started under it, and :func:`restart` starts the same
command again under it (``crestrl`` commands do that themselves when a config asks for the
other mode, so the user's environment never decides). This module imports nothing but the
standard library: it is read before numba, NumPy or torch are.
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Mapping, Sequence
from typing import NoReturn

__all__ = [
    "MARK",
    "SAVED",
    "active",
    "check",
    "contract_flags",
    "describe",
    "environment",
    "restart",
    "switched",
]

#: Set to ``portable`` in a process started in portable mode.
MARK = "CRESTRL_NUMERICS"
#: The user's own values of the variables the mode replaced (JSON), restored by a restart
#: into native mode.
SAVED = "CRESTRL_NUMERICS_SAVED"

# The code paths every x86-64 CPU has: SSE2 for numba, torch and MKL, SSE4.1 for oneDNN, the
# Prescott (SSE3) kernels of OpenBLAS; NumPy is held at its build's baseline by disabling
# every feature it would dispatch to (X86_V2 is NumPy 2.4's baseline), and glibc drops its
# AVX and FMA variants of libm.
_FIXED: dict[str, str] = {
    "NUMBA_CPU_NAME": "generic",
    "NUMBA_CPU_FEATURES": "",
    "ATEN_CPU_CAPABILITY": "default",
    "MKL_CBWR": "COMPATIBLE,STRICT",
    "ONEDNN_MAX_CPU_ISA": "SSE41",
    "OPENBLAS_CORETYPE": "Prescott",
    "NPY_DISABLE_CPU_FEATURES": "X86_V3 X86_V4 AVX512_ICL AVX512_SPR",
    "GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX,-AVX2,-FMA,-FMA4,-AVX512F,-AVX512VL",
}


def _cache_dir(environ: Mapping[str, str]) -> str:
    """numba's cache for portable code, apart from the native one: numba keys its cache on the
    CPU target but not on the fastmath flags, which differ between the modes."""
    base = environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "crestrl", "numba-portable")


def environment(environ: Mapping[str, str] | None = None) -> dict[str, str]:
    """The variables portable mode sets (``MARK`` included), whatever ``environ`` holds."""
    env = os.environ if environ is None else environ
    return {**_FIXED, "NUMBA_CACHE_DIR": _cache_dir(env), MARK: "portable"}


def active(environ: Mapping[str, str] | None = None) -> bool:
    """Whether ``environ`` (default: this process's) is portable mode's: marked, and every
    variable of :func:`environment` as it sets it (a child that changed one is not)."""
    env = os.environ if environ is None else environ
    return all(env.get(k) == v for k, v in environment(env).items())


def contract_flags() -> set[str]:
    """numba's ``fastmath`` flags for the field kernels: FMA contraction, none in portable
    mode (a fused multiply-add rounds once where the CPUs without FMA round twice)."""
    return set() if active() else {"contract"}


def check(portable: bool, what: str = "this run") -> None:
    """Refuse (one line) to run ``what`` in a process of the other mode: its numbers would not
    be those of the mode its config declares."""
    from crestrl.errors import ConfigError

    if portable == active():
        return
    if portable:
        raise ConfigError(
            f"{what}: numerics.portable = true, but this process was not started in portable "
            "mode; run it through the crestrl command (it restarts itself so), or start Python "
            "with the variables of crestrl.numerics.environment() set"
        )
    raise ConfigError(
        f"{what}: numerics.portable = false, but this process runs in portable mode "
        f"({MARK}=portable); start it without that environment"
    )


def switched(portable: bool, environ: Mapping[str, str]) -> dict[str, str]:
    """``environ`` turned into the other mode's: portable's variables set (the user's values
    kept in ``SAVED``), or removed and the user's own restored."""
    env = dict(environ)
    fixed = environment(env)
    if portable:
        saved = {k: env[k] for k in fixed if k in env and k != MARK}
        env.update(fixed)
        env[SAVED] = json.dumps(saved, sort_keys=True)
        return env
    try:
        saved = json.loads(env.pop(SAVED, "{}"))
    except ValueError:
        saved = {}
    for k in fixed:
        env.pop(k, None)
    env.update({k: str(v) for k, v in saved.items() if k in fixed})
    return env


def restart(portable: bool, argv: Sequence[str] | None = None) -> NoReturn:
    """Run this ``crestrl`` command again (``argv``: its arguments, default ``sys.argv[1:]``)
    in the mode asked for; the process is replaced, so nothing after this runs."""
    args = list(sys.argv[1:] if argv is None else argv)
    env = switched(portable, os.environ)
    sys.stdout.flush()
    sys.stderr.flush()
    os.execve(sys.executable, [sys.executable, "-m", "crestrl", *args], env)


def describe() -> dict[str, object]:
    """What ``run.json`` records: the mode and, in portable mode, the variables that choose
    code paths (not numba's cache folder, a path of this machine)."""
    if not active():
        return {"portable": False}
    fixed = {k: v for k, v in environment().items() if k not in ("NUMBA_CACHE_DIR", MARK)}
    return {"portable": True, "environment": fixed}
