"""A user's MJCF without foot sites (SPEC §13, README "Your robot").

A leg may name, instead of its foot site, the foot's sphere geom (``foot_geom``)
or the foot's body (``foot_body``); ``prepare_mjcf`` adds the derived site and
records it in ``spec_changes``. Go1's shipped MJCF with its foot sites stripped
must give Go1's chain and kinematics; a missing foot says what to add where.
"""

import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_robots import GO1, _copy_spec

from jaxslip import cli, robot_check, robots
from jaxslip.errors import InputError
from jaxslip.model import kinematics

UNITREE = {"LF": "FL", "RF": "FR", "LH": "RL", "RH": "RR"}
_SITE = re.compile(r'\n\s*<site name="(FL|FR|RL|RR)_foot"[^>]*/>')
_GEOM = re.compile(r'<geom name="(FL|FR|RL|RR)_foot" type="sphere" size="([^"]+)" pos="([^"]+)"')


def _no_sites(xml: str) -> str:
    out, n = _SITE.subn("", xml)
    assert n == 4
    return out


def _toe_bodies(xml: str) -> str:
    """No foot sites; each foot sphere in a fixed (massless) body ``<leg>_toe`` at its centre."""
    out, n = _GEOM.subn(r'<body name="\1_toe" pos="\3"><geom name="\1_foot" type="sphere" '
                        r'size="\2"', _no_sites(xml))  # fmt: skip
    assert n == 4
    return out.replace('class="foot" />', 'class="foot" /></body>')


def _markers(xml: str) -> str:
    """No foot sites; a geom-less body ``<leg>_toe`` at each foot sphere's centre (on the calf)."""
    out, n = _GEOM.subn(r'<body name="\1_toe" pos="\3" /><geom name="\1_foot" type="sphere" '
                        r'size="\2" pos="\3"', _no_sites(xml))  # fmt: skip
    assert n == 4
    return out


def _legs(**fields):
    """A spec edit: every leg's foot named by ``fields`` (``{u}``: Unitree's leg name)."""

    def edit(spec):
        for leg, entry in spec["legs"].items():
            for key in ("foot", "foot_geom"):
                entry.pop(key, None)
            entry.update({k: v.format(u=UNITREE[leg]) for k, v in fields.items()})

    return edit


CASES = {
    # the site at the sphere's centre, on the calf; named after the geom
    "geom": (_no_sites, {"foot_geom": "{u}_foot"}, "{u}_foot", "at the centre of sphere geom"),
    # the calf's only sphere geom: the site at its centre, named after the body
    "body": (_no_sites, {"foot_body": "{u}_calf"}, "{u}_calf", "at the centre of its sphere"),
    # a foot body holding the sphere
    "toe_body": (_toe_bodies, {"foot_body": "{u}_toe"}, "{u}_toe", "at the centre of its sphere"),
    # a foot body without geoms, the sphere on the calf: the site at the body's origin
    "marker_body": (_markers, {"foot_body": "{u}_toe", "foot_geom": "{u}_foot"}, "{u}_toe",
                    "at its origin"),
}  # fmt: skip


