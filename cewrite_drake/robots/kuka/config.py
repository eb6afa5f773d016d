"""The KUKA section of a writing scenario (``robot: !KukaRobot {...}``)."""

# (No "from __future__ import annotations": yaml_load_typed reads the dataclass field types.)

import dataclasses
import math
from dataclasses import dataclass, field, fields, replace

from ...errors import UserError
from ...numerics.fields import check_fields, non_negative, positive
from ...learning.letters import LetterSource
from ..interface import check_interface

GAINS = ("learned", "constant")
WEIGHT_FRAMES = ("local", "global")
TOOL_MODELS = ("apparent_mass", "point_mass")
ESTIMATORS = ("perfect", "finite_difference", "filtered_difference", "kalman")
#: Largest sensor noise we accept (beyond these a "sensor" carries no information at all).
MAX_ENCODER_NOISE_RAD = 0.01
MAX_FT_NOISE_N = 10.0


@dataclass
class KukaSensors:
    """What the KUKA's controller measures (defaults: an iiwa-class arm with a wrist F/T sensor).

    Joint encoders measure positions only (no velocity sensor); the wrist force/torque sensor
    sits at the pen mount. Default levels (reports/kuka_lqg.md says where from): encoder noise
    2e-5 rad per joint (about 16 um at the pen tip), a 20-bit encoder's step (2 pi / 2^20 rad);
    F/T noise 0.05 N per axis, a per-run bias of 0.05 N per axis, a 100 Hz low-pass.

    Attributes:
        encoder_noise_rad: standard deviation of the white noise on each joint position [rad].
        encoder_step_rad: quantisation step of the encoders [rad] (0: none).
        ft_noise_N: standard deviation of the white noise on each force axis [N].
        ft_bias_N: standard deviation of the constant bias per force axis, drawn once per run
            from the scenario's seed [N].
        ft_cutoff_hz: cutoff of the sensor's first-order low-pass [Hz].
        torque_noise_N_m: standard deviation of the white noise on each joint's external torque
            ``iiwa.torque_external`` [N m] (0: none).
    """

    encoder_noise_rad: float = 2e-5
    encoder_step_rad: float = 2.0 * math.pi / 2**20
    ft_noise_N: float = 0.05
    ft_bias_N: float = 0.05
    ft_cutoff_hz: float = 100.0
    torque_noise_N_m: float = 0.0

    def validate(self, where: str, controller_period: float) -> None:
        check_fields(self, {f.name: non_negative() for f in fields(self)}, error=lambda m: UserError(f"{where}.{m}"))
        limits = {"encoder_noise_rad": MAX_ENCODER_NOISE_RAD, "encoder_step_rad": MAX_ENCODER_NOISE_RAD,
                  "ft_noise_N": MAX_FT_NOISE_N, "ft_bias_N": MAX_FT_NOISE_N,
                  "torque_noise_N_m": MAX_FT_NOISE_N}
        for name, limit in limits.items():
            if getattr(self, name) > limit:
                raise UserError(f"{where}.{name} = {getattr(self, name):g} is absurd (at most {limit:g})")
        nyquist = 0.5 / controller_period
        if not 0 < self.ft_cutoff_hz <= nyquist:
            raise UserError(
                f"{where}.ft_cutoff_hz must be in (0, {nyquist:g}] Hz (the controller's Nyquist frequency), "
                f"got {self.ft_cutoff_hz:g}"
            )


