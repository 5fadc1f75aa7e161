#!/usr/bin/env python3
"""An unauthenticated rclpy participant (the PyPI wheels' Fast DDS has no security plugins) against a
secured swarm, started by nodes/tests/security.rs with ROS_DOMAIN_ID set:

    security_intruder.py STEPS DT_S

Until its stdin closes it reads /swarm/poses and /robot_2/cmd_vel, publishes robot 1 commands of
1 m/s stamped with every step k·DT_S (k mod STEPS, guessed stamps), and asks
/robot_1/coverage_controller to set approach_gain_per_s once its parameter services show up. Then it
prints one JSON line: samples received, commands sent, whether the parameter services were seen
and the set answered, and the node names rclpy discovered.
"""
import json
import sys
import threading

import rclpy
from geometry_msgs.msg import PoseArray, TwistStamped
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile, ReliabilityPolicy


def main():
    steps, dt = int(sys.argv[1]), float(sys.argv[2])
    rclpy.init()
    node = rclpy.create_node("rclpy_intruder")
    qos = QoSProfile(depth=16, reliability=ReliabilityPolicy.RELIABLE)
    got = {"poses": 0, "cmd_vel": 0}

    def count(key):
        def cb(_msg):
            got[key] += 1
        return cb

    node.create_subscription(PoseArray, "/swarm/poses", count("poses"), qos)
    # Robot 2's commands (robot 1's would count this node's own samples).
    node.create_subscription(TwistStamped, "/robot_2/cmd_vel", count("cmd_vel"), qos)
    pub = node.create_publisher(TwistStamped, "/robot_1/cmd_vel", qos)
    client = AsyncParameterClient(node, "/robot_1/coverage_controller")
    done = threading.Event()
    threading.Thread(target=lambda: (sys.stdin.read(), done.set()), daemon=True).start()
    k, fut, services, names = 0, None, False, set()
    while not done.is_set():
        rclpy.spin_once(node, timeout_sec=0.005)
        m = TwistStamped()
        ns = round((k % steps) * dt * 1e9)
        m.header.stamp.sec, m.header.stamp.nanosec = ns // 10**9, ns % 10**9
        m.header.frame_id = "world"
        m.twist.linear.x = 1.0
        pub.publish(m)
        k += 1
        if not services and client.services_are_ready():
            services = True
            fut = client.set_parameters([Parameter("approach_gain_per_s", value=0.02)])
        if k % 50 == 0:
            names |= {(ns_.rstrip("/") + "/" + n) for n, ns_ in node.get_node_names_and_namespaces()}
    print(json.dumps({"poses": got["poses"], "cmd_vel": got["cmd_vel"], "sent": k, "services": services,
                      "set_answered": fut is not None and fut.done(), "nodes": sorted(names)}), flush=True)
    node.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main()
