"""``navol scenes import WORLD.world --models DIR`` end to end through navol.cli.main."""

from __future__ import annotations

import numpy as np

from navol.cli import main
from navol.scenes import Scene
from tests.scenes.test_sdf import _world, make_models

ROOM = """<model name="room"><static>true</static><link name="l">
<visual name="floor"><geometry><plane><normal>0 0 1</normal><size>6 6</size></plane></geometry></visual>
<visual name="north_wall"><pose>0 3 1.25 0 0 0</pose><geometry><box><size>6 0.1 2.5</size></box></geometry></visual>
<visual name="south_wall"><pose>0 -3 1.25 0 0 0</pose><geometry><box><size>6 0.1 2.5</size></box></geometry></visual>
<visual name="east_wall"><pose>3 0 1.25 0 0 1.5707963267948966</pose><geometry><box><size>6 0.1 2.5</size></box>
</geometry></visual>
<visual name="west_wall"><pose>-3 0 1.25 0 0 1.5707963267948966</pose><geometry><box><size>6 0.1 2.5</size></box>
</geometry></visual></link></model>
<include><uri>model://shelf</uri><pose>1 1 0 0 0 0.5</pose></include>
<include><uri>model://broken</uri><pose>-1 -1 0 0 0 0</pose></include>"""


def test_import_world_with_models(tmp_path, capsys):
    models = make_models(tmp_path / "models")
    world = _world(tmp_path / "room.world", ROOM)
    out, rep = tmp_path / "room.npz", tmp_path / "report.json"
    rc = main(["scenes", "import", str(world), "--models", str(tmp_path), "--models", str(models),
               "--out", str(out), "--report", str(rep)])
    assert rc == 0 and out.exists() and rep.exists()
    s = Scene.load(out)
    assert s.metadata["format"] == "sdf" and s.metadata["collision_fallbacks"] == 1
    assert s.levels[0].floor_z == 0.0
    lo, hi = s.bounds
    np.testing.assert_allclose([lo[0], lo[1], hi[0], hi[1]], [-3.05, -3.05, 3.05, 3.05], atol=1e-4)
    assert "room.npz" in capsys.readouterr().out
    assert main(["scenes", "check", str(out), "--episodes", "0", "--min-area", "4"]) == 0
    assert "islands" in capsys.readouterr().out


def test_import_world_missing_model_is_a_clear_error(tmp_path, capsys):
    models = make_models(tmp_path / "models")
    world = _world(tmp_path / "w.world", "<include><uri>model://crate</uri></include>"
                                         "<include><uri>model://sofa</uri></include>")
    out = tmp_path / "w.npz"
    assert main(["scenes", "import", str(world), "--models", str(models), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "w.world" in err and "model://sofa" in err and str(models) in err and "Traceback" not in err
    assert main(["scenes", "import", str(world), "--models", str(models), "--sdf.missing-models", "warn",
                 "--out", str(out), "--no-repair"]) == 0
    assert Scene.load(out).metadata["missing_models"] == ["model://sofa"]
