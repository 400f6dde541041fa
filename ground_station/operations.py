"""Ground-station operations over zenoh: upload, start, pause, resume, abort, status."""
from __future__ import annotations

import argparse
import sys


def _not_built(args: argparse.Namespace) -> int:
    print(f"mc-gs {args.command}: not built yet", file=sys.stderr)
    return 2


def add_operation_commands(sub) -> None:
    for name in ("upload", "start", "pause", "resume", "abort", "status"):
        p = sub.add_parser(name)
        p.set_defaults(func=_not_built)
