"""Port types: what a port carries, how it is stored, and which connections are allowed.

Every port has a *kind*: ``float``, ``int``, ``bool``, ``string`` or ``binary``. A plant's port
carries FMU variables of one FMI type (FMI 2 Real/Integer/Boolean/String/Enumeration, FMI 3
Float32/Float64/Int8..UInt64/Boolean/String/Binary/Enumeration); a block's ports are
``float`` unless it declares otherwise. Values live in numpy arrays:

======  ==========================================  ==========================
kind    FMI types                                   array dtype
======  ==========================================  ==========================
float   Real, Float64, Float32                      float64 (Float32 exactly)
int     Integer, Enumeration, Int8..Int64,          int64 (UInt64: uint64)
        UInt8..UInt64
bool    Boolean                                     bool
string  String                                      object (str)
binary  Binary                                      object (bytes)
======  ==========================================  ==========================

A block declares a port's type by kind, or by an FMI type where the storage matters (a
"UInt64" port holds values beyond 2^63). A connection needs the same kind at both ends, or
a widening the values survive: int or bool into float (exact up to 2^53), bool into int.
Float into int or bool is refused (the rounding would be silent); string and binary
connect only to their own kind.
"""

from __future__ import annotations

import numpy as np

__all__ = ["KINDS", "VALUE_TYPES", "kind_of", "canonical_type", "dtype_of", "can_connect", "empty",
           "to_fmi", "from_text", "to_text"]

KINDS = ("float", "int", "bool", "string", "binary")
VALUE_TYPES = ("Real", "Integer", "Enumeration", "Boolean", "String", "Float64", "Float32",
               "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64", "Binary")
"""FMI 2 and 3 variable types ports carry and ``--set`` sets (everything but FMI 3 Clock)."""
_KIND = {"Real": "float", "Float64": "float", "Float32": "float", "Boolean": "bool",
         "String": "string", "Binary": "binary"}
_WIDENINGS = {("int", "float"), ("bool", "float"), ("bool", "int")}
_CANONICAL = {"float": "Float64", "int": "Int64", "bool": "Boolean", "string": "String",
              "binary": "Binary"}


_INT_RANGE = {"Int8": 8, "Int16": 16, "Int32": 32, "Int64": 64, "Integer": 32, "Enumeration": 32}
_UINT_BITS = {"UInt8": 8, "UInt16": 16, "UInt32": 32, "UInt64": 64}


def _in_range(fmi_type: str, value: int) -> int:
    """``value`` if the FMI integer type holds it (an FMI 2 Integer or Enumeration is a C
    int), else ValueError: a value out of range would wrap around silently in the FMU."""
    if fmi_type in _UINT_BITS:
        low, high = 0, 2 ** _UINT_BITS[fmi_type] - 1
    else:
        bits = _INT_RANGE.get(fmi_type, 64)
        low, high = -2 ** (bits - 1), 2 ** (bits - 1) - 1
    if not low <= value <= high:
        raise ValueError(f"{value} is out of the range of {fmi_type} ({low} .. {high})")
    return value


def kind_of(fmi_type: str) -> str:
    """The port kind of an FMI variable type (every integer type and Enumeration: int), or of
    a kind."""
    return fmi_type if fmi_type in KINDS else _KIND.get(fmi_type, "int")


def canonical_type(spec: str) -> str:
    """The FMI type a port declared as ``spec`` (a kind or an FMI type) is stored as."""
    return _CANONICAL.get(spec, spec)


def dtype_of(fmi_type: str) -> np.dtype:
    if fmi_type == "UInt64":
        return np.dtype(np.uint64)
    return np.dtype({"float": np.float64, "int": np.int64, "bool": np.bool_,
                     "string": object, "binary": object}[kind_of(fmi_type)])


def can_connect(source: str, destination: str) -> bool:
    """May an output port of kind ``source`` drive an input port of kind ``destination``?"""
    return source == destination or (source, destination) in _WIDENINGS


def empty(size: int, fmi_type: str) -> np.ndarray:
    """A port buffer of ``size`` values of the FMI type: zeros, False, "" or b""."""
    kind = kind_of(fmi_type)
    if kind in ("string", "binary"):
        return np.full(size, "" if kind == "string" else b"", dtype=object)
    return np.zeros(size, dtype=dtype_of(fmi_type))


def to_fmi(fmi_type: str, values) -> list:
    """Python values of the FMI type, for fmpy's setters (raises on an impossible value)."""
    kind = kind_of(fmi_type)
    if kind == "float":
        floats = [float(v) for v in values]
        if not all(np.isfinite(floats)):
            raise ValueError("not finite")
        return floats
    if kind == "bool":
        return [_boolean(v) for v in values]
    if kind == "string":
        return [str(v) for v in values]
    if kind == "binary":
        return [bytes.fromhex(v) if isinstance(v, str) else bytes(v) for v in values]
    out = []
    for v in values:
        if isinstance(v, (float, np.floating)) and not float(v).is_integer():
            raise ValueError(f"{v!r} is not an integer")
        out.append(_in_range(fmi_type, int(v)))
    return out


def _boolean(value) -> bool:
    if isinstance(value, str):
        if value.strip().lower() not in ("0", "1", "true", "false"):
            raise ValueError(f"{value!r} is not a Boolean (true, false, 1 or 0)")
        return value.strip().lower() in ("1", "true")
    return bool(value)


def from_text(fmi_type: str, text: str):
    """A value of the FMI type from its CSV text (integers exactly, Booleans true/false/1/0,
    Binary as hex)."""
    kind = kind_of(fmi_type)
    text = text.strip() if kind != "string" else text
    if kind == "float":
        value = float(text)
        if not np.isfinite(value):
            raise ValueError(f"{text!r} is not finite")
        return value
    if kind == "int":
        return _in_range(fmi_type, int(text))
    if kind == "bool":
        return _boolean(text)
    return text if kind == "string" else bytes.fromhex(text)


def to_text(fmi_type: str, value) -> str:
    """The CSV text of a value (floats round-trip exactly; Binary as hex)."""
    kind = kind_of(fmi_type)
    if kind == "float":
        return repr(float(value))
    if kind == "bool":
        return "true" if value else "false"
    if kind == "binary":
        return bytes(value).hex()
    return str(int(value)) if kind == "int" else str(value)
