"""Thin rclpy mains: each node wires topics, parameters, timers and services to a pure core."""
