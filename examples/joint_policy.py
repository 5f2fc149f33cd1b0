"""An example joint-level plug-in: stand in the home posture with every cup on.

    welch-sim run wall_climb --policy examples/joint_policy.py:make --level joint

A joint-level policy returns every joint target itself: a mapping with ``q`` (24 joint
targets [rad], ``leg1_q1 .. leg6_q4``) and ``suction`` (6 values in [0, 1]), or a
``controllers.interface.Action``. The testbed clamps the targets into the joint ranges,
ramps the servos to them over the tick and checks the robot at every physics step.
Here the robot holds still: on the wall it stays put, and the tracking error grows as
the reference moves away (the summary says so).
"""


def make(suction: float = 1.0):
    """The factory: a callable policy ``observation -> action``."""

    def stand(observation):
        del observation
        return {"q": [0.0] * 24, "suction": [suction] * 6}

    return stand
