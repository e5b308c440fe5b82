"""Loading external robot descriptions: MJCF (.xml), URDF (.urdf) and xacro (.xacro).

No ROS is needed. ``$(find NAME)`` (xacro) and ``package://NAME/...`` (meshes) are resolved from
``package_paths``: NAME is the folder whose ``package.xml`` names NAME (a package path itself,
or a folder under one, searched three levels deep); failing that, a folder named NAME (a package
path itself, or under one, three levels deep). xacro is expanded in-process with the ``xacro``
package from PyPI; ``xacro_args`` are its ``NAME:=VALUE`` arguments.

URDF is compiled by MuJoCo's URDF importer. Mesh paths are made absolute; visual meshes MuJoCo
cannot read (e.g. ``.dae``) or that are missing are dropped with a warning (they carry no
physics); a collision mesh that is missing or unreadable is an error naming the file. Links
without ``<inertial>`` are massless, as URDF says (MuJoCo would otherwise give them the mass of
their collision volume).

The resulting `RobotModel`:

- joints: the movable joints (revolute, continuous, prismatic) in file order (URDF) or model
  order (MJCF), named as in the file; when the description is recognised as the official FR3 or
  Spot description, Spot joints get their SDK names (``fl.hx`` ...) and SDK order;
- base link: the root link (URDF) / the first body under the world (MJCF);
- floating base: URDF is fixed-base unless ``floating=True`` (or xacro arg ``floating:=true``),
  which adds a free joint on the root link; MJCF is floating iff it has a free joint;
- touch links: the links with collision geometry (world geoms such as a floor excluded);
- regions: the link names (recognised Spot: the built-in's body faces, arm, gripper, legs).
"""

from __future__ import annotations

import re
import threading
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from ..errors import DescriptionError, UnknownNameError
from .model import RobotModel, RobotSpec
from .profile import DescriptionRef, default_profile

#: mesh formats MuJoCo reads
MESH_FORMATS = (".stl", ".obj", ".msh")
_MOVABLE = ("revolute", "continuous", "prismatic")
_XACRO_LOCK = threading.Lock()  # xacro keeps module-global state


# -- packages -------------------------------------------------------------------------------------
def find_packages(package_paths: Sequence[str | Path]) -> dict[str, Path]:
    """Map package name -> folder for every package under the given paths.

    A folder with ``package.xml`` is a package (its ``<name>``, else the folder name); other
    folders are searched for packages up to three levels deep. The first path wins on clashes.
    """
    found: dict[str, Path] = {}
    for raw in package_paths:
        root = Path(raw).expanduser().resolve()
        if not root.is_dir():
            raise DescriptionError(f"package path {str(root)!r} is not a folder")
        for pkg_xml in _package_xmls(root, depth=3):
            name = _package_name(pkg_xml)
            found.setdefault(name, pkg_xml.parent)
    return found


def _package_xmls(root: Path, *, depth: int) -> Iterator[Path]:
    if (root / "package.xml").is_file():
        yield root / "package.xml"
        return
    if depth == 0:
        return
    try:
        children = sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith("."))
    except OSError:
        return
    for child in children:
        yield from _package_xmls(child, depth=depth - 1)


def _package_name(pkg_xml: Path) -> str:
    try:
        name = ET.parse(pkg_xml).getroot().findtext("name")
    except ET.ParseError:
        name = None
    return name.strip() if name and name.strip() else pkg_xml.parent.name


class _Packages:
    """Package lookup (``package://NAME`` / ``$(find NAME)``) that says what it tried.

    NAME resolves to the folder whose ``package.xml`` names NAME; failing that, to a folder
    named NAME: a package path itself, or a folder under one (up to three levels deep), as
    Pinocchio's ``package_dirs`` and yourdfpy do.
    """

    def __init__(self, package_paths: Sequence[str | Path], *, source: Path) -> None:
        self.roots = [Path(p).expanduser().resolve() for p in package_paths]
        self.paths = [str(p) for p in self.roots]
        self.found = find_packages(package_paths)
        self.source = source
        self._by_folder: dict[str, Path | None] = {}

    def get(self, name: str) -> Path:
        if name in self.found:
            return self.found[name]
        if name not in self._by_folder:
            self._by_folder[name] = _folder_named(self.roots, name)
        hit = self._by_folder[name]
        if hit is not None:
            return hit
        if not self.roots:
            raise DescriptionError(
                f"package {name!r} not found: no package path given; give --package-path DIR "
                f"(the folder {name!r}, or a folder that holds it)",
                path=str(self.source),
            )
        raise DescriptionError(
            f"package {name!r} not found; tried: a package.xml naming {name!r} under "
            f"{self.paths} (package.xml names found: [{', '.join(sorted(self.found))}]), "
            f"then a folder named {name!r} at or under those paths (3 levels); give "
            f"--package-path DIR where DIR is the folder {name!r} or a folder that holds it",
            path=str(self.source),
        )


