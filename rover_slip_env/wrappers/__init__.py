"""Adapters of the envs to other libraries' interfaces.

``rover_slip_env.wrappers.sb3``: the native vector env as a Stable-Baselines3 ``VecEnv``
(:class:`~rover_slip_env.wrappers.sb3.GymVecToSB3`, the ``train`` extra). Import the submodule
itself; this package imports nothing.
"""
