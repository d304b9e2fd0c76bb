"""The executor layer: dependencies respected, threads limited per job, errors propagated, the
same results on every executor; an embedded Ray listens on the loopback only."""

import contextlib
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from crestrl.errors import CrestrlError
from crestrl.experiments.executors import (
    Job,
    LocalExecutor,
    check_listen,
    current_job,
    make_executor,
    ray_session,
)


def stamp(path, value):
    """Job: append value to a file after a short wait, and report the context it ran in."""
    time.sleep(0.05)
    with open(path, "a") as fh:
        fh.write(f"{value}\n")
    import numba
    import torch

    ctx = current_job()
    return {
        "value": value,
        "numba": numba.get_num_threads(),
        "torch": torch.get_num_threads(),
        "key": ctx.key,
        "pid": os.getpid(),
    }


def fail():
    raise ValueError("job failed on purpose")


def refuse():
    raise CrestrlError("a user error in a job")


def _diamond(path):
    # a -> (b, c) -> d: d only after b and c, b and c only after a
    return [
        Job("d", stamp, (path, "d"), after=("b", "c")),
        Job("b", stamp, (path, "b"), after=("a",)),
        Job("c", stamp, (path, "c"), after=("a",)),
        Job("a", stamp, (path, "a")),
    ]


def _check_diamond(results, path):
    order = path.read_text().split()
    assert order[0] == "a" and order[-1] == "d" and sorted(order[1:3]) == ["b", "c"]
    assert {k: r.value["value"] for k, r in results.items()} == {k: k for k in "abcd"}
    assert all(r.value["key"] == k for k, r in results.items())


def test_a_free_local_worker_takes_the_first_ready_job_in_the_order_given(tmp_path):
    # c waits for a and is listed before b: once a is done, c goes first, although b was
    # ready from the start (handed to the pool at once, b would have run before c)
    path = tmp_path / "order.txt"
    jobs = [
        Job("a", stamp, (path, "a")),
        Job("c", stamp, (path, "c"), after=("a",)),
        Job("b", stamp, (path, "b")),
    ]
    LocalExecutor(1).run(jobs)
    assert path.read_text().split() == ["a", "c", "b"]


def test_local_jobs_run_after_their_dependencies_in_worker_processes(tmp_path):
    path = tmp_path / "order.txt"
    seen = []
    results = LocalExecutor(2).run(_diamond(path), on_done=lambda r: seen.append(r.key))
    _check_diamond(results, path)
    assert seen[0] == "a" and seen[-1] == "d"
    assert os.getpid() not in {r.value["pid"] for r in results.values()}
    assert all(r.executor == "local" and r.node.startswith("local:") for r in results.values())
    assert {(r.value["numba"], r.value["torch"]) for r in results.values()} == {(1, 1)}


def test_jobs_get_the_threads_of_their_cpus(tmp_path):
    results = LocalExecutor(1).run([Job("a", stamp, (tmp_path / "x", 1), cpus=2)])
    import numba

    want = min(2, numba.config.NUMBA_NUM_THREADS)
    assert (results["a"].value["numba"], results["a"].value["torch"]) == (want, 2)


def automatic_sim_threads():
    """Job: the simulator's automatic thread count for a C3a world in this job."""
    from crestrl._numba_setup import available_threads, simulator_threads

    return simulator_threads(0, c3a=True, layer="tbb", available=available_threads())


def test_a_job_given_one_cpu_simulates_on_one_thread():
    """train.sim_threads = 0 takes every numba thread, but no more than the job's CPUs."""
    import numba

    one = LocalExecutor(1).run([Job("a", automatic_sim_threads, cpus=1)])
    assert one["a"].value == 1
    two = LocalExecutor(1).run([Job("b", automatic_sim_threads, cpus=2)])
    assert two["b"].value == min(2, numba.config.NUMBA_NUM_THREADS)


def test_a_failing_job_stops_the_run(tmp_path):
    jobs = [Job("bad", fail), Job("later", stamp, (tmp_path / "x", 1), after=("bad",))]
    with pytest.raises(ValueError, match="on purpose"):
        LocalExecutor(2).run(jobs)
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize(
    ("jobs", "fragment"),
    [
        ([Job("a", fail, after=("b",)), Job("b", fail, after=("a",))], "cycle"),
        ([Job("a", fail, after=("zz",))], "not a job"),
        ([Job("a", fail), Job("a", fail)], "two jobs"),
    ],
)
def test_malformed_job_lists_are_refused_before_running(jobs, fragment):
    with pytest.raises(ValueError, match=fragment):
        LocalExecutor(1).run(jobs)


