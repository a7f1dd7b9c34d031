"""What ``exo replay`` plays and when: a bag's schedule with ``ros2 bag play``'s options (no ROS imports).

The meanings are rosbag2 Jazzy's (``rosbag2_transport::PlayerImpl``, ``ros2bag/verb/play.py``):

* **Selection** (:class:`TopicFilter`, rosbag2's ``allow_topic``): a topic in ``exclude_topics`` or fully
  matching ``exclude_regex`` is never played; otherwise, when ``topics`` or ``regex`` is given, a topic plays
  if it is listed in ``topics`` *or* fully matches ``regex``; with neither, every topic plays. Names are
  the recorded ones (before remapping); a relative name ``a`` means ``/a``.
* **Remapping** (``--remap old:=new``): a recorded topic ``old`` is published as ``new``. Selection, QoS
  overrides and the schedule use the recorded name.
* **Window** (:func:`playback_window`): playback starts at ``start = first log time + start_offset``; with
  ``playback_duration >= 0`` and/or ``playback_until_nsec >= 0`` it stops before the first message later
  than ``until = max(start + duration, until_nsec)`` (a duration of exactly 0 alone plays nothing, as in
  rosbag2). A message *at* ``until`` is played.
* **Timing** (:class:`PlayClock`, rosbag2_cpp's ``TimeControllerClock``): bag time advances at ``rate``
  times steady (monotonic) time; a message is due when bag time reaches its log time. A rate change keeps
  bag time continuous; pause freezes it; :meth:`Player.play_next` publishes the next message at once and
  moves bag time to its log time.
* **Loop** (``loop``): at the end of the window playback starts again at ``start``; bag time (and so
  ``/clock``) jumps *back* to ``start`` (:class:`LoopStart`). ``delay`` is slept (wall time, not scaled by
  the rate) before each pass, as rosbag2 Jazzy does. Unlike rosbag2, whose clock keeps running during the
  delay and jumps back after it, bag time here jumps back at the end of a pass and holds at ``start`` during
  the delay, so ``/clock`` never runs past the window.
* **QoS** (:func:`adapt_recorded_qos`, rosbag2's ``Rosbag2QoS::adapt_offer_to_recorded_offers``): the
  replay offers the recorded profile when all recorded publishers offered the same reliability, durability,
  deadline and liveliness, with history KEEP_LAST 10 (history and depth are not taken from the recording);
  mixed offers fall back to rosbag2's default offer (KEEP_LAST 10, reliable, volatile). An override file
  (``--qos-profile-overrides-path``, :func:`parse_qos_overrides`) replaces the profile of a topic.

:class:`Player` runs a schedule in real time in its own thread: it sleeps until shortly (``spin_margin``)
before each message's due time and busy-waits the rest, and records the lateness of every publish
(:class:`LatenessStats`). Its controls (pause, resume, toggle, rate, play-next, stop) are thread-safe.
"""

from __future__ import annotations

import ctypes
import math
import os
import re
import sys
import threading
import time
from array import array
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from enum import Enum
from typing import Any, Protocol

from exo_core.bag.errors import PlaybackError
from exo_core.bag.names import expand_topic
from exo_core.bag.qos import PublisherQos, adapt_recorded_qos, parse_qos_yaml
from exo_core.bag.reader import TopicInfo
from exo_core.bag.services import is_service_event
from exo_core.common.config import param
from exo_core.common.errors import ExoError

__all__ = [
    "Item",
    "Lateness",
    "LatenessStats",
    "LoopStart",
    "PlayClock",
    "PRELOAD_BYTES",
    "Player",
    "Progress",
    "ReplayConfig",
    "TopicFilter",
    "TopicPlan",
    "Window",
    "plan_topics",
    "playback_window",
    "progress_line",
    "prepare_timing_thread",
    "schedule",
    "validate_replay_config",
]

_NO_LIMIT = -1


