"""A robot written down so that it can be rebuilt: in dataset.json and inside a bundle.

Datasets record the profile (`RobotProfile.to_json`: where the description was, package
paths, xacro args, content hash, sensor choice) and rebuild the robot from it
(`robot_from_profile_json`).

Bundles carry the robot itself: the compiled model as MJCF text (``robot/model.xml``) with
every mesh / texture file it reads copied beside it (``robot/assets/``), plus the facts the MJCF
does not hold (SDK joint names and order, base link, touch links, regions, home) and the profile.
MJCF rather than MuJoCo's binary ``.mjb``: an ``.mjb`` loads only in the MuJoCo version that
wrote it, while MJCF text loads in later versions, can be read and diffed, and keeps the mesh
files as plain STL/OBJ. Built-in robots are rebuilt from the installed package by name.
"""

from __future__ import annotations

import shutil
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import mujoco

from ..errors import BundleError, ConfigError, DescriptionError
from .model import RobotModel, RobotSpec
from .profile import RobotProfile, file_hash

ROBOT_DIR = "robot"
MODEL_FILE = "robot/model.xml"
_ASSET_TAGS = ("mesh", "texture", "hfield", "skin")


# -- datasets ------------------------------------------------------------------------------------
def robot_from_profile_json(doc: Mapping[str, Any], *, source: str) -> RobotModel:
    """Rebuild the robot a dataset (or bundle) recorded: built-in by name, else the description
    file with its package paths and xacro args; the profile is applied on top."""
    from .loader import load_description
    from .registry import builtin_names, load_robot

    prof = RobotProfile.from_json(doc, source=source)
    ref = prof.description
    if ref.builtin:
        if ref.builtin not in builtin_names():
            raise ConfigError(
                f"recorded built-in robot {ref.builtin!r} is not in this installation "
                f"({', '.join(builtin_names())}); give --description PATH",
                path=source,
                field="robot_profile",
            )
        robot = load_robot(ref.builtin)
    elif ref.path:
        if not Path(ref.path).is_file():
            raise ConfigError(
                f"recorded with the description {ref.path!r}, which is no longer there; give "
                "--description PATH (and --package-path DIR) where it is now",
                path=source,
                field="robot_profile",
            )
        if ref.content_hash and file_hash(ref.path) != ref.content_hash:
            warnings.warn(
                f"{source}: description {ref.path} changed since it was recorded "
                "(content hash differs); joint names are still checked",
                stacklevel=2,
            )
        args = dict(ref.xacro_args)
        robot = load_description(
            ref.path, package_paths=ref.package_paths, xacro_args=args, floating=ref.floating
        )
    else:
        raise ConfigError(
            "the recorded robot profile names no description; give --description PATH",
            path=source,
            field="robot_profile",
        )
    return robot.with_profile(prof)


# -- bundles -------------------------------------------------------------------------------------
def robot_entry(robot: RobotModel) -> dict[str, Any]:
    """The bundle config's ``robot`` object (without the embedded model)."""
    return {"name": robot.name, "profile": robot.profile.to_json(), "model_file": None}


def embed_robot(robot: RobotModel, folder: Path) -> dict[str, Any]:
    """Write the robot's model into ``folder/robot/`` and return the config's ``robot`` object.

    Built-in robots are not embedded (the installed package rebuilds them by name).
    """
    entry = robot_entry(robot)
    if robot.profile.description.builtin or robot.mjcf is None:
        # built-in: rebuilt by name; no MJCF text (a model built in code): by its profile
        return entry
    root = ET.fromstring(robot.mjcf)
    out = folder / ROBOT_DIR
    (out / "assets").mkdir(parents=True, exist_ok=True)
    comps = list(root.iter("compiler")) or [ET.SubElement(root, "compiler")]
    for comp in comps:
        for key in ("meshdir", "texturedir", "assetdir"):
            comp.attrib.pop(key, None)
    _exact_inertials(root, robot.model)
    copied: dict[str, str] = {}
    for el in root.iter():
        f = el.get("file")
        if el.tag not in _ASSET_TAGS or not f:
            continue
        srcf = Path(f)
        if not srcf.is_file():
            raise BundleError(
                f"robot {robot.name!r}: asset file {f!r} of <{el.tag}> not found; the bundle "
                "cannot carry it"
            )
        if f not in copied:
            name = f"{len(copied):03d}_{srcf.name}"
            shutil.copyfile(srcf, out / "assets" / name)
            copied[f] = f"assets/{name}"
        el.set("file", copied[f])
    (out / "model.xml").write_text(ET.tostring(root, encoding="unicode"))
    spec = robot.spec
    entry["model_file"] = MODEL_FILE
    entry["mujoco_version"] = mujoco.__version__
    entry["spec"] = {
        "joint_names": list(spec.joint_names),
        "mj_joint_names": list(spec.mj_joint_names),
        "base_link": spec.base_link,
        "touch_links": list(spec.touch_links),
        "regions": list(spec.regions),
        "home": list(spec.home),
        "recognised": spec.extra.get("recognised"),
        "official_joint_names": list(spec.extra.get("official_joint_names") or ()),  # type: ignore[call-overload]
    }
    _check_same_model(load_embedded(entry, folder).model, robot.model, robot.name)
    return entry


