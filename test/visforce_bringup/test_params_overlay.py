"""``--params FILE`` of the demos: visforce_bringup.params_overlay merges a ROS 2 parameter file
over a copy of the config directory (nested and dotted keys, lists replaced whole), leaves the
other files byte-identical, and refuses a malformed overlay, an unknown node or a used
destination, naming the file, section or key. No ROS."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from visforce_bringup.params_overlay import overlay_config, read_overlay
from visforce_runtime.spec import read_params_file

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "config"


def _overlay(tmp: Path, text: str) -> Path:
    f = tmp / "draw.yaml"
    f.write_text(text)
    return f


def _files(d: Path) -> dict[str, bytes]:
    return {str(f.relative_to(d)): f.read_bytes() for f in sorted(d.rglob("*")) if f.is_file()}


def test_nested_dotted_and_lists_merge_into_a_copy(tmp_path: Path) -> None:
    ov = _overlay(
        tmp_path,
        """
sim:
  ros__parameters:
    payload_kg: 0.3                 # in no file: the node's default until now
    jr3.noise_enabled: false        # dotted, into the file's jr3 group
    camera: {rate_hz: 15.0}         # nested, into the file's camera group
    lugre: {sigma0: 1.0e+5}         # a new key of an existing group
    initial_q: [-1.0]               # a list replaces the file's list whole
    contact.b_t: 1e-1               # rcl reads an exponent-only float as a number
controller:
  ros__parameters: {estimate_error: 0.2}
/designer:
  ros__parameters:
    limits: {l1: 0.5}               # the file has limits.l1 as a dotted key