class Progress(Enum):
    """When the progress line is written to stderr."""

    AUTO = "auto"  # when stderr is a terminal
    ALWAYS = "always"
    NEVER = "never"  # (not on/off: YAML, and so `-p progress:=on`, reads those as booleans)


@dataclass(frozen=True)
class ReplayConfig:
    """The replay node's scalar parameters (``topics``, ``exclude_topics``, ``remap``: string arrays)."""

    bag: str = param("", "bag to play: a rosbag2 bag directory (split bags included) or a bare .mcap file; "
                         "empty: the node idles")
    rate: float = param(1.0, "playback rate: bag time advances this many times faster than wall time; "
                             "settable while playing (rosbag2's set_rate)", lo=0.0, lo_open=True)
    loop: bool = param(False, "start again at the beginning of the window when it ends; bag time jumps back")
    topics_regex: str = param("", "also play topics fully matching this regular expression (with `topics`: "
                                  "either one admits a topic); empty: no regex")
    exclude_regex: str = param("", "never play topics fully matching this regular expression; empty: none")
    start_offset: float = param(0.0, "start this far into the bag (after its first message)", "s", lo=0.0)
    playback_duration: float = param(-1.0, "stop after this much bag time from the start; negative: no limit",
                                     "s")
    playback_until_nsec: int = param(-1, "stop after this bag time (ns since the epoch; with "
                                         "playback_duration the later one wins); negative: no limit", "ns")
    delay: float = param(0.0, "wall time to wait before each pass (not scaled by the rate)", "s", lo=0.0)
    start_paused: bool = param(False, "start paused: wait for resume or play_next")
    clock: float = param(0.0, "publish bag time on /clock at this frequency; 0: no /clock", "Hz", lo=0.0)
    qos_profile_overrides_path: str = param("", "YAML file of QoS profiles by recorded topic name "
                                                "(ros2 bag play's format); empty: none")
    skip_unknown_types: bool = param(False, "skip topics whose message package is not installed (a warning) "
                                            "instead of refusing to play")
    allow_truncated: bool = param(False, "play the intact part of a truncated bag (writer killed) instead of "
                                         "refusing it")
    progress: Progress = param(Progress.AUTO, "progress line on stderr: auto (when stderr is a terminal), "
                                              "always or never")
    spin_margin: float = param(0.0003, "busy-wait this long before each due time instead of sleeping",
                               "s", lo=0.0, hi=0.1)
    realtime_priority: int = param(0, "run the timing loop with SCHED_FIFO at this priority (needs "
                                      "CAP_SYS_NICE or an rtprio limit); 0: normal scheduling", lo=0, hi=99)
    stats_file: str = param("", "write the lateness statistics (JSON) here at exit; empty: none")


def validate_replay_config(cfg: ReplayConfig) -> list[str]:
    """Cross-field and text checks of a :class:`ReplayConfig`: one sentence per problem."""
    problems = []
    for name in ("topics_regex", "exclude_regex"):
        problem = _regex_problem(name, getattr(cfg, name))
        if problem:
            problems.append(problem)
    return problems


def _regex_problem(name: str, text: str) -> str:
    try:
        re.compile(text)
    except re.error as exc:
        return f"{name} {text!r} is not a regular expression ({exc})."
    return ""


# ------------------------------------------------------------------------------------ selection


@dataclass(frozen=True)
class TopicFilter:
    """Which recorded topics play (rosbag2's ``allow_topic``; see the module doc)."""

    topics: tuple[str, ...] = ()
    exclude_topics: tuple[str, ...] = ()
    regex: str = ""
    exclude_regex: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "topics", tuple(expand_topic(t) for t in self.topics))
        object.__setattr__(self, "exclude_topics", tuple(expand_topic(t, "excluded topic")
                                                         for t in self.exclude_topics))
        for name, text in (("topics regex", self.regex), ("exclude regex", self.exclude_regex)):
            problem = _regex_problem(name, text)
            if problem:
                raise PlaybackError(problem)

    def allows(self, topic: str) -> bool:
        """True if recorded topic ``topic`` is played."""
        if topic in self.exclude_topics:
            return False
        if self.exclude_regex and re.fullmatch(self.exclude_regex, topic):
            return False
        if self.topics or self.regex:
            if topic in self.topics:
                return True
            return bool(self.regex) and re.fullmatch(self.regex, topic) is not None
        return True


