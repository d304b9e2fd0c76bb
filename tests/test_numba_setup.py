"""numba settings of crestrl._numba_setup: the opt-in of 512-bit vectors, the fork-safe
threading layer."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable
from dataclasses import replace
from functools import partial

import pytest

from crestrl._numba_setup import (
    OPT_OUT,
    SPINNING_LAYERS,
    active_threading_layer,
    configure,
    configure_threading,
    preload_pip_tbb,
    simulator_threads,
)

WIDE = "+sse2,+avx2,+avx512f,+fma"
NARROW = "+sse2,+avx2,-avx512f,+fma"


def _host(features: str) -> Callable[[], str]:
    return lambda: features


def test_sets_the_host_features_without_prefer_256_bit() -> None:
    env: dict[str, str] = {}
    assert configure(env, {}, _host(WIDE))
    assert env["NUMBA_CPU_FEATURES"] == WIDE + ",-prefer-256-bit"


@pytest.mark.parametrize("value", ["0", "false", "No", " off "])
def test_opt_out(value: str) -> None:
    env = {OPT_OUT: value}
    assert not configure(env, {}, _host(WIDE))
    assert "NUMBA_CPU_FEATURES" not in env


def test_other_opt_out_values_keep_it_on() -> None:
    env = {OPT_OUT: "1"}
    assert configure(env, {}, _host(WIDE))


def test_nothing_once_numba_is_imported() -> None:
    env: dict[str, str] = {}
    assert not configure(env, {"numba": object()}, _host(WIDE))
    assert env == {}


def test_the_users_setting_wins() -> None:
    env = {"NUMBA_CPU_FEATURES": "+avx2"}
    assert not configure(env, {}, _host(WIDE))
    assert env == {"NUMBA_CPU_FEATURES": "+avx2"}


def test_nothing_without_avx512f_or_without_a_host_query() -> None:
    env: dict[str, str] = {}
    assert not configure(env, {}, _host(NARROW))

    def broken() -> str:
        raise RuntimeError("no llvmlite")

    assert not configure(env, {}, broken)
    assert env == {}


def _features_after(code: str, **extra: str) -> str:
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CPU_FEATURES", OPT_OUT)}
    env.update(extra)
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    )
    return out.stdout.strip()


READ = "import numba.core.config as c; print(c.CPU_FEATURES)"


def test_import_order_in_a_fresh_process() -> None:
    import llvmlite.binding as llvm

    wide_host = "+avx512f" in str(llvm.get_host_cpu_features().flatten()).split(",")
    on = _features_after("import crestrl; " + READ)
    assert on.endswith(",-prefer-256-bit") == wide_host
    # Opted out, or numba imported first: numba keeps its own default (None).
    assert _features_after("import crestrl; " + READ, **{OPT_OUT: "0"}) == "None"
    assert _features_after("import numba; import crestrl; " + READ) == "None"


# ------------------------------------------------------------------------------ threading layer


class _Config:
    def __init__(self, layer: str = "default") -> None:
        self.THREADING_LAYER = layer


class _Numba:
    def __init__(self, layer: str = "default") -> None:
        self.config = _Config(layer)


class _Parallel:
    def __init__(self, started: bool) -> None:
        self._is_initialized = started


def test_asks_for_the_forksafe_layer_before_numba_is_imported() -> None:
    env: dict[str, str] = {}
    assert configure_threading(env, {}) == "forksafe"
    assert env == {"NUMBA_THREADING_LAYER": "forksafe"}


@pytest.mark.parametrize("layer", ["omp", "default", "tbb", "workqueue"])
def test_the_users_threading_layer_wins(layer: str) -> None:
    env = {"NUMBA_THREADING_LAYER": layer}
    numba = _Numba()
    assert configure_threading(env, {"numba": numba}) is None
    assert env == {"NUMBA_THREADING_LAYER": layer} and numba.config.THREADING_LAYER == "default"


def test_numba_imported_first_is_set_until_its_layer_runs() -> None:
    env: dict[str, str] = {}
    numba = _Numba()
    mods = {"numba": numba, "numba.np.ufunc.parallel": _Parallel(False)}
    assert configure_threading(env, mods) == "forksafe"
    assert numba.config.THREADING_LAYER == "forksafe" and env["NUMBA_THREADING_LAYER"] == "forksafe"
    started = _Numba()
    env = {}
    assert (
        configure_threading(env, {"numba": started, "numba.np.ufunc.parallel": _Parallel(True)})
        is None
    )
    assert env == {} and started.config.THREADING_LAYER == "default"
    chosen = _Numba("omp")  # set in code after importing numba
    assert configure_threading(env, {"numba": chosen}) is None
    assert env == {} and chosen.config.THREADING_LAYER == "omp"


def test_threading_layer_in_a_fresh_process() -> None:
    code = (
        "import crestrl, numba, numpy as np\n"
        "from crestrl.envs import BatchEnv\n"
        "e = BatchEnv('single_leader', 2); e.reset(); e.step(np.zeros((2, 1, 1)))\n"
        "print(numba.threading_layer())"
    )
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_THREADING_LAYER"}
    run = partial(subprocess.run, [sys.executable, "-c", code], capture_output=True, text=True)
    assert run(env=env, check=True).stdout.split()[-1] in ("tbb", "workqueue")
    assert (
        run(env={**env, "NUMBA_THREADING_LAYER": "workqueue"}, check=True).stdout.split()[-1]
        == "workqueue"
    )


def test_preload_of_a_pip_tbb_only_where_its_library_is(tmp_path) -> None:
    assert preload_pip_tbb(str(tmp_path)) is None  # no lib/libtbb.so.12 there
    (tmp_path / "lib").mkdir()
    (tmp_path / "lib" / "libtbb.so.12").write_bytes(b"not a library")
    assert preload_pip_tbb(str(tmp_path)) is None  # present but does not load: no error


# ---- simulator threads


@pytest.mark.parametrize("layer", ["tbb", "workqueue"])
def test_c3a_worlds_get_every_numba_thread_under_a_layer_that_does_not_spin(layer: str) -> None:
    assert simulator_threads(0, c3a=True, layer=layer, available=2) == 2
    assert simulator_threads(0, c3a=True, layer=layer, available=8) == 8
    assert simulator_threads(0, c3a=False, layer=layer, available=8) == 1


def test_spinning_openmp_keeps_the_simulator_on_one_thread() -> None:
    assert "omp" in SPINNING_LAYERS
    assert simulator_threads(0, c3a=True, layer="omp", available=2) == 1


def test_a_requested_count_wins_up_to_the_pool_size() -> None:
    assert simulator_threads(1, c3a=True, layer="tbb", available=2) == 1
    assert simulator_threads(2, c3a=False, layer="omp", available=2) == 2
    assert simulator_threads(5, c3a=True, layer="tbb", available=2) == 2
    assert simulator_threads(0, c3a=True, layer="tbb", available=0) == 1


@pytest.mark.parametrize(("scenario", "c3a"), [("single_leader", False), ("leaders_coa", True)])
def test_training_and_simulation_apply_the_decision(tmp_path, scenario: str, c3a: bool) -> None:
    import numba

    from crestrl.config import load_config
    from crestrl.experiments import simulate
    from crestrl.policies import GradientPolicy
    from crestrl.training.trainer import Trainer

    pool = numba.config.NUMBA_NUM_THREADS
    expected = simulator_threads(0, c3a=c3a, layer=active_threading_layer(), available=pool)
    cfg = load_config(scenario, ["train.n_worlds=2", "episode.max_steps=2"])
    assert cfg.train.sim_threads == 0  # automatic by default
    numba.set_num_threads(1)
    seen: list[int] = []

    def policy(world):  # records the thread count the simulation runs with
        seen.append(numba.get_num_threads())
        return GradientPolicy(world.w_local)

    simulate(cfg, policy, 1, 0)
    assert seen == [expected] and numba.get_num_threads() == 1  # restored afterwards
    trainer = Trainer(cfg, tmp_path)
    assert trainer.sim_threads == expected == numba.get_num_threads()
    pinned = Trainer(cfg.replace(train=replace(cfg.train, sim_threads=1)), tmp_path)
    assert pinned.sim_threads == 1 == numba.get_num_threads()
