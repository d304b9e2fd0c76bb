"""Run many independent jobs at once: a local process pool or Ray (an optional extra).

A :class:`Job` is a top-level function with picklable arguments, the CPUs it needs and the keys
of the jobs that must finish before it starts. An executor runs a list of them and returns one
:class:`JobResult` per job, keyed by the job's key::

    executor = make_executor("local", jobs=4)         # or "ray", address=..., listen=...
    results = executor.run([Job("a", f, (1,)), Job("b", g, after=("a",))], on_done=print)

Every job runs with its numba and torch threads set to its CPUs (:func:`limit_threads`), so
the same job gives the same numbers whichever executor ran it, and reads its context
(executor, node, CPUs) from :func:`current_job`.

- ``local``: a :class:`concurrent.futures.ProcessPoolExecutor` of ``jobs`` worker processes
  started with ``spawn`` (fresh interpreters: nothing of the parent's numba or torch thread
  pools is inherited), each job submitted once its dependencies have finished.
- ``ray``: Ray on this machine (embedded, listening on 127.0.0.1 only: :func:`ray_session`) or
  on the cluster at ``address``. Independent jobs run with ``trials=True`` are the trials of
  a fresh Ray Tune ``Tuner`` whose experiment lives in a private temporary folder; Tune's
  state is never restored (it is pickled), so a caller resuming a killed run passes only the
  jobs its own records say are unfinished. Otherwise each job is a Ray task whose
  dependencies are passed as object references, so Ray starts it when they are done.

A job that raises stops the run: jobs not yet started are cancelled and the error propagates.
"""

from __future__ import annotations

import contextlib
import ctypes
import json
import multiprocessing
import os
import signal
import socket
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from typing import Any

from crestrl.errors import CrestrlError
from crestrl.threads import limit_threads

__all__ = [
    "ALL_INTERFACES_FLAG",
    "EXECUTORS",
    "Executor",
    "Job",
    "JobContext",
    "JobResult",
    "LocalExecutor",
    "RayExecutor",
    "available_cpus",
    "check_listen",
    "current_job",
    "describe",
    "limit_threads",
    "make_executor",
    "ray_session",
    "require_ray",
]

#: The executors ``make_executor`` knows (``--executor``).
EXECUTORS = ("local", "ray")
RAY_INSTALL = "pip install 'crestrl[ray]'"


@dataclass(frozen=True)
class Job:
    """One unit of work: ``fn(*args, **kwargs)`` once the jobs named in ``after`` finished."""

    key: str
    fn: Callable[..., Any]
    args: tuple[Any, ...] = ()
    kwargs: Mapping[str, Any] = field(default_factory=dict)
    cpus: int = 1
    after: tuple[str, ...] = ()


@dataclass(frozen=True)
class JobResult:
    """What a job returned, where it ran and how long it took (seconds of wall time)."""

    key: str
    value: Any
    executor: str
    node: str
    seconds: float


@dataclass(frozen=True)
class JobContext:
    """The job running in this process: its key, executor, node id and CPUs."""

    key: str
    executor: str
    node: str
    cpus: int


_CURRENT: list[JobContext] = []


def current_job() -> JobContext | None:
    """The context of the job this process is running, or None outside a job."""
    return _CURRENT[-1] if _CURRENT else None


def available_cpus() -> int:
    """CPUs this process may run on (its affinity mask where the OS has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def describe(executor: Any) -> str:
    """How a study's first line names its executor: "local, 2 jobs", "local, 1 job", "ray"."""
    jobs = getattr(executor, "jobs", None)
    if executor.name != "local" or jobs is None:
        return str(executor.name)
    return f"local, {jobs} job{'s' if jobs != 1 else ''}"


def _local_node() -> str:
    return f"local:{socket.gethostname()}"


def _ray_node() -> str:
    import ray

    return str(ray.get_runtime_context().get_node_id())


