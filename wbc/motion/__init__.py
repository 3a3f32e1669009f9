"""Motion helpers of the behaviours: inverse kinematics, planners, force distributions, measurements.

A behaviour file (``tasks/*.py``) only scripts: it names its phases, timings and gains and calls
these helpers, which take the robot's description (its :class:`~wbc.robot.RobotModel`: feet, hands,
torso frames, joint chains found from the kinematic tree, limits) rather than one robot's joint
names. None of them imports ``tasks/``.

* :mod:`wbc.motion.ik`: postures by inverse kinematics (stance with a CoM target, squat, a reach
  to a point with a tool axis, a two-level multi-contact posture) and the joint chains of limbs.
* :mod:`wbc.motion.jump`: the zero-angular-momentum trunk lean of a vertical CoM motion and the
  take-off feasibility of a push.
* :mod:`wbc.motion.gait`: footstep plans beyond straight walking (side steps).
* :mod:`wbc.motion.ladder`: the geometry and the one-limb-at-a-time plan of a ladder climb.
* :mod:`wbc.motion.pose`: a frame's pose moved by minimum jerk (a hand's reach).
* :mod:`wbc.motion.forces`: contact-force targets (the double-support split of the horizontal
  force, the least-torque static distribution over a contact set, sliding friction).
* :mod:`wbc.motion.measure`: measurements from a run's log (runs of a flag, path length, the jump's).
"""
