"""Optimistic proposer: PROCEED for every robot, whatever the scene says.

The baseline the paper's comparison needs (a planner that always wants to go) and the
way to see the reach gate decide on its own: with the rule reasoner a hazard ahead is
already answered by a REPLAN or HOLD proposal and the engine never runs. Selecting it
(`reasoner.backend: optimistic`, `reachgate sim --reasoner optimistic`) removes no check:
the proposal only shapes the candidate set, and gate 4 alone approves motion.
"""

from __future__ import annotations

from typing import Any

from contracts import Action
from services.reasoner.backends.base import ReasonerContext


class OptimisticProposer:
    name = "optimistic"

    async def propose(self, context: ReasonerContext) -> dict[str, Any]:
        per_robot = {rid: Action.PROCEED.value for rid in context.robots}
        return {"action": Action.PROCEED.value, "per_robot": per_robot,
                "rationale": "optimistic proposer: always PROCEED (the gate decides)"}
