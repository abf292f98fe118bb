"""Gate 1 decisions (paper eq. 2), pure: no I/O, no clock reads (`now` is an argument).

`StreamBuffers.ingest` rejects duplicates, out-of-order deliveries and future stamps
(beyond `max_future`; a sample ahead of the clock but within it waits for its time and
is evicted when the stream then delivers an older stamp, so it cannot lock the real
publisher out);
`assemble` picks, for each required stream, the message closest to a reference time and
admits the set only if every pair satisfies |t_a − t_b| ≤ max(ε_a, ε_b) and the oldest
stamp is not older than `max_age`. `admit_robots` applies `assemble` to each robot's own
streams: a robot is admitted or held on its own, and a held robot comes back with its
newest samples (a state whose age the reach gate grows its set by). Everything refused
comes back with a reason.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from itertools import combinations
from typing import Any

from contracts import (
    FrameRef,
    LatencyTrace,
    Odometry,
    Pose,
    StreamStamp,
    SyncedPacket,
    SyncedRobotState,
)
from services.sync.settings import SyncSettings
from shared.limits import at_most, finite
from shared.team import RobotConfig

StreamKey = tuple[str, str]  # (robot_id, stream)


@dataclass(frozen=True)
class Sample:
    seq: int
    stamp: float
    value: Any
    #: The stamp was ahead of the gate's clock when the sample arrived (allowed up to
    #: `max_future`). Such a sample is not used before its time, and it is the suspect
    #: when the stream later delivers an older stamp.
    ahead: bool = False


@dataclass(frozen=True)
class Refusal:
    reason: str
    detail: str


@dataclass
class StreamBuffers:
    """Per-stream sample buffers. Every `now` is the gate's clock in the robot's time base
    (the caller adds its clock-offset estimate for the robot, 0 without one)."""

    settings: SyncSettings
    _streams: dict[StreamKey, deque[Sample]] = field(default_factory=dict)
    #: Ahead-of-clock samples evicted so far (see `ingest`), for the caller's counter.
    evicted: int = 0
    #: Per robot, the clock epoch its state stream reports (`clock_epoch`), and the
    #: samples forgotten so far at a change of it, for the caller's counter.
    _epochs: dict[str, int] = field(default_factory=dict)
    forgotten: int = 0

    def clock_epoch(self, robot_id: str, epoch: int) -> bool:
        """Note the clock epoch a robot's state reports (`RobotState.clock_epoch`: a new
        one when its agent restarted or saw its wall clock step). Samples are combined
        only when stamped on one clock: when the epoch changes, every buffered sample of
        the robot is forgotten. After a step back the old samples outrank the new ones (a
        newer stamp, from the old clock), so its packets went on carrying a state from
        before the step while the reach gate placed that stamp with the new clock's
        offset: as younger than it was, by the step. The robot's streams then start
        again (`missing_stream` until each has delivered). Any change counts, a late
        state of an earlier epoch too: it costs a restart of the streams, never a
        lock-out of the current clock's. True: the epoch changed."""
        last = self._epochs.setdefault(robot_id, epoch)
        if epoch == last:
            return False
        self._epochs[robot_id] = epoch
        for key in [k for k in self._streams if k[0] == robot_id]:
            self.forgotten += len(self._streams.pop(key))
        return True

    def ingest(self, key: StreamKey, seq: int, stamp: float, value: Any, now: float) -> Refusal | None:
        """Store a sample; a refusal says why it was not stored.

        A stamp further than `max_future` ahead is refused (`future_stamp`). A stamp not
        newer than the newest stored one is refused (`out_of_order`), unless newer stored
        samples arrived *ahead of the clock*: two sources then disagree about the stream's
        time, the ahead ones are the suspects (a skewed or spoofed publisher) and are
        evicted, so they can neither pin the stream nor lock the real publisher out.
        """
        if not finite(stamp, now):
            return Refusal("invalid_stamp", f"{key[0]}/{key[1]} stamp {stamp!r}")
        if not at_most(stamp, now + self.settings.max_future):
            return Refusal("future_stamp", f"{key[0]}/{key[1]} stamp {stamp:.3f} is {stamp - now:.3f}s ahead "
                                           f"> max_future {self.settings.max_future}s")
        buf = self._streams.setdefault(key, deque(maxlen=self.settings.buffer))
        if buf:
            last = buf[-1]
            if seq == last.seq and stamp == last.stamp:
                return Refusal("duplicate", f"{key[0]}/{key[1]} seq {seq} seen")
            if not stamp > last.stamp:
                suspects = [x for x in buf if x.ahead and x.stamp >= stamp]
                if suspects:
                    kept = [x for x in buf if x not in suspects]
                    buf.clear()
                    buf.extend(kept)
                    self.evicted += len(suspects)
                if buf and not stamp > buf[-1].stamp:
                    return Refusal("out_of_order", f"{key[0]}/{key[1]} stamp {stamp:.3f} ≤ last {buf[-1].stamp:.3f}")
            # A newer stamp with a lower seq is a restarted publisher: accept it.
        buf.append(Sample(seq, stamp, value, ahead=stamp > now))
        return None

    def latest(self, key: StreamKey, now: float | None = None) -> Sample | None:
        """Newest sample usable at `now` (one stamped after `now` waits for its time)."""
        buf = self._streams.get(key)
        if not buf:
            return None
        if now is None:
            return buf[-1]
        return next((x for x in reversed(buf) if at_most(x.stamp, now)), None)

    def closest(self, key: StreamKey, t: float, now: float | None = None) -> Sample | None:
        buf = self._streams.get(key)
        if not buf:
            return None
        usable = [x for x in buf if now is None or at_most(x.stamp, now)]
        if not usable:
            return None
        return min(usable, key=lambda s: (abs(s.stamp - t), -s.stamp))


