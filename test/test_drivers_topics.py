"""Layer 3: the real drive_io and support_sensing executables as processes on a private,
localhost-only ROS domain.  A probe plays the rig's raw samples and asserts on what
crosses the topics: joint_states, forces, hw/drive_command, protective stops, the
watchdog latch after the command source is killed, and clean exits on SIGINT/SIGTERM."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from exo4_description.ros.qos import DIAGNOSTICS_QOS, LATCHED_QOS, LOOP_QOS, STOP_EVENT_QOS
from exo4_description.ros.stacks import STACKS_SIGNAL
from exo4_description.ros.stamps import set_stamp_ns, to_nanoseconds
from exo4_description.ros.testing import (
    InProcessRos,
    MessageLog,
    NodeProcess,
    WaitTimeoutError,
    child_env,
    ros_domain,
)
from exo4_drivers.encoders import counts_from_q_m
from exo4_drivers.force_sensing import ForceCalibration, volts_from_force
from exo4_drivers.torque_sensing import TorqueCalibration, volts_from_tau
from geometry_msgs.msg import WrenchStamped
from rclpy.publisher import Publisher
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, String
from testkit.rig import RIG
from testkit.services import call, readers_matched

from exo4_description import topics

pytestmark = [pytest.mark.ros, pytest.mark.timeout(120)]

NAMES = ["q1", "q2", "q3", "q4"]
Q = np.radians([60.0, 300.0, 40.0, 80.0])
TAU = np.array([1.0, -5.0, 2.0, 0.5])
DRIVERS_YAML = Path(__file__).resolve().parents[1] / "exo4_drivers" / "config" / "drivers.yaml"
UP = 20.0   # s, how long a freshly started node process may take to be discovered

# A stand-in controller: answers every joint_states with a current_command of its stamp.
ECHO_CONTROLLER = textwrap.dedent('''
    import sys
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Bool
    from exo4_description.ros.qos import LOOP_QOS
    from exo4_description.ros.spin import run

    class Echo(Node):
        def __init__(self):
            super().__init__("echo_controller")
            self.pub = self.create_publisher(JointState, "current_command", LOOP_QOS)
            self.sub = self.create_subscription(JointState, "joint_states", self.answer,
                                                LOOP_QOS)
            # Ready (a publisher on echo_ready appears) once drive_io's reader matched this
            # writer and drive_io's writer matched this reader: no sample can be lost to
            # discovery after the test sees it.
            self.ready = None
            self.check = self.create_timer(0.01, self.signal_ready)

        def signal_ready(self):
            matched = (self.pub.get_subscription_count() > 0
                       and self.sub.get_publisher_count() > 0)
            if self.ready is None and matched:
                self.ready = self.create_publisher(Bool, "echo_ready", 1)
                self.check.cancel()

        def answer(self, js):
            m = JointState()
            m.header.stamp = js.header.stamp
            m.effort = [2.0, -12.0, 0.5, 0.0]
            self.pub.publish(m)

    if __name__ == "__main__":
        sys.exit(run(Echo, None, name="echo_controller", description="test echo"))
''')


@pytest.fixture
def ros() -> Iterator[InProcessRos]:
    with ros_domain() as domain, InProcessRos(domain_id=domain) as probe:
        yield probe


def raw_joint(k: int, q: np.ndarray = Q) -> JointState:
    m = JointState()
    m.name = NAMES
    set_stamp_ns(m.header.stamp, 2_000_000_000 + k * 1_000_000)
    m.position = counts_from_q_m(q - RIG.q_0, RIG.joints.counts_per_rad).tolist()
    m.effort = volts_from_tau(TAU, TorqueCalibration.from_rig(RIG)).tolist()
    return m


def raw_support(k: int, f_ua: np.ndarray, f_la: np.ndarray) -> JointState:
    m = JointState()
    m.name = list(topics.SUPPORT_CHANNELS)
    set_stamp_ns(m.header.stamp, 2_000_000_000 + k * 1_000_000)
    m.effort = np.concatenate([
        volts_from_force(f_ua, ForceCalibration.from_support(RIG.upper_arm)),
        volts_from_force(f_la, ForceCalibration.from_support(RIG.lower_arm))]).tolist()
    return m


def started(ros: InProcessRos, proc: NodeProcess, check: object, what: str) -> None:
    """Wait until `check()` holds, failing with the process's output if it does not."""
    try:
        ros.wait_for(lambda: proc.running and check(), UP, what)  # type: ignore[operator]
    except WaitTimeoutError as exc:
        raise WaitTimeoutError(f"{exc}\n--- {proc.target} output ---\n{proc.output()}") from None


