#!/usr/bin/env python3
"""The issue-11 judge: 40 s outages at several speeds, headings and nose modes, pooled.

Each flight of FLIGHTS is one `closed-loop.sh --case nominal` run (daemon, stock EKF3, EKF3 drag
fusion on the same plan, noise and 4 m/s wind from 250°) into OUT/NAME. The report pools every
flight found under OUT into OUT/campaign.md and checks issue 11's targets flight by flight:

- the autopilot's error at the end of the outage ≤ ⅓ of EKF3 drag fusion's, and ≤ the stock
  EKF3 failsafe's;
- the vehicle's speed ≤ 1.5× the plan's fastest, in the outage and over the return;
- set 1 confirmed ≤ 5 s after the daemon judged GNSS healthy, the EKF's step at the switch back
  ≤ STEP_BOUND_M (docs/ardupilot.md, "The switch-back jump"), no loss after the return;
- σ: the share of per-axis VPE errors within 1σ / 2σ, per flight and over all flights (the
  mean of the flights' shares: every outage is 40 s).

The flights were fixed before any of them was flown with this build; none is used to choose a
setting (the engine's settings are chosen on the corpus, models/README.md).

    bash scripts/sitl/campaign.sh                       # every flight (about 11 min each)
    bash scripts/sitl/campaign.sh --only fixed-nose,s3-h120
    bash scripts/sitl/campaign.sh --report-only         # pool what OUT holds
    bash scripts/sitl/campaign.sh --model M.onnx --out out/c-m --baselines out/campaign  # daemon only

`--set train` flies TRAIN_FLIGHTS instead (issue 11 item 5): closed-loop flights with the daemon
in the loop, other plans than the judged ones, some with the chain estimator (the design that
ran away), each recording gcs.tlog with RAW_IMU at 100 Hz and SIM_STATE truth. Their outages are
the motion a wrong estimate makes the vehicle fly; `train --tlog-train-truth` learns from them
with the simulator's truth as labels (models/README.md, "Training on closed-loop motion").

    bash scripts/sitl/campaign.sh --set train --out out/closed-loop-train   # about 4 min a flight
"""

import argparse
import json
import os
import subprocess
import sys

REPO = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))

# name -> closed_loop.py arguments (the plan); wind and noise are the `nominal` case's
FLIGHTS = {
    "nose-first": [],
    "fixed-nose": ["--nose", "fixed"],
    "s3-h120": ["--speed", "3", "--period", "16", "--heading", "120"],
    "s1.5-h240": ["--speed", "1.5", "--heading", "240"],
    "s2.5-h60-fixed": ["--speed", "2.5", "--period", "12", "--heading", "60", "--nose", "fixed"],
    "s2-h300-a2": ["--speed", "2", "--heading", "300", "--amplitude", "2", "--period", "16"],
    "s3-h180-fixed": ["--speed", "3", "--period", "12", "--heading", "180", "--nose", "fixed"],
}
# name -> (closed_loop.py arguments, variant): training flights, never judged
TRAIN_FLIGHTS = {
    "cl-v2-h030": (["--heading", "30"], "daemon"),
    "cl-v2.5-h150-fixed": (["--speed", "2.5", "--period", "12", "--heading", "150", "--nose",
                            "fixed"], "daemon"),
    "cl-v1.5-h210-a2": (["--speed", "1.5", "--heading", "210", "--amplitude", "2",
                         "--period", "12"], "daemon"),
    "cl-v3-h330": (["--speed", "3", "--period", "16", "--heading", "330"], "daemon"),
    "cl-chain-v2-h090": (["--heading", "90"], "daemon-chain"),
    "cl-chain-v2.5-h270-fixed": (["--speed", "2.5", "--period", "12", "--heading", "270",
                                  "--nose", "fixed"], "daemon-chain"),
}
STEP_BOUND_M = 1.0  # the EKF's step at the switch back after a blend (docs/ardupilot.md)
SET1_AFTER_HEALTHY_S = 5.0
SPEED_RATIO = 1.5
RATIO_OF_DRAG = 1.0 / 3.0


def load(out, name, baselines=None):
    """The flight's result.json per variant, or {} when it was not flown; the stock and drag
    flights from `baselines` (another campaign's OUT, the same plans) when OUT has none."""
    res = {}
    for v in ("daemon", "stock", "drag"):
        roots = [out] + ([baselines] if baselines and v != "daemon" else [])
        for root in roots:
            p = os.path.join(root, name, "nominal", v, "result.json")
            if os.path.exists(p):
                with open(p) as f:
                    res[v] = json.load(f)
                break
    return res if "daemon" in res else {}


