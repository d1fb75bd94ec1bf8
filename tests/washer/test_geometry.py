"""Geometry (Eqs 2-15) and mass properties (Eq 5) against their defining equations."""

import numpy as np
import pytest

from wm_bo.design_space import DV_BY_NAME, DesignError, make_design, nominal_design
from wm_bo.washer import geometry as geo
from wm_bo.washer.mass import composite, mass_parts, rear_density
from wm_bo.washer.parameters import DEFAULT_PARAMETERS as P

TOL = 1e-9  # mm (and deg): the points come from closed-form roots, so only round-off remains


def random_designs(n, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        out.append(
            make_design({k: rng.uniform(dv.lower, dv.upper) for k, dv in DV_BY_NAME.items()})
        )
    corners = [
        make_design({k: getattr(dv, b) for k, dv in DV_BY_NAME.items()}) for b in ("lower", "upper")
    ]
    return out + corners + [nominal_design()]


DESIGNS = random_designs(30)


def radius_error(point, radius):
    # Eq 13 residual X''^2 + Y''^2 - R^2 divided by 2R: the radial distance error (mm).
    return abs(geo.cylinder_residual(P, point, radius)) / (2 * radius)


@pytest.mark.parametrize("design", DESIGNS)
def test_points_satisfy_defining_equations(design):
    g = geo.suspension_geometry(design, P)
    tan_a = np.tan(np.deg2rad(design["A"]))
    for s, sign in ((0, -1.0), (1, +1.0)):  # right spring: Eq 4's "-" sign; left: "+"
        i, j = g.spring_cabinet[s], g.spring_tub[s]
        assert abs(j[2] - P.z_mc) < TOL  # plane Z = Z_mc
        assert radius_error(j, P.spring_radius) < TOL  # on the tub cylinder
        assert abs(j[0] - (i[0] + sign * (i[1] - j[1]) * tan_a)) < TOL  # Eq 2a
        # Eq 2b with Eqs 3-4 as printed (these are free of typos).
        t = np.deg2rad(P.tilt_deg)
        x0, y0, z0 = P.shaft_centre
        a1, a2 = sign * tan_a, np.cos(t)
        b1, b2 = i[0] + sign * i[1] * tan_a, y0 * np.cos(t) + (P.z_mc - z0) * np.sin(t)
        a, b, c = a1**2 + a2**2, a1 * b1 + a2 * b2, b1**2 + b2**2 - P.spring_radius**2
        assert abs(j[1] - (b + np.sqrt(b * b - a * c)) / a) < TOL
    for d, (beta, gamma) in enumerate(
        [(design["FA"], design["DFR"])] * 2 + [(design["RA"], design["DRR"])] * 2
    ):
        m, n = g.damper_floor[d], g.damper_tub[d]
        side = 1.0 if m[0] > 0 else -1.0
        assert radius_error(n, P.damper_radius) < TOL  # Eq 13
        cot_b, cot_g = 1 / np.tan(np.deg2rad(beta)), 1 / np.tan(np.deg2rad(gamma))
        assert abs(n[0] - (m[0] - side * (n[1] - m[1]) * cot_b)) < TOL  # Eq 8 (mirrored for B, D)
        assert abs((n[2] - m[2]) - (n[1] - m[1]) * cot_g) < TOL  # the plane of Eq 10
        assert n[1] > m[1]  # the tub end is above its floor end
    # Eq 9 as intended: n, q, m, p coplanar.
    for a, b in ((0, 1), (2, 3)):
        m, p, n, q = g.damper_floor[a], g.damper_floor[b], g.damper_tub[a], g.damper_tub[b]
        assert abs(np.dot(np.cross(p - m, n - m), q - m)) < 1e-6  # mm^3 of volumes ~1e7


@pytest.mark.parametrize("design", DESIGNS)
def test_recomputed_angles_equal_design_variables(design):
    g = geo.suspension_geometry(design, P)
    for s in range(2):
        assert abs(geo.spring_angle(g.spring_cabinet[s], g.spring_tub[s]) - design["A"]) < TOL
    for d, (fa, sa) in enumerate([("FA", "DFR")] * 2 + [("RA", "DRR")] * 2):
        m, n = g.damper_floor[d], g.damper_tub[d]
        assert abs(geo.damper_front_angle(m, n) - design[fa]) < TOL
        assert abs(geo.damper_side_angle(m, n) - design[sa]) < TOL


@pytest.mark.parametrize("design", DESIGNS[:5])
def test_left_mirrors_right(design):
    g = geo.suspension_geometry(design, P)
    flip = np.array([-1.0, 1.0, 1.0])
    for pts in (g.spring_cabinet, g.spring_tub):
        np.testing.assert_allclose(pts[1], pts[0] * flip, atol=TOL)
    for pts in (g.damper_floor, g.damper_tub):
        np.testing.assert_allclose(pts[1], pts[0] * flip, atol=TOL)
        np.testing.assert_allclose(pts[3], pts[2] * flip, atol=TOL)


def test_nominal_design_reproduces_table1_angles_and_nominal_floor_ends():
    g = geo.suspension_geometry(nominal_design(), P)
    assert geo.spring_angle(g.spring_cabinet[0], g.spring_tub[0]) == pytest.approx(12.87, abs=TOL)
    assert geo.damper_front_angle(g.damper_floor[0], g.damper_tub[0]) == pytest.approx(68.28)
    assert geo.damper_front_angle(g.damper_floor[2], g.damper_tub[2]) == pytest.approx(80.96)
    assert geo.damper_side_angle(g.damper_floor[0], g.damper_tub[0]) == pytest.approx(80.24)
    assert geo.damper_side_angle(g.damper_floor[2], g.damper_tub[2]) == pytest.approx(84.95)
    assert g.front_damper_z == pytest.approx(P.front_damper_z_nominal, abs=TOL)
    assert g.rear_damper_z == pytest.approx(P.rear_damper_z_nominal, abs=TOL)


def test_side_angle_moves_only_the_floor_end_at_nominal_front_angle():
    base = geo.suspension_geometry(nominal_design(), P)
    for v in (70.25, 90.22):
        g = geo.suspension_geometry(make_design({"DFR": v}), P)
        np.testing.assert_allclose(g.damper_tub[0], base.damper_tub[0], atol=TOL)
        assert g.front_damper_z != pytest.approx(base.front_damper_z)
    # Table 3's optima (DFR 538.0-538.6 mm, DRR 100.2-147.5 mm) lie inside our ranges.
    lo = geo.suspension_geometry(make_design({"DFR": 70.25, "DRR": 74.95}), P)
    hi = geo.suspension_geometry(make_design({"DFR": 90.22, "DRR": 94.95}), P)
    assert lo.front_damper_z < 537.9 and hi.front_damper_z > 538.7
    assert lo.rear_damper_z < 100.2 and hi.rear_damper_z > 147.5


def test_eq5_rear_density_bounds_and_mass_centre():
    assert rear_density(P.md_lower, P) == pytest.approx(0.0, abs=1e-18)
    front = {
        md: next(p for p in mass_parts(md, P) if p.name == "cw_front_up").mass
        for md in (P.md_nominal, P.md_upper)
    }
    assert front[P.md_upper] - front[P.md_nominal] == pytest.approx(10.0, abs=1e-9)
    for md in np.linspace(P.md_lower, P.md_upper, 7):
        _, com, _ = composite(mass_parts(md, P))
        assert com[2] == pytest.approx(P.z_mc, abs=1e-9)  # Eq 5 keeps Z_mc
        assert com[0] == pytest.approx(0.0, abs=1e-12)
        assert rear_density(md, P) >= 0.0


def test_composite_inertia_is_parallel_axis_consistent():
    parts = mass_parts(P.md_nominal, P)
    mass, com, inertia = composite(parts)

    def steiner(m, r):
        return m * ((r @ r) * np.eye(3) - np.outer(r, r))

    # About another point, the sum over parts must equal the composite moved by Steiner's rule.
    point = com / 1e3 + np.array([0.1, -0.2, 0.05])
    direct = sum(p.inertia + steiner(p.mass, p.com / 1e3 - point) for p in parts)
    np.testing.assert_allclose(direct, inertia + steiner(mass, com / 1e3 - point), atol=1e-12)
    assert np.all(np.linalg.eigvalsh(inertia) > 0)


def test_damper_missing_the_cylinder_is_a_clear_error():
    far = P.with_(front_damper_floor=(900.0, -460.0))
    with pytest.raises(geo.GeometryError, match=r"front dampers \(FA, DFR\): no real solution"):
        geo.suspension_geometry(nominal_design(), far)
    assert issubclass(geo.GeometryError, DesignError)


def test_out_of_range_design_names_the_bounds():
    with pytest.raises(DesignError, match=r"FA=90.*\[65.5, 71.5\]"):
        make_design({"FA": 90})
    with pytest.raises(DesignError, match="unknown design variable 'Q'"):
        make_design({"Q": 1.0})
