"""Layer 1: the boot-up wait of exo4_drivers.canopen.boot, with no bus."""

from __future__ import annotations

from types import SimpleNamespace

import canopen
from exo4_drivers.canopen.boot import _reset_and_wait_for_bootup


def _node(network: canopen.Network, answer: bytes | None) -> SimpleNamespace:
    """A node whose reset communication is answered inside send_command itself."""

    def send_command(code: int) -> None:
        assert code == 0x82
        if answer is not None:
            network.notify(0x700 + 5, bytearray(answer), 0.0)

    return SimpleNamespace(id=5, network=network, nmt=SimpleNamespace(send_command=send_command))


def test_a_boot_up_that_arrives_before_the_wait_is_not_lost() -> None:
    """A device that answers at once (the simulated rig does) boots; the listener is gone
    afterwards, other subscribers of the heartbeat COB-ID are kept."""
    net = canopen.Network()
    seen: list[bytes] = []
    net.subscribe(0x705, lambda can_id, data, ts: seen.append(bytes(data)))
    assert _reset_and_wait_for_bootup(_node(net, b"\x00"), timeout=5.0)
    assert seen == [b"\x00"] and len(net.subscribers[0x705]) == 1


def test_a_heartbeat_that_is_not_a_boot_up_does_not_count() -> None:
    """An OPERATIONAL heartbeat in answer to the reset is not a boot-up: the wait ends
    False at its timeout."""
    net = canopen.Network()
    assert not _reset_and_wait_for_bootup(_node(net, b"\x05"), timeout=0.05)
    assert not _reset_and_wait_for_bootup(_node(net, None), timeout=0.05)
    assert 0x705 not in net.subscribers