def judge(res):
    """(numbers, failures) of one flight against issue 11's targets."""
    d, s, g = res.get("daemon"), res.get("stock"), res.get("drag")
    bad = []
    if d is None or "error" in d or d.get("end_m") is None:
        return {}, [f"daemon: {d.get('error', 'no outage scored') if d else 'not flown'}"]
    n = {"end": d.get("end_m"), "sig1": d.get("sigma_cover_1"), "sig2": d.get("sigma_cover_2"),
         "plan": d.get("plan_max_speed_mps"), "speed": d.get("max_speed_mps"),
         "speed_ret": d.get("max_speed_return_mps"), "step": d.get("switch_back_step_m"),
         "guided": d.get("stayed_guided"), "again": d.get("lost_again_after_return")}
    n["drag"] = g.get("end_m") if g and "error" not in g else None
    n["stock"] = s.get("end_m") if s and "error" not in s else None
    if d.get("t_set1_confirmed") is not None and d.get("t_gnss_healthy") is not None:
        n["set1"] = d["t_set1_confirmed"] - d["t_gnss_healthy"]
    else:
        n["set1"] = None
    if n["drag"] is None:
        bad.append("no drag-fusion flight to compare with")
    elif n["end"] > RATIO_OF_DRAG * n["drag"]:
        bad.append(f"end {n['end']:.1f} m > ⅓ of drag fusion's {n['drag']:.1f} m")
    if n["stock"] is None:
        bad.append("no stock flight to compare with")
    elif n["end"] > n["stock"]:
        bad.append(f"end {n['end']:.1f} m > stock's {n['stock']:.1f} m")
    for k in ("speed", "speed_ret"):
        if n[k] is None or n["plan"] is None or n[k] > SPEED_RATIO * n["plan"]:
            bad.append(f"{k} {n[k]} m/s over {SPEED_RATIO}× the plan's {n['plan']} m/s")
    if n["set1"] is None or n["set1"] > SET1_AFTER_HEALTHY_S:
        bad.append(f"set 1 {n['set1']} s after GNSS healthy (limit {SET1_AFTER_HEALTHY_S} s)")
    if n["step"] is None or n["step"] > STEP_BOUND_M:
        bad.append(f"switch-back step {n['step']} m (bound {STEP_BOUND_M} m)")
    if not n["guided"]:
        bad.append(f"left GUIDED: {d.get('modes')}")
    if n["again"]:
        bad.append("GNSS lost again after the return")
    return n, bad


def f1(v, unit=" m"):
    return "—" if v is None else f"{v:.1f}{unit}"


def pct(v):
    return "—" if v is None else f"{100 * v:.0f} %"


def report(out, baselines=None):
    flown = {n: load(out, n, baselines) for n in FLIGHTS}
    names = [n for n in FLIGHTS if flown[n]]
    lines = ["| flight | plan | daemon, end | drag fusion | ratio (≤ 0.33) | stock | "
             "max speed / plan: outage, return | σ within 1σ / 2σ | set 1 after healthy | "
             "step | targets |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    w1 = w2 = wn = 0.0
    failed = {}
    for name in names:
        n, bad = judge(flown[name])
        failed[name] = bad
        plan = " ".join(FLIGHTS[name]) or "(default)"
        if not n:
            lines.append(f"| {name} | `{plan}` | {'; '.join(bad)} |||||||||")
            continue
        ratio = None if not n["drag"] else n["end"] / n["drag"]
        sp = "—" if not n["plan"] else (f"{n['speed'] / n['plan']:.2f}, "
                                        f"{(n['speed_ret'] or 0) / n['plan']:.2f}")
        lines.append(
            f"| {name} | `{plan}` | {f1(n['end'])} | {f1(n['drag'])} | "
            f"{'—' if ratio is None else f'{ratio:.2f}'} | {f1(n['stock'])} | {sp} | "
            f"{pct(n['sig1'])} / {pct(n['sig2'])} | {f1(n['set1'], ' s')} | "
            f"{f1(n['step'])} | {'met' if not bad else '**' + '; '.join(bad) + '**'} |")
        if n["sig1"] is not None:
            w1 += n["sig1"]
            w2 += n["sig2"]
            wn += 1
    lines.append("")
    met = [m for m in names if not failed[m]]
    lines.append(f"Targets met on {len(met)} of {len(names)} flights"
                 + (f"; not on {', '.join(m for m in names if failed[m])}."
                    if len(met) < len(names) else "."))
    if wn:
        lines.append(f"σ over {int(wn)} flights (the mean of their shares; each flight's "
                     f"outage is 40 s): {100 * w1 / wn:.0f} % within 1σ, {100 * w2 / wn:.0f} % "
                     "within 2σ (Gaussian: 68 % / 95 %).")
    md = "\n".join(lines)
    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, "campaign.md"), "w") as f:
        f.write(md + "\n")
    print(md)
    return 0 if names and not any(failed.values()) else 1


