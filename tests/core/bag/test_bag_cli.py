"""``exo bag info``, ``exo bag recover`` and ``exo replay``'s option checks, in-process (no ROS here).

Replaying over DDS is tested in tests/nodes/test_replay.py; here: what the commands print, the exit status,
and that every bad input is one line naming the file (and the record) without a traceback.
"""

from __future__ import annotations

import shlex
from pathlib import Path

import pytest
from mcap.writer import Writer as McapWriter

from exo_cli.commands.replay import replay_argv
from exo_cli.main import build_parser, main
from exo_core.bag.cdr import serialize
from exo_core.bag.reader import open_bag
from exo_core.bag.writer import BagWriter

REPO = Path(__file__).resolve().parents[3]
FIXTURE = REPO / "tests" / "fixtures" / "rosbag2" / "cdr_test"
T0 = 1_700_000_000_000_000_000


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    try:
        rc = main(list(argv))
    except SystemExit as exc:  # argparse errors
        rc = int(exc.code or 0)
    out, err = capsys.readouterr()
    return rc, out, err


def one_line_error(err: str, *parts: str) -> None:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    for p in parts:
        assert p in lines[0], (p, lines[0])


def ticks(path: Path, n: int = 300) -> Path:
    with BagWriter(path, chunk_size=512) as w:
        w.add_topic("/tick", "std_msgs/msg/String")
        for i in range(n):
            w.write("/tick", serialize("std_msgs/msg/String", {"data": f"tick {i:04d}"}), T0 + i * 10**7)
    return path


def killed(path: Path) -> Path:
    """A bag as a killed recorder leaves it: the file cut off mid-chunk, no summary, no metadata.yaml."""
    ticks(path)
    mcap = path / f"{path.name}_0.mcap"
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) * 3 // 5])
    (path / "metadata.yaml").unlink()
    return path