def _folder_named(roots: Sequence[Path], name: str, *, depth: int = 3) -> Path | None:
    """The first folder called `name` that is a root or lies under one (breadth first)."""
    for root in roots:
        if root.name == name and root.is_dir():
            return root
    level = [r for r in roots if r.is_dir()]
    for _ in range(depth):
        nxt: list[Path] = []
        for folder in level:
            if (folder / name).is_dir():
                return folder / name
            try:
                nxt += sorted(
                    p for p in folder.iterdir() if p.is_dir() and not p.name.startswith(".")
                )
            except OSError:
                continue
        level = nxt
    return None


# -- xacro ----------------------------------------------------------------------------------------
def _read_description(src: Path) -> str:
    """The text of a description file; `DescriptionError` naming it when it is not text."""
    try:
        return src.read_text(encoding="utf-8")
    except UnicodeDecodeError as e:
        raise DescriptionError(
            f"not a text file (byte {e.start} is not UTF-8); a description is MJCF/URDF XML",
            path=str(src),
        ) from None


def expand_xacro(
    path: str | Path,
    *,
    package_paths: Sequence[str | Path] = (),
    xacro_args: Mapping[str, str] | None = None,
) -> str:
    """Expand a xacro file to URDF text, resolving ``$(find NAME)`` from package_paths."""
    import xacro
    from xacro import substitution_args

    src = Path(path).resolve()
    pkgs = _Packages(package_paths, source=src)

    def eval_find(pkg: str) -> str:
        return str(pkgs.get(pkg))

    with _XACRO_LOCK:
        old_find = substitution_args._eval_find
        old_dict_find = substitution_args._eval_dict.get("find")
        substitution_args._eval_find = eval_find
        substitution_args._eval_dict["find"] = eval_find
        xacro._global_symbols = xacro.create_global_symbols()
        mappings = _SeenArgs(xacro_args or {})
        try:
            doc = xacro.process_file(str(src), mappings=mappings)
            text: str = doc.toprettyxml(indent="  ")
            mappings.check_used(src)
            return text
        except DescriptionError:
            raise
        except Exception as e:  # xacro raises XacroException, ExpatError, NameError, ...
            raise _xacro_error(e, src, xacro) from None
        finally:
            substitution_args._eval_find = old_find
            substitution_args._eval_dict["find"] = old_dict_find
            xacro._global_symbols = xacro.create_global_symbols()


class _SeenArgs(dict[str, str]):
    """xacro's argument table, noting which names the description declares or reads, so that
    a misspelled ``--xacro-arg`` is an error instead of silently ignored."""

    def __init__(self, given: Mapping[str, str]) -> None:
        super().__init__(given)
        self.given = tuple(given)
        self.seen: set[str] = set()

    def __contains__(self, key: object) -> bool:
        self.seen.add(str(key))
        return super().__contains__(key)

    def __getitem__(self, key: str) -> str:
        self.seen.add(key)
        return super().__getitem__(key)

    def check_used(self, src: Path) -> None:
        unused = [k for k in self.given if k not in self.seen]
        if unused:
            declared = sorted(self.seen - set(unused))
            raise DescriptionError(
                f"xacro argument {unused[0]!r} is not an argument of this description "
                f"(its arguments: {', '.join(declared) or 'none'})",
                path=str(src),
            )