# ------------------------------------------------------------------------------------------- plan


@dataclass(frozen=True)
class TopicPlan:
    """One recorded topic that plays: its output name (after remapping), type, offered QoS, message count."""

    topic: str
    output: str
    type: str
    qos: PublisherQos
    qos_note: str
    count: int


def plan_topics(topics: Iterable[TopicInfo], selection: TopicFilter = TopicFilter(),
                remaps: Mapping[str, str] | None = None,
                overrides: Mapping[str, PublisherQos] | None = None) -> tuple[list[TopicPlan], list[str]]:
    """The topics that play, with their publishers' names and QoS; and warnings (one sentence each).

    Raises PlaybackError when two topics of different types would be published on one name.
    """
    remaps = dict(remaps or {})
    overrides = dict(overrides or {})
    plans: list[TopicPlan] = []
    warnings: list[str] = []
    names = set()
    services = []
    for t in topics:
        names.add(t.name)
        if not selection.allows(t.name):
            continue
        if is_service_event(t.name, t.type):
            services.append(t.name)
            continue
        if t.name in overrides:
            qos, note = overrides[t.name], "QoS override"
        else:
            try:
                qos, note = adapt_recorded_qos(parse_qos_yaml(t.qos_yaml))
            except ExoError as exc:
                qos, note = PublisherQos(), f"unreadable recorded QoS ({exc}): rosbag2's default offer"
        if note.startswith("recorded publishers"):
            warnings.append(f"{t.name}: {note}.")
        plans.append(TopicPlan(t.name, remaps.get(t.name, t.name), t.type, qos, note, t.message_count))
    by_output: dict[str, TopicPlan] = {}
    for p in plans:
        other = by_output.setdefault(p.output, p)
        if other.type != p.type:
            raise PlaybackError(f"{other.topic} ({other.type}) and {p.topic} ({p.type}) would both be "
                                f"published on {p.output}; a topic has one type.")
    if services:
        warnings.append(f"service events are not replayed: skipped {', '.join(services)}.")
    for name in sorted(set(remaps) - names):
        warnings.append(f"remap source {name} is not a topic of the bag.")
    for name in sorted(set(overrides) - names):
        warnings.append(f"QoS override for {name}, which is not a topic of the bag.")
    for name in sorted(set(selection.topics) - names):
        warnings.append(f"requested topic {name} is not in the bag.")
    return plans, warnings


# ----------------------------------------------------------------------------------------- window


@dataclass(frozen=True)
class Window:
    """The part of the bag that plays: ``start_ns`` up to ``until_ns`` (both inclusive; -1: to the end)."""

    start_ns: int
    until_ns: int = _NO_LIMIT

    def stops_at(self, t_ns: int) -> bool:
        """True if a message at log time ``t_ns`` is past the window (rosbag2 shall_stop_at_timestamp)."""
        return self.until_ns == 0 or (self.until_ns > _NO_LIMIT and t_ns > self.until_ns)


def playback_window(bag_start_ns: int, cfg: ReplayConfig) -> Window:
    """The window of a bag whose first message is at ``bag_start_ns`` (see the module doc)."""
    start = bag_start_ns + round(cfg.start_offset * 1e9)
    duration = cfg.playback_duration
    if duration < 0 and cfg.playback_until_nsec < 0:
        return Window(start)
    from_duration = _NO_LIMIT
    if duration >= 0:
        from_duration = 0 if duration == 0 else start + round(duration * 1e9)
    return Window(start, max(from_duration, cfg.playback_until_nsec))


