"""Connecting to a Dask ``distributed`` scheduler with stated deadlines and clear errors.

`connect` first probes a ``tcp://`` address itself: it opens the socket (at most
`CONNECT_TIMEOUT_S`), then waits at most `HANDSHAKE_TIMEOUT_S` for the first 8 bytes a Dask
scheduler sends on every new connection (the length of its handshake message, a few hundred
bytes) and refuses an answer that announces more than `MAX_HANDSHAKE_BYTES`: a service that
accepts and never speaks, closes at once, or sends a banner (SSH, HTTP, …, which Dask would read
as a frame of exabytes) is one clear `ConfigError`, not a hang or a MemoryError. Then the Dask
client connects, and `connect` waits at most `WORKER_TIMEOUT_S` for a first worker: a scheduler
without workers is an error that says so, not a silent wait. While the runs execute,
`completed` yields them as they finish and stops with a `ConfigError` once the scheduler has
had no worker for `WORKER_TIMEOUT_S` (or cannot be reached), instead of waiting forever.
"""

from __future__ import annotations

import logging
import socket
import sys
import time
from urllib.parse import urlsplit

from ..errors import ConfigError

log = logging.getLogger(__name__)

CONNECT_TIMEOUT_S = 10.0
"""Longest wait for the scheduler's address to accept a connection, s."""
HANDSHAKE_TIMEOUT_S = 10.0
"""Longest wait for the first bytes of the scheduler's handshake, s."""
WORKER_TIMEOUT_S = 60.0
"""Longest wait for the scheduler to have at least one worker, s."""
MAX_HANDSHAKE_BYTES = 16 * 2 ** 20
"""Largest handshake a Dask scheduler may announce, bytes (real ones are < 1 kB)."""


def _host_port(address: str) -> tuple[str, int] | None:
    """(host, port) of a ``tcp://host:port`` or ``host:port`` address; None for other
    schemes (tls://, ucx://, inproc://: not probed); ConfigError when malformed."""
    text = address if "://" in address else f"tcp://{address}"
    parts = urlsplit(text)
    if parts.scheme != "tcp":
        return None
    try:
        port = parts.port
    except ValueError:
        port = None
    if not parts.hostname or port is None:
        raise ConfigError(f"--scheduler {address!r}: expected an address like tcp://host:8786",
                          value=address, valid="tcp://host:port")
    return parts.hostname, port


def _recv_exactly(sock: socket.socket, size: int, deadline: float) -> bytes:
    data = b""
    while len(data) < size:
        sock.settimeout(max(0.01, deadline - time.monotonic()))
        chunk = sock.recv(size - len(data))
        if not chunk:
            break
        data += chunk
    return data


def probe_scheduler(address: str, connect_timeout: float = CONNECT_TIMEOUT_S,
                    handshake_timeout: float = HANDSHAKE_TIMEOUT_S) -> None:
    """Raise `ConfigError` unless `address` answers like a Dask scheduler (see the module
    docstring): reachable within `connect_timeout` s, the start of a handshake of at most
    `MAX_HANDSHAKE_BYTES` within `handshake_timeout` s."""
    host_port = _host_port(address)
    if host_port is None:
        return
    where = f"the Dask scheduler at {address!r}"
    try:
        sock = socket.create_connection(host_port, timeout=connect_timeout)
    except socket.timeout:
        raise ConfigError(f"cannot reach {where}: no connection within {connect_timeout:g} s",
                          value=address) from None
    except OSError as exc:
        raise ConfigError(f"cannot reach {where}: {exc.strerror or exc} (expected an address "
                          f"like tcp://host:8786 of a running scheduler)", value=address) from None
    with sock:
        try:
            head = _recv_exactly(sock, 8, time.monotonic() + handshake_timeout)
        except socket.timeout:
            raise ConfigError(f"{where} accepted the connection but sent no Dask handshake "
                              f"within {handshake_timeout:g} s: it is not a Dask scheduler, or "
                              f"it hangs", value=address) from None
        except OSError as exc:
            raise ConfigError(f"{where} dropped the connection during the handshake: "
                              f"{exc.strerror or exc}", value=address) from None
    if len(head) < 8:
        raise ConfigError(f"{where} closed the connection before a Dask handshake "
                          f"({len(head)} bytes received): it is not a Dask scheduler",
                          value=address)
    size = int.from_bytes(head, sys.byteorder)
    if size > MAX_HANDSHAKE_BYTES:
        raise ConfigError(f"{where} is not a Dask scheduler: its first bytes {head!r} announce "
                          f"a message of {size:.3g} bytes (a Dask handshake is under 1 kB)",
                          value=address)


def connect(address: str, worker_timeout: float = WORKER_TIMEOUT_S):
    """A `distributed.Client` on `address` with at least one worker, or `ConfigError`."""
    try:
        from distributed import Client
    except ImportError:
        raise ConfigError("scheduler given but Dask 'distributed' is not installed: "
                          "pip install 'oft_control[distributed]'") from None
    probe_scheduler(address)
    try:
        client = Client(address, timeout=f"{CONNECT_TIMEOUT_S + HANDSHAKE_TIMEOUT_S:g}s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise ConfigError(f"cannot reach the Dask scheduler at {address!r} (expected an "
                          f"address like tcp://host:8786): {exc}", value=address) from None
    print(f"experiment: connected to {address}; waiting up to {worker_timeout:g} s for a "
          f"worker", file=sys.stderr, flush=True)
    try:
        client.wait_for_workers(1, timeout=worker_timeout)
    except (TimeoutError, OSError) as exc:
        client.close()
        raise ConfigError(f"the Dask scheduler at {address!r} has no worker after "
                          f"{worker_timeout:g} s: start one (dask worker {address}) and run "
                          f"again; finished runs are kept ({type(exc).__name__})",
                          value=address) from None
    return client


POLL_S = 2.0
"""How often `completed` checks the scheduler's workers while no run finishes, s."""


def _worker_count(client) -> int:
    info = client.scheduler_info(n_workers=-1) if _takes_n_workers(client) \
        else client.scheduler_info()
    return len(info.get("workers") or {})


def _takes_n_workers(client) -> bool:
    import inspect

    try:
        return "n_workers" in inspect.signature(client.scheduler_info).parameters
    except (TypeError, ValueError):
        return False


def completed(client, futures, worker_timeout: float = WORKER_TIMEOUT_S,
              poll: float = POLL_S):
    """Yield `futures` as they finish; `ConfigError` when the scheduler has had no worker for
    `worker_timeout` s while runs remain, or stops answering (the remaining runs are not
    done; finished ones were yielded)."""
    from distributed import wait

    pending, lonely_since = list(futures), None
    while pending:
        try:
            done, _ = wait(pending, timeout=poll, return_when="FIRST_COMPLETED")
        except TimeoutError:
            done = set()
        yield from [f for f in pending if f in done]           # submission order
        pending = [f for f in pending if f not in done]
        if done or not pending:
            lonely_since = None
            continue
        try:
            workers = _worker_count(client)
        except (OSError, TimeoutError) as exc:
            raise ConfigError(f"lost the Dask scheduler with {len(pending)} runs not done: "
                              f"{exc}; finished runs are kept, run again to do the rest") \
                from None
        now = time.monotonic()
        lonely_since = None if workers else (lonely_since or now)
        if lonely_since is not None and now - lonely_since >= worker_timeout:
            raise ConfigError(f"the Dask scheduler has had no worker for {worker_timeout:g} s "
                              f"with {len(pending)} runs not done; finished runs are kept: "
                              f"start a worker and run again to do the rest")
