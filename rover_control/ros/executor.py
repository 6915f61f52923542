"""A lean single-threaded rclpy executor: the same callbacks as ``SingleThreadedExecutor``, with
far less Python per wake-up. Every node's ``main()`` spins with it (``node_common.run``).

Why: at a 100 Hz control rate each controller takes 300-600 messages/s. rclpy's stock
executor (Jazzy) spends a few hundred microseconds of Python on each: it rebuilds the wait set
from every subscription, timer, service and QoS-event handler of the node on every wake-up,
wraps each callback in a coroutine and a ``Task``, and triggers its own guard condition after
each callback, so every message costs two waits. On two cores, five such processes saturate the
CPU on messaging alone (``rover_bench pipeline``'s relay baseline), and latency is then mostly
waiting for a core.

What this executor does instead:

* builds the wait set once, and again only when a node's entities change (holding each
  entity's handle meanwhile, as the stock executor does for the length of one wait);
* on a wake-up, takes and runs only what is ready: subscriptions, timers, services, clients,
  node guard conditions and waitables (the QoS-event handlers), each callback called directly;
* triggers no guard condition of its own after a callback.

Same semantics as the stock single-threaded executor for plain (non-``async``) callbacks:
one callback at a time, in the thread that spins; ``rclpy.spin``-style shutdown (Ctrl-C through
rclpy's signal guard condition, ``shutdown()``, context shutdown). An ``async def`` callback
runs only if it never suspends (never awaits an unfinished future); one that suspends is
refused with a clear error, as rclpy's task machinery is not here (no node of this package has
an async callback). Callback groups are irrelevant in one thread and are not consulted.
"""

from __future__ import annotations

from contextlib import ExitStack
import inspect
from typing import Optional

from rclpy.executors import Executor, ExternalShutdownException, ShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.subscription import Subscription


def _run_callback(fn, *args):
    """Call ``fn``; a coroutine it returns is run to completion if it never suspends."""
    result = fn(*args)
    if inspect.iscoroutine(result):
        try:
            result.send(None)
        except StopIteration as done:
            return done.value
        result.close()
        raise RuntimeError(f'{fn!r}: an async callback that suspends is not supported by '
                           'rover_control.ros.executor.LeanExecutor; use a plain callback')
    return result