@dataclass
class KukaPenUp:
    """The pen-up phase of a text (a plan with several strokes; a single letter never lifts).

    Between two strokes the pen lifts to ``lift_height_m`` (z under position control, the force
    regulator's integral frozen and applied as the feedforward of the model's gravity error it
    learned), travels to the next stroke's start, lowers to ``guard_height_m`` and descends at
    ``descent_speed_m_per_s`` until the wrist sensor reads ``touch_force_N``; the force regulator
    then takes over, its set point ramped from the touch force to ``robot.pen_force_N`` at
    ``force_ramp_N_per_s``, and the stroke starts ``settle_s`` after the planned touch-down.

    Attributes:
        writing_speed_m_per_s: mean pen speed along a stroke [m/s] (a stroke's duration is its
            length over it).
        dwell_s: how long the pen stays down at a stroke's end before it lifts [s] (the pen
            catches up its lag on the paper, so the lift starts where the stroke ends).
        lift_height_m: the pen tip's height above the paper during a transit [m].
        transit_speed_m_per_s: peak speed of the travel between strokes [m/s] (min-jerk).
        lift_s: duration of the lift and of the lowering [s] each.
        guard_height_m: height above the paper where the guarded descent starts [m].
        descent_speed_m_per_s: speed of the guarded descent [m/s].
        settle_s: time from the planned touch-down to the next stroke's start [s].
        touch_force_N: normal force on the wrist sensor that counts as touching the paper [N].
        force_ramp_N_per_s: rate of the force set point's ramp after a touch-down [N/s].
        release_s: time constant of the pen's unloading at a lift [s] (the press decays, the
            height control takes over without a kick).
        k_z_per_s2, d_z_per_s: the pen's height control in the air, in acceleration units
            (a_z = zddot_ref + k (z_ref - z) + d (zdot_ref - zdot)) [1/s^2, 1/s].
    """

    writing_speed_m_per_s: float = 0.02
    dwell_s: float = 0.2
    lift_height_m: float = 0.005
    transit_speed_m_per_s: float = 0.1
    lift_s: float = 0.08
    guard_height_m: float = 0.001
    descent_speed_m_per_s: float = 0.005
    settle_s: float = 0.3
    touch_force_N: float = 0.5
    force_ramp_N_per_s: float = 10.0
    release_s: float = 0.03
    k_z_per_s2: float = 900.0
    d_z_per_s: float = 60.0

    def validate(self, where: str, pen_force_N: float) -> None:
        check_fields(self, {f.name: positive() for f in fields(self)}, error=lambda m: UserError(f"{where}.{m}"))
        if self.guard_height_m >= self.lift_height_m:
            raise UserError(f"{where}.guard_height_m ({self.guard_height_m:g} m) must be below lift_height_m "
                            f"({self.lift_height_m:g} m)")
        if self.lift_height_m > 0.1:
            raise UserError(f"{where}.lift_height_m = {self.lift_height_m:g} m is absurd for a pen lift (at most 0.1 m)")
        if pen_force_N > 0 and self.touch_force_N >= pen_force_N:
            raise UserError(f"{where}.touch_force_N ({self.touch_force_N:g} N) must be below robot.pen_force_N "
                            f"({pen_force_N:g} N): the touch is detected before the pen presses")


#: The arm's joints.
NUM_JOINTS = 7
#: Largest relative inertia error a plant may draw (a factor 1 - e must stay a mass).
MAX_RELATIVE_ERROR = 0.9
FORCE_SENSORS = ("wrist", "joint_torque")


def _check_joint_lists(section, where: str, names) -> None:
    """Each of ``names`` in ``section``: a per-joint list of NUM_JOINTS finite, non-negative values,
    or [] (none); anything else is one UserError naming the field."""
    for name in names:
        value = getattr(section, name)
        if len(value) not in (0, NUM_JOINTS):
            raise UserError(f"{where}.{name} must list {NUM_JOINTS} joints or none, got {value}")
        if not all(isinstance(v, (int, float)) and math.isfinite(v) and v >= 0 for v in value):
            raise UserError(f"{where}.{name} must be finite and non-negative, got {value}")


