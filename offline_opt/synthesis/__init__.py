"""The design problem and its solvers: tunable filters, the objective, the multi-start synthesis, the
Riccati bounds, the discrete-time checks, the engagement bound, the order sweep and SISO against MIMO.

May import: offline_opt.plant, offline_opt.models, offline_opt.statespace, offline_opt.atomic, plotting
(lazily), numpy, scipy, control, python-flint.  Never the export, analysis or the CLI.
"""
