"""wethair_ros: real-time wet hair simulation for ROS 2 Jazzy.

``wethair_ros.sim`` is the ROS-free simulator core; ``wethair_ros.node`` adapts it to ROS 2.
"""

__version__ = '0.1.0'