def test_unknown_executors_and_misplaced_options_are_refused():
    with pytest.raises(CrestrlError, match="expected one of local, ray"):
        make_executor("dask")
    with pytest.raises(CrestrlError, match="options of --executor ray"):
        make_executor("local", listen="0.0.0.0")


@pytest.mark.ray
def test_ray_tasks_respect_dependencies(tmp_path, ray_env):
    path = tmp_path / "order.txt"
    results = make_executor("ray", num_cpus=2).run(_diamond(path))
    _check_diamond(results, path)
    assert all(r.executor == "ray" and len(r.node) > 20 for r in results.values())
    assert {(r.value["numba"], r.value["torch"]) for r in results.values()} == {(1, 1)}


@pytest.mark.ray
def test_failing_ray_tune_trials_stop_the_run_with_their_error(tmp_path, ray_env):
    executor = make_executor("ray", num_cpus=1)
    fragment = r"(?s)job bad failed on Ray:.*ValueError: job failed on"
    with pytest.raises(RuntimeError, match=fragment):
        executor.run([Job("bad", fail), Job("ok", stamp, (tmp_path / "x", 1))], trials=True)
    with pytest.raises(CrestrlError, match=r"^a user error in a job$"):
        executor.run([Job("user", refuse)], trials=True)


@pytest.mark.ray
def test_embedded_ray_listens_on_the_loopback_only(ray_procs, monkeypatch):
    from ray._private import ray_constants

    # what the product must set itself: Ray's defaults bind every interface
    monkeypatch.delenv("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER")
    monkeypatch.setattr(ray_constants, "ENABLE_RAY_CLUSTER", True)
    with ray_session(num_cpus=1) as ray:
        assert ray.get(ray.remote(lambda: 1).remote()) == 1
        pids = [os.getpid(), *ray_procs.pids()]
        assert len(pids) >= 3  # this driver, the GCS, the raylet, workers
        sockets = ray_procs.listening(pids)
    assert len(sockets) >= 3
    outside = [(str(a), p) for a, p in sockets if not a.is_loopback]
    assert outside == []


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_a_killed_driver_leaves_no_local_worker_running(tmp_path):
    driver = tmp_path / "driver.py"
    started = tmp_path / "started"
    driver.write_text(
        "import sys, time\n"
        "from crestrl.experiments.executors import Job, LocalExecutor\n"
        "def job(path):\n"
        "    open(path, 'w').close()\n"
        "    time.sleep(120)\n"
        "if __name__ == '__main__':\n"
        "    LocalExecutor(1).run([Job('sleep', job, (sys.argv[1],))])\n"
    )
    proc = subprocess.Popen([sys.executable, str(driver), str(started)])

    def children() -> list[int]:
        found = []
        for stat in Path("/proc").glob("[0-9]*/stat"):
            with contextlib.suppress(OSError):
                fields = stat.read_text().rsplit(")", 1)[1].split()
                if int(fields[1]) == proc.pid and fields[0] != "Z":
                    found.append(int(stat.parent.name))
        return found

    def worker() -> list[int]:
        return [
            pid for pid in children() if b"spawn_main" in Path(f"/proc/{pid}/cmdline").read_bytes()
        ]

    deadline = time.monotonic() + 120
    while not started.exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    pids = worker()
    assert started.exists() and pids, "the pool never started its job"
    proc.kill()
    proc.wait()
    deadline = time.monotonic() + 20
    alive = pids
    while alive and time.monotonic() < deadline:
        time.sleep(0.2)
        alive = [p for p in pids if Path(f"/proc/{p}").exists() and not _zombie(p)]
    assert not alive, f"workers {alive} outlived their killed driver"


def _zombie(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] == "Z"
    except OSError:
        return True


# ----------------------------------------------------------------------------- --listen


