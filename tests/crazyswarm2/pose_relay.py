#!/usr/bin/env python3
"""Stands in for Crazyswarm2's hardware pose stream in crazyflie_sim: republishes each robot's
transform from /tf as /NAME/pose (geometry_msgs/PoseStamped, frame world), as the hardware server
does, so crazyflie_bridge --pose-source pose flies the simulator. Faults for the tests:

  --drop NAME@T     stop relaying NAME's pose from sim time T on (a motion-capture dropout)
  --drift NAME@T:V  from sim time T on, NAME's relayed x grows by V m/s (a pose that leaves the
                    geofence while the robot itself does not)

Prints `relay: NAME dropped at T` / `relay: NAME drifting at T` once when a fault starts.
"""
import argparse

from geometry_msgs.msg import PoseStamped
import rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from tf2_msgs.msg import TFMessage


def parse_at(s):
    name, rest = s.split('@', 1)
    return name, rest


class Relay(Node):

    def __init__(self, names, drop, drift, rate_hz):
        super().__init__('pose_relay')
        self.pubs = {n: self.create_publisher(PoseStamped, f'/{n}/pose', 10) for n in names}
        self.drop = drop
        self.drift = drift
        self.period = 1.0 / rate_hz
        self.last = {n: -1e9 for n in names}
        self.told = set()
        self.create_subscription(TFMessage, '/tf', self.on_tf,
                                 QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))

    def on_tf(self, m):
        for t in m.transforms:
            n = t.child_frame_id
            if n not in self.pubs:
                continue
            ts = t.header.stamp.sec + t.header.stamp.nanosec * 1e-9
            if ts - self.last[n] < self.period:
                continue
            self.last[n] = ts
            if n in self.drop and ts >= self.drop[n]:
                if n not in self.told:
                    self.told.add(n)
                    print(f'relay: {n} dropped at {ts:.3f}', flush=True)
                continue
            p = PoseStamped()
            p.header = t.header
            p.pose.position.x = t.transform.translation.x
            p.pose.position.y = t.transform.translation.y
            p.pose.position.z = t.transform.translation.z
            p.pose.orientation = t.transform.rotation
            if n in self.drift and ts >= self.drift[n][0]:
                if n not in self.told:
                    self.told.add(n)
                    print(f'relay: {n} drifting at {ts:.3f}', flush=True)
                p.pose.position.x += (ts - self.drift[n][0]) * self.drift[n][1]
            self.pubs[n].publish(p)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('names', nargs='+')
    ap.add_argument('--drop', action='append', default=[])
    ap.add_argument('--drift', action='append', default=[])
    ap.add_argument('--rate-hz', type=float, default=100.0, help='poses per robot per sim second')
    a = ap.parse_args()
    drop = {n: float(t) for n, t in map(parse_at, a.drop)}
    drift = {}
    for n, rest in map(parse_at, a.drift):
        t, v = rest.split(':')
        drift[n] = (float(t), float(v))
    rclpy.init()
    node = Relay(a.names, drop, drift, a.rate_hz)
    print('relay: up', flush=True)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass


if __name__ == '__main__':
    main()