def train_report(out):
    """The training flights' tlogs, what each flew, and the train flag that takes them."""
    tlogs, lines = [], []
    for name, (_plan, variant) in TRAIN_FLIGHTS.items():
        d = os.path.join(out, name, "nominal", variant)
        p = os.path.join(d, "gcs.tlog")
        if not os.path.exists(p):
            continue
        r = {}
        if os.path.exists(os.path.join(d, "result.json")):
            with open(os.path.join(d, "result.json")) as f:
                r = json.load(f)
        if "error" in r or not r:
            lines.append(f"{name} ({variant}): not used, {r.get('error', 'no result.json')}")
            continue
        tlogs.append(os.path.relpath(p, REPO))
        lines.append(f"{name} ({variant}): end of outage {f1(r.get('end_m'))}, max speed "
                     f"{f1(r.get('max_speed_mps'), ' m/s')} (plan "
                     f"{f1(r.get('plan_max_speed_mps'), ' m/s')}), max tilt "
                     f"{f1(r.get('max_tilt_deg'), '°')}, modes {r.get('modes')}")
    print("\n".join(lines))
    print("--tlog-train-truth " + ",".join(tlogs))
    return 0 if tlogs else 1


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=os.path.join(REPO, "out", "campaign"))
    ap.add_argument("--only", default=None, help="comma-separated flight names")
    ap.add_argument("--binary", default=os.path.join(REPO, "target", "release", "quadposnet"))
    ap.add_argument("--report-only", action="store_true")
    ap.add_argument("--set", default="judge", choices=["judge", "train"])
    ap.add_argument("--model", default=None, help="the daemon's model (closed_loop.py's default)")
    ap.add_argument("--baselines", default=None,
                    help="fly the daemon only; the stock and drag flights are this OUT's")
    ap.add_argument("--instance", type=int, default=0, help="SITL instance (ports)")
    ap.add_argument("--list", action="store_true")
    args = ap.parse_args()
    args.out = os.path.abspath(args.out)
    if args.list:
        for k, v in FLIGHTS.items():
            print("judge", k.ljust(26), " ".join(v) or "(default plan)")
        for k, (v, variant) in TRAIN_FLIGHTS.items():
            print("train", k.ljust(26), " ".join(v), f"({variant})")
        return 0
    flights = ({k: (v, None) for k, v in FLIGHTS.items()} if args.set == "judge"
               else TRAIN_FLIGHTS)
    if not args.report_only:
        names = args.only.split(",") if args.only else list(flights)
        unknown = [n for n in names if n not in flights]
        if unknown:
            sys.exit(f"unknown flight(s) {unknown}; --list names them")
        env = dict(os.environ, SKIP_BUILD="1")
        for name in names:
            plan, variant = flights[name]
            extra = (["--variants", variant, "--record-imu"] if variant else
                     ["--variants", "daemon"] if args.baselines else [])
            if args.model:
                extra += ["--model", args.model]
            print(f"=== campaign flight {name}: {' '.join(plan)} {' '.join(extra)}", flush=True)
            rc = subprocess.call(["bash", os.path.join(REPO, "scripts", "sitl", "closed-loop.sh"),
                                  "--case", "nominal", "--binary", args.binary,
                                  "--instance", str(args.instance),
                                  "--out", os.path.join(args.out, name), *plan, *extra],
                                 env=env)
            if rc == 77:
                print("SKIP campaign: no SITL here")
                return 77
            if rc != 0:
                print(f"campaign flight {name}: closed-loop.sh exit {rc}", flush=True)
    if args.set == "train":
        return train_report(args.out)
    return report(args.out, args.baselines)


if __name__ == "__main__":
    sys.exit(main())