@pytest.mark.parametrize(
    ("listen", "confirmed", "fragment"),
    [
        ("127.0.0.2", False, "binds its servers on every interface of this machine"),
        ("::1", False, "add --listen-all-interfaces-i-understand"),
        ("my-host", True, "expected an IP address of this machine"),
        ("192.0.2.254", True, "not an address of this machine"),
        (None, True, "confirms --listen ADDR"),
    ],
)
def test_listen_is_refused_unless_ray_keeps_it_or_the_user_confirms(listen, confirmed, fragment):
    with pytest.raises(CrestrlError, match=fragment):
        check_listen(listen, confirmed)


def test_listen_127_0_0_1_and_confirmed_addresses_pass_the_check():
    check_listen("127.0.0.1")
    check_listen("127.0.0.2", True)
    check_listen(None)


def test_the_cli_refuses_listen_in_one_line_before_anything(tmp_path, capsys):
    from crestrl.cli import main

    out = tmp_path / "s"
    args = ["sweep", "single_leader", "--grid", "leader_agent.gamma=0.9", "--out", str(out)]
    assert main([*args, "--executor", "ray", "--listen", "127.0.0.2"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    assert "every interface" in err and "--listen-all-interfaces-i-understand" in err
    assert not out.exists()


@pytest.mark.ray
def test_listen_127_0_0_1_keeps_every_ray_server_on_the_loopback(ray_procs):
    with ray_session(listen="127.0.0.1", num_cpus=1) as ray:
        assert ray.get(ray.remote(lambda: 1).remote()) == 1
        sockets = ray_procs.listening([os.getpid(), *ray_procs.pids()])
    assert len(sockets) >= 3
    assert [(str(a), p) for a, p in sockets if not a.is_loopback] == []


_LISTEN_PROBE = """
import json, os, sys
sys.path.insert(0, sys.argv[2])
from conftest import listening_addresses, ray_pids
from crestrl.experiments.executors import ray_session
with ray_session(listen=sys.argv[1], all_interfaces=True, num_cpus=1) as ray:
    assert ray.get(ray.remote(lambda: 1).remote()) == 1
    pids = [os.getpid(), *ray_pids(os.environ["RAY_TMPDIR"])]
    print(json.dumps(sorted({str(a) for a, _ in listening_addresses(pids)})))
"""


@pytest.mark.ray
def test_listen_elsewhere_binds_every_interface_as_documented(ray_procs, tmp_path):
    """What --listen exposes, measured where nothing outside can reach it: in a network
    namespace of its own (unshare) whose only interface, the loopback, also has 10.9.9.9."""
    setup = "ip link set lo up && ip addr add 10.9.9.9/32 dev lo"
    if subprocess.run(["unshare", "-rn", "sh", "-c", setup], capture_output=True).returncode:
        pytest.skip("no network namespace (unshare -rn) on this machine")
    script = tmp_path / "probe.py"
    script.write_text(_LISTEN_PROBE)
    tests = str(Path(__file__).resolve().parent.parent)
    cmd = f'{setup} && exec "{sys.executable}" "{script}" 10.9.9.9 "{tests}"'
    done = subprocess.run(
        ["unshare", "-rn", "sh", "-c", cmd], capture_output=True, text=True, timeout=240
    )
    assert done.returncode == 0, done.stderr[-2000:]
    bound = set(json.loads(done.stdout.strip().splitlines()[-1]))
    # the GCS, raylet and workers on every interface (Ray's runtime-env agent, which alone
    # binds ADDR, may not be up yet when the probe looks on a loaded machine)
    assert "::" in bound or "0.0.0.0" in bound, bound


def test_a_study_names_its_executor_with_the_jobs_counted():
    from crestrl.experiments.executors import LocalExecutor, describe

    assert describe(LocalExecutor(2)) == "local, 2 jobs"
    assert describe(LocalExecutor(1)) == "local, 1 job"

    class Ray:
        name = "ray"

    assert describe(Ray()) == "ray"


@pytest.mark.ray
def test_embedded_ray_workers_run_in_the_drivers_numerics_mode(ray_env):
    """A command restarted in portable numerics trains its Ray stages in that mode too: the
    workers of an embedded Ray start from the driver's environment."""
    from crestrl import numerics

    script = (
        "from crestrl import numerics\n"
        "from crestrl.experiments.executors import ray_session\n"
        "with ray_session(num_cpus=1) as ray:\n"
        "    print(ray.get(ray.remote(numerics.active).remote()))\n"
    )
    env = numerics.switched(True, os.environ)
    done = subprocess.run(
        [sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip().splitlines()[-1] == "True"
