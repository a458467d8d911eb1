"""visforce_runtime.fastmsg: a builder makes the message the constructor and setters make."""

from __future__ import annotations

import array
import random

import numpy as np
import pytest
from msg_samples import ALL, random_msg

from visforce_runtime import fastmsg

pytestmark = pytest.mark.unit


def _name(cls: type) -> str:
    return f"{cls.__module__.split('.')[0]}/{cls.__name__}"


def test_nearly_every_type_gets_a_generated_builder():
    generated = [c for c in ALL if fastmsg.builder(c) is not c]
    assert len(generated) > 0.95 * len(ALL), [_name(c) for c in ALL if c not in generated]


@pytest.mark.parametrize("cls", ALL, ids=_name)
def test_builder_equals_constructor(cls):
    make = fastmsg.builder(cls)
    assert make() == cls()  # defaults
    assert make() is not make()
    rng = random.Random(hash(cls.__name__) & 0xFFFF)
    for _ in range(8):
        want = random_msg(cls, rng)
        values = {f: getattr(want, f) for f in cls.get_fields_and_field_types()}
        got = make(**values)
        assert type(got) is cls and got == want
        # stored as the setters store them: the same types, field by field
        for f in values:
            assert type(getattr(got, f)) is type(getattr(want, f)), f


def test_fresh_defaults_and_conversions():
    from sensor_msgs.msg import JointState

    from visforce_msgs.msg import ConstrainedGroundTruth

    make = fastmsg.builder(ConstrainedGroundTruth)
    a, b = make(), make()
    a.q[0] = 1.0
    assert b.q[0] == 0.0 and a.header is not b.header  # no shared mutable defaults
    q = np.array([1.0, 2.0])
    assert make(q=q).q is q  # the right dtype and shape: taken as it is
    m = make(q=[1, 2])  # anything else: converted as the setter does
    assert m.q.dtype == np.float64 and m.q.tolist() == [1.0, 2.0]
    js = fastmsg.builder(JointState)(name=["a"], position=[1.5])
    assert isinstance(js.position, array.array) and js.position.typecode == "d"
    assert js == JointState(name=["a"], position=[1.5])


def test_an_ungeneratable_type_falls_back_to_the_constructor(monkeypatch):
    from std_msgs.msg import String

    monkeypatch.delitem(fastmsg._BUILDERS, String, raising=False)
    monkeypatch.setattr(fastmsg, "_generate", lambda cls: (_ for _ in ()).throw(TypeError("x")))
    assert fastmsg.builder(String) is String
    monkeypatch.delitem(fastmsg._BUILDERS, String)
