"""Development tools beside the runtime: benchmark, baselines, demo, soak, generators.

Run from a checkout (``python -m wethair_ros.tools.<name>``); nothing of the runtime (the node,
the pose player, :mod:`wethair_ros.sim`) imports this subpackage, and a robot install leaves it
out (``setup.py``).
"""
