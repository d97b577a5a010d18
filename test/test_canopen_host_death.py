"""Layer 3: drive_io dies (SIGKILL), stops (SIGSTOP) or its loop hangs; each simulated drive
switches itself off by its own RPDO deadline.

Three processes on a private, localhost-only ROS domain: `can_devices` (the simulated
CiA 402 drives and CiA 401 module, exo4_sim.can_rig.devices_process), the real `drive_io`
(backend canopen, free-running SYNC) and this test, whose probe answers every
joint_states with a small current_command.  The two buses are exo4_udp (UDP unicast on
127.0.0.1).  drive_io configures the drives over SDO at boot (RPDO deadline 0x1400:05,
consumer heartbeat 0x1016, 0x6007 = disable voltage); once every drive is OPERATION
ENABLED with the probe's torque, drive_io gets the signal and sends nothing more, not
even a disable; or only its loop thread hangs (SIGUSR2 and a test hook: the main thread,
which spins drive_io's executor, blocks for ever), and the backend's cycle thread goes on
sending SYNC and the master's heartbeat, but no RPDO - unless the hang caught the main
thread inside the backend's lock (seen once at load ~10: SYNC stopped with the RPDOs), so
that case bounds only the time after the last RPDO.  The devices' time is the SYNC
count; with no SYNC it follows the wall clock one period at a time, so the bounds below
are in device periods.

Caveat, said plainly: t_s is 10 ms and the RPDO deadline 50 periods (0.5 s), not the rig's
1 ms and 5 periods.  Three Python processes on this 2-core machine miss most 1 kHz TPDO
windows (an earlier measurement: sensor_stale trips before the drives are enabled).  The
test proves the mechanism and that the host configures it, not the rig's 1 ms timing.
The consumer
heartbeat is set longer than the deadline here (1 s), so the RPDO deadline is the one
that acts.  Even at 10 ms a TPDO window is missed now and then on this shared machine,
and with 0.05 V the arm sags onto its stops, so drive_io's sensor_stale, sensor_frozen
and motion checks are off, its watchdog is 30 periods and the devices' heartbeat timeout
1 s: what this test checks is the drives' reaction to the host's death, not those.
"""

from __future__ import annotations

import os
import re
import signal
import textwrap
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from exo4_description.ros.qos import DIAGNOSTICS_QOS, LOOP_QOS
from exo4_description.ros.testing import InProcessRos, MessageLog, NodeProcess, ros_domain
from exo4_drivers.trips import ENCODER_INVALID, SENSOR_OUT_OF_RANGE
from exo4_sim.can_rig.compose import write_udp_config
from exo4_sim.can_rig.devices import EMCY_RPDO_TIMEOUT
from sensor_msgs.msg import JointState
from testkit.services import call, readers_matched

from exo4_description import topics

pytestmark = [pytest.mark.ros, pytest.mark.slow, pytest.mark.timeout(300)]

T_S = 0.01                  # s, the control period of this test (module docstring)
DEADLINE_PERIODS = 50       # the drives' RPDO deadline, 0x1400:05 = 500 ms
UP = 90.0                   # s, only ends a hung start-up (imports on a loaded machine)
WAIT = 60.0                 # s, only ends a hung test
ENABLE_TRIES = 10
I_R = 0.05                  # V, the probe's current command (12 per mille of rated torque)
REACTION = re.compile(r"can_devices: drive (\d+): (.+?): (.+?) -> (.+?), EMCY 0x([0-9A-F]{4}); "
                      r"off (\d+) periods after its last RPDO, (\d+) after the last SYNC")
CHECKS = (SENSOR_OUT_OF_RANGE, ENCODER_INVALID)   # drive_io's (module docstring)
# Loaded into drive_io by PYTHONPATH for the hung_loop case: SIGUSR2's handler runs in the
# main thread, the one that spins the executor, and never returns.  (Not SIGUSR1: every
# node prints its stacks on that one, exo4_description.ros.stacks.)
HANG_HOOK = textwrap.dedent("""
    import signal
    import threading

    def _hang(signum, frame):
        threading.Event().wait()

    signal.signal(signal.SIGUSR2, _hang)
""")
CASES = {"SIGKILL": signal.SIGKILL, "SIGSTOP": signal.SIGSTOP, "hung_loop": signal.SIGUSR2}
ENABLED = "every drive OPERATION ENABLED with a target torque"


def udp_config(tmp: Path) -> Path:
    """The installed canopen.yaml on two exo4_udp buses, at T_S with the deadline above."""
    return write_udp_config(tmp / "canopen_udp.yaml", master={"heartbeat_period": 0.1},
                            timing={"rpdo_timeout": DEADLINE_PERIODS * T_S,
                                    "drive_heartbeat_timeout": 1.0,
                                    "device_heartbeat_timeout": 1.0,
                                    "sdo_timeout": 5.0,    # SDO across loaded processes
                                    "boot_timeout": 20.0})


