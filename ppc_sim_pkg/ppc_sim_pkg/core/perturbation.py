"""What a robustness run changes in the world the controller does not know: one run's draws.

A :class:`Perturbation` holds the factors of one run of :func:`~.runners.run_sampled`:

* ``payload_kg``: a point mass [kg] at the end-effector frame (the controller's
  ``ee_frame``), added to the inertia of that frame's parent joint at the frame's placement;
* ``mass_scale``: every body's mass and rotational inertia times this factor [-] (the
  centres of mass stay), before the payload is added;
* ``friction``: viscous joint friction B [N m s/rad] in the plant (``Plant.friction``: the
  torque -B qd), one number for every joint or one per joint;
* ``delay_jitter``: each command is late by its own number of periods, drawn uniformly in
  [delay - jitter, delay + jitter] (``delay`` is the run's mean command delay, clipped to
  [0, 10]); commands act when they arrive, in the order they arrive (a late command can
  arrive after a newer one and replace it, as on a network without sequence numbers);
* ``noise_q``, ``noise_qd``: Gaussian noise [rad], [rad/s] (standard deviation, one number
  for every joint or one per joint) on the joint positions and velocities the supervisor is
  given; the plant's state is not changed;
* ``disturbance_scale``: the scenario's disturbance D(t) times this factor [-] (a preset with
  ``disturbance: off`` stays undisturbed);
* ``seed``: the seed of the run's per-step draws (the delays, the noise): three independent
  streams of ``numpy.random.SeedSequence(seed)``, so that switching one factor off does not
  change the others' draws.

Only the plant is perturbed: the controller keeps the nominal model (it does not know the
payload, the masses or the friction). The defaults perturb nothing: a run with
``Perturbation()`` is the unperturbed run, bit for bit.

Pure: numpy and Pinocchio, no ROS.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, fields

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray
from ppc_controller_pkg.core.check.sampled_feasibility import MAX_DELAY_SAMPLES
from ppc_controller_pkg.core.errors import ParameterError
from ppc_controller_pkg.core.model.robot_model import RobotModel

FloatArray = NDArray[np.float64]

PerJoint = float | tuple[float, ...]
"""One number for every joint, or one per joint."""


def _per_joint(name: str, value: PerJoint, joints: int) -> FloatArray:
    """``value`` as one entry per joint.

    Raises:
        ParameterError: not one number or ``joints`` numbers.
    """
    out = np.array(value, dtype=float).reshape(-1)
    if out.size == 1:
        return np.full(joints, out[0])
    if out.size != joints:
        raise ParameterError(f"{name}={value!r} must be one number or {joints} (one per joint)")
    return out


@dataclass(frozen=True)
class Perturbation:
    """One run's draws (see the module docstring for each factor and its unit).

    Raises:
        ParameterError: a value that is not finite, or out of its range: payload_kg,
            friction, delay_jitter, noise_q, noise_qd >= 0; mass_scale > 0; seed >= 0.
    """

    payload_kg: float = 0.0
    mass_scale: float = 1.0
    friction: PerJoint = 0.0
    delay_jitter: float = 0.0
    noise_q: PerJoint = 0.0
    noise_qd: PerJoint = 0.0
    disturbance_scale: float = 1.0
    seed: int = 0

    def __post_init__(self) -> None:
        """Check every factor (see the class docstring)."""
        for f in fields(self):
            value = getattr(self, f.name)
            entries = value if isinstance(value, tuple) else (value,)
            for entry in entries:
                if isinstance(entry, bool) or not isinstance(entry, (int, float)) or not \
                        math.isfinite(entry):
                    raise ParameterError(f"{f.name}={value!r} must be finite numbers")
        nonnegative = (("payload_kg", self.payload_kg), ("delay_jitter", self.delay_jitter),
                       ("friction", self.friction), ("noise_q", self.noise_q),
                       ("noise_qd", self.noise_qd), ("seed", self.seed))
        for name, value in nonnegative:
            if min(value if isinstance(value, tuple) else (value,)) < 0.0:
                raise ParameterError(f"{name}={value!r} must be >= 0")
        if not self.mass_scale > 0.0:
            raise ParameterError(f"mass_scale={self.mass_scale!r} must be > 0")
        if not isinstance(self.seed, int):
            raise ParameterError(f"seed={self.seed!r} must be an integer")

    @property
    def changes_model(self) -> bool:
        """Whether the plant's inertias differ from the model's (a payload or a mass scale)."""
        return self.payload_kg != 0.0 or self.mass_scale != 1.0

    @property
    def nominal(self) -> bool:
        """Whether nothing is perturbed (every factor at its default; the seed is not used)."""
        defaults = Perturbation(seed=self.seed)
        return self == defaults

    def as_dict(self) -> dict[str, float | int | list[float]]:
        """The factors as JSON values (tuples as lists), in the order of the fields."""
        out: dict[str, float | int | list[float]] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            out[f.name] = list(value) if isinstance(value, tuple) else value
        return out


def perturbed_model(model: RobotModel, perturbation: Perturbation) -> RobotModel:
    """The plant's robot: ``model`` with its masses scaled and the payload at its end effector.

    Every body's inertia (mass and rotational inertia about its centre of mass) is scaled by
    ``mass_scale``; then a point mass of ``payload_kg`` at the origin of ``model.ee_frame`` is
    added to the inertia of the frame's parent joint. ``model`` itself is not changed (its
    joints, limits and frames are shared); without a change it is returned as it is.

    Raises:
        ParameterError: a payload on a model without an end-effector frame (``universe``).
    """
    if not perturbation.changes_model:
        return model
    pinocchio_model = pin.Model(model.model)  # a copy
    scale = perturbation.mass_scale
    if scale != 1.0:
        for i in range(1, pinocchio_model.njoints):
            inertia = pinocchio_model.inertias[i]
            pinocchio_model.inertias[i] = pin.Inertia(inertia.mass * scale, inertia.lever.copy(),
                                                      inertia.inertia * scale)
    if perturbation.payload_kg > 0.0:
        frame_id = pinocchio_model.getFrameId(model.ee_frame)
        frame = pinocchio_model.frames[frame_id]
        if frame.parentJoint == 0:
            raise ParameterError(f"payload_kg={perturbation.payload_kg}: the model's end-effector "
                                 f"frame {model.ee_frame!r} is not on a moving body")
        joint = frame.parentJoint
        payload = pin.Inertia(perturbation.payload_kg, frame.placement.translation.copy(),
                              np.zeros((3, 3)))
        pinocchio_model.inertias[joint] = pinocchio_model.inertias[joint] + payload
    out = copy.copy(model)  # the same joints, limits, frames and inverse kinematics
    out.model = pinocchio_model
    out.data = pinocchio_model.createData()
    return out


@dataclass(frozen=True)
class StepDraws:
    """The per-step draws of a run: each command's delay and each state's sensor noise.

    Attributes:
        delays: the delay of the command answering state k [periods], (N,); None without
            jitter (every command ``delay`` late).
        noise_q: the noise added to q of state k [rad], (N, n); None without noise.
        noise_qd: the noise added to qd of state k [rad/s], (N, n); None without noise.
    """

    delays: FloatArray | None
    noise_q: FloatArray | None
    noise_qd: FloatArray | None


def step_draws(perturbation: Perturbation, *, samples: int, joints: int,
               delay: float) -> StepDraws:
    """The delays and the noise of a run of ``samples`` states, from ``perturbation.seed``.

    Each kind has its own stream (``SeedSequence(seed).spawn(3)``: delays, noise on q, noise
    on qd), drawn only when its factor is set. delay_k = clip(delay + jitter u_k, 0, 10),
    u_k uniform in [-1, 1); noise = std * N(0, 1) per joint.

    Raises:
        ParameterError: a noise level that is not one number or one per joint.
    """
    streams = np.random.SeedSequence(perturbation.seed).spawn(3)
    delays = None
    if perturbation.delay_jitter > 0.0:
        u = np.random.default_rng(streams[0]).uniform(-1.0, 1.0, samples)
        delays = np.clip(delay + perturbation.delay_jitter * u, 0.0, MAX_DELAY_SAMPLES)
    noise: list[FloatArray | None] = []
    for name, stream in (("noise_q", streams[1]), ("noise_qd", streams[2])):
        std = _per_joint(name, getattr(perturbation, name), joints)
        if not np.any(std > 0.0):
            noise.append(None)
            continue
        noise.append(std * np.random.default_rng(stream).standard_normal((samples, joints)))
    return StepDraws(delays, noise[0], noise[1])


def friction_of(perturbation: Perturbation, joints: int) -> FloatArray:
    """B per joint [N m s/rad] (``Plant.friction``).

    Raises:
        ParameterError: not one number or one per joint.
    """
    return _per_joint("friction", perturbation.friction, joints)