def _call(job: Job, executor: str, *_dependencies: Any) -> tuple[Any, str, float]:
    """Run ``job`` under its thread limit and context; (value, node, seconds)."""
    node = _ray_node() if executor == "ray" else _local_node()
    limit_threads(job.cpus)
    _CURRENT.append(JobContext(job.key, executor, node, job.cpus))
    start = time.perf_counter()
    try:
        value = job.fn(*job.args, **dict(job.kwargs))
    finally:
        _CURRENT.pop()
    return value, node, time.perf_counter() - start


def _check_jobs(jobs: Sequence[Job]) -> list[Job]:
    """The jobs in an order where every job comes after its dependencies; refuses unknown or
    repeated keys and cycles."""
    by_key: dict[str, Job] = {}
    for job in jobs:
        if job.key in by_key:
            raise ValueError(f"two jobs have the key {job.key!r}")
        by_key[job.key] = job
    order: list[Job] = []
    state: dict[str, int] = {}  # 1: visiting, 2: placed

    def visit(job: Job, chain: tuple[str, ...]) -> None:
        if state.get(job.key) == 2:
            return
        if state.get(job.key) == 1:
            raise ValueError(f"jobs depend on each other in a cycle: {' -> '.join(chain)}")
        state[job.key] = 1
        for dep in job.after:
            if dep not in by_key:
                raise ValueError(f"job {job.key!r} waits for {dep!r}, which is not a job")
            visit(by_key[dep], (*chain, dep))
        state[job.key] = 2
        order.append(job)

    for job in jobs:
        visit(job, (job.key,))
    return order


OnDone = Callable[[JobResult], None]


class Executor:
    """Runs jobs; see the module docstring. ``name`` is recorded with every result."""

    name = "executor"

    def run(
        self,
        jobs: Sequence[Job],
        on_done: OnDone | None = None,
        *,
        trials: bool = False,
    ) -> dict[str, JobResult]:
        """Run ``jobs`` (dependencies first), calling ``on_done`` in the driver as each one
        finishes; ``trials``: run independent jobs as Ray Tune trials (ignored by the other
        executors)."""
        raise NotImplementedError


def _die_with_driver(driver: int) -> None:
    """Initializer of a local worker: on Linux it gets SIGTERM when the process that started
    it dies, so a killed command leaves no training running behind it (and it ends at once
    if that happened while it was starting)."""
    if not sys.platform.startswith("linux"):
        return
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    if os.getppid() != driver:
        os._exit(1)


class LocalExecutor(Executor):
    """A pool of ``jobs`` spawned worker processes on this machine. A job is handed to a
    worker only when one is free, the first ready job in the order given: the list order is
    the priority (a long chain listed first is not kept waiting behind every job that was
    ready before it)."""

    name = "local"

    def __init__(self, jobs: int | None = None) -> None:
        self.jobs = max(1, jobs if jobs is not None else available_cpus())

    def run(
        self,
        jobs: Sequence[Job],
        on_done: OnDone | None = None,
        *,
        trials: bool = False,
    ) -> dict[str, JobResult]:
        order = _check_jobs(jobs)
        results: dict[str, JobResult] = {}
        if not order:
            return results
        ctx = multiprocessing.get_context("spawn")
        waiting = list(order)
        running: dict[Future[tuple[Any, str, float]], Job] = {}
        workers = min(self.jobs, len(order))
        with ProcessPoolExecutor(
            workers, ctx, initializer=_die_with_driver, initargs=(os.getpid(),)
        ) as pool:
            try:
                while waiting or running:
                    ready = [j for j in waiting if all(d in results for d in j.after)]
                    for job in ready[: workers - len(running)]:
                        waiting.remove(job)
                        running[pool.submit(_call, job, self.name)] = job
                    finished, _ = wait(running, return_when=FIRST_COMPLETED)
                    for fut in finished:
                        job = running.pop(fut)
                        value, node, seconds = fut.result()
                        results[job.key] = JobResult(job.key, value, self.name, node, seconds)
                        if on_done is not None:
                            on_done(results[job.key])
            except BaseException:
                for fut in running:
                    fut.cancel()
                pool.shutdown(wait=False, cancel_futures=True)
                raise
        return results


