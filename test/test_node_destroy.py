"""``node_main.destroy_node``: a node whose executor stopped between two ready callbacks lets go of its handles.

rclpy's executor keeps a generator of the ready callbacks of one wait; for waitables it yields from inside the
``ExitStack`` that holds every entity's handle (and the context's). A ``spin_once`` runs one ready callback and
leaves the generator suspended there. A fresh clone's slow pass once hung 8 minutes in ``destroy_node`` in that
state (py-spy at rclpy/node.py's ``destroy_node``); in isolation rclpy defers the destruction instead, so the
hang itself is not reproduced here. What the test pins is the state and its release: two waitables ready in one
wait, one ``spin_once``, the generator suspended inside its ``ExitStack`` (the precondition), then
``destroy_node`` closes it (its frame gone: every handle released) and returns.
"""

from __future__ import annotations

import pytest

rclpy = pytest.importorskip("rclpy")

from rclpy.callback_groups import ReentrantCallbackGroup  # noqa: E402
from rclpy.waitable import NumberOfEntities, Waitable  # noqa: E402

from aeroelastic_control.ros.node_main import destroy_node  # noqa: E402


class AlwaysReady(Waitable):
    """A waitable ready at every wait (it rides on a triggered guard condition); executes to nothing."""

    def __init__(self, node):
        super().__init__(ReentrantCallbackGroup())
        self.guard = node.create_guard_condition(lambda: None)
        self.guard.trigger()
        self.executed = 0

    def is_ready(self, wait_set):
        return True

    def take_data(self):
        return 1

    async def execute(self, data):
        self.executed += 1

    def get_num_entities(self):
        n = NumberOfEntities()
        n.num_guard_conditions = 1
        return n

    def add_to_wait_set(self, wait_set):
        wait_set.add_guard_condition(self.guard.handle)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return None


def test_destroy_after_a_spin_once_that_left_callbacks_pending_releases_the_generator():
    context = rclpy.context.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node("destroy_probe", context=context)
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        waitables = [AlwaysReady(node), AlwaysReady(node)]
        for w in waitables:
            node.add_waitable(w)
        executor.add_node(node)
        executor.spin_once(timeout_sec=1.0)
        pending = executor._cb_iter
        assert sum(w.executed for w in waitables) == 1, "precondition: one of the two ready callbacks ran"
        assert pending is not None and pending.gi_frame is not None, "precondition: the generator is suspended"
        destroy_node(node, executor)
        assert pending.gi_frame is None, "the generator (and the handles its ExitStack holds) was not released"
        assert executor._cb_iter is None
    finally:
        rclpy.try_shutdown(context=context)
