"""Connecting to a Dask cluster as its own documentation advises (``robust --dask``).

A Dask cluster runs pickled code: the client sends functions to the workers and unpickles
what they send back, so a scheduler or worker controlled by someone else can run code on this
machine (distributed's docs, "Security"). geoauv therefore

- connects to a remote scheduler only through TLS (``tls://``, distributed's ``Security``:
  the cluster's CA, this client's certificate and key), and refuses a plain ``tcp://``
  address off this machine unless the user says ``--dask-insecure``;
- bounds the waits: ``--dask-timeout`` for the connection (a silent server is one line, not
  a hang), ``--dask-wait-workers`` for the first worker (a scheduler without workers too);
- accepts ``local`` (a LocalCluster on this machine), ``tcp://`` and ``tls://`` only.
"""

from __future__ import annotations

import ipaddress
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from geoauv.errors import InputError
from geoauv.ranges import DURATION_S as TIMEOUT_S

SCHEMES = ("tcp", "tls")


@dataclass(frozen=True)
class DaskOptions:
    """Where the cluster is and how to reach it (the ``--dask*`` options)."""

    address: str  # "local", tcp://HOST:PORT or tls://HOST:PORT
    connect_s: float = 10.0  # connection, handshake included
    workers_s: float = 60.0  # until the first worker is there
    ca: str | None = None  # the cluster's CA (PEM)
    cert: str | None = None  # this client's certificate (PEM, may hold the key)
    key: str | None = None  # this client's key (PEM)
    insecure: bool = False  # plain tcp:// beyond this machine

    def check(self) -> None:
        """Refuse in one line, before any work, what cannot or should not be connected to."""
        if self.address == "local":
            if self.ca or self.cert or self.key:
                raise InputError("--dask local with --dask-ca/--dask-cert/--dask-key: "
                                 "expected TLS files only with a tls:// address")
            return
        scheme, _, rest = self.address.partition("://")
        host = _host(rest)
        if scheme not in SCHEMES or not rest or not host:
            raise InputError(f"--dask {self.address}: expected local, tcp://HOST:PORT or "
                             "tls://HOST:PORT (other schemes, ucx:// ..., are not supported)")
        if scheme == "tls":
            if not (self.ca and self.cert):
                raise InputError(f"--dask {self.address}: a tls:// address needs --dask-ca "
                                 "(the cluster's CA) and --dask-cert (this client's "
                                 "certificate; --dask-key if the key is a file of its own)")
            for option, path in (("--dask-ca", self.ca), ("--dask-cert", self.cert),
                                 ("--dask-key", self.key)):
                if path is not None and not Path(path).is_file():
                    raise InputError(f"{option} {path}: no such file: expected a PEM file")
        elif self.ca or self.cert or self.key:
            raise InputError(f"--dask {self.address} with --dask-ca/--dask-cert/--dask-key: "
                             "expected a tls:// address")
        elif not _loopback(host) and not self.insecure:
            raise InputError(f"--dask {self.address}: plain tcp:// to another machine: "
                             "expected tls:// with --dask-ca and --dask-cert, or "
                             "--dask-insecure (anyone on the network could then run code on "
                             "this machine and the workers: Dask sends pickles)")
        for option, value in (("--dask-timeout", self.connect_s),
                              ("--dask-wait-workers", self.workers_s)):
            if not TIMEOUT_S.ok(value):
                raise InputError(f"{option} {value!r}: expected {TIMEOUT_S.expected()}")

    def security(self):
        """distributed's ``Security`` for a tls:// address (None otherwise)."""
        if not self.address.startswith("tls://"):
            return None
        from distributed.security import Security

        return Security(tls_ca_file=self.ca, tls_client_cert=self.cert,
                        tls_client_key=self.key, require_encryption=True)


def _host(rest: str) -> str:
    """The host of ``HOST:PORT`` or ``[v6]:PORT``."""
    if rest.startswith("["):
        return rest[1:rest.find("]")] if "]" in rest else ""
    return rest.rsplit(":", 1)[0] if ":" in rest else rest


def _loopback(host: str) -> bool:
    """``localhost`` or a loopback IP literal (a name is not resolved: it counts as remote)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


@contextmanager
def connected(options: DaskOptions, workers: int) -> Iterator[object]:
    """A ``distributed.Client`` on the cluster with at least one worker; closed at the end.

    ``local``: a LocalCluster of ``workers`` single-threaded processes. Otherwise the
    connection must be made within ``connect_s`` and a worker be there within ``workers_s``:
    each a one-line ``InputError`` when not."""
    from distributed import Client, LocalCluster

    options.check()
    cluster = None
    if options.address == "local":
        cluster = LocalCluster(n_workers=max(1, workers), threads_per_worker=1,
                               processes=True, dashboard_address=None)
        client = Client(cluster)
    else:
        client = _connect(options, Client)
    try:
        if cluster is None:
            try:
                client.wait_for_workers(1, timeout=options.workers_s)
            except TimeoutError:
                raise InputError(f"--dask {options.address}: no worker joined the scheduler "
                                 f"within {options.workers_s:g} s (--dask-wait-workers): "
                                 "expected a cluster with workers") from None
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _connect(options: DaskOptions, client_type: type) -> object:
    """``Client(address)`` within ``connect_s``; a connection that never answers is given
    up (distributed's own timeout covers the TCP connection; the handshake of a silent server
    is bounded here too, in a thread that is left to end by itself)."""
    result: dict = {}

    def attempt() -> None:
        try:
            result["client"] = client_type(options.address, timeout=options.connect_s,
                                           security=options.security(),
                                           set_as_default=False)
        except Exception as exc:  # noqa: BLE001 - handed to the caller below
            result["error"] = exc

    thread = threading.Thread(target=attempt, daemon=True, name="dask-connect")
    thread.start()
    thread.join(options.connect_s + 1.0)
    if "client" in result:
        return result["client"]
    error = result.get("error")
    why = f"{type(error).__name__}: {str(error).splitlines()[0][:120]}" if error else "no answer"
    raise InputError(f"--dask {options.address}: cannot connect to the scheduler within "
                     f"{options.connect_s:g} s (--dask-timeout) ({why}): expected a Dask "
                     "scheduler at that address") from None
