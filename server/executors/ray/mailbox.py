"""The mailbox: a Ray actor on the driver's node through which tasks report to the server.

Tasks post numbered messages (`Poster`); the driver takes them (`Inbox`), puts each task's messages back
in order, drops duplicates, and acknowledges what it has delivered with its next take; the driver sets
stop flags, which every post returns.

The actor may die (its worker process crashes or is killed) and is restarted by Ray (max_restarts=-1;
calls in flight are retried, max_task_retries=-1), empty. Nothing is lost: every instance has its own
`epoch`; when the driver's take comes back from a new one, it asks every task to post again what it has not
delivered (a resend request, which post replies carry), and sets its stop flags again; a poster keeps each
message until it is acknowledged; the driver ignores the copies it already has; a task that ends returns
what is still unacknowledged. Only the death of the driver's node (where the server runs) ends it.
"""

from __future__ import annotations

import time
from typing import Any

import ray
from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

CLOSED = 2**62  # the acknowledgement of a closed job: everything (its tasks should stop and forget)


def _mailbox_class():
    class Mailbox:
        """Keys: a job (attempt) `job_key`, and per task (try) `task_key`; messages are (task_key, seq, kind,
        payload). Defined in a function so Ray ships it by value: the actor's worker starts without htlab."""

        def __init__(self) -> None:
            import os

            self.epoch = os.urandom(8).hex()
            self.inbox: dict[str, list] = {}
            self.acked: dict[str, int] = {}  # task_key -> the driver delivered every seq up to this one
            self.resend: dict[str, tuple[str, int]] = {}  # task_key -> (request id, post again from this seq)
            self.flags: dict[str, str] = {}
            self.closed: set[str] = set()

        def post(self, job_key: str, task_key: str, messages: list) -> tuple:
            """Returns (the job's stop flag, the task's acknowledged seq, a resend request or None)."""
            if job_key in self.closed:
                return "cancel", CLOSED, None  # the job is over: whatever still runs for it should stop
            self.inbox.setdefault(job_key, []).extend((task_key, *m) for m in messages)
            return self.flags.get(job_key), self.acked.get(task_key, -1), self.resend.get(task_key)

        def take(self, job_key: str, acks: dict[str, int], resend: dict | None = None) -> tuple[str, list]:
            self.acked.update(acks)
            self.resend.update(resend or {})
            return self.epoch, self.inbox.pop(job_key, [])

        def get_epoch(self) -> str:
            return self.epoch

        def flag(self, job_key: str, reason: str) -> None:
            if self.flags.get(job_key) != "cancel":  # cancel wins over shutdown
                self.flags[job_key] = reason

        def close(self, job_key: str) -> None:
            self.inbox.pop(job_key, None)
            self.flags.pop(job_key, None)
            self.closed.add(job_key)
            for d in (self.acked, self.resend):
                for k in [k for k in d if k.startswith(job_key + ":")]:
                    del d[k]

        def pending(self, job_key: str) -> int:
            return len(self.inbox.get(job_key, []))

        def pid(self) -> int:
            import os

            return os.getpid()

    return Mailbox


Mailbox = _mailbox_class()
MailboxActor = ray.remote(num_cpus=0, max_restarts=-1, max_task_retries=-1)(Mailbox)


def new_mailbox():
    """A mailbox actor, placed on this (the driver's) node when it is a node of the cluster."""
    try:
        here = ray.get_runtime_context().get_node_id()
        strategy = NodeAffinitySchedulingStrategy(node_id=here, soft=True)
        return MailboxActor.options(scheduling_strategy=strategy).remote()
    except Exception:  # Ray Client: no local node
        return MailboxActor.remote()


