"""Progress reporting: a redrawn bar on a terminal, plain rate-limited lines in a log."""

from __future__ import annotations

import io

from stitchsim.progress import ProgressBar


class Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_log_gets_plain_lines_at_most_every_10_s_and_the_last_state():
    stream, clock = io.StringIO(), Clock()
    with ProgressBar("block_10x10 [none]", stream=stream, clock=clock) as bar:
        for step in range(1, 25):
            clock.now += 1.7  # 24 steps over 41 s
            bar(step, 24, f"step {step}")
            if step == 23:
                clock.now += 0.5
    lines = stream.getvalue().splitlines()
    assert lines[0] == "block_10x10 [none]: 1/24 (4 %) 2 s step 1"
    assert lines[-1] == "block_10x10 [none]: 24/24 (100 %) 41 s step 24"
    assert "\r" not in stream.getvalue() and "\033" not in stream.getvalue()
    assert 4 <= len(lines) <= 6  # every ~10 s of 41 s, not 24 lines
    times = [int(line.split(") ")[1].split(" s")[0]) for line in lines]
    assert all(b - a >= 9 for a, b in zip(times[:-2], times[1:-1], strict=True))


def test_the_last_state_is_written_on_close_when_it_was_not_yet():
    stream, clock = io.StringIO(), Clock()
    bar = ProgressBar("sweep", stream=stream, clock=clock)
    bar(1, 10, "ok 1")
    clock.now += 3
    bar(2, 10, "ok 2")  # within 10 s: held back
    assert stream.getvalue().splitlines() == ["sweep: 1/10 (10 %) 0 s ok 1"]
    bar.close()  # e.g. the sweep stopped early
    assert stream.getvalue().splitlines()[-1] == "sweep: 2/10 (20 %) 3 s ok 2"
    bar.close()
    assert len(stream.getvalue().splitlines()) == 2


def test_a_terminal_gets_one_redrawn_line_and_quiet_gets_nothing():
    stream = Terminal()
    with ProgressBar("run", stream=stream, clock=Clock()) as bar:
        bar(1, 2)
        bar(2, 2)
    text = stream.getvalue()
    assert text.count("\r") == 2 and text.endswith("\n") and text.count("\n") == 1
    quiet = io.StringIO()
    with ProgressBar("run", stream=quiet, enabled=False) as bar:
        bar(1, 2)
    assert quiet.getvalue() == ""
