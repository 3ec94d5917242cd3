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


TLS_FILES = ("dask.ca", "dask.cert", "dask.key")  # the fields errors name (cli.FIELD_OPTIONS)


@dataclass(frozen=True)
class DaskOptions:
    """Where the cluster is and how to reach it (the ``--dask*`` options). Errors name the
    fields as ``dask.address``, ``dask.ca``, ... (the CLI shows the options)."""

    address: str  # "local", tcp://HOST:PORT or tls://HOST:PORT
    connect_s: float = 10.0  # connection, handshake included
    workers_s: float = 60.0  # until the first worker is there
    ca: str | None = None  # the cluster's CA (PEM)
    cert: str | None = None  # this client's certificate (PEM, may hold the key)
    key: str | None = None  # this client's key (PEM)
    insecure: bool = False  # plain tcp:// beyond this machine

    def check(self) -> None:
        """Refuse in one line, before any work, what cannot or should not be connected to."""
        scheme, _, rest = self.address.partition("://")
        if self.address != "local":
            host = _host(rest)
            if scheme not in SCHEMES or not rest or not host:
                raise self._error("expected local, tcp://HOST:PORT or tls://HOST:PORT (other "
                                  "schemes, ucx:// ..., are not supported)")
        if scheme != "tls" and (self.ca or self.cert or self.key):
            raise self._error("TLS files (dask.ca/dask.cert/dask.key) are for a tls:// "
                              "address only", TLS_FILES)
        if scheme == "tls":
            if not (self.ca and self.cert):
                raise self._error("a tls:// address needs dask.ca (the cluster's CA) and "
                                  "dask.cert (this client's certificate; dask.key if the key "
                                  "is a file of its own)", TLS_FILES)
            for name, path in zip(TLS_FILES, (self.ca, self.cert, self.key), strict=True):
                if path is not None and not Path(path).is_file():
                    raise InputError("no such file: expected a PEM file", field=name,
                                     value=path)
        elif scheme == "tcp" and not _loopback(host) and not self.insecure:
            raise self._error("plain tcp:// to another machine: expected tls:// with dask.ca "
                              "and dask.cert, or dask.insecure (anyone on the network could "
                              "then run code on this machine and the workers: Dask sends "
                              "pickles)", (*TLS_FILES, "dask.insecure"))
        for name, value in (("dask.connect_s", self.connect_s),
                            ("dask.workers_s", self.workers_s)):
            if not TIMEOUT_S.ok(value):
                raise InputError(f"expected {TIMEOUT_S.expected()}", field=name, value=value)

    def _error(self, message: str, mentions: tuple[str, ...] = ()) -> InputError:
        """An error about ``address`` (``dask.address = '...': message``)."""
        return InputError(message, field="dask.address", value=self.address,
                          mentions=mentions)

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
                raise options._error(f"no worker joined the scheduler within "
                                     f"{options.workers_s:g} s (dask.workers_s): expected a "
                                     "cluster with workers", ("dask.workers_s",)) from None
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
    raise options._error(f"cannot connect to the scheduler within {options.connect_s:g} s "
                         f"(dask.connect_s) ({why}): expected a Dask scheduler at that address",
                         ("dask.connect_s",)) from None
