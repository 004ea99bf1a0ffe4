"""Gazebo SDF worlds: includes, poses, scales, primitives, collision fallback, DAE, errors."""

from __future__ import annotations

import importlib.util
import logging

import numpy as np
import pytest
import trimesh

from navol.errors import ConfigError, SceneError
from navol.scenes import sdf as sdf_mod
from navol.scenes.loader import load_scene_any
from navol.scenes.sdf import SdfConfig, load_sdf, pose_matrix

#: the triangle every test mesh holds, in its own frame [m]
TRI = np.array([[1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 3.0]])


def _model(root, name: str, sdf_body: str, config: bool = True) -> None:
    d = root / name
    (d / "meshes").mkdir(parents=True, exist_ok=True)
    if config:
        (d / "model.config").write_text(f'<?xml version="1.0"?>\n<model><name>{name}</name>'
                                        f'<sdf version="1.5">old.sdf</sdf><sdf version="1.6">model.sdf</sdf></model>')
    (d / "model.sdf").write_text(f'<?xml version="1.0"?>\n<sdf version="1.6"><model name="{name}">'
                                 f"{sdf_body}</model></sdf>")


def _world(path, body: str):
    path.write_text(f'<?xml version="1.0"?>\n<sdf version="1.6"><world name="default">{body}</world></sdf>')
    return path


def make_models(root, mesh_suffix: str = ".stl"):
    """crate (a scaled triangle mesh), shelf (a box + a nested include of crate), broken (missing visual)."""
    _model(root, "crate", f"""<link name="l"><visual name="v"><pose>0 0 0.5 0 0 0</pose><geometry><mesh>
        <uri>model://crate/meshes/tri{mesh_suffix}</uri><scale>2 1 1</scale></mesh></geometry></visual></link>""")
    trimesh.Trimesh(TRI, [[0, 1, 2]], process=False).export(str(root / "crate" / "meshes" / f"tri{mesh_suffix}"))
    _model(root, "shelf", """<pose>5 5 5 0 0 0</pose>
        <link name="board"><visual name="v"><geometry><box><size>2 1 0.5</size></box></geometry>
        <material><diffuse>1 0 0 1</diffuse></material></visual></link>
        <include><uri>model://crate</uri><pose>0 0 1 0 0 0</pose></include>""", config=False)
    _model(root, "broken", """<link name="l"><pose>0 0 1 0 0 0</pose>
        <collision name="c"><geometry><box><size>1 1 1</size></box></geometry></collision>
        <visual name="v"><geometry><mesh><uri>model://broken/meshes/gone.stl</uri></mesh></geometry></visual>
        </link>""")
    return root


WORLD = """<include><uri>model://crate</uri><pose>1 2 0 1.5707963267948966 0 1.5707963267948966</pose></include>
<model name="outer"><pose>10 0 0 0 0 0</pose><include><uri>model://shelf</uri></include></model>
<include><uri>model://broken</uri><pose>-5 0 0 0 0 0</pose></include>
<model name="floor"><link name="l"><visual name="v"><geometry><plane><normal>0 0 1</normal><size>8 6</size>
</plane></geometry><material><ambient>0 0 1 1</ambient></material></visual></link></model>
<include><uri>model://sun</uri></include>"""


def _has(scene, point, atol=1e-5) -> bool:
    return bool((np.abs(scene.vertices.astype(np.float64) - np.asarray(point)).max(axis=1) < atol).any())


def test_pose_matrix_is_extrinsic_xyz():
    r, p, y = 0.3, -0.4, 1.1
    rx = trimesh.transformations.rotation_matrix(r, [1, 0, 0])
    ry = trimesh.transformations.rotation_matrix(p, [0, 1, 0])
    rz = trimesh.transformations.rotation_matrix(y, [0, 0, 1])
    m = pose_matrix([1, 2, 3, r, p, y])
    np.testing.assert_allclose(m[:3, :3], (rz @ ry @ rx)[:3, :3], atol=1e-12)
    np.testing.assert_allclose(m[:3, 3], [1, 2, 3])


