"""Explicit lane vectors for the compiled kernels: the same float64 operation on W consecutive lanes.

numba leaves the kernels' batch loops scalar (LLVM fully unrolls the fixed-width loops before its
loop vectoriser, and numba turns the SLP vectoriser off), so the kernels say what they mean: a
:class:`LaneVector` is an LLVM ``<W x double>`` loaded from W consecutive elements of an array, and
``+``, ``-``, ``*``, ``/``, ``<``, ``>`` and :func:`floor` act lane by lane. Every lane rounds exactly
as the scalar operation does (IEEE-754, no fused multiply-add, no reassociation), so a recording's
numbers do not depend on the width it is computed with: the kernels run their whole vectors at width
4 and the lanes left over at width 1 through one body. :func:`sin_cos` is built from these
operations (so it too gives the same bits at every width); libm's scalar sine, which it replaces in
the kinematic time and the sensors' carrier angle, cost about 9 times as much per lane.

The width comes from a tuple argument's length (``(0, 0, 0, 0)``: width 4), a compile-time constant.
Loads and stores are unchecked, like numba's own indexing: the caller keeps ``i + W`` within the array.
"""

from __future__ import annotations

import math
import operator

import numba
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.core.datamodel.models import PrimitiveModel
from numba.extending import intrinsic, overload, register_model

WIDE = 4
"""Lanes of the wide vector the kernels use (AVX2: 4 doubles; narrower hardware splits it)."""


class LaneVector(types.Type):
    """``width`` float64 lanes (an LLVM ``<width x double>``)."""

    def __init__(self, width: int):
        self.width = width
        super().__init__(name=f"LaneVector({width})")


class LaneMask(types.Type):
    """``width`` booleans from a lane-wise comparison (an LLVM ``<width x i1>``)."""

    def __init__(self, width: int):
        self.width = width
        super().__init__(name=f"LaneMask({width})")


@register_model(LaneVector)
class _LaneVectorModel(PrimitiveModel):
    def __init__(self, dmm, fe_type):
        super().__init__(dmm, fe_type, ir.VectorType(ir.DoubleType(), fe_type.width))


@register_model(LaneMask)
class _LaneMaskModel(PrimitiveModel):
    def __init__(self, dmm, fe_type):
        super().__init__(dmm, fe_type, ir.VectorType(ir.IntType(1), fe_type.width))


def lane_count(lanes) -> int:
    """W of a width tuple (at typing time)."""
    if not isinstance(lanes, types.BaseTuple) or len(lanes) < 1:
        raise TypeError(f"the width is given as a non-empty tuple, got {lanes}")
    return len(lanes)


def _element_pointer(context, builder, array_type, array, index, element_type):
    data = context.make_array(array_type)(context, builder, array).data
    return builder.bitcast(builder.gep(data, [index]), element_type.as_pointer())


@intrinsic
def load(typingctx, array, index, lanes):
    """Lanes ``array[index : index + W]`` of a float64 array, W = ``len(lanes)``."""
    if not (isinstance(array, types.Array) and array.dtype == types.float64):
        return None
    vector = LaneVector(lane_count(lanes))

    def codegen(context, builder, sig, args):
        llvm_type = context.get_value_type(vector)
        index = context.cast(builder, args[1], sig.args[1], types.uint64)
        return builder.load(
            _element_pointer(context, builder, sig.args[0], args[0], index, llvm_type), align=8
        )

    return vector(array, index, lanes), codegen


@intrinsic
def store(typingctx, array, index, value):
    """``array[index : index + W] = value`` (a float64 array)."""
    if not (
        isinstance(array, types.Array) and array.dtype == types.float64 and isinstance(value, LaneVector)
    ):
        return None

    def codegen(context, builder, sig, args):
        index = context.cast(builder, args[1], sig.args[1], types.uint64)
        pointer = _element_pointer(context, builder, sig.args[0], args[0], index, args[2].type)
        builder.store(args[2], pointer, align=8)
        return context.get_dummy_value()

    return types.none(array, index, value), codegen


