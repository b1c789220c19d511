"""``rehab-cosim console``: the therapist console's web server (Bokeh server on Tornado).

Pages: ``/`` the live section, ``/replay`` the finished results (``--replay DIR``, else the
console's own output directory). HTTP API (JSON; every refusal is a 400 with the reason and
changes nothing):

    GET  /api/status                      the state every page shows
    GET  /api/traces?since=N&every=K      the shown signals from sample N
    POST /api/start      {"patient": "R1", "controller": "hierarchical"|"constant"|"fixed",
                          "resistance": N (optional; required for fixed), "cycles": 1-15}
    POST /api/resistance {"value": N}     the therapist's resistance, from the next sample
    POST /api/pause, /api/resume, /api/stop
    GET  /api/replay/PATH                 a file under the replay directory (no way out of it)

BokehJS is served by the server itself from the installed bokeh package: nothing is fetched
from the internet. Binds to 127.0.0.1 unless told otherwise.

Every request, page or API, passes :class:`Guard`: on loopback the ``Host`` header must name
the console's own address (a page of another site that rebinds its name to 127.0.0.1 is
refused); bound beyond loopback, a token is required (printed in the URL, as Jupyter does;
kept in a same-site cookie after the first page). A state-changing request (POST) must come
from the console's own origin (``Origin``, when the browser sends one) with a JSON body
(``Content-Type: application/json``): a form or ``text/plain`` post from another page is
refused with 403 before it is read.
"""

from __future__ import annotations

import errno
import hmac
import json
import mimetypes
import secrets
import signal
import socket
import sys
from pathlib import Path

from bokeh.application import Application
from bokeh.application.handlers.function import FunctionHandler
from bokeh.server.auth_provider import AuthProvider
from bokeh.server.server import Server
from tornado.web import RequestHandler

from cosim.errors import UsageError

from .pages import live_page, replay_page
from .session import ConsoleError, Session

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)

__all__ = ["serve", "make_server", "resolve_under", "Guard"]

LOOPBACK = ("127.0.0.1", "localhost", "::1")
TOKEN_COOKIE = "rehab_console_token"


class Guard(AuthProvider):
    """Who may use the console: a request whose ``Host`` is the console's own address (on
    loopback) or that carries the token (beyond loopback); see the module's docstring."""

    def __init__(self, hosts: set[str] | None, token: str | None):
        self.hosts, self.token = hosts, token
        super().__init__()

    def refusal(self, handler: RequestHandler) -> str | None:
        """Why ``handler``'s request is refused, or None."""
        request = handler.request
        host = request.headers.get("Host", "").lower()
        if self.hosts is not None and host not in self.hosts:
            return f"refused: Host {host!r} is not this console's address"
        if self.token is not None:
            in_url = handler.get_argument("token", None)
            given = in_url or handler.get_cookie(TOKEN_COOKIE) or request.headers.get("X-Console-Token", "")
            if not hmac.compare_digest(given.encode(), self.token.encode()):
                return "refused: this console needs its token (open the URL it printed, with ?token=...)"
            if in_url and hasattr(handler, "set_cookie"):
                handler.set_cookie(TOKEN_COOKIE, self.token, httponly=True, samesite="Strict")
        if request.method not in ("GET", "HEAD", "OPTIONS"):
            origin = request.headers.get("Origin")
            if origin is not None and origin.lower() != f"{request.protocol}://{host}":
                return f"refused: a request from another site ({origin})"
            kind = request.headers.get("Content-Type", "").split(";")[0].strip().lower()
            if kind != "application/json":
                return f"refused: the body must be sent as application/json, not {kind or 'nothing'!r}"
        return None

    @property
    def get_user(self):
        return lambda handler: None if self.refusal(handler) else "therapist"

    @property
    def login_url(self) -> str:
        return "/refused"

    @property
    def login_handler(self):
        guard = self

        class Refused(RequestHandler):
            def get(self):
                self.set_status(403)
                self.finish(guard.refusal(self) or "refused")

        return Refused


def resolve_under(root: Path, relative: str) -> Path:
    """``relative`` inside ``root`` (ConsoleError for an absolute path, ``..`` or a link out)."""
    if not relative or relative.startswith(("/", "\\")) or ".." in Path(relative).parts or "\x00" in relative:
        raise ConsoleError(f"refused path {relative!r}: only files under the replay directory are served")
    path = (root / relative).resolve()
    if not path.is_relative_to(root.resolve()):
        raise ConsoleError(f"refused path {relative!r}: it leads out of the replay directory")
    if not path.is_file():
        raise ConsoleError(f"no file {relative!r} under the replay directory")
    return path