@pytest.mark.parametrize("case", list(CASES))
def test_derived_foot_site_gives_go1s_robot(tmp_path, case):
    edit_mjcf, fields, site, where = CASES[case]
    path = _copy_spec(tmp_path, "go1", edit_spec=_legs(**fields), edit_mjcf=edit_mjcf)
    assert not re.findall(r"<site name=\"\w+_foot\"", path.with_name("go1.xml").read_text())
    mine = robots.load(path)
    u = [UNITREE[leg] for leg in ("LF", "RF", "LH", "RH")]
    assert mine.foot_sites == tuple(site.format(u=x) for x in u)
    assert mine.foot_geoms == GO1.foot_geoms
    added = [c for c in mine.spec_changes if c.startswith("added the foot site")]
    assert len(added) == 4 and all(where in c for c in added), mine.spec_changes
    assert "'FL_calf' at (0, 0, -0.213) m" in added[0] or "'FL_toe' at (0, 0, 0) m" in added[0]
    for name, a, b in zip(GO1.chain._fields, mine.chain, GO1.chain, strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9, err_msg=name)
    for key in ("mass_kg", "nominal_height_m", "leg_length_m", "foot_radius_m"):
        assert getattr(mine, key) == pytest.approx(getattr(GO1, key), rel=0, abs=1e-9), key
    np.testing.assert_allclose(mine.inertia_nominal_b, GO1.inertia_nominal_b, rtol=0, atol=1e-9)
    # kinematics: the chain as Go1's, and MuJoCo's derived site where the chain's foot is
    q = np.random.default_rng(3).uniform(GO1.joint_lower, GO1.joint_upper, (20, 12))
    with jax.enable_x64(True):
        for fn in (kinematics.foot_positions, kinematics.leg_jacobians):
            got, want = (np.asarray(fn(r, jnp.asarray(q))) for r in (mine, GO1))
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
    pos_err, jac_err = robot_check.kinematics_error(mine, samples=20)
    assert pos_err <= 1e-9 and jac_err <= 1e-9


def _error(tmp_path, edit_spec, edit_mjcf=_no_sites) -> InputError:
    path = _copy_spec(tmp_path, "go1", edit_spec=edit_spec, edit_mjcf=edit_mjcf)
    with pytest.raises(InputError) as err:
        robots.load(path)
    assert err.value.source == str(path)
    return err.value


HINT = "; sphere geoms below knee body 'FL_calf': 'FL_foot' (e.g. foot_geom = \"FL_foot\")"


def test_missing_site_says_what_to_name(tmp_path, capsys):
    err = _error(tmp_path, _legs(foot="{u}_foot"))
    assert err.field == "legs.LF.foot"
    assert err.problem == (
        "no site 'FL_foot' in the MJCF; name a site, or give foot_geom = "
        '"..." (a sphere geom) or foot_body = "..." instead of foot' + HINT
    )
    # jaxslip robot check: exit 2, one line naming the file, the field and the fix
    path = tmp_path / "my_go1" / "robot.toml"
    assert cli.main(["robot", "check", str(path), "--no-walk"]) == 2
    msg = capsys.readouterr().err
    assert msg.count("\n") == 1 and f"{path}: legs.LF.foot: no site 'FL_foot'" in msg


def test_no_foot_at_all_says_what_to_add(tmp_path):
    err = _error(tmp_path, _legs())
    assert err.field == "legs.LF.foot"
    assert err.problem == ('missing: add to [legs.LF] foot = "..." (a site at the foot sphere\'s '
                           'centre), foot_geom = "..." (a sphere geom) or foot_body = "..."'
                           + HINT)  # fmt: skip


@pytest.mark.parametrize(
    "fields, edit_mjcf, field, text",
    [
        ({"foot_body": "{u}_shin"}, _no_sites, "legs.LF.foot_body",
         "no body 'FL_shin' in the MJCF; give foot_body"),
        ({"foot_geom": "{u}_toe"}, _no_sites, "legs.LF.foot_geom", "no geom 'FL_toe' in the MJCF"),
        ({"foot_body": "{u}_toe"}, _markers, "legs.LF.foot_geom",
         "missing: body 'FL_toe' has no sphere geom; add foot_geom = \"...\""),
        ({"foot_body": "{u}_thigh", "foot_geom": "{u}_foot"}, _no_sites, "legs.LF.foot_body",
         "(at its origin) is 0.426 m from the centre of foot_geom 'FL_foot'"),
    ],
)  # fmt: skip
def test_bad_foot_names_the_field(tmp_path, fields, edit_mjcf, field, text):
    err = _error(tmp_path, _legs(**fields), edit_mjcf)
    assert err.field == field and text in err.problem, err.problem
    assert "below knee body 'FL_calf'" in err.problem or "foot_geom" in err.problem


