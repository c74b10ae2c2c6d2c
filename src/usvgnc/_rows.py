"""Records as rows of numbers: nested NamedTuples of scalars <-> float64 arrays.

The batched simulator keeps its per-vehicle parameters, states and results as 2-D float64
arrays (one row per vehicle) rather than containers of records: building a container
element by element from Python costs about a hundred microseconds per record, a row costs
a few. A record's *scalar leaves* (bool, int, float), taken depth-first through its nested
tuples, are the row; every other leaf (an array, a string) is *opaque* and comes from a
template record instead.

- :func:`row_of` (Python) and :func:`store_row` (compiled): record -> row;
- :func:`load_row` (compiled) and :func:`record_from_row` (Python): row + template -> record.

Integers travel exactly up to 2**53; booleans as 0.0 / 1.0.
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np
from llvmlite import ir
from numba.core import cgutils, types
from numba.extending import intrinsic

__all__ = ["leaf_count", "load_row", "record_from_row", "row_of", "store_row"]


# ------------------------------------------------------------------------ Python side


_SCALARS = (bool, int, float, np.bool_, np.integer, np.floating)
_FAST_SCALARS = frozenset({bool, int, float, np.float64, np.int64, np.bool_})


def _is_scalar(value: Any) -> bool:
    return type(value) in _FAST_SCALARS or isinstance(value, _SCALARS)


def _leaves(rec: tuple, out: list) -> None:
    for item in rec:
        if type(item) in _FAST_SCALARS:
            out.append(float(item))
        elif isinstance(item, tuple):
            _leaves(item, out)
        elif isinstance(item, _SCALARS):
            out.append(float(item))


def row_of(rec: Any) -> list[float]:
    """The scalar leaves of ``rec``, depth-first, as floats (opaque leaves skipped)."""
    if not isinstance(rec, tuple):
        return [float(rec)] if _is_scalar(rec) else []
    out: list[float] = []
    _leaves(rec, out)
    return out


def leaf_count(rec: Any) -> int:
    """Number of scalar leaves of ``rec``: the width of its row."""
    return len(row_of(rec))


def _rebuild(template: Any, row, pos: int) -> tuple[Any, int]:
    if isinstance(template, tuple):
        items = []
        for item in template:
            value, pos = _rebuild(item, row, pos)
            items.append(value)
        return (type(template)(*items) if hasattr(template, "_fields")
                else tuple(items)), pos
    if isinstance(template, bool | np.bool_):
        return bool(row[pos] != 0.0), pos + 1
    if isinstance(template, int | np.integer):
        return int(row[pos]), pos + 1
    if _is_scalar(template):
        return float(row[pos]), pos + 1
    return template, pos


def record_from_row(row, template: Any) -> Any:
    """``template`` with its scalar leaves replaced by ``row`` (inverse of :func:`row_of`)."""
    width = leaf_count(template)
    if len(row) != width:
        raise ValueError(f"record_from_row: row of {len(row)} values for a record of "
                         f"{width} scalar leaves")
    return _rebuild(template, row, 0)[0]


# ---------------------------------------------------------------------- compiled side


def _scalar_type(ty) -> bool:
    return isinstance(ty, types.Boolean | types.Integer | types.Float)


def _count(ty) -> int:
    if isinstance(ty, types.BaseTuple):
        return sum(_count(t) for t in ty.types)
    return 1 if _scalar_type(ty) else 0


def _check_row_type(row_ty, fn: str) -> None:
    if not (isinstance(row_ty, types.Array) and row_ty.ndim == 1
            and row_ty.dtype == types.float64):
        raise TypeError(f"{fn}: the row must be a 1-D float64 array, got {row_ty}")


def _element_ptr(context, builder, row_ty, row, index: int):
    data = context.make_array(row_ty)(context, builder, row).data
    return cgutils.gep(builder, data, index)


@intrinsic
def load_row(typingctx, row, template):
    """``template`` (a nested tuple record) with its scalar leaves read from ``row``
    (1-D float64, at least as long as the record's leaf count; not checked here)."""
    _check_row_type(row, "load_row")

    def codegen(context, builder, sig, args):
        row_ty, tpl_ty = sig.args
        row_val, tpl_val = args
        pos = [0]

        def build(ty, val):
            if isinstance(ty, types.BaseTuple):
                out = cgutils.get_null_value(context.get_value_type(ty))
                for i, item_ty in enumerate(ty.types):
                    item = build(item_ty, builder.extract_value(val, i))
                    out = builder.insert_value(out, item, i)
                return out
            if not _scalar_type(ty):
                if context.enable_nrt:
                    context.nrt.incref(builder, ty, val)
                return val
            x = builder.load(_element_ptr(context, builder, row_ty, row_val, pos[0]))
            pos[0] += 1
            if isinstance(ty, types.Boolean):
                return builder.fcmp_unordered("!=", x, ir.Constant(x.type, 0.0))
            return context.cast(builder, x, types.float64, ty)

        return build(tpl_ty, tpl_val)

    return template(row, template), codegen


@intrinsic
def store_row(typingctx, rec, row):
    """Write the scalar leaves of ``rec`` into ``row`` (1-D float64, long enough)."""
    _check_row_type(row, "store_row")

    def codegen(context, builder, sig, args):
        rec_ty, row_ty = sig.args
        rec_val, row_val = args
        pos = [0]

        def walk(ty, val):
            if isinstance(ty, types.BaseTuple):
                for i, item_ty in enumerate(ty.types):
                    walk(item_ty, builder.extract_value(val, i))
            elif _scalar_type(ty):
                x = context.cast(builder, val, ty, types.float64)
                builder.store(x, _element_ptr(context, builder, row_ty, row_val, pos[0]))
                pos[0] += 1

        walk(rec_ty, rec_val)
        return context.get_dummy_value()

    return types.none(rec, row), codegen


def compiled_leaf_count(numba_type) -> int:
    """Scalar leaves of a numba record type (what :func:`load_row` reads)."""
    return _count(numba_type)


if numba.config.DISABLE_JIT:  # the kernels run as Python: so must the row transfers
    def load_row(row, template):
        return record_from_row(row[:leaf_count(template)], template)

    def store_row(rec, row):
        values = row_of(rec)
        row[:len(values)] = values