def test_world_includes_poses_scale_primitives_and_fallback(tmp_path, caplog):
    models = make_models(tmp_path / "models")
    world = _world(tmp_path / "w.world", WORLD)
    with caplog.at_level(logging.WARNING, logger="navol.scenes.sdf"):
        scene = load_sdf(world, SdfConfig(model_paths=(str(models),), env_paths=False))
    # crate: scale (2,1,1), visual z 0.5, then roll pi/2 about x and yaw pi/2 about z (fixed axes), then (1,2,0):
    # (0,2,0) -> (0,2,0.5) -> Rx: (0,-0.5,2) -> Rz: (0.5,0,2) -> (1.5,2,2); (1,0,0) -> (1.5,4,0); (0,0,3) -> (4.5,2,0)
    assert _has(scene, (1.5, 2.0, 2.0)) and _has(scene, (1.5, 4.0, 0.0)) and _has(scene, (4.5, 2.0, 0.0))
    assert not _has(scene, (-1.0, 1.5, 0.0))  # what an intrinsic (Rx then Rz) rotation would give
    # nested include: outer (10,0,0) -> shelf's own pose (5,5,5) -> crate (0,0,1) -> visual (0,0,0.5)
    assert _has(scene, (15.0, 7.0, 6.5)) and _has(scene, (17.0, 5.0, 6.5))
    red = scene.face_colors[:, 0] == 255
    box = scene.triangles()[red & (scene.face_colors[:, 1] == 0)].reshape(-1, 3)
    np.testing.assert_allclose(box.min(0), [14, 4.5, 4.75], atol=1e-6)
    np.testing.assert_allclose(box.max(0), [16, 5.5, 5.25], atol=1e-6)
    # broken: the visual mesh is missing, so the collision box (link z 1) is used, with a warning naming it
    assert _has(scene, (-5.5, -0.5, 0.5)) and _has(scene, (-4.5, 0.5, 1.5))
    assert any("gone.stl" in r.getMessage() and "collision" in r.getMessage() for r in caplog.records)
    # plane: a finite 8 x 6 quad, coloured by <ambient> (blue)
    blue = (scene.face_colors == (0, 0, 255)).all(axis=1)
    quad = scene.triangles()[blue].reshape(-1, 3)
    assert blue.sum() == 2
    np.testing.assert_allclose(quad.min(0), [-4, -3, 0])
    np.testing.assert_allclose(quad.max(0), [4, 3, 0])
    assert scene.metadata["format"] == "sdf" and scene.metadata["collision_fallbacks"] == 1
    assert scene.num_triangles == 1 + 1 + 12 + 12 + 2  # crate twice, shelf box, broken box, plane
    # a plane's normal points up (+z) so the floor faces up
    assert (scene.face_normals()[blue][:, 2] > 0.99).all()


def test_collision_only_and_dispatcher(tmp_path):
    models = make_models(tmp_path / "models")
    world = _world(tmp_path / "w.sdf", WORLD)
    scene = load_scene_any(world, model_paths=(str(models),), env_paths=False, geometry="collision")
    assert scene.num_triangles == 12  # only the broken model has collision geometry
    with pytest.raises(ConfigError, match="unknown options"):
        load_scene_any(world, future_dir="x")


def test_env_model_path_and_model_sdf_root(tmp_path, monkeypatch):
    models = make_models(tmp_path / "models")
    world = _world(tmp_path / "w.world", "<include><uri>model://crate</uri></include>")
    monkeypatch.setenv("GAZEBO_MODEL_PATH", str(tmp_path / "nowhere") + ":" + str(models))
    assert load_sdf(world).num_triangles == 1
    # a model.sdf read directly is a world holding that model
    assert load_sdf(models / "shelf" / "model.sdf", SdfConfig(model_paths=(str(models),))).num_triangles == 13


