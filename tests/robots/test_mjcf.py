from pathlib import Path

import mujoco

from robots.sim import PRESETS
from robots.sim.mjcf import write_menagerie_folder

ASSETS = Path(__file__).resolve().parents[2] / "robots" / "assets"


def test_menagerie_folders_are_up_to_date_and_load(tmp_path):
    for name, preset in PRESETS.items():
        folder = ASSETS / name.replace("-", "_")
        fresh = write_menagerie_folder(preset, tmp_path / folder.name)
        for path in fresh:
            assert (folder / path.name).read_text() == path.read_text(), f"{folder / path.name} is stale"
        m = mujoco.MjModel.from_xml_path(str(folder / "scene.xml"))
        assert m.nu == preset.n_joints and m.npair == preset.n_links
        assert (folder / "README.md").exists()
        for i in range(1, preset.n_links):
            assert m.actuator(f"servo{i}").forcerange[1] == preset.max_torque
