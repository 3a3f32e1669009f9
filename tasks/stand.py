"""stand: 10 s in double support with a lateral push on the torso at 2 s (the paper, V.A).

Success: no fall (the base stays above 70 % of its nominal height) and no body but the
feet touches the ground. Also measured: the CoM error at rest.
"""

import numpy as np

from wbc.behaviour import Outcome, Push
from wbc.humanoid import HumanoidBehaviour


class Stand(HumanoidBehaviour):
    name = "stand"
    description = "double support for 10 s; a lateral push (--push N) on the torso at 2 s for 0.1 s"
    duration = 10.0
    tags = ("quick", "benchmarking", "push")
    push_time = 2.0
    push_duration = 0.1

    def build(self) -> None:
        for c in self.feet.values():
            self.schedule.add(c, 0.0, ramp_in=False)

    def disturbances(self):
        if self.push <= 0:
            return []
        return [Push(self.push_time, self.robot.profile.torso, (0.0, self.push, 0.0), self.push_duration)]

    def evaluate(self, log) -> Outcome:
        out = super().evaluate(log)
        # "at rest": after the initial settling and before the push, and again 4 s after it
        rest = (log.t > 1.0) & ((log.t < self.push_time) | (log.t > self.push_time + 4.0) | (self.push <= 0))
        if rest.any():
            err = np.linalg.norm(log.com[rest] - log.com_ref[rest], axis=1)
            out.metrics["com_error_rest_max_m"] = float(err.max())
        if self.push > 0 and log.n:
            after = log.t > self.push_time
            if after.any():
                dev = np.linalg.norm(log.com[after, :2] - log.com_ref[after, :2], axis=1)
                out.metrics["push_com_excursion_m"] = float(dev.max())
        return out
