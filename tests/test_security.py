"""Security: no eval/exec/pickle in the package, offline operation, viewer bound to 127.0.0.1.

* The package source is checked token by token and by its syntax tree: no ``eval``/``exec``, no
  pickle-family modules, no ``allow_pickle=True``, every ``np.load`` passes ``allow_pickle=False``,
  and no ``shell=True`` subprocess.
* Importing the package and running a plan work with every non-loopback connection refused (in
  this process, and in a fresh interpreter where the guard is installed before the import).
* The MeshCat server started by :mod:`lfdpso_pin.viz` listens on 127.0.0.1 only (its web and ZeroMQ
  sockets, read from /proc).
"""

from __future__ import annotations

import ast
import io
import os
import re
import socket
import subprocess
import sys
import tokenize
from pathlib import Path
from urllib.parse import urlparse

import pytest

import lfdpso_pin

PACKAGE = Path(lfdpso_pin.__file__).resolve().parent
SOURCES = sorted(PACKAGE.rglob("*.py"))  # every subpackage too
BANNED_MODULES = {"pickle", "cPickle", "_pickle", "cloudpickle", "dill", "marshal", "shelve", "joblib"}
BANNED_CALLS = {"eval", "exec", "__import__"}


def test_sources_found():
    names = {p.relative_to(PACKAGE).as_posix() for p in SOURCES}
    assert {"planning/planner.py", "learning/generalization.py", "errors.py", "world/collision.py"} <= names


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: p.relative_to(PACKAGE).as_posix())
def test_no_eval_exec_or_pickle_in_code(path):
    text = path.read_text()
    # Code tokens only: the docstrings may say "no pickle".
    tokens = list(tokenize.generate_tokens(io.StringIO(text).readline))
    # A method of that name (toppra's path interface has .eval) is not the builtin: skip "def eval" and "x.eval".
    names = [
        tok
        for k, tok in enumerate(tokens)
        if tok.type == tokenize.NAME and not (k and tokens[k - 1].string in ("def", "."))
    ]
    bad = [(t.start[0], t.string) for t in names if t.string in BANNED_MODULES | BANNED_CALLS]
    assert not bad, f"{path.name}: {bad}"
    for pattern in (r"(?<![\w.])eval\(", r"(?<![\w.])exec\(", r"allow_pickle\s*=\s*True"):
        assert not re.search(pattern, text.replace("def eval(", "def _(")), f"{path.name} matches {pattern!r}"


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: p.relative_to(PACKAGE).as_posix())
def test_syntax_tree_has_no_unsafe_calls(path):
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            assert not {a.name.split(".")[0] for a in node.names} & BANNED_MODULES, (path.name, node.lineno)
        elif isinstance(node, ast.ImportFrom):
            assert (node.module or "").split(".")[0] not in BANNED_MODULES, (path.name, node.lineno)
        elif isinstance(node, ast.Call):
            func = node.func
            if isinstance(func, ast.Name):
                assert func.id not in BANNED_CALLS, (path.name, node.lineno)
            kw = {k.arg: k.value for k in node.keywords}
            if "shell" in kw:
                assert isinstance(kw["shell"], ast.Constant) and kw["shell"].value is False, (path.name, node.lineno)
            if "allow_pickle" in kw:
                assert isinstance(kw["allow_pickle"], ast.Constant) and kw["allow_pickle"].value is False
            # np.load / numpy.load must say allow_pickle=False explicitly.
            if (
                isinstance(func, ast.Attribute)
                and func.attr == "load"
                and isinstance(func.value, ast.Name)
                and func.value.id in ("np", "numpy")
            ):
                assert "allow_pickle" in kw, f"{path.name}:{node.lineno}: np.load without allow_pickle=False"


# ------------------------------------------------------------------------------------ offline
_LOOPBACK = {"127.0.0.1", "localhost", "::1", "0:0:0:0:0:0:0:1"}