@dataclass
class KukaPlant:
    """How the simulated arm differs from the nominal model its controller, LQR design and
    estimator use (they are never told these values). Drawn once per run from the scenario's
    simulation seed (each quantity its own draw), reported in ``metrics.json`` (``plant``).

    Default: the plant is the model (every error 0, the model files' 0.5 N m s/rad damping).

    Attributes:
        link_mass_error: half-range of each link's mass factor, ``1 + e U(-1, 1)`` (0.1: +-10 %).
        link_inertia_error: half-range of each link's rotational-inertia factor (its own draw).
        pen_mass_error: half-range of the pen's (and its mount's) mass and inertia factor.
        coulomb_N_m: (7,) or [] the joints' Coulomb friction [N m] (smoothed, no stiction), each
            scaled by its own ``1 + friction_error U(-1, 1)``; []: none.
        viscous_N_m_s_per_rad: (7,) or [] the joints' true viscous friction [N m s/rad] (each scaled
            like the Coulomb); []: the model's damping.
        friction_error: half-range of each friction coefficient's factor.
        actuation_jitter_s: jitter of the actuation delay (``robot.actuation_delay_s``) [s],
            uniform per plant step; at most the delay.
        sensing_delay_s: delay of the encoders and joint torque sensors behind the plant [s].
        sensing_jitter_s: its jitter [s]; at most the sensing delay.
        seed: the plant's own seed (one robot for several runs whose noise differs, e.g. a
            pushed and an unpushed run); -1: the scenario's simulation seed (a new robot per seed).
    """

    link_mass_error: float = 0.0
    link_inertia_error: float = 0.0
    pen_mass_error: float = 0.0
    coulomb_N_m: list[float] = field(default_factory=list)
    viscous_N_m_s_per_rad: list[float] = field(default_factory=list)
    friction_error: float = 0.0
    actuation_jitter_s: float = 0.0
    sensing_delay_s: float = 0.0
    sensing_jitter_s: float = 0.0
    seed: int = -1

    @property
    def is_model(self) -> bool:
        """True when the plant is the nominal model (no error of any kind)."""
        return dataclasses.replace(self, seed=-1) == KukaPlant()

    def validate(self, where: str, actuation_delay_s: float) -> None:
        if not (isinstance(self.seed, int) and self.seed >= -1):
            raise UserError(f"{where}.seed must be an integer >= -1 (-1: the scenario's seed), got {self.seed}")
        for f in fields(self):
            if f.name == "seed":
                continue
            value = getattr(self, f.name)
            values = value if isinstance(value, list) else [value]
            if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in values):
                raise UserError(f"{where}.{f.name} must be finite, got {value}")
            if any(v < 0 for v in values):
                raise UserError(f"{where}.{f.name} must be non-negative, got {value}")
        for name in ("link_mass_error", "link_inertia_error", "pen_mass_error", "friction_error"):
            if getattr(self, name) > MAX_RELATIVE_ERROR:
                raise UserError(f"{where}.{name} = {getattr(self, name):g} would draw a mass or friction of "
                                f"{1 - getattr(self, name):g} times the model or less (at most {MAX_RELATIVE_ERROR:g})")
        _check_joint_lists(self, where, ("coulomb_N_m", "viscous_N_m_s_per_rad"))
        if self.sensing_delay_s > 0.1:
            raise UserError(f"{where}.sensing_delay_s = {self.sensing_delay_s:g} s is absurd (at most 0.1 s)")
        for jitter, delay, name in ((self.actuation_jitter_s, actuation_delay_s, "actuation"),
                                    (self.sensing_jitter_s, self.sensing_delay_s, "sensing")):
            if jitter > delay:
                raise UserError(f"{where}.{name}_jitter_s ({jitter:g} s) is larger than the {name} delay ({delay:g} s)")


@dataclass
class KukaFrictionModel:
    """The joint friction the controller believes the arm has, and compensates in its torque
    (nominal values of the controller's own: it is never told the plant's draw, ``KukaPlant``).

    The compensation added to the command is ``b v + tau_c tanh(v / v_c)`` per joint, at the
    state estimate's velocity v [rad/s]. Default: the model files' viscous damping (0.5 N m s/rad
    per joint) and no Coulomb term (the plant that is the model has exactly that).

    Attributes:
        viscous_N_m_s_per_rad: (7,) or [] the viscous damping b it cancels [N m s/rad]; []: the
            model files' ``damping``. A joint damping cancelled beyond the true one is a negative
            damping of the arm: cancel what the joint surely has (a lower bound), not its mean.
        coulomb_N_m: (7,) or [] the Coulomb torque tau_c it feeds forward [N m]; []: none.
            Below the true level the joint stays passive (the residual friction dissipates).
        coulomb_velocity_rad_per_s: v_c, the tanh's smoothing velocity [rad/s] (> 0): below it
            the feed-forward fades out, so that the estimate's noise at rest does not dither the
            joints with +-tau_c.
    """

    viscous_N_m_s_per_rad: list[float] = field(default_factory=list)
    coulomb_N_m: list[float] = field(default_factory=list)
    coulomb_velocity_rad_per_s: float = 0.02

    def validate(self, where: str) -> None:
        _check_joint_lists(self, where, ("viscous_N_m_s_per_rad", "coulomb_N_m"))
        check_fields(self, {"coulomb_velocity_rad_per_s": positive()}, error=lambda m: UserError(f"{where}.{m}"))