def _xacro_error(e: Exception, src: Path, xacro: Any) -> DescriptionError:
    """A DescriptionError naming the (included) file and line xacro failed in."""
    inner: BaseException = e
    while isinstance(getattr(inner, "exc", None), BaseException):
        inner = getattr(inner, "exc")  # noqa: B009  (xacro wraps the cause in .exc)
    if isinstance(inner, DescriptionError):
        return inner
    stack = [f for f in (getattr(xacro, "filestack", None) or []) if f]
    where = str(stack[-1]) if stack else str(src)
    line = getattr(inner, "lineno", None)
    msg = str(e) if str(e) else type(e).__name__
    if line is not None:
        msg = f"malformed XML ({msg})"
    return DescriptionError(f"xacro failed: {msg}", path=where, line=line)


# -- URDF -----------------------------------------------------------------------------------------
def _parse_xml(text: str, source: Path) -> ET.Element:
    try:
        return ET.fromstring(text)
    except ET.ParseError as e:
        line = e.position[0] if e.position else None
        raise DescriptionError(
            f"malformed XML: {e.msg if hasattr(e, 'msg') else e}", path=str(source), line=line
        ) from None


def _resolve_mesh(filename: str, *, base_dir: Path, pkgs: _Packages) -> Path:
    m = re.match(r"package:///*([^/]+)/(.*)", filename)  # package:///NAME is seen in the wild
    if m:
        return pkgs.get(m.group(1)) / m.group(2)
    if filename.startswith("file://"):
        return Path(filename[len("file://") :])
    p = Path(filename)
    return p if p.is_absolute() else base_dir / p


def prepare_urdf(
    text: str,
    *,
    source: Path,
    package_paths: Sequence[str | Path] = (),
) -> tuple[str, ET.Element]:
    """URDF text ready for MuJoCo: absolute mesh paths, unreadable visuals dropped, compiler set.

    Returns the new text and its parsed root.
    """
    root = _parse_xml(text, source)
    if root.tag != "robot":
        raise DescriptionError(
            f"expected a URDF <robot> root element, found <{root.tag}>", path=str(source)
        )
    pkgs = _Packages(package_paths, source=source)
    base_dir = source.parent
    # a MuJoCo extension's meshdir is where relative mesh names live (paths become absolute)
    meshdir = root.find("mujoco/compiler")
    if meshdir is not None and meshdir.get("meshdir"):
        base_dir = base_dir / str(meshdir.get("meshdir"))
    dropped: list[str] = []
    for link in root.findall("link"):
        dropped += _resolve_visual_meshes(link, base_dir=base_dir, pkgs=pkgs)
        _resolve_collision_meshes(link, base_dir=base_dir, pkgs=pkgs, source=source)
    if dropped:
        warnings.warn(
            f"{source}: {len(dropped)} visual meshes dropped (visuals only; collision kept): "
            + "; ".join(dropped),
            stacklevel=3,
        )
    _set_compiler(root)
    return ET.tostring(root, encoding="unicode"), root


def _resolve_visual_meshes(link: ET.Element, *, base_dir: Path, pkgs: _Packages) -> list[str]:
    """Make the link's visual mesh paths absolute; drop (and describe, one string each) the
    visuals whose mesh cannot be found or read: they only change how the robot looks."""
    lname = link.get("name", "?")
    has_collision = link.find("collision") is not None
    dropped: list[str] = []
    for vis in list(link.findall("visual")):
        mesh = vis.find("geometry/mesh")
        if mesh is None:
            continue
        fname = mesh.get("filename", "")
        try:
            path = _resolve_mesh(fname, base_dir=base_dir, pkgs=pkgs)
        except DescriptionError as e:
            dropped.append(f"{lname}: {fname} ({e})")
            link.remove(vis)
            continue
        if path.suffix.lower() not in MESH_FORMATS or not path.is_file():
            why = (
                "missing" if not path.is_file() else f"format {path.suffix} not readable by MuJoCo"
            )
            note = "" if has_collision else "; the link has no collision geometry either"
            dropped.append(f"{lname}: {Path(fname).name} ({why}{note})")
            link.remove(vis)
            continue
        mesh.set("filename", str(path))
    return dropped


