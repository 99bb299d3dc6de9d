"""The adoption rules the benches under ``bench/`` decide by (``bench/setting_protocol.py``)."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))

import observation_width  # noqa: E402
import setting_protocol  # noqa: E402


def scored(success: float, collisions: float, ratio: float) -> dict:
    return {"success": success, "collisions": collisions, "ratio": {"ratio": ratio}}


BASE = scored(1.0, 5.0, 0.9)


@pytest.mark.parametrize(("mine", "expected"), [
    (scored(1.0, 4.0, 0.8), True),
    (scored(0.91, 4.0, 0.8), True),  # within 10 points of the defaults' success
    (scored(0.89, 4.0, 0.8), False),  # more than 10 points lost
    (scored(1.0, 5.0, 0.8), False),  # as many collisions: not lower
    (scored(1.0, 4.0, 0.9), False),  # the same ratio: not lower
    (scored(1.0, 6.0, 0.5), False),
])
def test_a_setting_helps_only_with_fewer_collisions_a_lower_ratio_and_the_success_kept(mine, expected):
    assert setting_protocol.helps(mine, BASE) is expected


def test_a_candidate_qualifies_only_below_every_other_setting_s_ratio():
    rows = {"defaults": BASE, "a": scored(1.0, 4.0, 0.6), "b": scored(1.0, 4.5, 0.7)}
    assert setting_protocol.qualifies(rows, "a")
    assert not setting_protocol.qualifies(rows, "b")
    rows["c"] = scored(1.0, 6.0, 0.5)  # the lowest ratio, but more collisions than the defaults
    assert not setting_protocol.qualifies(rows, "c")
    assert not setting_protocol.qualifies(rows, "a")


def training(rows_by_setting: dict[str, tuple[dict, dict]]) -> dict:
    """``rows[scene][setting]`` from ``setting -> (train-pegs row, train-array row)``."""
    return {scene: {name: pair[i] for name, pair in rows_by_setting.items()} for i, scene in enumerate(setting_protocol.TRAINING)}


def test_the_observation_width_must_help_on_both_training_scenes():
    narrow, wide = observation_width.SETTINGS.keys() - {"defaults"}
    rows = training({"defaults": (BASE, BASE), narrow: (scored(1.0, 4.0, 0.8), BASE), wide: (BASE, scored(1.0, 4.0, 0.8))})
    assert observation_width.choose(rows) is None
    rows = training({"defaults": (BASE, BASE), narrow: (scored(1.0, 4.0, 0.8), scored(1.0, 4.0, 0.8)), wide: (BASE, BASE)})
    assert observation_width.choose(rows) == narrow


def test_of_two_widths_that_help_the_lower_mean_ratio_is_chosen():
    narrow, wide = sorted(observation_width.SETTINGS.keys() - {"defaults"})
    rows = training({"defaults": (BASE, BASE), narrow: (scored(1.0, 4.0, 0.8), scored(1.0, 4.0, 0.8)),
                     wide: (scored(1.0, 4.5, 0.5), scored(1.0, 4.5, 0.85))})
    assert observation_width.choose(rows) == wide
