"""``floorcal info LOG.mcap``: what a session log holds."""

from __future__ import annotations

import argparse
import json

from floorcal.cli.console import is_terminal, make_console

METADATA_SHOWN = 400
"""Characters of a metadata record shown on a terminal; off a terminal it is shown whole."""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "info",
        help="list the topics, message counts, time span and metadata of a session log",
        description="List the topics, message counts, time span and metadata of a session log.",
    )
    p.add_argument("log", metavar="LOG.mcap", help="session log")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from rich.table import Table

    from floorcal.log.mcap_io import describe
    from floorcal.log.times import ns_to_seconds

    topics, metadata = describe(args.log)
    console = make_console()
    table = Table(title=str(args.log))
    for column in ("topic", "type", "messages", "rate (Hz)"):
        table.add_column(column, justify="right" if column[0] in "mr" else "left")
    for t in topics:
        span_s = ns_to_seconds(t.last_ns - t.first_ns)
        rate = f"{(t.count - 1) / span_s:.1f}" if t.count > 1 and span_s > 0 else ""
        table.add_row(t.topic, t.type_name, str(t.count), rate)
    console.print(table)
    if topics:
        span = ns_to_seconds(max(t.last_ns for t in topics) - min(t.first_ns for t in topics))
        console.print(f"duration: {span:.1f} s (log time)")
    for name, record in metadata.items():
        text = json.dumps(record)
        if is_terminal() and len(text) > METADATA_SHOWN:
            text = text[: METADATA_SHOWN - 1] + "…"
        console.print(f"metadata {name}: {text}", markup=False)
    return 0