@pytest.mark.parametrize("case", list(CASES))
def test_host_death_each_drive_switches_itself_off(case: str, tmp_path: Path) -> None:
    """After the signal no RPDO comes: every drive goes from OPERATION ENABLED to SWITCH ON
    DISABLED by its RPDO deadline alone (EMCY 0x8250, no other reaction), exactly
    DEADLINE_PERIODS + 1 device periods after its last RPDO (the first whole period past
    the deadline).  Killed or stopped: no SYNC either, DEADLINE_PERIODS - 1 .. + 1 periods
    after the last one; hung loop: the SYNC went on (at most a few periods before)."""
    how = CASES[case]
    cfg = udp_config(tmp_path)
    hook = tmp_path / "hang_hook"
    hook.mkdir()
    (hook / "sitecustomize.py").write_text(HANG_HOOK)
    env = {"PYTHONPATH": os.pathsep.join(p for p in (str(hook), os.environ.get("PYTHONPATH"))
                                         if p)} if case == "hung_loop" else None
    with ros_domain() as domain, InProcessRos(domain_id=domain) as ros, \
            NodeProcess("can_devices", ros=False, domain_id=domain, log_dir=tmp_path,
                        args=["--canopen-config", str(cfg), "--t-s", str(T_S)]) as dev:
        dev.wait_for_output("can_devices: up", UP)
        probe = ros.node("probe")
        cmd = probe.create_publisher(JointState, topics.CURRENT_COMMAND, LOOP_QOS)
        answer = JointState()
        answer.effort = [I_R] * 4

        def on_joint_states(js: JointState) -> None:
            answer.header.stamp = js.header.stamp
            cmd.publish(answer)
        joint_states = probe.create_subscription(JointState, topics.JOINT_STATES,
                                                 on_joint_states, LOOP_QOS)
        diag = MessageLog(probe, DiagnosticArray, topics.DIAGNOSTICS, qos=DIAGNOSTICS_QOS)
        with NodeProcess("drive_io", domain_id=domain, log_dir=tmp_path, params={
                "backend": "canopen", "canopen_config": str(cfg), "t_s": T_S,
                "auto_enable": False, "diagnostics_period": 0.1, "watchdog_periods": 30,
                "command_timeout": 1.0,
                "checks": list(CHECKS)}, env=env) as drive:
            try:
                ros.wait_for(lambda: not drive.running or (
                    cmd.get_subscription_count() > 0 and joint_states.get_publisher_count() > 0
                    and readers_matched(diag, "drive_io", topics.CURRENT_COMMAND)), UP,
                    "drive_io booted the devices and matched the probe both ways")
                assert drive.running, "drive_io exited"
            except AssertionError as exc:
                raise AssertionError(f"{exc}\n--- drive_io ---\n{drive.output()}") from None
            # A TPDO window missed before the enable (sensor_stale) refuses it until a good
            # sample has come: a few tries, a few periods apart.
            for _ in range(ENABLE_TRIES):
                response = call(ros, probe, "drive_io/enable", up=UP)
                if response.success:
                    break
                ros.spin_some(10)
            assert response.success, f"{response.message}\n{drive.output()}"
            try:
                ros.wait_for(lambda: ENABLED in dev.output() or not drive.running, WAIT,
                             "every simulated drive enabled with the probe's torque")
                assert ENABLED in dev.output()
            except AssertionError as exc:
                raise AssertionError(f"{exc}\n--- can_devices ---\n{dev.output()}\n"
                                     f"--- drive_io ---\n{drive.output()}") from None
            killed_at = len(dev.output())
            drive.send_signal(how)
            try:
                ros.wait_for(lambda: len(REACTION.findall(dev.output())) >= 4, WAIT,
                             "every simulated drive to switch itself off")
            finally:
                if how != signal.SIGKILL:
                    assert drive.running, f"{case} ended drive_io\n{drive.output()}"
                    drive.send_signal(signal.SIGKILL)
                assert drive.wait(10.0) is not None, "drive_io survived SIGKILL"
        out = dev.output()
    assert not REACTION.search(out[:killed_at]), f"a drive stopped before the signal\n{out}"
    reactions = REACTION.findall(out)
    print(f"{case}: " + "; ".join(f"drive {r[0]} off {r[5]} periods after its last "
                                      f"RPDO, {r[6]} after the last SYNC" for r in reactions))
    assert sorted(int(r[0]) for r in reactions) == [1, 2, 3, 4], out
    for _, why, was, state, emcy, after_rpdo, after_sync in reactions:
        assert why == f"RPDO deadline {DEADLINE_PERIODS * T_S:g} s", out
        assert (was, state) == ("OPERATION ENABLED", "SWITCH ON DISABLED"), out
        assert int(emcy, 16) == EMCY_RPDO_TIMEOUT, out
        assert int(after_rpdo) == DEADLINE_PERIODS + 1, out
        if case == "hung_loop":
            assert int(after_sync) <= DEADLINE_PERIODS + 1, out
        else:
            assert DEADLINE_PERIODS - 1 <= int(after_sync) <= DEADLINE_PERIODS + 1, out