def test_unresolved_include_errors_or_warns(tmp_path):
    models = make_models(tmp_path / "models")
    world = _world(tmp_path / "w.world", "<include><uri>model://crate</uri></include>"
                                         "<include><uri>model://no_such_model</uri></include>")
    cfg = SdfConfig(model_paths=(str(models),), env_paths=False)
    with pytest.raises(SceneError) as e:
        load_sdf(world, cfg)
    msg = str(e.value)
    assert str(world) in msg and "model://no_such_model" in msg and str(models) in msg
    scene = load_sdf(world, SdfConfig(model_paths=(str(models),), env_paths=False, missing_models="warn"))
    assert scene.num_triangles == 1 and scene.metadata["missing_models"] == ["model://no_such_model"]
    fuel = _world(tmp_path / "f.world", "<include><uri>https://fuel.gazebosim.org/1.0/x/models/Chair</uri></include>")
    with pytest.raises(SceneError, match="Fuel"):
        load_sdf(fuel, cfg)


def test_ground_plane_builtin(tmp_path):
    world = _world(tmp_path / "w.world", "<include><uri>model://ground_plane</uri><pose>0 0 -0.1 0 0 0</pose>"
                                         "</include><include><uri>model://sun</uri></include>")
    with pytest.raises(SceneError, match="no geometry"):
        load_sdf(world, SdfConfig(env_paths=False))
    scene = load_sdf(world, SdfConfig(env_paths=False, ground_plane="plane"))
    np.testing.assert_allclose(scene.bounds, [[-50, -50, -0.1], [50, 50, -0.1]], atol=1e-5)


def test_malformed_xml_names_line(tmp_path):
    bad = tmp_path / "bad.world"
    bad.write_text('<?xml version="1.0"?>\n<sdf version="1.6">\n<world name="w">\n<model name="m">\n</world></sdf>')
    with pytest.raises(SceneError, match=r"bad\.world: malformed XML at line 5"):
        load_sdf(bad)
    notsdf = tmp_path / "x.world"
    notsdf.write_text("hello")
    with pytest.raises(SceneError, match="content does not match"):
        load_scene_any(notsdf)
    with pytest.raises(SceneError, match="model directory"):
        load_sdf(_world(tmp_path / "w.world", ""), SdfConfig(model_paths=(str(tmp_path / "missing"),)))


def test_unsupported_geometry_skipped_and_bad_numbers(tmp_path, caplog):
    body = ('<model name="m"><link name="l"><visual name="h"><geometry><heightmap><uri>x.png</uri></heightmap>'
            '</geometry></visual><visual name="b"><geometry><box><size>1 1 1</size></box></geometry></visual>'
            '</link></model>')
    with caplog.at_level(logging.WARNING, logger="navol.scenes.sdf"):
        scene = load_sdf(_world(tmp_path / "w.world", body), SdfConfig(env_paths=False))
    assert scene.num_triangles == 12 and any("heightmap" in r.getMessage() for r in caplog.records)
    bad = '<model name="m"><pose>1 2 x 0 0 0</pose><link name="l"/></model>'
    with pytest.raises(SceneError, match="<pose> must hold 6 numbers"):
        load_sdf(_world(tmp_path / "p.world", bad), SdfConfig(env_paths=False))


def test_relative_to_warns(tmp_path, caplog):
    body = ('<model name="m"><frame name="f"/><link name="l"><pose relative_to="f">0 0 1 0 0 0</pose>'
            '<visual name="b"><geometry><sphere><radius>0.5</radius></sphere></geometry></visual></link></model>')
    with caplog.at_level(logging.WARNING, logger="navol.scenes.sdf"):
        scene = load_sdf(_world(tmp_path / "w.world", body), SdfConfig(env_paths=False))
    assert any("relative_to='f'" in r.getMessage() for r in caplog.records)
    np.testing.assert_allclose(scene.vertices[:, 2].max(), 1.5, atol=1e-6)


def test_obj_mesh_scale(tmp_path):
    models = make_models(tmp_path / "models", mesh_suffix=".obj")
    world = _world(tmp_path / "w.world", "<include><uri>model://crate</uri></include>")
    scene = load_sdf(world, SdfConfig(model_paths=(str(models),), env_paths=False))
    assert _has(scene, (2, 0, 0.5)) and _has(scene, (0, 2, 0.5)) and _has(scene, (0, 0, 3.5))


