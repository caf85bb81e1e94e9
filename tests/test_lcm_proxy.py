"""The LCM fault injector (RD-9 item 5): each fault at its rate, directions by channel, and a
camera blackout; the hardware station's receivers count what the proxy broke."""

import numpy as np
import pytest
from pydrake.lcm import DrakeLcm

from rolling_drake.config.station import LcmChannels
from rolling_drake.errors import OptionsError
from rolling_drake.hardware import messages
from rolling_drake.hardware.lcmtypes.rolling_drake_lcm import arm_command_t, mocap_frame_t
from rolling_drake.hardware.messages import seal
from rolling_drake.scenarios import LoadScenario
from rolling_drake.workflows.lcm_proxy import LcmProxy, ProxyFaults, lcm_proxy

CH = LcmChannels()


def _frame(k):
    m = mocap_frame_t()
    m.capture_utime, m.frame_number, m.tracking_valid = 4000 * k, k, True
    return seal(m)


def _run(faults, n=1000, channel=CH.mocap_frame, dt=0.004):
    driver, controller = DrakeLcm("memq://"), DrakeLcm("memq://")
    proxy = LcmProxy(driver, controller, CH, faults, start=0.0)
    arrivals = []
    controller.Subscribe(channel, lambda b: arrivals.append((now[0], b)))
    now = [0.0]
    for k in range(n):
        now[0] = k * dt
        driver.Publish(channel, _frame(k + 1))
        proxy.pump(now[0])
        controller.HandleSubscriptions(0)
    for _ in range(3):  # deliver what is still delayed or held
        now[0] += 1.0
        proxy.pump(now[0])
        controller.HandleSubscriptions(0)
    return proxy, arrivals


def _decoded(arrivals):
    out = []
    for t, b in arrivals:
        try:
            out.append((t, messages.decode_checked(mocap_frame_t, b)))
        except messages.MessageRejected as e:
            out.append((t, e.reason))
    return out


def test_no_faults_forwards_everything_in_order_and_only_downstream():
    proxy, arrivals = _run(ProxyFaults())
    numbers = [m.frame_number for _, m in _decoded(arrivals)]
    assert numbers == list(range(1, 1001))
    assert proxy.counts["received"] == proxy.counts["sent"] == 1000
    # A command goes the other way; a frame published on the controller's bus is not forwarded.
    driver, controller = DrakeLcm("memq://"), DrakeLcm("memq://")
    proxy = LcmProxy(driver, controller, CH, ProxyFaults(), start=0.0)
    got = {"driver": [], "controller": []}
    driver.Subscribe(CH.arm_command, got["driver"].append)
    driver.Subscribe(CH.mocap_frame, got["driver"].append)
    c = arm_command_t()
    c.sequence, c.mode = 1, 1
    controller.Publish(CH.arm_command, seal(c))
    controller.Publish(CH.mocap_frame, _frame(1))
    proxy.pump(0.0)
    driver.HandleSubscriptions(0)
    assert len(got["driver"]) == 1 and arm_command_t.decode(got["driver"][0]).sequence == 1


@pytest.mark.parametrize(
    "fault, rate", [("drop", 0.1), ("corrupt", 0.2), ("duplicate", 0.1), ("reorder", 0.1)]
)
def test_each_fault_at_its_rate(fault, rate):
    proxy, arrivals = _run(ProxyFaults(**{fault: rate}, seed=4))
    names = {"drop": "dropped", "corrupt": "corrupted", "duplicate": "duplicated"}
    counted = proxy.counts[names.get(fault, "reordered")]
    assert abs(counted - 1000 * rate) < 4 * np.sqrt(1000 * rate * (1 - rate))  # 4 sigma
    decoded = _decoded(arrivals)
    good = [m.frame_number for _, m in decoded if not isinstance(m, str)]
    if fault == "drop":
        assert len(arrivals) == 1000 - counted and good == sorted(good)
    elif fault == "corrupt":  # every corrupted frame is caught (checksum or decoding)
        assert sum(isinstance(m, str) for _, m in decoded) == counted
    elif fault == "duplicate":
        assert len(good) == 1000 + counted and len(set(good)) == 1000
    else:  # reordered: each held frame arrives right after its successor
        inversions = sum(b < a for a, b in zip(good, good[1:], strict=False))
        assert sorted(good) == list(range(1, 1001))  # none lost (a last held one goes alone)
        assert counted - 1 <= inversions <= counted


