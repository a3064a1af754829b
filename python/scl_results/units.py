"""Physical kind, display unit and scale of scl signal names.

Mass-spring-damper: <mass>.x position [m], <mass>.v velocity [m/s], <mass>.f force [N].
Quadrotor (state names contain phi/theta): phi theta psi angles (rad, shown in deg), p q r
angular rates (shown in deg/s), x y z positions [m], u v w velocities [m/s]; inputs f_t [N],
tau_* [N·m], Omega1..4 rotor speeds [rad/s]. A reference takes the unit of the state it tracks;
"<ref>.rate" the rate unit of <ref>'s.
"""

import math

DEG = 180.0 / math.pi

LEVEL, RATE, OTHER = "level", "rate", "other"


class Unit:
    def __init__(self, kind, quantity, unit, scale=1.0, angle=False):
        self.kind = kind  # LEVEL (position/angle), RATE (velocity/angular rate) or OTHER
        self.quantity = quantity  # "position", "angle", "velocity", "angular rate", …
        self.unit = unit  # display unit, "" if unknown
        self.scale = scale  # stored value × scale = displayed value
        self.angle = angle

    def label(self, name=None):
        u = " [%s]" % self.unit if self.unit else ""
        return ("%s%s" % (name, u)) if name else (self.quantity + u)


_QUAD_STATES = {
    "phi": Unit(LEVEL, "angle", "deg", DEG, True),
    "theta": Unit(LEVEL, "angle", "deg", DEG, True),
    "psi": Unit(LEVEL, "angle", "deg", DEG, True),
    "p": Unit(RATE, "angular rate", "deg/s", DEG, True),
    "q": Unit(RATE, "angular rate", "deg/s", DEG, True),
    "r": Unit(RATE, "angular rate", "deg/s", DEG, True),
    "x": Unit(LEVEL, "position", "m"),
    "y": Unit(LEVEL, "position", "m"),
    "z": Unit(LEVEL, "position", "m"),
    "u": Unit(RATE, "velocity", "m/s"),
    "v": Unit(RATE, "velocity", "m/s"),
    "w": Unit(RATE, "velocity", "m/s"),
}


def is_quadrotor(state_names):
    return any(s in ("phi", "theta") for s in state_names)


def state_unit(name, state_names):
    if is_quadrotor(state_names) and name in _QUAD_STATES:
        return _QUAD_STATES[name]
    if name.endswith(".x"):
        return Unit(LEVEL, "position", "m")
    if name.endswith(".v"):
        return Unit(RATE, "velocity", "m/s")
    return Unit(LEVEL, "state", "")


def rate_of(u):
    """The unit of the time derivative of a LEVEL unit."""
    if u.angle:
        return Unit(RATE, "angular rate", "deg/s", DEG, True)
    if u.unit == "m":
        return Unit(RATE, "velocity", "m/s")
    return Unit(RATE, "rate", (u.unit + "/s") if u.unit else "1/s", u.scale)


def reference_unit(ref, stage):
    """Unit of a reference signal, from the state that tracks it (or its base's)."""
    for s, r in stage.tracking_pairs():
        if r == ref and s in stage.state_names:
            return state_unit(s, stage.state_names)
    if ref.endswith(".rate"):
        base = ref[: -len(".rate")]
        for s, r in stage.tracking_pairs():
            if r == base and s in stage.state_names:
                return rate_of(state_unit(s, stage.state_names))
        return Unit(RATE, "reference rate", "")
    return Unit(LEVEL, "reference", "")


def input_unit(name):
    if name.startswith("Omega"):
        return Unit(OTHER, "rotor speed", "rad/s")
    if name == "f_t" or name.endswith(".f") or name.startswith("f_"):
        return Unit(OTHER, "force", "N")
    if name.startswith("tau"):
        return Unit(OTHER, "torque", "N·m")
    return Unit(OTHER, "input", "")


def stored_unit(u):
    """The unit of the stored value (SI: angles in rad), where `u.unit` is the display unit."""
    if u.angle:
        return "rad" if u.kind == LEVEL else "rad/s"
    return u.unit
