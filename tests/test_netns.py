"""The multi-host path without Docker: every process in its own network namespace.

Each test builds its own little network as root:

* a hub namespace holding a Linux bridge ``br0`` (10.77.0.1/24);
* one namespace per host (an agent, or the coordinator), each joined to the hub
  by a veth pair: ``eth0`` (10.77.0.<10+i>/24) inside the host, ``vh<i>`` on
  the hub's bridge.  ``lo`` is up everywhere.

A host namespace has no route but its veth, so whatever the processes say goes
over the veth links and the hub, as between machines.  Namespaces are named
``astc-<pid>-<tag>-<host>`` (two test runs never collide) and deleted in
``finally`` with every process still in them (the links go with them).

The tests:

* docker/compose.yaml and docker/Dockerfile, statically: explicit tcp
  endpoints, agents 0..N-1 for the coordinator's --robots, every command
  parsed by the real CLI (and `docker compose config` where a CLI exists);
* the coordinator's own hub in the hub namespace and 4 agents in 4 namespaces:
  the plan is valid, complete and equal to the in-process plan;
* the topology of ``docker/compose.yaml`` itself: its services' commands, as
  written there, run in one namespace per service (``docker/router.py`` as the
  hub; service names resolve through ``/etc/netns/<ns>/hosts``);
* a link cut (``ip link set vh2 down`` for 3 s, then up) while the auction
  runs: with Zenoh's default lease the robot is kept and the plan is the
  fault-free one; with a 1 s lease it is dropped and its area auctioned again;
* an agent cut off until the run is over must still leave in bounded time
  (through a router it reconnects; with the coordinator's own hub gone it checks the
  coordinator's liveliness after a quiet spell and leaves);
* a link lost for good while the fleet covers (`--execute`, 1 s lease): the
  cut-off agent halts its robot, the others cover its cells;
* 10% packet loss on one agent's link, both ways (nftables, input hooks).

Skipped, saying why, when not root or when ``ip netns`` does not work;
the loss test also when ``nft`` is absent.
"""
from __future__ import annotations

import json
import math
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from cli import build_parser
from agents.mission import LINK_FLOOR_S
from coordinator.plan import RunConfig
from coordinator.planner import plan_in_process
from execution.check import check_files
from execution.timeline import read_timeline
from stc.checker import check_plan
from stc.maps import load_map, random_starts
from helpers import pid_alive

# Each test builds network namespaces and runs whole swarms through them (about
# a minute in all): CI runs them with `pytest -m slow`.
pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parent.parent
COMPOSE = ROOT / "docker" / "compose.yaml"
PY = sys.executable
NET = "10.77.0"           # inside our own namespaces only: no host route leads there
HUB_IP = f"{NET}.1"
PORT = 7447
ENDPOINT = f"tcp/{HUB_IP}:{PORT}"
RUN_LIMIT = 75.0          # no run here comes near this: it guards against hangs
PREFIX = f"astc-{os.getpid()}-"


# ------------------------------------------------------------------ the network

def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    res = subprocess.run(["ip", *args], capture_output=True, text=True, timeout=20)
    if check and res.returncode != 0:
        raise RuntimeError(f"ip {' '.join(args)}: {res.stderr.strip() or res.returncode}")
    return res


def _kill_namespace_processes(ns: str) -> None:
    res = _ip("netns", "pids", ns, check=False)
    for tok in res.stdout.split():
        try:
            os.kill(int(tok), signal.SIGKILL)
        except (ValueError, ProcessLookupError):
            pass


def _delete_namespace(ns: str) -> None:
    _kill_namespace_processes(ns)
    _ip("netns", "del", ns, check=False)
    shutil.rmtree(Path("/etc/netns") / ns, ignore_errors=True)


def _sweep_stale() -> None:
    """Namespaces left by an earlier test run that was killed (its pid is gone)."""
    names = {ln.split()[0] for ln in _ip("netns", "list", check=False).stdout.splitlines()
             if ln.strip()}
    etc = Path("/etc/netns")
    names |= {d.name for d in etc.iterdir()} if etc.is_dir() else set()
    for name in names:
        m = re.match(r"^astc-(\d+)-", name)
        if m and int(m.group(1)) != os.getpid() and not pid_alive(int(m.group(1))):
            _delete_namespace(name)


