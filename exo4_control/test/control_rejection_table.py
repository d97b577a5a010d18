"""Print the load-torque rejection table of test_ctl_rejection (dB re no compensation).

Run from this directory: python control_rejection_table.py [omega_oc/omega_n ...]
"""

from __future__ import annotations

import sys

from control_rejection import FREQS, JOINTS, db, simulate


def main(ratios: tuple[float | None, ...] = (None, 1.0, 5.0)) -> None:
    none = simulate("none")
    sltc = simulate("sltc")
    for ratio in ratios:
        dob = simulate("dob_dltc", ratio)
        label = "0.2 (rig)" if ratio is None else f"{ratio:g}"
        print(f"omega_oc/omega_n = {label}")
        print("joint  signal   none[rad]   SLTC[dB]  DOB-DLTC[dB]  DOB-DLTC re SLTC[dB]")
        for j in JOINTS:
            for f in (0.0, *FREQS):
                name = "step" if f == 0.0 else f"{f:g} Hz"
                c = (j, f)
                print(f"q{j + 1}     {name:7s} {none[c]:10.3e}  {db(sltc[c], none[c]):8.1f}"
                      f"  {db(dob[c], none[c]):12.1f}  {db(dob[c], sltc[c]):12.1f}")
        print()


if __name__ == "__main__":
    main(tuple(float(a) for a in sys.argv[1:]) or (None, 1.0, 5.0))
