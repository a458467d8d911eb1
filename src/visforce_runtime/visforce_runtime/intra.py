"""Intra-process delivery between the components of one container (rclcpp's
``use_intra_process_comms``, which rclpy lacks).

Between two nodes of one process Fast DDS still converts every message to C, serializes it,
queues it in the reader, and the subscriber's executor converts it back to a new Python
object. :class:`IntraProcess` skips all of that (about a fifth of the CPU per lockstep message:
``visforce run visforce_runtime ipc_bench``, figures in docs/PERFORMANCE.md). With it, a
publisher whose
every subscriber lives in the same process hands the message object itself to the typed
subscribers, and one serialized copy to the raw ones (a recorder); DDS carries nothing. The
copy comes from :mod:`visforce_runtime.cdr`, a per-type generated encoder, where rclpy's
``serialize_message`` cost about a quarter of the station's step (docs/PERFORMANCE.md).

Rules (those of rclcpp's intra-process manager; where Python differs, they say so):
- A topic goes through DDS, as without this module, whenever a subscriber outside the process
  matches the publisher (``get_subscription_count()`` counts more readers than the local
  subscriptions): a ``visforce topic echo`` or the tracker in its own process sees every
  message. (Within one chain of local deliveries, below, a publisher asks once: a reader
  that matches during a chain gets the messages from the next chain on, as if it had
  matched a few milliseconds later.) Each message goes one way, DDS or local, never both,
  so no subscriber gets one twice.
- **Order.** Local subscribers see messages in publish order across all topics, as they do
  through DDS inside one process. Local deliveries are queued and made from the executor's
  thread, never inside a ``publish`` call: what a callback publishes is delivered after it
  returns, from a zero-period timer that drains the queue, including what the callbacks it
  runs publish in turn (a trampoline: a lockstep ping-pong does not recurse). A publish that
  must go through DDS takes its turn in that queue, and the queue then waits until the DDS
  copies have reached the local subscribers of that topic (at most ``stall_timeout_s``), so
  no later local message overtakes it. (A message from another process on that topic, in
  that wait, counts as one of the copies.)
- One timer event delivers at most ``max_chain`` messages, and the rest follow from the next,
  so that timers, services and messages from other processes keep being served while a
  lockstep chain runs.
- Publishers with ``TRANSIENT_LOCAL`` durability always go through DDS (a late subscriber gets
  the history from the DDS writer); so do ``publish(bytes)`` and publishes from a thread other
  than the executor's.
- **Ownership.** A message passed to ``publish`` belongs to the subscribers from then on (as
  rclcpp's ``publish(std::unique_ptr<Msg>)``): the publisher builds a new one for its next
  publish, and a subscriber treats what it receives as read only, since other local
  subscribers hold the same object.
- QoS depth and reliability do not apply to local delivery: every message reaches every local
  subscriber, unless ``max_queue`` deliveries are waiting (callbacks that never keep up with
  their publishers): then the oldest are dropped and counted (``dropped``), as a keep-last
  history would.
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Callable
from typing import Any

from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy
from rclpy.subscription import Subscription

from visforce_runtime.cdr import serialize

MAX_CHAIN = 256  # deliveries per timer event before the rest wait for the executor
MAX_QUEUE = 4096  # undelivered messages kept; beyond, the oldest are dropped (as keep-last)
STALL_TIMEOUT_S = 0.5  # [s] longest wait for DDS copies to reach the local subscribers


class _Local:
    """A local subscription: its own callback (local deliveries call it directly) and the
    DDS copies of local publications it has still to receive."""

    __slots__ = ("callback", "raw", "expect")

    def __init__(self, sub: Subscription) -> None:
        self.callback, self.raw, self.expect = sub.callback, bool(sub.raw), 0


class IntraProcess:
    """Adopt the nodes of one process (:meth:`adopt`); their publishers then deliver to each
    other's subscriptions without DDS, by the rules of the module docstring. Create it in the
    thread that spins the executor: publishes from other threads go through DDS."""

    def __init__(
        self,
        max_chain: int = MAX_CHAIN,
        stall_timeout_s: float = STALL_TIMEOUT_S,
        max_queue: int = MAX_QUEUE,
    ) -> None:
        if max_chain < 1:
            raise ValueError(f"max_chain: {max_chain} (must be >= 1)")
        if max_queue < 1:
            raise ValueError(f"max_queue: {max_queue} (must be >= 1)")
        if not stall_timeout_s > 0:
            raise ValueError(f"stall_timeout_s: {stall_timeout_s} (must be > 0)")
        self.max_chain, self.max_queue = max_chain, max_queue
        self.stall_timeout_s = stall_timeout_s
        self._thread = threading.get_ident()
        self._local: dict[tuple[str, type], list[_Local]] = {}
        self._by_sub: dict[int, _Local] = {}
        # (local subscription, message or its bytes), or (None, (DDS publish, message, locals))
        self._queue: deque[tuple[_Local | None, Any]] = deque()
        self._draining = False
        self._chain = 0  # count of drains: a publisher asks DDS for its readers once per chain
        self._outstanding = 0  # DDS copies the local subscribers still wait for
        self._continue = None  # zero-period timer: the delivery, after the current callback
        self._armed = False  # _continue is due
        self._stall = None  # timer: DDS copies that never came
        self.delivered = 0  # messages handed to local subscribers
        self.via_dds = 0  # publishes that went through DDS (someone outside, or excluded)
        self.stalls = 0  # waits for DDS copies that ran out (copies lost)
        self.dropped = 0  # deliveries dropped because the queue was full

    # ---- wiring ----------------------------------------------------------------------
    def adopt(self, node: Node) -> None:
        """Take over ``node``'s publishers and subscriptions, and those it creates later (the
        first node adopted also holds the two timers of the delivery)."""
        if self._continue is None:
            self._continue = node.create_timer(0.0, self._on_continue)
            self._continue.cancel()
            self._stall = node.create_timer(self.stall_timeout_s, self._on_stall)
            self._stall.cancel()
        for sub in list(node.subscriptions):
            self._add(sub)
        for pub in list(node.publishers):
            self._wrap(pub)
        create_sub, destroy_sub = node.create_subscription, node.destroy_subscription
        create_pub = node.create_publisher

        def create_subscription(*args: Any, **kwargs: Any) -> Subscription:
            sub = create_sub(*args, **kwargs)
            self._add(sub)
            return sub

        def destroy_subscription(sub: Subscription) -> bool:
            self._remove(sub)
            return destroy_sub(sub)

        def create_publisher(*args: Any, **kwargs: Any) -> Publisher:
            pub = create_pub(*args, **kwargs)
            self._wrap(pub)
            return pub

        node.create_subscription = create_subscription  # type: ignore[method-assign]
        node.destroy_subscription = destroy_subscription  # type: ignore[method-assign]
        node.create_publisher = create_publisher  # type: ignore[method-assign]

    def _locals(self, topic: str, msg_type: type) -> list[_Local]:
        return self._local.setdefault((topic, msg_type), [])

    def _add(self, sub: Subscription) -> None:
        if id(sub) in self._by_sub:
            return
        entry = _Local(sub)
        self._by_sub[id(sub)] = entry
        self._locals(sub.topic_name, sub.msg_type).append(entry)

        def from_dds(msg: Any) -> None:  # what the executor calls: a message through DDS
            entry.callback(msg)
            if entry.expect > 0:  # a DDS copy of a local publication
                entry.expect -= 1
                self._arrived()

        sub.callback = from_dds

    def _remove(self, sub: Subscription) -> None:
        entry = self._by_sub.pop(id(sub), None)
        if entry is None:
            return
        self._locals(sub.topic_name, sub.msg_type).remove(entry)
        sub.callback = entry.callback
        # what was queued for it is dropped, as DDS drops a destroyed reader's queue
        kept = [(e, m) for e, m in self._queue if e is not entry]
        self._queue.clear()
        self._queue.extend(kept)
        if entry.expect:
            self._outstanding -= entry.expect
            entry.expect = 0
            if self._outstanding <= 0:
                self._release()

    def _wrap(self, pub: Publisher) -> None:
        if getattr(pub, "_visforce_intra", False):
            return
        pub._visforce_intra = True  # type: ignore[attr-defined]
        if pub.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL:
            return  # late joiners need the DDS writer's history
        pub.publish = self._publisher(pub)  # type: ignore[method-assign]

    def _publisher(self, pub: Publisher) -> Callable[[Any], None]:
        msg_type = pub.msg_type
        local = self._locals(pub.topic_name, msg_type)  # the same list, as subscribers come
        dds_publish = pub.publish
        matched = pub.get_subscription_count
        queue = self._queue
        get_ident = threading.get_ident
        thread = self._thread
        readers = [-1, 0]  # (chain, DDS readers then): get_subscription_count is not free

        def publish(msg: Any) -> None:
            if not local or type(msg) is not msg_type or get_ident() != thread:
                self.via_dds += 1
                dds_publish(msg)
                return
            if not self._draining:
                count = matched()
            elif readers[0] == self._chain:
                count = readers[1]
            else:
                count = readers[1] = matched()
                readers[0] = self._chain
            if count > len(local):  # someone outside: DDS for all, in its turn
                queue.append((None, (dds_publish, msg, local)))
            else:
                raw = None
                for entry in local:
                    if entry.raw:
                        if raw is None:
                            raw = serialize(msg)
                        queue.append((entry, raw))
                    else:
                        queue.append((entry, msg))
            while len(queue) > self.max_queue:  # subscribers that never keep up
                queue.popleft()
                self.dropped += 1
            if not self._draining and not self._outstanding:
                self._arm()  # deliver after the caller's callback has returned

        return publish

    # ---- delivery --------------------------------------------------------------------
    def _drain(self) -> None:
        """Deliver queued messages in order, at most ``max_chain``; the rest from a timer.
        A DDS publish in the queue stops the delivery until its copies have arrived."""
        self._draining = True
        self._chain += 1
        queue = self._queue
        try:
            for _ in range(self.max_chain):
                if not queue:
                    return
                entry, msg = queue.popleft()
                if entry is None:  # a DDS publish, in its turn
                    dds_publish, m, local = msg
                    self.via_dds += 1
                    for e in local:
                        e.expect += 1
                    self._outstanding += len(local)
                    dds_publish(m)
                    if self._outstanding:
                        self._stall.reset()
                        return
                    continue
                self.delivered += 1
                entry.callback(msg)
            if queue:
                self._arm()
        finally:
            self._draining = False

    def _arm(self) -> None:
        """Have the continue timer drain the queue at the executor's next turn."""
        if not self._armed:
            self._armed = True
            self._continue.reset()

    def _arrived(self) -> None:
        self._outstanding -= 1
        if self._outstanding <= 0:
            self._release()

    def _release(self) -> None:
        """No DDS copies to wait for any more: delivery goes on at the executor's next turn."""
        self._outstanding = 0
        self._stall.cancel()
        if self._queue:
            self._arm()

    def _on_continue(self) -> None:
        self._continue.cancel()
        self._armed = False
        if self._queue and not self._draining and not self._outstanding:
            self._drain()

    def _on_stall(self) -> None:
        """DDS copies that did not arrive in ``stall_timeout_s`` (lost, or a subscriber that
        went away): deliver on without them."""
        self.stalls += 1
        for entries in self._local.values():
            for e in entries:
                e.expect = 0
        self._release()

    @property
    def pending(self) -> int:
        """Messages queued for local subscribers, not yet delivered."""
        return len(self._queue)
