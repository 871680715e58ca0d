"""Progress lines and ETAs (sketchsweep.progress) on synthetic trials, a fake clock and no Ray:
the ETA of a simulated sweep against its true time left, a resumed trial's iteration, the
heartbeat's lines, and what a trial reports between checkpoints (launch.TuneSink)."""

from __future__ import annotations

import math
import re
import time

import pytest

from sketchsweep import heartbeat
from sketchsweep import launch as launch_mod
from sketchsweep import progress as pg
from sketchsweep.fmt import duration


class FakeTrial:
    """What Progress reads of a Tune trial."""

    def __init__(self, setting: str, seed: int, iterations: int, status="PENDING", last=None):
        flat = {"setting": setting, "seed": seed, "gamma": 0.85, "iterations": iterations}
        self.config = {"trial": flat}
        self.status, self.last_result = status, last or {}
        self.name = f"{setting}_s{seed}_g0.85"


class Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def seconds(text: str) -> float:
    m = re.fullmatch(r"~?(?:(\d+)h)?(?:(\d+)m)?(?:(\d+)s)?", text)
    assert m and text.strip("~"), text
    h, mi, s = (int(g or 0) for g in m.groups())
    return 3600 * h + 60 * mi + s


def trial_events(trial: FakeTrial, start: float, dt: float, setup: float, iterations: int):
    """One trial's events from ``start``: ``setup`` s of start-up (iteration-0 tests), then an
    iteration every ``dt`` s, reported as launch.TuneSink does (at its start, before its tests,
    at least every launch.REPORT_S, and at every 10th iteration a checkpoint's report)."""
    out = [(start, "start", {})]

    def report(t, it, doing=None):
        r = {"iteration": it, "start_iteration": 0, "time_since_restore": t - start}
        out.append((t, "result", {**r, **({"doing": doing} if doing else {})}))

    report(start + 0.5, 0, "starting")
    report(start + 0.5, 0, "testing")
    told = start + 0.5
    for it in range(1, iterations + 1):
        t = start + setup + it * dt
        if it % 10 == 0:
            report(t, it)
            told = t
        elif t - told >= launch_mod.REPORT_S or it == 1:
            report(t, it, "training")
            told = t
    out.append((start + setup + iterations * dt, "complete", {}))
    return out


def simulate(plan: dict[str, float], seeds: int, iterations: int, slots: int, setup: float):
    """The events of a sweep: trials of each setting in ``plan`` (seconds per iteration) x
    ``seeds``, started in that order on ``slots`` slots (``trial_events``). Returns (trials,
    events sorted by time, the sweep's end)."""
    trials = [FakeTrial(s, k, iterations) for k in range(seeds) for s in plan]
    events: list[tuple[float, int, str, FakeTrial, dict]] = []
    free = [0.0] * slots
    for trial in trials:
        start = min(free)
        slot = free.index(start)
        dt = plan[trial.config["trial"]["setting"]]
        mine = trial_events(trial, start, dt, setup, iterations)
        events += [(t, len(events) + k, kind, trial, r) for k, (t, kind, r) in enumerate(mine)]
        free[slot] = mine[-1][0]
    events.sort(key=lambda e: (e[0], e[1]))
    return trials, events, max(free)


def replay(progress: pg.Progress, clock: Clock, trials, event) -> None:
    t, _, kind, trial, result = event
    clock.now = t
    if kind == "start":
        trial.status = "RUNNING"
        progress.on_trial_start(0, trials, trial)
    elif kind == "result":
        progress.on_trial_result(0, trials, trial, result)
    else:
        trial.status = "TERMINATED"
        progress.on_trial_complete(0, trials, trial)


def test_eta_is_the_measured_speeds_scheduled_over_the_slots(capsys):
    """Two settings at 0.5 s and 2 s an iteration, three seeds each, two slots: once each
    setting has run 10 iterations the head's ETA is within 20 % of the time truly left, and
    stays so while more than a tenth of the sweep is left; it counts down to 0."""
    plan = {"complete": 0.5, "one-step": 2.0}
    trials, events, end = simulate(plan, seeds=3, iterations=60, slots=2, setup=8.0)
    clock = Clock()
    progress = pg.Progress(every=1e9, slots=2, clock=clock)
    done: dict[str, int] = {}
    checked, worst = 0, 0.0
    for event in events:
        replay(progress, clock, trials, event)
        t, _, kind, trial, result = event
        if kind == "result":
            done[trial.config["trial"]["setting"]] = max(
                done.get(trial.config["trial"]["setting"], 0), result["iteration"]
            )
        if len(done) == 2 and min(done.values()) >= 10 and end - t > 0.1 * end:
            eta, guessed = progress.eta(trials)
            assert not guessed
            assert eta == pytest.approx(end - t, rel=0.2), (t, eta, end - t)
            checked += 1
            worst = max(worst, abs(eta / (end - t) - 1))
    assert checked > 20
    print(f"{checked} ETAs checked, the worst {worst:.1%} off")
    eta, _ = progress.eta(trials)
    assert eta == 0.0
    capsys.readouterr()
    progress.table(trials)
    head = capsys.readouterr().out.splitlines()[0]
    assert head.endswith("trials: 6 done; elapsed " + duration(end) + ", ETA 0s"), head


