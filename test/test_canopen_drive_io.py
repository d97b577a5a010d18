"""Layer 2: drive_io with the canopen backend (lockstep) on the virtual bus, in one Context.

A probe answers every joint_states with a small current_command; the simulated rig
(exo4_sim.can_rig) plays the drives and the analog module.  Faults injected on the bus
must end in drive_io's latched trip of that name, with the simulated drives' outputs off
(counted in samples, not seconds).
"""

from __future__ import annotations

import numpy as np
import pytest
from canopen_harness import NAMES, RIG, base_config
from exo4_description.model import ExoModel
from exo4_description.ros.qos import LOOP_QOS
from exo4_description.ros.testing import InProcessRos, MessageLog
from exo4_drivers.canopen.ros import make_canopen_backend
from exo4_drivers.drive_io_node import DriveIo
from exo4_drivers.supervisor import DriveState
from exo4_sim.can_rig.compose import sim_rig_for
from exo4_sim.plant import Plant
from exo4_sim.plant_node import make_trial
from sensor_msgs.msg import JointState

from exo4_description import topics

pytestmark = [pytest.mark.ros, pytest.mark.timeout(120)]


class Rig:
    def __init__(self, ros: InProcessRos) -> None:
        self.ros = ros
        cfg = base_config()
        self.plant = Plant(RIG, trial=make_trial("kuka", model=ExoModel(RIG)),
                           drive_enabled=False)
        self.sim = sim_rig_for(cfg, self.plant)
        bus_node = ros.node("canbus")
        self.be = make_canopen_backend(bus_node, NAMES, t_s=RIG.t_s, config=cfg,
                                       mode="lockstep")
        self.probe = ros.node("probe")
        self.cmd = self.probe.create_publisher(JointState, topics.CURRENT_COMMAND, LOOP_QOS)
        self.support = MessageLog(self.probe, JointState, topics.SUPPORT_RAW)
        self.answers = 0
        self._msg = JointState()
        self._msg.effort = [0.05] * 4
        self.probe.create_subscription(JointState, topics.JOINT_STATES, self._answer, LOOP_QOS)
        self.node = ros.add(DriveIo(context=ros.context, namespace=ros.namespace,
                                    backend=self.be))
        ros.wait_for(lambda: self.cmd.get_subscription_count() > 0, 10.0,
                     "drive_io's current_command subscription")

    def _answer(self, msg: JointState) -> None:
        self._msg.header.stamp = msg.header.stamp
        self.cmd.publish(self._msg)
        self.answers += 1

    def run_until(self, pred, what: str, limit: int = 2000) -> None:  # type: ignore[no-untyped-def]
        self.ros.wait_for(pred, 60.0, what)

    def close(self) -> None:
        self.sim.close()


@pytest.mark.parametrize("fault", ["emcy", pytest.param("missing_tpdo", marks=pytest.mark.slow)])
def test_bus_fault_becomes_drive_io_trip(fault: str) -> None:
    """EMCY -> can_emcy, every simulated drive off at most 2 SYNCs after drive_io's trip
    sample; a TPDO that does not come -> sensor_stale (the repeated stamp), off 2 SYNCs
    after the window that missed (1 after drive_io's trip)."""
    with InProcessRos() as ros:
        rig = Rig(ros)
        try:
            sup = rig.node.supervisor
            rig.run_until(lambda: sup.state is DriveState.RUNNING and rig.answers > 20,
                          "drive_io running on the CAN samples")
            assert all(d.enabled for d in rig.sim.drives)
            assert len(rig.support) > 20 and len(rig.support.last.effort) == 6
            if fault == "emcy":
                rig.sim.call(lambda: rig.sim.drives[2].fault(0x2310))
                name = "can_emcy"
            else:
                rig.sim.call(lambda: setattr(rig.sim.drives[1], "drop_tpdo", 1))
                name = "sensor_stale"
            rig.run_until(lambda: sup.trip is not None, f"drive_io's {name} trip")
            assert sup.trip is not None and sup.trip.name == name, sup.trip
            rig.run_until(lambda: rig.sim.off_at >= 0, "the simulated drives off")
            n_trip = rig.node.trip_stamp_ns() // round(RIG.t_s * 1e9)   # newest good sample
            # EMCY in window n_trip: the backend sends the disable RPDO at once, which the
            # drives apply at the next SYNC; but drive_io's answer to sample n_trip may
            # have sent SYNC n_trip + 1 first (the EMCY comes on the bus's listener thread,
            # not in the loop), so off at SYNC n_trip + 2 at the latest: the EMCY is ahead
            # of the faulted drive's next TPDOs on its bus, so sample n_trip + 1, and SYNC
            # n_trip + 2 after it, come after the disable (a loaded run measured
            # off_at = n_trip + 2).  A missing TPDO in window n = n_trip + 1:
            # closing it sends SYNC n+1 with the repeated sample, drive_io's disable acts
            # on SYNC n+2.
            late = rig.sim.off_at - n_trip if fault == "emcy" else rig.sim.off_at - n_trip - 1
            assert late <= 2, (rig.sim.off_at, n_trip)
            assert not rig.plant.drive_enabled
            assert np.all(np.asarray(rig.sim.i_r_log[-1]) == 0)
        finally:
            rig.close()