# --------------------------------------------------------------------------------------- schedule


class RecordSource(Protocol):
    """What :func:`schedule` reads (an :class:`exo_core.bag.reader.Bag`)."""

    def records(self, topics: Iterable[str] | None = None, *, start_ns: int | None = None,
                end_ns: int | None = None) -> Iterator[Any]: ...


@dataclass(frozen=True)
class LoopStart:
    """A pass begins: bag time jumps to ``start_ns`` (back, from the second pass on) after ``delay_ns``."""

    loop: int
    start_ns: int
    delay_ns: int


@dataclass(frozen=True, slots=True)
class Item:
    """One message to publish: ``index`` within its pass, log time, topics, CDR bytes."""

    index: int
    time_ns: int
    topic: str  # recorded name
    output: str  # published name
    data: bytes


Event = LoopStart | Item
PRELOAD_BYTES = 64 * 2**20


def schedule(bag: RecordSource, plans: Sequence[TopicPlan], window: Window, *, loop: bool = False,
             delay: float = 0.0, preload_bytes: int = PRELOAD_BYTES) -> Iterator[Event]:
    """A playback's events: a :class:`LoopStart` before each pass, then its :class:`Item` in log-time order.

    With ``loop`` the passes repeat forever (a window holding no message plays once). Each pass is read
    before its LoopStart, up to ``preload_bytes`` of message data, and the rest while it plays; a pass that
    fits is kept and played from memory in later loops. So the bag is not read between the publishes of
    a bag that fits, and reading never delays the first messages of a pass.
    """
    outputs = {p.topic: p.output for p in plans}
    delay_ns = round(delay * 1e9)
    end = None if window.until_ns < 0 else window.until_ns + 1

    def read() -> Iterator[Item]:
        if not outputs or window.until_ns == 0:
            return
        for n, r in enumerate(bag.records(list(outputs), start_ns=window.start_ns, end_ns=end)):
            if window.stops_at(r.log_time_ns):
                return
            yield Item(n, r.log_time_ns, r.topic, outputs[r.topic], r.data)

    kept: list[Item] | None = None
    n_loop = 0
    while True:
        rest: Iterator[Item] = iter(())
        if kept is not None:
            head = kept
        else:
            rest, head, size = read(), [], 0
            for it in rest:
                head.append(it)
                size += len(it.data)
                if size >= preload_bytes:
                    break
            else:
                kept = head
        yield LoopStart(n_loop, window.start_ns, delay_ns)
        yield from head
        n = len(head)
        for it in rest:
            yield it
            n += 1
        if not loop or n == 0:
            return
        n_loop += 1


# ------------------------------------------------------------------------------------------ clock


class PlayClock:
    """Bag time as a function of steady time (rosbag2_cpp's ``TimeControllerClock``); not thread-safe.

    ``bag = ref_bag + (steady - ref_steady) * rate`` while running; paused or held, bag time stands still.
    ``held`` is internal (the delay before a pass), ``paused`` the user's pause.
    """

    def __init__(self, start_ns: int, steady_ns: int, rate: float = 1.0, paused: bool = False) -> None:
        self._check_rate(rate)
        self.rate = float(rate)
        self.paused = paused
        self.held = False
        self._ref_bag = start_ns
        self._ref_steady = steady_ns

    @staticmethod
    def _check_rate(rate: float) -> None:
        if not (isinstance(rate, int | float) and math.isfinite(rate) and rate > 0):
            raise PlaybackError(f"rate must be a finite number > 0, got {rate!r}.")

    @property
    def running(self) -> bool:
        return not (self.paused or self.held)

    def now(self, steady_ns: int) -> int:
        """Bag time (ns) at steady time ``steady_ns``."""
        if not self.running:
            return self._ref_bag
        return self._ref_bag + round((steady_ns - self._ref_steady) * self.rate)

    def steady_at(self, bag_ns: int) -> int | None:
        """The steady time at which bag time reaches ``bag_ns`` (None while stopped)."""
        if not self.running:
            return None
        return self._ref_steady + math.ceil((bag_ns - self._ref_bag) / self.rate)

    def _rebase(self, steady_ns: int) -> None:
        self._ref_bag, self._ref_steady = self.now(steady_ns), steady_ns

    def set_rate(self, rate: float, steady_ns: int) -> None:
        """Change the rate; bag time is continuous."""
        self._check_rate(rate)
        self._rebase(steady_ns)
        self.rate = float(rate)

    def pause(self, steady_ns: int) -> None:
        self._rebase(steady_ns)
        self.paused = True

    def resume(self, steady_ns: int) -> None:
        self._rebase(steady_ns)
        self.paused = False

    def hold(self, held: bool, steady_ns: int) -> None:
        self._rebase(steady_ns)
        self.held = held

    def jump(self, bag_ns: int, steady_ns: int) -> None:
        """Set bag time to ``bag_ns`` now (backwards at a loop, forwards after play-next)."""
        self._ref_bag, self._ref_steady = bag_ns, steady_ns