# ----------------------------------------------------------------------------- Ray


def require_ray(what: str = "--executor ray") -> Any:
    """The ``ray`` module, or a one-line :class:`CrestrlError` saying how to install it."""
    try:
        import ray
    except ImportError:
        raise CrestrlError(f"{what} needs Ray, an optional extra: {RAY_INSTALL}") from None
    return ray


#: Environment of an embedded Ray: no usage statistics sent anywhere, and (Ray's switch for
#: clusters) the node's address resolved to the loopback one rather than the external one, so
#: that every Ray server binds 127.0.0.1; trials keep the driver's working directory.
_EMBEDDED_ENV = {
    "RAY_USAGE_STATS_ENABLED": "0",
    "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",
    "RAY_CHDIR_TO_TRIAL_DIR": "0",
    "TUNE_DISABLE_AUTO_CALLBACK_LOGGERS": "1",
}
_CLUSTER_ENV = {"RAY_USAGE_STATS_ENABLED": "0", "RAY_CHDIR_TO_TRIAL_DIR": "0"}


#: The option that confirms ``--listen``: Ray then binds every interface (:func:`check_listen`).
ALL_INTERFACES_FLAG = "--listen-all-interfaces-i-understand"


def check_listen(listen: str | None, all_interfaces: bool = False) -> None:
    """Refuse a ``listen`` address Ray would not keep its servers on, unless confirmed.

    Ray 2.61 keeps its servers (GCS, raylet and object manager, every worker) on the loopback
    only for the node address 127.0.0.1; for any other it binds them on every interface of
    the machine (``::``), whatever the address, and has no option to bind one address (only
    its runtime-env agent uses it). So ``listen`` must be an address of this machine, and any
    but 127.0.0.1 needs ``all_interfaces`` (``--listen-all-interfaces-i-understand``).
    """
    import ipaddress

    if listen is None:
        if all_interfaces:
            raise CrestrlError(f"{ALL_INTERFACES_FLAG} confirms --listen ADDR; give --listen")
        return
    try:
        ip = ipaddress.ip_address(listen)
    except ValueError:
        raise CrestrlError(
            f"--listen {listen!r}: expected an IP address of this machine, e.g. 192.168.1.10"
        ) from None
    try:
        with socket.socket(socket.AF_INET6 if ip.version == 6 else socket.AF_INET) as probe:
            probe.bind((listen, 0))
    except OSError as exc:
        raise CrestrlError(
            f"--listen {listen}: not an address of this machine (cannot bind it: "
            f"{exc.strerror or exc})"
        ) from None
    if listen != "127.0.0.1" and not all_interfaces:
        raise CrestrlError(
            f"--listen {listen}: Ray binds its servers on every interface of this machine, not "
            f"on {listen} alone, and whoever reaches them with Ray's token runs code as you; "
            f"add {ALL_INTERFACES_FLAG} to start it so (see docs/distributed.md)"
        )


