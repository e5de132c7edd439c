"""Preview and replay timing with a fake clock: play, pause, scrub, speed (preview 0.25x..4x,
replay 1x / 2x / 4x), the end; tracks from the preview endpoint's samples and from stored
telemetry; the player drives the ghost arm and the GUI slider."""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import pytest
import viser

from backend.telemetry.synthetic import synthetic_session
from backend.viz.playback import PlaybackError, Player, Timeline, Track, fmt_time
from backend.viz.preview import track_from_preview
from backend.viz.replay import MAX_RATE_HZ, REPLAY_SPEEDS, track_from_block
from backend.viz.scene import ArmScene
from backend.viz.style import NODES
from controller.kinematics.planar import fk
from controller.model.params import default_robot


def test_timeline_play_pause_seek_speed() -> None:
    tl = Timeline(10.0, (0.5, 1.0, 2.0, 4.0))
    assert tl.position(0.0) == 0.0 and not tl.playing
    tl.play(100.0)
    assert tl.position(103.0) == pytest.approx(3.0)
    tl.set_speed(4.0, 103.0)
    assert tl.position(104.0) == pytest.approx(7.0)  # 3 s + 1 s at 4x
    tl.pause(104.0)
    assert tl.position(200.0) == pytest.approx(7.0)
    tl.seek(2.5, 200.0)  # scrub while paused
    assert tl.position(300.0) == pytest.approx(2.5)
    tl.play(300.0)
    assert tl.position(301.0) == pytest.approx(2.5 + 4.0)  # still 4x


def test_timeline_end_and_restart() -> None:
    tl = Timeline(5.0, (1.0, 2.0))
    tl.play(0.0)
    tl.set_speed(2.0, 0.0)
    assert tl.tick(2.0) == pytest.approx(4.0) and tl.playing
    assert tl.tick(3.0) == pytest.approx(5.0) and not tl.playing  # paused at the end
    assert tl.position(10.0) == 5.0
    tl.play(10.0)  # from the end: starts again
    assert tl.position(11.0) == pytest.approx(2.0)
    tl.seek(-3.0, 11.0)
    assert tl.position(11.0) == 0.0
    tl.seek(99.0, 11.0)
    assert tl.position(12.0) == 5.0


def test_timeline_refuses_bad_values() -> None:
    tl = Timeline(5.0, (1.0, 2.0, 4.0))
    with pytest.raises(PlaybackError, match="speed must be one of 1, 2, 4"):
        tl.set_speed(3.0, 0.0)
    with pytest.raises(PlaybackError, match="position"):
        tl.seek(float("nan"), 0.0)
    with pytest.raises(PlaybackError, match="duration"):
        Timeline(float("inf"), (1.0,))


def test_track_interpolates_and_trails() -> None:
    m = default_robot()
    t = np.array([0.0, 1.0, 2.0])
    q = np.array([[-1.0, 0.2], [-0.5, 0.4], [0.0, 0.6]])
    tr = Track(
        kind="preview", title="x", t=t, q=q, q_ref=q, path=np.zeros((2, 2)), l1=m.l1, l2=m.l2
    )
    qq, qr, st = tr.at(0.5)
    assert qq == pytest.approx([-0.75, 0.3]) and qr == pytest.approx([-0.75, 0.3]) and st is None
    assert tr.trail(2.0, 1.0).shape == (2, 2)
    assert tr.duration == 2.0
    with pytest.raises(PlaybackError, match="ascending"):
        Track(kind="replay", title="x", t=t[::-1].copy(), q=q, path=q, l1=m.l1, l2=m.l2)


def test_preview_track_from_the_endpoint_samples() -> None:
    m = default_robot()
    result = {
        "feasible": True,
        "space": "cartesian",
        "t": [0.0, 1.0, 2.0],
        "q_deg": [[-60.0, 90.0], [-50.0, 80.0], [-40.0, 70.0]],
        "path_mm": [[400.0, -300.0], [410.0, -290.0], [420.0, -280.0]],
    }
    tr = track_from_preview(result, m)
    assert tr.kind == "preview" and tr.duration == 2.0
    assert tr.q[0] == pytest.approx([math.radians(-60), math.radians(90)])
    assert tr.path[2] == pytest.approx([0.42, -0.28])
    with pytest.raises(PlaybackError, match="cannot be previewed: geometry"):
        track_from_preview({"t": [], "q_deg": [], "notes": ["geometry"]}, m)


