"""Per-message link model of the simulated lab (scenario `network`).

`Link.deliver_at(t_send)` returns the simulated arrival time of one message, or None
when the message is lost. Delay = mean + jitter·N(0, 1), truncated at zero; loss is an
independent Bernoulli draw per message. The runner keeps one Link per direction and
robot, so links are independent and deterministic given the seed and send sequence.
Messages on one link may overtake each other when jitter exceeds their spacing, as on
a real network; the sync gate's seq checks are what handle that.
"""

from __future__ import annotations

import numpy as np

from shared.sim.scenario import Network


class Link:
    def __init__(self, config: Network, seed: int, *, name: str = "") -> None:
        self.config = config
        self.name = name
        key = [seed, *(ord(c) for c in name)]
        self._rng = np.random.default_rng(np.random.SeedSequence(key))
        self.sent = 0
        self.dropped = 0

    def deliver_at(self, t_send: float) -> float | None:
        self.sent += 1
        u, z = self._rng.random(), self._rng.standard_normal()
        if u < self.config.drop_probability:
            self.dropped += 1
            return None
        return t_send + max(0.0, self.config.delay_mean_s + self.config.jitter_s * float(z))