def _resolve_collision_meshes(
    link: ET.Element, *, base_dir: Path, pkgs: _Packages, source: Path
) -> None:
    """Make the link's collision mesh paths absolute; a missing or unreadable one is an error
    (collision geometry is the touch surface)."""
    lname = link.get("name", "?")
    for col in link.findall("collision"):
        mesh = col.find("geometry/mesh")
        if mesh is None:
            continue
        fname = mesh.get("filename", "")
        path = _resolve_mesh(fname, base_dir=base_dir, pkgs=pkgs)
        if not path.is_file():
            raise DescriptionError(
                f"link {lname!r}: collision mesh {fname!r} not found (looked at {path})",
                path=str(source),
            )
        if path.suffix.lower() not in MESH_FORMATS:
            raise DescriptionError(
                f"link {lname!r}: collision mesh {fname!r} has format {path.suffix!r}, "
                f"which MuJoCo cannot read (valid: {', '.join(MESH_FORMATS)}); convert it "
                "(e.g. to .stl) and point the <collision> at the copy",
                path=str(source),
            )
        mesh.set("filename", str(path))


def _set_compiler(root: ET.Element) -> None:
    """MuJoCo's URDF extension: our compiler settings win over any in the file."""
    ext = root.find("mujoco")
    if ext is None:
        ext = ET.Element("mujoco")
        root.insert(0, ext)
    comp = ext.find("compiler")
    if comp is None:
        comp = ET.SubElement(ext, "compiler")
    comp.attrib.pop("meshdir", None)
    comp.attrib.update(
        {
            "discardvisual": "false",
            "strippath": "false",
            "fusestatic": "false",
            "inertiafromgeom": "false",
            "balanceinertia": "true",
            "angle": "radian",
        }
    )


def _urdf_structure(root: ET.Element, source: Path) -> tuple[str, list[str]]:
    """Root link and the movable joints in file order."""
    links = [lk.get("name", "") for lk in root.findall("link")]
    children = {c.get("link", "") for c in root.findall("joint/child")}
    roots = [lk for lk in links if lk not in children]
    if not links:
        raise DescriptionError("the URDF has no <link> elements (an empty robot)", path=str(source))
    if len(roots) != 1:
        raise DescriptionError(f"expected one root link, found {roots or 'none'}", path=str(source))
    _check_urdf_names(root, links, source)
    movable = [j.get("name", "") for j in root.findall("joint") if j.get("type") in _MOVABLE]
    return roots[0], movable


#: URDF joint types MuJoCo reads as they are (``floating``: a free joint, on the root only)
_KNOWN_JOINTS = (*_MOVABLE, "fixed", "floating")


def _check_urdf_names(root: ET.Element, links: list[str], source: Path) -> None:
    """Duplicate link or joint names, and joint types that would not be sensed as written
    (``planar``: MuJoCo dropped it, and its links became unsensed), are refused."""
    for kind, names in (
        ("link", links),
        ("joint", [j.get("name", "") for j in root.findall("joint")]),
    ):
        seen: set[str] = set()
        for n in names:
            if n in seen:
                raise DescriptionError(
                    f"two {kind}s are named {n!r}; every {kind} needs its own name",
                    path=str(source),
                )
            seen.add(n)
    for j in root.findall("joint"):
        if j.get("type") not in _KNOWN_JOINTS:
            raise DescriptionError(
                f"joint {j.get('name')!r} has type {j.get('type')!r}; valid: "
                f"{', '.join(_KNOWN_JOINTS)} (a planar joint: write it as two prismatic joints "
                "and a revolute one)",
                path=str(source),
            )


# -- recognised robots ----------------------------------------------------------------------------
def _recognise(spec_joints: list[str]) -> tuple[str, tuple[str, ...], tuple[str, ...]] | None:
    """(kind, sdk joint names, file joint names) when the joints are the official FR3/Spot ones."""
    from . import builtin

    official = tuple(builtin.SPOT_OFFICIAL_JOINTS)
    if set(spec_joints) == set(official):
        return "spot", builtin.SPOT_JOINTS, official
    if set(spec_joints) == set(builtin.SPOT_JOINTS):  # e.g. a copy of the built-in MJCF
        return "spot", builtin.SPOT_JOINTS, builtin.SPOT_JOINTS
    fr3 = set(builtin.FR3_JOINTS)
    if fr3 <= set(spec_joints) and all(j in fr3 or "finger" in j for j in spec_joints):
        return "fr3", tuple(spec_joints), tuple(spec_joints)
    return None


