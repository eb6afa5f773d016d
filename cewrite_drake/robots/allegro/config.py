"""The Allegro section of a writing scenario (``robot: !AllegroRobot {...}``)."""

# (No "from __future__ import annotations": yaml_load_typed reads the dataclass field types.)

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

from ...errors import UserError
from ...learning.decode import DecodeSettings
from ..interface import check_interface

PENS = ("physical", "virtual")
PEN_FUSIONS = ("blend", "kalman")
#: Overrides that turn the shipped ``allegro_write_e`` (the physical pen, pushed) into the
#: virtual-pen replay: the decoded joints tracked by a PD loop, no pen body, no pushes, point
#: contact (nothing touches: the fingertips are ~40 mm above the paper); CPU real-time factor
#: ~2 against the physical pen's ~0.3.
VIRTUAL_REPLAY = ("robot.pen=virtual", "perturbations=[]", "plant_config.contact_model=point")


@dataclass
class AllegroRobot:
    """The Allegro right hand writing with a pen held by thumb, index and middle finger.

    Attributes:
        pen: ``physical`` (a free pen body held by the fingertip pads' contact and friction, an
            object-level impedance from the letter's Q_t) or ``virtual`` (the pen a fixed point of
            the fingertips' virtual frame, the decoded joints replayed by a PD loop; no contact).
        trajectory: a decoded joint trajectory (.npz from ``cewrite decode``, relative to the
            scenario file); empty: decode the letter now (Algorithm 2) with the settings below.
        samples, iterations: CEM samples per iteration and iterations of that decoding.
        letter_height_m: the letter's height on the paper [m] (decoding).
        kp, kd: PD gains of the virtual pen's inverse-dynamics controller [1/s^2, 1/s].
        effort_limit: joint torque bound [N m] (the Allegro's 0.7 N m).
        pen_radius_m: the physical pen's barrel radius [m]; the grasp is made for 4 mm.
        pen_force_N: the pen-tip force on the paper the physical grasp is balanced for [N].
        pen_force_band_N: [low, high] the band the measured pen-tip force should stay in [N].
        squeeze_N: the internal squeeze along each pad's normal [N].
        friction_design: the friction coefficient the controller keeps every pad force inside
            (raising the squeeze if needed); the pads' own is 1.0.
        friction_limit: the cone beyond which the impedance's task wrench is scaled down (it
            saturates rather than command forces friction cannot give); >= friction_design.
        friction_target: where the pad forces of the equal squeeze leave this cone, the internal
            force is re-chosen, the nearest that keeps every pad inside it (a second-order cone
            program, :func:`~.grasp.forces_in_cones`); <= friction_design; 0: the equal squeeze only.
        max_pad_force_N: the largest normal force that re-chosen internal force may give a pad [N].
        min_pad_force_N: the least normal force it must leave each pad [N] (0: none; > 0: no pad
            is unloaded to keep the others in their cones, it would let go of the pen).
        control_cost_R: R = control_cost_R * I of the Riccati on Q_t [1/N^2].
        rotation_stiffness, rotation_damping: the virtual frame's orientation hold [N m/rad, N m s/rad].
        normal_damping: damping of the virtual frame along the paper's normal [N s/m].
        camera_rate_hz, camera_noise_m, camera_time_constant_s: a camera tracking the pen (frames
            per second, noise of the tip's coordinates [m]) whose reading corrects the controller's
            rolling estimate of the pen with that time constant [s]; rate 0: no camera.
        camera_latency_s: [low, high] each frame's latency from capture to delivery [s], uniform
            per frame; the controller fuses a frame at its capture time (its own estimate then,
            from a history it keeps) ([0, 0]: delivered at capture).
        camera_dropout: the probability a frame is lost (occlusion, a missed marker) [0, 1).
        encoder_noise_rad, encoder_resolution_rad: the joint encoders' white noise (standard
            deviation) and their step [rad] (0: none; the real Allegro's 333.3 deg over 65536
            counts: 8.9e-5 rad), sampled at the status period (the plant's step).
        pen_fusion: how the controller's pen estimate takes in what it measures: ``blend`` (the
            rolling kinematics, each tracker frame pulling it the share of
            ``camera_time_constant_s``) or ``kalman`` (an error-state Kalman filter: the rolling
            kinematics predict, the covariance grows with ``pen_slip_std_m`` [m per sqrt(s)] of
            slip; at every tick the three pads' centres must lie the pad radius plus the pen's
            radius (and a common offset the filter estimates) from the pen's axis, with
            ``pad_contact_noise_m`` [m]; each tracker frame at its capture time with the camera's
            noise ``camera_noise_m``).
        rolling_normal_weight: in (0, 1]: the weight of each contact's normal row (the pad
            staying on the barrel) against its tangential rows (no slip) in the rolling estimate
            of the pen's motion (:func:`~.systems.rolling_pen_twist`): below 1 a pad pressing
            deeper into the barrel (its indentation, unknown with the pads' modulus) moves the
            estimate less.
        rotation_error_limit_rad: > 0: the orientation hold's error is clipped to this angle [rad]
            (its moment at most ``rotation_stiffness`` times it, plus the damping): the pads roll
            the pen away from the decoded orientation over the letter, and a spring that keeps
            growing asks for moments no cone holds; 0: no limit.
        task_force_limit_N: > 0: the impedance's force on the pen is clipped to this magnitude [N]
            (K_t of the letter reaches ~6.8 kN/m: a 1 mm error of the pen's estimate would ask
            6.8 N, more than the pads hold; the pushes are 0.2-0.5 N); 0: no limit.
        joint_friction_feedforward_Nm: > 0: each joint's torque gets this much [N m] along the sign
            of its decoded velocity (smoothed): the part of the joints' Coulomb friction the
            controller can count on (the low end of its range); the impedance no longer has to
            build an error before a finger moves. 0: none.
        lift_stiffness_N_per_m: > 0: a one-sided spring [N/m] pushing the estimated tip back down
            when it is above the paper (the grasp's tip height); 0: the tip's force along the
            paper's normal is the feedforward ``pen_force_N`` and damping only.
        moment_after_force: the force distribution serves the tip's force first and the
            orientation hold with the share of the cones left (two shares,
            :func:`~.systems.distribute`'s ``moment``); false: one share for both.
        velocity_filter_hz: > 0: the controller estimates the joint velocities itself, a
            first-order low-pass of the encoders' backward difference with this cut-off [Hz] (as
            a real Allegro's host driver does: the hand reports positions only); 0: it reads
            the station's ``allegro.velocity_estimated`` (the plant's exact difference).
        torque_gain_error: each joint's motor gives ``1 + e`` times the commanded torque, ``e``
            uniform in [-torque_gain_error, +torque_gain_error], drawn per run from the seed.
        joint_friction_Nm: [low, high] each joint's Coulomb friction [N m] (smoothed, plus no
            viscous part beyond the model's damping), uniform per joint and run.
        pad_friction: [low, high] the friction coefficient of each pad on the barrel, uniform
            per pad and run (the controller is told the nominal 1.0 through its cones only).
        pad_modulus_factor: [low, high] each pad's hydroelastic modulus over the nominal 1e6 Pa,
            log-uniform per pad and run.
        pen_mass_kg, pen_radius_error_m: [low, high] the true pen's mass [kg] (uniform) and its
            barrel radius minus ``pen_radius_m`` [m] (uniform), per run.
        pen_spawn_offset_m: [low, high] how far up its axis the pen starts from where the
            controller believes it is [m] (uniform per run): its estimate never starts at the truth.
        pad_mesh_m, barrel_mesh_m: the resolution hints [m] of the pads' and the pen barrel's
            hydroelastic meshes (0: the model files' 4 mm and 2 mm). Coarser meshes make fewer
            contact polygons for the plant's contact solver and a cheaper step, and change the
            contact (a simulation option, not the hand's: reports/allegro_speed.md has its numbers).
        posture_kp, posture_kd: tracking of the decoded joints within each finger's null space
            (the joint motion that leaves the fingertip in place) [N m/rad, N m s/rad].
        interface: how the controller reaches the station: ``in_process`` (one diagram) or
            ``lcm`` (``lcmt_allegro_status`` / ``lcmt_allegro_command`` and the pen tracker's
            messages on ``lcm_bus``); the status period is the plant's step.
        lcm_bus: the name of the scenario's ``lcm_buses`` entry the messages travel on.
    """

    trajectory: str = ""
    samples: int = 15
    iterations: int = 1000
    letter_height_m: float = 0.02
    kp: float = 400.0
    kd: float = 40.0
    effort_limit: float = 0.7
    pen: str = "virtual"
    pen_radius_m: float = 0.004
    pen_force_N: float = 0.7
    pen_force_band_N: list[float] = field(default_factory=lambda: [0.35, 1.05])
    squeeze_N: float = 1.5
    friction_design: float = 0.8
    friction_limit: float = 0.9
    friction_target: float = 0.5
    max_pad_force_N: float = 5.0
    min_pad_force_N: float = 0.0
    control_cost_R: float = 1.0
    rotation_stiffness: float = 1.0
    rotation_damping: float = 0.01
    normal_damping: float = 5.0
    camera_rate_hz: float = 30.0
    camera_noise_m: float = 1e-4
    camera_time_constant_s: float = 0.1
    camera_latency_s: list[float] = field(default_factory=lambda: [0.0, 0.0])
    camera_dropout: float = 0.0
    pen_fusion: str = "blend"
    pen_slip_std_m: float = 0.005
    rolling_normal_weight: float = 1.0
    moment_after_force: bool = False
    rotation_error_limit_rad: float = 0.0
    task_force_limit_N: float = 0.0
    joint_friction_feedforward_Nm: float = 0.0
    lift_stiffness_N_per_m: float = 0.0
    pad_contact_noise_m: float = 3e-4
    encoder_noise_rad: float = 0.0
    encoder_resolution_rad: float = 0.0
    velocity_filter_hz: float = 0.0
    torque_gain_error: float = 0.0
    joint_friction_Nm: list[float] = field(default_factory=lambda: [0.0, 0.0])
    pad_friction: list[float] = field(default_factory=lambda: [1.0, 1.0])
    pad_modulus_factor: list[float] = field(default_factory=lambda: [1.0, 1.0])
    pen_mass_kg: list[float] = field(default_factory=lambda: [0.015, 0.015])
    pen_radius_error_m: list[float] = field(default_factory=lambda: [0.0, 0.0])
    pen_spawn_offset_m: list[float] = field(default_factory=lambda: [0.0, 0.0])
    posture_kp: float = 0.2
    posture_kd: float = 0.005
    pad_mesh_m: float = 0.0
    barrel_mesh_m: float = 0.0
    interface: str = "in_process"
    lcm_bus: str = "default"

    def validate(self, where: str = "robot") -> None:
        """Raise :class:`UserError` naming the first bad value."""
        if self.pen not in PENS:
            raise UserError(f"{where}.pen must be one of {', '.join(PENS)}, got {self.pen!r}")
        for name in ("kp", "kd", "effort_limit", "letter_height_m", "pen_radius_m", "pen_force_N", "squeeze_N",
                     "friction_design", "friction_limit", "max_pad_force_N", "control_cost_R"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise UserError(f"{where}.{name} must be positive, got {v!r}")
        if self.friction_limit < self.friction_design:
            raise UserError(f"{where}.friction_limit must be at least friction_design ({self.friction_design:g}), "
                            f"got {self.friction_limit!r}")
        if not (isinstance(self.friction_target, (int, float)) and 0 <= self.friction_target <= self.friction_design):
            raise UserError(f"{where}.friction_target must be in [0, friction_design ({self.friction_design:g})], "
                            f"got {self.friction_target!r}")
        if self.camera_rate_hz > 0 and not (self.camera_time_constant_s > 0 and self.camera_noise_m >= 0):
            raise UserError(f"{where}.camera_time_constant_s must be positive and camera_noise_m non-negative "
                            "with a camera (camera_rate_hz > 0)")
        for name in ("camera_rate_hz", "camera_noise_m", "camera_time_constant_s", "rotation_stiffness", "rotation_error_limit_rad",
                     "task_force_limit_N", "joint_friction_feedforward_Nm", "lift_stiffness_N_per_m",
                     "rotation_damping", "normal_damping",
                     "posture_kp", "posture_kd"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise UserError(f"{where}.{name} must be non-negative, got {v!r}")
        self._validate_real(where)
        if self.pen_fusion not in PEN_FUSIONS:
            raise UserError(f"{where}.pen_fusion must be one of {', '.join(PEN_FUSIONS)}, got {self.pen_fusion!r}")
        if not (isinstance(self.min_pad_force_N, (int, float)) and 0 <= self.min_pad_force_N < self.max_pad_force_N):
            raise UserError(f"{where}.min_pad_force_N must be in [0, max_pad_force_N ({self.max_pad_force_N:g})), "
                            f"got {self.min_pad_force_N!r}")
        if not (isinstance(self.rolling_normal_weight, (int, float)) and 0 < self.rolling_normal_weight <= 1):
            raise UserError(f"{where}.rolling_normal_weight must be in (0, 1], got {self.rolling_normal_weight!r}")
        for name in ("pen_slip_std_m", "pad_contact_noise_m"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise UserError(f"{where}.{name} must be positive, got {v!r}")
        band = self.pen_force_band_N
        if not (len(band) == 2 and all(math.isfinite(b) for b in band) and 0 <= band[0] < self.pen_force_N < band[1]):
            raise UserError(f"{where}.pen_force_band_N must be [low, high] around pen_force_N, got {band}")
        check_interface(self, where)
        try:
            self.decode_settings(seed=0)  # samples, iterations (named alike here and there)
        except UserError as e:  # with the scenario and the section, as the other keys' errors
            raise UserError(f"{where}.{e}") from None

    def _validate_real(self, where: str) -> None:
        """The sensing and randomisation keys (see the class doc): sensible levels, ranges [low, high]."""
        ranges = {"camera_latency_s": (0.0, 1.0), "joint_friction_Nm": (0.0, self.effort_limit),
                  "pad_friction": (0.05, 2.0), "pad_modulus_factor": (0.01, 100.0), "pen_mass_kg": (0.001, 0.2),
                  "pen_radius_error_m": (-0.002, 0.002), "pen_spawn_offset_m": (0.0, 0.005)}
        for name, (low, high) in ranges.items():
            r = getattr(self, name)
            if not (isinstance(r, (list, tuple)) and len(r) == 2
                    and all(isinstance(v, (int, float)) and math.isfinite(v) for v in r)):
                raise UserError(f"{where}.{name} must be a range [low, high], got {r!r}")
            if r[0] > r[1]:
                raise UserError(f"{where}.{name} is reversed: [{r[0]:g}, {r[1]:g}] (low above high)")
            if r[0] < low or r[1] > high:
                raise UserError(f"{where}.{name} must lie within [{low:g}, {high:g}], got [{r[0]:g}, {r[1]:g}]")
        if not (isinstance(self.camera_dropout, (int, float)) and 0 <= self.camera_dropout < 1):
            raise UserError(f"{where}.camera_dropout must be a probability in [0, 1), got {self.camera_dropout!r}")
        if not (isinstance(self.torque_gain_error, (int, float)) and 0 <= self.torque_gain_error < 0.5):
            raise UserError(f"{where}.torque_gain_error must be in [0, 0.5), got {self.torque_gain_error!r}")
        for name in ("encoder_noise_rad", "encoder_resolution_rad", "velocity_filter_hz"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise UserError(f"{where}.{name} must be non-negative, got {v!r}")
        for name in ("pad_mesh_m", "barrel_mesh_m"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and 0 <= v <= 0.02):
                raise UserError(f"{where}.{name} must be in [0, 0.02] m (0: the model's mesh), got {v!r}")
        if self.encoder_noise_rad > 0.01 or self.encoder_resolution_rad > 0.01:
            raise UserError(f"{where}.encoder_noise_rad and encoder_resolution_rad must be at most 0.01 rad, got "
                            f"{self.encoder_noise_rad!r}, {self.encoder_resolution_rad!r}")

    def check_run(self, *, time_step: float, end_time: float, where: str = "robot") -> None:
        """Raise :class:`UserError` for sensing the run cannot have: a camera latency longer than
        the run, a camera faster than the status period or a velocity filter above its Nyquist rate."""
        if self.pen != "physical" or self.camera_rate_hz <= 0:
            return
        if self.camera_latency_s[1] >= end_time:
            raise UserError(f"{where}.camera_latency_s ({self.camera_latency_s[1]:g} s) is longer than the run "
                            f"({end_time:g} s)")
        if self.camera_rate_hz * time_step > 1.0 + 1e-9:
            raise UserError(f"{where}.camera_rate_hz ({self.camera_rate_hz:g}) is faster than the status period "
                            f"({time_step:g} s)")
        if self.velocity_filter_hz * 2.0 * time_step > 1.0:
            raise UserError(f"{where}.velocity_filter_hz ({self.velocity_filter_hz:g}) is above the status rate's "
                            f"Nyquist frequency ({0.5 / time_step:g} Hz)")

    def decode_settings(self, *, seed: int) -> DecodeSettings:
        """The decode settings of this section (raises :class:`UserError` for bad ones)."""
        return DecodeSettings(samples=self.samples, iterations=self.iterations, seed=seed,
                              letter_height=self.letter_height_m)

    def resolved(self, base_dir) -> "AllegroRobot":
        """A copy whose relative trajectory path is taken from ``base_dir``."""
        if self.trajectory and not Path(self.trajectory).is_absolute():
            return replace(self, trajectory=str((Path(base_dir) / self.trajectory).resolve()))
        return self