def _is_loopback(address) -> bool:
    if isinstance(address, (str, bytes)):  # AF_UNIX path
        return True
    host = address[0] if isinstance(address, tuple) and address else address
    return str(host) in _LOOPBACK or str(host).startswith("127.")


GUARD = """
import socket
attempts = []
_connect, _connect_ex, _sendto, _getaddrinfo = (socket.socket.connect, socket.socket.connect_ex,
                                                socket.socket.sendto, socket.getaddrinfo)
LOOPBACK = {"127.0.0.1", "localhost", "::1", "0:0:0:0:0:0:0:1"}
def _local(address):
    if isinstance(address, (str, bytes)):
        return True
    host = address[0] if isinstance(address, tuple) and address else address
    return str(host) in LOOPBACK or str(host).startswith("127.")
def _refuse(what, address):
    attempts.append((what, address))
    raise OSError(f"network access refused in tests: {what} {address!r}")
def connect(self, address):
    return _connect(self, address) if _local(address) else _refuse("connect", address)
def connect_ex(self, address):
    return _connect_ex(self, address) if _local(address) else _refuse("connect_ex", address)
def sendto(self, data, *args):
    address = args[-1]
    return _sendto(self, data, *args) if _local(address) else _refuse("sendto", address)
def getaddrinfo(host, *args, **kwargs):
    return _getaddrinfo(host, *args, **kwargs) if host is None or _local((host,)) else _refuse("getaddrinfo", host)
socket.socket.connect, socket.socket.connect_ex, socket.socket.sendto = connect, connect_ex, sendto
socket.getaddrinfo = getaddrinfo
"""


def _run_guarded(code: str, tmp_path) -> subprocess.CompletedProcess:
    """Run ``code`` in a fresh interpreter with :data:`GUARD` installed first."""
    # The source tree under test comes first on the path, whatever is installed.
    path = os.pathsep.join(p for p in (str(PACKAGE.parent), os.environ.get("PYTHONPATH")) if p)
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", PYTHONPATH=path)
    return subprocess.run(
        [sys.executable, "-c", GUARD + code], capture_output=True, text=True, timeout=300, env=env, cwd=tmp_path
    )


