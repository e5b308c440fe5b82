"""Which example-robot-data descriptions UniTac loads, and (``--flow``) which go through
markers -> collect -> train -> eval -> live at tiny sizes. Needs the ``test-robots`` extra.

    python scripts/public_robots_survey.py                 # load every URDF (about a minute)
    python scripts/public_robots_survey.py --flow a1:F z1  # the flow for some (F: floating base)
"""

from __future__ import annotations

import argparse
import contextlib
import glob
import io
import tempfile
import warnings
from importlib import metadata
from pathlib import Path

from unitac.cli import main as unitac
from unitac.errors import UniTacError
from unitac.robots import load_robot


def _share() -> Path:
    return Path(str(metadata.distribution("example-robot-data").locate_file("cmeel.prefix/share")))


def survey_loading(share: Path) -> None:
    root = share / "example-robot-data" / "robots"
    ok = 0
    files = sorted(glob.glob(str(root / "*" / "*" / "*.urdf")))
    for f in files:
        rel = Path(f).relative_to(root)
        try:
            r = load_robot(f, package_paths=[share])
            ok += 1
            print(f"OK   {rel}: {r.n} joints, {len(r.links)} touch links")
        except UniTacError as e:
            print(f"FAIL {rel}: {str(e)[len(f) + 2 :]}")
    print(f"{ok} of {len(files)} load")


def flow(share: Path, name: str, floating: bool, work: Path) -> str:
    root = share / "example-robot-data" / "robots"
    hits = sorted(root.glob(f"*/*/{name}.urdf"))
    if not hits:
        return f"{name}: no such URDF"
    d = work / name
    d.mkdir()
    rargs = ["--description", str(hits[0]), "--package-path", str(share)]
    if floating:
        rargs += ["--xacro-arg", "floating:=true"]
    steps = [
        ["markers", *rargs, "--n", "6", "--out", str(d / "m.json")],
        ["collect", *rargs, "--markers", str(d / "m.json"), "--protocol", "quick",
         "--configurations", "1", "--duration", "0.5", "--out", str(d / "data"),
         "--no-progress", "--quiet"],
        ["train", "--data", str(d / "data"), "--method", "paper-regression", "--epochs", "1",
         "--out", str(d / "b"), "--quiet"],
        ["eval", "--bundle", str(d / "b"), "--data", str(d / "data")],
        ["live", "--bundle", str(d / "b"), "--rate", "100", "--quiet"],
    ]  # fmt: skip
    for argv in steps:
        err = io.StringIO()
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
            rc = unitac(argv)
        if rc != 0:
            return f"{name}: {argv[0]} refused: {err.getvalue().strip().splitlines()[-1]}"
    return f"{name}: OK"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--flow", nargs="+", metavar="NAME[:F]", help="URDF stems to run the flow on")
    args = p.parse_args()
    warnings.simplefilter("ignore", UserWarning)  # dropped .dae visuals
    share = _share()
    if not args.flow:
        survey_loading(share)
        return
    with tempfile.TemporaryDirectory() as tmp:
        for item in args.flow:
            name, _, flag = item.partition(":")
            print(flow(share, name, flag.upper() == "F", Path(tmp)), flush=True)


if __name__ == "__main__":
    main()
