"""``mc-router``: a zenoh router in a Python session.

The standard ``zenohd`` is a drop-in replacement for multi-host deployments.
"""
from __future__ import annotations

import argparse
import logging
from dataclasses import replace

import zenoh

from .bus import zenoh_config
from .shell import ProcessContext, add_common_options, run_process

log = logging.getLogger(__name__)
DEFAULT_LISTEN = "tcp/127.0.0.1:7447"


def serve(ctx: ProcessContext) -> int:
    opts = replace(ctx.zenoh_options(), mode="router", listen=tuple(ctx.args.listen) or (DEFAULT_LISTEN,),
                   user="", password="")
    with zenoh.open(zenoh_config(opts)) as session:
        session.liveliness().declare_token(ctx.keys.alive("router", session.zid()))
        log.info("router %s listening on %s", session.zid(), ", ".join(opts.listen))
        print(f"mc-router listening on {', '.join(opts.listen)}", flush=True)
        while not ctx.wait(0.2):
            pass
    log.info("router stopped")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="mc-router", description=__doc__.splitlines()[0])
    add_common_options(parser)
    args = parser.parse_args(argv)
    return run_process("router", "0", args, serve)


if __name__ == "__main__":
    raise SystemExit(main())
