"""Cantilever-chain model of a soft fingertip (pure Python core; imports no rclpy)."""
