#!/usr/bin/env python3
"""Calls a std_srvs/srv/Trigger service as an operator would (`ros2 service call NAME
std_srvs/srv/Trigger`) and prints `reply: success=<bool> message=<text>`; exits 1 without a reply
within the timeout.

  call_trigger.py /swarm/emergency_stop [--timeout-s 60]
"""
import argparse
import sys

import rclpy
from std_srvs.srv import Trigger


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('service')
    ap.add_argument('--timeout-s', type=float, default=60.0)
    a = ap.parse_args()
    rclpy.init()
    node = rclpy.create_node('operator_trigger')
    cli = node.create_client(Trigger, a.service)
    if not cli.wait_for_service(timeout_sec=a.timeout_s):
        print(f'no service {a.service} within {a.timeout_s} s', flush=True)
        sys.exit(1)
    fut = cli.call_async(Trigger.Request())
    rclpy.spin_until_future_complete(node, fut, timeout_sec=a.timeout_s)
    if not fut.done():
        print(f'no reply from {a.service} within {a.timeout_s} s', flush=True)
        sys.exit(1)
    r = fut.result()
    print(f'reply: success={r.success} message={r.message}', flush=True)


if __name__ == '__main__':
    main()
