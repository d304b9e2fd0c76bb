import numpy as np
import pytest

from crestrl.config import load_config


@pytest.fixture
def single_leader():
    return load_config("single_leader")


@pytest.fixture(autouse=True)
def _raise_on_float_errors():
    old = np.seterr(all="raise", under="ignore")
    yield
    np.seterr(**old)


# ----------------------------------------------------------------------------- Ray (optional)


def ray_pids(tmpdir):
    """PIDs of the processes started with this RAY_TMPDIR (Ray's workers rename themselves,
    but keep the environment they were started with)."""
    import os

    marker = f"RAY_TMPDIR={tmpdir}".encode()
    found = []
    for name in os.listdir("/proc"):
        if not name.isdigit() or int(name) == os.getpid():
            continue
        try:
            with open(f"/proc/{name}/environ", "rb") as fh:
                if marker in fh.read().split(b"\0"):
                    found.append(int(name))
        except OSError:
            continue
    return found


def listening_addresses(pids):
    """(address, port) of every TCP socket in LISTEN state owned by ``pids`` (from /proc)."""
    import ipaddress
    import os

    inodes = set()
    for pid in pids:
        try:
            for fd in os.listdir(f"/proc/{pid}/fd"):
                link = os.readlink(f"/proc/{pid}/fd/{fd}")
                if link.startswith("socket:["):
                    inodes.add(link[8:-1])
        except OSError:
            continue
    out = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        with open(table) as fh:
            next(fh)
            for line in fh:
                f = line.split()
                if f[3] != "0A" or f[9] not in inodes:  # 0A: LISTEN
                    continue
                hexaddr, port = f[1].split(":")
                raw = bytes.fromhex(hexaddr)
                # /proc lists the address as 32-bit words in host (little-endian) order
                raw = b"".join(raw[i : i + 4][::-1] for i in range(0, len(raw), 4))
                addr = ipaddress.ip_address(raw)
                if isinstance(addr, ipaddress.IPv6Address) and addr.ipv4_mapped:
                    addr = addr.ipv4_mapped
                out.append((addr, int(port, 16)))
    return out


@pytest.fixture
def ray_env(monkeypatch, request):
    """A short RAY_TMPDIR of its own (Ray's socket paths must stay under 107 characters); at
    the end Ray is shut down and whatever it left running is killed by PID."""
    import os
    import shutil
    import signal
    import tempfile
    import time

    ray = pytest.importorskip("ray")
    tmp = tempfile.mkdtemp(prefix="cr", dir="/tmp")
    monkeypatch.setenv("RAY_TMPDIR", tmp)
    monkeypatch.setenv("RAY_USAGE_STATS_ENABLED", "0")
    # Ray's switch that keeps a node's address on the loopback: read by the processes Ray
    # starts from the environment, and by this one from its constant (ray is imported)
    monkeypatch.setenv("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    from ray._private import ray_constants

    monkeypatch.setattr(ray_constants, "ENABLE_RAY_CLUSTER", False)
    # Ray's workers import the test's own job functions by module name
    here = os.path.dirname(str(request.fspath))
    path = os.pathsep.join(p for p in (here, os.environ.get("PYTHONPATH", "")) if p)
    monkeypatch.setenv("PYTHONPATH", path)
    yield tmp
    if ray.is_initialized():
        ray.shutdown()
    deadline = time.monotonic() + 10
    while ray_pids(tmp) and time.monotonic() < deadline:
        time.sleep(0.2)
    for pid in ray_pids(tmp):
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    shutil.rmtree(tmp, ignore_errors=True)


@pytest.fixture
def ray_procs(ray_env):
    """The processes of this test's Ray: ``.pids()`` and ``.listening(pids)``."""
    import types

    return types.SimpleNamespace(
        pids=lambda: ray_pids(ray_env), listening=listening_addresses, tmpdir=ray_env
    )


@pytest.fixture
def ray_cluster(ray_env):
    """A simulated two-node Ray cluster (1 CPU each) that this process is connected to;
    yields the node ids."""
    import ray
    from ray.cluster_utils import Cluster

    cluster = Cluster(
        initialize_head=True,
        head_node_args={"num_cpus": 1, "include_dashboard": False},
    )
    cluster.add_node(num_cpus=1)
    cluster.wait_for_nodes()
    ray.init(address=cluster.address, log_to_driver=False)
    try:
        yield [n["NodeID"] for n in ray.nodes() if n["Alive"]]
    finally:
        ray.shutdown()
        cluster.shutdown()
