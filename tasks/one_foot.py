"""one_foot: shift the CoM over the left foot, break the right contact, lift the right foot.

The sequence of the analytic- and QP-controller issues: the CoM moves over the left sole
in 1.5 s, the right contact is broken with a ramp, the right foot rises 5 cm and the
robot holds on one foot for 3 s. Success: no fall, the right foot 4 cm or more above the
ground at the end, and the left foot slipping less than 2 mm.

The numbers are Talos's; on another robot the lift and the slip limit scale with the CoM height
and the timing with the pendulum time √(h/g) (``scaled``).
"""

import numpy as np

from wbc.behaviour import Outcome
from wbc.humanoid import HumanoidBehaviour
from wbc.motion.pose import linear6
from wbc.trajectories import MinJerk


class OneFoot(HumanoidBehaviour):
    name = "one_foot"
    description = "CoM over the left foot in 1.5 s, right contact broken with a ramp, right foot lifted 5 cm, 3 s hold"
    duration = 6.5
    tags = ("quick", "balance")
    scaled = {"t_shift": "time", "shift_time": "time", "t_break": "time", "lift_time": "time", "lift_delay": "time",
              "transition": "time", "duration": "time", "lift": "length", "min_lift": "length",
              "slip_limit": "length"}
    t_shift, shift_time = 0.5, 1.5
    t_break = 2.3
    transition = 0.3  # contact break ramp [s]
    lift, lift_time = 0.05, 0.7
    lift_delay = 0.05  # the lift starts this long after the break [s]
    min_lift = 0.04  # success: the right foot at least this high at the end [m]
    slip_limit = 0.002

    def build(self) -> None:
        left, right = self.feet["left"], self.feet["right"]
        self.schedule.add(left, 0.0, ramp_in=False)
        self.schedule.add(right, 0.0, self.t_break, ramp_in=False)
        target = self.com0.copy()
        target[:2] = self.sole0["left"].translation[:2]
        self.com_traj = MinJerk(self.com0, target, self.t_shift, self.shift_time)
        p0 = self.sole0["right"].translation
        self.lift_traj = MinJerk(p0, p0 + np.array([0.0, 0.0, self.lift]), self.t_break + self.lift_delay,
                                self.lift_time)

    def references(self, t: float) -> None:
        self.track_com(self.com_traj, t)
        swing = t >= self.t_break
        self.set_swing("right", swing)
        if swing:
            p, v, a = self.lift_traj(t)
            task = self.foot_tasks["right"]
            task.set_reference(p, velocity=linear6(v), acceleration=linear6(a))

    def evaluate(self, log) -> Outcome:
        out = super().evaluate(log)
        lift = float(log.pos["foot_right"][-1, 2] - log.pos["foot_right"][0, 2])
        slip = float(np.max(np.linalg.norm(log.pos["foot_left"][:, :2] - log.pos["foot_left"][0, :2], axis=1)))
        out.metrics.update(right_foot_lift_m=lift, left_foot_slip_m=slip)
        if out.success and lift < self.min_lift:
            out.success, out.failure = False, f"right foot lifted only {lift * 100:.1f} cm"
        if out.success and slip > self.slip_limit:
            out.success, out.failure = False, f"left foot slipped {slip * 1000:.1f} mm"
        return out