@dataclass(frozen=True)
class Alignment:
    samples: dict[StreamKey, Sample]
    skew: float
    oldest: float
    newest: float


def assemble(
    buffers: StreamBuffers,
    required: list[StreamKey],
    now: float,
    *,
    reference: float | None = None,
) -> Alignment | Refusal:
    """Align the required streams around `reference` (default: the slowest latest stamp)."""
    s = buffers.settings
    latest = {}
    for key in required:
        sample = buffers.latest(key, now)
        if sample is None:
            return Refusal("missing_stream", f"no {key[1]} from {key[0]}")
        latest[key] = sample
    t_ref = min(x.stamp for x in latest.values()) if reference is None else reference
    picked = {key: buffers.closest(key, t_ref, now) or latest[key] for key in required}
    # Staleness first: a stream that stopped is stale, whatever it is paired with.
    stale = [k for k, x in latest.items() if not at_most(now - x.stamp, s.max_age)]
    if stale:
        k = min(stale, key=lambda k: latest[k].stamp)
        return Refusal("stale_input", f"newest {k[0]}/{k[1]} is {now - latest[k].stamp:.3f}s old > max_age {s.max_age}s")
    for (ka, a), (kb, b) in combinations(picked.items(), 2):
        eps = max(s.tolerance.get(ka[1], 0.05), s.tolerance.get(kb[1], 0.05))
        if not at_most(abs(a.stamp - b.stamp), eps):
            return Refusal(
                "sync_violation",
                f"|t({ka[0]}/{ka[1]}) - t({kb[0]}/{kb[1]})| = {abs(a.stamp - b.stamp):.3f}s > ε={eps:.3f}s",
            )
    stamps = [x.stamp for x in picked.values()]
    oldest, newest = min(stamps), max(stamps)
    if not at_most(now - oldest, s.max_age):
        return Refusal("stale_input", f"oldest stamp is {now - oldest:.3f}s old > max_age {s.max_age}s")
    return Alignment(picked, newest - oldest, oldest, newest)


@dataclass(frozen=True)
class RobotAdmission:
    """One robot's streams in one cycle: `held` is None when its own streams satisfy
    eq. 2 pairwise and `max_age` (then `samples` are the aligned ones); otherwise the
    refusal, and `samples` are the newest sample of each stream, real stamps and all."""

    robot_id: str
    samples: dict[StreamKey, Sample]
    held: Refusal | None
    skew: float


def admit_robots(
    buffers: StreamBuffers,
    robots: Iterable[str],
    streams: Sequence[str],
    now: float,
) -> dict[str, RobotAdmission] | Refusal:
    """Admit each robot on its own `streams` (paper eq. 2 within the robot, `max_age`).

    Cross-robot skew refuses nothing here: each robot's state carries its own stamps and
    the reach gate grows each robot's initial set (its own and, in the others' tubes, as
    seen by every team mate) by that state's age bound, so states of different ages in
    one packet are each sound on their own. Eq. 2 still binds *within* a robot, where the
    pose (odom), yaw rate (imu) and mode (state) are combined into one state.

    Refused for the whole team (no packet) when some robot has never delivered every
    stream (its position is unknown, so no one may move near where it might be), or when
    no robot is admitted (nothing to decide; the first held robot's reason).
    """
    out: dict[str, RobotAdmission] = {}
    for rid in robots:
        keys = [(rid, st) for st in streams]
        newest = {k: buffers.latest(k, now) for k in keys}
        missing = [k for k, x in newest.items() if x is None]
        if missing:
            return Refusal("missing_stream", f"no {missing[0][1]} from {rid}")
        result = assemble(buffers, keys, now)
        if isinstance(result, Alignment):
            out[rid] = RobotAdmission(rid, result.samples, None, result.skew)
        else:
            samples = {k: x for k, x in newest.items() if x is not None}
            stamps = [x.stamp for x in samples.values()]
            out[rid] = RobotAdmission(rid, samples, result, max(stamps) - min(stamps))
    if not any(a.held is None for a in out.values()):
        first = next((a.held for a in out.values() if a.held is not None), None)
        return first if first is not None else Refusal("missing_stream", "no robot configured")
    return out


