"""The rate limiter and the bounded policy: every limit at every tick, recomputed from
the command stream itself (not from the limiter's state), and convergence."""

from __future__ import annotations

import numpy as np
import pytest

from treespec.errors import TreespecError
from treespec.policy.limiter import RateLimiter, ramp

# the Panda's limits as libfranka publishes them
VMAX = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
AMAX = np.array([15, 7.5, 10, 12.5, 15, 20, 20], float)
JMAX = np.array([7500, 3750, 5000, 6250, 7500, 10000, 10000], float)
RATE = 1000.0
TOL = 1e-9  # relative: rounding of the last bits


def _run(limiter, v0, desired):
    limiter.reset(v0)
    return np.array([limiter(d) for d in desired])


def _violations(cmds, v0, vmax=VMAX, amax=AMAX, jmax=JMAX, dt=1 / RATE):
    """(velocity, acceleration, jerk) ticks over the limits, from the commands alone."""
    v = np.concatenate([np.asarray(v0, float)[None], cmds])
    a = np.diff(v, axis=0) / dt
    j = np.diff(np.concatenate([np.zeros((1, v.shape[1])), a]), axis=0) / dt
    return (int((np.abs(cmds) > vmax * (1 + TOL)).any(1).sum()),
            int((np.abs(a) > amax * (1 + TOL)).any(1).sum()),
            int((np.abs(j) > jmax * (1 + TOL)).any(1).sum()))


def test_ramp_is_the_largest_acceleration_that_brakes_in_time(rng):
    """Brute force: ramping a down by delta a tick (while positive) adds at most dist,
    and a slightly larger start adds more."""
    dt = 1e-3
    for _ in range(300):
        delta, dist = rng.uniform(0.1, 20), rng.uniform(1e-6, 2)
        a = float(ramp(np.array(dist), np.array(delta), dt))

        def gain(a0, delta=delta):
            terms = a0 - delta * np.arange(int(a0 / delta) + 2)
            return dt * terms[terms > 0].sum()
        assert gain(a) <= dist * (1 + 1e-12) and gain(a * (1 + 1e-6) + 1e-9) > dist
    assert float(ramp(np.array(0.5), np.array(np.inf), dt)) == 0.5 / dt
    assert float(ramp(np.array(-1.0), np.array(3.0), dt)) == 0.0


