"""The ROS-free wet hair simulator core.

One module per idea of the paper: ``dftl`` (strand dynamics), ``neighbours`` (spatial hash),
``density`` (eq. 3), ``cohesion`` (eqs. 1-2 and the minimum strand distance), ``saturation``
(water that moves), ``adaptive`` (Bezier refinement, eq. 4). ``simulator.HairSimulator`` runs
them in order.
"""
