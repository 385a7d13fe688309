"""Robot and simulator configs: the documented examples load, and typos are named.

The YAML examples and the settings table of docs/robot_config.md are read
from the markdown itself, so the page and the code cannot drift apart.
"""

from __future__ import annotations

import re
from dataclasses import fields
from pathlib import Path

import pytest
import yaml

from floorcal.calib.config import (
    PRESETS,
    SETTING_NAMES,
    CalibrationSettings,
    ConfigError,
    built_in_configs,
    load_robot_config,
    parse_robot_config,
    settings_for,
)
from floorcal.sim import SimConfig, SimError
from floorcal.sim.world import WorldError, builtin_world_names, load_world
from floorcal.yaml_file import first_unknown, nearest, suggestion, unknown

DOC = Path(__file__).resolve().parents[1] / "docs" / "robot_config.md"

GOOD_ODOMETRY = (
    "odometry:\n"
    "  left_radius: [0.093, 0.099]\n"
    "  right_radius: [0.093, 0.099]\n"
    "  inv_separation: [2.765, 2.84]\n"
)
GOOD_LASERS = "lasers:\n  laser1: {x: [0.06, 0.08], y: [-0.145, -0.125], yaw: [-0.82, -0.77]}\n"


def yaml_blocks(markdown: str) -> list[str]:
    """The bodies of the ```yaml fenced blocks of a markdown text."""
    return re.findall(r"^```yaml\n(.*?)^```", markdown, flags=re.S | re.M)


def settings_table(markdown: str) -> dict[str, tuple[str, str]]:
    """{setting: (paper cell, default cell)} from the rows that start with a `setting`."""
    rows = {}
    for line in markdown.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) >= 3 and re.fullmatch(r"`[a-z_]+`", cells[0]):
            name = cells[0].strip("`")
            if name in SETTING_NAMES:
                assert name not in rows, f"{name} appears twice in the settings table"
                rows[name] = (cells[1], cells[2])
    return rows


def cell_value(cell: str) -> object:
    return yaml.safe_load(cell.strip("`"))


# ---------------------------------------------------------------- docs/robot_config.md


def test_every_documented_example_loads(tmp_path: Path) -> None:
    blocks = yaml_blocks(DOC.read_text())
    assert len(blocks) >= 2
    configs = []
    for k, text in enumerate(blocks):
        path = tmp_path / f"example{k}.yaml"
        path.write_text(text)
        config = load_robot_config(path)
        for preset in PRESETS:
            settings_for(preset, config).check(str(path))
        configs.append(config)
    two, one = configs[0], configs[1]
    assert set(two.lasers) == {"laser1", "laser2"}
    assert set(two.floors) == {"carpet1", "blue_rubber"}
    assert two.wheel_bounds("blue_rubber")["left_radius"] == (0.094, 0.100)
    assert two.wheel_bounds("carpet1") == two.odometry
    assert settings_for("default", two).min_floor_run_s == 3.0
    assert list(one.lasers) == ["front"] and one.floors == {} and one.calibration == {}


def test_the_two_floor_example_holds_the_simulated_truth() -> None:
    """The page says the first example calibrates `floorcal simulate`'s log as it is."""
    from floorcal.sim.simulate import DEFAULT_FLOORS, DEFAULT_LASERS

    config = parse_robot_config(yaml.safe_load(yaml_blocks(DOC.read_text())[0]), "example")
    for floor in ("carpet1", "blue_rubber"):
        truth = DEFAULT_FLOORS[floor].to_dict()
        for key, (lo, hi) in config.wheel_bounds(floor).items():
            assert lo <= truth[key] <= hi, (floor, key)
    for mount in DEFAULT_LASERS:
        for key, (lo, hi) in config.lasers[mount.name].items():
            assert lo <= mount.as_dict()[key] <= hi, (mount.name, key)


def test_settings_table_matches_both_presets() -> None:
    table = settings_table(DOC.read_text())
    assert set(table) == {f.name for f in fields(CalibrationSettings)}
    for name, (paper, default) in table.items():
        assert cell_value(paper) == getattr(PRESETS["paper"], name), name
        assert cell_value(default) == getattr(PRESETS["default"], name), name


def test_the_listed_default_departures_are_the_real_ones() -> None:
    text = DOC.read_text()
    listed = re.search(r"\*\*`default`\*\* changes (\w+) settings:(.*?)\. Why", text, re.S)
    assert listed is not None
    named = dict(re.findall(r"`(\w+): ([^`]+)`", listed.group(2)))
    differ = {
        f.name
        for f in fields(CalibrationSettings)
        if getattr(PRESETS["paper"], f.name) != getattr(PRESETS["default"], f.name)
    }
    assert set(named) == differ
    for name, value in named.items():
        assert yaml.safe_load(value) == getattr(PRESETS["default"], name)
    words = ["zero", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine", "ten",
             "eleven", "twelve", "thirteen", "fourteen", "fifteen", "sixteen",
             "seventeen", "eighteen"]  # fmt: skip
    assert words.index(listed.group(1)) == len(differ)