def test_guard_refuses_the_network_and_allows_loopback(tmp_path):
    # The guard must be able to fail the offline tests: it refuses a public address and a DNS
    # lookup, and lets a loopback connection through.
    r = _run_guarded(
        """
s = socket.socket()
for call in (lambda: s.connect(("93.184.216.34", 80)), lambda: socket.getaddrinfo("example.org", 80)):
    try:
        call()
        print("not refused")
    except OSError as exc:
        print("refused" if "network access refused" in str(exc) else f"other: {exc}")
srv = socket.socket()
srv.bind(("127.0.0.1", 0))
srv.listen(1)
c = socket.socket()
c.connect(srv.getsockname())
print("loopback ok", [a[0] for a in attempts])
""",
        tmp_path,
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.split("\n")[:3] == ["refused", "refused", "loopback ok ['connect', 'getaddrinfo']"], r.stdout


def test_plan_runs_with_network_refused(monkeypatch):
    attempts = []
    real_connect, real_connect_ex, real_getaddrinfo = (
        socket.socket.connect,
        socket.socket.connect_ex,
        socket.getaddrinfo,
    )

    def refuse(what, address):
        attempts.append((what, address))
        raise OSError(f"network access refused in tests: {what} {address!r}")

    monkeypatch.setattr(
        socket.socket, "connect", lambda self, a: real_connect(self, a) if _is_loopback(a) else refuse("connect", a)
    )
    monkeypatch.setattr(
        socket.socket,
        "connect_ex",
        lambda self, a: real_connect_ex(self, a) if _is_loopback(a) else refuse("connect_ex", a),
    )
    monkeypatch.setattr(
        socket,
        "getaddrinfo",
        lambda host, *a, **k: (
            real_getaddrinfo(host, *a, **k) if host is None or _is_loopback((host,)) else refuse("getaddrinfo", host)
        ),
    )
    from lfdpso_pin import MPG, LfdPsoPlanner, load_robot, make_demonstrations

    robot = load_robot("paper-arm")
    demos = make_demonstrations(robot)
    mpg = MPG().fit(demos.queries, demos)
    plan = LfdPsoPlanner(robot, mpg, [[0.15, -0.01, -0.05, 0.04]], particles=5, iterations=2).plan([0.12, -0.04, 0.04])
    assert plan.q.shape == (50, 3)
    assert attempts == []


def test_fresh_import_and_plan_offline(tmp_path):
    out = repr(str(tmp_path / "plan.npz"))
    r = _run_guarded(
        f"""
import lfdpso_pin
from lfdpso_pin import MPG, LfdPsoPlanner, Plan, load_robot, make_demonstrations
robot = load_robot("paper-arm")
demos = make_demonstrations(robot)
mpg = MPG().fit(demos.queries, demos)
plan = LfdPsoPlanner(robot, mpg, [[0.15, -0.01, -0.05, 0.04]], particles=5, iterations=2).plan([0.12, -0.04, 0.04])
plan.save({out})
Plan.load({out})
print("attempts", attempts)
""",
        tmp_path,
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == "attempts []", r.stdout


# ------------------------------------------------------------------------------------ viewer
def _listening_addresses(pid: int) -> list[tuple[str, int]]:
    """Local (address, port) of every listening TCP socket the process holds, from /proc."""
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            target = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[len("socket:[") : -1])
    out = []
    for family, table in ((socket.AF_INET, "tcp"), (socket.AF_INET6, "tcp6")):
        path = Path(f"/proc/{pid}/net/{table}")
        if not path.exists():
            continue
        for line in path.read_text().splitlines()[1:]:
            fields = line.split()
            if fields[9] not in inodes or fields[3] != "0A":  # 0A = LISTEN
                continue
            hex_addr, hex_port = fields[1].split(":")
            raw = bytes.fromhex(hex_addr)
            # /proc prints each 32-bit word in host (little-endian) order.
            raw = b"".join(raw[i : i + 4][::-1] for i in range(0, len(raw), 4))
            out.append((socket.inet_ntop(family, raw), int(hex_port, 16)))
    return out


def test_proc_parser_on_a_known_socket():
    # The parser itself, on a socket of this process bound to a known address.
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(1)
    try:
        assert ("127.0.0.1", s.getsockname()[1]) in _listening_addresses(os.getpid())
    finally:
        s.close()


@pytest.mark.skipif(not Path("/proc/self/net/tcp").exists(), reason="needs Linux /proc")
def test_meshcat_server_listens_on_loopback_only():
    pytest.importorskip("meshcat")
    try:
        from lfdpso_pin.viz import PlanViewer
    except ImportError as exc:  # viz.py is optional at run time
        pytest.skip(f"lfdpso_pin.viz not importable: {exc}")
    if not hasattr(PlanViewer, "server_pid"):
        pytest.skip("PlanViewer has no server_pid")
    from lfdpso_pin import MPG, LfdPsoPlanner, load_robot, make_demonstrations

    robot = load_robot("paper-arm")
    demos = make_demonstrations(robot)
    mpg = MPG().fit(demos.queries, demos)
    plan = LfdPsoPlanner(robot, mpg, [[0.15, -0.01, -0.05, 0.04]], particles=4, iterations=1).plan([0.12, -0.04, 0.04])
    viewer = PlanViewer(plan, robot)
    try:
        listening = _listening_addresses(viewer.server_pid)
        url = urlparse(viewer.url)
    finally:
        viewer.close()
    assert url.hostname == "127.0.0.1"
    assert len(listening) >= 2, listening  # the web server and the ZeroMQ socket
    assert all(addr == "127.0.0.1" for addr, _ in listening), listening
    assert url.port in {port for _, port in listening}