@intrinsic
def store_sign(typingctx, array, index, positive, negative):
    """``array[index : index + W]`` (int64) = 1 where ``positive``, else -1 where ``negative``, else 0."""
    if not (isinstance(array, types.Array) and array.dtype == types.int64 and isinstance(positive, LaneMask)):
        return None

    def codegen(context, builder, sig, args):
        width = sig.args[2].width
        ints = ir.VectorType(ir.IntType(64), width)
        minus = builder.select(args[3], ir.Constant(ints, [-1] * width), ir.Constant(ints, [0] * width))
        value = builder.select(args[2], ir.Constant(ints, [1] * width), minus)
        index = context.cast(builder, args[1], sig.args[1], types.uint64)
        builder.store(value, _element_pointer(context, builder, sig.args[0], args[0], index, ints), align=8)
        return context.get_dummy_value()

    return types.none(array, index, positive, negative), codegen


@intrinsic
def splat(typingctx, value, lanes):
    """``value`` in every lane: a :class:`LaneMask` of a boolean, else a :class:`LaneVector` of the
    number as a float64."""
    if isinstance(value, types.Boolean):
        result_type, scalar_type = LaneMask(lane_count(lanes)), types.boolean
    elif isinstance(value, (types.Float, types.Integer)):
        result_type, scalar_type = LaneVector(lane_count(lanes)), types.float64
    else:
        return None

    def codegen(context, builder, sig, args):
        scalar = context.cast(builder, args[0], sig.args[0], scalar_type)
        llvm_type = context.get_value_type(result_type)
        if scalar.type != llvm_type.element:  # a boolean held in a byte
            scalar = builder.trunc(scalar, llvm_type.element)
        result = ir.Constant(llvm_type, ir.Undefined)
        for lane in range(result_type.width):
            result = builder.insert_element(result, scalar, ir.Constant(ir.IntType(32), lane))
        return result

    return result_type(value, lanes), codegen


@intrinsic
def where(typingctx, mask, if_true, if_false):
    """Lane-wise ``if_true if mask else if_false``."""
    if not (isinstance(mask, LaneMask) and if_true == if_false == LaneVector(mask.width)):
        return None

    def codegen(context, builder, sig, args):
        return builder.select(args[0], args[1], args[2])

    return if_true(mask, if_true, if_false), codegen


def _lanewise(name: str, kind: type, emit, gives_mask: bool = False):
    """The intrinsic ``name`` of two operands of the same ``kind`` and width: ``emit(builder, a, b)``
    gives the LLVM value, a mask when ``gives_mask`` (a comparison), else the operands' type."""

    def typer(typingctx, a, b):
        if not (isinstance(a, kind) and a == b):
            return None

        def codegen(context, builder, sig, args):
            return emit(builder, args[0], args[1])

        return (LaneMask(a.width) if gives_mask else a)(a, b), codegen

    typer.__name__ = typer.__qualname__ = name
    return intrinsic(typer)


_add = _lanewise("lanes_add", LaneVector, lambda builder, a, b: builder.fadd(a, b))
_sub = _lanewise("lanes_sub", LaneVector, lambda builder, a, b: builder.fsub(a, b))
_mul = _lanewise("lanes_mul", LaneVector, lambda builder, a, b: builder.fmul(a, b))
_div = _lanewise("lanes_div", LaneVector, lambda builder, a, b: builder.fdiv(a, b))
_gt = _lanewise("lanes_gt", LaneVector, lambda builder, a, b: builder.fcmp_ordered(">", a, b), True)
_lt = _lanewise("lanes_lt", LaneVector, lambda builder, a, b: builder.fcmp_ordered("<", a, b), True)
_or = _lanewise("mask_or", LaneMask, lambda builder, a, b: builder.or_(a, b))
_and = _lanewise("mask_and", LaneMask, lambda builder, a, b: builder.and_(a, b))


@intrinsic
def _invert(typingctx, a):
    if not isinstance(a, LaneMask):
        return None

    def codegen(context, builder, sig, args):
        return builder.not_(args[0])

    return a(a), codegen


def _register(op, implementation, kind):
    def typer(a, b):
        if isinstance(a, kind) and a == b:
            return lambda a, b: implementation(a, b)
        return None

    overload(op)(typer)


_ARITHMETIC = ((operator.add, _add), (operator.sub, _sub), (operator.mul, _mul), (operator.truediv, _div))
for _op, _impl in _ARITHMETIC:
    _register(_op, _impl, LaneVector)
for _op, _impl in ((operator.gt, _gt), (operator.lt, _lt)):
    _register(_op, _impl, LaneVector)
for _op, _impl in ((operator.or_, _or), (operator.and_, _and)):
    _register(_op, _impl, LaneMask)


@overload(operator.invert)
def _invert_overload(a):
    if isinstance(a, LaneMask):
        return lambda a: _invert(a)
    return None


