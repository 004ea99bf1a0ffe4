"""Scene files in training pools: --scenes.files, the file share of every build, hash checks and
the refusal of benchmark scenes."""

import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from navol.cli import main
from navol.errors import ConfigError, SceneError
from navol.scenes.procedural import ProceduralConfig, generate_scene
from navol.scenes.scene import Scene
from navol.train.config import SceneSetConfig
from navol.train.distributed import DistContext
from navol.train.scene_files import load_training_scene
from navol.train.scene_rotation import SceneSchedule, generate_scenes, scene_pool

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = ROOT / "benchmarks" / "navol-procedural-v1"


def _scene_file(tmp_path, name: str, seed: int) -> Path:
    scene = generate_scene(ProceduralConfig(style="home", seed=seed, size=0.6))
    scene = dataclasses.replace(scene, metadata={**scene.metadata, "source": name})
    return scene.save(tmp_path / f"{name}.npz")


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("pool")
    return [_scene_file(d, f"room{i}", 700 + i) for i in range(3)]


def test_every_build_takes_its_file_share_from_the_files(files):
    cfg = SceneSetConfig(num_scenes=6, files=tuple(map(str, files)), file_share=0.5, scenes_per_build=4,
                         rotate_every=1)
    sched = SceneSchedule(cfg, DistContext(), seed=3)
    assert len(sched.share) == 9 and sched.num_files == 3
    for it in range(1, 12):
        sched.advance(it)
        kinds = [s.is_file for s in sched.specs()]
        assert sum(kinds) == 2 and len(kinds) == 4  # half of every build from the files
    hashes = {s.path: s.content_hash for s in scene_pool(cfg) if s.is_file}
    assert hashes == {str(p): Scene.load(p).content_hash() for p in files}


def test_a_pool_of_files_only_and_a_list_file(files, tmp_path):
    lst = tmp_path / "lists" / "pool.txt"
    lst.parent.mkdir()
    lst.write_text("# my rooms\n" + "\n".join(f"../../{Path(p).parent.name}/{Path(p).name}" for p in files[:2])
                   + "\n\n", encoding="utf-8")
    shutil.copytree(Path(files[0]).parent, tmp_path / Path(files[0]).parent.name)
    cfg = SceneSetConfig(num_scenes=0, files=(str(lst),), scenes_per_build=1, rotate_every=1)
    sched = SceneSchedule(cfg, DistContext(), seed=0)
    assert [s.is_file for s in sched.share] == [True, True]
    scenes = generate_scenes(sched.specs())
    assert scenes[0].content_hash() == sched.specs()[0].content_hash
    state = json.loads(json.dumps(sched.state()))
    again = SceneSchedule(cfg, DistContext(), seed=0)
    again.load_state(state)  # a resumed run checks it has the same files
    assert again.specs() == sched.specs()


def test_bad_pools_are_config_errors_naming_the_field(files, tmp_path):
    with pytest.raises(ConfigError, match=r"SceneSetConfig.files: .*nope.npz.* does not exist"):
        SceneSetConfig(files=(str(tmp_path / "nope.npz"),))
    empty = tmp_path / "empty.txt"
    empty.write_text("# nothing\n")
    with pytest.raises(ConfigError, match="names no scene file"):
        SceneSetConfig(files=(str(empty),))
    with pytest.raises(ConfigError, match="named twice"):
        SceneSetConfig(files=(str(files[0]), str(files[0])))
    with pytest.raises(ConfigError, match="SceneSetConfig.num_scenes"):
        SceneSetConfig(num_scenes=0)
    with pytest.raises(ConfigError, match="SceneSetConfig.file_share"):
        SceneSetConfig(files=(str(files[0]),), file_share=0.0)


