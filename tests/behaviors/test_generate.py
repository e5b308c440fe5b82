"""Generated touch scenarios: seeded, within their ranges, truth from the map, valid YAML."""

from __future__ import annotations

import numpy as np
import pytest

from unitac.behaviors.generate import GenerateOptions, generate_script, script_yaml
from unitac.behaviors.regions import builtin_region_map
from unitac.behaviors.script import parse_touch_script
from unitac.errors import ConfigError
from unitac.robots.model import RobotModel


def test_generated_touches_are_seeded_in_range_and_labelled_by_the_map(spot: RobotModel) -> None:
    cls = builtin_region_map("spot_arm").bind(spot)
    q = spot.home
    opts = GenerateOptions(n=40, samples=1500, slide_share=0.5)
    a = generate_script(cls, q, seed=4, options=opts)
    assert script_yaml(a) == script_yaml(generate_script(cls, q, seed=4, options=opts))
    assert script_yaml(a) != script_yaml(generate_script(cls, q, seed=5, options=opts))
    assert len(a.steps) == 40
    for st in a.steps:
        assert st.point is not None
        assert 5.0 <= st.force_n <= 25.0 and 0.4 <= st.duration_s <= 2.0
        p = spot.point_base(st.point.link, st.point.p_link, q)
        label = spot.region_of(st.point.link, st.point.p_link, st.point.normal_link)
        r = cls.classify(p, q, label=label)
        assert (r.name if r else None) == st.expect
        if st.slide_to is not None:
            assert st.slide_to.link == st.point.link
            d = np.linalg.norm(st.slide_to.p_link - st.point.p_link)
            assert 0.03 <= d <= 0.08
    assert any(st.slide_to is not None for st in a.steps)
    assert any(st.expect is None for st in a.steps)  # unmapped touches too
    assert len({st.expect for st in a.steps}) > 8  # many regions, not one
    # the YAML reads back as the same touches
    back = parse_touch_script(script_yaml(a, header="test"), source="gen.yaml")
    assert [s.expect for s in back.steps] == [s.expect for s in a.steps]
    assert [s.slide_to is not None for s in back.steps] == [s.slide_to is not None for s in a.steps]
    np.testing.assert_allclose(back.steps[0].point.p_link, a.steps[0].point.p_link, atol=1e-5)  # type: ignore[union-attr]


def test_bad_options_and_slides_are_refused() -> None:
    with pytest.raises(ConfigError, match="slide_share"):
        GenerateOptions(slide_share=1.5)
    with pytest.raises(ConfigError, match="force_n"):
        GenerateOptions(force_n=(10.0, 5.0))
    text = (
        "robot: fr3\ntouches:\n"
        "  - {region: red_button, slide_to: {point: [0, 0, 0], normal: [0, 0, 1]}}\n"
    )
    with pytest.raises(ConfigError, match=r"touches\[0\].slide_to: 'slide_to' needs an explicit"):
        parse_touch_script(text, source="s.yaml")
