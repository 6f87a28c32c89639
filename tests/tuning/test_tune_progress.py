"""Progress of `oft tune` in a log: trials done/total, ETA from this run's pace, best so far."""

import io

from oft_control.tuning.progress import TuneProgress


def test_log_lines_count_resumed_trials_and_show_the_best():
    """Resumed at 4 of 10: the first line says 4/10; after 2 more the line says 6/10 with an
    ETA and the best value; the final line is written on close."""
    stream = io.StringIO()
    bar = TuneProgress(10, done=4, best=9.5, stream=stream, terminal=False, interval_s=3600)
    bar.trial_done(3.25)
    bar.trial_done(2.5)
    assert bar.line().startswith("tune: 6/10 trials done") and "ETA" in bar.line()
    assert bar.line().endswith("best 2.5")
    bar.close()
    lines = stream.getvalue().splitlines()
    assert lines[0].startswith("tune: 4/10 trials done") and lines[0].endswith("best 9.5")
    assert lines[-1].startswith("tune: 6/10 trials done")


def test_nothing_to_do_prints_nothing():
    stream = io.StringIO()
    bar = TuneProgress(4, done=4, stream=stream, terminal=False)
    bar.close()
    assert stream.getvalue() == ""