def test_replay_track_from_stored_telemetry() -> None:
    m = default_robot()
    block = synthetic_session(duration=4.0, rate=500.0, t0=10.0)
    tr = track_from_block(block, m, "session")
    assert tr.kind == "replay"
    assert tr.duration == pytest.approx(4.0, abs=0.01)  # from the session's first sample
    assert tr.t.shape[0] <= 4.0 * MAX_RATE_HZ + 2  # decimated
    assert tr.q_ref is not None and tr.state is not None
    q, _, st = tr.at(1.0)
    i = int(np.searchsorted(block.t, 11.0))
    assert q == pytest.approx([block.values["q_shoulder"][i], block.values["q_elbow"][i]], abs=0.01)
    assert st == "running"
    assert REPLAY_SPEEDS == (1.0, 2.0, 4.0)
    empty = synthetic_session(duration=0.1)
    empty.values["q_shoulder"][:] = np.nan
    with pytest.raises(PlaybackError, match="all missing"):
        track_from_block(empty, m, "x")


class Clock:
    def __init__(self) -> None:
        self.t = 50.0

    def __call__(self) -> float:
        return self.t


@pytest.fixture(scope="module")
def server() -> Iterator[viser.ViserServer]:
    srv = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield srv
    srv.stop()


def test_player_replays_at_4x_on_the_ghost(server: viser.ViserServer) -> None:
    server.scene.reset()
    m = default_robot()
    scene = ArmScene(server, m)
    scene.build()
    clock = Clock()
    player = Player(scene, clock=clock)
    tr = track_from_block(synthetic_session(duration=8.0, rate=200.0), m, "session")
    st = player.load(tr, speed=4.0)
    assert st["loaded"] and st["speeds"] == [1.0, 2.0, 4.0] and not st["playing"]
    assert scene.ghost_root.visible is True and player.gui["folder"].visible is True
    player.control("play")
    clock.t += 1.0
    assert player.tick(clock.t) is True
    assert player.status()["position_s"] == pytest.approx(4.0)
    q, _, _ = tr.at(4.0)
    assert scene.ghost.q == pytest.approx(tuple(q))
    assert player.gui["slider"].value == pytest.approx(4.0, abs=0.05)
    label = scene.nodes[NODES["ghost_label"]].text
    assert "REPLAY" in label and "4×" in label and "running" in label
    with pytest.raises(PlaybackError, match="speed must be one of"):
        player.control("speed", speed=0.5)  # replays: 1x, 2x, 4x only
    player.control("speed", speed=2.0)
    assert player.gui["speed"].value == "2x"  # the panel follows REST changes
    clock.t += 1.0
    player.tick(clock.t)
    assert player.status()["position_s"] == pytest.approx(6.0)
    clock.t += 10.0
    assert player.tick(clock.t) is False  # reached the end
    assert player.status()["position_s"] == pytest.approx(tr.duration, abs=1e-3)
    player.control("seek", position=1.0)
    assert scene.ghost.q == pytest.approx(tuple(tr.at(1.0)[0]))
    player.close()
    assert scene.ghost_root.visible is False and player.status() == {"loaded": False}
    with pytest.raises(PlaybackError, match="nothing to play"):
        player.control("play")


def test_player_preview_target_and_gui_scrub(server: viser.ViserServer) -> None:
    server.scene.reset()
    m = default_robot()
    scene = ArmScene(server, m)
    scene.build()
    clock = Clock()
    player = Player(scene, clock=clock)
    q = np.array([[-1.0, 1.0], [-0.5, 1.2]])
    tr = Track(kind="preview", title="line", t=np.array([0.0, 2.0]), q=q, q_ref=q, path=q,
               l1=m.l1, l2=m.l2)  # fmt: skip
    assert player.load(tr)["speeds"] == [0.25, 0.5, 1.0, 2.0, 4.0]
    player.control("speed", speed=0.25)
    player.control("play")
    clock.t += 4.0  # 4 s at 0.25x = 1 s of exercise
    player.tick(clock.t)
    assert player.status()["position_s"] == pytest.approx(1.0)
    target = scene.nodes[NODES["ghost_target"]].position
    assert tuple(target[:2]) == pytest.approx(fk(-0.75, 1.1, m.l1, m.l2), abs=1e-9)
    assert fmt_time(61.25) == "1:01.2" and fmt_time(3725) == "1:02:05"
    with pytest.raises(PlaybackError, match="action must be"):
        player.control("rewind")
