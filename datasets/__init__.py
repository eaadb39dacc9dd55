"""RealSense recordings in and out (ROS1/ROS2 bags), the data contracts, and the active-IR simulator (datasets.sim)."""