def _check_same_model(got: mujoco.MjModel, want: mujoco.MjModel, name: str) -> None:
    """Refuse an embedded model that is not the loaded one (sizes, masses, inertias, geoms).

    MuJoCo writes numbers with 6 significant digits: agreement to 1e-4 relative is exact."""
    import numpy as np

    same = (got.nq, got.nbody, got.ngeom) == (want.nq, want.nbody, want.ngeom)
    for attr in ("body_mass", "body_inertia", "body_pos", "geom_size", "jnt_axis"):
        same = same and np.allclose(getattr(got, attr), getattr(want, attr), rtol=1e-4, atol=1e-6)
    if not same:
        raise BundleError(
            f"robot {name!r}: the compiled MJCF MuJoCo wrote does not rebuild the loaded model "
            f"(bodies {got.nbody} vs {want.nbody}, geoms {got.ngeom} vs {want.ngeom}, or masses / "
            "inertias / sizes differ); the bundle would not carry the same robot"
        )


def _exact_inertials(root: ET.Element, m: mujoco.MjModel) -> None:
    """Each body's compiled inertial at full precision: MuJoCo writes 6 significant digits,
    which can break the triangle inequality of an inertia on its boundary (A + B = C)."""
    for body in root.iter("body"):
        name = body.get("name")
        bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name) if name else -1
        if bid <= 0:
            continue
        for old in body.findall("inertial"):
            body.remove(old)
        if float(m.body_mass[bid]) <= 0.0:
            continue

        def vec(v: Any) -> str:
            return " ".join(repr(float(x)) for x in v)

        el = ET.Element(
            "inertial",
            {
                "pos": vec(m.body_ipos[bid]),
                "quat": vec(m.body_iquat[bid]),
                "mass": repr(float(m.body_mass[bid])),
                "diaginertia": vec(m.body_inertia[bid]),
            },
        )
        body.insert(0, el)


def load_embedded(entry: Mapping[str, Any], folder: Path) -> RobotModel:
    """Rebuild a robot from a bundle's ``robot`` object and the files in `folder`."""
    from . import builtin

    where = str(folder / "config.json")
    mf = entry.get("model_file")
    spec_doc = entry.get("spec")
    if not isinstance(mf, str) or not isinstance(spec_doc, Mapping):
        raise BundleError(f"{where}: robot.model_file / robot.spec missing")
    path = folder / mf
    if not path.is_file():
        raise BundleError(f"{path}: missing; the bundle's robot model file (robot.model_file)")
    try:
        root = ET.fromstring(path.read_text())
    except (ET.ParseError, UnicodeDecodeError) as e:
        raise BundleError(
            f"{path}: the bundle's robot model is not valid XML ({e}); copy the bundle again or "
            "train it again"
        ) from None
    for el in root.iter():
        f = el.get("file")
        if el.tag in _ASSET_TAGS and f and not Path(f).is_absolute():
            el.set("file", str((path.parent / f).resolve()))
    text = ET.tostring(root, encoding="unicode")
    try:
        model = mujoco.MjModel.from_xml_string(text)
    except ValueError as e:
        raise BundleError(
            f"{path}: MuJoCo {mujoco.__version__} cannot load the embedded model (written by "
            f"MuJoCo {entry.get('mujoco_version', '?')}): {' '.join(str(e).split())}"
        ) from None
    prof = RobotProfile.from_json(
        entry.get("profile") or {"name": entry.get("name", "")}, source=where
    )
    recognised = spec_doc.get("recognised")
    extra: dict[str, object] = {"source": str(path), "embedded": True}
    if recognised:
        extra["recognised"] = recognised
        extra["official_joint_names"] = tuple(spec_doc.get("official_joint_names") or ())
    spec = RobotSpec(
        name=prof.name,
        joint_names=tuple(spec_doc["joint_names"]),
        mj_joint_names=tuple(spec_doc["mj_joint_names"]),
        base_link=str(spec_doc["base_link"]),
        touch_links=tuple(spec_doc["touch_links"]),
        regions=tuple(spec_doc["regions"]),
        home=tuple(float(v) for v in spec_doc["home"]),
        region_of=builtin.spot_region if recognised == "spot" else None,
        description=f"embedded in the bundle {folder}",
        extra=extra,
    )
    try:
        robot = RobotModel(model, spec, mjcf=text)
    except DescriptionError as e:
        raise BundleError(f"{where}: {e}") from None
    return robot.with_profile(prof)


def robot_from_entry(entry: Any, folder: Path) -> RobotModel:
    """The robot of a bundle: embedded model, else built-in / recorded description, else (an
    old bundle whose ``robot`` is a plain string) the built-in of that name."""
    from .registry import load_robot

    if isinstance(entry, str):
        return load_robot(entry)
    if not isinstance(entry, Mapping):
        raise BundleError(f"{folder / 'config.json'}: 'robot' must be a name or an object")
    if entry.get("model_file"):
        return load_embedded(entry, folder)
    prof = entry.get("profile")
    if isinstance(prof, Mapping):
        return robot_from_profile_json(prof, source=str(folder / "config.json"))
    return load_robot(str(entry.get("name", "")))
