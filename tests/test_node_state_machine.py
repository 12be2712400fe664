"""The cores' state machine (DESIGN.md section 8), the same suite on both sides: every arrow, the refused ones, one
event line naming the cause, and a fault from bad data rather than an exception out of step()."""

import numpy as np
import pytest

from teleop.controllers.messages import STATUS_FAULT
from teleop.controllers.node_state import TRANSITIONS, NodeState
from teleop.controllers.side_core import CoreOrderError
from teleop.controllers.side_io import CoreRequests

from core_helpers import engage_requests, home_q, make_core, peer_for, sensing

S = NodeState
SIDES = ("master", "slave")


class Driver:
    """A core stepped cycle by cycle at a fixed pose, every arrow it takes collected."""

    def __init__(self, side: str):
        self.core = make_core(side)
        self.q = home_q(self.core)
        self.k = 0
        self.arrows: set[tuple[NodeState, NodeState]] = set()

    def configure(self):
        self.core.configure(sensing(0, self.q))
        self.arrows.add((S.INIT, S.CONFIGURED))

    def step(self, requests=None, peer="auto", **sense):
        self.k += 1
        core = self.core
        if peer == "auto":
            peer = peer_for(core)
        before = core.state
        out = core.step(sensing(self.k, sense.pop("q", self.q), **sense), peer,
                        requests if requests is not None else engage_requests(core))
        if out.state != before:
            assert out.event.startswith(f"{core.side}: {before.name} -> ") and "\n" not in out.event
            # a cycle may take two arrows (powered, then engaged): both are listed in the line
            for part in out.event.split(": ", 1)[1].split("; "):
                a, b = part.split(": ", 1)[0].split(" -> ")
                self.arrows.add((S[a], S[b]))
        return out

    def engaged(self):
        self.configure()
        for _ in range(5):
            out = self.step()
        assert out.state == S.ENGAGED, out.event
        return out


@pytest.fixture(params=SIDES)
def side(request):
    return request.param


def test_every_arrow_of_the_diagram_is_taken_and_nothing_else(side):
    d = Driver(side)
    with pytest.raises(CoreOrderError, match="before configure"):
        d.core.step(sensing(0, d.q), None, CoreRequests())
    d.configure()
    out = d.step(peer=None, powered=False)  # CONFIGURED holds until power comes
    assert out.state == S.CONFIGURED and out.event == "" and out.power
    out = d.step(peer=None, powered=False, fault="drive 3: EMCY 0x2310 over-current")
    assert out.state == S.FAULT and "drive 3: EMCY 0x2310" in out.event
    out = d.step(requests=CoreRequests(reset=True), peer=None, powered=False)  # reset without power: back to CONFIGURED
    assert out.state == S.CONFIGURED and "reset" in out.event
    d.step(requests=CoreRequests(), peer=None)  # powered, nothing engages
    assert d.core.state == S.READY
    for _ in range(4):
        out = d.step()
    assert out.state == S.ENGAGED
    out = d.step(requests=CoreRequests(fault="overrun run of 12 cycles"))
    assert out.state == S.FAULT and "overrun run of 12 cycles" in out.event
    out = d.step(requests=CoreRequests(reset=True))
    assert out.state in (S.READY, S.ENGAGED)
    for _ in range(3):
        out = d.step()
    assert out.state == S.ENGAGED
    # release: the master's operator lets go, the slave's master sends engage off
    release = CoreRequests(engage=False)
    for _ in range(3):
        out = d.step(requests=release, peer=peer_for(d.core, engage=False))
    assert out.state == S.READY
    out = d.step(q=d.q + np.nan)  # READY -> FAULT on bad data
    assert out.state == S.FAULT
    d.step(requests=CoreRequests(reset=True))
    for _ in range(3):
        d.step()
    assert d.core.state == S.ENGAGED
    out = d.step(requests=CoreRequests(stop=True))
    assert out.state == S.STOPPING and "stop requested" in out.event
    # the arrows into STOPPING from the other states, each on a fresh core
    for state_setup in ("configured", "ready", "fault"):
        e = Driver(side)
        e.configure()
        if state_setup == "ready":
            e.step(requests=CoreRequests(), peer=None)
        elif state_setup == "fault":
            e.step(requests=CoreRequests(fault="x"), peer=None)
        assert e.step(requests=CoreRequests(stop=True)).state == S.STOPPING
        d.arrows |= e.arrows
    c = Driver(side)
    c.configure()
    c.step(requests=CoreRequests(fault="x"), peer=None, powered=False)  # CONFIGURED -> FAULT
    d.arrows |= c.arrows
    assert d.arrows == TRANSITIONS


