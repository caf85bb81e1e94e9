"""The block-to-ledge pictures (RD-8 item 5): the arm's inverse kinematics for the animation,
the Meshcat recording (decoded from the standalone HTML: one frame per logged sample, the block's
and the plate's poses, the visible mode, the ledge and the block's size) and the experiment's
animation.html, written or skipped with --no-animation."""

import base64
import json
import math
import re

import numpy as np
import pytest

from rolling_drake.control.block_plan import BlockPlan, Segment
from rolling_drake.dynamics.planar_arm import build_planar_arm, closed_form_arm_terms
from rolling_drake.errors import OptionsError
from rolling_drake.experiments.block_to_ledge import (
    BlockDraw,
    BlockExperimentResult,
    BlockTrialLog,
    truth_model,
)
from rolling_drake.hybrid.block import FLIGHT, BlockModel
from rolling_drake.hybrid.block_params import BlockTaskParams
from rolling_drake.planning.mode_sequence import GOAL_MODE, ModeSequence
from rolling_drake.scenarios import LoadScenario
from rolling_drake.visualization.block_animation import block_arm_angles
from rolling_drake.visualization.block_strip import SaveBlockStrip

SCENARIO = LoadScenario("planar_station")
ARM = build_planar_arm(SCENARIO.station.arm)
MODEL = BlockModel(BlockTaskParams(arm=SCENARIO.station.arm))
DRAW = BlockDraw(size_delta=[0.0005, -0.0004])
STEP = 0.004  # [s] the trial's sample period (the camera's)
PLATE, ON_LEDGE = "plate.face0.F", GOAL_MODE
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _trial_log(n_plate=40, n_flight=80, n_rest=30):
    """A trial-shaped log: the block flat on the plate while the hand slides along x_T, a
    ballistic flight (the station's in-plane gravity) turning by pi, then at rest on the
    ledge, each flat face's lowest corner on its surface."""
    truth = truth_model(MODEL, DRAW)
    h = truth.params.block.height
    g = -float(SCENARIO.station.arm.gravity_vector()[1])
    n = n_plate + n_flight + n_rest
    t = STEP * np.arange(n)
    x = np.zeros((n, 12))
    x[:, 0], x[:, 1] = ARM.home_hand_position
    x[:n_plate, 0] += 0.1 * t[:n_plate]
    x[n_plate:, 0] = x[n_plate - 1, 0]
    x[:, 2] = np.linspace(0.0, 0.2, n)
    x[:n_plate, 3] = x[:n_plate, 0]
    x[:n_plate, 4] = x[:n_plate, 1] + h / 2
    start, land = x[n_plate - 1, 3:5], np.array([1.30, truth.params.ledge.top + h / 2])
    tf = t[n_plate : n_plate + n_flight] - t[n_plate - 1]
    duration = tf[-1] + STEP
    vy = (land[1] - start[1] + 0.5 * g * duration**2) / duration
    x[n_plate : n_plate + n_flight, 3] = start[0] + (land[0] - start[0]) * tf / duration
    x[n_plate : n_plate + n_flight, 4] = start[1] + vy * tf - 0.5 * g * tf**2
    x[n_plate : n_plate + n_flight, 5] = math.pi * tf / duration
    x[n_plate + n_flight :, 3:6] = [*land, math.pi]
    modes = [PLATE] * n_plate + [FLIGHT] * n_flight + [ON_LEDGE] * n_rest
    log = BlockTrialLog(t, x, np.zeros((n, 3)), modes, list(modes), [], 0.0, {})
    return truth, log


def _recording(html: str) -> list:
    """Meshcat's commands in the standalone HTML (msgpack, base64 in data: URLs)."""
    msgpack = pytest.importorskip("msgpack")
    blobs = re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html)
    return [msgpack.unpackb(base64.b64decode(b)) for b in blobs]


def _tracks(commands) -> dict:
    """(path, track name) -> (frame numbers, values) of the set_animation command; and fps."""
    (animation,) = [c for c in commands if c["type"] == "set_animation"]
    out, fps = {}, set()
    for a in animation["animations"]:
        fps.add(a["clip"]["fps"])
        for track in a["clip"]["tracks"]:
            keys = track["keys"]
            out[a["path"], track["name"]] = ([k["time"] for k in keys], [k["value"] for k in keys])
    (rate,) = fps
    return out, rate


def _meshcat():
    from rolling_drake.visualization import MeshcatUnavailableError, StartMeshcat

    try:
        return StartMeshcat()
    except MeshcatUnavailableError as e:  # run with DRAKE_ALLOW_NETWORK=meshcat (as CI does)
        pytest.skip(str(e))


def _z_angle(quaternion) -> float:
    """The angle about z of a three.js quaternion (x, y, z, w) about z only."""
    qx, qy, qz, qw = quaternion
    assert abs(qx) < 1e-12 and abs(qy) < 1e-12
    return 2.0 * math.atan2(qz, qw)