@contextlib.contextmanager
def ray_session(
    *,
    address: str | None = None,
    listen: str | None = None,
    all_interfaces: bool = False,
    num_cpus: int | None = None,
) -> Iterator[Any]:
    """Connect to Ray for the block and disconnect after it; yields the ``ray`` module.

    - neither: start Ray embedded in this process, with ``num_cpus`` CPUs (default all), its
      servers listening on 127.0.0.1 only and no dashboard;
    - ``address`` (``HOST:PORT`` of ``ray start --head``, or ``auto``): join that cluster;
    - ``listen`` (an address of this machine): start Ray embedded with that node address, so
      that other machines can join it with ``ray start --address``. Ray then binds its servers
      on every interface, not on ``listen`` alone, so any address but 127.0.0.1 needs
      ``all_interfaces`` (:func:`check_listen`; see docs/distributed.md).

    A Ray already connected in this process (a test's cluster) is used as it is and left
    running.
    """
    if address is not None and listen is not None:
        raise CrestrlError("--address joins a running cluster and --listen starts one; give one")
    check_listen(listen, all_interfaces)
    ray = require_ray()
    if ray.is_initialized():
        yield ray
        return
    embedded = address is None and listen is None
    env = _EMBEDDED_ENV if embedded else _CLUSTER_ENV
    saved_env = {key: os.environ.get(key) for key in env}
    for key, value in env.items():
        os.environ.setdefault(key, value)
    # Ray reads the cluster switch when it is imported (the processes it starts see the
    # variable); in this process, already importing ray, it is its module constant.
    from ray._private import ray_constants

    saved_switch = ray_constants.ENABLE_RAY_CLUSTER
    if embedded:
        ray_constants.ENABLE_RAY_CLUSTER = False
    kwargs: dict[str, Any] = {"log_to_driver": False, "configure_logging": False}
    if address is not None:
        kwargs["address"] = address
    else:
        kwargs.update(
            num_cpus=num_cpus,
            include_dashboard=False,
            _node_ip_address=listen if listen is not None else "127.0.0.1",
        )
    try:
        try:
            ray.init(**kwargs)
        except (ConnectionError, ValueError, RuntimeError) as exc:
            where = f"the Ray cluster at {address}" if address else "an embedded Ray"
            text = " ".join(str(exc).split())[:200]
            raise CrestrlError(f"cannot start {where}: {text}") from None
        try:
            yield ray
        finally:
            ray.shutdown()
    finally:
        ray_constants.ENABLE_RAY_CLUSTER = saved_switch
        for key, old in saved_env.items():
            if old is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = old


def _tune_trainable(config: dict[str, Any], jobs: dict[str, Job]) -> None:
    """A Ray Tune function trainable: run the job named by the trial's config.

    A job's error is reported as text rather than raised, so that Tune writes no pickled
    error for the driver to load back (:meth:`RayExecutor._run_tune`).
    """
    import traceback

    from ray import tune

    job = jobs[config["key"]]
    try:
        value, node, seconds = _call(job, "ray")
    except Exception as exc:
        user = isinstance(exc, CrestrlError)
        text = str(exc) if user else "".join(traceback.format_exception(exc)).rstrip()
        tune.report({"error": text, "user_error": user, "node": "", "job_seconds": 0.0})
        return
    tune.report({"value_json": json.dumps(value), "node": node, "job_seconds": seconds})


