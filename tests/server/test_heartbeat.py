"""The robot side's supervision of the web process: heartbeats on the emergency-stop
channel, and what silence does (server/robot/estop.py). In one process, with the real
channel (a spawn-context pipe and shared memory), a listener thread and a fake robot."""

from __future__ import annotations

import multiprocessing
import threading
import time

from server.robot.estop import EstopLine, EstopListener

SILENCE_S = 0.4


class _Calls:
    def __init__(self) -> None:
        self.silences: list[tuple[float, str]] = []
        self.stops: list[tuple[int | None, str]] = []
        self.lock = threading.Lock()

    def on_silence(self, reason: str) -> None:
        with self.lock:
            self.silences.append((time.monotonic(), reason))

    def handle(self, seq: int | None, reason: str) -> bool:
        with self.lock:
            self.stops.append((seq, reason))
        return True


def _listen(silence_s: float | None = SILENCE_S) -> tuple[EstopLine, EstopListener, _Calls]:
    line = EstopLine(multiprocessing.get_context("spawn"))
    calls = _Calls()
    listener = EstopListener(*line.robot_end(), handle=calls.handle, on_start=lambda: None,
                             on_silence=calls.on_silence, silence_s=silence_s)  # fmt: skip
    return line, listener, calls


def _beat_for(line: EstopLine, seconds: float) -> float:
    end = time.monotonic() + seconds
    last = time.monotonic()
    while time.monotonic() < end:
        assert line.beat()
        last = time.monotonic()
        time.sleep(0.05)
    return last


def test_silence_before_the_first_beat_is_not_supervised():
    line, listener, calls = _listen()
    time.sleep(3 * SILENCE_S)
    assert calls.silences == []  # unarmed: a robot process driven without an event loop
    line.close()
    listener.thread.join(5)
    assert calls.stops == [(None, "the server process ended")]


def test_beats_keep_it_quiet_and_their_end_is_acted_on_in_time_and_again():
    line, listener, calls = _listen()
    _beat_for(line, 3 * SILENCE_S)
    assert calls.silences == []
    last = _beat_for(line, 0.1)
    time.sleep(3 * SILENCE_S)
    first, reason = calls.silences[0]
    # After the timeout, within a quarter of it (the check interval) and scheduling slack.
    assert SILENCE_S < first - last < 1.25 * SILENCE_S + 0.15, first - last
    assert "no heartbeat" in reason and f"limit {SILENCE_S:g} s" in reason
    assert len(calls.silences) >= 3  # checked again while it lasts (a trial started meanwhile)
    assert calls.stops == []  # silence is not an emergency stop (no acknowledgement)
    # Beats again: quiet again.
    _beat_for(line, 0.2)
    seen = len(calls.silences)
    _beat_for(line, 3 * SILENCE_S)
    assert len(calls.silences) == seen
    line.close()
    listener.thread.join(5)


def test_an_emergency_stop_among_beats_is_acknowledged():
    line, listener, calls = _listen()
    _beat_for(line, 0.2)
    assert line.trigger(7, "pressed")
    deadline = time.monotonic() + 5
    while line.acked(7) is None and time.monotonic() < deadline:
        time.sleep(0.01)
    ack = line.acked(7)
    assert ack is not None and ack.seq == 7 and ack.aborted_trial
    assert calls.stops == [(7, "pressed")]
    assert listener.last_beat is not None
    line.close()
    listener.thread.join(5)


def test_without_a_timeout_there_is_no_supervision():
    line, listener, calls = _listen(silence_s=None)
    _beat_for(line, 0.1)
    time.sleep(2 * SILENCE_S)
    assert calls.silences == []
    line.close()
    listener.thread.join(5)


def test_a_heartbeat_timeout_out_of_range_is_refused_by_vgc_serve(tmp_path):
    import subprocess
    import sys

    for bad in ("0.1", "nan", "100"):
        out = subprocess.run(
            [sys.executable, "-m", "vgc_cli", "serve", "--heartbeat-timeout", bad, "--port", "0",
             "--recordings", str(tmp_path)],
            capture_output=True, text=True, timeout=60,
        )  # fmt: skip
        assert out.returncode != 0
        assert "heartbeat_timeout_s" in out.stderr and "from 0.5 to 60 s" in out.stderr, out.stderr
