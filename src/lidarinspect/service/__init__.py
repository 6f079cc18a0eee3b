"""Services around the pipeline: live ROS 1 nodes.

* :mod:`.ros_node` — construction progress: a scan in, seed 001's ProgressReport out (``lidarinspect ros-node``);
* :mod:`.ros_segment` — online catenary segmentation: LaserScan in, labelled PointCloud2 out
  (``lidarinspect ros-segment``).

Nothing here is imported by the rest of the package; rospy is imported only when a node starts.
"""

__all__: list[str] = []
