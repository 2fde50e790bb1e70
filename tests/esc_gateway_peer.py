"""A gateway process for the two-process ESC test, in real time: waits until all six ESCs are heard
(NodeStatus), sends PWM for --duration seconds, listens --listen seconds more, prints JSON.

    python tests/esc_gateway_peer.py --interface udp_multicast --channel 239.74.163.2 --duration 2 --pwm 1900,...
"""

from __future__ import annotations

import argparse
import json
import socket
import sys
import time

from cuv_hil.clock import MonotonicClock
from cuv_hil.esc.bus import open_bus
from cuv_hil.esc.gateway import EscGateway
from cuv_hil.esc.params import BusParams, GatewayParams


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--interface", required=True)
    parser.add_argument("--channel", required=True)
    parser.add_argument("--duration", type=float, required=True)
    parser.add_argument("--pwm", required=True, help="six comma-separated widths in µs")
    parser.add_argument("--rate-hz", type=float, default=100.0)
    parser.add_argument("--listen", type=float, default=1.0, help="seconds of listening after the last command")
    parser.add_argument("--ready-timeout", type=float, default=30.0, help="give up if the ESCs are not heard by then")
    parser.add_argument("--garbage-port", type=int, help="also send a non-CAN datagram to the group on this port "
                                                         "every 10th command (a hostile peer on the bus)")
    args = parser.parse_args()
    pwm = [float(p) for p in args.pwm.split(",")]
    bus = open_bus(BusParams(interface=args.interface, channel=args.channel))
    gateway = EscGateway(GatewayParams(), bus)
    clock = MonotonicClock()
    period_ns = int(1e9 / args.rate_hz)
    hostile = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    hostile.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 1)
    sent = 0
    out: dict = {}
    try:
        give_up = clock.now_ns() + int(args.ready_timeout * 1e9)
        while len(gateway.node_statuses) < 6:
            if clock.now_ns() > give_up:
                json.dump({"error": "ESCs not heard", "counters": gateway.counters}, sys.stdout)
                return 3
            gateway.poll(clock.now_ns())
            time.sleep(0.01)
        for phase, seconds, send in (("commanded", args.duration, True), ("after", args.listen, False)):
            end = clock.now_ns() + int(seconds * 1e9)
            next_ns = clock.now_ns()
            while next_ns < end:
                now = clock.now_ns()
                if send:
                    gateway.send_pwm(pwm, now)
                    sent += 1
                    if args.garbage_port and sent % 10 == 0:
                        hostile.sendto(bytes([sent % 256]) * (1 + sent % 40), (args.channel, args.garbage_port))
                gateway.poll(now)
                next_ns += period_ns
                time.sleep(max(0.0, (next_ns - clock.now_ns()) / 1e9))
            out[phase] = [None if r is None else {"source_node_id": r.source_node_id, **r.status._asdict()}
                          for r in gateway.statuses]
    finally:
        bus.shutdown()
        hostile.close()
    out["counters"] = gateway.counters
    out["node_statuses"] = {str(k): v._asdict() for k, v in gateway.node_statuses.items()}
    json.dump(out, sys.stdout)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
