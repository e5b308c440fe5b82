"""A copy of a demo's live bundle with its floating-base refinement fitted again (another kind).

    .venv/bin/python benchmarks/refit_floating.py runs/demo/spot_arm/bundle \
        --data runs/demo/spot_arm/data_instance0 --extra runs/demo/spot_arm/data_instance0_extra \
        --kind statics --out /tmp/refit/spot_arm

The network, detector, press and surface samples are kept; the ``refine_floating`` section and
its ``refine.*`` tensors are fitted (`unitac.models.refine_floating.fit_floating`) on the
frames the demo trained the live bundle on (`unitac.demo._final_bundle`: instance 0 without its
point recordings, plus the extra markers' marker recordings). The bundle's calibration is
dropped: calibrate the copy as the demo does (`unitac calibrate OUT --data ... --calib-only
...`) before comparing behaviours.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("bundle", type=Path)
    ap.add_argument("--data", type=Path, required=True, help="the demo's data_instance0")
    ap.add_argument("--extra", type=Path, default=None, help="the demo's data_instance0_extra")
    ap.add_argument("--kind", default="statics")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    from unitac.data.frames import LabeledFrames
    from unitac.models.bundle import Bundle
    from unitac.models.frames import load_training_data
    from unitac.models.refine_floating import fit_floating

    if args.out.exists():
        raise SystemExit(f"{args.out}: exists; give a new folder")
    b = Bundle.load(args.bundle)
    fr = load_training_data([args.data]).frames
    frames = fr.subset((fr.instance == 0) & (fr.kind != "point"))
    if args.extra is not None:
        extra = load_training_data([args.extra]).frames
        frames = LabeledFrames.concat([frames, extra.subset(extra.kind == "marker")])
    section, tensors = fit_floating(b.robot_model(), frames, b._surface(), seed=0, kind=args.kind)
    config = {k: v for k, v in b.config.items() if k != "calibration"}
    config["refine_floating"] = section
    kept = {k: v for k, v in b.tensors.items() if not k.startswith(("refine.", "calibration."))}
    Bundle(config, {**kept, **tensors}).save(args.out)
    print(f"{args.out}: refine_floating {section} ({len(frames)} training frames)")


if __name__ == "__main__":
    main()