""",
    )
    dest = overlay_config(CONFIG, ov, tmp_path / "run" / "config")
    assert dest == tmp_path / "run" / "config"
    before = read_params_file(CONFIG / "sim.yaml", "sim")
    after = read_params_file(dest / "sim.yaml", "sim")
    changed = {
        "payload_kg": 0.3,
        "jr3.noise_enabled": False,
        "camera.rate_hz": 15.0,
        "lugre.sigma0": 1.0e5,
        "initial_q": [-1.0],
        "contact.b_t": 0.1,
    }
    assert {k: after[k] for k in changed} == changed
    assert isinstance(after["contact.b_t"], float)
    # everything else as it was, the rest of each group included
    assert {k: v for k, v in after.items() if k not in changed} == {
        k: v for k, v in before.items() if k not in changed
    }
    assert after["jr3.force_noise_std"] == before["jr3.force_noise_std"]
    assert after["camera.latency_s"] == before["camera.latency_s"]
    assert after["lugre.enabled"] is True
    # nested where the file nests: no second `jr3` mapping beside a dotted key
    raw = yaml.safe_load((dest / "sim.yaml").read_text())["sim"]["ros__parameters"]
    assert raw["jr3"]["noise_enabled"] is False and "jr3.noise_enabled" not in raw
    ctrl = read_params_file(dest / "controller.yaml", "controller")
    assert ctrl["estimate_error"] == 0.2
    assert ctrl["K_d"] == read_params_file(CONFIG / "controller.yaml", "controller")["K_d"]
    des = yaml.safe_load((dest / "designer.yaml").read_text())["designer"]["ros__parameters"]
    assert des["limits.l1"] == 0.5 and "limits" not in des
    assert read_params_file(dest / "designer.yaml", "designer")["limits.l2"] == 0.3


def test_other_files_are_byte_identical_copies(tmp_path: Path) -> None:
    ov = _overlay(tmp_path, "sim: {ros__parameters: {payload_kg: 0.3}}\n")
    dest = overlay_config(CONFIG, ov, tmp_path / "config")
    src, out = _files(CONFIG), _files(dest)
    assert set(out) == set(src)
    assert "launch/paper_demo.launch.yaml" in out and "tasks/paper_constrained.yaml" in out
    assert [f for f in src if src[f] != out[f]] == ["sim.yaml"]
    assert _files(CONFIG) == src  # the source is untouched


def test_a_namespaced_node_and_an_empty_destination(tmp_path: Path) -> None:
    ov = _overlay(tmp_path, "eih/servo: {ros__parameters: {d_star: 0.5, use_ids: [1, 2]}}\n")
    (tmp_path / "config").mkdir()
    dest = overlay_config(CONFIG, ov, tmp_path / "config")
    servo = read_params_file(dest / "servo.yaml", "/eih/servo")
    assert servo["d_star"] == 0.5 and servo["use_ids"] == [1, 2]
    assert (dest / "sim.yaml").read_bytes() == (CONFIG / "sim.yaml").read_bytes()


def test_read_overlay_flattens_in_file_order(tmp_path: Path) -> None:
    ov = _overlay(tmp_path, "sim: {ros__parameters: {b: 1, a: {c: 2, d.e: 3}}}\n")
    assert read_overlay(ov) == {"sim": {"b": 1, "a.c": 2, "a.d.e": 3}}
    assert list(read_overlay(ov)["sim"]) == ["b", "a.c", "a.d.e"]


@pytest.mark.parametrize(
    ("text", "names"),
    [
        ("nosuchnode: {ros__parameters: {x: 1}}\n", ["nosuchnode", "no config file"]),
        ("sim: {payload_kg: 0.3}\n", ["sim", "ros__parameters"]),
        ("sim: {ros__parameters: [1, 2]}\n", ["sim", "not a mapping"]),
        ("sim: {ros__parameters: {}, extra: 1}\n", ["sim", "extra"]),
        ("sim: [1]\n", ["sim", "ros__parameters"]),
        ("- sim\n", ["mapping of node names"]),
        ("", ["mapping of node names"]),
        ("sim: {ros__parameters: {a: 1}\n", ["not a readable YAML"]),
        (
            "sim: {ros__parameters: {jr3.noise_enabled: true, jr3: {noise_enabled: false}}}\n",
            ["sim", "jr3.noise_enabled", "twice"],
        ),
        ("sim: {ros__parameters: {jr3: 1, jr3.noise_enabled: true}}\n", ["jr3", "value"]),
        ("sim: {ros__parameters: {jr3: 1.0}}\n", ["sim", "jr3", "group"]),
        ("sim: {ros__parameters: {seed.x: 1}}\n", ["sim", "seed", "not a group"]),
        (
            "sim: {ros__parameters: {a: 1}}\n/sim: {ros__parameters: {b: 1}}\n",
            ["'sim'", "'/sim'", "twice"],
        ),
    ],
)
def test_errors_name_the_file_and_section(tmp_path: Path, text: str, names: list[str]) -> None:
    ov = _overlay(tmp_path, text)
    dest = tmp_path / "config"
    with pytest.raises(ValueError) as err:
        overlay_config(CONFIG, ov, dest)
    msg = str(err.value)
    assert str(ov) in msg
    for n in names:
        assert n in msg
    assert not dest.exists()  # nothing written


def test_a_used_destination_is_refused(tmp_path: Path) -> None:
    ov = _overlay(tmp_path, "sim: {ros__parameters: {payload_kg: 0.3}}\n")
    dest = tmp_path / "config"
    dest.mkdir()
    (dest / "old.yaml").write_text("x: 1\n")
    with pytest.raises(FileExistsError, match="config"):
        overlay_config(CONFIG, ov, dest)
    assert _files(dest) == {"old.yaml": b"x: 1\n"}
    with pytest.raises(FileExistsError):
        overlay_config(CONFIG, ov, dest / "old.yaml")


def test_a_config_file_with_the_node_twice_is_ambiguous(tmp_path: Path) -> None:
    cfg = tmp_path / "cfg"
    cfg.mkdir()
    (cfg / "a.yaml").write_text("sim: {ros__parameters: {x: 1}}\n")
    (cfg / "b.yaml").write_text("/sim: {ros__parameters: {x: 2}}\n")
    ov = _overlay(tmp_path, "sim: {ros__parameters: {x: 3}}\n")
    with pytest.raises(ValueError, match=r"'sim'.*a\.yaml.*b\.yaml"):
        overlay_config(cfg, ov, tmp_path / "out")
