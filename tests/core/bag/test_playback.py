"""exo_core.bag.playback: the replay schedule with ``ros2 bag play``'s meanings (no ROS here).

Selection, remapping, the window (offset, duration, until), loops with bag time going back, the clock
(rate, rate changes mid-play, pause, jumps), QoS adaptation and overrides, and the threaded Player's
controls. Player tests run in real time at high rates and assert order and counts, never durations.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from exo_core.bag.cdr import serialize
from exo_core.bag.errors import PlaybackError
from exo_core.bag.names import expand_topic, parse_remaps
from exo_core.bag.playback import (
    Item,
    Lateness,
    LatenessStats,
    LoopStart,
    PlayClock,
    Player,
    ReplayConfig,
    TopicFilter,
    Window,
    plan_topics,
    playback_window,
    progress_line,
    schedule,
    validate_replay_config,
)
from exo_core.bag.qos import (
    DEFAULT_DEPTH,
    PublisherQos,
    QosProfile,
    QosTime,
    adapt_recorded_qos,
    load_qos_overrides,
    parse_qos_overrides,
    qos_yaml,
)
from exo_core.bag.reader import TopicInfo, open_bag
from exo_core.bag.writer import BagWriter
from exo_core.common.errors import ExoError

REPO = Path(__file__).resolve().parents[3]
FIXTURE = REPO / "tests" / "fixtures" / "rosbag2" / "cdr_test"
T0 = 1_700_000_000_000_000_000
MS = 1_000_000
LATCHED = qos_yaml(QosProfile(history="keep_last", depth=1, durability="transient_local"))


def string(text: str) -> bytes:
    return serialize("std_msgs/msg/String", {"data": text})


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """/a every 10 ms (0..90 ms), /b every 25 ms (5..80 ms), /latched once at 0 (transient local)."""
    path = tmp_path_factory.mktemp("playback") / "bag"
    with BagWriter(path, chunk_size=256) as w:
        w.add_topic("/a", "std_msgs/msg/String")
        w.add_topic("/b", "std_msgs/msg/String")
        w.add_topic("/latched", "std_msgs/msg/String", LATCHED)
        w.write("/latched", string("latched"), T0)
        for i in range(10):
            w.write("/a", string(f"a{i}"), T0 + i * 10 * MS)
        for i in range(4):
            w.write("/b", string(f"b{i}"), T0 + 5 * MS + i * 25 * MS)
    return open_bag(path)


def items(events: Iterator[Any]) -> list[Item]:
    return [e for e in events if isinstance(e, Item)]


def played(bag: Any, cfg: ReplayConfig | None = None, selection: TopicFilter | None = None,
           remaps: dict[str, str] | None = None) -> list[tuple[str, int]]:
    plans, _ = plan_topics(bag.info.topics, selection or TopicFilter(), remaps)
    window = playback_window(bag.info.start_ns, cfg or ReplayConfig())
    return [(i.output, (i.time_ns - T0) // MS) for i in items(schedule(bag, plans, window))]


# ------------------------------------------------------------------------------- names, selection


def test_topic_names_are_expanded_and_checked() -> None:
    assert expand_topic("a/b") == "/a/b" and expand_topic("/x") == "/x"
    for bad in ["", "/", "~/a", "a//b", "1a", "a b", "/a/__b"]:
        with pytest.raises(PlaybackError, match="topic"):
            expand_topic(bad)


def test_remap_rules() -> None:
    assert parse_remaps(["a:=/x/y", "/b:=c"]) == {"/a": "/x/y", "/b": "/c"}
    assert parse_remaps(["/a:=/x", "/a:=/x"]) == {"/a": "/x"}
    with pytest.raises(PlaybackError, match=r"remap rule 'a=b' is not of the form old_topic:=new_topic\."):
        parse_remaps(["a=b"])
    with pytest.raises(PlaybackError, match="sends? /a to both /x and /y"):
        parse_remaps(["/a:=/x", "/a:=/y"])
    with pytest.raises(PlaybackError, match="remap target"):
        parse_remaps(["/a:=b c"])


@pytest.mark.parametrize(("selection", "expected"), [
    (TopicFilter(), {"/a", "/ab", "/b/c", "/x"}),
    (TopicFilter(topics=("/a", "x")), {"/a", "/x"}),
    (TopicFilter(regex="/a"), {"/a"}),  # a full match, as std::regex_match: /ab does not match /a
    (TopicFilter(regex="/a.*"), {"/a", "/ab"}),
    (TopicFilter(topics=("/x",), regex="/a.*"), {"/a", "/ab", "/x"}),  # list or regex admits a topic
    (TopicFilter(exclude_topics=("/a",)), {"/ab", "/b/c", "/x"}),
    (TopicFilter(topics=("/a", "/x"), exclude_topics=("/a",)), {"/x"}),  # exclusion wins
    (TopicFilter(regex="/.*", exclude_regex="/a.*"), {"/b/c", "/x"}),
    (TopicFilter(exclude_regex="/b"), {"/a", "/ab", "/b/c", "/x"}),  # full match again
])
def test_selection_has_rosbag2s_meaning(selection: TopicFilter, expected: set[str]) -> None:
    assert {t for t in ["/a", "/ab", "/b/c", "/x"] if selection.allows(t)} == expected


def test_bad_regex_is_one_sentence() -> None:
    with pytest.raises(PlaybackError, match=r"exclude regex '\(' is not a regular expression"):
        TopicFilter(exclude_regex="(")
    cfg = ReplayConfig(bag="", topics_regex="[")
    assert validate_replay_config(cfg) == [
        "topics_regex '[' is not a regular expression (unterminated character set at position 0)."]


# ----------------------------------------------------------------------------------------- window


def test_everything_plays_in_log_time_order(bag: Any) -> None:
    got = played(bag)
    assert [t for _, t in got] == sorted(t for _, t in got)
    assert len(got) == 15 and got[:3] == [("/latched", 0), ("/a", 0), ("/b", 5)]


def test_start_offset_duration_and_until(bag: Any) -> None:
    assert played(bag, ReplayConfig(start_offset=0.05))[0] == ("/a", 50)  # a message at the start plays
    assert played(bag, ReplayConfig(start_offset=0.051))[0] == ("/b", 55)
    # duration counts from the start (bag time); a message exactly at the end plays
    cfg = ReplayConfig(start_offset=0.02, playback_duration=0.03)
    assert [t for _, t in played(bag, cfg)] == [20, 30, 30, 40, 50]
    until = T0 + 30 * MS
    assert [t for _, t in played(bag, ReplayConfig(playback_until_nsec=until))] == [0, 0, 5, 10, 20, 30, 30]
    # with both, the later end wins
    both = ReplayConfig(playback_duration=0.01, playback_until_nsec=until)
    assert played(bag, both) == played(bag, ReplayConfig(playback_until_nsec=until))
    assert played(bag, ReplayConfig(playback_duration=0.0)) == []  # rosbag2: duration 0 plays nothing
    assert played(bag, ReplayConfig(start_offset=1.0)) == []


def test_window() -> None:
    assert playback_window(T0, ReplayConfig()) == Window(T0, -1)
    window = playback_window(T0, ReplayConfig(start_offset=1.5, playback_duration=2.0))
    assert window == Window(T0 + 1_500_000_000, T0 + 3_500_000_000)
    w = Window(T0, T0 + 10)
    assert not w.stops_at(T0 + 10) and w.stops_at(T0 + 11)
    assert Window(T0, 0).stops_at(T0) and not Window(T0).stops_at(2**62)


def test_filters_and_remaps_in_the_schedule(bag: Any) -> None:
    got = played(bag, selection=TopicFilter(topics=("/b",), regex="/lat.*"), remaps={"/b": "/renamed"})
    assert [o for o, _ in got] == ["/latched"] + ["/renamed"] * 4


def test_remapping_two_types_onto_one_name_is_refused() -> None:
    topics = [TopicInfo("/a", "std_msgs/msg/String", 1, "cdr", "", ""),
              TopicInfo("/b", "std_msgs/msg/Bool", 1, "cdr", "", "")]
    with pytest.raises(PlaybackError, match=r"/a \(std_msgs/msg/String\) and /b \(std_msgs/msg/Bool\) would"):
        plan_topics(topics, remaps={"/b": "/a"})
    plans, warnings = plan_topics(topics, TopicFilter(topics=("/a", "/nope")), {"/zz": "/y"},
                                  {"/q": PublisherQos()})
    assert [p.topic for p in plans] == ["/a"]
    assert warnings == ["remap source /zz is not a topic of the bag.",
                        "QoS override for /q, which is not a topic of the bag.",
                        "requested topic /nope is not in the bag."]


# ------------------------------------------------------------------------------------------- loop


def test_loop_repeats_the_window_with_a_jump_back_before_each_pass(bag: Any) -> None:
    plans, _ = plan_topics(bag.info.topics, TopicFilter(topics=("/a",)))
    window = playback_window(bag.info.start_ns, ReplayConfig(start_offset=0.02, playback_duration=0.02))
    events = schedule(bag, plans, window, loop=True, delay=0.25)
    first = [next(events) for _ in range(9)]
    assert first[0] == LoopStart(0, T0 + 20 * MS, 250_000_000)
    assert first[4] == LoopStart(1, T0 + 20 * MS, 250_000_000)
    assert first[8] == LoopStart(2, T0 + 20 * MS, 250_000_000)
    times = [(e.index, (e.time_ns - T0) // MS) for e in first if isinstance(e, Item)]
    assert times == [(0, 20), (1, 30), (2, 40), (0, 20), (1, 30), (2, 40)]


@pytest.mark.parametrize("preload", [0, 100, 10**9])
def test_preloading_does_not_change_the_schedule(bag: Any, preload: int) -> None:
    plans, _ = plan_topics(bag.info.topics)
    window = playback_window(bag.info.start_ns, ReplayConfig())
    events = schedule(bag, plans, window, loop=True, preload_bytes=preload)
    got = [next(events) for _ in range(3 * 16)]
    one = [LoopStart(0, T0, 0), *items(schedule(bag, plans, window))]
    assert got == [*one, LoopStart(1, T0, 0), *one[1:], LoopStart(2, T0, 0), *one[1:]]


def test_loop_over_an_empty_window_plays_once(bag: Any) -> None:
    plans, _ = plan_topics(bag.info.topics)
    events = list(schedule(bag, plans, playback_window(bag.info.start_ns, ReplayConfig(start_offset=5.0)),
                           loop=True))
    assert events == [LoopStart(0, T0 + 5_000_000_000, 0)]


# ------------------------------------------------------------------------------------------ clock


def test_clock_rate_pause_and_jumps() -> None:
    c = PlayClock(T0, steady_ns=1000, rate=2.0)
    assert c.now(1000 + 5 * MS) == T0 + 10 * MS
    assert c.steady_at(T0 + 10 * MS) == 1000 + 5 * MS
    c.set_rate(0.5, 1000 + 5 * MS)  # rate change mid-play: bag time is continuous
    assert c.now(1000 + 5 * MS) == T0 + 10 * MS
    assert c.steady_at(T0 + 20 * MS) == 1000 + 25 * MS  # the rest is half as fast
    c.pause(1000 + 25 * MS)
    assert c.now(10**12) == T0 + 20 * MS and c.steady_at(T0 + 30 * MS) is None
    c.resume(10**12)
    assert c.now(10**12 + 2 * MS) == T0 + 21 * MS
    c.jump(T0, 10**12 + 2 * MS)  # a loop: bag time goes back
    assert c.now(10**12 + 4 * MS) == T0 + MS
    c.hold(True, 10**12 + 4 * MS)
    assert c.now(10**13) == T0 + MS and not c.running
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(PlaybackError, match="rate must be a finite number > 0"):
            c.set_rate(bad, 0)


def test_lateness_histogram_matches_exact_percentiles() -> None:
    samples = [(i * 7919) % 3_000_000 for i in range(5000)] + [250_000_000, -5]
    h = Lateness()
    for x in samples:
        h.add(x)
    exact, binned = LatenessStats.of(samples), h.stats()
    assert (binned.count, binned.max_ns, binned.min_ns) == (exact.count, exact.max_ns, exact.min_ns)
    assert 0 <= binned.p50_ns - exact.p50_ns <= 1000 and 0 <= binned.p99_ns - exact.p99_ns <= 1000
    assert Lateness().stats() == LatenessStats(0, 0, 0, 0, 0)


def test_lateness_stats() -> None:
    s = LatenessStats.of(list(range(1, 101)))
    assert (s.count, s.p50_ns, s.p99_ns, s.max_ns, s.min_ns) == (100, 50, 99, 100, 1)
    assert LatenessStats.of([]).format() == "lateness: no timed publish"
    assert "p50 0.000 ms, p99 0.000 ms, max 0.000 ms" in s.format()


# ------------------------------------------------------------------------------------------ player


class Recorder:
    """The publish callback: what was published, with the player's bag time at that moment."""

    def __init__(self) -> None:
        self.player: Player | None = None
        self.log: list[tuple[int, str, int, int]] = []  # (loop, output, log time, bag time at publish)
        self.event = threading.Event()

    def __call__(self, item: Item) -> None:
        assert self.player is not None
        p = self.player
        self.log.append((p.loop, item.output, item.time_ns, p.clock.now(p._now())))
        self.event.set()