def _netns_unavailable() -> str | None:
    if sys.platform != "linux":
        return "network namespaces are Linux only"
    if os.geteuid() != 0:
        return "not root: creating network namespaces and veth links needs root"
    if shutil.which("ip") is None or shutil.which("ss") is None:
        return "iproute2 (`ip`, `ss`) is not installed"
    a, b = PREFIX + "probe-a", PREFIX + "probe-b"
    try:
        _ip("netns", "add", a)
        _ip("netns", "add", b)
        _ip("link", "add", "p0", "netns", a, "type", "veth", "peer", "name", "p1", "netns", b)
        _ip("-n", a, "link", "add", "br0", "type", "bridge")
        res = subprocess.run(["ip", "netns", "exec", a, PY, "-c", "pass"], capture_output=True,
                             text=True, timeout=30)
        if res.returncode != 0:
            return f"`ip netns exec` does not work here: {res.stderr.strip()[:300]}"
    except (RuntimeError, OSError, subprocess.TimeoutExpired) as e:
        return f"`ip netns` does not work here: {e}"
    finally:
        for ns in (a, b):
            _ip("netns", "del", ns, check=False)
    return None


@pytest.fixture(scope="module")
def netns_ok():
    why = _netns_unavailable()
    if why:
        pytest.skip(why)
    _sweep_stale()


class Net:
    """A hub namespace with a bridge, and hosts joined to it by veth links."""

    def __init__(self, tag: str, hosts: list[str]):
        self.hub = f"{PREFIX}{tag}-hub"
        self.hosts = list(hosts)
        self.ns = {h: f"{PREFIX}{tag}-{h}" for h in hosts}
        self.addr = {h: f"{NET}.{10 + i}" for i, h in enumerate(hosts)}
        self.link = {h: f"vh{i}" for i, h in enumerate(hosts)}  # the hub's end
        self.procs: list[subprocess.Popen] = []
        self._made: list[str] = []

    def up(self) -> "Net":
        hub = self.hub
        _ip("netns", "add", hub)
        self._made.append(hub)
        _ip("-n", hub, "link", "set", "lo", "up")
        _ip("-n", hub, "link", "add", "br0", "type", "bridge")  # STP off: ports forward at once
        _ip("-n", hub, "addr", "add", f"{HUB_IP}/24", "dev", "br0")
        _ip("-n", hub, "link", "set", "br0", "up")
        for h in self.hosts:
            ns, vh = self.ns[h], self.link[h]
            _ip("netns", "add", ns)
            self._made.append(ns)
            _ip("-n", ns, "link", "set", "lo", "up")
            _ip("link", "add", vh, "netns", hub, "type", "veth", "peer", "name", "eth0",
                "netns", ns)
            _ip("-n", hub, "link", "set", vh, "master", "br0")
            _ip("-n", hub, "link", "set", vh, "up")
            _ip("-n", ns, "addr", "add", f"{self.addr[h]}/24", "dev", "eth0")
            _ip("-n", ns, "link", "set", "eth0", "up")
        return self

    def namespaces(self) -> list[str]:
        return [self.hub] + [self.ns[h] for h in self.hosts]

    def hosts_file(self, names: dict[str, str]) -> None:
        """/etc/netns/<ns>/hosts, which `ip netns exec` mounts over /etc/hosts."""
        text = "127.0.0.1 localhost\n" + "".join(f"{ip} {name}\n" for name, ip in names.items())
        for ns in self.namespaces():
            d = Path("/etc/netns") / ns
            d.mkdir(parents=True, exist_ok=True)
            (d / "hosts").write_text(text)

    def ns_of(self, host: str) -> str:
        return self.hub if host == "hub" else self.ns[host]

    def start(self, host: str, argv: list[str], log: Path, env: dict | None = None
              ) -> subprocess.Popen:
        f = open(log, "wb")
        try:
            p = subprocess.Popen(["ip", "netns", "exec", self.ns_of(host), *argv], cwd=ROOT,
                                 stdin=subprocess.DEVNULL, stdout=f, stderr=subprocess.STDOUT,
                                 env={**os.environ, **(env or {})})
        finally:
            f.close()
        p.log = log  # type: ignore[attr-defined]
        self.procs.append(p)
        return p

    def set_link(self, host: str, up: bool) -> None:
        _ip("-n", self.hub, "link", "set", self.link[host], "up" if up else "down")

    def link_bytes(self, host: str) -> tuple[int, int]:
        """(rx, tx) bytes of the hub's end of a host's link."""
        res = _ip("-n", self.hub, "-s", "-j", "link", "show", self.link[host])
        st = json.loads(res.stdout)[0]["stats64"]
        return st["rx"]["bytes"], st["tx"]["bytes"]

    def established(self, port: int = PORT) -> int:
        """TCP connections established to the hub's port, seen in the hub namespace."""
        res = subprocess.run(["ip", "netns", "exec", self.hub, "ss", "-Htn", "state",
                              "established", f"( sport = :{port} )"],
                             capture_output=True, text=True, timeout=20)
        return len([ln for ln in res.stdout.splitlines() if ln.strip()])

    def leftovers(self) -> dict[str, str]:
        out = {}
        for ns in self.namespaces():
            pids = _ip("netns", "pids", ns, check=False).stdout.split()
            if pids:
                out[ns] = " ".join(pids)
        return out

    def down(self) -> None:
        for p in self.procs:
            if p.poll() is None:
                p.kill()
        for p in self.procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                pass
        for ns in reversed(self._made):
            _delete_namespace(ns)
        self._made.clear()


