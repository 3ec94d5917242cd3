"""Who may use the station page: Host and Origin checks and the per-session token.

Three checks on every HTTP request and WebSocket (docs/reliability.md, "Station and virtual
vehicle"):

* ``Host`` must name this server: ``localhost``, an IP literal (a DNS-rebinding attack needs a
  name it controls) or the host given to ``--http``; any port. A foreign name is refused.
* ``Origin``, when the browser sends one (always for a WebSocket and for cross-site requests),
  must be this page's own origin (``http://`` + the request's Host). Another web page the user
  visits therefore can neither open the WebSocket nor read ``/api``.
* The token: a random secret made per session (or ``--token-file``, ``$GEOAUV_STATION_TOKEN``
  or ``--token``), carried by the printed URL (``?token=...``, as Jupyter does); the page
  passes it to the WebSocket. The page lives under a path of its own, ``/<session path>/``
  (``session_path``: derived from the token, revealing nothing of it), and the first visit with
  the token sets a same-site, HTTP-only cookie bound to that path, so that a reload works and
  no other server on 127.0.0.1 gets it (a browser sends cookies to every port of a host, but
  only to the paths they are bound to). The page's own static files (script, style) are
  served without the token, so the page loads in every mode.
"""

from __future__ import annotations

import hashlib
import ipaddress
import secrets

from aiohttp import web

COOKIE = "geoauv_token"
LOCAL_NAMES = ("localhost", "127.0.0.1", "::1")


def new_token() -> str:
    """A fresh per-session token (128 bits, URL-safe)."""
    return secrets.token_urlsafe(16)


def session_path(token: str) -> str:
    """The page's own path, ``/s-<16 hex>/``: a hash of the token (one-way: it tells nothing
    of the token), so that the cookie bound to it reaches this station only."""
    return f"/s-{hashlib.sha256(b'geoauv station path:' + token.encode()).hexdigest()[:16]}/"


def _hostname(host_header: str) -> str:
    """``example:80`` -> ``example``; ``[::1]:80`` -> ``::1``."""
    if host_header.startswith("["):
        return host_header[1:].partition("]")[0]
    return host_header.rpartition(":")[0] if host_header.count(":") == 1 else host_header


def host_allowed(host_header: str | None, served: str) -> bool:
    """A ``Host`` header naming this server (``served``: the --http host)."""
    if not host_header:
        return False
    name = _hostname(host_header).lower()
    if name in LOCAL_NAMES or name == served.lower():
        return True
    try:
        ipaddress.ip_address(name)
    except ValueError:
        return False
    return True


def origin_allowed(origin: str | None, host_header: str | None) -> bool:
    """No Origin (not a browser's cross-site request), or this page's own origin."""
    if origin is None:
        return True
    return origin in (f"http://{host_header}", f"https://{host_header}")


def token_given(request: web.Request, token: str) -> bool:
    """The token in ``?token=`` or in the cookie the first visit set."""
    given = request.query.get("token") or request.cookies.get(COOKIE, "")
    return secrets.compare_digest(given.encode(), token.encode())


def refusal(request: web.Request, token: str, served: str) -> str | None:
    """Why ``request`` is refused, or None when it may proceed."""
    host = request.headers.get("Host")
    if not host_allowed(host, served):
        return f"foreign Host {host!r}"
    origin = request.headers.get("Origin")
    if not origin_allowed(origin, host):
        return f"foreign Origin {origin!r}"
    if request.path.startswith(("/static/", session_path(token) + "static/")):
        return None
    if not token_given(request, token):
        return "missing or wrong token"
    return None