def drive_io_matched(ros: InProcessRos, drive: NodeProcess, raw: Publisher, cmd: Publisher,
                     js: MessageLog, dc: MessageLog, diag: MessageLog) -> None:
    """Wait until the probe's raw/command writers and drive_io's readers matched both ways
    and the probe's readers see drive_io's joint_states and hw/drive_command: the tests
    below send each sample once."""
    started(ros, drive, lambda: raw.get_subscription_count() > 0
            and cmd.get_subscription_count() > 0
            and js.subscription.get_publisher_count() > 0
            and dc.subscription.get_publisher_count() > 0
            and readers_matched(diag, "drive_io", topics.JOINT_RAW)
            and readers_matched(diag, "drive_io", topics.CURRENT_COMMAND),
            "drive_io and the probe matched both ways")


def assert_clean_exit(proc: NodeProcess, code: int, how: str) -> None:
    out = proc.output()
    assert code == 0, f"{proc.target} exited {code} after {how}\n{out}"
    assert proc.ended_by == how, f"{proc.target} needed {proc.ended_by}, not {how}\n{out}"
    assert "Traceback" not in out, out


def test_lockstep_joint_states_and_drive_command(ros: InProcessRos, tmp_path: Path) -> None:
    """Raw sample -> joint_states (q, tau_L, stamp) -> command -> hw/drive_command with the
    same stamp and i_r saturated at 10 V, for 50 lockstep periods."""
    probe = ros.node("probe")
    raw = probe.create_publisher(JointState, topics.JOINT_RAW, LOOP_QOS)
    cmd = probe.create_publisher(JointState, topics.CURRENT_COMMAND, LOOP_QOS)
    js = MessageLog(probe, JointState, topics.JOINT_STATES)
    dc = MessageLog(probe, JointState, topics.DRIVE_COMMAND)
    diag = MessageLog(probe, DiagnosticArray, topics.DIAGNOSTICS, qos=DIAGNOSTICS_QOS)
    with NodeProcess("drive_io", domain_id=ros.domain_id, log_dir=tmp_path,
                     params={"diagnostics_period": 0.1}) as drive:
        drive_io_matched(ros, drive, raw, cmd, js, dc, diag)
        for k in range(50):
            raw.publish(raw_joint(k))
            ros.wait_for(lambda n=k: len(js) > n, 5.0, f"joint_states for sample {k}")
            c = JointState()
            c.header.stamp = js.last.header.stamp
            c.effort = [11.0, -3.0, 0.0, -20.0]
            cmd.publish(c)
            ros.wait_for(lambda n=k: len(dc) > n, 5.0, f"hw/drive_command for sample {k}")
            assert to_nanoseconds(dc.last.header.stamp) == 2_000_000_000 + k * 1_000_000
        np.testing.assert_allclose(js.last.position, Q, atol=1 / RIG.joints.counts_per_rad.min())
        np.testing.assert_allclose(js.last.effort, TAU, atol=1e-9)
        np.testing.assert_array_equal(dc.last.effort, [10.0, -3.0, 0.0, -10.0])
        assert len(dc) == 50                                  # one answer per sample
        assert_clean_exit(drive, drive.stop(), "SIGINT")


