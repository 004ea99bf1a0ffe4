import argparse

import numpy as np
from PIL import Image

import navol.cli.sim as sim_cli


def run(argv):
    p = argparse.ArgumentParser()
    sim_cli.register(p.add_subparsers())
    args = p.parse_args(argv)
    return args.func(args)


def test_sim_snapshot_writes_viewable_images(tmp_path, capsys):
    rc = run(["sim", "snapshot", "--scene", "procedural:home:0", "--out", str(tmp_path), "--views", "2",
              "--camera-preset", "cpu-64"])
    assert rc == 0
    rgb = np.asarray(Image.open(tmp_path / "view0_rgb.png"))
    depth_mm = np.asarray(Image.open(tmp_path / "view1_depth_mm.png"))
    assert rgb.shape == (64, 64, 3) and rgb.std() > 5
    assert depth_mm.shape == (64, 64) and depth_mm.max() > 100
    assert "wrote 6 images" in capsys.readouterr().out


def test_sim_run_prints_throughput(capsys):
    rc = run(["sim", "run", "--scenes", "procedural:cluttered:0", "--num-envs", "2", "--steps", "3",
              "--agent", "expert", "--camera.width", "16", "--camera.height", "16", "--json"])
    assert rc == 0
    out = capsys.readouterr().out
    assert '"env_steps_per_s"' in out and '"envs": 2' in out
