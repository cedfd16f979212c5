"""rover-slip-env: slip-aware locomotion of planetary rovers on loose soil.

``rover_slip_env.physics`` is the EDRES quasi-static terramechanics (no gymnasium import).
"""

__version__ = "0.1.0"