# The DDS discovery race this test once had (the first sample lost before the echo
# controller and drive_io matched, 1 in 6 CI runs) is closed on both sides of each link:
# the echo controller announces itself on echo_ready only once both of its endpoints
# matched drive_io's, and the test waits until drive_io's own readers (hw/joint_raw,
# current_command) report a matched writer on /diagnostics - a writer can see its reader
# before the reader sees it, and best-effort samples sent in between are lost.
@pytest.mark.slow
def test_killed_command_source_trips_the_watchdog(ros: InProcessRos, tmp_path: Path) -> None:
    """With the echo controller SIGKILLed, raw samples keep coming: after watchdog_periods
    (3, from the command line over drivers.yaml) the command is zero, drive_enable goes
    False and stays latched until ~/enable."""
    (tmp_path / "echo_controller.py").write_text(ECHO_CONTROLLER)
    probe = ros.node("probe")
    raw = probe.create_publisher(JointState, topics.JOINT_RAW, LOOP_QOS)
    js = MessageLog(probe, JointState, topics.JOINT_STATES)
    dc = MessageLog(probe, JointState, topics.DRIVE_COMMAND)
    enable = MessageLog(probe, Bool, topics.DRIVE_ENABLE, qos=LATCHED_QOS)
    diag = MessageLog(probe, DiagnosticArray, topics.DIAGNOSTICS, qos=DIAGNOSTICS_QOS)
    with NodeProcess("drive_io", domain_id=ros.domain_id, log_dir=tmp_path,
                     params={"watchdog_periods": 3, "diagnostics_period": 0.1},
                     params_files=[DRIVERS_YAML]) as drive, \
            NodeProcess("echo_controller", module=True, domain_id=ros.domain_id,
                        log_dir=tmp_path, env={"PYTHONPATH": str(tmp_path)}) as echo:
        started(ros, drive, lambda: raw.get_subscription_count() > 0
                and dc.subscription.get_publisher_count() > 0, "drive_io on the graph")
        started(ros, echo, lambda: probe.count_publishers("echo_ready") >= 1,
                "echo_controller matched with drive_io both ways")

        started(ros, drive, lambda: readers_matched(diag, "drive_io", topics.JOINT_RAW)
                and readers_matched(diag, "drive_io", topics.CURRENT_COMMAND),
                "drive_io's readers matched the probe's and the echo's writers")
        k = 0
        for k in range(20):                                   # closed loop through the echo
            raw.publish(raw_joint(k))
            ros.wait_for(lambda n=k: len(dc) > n, 5.0, f"echoed hw/drive_command {k}")
        np.testing.assert_array_equal(dc.last.effort, [2.0, -10.0, 0.5, 0.0])
        echo.send_signal(signal.SIGKILL)
        assert echo.wait(10.0) is not None, "echo_controller survived SIGKILL"
        n_js = len(js)
        for j in range(1, 5):                                 # samples 20..23: 1..4 periods
            raw.publish(raw_joint(k + j))
            ros.wait_for(lambda n=n_js + j: len(js) >= n, 5.0, f"joint_states {k + j}")
        ros.wait_for(lambda: len(dc) > 20, 5.0, "the watchdog's zero hw/drive_command")
        assert len(dc) == 21 and np.all(np.asarray(dc.last.effort) == 0.0)
        assert to_nanoseconds(dc.last.header.stamp) == 2_000_000_000 + (k + 4) * 1_000_000
        ros.wait_for(lambda: len(enable) > 0 and enable.last.data is False, 5.0,
                     "hw/drive_enable False")

        def watchdog_reported() -> bool:
            return any("watchdog: 4 periods" in kv.value for m in diag.messages
                       for s in m.status for kv in s.values if kv.key == "trip")
        ros.wait_for(watchdog_reported, 5.0, "'watchdog: 4 periods' on /diagnostics")
        # latched: still zero, every sample answered at once
        raw.publish(raw_joint(k + 5))
        ros.wait_for(lambda: len(dc) > 21, 5.0, "zero answer while latched")
        assert np.all(np.asarray(dc.last.effort) == 0.0)
        response = call(ros, probe, "drive_io/enable", up=UP)
        assert response.success, response.message
        ros.wait_for(lambda: enable.last.data is True, 5.0, "hw/drive_enable True")
        assert_clean_exit(drive, drive.stop(first=signal.SIGTERM), "SIGTERM")


@pytest.mark.slow
def test_lockstep_stall_trips_the_wall_clock_backstop(ros: InProcessRos, tmp_path: Path) -> None:
    """In lockstep a dead controller also stops the samples: the sample left waiting is
    answered with zero after command_timeout (wall clock) and the drives are disabled."""
    probe = ros.node("probe")
    raw = probe.create_publisher(JointState, topics.JOINT_RAW, LOOP_QOS)
    cmd = probe.create_publisher(JointState, topics.CURRENT_COMMAND, LOOP_QOS)
    js = MessageLog(probe, JointState, topics.JOINT_STATES)
    dc = MessageLog(probe, JointState, topics.DRIVE_COMMAND)
    enable = MessageLog(probe, Bool, topics.DRIVE_ENABLE, qos=LATCHED_QOS)
    diag = MessageLog(probe, DiagnosticArray, topics.DIAGNOSTICS, qos=DIAGNOSTICS_QOS)
    with NodeProcess("drive_io", domain_id=ros.domain_id, log_dir=tmp_path,
                     params={"command_timeout": 0.2, "diagnostics_period": 0.1}) as drive:
        drive_io_matched(ros, drive, raw, cmd, js, dc, diag)
        for k in range(5):
            raw.publish(raw_joint(k))
            ros.wait_for(lambda n=k: len(js) > n, 5.0, f"joint_states {k}")
            c = JointState()
            c.header.stamp = js.last.header.stamp
            c.effort = [1.0, 1.0, 1.0, 1.0]
            cmd.publish(c)
            ros.wait_for(lambda n=k: len(dc) > n, 5.0, f"hw/drive_command {k}")
        raw.publish(raw_joint(5))                              # ... and nobody answers it
        ros.wait_for(lambda: len(dc) > 5, 5.0, "the backstop's zero answer to sample 5")
        assert to_nanoseconds(dc.last.header.stamp) == 2_005_000_000
        assert np.all(np.asarray(dc.last.effort) == 0.0)
        ros.wait_for(lambda: len(enable) > 0 and enable.last.data is False, 5.0,
                     "hw/drive_enable False")
        drive.wait_for_output("drives stopped: watchdog", 5.0)
        assert "wall clock: sample 5 waited more than 0.2 s" in drive.output()
        assert_clean_exit(drive, drive.stop(), "SIGINT")


