"""Key expressions of a mission: one helper, validated mission ids."""

from __future__ import annotations

import pytest

from links.mesh.errors import MeshConfigError
from links.mesh.keys import KINDS, MissionKeys, validate_mission


def test_every_kind_lives_under_the_mission_prefix() -> None:
    k = MissionKeys("exp-3_a.b~c")
    assert k.prefix == "parallax/exp-3_a.b~c"
    for kind in KINDS:
        assert k.key(kind, 12) == f"parallax/exp-3_a.b~c/{kind}/12"
        assert k.parse(k.key(kind, 12)) == (kind, 12)
    assert k.alive(4) == "parallax/exp-3_a.b~c/alive/4"
    assert k.parse(k.alive(4)) == ("alive", 4)
    assert k.subscription == "parallax/exp-3_a.b~c/**"
    assert k.alive_all == "parallax/exp-3_a.b~c/alive/*"


@pytest.mark.parametrize(
    "bad", ["", "a/b", "a*", "**", "$*", "a$b", "a#b", "a?b", "@admin", "a b", "é", "x" * 65, 3]
)
def test_mission_ids_that_could_escape_the_prefix_are_refused(bad: object) -> None:
    with pytest.raises(MeshConfigError) as err:
        validate_mission(bad)
    assert err.value.field == "mission"
    with pytest.raises(MeshConfigError):
        MissionKeys(bad)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "key",
    [
        "parallax/other/state/1",
        "parallax/m/state",
        "parallax/m/state/1/x",
        "parallax/m/bogus/1",
        "parallax/m/state/-1",
        "parallax/m/state/01",
        "parallax/m/state/abc",
        "parallax/mm/state/1",
    ],
)
def test_parse_refuses_foreign_keys(key: str) -> None:
    with pytest.raises(ValueError):
        MissionKeys("m").parse(key)


def test_bad_kind_and_sender_are_refused() -> None:
    k = MissionKeys("m")
    with pytest.raises(MeshConfigError):
        k.key("alive", 1)
    with pytest.raises(MeshConfigError):
        k.key("state", -1)
    with pytest.raises(MeshConfigError):
        k.key("state", True)  # type: ignore[arg-type]
