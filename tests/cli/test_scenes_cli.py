"""``navol scenes ...`` end to end through navol.cli.main."""

from __future__ import annotations

import json

import numpy as np
import pytest

from navol.cli import build_parser, main
from navol.scenes import Scene
from tests.conftest import make_room
from tests.scenes.test_importers import _export


def _cm_room_glb(path):
    room = make_room(boxes=[((2, 2, 0), (3, 3, 0.75))])
    cm = Scene(room.vertices * np.float32(100), room.faces, room.face_material, room.face_colors,
               room.face_level, room.materials, room.levels)
    return _export(cm, path)


def test_info_text_and_json(tmp_path, capsys):
    p = make_room().save(tmp_path / "room.npz")
    assert main(["scenes", "info", str(p)]) == 0
    out = capsys.readouterr().out
    assert "triangles  60" in out and "hash" in out and "floor" in out
    assert main(["scenes", "info", str(p), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["triangles"] == 60 and data["hash"] == make_room().content_hash()
    assert data["levels"][0]["floor_z"] == 0.0 and data["materials"] == {"floor": 12, "wall": 48}


def test_import_with_repair_scale_and_report(tmp_path, capsys):
    glb = _cm_room_glb(tmp_path / "cm_room.glb")
    out, rep = tmp_path / "room.npz", tmp_path / "report.json"
    rc = main(["scenes", "import", str(glb), "--out", str(out), "--report", str(rep),
               "--repair.auto-scale", "true"])
    assert rc == 0 and out.exists()
    s = Scene.load(out)
    np.testing.assert_allclose(s.bounds, make_room().bounds, atol=1e-4)
    report = json.loads(rep.read_text())
    assert report["scale_applied"] == pytest.approx(0.01) and report["source"] == str(glb)
    assert "room.npz" in capsys.readouterr().out


def test_import_options_and_no_repair(tmp_path):
    glb = _export(make_room(), tmp_path / "r.glb")
    out = tmp_path / "raw.npz"
    assert main(["scenes", "import", str(glb), "--out", str(out), "--no-repair", "--scale", "2"]) == 0
    assert Scene.load(out).bounds[1][0] == pytest.approx(12.0)
    assert "repair" not in Scene.load(out).metadata


def test_import_bad_input_returns_1(tmp_path, capsys):
    bad = tmp_path / "empty.obj"
    bad.write_text("")
    assert main(["scenes", "import", str(bad), "--out", str(tmp_path / "x.npz")]) == 1
    err = capsys.readouterr().err
    assert "empty.obj: file is empty" in err and "Traceback" not in err
    assert main(["scenes", "info", str(tmp_path / "missing.npz")]) == 1
    assert main(["scenes", "import", str(bad), "--out", str(tmp_path / "x.npz"), "--up", "sideways"]) == 1


def test_stack(tmp_path, capsys):
    a = make_room().save(tmp_path / "a.npz")
    b = make_room(size=4.0).save(tmp_path / "b.npz")
    out = tmp_path / "ab.npz"
    assert main(["scenes", "stack", str(a), str(b), "--out", str(out), "--spacing", "5"]) == 0
    s = Scene.load(out)
    assert [lv.name for lv in s.levels] == ["a", "b"] and [lv.floor_z for lv in s.levels] == [0.0, 5.0]
    assert main(["scenes", "stack", str(a), str(b), "--out", str(out), "--spacing", "2", "--strict-spacing"]) == 1
    capsys.readouterr()
    assert main(["scenes", "stack", str(a), str(b), "--out", str(out), "--spacing", "2"]) == 0  # grows to fit
    assert "spacing 3.5 m (grown from 2 m to fit)" in capsys.readouterr().out
    assert [lv.floor_z for lv in Scene.load(out).levels] == [0.0, 3.5]


def test_generate_and_preview(tmp_path):
    out = tmp_path / "home3.npz"
    assert main(["scenes", "generate", "--style", "home", "--seed", "3", "--size", "0.6", "--out", str(out)]) == 0
    s = Scene.load(out)
    again = tmp_path / "again.npz"
    assert main(["scenes", "generate", "--style", "home", "--seed", "3", "--size", "0.6", "--out", str(again)]) == 0
    assert Scene.load(again).content_hash() == s.content_hash()
    png = tmp_path / "home3.png"
    assert main(["scenes", "preview", str(out), "--out", str(png), "--level", "0"]) == 0
    assert png.exists() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_every_config_field_is_a_flag():
    from navol.scenes.repair import RepairConfig

    helps = build_parser()._subparsers._group_actions[0].choices["scenes"]  # noqa: SLF001
    imp = helps._subparsers._group_actions[0].choices["import"]  # noqa: SLF001
    flags = {o for a in imp._actions for o in a.option_strings}  # noqa: SLF001
    for f in RepairConfig.__dataclass_fields__:
        assert "--repair." + f.replace("_", "-") in flags
    assert {"--up", "--scale", "--front3d.future-dir", "--no-repair"} <= flags


def test_extra_scene_commands_hook(monkeypatch, capsys):
    import sys
    import types

    from navol.cli import scenes as scenes_cli

    mod = types.ModuleType("navol_test_scenes_extra")

    def register(sub):
        p = sub.add_parser("hello")
        p.set_defaults(func=lambda args: print("hello from extra") or 0)

    mod.register = register
    monkeypatch.setitem(sys.modules, mod.__name__, mod)
    monkeypatch.setattr(scenes_cli, "EXTRA_SCENE_COMMANDS", ("navol.cli.no_such_module", mod.__name__))
    assert main(["scenes", "hello"]) == 0
    assert "hello from extra" in capsys.readouterr().out


def test_import_3dfront_with_prefixed_options(tmp_path):
    from tests.scenes.test_front3d import _future_folder, _write, house_dict

    p = _write(tmp_path, house_dict())
    root = _future_folder(tmp_path / "future")
    out = tmp_path / "house.npz"
    rc = main(["scenes", "import", str(p), "--out", str(out), "--front3d.include-ceiling", "false",
               "--front3d.future-dir", str(root), "--repair.min-floor-area", "2.0"])
    assert rc == 0
    s = Scene.load(out)
    assert "Ceiling" not in [m.name for m in s.materials]
    assert s.metadata["furniture"]["models"] == 1 and s.metadata["repair"]["floor_z"] == [0.0]