def _dae(path, unit: str | None) -> None:
    m = trimesh.Trimesh(TRI, [[0, 1, 2]], process=False)
    m.visual.face_colors = [[200, 10, 10, 255]]
    text = trimesh.exchange.dae.export_collada(m).decode()
    assert "<up_axis>Y_UP</up_axis>" in text  # Gazebo ignores it, so must we
    if unit:
        text = text.replace("<asset>", f'<asset><unit meter="{unit}" name="centimeter"/>', 1)
    path.write_text(text)


def test_dae_unit_colour_and_no_up_axis_conversion(tmp_path):
    assert importlib.util.find_spec("collada"), "pycollada is in the test extra"
    models = make_models(tmp_path / "models")
    mesh = models / "crate" / "meshes" / "tri.dae"
    _dae(mesh, "0.01")
    sdf = (models / "crate" / "model.sdf").read_text().replace("tri.stl", "tri.dae")
    (models / "crate" / "model.sdf").write_text(sdf)
    world = _world(tmp_path / "w.world", "<include><uri>model://crate</uri></include>")
    scene = load_sdf(world, SdfConfig(model_paths=(str(models),), env_paths=False))
    # centimetres -> metres, scale (2,1,1), visual z 0.5; z stays up (no Y_UP rotation)
    assert _has(scene, (0.02, 0, 0.5)) and _has(scene, (0, 0.02, 0.5)) and _has(scene, (0, 0, 0.53))
    np.testing.assert_array_equal(scene.face_colors[0], [200, 10, 10])


def test_dae_without_pycollada_says_install(tmp_path, monkeypatch):
    models = make_models(tmp_path / "models")
    _dae(models / "crate" / "meshes" / "tri.dae", None)
    (models / "crate" / "model.sdf").write_text((models / "crate" / "model.sdf").read_text()
                                                .replace("tri.stl", "tri.dae"))
    real = importlib.util.find_spec
    monkeypatch.setattr(sdf_mod.importlib.util, "find_spec", lambda n, *a: None if n == "collada" else real(n, *a))
    world = _world(tmp_path / "w.world", "<include><uri>model://crate</uri></include>")
    with pytest.raises(SceneError, match=r"tri\.dae: .*pip install 'navol\[gazebo\]'"):
        load_sdf(world, SdfConfig(model_paths=(str(models),), env_paths=False))


def test_include_cycle_is_an_error(tmp_path):
    models = tmp_path / "models"
    _model(models, "loop", "<include><uri>model://loop</uri></include>")
    world = _world(tmp_path / "w.world", "<include><uri>model://loop</uri></include>")
    with pytest.raises(SceneError, match="cycle"):
        load_sdf(world, SdfConfig(model_paths=(str(models),), env_paths=False))


def test_config_validation():
    with pytest.raises(ConfigError, match="SdfConfig.geometry"):
        SdfConfig(geometry="both")
    with pytest.raises(ConfigError, match="SdfConfig.missing_models"):
        SdfConfig(missing_models="ignore")


def test_bare_ampersand_and_package_relative_file_uri(tmp_path, caplog):
    """As the AWS worlds have them: 'door & car' in a model.config, file://models/NAME/... mesh URIs."""
    models = make_models(tmp_path / "pkg" / "models")
    cfg_path = models / "crate" / "model.config"
    cfg_path.write_text(cfg_path.read_text().replace("<name>", "<description>portal, door & car</description><name>"))
    sdf = (models / "crate" / "model.sdf").read_text().replace("model://crate/meshes", "file://models/crate/meshes")
    (models / "crate" / "model.sdf").write_text(sdf)
    world = _world(tmp_path / "pkg" / "w.world", "<include><uri>model://crate</uri></include>")
    with caplog.at_level(logging.WARNING, logger="navol.scenes.sdf"):
        scene = load_sdf(world, SdfConfig(model_paths=(str(models),), env_paths=False))
    assert scene.num_triangles == 1 and _has(scene, (0, 0, 3.5))
    assert any("unescaped '&'" in r.getMessage() for r in caplog.records)