class Poster:
    """A task's side. Posts are fire-and-forget (Ray runs one caller's actor calls in order): a task that
    blocked in `ray.get` would lend its CPU to the next task, which makes Ray start extra worker processes on
    a small machine. Replies (stop flag, acknowledgement, resend request) are read from the posts that have
    completed, at no wait. Messages stay in `unacked` until the driver has them."""

    def __init__(self, mailbox, job_key: str, task_key: str):
        self.mailbox, self.job_key, self.task_key = mailbox, job_key, task_key
        self.seq = 0
        self.unacked: dict[int, tuple[str, Any]] = {}
        self.acked = -1
        self.flag: str | None = None
        self.resent = 0  # resend requests honoured (the mailbox restarted and lost what it held)
        self._requests: set[str] = set()
        self._pending: list = []

    def post(self, kind: str, payload: Any = None) -> str | None:
        self.unacked[self.seq] = (kind, payload)
        self._send([(self.seq, kind, payload)])
        self.seq += 1
        self.read()
        return self.flag

    def _send(self, messages: list) -> None:
        self._pending.append(self.mailbox.post.remote(self.job_key, self.task_key, messages))

    def read(self, timeout: float = 0) -> None:
        if not self._pending:
            return
        ready, _ = ray.wait(self._pending, num_returns=len(self._pending), timeout=timeout)
        done = set(ready)
        start = None  # post again from this seq
        for ref in [r for r in self._pending if r in done]:
            flag, acked, request = ray.get(ref)
            self.flag = flag or self.flag
            self.acked = max(self.acked, acked)
            if request is not None and request[0] not in self._requests:
                self._requests.add(request[0])
                start = request[1] if start is None else min(start, request[1])
        self._pending = [r for r in self._pending if r not in done]
        for seq in [s for s in self.unacked if s <= self.acked]:
            del self.unacked[seq]
        if start is not None:  # a new, empty instance: post again what it may have lost
            self.resent += 1
            again = [(s, *m) for s, m in sorted(self.unacked.items()) if s >= start]
            if again:
                self._send(again)

    def settle(self, timeout: float = 10.0) -> list:
        """At the task's end: wait (polling, never blocking in Ray) until the driver has every message, up to
        `timeout`; returns those it still has not acknowledged [(seq, kind, payload)], for the task's result."""
        deadline = time.monotonic() + timeout
        while True:
            self.read()
            if not self.unacked or time.monotonic() > deadline:
                return [(s, *m) for s, m in sorted(self.unacked.items())]
            if not self._pending:
                self._send([])  # an empty post: asks for the acknowledgement
            time.sleep(0.005)


def epoch_of(mailbox) -> str:
    """The mailbox instance's epoch (blocks: for drivers, never for tasks)."""
    return ray.get(mailbox.get_epoch.remote())


class Inbox:
    """The driver's side, for one job: takes what the tasks posted without ever blocking the driver (the
    actor may be restarting), delivers each task's messages once and in order, and acknowledges them.
    `epoch`: the instance the tasks started posting to; a take answered by another asks them to resend."""

    def __init__(self, mailbox, job_key: str, epoch: str):
        self.mailbox, self.job_key = mailbox, job_key
        self.next: dict[str, int] = {}  # task key -> the next seq to deliver
        self.held: dict[str, dict[int, tuple]] = {}  # arrived ahead of a gap
        self.epoch = epoch
        self.restarts = 0
        self._resend: dict[str, tuple[str, int]] | None = None  # to send with the next take
        self._ref = None

    def track(self, task_key: str) -> None:
        self.next[task_key], self.held[task_key] = 0, {}

    def forget(self, task_key: str) -> None:
        self.next.pop(task_key, None)
        self.held.pop(task_key, None)

    def take(self, timeout: float = 0.0) -> list[tuple[str, str, Any]]:
        """[(task_key, kind, payload)] newly delivered; [] while the mailbox does not answer."""
        if self._ref is None:
            acks = {k: n - 1 for k, n in self.next.items() if n}
            self._ref = self.mailbox.take.remote(self.job_key, acks, self._resend)
            self._resend = None
        if not ray.wait([self._ref], timeout=timeout)[0]:
            return []
        ref, self._ref = self._ref, None
        epoch, messages = ray.get(ref)
        if epoch != self.epoch:  # a new instance: what the old one held is gone; the tasks still have it
            self.restarts += 1
            self.epoch = epoch
            self._resend = {k: (epoch, n) for k, n in self.next.items()}
        return self.accept(messages)

    def accept(self, messages) -> list[tuple[str, str, Any]]:
        """Messages (task_key, seq, kind, payload) from the mailbox or a task's result, in any order and with
        copies: those of tracked tasks, each once, in seq order."""
        out = []
        for task_key, seq, kind, payload in messages:
            if task_key not in self.next or seq < self.next[task_key]:
                continue  # a superseded try of a retried task, or a copy
            self.held[task_key][seq] = (kind, payload)
        for task_key, held in self.held.items():
            while self.next[task_key] in held:
                kind, payload = held.pop(self.next[task_key])
                out.append((task_key, kind, payload))
                self.next[task_key] += 1
        return out
