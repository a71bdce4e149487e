"""The least an rclpy node here spends on model_node's traffic: the floor under its CPU share.

    python -m fingertip_model.benchmark.floor_node --mode executor|loop|receive [--ros-args ...]

A node without a model that does only model_node's I/O: it takes the stage samples raw off a
subscription the executor leaves alone, every 10 ms, and publishes one ContactSummary per sample
(the sample's stamp, fixed values) on a reliable keep-last 100 writer, as model_node does.
``--mode executor`` takes the samples on an rclpy timer spun by the SingleThreadedExecutor and
publishes each as it is taken (model_node before its own loop); ``loop`` takes them on its own
sleep loop, with the executor spinning in a second thread, and publishes a wake's messages after
taking them (model_node's ``spin``); ``receive`` as ``loop`` but publishes nothing.
``model_node_bench --floor`` runs the three against the benchmark's stage and subscriber. A
measuring stick, not part of the suite.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    import rclpy  # noqa: PLC0415  # a ROS install
    from geometry_msgs.msg import PointStamped  # noqa: PLC0415
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor  # noqa: PLC0415

    from fingertip_model import topics  # noqa: PLC0415
    from fingertip_model.node_cdr import ContactCdr, read_point_stamped  # noqa: PLC0415
    from fingertip_model.nodes.model_node import INPUT_QOS  # noqa: PLC0415
    from fingertip_model.ros import qos  # noqa: PLC0415
    from fingertip_model.ros.polling import Polled  # noqa: PLC0415
    from fingertip_msgs.msg import ContactSummary  # noqa: PLC0415

    args_in = sys.argv[1:] if argv is None else argv
    own = args_in[:args_in.index("--ros-args")] if "--ros-args" in args_in else args_in
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--mode", choices=("executor", "loop", "receive"), default="loop")
    parser.add_argument("--period", type=float, default=0.01, help="input period [s]")
    args = parser.parse_args(own)
    rclpy.init(args=args_in)
    node = rclpy.create_node("floor_node")
    stage = node.create_subscription(PointStamped, topics.STAGE, lambda _m: None, INPUT_QOS,
                                     callback_group=Polled())
    pub = node.create_publisher(ContactSummary, topics.CONTACT, qos.SENSOR_PUBLISHER)
    cdr = ContactCdr("model")
    publish = args.mode != "receive"

    batch = args.mode == "loop"

    def take() -> None:
        outbox = []
        with stage.handle:
            while True:
                taken = stage.handle.take_message(PointStamped, True)
                if taken is None:
                    break
                point = read_point_stamped(taken[0])
                if publish and point is not None:
                    data = cdr.encode(point[0], 0.1, 1.0, 0.0, 1.0, 13, 0, 1, 0.0, 0.1, False, float("inf"))
                    if batch:
                        outbox.append(data)
                    else:
                        pub.publish(data)
        for data in outbox:
            pub.publish(data)

    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        if args.mode == "executor":
            node.create_timer(args.period, take)
            executor.spin()
        else:
            def serve() -> None:
                try:
                    executor.spin()
                except Exception:
                    if rclpy.ok():
                        raise

            server = threading.Thread(target=serve, daemon=True)
            server.start()
            period_ns = round(args.period * 1e9)
            tick = time.monotonic_ns()
            while rclpy.ok():
                tick += period_ns
                delay = tick - time.monotonic_ns()
                if delay > 0:
                    time.sleep(delay * 1e-9)
                if rclpy.ok():
                    take()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
