"""The topic contract: every topic name has a message type and a QoS profile."""

from __future__ import annotations

from exo4_description.ros.qos import CONTRACT_QOS, LATCHED_QOS, LOOP_QOS

from exo4_description import topics


def test_every_topic_has_a_type_and_a_qos() -> None:
    names = {getattr(topics, n) for n in topics.__all__
             if n.isupper() and isinstance(getattr(topics, n), str)
             and n != "DEFAULT_NAMESPACE"}
    assert names == set(topics.TYPES) == set(topics.QOS) == set(CONTRACT_QOS)
    assert all(t.count("/") == 2 and "/msg/" in t for t in topics.TYPES.values())
    assert CONTRACT_QOS[topics.DRIVE_ENABLE] is LATCHED_QOS
    assert CONTRACT_QOS[topics.TRIAL_DONE] is LATCHED_QOS
    assert CONTRACT_QOS[topics.JOINT_STATES] is LOOP_QOS
