"""One team cycle of the reach gate, as `ReachService.on_packet` runs it, for the tests.

The service publishes each robot's Decision as soon as it is settled; the tests collect
them. Same order, same calls: prepare, plan the tubes once, then verify and settle robot
by robot against the ledger as it stands."""

from __future__ import annotations

from contracts import Decision, SyncedPacket
from services.reach.decide import TeamCycle, TeamGate


def team_cycle(gate: TeamGate, packet: SyncedPacket, now: float) -> tuple[TeamCycle, dict[str, Decision]]:
    cycle = gate.prepare_cycle(packet, now)
    committed, planned = gate.plan_tubes(cycle)
    out = {}
    for rid in gate.robots:
        decision, result = gate.verify(cycle, rid, committed, planned)
        out[rid] = gate.settle(cycle, rid, decision, result, committed)
    return cycle, out
