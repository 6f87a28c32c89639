"""Connecting to a Dask ``distributed`` scheduler with stated deadlines and clear errors.

`connect` first probes a ``tcp://`` address itself: it opens the socket (at most
`CONNECT_TIMEOUT_S`), then waits at most `HANDSHAKE_TIMEOUT_S` for the first 8 bytes a Dask
scheduler sends on every new connection (the length of its handshake message, a few hundred
bytes) and refuses an answer that announces more than `MAX_HANDSHAKE_BYTES`: a service that
accepts and never speaks, closes at once, or sends a banner (SSH, HTTP, …, which Dask would read
as a frame of exabytes) is one clear `ConfigError`, not a hang or a MemoryError. Then the Dask
client connects, and `connect` waits at most `WORKER_TIMEOUT_S` for a first worker: a scheduler
without workers is an error that says so, not a silent wait.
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
