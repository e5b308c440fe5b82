"""The short joint-list difference that the wrong-robot errors print."""

from __future__ import annotations

from unitac.errors import joint_mismatch


def test_joint_mismatch_names_the_counts_and_the_first_difference() -> None:
    spot = [f"leg{i}" for i in range(12)] + [f"arm{i}" for i in range(7)]
    fr3 = [f"fr3_joint{i}" for i in range(1, 8)]
    msg = joint_mismatch(fr3, spot)
    assert msg == "7 joints against 19; joint 0 is 'fr3_joint1' against 'leg0'"
    assert "arm6" not in msg  # the lists are not spelled out


def test_joint_mismatch_on_a_prefix_and_on_a_reordering() -> None:
    assert joint_mismatch(["a", "b"], ["a", "b", "c"]) == (
        "2 joints against 3; the second goes on with 'c'"
    )
    assert joint_mismatch(["a", "b", "c"], ["a", "b"]) == (
        "3 joints against 2; the first goes on with 'c'"
    )
    assert joint_mismatch(["a", "b"], ["b", "a"]) == "2 joints each; joint 0 is 'a' against 'b'"