# -- the entry point ------------------------------------------------------------------------------
_TRUE = ("1", "true", "yes", "on")
_FALSE = ("0", "false", "no", "off")


def _parse_floating(value: str, *, source: str) -> bool:
    """The xacro argument ``floating:=VALUE`` as a bool; anything but a yes/no word is refused
    (a typo must not silently bolt a legged robot to the world)."""
    v = value.strip().lower()
    if v in _TRUE or v in _FALSE:
        return v in _TRUE
    raise DescriptionError(
        f"xacro argument floating:={value!r} is not a yes/no value (valid: "
        f"{', '.join(_TRUE)} | {', '.join(_FALSE)})",
        path=source,
    )


def load_description(
    path: str | Path,
    *,
    package_paths: Sequence[str | Path] = (),
    xacro_args: Mapping[str, str] | None = None,
    floating: bool | None = None,
    name: str | None = None,
) -> RobotModel:
    """A `RobotModel` from an MJCF, URDF or xacro file (see the module docstring).

    floating: add a free joint on the URDF root link (default: the xacro arg ``floating``
        (``floating:=true``, also accepted for a plain URDF), else fixed). Ignored for MJCF.
    name: robot name (default: the file's robot/model name).
    """
    src = Path(path).expanduser()
    if src.is_dir():
        raise DescriptionError(
            "is a folder; give the description file in it (.urdf, .xacro, or .xml MJCF)",
            path=str(src),
        )
    if not src.is_file():
        raise DescriptionError("description file not found", path=str(src))
    src = src.resolve()
    args = dict(xacro_args or {})
    if floating is None and "floating" in args:  # --xacro-arg floating:=true, any URDF
        floating = _parse_floating(args.pop("floating"), source=str(src))
    suffix = src.suffix.lower()
    ref = DescriptionRef.for_file(
        src, package_paths=package_paths, xacro_args=xacro_args, floating=floating
    )
    if suffix in (".xml", ".mjcf"):
        text = _read_description(src)
        head = text.lstrip()[:2000]
        if "<robot" not in head or "<mujoco" in head.split("<robot")[0]:
            return _load_mjcf(src, name=name, ref=ref)
    if suffix == ".xacro":
        text = expand_xacro(src, package_paths=package_paths, xacro_args=args)
    elif suffix in (".urdf", ".xml"):
        text = _read_description(src)
    else:
        raise DescriptionError(
            f"unknown description format {suffix!r} (valid: .xml/.mjcf MJCF, .urdf, .xacro)",
            path=str(src),
        )
    return _load_urdf(
        text, src, package_paths=package_paths, floating=bool(floating), name=name, ref=ref
    )


def _load_urdf(
    text: str,
    src: Path,
    *,
    package_paths: Sequence[str | Path],
    floating: bool,
    name: str | None,
    ref: DescriptionRef,
) -> RobotModel:
    prepared, root = prepare_urdf(text, source=src, package_paths=package_paths)
    base, movable = _urdf_structure(root, src)
    try:
        spec = mujoco.MjSpec.from_string(prepared)
        if floating:
            spec.body(base).add_freejoint()
        model = spec.compile()
    except ValueError as e:
        msg = _one_line(e)
        raise DescriptionError(
            f"MuJoCo cannot compile it: {msg}{_hint(msg)}", path=str(src)
        ) from None
    robot_name = name or root.get("name") or src.stem
    return _make_robot(model, src, robot_name, base, movable, ref=ref, mjcf=_spec_xml(spec))


def _spec_xml(spec: mujoco.MjSpec) -> str | None:
    """MJCF text of a compiled spec (asset paths as the spec holds them), None if MuJoCo
    cannot write it."""
    try:
        return str(spec.to_xml())
    except Exception:  # MuJoCo raises ValueError / RuntimeError for models it cannot save
        return None


