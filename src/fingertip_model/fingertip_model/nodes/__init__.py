"""The ROS nodes of fingertip_model: thin wiring of topics, parameters and services over the pure cores."""