def test_foot_and_foot_body_exclude_each_other(tmp_path):
    err = _error(tmp_path, _legs(foot="{u}_foot", foot_body="{u}_calf"), edit_mjcf=None)
    assert err.field == "legs.LF.foot_body" and "not both" in err.problem


def _vendor(xml: str) -> str:
    """Go1 as vendor MJCFs come: no foot sites, unnamed foot spheres, a visual mesh whose file
    is not there, and the trunk's inertia as ``fullinertia``."""
    out, n = re.subn(r'<geom name="(FL|FR|RL|RR)_foot" type="sphere"', '<geom type="sphere"',
                     _no_sites(xml))  # fmt: skip
    assert n == 4
    w, x, y, z = (-0.00342088, 0.705204, 0.000106698, 0.708996)
    q = np.array([w, x, y, z]) / np.linalg.norm([w, x, y, z])
    w, x, y, z = q
    rot = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])  # fmt: skip
    full = rot @ np.diag([0.0716565, 0.0630105, 0.0168101]) @ rot.T
    values = " ".join(f"{v:.17g}" for v in (*np.diag(full), full[0, 1], full[0, 2], full[1, 2]))
    trunk = ('<inertial pos="0.0223 0.002 -0.0005" quat="-0.00342088 0.705204 0.000106698 '
             '0.708996" mass="5.204" diaginertia="0.0716565 0.0630105 0.0168101" />')  # fmt: skip
    assert trunk in out
    out = out.replace(trunk, f'<inertial pos="0.0223 0.002 -0.0005" mass="5.204" '
                      f'fullinertia="{values}" /><geom type="mesh" mesh="trunk_mesh" '
                      'contype="0" conaffinity="0" />')  # fmt: skip
    return out.replace("<worldbody>", '<asset><mesh name="trunk_mesh" file="no/such/trunk.obj" '
                       "/></asset>\n  <worldbody>", 1)  # fmt: skip


def test_vendor_mjcf_without_sites_names_or_meshes_loads(tmp_path):
    """Unnamed foot spheres are named, missing meshes dropped, fullinertia replaced."""
    path = _copy_spec(tmp_path, "go1", edit_spec=_legs(foot_body="{u}_calf"), edit_mjcf=_vendor)
    mine = robots.load(path)
    assert mine.foot_geoms == tuple(f"{UNITREE[leg]}_calf_foot" for leg in ("LF", "RF", "LH", "RH"))
    changes = "; ".join(mine.spec_changes)
    assert "mesh and texture files not found" in changes and "1 mesh geoms" in changes
    assert "named the foot sphere of body 'FL_calf' 'FL_calf_foot'" in changes
    for name, a, b in zip(GO1.chain._fields, mine.chain, GO1.chain, strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9, err_msg=name)
    assert mine.mass_kg == pytest.approx(GO1.mass_kg, abs=1e-9)
    np.testing.assert_allclose(mine.inertia_nominal_b, GO1.inertia_nominal_b, rtol=0, atol=1e-7)
    pos_err, jac_err = robot_check.kinematics_error(mine, samples=20)
    assert pos_err <= 1e-9 and jac_err <= 1e-9

    # a body whose mass comes from its (missing) meshes cannot be loaded: the error says why
    def no_inertial(xml):
        out = re.sub(r'<inertial pos="0.0223 0.002 -0.0005" mass="5.204" fullinertia="[^"]*" />',
                     "", _vendor(xml))  # fmt: skip
        assert "fullinertia" not in out
        return out

    path = _copy_spec(tmp_path / "x", "go1", edit_spec=_legs(foot_body="{u}_calf"),
                      edit_mjcf=no_inertial)  # fmt: skip
    with pytest.raises(InputError) as err:
        robots.load(path)
    assert err.value.source == str(path.with_name("go1.xml"))  # the MJCF is at fault
    assert "body 'trunk' takes its mass from mesh geoms" in err.value.problem
    assert "no/such/trunk.obj" in err.value.problem
