"""Property tests of the readers of user-written files: whatever a profile or a participant
file holds, reading it succeeds or raises a one-line UserError, never another exception.

Bounded for the suite: about 50 examples per property, no deadline (the first example
imports the stages' configuration modules).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pipeline.profiles import SECTIONS, build_config, check_profile, section_schema
from study.errors import UserError

REPO = Path(__file__).parents[1]
QUICK = json.loads((REPO / "pipeline" / "profiles" / "quick.json").read_text())
FUZZ = settings(max_examples=50, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])

# JSON-like values: what a user can write in a JSON file (and NaN, which Python writes)
scalars = (st.none() | st.booleans() | st.integers(min_value=-10**30, max_value=10**30)
           | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=12))
json_values = st.recursive(scalars, lambda inner: st.lists(inner, max_size=4)
                           | st.dictionaries(st.text(max_size=12), inner, max_size=4),
                           max_leaves=12)
section_names = st.sampled_from(sorted(SECTIONS))


def _only_user_errors(call) -> None:
    try:
        call()
    except UserError as exc:
        assert "\n" not in str(exc), str(exc)


def _paths(node, prefix=()):
    """Every key path of a nested dict/list (the places a fuzzed value can go)."""
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, (*prefix, i))


def _replace(node, path, value):
    if not path:
        return value
    node = json.loads(json.dumps(node))
    target = node
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = value
    return node


@FUZZ
@given(section=section_names, data=st.dictionaries(st.text(max_size=16), json_values,
                                                   max_size=6))
def test_build_config_of_any_dict_succeeds_or_is_a_user_error(section, data):
    _only_user_errors(lambda: build_config(section_schema(section), data, f"fuzz: {section}"))


@FUZZ
@given(section=section_names, where=st.integers(min_value=0, max_value=10**6),
       value=json_values)
def test_a_real_section_with_one_value_replaced_succeeds_or_is_a_user_error(section, where,
                                                                            value):
    base = QUICK[section]
    paths = list(_paths(base))[1:]
    data = _replace(base, paths[where % len(paths)], value)
    if not isinstance(data, dict):
        data = {"x": data}
    _only_user_errors(lambda: build_config(section_schema(section), data, f"fuzz: {section}"))


@FUZZ
@given(blob=st.binary(max_size=300))
def test_a_profile_file_of_any_bytes_succeeds_or_is_a_user_error(tmp_path, blob):
    path = tmp_path / "prof.json"
    path.write_bytes(blob)
    _only_user_errors(lambda: check_profile(str(path)))


@FUZZ
@given(doc=st.dictionaries(section_names | st.text(max_size=8), json_values, max_size=4))
def test_a_profile_of_any_json_succeeds_or_is_a_user_error(tmp_path, doc):
    path = tmp_path / "prof.json"
    path.write_text(json.dumps(doc))
    _only_user_errors(lambda: check_profile(str(path)))


# ----------------------------------------------------------------------------- participants

TRIALS_HEADER = "task,mapping,attempt,outcome,duration_s"
cells = st.sampled_from(["1", "2", "5", "6", "0", "-1", "1.5", "NA-PM", "TPS-PM", "success",
                         "fail", "", "nan", "inf", "1e3", "1_0", "\u0661", "\uff11", " 3 ",
                         '"1,2"', "Q1", "Q2", "x"]) | st.text(max_size=6)
rows = st.lists(st.lists(cells, min_size=3, max_size=6), max_size=8)


@FUZZ
@given(header=st.sampled_from([TRIALS_HEADER, "mapping,question,answer", "task,mapping"]),
       body=rows)
def test_participant_csv_of_any_cells_succeeds_or_is_a_user_error(tmp_path, header, body):
    from study.schema import read_likert, read_trials

    path = tmp_path / "f.csv"
    path.write_text(header + "\n" + "\n".join(",".join(r) for r in body) + "\n",
                    encoding="utf-8")
    _only_user_errors(lambda: read_trials(path))
    _only_user_errors(lambda: read_likert(path))


@FUZZ
@given(blob=st.binary(max_size=300))
def test_participant_files_of_any_bytes_succeed_or_are_user_errors(tmp_path, blob):
    from study.schema import read_likert, read_participant_json, read_trials

    for name, read in (("trials.csv", read_trials), ("likert.csv", read_likert),
                       ("participant.json", read_participant_json)):
        path = tmp_path / name
        path.write_bytes(blob)
        _only_user_errors(lambda: read(path))  # noqa: B023 - called at once


@FUZZ
@given(doc=st.dictionaries(st.sampled_from(["schema_version", "id", "source", "provenance",
                                            "mapping_order", "free_text", "calibration",
                                            "notes"]) | st.text(max_size=6),
                           json_values, max_size=6))
def test_participant_json_of_any_fields_succeeds_or_is_a_user_error(tmp_path, doc):
    from study.schema import read_participant_json

    path = tmp_path / "participant.json"
    path.write_text(json.dumps(doc))
    _only_user_errors(lambda: read_participant_json(path))


@pytest.mark.parametrize("section", sorted(SECTIONS))
def test_the_quick_profile_sections_pass(section):
    build_config(section_schema(section), QUICK[section], section)