def test_info_like_ros2_bag_info(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, err = run(capsys, "bag", "info", str(FIXTURE))
    assert rc == 0 and err == ""
    assert out.splitlines()[0] == "Files:             cdr_test_0.mcap"
    for line in ["Storage id:        mcap", "Duration:          0.151137181s", "Messages:          7",
                 "Topic information: Topic: /array_topic | Type: test_msgs/msg/Arrays | Count: 4 | "
                 "Serialization Format: cdr",
                 "                   Topic: /test_topic | Type: test_msgs/msg/BasicTypes | Count: 3 | "
                 "Serialization Format: cdr"]:
        assert line in out.splitlines(), line
    assert "(1586406456.763032325)" in out and "(1586406456.914169506)" in out  # start, end
    rc, out, _ = run(capsys, "bag", "info", str(FIXTURE / "cdr_test_0.mcap"), "--topic-name")
    assert rc == 0 and out.splitlines() == ["/array_topic", "/test_topic"]


def test_info_shows_a_killed_bag_and_names_recover(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    bag = killed(tmp_path / "rec")
    rc, out, _ = run(capsys, "bag", "info", str(bag))
    assert rc == 0
    assert "Note:              truncated (writer killed?); run `exo bag recover` to repair" in out
    readable = len(list(open_bag(bag, allow_truncated=True).messages()))
    assert f"Messages:          {readable}" in out and 0 < readable < 300


def test_recover_rewrites_a_killed_bag_and_reports_kept_and_lost(tmp_path: Path,
                                                                 capsys: pytest.CaptureFixture[str]) -> None:
    bag = killed(tmp_path / "rec")
    readable = len(list(open_bag(bag, allow_truncated=True).messages()))
    rc, out, err = run(capsys, "bag", "recover", str(bag))
    assert rc == 0 and err == ""
    lines = out.splitlines()
    assert lines[0] == f"{bag}: {readable} messages kept, 1 lost (at least)"
    assert lines[1] == "  no metadata.yaml: written from the files"  # the writer was killed before it
    assert lines[2].startswith(f"  rec_0.mcap: rewritten: {readable} messages kept, ")
    assert "1 cut-off record(s) lost" in lines[2] and lines[2].endswith("original kept as rec_0.mcap.orig")
    assert lines[3].startswith("    bytes ") and "Chunk record cut off by the end of the file" in lines[3]
    assert lines[-1] == "  metadata.yaml rewritten"
    assert (bag / "rec_0.mcap.orig").is_file() and (bag / "metadata.yaml").is_file()
    info = open_bag(bag).info  # complete and indexed now: no allow_truncated needed
    assert info.message_count == readable and not info.truncated
    rc, out, _ = run(capsys, "bag", "recover", str(bag))
    assert rc == 0
    assert out.splitlines()[0] == (f"{bag}: nothing to recover ({readable} messages, all files intact; "
                                   "nothing was changed)")


def test_recover_without_backup(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = killed(tmp_path / "nb")
    rc, out, _ = run(capsys, "bag", "recover", "--no-backup", str(bag))
    assert rc == 0 and "original kept" not in out
    assert sorted(p.name for p in bag.iterdir()) == ["metadata.yaml", "nb_0.mcap"]


def foreign_schema(path: Path) -> Path:
    with open(path, "wb") as f:
        w = McapWriter(f)
        w.start(profile="ros2", library="test")
        sid = w.register_schema("pkg/msg/Thing", "jsonschema", b"{}")
        cid = w.register_channel("/thing", "cdr", sid)
        w.add_message(cid, T0, b"{}", T0)
        w.finish()
    return path


def damaged_summary(path: Path) -> Path:
    ticks(path)
    mcap = path / f"{path.name}_0.mcap"
    data = bytearray(mcap.read_bytes())
    data[-60] ^= 0xFF  # inside the summary section, covered by the footer's CRC
    mcap.write_bytes(bytes(data))
    return mcap


@pytest.mark.parametrize("verb", ["info", "recover"])
def test_foreign_and_corrupt_input_is_one_line_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                      verb: str) -> None:
    (tmp_path / "notes.txt").write_text("not a bag\n")
    zip_file = tmp_path / "x.mcap"
    zip_file.write_bytes(b"PK\x03\x04" + b"\0" * 64)
    cases: list[tuple[Path, tuple[str, ...]]] = [
        (tmp_path / "missing", ("does not exist",)),
        (zip_file, (str(zip_file), "not an MCAP file (bad magic at byte 0)")),
        (foreign_schema(tmp_path / "json.mcap"), ("json.mcap", "Schema record 1 (pkg/msg/Thing)",
                                                  "encoding 'jsonschema'")),
    ]
    if verb == "info":
        cases.append((tmp_path / "notes.txt", ("notes.txt", "bad magic")))
        mcap = damaged_summary(tmp_path / "dmg")
        cases.append((mcap, (str(mcap), "summary section: CRC mismatch")))
    for path, parts in cases:
        rc, out, err = run(capsys, "bag", verb, str(path))
        assert rc == 2 and out == "", (path, out)
        one_line_error(err, *parts)


def test_info_verify_reads_every_chunk_and_names_the_damage(tmp_path: Path,
                                                             capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, err = run(capsys, "bag", "info", "--verify", str(FIXTURE))
    assert rc == 0 and err == "" and out.splitlines()[-1] == "Verified:          every record and CRC intact"
    bag = ticks(tmp_path / "flip")
    mcap = bag / "flip_0.mcap"
    data = bytearray(mcap.read_bytes())
    data[200] ^= 0x01  # inside the first chunk: the summary still reads
    mcap.write_bytes(bytes(data))
    rc, out, err = run(capsys, "bag", "info", str(bag))
    assert rc == 0 and "Messages:          300" in out  # the summary's account, read fast
    rc, out, err = run(capsys, "bag", "info", "--verify", str(bag))
    assert rc == 1 and "Messages:          300" in out
    damage = [line for line in out.splitlines() if line.startswith("Damage:")]
    assert len(damage) == 1 and "CRC does not match its data (damaged chunk)" in damage[0], out
    one_line_error(err, str(bag), f"exo bag recover {bag}")
    rc, out, _ = run(capsys, "bag", "recover", str(bag))
    assert rc == 0 and "1 damaged chunk(s) dropped" in out and "CRC does not match" in out
    rc, out, _ = run(capsys, "bag", "info", "--verify", str(bag))
    assert rc == 0 and "Verified:" in out and "Damage:" not in out
    mcap = damaged_summary(tmp_path / "dmg")  # info alone refuses it; --verify says why, in full
    rc, out, err = run(capsys, "bag", "info", "--verify", str(mcap))
    assert rc == 1 and out.startswith("Damage:") and "summary section: CRC mismatch" in out
    one_line_error(err, f"exo bag recover {mcap}")


def test_garbage_metadata_yaml_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = ticks(tmp_path / "g")
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: [\n  version: {9\n")
    rc, out, err = run(capsys, "bag", "info", str(bag))
    assert rc == 2 and out == ""
    one_line_error(err, "metadata.yaml is not YAML at line ")


def test_bag_without_verb(capsys: pytest.CaptureFixture[str]) -> None:
    rc, _, err = run(capsys, "bag")
    assert rc == 2 and "name a verb: info or recover" in err


# ----------------------------------------------------------------------------- exo replay's options


def argv_of(cmd: str) -> list[str]:
    args = build_parser().parse_args(shlex.split(cmd))
    return replay_argv(args)


def params(argv: list[str]) -> dict[str, str]:
    assert argv[:2] == ["exo replay", "--ros-args"]
    out = {}
    for i, a in enumerate(argv):
        if a == "-p":
            name, _, value = argv[i + 1].partition(":=")
            out[name] = value
    return out


def test_options_become_the_nodes_parameters() -> None:
    p = params(argv_of(f"replay {FIXTURE} -r 2 -l --topics /a b --exclude-topics /c -e '/x.*:y' "
                       "-x '#z' -m /a:=/q --start-offset 0.5 --playback-duration 3 --playback-until-sec 1.5 "
                       "-d 1 -p --clock --qos-profile-overrides-path '' --progress --skip-unknown-types "
                       "--allow-truncated --realtime-priority 5"))
    assert p == {"bag": f'"{FIXTURE}"', "rate": "2.0", "loop": "true", "topics_regex": '"/x.*:y"',
                 "exclude_regex": '"#z"', "start_offset": "0.5", "playback_duration": "3.0",
                 "playback_until_nsec": "1500000000", "delay": "1.0", "start_paused": "true", "clock": "40.0",
                 "skip_unknown_types": "true", "allow_truncated": "true", "progress": '"always"',
                 "realtime_priority": "5", "topics": '["/a", "b"]', "exclude_topics": '["/c"]',
                 "remap": '["/a:=/q"]'}
    assert params(argv_of(f"replay {FIXTURE}")) == {"bag": f'"{FIXTURE}"'}
    assert params(argv_of(f"replay {FIXTURE} --clock 100 --playback-until-nsec 7"))["clock"] == "100.0"
    assert argv_of(f"replay {FIXTURE} --ros-args -r __node:=player")[-2:] == ["-r", "__node:=player"]


@pytest.mark.parametrize(("cmd", "parts"), [
    ("replay B -r 0", ("argument -r/--rate: '0' is not > 0",)),
    ("replay B --rate x", ("argument -r/--rate: 'x' is not a number",)),
    ("replay B --start-offset -1", ("argument --start-offset",)),
    ("replay B --delay nan", ("argument -d/--delay: 'nan' is not a finite number >= 0",)),
    ("replay B --playback-until-sec 1 --playback-until-nsec 2", ("not allowed with argument",)),
    ("replay B --clock 0", ("argument --clock: '0' is not > 0",)),
    ("replay B -e '('", ("topics_regex '(' is not a regular expression",)),
    ("replay B --topics 'a b'", ("topic 'a b' is not a valid ROS topic name",)),
    ("replay B -m /a", ("remap rule '/a' is not of the form old_topic:=new_topic",)),
    ("replay B -m /a:=/b /a:=/c", ("remap rules send /a to both /b and /c",)),
    ("replay B --realtime-priority 100", ("realtime_priority must be in [0, 99]",)),
    ("replay '' ", ("BAG is empty",)),
    ("replay B --qos-profile-overrides-path MISSING", ("QoS override file", "MISSING cannot be read")),
])
def test_bad_options_are_one_line_exit_2_before_ros_starts(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                           cmd: str, parts: tuple[str, ...]) -> None:
    argv = shlex.split(cmd.replace("MISSING", str(tmp_path / "nope.yaml")))
    rc, out, err = run(capsys, *argv)
    assert rc == 2 and out == ""
    one_line_error(err, *(p.replace("MISSING", str(tmp_path / "nope.yaml")) for p in parts))


def test_bad_override_file_names_file_and_topic(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "qos.yaml"
    f.write_text("/tick:\n  history: keep_last\n")
    rc, _, err = run(capsys, "replay", str(FIXTURE), "--qos-profile-overrides-path", str(f))
    assert rc == 2
    one_line_error(err, f"QoS override file {f}: topic /tick: history keep_last needs a depth.")


def test_help_lists_the_rosbag2_options(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, _ = run(capsys, "replay", "--help")
    assert rc == 0
    for opt in ["--rate", "--loop", "--topics", "--exclude-topics", "--topics-regex", "--exclude-regex",
                "--remap", "--start-offset", "--playback-duration", "--playback-until", "--delay",
                "--start-paused", "--clock", "--qos-profile-overrides-path", "--progress",
                "--skip-unknown-types", "--allow-truncated"]:
        assert opt in out, opt
