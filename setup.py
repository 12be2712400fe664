"""The one compiled part: the plant sub-step's friction and integrator (teleop/sim_hw/_substep.c).

Everything else is in pyproject.toml."""

from setuptools import Extension, setup

setup(ext_modules=[Extension("teleop.sim_hw._substep", ["teleop/sim_hw/_substep.c"],
                             extra_compile_args=["-O2", "-std=c11"])])
