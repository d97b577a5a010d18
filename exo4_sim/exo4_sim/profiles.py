"""Plant profiles: which modelling assumptions a simulated run makes (rig.yaml `sim_profiles`).

`rig` (Section 7's rig; the graph always runs it), `paper` (Section 5's Simulink
assumptions) and `paper_rated` (the paper's with the 10 V limit).  `controller_rig` is
what controller and plant both see, `plant_rig` the true rig's extra.  What each
assumes: docs/design/profiles.md and docs/design/section5.md.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from exo4_description.params import check_fields, from_rig, param

from exo4_description.config import RigConfig, load_rig

from .errors import SimError

__all__ = ["PlantProfile", "PROFILES", "LINEAR_RANGE", "profile", "rated_scaling", "linear_range"]

PROFILES = ("rig", "paper", "paper_rated")
# The linear drives' command range, as a multiple of v_c_max: V_dc, v_c_max and i_s_max are
# scaled together (k_r, h_c and so the drive dynamics unchanged), so nothing saturates in
# practice; a run that reached it would show |i_r| at 1000 x 10 V in its summary.
LINEAR_RANGE = 1.0e3
_PERTURBATIONS = ("default", "nominal")


@dataclass(frozen=True)
class PlantProfile:
    """One set of modelling assumptions (docs/design/profiles.md).

    The declarations' defaults are the paper profile's (rig.yaml sim_profiles.paper);
    `PlantProfile.rig()` is the rig as rig.yaml describes it (every switch at "no change").
    """

    support_stops: bool = param(bool, unit="-", rig="sim_profiles.paper.support_stops",
                                description="the supports' travel ends in a hard stop "
                                            "(False: pure springs, eq. 19)")
    gear_loss: bool = param(bool, unit="-", rig="sim_profiles.paper.gear_loss",
                            description="the gearheads' torque-proportional loss (False: "
                                        "eqs. 10-11, viscous friction only)")
    perturbation: str = param(str, unit="-", rig="sim_profiles.paper.perturbation",
                              choices=_PERTURBATIONS,
                              description="the plant's mismatch (exo4_sim.perturbation)")
    rated_torque_at_v_c_max: bool = param(bool, unit="-",
                                          rig="sim_profiles.paper.rated_torque_at_v_c_max",
                                          description="10 V asks for Table C4's rated "
                                                      "torque (rated_scaling)")
    reference_same_tick: bool = param(bool, unit="-",
                                      rig="sim_profiles.paper.reference_same_tick",
                                      description="the current loop uses this tick's q_r")
    linear_drives: bool = param(bool, unit="-", rig="sim_profiles.paper.linear_drives",
                                description="eqs. (10)-(11) without a command or current "
                                            "limit (False: i_r saturates at 10 V)")
    name: str = "paper"

    def __post_init__(self) -> None:
        check_fields(self, SimError, f"sim_profiles.{self.name}")

    @classmethod
    def rig(cls) -> PlantProfile:
        """The rig profile: rig.yaml's plant unchanged (stops, gear loss, the documented
        mismatch, 10 V = i_s_max, q_r one period late as in the ROS graph)."""
        return cls(name="rig", support_stops=True, gear_loss=True, perturbation="default",
                   rated_torque_at_v_c_max=False, reference_same_tick=False,
                   linear_drives=False)

    def controller_rig(self, rig: RigConfig) -> RigConfig:
        """The rig both the controller and the plant are built from under this profile."""
        out = rated_scaling(rig) if self.rated_torque_at_v_c_max else rig
        return linear_range(out) if self.linear_drives else out

    def plant_rig(self, rig: RigConfig) -> RigConfig:
        """The nominal rig the plant perturbs: `controller_rig` plus the plant-only changes."""
        out = self.controller_rig(rig)
        if not self.gear_loss:
            out = dataclasses.replace(out, drives=tuple(
                dataclasses.replace(d, gear_efficiency=1.0) for d in out.drives))
        return out


def rated_scaling(rig: RigConfig) -> RigConfig:
    """The drives scaled so that i_r = v_c_max asks for the rated output torque.

    i_s_max = tau_rated / (eta k_t) (h_c = v_c_max / i_s_max), and k_c scaled by the
    inverse of h_c's change so h_c k_c, and with it the current loop's dynamics
    (rig.yaml: the technical optimum), stay as they were.
    """
    drives = []
    for d, tau in zip(rig.drives, rig.joints.tau_rated, strict=True):
        i_s = float(tau) / (d.eta * d.k_t)
        drives.append(dataclasses.replace(d, i_s_max=i_s, k_c=d.k_c * i_s / d.i_s_max))
    return dataclasses.replace(rig, drives=tuple(drives))


def linear_range(rig: RigConfig) -> RigConfig:
    """The drives with LINEAR_RANGE times their command range: V_dc, v_c_max and i_s_max
    scaled together, so k_r = V_dc / v_c_max and h_c = v_c_max / i_s_max (the drive's
    dynamics and the meaning of a volt of i_r) stay as they were."""
    return dataclasses.replace(rig, drives=tuple(
        dataclasses.replace(d, V_dc=d.V_dc * LINEAR_RANGE, v_c_max=d.v_c_max * LINEAR_RANGE,
                            i_s_max=d.i_s_max * LINEAR_RANGE) for d in rig.drives))


def profile(name: str, rig: RigConfig | None = None) -> PlantProfile:
    """The named profile, the paper's from `rig` (default: the installed rig.yaml);
    `paper_rated` is the paper's with the 10 V command limit kept (10 V = the rated torque:
    what saturation at the rated torques does)."""
    if name not in PROFILES:
        raise SimError(f"profile: expected one of {PROFILES}, got {name!r}")
    if name == "rig":
        return PlantProfile.rig()
    paper = from_rig(PlantProfile, rig if rig is not None else load_rig(), SimError,
                     "sim_profiles.paper")
    if name == "paper_rated":
        return dataclasses.replace(paper, name="paper_rated", linear_drives=False)
    return paper