@pytest.fixture
def make_net(netns_ok):
    nets: list[Net] = []

    def make(tag: str, hosts: list[str]) -> Net:
        net = Net(tag, hosts)
        nets.append(net)
        return net.up()

    try:
        yield make
    finally:
        for net in nets:
            net.down()


def _agent_argv(run: str, robot: int, *extra: str, endpoint: str = ENDPOINT) -> list[str]:
    return [PY, "-m", "cli", "agent", "--connect", endpoint, "--run", run,
            "--robot", str(robot), *extra]


def _coordinator_argv(run: str, out: Path, map_args: list[str], *extra: str) -> list[str]:
    return [PY, "-m", "cli", "run", *map_args, "--no-spawn", "--run-id", run,
            "--listen", ENDPOINT, "--out", str(out), "--quiet", *extra]


def _tail(p: subprocess.Popen, n: int = 1500) -> str:
    try:
        return p.log.read_text(errors="replace")[-n:]  # type: ignore[attr-defined]
    except OSError:
        return "<no log>"


def _wait(p: subprocess.Popen, timeout: float, what: str) -> int:
    try:
        return p.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        pytest.fail(f"{what} did not end within {timeout:.0f} s; its output: {_tail(p)}")


def _reap(p: subprocess.Popen, timeout: float) -> bool:
    """True if the process ends by itself within ``timeout``; else it is killed."""
    try:
        p.wait(timeout=timeout)
        return True
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait()
        return False


def _finish(net: Net, coord: subprocess.Popen, agents: list[subprocess.Popen], out: Path,
            then=None) -> tuple[dict, list[int]]:
    """Wait for the run, check the coordinator's exit and the plan it wrote;
    return the plan and the agents' exit codes.  ``then()`` runs once the
    agents are gone (e.g. stops a router); nothing may be left behind after."""
    rc = _wait(coord, RUN_LIMIT, "the coordinator")
    assert rc == 0, f"coordinator exit {rc}: {_tail(coord)}"
    codes = [_wait(a, 20.0, f"agent {i}") for i, a in enumerate(agents)]
    if then is not None:
        then()
    for i, a in enumerate(agents):
        assert "Traceback" not in _tail(a, 100_000), f"agent {i}: {_tail(a)}"
    plan = json.loads((out / "plan.json").read_text())
    chk = check_plan(plan)
    assert chk.ok, chk.problems
    assert chk.metrics["coverage_rate"] == 1.0, chk.metrics
    assert plan["config"]["transport"] == "zenoh"
    deadline = time.monotonic() + 10.0
    while net.leftovers() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not net.leftovers(), f"processes left in the namespaces: {net.leftovers()}"
    return plan, codes


def _reference(map_spec: str, robots: int | None, improve: bool, seed: int = 0) -> list[dict]:
    """The in-process plan's robots for what `astc-swarm run` would plan."""
    gm = load_map(map_spec)
    starts = list(gm.default_starts) if robots is None else random_starts(gm, robots, seed)
    cfg = RunConfig(improve=improve, seed=None if robots is None else seed)
    return plan_in_process(gm, starts, cfg).plan["robots"]


def _assert_same_robots(got: list[dict], want: list[dict]) -> None:
    assert len(got) == len(want)
    for a, b in zip(got, want):  # robot by robot first, for a readable failure
        assert a["alive"] == b["alive"], a["id"]
        assert a["tree"] == b["tree"], f"robot {a['id']}: trees differ"
        assert a["path"] == b["path"], f"robot {a['id']}: paths differ"
    assert got == want


# ------------------------------------------- 1. the coordinator's hub, 4 hosts