def test_arm_angles_put_the_hand_at_reachable_poses_and_stretch_toward_the_rest():
    rng = np.random.default_rng(4)
    q_true = np.column_stack(
        [rng.uniform(0.3, 1.5, 20), rng.uniform(-2.0, -0.2, 20), rng.uniform(-1.0, 2.0, 20)]
    )
    params = SCENARIO.station.arm
    x = np.zeros((21, 12))
    for k, q in enumerate(q_true):
        phi, px, py = closed_form_arm_terms(params, q, np.zeros(3)).pose
        x[k, 0:3] = px, py, phi
    x[20, 0:3] = 1.2, 0.1, 0.3  # the wrist point 1.25 m out: past L1 + L2 = 0.75 m
    q, out = block_arm_angles(ARM, x)
    assert not out[:20].any() and out[20]
    wrapped = np.remainder(q[:20] - q_true + math.pi, 2 * math.pi) - math.pi
    assert np.max(np.abs(wrapped)) < 1e-9
    # Out of reach: link 3 at the hand's angle, the wrist on the reach circle toward the
    # hand's wrist point (1.2 + 0.15 sin 0.3, 0.1 - 0.15 cos 0.3).
    L1, L2, L3 = params.link_lengths
    assert math.remainder(q[20].sum() - math.pi / 2 - 0.3, 2 * math.pi) == pytest.approx(0.0)
    a1, a2 = q[20, 0], q[20, 0] + q[20, 1]
    wrist = np.array([L1 * math.cos(a1) + L2 * math.cos(a2), L1 * math.sin(a1) + L2 * math.sin(a2)])
    target = np.array([1.2 + L3 * math.sin(0.3), 0.1 - L3 * math.cos(0.3)])
    assert wrist == pytest.approx((L1 + L2) * target / np.linalg.norm(target), abs=1e-6)
    with pytest.raises(OptionsError, match="x"):
        block_arm_angles(ARM, np.zeros(3))


@pytest.mark.meshcat
def test_the_recording_replays_the_log_frame_by_frame(tmp_path):
    from rolling_drake.visualization.block_animation import ExportBlockAnimation

    truth, log = _trial_log()
    meshcat = _meshcat()
    path = ExportBlockAnimation(
        tmp_path / "animation.html", SCENARIO, truth, log.t, log.x, log.modes, meshcat=meshcat
    )
    html = path.read_text()
    assert "<html" in html[:2000].lower() and len(html) > 100_000
    commands = _recording(html)
    tracks, fps = _tracks(commands)
    # One frame per logged sample, at the log's rate.
    assert fps == pytest.approx(1.0 / STEP)
    frames, positions = tracks["/station/object", ".position"]
    assert frames == list(range(log.t.size))
    _, quaternions = tracks["/station/object", ".quaternion"]
    for k in (0, 39, 40, 77, 119, 149):
        assert positions[k] == pytest.approx([log.x[k, 3], log.x[k, 4], 0.0], abs=1e-12)
        turn = math.remainder(_z_angle(quaternions[k]) - log.x[k, 5], 2 * math.pi)
        assert turn == pytest.approx(0.0, abs=1e-12)
    # The plate's centre: half a thickness below H along the plate's normal y_H.
    _, plate = tracks["/station/plate", ".position"]
    thickness = SCENARIO.station.arm.plate_thickness
    for k in (0, 20, 149):
        phi = log.x[k, 2]
        centre = log.x[k, 0:2] - 0.5 * thickness * np.array([-math.sin(phi), math.cos(phi)])
        assert plate[k][:2] == pytest.approx(centre, abs=1e-12)
    # Exactly the current mode's copy of the block is visible at every frame.
    names = {PLATE: "plate_face0_F", FLIGHT: "flight", ON_LEDGE: "ledge_face2_F"}
    for k in range(log.t.size):
        for mode, name in names.items():
            keys, values = tracks[f"/station/object/{name}", ".visible"]
            last = max(i for i, f in enumerate(keys) if f <= k)
            assert values[last] == (log.modes[k] == mode), (k, mode)
    # The block drawn at the trial's size, the ledge as the model's box.
    boxes = {}
    for c in commands:
        if c["type"] == "set_object":
            (g,) = c["object"]["geometries"]
            boxes[c["path"]] = (g["width"], g["height"], g["depth"]) if "width" in g else None
    b, ledge = truth.params.block, truth.params.ledge
    assert boxes["/station/object/flight"][:2] == pytest.approx([b.width, b.height])
    assert b.width == pytest.approx(0.0605) and b.height == pytest.approx(0.0296)
    assert boxes["/station/scenery/ledge"][:2] == pytest.approx([0.25, 0.35])
    (X_TL,) = [c for c in commands if c["type"] == "set_transform"
               and c["path"] == "/station/scenery/ledge"]  # fmt: skip
    assert X_TL["matrix"][12:15] == pytest.approx(
        [0.5 * (ledge.x_min + ledge.x_max), 0.5 * ledge.top, 0.0]
    )
    for mode in (PLATE, FLIGHT, ON_LEDGE):
        assert mode in html[html.index("rolling-drake-legend") :]
    # The camera looks down z_T at the scene (Meshcat's target is in three.js's y-up frame).
    (target,) = [c["value"] for c in commands if c["type"] == "set_target"]
    assert target[1] == 0.0 and 0.4 < target[0] < 1.0
    # Joint angles from the log (a torque-coupled truth's) are drawn as given.
    q = np.tile([1.0, -1.0, 1.5], (log.t.size, 1))
    path = ExportBlockAnimation(tmp_path / "q.html", SCENARIO, truth, log.t, log.x, q=q,
                                meshcat=meshcat)  # fmt: skip
    tracks, _ = _tracks(_recording(path.read_text()))
    _, link1 = tracks["/station/link1", ".quaternion"]
    assert _z_angle(link1[-1]) == pytest.approx(1.0)
    with pytest.raises(OptionsError, match="q"):
        ExportBlockAnimation(tmp_path / "bad.html", SCENARIO, truth, log.t, log.x, q=q[:3],
                             meshcat=meshcat)  # fmt: skip