@pytest.mark.slow
def test_support_forces_and_protective_stop_reach_drive_io(ros: InProcessRos,
                                                          tmp_path: Path) -> None:
    """support_sensing turns volts into forces per support; |f_la| over 160 N sends a named
    protective stop, and drive_io (another process) stops the drives on it."""
    probe = ros.node("probe")
    sraw = probe.create_publisher(JointState, topics.SUPPORT_RAW, LOOP_QOS)
    raw = probe.create_publisher(JointState, topics.JOINT_RAW, LOOP_QOS)
    cmd = probe.create_publisher(JointState, topics.CURRENT_COMMAND, LOOP_QOS)
    ua = MessageLog(probe, WrenchStamped, topics.UPPER_ARM_FORCE)
    la = MessageLog(probe, WrenchStamped, topics.LOWER_ARM_FORCE)
    js = MessageLog(probe, JointState, topics.JOINT_STATES)
    stops = MessageLog(probe, String, topics.PROTECTIVE_STOP, qos=STOP_EVENT_QOS)
    enable = MessageLog(probe, Bool, topics.DRIVE_ENABLE, qos=LATCHED_QOS)
    diag = MessageLog(probe, DiagnosticArray, topics.DIAGNOSTICS, qos=DIAGNOSTICS_QOS)
    with NodeProcess("support_sensing", domain_id=ros.domain_id, log_dir=tmp_path,
                     params={"trip_republish_periods": 5,
                             "diagnostics_period": 0.1}) as sensing, \
            NodeProcess("drive_io", domain_id=ros.domain_id, log_dir=tmp_path,
                        params={"diagnostics_period": 0.1}) as drive:
        started(ros, sensing, lambda: sraw.get_subscription_count() > 0
                and la.subscription.get_publisher_count() > 0
                and ua.subscription.get_publisher_count() > 0
                and stops.subscription.get_publisher_count() > 0, "support_sensing up")
        started(ros, drive, lambda: raw.get_subscription_count() > 0
                and js.subscription.get_publisher_count() > 0
                and probe.count_subscribers(topics.PROTECTIVE_STOP) >= 2,
                "drive_io subscribed to protective_stop")
        # The first samples are sent once each: wait until both nodes' readers matched the
        # probe's writers (the race this test lost once in a fresh-clone CI run).
        started(ros, drive, lambda: readers_matched(diag, "drive_io", topics.JOINT_RAW)
                and readers_matched(diag, "drive_io", topics.CURRENT_COMMAND)
                and readers_matched(diag, "support_sensing", topics.SUPPORT_RAW),
                "drive_io's and support_sensing's readers matched the probe's writers")
        for k in range(3):                                     # drive_io running
            raw.publish(raw_joint(k))
            ros.wait_for(lambda n=k: len(js) > n, 5.0, f"joint_states {k}")
            c = JointState()
            c.header.stamp = js.last.header.stamp
            c.effort = [0.5] * 4
            cmd.publish(c)
        f_ua, f_la = np.array([3.0, 0.0, -4.0]), np.array([0.0, 10.0, 20.0])
        sraw.publish(raw_support(0, f_ua, f_la))
        ros.wait_for(lambda: len(ua) > 0 and len(la) > 0, 5.0, "both support forces")
        assert ua.last.header.frame_id == "upper_arm_support"
        assert la.last.header.frame_id == "lower_arm_support"
        assert to_nanoseconds(la.last.header.stamp) == 2_000_000_000
        got = np.array([la.last.wrench.force.x, la.last.wrench.force.y, la.last.wrench.force.z])
        np.testing.assert_allclose(got, f_la, atol=1e-9)
        # The force stays over 160 N: support_sensing repeats the stop every 5 samples, so
        # it reaches drive_io even if their discovery of each other is not complete yet.
        over = np.array([0.0, 130.0, 100.0])

        def drives_disabled(k: list[int] = [1]) -> bool:  # noqa: B006 - a sample counter
            if len(enable) > 0 and enable.last.data is False:
                return True
            sraw.publish(raw_support(k[0], f_ua, over))
            k[0] += 1
            return False
        ros.wait_for(drives_disabled, 10.0, "drive_io disabling the drives on the stop")
        # drive_io may act on the stop before this probe's own subscription delivers it.
        ros.wait_for(lambda: len(stops) > 0, 5.0, "the stop on protective_stop at the probe")
        assert stops.messages[0].data.startswith("lower_arm_force: 164.012 N")
        assert_clean_exit(sensing, sensing.stop(), "SIGINT")
        assert_clean_exit(drive, drive.stop(first=signal.SIGTERM), "SIGTERM")