def test_agents_in_their_own_namespaces_plan_like_in_process(make_net, tmp_path):
    """The coordinator's embedded hub in the hub namespace (tcp/10.77.0.1:7447),
    each of office's 4 default robots in its own namespace behind its veth."""
    n = 4
    net = make_net("hub", [f"a{i}" for i in range(n)])
    out, run = tmp_path / "out", "netns-office"
    coord = net.start("hub", _coordinator_argv(run, out, ["--map", "office"]), tmp_path / "coord.log")
    agents = [net.start(f"a{i}", _agent_argv(run, i), tmp_path / f"a{i}.log") for i in range(n)]
    seen = 0
    while coord.poll() is None and seen < n:
        seen = max(seen, net.established())
        time.sleep(0.05)
    plan, codes = _finish(net, coord, agents, out)
    assert codes == [0] * n, [_tail(a) for a in agents]
    assert seen == n, f"only {seen} of {n} agents were seen connected over their veth"
    for i in range(n):  # each agent's traffic went over its own link
        rx, tx = net.link_bytes(f"a{i}")
        assert rx > 2000 and tx > 2000, (i, rx, tx)
    _assert_same_robots(plan["robots"], _reference("office", None, improve=True))


# ------------------------------------ 2. docker/compose.yaml, one namespace per service

def _compose_services() -> dict:
    return yaml.safe_load(COMPOSE.read_text())["services"]


def _as_list(cmd) -> list[str]:
    return shlex.split(cmd) if isinstance(cmd, str) else [str(c) for c in cmd]


def _compose_argv(svc: dict, out: Path) -> list[str]:
    """A service's entrypoint + command, for this machine: `astc-swarm` is this
    checkout's CLI, the router script is docker/router.py, /out is `out`."""
    entry = _as_list(svc.get("entrypoint", ["astc-swarm"]))
    cmd = _as_list(svc.get("command", []))
    if entry == ["astc-swarm"]:
        head = [PY, "-m", "cli"]
    else:
        script = next(a for a in entry if a.endswith("router.py"))
        head = [PY, str(ROOT / "docker" / Path(script).name)]
    return head + [str(out) if a == "/out" else a for a in cmd]


TCP_ENDPOINT = re.compile(r"^tcp/(?P<host>[A-Za-z0-9_.-]+|\[[0-9a-fA-F:]+\]):(?P<port>\d+)$")


def _endpoints(argv: list[str]) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {"--connect": [], "--listen": []}
    for flag, value in zip(argv, argv[1:]):
        if flag in out:
            out[flag].append(value)
    return out