@dataclass
class KukaRobot:
    """A KUKA iiwa14 writing with a pen on a table, under the LQR impedance of the letter's Q_t.

    Positions are metres in the world frame (robot base at the origin, z up).

    Attributes:
        weights_from: if given, the local weights q_local of this cost model are applied along
            the letter's own tangent/normal frame (Fig. 14); else the letter's own Q_t.
        letter_height_m: the letter's height on the table [m].
        center_xy: [x, y] world position of the letter's bounding-box centre [m].
        gains: ``learned`` (LQR of Q_t) or ``constant`` (isotropic, same mean stiffness unless
            ``constant_stiffness_N_per_m`` says otherwise).
        constant_stiffness_N_per_m: the constant gains' stiffness [N/m]; 0: the learned mean (at
            most ``max_stiffness_N_per_m``).
        control_cost_R: R = control_cost_R * I of the LQR [1/N^2].
        tool_model: the tool model of eq. (10): ``apparent_mass`` (time-varying A_t, B_t from
            the pen tip's apparent mass at the planned configurations, in the plane with z held
            by the contact) or ``point_mass`` (``tool_mass_kg``).
        tool_mass_kg: mass of the ``point_mass`` tool model [kg].
        max_stiffness_N_per_m: stiffness limit [N/m]: eigenvalues of K_t above it are clipped, and
            negative ones raised to 0 (5 kN/m: what an iiwa-class Cartesian impedance allows;
            the run's ``stiffness_clip`` metric counts the samples changed).
        velocity_weight: velocity weight of Qbar_t [s^2/m^2].
        pen_force_N: normal force the pen presses with [N] (the force regulator's set point).
        pen_force_kp: proportional gain of the force regulator on the measured normal force [N/N].
        pen_force_ki: its integral gain [1/s] (0 and 0: feedforward only, no force feedback).
        pen_force_i_max_N: anti-windup clamp of the integral [N].
        pen_down_damping_per_s: the pen's damping along the paper's normal while it writes, in
            acceleration units [1/s] (through the task inertia Lambda, whose normal apparent mass
            is 6-8 kg at the tip; 0: only the 40 N s/m force damping): it damps the pen bouncing
            on the paper's contact stiffness (a 6-10 Hz mode that the force loop, reading the
            force after the loop's delay, undamps from about 4 ms of actuation delay on).
        controller_period: the driver's status (and command) period, at which the impedance
            controller, its sensors and estimator tick [s] (an iiwa under FRI: 1 ms; Drake's
            ``IiwaDriver`` default: 5 ms); the LQR and the filter are designed at this step.
        estimator: what the controller acts on: ``perfect`` (the plant's exact q, v),
            ``finite_difference`` (encoder positions, velocity by backward difference),
            ``filtered_difference`` (that velocity low-passed at ``estimator_bandwidth_hz``, first
            order: a baseline of the push study) or
            ``kalman`` (the joint Kalman filter on the encoders, :func:`~.sensing.kalman_estimator`).
        estimator_bandwidth_hz: bandwidth of the Kalman filter's disturbance model [Hz].
        estimator_delay_s: the latency the Kalman filter's prediction assumes between a command
            and the acceleration it gives [s], whole controller periods (a design value: the
            filter is never told the plant's delay; 0: none).
        predictor_delay_s: the loop delay (sensing and actuation) the controller's state predictor
            is designed for [s] (0: no predictor; ``estimator: kalman`` only): the Kalman estimate,
            of the arm as the sensors saw it, is propagated over this delay with the commands the
            sensors have not yet seen, and the impedance acts on that prediction (a Smith-predictor
            state prediction, :func:`~.sensing.delay_predictor_gain`); the filter's model input
            is then the command of ``round(predictor_delay_s / controller_period)`` ticks before
            (``estimator_delay_s`` must be 0). A design value: the controller is never told the
            plant's draw.
        sensors: encoder and force/torque sensor levels.
        model_mass_error: relative error of every link mass in the controller's model (0.1:
            the controller believes the links 10 % heavier than they are).
        actuation_delay_s: delay between the commanded and the applied torque [s] (0: none);
            a multiple of the plant's time step unless ``plant`` gives it a jitter (then any
            delay: the applied torque is interpolated between the commands).
        plant: how the simulated arm differs from the model (:class:`KukaPlant`).
        friction_model: the joint friction the controller compensates (:class:`KukaFrictionModel`;
            its own nominal values, never the plant's).
        disturbance_compensation: the fraction g in [0, 1] of the Kalman filter's disturbance
            acceleration d (what the arm does beyond the model, the measured pen force and the
            friction model: the friction's residual, the inertia errors) that the controller
            cancels, tau -= g M d (a disturbance observer; ``estimator: kalman`` only; 0: none).
        force_sensor: what the pen-force regulator reads: ``wrist`` (the wrist force/torque
            sensor, an add-on) or ``joint_torque`` (the iiwa's own joint torque sensors:
            ``iiwa.torque_external`` through the pen tip's Jacobian).
        interface: how the controller reaches the station: ``in_process`` (one diagram) or
            ``lcm`` (the driver's ``lcmt_iiwa_status`` / ``lcmt_iiwa_command`` messages on
            ``lcm_bus``, to ``cewrite station`` or a real iiwa behind ``drake-iiwa-driver``).
        lcm_bus: the name of the scenario's ``lcm_buses`` entry the messages travel on.
        pen_up: the pen-up phase between the strokes of a text (:class:`KukaPenUp`; ``cewrite write``).
        tare_s: a single letter's approach from the air (0: none, the pen starts on the paper):
            the run starts with the pen tip ``pen_up.guard_height_m`` above the letter's start,
            held there ``tare_s`` seconds while the joint torque sensors are tared (the external
            torque known to be zero: what they read is the gravity the driver's model misses),
            then the guarded descent of ``pen_up`` and the force ramp, all before the writing.
    """

    weights_from: LetterSource = field(default_factory=LetterSource)
    weights_frame: str = "local"
    letter_height_m: float = 0.10
    center_xy: list[float] = field(default_factory=lambda: [0.6, 0.0])
    gains: str = "learned"
    constant_stiffness_N_per_m: float = 0.0
    control_cost_R: float = 0.01
    tool_model: str = "apparent_mass"
    tool_mass_kg: float = 3.0
    max_stiffness_N_per_m: float = 5000.0
    velocity_weight: float = 1e-4
    pen_force_N: float = 2.0
    pen_force_kp: float = 1.0
    pen_force_ki: float = 20.0
    pen_force_i_max_N: float = 1.0
    pen_down_damping_per_s: float = 0.0
    controller_period: float = 0.001
    estimator: str = "perfect"
    estimator_bandwidth_hz: float = 25.0
    estimator_delay_s: float = 0.0
    predictor_delay_s: float = 0.0
    sensors: KukaSensors = field(default_factory=KukaSensors)
    model_mass_error: float = 0.0
    actuation_delay_s: float = 0.0
    plant: KukaPlant = field(default_factory=KukaPlant)
    friction_model: KukaFrictionModel = field(default_factory=KukaFrictionModel)
    disturbance_compensation: float = 0.0
    force_sensor: str = "wrist"
    interface: str = "in_process"
    lcm_bus: str = "default"
    pen_up: KukaPenUp = field(default_factory=KukaPenUp)
    tare_s: float = 0.0

    @property
    def start_height_m(self) -> float:
        """The pen tip's height above the paper at the start [m] (0: on the paper)."""
        return self.pen_up.guard_height_m if self.tare_s > 0 else 0.0

    def validate(self, where: str = "robot") -> None:
        """Raise :class:`UserError` naming the first bad value."""
        self.weights_from.validate(f"{where}.weights_from")
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, (float, list)):  # YAML's .nan / .inf are floats: refuse them here
                if not all(math.isfinite(v) for v in (value if isinstance(value, list) else [value])):
                    raise UserError(f"{where}.{f.name} must be finite, got {value}")
        for name in ("letter_height_m", "control_cost_R", "tool_mass_kg", "controller_period",
                     "max_stiffness_N_per_m", "estimator_bandwidth_hz"):
            if not getattr(self, name) > 0:
                raise UserError(f"{where}.{name} must be positive, got {getattr(self, name)}")
        for name in ("velocity_weight", "pen_force_N", "pen_force_kp", "pen_force_ki", "pen_force_i_max_N",
                     "constant_stiffness_N_per_m", "actuation_delay_s", "estimator_delay_s", "predictor_delay_s",
                     "pen_down_damping_per_s",
                     "tare_s"):
            if not getattr(self, name) >= 0:
                raise UserError(f"{where}.{name} must be non-negative, got {getattr(self, name)}")
        if len(self.center_xy) != 2:
            raise UserError(f"{where}.center_xy must be [x, y], got {self.center_xy}")
        if self.gains not in GAINS:
            raise UserError(f"{where}.gains must be one of {', '.join(GAINS)}, got {self.gains!r}")
        if self.constant_stiffness_N_per_m > self.max_stiffness_N_per_m:
            raise UserError(f"{where}.constant_stiffness_N_per_m ({self.constant_stiffness_N_per_m:g} N/m) is above "
                            f"max_stiffness_N_per_m ({self.max_stiffness_N_per_m:g} N/m), the stiffness the arm allows")
        if self.weights_frame not in WEIGHT_FRAMES:
            raise UserError(f"{where}.weights_frame must be one of {', '.join(WEIGHT_FRAMES)}, got {self.weights_frame!r}")
        if self.tool_model not in TOOL_MODELS:
            raise UserError(f"{where}.tool_model must be one of {', '.join(TOOL_MODELS)}, got {self.tool_model!r}")
        if self.estimator not in ESTIMATORS:
            raise UserError(f"{where}.estimator must be one of {', '.join(ESTIMATORS)}, got {self.estimator!r}")
        if self.controller_period > 0.1:
            raise UserError(f"{where}.controller_period = {self.controller_period:g} s is no impedance controller (at most 0.1 s)")
        if self.estimator_bandwidth_hz > 0.5 / self.controller_period:
            raise UserError(
                f"{where}.estimator_bandwidth_hz must be below the controller's Nyquist frequency "
                f"{0.5 / self.controller_period:g} Hz, got {self.estimator_bandwidth_hz:g}"
            )
        if self.actuation_delay_s > 0.1:
            raise UserError(f"{where}.actuation_delay_s = {self.actuation_delay_s:g} s is absurd for an impedance "
                            "controller (at most 0.1 s)")
        steps = self.estimator_delay_s / self.controller_period
        if abs(steps - round(steps)) > 1e-6 or steps > 50:
            raise UserError(f"{where}.estimator_delay_s ({self.estimator_delay_s:g} s) must be a whole number of "
                            f"controller periods ({self.controller_period:g} s), at most 50")
        if self.predictor_delay_s > 0:
            if self.estimator != "kalman":
                raise UserError(f"{where}.predictor_delay_s needs estimator: kalman (it propagates the filter's "
                                f"estimate), got estimator: {self.estimator}")
            if self.estimator_delay_s > 0:
                raise UserError(f"{where}.predictor_delay_s sets the filter's model latency itself: leave "
                                f"estimator_delay_s at 0, got {self.estimator_delay_s:g} s")
            if self.predictor_delay_s > 50 * self.controller_period:
                raise UserError(f"{where}.predictor_delay_s ({self.predictor_delay_s:g} s) is over 50 controller "
                                f"periods ({self.controller_period:g} s)")
        if self.force_sensor not in FORCE_SENSORS:
            raise UserError(f"{where}.force_sensor must be one of {', '.join(FORCE_SENSORS)}, got {self.force_sensor!r}")
        self.plant.validate(f"{where}.plant", self.actuation_delay_s)
        self.friction_model.validate(f"{where}.friction_model")
        if not 0.0 <= self.disturbance_compensation <= 1.0:
            raise UserError(f"{where}.disturbance_compensation must be in [0, 1], got {self.disturbance_compensation:g}")
        if self.disturbance_compensation > 0 and self.estimator != "kalman":
            raise UserError(f"{where}.disturbance_compensation needs estimator: kalman (it cancels the filter's "
                            f"disturbance estimate), got estimator: {self.estimator}")
        if not -0.5 <= self.model_mass_error <= 1.0:
            raise UserError(f"{where}.model_mass_error must be in [-0.5, 1], got {self.model_mass_error:g}")
        self.sensors.validate(f"{where}.sensors", self.controller_period)
        self.pen_up.validate(f"{where}.pen_up", self.pen_force_N)
        check_interface(self, where)

    def resolved(self, base_dir) -> "KukaRobot":
        """A copy whose relative artifact paths are taken from ``base_dir``."""
        return replace(self, weights_from=self.weights_from.resolved(base_dir))
