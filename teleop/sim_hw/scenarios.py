"""The paper's three experiments (Sec. 5) as scripted scenarios for the lockstep simulation.

A scenario says where the objects stand and what the operator intends, both relative to the slave tool's pose
at the start (slave base frame): the runner maps the intent into the master's frame through the clutch, so
the same script works whatever the robots' absolute poses. Waypoints are reached with minimum-jerk timing by
the operator model; a `push_n` limits the force the operator builds up toward an unreachable (blocked) target,
which is how contact stops the hand. `released` lists the intervals in which the operator releases the clutch
(the slave holds; the master displays no force). A scenario whose `intent_frame` is "master" gives its offsets
as handle offsets in the master's base frame instead (for tests of the master itself, such as its walls). A scenario with an `elbow` has the operator's arm tracked:
the master sends the operator's psi, which the slave follows; without one psi stays held, as in the paper.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

Vec3 = tuple[float, float, float]
ZERO: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Waypoint:
    t_s: float  # time at which the intent reaches this pose [s]
    offset_m: Vec3  # tool position relative to its start, slave base frame
    rotation_rad: Vec3 = ZERO  # rotation vector applied (world side) to the start orientation
    push_n: float | None = None  # the most the operator pushes toward this pose when blocked


@dataclass(frozen=True)
class ElbowScript:
    """The operator's arm above the hand, for scenarios with an elbow tracker (sim_hw/operator_arm.py).

    The shoulder is fixed at shoulder_offset_m from the handle's start (master base frame); the wrist is at the
    handle. swivel gives (t_s, offset_rad) waypoints of the arm's own swivel phi, relative to the phi at which
    the operator's psi equals the slave's psi at the start: with the hand still, an offset is the same change
    of the operator's psi. swing_window_s is the interval over which the elbow swings with the hand still (the
    window of elbow_rms_deg and tool_motion_max_mm)."""

    shoulder_offset_m: Vec3
    swivel: tuple[tuple[float, float], ...]
    swing_window_s: tuple[float, float]
    anatomical_reference: Vec3 = (1.0, 0.0, 0.0)  # phi = 0 in the plane of S-W and this (master base)


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    duration_s: float
    objects: tuple[str, ...]  # environment objects: 'sponge', 'cone', 'screw'
    waypoints: tuple[Waypoint, ...]
    released: tuple[tuple[float, float], ...] = ()  # clutch released in [t0, t1)
    intent_frame: str = "slave"  # "slave": tool offsets, slave base frame; "master": handle offsets, master base
    elbow: ElbowScript | None = None  # the operator's arm and its tracker: the master sends psi

    def engaged(self, t: float) -> bool:
        return not any(t0 <= t < t1 for t0, t1 in self.released)


def free_space() -> Scenario:
    deg = math.pi / 180.0
    w = (
        Waypoint(0.0, ZERO),
        Waypoint(1.0, ZERO),
        Waypoint(2.5, (0.08, 0.0, 0.0)),
        Waypoint(4.0, (0.08, 0.08, 0.0)),
        Waypoint(5.5, (0.0, 0.08, 0.06), (0.0, 0.0, 45 * deg)),
        Waypoint(7.5, (-0.08, 0.0, 0.06), (30 * deg, 0.0, 0.0)),
        Waypoint(9.5, (-0.08, -0.08, -0.04), (0.0, -30 * deg, 20 * deg)),
        Waypoint(11.5, (0.05, -0.05, 0.03), (0.0, 0.0, -45 * deg)),
        Waypoint(13.5, ZERO),
        Waypoint(15.0, ZERO),
    )
    return Scenario("free-space", "free motion across the workspace, rotations up to 45 deg", 15.0, (), w)


SPONGE_OFFSET_M: Vec3 = (0.07, 0.0, -0.04)  # centre of the sponge's top face from the tool start
CONE_APEX_OFFSET_M: Vec3 = (-0.07, 0.0, -0.04)  # the cone's apex from the tool start
SCREW_HEAD_OFFSET_M: Vec3 = (0.0, 0.0, -0.04)  # centre of the screw head's top from the tool start


def exploration(presses: int = 3) -> Scenario:
    """`presses` presses on the sponge, then as many touches of the cone: each approached to hover 1 cm above
    the surface, then pressed gently (as an operator exploring a material does) and released."""
    sx, sy, sz = SPONGE_OFFSET_M
    cx, cy, cz = CONE_APEX_OFFSET_M
    w = [Waypoint(0.0, ZERO), Waypoint(1.0, ZERO)]
    t = 1.0
    for (x, y, z), depth, push, name in (((sx, sy, sz), 0.04, 8.0, "sponge"), ((cx, cy, cz), 0.02, 12.0, "cone")):
        hover = (x, y, z + 0.01)
        w.append(Waypoint(t + 1.5, hover))
        t += 1.5
        for _ in range(presses):  # sponge up to 8 N, the aluminium cone's tip up to 12 N
            w += [Waypoint(t + 1.5, (x, y, z - depth), push_n=push), Waypoint(t + 2.5, (x, y, z - depth), push_n=push),
                  Waypoint(t + 4.0, hover)]
            t += 4.0
    w += [Waypoint(t + 1.5, ZERO), Waypoint(t + 2.0, ZERO)]
    return Scenario("exploration", f"{presses} presses on the soft sponge, then {presses} on the stiff aluminium cone",
                    t + 2.0, ("sponge", "cone"), tuple(w))


def screwing(strokes: int = 7, stroke_deg: float = 120.0) -> Scenario:
    """Touch the head, slide into its socket (peg-in-hole), then turn while pressing. No arm joint turns
    through two full turns, so the operator ratchets: turn a stroke, lift the tool out of the socket, turn
    back, put it in again (a stroke that is a multiple of the socket's symmetry lets it back in)."""
    hx, hy, hz = SCREW_HEAD_OFFSET_M
    stroke = stroke_deg * math.pi / 180.0
    press = (hx, hy, hz - 0.03)
    above = (hx, hy, hz + 0.015)
    w = [
        Waypoint(0.0, ZERO),
        Waypoint(1.0, ZERO),
        Waypoint(2.5, (hx + 0.004, hy, hz + 0.01)),  # above the head, 4 mm off its axis
        Waypoint(4.0, (hx + 0.004, hy, hz - 0.03), push_n=10.0),  # onto the head: contact with stiff material
        Waypoint(5.0, press, push_n=10.0),  # slides into the socket: peg-in-hole
        Waypoint(6.0, press, push_n=10.0),
    ]
    t = 6.0
    for i in range(strokes):
        w.append(Waypoint(t + 2.5, press, (0.0, 0.0, -stroke), push_n=10.0))  # turn clockwise, pressing
        t += 2.5
        if i < strokes - 1:  # out of the socket, turn back, in again
            w += [Waypoint(t + 0.6, above, (0.0, 0.0, -stroke)), Waypoint(t + 1.6, above, ZERO),
                  Waypoint(t + 2.4, (hx, hy, hz - 0.0015), ZERO),  # slowly into the socket's chamfer
                  Waypoint(t + 2.9, press, ZERO, push_n=10.0)]
            t += 2.9
    w += [Waypoint(t + 0.6, above, (0.0, 0.0, -stroke)), Waypoint(t + 2.0, (hx, hy, 0.0)),
          Waypoint(t + 2.5, (hx, hy, 0.0))]
    return Scenario("screwing", f"head contact, peg-in-hole, then {strokes} strokes of {stroke_deg:g} deg "
                    "while pressing, ratcheting out of the socket", t + 2.5, ("screw",), tuple(w))


# the handle's offsets from the workspace centre that lie 5 cm beyond each wall of the shipped master
# (config/master.toml: walls at 0.45 m in x and y and 0.30 m in z from the centre)
WALL_TARGETS_M: dict[str, Vec3] = {"+x": (0.50, 0.0, 0.0), "-x": (-0.50, 0.0, 0.0), "+y": (0.0, 0.50, 0.0),
                                   "-y": (0.0, -0.50, 0.0), "+z": (0.0, 0.0, 0.35), "-z": (0.0, 0.0, -0.35)}


def workspace_edge(push_n: float = 10.0, walls: tuple[str, ...] = tuple(WALL_TARGETS_M)) -> Scenario:
    """The operator pushes the master's handle from the workspace centre into each wall in turn (`walls`, of
    WALL_TARGETS_M), with up to `push_n`: the intent jumps beyond the wall within 0.4 s, faster than the admittance
    lets the handle follow, so the hand pushes with push_n all the way and reaches the wall as fast as the master
    allows; it keeps pushing for 1.2 s, then goes back to the centre. The clutch stays released (the slave holds
    still, the master displays no feedback): what is tested is the master's own wall."""
    unknown = [w for w in walls if w not in WALL_TARGETS_M]
    if unknown or not walls:
        raise ValueError(f"walls = {walls!r}: allowed one or more of {', '.join(WALL_TARGETS_M)}")
    w = [Waypoint(0.0, ZERO), Waypoint(0.5, ZERO)]
    t = 0.5
    for name in walls:
        target = WALL_TARGETS_M[name]
        w += [Waypoint(t + 0.4, target, push_n=push_n), Waypoint(t + 1.6, target, push_n=push_n),
              Waypoint(t + 2.8, ZERO), Waypoint(t + 3.2, ZERO)]
        t += 3.2
    return Scenario("workspace-edge", f"pushes of up to {push_n:g} N into the master's walls {' '.join(walls)} in "
                    "turn, clutch released", t, (), tuple(w), released=((0.0, t + 1.0),), intent_frame="master")


def cone_touch(push_n: float = 12.0) -> Scenario:
    """One press on the aluminium cone's tip, as in exploration but alone (5.5 s): the short contact with stiff
    material that a delayed link's stability is judged on (teleop stability-map, the passivity tests)."""
    x, y, z = CONE_APEX_OFFSET_M
    hover = (x, y, z + 0.01)
    w = (Waypoint(0.0, ZERO), Waypoint(0.5, ZERO), Waypoint(1.5, hover),
         Waypoint(3.0, (x, y, z - 0.02), push_n=push_n), Waypoint(4.0, (x, y, z - 0.02), push_n=push_n),
         Waypoint(5.0, hover), Waypoint(5.5, hover))
    return Scenario("cone-touch", "one press on the stiff aluminium cone's tip", 5.5, ("cone",), w)


# the operator's shoulder from the handle's start: 10 cm behind the vertical through the hand and 40 cm above
# it, so that moving the hand 8.5 cm back brings the wrist within 1.5 cm of that vertical, which is where
# psi's reference vector (z) is parallel to shoulder-wrist (the swivel singularity of the operator's arm)
ELBOW_SHOULDER_OFFSET_M: Vec3 = (-0.10, 0.0, 0.40)


def elbow_swing() -> Scenario:
    """The hand held still while the operator swings the elbow (+-40 deg about shoulder-wrist): the slave's elbow
    follows through configuration control, its tool stays put. The operator's psi starts 10 deg off the slave's,
    so engaging slews the slave's psi. Then the hand moves back until the wrist is 1.5 cm from the vertical
    through the shoulder (the operator's swivel singularity), the elbow still swinging, and returns: the master
    holds psi there, nothing jumps or faults."""
    deg = math.pi / 180.0
    near = (-0.085, 0.0, 0.0)  # the hand 1.5 cm from under the shoulder
    w = (Waypoint(0.0, ZERO), Waypoint(9.0, ZERO), Waypoint(11.0, near), Waypoint(12.5, near), Waypoint(14.5, ZERO),
         Waypoint(16.0, ZERO))
    swivel = ((0.0, 10 * deg), (1.5, 10 * deg), (3.5, 50 * deg), (6.0, -30 * deg), (8.0, 10 * deg),
              (11.5, 10 * deg), (12.0, 25 * deg), (12.5, 10 * deg))
    elbow = ElbowScript(ELBOW_SHOULDER_OFFSET_M, swivel, swing_window_s=(1.0, 9.0))
    return Scenario("elbow-swing", "the elbow swings +-40 deg with the hand held still, then the wrist goes near the "
                    "operator's swivel singularity and back", 16.0, (), w, elbow=elbow)


SCENARIOS = {s.name: s for s in (free_space(), exploration(), screwing(), workspace_edge(), cone_touch(),
                                         elbow_swing())}