# ---------------------------------------------------------------- the shared helper


def test_helper_names_the_nearest_valid_key() -> None:
    assert nearest("left_raduis", ["left_radius", "right_radius"]) == "left_radius"
    assert nearest("zzz", ["left_radius"]) is None
    assert suggestion("yew", ["x", "y", "yaw"]) == "(did you mean 'yaw'?)"
    assert suggestion("z", ["yaw", "x"]) == "(valid: x, yaw)"
    assert (
        unknown("left_raduis", ["left_radius"], shown="odometry.left_raduis")
        == "unknown key 'odometry.left_raduis' (did you mean 'left_radius'?)"
    )
    assert unknown("lnio", ["lino"], "material") == "unknown material 'lnio' (did you mean 'lino'?)"
    data = {"x": 1, "yew": 2, "q": 3}  # the first unknown key in file order is named
    assert first_unknown(data, ["x", "y", "yaw"], "lasers.a") == (
        "unknown key 'lasers.a.yew' (did you mean 'yaw'?)"
    )
    assert first_unknown({"x": 1}, ["x"]) is None


# ---------------------------------------------------------------- robot config typos


def robot_error(tmp_path: Path, text: str) -> str:
    path = tmp_path / "robot.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_robot_config(path)
    message = str(info.value)
    assert str(path) in message and "\n" not in message
    return message


def test_typo_in_odometry_is_named_with_the_key_meant(tmp_path: Path) -> None:
    # The right key is missing as well: the typo is what the user must see.
    text = GOOD_ODOMETRY.replace("left_radius", "left_raduis") + GOOD_LASERS
    message = robot_error(tmp_path, text)
    assert message.endswith(
        "robot.yaml: unknown key 'odometry.left_raduis' (did you mean 'left_radius'?)"
    ), message


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        (GOOD_ODOMETRY.replace("odometry", "odometri") + GOOD_LASERS,
         "unknown key 'odometri' (did you mean 'odometry'?)"),
        (GOOD_ODOMETRY + GOOD_LASERS + "calibraton: {seed: 1}\n",
         "unknown key 'calibraton' (did you mean 'calibration'?)"),
        (GOOD_ODOMETRY + "floors:\n  carpet1: {rigth_radius: [0.09, 0.1]}\n" + GOOD_LASERS,
         "unknown key 'floors.carpet1.rigth_radius' (did you mean 'right_radius'?)"),
        (GOOD_ODOMETRY + GOOD_LASERS.replace("yaw:", "yew:"),
         "unknown key 'lasers.laser1.yew' (did you mean 'yaw'?)"),
        (GOOD_ODOMETRY + GOOD_LASERS.replace("}", ", z: [0, 0]}"),
         "unknown key 'lasers.laser1.z' (valid: time_offset, x, y, yaw)"),
        (GOOD_ODOMETRY + GOOD_LASERS + "calibration: {scan_stp: 20}\n",
         "unknown key 'calibration.scan_stp' (did you mean 'scan_step'?)"),
        (GOOD_ODOMETRY + "  wheel_base: [0.3, 0.4]\n" + GOOD_LASERS,
         "unknown key 'odometry.wheel_base' (valid: inv_separation, left_radius, right_radius)"),
    ],
)  # fmt: skip
def test_typos_anywhere_in_the_robot_config(tmp_path: Path, text: str, expected: str) -> None:
    message = robot_error(tmp_path, text)
    assert message == f"Could not use config {tmp_path / 'robot.yaml'}: {expected}"


def test_unknown_setting_on_the_command_line_names_the_nearest() -> None:
    robot = load_robot_config(None)
    with pytest.raises(ConfigError) as info:
        settings_for("default", robot, {"scan_stpe": 20})
    assert str(info.value) == (
        "Could not use config command line: unknown setting calibration.scan_stpe "
        "(did you mean 'scan_step'?)"
    )


@pytest.mark.parametrize(
    ("overrides", "fragment"),
    [
        ({"scan_step": 2.5}, "calibration.scan_step = 2.5 is not a whole number"),
        ({"scan_step": True}, "calibration.scan_step = True is not a whole number"),
        ({"asynchronous": 1}, "calibration.asynchronous = 1 is not true or false"),
        ({"objective": 5}, "calibration.objective = 5 is not a string"),
        ({"beam_step": 0}, "calibration.beam_step must be 1 or more"),
        ({"informants": 0}, "calibration.informants must be 1 or more"),
        ({"seed": -1}, "calibration.seed must be 0 or more"),
    ],
)
def test_setting_values_are_type_checked(overrides: dict, fragment: str) -> None:
    with pytest.raises(ConfigError, match=re.escape(fragment)):
        settings_for("paper", load_robot_config(None), overrides)