@pytest.mark.parametrize("case", ["step", "reversal", "random", "moving_start"])
def test_every_limit_holds_at_every_tick_and_the_command_is_reached(case, rng):
    limiter = RateLimiter(VMAX, AMAX, JMAX, RATE)
    n = 3000
    v0 = np.zeros(7)
    if case == "step":  # from rest, the full velocity at once
        desired = np.tile(VMAX, (n, 1))
    elif case == "reversal":  # full speed one way, then the other
        v0 = VMAX.copy()
        desired = np.tile(-VMAX, (n, 1))
    elif case == "random":  # a new random command every 20 ticks, some far past the limit
        desired = np.repeat(rng.uniform(-2, 2, (n // 20, 7)) * VMAX, 20, axis=0)
        desired[-500:] = 0.3 * VMAX
    else:  # moving when it starts: the first command continues that motion
        v0 = rng.uniform(-1, 1, 7) * VMAX
        desired = np.tile(-0.5 * v0, (n, 1))
    cmds = _run(limiter, v0, desired)
    assert _violations(cmds, v0) == (0, 0, 0)
    assert np.abs(cmds[-1] - np.clip(desired[-1], -VMAX, VMAX)).max() < 1e-12
    if case == "moving_start":
        assert np.abs(cmds[0] - v0).max() <= AMAX.max() / RATE * (1 + TOL)


def test_without_the_limiter_a_step_breaks_the_limits():
    """The same step command as the raw stream: the check above can fail."""
    desired = np.tile(VMAX, (10, 1))
    assert _violations(desired, np.zeros(7))[1:] == (1, 2)


def test_a_target_that_drops_near_the_velocity_limit_is_not_overshot():
    """Accelerating hard towards the limit, then asked to hold just below it: the
    acceleration cannot drop at once (jerk), so the limiter must have braked in time."""
    limiter = RateLimiter(1.0, 50.0, 200.0, RATE, dof=1)
    desired = np.concatenate([np.full(200, 5.0), np.full(800, 0.999)])[:, None]
    cmds = _run(limiter, np.zeros(1), desired)
    assert _violations(cmds, np.zeros(1), np.array([1.0]), np.array([50.0]),
                       np.array([200.0])) == (0, 0, 0)
    assert abs(cmds[-1, 0] - 0.999) < 1e-12


@pytest.mark.parametrize("bad", [dict(rate=0.0), dict(rate=float("nan")), dict(rate="fast"),
                                 dict(velocity=-1.0), dict(acceleration=0.0),
                                 dict(jerk=float("nan"))])
def test_bad_limits_and_rates_are_refused(bad):
    args = dict(velocity=1.0, acceleration=1.0, jerk=1.0, rate=100.0) | bad
    with pytest.raises(TreespecError, match="rate|limits must be positive"):
        RateLimiter(args["velocity"], args["acceleration"], args["jerk"], args["rate"], 2)


STEP_SPEC = """treespec: 1
name: steps
robot: {dof: 3, lower: [-2, -2, -2], upper: [2, 2, 2],
        limits: {velocity: [1.0, 0.5, .inf], acceleration: [5.0, 3.0, 8.0], jerk: 200.0}}
parameters:
  goal: [1.5, -1.0, 0.5]
leaves:
  to_goal: {node: root, type: attractor, goal: $goal, gain: 40.0}
  limits: {node: root, type: joint_limits}
"""


def _exported_step(tmp_path, policy):
    import ctypes
    import shutil
    import subprocess

    from treespec.backend.codegen import STRICT_FLAGS

    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler")
    policy.export_c(tmp_path / "c")
    lib = tmp_path / "libsteps.so"
    subprocess.run([cc, *STRICT_FLAGS, "-fPIC", "-shared", "-o", str(lib),
                    str(tmp_path / "c" / "steps.c"), "-lm"], check=True)
    c = ctypes.CDLL(str(lib))
    for f in ("steps_step_state_size", "steps_workspace_size"):
        getattr(c, f).restype = ctypes.c_ulong
    c.steps_step_init.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_double]
    c.steps_step.argtypes = [ctypes.c_void_p] * 5
    return c, ctypes.create_string_buffer(c.steps_step_state_size()), \
        ctypes.create_string_buffer(c.steps_workspace_size())


def test_the_c_step_gives_the_python_steps_commands(tmp_path):
    """10,000 ticks at 1 kHz of a policy that asks for more than its limits allow (a
    stiff attractor), the goal moved every 2,000 ticks: the exported C step and
    PolicyStep agree to 1e-12 on every command, and the stream keeps every limit."""
    import ctypes

    from treespec.policy.compiled import compile_policy
    from treespec.spec import load_spec_text
    from treespec.tree.build import build_tree

    policy = compile_policy(build_tree(load_spec_text(STEP_SPEC)), native=False)
    v0 = np.array([0.2, -0.1, 0.0])
    # the raw first command is a step of tens of times the acceleration limit
    assert (np.abs(policy(np.zeros(3)) - v0) * 1000.0 > 10 * np.array([5, 3, 8])).any()
    c, state, ws = _exported_step(tmp_path, policy)
    step = policy.step(1000.0)
    step.reset(v0)
    assert c.steps_step_init(ctypes.addressof(state), v0.ctypes.data, 1000.0) == 0
    q, cmds, worst = np.zeros(3), [], 0.0
    goals = np.random.default_rng(4).uniform(-0.4, 0.4, (5, 3))
    params = np.zeros(3)
    out = np.zeros(3)
    for k in range(10_000):
        params[:] = goals[k // 2000]
        py = step(q, goal=params)
        rc = c.steps_step(q.ctypes.data, params.ctypes.data, ctypes.addressof(state),
                          out.ctypes.data, ctypes.addressof(ws))
        assert rc == 0 and step.status == 0
        worst = max(worst, float(np.abs(out - py).max()))
        cmds.append(py)
        q = q + py / 1000.0
    assert worst <= 1e-12, worst
    cmds = np.array(cmds)
    inf = np.inf
    assert _violations(cmds, v0, np.array([1.0, 0.5, inf]), np.array([5.0, 3.0, 8.0]),
                       np.full(3, 200.0)) == (0, 0, 0)
    assert np.abs(q - goals[-1]).max() < 1e-3  # it gets there


def test_a_failing_policy_brings_the_step_to_rest(tmp_path):
    """NaN in q: the policy's status 1 on both sides, and the command ramps to 0 within
    the limits instead of jumping."""
    from treespec.policy.compiled import compile_policy
    from treespec.spec import load_spec_text
    from treespec.tree.build import build_tree

    policy = compile_policy(build_tree(load_spec_text(STEP_SPEC)), native=False)
    step = policy.step(1000.0)
    step.reset(np.array([0.9, 0.4, 1.0]))
    cmds = np.array([step(np.array([np.nan, 0.0, 0.0])) for _ in range(2000)])
    assert step.status == 1
    assert _violations(cmds, np.array([0.9, 0.4, 1.0]), np.array([1.0, 0.5, np.inf]),
                       np.array([5.0, 3.0, 8.0]), np.full(3, 200.0)) == (0, 0, 0)
    assert np.abs(cmds[-1]).max() == 0.0 and np.abs(cmds[0]).max() > 0.3


@pytest.mark.parametrize("limits, message", [
    ("{jerk: [1, -2]}", "robot.limits.jerk: jerk limit of panda_joint2 is -2.0; limits must "
                        "be positive"),
    ("{acceleration: [1, 2, 3]}", "robot.limits.acceleration: expected a value or 2 (one per "
                                  "active joint: panda_joint1, panda_joint2), found 3"),
    ("{velocity: .nan}", "velocity limit of panda_joint1 is nan"),
    ("{velocity: 0}", "velocity limit of panda_joint1 is 0.0"),
    ("{velocity: fast}", "robot.limits.velocity: Input should be a valid number"),
    ("{speed: 1}", "robot.limits.speed: unknown field 'speed'; known: velocity, "
                    "acceleration, jerk"),
])
def test_bad_command_limits_are_located_errors(limits, message, tmp_path, runner):
    from treespec.cli import cli

    spec = tmp_path / "s.yaml"
    spec.write_text("treespec: 1\nname: x\nrobot: {urdf: panda, joints: [panda_joint1, "
                    f"panda_joint2], limits: {limits}}}\nleaves:\n  p: {{node: root, "
                    "type: posture}\n")
    result = runner.invoke(cli, ["validate", str(spec)])
    assert result.exit_code == 2 and "Traceback" not in result.output
    assert result.stderr.startswith(f"{spec}:3:") and message in result.stderr, result.stderr


def test_the_policy_defaults_to_the_urdf_velocity_limits():
    from treespec.policy.compiled import compile_policy
    from treespec.spec import load_spec_text
    from treespec.tree.build import build_tree

    spec = ("treespec: 1\nname: x\nrobot: {urdf: panda, joints: [panda_joint1, panda_joint5]}"
            "\nleaves:\n  p: {node: root, type: posture, gain: 1e6}\n")
    policy = compile_policy(build_tree(load_spec_text(spec)), native=False)
    assert policy.command_limits["velocity"].tolist() == [2.175, 2.61]
    assert np.isinf(policy.command_limits["jerk"]).all()
    qd = policy(np.array([1.0, 2.0]))
    ratio = np.abs(qd) / [2.175, 2.61]
    assert ratio.max() <= 1 and ratio.max() > 1 - 1e-9  # the posture asks for far more


XARM = """treespec: 1
name: xarm_reach
include: [bodies.yaml]
robot: {{urdf: xarm7{limits}}}
parameters:
  target: [0.3, 0.2, 0.3]
  obstacle: [0.5, 0.0, 0.3]
scene:
  ball: {{type: sphere, radius: 0.05, position: $obstacle}}
nodes:
  hand: {{parent: root, map: {{type: frame_point, frame: link7}}}}
leaves:
  reach:   {{node: hand, type: attractor, goal: $target, gain: 2.0, max_speed: 0.4,
             metric: 10.0}}
  avoid:   {{type: collision, bodies: all, obstacles: [ball], cutoff: 0.04, gain: 1.0e-3}}
  limits:  {{node: root, type: joint_limits, margin: 0.05, cutoff: 0.3}}
  posture: {{node: root, type: posture, metric: 0.02}}
"""


@pytest.mark.parametrize("bounded", [True, False])
def test_a_start_a_millimetre_from_a_ball_escapes_with_a_falling_potential(bounded, tmp_path):
    """As a new user tried it on a robot the project does not bundle: an xArm7, spheres
    from `treespec spheres` on its wrist links, a ball placed under the wrist 1.3 mm from
    the nearest sphere, RK4 at 0.01 s. Bounded (the URDF's 3.14 rad/s), the first command
    is at the limit, the potential falls from about 285 and the hand reaches the goal.
    Unbounded, the first command is ~1e5 rad/s and the rollout's potential rises."""
    from treespec.apps.metrics import goal_errors
    from treespec.apps.rollout import rollout
    from treespec.apps.summary import potential_rose
    from treespec.policy.compiled import compile_policy
    from treespec.spec import load_spec
    from treespec.spec.models import UrdfRobotSpec
    from treespec.spec.source import SourceMap
    from treespec.tree.build import build_tree
    from treespec.tree.geometry.spheres import bodies_yaml, fit_robot
    from treespec.tree.robot import build_urdf_robot

    robot = build_urdf_robot(UrdfRobotSpec(urdf="xarm7"), tmp_path, SourceMap("t"))
    fits = fit_robot(robot, links=["link5", "link6", "link7"])
    (tmp_path / "bodies.yaml").write_text(bodies_yaml(fits))
    spec = tmp_path / "xarm.yaml"
    spec.write_text(XARM.format(limits="" if bounded else ", limits: {velocity: .inf}"))
    tree = build_tree(load_spec(spec))
    policy = compile_policy(tree, native=False)
    q0 = np.array([0.0, 0.3, 0.0, 1.2, 0.0, 0.9, 0.0])
    C = policy.task("avoid", q0)[0].reshape(-1, 3)
    r = np.array([rad for f in fits for _, rad in f.spheres])
    down = np.array([0.0, 0.0, -1.0])
    k = int(np.argmin(C[:, 2] - r))  # the lowest sphere; the ball goes under it
    ball = C[k] + (r[k] + 0.05 + 0.0013) * down
    for _ in range(50):
        gap = np.linalg.norm(C - ball, axis=1) - r - 0.05
        ball = ball + (0.0013 - gap.min()) * down
    assert abs((np.linalg.norm(C - ball, axis=1) - r - 0.05).min() - 0.0013) < 1e-9
    first = np.abs(policy(q0, obstacle=ball)).max()
    traj = rollout(policy, q0[None], 6.0, 0.01, "rk4", obstacle=ball)[:, 0]
    phi = np.array([policy.potential(q, obstacle=ball) for q in traj])
    assert phi[0] > 100  # the barrier is deep in charge at the start
    if bounded:
        assert first <= 3.14 and not potential_rose(phi)
        assert goal_errors(policy, tree, traj[-1], obstacle=ball)["reach"] < 0.01
    else:
        assert first > 1e4 and potential_rose(phi)