@pytest.mark.slow
@pytest.mark.parametrize("executable", ["drive_io", "support_sensing"])
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_clean_exit_on_signals(ros: InProcessRos, tmp_path: Path, executable: str,
                               sig: int) -> None:
    """A running node process prints its stacks on SIGUSR1 and runs on; it exits with
    status 0, no traceback, on SIGINT and on SIGTERM."""
    probe = ros.node("probe")
    topic = topics.JOINT_RAW if executable == "drive_io" else topics.SUPPORT_RAW
    pub = probe.create_publisher(JointState, topic, LOOP_QOS)
    diag = MessageLog(probe, DiagnosticArray, topics.DIAGNOSTICS, qos=DIAGNOSTICS_QOS)
    with NodeProcess(executable, domain_id=ros.domain_id, log_dir=tmp_path) as proc:
        # Its own "up" line too: a subscriber and /diagnostics could be another process's.
        started(ros, proc, lambda: pub.get_subscription_count() > 0 and len(diag) > 0
                and f"{executable} up:" in proc.output(),
                f"{executable} up, subscribed and publishing /diagnostics")
        # Asked for its stacks (exo4_description.ros.stacks), it prints them and goes on.
        proc.send_signal(STACKS_SIGNAL)
        proc.wait_for_output("(most recent call first)", 30.0)
        assert proc.running, proc.output()
        code = proc.stop(first=sig)
        assert_clean_exit(proc, code, signal.Signals(sig).name)


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_stop_signal_switches_the_drives_off_first(ros: InProcessRos, tmp_path: Path,
                                                     sig: int) -> None:
    """drive_io with its drives enabled, then SIGINT or SIGTERM (the one a dying spawner
    sends, exo4_description.ros.process): hw/drive_enable False reaches the probe before
    drive_io is gone, its log says so, and it exits 0 without a traceback."""
    probe = ros.node("probe")
    enable = MessageLog(probe, Bool, topics.DRIVE_ENABLE, qos=LATCHED_QOS)
    with NodeProcess("drive_io", domain_id=ros.domain_id, log_dir=tmp_path,
                     params={"auto_enable": True}) as drive:
        started(ros, drive, lambda: len(enable) > 0 and enable.last.data is True,
                "drive_io up with its drives enabled (hw/drive_enable True)")
        code = drive.stop(first=sig)
        ros.wait_for(lambda: enable.last.data is False, 10.0,
                     f"hw/drive_enable False after {signal.Signals(sig).name}")
    assert_clean_exit(drive, code, signal.Signals(sig).name)
    assert "drive_io: drives disabled (the node is stopping)" in drive.output()


@pytest.mark.slow
@pytest.mark.parametrize("executable", ["drive_io", "support_sensing"])
def test_help_exits_zero_without_ros(executable: str, tmp_path: Path) -> None:
    """`<executable> --help` prints the description and every parameter and exits 0."""
    script = Path(sys.executable).with_name(executable)
    with ros_domain() as domain:
        done = subprocess.run([str(script), "--help"], capture_output=True, text=True,
                              timeout=60, env=child_env(domain))
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith(f"{executable}:")
    assert "parameters:" in done.stdout and "t_s (double" in done.stdout


def test_placeholder_backend_refuses_to_start(ros: InProcessRos, tmp_path: Path) -> None:
    """backend:=daq (the rig placeholder) exits 1 with the reason instead of running a stub."""
    proc = NodeProcess("drive_io", domain_id=ros.domain_id, log_dir=tmp_path,
                       params={"backend": "daq"}).start()
    code = proc.wait(30.0)
    out = proc.output()
    if code is None:
        proc.stop()
    assert code == 1, out
    assert "backend 'daq' is a placeholder" in out
