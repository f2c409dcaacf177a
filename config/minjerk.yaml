# Defaults reproducing the chapter's first curved example (Sharkawy, Fig. 5.3/5.4):
# from the origin to (0, 0.3) m through the via point (0.1, 0.2) m in 1 s; tau1 = 0.553.
# `/**` (any namespace, any node name) applies the file to the node however it is
# named or namespaced (`-r __ns:=/left`, `-r __node:=arm`); to give several nodes
# different values in one file, use their full names instead (`/left/minjerk:`).
/**:
  ros__parameters:
    goal: [0.0, 0.3]            # m, 1 to 3 coordinates (x, y, z)
    via_points: [0.1, 0.2]      # m, flat list, len(goal) values per via point; [] = straight
    duration: 1.0               # s, movement time t_f
    initial_position: [0.0, 0.0]  # m, where the reference rests at startup (read-only)
    rate_hz: 100.0              # Hz, publishing rate of reference_velocity (read-only)
    frame_id: world             # frame of reference_pose, ~/path and TwistStamped
    publish_when_idle: true     # keep publishing zero velocity at rate_hz while at rest
    stamped: false              # publish geometry_msgs/TwistStamped instead of Twist (read-only)
    stop_duration: 0.2          # s, length of the minimum-jerk stop on ~/stop; 0 = stop at once
    max_velocity: 1.0           # m/s, refuse movements whose peak |v| exceeds it; 0 = no limit
    max_acceleration: 6.0       # m/s^2, refuse movements whose peak |a| exceeds it; 0 = no limit
    stream_priority: 50         # SCHED_FIFO priority of the publishing process; 0 = normal (read-only)
    stream_cpu_affinity: []     # CPUs the publishing process may run on, e.g. [3]; [] = any (read-only)
