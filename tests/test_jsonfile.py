"""read_json: parsed content, or the caller's error naming the file, what it is and the hint."""

import pytest

from navol.errors import ConfigError, InputError
from navol.jsonfile import read_json


def test_reads_json_and_names_the_file_when_it_is_not(tmp_path):
    good = tmp_path / "good.json"
    good.write_text('{"a": [1, 2]}')
    assert read_json(good, InputError) == {"a": [1, 2]}
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ConfigError, match=r"bad\.json: not valid JSON \(") as ei:
        read_json(bad, ConfigError)
    assert ei.value.__cause__ is None
    with pytest.raises(InputError, match=r"bad\.json: dataset manifest is not valid JSON \(.*\); re-collect$"):
        read_json(bad, InputError, "dataset manifest", "; re-collect")
    binary = tmp_path / "binary.json"
    binary.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(InputError, match="manifest is not valid JSON"):
        read_json(binary, InputError, "manifest")
