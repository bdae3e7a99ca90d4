"""A single-threaded executor that keeps its wait set and calls subscriptions and timers directly.

rclpy's :class:`~rclpy.executors.SingleThreadedExecutor` (9.1.2) builds, at every turn, a new wait set of every
entity of its nodes (an ``ExitStack`` over every handle, a new ``_rclpy.WaitSet``), and wraps every ready
callback in a :class:`~rclpy.task.Task` (``_make_handler``): in a node process of the stack that is most of the
CPU of its main thread (docs/realtime.md, issue 32). :class:`LeanExecutor` is that executor with another
turn (``_spin_once_impl``, which ``spin``, ``spin_once`` and ``spin_until_future_complete`` all go through):

* **one wait set while the entities are unchanged**: the lists of entities, their handles and the rcl wait set
  are built once and rebuilt when the executor is told that something changed (``wake``, which every
  ``create_*``/``destroy_*`` of a node calls; ``add_node``/``remove_node``; its own guard condition fired:
  ``create_task``, another thread, a callback group's state after an rclpy-run callback). Each turn still
  enters every handle for the wait only (as rclpy does) and lets go of it before any callback runs, so no handle
  is held between two turns and ``destroy_node`` never waits on the executor;
* **ready subscriptions and timers called directly**, in rclpy's order (per node: timers, then subscriptions):
  ``take_message`` (raw or not; the callback gets the :class:`~rclpy.subscription.MessageInfo` too if it
  asked for it), or ``call_timer`` / ``call_timer_with_info`` (a cancelled timer skipped, a callback with a
  :class:`~rclpy.timer.TimerInfo` parameter given one), between the callback group's ``beginning_execution``
  and ``ending_execution``; an exception of the callback propagates as it is.

Everything else goes through rclpy's own path (``_make_handler``, the ``Task`` and its ``_take_*``): services
(the parameter services, so a ``ros2 param set`` and the mux's runtime swap behave as before), clients, guard
conditions, waitables, coroutine callbacks, and the tasks pending in the executor. A callback group that cannot
execute (e.g. :class:`~aeroelastic_control.ros.messages.PolledGroup`) keeps its entities out of the wait set.
The differences from rclpy: one turn runs every callback that one wait found ready (rclpy's ``spin_once`` runs
one of them and keeps the rest in a suspended generator for the next call), stopping at the first one after
which the executor is shut down, the context is no longer valid or the spin's condition holds; and the
subscriptions and timers called directly do not pass through the work tracker (whose wait in rclpy 9.1.2's
``shutdown`` is never reached).
"""

from __future__ import annotations

import inspect
import time
from typing import Any, Callable, Optional, Union

from rclpy.exceptions import InvalidHandle, TimerCancelledError
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor, TimeoutObject
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.subscription import Subscription
from rclpy.timer import TimerInfo
from rclpy.utilities import timeout_sec_to_nsec


def _timer_info_parameter(callback: Callable[..., Any] | None) -> str | None:
    """The name of the callback's parameter annotated :class:`TimerInfo` (rclpy's rule), else None."""
    if callback is None:
        return None
    for param in inspect.signature(callback).parameters.values():
        if param.annotation == TimerInfo:
            return param.name
    return None


class _Plan:
    """What one set of entities waits on: the rcl wait set, the handles to enter and the dispatch order."""

    def __init__(self, executor: "LeanExecutor") -> None:
        nodes = executor.get_nodes()
        ok = executor.can_execute
        self.per_node = []  # (node, timers, subscriptions, guards, clients, services) as rclpy dispatches them
        self.waitables = []  # (node, waitable)
        for node in nodes:
            self.per_node.append((node, [t for t in node.timers if ok(t)], [s for s in node.subscriptions if ok(s)],
                                  [g for g in node.guards if ok(g)], [c for c in node.clients if ok(c)],
                                  [s for s in node.services if ok(s)]))
            self.waitables.extend((node, w) for w in node.waitables if ok(w))
        own_guards = [g for g in (executor._guard, executor._sigint_gc) if g is not None]
        counts = [0, len(own_guards), 0, 0, 0, 0]  # subscriptions, guards, timers, clients, services, events
        for _, timers, subs, guards, clients, services in self.per_node:
            for i, group in ((2, timers), (0, subs), (1, guards), (3, clients), (4, services)):
                counts[i] += len(group)
        for _, waitable in self.waitables:
            n = waitable.get_num_entities()
            for i, k in enumerate((n.num_subscriptions, n.num_guard_conditions, n.num_timers, n.num_clients,
                                   n.num_services, n.num_events)):
                counts[i] += k
        with executor.context.handle:
            self.wait_set = _rclpy.WaitSet(*counts, executor.context.handle)
        ws = self.wait_set
        self.adds = []  # (handle, the wait set's add method)
        for _, timers, subs, guards, clients, services in self.per_node:
            self.adds += [(t.handle, ws.add_timer) for t in timers] + [(s.handle, ws.add_subscription) for s in subs]
            self.adds += [(g.handle, ws.add_guard_condition) for g in guards]
            self.adds += [(c.handle, ws.add_client) for c in clients] + [(s.handle, ws.add_service) for s in services]
        self.adds += [(g.handle, ws.add_guard_condition) for g in own_guards]
        self.own_guard = executor._guard.handle.pointer if executor._guard is not None else None
        self.pointers = {id(e): e.handle.pointer for _, *groups in self.per_node for group in groups for e in group}
        self.fast = {}  # entity -> (its callback when checked, direct call possible, TimerInfo parameter)

    def direct(self, entity: Any) -> tuple[bool, str | None]:
        """Whether ``entity``'s callback may be called directly (not a coroutine), and its TimerInfo parameter."""
        callback = entity.callback
        seen = self.fast.get(entity)
        if seen is None or seen[0] is not callback:
            is_timer = not isinstance(entity, Subscription)
            seen = (callback, not inspect.iscoroutinefunction(callback),
                    _timer_info_parameter(callback) if is_timer else None)
            self.fast[entity] = seen
        return seen[1], seen[2]