def test_setting_values_that_mean_the_same_are_accepted() -> None:
    robot = load_robot_config(None)
    settings = settings_for("paper", robot, {"scan_step": 40.0, "resolution": "1e-2"})
    assert settings.scan_step == 40 and isinstance(settings.scan_step, int)
    assert settings.resolution == 0.01
    assert settings_for("paper", robot, {"scan_step": None}).scan_step == 100  # empty: kept


# ---------------------------------------------------------------- simulator config typos


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("durration: 5\n", "unknown key 'durration' (did you mean 'duration'?)"),
        ("encoder: {slip_stdd: 0}\n",
         "encoder: unknown key 'slip_stdd' (did you mean 'slip_std'?)"),
        ("floors: {carpet1: {left_raduis: 0.09}}\n",
         "floors.carpet1: unknown key 'left_raduis' (did you mean 'left_radius'?)"),
        ("lasers: {front: {x: 0, y: 0, yaw: 0, time_ofset: 0}}\n",
         "lasers.front: unknown key 'time_ofset' (did you mean 'time_offset'?)"),
        ("materials: {lnio: {red: 0.5}}\n",
         "materials: unknown material 'lnio' (did you mean 'lino'?)"),
        ("single_floor: marbel\n",
         "single_floor: unknown material 'marbel' (did you mean 'marble'?)"),
        ("world: paper_rom\n",
         "world: no such built-in world or world file 'paper_rom' "
         "(did you mean 'paper_room'? "
         "built-in worlds: corridor, l_office, paper_room, six_floors)"),
    ],
)  # fmt: skip
def test_typos_in_the_simulator_config(tmp_path: Path, text: str, expected: str) -> None:
    path = tmp_path / "sim.yaml"
    path.write_text(text)
    with pytest.raises(SimError) as info:
        SimConfig.from_yaml(path)
    assert str(info.value) == f"{path}: {expected}"


# ---------------------------------------------------------------- world names


def test_unknown_world_name_lists_the_built_in_worlds() -> None:
    listing = f"built-in worlds: {', '.join(builtin_world_names())}"
    with pytest.raises(WorldError) as info:
        load_world("nope")
    assert str(info.value) == f"nope: no such built-in world or world file ({listing})"
    with pytest.raises(WorldError) as info:
        load_world("paper_rom")
    assert str(info.value) == (
        f"paper_rom: no such built-in world or world file (did you mean 'paper_room'? {listing})"
    )


def test_simulate_command_with_an_unknown_world(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from floorcal.cli.main import main

    out = tmp_path / "y.mcap"
    assert main(["simulate", "--world", "nope", "--out", str(out)]) == 1
    err = capsys.readouterr().err.strip()
    assert "\n" not in err
    listing = "(built-in worlds: corridor, l_office, paper_room, six_floors)"
    assert err.endswith(f"nope: no such built-in world or world file {listing}"), err
    assert not out.exists()


# ---------------------------------------------------------------- built-in robot configs


def test_built_in_configs_load_by_name(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from floorcal.log.breezyslam import rover_config_path

    configs = built_in_configs()
    assert list(configs) == ["breezyslam_rover", "default_robot"]
    assert all(what and "\n" not in what for what in configs.values())
    assert "without --config" in configs["default_robot"]
    monkeypatch.chdir(tmp_path)  # no file of those names here
    rover = load_robot_config("breezyslam_rover")
    assert rover.source == "built-in config breezyslam_rover"
    by_path = load_robot_config(rover_config_path())
    for section in ("odometry", "floors", "lasers", "calibration", "nominal"):
        assert getattr(rover, section) == getattr(by_path, section), section
    assert load_robot_config("breezyslam_rover.yaml").lasers == rover.lasers
    assert load_robot_config("default_robot").lasers == load_robot_config(None).lasers

    # A file that exists wins over the name.
    (tmp_path / "breezyslam_rover").write_text(GOOD_ODOMETRY + GOOD_LASERS)
    mine = load_robot_config("breezyslam_rover")
    assert mine.source == "breezyslam_rover" and list(mine.lasers) == ["laser1"]

    with pytest.raises(ConfigError) as info:
        load_robot_config("breezy_rover")
    message = str(info.value)
    assert "\n" not in message and "no such file" in message
    assert "breezyslam_rover, default_robot" in message
