"""Every bad input gets a clear one-line error: a table of CLI cases run in process.

Each row is one distinct bad input: the ``navol`` arguments (``{name}`` fields are
files of the :func:`files` fixture), the exit code (2 = argparse refused the flag,
1 = a NavOL error), and words the message must contain. A case fails when the
command raises anything but ``SystemExit`` (a traceback), exits 0 (a silent
accept) or says something else. Rows with a fifth element also name a path that
must not exist afterwards (no half-made output, no run directory left behind).
"""

from __future__ import annotations

import json
import shlex
import shutil
from pathlib import Path

import numpy as np
import pytest

from navol.cli import main
from tests.conftest import make_room, single_torch_thread

TINY_POLICY = Path(__file__).parent / "policy" / "fixtures" / "tiny_policy"
SIM = "sim run --scenes {room} --num-envs 2"
PLAN = "plan {room} --start 1 1 --goal 4 4 --out {tmp}/plan.png"
CHECK = "scenes check {room}"
POLICY_BENCH = "policy bench --repeats 1 --train-batch 0"
VIZ = "viz episode --checkpoint {policy} --scene {room} --out {tmp}/viz"
REPORT = "bench report --out {tmp}/report"
ONLINE = "train online --run-root {tmp}/runs-online --num-envs 2 --num-steps 2 --iterations 1 --no-progress"
OFFLINE = "train offline --run-root {tmp}/runs-offline --steps 1 --no-progress"

