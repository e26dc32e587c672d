"""Every number of the navigation environment in one validated config (docs/design.md)."""

from __future__ import annotations

import dataclasses
import math

from uavjax.configtree import option
from uavjax.errors import UsageError

SCENARIOS = (1, 2, "random")
TASKS = ("nav", "waypoint")

# Waypoint lists of the authors' code (docs/design.md, "Tasks").
WAYPOINTS = {
    1: ((1.0, 1.0, 2.5), (0.0, 2.0, 3.0), (-2.0, 2.0, 2.0), (-2.0, -2.0, 2.5),
        (0.0, -2.0, 2.0), (1.0, -1.0, 3.0), (0.0, 0.0, 2.5)),
    2: ((3.6, 2.6, 1.5), (0.0, 3.5, 2.0), (-3.6, 3.0, 3.0), (-3.6, 1.0, 2.5),
        (0.0, 0.0, 2.5)),
}

# Riser centres (scenario 2); target sampling avoids them in both scenarios (authors' code).
RISER_CENTRES = ((2.0, 2.0), (-2.0, 2.0), (-2.0, -2.0), (2.0, -2.0))
RISER_RADIUS = 0.6
# Navigation targets are rejected within this per-axis x-y distance of a riser centre, and
# within this 3-D distance of the start (m; the authors' code).
RISER_CLEARANCE = 1.0
START_CLEARANCE = 1.0
# Random worlds: the free x-y distance between an obstacle's surface and the start or any
# target (m).
OBSTACLE_CLEARANCE = 0.8
# Fields of earlier versions, and the value at which a run of theirs flew as this version
# does (TrainConfig.from_json drops them there and refuses a run that used them otherwise).
REMOVED_FIELDS = {"progress_reward": 0.0, "riser_clearance": RISER_CLEARANCE,
                  "start_clearance": START_CLEARANCE, "obstacle_clearance": OBSTACLE_CLEARANCE}


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """Configuration of `UAVNavEnv`; every field is a default a user may override
    (docs/design.md says where each number comes from)."""

    scenario: int | str = option(2, "1: the empty arena; 2: the arena with four risers; "
                                 "random: a random obstacle layout at every reset",
                                 choices=SCENARIOS)
    task: str = option("nav", "nav: one target per episode; waypoint: the scenario's ordered "
                       "list of targets", choices=TASKS)
    wind: bool = option(True, "Ornstein-Uhlenbeck wind (paper: on)")
    xml_path: str | None = option(None, "custom MJCF scene; default mjcf/scenario_<scenario>.xml")

    # Timing.
    physics_dt: float = option(0.01, "physics time step in s (Gazebo's)")
    ctrl_dt: float = option(0.2, "control period in s (the paper's lidar runs at 5 Hz)")
    episode_length: int | None = option(None, "time limit in control steps; default 500 per "
                                        "target for nav (100 s), 2000 for waypoint (400 s)")

    # Action scaling.
    max_speed: float = option(0.25, "forward speed range [0, max_speed] in m/s")
    max_climb: float = option(0.25, "climb rate range [-max_climb, max_climb] in m/s")
    max_dyaw: float = option(0.25, "yaw change per control period, [-max_dyaw, max_dyaw] rad")

    # Lidar.
    num_beams: int = option(20, "lidar beams in the observation, over the ring (20 of the "
                            "1080-beam scan)")
    lidar_fov_deg: float = option(270.0, "field of view of the lidar ring in degrees")
    max_range: float = option(10.0, "lidar range in m; a miss reads max_range")

    # Sensor faults (uavjax.envs.faults): the observation's, never the physics'.
    lidar_noise_std: float = option(0.0, "Gaussian noise on each observed lidar range, std "
                                    "in m (0: off)")
    lidar_bias: float = option(0.0, "bias added to each observed lidar range in m (0: off)",
                               train=False)
    beam_dropout: float = option(0.0, "probability that an observed beam drops out at a "
                                 "control step and reads as a miss (max_range; eval.py's "
                                 "--dropout-reads zero: 0) (0: off)")
    dropout_reads: str = option("max", "what a dropped beam reads: max (a miss) or zero",
                                choices=("max", "zero"), train=False)
    stuck_beam: int | None = option(None, "this observed beam keeps the range it read at the "
                                    "episode's start (none: off)", train=False)
    target_noise_std: float = option(0.0, "Gaussian noise on the observed target position "
                                     "relative to the vehicle, std per axis in m (0: off)",
                                     train=False)
    velocity_noise_std: float = option(0.0, "Gaussian noise on the velocity estimate that "
                                       "the flight controller feeds back, std per axis in "
                                       "m/s, drawn every physics step (0: off)")

    # Dynamics randomisation (uavjax.envs.dynamics): every env draws its vehicle at every
    # reset, uniformly from each range [lo, hi]; the off values give the nominal vehicle.
    mass_scale: tuple[float, float] = option((1.0, 1.0), "range of the vehicle's mass "
                                             "scale, its inertia scaled with it")
    inertia_scale: tuple[float, float] = option((1.0, 1.0), "range of a further scale of "
                                                "the vehicle's inertia alone")
    com_offset: float = option(0.0, "centre-of-mass offset from the body frame, uniform in "
                               "[-c, c] per axis, in m (0: off)")
    motor_scale: tuple[float, float] = option((1.0, 1.0), "range of the motor constant's "
                                              "scale: thrust per unit command, so the "
                                              "maximum thrust scales with it")
    rotor_tau: tuple[float, float] = option((0.0, 0.0), "range of the rotors' time constant "
                                            "in s: each rotor's thrust follows its command "
                                            "through a first-order lag (0: none)")
    drag_scale: tuple[float, float] = option((1.0, 1.0), "range of the scale of the linear "
                                             "drag (wind_drag)")
    vel_gain_scale: tuple[float, float] = option((1.0, 1.0), "range of the scale of the "
                                                 "velocity loop's gain (vel_gain)")
    latency: tuple[int, int] = option((0, 0), "range of the action latency in physics steps "
                                      "(at most one control period): the new set-point "
                                      "applies that many steps after the observation it "
                                      "answers")
    wind_sigma_scale: tuple[float, float] = option((1.0, 1.0), "range of the scale of the "
                                                   "wind's sigma (wind_sigma)")

    # Reward and termination.
    arrival_radius: float = option(0.5, "arrival when the 3-D distance to the target is below "
                                   "this (m)")
    collision_range: float = option(0.5, "collision when the smallest lidar range is below "
                                    "this (m; authors' code: 0.6)")
    min_altitude: float = option(0.2, "collision below this altitude (m)")
    max_altitude: float = option(4.8, "collision above this altitude (m)")
    arrival_reward: float = option(100.0, "reward at an arrival")
    collision_reward: float = option(-10.0, "reward at a collision")

    # Start and targets.
    start: tuple[float, float, float] = option((0.0, 0.0, 2.5), "start position (m)")
    start_yaw: float = option(0.0, "start heading (rad)")
    random_start: bool = option(False, "random start position (away from obstacles) and "
                                "heading (paper: off)")
    nav_targets: int = option(1, "nav: targets per episode, each issued on arrival at the "
                              "previous one without a reset, as the waypoint task does; "
                              "success is reaching all of them (paper: 1)")
    target_xy_range: float = option(4.0, "navigation targets are uniform in x, y in "
                                    "[-range, range] m")
    target_z_range: tuple[float, float] = option((0.5, 4.0), "navigation target altitude "
                                                 "range (m)")
    blocked_targets: float = option(0.0, "nav: the fraction of targets drawn blocked, i.e. "
                                    "with an obstacle in the way: the straight x-y line "
                                    "from the start passes within collision_range of an "
                                    "obstacle (scenario 2 or random; paper: 0, uniform "
                                    "targets)", train=False)

    # Random worlds (scenario "random"; mjcf/scenario_random.xml has the slots).
    num_pillars: tuple[int, int] = option((0, 8), "random worlds: pillars per layout, uniform "
                                          "in [lo, hi] (at most 8)")
    pillar_radius: tuple[float, float] = option((0.3, 0.8), "random worlds: pillar radius "
                                                "range (m)")
    num_boxes: tuple[int, int] = option((0, 0), "random worlds: full-height boxes per layout, "
                                        "uniform in [lo, hi] (at most 4)")
    box_half_size: tuple[float, float] = option((0.3, 0.6), "random worlds: box half-width "
                                                "range (m)")
    held_out_worlds: bool = option(False, "random worlds: draw layouts from the held-out id "
                                   "range, which training never draws (eval.py sets it)",
                                   cli=False)
    riser_worlds: float = option(0.0, "random worlds: the fraction of training layouts that "
                                 "are scenario 2's four risers (none in held-out worlds)")

    # Wind.
    wind_theta: float = option(0.15, "OU mean reversion in 1/s")
    wind_sigma: float = option(0.1, "OU diffusion in m/s/sqrt(s) (the paper gives none; the "
                               "stationary std is sigma/sqrt(2 theta))")
    wind_max: float = option(0.175, "wind velocity clip per axis in m/s (the paper's: 0.7 "
                             "times the top speed)")
    wind_drag: float = option(8.5, "linear drag in N s/m: force = wind_drag (air velocity - "
                              "vehicle velocity)")

    # Low-level controller (stands in for RotorS' Lee controller).
    vel_gain: float = option(4.7, "velocity P gain in 1/s")
    att_freq: float = option(12.0, "roll/pitch attitude loop natural frequency in rad/s")
    yaw_freq: float = option(4.0, "yaw loop natural frequency in rad/s (yaw authority is "
                             "small: 0.016 m drag constant)")
    max_tilt_deg: float = option(30.0, "commanded tilt limit in degrees")

    def __post_init__(self):
        def fail(msg: str):
            raise UsageError(msg)

        if self.scenario not in SCENARIOS:
            fail(f"unknown scenario {self.scenario!r}: choose one of {SCENARIOS}")
        if self.task not in TASKS:
            fail(f"unknown task {self.task!r}: choose one of {TASKS}")
        for name in ("physics_dt", "ctrl_dt", "max_range", "arrival_radius", "wind_drag",
                     "vel_gain", "att_freq", "yaw_freq", "max_speed", "max_climb", "max_dyaw"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                fail(f"{name} must be a positive number, got {value!r}")
        for name in ("wind_theta", "wind_sigma", "wind_max", "collision_range",
                     "lidar_noise_std", "target_noise_std", "velocity_noise_std",
                     "com_offset"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                fail(f"{name} must be a non-negative number, got {value!r}")
        if self.episode_length is not None and (
            not isinstance(self.episode_length, int) or self.episode_length <= 0
        ):
            fail(f"episode_length must be a positive integer, got {self.episode_length!r}")
        ratio = self.ctrl_dt / self.physics_dt
        if abs(ratio - round(ratio)) > 1e-6:
            fail(f"ctrl_dt ({self.ctrl_dt}) must be a whole multiple of physics_dt "
                 f"({self.physics_dt})")
        if not isinstance(self.num_beams, int) or self.num_beams < 1:
            fail(f"num_beams must be a positive integer, got {self.num_beams!r}")
        if not 0 < self.lidar_fov_deg <= 360:
            fail(f"lidar_fov_deg must be in (0, 360], got {self.lidar_fov_deg!r}")
        if not 0 <= self.min_altitude < self.max_altitude:
            fail(f"need 0 <= min_altitude < max_altitude, got {self.min_altitude}, "
                 f"{self.max_altitude}")
        z_lo, z_hi = self.target_z_range
        if not self.min_altitude <= z_lo < z_hi <= self.max_altitude:
            fail(f"target_z_range {self.target_z_range} must lie inside the altitude limits")
        if not 0 < self.target_xy_range < 4.9:
            fail(f"target_xy_range must be in (0, 4.9), got {self.target_xy_range!r}")
        if not isinstance(self.nav_targets, int) or self.nav_targets < 1:
            fail(f"nav_targets must be a positive integer, got {self.nav_targets!r}")
        if self.nav_targets > 1 and self.task != "nav":
            fail("nav_targets goes with the nav task (the waypoint task has its own list)")
        if self.scenario == "random" and self.task == "waypoint":
            fail("the waypoint task has waypoints for scenarios 1 and 2 only; random worlds "
                 "fly nav (with --nav-targets for a chain of targets)")
        for name, slots in (("num_pillars", 8), ("num_boxes", 4)):
            lo, hi = getattr(self, name)
            if not (isinstance(lo, int) and isinstance(hi, int) and 0 <= lo <= hi <= slots):
                fail(f"{name} must be integers 0 <= lo <= hi <= {slots}, got "
                     f"{getattr(self, name)!r}")
        for name in ("pillar_radius", "box_half_size"):
            lo, hi = getattr(self, name)
            if not 0 < lo <= hi <= 2.0:
                fail(f"{name} must satisfy 0 < lo <= hi <= 2 m, got {getattr(self, name)!r}")
        if not 0 <= self.riser_worlds <= 1:
            fail(f"riser_worlds must be a fraction in [0, 1], got {self.riser_worlds!r}")
        if not 0 <= self.blocked_targets <= 1:
            fail(f"blocked_targets must be a fraction in [0, 1], got {self.blocked_targets!r}")
        if self.blocked_targets > 0 and (self.scenario == 1 or self.task != "nav"):
            fail("blocked_targets needs obstacles and drawn targets: scenario 2 or random, "
                 "task nav")
        if not (isinstance(self.lidar_bias, (int, float)) and math.isfinite(self.lidar_bias)
                and abs(self.lidar_bias) < self.max_range):
            fail(f"lidar_bias must be a number of magnitude below max_range "
                 f"({self.max_range} m), got {self.lidar_bias!r}")
        if not 0 <= self.beam_dropout <= 1:
            fail(f"beam_dropout must be a probability in [0, 1], got {self.beam_dropout!r}")
        if self.dropout_reads not in ("max", "zero"):
            fail(f"unknown dropout_reads {self.dropout_reads!r}: choose max or zero")
        if self.stuck_beam is not None and not (
                isinstance(self.stuck_beam, int) and 0 <= self.stuck_beam < self.num_beams):
            fail(f"stuck_beam must be a beam index in [0, {self.num_beams}) or none, got "
                 f"{self.stuck_beam!r}")
        for name in ("mass_scale", "inertia_scale", "motor_scale", "drag_scale",
                     "vel_gain_scale", "wind_sigma_scale", "rotor_tau", "latency"):
            lo, hi = _pair(getattr(self, name), name, fail)
            if name == "latency":
                if not (isinstance(lo, int) and isinstance(hi, int)
                        and 0 <= lo <= hi <= self.substeps):
                    fail(f"latency must be whole physics steps 0 <= lo <= hi <= "
                         f"{self.substeps} (one control period), got {self.latency!r}")
            elif name == "rotor_tau":
                if not 0 <= lo <= hi <= 1:
                    fail(f"rotor_tau must be a range 0 <= lo <= hi <= 1 s, got "
                         f"{self.rotor_tau!r}")
            elif not 0 < lo <= hi:
                fail(f"{name} must be a range of scales 0 < lo <= hi, got "
                     f"{getattr(self, name)!r}")
        if self.com_offset > 0.1:
            fail(f"com_offset must be at most 0.1 m, got {self.com_offset!r}")

    @property
    def substeps(self) -> int:
        """Physics steps per control step."""
        return int(round(self.ctrl_dt / self.physics_dt))

    @property
    def time_limit(self) -> int:
        """Episode time limit in control steps."""
        if self.episode_length is not None:
            return self.episode_length
        return 500 * self.nav_targets if self.task == "nav" else 2000


def _pair(value, name: str, fail) -> tuple:
    """(lo, hi) of a range field; anything but two finite numbers fails."""
    if not (isinstance(value, (tuple, list)) and len(value) == 2 and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            for v in value)):
        fail(f"{name} must be a range of two numbers lo hi, got {value!r}")
    return tuple(value)


def make_config(scenario: int | str = 2, task: str = "nav", wind: bool = True,
                **overrides) -> EnvConfig:
    """EnvConfig from keywords; an unknown keyword is a clear ValueError."""
    known = {f.name for f in dataclasses.fields(EnvConfig)}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise UsageError(f"unknown environment option(s) {', '.join(unknown)}; known: "
                         f"{', '.join(sorted(known))}")
    return EnvConfig(scenario=scenario, task=task, wind=wind, **overrides)
