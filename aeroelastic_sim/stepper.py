"""Pure parts of ``sim_node``'s stepping: which flap commands it takes, and what it counts.

The simulator applies commands from the flap mux only: a command is the
mux's when its header's frame_id is ``"<run_id>/flap_mux"`` for this run's
id (what :func:`aeroelastic_control.interfaces.mux_frame_id` gives; the node
passes that text in). Anything else on ``/aeroelastic/flap_cmd`` (a second
writer, a replayed bag, a test tool) is rejected and counted, and never ends
the lockstep wait for the current step. No ROS here.
"""

from __future__ import annotations

from dataclasses import dataclass

FOREIGN = "foreign"
"""Not from this run's mux: rejected, counted in ``rejected_inputs`` and ``foreign_commands``."""
MALFORMED = "malformed"
"""From the mux but undecodable (wrong names or sizes, non-finite): rejected; for the current step it ends the
wait with the last valid command held."""
CURRENT = "current"
"""A valid answer to the current state."""
LATE = "late"
"""Realtime: a valid answer to an earlier state, the controller's newest word (held from the next tick)."""
STALE = "stale"
"""A valid answer to no current state: ignored (counted in ``stale``)."""


def classify_command(frame_id: str, mux_frame: str, decoded_ok: bool, stamp_ns: int, current_ns: int,
                     realtime: bool) -> str:
    """What a flap command is to the simulator: :data:`FOREIGN`, :data:`MALFORMED`, :data:`CURRENT`,
    :data:`LATE` or :data:`STALE`.

    Parameters
    ----------
    frame_id:
        The command's header frame_id.
    mux_frame:
        The frame_id the mux of this run stamps on what it forwards.
    decoded_ok:
        Whether the message decoded (names, sizes, finite value).
    stamp_ns, current_ns:
        The command's stamp and the current state's, ns.
    realtime:
        Realtime timing (late answers are still taken) rather than lockstep.
    """
    if frame_id != mux_frame:
        return FOREIGN
    if not decoded_ok:
        return MALFORMED
    if stamp_ns == current_ns:
        return CURRENT
    if realtime and stamp_ns < current_ns:
        return LATE
    return STALE


@dataclass
class SimCounters:
    """Counters reported on /diagnostics (cumulative over resets, except ``steps``)."""

    steps: int = 0
    """Steps taken since start or the last reset."""
    total_steps: int = 0
    """Steps taken since start."""
    misses: int = 0
    """Lockstep timeouts (the last valid command was held for the step)."""
    rejected_inputs: int = 0
    """Flap commands rejected (not from this run's mux, wrong names or sizes, non-finite values)."""
    foreign_commands: int = 0
    """Of those, commands not from this run's mux (another writer on the topic)."""
    deadline_misses: int = 0
    """Realtime ticks at which the answer to the current state had not arrived."""
    stale: int = 0
    """Valid commands ignored because their stamp answered no current state."""
    resets: int = 0

    def count(self, verdict: str) -> None:
        """Count a command judged by :func:`classify_command`."""
        if verdict in (FOREIGN, MALFORMED):
            self.rejected_inputs += 1
        if verdict == FOREIGN:
            self.foreign_commands += 1
        elif verdict == STALE:
            self.stale += 1

    def as_dict(self) -> dict[str, int]:
        return dict(self.__dict__)
