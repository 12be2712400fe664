"""record_packer: one struct pack_into writes consecutive fields of a telemetry record exactly as assigning each
field does; fields that do not follow each other are refused."""

import math

import numpy as np
import pytest

from teleop.controllers.telemetry_schema import TelemetryChannel, TelemetryField, TelemetrySchema, record_packer

SCHEMA = TelemetrySchema("test", (
    TelemetryChannel("/test/a", "teleop.A", (
        TelemetryField("age", "int32"), TelemetryField("code", "uint8"), TelemetryField("fresh", "bool"),
        TelemetryField("gain", "float64"), TelemetryField("row", "float64", (4,)))),
    TelemetryChannel("/test/b", "teleop.B", (
        TelemetryField("bits", "uint32"), TelemetryField("t", "int64"), TelemetryField("small", "int16"),
        TelemetryField("f", "float32"), TelemetryField("u", "uint16"), TelemetryField("i", "int8"))),
))
NAMES = ("/test/a:age", "/test/a:code", "/test/a:fresh", "/test/a:gain", "/test/a:row", "/test/b:bits",
         "/test/b:t", "/test/b:small", "/test/b:f", "/test/b:u", "/test/b:i")


@pytest.mark.parametrize("values", [
    (-7, 3, True, -0.0, (1.5, math.nan, -math.inf, 2.0 ** -1074), 0xFFFF_FFFF, -(2 ** 62), -3, 0.1, 65535, -128),
    (0, 0, False, 1e300, (0.0, 0.0, 0.0, 0.0), 0, 0, 0, 0.0, 0, 0),
    (np.int64(2), np.uint8(255), np.bool_(True), np.float64(math.nan), np.arange(4.0), np.int64(5),
     np.int64(-1), np.int16(7), np.float32(1.25), np.uint16(9), np.int8(-1)),
])
def test_packing_gives_the_bytes_of_assigning_each_field(values):
    assigned, packed = SCHEMA.new_record(), SCHEMA.new_record()
    for name, value in zip(NAMES, values):
        assigned[name] = value
    packer, offset = record_packer(packed.dtype, NAMES)
    flat = [x for v in values for x in (v if np.ndim(v) else (v,))]
    packer.pack_into(memoryview(packed.reshape(1).view(np.uint8)), offset, *flat)
    assert packed.tobytes() == assigned.tobytes()


def test_a_run_in_the_middle_of_the_record_leaves_the_rest_as_it_is():
    record = SCHEMA.new_record()
    record["/test/a:gain"] = 3.0
    record["/test/b:i"] = 4
    packer, offset = record_packer(record.dtype, ("/test/a:row", "/test/b:bits"))
    assert offset == record.dtype.fields["/test/a:row"][1]
    packer.pack_into(memoryview(record.reshape(1).view(np.uint8)), offset, 1.0, 2.0, 3.0, 4.0, 9)
    assert record["/test/a:gain"] == 3.0 and record["/test/b:i"] == 4
    assert record["/test/a:row"].tolist() == [1.0, 2.0, 3.0, 4.0] and record["/test/b:bits"] == 9


def test_fields_that_do_not_follow_each_other_are_refused():
    with pytest.raises(ValueError, match="'/test/a:gain' .* does not follow the one before"):
        record_packer(SCHEMA.record_dtype, ("/test/a:code", "/test/a:gain"))
    with pytest.raises(ValueError, match="'/test/a:age' .* does not follow"):
        record_packer(SCHEMA.record_dtype, ("/test/a:code", "/test/a:age"))
