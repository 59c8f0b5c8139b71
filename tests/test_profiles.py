import pytest

from foosworld.sim.profiles import BUILTIN_TABLES, ProfileError, load_profile

USER_TOML = """
name = "my-table"
width_cm = 68.0
length_ratio = 1.70
ball_diameter_cm = 3.5
foot_width_cm = 2.0
[strokes]
keeper = 0.33
defence = 0.61
midfield = 0.21
attack = 0.32
[colors]
controlled = "#c62828"
opponent = "#1565c0"
ball = "#fafafa"
field = "#2e7d32"
"""


@pytest.mark.parametrize("name", BUILTIN_TABLES)
def test_builtin_tables_load(name):
    p = load_profile(name)
    assert 60 <= p.width_cm <= 70
    p.ratios.validate(p.layout, foot_width_dw=p.foot_width_dw)


def test_eutaft_matches_the_original():
    p = load_profile("eutaft")
    assert p.width_cm == 64 and p.ratios.d_l == pytest.approx(1.64)


def test_user_toml_loads(tmp_path):
    f = tmp_path / "t.toml"
    f.write_text(USER_TOML)
    p = load_profile(f)
    assert p.name == "my-table"
    assert p.ratios.delta_m == pytest.approx((1 - 0.21) / 4)


@pytest.mark.parametrize(
    "edit, message",
    [
        (("midfield = 0.21", ""), "missing key 'midfield'"),
        (("width_cm = 68.0", ""), "missing key 'width_cm'"),
        (("midfield = 0.21", "midfield = 0.12"), "midfield stroke .* not longer than its spacing"),
        (
            (
                "[colors]",
                "[spacings]\nkeeper = 0.335\ndefence = 0.30\nmidfield = 0.1975\nattack = 0.34\n[colors]",
            ),
            "defence rod breaks eq. 12",
        ),
        (('ball = "#fafafa"', 'ball = "white"'), "ball must be '#rrggbb'"),
        (("ball_diameter_cm = 3.5", "ball_diameter_cm = 30"), "does not fit under the rods"),
    ],
)
def test_bad_toml_is_refused_with_a_reason(tmp_path, edit, message):
    f = tmp_path / "bad.toml"
    f.write_text(USER_TOML.replace(*edit))
    with pytest.raises(ProfileError, match=message):
        load_profile(f)


def test_unknown_table_says_what_exists():
    with pytest.raises(ProfileError, match="eutaft, a, b, c"):
        load_profile("nonexistent")