def make_player(bag: Any, cfg: ReplayConfig, selection: TopicFilter | None = None) -> tuple[Player, Recorder]:
    plans, _ = plan_topics(bag.info.topics, selection or TopicFilter())
    window = playback_window(bag.info.start_ns, cfg)
    rec = Recorder()
    events = schedule(bag, plans, window, loop=cfg.loop, delay=cfg.delay)
    player = Player(events, rec, start_ns=window.start_ns, rate=cfg.rate, start_paused=cfg.start_paused,
                    spin_margin=cfg.spin_margin)
    rec.player = player
    return player, rec


def run_in_thread(player: Player) -> threading.Thread:
    t = threading.Thread(target=player.run, daemon=True)
    t.start()
    return t


def test_player_publishes_every_message_in_order_and_measures_lateness(bag: Any) -> None:
    player, rec = make_player(bag, ReplayConfig(rate=20.0))
    player.run()
    assert [(o, (t - T0) // MS) for _, o, t, _ in rec.log] == played(bag)
    assert all(bag_t >= t for _, _, t, bag_t in rec.log)  # nothing goes out before it is due
    assert player.stats().count == 15 and player.done and player.status() == "DONE"


def test_loop_makes_bag_time_go_back_at_each_pass(bag: Any) -> None:
    cfg = ReplayConfig(rate=50.0, loop=True, playback_duration=0.03)
    player, rec = make_player(bag, cfg, TopicFilter(topics=("/a",)))
    t = run_in_thread(player)
    while len(rec.log) < 12:
        rec.event.wait(5.0)
        rec.event.clear()
    player.stop()
    t.join(5.0)
    passes = [(lp, (tt - T0) // MS) for lp, _, tt, _ in rec.log[:12]]
    assert passes == [(lp, ms) for lp in range(3) for ms in (0, 10, 20, 30)]
    bag_times = [b for *_, b in rec.log[:12]]
    backwards = [i for i in range(1, 12) if bag_times[i] < bag_times[i - 1]]
    assert backwards == [4, 8]  # exactly at the start of each new pass


def test_start_paused_then_play_next_then_resume(bag: Any) -> None:
    player, rec = make_player(bag, ReplayConfig(rate=20.0, start_paused=True))
    t = run_in_thread(player)
    assert player.paused and not rec.log
    first = player.play_next(5.0)
    second = player.play_next(5.0)
    assert first is not None and second is not None
    assert [(o, (tt - T0) // MS) for _, o, tt, _ in rec.log] == played(bag)[:2]
    assert player.bag_time() == second.time_ns  # play_next moves bag time to the message
    assert player.stats().count == 0  # play_next publishes are not timed
    assert player.pause() is False and player.resume() is True and player.resume() is False
    assert player.play_next(0.1) is None  # not paused
    t.join(10.0)
    assert len(rec.log) == 15 and player.done
    assert player.play_next(0.1) is None and not player.set_rate(0.0)


def test_pause_toggle_and_rate_changes_while_playing(bag: Any) -> None:
    player, rec = make_player(bag, ReplayConfig(rate=1.0), TopicFilter(topics=("/a",)))
    t = run_in_thread(player)
    rec.event.wait(5.0)
    assert player.toggle_paused() is True and player.paused
    n = len(rec.log)
    assert player.set_rate(200.0) and player.rate == 200.0
    assert len(rec.log) <= n + 1  # at most the one being published when the pause came
    assert player.toggle_paused() is False
    t.join(10.0)
    assert [(tt - T0) // MS for _, _, tt, _ in rec.log] == list(range(0, 100, 10))


def test_rate_change_while_running_keeps_order_and_never_plays_early(bag: Any) -> None:
    player, rec = make_player(bag, ReplayConfig(rate=0.5), TopicFilter(topics=("/a",)))
    t = run_in_thread(player)
    rec.event.wait(5.0)  # the first message (at 0) is out; the next is due 20 ms later at rate 0.5
    assert player.set_rate(100.0) and not player.set_rate(-1.0) and player.rate == 100.0
    t.join(10.0)
    assert [(tt - T0) // MS for _, _, tt, _ in rec.log] == list(range(0, 100, 10))
    assert all(bag_t >= tt for _, _, tt, bag_t in rec.log)


def test_split_bag_plays_in_time_order(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "split", chunk_size=256, max_file_size=2048) as w:
        w.add_topic("/a", "std_msgs/msg/String")
        w.add_topic("/b", "std_msgs/msg/String")
        for i in range(200):
            w.write("/a" if i % 3 else "/b", string(f"m{i}"), T0 + (199 - i if i % 2 else i) * MS)
    split = open_bag(tmp_path / "split")
    assert len(split.files) > 2
    got = played(split)
    assert len(got) == 200 and [t for _, t in got] == sorted(t for _, t in got)


def test_stop_during_the_delay(bag: Any) -> None:
    player, rec = make_player(bag, ReplayConfig(delay=30.0))
    t = run_in_thread(player)
    threading.Event().wait(0.05)
    assert player.status() == "DELAYED" and player.bag_time() == bag.info.start_ns  # held at the start
    player.stop()
    t.join(5.0)
    assert not t.is_alive() and not rec.log and player.status() == "DONE"


def test_progress_line(bag: Any) -> None:
    player, _ = make_player(bag, ReplayConfig(rate=50.0))
    player.run()
    line = progress_line(player, bag.info.start_ns, bag.info.end_ns)
    assert line.startswith("[DONE]  Bag Time 1700000000.") and "Pass 1  Rate 50  Published 15" in line


def test_clock_never_shows_a_time_past_the_start_before_playing_nor_steps_back() -> None:
    """/clock before and at the start of a pass shows the window's start exactly, and bag time never goes
    back within a pass (issue 16: it started 27-41 us ahead, then stepped back to the start)."""
    steady = [10**9]

    def now_ns() -> int:  # every read of the steady clock takes 30 us
        steady[0] += 30_000
        return steady[0]

    seen: list[int] = []
    events = [LoopStart(0, T0, 2 * MS)] + [Item(i, T0 + i * MS, "/a", "/a", b"") for i in range(5)]
    player = Player(events, lambda item: seen.append(player.bag_time()), start_ns=T0, now_ns=now_ns,
                    spin_margin=0.0)
    assert player.bag_time() == T0
    player.run()
    assert seen == sorted(seen) and seen[0] >= T0 and len(seen) == 5


def test_a_publish_error_ends_the_run() -> None:
    def fail(item: Item) -> None:
        raise RuntimeError("boom")

    events = [LoopStart(0, T0, 0), Item(0, T0, "/a", "/a", b"")]
    player = Player(events, fail, start_ns=T0)
    with pytest.raises(RuntimeError, match="boom"):
        player.run()
    assert player.done and isinstance(player.error, RuntimeError)


# -------------------------------------------------------------------------------------------- QoS


def test_recorded_qos_is_adapted_as_rosbag2_does() -> None:
    latched = QosProfile(history="keep_last", depth=1, durability="transient_local", reliability="reliable")
    qos, note = adapt_recorded_qos([latched, latched])
    assert note == "" and qos == PublisherQos(durability="transient_local", liveliness="automatic")
    assert qos.depth == DEFAULT_DEPTH and qos.latched
    assert qos.describe() == "reliable, transient_local, keep_last 10"
    best = QosProfile(reliability="best_effort", deadline=QosTime(0, 5_000_000))
    assert adapt_recorded_qos([best])[0] == PublisherQos(reliability="best_effort", deadline_ns=5_000_000,
                                                   liveliness="automatic")
    qos, note = adapt_recorded_qos([latched, best])
    assert qos == PublisherQos() and note.startswith("recorded publishers offered different QoS")
    assert adapt_recorded_qos([])[0] == PublisherQos()
    # the graph's "unknown" and rmw's infinite durations become rclpy defaults
    unknown = QosProfile(liveliness="unknown", lifespan=QosTime(2147483647, 4294967295))
    assert adapt_recorded_qos([unknown])[0] == PublisherQos(liveliness="system_default", lifespan_ns=0)


def test_real_rosbag2_fixture_qos() -> None:
    fixture = open_bag(FIXTURE)
    plans, warnings = plan_topics(fixture.info.topics)
    assert warnings == [] and {p.topic: p.qos.describe() for p in plans} == {
        "/array_topic": "reliable, transient_local, keep_last 10",
        "/test_topic": "reliable, transient_local, keep_last 10"}


def test_qos_overrides(tmp_path: Path) -> None:
    doc = {"/a": {"history": "keep_all", "reliability": "best_effort"},
           "b": {"depth": 3, "durability": "transient_local", "deadline": {"sec": 1, "nsec": 5},
                 "avoid_ros_namespace_conventions": True}}
    got = parse_qos_overrides(doc)
    assert got == {"/a": PublisherQos(history="keep_all", reliability="best_effort"),
                   "/b": PublisherQos(depth=3, durability="transient_local", deadline_ns=1_000_000_005,
                                      avoid_ros_namespace_conventions=True)}
    topics = [TopicInfo("/a", "std_msgs/msg/String", 1, "cdr", LATCHED, "")]
    plans, _ = plan_topics(topics, overrides=got)
    assert plans[0].qos == got["/a"] and plans[0].qos_note == "QoS override"
    bad = {
        "history and/or depth": {"/a": {"reliability": "reliable"}},
        "keep_last needs a depth": {"/a": {"history": "keep_last"}},
        "reliability 'sometimes' is not one of": {"/a": {"depth": 1, "reliability": "sometimes"}},
        "'colour' is not a QoS policy": {"/a": {"depth": 1, "colour": "red"}},
        "depth must be a non-negative integer": {"/a": {"depth": -1}},
        "lifespan must be a mapping with integer sec and nsec": {"/a": {"depth": 1, "lifespan": {"sec": 1}}},
        "deadline may not be negative": {"/a": {"depth": 1, "deadline": {"sec": -1, "nsec": 0}}},
        "must map topic names to QoS profiles": ["/a"],
        "topic /a must map QoS policy names": {"/a": 3},
    }
    for message, d in bad.items():
        with pytest.raises(PlaybackError, match=message):
            parse_qos_overrides(d)
    f = tmp_path / "qos.yaml"
    f.write_text("/a:\n  history: keep_last\n  depth: 2\n")
    assert load_qos_overrides(f) == {"/a": PublisherQos(depth=2)}
    f.write_text("/a: [\n")
    with pytest.raises(PlaybackError, match=r"QoS override file .*qos.yaml is not valid YAML at line 2"):
        load_qos_overrides(f)
    with pytest.raises(PlaybackError, match=r"QoS override file .*missing.yaml cannot be read"):
        load_qos_overrides(tmp_path / "missing.yaml")
    f.write_text("/a:\n  depth: x\n")
    with pytest.raises(ExoError, match=r"QoS override file .*qos.yaml: topic /a: depth must be"):
        load_qos_overrides(f)