def test_refused_requests_leave_the_state_and_say_why(side):
    d = Driver(side)
    out = d.engaged()
    out = d.step(requests=CoreRequests(reset=True, engage=side == "master"))
    assert out.state == S.ENGAGED and "reset refused in ENGAGED" in out.event
    out = d.step(fault="jr3: saturated")
    assert out.state == S.FAULT
    out = d.step(requests=CoreRequests(reset=True), fault="jr3: saturated")  # the cause persists
    assert out.state == S.FAULT and out.event == f"{side}: reset refused, the fault persists: jr3: saturated"
    # a second fault while in FAULT is no new event, and engage does not leave FAULT
    assert d.step(requests=CoreRequests(engage=True), fault="another").event == ""
    assert d.core.state == S.FAULT
    d.step(requests=CoreRequests(stop=True))
    for requests in (CoreRequests(reset=True), CoreRequests(engage=True), CoreRequests(fault="late")):
        out = d.step(requests=requests)
        assert out.state == S.STOPPING and out.event == ""  # STOPPING is final
    with pytest.raises(CoreOrderError, match="only in INIT"):
        d.core.configure(sensing(0, d.q))


def test_configure_refuses_a_pose_that_is_not_finite(side):
    core = make_core(side)
    with pytest.raises(CoreOrderError, match="finite joint positions"):
        core.configure(sensing(0, home_q(core) * np.nan))
    assert core.state == S.INIT


@pytest.mark.parametrize("bad", ["q_nan", "q_shape", "q_beyond_limit", "wrench_inf", "unpowered"])
def test_bad_data_is_a_fault_of_the_same_cycle_with_the_safe_state(side, bad):
    d = Driver(side)
    d.engaged()
    q, sense = d.q.copy(), {}
    if bad == "q_nan":
        q[2] = np.nan
    elif bad == "q_shape":
        q = q[:-1]
    elif bad == "q_beyond_limit":
        q[0] = d.core.model.limits.position_max_rad[0] + 0.5
    elif bad == "wrench_inf":
        sense["wrench"] = (0.0, np.inf, 0.0, 0.0, 0.0, 0.0)
    else:
        sense["powered"] = False
    out = d.step(q=q, **sense)
    assert out.state == S.FAULT and out.event.startswith(f"{side}: ENGAGED -> FAULT: ")
    assert np.isfinite(out.tau_nm).all() and out.tau_nm.shape == (d.core.n,)
    if side == "slave":
        assert out.status & STATUS_FAULT and not out.message.wrench_n.any()  # the master displays nothing of it
    else:
        assert not out.message.engage  # the slave holds
    # the safe state holds the pose measured at the fault (the last finite one when it is not finite)
    np.testing.assert_array_equal(d.core.q_hold, q if bad == "q_beyond_limit" else d.q)


def test_the_record_carries_state_engagement_and_the_measured_joints(side):
    d = Driver(side)
    out = d.engaged()
    rec = out.record
    assert rec[f"/{side}/state:state"] == S.ENGAGED and rec[f"/{side}/state:engaged"]
    np.testing.assert_array_equal(rec[f"/{side}/joint_state:q_rad"], d.q)
    assert rec["t_ns"] == d.k * 1_000_000 and rec["cycle"] == d.k - 1
    out = d.step(requests=CoreRequests(fault="x"))
    assert rec[f"/{side}/state:state"] == S.FAULT and not rec[f"/{side}/state:engaged"]
    topics = {c.topic for c in d.core.schema.channels}
    assert {f"/{side}/{t}" for t in ("joint_state", "wrench", "loop", "link", "hal", "state")} <= topics


def test_a_reset_that_faults_again_in_its_cycle_says_both_arrows_and_holds_where_the_arm_is(side):
    d = Driver(side)
    d.engaged()
    assert d.step(fault="jr3: saturated").state == S.FAULT
    beyond = d.q.copy()
    beyond[-1] = d.core.model.limits.position_max_rad[-1] + 0.2  # the pipeline refuses this measurement
    out = d.step(requests=CoreRequests(reset=True), q=beyond)
    assert out.state == S.FAULT
    arrows = out.event.split(": ", 1)[1].split("; ")
    assert arrows[0].startswith("FAULT -> READY: reset") and arrows[1].startswith("READY -> FAULT: "), out.event
    assert "outside" in arrows[1], out.event
    np.testing.assert_array_equal(d.core.q_hold, beyond)  # the safe state begun again holds the pose of now
