"""The axis alphabet used in every shape comment and docstring of ``sigp_torch``.

Shapes are written batch-first with any number of leading dimensions ``...``;
time comes after agents, coordinates last.

====  ==========================================================
``B``  scenes in a batch (one of the leading ``...`` dims)
``n``  pedestrians in a scene (``A`` when the robot is counted too)
``m``  history steps (observed positions, oldest first)
``T``  horizon steps (future times ``t + dt .. t + T dt``)
``C``  conditioning points of a GP (pseudo-observations + history)
``I``  intentions of one agent (goal / via-point proposals)
``S``  flexibility scales
``K``  pedestrian bases, ``K = I * S`` (intention-major)
``L``  robot bases, ``L = I_robot * S_robot`` (intention-major)
``2``  planar coordinates ``(x, y)``
====  ==========================================================

Example: pedestrian basis means are ``(..., n, K, T, 2)``, their marginal
variances ``(..., n, K, T)``, the robot-pedestrian log-overlap
``log_lambda`` is ``(..., L, n, K)``.
"""
