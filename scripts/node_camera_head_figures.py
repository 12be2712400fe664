"""The slave node's camera-head figures and what the head adds to its cycle: `teleop sim-hw slave` and
`teleop slave` as processes (the rig of tests/test_node_camera_head.py: the cross-process CAN stand-in, the
master's commands from this process carrying a scripted head motion sampled at 100 Hz), once without and once
with `[hardware.camera_head]`, per arm transport. Run from the clone's root:

    PYTHONPATH=. .venv/bin/python scripts/node_camera_head_figures.py [--seconds S] [--head-motion NAME]

Prints one JSON object per run: the transport, whether the head was there, the report's camera_head and loop.
"""

import argparse
import json
import tempfile
import time
from pathlib import Path

from teleop.sim_hw.head_motion import SCRIPTS, HeadMotion
from tests.node_rigs import NodeRig, ScriptedHead


def run(transport: str, camera_head: bool, seconds: float, motion: str) -> dict:
    with tempfile.TemporaryDirectory() as folder:
        rig = NodeRig(Path(folder), "slave", transport=transport, camera_head=camera_head)
        try:
            rig.wait_ready()
            rig.responder.run(0.3)
            rig.responder.head = ScriptedHead(HeadMotion(motion), time.monotonic_ns())
            rig.responder.run(seconds)
            rig.stop()
            r = rig.report or {}
            return {"transport": transport, "camera_head": camera_head, "report_camera_head": r.get("camera_head"),
                    "loop": r.get("loop"), "faults": r.get("faults")}
        finally:
            rig.close()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=6.0, help="the head motion's run [s] (default 6)")
    p.add_argument("--head-motion", choices=SCRIPTS, default="quick-turns", help="default quick-turns")
    args = p.parse_args()
    for transport in ("can", "io_board"):
        for head in (False, True):
            print(json.dumps(run(transport, head, args.seconds, args.head_motion)), flush=True)


if __name__ == "__main__":
    main()
