"""A single-threaded executor on rcl's wait set, without rclpy's task machinery.

rclpy 7.1.6's EventsExecutor wedged in ``spin_once`` in about one launch in ten
(docs/performance.md, "The executor"); its SingleThreadedExecutor rebuilds the wait set
and wraps every callback in a Task on every wait. This one keeps its entity lists until
a node creates or destroys an entity (rclpy calls ``wake()`` then), waits on rcl's
level-triggered wait set -- a message that is there is seen at the next wait, whatever
happened before -- and calls each ready callback directly.

Callbacks run in the calling thread, one at a time; coroutine callbacks, clients, callback
groups, message-info callbacks and the re-triggering of a node guard condition whose wait
was cut short are not supported (no hm440 node uses them): a node with a client is refused.
"""
from __future__ import annotations

import time

from rclpy.exceptions import InvalidHandle
from rclpy.executors import Executor, ExternalShutdownException, ShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.waitable import NumberOfEntities

GONE = (InvalidHandle, _rclpy.RCLError)   # an entity destroyed since the lists were built

NS_PER_S = 1_000_000_000
TAKE_LIMIT = 64          # messages taken from one ready subscription per spin (the rest: next spin)
SLOW_POLL_S = 0.05       # services, waitables, node guard conditions: in one wait this often


def _timeout_ns(timeout_sec) -> int:
    """rcl's wait timeout: -1 blocks, 0 polls."""
    if timeout_sec is None or timeout_sec < 0:
        return -1
    return int(timeout_sec * NS_PER_S)


