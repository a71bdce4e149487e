"""What every ROS node of the suite shares: the entry helper, the parameter convention, QoS.

This is the only part of ``fingertip_model`` that imports rclpy; it lives in the lowest package
of the suite so that the model node and the sensor package's nodes use one convention.
"""
