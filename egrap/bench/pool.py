"""The bench's jobs in parallel: worker processes of this machine (``forkserver`` start, so no
worker is forked from a process that has pybullet loaded), or Ray tasks on a cluster.

Either way each job runs ``egrap.bench.trial.run_job`` and hands back plain data; the results come
in the order the jobs finish and are told to ``done`` as they come.
"""
from __future__ import annotations

import multiprocessing
import socket
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any

from egrap.bench.spec import Job
from egrap.bench.trial import run_job
from engine.errors import UsageError

Done = Callable[[dict[str, Any]], None]
RAY_HINT = 'Ray is an optional extra: pip install -e ".[ray]" (or ray==2.60.0)'
RAY_CONNECT_TIMEOUT_S = 5.0  # a cluster's address that does not answer in this time is refused
RAY_ADDRESSES = "'local', HOST:PORT or ray://HOST:PORT (a Ray head node)"
LOCAL_RAY_STARTS = 3  # Ray gives its local node 30 s to come up, which a loaded machine can miss: try again


def start_method() -> str:
    return "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"


def run_on_pool(jobs: Sequence[Job], workers: int, done: Done) -> None:
    """Every job on ``workers`` processes; ``done`` is called in this process as each finishes.
    The first job that raises stops the bench (the rest are cancelled) and its error is raised."""
    context = multiprocessing.get_context(start_method())
    with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
        pending: set[Future[dict[str, Any]]] = {pool.submit(run_job, job) for job in jobs}
        try:
            while pending:
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in finished:
                    done(future.result())
        except BaseException:
            for future in pending:
                future.cancel()
            raise


def require_ray() -> Any:
    """The ray module; a usage error saying how to install it where it is missing."""
    try:
        import ray
    except ImportError:
        raise UsageError(f"--ray needs Ray, which is not installed. {RAY_HINT}") from None
    return ray


def check_ray_address(address: str, timeout_s: float = RAY_CONNECT_TIMEOUT_S) -> None:
    """Refuse a ``--ray`` address that is not ``local``, ``HOST:PORT`` or ``ray://HOST:PORT``, or whose
    host does not take a connection on that port within ``timeout_s`` (Ray itself would wait minutes)."""
    if address == "local":
        return
    host, colon, port = address.removeprefix("ray://").rpartition(":")
    host = host.strip("[]")  # an IPv6 address in brackets
    if not colon or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise UsageError(f"--ray '{address}': not an address; give {RAY_ADDRESSES}")
    try:
        with socket.create_connection((host, int(port)), timeout=timeout_s):
            pass
    except TimeoutError:
        raise UsageError(f"--ray {address}: no answer within {timeout_s:g} s; is the Ray head node "
                         f"running there?") from None
    except OSError as exc:
        raise UsageError(f"--ray {address}: cannot connect ({exc.strerror or exc}); is the Ray head node "
                         f"running there?") from None


def start_local_ray(ray: Any, workers: int) -> None:
    """A Ray cluster of ``workers`` CPUs in this process. Where its node does not come up in the time
    Ray allows (Ray raises a bare Exception saying it timed out), it starts again, up to
    ``LOCAL_RAY_STARTS`` times in all; any other failure, or the last time out, is raised."""
    for start in range(1, LOCAL_RAY_STARTS + 1):
        try:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
            return
        except Exception as exc:
            if "timed out" not in str(exc).lower() or start == LOCAL_RAY_STARTS:
                raise
            ray.shutdown()


def run_on_ray(jobs: Sequence[Job], address: str, workers: int, done: Done) -> None:
    """Every job as a Ray task: on the cluster at ``address``, or (``local``) on one started in
    this process with ``workers`` CPUs. The cluster's nodes need eGRAP importable (the same version)."""
    ray = require_ray()
    started_here = not ray.is_initialized()
    if started_here:
        if address == "local":
            start_local_ray(ray, workers)
        else:
            ray.init(address=address, log_to_driver=False)
    try:
        task = ray.remote(num_cpus=1)(run_job)
        pending = [task.remote(job) for job in jobs]
        while pending:
            finished, pending = ray.wait(pending, num_returns=1)
            for ref in finished:
                done(ray.get(ref))
    finally:
        if started_here:
            ray.shutdown()
