"""Records as rows (usvgnc._rows): Python and compiled sides agree, exactly."""

from typing import NamedTuple

import numba
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from usvgnc._rows import (
    compiled_leaf_count,
    leaf_count,
    load_row,
    record_from_row,
    row_of,
    store_row,
)
from usvgnc.sim.scenario import parse_scenario
from usvgnc.sim.simulate import build_sim


class Inner(NamedTuple):
    flag: bool
    count: int
    value: float
    table: np.ndarray  # opaque: comes from the template


class Outer(NamedTuple):
    a: float
    inner: Inner
    pair: tuple
    b: int


@numba.njit
def _roundtrip(row, template, out):
    rec = load_row(row, template)
    store_row(rec, out)
    return rec


TABLE = np.arange(3.0)
TEMPLATE = Outer(0.0, Inner(False, 0, 0.0, TABLE), (0.0, 0), 0)
FINITE = st.floats(allow_nan=False, allow_infinity=False, width=64)
EXACT_INT = st.integers(min_value=-(2**53), max_value=2**53)


@settings(max_examples=60, deadline=None)
@given(FINITE, st.booleans(), EXACT_INT, FINITE, FINITE, EXACT_INT, EXACT_INT)
def test_record_row_record_is_the_identity(a, flag, count, value, p0, p1, b):
    rec = Outer(a, Inner(flag, count, value, TABLE), (p0, p1), b)
    row = np.array(row_of(rec))
    assert row.size == leaf_count(rec) == 7
    again = record_from_row(row, TEMPLATE)
    assert (again.a, again.pair, again.b) == (a, (p0, p1), b)
    assert again.inner[:3] == (flag, count, value) and again.inner.table is TABLE
    out = np.full(row.size, np.nan)
    back = _roundtrip(row, TEMPLATE, out)
    assert np.array_equal(out, row)
    assert back.a == a and back.b == b and back.pair == (p0, p1)
    assert back.inner.flag is flag and back.inner.count == count
    assert back.inner.value == value
    assert back.inner.table is not None and np.array_equal(back.inner.table, TABLE)


def test_python_and_compiled_layouts_agree_on_the_simulator_records():
    sp, _, state, _ = build_sim(parse_scenario({"path": {"kind": "bell"}}))
    for rec in (sp, state):
        assert leaf_count(rec) == compiled_leaf_count(numba.typeof(rec))
        row = np.array(row_of(rec))
        assert np.array_equal(np.array(row_of(record_from_row(row, rec))), row)


def test_a_row_of_the_wrong_width_is_refused():
    with pytest.raises(ValueError, match="7 scalar leaves"):
        record_from_row(np.zeros(6), TEMPLATE)
