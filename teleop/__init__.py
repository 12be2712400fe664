"""Real-time software of a haptic telemanipulation system with dissimilar kinematics.

Layers (imports flow one way, top to bottom):
controllers (pure math) -> drivers (HAL) / link (UDP protocol) -> sim_hw (simulated hardware) -> rt (nodes, CLI).
"""

__version__ = "0.1.0"
