"""The one compiled part: the plant's sub-step kernels and the contact models at the tool
(teleop/sim_hw/_substep.c, teleop/sim_hw/contact_models.c).

Everything else is in pyproject.toml."""

from setuptools import Extension, setup

# no fused multiply-adds: the compiled arithmetic rounds as written, the same on every machine
setup(ext_modules=[Extension("teleop.sim_hw._substep", ["teleop/sim_hw/_substep.c", "teleop/sim_hw/contact_models.c"],
                             depends=["teleop/sim_hw/contact_models.h"],
                             extra_compile_args=["-O2", "-std=c11", "-ffp-contract=off"])])
