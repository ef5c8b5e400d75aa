"""The Ray connection shared by `plan`, `batch` and `sweep --ray`: RAY_ADDRESS, or a private local instance.

Ray is imported here and only when a command asks for it, so nothing on the default path needs it.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Iterator
from contextlib import contextmanager

from vpdrake.util.errors import VpdrakeError
from vpdrake.util.extras import install_line

log = logging.getLogger(__name__)

# Ray resolves 127.0.0.1 to the machine's network address unless it believes it is on a laptop; this
# switch (read when ray is imported) keeps a local instance on the loopback address, reachable from
# nowhere else. A cluster the user started (RAY_ADDRESS) is not affected.
_LOOPBACK_ONLY = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"}
# Workers run their numerics at one thread: Ray schedules one CPU per task or actor.
WORKER_ENV = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}


def _import_ray(local: bool):
    """The ray module, or a VpdrakeError saying how to install it."""
    if local:
        for k, v in _LOOPBACK_ONLY.items():
            os.environ.setdefault(k, v)
    try:
        import ray
    except ImportError:
        raise VpdrakeError(install_line("ray", "--ray", ["ray"])) from None
    return ray


def _check_reachable(address: str, timeout_s: float = 5.0) -> None:
    """Refuse a HOST:PORT that accepts no connection at once (Ray itself would retry for minutes)."""
    import socket

    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit() or "://" in address:
        return  # "auto", "ray://..." and the like: Ray resolves those itself
    try:
        socket.create_connection((host, int(port)), timeout=timeout_s).close()
    except OSError as e:
        raise VpdrakeError(f"no Ray cluster answers at RAY_ADDRESS={address} ({e.strerror or e}); start one with "
                           "`ray start --head` and use the address it prints, or unset RAY_ADDRESS for a local "
                           "instance") from None


@contextmanager
def ray_cluster(num_cpus: int | None = None) -> Iterator[str]:
    """Connect to the cluster at RAY_ADDRESS, or start a local loopback instance (no dashboard); yields
    where. Shuts down only what it started; an already connected driver (a test, a notebook) is reused."""
    address = os.environ.get("RAY_ADDRESS", "").strip()
    ray = _import_ray(local=not address)
    if ray.is_initialized():
        yield "the connected Ray cluster"
        return
    try:
        # logging_level=ERROR: Ray's start-up notices (instance started, token made) are not the command's output.
        if address:
            _check_reachable(address)
            ray.init(address=address, logging_level=logging.ERROR, log_to_driver=False,
                     runtime_env={"env_vars": WORKER_ENV})
        else:
            ray.init(address="local", num_cpus=num_cpus, include_dashboard=False, logging_level=logging.ERROR,
                     log_to_driver=False, runtime_env={"env_vars": WORKER_ENV})
    except (ConnectionError, RuntimeError, ValueError) as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        if not address:
            raise VpdrakeError(f"cannot start a local Ray instance ({first}); check free memory and space in /tmp, "
                               "or name a running cluster with RAY_ADDRESS") from None
        raise VpdrakeError(f"cannot connect to Ray at RAY_ADDRESS={address!r} ({first}); start a cluster with "
                           "`ray start --head` and use the address it prints, or unset RAY_ADDRESS for a local "
                           "instance") from None
    where = f"Ray cluster at {address}" if address else "a local Ray instance"
    log.info("connected to %s: %s CPUs", where, ray.cluster_resources().get("CPU", 0))
    try:
        yield where
    finally:
        ray.shutdown()


@contextmanager
def backend_for(use_ray: bool, num_cpus: int | None = None) -> Iterator[str]:
    """The visibility backend's name for a command's --ray flag: "ray" inside a Ray connection, else "local"."""
    if not use_ray:
        yield "local"
        return
    with ray_cluster(num_cpus):
        yield "ray"


def cluster_cpus() -> int:
    """CPUs of the connected Ray cluster (at least 1)."""
    import ray

    return max(1, int(ray.cluster_resources().get("CPU", 1)))
