"""A spec's MJCF, prepared for jaxslip (SPEC §2, §13): ``prepare_mjcf``, with MuJoCo.

Only the four foot spheres collide, only with the ground plane; the solver
options are ``PHYSICS`` (or the spec's ``[physics]``); a foot the spec names by
its sphere geom or body gets its site (``_feet``). With ``jaxslip.robots.build``
(which reads the prepared model into a ``Robot``), the only modules of
``jaxslip.robots`` that use MuJoCo: each imports it inside the functions that
need it, so that ``import jaxslip.robots`` (and the runtime, whose robot comes
from a config) loads no MuJoCo.
"""

import json
import math
import os
import pathlib

import numpy as np

from jaxslip import schema
from jaxslip.errors import InputError

#: Solver options every robot is simulated with unless its spec says otherwise
#: (BENCHMARKS.md "Solver settings": 4 x 8 is where the labels stop depending on the solver).
PHYSICS = {
    "timestep": 0.001,
    "cone": "elliptic",
    "integrator": "Euler",
    "solver": "Newton",
    "iterations": 4,
    "ls_iterations": 8,
    "impratio": 1.0,
}


def _physics_changes(model, physics: dict) -> dict:
    """Solver options of ``physics`` the compiled model does not have yet."""
    import mujoco

    enums = {
        "cone": {"pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL,
                 "elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC},
        "integrator": {"euler": mujoco.mjtIntegrator.mjINT_EULER,
                       "rk4": mujoco.mjtIntegrator.mjINT_RK4,
                       "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
                       "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST},
        "solver": {"newton": mujoco.mjtSolver.mjSOL_NEWTON, "cg": mujoco.mjtSolver.mjSOL_CG,
                   "pgs": mujoco.mjtSolver.mjSOL_PGS},
    }  # fmt: skip
    out = {}
    for key, value in physics.items():
        if key in enums:
            want = enums[key].get(str(value).lower())
            if want is None:
                raise InputError("physics", key, f"unknown value {value!r}")
        else:
            want = value
        have = getattr(model.opt, key)
        if (int(have) != int(want)) if key in enums or key.endswith("iterations") else (
                not math.isclose(float(have), float(want))):  # fmt: skip
            out[key] = want
    return out


def _foot_hint(model, entry: dict) -> str:
    """The end of a foot error: the sphere geoms on the leg's knee body or below it."""
    import mujoco

    knee = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, entry["joints"][2])
    if knee < 0:
        return ""
    knee_body = int(model.jnt_bodyid[knee])
    spheres = [g for g in range(model.ngeom)
               if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE
               and (model.geom_bodyid[g] == knee_body
                    or _body_path(model, knee_body, int(model.geom_bodyid[g])))]  # fmt: skip
    where = f"knee body {model.body(knee_body).name!r}"
    named = [model.geom(g).name for g in spheres if model.geom(g).name]
    if named:
        return (f"; sphere geoms below {where}: {', '.join(map(repr, named))} "
                f"(e.g. foot_geom = {json.dumps(named[0])})")  # fmt: skip
    if spheres:
        return f"; the sphere geoms below {where} have no name: name the foot's in the MJCF"
    return f"; no sphere geom below {where}: add the foot's sphere geom to the MJCF"


def _feet(model, spec: dict, source: str) -> list[dict]:
    """Each leg's foot site and sphere geom in a compiled MJCF, deriving the site if need be.

    A leg names its foot (``legs.<leg>``) by one of:

    - ``foot``: a site of the MJCF at the foot sphere's centre; ``foot_geom``
      (default: the site's name) is the sphere;
    - ``foot_geom`` alone: the site is derived at that sphere geom's centre, on
      the geom's body;
    - ``foot_body``: the site is derived on that body, at the centre of its sphere
      geom if it has exactly one (which is the foot geom unless ``foot_geom`` says
      otherwise), else at the body's origin (``foot_geom`` then names the sphere,
      whose centre must be there).

    A derived site is named after the geom or body it comes from (``<name>_site``
    where the MJCF has a site of that name already); ``prepare_mjcf`` adds it. An
    unnamed sphere of a ``foot_body`` is named ``<body>_foot`` in the prepared MJCF.

    Returns:
      per leg (jaxslip's order) a dict: ``site`` and ``geom`` (names), ``gid`` (the
      geom's id in ``model``) and, for a derived site, ``body`` (name), ``pos`` (in
      the body's frame), ``rule`` (where it was put, for ``spec_changes``) and
      ``name_geom`` (the body's only sphere has no name: ``geom`` is given to it).

    Raises:
      InputError: no foot given, a named site, geom or body missing, a foot geom
        not a sphere, naming the field and what to add.
    """
    import mujoco

    obj, sphere = mujoco.mjtObj, mujoco.mjtGeom.mjGEOM_SPHERE
    taken = {model.site(s).name for s in range(model.nsite)}
    used, renamed = {}, {}  # renamed: a name given to an unnamed foot sphere -> (body, geom id)
    out = []
    for leg in schema.LEGS:
        entry, where = spec["legs"][leg], f"legs.{leg}"
        site, geom, body = (entry.get(k) for k in ("foot", "foot_geom", "foot_body"))
        hint = _foot_hint(model, entry)
        if site is not None and mujoco.mj_name2id(model, obj.mjOBJ_SITE, site) < 0:
            raise InputError(source, f"{where}.foot", f"no site {site!r} in the MJCF; name a "
                             'site, or give foot_geom = "..." (a sphere geom) or foot_body = '
                             f'"..." instead of foot{hint}')  # fmt: skip
        if site is None and geom is None and body is None:
            raise InputError(source, f"{where}.foot", f'missing: add to [{where}] foot = "..." '
                             '(a site at the foot sphere\'s centre), foot_geom = "..." (a '
                             f'sphere geom) or foot_body = "..."{hint}')  # fmt: skip
        bid, spheres = -1, []
        if body is not None:
            bid = mujoco.mj_name2id(model, obj.mjOBJ_BODY, body)
            if bid < 0:
                raise InputError(source, f"{where}.foot_body", f"no body {body!r} in the "
                                 f'MJCF; give foot_body = "..." (a body) or foot_geom = "..." '
                                 f"(a sphere geom){hint}")  # fmt: skip
            spheres = [g for g in range(model.ngeom)
                       if model.geom_bodyid[g] == bid and model.geom_type[g] == sphere]  # fmt: skip
            if geom is None:
                if len(spheres) != 1:
                    have = f"{len(spheres)} sphere geoms" if spheres else "no sphere geom"
                    raise InputError(source, f"{where}.foot_geom", f"missing: body {body!r} "
                                     f'has {have}; add foot_geom = "..." (the foot\'s sphere '
                                     f"geom) to [{where}]{hint}")  # fmt: skip
                geom = model.geom(spheres[0]).name
                if not geom:  # an unnamed sphere (vendor MJCFs): named in the prepared MJCF
                    geom = _free_name(model, obj.mjOBJ_GEOM, f"{body}_foot")
                    renamed[geom] = (body, int(spheres[0]))
        gid = (
            renamed[geom][1] if geom in renamed else mujoco.mj_name2id(model, obj.mjOBJ_GEOM, geom)
        )
        if gid < 0:
            dflt = (" (foot_geom defaults to the foot site's name: give foot_geom = "
                    '"..." in [' + where + "])") if geom == site else ""  # fmt: skip
            raise InputError(source, f"{where}.foot_geom", f"no geom {geom!r} in the "
                             f"MJCF{dflt}{hint}")  # fmt: skip
        if model.geom_type[gid] != sphere:
            raise InputError(source, f"{where}.foot_geom", f"geom {geom!r} must be a sphere{hint}")
        if geom in used:
            raise InputError(source, f"{where}.foot_geom", f"geom {geom!r} is leg "
                             f"{used[geom]}'s foot already")  # fmt: skip
        used[geom] = leg
        if site is not None:
            out.append({"site": site, "geom": geom, "gid": gid})
            continue
        if body is None:
            bid, pos, name = int(model.geom_bodyid[gid]), model.geom_pos[gid], geom
            at = f"at the centre of sphere geom {geom!r}"
        elif len(spheres) == 1:
            pos, name = model.geom_pos[spheres[0]], body
            at = f"at the centre of its sphere geom {model.geom(spheres[0]).name or '(unnamed)'!r}"
        else:
            pos, name, at = np.zeros(3), body, "at its origin"
        rule = f"legs.{leg}.{'foot_geom' if body is None else 'foot_body'}: {at}"
        if body is not None and (len(spheres) != 1 or spheres[0] != gid):
            data = mujoco.MjData(model)
            mujoco.mj_kinematics(model, data)
            off = data.xpos[bid] + data.xmat[bid].reshape(3, 3) @ pos - data.geom_xpos[gid]
            if np.linalg.norm(off) > 1e-6:
                raise InputError(source, f"{where}.foot_body", f"the foot site derived on body "
                                 f"{body!r} ({at}) is {np.linalg.norm(off):.4g} "
                                 f"m from the centre of foot_geom {geom!r}: give foot_geom = "
                                 f"{json.dumps(geom)} without foot_body")  # fmt: skip
        if not model.body(bid).name:
            raise InputError(source, f"{where}.foot_geom", f"geom {geom!r}'s body has no name: "
                             "name it in the MJCF")  # fmt: skip
        while name in taken:
            name += "_site"
        taken.add(name)
        out.append({"site": name, "geom": geom, "body": model.body(bid).name,
                    "pos": np.asarray(pos, np.float64).copy(), "rule": rule, "gid": gid,
                    "name_geom": geom in renamed})  # fmt: skip
    return out


def _free_name(model, kind, name: str) -> str:
    """``name``, or ``name`` + ``_N`` for the first N that no object of ``kind`` has."""
    import mujoco

    out, n = name, 1
    while mujoco.mj_name2id(model, kind, out) >= 0:
        out, n = f"{name}_{n}", n + 1
    return out


def prepare_mjcf(spec: dict, source: str) -> tuple[str, list[str]]:
    """The MJCF text jaxslip simulates, and what was changed to make it so.

    jaxslip's contact model: only the four foot spheres collide, only with the
    ground plane (SPEC §2, §13); the solver options of ``PHYSICS`` (or the
    spec's ``[physics]``). A shipped model already is so and is returned as its
    file's text. Otherwise the MJCF is edited with MuJoCo's ``MjSpec``: every
    body gets an explicit inertial (its compiled mass and inertia, so that
    dropping geoms changes no mass), every geom but the feet stops colliding,
    visual meshes are dropped, a ground plane is added if the spec's is missing,
    the foot sites a leg's ``foot_geom`` or ``foot_body`` derives are added
    (``_feet``), and the solver options are set.

    Raises:
      InputError: the MJCF cannot be read, or a leg's foot (site, geom, body) is
        missing or its geom not a sphere, saying what to add.
    """
    mjcf, changes, _ = _prepare(spec, source)
    return mjcf, changes


def _prepare(spec: dict, source: str) -> tuple[str, list[str], list[dict]]:
    """``prepare_mjcf``'s MJCF and changes, and each leg's foot (``_feet``)."""
    import mujoco

    path = pathlib.Path(source).parent / spec["mjcf"]
    mspec, model, changes = _load_mjcf(path)
    legs_feet = _feet(model, spec, source)
    foot_geoms = [f["geom"] for f in legs_feet]
    derived = [f for f in legs_feet if "body" in f]
    ground = spec["ground"]
    gid_ground = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, ground)
    feet = {f["gid"] for f in legs_feet}

    def collides(a, b):
        return bool(model.geom_contype[a] & model.geom_conaffinity[b]) or bool(
            model.geom_contype[b] & model.geom_conaffinity[a])  # fmt: skip

    others = [g for g in range(model.ngeom) if g not in feet and g != gid_ground]
    allowed = {frozenset((f, gid_ground)) for f in feet}
    ok_contacts = gid_ground >= 0 and all(collides(f, gid_ground) for f in feet) and not any(
        collides(a, b) and frozenset((a, b)) not in allowed
        for a in range(model.ngeom) for b in range(a + 1, model.ngeom)
    )  # fmt: skip
    if gid_ground >= 0 and model.geom_type[gid_ground] != mujoco.mjtGeom.mjGEOM_PLANE:
        raise InputError(source, "ground", f"geom {ground!r} must be a plane")
    physics = {**PHYSICS, **spec["physics"]}
    opt_changes = _physics_changes(model, physics)
    meshes = [g for g in others if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH]
    if ok_contacts and not opt_changes and not meshes and not derived and not changes:
        return path.read_text(), changes, legs_feet
    # edit the model: explicit inertials first, so that no geom change moves a mass
    for body in mspec.bodies[1:]:
        b = model.body(body.name)
        body.explicitinertial = True
        body.mass = float(b.mass[0])
        body.ipos = b.ipos.copy()
        body.iquat = b.iquat.copy()
        body.inertia = b.inertia.copy()
        body.fullinertia = np.full(6, np.nan)  # the compiled diagonal form replaces it
    for f in derived:
        if f.get("name_geom"):
            (sph,) = [
                g for g in mspec.body(f["body"]).geoms if g.type == mujoco.mjtGeom.mjGEOM_SPHERE
            ]
            sph.name = f["geom"]
            changes.append(f"named the foot sphere of body {f['body']!r} {f['geom']!r}")
        mspec.body(f["body"]).add_site(name=f["site"], pos=f["pos"], size=[0.01, 0.0, 0.0])
        pos = ", ".join(f"{x:.6g}" for x in f["pos"])
        changes.append(f"added the foot site {f['site']!r} on body {f['body']!r} at ({pos}) m "
                       f"({f['rule']})")  # fmt: skip
    keep = set(foot_geoms) | ({ground} if gid_ground >= 0 else set())
    dropped = 0
    for geom in list(mspec.geoms):
        if geom.name in keep:
            continue
        if geom.type == mujoco.mjtGeom.mjGEOM_MESH:
            mspec.delete(geom)
            dropped += 1
        else:
            geom.contype, geom.conaffinity = 0, 0
    for mesh in list(mspec.meshes):
        mspec.delete(mesh)
    if dropped:
        changes.append(f"dropped {dropped} mesh geoms (masses kept as explicit inertials)")
    for geom in mspec.geoms:
        if geom.name in foot_geoms:
            geom.contype, geom.conaffinity, geom.condim, geom.priority = 1, 0, 3, 1
    if gid_ground < 0:
        mspec.worldbody.add_geom(name=ground, type=mujoco.mjtGeom.mjGEOM_PLANE,
                                 size=[0, 0, 0.05], contype=0, conaffinity=1, condim=3)  # fmt: skip
        changes.append(f"added the ground plane {ground!r}")
    else:
        g = next(x for x in mspec.geoms if x.name == ground)
        g.contype, g.conaffinity, g.condim = 0, 1, 3
    if not ok_contacts:
        changes.append("only the four foot spheres collide, only with the ground")
    for key, value in opt_changes.items():
        setattr(mspec.option, key, value)
        changes.append(f"option {key} = {physics[key]}")
    try:
        mspec.compile()
        return mspec.to_xml(), changes, legs_feet
    except Exception as err:  # noqa: BLE001
        raise InputError(os.fspath(path), None, f"cannot prepare MJCF: {err}") from None


