"""The Examples sections of ``model/`` run as tests (the style guide's doctests).

Equivalent to ``pytest --doctest-modules model``, but part of the default run whatever paths
pytest is given: one test per module, failing with the doctest report.
"""

import doctest
import importlib
import pkgutil

import pytest

import model

#: Output comparisons tolerate whitespace differences; floats are rounded in the examples.
FLAGS = doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS

MODULES = sorted(
    name for _, name, _ in pkgutil.walk_packages(model.__path__, "model.")
    if not name.endswith("__main__")
)


def _examples(module) -> list[doctest.DocTest]:
    return [t for t in doctest.DocTestFinder().find(module) if t.examples]


@pytest.mark.parametrize("name", MODULES)
def test_doctests(name):
    module = importlib.import_module(name)
    runner = doctest.DocTestRunner(optionflags=FLAGS)
    report: list[str] = []
    for test in _examples(module):
        runner.run(test, out=report.append)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, "".join(report)


def test_the_doctests_are_found():
    """A guard against an empty parametrization: the package holds dozens of examples."""
    count = sum(len(t.examples) for name in MODULES
                for t in _examples(importlib.import_module(name)))
    assert count >= 60, count