#: A robot's state streams, in the order a synced state combines them: the pose (odom),
#: the yaw rate (imu) and the mode (state).
STATE_STREAMS = ("odom", "imu", "state")


@dataclass(frozen=True)
class Arrival:
    """A buffered sample's message and when it arrived (server clock: `sync_in`)."""

    msg: Any
    received: float


def frame_to_publish(frame_stamps: Sequence[float], caught_up_to: float, now: float,
                     frame_wait: float) -> int | None:
    """Index of the newest waiting frame that is ready, or None: ready when the camera
    robot's streams have caught up with its stamp (its pose is the one at the stamp, not
    an extrapolation) or it has waited `frame_wait`. The older ones are superseded."""
    ready = [i for i, t in enumerate(frame_stamps) if t <= caught_up_to or not now - t < frame_wait]
    return ready[-1] if ready else None


def camera_pose_at(odom: Odometry, t_frame: float, robot: RobotConfig, k_sigma: float) -> Pose:
    """The camera robot's pose for its frame stamped `t_frame`, from the odometry sample
    nearest to it: that sample's pose, its σ grown by what the platform can move between
    the two stamps (|v| ≤ v_max + δv plus the disturbance, |ω| likewise, as for a held
    robot's initial set), in σ units, since gate 3 multiplies σ by k_σ. The two stamps may
    be up to ε_t (50 ms) apart: turning at 1 rad/s that is 0.05 rad, 0.25 m sideways at
    5 m, which the sample's own σ_θ (0.01) did not cover (red-team finding)."""
    gap = abs(t_frame - odom.stamp)
    wx, wy, wt = robot.disturbance
    grow_xy = (robot.v_max + robot.dv + max(wx, wy)) * gap / k_sigma
    grow_theta = (robot.omega_max + robot.domega + wt) * gap / k_sigma
    return Pose(x=odom.x, y=odom.y, theta=odom.theta, sigma_xy=odom.sigma_xy + grow_xy,
                sigma_theta=odom.sigma_theta + grow_theta)


def synced_packet(admitted: Sequence[RobotAdmission], *, cycle_id: int, now: float, sync_out: float,
                  frame: FrameRef | None) -> SyncedPacket:
    """A packet of these robots' states (samples hold `Arrival`s of their
    `STATE_STREAMS`). The trace's `sensor` mark is the oldest stamp of
    the admitted robots: a held robot's old state is its own, carried with its age for
    the others' tubes, not the start of every robot's latency."""
    robots = {}
    used: list[Sample] = []
    for adm in admitted:
        rid = adm.robot_id
        od_s, im_s, st_s = (adm.samples[(rid, s)] for s in STATE_STREAMS)
        if adm.held is None:
            used.extend(adm.samples.values())
        od: Odometry = od_s.value.msg
        robots[rid] = SyncedRobotState(
            robot_id=rid,
            pose=Pose(x=od.x, y=od.y, theta=od.theta, sigma_xy=od.sigma_xy, sigma_theta=od.sigma_theta),
            v=od.v, omega=od.omega, yaw_rate=im_s.value.msg.yaw_rate, mode=st_s.value.msg.mode,
            streams=[StreamStamp(stream=k[1], seq=x.seq, stamp=x.stamp)
                     for k, x in adm.samples.items() if k[0] == rid],
            held=f"{adm.held.reason}: {adm.held.detail}" if adm.held is not None else None,
        )
    trace = LatencyTrace(marks={"sensor": min(x.stamp for x in used),
                                "sync_in": max(x.value.received for x in used),
                                "sync_out": sync_out})
    skew = max((a.skew for a in admitted if a.held is None), default=0.0)
    return SyncedPacket(cycle_id=cycle_id, stamp=now, robots=robots, frame=frame, skew=skew, trace=trace)
