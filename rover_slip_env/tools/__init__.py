"""The applications built on the library: the ``rover-slip`` subcommands' modules.

``validate`` (wheel-soil validation report), ``evaluate`` (+ ``evaluate_ray``, the Ray
backend), ``bench`` (throughput), ``demo`` (the blocking scenario or a policy) and ``limits``
(critical slope and step height). Each has ``build_parser(prog)`` and ``main(argv, prog)``;
:mod:`rover_slip_env.cli` imports only the one that runs. Nothing in the library
(``physics``, ``envs``, ``controllers``, ``wrappers``) imports from here.
"""
