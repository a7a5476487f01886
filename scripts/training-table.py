#!/usr/bin/env python3
"""Prints the training-cost table of models/README.md from the committed sidecars
(models/*.toml [training]): epochs run / best, wall-clock minutes, seconds per epoch, and the
best validation MSE per seed (m² per Δp component: comparable between the NED and
heading-frame SH/MH models, which regress the same Δp norm; QuadNet's (distance, down) is a
different target). The validation MSE is what a method is chosen by, never the test runs."""
import pathlib
import statistics
import tomllib

ROOT = pathlib.Path(__file__).resolve().parent.parent
rows = {}
for f in sorted((ROOT / "models").glob("*-s[0-9].toml")):
    m = tomllib.loads(f.read_text())
    t = m.get("training")
    if not t:
        continue
    key = (m["dataset"], f.stem.rsplit("-s", 1)[0].split("-", 1)[1])
    rows.setdefault(key, []).append(t)
print("| dataset | model | seeds | train / val windows | epochs run (best) | minutes per model | s per epoch | val MSE [m²], mean (per seed) |")
print("|---|---|---|---|---|---|---|---|")
order = {"d2": 0, "d3": 1, "cf": 2}
for (ds, arch), ts in sorted(rows.items(), key=lambda kv: (order.get(kv[0][0], 9), kv[0][1])):
    ep = ", ".join(f"{t['epochs_run']} ({t['best_epoch']})" for t in ts)
    mins = [t["minutes"] for t in ts]
    spe = [60 * t["minutes"] / t["epochs_run"] for t in ts]
    val = [t["best_val_mse"] for t in ts]
    print(
        f"| {ds} | {arch} | {len(ts)} | {ts[0]['train_windows']} / {ts[0]['val_windows']} | {ep} | "
        f"{statistics.mean(mins):.1f} (min {min(mins):.1f}, max {max(mins):.1f}) | {statistics.mean(spe):.1f} | "
        f"{statistics.mean(val):.3f} ({', '.join(f'{v:.3f}' for v in val)}) |"
    )