def _load_router_module():
    import importlib.util

    spec = importlib.util.spec_from_file_location("astc_docker_router", ROOT / "docker" / "router.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_compose_file_is_explicit_and_consistent():
    """docker/compose.yaml: a router, a coordinator and agents 0..N-1; every
    command parses with the real CLI, every endpoint is an explicit tcp one and
    every client connects to the router's port; no multicast, no Zenoh config
    file that could turn it back on."""
    services = _compose_services()
    assert "router" in services and "coordinator" in services, sorted(services)
    agents = {k: v for k, v in services.items() if k.startswith("agent")}
    assert set(services) == {"router", "coordinator", *agents}, sorted(services)
    blob = json.dumps(services)  # comments aside
    assert "multicast" not in blob and "zenoh-config" not in blob and "ZENOH" not in blob

    router_argv = _as_list(services["router"]["command"])
    entry = _as_list(services["router"]["entrypoint"])
    assert entry[0] == "python" and entry[1].endswith("/router.py"), entry
    router_args = _load_router_module().parse_args(router_argv)
    assert router_args.listen and all(TCP_ENDPOINT.match(e) for e in router_args.listen), \
        router_args.listen
    ports = {TCP_ENDPOINT.match(e)["port"] for e in router_args.listen}
    assert len(ports) == 1, ports
    port = ports.pop()
    assert any(str(p).endswith(f":{port}") for p in services["router"].get("ports", [])), \
        "the router's port is not published for agents on other machines"
    assert port in " ".join(services["router"]["healthcheck"]["test"])

    parser = build_parser()
    for name, svc in services.items():
        if name == "router":
            continue
        assert "entrypoint" not in svc, f"{name}: the image's entrypoint is astc-swarm"
        argv = _as_list(svc["command"])
        eps = _endpoints(argv)
        assert not eps["--listen"], f"{name}: a client does not listen"
        assert eps["--connect"] == [f"tcp/router:{port}"], f"{name}: {eps}"
        assert svc.get("depends_on", {}).get("router", {}).get("condition") == "service_healthy"
        assert svc.get("image") == services["router"].get("image")

    coord = parser.parse_args(_as_list(services["coordinator"]["command"]))
    assert coord.command == "run" and coord.no_spawn and not coord.in_process
    assert coord.robots is not None and coord.starts is None
    assert str(coord.out) == "/out"
    assert any(str(v).split(":")[1] == "/out" for v in services["coordinator"]["volumes"])
    ids = []
    for name, svc in agents.items():
        a = parser.parse_args(_as_list(svc["command"]))
        assert a.command == "agent" and a.run == coord.run_id, name
        assert name == f"agent{a.robot}", f"{name} runs robot {a.robot}"
        ids.append(a.robot)
    assert sorted(ids) == list(range(coord.robots)), \
        f"agent robot ids {sorted(ids)} vs the coordinator's --robots {coord.robots}"


def test_dockerfile_basics():
    text = (ROOT / "docker" / "Dockerfile").read_text()
    lines = [ln.strip() for ln in text.splitlines() if ln.strip() and not ln.startswith("#")]
    assert lines[0] == "FROM python:3.11-slim"
    users = [ln.split()[1] for ln in lines if ln.startswith("USER ")]
    assert users and users[-1] not in ("root", "0"), users
    assert 'ENTRYPOINT ["astc-swarm"]' in lines
    router_entry = _as_list(_compose_services()["router"]["entrypoint"])[1]
    assert any(ln.startswith("COPY docker/router.py ") and ln.endswith(router_entry)
               for ln in lines), f"the router script is not copied to {router_entry}"
    for pkg in ("stc", "agents", "protocol", "coordinator"):  # pyproject's packages
        assert any(ln.startswith(f"COPY {pkg} ") for ln in lines), pkg


def _compose_cli() -> list[str] | None:
    if shutil.which("docker"):
        res = subprocess.run(["docker", "compose", "version"], capture_output=True, timeout=30)
        if res.returncode == 0:
            return ["docker", "compose"]
    if shutil.which("docker-compose"):
        return ["docker-compose"]
    return None


def test_compose_config_validates():
    """`docker compose config` (or docker-compose 1.x) needs no engine."""
    cli = _compose_cli()
    if cli is None:
        pytest.skip("neither `docker compose` nor `docker-compose` is installed")
    res = subprocess.run([*cli, "-f", str(COMPOSE), "config", "-q"], capture_output=True,
                         text=True, timeout=60)
    assert res.returncode == 0, res.stderr


def test_compose_topology_runs_in_namespaces(make_net, tmp_path):
    """docker/compose.yaml's commands, verbatim but for paths: the router script
    in the hub namespace, the coordinator and each agent in a namespace of its
    own, reaching each other by service name (tcp/router:7447)."""
    services = _compose_services()
    hosts = [s for s in services if s != "router"]
    net = make_net("compose", hosts)
    names = {"router": HUB_IP, **{h: net.addr[h] for h in hosts}}
    net.hosts_file(names)
    out = tmp_path / "out"
    router = net.start("hub", _compose_argv(services["router"], out), tmp_path / "router.log")
    _wait_listening(net, router)
    coord = net.start("coordinator", _compose_argv(services["coordinator"], out),
                      tmp_path / "coord.log")
    agent_hosts = [h for h in hosts if h != "coordinator"]
    agents = [net.start(h, _compose_argv(services[h], out), tmp_path / f"{h}.log")
              for h in agent_hosts]
    plan, codes = _finish(net, coord, agents, out, then=lambda: _stop_router(router))
    assert codes == [0] * len(agents), [_tail(a) for a in agents]
    args = build_parser().parse_args(_as_list(services["coordinator"]["command"]))
    _assert_same_robots(plan["robots"], _reference(args.map, args.robots, improve=not args.paper,
                                                         seed=args.seed))


def _listening(net: Net) -> bool:
    res = subprocess.run(["ip", "netns", "exec", net.hub, "ss", "-Hltn", f"( sport = :{PORT} )"],
                         capture_output=True, text=True, timeout=20)
    return bool(res.stdout.strip())


def _wait_listening(net: Net, router: subprocess.Popen, timeout: float = 15.0) -> None:
    deadline = time.monotonic() + timeout
    while not _listening(net):
        assert router.poll() is None, f"the router exited: {_tail(router)}"
        assert time.monotonic() < deadline, f"the router does not listen on {PORT}: {_tail(router)}"
        time.sleep(0.05)


def _stop_router(router: subprocess.Popen) -> None:
    assert router.poll() is None, f"the router died: {_tail(router)}"
    router.send_signal(signal.SIGTERM)  # `ip netns exec` execs: this reaches the router itself
    assert _wait(router, 10.0, "the router after SIGTERM") == 0, _tail(router)


# ------------------------------------------------------ 3. a link cut mid-auction

CUT_MAP = ["--map", "random:100x100:0.1:mega:2", "--robots", "6", "--paper"]
CUT_ROBOTS = 6
CUT_ROBOT = 2
CUT_AFTER_S = 1.0   # after every agent is connected (the auction runs ~4 s uncut here)
CUT_FOR_S = 3.0
AUCTION_MSGS = {"Announce", "Bid", "Turn", "Batch"}


def _traces(prefix: Path, n: int) -> dict[int, list]:
    """What each agent received, with its (system-wide monotonic) time: the
    developer's switch ASTC_TRACE in protocol/zenoh_bus.py."""
    out = {}
    for i in range(n):
        f = Path(f"{prefix}.{i}")
        if f.exists():
            out[i] = [e for e in json.loads(f.read_text()) if e[1] == "recv"]
    return out


def _auction_msgs_between(trace: list, t0: float, t1: float) -> int:
    return sum(1 for e in trace if t0 <= e[0] <= t1 and e[2] in AUCTION_MSGS)


def _wait_connected(net: Net, coord: subprocess.Popen, n: int, timeout: float = 45.0) -> None:
    deadline = time.monotonic() + timeout
    while net.established() < n:
        assert coord.poll() is None, f"the coordinator ended early: {_tail(coord)}"
        assert time.monotonic() < deadline, f"the agents did not all connect: {_tail(coord)}"
        time.sleep(0.02)


def _start_run(net: Net, hub: str, run: str, out: Path, map_args: list[str], logs: Path
               ) -> tuple[subprocess.Popen | None, subprocess.Popen]:
    """The coordinator in the hub namespace, with its own hub ("embedded") or
    connected to docker/router.py there ("router").  Returns (router, coordinator)."""
    argv = _coordinator_argv(run, out, map_args)
    router = None
    if hub == "router":
        router = net.start("hub", [PY, str(ROOT / "docker" / "router.py"), "--listen", ENDPOINT],
                           logs / "router.log")
        _wait_listening(net, router)
        argv[argv.index("--listen")] = "--connect"
    return router, net.start("hub", argv, logs / "coord.log")


@pytest.mark.parametrize("lease_ms, hub, expect", [(None, "embedded", "kept"),
                                                   (1000, "router", "dropped")],
                         ids=["default-lease-kept", "1s-lease-dropped"])
def test_link_cut_mid_auction_still_completes(make_net, tmp_path, lease_ms, hub, expect):
    """`ip link set vh2 down` in the hub namespace for 3 s while the auction
    runs, then up.  With Zenoh's default lease (10 s) the session outlives the
    cut: the auction waits, resumes and the plan is exactly the fault-free one.
    With a 1 s lease the session drops: robot 2 is declared dead, its area is
    auctioned among the others, the plan is still complete, and robot 2's
    agent, back on the router, learns it was dropped and leaves.  (The
    coordinator's own hub there too: see test_agent_cut_off_when_the_run_ends_exits.)"""
    n = CUT_ROBOTS
    net = make_net(f"cut{lease_ms or 0}", [f"a{i}" for i in range(n)])
    out, run, trace = tmp_path / "out", f"netns-cut-{lease_ms or 0}", tmp_path / "trace"
    lease = ["--lease-ms", str(lease_ms)] if lease_ms else []
    router, coord = _start_run(net, hub, run, out, CUT_MAP, tmp_path)
    agents = [net.start(f"a{i}", _agent_argv(run, i, *lease), tmp_path / f"a{i}.log",
                        env={"ASTC_TRACE": str(trace)}) for i in range(n)]
    victim = f"a{CUT_ROBOT}"
    _wait_connected(net, coord, n + (router is not None))
    time.sleep(CUT_AFTER_S)
    assert coord.poll() is None, f"the run ended before the cut: {_tail(coord)}"
    t_cut = time.monotonic()
    net.set_link(victim, False)
    try:
        time.sleep(CUT_FOR_S)
    finally:
        net.set_link(victim, True)
    t_heal = time.monotonic()
    plan, codes = _finish(net, coord, agents, out,
                          then=None if router is None else lambda: _stop_router(router))
    assert codes == [0] * n, (codes, [_tail(a) for a in agents])
    robots = plan["robots"]
    survivors = [i for i in range(n) if i != CUT_ROBOT]
    assert all(robots[i]["alive"] for i in survivors), [r["alive"] for r in robots]
    kept = robots[CUT_ROBOT]["alive"]
    traces = _traces(trace, n)
    assert sorted(traces) == list(range(n)), \
        f"ASTC_TRACE files missing (the switch in protocol/zenoh_bus.py?): {sorted(traces)}"
    assert all(_auction_msgs_between(traces[i], 0.0, t_cut) > 0 for i in range(n)), \
        "the auction had not begun when the link was cut"
    if expect == "kept":
        assert kept, "robot 2 was dropped although the cut was shorter than the lease"
        # the auction was still on when the link came back, and went on with robot 2
        assert _auction_msgs_between(traces[CUT_ROBOT], t_heal, float("inf")) > 0, \
            "no auction message reached robot 2 after the link came back"
        _assert_same_robots(robots, _reference(CUT_MAP[1], n, improve=False))
    else:
        assert not kept, "robot 2 was kept although the cut outlasted its 1 s lease"
        assert robots[CUT_ROBOT]["path"] == [] and robots[CUT_ROBOT]["tree"] == []
        # the others auctioned on without it while its link was down
        others = sum(_auction_msgs_between(traces[i], t_cut + 1.0, t_heal) for i in survivors)
        assert others > 0, "no auction ran while robot 2 was cut off"


class AgentLingered(Exception):
    """An agent process outlived its run by more than the bound."""


LINGER_BOUND_S = 6.0   # the agent leaves ~0.5-1.5 s after the link is back, through a router


@pytest.mark.parametrize("hub", ["router", "embedded"])
def test_agent_cut_off_when_the_run_ends_exits(make_net, tmp_path, hub):
    """Robot 2's link goes down mid-auction and stays down until the run is
    over (1 s lease: it is dropped, the others finish without it).  Once the
    link is back, its agent must leave within a bounded time.  The hub is
    docker/router.py (the coordinator connects to it) or the coordinator's own."""
    n = CUT_ROBOTS
    net = make_net(f"linger-{hub}", [f"a{i}" for i in range(n)])
    out, run = tmp_path / "out", f"netns-linger-{hub}"
    router, coord = _start_run(net, hub, run, out, CUT_MAP, tmp_path)
    agents = [net.start(f"a{i}", _agent_argv(run, i, "--lease-ms", "1000"),
                        tmp_path / f"a{i}.log") for i in range(n)]
    victim = f"a{CUT_ROBOT}"
    _wait_connected(net, coord, n + (router is not None))
    time.sleep(CUT_AFTER_S)
    assert coord.poll() is None, f"the run ended before the cut: {_tail(coord)}"
    net.set_link(victim, False)
    try:
        _wait(coord, RUN_LIMIT, "the coordinator")
    finally:
        net.set_link(victim, True)
    t_end = time.monotonic()
    lingered = not _reap(agents[CUT_ROBOT], LINGER_BOUND_S)
    plan, codes = _finish(net, coord, agents, out,
                          then=None if router is None else lambda: _stop_router(router))
    assert plan["robots"][CUT_ROBOT]["alive"] is False
    assert all(codes[i] == 0 for i in range(n) if i != CUT_ROBOT), codes
    if lingered:
        raise AgentLingered(f"robot {CUT_ROBOT}'s agent was still running "
                            f"{time.monotonic() - t_end:.0f} s after the run ended; "
                            f"its output: {_tail(agents[CUT_ROBOT])}")


# ------------------------------------------ 3b. a link lost for good while the fleet covers

LOST_MAP = ["--map", "office"]      # its 4 default starts
LOST_ROBOTS = 4
LOST_ROBOT = 1
LOST_SPEED = 40.0                   # cells/s: the mission lasts some 8 s


def test_a_link_lost_while_covering_halts_that_robot_and_the_others_cover_its_cells(
        make_net, tmp_path):
    """`--execute`, agents with a 1 s lease; robot 1's link goes down for
    good mid-mission.  Its agent hears no ack for its link timeout (0.9 s
    here: within the lease) and halts its robot where it is (it must not drive on unheard into the cells the
    others are about to be given); the coordinator takes it for lost at the
    lease and hands its work over; the timeline covers every cell it can,
    with no two robots in one cell; everything ends."""
    n = LOST_ROBOTS
    net = make_net("lost", [f"a{i}" for i in range(n)])
    out, run = tmp_path / "out", "netns-lost-link"
    coord = net.start("hub", _coordinator_argv(run, out, LOST_MAP, "--execute", "--speed",
                                               str(LOST_SPEED)), tmp_path / "coord.log")
    agents = [net.start(f"a{i}", _agent_argv(run, i, "--lease-ms", "1000"),
                        tmp_path / f"a{i}.log") for i in range(n)]
    _wait_connected(net, coord, n)
    timeline = out / "timeline.csv"
    deadline = time.monotonic() + RUN_LIMIT
    while not (timeline.exists() and timeline.read_text().count("\n") > n + 40 * n):
        assert coord.poll() is None, f"the run ended before the cut: {_tail(coord)}"
        assert time.monotonic() < deadline, f"the mission did not start: {_tail(coord)}"
        time.sleep(0.02)
    net.set_link(f"a{LOST_ROBOT}", False)
    try:
        rc = _wait(coord, RUN_LIMIT, "the coordinator")
    finally:
        net.set_link(f"a{LOST_ROBOT}", True)
    assert rc == 0, f"coordinator exit {rc}: {_tail(coord)}"
    codes = [_wait(a, 20.0, f"agent {i}") for i, a in enumerate(agents)]
    assert all(codes[i] == 0 for i in range(n) if i != LOST_ROBOT), codes
    chk = check_files(out / "timeline.csv", out / "plan.json", out / "failures.csv",
                      tolerance=0.002, grace=1.0)
    assert chk.ok, chk.problems
    ex = json.loads((out / "plan.json").read_text())["execution"]
    assert [f["robot"] for f in ex["failures"]] == [LOST_ROBOT], ex["failures"]
    assert ex["alive"] == [r != LOST_ROBOT for r in range(n)]
    assert ex["covered"] + ex["cut_off"] == ex["reachable"]
    # The cut-off agent halted its robot once its steps went unanswered for
    # its link timeout (0.9 s here): at most about that long past the last
    # step the coordinator heard of (LINK_FLOOR_S + 0.5 s is a loose bound).
    log = _tail(agents[LOST_ROBOT], 100_000)
    m = re.search(r"the link is lost; robot halted at step (\d+), cell \[(\d+), (\d+)\]", log)
    assert m, f"robot {LOST_ROBOT}'s agent did not halt its robot: {log[-1500:]}"
    heard = ex["steps"][LOST_ROBOT]
    assert heard <= int(m.group(1)) <= heard + math.ceil((LINK_FLOOR_S + 0.5) * LOST_SPEED), \
        (heard, m.group(1))
    # ... in a cell the hand-over kept everyone out of: where it was last
    # heard of, or one its failure blocks (it may have driven on unheard)
    halted = [int(m.group(2)), int(m.group(3))]
    last = [r for r in read_timeline(out / "timeline.csv") if r.robot == LOST_ROBOT][-1]
    assert halted in [[last.row, last.col], *ex["failures"][0]["may_be_in"]], \
        (halted, [last.row, last.col], ex["failures"][0])
    deadline = time.monotonic() + 10.0
    while net.leftovers() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not net.leftovers(), f"processes left in the namespaces: {net.leftovers()}"


# ------------------------------------------ 4. 10% packet loss on one agent's link

LOSS_PERCENT = 10
LOSS_ROBOT = 0


def _nft(ns: str, ruleset: str) -> None:
    subprocess.run(["ip", "netns", "exec", ns, "nft", "-f", "-"], input=ruleset, text=True,
                   capture_output=True, check=True, timeout=20)


def _nft_dropped(ns: str) -> int:
    """Packets counted by the drop rules of our table in a namespace."""
    res = subprocess.run(["ip", "netns", "exec", ns, "nft", "-j", "list", "table", "inet", "astc"],
                         capture_output=True, text=True, check=True, timeout=20)
    return sum(expr["counter"]["packets"]
               for item in json.loads(res.stdout)["nftables"] if "rule" in item
               for expr in item["rule"]["expr"] if "counter" in expr)


def _loss_rules(match: str) -> str:
    return ("table inet astc {\n"
            "  chain input {\n"
            "    type filter hook input priority 0; policy accept;\n"
            f"    {match} numgen random mod 100 < {LOSS_PERCENT} counter drop\n"
            "  }\n"
            "}\n")


@pytest.mark.skipif(shutil.which("nft") is None, reason="nftables' `nft` is not installed "
                    "(apt-get install -y nftables)")
def test_ten_percent_loss_on_one_link_still_completes(make_net, tmp_path):
    """nftables drops 10% of the packets on one agent's link, each way, on the
    input hooks (its own namespace for what comes in, the hub's for what it
    sends).  TCP resends; the run completes with the fault-free plan."""
    n = 2
    net = make_net("loss", [f"a{i}" for i in range(n)])
    victim = f"a{LOSS_ROBOT}"
    _nft(net.ns[victim], _loss_rules('iifname "eth0"'))
    _nft(net.hub, _loss_rules(f"ip saddr {net.addr[victim]}"))
    out, run = tmp_path / "out", "netns-loss"
    coord = net.start("hub", _coordinator_argv(run, out, ["--map", "living-room"]),
                      tmp_path / "coord.log")
    agents = [net.start(f"a{i}", _agent_argv(run, i), tmp_path / f"a{i}.log") for i in range(n)]
    dropped = {}
    plan, codes = _finish(net, coord, agents, out,
                          then=lambda: dropped.update(agent=_nft_dropped(net.ns[victim]),
                                                      hub=_nft_dropped(net.hub)))
    assert dropped["agent"] > 0 and dropped["hub"] > 0, f"nothing was dropped: {dropped}"
    assert codes == [0] * n, [_tail(a) for a in agents]
    _assert_same_robots(plan["robots"], _reference("living-room", None, improve=True))