class RayExecutor(Executor):
    """Jobs on Ray: Ray Tune trials (independent jobs with ``trials``) or Ray tasks.

    ``address`` / ``listen`` / ``all_interfaces`` / ``num_cpus``: as :func:`ray_session`,
    which each :meth:`run` opens (a Ray already connected in this process is used instead);
    they are checked here, before anything runs.
    """

    name = "ray"

    def __init__(
        self,
        *,
        address: str | None = None,
        listen: str | None = None,
        all_interfaces: bool = False,
        num_cpus: int | None = None,
    ) -> None:
        if address is not None and listen is not None:
            raise CrestrlError(
                "--address joins a running cluster and --listen starts one; give one"
            )
        check_listen(listen, all_interfaces)
        require_ray()
        self.address, self.listen, self.num_cpus = address, listen, num_cpus
        self.all_interfaces = all_interfaces

    def run(
        self,
        jobs: Sequence[Job],
        on_done: OnDone | None = None,
        *,
        trials: bool = False,
    ) -> dict[str, JobResult]:
        order = _check_jobs(jobs)
        if not order:
            return {}
        with ray_session(
            address=self.address,
            listen=self.listen,
            all_interfaces=self.all_interfaces,
            num_cpus=self.num_cpus,
        ):
            if trials and not any(j.after for j in order):
                return self._run_tune(order, on_done)
            return self._run_tasks(order, on_done)

    def _run_tasks(self, order: list[Job], on_done: OnDone | None) -> dict[str, JobResult]:
        import ray

        remote = ray.remote(_call)
        refs: dict[str, Any] = {}
        for job in order:
            deps = [refs[k] for k in job.after]
            refs[job.key] = remote.options(num_cpus=job.cpus).remote(job, self.name, *deps)
        keys = {ref: key for key, ref in refs.items()}
        results: dict[str, JobResult] = {}
        pending = list(refs.values())
        try:
            while pending:
                ready, pending = ray.wait(pending, num_returns=1)
                for ref in ready:
                    value, node, seconds = ray.get(ref)
                    key = keys[ref]
                    results[key] = JobResult(key, value, self.name, node, seconds)
                    if on_done is not None:
                        on_done(results[key])
        except BaseException:
            for ref in pending:
                ray.cancel(ref, force=True)
            raise
        return results

    def _run_tune(self, order: list[Job], on_done: OnDone | None) -> dict[str, JobResult]:
        """The jobs as the trials of a fresh Tuner. Tune keeps its experiment in a private
        temporary folder, removed afterwards, and is never restored: what a killed run had
        finished is known from the caller's own records (a sweep's ``trial.json``), so
        nothing is ever unpickled from an output directory."""
        import tempfile

        from ray import tune

        by_key = {j.key: j for j in order}
        cpus = max(j.cpus for j in order)
        trainable = tune.with_resources(
            tune.with_parameters(_tune_trainable, jobs=by_key), {"cpu": cpus}
        )
        results: dict[str, JobResult] = {}
        with tempfile.TemporaryDirectory(prefix="crestrl-tune-") as storage:
            tuner = tune.Tuner(
                trainable,
                param_space={"key": tune.grid_search(list(by_key))},
                tune_config=tune.TuneConfig(reuse_actors=False),
                run_config=tune.RunConfig(name="tune", storage_path=storage, verbose=0),
            )
            grid = tuner.fit()
            for i in range(len(grid)):
                res = grid[i]
                if res.error is not None:  # the trial's process died: Tune's own error
                    raise res.error
                key = (res.config or {}).get("key")
                if key not in by_key or key in results:
                    continue
                m = res.metrics or {}
                if "error" in m:
                    if m.get("user_error"):
                        raise CrestrlError(str(m["error"]))
                    raise RuntimeError(f"job {key} failed on Ray:\n{m['error']}")
                value = json.loads(m["value_json"])
                results[key] = JobResult(key, value, self.name, m["node"], m["job_seconds"])
                if on_done is not None:
                    on_done(results[key])
        todo = [k for k in by_key if k not in results]
        if todo:
            raise RuntimeError(f"Ray Tune returned no result for {', '.join(todo)}")
        return results


def make_executor(
    name: str,
    *,
    jobs: int | None = None,
    address: str | None = None,
    listen: str | None = None,
    all_interfaces: bool = False,
    num_cpus: int | None = None,
) -> Executor:
    """The executor ``name`` (``local`` or ``ray``); options that do not apply are refused."""
    if name == "local":
        if address is not None or listen is not None or all_interfaces:
            raise CrestrlError("--address and --listen are options of --executor ray")
        return LocalExecutor(jobs)
    if name == "ray":
        if jobs is not None:
            raise CrestrlError(
                "--jobs sets the local pool; Ray runs as many trials as its CPUs allow"
            )
        return RayExecutor(
            address=address, listen=listen, all_interfaces=all_interfaces, num_cpus=num_cpus
        )
    raise CrestrlError(f"--executor {name!r}: expected one of {', '.join(EXECUTORS)}")
