"""Services around the pipeline: a live ROS 1 node for construction progress (:mod:`.ros_node`).

Nothing here is imported by the rest of the package; rospy is imported only when a node starts.
"""

__all__: list[str] = []