class LeanExecutor(SingleThreadedExecutor):
    """rclpy's single-threaded executor with a kept wait set and direct subscription and timer callbacks."""

    def __init__(self, *, context: Any = None) -> None:
        super().__init__(context=context)
        self._plan: Optional[_Plan] = None

    def wake(self) -> None:
        self._plan = None  # an entity was created or destroyed (Node._wake_executor), or a future is done
        super().wake()

    def add_node(self, node: Any) -> bool:
        self._plan = None
        return super().add_node(node)

    def remove_node(self, node: Any) -> None:
        self._plan = None
        super().remove_node(node)

    def shutdown(self, timeout_sec: Optional[float] = None) -> bool:
        done = super().shutdown(timeout_sec)
        self._plan = None
        return done

    def _spin_once_impl(self, timeout_sec: Optional[Union[float, TimeoutObject]] = None,
                        wait_condition: Callable[[], bool] = lambda: False) -> None:
        """Turns until one ran a callback, the timeout passed, the executor is shut down or the condition holds."""
        timeout = timeout_sec.timeout if isinstance(timeout_sec, TimeoutObject) else timeout_sec
        nsec = timeout_sec_to_nsec(timeout)
        deadline = time.monotonic_ns() + nsec if nsec > 0 else None
        while not self._is_shutdown and not wait_condition():
            left = nsec if deadline is None else max(0, deadline - time.monotonic_ns())
            if self._turn(left, wait_condition) or nsec == 0 or (deadline is not None and left == 0):
                return

    def _stop(self, condition: Callable[[], bool]) -> bool:
        return self._is_shutdown or not self._context.ok() or condition()

    def _turn(self, timeout_nsec: int, condition: Callable[[], bool]) -> bool:
        """Pending tasks, one wait, and every callback it found ready; True if any ran."""
        worked = bool(self._tasks) and self._run_tasks(condition)
        if worked and self._stop(condition):
            return True
        plan = self._plan
        if plan is None:
            plan = self._plan = _Plan(self)
        ready = self._wait(plan, timeout_nsec)
        if ready is None:
            return worked
        waitables, timers, subs, guards, clients, services = ready
        for node, waitable in waitables:
            self._run_rclpy(waitable, node, self._take_waitable)
            worked = True
            if self._stop(condition):
                return True
        pointers = plan.pointers
        for node, node_timers, node_subs, node_guards, node_clients, node_services in plan.per_node:
            for tmr in node_timers:
                if pointers[id(tmr)] in timers:
                    worked = self._call_timer(plan, tmr, node) or worked
                    if self._stop(condition):
                        return True
            for sub in node_subs:
                if pointers[id(sub)] in subs:
                    worked = self._call_subscription(plan, sub, node) or worked
                    if self._stop(condition):
                        return True
            for entities, ready_now, take in ((node_guards, None, self._take_guard_condition),
                                              (node_clients, clients, self._take_client),
                                              (node_services, services, self._take_service)):
                for entity in entities:  # a guard condition: rclpy's flag, set when its wait found it ready
                    if (entity._executor_triggered if ready_now is None else pointers[id(entity)] in ready_now) \
                            and entity.callback_group.can_execute(entity):
                        self._run_rclpy(entity, node, take)
                        worked = True
                        if self._stop(condition):
                            return True
        return worked

    def _wait(self, plan: _Plan, timeout_nsec: int) -> Optional[tuple]:
        """Enter every handle, wait, read what is ready, let go of the handles; None if nothing can run."""
        ws = plan.wait_set
        for _, _, _, guards, _, _ in plan.per_node:
            for gc in guards:  # rclpy: a guard condition triggered but not handled is triggered again
                if gc._executor_triggered:
                    gc.trigger()
        entered = []
        try:
            ws.clear_entities()
            for handle, add in plan.adds:
                try:
                    handle.__enter__()
                except InvalidHandle:  # destroyed meanwhile: leave it out, and rebuild at the next turn
                    self._plan = None
                    continue
                entered.append(handle)
                add(handle)
            waitables = []
            for node, waitable in plan.waitables:
                try:
                    waitable.__enter__()
                except InvalidHandle:
                    self._plan = None
                    continue
                entered.append(waitable)
                waitable.add_to_wait_set(ws)
                waitables.append((node, waitable))
            self._context.handle.__enter__()
            entered.append(self._context.handle)
            ws.wait(timeout_nsec)
            if self._is_shutdown:
                return None
            if not self._context.ok():
                raise ExternalShutdownException()
            guards = set(ws.get_ready_entities("guard_condition"))
            ready = ([(node, w) for node, w in waitables if w.is_ready(ws) and w.callback_group.can_execute(w)],
                     set(ws.get_ready_entities("timer")), set(ws.get_ready_entities("subscription")), guards,
                     set(ws.get_ready_entities("client")), set(ws.get_ready_entities("service")))
        finally:
            for handle in reversed(entered):
                handle.__exit__(None, None, None)
        if plan.own_guard in guards:  # woken: a task, a change of the nodes, a callback group's state
            self._plan = None
        for _, _, _, node_guards, _, _ in plan.per_node:
            for gc in node_guards:
                if plan.pointers[id(gc)] in guards:
                    gc._executor_triggered = True
        return ready

    def _call_subscription(self, plan: _Plan, sub: Any, node: Any) -> bool:
        """Take one message of ``sub`` and call its callback (rclpy's path for a coroutine callback)."""
        direct, _ = plan.direct(sub)
        if not direct:
            self._run_rclpy(sub, node, self._take_subscription)
            return True
        group = sub.callback_group
        if not group.beginning_execution(sub):
            return False
        try:
            try:
                with sub.handle:
                    taken = sub.handle.take_message(sub.msg_type, sub.raw)
            except InvalidHandle:  # destroyed by an earlier callback of this turn
                return False
            if taken is None:
                return False
            if sub._callback_type is Subscription.CallbackType.MessageOnly:
                sub.callback(taken[0])
            else:
                sub.callback(*taken)
        finally:
            group.ending_execution(sub)
        return True

    def _call_timer(self, plan: _Plan, tmr: Any, node: Any) -> bool:
        """Call ``tmr`` (rcl's ``call_timer``) and its callback, unless it was cancelled meanwhile."""
        try:
            if not tmr.handle.is_timer_ready():  # rclpy's workaround for cancelled timers reported ready
                return False
        except InvalidHandle:
            return False
        direct, info_parameter = plan.direct(tmr)
        if not direct:
            self._run_rclpy(tmr, node, self._take_timer)
            return True
        group = tmr.callback_group
        if not group.beginning_execution(tmr):
            return False
        try:
            try:
                with tmr.handle:
                    if info_parameter is None:
                        tmr.handle.call_timer()
                    else:
                        info = tmr.handle.call_timer_with_info()
                        timer_info = TimerInfo(expected_call_time=info["expected_call_time"],
                                               actual_call_time=info["actual_call_time"],
                                               clock_type=tmr.clock.clock_type)
            except (InvalidHandle, TimerCancelledError):
                return False
            callback = tmr.callback
            if callback is not None:
                callback() if info_parameter is None else callback(**{info_parameter: timer_info})
        finally:
            group.ending_execution(tmr)
        return True

    def _run_rclpy(self, entity: Any, node: Any, take: Callable[[Any], Any]) -> None:
        """rclpy's own path for ``entity``: its handler task, run now; its exception raised."""
        self._run_task(self._make_handler(entity, node, take))
        self._plan = None  # the handler triggered the guard condition and may have changed its group's state

    def _run_tasks(self, condition: Callable[[], bool]) -> bool:
        """The executor's pending tasks (rclpy runs them before it waits); True if any ran."""
        with self._tasks_lock:
            self._tasks = [t for t in self._tasks if not t[0].done() and not t[0].cancelled()]
            tasks = list(self._tasks)
        nodes = self.get_nodes()
        ran = False
        for task, _, node in tasks:
            if not task.executing() and not task.done() and (node is None or node in nodes):
                self._run_task(task)
                ran = True
                if self._stop(condition):
                    break
        return ran

    @staticmethod
    def _run_task(task: Any) -> None:
        task()
        exception = task.exception()
        if exception is not None:
            raise exception
        task.result()
