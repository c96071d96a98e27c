"""A Zenoh router for astc-swarm runs across machines (there is no zenohd here).

A Python session opened in router mode is a full Zenoh router.  This one
listens on explicit endpoints, has multicast scouting off, and runs until
SIGTERM or SIGINT, closing its session on the way out.

    python docker/router.py --listen tcp/0.0.0.0:7447
    ASTC_ROUTER_LISTEN=tcp/0.0.0.0:7447 python docker/router.py

Clients (the coordinator with ``--connect`` and every agent) then connect to
``tcp/<this host>:7447``.  ``--zenoh-config FILE`` adds a JSON5 Zenoh config
(TLS, user/password) as the base; mode, endpoints and scouting set here win.
"""
from __future__ import annotations

import argparse
import os
import signal
import sys
from pathlib import Path

DEFAULT_LISTEN = "tcp/0.0.0.0:7447"


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="astc-router", description=__doc__.splitlines()[0])
    ap.add_argument("--listen", action="append", metavar="ENDPOINT",
                    help="endpoint to listen on, repeatable (default: $ASTC_ROUTER_LISTEN, "
                         f"comma-separated, else {DEFAULT_LISTEN})")
    ap.add_argument("--zenoh-config", type=Path, metavar="FILE",
                    help="a Zenoh JSON5 config file (default: $ASTC_ROUTER_CONFIG)")
    args = ap.parse_args(argv)
    if not args.listen:
        env = os.environ.get("ASTC_ROUTER_LISTEN", "")
        args.listen = [e.strip() for e in env.split(",") if e.strip()] or [DEFAULT_LISTEN]
    if args.zenoh_config is None and os.environ.get("ASTC_ROUTER_CONFIG"):
        args.zenoh_config = Path(os.environ["ASTC_ROUTER_CONFIG"])
    if args.zenoh_config is not None and not args.zenoh_config.is_file():
        ap.error(f"{args.zenoh_config}: no such file")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    import zenoh

    from protocol.zenoh_bus import zenoh_config

    # Block the stop signals before Zenoh starts its threads (they inherit
    # the mask), then take them synchronously with sigwait: no race between
    # a check and a sleep.  The no-op handlers only keep the disposition off
    # SIG_DFL: as PID 1 in a container, the kernel drops such signals.
    stop_signals = {signal.SIGTERM, signal.SIGINT}
    for sig in stop_signals:
        signal.signal(sig, lambda *_: None)
    signal.pthread_sigmask(signal.SIG_BLOCK, stop_signals)
    # The same settings as the coordinator's own hub: router mode, explicit
    # endpoints, no multicast scouting, no scouting delay.
    conf = zenoh_config(mode="router", listen=args.listen, config_file=args.zenoh_config)
    try:
        session = zenoh.open(conf)
    except zenoh.ZError as e:
        print(f"astc-router: cannot open the router on {args.listen}: {e}", file=sys.stderr)
        return 1
    try:
        print(f"astc-router: listening on {', '.join(args.listen)} (zid {session.zid()})",
              file=sys.stderr, flush=True)
        sig = signal.sigwait(stop_signals)
        print(f"astc-router: {signal.Signals(sig).name}, stopping", file=sys.stderr, flush=True)
        return 0
    finally:
        session.close()


if __name__ == "__main__":
    sys.exit(main())