def _mjcf_with_absolute_assets(src: Path) -> str | None:
    """The MJCF file's text as MuJoCo writes it, with every asset file path made absolute."""
    try:
        spec = mujoco.MjSpec.from_file(str(src))
        for kind, folder in (
            ("meshes", spec.meshdir),
            ("textures", spec.texturedir),
            ("hfields", spec.meshdir),
            ("skins", spec.meshdir),
        ):
            for asset in getattr(spec, kind, []):
                f = getattr(asset, "file", "")
                if f and not Path(f).is_absolute():
                    asset.file = str((src.parent / (folder or "") / f).resolve())
        spec.meshdir = ""
        spec.texturedir = ""
        spec.compile()
        return str(spec.to_xml())
    except Exception:  # the model loaded; only its re-export failed: bundles say so later
        return None


def _refuse_other_joints(model: mujoco.MjModel, free: list[int], src: Path) -> None:
    """Ball joints, and free joints beyond the base's, are refused: each sensed joint is one
    scalar q and tau (a ball joint was dropped from the joint list, so the arm hung limp and
    collect failed with "did not settle")."""
    for j in range(model.njnt):
        jn = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or f"#{j}"
        if int(model.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_BALL):
            raise DescriptionError(
                f"joint {jn!r} is a ball joint: each joint needs one position and one torque "
                "(hinge or slide); write it as three hinge joints",
                path=str(src),
            )
    if len(free) > 1:
        names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or f"#{j}" for j in free]
        raise DescriptionError(
            f"{len(free)} free joints ({', '.join(names)}); only the robot's base may float "
            "(remove loose objects from the robot's description)",
            path=str(src),
        )
    if free and not _carries_joints(model, int(model.jnt_bodyid[free[0]])):
        body = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, int(model.jnt_bodyid[free[0]]))
        raise DescriptionError(
            f"the free joint is on body {body!r}, which carries none of the robot's hinge or "
            "slide joints: a loose object, not the robot's base (remove it from the description)",
            path=str(src),
        )


def _carries_joints(model: mujoco.MjModel, body: int) -> bool:
    """Whether a hinge or slide joint sits on `body` or a body below it."""
    kinds = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
    for j in range(model.njnt):
        if int(model.jnt_type[j]) not in kinds:
            continue
        b = int(model.jnt_bodyid[j])
        while b > 0:
            if b == body:
                return True
            b = int(model.body_parentid[b])
    return False


def _load_mjcf(src: Path, *, name: str | None, ref: DescriptionRef) -> RobotModel:
    try:
        model = mujoco.MjModel.from_xml_path(str(src))
    except ValueError as e:
        msg = _one_line(e)
        m = re.search(r"line (\d+)", msg)
        raise DescriptionError(
            f"MuJoCo cannot load it: {msg}", path=str(src), line=int(m.group(1)) if m else None
        ) from None
    top = [b for b in range(1, model.nbody) if int(model.body_parentid[b]) == 0]
    if not top:
        raise DescriptionError("the MJCF has no bodies under the world body", path=str(src))
    free = [
        j for j in range(model.njnt) if int(model.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_FREE)
    ]
    base_id = int(model.jnt_bodyid[free[0]]) if free else top[0]
    base = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, base_id) or ""
    if not base:
        raise DescriptionError(
            "the base body (first body under the world) needs a name", path=str(src)
        )
    _refuse_other_joints(model, free, src)
    hinge_slide = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
    joints: list[str] = []
    for j in range(model.njnt):
        if int(model.jnt_type[j]) in hinge_slide:
            jn = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j)
            if not jn:
                raise DescriptionError(
                    f"joint {j} has no name; every hinge/slide joint needs one", path=str(src)
                )
            joints.append(jn)
    model_name = bytes(model.names).split(b"\0", 1)[0].decode()  # <mujoco model="...">
    robot_name = name or model_name or src.stem
    mjcf = _mjcf_with_absolute_assets(src)
    return _make_robot(model, src, robot_name, base, joints, ref=ref, mjcf=mjcf)