def _load_mjcf(path: pathlib.Path):
    """(MjSpec, compiled model, changes) of an MJCF file.

    A vendor MJCF whose mesh or texture files are not beside it still loads where
    every body with mesh geoms has an explicit ``<inertial>`` (the meshes would be
    dropped anyway: only the foot spheres collide): meshes, mesh geoms and
    textures are dropped before compiling, and the change says so.

    Raises:
      InputError: the MJCF cannot be read, naming the file and what is missing.
    """
    import mujoco

    try:
        mspec = mujoco.MjSpec.from_file(os.fspath(path))
    except Exception as err:  # noqa: BLE001 - MuJoCo raises ValueError and others
        raise InputError(os.fspath(path), None, f"cannot load MJCF: {err}") from None
    try:
        return mspec, mspec.compile(), []
    except Exception as err:  # noqa: BLE001
        first = err
    if not (mspec.meshes or mspec.textures):
        raise InputError(os.fspath(path), None, f"cannot load MJCF: {first}")
    mspec = mujoco.MjSpec.from_file(os.fspath(path))  # afresh: a failed compile leaves state
    mesh = mujoco.mjtGeom.mjGEOM_MESH
    for body in mspec.bodies[1:]:
        if any(g.type == mesh for g in body.geoms) and not body.explicitinertial:
            raise InputError(os.fspath(path), None, f"cannot load MJCF: {first}; body "
                             f"{body.name!r} takes its mass from mesh geoms: keep the mesh "
                             "files beside the MJCF, or give the body an <inertial>")  # fmt: skip
    n_geoms = 0
    for geom in list(mspec.geoms):
        if geom.type == mesh:
            mspec.delete(geom)
            n_geoms += 1
    textured = {m.name for m in mspec.materials if any(m.textures)}
    for geom in mspec.geoms:
        if geom.material in textured:
            geom.material = ""
    for item in [
        *mspec.meshes,
        *mspec.textures,
        *(m for m in mspec.materials if m.name in textured),
    ]:
        mspec.delete(item)
    try:
        model = mspec.compile()
    except Exception as err:  # noqa: BLE001
        raise InputError(os.fspath(path), None, f"cannot load MJCF: {first} (and without "
                         f"its meshes and textures: {err})") from None  # fmt: skip
    return mspec, model, [f"mesh and texture files not found ({first}): {n_geoms} mesh geoms, "
                          "the meshes and textures dropped before loading (every such body has "
                          "an explicit inertial)"]  # fmt: skip


def _body_path(model, ancestor: int, body: int) -> list[int]:
    """Bodies from ``ancestor`` (exclusive) down to ``body`` (inclusive); [] if not below."""
    path = []
    b = body
    while b != ancestor:
        if b == 0:
            return []
        path.append(b)
        b = int(model.body_parentid[b])
    return path[::-1]


def mj_model(mjcf: str):
    """A new ``mujoco.MjModel`` of an MJCF text (``Robot.mj_model``: the robot's prepared MJCF)."""
    import mujoco

    return mujoco.MjModel.from_xml_string(mjcf)


__all__ = ["PHYSICS", "mj_model", "prepare_mjcf"]
