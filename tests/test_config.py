"""Config loading: TOML + --set overrides into frozen dataclasses, with clear errors."""

from dataclasses import dataclass, field

import pytest

from pipeline.config import digest, from_dict, load_config, parse_override, to_dict
from pipeline.errors import ConfigError


@dataclass(frozen=True)
class Inner:
    steps: int = 3
    """iterations"""
    sigma: float = 1.5
    window: tuple[int, int] = (5, 5)


@dataclass(frozen=True)
class Outer:
    name: str = "x"
    limit: float | None = None
    enabled: bool = True
    inner: Inner = field(default_factory=Inner)


def test_defaults_overrides_and_round_trip(tmp_path):
    toml = tmp_path / "c.toml"
    toml.write_text('name = "walk"\n[inner]\nsteps = 7\n')
    cfg = load_config(Outer, toml, ["inner.sigma=0.25", "limit=3", "enabled=false", "inner.window=[3, 9]"])
    assert cfg == Outer(name="walk", limit=3.0, enabled=False, inner=Inner(steps=7, sigma=0.25, window=(3, 9)))
    assert from_dict(Outer, to_dict(cfg)) == cfg
    assert digest(cfg) == digest(from_dict(Outer, to_dict(cfg))) != digest(Outer())


@pytest.mark.parametrize(
    "override,message",
    [("inner.stpes=3", "unknown setting 'stpes'; valid: sigma, steps, window"),
     ("inner.steps=many", "expected an integer"),
     ("enabled=maybe", "expected true or false"),
     ("nokey", "expected section.key=value")],
)
def test_bad_overrides_name_the_key(override, message):
    with pytest.raises(ConfigError, match=message.replace("(", r"\(")):
        load_config(Outer, None, [override])


def test_bad_toml_and_missing_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("name = \n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(Outer, bad)
    with pytest.raises(ConfigError, match="no such file"):
        load_config(Outer, tmp_path / "none.toml")


def test_parse_override_reads_toml_values_or_strings():
    assert parse_override("a.b=1.5") == {"a": {"b": 1.5}}
    assert parse_override("a=hello world") == {"a": "hello world"}