# ----------------------------------------------------------------------------------------- player


@dataclass(frozen=True)
class LatenessStats:
    """Lateness of the timed publishes (publish call minus due time), in ns; ``count`` publishes."""

    count: int
    p50_ns: int
    p99_ns: int
    max_ns: int
    min_ns: int

    @staticmethod
    def of(samples: Sequence[int]) -> LatenessStats:
        if not samples:
            return LatenessStats(0, 0, 0, 0, 0)
        s = sorted(samples)

        def pct(q: float) -> int:
            return s[min(len(s) - 1, max(0, math.ceil(q * len(s)) - 1))]

        return LatenessStats(len(s), pct(0.5), pct(0.99), s[-1], s[0])

    def format(self) -> str:
        if not self.count:
            return "lateness: no timed publish"
        return (f"lateness over {self.count} timed publishes: p50 {self.p50_ns / 1e6:.3f} ms, "
                f"p99 {self.p99_ns / 1e6:.3f} ms, max {self.max_ns / 1e6:.3f} ms")


class Lateness:
    """Lateness samples in 1 us bins up to 100 ms (bounded memory for endless loops); exact count, min, max.

    Percentiles are bin upper edges (1 us resolution); above 100 ms they are reported as the maximum.
    """

    BIN_NS = 1000
    BINS = 100_000

    def __init__(self) -> None:
        self.bins: array[int] = array("q", bytes(8 * self.BINS))
        self.count = self.over = 0
        self.min_ns = self.max_ns = 0

    def add(self, late_ns: int) -> None:
        i = late_ns // self.BIN_NS
        if i >= self.BINS:
            self.over += 1
        else:
            self.bins[max(i, 0)] += 1
        if not self.count or late_ns < self.min_ns:
            self.min_ns = late_ns
        if not self.count or late_ns > self.max_ns:
            self.max_ns = late_ns
        self.count += 1

    def stats(self) -> LatenessStats:
        if not self.count:
            return LatenessStats(0, 0, 0, 0, 0)

        def pct(q: float) -> int:
            rank = max(1, math.ceil(q * self.count))
            seen = 0
            for i, n in enumerate(self.bins):
                seen += n
                if seen >= rank:
                    return min((i + 1) * self.BIN_NS, self.max_ns)
            return self.max_ns

        return LatenessStats(self.count, pct(0.5), pct(0.99), self.max_ns, self.min_ns)


@dataclass
class _Control:
    epoch: int = 0  # bumped by every control: a running wait recomputes its deadline
    stopped: bool = False
    done: bool = False
    next_wanted: int = 0  # play_next requests not yet served
    next_result: list[Item | None] = field(default_factory=list)


