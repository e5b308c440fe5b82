"""`unitac robots` gives each joint's limits in its own unit: rad (hinge) or m (slide)."""

from __future__ import annotations

from pathlib import Path

import pytest

from unitac.cli import main

SLIDER = """<mujoco model="slider">
  <compiler angle="radian"/>
  <worldbody>
    <body name="base">
      <geom type="box" size="0.1 0.1 0.05"/>
      <body name="carriage" pos="0 0 0.1">
        <joint name="rail" type="slide" axis="1 0 0" range="-0.25 0.5"/>
        <geom type="box" size="0.05 0.05 0.05" mass="1"/>
        <body name="arm" pos="0 0 0.1">
          <joint name="turn" type="hinge" axis="0 0 1" range="-1.5 1.5"/>
          <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03" mass="0.5"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def test_slide_joint_limits_are_shown_in_metres(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "slider.xml"
    path.write_text(SLIDER)
    assert main(["robots", "--description", str(path)]) == 0
    out = capsys.readouterr().out
    assert "limits in rad and m" in out
    rail = next(line for line in out.splitlines() if line.strip().startswith("rail"))
    turn = next(line for line in out.splitlines() if line.strip().startswith("turn"))
    assert rail.rstrip().endswith("[-0.2500, +0.5000] m")
    assert turn.rstrip().endswith("[-1.5000, +1.5000] rad")
