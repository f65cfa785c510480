import textwrap

import pytest

from rpfd.errors import ProfileError
from rpfd.profile import load_profile, parse_profile


def test_defaults_load():
    prof = load_profile(None)
    assert prof.camera.model().gamma == pytest.approx(0.19)


@pytest.mark.parametrize(
    "text, expected",
    [
        ("camera:\n  fx: -3\n", "camera.fx"),
        ("camera:\n  focal: 3\n", "camera.focal: unknown key"),
        ("camera:\n  width: wide\n", "camera.width"),
        ("camera:\n  position: [0, 0, -1]\n", "camera.position"),
        ("nonsense_section: {}\n", "nonsense_section: unknown key"),
    ],
)
def test_bad_profiles_name_file_and_key(tmp_path, text, expected):
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    with pytest.raises(ProfileError) as ei:
        load_profile(f)
    assert str(f) in str(ei.value)
    assert expected in str(ei.value)


def test_invalid_yaml_names_line(tmp_path):
    f = tmp_path / "broken.yaml"
    f.write_text(textwrap.dedent("camera:\n  fx: [1, 2\n"))
    with pytest.raises(ProfileError, match=r"broken.yaml:\d+:\d+: invalid YAML"):
        load_profile(f)


def test_missing_file():
    with pytest.raises(ProfileError, match="not found"):
        load_profile("/nonexistent/profile.yaml")


def test_top_level_must_be_mapping():
    with pytest.raises(ProfileError, match="mapping"):
        parse_profile([1, 2], "list.yaml")