def test_mesh_uri_letter_case_tolerated_with_warning(tmp_path, caplog):
    models = make_models(tmp_path / "models")
    sdf = (models / "crate" / "model.sdf").read_text().replace("meshes/tri.stl", "Meshes/TRI.STL")
    (models / "crate" / "model.sdf").write_text(sdf)
    world = _world(tmp_path / "w.world", "<include><uri>model://crate</uri></include>")
    with caplog.at_level(logging.WARNING, logger="navol.scenes.sdf"):
        scene = load_sdf(world, SdfConfig(model_paths=(str(models),), env_paths=False))
    assert scene.num_triangles == 1 and any("letter case" in r.getMessage() for r in caplog.records)


def test_errors_name_the_model_file_that_holds_the_problem(tmp_path):
    models = make_models(tmp_path / "models")
    _model(models, "bad", '<link name="l"><pose>0 0 nan 0 0 0</pose></link>')
    _model(models, "outer", "<include><uri>model://absent</uri></include>")
    cfg = SdfConfig(model_paths=(str(models),), env_paths=False)
    with pytest.raises(SceneError, match=r"bad[/\\]model\.sdf: <pose> must hold 6 finite numbers"):
        load_sdf(_world(tmp_path / "a.world", "<include><uri>model://bad</uri></include>"), cfg)
    with pytest.raises(SceneError, match=r"outer[/\\]model\.sdf: include 'model://absent'"):
        load_sdf(_world(tmp_path / "b.world", "<include><uri>model://outer</uri></include>"), cfg)


def test_materials_named_and_kinded_by_model():
    assert sdf_mod._kind("default", "x_001/aws_robomaker_hospital_floor_01_walls/link/visual") == "wall"
    assert sdf_mod._kind("aws_Bed_01_visual-lib", "a/b/link/visual") == "furniture"
    assert sdf_mod._kind("m", "aws_robomaker_warehouse_GroundB_01/link/visual") == "floor"
    assert sdf_mod._model_name("outer/shelf/board/v") == "shelf"


def test_dae_texture_in_the_model_tree_gives_face_colours(tmp_path):
    """AWS-style DAE: <texture> names an image directly (no sampler), at ../materials/textures/."""
    import re

    from PIL import Image

    assert importlib.util.find_spec("collada"), "pycollada is in the test extra"
    models = make_models(tmp_path / "models")
    tex_dir = models / "crate" / "materials" / "textures"
    tex_dir.mkdir(parents=True)
    Image.new("RGB", (4, 4), (20, 200, 30)).save(tex_dir / "tex.png")
    m = trimesh.Trimesh(TRI, [[0, 1, 2]], process=False)
    m.visual = trimesh.visual.TextureVisuals(uv=[[0, 0], [1, 0], [1, 1]], image=Image.new("RGB", (2, 2)))
    text = trimesh.exchange.dae.export_collada(m).decode()
    text, n = re.subn(r"<diffuse>.*?</diffuse>", '<diffuse><texture texture="tex-image" texcoord="CHANNEL0"/>'
                      "</diffuse>", text, count=1, flags=re.S)
    assert n == 1
    text = text.replace("<library_effects>", '<library_images><image id="tex-image"><init_from>'
                        "../materials/textures/tex.png</init_from></image></library_images><library_effects>", 1)
    (models / "crate" / "meshes" / "tri.dae").write_text(text)
    (models / "crate" / "model.sdf").write_text((models / "crate" / "model.sdf").read_text()
                                                .replace("tri.stl", "tri.dae"))
    world = _world(tmp_path / "w.world", "<include><uri>model://crate</uri></include>")
    scene = load_sdf(world, SdfConfig(model_paths=(str(models),), env_paths=False))
    np.testing.assert_array_equal(scene.face_colors[0], [20, 200, 30])