def test_eta_before_any_measure_is_a_prior_marked_with_a_tilde(capsys):
    clock = Clock()
    trials = [FakeTrial("complete", k, 100) for k in range(3)]
    progress = pg.Progress(every=1e9, slots=2, clock=clock)
    progress.table(trials)
    out = capsys.readouterr().out
    each = 100 / pg.PRIOR_IT_PER_S  # two slots: two trials, then the third
    assert out.splitlines()[0].endswith(f"ETA ~{duration(2 * each)}"), out
    # one setting measured: another setting's trial is guessed at its speed
    trials.append(FakeTrial("retrieve", 0, 100))
    trials[0].status = "RUNNING"
    progress.on_trial_start(0, trials, trials[0])
    for it, t in ((1, 10.0), (11, 20.0)):  # 1 it/s
        clock.now = t
        result = {"iteration": it, "start_iteration": 0, "time_since_restore": t}
        progress.on_trial_result(0, trials, trials[0], {**result, "doing": "training"})
    assert progress.rows["complete_s0_g0.85"]["rate"] == pytest.approx(1.0)
    assert progress.speed("complete") == (pytest.approx(1.0), False)
    assert progress.speed("retrieve") == (pytest.approx(1.0), True)
    assert progress.eta(trials)[1] is True  # the retrieve trial's time is a guess


def test_speed_is_the_recent_reports_not_since_start():
    """A trial that ran at 1 it/s and now runs at 4 it/s shows 4 it/s once WINDOW reports of
    the new speed came; a retry of it starts a new measure."""
    clock = Clock()
    trial = FakeTrial("complete", 0, 1000)
    progress = pg.Progress(every=1e9, slots=1, clock=clock)
    progress.on_trial_start(0, [trial], trial)
    t, it = 0.0, 0
    for k in range(40):
        t += 5.0
        it += 5 if k < 20 else 20
        result = {"iteration": it, "start_iteration": 0, "time_since_restore": t}
        progress.on_trial_result(0, [trial], trial, {**result, "doing": "training"})
    row = progress.rows["complete_s0_g0.85"]
    assert row["rate"] == pytest.approx(4.0)
    assert row["iteration"] == it
    # a retry from the checkpoint at 500: a new run, its start-up not counted
    progress.on_trial_recover(0, [trial], trial)
    progress.on_trial_start(0, [trial], trial)
    result = {"iteration": 500, "start_iteration": 500, "time_since_restore": 3.0}
    progress.on_trial_result(0, [trial], trial, {**result, "doing": "starting"})
    assert row["rate"] is None and row["iteration"] == 500
    for k, tt in enumerate((4.0, 6.0)):
        r = {"iteration": 501 + k, "start_iteration": 500, "time_since_restore": tt}
        progress.on_trial_result(0, [trial], trial, {**r, "doing": "training"})
    assert row["rate"] == pytest.approx(0.5)


def test_a_resumed_trial_shows_its_restored_iteration(capsys):
    """Trials of an earlier launch, restored by Tune: a finished one is DONE, an unfinished one
    shows the iteration it got to (50/600, not 0/600) while it waits, and then the iteration it
    resumes from (its checkpoint's, 40) when it starts; its val_acc is kept meanwhile."""
    clock = Clock()
    done = FakeTrial("complete", 0, 600, "TERMINATED", {"iteration": 600, "val_acc": 0.5})
    resumed = FakeTrial("complete", 1, 600, "PENDING", {"iteration": 50, "val_acc": 0.25})
    trials = [done, resumed]
    progress = pg.Progress(every=1e9, slots=1, clock=clock)
    progress.table(trials)
    out = capsys.readouterr().out
    assert re.search(r"complete_s0_g0\.85\s+DONE\s+600/600", out), out
    assert re.search(r"complete_s1_g0\.85\s+PENDING\s+50/600\s+-\s+-\s+0\.250", out), out
    assert "1 done, 1 pending" in out
    progress.on_trial_restore(0, trials, resumed)
    result = {"iteration": 40, "start_iteration": 40, "time_since_restore": 2.0}
    progress.on_trial_result(0, trials, resumed, {**result, "doing": "starting"})
    progress.table(trials)
    out = capsys.readouterr().out
    assert "complete_s1_g0.85 RUNNING (resumed from its last checkpoint)" in out
    assert re.search(r"complete_s1_g0\.85\s+RUNNING\s+40/600\s+-\s+~\S+\s+0\.250", out), out
    assert "playing the iteration-0 test games" not in out  # a resumed trial plays none