class LeanExecutor(Executor):
    """Single-threaded executor with a cached wait set (module docstring)."""

    def __init__(self, *, context=None):
        super().__init__(context=context)
        self._signature = None       # the entities the cached wait set was built for
        self._stack: Optional[ExitStack] = None
        self._wait_set = None
        self._subs = {}              # handle pointer -> Subscription
        self._timers = {}
        self._services = {}
        self._clients = {}
        self._guards = {}            # handle pointer -> node GuardCondition
        self._waitables = []
        self._handles = ()           # (wait set's add method, handle) in wait-set order

    # ---- wait-set cache -------------------------------------------------------------------
    def _entities(self):
        subs, timers, services, clients, guards, waitables = [], [], [], [], [], []
        for node in self.get_nodes():
            subs.extend(node.subscriptions)
            timers.extend(node.timers)
            services.extend(node.services)
            clients.extend(node.clients)
            guards.extend(node.guards)
            waitables.extend(node.waitables)
        return subs, timers, services, clients, guards, waitables

    def _release(self):
        if self._stack is not None:
            self._stack.close()
        self._stack = None
        self._wait_set = None
        self._signature = None

    def _rebuild(self, entities):
        self._release()
        subs, timers, services, clients, guards, waitables = entities
        stack = ExitStack()
        own_guards = [g for g in (self._guard, self._sigint_gc) if g is not None]
        handles = []
        try:
            for kind, group, table in (('add_subscription', subs, self._subs),
                                       ('add_timer', timers, self._timers),
                                       ('add_service', services, self._services),
                                       ('add_client', clients, self._clients),
                                       ('add_guard_condition', guards, self._guards)):
                table.clear()
                for entity in group:
                    stack.enter_context(entity.handle)
                    table[entity.handle.pointer] = entity
                    handles.append((kind, entity.handle))
            for gc in own_guards:
                stack.enter_context(gc.handle)
                handles.append(('add_guard_condition', gc.handle))
            for waitable in waitables:
                stack.enter_context(waitable)
            stack.enter_context(self._context.handle)
            extra = [waitable.get_num_entities() for waitable in waitables]
            self._wait_set = _rclpy.WaitSet(
                len(subs) + sum(c.num_subscriptions for c in extra),
                len(guards) + len(own_guards) + sum(c.num_guard_conditions for c in extra),
                len(timers) + sum(c.num_timers for c in extra),
                len(clients) + sum(c.num_clients for c in extra),
                len(services) + sum(c.num_services for c in extra),
                sum(c.num_events for c in extra),
                self._context.handle)
        except BaseException:
            stack.close()
            raise
        self._stack = stack
        self._waitables = list(waitables)
        self._handles = tuple((getattr(self._wait_set, kind), h) for kind, h in handles)
        self._signature = entities

    # ---- spinning -------------------------------------------------------------------------
    def spin(self) -> None:
        try:
            while self._context.ok() and not self._is_shutdown:
                self.spin_once()
        finally:
            self._release()

    def shutdown(self, timeout_sec: Optional[float] = None) -> bool:
        self._release()
        return super().shutdown(timeout_sec)

    def spin_once(self, timeout_sec: Optional[float] = None) -> None:
        """Wait up to ``timeout_sec`` (None: forever) and run every callback that is ready."""
        if self._is_shutdown:
            raise ShutdownException()
        entities = self._entities()
        if entities != self._signature:
            self._rebuild(entities)
        ws = self._wait_set
        ws.clear_entities()
        for add, handle in self._handles:
            add(handle)
        for waitable in self._waitables:
            waitable.add_to_wait_set(ws)
        ws.wait(-1 if timeout_sec is None or timeout_sec < 0 else int(timeout_sec * 1e9))
        if self._is_shutdown:
            raise ShutdownException()
        if not self._context.ok():
            raise ExternalShutdownException()

        ready_waitables = [w for w in self._waitables if w.is_ready(ws)]
        for ptr in ws.get_ready_entities('timer'):
            tmr = self._timers.get(ptr)
            # is_timer_ready: rcl may report a cancelled timer ready
            if tmr is not None and tmr.handle.is_timer_ready():
                tmr.handle.call_timer()
                _run_callback(tmr.callback)
        for ptr in ws.get_ready_entities('subscription'):
            sub = self._subs.get(ptr)
            if sub is None:
                continue
            info = sub.handle.take_message(sub.msg_type, sub.raw)
            if info is None:
                continue
            if takes_message_only(sub):
                _run_callback(sub.callback, info[0])
            else:
                _run_callback(sub.callback, *info)
        for ptr in ws.get_ready_entities('guard_condition'):
            gc = self._guards.get(ptr)
            if gc is not None and gc.callback is not None:
                _run_callback(gc.callback)
        for ptr in ws.get_ready_entities('service'):
            srv = self._services.get(ptr)
            if srv is None:
                continue
            request, header = srv.handle.service_take_request(srv.srv_type.Request)
            if header is None:
                continue
            response = _run_callback(srv.callback, request, srv.srv_type.Response())
            srv.send_response(response, header)
        for ptr in ws.get_ready_entities('client'):
            client = self._clients.get(ptr)
            if client is None:
                continue
            header, response = client.handle.take_response(client.srv_type.Response)
            if header is None:
                continue
            try:
                future = client.get_pending_request(header.request_id.sequence_number)
            except KeyError:
                continue          # the request was cancelled
            future._set_executor(self)
            future.set_result(response)
        for waitable in ready_waitables:
            data = waitable.take_data()
            _run_callback(waitable.execute, data)


def takes_message_only(sub: Subscription) -> bool:
    """Whether ``sub``'s callback takes the message alone (not also rclpy's message info):
    rclpy keeps this in a private attribute, so it is read here only (test/test_pinned_apis.py
    pins the rclpy version it was written against)."""
    return sub._callback_type is Subscription.CallbackType.MessageOnly