CASES: list[tuple] = [
    # ---- flags refused by argparse (exit 2) -----------------------------------------------------
    ("sim-steps-negative", f"{SIM} --steps -5", 2, ["--steps", ">= 1"]),
    ("sim-steps-zero", f"{SIM} --steps 0", 2, ["--steps", ">= 1"]),
    ("sim-steps-text", f"{SIM} --steps abc", 2, ["--steps", "integer"]),
    ("sim-seed-negative", f"{SIM} --seed -1", 2, ["--seed", ">= 0"]),
    ("sim-preset-unknown", f"{SIM} --preset gpu", 2, ["--preset", "invalid choice"]),
    ("sim-agent-unknown", f"{SIM} --agent wizard", 2, ["--agent", "invalid choice"]),
    ("sim-unknown-flag", f"{SIM} --warp-speed 9", 2, ["unrecognized arguments", "--warp-speed"]),
    ("snapshot-views-zero", "sim snapshot --scene {room} --out {tmp}/snap --views 0", 2, ["--views", ">= 1"]),
    ("policy-bench-envs-zero", f"{POLICY_BENCH} --num-envs 0", 2, ["--num-envs", ">= 1"]),
    ("policy-bench-samples-zero", f"{POLICY_BENCH} --samples 0", 2, ["--samples", ">= 1"]),
    ("policy-bench-samples-negative", f"{POLICY_BENCH} --samples -3", 2, ["--samples", ">= 1"]),
    ("policy-bench-repeats-zero", "policy bench --repeats 0", 2, ["--repeats", ">= 1"]),
    ("policy-bench-steps-zero", f"{POLICY_BENCH} --steps 0", 2, ["--steps", ">= 1"]),
    ("policy-bench-threads-zero", f"{POLICY_BENCH} --threads 0", 2, ["--threads", ">= 1"]),
    ("policy-bench-train-batch-negative", "policy bench --train-batch -1", 2, ["--train-batch", ">= 0"]),
    ("policy-bench-sampler-unknown", f"{POLICY_BENCH} --sampler euler", 2, ["--sampler", "invalid choice"]),
    ("import-navdp-image-size-zero", "policy import-navdp --navdp x --out {tmp}/imp --image-size 0", 2,
     ["--image-size", ">= 14"]),
    ("plan-start-nan", "plan {room} --start nan nan --goal 4 4 --out {tmp}/p.png", 2, ["--start", "finite"]),
    ("plan-start-inf", "plan {room} --start inf 1 --goal 4 4 --out {tmp}/p.png", 2, ["--start", "finite"]),
    ("plan-goal-nan", "plan {room} --start 1 1 --goal 4 nan --out {tmp}/p.png", 2, ["--goal", "finite"]),
    ("plan-goal-text", "plan {room} --start 1 1 --goal 4 north --out {tmp}/p.png", 2, ["--goal", "number"]),
    ("plan-start-one-value", "plan {room} --start 1 --goal 4 4 --out {tmp}/p.png", 2, ["--start", "expected 2"]),
    ("plan-radius-zero", f"{PLAN} --radius 0", 2, ["--radius", "> 0"]),
    ("plan-radius-negative", f"{PLAN} --radius -0.2", 2, ["--radius", "> 0"]),
    ("plan-height-zero", f"{PLAN} --height 0", 2, ["--height", "> 0"]),
    ("check-radius-zero", f"{CHECK} --radius 0", 2, ["--radius", "> 0"]),
    ("check-height-nan", f"{CHECK} --height nan", 2, ["--height", "finite"]),
    ("check-episodes-negative", f"{CHECK} --episodes -1", 2, ["--episodes", ">= 0"]),
    ("check-min-area-negative", f"{CHECK} --min-area -1", 2, ["--min-area", ">= 0"]),
    ("check-seed-negative", f"{CHECK} --seed -4", 2, ["--seed", ">= 0"]),
    ("stack-spacing-zero", "scenes stack {room} {room} --out {tmp}/s.npz --spacing 0", 2, ["--spacing", "> 0"]),
    ("stack-min-gap-negative", "scenes stack {room} {room} --out {tmp}/s.npz --min-gap -1", 2, ["--min-gap", ">= 0"]),
    ("stack-no-files", "scenes stack --out {tmp}/s.npz", 2, ["files", "required"]),
    ("build-episodes-zero", "bench build --scenes {room} --out {tmp}/b0 --episodes 0", 2, ["--episodes", ">= 1"]),
    ("pipeline-envs-zero", "bench pipeline --out {tmp}/pl --num-envs 0", 2, ["--num-envs", ">= 1"]),
    ("pipeline-episodes-zero", "bench pipeline --out {tmp}/pl --episodes 0", 2, ["--episodes", ">= 1"]),
    ("pipeline-size-tiny", "bench pipeline --out {tmp}/pl --size 4", 2, ["--size", ">= 8"]),
    ("compare-resamples-tiny", "bench compare {res_a} {res_b} --resamples 5", 2, ["--resamples", ">= 100"]),
    ("compare-seed-negative", "bench compare {res_a} {res_b} --seed -1", 2, ["--seed", ">= 0"]),
    ("report-failures-negative", f"{REPORT} {{res_a}} --failures -1", 2, ["--failures", ">= 0"]),
    ("eval-scene-source-unknown", "bench eval --agent oracle --benchmark {bench} --out {tmp}/r --scene-source web",
     2, ["--scene-source", "invalid choice"]),
    ("eval-agent-missing", "bench eval --benchmark {bench} --out {tmp}/r", 2, ["--agent", "required"]),
    ("import-layout-unknown", "bench import --scene {room} --episodes x.npy --out {tmp}/bi --layout csv", 2,
     ["--layout", "invalid choice"]),
    ("viz-max-steps-zero", f"{VIZ} --max-steps 0", 2, ["--max-steps", ">= 1"]),
    ("viz-fps-zero", f"{VIZ} --fps 0", 2, ["--fps", "> 0"]),
    ("viz-scale-zero", f"{VIZ} --scale 0", 2, ["--scale", ">= 1"]),
    ("viz-samples-zero", f"{VIZ} --samples 0", 2, ["--samples", ">= 1"]),
    ("viz-sampler-unknown", f"{VIZ} --sampler euler", 2, ["--sampler", "invalid choice"]),
    ("viz-level-negative", f"{VIZ} --level -1", 2, ["--level", ">= 0"]),
    ("verb-unknown", "frobnicate", 2, ["invalid choice", "frobnicate"]),
    # ---- config fields (exit 1, the message names Class.field) ----------------------------------
    ("env-num-envs-zero", "sim run --scenes {room} --num-envs 0", 1, ["NavEnvConfig.num_envs", ">= 1"]),
    ("env-camera-width-text", f"{SIM} --camera.width abc", 1, ["CameraConfig.width", "abc"]),
    ("env-camera-width-zero", f"{SIM} --camera.width 0", 1, ["CameraConfig.width", ">= 1"]),
    ("env-renderer-unknown", f"{SIM} --renderer.backend optix", 1, ["RendererConfig.backend", "embree"]),
    ("env-bool-garbage", f"{SIM} --randomize.lighting maybe", 1, ["RandomizationConfig.lighting", "boolean"]),
    ("env-field-nan", f"{SIM} --renderer.max-depth nan", 1, ["max_depth", "finite"]),
    ("env-procedural-style", "sim run --scenes procedural:castle:1", 1, ["ProceduralConfig.style", "castle"]),
    ("snapshot-camera-preset", "sim snapshot --scene {room} --out {tmp}/snap --camera-preset fisheye", 1,
     ["camera", "preset", "fisheye", "anchor"], "{tmp}/snap"),
    ("collect-envs-zero", "data collect --out {tmp}/ds --num-envs 0", 1, ["CollectConfig.num_envs", ">= 1"]),
    ("collect-reserved-seeds", "data collect --out {tmp}/ds --scenes.seed 999995", 1,
     ["SceneSetConfig.seed", "reserved", "held-out"]),
    ("collect-style-unknown", "data collect --out {tmp}/ds --scenes.style castle", 1, ["SceneSetConfig.style"]),
    ("collect-preset-unknown", "data collect --out {tmp}/ds --preset huge", 1, ["preset", "huge", "cpu-small"]),
    ("online-preset-unknown", f"{ONLINE} --preset huge", 1, ["OnlineConfig.preset", "huge"]),
    ("online-rho-above-one", f"{ONLINE} --rho 1.5", 1, ["OnlineConfig.rho", "<= 1"]),
    ("online-lr-nan", f"{ONLINE} --lr nan", 1, ["OnlineConfig.lr", "finite"]),
    ("online-reserved-seed", f"{ONLINE} --scenes.seed 1000000", 1, ["reserved", "held-out"], "{tmp}/runs-online"),
    ("online-envs-zero", f"{ONLINE} --num-envs 0", 1, ["num_envs", ">= 1"], "{tmp}/runs-online"),
    ("build-quotas-two", "bench build --scenes {room} --out {tmp}/b1 --quotas 0.5,0.5", 1,
     ["BenchmarkBuildConfig.quotas", "3 values"]),
    ("build-radius-zero", "bench build --scenes {room} --out {tmp}/b1 --agent-radius 0", 1,
     ["BenchmarkBuildConfig.agent_radius", "> 0"]),
    ("eval-envs-zero", "bench eval --agent oracle --benchmark {bench} --out {tmp}/r --num-envs 0", 1,
     ["EvalConfig.num_envs"], "{tmp}/r"),
    ("demo-envs-zero", "demo --collect-envs 0 --out {tmp}/demo", 1, ["DemoConfig.collect_envs", ">= 1"]),
    ("generate-style-unknown", "scenes generate --style castle --out {tmp}/g.npz", 1, ["ProceduralConfig.style"],
     "{tmp}/g.npz"),
    ("generate-seed-negative", "scenes generate --seed -1 --out {tmp}/g.npz", 1, ["ProceduralConfig.seed", ">= 0"]),
    ("generate-size-zero", "scenes generate --size 0 --out {tmp}/g.npz", 1, ["ProceduralConfig.size"]),
    ("policy-preset-unknown", "policy info --preset nope", 1, ["preset", "nope", "cpu-small"]),
    ("map-resolution-zero", f"{PLAN} --map.resolution 0", 1, ["WalkableMapConfig.resolution"]),
    ("expert-cost-unknown", f"{PLAN} --expert.cost teleport", 1, ["cost", "teleport"]),
    # ---- scenes, levels, paths (exit 1) ---------------------------------------------------------
    ("preview-level-out-of-range", "scenes preview {room} --out {tmp}/p.png --level 7", 1,
     ["level 7", "out of range", "1 levels"], "{tmp}/p.png"),
    ("preview-level-unknown-name", "scenes preview {room} --out {tmp}/p.png --level kitchen", 1,
     ["no level 'kitchen'", "levels are"]),
    ("plan-level-out-of-range", f"{PLAN} --level 7", 1, ["level 7", "out of range"], "{tmp}/plan.png"),
    ("check-level-out-of-range", f"{CHECK} --level 7", 1, ["level 7", "out of range"]),
    ("check-km-scale-mesh", "scenes check {huge}", 1, ["max_cells", "cells", "units"]),
    ("plan-km-scale-mesh", "plan {huge} --start 1 1 --goal 4 4 --out {tmp}/p.png", 1, ["max_cells"]),
    ("plan-procedural-malformed", "plan procedural:home:x --start 1 1 --goal 2 2 --out {tmp}/p.png", 1,
     ["procedural:STYLE:SEED"]),
    ("plan-goal-off-map", "plan {room} --start 1 1 --goal 40 40 --out {tmp}/p.png", 1, ['"valid": false']),
    ("info-missing-file", "scenes info {tmp}/nope.npz", 1, ["nope.npz", "does not exist"]),
    ("info-no-extension", "scenes info {textfile}", 1, ["unknown scene format", "supported"]),
    ("info-garbage-npz", "scenes info {garbage_npz}", 1, ["garbage.npz"]),
    ("info-truncated-npz", "scenes info {truncated_npz}", 1, ["truncated.npz"]),
    ("info-empty-npz", "scenes info {empty_npz}", 1, ["empty.npz"]),
    ("import-unknown-extension", "scenes import {xyz} --out {tmp}/x.npz", 1, ["unknown scene format"], "{tmp}/x.npz"),
    ("stack-names-mismatch", "scenes stack {room} --out {tmp}/s.npz --names a,b,c", 1, ["3 names", "1 scenes"]),
    ("sim-missing-scene", "sim run --scenes {tmp}/nope.npz", 1, ["nope.npz", "does not exist"]),
    # ---- checkpoints (exit 1) -------------------------------------------------------------------
    ("ckpt-corrupt-weights", "policy info --checkpoint {pol_corrupt}", 1,
     ["model.safetensors", "corrupt or truncated"]),
    ("ckpt-truncated-weights", "policy info --checkpoint {pol_truncated}", 1,
     ["model.safetensors", "corrupt or truncated"]),
    ("ckpt-missing-weights", "policy info --checkpoint {pol_noweights}", 1, ["missing model.safetensors"]),
    ("ckpt-no-config", "policy info --checkpoint {tmp}", 1, ["not a policy checkpoint", "config.json"]),
    ("ckpt-config-invalid-json", "policy info --checkpoint {pol_badjson}", 1, ["config.json", "invalid JSON"]),
    ("ckpt-config-not-object", "policy info --checkpoint {pol_list}", 1, ["config.json", "JSON object"]),
    ("ckpt-schema-future", "policy info --checkpoint {pol_schema}", 1, ["unsupported checkpoint", "schema_version"]),
    ("ckpt-config-wrong-type", "policy info --checkpoint {pol_type}", 1, ["NavPolicyConfig.d_model", "expected int"]),
    ("ckpt-config-unknown-field", "policy info --checkpoint {pol_unknown}", 1, ["unknown fields", "warp_drive"]),
    ("ckpt-weights-mismatch", "policy info --checkpoint {pol_mismatch}", 1, ["does not match the model"]),
    ("ckpt-training-state-corrupt", "policy info --checkpoint {pol_badstate}", 1, ["unreadable training state"]),
    ("online-init-corrupt", f"{ONLINE} --init {{pol_corrupt}}", 1, ["corrupt or truncated"], "{tmp}/runs-online"),
    ("online-init-missing", f"{ONLINE} --init {{tmp}}/nopol", 1, ["not a policy checkpoint"], "{tmp}/runs-online"),
    ("offline-init-truncated", f"{OFFLINE} --data {{dataset}} --init {{pol_truncated}}", 1, ["corrupt or truncated"],
     "{tmp}/runs-offline"),
    ("eval-policy-corrupt", "bench eval --agent policy:{pol_corrupt} --benchmark {bench} --out {tmp}/r", 1,
     ["corrupt or truncated"], "{tmp}/r"),
    ("serve-corrupt", "serve --checkpoint {pol_corrupt}", 1, ["corrupt or truncated"]),
    ("viz-policy-corrupt", f"{VIZ} --checkpoint {{pol_truncated}} --no-video", 1, ["corrupt or truncated"]),
    # ---- run directories (exit 1) ---------------------------------------------------------------
    ("resume-not-a-run", "train online --resume {tmp}/nodir", 1, ["not a run directory"]),
    ("resume-config-invalid-json", "train online --resume {run_badjson}", 1, ["config.json", "not valid JSON"]),
    ("resume-wrong-kind", "train online --resume {run_offline}", 1, ["'offline' run", "not a 'online' run"]),
    ("resume-config-wrong-type", "train online --resume {run_type}", 1, ["OnlineConfig.num_envs", "expected int"]),
    ("resume-all-checkpoints-corrupt", "train offline --resume {run_corrupt}", 1, ["none of the", "readable"]),
    # ---- datasets (exit 1) ----------------------------------------------------------------------
    ("offline-no-data", OFFLINE, 1, ["OfflineConfig.data", "--data"], "{tmp}/runs-offline"),
    ("offline-data-missing", f"{OFFLINE} --data {{tmp}}/nodata", 1, ["not a NavOL dataset"], "{tmp}/runs-offline"),
    ("offline-data-truncated-shard", f"{OFFLINE} --data {{ds_truncated}}", 1, ["shard", "corrupt or truncated"],
     "{tmp}/runs-offline"),
    ("offline-data-corrupt-manifest", f"{OFFLINE} --data {{ds_badjson}}", 1, ["manifest.json", "not valid JSON"],
     "{tmp}/runs-offline"),
    ("data-info-missing", "data info {tmp}/nodata", 1, ["not a NavOL dataset"]),
    ("data-info-corrupt-manifest", "data info {ds_badjson}", 1, ["manifest.json", "not valid JSON"]),
    ("data-info-manifest-list", "data info {ds_list}", 1, ["manifest", "JSON object"]),
    ("data-info-wrong-kind", "data info {ds_kind}", 1, ["kind/schema"]),
    ("data-info-manifest-no-fields", "data info {ds_nofields}", 1, ["malformed dataset manifest", "fields"]),
    ("data-info-truncated-shard", "data info {ds_truncated}", 1, ["shard-", "corrupt or truncated"]),
    ("data-info-missing-shard", "data info {ds_noshard}", 1, ["shard", "missing"]),
    ("data-info-shape-mismatch", "data info {ds_shape}", 1, ["manifest says"]),
    # ---- benchmarks and episode files (exit 1) --------------------------------------------------
    ("eval-benchmark-missing", "bench eval --agent oracle --benchmark {tmp}/nob --out {tmp}/r", 1,
     ["no benchmark manifest"], "{tmp}/r"),
    ("eval-agent-unknown", "bench eval --agent wizard --benchmark {bench} --out {tmp}/r", 1, ["unknown agent"],
     "{tmp}/r"),
    ("eval-moved-episode", "bench eval --agent straight --benchmark {bench_moved} --out {tmp}/r", 1,
     ["episodes_hash", "changed"], "{tmp}/r"),
    ("verify-moved-episode", "bench verify {bench_moved}", 1, ["episodes_hash", "changed"]),
    ("verify-no-episode-hash", "bench verify {bench_nohash}", 1, ["no episodes_hash", "room"]),
    ("verify-episode-file-missing", "bench verify {bench_nofile}", 1, ["episode file does not exist"]),
    ("verify-episode-nan", "bench verify {bench_nan}", 1, ["NaN"]),
    ("verify-navdp-differs", "bench verify {bench_navdp}", 1, ["NavDP episodes differ"]),
    ("verify-scene-changed", "bench verify {bench_scene} --scene-source file", 1, ["does not match the manifest"]),
    ("verify-manifest-invalid-json", "bench verify {bench_badjson}", 1, ["manifest is not valid JSON"]),
    ("verify-manifest-unknown-field", "bench verify {bench_unknown}", 1, ["unknown manifest fields"]),
    ("verify-manifest-format", "bench verify {bench_format}", 1, ["format_version"]),
    ("verify-manifest-bad-hash", "bench verify {bench_badhash}", 1, ["episodes_hash must be a 64-hex"]),
    ("build-training-seed", "bench build --scenes home:3 --episodes 1 --out {tmp}/b2", 1,
     ["--allow-training-seeds", "held out"], "{tmp}/b2"),
    ("build-scene-spec-malformed", "bench build --scenes bogus:spec --out {tmp}/b2", 1, ["STYLE:SEED"]),
    ("build-duplicate-scenes", "bench build --scenes {room} {room} --out {tmp}/b2", 1, ["unique"]),
    ("import-episodes-shape", "bench import --scene {room} --episodes {eps_shape} --out {tmp}/bi", 1,
     ["shape", "(N, 7)"], "{tmp}/bi"),
    ("import-episodes-pickle", "bench import --scene {room} --episodes {eps_pickle} --out {tmp}/bi", 1,
     ["not a readable .npy"], "{tmp}/bi"),
    ("import-episodes-missing", "bench import --scene {room} --episodes {tmp}/none.npy --out {tmp}/bi", 1,
     ["does not exist"], "{tmp}/bi"),
    ("viz-episode-text", f"{VIZ} --episode 1,2,3", 1, ["--episode", "SX,SY,YAW,GX,GY"]),
    ("viz-episode-index", f"{VIZ} --episode {{eps_good}}:99", 1, ["--episode", "index '99'"]),
    # ---- results files (exit 1) -----------------------------------------------------------------
    ("report-spl-above-one", f"{REPORT} {{res_spl}}", 1, ["spl", "[0.0, 1.0]", "7.5", ":2:"], "{tmp}/report"),
    ("report-spl-nan", f"{REPORT} {{res_nan}}", 1, ["spl", "finite", "nan"], "{tmp}/report"),
    ("report-collisions-negative", f"{REPORT} {{res_coll}}", 1, ["collisions", ">= 0"]),
    ("report-success-garbage", f"{REPORT} {{res_succ}}", 1, ["success must be True/False"]),
    ("report-termination-unknown", f"{REPORT} {{res_term}}", 1, ["termination must be one of", "crashed"]),
    ("report-failure-with-spl", f"{REPORT} {{res_failspl}}", 1, ["failed episode has SPL 0"]),
    ("report-difficulty-unknown", f"{REPORT} {{res_diff}}", 1, ["difficulty must be one of", "extreme"]),
    ("report-length-negative", f"{REPORT} {{res_len}}", 1, ["path_length", ">= 0.0"]),
    ("report-empty-csv", f"{REPORT} {{res_empty}}", 1, ["no records"]),
    ("report-missing-column", f"{REPORT} {{res_nocol}}", 1, ["missing column", "spl_euclidean"]),
    ("report-two-agents", f"{REPORT} {{res_two}}", 1, ["one agent on one benchmark"]),
    ("report-bad-suffix", f"{REPORT} {{textfile}}", 1, [".csv or .json"]),
    ("report-missing-file", f"{REPORT} {{tmp}}/none.csv", 1, ["does not exist"]),
    ("report-json-invalid", f"{REPORT} {{res_badjson}}", 1, ["not valid JSON"]),
    ("report-json-format", f"{REPORT} {{res_format}}", 1, ["not a NavOL results file"]),
    ("report-json-no-records", f"{REPORT} {{res_norecs}}", 1, ["no records"]),
    ("report-json-record-not-object", f"{REPORT} {{res_recstr}}", 1, ["record 0 is not a JSON object"]),
    ("report-json-record-malformed", f"{REPORT} {{res_recmissing}}", 1, ["record 0 is malformed"]),
    ("report-json-infinite", f"{REPORT} {{res_inf}}", 1, ["record 0", "geodesic_length", "finite"]),
    ("report-json-meta-list", f"{REPORT} {{res_meta}}", 1, ['"meta" must be a JSON object']),
    ("compare-other-benchmark", "bench compare {res_a} {res_other_bench}", 1, ["different benchmarks"]),
    ("compare-other-episodes", "bench compare {res_a} {res_other_eps}", 1, ["different episodes"]),
]


