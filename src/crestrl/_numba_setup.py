"""numba settings made before numba is first imported: 512-bit vectors, a fork-safe threading
layer.

**Vectors.** Let numba use 512-bit vectors on hosts with AVX-512.

LLVM compiles for the host CPU, but on CPUs with AVX-512 it prefers 256-bit vectors
(``prefer-256-bit``). The C3a diffusion sweep (:mod:`crestrl.fields.kernels`) is bound by its
vector loads and arithmetic, and 512-bit vectors make the float32 step about 5 % faster here.
numba reads its target features once, from the environment variable ``NUMBA_CPU_FEATURES``,
when it is imported, so :func:`configure` sets that variable, for this process and the
processes it starts, to the host's own feature list with ``-prefer-256-bit`` appended; it
changes nothing unless all of these hold:

* ``CRESTRL_WIDE_VECTORS`` is not ``0`` (or ``false``, ``no``, ``off``): the opt-out;
* numba has not been imported yet (its settings would no longer change);
* ``NUMBA_CPU_FEATURES`` is not set already (the user's choice wins);
* the host has ``avx512f``.

The results do not change: the kernels allow no reassociation, so the vector width changes
only how many nodes one instruction updates. numba keys its cache on the CPU features, so code
compiled with and without the setting is kept apart.

**Threading layer.** numba's default picks TBB if installed, else OpenMP: on Linux that is GNU
OpenMP, which cannot survive ``fork()`` once a parallel kernel has run; a process forked after
one env step (Gymnasium's ``AsyncVectorEnv``, ``multiprocessing`` pools) prints ``Terminating:
fork() called from a process already using GNU OpenMP`` and dies. :func:`configure_threading`
asks for numba's ``'forksafe'`` layer instead (TBB if installed, else numba's own
``workqueue``), unless the user chose a layer: ``NUMBA_THREADING_LAYER`` set (e.g. ``omp`` for
the previous behaviour), or ``numba.config.THREADING_LAYER`` changed after importing numba
first. ``workqueue`` allows no concurrent launches from several Python threads and costs about
0.1 ms per parallel launch; TBB neither. The ``tbb`` wheel from PyPI (a requirement on Linux
x86_64) puts ``libtbb.so.12`` in the environment's ``lib`` folder, where the loader does not
look, so numba cannot use it as installed; :func:`configure_threading` loads it first.
``crestrl bench --only envs`` measures what the layer costs (``forksafe_layer_cost``).

**Simulator threads.** :func:`simulator_threads` decides how many numba threads the world
gets in training and evaluation (``train.sim_threads``, 0 = this automatic choice): every
numba thread (``NUMBA_NUM_THREADS``, all cores unless the user set it; at most the CPUs of
the job it runs in, :func:`available_threads`) when the world diffuses
C3a fields, one otherwise or under GNU OpenMP. Why: GNU OpenMP's workers spin between
parallel regions, and a 32-world ``single_leader`` step on two threads took 6.5 ms instead of
0.2 (numba's ``omp`` layer; 0.24 ms under TBB or ``workqueue``, and as fast as one thread with
``OMP_WAIT_POLICY=passive``): that spinning, not torch, was the stall that had training pinned
to one thread. Without C3a a world step is tens of microseconds of parallel work, too little
to share; the C3a fields are milliseconds per world, split over the threads as jobs
(:func:`crestrl.fields.kernels.diffuse_sources`). ``crestrl bench --only collective``
measures one against two threads.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Callable, Iterator, Mapping, MutableMapping
from typing import Any

__all__ = [
    "FORKSAFE",
    "OPT_OUT",
    "SPINNING_LAYERS",
    "active_threading_layer",
    "available_threads",
    "configure",
    "configure_threading",
    "preload_pip_tbb",
    "simulator_threads",
    "simulator_threads_here",
    "use_simulator_threads",
]

OPT_OUT = "CRESTRL_WIDE_VECTORS"
FORKSAFE = "forksafe"
LAYER_VAR = "NUMBA_THREADING_LAYER"
_OFF = ("0", "false", "no", "off")


def _host_features() -> str:
    import llvmlite.binding as llvm  # llvmlite does not import numba

    return str(llvm.get_host_cpu_features().flatten())


def configure(
    environ: MutableMapping[str, str] | None = None,
    modules: Mapping[str, object] | None = None,
    host_features: Callable[[], str] = _host_features,
) -> bool:
    """Set ``NUMBA_CPU_FEATURES`` for 512-bit vectors where allowed; return whether it did.

    Args:
        environ: the environment to read and update (default ``os.environ``).
        modules: the imported modules (default ``sys.modules``).
        host_features: the host's LLVM feature string (``+avx2,+avx512f,...``).
    """
    env = os.environ if environ is None else environ
    mods = sys.modules if modules is None else modules
    if env.get(OPT_OUT, "").strip().lower() in _OFF:
        return False
    if "numba" in mods or "NUMBA_CPU_FEATURES" in env:
        return False
    try:
        features = host_features()
    except Exception:  # no llvmlite or no host query: leave numba's defaults
        return False
    if "+avx512f" not in features.split(","):
        return False
    env["NUMBA_CPU_FEATURES"] = features + ",-prefer-256-bit"
    return True


def configure_threading(
    environ: MutableMapping[str, str] | None = None,
    modules: Mapping[str, object] | None = None,
) -> str | None:
    """Ask numba for its fork-safe threading layer unless the user chose one; return the
    setting made (``'forksafe'``) or None.

    ``NUMBA_THREADING_LAYER`` is set for this process and the ones it starts. When numba is
    imported already, its ``config.THREADING_LAYER`` is set too, provided it is still numba's
    ``'default'`` and no parallel kernel has run yet (the layer is then fixed).

    Args:
        environ: the environment to read and update (default ``os.environ``).
        modules: the imported modules (default ``sys.modules``).
    """
    env = os.environ if environ is None else environ
    mods = sys.modules if modules is None else modules
    if LAYER_VAR in env:
        if env[LAYER_VAR].strip().lower() in _WANT_TBB and environ is None:
            preload_pip_tbb()
        return None
    numba = mods.get("numba")
    if numba is not None:
        config: Any = getattr(numba, "config", None)
        if config is None or str(getattr(config, "THREADING_LAYER", "default")) != "default":
            return None
        parallel = mods.get("numba.np.ufunc.parallel")
        if parallel is not None and getattr(parallel, "_is_initialized", False):
            return None  # the layer is running: too late to change it
        config.THREADING_LAYER = FORKSAFE
    env[LAYER_VAR] = FORKSAFE
    if environ is None:
        preload_pip_tbb()
    return FORKSAFE


# Layer requests that take TBB when numba can load it.
_WANT_TBB = ("tbb", "safe", "forksafe", "threadsafe")


def preload_pip_tbb(prefix: str | None = None) -> str | None:
    """Load the ``libtbb.so.12`` of a PyPI ``tbb`` wheel from ``prefix/lib`` (default
    ``sys.prefix``), so that numba's TBB layer finds it; return its path or None.

    Linux only; nothing happens when the library is not there or does not load, and numba then
    falls back (``forksafe``: to ``workqueue``).
    """
    if not sys.platform.startswith("linux"):
        return None
    path = os.path.join(sys.prefix if prefix is None else prefix, "lib", "libtbb.so.12")
    if not os.path.exists(path):
        return None
    import ctypes

    try:
        ctypes.CDLL(path, mode=ctypes.RTLD_GLOBAL)
    except OSError:
        return None
    return path


#: numba threading layers whose idle workers spin (GNU OpenMP): the simulator stays on one
#: thread under them unless told otherwise.
SPINNING_LAYERS = ("omp",)


def simulator_threads(requested: int, *, c3a: bool, layer: str, available: int) -> int:
    """The numba thread count for the simulator (see the module docstring).

    Args:
        requested: ``train.sim_threads``; a positive value is taken as it is (at most
            ``available``), 0 asks for the automatic choice.
        c3a: whether the world diffuses C3a fields (``c3a.enabled``).
        layer: numba's threading layer (``numba.threading_layer()``: ``'tbb'``, ``'omp'``,
            ``'workqueue'``).
        available: the threads it may take (:func:`available_threads`: numba's pool, at
            most the job's CPUs).
    """
    available = max(1, int(available))
    if requested > 0:
        return min(int(requested), available)
    if not c3a or layer in SPINNING_LAYERS:
        return 1
    return available


def available_threads() -> int:
    """numba threads the simulator's automatic choice may take: the thread pool
    (``NUMBA_NUM_THREADS``), at most the CPUs of the job this process runs
    (:func:`crestrl.threads.limit_threads`)."""
    import numba

    from crestrl.threads import cpu_limit

    pool = int(numba.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]
    limit = cpu_limit()
    return pool if limit is None else max(1, min(pool, limit))


def active_threading_layer() -> str:
    """numba's threading layer, starting it first if no parallel kernel has run yet."""
    import numba
    from numba.np.ufunc import parallel

    parallel._launch_threads()
    return str(numba.threading_layer())


def simulator_threads_here(requested: int, *, c3a: bool) -> int:
    """:func:`simulator_threads` for this process: its threading layer and the threads it may
    take (:func:`available_threads`)."""
    return simulator_threads(
        requested, c3a=c3a, layer=active_threading_layer(), available=available_threads()
    )


@contextlib.contextmanager
def use_simulator_threads(requested: int, *, c3a: bool) -> Iterator[int]:
    """Run the enclosed code on :func:`simulator_threads` numba threads; restore the count."""
    import numba

    before = numba.get_num_threads()
    n = simulator_threads_here(requested, c3a=c3a)
    numba.set_num_threads(n)
    try:
        yield n
    finally:
        numba.set_num_threads(before)