def test_a_file_that_changes_under_a_run_is_an_error(tmp_path):
    p = _scene_file(tmp_path, "changing", 731)
    spec = scene_pool(SceneSetConfig(num_scenes=0, files=(str(p),)))[0]
    other = generate_scene(ProceduralConfig(style="home", seed=732, size=0.6))
    other.save(p)
    with pytest.raises(SceneError, match="changed"):
        generate_scenes([spec])


def test_benchmark_scenes_are_refused_by_content_and_by_geometry(tmp_path):
    bench_file = sorted((SHIPPED / "scenes").glob("*.npz"))[0]
    copy = tmp_path / "copy.npz"
    shutil.copy(bench_file, copy)
    with pytest.raises(ConfigError, match=r"scenes.files: .*copy.npz is benchmark scene navol-procedural-v1/.* "
                                          r"\(same content hash\)"):
        scene_pool(SceneSetConfig(num_scenes=1, files=(str(copy),)))
    relabelled = Scene.load(bench_file)
    relabelled = dataclasses.replace(relabelled, metadata={"source": "my_house.glb"},
                                     face_colors=np.zeros_like(relabelled.face_colors))
    relabelled.save(tmp_path / "relabelled.npz")
    with pytest.raises(ConfigError, match=r"same geometry hash"):
        scene_pool(SceneSetConfig(num_scenes=1, files=(str(tmp_path / "relabelled.npz"),)))


def test_scenes_of_a_benchmark_named_by_the_environment_are_refused(tmp_path, monkeypatch, files):
    bench = tmp_path / "benches" / "mine-v1"
    bench.mkdir(parents=True)
    scene = Scene.load(files[1])
    (bench / "manifest.json").write_text(json.dumps({"scenes": [{"name": "kitchen",
                                                                 "content_hash": scene.content_hash()}]}))
    monkeypatch.setenv("NAVOL_BENCHMARKS", str(tmp_path / "benches"))
    with pytest.raises(ConfigError, match="benchmark scene mine-v1/kitchen"):
        scene_pool(SceneSetConfig(num_scenes=1, files=(str(files[1]),)))
    (bench / "manifest.json").write_text("{not json")
    other = _scene_file(tmp_path, "fresh", 741)  # not hashed before in this process: the guard reads manifests
    with pytest.raises(ConfigError, match="manifest unreadable"):
        scene_pool(SceneSetConfig(num_scenes=1, files=(str(other),)))


def test_collect_and_train_online_on_scene_files_from_the_cli(tmp_path, files):
    data, runs = tmp_path / "data", tmp_path / "runs"
    ply = tmp_path / "room.ply"  # a mesh file, imported and repaired when loaded
    import trimesh

    s = Scene.load(files[2])
    trimesh.Trimesh(s.vertices, s.faces, process=False).export(ply)
    pool = ["--scenes.num-scenes", "1", "--scenes.style", "home", "--scenes.size", "0.6",
            "--scenes.files", f"{files[0]},{ply}", "--scenes.file-share", "0.5", "--scenes.scenes-per-build", "2",
            "--env.camera.width", "32", "--env.camera.height", "32"]
    assert main(["data", "collect", "--out", str(data), "--num-envs", "2", "--num-steps", "4", "--shard-size", "8",
                 "--num-negatives", "1", "--torch-threads", "1", "--no-progress", *pool]) == 0
    m = json.loads((data / "manifest.json").read_text())
    assert sorted(x["style"] for x in m["scenes"]) == ["file", "home"]
    used = next(x for x in m["scenes"] if x["style"] == "file")
    assert used["hash"] == load_training_scene(used["path"]).content_hash()
    assert main(["train", "online", "--iterations", "1", "--run-root", str(runs), "--run-name", "on",
                 "--torch-threads", "1", "--num-envs", "2", "--num-steps", "3", "--batch-size", "6", "--epochs", "1",
                 "--image-size", "32", "--no-progress", *pool]) == 0
    cfg = json.loads((runs / "on" / "config.json").read_text())
    assert cfg["config"]["scenes"]["files"] == [str(files[0]), str(ply)]
