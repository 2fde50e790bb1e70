"""The floor's far end: bare pymavlink, answers each HIL_SENSOR with a SERVO_OUTPUT_RAW.

``python -m cuv_hil.analysis.benchmarks._mavlink_echo PORT COUNT``: listens on
127.0.0.1:PORT, answers COUNT HIL_SENSOR messages, exits (or after 30 s of silence).
Nothing of cuv_hil's link code is used: this is what any pymavlink peer costs.
"""

from __future__ import annotations

import os
import sys

os.environ.setdefault("MAVLINK20", "1")  # before mavutil: MAVLink 2, as our links speak

from pymavlink import mavutil  # noqa: E402


def main(port: int, count: int) -> int:
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=1, source_component=1)
    pwm = [1500] * 16
    answered = 0
    while answered < count:
        msg = conn.recv_match(type="HIL_SENSOR", blocking=True, timeout=30)
        if msg is None:
            return 1
        conn.mav.servo_output_raw_send(msg.time_usec & 0xFFFFFFFF, 0, *pwm)
        answered += 1
    return 0


if __name__ == "__main__":
    sys.exit(main(int(sys.argv[1]), int(sys.argv[2])))
