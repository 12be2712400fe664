"""`teleop bench recorder`: the loop's hand-off to the recorder process at 1 kHz in real time.

A node-sized record (teleop.controllers.node_telemetry, 10 joints) is filled and pushed every millisecond on
absolute deadlines for `seconds`; the push is timed alone (the copy into shared memory and the counter store).
The recorder process writes the MCAP meanwhile. The values are synthetic (smooth signals plus float32 noise), so
the file size is indicative only; the simulation's recording gives the real figure.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from teleop.controllers.node_telemetry import node_schema
from teleop.rt.recorder import Recorder

PERIOD_NS = 1_000_000


def run(seconds: float, n_joints: int = 10) -> dict:
    schema = node_schema("master", n_joints)
    n = int(round(seconds * 1e9 / PERIOD_NS))
    rng = np.random.default_rng(0)
    record = schema.new_record()
    push_ns = np.empty(n, np.int64)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.mcap"
        recorder = Recorder(schema, path).start()
        try:
            t0 = time.monotonic_ns()
            for k in range(n):
                deadline = t0 + k * PERIOD_NS
                while (wait := deadline - time.monotonic_ns()) > 0:
                    time.sleep(wait * 1e-9)
                t = time.monotonic_ns()
                phase = k * 1e-3
                record["cycle"], record["t_ns"] = k, t
                record["/master/joint_state:q_rad"] = np.sin(phase + np.arange(n_joints))
                record["/master/joint_state:current_a"] = rng.standard_normal(n_joints)
                record["/master/wrench:force_n"] = np.cos(phase) + 0.01 * rng.standard_normal(3)
                record["/master/loop:lateness_ns"] = t - deadline
                a = time.perf_counter_ns()
                recorder.push(record)
                push_ns[k] = time.perf_counter_ns() - a
        finally:
            stats = recorder.stop()
        size = path.stat().st_size
    return {"seconds": seconds, "record_bytes": schema.record_dtype.itemsize,
            "push_ns_p50": float(np.percentile(push_ns, 50)), "push_ns_p99": float(np.percentile(push_ns, 99)),
            "push_ns_max": int(push_ns.max()), "records": stats.records, "cycles": stats.cycles,
            "dropped": stats.dropped, "file_mb_per_min_synthetic": round(size / 1e6 * 60.0 / seconds, 2),
            "ok": stats.records == stats.cycles == n and stats.dropped == 0}
