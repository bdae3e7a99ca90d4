"""The ROS 2 topic contract of docs/ros_interface.md in one place: names, QoS, stamps, conversions.

Every node of the stack (simulator, controller nodes, flap mux, recorder,
replay, scenario runner) takes its topic names, QoS profiles and message
conversions from here, so that the contract cannot drift between them.

Conventions
-----------
* All values on topics are SI (m, rad, m/s, rad/s), REP 103.
* Simulation time is kept in **integer nanoseconds**. Step ``k`` of a run
  with step ``dt_ns`` has the stamp ``k * dt_ns`` exactly, so a stamp
  identifies a step without floating-point comparison (see
  :class:`aeroelastic_control.core.timebase.StepClock`).
* A flap command is stamped with the stamp of the state it answers; that is
  how the simulator in lockstep knows that the answer for the current state
  has arrived.
* Decoders never raise on a bad message: they return a :class:`Decoded`
  with ``ok == False`` and a human-readable ``reason``, so that a node can
  count and log the rejection and keep running.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any, Generic, Iterable, Mapping, Sequence, TypeVar

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String

from aeroelastic_control.core.errors import ConfigError
from aeroelastic_control.core.timebase import NS_PER_S

# --------------------------------------------------------------------------- topics

STATE_TOPIC = "/aeroelastic/state"
"""sensor_msgs/JointState from the simulator: names [plunge, pitch]; position [h, alpha], velocity [hdot, alphadot]."""
FLAP_CMD_TOPIC = "/aeroelastic/flap_cmd"
"""sensor_msgs/JointState, the command the simulator applies (flap mux is the only writer): name [flap], position [beta]."""
FLAP_APPLIED_TOPIC = "/aeroelastic/flap_applied"
"""sensor_msgs/JointState from the simulator: the flap after saturation and rate limit, stamped with the step it is held over."""
PITCH_REF_TOPIC = "/aeroelastic/pitch_ref"
"""std_msgs/Float64, pitch reference in rad (transient local: late joiners get the current value)."""
ACTIVE_CONTROLLER_TOPIC = "/aeroelastic/active_controller"
"""std_msgs/String from the flap mux: name of the controller whose commands are forwarded (transient local)."""
CLOCK_TOPIC = "/clock"
"""rosgraph_msgs/Clock from the simulator: simulation time."""
DIAGNOSTICS_TOPIC = "/diagnostics"
"""diagnostic_msgs/DiagnosticArray from every node."""

SIM_NODE = "sim_node"
"""Default name of the simulator node: its reset service is ``/sim_node/reset`` (std_srvs/Trigger),
its parameter services ``/sim_node/set_parameters`` etc."""


def sim_status_name(node_name: str = SIM_NODE) -> str:
    """Name of the simulator's DiagnosticStatus on /diagnostics (``"<node name>: simulator"``).

    Its key-values: ``phase`` (waiting, running, holding, finished, diverged), ``timing``,
    ``t_sim_s``, ``step``, ``steps``, ``total_steps``, ``misses``, ``rejected_inputs``,
    ``deadline_misses``, ``stale``, ``resets``, ``airspeed_m_s``, ``flap_applied_rad``.
    """
    return f"{node_name}: simulator"


STATE_JOINTS: tuple[str, str] = ("plunge", "pitch")
"""Joint names of the state message, in the order the simulator publishes them."""
FLAP_JOINTS: tuple[str] = ("flap",)
"""Joint name of flap command and flap applied messages."""

_NAME_TOKEN = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


def controller_cmd_topic(name: str) -> str:
    """Topic of the candidate commands of controller ``name``: ``/controllers/<name>/flap_cmd``.

    Raises :class:`ConfigError` when ``name`` is not a valid ROS name token
    (letter first, then letters, digits and underscores).
    """
    if not isinstance(name, str) or not _NAME_TOKEN.match(name):
        raise ConfigError(f"controller name must be a ROS name token ([A-Za-z][A-Za-z0-9_]*), got {name!r}")
    return f"/controllers/{name}/flap_cmd"


# --------------------------------------------------------------------------- QoS

# Reliable keep-last only retransmits what is still in the writer's history:
# a reader process starved of CPU (the recorder on a loaded machine) that falls
# more than `depth` samples behind in acknowledging loses the rest for good.
# In lockstep a run can race ahead of the recorder at several hundred steps a
# second, so the writers keep 100 s of samples (a few MB); readers of the
# stack keep theirs in :func:`reader_qos`.
STREAM_DEPTH = 10_000

STATE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=STREAM_DEPTH,
                       reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
"""/aeroelastic/state and /aeroelastic/flap_applied: reliable, volatile, keep last :data:`STREAM_DEPTH`."""

COMMAND_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=STREAM_DEPTH,
                         reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
"""/aeroelastic/flap_cmd and /controllers/<name>/flap_cmd: reliable, volatile, keep last :data:`STREAM_DEPTH`.

Volatile on purpose: a command answers one state, a late-joining reader must
not receive stale answers from before it existed.
"""

LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""/aeroelastic/pitch_ref and /aeroelastic/active_controller: reliable, transient local, keep last 1.

Publishers and subscribers must both use it to get the latched value.
"""

CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=STREAM_DEPTH,
                       reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
"""/clock publisher: reliable, so a recorder gets every tick; rclpy's own best-effort
``use_sim_time`` subscription is compatible with it."""

DIAGNOSTICS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=STREAM_DEPTH,
                             reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
"""/diagnostics: reliable and volatile like the ROS default profile diagnostic_updater uses (matches it), with a
deep history so that a recorder never loses the per-step solve reports."""


READER_DEPTH = 100_000
"""Reader history of the stack's own subscribers to sample streams, samples.

A node's Python executor can fall behind the DDS reader for a while (a
standby controller on a loaded machine, the recorder during a fast lockstep
run); with a reader history of the publishers' depth it would then drop the
oldest samples it has not taken yet, and a standby controller would skip
states. A deep history lets it catch up instead.
"""


def reader_qos(offered: QoSProfile) -> QoSProfile:
    """``offered`` with a reader history of :data:`READER_DEPTH` samples (compatible with its publishers)."""
    return QoSProfile(history=offered.history, depth=max(offered.depth, READER_DEPTH),
                      reliability=offered.reliability, durability=offered.durability)


# --------------------------------------------------------------------------- time

def ns_to_stamp(ns: int) -> Time:
    """builtin_interfaces/Time for a non-negative time in integer nanoseconds."""
    if ns < 0:
        raise ValueError(f"stamps must be >= 0 ns, got {ns}")
    sec, nanosec = divmod(int(ns), NS_PER_S)
    return Time(sec=sec, nanosec=nanosec)


def stamp_to_ns(stamp: Time) -> int:
    """Integer nanoseconds of a builtin_interfaces/Time (exact)."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def clock_msg(ns: int) -> Clock:
    """rosgraph_msgs/Clock at ``ns`` nanoseconds."""
    return Clock(clock=ns_to_stamp(ns))


# --------------------------------------------------------------------------- who sent it

# The simulator is the only legitimate source of states and applied flaps, and the flap mux the only
# legitimate source of the commands the simulator applies. Both say who they are in the header's
# frame_id, so that consumers can ignore (and count) messages from anything else: a replayed bag, a
# second simulator, a test tool. The simulator's frame is "<run_id>/<epoch>": run_id is chosen once per
# simulator process (or given by the launcher), epoch counts its resets, so a reset is an explicit event
# (the epoch goes up) and is never inferred from a stamp going back. The mux stamps the commands it
# forwards "<run_id>/flap_mux", taking the run id from the states it answers.

MUX_FRAME_SUFFIX = "flap_mux"
"""Last part of the frame_id of the commands the flap mux forwards to the simulator."""


def sim_frame_id(run_id: str, epoch: int) -> str:
    """frame_id of the simulator's states and applied flaps: ``"<run_id>/<epoch>"``."""
    return f"{run_id}/{int(epoch)}"


def parse_sim_frame_id(frame_id: str) -> tuple[str, int] | None:
    """``(run_id, epoch)`` of a simulator frame_id, or None if it is not one.

    Bags recorded before run ids existed carry an empty frame_id; it reads as ``("", 0)``.
    """
    if frame_id == "":
        return "", 0
    run_id, sep, epoch = frame_id.rpartition("/")
    if not sep or not epoch.isdigit():
        return None
    return run_id, int(epoch)


def mux_frame_id(run_id: str) -> str:
    """frame_id the flap mux puts on the commands it forwards for run ``run_id``."""
    return f"{run_id}/{MUX_FRAME_SUFFIX}"


# --------------------------------------------------------------------------- JointState <-> numpy

T = TypeVar("T")


@dataclass(frozen=True)
class Decoded(Generic[T]):
    """Result of decoding a message.

    Attributes
    ----------
    value:
        The decoded value (None when rejected).
    stamp_ns:
        Header stamp of the message, integer ns (also set for rejected
        messages, so a node can tell which step a bad answer was for).
    reason:
        Why the message was rejected (None when accepted).
    """

    value: T | None
    stamp_ns: int
    reason: str | None = None

    @property
    def ok(self) -> bool:
        """True when the message was accepted."""
        return self.reason is None


def _order(names: Sequence[str], expected: Sequence[str], what: str) -> tuple[list[int] | None, str | None]:
    """Indices of ``expected`` joints in ``names`` (any order), or a reason."""
    names = list(names)
    if names == list(expected):
        return list(range(len(expected))), None
    if len(set(names)) != len(names):
        return None, f"{what}: duplicate joint names {names}"
    if set(names) != set(expected):
        return None, f"{what}: joint names must be {list(expected)}, got {names}"
    return [names.index(n) for n in expected], None


def _values(seq: Sequence[float], index: list[int], n: int, field: str, what: str) -> tuple[list[float] | None, str | None]:
    if len(seq) != n:
        return None, f"{what}: {field} must have {n} values (one per name), got {len(seq)}"
    out = [float(seq[i]) for i in index]
    if not all(math.isfinite(v) for v in out):
        return None, f"{what}: non-finite {field} {out}"
    return out, None


