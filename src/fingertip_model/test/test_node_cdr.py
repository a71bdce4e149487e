"""node_cdr: the model node's serialised messages as rclpy reads and writes them."""

from __future__ import annotations

import math

import pytest
from fingertip_model.node_cdr import ChainCdr, ContactCdr, WrenchCdr, read_point_stamped, read_wrench_stamped

serialization = pytest.importorskip("rclpy.serialization")
msgs = pytest.importorskip("fingertip_msgs.msg")
geometry = pytest.importorskip("geometry_msgs.msg")


@pytest.mark.parametrize("frame", ["", "m", "model", "model12", "a_longer_frame_id"])
def test_contact_summary_round_trip(frame: str) -> None:
    data = ContactCdr(frame).encode(1_700_000_001_000_000_005, 1.5, 2.5, -3.5, 0.25, 3, 8, 1, -4.5, 5.5,
                                    True, math.inf)
    m = serialization.deserialize_message(data, msgs.ContactSummary)
    assert (m.header.frame_id, m.header.stamp.sec, m.header.stamp.nanosec) == (frame, 1_700_000_001, 5)
    forces = (m.total_friction, m.total_normal_force, m.friction_moment, m.stick_ratio)
    assert forces == (1.5, 2.5, -3.5, 0.25)
    assert (m.count_stuck, m.count_slipping, m.centre_state) == (3, 8, 1)
    centre = (m.centre_shear, m.centre_normal, m.gross_slip, m.time_to_gross_slip)
    assert centre == (-4.5, 5.5, True, math.inf)
    # Same length as rclpy's own (which leaves its padding bytes unset).
    ref = msgs.ContactSummary()
    ref.header.frame_id = frame
    assert len(serialization.serialize_message(ref)) == len(data)


@pytest.mark.parametrize("frame", ["micro_sensor", "load_cell", ""])
def test_wrench_round_trip(frame: str) -> None:
    data = WrenchCdr(frame).encode(3_000_000_007, (1.0, math.nan, 2.0), (math.nan, -3.0, math.nan))
    m = serialization.deserialize_message(data, geometry.WrenchStamped)
    assert (m.header.frame_id, m.header.stamp.sec, m.header.stamp.nanosec) == (frame, 3, 7)
    f, t = m.wrench.force, m.wrench.torque
    assert (f.x, f.z, t.y) == (1.0, 2.0, -3.0)
    assert math.isnan(f.y) and math.isnan(t.x) and math.isnan(t.z)


@pytest.mark.parametrize("frame", ["", "stage", "load_cell", "a_longer_frame_id"])
def test_inputs_read_from_rclpy_bytes(frame: str) -> None:
    p = geometry.PointStamped()
    p.header.stamp.sec, p.header.stamp.nanosec = 1_700_000_002, 123
    p.header.frame_id = frame
    p.point.x, p.point.y, p.point.z = 1e-3, math.nan, 2e-3
    point = read_point_stamped(serialization.serialize_message(p))
    assert point is not None
    stamp, x, y, z = point
    assert (stamp, x, z) == (1_700_000_002_000_000_123, 1e-3, 2e-3) and math.isnan(y)
    w = geometry.WrenchStamped()
    w.header.stamp.sec, w.header.stamp.nanosec = 5, 6
    w.header.frame_id = frame
    w.wrench.force.x, w.wrench.force.z, w.wrench.torque.y = -0.1, 1.1, 0.2
    got = read_wrench_stamped(serialization.serialize_message(w))
    assert got is not None and got[0] == 5_000_000_006
    assert (got[1][0], got[1][2], got[1][4]) == (-0.1, 1.1, 0.2)
    assert read_point_stamped(b"\x00\x00\x00\x00" + bytes(40)) is None  # big-endian: left to rclpy


@pytest.mark.parametrize(("frame", "n"),
                         [("model", 13), ("model", 0), ("", 1), ("a_longer_frame_id", 2), ("m", 4001)])
def test_chain_state_matches_rclpy(frame: str, n: int) -> None:
    np = pytest.importorskip("numpy")
    rng = np.random.default_rng(n)
    index = np.arange(n) - n // 2
    floats = [rng.normal(size=n) for _ in range(5)]
    state = (rng.random(n) > 0.5).astype(np.uint8)
    first = np.where(state == 1, rng.random(n), np.nan)
    data = ChainCdr(frame).encode(1_700_000_003_000_000_009, 1e-3, -2e-3, index, *floats, state, first)
    ref = msgs.ChainState()
    ref.header.stamp.sec, ref.header.stamp.nanosec = 1_700_000_003, 9
    ref.header.frame_id = frame
    ref.base_position, ref.base_velocity = 1e-3, -2e-3
    ref.index = index.astype(np.int32).tolist()
    for name, values in zip(("rest_position", "position", "velocity", "friction", "normal_force"), floats,
                            strict=True):
        setattr(ref, name, values.tolist())
    ref.state = state.tobytes()
    ref.first_slip_time = first.tolist()
    # Same length as rclpy's own (its padding bytes are left unset, so only the length compares).
    assert len(data) == len(serialization.serialize_message(ref))
    m = serialization.deserialize_message(data, msgs.ChainState)
    assert (m.header.frame_id, m.header.stamp.sec, m.header.stamp.nanosec) == (frame, 1_700_000_003, 9)
    assert (m.base_position, m.base_velocity) == (1e-3, -2e-3)
    assert list(m.index) == index.tolist()
    for name, values in zip(("rest_position", "position", "velocity", "friction", "normal_force"), floats,
                            strict=True):
        assert np.array_equal(np.asarray(getattr(m, name)), values)
    assert bytes(m.state) == state.tobytes()
    assert np.array_equal(np.asarray(m.first_slip_time), first, equal_nan=True)
