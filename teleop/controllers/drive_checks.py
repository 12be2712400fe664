"""Do a joint's drive parameters agree with each other? Compared once at load, reported as warnings.

The largest joint torque a drive can produce is N * eta * kt * i_max (gear ratio, efficiency, torque
constant, current limit). Safety shaping clips the torque at torque_limit_nm first and the current at
current_limit_a second, so
- torque_limit_nm above that product can never be reached (the current clip caps the torque earlier), and
- torque_limit_nm well below it leaves part of the current range unused: a current limit sized for a larger
  torque (or a torque limit copied from a smaller drive). Below CURRENT_USE_WARNING of the current limit the
  check says so.
"""

from __future__ import annotations

from teleop.controllers.robot_spec import JointSpec

# the torque limit needs less than this fraction of current_limit_a: the rest of the current is never used
CURRENT_USE_WARNING = 0.75
# relative slack before an unreachable torque limit is reported (rounding of the datasheet values)
TORQUE_SLACK = 1e-3


def drive_warnings(joints: tuple[JointSpec, ...]) -> list[str]:
    """One line per joint whose torque limit and drive (N eta kt i_max) disagree."""
    out = []
    for j in joints:
        peak_nm = j.torque_per_amp_nm * j.current_limit_a
        needed_a = j.torque_limit_nm / j.torque_per_amp_nm
        product = (f"gear_ratio x efficiency x torque_constant_nm_per_a x current_limit_a = {j.gear_ratio:g} x "
                   f"{j.efficiency:g} x {j.torque_constant_nm_per_a:g} x {j.current_limit_a:g} = {peak_nm:.4g} N m")
        if j.torque_limit_nm > peak_nm * (1.0 + TORQUE_SLACK):
            out.append(f"joint {j.name}: torque_limit_nm = {j.torque_limit_nm:g} can never be reached: {product}")
        elif needed_a < CURRENT_USE_WARNING * j.current_limit_a:
            out.append(f"joint {j.name}: current_limit_a = {j.current_limit_a:g} can never be used above "
                       f"{needed_a:.3g} A ({100 * needed_a / j.current_limit_a:.0f} %): torque_limit_nm = "
                       f"{j.torque_limit_nm:g} is reached there ({product})")
    return out