def test_delay_and_camera_blackout():
    proxy, arrivals = _run(
        ProxyFaults(delay=0.005, camera_blackout_start=1.0, camera_blackout_length=0.1)
    )
    decoded = _decoded(arrivals)
    lost = set(range(1, 1001)) - {m.frame_number for _, m in decoded}
    assert lost == set(range(251, 276))  # sent at 1.000 ... 1.096 s: 100 ms of frames
    assert proxy.counts["blacked_out"] == 25
    # Delayed: each frame arrives at the first pump at least 5 ms after it was sent.
    for t, m in decoded[:-3]:  # (the last ones go out in the final flush)
        sent = (m.frame_number - 1) * 0.004
        assert sent + 0.005 <= t + 1e-12 <= sent + 0.005 + 0.004 + 1e-9


def test_bad_options_are_named():
    scenario = LoadScenario("planar_station")
    with pytest.raises(OptionsError, match="drop"):
        ProxyFaults(drop=1.5).validate()
    with pytest.raises(OptionsError, match="to"):
        lcm_proxy(scenario, "memq://", "memq://", ProxyFaults(), duration=0.01)
    with pytest.raises(OptionsError, match="from"):
        lcm_proxy(scenario, "nonsense", "memq://", ProxyFaults(), duration=0.01)


@pytest.mark.lcm_udp
def test_through_the_proxy_process_commands_go_stale_and_corruption_is_caught():
    """hardware-sim on bus A, `rolling-drake lcm-proxy` A <-> B (drop 10 %, corrupt 20 %,
    delay 100 ms), the test as the controller on B: corrupt statuses are caught, and the
    delayed commands are all rejected as stale, so the driver never leaves holding."""
    import os
    import signal
    import subprocess
    import sys
    import time

    from test_hardware_sim import _command, _udp_lcm_or_skip

    from rolling_drake.hardware.lcmtypes.rolling_drake_lcm import arm_status_t

    _udp_lcm_or_skip()
    port = 30000 + os.getpid() % 10000
    bus_a, bus_b = (f"udpm://239.255.76.67:{p}?ttl=0" for p in (port, port + 1))
    cli = [sys.executable, "-m", "rolling_drake.cli"]
    sim = subprocess.Popen(
        [*cli, "hardware-sim", "--lcm-url", bus_a], stdout=subprocess.PIPE, text=True
    )
    proxy = subprocess.Popen(
        [*cli, "lcm-proxy", "--from", bus_a, "--to", bus_b, "--drop", "0.1", "--corrupt", "0.2"]
        + ["--delay", "0.1", "--seed", "1"],
        stdout=subprocess.PIPE,
        text=True,
    )
    lcm = DrakeLcm(bus_b)
    raw, good = [], []
    lcm.Subscribe(CH.arm_status, raw.append)
    try:
        deadline = time.monotonic() + 60
        while len(raw) < 200 and time.monotonic() < deadline:
            lcm.HandleSubscriptions(10)
            if raw and len(raw) % 2 == 0:
                try:
                    last = messages.decode_checked(arm_status_t, raw[-1])
                except messages.MessageRejected:
                    continue
                good.append(last)
                lcm.Publish(CH.arm_command, _command(len(good), last.utime, last.joint_torque))
        assert len(raw) >= 200, "no statuses through the proxy"
    finally:
        for p in (proxy, sim):
            p.send_signal(signal.SIGTERM)
        outs = [p.communicate(timeout=30)[0] for p in (proxy, sim)]
    bad = 0
    statuses = []
    for b in raw:
        try:
            statuses.append(messages.decode_checked(arm_status_t, b))
        except messages.MessageRejected:
            bad += 1
    assert 0.1 * len(raw) < bad < 0.3 * len(raw)  # ~20 % corrupted, every one caught
    assert all(s.last_command_sequence == 0 for s in statuses)  # nothing applied
    assert all(s.driver_state == arm_status_t.STATE_HOLDING for s in statuses)
    assert statuses[-1].commands_rejected > 0
    assert "dropped" in outs[0] and "hardware-sim stopped" in outs[1]
    print(f"\n{outs[0].strip().splitlines()[-1]}\n{outs[1].strip().splitlines()[-1]}")
