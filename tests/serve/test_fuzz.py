"""Property-based fuzzing of the native endpoint: no input ever gets a 5xx.

Three generators, each with a bounded number of examples (derandomised, so runs
are reproducible): requests drawn from the endpoint's own OpenAPI schema (a
small JSON-schema -> strategy translation of the subset pydantic emits, because
hypothesis-jsonschema 0.23 does not work with this hypothesis), structurally valid requests with adversarial shapes and
values (tiny/odd images, inf/huge/negative depth, wrong batch sizes), and a valid
request with one field replaced by arbitrary JSON or deleted.
"""

from __future__ import annotations

import base64
import json

import httpx
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from navol.serve.client import NativeClient

from .conftest import INTR, frames

FUZZ = settings(max_examples=25, deadline=None, derandomize=True, database=None,
                suppress_health_check=list(HealthCheck))


def from_schema(schema: dict) -> st.SearchStrategy:
    """Values valid for a pydantic-style JSON schema (object/array/anyOf/enum/const, scalar bounds, patterns)."""
    if "enum" in schema:
        return st.sampled_from(schema["enum"])
    if "const" in schema:
        return st.just(schema["const"])
    if "anyOf" in schema:
        return st.one_of([from_schema(s) for s in schema["anyOf"]])
    kind = schema.get("type")
    if kind == "object":
        props = schema.get("properties", {})
        required = set(schema.get("required", ()))
        return st.fixed_dictionaries({k: from_schema(v) for k, v in props.items() if k in required},
                                     optional={k: from_schema(v) for k, v in props.items() if k not in required})
    if kind == "array":
        items = from_schema(schema.get("items", {})) if schema.get("items") else json_scalars
        return st.lists(items, min_size=schema.get("minItems", 0), max_size=min(schema.get("maxItems", 4), 4))
    if kind == "integer":
        return st.integers(schema.get("minimum", schema.get("exclusiveMinimum", -2 ** 40 - 1) + 1),
                           schema.get("maximum", schema.get("exclusiveMaximum", 2 ** 40 + 1) - 1))
    if kind == "number":
        lo = schema.get("minimum", schema.get("exclusiveMinimum"))
        return st.floats(min_value=lo, exclude_min="exclusiveMinimum" in schema, allow_nan=False,
                         max_value=schema.get("maximum"))
    if kind == "string":
        return st.from_regex(schema["pattern"], fullmatch=True) if "pattern" in schema else st.text(max_size=12)
    if kind == "boolean":
        return st.booleans()
    if kind == "null":
        return st.none()
    return json_scalars


json_scalars = st.none() | st.booleans() | st.integers(-1000, 1000) | st.floats(allow_nan=False) | st.text(max_size=6)


def _inline(node, components):
    """The schema with every local $ref replaced by its definition."""
    if isinstance(node, dict):
        if "$ref" in node:
            return _inline(components[node["$ref"].rsplit("/", 1)[-1]], components)
        return {k: _inline(v, components) for k, v in node.items()}
    if isinstance(node, list):
        return [_inline(v, components) for v in node]
    return node


@pytest.fixture(scope="module")
def http(server):
    with httpx.Client(base_url=server.url, timeout=120) as client:
        yield client


@pytest.fixture(scope="module")
def plan_schema(http):
    api = http.get("/openapi.json").json()
    body = api["paths"]["/v1/plan"]["post"]["requestBody"]["content"]["application/json"]["schema"]
    return _inline(body, api["components"]["schemas"])


def _post(http, body) -> httpx.Response:
    # json.dumps writes NaN/Infinity (non-standard JSON some clients emit): the server must cope
    r = http.post("/v1/plan", content=json.dumps(body), headers={"content-type": "application/json"})
    assert r.status_code < 500, r.text[:500]
    if r.status_code == 200:
        traj = np.asarray(r.json()["trajectory"])
        assert traj.ndim == 3 and traj.shape[1:] == (24, 3) and np.isfinite(traj).all()
    else:
        assert r.status_code in (409, 413, 422) and r.json()["error"], r.text[:300]
    return r


