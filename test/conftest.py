"""Session-wide ROS 2 isolation, a fixture that runs nodes as real processes, three in-process fixtures
(``aeroelastic`` to JSON, ``aeroelastic`` refusing in one line, counting the instances a class builds), and the
order in which ``make test`` deals the test files to its workers.

Isolation is set up here, at import time, because pytest imports this file
before any test module, so before anything imports rclpy (the RMW reads the
environment when the first context is created):

* ``ROS_DOMAIN_ID``: a fresh id in 1..101 per test session. Several
  developers may run the tests at the same time on one machine, so the id is
  reserved with an exclusive lock file (``/tmp/aeroelastic_ros_domain_<id>.lock``)
  held for the whole session: two concurrent sessions never share a domain.
* ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and no static peers: nothing
  leaves the machine and nothing from the network gets in.

Every process started with :func:`ros_process` inherits that environment.
"""

from __future__ import annotations

import fcntl
import json
import os
import random
import signal
import subprocess
import sys
from pathlib import Path
from typing import IO, Callable, Iterator

import pytest

REPO = Path(__file__).resolve().parent.parent
TEST_DIR = Path(__file__).resolve().parent
VENV_BIN = REPO / ".venv" / "bin"


def _reserve_domain() -> tuple[int, IO[str] | None]:
    """Pick a random free domain id in 1..101 and hold its lock file (None if locking fails)."""
    ids = list(range(1, 102))
    random.SystemRandom().shuffle(ids)
    for domain in ids:
        path = Path(f"/tmp/aeroelastic_ros_domain_{domain}.lock")
        try:
            handle = open(path, "a")
        except OSError:
            continue
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        return domain, handle
    return random.SystemRandom().randint(1, 101), None


# Held (open and locked) until the session's interpreter exits.
ROS_DOMAIN_ID, _DOMAIN_LOCK = _reserve_domain()
os.environ["ROS_DOMAIN_ID"] = str(ROS_DOMAIN_ID)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_STATIC_PEERS", None)
os.environ.pop("ROS_LOCALHOST_ONLY", None)  # deprecated; would conflict with the range above
os.environ["PYTHONUNBUFFERED"] = "1"  # child logs reach their files as they happen
os.environ["RCUTILS_COLORIZED_OUTPUT"] = "0"
# A shell starts a background job (`make test &`) with SIGINT ignored, and an ignored signal stays ignored
# in every child it execs: the Ctrl-C tests would then test nothing but that. A handled signal is reset to
# the default in an exec'd child, so handling it here gives the tests and their processes Ctrl-C as a
# terminal has it, however the suite was started.
if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

if str(TEST_DIR) not in sys.path:
    sys.path.insert(0, str(TEST_DIR))  # so tests can import test/ros_driver.py helpers


def venv_executable(name: str) -> str:
    """Path of a console script (or ``python``) of the project's venv.

    Falls back to the directory of the running interpreter, for a venv elsewhere.
    """
    for directory in (VENV_BIN, Path(sys.executable).parent):
        candidate = directory / name
        if candidate.exists():
            return str(candidate)
    raise FileNotFoundError(f"{name} not found in {VENV_BIN} or {Path(sys.executable).parent}; run `make install`")