def _make_robot(
    model: mujoco.MjModel,
    src: Path,
    robot_name: str,
    base: str,
    joints: list[str],
    *,
    ref: DescriptionRef,
    mjcf: str | None,
) -> RobotModel:
    from . import builtin

    touch: list[str] = []
    for b in range(1, model.nbody):
        geoms = [
            g
            for g in range(model.ngeom)
            if model.geom_bodyid[g] == b
            and (model.geom_contype[g] != 0 or model.geom_conaffinity[g] != 0)
        ]
        bname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b)
        if geoms and bname:
            touch.append(bname)
    if not touch:
        raise DescriptionError(
            "no link has collision geometry, so there is no surface to touch", path=str(src)
        )
    mj_names = tuple(joints)
    sdk_names = tuple(joints)
    region_of = None
    regions: tuple[str, ...] = tuple(touch)
    extra: dict[str, object] = {"source": str(src)}
    home = np.zeros(len(joints))
    rec = _recognise(joints)
    if rec is not None:
        kind, sdk, official = rec
        order = [joints.index(j) for j in official]
        mj_names = tuple(joints[i] for i in order)
        sdk_names = sdk
        extra["recognised"] = kind
        extra["official_joint_names"] = mj_names
        if kind == "spot":
            region_of = builtin.spot_region
            present = {
                builtin.spot_region(lk, np.zeros(3), np.array([0.0, 0.0, 1.0]))
                for lk in touch
                if lk != "body"
            }
            regions = tuple(
                r
                for r in builtin.SPOT_REGIONS
                if r in present or (r in builtin.SPOT_BODY_REGIONS and "body" in touch)
            )
            home = np.asarray(builtin.SPOT_STAND_STOW, dtype=np.float64)
        else:
            home = np.zeros(len(joints))
            home[: len(builtin.FR3_HOME)] = builtin.FR3_HOME
    family = builtin.RECOGNISED_FAMILY.get(str(extra.get("recognised", "")))
    spec = RobotSpec(
        name=robot_name,
        joint_names=sdk_names,
        mj_joint_names=mj_names,
        base_link=base,
        touch_links=tuple(touch),
        regions=regions,
        home=tuple(float(v) for v in _inside_limits(model, mj_names, home)),
        region_of=region_of,
        description=f"loaded from {src}",
        extra=extra,
        profile=default_profile(robot_name, ref, family=family),
    )
    try:
        robot = RobotModel(model, spec, mjcf=mjcf)
    except UnknownNameError as e:
        raise DescriptionError(str(e), path=str(src)) from None
    return _without_unsensed(robot)


def _without_unsensed(robot: RobotModel) -> RobotModel:
    """The robot with links no joint can sense removed from its touch links (and regions)."""
    unsensed = robot.unsensed_links
    if not unsensed:
        return robot
    touch = tuple(lk for lk in robot.spec.touch_links if lk not in unsensed)
    if not touch:
        raise DescriptionError(
            f"no link can be sensed: every link with collision geometry is fixed to the world "
            f"({', '.join(unsensed)}); is a joint missing, or should the base float "
            "(--xacro-arg floating:=true)?",
            path=str(robot.spec.extra.get("source", "")),
        )
    regions = robot.spec.regions
    if robot.spec.region_of is None:
        regions = tuple(r for r in regions if r not in unsensed)
    spec = replace(robot.spec, touch_links=touch, regions=regions)
    return RobotModel(robot.model, spec, mjcf=robot.mjcf)


def _inside_limits(model: mujoco.MjModel, joints: Sequence[str], q: np.ndarray) -> np.ndarray:
    """q clipped into the joint limits (a zero home may lie outside, e.g. FR3 joint 4)."""
    out = q.astype(np.float64).copy()
    for k, jn in enumerate(joints):
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, jn)
        if model.jnt_limited[jid]:
            lo, hi = model.jnt_range[jid]
            out[k] = float(np.clip(out[k], lo, hi))
    return out


#: what to do about MuJoCo compile errors that public descriptions run into
_HINTS = (
    (
        "positive eigenvalues",
        "; that link's <inertial> is not a physical inertia (fix ixx..izz, ixy..iyz in the file)",
    ),
    (
        "mass and inertia of moving bodies",
        "; give that link (or one of its children) an <inertial> with mass > 0",
    ),
    ("mesh volume is too small", "; that mesh is not closed: give the link an explicit <inertial>"),
    ("number of faces", "; that STL has no triangles (or too many): replace the mesh"),
)


def _hint(msg: str) -> str:
    return next((h for key, h in _HINTS if key in msg), "")


def _one_line(e: BaseException) -> str:
    return " ".join(str(e).split())
