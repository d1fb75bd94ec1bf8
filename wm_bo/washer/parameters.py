"""The model card's constants: every number the washer model uses that is not a design variable.

Values the paper fixes are marked "paper"; the rest are our choices, each with its source or
reason in ``docs/model.md`` (same names). Lengths are in mm and angles in degrees in the paper's
frame (X lateral, positive to the right seen from the front; Y up; Z from the rear to the front),
masses in kg, times in s. The MuJoCo model converts to SI.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

KGF = 9.80665  # N per kgf (standard gravity), for Table 1's kgf units

DAMPING_UNITS: dict[str, float] = {
    # Adams View's default unit system is mm, kg, N, s, so a "damping" typed into it is N*s/mm.
    "N.s/mm": 1000.0,
    # Table 1's printed unit, read literally.
    "kgf.s/mm": KGF * 1000.0,
}


@dataclass(frozen=True)
class Part:
    """A rigid part of the suspended assembly, as a homogeneous box or thin cylindrical shell.

    Attributes:
        name: Part name (also the MuJoCo body name).
        mass: Mass in kg (for the counterweights it follows from the density DV instead).
        axial: Position of the part's mass centre along the tub axis from the shaft mass centre
            P_c, in mm (positive to the front).
        radial: Offset of the mass centre from the axis, in mm, in the tilted vertical plane
            (positive up).
        shape: ``"shell"`` (thin cylindrical shell about the axis) or ``"box"``.
        size: Shell: (radius, length) in mm. Box: full edge lengths (lateral, radial, axial) mm.

    """

    name: str
    mass: float
    axial: float
    radial: float
    shape: str
    size: tuple[float, ...]


@dataclass(frozen=True)
class WasherParameters:
    """All non-DV constants of the washer model (see ``docs/model.md`` for each one's source).

    The defaults are the values the results use. Replace fields with
    ``dataclasses.replace(params, ...)`` to study a variant.
    """

    # --- fixed by the paper -------------------------------------------------------------------
    tilt_deg: float = 5.0  # paper: axis tilt theta, rising from the rear to the front
    shaft_centre: tuple[float, float, float] = (0.0, 51.4888, 71.9637)  # paper: P_c (mm)
    z_mc: float = 334.562675  # paper: Z of the tub-drum assembly's mass centre (mm)
    spring_radius: float = 329.27  # paper: radius of the springs' tub ends about the axis (mm)
    damper_radius: float = 349.8107  # paper: radius of the dampers' upper ends (mm)
    md_lower: float = 4.07e-6  # paper: Table 1 bounds of DV MD (kg/mm^3)
    md_nominal: float = 4.50e-6
    md_upper: float = 9.37e-6
    md_upper_extra_mass: float = (
        10.0  # paper: at MD's upper bound a front balancer is 10 kg heavier
    )
    duration: float = 120.0  # paper: length of one spin-up simulation (s)

    # --- our choices (docs/model.md) ----------------------------------------------------------
    # Parts of the assembly without the three counterweights (the paper's M_N, Z_mcN). The tub
    # shell's axial position is not free: Eq 5 with rho_r = 0 at MD's lower bound fixes Z_mcN,
    # and the tub shell is placed to meet it (see ``geometry.tub_shell_axial``).
    tub_mass: float = 18.0
    tub_size: tuple[float, float] = (320.0, 520.0)  # radius, length (mm)
    motor_mass: float = 10.0
    motor_size: tuple[float, float, float] = (240.0, 240.0, 80.0)
    drum_mass: float = 10.0
    drum_size: tuple[float, float] = (260.0, 440.0)
    drum_axial: float = 300.0  # drum mass centre from P_c along the axis (mm)
    unbalance_mass: float = 1.0  # kg
    unbalance_radius: float = 250.0  # mm from the axis, at the drum wall
    unbalance_size: float = 60.0  # radius of the lump, drawn and for its own inertia (mm)
    # Counterweights: front-up, front-down (density = DV MD) and rear (density from Eq 5).
    cw_front_axial: float = 510.0
    cw_front_radial: float = 300.0  # front-up at +300 mm, front-down at -300 mm
    cw_front_section: tuple[float, float] = (300.0, 62.0)  # lateral, radial edges (mm)
    cw_rear_axial: float = 20.0
    cw_rear_radial: float = 290.0
    cw_rear_section: tuple[float, float] = (300.0, 80.0)
    cw_rear_volume: float = 3.0e6  # mm^3; keeps rho_r below cast iron's over MD's range

    # Springs: cabinet ends (right spring at +X; the left one mirrors it).
    spring_cabinet: tuple[float, float] = (200.0, 560.0)  # (X_i, Y_i) mm
    # Dampers: floor ends (right dampers at +X) and the lower ends' nominal Z.
    front_damper_floor: tuple[float, float] = (230.0, -460.0)  # (X_m, Y_m) mm
    rear_damper_floor: tuple[float, float] = (190.0, -460.0)  # (X_f, Y_f) mm
    front_damper_z_nominal: float = 530.0  # Z_m at the nominal side angle (mm)
    rear_damper_z_nominal: float = 125.0  # Z_f at the nominal side angle (mm)
    damping_unit: str = "N.s/mm"  # reading of Table 1's damping (DAMPING_UNITS)
    # Parasitic damping of each spring (coil and hook friction, the door bellows' share), N*s/m.
    spring_damping: float = 0.0

    # Front-top sensor: on the tub's front rim, at the top.
    sensor_axial: float = 530.0
    sensor_radial: float = 330.0

    # Spin profile (monotone, fixed ramp rate; docs/model.md "Spin profile").
    spin_knots: tuple[tuple[float, float], ...] = ((0.0, 0.0), (10.0, 95.0), (30.0, 110.0))
    ramp_rate_rpm_s: float = 22.75  # after the last knot, up to W; 1700 rpm is reached at 99.9 s
    servo_gain: float = 200.0  # velocity servo gain kv (N*m*s/rad)

    gravity: float = 9.81  # m/s^2

    def with_(self, **changes: object) -> WasherParameters:
        """A copy with some fields replaced."""
        return replace(self, **changes)

    @property
    def damping_factor(self) -> float:
        """Multiplier from DV C's number to N*s/m under :attr:`damping_unit`."""
        try:
            return DAMPING_UNITS[self.damping_unit]
        except KeyError:
            raise ValueError(
                f"damping_unit {self.damping_unit!r} is not known; allowed: "
                f"{', '.join(DAMPING_UNITS)}"
            ) from None

    @property
    def cw_front_volume(self) -> float:
        """Volume of one front counterweight (mm^3).

        The paper defines MD's upper bound as the density at which a front balancer of unchanged
        volume weighs 10 kg more than at nominal, which fixes the volume.
        """
        return self.md_upper_extra_mass / (self.md_upper - self.md_nominal)


DEFAULT_PARAMETERS = WasherParameters()