class RosProcess:
    """A node (or driver script) running as its own process, its output captured to files.

    The process gets its own session (process group), so :meth:`stop` reaches
    anything it starts, and only that.
    """

    def __init__(self, argv: list[str], log_dir: Path, name: str) -> None:
        self.argv = argv
        self.name = name
        self.stdout_path = log_dir / f"{name}.stdout"
        self.stderr_path = log_dir / f"{name}.stderr"
        # Files, not pipes: a chatty node can never block on a full pipe.
        with open(self.stdout_path, "w") as out, open(self.stderr_path, "w") as err:
            self.proc = subprocess.Popen(argv, stdout=out, stderr=err, stdin=subprocess.DEVNULL,
                                         env=dict(os.environ), cwd=str(REPO), start_new_session=True)

    @property
    def stdout(self) -> str:
        return self.stdout_path.read_text()

    @property
    def stderr(self) -> str:
        return self.stderr_path.read_text()

    @property
    def output(self) -> str:
        """stdout and stderr together (ROS logs go to stderr)."""
        return self.stdout + self.stderr

    def poll(self) -> int | None:
        return self.proc.poll()

    def wait(self, timeout: float) -> int:
        """Exit code; fails the test (with the process output) if it does not exit within ``timeout`` s."""
        try:
            return self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            pytest.fail(f"{self.name} did not exit within {timeout} s\n--- output ---\n{self.output}")

    def signal(self, sig: int) -> None:
        """Send ``sig`` to the process (not its group: this is what a user's Ctrl-C or kill does)."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)

    def stop(self, timeout: float = 5.0) -> int:
        """SIGINT, then SIGKILL of its process group if it has not exited after ``timeout`` s."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                try:
                    os.killpg(self.proc.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                self.proc.wait(timeout=timeout)
        return self.proc.returncode


@pytest.fixture
def ros_context():
    """A fresh rclpy context of its own for the test (in this process's ROS domain), shut down after it."""
    rclpy = pytest.importorskip("rclpy")
    context = rclpy.context.Context()
    rclpy.init(context=context)
    yield context
    rclpy.shutdown(context=context)


@pytest.fixture
def ros_process(tmp_path: Path) -> Iterator[Callable[..., RosProcess]]:
    """Factory starting a venv console script or script as a process; all are killed at teardown.

    ``ros_process("sim_node", "--ros-args", "-p", "dt:=0.01")`` runs
    ``.venv/bin/sim_node``; ``ros_process(TEST_DIR / "ros_driver.py", ...)``
    (any path ending in ``.py``) runs it with the venv's python.
    """
    started: list[RosProcess] = []
    counter = iter(range(10_000))

    def start(program: str | os.PathLike[str], *args: str, name: str | None = None) -> RosProcess:
        program = str(program)
        if program.endswith(".py"):
            argv = [venv_executable("python"), program, *args]
        else:
            argv = [venv_executable(program), *args]
        label = name or f"{Path(program).stem}-{next(counter)}"
        p = RosProcess(argv, tmp_path, label)
        started.append(p)
        return p

    yield start
    for p in reversed(started):
        p.stop()


@pytest.fixture(scope="session")
def ros_domain_id() -> int:
    """The ROS_DOMAIN_ID of this test session."""
    return ROS_DOMAIN_ID



DEMO_SCENARIO = REPO / "config" / "scenarios" / "demo_switch.yaml"


@pytest.fixture(scope="session")
def demo_run(tmp_path_factory):
    """The demo scenario run once through ROS (``aeroelastic run --ros``): (bag dir, its JSON, the process)."""
    import json

    bag = tmp_path_factory.mktemp("demo") / "bag"
    proc = subprocess.run([sys.executable, "-m", "aeroelastic_control.cli", "run", str(DEMO_SCENARIO), "--ros",
                           "--out", str(bag), "--json"], capture_output=True, text=True, cwd=REPO, timeout=240)
    assert proc.returncode == 0, proc.stderr
    return bag, json.loads(proc.stdout), proc


@pytest.fixture(scope="session")
def demo_in_process():
    """The demo scenario run once in process (the reference the ROS runs of it are checked against)."""
    from aeroelastic_control.simulation.in_process import run_in_process
    from aeroelastic_control.simulation.scenario import load_scenario

    return run_in_process(load_scenario(str(DEMO_SCENARIO)))


@pytest.fixture
def cli_json(capsys) -> Callable[..., dict]:
    """``cli_json(*argv)``: ``aeroelastic ARGV`` in this process, which must exit 0; its stdout as JSON."""
    from aeroelastic_control.cli.main import main

    def run(*argv: str) -> dict:
        code = main(list(argv))
        captured = capsys.readouterr()
        assert code == 0, captured.err
        return json.loads(captured.out)
    return run


@pytest.fixture
def cli_error(capsys) -> Callable[..., str]:
    """``cli_error(*argv, code=2, contains=())``: ``aeroelastic ARGV`` in this process, which must fail with ``code``
    and one line on stderr holding every text of ``contains``, no traceback and nothing on stdout; that line. (In
    process: a subprocess spends seconds importing the peers' packages for each refusal; one subprocess per
    refusing command is enough for the exit code.)"""
    from aeroelastic_control.cli.main import main

    def run(*argv: str, code: int = 2, contains: tuple[str, ...] = ()) -> str:
        got = main([str(a) for a in argv])
        captured = capsys.readouterr()
        lines = [line for line in captured.err.splitlines() if line.strip()]
        assert got == code and len(lines) == 1 and "Traceback" not in captured.err, (got, captured.err)
        assert captured.out == "", captured.out
        assert all(text in lines[0] for text in contains), (contains, lines[0])
        return lines[0]
    return run


@pytest.fixture
def built_instances(monkeypatch) -> Callable[[type], list]:
    """``built_instances(cls)``: a list that every instance of ``cls`` built from then on joins (its own
    ``__init__`` still runs)."""
    def watch(cls: type) -> list:
        built: list = []
        real_init = cls.__init__

        def counting_init(self, *args, **kwargs):
            built.append(self)
            real_init(self, *args, **kwargs)

        monkeypatch.setattr(cls, "__init__", counting_init)
        return built
    return watch


def pytest_collection_modifyitems(config, items) -> None:
    """The files with the most ``heavy`` tests first (a stable sort: the rest in collection order). ``make test``'s
    parallel pass hands whole files to its two workers in this order (``--dist loadfile --no-loadscope-reorder``):
    the long files start at once and the many short ones fill both workers at the end, instead of a 5-minute
    file of three tests dealt last (xdist's own order is by number of tests) while the other worker idles."""
    heavy: dict[Path, int] = {}
    for item in items:
        if item.get_closest_marker("heavy") is not None:
            heavy[item.path] = heavy.get(item.path, 0) + 1
    items.sort(key=lambda item: -heavy.get(item.path, 0))
