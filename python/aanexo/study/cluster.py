"""A Dask cluster on this machine's loopback, as separate processes: a ``dask scheduler`` and
``workers`` ``dask worker`` processes (one thread each), for trying ``aanexo study --dask`` and
for the tests and benchmarks. On a real cluster, start them with ``dask-jobqueue``
(``docs/study.md``)."""

from __future__ import annotations

import contextlib
import signal
import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nobody listens on now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def local_cluster(workers: int = 2, timeout: float = 60.0) -> Iterator[str]:
    """Start the scheduler and the workers on 127.0.0.1, wait until all workers have joined,
    yield the scheduler's address (``tcp://127.0.0.1:PORT``); stop every process at the end."""
    from distributed import Client

    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    dask = str(Path(sys.executable).parent / "dask")
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    procs = [
        subprocess.Popen(
            [dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"]
            + ["--no-show"],
            **quiet,
        )
    ]
    try:
        for _ in range(workers):
            procs.append(
                subprocess.Popen(
                    [dask, "worker", address, "--host", "127.0.0.1", "--nthreads", "1"]
                    + ["--no-dashboard", "--memory-limit", "2GB"],
                    **quiet,
                )
            )
        with Client(address, timeout=timeout) as c:
            c.wait_for_workers(workers, timeout=timeout)
        yield address
    finally:
        for p in reversed(procs):
            p.send_signal(signal.SIGINT)
        for p in reversed(procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
