"""Gate 1 (paper eq. 2) decisions without I/O."""

from __future__ import annotations

from services.sync.decide import Alignment, Refusal, StreamBuffers, admit_robots, assemble
from services.sync.settings import SyncSettings


def _buffers(**kw) -> StreamBuffers:
    return StreamBuffers(SyncSettings(**kw))


def test_duplicates_and_out_of_order_deliveries_are_refused_with_reasons():
    b = _buffers()
    assert b.ingest(("go2", "odom"), 1, 10.00, None, now=10.0) is None
    assert b.ingest(("go2", "odom"), 1, 10.00, None, now=10.0).reason == "duplicate"
    assert b.ingest(("go2", "odom"), 0, 9.98, None, now=10.0).reason == "out_of_order"
    assert b.ingest(("go2", "odom"), 5, 10.50, None, now=10.0).reason == "future_stamp"
    # A restarted publisher (seq back to 0, newer stamp) is accepted.
    assert b.ingest(("go2", "odom"), 0, 10.02, None, now=10.03) is None


def test_streams_within_epsilon_are_admitted_and_the_skew_reported():
    b = _buffers()
    b.ingest(("go2", "odom"), 0, 10.00, None, now=10.0)
    b.ingest(("svea", "odom"), 0, 10.03, None, now=10.05)
    out = assemble(b, [("go2", "odom"), ("svea", "odom")], now=10.05)
    assert isinstance(out, Alignment)
    assert abs(out.skew - 0.03) < 1e-9


def test_a_pair_further_apart_than_epsilon_is_a_sync_violation():
    b = _buffers()
    b.ingest(("go2", "odom"), 0, 10.00, None, now=10.0)
    b.ingest(("svea", "odom"), 0, 10.08, None, now=10.1)
    out = assemble(b, [("go2", "odom"), ("svea", "odom")], now=10.1)
    assert isinstance(out, Refusal) and out.reason == "sync_violation"


def test_per_stream_tolerance_lets_the_slow_state_stream_lag():
    b = _buffers()
    b.ingest(("go2", "odom"), 0, 10.00, None, now=10.0)
    b.ingest(("go2", "state"), 0, 9.85, None, now=10.0)
    assert isinstance(assemble(b, [("go2", "odom"), ("go2", "state")], now=10.0), Alignment)


def test_missing_and_stale_streams_are_refused():
    b = _buffers()
    b.ingest(("go2", "odom"), 0, 10.00, None, now=10.0)
    out = assemble(b, [("go2", "odom"), ("go2", "imu")], now=10.0)
    assert isinstance(out, Refusal) and out.reason == "missing_stream"
    b.ingest(("go2", "imu"), 0, 10.01, None, now=10.0)
    out = assemble(b, [("go2", "odom"), ("go2", "imu")], now=10.5)
    assert isinstance(out, Refusal) and out.reason == "stale_input"


def test_alignment_picks_the_sample_closest_to_the_reference():
    b = _buffers()
    for i in range(5):
        b.ingest(("go2", "odom"), i, 10.0 + 0.02 * i, None, now=10.1)
    b.ingest(("go2", "camera"), 0, 10.041, None, now=10.1)
    out = assemble(b, [("go2", "odom"), ("go2", "camera")], now=10.1, reference=10.041)
    assert isinstance(out, Alignment)
    assert out.samples[("go2", "odom")].seq == 2


# -- per-robot admission ----------------------------------------------------------------


def _feed(b: StreamBuffers, rid: str, t: float, *, streams=("odom", "imu", "state"), seq: int = 0) -> None:
    for s in streams:
        assert b.ingest((rid, s), seq, t, None, now=t) is None


def test_one_robot_whose_odometry_stopped_is_held_alone_with_its_newest_state():
    b = _buffers()
    _feed(b, "go2", 10.0)
    _feed(b, "svea", 10.0)
    for i in range(1, 9):  # svea's odometry stops after 10.0; everything else goes on
        t = 10.0 + 0.1 * i
        _feed(b, "go2", t, seq=i)
        _feed(b, "svea", t, streams=("imu", "state"), seq=i)
    out = admit_robots(b, ["go2", "svea"], ("odom", "imu", "state"), now=10.8)
    assert isinstance(out, dict)
    assert out["go2"].held is None
    held = out["svea"].held
    assert held is not None and held.reason == "stale_input" and "svea/odom" in held.detail
    # The newest sample of every stream, real stamps, for the reach gate's growing set.
    assert out["svea"].samples[("svea", "odom")].stamp == 10.0
    assert abs(out["svea"].samples[("svea", "imu")].stamp - 10.8) < 1e-9


def test_skew_between_robots_refuses_nothing_but_within_a_robot_it_holds_that_robot():
    # The old gate refused the whole team (`sync_violation`) for 0.12 s between robots.
    b = _buffers()
    _feed(b, "go2", 10.00)
    _feed(b, "svea", 10.12)
    out = admit_robots(b, ["go2", "svea"], ("odom", "imu", "state"), now=10.13)
    assert isinstance(out, dict) and out["go2"].held is None and out["svea"].held is None
    assert isinstance(assemble(b, [("go2", "odom"), ("svea", "odom")], now=10.13), Refusal)
    # Within one robot eq. 2 still binds: odom and imu 0.12 s apart hold svea only.
    b = _buffers()
    _feed(b, "go2", 10.10)
    b.ingest(("svea", "odom"), 0, 10.00, None, now=10.1)
    _feed(b, "svea", 10.12, streams=("imu", "state"))
    out = admit_robots(b, ["go2", "svea"], ("odom", "imu", "state"), now=10.13)
    assert isinstance(out, dict) and out["go2"].held is None
    assert out["svea"].held is not None and out["svea"].held.reason == "sync_violation"