def _good(http) -> None:
    rgb, depth = frames(1)
    body = NativeClient.request(rgb, depth, INTR, "point", [[1.0, 0.0]], num_samples=2, steps=2, session="fuzz-ok")
    assert http.post("/v1/plan", json=body).status_code == 200


def test_schema_generated_requests_never_5xx(http, plan_schema):
    @FUZZ
    @given(from_schema(plan_schema))
    def run(body):
        _post(http, body)
    run()
    _good(http)


def _array(arr, dtype) -> dict:
    return {"shape": list(arr.shape), "dtype": dtype, "data": base64.b64encode(arr.astype(dtype).tobytes()).decode()}


depth_values = st.sampled_from([0.0, 0.05, 1.0, 4.9, 5.5, 19.0, 25.0, 1e6, -1.0, float("inf"), float("nan")])


@st.composite
def adversarial(draw):
    b = draw(st.integers(1, 2))
    h, w = draw(st.integers(1, 12)), draw(st.integers(1, 12))
    rng = np.random.default_rng(draw(st.integers(0, 2 ** 16)))
    rgb = rng.integers(0, 256, (b, h, w, 3), dtype=np.uint8)
    depth = rng.uniform(0.2, 4.0, (b, h, w)).astype(np.float32)
    depth.flat[:draw(st.integers(0, depth.size))] = draw(depth_values)
    gtype = draw(st.sampled_from(["point", "none", "pixel", "image"]))
    nb = draw(st.sampled_from([b, b, b, b + 1]))  # sometimes a goal batch that does not match
    coord = st.floats(-1e4, 1e4, allow_nan=False)
    goal = {"type": gtype, "frame": draw(st.sampled_from(["base", "base", "world"]))}
    if gtype in ("point", "pixel"):
        goal[gtype] = draw(st.lists(st.lists(coord, min_size=2, max_size=2), min_size=nb, max_size=nb))
    if gtype == "image":
        goal["image"] = _array(rng.integers(0, 256, (nb, h, w, 3)), "uint8")
    if goal["frame"] == "world" and draw(st.booleans()):
        goal["base_pose"] = draw(st.lists(st.lists(coord, min_size=3, max_size=3), min_size=nb, max_size=nb))
    body = {"session": f"fuzz-{b}-{h}-{w}", "rgb": _array(rgb, "uint8"), "depth": _array(depth, "float32"),
            "goal": goal, "intrinsics": {"fx": draw(st.floats(0.1, 1e4)), "fy": draw(st.floats(0.1, 1e4)),
                                         "cx": draw(st.floats(-5, 20)), "cy": draw(st.floats(-5, 20))},
            "depth_unit": draw(st.sampled_from(["m", "m", "mm"])), "sampler": draw(st.sampled_from(["ddpm", "ddim"])),
            "steps": draw(st.integers(1, 12)), "num_samples": draw(st.integers(1, 3)),
            "reset": draw(st.lists(st.booleans(), min_size=b, max_size=b + 1)),
            "seed": draw(st.integers(0, 2 ** 40))}
    return body


def test_adversarial_valid_looking_requests_never_5xx(http):
    codes = []

    @FUZZ
    @given(adversarial())
    def run(body):
        codes.append(_post(http, body).status_code)
    run()
    assert 200 in codes and 422 in codes, codes  # the generator reaches both the model and the checks
    _good(http)


json_leaves = st.none() | st.booleans() | st.integers(-2 ** 70, 2 ** 70) | st.floats() | st.text(max_size=8)
json_values = st.recursive(json_leaves,
                           lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=5), inner,
                                                                                        max_size=3), max_leaves=8)


def _paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, prefix + (k,))


def test_mutated_requests_never_5xx(http):
    rgb, depth = frames(2)
    base = NativeClient.request(rgb, depth, INTR, "point", np.ones((2, 2)), num_samples=2, steps=2, session="mut",
                                reset=[True, False])
    paths = [p for p in _paths(base) if p]

    @FUZZ
    @given(st.sampled_from(paths), json_values, st.booleans())
    def run(path, value, delete):
        import copy
        body = copy.deepcopy(base)
        node = body
        for k in path[:-1]:
            node = node[k]
        if delete:
            del node[path[-1]]
        else:
            node[path[-1]] = value
        _post(http, body)
    run()
    _good(http)