def test_the_strips_are_written_with_the_trials_block(tmp_path):
    truth, log = _trial_log()
    plan = _plan(log)
    SaveBlockStrip(tmp_path / "primitives.png", MODEL, plan)
    SaveBlockStrip(tmp_path / "trial.png", truth, plan, log=log)
    for name in ("primitives.png", "trial.png"):
        data = (tmp_path / name).read_bytes()
        assert data[:8] == PNG_MAGIC and len(data) > 20_000


def _plan(log) -> BlockPlan:
    """A three-primitive plan over the log (what the strips and result.json read of a plan)."""
    segments = []
    for primitive, mode in (("grasp", PLATE), ("flight", FLIGHT), ("landing", ON_LEDGE)):
        idx = [k for k, m in enumerate(log.modes) if m == mode]
        segments.append(Segment(primitive, (mode,), float(log.t[idx[0]]),
                                log.t[idx] - log.t[idx[0]], log.x[idx], log.u[idx]))  # fmt: skip
    sequence = ModeSequence((PLATE, FLIGHT, ON_LEDGE), (), 0.0, 2.0)
    return BlockPlan(sequence, "cheapest", segments, log.x[0], 0.0, [], [])


@pytest.mark.meshcat
def test_the_experiment_writes_the_animation_unless_disabled(tmp_path):
    import os

    allowed = os.environ.get("DRAKE_ALLOW_NETWORK")
    if allowed is not None and "meshcat" not in allowed.split(":"):
        pytest.skip("DRAKE_ALLOW_NETWORK does not allow meshcat")
    _, log = _trial_log()
    result = BlockExperimentResult(SCENARIO, "cheapest", 0, 1, _plan(log), MODEL, [DRAW])
    result.logs["closed_loop"].append(log)
    written = result.write(tmp_path / "on")
    assert written["animation"] == {"written": True, "file": "animation.html"}
    assert "animation.html" in written["artifacts"]
    html = (tmp_path / "on" / "animation.html").read_text()
    tracks, _ = _tracks(_recording(html))
    assert len(tracks["/station/object", ".position"][0]) == log.t.size
    on_disk = json.loads((tmp_path / "on" / "result.json").read_text())
    assert on_disk["animation"]["written"] is True
    assert {"primitives.png", "trial_strip.png"} <= set(on_disk["artifacts"])
    skipped = result.write(tmp_path / "off", animation=False)
    assert skipped["animation"] == {"written": False, "reason": "disabled (no_animation)"}
    assert not (tmp_path / "off" / "animation.html").exists()
    assert "animation.html" not in skipped["artifacts"]


@pytest.mark.slow  # the plan (8-25 s on the shared host) and one trial open and closed loop
@pytest.mark.meshcat
def test_the_cli_writes_an_animation_of_the_first_closed_loop_trial(tmp_path):
    import os

    from rolling_drake.cli import main

    allowed = os.environ.get("DRAKE_ALLOW_NETWORK")
    if allowed is not None and "meshcat" not in allowed.split(":"):
        pytest.skip("DRAKE_ALLOW_NETWORK does not allow meshcat")
    out = tmp_path / "run"
    code = main(["experiment", "block_to_ledge", "--trials", "1", "--output-dir", str(out)])
    data = json.loads((out / "result.json").read_text())
    assert code == (0 if data["target_met"] else 1)
    assert data["animation"] == {"written": True, "file": "animation.html"}
    tracks, fps = _tracks(_recording((out / "animation.html").read_text()))
    logged = np.load(out / "trials.npz")
    t, x = logged["closed_loop_0_t"], logged["closed_loop_0_x"]
    frames, positions = tracks["/station/object", ".position"]
    assert fps == pytest.approx(1.0 / np.median(np.diff(t))) and len(frames) == t.size
    assert positions[-1][:2] == pytest.approx(x[-1, 3:5], abs=1e-12)
