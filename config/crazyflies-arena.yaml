# Crazyswarm2's crazyflies.yaml for config/arena.yaml (fileversion 3, as crazyflie/config/crazyflies.yaml).
# Robot N of the mission is the N-th entry with enabled: true; its initial_position is its pad and
# must equal the arena config's base of robot N (within 5 cm). Set each uri to your Crazyflie's.
fileversion: 3

robots:
  cf1:
    enabled: true
    uri: radio://0/80/2M/E7E7E7E701
    initial_position: [-0.5, -1.2, 0.0]
    type: cf21
  cf2:
    enabled: true
    uri: radio://0/80/2M/E7E7E7E702
    initial_position: [0.0, -1.2, 0.0]
    type: cf21
  cf3:
    enabled: true
    uri: radio://0/80/2M/E7E7E7E703
    initial_position: [0.5, -1.2, 0.0]
    type: cf21

robot_types:
  cf21:
    motion_capture:
      tracking: "librigidbodytracker"
      marker: default_single_marker
      dynamics: default
    big_quad: false
    battery:
      voltage_warning: 3.8  # V
      voltage_critical: 3.7 # V

all:
  firmware_logging:
    enabled: true
    default_topics:
      pose:
        frequency: 10 # Hz
  firmware_params:
    commander:
      enHighLevel: 1
    stabilizer:
      estimator: 2 # 1: complementary, 2: kalman
      controller: 2 # 1: PID, 2: mellinger
  broadcasts:
    num_repeats: 15
    delay_between_repeats_ms: 1
