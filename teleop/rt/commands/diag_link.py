"""`teleop diag link --serve HOST:PORT` (the echo side) and `teleop diag link --peer HOST:PORT [--seconds S]
[--json]`: a 1 kHz round trip with the link's real packets (teleop/rt/link_roundtrip.py), graded as the FCI's
communication test grades: "ok", "warning" (success rate < 0.95) or "insufficient" (< 0.90, exit code 1)."""

from __future__ import annotations

import argparse
import json
import signal
import sys
import time

from teleop.rt.commands.options import address_option, number_option

EXIT_INSUFFICIENT = 1


def register(sub) -> None:
    p = sub.add_parser("link", help="1 kHz round-trip test of the master-slave link with its real packets",
                       description=__doc__.splitlines()[0].replace("`", ""),
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="examples:\n"
                              "  on the slave PC:  teleop diag link --serve 0.0.0.0:47110\n"
                              "  on the master PC: teleop diag link --peer 192.0.2.20:47110 --seconds 30 --json\n"
                              "exit codes: 0 ok or warning, 1 insufficient (success rate < 0.90), 2 usage")
    role = p.add_mutually_exclusive_group(required=True)
    role.add_argument("--serve", type=address_option("--serve", allow_port_zero=True), metavar="HOST:PORT",
                      help="be the echo side, bound here (port 0: a free one, printed on stderr; default: neither, one of --serve/--peer is required)")
    role.add_argument("--peer", type=address_option("--peer"), metavar="HOST:PORT",
                      help="test the link to an echo side at this address (default: neither, one of --serve/--peer is required)")
    p.add_argument("--bind", type=address_option("--bind", allow_port_zero=True), default=("0.0.0.0", 0),
                   metavar="HOST:PORT", help="with --peer: the local address (default 0.0.0.0:0, a free port)")
    p.add_argument("--seconds", type=number_option("--seconds", 0, 3600, low_open=True), default=None,
                   help="with --peer: test duration (default 10); with --serve: stop after this long "
                        "(default: until SIGINT or SIGTERM)")
    p.add_argument("--rate-hz", type=number_option("--rate-hz", 1, 10000), default=1000.0,
                   help="with --peer: packets per second (default 1000)")
    p.add_argument("--key-file", default=None,
                   help="pre-shared key (mode 0600 or stricter): HMAC tags, as the nodes use (default: none, CRC-32)")
    p.add_argument("--json", action="store_true", help="print exactly one JSON object (default: human-readable)")
    p.set_defaults(func=run)


def _tagger(key_file):
    from teleop.link.auth import Tagger, load_key

    return Tagger(load_key(key_file) if key_file else None)


def _open(local, peer, tx, rx, tagger, option: str):
    from teleop.errors import ConfigError
    from teleop.link.endpoint import LinkEndpoint
    from teleop.link.session import LinkSession

    try:
        return LinkEndpoint(local, peer, LinkSession(tx, rx, tagger))
    except OSError as exc:
        raise ConfigError(f"{option} = {local[0]}:{local[1]}: cannot bind ({exc.strerror})") from None


def run(args) -> int:
    return serve(args) if args.serve is not None else test(args)


def test(args) -> int:
    from teleop.link.packets import TYPE_COMMAND, TYPE_FEEDBACK
    from teleop.rt.link_roundtrip import probe

    seconds = 10.0 if args.seconds is None else args.seconds
    period_ns = int(round(1e9 / args.rate_hz))
    with _open(args.bind, args.peer, TYPE_COMMAND, TYPE_FEEDBACK, _tagger(args.key_file), "--bind") as endpoint:
        result = probe(endpoint, max(1, int(round(seconds * 1e9 / period_ns))), period_ns)
    result = {"peer": f"{args.peer[0]}:{args.peer[1]}", "seconds": seconds, "rate_hz": args.rate_hz, **result}
    if args.json:
        print(json.dumps(result))
    else:
        fmt = lambda v: "-" if v is None else f"{v:.0f}"  # noqa: E731
        print(f"link to {result['peer']}: {result['cycles']} cycles at {args.rate_hz:g} Hz, success rate "
              f"{100 * result['success_rate']:.2f} % ({result['lost']} lost, {result['late']} late), round trip "
              f"p50 {fmt(result['rtt_p50_us'])} us, p99 {fmt(result['rtt_p99_us'])} us, max {fmt(result['rtt_max_us'])} us")
        rejected = {k: v for k, v in result["rejected"].items() if v}
        if rejected:
            print("  rejected: " + ", ".join(f"{k} {v}" for k, v in rejected.items()))
        print(f"  grade: {result['grade']} (warning below {95} %, insufficient below {90} %)")
    return EXIT_INSUFFICIENT if result["grade"] == "insufficient" else 0


def serve(args) -> int:
    import select

    from teleop.link.packets import TYPE_COMMAND, TYPE_FEEDBACK
    from teleop.rt.link_roundtrip import serve_once

    def stop(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, stop)
    tagger = _tagger(args.key_file)
    until = None if args.seconds is None else time.monotonic_ns() + int(args.seconds * 1e9)
    answered = 0
    with _open(args.serve, None, TYPE_FEEDBACK, TYPE_COMMAND, tagger, "--serve") as endpoint:
        print(f"diag link: serving on {endpoint.local[0]}:{endpoint.local[1]}", file=sys.stderr, flush=True)
        try:
            while until is None or time.monotonic_ns() < until:
                if select.select((endpoint.fileno(),), (), (), 0.1)[0]:
                    answered += serve_once(endpoint)
        except KeyboardInterrupt:
            pass
        summary = {"serve": f"{endpoint.local[0]}:{endpoint.local[1]}", "answered": answered,
                   "restarts": endpoint.stats.restarts, "rejected": dict(endpoint.stats.rejected),
                   "send_errors": endpoint.send_errors}
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"diag link: answered {answered} packets on {summary['serve']}")
    return 0
