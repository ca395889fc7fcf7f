"""Where a controller with torque feedback reads its element torques, as the command line
and the studies name it (no ROS here: the studies' workers import it)."""
from __future__ import annotations

from hm440_observer.estimator import estimator_names
from hm440_sim.config import ConfigError

TORQUES_TRUTH = "truth"


def torque_source(torques: str | None, estimator: str | None, controller: str | None = None) -> tuple[str, str | None]:
    """``--torques`` and ``--estimator`` -> (the TCU's torque feedback, hm440_tcu.interface.
    TORQUE_FEEDBACK; the observer's estimator or None). ``truth``: the plant's element torques,
    an oracle; an estimator's name: that estimator's, which the observer then runs. Naming a
    source for a ``controller`` that reads no torques is an error (it would be ignored)."""
    from hm440_tcu.controllers import uses_torques
    if torques and controller and not uses_torques(controller):
        raise ConfigError("--torques", "", f"controller {controller!r} reads no element torques "
                                          f"(smc does); leave --torques out")
    torques = torques or TORQUES_TRUTH
    if torques == TORQUES_TRUTH:
        return "truth", estimator
    if torques not in estimator_names():
        raise ConfigError("--torques", "", f"unknown torque source {torques!r} (truth or an estimator: "
                                          f"{', '.join(estimator_names())})")
    if estimator and estimator != torques:
        raise ConfigError("--torques", "", f"the controller reads {torques}'s torques but --estimator names "
                                          f"{estimator}: the observer runs one estimator")
    return "estimate", torques


def controller_entry(entry: str, where: str = "controller", field: str = "") -> tuple[str, str, str | None]:
    """A controller as a study names it: ``pid``, ``smc`` (the plant's torques) or
    ``smc@kalman`` (an estimator's) -> (controller, torque feedback, estimator or None)."""
    from hm440_tcu.controllers import check_controller
    name, _, torques = entry.partition("@")
    check_controller(name, where, field)
    try:
        feedback, estimator = torque_source(torques or None, None, name)
    except ConfigError as exc:
        raise ConfigError(where, field, f"{entry!r}: {exc.message}") from None
    return name, feedback, estimator


def torque_label(controller: str, torques: str | None) -> str:
    """How outputs name a controller with torque feedback: ``smc (truth torques, oracle)``."""
    from hm440_tcu.controllers import uses_torques
    if not controller or not uses_torques(controller):
        return controller
    torques = torques or TORQUES_TRUTH
    return f"{controller} ({torques} torques{', oracle' if torques == TORQUES_TRUTH else ''})"