def test_iteration_0_tests_are_said_and_tables_come_without_results(capsys):
    clock = Clock()
    trial = FakeTrial("complete", 0, 10)
    progress = pg.Progress(every=30.0, slots=1, clock=clock)
    progress.on_step_end(0, [trial])
    assert "trials: 1 pending" in capsys.readouterr().out  # the first table at once
    trial.status = "RUNNING"
    progress.on_trial_start(0, [trial], trial)
    for doing in ("starting", "testing"):
        clock.now += 1
        result = {"iteration": 0, "start_iteration": 0, "time_since_restore": clock.now}
        progress.on_trial_result(0, [trial], trial, {**result, "doing": doing})
    out = capsys.readouterr().out
    assert re.search(
        r"^\d\d:\d\d:\d\d complete_s0_g0\.85: playing the iteration-0 test games$", out, re.M
    ), out
    for _ in range(59):  # the tests take a minute: no result, a table every 30 s
        clock.now += 1
        progress.on_step_end(0, [trial])
    tables = capsys.readouterr().out.count("trials: 1 running")
    assert tables == 2


def test_schedule():
    assert pg.schedule([], [], 2) == 0.0
    assert pg.schedule([10.0], [], 2) == 10.0
    assert pg.schedule([10.0, 4.0], [5.0, 5.0], 2) == 14.0  # 4+5 then 9+5, 10
    assert pg.schedule([], [3.0, 3.0, 3.0], 2) == 6.0
    assert pg.schedule([1.0, 1.0, 1.0], [2.0], 1) == 3.0  # never fewer slots than run now


def test_heartbeat_says_what_it_waits_for_when_silent(capsys):
    with pg.Heartbeat(every=0.3) as hb:
        hb.doing("starting a local Ray instance")
        time.sleep(1.1)
        for _ in range(10):  # lines more often than every: no heartbeat line
            pg.say("a line")
            time.sleep(0.1)
    time.sleep(0.5)  # stopped: nothing more
    lines = capsys.readouterr().out.splitlines()
    still = [ln for ln in lines if "still starting a local Ray instance (" in ln]
    assert 2 <= len(still) <= 4, lines
    assert lines[0].endswith(" starting a local Ray instance") and lines[-1].endswith("a line")
    assert all(re.match(r"\d\d:\d\d:\d\d ", ln) for ln in lines)
    assert heartbeat.current() is None


def test_a_trial_reports_where_it_is_between_checkpoints(tmp_path, monkeypatch):
    """TuneSink.progress: a report at the start, at each change of what the trial does and at
    least every REPORT_S, of nothing but where it is; none with W&B or MLflow on (every_row)."""
    from ray import tune

    got: list[dict] = []
    monkeypatch.setattr(tune, "report", lambda metrics, **kw: got.append(metrics))
    monkeypatch.setattr(launch_mod, "REPORT_S", 0.2)
    sink = launch_mod.TuneSink(str(tmp_path / "exp"), "complete_s0_g0.85")
    sink.start(40, {"setting": "complete", "seed": 0, "gamma": 0.85})
    sink.progress(41, "training")
    sink.progress(42, "training")  # too soon
    time.sleep(0.25)
    sink.progress(43, "training")
    sink.progress(43, "testing")
    assert got == [
        {"iteration": 40, "start_iteration": 40, "doing": "starting"},
        {"iteration": 41, "start_iteration": 40, "doing": "training"},
        {"iteration": 43, "start_iteration": 40, "doing": "training"},
        {"iteration": 43, "start_iteration": 40, "doing": "testing"},
    ]
    assert not any((tmp_path / "exp" / "metrics").glob("*"))  # nothing stored
    got.clear()
    logged = launch_mod.TuneSink(str(tmp_path / "exp2"), "complete_s0_g0.85", every_row=True)
    logged.start(0, {"setting": "complete", "seed": 0, "gamma": 0.85})
    logged.progress(1, "training")
    assert got == []
    assert math.isinf(logged.told)
