"""Command-line overrides of a YAML document (``--set KEY=VALUE``): applied before validation, and every problem
they cause names the flag rather than a line of the file."""

from __future__ import annotations

import pytest

from interfaces.config_source import ConfigError, loads

DOC = "name: m\nsafety:\n  cbf: true\n  delta: 0.6\nsteps:\n  - wait: {seconds: 1}\n"


def test_an_override_replaces_a_value_adds_a_key_and_reaches_into_lists():
    src = loads(DOC, "m.yaml").with_overrides(["safety.cbf=false", "safety.k1=2.5", "steps.0.wait.seconds=3",
                                               "controllers.payload=vmpc"])  # fmt: skip
    assert src.data["safety"] == {"cbf": False, "delta": 0.6, "k1": 2.5}
    assert src.data["steps"][0]["wait"]["seconds"] == 3 and src.data["controllers"] == {"payload": "vmpc"}
    assert loads(DOC, "m.yaml").data["safety"]["cbf"] is True  # the source itself is untouched


def test_a_problem_in_an_overridden_value_names_the_flag_and_others_keep_their_line():
    src = loads(DOC, "m.yaml").with_overrides(["safety.delta=-1"])
    assert (
        str(src.problem(("safety", "delta"), "must be positive"))
        == "--set safety.delta=-1: safety.delta: must be positive"
    )
    assert str(src.problem(("safety", "cbf"), "x")).startswith("m.yaml:3:8: safety.cbf")


@pytest.mark.parametrize(
    ("assignment", "message"),
    [("nokey", "expected KEY=VALUE"), ("=1", "expected KEY=VALUE"), ("a..b=1", "expected KEY=VALUE"),
     ("steps.5.wait=1", "no item 5 in the list at steps (1 items)"), ("name.first=1", "name is a value"),
     ("safety.delta=[1", "the value is no YAML")],
)  # fmt: skip
def test_a_bad_assignment_is_refused_with_its_reason(assignment, message):
    with pytest.raises(ConfigError) as err:
        loads(DOC, "m.yaml").with_overrides([assignment])
    (problem,) = err.value.problems
    assert str(problem).startswith(f"--set {assignment}") and message in str(problem), problem
