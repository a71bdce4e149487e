"""The ROS nodes: thin rclpy mains that wire topics, parameters, timers and services to the pure
cores of ``device``, ``emulation``, ``bags`` and ``detection``. One module per executable (``setup.py``)."""

__all__ = ["bag_record", "bag_reindex", "bag_replay", "sensor_driver", "sensor_emulator", "slip_detector"]
