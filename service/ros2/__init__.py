"""ROS 2 robots through ``zenoh-bridge-ros2dds``: their settings (:mod:`.options`), frames and
scans into the map frame (:mod:`.robot`), and the Zenoh side (:mod:`.bridge`). docs/ros2.md."""