class Player:
    """Runs the events of :func:`schedule` in real time, calling ``publish(item)`` for each message.

    :meth:`run` blocks (run it in a thread of its own); the controls may be called from any thread.
    ``now_ns`` is the steady clock (``time.monotonic_ns``). Lateness (publish call minus due time) is
    recorded for every message published by the timing loop (not those of :meth:`play_next`).
    """

    def __init__(self, events: Iterable[Event], publish: Callable[[Item], Any], *, start_ns: int,
                 rate: float = 1.0, start_paused: bool = False, spin_margin: float = 0.002,
                 now_ns: Callable[[], int] = time.monotonic_ns) -> None:
        self._events = iter(events)
        self._publish = publish
        self._now = now_ns
        self._spin_ns = max(0, round(spin_margin * 1e9))
        self._cond = threading.Condition()
        self._ctl = _Control()
        self.clock = PlayClock(start_ns, now_ns(), rate, start_paused)
        self.clock.held = True  # until the first pass begins: bag time stands at start_ns exactly
        self.lateness = Lateness()
        self.published = 0
        self.first_publish_ns = self.last_publish_ns = 0  # steady times of the first and last publish
        self.loop = 0
        self.last_item: Item | None = None
        self.error: BaseException | None = None

    # -- controls (any thread)
    def _changed(self) -> None:
        self._ctl.epoch += 1
        self._cond.notify_all()

    @property
    def paused(self) -> bool:
        with self._cond:
            return self.clock.paused

    @property
    def rate(self) -> float:
        with self._cond:
            return self.clock.rate

    @property
    def done(self) -> bool:
        """True once playback has ended (end of the window, stop, or an error)."""
        with self._cond:
            return self._ctl.done

    def bag_time(self) -> int:
        """The current bag time (ns): what ``/clock`` shows."""
        with self._cond:
            return self.clock.now(self._now())

    def pause(self) -> bool:
        """Pause; False if already paused."""
        with self._cond:
            if self.clock.paused:
                return False
            self.clock.pause(self._now())
            self._changed()
            return True

    def resume(self) -> bool:
        """Resume; False if not paused."""
        with self._cond:
            if not self.clock.paused:
                return False
            self.clock.resume(self._now())
            self._changed()
            return True

    def toggle_paused(self) -> bool:
        """Pause if running, resume if paused; returns the new paused state."""
        with self._cond:
            if self.clock.paused:
                self.clock.resume(self._now())
            else:
                self.clock.pause(self._now())
            self._changed()
            return self.clock.paused

    def set_rate(self, rate: float) -> bool:
        """Change the rate while playing; False (rate unchanged) unless ``rate`` is finite and > 0."""
        with self._cond:
            try:
                self.clock.set_rate(rate, self._now())
            except PlaybackError:
                return False
            self._changed()
            return True

    def play_next(self, timeout: float | None = None) -> Item | None:
        """While paused: publish the next message now and move bag time to it; the item, or None (not
        paused, nothing left, stopped, or no answer within ``timeout`` s)."""
        with self._cond:
            if not self.clock.paused or self._ctl.done:
                return None
            self._ctl.next_wanted += 1
            self._changed()
            ok = self._cond.wait_for(lambda: self._ctl.next_result or self._ctl.done, timeout)
            if ok and self._ctl.next_result:
                return self._ctl.next_result.pop(0)
            if self._ctl.next_wanted:
                self._ctl.next_wanted -= 1
            return None

    def stop(self) -> None:
        """End playback (run returns after the message being published, if any)."""
        with self._cond:
            self._ctl.stopped = True
            self._changed()

    def stats(self) -> LatenessStats:
        return self.lateness.stats()

    # -- the timing loop (one thread)
    def run(self) -> None:
        """Play every event; returns at the end, after :meth:`stop`, or with ``error`` set (and re-raised)."""
        try:
            for ev in self._events:
                if isinstance(ev, LoopStart):
                    if not self._begin_pass(ev):
                        break
                elif not self._play(ev):
                    break
        except BaseException as exc:
            self.error = exc
            raise
        finally:
            with self._cond:
                self._ctl.done = True
                self.clock.hold(True, self._now())  # bag time stays where playback ended
                self._changed()

    def _begin_pass(self, ev: LoopStart) -> bool:
        with self._cond:
            self.loop = ev.loop
            now = self._now()
            self.clock.hold(True, now)  # held first, then set: /clock shows start_ns, never a step past it
            self.clock.jump(ev.start_ns, now)
            wake = self._now() + ev.delay_ns
            while not self._ctl.stopped and self._now() < wake:
                self._cond.wait((wake - self._now()) / 1e9)
            self.clock.hold(False, self._now())
            self._changed()
            return not self._ctl.stopped

    def _play(self, item: Item) -> bool:
        while True:
            with self._cond:
                while True:
                    ctl = self._ctl
                    if ctl.stopped:
                        return False
                    if self.clock.paused:
                        if ctl.next_wanted:
                            ctl.next_wanted -= 1
                            self._emit(item)
                            self.clock.jump(item.time_ns, self._now())
                            ctl.next_result.append(item)
                            self._changed()
                            return True
                        self._cond.wait()
                        continue
                    due = self.clock.steady_at(item.time_ns)
                    assert due is not None
                    left = due - self._now()
                    if left <= self._spin_ns:
                        break
                    self._cond.wait((left - self._spin_ns) / 1e9)
                epoch = ctl.epoch
            # Busy-wait the last spin_margin outside the lock; a control meanwhile restarts the wait.
            while self._now() < due and self._ctl.epoch == epoch:
                time.sleep(0)
            if self._ctl.epoch != epoch:
                continue
            late = self._now() - due
            self._emit(item)
            self.lateness.add(late)
            return True

    def _emit(self, item: Item) -> None:
        self._publish(item)
        self.last_publish_ns = self._now()
        if not self.published:
            self.first_publish_ns = self.last_publish_ns
        self.published += 1
        self.last_item = item

    def status(self) -> str:
        """``RUNNING``, ``PAUSED``, ``DELAYED`` (waiting for a pass) or ``DONE``."""
        with self._cond:
            if self._ctl.done:
                return "DONE"
            return "PAUSED" if self.clock.paused else "DELAYED" if self.clock.held else "RUNNING"