# ------------------------------------------------------------------------------------------ fixtures
def _edit_csv(src: Path, dst: Path, column: str, value: str, drop: bool = False) -> str:
    import csv
    import io

    rows = list(csv.DictReader(io.StringIO(src.read_text())))
    if drop:
        for r in rows:
            r.pop(column)
    else:
        rows[0][column] = value
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    dst.write_text(buf.getvalue())
    return str(dst)


def _results(root: Path) -> dict[str, str]:
    from navol.bench.records import write_records
    from tests.bench.test_records_report import _synthetic

    a, b = _synthetic("a", 0.3, 1, n=6), _synthetic("b", 0.9, 2, n=6)
    f = {"res_a": str(write_records(root / "a.csv", a)), "res_b": str(write_records(root / "b.json", b))}
    csv_a = root / "a.csv"
    f["res_spl"] = _edit_csv(csv_a, root / "spl.csv", "spl", "7.5")
    f["res_nan"] = _edit_csv(csv_a, root / "nan.csv", "spl", "nan")
    f["res_coll"] = _edit_csv(csv_a, root / "coll.csv", "collisions", "-1")
    f["res_succ"] = _edit_csv(csv_a, root / "succ.csv", "success", "maybe")
    f["res_term"] = _edit_csv(csv_a, root / "term.csv", "termination", "crashed")
    f["res_diff"] = _edit_csv(csv_a, root / "diff.csv", "difficulty", "extreme")
    f["res_len"] = _edit_csv(csv_a, root / "len.csv", "path_length", "-2.0")
    f["res_nocol"] = _edit_csv(csv_a, root / "nocol.csv", "spl_euclidean", "", drop=True)
    f["res_two"] = _edit_csv(csv_a, root / "two.csv", "agent", "someone-else")
    failed = root / "failspl.csv"
    _edit_csv(csv_a, failed, "success", "False")
    f["res_failspl"] = _edit_csv(failed, failed, "spl", "0.5")
    (root / "empty.csv").write_text(",".join(["agent", "benchmark"]) + "\n")
    f["res_empty"] = str(root / "empty.csv")
    js = json.loads(Path(f["res_b"]).read_text())
    for name, data in (("badjson", None), ("format", {**js, "format_version": 99}), ("norecs", {**js, "records": []}),
                       ("recstr", {**js, "records": ["x"]}), ("meta", {**js, "meta": [1, 2]}),
                       ("recmissing", {**js, "records": [{"scene": "s0"}]}),
                       ("inf", {**js, "records": [{**js["records"][0], "geodesic_length": float("inf")}]}),
                       ("other_bench", {**js, "benchmark": "another-v9"})):
        p = root / f"{name}.json"
        p.write_text("{not json" if data is None else json.dumps(data))
        f[f"res_{name}"] = str(p)
    f["res_other_eps"] = str(write_records(root / "other-eps.csv", _synthetic("c", 0.5, 3, scenes=("s0", "s9"), n=6)))
    return f


