"""Shared ROS 2 plumbing for every exo4 node (rclpy lives here, never in the cores).

- `spin`:        the one executor wrapper (EventsExecutor with a finite timeout) and
                 `run()`, the Jazzy `main()` pattern with `--help`.
- `qos`:         the loop, latched-state, stop and diagnostics QoS profiles.
- `params`:      declare a node's parameters from one table of `ParamSpec`s, validate
                 changes, hand the node a new frozen parameters object.
- `diagnostics`: a node's health on `/diagnostics` at ~1-2 Hz.
- `stamps`:      builtin_interfaces/Time <-> seconds / nanoseconds.
- `stacks`:      a node's Python stacks on SIGUSR1, asked for before a SIGKILL; a
                 watchdog that ends a teardown stuck in DDS.
- `signals`:     SIGINT / SIGTERM as a count for processes without rclpy's handlers.
- `process`:     `Process`, the one spawner of child processes; a child never outlives it.
- `waiting`:     `wait_for`, a bounded wait that says what did not come.
- `testing`:     ROS domain allocation, in-process contexts, `NodeProcess`.

Import the submodules directly (`from exo4_description.ros.spin import run`); this
package's `__init__` imports nothing so that `exo4_description.ros.stamps` stays cheap.
"""

__all__ = ["spin", "qos", "params", "diagnostics", "stamps", "stacks", "signals",
           "process", "waiting", "testing"]