def progress_line(player: Player, window_start_ns: int, end_ns: int) -> str:
    """The progress line: status, bag time (s since the epoch), position in the window, pass, rate, count."""
    now = player.bag_time()
    t = f"{now // 1_000_000_000}.{now % 1_000_000_000:09d}"
    pos = (now - window_start_ns) / 1e9
    total = max(0, end_ns - window_start_ns) / 1e9
    return (f"[{player.status()}]  Bag Time {t}  Duration {pos:.3f}/{total:.3f}  Pass {player.loop + 1}  "
            f"Rate {player.rate:g}  Published {player.published}")


_PR_SET_TIMERSLACK = 29
TIMER_SLACK_NS = 1000  # instead of Linux's default 50 us: sleeps end closer to their deadline


def prepare_timing_thread(realtime_priority: int = 0) -> list[str]:
    """Tune the calling thread for the timing loop; returns warnings (one sentence each).

    On Linux the thread's timer slack is set to 1 us, and with ``realtime_priority`` > 0 it is moved to
    SCHED_FIFO at that priority: under CPU contention a normally scheduled thread can wait several
    milliseconds for a core after its sleep ends (see bench/bench_replay.py); a SCHED_FIFO thread preempts
    normal ones at once. Without the permission the thread keeps normal scheduling (a warning).
    """
    warnings = []
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_TIMERSLACK, TIMER_SLACK_NS, 0, 0, 0)
        except (OSError, AttributeError):
            pass
    if realtime_priority > 0:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(realtime_priority))
        except (OSError, AttributeError) as exc:
            reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
            warnings.append(f"realtime_priority {realtime_priority}: SCHED_FIFO refused ({reason}); the "
                            "timing loop runs with normal scheduling.")
    return warnings
