"""``exo bag info BAG`` and ``exo bag recover BAG``: inspect and repair rosbag2 MCAP bags.

``exo bag info`` prints what ``ros2 bag info`` shows (from the summaries: fast); a truncated bag (writer
killed) is shown as far as it is readable, with a note naming ``exo bag recover``; ``--verify`` reads every
record and chunk CRC and lists what is damaged (status 1 if anything is). ``exo bag recover`` rewrites the
files that are not intact with every chunk whose CRC holds, reports what it kept and what it dropped and
why, and leaves an intact bag byte for byte (``--reindex``: rebuild metadata.yaml anyway, like
``ros2 bag reindex``, keeping the old one).
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from exo_core.bag.errors import BagError, CorruptBagError, TruncatedBagError
from exo_core.bag.reader import open_bag
from exo_core.bag.recover import RecoverReport, recover, verify


def add_parsers(sub: Any) -> None:
    """Register ``exo bag {info,recover}`` on the ``exo`` subparsers object."""
    bag = sub.add_parser("bag", help="inspect and repair bags (exo bag info|recover BAG)",
                         description="Inspect and repair rosbag2 MCAP bags.")
    verbs = bag.add_subparsers(dest="bag_command", metavar="VERB", parser_class=type(bag))
    i = verbs.add_parser("info", help="what a bag holds (like ros2 bag info)",
                         description="Duration, start and end, messages per topic, types, size and storage.")
    i.add_argument("bag", metavar="BAG", help="bag directory or .mcap file")
    i.add_argument("--topic-name", action="store_true", help="print only the topic names")
    i.add_argument("--verify", action="store_true",
                   help="read every record and check every chunk's CRC; list what is damaged (status 1)")
    i.set_defaults(func=cmd_info)
    r = verbs.add_parser("recover", help="rewrite a killed or damaged bag into complete, indexed files",
                         description="Rewrite every file that is not intact with all its intact chunks (the "
                                     "original kept as FILE.orig) and metadata.yaml if it no longer agrees "
                                     "(kept as metadata.yaml.orig); an intact bag is left as it is.")
    r.add_argument("bag", metavar="BAG", help="bag directory or .mcap file")
    r.add_argument("--no-backup", action="store_true",
                   help="do not keep the damaged originals (FILE.orig, metadata.yaml.orig)")
    r.add_argument("--reindex", action="store_true",
                   help="rebuild metadata.yaml from the files even if nothing else changes (like ros2 bag "
                        "reindex; the old one is kept as metadata.yaml.orig, with what the files cannot "
                        "give: QoS profiles, custom_data, ros_distro)")
    r.set_defaults(func=cmd_recover)
    bag.set_defaults(func=lambda args: _usage(bag))


def _usage(parser: argparse.ArgumentParser) -> int:
    parser.print_usage(sys.stderr)
    print(f"{parser.prog}: error: name a verb: info or recover", file=sys.stderr)
    return 2


def cmd_info(args: argparse.Namespace) -> int:
    """``exo bag info``: 0, also for a truncated bag (shown as far as readable); 2 for a foreign file;
    with ``--verify`` 1 when anything is damaged (each damage on a line of its own)."""
    damage = verify(args.bag) if args.verify else []
    try:
        bag = open_bag(args.bag)
    except TruncatedBagError:
        bag = open_bag(args.bag, allow_truncated=True)
    except CorruptBagError:
        if not damage:
            raise
        bag = None  # the summary cannot be read: the verification says why
    if bag is not None and args.topic_name:
        print("\n".join(t.name for t in bag.info.topics))
    elif bag is not None:
        print(bag.info.format(bag.services()))
    if args.verify:
        lab = "{:<19}".format
        lines = [lab("Damage:") + d for d in damage] or [lab("Verified:") + "every record and CRC intact"]
        print("\n".join(lines))
        if damage:
            print(f"{args.bag}: damaged: `exo bag recover {args.bag}` keeps every intact chunk",
                  file=sys.stderr)
    return 1 if damage else 0


def recover_text(report: RecoverReport) -> str:
    """What ``exo bag recover`` prints: totals, then one line per file."""
    if not report.changed:
        lines = [f"{report.path}: nothing to recover ({report.messages_kept} messages, all files intact; "
                 "nothing was changed)"]
    else:
        lines = [f"{report.path}: {report.messages_kept} messages kept, "
                 f"{report.messages_lost} lost (at least)"]
    lines += [f"  {n}" for n in report.notes]
    for f in report.files:
        if f.was_complete:
            lines.append(f"  {f.path.name}: complete, left as it was ({f.messages_kept} messages)")
            continue
        parts = [f"{f.messages_kept} messages kept"]
        if f.messages_salvaged:
            parts.append(f"{f.messages_salvaged} of them from the cut-off last chunk")
        parts.append(f"{f.messages_lost} cut-off record(s) lost")
        if f.chunks_dropped:
            parts.append(f"{f.chunks_dropped} damaged chunk(s) dropped")
        if f.bytes_discarded:
            parts.append(f"{f.bytes_discarded} bytes of damaged tail discarded")
        kept = f"; original kept as {f.backup.name}" if f.backup else ""
        lines.append(f"  {f.path.name}: rewritten: {', '.join(parts)}{kept}")
        lines += [f"    {d}" for d in f.damage]
    if report.metadata_written:
        kept = f" (the old one kept as {report.metadata_backup.name})" if report.metadata_backup else ""
        lines.append(f"  metadata.yaml rewritten{kept}")
    return "\n".join(lines)


def cmd_recover(args: argparse.Namespace) -> int:
    """``exo bag recover``: 0 when the bag is complete afterwards; 2 for input that is no MCAP bag."""
    try:
        report = recover(args.bag, keep_original=not args.no_backup, reindex=args.reindex)
    except OSError as exc:
        raise BagError(f"cannot recover {args.bag}: {exc.strerror or exc}") from None
    print(recover_text(report))
    return 0
