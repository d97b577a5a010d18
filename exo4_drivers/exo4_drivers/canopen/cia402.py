"""The CiA 402 power state machine, one step per control period, without waiting.

For the latest statusword and the wanted state, the controlword to send in this period
(python-canopen's tables, never its blocking setter).  Disable is DISABLE VOLTAGE
(controlword 0x0000): no torque at once.  Why not quick stop: docs/design/canopen.cia402.md.
"""

from __future__ import annotations

from functools import cache

from canopen.profiles.p402 import State402

__all__ = ["state_of", "controlword_for", "OPERATION_ENABLED", "FAULT", "FAULT_RESET",
           "DISABLE_VOLTAGE"]

OPERATION_ENABLED = "OPERATION ENABLED"
FAULT = "FAULT"
FAULT_REACTION = "FAULT REACTION ACTIVE"
SWITCH_ON_DISABLED = "SWITCH ON DISABLED"
DISABLE_VOLTAGE = State402.CW_DISABLE_VOLTAGE
FAULT_RESET = State402.CW_SWITCH_ON_DISABLED      # bit 7, acts on its rising edge
UNKNOWN = "UNKNOWN"


@cache          # a statusword is 16 bits: at most 65536 entries
def state_of(statusword: int) -> str:
    """The CiA 402 state name of a statusword (python-canopen's names)."""
    for name, (mask, value) in State402.SW_MASK.items():
        if statusword & mask == value:
            return name
    return UNKNOWN


@cache
def controlword_for(statusword: int, *, enable: bool, reset_fault: bool,
                    previous: int) -> int:
    """The controlword for this period.

    enable: walk towards OPERATION ENABLED (shutdown, switch on, enable operation), one
    transition per period; False: DISABLE VOLTAGE.  reset_fault: in FAULT, send the
    fault-reset edge (0x00 then 0x80 on the next period); without it a fault stays.
    previous: the controlword sent last period (for the edge).
    """
    state = state_of(statusword)
    if state in (FAULT, FAULT_REACTION):
        if reset_fault and state == FAULT:
            return FAULT_RESET if previous != FAULT_RESET else DISABLE_VOLTAGE
        return DISABLE_VOLTAGE
    if not enable:
        return DISABLE_VOLTAGE
    if state == OPERATION_ENABLED:
        return State402.CW_OPERATION_ENABLED
    target = State402.next_state_indirect(state)
    if target is None:
        return DISABLE_VOLTAGE
    cw = State402.TRANSITIONTABLE.get((state, target))
    return DISABLE_VOLTAGE if cw is None else int(cw)
