"""The bench's result as a plain-text report."""

from __future__ import annotations

from typing import Any


def _trained_label(t: dict[str, Any]) -> str:
    it = t["iteration"]
    return f"checkpoint at iteration {it}" if it else "pretrained sender, iteration 0"


def format_report(r: dict[str, Any]) -> str:
    sf, rd = r["straightforward"], r["renderer"]
    c = r["config"]
    lines = [
        f"sketchsweep bench: preset {r['preset']} on {r['device']} ({r['device_name']}), "
        f"torch {r['torch']}, {r['repeats']} repeats",
        f"config: canvas {c['canvas_size']}, batch {c['batch_size']}, backbone {r['backbone']}, "
        f"sender_width {c['sender_width']}, curve_samples {c['curve_samples']}, "
        f"setting {c['setting']}",
        "",
        f"a trained state ({_trained_label(r['trained'])}): "
        f"{r['trained']['iter_time_s'] * 1e3:.0f} ms/iteration, "
        f"{r['trained']['steps_drawn']:g} sender steps drawn "
        f"({r['trained']['game_steps']:.2f} a game), "
        f"{r['trained']['s_per_step_drawn'] * 1e3:.0f} ms per step drawn",
        f"fresh pair: {r['iters_per_s']:.3f} it/s ({r['iter_time_s'] * 1e3:.0f} ms/iteration, "
        f"median {r['steps_drawn']:g} sender steps drawn, "
        f"{r['s_per_step_drawn'] * 1e3:.0f} ms per step drawn); evaluation "
        f"{r['eval_games_per_s']:.1f} games/s",
        "split of one iteration:",
    ]
    lines += [f"  {k:<10} {v['s'] * 1e3:9.1f} ms  {v['pct']:5.1f} %" for k, v in r["split"].items()]
    lines += [
        "",
        f"straightforward (reference-style) iteration: {sf['iter_time_s'] * 1e3:.0f} ms "
        f"vs ours {sf['ours_iter_time_s'] * 1e3:.0f} ms on the same iterations",
        f"  speed ratio ours / straightforward: {r['ratio_vs_straightforward']:.2f}x "
        f"({sf['ratio_per_step_drawn']:.2f}x per sender step drawn: the straightforward one "
        "draws all T steps)",
        f"  loss max |diff|: actor {sf['loss_diff']['actor_loss']:.2e}, "
        f"value {sf['loss_diff']['value_loss']:.2e}",
        f"renderer alone (fwd+bwd): ours {rd['ours_s'] * 1e3:.2f} ms, all-pairs pixel x sample "
        f"(our formula) {rd['allpairs_s'] * 1e3:.2f} ms -> {rd['ratio']:.1f}x (forward only "
        f"{rd['ratio_forward']:.1f}x; max |diff| {rd['max_abs_diff_allpairs']:.1e})",
        "",
        f"FLOPs per iteration: ours {r['flops_per_iter'] / 1e9:.1f} GFLOP, straightforward "
        f"{sf['flops_per_iter'] / 1e9:.1f} GFLOP",
        f"achieved {r['achieved_flops'] / 1e9:.2f} GFLOP/s = {r['achieved_pct_of_peak']:.1f} % "
        f"of the measured peak {r['peak_flops'] / 1e12:.3f} TFLOP/s ({r['peak_flops_how']})",
    ]
    if r.get("scaling"):
        lines += [
            "",
            "scaling (median iteration time):",
            "  canvas  batch  ms/iteration  steps drawn  ms per game-step  repeats",
        ]
        lines += [
            f"  {s['canvas']:>6}  {s['batch']:>5}  {s['iter_time_s'] * 1e3:12.0f}  "
            f"{s['steps_drawn']:>11g}  {s['ms_per_game_step']:16.2f}  {s['repeats']:>7}"
            for s in r["scaling"]
        ]
    lines += [
        "",
        f"peak RSS {r['peak_rss_mb']:.0f} MB (after ours alone {r['peak_rss_mb_ours']:.0f} MB, "
        f"after the straightforward part {r['peak_rss_mb_straightforward']:.0f} MB)",
    ]
    if r["cuda_max_memory_mb"] is not None:
        lines.append(
            f"CUDA max allocated: ours {r['cuda_max_memory_mb']:.0f} MB, "
            f"straightforward {sf['cuda_max_memory_mb']:.0f} MB"
        )
    lines += ["", "notes:"] + [f"  - {n}" for n in r["notes"]]
    return "\n".join(lines)
