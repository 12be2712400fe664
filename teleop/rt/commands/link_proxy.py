"""`teleop link-proxy --listen HOST:PORT --forward HOST:PORT [impairments]`: the link's impairment proxy
(teleop/link/proxy.py), until SIGINT/SIGTERM or --seconds; then its counts, per direction."""

from __future__ import annotations

import json
import signal
import sys
import time

from teleop.rt.commands.options import address_option, number_option


def register(sub) -> None:
    p = sub.add_parser("link-proxy", help="impairment proxy for the link on loopback: delay, loss, duplicates, "
                                          "reordering, corruption, both directions, seeded")
    p.add_argument("--listen", type=address_option("--listen", allow_port_zero=True), required=True, metavar="HOST:PORT",
                   help="HOST:PORT the client (master) sends to; port 0 picks a free one, printed on stderr (default: none, required)")
    p.add_argument("--forward", type=address_option("--forward"), required=True, metavar="HOST:PORT",
                   help="HOST:PORT of the server (slave); its replies go back to the client (default: none, required)")
    p.add_argument("--delay-ms", type=number_option("--delay-ms", 0, 10000), default=0.0,
                   help="added one-way delay [ms] (default 0)")
    p.add_argument("--jitter-ms", type=number_option("--jitter-ms", 0, 10000), default=0.0,
                   help="uniform extra delay in [0, jitter] [ms] (default 0)")
    for name, what in (("loss", "dropped"), ("duplicate", "sent twice"), ("reorder", "held behind the next one"),
                       ("corrupt", "given one flipped bit")):
        p.add_argument(f"--{name}", type=number_option(f"--{name}", 0, 1), default=0.0,
                       help=f"probability a datagram is {what} (0-1, default 0)")
    p.add_argument("--seed", type=int, default=0, help="seed of the impairments (default 0)")
    p.add_argument("--seconds", type=number_option("--seconds", 0, low_open=True), default=None,
                   help="stop after this long (default: run until SIGINT or SIGTERM)")
    p.add_argument("--json", action="store_true", help="print the counts as exactly one JSON object (default: human-readable)")
    p.set_defaults(func=run)


def run(args) -> int:
    from teleop.errors import ConfigError
    from teleop.link.proxy import Impairment, ImpairmentProxy

    try:
        impairment = Impairment(delay_ms=args.delay_ms, jitter_ms=args.jitter_ms, loss=args.loss,
                                duplicate=args.duplicate, reorder=args.reorder, corrupt=args.corrupt)
    except ValueError as exc:  # the options' sum: each alone was checked by argparse
        raise ConfigError(f"--loss, --duplicate, --reorder, --corrupt: {exc}") from None

    def stop(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, stop)
    try:
        proxy = ImpairmentProxy(args.listen, args.forward, impairment, args.seed)
    except OSError as exc:
        raise ConfigError(f"--listen = {args.listen[0]}:{args.listen[1]}: cannot bind ({exc.strerror})") from None
    with proxy:
        host, port = proxy.address
        print(f"link-proxy: listening on {host}:{port}, forwarding to {args.forward[0]}:{args.forward[1]}",
              file=sys.stderr, flush=True)
        try:
            proxy.run(None if args.seconds is None else time.monotonic_ns() + int(args.seconds * 1e9))
        except KeyboardInterrupt:
            pass
        report = proxy.report()
    if args.json:
        print(json.dumps(report), flush=True)
        return 0
    print(f"link-proxy {report['listen']} -> {report['forward']} (client {report['client']}): "
          f"{report['foreign']} foreign datagrams dropped, {report['in_flight']} in flight at the end")
    for d in ("to_server", "to_client"):
        c = report[d]
        print(f"  {d:9s}  received {c['received']}  sent {c['sent']}  lost {c['lost']}  corrupted {c['corrupted']}  "
              f"reordered {c['reordered']}  duplicated {c['duplicated']}")
    return 0