class WaitSetExecutor(Executor):
    """``spin_once(timeout_sec)``: wait once, then run every callback that was ready.

    Subscriptions and timers are in every wait; services (a node's parameter services),
    waitables and the nodes' guard conditions, which hm440's nodes rarely or never use, in
    one wait every SLOW_POLL_S (a parameter request waits that long at most): each entity
    in a wait costs rmw a listener attached and detached."""

    def __init__(self, *, context=None):
        super().__init__(context=context)
        self._stale = True           # the entity lists must be rebuilt before the next wait
        self._wait_set = None
        self._slow_due = 0.0         # monotonic time the slow entities are waited on again
        self.spins = 0               # waits done (progress, for a watchdog)
        self.callbacks = 0           # callbacks run

    # rclpy calls wake() whenever a node of ours creates or destroys an entity
    def wake(self) -> None:
        self._stale = True
        super().wake()

    def add_node(self, node) -> bool:
        if list(node.clients):
            raise ValueError(f"{node.get_name()}: WaitSetExecutor runs no service clients")
        added = super().add_node(node)
        self._stale = True
        return added

    def remove_node(self, node) -> None:
        super().remove_node(node)
        self._stale = True

    def _rebuild(self):
        nodes = self.get_nodes()
        for node in nodes:
            if list(node.clients):
                raise ValueError(f"{node.get_name()}: WaitSetExecutor runs no service clients")
        self._subscriptions = [s for n in nodes for s in n.subscriptions]
        self._timers = [t for n in nodes for t in n.timers]
        self._services = [s for n in nodes for s in n.services]
        self._node_guards = [g for n in nodes for g in n.guards]
        self._waitables = [w for n in nodes for w in n.waitables]
        own = [g for g in (self._guard, self._sigint_gc) if g is not None]
        counts = NumberOfEntities(len(self._subscriptions), len(self._node_guards) + len(own), len(self._timers),
                                  0, len(self._services))
        for waitable in self._waitables:
            counts += waitable.get_num_entities()
        ws = self._wait_set = _rclpy.WaitSet(counts.num_subscriptions, counts.num_guard_conditions,
                                             counts.num_timers, counts.num_clients, counts.num_services,
                                             counts.num_events, self._context.handle)
        # bound once: the adds every wait makes
        self._fast = ([(ws.add_subscription, s.handle) for s in self._subscriptions]
                      + [(ws.add_timer, t.handle) for t in self._timers]
                      + [(ws.add_guard_condition, g.handle) for g in own])
        self._slow = ([(ws.add_service, s.handle) for s in self._services]
                      + [(ws.add_guard_condition, g.handle) for g in self._node_guards])
        self._sub_by_pointer = {s.handle.pointer: s for s in self._subscriptions}
        self._timer_by_pointer = {t.handle.pointer: t for t in self._timers}
        self._service_by_pointer = {s.handle.pointer: s for s in self._services}
        self._guard_by_pointer = {g.handle.pointer: g for g in self._node_guards}
        self._stale = False
        self._slow_due = 0.0

    def _fill(self, slow: bool) -> bool:
        """Put the entities into the wait set; False if one was destroyed meanwhile."""
        self._wait_set.clear_entities()
        try:
            for add, handle in self._fast:
                add(handle)
            if slow:
                for add, handle in self._slow:
                    add(handle)
                for waitable in self._waitables:
                    waitable.add_to_wait_set(self._wait_set)
        except GONE:
            self._stale = True
            return False
        return True

    def spin_once(self, timeout_sec: float | None = None) -> None:
        if self._is_shutdown:
            raise ShutdownException()
        if self._stale:
            self._rebuild()
        now = time.monotonic()
        slow = now >= self._slow_due and bool(self._slow or self._waitables)
        if not self._fill(slow):
            return
        timeout_ns = _timeout_ns(timeout_sec)
        if self._slow or self._waitables:       # the slow ones are not waited on for longer than that
            if slow:
                self._slow_due = now + SLOW_POLL_S
            due_ns = int((self._slow_due - now) * NS_PER_S)
            timeout_ns = due_ns if timeout_ns < 0 else min(timeout_ns, due_ns)
        self._wait_set.wait(timeout_ns)
        self.spins += 1
        if self._is_shutdown:
            raise ShutdownException()
        if not self._context.ok():
            raise ExternalShutdownException()
        ws = self._wait_set
        ready_timers = ws.get_ready_entities("timer")
        ready_subs = ws.get_ready_entities("subscription")
        # a callback that creates or destroys an entity makes the lists stale: the rest of
        # this wait's work is seen again at the next (level-triggered) wait
        for pointer in ready_timers:
            timer = self._timer_by_pointer.get(pointer)
            if timer is None or self._stale:
                continue
            try:
                if not timer.handle.is_timer_ready():     # cancelled since (rcl reports it ready)
                    continue
                timer.handle.call_timer()
            except GONE:
                self._stale = True
                continue
            self.callbacks += 1
            timer.callback()
        for pointer in ready_subs:
            sub = self._sub_by_pointer.get(pointer)
            for _ in range(TAKE_LIMIT):
                if sub is None or self._stale:
                    break
                try:
                    taken = sub.handle.take_message(sub.msg_type, sub.raw)
                except GONE:
                    self._stale = True
                    break
                if taken is None:
                    break
                self.callbacks += 1
                sub.callback(taken[0])
        if slow and not self._stale:
            self._run_slow(ws)

    def _run_slow(self, ws):
        for pointer in ws.get_ready_entities("service") if self._services else ():
            service = self._service_by_pointer.get(pointer)
            if service is None or self._stale:
                continue
            try:
                request, header = service.handle.service_take_request(service.srv_type.Request)
            except GONE:
                self._stale = True
                continue
            if header is not None:
                self.callbacks += 1
                service.send_response(service.callback(request, service.srv_type.Response()), header)
        for pointer in ws.get_ready_entities("guard_condition") if self._node_guards else ():
            guard = self._guard_by_pointer.get(pointer)
            if guard is not None and guard.callback is not None and not self._stale:
                self.callbacks += 1
                guard.callback()
        for waitable in [w for w in self._waitables if w.is_ready(ws)]:
            if self._stale:
                break
            coroutine = waitable.execute(waitable.take_data())
            self.callbacks += 1
            try:                      # an rclpy waitable's execute is a coroutine that does not wait
                coroutine.send(None)
            except StopIteration:
                continue
            coroutine.close()         # it waited for something: not supported (module docstring)


EXECUTORS = ("waitset", "events", "single")     # ours; rclpy's EventsExecutor; its SingleThreadedExecutor
EXECUTOR_ENV = "HM440_EXECUTOR"                   # which one the nodes spin on (bench compares them)


def make_executor(context, kind: str | None = None):
    """The executor the nodes spin on: ``kind`` or $HM440_EXECUTOR, default ours."""
    import os
    kind = kind or os.environ.get(EXECUTOR_ENV) or EXECUTORS[0]
    if kind == "waitset":
        return WaitSetExecutor(context=context)
    if kind == "events":
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    if kind == "single":
        from rclpy.executors import SingleThreadedExecutor
        return SingleThreadedExecutor(context=context)
    raise ValueError(f"${EXECUTOR_ENV}: expected one of {', '.join(EXECUTORS)}, got {kind!r}")