def _policies(root: Path) -> dict[str, str]:
    f = {"policy": str(root / "pol")}
    shutil.copytree(TINY_POLICY, root / "pol")
    weights = (TINY_POLICY / "model.safetensors").read_bytes()
    cfg = json.loads((TINY_POLICY / "config.json").read_text())

    def variant(name: str, weights_bytes: bytes | None = weights, config: object = cfg, state: str | None = None):
        d = root / f"pol-{name}"
        shutil.copytree(TINY_POLICY, d)
        if weights_bytes is None:
            (d / "model.safetensors").unlink()
        else:
            (d / "model.safetensors").write_bytes(weights_bytes)
        (d / "config.json").write_text(config if isinstance(config, str) else json.dumps(config))
        if state is not None:
            (d / "training_state" / "state.json").write_text(state)
        f[f"pol_{name}"] = str(d)

    variant("corrupt", b"\x08\x00\x00\x00\x00\x00\x00\x00{garbage")
    variant("truncated", weights[: len(weights) // 2])
    variant("noweights", None)
    variant("badjson", config="{oops")
    variant("list", config="[1, 2]")
    variant("schema", config={**cfg, "schema_version": 99})
    variant("type", config={**cfg, "config": {**cfg["config"], "d_model": "32"}})
    variant("unknown", config={**cfg, "config": {**cfg["config"], "warp_drive": True}})
    variant("mismatch", config={**cfg, "config": {**cfg["config"], "d_model": 48}})
    variant("badstate", state="{truncated")
    return f


def _datasets(root: Path) -> dict[str, str]:
    from tests.train.test_offline import _dataset

    good = root / "ds"
    _dataset(good, steps=2, size=32)
    f = {"dataset": str(good)}
    manifest = json.loads((good / "manifest.json").read_text())
    shard = sorted(good.glob("shard-*.npz"))[0]

    def variant(name: str, manifest_text: str | None = None, shard_bytes: bytes | None = None, drop_shard=False):
        d = root / f"ds-{name}"
        shutil.copytree(good, d)
        if manifest_text is not None:
            (d / "manifest.json").write_text(manifest_text)
        if shard_bytes is not None:
            (d / shard.name).write_bytes(shard_bytes)
        if drop_shard:
            (d / shard.name).unlink()
        f[f"ds_{name}"] = str(d)

    data = shard.read_bytes()
    variant("truncated", shard_bytes=data[: len(data) // 2])
    variant("badjson", manifest_text='{"kind": ')
    variant("list", manifest_text="[]")
    variant("kind", manifest_text=json.dumps({**manifest, "kind": "images"}))
    variant("nofields", manifest_text=json.dumps({k: v for k, v in manifest.items() if k != "fields"}))
    variant("noshard", drop_shard=True)
    fields = {**manifest["fields"], "goal": {**manifest["fields"]["goal"], "shape": [3]}}
    variant("shape", manifest_text=json.dumps({**manifest, "fields": fields}))
    return f


def _benchmarks(root: Path, room) -> dict[str, str]:
    from navol.bench.benchmark import write_benchmark
    from navol.bench.episodes import EpisodeSet, load_episodes, save_episodes
    from navol.bench.manifest import BenchmarkManifest, EpisodeInfo, SceneEntry

    start = np.array([[1.0, 1.0, 0.0], [2.0, 4.5, 0.0], [4.5, 1.5, 0.0]])
    goal = np.array([[4.5, 4.5, 0.0], [4.5, 2.0, 0.0], [1.5, 4.0, 0.0]])
    eps = EpisodeSet(start, goal, np.zeros(3))
    infos = [EpisodeInfo("room", i, 2, 5.0, float(np.hypot(*(goal[i, :2] - start[i, :2]))), "easy")
             for i in range(3)]
    m = BenchmarkManifest("bad-inputs", "1", [SceneEntry("room", room.content_hash(), path="scenes/room.npz")],
                          infos, 0.25, 0.8, camera={"width": 16, "height": 16, "hfov_deg": 67.78,
                                                    "mount_height": 0.3, "pitch_deg": 0.0})
    good = root / "bench"
    write_benchmark(good, m, {"room": eps}, {"room": room})
    f = {"bench": str(good)}
    navol = Path("episodes/navol/room/sample_3.npy")
    navdp = Path("episodes/navdp/room_start_goal_pairs.npy")

    def variant(name: str):
        d = root / f"bench-{name}"
        shutil.copytree(good, d)
        f[f"bench_{name}"] = str(d)
        return d

    d = variant("moved")
    for rel, layout in ((navol, "navol"), (navdp, "navdp")):
        moved = load_episodes(d / rel, layout)
        moved.start[0, 0] += 0.25
        save_episodes(d / rel, moved, layout)
    man = json.loads((good / "manifest.json").read_text())
    d = variant("nohash")
    (d / "manifest.json").write_text(json.dumps({**man, "scenes": [{**s, "episodes_hash": ""} for s in man["scenes"]]}))
    (variant("nofile") / navol).unlink()
    d = variant("nan")
    arr = np.load(d / navol)
    arr[1, 3] = np.nan
    np.save(d / navol, arr)
    d = variant("navdp")
    arr = np.load(d / navdp)
    arr[2, 4] += 0.1
    np.save(d / navdp, arr)
    changed = make_room(size=6.5)
    changed.save(variant("scene") / "scenes" / "room.npz")
    (variant("badjson") / "manifest.json").write_text("{")
    (variant("unknown") / "manifest.json").write_text(json.dumps({**man, "colour": "blue"}))
    (variant("format") / "manifest.json").write_text(json.dumps({**man, "format_version": 7}))
    (variant("badhash") / "manifest.json").write_text(
        json.dumps({**man, "scenes": [{**s, "episodes_hash": "xyz"} for s in man["scenes"]]}))
    np.save(root / "eps-good.npy", eps.to_array("navol"))
    np.save(root / "eps-shape.npy", np.zeros((3, 4)))
    np.save(root / "eps-pickle.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)
    f.update(eps_good=str(root / "eps-good.npy"), eps_shape=str(root / "eps-shape.npy"),
             eps_pickle=str(root / "eps-pickle.npy"))
    return f


def _runs(root: Path, f: dict[str, str]) -> dict[str, str]:
    from navol.config import to_dict
    from navol.train.config import OfflineConfig, OnlineConfig

    def run(name: str, kind: str, config: object) -> str:
        d = root / f"run-{name}"
        d.mkdir()
        (d / "config.json").write_text(config if isinstance(config, str) else
                                       json.dumps({"kind": kind, "config": config}))
        return str(d)

    online = to_dict(OnlineConfig())
    out = {"run_badjson": run("badjson", "online", "{"),
           "run_offline": run("offline", "offline", to_dict(OfflineConfig())),
           "run_type": run("type", "online", {**online, "num_envs": "4"})}
    corrupt = Path(run("corrupt", "offline", to_dict(OfflineConfig(data=f["dataset"]))))
    for it in (2, 4):
        shutil.copytree(f["pol_truncated"], corrupt / "checkpoints" / f"iter-{it:06d}")
    out["run_corrupt"] = str(corrupt)
    return out


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, str]:
    from navol.scenes import Level, MeshBuilder
    from tests.conftest import FLOOR

    root = tmp_path_factory.mktemp("bad-inputs")
    room = make_room()
    f = {"tmp": str(root / "work"), "room": str(room.save(root / "room.npz"))}
    (root / "work").mkdir()
    b = MeshBuilder()
    b.add_box((0, 0, -0.05), (2000, 2000, 0), FLOOR)
    f["huge"] = str(b.build([Level("0", 0.0, -0.05, 2.5, (0.0, 0.0, 2000.0, 2000.0))], {"name": "km"})
                    .save(root / "huge.npz"))
    (root / "garbage.npz").write_bytes(b"PK\x03\x04 this is not a zip archive")
    data = (root / "room.npz").read_bytes()
    (root / "truncated.npz").write_bytes(data[: len(data) // 3])
    (root / "empty.npz").write_bytes(b"")
    (root / "notes").write_text("not a scene\n")
    (root / "scene.xyz").write_text("1 2 3\n")
    f.update(garbage_npz=str(root / "garbage.npz"), truncated_npz=str(root / "truncated.npz"),
             empty_npz=str(root / "empty.npz"), textfile=str(root / "notes"), xyz=str(root / "scene.xyz"))
    f.update(_results(root))
    f.update(_policies(root))
    f.update(_datasets(root))
    f.update(_benchmarks(root, room))
    f.update(_runs(root, f))
    return f


# ------------------------------------------------------------------------------------------ tests
def _run(argv: list[str]) -> int:
    try:
        return main(["-q", *argv])
    except SystemExit as e:  # argparse: exit 2 with its usage message
        return int(e.code) if isinstance(e.code, int) else 1


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_bad_input_is_refused_with_a_clear_message(case, files, capsys):
    name, argv, rc, words, *absent = case
    args = shlex.split(argv.format(**files))
    with single_torch_thread():
        code = _run(args)  # any other exception fails the test: a traceback
    out, err = capsys.readouterr()
    text = err + out
    assert code == rc, f"{name}: exit code {code}, expected {rc}; output:\n{text[-1500:]}"
    assert "Traceback" not in text
    missing = [w for w in words if w.lower() not in text.lower()]
    assert not missing, f"{name}: message lacks {missing}:\n{text[-1500:]}"
    for path in absent:
        assert not Path(path.format(**files)).exists(), f"{name}: left {path.format(**files)} behind"


def test_the_table_holds_over_100_distinct_bad_inputs():
    names = [c[0] for c in CASES]
    inputs = [c[1] for c in CASES]
    assert len(set(names)) == len(names) and len(set(inputs)) == len(inputs)
    assert len(CASES) >= 100
    assert {c[2] for c in CASES} == {1, 2}  # never 0: no bad input is accepted