def emit_floor(builder, value):
    """LLVM's exact lane-wise ``llvm.floor`` of a ``<W x double>`` value (for intrinsics)."""
    doubles = value.type
    function = cgutils.get_or_insert_function(
        builder.module, ir.FunctionType(doubles, [doubles]), f"llvm.floor.v{doubles.count}f64"
    )
    return builder.call(function, [value])


@intrinsic
def floor(typingctx, a):
    """Lane-wise floor (exact)."""
    if not isinstance(a, LaneVector):
        return None

    def codegen(context, builder, sig, args):
        return emit_floor(builder, args[0])

    return a(a), codegen


@intrinsic
def lane(typingctx, a, index):
    """Lane ``index`` of a :class:`LaneVector` as a float64 (unchecked, like :func:`load`)."""
    if not (isinstance(a, LaneVector) and isinstance(index, types.Integer)):
        return None

    def codegen(context, builder, sig, args):
        return builder.extract_element(args[0], context.cast(builder, args[1], sig.args[1], types.uint32))

    return types.float64(a, index), codegen


# π/2 in three parts: the first two have 33 significant bits, so j·part is exact for |j| < 2^20
_HALF_PI_1 = 1.5707963267341256
_HALF_PI_2 = 6.077100506303966e-11
_HALF_PI_3 = 2.0222662487959506e-21
_SIN_TAYLOR = tuple((-1.0) ** (k + 1) / math.factorial(2 * k + 3) for k in range(8))  # z³ .. z¹⁷ terms / z³
_COS_TAYLOR = tuple((-1.0) ** k / math.factorial(2 * k + 4) for k in range(8))  # z⁴ .. z¹⁸ terms / z⁴
SIN_COS_EXACT_BELOW = math.ldexp(math.pi / 2, 20)
"""|x| below which :func:`sin_cos` reduces its argument exactly (about 1.6e6 rad)."""


@numba.njit(cache=True)
def sin_cos(x, lanes):
    """Lane-wise (sin x, cos x) of a :class:`LaneVector` x (rad), within 2 ulp of the exact values for
    |x| < :data:`SIN_COS_EXACT_BELOW`. The argument is reduced by the nearest multiple j of π/2 (π/2
    in three parts, Cody-Waite), then sin and cos of the rest |z| <= π/4 are their Taylor polynomials
    to z¹⁷ and z¹⁸ (truncation below 1e-19), and the quadrant j mod 4 picks and signs them.
    Lane by lane the same operations at every width; NaN and ±inf give NaN."""
    j = floor(x * splat(2.0 / math.pi, lanes) + splat(0.5, lanes))
    z = x - j * splat(_HALF_PI_1, lanes)
    z = z - j * splat(_HALF_PI_2, lanes)
    z = z - j * splat(_HALF_PI_3, lanes)
    s = z * z
    p = splat(_SIN_TAYLOR[7], lanes)
    q = splat(_COS_TAYLOR[7], lanes)
    for k in range(6, -1, -1):
        p = p * s + splat(_SIN_TAYLOR[k], lanes)
        q = q * s + splat(_COS_TAYLOR[k], lanes)
    sin_z = z + z * s * p
    cos_z = splat(1.0, lanes) - s * splat(0.5, lanes) + s * s * q
    quadrant = j - splat(4.0, lanes) * floor(j * splat(0.25, lanes))  # 0, 1, 2 or 3
    half, one_half, two_half = splat(0.5, lanes), splat(1.5, lanes), splat(2.5, lanes)
    swap = ((quadrant > half) & (quadrant < one_half)) | (quadrant > two_half)
    sin_negative = quadrant > one_half
    cos_negative = (quadrant > half) & (quadrant < two_half)
    zero = splat(0.0, lanes)
    sin_x, cos_x = where(swap, cos_z, sin_z), where(swap, sin_z, cos_z)
    return where(sin_negative, zero - sin_x, sin_x), where(cos_negative, zero - cos_x, cos_x)


@intrinsic
def any_lane(typingctx, mask):
    """True when any lane of a :class:`LaneMask` is set."""
    if not isinstance(mask, LaneMask):
        return None

    def codegen(context, builder, sig, args):
        bits = builder.bitcast(args[0], ir.IntType(mask.width))
        return builder.icmp_unsigned("!=", bits, ir.Constant(ir.IntType(mask.width), 0))

    return types.boolean(mask), codegen