def state_to_msg(x: Sequence[float] | np.ndarray, stamp_ns: int, frame_id: str = "") -> JointState:
    """JointState for the SI state ``x = [h, alpha, hdot, alphadot]`` (m, rad, m/s, rad/s) at ``stamp_ns``."""
    msg = JointState()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.name = list(STATE_JOINTS)
    msg.position = [float(x[0]), float(x[1])]
    msg.velocity = [float(x[2]), float(x[3])]
    return msg


def state_from_msg(msg: JointState) -> Decoded[np.ndarray]:
    """Decode a state message into ``[h, alpha, hdot, alphadot]`` (SI), shape (4,).

    Joint names may come in any order; they must be exactly ``plunge`` and
    ``pitch``, with one finite position and velocity each (effort is ignored).
    """
    stamp = stamp_to_ns(msg.header.stamp)
    what = "state"
    index, reason = _order(msg.name, STATE_JOINTS, what)
    if index is None:
        return Decoded(None, stamp, reason)
    pos, reason = _values(msg.position, index, 2, "position", what)
    if pos is None:
        return Decoded(None, stamp, reason)
    vel, reason = _values(msg.velocity, index, 2, "velocity", what)
    if vel is None:
        return Decoded(None, stamp, reason)
    return Decoded(np.array([pos[0], pos[1], vel[0], vel[1]]), stamp)


def flap_to_msg(beta: float, stamp_ns: int, frame_id: str = "") -> JointState:
    """JointState for a flap angle ``beta`` (rad) stamped ``stamp_ns`` (a command: the state it answers)."""
    msg = JointState()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.name = list(FLAP_JOINTS)
    msg.position = [float(beta)]
    return msg


def flap_from_msg(msg: JointState) -> Decoded[float]:
    """Decode a flap command or flap-applied message into ``beta`` (rad).

    The name must be exactly ``[flap]`` with one finite position; velocity
    and effort, if present, must have one value each and are ignored.
    """
    stamp = stamp_to_ns(msg.header.stamp)
    what = "flap"
    index, reason = _order(msg.name, FLAP_JOINTS, what)
    if index is None:
        return Decoded(None, stamp, reason)
    pos, reason = _values(msg.position, index, 1, "position", what)
    if pos is None:
        return Decoded(None, stamp, reason)
    for field in ("velocity", "effort"):
        n = len(getattr(msg, field))
        if n not in (0, 1):
            return Decoded(None, stamp, f"{what}: {field} must be empty or have 1 value, got {n}")
    return Decoded(pos[0], stamp)


def pitch_ref_msg(pitch_rad: float) -> Float64:
    """std_msgs/Float64 pitch reference, rad."""
    return Float64(data=float(pitch_rad))


def pitch_ref_from_msg(msg: Float64) -> Decoded[float]:
    """Decode a pitch reference (rad); non-finite values are rejected. No stamp: ``stamp_ns`` is 0."""
    value = float(msg.data)
    if not math.isfinite(value):
        return Decoded(None, 0, f"pitch_ref: non-finite value {value}")
    return Decoded(value, 0)


def active_controller_msg(name: str) -> String:
    """std_msgs/String naming the active controller."""
    return String(data=name)


# --------------------------------------------------------------------------- diagnostics

OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR
STALE = DiagnosticStatus.STALE


def format_value(value: Any) -> str:
    """Key-value text for a diagnostics value: floats round-trip exactly (repr), bools as true/false."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    if value is None:
        return ""
    return str(value)


def _level(level: int | bytes) -> bytes:
    if isinstance(level, bytes):
        return level
    return bytes([int(level)])


def diagnostic_status(name: str, message: str, values: Mapping[str, Any] | None = None, *,
                      level: int | bytes = OK, hardware_id: str = "") -> DiagnosticStatus:
    """A DiagnosticStatus with ``values`` as key-values (formatted with :func:`format_value`).

    Parameters
    ----------
    name:
        Status name, by convention ``"<node name>: <component>"``.
    message:
        One-line human summary.
    values:
        Counters and figures; insertion order is kept.
    level:
        OK, WARN, ERROR or STALE (int or the message's byte constants).
    """
    status = DiagnosticStatus()
    status.level = _level(level)
    status.name = name
    status.message = message
    status.hardware_id = hardware_id
    status.values = [KeyValue(key=str(k), value=format_value(v)) for k, v in (values or {}).items()]
    return status


def diagnostic_array(statuses: Iterable[DiagnosticStatus], stamp_ns: int) -> DiagnosticArray:
    """DiagnosticArray holding ``statuses``, stamped ``stamp_ns``."""
    msg = DiagnosticArray()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.status = list(statuses)
    return msg


def diagnostic_values(status: DiagnosticStatus) -> dict[str, str]:
    """Key-values of a status as a dict (text values, as sent)."""
    return {kv.key: kv.value for kv in status.values}


def find_status(msg: DiagnosticArray, name: str) -> DiagnosticStatus | None:
    """The status called ``name`` in a DiagnosticArray, or None."""
    for status in msg.status:
        if status.name == name:
            return status
    return None