class _Api(RequestHandler):
    def initialize(self, session: Session, replay_root: Path, guard: Guard):
        self.session, self.replay_root, self.guard = session, replay_root, guard

    def prepare(self):
        refusal = self.guard.refusal(self)
        if refusal:
            self.set_status(403)
            self.set_header("Content-Type", "application/json")
            self.finish(json.dumps({"error": refusal}))

    def _reply(self, call):
        try:
            body = call()
        except ConsoleError as exc:
            self.set_status(400)
            body = {"error": str(exc)}
        if isinstance(body, Path):
            self.set_header("Content-Type", mimetypes.guess_type(body.name)[0] or "application/octet-stream")
            self.finish(body.read_bytes())
            return
        self.set_header("Content-Type", "application/json")
        self.finish(json.dumps(body, default=float))

    def _json(self) -> dict:
        try:
            data = json.loads(self.request.body or b"{}")
        except ValueError as exc:
            raise ConsoleError(f"the request body is not JSON: {exc}") from None
        except RecursionError:
            raise ConsoleError("the request body nests too deeply to be a request") from None
        if not isinstance(data, dict):
            raise ConsoleError("the request body must be a JSON object")
        return data

    def get(self, action: str):
        s = self.session
        if action == "status":
            return self._reply(s.status)
        if action == "traces":
            def traces():
                try:
                    since, every = int(self.get_argument("since", "0")), int(self.get_argument("every", "1"))
                except ValueError:
                    raise ConsoleError("since and every must be whole numbers") from None
                if since < 0 or every < 1:
                    raise ConsoleError("since must be >= 0 and every >= 1")
                return s.traces(since, every)
            return self._reply(traces)
        if action.startswith("replay/"):
            return self._reply(lambda: resolve_under(self.replay_root, action[len("replay/"):]))
        self._reply(lambda: _unknown(action))

    def post(self, action: str):
        s = self.session

        def call():
            data = self._json()
            if action == "start":
                unknown = set(data) - {"patient", "controller", "resistance", "cycles"}
                if unknown:
                    raise ConsoleError(f"unknown field(s) {sorted(unknown)}")
                if "patient" not in data or "controller" not in data:
                    raise ConsoleError("start needs patient and controller")
                return s.start(data["patient"], data["controller"], data.get("resistance"),
                               data.get("cycles", 15))
            if action == "resistance":
                if "value" not in data:
                    raise ConsoleError("resistance needs value (N)")
                return s.set_resistance(data["value"])
            if action in ("pause", "resume", "stop"):
                return getattr(s, action)()
            return _unknown(action)

        self._reply(call)


def _unknown(action: str):
    raise ConsoleError(f"unknown request {action!r}")


def free_port(host: str) -> int:
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as probe:
        probe.bind((host, 0))
        return probe.getsockname()[1]


def make_server(session: Session, host: str = "127.0.0.1", port: int = 0,
                replay_dir: Path | None = None) -> tuple[Server, str]:
    """The Bokeh server (not started) and its URL (with the token, beyond loopback)."""
    port = port or free_port(host)
    root = Path(replay_dir or session.out_dir)
    apps = {"/": Application(FunctionHandler(live_page(session))),
            "/replay": Application(FunctionHandler(replay_page(root)))}
    address = f"{'[' + host + ']' if ':' in host else host}:{port}"
    if host in LOOPBACK:
        origins = [address, f"localhost:{port}", f"127.0.0.1:{port}"]
        guard = Guard({o.lower() for o in origins} | {f"[::1]:{port}"}, None)
        origins = [o for o in origins if not o.startswith("[")]  # (Bokeh takes no IPv6 here)
    else:  # reached by names we cannot know: the token (a same-site cookie) guards the pages
        origins, guard = ["*"], Guard(None, secrets.token_urlsafe(24))
    server = Server(apps, address=host, port=port, allow_websocket_origin=origins, auth_provider=guard,
                    extra_patterns=[(r"/api/(.*)", _Api, {"session": session, "replay_root": root,
                                                          "guard": guard})])
    token = f"?token={guard.token}" if guard.token else ""
    return server, f"http://{address}/{token}"


def serve(host: str, port: int, out_dir: Path, replay_dir: Path | None, realtime: float) -> int:
    """Run until interrupted; stopping stops a running section (finished ones stay saved)."""
    if host not in LOOPBACK:
        print(f"warning: serving on {host}: anyone who can reach this address and has the URL's "
              "token can start and stop sections; the connection is not encrypted", file=sys.stderr)
    session = Session(out_dir, realtime)
    # The section's thread shares the interpreter with the pages: let it take the GIL back
    # within 1 ms of waking (default 5 ms), so that serving pages delays it less.
    sys.setswitchinterval(1e-3)
    try:
        server, url = make_server(session, host, port, replay_dir)
    except socket.gaierror as exc:
        raise UsageError(f"--host {host}: not an address of this machine ({exc.strerror})") from None
    except OSError as exc:
        if exc.errno == errno.EADDRINUSE:
            raise UsageError(f"port {port} on {host} is in use (another console?); choose another "
                             "with --port, or --port 0 for a free one") from None
        raise UsageError(f"cannot serve on {host}:{port}: {exc.strerror}") from None
    server.start()
    base, _, token = url.partition("?")
    replay = f"{base}replay" + (f"?{token}" if token else "")
    print(f"rehab-cosim console at {url} (replay: {replay}); Ctrl-C stops", flush=True)
    # Ctrl-C and SIGTERM stop the loop between its callbacks: raised as KeyboardInterrupt
    # inside one (a page's periodic update), the interrupt could be caught there and lost.
    loop = server.io_loop.asyncio_loop
    previous = {stop_signal: signal.getsignal(stop_signal) for stop_signal in STOP_SIGNALS}
    for stop_signal in STOP_SIGNALS:
        loop.add_signal_handler(stop_signal, server.io_loop.stop)
    try:
        server.io_loop.start()
    finally:
        for stop_signal, handler in previous.items():  # (remove_signal_handler leaves the default)
            loop.remove_signal_handler(stop_signal)
            signal.signal(stop_signal, handler)
        if session.state in ("preparing", "running", "paused"):
            session.stop()
        session.wait()
        server.stop()
    print(f"stopped; finished sections are in {out_dir}")
    return 0
