"""TrackerConfig: every key documented, validated, reachable from the profile."""

import pytest

from rpfd.config import Section
from rpfd.errors import ProfileError
from rpfd.profile import parse_profile
from rpfd.tracking.config import TrackerConfig


def walk(cls, prefix=""):
    for name, f in cls.model_fields.items():
        ann = f.annotation
        if isinstance(ann, type) and issubclass(ann, Section):
            yield from walk(ann, f"{prefix}{name}.")
        else:
            yield f"{prefix}{name}", f


def test_every_key_has_a_default_and_a_description():
    keys = list(walk(TrackerConfig))
    assert len(keys) > 60
    for key, f in keys:
        assert f.description and len(f.description) > 10, key
        assert not f.is_required(), key


@pytest.mark.parametrize("section,msg", [
    ({"ukf": {"gate_prob": 2}}, "tracker.ukf.gate_prob"),
    ({"prior": {"ratios": [0.5, 0.6, 0.2, 0.0]}}, "ratios must decrease"),
    ({"prior": {"stature_default_m": 2.5}}, "tracker.prior.stature_default_m"),
    ({"joints": {"min_confidence": -0.1}}, "tracker.joints.min_confidence"),
    ({"lifecycle": {"max_mises": 3}}, "unknown key"),
    ({"method": "three-joint"}, "tracker.method"),
])
def test_bad_values_name_the_key(section, msg):
    with pytest.raises(ProfileError, match=msg.replace(".", r"\.")):
        parse_profile({"tracker": section}, "robot.yaml")


def test_profile_section_round_trips():
    p = parse_profile({"tracker": {"method": "single-joint", "single_joint": {"use_ankle": True}}}, "robot.yaml")
    assert p.tracker.method == "single-joint" and p.tracker.single_joint.use_ankle