def test_a_robot_never_heard_from_or_no_robot_admitted_refuses_the_team():
    b = _buffers()
    _feed(b, "go2", 10.0)
    _feed(b, "svea", 10.0, streams=("odom", "imu"))  # no state stream ever: position unknown
    out = admit_robots(b, ["go2", "svea"], ("odom", "imu", "state"), now=10.0)
    assert isinstance(out, Refusal) and out.reason == "missing_stream" and "svea" in out.detail
    _feed(b, "svea", 10.0, streams=("state",))
    out = admit_robots(b, ["go2", "svea"], ("odom", "imu", "state"), now=11.0)  # everyone stale
    assert isinstance(out, Refusal) and out.reason == "stale_input"


def test_the_newest_ready_frame_is_published_and_none_before_its_state_caught_up():
    from services.sync.decide import frame_to_publish

    # The camera robot's streams reach 10.05: frames up to it are ready, the newest wins.
    assert frame_to_publish([10.00, 10.04, 10.08], caught_up_to=10.05, now=10.09, frame_wait=0.1) == 1
    # None ready yet: the state has not reached the frame's stamp and it has not waited.
    assert frame_to_publish([10.08], caught_up_to=10.05, now=10.09, frame_wait=0.1) is None
    # Waited `frame_wait`: published with the nearest state rather than held for ever.
    assert frame_to_publish([10.08], caught_up_to=10.05, now=10.19, frame_wait=0.1) == 0
    assert frame_to_publish([], caught_up_to=10.05, now=10.18, frame_wait=0.1) is None


def test_a_packet_starts_its_latency_at_the_oldest_admitted_stamp_not_a_held_robots():
    from contracts import Imu, Odometry, RobotState
    from services.sync.decide import Arrival, RobotAdmission, Sample, synced_packet

    def adm(rid, stamp, held=None):
        msgs = {"odom": Odometry(robot_id=rid, seq=1, stamp=stamp, x=1.0, y=2.0, theta=0.1, v=0.3, omega=0.0),
                "imu": Imu(robot_id=rid, seq=1, stamp=stamp, yaw_rate=0.02),
                "state": RobotState(robot_id=rid, seq=1, stamp=stamp)}
        samples = {(rid, k): Sample(seq=1, stamp=stamp, value=Arrival(m, stamp + 0.01)) for k, m in msgs.items()}
        return RobotAdmission(rid, samples, held, 0.0)

    packet = synced_packet([adm("go2", 10.0), adm("svea", 8.0, Refusal("stale_input", "old"))],
                           cycle_id=3, now=10.05, sync_out=10.06, frame=None)
    assert packet.trace.marks == {"sensor": 10.0, "sync_in": 10.01, "sync_out": 10.06}
    assert packet.robots["svea"].held == "stale_input: old" and packet.robots["go2"].held is None
    assert packet.robots["go2"].pose.x == 1.0 and packet.robots["go2"].yaw_rate == 0.02


def test_a_frames_camera_pose_covers_the_motion_between_the_frame_and_its_odometry():
    # The pose of the odometry sample nearest the frame was published as the pose at the
    # frame, up to ε_t = 50 ms away: turning at 1 rad/s that is 0.05 rad of heading the
    # sample's σ_θ (0.01, × k_σ = 3) did not cover (red-team finding).
    from contracts import Odometry
    from services.sync.decide import camera_pose_at
    from shared.team import RobotConfig

    robot = RobotConfig(platform="go2", camera=True, v_max=1.0, omega_max=1.0)
    odom = Odometry(robot_id="go2", seq=1, stamp=100.35, x=1.0, y=2.0, theta=0.35, v=0.0, omega=1.0,
                    sigma_xy=0.02, sigma_theta=0.01)
    same = camera_pose_at(odom, 100.35, robot, k_sigma=3.0)
    assert (same.x, same.y, same.theta, same.sigma_xy, same.sigma_theta) == (1.0, 2.0, 0.35, 0.02, 0.01)
    for t_frame in (100.30, 100.40):  # the sample after the frame, and before it
        pose = camera_pose_at(odom, t_frame, robot, k_sigma=3.0)
        gap = abs(t_frame - odom.stamp)
        assert 3.0 * pose.sigma_theta >= 3.0 * 0.01 + robot.omega_max * gap  # the heading it may have turned
        assert 3.0 * pose.sigma_xy >= 3.0 * 0.02 + robot.v_max * gap  # the way it may have driven


def test_a_new_clock_epoch_forgets_the_robots_samples_and_only_its_own() -> None:
    buffers = StreamBuffers(SyncSettings())
    for rid in ("go2", "svea"):
        for k, stream in enumerate(("odom", "imu", "state")):
            assert buffers.ingest((rid, stream), k, 10.0, None, 10.1) is None
    assert not buffers.clock_epoch("svea", 5)  # the first epoch heard: nothing to forget
    assert not buffers.clock_epoch("svea", 5)
    assert buffers.clock_epoch("svea", 6) and buffers.forgotten == 3
    assert all(buffers.latest(("svea", s)) is None for s in ("odom", "imu", "state"))
    assert buffers.latest(("go2", "odom")) is not None
    # Samples on the new clock, even stamped earlier than the forgotten ones, are taken.
    assert buffers.ingest(("svea", "odom"), 0, 9.9, None, 10.1) is None
    # A late state of the earlier epoch changes it again: a restart of the streams.
    assert buffers.clock_epoch("svea", 5) and buffers.latest(("svea", "odom")) is None
